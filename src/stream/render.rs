//! Profile, shaping (p̃ₐ(nT) = Σᵢ Aᵢ·pₐ(nT − tᵢ − Δₐ)), delay alignment and compensation
//! (p_out = p̃ + LP(p(t − τ) − p̃(t)), section 4.2) of one run, on a sliding window of its
//! blocks, giving its rows in order as they become final.
//!
//! Shaping is per sample (DESIGN.md: exact from the analytic profile), so it only needs the
//! blocks that cover the last `settle_s` of time. The zero-phase compensation filter runs
//! forward causally with carried state; the backward pass of a chunk of samples `[a, b)`
//! starts from zero state at `b + M` (M = [`Butterworth::overlap`]), which moves the kept
//! samples by less than the tolerance the overlap was derived for. The last chunk of a run
//! runs backward from the run's true end (the forward pass run on into zero padding until
//! settled), so tails and the run's length are those of the whole-run zero-phase filter; the first chunk's lead-in lies at least a chunk plus
//! M samples from its restart point.
//!
//! The rest-exact form (docs/rests.md) takes the chunks of y = LP(e) as they become final
//! into a few delay lines instead: d₀(m) = w(m)·y(m + τ), then per fixed-point step
//! r = y − S * d and d ← d + w·r(· + τ), and writes S * d added to the shaped rows. Each
//! stage needs only a few samples past the one before (τ and the Catmull-Rom stencil for
//! the look-ups at t + τ, the shaper's span for S * d), so the rows trail the last final
//! y by a few hundred samples and no stage holds more than a chunk.

use crate::compensate::{catmull_rom, rest_window, Butterworth, RestExact, CUT_MM, SETTLED_MM};
use crate::plan::Block;
use crate::profile::Phases;
use crate::shape::AxisShaping;
use std::collections::VecDeque;

/// Samples of compensation kept per chunk before the backward pass runs on them.
pub const CHUNK: usize = 65_536;

/// At most this many rows (plus the compensation's overlap) are held computed but not
/// yet written, so that a block of any length is rendered in bounded memory: four chunks,
/// well above what a run holds at its end in ordinary programs (a chunk and its overlap,
/// the shaper's settle and the last blocks), whose last chunk so stays one piece.
const HELD: usize = 4 * CHUNK;

/// Samples shaped at a time.
const BATCH: usize = 256;

/// A block on the run's clock.
struct Piece {
    start_s: f64,
    end_s: f64,
    /// `phases.duration()`, kept (the same sum, so the same bits).
    duration_s: f64,
    length_mm: f64,
    start_mm: [f64; 3],
    end_mm: [f64; 3],
    /// `end_mm − start_mm` per axis.
    span_mm: [f64; 3],
    phases: Phases,
}

impl Piece {
    fn new(block: &Block, phases: &Phases, start_s: f64, end_s: f64) -> Self {
        Piece {
            start_s,
            end_s,
            duration_s: phases.duration(),
            length_mm: block.length_mm,
            start_mm: block.start_mm,
            end_mm: block.end_mm,
            span_mm: std::array::from_fn(|a| block.end_mm[a] - block.start_mm[a]),
            phases: *phases,
        }
    }
}

/// Per shaped axis: the distortion, its forward-filtered values and the filter state.
struct AxisComp {
    /// Forward outputs for input indices `from ..`.
    fwd: VecDeque<f64>,
    state: Vec<[f64; 2]>,
    /// Total forward outputs (input and padding) once the run has ended.
    total: Option<usize>,
}

/// Where one sampling offset's last lookup landed: `piece` (an index into the window) and
/// the times `[lo, hi)` at which the lookup from `piece` stays there.
#[derive(Clone, Copy, Debug)]
struct QueryCursor {
    piece: usize,
    lo: f64,
    hi: f64,
}

impl Default for QueryCursor {
    fn default() -> Self {
        // An empty interval: the first lookup searches.
        QueryCursor {
            piece: 0,
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }
}

/// `from` plus the length of the run of `ts[from..]` on which `pred` holds (a linear
/// scan: stretches and phases are a few samples long).
#[inline(always)]
fn prefix(ts: &[f64], from: usize, pred: impl Fn(f64) -> bool) -> usize {
    from + ts[from..].iter().take_while(|&&t| pred(t)).count()
}

/// The end (exclusive) of the batch of samples from `n0`: at most [`BATCH`] samples, up
/// to `n_end` inclusive once the run has ended, else up to the first sample n with
/// n·T ≥ `known_end` (the blocks known end there). That sample is found from its
/// estimate and checked on both sides: the same index as stepping from `n0`.
fn batch_end(n0: usize, n_end: Option<usize>, period_s: f64, known_end: f64) -> usize {
    let cap = n0 + BATCH;
    if let Some(n_end) = n_end {
        return cap.min(n_end.saturating_add(1)).max(n0);
    }
    let mut n = ((known_end / period_s).floor().max(0.0) as usize).clamp(n0, cap);
    while n > n0 && (n - 1) as f64 * period_s >= known_end {
        n -= 1;
    }
    while n < cap && (n as f64 * period_s) < known_end {
        n += 1;
    }
    n
}

/// One run being rendered.
pub struct RunRender<'s> {
    shaping: &'s AxisShaping,
    filter: Option<&'s Butterworth>,
    period_s: f64,
    overlap: usize,
    pieces: Vec<Piece>,
    /// Run-local index of `pieces[0]`.
    front: usize,
    /// The distinct sampling offsets (impulse time, axis delay) of all axes and of the
    /// compensation's τ, each with its cursor: p(t − tᵢ − Δ) is found once for every
    /// axis that samples it.
    queries: Vec<(f64, f64, QueryCursor)>,
    /// Per axis: (amplitude, query) of each impulse.
    terms: [Vec<(f64, usize)>; 3],
    /// Per query, the axes that read it (bit a for axis a).
    masks: Vec<u8>,
    /// The query of p(t − τ).
    tau_query: usize,
    count: usize,
    t: f64,
    pub start_mm: [f64; 3],
    pub end_mm: [f64; 3],
    ended: bool,
    end_s: f64,
    n_end: usize,
    /// Next shaped sample to compute.
    n_next: usize,
    /// Shaped rows for local indices `from ..`.
    shaped: VecDeque<[f64; 3]>,
    /// First local index not yet written.
    from: usize,
    comp: [Option<AxisComp>; 3],
    /// Scratch: per query and axis a column of positions for one batch.
    cols: Vec<f64>,
    /// Scratch: the backward pass of a whole chunk of the two compensated axes.
    kept: [Vec<f64>; 2],
    /// Local index of the first written row (lead-in), once known.
    pub first: Option<i64>,
    pub done: bool,
    /// The rest-exact compensation's stages, when the filter asks for it.
    rest: Option<RestState>,
}

/// Values of a sequence on the run's sample grid for indices `base .. base + buf.len()`;
/// outside 0 ..= n_end the sequence is 0, and those zeros are stored too (before 0 from
/// the start, after n_end once the run has ended and the line reached it), so that every
/// look-up is a plain slice index.
struct Line {
    base: i64,
    buf: Vec<f64>,
    /// The zeros after n_end have been stored.
    closed: bool,
}

impl Line {
    /// An empty line whose `lead` zeros before index 0 are stored.
    fn new(lead: usize) -> Self {
        Line {
            base: -(lead as i64),
            buf: vec![0.0; lead],
            closed: false,
        }
    }

    fn end(&self) -> i64 {
        self.base + self.buf.len() as i64
    }

    /// The values from index `idx` on.
    #[inline]
    fn from(&self, idx: i64) -> &[f64] {
        &self.buf[(idx - self.base) as usize..]
    }

    /// Once the line holds every index up to n_end (`n1` = n_end + 1), stores `trail`
    /// zeros after it.
    fn close_at(&mut self, n1: i64, trail: usize) {
        if !self.closed && self.end() == n1 {
            self.buf.resize(self.buf.len() + trail, 0.0);
            self.closed = true;
        }
    }

    /// Forgets the values below `idx` (in steps large enough that the move of what stays
    /// costs less than computing it did).
    fn drop_below(&mut self, idx: i64) {
        let k = (idx - self.base).clamp(0, self.buf.len() as i64) as usize;
        if k >= 4096 && 2 * k >= self.buf.len() {
            self.buf.drain(..k);
            self.base += k as i64;
        }
    }
}

/// Taps `(offset, weight)` of a FIR on a line, as [`crate::compensate::fir`] takes them:
/// offsets from the lowest, which is `lo`.
struct Taps {
    taps: Vec<(usize, f64)>,
    lo: i64,
    hi: i64,
}

impl Taps {
    fn new(taps: &[(i64, f64)]) -> Self {
        let lo = taps.iter().map(|t| t.0).min().expect("a tap");
        let hi = taps.iter().map(|t| t.0).max().expect("a tap");
        Taps {
            taps: taps.iter().map(|&(o, c)| ((o - lo) as usize, c)).collect(),
            lo,
            hi,
        }
    }

    /// Appends `n` values `Σ c·src[from + i + o]` (i = 0 .. n) to `out`.
    #[inline]
    fn apply(&self, src: &Line, from: i64, n: usize, out: &mut Vec<f64>) {
        crate::compensate::fir(src.from(from + self.lo), &self.taps, n, out);
    }
}

/// One compensated axis of the rest-exact form: y, the corrections d₀ … d_K and the
/// residuals r₁ … r_K.
struct RestAxis {
    y: Line,
    /// The moment correction m(n) of the profile's acceleration phases (see
    /// [`RestState::moment`]), added to d₀.
    dm: Line,
    d: Vec<Line>,
    r: Vec<Line>,
    /// S * d as taps on d: value at n is Σ c·d[n + o] (the shaper's impulses at
    /// t − tᵢ − Δₐ, each through the Catmull-Rom stencil).
    shape: Taps,
}

/// The rest-exact compensation of one run (docs/rests.md).
struct RestState {
    ramp_s: f64,
    /// y(m + τ) as taps on y: Σ c·y[m + o].
    ahead: Taps,
    /// Zeros stored after n_end of every line (and as many before index 0 as taps
    /// reach back): the farthest any tap reaches ahead.
    trail: usize,
    /// The window w(mT).
    w: Line,
    /// The moment correction's window, rising over `moment_ramp_s` (0: no moment
    /// correction).
    w_moment: Line,
    moment_ramp_s: f64,
    /// The rest intervals of the run not yet behind the window (local time, in order):
    /// the start (−∞, 0], stops, pauses, and once the run has ended [end, ∞).
    rests: VecDeque<(f64, f64)>,
    axes: [Option<RestAxis>; 3],
    /// First index of y not yet computed (the base of the forward outputs).
    y_from: usize,
    /// Per axis, the second central moment about τ of its shaping, Σ aᵢ(tᵢ + Δₐ − τ)², s².
    var_s2: [f64; 3],
    /// Whether each axis is compensated.
    compensated: [bool; 3],
    /// Cursor of the moment correction's piece lookups.
    moment_cursor: QueryCursor,
    /// The last moment correction computed: (global piece index, acceleration's bits),
    /// and the correction.
    moment_memo: Option<((usize, u64), [f64; 3])>,
    /// Scratch: the moment corrections of one batch of samples.
    moments: Vec<[f64; 3]>,
    /// y has been computed up to the run's end.
    y_done: bool,
    /// Scratch for one stage's outputs.
    tmp: Vec<f64>,
}

impl RestState {
    fn new(r: RestExact, shaping: &AxisShaping, compensated: [bool; 3], period_s: f64) -> Self {
        let stencil = |u: f64| -> [(i64, f64); 4] {
            let k = u.floor();
            let w = catmull_rom(u - k);
            let k = k as i64;
            std::array::from_fn(|j| (k - 1 + j as i64, w[j]))
        };
        let ahead = Taps::new(&stencil(shaping.tau_s / period_s));
        let axes: [Option<RestAxis>; 3] = std::array::from_fn(|a| {
            compensated[a].then(|| {
                let sh = &shaping.shapers[a];
                let mut shape: Vec<(i64, f64)> = Vec::new();
                for (amp, ti) in sh.amplitudes.iter().zip(&sh.times_s) {
                    for (o, c) in stencil(-(ti + shaping.delays_s[a]) / period_s) {
                        match shape.iter_mut().find(|t| t.0 == o) {
                            Some(t) => t.1 += amp * c,
                            None => shape.push((o, amp * c)),
                        }
                    }
                }
                shape.sort_by_key(|t| t.0);
                RestAxis {
                    y: Line::new(0),
                    dm: Line::new(0),
                    d: Vec::new(),
                    r: Vec::new(),
                    shape: Taps::new(&shape),
                }
            })
        });
        let (mut lo, mut hi) = (ahead.lo.min(0), ahead.hi.max(0));
        for ax in axes.iter().flatten() {
            lo = lo.min(ax.shape.lo);
            hi = hi.max(ax.shape.hi);
        }
        let (lead, trail) = ((-lo) as usize, hi as usize + 1);
        let axes = axes.map(|ax| {
            ax.map(|mut ax| {
                ax.y = Line::new(lead);
                ax.dm = Line::new(lead);
                ax.d = (0..=r.iterations).map(|_| Line::new(lead)).collect();
                ax.r = (0..r.iterations).map(|_| Line::new(lead)).collect();
                ax
            })
        });
        RestState {
            ramp_s: r.ramp_s,
            ahead,
            trail,
            w: Line::new(lead),
            w_moment: Line::new(lead),
            moment_ramp_s: r.moment_ramp_s,
            rests: VecDeque::from([(f64::NEG_INFINITY, 0.0)]),
            axes,
            y_from: 0,
            y_done: false,
            tmp: Vec::new(),
            var_s2: std::array::from_fn(|a| {
                let sh = &shaping.shapers[a];
                sh.amplitudes
                    .iter()
                    .zip(&sh.times_s)
                    .map(|(amp, ti)| amp * (ti + shaping.delays_s[a] - shaping.tau_s).powi(2))
                    .sum()
            }),
            compensated,
            moment_cursor: QueryCursor::default(),
            moment_memo: None,
            moments: Vec::new(),
        }
    }

    /// The moment correction at a time where the profile accelerates at `accel_mm_s2`
    /// along the unit direction `dir`. Inside a phase of constant acceleration the shaped
    /// axis is exactly p(t − τ) + ½·Vₐ·p̈ₐ (Vₐ its shaping's second central moment about
    /// τ), so the axes' different moments put the command off a straight line by
    /// ½·(Vₐ − V̄)·p̈ₐ, V̄ = Σ uₐ²·Vₐ: a correction normal to the direction of motion. It
    /// has no component along the path, so it never carries the command past a rest, and
    /// it is zero at rest (no acceleration). Zero where an uncompensated axis moves.
    fn moment(&self, dir: [f64; 3], accel_mm_s2: f64) -> [f64; 3] {
        if accel_mm_s2 == 0.0 || (0..3).any(|a| dir[a] != 0.0 && !self.compensated[a]) {
            return [0.0; 3];
        }
        let vbar: f64 = (0..3).map(|a| dir[a] * dir[a] * self.var_s2[a]).sum();
        std::array::from_fn(|a| -0.5 * (self.var_s2[a] - vbar) * accel_mm_s2 * dir[a])
    }

    /// Adds a rest interval of the run's profile (in time order).
    fn rest(&mut self, from_s: f64, to_s: f64) {
        self.rests.push_back((from_s, to_s));
    }

    /// w and the moment correction's window w_m at t (nondecreasing from call to call):
    /// smootherstops of the distance to the nearest rest over `ramp_s` and
    /// `moment_ramp_s`; and whether that distance is a whole ramp or more (w is then 1).
    fn window(&mut self, t: f64) -> (f64, f64, bool) {
        // A rest that has started by t is nearer than any before it.
        while self.rests.len() >= 2 && self.rests[1].0 <= t {
            self.rests.pop_front();
        }
        let dist = |&(a, b): &(f64, f64)| {
            if t < a {
                a - t
            } else if t > b {
                t - b
            } else {
                0.0
            }
        };
        let r = self
            .rests
            .iter()
            .take(2)
            .map(dist)
            .fold(f64::INFINITY, f64::min);
        let wm = if self.moment_ramp_s > 0.0 {
            rest_window(r, self.moment_ramp_s)
        } else {
            0.0
        };
        (rest_window(r, self.ramp_s), wm, r / self.ramp_s >= 1.0)
    }

    /// Runs every stage as far as its inputs allow: the window up to `w_to` (exclusive),
    /// all up to `n_end`.
    #[inline(never)]
    fn advance(&mut self, w_to: usize, n_end: usize, period_s: f64) {
        // n_end + 1 as a line index (far beyond any index while the run goes on).
        let n1 = i64::try_from(n_end).map_or(i64::MAX / 4, |n| (n + 1).min(i64::MAX / 4));
        let w_to = i64::try_from(w_to).map_or(n1, |w| w.min(n1));
        while self.w.end() < w_to {
            let m = self.w.end();
            let (w, wm, far) = self.window(m as f64 * period_s);
            self.w.buf.push(w);
            self.w_moment.buf.push(wm);
            if far {
                // The distance to the last rest only grows, so w stays 1 (exactly, as
                // `window` would give) while the next rest is a ramp or more ahead.
                let next = self.rests.get(1).map(|r| r.0);
                while self.w.end() < w_to {
                    let t = self.w.end() as f64 * period_s;
                    if let Some(a) = next {
                        if !(t < a && (a - t) / self.ramp_s >= 1.0) {
                            break;
                        }
                    }
                    self.w.buf.push(1.0);
                    // (1 − w)·w_m is 0 whatever w_m is.
                    self.w_moment.buf.push(1.0);
                }
            }
        }
        let (ahead, trail, w, wml) = (&self.ahead, self.trail, &self.w, &self.w_moment);
        // Appends the FIR of `src` over `from .. to` to `out` (whose end is `from`) and
        // returns where in `out.buf` it starts (its end when `to <= from`).
        let fir = |out: &'_ mut Line, taps: &Taps, src: &Line, to: i64| -> usize {
            let from = out.end();
            if to <= from {
                return out.buf.len();
            }
            let start = out.buf.len();
            taps.apply(src, from, (to - from) as usize, &mut out.buf);
            start
        };
        for ax in self.axes.iter_mut().flatten() {
            ax.y.close_at(n1, trail);
            // d₀(m) = w(m)·y(m + τ) + (1 − w(m))·w_m(m)·m(m)
            let d0 = &mut ax.d[0];
            let from = d0.end();
            let to = n1.min(w.end()).min(ax.y.end() - ahead.hi).min(ax.dm.end());
            let start = fir(d0, ahead, &ax.y, to);
            let new = &mut d0.buf[start..];
            for (((v, &w), &wm), &m) in new
                .iter_mut()
                .zip(w.from(from))
                .zip(wml.from(from))
                .zip(ax.dm.from(from))
            {
                *v = *v * w + (1.0 - w) * wm * m;
            }
            d0.close_at(n1, trail);
            ax.dm.drop_below(d0.end());
            for k in 0..ax.r.len() {
                // r(n) = y(n) − (S * d_k)(n)
                let (dk, rest) = ax.d.split_at_mut(k + 1);
                let (dk, dn) = (&dk[k], &mut rest[0]);
                let r = &mut ax.r[k];
                let from = r.end();
                let to = n1.min(ax.y.end()).min(dk.end() - ax.shape.hi);
                let start = fir(r, &ax.shape, dk, to);
                for (v, &y) in r.buf[start..].iter_mut().zip(ax.y.from(from)) {
                    *v = y - *v;
                }
                r.close_at(n1, trail);
                // d_{k+1}(m) = d_k(m) + w(m)·r(m + τ)
                let from = dn.end();
                let to = n1.min(dk.end()).min(w.end()).min(r.end() - ahead.hi);
                let start = fir(dn, ahead, r, to);
                let new = &mut dn.buf[start..];
                for ((v, &d), &w) in new.iter_mut().zip(dk.from(from)).zip(w.from(from)) {
                    *v = d + w * *v;
                }
                dn.close_at(n1, trail);
            }
        }
        // What the stages still need.
        let mut w_need = i64::MAX;
        for ax in self.axes.iter_mut().flatten() {
            let mut y_need = ax.d[0].end() + ahead.lo;
            for k in 0..ax.r.len() {
                y_need = y_need.min(ax.r[k].end());
                let need = ax.d[k + 1].end().min(ax.r[k].end() + ax.shape.lo);
                ax.d[k].drop_below(need);
                let next = ax.d[k + 1].end() + ahead.lo;
                ax.r[k].drop_below(next);
            }
            ax.y.drop_below(y_need);
            for d in &ax.d {
                w_need = w_need.min(d.end());
            }
        }
        self.w.drop_below(w_need);
        self.w_moment.drop_below(w_need);
    }

    /// Rows from `n` on whose correction is ready on every axis: up to this index
    /// (exclusive).
    fn rows_ready(&self) -> i64 {
        self.axes
            .iter()
            .flatten()
            .map(|ax| ax.d.last().expect("d_K").end() - ax.shape.hi)
            .min()
            .unwrap_or(i64::MAX)
    }

    /// Adds the shaped correction S * d_K at rows `n .. n + rows.len()` to `rows`, and
    /// forgets what no later row needs.
    fn correct(&mut self, n: usize, rows: &mut [[f64; 3]]) {
        let tmp = &mut self.tmp;
        for (a, ax) in self.axes.iter_mut().enumerate() {
            if let Some(ax) = ax {
                let d = ax.d.last_mut().expect("d_K");
                tmp.clear();
                ax.shape.apply(d, n as i64, rows.len(), tmp);
                for (row, &v) in rows.iter_mut().zip(tmp.iter()) {
                    row[a] += v;
                }
                d.drop_below((n + rows.len()) as i64 + ax.shape.lo);
            }
        }
    }
}

impl<'s> RunRender<'s> {
    /// The run's motion time so far (to the end of its last block, pauses included), s:
    /// the same sum as the in-memory run's `end_s`.
    pub fn motion_s(&self) -> f64 {
        self.end_s
    }

    /// The run's clock after the blocks pushed so far (the end of the last one), s.
    pub fn clock_s(&self) -> f64 {
        self.t
    }

    pub fn new(
        shaping: &'s AxisShaping,
        filter: Option<&'s Butterworth>,
        period_s: f64,
        overlap: usize,
    ) -> Self {
        let filter = filter.filter(|_| shaping.is_shaped());
        let mut queries: Vec<(f64, f64, QueryCursor)> = Vec::new();
        let mut query = |ti: f64, shift: f64| {
            let same = |q: &(f64, f64, QueryCursor)| {
                q.0.to_bits() == ti.to_bits() && q.1.to_bits() == shift.to_bits()
            };
            match queries.iter().position(same) {
                Some(k) => k,
                None => {
                    queries.push((ti, shift, QueryCursor::default()));
                    queries.len() - 1
                }
            }
        };
        let terms = std::array::from_fn(|a| {
            let sh = &shaping.shapers[a];
            (0..sh.len())
                .map(|i| (sh.amplitudes[i], query(sh.times_s[i], shaping.delays_s[a])))
                .collect()
        });
        // t − 0 − τ is t − τ exactly.
        let tau_query = query(0.0, shaping.tau_s);
        let mut masks = vec![0u8; queries.len()];
        for (a, axis_terms) in terms.iter().enumerate() {
            for &(_, q) in axis_terms {
                masks[q] |= 1 << a;
            }
            if filter.is_some() && shaping.compensated[a] {
                masks[tau_query] |= 1 << a;
            }
        }
        RunRender {
            shaping,
            filter,
            period_s,
            overlap,
            pieces: Vec::new(),
            front: 0,
            count: 0,
            t: 0.0,
            start_mm: [0.0; 3],
            end_mm: [0.0; 3],
            ended: false,
            end_s: f64::INFINITY,
            n_end: usize::MAX,
            queries,
            terms,
            masks,
            tau_query,
            n_next: 0,
            // A chunk and its overlap, so that the buffers do not grow while a run is
            // rendered.
            shaped: VecDeque::with_capacity(CHUNK + overlap + 2 * BATCH),
            from: 0,
            comp: std::array::from_fn(|a| {
                (filter.is_some() && shaping.compensated[a]).then(|| AxisComp {
                    fwd: VecDeque::with_capacity(CHUNK + overlap + 2 * BATCH),
                    state: vec![[0.0; 2]; filter.map_or(0, |f| f.sections.len())],
                    total: None,
                })
            }),
            cols: Vec::new(),
            kept: [Vec::new(), Vec::new()],
            first: None,
            done: false,
            rest: filter.and_then(|f| f.rests).map(|r| {
                let compensated = std::array::from_fn(|a| shaping.compensated[a]);
                RestState::new(r, shaping, compensated, period_s)
            }),
        }
    }

    /// Adds the run's next block with its profile; `pause_s` is held before it (0 for the
    /// run's first block).
    pub fn push(&mut self, block: Block, phases: Phases, pause_s: f64) {
        let arrived_s = self.t;
        if self.count == 0 {
            self.start_mm = block.start_mm;
        } else {
            self.t += pause_s;
        }
        let start_s = self.t;
        self.t += phases.duration();
        if let Some(rs) = self.rest.as_mut() {
            // The rests of the profile: a pause or a start from standstill inside the run,
            // a block that ends at standstill (a stop, a reversal, a G61 corner).
            if self.count > 0 && (pause_s > 0.0 || phases.v_in == 0.0) {
                rs.rest(arrived_s, start_s);
            }
            if phases.v_out == 0.0 {
                rs.rest(self.t, self.t);
            }
        }
        self.end_mm = block.end_mm;
        self.pieces
            .push(Piece::new(&block, &phases, start_s, self.t));
        self.count += 1;
    }

    /// No more blocks: the run ends at its last block's end.
    pub fn end(&mut self) {
        self.ended = true;
        self.end_s = self.t;
        if let Some(rs) = self.rest.as_mut() {
            rs.rest(self.end_s, f64::INFINITY);
        }
        // One sample past the ceiling, so rounding of n·T cannot leave an axis short of
        // the end.
        self.n_end = ((self.end_s + self.shaping.settle_s()) / self.period_s).ceil() as usize + 1;
    }

    /// The piece `Run::coordinate`'s search lands on for `t` (0 < t < the run's end),
    /// through `cursor`: the last piece starting at or before `t` (the search's result
    /// does not depend on where it starts). Returns the piece and the time up to which
    /// later (larger) times stay on it.
    #[inline(always)]
    fn locate(&self, t: f64, cursor: &mut QueryCursor) -> (usize, f64) {
        if !(t >= cursor.lo && t < cursor.hi) {
            let pieces = &self.pieces[..];
            let last = pieces.len() - 1;
            let mut b = cursor.piece.min(last);
            while b < last && t >= pieces[b + 1].start_s {
                b += 1;
            }
            while b > 0 && t < pieces[b].start_s {
                b -= 1;
            }
            // [lo, hi): the times at which the search from b stays at b (b's start up to
            // the next piece's start, or up to b's end while b is the last piece known).
            cursor.piece = b;
            cursor.lo = if b == 0 {
                f64::NEG_INFINITY
            } else {
                pieces[b].start_s
            };
            cursor.hi = if b < last {
                pieces[b + 1].start_s
            } else {
                pieces[b].end_s
            };
        }
        (cursor.piece, cursor.hi)
    }

    /// Run::coordinate at the times `ts` (nondecreasing) for the axes in `mask`, written
    /// to `cols[a][..ts.len()]`; the other axes' columns are left as they are.
    #[inline(never)]
    fn positions(&self, ts: &[f64], cursor: &mut QueryCursor, mask: u8, cols: [&mut [f64]; 3]) {
        match mask {
            1 => self.positions_for::<1>(ts, cursor, cols),
            2 => self.positions_for::<2>(ts, cursor, cols),
            3 => self.positions_for::<3>(ts, cursor, cols),
            4 => self.positions_for::<4>(ts, cursor, cols),
            5 => self.positions_for::<5>(ts, cursor, cols),
            6 => self.positions_for::<6>(ts, cursor, cols),
            7 => self.positions_for::<7>(ts, cursor, cols),
            _ => {}
        }
    }

    /// [`RunRender::positions`] for the axes in `MASK`. The same arithmetic per sample as
    /// one lookup at a time: times at or before 0 give the run's start, at or after its
    /// end the run's end, and the rest are cut into stretches that fall on one piece, so
    /// the lookup and the checks against the run's ends run once per stretch.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn positions_for<const MASK: u8>(
        &self,
        ts: &[f64],
        cursor: &mut QueryCursor,
        cols: [&mut [f64]; 3],
    ) {
        let n = ts.len();
        // Every column exactly n long: no bounds check per store.
        let mut cols = cols.map(|c| &mut c[..n]);
        let fill = |cols: &mut [&mut [f64]; 3], from: usize, to: usize, p: &[f64; 3]| {
            for a in 0..3 {
                if MASK & (1 << a) != 0 {
                    cols[a][from..to].fill(p[a]);
                }
            }
        };
        let lead = ts.partition_point(|&t| t <= 0.0);
        fill(&mut cols, 0, lead, &self.start_mm);
        let mut i = lead;
        while i < n {
            let t = ts[i];
            if t >= self.end_s {
                fill(&mut cols, i, n, &self.end_mm);
                break;
            }
            let (b, hi) = self.locate(t, cursor);
            // Later times below both stay on piece b and before the run's end.
            let bound = hi.min(self.end_s);
            let p = &self.pieces[b];
            // The stretch i .. j (t < bound) cut by distance_at's branches (each true on
            // a prefix: τ only grows), each filled by its own formula; one scan over the
            // stretch finds them all (ts[i] < bound: `locate`'s interval and the test
            // above).
            let (ph, t0) = (&p.phases, p.start_s);
            let k0 = prefix(ts, i, |t| t < bound && t - t0 <= 0.0);
            let k1 = prefix(ts, k0, |t| t < bound && ph.accelerating(t - t0));
            let k2 = prefix(ts, k1, |t| t < bound && ph.cruising(t - t0));
            let k3 = prefix(ts, k2, |t| t < bound && t - t0 < p.duration_s);
            let j = prefix(ts, k3, |t| t < bound);
            let (st, [k0, k1, k2, k3]) = (&ts[i..j], [k0, k1, k2, k3].map(|k| k - i));
            let (h, tt) = (0.5 * ph.accel, self.period_s);
            Self::fill_piece::<MASK>(p, &st[..k0], &mut cols, i, |_| 0.0, |_| (0.0, 0.0));
            Self::fill_piece::<MASK>(
                p,
                &st[k0..k1],
                &mut cols,
                i + k0,
                |tau| ph.distance_accelerating(tau),
                |tau| (tt * (ph.v_in + h * (2.0 * tau + tt)), 2.0 * h * tt * tt),
            );
            Self::fill_piece::<MASK>(
                p,
                &st[k1..k2],
                &mut cols,
                i + k1,
                |tau| ph.distance_cruising(tau),
                |_| (tt * ph.v_peak, 0.0),
            );
            let dec = |tau: f64| ph.distance_decelerating(tau);
            Self::fill_piece::<MASK>(p, &st[k2..k3], &mut cols, i + k2, dec, |tau| {
                let td = (tau - ph.t_acc) - ph.t_cruise;
                (tt * (ph.v_peak - h * (2.0 * td + tt)), -2.0 * h * tt * tt)
            });
            Self::fill_piece::<MASK>(p, &st[k3..], &mut cols, i + k3, dec, |_| (0.0, 0.0));
            i = j;
        }
    }

    /// Run::coordinate on piece `p` at the times `ts` (one period apart), written to the
    /// columns of `MASK` from index `from` on, with `s_of` the branch of
    /// [`Phases::distance_at`] that holds at all of them and `steps` its first and second
    /// forward differences over a period at τ.
    ///
    /// The first and the last sample are computed exactly (the clamp, and the end point
    /// at or past the piece's end, as `Run::coordinate`); those between by forward
    /// differences of the position from the first, exact for the quadratic up to rounding.
    /// A stretch is at most a batch (k ≤ 255 steps), so the drift from the exact value is
    /// at most k·ε·|x| + k²·ε·|Δx| + max|Δt|·v (ε = 2⁻⁵³; Δt the rounding of the sample
    /// times n·T − tᵢ − Δ, which the steps take as exactly T): below 1e-10 mm for
    /// coordinates under 10 m and runs under 10⁴ s.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn fill_piece<const MASK: u8>(
        p: &Piece,
        ts: &[f64],
        cols: &mut [&mut [f64]; 3],
        from: usize,
        s_of: impl Fn(f64) -> f64,
        steps: impl Fn(f64) -> (f64, f64),
    ) {
        let n = ts.len();
        if n == 0 {
            return;
        }
        let [c0, c1, c2] = cols;
        let out = [
            &mut c0[from..from + n],
            &mut c1[from..from + n],
            &mut c2[from..from + n],
        ];
        let exact = |t: f64| -> Option<f64> {
            let tau = t - p.start_s;
            let s = p.phases.clamp_distance(s_of(tau));
            (!(tau >= p.duration_s || s >= p.length_mm)).then(|| s / p.length_mm)
        };
        let put = |out: &mut [&mut [f64]; 3], k: usize, f: Option<f64>| {
            for a in 0..3 {
                if MASK & (1 << a) != 0 {
                    out[a][k] = match f {
                        None => p.end_mm[a],
                        Some(f) => p.start_mm[a] + p.span_mm[a] * f,
                    };
                }
            }
        };
        let mut out = out;
        let first = exact(ts[0]);
        put(&mut out, 0, first);
        if n == 1 {
            return;
        }
        put(&mut out, n - 1, exact(ts[n - 1]));
        if first.is_none() {
            for k in 1..n - 1 {
                put(&mut out, k, exact(ts[k]));
            }
            return;
        }
        let (ds, dds) = steps(ts[0] - p.start_s);
        for a in 0..3 {
            if MASK & (1 << a) != 0 {
                let scale = p.span_mm[a] / p.length_mm;
                let (mut x, mut dx, ddx) = (out[a][0], scale * ds, scale * dds);
                for v in &mut out[a][1..n - 1] {
                    x += dx;
                    dx += ddx;
                    *v = x;
                }
            }
        }
    }

    /// The two compensated axes, when there are exactly two (the common case: X and Y
    /// of a 2-axis machine); their filter passes then run together.
    fn pair(&self) -> Option<[usize; 2]> {
        let mut axes = (0..3).filter(|&a| self.comp[a].is_some());
        match (axes.next(), axes.next(), axes.next()) {
            (Some(a0), Some(a1), None) => Some([a0, a1]),
            _ => None,
        }
    }

    /// Computes the shaped samples (and forward-filtered distortion) the known blocks
    /// allow, up to [`HELD`] not yet written; returns whether it stopped there (more can
    /// be computed once rows are written).
    #[allow(clippy::needless_range_loop)]
    fn advance(&mut self) -> bool {
        if self.count == 0 {
            return false;
        }
        let mut capped = false;
        let known_end = self.pieces.last().map_or(0.0, |p| p.end_s);
        if !self.ended && (self.n_next + BATCH) as f64 * self.period_s >= known_end {
            // Less than a batch of samples known: wait for more blocks (the same rows, in
            // fewer and larger steps).
            return false;
        }
        let nq = self.queries.len();
        let tau_query = self.tau_query;
        let masks = std::mem::take(&mut self.masks);
        let terms = std::mem::take(&mut self.terms);
        // Samples in batches: per query a column of positions for the axes that read
        // it, then per axis the impulse terms in the shaper's order (the same sums as
        // one sample at a time), then the forward filter over the batch.
        let period = self.period_s;
        let mut cols = std::mem::take(&mut self.cols);
        // Per query and axis a column, then the pair's filter inputs and outputs.
        cols.resize((nq * 3 + 4) * BATCH, 0.0);
        let pair = self.pair();
        let mut dist = [0.0f64; BATCH];
        let mut rows = [[0.0f64; 3]; BATCH];
        let mut times = [0.0f64; BATCH];
        let mut tqs = [0.0f64; BATCH];
        loop {
            let n0 = self.n_next;
            if n0 - self.from >= HELD + self.overlap {
                capped = true;
                break;
            }
            let n1 = batch_end(n0, self.ended.then_some(self.n_end), period, known_end);
            let len = n1 - n0;
            if len == 0 {
                break;
            }
            for (i, t) in times[..len].iter_mut().enumerate() {
                *t = (n0 + i) as f64 * period;
            }
            if self.rest.is_some() {
                self.push_moments(&times[..len]);
            }
            for q in 0..nq {
                let (ti, shift, mut cur) = self.queries[q];
                let mask = masks[q];
                if mask == 0 {
                    continue;
                }
                let (cx, rest) = cols[q * 3 * BATCH..][..3 * BATCH].split_at_mut(BATCH);
                let (cy, cz) = rest.split_at_mut(BATCH);
                for (tq, &t) in tqs[..len].iter_mut().zip(&times[..len]) {
                    *tq = t - ti - shift;
                }
                self.positions(
                    &tqs[..len],
                    &mut cur,
                    mask,
                    [&mut cx[..len], &mut cy[..len], &mut cz[..len]],
                );
                self.queries[q].2 = cur;
            }
            for a in 0..3 {
                let origin = self.start_mm[a];
                let acc = &mut dist[..len];
                acc.fill(0.0);
                for &(amp, q) in &terms[a] {
                    let col = &cols[(q * 3 + a) * BATCH..][..len];
                    for (s, &p) in acc.iter_mut().zip(col) {
                        *s += amp * (p - origin);
                    }
                }
                for (row, &s) in rows[..len].iter_mut().zip(acc.iter()) {
                    row[a] = origin + s;
                }
            }
            if n0 == 0 {
                rows[0] = self.start_mm;
            }
            if self.ended && n1 == self.n_end + 1 {
                rows[len - 1] = self.end_mm;
            }
            if let (Some(f), Some([a0, a1])) = (self.filter, pair) {
                // Both distortions in one pass of the cascade.
                // Inputs and outputs in the scratch past the columns (not zeroed per batch).
                let (cols, scratch) = cols.split_at_mut(nq * 3 * BATCH);
                let (d, y) = scratch.split_at_mut(2 * BATCH);
                let (da, db) = d.split_at_mut(BATCH);
                let (ya, yb) = y.split_at_mut(BATCH);
                for (d, a) in [&mut da[..len], &mut db[..len]].into_iter().zip([a0, a1]) {
                    let col = &cols[(tau_query * 3 + a) * BATCH..][..len];
                    for ((d, &p), row) in d.iter_mut().zip(col).zip(&rows[..len]) {
                        *d = p - row[a];
                    }
                }
                let (lo, hi) = self.comp.split_at_mut(a1);
                let (ca, cb) = (lo[a0].as_mut().unwrap(), hi[0].as_mut().unwrap());
                f.run_pair(
                    [&da[..len], &db[..len]],
                    [&mut ca.state, &mut cb.state],
                    [&mut ya[..len], &mut yb[..len]],
                    false,
                );
                ca.fwd.extend(&ya[..len]);
                cb.fwd.extend(&yb[..len]);
            } else if let Some(f) = self.filter {
                for a in 0..3 {
                    let Some(c) = self.comp[a].as_mut() else {
                        continue;
                    };
                    let col = &cols[(tau_query * 3 + a) * BATCH..][..len];
                    let xs = col.iter().zip(&rows[..len]).map(|(&p, row)| p - row[a]);
                    let fwd = &mut c.fwd;
                    f.run(xs, &mut c.state, |y| fwd.push_back(y));
                }
            }
            self.shaped.extend(&rows[..len]);
            self.n_next = n1;
        }
        self.cols = cols;
        self.masks = masks;
        self.terms = terms;
        // The run's end: the forward pass runs on into zero padding until settled.
        if self.ended && self.n_next > self.n_end {
            if let Some(f) = self.filter {
                let need = f.settle_run();
                for c in self.comp.iter_mut().flatten() {
                    if c.total.is_some() {
                        continue;
                    }
                    let len = self.n_end + 1;
                    let limit = len + 10_000 * need;
                    let mut total = len;
                    let mut quiet = 0;
                    while quiet < need && total < limit {
                        let y = f.step(0.0, &mut c.state);
                        quiet = if y.abs() < SETTLED_MM { quiet + 1 } else { 0 };
                        c.fwd.push_back(y);
                        total += 1;
                    }
                    c.total = Some(total);
                }
            }
        }
        // Blocks no later sample can reach.
        let t_min =
            self.n_next as f64 * self.period_s - self.shaping.settle_s() - self.shaping.tau_s - 1.0;
        let old = self.pieces.partition_point(|p| p.end_s < t_min);
        let old = old.min(self.pieces.len() - 1);
        if old > 1024 && old * 2 > self.pieces.len() {
            self.pieces.drain(..old);
            self.front += old;
            for q in &mut self.queries {
                q.2.piece = q.2.piece.saturating_sub(old);
                // The cached interval may have been the first piece's (lo = −∞).
                q.2.lo = f64::INFINITY;
            }
            if let Some(rs) = self.rest.as_mut() {
                rs.moment_cursor = QueryCursor::default();
            }
        }
        capped
    }

    /// The rest-exact form's moment correction ([`RestState::moment`]) at the profile
    /// times `ts` (the next samples, in order).
    fn push_moments(&mut self, ts: &[f64]) {
        let mut rs = self.rest.take().expect("rest-exact form");
        let mut cursor = rs.moment_cursor;
        let mut memo = rs.moment_memo;
        // The corrections at all of `ts`, then each axis's column of them appended at once.
        let mut ms = std::mem::take(&mut rs.moments);
        ms.clear();
        let on = rs.moment_ramp_s > 0.0;
        ms.extend(ts.iter().map(|&t| {
            if !(on && t > 0.0 && t < self.t) {
                return [0.0; 3];
            }
            let (b, _) = self.locate(t, &mut cursor);
            let p = &self.pieces[b];
            let accel = p.phases.accel_at(t - p.start_s);
            // The correction depends on the piece and its phase's acceleration only:
            // computed once for each.
            let key = (self.front + b, accel.to_bits());
            match memo {
                Some((k, m)) if k == key => m,
                _ => {
                    let dir = std::array::from_fn(|a| p.span_mm[a] / p.length_mm);
                    let m = rs.moment(dir, accel);
                    memo = Some((key, m));
                    m
                }
            }
        }));
        for (a, ax) in rs.axes.iter_mut().enumerate() {
            if let Some(ax) = ax {
                ax.dm.buf.extend(ms.iter().map(|m| m[a]));
            }
        }
        rs.moments = ms;
        rs.moment_cursor = cursor;
        rs.moment_memo = memo;
        self.rest = Some(rs);
    }

    /// Backward pass over forward outputs `from .. stop` (indices in input terms) from
    /// zero state; returns the outputs for `from .. keep_to` and, when `lead_in`, the
    /// outputs run on into zero padding before `from` (nearest first).
    fn backward(
        f: &Butterworth,
        c: &AxisComp,
        base: usize,
        from: usize,
        keep_to: usize,
        stop: usize,
        lead_in: bool,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut state = vec![[0.0f64; 2]; f.sections.len()];
        let mut kept = vec![0.0; keep_to - from];
        let (fwd, _) = c.fwd.as_slices();
        debug_assert_eq!(fwd.len(), c.fwd.len());
        f.run(
            fwd[keep_to - base..stop - base].iter().rev().copied(),
            &mut state,
            |_| {},
        );
        let xs = fwd[from - base..keep_to - base].iter().rev().copied();
        let mut slots = kept.iter_mut().rev();
        f.run(xs, &mut state, |y| *slots.next().unwrap() = y);
        let mut lead = Vec::new();
        if lead_in {
            let need = f.settle_run();
            let limit = stop + 10_000 * need;
            let mut count = stop;
            let mut quiet = 0;
            while quiet < need && count < limit {
                let y = f.step(0.0, &mut state);
                quiet = if y.abs() < SETTLED_MM { quiet + 1 } else { 0 };
                lead.push(y);
                count += 1;
            }
        }
        (kept, lead)
    }

    /// The backward pass of a whole chunk of the pair's axes: their forward outputs
    /// `0 .. k + overlap` (from the front of `fwd`) taken backwards from zero state, the
    /// outputs for `0 .. k` in `self.kept[..][..k]` (the same arithmetic as
    /// [`RunRender::backward`] on each axis).
    fn backward_pair(&mut self, f: &Butterworth, [a0, a1]: [usize; 2], k: usize) {
        let stop = k + self.overlap;
        for a in [a0, a1] {
            self.comp[a]
                .as_mut()
                .expect("compensated")
                .fwd
                .make_contiguous();
        }
        let (fa, fb) = (
            self.comp[a0]
                .as_ref()
                .expect("compensated")
                .fwd
                .as_slices()
                .0,
            self.comp[a1]
                .as_ref()
                .expect("compensated")
                .fwd
                .as_slices()
                .0,
        );
        let [ka, kb] = &mut self.kept;
        ka.resize(stop, 0.0);
        kb.resize(stop, 0.0);
        let mut sa = vec![[0.0f64; 2]; f.sections.len()];
        let mut sb = sa.clone();
        f.run_pair(
            [&fa[k..stop], &fb[k..stop]],
            [&mut sa, &mut sb],
            [&mut ka[k..stop], &mut kb[k..stop]],
            true,
        );
        f.run_pair(
            [&fa[..k], &fb[..k]],
            [&mut sa, &mut sb],
            [&mut ka[..k], &mut kb[..k]],
            true,
        );
    }

    /// Rows that are final now, appended to `out`: the first call that returns rows sets
    /// [`RunRender::first`]. Returns whether more rows may be ready at once (call again);
    /// once it returns false after [`RunRender::end`], the run is done.
    pub fn drain(&mut self, out: &mut Vec<[f64; 3]>) -> bool {
        let capped = self.advance();
        self.write(out);
        capped
    }

    /// [`RunRender::write`] for the rest-exact form: the chunks of y that are final go
    /// into the stages, and the rows whose correction is ready come out, from local
    /// index 0 to n_end like the shaped command's.
    fn write_rests(&mut self, f: &Butterworth, out: &mut Vec<[f64; 3]>) {
        let mut rs = self.rest.take().expect("rest-exact form");
        self.first.get_or_insert(0);
        let finished = self.ended && self.comp.iter().flatten().all(|c| c.total.is_some());
        while !rs.y_done {
            let (keep_to, last) = if finished {
                (usize::MAX, true)
            } else if self.n_next >= rs.y_from + CHUNK + self.overlap {
                (rs.y_from + CHUNK, false)
            } else {
                break;
            };
            if let (false, Some(pair)) = (last, self.pair()) {
                self.backward_pair(f, pair, keep_to - rs.y_from);
                // Past n_end the stages take y as 0.
                let k = keep_to - rs.y_from;
                let take = k.min(self.n_end.saturating_add(1).saturating_sub(rs.y_from));
                for (a, kept) in pair.into_iter().zip(&self.kept) {
                    let ax = rs.axes[a].as_mut().expect("a compensated axis");
                    debug_assert!(ax.y.end() == rs.y_from as i64 || ax.y.closed);
                    ax.y.buf.extend_from_slice(&kept[..take]);
                    self.comp[a].as_mut().expect("compensated").fwd.drain(..k);
                }
                rs.y_from = keep_to;
                continue;
            }
            for (c, ax) in self.comp.iter_mut().zip(rs.axes.iter_mut()) {
                let (Some(c), Some(ax)) = (c.as_mut(), ax.as_mut()) else {
                    continue;
                };
                c.fwd.make_contiguous();
                let (stop, keep) = if last {
                    let total = c.total.expect("finished");
                    (total, total)
                } else {
                    (keep_to + self.overlap, keep_to)
                };
                let (kept, _) = Self::backward(f, c, rs.y_from, rs.y_from, keep, stop, false);
                debug_assert!(ax.y.end() == rs.y_from as i64 || ax.y.closed);
                // Past n_end the stages take y as 0.
                let take = kept
                    .len()
                    .min(self.n_end.saturating_add(1).saturating_sub(rs.y_from));
                ax.y.buf.extend(&kept[..take]);
                if !last {
                    c.fwd.drain(..keep_to - rs.y_from);
                }
            }
            if last {
                rs.y_done = true;
            } else {
                rs.y_from = keep_to;
            }
        }
        let w_to = if self.ended {
            usize::MAX
        } else {
            // w(mT) and w_m(mT) need every rest within their ramps after mT: the blocks
            // known reach t.
            ((self.t - rs.ramp_s.max(rs.moment_ramp_s)) / self.period_s)
                .floor()
                .max(0.0) as usize
        };
        rs.advance(w_to, self.n_end, self.period_s);
        let n1 = i64::try_from(self.n_end).map_or(i64::MAX, |n| n + 1);
        let to = (self.n_next as i64).min(n1).min(rs.rows_ready());
        if to > self.from as i64 {
            let n = self.from;
            let start = out.len();
            let k = to as usize - n;
            let (a, b) = self.shaped.as_slices();
            out.extend_from_slice(&a[..k.min(a.len())]);
            out.extend_from_slice(&b[..k.saturating_sub(a.len())]);
            self.shaped.drain(..k);
            rs.correct(n, &mut out[start..]);
            if n == 0 {
                out[start] = self.start_mm;
            }
            if to as usize > self.n_end {
                *out.last_mut().expect("a row") = self.end_mm;
            }
            self.from = to as usize;
        }
        self.done = self.ended && self.from > self.n_end;
        self.rest = Some(rs);
    }

    /// Writes the rows that are final among those computed.
    fn write(&mut self, out: &mut Vec<[f64; 3]>) {
        let Some(f) = self.filter else {
            // Uncompensated: the shaped rows are the command.
            self.first.get_or_insert(0);
            out.extend(self.shaped.drain(..));
            self.from = self.n_next;
            self.done = self.ended && self.n_next > self.n_end;
            return;
        };
        if self.rest.is_some() {
            return self.write_rests(f, out);
        }
        let finished = self.ended && self.comp.iter().flatten().all(|c| c.total.is_some());
        loop {
            let available = self.n_next;
            let (keep_to, last_chunk) = if finished {
                (usize::MAX, true)
            } else if available >= self.from + CHUNK + self.overlap {
                (self.from + CHUNK, false)
            } else {
                return;
            };
            let lead_in = self.first.is_none();
            for c in self.comp.iter_mut().flatten() {
                c.fwd.make_contiguous();
            }
            self.shaped.make_contiguous();
            if let (false, false, Some([a0, a1])) = (last_chunk, lead_in, self.pair()) {
                // A whole chunk of both axes in one backward pass, added to the rows as
                // they are copied out.
                let k = keep_to - self.from;
                self.backward_pair(f, [a0, a1], k);
                let [ka, kb] = &self.kept;
                let start = out.len();
                out.extend_from_slice(&self.shaped.as_slices().0[..k]);
                for ((row, &va), &vb) in out[start..].iter_mut().zip(&ka[..k]).zip(&kb[..k]) {
                    row[a0] += va;
                    row[a1] += vb;
                }
                self.shaped.drain(..k);
                for c in self.comp.iter_mut().flatten() {
                    c.fwd.drain(..k);
                }
                self.from = keep_to;
                continue;
            }
            let mut ys: [Option<(Vec<f64>, Vec<f64>)>; 3] = [None, None, None];
            let mut lo = 0i64;
            let mut hi = if last_chunk { self.n_end as i64 } else { 0 };
            for (a, slot) in ys.iter_mut().enumerate() {
                let Some(c) = &self.comp[a] else { continue };
                let (stop, keep) = if last_chunk {
                    let total = c.total.unwrap();
                    (total, total)
                } else {
                    (keep_to + self.overlap, keep_to)
                };
                let (kept, lead) = Self::backward(f, c, self.from, self.from, keep, stop, lead_in);
                if lead_in {
                    // y in the in-memory order: padding (farthest first), then the input.
                    if let Some(p) = lead.iter().rposition(|v| v.abs() >= CUT_MM) {
                        lo = lo.min(-(p as i64) - 1);
                    }
                }
                if last_chunk {
                    if let Some(p) = kept.iter().rposition(|v| v.abs() >= CUT_MM) {
                        hi = hi.max((self.from + p) as i64);
                    }
                }
                *slot = Some((kept, lead));
            }
            let first_row = out.len();
            if lead_in {
                let first = lo - 1;
                self.first = Some(first);
                for n in first..0 {
                    let mut row = self.start_mm;
                    for (a, y) in ys.iter().enumerate() {
                        if let Some((_, lead)) = y {
                            let k = (-n - 1) as usize;
                            if k < lead.len() {
                                row[a] += lead[k];
                            }
                        }
                    }
                    out.push(row);
                }
            }
            if !last_chunk {
                // A whole chunk: every row shaped, every kept output present.
                let k = keep_to - self.from;
                let start = out.len();
                out.extend_from_slice(&self.shaped.as_slices().0[..k]);
                for (a, y) in ys.iter().enumerate() {
                    if let Some((kept, _)) = y {
                        for (row, &v) in out[start..].iter_mut().zip(&kept[..k]) {
                            row[a] += v;
                        }
                    }
                }
            } else {
                let end = (hi + 1) as usize;
                for n in self.from..=end.max(self.from) {
                    let mut row = if n < self.from + self.shaped.len() {
                        self.shaped[n - self.from]
                    } else {
                        self.end_mm
                    };
                    for (a, y) in ys.iter().enumerate() {
                        if let Some((kept, _)) = y {
                            if n - self.from < kept.len() {
                                row[a] += kept[n - self.from];
                            }
                        }
                    }
                    out.push(row);
                }
            }
            if lead_in {
                out[first_row] = self.start_mm;
            }
            if last_chunk {
                *out.last_mut().unwrap() = self.end_mm;
                self.done = true;
                self.shaped.clear();
                return;
            }
            // Drop what the next chunks no longer need.
            let k = keep_to - self.from;
            self.shaped.drain(..k);
            for c in self.comp.iter_mut().flatten() {
                c.fwd.drain(..k);
            }
            self.from = keep_to;
        }
    }
}
