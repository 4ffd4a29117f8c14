//! Simulation before cutting (issue 4): one plan written three ways on the same junction
//! speeds — unshaped, shaped, shaped + compensated — so that only the shaper differs, each
//! driven through the model of every shaped axis ([`crate::sim::AxisModel`], the exact
//! first-order-hold discretization of the unity-gain second-order plant), and the figures
//! of the paper's Fig. 4–5 (spectra), 7–11 (paths), 9 and 14–17 (feed, δ̂) and 18–21
//! (distortion) computed from them.
//!
//! **The common grid.** All three commands are laid on one sample grid, from the earliest
//! first row of any variant (the compensated lead-in) to the latest last row plus
//! [`EXTRA_S`]; before its first row a command holds its first row, after its last row its
//! last. Every model starts at rest at the start point. So every variant has the same
//! window, the same number of samples and the same spectrum bins.
//!
//! **Spectrum.** [`crate::sim::spectrum`] of the model's acceleration over the whole common
//! grid: periodic Hann window, zero-padded to a power of two, amplitude-corrected (a
//! sinusoid of amplitude a reads a, in mm/s²). Peaks are the largest bin in
//! [0.95, 1.05]·f0 (the resonance) and in [0.8, 1.2]·f0 (the band); reductions are
//! 20·log10(peak / unshaped peak).
//!
//! **Residual vibration.** The free-vibration amplitude √(e² + ((ė + σe)/ωd)²) of the model
//! against its command (e = y − u, ė = ẏ − u̇, σ = ζω0), measured two ways:
//! - *at settle*: for every variant at one common instant, the end of the programmed motion
//!   plus the shapers' settle ([`AxisShaping::settle_s`]), one sample after it (so the
//!   interval ending there is the shaped command's last move). None gains from ringing out
//!   longer; the unshaped command is at rest there, the shaped one just came to rest, the
//!   compensated one still creeps through its tail (its tracking error counts);
//! - *at rest*: each variant at its own last row, once its command is at rest for good: the
//!   residual a user sees after each command ends.
//!
//! **Contour deviation.** The distance of each sample point (XYZ; with Z still, that is
//! the XY distance) to the programmed polyline (the start point and every block's end
//! point, G0 moves included). The nearest segment is searched only within ±[`SEARCH_MM`]
//! of path length around the sample's programmed position p(t − delay) (delay τ for the
//! shaped variants, 0 for the unshaped one), so the cost is O(samples) and a path that
//! passes near itself elsewhere does not hide a deviation. Max and 99th percentile are
//! over the rows of each variant's written command, and the model output on the same
//! samples.
//!
//! **Measured corner deviation** at junction j: the largest distance among samples whose
//! nearest polyline point lies on the half of a block that touches corner j (closer to j
//! along the path than to any other junction) and whose time is within
//! [`corner_window_s`] of the programmed passage of j (delayed like the variant). It sits
//! beside the Eq. 17 index δ̂ (mm²) and √δ̂ (mm).
//!
//! **Distortion** d(t) = p(t − τ) − p_out(t) per shaped axis, p the programmed profile
//! ([`Run::coordinate`]), for p_out the shaped and the compensated command; RMS and max
//! over the samples from the earliest first row to the latest last row of the three.

mod meter;
pub mod quantile;
mod stream;

pub use meter::{TooLong, MAX_SIM_SAMPLES};
pub use stream::{
    simulate_plan, simulate_plan_with, simulate_stream, simulate_stream_with, Error, Limits,
    Simulated, EXACT_MAX_SAMPLES, WELCH_LEN,
};

use crate::compensate::Butterworth;
use crate::geom::Clock;
pub use crate::geom::{point_segment_distance, NearSearch, Nearest, Polyline};
use crate::machine::Machine;
use crate::pipeline::render_plan;
use crate::plan::Plan;
use crate::profile::{runs, Run};
use crate::shape::AxisShaping;
use crate::sim::{db, spectrum, AxisModel, Response, Spectrum};
use crate::trajectory::{render, Trajectory};
use serde::Serialize;
use std::io::{self, Write};

/// How long the models run on past the latest last row of any command, s.
pub const EXTRA_S: f64 = 1.5;
/// Half-width of the path-length window searched for the nearest segment, mm.
pub const SEARCH_MM: f64 = 10.0;
/// The resonance band around f0 (relative).
pub const RESONANCE_BAND: (f64, f64) = (0.95, 1.05);
/// The wider band around f0 (relative).
pub const WIDE_BAND: (f64, f64) = (0.8, 1.2);
/// Junctions turning at least this much are listed in the table (all are in the JSON).
pub const TABLE_MIN_TURN_DEG: f64 = 10.0;

/// The three commands, in this order everywhere.
pub const VARIANT_NAMES: [&str; 3] = ["unshaped", "shaped", "compensated"];
/// Index of the unshaped, shaped and compensated variant.
pub const UNSHAPED: usize = 0;
pub const SHAPED: usize = 1;
pub const COMPENSATED: usize = 2;

const AXIS_NAMES: [&str; 3] = ["x", "y", "z"];

/// Half-width of the time window around a corner's programmed passage within which samples
/// count for its measured deviation: three times the shapers' settle, at least 50 ms.
pub fn corner_window_s(shaping: &AxisShaping) -> f64 {
    (3.0 * shaping.settle_s()).max(0.05)
}

/// The model of one shaped axis under the three commands.
#[derive(Debug, Clone)]
pub struct AxisSim {
    /// 0 = X, 1 = Y, 2 = Z.
    pub axis: usize,
    pub f0_hz: f64,
    pub zeta: f64,
    /// Model response to each variant, on the common grid.
    pub responses: [Response; 3],
    /// Spectrum of each response's acceleration.
    pub spectra: [Spectrum; 3],
    /// d(t) = p(t − τ) − p_out(t) for p_out = shaped (0) and compensated (1), mm, on the
    /// common grid.
    pub distortion: [Vec<f64>; 2],
}

/// Everything simulated, for the report and the plots.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub period_s: f64,
    /// Global sample index of the common grid's first sample.
    pub n_lo: i64,
    /// The three written commands as rendered.
    pub trajectories: [Trajectory; 3],
    /// Each command on the common grid (held before its first and after its last row).
    pub commands: [Vec<[f64; 3]>; 3],
    /// Model output on the common grid: modelled axes from the model, others the command.
    pub outputs: [Vec<[f64; 3]>; 3],
    /// The programmed path p(t) (no delay) on the common grid.
    pub programmed: Vec<[f64; 3]>,
    pub polyline: Polyline,
    pub axes: Vec<AxisSim>,
    /// Distance to the polyline of each command and model output, on the common grid.
    pub contour_command_mm: [Vec<f64>; 3],
    pub contour_model_mm: [Vec<f64>; 3],
    pub tau_s: f64,
    pub report: SimReport,
}

impl Simulation {
    /// Time of common-grid sample i.
    pub fn time(&self, i: usize) -> f64 {
        (self.n_lo + i as i64) as f64 * self.period_s
    }

    pub fn len(&self) -> usize {
        self.programmed.len()
    }

    pub fn is_empty(&self) -> bool {
        self.programmed.is_empty()
    }
}

/// Peaks and residuals of one variant on one axis.
#[derive(Debug, Clone, Serialize)]
pub struct AxisVariantReport {
    pub variant: &'static str,
    /// Largest bin of the acceleration spectrum in [0.95, 1.05]·f0, mm/s².
    pub resonance_peak_mm_s2: f64,
    /// Largest bin in [0.8, 1.2]·f0, mm/s².
    pub band_peak_mm_s2: f64,
    /// 20·log10 against the unshaped variant, dB.
    pub resonance_reduction_db: f64,
    pub band_reduction_db: f64,
    /// Free-vibration amplitude against the command at the common settle instant, mm.
    pub residual_at_settle_mm: f64,
    pub residual_at_settle_db: f64,
    /// Free-vibration amplitude once the variant's command is at rest (its last row), mm.
    pub residual_at_rest_mm: f64,
    pub residual_at_rest_db: f64,
    /// Time of that last row, s.
    pub at_rest_s: f64,
}

impl AxisVariantReport {
    /// Variant `v`'s figures (resonance peak, band peak, residual at settle, at rest),
    /// each also in dB against the unshaped variant's `base`.
    pub(crate) fn new(v: usize, figures: [f64; 4], base: [f64; 4], at_rest_s: f64) -> Self {
        let [rp, bp, rs, rr] = figures;
        AxisVariantReport {
            variant: VARIANT_NAMES[v],
            resonance_peak_mm_s2: rp,
            band_peak_mm_s2: bp,
            resonance_reduction_db: db(rp, base[0]),
            band_reduction_db: db(bp, base[1]),
            residual_at_settle_mm: rs,
            residual_at_settle_db: db(rs, base[2]),
            residual_at_rest_mm: rr,
            residual_at_rest_db: db(rr, base[3]),
            at_rest_s,
        }
    }
}

/// Distortion p(t − τ) − p_out(t) of one command on one axis.
#[derive(Debug, Clone, Serialize)]
pub struct DistortionReport {
    pub variant: &'static str,
    pub rms_mm: f64,
    pub max_mm: f64,
}

/// One shaped axis.
#[derive(Debug, Clone, Serialize)]
pub struct AxisReport {
    pub axis: &'static str,
    pub f0_hz: f64,
    pub zeta: f64,
    pub variants: Vec<AxisVariantReport>,
    /// Shaped, then compensated.
    pub distortion: Vec<DistortionReport>,
}

/// Max and 99th percentile of a distance, mm.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Spread {
    pub max_mm: f64,
    pub p99_mm: f64,
}

/// One command: contour deviation and cycle time.
#[derive(Debug, Clone, Serialize)]
pub struct VariantReport {
    pub variant: &'static str,
    pub contour_command: Spread,
    pub contour_model: Spread,
    /// Programmed motion, t = 0 to the end of the last block (the same for all), s.
    pub cycle_time_programmed_s: f64,
    /// Written command, first to last row (lead-in and tail included), s.
    pub cycle_time_written_s: f64,
    pub first_row_s: f64,
    pub last_row_s: f64,
    /// Largest path speed between consecutive rows, mm/s.
    pub max_path_speed_mm_s: f64,
}

/// Measured deviation at one corner, mm, per variant (unshaped, shaped, compensated).
#[derive(Debug, Clone, Serialize)]
pub struct Measured {
    pub unshaped_mm: f64,
    pub shaped_mm: f64,
    pub compensated_mm: f64,
}

/// One junction: the Eq. 17 estimate beside the measured deviation.
#[derive(Debug, Clone, Serialize)]
pub struct CornerReport {
    pub junction: usize,
    pub line: usize,
    pub turn_deg: f64,
    pub speed_mm_s: f64,
    /// δ̂ = Σₐ δ̂ₐ² (Eq. 17 with every event in the window), mm².
    pub delta_mm2: f64,
    /// √δ̂, mm.
    pub sqrt_delta_mm: f64,
    pub corner_mm: [f64; 3],
    pub measured_command: Measured,
    pub measured_model: Measured,
}

/// The figures of one simulation, as the table and `--json` show them.
#[derive(Debug, Clone, Serialize)]
pub struct SimReport {
    pub file: String,
    pub machine: String,
    pub shaper: String,
    pub tolerance_mm2: f64,
    pub sample_period_s: f64,
    pub tau_s: f64,
    pub settle_s: f64,
    /// Common grid: first and last sample time and count.
    pub grid_first_s: f64,
    pub grid_last_s: f64,
    pub grid_samples: usize,
    pub spectrum_bins: usize,
    pub spectrum_resolution_hz: f64,
    pub spectrum_method: &'static str,
    /// How the 99th percentiles of the contour deviation are computed.
    pub contour_p99_method: &'static str,
    /// The common instant of the residual at settle (end of motion + settle), s.
    pub residual_at_settle_s: f64,
    pub corner_window_s: f64,
    pub search_window_mm: f64,
    /// Whether the machine itself asks for compensation (simulate always shows it).
    pub compensation_enabled_in_machine: bool,
    pub compensation_cutoff_hz: Option<f64>,
    pub variants: Vec<VariantReport>,
    pub axes: Vec<AxisReport>,
    pub junctions: Vec<CornerReport>,
}

/// The three commands of one plan: unshaped (same junction speeds), shaped without
/// compensation, shaped and compensated (with the machine's filter, even when the machine
/// turns compensation off: simulate always shows what it does).
pub fn variants(plan: &Plan, machine: &Machine, shaping: &AxisShaping) -> [Trajectory; 3] {
    let period = machine.sample_period_s;
    let unshaped = render_plan(plan, machine, &AxisShaping::none());
    let shaped = render(plan, shaping, None, period);
    let mut on = machine.clone();
    on.compensation.enabled = true;
    let filter = Butterworth::for_machine(&on, shaping);
    let compensated = render(plan, shaping, filter.as_ref(), period);
    [unshaped, shaped, compensated]
}

fn last_index(t: &Trajectory) -> i64 {
    t.first_index + t.rows.len() as i64 - 1
}

fn spread(values: &[f64]) -> Spread {
    if values.is_empty() {
        return Spread {
            max_mm: 0.0,
            p99_mm: 0.0,
        };
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let k = ((0.99 * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    Spread {
        max_mm: v[v.len() - 1],
        p99_mm: v[k],
    }
}

/// Free-vibration amplitude of the model against the command u at common-grid sample i.
fn free_amplitude(resp: &Response, u: &[f64], i: usize, f0: f64, zeta: f64, t: f64) -> f64 {
    let i = i.min(u.len() - 2);
    let w0 = 2.0 * std::f64::consts::PI * f0;
    let sigma = zeta * w0;
    let wd = w0 * (1.0 - zeta * zeta).sqrt();
    let e = resp.position[i] - u[i];
    let v = resp.velocity[i] - (u[i + 1] - u[i]) / t;
    (e * e + ((v + sigma * e) / wd).powi(2)).sqrt()
}

/// The common grid of a simulation held in memory: samples `n_lo ..= n_hi`, the rows of
/// the variants ending at the latest `n_rows_hi`.
#[derive(Debug, Clone, Copy)]
struct Grid {
    period: f64,
    n_lo: i64,
    n_rows_hi: i64,
    n_hi: i64,
    len: usize,
}

impl Grid {
    fn of(trajectories: &[Trajectory; 3], period: f64) -> Self {
        let n_lo = trajectories.iter().map(|t| t.first_index).min().unwrap();
        let n_rows_hi = trajectories.iter().map(last_index).max().unwrap();
        let n_hi = n_rows_hi + (EXTRA_S / period).ceil() as i64;
        Grid {
            period,
            n_lo,
            n_rows_hi,
            n_hi,
            len: (n_hi - n_lo + 1) as usize,
        }
    }

    fn samples(&self) -> std::ops::RangeInclusive<i64> {
        self.n_lo..=self.n_hi
    }
}

/// What the in-memory simulation's steps share: the plan, its runs and polyline, the three
/// commands and the grid.
struct Held<'a> {
    plan: &'a Plan,
    shaping: &'a AxisShaping,
    all_runs: Vec<Run>,
    polyline: Polyline,
    trajectories: &'a [Trajectory; 3],
    grid: Grid,
}

/// Each command on the common grid, held at its first row before it and its last after.
fn held_commands(trajectories: &[Trajectory; 3], grid: Grid) -> [Vec<[f64; 3]>; 3] {
    std::array::from_fn(|v| {
        let t = &trajectories[v];
        grid.samples()
            .map(|n| {
                let k = (n - t.first_index).clamp(0, t.rows.len() as i64 - 1);
                t.rows[k as usize]
            })
            .collect()
    })
}

/// The models of the shaped axes under the three commands, and the model outputs (other
/// axes as commanded).
fn held_axes(
    h: &Held,
    machine: &Machine,
    commands: &[Vec<[f64; 3]>; 3],
) -> (Vec<AxisSim>, [Vec<[f64; 3]>; 3]) {
    let dynamics = machine.axes.as_array();
    let is_modelled = crate::response::modelled_axes(machine, h.shaping);
    let mut outputs = commands.clone();
    let mut axes = Vec::new();
    for a in (0..3).filter(|&a| is_modelled[a]) {
        let d = dynamics[a].unwrap();
        let model = AxisModel::new(d.f0_hz, d.zeta, h.grid.period);
        let responses: [Response; 3] = std::array::from_fn(|v| {
            let u: Vec<f64> = commands[v].iter().map(|r| r[a]).collect();
            model.simulate(&u, 0)
        });
        for v in 0..3 {
            for (row, y) in outputs[v].iter_mut().zip(&responses[v].position) {
                row[a] = *y;
            }
        }
        let spectra = std::array::from_fn(|v| spectrum(&responses[v].acceleration, h.grid.period));
        let distortion: [Vec<f64>; 2] = std::array::from_fn(|k| {
            let v = [SHAPED, COMPENSATED][k];
            let traj = &h.trajectories[v];
            let mut clock = Clock::new(h.plan, &h.all_runs, &h.polyline, traj, h.shaping.tau_s);
            h.grid
                .samples()
                .zip(&commands[v])
                .map(|(n, row)| clock.at(n).0[a] - row[a])
                .collect()
        });
        axes.push(AxisSim {
            axis: a,
            f0_hz: d.f0_hz,
            zeta: d.zeta,
            responses,
            spectra,
            distortion,
        });
    }
    (axes, outputs)
}

/// Contour distances of the commands and model outputs on the common grid, and each
/// junction's measured deviation `[command | model][variant]`.
struct Contours {
    command: [Vec<f64>; 3],
    model: [Vec<f64>; 3],
    measured: Vec<[[f64; 3]; 2]>,
}

fn held_contours(h: &Held, points: [&[Vec<[f64; 3]>; 3]; 2]) -> Contours {
    let n_junctions = h.plan.path.junctions.len();
    let window = corner_window_s(h.shaping);
    let delays = [0.0, h.shaping.tau_s, h.shaping.tau_s];
    let mut c = Contours {
        command: Default::default(),
        model: Default::default(),
        measured: vec![[[0.0f64; 3]; 2]; n_junctions],
    };
    for v in 0..3 {
        let traj = &h.trajectories[v];
        let times = passage_times(h.plan, &h.all_runs, traj, delays[v]);
        let mut clock = Clock::new(h.plan, &h.all_runs, &h.polyline, traj, delays[v]);
        let mut searches = [
            NearSearch::new(&h.polyline, SEARCH_MM),
            NearSearch::new(&h.polyline, SEARCH_MM),
        ];
        let mut dist: [Vec<f64>; 2] = [
            Vec::with_capacity(h.grid.len),
            Vec::with_capacity(h.grid.len),
        ];
        for (i, n) in h.grid.samples().enumerate() {
            let (_, s_ref) = clock.at(n);
            let t = n as f64 * h.grid.period;
            for k in 0..2 {
                let near = searches[k].nearest(points[k][v][i], s_ref);
                dist[k].push(near.distance_mm);
                let j = near.junction();
                if j > 0 && j + 1 < n_junctions {
                    let (arrive, leave) = times[j];
                    if t >= arrive - window && t <= leave + window {
                        let m = &mut c.measured[j][k][v];
                        *m = m.max(near.distance_mm);
                    }
                }
            }
        }
        let [dc, dm] = dist;
        c.command[v] = dc;
        c.model[v] = dm;
    }
    c
}

/// Peaks, residuals and distortion per modelled axis.
fn held_axis_reports(
    h: &Held,
    axes: &[AxisSim],
    commands: &[Vec<[f64; 3]>; 3],
    t_settle: f64,
) -> Vec<AxisReport> {
    let Grid {
        period,
        n_lo,
        n_rows_hi,
        len,
        ..
    } = h.grid;
    let i_settle = (((t_settle / period - 1e-9).ceil() as i64 + 1 - n_lo) as usize).min(len - 2);
    let report = |ax: &AxisSim| {
        let (f0, z) = (ax.f0_hz, ax.zeta);
        let res_peak =
            |v: usize| ax.spectra[v].band_peak(RESONANCE_BAND.0 * f0, RESONANCE_BAND.1 * f0);
        let band_peak = |v: usize| ax.spectra[v].band_peak(WIDE_BAND.0 * f0, WIDE_BAND.1 * f0);
        let u = |v: usize| -> Vec<f64> { commands[v].iter().map(|r| r[ax.axis]).collect() };
        let at_settle = |v: usize| free_amplitude(&ax.responses[v], &u(v), i_settle, f0, z, period);
        let rest_index = |v: usize| ((last_index(&h.trajectories[v]) - n_lo) as usize).min(len - 2);
        let at_rest =
            |v: usize| free_amplitude(&ax.responses[v], &u(v), rest_index(v), f0, z, period);
        let figures = |v: usize| [res_peak(v), band_peak(v), at_settle(v), at_rest(v)];
        let base = figures(0);
        let variants = (0..3)
            .map(|v| {
                let at_rest_s = (n_lo + rest_index(v) as i64) as f64 * period;
                AxisVariantReport::new(v, figures(v), base, at_rest_s)
            })
            .collect();
        let rows = ((n_rows_hi - n_lo + 1) as usize).min(len);
        let distortion = (0..2)
            .map(|k| {
                let d = &ax.distortion[k][..rows];
                let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
                DistortionReport {
                    variant: VARIANT_NAMES[[SHAPED, COMPENSATED][k]],
                    rms_mm: rms,
                    max_mm: d.iter().fold(0.0, |m, x| m.max(x.abs())),
                }
            })
            .collect();
        AxisReport {
            axis: AXIS_NAMES[ax.axis],
            f0_hz: f0,
            zeta: z,
            variants,
            distortion,
        }
    };
    axes.iter().map(report).collect()
}

/// Contour spreads, cycle times and speeds per variant.
fn held_variant_reports(h: &Held, c: &Contours) -> Vec<VariantReport> {
    (0..3)
        .map(|v| {
            let t = &h.trajectories[v];
            let (lo, hi) = (
                (t.first_index - h.grid.n_lo) as usize,
                (last_index(t) - h.grid.n_lo) as usize,
            );
            VariantReport {
                variant: VARIANT_NAMES[v],
                contour_command: spread(&c.command[v][lo..=hi]),
                contour_model: spread(&c.model[v][lo..=hi]),
                cycle_time_programmed_s: t_end_programmed(t),
                cycle_time_written_s: t.written_s(),
                first_row_s: t.time(t.first_index),
                last_row_s: t.time(last_index(t)),
                max_path_speed_mm_s: t.stats().max_path_speed_mm_s,
            }
        })
        .collect()
}

/// Every junction but the first and the last: the planner's figures and the measured ones.
fn held_corner_reports(h: &Held, measured: &[[[f64; 3]; 2]]) -> Vec<CornerReport> {
    let plan = h.plan;
    (1..measured.len().saturating_sub(1))
        .map(|j| {
            let jp = &plan.junctions[j];
            let m = |k: usize| Measured {
                unshaped_mm: measured[j][k][UNSHAPED],
                shaped_mm: measured[j][k][SHAPED],
                compensated_mm: measured[j][k][COMPENSATED],
            };
            CornerReport {
                junction: j,
                line: plan.path.junctions[j].line,
                turn_deg: jp.q_rad.to_degrees(),
                speed_mm_s: plan.speeds[j],
                delta_mm2: jp.delta_mm2,
                sqrt_delta_mm: jp.delta_mm2.sqrt(),
                corner_mm: h.polyline.points[j],
                measured_command: m(0),
                measured_model: m(1),
            }
        })
        .collect()
}

/// Simulates a plan: the three commands, the models of the shaped axes, and the report.
pub fn simulate(plan: &Plan, machine: &Machine, shaping: &AxisShaping, file: &str) -> Simulation {
    let period = machine.sample_period_s;
    let trajectories = variants(plan, machine, shaping);
    let grid = Grid::of(&trajectories, period);
    let commands = held_commands(&trajectories, grid);
    let h = Held {
        plan,
        shaping,
        all_runs: runs(plan),
        polyline: Polyline::of_plan(plan),
        trajectories: &trajectories,
        grid,
    };
    // The programmed path, undelayed (on the unshaped variant's clock; the plots use it).
    let programmed: Vec<[f64; 3]> = {
        let traj = &trajectories[UNSHAPED];
        let mut clock = Clock::new(plan, &h.all_runs, &h.polyline, traj, 0.0);
        grid.samples().map(|n| clock.at(n).0).collect()
    };
    let (axes, outputs) = held_axes(&h, machine, &commands);
    let contours = held_contours(&h, [&commands, &outputs]);
    let t_settle = t_end_programmed(&trajectories[SHAPED]) + shaping.settle_s();
    let report = SimReport {
        file: file.to_string(),
        machine: machine.name.clone(),
        shaper: crate::pipeline::shaper_name(machine).to_string(),
        tolerance_mm2: plan.tolerance_mm2,
        sample_period_s: period,
        tau_s: shaping.tau_s,
        settle_s: shaping.settle_s(),
        grid_first_s: grid.n_lo as f64 * period,
        grid_last_s: grid.n_hi as f64 * period,
        grid_samples: grid.len,
        spectrum_bins: axes.first().map_or(0, |a| a.spectra[0].freq_hz.len()),
        spectrum_resolution_hz: 1.0 / (grid.len.next_power_of_two() as f64 * period),
        spectrum_method: "model acceleration over the whole common grid; periodic Hann \
            window; zero-padded to a power of two; one-sided, amplitude-corrected (a sinusoid \
            of amplitude a reads a)",
        contour_p99_method: "exact (every distance held and sorted)",
        residual_at_settle_s: t_settle,
        corner_window_s: corner_window_s(shaping),
        search_window_mm: SEARCH_MM,
        compensation_enabled_in_machine: machine.compensation.enabled,
        compensation_cutoff_hz: machine.compensation_cutoff_hz(),
        variants: held_variant_reports(&h, &contours),
        axes: held_axis_reports(&h, &axes, &commands, t_settle),
        junctions: held_corner_reports(&h, &contours.measured),
    };
    let polyline = h.polyline;
    Simulation {
        period_s: period,
        n_lo: grid.n_lo,
        trajectories,
        commands,
        outputs,
        programmed,
        polyline,
        axes,
        contour_command_mm: contours.command,
        contour_model_mm: contours.model,
        tau_s: shaping.tau_s,
        report,
    }
}

/// End of the programmed motion on a trajectory's clock, s.
fn t_end_programmed(t: &Trajectory) -> f64 {
    let run = t.runs.last().unwrap();
    t.time(run.offset) + run.motion_s
}

/// (arrival, departure) time of the programmed motion at every junction, on a
/// trajectory's clock, delayed by `delay_s`.
fn passage_times(
    plan: &Plan,
    all_runs: &[Run],
    traj: &Trajectory,
    delay_s: f64,
) -> Vec<(f64, f64)> {
    let n = plan.path.junctions.len();
    let mut times = vec![(0.0, 0.0); n];
    for (run, info) in all_runs.iter().zip(&traj.runs) {
        let t0 = traj.time(info.offset) + delay_s;
        for (i, b) in (run.first_block..run.end_block).enumerate() {
            let start = t0 + run.block_start_s[i];
            times[b].1 = start;
            times[b + 1].0 = start + run.phases[i].duration();
            if i == 0 {
                times[b].0 = start;
            }
        }
        times[run.end_block].1 = times[run.end_block].0;
    }
    times
}

/// Right-aligns every column but the first, under headers, two spaces apart.
fn table(w: &mut dyn Write, headers: &[&str], rows: &[Vec<String>]) -> io::Result<()> {
    let cols = headers.len();
    let width = |c: usize| {
        rows.iter()
            .map(|r| r[c].chars().count())
            .chain([headers[c].chars().count()])
            .max()
            .unwrap_or(0)
    };
    let widths: Vec<usize> = (0..cols).map(width).collect();
    let line = |cells: Vec<&str>| -> String {
        let mut s = String::new();
        for (c, cell) in cells.iter().enumerate() {
            let pad = widths[c] - cell.chars().count();
            if c == 0 {
                s.push_str(cell);
                s.push_str(&" ".repeat(pad));
            } else {
                s.push_str("  ");
                s.push_str(&" ".repeat(pad));
                s.push_str(cell);
            }
        }
        s.trim_end().to_string()
    };
    writeln!(w, "{}", line(headers.to_vec()))?;
    for r in rows {
        writeln!(w, "{}", line(r.iter().map(String::as_str).collect()))?;
    }
    Ok(())
}

fn f(v: f64, decimals: usize) -> String {
    format!("{v:.decimals$}")
}

fn db_cell(v: f64, is_reference: bool) -> String {
    if is_reference {
        "ref".into()
    } else {
        format!("{v:+.1}")
    }
}

/// The file, machine, shaping and grid.
fn write_heading(w: &mut dyn Write, r: &SimReport) -> io::Result<()> {
    writeln!(
        w,
        "{}: simulated on {} ({}, tolerance {} mm²)",
        r.file, r.machine, r.shaper, r.tolerance_mm2
    )?;
    writeln!(
        w,
        "τ = {:.3} ms, settle = {:.3} ms, T = {} ms; grid {:.3} … {:.3} s ({} samples, models run {} s past the last row)",
        r.tau_s * 1e3,
        r.settle_s * 1e3,
        r.sample_period_s * 1e3,
        r.grid_first_s,
        r.grid_last_s,
        r.grid_samples,
        EXTRA_S
    )?;
    if !r.compensation_enabled_in_machine {
        writeln!(
            w,
            "note: the machine turns compensation off; the compensated variant shows what it would do"
        )?;
    }
    Ok(())
}

/// Peaks and residuals per axis and variant.
fn write_vibration(w: &mut dyn Write, r: &SimReport) -> io::Result<()> {
    writeln!(
        w,
        "Vibration of the axis model (acceleration spectrum, Hann window, {:.3} Hz bins; dB against unshaped)",
        r.spectrum_resolution_hz
    )?;
    let mut rows = Vec::new();
    for ax in &r.axes {
        for (v, x) in ax.variants.iter().enumerate() {
            rows.push(vec![
                if v == 0 {
                    format!(
                        "{} {:.2} Hz ζ {:.4}",
                        ax.axis.to_uppercase(),
                        ax.f0_hz,
                        ax.zeta
                    )
                } else {
                    String::new()
                },
                x.variant.to_string(),
                f(x.resonance_peak_mm_s2, 3),
                db_cell(x.resonance_reduction_db, v == 0),
                f(x.band_peak_mm_s2, 3),
                db_cell(x.band_reduction_db, v == 0),
                f(x.residual_at_settle_mm * 1e3, 4),
                db_cell(x.residual_at_settle_db, v == 0),
                f(x.residual_at_rest_mm * 1e3, 4),
                db_cell(x.residual_at_rest_db, v == 0),
            ]);
        }
    }
    table(
        w,
        &[
            "axis",
            "variant",
            "peak 0.95–1.05 f0 mm/s²",
            "dB",
            "peak 0.8–1.2 f0 mm/s²",
            "dB",
            "residual at settle µm",
            "dB",
            "residual at rest µm",
            "dB",
        ],
        &rows,
    )?;
    writeln!(
        w,
        "residual: free-vibration amplitude against the command; at settle = every variant at t = {:.3} s (end of motion + settle); at rest = each at its own last row",
        r.residual_at_settle_s
    )?;
    Ok(())
}

/// Contour deviation and cycle time per variant.
fn write_contour(w: &mut dyn Write, r: &SimReport) -> io::Result<()> {
    writeln!(
        w,
        "Contour deviation from the programmed polyline, and cycle time"
    )?;
    let rows: Vec<Vec<String>> = r
        .variants
        .iter()
        .map(|v| {
            vec![
                v.variant.to_string(),
                f(v.contour_command.max_mm, 4),
                f(v.contour_command.p99_mm, 4),
                f(v.contour_model.max_mm, 4),
                f(v.contour_model.p99_mm, 4),
                f(v.cycle_time_programmed_s, 3),
                f(v.cycle_time_written_s, 3),
                f(v.max_path_speed_mm_s, 1),
            ]
        })
        .collect();
    table(
        w,
        &[
            "variant",
            "command max mm",
            "p99 mm",
            "model max mm",
            "p99 mm",
            "motion s",
            "written s",
            "max speed mm/s",
        ],
        &rows,
    )?;
    Ok(())
}

/// Distortion per axis, shaped and compensated.
fn write_distortion(w: &mut dyn Write, r: &SimReport) -> io::Result<()> {
    writeln!(w, "Distortion p(t − τ) − p_out(t)")?;
    let mut rows = Vec::new();
    for ax in &r.axes {
        let (s, c) = (&ax.distortion[0], &ax.distortion[1]);
        rows.push(vec![
            ax.axis.to_uppercase(),
            f(s.rms_mm * 1e3, 2),
            f(c.rms_mm * 1e3, 2),
            f(s.max_mm * 1e3, 2),
            f(c.max_mm * 1e3, 2),
        ]);
    }
    table(
        w,
        &[
            "axis",
            "RMS shaped µm",
            "RMS compensated µm",
            "max shaped µm",
            "max compensated µm",
        ],
        &rows,
    )?;
    Ok(())
}

/// The junctions turning at least [`TABLE_MIN_TURN_DEG`].
fn write_corners(w: &mut dyn Write, r: &SimReport) -> io::Result<()> {
    let listed: Vec<&CornerReport> = r
        .junctions
        .iter()
        .filter(|j| j.turn_deg >= TABLE_MIN_TURN_DEG)
        .collect();
    writeln!(
        w,
        "Corners: measured deviation beside the Eq. 17 estimate ({} of {} junctions, those turning ≥ {TABLE_MIN_TURN_DEG}°; all in --json)",
        listed.len(),
        r.junctions.len()
    )?;
    let rows: Vec<Vec<String>> = listed
        .iter()
        .map(|j| {
            vec![
                j.junction.to_string(),
                j.line.to_string(),
                f(j.turn_deg, 1),
                f(j.speed_mm_s, 2),
                f(j.delta_mm2, 3),
                f(j.sqrt_delta_mm, 3),
                f(j.measured_command.shaped_mm, 3),
                f(j.measured_command.compensated_mm, 3),
                f(j.measured_model.shaped_mm, 3),
                f(j.measured_model.compensated_mm, 3),
            ]
        })
        .collect();
    table(
        w,
        &[
            "junction",
            "line",
            "turn °",
            "V mm/s",
            "δ̂ mm²",
            "√δ̂ mm",
            "shaped cmd mm",
            "comp. cmd mm",
            "shaped model mm",
            "comp. model mm",
        ],
        &rows,
    )?;
    writeln!(
        w,
        "measured: largest distance to the path among samples nearest to the corner, within ±{:.0} ms of its passage",
        r.corner_window_s * 1e3
    )?;
    Ok(())
}

/// The readable table of a simulation.
pub fn write_table(w: &mut dyn Write, r: &SimReport) -> io::Result<()> {
    write_heading(w, r)?;
    writeln!(w)?;
    write_vibration(w, r)?;
    writeln!(w)?;
    write_contour(w, r)?;
    writeln!(w)?;
    write_distortion(w, r)?;
    writeln!(w)?;
    write_corners(w, r)
}
