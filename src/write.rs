//! Output: the samples as CSV, and the JSON report. Exporters are pure: they write to any
//! `Write`; only the binary touches the file system.
//!
//! Numbers are written in fixed decimals: v·10^p rounded half away from zero, then
//! printed as an integer with the point put back (no exponent, no "-0").

use crate::plan::{Plan, PlanWarning, StopReason};
use crate::trajectory::{CommandStats, RunInfo, StopInfo, Trajectory};
use serde::Serialize;
use std::io::{self, Write};

/// Appends `v` with `decimals` digits after the point.
pub fn push_fixed(buf: &mut Vec<u8>, v: f64, decimals: usize) {
    const POW10: [u64; 10] = [
        1,
        10,
        100,
        1000,
        10_000,
        100_000,
        1_000_000,
        10_000_000,
        100_000_000,
        1_000_000_000,
    ];
    let scale = POW10[decimals.min(9)];
    let scaled = (v * scale as f64).round();
    if scaled.is_nan() || scaled.abs() >= 9.0e15 {
        // Too large for the integer path (or not finite): let the formatter do it.
        let _ = write!(buf, "{:.*}", decimals, v);
        return;
    }
    let mag = scaled.abs() as u64;
    if scaled < 0.0 && mag != 0 {
        buf.push(b'-');
    }
    let (int, frac) = (mag / scale, mag % scale);
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    let mut x = int;
    loop {
        i -= 1;
        tmp[i] = b'0' + (x % 10) as u8;
        x /= 10;
        if x == 0 {
            break;
        }
    }
    buf.extend_from_slice(&tmp[i..]);
    if decimals > 0 {
        buf.push(b'.');
        let mut digits = [b'0'; 9];
        let mut f = frac;
        for d in (0..decimals.min(9)).rev() {
            digits[d] = b'0' + (f % 10) as u8;
            f /= 10;
        }
        buf.extend_from_slice(&digits[..decimals.min(9)]);
    }
}

/// Decimals needed to print the sample times of period `period_s` exactly (at most 9).
pub fn time_decimals(period_s: f64, precision: usize) -> usize {
    let mut d = 0;
    while d < 9 {
        let scaled = period_s * 10f64.powi(d as i32);
        if (scaled - scaled.round()).abs() < 1e-9 * scaled.max(1.0) {
            break;
        }
        d += 1;
    }
    d.max(precision)
}

/// Writes `t,x,y[,z]` rows: one a sample, t = n·T.
pub fn write_csv<W: Write>(
    mut out: W,
    traj: &Trajectory,
    with_z: bool,
    precision: usize,
) -> io::Result<()> {
    let precision = precision.min(9);
    let td = time_decimals(traj.period_s, precision);
    out.write_all(if with_z { b"t,x,y,z\n" } else { b"t,x,y\n" })?;
    let cols = if with_z { 3 } else { 2 };
    let mut buf = Vec::with_capacity(1 << 16);
    for (i, row) in traj.rows.iter().enumerate() {
        push_fixed(&mut buf, traj.time(traj.first_index + i as i64), td);
        for v in &row[..cols] {
            buf.push(b',');
            push_fixed(&mut buf, *v, precision);
        }
        buf.push(b'\n');
        if buf.len() > (1 << 16) - 256 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)?;
    out.flush()
}

/// One junction in the report.
#[derive(Debug, Clone, Serialize)]
pub struct JunctionReport {
    pub index: usize,
    /// G-code line of the corner point.
    pub line: usize,
    pub q_deg: f64,
    pub eta: f64,
    pub k: f64,
    pub v1_mm_s: f64,
    pub v2_mm_s: f64,
    pub v3_mm_s: f64,
    pub cap_mm_s: f64,
    pub speed_mm_s: f64,
    pub delta_mm2: f64,
    pub delta_axis_mm: [f64; 3],
    /// √δ̂, mm: the Eq. 17 index on a length scale, beside the measured deviation (it is
    /// an index of how much the corner is cut, not a distance).
    pub sqrt_delta_mm: f64,
    /// Largest distance of the written command from the programmed path near this
    /// junction (samples nearest to it along the path), mm: measured, not estimated.
    pub measured_deviation_mm: Option<f64>,
    /// Corner tolerance in mm in force here (None: Eq. 17 mode).
    pub tolerance_mm: Option<f64>,
    /// Time held at rest here inside a run (safety pause, or the pause that holds the
    /// corner tolerance), s.
    pub pause_s: f64,
    pub stop: Option<StopReason>,
}

/// Totals of a run of the planner.
#[derive(Debug, Clone, Serialize)]
pub struct Totals {
    pub start_mm: [f64; 3],
    pub end_mm: [f64; 3],
    pub blocks: usize,
    pub junctions: usize,
    /// Programmed motion: t = 0 to the end of the last block, s.
    pub cycle_time_programmed_s: f64,
    /// Written command: first to last sample, lead-in and tail included, s.
    pub cycle_time_written_s: f64,
    pub samples: usize,
    pub first_sample_t_s: f64,
    pub last_sample_t_s: f64,
    pub max_delta_mm2: f64,
    pub min_junction_speed_mm_s: f64,
    pub mean_junction_speed_mm_s: f64,
    pub max_junction_speed_mm_s: f64,
    /// Lead-in of the first run and tail of the last, s.
    pub lead_in_s: f64,
    pub tail_s: f64,
    pub command: CommandStats,
    pub limits: Limits,
    pub regulation_passes: usize,
    /// Smallest corner tolerance in mm in force (None: Eq. 17 mode everywhere).
    pub tolerance_mm: Option<f64>,
    /// Passes of the mm-tolerance search (plan + render + measure; 0 in Eq. 17 mode).
    pub tolerance_passes: usize,
    /// Largest measured deviation of the written command from the programmed path near
    /// any junction, mm.
    pub max_measured_deviation_mm: Option<f64>,
    pub warnings: usize,
}

/// The machine limits the command is compared against.
#[derive(Debug, Clone, Serialize)]
pub struct Limits {
    pub max_feed_mm_s: f64,
    pub accel_mm_s2: f64,
    pub tolerance_mm2: f64,
}

/// The JSON report of `--report`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub file: String,
    pub machine: String,
    pub shaper: String,
    pub compensation: bool,
    pub period_s: f64,
    /// Shaper mean delay τ common to all axes, s.
    pub tau_s: f64,
    pub totals: Totals,
    pub junctions: Vec<JunctionReport>,
    pub stops: Vec<StopInfo>,
    pub runs: Vec<RunInfo>,
    pub warnings: Vec<PlanWarning>,
}

/// Junction figures of interest in a summary: only the junctions that are not stops.
pub fn moving_junction_speeds(plan: &Plan) -> Vec<f64> {
    (1..plan.junctions.len().saturating_sub(1))
        .filter(|&j| plan.path.junctions[j].stop.is_none())
        .map(|j| plan.speeds[j])
        .collect()
}

impl Report {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        file: &str,
        machine_name: &str,
        shaper: &str,
        compensation: bool,
        tau_s: f64,
        plan: &Plan,
        traj: &Trajectory,
        warnings: Vec<PlanWarning>,
    ) -> Self {
        let blocks = &plan.path.blocks;
        let junctions: Vec<JunctionReport> = plan
            .junctions
            .iter()
            .enumerate()
            .map(|(j, p)| JunctionReport {
                index: j,
                line: plan.path.junctions[j].line,
                q_deg: p.q_rad.to_degrees(),
                eta: p.eta,
                k: p.k,
                v1_mm_s: p.v1,
                v2_mm_s: p.v2,
                v3_mm_s: p.v3,
                cap_mm_s: p.cap,
                speed_mm_s: p.speed,
                delta_mm2: p.delta_mm2,
                delta_axis_mm: p.delta_axis_mm,
                sqrt_delta_mm: p.delta_mm2.sqrt(),
                measured_deviation_mm: None,
                tolerance_mm: plan.path.junctions[j].tolerance_mm,
                pause_s: plan.path.junctions[j].pause_s,
                stop: plan.path.junctions[j].stop,
            })
            .collect();
        let speeds = moving_junction_speeds(plan);
        let (min_v, max_v, mean_v) = if speeds.is_empty() {
            (0.0, 0.0, 0.0)
        } else {
            (
                speeds.iter().copied().fold(f64::INFINITY, f64::min),
                speeds.iter().copied().fold(0.0, f64::max),
                speeds.iter().sum::<f64>() / speeds.len() as f64,
            )
        };
        let last_run = traj.runs.last();
        let programmed = last_run.map_or(0.0, |r| traj.time(r.offset) + r.motion_s);
        let totals = Totals {
            start_mm: plan.path.start_mm,
            end_mm: blocks.last().map_or(plan.path.start_mm, |b| b.end_mm),
            blocks: blocks.len(),
            junctions: plan.junctions.len(),
            cycle_time_programmed_s: programmed,
            cycle_time_written_s: traj.written_s(),
            samples: traj.rows.len(),
            first_sample_t_s: traj.time(traj.first_index),
            last_sample_t_s: traj.time(traj.first_index + traj.rows.len() as i64 - 1),
            max_delta_mm2: plan
                .junctions
                .iter()
                .map(|j| j.delta_mm2)
                .fold(0.0, f64::max),
            min_junction_speed_mm_s: min_v,
            mean_junction_speed_mm_s: mean_v,
            max_junction_speed_mm_s: max_v,
            lead_in_s: traj.runs.first().map_or(0.0, |r| r.lead_in_s),
            tail_s: last_run.map_or(0.0, |r| r.tail_s),
            command: traj.stats(),
            limits: Limits {
                max_feed_mm_s: blocks.iter().map(|b| b.feed_mm_s).fold(0.0, f64::max),
                accel_mm_s2: plan.accel_mm_s2,
                tolerance_mm2: plan.tolerance_mm2,
            },
            regulation_passes: plan.passes,
            tolerance_mm: plan
                .path
                .junctions
                .iter()
                .filter_map(|j| j.tolerance_mm)
                .reduce(f64::min),
            tolerance_passes: 0,
            max_measured_deviation_mm: None,
            warnings: warnings.len(),
        };
        Report {
            file: file.to_string(),
            machine: machine_name.to_string(),
            shaper: shaper.to_string(),
            compensation,
            period_s: traj.period_s,
            tau_s,
            totals,
            junctions,
            stops: traj.stops.clone(),
            runs: traj.runs.clone(),
            warnings,
        }
    }
}

impl Report {
    /// Adds the measured deviation near every junction (one value a junction) and the
    /// passes of the mm-tolerance search.
    pub fn with_measured(mut self, measured_mm: &[f64], plan: &Plan, passes: usize) -> Self {
        debug_assert_eq!(measured_mm.len(), plan.junctions.len());
        for (j, m) in self.junctions.iter_mut().zip(measured_mm) {
            j.measured_deviation_mm = Some(*m);
        }
        self.totals.max_measured_deviation_mm = measured_mm.iter().copied().reduce(f64::max);
        self.totals.tolerance_passes = passes;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed(v: f64, d: usize) -> String {
        let mut b = Vec::new();
        push_fixed(&mut b, v, d);
        String::from_utf8(b).unwrap()
    }

    /// Against std's formatter, which rounds the exact binary value half to even; the
    /// values are chosen away from ties.
    #[test]
    fn fixed_matches_std_formatting() {
        let values = [
            0.0,
            1.0,
            -1.0,
            0.123456789,
            -12.3456784,
            1e-7,
            -4e-7,
            99999.9999996,
            123456.5,
            1e6,
            -1e6,
            0.5e-6,
        ];
        for v in values {
            for d in [0, 1, 3, 6, 9] {
                let want = format!("{:.*}", d, v);
                let want = if want
                    .trim_start_matches('-')
                    .chars()
                    .all(|c| c == '0' || c == '.')
                {
                    want.trim_start_matches('-').to_string()
                } else {
                    want
                };
                if (v * 10f64.powi(d as i32)).fract().abs() == 0.5 {
                    continue;
                }
                assert_eq!(fixed(v, d), want, "{v} at {d}");
            }
        }
    }

    #[test]
    fn no_negative_zero_and_huge_values() {
        assert_eq!(fixed(-1e-12, 6), "0.000000");
        assert_eq!(fixed(-0.0, 3), "0.000");
        assert_eq!(fixed(1e300, 2), format!("{:.2}", 1e300));
    }

    #[test]
    fn time_decimals_cover_the_period() {
        assert_eq!(time_decimals(0.001, 0), 3);
        assert_eq!(time_decimals(0.001, 6), 6);
        assert_eq!(time_decimals(0.00025, 2), 5);
        assert_eq!(time_decimals(0.5, 0), 1);
    }
}
