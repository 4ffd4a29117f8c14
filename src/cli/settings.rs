//! What every file of a run is planned with, shared by the single-file, streamed and
//! batch runs (its own module so that `plan` and `stream_out` both use it without
//! importing each other).

use cornerplan::machine::Machine;
use cornerplan::parse::ParseOptions;
use cornerplan::write::Format;

/// What every file of a run is planned with.
pub struct Settings {
    pub format: Format,
    pub machine: Machine,
    pub opts: ParseOptions,
    pub precision: usize,
    pub quiet: bool,
    /// Encoder threads of each streamed file: every core for one file; in a batch the
    /// cores shared among the jobs running at once (so that threads and the pieces in
    /// flight do not grow with the square of the core count).
    pub encoders: usize,
}
