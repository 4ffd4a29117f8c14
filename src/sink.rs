//! Where a planned program goes: one [`Sink`] interface for every output.
//!
//! The pipeline ([`crate::stream::run`]) hands a sink, in this order: [`Sink::begin`] with
//! the [`Header`]; then rows in bounded batches ([`Sink::rows`]) interleaved with
//! [`Event`]s (a junction's record as its block is handed to the renderer, a run's start
//! before its first row, a run laid on the grid, a stop); then [`Sink::finish`] with the
//! [`Totals`]. CSV, halstreamer and npy ([`crate::write::ChannelSink`]), the report
//! ([`crate::report::ReportSink`]), the summary ([`crate::report::SummarySink`]) and the
//! whole program held in memory ([`crate::trajectory::Trajectory`], [`Collect`]) are sinks
//! of the same stream, and [`Tee`] feeds two at once.
//!
//! As in ripgrep's searcher, a sink may end the stream early: it returns [`stop`] from any
//! call, and the pipeline ends as if the program had ended there, without an error (any
//! other error is a failure and is passed on). The error type is `io::Error`: a sink's own
//! errors travel inside it (`io::Error::other`) and are taken out again by the caller.

use crate::plan::{JunctionPlan, PlanWarning, StopReason};
use crate::profile::Phases;
use serde::Serialize;
use std::io;

/// What a sink learns before the first row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Header {
    /// The rows carry z (a block moves Z); when false the z column is not written.
    pub with_z: bool,
    /// Sample period T, s (row n is at t = n·T).
    pub period_s: f64,
    /// Number of rows when it is known before the first one (it is not when streaming:
    /// npy writes its shape in [`Sink::finish`]).
    pub rows: Option<u64>,
}

impl Header {
    /// The column names of a row: `t, x, y` and `z` when [`Header::with_z`].
    pub fn columns(&self) -> &'static [&'static str] {
        if self.with_z {
            &["t", "x", "y", "z"]
        } else {
            &["t", "x", "y"]
        }
    }
}

/// One run as laid on the global grid.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// Global index of the run's local t = 0 (start of its programmed motion).
    pub offset: i64,
    /// Global index of the run's first and last rows (exact rest points).
    pub first: i64,
    pub last: i64,
    /// Lead-in before the programmed motion and tail after it, s.
    pub lead_in_s: f64,
    pub tail_s: f64,
    /// Programmed motion time of the run, s.
    pub motion_s: f64,
}

/// A stop or pause of the plan, located on the grid.
#[derive(Debug, Clone, Serialize)]
pub struct StopInfo {
    pub junction: usize,
    pub line: usize,
    pub reason: StopReason,
    /// Global sample index at which the programmed motion arrives.
    pub sample: i64,
    /// At a rest between runs (G4, M0/M1, program end): the global sample index from which
    /// the written command is at rest there (after the shaper's settle and the
    /// compensation's tail) — where a controller may really pause.
    pub rest_sample: Option<i64>,
    /// Safety pause held there, s.
    pub pause_s: f64,
    /// Dwell time (G4), s.
    pub dwell_s: f64,
}

/// The block that leaves a junction, as the renderer takes it.
#[derive(Debug, Clone, Copy)]
pub struct BlockInfo {
    pub start_mm: [f64; 3],
    pub end_mm: [f64; 3],
    /// Programmed feed of the block (G0: the rapid speed), mm/s.
    pub feed_mm_s: f64,
    pub phases: Phases,
    /// The block starts a run (the first block, or one after a run break).
    pub new_run: bool,
    /// Pause held at its start inside a run, s (0 when it starts a run).
    pub pause_s: f64,
}

/// A junction as the planner made it final: the figures of the report's junction list.
#[derive(Debug, Clone)]
pub struct JunctionRecord {
    /// Global junction index (0: the program's start point).
    pub index: usize,
    /// G-code line of the corner point.
    pub line: usize,
    /// The planner's figures: q, η, k, V1–V3, the caps, the speed, δ̂.
    pub plan: JunctionPlan,
    /// Corner tolerance in mm in force here (None: Eq. 17 mode).
    pub tolerance_mm: Option<f64>,
    pub pause_s: f64,
    pub stop: Option<StopReason>,
    /// The block that leaves the junction (None at the program's last junction).
    pub block: Option<BlockInfo>,
    /// With `tolerance_on: machine`, the mm search's measured deviation of the axis
    /// models' predicted response near this junction, mm (src/response.rs).
    pub response_mm: Option<f64>,
}

/// What the renderer and the planner tell a sink besides rows.
#[derive(Debug, Clone)]
pub enum Event {
    /// A junction's record, handed on before any row of the block that leaves it.
    Junction(Box<JunctionRecord>),
    /// A run starts: its first row is global row `first`, its local t = 0 is row `offset`.
    /// Sent before that row (rows of the previous run may still follow it in a batch).
    RunStart { offset: i64, first: i64 },
    /// A run has been laid on the grid (all its rows handed on).
    Run(RunInfo),
    /// A stop at the end of a block of the run just laid.
    Stop(StopInfo),
}

/// What the stream produced, handed to [`Sink::finish`].
#[derive(Debug, Clone, Default)]
pub struct Totals {
    pub blocks: usize,
    /// Rows handed on, and the global index of the first.
    pub samples: u64,
    pub first_index: i64,
    pub moves_z: bool,
    /// Single-junction lowerings of the Eq. 17 regulation.
    pub regulation_ops: usize,
    /// Largest number of blocks held by the look-ahead window.
    pub max_window_blocks: usize,
    /// Parser and planner warnings, in line order.
    pub warnings: Vec<PlanWarning>,
    /// Programmed motion, t = 0 to the end of the last block, s.
    pub cycle_time_programmed_s: f64,
    /// Largest junction δ̂, mm².
    pub max_delta_mm2: f64,
    /// The program's start and end points, mm.
    pub start_mm: [f64; 3],
    pub end_mm: [f64; 3],
    /// Passes (plan + render + measure) of the mm search, over all its windows (0 in
    /// the default mode).
    pub tolerance_passes: usize,
}

/// Where a planned program goes (see the module's documentation for the order of calls).
pub trait Sink {
    /// Before the first row.
    fn begin(&mut self, _header: &Header) -> io::Result<()> {
        Ok(())
    }

    /// A batch of rows in order, `first_index` the global sample index of `rows[0]`.
    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()>;

    /// A junction, a run or a stop ([`Event`]); most sinks need none.
    fn event(&mut self, _event: &Event) -> io::Result<()> {
        Ok(())
    }

    /// After the last row and event.
    fn finish(&mut self, _totals: &Totals) -> io::Result<()> {
        Ok(())
    }

    /// The carried axes (`--extra-axes carry`) the sink writes, bit i for
    /// [`crate::parse::CARRIED`]\[i\]; 0 (the default): none, and [`Sink::carried`] is
    /// never called.
    fn carried_axes(&self) -> u8 {
        0
    }

    /// The carried axes' values of the rows of the next [`Sink::rows`] call (which starts
    /// at `first_index`): per row, the axes of [`Sink::carried_axes`] in order.
    fn carried(&mut self, _first_index: i64, _values: &[f64]) -> io::Result<()> {
        Ok(())
    }
}

impl<S: Sink + ?Sized> Sink for &mut S {
    fn begin(&mut self, header: &Header) -> io::Result<()> {
        (**self).begin(header)
    }
    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        (**self).rows(first_index, rows)
    }
    fn event(&mut self, event: &Event) -> io::Result<()> {
        (**self).event(event)
    }
    fn finish(&mut self, totals: &Totals) -> io::Result<()> {
        (**self).finish(totals)
    }
    fn carried_axes(&self) -> u8 {
        (**self).carried_axes()
    }
    fn carried(&mut self, first_index: i64, values: &[f64]) -> io::Result<()> {
        (**self).carried(first_index, values)
    }
}

/// The marker inside the error of [`stop`].
#[derive(Debug, thiserror::Error)]
#[error("the sink has what it needs")]
pub struct Stopped;

/// The error a sink returns to end the stream early, without a failure.
pub fn stop() -> io::Error {
    io::Error::other(Stopped)
}

/// Whether `e` is a sink's [`stop`].
pub fn is_stop(e: &io::Error) -> bool {
    e.get_ref().is_some_and(|inner| inner.is::<Stopped>())
}

/// Two sinks fed the same stream. When `a` fails with a broken pipe (a reader of
/// standard output that stopped early) and `keep_b` is set, `b` goes on alone to the end
/// and the failure is reported by [`Tee::a_failed`] instead.
pub struct Tee<A, B> {
    pub a: A,
    pub b: B,
    keep_b: bool,
    a_failed: Option<io::Error>,
}

impl<A: Sink, B: Sink> Tee<A, B> {
    pub fn new(a: A, b: B, keep_b: bool) -> Self {
        Tee {
            a,
            b,
            keep_b,
            a_failed: None,
        }
    }

    /// The broken pipe `a` met, when `b` went on without it.
    pub fn a_failed(&mut self) -> Option<io::Error> {
        self.a_failed.take()
    }

    fn feed_a(&mut self, call: impl FnOnce(&mut A) -> io::Result<()>) -> io::Result<()> {
        if self.a_failed.is_some() {
            return Ok(());
        }
        match call(&mut self.a) {
            Err(e) if self.keep_b && e.kind() == io::ErrorKind::BrokenPipe => {
                self.a_failed = Some(e);
                Ok(())
            }
            other => other,
        }
    }
}

impl<A: Sink, B: Sink> Sink for Tee<A, B> {
    fn begin(&mut self, header: &Header) -> io::Result<()> {
        self.feed_a(|a| a.begin(header))?;
        self.b.begin(header)
    }
    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        self.feed_a(|a| a.rows(first_index, rows))?;
        self.b.rows(first_index, rows)
    }
    fn event(&mut self, event: &Event) -> io::Result<()> {
        self.feed_a(|a| a.event(event))?;
        self.b.event(event)
    }
    fn finish(&mut self, totals: &Totals) -> io::Result<()> {
        self.feed_a(|a| a.finish(totals))?;
        self.b.finish(totals)
    }
    /// The carried values are laid out by one mask: a sink that wants them wants them all.
    fn carried_axes(&self) -> u8 {
        self.a.carried_axes() | self.b.carried_axes()
    }
    fn carried(&mut self, first_index: i64, values: &[f64]) -> io::Result<()> {
        if self.a.carried_axes() != 0 {
            self.feed_a(|a| a.carried(first_index, values))?;
        }
        if self.b.carried_axes() != 0 {
            self.b.carried(first_index, values)?;
        }
        Ok(())
    }
}

/// Takes everything and keeps nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Discard;

impl Sink for Discard {
    fn rows(&mut self, _: i64, _: &[[f64; 3]]) -> io::Result<()> {
        Ok(())
    }
}

/// Collects rows in memory (tests).
#[derive(Debug, Default)]
pub struct Collect {
    pub first_index: Option<i64>,
    pub rows: Vec<[f64; 3]>,
}

impl Sink for Collect {
    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        self.first_index.get_or_insert(first_index);
        self.rows.extend_from_slice(rows);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fails with a broken pipe from the second batch on.
    struct Closes(usize);
    impl Sink for Closes {
        fn rows(&mut self, _: i64, _: &[[f64; 3]]) -> io::Result<()> {
            self.0 += 1;
            if self.0 > 1 {
                return Err(io::ErrorKind::BrokenPipe.into());
            }
            Ok(())
        }
    }

    #[test]
    fn tee_keeps_the_second_sink_when_the_first_pipe_closes() {
        let mut tee = Tee::new(Closes(0), Collect::default(), true);
        for i in 0..3 {
            tee.rows(i, &[[i as f64; 3]]).unwrap();
        }
        assert_eq!(tee.b.rows.len(), 3);
        assert_eq!(tee.a.0, 2, "the first sink is not called after it failed");
        assert!(tee.a_failed().is_some());
        let mut strict = Tee::new(Closes(0), Collect::default(), false);
        strict.rows(0, &[[0.0; 3]]).unwrap();
        assert!(strict.rows(1, &[[1.0; 3]]).is_err());
    }

    #[test]
    fn a_stop_is_told_from_a_failure() {
        assert!(is_stop(&stop()));
        assert!(!is_stop(&io::Error::other("disk full")));
        assert!(!is_stop(&io::ErrorKind::BrokenPipe.into()));
    }
}
