//! The written command: every run shaped (and compensated), laid end to end on one sample
//! grid with the rests between them.
//!
//! Global sample n is at t = n·T; t = 0 is the start of the programmed motion, so the
//! first run's lead-in has negative indices. Between two runs the command holds the rest
//! point for the dwell (G4: its full time once the motion before has settled; M0/M1: no
//! time, but the command is exactly at rest there).

use crate::compensate::{compensate_run, Butterworth};
use crate::plan::{Plan, StopReason};
use crate::profile::{runs, Run};
use crate::shape::{sample_run, AxisShaping};
use serde::Serialize;

/// One run as laid on the global grid.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// Global index of the run's local t = 0 (start of its programmed motion).
    pub offset: i64,
    /// Global index of the run's first and last rows (exact rest points).
    pub first: i64,
    pub last: i64,
    /// Lead-in before the programmed motion and tail after it, s.
    pub lead_in_s: f64,
    pub tail_s: f64,
    /// Programmed motion time of the run, s.
    pub motion_s: f64,
}

/// A stop or pause of the plan, located on the grid.
#[derive(Debug, Clone, Serialize)]
pub struct StopInfo {
    pub junction: usize,
    pub line: usize,
    pub reason: StopReason,
    /// Global sample index at which the programmed motion arrives.
    pub sample: i64,
    /// At a rest between runs (G4, M0/M1, program end): the global sample index from which
    /// the written command is at rest there (after the shaper's settle and the
    /// compensation's tail) — where a controller may really pause.
    pub rest_sample: Option<i64>,
    /// Safety pause held there, s.
    pub pause_s: f64,
    /// Dwell time (G4), s.
    pub dwell_s: f64,
}

/// The sampled command.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Global index of `rows[0]`.
    pub first_index: i64,
    pub rows: Vec<[f64; 3]>,
    pub period_s: f64,
    pub runs: Vec<RunInfo>,
    pub stops: Vec<StopInfo>,
}

fn hold_samples(seconds: f64, period_s: f64) -> i64 {
    if seconds <= 0.0 {
        0
    } else {
        (seconds / period_s - 1e-9).ceil().max(1.0) as i64
    }
}

/// Renders a plan with the given shaping, compensated through `filter` if given.
pub fn render(
    plan: &Plan,
    shaping: &AxisShaping,
    filter: Option<&Butterworth>,
    period_s: f64,
) -> Trajectory {
    let junctions = &plan.path.junctions;
    let all_runs = runs(plan);
    let mut rows: Vec<[f64; 3]> = Vec::new();
    let mut infos = Vec::new();
    let mut stops = Vec::new();
    let lead_hold = hold_samples(junctions[0].dwell_s, period_s);
    let mut first_index = 0i64;
    let mut prev_last: Option<i64> = None; // global index of the previous run's last row
    for run in &all_runs {
        let (first, local_rows) = render_run(run, plan, shaping, filter, period_s);
        let offset = match prev_last {
            None => {
                first_index = first - lead_hold;
                rows.extend(std::iter::repeat_n(run.start_mm, lead_hold as usize));
                rows.extend_from_slice(&local_rows);
                0
            }
            Some(prev) => {
                // The run's first row is the rest point the previous run ended on: it
                // stands `h` samples later, or is that same row when nothing is held.
                let h = hold_samples(junctions[run.first_block].dwell_s, period_s);
                if h == 0 {
                    rows.extend_from_slice(&local_rows[1..]);
                } else {
                    rows.extend(std::iter::repeat_n(run.start_mm, h as usize - 1));
                    rows.extend_from_slice(&local_rows);
                }
                prev + h - first
            }
        };
        let last_local = first + local_rows.len() as i64 - 1;
        infos.push(RunInfo {
            offset,
            first: offset + first,
            last: offset + last_local,
            lead_in_s: -(first as f64) * period_s,
            tail_s: last_local as f64 * period_s - run.end_s,
            motion_s: run.end_s,
        });
        // Stops inside and at the end of the run.
        let mut t = 0.0;
        for (i, b) in (run.first_block..run.end_block).enumerate() {
            t = run.block_start_s[i] + run.phases[i].duration();
            let j = b + 1;
            if let Some(reason) = junctions[j].stop {
                stops.push(StopInfo {
                    junction: j,
                    line: junctions[j].line,
                    reason,
                    sample: offset + (t / period_s).round() as i64,
                    rest_sample: (j == run.end_block).then_some(offset + last_local),
                    pause_s: junctions[j].pause_s,
                    dwell_s: junctions[j].dwell_s,
                });
            }
        }
        debug_assert!((t - run.end_s).abs() < 1e-9);
        prev_last = Some(offset + last_local);
    }
    // A dwell after the last move holds the end point.
    if let Some(last) = all_runs.last() {
        let h = hold_samples(junctions[last.end_block].dwell_s, period_s);
        let end = *rows.last().unwrap();
        for _ in 0..h {
            rows.push(end);
        }
    }
    Trajectory {
        first_index,
        rows,
        period_s,
        runs: infos,
        stops,
    }
}

/// One run's rows on its local grid: (first local index, rows).
fn render_run(
    run: &Run,
    plan: &Plan,
    shaping: &AxisShaping,
    filter: Option<&Butterworth>,
    period_s: f64,
) -> (i64, Vec<[f64; 3]>) {
    let blocks = &plan.path.blocks;
    let shaped = sample_run(run, blocks, shaping, period_s);
    match filter {
        Some(f) if shaping.is_shaped() => {
            let c = compensate_run(run, blocks, shaping, f, &shaped, period_s);
            (c.first, c.rows)
        }
        _ => (0, shaped.rows),
    }
}

/// Figures of the written command beside the machine's limits.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct CommandStats {
    /// Largest path speed between consecutive samples, mm/s.
    pub max_path_speed_mm_s: f64,
    /// Largest speed of each axis, mm/s.
    pub max_axis_speed_mm_s: [f64; 3],
    /// Largest change of an axis's velocity from one sample interval to the next, mm/s.
    pub max_axis_velocity_step_mm_s: [f64; 3],
}

impl Trajectory {
    /// Time of global sample n.
    pub fn time(&self, n: i64) -> f64 {
        n as f64 * self.period_s
    }

    /// Time of the last row minus the first: the written command's duration.
    pub fn written_s(&self) -> f64 {
        (self.rows.len().saturating_sub(1)) as f64 * self.period_s
    }

    /// Speeds and velocity steps of the command.
    pub fn stats(&self) -> CommandStats {
        let mut s = CommandStats::default();
        let mut prev_v: Option<[f64; 3]> = None;
        for w in self.rows.windows(2) {
            let v: [f64; 3] = std::array::from_fn(|a| (w[1][a] - w[0][a]) / self.period_s);
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            s.max_path_speed_mm_s = s.max_path_speed_mm_s.max(speed);
            for a in 0..3 {
                s.max_axis_speed_mm_s[a] = s.max_axis_speed_mm_s[a].max(v[a].abs());
                if let Some(p) = prev_v {
                    s.max_axis_velocity_step_mm_s[a] =
                        s.max_axis_velocity_step_mm_s[a].max((v[a] - p[a]).abs());
                }
            }
            prev_v = Some(v);
        }
        s
    }
}
