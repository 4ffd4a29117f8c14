//! Corner tolerance in millimetres (issue 7; LinuxCNC's `G64 P`): every junction that
//! carries a tolerance D gets the largest speed for which the command that is actually
//! written (shaped and, if on, compensated) stays within D of the programmed polyline near
//! that corner — measured on the output, not estimated.
//!
//! The search, per pass: plan (caps and look-ahead, no Eq. 17 regulation at these
//! junctions), render the written command, measure every sample's distance to the
//! programmed polyline, and attribute it to the junction nearest along the path. A
//! violating junction, together with its neighbours passed within one shaper window of it
//! (their corners overlap in the command, so they are settled together), has its cap
//! lowered to [`LOWER_FACTOR`] × its speed; once a cap holds, it is raised again by
//! bisection between the last speed that held and the lowest that failed, to within
//! [`SPEED_RESOLUTION`]. The deviation grows with the junction speed, so this converges
//! in a few passes. A junction already at rest that still violates (the shaper spreads the
//! braking into the next block's start) becomes a stop with a pause: doubled from
//! [`FIRST_PAUSE_SAMPLES`] samples until it holds, then bisected to one sample. Every pass
//! re-renders the whole program (O(samples)); passes are capped at [`MAX_PASSES`], after
//! which the junctions still out of the band are warned about, with their G-code line.
//!
//! The distance is the nearest point among the segments within a path-length window
//! around the sample's programmed position p(t − τ) (the local search of
//! [`crate::geom::NearSearch`]): a minimum over fewer segments than the whole path,
//! so an upper bound of the true distance — holding it holds the band.

use crate::compensate::Butterworth;
use crate::geom::{point_segment_distance, Clock, NearSearch, Polyline};
use crate::machine::{Machine, ToleranceOn};
use crate::plan::{Block, Path, Plan, PlanOptions, PlanWarning, Planner, StopReason};
use crate::profile::runs;
use crate::response::Plants;
use crate::shape::AxisShaping;
use crate::trajectory::{render, Trajectory};

/// A violating junction's cap becomes this fraction of its speed.
pub const LOWER_FACTOR: f64 = 0.7;
/// The speed bisection stops when the bracket is within this fraction of the failed
/// speed (or [`MIN_SPEED_MM_S`], whichever is larger).
pub const SPEED_RESOLUTION: f64 = 0.01;
/// Below this a lowered junction becomes a stop, mm/s.
pub const MIN_SPEED_MM_S: f64 = 0.5;
/// The first pause tried at a stop that cannot hold the tolerance, in samples.
pub const FIRST_PAUSE_SAMPLES: f64 = 2.0;
/// The longest pause tried, s.
pub const MAX_PAUSE_S: f64 = 2.0;
/// Passes (plan + render + measure) before giving up.
pub const MAX_PASSES: usize = 80;
/// Distances below this are recorded from the three segments around the sample without
/// the wider search, mm (0.1 µm: far below any tolerance).
const FLOOR_MM: f64 = 1e-4;

/// Measured deviation of the written command near every junction: the largest distance
/// from a sample attributed to junction j (nearest along the path) to the programmed
/// polyline, mm. Local search, an upper bound of the true distance.
pub fn measure(plan: &Plan, traj: &Trajectory, shaping: &AxisShaping) -> Vec<f64> {
    measure_in(plan, traj, shaping, half_window_mm(&plan.path, shaping))
}

/// Half-width of the path-length window searched for the nearest segment, mm: the
/// command lags p(t − τ) by at most about a shaper's span (and the compensation filter's
/// smoothing): two spans at the fastest feed, and at least 1 mm.
fn half_window_mm(path: &Path, shaping: &AxisShaping) -> f64 {
    let fastest = path.blocks.iter().map(|b| b.feed_mm_s).fold(0.0, f64::max);
    1.0 + 2.0 * fastest * shaping.settle_s()
}

/// [`measure`] with the nearest-segment search over ±`half_window` mm of path.
fn measure_in(plan: &Plan, traj: &Trajectory, shaping: &AxisShaping, half_window: f64) -> Vec<f64> {
    let n_j = plan.path.junctions.len();
    let mut out = vec![0.0; n_j];
    if plan.path.blocks.is_empty() || traj.rows.is_empty() {
        return out;
    }
    let line = Polyline::of_plan(plan);
    let all_runs = runs(plan);
    let delay = if shaping.is_shaped() {
        shaping.tau_s
    } else {
        0.0
    };
    let mut clock = Clock::new(plan, &all_runs, &line, traj, delay);
    let mut search = NearSearch::new(&line, half_window);
    let s = &line.s_mm;
    let n_seg = line.segments();
    let mut b = 0usize;
    for (i, p) in traj.rows.iter().enumerate() {
        let (_, s_ref) = clock.at(traj.first_index + i as i64);
        while b + 1 < n_seg && s[b + 1] <= s_ref {
            b += 1;
        }
        let j = if s_ref - s[b] <= s[b + 1] - s_ref {
            b
        } else {
            b + 1
        };
        let mut d0 = f64::INFINITY;
        for k in b.saturating_sub(1)..=(b + 1).min(n_seg - 1) {
            d0 = d0.min(point_segment_distance(*p, line.points[k], line.points[k + 1]).0);
        }
        // The wider search can only lower the distance: it matters only when it could
        // raise the junction's maximum.
        let d = if d0 > out[j] && d0 > FLOOR_MM {
            search.nearest(*p, s_ref).distance_mm.min(d0)
        } else {
            d0
        };
        if d > out[j] {
            out[j] = d;
        }
    }
    out
}

/// The deviation the search holds near every junction: the written command's and, with
/// `plants` (`tolerance_on: machine`), the larger of it and the predicted response's
/// (src/response.rs), both measured the same way ([`measure_in`]).
fn measure_held(
    plan: &Plan,
    traj: &Trajectory,
    shaping: &AxisShaping,
    half_window: f64,
    plants: Option<&Plants>,
) -> Vec<f64> {
    let mut out = measure_in(plan, traj, shaping, half_window);
    if let Some(p) = plants {
        let response = measure_in(plan, &p.respond(traj), shaping, half_window);
        for (o, r) in out.iter_mut().zip(response) {
            *o = o.max(r);
        }
    }
    out
}

/// The outcome of planning in mm mode.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub plan: Plan,
    pub trajectory: Trajectory,
    /// Measured deviation of the written command near every junction, mm ([`measure`]).
    pub measured_mm: Vec<f64>,
    /// The same of the predicted response of the machine's axis models to it, mm
    /// (src/response.rs; None without a model). Held within the tolerance too with
    /// `tolerance_on: machine`.
    pub response_mm: Option<Vec<f64>>,
    /// Passes run (plan + render + measure).
    pub passes: usize,
    /// Junctions given a stop and a pause to hold their tolerance.
    pub pauses: usize,
    /// Samples rendered over all passes (whole passes and windows).
    pub rendered_samples: u64,
    /// The extra cap the search settled on at every junction, mm/s (infinite where it
    /// lowered nothing); with `plan.path` and [`Outcome::options`] it re-plans the same.
    pub caps_mm_s: Vec<f64>,
    /// The pause the search added at every junction, s (already in `plan.path`).
    pub extra_pause_s: Vec<f64>,
}

impl Outcome {
    /// The options the final plan was made with.
    pub fn options(&self) -> PlanOptions {
        PlanOptions {
            extra_caps: Some(self.caps_mm_s.clone()),
            regulated: Some(
                self.plan
                    .path
                    .junctions
                    .iter()
                    .map(|j| j.tolerance_mm.is_none())
                    .collect(),
            ),
        }
    }
}

/// Bisection state of one junction.
#[derive(Debug, Clone, Copy, Default)]
struct State {
    /// Largest cap that held, lowest speed that failed, cap tried now (mm/s).
    lo: Option<f64>,
    hi: Option<f64>,
    trial: Option<f64>,
    /// Extra pause: longest that failed, shortest that held, tried now (s).
    pause_bad: f64,
    pause_ok: Option<f64>,
    pause: Option<f64>,
    gave_up: bool,
}

impl State {
    fn converged(lo: f64, hi: f64) -> bool {
        hi - lo <= (SPEED_RESOLUTION * hi).max(MIN_SPEED_MM_S)
    }
}

/// The programmed motion's clock, from the plan alone: every run's blocks at their
/// run-local times, the runs one after another with `gap_s` between them (wider than any
/// margin used here, so no two runs are ever near in time).
struct Timeline {
    /// Arrival at every junction (a run's first junction: the start of its run).
    junction_s: Vec<f64>,
    /// Start and end of every block.
    block_s: Vec<(f64, f64)>,
    /// Start of every block on its run's own clock.
    local_start_s: Vec<f64>,
}

impl Timeline {
    fn new(plan: &Plan, gap_s: f64) -> Self {
        let n_b = plan.path.blocks.len();
        let mut tl = Timeline {
            junction_s: vec![0.0; n_b + 1],
            block_s: vec![(0.0, 0.0); n_b],
            local_start_s: vec![0.0; n_b],
        };
        let mut base = 0.0;
        for run in runs(plan) {
            for (i, b) in (run.first_block..run.end_block).enumerate() {
                let start = run.block_start_s[i];
                let end = start + run.phases[i].duration();
                if i == 0 {
                    tl.junction_s[b] = base;
                }
                tl.junction_s[b + 1] = base + end;
                tl.block_s[b] = (base + start, base + end);
                tl.local_start_s[b] = start;
            }
            base += run.end_s + gap_s;
        }
        tl
    }

    /// The blocks that touch junction j (j − 1 and j), as a time span: the programmed
    /// motion whose samples are attributed to j.
    fn core(&self, j: usize) -> (f64, f64) {
        let n_b = self.block_s.len();
        let before = if j > 0 { j - 1 } else { 0 };
        (self.block_s[before].0, self.block_s[j.min(n_b - 1)].1)
    }

    /// The blocks `[first, last)` that overlap the time span `[lo, hi]`.
    fn blocks_in(&self, lo: f64, hi: f64) -> (usize, usize) {
        (
            self.block_s.partition_point(|&(_, e)| e < lo),
            self.block_s.partition_point(|&(s, _)| s <= hi),
        )
    }
}

/// What a windowed re-measure needs besides the plan: the written command at a sample
/// depends only on the programmed motion within `margin_s` of it (the shapers' span and
/// delays, and the compensation filter's decay to 1e-12 mm,
/// [`crate::stream::assemble::overlap`]), and its distance only on the path within
/// `half_window_mm` of its programmed position.
struct Windowing<'a> {
    shaping: &'a AxisShaping,
    filter: Option<&'a Butterworth>,
    period_s: f64,
    margin_s: f64,
    half_window_mm: f64,
    /// Path length at every junction, mm.
    s_mm: Vec<f64>,
    /// The plants whose response is held too, and the margin before a sample: `margin_s`
    /// plus the plants' memory ([`Plants::memory_s`]) with them.
    plants: Option<&'a Plants>,
    lead_s: f64,
}

impl Windowing<'_> {
    /// Re-measures, in `measured`, the junctions whose measurement the changes from
    /// `prev` to `plan` (speeds, pauses, stops) can reach, by rendering only the windows
    /// of blocks around them; returns the samples rendered.
    fn remeasure(&self, prev: &Plan, plan: &Plan, tl: &Timeline, measured: &mut [f64]) -> usize {
        let jn = &plan.path.junctions;
        let pj = &prev.path.junctions;
        let n_b = plan.path.blocks.len();
        let moved: Vec<bool> = (0..=n_b)
            .map(|j| {
                plan.speeds[j] != prev.speeds[j]
                    || jn[j].pause_s != pj[j].pause_s
                    || jn[j].stop != pj[j].stop
            })
            .collect();
        let mut changed = vec![0usize; n_b + 1];
        for b in 0..n_b {
            changed[b + 1] = changed[b] + usize::from(moved[b] || moved[b + 1]);
        }
        let dirty: Vec<bool> = (0..=n_b)
            .map(|j| {
                let (lo, hi) = tl.core(j);
                let (f, l) = tl.blocks_in(lo - self.lead_s, hi + self.margin_s);
                l > f && changed[l] > changed[f]
            })
            .collect();
        let mut samples = 0;
        let mut j = 0;
        let mut window: Option<(usize, usize, usize, usize)> = None;
        while j <= n_b {
            if !dirty[j] {
                j += 1;
                continue;
            }
            let ja = j;
            while j <= n_b && dirty[j] {
                j += 1;
            }
            let jb = j - 1;
            let (first, last) = self.blocks_for(tl, ja, jb);
            window = match window {
                Some((f, l, a, _)) if first <= l => Some((f, l.max(last), a, jb)),
                Some(w) => {
                    samples += self.measure_window(plan, tl, w, measured);
                    Some((first, last, ja, jb))
                }
                None => Some((first, last, ja, jb)),
            };
        }
        if let Some(w) = window {
            samples += self.measure_window(plan, tl, w, measured);
        }
        samples
    }

    /// The blocks whose motion the samples of junctions `ja..=jb` depend on.
    fn blocks_for(&self, tl: &Timeline, ja: usize, jb: usize) -> (usize, usize) {
        let n_b = tl.block_s.len();
        let (lo, hi) = (tl.core(ja).0, tl.core(jb).1);
        let (mut first, mut last) = tl.blocks_in(lo - self.lead_s, hi + self.margin_s);
        let (s_lo, s_hi) = (
            self.s_mm[ja.saturating_sub(1)],
            self.s_mm[(jb + 1).min(n_b)],
        );
        while first > 0 && s_lo - self.s_mm[first] < self.half_window_mm {
            first -= 1;
        }
        while last < n_b && self.s_mm[last] - s_hi < self.half_window_mm {
            last += 1;
        }
        (first, last)
    }

    /// Renders blocks `[first, last)` alone and measures junctions `ja..=jb` on it.
    fn measure_window(
        &self,
        plan: &Plan,
        tl: &Timeline,
        (first, last, ja, jb): (usize, usize, usize, usize),
        measured: &mut [f64],
    ) -> usize {
        let (sub, shift) = window_plan(plan, tl.local_start_s[first], first, last, self.period_s);
        let traj = render(&sub, self.shaping, self.filter, self.period_s);
        let m = measure_held(&sub, &traj, self.shaping, self.half_window_mm, self.plants);
        for (j, out) in measured.iter_mut().enumerate().take(jb + 1).skip(ja) {
            *out = m[j + shift - first];
        }
        traj.rows.len()
    }
}

/// Blocks `[first, last)` of `plan` as a plan of their own, whose samples fall where the
/// whole plan's do: a block starting inside a run is preceded by a block of no length
/// (at the block's start, at its entry speed) and a pause that puts the block's start at
/// its run-local time `local_start_s` modulo the sample period. Returns the plan and the
/// number of junctions put in front (sub-plan junction k is junction `first − shift + k`).
fn window_plan(
    plan: &Plan,
    local_start_s: f64,
    first: usize,
    last: usize,
    period_s: f64,
) -> (Plan, usize) {
    let path = &plan.path;
    let starts_run = first == 0 || path.junctions[first].run_break;
    let mut blocks = Vec::with_capacity(last - first + 1);
    let mut junctions = Vec::with_capacity(last - first + 2);
    let mut speeds = Vec::with_capacity(last - first + 2);
    let mut reports = Vec::with_capacity(last - first + 2);
    let shift = usize::from(!starts_run);
    if starts_run {
        junctions.push(path.junctions[first].clone());
    } else {
        let b = &path.blocks[first];
        blocks.push(Block {
            end_mm: b.start_mm,
            length_mm: 0.0,
            ..b.clone()
        });
        let mut j = path.junctions[first].clone();
        (j.stop, j.dwell_s, j.pause_s) = (None, 0.0, 0.0);
        junctions.push(j.clone());
        j.pause_s = local_start_s - (local_start_s / period_s).floor() * period_s;
        junctions.push(j);
        speeds.push(plan.speeds[first]);
        reports.push(plan.junctions[first]);
    }
    blocks.extend_from_slice(&path.blocks[first..last]);
    junctions.extend_from_slice(&path.junctions[first + 1..=last]);
    speeds.extend_from_slice(&plan.speeds[first..=last]);
    reports.extend_from_slice(&plan.junctions[first..=last]);
    let sub = Plan {
        path: Path {
            blocks,
            junctions,
            start_mm: path.blocks[first].start_mm,
            moves_z: path.moves_z,
            warnings: Vec::new(),
        },
        speeds,
        junctions: reports,
        accel_mm_s2: plan.accel_mm_s2,
        tolerance_mm2: plan.tolerance_mm2,
        passes: plan.passes,
        warnings: Vec::new(),
    };
    (sub, shift)
}

/// Plans a path whose junctions carry a tolerance in mm (the others follow the Eq. 17
/// regulation), rendering and measuring the written command until every such junction
/// holds its tolerance at the largest speed that does.
pub fn plan(planner: &Planner, path: Path, machine: &Machine, shaping: &AxisShaping) -> Outcome {
    plan_rendering(planner, path, machine, shaping, Rendering::Windowed)
}

/// How the search renders the command on its passes after the first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rendering {
    /// Only the windows of blocks around the junctions whose measurement the last pass's
    /// changes can reach, the whole command again once the search has converged.
    Windowed,
    /// The whole command on every pass (the search before windows: the reference the
    /// windowed search is tested and benchmarked against).
    Whole,
}

/// [`plan`] with the given rendering of the passes.
pub fn plan_rendering(
    planner: &Planner,
    path: Path,
    machine: &Machine,
    shaping: &AxisShaping,
    rendering: Rendering,
) -> Outcome {
    let n_j = path.junctions.len();
    let n = n_j.saturating_sub(1);
    let period = machine.sample_period_s;
    let tolerance: Vec<Option<f64>> = path.junctions.iter().map(|j| j.tolerance_mm).collect();
    let mut options = PlanOptions {
        extra_caps: Some(vec![f64::INFINITY; n_j]),
        regulated: Some(tolerance.iter().map(|d| d.is_none()).collect()),
    };
    // A pause can be held only inside a run: not at the program's start or end, nor at a
    // dwell or M0/M1 (those already hold still, and compensation does not cross them).
    let can_pause: Vec<bool> = (0..n_j)
        .map(|j| j > 0 && j < n && !path.junctions[j].run_break)
        .collect();
    let group_window_s = shaping.settle_s();
    let filter = Butterworth::for_machine(machine, shaping);
    let half_window = half_window_mm(&path, shaping);
    let fastest = path.blocks.iter().map(|b| b.feed_mm_s).fold(0.0, f64::max);
    let overlap = crate::stream::assemble::overlap(filter.as_ref(), shaping, fastest);
    let margin_s = shaping.settle_s() + shaping.tau_s + (overlap + 4) as f64 * period;
    let plants = Plants::for_machine(machine, shaping);
    let held = plants
        .as_ref()
        .filter(|_| machine.tolerance_on == ToleranceOn::Machine);
    let windowing = Windowing {
        shaping,
        filter: filter.as_ref(),
        period_s: period,
        margin_s,
        half_window_mm: half_window,
        s_mm: Polyline::of_plan_path(&path).s_mm,
        plants: held,
        lead_s: margin_s + held.map_or(0.0, Plants::memory_s),
    };
    let gap_s = margin_s + windowing.lead_s + group_window_s + 1.0;
    let mut state = vec![State::default(); n_j];
    let mut passes = 0;
    let mut rendered = 0u64;
    // The last pass's plan and measurement; whether the next pass renders everything.
    let mut prev: Option<(Plan, Vec<f64>)> = None;
    let mut need_full = true;
    loop {
        let mut p = path.clone();
        for (j, st) in state.iter().enumerate() {
            if let Some(extra) = st.pause {
                let jn = &mut p.junctions[j];
                if jn.stop.is_none() {
                    jn.stop = Some(StopReason::Tolerance);
                }
                jn.pause_s += extra;
            }
        }
        let caps = options.extra_caps.as_mut().unwrap();
        for (c, st) in caps.iter_mut().zip(&state) {
            *c = st.trial.unwrap_or(f64::INFINITY);
        }
        let mut plan = planner.plan_with(p, &options);
        let timeline = Timeline::new(&plan, gap_s);
        // The whole command on the first pass, to confirm a converged search (the
        // samples of junctions a window did not reach fall at other phases of the grid
        // once earlier speeds moved) and on the last; between, only the windows around
        // the junctions the last pass's changes can reach.
        let full = need_full || passes + 1 >= MAX_PASSES || rendering == Rendering::Whole;
        let (trajectory, measured) = match prev.take() {
            Some((before, mut measured)) if !full => {
                let n = windowing.remeasure(&before, &plan, &timeline, &mut measured);
                rendered += n as u64;
                (None, measured)
            }
            _ => {
                let traj = render(&plan, shaping, filter.as_ref(), period);
                let measured = measure_held(&plan, &traj, shaping, half_window, held);
                rendered += traj.rows.len() as u64;
                (Some(traj), measured)
            }
        };
        passes += 1;
        let violating: Vec<usize> = (0..n_j)
            .filter(|&j| tolerance[j].is_some_and(|d| measured[j] > d))
            .collect();
        let done = passes >= MAX_PASSES;
        let mut changed = false;
        if !done {
            let times = &timeline.junction_s;
            let mut is_violating = vec![false; n_j];
            // Every junction whose cap must fall: the violators and their neighbours
            // within one shaper window.
            let mut lower = vec![false; n_j];
            for &j in &violating {
                is_violating[j] = true;
                lower[j] = true;
                let mut k = j;
                while k > 0 && times[j] - times[k - 1] <= group_window_s {
                    k -= 1;
                    lower[k] = true;
                }
                let mut k = j;
                while k < n && times[k + 1] - times[j] <= group_window_s {
                    k += 1;
                    lower[k] = true;
                }
            }
            for j in 0..n_j {
                let st = &mut state[j];
                let v = plan.speeds[j];
                if is_violating[j] && v <= 0.0 {
                    // At rest and still out of the band: a pause, longer, or give up.
                    if st.gave_up {
                        continue;
                    }
                    if !can_pause[j] {
                        st.gave_up = true;
                        continue;
                    }
                    // The speed search is over: the junction stays a stop.
                    (st.lo, st.hi, st.trial) = (Some(0.0), Some(0.0), Some(0.0));
                    let current = st.pause.unwrap_or(0.0);
                    st.pause_bad = st.pause_bad.max(current);
                    if st.pause_ok.is_some_and(|ok| ok <= st.pause_bad) {
                        st.pause_ok = None;
                    }
                    let next = match st.pause_ok {
                        Some(ok) if ok - st.pause_bad > period => 0.5 * (ok + st.pause_bad),
                        Some(ok) => ok,
                        None => (2.0 * current).max(FIRST_PAUSE_SAMPLES * period),
                    };
                    if next > MAX_PAUSE_S {
                        st.gave_up = true;
                    } else {
                        st.pause = Some(next);
                        changed = true;
                    }
                    continue;
                }
                if lower[j] {
                    if v <= 0.0 {
                        continue;
                    }
                    let hi = st.hi.map_or(v, |h| h.min(v));
                    st.hi = Some(hi);
                    if st.lo.is_some_and(|lo| lo >= hi) {
                        st.lo = None;
                    }
                    let mut trial = match st.lo {
                        Some(lo) if !State::converged(lo, hi) => 0.5 * (lo + hi),
                        Some(lo) => lo,
                        None => LOWER_FACTOR * hi,
                    };
                    if trial < MIN_SPEED_MM_S && st.lo.is_none() {
                        trial = 0.0;
                    }
                    st.trial = Some(trial);
                    changed = true;
                    continue;
                }
                if is_violating[j] {
                    continue;
                }
                // Held: raise the cap again while the bracket is wide, shorten the pause
                // while its bracket is above a sample.
                if let Some(trial) = st.trial {
                    let lo = st.lo.map_or(trial, |lo| lo.max(trial));
                    st.lo = Some(lo);
                    if let Some(hi) = st.hi {
                        if !State::converged(lo, hi) {
                            st.trial = Some(0.5 * (lo + hi));
                            changed = true;
                        }
                    }
                }
                if let Some(extra) = st.pause {
                    st.pause_ok = Some(extra);
                    if extra - st.pause_bad > period {
                        st.pause = Some(0.5 * (extra + st.pause_bad));
                        changed = true;
                    }
                }
            }
        }
        let Some(trajectory) = trajectory.filter(|_| !changed) else {
            // A converged windowed pass is confirmed on the whole command next.
            need_full = !changed;
            prev = Some((plan, measured));
            continue;
        };
        {
            // Both deviations apart (the search held their maximum with `held`).
            let response_mm = plants
                .as_ref()
                .map(|p| measure_in(&plan, &p.respond(&trajectory), shaping, half_window));
            let measured = match held {
                Some(_) => measure_in(&plan, &trajectory, shaping, half_window),
                None => measured,
            };
            for &j in &violating {
                let on_response = held.and(response_mm.as_ref()).map(|r| r[j]);
                plan.warnings.push(PlanWarning {
                    line: plan.path.junctions[j].line,
                    message: format!(
                        "corner tolerance {} mm not held: the written command is {:.4} mm{} from \
                         the programmed path here{}",
                        tolerance[j].unwrap(),
                        measured[j],
                        on_response.map_or(String::new(), |r| format!(
                            " and the machine's predicted response {r:.4} mm"
                        )),
                        if passes >= MAX_PASSES {
                            format!(" after {MAX_PASSES} passes")
                        } else if can_pause[j] {
                            // The pause the plan holds here (safety pause and the search's),
                            // the junction's and the report's `pause_s`.
                            let pause_s = plan.path.junctions[j].pause_s;
                            format!(
                                " even at rest with a pause of {pause_s:.4} s (the longest the \
                                 search tries within its {MAX_PAUSE_S} s limit)"
                            )
                        } else {
                            // program start or end, dwell, M0/M1: no corner speed to lower
                            " at a rest point, where no corner speed or pause can help (per-axis \
                             shapers bend accelerating lines, and `--compensation paper` \
                             overshoots rest points, both in proportion to the acceleration)"
                                .to_string()
                        }
                    ),
                });
            }
            let pauses = state.iter().filter(|s| s.pause.is_some()).count();
            return Outcome {
                plan,
                trajectory,
                measured_mm: measured,
                response_mm,
                passes,
                pauses,
                rendered_samples: rendered,
                caps_mm_s: options.extra_caps.take().unwrap(),
                extra_pause_s: state.iter().map(|s| s.pause.unwrap_or(0.0)).collect(),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::{parse, ParseOptions};
    use crate::plan::build_path;

    /// A zigzag of `n` 1 mm segments turning ±40° at F1200 (20 mm/s, 50 ms a segment).
    fn zigzag(n: usize) -> String {
        let mut g = String::from("G21 G90 G94\nG0 X0 Y0\nG1 F1200\n");
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            h += if i % 2 == 0 { 40f64 } else { -40.0 }.to_radians();
            x += h.cos();
            y += h.sin();
            g.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
        }
        g
    }

    /// The shaping and the planner's path of a program's text on `machine`.
    pub(super) fn path_of(text: &str, machine: &Machine) -> (AxisShaping, Path) {
        let program = parse(text.as_bytes(), "test.nc", &ParseOptions::default()).unwrap();
        let shaping = AxisShaping::for_machine(machine);
        let path = build_path(
            &program.commands,
            [0.0; 3],
            machine,
            shaping.safety_pause_s(),
        );
        (shaping, path)
    }

    /// The search's windowing of `plan` (its margin, half window and, with `plants`, the
    /// plants' memory as extra lead).
    pub(super) fn windowing_of<'a>(
        plan: &Plan,
        shaping: &'a AxisShaping,
        filter: Option<&'a Butterworth>,
        period: f64,
        plants: Option<&'a Plants>,
    ) -> Windowing<'a> {
        let fastest = plan
            .path
            .blocks
            .iter()
            .map(|b| b.feed_mm_s)
            .fold(0.0, f64::max);
        let overlap = crate::stream::assemble::overlap(filter, shaping, fastest);
        let margin_s = shaping.settle_s() + shaping.tau_s + (overlap + 4) as f64 * period;
        Windowing {
            shaping,
            filter,
            period_s: period,
            margin_s,
            half_window_mm: half_window_mm(&plan.path, shaping),
            s_mm: Polyline::of_plan(plan).s_mm,
            plants,
            lead_s: margin_s + plants.map_or(0.0, Plants::memory_s),
        }
    }

    /// A window's own render measures the junctions it was made for as the whole
    /// command does (to 1e-9 mm): the margin covers the shapers and the compensation's
    /// decay, and the window's samples fall on the whole command's grid.
    #[test]
    fn a_window_measures_as_the_whole_command() {
        let mut machine = Machine::paper();
        machine.tolerance_mm = Some(0.05);
        let (shaping, path) = path_of(&zigzag(400), &machine);
        let planner = Planner::new(&machine, &shaping);
        let plan = planner.plan(path);
        let filter = Butterworth::for_machine(&machine, &shaping);
        let period = machine.sample_period_s;
        let hw = half_window_mm(&plan.path, &shaping);
        let whole = measure_in(
            &plan,
            &render(&plan, &shaping, filter.as_ref(), period),
            &shaping,
            hw,
        );
        let w = windowing_of(&plan, &shaping, filter.as_ref(), period, None);
        let tl = Timeline::new(&plan, 1e3);
        for (ja, jb) in [(0, 3), (150, 160), (251, 251), (395, 400)] {
            let (first, last) = w.blocks_for(&tl, ja, jb);
            assert!(
                ja == 0 || first > 0,
                "window ({first}, {last}) is the whole program"
            );
            assert!(
                jb == 400 || last < 400,
                "window ({first}, {last}) is the whole program"
            );
            let mut measured = vec![f64::NAN; 401];
            let samples = w.measure_window(&plan, &tl, (first, last, ja, jb), &mut measured);
            assert!(samples > 0);
            for j in ja..=jb {
                assert!(
                    (measured[j] - whole[j]).abs() < 1e-9,
                    "junction {j}: window {} whole {}",
                    measured[j],
                    whole[j]
                );
            }
            assert!(measured.iter().filter(|m| !m.is_nan()).count() == jb - ja + 1);
        }
    }
}

#[cfg(test)]
mod response_tests {
    use super::*;
    use crate::machine::ShaperKind;

    /// A window's response, started at rest at the window's own start with the plants'
    /// memory as extra lead, measures its junctions as the whole program's response
    /// (simulated from the program's start) does, within 1e-5 mm (a fifth of a percent of
    /// the 0.05 mm band), on the random walk at full speed: ZVD compensated (whose margin,
    /// the compensation's decay, is long already), EI (vibration V = 5 % at f0) without
    /// compensation, and no shaper. Without the extra lead the EI and unshaped windows
    /// miss by far more: the plant's ringing from before the window is lost.
    #[test]
    fn a_window_response_measures_as_the_whole_response() {
        let mut ei = Machine::paper();
        ei.shaper = ShaperKind::Ei;
        ei.compensation.enabled = false;
        let mut unshaped = Machine::paper();
        unshaped.shaper = ShaperKind::None;
        for (name, machine, memory_matters) in [
            ("zvd", Machine::paper(), false),
            ("ei", ei, true),
            ("none", unshaped, true),
        ] {
            let [with, without] = window_errors(machine);
            eprintln!(
                "{name}: window vs whole response, with the memory lead {with:.3e} mm, \
                 without {without:.3e} mm"
            );
            assert!(with < 1e-5, "{name}: {with}");
            if memory_matters {
                assert!(without > 10.0 * with.max(1e-7), "{name}: {with} {without}");
            }
        }
    }

    /// The largest |window − whole| of the held measure (where the response is the
    /// larger) over four windows of the random walk, with and without the memory lead.
    fn window_errors(mut machine: Machine) -> [f64; 2] {
        machine.tolerance_mm = Some(0.05);
        machine.normal_accel_mm_s2 = Some(1e5);
        machine.tolerance_on = ToleranceOn::Machine;
        let (shaping, path) =
            super::tests::path_of(include_str!("../data/paths/random.nc"), &machine);
        let n_j = path.junctions.len();
        let planner = Planner::new(&machine, &shaping);
        let plan = planner.plan_with(
            path,
            &PlanOptions {
                extra_caps: None,
                regulated: Some(vec![false; n_j]),
            },
        );
        let filter = Butterworth::for_machine(&machine, &shaping);
        let plants = Plants::for_machine(&machine, &shaping).unwrap();
        let period = machine.sample_period_s;
        let hw = half_window_mm(&plan.path, &shaping);
        let traj = render(&plan, &shaping, filter.as_ref(), period);
        let whole = measure_held(&plan, &traj, &shaping, hw, Some(&plants));
        let command = measure_in(&plan, &traj, &shaping, hw);
        let tl = Timeline::new(&plan, 1e3);
        let mut worst = [0.0f64; 2];
        for (k, worst) in worst.iter_mut().enumerate() {
            let mut w =
                super::tests::windowing_of(&plan, &shaping, filter.as_ref(), period, Some(&plants));
            if k == 1 {
                w.lead_s = w.margin_s;
            }
            for (ja, jb) in [(300, 320), (1000, 1000), (1500, 1540), (1990, 2000)] {
                let (first, last) = w.blocks_for(&tl, ja, jb);
                assert!(
                    first > 0,
                    "window ({first}, {last}) starts at the program start"
                );
                let mut measured = vec![f64::NAN; n_j];
                w.measure_window(&plan, &tl, (first, last, ja, jb), &mut measured);
                for j in ja..=jb {
                    // Where the response is the larger, the window's error is the response's.
                    if whole[j] > command[j] {
                        *worst = worst.max((measured[j] - whole[j]).abs());
                    }
                }
            }
        }
        worst
    }
}
