//! Planning: from parsed commands to blocks and junction speeds.
//!
//! - [`build_path`]: straight blocks, feeds clamped to the machine, and every junction's
//!   stop rule (explicit stops, reversals, G61, safety stops with their pauses).
//! - [`plan`]: the caps of section 4.1 (Eq. 21 with η(q), the curvature cap, feeds, Vmax),
//!   the look-ahead of section 4.3 (Eq. 22), and the deviation regulation of section 4.1
//!   (k lowered until δ̂ ≤ tolerance, Eq. 17), re-planning only what a lowered junction
//!   can reach.

pub mod deviation;

use crate::machine::Machine;
use crate::parse::{Command, StopKind};
use crate::profile::Phases;
use crate::shape::AxisShaping;
use deviation::{AxisIntegrals, Estimator, Event};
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

/// The largest path rate along unit direction `u` such that no axis's rate exceeds its
/// limit: min over axes of limitₐ/|uₐ|.
fn along(u: [f64; 3], limits: [Option<f64>; 3]) -> f64 {
    (0..3)
        .filter_map(|a| {
            limits[a]
                .filter(|_| u[a].abs() > 1e-12)
                .map(|l| l / u[a].abs())
        })
        .fold(f64::INFINITY, f64::min)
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
    fn free(line: usize, tolerance_mm: Option<f64>) -> Self {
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

/// Feeds above the machine's maximum, gathered into one warning: posts that write an
/// absurd feed write it on hundreds of lines (LHchips4: 553 feed changes).
struct Clamped {
    line: usize,
    first_mm_s: f64,
    max_mm_s: f64,
    blocks: usize,
    /// Where the warning sits in the list.
    index: usize,
}

impl Clamped {
    fn message(&self, max_mm_s: f64) -> String {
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
        m
    }
}

/// Turns commands into blocks and junction rules. `pause_s` is the safety pause of the
/// shaping in use ([`AxisShaping::safety_pause_s`]).
pub fn build_path(
    commands: &[Command],
    start_mm: [f64; 3],
    machine: &Machine,
    pause_s: f64,
) -> Path {
    let mut blocks: Vec<Block> = Vec::new();
    // The corner tolerance in mm: the machine's (the flag) everywhere, else the program's
    // G64 P from there on (P0 and a bare G64 return to the Eq. 17 mode).
    let mut tolerance_mm = machine.tolerance_mm;
    let mut junctions = vec![Junction::free(0, tolerance_mm)];
    let mut warnings = Vec::new();
    let mut pos = start_mm;
    let mut exact_stop = false;
    let mut clamped: Option<Clamped> = None;
    for cmd in commands {
        match *cmd {
            Command::Move {
                end_mm,
                rapid,
                feed_mm_s,
                line,
            } => {
                let delta = sub(end_mm, pos);
                let length = norm(delta);
                if length < MIN_LENGTH_MM {
                    continue;
                }
                let feed = if rapid {
                    machine.rapid_speed()
                } else {
                    if feed_mm_s > machine.max_feed_mm_s {
                        match &mut clamped {
                            None => {
                                clamped = Some(Clamped {
                                    line,
                                    first_mm_s: feed_mm_s,
                                    max_mm_s: feed_mm_s,
                                    blocks: 1,
                                    index: warnings.len(),
                                });
                                // Placeholder, filled in once all blocks are seen.
                                warnings.push(PlanWarning {
                                    line,
                                    message: String::new(),
                                });
                            }
                            Some(c) => {
                                c.max_mm_s = c.max_mm_s.max(feed_mm_s);
                                c.blocks += 1;
                            }
                        }
                    }
                    feed_mm_s.min(machine.max_feed_mm_s)
                };
                let dir = [delta[0] / length, delta[1] / length, delta[2] / length];
                let limits = machine.axis_limits.as_array();
                let block = Block {
                    start_mm: pos,
                    end_mm,
                    length_mm: length,
                    dir,
                    feed_mm_s: feed.min(along(dir, limits.map(|l| l.max_speed_mm_s))),
                    accel_mm_s2: machine
                        .accel_mm_s2
                        .min(along(dir, limits.map(|l| l.max_accel_mm_s2))),
                    rapid,
                    line,
                };
                let j = junctions.last_mut().unwrap();
                if let Some(prev) = blocks.last() {
                    let safety = if prev.rapid != block.rapid {
                        Some(StopReason::RapidFeedChange)
                    } else if z_only(prev) != z_only(&block) {
                        Some(StopReason::PlungeRetract)
                    } else if prev.dir[2] * block.dir[2] < 0.0 && !z_only(prev) {
                        Some(StopReason::ZReversal)
                    } else {
                        None
                    };
                    if let Some(reason) = safety {
                        j.add_stop(reason);
                        j.pause_s = j.pause_s.max(pause_s);
                    }
                    if turning_angle(prev.dir, block.dir) >= PI - 1e-9 {
                        j.add_stop(StopReason::Reversal);
                    }
                } else {
                    j.line = line;
                }
                pos = end_mm;
                blocks.push(block);
                junctions.push(Junction::free(line, tolerance_mm));
                // G61 applies to the move just programmed: it ends in an exact stop.
                if exact_stop {
                    junctions
                        .last_mut()
                        .unwrap()
                        .add_stop(StopReason::ExactStop);
                }
            }
            Command::Dwell { seconds, line } => {
                let j = junctions.last_mut().unwrap();
                j.add_stop(StopReason::Dwell);
                j.dwell_s += seconds;
                j.run_break = true;
                if blocks.is_empty() {
                    j.line = line;
                }
            }
            Command::Stop { kind, line } => {
                let j = junctions.last_mut().unwrap();
                match kind {
                    StopKind::M0 => j.add_stop(StopReason::M0),
                    StopKind::M1 => j.add_stop(StopReason::M1),
                    StopKind::M2 | StopKind::M30 => break,
                }
                j.run_break = true;
                if blocks.is_empty() {
                    j.line = line;
                }
            }
            Command::ExactStop {
                on,
                tolerance_mm: command_tolerance,
                line,
            } => {
                exact_stop = on;
                if !on {
                    let p = command_tolerance.filter(|&p| p > 0.0);
                    match (machine.tolerance_mm, p) {
                        (Some(d), Some(p)) if p != d => warnings.push(PlanWarning {
                            line,
                            message: format!(
                                "G64 P{p} mm overridden: the corner tolerance is {d} mm everywhere \
                                 (--tolerance-mm or the machine's tolerance_mm)"
                            ),
                        }),
                        (Some(_), _) => {}
                        (None, p) => tolerance_mm = p,
                    }
                }
            }
        }
    }
    if let Some(c) = clamped {
        warnings[c.index].message = c.message(machine.max_feed_mm_s);
    }
    junctions[0].stop = Some(StopReason::ProgramStart);
    let n = blocks.len();
    if n > 0 {
        junctions[n].stop = Some(StopReason::ProgramEnd);
    }
    let moves_z = blocks.iter().any(|b| b.dir[2] != 0.0);
    Path {
        blocks,
        junctions,
        start_mm,
        moves_z,
        warnings,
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
    /// Regulation passes run (look-ahead re-runs, local).
    pub passes: usize,
    pub warnings: Vec<PlanWarning>,
}

/// Working state of the look-ahead: caps, backward values W (V1 with caps) and speeds V.
struct Lookahead {
    /// 2·a·L of every block.
    two_al: Vec<f64>,
    cap: Vec<f64>,
    w: Vec<f64>,
    v: Vec<f64>,
}

impl Lookahead {
    fn backward_at(&self, j: usize) -> f64 {
        let n = self.two_al.len();
        if j == n {
            return 0.0;
        }
        let reach = (self.w[j + 1] * self.w[j + 1] + self.two_al[j]).sqrt();
        self.cap[j].min(reach)
    }
    fn forward_at(&self, j: usize) -> f64 {
        if j == 0 {
            return 0.0;
        }
        let reach = (self.v[j - 1] * self.v[j - 1] + self.two_al[j - 1]).sqrt();
        self.w[j].min(reach)
    }
    /// Eq. 22 over the whole program.
    fn full(&mut self) {
        let n = self.two_al.len();
        for j in (0..=n).rev() {
            self.w[j] = self.backward_at(j);
        }
        for j in 0..=n {
            self.v[j] = self.forward_at(j);
        }
    }
    /// Re-runs the backward pass from junction `j` down until W stops changing; returns the
    /// lowest junction whose W changed (None if W[j] did not change).
    fn backward_from(&mut self, j: usize) -> Option<usize> {
        let mut lowest = None;
        let mut i = j;
        loop {
            let new = self.backward_at(i);
            if new == self.w[i] {
                break;
            }
            self.w[i] = new;
            lowest = Some(i);
            if i == 0 {
                break;
            }
            i -= 1;
        }
        lowest
    }
    /// Re-runs the forward pass from `lo` until past `hi` and V stops changing; returns the
    /// range of junctions whose V changed.
    fn forward_from(&mut self, lo: usize, hi: usize) -> Option<(usize, usize)> {
        let n = self.two_al.len();
        let mut changed: Option<(usize, usize)> = None;
        for i in lo..=n {
            let new = self.forward_at(i);
            if new == self.v[i] {
                if i > hi {
                    break;
                }
                continue;
            }
            self.v[i] = new;
            changed = Some(changed.map_or((i, i), |(a, _)| (a, i)));
        }
        changed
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

/// The planner's configuration derived from the machine and the shaping.
pub struct Planner {
    pub machine: Machine,
    pub shaping: AxisShaping,
    estimator: Option<Estimator>,
}

impl Planner {
    pub fn new(machine: &Machine, shaping: &AxisShaping) -> Self {
        let dynamics = machine.axes.as_array();
        let estimator = shaping.is_shaped().then(|| Estimator {
            axes: std::array::from_fn(|a| match (shaping.shaped[a], dynamics[a]) {
                (true, Some(d)) => Some(AxisIntegrals::new(&shaping.shapers[a], d)),
                _ => None,
            }),
        });
        Planner {
            machine: machine.clone(),
            shaping: shaping.clone(),
            estimator,
        }
    }

    /// Events of the velocity command from junction `j` onward, within `window` s.
    fn events(&self, path: &Path, speeds: &[f64], j: usize, window: f64, out: &mut Vec<Event>) {
        out.clear();
        let blocks = &path.blocks;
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
            let junction = &path.junctions[jj];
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

    /// δ̂ at junction j (mm²) and δ̂ₐ per axis (mm).
    fn delta(
        &self,
        path: &Path,
        speeds: &[f64],
        j: usize,
        buf: &mut Vec<Event>,
    ) -> (f64, [f64; 3]) {
        let Some(est) = &self.estimator else {
            return (0.0, [0.0; 3]);
        };
        self.events(path, speeds, j, est.window_s(), buf);
        let per_axis = est.per_axis(buf);
        (per_axis.iter().map(|d| d * d).sum(), per_axis)
    }

    /// Plans junction speeds: caps, look-ahead and regulation.
    pub fn plan(&self, path: Path) -> Plan {
        self.plan_with(path, &PlanOptions::default())
    }

    /// [`Planner::plan`] with extra caps and the regulation limited to some junctions.
    pub fn plan_with(&self, path: Path, options: &PlanOptions) -> Plan {
        let regulated = |j: usize| options.regulated.as_ref().is_none_or(|r| r[j]);
        let m = &self.machine;
        let blocks = &path.blocks;
        let n = blocks.len();
        let vmax = m.max_feed_mm_s;
        let eta0 = eta(0.0, m.eta_c);
        let mut info = vec![
            JunctionPlan {
                q_rad: 0.0,
                eta: 0.0,
                k: 1.0,
                v1: 0.0,
                v2: 0.0,
                v3: 0.0,
                cap: 0.0,
                speed: 0.0,
                delta_mm2: 0.0,
                delta_axis_mm: [0.0; 3]
            };
            n + 1
        ];
        // Static caps (everything but the k factor) and the k = 1 value of V3.
        let mut static_cap = vec![0.0; n + 1];
        let mut v3_unit = vec![0.0; n + 1];
        for j in 1..n {
            let (a, b) = (&blocks[j - 1], &blocks[j]);
            let q = turning_angle(a.dir, b.dir);
            let eta_n = eta(q, m.eta_c) / eta0;
            info[j].q_rad = q;
            info[j].eta = eta_n;
            v3_unit[j] = vmax * eta_n;
            if path.junctions[j].stop.is_some() {
                continue;
            }
            let half = (q / 2.0).sin();
            let curvature = if half > 0.0 {
                (m.normal_accel() * a.length_mm.min(b.length_mm) / (2.0 * half)).sqrt()
            } else {
                f64::INFINITY
            };
            // each axis's velocity step V·|u'ₐ − uₐ| within its limit
            let du = [
                b.dir[0] - a.dir[0],
                b.dir[1] - a.dir[1],
                b.dir[2] - a.dir[2],
            ];
            let step = along(
                du,
                m.axis_limits.as_array().map(|l| l.max_velocity_step_mm_s),
            );
            static_cap[j] = curvature
                .min(a.feed_mm_s)
                .min(b.feed_mm_s)
                .min(vmax)
                .min(step);
            if let Some(extra) = &options.extra_caps {
                static_cap[j] = static_cap[j].min(extra[j]);
            }
        }
        let k_steps_max = ((1.0 / m.k_step) - 1e-9).ceil() as u32;
        let k_of = |steps: u32| {
            if steps >= k_steps_max {
                0.0
            } else {
                (1.0 - steps as f64 * m.k_step).max(0.0)
            }
        };
        let mut steps = vec![0u32; n + 1];
        let mut la = Lookahead {
            two_al: blocks
                .iter()
                .map(|b| 2.0 * b.accel_mm_s2 * b.length_mm)
                .collect(),
            cap: (0..=n).map(|j| static_cap[j].min(v3_unit[j])).collect(),
            w: vec![0.0; n + 1],
            v: vec![0.0; n + 1],
        };
        la.full();
        let mut buf = Vec::new();
        let mut delta = vec![0.0; n + 1];
        let mut delta_axis = vec![[0.0; 3]; n + 1];
        let mut passes = 1;
        if let (Some(est), true) = (&self.estimator, n > 0) {
            for j in 0..=n {
                (delta[j], delta_axis[j]) = self.delta(&path, &la.v, j, &mut buf);
            }
            // A lowered junction's reach, as distance along the path: the braking distance
            // from Vmax plus one estimate window at the fastest feed.
            let window = est.window_s();
            let fastest = blocks.iter().map(|b| b.feed_mm_s).fold(0.0, f64::max);
            let reach_mm = fastest * window;
            let mut candidates: Vec<usize> = (0..=n).collect();
            let mut stamp = vec![0usize; n + 1];
            loop {
                let mut lowered = Vec::new();
                for &j in &candidates {
                    if delta[j] <= m.tolerance_mm2
                        || !regulated(j)
                        || path.junctions[j].stop.is_some()
                        || steps[j] >= k_steps_max
                    {
                        continue;
                    }
                    // k may jump to the largest grid value whose V3 falls below the speed.
                    let mut s = steps[j] + 1;
                    if k_of(s) * v3_unit[j] >= la.v[j] && v3_unit[j] > 0.0 {
                        let x = (1.0 - la.v[j] / v3_unit[j]) / m.k_step;
                        s = s.max((x.floor() as u32).saturating_add(1));
                    }
                    steps[j] = s.min(k_steps_max);
                    la.cap[j] = static_cap[j].min(k_of(steps[j]) * v3_unit[j]);
                    lowered.push(j);
                }
                if lowered.is_empty() {
                    break;
                }
                passes += 1;
                lowered.sort_unstable();
                let mut w_ranges = Vec::new();
                for &j in lowered.iter().rev() {
                    if let Some(lo) = la.backward_from(j) {
                        w_ranges.push((lo, j));
                    }
                }
                w_ranges.reverse();
                let mut v_ranges: Vec<(usize, usize)> = Vec::new();
                for (lo, hi) in w_ranges {
                    if let Some(r) = la.forward_from(lo, hi) {
                        v_ranges.push(r);
                    }
                }
                // Re-estimate every junction whose window can see a changed speed.
                candidates.clear();
                for (lo, hi) in v_ranges {
                    let mut first = lo.saturating_sub(1);
                    let mut dist = 0.0;
                    while first > 0 && dist < reach_mm {
                        first -= 1;
                        dist += blocks[first].length_mm;
                    }
                    for (j, st) in stamp.iter_mut().enumerate().take(hi.min(n) + 1).skip(first) {
                        if *st != passes {
                            *st = passes;
                            candidates.push(j);
                        }
                    }
                }
                for &j in &candidates {
                    (delta[j], delta_axis[j]) = self.delta(&path, &la.v, j, &mut buf);
                }
            }
        }
        let mut warnings = path.warnings.clone();
        for j in 0..=n {
            let ji = &mut info[j];
            ji.k = k_of(steps[j]);
            ji.v3 = ji.k * v3_unit[j];
            ji.cap = la.cap[j];
            ji.v1 = if j < n {
                (la.w[j + 1] * la.w[j + 1] + la.two_al[j]).sqrt()
            } else {
                0.0
            };
            ji.v2 = if j > 0 {
                (la.v[j - 1] * la.v[j - 1] + la.two_al[j - 1]).sqrt()
            } else {
                0.0
            };
            ji.speed = la.v[j];
            ji.delta_mm2 = delta[j];
            ji.delta_axis_mm = delta_axis[j];
            if delta[j] > m.tolerance_mm2 && regulated(j) {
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
            speeds: la.v,
            junctions: info,
            accel_mm_s2: m.accel_mm_s2,
            tolerance_mm2: m.tolerance_mm2,
            passes,
            warnings,
            path,
        }
    }
}
