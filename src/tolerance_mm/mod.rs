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
//! [`FIRST_PAUSE_SAMPLES`] samples until it holds, then bisected to one sample. The first
//! and the last pass render the whole window, the passes between only the neighbourhoods
//! the last pass's changes reach (`search::Windowing`); passes are capped at
//! [`MAX_PASSES`], after which the junctions still out of the band are warned about, with
//! their G-code line.
//!
//! The search runs on a sliding window of blocks ([`streamed`]): a junction's written
//! command depends only on the blocks within the shaper span and the compensation's
//! overlap around it, and its speed only on the caps within a braking distance, so once a
//! junction lies far enough behind the window's open end it is final and handed to the
//! one streaming renderer, and the window moves on: memory does not grow with the
//! program. [`oracle`] is the whole-program search (one window holding everything), kept
//! as the reference the streamed one is tested against.
//!
//! The distance is the nearest point among the segments within a path-length window
//! around the sample's programmed position p(t − τ) (the local search of
//! [`crate::geom::NearSearch`]): a minimum over fewer segments than the whole path,
//! so an upper bound of the true distance — holding it holds the band.

pub mod oracle;
mod search;
pub mod streamed;

use crate::compensate::Butterworth;
use crate::geom::{point_segment_distance, Clock, NearSearch, Polyline};
use crate::machine::{Machine, ToleranceOn};
use crate::plan::{Path, Plan, PlanOptions, Planner};
use crate::profile::runs;
use crate::response::Plants;
use crate::shape::AxisShaping;
use crate::trajectory::Trajectory;
use nalgebra::Vector3;
use search::Search;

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

/// The deviation the search holds near every junction ([`measure`] with the points
/// where the chords between samples cross the corners' bisectors, `measure_chords`):
/// never below [`measure`], and independent of where the sampling grid falls.
pub fn measure_held_by_search(plan: &Plan, traj: &Trajectory, shaping: &AxisShaping) -> Vec<f64> {
    measure_chords(plan, traj, shaping, half_window_mm(&plan.path, shaping))
}

/// Half-width of the path-length window searched for the nearest segment, mm: the
/// command lags p(t − τ) by at most about a shaper's span (and the compensation filter's
/// smoothing): two spans at the fastest feed, and at least 1 mm.
pub(crate) fn half_window_mm(path: &Path, shaping: &AxisShaping) -> f64 {
    half_window_for(fastest_feed(path), shaping)
}

/// [`half_window_mm`] of a program whose fastest feed is `fastest_mm_s`.
fn half_window_for(fastest_mm_s: f64, shaping: &AxisShaping) -> f64 {
    1.0 + 2.0 * fastest_mm_s * shaping.settle_s()
}

/// [`measure`] with the nearest-segment search over ±`half_window` mm of path: the
/// samples' deviation, as the report measures the rows (src/report.rs).
pub(crate) fn measure_in(
    plan: &Plan,
    traj: &Trajectory,
    shaping: &AxisShaping,
    half_window: f64,
) -> Vec<f64> {
    measure_rows(plan, traj, shaping, half_window, false)
}

/// The deviation the search holds: [`measure_in`] and, between two successive samples,
/// the points where their chord crosses a corner's bisector planes. The distance to the
/// polyline has a kink there (the nearest segment changes), so the samples alone miss
/// up to half a sample's travel times the kink's slope, and that by an amount set by
/// where the sampling grid happens to fall (about 2 µm at 17 mm/s and 1 ms), i.e. by the
/// timing of all the motion before: the search's verdicts would hang on it. With the
/// crossings it is the chord polygon's deviation, which depends on the grid's phase only
/// by a chord's sagitta; never below the samples'.
pub(crate) fn measure_chords(
    plan: &Plan,
    traj: &Trajectory,
    shaping: &AxisShaping,
    half_window: f64,
) -> Vec<f64> {
    measure_rows(plan, traj, shaping, half_window, true)
}

/// [`measure_in`], with the chords' crossings when `chords` ([`measure_chords`]).
fn measure_rows(
    plan: &Plan,
    traj: &Trajectory,
    shaping: &AxisShaping,
    half_window: f64,
    chords: bool,
) -> Vec<f64> {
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
    let mut m = Measurer {
        line: &line,
        search: NearSearch::new(&line, half_window),
        b: 0,
        out: &mut out,
        bisectors: if chords {
            bisector_normals(&line)
        } else {
            Vec::new()
        },
        pending: Vec::new(),
    };
    let mut prev: Option<([f64; 3], f64)> = None;
    for (i, p) in traj.rows.iter().enumerate() {
        let (_, s_ref) = clock.at(traj.first_index + i as i64);
        if let (Some((q, s_q)), true) = (prev, chords) {
            m.crossings(q, s_q, *p, s_ref);
        }
        m.point(*p, s_ref);
        prev = Some((*p, s_ref));
    }
    m.finish();
    out
}

/// The running measurement of [`measure_rows`]: the largest distance attributed to every
/// junction so far.
struct Measurer<'l, 'o> {
    line: &'l Polyline,
    search: NearSearch<'l>,
    /// The segment at the last programmed position.
    b: usize,
    out: &'o mut [f64],
    /// Per vertex, the normals of its two bisector planes ([`bisector_normals`]; empty
    /// without the chords' crossings).
    bisectors: Vec<[Option<Vector3<f64>>; 2]>,
    /// Points whose wider search may matter ([`Measurer::finish`]).
    pending: Vec<Pending>,
}

/// A point above the floor whose near distance exceeded its junction's maximum so far.
struct Pending {
    j: usize,
    d0: f64,
    p: [f64; 3],
    s_ref: f64,
}

/// Per vertex V between unit directions a and c, the normals a − c and a + c of the two
/// planes of points equidistant from both lines (None where a normal vanishes, at a
/// straight or reversing vertex, or a direction is undefined); the path's ends have none.
fn bisector_normals(line: &Polyline) -> Vec<[Option<Vector3<f64>>; 2]> {
    let pts = &line.points;
    let unit = |from: [f64; 3], to: [f64; 3]| {
        let d = Vector3::from(to) - Vector3::from(from);
        let n = d.norm();
        (n > 0.0).then(|| d / n)
    };
    let normal = |n: Vector3<f64>| (n.norm() >= 1e-9).then_some(n);
    (0..pts.len())
        .map(|v| {
            if v == 0 || v + 1 == pts.len() {
                return [None, None];
            }
            match (unit(pts[v - 1], pts[v]), unit(pts[v], pts[v + 1])) {
                (Some(a), Some(c)) => [normal(a - c), normal(a + c)],
                _ => [None, None],
            }
        })
        .collect()
}

impl Measurer<'_, '_> {
    /// A point of the command whose programmed position is at path length `s_ref`
    /// (never decreasing from one call to the next).
    fn point(&mut self, p: [f64; 3], s_ref: f64) {
        let s = &self.line.s_mm;
        let n_seg = self.line.segments();
        while self.b + 1 < n_seg && s[self.b + 1] <= s_ref {
            self.b += 1;
        }
        let b = self.b;
        let j = if s_ref - s[b] <= s[b + 1] - s_ref {
            b
        } else {
            b + 1
        };
        let pts = &self.line.points;
        let mut d0 = f64::INFINITY;
        for k in b.saturating_sub(1)..=(b + 1).min(n_seg - 1) {
            d0 = d0.min(point_segment_distance(p, pts[k], pts[k + 1]).0);
        }
        // The wider search can only lower the distance: it matters only when it could
        // raise the junction's maximum, so it waits ([`Measurer::finish`]).
        if d0 <= FLOOR_MM {
            if d0 > self.out[j] {
                self.out[j] = d0;
            }
        } else if d0 > self.out[j] {
            self.pending.push(Pending { j, d0, p, s_ref });
        }
    }

    /// The junctions' maxima: each is the largest over its points of the near distance
    /// d₀, or of min(d₀, the wider search's) above [`FLOOR_MM`]. That maximum does not
    /// depend on the order of the points, so the wider search runs on a junction's points
    /// from the largest d₀ down, and stops where d₀ is no longer above the maximum found:
    /// usually after one or two, not at every point that rises toward the corner.
    fn finish(mut self) {
        let mut pending = std::mem::take(&mut self.pending);
        pending.sort_by(|a, b| a.j.cmp(&b.j).then(b.d0.total_cmp(&a.d0)));
        for c in pending {
            if c.d0 <= self.out[c.j] {
                continue;
            }
            let d = self.search.nearest_at(c.p, c.s_ref).distance_mm.min(c.d0);
            if d > self.out[c.j] {
                self.out[c.j] = d;
            }
        }
    }

    /// The points where the chord from `q` (at `s_q`) to `p` (at `s_p`) crosses a
    /// bisector plane of the corners around the segment at `s_p`: through the vertex V
    /// between unit directions a and c, the points x equidistant from both lines satisfy
    /// ((x − V)·(a − c)) ((x − V)·(a + c)) = 0, each factor linear along the chord.
    fn crossings(&mut self, q: [f64; 3], s_q: f64, p: [f64; 3], s_p: f64) {
        let s = &self.line.s_mm;
        let n_seg = self.line.segments();
        let mut b = self.b;
        while b + 1 < n_seg && s[b + 1] <= s_p {
            b += 1;
        }
        let pts = &self.line.points;
        let (vq, vp) = (Vector3::from(q), Vector3::from(p));
        // At most two vertices with two planes each.
        let mut hits = [f64::INFINITY; 4];
        let mut n_hits = 0;
        let vertices = b.max(1)..=(b + 1).min(n_seg - 1);
        for (&point, normals) in pts[vertices.clone()].iter().zip(&self.bisectors[vertices]) {
            let vertex = Vector3::from(point);
            for n in normals.iter().flatten() {
                let (g0, g1) = ((vq - vertex).dot(n), (vp - vertex).dot(n));
                if g0 * g1 < 0.0 {
                    hits[n_hits] = g0 / (g0 - g1);
                    n_hits += 1;
                }
            }
        }
        let hits = &mut hits[..n_hits];
        hits.sort_by(f64::total_cmp);
        for &u in hits.iter() {
            let x = vq + (vp - vq) * u;
            self.point([x.x, x.y, x.z], s_q + (s_p - s_q) * u);
        }
    }
}

/// The deviation the search holds near every junction: the written command's and, with
/// `plants` (`tolerance_on: machine`), the larger of it and the predicted response's
/// (src/response.rs), both measured the same way ([`measure_chords`]).
pub(crate) fn measure_held(
    plan: &Plan,
    traj: &Trajectory,
    shaping: &AxisShaping,
    half_window: f64,
    plants: Option<&Plants>,
) -> Vec<f64> {
    let mut out = measure_chords(plan, traj, shaping, half_window);
    if let Some(p) = plants {
        let response = measure_chords(plan, &p.respond(traj), shaping, half_window);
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
    /// Measured deviation near every junction, mm ([`measure`]).
    pub measured_mm: Vec<f64>,
    /// With `tolerance_on: machine`, the same of the axis models' predicted response to the
    /// written command, mm (src/response.rs), held within the tolerance too.
    pub response_mm: Option<Vec<f64>>,
    /// Passes run (plan + render + measure), over all windows.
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

/// How the search renders the command on its passes after the first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rendering {
    /// Only the windows of blocks around the junctions whose measurement the last pass's
    /// changes can reach, the whole command again once the search has converged.
    Windowed,
    /// The whole command on every pass (the search before windows: the oracle's).
    Whole,
}

impl<'a> Search<'a> {
    /// The search's settings for a program whose fastest programmed feed is
    /// `fastest_feed_mm_s` (it sets the nearest-segment window and the compensation's
    /// overlap, as in [`measure`]).
    pub(crate) fn new(
        planner: &'a Planner,
        shaping: &'a AxisShaping,
        filter: Option<&'a Butterworth>,
        fastest_feed_mm_s: f64,
        rendering: Rendering,
    ) -> Self {
        let period = planner.machine.sample_period_s;
        let overlap = crate::stream::assemble::overlap(filter, shaping, fastest_feed_mm_s);
        let machine = &planner.machine;
        let plants = Plants::for_machine(machine, shaping)
            .filter(|_| machine.tolerance_on == ToleranceOn::Machine);
        Search {
            plants,
            planner,
            shaping,
            filter,
            period_s: period,
            margin_s: shaping.settle_s() + shaping.tau_s + (overlap + 4) as f64 * period,
            half_window_mm: half_window_for(fastest_feed_mm_s, shaping),
            group_window_s: shaping.settle_s(),
            rendering,
        }
    }
}

/// The fastest programmed feed of a path, mm/s.
pub fn fastest_feed(path: &Path) -> f64 {
    path.blocks.iter().map(|b| b.feed_mm_s).fold(0.0, f64::max)
}

/// Plans a path whose junctions carry a tolerance in mm (the others follow the Eq. 17
/// regulation), rendering and measuring the written command until every such junction
/// holds its tolerance at the largest speed that does: the streaming search
/// ([`streamed::Driver`]) fed the path held in memory, its output collected.
pub fn plan(planner: &Planner, path: Path, machine: &Machine, shaping: &AxisShaping) -> Outcome {
    streamed::plan_in_memory(planner, path, machine, shaping, streamed::ROUND_BLOCKS)
}

#[cfg(test)]
mod tests {
    use super::search::Timeline;
    use super::*;
    use crate::parse::{parse, ParseOptions};
    use crate::plan::build_path;
    use crate::trajectory::render;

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

    /// The paper's machine with a 0.05 mm tolerance, and its Eq. 17 plan of [`zigzag`]
    /// with 400 segments.
    fn zigzag_plan() -> (Machine, AxisShaping, Plan) {
        let mut machine = Machine::paper();
        machine.tolerance_mm = Some(0.05);
        let program = parse(zigzag(400).as_bytes(), "z.nc", &ParseOptions::default()).unwrap();
        let shaping = AxisShaping::for_machine(&machine);
        let path = build_path(
            &program.commands,
            [0.0; 3],
            &machine,
            shaping.safety_pause_s(),
        );
        let plan = Planner::new(&machine, &shaping).plan(path);
        (machine, shaping, plan)
    }

    /// The search's settings for `plan`'s program (its windowing, as the search's own).
    pub(super) fn windowed_search<'a>(
        planner: &'a Planner,
        shaping: &'a AxisShaping,
        filter: Option<&'a Butterworth>,
        plan: &Plan,
    ) -> Search<'a> {
        let fastest = fastest_feed(&plan.path);
        Search::new(planner, shaping, filter, fastest, Rendering::Windowed)
    }

    /// The measurement does not depend on where the sampling grid falls: the blocks
    /// around junctions 150–160 of the zigzag rendered alone with their samples shifted
    /// by a fraction of a period (a pause in front) measure those junctions as the whole
    /// command does, within 0.2 µm (the chord's sagitta; the deviations are tens of µm).
    /// The samples alone miss the distance's kink at each corner's bisector by up to
    /// half a sample's travel times its slope, a µm or more here: the search's verdicts
    /// then depend on the timing of everything before a junction, and the whole-program
    /// and the streamed searches settled a junction of LHchips4 5.6 % apart.
    #[test]
    fn the_measure_does_not_depend_on_the_sampling_phase() {
        let (machine, shaping, plan) = zigzag_plan();
        let planner = Planner::new(&machine, &shaping);
        let filter = Butterworth::for_machine(&machine, &shaping);
        let period = machine.sample_period_s;
        let hw = half_window_mm(&plan.path, &shaping);
        let traj = render(&plan, &shaping, filter.as_ref(), period);
        let whole = measure_chords(&plan, &traj, &shaping, hw);
        let search = windowed_search(&planner, &shaping, filter.as_ref(), &plan);
        let w = search.windowing(Polyline::of_plan(&plan).s_mm);
        let tl = Timeline::new(&plan, 1e3);
        let (ja, jb) = (150, 160);
        let (first, last) = w.blocks_for(&tl, ja, jb);
        let start = runs(&plan)[0].block_start_s[first];
        let mut worst = 0.0f64;
        for fraction in [0.25, 0.5, 0.75] {
            let (sub, shift) =
                super::search::window_plan(&plan, start + fraction * period, first, last, period);
            let m = measure_chords(
                &sub,
                &render(&sub, &shaping, filter.as_ref(), period),
                &shaping,
                hw,
            );
            for j in ja..=jb {
                assert!(whole[j] > 0.01, "junction {j} deviates {}", whole[j]);
                worst = worst.max((m[j + shift - first] - whole[j]).abs());
            }
        }
        eprintln!("largest change of a junction's measure with the grid's phase: {worst:.3e} mm");
        assert!(worst < 2e-4, "{worst}");
    }

    /// A window's own render measures the junctions it was made for as the whole
    /// command does (to 1e-9 mm): the margin covers the shapers and the compensation's
    /// decay, and the window's samples fall on the whole command's grid.
    #[test]
    fn a_window_measures_as_the_whole_command() {
        let (machine, shaping, plan) = zigzag_plan();
        let planner = Planner::new(&machine, &shaping);
        let filter = Butterworth::for_machine(&machine, &shaping);
        let period = machine.sample_period_s;
        let hw = half_window_mm(&plan.path, &shaping);
        let whole = measure_chords(
            &plan,
            &render(&plan, &shaping, filter.as_ref(), period),
            &shaping,
            hw,
        );
        let search = windowed_search(&planner, &shaping, filter.as_ref(), &plan);
        let w = search.windowing(Polyline::of_plan(&plan).s_mm);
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
    use super::search::Timeline;
    use super::tests::windowed_search;
    use super::*;
    use crate::machine::ShaperKind;
    use crate::parse::{parse, ParseOptions};
    use crate::plan::build_path;
    use crate::trajectory::render;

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
        let text = include_str!("../../data/paths/random.nc");
        let program = parse(text.as_bytes(), "random.nc", &ParseOptions::default()).unwrap();
        let shaping = AxisShaping::for_machine(&machine);
        let path = build_path(
            &program.commands,
            [0.0; 3],
            &machine,
            shaping.safety_pause_s(),
        );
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
        let command = measure_chords(&plan, &traj, &shaping, hw);
        let tl = Timeline::new(&plan, 1e3);
        let search = windowed_search(&planner, &shaping, filter.as_ref(), &plan);
        let mut worst = [0.0f64; 2];
        for (k, worst) in worst.iter_mut().enumerate() {
            let mut w = search.windowing(Polyline::of_plan(&plan).s_mm);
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
