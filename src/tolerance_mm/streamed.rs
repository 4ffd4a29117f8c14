//! The mm search on a sliding window of blocks, so that the mm mode streams like the
//! default one: memory that does not grow with the program, rows out of the one
//! streaming renderer into any sink.
//!
//! **Rounds.** Blocks are taken in as they are read. Once the window holds
//! [`ROUND_BLOCKS`] blocks past its last final junction (and enough path length), the
//! search ([`super::search`]) runs on the whole window: its end is treated as a stop, its
//! start as a standstill, and its first junctions, final already, are held at their
//! speeds (a cap equal to the speed, no search, no regulation, their pauses in the path).
//!
//! **What is exact.** Let S = 1.01·Vmax²/2A + 1 µm (the braking distance of
//! [`crate::plan::regulate`]): the window's planned speeds equal the whole program's at
//! every junction more than S from both of its ends, for the same caps (the backward pass
//! from a stop and the forward pass from a standstill meet the true chains within S). A
//! junction's measurement reads the written command within the margin (shapers, delay,
//! compensation overlap) and the nearest-segment window, and the search lowers the
//! neighbours within one shaper span of a violator: all within R = S + Vmax·(margin +
//! shaper span) + half window of path. So the junctions within S + R of the window's
//! end are open; a junction is final once it lies `lag` = 3·R + the regulation's own lag
//! behind the first open one, and [`LAG_JUNCTIONS`] junctions. The window then drops
//! what lies more than S + R behind the last final junction.
//!
//! **Checks.** A fixed junction whose planned speed moves (a lowering reached back past
//! the lag) or that the search would have lowered with a neighbour is counted
//! ([`Stats::overruns`], [`Stats::held_back`]); the tests hold both at zero and the
//! speeds to the whole-program [`super::oracle`] within the search's bracket.

use super::search::{Search, Window};
use super::{fastest_feed, Outcome, Rendering};
use crate::compensate::Butterworth;
use crate::machine::Machine;
use crate::parse::ParseOptions;
use crate::plan::regulate::Regulator;
use crate::plan::{Block, Junction, JunctionPlan, Path, PathBuilder, Plan, PlanOptions};
use crate::plan::{PlanWarning, Planner};
use crate::profile::runs;
use crate::shape::AxisShaping;
use crate::sink::BlockInfo;
use crate::stream::{self, Assume, Broken, Chunks, Error, Final, PlanTotals, Planned, Stop};
use crate::stream::{JunctionRecord, RowSink, Summary};
use crate::trajectory::render;
use std::collections::VecDeque;
use std::io::BufRead;
use std::sync::mpsc::SyncSender;

/// Blocks past the last final junction that start a round of the search.
pub const ROUND_BLOCKS: usize = 3072;
/// A final junction also lies at least this many junctions behind the first open one.
pub const LAG_JUNCTIONS: usize = 64;

/// What the streamed search did.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    /// Rounds of the search (windows searched).
    pub rounds: usize,
    /// Passes (plan + render + measure) over all rounds.
    pub passes: usize,
    /// Samples rendered by the search over all passes.
    pub rendered: u64,
    /// Largest number of blocks held by the window.
    pub max_window_blocks: usize,
    /// Single-junction lowerings of the Eq. 17 regulation, over all rounds.
    pub regulation_ops: usize,
    /// Fixed junctions whose planned speed moved in a later round.
    pub overruns: usize,
    /// Times a fixed junction would have been lowered with a violating neighbour.
    pub held_back: usize,
}

/// A final junction, with the block that leaves it.
#[derive(Debug, Clone)]
pub struct Done {
    /// Global junction index.
    pub index: usize,
    /// The junction with the search's pause and stop.
    pub junction: Junction,
    /// The planner's figures when it became final.
    pub plan: JunctionPlan,
    /// Measured deviation near it, mm.
    pub measured_mm: f64,
    /// With `tolerance_on: machine`, the predicted response's, mm.
    pub response_mm: Option<f64>,
    /// The search's cap (infinite where it lowered nothing), mm/s.
    pub cap_mm_s: f64,
    /// The pause the search added, s.
    pub extra_pause_s: f64,
    /// The block that leaves it, the speed at that block's end and the stop there (None
    /// at the program's last junction).
    pub block: Option<(Block, f64, Option<Stop>)>,
}

/// A final junction waiting for the next one (its block's end speed).
#[derive(Debug, Clone, Copy)]
struct Figures {
    plan: JunctionPlan,
    measured_mm: f64,
    response_mm: Option<f64>,
    cap_mm_s: f64,
    extra_pause_s: f64,
}

/// The sliding window of the streamed search.
pub struct Driver<'a> {
    search: Search<'a>,
    round_blocks: usize,
    settle_mm: f64,
    /// The regulation's own lag ([`Regulator::lag_mm`]), needed once a junction without
    /// a tolerance (Eq. 17 regulated) has been seen.
    regulation_lag_mm: f64,
    regulated_seen: bool,
    tolerance_mm2: f64,
    /// Global index of the window's first junction and block.
    base: usize,
    blocks: Vec<Block>,
    /// The junction at the start of every block (the program's end once it has ended).
    junctions: Vec<Junction>,
    /// Path length at every junction from the window's start, mm.
    pos: Vec<f64>,
    /// Final speeds and figures of the window's first junctions.
    speeds: Vec<f64>,
    figures: Vec<Figures>,
    /// Start of the block that leaves each final junction on its run's clock, modulo the
    /// sample period (where its samples fall).
    phase: Vec<f64>,
    /// Global count of final junctions, and of those handed out.
    committed: usize,
    emitted: usize,
    ended: bool,
    moves_z: bool,
    /// Blocks pushed but not yet in the window, and the program's end junction.
    pending: VecDeque<(Block, Junction)>,
    end: Option<Junction>,
    /// After a round that made nothing final (a few long blocks at the window's end), the
    /// next waits until the window's end reaches this global block count.
    grow_to: usize,
    warnings: Vec<PlanWarning>,
    pub stats: Stats,
}

impl<'a> Driver<'a> {
    /// A driver for a program whose fastest programmed feed is `fastest_feed_mm_s`.
    pub fn new(
        planner: &'a Planner,
        shaping: &'a AxisShaping,
        filter: Option<&'a Butterworth>,
        fastest_feed_mm_s: f64,
        round_blocks: usize,
    ) -> Self {
        let search = Search::new(
            planner,
            shaping,
            filter,
            fastest_feed_mm_s,
            Rendering::Windowed,
        );
        let m = &planner.machine;
        let reg = Regulator::new(planner);
        let settle_mm = reg.settle_mm();
        Driver {
            search,
            round_blocks: round_blocks.max(2 * LAG_JUNCTIONS),
            settle_mm,
            regulation_lag_mm: reg.lag_mm(),
            regulated_seen: false,
            tolerance_mm2: m.tolerance_mm2,
            base: 0,
            blocks: Vec::new(),
            junctions: Vec::new(),
            pos: vec![0.0],
            speeds: Vec::new(),
            figures: Vec::new(),
            phase: Vec::new(),
            committed: 0,
            emitted: 0,
            ended: false,
            moves_z: false,
            pending: VecDeque::new(),
            end: None,
            grow_to: 0,
            warnings: Vec::new(),
            stats: Stats::default(),
        }
    }

    /// Takes blocks with their starting junctions (and the end junction when `ended`),
    /// and hands out the junctions that became final, in order. The rounds start at the
    /// same blocks however the program is cut into pushes.
    pub fn push(&mut self, blocks: Vec<Block>, junctions: Vec<Junction>, ended: bool) -> Vec<Done> {
        let mut junctions = junctions.into_iter();
        self.pending
            .extend(blocks.into_iter().zip(junctions.by_ref()));
        if ended {
            self.end = junctions.next();
        }
        let mut done = Vec::new();
        loop {
            while !self.round_due() {
                let Some((b, j)) = self.pending.pop_front() else {
                    break;
                };
                self.take(b, j);
            }
            if self.round_due() {
                done.extend(self.round());
                continue;
            }
            if ended && !self.ended {
                self.ended = true;
                self.junctions.push(
                    self.end
                        .take()
                        .expect("an ended program has its end junction"),
                );
                done.extend(self.round());
            }
            return done;
        }
    }

    /// Moves one block into the window.
    fn take(&mut self, b: Block, j: Junction) {
        let p = self.pos.last().copied().unwrap_or(0.0) + b.length_mm;
        self.pos.push(p);
        self.moves_z |= b.start_mm[2] != b.end_mm[2];
        self.regulated_seen |= j.tolerance_mm.is_none() && !self.blocks.is_empty();
        self.blocks.push(b);
        self.junctions.push(j);
    }

    /// Whether the window holds enough open blocks and path for a round.
    fn round_due(&self) -> bool {
        let nb = self.blocks.len();
        let fixed = (self.committed - self.base).min(nb);
        nb - fixed >= self.round_blocks && self.base + nb >= self.grow_to
    }

    /// The warnings of the junctions handed out so far (taken).
    pub fn take_warnings(&mut self) -> Vec<PlanWarning> {
        std::mem::take(&mut self.warnings)
    }

    /// One round: the search on the window, the new final junctions handed out, the
    /// window moved on.
    fn round(&mut self) -> Vec<Done> {
        let nb = self.blocks.len();
        let mut junctions = self.junctions.clone();
        if !self.ended {
            // The window's open end, a stop to the planner.
            junctions.push(Junction::free(self.blocks[nb - 1].line, None));
        }
        let path = Path {
            blocks: self.blocks.clone(),
            junctions,
            start_mm: self.blocks[0].start_mm,
            moves_z: self.moves_z,
            warnings: Vec::new(),
        };
        let fixed = self.committed - self.base;
        let (path, shift) = self.aligned(path, fixed);
        let mut held = vec![0.0; shift];
        held.extend_from_slice(&self.speeds[..fixed]);
        let settled = self.search.run(Window {
            path: &path,
            fixed: &held,
        });
        self.stats.rounds += 1;
        self.stats.passes += settled.passes;
        self.stats.rendered += settled.rendered;
        self.stats.max_window_blocks = self.stats.max_window_blocks.max(nb);
        self.stats.regulation_ops += settled.plan.passes - 1;
        self.stats.held_back += settled.held_back;
        self.stats.overruns += (0..fixed)
            .filter(|&j| {
                self.pos[j] >= self.settle_mm && settled.plan.speeds[j + shift] != self.speeds[j]
            })
            .count();
        let reach = Reach {
            pos: &self.pos,
            times: &self.search.timeline(&settled.plan).junction_s[shift..],
            settle_mm: self.settle_mm,
            margin_s: self.search.lead_s() + self.search.group_window_s,
            half_window_mm: self.search.half_window_mm,
        };
        let commit = self.commit_point(&reach, nb, fixed);
        let keep_from = reach.hop(commit).saturating_sub(1);
        let starts = block_starts(&settled.plan);
        let period = self.search.period_s;
        for j in fixed..commit {
            let k = j + shift;
            self.speeds.push(settled.plan.speeds[k]);
            self.phase
                .push(starts.get(k).map_or(0.0, |t| t.rem_euclid(period)));
            self.figures.push(Figures {
                plan: settled.plan.junctions[k],
                measured_mm: settled.measured[k],
                response_mm: settled.response.as_ref().map(|r| r[k]),
                cap_mm_s: settled.caps[k],
                extra_pause_s: settled.extra_pause_s[k],
            });
            self.junctions[j] = settled.plan.path.junctions[k].clone();
            let delta = settled.plan.junctions[k].delta_mm2;
            if self.junctions[j].tolerance_mm.is_none() && delta > self.tolerance_mm2 {
                let line = self.junctions[j].line;
                self.warnings
                    .push(stream::exceeds(line, delta, self.tolerance_mm2));
            }
        }
        self.warnings.extend(
            settled
                .not_held
                .into_iter()
                .filter(|(k, _)| (fixed + shift..commit + shift).contains(k))
                .map(|(_, w)| w),
        );
        if self.base + commit == self.committed {
            self.grow_to = self.base + nb + nb / 2 + 1;
        }
        self.committed = self.base + commit;
        let done = self.hand_out(commit);
        self.slide(commit, keep_from);
        done
    }

    /// The window's path laid so that its samples fall where the whole program's do. The
    /// window's first run starts from a standstill, so its clock differs from the
    /// program's by the time the standstill costs; where the open junctions lie in that
    /// run, a block of no length with a pause of that difference modulo the sample period
    /// goes in front (returns 1, the junctions put in front; 0 when none is needed).
    fn aligned(&self, path: Path, fixed: usize) -> (Path, usize) {
        if self.base == 0 || fixed == 0 || path.junctions[0].run_break {
            return (path, 0);
        }
        let n_j = path.junctions.len();
        let options = PlanOptions {
            extra_caps: Some(
                (0..n_j)
                    .map(|j| self.speeds.get(j).copied().unwrap_or(f64::INFINITY))
                    .collect(),
            ),
            regulated: Some(vec![false; n_j]),
        };
        let plan = self.search.planner.plan_with(path.clone(), &options);
        let first = &runs(&plan)[0];
        let last = fixed - 1;
        if first.end_block <= last {
            // The open junctions start a run of their own, on the program's clock.
            return (path, 0);
        }
        let period = self.search.period_s;
        let pause = (self.phase[last] - first.block_start_s[last]).rem_euclid(period);
        let Path {
            mut blocks,
            mut junctions,
            start_mm,
            moves_z,
            warnings,
        } = path;
        let b = &blocks[0];
        blocks.insert(
            0,
            Block {
                end_mm: b.start_mm,
                length_mm: 0.0,
                carry: None,
                ..b.clone()
            },
        );
        let mut start = junctions[0].clone();
        (start.stop, start.dwell_s, start.pause_s) = (None, 0.0, pause);
        junctions.insert(1, start);
        junctions[0].pause_s = 0.0;
        let path = Path {
            blocks,
            junctions,
            start_mm,
            moves_z,
            warnings,
        };
        (path, 1)
    }

    /// How many of the window's junctions are final after its search: those
    /// [`LAG_HOPS`] hops (and [`LAG_JUNCTIONS`] junctions, and the regulation's lag where
    /// it works) behind the first junction whose measurement can read an inexact speed.
    fn commit_point(&self, reach: &Reach, nb: usize, fixed: usize) -> usize {
        if self.ended {
            return nb + 1;
        }
        let end = self.pos[nb];
        let inexact = self.pos.partition_point(|&p| p <= end - self.settle_mm);
        let first_open = reach.measured_back(inexact);
        let mut c = first_open;
        for _ in 0..LAG_HOPS {
            c = reach.hop(c);
        }
        if self.regulated_seen {
            let target = self.pos[first_open] - self.regulation_lag_mm;
            c = c.min(self.pos.partition_point(|&p| p < target));
        }
        c.min(first_open.saturating_sub(LAG_JUNCTIONS)).max(fixed)
    }

    /// The final junctions whose block's end is final too (and the program's end).
    fn hand_out(&mut self, commit: usize) -> Vec<Done> {
        let nb = self.blocks.len();
        let from = self.emitted - self.base;
        let upto = if self.ended {
            nb + 1
        } else {
            commit.saturating_sub(1)
        };
        let done: Vec<Done> = (from..upto)
            .map(|j| {
                let f = self.figures[j];
                let block = (j < nb).then(|| {
                    let next = &self.junctions[j + 1];
                    let stop = stream::stop_at(self.base + j + 1, next);
                    (self.blocks[j].clone(), self.speeds[j + 1], stop)
                });
                Done {
                    index: self.base + j,
                    junction: self.junctions[j].clone(),
                    plan: f.plan,
                    measured_mm: f.measured_mm,
                    response_mm: f.response_mm,
                    cap_mm_s: f.cap_mm_s,
                    extra_pause_s: f.extra_pause_s,
                    block,
                }
            })
            .collect();
        self.emitted = self.emitted.max(self.base + upto);
        done
    }

    /// Drops the blocks before junction `keep_from` (one hop behind the last final
    /// junction `commit − 1`: what the next round's first open junction can read).
    fn slide(&mut self, commit: usize, keep_from: usize) {
        if self.ended || commit == 0 {
            return;
        }
        let k = keep_from.min(commit - 1).min(self.emitted - self.base);
        if k == 0 {
            return;
        }
        self.blocks.drain(..k);
        self.junctions.drain(..k);
        self.speeds.drain(..k);
        self.figures.drain(..k);
        self.phase.drain(..k);
        let shift = self.pos[k];
        self.pos.drain(..k);
        for p in &mut self.pos {
            *p -= shift;
        }
        self.base += k;
    }
}

/// Hops of [`Reach::hop`] between the first open junction and the last final one.
pub const LAG_HOPS: usize = 3;

/// How far back a change reaches, on one window's plan.
struct Reach<'r> {
    /// Path length and time (runs apart by more than any margin) at every junction.
    pos: &'r [f64],
    times: &'r [f64],
    settle_mm: f64,
    /// The written command's reach into the motion and the grouping of neighbours, s.
    margin_s: f64,
    half_window_mm: f64,
}

impl Reach<'_> {
    /// The first junction whose measurement can read the motion at junction `u`: within
    /// the margin in time, then the nearest-segment window in path.
    fn measured_back(&self, u: usize) -> usize {
        let t = self.times[u.min(self.times.len() - 1)] - self.margin_s;
        let a = self.times.partition_point(|&x| x < t);
        let s = self.pos[a] - self.half_window_mm;
        self.pos.partition_point(|&p| p < s)
    }

    /// One hop back from junction `u`: a speed change at `u` reaches S behind it (the
    /// backward pass), and the measurements that read that motion further.
    fn hop(&self, u: usize) -> usize {
        let s = self.pos[u.min(self.pos.len() - 1)] - self.settle_mm;
        self.measured_back(self.pos.partition_point(|&p| p < s))
    }
}

/// The start of every block on its run's clock, s.
fn block_starts(plan: &Plan) -> Vec<f64> {
    runs(plan)
        .into_iter()
        .flat_map(|r| r.block_start_s)
        .collect()
}

/// The mm search fed a path held in memory, `round_blocks` blocks at a time, its final
/// junctions collected into a plan and rendered (the in-memory pipeline's mm mode).
pub fn plan_in_memory(
    planner: &Planner,
    path: Path,
    machine: &Machine,
    shaping: &AxisShaping,
    round_blocks: usize,
) -> Outcome {
    let filter = Butterworth::for_machine(machine, shaping);
    let mut driver = Driver::new(
        planner,
        shaping,
        filter.as_ref(),
        fastest_feed(&path),
        round_blocks,
    );
    let Path {
        blocks,
        junctions,
        start_mm,
        moves_z,
        warnings,
    } = path;
    let n = blocks.len();
    let done = driver.push(blocks, junctions, true);
    let mut plan_warnings = warnings;
    plan_warnings.extend(driver.take_warnings());
    let stats = driver.stats;
    let mut out_blocks = Vec::with_capacity(n);
    let mut out_junctions = Vec::with_capacity(n + 1);
    let (mut speeds, mut figures) = (Vec::with_capacity(n + 1), Vec::with_capacity(n + 1));
    let (mut measured, mut caps, mut extra) = (Vec::new(), Vec::new(), Vec::new());
    let mut response = Vec::new();
    for d in done {
        speeds.push(d.plan.speed);
        figures.push(d.plan);
        measured.push(d.measured_mm);
        response.extend(d.response_mm);
        caps.push(d.cap_mm_s);
        extra.push(d.extra_pause_s);
        out_junctions.push(d.junction);
        if let Some((b, _, _)) = d.block {
            out_blocks.push(b);
        }
    }
    let plan = Plan {
        path: Path {
            blocks: out_blocks,
            junctions: out_junctions,
            start_mm,
            moves_z,
            warnings: Vec::new(),
        },
        speeds,
        junctions: figures,
        accel_mm_s2: machine.accel_mm_s2,
        tolerance_mm2: machine.tolerance_mm2,
        passes: 1 + stats.regulation_ops,
        warnings: plan_warnings,
    };
    let trajectory = render(&plan, shaping, filter.as_ref(), machine.sample_period_s);
    // Held by the search with `tolerance_on: machine`; else measured here, for the report,
    // where the machine has a model.
    let response_mm = (response.len() == measured.len())
        .then_some(response)
        .or_else(|| {
            let p = crate::response::Plants::for_machine(machine, shaping)?;
            let hw = super::half_window_mm(&plan.path, shaping);
            Some(super::measure_in(
                &plan,
                &p.respond(&trajectory),
                shaping,
                hw,
            ))
        });
    Outcome {
        plan,
        trajectory,
        response_mm,
        measured_mm: measured,
        passes: stats.passes,
        pauses: extra.iter().filter(|&&p| p > 0.0).count(),
        rendered_samples: stats.rendered,
        caps_mm_s: caps,
        extra_pause_s: extra,
    }
}

/// What the streamed mm mode needs to know of the whole program before it starts.
#[derive(Debug, Clone, Copy)]
pub struct MmRun {
    /// The fastest programmed feed, mm/s (the measurement's nearest-segment window).
    pub fastest_feed_mm_s: f64,
    /// `--tolerance` was given (mm²): the first junction under a `G64 P` says which wins.
    pub tolerance_flag: Option<f64>,
}

/// [`stream::run_assuming`] in mm mode: the same reader, renderer and sinks, the junction
/// speeds from the streamed search.
pub fn run<R: BufRead + Send, S: RowSink>(
    src: R,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    assume: Assume,
    mm: MmRun,
    sink: &mut S,
) -> Result<Summary, Error> {
    let shaping = AxisShaping::for_machine(machine);
    let filter = Butterworth::for_machine(machine, &shaping);
    stream::run_planned(
        src,
        file,
        machine,
        opts,
        !assume.z_still,
        (&shaping, filter.as_ref()),
        sink,
        |chunks, shaping, tx| plan_chunks(chunks, file, machine, opts, assume, shaping, mm, tx),
    )
}

/// The planning half in mm mode: cuts blocks, runs the streamed search on them, and
/// sends each block once both its junctions are final.
#[allow(clippy::too_many_arguments)]
fn plan_chunks(
    reader: &mut Chunks,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    assume: Assume,
    shaping: &AxisShaping,
    mm: MmRun,
    tx: SyncSender<Planned>,
) -> Result<PlanTotals, Error> {
    let planner = Planner::new(machine, shaping);
    let filter = Butterworth::for_machine(machine, shaping);
    let mut driver = Driver::new(
        &planner,
        shaping,
        filter.as_ref(),
        mm.fastest_feed_mm_s,
        ROUND_BLOCKS,
    );
    let mut builder = PathBuilder::new(opts.start_mm, machine, shaping.safety_pause_s());
    let mut totals = PlanTotals::new(opts.start_mm);
    let mut commands = Vec::new();
    let mut note: Option<PlanWarning> = None;
    loop {
        let (blocks, junctions, last, _) = stream::next_chunk(reader, &mut builder, &mut commands)?;
        if assume.z_still && builder.moves_z() {
            return Err(Error::Assumption {
                file: file.to_string(),
                what: Broken::MovesZ,
            });
        }
        if last && builder.is_empty() {
            return Err(Error::NoMotion {
                file: file.to_string(),
            });
        }
        if blocks.is_empty() && !last {
            continue;
        }
        let mut ready = Vec::new();
        let mut end = None;
        for d in driver.push(blocks, junctions, last) {
            totals.max_delta_mm2 = totals.max_delta_mm2.max(d.plan.delta_mm2);
            if let (None, Some(flag), Some(p)) = (&note, mm.tolerance_flag, d.junction.tolerance_mm)
            {
                note = Some(flag_note(flag, d.junction.line, p));
            }
            let dwell_s = d.junction.dwell_s;
            match handed_out(d) {
                (Some(f), record) => {
                    totals.end_mm = f.block.end_mm;
                    ready.push((f, record));
                }
                (None, record) => end = Some((record, dwell_s)),
            }
        }
        let mut gone = tx.send(Planned::Blocks(ready)).is_err();
        if let Some((last, dwell_s)) = end {
            gone |= tx.send(Planned::End { dwell_s, last }).is_err();
        }
        if gone || last {
            break;
        }
    }
    totals.blocks = builder.len();
    totals.moves_z = builder.moves_z();
    totals.regulation_ops = driver.stats.regulation_ops;
    totals.max_window_blocks = driver.stats.max_window_blocks;
    totals.tolerance_passes = driver.stats.passes;
    let mut warnings = driver.take_warnings();
    warnings.extend(note);
    totals.warnings = stream::all_warnings(reader, &mut builder, warnings);
    Ok(totals)
}

/// A final junction as the renderer and the sinks take it: the block that leaves it
/// (None at the program's end) and its record.
fn handed_out(d: Done) -> (Option<Final>, Box<JunctionRecord>) {
    let j = &d.junction;
    let new_run = d.index == 0 || j.run_break;
    let pause_s = if new_run { 0.0 } else { j.pause_s };
    let (fin, info) = match d.block {
        Some((block, v_out, stop)) => {
            let phases = block.phases(d.plan.speed, v_out);
            let info = BlockInfo {
                start_mm: block.start_mm,
                end_mm: block.end_mm,
                feed_mm_s: block.feed_mm_s,
                phases,
                new_run,
                pause_s,
            };
            let fin = Final {
                block,
                phases,
                new_run,
                pause_s,
                dwell_s: j.dwell_s,
                stop,
            };
            (Some(fin), Some(info))
        }
        None => (None, None),
    };
    let record = Box::new(JunctionRecord {
        index: d.index,
        line: j.line,
        plan: d.plan,
        tolerance_mm: j.tolerance_mm,
        pause_s: j.pause_s,
        stop: j.stop,
        block: info,
        response_mm: d.response_mm,
    });
    (fin, record)
}

/// The note at the first junction under a program's `G64 P` when `--tolerance` was
/// given: the program's tolerance wins there.
pub fn flag_note(flag: f64, line: usize, p: f64) -> PlanWarning {
    PlanWarning {
        line,
        message: format!(
            "the program's G64 P{p} (a corner tolerance of {p} mm) wins over --tolerance \
             {flag} mm² from here on; --tolerance applies only where no G64 P is in force \
             (--tolerance-mm MM sets one mm tolerance everywhere, over the program's)"
        ),
    }
}
