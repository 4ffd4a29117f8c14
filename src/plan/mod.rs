//! Planning: from parsed commands to blocks and junction speeds.
//!
//! - [`build_path`]: straight blocks, feeds clamped to the machine, and every junction's
//!   stop rule (explicit stops, reversals, G61, safety stops with their pauses).
//! - [`plan`]: the caps of section 4.1 (Eq. 21 with η(q), the curvature cap, feeds, Vmax),
//!   the look-ahead of section 4.3 (Eq. 22), and the deviation regulation of section 4.1
//!   (k lowered until δ̂ ≤ tolerance, Eq. 17), re-planning only what a lowered junction
//!   can reach.

pub mod deviation;
pub mod phases;
pub mod regulate;

use crate::machine::Machine;
use crate::parse::{Command, StopKind};
use crate::shape::AxisShaping;
#[cfg(test)]
use deviation::Event;
use deviation::{AxisIntegrals, Estimator, SumTree, Sums, DENSE_LEGS};
pub use phases::Phases;
use regulate::Regulator;
use serde::Serialize;
use std::f64::consts::PI;

/// Lengths below this are zero-length moves and are dropped.
pub const MIN_LENGTH_MM: f64 = 1e-9;

/// One straight move of the program.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    pub start_mm: [f64; 3],
    pub end_mm: [f64; 3],
    pub length_mm: f64,
    /// Unit direction u.
    pub dir: [f64; 3],
    /// Feed of the block, mm/s, already clamped to the machine (rapid speed for G0) and
    /// to every axis's speed limit along the block.
    pub feed_mm_s: f64,
    /// Path acceleration of the block: A, lowered by every axis's acceleration limit along
    /// the block, mm/s².
    pub accel_mm_s2: f64,
    pub rapid: bool,
    /// G-code line that programmed the block.
    pub line: usize,
    /// The carried axes (`--extra-axes carry`) at the block's start and end, linear in
    /// the distance along it; None when the program carries none.
    pub carry: Option<Box<Carried>>,
}

/// The values of the carried axes ([`crate::parse::CARRIED`]) along a block.
#[derive(Debug, Clone, PartialEq)]
pub struct Carried {
    pub from: [f64; 7],
    pub to: [f64; 7],
    /// The axes the program named up to the block (bit i for `CARRIED[i]`).
    pub axes: u8,
}

impl Block {
    /// The block's trapezoid between entry and exit speeds.
    pub fn phases(&self, v_in: f64, v_out: f64) -> Phases {
        Phases::new(
            self.length_mm,
            v_in,
            v_out,
            self.feed_mm_s,
            self.accel_mm_s2,
        )
    }
}

/// What a δ̂ estimate reads of a block's feed profile: the phases that last at least
/// [`crate::profile::MIN_PHASE_S`], as [`Phases::segments`] lists them. The regulator keeps
/// one per block and renews it when an end speed changes, so the estimates of the junctions
/// behind do not each rebuild the trapezoid.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Segments {
    count: usize,
    dur: [f64; 3],
    acc: [f64; 3],
}

impl Segments {
    pub(crate) fn of(ph: &Phases) -> Self {
        let mut me = Segments::default();
        for (d, a) in ph.segments() {
            me.dur[me.count] = d;
            me.acc[me.count] = a;
            me.count += 1;
        }
        me
    }

    /// [`Phases::first_accel`].
    fn first_accel(&self) -> f64 {
        if self.count > 0 {
            self.acc[0]
        } else {
            0.0
        }
    }

    /// [`Phases::last_accel`].
    fn last_accel(&self) -> f64 {
        if self.count > 0 {
            self.acc[self.count - 1]
        } else {
            0.0
        }
    }
}

/// What a δ̂ walk reads at junction i and along block i, computed once per change of the
/// speeds it depends on (V at i − 1, i, i + 1) rather than by every walk that passes: the
/// junction's event (a velocity step and a slope change; at a rest, the slope change
/// before and after the pause), then the block's phases and the slope change between
/// each two of them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Leg {
    step: [f64; 3],
    slope: [f64; 3],
    /// At a rest: the slope change when motion resumes.
    resume: [f64; 3],
    rest: bool,
    /// A rest that the walk does not cross (a run break or the end).
    ends_walk: bool,
    pause_s: f64,
    phases: usize,
    dur: [f64; 3],
    /// Whether the path acceleration changes between phase i and i + 1, and by how much
    /// per axis.
    changes: [bool; 2],
    change: [[f64; 3]; 2],
}

impl Leg {
    /// Junction j's leg: `segs[b]` is block b's profile between the speeds at b and b + 1;
    /// junction `blocks.len()` is an end.
    pub(crate) fn new(
        blocks: &[Block],
        junctions: &[Junction],
        speeds: &[f64],
        segs: &[Segments],
        j: usize,
    ) -> Self {
        let n = blocks.len();
        let zero = [0.0; 3];
        let u_in = if j > 0 { blocks[j - 1].dir } else { zero };
        let a_in = if j > 0 { segs[j - 1].last_accel() } else { 0.0 };
        let u_out = if j < n { blocks[j].dir } else { zero };
        let a_out = if j < n { segs[j].first_accel() } else { 0.0 };
        let v = speeds[j];
        let junction = &junctions[j];
        let rest = junction.pause_s > 0.0 || junction.run_break;
        let mut me = Leg {
            step: std::array::from_fn(|a| v * (u_out[a] - u_in[a])),
            rest,
            ends_walk: junction.run_break || j == n,
            pause_s: junction.pause_s,
            ..Leg::default()
        };
        if rest {
            me.slope = std::array::from_fn(|a| -a_in * u_in[a]);
            me.resume = std::array::from_fn(|a| a_out * u_out[a]);
        } else {
            me.slope = std::array::from_fn(|a| a_out * u_out[a] - a_in * u_in[a]);
        }
        if j < n {
            let sg = &segs[j];
            let u = blocks[j].dir;
            me.phases = sg.count;
            me.dur = sg.dur;
            for i in 1..sg.count {
                let (la, acc) = (sg.acc[i - 1], sg.acc[i]);
                me.changes[i - 1] = la != acc;
                me.change[i - 1] = std::array::from_fn(|a| (acc - la) * u[a]);
            }
        }
        me
    }
}

impl Leg {
    /// The leg's events as one run of [`Sums`] (what [`Planner::delta_walk`] adds of it,
    /// from the junction's time on); a leg that ends the walk blocks the run.
    pub(crate) fn sums(&self, est: &Estimator) -> Sums {
        let mut sums = Sums::default();
        let zero = [0.0; 3];
        est.push(&mut sums, 0.0, self.step, self.slope);
        if self.ends_walk {
            sums.block();
            return sums;
        }
        let mut t = 0.0;
        if self.rest {
            t += self.pause_s;
            est.push(&mut sums, t, zero, self.resume);
        }
        for i in 0..self.phases {
            if i > 0 && self.changes[i - 1] {
                est.push(&mut sums, t, zero, self.change[i - 1]);
            }
            t += self.dur[i];
        }
        est.close(&mut sums, t);
        sums
    }
}

/// What one δ̂ estimate found: δ̂ (mm²), δ̂ₐ (mm), the highest junction whose speed it read,
/// and how many junctions and runs of junctions it visited.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Walk {
    pub delta: f64,
    pub axis: [f64; 3],
    pub read: usize,
    pub visits: usize,
}

/// The largest path rate along unit direction `u` such that no axis's rate exceeds its
/// limit: min over axes of limitₐ/|uₐ|.
pub(crate) fn along(u: [f64; 3], limits: [Option<f64>; 3]) -> f64 {
    (0..3)
        .filter_map(|a| {
            limits[a]
                .filter(|_| u[a].abs() > 1e-12)
                .map(|l| l / u[a].abs())
        })
        .fold(f64::INFINITY, f64::min)
}

/// Feeds above the machine's maximum, gathered into one warning: posts that write an
/// absurd feed write it on hundreds of lines (LHchips4: 553 feed changes).
#[derive(Debug, Clone)]
struct Clamped {
    line: usize,
    first_mm_s: f64,
    max_mm_s: f64,
    blocks: usize,
}

impl Clamped {
    fn warning(&self, max_mm_s: f64) -> PlanWarning {
        // mm/min rounded to 1e-6: F999800 is 16663.33.. mm/s, which ×60 is not exactly 999800.
        let per_min = |v: f64| (v * 60.0 * 1e6).round() / 1e6;
        let mut m = format!(
            "feed {} mm/min is above the machine's maximum {} mm/min: clamped",
            per_min(self.first_mm_s),
            per_min(max_mm_s)
        );
        if self.blocks > 1 {
            m.push_str(&format!(
                ", as are all {} blocks programmed above the maximum from line {} on (highest {} mm/min)",
                self.blocks,
                self.line,
                per_min(self.max_mm_s)
            ));
        }
        PlanWarning {
            line: self.line,
            message: m,
        }
    }
}

/// What [`Planner::plan_with`] changes against [`Planner::plan`]: extra per-junction caps
/// and which junctions the Eq. 17 regulation may lower.
#[derive(Debug, Clone, Default)]
pub struct PlanOptions {
    /// Extra cap of every junction, mm/s (none: no extra cap).
    pub extra_caps: Option<Vec<f64>>,
    /// Whether junction j is regulated on δ̂ (none: every junction is).
    pub regulated: Option<Vec<bool>>,
}

/// Why the machine comes to rest at a junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    ProgramStart,
    ProgramEnd,
    /// G4 dwell.
    Dwell,
    /// M0 / M60 program pause.
    M0,
    /// M1 optional pause.
    M1,
    /// A change between G0 and G1.
    RapidFeedChange,
    /// A 180° reversal.
    Reversal,
    /// G61 exact-stop mode.
    ExactStop,
    /// Motion changes between Z-only and XY (plunge or retract).
    PlungeRetract,
    /// Z changes direction.
    ZReversal,
    /// Even a stop could not hold the corner tolerance in mm: the corner is a stop with
    /// the shortest pause that does (see `tolerance_mm`).
    Tolerance,
}

/// What happens at a junction besides its speed.
#[derive(Debug, Clone, PartialEq)]
pub struct Junction {
    /// Why the machine stops here, if it does (the first reason found).
    pub stop: Option<StopReason>,
    /// Time held at rest inside a run (safety pause), s.
    pub pause_s: f64,
    /// G4 time held once the motion before has settled, s.
    pub dwell_s: f64,
    /// Compensation must not cross this rest (G4, M0/M1).
    pub run_break: bool,
    /// G-code line of the corner point (the line of the block that ends here).
    pub line: usize,
    /// Corner tolerance in mm in force here (`--tolerance-mm`, or `G64 P` in the program):
    /// the written command must stay within it of the programmed path near this corner.
    /// None: the Eq. 17 regulation on δ̂ applies.
    pub tolerance_mm: Option<f64>,
}

impl Junction {
    pub(crate) fn free(line: usize, tolerance_mm: Option<f64>) -> Self {
        Junction {
            stop: None,
            pause_s: 0.0,
            dwell_s: 0.0,
            run_break: false,
            line,
            tolerance_mm,
        }
    }
    fn add_stop(&mut self, reason: StopReason) {
        if self.stop.is_none() {
            self.stop = Some(reason);
        }
    }
}

/// A warning of the planner, with the G-code line it concerns.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanWarning {
    pub line: usize,
    pub message: String,
}

/// The program as blocks and junctions: junction j sits at the start of block j
/// (junction 0 is the program start, junction N the end).
#[derive(Debug, Clone)]
pub struct Path {
    pub blocks: Vec<Block>,
    pub junctions: Vec<Junction>,
    pub start_mm: [f64; 3],
    /// Whether any block moves Z.
    pub moves_z: bool,
    pub warnings: Vec<PlanWarning>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The turning angle q between directions u and u' (0 straight on, π a reversal).
pub fn turning_angle(u: [f64; 3], v: [f64; 3]) -> f64 {
    let c = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    norm(c).atan2(dot(u, v))
}

/// η(q) = tanh(c·(1 − |q|/π)) (Eq. 20 with c1 = −2c/π, c2 = 2c: η(π) = 0).
pub fn eta(q: f64, c: f64) -> f64 {
    (c * (1.0 - q.abs() / PI)).tanh()
}

/// Blocks a Z-only move (no XY travel).
fn z_only(b: &Block) -> bool {
    b.dir[0].abs() < 1e-12 && b.dir[1].abs() < 1e-12
}

/// Turns commands into blocks and junction rules. `pause_s` is the safety pause of the
/// shaping in use ([`AxisShaping::safety_pause_s`]).
pub fn build_path(
    commands: &[Command],
    start_mm: [f64; 3],
    machine: &Machine,
    pause_s: f64,
) -> Path {
    let mut builder = PathBuilder::new(start_mm, machine, pause_s);
    for cmd in commands {
        if !builder.push(cmd) {
            break;
        }
    }
    builder.finish()
}

/// [`build_path`] one command at a time, so a stream of commands can be cut into blocks
/// without holding the program: blocks `..completed()` and their junctions are final, and
/// [`PathBuilder::take`] hands them out.
pub struct PathBuilder {
    rapid_speed: f64,
    max_feed: f64,
    pause_s: f64,
    /// Global index of `blocks[0]` and `junctions[0]`.
    base: usize,
    blocks: Vec<Block>,
    junctions: Vec<Junction>,
    warnings: Vec<PlanWarning>,
    start_mm: [f64; 3],
    pos: [f64; 3],
    exact_stop: bool,
    clamped: Option<Clamped>,
    axis_limits: [crate::machine::AxisLimits; 3],
    accel: f64,
    /// The machine's (the flag's) corner tolerance in mm, which holds everywhere.
    machine_tolerance_mm: Option<f64>,
    /// The corner tolerance in mm in force: the machine's, else the program's G64 P from
    /// there on (P0 and a bare G64 return to the Eq. 17 mode).
    tolerance_mm: Option<f64>,
    moves_z: bool,
    ended: bool,
    last_block: Option<Block>,
    /// The carried axes where the machine is, the values the next move takes them to, and
    /// the axes named so far.
    carry: [f64; 7],
    carry_next: Option<[f64; 7]>,
    carry_axes: u8,
}

impl PathBuilder {
    pub fn new(start_mm: [f64; 3], machine: &Machine, pause_s: f64) -> Self {
        PathBuilder {
            rapid_speed: machine.rapid_speed(),
            max_feed: machine.max_feed_mm_s,
            pause_s,
            base: 0,
            blocks: Vec::new(),
            junctions: vec![Junction::free(0, machine.tolerance_mm)],
            warnings: Vec::new(),
            start_mm,
            pos: start_mm,
            exact_stop: false,
            clamped: None,
            axis_limits: machine.axis_limits.as_array(),
            accel: machine.accel_mm_s2,
            machine_tolerance_mm: machine.tolerance_mm,
            tolerance_mm: machine.tolerance_mm,
            moves_z: false,
            ended: false,
            last_block: None,
            carry: [0.0; 7],
            carry_next: None,
            carry_axes: 0,
        }
    }

    /// Number of blocks pushed so far.
    pub fn len(&self) -> usize {
        self.base + self.blocks.len()
    }

    /// Whether no block was pushed.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the program ended (M2/M30); later commands are ignored.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Whether any block so far moves Z.
    pub fn moves_z(&self) -> bool {
        self.moves_z
    }

    /// The carried axes the program named so far (bit i for `CARRIED[i]`).
    pub fn carried_axes(&self) -> u8 {
        self.carry_axes
    }

    /// Takes the blocks pushed since the last call and the junctions that are complete:
    /// `(blocks, junctions)` where junction i of the slice starts block i; the junction at
    /// the end of the last taken block stays open (a later dwell or stop may still land on
    /// it) and is handed out with the next call.
    pub fn take(&mut self) -> (Vec<Block>, Vec<Junction>) {
        // The next chunk is likely as long as this one: reserve for it once rather than
        // growing from empty (a reallocation and copy at every doubling). Capped, so that
        // one long arc's chords do not keep a large buffer reserved.
        let cap = self.blocks.len().min(1 << 14);
        let blocks = std::mem::replace(&mut self.blocks, Vec::with_capacity(cap));
        let open = self.junctions.pop().expect("the open junction");
        let mut next = Vec::with_capacity(cap + 1);
        next.push(open);
        let junctions = std::mem::replace(&mut self.junctions, next);
        self.base += blocks.len();
        (blocks, junctions)
    }

    /// Takes the warnings so far.
    pub fn take_warnings(&mut self) -> Vec<PlanWarning> {
        if let Some(c) = self.clamped.take() {
            self.warnings.push(c.warning(self.max_feed));
        }
        std::mem::take(&mut self.warnings)
    }

    /// Adds one command; false once the program has ended.
    pub fn push(&mut self, cmd: &Command) -> bool {
        if self.ended {
            return false;
        }
        match *cmd {
            Command::Move {
                end_mm,
                rapid,
                feed_mm_s,
                line,
            } => {
                let delta = sub(end_mm, self.pos);
                let length = norm(delta);
                let carry_to = self.carry_next.take();
                if length < MIN_LENGTH_MM {
                    // Too short to plan: the carried values step here.
                    if let Some(to) = carry_to {
                        self.carry = to;
                    }
                    return true;
                }
                let carry = (self.carry_axes != 0).then(|| {
                    let from = self.carry;
                    self.carry = carry_to.unwrap_or(from);
                    Box::new(Carried {
                        from,
                        to: self.carry,
                        axes: self.carry_axes,
                    })
                });
                let feed = if rapid {
                    self.rapid_speed
                } else {
                    if feed_mm_s > self.max_feed {
                        match &mut self.clamped {
                            None => {
                                self.clamped = Some(Clamped {
                                    line,
                                    first_mm_s: feed_mm_s,
                                    max_mm_s: feed_mm_s,
                                    blocks: 1,
                                })
                            }
                            Some(c) => {
                                c.max_mm_s = c.max_mm_s.max(feed_mm_s);
                                c.blocks += 1;
                            }
                        }
                    }
                    feed_mm_s.min(self.max_feed)
                };
                let dir = [delta[0] / length, delta[1] / length, delta[2] / length];
                let limits = self.axis_limits;
                let block = Block {
                    start_mm: self.pos,
                    end_mm,
                    length_mm: length,
                    dir,
                    feed_mm_s: feed.min(along(dir, limits.map(|l| l.max_speed_mm_s))),
                    accel_mm_s2: self
                        .accel
                        .min(along(dir, limits.map(|l| l.max_accel_mm_s2))),
                    rapid,
                    line,
                    carry,
                };
                let first = self.is_empty();
                let j = self.junctions.last_mut().unwrap();
                if let Some(prev) = &self.last_block {
                    let safety = if prev.rapid != block.rapid {
                        Some(StopReason::RapidFeedChange)
                    } else if z_only(prev) != z_only(&block) {
                        Some(StopReason::PlungeRetract)
                    } else if prev.dir[2] * block.dir[2] < 0.0 {
                        Some(StopReason::ZReversal)
                    } else {
                        None
                    };
                    if let Some(reason) = safety {
                        j.add_stop(reason);
                        j.pause_s = j.pause_s.max(self.pause_s);
                    }
                    // A turn of more than a right angle has dot(u, u') <= 0: only then can it
                    // be a reversal, so the atan2 is skipped for the usual gentle corner.
                    if dot(prev.dir, block.dir) <= 0.0
                        && turning_angle(prev.dir, block.dir) >= PI - 1e-9
                    {
                        j.add_stop(StopReason::Reversal);
                    }
                } else {
                    j.line = line;
                }
                if first {
                    // a dwell or pause before the first move keeps its own reason
                    j.add_stop(StopReason::ProgramStart);
                }
                self.pos = end_mm;
                self.moves_z |= block.dir[2] != 0.0;
                self.last_block = Some(block.clone());
                self.blocks.push(block);
                self.junctions.push(Junction::free(line, self.tolerance_mm));
                // G61 applies to the move just programmed: it ends in an exact stop. The
                // stop ends the run, so the next move waits until every axis's shaped
                // (and compensated) command has arrived: the corner is exact in the
                // command too, not rounded by the shaper's span.
                if self.exact_stop {
                    let j = self.junctions.last_mut().unwrap();
                    j.add_stop(StopReason::ExactStop);
                    j.run_break = true;
                }
            }
            Command::Carry {
                end, axes, step, ..
            } => {
                if step {
                    self.carry = end;
                } else {
                    self.carry_next = Some(end);
                }
                self.carry_axes |= axes;
            }
            Command::Dwell { seconds, line } => {
                let first = self.is_empty();
                let j = self.junctions.last_mut().unwrap();
                j.add_stop(StopReason::Dwell);
                j.dwell_s += seconds;
                j.run_break = true;
                if first {
                    j.line = line;
                }
            }
            Command::Stop { kind, line } => {
                let first = self.is_empty();
                let j = self.junctions.last_mut().unwrap();
                match kind {
                    StopKind::M0 => j.add_stop(StopReason::M0),
                    StopKind::M1 => j.add_stop(StopReason::M1),
                    StopKind::M2 | StopKind::M30 => {
                        self.ended = true;
                        return false;
                    }
                }
                j.run_break = true;
                if first {
                    j.line = line;
                }
            }
            Command::ExactStop {
                on,
                tolerance_mm: command_tolerance,
                line,
            } => {
                self.exact_stop = on;
                if !on {
                    let p = command_tolerance.filter(|&p| p > 0.0);
                    match (self.machine_tolerance_mm, p) {
                        (Some(d), Some(p)) if p != d => self.warnings.push(PlanWarning {
                            line,
                            message: format!(
                                "G64 P{p} mm overridden: the corner tolerance is {d} mm everywhere \
                                 (--tolerance-mm or the machine's tolerance_mm)"
                            ),
                        }),
                        (Some(_), _) => {}
                        (None, p) => self.tolerance_mm = p,
                    }
                }
            }
        }
        true
    }

    /// Closes the program: the last junction is the program end (and the first the start).
    /// Returns the whole path when nothing was taken.
    pub fn finish(mut self) -> Path {
        self.close();
        if let Some(c) = self.clamped.take() {
            self.warnings.push(c.warning(self.max_feed));
        }
        let moves_z = self.moves_z;
        Path {
            blocks: self.blocks,
            junctions: self.junctions,
            start_mm: self.start_mm,
            moves_z,
            warnings: self.warnings,
        }
    }

    /// Marks the start and end junctions; after this the open junction is complete.
    pub fn close(&mut self) {
        self.ended = true;
        // The start and the end are rests whatever else they are; an M0/M1 or G4 there
        // keeps its own reason, so the report lists it.
        if self.base == 0 {
            self.junctions[0].add_stop(StopReason::ProgramStart);
        }
        if !self.is_empty() {
            self.junctions
                .last_mut()
                .unwrap()
                .add_stop(StopReason::ProgramEnd);
        }
    }

    /// After [`PathBuilder::close`]: the final junction.
    pub fn take_last_junction(&mut self) -> Junction {
        self.junctions.pop().expect("the end junction")
    }
}

/// Everything the report says about one junction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JunctionPlan {
    /// Turning angle q, rad.
    pub q_rad: f64,
    /// η(q)/η(0), the normalized Eq. 20 factor.
    pub eta: f64,
    /// Regulation factor k.
    pub k: f64,
    /// Backward-pass candidate V1 = √(W_{j+1}² + 2·A·L), mm/s.
    pub v1: f64,
    /// Forward-pass candidate V2 = √(V_{j−1}² + 2·A·L), mm/s.
    pub v2: f64,
    /// Eq. 21 cap V3 = k·Vmax·η(q)/η(0), mm/s.
    pub v3: f64,
    /// Every cap together: min(V3, curvature cap, both feeds, Vmax), 0 at stops.
    pub cap: f64,
    /// Chosen junction speed, mm/s.
    pub speed: f64,
    /// δ̂ = Σₐ δ̂ₐ², mm² (Eq. 17 with every event in the window).
    pub delta_mm2: f64,
    /// δ̂ₐ per axis, mm.
    pub delta_axis_mm: [f64; 3],
}

/// Junction speeds and their story.
#[derive(Debug, Clone)]
pub struct Plan {
    pub path: Path,
    /// V_j, mm/s, one per junction (0 at start and end).
    pub speeds: Vec<f64>,
    pub junctions: Vec<JunctionPlan>,
    pub accel_mm_s2: f64,
    pub tolerance_mm2: f64,
    /// 1 + the number of single-junction lowerings of the regulation (each a local
    /// look-ahead re-run; see [`regulate`] for their order).
    pub passes: usize,
    pub warnings: Vec<PlanWarning>,
}

/// The planner's configuration derived from the machine and the shaping.
pub struct Planner {
    pub machine: Machine,
    pub shaping: AxisShaping,
    estimator: Option<Estimator>,
}

impl Planner {
    pub fn new(machine: &Machine, shaping: &AxisShaping) -> Self {
        let dynamics = machine.axes.as_array();
        let estimator = shaping.is_shaped().then(|| {
            Estimator::new(std::array::from_fn(|a| {
                match (shaping.shaped[a], dynamics[a]) {
                    (true, Some(d)) => Some(AxisIntegrals::new(&shaping.shapers[a], d)),
                    _ => None,
                }
            }))
        });
        Planner {
            machine: machine.clone(),
            shaping: shaping.clone(),
            estimator,
        }
    }

    /// δ̂ at junction j: `legs[i]` is [`Leg::new`] of junction i and block i; the last leg
    /// is the end; `tree` holds runs of the same legs (see [`SumTree`]). The estimate also
    /// reads the speed at j − 1, through the profile of block j − 1.
    ///
    /// The events of the velocity command from junction j onward (Eq. 17 superposed, see
    /// [`Estimator::per_axis`]) summed as they are met, in the order of the event list they
    /// replace and with its numbers (each leg computes them with the same expressions), so
    /// that every sum is the same bit for bit — for the first [`DENSE_LEGS`] junctions.
    /// Past those, whole runs of junctions that lie between two boundaries of the split
    /// closed forms are taken from the tree at a cost per run (so a window holding
    /// thousands of tiny blocks costs a few dozen runs); they agree with the event by event
    /// sum to the rounding of the table (below 1e-12 of δ̂ₐ; see the tests).
    pub(crate) fn delta_walk(&self, legs: &[Leg], tree: Option<&mut SumTree>, j: usize) -> Walk {
        let Some(est) = &self.estimator else {
            return Walk {
                delta: 0.0,
                axis: [0.0; 3],
                read: j,
                visits: 0,
            };
        };
        let window = est.window_s();
        let bounds = est.bounds();
        let leg_sums = |g: usize| legs[g].sums(est);
        let mut tree = tree;
        let mut gathered = est.gathered();
        let mut upper = 0;
        let mut level = usize::MAX - 1;
        let mut visits = 0;
        let mut d = [0.0; 3];
        let n = legs.len() - 1;
        let zero = [0.0; 3];
        let mut tau = 0.0;
        let mut jj = j;
        let end = loop {
            visits += 1;
            if let Some(tree) = tree.as_deref_mut().filter(|_| jj - j >= DENSE_LEGS) {
                // tau < window here: the first boundary above it exists
                while bounds[upper] <= tau {
                    upper += 1;
                }
                let limit = bounds[upper];
                if let Some((run, count)) =
                    tree.run_at(jj, tau, limit, est, &leg_sums, &mut level, &mut visits)
                {
                    est.gather(&mut gathered, upper, tau, &run, &mut d);
                    tau += run.duration();
                    jj += count;
                    continue;
                }
            }
            // the junction jj at time tau
            let leg = &legs[jj];
            let read = if jj < n { jj + 1 } else { jj };
            est.add(&mut d, tau, leg.step, leg.slope);
            if leg.rest {
                if leg.ends_walk {
                    break read;
                }
                tau += leg.pause_s;
                if tau < window {
                    est.add(&mut d, tau, zero, leg.resume);
                }
            }
            if jj == n {
                break read;
            }
            // phase changes inside block jj
            for i in 0..leg.phases {
                if i > 0 && leg.changes[i - 1] && tau < window {
                    est.add(&mut d, tau, zero, leg.change[i - 1]);
                }
                tau += leg.dur[i];
            }
            if tau >= window {
                break read;
            }
            jj += 1;
        };
        est.flush(&mut gathered, &mut d);
        Walk {
            delta: d.iter().map(|d| d * d).sum(),
            axis: d,
            read: end,
            visits,
        }
    }

    /// The reference walk (the estimate before [`Planner::delta_walk`]), kept for its test.
    /// Events of the velocity command from junction `j` onward, within `window` s. Junction
    /// i of `junctions` starts block i; the one after the last block is an end.
    #[cfg(test)]
    fn events(
        &self,
        blocks: &[Block],
        junctions: &[Junction],
        speeds: &[f64],
        j: usize,
        window: f64,
        out: &mut Vec<Event>,
    ) {
        out.clear();
        let n = blocks.len();
        let phases = |b: usize| blocks[b].phases(speeds[b], speeds[b + 1]);
        let zero = [0.0; 3];
        let mut tau = 0.0;
        let mut jj = j;
        let mut prev_phase: Option<Phases> = if j > 0 { Some(phases(j - 1)) } else { None };
        loop {
            // the junction jj at time tau
            let u_in = if jj > 0 { blocks[jj - 1].dir } else { zero };
            let a_in = prev_phase.map_or(0.0, |p| p.last_accel());
            let next = if jj < n { Some(phases(jj)) } else { None };
            let u_out = if jj < n { blocks[jj].dir } else { zero };
            let a_out = next.map_or(0.0, |p| p.first_accel());
            let v = speeds[jj];
            let junction = &junctions[jj];
            let step = std::array::from_fn(|a| v * (u_out[a] - u_in[a]));
            let rest_between = junction.pause_s > 0.0 || junction.run_break;
            if rest_between {
                out.push(Event {
                    tau_s: tau,
                    step,
                    slope: std::array::from_fn(|a| -a_in * u_in[a]),
                });
                if junction.run_break || jj == n {
                    return;
                }
                tau += junction.pause_s;
                if tau < window {
                    out.push(Event {
                        tau_s: tau,
                        step: zero,
                        slope: std::array::from_fn(|a| a_out * u_out[a]),
                    });
                }
            } else {
                out.push(Event {
                    tau_s: tau,
                    step,
                    slope: std::array::from_fn(|a| a_out * u_out[a] - a_in * u_in[a]),
                });
            }
            let Some(ph) = next else { return };
            // phase changes inside block jj
            let u = blocks[jj].dir;
            let mut last_a: Option<f64> = None;
            for (dur, acc) in ph.segments() {
                if let Some(la) = last_a {
                    if la != acc && tau < window {
                        out.push(Event {
                            tau_s: tau,
                            step: zero,
                            slope: std::array::from_fn(|a| (acc - la) * u[a]),
                        });
                    }
                }
                last_a = Some(acc);
                tau += dur;
            }
            if tau >= window {
                return;
            }
            prev_phase = Some(ph);
            jj += 1;
        }
    }

    /// δ̂ at junction j (mm²) and δ̂ₐ per axis (mm), from [`Planner::events`].
    #[cfg(test)]
    fn delta(
        &self,
        blocks: &[Block],
        junctions: &[Junction],
        speeds: &[f64],
        j: usize,
        buf: &mut Vec<Event>,
    ) -> (f64, [f64; 3]) {
        let Some(est) = &self.estimator else {
            return (0.0, [0.0; 3]);
        };
        self.events(blocks, junctions, speeds, j, est.window_s(), buf);
        let per_axis = est.per_axis(buf);
        (per_axis.iter().map(|d| d * d).sum(), per_axis)
    }

    /// Plans junction speeds: caps, look-ahead and regulation (see [`regulate`] for the
    /// order in which junctions are lowered).
    pub fn plan(&self, path: Path) -> Plan {
        self.plan_with(path, &PlanOptions::default())
    }

    /// [`Planner::plan`] with extra per-junction caps and the Eq. 17 regulation limited to
    /// some junctions (the mm-tolerance mode of `tolerance_mm` drives these).
    pub fn plan_with(&self, path: Path, options: &PlanOptions) -> Plan {
        let m = &self.machine;
        let Path {
            blocks,
            junctions,
            start_mm,
            moves_z,
            warnings: path_warnings,
        } = path;
        let n = blocks.len();
        let mut reg = Regulator::new(self);
        reg.set_options(options.clone());
        reg.extend(blocks, junctions, true);
        reg.settle();
        let reg = reg.into_parts();
        let path = Path {
            blocks: reg.blocks,
            junctions: reg.junctions,
            start_mm,
            moves_z,
            warnings: path_warnings,
        };
        let blocks = &path.blocks;
        let la_w = &reg.w;
        let speeds = reg.v;
        let delta = reg.delta;
        let delta_axis = reg.delta_axis;
        let passes = 1 + reg.ops;
        let mut info: Vec<JunctionPlan> = (0..=n)
            .map(|j| JunctionPlan {
                q_rad: reg.q[j],
                eta: reg.eta[j],
                k: reg.k[j],
                v1: 0.0,
                v2: 0.0,
                v3: reg.k[j] * reg.v3_unit[j],
                cap: reg.cap[j],
                speed: 0.0,
                delta_mm2: 0.0,
                delta_axis_mm: [0.0; 3],
            })
            .collect();
        let mut warnings = path.warnings.clone();
        for j in 0..=n {
            let ji = &mut info[j];
            ji.v1 = if j < n {
                (la_w[j + 1] * la_w[j + 1] + 2.0 * blocks[j].accel_mm_s2 * blocks[j].length_mm)
                    .sqrt()
            } else {
                0.0
            };
            ji.v2 = if j > 0 {
                (speeds[j - 1] * speeds[j - 1]
                    + 2.0 * blocks[j - 1].accel_mm_s2 * blocks[j - 1].length_mm)
                    .sqrt()
            } else {
                0.0
            };
            ji.speed = speeds[j];
            ji.delta_mm2 = delta[j];
            ji.delta_axis_mm = delta_axis[j];
            let regulated = options.regulated.as_ref().is_none_or(|r| r[j]);
            if delta[j] > m.tolerance_mm2 && regulated {
                warnings.push(PlanWarning {
                    line: path.junctions[j].line,
                    message: format!(
                        "corner deviation index {:.3} mm² exceeds the tolerance {} mm² even at rest",
                        delta[j], m.tolerance_mm2
                    ),
                });
            }
        }
        Plan {
            speeds,
            junctions: info,
            accel_mm_s2: m.accel_mm_s2,
            tolerance_mm2: m.tolerance_mm2,
            passes,
            warnings,
            path,
        }
    }
}
