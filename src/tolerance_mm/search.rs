//! The search on one window of blocks: plan, render, measure, lower or raise the caps and
//! pauses of the junctions that carry a tolerance, until a whole render confirms them.
//! The streaming driver ([`super::streamed`]) runs it on a sliding window of the program
//! (the junctions behind the window's open part fixed at their final speeds); the
//! whole-program oracle ([`super::oracle`]) on the whole program at once.

use super::{
    measure_held, measure_in, Rendering, FIRST_PAUSE_SAMPLES, LOWER_FACTOR, MAX_PASSES, MAX_PAUSE_S,
};
use super::{MIN_SPEED_MM_S, SPEED_RESOLUTION};
use crate::compensate::Butterworth;
use crate::geom::Polyline;
use crate::plan::{Block, Path, Plan, PlanOptions, PlanWarning, Planner, StopReason};
use crate::profile::runs;
use crate::response::Plants;
use crate::shape::AxisShaping;
use crate::trajectory::{render, Trajectory};

/// Bisection state of one junction.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct State {
    /// Largest cap that held, lowest speed that failed, cap tried now (mm/s).
    lo: Option<f64>,
    hi: Option<f64>,
    pub(crate) trial: Option<f64>,
    /// Extra pause: longest that failed, shortest that held, tried now (s).
    pause_bad: f64,
    pause_ok: Option<f64>,
    pub(crate) pause: Option<f64>,
    gave_up: bool,
}

impl State {
    fn converged(lo: f64, hi: f64) -> bool {
        hi - lo <= (SPEED_RESOLUTION * hi).max(MIN_SPEED_MM_S)
    }

    /// At rest and still out of the band: a pause, longer (doubled, then bisected to a
    /// sample), or give up. Returns whether the state changed.
    fn at_rest(&mut self, can_pause: bool, period: f64) -> bool {
        if self.gave_up {
            return false;
        }
        if !can_pause {
            self.gave_up = true;
            return false;
        }
        // The speed search is over: the junction stays a stop.
        (self.lo, self.hi, self.trial) = (Some(0.0), Some(0.0), Some(0.0));
        let current = self.pause.unwrap_or(0.0);
        self.pause_bad = self.pause_bad.max(current);
        if self.pause_ok.is_some_and(|ok| ok <= self.pause_bad) {
            self.pause_ok = None;
        }
        let next = match self.pause_ok {
            Some(ok) if ok - self.pause_bad > period => 0.5 * (ok + self.pause_bad),
            Some(ok) => ok,
            None => (2.0 * current).max(FIRST_PAUSE_SAMPLES * period),
        };
        if next > MAX_PAUSE_S {
            self.gave_up = true;
            return false;
        }
        self.pause = Some(next);
        true
    }

    /// The cap must fall below speed `v` (a violator or its neighbour): bisect between the
    /// last cap that held and `v`, or take [`LOWER_FACTOR`] of it. Returns whether the
    /// state changed.
    fn lower(&mut self, v: f64) -> bool {
        if v <= 0.0 {
            return false;
        }
        let hi = self.hi.map_or(v, |h| h.min(v));
        self.hi = Some(hi);
        if self.lo.is_some_and(|lo| lo >= hi) {
            self.lo = None;
        }
        let mut trial = match self.lo {
            Some(lo) if !State::converged(lo, hi) => 0.5 * (lo + hi),
            Some(lo) => lo,
            None => LOWER_FACTOR * hi,
        };
        if trial < MIN_SPEED_MM_S && self.lo.is_none() {
            trial = 0.0;
        }
        self.trial = Some(trial);
        true
    }

    /// Held: raise the cap again while the bracket is wide, shorten the pause while its
    /// bracket is above a sample. Returns whether the state changed.
    fn held(&mut self, period: f64) -> bool {
        let mut changed = false;
        if let Some(trial) = self.trial {
            let lo = self.lo.map_or(trial, |lo| lo.max(trial));
            self.lo = Some(lo);
            if let Some(hi) = self.hi {
                if !State::converged(lo, hi) {
                    self.trial = Some(0.5 * (lo + hi));
                    changed = true;
                }
            }
        }
        if let Some(extra) = self.pause {
            self.pause_ok = Some(extra);
            if extra - self.pause_bad > period {
                self.pause = Some(0.5 * (extra + self.pause_bad));
                changed = true;
            }
        }
        changed
    }
}

/// The programmed motion's clock, from the plan alone: every run's blocks at their
/// run-local times, the runs one after another with `gap_s` between them (wider than any
/// margin used here, so no two runs are ever near in time).
pub(crate) struct Timeline {
    /// Arrival at every junction (a run's first junction: the start of its run).
    pub(crate) junction_s: Vec<f64>,
    /// Start and end of every block.
    block_s: Vec<(f64, f64)>,
    /// Start of every block on its run's own clock.
    local_start_s: Vec<f64>,
}

impl Timeline {
    pub(crate) fn new(plan: &Plan, gap_s: f64) -> Self {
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
pub(crate) struct Windowing<'a> {
    pub(crate) shaping: &'a AxisShaping,
    pub(crate) filter: Option<&'a Butterworth>,
    pub(crate) period_s: f64,
    pub(crate) margin_s: f64,
    pub(crate) half_window_mm: f64,
    /// Path length at every junction, mm.
    pub(crate) s_mm: Vec<f64>,
    /// The plants whose response is held too (`tolerance_on: machine`), and the lead
    /// before a sample: `margin_s`, plus the plants' memory ([`Plants::memory_s`]) with
    /// them (a window's plants start at rest at its start).
    pub(crate) plants: Option<&'a Plants>,
    pub(crate) lead_s: f64,
}

impl Windowing<'_> {
    /// Re-measures, in `measured`, the junctions whose measurement the changes from
    /// `prev` to `plan` (speeds, pauses, stops) can reach, by rendering only the windows
    /// of blocks around them; returns the samples rendered.
    fn remeasure(&self, prev: &Plan, plan: &Plan, tl: &Timeline, measured: &mut [f64]) -> usize {
        let dirty = self.dirty(prev, plan, tl);
        let n_b = plan.path.blocks.len();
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

    /// The junctions whose measurement the changes from `prev` to `plan` can reach.
    fn dirty(&self, prev: &Plan, plan: &Plan, tl: &Timeline) -> Vec<bool> {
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
        (0..=n_b)
            .map(|j| {
                let (lo, hi) = tl.core(j);
                let (f, l) = tl.blocks_in(lo - self.lead_s, hi + self.margin_s);
                l > f && changed[l] > changed[f]
            })
            .collect()
    }

    /// The blocks whose motion the samples of junctions `ja..=jb` depend on.
    pub(crate) fn blocks_for(&self, tl: &Timeline, ja: usize, jb: usize) -> (usize, usize) {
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
    pub(crate) fn measure_window(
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
pub(crate) fn window_plan(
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

/// What every window of one program is searched with.
pub(crate) struct Search<'a> {
    /// The plants whose predicted response is held within the tolerance too
    /// (`tolerance_on: machine`).
    pub(crate) plants: Option<Plants>,
    pub(crate) planner: &'a Planner,
    pub(crate) shaping: &'a AxisShaping,
    pub(crate) filter: Option<&'a Butterworth>,
    pub(crate) period_s: f64,
    /// How far in time the written command at a sample reaches into the programmed
    /// motion (shapers, delay, the compensation's overlap), s.
    pub(crate) margin_s: f64,
    /// The nearest-segment search's half window, mm ([`super::half_window_mm`]).
    pub(crate) half_window_mm: f64,
    /// Neighbours within this time of a violator are lowered with it, s.
    pub(crate) group_window_s: f64,
    pub(crate) rendering: Rendering,
}

/// One window of blocks to search: junctions `..fixed.len()` are final, held at the
/// speeds `fixed` (not searched, not regulated; their pauses are already in `path`).
pub(crate) struct Window<'w> {
    pub(crate) path: &'w Path,
    pub(crate) fixed: &'w [f64],
}

/// What the search settled on in a window.
pub(crate) struct Settled {
    /// The last pass's plan (the search's pauses and stops in its path).
    pub(crate) plan: Plan,
    /// The last pass's whole render of the window.
    pub(crate) trajectory: Trajectory,
    /// Measured deviation of the command near every junction, mm (on `trajectory`).
    pub(crate) measured: Vec<f64>,
    /// With plants, the same of their predicted response.
    pub(crate) response: Option<Vec<f64>>,
    /// The search's cap at every junction (infinite where it lowered nothing; the fixed
    /// junctions' speeds).
    pub(crate) caps: Vec<f64>,
    /// The pause the search added at every junction, s.
    pub(crate) extra_pause_s: Vec<f64>,
    pub(crate) passes: usize,
    pub(crate) rendered: u64,
    /// The junctions still out of the band, with their warning.
    pub(crate) not_held: Vec<(usize, PlanWarning)>,
    /// How often a fixed junction would have been lowered with a violating neighbour.
    pub(crate) held_back: usize,
}

impl Search<'_> {
    /// The search ([`super`]'s notes) on one window.
    pub(crate) fn run(&self, w: Window) -> Settled {
        let path = w.path;
        let n_j = path.junctions.len();
        let fixed = w.fixed.len();
        let tolerance: Vec<Option<f64>> = (0..n_j)
            .map(|j| path.junctions[j].tolerance_mm.filter(|_| j >= fixed))
            .collect();
        let mut options = first_options(w.fixed, &tolerance);
        let can_pause = can_pause(path, fixed);
        let windowing = self.windowing(Polyline::of_plan_path(path).s_mm);
        let gap_s = self.gap_s();
        let mut state = vec![State::default(); n_j];
        let (mut passes, mut rendered, mut held_back) = (0, 0u64, 0);
        // The last pass's plan and measurement; whether the next pass renders everything.
        let mut prev: Option<(Plan, Vec<f64>)> = None;
        let mut need_full = true;
        loop {
            let plan = self.plan_pass(path, &state, &mut options, fixed);
            let timeline = Timeline::new(&plan, gap_s);
            // The whole command on the first pass, to confirm a converged search (the
            // samples of junctions a window did not reach fall at other phases of the grid
            // once earlier speeds moved) and on the last; between, only the windows around
            // the junctions the last pass's changes can reach.
            let full = need_full || passes + 1 >= MAX_PASSES || self.rendering == Rendering::Whole;
            let (trajectory, measured, n) =
                self.measure_pass(&windowing, prev.take(), &plan, &timeline, full);
            rendered += n as u64;
            passes += 1;
            let violating: Vec<usize> = (0..n_j)
                .filter(|&j| tolerance[j].is_some_and(|d| measured[j] > d))
                .collect();
            let changed = passes < MAX_PASSES && {
                let lower = self.lower_set(&violating, &timeline, fixed, &mut held_back);
                let update = Update {
                    violating: &violating,
                    lower: &lower,
                    can_pause: &can_pause,
                    fixed,
                };
                update.apply(&plan, &mut state, self.period_s)
            };
            let Some(trajectory) = trajectory.filter(|_| !changed) else {
                // A converged windowed pass is confirmed on the whole command next.
                need_full = !changed;
                prev = Some((plan, measured));
                continue;
            };
            let not_held = violating
                .iter()
                .map(|&j| {
                    let warning = not_held(&plan, j, tolerance[j], measured[j], passes, &can_pause);
                    (j, warning)
                })
                .collect();
            let (measured, response) = self.figures(&plan, &trajectory);
            return Settled {
                plan,
                trajectory,
                measured,
                response,
                caps: options.extra_caps.take().unwrap(),
                extra_pause_s: state.iter().map(|s| s.pause.unwrap_or(0.0)).collect(),
                passes,
                rendered,
                not_held,
                held_back,
            };
        }
    }

    /// The figures of a settled window: the command's deviation and, with plants, their
    /// response's, each of the samples as the report measures the rows ([`measure_in`];
    /// the search held the chords', [`super::measure_chords`], never below).
    fn figures(&self, plan: &Plan, trajectory: &Trajectory) -> (Vec<f64>, Option<Vec<f64>>) {
        let hw = self.half_window_mm;
        let response = self
            .plants
            .as_ref()
            .map(|p| measure_in(plan, &p.respond(trajectory), self.shaping, hw));
        (measure_in(plan, trajectory, self.shaping, hw), response)
    }

    /// What a windowed re-measure of a path whose junctions lie at path lengths `s_mm`
    /// needs: this search's shaping, margins and plants.
    pub(crate) fn windowing(&self, s_mm: Vec<f64>) -> Windowing<'_> {
        Windowing {
            shaping: self.shaping,
            filter: self.filter,
            period_s: self.period_s,
            margin_s: self.margin_s,
            half_window_mm: self.half_window_mm,
            s_mm,
            plants: self.plants.as_ref(),
            lead_s: self.lead_s(),
        }
    }

    /// The time between runs on a [`Timeline`]: wider than any margin.
    fn gap_s(&self) -> f64 {
        self.margin_s + self.lead_s() + self.group_window_s + 1.0
    }

    /// How far back in time a junction's measurement reaches into the programmed motion:
    /// the margin, and with plants their memory, s.
    pub(crate) fn lead_s(&self) -> f64 {
        self.margin_s + self.plants.as_ref().map_or(0.0, Plants::memory_s)
    }

    /// The programmed motion's clock of a plan.
    pub(crate) fn timeline(&self, plan: &Plan) -> Timeline {
        Timeline::new(plan, self.gap_s())
    }

    /// One pass's plan: the path with the search's pauses, at its caps.
    fn plan_pass(
        &self,
        path: &Path,
        state: &[State],
        options: &mut PlanOptions,
        fixed: usize,
    ) -> Plan {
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
        for (c, st) in caps.iter_mut().zip(state).skip(fixed) {
            *c = st.trial.unwrap_or(f64::INFINITY);
        }
        self.planner.plan_with(p, options)
    }

    /// One pass's measurement: the whole command, or only the windows the changes since
    /// `prev` reach; the render (when whole), the measurement and the samples rendered.
    fn measure_pass(
        &self,
        windowing: &Windowing,
        prev: Option<(Plan, Vec<f64>)>,
        plan: &Plan,
        timeline: &Timeline,
        full: bool,
    ) -> (Option<Trajectory>, Vec<f64>, usize) {
        match prev {
            Some((before, mut measured)) if !full => {
                let n = windowing.remeasure(&before, plan, timeline, &mut measured);
                (None, measured, n)
            }
            _ => {
                let traj = render(plan, self.shaping, self.filter, self.period_s);
                let measured = measure_held(
                    plan,
                    &traj,
                    self.shaping,
                    self.half_window_mm,
                    self.plants.as_ref(),
                );
                let n = traj.rows.len();
                (Some(traj), measured, n)
            }
        }
    }

    /// Every junction whose cap must fall: the violators and their neighbours within one
    /// shaper window (a fixed neighbour is counted in `held_back` instead).
    fn lower_set(
        &self,
        violating: &[usize],
        timeline: &Timeline,
        fixed: usize,
        held_back: &mut usize,
    ) -> Vec<bool> {
        let times = &timeline.junction_s;
        let n = times.len() - 1;
        let mut lower = vec![false; n + 1];
        for &j in violating {
            lower[j] = true;
            let mut k = j;
            while k > 0 && times[j] - times[k - 1] <= self.group_window_s {
                k -= 1;
                if k < fixed {
                    *held_back += 1;
                    break;
                }
                lower[k] = true;
            }
            let mut k = j;
            while k < n && times[k + 1] - times[j] <= self.group_window_s {
                k += 1;
                lower[k] = true;
            }
        }
        lower
    }
}

/// The first pass's options: the fixed junctions capped at their speeds, the others
/// free; the Eq. 17 regulation only at the open junctions without a tolerance.
fn first_options(fixed: &[f64], tolerance: &[Option<f64>]) -> PlanOptions {
    let n_j = tolerance.len();
    PlanOptions {
        extra_caps: Some(
            (0..n_j)
                .map(|j| fixed.get(j).copied().unwrap_or(f64::INFINITY))
                .collect(),
        ),
        regulated: Some(
            (0..n_j)
                .map(|j| j >= fixed.len() && tolerance[j].is_none())
                .collect(),
        ),
    }
}

/// Where a pause can be held: only inside a run, not at the window's start or end, nor at
/// a dwell or M0/M1 (those already hold still, and compensation does not cross them),
/// nor at a fixed junction.
fn can_pause(path: &Path, fixed: usize) -> Vec<bool> {
    let n_j = path.junctions.len();
    (0..n_j)
        .map(|j| j > 0 && j >= fixed && j + 1 < n_j && !path.junctions[j].run_break)
        .collect()
}

/// One pass's verdicts, applied to the bisection states.
struct Update<'a> {
    violating: &'a [usize],
    lower: &'a [bool],
    can_pause: &'a [bool],
    fixed: usize,
}

impl Update<'_> {
    /// Lowers, raises or pauses every open junction; returns whether any state changed.
    fn apply(&self, plan: &Plan, state: &mut [State], period: f64) -> bool {
        let mut is_violating = vec![false; state.len()];
        for &j in self.violating {
            is_violating[j] = true;
        }
        let mut changed = false;
        for (j, st) in state.iter_mut().enumerate().skip(self.fixed) {
            let v = plan.speeds[j];
            changed |= if is_violating[j] && v <= 0.0 {
                st.at_rest(self.can_pause[j], period)
            } else if self.lower[j] {
                st.lower(v)
            } else if is_violating[j] {
                false
            } else {
                st.held(period)
            };
        }
        changed
    }
}

/// The warning of a junction the search could not bring into the band.
fn not_held(
    plan: &Plan,
    j: usize,
    tolerance: Option<f64>,
    measured: f64,
    passes: usize,
    can_pause: &[bool],
) -> PlanWarning {
    let why = if passes >= MAX_PASSES {
        format!(" after {MAX_PASSES} passes")
    } else if can_pause[j] {
        // The pause the plan holds here (safety pause and the search's), the junction's
        // and the report's `pause_s`.
        let pause_s = plan.path.junctions[j].pause_s;
        format!(
            " even at rest with a pause of {pause_s:.4} s (the longest the search tries \
             within its {MAX_PAUSE_S} s limit)"
        )
    } else {
        // program start or end, dwell, M0/M1: no corner speed to lower
        " at a rest point, where no corner speed or pause can help (per-axis shapers bend \
         accelerating lines, and `--compensation paper` overshoots rest points, both in \
         proportion to the acceleration)"
            .to_string()
    };
    PlanWarning {
        line: plan.path.junctions[j].line,
        message: format!(
            "corner tolerance {} mm not held: the written command is {measured:.4} mm from \
             the programmed path here{why}",
            tolerance.unwrap_or_default(),
        ),
    }
}
