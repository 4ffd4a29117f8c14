//! Stage 1 of the pipeline: G-code text becomes a list of straight moves, dwells,
//! stops and path-control changes.
//!
//! Semantics follow LinuxCNC's RS274NGC dialect unless a note says otherwise.
//! Arcs (G2/G3), splines (G5/G5.1) and canned cycles are cut into straight moves here, so
//! later stages see only straight moves.
//!
//! Dialect notes:
//! * Line ends: `\n`, `\r\n` and a lone `\r` each end one line, as an editor counts
//!   them: in a CR-only file a blank line is a line, and PyCAM's `\r\r\n` is two line
//!   ends (LinuxCNC itself reads by `\n` only). Columns count characters, not bytes.
//! * A UTF-8 byte-order mark at the start of the file is skipped.
//! * Block delete (`/` at the start of a line) is taken as switched on: the line is skipped.
//! * `%` lines and a lone `O` program number are ignored; O-word flow control is an error.
//!   As in LinuxCNC, when the first non-blank line is `%`, the next `%` line ends the program.
//! * `*NN` at the end of a line is a RepRap checksum (XOR of the bytes before
//!   `*`) and is verified.
//! * A number never has an exponent: `X1e3` is `X1` followed by the word `E3`.
//! * An `F` word is read in the units in force after the line's own G20/G21,
//!   and kept in mm/s; a later G20/G21 does not rescale it.
//! * LinuxCNC starts with no motion mode (as after G80), so an axis-only line
//!   before any G0/G1/G2/G3 is an error.
//! * Positions are machine coordinates: program coordinates plus the active work offset
//!   (G54–G59.3), the G92 offset and the tool length offset (`offsets`). The machine
//!   file's `setup` gives the stored offsets, G28/G30 positions and tool table; without
//!   it everything starts at zero, as LinuxCNC with an empty parameter file, and the
//!   first use of a value nobody set is warned about once.
//! * G10 L2/L20 values are absolute in G91 too (LinuxCNC); G10 L2 R (rotation) and L11
//!   are refused.
//! * Canned cycles follow LinuxCNC's `convert_cycle_xy`: the initial level is the drill
//!   axis position at the first cycle block since the last non-cycle motion; in G91, R
//!   counts from it and the bottom from R; R, Z, P and Q carry over while the same cycle
//!   repeats; G99 (back to R) is in force at start. The cycle's moves run under exact stop.
//! * M3/M4/M5, M6, M19, M66 and M100–M199 bring the machine to rest (given as a dwell,
//!   the spindle's spin-up time or 0 s); M codes LinuxCNC does not know are accepted with a
//!   warning per code (they do not move the machine); M98/M99 are refused.
//! * A `$` line (grbl) is not G-code: `$H` homes, the rest is skipped with a warning.
//! * `G80` on the same line as G0–G3 (as Fanuc-style posts write it, e.g. `G00 G80`) is
//!   taken as G80 then the motion, as LinuxCNC's interpreter does (checked with rs274),
//!   with one warning, since the two codes share modal group 1.
//! * Axes cornerplan does not plan (A B C U V W, a printer's E) are refused, dropped
//!   (`ignore_extra_axes`) or carried (`carry_extra_axes`, [`Command::Carry`]): linear in
//!   path length along the moves of their line, stepping on a line without a move.
//! * Other dialects' habits, each behind an option: G70/G71 as inch/mm
//!   (`g70_g71_units`), a feed before the first F (`default_feed_mm_min`).
//! * M73 inside a call saves the modal state, which comes back at the call's
//!   `endsub`/`return` (LinuxCNC). A warning raised by a line of a subroutine file names
//!   that file's line and column and is filed at the main program's line of the call.
//! * `G69` (cancel coordinate rotation, Fanuc) is accepted with one warning and ignored:
//!   rotation is never on. LinuxCNC refuses it.
//! * Arc start and end radius may differ by up to max(0.005 mm, 0.1 % of the
//!   radius), and never more than 0.5 mm; in G20 the absolute figures are
//!   LinuxCNC's inch ones, 0.0005 in and 0.05 in, so 4-decimal inch posts pass.

mod arc;
mod carry;
mod cycles;
mod error;
mod expr;
mod flow;
#[cfg(test)]
mod lang_tests;
mod lex;
mod offsets;
mod params;
mod spline;
#[cfg(test)]
mod tests;

pub use carry::CARRIED;
pub use error::ParseError;

use crate::machine::{Setup, WORK_SYSTEMS};
use arc::{Arc, Centre, Plane};
use cycles::Cycle;
use lex::{LineKind, Word};
use offsets::Offsets;

/// Options that change how text becomes motion.
#[derive(Debug, Clone)]
pub struct ParseOptions {
    /// Where the machine is before the first move, mm.
    pub start_mm: [f64; 3],
    /// Max chord deviation (sagitta) from a G2/G3 arc when linearizing it, mm (default 0.001).
    pub arc_tolerance_mm: f64,
    /// Ignore words for axes the machine lacks (A B C U V W, and E of 3D printers) instead of failing.
    pub ignore_extra_axes: bool,
    /// Carry the extra axes (A B C U V W, E) along the moves as values, unshaped
    /// (`--extra-axes carry`): see [`Command::Carry`].
    pub carry_extra_axes: bool,
    /// Read G70 as G20 (inch) and G71 as G21 (mm), as Heidenhain, Fagor and old Fanuc
    /// controls do (`--g70-g71-units`); LinuxCNC refuses them (lathe cycles there).
    pub g70_g71_units: bool,
    /// The feed of G1/G2/G3 before the program's first F, mm/min (`--default-feed`), as
    /// if the program began with `F` that value in G21; None: such a move is refused.
    pub default_feed_mm_min: Option<f64>,
    /// Folders searched in order for `name.ngc` when `o<name> call` names a subroutine
    /// the program does not define (LinuxCNC's SUBROUTINE_PATH).
    pub subroutine_path: Vec<std::path::PathBuf>,
    /// Most iterations of one O-word loop before the program is refused as endless.
    pub max_loop_iterations: u64,
    /// The machine state the program may rely on (the machine file's `setup`): stored
    /// work offsets, G28/G30 positions, tool table, spin-up time. None: LinuxCNC's
    /// start-up state (all zero).
    pub setup: Option<Setup>,
}

impl Default for ParseOptions {
    fn default() -> Self {
        ParseOptions {
            start_mm: [0.0; 3],
            arc_tolerance_mm: 0.001,
            ignore_extra_axes: false,
            carry_extra_axes: false,
            g70_g71_units: false,
            default_feed_mm_min: None,
            subroutine_path: Vec::new(),
            max_loop_iterations: DEFAULT_MAX_LOOP_ITERATIONS,
            setup: None,
        }
    }
}

/// The default of [`ParseOptions::max_loop_iterations`].
pub const DEFAULT_MAX_LOOP_ITERATIONS: u64 = 10_000_000;

/// One thing the machine does, in program order.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// A straight move to `end_mm` (absolute, mm, after G20/G91 handling).
    /// Arcs arrive as many chords, each with the arc's line.
    Move {
        end_mm: [f64; 3],
        rapid: bool,
        /// Programmed feed in mm/s (F/60, inch converted); `f64::INFINITY` for rapid moves.
        feed_mm_s: f64,
        /// 1-based source line.
        line: usize,
    },
    /// `G4 P<seconds>` (LinuxCNC/grbl meaning: P in seconds).
    Dwell {
        seconds: f64,
        /// 1-based source line.
        line: usize,
    },
    /// M0/M1/M60 (pause), M2/M30 (program end; the rest of the file is ignored, as LinuxCNC does).
    Stop { kind: StopKind, line: usize },
    /// With [`ParseOptions::carry_extra_axes`]: the values the carried axes
    /// ([`CARRIED`], bit i of `axes` for `CARRIED[i]`, the axes the program named so far)
    /// reach at the end of the next [`Command::Move`], linearly along it; with `step`
    /// (a line that moves only carried axes), the values step to `end` where the
    /// machine is.
    Carry {
        end: [f64; 7],
        axes: u8,
        step: bool,
        line: usize,
    },
    /// G61/G61.1 (exact stop at every junction, `on` = true) or G64 (blending
    /// again, `on` = false). `tolerance_mm` is G64's P value in mm, if given.
    ExactStop {
        on: bool,
        tolerance_mm: Option<f64>,
        line: usize,
    },
}

/// Which stopping M code a [`Command::Stop`] came from (M60 is reported as M0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum StopKind {
    M0,
    M1,
    M2,
    M30,
}

/// Something the parser accepted but the user should know about.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    /// 1-based source line.
    pub line: usize,
    /// 1-based column of the word in its line, in characters (as in [`ParseError`]).
    pub column: usize,
    pub message: String,
}

/// A parsed program.
#[derive(Debug, Clone)]
pub struct Program {
    pub commands: Vec<Command>,
    pub warnings: Vec<Warning>,
    /// Number of source lines seen: up to and including the M2/M30 line when
    /// the program ends early, else all lines of the file.
    pub lines: usize,
}

/// Parses G-code bytes into commands. `file` only names the input in errors.
///
/// Line numbers are 1-based (see the module notes for what ends a line);
/// columns are 1-based character positions of a word's first character in its line.
/// Runs in time linear in the input and never panics.
pub fn parse(src: &[u8], file: &str, opts: &ParseOptions) -> Result<Program, ParseError> {
    check_options(file, opts)?;
    // A UTF-8 byte-order mark (Windows editors) is not part of line 1's columns.
    let src = src.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(src);
    let mut it = Interp::new(file, opts);
    let mut commands = Vec::new();
    let mut pos = 0;
    let mut line_no = 0;
    while pos < src.len() {
        let (end, next) = lex::next_line(src, pos);
        line_no += 1;
        if it.line(&src[pos..end], line_no, &mut commands)? == Flow::End
            || it.resume(&mut commands, usize::MAX)? == Flow::End
        {
            break;
        }
        pos = next;
    }
    if !it.ended {
        it.finish()?;
    }
    Ok(Program {
        commands,
        warnings: it.warnings,
        lines: line_no,
    })
}

/// Why a streamed program could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{0}")]
    Parse(#[from] ParseError),
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
}

/// [`parse`] over a reader, a chunk of lines at a time: the same lines, numbers, commands,
/// warnings and errors, without holding the program.
pub struct Reader<'a, R> {
    interp: Interp<'a>,
    src: R,
    /// The start of a line that the reader's buffer cut, completed from the next fill.
    carry: Vec<u8>,
    line_no: usize,
    started: bool,
    done: bool,
}

impl<'a, R: std::io::BufRead> Reader<'a, R> {
    pub fn new(src: R, file: &'a str, opts: &'a ParseOptions) -> Result<Self, ParseError> {
        check_options(file, opts)?;
        Ok(Reader {
            interp: Interp::new(file, opts),
            src,
            carry: Vec::with_capacity(256),
            line_no: 0,
            started: false,
            done: false,
        })
    }

    /// Reads lines until at least `min` commands are in `out` (appended) or the program
    /// ends; returns false once it has ended.
    pub fn read_into(&mut self, out: &mut Vec<Command>, min: usize) -> Result<bool, ReadError> {
        // Lines are read in place from the reader's buffer (no copy of each line); only
        // a line that the buffer's end cuts is gathered in `carry`. A piece of text up to
        // and including a `\n`, or a `\r` followed by another byte, always ends on a line
        // end, so such pieces are cut exactly as `parse` cuts the whole file.
        while !self.done && out.len() < min {
            if self.interp.has_kept() {
                if self.interp.resume(out, min)? == Flow::End {
                    self.done = true;
                }
                continue;
            }
            let buf = match self.src.fill_buf() {
                Ok(buf) => buf,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(ReadError::Io {
                        file: self.interp.file.to_string(),
                        source,
                    })
                }
            };
            if buf.is_empty() {
                // End of input: the last line has no line end.
                self.done = true;
                if !self.carry.is_empty() {
                    let carry = std::mem::take(&mut self.carry);
                    self.pieces(&carry, out)?;
                }
                if !self.interp.ended {
                    self.interp.finish()?;
                }
                break;
            }
            let mut pos = 0;
            while pos < buf.len() && !self.done && out.len() < min && !self.interp.has_kept() {
                let rest = &buf[pos..];
                let stop = lex::find_line_end(rest);
                match stop {
                    // The common case: a whole line ending in `\n`, nothing carried.
                    Some(k) if rest[k] == b'\n' && self.started && self.carry.is_empty() => {
                        self.line_no += 1;
                        if self.interp.line(&rest[..k], self.line_no, out)? == Flow::End {
                            self.done = true;
                        }
                        pos += k + 1;
                    }
                    _ => {
                        // The first line end from `stop` that is sure to be one: a `\n`, or
                        // a `\r` followed by another byte than `\n` (a `\r` at the end of
                        // the buffer may be the start of a `\r\n`), so that CR-only text
                        // is cut line by line too.
                        let nl = stop.and_then(|k| {
                            rest[k..]
                                .iter()
                                .enumerate()
                                .position(|(i, &b)| {
                                    b == b'\n'
                                        || (b == b'\r'
                                            && rest.get(k + i + 1).is_some_and(|&c| c != b'\n'))
                                })
                                .map(|j| k + j)
                        });
                        let Some(j) = nl else {
                            self.carry.extend_from_slice(rest);
                            pos = buf.len();
                            break;
                        };
                        if self.carry.is_empty() {
                            Self::piece(
                                &mut self.interp,
                                &mut self.line_no,
                                &mut self.started,
                                &mut self.done,
                                &rest[..=j],
                                out,
                            )?;
                        } else {
                            self.carry.extend_from_slice(&rest[..=j]);
                            let r = Self::piece(
                                &mut self.interp,
                                &mut self.line_no,
                                &mut self.started,
                                &mut self.done,
                                &self.carry,
                                out,
                            );
                            self.carry.clear();
                            r?;
                        }
                        pos += j + 1;
                    }
                }
            }
            self.src.consume(pos);
        }
        Ok(!self.done)
    }

    fn pieces(&mut self, text: &[u8], out: &mut Vec<Command>) -> Result<(), ParseError> {
        Self::piece(
            &mut self.interp,
            &mut self.line_no,
            &mut self.started,
            &mut self.done,
            text,
            out,
        )
    }

    /// Interprets a piece of text that ends with a line end or the input: its lines, as
    /// [`parse`] cuts them (the first piece may start with a byte-order mark).
    fn piece(
        interp: &mut Interp<'a>,
        line_no: &mut usize,
        started: &mut bool,
        done: &mut bool,
        mut text: &[u8],
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        if !*started {
            *started = true;
            text = text.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(text);
        }
        let mut pos = 0;
        while pos < text.len() {
            let (end, next) = lex::next_line(text, pos);
            *line_no += 1;
            if interp.line(&text[pos..end], *line_no, out)? == Flow::End
                || interp.resume(out, usize::MAX)? == Flow::End
            {
                *done = true;
                break;
            }
            pos = next;
        }
        Ok(())
    }

    /// The warnings so far (taken).
    pub fn take_warnings(&mut self) -> Vec<Warning> {
        std::mem::take(&mut self.interp.warnings)
    }

    /// Source lines seen so far.
    pub fn lines(&self) -> usize {
        self.line_no
    }
}

fn check_options(file: &str, opts: &ParseOptions) -> Result<(), ParseError> {
    let bad_option = |message: String| ParseError {
        file: file.to_string(),
        line: 0,
        column: 0,
        word: String::new(),
        message,
        source_line: String::new(),
    };
    if !(opts.arc_tolerance_mm.is_finite() && opts.arc_tolerance_mm > 0.0) {
        return Err(bad_option(format!(
            "arc tolerance must be a positive number of mm, got {}",
            opts.arc_tolerance_mm
        )));
    }
    if let Some(f) = opts
        .default_feed_mm_min
        .filter(|f| !(f.is_finite() && *f > 0.0))
    {
        return Err(bad_option(format!(
            "the default feed must be a positive number of mm/min, got {f}"
        )));
    }
    if opts.start_mm.iter().any(|v| !v.is_finite()) {
        return Err(bad_option(format!(
            "start position must be finite, got {:?}",
            opts.start_mm
        )));
    }
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Motion {
    Rapid,
    Linear,
    Cw,
    Ccw,
    /// G5 cubic spline.
    Cubic,
    /// G5.1 quadratic spline.
    Quadratic,
    /// A canned cycle (G73, G81–G89).
    Cycle(Cycle),
}

impl Motion {
    fn name(self) -> &'static str {
        match self {
            Motion::Rapid => "G0",
            Motion::Linear => "G1",
            Motion::Cw => "G2",
            Motion::Ccw => "G3",
            Motion::Cubic => "G5",
            Motion::Quadratic => "G5.1",
            Motion::Cycle(c) => c.name(),
        }
    }
}

/// How F is read (modal group 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FeedMode {
    /// G94: units per minute.
    PerMinute,
    /// G93: the move takes 1/F minutes.
    InverseTime,
    /// G95: units per spindle revolution.
    PerRev,
}

/// An accepted G code.
#[derive(Debug, Clone, Copy, PartialEq)]
enum G {
    Motion(Motion),
    CancelCycle,
    Dwell,
    Plane(Plane),
    Units {
        inch: bool,
    },
    CutterOff,
    /// G41/G41.1/G42/G42.1: accepted only with a zero radius.
    CutterOn(u32),
    LengthOn,
    /// G43.1: the axis words are the offsets.
    LengthDynamic,
    /// G43.2: adds a tool's offsets.
    LengthAdd,
    LengthOff,
    CoordSys(u32),
    ExactStop,
    Blend,
    Distance {
        incremental: bool,
    },
    ArcDistance {
        incremental: bool,
    },
    Feed(FeedMode),
    /// G92.
    Offset92,
    /// G92.1 (`clear` = true: offsets and parameters zeroed) and G92.2 (offsets off,
    /// parameters kept).
    Offset92Off {
        clear: bool,
    },
    /// G92.3: the offsets from the parameters.
    Offset92Restore,
    /// G10 (L1 L10 L2 L20).
    SetData,
    /// G28 (false) / G30 (true): to the stored position through an optional point.
    Home {
        g30: bool,
    },
    /// G28.1 / G30.1: store the current position.
    StoreHome {
        g30: bool,
    },
    /// G53: this block's positions are machine coordinates.
    MachineCoords,
    /// G98 (false: back to the initial level) / G99 (true: back to R).
    Retract {
        to_r: bool,
    },
    /// G97 (spindle in RPM).
    SpindleRpm,
    CancelRotation,
}

impl G {
    /// Modal group number (LinuxCNC's, 0 = non-modal) and its name for messages.
    fn group(self) -> (usize, &'static str) {
        match self {
            G::Dwell
            | G::Offset92
            | G::Offset92Off { .. }
            | G::Offset92Restore
            | G::SetData
            | G::Home { .. }
            | G::StoreHome { .. }
            | G::MachineCoords => (0, "0 (non-modal)"),
            G::Motion(_) => (1, "1 (motion)"),
            G::Plane(_) => (2, "2 (plane)"),
            G::Distance { .. } => (3, "3 (distance mode)"),
            G::ArcDistance { .. } => (4, "4 (arc distance mode)"),
            G::Feed(_) => (5, "5 (feed rate mode)"),
            G::Units { .. } => (6, "6 (units)"),
            G::CutterOff | G::CutterOn(_) => (7, "7 (cutter compensation)"),
            G::LengthOn | G::LengthDynamic | G::LengthAdd | G::LengthOff => {
                (8, "8 (tool length offset)")
            }
            G::Retract { .. } => (10, "10 (canned cycle return)"),
            G::CoordSys(_) => (12, "12 (coordinate system)"),
            G::ExactStop | G::Blend => (13, "13 (path control)"),
            G::SpindleRpm => (14, "14 (spindle speed mode)"),
            G::CancelRotation => (16, "16 (rotation)"),
            G::CancelCycle => (17, "1 (motion; G80)"),
        }
    }

    /// Non-modal codes that take the line's axis words for themselves.
    fn uses_axes(self) -> bool {
        matches!(
            self,
            G::Offset92 | G::SetData | G::Home { .. } | G::LengthDynamic
        )
    }
}

/// Spindle commands (modal group 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Spindle {
    Cw,
    Ccw,
    Off,
    /// M19: orient (a stop).
    Orient,
}

/// An accepted M code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum M {
    Stop(StopKind),
    Spindle(Spindle),
    ToolChange,
    /// M61 Q: set the tool number without a change.
    SetTool,
    Coolant,
    /// M48–M53: override switches.
    Override,
    /// M62–M65 (need P).
    Output,
    /// M66: wait on an input (a stop).
    WaitInput,
    /// M67/M68: analog output (E is the output number, Q the value).
    Analog,
    /// M70 save, M71 invalidate, M72 restore, M73 save with auto-restore (LinuxCNC) or a
    /// 3D printer's progress (with P or R).
    Modal(u32),
    /// M100–M199: a user program (a stop).
    User(u32),
    /// A 3D-printer code (temperatures, fans, extruder mode): no motion.
    Printer(u32),
    /// Another controller's non-motion code LinuxCNC does not know (accepted, warned).
    Foreign(u32),
}

impl M {
    fn group(self) -> (u32, &'static str) {
        match self {
            M::Stop(_) => (4, "4 (stopping)"),
            M::Spindle(_) => (7, "7 (spindle)"),
            M::ToolChange | M::SetTool => (6, "6 (tool change)"),
            M::Coolant => (8, "8 (coolant)"),
            M::Override => (9, "9 (overrides)"),
            M::Output | M::WaitInput | M::Analog => (5, "5 (input/output)"),
            M::Modal(_) => (10, "of modal state save/restore"),
            M::User(_) => (11, "10 (user-defined)"),
            M::Printer(code) => (1000 + code, "of 3D-printer codes"),
            M::Foreign(code) => (3000 + code, "of other controllers' codes"),
        }
    }
}

/// `G`/`M` number ×10 (`G91.1` → 911), if it is a plausible code number.
fn code10(v: f64) -> Option<u32> {
    let t = v * 10.0;
    let r = t.round();
    if (0.0..100_000.0).contains(&r) && (t - r).abs() < 1e-6 {
        Some(r as u32)
    } else {
        None
    }
}

/// A word's name for messages, formatted only when a message is written (no allocation
/// per word).
struct CodeName(char, u32);

impl std::fmt::Display for CodeName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (letter, code) = (self.0, self.1);
        if code % 10 == 0 {
            write!(f, "{letter}{}", code / 10)
        } else {
            write!(f, "{letter}{}.{}", code / 10, code % 10)
        }
    }
}

fn classify_g(code: u32) -> Result<G, String> {
    let name = CodeName('G', code);
    if let Some(c) = Cycle::from_code10(code) {
        return Ok(G::Motion(Motion::Cycle(c)));
    }
    Ok(match code {
        0 => G::Motion(Motion::Rapid),
        10 => G::Motion(Motion::Linear),
        20 => G::Motion(Motion::Cw),
        30 => G::Motion(Motion::Ccw),
        40 => G::Dwell,
        50 => G::Motion(Motion::Cubic),
        51 => G::Motion(Motion::Quadratic),
        100 => G::SetData,
        170 => G::Plane(Plane::Xy),
        180 => G::Plane(Plane::Zx),
        190 => G::Plane(Plane::Yz),
        200 => G::Units { inch: true },
        210 => G::Units { inch: false },
        280 => G::Home { g30: false },
        281 => G::StoreHome { g30: false },
        300 => G::Home { g30: true },
        301 => G::StoreHome { g30: true },
        400 => G::CutterOff,
        410 | 411 | 420 | 421 => G::CutterOn(code),
        430 => G::LengthOn,
        431 => G::LengthDynamic,
        432 => G::LengthAdd,
        490 => G::LengthOff,
        530 => G::MachineCoords,
        540 | 550 | 560 | 570 | 580 | 590 | 591 | 592 | 593 => G::CoordSys(code),
        610 | 611 => G::ExactStop,
        640 => G::Blend,
        690 => G::CancelRotation,
        800 => G::CancelCycle,
        900 => G::Distance { incremental: false },
        910 => G::Distance { incremental: true },
        901 => G::ArcDistance { incremental: false },
        911 => G::ArcDistance { incremental: true },
        920 => G::Offset92,
        921 => G::Offset92Off { clear: true },
        922 => G::Offset92Off { clear: false },
        923 => G::Offset92Restore,
        930 => G::Feed(FeedMode::InverseTime),
        940 => G::Feed(FeedMode::PerMinute),
        950 => G::Feed(FeedMode::PerRev),
        970 => G::SpindleRpm,
        980 => G::Retract { to_r: false },
        990 => G::Retract { to_r: true },
        330 | 331 | 760 | 740 | 840 => return Err(format!(
            "unsupported word {name} (spindle-synchronized motion: threading or tapping): its feed follows the spindle, which cornerplan does not model; remove it, or plan the program without the threading passes"
        )),
        70 | 80 => return Err(format!(
            "unsupported word {name} (lathe diameter/radius mode): cornerplan plans mills, routers and printers; remove it for a mill program"
        )),
        960 => return Err(
            "unsupported word G96 (constant surface speed, a lathe mode): the spindle speed would follow the X position; use G97 (RPM mode)".to_string()
        ),
        382..=385 => return Err(format!(
            "unsupported word {name} (probing): probe moves depend on the workpiece; remove them for planning"
        )),
        870 | 880 => return Err(format!(
            "unsupported word {name} (back boring / manual-retract boring cycle): it needs the spindle orientation and a manual retract; expand it into G0/G1 moves"
        )),
        710 => return Err(
            "unsupported word G71: in LinuxCNC G71 is a lathe roughing cycle; some other dialects (Heidenhain, Fagor, old Fanuc) use G71 to mean metric units - if so, read it as G21 with cornerplan --g70-g71-units, or replace it with G21".to_string()
        ),
        700 | 720 => return Err(format!(
            "unsupported word {name} (lathe cycle in LinuxCNC; metric/inch units in some other dialects): if units were meant, read G70 as G20 and G71 as G21 with cornerplan --g70-g71-units, or replace it with G20 or G21"
        )),
        52 | 53 => return Err(format!(
            "unsupported word {name} (NURBS motion): post-process the path as G1/G2/G3 or G5 splines"
        )),
        171 | 181 | 191 => return Err(format!(
            "unsupported word {name} (a UVW plane): cornerplan plans X Y Z; use G17, G18 or G19"
        )),
        _ => return Err(format!(
            "unsupported word {name}: cornerplan reads LinuxCNC's G codes except threading, probing, lathe modes and cutter radius compensation (see docs/gcode.md); remove it if it does not move the machine"
        )),
    })
}

fn classify_m(code: u32) -> Result<M, String> {
    let name = CodeName('M', code);
    Ok(match code {
        0 | 600 => M::Stop(StopKind::M0),
        10 => M::Stop(StopKind::M1),
        20 => M::Stop(StopKind::M2),
        300 => M::Stop(StopKind::M30),
        30 => M::Spindle(Spindle::Cw),
        40 => M::Spindle(Spindle::Ccw),
        50 => M::Spindle(Spindle::Off),
        190 => M::Spindle(Spindle::Orient),
        60 => M::ToolChange,
        610 => M::SetTool,
        70 | 80 | 90 => M::Coolant,
        480..=530 if code % 10 == 0 => M::Override,
        620 | 630 | 640 | 650 => M::Output,
        660 => M::WaitInput,
        670 | 680 => M::Analog,
        700 | 710 | 720 | 730 => M::Modal(code),
        820 | 830 | 840 | 1040 | 1060 | 1070 | 1090 | 1400 | 1900 => M::Printer(code),
        980 | 990 | 970 | 960 => return Err(format!(
            "unsupported word {name} (another controller's subprogram call/return): its moves live elsewhere; write the subprogram as a LinuxCNC O-word sub or expand it in the post-processor"
        )),
        1000..=1999 if code % 10 == 0 => M::User(code),
        _ if code % 10 == 0 => M::Foreign(code),
        _ => return Err(format!(
            "unknown M code {name}: M codes are whole numbers like M3 or M30"
        )),
    })
}

#[derive(Debug, PartialEq, Eq)]
enum Flow {
    Continue,
    End,
}

const NONE: usize = usize::MAX;

#[cfg(test)]
thread_local! {
    /// Tests turn the common-block shortcut off to compare it with the general path.
    static SIMPLE_BLOCKS: std::cell::Cell<bool> = const { std::cell::Cell::new(true) };
}

/// Runs `f` with [`Interp::simple_block`] off (general path only), for tests.
#[cfg(test)]
fn without_simple_blocks<T>(f: impl FnOnce() -> T) -> T {
    SIMPLE_BLOCKS.with(|on| on.set(false));
    let r = f();
    SIMPLE_BLOCKS.with(|on| on.set(true));
    r
}

fn slot_of(letter: u8) -> usize {
    usize::from(letter - b'A')
}

/// One line's words as the steps of [`Interp::block`] read them.
#[derive(Clone, Copy)]
struct LineWords<'a> {
    line: &'a [u8],
    no: usize,
    words: &'a [Word],
    /// Every letter's word index ([`NONE`]: absent).
    slot: &'a [usize; 26],
    /// X, Y, Z's word indices.
    axis_slots: [usize; 3],
    /// mm per program unit (25.4 in G20).
    unit: f64,
}

impl<'a> LineWords<'a> {
    fn new(line: &'a [u8], no: usize, words: &'a [Word], slot: &'a [usize; 26], unit: f64) -> Self {
        LineWords {
            line,
            no,
            words,
            slot,
            axis_slots: [
                slot[slot_of(b'X')],
                slot[slot_of(b'Y')],
                slot[slot_of(b'Z')],
            ],
            unit,
        }
    }

    fn word_at(&self, letter: u8) -> Option<Word> {
        let s = self.slot[slot_of(letter)];
        (s != NONE).then(|| self.words[s])
    }

    fn has_axes(&self) -> bool {
        self.axis_slots.iter().any(|&s| s != NONE)
    }
}

/// The codes of a line that decide what its words mean (word indices).
struct LineCodes {
    motion_word: Option<usize>,
    cancel_word: Option<usize>,
    dwell_word: Option<usize>,
    g53_word: Option<usize>,
    /// The motion mode in force after the line.
    effective: Option<Motion>,
    /// No other code (G10, G28, G92 …) takes the axis words.
    axes_for_motion: bool,
    arc_line: bool,
    spline_line: bool,
    cycle_line: bool,
}

/// A canned cycle's Z, R, Q and P words in force (mm; P in s).
struct CycleValues {
    z: f64,
    r: f64,
    q: f64,
    p: f64,
}

/// What every hole of a canned cycle is drilled with.
struct Holes {
    c: Cycle,
    lv: cycles::Levels,
    /// The level the first hole is reached at, when the tool starts above R.
    first_level: Option<f64>,
    repeats: usize,
    feed: f64,
}

/// A canned cycle's sticky word: as given (times `scale`), else the last cycle's when
/// the cycle goes on (`same`); None when neither.
fn sticky(word: Option<Word>, scale: f64, same: bool, last: f64) -> Option<f64> {
    match (word, same) {
        (Some(w), _) => Some(w.value * scale),
        (None, true) => Some(last),
        _ => None,
    }
}

/// The word index of the line's first G code that `pred` accepts.
fn first_g(gs: &[(G, usize)], pred: impl Fn(G) -> bool) -> Option<usize> {
    gs.iter().find(|(g, _)| pred(*g)).map(|&(_, k)| k)
}

/// The word index of the line's first M code that `pred` accepts.
fn first_m(ms: &[(M, usize)], pred: impl Fn(M) -> bool) -> Option<usize> {
    ms.iter().find(|(m, _)| pred(*m)).map(|&(_, k)| k)
}

/// The line's program stops (M0 M1 M2 M30 M60); M2 and M30 end the program.
fn stops(ms: &[(M, usize)], no: usize, out: &mut Vec<Command>) -> Flow {
    let mut ended = false;
    for &(m, _) in ms {
        if let M::Stop(kind) = m {
            out.push(Command::Stop { kind, line: no });
            ended |= matches!(kind, StopKind::M2 | StopKind::M30);
        }
    }
    if ended {
        Flow::End
    } else {
        Flow::Continue
    }
}

/// The modes M70 saves and M72 restores (LinuxCNC's list).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Modes {
    plane: Plane,
    inch: bool,
    incremental: bool,
    arc_incremental: bool,
    feed_mode: FeedMode,
    feed_mm_s: Option<f64>,
    feed_per_rev_mm: Option<f64>,
    spindle_rpm: Option<f64>,
    spindle: Spindle,
    retract_to_r: bool,
    /// G61 / G64 in force (exact stop, G64 P tolerance).
    path: (bool, Option<f64>),
}

/// The last canned cycle's words, kept for the next block of the same cycle (LinuxCNC's
/// sticky R, Z, P, Q), raw program values in mm (Z and R as written, incremental or not).
#[derive(Debug, Clone, Copy, Default)]
struct CycleWords {
    r: f64,
    z: f64,
    p: f64,
    q: f64,
    /// The initial level (program coordinate of the drill axis) since the cycles began;
    /// None after a non-cycle motion mode.
    initial: Option<f64>,
}

/// The interpreter's modal state and output.
struct Interp<'a> {
    file: &'a str,
    opts: &'a ParseOptions,
    /// Machine position, mm.
    pos: [f64; 3],
    motion: Option<Motion>,
    /// The motion mode was cancelled by G80 (for the message).
    cancelled: bool,
    /// Plane, units, distance modes, feed, spindle, retract and path modes.
    m: Modes,
    off: Offsets,
    /// Tool table: number and X, Z offsets (mm).
    tools: Vec<(u32, [f64; 2])>,
    /// The machine file gave a tool table.
    tool_table: bool,
    /// T word: the tool the next M6 loads.
    tool_selected: u32,
    /// Work offsets, G28/G30 positions known (from the machine file or set by the program).
    known_g5x: [bool; 9],
    known_g28: bool,
    known_g30: bool,
    known_g92: bool,
    warned_state: bool,
    warned_m: Vec<u32>,
    warned_arc_tol: bool,
    saved: Option<(Modes, usize)>,
    /// M73 inside a call: the state it saved and the call's depth, restored when that
    /// call returns (LinuxCNC's automatic restore at endsub/return).
    auto_restore: Vec<(usize, (Modes, usize))>,
    cycle: CycleWords,
    /// The second control point offset (P, Q) of the last G5, mm, for the next G5.
    last_g5: Option<[f64; 2]>,
    moved: bool,
    warnings: Vec<Warning>,
    words: Vec<Word>,
    scratch: Vec<u8>,
    gs: Vec<(G, usize)>,
    ms: Vec<(M, usize)>,
    warned_letter: [bool; 26],
    warned_g80: bool,
    /// A `$H` was warned about.
    warned_home: bool,
    warned_dollar: bool,
    /// Some line so far held more than blanks.
    seen_content: bool,
    /// The first non-blank line was `%`, so the next `%` ends the program.
    percent_open: bool,
    /// The parameters, made at the first line that uses them.
    params: Option<Box<expr::Params>>,
    /// O-word control flow, made at the first O-word.
    ctl: Option<Box<flow::Control>>,
    /// An M2/M30 (or closing `%`) ended the program.
    ended: bool,
    /// The carried axes (`--extra-axes carry`).
    carry: Option<Box<carry::Carry>>,
}

impl<'a> Interp<'a> {
    fn new(file: &'a str, opts: &'a ParseOptions) -> Self {
        let mut off = Offsets::default();
        let mut known_g5x = [false; 9];
        let (mut known_g28, mut known_g30) = (false, false);
        let mut tools = Vec::new();
        let mut tool_table = false;
        if let Some(s) = &opts.setup {
            for (name, p) in &s.g5x_offsets {
                if let Some(k) = WORK_SYSTEMS.iter().position(|n| n == name) {
                    off.g5x[k][..3].copy_from_slice(p);
                    known_g5x[k] = true;
                }
            }
            if let Some(p) = s.g28_mm {
                off.g28[..3].copy_from_slice(&p);
                known_g28 = true;
            }
            if let Some(p) = s.g30_mm {
                off.g30[..3].copy_from_slice(&p);
                known_g30 = true;
            }
            if let Some(t) = &s.tools {
                tool_table = true;
                tools = t.iter().map(|t| (t.t, [t.x_mm, t.z_mm])).collect();
            }
        }
        // G54 is in force at start: its offset is the origin of the output, known or not.
        known_g5x[0] = true;
        Interp {
            file,
            opts,
            pos: opts.start_mm,
            motion: None,
            cancelled: false,
            m: Modes {
                plane: Plane::Xy,
                inch: false,
                incremental: false,
                arc_incremental: true,
                feed_mode: FeedMode::PerMinute,
                feed_mm_s: opts.default_feed_mm_min.map(|f| f / 60.0),
                feed_per_rev_mm: None,
                spindle_rpm: None,
                spindle: Spindle::Off,
                retract_to_r: true,
                path: (false, None),
            },
            off,
            tools,
            tool_table,
            tool_selected: 0,
            known_g5x,
            known_g28,
            known_g30,
            known_g92: false,
            warned_state: false,
            warned_m: Vec::new(),
            warned_arc_tol: false,
            saved: None,
            auto_restore: Vec::new(),
            cycle: CycleWords::default(),
            last_g5: None,
            moved: false,
            warnings: Vec::new(),
            words: Vec::with_capacity(32),
            scratch: Vec::with_capacity(32),
            gs: Vec::with_capacity(8),
            ms: Vec::with_capacity(4),
            warned_letter: [false; 26],
            warned_g80: false,
            warned_dollar: false,
            warned_home: false,
            seen_content: false,
            percent_open: false,
            params: None,
            ctl: None,
            ended: false,
            carry: opts.carry_extra_axes.then(Box::default),
        }
    }

    /// Program coordinate 0 of X, Y, Z in machine coordinates.
    fn origin(&self) -> [f64; 3] {
        [self.off.origin(0), self.off.origin(1), self.off.origin(2)]
    }

    /// Warns, once per run, that the program reads machine state nobody set.
    fn rely(&mut self, no: usize, start: usize, what: String) {
        if self.warned_state {
            return;
        }
        self.warned_state = true;
        self.warn(
            no,
            start,
            format!(
                "the program relies on machine state it does not set: {what}; taken as LinuxCNC's start-up state (zero). Give the machine's values in the machine file's \"setup\" to plan the real machine (said once; later uses are not reported)"
            ),
        );
    }

    /// Warns once per code.
    fn warn_code(&mut self, no: usize, start: usize, code: u32, message: String) {
        if !self.warned_m.contains(&code) {
            self.warned_m.push(code);
            self.warn(no, start, message);
        }
    }

    fn set_path(&mut self, path: (bool, Option<f64>), no: usize, out: &mut Vec<Command>) {
        self.m.path = path;
        out.push(Command::ExactStop {
            on: path.0,
            tolerance_mm: path.1,
            line: no,
        });
    }

    /// The tool table's offsets (X, Z) of tool `t`: zero for tool 0 and, without a table,
    /// for every tool (with the warning); an error when a table is given without it.
    fn tool_offsets(&mut self, t: u32, no: usize, start: usize) -> Result<[f64; 2], String> {
        if t == 0 {
            return Ok([0.0; 2]);
        }
        if let Some(&(_, o)) = self.tools.iter().find(|(n, _)| *n == t) {
            return Ok(o);
        }
        if self.tool_table {
            return Err(format!(
                "tool {t} is not in the machine file's tool table (setup.tools): add it there or correct the tool number"
            ));
        }
        self.rely(no, start, format!("the length offset of tool {t}"));
        Ok([0.0; 2])
    }

    fn error_span(
        &self,
        line: &[u8],
        no: usize,
        start: usize,
        end: usize,
        message: String,
    ) -> ParseError {
        let start = start.min(line.len());
        let end = end.clamp(start, line.len());
        let word = error::escape_line(line[start..end].trim_ascii());
        let file = self.ctl.as_ref().and_then(|c| c.current_file());
        ParseError {
            file: file.unwrap_or(self.file).to_string(),
            line: no,
            column: error::char_column(line, start),
            word,
            message,
            source_line: error::escape_line(line),
        }
    }

    fn error_word(&self, line: &[u8], no: usize, w: &Word, message: String) -> ParseError {
        self.error_span(line, no, w.start, w.end, message)
    }

    fn warn(&mut self, no: usize, start: usize, message: String) {
        self.warnings.push(Warning {
            line: no,
            column: start + 1,
            message,
        });
    }

    /// Takes a line of the file: runs it, or keeps it for the control flow.
    fn line(&mut self, line: &[u8], no: usize, out: &mut Vec<Command>) -> Result<Flow, ParseError> {
        let o_word = line
            .iter()
            .find(|&&b| !matches!(b, b' ' | b'\t'))
            .is_some_and(|&b| b == b'o' || b == b'O');
        let step = match &mut self.ctl {
            None if !o_word => flow::Step::Run,
            ctl => {
                let opts = self.opts;
                let ctl = ctl.get_or_insert_with(|| {
                    Box::new(flow::Control::new(
                        self.file,
                        opts.subroutine_path.clone(),
                        opts.max_loop_iterations,
                    ))
                });
                if ctl.idle() && !o_word {
                    flow::Step::Run
                } else {
                    let r = ctl.file_line(line, no);
                    r.map_err(|e| self.error_span(line, no, e.start, e.end, e.message))?
                }
            }
        };
        self.step(step, line, no, out)
    }

    /// Runs kept lines (loop bodies, subroutines, lines read ahead) until `out` holds
    /// `min` commands or the next line is to come from the file.
    fn resume(&mut self, out: &mut Vec<Command>, min: usize) -> Result<Flow, ParseError> {
        while out.len() < min {
            let Some(ctl) = self.ctl.as_mut() else { break };
            let Some(l) = ctl.next_kept() else { break };
            let step = ctl
                .kept(&l.text, l.no)
                .map_err(|e| self.error_span(&l.text, l.no, e.start, e.end, e.message))?;
            if self.step(step, &l.text, l.no, out)? == Flow::End {
                return Ok(Flow::End);
            }
        }
        Ok(Flow::Continue)
    }

    fn has_kept(&self) -> bool {
        self.ctl.as_ref().is_some_and(|c| c.has_kept())
    }

    /// At the end of the file: an open loop, `if`, definition or unresolved call is an error.
    fn finish(&self) -> Result<(), ParseError> {
        let Some(ctl) = &self.ctl else { return Ok(()) };
        ctl.finish().map_err(|(line, message)| ParseError {
            file: self.file.to_string(),
            line,
            column: usize::from(line > 0),
            word: String::new(),
            message,
            source_line: String::new(),
        })
    }

    fn step(
        &mut self,
        step: flow::Step,
        line: &[u8],
        no: usize,
        out: &mut Vec<Command>,
    ) -> Result<Flow, ParseError> {
        let flow = match step {
            flow::Step::Skip => Flow::Continue,
            flow::Step::Run => self.run_line(line, no, out)?,
            flow::Step::OWord(o) => return self.o_word(&o, line, no, out),
            flow::Step::Enter(args) => {
                self.params
                    .get_or_insert_with(Default::default)
                    .enter(&args);
                Flow::Continue
            }
            flow::Step::Leave(value) => {
                let params = self.params.get_or_insert_with(Default::default);
                params.leave();
                params.set_named("_value", value.unwrap_or(0.0));
                params.set_named("_value_returned", f64::from(u8::from(value.is_some())));
                // The call just left saved its state with M73: it comes back now.
                let depth = self.ctl.as_ref().map_or(0, |c| c.depth());
                let mut state = None;
                while let Some(&(d, s)) = self.auto_restore.last() {
                    if d <= depth {
                        break;
                    }
                    self.auto_restore.pop();
                    if d == depth + 1 {
                        state = Some(s);
                    }
                }
                if let Some(s) = state {
                    self.restore(s, no, out);
                }
                Flow::Continue
            }
        };
        if flow == Flow::End {
            self.ended = true;
        }
        Ok(flow)
    }

    /// Runs an O-word line: its values are read with the parameters as they are now.
    fn o_word(
        &mut self,
        o: &flow::OLine,
        line: &[u8],
        no: usize,
        out: &mut Vec<Command>,
    ) -> Result<Flow, ParseError> {
        let Some(mut ctl) = self.ctl.take() else {
            return Ok(Flow::Continue);
        };
        let file = ctl.current_file().unwrap_or(self.file).to_string();
        let mut params = self.params.take().unwrap_or_default();
        let r = {
            let ctx = expr::Ctx {
                params: &mut params,
                machine: &*self,
            };
            let mut eval = |i: usize| {
                expr::value_at(line, i, &ctx).map_err(|e| flow::FlowError {
                    start: e.start,
                    end: e.end,
                    message: e.message,
                })
            };
            let r = ctl.run_oword(o, line, no, &mut eval);
            ctl.tidy();
            r
        };
        self.params = Some(params);
        self.ctl = Some(ctl);
        let step = r.map_err(|e| {
            let mut err = self.error_span(line, no, e.start, e.end, e.message);
            err.file = file;
            err
        })?;
        self.step(step, line, no, out)
    }

    fn run_line(
        &mut self,
        line: &[u8],
        no: usize,
        out: &mut Vec<Command>,
    ) -> Result<Flow, ParseError> {
        let warned = self.warnings.len();
        let body = line.trim_ascii_start();
        if body.first() == Some(&b'$') {
            self.seen_content = true;
            self.dollar(line, body, no, out);
            return Ok(Flow::Continue);
        }
        let mut words = std::mem::take(&mut self.words);
        let mut scratch = std::mem::take(&mut self.scratch);
        let lexed = if lex::lex_simple(line, &mut words) {
            Ok(LineKind::Words)
        } else {
            self.lex_general(line, no, &mut words, &mut scratch)
        };
        self.scratch = scratch;
        let first_content = !self.seen_content;
        if first_content && !line.trim_ascii().is_empty() {
            self.seen_content = true;
        }
        let result = match lexed {
            Err(e) => Err(self.error_span(line, no, e.start, e.end, e.message)),
            Ok(LineKind::Percent) if first_content => {
                self.percent_open = true;
                Ok(Flow::Continue)
            }
            Ok(LineKind::Percent) if self.percent_open => Ok(Flow::End),
            Ok(LineKind::Percent) => Ok(Flow::Continue),
            Ok(LineKind::Skip) => Ok(Flow::Continue),
            Ok(LineKind::Words) if words.is_empty() => Ok(Flow::Continue),
            Ok(LineKind::Words) => match self.simple_block(no, &words, out) {
                Some(flow) => Ok(flow),
                None => self.block(line, no, &words, out),
            },
        };
        self.words = words;
        // Warnings are written with byte columns; an editor counts characters.
        if !line.is_ascii() {
            for w in &mut self.warnings[warned..] {
                if w.line == no {
                    w.column = error::char_column(line, w.column - 1);
                }
            }
        }
        // A warning raised in a subroutine file names that file's line and column, and
        // sits at the main program's line that called it.
        if let Some(ctl) = self.ctl.as_ref().filter(|_| self.warnings.len() > warned) {
            if let Some(file) = ctl.current_file() {
                let at = ctl.main_call_line();
                for w in &mut self.warnings[warned..] {
                    w.message = format!("in {file}:{}:{}: {}", w.line, w.column, w.message);
                    w.line = at;
                }
            }
        }
        result
    }

    /// [`lex::lex_line`] with the parameters; then the line's assignments take effect and
    /// its message comments become notes (LinuxCNC's order: every value on the line is
    /// read first, then the parameters are set, then the messages shown, then the block
    /// executes).
    fn lex_general(
        &mut self,
        line: &[u8],
        no: usize,
        words: &mut Vec<Word>,
        scratch: &mut Vec<u8>,
    ) -> Result<LineKind, lex::LexError> {
        let mut params = self.params.take().unwrap_or_default();
        let mut ctx = expr::Ctx {
            params: &mut params,
            machine: &*self,
        };
        let lexed = lex::lex_line(line, words, scratch, &mut ctx);
        if lexed.is_ok() {
            params.commit(self);
            let messages = std::mem::take(&mut params.messages);
            for &(kind, start, end) in &messages {
                let text = &line[start..end];
                let text = match kind {
                    expr::MessageKind::Msg => String::from_utf8_lossy(text).into_owned(),
                    _ => expr::substitute(
                        text,
                        &expr::Ctx {
                            params: &mut params,
                            machine: &*self,
                        },
                    ),
                };
                // The column of the comment's '('.
                let open = line[..start].iter().rposition(|&b| b == b'(').unwrap_or(0);
                self.warn(no, open, format!("{}: {}", kind.name(), text.trim_start()));
            }
            params.messages = messages;
        }
        self.params = Some(params);
        lexed
    }

    /// A grbl `$` line: `$H` homes (at the start: the machine starts at home, the machine
    /// file's `setup.home_mm` or 0,0,0; later: a rapid there); others are skipped.
    fn dollar(&mut self, line: &[u8], body: &[u8], no: usize, out: &mut Vec<Command>) {
        let start = line.len() - body.len();
        let text = body
            .split(|&b| b == b';' || b == b'(')
            .next()
            .unwrap_or(body);
        if text.trim_ascii().eq_ignore_ascii_case(b"$H") {
            let home = self
                .opts
                .setup
                .as_ref()
                .and_then(|s| s.home_mm)
                .unwrap_or([0.0; 3]);
            if self.moved {
                self.push_move(home, true, f64::INFINITY, no, out);
            } else {
                self.pos = home;
            }
            if !self.warned_home {
                self.warned_home = true;
                self.warn(
                    no,
                    start,
                    format!(
                        "grbl $H (homing) is not a LinuxCNC word (LinuxCNC would refuse the program); taken as {} at home, {:?} mm (the machine file's setup.home_mm, else 0,0,0)",
                        if self.moved { "a rapid to" } else { "starting" },
                        home
                    ),
                );
            }
            return;
        }
        if !self.warned_dollar {
            self.warned_dollar = true;
            self.warn(
                no,
                start,
                format!(
                    "grbl setting or command {} skipped: `$` lines configure grbl and do not move the machine (said once)",
                    error::escape_line(text.trim_ascii())
                ),
            );
        }
    }

    /// The common block, interpreted without the general checks, none of which can fire
    /// on it: at most one G word, G0 or G1, and X Y Z F each at most once (N words
    /// ignored), with G0 or G1 in force after it. None, with nothing changed, when the
    /// block is not of that shape or would be refused: [`Interp::block`] then reads it
    /// and says why. Bit for bit what `block` does with such a block.
    #[inline]
    fn simple_block(&mut self, no: usize, words: &[Word], out: &mut Vec<Command>) -> Option<Flow> {
        #[cfg(test)]
        if !SIMPLE_BLOCKS.with(|on| on.get()) {
            return None;
        }
        self.simple_block_inner(no, words, out)
    }

    #[inline]
    fn simple_block_inner(
        &mut self,
        no: usize,
        words: &[Word],
        out: &mut Vec<Command>,
    ) -> Option<Flow> {
        let mut motion = self.motion;
        let mut g_word = false;
        let mut seen = 0u8;
        let mut axis = [None; 3];
        let mut f_word = None;
        for w in words {
            let bit = match w.letter {
                b'X' => 0,
                b'Y' => 1,
                b'Z' => 2,
                b'F' => 3,
                b'G' => 4,
                b'N' => continue,
                _ => return None,
            };
            if seen & (1 << bit) != 0 {
                return None;
            }
            seen |= 1 << bit;
            match bit {
                0..=2 => axis[bit] = Some(w.value),
                3 => f_word = Some(w.value),
                _ => {
                    g_word = true;
                    // Exactly 0 or 1; other spellings of G0/G1 (G00.0000001) take the
                    // general path, which rounds them the same way.
                    motion = Some(if w.value == 0.0 {
                        Motion::Rapid
                    } else if w.value == 1.0 {
                        Motion::Linear
                    } else {
                        return None;
                    });
                }
            }
        }
        if !matches!(motion, None | Some(Motion::Rapid | Motion::Linear))
            || self.m.feed_mode != FeedMode::PerMinute
        {
            return None;
        }
        let unit = if self.m.inch { 25.4 } else { 1.0 };
        let feed = match f_word {
            Some(f) if f < 0.0 => return None,
            Some(f) => Some(f * unit / 60.0),
            None => self.m.feed_mm_s,
        };
        let has_axes = axis.iter().any(Option::is_some);
        let mut end = self.pos;
        if has_axes {
            match motion {
                None => return None,
                Some(Motion::Linear) if !feed.is_some_and(|f| f > 0.0) => return None,
                _ => {}
            }
            for (k, v) in axis.iter().enumerate() {
                let Some(v) = v else { continue };
                let v = v * unit;
                end[k] = if self.m.incremental {
                    self.pos[k] + v
                } else {
                    v + self.off.origin(k)
                };
                if !end[k].is_finite() || end[k].abs() > lex::MAX_ABS {
                    return None;
                }
            }
        }
        // Accepted: now the state changes, in `block`'s order.
        self.m.feed_mm_s = feed;
        if g_word {
            self.motion = motion;
            self.cancelled = false;
            self.cycle.initial = None;
            self.last_g5 = None;
        }
        if has_axes {
            match motion {
                Some(Motion::Rapid) => self.push_move(end, true, f64::INFINITY, no, out),
                _ => self.push_move(end, false, feed.unwrap_or(0.0), no, out),
            }
        }
        Some(Flow::Continue)
    }

    /// Interprets one block, in LinuxCNC's order of execution: feed mode, feed, spindle
    /// speed, tool select, tool change, spindle, modal save/restore, user codes, dwell,
    /// plane, units, cutter compensation, tool length, coordinate system, path control,
    /// distance modes, retract mode, the non-modal codes (G10 G28 G30 G92 …), motion, stop.
    fn block(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        out: &mut Vec<Command>,
    ) -> Result<Flow, ParseError> {
        let mut gs = std::mem::take(&mut self.gs);
        let mut ms = std::mem::take(&mut self.ms);
        gs.clear();
        ms.clear();
        let (start, before) = (self.pos, out.len());
        let r = self.block_inner(line, no, words, &mut gs, &mut ms, out);
        if let (Ok(_), Some(c)) = (&r, self.carry.as_mut()) {
            let modes = carry::LineModes {
                incremental: self.m.incremental,
                inch: self.m.inch,
                distance_word: gs.iter().any(|(g, _)| matches!(g, G::Distance { .. })),
                e_mode: ms.iter().rev().find_map(|(m, _)| match m {
                    M::Printer(820) => Some(false),
                    M::Printer(830) => Some(true),
                    _ => None,
                }),
                g92: gs.iter().any(|(g, _)| matches!(g, G::Offset92)),
                g92_off: gs.iter().any(|(g, _)| matches!(g, G::Offset92Off { .. })),
            };
            c.finish_line(&modes, start, no, before, out);
        } else if let Some(c) = self.carry.as_mut() {
            c.words = [None; 7];
        }
        self.gs = gs;
        self.ms = ms;
        r
    }

    /// The G and M codes of a line (into `gs` and `ms`, with their word's index) and every
    /// other letter's word index (NONE: absent).
    fn classify_words(
        &self,
        line: &[u8],
        no: usize,
        words: &[Word],
        gs: &mut Vec<(G, usize)>,
        ms: &mut Vec<(M, usize)>,
    ) -> Result<[usize; 26], ParseError> {
        let mut slot = [NONE; 26];
        for (k, w) in words.iter().enumerate() {
            match w.letter {
                b'G' => {
                    let code = code10(w.value).ok_or_else(|| {
                        self.error_word(
                            line,
                            no,
                            w,
                            format!(
                                "unknown G code {}: G numbers are like G1 or G61.1",
                                lex::compact(&line[w.start..w.end])
                            ),
                        )
                    })?;
                    let g = match code {
                        700 | 710 if self.opts.g70_g71_units => G::Units { inch: code == 700 },
                        _ => classify_g(code).map_err(|m| self.error_word(line, no, w, m))?,
                    };
                    gs.push((g, k));
                }
                b'M' => {
                    let code = code10(w.value).ok_or_else(|| {
                        self.error_word(
                            line,
                            no,
                            w,
                            format!(
                                "unknown M code {}: M numbers are like M3 or M30",
                                lex::compact(&line[w.start..w.end])
                            ),
                        )
                    })?;
                    let m = classify_m(code).map_err(|m| self.error_word(line, no, w, m))?;
                    ms.push((m, k));
                }
                b'N' => {}
                letter => {
                    let s = slot_of(letter);
                    if slot[s] != NONE {
                        return Err(self.error_word(
                            line,
                            no,
                            w,
                            format!(
                                "letter {} repeated on one line ({} after {}): keep one of them",
                                letter as char,
                                lex::compact(&line[w.start..w.end]),
                                lex::compact(&line[words[slot[s]].start..words[slot[s]].end]),
                            ),
                        ));
                    }
                    slot[s] = k;
                }
            }
        }
        Ok(slot)
    }

    /// Axes the machine lacks (A B C U V W, and E unless it numbers a port of M66/M67/M68):
    /// carried, dropped with a warning, or an error; whether any word was taken out of
    /// `slot`.
    fn extra_axes(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        slot: &mut [usize; 26],
        e_is_port: bool,
    ) -> Result<bool, ParseError> {
        let mut dropped_extra = false;
        for &letter in b"ABCUVWE" {
            let s = slot_of(letter);
            if slot[s] == NONE || (letter == b'E' && e_is_port) {
                continue;
            }
            let w = words[slot[s]];
            let what = if letter == b'E' {
                "extruder axis E of a 3D printer"
            } else {
                "rotary or extra axis"
            };
            if let Some(c) = self.carry.as_mut() {
                c.words[carry::index(letter).expect("a carried axis")] = Some(w.value);
                slot[s] = NONE;
                dropped_extra = true;
                continue;
            }
            if !self.opts.ignore_extra_axes {
                // `X1e309` lexes as X1 E309: say so, since an exponent was likely meant.
                let k = slot[s];
                let glued = letter == b'E'
                    && k > 0
                    && words[k - 1].end == w.start
                    && w.start > 0
                    && (line[w.start - 1].is_ascii_digit() || line[w.start - 1] == b'.');
                let hint = if glued {
                    format!(
                        "; if {}{} was meant as one number: G-code numbers have no exponent, write it out in digits",
                        lex::compact(&line[words[k - 1].start..words[k - 1].end]),
                        lex::compact(&line[w.start..w.end]).to_ascii_lowercase()
                    )
                } else {
                    String::new()
                };
                return Err(self.error_word(
                    line,
                    no,
                    &w,
                    format!(
                        "unsupported word {} ({what}): cornerplan plans X Y Z only; carry the extra axes along as output columns (cornerplan --extra-axes carry) or drop these words (cornerplan --ignore-extra-axes){hint}",
                        lex::compact(&line[w.start..w.end])
                    ),
                ));
            }
            if !self.warned_letter[s] {
                self.warned_letter[s] = true;
                self.warn(
                    no,
                    w.start,
                    format!(
                        "{} words ({what}) are ignored from here on: the machine has X Y Z only",
                        letter as char
                    ),
                );
            }
            slot[s] = NONE;
            dropped_extra = true;
        }
        Ok(dropped_extra)
    }

    /// Two codes from one modal group on a line: the word indices of the first and the
    /// second, and the group's name.
    fn one_per_group(
        gs: &[(G, usize)],
        ms: &[(M, usize)],
    ) -> Result<(), (usize, usize, &'static str)> {
        let mut seen_g = [NONE; 18];
        for &(g, k) in gs.iter() {
            let (grp, gname) = g.group();
            if seen_g[grp] != NONE {
                return Err((seen_g[grp], k, gname));
            }
            seen_g[grp] = k;
        }
        for (i, &(m, k)) in ms.iter().enumerate() {
            let (grp, gname) = m.group();
            if let Some(&(_, k0)) = ms[..i].iter().find(|(m0, _)| m0.group().0 == grp) {
                return Err((k0, k, gname));
            }
        }
        Ok(())
    }

    /// "`first` and `second` on one line `why`", at the second word.
    fn on_one_line(
        &self,
        line: &[u8],
        no: usize,
        first: &Word,
        second: &Word,
        why: &str,
    ) -> ParseError {
        let text = |w: &Word| lex::compact(&line[w.start..w.end]);
        self.error_word(
            line,
            no,
            second,
            format!("{} and {} on one line {why}", text(first), text(second)),
        )
    }

    /// One block's steps, in LinuxCNC's order (see [`Interp::block`]).
    fn block_inner(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        gs: &mut Vec<(G, usize)>,
        ms: &mut Vec<(M, usize)>,
        out: &mut Vec<Command>,
    ) -> Result<Flow, ParseError> {
        let mut slot = self.classify_words(line, no, words, gs, ms)?;
        // M66/M67/M68 use E as an input/output number, not an axis.
        let e_is_port = first_m(ms, |m| matches!(m, M::WaitInput | M::Analog)).is_some();
        let dropped_extra = self.extra_axes(line, no, words, &mut slot, e_is_port)?;
        Self::one_per_group(gs, ms).map_err(|(first, w, gname)| {
            self.on_one_line(
                line,
                no,
                &words[first],
                &words[w],
                &format!("are both in modal group {gname}: keep one of them"),
            )
        })?;
        for &(g, _) in gs.iter() {
            if let G::Units { inch } = g {
                self.m.inch = inch;
            }
        }
        let unit = if self.m.inch { 25.4 } else { 1.0 };
        let l = LineWords::new(line, no, words, &slot, unit);
        let codes = self.line_codes(&l, gs)?;
        self.check_word_use(&l, &codes, gs, ms)?;
        self.feed_speed_tool(&l, gs)?;
        self.m_codes(&l, ms, out)?;
        self.dwell(&l, codes.dwell_word, out)?;
        self.modal_g_codes(&l, gs, out)?;
        self.non_modal_g_codes(&l, gs, dropped_extra, out)?;
        self.line_motion(&l, &codes, out)?;
        Ok(stops(ms, no, out))
    }

    /// The codes of a line that decide what its words mean; refuses an axis-word user
    /// (G10, G28, G92 …) beside a motion code when the line has axis words.
    fn line_codes(&self, l: &LineWords, gs: &[(G, usize)]) -> Result<LineCodes, ParseError> {
        let motion_word = first_g(gs, |g| matches!(g, G::Motion(_)));
        let cancel_word = first_g(gs, |g| g == G::CancelCycle);
        let axis_user = gs.iter().find(|(g, _)| g.uses_axes()).copied();
        let has_axes = l.has_axes();
        if let (Some((_, k)), Some(m)) = (axis_user, motion_word) {
            if has_axes {
                return Err(self.on_one_line(
                    l.line,
                    l.no,
                    &l.words[k],
                    &l.words[m],
                    "both use the axis words: put them on separate lines",
                ));
            }
        }
        let line_motion = motion_word.map(|k| match gs.iter().find(|(_, kk)| *kk == k) {
            Some((G::Motion(m), _)) => *m,
            _ => Motion::Linear,
        });
        let effective = match (line_motion, cancel_word) {
            (Some(m), _) => Some(m),
            (None, Some(_)) => None,
            (None, None) => self.motion,
        };
        let axes_for_motion = axis_user.is_none();
        Ok(LineCodes {
            motion_word,
            cancel_word,
            dwell_word: first_g(gs, |g| g == G::Dwell),
            g53_word: first_g(gs, |g| g == G::MachineCoords),
            effective,
            axes_for_motion,
            arc_line: matches!(effective, Some(Motion::Cw | Motion::Ccw)) && axes_for_motion,
            spline_line: matches!(effective, Some(Motion::Cubic | Motion::Quadratic))
                && axes_for_motion,
            cycle_line: matches!(effective, Some(Motion::Cycle(_))) && axes_for_motion && has_axes,
        })
    }

    /// Words that only make sense with certain codes (I J K R P Q L), and M62–M65's P.
    /// H (a tool length offset register) and D (a cutter radius register) select values
    /// that only G43 and G41/G42 use; without those they do nothing, and are accepted.
    fn check_word_use(
        &self,
        l: &LineWords,
        c: &LineCodes,
        gs: &[(G, usize)],
        ms: &[(M, usize)],
    ) -> Result<(), ParseError> {
        let has_m = |pred: fn(M) -> bool| first_m(ms, pred).is_some();
        let blend = first_g(gs, |g| g == G::Blend).is_some();
        let g10 = first_g(gs, |g| g == G::SetData).is_some();
        let printer = has_m(|m| matches!(m, M::Printer(_)));
        let other = has_m(|m| matches!(m, M::User(_) | M::Foreign(_)));
        let output = has_m(|m| matches!(m, M::Output | M::WaitInput | M::Analog | M::Override));
        let progress = has_m(|m| m == M::Modal(730))
            && (l.slot[slot_of(b'P')] != NONE || l.slot[slot_of(b'R')] != NONE);
        let p_ok = c.dwell_word.is_some()
            || blend
            || output
            || printer
            || other
            || progress
            || g10
            || c.spline_line
            || c.cycle_line
            || (c.arc_line && l.has_axes());
        let q_ok = blend
            || printer
            || other
            || output
            || c.spline_line
            || c.cycle_line
            || has_m(|m| m == M::SetTool);
        let r_ok = c.arc_line || printer || other || progress || c.cycle_line || g10;
        let l_ok = g10 || c.cycle_line || output || other;
        let ij_ok = c.arc_line || c.spline_line;
        let checks: [(u8, bool, &str); 7] = [
            (b'I', ij_ok, "I is an arc centre word: it needs G2 or G3 (or G5, G5.1)"),
            (b'J', ij_ok, "J is an arc centre word: it needs G2 or G3 (or G5, G5.1)"),
            (b'K', c.arc_line, "K is an arc centre word: it needs G2 or G3"),
            (b'R', r_ok, "R word with no code that uses it: R goes with G2/G3 (radius), canned cycles (retract level) and G10 L2"),
            (b'P', p_ok, "P word with no code that uses it: P goes with G4, G10, G64, G2/G3 (turns), G5, canned cycles (dwell) and M62-M66"),
            (b'Q', q_ok, "Q word with no code that uses it: Q goes with G64, G5, G73/G83 (peck), M61 and M66-M68"),
            (b'L', l_ok, "L word with no code that uses it: L goes with G10 and canned cycles (repeats)"),
        ];
        for (letter, ok, msg) in checks {
            let s = l.slot[slot_of(letter)];
            if s != NONE && !ok {
                return Err(self.error_word(l.line, l.no, &l.words[s], msg.to_string()));
            }
        }
        if let Some(&(_, k)) = ms.iter().find(|(m, _)| *m == M::Output) {
            if l.slot[slot_of(b'P')] == NONE {
                let code = lex::compact(&l.line[l.words[k].start..l.words[k].end]);
                return Err(self.error_word(
                    l.line,
                    l.no,
                    &l.words[k],
                    format!("{code} without P: write the output number, e.g. {code} P1"),
                ));
            }
        }
        Ok(())
    }

    /// Feed mode, then feed (F), spindle speed (S) and tool select (T).
    fn feed_speed_tool(&mut self, l: &LineWords, gs: &[(G, usize)]) -> Result<(), ParseError> {
        for &(g, _) in gs.iter() {
            if let G::Feed(mode) = g {
                if mode != self.m.feed_mode && mode == FeedMode::InverseTime {
                    // LinuxCNC: entering G93 sets the feed rate to 0.
                    self.m.feed_mm_s = None;
                }
                self.m.feed_mode = mode;
            }
        }
        if let Some(w) = l.word_at(b'F') {
            if w.value < 0.0 {
                return Err(self.error_word(
                    l.line,
                    l.no,
                    &w,
                    "negative feed rate: F is a speed in units per minute and must be positive"
                        .to_string(),
                ));
            }
            match self.m.feed_mode {
                FeedMode::PerMinute => self.m.feed_mm_s = Some(w.value * l.unit / 60.0),
                FeedMode::PerRev => self.m.feed_per_rev_mm = Some(w.value * l.unit),
                FeedMode::InverseTime => {}
            }
        }
        if let Some(w) = l.word_at(b'S') {
            if w.value < 0.0 {
                return Err(self.error_word(
                    l.line,
                    l.no,
                    &w,
                    "negative spindle speed: S is in revolutions per minute and must be 0 or more"
                        .to_string(),
                ));
            }
            self.m.spindle_rpm = Some(w.value);
        }
        if let Some(w) = l.word_at(b'T') {
            if w.value < 0.0 || w.value.fract() != 0.0 || w.value > 1e6 {
                return Err(self.error_word(
                    l.line,
                    l.no,
                    &w,
                    "T (tool number) must be a whole number, 0 or more".to_string(),
                ));
            }
            self.tool_selected = w.value as u32;
        }
        Ok(())
    }

    /// The M codes before motion: tool change, spindle, modal state, user codes.
    fn m_codes(
        &mut self,
        l: &LineWords,
        ms: &[(M, usize)],
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let no = l.no;
        let stop = |out: &mut Vec<Command>, seconds| out.push(Command::Dwell { seconds, line: no });
        for &(m, k) in ms.iter() {
            let w = l.words[k];
            match m {
                M::ToolChange => {
                    self.off.tool_number = self.tool_selected;
                    stop(out, 0.0);
                }
                M::SetTool => {
                    let Some(q) = l
                        .word_at(b'Q')
                        .filter(|q| q.value >= 0.0 && q.value.fract() == 0.0)
                    else {
                        return Err(self.error_word(
                            l.line,
                            no,
                            &w,
                            "M61 needs Q, the tool number now in the spindle (a whole number, 0 or more)".to_string(),
                        ));
                    };
                    self.off.tool_number = q.value as u32;
                }
                M::Spindle(s) => {
                    let starts = matches!(s, Spindle::Cw | Spindle::Ccw) && s != self.m.spindle;
                    if s != Spindle::Orient {
                        self.m.spindle = s;
                    }
                    let spin_up = self.opts.setup.as_ref().and_then(|s| s.spin_up_s);
                    stop(out, if starts { spin_up.unwrap_or(0.0) } else { 0.0 });
                }
                M::WaitInput => stop(out, 0.0),
                M::Modal(code) => self.modal_state(l, code, &w, out)?,
                M::User(code) => {
                    self.warn_code(
                        no,
                        w.start,
                        code,
                        format!(
                            "{} is a user-defined M code: it runs a program cornerplan cannot see, taken as a stop with no motion",
                            CodeName('M', code)
                        ),
                    );
                    stop(out, 0.0);
                }
                M::Foreign(code) => self.warn_code(
                    no,
                    w.start,
                    code,
                    format!(
                        "{} is not a LinuxCNC code (LinuxCNC would refuse the program); other controllers use it for functions that do not move the machine, so it is taken as doing nothing",
                        CodeName('M', code)
                    ),
                ),
                // Carried, E's absolute/relative mode is read (`carry`), not ignored.
                M::Printer(820 | 830) if self.carry.is_some() => {}
                M::Printer(code) => self.warn_code(
                    no,
                    w.start,
                    code,
                    format!(
                        "{} is a 3D printer's code (temperature, fan or extruder mode), not a LinuxCNC code (LinuxCNC would refuse the program); it does not move the machine, so it is taken as doing nothing",
                        CodeName('M', code)
                    ),
                ),
                M::Stop(_) | M::Coolant | M::Override | M::Output | M::Analog => {}
            }
        }
        Ok(())
    }

    /// M70 (save the modal state), M73 (save it, restored when the subroutine returns),
    /// M71 (forget it), M72 (restore it); `code` is ten times the M number.
    fn modal_state(
        &mut self,
        l: &LineWords,
        code: u32,
        w: &Word,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        match code {
            700 => self.saved = Some((self.m, self.off.active)),
            730 => {
                let state = (self.m, self.off.active);
                self.saved = Some(state);
                let depth = self.ctl.as_ref().map_or(0, |c| c.depth());
                if depth > 0 {
                    self.auto_restore.retain(|(d, _)| *d < depth);
                    self.auto_restore.push((depth, state));
                }
            }
            710 => self.saved = None,
            _ => {
                let Some(s) = self.saved else {
                    return Err(self.error_word(
                        l.line,
                        l.no,
                        w,
                        "M72 without saved modal state: save it with M70 (or M73) first"
                            .to_string(),
                    ));
                };
                self.restore(s, l.no, out);
            }
        }
        Ok(())
    }

    /// G4 P: a dwell of P seconds.
    fn dwell(
        &self,
        l: &LineWords,
        dwell_word: Option<usize>,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let Some(k) = dwell_word else {
            return Ok(());
        };
        let p = l.slot[slot_of(b'P')];
        if p == NONE {
            return Err(self.error_word(
                l.line,
                l.no,
                &l.words[k],
                "G4 without P: write the dwell time in seconds, e.g. G4 P0.5".to_string(),
            ));
        }
        let seconds = l.words[p].value;
        if seconds < 0.0 {
            return Err(self.error_word(
                l.line,
                l.no,
                &l.words[p],
                "negative dwell time: G4 P is in seconds and must be 0 or more".to_string(),
            ));
        }
        out.push(Command::Dwell {
            seconds,
            line: l.no,
        });
        Ok(())
    }

    /// The modal G codes: plane, cutter compensation, tool length, coordinate system,
    /// path control, distance modes, retract mode.
    fn modal_g_codes(
        &mut self,
        l: &LineWords,
        gs: &[(G, usize)],
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let no = l.no;
        for &(g, k) in gs.iter() {
            let w = l.words[k];
            match g {
                G::Plane(pl) => self.m.plane = pl,
                G::CancelRotation => self.warn_code(
                    no,
                    w.start,
                    10_000 + 690,
                    "G69 (cancel coordinate rotation, a Fanuc code) is not a LinuxCNC code (LinuxCNC would refuse the program); rotation is never on here, so it is taken as doing nothing".to_string(),
                ),
                G::CutterOn(code) => {
                    let zero = l.word_at(b'D').is_some_and(|d| d.value == 0.0);
                    if !zero {
                        return Err(self.error_word(
                            l.line,
                            no,
                            &w,
                            format!(
                                "unsupported word {} (cutter radius compensation): cornerplan plans the tool-centre path; post-process with compensation off (G40), or give D0 (radius 0)",
                                CodeName('G', code)
                            ),
                        ));
                    }
                }
                G::LengthOn | G::LengthAdd => self.tool_length(l, g, &w)?,
                G::LengthDynamic => {
                    self.off.tool = [0.0; offsets::AXES];
                    for (axis, &s) in l.axis_slots.iter().enumerate() {
                        if s != NONE {
                            self.off.tool[axis] = l.words[s].value * l.unit;
                        }
                    }
                }
                G::LengthOff => self.off.tool = [0.0; offsets::AXES],
                G::CoordSys(c) => {
                    let k = Offsets::system_index(c).expect("a work system code");
                    if !self.known_g5x[k] {
                        self.rely(no, w.start, format!("the {} work offset", CodeName('G', c)));
                    }
                    self.off.active = k;
                }
                G::ExactStop => self.set_path((true, None), no, out),
                G::Blend => {
                    let tolerance_mm = self.blend_tolerance(l)?;
                    self.set_path((false, tolerance_mm), no, out);
                }
                G::Distance { incremental } => self.m.incremental = incremental,
                G::ArcDistance { incremental } => self.m.arc_incremental = incremental,
                G::Retract { to_r } => self.m.retract_to_r = to_r,
                _ => {}
            }
        }
        Ok(())
    }

    /// G43 / G43.2: the tool length offset of H's tool (or the tool in the spindle),
    /// replacing (G43) or added to (G43.2) the one in force.
    fn tool_length(&mut self, l: &LineWords, g: G, w: &Word) -> Result<(), ParseError> {
        let t = match l.word_at(b'H') {
            Some(h) if h.value < 0.0 || h.value.fract() != 0.0 => {
                return Err(self.error_word(
                    l.line,
                    l.no,
                    &h,
                    "H (tool number of the length offset) must be a whole number, 0 or more"
                        .to_string(),
                ))
            }
            Some(h) => h.value as u32,
            None => self.off.tool_number,
        };
        let o = self
            .tool_offsets(t, l.no, w.start)
            .map_err(|m| self.error_word(l.line, l.no, w, m))?;
        if g == G::LengthOn {
            self.off.tool = [0.0; offsets::AXES];
        }
        self.off.tool[0] += o[0];
        self.off.tool[2] += o[1];
        Ok(())
    }

    /// G64's P: the corner tolerance in mm (None without P).
    fn blend_tolerance(&self, l: &LineWords) -> Result<Option<f64>, ParseError> {
        let Some(w) = l.word_at(b'P') else {
            return Ok(None);
        };
        if w.value < 0.0 {
            return Err(self.error_word(
                l.line,
                l.no,
                &w,
                "negative G64 tolerance: P is a distance and must be 0 or more".to_string(),
            ));
        }
        Ok(Some(w.value * l.unit))
    }

    /// The non-modal codes: G10, G92 and its kin, G28.1/G30.1, G28/G30.
    fn non_modal_g_codes(
        &mut self,
        l: &LineWords,
        gs: &[(G, usize)],
        dropped_extra: bool,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        for &(g, k) in gs.iter() {
            let w = l.words[k];
            match g {
                G::SetData => self.g10(l, k)?,
                G::Offset92 => self.offset92(l, &w, dropped_extra)?,
                G::Offset92Off { clear } => {
                    if clear {
                        self.off.g92 = [0.0; offsets::AXES];
                        self.known_g92 = true;
                    }
                    self.off.g92_on = false;
                }
                G::Offset92Restore => {
                    if !self.known_g92 {
                        self.rely(
                            l.no,
                            w.start,
                            "the G92 offset that G92.3 restores".to_string(),
                        );
                    }
                    self.off.g92_on = true;
                }
                G::StoreHome { g30 } => {
                    let stored = if g30 {
                        &mut self.off.g30
                    } else {
                        &mut self.off.g28
                    };
                    stored[..3].copy_from_slice(&self.pos);
                    if g30 {
                        self.known_g30 = true;
                    } else {
                        self.known_g28 = true;
                    }
                }
                G::Home { g30 } => self.home(l, &w, g30, out)?,
                _ => {}
            }
        }
        Ok(())
    }

    /// G92: the offset that gives the current position the coordinates of the axis
    /// words. Without them an error, unless the line's only axis words were dropped
    /// extra axes (A, B, C …).
    fn offset92(&mut self, l: &LineWords, w: &Word, dropped_extra: bool) -> Result<(), ParseError> {
        if !l.has_axes() {
            if dropped_extra {
                return Ok(());
            }
            return Err(self.error_word(
                l.line,
                l.no,
                w,
                "G92 without axis words: write the coordinates the current position is to have, e.g. G92 X0 Y0".to_string(),
            ));
        }
        for (axis, &s) in l.axis_slots.iter().enumerate() {
            let active = if self.off.g92_on {
                self.off.g92[axis]
            } else {
                0.0
            };
            self.off.g92[axis] = if s == NONE {
                active
            } else {
                self.pos[axis]
                    - self.off.g5x[self.off.active][axis]
                    - self.off.tool[axis]
                    - l.words[s].value * l.unit
            };
        }
        self.off.g92_on = true;
        self.known_g92 = true;
        Ok(())
    }

    /// G28 / G30: through the point the axis words give (program coordinates), then the
    /// named axes (all when none is named) to the stored position.
    fn home(
        &mut self,
        l: &LineWords,
        w: &Word,
        g30: bool,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let known = if g30 { self.known_g30 } else { self.known_g28 };
        if !known {
            self.rely(
                l.no,
                w.start,
                format!("the {} position", if g30 { "G30" } else { "G28" }),
            );
        }
        let via = self
            .targets(l.axis_slots, l.words, l.unit, false)
            .map_err(|s| self.out_of_range(l.line, l.no, &l.words[s]))?;
        self.push_move(via, true, f64::INFINITY, l.no, out);
        let stored = if g30 { self.off.g30 } else { self.off.g28 };
        let mut end = self.pos;
        for (axis, &s) in l.axis_slots.iter().enumerate() {
            if s != NONE || !l.has_axes() {
                end[axis] = stored[axis];
            }
        }
        self.push_move(end, true, f64::INFINITY, l.no, out);
        Ok(())
    }

    /// The motion mode the line leaves in force, then its motion (G53 checked).
    fn line_motion(
        &mut self,
        l: &LineWords,
        c: &LineCodes,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let prev_motion = self.motion;
        self.set_motion_mode(l, c);
        if let Some(k) = c.g53_word {
            self.check_g53(l, c, k)?;
        }
        if !c.axes_for_motion {
            return Ok(());
        }
        if l.has_axes() {
            return self.motion_block(
                l.line,
                l.no,
                l.words,
                l.slot,
                l.axis_slots,
                c.motion_word,
                prev_motion,
                c.g53_word.is_some(),
                l.unit,
                out,
            );
        }
        if c.arc_line || c.spline_line {
            let centre_word = [b'I', b'J', b'K', b'R']
                .iter()
                .map(|&letter| l.slot[slot_of(letter)])
                .find(|&s| s != NONE);
            if let Some(s) = centre_word {
                return Err(self.error_word(
                    l.line,
                    l.no,
                    &l.words[s],
                    format!(
                        "{} with no end point: add the end-point words of the {} plane (equal to the start for a full circle)",
                        if c.arc_line { "arc" } else { "spline" },
                        self.m.plane.name()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// G80 and the motion codes: the motion mode in force from this line on.
    fn set_motion_mode(&mut self, l: &LineWords, c: &LineCodes) {
        if c.cancel_word.is_some() {
            if let (Some(k), false) = (c.motion_word, self.warned_g80) {
                self.warned_g80 = true;
                let w = &l.words[k];
                let code = lex::compact(&l.line[w.start..w.end]);
                self.warn(
                    l.no,
                    w.start,
                    format!(
                        "G80 and {code} on one line, both of modal group 1: taken as G80 (cancel canned cycle) then {code}, as LinuxCNC does; write them on separate lines to make the order plain",
                    ),
                );
            }
            self.cancelled = c.motion_word.is_none();
        }
        if c.motion_word.is_some() || c.cancel_word.is_some() {
            self.motion = c.effective;
            if c.motion_word.is_some() {
                self.cancelled = false;
            }
            if !matches!(c.effective, Some(Motion::Cycle(_))) {
                self.cycle.initial = None;
            }
            if c.effective != Some(Motion::Cubic) {
                self.last_g5 = None;
            }
        }
    }

    /// G53 (word `k`) moves in machine coordinates, with G0 or G1, absolute.
    fn check_g53(&self, l: &LineWords, c: &LineCodes, k: usize) -> Result<(), ParseError> {
        if !matches!(c.effective, Some(Motion::Rapid | Motion::Linear)) || !l.has_axes() {
            return Err(self.error_word(
                l.line,
                l.no,
                &l.words[k],
                "G53 needs G0 or G1 and axis words: it moves in machine coordinates for this line only, e.g. G53 G0 Z0".to_string(),
            ));
        }
        if self.m.incremental {
            return Err(self.error_word(
                l.line,
                l.no,
                &l.words[k],
                "G53 in incremental mode (G91): machine coordinates are absolute; switch to G90 for this line".to_string(),
            ));
        }
        Ok(())
    }

    /// M72: the saved modes back.
    fn restore(&mut self, (modes, system): (Modes, usize), no: usize, out: &mut Vec<Command>) {
        let path = self.m.path;
        self.m = modes;
        self.off.active = system;
        if modes.path != path {
            self.set_path(modes.path, no, out);
        }
    }

    fn out_of_range(&self, line: &[u8], no: usize, w: &Word) -> ParseError {
        self.error_word(
            line,
            no,
            w,
            "position out of range: the move would end more than 1e9 mm from the origin"
                .to_string(),
        )
    }

    /// The machine position the axis words name: program coordinates in G90 (machine ones
    /// when `machine`, for G53), increments in G91; axes without a word stay. Err: the slot
    /// of a word whose position is out of range.
    fn targets(
        &self,
        axis_slots: [usize; 3],
        words: &[Word],
        unit: f64,
        machine: bool,
    ) -> Result<[f64; 3], usize> {
        let mut end = self.pos;
        for (axis, &s) in axis_slots.iter().enumerate() {
            if s == NONE {
                continue;
            }
            let v = words[s].value * unit;
            end[axis] = if machine {
                v
            } else if self.m.incremental {
                self.pos[axis] + v
            } else {
                v + self.off.origin(axis)
            };
            if !end[axis].is_finite() || end[axis].abs() > lex::MAX_ABS {
                return Err(s);
            }
        }
        Ok(end)
    }

    /// G10: L2 / L20 set a work offset (P0 = the active system), L1 / L10 a tool's offsets.
    fn g10(&mut self, l: &LineWords, k: usize) -> Result<(), ParseError> {
        let (line, no) = (l.line, l.no);
        let g = &l.words[k];
        let Some(lw) = l.word_at(b'L') else {
            return Err(self.error_word(
                line,
                no,
                g,
                "G10 without L: write L2 or L20 (work offsets) or L1 or L10 (tool table)"
                    .to_string(),
            ));
        };
        let Some(p) = l.word_at(b'P') else {
            return Err(self.error_word(
                line,
                no,
                g,
                "G10 without P: write the coordinate system (P1 = G54 … P9 = G59.3, P0 = the active one) or the tool number".to_string(),
            ));
        };
        match lw.value {
            v if v == 2.0 || v == 20.0 => self.g10_work_offset(l, v == 2.0, &p),
            v if v == 1.0 || v == 10.0 => self.g10_tool(l, v == 1.0, &p),
            _ => Err(self.error_word(
                line,
                no,
                &lw,
                "G10 L must be 1 or 10 (tool table) or 2 or 20 (work offsets); L11 and the lathe forms are not supported".to_string(),
            )),
        }
    }

    /// G10 L2 (`given`: the offset as written) / L20 (the offset that makes the current
    /// position the axis words): work system P's offsets.
    fn g10_work_offset(&mut self, l: &LineWords, given: bool, p: &Word) -> Result<(), ParseError> {
        let whole = p.value >= 0.0 && p.value.fract() == 0.0;
        if !whole || p.value > 9.0 {
            return Err(self.error_word(
                l.line,
                l.no,
                p,
                "G10 L2/L20 P must be a coordinate system number from 0 (the active one) to 9 (G59.3)".to_string(),
            ));
        }
        if let Some(r) = l.word_at(b'R').filter(|r| r.value != 0.0) {
            return Err(self.error_word(
                l.line,
                l.no,
                &r,
                "G10 L2 R (coordinate system rotation) is not supported: cornerplan keeps the axes unrotated; remove R or post-process the rotation".to_string(),
            ));
        }
        let sys = if p.value == 0.0 {
            self.off.active
        } else {
            p.value as usize - 1
        };
        for (axis, &s) in l.axis_slots.iter().enumerate() {
            if s == NONE {
                continue;
            }
            let v = l.words[s].value * l.unit;
            self.off.g5x[sys][axis] = if given {
                v
            } else {
                let g92 = if self.off.g92_on {
                    self.off.g92[axis]
                } else {
                    0.0
                };
                self.pos[axis] - g92 - self.off.tool[axis] - v
            };
        }
        self.known_g5x[sys] = true;
        Ok(())
    }

    /// G10 L1 (`given`: the offsets as written) / L10 (those that make the current
    /// position the axis words): tool P's X and Z offsets in the tool table.
    fn g10_tool(&mut self, l: &LineWords, given: bool, p: &Word) -> Result<(), ParseError> {
        let whole = p.value >= 0.0 && p.value.fract() == 0.0;
        if !whole || p.value == 0.0 || p.value > 1e6 {
            return Err(self.error_word(
                l.line,
                l.no,
                p,
                "G10 L1/L10 P must be a tool number, 1 or more".to_string(),
            ));
        }
        let t = p.value as u32;
        let i = match self.tools.iter().position(|(n, _)| *n == t) {
            Some(i) => i,
            None => {
                self.tools.push((t, [0.0; 2]));
                self.tools.len() - 1
            }
        };
        for (axis, col) in [(0, 0), (2, 1)] {
            let s = l.axis_slots[axis];
            if s == NONE {
                continue;
            }
            let v = l.words[s].value * l.unit;
            self.tools[i].1[col] = if given {
                v
            } else {
                let g92 = if self.off.g92_on {
                    self.off.g92[axis]
                } else {
                    0.0
                };
                self.pos[axis] - self.off.g5x[self.off.active][axis] - g92 - v
            };
        }
        Ok(())
    }

    /// The feed of a cutting move of `length_mm` (G94 F, G93 inverse time, G95 per
    /// revolution), or why there is none.
    fn feed(&self, name: &str, length_mm: f64, f_word: Option<f64>) -> Result<f64, String> {
        match self.m.feed_mode {
            FeedMode::PerMinute => match self.m.feed_mm_s {
                None => Err(format!("{name} move without a feed rate: add an F word (units per minute, e.g. F600) on this line or before it, or give the feed of moves before any F with cornerplan --default-feed MM_PER_MIN")),
                Some(f) if f <= 0.0 => Err(format!("{name} move at feed rate F0: set a positive F (units per minute) on this line or before it")),
                Some(f) => Ok(f),
            },
            FeedMode::InverseTime => match f_word {
                Some(f) if f > 0.0 => Ok(length_mm * f / 60.0),
                _ => Err(format!("{name} move in inverse-time mode (G93) without a positive F on its line: F is 1/minutes for this move, e.g. F2 for 30 s")),
            },
            FeedMode::PerRev => match (self.m.feed_per_rev_mm, self.m.spindle_rpm) {
                (None, _) | (Some(0.0), _) => Err(format!("{name} move in feed-per-revolution mode (G95) without a positive F (units per revolution)")),
                (_, None) | (_, Some(0.0)) => Err(format!("{name} move in feed-per-revolution mode (G95) with no spindle speed: give S (revolutions per minute) before it, or use G94")),
                (Some(f), Some(s)) => Ok(f * s / 60.0),
            },
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn motion_block(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        slot: &[usize; 26],
        axis_slots: [usize; 3],
        motion_word: Option<usize>,
        prev_motion: Option<Motion>,
        machine: bool,
        unit: f64,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let first_axis = axis_slots.iter().copied().filter(|&s| s != NONE).min();
        let blame = motion_word.or(first_axis).unwrap_or(0);
        let Some(motion) = self.motion else {
            let why = if self.cancelled {
                "axis words after G80 cancelled the motion mode: add G0 or G1 to this line"
            } else {
                "axis words with no motion mode in force: add G0 or G1 to this line (LinuxCNC starts with none)"
            };
            return Err(self.error_word(line, no, &words[blame], why.to_string()));
        };
        if let Motion::Cycle(c) = motion {
            return self.cycle_block(
                line,
                no,
                words,
                slot,
                blame,
                c,
                prev_motion == Some(motion),
                unit,
                out,
            );
        }
        let end = self
            .targets(axis_slots, words, unit, machine)
            .map_err(|s| self.out_of_range(line, no, &words[s]))?;
        if motion == Motion::Rapid {
            self.push_move(end, true, f64::INFINITY, no, out);
            return Ok(());
        }
        let f_word = {
            let s = slot[slot_of(b'F')];
            (s != NONE).then(|| words[s].value)
        };
        let name = motion.name();
        if motion == Motion::Linear {
            let length = norm3(end, self.pos);
            let feed = self
                .feed(name, length, f_word)
                .map_err(|m| self.error_word(line, no, &words[blame], m))?;
            self.push_move(end, false, feed, no, out);
            return Ok(());
        }
        // A curve: check the feed first, cut it into chords, then (G93) time them.
        self.feed(name, 1.0, f_word)
            .map_err(|m| self.error_word(line, no, &words[blame], m))?;
        let first = out.len();
        let start = self.pos;
        if matches!(motion, Motion::Cubic | Motion::Quadratic) {
            self.spline_block(
                line, no, words, slot, axis_slots, blame, motion, end, unit, out,
            )?;
        } else {
            self.arc_block(line, no, words, slot, blame, motion, end, unit, out)?;
        }
        // The feed over the chords: G93's time spread over their length.
        let mut at = start;
        let mut length = 0.0;
        for c in &out[first..] {
            if let Command::Move { end_mm, .. } = c {
                length += norm3(*end_mm, at);
                at = *end_mm;
            }
        }
        let feed = self
            .feed(name, length, f_word)
            .map_err(|m| self.error_word(line, no, &words[blame], m))?;
        for c in &mut out[first..] {
            if let Command::Move { feed_mm_s, .. } = c {
                *feed_mm_s = feed;
            }
        }
        Ok(())
    }

    /// G2/G3 to `end` (machine coordinates): helical when the plane's normal moves.
    #[allow(clippy::too_many_arguments)]
    fn arc_block(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        slot: &[usize; 26],
        blame: usize,
        motion: Motion,
        end: [f64; 3],
        unit: f64,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let l = LineWords::new(line, no, words, slot, unit);
        let centre = self.arc_centre(&l, blame, motion.name())?;
        let turns = match l.word_at(b'P') {
            None => 1,
            Some(w) if w.value < 1.0 || w.value.fract() != 0.0 || w.value > 1000.0 => {
                return Err(self.error_word(
                    line,
                    no,
                    &w,
                    "arc P (number of turns) must be a whole number from 1 to 1000".to_string(),
                ));
            }
            Some(w) => w.value as u32,
        };
        let spec = Arc {
            start: self.pos,
            end,
            plane: self.m.plane,
            ccw: motion == Motion::Ccw,
            centre,
            turns,
            radius_tol_mm: if self.m.inch { 0.0005 * 25.4 } else { 0.005 },
        };
        let mut at = self.pos;
        let mut moved = false;
        let result = arc::linearize(&spec, self.opts.arc_tolerance_mm, &mut |q| {
            if q != at {
                out.push(Command::Move {
                    end_mm: q,
                    rapid: false,
                    feed_mm_s: 0.0,
                    line: no,
                });
                at = q;
                moved = true;
            }
        });
        let coarse = result.map_err(|m| self.error_word(line, no, &words[blame], m))?;
        if let Some(r) = coarse {
            if !self.warned_arc_tol {
                self.warned_arc_tol = true;
                self.warn(
                    no,
                    words[blame].start,
                    format!(
                        "the arc tolerance ({} mm) is not below this arc's radius ({r:.4} mm): chords that far off would flatten the arc, so it is cut into chords of at most 90 degrees instead; lower --arc-tolerance (said once)",
                        self.opts.arc_tolerance_mm
                    ),
                );
            }
        }
        self.pos = at;
        self.moved |= moved;
        Ok(())
    }

    /// An arc's centre: R (a radius), or the plane's two centre words (offsets from the
    /// start, or a point in G90.1); never the normal axis's centre word.
    fn arc_centre(&self, l: &LineWords, blame: usize, name: &str) -> Result<Centre, ParseError> {
        let (line, no, words, slot) = (l.line, l.no, l.words, l.slot);
        let (a, b, nrm) = self.m.plane.axes();
        let letter_of = |axis: usize| b"IJK"[axis];
        let off_word = slot[slot_of(letter_of(nrm))];
        if off_word != NONE {
            return Err(self.error_word(
                line,
                no,
                &words[off_word],
                format!(
                    "{} word in a {} arc: this plane's centre words are {} and {}",
                    letter_of(nrm) as char,
                    self.m.plane.name(),
                    letter_of(a) as char,
                    letter_of(b) as char
                ),
            ));
        }
        let r_word = slot[slot_of(b'R')];
        let (ia, ib) = (slot[slot_of(letter_of(a))], slot[slot_of(letter_of(b))]);
        if r_word != NONE {
            if ia != NONE || ib != NONE {
                return Err(self.error_word(
                    line,
                    no,
                    &words[r_word],
                    "arc with both R and centre words: use either R or I J K".to_string(),
                ));
            }
            return Ok(Centre::Radius(words[r_word].value * l.unit));
        }
        if ia == NONE && ib == NONE {
            return Err(self.error_word(
                line,
                no,
                &words[blame],
                format!(
                    "{name} arc without a centre: add {} {} (centre offset) or R (radius)",
                    letter_of(a) as char,
                    letter_of(b) as char
                ),
            ));
        }
        let mut c = [0.0; 3];
        for (axis, s) in [(a, ia), (b, ib)] {
            let v = if s == NONE {
                0.0
            } else {
                words[s].value * l.unit
            };
            c[axis] = if self.m.arc_incremental {
                self.pos[axis] + v
            } else {
                v + self.off.origin(axis)
            };
        }
        Ok(Centre::Point(c))
    }

    /// G5 / G5.1 to `end` (machine coordinates) in the XY plane.
    #[allow(clippy::too_many_arguments)]
    fn spline_block(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        slot: &[usize; 26],
        axis_slots: [usize; 3],
        blame: usize,
        motion: Motion,
        end: [f64; 3],
        unit: f64,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let name = motion.name();
        if self.m.plane != Plane::Xy {
            return Err(self.error_word(
                line,
                no,
                &words[blame],
                format!(
                    "{name} in the {} plane: splines are in the XY plane only (G17)",
                    self.m.plane.name()
                ),
            ));
        }
        if axis_slots[2] != NONE && end[2] != self.pos[2] {
            return Err(self.error_word(
                line,
                no,
                &words[axis_slots[2]],
                format!("{name} with Z motion: splines stay in the XY plane (LinuxCNC refuses Z on them); move Z on its own line"),
            ));
        }
        let l = LineWords::new(line, no, words, slot, unit);
        let ctrl = self
            .spline_controls(&l, motion, [end[0], end[1]])
            .map_err(|(s, m)| self.error_word(line, no, &words[s.unwrap_or(blame)], m))?;
        let z = self.pos[2];
        let mut at = self.pos;
        let result = spline::linearize(&ctrl, self.opts.arc_tolerance_mm, &mut |q| {
            let q = [q[0], q[1], z];
            if q != at {
                out.push(Command::Move {
                    end_mm: q,
                    rapid: false,
                    feed_mm_s: 0.0,
                    line: no,
                });
                at = q;
            }
        });
        result.map_err(|m| self.error_word(line, no, &words[blame], m))?;
        self.moved |= at != self.pos;
        self.pos = at;
        Ok(())
    }

    /// The control polygon of a G5 (cubic: I J, or the last G5's second control point
    /// mirrored, and P Q) or G5.1 (quadratic: I J) spline from the current position to
    /// `e`; an error's word (None: the line's motion word) and message.
    fn spline_controls(
        &mut self,
        l: &LineWords,
        motion: Motion,
        e: [f64; 2],
    ) -> Result<Vec<[f64; 2]>, (Option<usize>, String)> {
        let get = |letter: u8| l.word_at(letter).map(|w| w.value * l.unit);
        let (i, j, pw, qw) = (get(b'I'), get(b'J'), get(b'P'), get(b'Q'));
        let s0 = [self.pos[0], self.pos[1]];
        if motion == Motion::Cubic {
            let (Some(pp), Some(qq)) = (pw, qw) else {
                return Err((None, "G5 needs both P and Q (the second control point, as an offset from the end point)".to_string()));
            };
            let first = match (i, j, self.last_g5) {
                (Some(i), Some(j), _) => [s0[0] + i, s0[1] + j],
                (None, None, Some(prev)) => [s0[0] - prev[0], s0[1] - prev[1]],
                _ => return Err((None, "G5 needs both I and J (the first control point, as an offset from the start), unless it follows another G5".to_string())),
            };
            self.last_g5 = Some([pp, qq]);
            return Ok(vec![s0, first, [e[0] + pp, e[1] + qq], e]);
        }
        if i.is_none() && j.is_none() {
            return Err((
                None,
                "G5.1 needs I and J (the control point, as an offset from the start)".to_string(),
            ));
        }
        if pw.is_some() || qw.is_some() {
            let s = [l.slot[slot_of(b'P')], l.slot[slot_of(b'Q')]]
                .into_iter()
                .find(|&s| s != NONE);
            return Err((
                s,
                "G5.1 takes I and J only: P and Q belong to G5".to_string(),
            ));
        }
        Ok(vec![
            s0,
            [s0[0] + i.unwrap_or(0.0), s0[1] + j.unwrap_or(0.0)],
            e,
        ])
    }

    /// One block of a canned cycle: its holes (L of them; in G91 each one the X Y
    /// increment further on), each as LinuxCNC moves (see `cycles`), under exact stop.
    #[allow(clippy::too_many_arguments)]
    fn cycle_block(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        slot: &[usize; 26],
        blame: usize,
        c: Cycle,
        same: bool,
        unit: f64,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let l = LineWords::new(line, no, words, slot, unit);
        let name = c.name();
        if self.m.feed_mode == FeedMode::InverseTime {
            return Err(self.error_word(
                line,
                no,
                &words[blame],
                format!("{name} in inverse-time mode (G93): canned cycles need G94 or G95"),
            ));
        }
        let err = |s: &Self, m: String| s.error_word(line, no, &words[blame], m);
        let w = self.cycle_words(&l, c, same).map_err(|m| err(self, m))?;
        let repeats = match l.word_at(b'L') {
            None => 1,
            Some(w) if w.value >= 1.0 && w.value.fract() == 0.0 && w.value <= 10_000.0 => {
                w.value as usize
            }
            Some(w) => {
                return Err(self.error_word(
                    line,
                    no,
                    &w,
                    "L (number of repeats) must be a whole number from 1 to 10000".to_string(),
                ))
            }
        };
        if c == Cycle::G86 && !matches!(self.m.spindle, Spindle::Cw | Spindle::Ccw) {
            return Err(err(self, "G86 with the spindle stopped: LinuxCNC requires it turning; start it with M3 or M4 first".to_string()));
        }
        let name_feed = name.to_string();
        let feed = self.feed(&name_feed, 1.0, None).map_err(|m| err(self, m))?;
        self.cycle.r = w.r;
        self.cycle.z = w.z;
        self.cycle.q = w.q;
        self.cycle.p = w.p;
        let saved_path = self.m.path;
        let (lv, first_level) = self
            .cycle_levels(c, &w, repeats, no, out)
            .map_err(|m| err(self, m))?;
        let holes = Holes {
            c,
            lv,
            first_level,
            repeats,
            feed,
        };
        self.drill_holes(&l, blame, &w, &holes, out)?;
        if !saved_path.0 {
            self.set_path(saved_path, no, out);
        }
        Ok(())
    }

    /// A canned cycle's Z (along the plane's normal), R, Q and P: as given, or (`same`:
    /// the cycle goes on) the last cycle's; the message of what is missing or wrong.
    fn cycle_words(&self, l: &LineWords, c: Cycle, same: bool) -> Result<CycleValues, String> {
        let name = c.name();
        let (_, _, n) = self.m.plane.axes();
        let axis_letter = b"XYZ"[n] as char;
        let unit = l.unit;
        let z_word = (l.axis_slots[n] != NONE).then(|| l.words[l.axis_slots[n]]);
        let z = sticky(z_word, unit, same, self.cycle.z).ok_or_else(|| {
            format!(
                "{name} without {axis_letter}: give the hole's bottom ({axis_letter} word) on the cycle's first line"
            )
        })?;
        let r = sticky(l.word_at(b'R'), unit, same, self.cycle.r).ok_or_else(|| {
            format!("{name} without R: give the retract level R on the cycle's first line")
        })?;
        let q = if c.pecks() {
            sticky(l.word_at(b'Q'), unit, same, self.cycle.q).ok_or_else(|| {
                format!("{name} without Q: give the peck depth Q (a positive distance)")
            })?
        } else {
            0.0
        };
        if c.pecks() && q <= 0.0 {
            return Err(format!(
                "{name} with Q {}: the peck depth must be positive",
                q / unit
            ));
        }
        let p = if c.dwells() {
            sticky(l.word_at(b'P'), 1.0, same, self.cycle.p).ok_or_else(|| {
                format!("{name} without P: give the dwell at the bottom in seconds, e.g. P0.5")
            })?
        } else {
            0.0
        };
        if p < 0.0 {
            return Err(format!(
                "{name} with a negative dwell P{p}: P is in seconds, 0 or more"
            ));
        }
        Ok(CycleValues { z, r, q, p })
    }

    /// The cycle's levels along the drill axis (machine coordinates), and the level of
    /// the current position when above R (the first hole is reached there); up to R
    /// first when below it, exact stop in force for the cycle.
    fn cycle_levels(
        &mut self,
        c: Cycle,
        w: &CycleValues,
        repeats: usize,
        no: usize,
        out: &mut Vec<Command>,
    ) -> Result<(cycles::Levels, Option<f64>), String> {
        let name = c.name();
        let (_, _, n) = self.m.plane.axes();
        let axis_letter = b"XYZ"[n] as char;
        let o = self.origin();
        let mut current = self.pos[n] - o[n];
        let initial = *self.cycle.initial.get_or_insert(current);
        let mut old = initial;
        let (r_lv, bottom) = if self.m.incremental {
            (w.r + old, w.r + old + w.z)
        } else {
            (w.r, w.z)
        };
        if r_lv < bottom {
            return Err(format!("{name} with the bottom {axis_letter} above the retract level R: the bottom must be at or below R"));
        }
        let lv = cycles::Levels {
            r: r_lv + o[n],
            bottom: bottom + o[n],
            clear: 0.0,
        };
        if c.pecks() && cycles::pecks(&lv, w.q) * repeats as f64 > cycles::MAX_PECKS {
            return Err(format!(
                "{name} would peck more than {} times: Q is too small for the depth",
                cycles::MAX_PECKS
            ));
        }
        if !self.m.path.0 {
            self.set_path((true, None), no, out);
        }
        if old < r_lv {
            let mut up = self.pos;
            up[n] = r_lv + o[n];
            self.push_move(up, true, f64::INFINITY, no, out);
            old = r_lv;
            current = r_lv;
        }
        let clear = if self.m.retract_to_r { r_lv } else { old };
        let lv = cycles::Levels {
            clear: clear + o[n],
            ..lv
        };
        Ok((lv, (current > r_lv).then(|| current + o[n])))
    }

    /// The holes of a canned cycle: at the plane's axis words (each a step from the last
    /// in G91), `repeats` times; to each at the clear level (the first at the current
    /// one when above R), down to R, then the cycle's steps.
    fn drill_holes(
        &mut self,
        l: &LineWords,
        blame: usize,
        w: &CycleValues,
        h: &Holes,
        out: &mut Vec<Command>,
    ) -> Result<(), ParseError> {
        let (a, b, n) = self.m.plane.axes();
        let o = self.origin();
        let (lv, no) = (h.lv, l.no);
        let mut hole = [self.pos[a], self.pos[b]];
        let mut step = [0.0; 2];
        for (k, axis) in [a, b].into_iter().enumerate() {
            let s = l.axis_slots[axis];
            if s == NONE {
                continue;
            }
            let v = l.words[s].value * l.unit;
            if self.m.incremental {
                step[k] = v;
            } else {
                hole[k] = v + o[axis];
            }
        }
        for rep in 0..h.repeats {
            hole = [hole[0] + step[0], hole[1] + step[1]];
            if hole
                .iter()
                .any(|v| !v.is_finite() || v.abs() > lex::MAX_ABS)
            {
                return Err(self.out_of_range(l.line, no, &l.words[blame]));
            }
            let level = match h.first_level {
                Some(level) if rep == 0 => level,
                _ => lv.clear,
            };
            let mut p3 = self.pos;
            p3[a] = hole[0];
            p3[b] = hole[1];
            p3[n] = level;
            self.push_move(p3, true, f64::INFINITY, no, out);
            if level > lv.r {
                p3[n] = lv.r;
                self.push_move(p3, true, f64::INFINITY, no, out);
            }
            let mut steps = Vec::new();
            cycles::drill(h.c, lv, w.q, w.p, cycles::RAPID_DELTA_MM, &mut |s| {
                steps.push(s)
            });
            for s in steps {
                match s {
                    cycles::Step::Rapid(z) | cycles::Step::Feed(z) => {
                        p3[n] = z;
                        let rapid = matches!(s, cycles::Step::Rapid(_));
                        let f = if rapid { f64::INFINITY } else { h.feed };
                        self.push_move(p3, rapid, f, no, out);
                    }
                    cycles::Step::Dwell(seconds) => out.push(Command::Dwell { seconds, line: no }),
                }
            }
        }
        Ok(())
    }

    fn push_move(
        &mut self,
        end: [f64; 3],
        rapid: bool,
        feed_mm_s: f64,
        no: usize,
        out: &mut Vec<Command>,
    ) {
        // Element by element, as `==` on the arrays, without the slice comparison call.
        if end[0] == self.pos[0] && end[1] == self.pos[1] && end[2] == self.pos[2] {
            return;
        }
        out.push(Command::Move {
            end_mm: end,
            rapid,
            feed_mm_s,
            line: no,
        });
        self.pos = end;
        self.moved = true;
    }
}

fn norm3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}
