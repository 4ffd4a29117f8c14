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
use crate::machine::Machine;
use crate::plan::{Path, Plan, PlanOptions, PlanWarning, Planner, StopReason};
use crate::profile::runs;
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
    let fastest = plan
        .path
        .blocks
        .iter()
        .map(|b| b.feed_mm_s)
        .fold(0.0, f64::max);
    // The command lags p(t − τ) by at most about a shaper's span (and the compensation
    // filter's smoothing): two spans at the fastest feed, and at least 1 mm.
    let half_window = 1.0 + 2.0 * fastest * shaping.settle_s();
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

/// The outcome of planning in mm mode.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub plan: Plan,
    pub trajectory: Trajectory,
    /// Measured deviation near every junction, mm ([`measure`]).
    pub measured_mm: Vec<f64>,
    /// Passes run (plan + render + measure).
    pub passes: usize,
    /// Junctions given a stop and a pause to hold their tolerance.
    pub pauses: usize,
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

/// Times at which the programmed motion passes every junction (arrival), on the global
/// clock of `traj`.
fn passage_times(plan: &Plan, traj: &Trajectory) -> Vec<f64> {
    let mut t = vec![0.0; plan.path.junctions.len()];
    for (run, info) in runs(plan).iter().zip(&traj.runs) {
        let t0 = traj.time(info.offset);
        for (i, b) in (run.first_block..run.end_block).enumerate() {
            if i == 0 {
                t[b] = t0;
            }
            t[b + 1] = t0 + run.block_start_s[i] + run.phases[i].duration();
        }
    }
    t
}

/// Plans a path whose junctions carry a tolerance in mm (the others follow the Eq. 17
/// regulation), rendering and measuring the written command until every such junction
/// holds its tolerance at the largest speed that does.
pub fn plan(planner: &Planner, path: Path, machine: &Machine, shaping: &AxisShaping) -> Outcome {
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
    let mut state = vec![State::default(); n_j];
    let mut passes = 0;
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
        let trajectory = render(&plan, shaping, filter.as_ref(), period);
        let measured = measure(&plan, &trajectory, shaping);
        passes += 1;
        let violating: Vec<usize> = (0..n_j)
            .filter(|&j| tolerance[j].is_some_and(|d| measured[j] > d))
            .collect();
        let done = passes >= MAX_PASSES;
        let mut changed = false;
        if !done {
            let times = passage_times(&plan, &trajectory);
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
        if !changed {
            for &j in &violating {
                plan.warnings.push(PlanWarning {
                    line: plan.path.junctions[j].line,
                    message: format!(
                        "corner tolerance {} mm not held: the written command is {:.4} mm from \
                         the programmed path here{}",
                        tolerance[j].unwrap(),
                        measured[j],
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
                            " at a rest point, where no corner speed or pause can help (with \
                             compensation the command overshoots rest points, and per-axis \
                             shapers bend accelerating lines, both in proportion to the \
                             acceleration)"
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
                passes,
                pauses,
                caps_mm_s: options.extra_caps.take().unwrap(),
                extra_pause_s: state.iter().map(|s| s.pause.unwrap_or(0.0)).collect(),
            };
        }
    }
}
