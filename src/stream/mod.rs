//! The pipeline: G-code in, rows and events out to a [`RowSink`], in memory that does not
//! grow with the program. A plan held in memory goes through the same renderer
//! (`trajectory::render`).
//!
//! - G-code is read a chunk of lines at a time ([`crate::parse::Reader`]) and cut into
//!   blocks ([`crate::plan::PathBuilder`]).
//! - Junction speeds come from a window of blocks ([`crate::plan::regulate`]): the window's
//!   end is treated as a stop, which leaves the speeds exact from S = 1.01·Vmax²/2A + 1 µm
//!   before it; a junction is handed out once it lies a few S + Vf·t_last behind the
//!   lowest junction the regulation may still lower.
//! - Each run is rendered on a sliding window of its blocks with compensation in chunks
//!   ([`render`]) and laid on the global grid ([`assemble`]); rows go to the sink in
//!   bounded batches as they become final (a dwell too, however long).
//! - Reading, planning and rendering run on three threads joined by bounded channels
//!   ([`run`]); each does the same arithmetic in the same order as on one thread.
//!
//! tests/suite/oracle.rs holds a slow whole-run reference evaluator; tests/suite/stream.rs
//! checks both uses of the renderer against it (1e-9 mm, same count) on random paths.

pub mod assemble;
pub mod carry;
pub mod render;

use crate::compensate::Butterworth;
use crate::machine::Machine;
use crate::parse::{Command, ParseOptions, ReadError, Reader};
use crate::plan::regulate::Regulator;
use crate::plan::{Block, Junction, JunctionPlan, PathBuilder, PlanWarning, Planner};
use crate::shape::AxisShaping;
use crate::sink::BlockInfo;
pub use assemble::{Final, Renderer, Stop, BATCH_ROWS};
use std::io::{self, BufRead};
use std::sync::mpsc::SyncSender;

/// The sink interface under its former name.
pub use crate::sink::Sink as RowSink;
pub use crate::sink::{Collect, Event, Header, JunctionRecord, RunInfo, StopInfo};

/// Why a program could not be streamed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Read(#[from] ReadError),
    #[error(
        "{file}: the program has no motion (no move that changes the position); nothing to plan"
    )]
    NoMotion { file: String },
    #[error("{file}: the regulation reached back past the look-ahead window near line {line}; the streamed plan would differ from the whole-program plan")]
    WindowOverrun { file: String, line: usize },
    #[error("cannot write the samples: {0}")]
    Write(#[from] io::Error),
    /// An [`Assume`] the caller made does not hold: run again without it.
    #[error("{file}: {what} (the caller assumed otherwise; run again)")]
    Assumption { file: String, what: Broken },
}

/// What a caller may assume about a program it has not read to the end, checked as the
/// program is read (so that it need not be read twice).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Assume {
    /// No block moves Z (the rows are laid out without a z column).
    pub z_still: bool,
    /// No `G64 P` asks for a corner tolerance in mm (that mode plans with the mm search,
    /// `tolerance_mm::streamed`, which needs to know the whole program's fastest feed).
    pub no_mm_tolerance: bool,
}

/// Which [`Assume`] was broken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Broken {
    #[error("a block moves Z")]
    MovesZ,
    #[error("a G64 P asks for a corner tolerance in mm")]
    MmTolerance,
}

/// What a streamed run produced (what its sink's [`Sink::finish`] is given).
pub type Summary = crate::sink::Totals;

/// What the planning thread sends: the blocks a chunk made final, then the end.
pub(crate) enum Planned {
    Blocks(Vec<(Final, Box<JunctionRecord>)>),
    /// The program has ended; the dwell at its last junction, s.
    End {
        dwell_s: f64,
        last: Box<JunctionRecord>,
    },
}

/// What the planning thread found besides the blocks.
pub(crate) struct PlanTotals {
    pub(crate) blocks: usize,
    pub(crate) moves_z: bool,
    pub(crate) regulation_ops: usize,
    pub(crate) max_window_blocks: usize,
    pub(crate) warnings: Vec<PlanWarning>,
    pub(crate) max_delta_mm2: f64,
    pub(crate) start_mm: [f64; 3],
    pub(crate) end_mm: [f64; 3],
    /// Passes of the mm search (0 in the default mode).
    pub(crate) tolerance_passes: usize,
}

impl PlanTotals {
    pub(crate) fn new(start_mm: [f64; 3]) -> Self {
        PlanTotals {
            blocks: 0,
            moves_z: false,
            regulation_ops: 0,
            max_window_blocks: 0,
            warnings: Vec::new(),
            max_delta_mm2: 0.0,
            start_mm,
            end_mm: start_mm,
            tolerance_passes: 0,
        }
    }
}

/// Streams one program from `src` to `sink`.
///
/// Reading, cutting and the look-ahead run on a thread of their own and hand the blocks
/// whose speeds are final to this thread, which shapes, compensates and feeds the sink:
/// the two halves cost about the same per sample, so on two cores they overlap. The rows
/// are the same as on one thread (each half does the same arithmetic in the same order).
pub fn run<R: BufRead + Send, S: RowSink>(
    src: R,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    sink: &mut S,
) -> Result<Summary, Error> {
    run_assuming(src, file, machine, opts, Assume::default(), sink)
}

/// [`run`], stopping with [`Error::Assumption`] as soon as what `assume` says fails to
/// hold (the rows handed out until then are to be thrown away).
pub fn run_assuming<R: BufRead + Send, S: RowSink>(
    src: R,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    assume: Assume,
    sink: &mut S,
) -> Result<Summary, Error> {
    let shaping = AxisShaping::for_machine(machine);
    let filter = Butterworth::for_machine(machine, &shaping);
    run_rendered(
        src,
        file,
        machine,
        opts,
        assume,
        (&shaping, filter.as_ref()),
        sink,
    )
}

/// [`run_assuming`], the rows written with `render`'s shaping and compensation filter
/// instead of the machine's (the junction speeds are still planned for the machine's
/// shaping): the unshaped and the uncompensated variants of `cornerplan simulate`.
pub fn run_rendered<R: BufRead + Send, S: RowSink>(
    src: R,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    assume: Assume,
    render: (&AxisShaping, Option<&Butterworth>),
    sink: &mut S,
) -> Result<Summary, Error> {
    run_planned(
        src,
        file,
        machine,
        opts,
        !assume.z_still,
        render,
        sink,
        |chunks, shaping, tx| plan_chunks(chunks, file, machine, opts, assume, shaping, tx),
    )
}

/// [`run`] with the planning half given: it takes the reader's chunks and sends the
/// blocks whose speeds are final (the default mode's [`plan_chunks`], or the mm mode's
/// search in `tolerance_mm::streamed`); this thread renders them into `sink` with
/// `render`'s shaping and filter.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_planned<R, S, P>(
    src: R,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    with_z: bool,
    render: (&AxisShaping, Option<&Butterworth>),
    sink: &mut S,
    plan_half: P,
) -> Result<Summary, Error>
where
    R: BufRead + Send,
    S: RowSink,
    P: FnOnce(&mut Chunks, &AxisShaping, SyncSender<Planned>) -> Result<PlanTotals, Error> + Send,
{
    let shaping = AxisShaping::for_machine(machine);
    let (render_shaping, filter) = render;
    let period = machine.sample_period_s;
    let vfast = machine.max_feed_mm_s.max(machine.rapid_speed());
    let overlap = assemble::overlap(filter, render_shaping, vfast);
    let (tx, rx) = std::sync::mpsc::sync_channel::<Planned>(4);
    std::thread::scope(|scope| {
        let shaping = &shaping;
        let planner = scope.spawn(move || {
            let reader = Reader::new(src, file, opts).map_err(ReadError::from)?;
            with_reader_thread(reader, |chunks| plan_half(chunks, shaping, tx))
        });
        let rendered = (|| -> io::Result<Option<assemble::Rendered>> {
            sink.begin(&Header {
                with_z,
                period_s: period,
                rows: None,
            })?;
            let mut renderer = Renderer::new(sink, render_shaping, filter, period, overlap);
            for msg in rx.iter() {
                match msg {
                    Planned::Blocks(blocks) => {
                        for (f, record) in blocks {
                            renderer.sink_mut().event(&Event::Junction(record))?;
                            renderer.push(f)?;
                        }
                        renderer.ready()?;
                    }
                    Planned::End { dwell_s, last } => {
                        renderer.sink_mut().event(&Event::Junction(last))?;
                        return renderer.finish(dwell_s).map(Some);
                    }
                }
            }
            Ok(None)
        })();
        // A failed write closes the channel, which stops the planning thread.
        drop(rx);
        let totals = planner.join().expect("planning thread");
        let rendered = rendered?;
        let totals = totals?;
        let rendered = rendered.expect("the planning thread ends with the program's end");
        let summary = Summary {
            blocks: totals.blocks,
            samples: rendered.samples,
            first_index: rendered.first_index,
            moves_z: totals.moves_z,
            regulation_ops: totals.regulation_ops,
            max_window_blocks: totals.max_window_blocks,
            warnings: totals.warnings,
            cycle_time_programmed_s: rendered.programmed_s,
            max_delta_mm2: totals.max_delta_mm2,
            start_mm: totals.start_mm,
            end_mm: totals.end_mm,
            tolerance_passes: totals.tolerance_passes,
        };
        sink.finish(&summary)?;
        Ok(summary)
    })
}

/// The planning half of [`run`], on the chunks of a reader thread: cuts and regulates,
/// and sends each block once both its junction speeds are final. Stops early (with no
/// error of its own) when the renderer has gone.
fn plan_chunks(
    reader: &mut Chunks,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    assume: Assume,
    shaping: &AxisShaping,
    tx: SyncSender<Planned>,
) -> Result<PlanTotals, Error> {
    let planner = Planner::new(machine, shaping);
    let mut builder = PathBuilder::new(opts.start_mm, machine, shaping.safety_pause_s());
    let mut reg = Regulator::new(&planner);
    let mut totals = PlanTotals::new(opts.start_mm);
    // Speed and block of the junction before the next one handed out (for V2).
    let mut before: Option<(f64, f64)> = None;
    let mut commands: Vec<Command> = Vec::new();
    let mut emitted = 0usize; // blocks sent to the renderer
    let mut warnings: Vec<PlanWarning> = Vec::new();
    let tol = machine.tolerance_mm2;
    let mut done = false;
    while !done {
        let (blocks, junctions, last, mm) = next_chunk(reader, &mut builder, &mut commands)?;
        let broken = if assume.no_mm_tolerance && mm {
            Some(Broken::MmTolerance)
        } else if assume.z_still && builder.moves_z() {
            Some(Broken::MovesZ)
        } else {
            None
        };
        if let Some(what) = broken {
            return Err(Error::Assumption {
                file: file.to_string(),
                what,
            });
        }
        done = last;
        if done && builder.is_empty() {
            return Err(Error::NoMotion {
                file: file.to_string(),
            });
        }
        if blocks.is_empty() && !done {
            continue;
        }
        let count = regulate(&mut reg, blocks, junctions, done, file)?;
        totals.max_window_blocks = totals.max_window_blocks.max(reg.window_blocks());
        // Blocks whose both junctions are final.
        let mut ready = Vec::with_capacity(count.saturating_sub(emitted));
        while emitted + 1 < count {
            let block = reg.block(emitted).clone();
            let start: &Junction = reg.junction(emitted);
            let (v_in, v_out) = (reg.speed(emitted), reg.speed(emitted + 1));
            let phases = block.phases(v_in, v_out);
            let new_run = emitted == 0 || start.run_break;
            let info = BlockInfo {
                start_mm: block.start_mm,
                end_mm: block.end_mm,
                feed_mm_s: block.feed_mm_s,
                phases,
                new_run,
                pause_s: if new_run { 0.0 } else { start.pause_s },
            };
            let record = junction_record(&reg, emitted, before, Some(info));
            if record.plan.delta_mm2 > tol {
                warnings.push(exceeds(start.line, record.plan.delta_mm2, tol));
            }
            totals.max_delta_mm2 = totals.max_delta_mm2.max(record.plan.delta_mm2);
            before = Some((v_in, 2.0 * block.accel_mm_s2 * block.length_mm));
            totals.end_mm = block.end_mm;
            let end = reg.junction(emitted + 1);
            ready.push((
                Final {
                    block,
                    phases,
                    new_run,
                    pause_s: info.pause_s,
                    dwell_s: start.dwell_s,
                    stop: stop_at(emitted + 1, end),
                },
                record,
            ));
            emitted += 1;
        }
        let mut gone = tx.send(Planned::Blocks(ready)).is_err();
        if done {
            let end = reg.junction(emitted);
            let last = junction_record(&reg, emitted, before, None);
            if last.plan.delta_mm2 > tol {
                warnings.push(exceeds(end.line, last.plan.delta_mm2, tol));
            }
            totals.max_delta_mm2 = totals.max_delta_mm2.max(last.plan.delta_mm2);
            gone |= tx
                .send(Planned::End {
                    dwell_s: end.dwell_s,
                    last,
                })
                .is_err();
        } else {
            reg.freeze(count);
        }
        if gone {
            break;
        }
    }
    totals.blocks = builder.len();
    totals.moves_z = builder.moves_z();
    totals.regulation_ops = reg.ops();
    warnings.extend(reg.take_warnings());
    totals.warnings = all_warnings(reader, &mut builder, warnings);
    Ok(totals)
}

/// The reader's, the block cutter's and the planner's warnings, in line order.
pub(crate) fn all_warnings(
    reader: &mut Chunks,
    builder: &mut PathBuilder,
    planner: Vec<PlanWarning>,
) -> Vec<PlanWarning> {
    let mut all: Vec<PlanWarning> = std::mem::take(&mut reader.warnings)
        .into_iter()
        .map(|w| PlanWarning {
            line: w.line,
            message: w.message,
        })
        .collect();
    all.extend(builder.take_warnings());
    all.extend(planner);
    all.sort_by_key(|w| w.line);
    all
}

/// Junction `g`'s record from the window; `before` is the speed at junction g − 1 and
/// 2·A·L of block g − 1 (V2 = √(V² + 2·A·L)), `block` the block that leaves it.
fn junction_record(
    reg: &Regulator,
    g: usize,
    before: Option<(f64, f64)>,
    block: Option<BlockInfo>,
) -> Box<JunctionRecord> {
    let f = reg.figures(g);
    let j = reg.junction(g);
    Box::new(JunctionRecord {
        index: g,
        line: j.line,
        plan: JunctionPlan {
            q_rad: f.q_rad,
            eta: f.eta,
            k: f.k,
            v1: f.v1,
            v2: before.map_or(0.0, |(v, two_al)| (v * v + two_al).sqrt()),
            v3: f.v3,
            cap: f.cap,
            speed: f.speed,
            delta_mm2: f.delta_mm2,
            delta_axis_mm: f.delta_axis_mm,
        },
        tolerance_mm: j.tolerance_mm,
        pause_s: j.pause_s,
        stop: j.stop,
        block,
        response_mm: None,
    })
}

/// Parse and plan only (junction speeds of every block, handed out as they become final),
/// for throughput measurements of those stages: returns (blocks, regulation ops).
pub fn plan_only<R: BufRead + Send>(
    src: R,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    mut speed: impl FnMut(usize, f64),
) -> Result<(usize, usize), Error> {
    let reader = Reader::new(src, file, opts).map_err(ReadError::from)?;
    with_reader_thread(reader, |reader| {
        plan_only_chunks(reader, file, machine, opts, &mut speed)
    })
}

fn plan_only_chunks(
    reader: &mut Chunks,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    speed: &mut impl FnMut(usize, f64),
) -> Result<(usize, usize), Error> {
    let shaping = AxisShaping::for_machine(machine);
    let planner = Planner::new(machine, &shaping);
    let mut builder = PathBuilder::new(opts.start_mm, machine, shaping.safety_pause_s());
    let mut reg = Regulator::new(&planner);
    let mut commands = Vec::new();
    let mut handed = 0;
    let mut done = false;
    while !done {
        let (blocks, junctions, last, _) = next_chunk(reader, &mut builder, &mut commands)?;
        done = last;
        if blocks.is_empty() && !done {
            continue;
        }
        let count = regulate(&mut reg, blocks, junctions, done, file)?;
        while handed < count {
            speed(handed, reg.speed(handed));
            handed += 1;
        }
        if !done {
            reg.freeze(count);
        }
    }
    Ok((builder.len(), reg.ops()))
}

/// Reads the next chunk of commands into the block cutter and takes what it cut: the
/// blocks, their junctions (with the final one once the program has ended), whether it
/// has, and whether a command it took asks for a corner tolerance in mm (`G64 P`).
pub(crate) fn next_chunk(
    reader: &mut Chunks,
    builder: &mut PathBuilder,
    commands: &mut Vec<Command>,
) -> Result<(Vec<Block>, Vec<Junction>, bool, bool), Error> {
    let more = reader.next(commands)?;
    let mut mm = false;
    for c in commands.iter() {
        mm |= asks_mm_tolerance(c);
        if !builder.push(c) {
            break;
        }
    }
    let done = !more || builder.ended();
    if !done {
        let (b, j) = builder.take();
        return Ok((b, j, false, mm));
    }
    builder.close();
    let (b, mut j) = builder.take();
    j.push(builder.take_last_junction());
    Ok((b, j, true, mm))
}

/// Takes a chunk's blocks into the look-ahead window and settles it: how many of the
/// window's junctions (counted from the program's start) are final.
fn regulate(
    reg: &mut Regulator,
    blocks: Vec<Block>,
    junctions: Vec<Junction>,
    done: bool,
    file: &str,
) -> Result<usize, Error> {
    reg.extend(blocks, junctions, done);
    let open = reg.settle();
    if reg.overrun() {
        return Err(Error::WindowOverrun {
            file: file.to_string(),
            line: reg.first_line(),
        });
    }
    Ok(reg.final_count(open))
}

/// A chunk of commands read ahead: the commands, whether more may follow, and the
/// warnings of the lines they came from.
type Chunk = Result<(Vec<Command>, bool, Vec<crate::parse::Warning>), ReadError>;

/// The chunks of commands a reader thread reads ahead, in order.
pub(crate) struct Chunks {
    rx: std::sync::mpsc::Receiver<Chunk>,
    spare: std::sync::mpsc::Sender<Vec<Command>>,
    /// Warnings of the chunks taken so far (those of chunks read ahead but never taken
    /// are not the program's: they lie after its end).
    warnings: Vec<crate::parse::Warning>,
}

impl Chunks {
    /// The next chunk into `commands` (replacing what was there); false once the program
    /// has no more.
    fn next(&mut self, commands: &mut Vec<Command>) -> Result<bool, ReadError> {
        let Ok(chunk) = self.rx.recv() else {
            commands.clear();
            return Ok(false);
        };
        let (mut got, more, warnings) = chunk?;
        std::mem::swap(commands, &mut got);
        let _ = self.spare.send(got);
        self.warnings.extend(warnings);
        Ok(more)
    }
}

/// Runs `consume` on the chunks `reader` reads on a thread of its own, a few chunks ahead:
/// the same commands, errors and warnings, in the same order, as reading in place.
fn with_reader_thread<R: BufRead + Send, T>(
    mut reader: Reader<'_, R>,
    consume: impl FnOnce(&mut Chunks) -> T,
) -> T {
    let (tx, rx) = std::sync::mpsc::sync_channel::<Chunk>(4);
    let (spare_tx, spare_rx) = std::sync::mpsc::channel::<Vec<Command>>();
    std::thread::scope(|scope| {
        scope.spawn(move || loop {
            let mut commands = spare_rx.try_recv().unwrap_or_default();
            commands.clear();
            let chunk = reader
                .read_into(&mut commands, 2048)
                .map(|more| (commands, more, reader.take_warnings()));
            let last = !matches!(chunk, Ok((_, true, _)));
            // A closed channel: the consumer has what it needs.
            if tx.send(chunk).is_err() || last {
                return;
            }
        });
        let mut chunks = Chunks {
            rx,
            spare: spare_tx,
            warnings: Vec::new(),
        };
        consume(&mut chunks)
        // Dropping the chunks closes the channel, which stops a reader still ahead.
    })
}

/// `G64 P` with a positive tolerance: the corner tolerance in mm of issue 7.
pub fn asks_mm_tolerance(c: &Command) -> bool {
    matches!(
        c,
        Command::ExactStop {
            on: false,
            tolerance_mm: Some(p),
            ..
        } if *p > 0.0
    )
}

/// The stop at junction `index`, if it is one.
pub fn stop_at(index: usize, j: &Junction) -> Option<Stop> {
    j.stop.map(|reason| Stop {
        junction: index,
        line: j.line,
        reason,
        pause_s: j.pause_s,
        dwell_s: j.dwell_s,
    })
}

/// The warning of a junction whose δ̂ exceeds the tolerance even at rest.
pub(crate) fn exceeds(line: usize, delta: f64, tol: f64) -> PlanWarning {
    PlanWarning {
        line,
        message: format!(
            "corner deviation index {delta:.3} mm² exceeds the tolerance {tol} mm² even at rest"
        ),
    }
}
