//! Distortion compensation (section 4.2): p_out = p̃ + LP(p(t − τ) − p̃(t)), with LP a
//! Butterworth low-pass applied forward then backward (zero phase) on the zero-padded
//! distortion (DESIGN.md, "Distortion compensation"); and its rest-exact form (the
//! default, docs/rests.md): p_out = S * (p + d), d(t) = w(t)·y(t + τ), y = LP(e), with w
//! zero at every rest of the run, so that the command starts, stops and settles with the
//! shaped one.

use crate::machine::{CompensationMethod, Machine};
use crate::shape::AxisShaping;
use std::f64::consts::PI;
use std::mem::MaybeUninit;

/// Outputs below this (mm) count as settled when the filter runs on into the padding;
/// four orders below the 1e-9 mm at which lead-in and tail are cut.
pub const SETTLED_MM: f64 = 1e-13;

/// A digital filter as second-order sections [b0 b1 b2 a0 a1 a2] (a0 = 1), scipy's layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Butterworth {
    pub sections: Vec<[f64; 6]>,
    /// Cutoff and sample rate it was designed for, Hz.
    pub cutoff_hz: f64,
    pub sample_rate_hz: f64,
    /// The rest-exact form, or `None` for the paper's p̃ + LP(e).
    pub rests: Option<RestExact>,
}

/// The rest-exact compensation's settings (machine file `compensation.ramp_s`,
/// `compensation.iterations`; docs/rests.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestExact {
    /// Time over which w rises from 0 at a rest to 1, s.
    pub ramp_s: f64,
    /// Fixed-point steps d ← d + w·(y − S * d)(· + τ).
    pub iterations: usize,
    /// Time over which the moment correction near rests rises from 0, s (0: off).
    pub moment_ramp_s: f64,
}

/// The window w of the rest-exact compensation at a time `r_s` from the nearest rest: 0
/// at the rest, 1 from `ramp_s` on, a smootherstep (6x⁵ − 15x⁴ + 10x³) between, whose
/// first two derivatives vanish at both ends.
pub fn rest_window(r_s: f64, ramp_s: f64) -> f64 {
    let x = (r_s / ramp_s).clamp(0.0, 1.0);
    x * x * x * (x * (6.0 * x - 15.0) + 10.0)
}

/// Catmull-Rom weights of the samples k − 1, k, k + 1, k + 2 for the value at k + f
/// (0 ≤ f < 1): the cubic through p1, p2 with slopes (p2 − p0)/2 and (p3 − p1)/2.
pub fn catmull_rom(f: f64) -> [f64; 4] {
    let f2 = f * f;
    let f3 = f2 * f;
    [
        0.5 * (-f + 2.0 * f2 - f3),
        1.0 + 0.5 * (-5.0 * f2 + 3.0 * f3),
        0.5 * (f + 4.0 * f2 - 3.0 * f3),
        0.5 * (f3 - f2),
    ]
}

type C = (f64, f64);

#[cfg(test)]
fn cmul(a: C, b: C) -> C {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}
fn cdiv(a: C, b: C) -> C {
    let d = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
}

impl Butterworth {
    /// The compensation filter the machine asks for with this shaping, if any.
    pub fn for_machine(machine: &Machine, shaping: &AxisShaping) -> Option<Butterworth> {
        if !machine.compensation.enabled || !shaping.is_shaped() {
            return None;
        }
        let fc = machine.compensation_cutoff_hz()?;
        let c = &machine.compensation;
        let mut f = Butterworth::lowpass(c.order, fc, 1.0 / machine.sample_period_s);
        if c.method == CompensationMethod::Rests {
            f.rests = Some(RestExact {
                ramp_s: c.ramp_s,
                iterations: c.iterations,
                moment_ramp_s: c.moment_ramp_s,
            });
        }
        Some(f)
    }

    /// Low-pass of `order` at `cutoff_hz` for sample rate `fs_hz`: analog prototype poles,
    /// prewarped cutoff ω = 2·fs·tan(π·fc/fs), bilinear transform, the gain in the first
    /// section and the poles nearest the unit circle last (as scipy.signal.butter(...,
    /// output='sos') lays them out).
    pub fn lowpass(order: usize, cutoff_hz: f64, fs_hz: f64) -> Self {
        assert!(order >= 1 && cutoff_hz > 0.0 && cutoff_hz < fs_hz / 2.0);
        let fs2 = 2.0 * fs_hz;
        let wc = fs2 * (PI * cutoff_hz / fs_hz).tan();
        let n = order as f64;
        let mut gain = 1.0;
        // z = (2fs + s) / (2fs − s); the gain picks up wc / (2fs − s) per pole.
        let mut bilinear = |s: C| {
            let den = (fs2 - s.0, -s.1);
            let g = cdiv((wc, 0.0), den);
            gain *= if s.1 == 0.0 {
                g.0
            } else {
                g.0 * g.0 + g.1 * g.1
            };
            cdiv((fs2 + s.0, s.1), den)
        };
        // Upper-half-plane poles of the conjugate pairs, then the real pole of an odd order.
        let mut pairs: Vec<C> = (1..=order / 2)
            .map(|k| {
                let theta = PI * (2.0 * k as f64 + n - 1.0) / (2.0 * n);
                bilinear((wc * theta.cos(), wc * theta.sin()))
            })
            .collect();
        let real = (order % 2 == 1).then(|| bilinear((-wc, 0.0)).0);
        // Farthest from the unit circle first, so the nearest come last.
        pairs.sort_by(|a, b| {
            (1.0 - a.0.hypot(a.1))
                .abs()
                .total_cmp(&(1.0 - b.0.hypot(b.1)).abs())
                .reverse()
        });
        let mut sections = Vec::new();
        if let Some(p) = real {
            sections.push([1.0, 2.0, 1.0, 1.0, -p, 0.0]);
        }
        for p in pairs {
            sections.push([1.0, 2.0, 1.0, 1.0, -2.0 * p.0, p.0 * p.0 + p.1 * p.1]);
        }
        // N zeros at z = −1: an odd order leaves the last section with one (scipy's layout).
        if order % 2 == 1 {
            let last = sections.len() - 1;
            sections[last][..3].copy_from_slice(&[1.0, 1.0, 0.0]);
        }
        for c in &mut sections[0][..3] {
            *c *= gain;
        }
        Butterworth {
            sections,
            cutoff_hz,
            sample_rate_hz: fs_hz,
            rests: None,
        }
    }

    /// Samples over which the impulse response rings at most one cutoff period: the run of
    /// settled outputs that proves the filter has decayed.
    pub fn settle_run(&self) -> usize {
        (2.0 * self.sample_rate_hz / self.cutoff_hz).ceil() as usize + 1
    }

    /// Filters forward then backward from zero state, running on into zero padding at both
    /// ends until the output has settled. Returns `(lead, y)`: `y[i]` belongs to input
    /// index `i − lead`, so `y` starts `lead` samples before `x` and runs past its end.
    pub fn zero_phase(&self, x: &[f64]) -> (usize, Vec<f64>) {
        let forward = self.run_padded(x.iter().copied());
        let mut backward = self.run_padded(forward.iter().rev().copied());
        backward.reverse();
        let lead = backward.len() - forward.len();
        (lead, backward)
    }

    /// One sample through the cascade (transposed direct form II per section).
    #[inline]
    pub fn step(&self, x: f64, state: &mut [[f64; 2]]) -> f64 {
        let mut v = x;
        for (s, c) in state.iter_mut().zip(&self.sections) {
            let y = c[0] * v + s[0];
            s[0] = c[1] * v - c[4] * y + s[1];
            s[1] = c[2] * v - c[5] * y;
            v = y;
        }
        v
    }

    /// [`Butterworth::step`] over every input of `xs` in turn, each output handed to
    /// `out`: the same arithmetic, with the state held in locals for cascades of up to
    /// four sections.
    #[inline]
    pub fn run(&self, xs: impl Iterator<Item = f64>, state: &mut [[f64; 2]], out: impl FnMut(f64)) {
        match self.sections.len() {
            1 => run_n::<1>(&self.sections, xs, state, out),
            2 => run_n::<2>(&self.sections, xs, state, out),
            3 => run_n::<3>(&self.sections, xs, state, out),
            4 => run_n::<4>(&self.sections, xs, state, out),
            _ => {
                let mut out = out;
                for x in xs {
                    out(self.step(x, state));
                }
            }
        }
    }

    /// [`Butterworth::run`] on two inputs at once, each with its own state: `ya[i]` is the
    /// output for `xa[i]` (the same arithmetic as two separate runs; two independent
    /// recurrences in one loop share its overhead and overlap their latencies). With
    /// `rev` the inputs are taken from the last to the first.
    pub(crate) fn run_pair(
        &self,
        x: [&[f64]; 2],
        state: [&mut [[f64; 2]]; 2],
        y: [&mut [f64]; 2],
        rev: bool,
    ) {
        match (self.sections.len(), rev) {
            (1, false) => pair_n::<1, false>(&self.sections, x, state, y),
            (1, true) => pair_n::<1, true>(&self.sections, x, state, y),
            (2, false) => pair_n::<2, false>(&self.sections, x, state, y),
            (2, true) => pair_n::<2, true>(&self.sections, x, state, y),
            (3, false) => pair_n::<3, false>(&self.sections, x, state, y),
            (3, true) => pair_n::<3, true>(&self.sections, x, state, y),
            (4, false) => pair_n::<4, false>(&self.sections, x, state, y),
            (4, true) => pair_n::<4, true>(&self.sections, x, state, y),
            _ => {
                let [sa, sb] = state;
                let [ya, yb] = y;
                let n = x[0].len();
                for i in 0..n {
                    let i = if rev { n - 1 - i } else { i };
                    ya[i] = self.step(x[0][i], sa);
                    yb[i] = self.step(x[1][i], sb);
                }
            }
        }
    }

    /// Samples after which restarting the backward pass from zero state changes no kept
    /// output by more than `tol_mm`, for an input bounded by `d_max_mm`: with h the impulse
    /// response, |y_fwd| ≤ Σ|h|·d_max, and the dropped part of the backward sum at a kept
    /// sample is at most |y_fwd|max · Σ_{m ≥ M} |h[m]|. The sums are taken numerically on
    /// h until it has decayed below 1e-300 relative (the poles are inside the unit circle).
    pub fn overlap(&self, d_max_mm: f64, tol_mm: f64) -> usize {
        let mut state = vec![[0.0f64; 2]; self.sections.len()];
        let mut h = Vec::new();
        let mut x = 1.0;
        let mut quiet = 0;
        while quiet < self.settle_run() && h.len() < 50_000_000 {
            let y = self.step(x, &mut state);
            x = 0.0;
            quiet = if y.abs() < 1e-300 { quiet + 1 } else { 0 };
            h.push(y.abs());
        }
        let gain: f64 = h.iter().sum();
        let mut tail = 0.0;
        let mut m = h.len();
        while m > 0 && gain * d_max_mm * (tail + h[m - 1]) < tol_mm {
            tail += h[m - 1];
            m -= 1;
        }
        m
    }

    /// Runs the cascade over `input`, then over zeros until `settle_run` outputs in a row
    /// are below [`SETTLED_MM`].
    fn run_padded(&self, input: impl Iterator<Item = f64>) -> Vec<f64> {
        let mut state = vec![[0.0f64; 2]; self.sections.len()];
        let mut out = Vec::new();
        let step = |x: f64, state: &mut [[f64; 2]]| self.step(x, state);
        for x in input {
            out.push(step(x, &mut state));
        }
        let need = self.settle_run();
        let limit = out.len() + 10_000 * need;
        let mut quiet = 0;
        while quiet < need && out.len() < limit {
            let y = step(0.0, &mut state);
            quiet = if y.abs() < SETTLED_MM { quiet + 1 } else { 0 };
            out.push(y);
        }
        out
    }
}

/// [`Butterworth::step`] for a cascade of exactly N sections, state in locals.
#[inline(always)]
fn run_n<const N: usize>(
    sections: &[[f64; 6]],
    xs: impl Iterator<Item = f64>,
    state: &mut [[f64; 2]],
    mut out: impl FnMut(f64),
) {
    let c: [[f64; 6]; N] = sections.try_into().expect("N sections");
    let mut st: [[f64; 2]; N] = (&*state).try_into().expect("N states");
    for x in xs {
        let mut v = x;
        for k in 0..N {
            let y = c[k][0] * v + st[k][0];
            st[k][0] = c[k][1] * v - c[k][4] * y + st[k][1];
            st[k][1] = c[k][2] * v - c[k][5] * y;
            v = y;
        }
        out(v);
    }
    state.copy_from_slice(&st);
}

/// [`Butterworth::run_pair`] for a cascade of exactly N sections, the two states in
/// locals, inputs taken backwards when `REV`.
#[inline(always)]
fn pair_n<const N: usize, const REV: bool>(
    sections: &[[f64; 6]],
    x: [&[f64]; 2],
    state: [&mut [[f64; 2]]; 2],
    y: [&mut [f64]; 2],
) {
    let c: [[f64; 6]; N] = sections.try_into().expect("N sections");
    let n = x[0].len();
    let (xa, xb) = (&x[0][..n], &x[1][..n]);
    let [ya, yb] = y;
    let (ya, yb) = (&mut ya[..n], &mut yb[..n]);
    // st[k][j][lane]: section k's state j of each input.
    let mut st = [[[0.0f64; 2]; 2]; N];
    for (lane, s) in state.iter().enumerate() {
        for k in 0..N {
            st[k][0][lane] = s[k][0];
            st[k][1][lane] = s[k][1];
        }
    }
    for i in 0..n {
        let i = if REV { n - 1 - i } else { i };
        let mut v = [xa[i], xb[i]];
        for k in 0..N {
            let mut out = [0.0f64; 2];
            for l in 0..2 {
                out[l] = c[k][0] * v[l] + st[k][0][l];
                st[k][0][l] = c[k][1] * v[l] - c[k][4] * out[l] + st[k][1][l];
                st[k][1][l] = c[k][2] * v[l] - c[k][5] * out[l];
            }
            v = out;
        }
        ya[i] = v[0];
        yb[i] = v[1];
    }
    for (lane, s) in state.into_iter().enumerate() {
        for k in 0..N {
            s[k] = [st[k][0][lane], st[k][1][lane]];
        }
    }
}

/// A short FIR on a sampled sequence, appended to `out`: `n` outputs
/// `yᵢ = Σⱼ cⱼ·src[i + oⱼ]` over the taps `(oⱼ, cⱼ)` in their order, each sum from 0 (the
/// same sums, term by term, as one output at a time). `src` must hold `n − 1 + max oⱼ + 1`
/// values. The outputs are taken in tiles of [`FIR_TILE`], and in each tile tap by tap
/// over all its outputs (y += cⱼ·src[· + oⱼ]: a product and a sum per output, in vector
/// registers; with AVX where the processor has it, chosen at run time), so every output
/// gets the same products added in the same order as one output at a time: the same bits.
/// The first tap writes straight into `out`'s spare capacity (no zeroing first).
pub fn fir(src: &[f64], taps: &[(usize, f64)], n: usize, out: &mut Vec<f64>) {
    let reach = taps.iter().map(|t| t.0).max().unwrap_or(0);
    assert!(n == 0 || src.len() >= n + reach, "fir: input too short");
    let start = out.len();
    if taps.is_empty() {
        out.resize(start + n, 0.0);
        return;
    }
    out.reserve(n);
    let spare = &mut out.spare_capacity_mut()[..n];
    #[cfg(target_arch = "x86_64")]
    let done = if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (checked just above); fir_avx only asks for it.
        unsafe { fir_avx(src, taps, spare) };
        true
    } else {
        false
    };
    #[cfg(not(target_arch = "x86_64"))]
    let done = false;
    if !done {
        fir_tiles(src, taps, spare);
    }
    // SAFETY: fir_tiles wrote every one of the n values past the old length, within the
    // capacity reserved above.
    unsafe { out.set_len(start + n) };
}

/// Outputs of [`fir`] a tile holds: small enough to stay in the first-level cache while
/// every tap passes over it.
pub const FIR_TILE: usize = 512;

/// [`fir_tiles`] compiled for processors with AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn fir_avx(src: &[f64], taps: &[(usize, f64)], out: &mut [MaybeUninit<f64>]) {
    fir_tiles(src, taps, out);
}

/// Tile by tile: the first tap's products written (0 + c·x, as the sum from 0 gives them:
/// −0.0 products become +0.0), then `y += c·src[i + o]` for each later tap in turn. Every
/// value of `out` is written.
#[inline(always)]
fn fir_tiles(src: &[f64], taps: &[(usize, f64)], out: &mut [MaybeUninit<f64>]) {
    let Some((&(o0, c0), rest)) = taps.split_first() else {
        return;
    };
    for (t, tile) in out.chunks_mut(FIR_TILE).enumerate() {
        let i = t * FIR_TILE;
        let n = tile.len();
        for (y, &x) in tile.iter_mut().zip(&src[i + o0..i + o0 + n]) {
            y.write(0.0 + c0 * x);
        }
        // SAFETY: every value of the tile was written just above, and f64 and
        // MaybeUninit<f64> have the same layout.
        let tile: &mut [f64] = unsafe { &mut *(tile as *mut [MaybeUninit<f64>] as *mut [f64]) };
        for &(o, c) in rest {
            for (y, &x) in tile.iter_mut().zip(&src[i + o..i + o + n]) {
                *y += c * x;
            }
        }
    }
}

/// Below this (mm) the filtered distortion is cut: lead-in and tail end there (DESIGN.md).
pub const CUT_MM: f64 = 1e-9;

#[cfg(test)]
#[allow(clippy::excessive_precision)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn assert_sections(got: &Butterworth, want: &[[f64; 6]]) {
        assert_eq!(got.sections.len(), want.len());
        for (g, w) in got.sections.iter().zip(want) {
            for (a, b) in g.iter().zip(w) {
                assert_relative_eq!(*a, *b, max_relative = 1e-9, epsilon = 1e-300);
            }
        }
    }

    /// DESIGN.md's scipy reference sections, relatively to 1e-9.
    #[test]
    fn design_reference_sections() {
        assert_sections(
            &Butterworth::lowpass(4, 23.9 / 5.0, 1000.0),
            &[
                [
                    4.89101327142090970e-08,
                    9.78202654284181939e-08,
                    4.89101327142090970e-08,
                    1.0,
                    -1.94513365967571095,
                    0.946011262957073162,
                ],
                [
                    1.0,
                    2.0,
                    1.0,
                    1.0,
                    -1.97638612494944721,
                    0.977277828683978167,
                ],
            ],
        );
        assert_sections(
            &Butterworth::lowpass(4, 39.74 / 5.0, 1000.0),
            &[
                [
                    3.64461492739459215e-07,
                    7.28922985478918431e-07,
                    3.64461492739459215e-07,
                    1.0,
                    -1.90944636944799062,
                    0.911829810573524080,
                ],
                [
                    1.0,
                    2.0,
                    1.0,
                    1.0,
                    -1.96006394390997807,
                    0.962510567752019264,
                ],
            ],
        );
    }

    fn reference() -> serde_json::Value {
        serde_json::from_str(include_str!("../tests/data/butterworth.json")).unwrap()
    }

    fn floats(v: &serde_json::Value) -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    }

    /// Every order and rate in tests/data/butterworth.json (scipy.signal.butter).
    #[test]
    fn scipy_reference_sections() {
        let r = reference();
        let designs = r["filters"].as_array().unwrap();
        assert!(designs.len() >= 7);
        for d in designs {
            let f = Butterworth::lowpass(
                d["order"].as_u64().unwrap() as usize,
                d["fc_hz"].as_f64().unwrap(),
                d["fs_hz"].as_f64().unwrap(),
            );
            let want: Vec<[f64; 6]> = d["sos"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| floats(s).try_into().unwrap())
                .collect();
            assert_sections(&f, &want);
        }
    }

    /// Zero-phase filtering of a padded signal against scipy's sosfilt forward, reversed,
    /// sosfilt, reversed, from zero state.
    #[test]
    fn zero_phase_matches_scipy() {
        let r = reference();
        let zp = &r["zero_phase"];
        let x = floats(&zp["x"]);
        let pad = zp["pad"].as_u64().unwrap() as usize;
        let want = floats(&zp["y"]);
        let f = Butterworth::lowpass(4, 4.78, 1000.0);
        let (lead, y) = f.zero_phase(&x);
        for (i, w) in want.iter().enumerate() {
            // want[i] is at input index i − pad.
            let k = i as isize - pad as isize + lead as isize;
            let got = if k >= 0 && (k as usize) < y.len() {
                y[k as usize]
            } else {
                0.0
            };
            assert!((got - w).abs() < 1e-12, "sample {i}: {got} vs {w}");
        }
    }

    /// The window's ends and midpoint (smootherstep: 0, 1/2, 1) and its flatness at both
    /// ends (first derivative 30x²(1 − x)², zero there).
    #[test]
    fn rest_window_shape() {
        assert_eq!(rest_window(0.0, 0.1), 0.0);
        assert_eq!(rest_window(-1.0, 0.1), 0.0);
        assert_eq!(rest_window(0.1, 0.1), 1.0);
        assert_eq!(rest_window(5.0, 0.1), 1.0);
        assert_relative_eq!(rest_window(0.05, 0.1), 0.5, max_relative = 1e-15);
        // x = 1e-5 from either end: within 10x³ = 1e-14 of the end value (flat to first
        // and second order).
        let h = 1e-6;
        assert!(rest_window(h, 0.1) <= 1.01e-14);
        assert!(1.0 - rest_window(0.1 - h, 0.1) <= 1.1e-14);
    }

    /// Catmull-Rom reproduces cubics' neighbours exactly where it must: the weights sum to
    /// 1, f = 0 gives the sample itself, and a quadratic is interpolated exactly (the
    /// scheme is exact to second order).
    #[test]
    fn catmull_rom_weights() {
        assert_eq!(catmull_rom(0.0), [0.0, 1.0, 0.0, 0.0]);
        for f in [0.1, 0.37, 0.5, 0.99] {
            let w = catmull_rom(f);
            assert_relative_eq!(w.iter().sum::<f64>(), 1.0, max_relative = 1e-15);
            let q = |x: f64| 3.0 - 2.0 * x + 0.7 * x * x;
            let got: f64 = (0..4).map(|j| w[j] * q(j as f64 - 1.0)).sum();
            assert_relative_eq!(got, q(f), max_relative = 1e-14);
        }
    }

    /// A constant in gives the constant out (DC gain 1), away from the ends.
    #[test]
    fn dc_gain_is_one() {
        for (order, fc) in [(1, 3.0), (2, 10.0), (4, 4.78), (5, 50.0), (8, 20.0)] {
            let f = Butterworth::lowpass(order, fc, 1000.0);
            let x = vec![2.5; 20_000];
            let (lead, y) = f.zero_phase(&x);
            assert_relative_eq!(y[lead + 10_000], 2.5, max_relative = 1e-10);
        }
    }

    /// |H| at the cutoff is 1/√2 and deep in the stop band it falls as f^−N: checked on the
    /// sections' frequency response.
    #[test]
    fn magnitude_response() {
        let f = Butterworth::lowpass(4, 4.78, 1000.0);
        let h = |hz: f64| {
            let w = 2.0 * PI * hz / 1000.0;
            let z1 = (w.cos(), -w.sin());
            let z2 = cmul(z1, z1);
            f.sections.iter().fold(1.0, |acc, c| {
                let num = (c[0] + c[1] * z1.0 + c[2] * z2.0, c[1] * z1.1 + c[2] * z2.1);
                let den = (1.0 + c[4] * z1.0 + c[5] * z2.0, c[4] * z1.1 + c[5] * z2.1);
                acc * num.0.hypot(num.1) / den.0.hypot(den.1)
            })
        };
        assert_relative_eq!(h(4.78), 0.5f64.sqrt(), max_relative = 1e-9);
        assert_relative_eq!(h(0.0), 1.0, max_relative = 1e-12);
        // prewarped: the digital response at 23.9 Hz is the analog at 2fs·tan(πf/fs).
        let wa = 2000.0 * (PI * 23.9 / 1000.0).tan() / (2000.0 * (PI * 4.78 / 1000.0).tan());
        assert_relative_eq!(
            h(23.9),
            1.0 / (1.0 + wa.powi(8)).sqrt(),
            max_relative = 1e-9
        );
    }
}
