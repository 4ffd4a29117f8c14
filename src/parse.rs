//! Stage 1 of the pipeline: G-code text becomes a list of straight moves, dwells,
//! stops and path-control changes.
//!
//! Semantics follow LinuxCNC's RS274NGC dialect unless a note says otherwise.
//! Arcs (G2/G3) are cut into chords here, so later stages see only straight moves.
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
//! * `G80` on the same line as G0–G3 is accepted (as Fanuc-style posts write
//!   it, e.g. `G00 G80`), with a warning: LinuxCNC would reject it.
//! * `G69` (cancel coordinate rotation) is accepted and ignored: rotation is never on.
//! * Arc start and end radius may differ by up to max(0.005 mm, 0.1 % of the
//!   radius), and never more than 0.5 mm; in G20 the absolute figures are
//!   LinuxCNC's inch ones, 0.0005 in and 0.05 in, so 4-decimal inch posts pass.

mod arc;
mod error;
mod expr;
mod flow;
#[cfg(test)]
mod lang_tests;
mod lex;
mod params;
#[cfg(test)]
mod tests;

pub use error::ParseError;

use arc::{Arc, Centre, Plane};
use lex::{LineKind, Word};

/// Options that change how text becomes motion.
#[derive(Debug, Clone)]
pub struct ParseOptions {
    /// Where the machine is before the first move, mm.
    pub start_mm: [f64; 3],
    /// Max chord deviation (sagitta) from a G2/G3 arc when linearizing it, mm (default 0.001).
    pub arc_tolerance_mm: f64,
    /// Ignore words for axes the machine lacks (A B C U V W, and E of 3D printers) instead of failing.
    pub ignore_extra_axes: bool,
    /// Folders searched in order for `name.ngc` when `o<name> call` names a subroutine
    /// the program does not define (LinuxCNC's SUBROUTINE_PATH).
    pub subroutine_path: Vec<std::path::PathBuf>,
    /// Most iterations of one O-word loop before the program is refused as endless.
    pub max_loop_iterations: u64,
}

impl Default for ParseOptions {
    fn default() -> Self {
        ParseOptions {
            start_mm: [0.0; 3],
            arc_tolerance_mm: 0.001,
            ignore_extra_axes: false,
            subroutine_path: Vec::new(),
            max_loop_iterations: DEFAULT_MAX_LOOP_ITERATIONS,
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
        // and including a `\n` always ends on a line end, so such pieces are cut exactly
        // as `parse` cuts the whole file.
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
                        let nl = stop.and_then(|k| {
                            rest[k..].iter().position(|&b| b == b'\n').map(|j| k + j)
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
}

/// An accepted G code.
#[derive(Debug, Clone, Copy, PartialEq)]
enum G {
    Motion(Motion),
    CancelCycle,
    Dwell,
    Plane(Plane),
    Units { inch: bool },
    CutterOff,
    LengthOn,
    LengthOff,
    CoordSys(u32),
    ExactStop,
    Blend,
    Distance { incremental: bool },
    ArcDistance { incremental: bool },
    FeedPerMinute,
    Offset92,
    CancelRotation,
}

impl G {
    /// Modal group number (LinuxCNC's, 0 = non-modal) and its name for messages.
    fn group(self) -> (usize, &'static str) {
        match self {
            G::Dwell | G::Offset92 => (0, "0 (non-modal)"),
            G::Motion(_) => (1, "1 (motion)"),
            G::Plane(_) => (2, "2 (plane)"),
            G::Distance { .. } => (3, "3 (distance mode)"),
            G::ArcDistance { .. } => (4, "4 (arc distance mode)"),
            G::FeedPerMinute => (5, "5 (feed rate mode)"),
            G::Units { .. } => (6, "6 (units)"),
            G::CutterOff => (7, "7 (cutter compensation)"),
            G::LengthOn | G::LengthOff => (8, "8 (tool length offset)"),
            G::CoordSys(_) => (12, "12 (coordinate system)"),
            G::ExactStop | G::Blend => (13, "13 (path control)"),
            G::CancelRotation => (16, "16 (rotation)"),
            G::CancelCycle => (17, "1 (motion; G80)"),
        }
    }
}

/// An accepted M code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum M {
    Stop(StopKind),
    Spindle,
    ToolChange,
    Coolant,
    Output,
    /// A 3D-printer code (temperatures, fans, extruder mode): no motion.
    Printer(u32),
}

impl M {
    fn group(self) -> (u32, &'static str) {
        match self {
            M::Stop(_) => (4, "4 (stopping)"),
            M::Spindle => (7, "7 (spindle)"),
            M::ToolChange => (6, "6 (tool change)"),
            M::Coolant => (8, "8 (coolant)"),
            M::Output => (5, "5 (digital output)"),
            M::Printer(code) => (1000 + code, "of 3D-printer codes"),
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

fn code_name(letter: char, code: u32) -> String {
    if code % 10 == 0 {
        format!("{letter}{}", code / 10)
    } else {
        format!("{letter}{}.{}", code / 10, code % 10)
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
    Ok(match code {
        0 => G::Motion(Motion::Rapid),
        10 => G::Motion(Motion::Linear),
        20 => G::Motion(Motion::Cw),
        30 => G::Motion(Motion::Ccw),
        40 => G::Dwell,
        170 => G::Plane(Plane::Xy),
        180 => G::Plane(Plane::Zx),
        190 => G::Plane(Plane::Yz),
        200 => G::Units { inch: true },
        210 => G::Units { inch: false },
        400 => G::CutterOff,
        430 => G::LengthOn,
        490 => G::LengthOff,
        540 | 550 | 560 | 570 | 580 | 590 | 591 | 592 | 593 => G::CoordSys(code),
        610 | 611 => G::ExactStop,
        640 => G::Blend,
        690 => G::CancelRotation,
        800 => G::CancelCycle,
        900 => G::Distance { incremental: false },
        910 => G::Distance { incremental: true },
        901 => G::ArcDistance { incremental: false },
        911 => G::ArcDistance { incremental: true },
        940 => G::FeedPerMinute,
        920 => G::Offset92,
        410 | 411 | 420 | 421 => return Err(format!(
            "unsupported word {name} (cutter radius compensation): cornerplan plans the tool-centre path; post-process with compensation off (G40)"
        )),
        530 => return Err(
            "G53 move in machine coordinates: machine offsets are unknown offline; remove it or post-process without G53".to_string()
        ),
        280 | 281 | 300 | 301 => return Err(format!(
            "unsupported word {name} (go to a stored home/reference position): that position is unknown offline; remove it or replace it with an explicit G0 move"
        )),
        330 | 331 | 760 => return Err(format!(
            "unsupported word {name} (spindle-synchronized motion/threading): cornerplan plans feed-rate motion only; remove it"
        )),
        382..=385 => return Err(format!(
            "unsupported word {name} (probing): probe moves depend on the workpiece; remove them for planning"
        )),
        730 | 740 | 810..=890 => return Err(format!(
            "unsupported word {name} (canned cycle): cornerplan needs explicit moves; expand canned cycles into G0/G1 in the post-processor"
        )),
        710 => return Err(
            "unsupported word G71: in LinuxCNC G71 is a lathe roughing cycle; some other dialects use G71 to mean metric units - if so, replace it with G21".to_string()
        ),
        700 | 720 => return Err(format!(
            "unsupported word {name} (lathe cycle in LinuxCNC; metric/inch units in some other dialects): replace it with G21 or G20 if units were meant"
        )),
        930 => return Err(
            "unsupported word G93 (inverse-time feed): cornerplan reads feeds per minute; post-process with G94".to_string()
        ),
        950 => return Err(
            "unsupported word G95 (feed per revolution): the spindle speed is not modelled; post-process with G94 (feed per minute)".to_string()
        ),
        100 => return Err(
            "unsupported word G10 (set offsets or tool data): offsets would change positions offline; remove it and post-process without offsets".to_string()
        ),
        921..=923 => return Err(format!(
            "unsupported word {name} (G92 coordinate offsets): cornerplan takes positions as written; post-process without G92 offsets"
        )),
        50..=53 => return Err(format!(
            "unsupported word {name} (spline/NURBS motion): post-process the path as G1/G2/G3"
        )),
        _ => return Err(format!(
            "unsupported word {name}: cornerplan understands G0-G4, G17-G21, G40, G43, G49, G54-G59.3, G61, G61.1, G64, G80, G90, G91, G90.1, G91.1 and G94; remove it if it does not move the machine"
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
        30 | 40 | 50 => M::Spindle,
        60 => M::ToolChange,
        70 | 80 | 90 => M::Coolant,
        620 | 630 | 640 | 650 => M::Output,
        820 | 830 | 840 | 1040 | 1060 | 1070 | 1090 | 1400 | 1900 => M::Printer(code),
        980 | 990 => return Err(format!(
            "unsupported word {name} (subprogram call/return): expand subprograms in the post-processor"
        )),
        1000..=1999 => return Err(format!(
            "unsupported word {name} (user-defined M code): it runs a script that cornerplan cannot see; remove it"
        )),
        _ => return Err(format!(
            "unsupported word {name}: cornerplan understands M0-M9, M30, M60, M62-M65 and the 3D-printer codes M82-M84, M104, M106, M107, M109, M140, M190; remove it if it does not move the machine"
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

/// The interpreter's modal state and output.
struct Interp<'a> {
    file: &'a str,
    opts: &'a ParseOptions,
    pos: [f64; 3],
    motion: Option<Motion>,
    /// The motion mode was cancelled by G80 (for the message).
    cancelled: bool,
    plane: Plane,
    inch: bool,
    incremental: bool,
    arc_incremental: bool,
    feed_mm_s: Option<f64>,
    coord_sys: u32,
    moved: bool,
    warnings: Vec<Warning>,
    words: Vec<Word>,
    scratch: Vec<u8>,
    gs: Vec<(G, usize)>,
    ms: Vec<(M, usize)>,
    warned_letter: [bool; 26],
    warned_g80: bool,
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
}

impl<'a> Interp<'a> {
    fn new(file: &'a str, opts: &'a ParseOptions) -> Self {
        Interp {
            file,
            opts,
            pos: opts.start_mm,
            motion: None,
            cancelled: false,
            plane: Plane::Xy,
            inch: false,
            incremental: false,
            arc_incremental: true,
            feed_mm_s: None,
            coord_sys: 540,
            moved: false,
            warnings: Vec::new(),
            words: Vec::with_capacity(32),
            scratch: Vec::with_capacity(32),
            gs: Vec::with_capacity(8),
            ms: Vec::with_capacity(4),
            warned_letter: [false; 26],
            warned_g80: false,
            seen_content: false,
            percent_open: false,
            params: None,
            ctl: None,
            ended: false,
        }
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
        if matches!(motion, Some(Motion::Cw | Motion::Ccw)) {
            return None;
        }
        let unit = if self.inch { 25.4 } else { 1.0 };
        let feed = match f_word {
            Some(f) if f < 0.0 => return None,
            Some(f) => Some(f * unit / 60.0),
            None => self.feed_mm_s,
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
                end[k] = if self.incremental { self.pos[k] + v } else { v };
                if !end[k].is_finite() || end[k].abs() > lex::MAX_ABS {
                    return None;
                }
            }
        }
        // Accepted: now the state changes, in `block`'s order.
        self.feed_mm_s = feed;
        if g_word {
            self.motion = motion;
            self.cancelled = false;
        }
        if has_axes {
            match motion {
                Some(Motion::Rapid) => self.push_move(end, true, f64::INFINITY, no, out),
                _ => self.push_move(end, false, feed.unwrap_or(0.0), no, out),
            }
        }
        Some(Flow::Continue)
    }

    /// Interprets one block, in LinuxCNC's order of execution: feed, dwell,
    /// plane, units, path control, distance mode, G92, motion, stop.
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
        let r = self.block_inner(line, no, words, &mut gs, &mut ms, out);
        self.gs = gs;
        self.ms = ms;
        r
    }

    fn block_inner(
        &mut self,
        line: &[u8],
        no: usize,
        words: &[Word],
        gs: &mut Vec<(G, usize)>,
        ms: &mut Vec<(M, usize)>,
        out: &mut Vec<Command>,
    ) -> Result<Flow, ParseError> {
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
                    let g = classify_g(code).map_err(|m| self.error_word(line, no, w, m))?;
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

        // Axes the machine lacks.
        let mut dropped_extra = false;
        for &letter in b"ABCUVWE" {
            let s = slot_of(letter);
            if slot[s] == NONE {
                continue;
            }
            let w = words[slot[s]];
            let what = if letter == b'E' {
                "extruder axis E of a 3D printer"
            } else {
                "rotary or extra axis"
            };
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
                        "unsupported word {} ({what}): cornerplan plans X Y Z only; turn on the option to ignore extra axes (cornerplan --ignore-extra-axes) to drop these words{hint}",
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

        // Two codes from one modal group.
        let mut seen_g = [NONE; 18];
        for &(g, k) in gs.iter() {
            let (grp, gname) = g.group();
            if seen_g[grp] != NONE {
                let w = &words[k];
                let first = &words[seen_g[grp]];
                return Err(self.error_word(
                    line,
                    no,
                    w,
                    format!(
                        "{} and {} on one line are both in modal group {gname}: keep one of them",
                        lex::compact(&line[first.start..first.end]),
                        lex::compact(&line[w.start..w.end])
                    ),
                ));
            }
            seen_g[grp] = k;
        }
        for (i, &(m, k)) in ms.iter().enumerate() {
            let (grp, gname) = m.group();
            if let Some(&(_, k0)) = ms[..i].iter().find(|(m0, _)| m0.group().0 == grp) {
                let w = &words[k];
                let first = &words[k0];
                return Err(self.error_word(
                    line,
                    no,
                    w,
                    format!(
                        "{} and {} on one line are both in modal group {gname}: keep one of them",
                        lex::compact(&line[first.start..first.end]),
                        lex::compact(&line[w.start..w.end])
                    ),
                ));
            }
        }

        let has_g = |pred: &dyn Fn(G) -> bool| gs.iter().find(|(g, _)| pred(*g)).map(|&(_, k)| k);
        let motion_word = has_g(&|g| matches!(g, G::Motion(_)));
        let cancel_word = has_g(&|g| g == G::CancelCycle);
        let dwell_word = has_g(&|g| g == G::Dwell);
        let g92_word = has_g(&|g| g == G::Offset92);
        let blend_word = has_g(&|g| g == G::Blend);
        let printer = ms.iter().any(|(m, _)| matches!(m, M::Printer(_)));
        let output = ms.iter().any(|(m, _)| *m == M::Output);

        for &(g, _) in gs.iter() {
            if let G::Units { inch } = g {
                self.inch = inch;
            }
        }
        let unit = if self.inch { 25.4 } else { 1.0 };

        let line_motion = motion_word.map(|k| match gs.iter().find(|(_, kk)| *kk == k) {
            Some((G::Motion(m), _)) => *m,
            _ => Motion::Linear,
        });
        let axis_slots = [
            slot[slot_of(b'X')],
            slot[slot_of(b'Y')],
            slot[slot_of(b'Z')],
        ];
        let has_axes = axis_slots.iter().any(|&s| s != NONE);
        let effective = match (line_motion, cancel_word) {
            (Some(m), _) => Some(m),
            (None, Some(_)) => None,
            (None, None) => self.motion,
        };
        let arc_line = matches!(effective, Some(Motion::Cw | Motion::Ccw)) && g92_word.is_none();

        // Words that only make sense with certain codes.
        let p_ok = dwell_word.is_some()
            || blend_word.is_some()
            || output
            || printer
            || (arc_line && has_axes);
        let checks: [(u8, bool, &str); 7] = [
            (b'I', arc_line, "I is an arc centre word: it needs G2 or G3"),
            (b'J', arc_line, "J is an arc centre word: it needs G2 or G3"),
            (b'K', arc_line, "K is an arc centre word: it needs G2 or G3"),
            (b'R', arc_line || printer, "R is an arc radius word: it needs G2 or G3"),
            (b'P', p_ok, "P word with no code that uses it: P goes with G4, G64, G2/G3 (turns) and M62-M65"),
            (b'Q', blend_word.is_some() || printer, "Q word with no code that uses it: Q goes with G64"),
            (b'L', false, "L word: it belongs to G10 and canned cycles, which cornerplan does not support; remove it"),
        ];
        for (letter, ok, msg) in checks {
            let s = slot[slot_of(letter)];
            if s != NONE && !ok {
                return Err(self.error_word(line, no, &words[s], msg.to_string()));
            }
        }
        if let Some(&(_, k)) = ms.iter().find(|(m, _)| *m == M::Output) {
            if slot[slot_of(b'P')] == NONE {
                return Err(self.error_word(
                    line,
                    no,
                    &words[k],
                    format!(
                        "{} without P: write the output number, e.g. {} P1",
                        lex::compact(&line[words[k].start..words[k].end]),
                        lex::compact(&line[words[k].start..words[k].end])
                    ),
                ));
            }
        }
        // H (a tool length offset register) and D (a cutter radius register) select values
        // that only G43 and G41/G42 use; without those they do nothing, and G41/G42 are
        // refused, so both are accepted and ignored (issue 5's list of words that do not
        // move the machine).

        // Feed.
        let f = slot[slot_of(b'F')];
        if f != NONE {
            let w = words[f];
            if w.value < 0.0 {
                return Err(self.error_word(
                    line,
                    no,
                    &w,
                    "negative feed rate: F is a speed in units per minute and must be positive"
                        .to_string(),
                ));
            }
            self.feed_mm_s = Some(w.value * unit / 60.0);
        }

        let p = slot[slot_of(b'P')];
        // Dwell.
        if let Some(k) = dwell_word {
            if p == NONE {
                return Err(self.error_word(
                    line,
                    no,
                    &words[k],
                    "G4 without P: write the dwell time in seconds, e.g. G4 P0.5".to_string(),
                ));
            }
            let seconds = words[p].value;
            if seconds < 0.0 {
                return Err(self.error_word(
                    line,
                    no,
                    &words[p],
                    "negative dwell time: G4 P is in seconds and must be 0 or more".to_string(),
                ));
            }
            out.push(Command::Dwell { seconds, line: no });
        }

        // Modes.
        for &(g, k) in gs.iter() {
            match g {
                G::Plane(pl) => self.plane = pl,
                G::Distance { incremental } => self.incremental = incremental,
                G::ArcDistance { incremental } => self.arc_incremental = incremental,
                G::CoordSys(c) => {
                    if c != self.coord_sys && self.moved {
                        let w = &words[k];
                        self.warn(
                            no,
                            w.start,
                            format!(
                                "{} switches work coordinate system after motion: its offset is unknown offline, so positions are taken as written",
                                code_name('G', c)
                            ),
                        );
                    }
                    self.coord_sys = c;
                }
                G::ExactStop => out.push(Command::ExactStop {
                    on: true,
                    tolerance_mm: None,
                    line: no,
                }),
                G::Blend => {
                    let tolerance_mm = if p != NONE {
                        let w = words[p];
                        if w.value < 0.0 {
                            return Err(self.error_word(
                                line,
                                no,
                                &w,
                                "negative G64 tolerance: P is a distance and must be 0 or more"
                                    .to_string(),
                            ));
                        }
                        Some(w.value * unit)
                    } else {
                        None
                    };
                    out.push(Command::ExactStop {
                        on: false,
                        tolerance_mm,
                        line: no,
                    });
                }
                _ => {}
            }
        }

        // G92.
        if let Some(k) = g92_word {
            if has_axes || !dropped_extra {
                return Err(self.error_word(
                    line,
                    no,
                    &words[k],
                    "unsupported word G92 (coordinate system offset): positions would shift by an amount unknown offline; post-process without G92".to_string(),
                ));
            }
        }

        // Motion.
        if cancel_word.is_some() {
            if let (Some(k), false) = (motion_word, self.warned_g80) {
                self.warned_g80 = true;
                let w = &words[k];
                self.warn(
                    no,
                    w.start,
                    format!(
                        "G80 and {} on one line: LinuxCNC rejects this (both are modal group 1); taken as G80 (cancel canned cycle) then {}",
                        lex::compact(&line[w.start..w.end]),
                        lex::compact(&line[w.start..w.end])
                    ),
                );
            }
            self.cancelled = motion_word.is_none();
        }
        if motion_word.is_some() || cancel_word.is_some() {
            self.motion = effective;
            if motion_word.is_some() {
                self.cancelled = false;
            }
        }
        if g92_word.is_none() {
            if has_axes {
                self.motion_block(line, no, words, &slot, axis_slots, motion_word, unit, out)?;
            } else if arc_line {
                let centre_word = [b'I', b'J', b'K', b'R']
                    .iter()
                    .map(|&l| slot[slot_of(l)])
                    .find(|&s| s != NONE);
                if let Some(s) = centre_word {
                    return Err(self.error_word(
                        line,
                        no,
                        &words[s],
                        format!(
                            "arc with no end point: add the end-point words of the {} plane (equal to the start for a full circle)",
                            self.plane.name()
                        ),
                    ));
                }
            }
        }

        // Stops.
        for &(m, _) in ms.iter() {
            if let M::Stop(kind) = m {
                out.push(Command::Stop { kind, line: no });
                if matches!(kind, StopKind::M2 | StopKind::M30) {
                    return Ok(Flow::End);
                }
            }
        }
        Ok(Flow::Continue)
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
        let mut end = self.pos;
        for (axis, &s) in axis_slots.iter().enumerate() {
            if s == NONE {
                continue;
            }
            let v = words[s].value * unit;
            end[axis] = if self.incremental {
                self.pos[axis] + v
            } else {
                v
            };
            if !end[axis].is_finite() || end[axis].abs() > lex::MAX_ABS {
                return Err(self.error_word(
                    line,
                    no,
                    &words[s],
                    "position out of range: the move would end more than 1e9 mm from the origin"
                        .to_string(),
                ));
            }
        }
        if motion == Motion::Rapid {
            self.push_move(end, true, f64::INFINITY, no, out);
            return Ok(());
        }
        let name = match motion {
            Motion::Linear => "G1",
            Motion::Cw => "G2",
            _ => "G3",
        };
        let feed = match self.feed_mm_s {
            None => {
                return Err(self.error_word(
                    line,
                    no,
                    &words[blame],
                    format!("{name} move without a feed rate: add an F word (units per minute, e.g. F600) on this line or before it"),
                ))
            }
            Some(f) if f <= 0.0 => {
                return Err(self.error_word(
                    line,
                    no,
                    &words[blame],
                    format!("{name} move at feed rate F0: set a positive F (units per minute) on this line or before it"),
                ))
            }
            Some(f) => f,
        };
        if motion == Motion::Linear {
            self.push_move(end, false, feed, no, out);
            return Ok(());
        }

        // Arc.
        let (a, b, nrm) = self.plane.axes();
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
                    self.plane.name(),
                    letter_of(a) as char,
                    letter_of(b) as char
                ),
            ));
        }
        let r_word = slot[slot_of(b'R')];
        let (ia, ib) = (slot[slot_of(letter_of(a))], slot[slot_of(letter_of(b))]);
        let centre = if r_word != NONE {
            if ia != NONE || ib != NONE {
                return Err(self.error_word(
                    line,
                    no,
                    &words[r_word],
                    "arc with both R and centre words: use either R or I J K".to_string(),
                ));
            }
            Centre::Radius(words[r_word].value * unit)
        } else {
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
                    words[s].value * unit
                };
                c[axis] = if self.arc_incremental {
                    self.pos[axis] + v
                } else {
                    v
                };
            }
            Centre::Point(c)
        };
        let p = slot[slot_of(b'P')];
        let turns = if p == NONE {
            1
        } else {
            let v = words[p].value;
            if v < 1.0 || v.fract() != 0.0 || v > 1000.0 {
                return Err(self.error_word(
                    line,
                    no,
                    &words[p],
                    "arc P (number of turns) must be a whole number from 1 to 1000".to_string(),
                ));
            }
            v as u32
        };
        let spec = Arc {
            start: self.pos,
            end,
            plane: self.plane,
            ccw: motion == Motion::Ccw,
            centre,
            turns,
            radius_tol_mm: if self.inch { 0.0005 * 25.4 } else { 0.005 },
        };
        let mut at = self.pos;
        let mut moved = false;
        let result = arc::linearize(&spec, self.opts.arc_tolerance_mm, &mut |q| {
            if q != at {
                out.push(Command::Move {
                    end_mm: q,
                    rapid: false,
                    feed_mm_s: feed,
                    line: no,
                });
                at = q;
                moved = true;
            }
        });
        result.map_err(|m| self.error_word(line, no, &words[blame], m))?;
        self.pos = at;
        self.moved |= moved;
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
