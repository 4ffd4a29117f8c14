//! The trapezoidal feed profile (section 4.3): per block, accelerate at A from the entry
//! speed, cruise, decelerate at A to the exit speed; the unshaped position p(t) is exact
//! at any t.
//!
//! The timeline is cut into *runs*: stretches of motion between rests that compensation
//! must not cross (G4 dwells, M0/M1, program end). Each run has its own local clock with
//! t = 0 at the start of its first block; safety pauses inside a run are held at rest on
//! that clock.

use crate::plan::{Block, Plan};

pub use crate::plan::phases::{Phases, MIN_PHASE_S};

/// One stretch of motion between rests, on its own clock.
#[derive(Debug, Clone)]
pub struct Run {
    /// Blocks `first_block .. end_block` of the plan.
    pub first_block: usize,
    pub end_block: usize,
    /// Local start time of each block of the run.
    pub block_start_s: Vec<f64>,
    pub phases: Vec<Phases>,
    /// Local time at which the last block ends.
    pub end_s: f64,
    pub start_mm: [f64; 3],
    pub end_mm: [f64; 3],
}

/// Position on a run's programmed path at any local time; keeps a cursor so that
/// monotonic queries cost O(1) each.
#[derive(Debug, Clone, Copy, Default)]
pub struct Cursor {
    block: usize,
}

impl Run {
    /// Coordinate `axis` of p(t) at local time `t`, exact: the run's start point before
    /// t = 0, its end point after `end_s`, and held still during pauses.
    pub fn coordinate(&self, blocks: &[Block], axis: usize, t: f64, cursor: &mut Cursor) -> f64 {
        if t <= 0.0 {
            return self.start_mm[axis];
        }
        if t >= self.end_s {
            return self.end_mm[axis];
        }
        let starts = &self.block_start_s;
        let mut b = cursor.block.min(starts.len() - 1);
        while b + 1 < starts.len() && t >= starts[b + 1] {
            b += 1;
        }
        while b > 0 && t < starts[b] {
            b -= 1;
        }
        cursor.block = b;
        let block = &blocks[self.first_block + b];
        let ph = &self.phases[b];
        let tau = t - starts[b];
        if tau >= ph.duration() {
            return block.end_mm[axis];
        }
        let s = ph.distance_at(tau);
        if s >= block.length_mm {
            return block.end_mm[axis];
        }
        block.start_mm[axis] + (block.end_mm[axis] - block.start_mm[axis]) * (s / block.length_mm)
    }

    /// Path speed of p(t) at local time `t`.
    pub fn speed(&self, t: f64) -> f64 {
        if t <= 0.0 || t >= self.end_s {
            return 0.0;
        }
        let b = self
            .block_start_s
            .partition_point(|&s| s <= t)
            .saturating_sub(1);
        let tau = t - self.block_start_s[b];
        if tau >= self.phases[b].duration() {
            0.0
        } else {
            self.phases[b].speed_at(tau)
        }
    }
}

/// Cuts the plan into runs and lays every block on its run's clock.
pub fn runs(plan: &Plan) -> Vec<Run> {
    let blocks = &plan.path.blocks;
    let junctions = &plan.path.junctions;
    let mut out = Vec::new();
    let mut first = 0;
    while first < blocks.len() {
        let mut starts = Vec::new();
        let mut phases = Vec::new();
        let mut t = 0.0;
        let mut b = first;
        loop {
            let ph = blocks[b].phases(plan.speeds[b], plan.speeds[b + 1]);
            starts.push(t);
            phases.push(ph);
            t += ph.duration();
            b += 1;
            if b == blocks.len() || junctions[b].run_break {
                break;
            }
            t += junctions[b].pause_s;
        }
        out.push(Run {
            first_block: first,
            end_block: b,
            block_start_s: starts,
            phases,
            end_s: t,
            start_mm: blocks[first].start_mm,
            end_mm: blocks[b - 1].end_mm,
        });
        first = b;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Closed forms: a full trapezoid's duration and distance.
    #[test]
    fn trapezoid_closed_form() {
        let ph = Phases::new(100.0, 0.0, 0.0, 100.0, 300.0);
        // accelerate 1/3 s over 16.67 mm each way, cruise 66.67 mm at 100 mm/s.
        assert_relative_eq!(ph.t_acc, 1.0 / 3.0, max_relative = 1e-15);
        assert_relative_eq!(
            ph.t_cruise,
            (100.0 - 2.0 * 100.0 * 100.0 / 600.0) / 100.0,
            max_relative = 1e-14
        );
        assert_relative_eq!(ph.distance_at(ph.duration()), 100.0);
        assert_relative_eq!(
            ph.distance_at(ph.t_acc),
            100.0 * 100.0 / 600.0,
            max_relative = 1e-14
        );
    }

    #[test]
    fn triangle_peak_closed_form() {
        let ph = Phases::new(1.0, 10.0, 20.0, 100.0, 300.0);
        let vp = ((2.0 * 300.0 * 1.0 + 100.0 + 400.0) / 2.0_f64).sqrt();
        assert_relative_eq!(ph.v_peak, vp, max_relative = 1e-15);
        assert!(ph.t_cruise < 1e-12);
        assert_relative_eq!(ph.distance_at(ph.duration()), 1.0, max_relative = 1e-12);
        // Continuity of distance and speed across phase boundaries.
        let e = 1e-9;
        assert_relative_eq!(
            ph.distance_at(ph.t_acc - e),
            ph.distance_at(ph.t_acc + e),
            epsilon = 1e-6
        );
        assert_relative_eq!(ph.speed_at(0.0), 10.0);
        assert_relative_eq!(ph.speed_at(ph.duration()), 20.0, epsilon = 1e-9);
    }

    /// Speed derived numerically from distance matches the speed law, and never exceeds
    /// v_max; acceleration never exceeds A.
    #[test]
    fn distance_is_the_integral_of_speed() {
        for &(l, vi, vo) in &[
            (5.0, 0.0, 30.0),
            (50.0, 40.0, 0.0),
            (0.3, 12.0, 11.0),
            (80.0, 100.0, 100.0),
        ] {
            let ph = Phases::new(l, vi, vo, 100.0, 300.0);
            let n = 2000;
            let dt = ph.duration() / n as f64;
            for i in 1..n {
                let t = i as f64 * dt;
                let v_num = (ph.distance_at(t + 1e-7) - ph.distance_at(t - 1e-7)) / 2e-7;
                assert_relative_eq!(v_num, ph.speed_at(t), epsilon = 1e-4, max_relative = 1e-5);
                assert!(ph.speed_at(t) <= 100.0 + 1e-12);
                let a = (ph.speed_at(t + 1e-6) - ph.speed_at(t - 1e-6)) / 2e-6;
                assert!(a.abs() <= 300.0 * (1.0 + 1e-6));
            }
        }
    }
}
