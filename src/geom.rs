//! Geometry of the programmed path: the polyline through the junctions, the distance of a
//! point to a segment, the nearest-segment search along the path, and the clock that gives
//! a sample's programmed position p(t − delay) and path length. Used by the measured
//! corner deviation ([`crate::tolerance_mm`]) and by [`crate::simulate`].

use crate::plan::{Path, Plan};
use crate::profile::{Cursor, Run};
use crate::trajectory::Trajectory;
use nalgebra::Vector3;

/// Distance from point `p` to the segment `a`–`b`, and the parameter u ∈ [0, 1] of the
/// nearest point a + u·(b − a).
pub fn point_segment_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> (f64, f64) {
    let (p, a, b) = (Vector3::from(p), Vector3::from(a), Vector3::from(b));
    let ab = b - a;
    let ap = p - a;
    let len2 = ab.norm_squared();
    let u = if len2 > 0.0 {
        (ap.dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((ap - u * ab).norm(), u)
}

/// The programmed polyline: vertex j is junction j (the start point, then every block's
/// end point); segment b is block b.
#[derive(Debug, Clone)]
pub struct Polyline {
    pub points: Vec<[f64; 3]>,
    /// Path length at each vertex, mm.
    pub s_mm: Vec<f64>,
}

/// The nearest point of the polyline to a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    pub distance_mm: f64,
    pub segment: usize,
    /// Parameter along the segment, 0 at its start vertex, 1 at its end.
    pub u: f64,
    /// Path length at the nearest point, mm.
    pub s_mm: f64,
}

/// Distances this close are a tie between segments, mm: a path that retraces itself
/// (a segment over an earlier one) puts a sample at the same distance from both, up to
/// rounding (1e-15 mm), and rounding must not decide which corner the sample is near.
pub const TIE_MM: f64 = 1e-9;

/// The nearest of the segments offered, a tie ([`TIE_MM`]) going to the point closer along
/// the path to the sample's programmed path length `s_ref` (the passage being made now,
/// not a retrace of it); with `s_ref` NaN, to the first offered.
#[derive(Debug, Clone, Copy)]
pub struct Closest {
    best: Nearest,
    s_ref: f64,
}

impl Closest {
    pub fn new(s_ref_mm: f64, first_segment: usize) -> Self {
        Closest {
            best: Nearest {
                distance_mm: f64::INFINITY,
                segment: first_segment,
                u: 0.0,
                s_mm: f64::NAN,
            },
            s_ref: s_ref_mm,
        }
    }

    /// Offers segment `segment` from `a` to `b`, starting at path length `s_start_mm`.
    pub fn offer(
        &mut self,
        p: [f64; 3],
        segment: usize,
        a: [f64; 3],
        b: [f64; 3],
        s_start_mm: f64,
    ) {
        let (d, u) = point_segment_distance(p, a, b);
        let best = &self.best;
        let nearer = d < best.distance_mm - TIE_MM;
        let tie = !nearer && d <= best.distance_mm + TIE_MM;
        if !nearer && !tie {
            return;
        }
        let s = s_start_mm + u * (Vector3::from(b) - Vector3::from(a)).norm();
        if nearer || (s - self.s_ref).abs() < (best.s_mm - self.s_ref).abs() {
            self.best = Nearest {
                distance_mm: d,
                segment,
                u,
                s_mm: s,
            };
        }
    }

    pub fn nearest(&self) -> Nearest {
        self.best
    }
}

impl Nearest {
    /// The junction (vertex) the nearest point is closer to along the path.
    pub fn junction(&self) -> usize {
        if self.u >= 0.5 {
            self.segment + 1
        } else {
            self.segment
        }
    }
}

impl Polyline {
    pub fn new(points: Vec<[f64; 3]>) -> Self {
        assert!(points.len() >= 2, "a polyline needs two points");
        let mut s = vec![0.0];
        for w in points.windows(2) {
            let d = (Vector3::from(w[1]) - Vector3::from(w[0])).norm();
            s.push(s.last().unwrap() + d);
        }
        Polyline { points, s_mm: s }
    }

    /// The plan's programmed path.
    pub fn of_plan(plan: &Plan) -> Self {
        Polyline::of_plan_path(&plan.path)
    }

    /// A path's programmed polyline.
    pub fn of_plan_path(path: &Path) -> Self {
        let mut points = vec![path.start_mm];
        points.extend(path.blocks.iter().map(|b| b.end_mm));
        Polyline::new(points)
    }

    pub fn segments(&self) -> usize {
        self.points.len() - 1
    }

    /// The nearest point among every segment (O(segments); for tests and checks); a tie
    /// ([`TIE_MM`]) goes to the first segment.
    pub fn nearest_global(&self, p: [f64; 3]) -> Nearest {
        self.nearest_in(p, 0, self.segments() - 1, f64::NAN)
    }

    fn nearest_in(&self, p: [f64; 3], lo: usize, hi: usize, s_ref_mm: f64) -> Nearest {
        let mut closest = Closest::new(s_ref_mm, lo);
        for b in lo..=hi {
            closest.offer(p, b, self.points[b], self.points[b + 1], self.s_mm[b]);
        }
        closest.nearest()
    }
}

/// Nearest-segment search along a polyline for samples whose programmed path length never
/// decreases: a sliding window of segments, so a whole command costs O(samples).
#[derive(Debug, Clone)]
pub struct NearSearch<'a> {
    line: &'a Polyline,
    half_window_mm: f64,
    lo: usize,
    hi: usize,
}

impl<'a> NearSearch<'a> {
    pub fn new(line: &'a Polyline, half_window_mm: f64) -> Self {
        NearSearch {
            line,
            half_window_mm,
            lo: 0,
            hi: 0,
        }
    }

    /// The nearest point to `p` among the segments within ±half window of path length
    /// `s_ref_mm` (a tie going to the point closer along the path to `s_ref_mm`, see
    /// [`Closest`]). `s_ref_mm` must not decrease from one call to the next.
    pub fn nearest(&mut self, p: [f64; 3], s_ref_mm: f64) -> Nearest {
        let s = &self.line.s_mm;
        let n = self.line.segments();
        let (from, to) = (
            s_ref_mm - self.half_window_mm,
            s_ref_mm + self.half_window_mm,
        );
        while self.lo + 1 < n && s[self.lo + 1] < from {
            self.lo += 1;
        }
        self.hi = self.hi.max(self.lo);
        while self.hi + 1 < n && s[self.hi + 1] <= to {
            self.hi += 1;
        }
        self.line.nearest_in(p, self.lo, self.hi, s_ref_mm)
    }

    /// [`NearSearch::nearest`] for a point in any order: the same window of segments,
    /// found by bisection instead of by sliding (the segments whose start lies before
    /// `s_ref − half window`, but the last of them, are left out; those whose end lies
    /// past `s_ref + half window` too).
    pub fn nearest_at(&self, p: [f64; 3], s_ref_mm: f64) -> Nearest {
        let s = &self.line.s_mm;
        let n = self.line.segments();
        let (from, to) = (
            s_ref_mm - self.half_window_mm,
            s_ref_mm + self.half_window_mm,
        );
        let inner = &s[1..n];
        let lo = inner.partition_point(|&x| x < from);
        let hi = inner.partition_point(|&x| x <= to).max(lo);
        self.line.nearest_in(p, lo, hi, s_ref_mm)
    }
}

/// Programmed position and path length at the samples of one variant's clock.
pub(crate) struct Clock<'a> {
    plan: &'a Plan,
    runs: &'a [Run],
    line: &'a Polyline,
    traj: &'a Trajectory,
    delay_s: f64,
    run: usize,
    cursor: Cursor,
    block: usize,
}

impl<'a> Clock<'a> {
    pub(crate) fn new(
        plan: &'a Plan,
        runs: &'a [Run],
        line: &'a Polyline,
        traj: &'a Trajectory,
        delay_s: f64,
    ) -> Self {
        Clock {
            plan,
            runs,
            line,
            traj,
            delay_s,
            run: 0,
            cursor: Cursor::default(),
            block: 0,
        }
    }

    /// (p(t − delay), path length there) at global sample n; n must not decrease.
    pub(crate) fn at(&mut self, n: i64) -> ([f64; 3], f64) {
        let infos = &self.traj.runs;
        while self.run + 1 < infos.len() && n >= infos[self.run + 1].first {
            self.run += 1;
            self.cursor = Cursor::default();
            self.block = 0;
        }
        let run = &self.runs[self.run];
        let t = (n - infos[self.run].offset) as f64 * self.traj.period_s - self.delay_s;
        let blocks = &self.plan.path.blocks;
        let cursor = &mut self.cursor;
        let p = std::array::from_fn(|a| run.coordinate(blocks, a, t, cursor));
        let starts = &run.block_start_s;
        while self.block + 1 < starts.len() && t >= starts[self.block + 1] {
            self.block += 1;
        }
        let b = run.first_block + self.block;
        let s = if t <= 0.0 {
            self.line.s_mm[run.first_block]
        } else {
            self.line.s_mm[b] + run.phases[self.block].distance_at(t - starts[self.block])
        };
        (p, s)
    }
}
