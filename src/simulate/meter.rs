//! The measuring sink of one variant: fed the written command's rows and the stream's
//! events, it steps the models of the shaped axes sample by sample and keeps, in memory
//! that does not grow with the number of samples, what the report needs (see the module
//! documentation of [`crate::simulate`] for each figure and its method).

use super::quantile::Distances;
use crate::geom::{Closest, Nearest};
use crate::profile::Phases;
use crate::sim::{spectrum, AxisModel, Spectrum, Stepper, Welch};
use crate::sink::{Event, JunctionRecord, RunInfo, Sink, Totals};
use crate::trajectory::StatsOnStream;
use std::collections::VecDeque;
use std::io;

/// Most samples waiting for their contour measurement (96 bytes each).
const PENDING_MAX: usize = 1 << 16;

/// Samples of model state kept for an instant told after it passed.
const HISTORY: usize = 16;

/// Most samples a simulation's grid may span (116 days at 1 kHz): issue 11's "enormous"
/// output. Beyond, the program is refused as soon as a block or a run start shows it.
pub const MAX_SIM_SAMPLES: f64 = 1e10;

/// A program whose simulation would span more than [`MAX_SIM_SAMPLES`] samples: the line
/// of the block (or of the run start) that takes it past, and the samples so far.
#[derive(Debug, Clone, Copy, thiserror::Error)]
#[error(
    "the simulation would run past {samples:.3e} samples ({days:.0} days at the sample period), \
     more than the {MAX_SIM_SAMPLES:.0e} it simulates; the block or dwell near line {line} takes it past: \
     check for a tiny feed or a huge G4 dwell"
)]
pub struct TooLong {
    pub line: usize,
    pub samples: f64,
    pub days: f64,
}

/// What a meter is told before its variant's stream.
#[derive(Debug, Clone)]
pub(crate) struct Setup {
    pub period_s: f64,
    /// Delay of the variant's programmed position: 0 unshaped, τ shaped.
    pub delay_s: f64,
    /// Half-width of the corner window, s.
    pub corner_window_s: f64,
    pub search_mm: f64,
    /// Whether the distortion p(t − τ) − p_out(t) is measured (the shaped variants).
    pub distortion: bool,
    /// Signals of at most this many samples are held whole (exact spectrum and
    /// percentiles); longer ones are not.
    pub exact_max: usize,
    /// Welch's segment length, samples.
    pub welch_len: usize,
    /// The common instant of the residual at settle (global sample), when known; else the
    /// meter follows the end of the motion laid so far plus `settle_s`, and keeps the
    /// residual at each such instant.
    pub settle_sample: Option<i64>,
    /// The shapers' settle, s.
    pub settle_s: f64,
}

/// A block of the programmed path as the clock and the corner windows need it.
#[derive(Debug, Clone)]
struct BlockRec {
    run: usize,
    /// Local start time in its run, s.
    start_s: f64,
    phases: Phases,
    start_mm: [f64; 3],
    end_mm: [f64; 3],
    length_mm: f64,
    /// Path length at its start and end vertex, mm.
    s_start: f64,
    s_end: f64,
    first_of_run: bool,
}

#[derive(Debug, Clone)]
struct RunRec {
    offset: Option<i64>,
    first: Option<i64>,
    first_block: usize,
    start_mm: [f64; 3],
    s_mm: f64,
}

/// The programmed path known so far: the blocks still needed by the clock and the
/// searches (a sliding window, `base` the global index of `blocks[0]`), and the runs.
#[derive(Debug, Default)]
struct PathWindow {
    blocks: VecDeque<BlockRec>,
    base: usize,
    runs: Vec<RunRec>,
    /// Run starts told so far.
    run_starts: usize,
    /// Local time where the next block of the current run starts.
    next_start_s: f64,
    s_end: f64,
}

impl PathWindow {
    fn known(&self) -> usize {
        self.base + self.blocks.len()
    }

    fn block(&self, b: usize) -> Option<&BlockRec> {
        b.checked_sub(self.base).and_then(|i| self.blocks.get(i))
    }

    fn push(&mut self, info: &crate::sink::BlockInfo) {
        if info.new_run {
            self.runs.push(RunRec {
                offset: None,
                first: None,
                first_block: self.known(),
                start_mm: info.start_mm,
                s_mm: self.s_end,
            });
            self.next_start_s = 0.0;
        } else {
            self.next_start_s += info.pause_s;
        }
        let d = nalgebra::Vector3::from(info.end_mm) - nalgebra::Vector3::from(info.start_mm);
        let delta = [d[0], d[1], d[2]];
        let length = (delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]).sqrt();
        let s_end = self.s_end + d.norm();
        self.blocks.push_back(BlockRec {
            run: self.runs.len() - 1,
            start_s: self.next_start_s,
            phases: info.phases,
            start_mm: info.start_mm,
            end_mm: info.end_mm,
            length_mm: length,
            s_start: self.s_end,
            s_end,
            first_of_run: info.new_run,
        });
        self.next_start_s += info.phases.duration();
        self.s_end = s_end;
    }

    /// Global time of a run's local t = 0 plus the delay, if the run has started.
    fn t0(&self, run: usize, period_s: f64, delay_s: f64) -> Option<f64> {
        self.runs[run].offset.map(|o| o as f64 * period_s + delay_s)
    }

    /// The delayed programmed passage of junction j as far as the stream has told it
    /// (see [`Passage`]).
    fn passage(&self, j: usize, period_s: f64, delay_s: f64) -> Passage {
        let t0 = |b: &BlockRec| self.t0(b.run, period_s, delay_s);
        if let Some(b) = self.block(j).filter(|b| b.first_of_run) {
            return match t0(b) {
                Some(t0) => Passage::Known(t0 + b.start_s, t0 + b.start_s),
                None => Passage::NotYet,
            };
        }
        let Some(before) = j.checked_sub(1).and_then(|i| self.block(i)) else {
            return Passage::NotYet;
        };
        let Some(t0_before) = t0(before) else {
            return Passage::NotYet;
        };
        let arrive = t0_before + before.start_s + before.phases.duration();
        match self.block(j) {
            Some(b) => match t0(b) {
                Some(t0) => Passage::Known(arrive, t0 + b.start_s),
                None => Passage::NotYet,
            },
            None => Passage::Open(arrive),
        }
    }
}

/// What a meter knows of a junction's delayed programmed passage when it measures a
/// sample one corner window (plus two samples) behind the stream's last row.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Passage {
    /// (arrival, departure), final: a run's first junction passes at its start.
    Known(f64, f64),
    /// The junction's run has not started: it starts after the stream's last row, so
    /// more than a corner window after the sample, which therefore does not count.
    NotYet,
    /// The block leaving the junction has not been handed on (it is handed on before any
    /// row that depends on it, so the departure lies after the sample): the arrival is
    /// known, but not yet whether the junction starts a run (then only the departure's
    /// window counts, and it lies more than a corner window after the sample).
    Open(f64),
}

/// p(t − delay) and the path length there, at samples n that do not decrease.
#[derive(Debug, Default)]
struct Clock {
    run: usize,
    block: usize,
}

impl Clock {
    fn at(&mut self, path: &PathWindow, n: i64, period_s: f64, delay_s: f64) -> ([f64; 3], f64) {
        let runs = &path.runs;
        while self.run + 1 < runs.len() && runs[self.run + 1].first.is_some_and(|f| n >= f) {
            self.run += 1;
            self.block = runs[self.run].first_block;
        }
        let run = &runs[self.run];
        let offset = run.offset.expect("a run's start comes before its rows");
        let t = (n - offset) as f64 * period_s - delay_s;
        if t <= 0.0 {
            return (run.start_mm, run.s_mm);
        }
        self.block = self.block.max(run.first_block);
        while let Some(next) = path.block(self.block + 1) {
            if next.run != self.run || t < next.start_s {
                break;
            }
            self.block += 1;
        }
        let b = path.block(self.block).expect("the clock's block is kept");
        let tau = t - b.start_s;
        let s_ref = b.s_start + b.phases.distance_at(tau);
        let p = if tau >= b.phases.duration() {
            b.end_mm
        } else {
            let s = b.phases.distance_at(tau);
            if s >= b.length_mm {
                b.end_mm
            } else {
                std::array::from_fn(|a| {
                    b.start_mm[a] + (b.end_mm[a] - b.start_mm[a]) * (s / b.length_mm)
                })
            }
        };
        (p, s_ref)
    }
}

/// The nearest-segment search of [`crate::geom::NearSearch`] over the blocks known so far.
#[derive(Debug, Default, Clone, Copy)]
struct Search {
    lo: usize,
    hi: usize,
}

impl Search {
    fn nearest(&mut self, path: &PathWindow, p: [f64; 3], s_ref: f64, half_mm: f64) -> Nearest {
        let n = path.known();
        let s_vertex = |v: usize| path.block(v - 1).expect("kept").s_end;
        let (from, to) = (s_ref - half_mm, s_ref + half_mm);
        while self.lo + 1 < n && s_vertex(self.lo + 1) < from {
            self.lo += 1;
        }
        self.hi = self.hi.max(self.lo);
        while self.hi + 1 < n && s_vertex(self.hi + 1) <= to {
            self.hi += 1;
        }
        let mut closest = Closest::new(s_ref, self.lo);
        for b in self.lo..=self.hi {
            let blk = path.block(b).expect("kept");
            closest.offer(p, b, blk.start_mm, blk.end_mm, blk.s_start);
        }
        closest.nearest()
    }
}

/// One modelled axis under the variant's command.
struct AxisMeter<'m> {
    axis: usize,
    model: &'m AxisModel,
    stepper: Option<Stepper<'m>>,
    welch: Welch,
    /// The acceleration from the variant's first row while it fits.
    exact: Option<Vec<f64>>,
    /// (y, y', u) at the sample before.
    prev: (f64, f64, f64),
    /// (n, y, y', u) of the last few samples, for an instant told late.
    history: VecDeque<(i64, f64, f64, f64)>,
    settle_residual: Option<f64>,
    /// The residual at the last settle candidate passed, and its sample.
    candidate: Option<(i64, f64)>,
    rest_residual: f64,
    dist_sq: f64,
    dist_max: f64,
    dist_count: u64,
}

impl AxisMeter<'_> {
    /// Free-vibration amplitude √(e² + ((ė + σe)/ωd)²) of (y, y') against the command u
    /// with u̇ = (u_next − u)/T.
    fn free_amplitude(&self, (y, v, u): (f64, f64, f64), u_next: f64, period_s: f64) -> f64 {
        let w0 = 2.0 * std::f64::consts::PI * self.model.f0_hz();
        let zeta = self.model.zeta();
        let sigma = zeta * w0;
        let wd = w0 * (1.0 - zeta * zeta).sqrt();
        let e = y - u;
        let v = v - (u_next - u) / period_s;
        (e * e + ((v + sigma * e) / wd).powi(2)).sqrt()
    }
}

/// A sample waiting for its contour measurement (until the path ahead of it is known).
#[derive(Debug, Clone, Copy)]
struct Pending {
    n: i64,
    points: [[f64; 3]; 2],
    s_ref: f64,
    in_rows: bool,
}

/// What a meter found, once its variant is complete.
#[derive(Debug, Clone)]
pub(crate) struct VariantFigures {
    pub first: i64,
    pub last: i64,
    pub last_run: RunInfo,
    pub contour: [super::Spread; 2],
    pub max_path_speed_mm_s: f64,
    /// Per junction, [command, model], mm.
    pub measured: Vec<[f64; 2]>,
    pub axes: Vec<AxisFigures>,
}

#[derive(Debug, Clone)]
pub(crate) struct AxisFigures {
    pub spectrum: Spectrum,
    pub exact_spectrum: bool,
    pub residual_at_settle_mm: f64,
    pub residual_at_rest_mm: f64,
    pub distortion_rms_mm: f64,
    pub distortion_max_mm: f64,
}

/// A junction as the report lists it.
#[derive(Debug, Clone)]
pub(crate) struct JunctionInfo {
    pub line: usize,
    pub turn_deg: f64,
    pub speed_mm_s: f64,
    pub delta_mm2: f64,
    pub corner_mm: [f64; 3],
}

/// The measuring sink of one variant.
pub(crate) struct Meter<'m> {
    setup: Setup,
    path: PathWindow,
    clock: Clock,
    searches: [Search; 2],
    axes: Vec<AxisMeter<'m>>,
    pending: VecDeque<Pending>,
    lag: i64,
    contour: [Distances; 2],
    measured: Vec<[f64; 2]>,
    /// Programmed motion and pauses told so far (dwells not counted), s, and the line of
    /// the last junction told.
    motion_s: f64,
    last_line: usize,
    /// The junction whose passage is [`Passage::Open`] and its measurements so far.
    undecided: Option<(usize, [f64; 2])>,
    stats: StatsOnStream,
    spreads: [super::Spread; 2],
    first: Option<i64>,
    /// The last sample measured, and the last row.
    last: i64,
    rows_last: i64,
    last_row: [f64; 3],
    last_run: Option<RunInfo>,
    /// The junction list, kept when asked for (one variant is enough).
    pub junctions: Option<Vec<JunctionInfo>>,
}

impl<'m> Meter<'m> {
    pub fn new(setup: Setup, models: &'m [(usize, AxisModel)], keep_junctions: bool) -> Self {
        let axes = models
            .iter()
            .map(|(axis, model)| AxisMeter {
                axis: *axis,
                model,
                stepper: None,
                welch: Welch::new(setup.welch_len),
                exact: Some(Vec::new()),
                prev: (0.0, 0.0, 0.0),
                history: VecDeque::with_capacity(HISTORY + 1),
                settle_residual: None,
                candidate: None,
                rest_residual: 0.0,
                dist_sq: 0.0,
                dist_max: 0.0,
                dist_count: 0,
            })
            .collect();
        // A sample is measured once the stream is this far past it: by then every block
        // whose passage window can hold it has been handed on.
        let lag = (setup.corner_window_s / setup.period_s).ceil() as i64 + 2;
        Meter {
            path: PathWindow::default(),
            clock: Clock::default(),
            searches: [Search::default(); 2],
            axes,
            pending: VecDeque::new(),
            lag,
            contour: [
                Distances::new(setup.exact_max),
                Distances::new(setup.exact_max),
            ],
            measured: Vec::new(),
            undecided: None,
            motion_s: 0.0,
            last_line: 0,
            stats: StatsOnStream::new(setup.period_s),
            spreads: [super::Spread::default(); 2],
            first: None,
            last: 0,
            rows_last: 0,
            last_row: [0.0; 3],
            last_run: None,
            junctions: keep_junctions.then(Vec::new),
            setup,
        }
    }

    /// The settle instant of the motion laid so far: its end (the last run's start plus
    /// its blocks and pauses so far) plus the settle.
    fn settle_candidate(&self) -> Option<i64> {
        let run = self.path.runs.last()?;
        let t_end = run.offset? as f64 * self.setup.period_s + self.path.next_start_s;
        Some(super::stream::settle_sample_at(
            t_end + self.setup.settle_s,
            self.setup.period_s,
        ))
    }

    /// The instant of the residual at settle, for a meter made before it was known.
    /// It may lie up to a few samples before the last sample measured (the meter keeps that
    /// much history); further back, the residual is NaN.
    pub fn set_settle_sample(&mut self, n: i64) {
        self.setup.settle_sample = Some(n);
        let period = self.setup.period_s;
        for ax in &mut self.axes {
            ax.settle_residual = ax.candidate.filter(|c| c.0 == n).map(|c| c.1);
            if ax.settle_residual.is_some() {
                continue;
            }
            let at = |m: i64| ax.history.iter().find(|h| h.0 == m).copied();
            if let (Some((_, y, v, u)), Some((_, _, _, u_next))) = (at(n), at(n + 1)) {
                ax.settle_residual = Some(ax.free_amplitude((y, v, u), u_next, period));
            }
        }
    }

    /// Refuses a grid past [`MAX_SIM_SAMPLES`] (`samples` reached by line `line`).
    fn check_length(&self, samples: f64, line: usize) -> io::Result<()> {
        if samples <= MAX_SIM_SAMPLES {
            return Ok(());
        }
        let days = samples * self.setup.period_s / 86_400.0;
        Err(io::Error::other(TooLong {
            line,
            samples,
            days,
        }))
    }

    fn junction(&mut self, rec: &JunctionRecord) -> io::Result<()> {
        if let Some(b) = &rec.block {
            self.path.push(b);
            self.motion_s += b.pause_s + b.phases.duration();
            self.last_line = rec.line;
            self.check_length(self.motion_s / self.setup.period_s, rec.line)?;
        }
        if self.measured.len() <= rec.index {
            self.measured.resize(rec.index + 1, [0.0; 2]);
        }
        // The samples measured while this junction's leaving block was unknown count
        // unless it starts a run (see [`Passage::Open`]).
        if let Some((j, m)) = self.undecided.take_if(|u| u.0 == rec.index) {
            if !rec.block.is_some_and(|b| b.new_run) {
                let to = &mut self.measured[j];
                *to = [to[0].max(m[0]), to[1].max(m[1])];
            }
        }
        let corner = rec.block.map_or(
            self.path.blocks.back().map_or([0.0; 3], |b| b.end_mm),
            |b| b.start_mm,
        );
        if let Some(js) = &mut self.junctions {
            js.push(JunctionInfo {
                line: rec.line,
                turn_deg: rec.plan.q_rad.to_degrees(),
                speed_mm_s: rec.plan.speed,
                delta_mm2: rec.plan.delta_mm2,
                corner_mm: corner,
            });
        }
        Ok(())
    }

    /// One sample of the common grid: a row of the command (`in_rows`) or the command held
    /// after its last row; `distortion` whether it counts for the distortion.
    fn sample(&mut self, n: i64, row: [f64; 3], in_rows: bool, distortion: bool) {
        let target = self.setup.settle_sample.or_else(|| self.settle_candidate());
        let st = &self.setup;
        let (p, s_ref) = self.clock.at(&self.path, n, st.period_s, st.delay_s);
        let mut out = row;
        for ax in &mut self.axes {
            let u = row[ax.axis];
            if ax.stepper.is_some() && target == Some(n - 1) {
                let r = ax.free_amplitude(ax.prev, u, st.period_s);
                ax.settle_residual = Some(r);
                ax.candidate = Some((n - 1, r));
            }
            if let Some(s) = &mut ax.stepper {
                s.step(u);
            } else {
                ax.stepper = Some(ax.model.stepper_from(u, 0.0, u));
            }
            let (y, v, a) = ax.stepper.as_ref().unwrap().output();
            ax.prev = (y, v, u);
            ax.history.push_back((n, y, v, u));
            if ax.history.len() > HISTORY {
                ax.history.pop_front();
            }
            out[ax.axis] = y;
            ax.welch.push(n, a);
            if let Some(e) = &mut ax.exact {
                if e.len() < st.exact_max {
                    e.push(a);
                } else {
                    ax.exact = None;
                }
            }
            if distortion && st.distortion {
                let d = p[ax.axis] - u;
                ax.dist_sq += d * d;
                ax.dist_max = ax.dist_max.max(d.abs());
                ax.dist_count += 1;
            }
        }
        self.pending.push_back(Pending {
            n,
            points: [row, out],
            s_ref,
            in_rows,
        });
        self.measure_ready(n);
    }

    /// Measures the pending samples the stream is far enough past at sample `n`: one
    /// corner window behind it (always: [`Passage`] relies on it), and with the path known
    /// ±[`Setup::search_mm`] around them — or, after [`PENDING_MAX`] samples, against the
    /// path known so far (a very slow stretch).
    fn measure_ready(&mut self, n: i64) {
        let ahead = self.path.s_end - self.setup.search_mm;
        while let Some(q) = self.pending.front() {
            if q.n > n - self.lag {
                break;
            }
            if q.s_ref > ahead && self.pending.len() <= PENDING_MAX {
                break;
            }
            let q = q.n;
            self.measure_until(q);
        }
    }

    /// Contour measurement of the pending samples up to global sample `n`.
    fn measure_until(&mut self, n: i64) {
        let st = &self.setup;
        while let Some(q) = self.pending.front().copied().filter(|q| q.n <= n) {
            self.pending.pop_front();
            let t = q.n as f64 * st.period_s;
            for k in 0..2 {
                let near = self.searches[k].nearest(&self.path, q.points[k], q.s_ref, st.search_mm);
                if q.in_rows {
                    self.contour[k].push(near.distance_mm);
                }
                let j = near.junction();
                if j == 0 {
                    continue;
                }
                if self.measured.len() <= j {
                    self.measured.resize(j + 1, [0.0; 2]);
                }
                let w = st.corner_window_s;
                let d = near.distance_mm;
                match self.path.passage(j, st.period_s, st.delay_s) {
                    Passage::Known(arrive, leave) if t >= arrive - w && t <= leave + w => {
                        let m = &mut self.measured[j][k];
                        *m = m.max(d);
                    }
                    Passage::Open(arrive) if t >= arrive - w => {
                        let u = self.undecided.get_or_insert((j, [0.0; 2]));
                        debug_assert_eq!(u.0, j, "only the junction ahead is open");
                        u.1[k] = u.1[k].max(d);
                    }
                    _ => {}
                }
            }
        }
        self.prune();
    }

    /// Drops the blocks no search, clock or corner window needs any more.
    fn prune(&mut self) {
        let keep = self.searches[0]
            .lo
            .min(self.searches[1].lo)
            .min(self.clock.block)
            .saturating_sub(1);
        while self.path.base < keep && self.path.blocks.len() > 1 {
            self.path.blocks.pop_front();
            self.path.base += 1;
        }
    }

    /// Runs the model on with the command held at its last row up to global sample `to`;
    /// samples up to `distortion_to` count for the distortion.
    pub fn extend(&mut self, to: i64, distortion_to: i64) {
        let row = self.last_row;
        while self.last < to {
            let n = self.last + 1;
            self.sample(n, row, false, n <= distortion_to);
            self.last = n;
        }
    }

    /// The figures over the common grid `lo ..= hi`, the command held after its last row
    /// (samples up to `rows_hi`, the latest last row of the variants, count for the
    /// distortion).
    pub fn figures(mut self, lo: i64, hi: i64, rows_hi: i64) -> VariantFigures {
        self.extend(hi, rows_hi);
        self.measure_until(i64::MAX);
        let period = self.setup.period_s;
        let first = self.first.unwrap_or(0);
        let exact_grid = (hi - lo + 1) as usize <= self.setup.exact_max;
        let axes = std::mem::take(&mut self.axes)
            .into_iter()
            .map(|ax| {
                let (spectrum, exact) = match &ax.exact {
                    Some(e) if exact_grid => {
                        let mut signal = vec![0.0; (first - lo) as usize];
                        signal.extend_from_slice(&e[..(hi - first + 1) as usize]);
                        (spectrum(&signal, period), true)
                    }
                    _ => (ax.welch.finish(lo, hi, period), false),
                };
                // Every sample from lo on counts; those before the first row are at rest
                // at the start point, where d = 0.
                let count = (rows_hi - lo + 1).max(1) as f64;
                AxisFigures {
                    spectrum,
                    exact_spectrum: exact,
                    residual_at_settle_mm: ax.settle_residual.unwrap_or(f64::NAN),
                    residual_at_rest_mm: ax.rest_residual,
                    distortion_rms_mm: (ax.dist_sq / count).sqrt(),
                    distortion_max_mm: ax.dist_max,
                }
            })
            .collect();
        VariantFigures {
            first,
            last: self.rows_last,
            last_run: self.last_run.clone().expect("a program has a run"),
            contour: self.spreads,
            max_path_speed_mm_s: self.stats.stats.max_path_speed_mm_s,
            measured: std::mem::take(&mut self.measured),
            axes,
        }
    }

    /// End of the programmed motion, s (known once the stream has ended).
    pub fn motion_end_s(&self) -> f64 {
        let r = self.last_run.as_ref().expect("a program has a run");
        r.offset as f64 * self.setup.period_s + r.motion_s
    }

    /// Global index of the first and the last row.
    pub fn rows_span(&self) -> (i64, i64) {
        (self.first.unwrap_or(0), self.rows_last)
    }
}

impl Sink for Meter<'_> {
    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        if self.first.is_none() {
            self.first = Some(first_index);
            self.last = first_index - 1;
        }
        self.stats.push(rows);
        for (i, row) in rows.iter().enumerate() {
            let n = first_index + i as i64;
            self.sample(n, *row, true, true);
            self.last = n;
        }
        if let Some(r) = rows.last() {
            self.last_row = *r;
            self.rows_last = first_index + rows.len() as i64 - 1;
        }
        Ok(())
    }

    fn event(&mut self, event: &Event) -> io::Result<()> {
        match event {
            Event::Junction(rec) => self.junction(rec)?,
            Event::RunStart { offset, first } => {
                self.check_length(*offset as f64, self.last_line)?;
                let r = &mut self.path.runs[self.path.run_starts];
                r.offset = Some(*offset);
                r.first = Some(*first);
                self.path.run_starts += 1;
            }
            Event::Run(info) => self.last_run = Some(info.clone()),
            Event::Stop(_) => {}
        }
        Ok(())
    }

    fn finish(&mut self, _totals: &Totals) -> io::Result<()> {
        self.measure_until(i64::MAX);
        self.spreads = [self.contour[0].spread(), self.contour[1].spread()];
        self.contour = [Distances::new(0), Distances::new(0)];
        let period = self.setup.period_s;
        for ax in &mut self.axes {
            // After its last row the command holds still: u̇ = 0 there.
            ax.rest_residual = ax.free_amplitude(ax.prev, ax.prev.2, period);
        }
        Ok(())
    }
}
