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

    /// The nearest point among every segment (O(segments); for tests and checks).
    pub fn nearest_global(&self, p: [f64; 3]) -> Nearest {
        self.nearest_in(p, 0, self.segments() - 1)
    }

    fn nearest_in(&self, p: [f64; 3], lo: usize, hi: usize) -> Nearest {
        let mut best = Nearest {
            distance_mm: f64::INFINITY,
            segment: lo,
            u: 0.0,
        };
        for b in lo..=hi {
            let (d, u) = point_segment_distance(p, self.points[b], self.points[b + 1]);
            if d < best.distance_mm {
                best = Nearest {
                    distance_mm: d,
                    segment: b,
                    u,
                };
            }
        }
        best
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
    /// `s_ref_mm`. `s_ref_mm` must not decrease from one call to the next.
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
        self.line.nearest_in(p, self.lo, self.hi)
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
