//! `simulate` on the stream: each variant is the program streamed once more
//! ([`crate::stream::run_rendered`]) into a [`Meter`], in memory that does not grow with
//! the program's samples; a program with a corner tolerance in mm (planned in memory
//! until that search streams) goes through the one renderer from its plan instead.

use super::meter::{JunctionInfo, Meter, Setup, VariantFigures};
use super::*;
use crate::compensate::Butterworth;
use crate::machine::Machine;
use crate::parse::ParseOptions;
use crate::plan::{Plan, PlanWarning};
use crate::sim::AxisModel;
use crate::sink::{Event, Sink, Totals};
use crate::stream::{self, Assume, Broken};
use crate::trajectory::feed_plan;
use std::io::{self, BufRead};

/// Signals of at most this many samples (17.5 min at 1 kHz) are held whole: the spectrum
/// is the exact one over the whole common grid and the percentiles are exact. Longer
/// ones use Welch's spectrum ([`WELCH_LEN`]) and the percentile histogram.
pub const EXACT_MAX_SAMPLES: usize = 1 << 20;
/// Welch's segment length for longer signals, samples (16.4 s at 1 kHz: 0.061 Hz bins).
pub const WELCH_LEN: usize = 1 << 14;

/// Where the exact figures give way to the bounded ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Longest common grid, samples, whose spectrum and percentiles are exact.
    pub exact_max: usize,
    /// Welch's segment length beyond, samples (a power of two).
    pub welch_len: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            exact_max: EXACT_MAX_SAMPLES,
            welch_len: WELCH_LEN,
        }
    }
}

/// The order the variants are streamed in: the shaped one first, whose end of motion
/// sets the common settle instant of the residual.
const PASS_ORDER: [usize; 3] = [SHAPED, UNSHAPED, COMPENSATED];

/// Why a program could not be simulated.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Stream(#[from] stream::Error),
    #[error("{0}")]
    Pipeline(#[from] crate::pipeline::Error),
    #[error("cannot read {file}: {source}")]
    Open { file: String, source: io::Error },
    #[error("{file}: {0}", file = .1)]
    TooLong(super::meter::TooLong, String),
}

/// A stream's error, the meter's refusal of a too long program taken out of it.
fn stream_error(e: stream::Error, file: &str) -> Error {
    if let stream::Error::Write(io) = &e {
        if let Some(t) = io
            .get_ref()
            .and_then(|x| x.downcast_ref::<super::meter::TooLong>())
        {
            return Error::TooLong(*t, file.to_string());
        }
    }
    Error::Stream(e)
}

/// The report and the planner's warnings (of the first pass).
#[derive(Debug, Clone)]
pub struct Simulated {
    pub report: SimReport,
    pub warnings: Vec<PlanWarning>,
}

/// The shaping and filter each variant is written with.
fn renderings(machine: &Machine, shaping: &AxisShaping) -> [(AxisShaping, Option<Butterworth>); 3] {
    let none = AxisShaping::none();
    let unshaped_filter = Butterworth::for_machine(machine, &none);
    let mut on = machine.clone();
    on.compensation.enabled = true;
    let filter = Butterworth::for_machine(&on, shaping);
    [
        (none, unshaped_filter),
        (shaping.clone(), None),
        (shaping.clone(), filter),
    ]
}

/// The models of the shaped axes (every axis with dynamics when nothing is shaped).
pub(crate) fn models(machine: &Machine, shaping: &AxisShaping) -> Vec<(usize, AxisModel)> {
    let dynamics = machine.axes.as_array();
    (0..3)
        .filter(|&a| dynamics[a].is_some() && (shaping.shaped[a] || !shaping.is_shaped()))
        .map(|a| {
            let d = dynamics[a].unwrap();
            (a, AxisModel::new(d.f0_hz, d.zeta, machine.sample_period_s))
        })
        .collect()
}

fn setup(
    machine: &Machine,
    shaping: &AxisShaping,
    variant: usize,
    settle: Option<i64>,
    limits: Limits,
) -> Setup {
    Setup {
        period_s: machine.sample_period_s,
        delay_s: if variant == UNSHAPED {
            0.0
        } else {
            shaping.tau_s
        },
        corner_window_s: corner_window_s(shaping),
        search_mm: SEARCH_MM,
        distortion: variant != UNSHAPED,
        exact_max: limits.exact_max,
        welch_len: limits.welch_len,
        settle_sample: settle,
        settle_s: shaping.settle_s(),
    }
}

/// The global sample of the residual at settle: one after the end of the programmed
/// motion plus the shapers' settle.
fn settle_sample(t_end_s: f64, shaping: &AxisShaping, period_s: f64) -> i64 {
    settle_sample_at(t_end_s + shaping.settle_s(), period_s)
}

/// The sample of the residual at the instant `t_settle_s`: the one after it.
pub(crate) fn settle_sample_at(t_settle_s: f64, period_s: f64) -> i64 {
    (t_settle_s / period_s - 1e-9).ceil() as i64 + 1
}

/// Captures the warnings of the first pass besides measuring.
struct WithWarnings<'a, 'm> {
    meter: &'a mut Meter<'m>,
    warnings: Vec<PlanWarning>,
}

impl Sink for WithWarnings<'_, '_> {
    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        self.meter.rows(first_index, rows)
    }
    fn event(&mut self, event: &Event) -> io::Result<()> {
        self.meter.event(event)
    }
    fn finish(&mut self, totals: &Totals) -> io::Result<()> {
        self.warnings = totals.warnings.clone();
        self.meter.finish(totals)
    }
}

/// Simulates the program `open` reads (it is opened once per variant): the three
/// variants streamed and measured, then the report.
pub fn simulate_stream<R: BufRead + Send>(
    open: &mut dyn FnMut() -> io::Result<R>,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
) -> Result<Simulated, Error> {
    simulate_stream_with(open, file, machine, opts, Limits::default())
}

/// [`simulate_stream`] with other [`Limits`].
pub fn simulate_stream_with<R: BufRead + Send>(
    open: &mut dyn FnMut() -> io::Result<R>,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    limits: Limits,
) -> Result<Simulated, Error> {
    let shaping = AxisShaping::for_machine(machine);
    let models = models(machine, &shaping);
    let renders = renderings(machine, &shaping);
    let opened = |open: &mut dyn FnMut() -> io::Result<R>| {
        open().map_err(|source| Error::Open {
            file: file.to_string(),
            source,
        })
    };
    let assume = Assume {
        z_still: false,
        no_mm_tolerance: true,
    };
    if machine.tolerance_mm.is_some() {
        return simulate_in_memory(open, file, machine, opts, limits);
    }
    let mut meters: [Option<Meter>; 3] = [None, None, None];
    let mut warnings = Vec::new();
    let mut settle = None;
    // The shaped variant first: its end of motion sets the common settle instant.
    for v in PASS_ORDER {
        let setup = setup(machine, &shaping, v, settle, limits);
        let mut meter = Meter::new(setup, &models, v == SHAPED);
        let (sh, filter) = &renders[v];
        let src = opened(open)?;
        let mut sink = WithWarnings {
            meter: &mut meter,
            warnings: Vec::new(),
        };
        match stream::run_rendered(
            src,
            file,
            machine,
            opts,
            assume,
            (sh, filter.as_ref()),
            &mut sink,
        ) {
            Ok(_) => {}
            Err(stream::Error::Assumption {
                what: Broken::MmTolerance,
                ..
            }) => return simulate_in_memory(open, file, machine, opts, limits),
            Err(e) => return Err(stream_error(e, file)),
        }
        if v == SHAPED {
            warnings = sink.warnings;
            let n = settle_sample(meter.motion_end_s(), &shaping, machine.sample_period_s);
            meter.set_settle_sample(n);
            settle = Some(n);
        }
        meters[v] = Some(meter);
    }
    let meters = meters.map(|m| m.expect("every variant measured"));
    let report = report_of(meters, machine, &shaping, file, limits);
    Ok(Simulated { report, warnings })
}

/// A program planned in memory (the corner tolerance in mm): its plan handed to the one
/// renderer three times, into the same meters.
fn simulate_in_memory<R: BufRead + Send>(
    open: &mut dyn FnMut() -> io::Result<R>,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    limits: Limits,
) -> Result<Simulated, Error> {
    let mut src = Vec::new();
    open()
        .and_then(|mut r| r.read_to_end(&mut src))
        .map_err(|source| Error::Open {
            file: file.to_string(),
            source,
        })?;
    let out = crate::pipeline::run(&src, file, machine, opts)?;
    let report = simulate_plan_with(&out.plan, machine, &out.shaping, file, limits);
    Ok(Simulated {
        report,
        warnings: out.warnings,
    })
}

/// The report of a plan held in memory: each variant rendered from it into a meter.
pub fn simulate_plan(
    plan: &Plan,
    machine: &Machine,
    shaping: &AxisShaping,
    file: &str,
) -> SimReport {
    simulate_plan_with(plan, machine, shaping, file, Limits::default())
}

/// [`simulate_plan`] with other [`Limits`].
pub fn simulate_plan_with(
    plan: &Plan,
    machine: &Machine,
    shaping: &AxisShaping,
    file: &str,
    limits: Limits,
) -> SimReport {
    let models = models(machine, shaping);
    let renders = renderings(machine, shaping);
    let mut meters: [Option<Meter>; 3] = [None, None, None];
    let mut settle = None;
    for v in PASS_ORDER {
        let setup = setup(machine, shaping, v, settle, limits);
        let mut meter = Meter::new(setup, &models, v == SHAPED);
        let (sh, filter) = &renders[v];
        feed_plan(
            plan,
            sh,
            filter.as_ref(),
            machine.sample_period_s,
            &mut meter,
            true,
        )
        .and_then(|_| meter.finish(&Totals::default()))
        .expect("a meter takes every row");
        if v == SHAPED {
            let n = settle_sample(meter.motion_end_s(), shaping, machine.sample_period_s);
            meter.set_settle_sample(n);
            settle = Some(n);
        }
        meters[v] = Some(meter);
    }
    let meters = meters.map(|m| m.expect("every variant measured"));
    report_of(meters, machine, shaping, file, limits)
}

/// The report from the three meters (unshaped, shaped, compensated).
fn report_of(
    meters: [Meter; 3],
    machine: &Machine,
    shaping: &AxisShaping,
    file: &str,
    limits: Limits,
) -> SimReport {
    let period = machine.sample_period_s;
    let spans: Vec<(i64, i64)> = meters.iter().map(|m| m.rows_span()).collect();
    let n_lo = spans.iter().map(|s| s.0).min().unwrap();
    let n_rows_hi = spans.iter().map(|s| s.1).max().unwrap();
    let n_hi = n_rows_hi + (EXTRA_S / period).ceil() as i64;
    let len = (n_hi - n_lo + 1) as usize;
    let t_end = meters[SHAPED].motion_end_s();
    let mut meters = meters;
    let junction_list: Vec<JunctionInfo> = meters[SHAPED].junctions.take().unwrap_or_default();
    let figs: Vec<VariantFigures> = meters
        .into_iter()
        .map(|m| m.figures(n_lo, n_hi, n_rows_hi))
        .collect();
    let exact = figs[0].axes.first().is_none_or(|a| a.exact_spectrum);
    let axes = axis_reports(&figs, shaping_models(machine, shaping), period);
    let variants = (0..3)
        .map(|v| {
            let f = &figs[v];
            VariantReport {
                variant: VARIANT_NAMES[v],
                contour_command: f.contour[0],
                contour_model: f.contour[1],
                cycle_time_programmed_s: f.last_run.offset as f64 * period + f.last_run.motion_s,
                cycle_time_written_s: (f.last - f.first) as f64 * period,
                first_row_s: f.first as f64 * period,
                last_row_s: f.last as f64 * period,
                max_path_speed_mm_s: f.max_path_speed_mm_s,
            }
        })
        .collect();
    let n_junctions = junction_list.len();
    let junctions = (1..n_junctions.saturating_sub(1))
        .map(|j| {
            let info = &junction_list[j];
            let m = |k: usize| Measured {
                unshaped_mm: figs[UNSHAPED].measured[j][k],
                shaped_mm: figs[SHAPED].measured[j][k],
                compensated_mm: figs[COMPENSATED].measured[j][k],
            };
            CornerReport {
                junction: j,
                line: info.line,
                turn_deg: info.turn_deg,
                speed_mm_s: info.speed_mm_s,
                delta_mm2: info.delta_mm2,
                sqrt_delta_mm: info.delta_mm2.sqrt(),
                corner_mm: info.corner_mm,
                measured_command: m(0),
                measured_model: m(1),
            }
        })
        .collect();
    let spectrum_bins = figs[0].axes.first().map_or(0, |a| a.spectrum.freq_hz.len());
    let (resolution, method) = if exact {
        (
            1.0 / (len.next_power_of_two() as f64 * period),
            EXACT_METHOD,
        )
    } else {
        (1.0 / (limits.welch_len as f64 * period), WELCH_METHOD)
    };
    SimReport {
        file: file.to_string(),
        machine: machine.name.clone(),
        shaper: crate::pipeline::shaper_name(machine).to_string(),
        tolerance_mm2: machine.tolerance_mm2,
        sample_period_s: period,
        tau_s: shaping.tau_s,
        settle_s: shaping.settle_s(),
        grid_first_s: n_lo as f64 * period,
        grid_last_s: n_hi as f64 * period,
        grid_samples: len,
        spectrum_bins,
        spectrum_resolution_hz: resolution,
        spectrum_method: method,
        contour_p99_method: if len <= limits.exact_max {
            "exact (every distance held and sorted)"
        } else {
            "histogram of the f64 bit pattern, 2^-12 relative bins; the bin's midpoint, within 1.2e-4 relative"
        },
        residual_at_settle_s: t_end + shaping.settle_s(),
        corner_window_s: corner_window_s(shaping),
        search_window_mm: SEARCH_MM,
        compensation_enabled_in_machine: machine.compensation.enabled,
        compensation_cutoff_hz: machine.compensation_cutoff_hz(),
        variants,
        axes,
        junctions,
    }
}

const EXACT_METHOD: &str = "model acceleration over the whole common grid; periodic Hann \
    window; zero-padded to a power of two; one-sided, amplitude-corrected (a sinusoid of \
    amplitude a reads a)";
const WELCH_METHOD: &str = "Welch: model acceleration in periodic Hann segments (spectrum_bins \
    = half their length + 1) on the global grid, 50 % overlap, power averaged over every segment overlapping \
    the common grid; one-sided, amplitude-corrected (a steady sinusoid of amplitude a reads a)";

fn shaping_models(machine: &Machine, shaping: &AxisShaping) -> Vec<(usize, f64, f64)> {
    models(machine, shaping)
        .iter()
        .map(|(a, m)| (*a, m.f0_hz(), m.zeta()))
        .collect()
}

fn axis_reports(
    figs: &[VariantFigures],
    axes: Vec<(usize, f64, f64)>,
    period: f64,
) -> Vec<AxisReport> {
    axes.iter()
        .enumerate()
        .map(|(k, &(axis, f0, zeta))| {
            let ax = |v: usize| &figs[v].axes[k];
            let res_peak = |v: usize| {
                ax(v)
                    .spectrum
                    .band_peak(RESONANCE_BAND.0 * f0, RESONANCE_BAND.1 * f0)
            };
            let band_peak = |v: usize| ax(v).spectrum.band_peak(WIDE_BAND.0 * f0, WIDE_BAND.1 * f0);
            let figures = |v: usize| {
                let a = ax(v);
                [
                    res_peak(v),
                    band_peak(v),
                    a.residual_at_settle_mm,
                    a.residual_at_rest_mm,
                ]
            };
            let base = figures(0);
            let variants = (0..3)
                .map(|v| AxisVariantReport::new(v, figures(v), base, figs[v].last as f64 * period))
                .collect();
            let distortion = [SHAPED, COMPENSATED]
                .iter()
                .map(|&v| DistortionReport {
                    variant: VARIANT_NAMES[v],
                    rms_mm: ax(v).distortion_rms_mm,
                    max_mm: ax(v).distortion_max_mm,
                })
                .collect();
            AxisReport {
                axis: AXIS_NAMES[axis],
                f0_hz: f0,
                zeta,
                variants,
                distortion,
            }
        })
        .collect()
}
