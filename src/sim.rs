//! The machine model: one axis as a unity-gain second-order system driven by the sampled
//! position command, and the measures used to judge a command on it (residual vibration,
//! magnitude spectrum).
//!
//! The axis obeys y'' + 2ζω0·y' + ω0²·y = ω0²·u with ω0 = 2π·f0 (f0 the undamped natural
//! frequency). The drive interpolates the position command u *linearly* between samples of
//! period T (a first-order hold), so the model is discretized exactly for that input: the
//! smearing of a kink within one sample is what sets the sampling floor of DESIGN.md.

use nalgebra::{Matrix2, Matrix4, Vector2};
use rustfft::{num_complex::Complex, FftPlanner};

/// One axis of the machine, discretized exactly for a linearly interpolated command.
///
/// With state x = (y, y'), x_{n+1} = Φ·x_n + Γ0·u_n + Γ1·u_{n+1}.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisModel {
    f0_hz: f64,
    zeta: f64,
    period_s: f64,
    phi: Matrix2<f64>,
    gamma0: Vector2<f64>,
    gamma1: Vector2<f64>,
}

/// The axis's motion at every sample of a simulation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Response {
    /// y at t = n·T, in the command's length unit (mm).
    pub position: Vec<f64>,
    /// y' at t = n·T (mm/s).
    pub velocity: Vec<f64>,
    /// y'' = ω0²(u − y) − 2ζω0·y' at t = n·T (mm/s²).
    pub acceleration: Vec<f64>,
}

impl Response {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

impl AxisModel {
    /// Exact discretization for a first-order-hold input.
    ///
    /// Over one sample, in normalized time s = t/T, the state (x, u, Δu) with
    /// Δu = u_{n+1} − u_n obeys d/ds (x, u, Δu) = M·(x, u, Δu) with
    /// M = [[A·T, B·T, 0], [0, 0, 1], [0, 0, 0]] (A, B the continuous state-space matrices).
    /// The top row of exp(M) is [Φ, Γa, Γb] and x_{n+1} = Φ·x_n + Γa·u_n + Γb·(u_{n+1} − u_n),
    /// so Γ0 = Γa − Γb and Γ1 = Γb. The exponential is nalgebra's (Padé with scaling and
    /// squaring).
    ///
    /// # Panics
    /// If `f0_hz` or `period_s` is not finite and positive, or `zeta` is not finite and ≥ 0.
    pub fn new(f0_hz: f64, zeta: f64, period_s: f64) -> Self {
        assert!(
            f0_hz.is_finite() && f0_hz > 0.0,
            "natural frequency must be positive, got {f0_hz} Hz"
        );
        assert!(
            zeta.is_finite() && zeta >= 0.0,
            "damping ratio must be ≥ 0, got {zeta}"
        );
        assert!(
            period_s.is_finite() && period_s > 0.0,
            "sample period must be positive, got {period_s} s"
        );
        let w0 = 2.0 * std::f64::consts::PI * f0_hz;
        let a = Matrix2::new(0.0, 1.0, -w0 * w0, -2.0 * zeta * w0);
        let b = Vector2::new(0.0, w0 * w0);
        let mut m = Matrix4::<f64>::zeros();
        m.fixed_view_mut::<2, 2>(0, 0).copy_from(&(a * period_s));
        m.fixed_view_mut::<2, 1>(0, 2).copy_from(&(b * period_s));
        m[(2, 3)] = 1.0;
        let e = m.exp();
        let phi: Matrix2<f64> = e.fixed_view::<2, 2>(0, 0).into_owned();
        let gamma_a: Vector2<f64> = e.fixed_view::<2, 1>(0, 2).into_owned();
        let gamma_b: Vector2<f64> = e.fixed_view::<2, 1>(0, 3).into_owned();
        AxisModel {
            f0_hz,
            zeta,
            period_s,
            phi,
            gamma0: gamma_a - gamma_b,
            gamma1: gamma_b,
        }
    }

    /// Undamped natural frequency f0 (Hz).
    pub fn f0_hz(&self) -> f64 {
        self.f0_hz
    }

    /// Damping ratio ζ.
    pub fn zeta(&self) -> f64 {
        self.zeta
    }

    /// Sample period T (s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Φ, the state transition over one sample.
    pub fn phi(&self) -> Matrix2<f64> {
        self.phi
    }

    /// Γ0, the weight of the sample at the start of the interval.
    pub fn gamma0(&self) -> Vector2<f64> {
        self.gamma0
    }

    /// Γ1, the weight of the sample at the end of the interval.
    pub fn gamma1(&self) -> Vector2<f64> {
        self.gamma1
    }

    fn omega0(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.f0_hz
    }

    /// Runs the model from rest at the first command value (y = u[0], y' = 0) over the
    /// command, then `extra` more samples holding the last value. The result has
    /// `u.len() + extra` samples; an empty command gives an empty response.
    pub fn simulate(&self, u: &[f64], extra: usize) -> Response {
        let Some(&u0) = u.first() else {
            return Response::default();
        };
        self.simulate_from(u0, 0.0, u, extra)
    }

    /// Runs the model from the state (y0, v0) at the first command sample, over the command
    /// and `extra` held samples. `simulate` is this with (u[0], 0); a free decay is this with
    /// a constant command.
    pub fn simulate_from(&self, y0: f64, v0: f64, u: &[f64], extra: usize) -> Response {
        let Some(&u_ref) = u.first() else {
            return Response::default();
        };
        let n = u.len() + extra;
        let last = u[u.len() - 1];
        let command = |i: usize| if i < u.len() { u[i] } else { last };
        let mut stepper = self.stepper_from(y0, v0, u_ref);
        let mut out = Response {
            position: Vec::with_capacity(n),
            velocity: Vec::with_capacity(n),
            acceleration: Vec::with_capacity(n),
        };
        for i in 0..n {
            let (y, v, a) = stepper.output();
            out.position.push(y);
            out.velocity.push(v);
            out.acceleration.push(a);
            if i + 1 < n {
                stepper.step(command(i + 1));
            }
        }
        out
    }

    /// The model at the state (y0, v0) under the command value `u0`, to be stepped one
    /// sample at a time ([`Stepper::step`]): the same arithmetic as [`AxisModel::simulate_from`],
    /// which is this stepper run over a whole vector.
    pub fn stepper_from(&self, y0: f64, v0: f64, u0: f64) -> Stepper<'_> {
        let w0 = self.omega0();
        Stepper {
            model: self,
            w0_sq: w0 * w0,
            damp: 2.0 * self.zeta * w0,
            // Work relative to the first command value: the model is linear, a constant
            // command then stays exactly at rest (no rounding from large absolute
            // positions), and micrometre vibrations keep their precision far from the
            // origin.
            u_ref: u0,
            x: Vector2::new(y0 - u0, v0),
            du: 0.0,
        }
    }
}

/// [`AxisModel`] stepped sample by sample: x_{n+1} = Φ·x_n + Γ0·u_n + Γ1·u_{n+1}, in bounded
/// memory whatever the length of the command.
#[derive(Debug, Clone)]
pub struct Stepper<'a> {
    model: &'a AxisModel,
    w0_sq: f64,
    damp: f64,
    u_ref: f64,
    /// State relative to `u_ref`.
    x: Vector2<f64>,
    /// The current command value relative to `u_ref`.
    du: f64,
}

impl Stepper<'_> {
    /// (y, y', y'') at the current sample; y'' = ω0²(u − y) − 2ζω0·y'.
    pub fn output(&self) -> (f64, f64, f64) {
        let x = &self.x;
        (
            self.u_ref + x[0],
            x[1],
            self.w0_sq * (self.du - x[0]) - self.damp * x[1],
        )
    }

    /// One sample on, to the command value `u_next`.
    pub fn step(&mut self, u_next: f64) {
        let m = self.model;
        let du_next = u_next - self.u_ref;
        self.x = m.phi * self.x + m.gamma0 * self.du + m.gamma1 * du_next;
        self.du = du_next;
    }
}

/// Residual vibration after the command comes to rest: the largest |y − u_final| over the
/// samples from `from` to the end (0 if there are none).
pub fn residual_amplitude(resp: &Response, u_final: f64, from: usize) -> f64 {
    resp.position
        .iter()
        .skip(from)
        .map(|y| (y - u_final).abs())
        .fold(0.0, f64::max)
}

/// RMS of y − u_final over the samples from `from` to the end (0 if there are none).
pub fn residual_rms(resp: &Response, u_final: f64, from: usize) -> f64 {
    let tail = resp.position.get(from..).unwrap_or(&[]);
    if tail.is_empty() {
        return 0.0;
    }
    let sum_sq: f64 = tail.iter().map(|y| (y - u_final).powi(2)).sum();
    (sum_sq / tail.len() as f64).sqrt()
}

/// A one-sided magnitude spectrum: bin frequencies and amplitudes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Spectrum {
    /// Bin frequencies k/(N·T), k = 0 … N/2 (Hz).
    pub freq_hz: Vec<f64>,
    /// Amplitude-corrected magnitude at each bin (the signal's unit).
    pub magnitude: Vec<f64>,
}

impl Spectrum {
    /// The largest magnitude among bins with lo_hz ≤ f ≤ hi_hz (0 if the band holds no bin).
    pub fn band_peak(&self, lo_hz: f64, hi_hz: f64) -> f64 {
        self.freq_hz
            .iter()
            .zip(&self.magnitude)
            .filter(|(f, _)| (lo_hz..=hi_hz).contains(*f))
            .map(|(_, m)| *m)
            .fold(0.0, f64::max)
    }

    /// The bin with the largest magnitude as (frequency, magnitude); None if empty.
    pub fn peak(&self) -> Option<(f64, f64)> {
        self.freq_hz
            .iter()
            .zip(&self.magnitude)
            .map(|(f, m)| (*f, *m))
            .fold(None, |best: Option<(f64, f64)>, (f, m)| match best {
                Some((_, bm)) if bm >= m => best,
                _ => Some((f, m)),
            })
    }
}

/// Magnitude spectrum of a real signal sampled with period `period_s`.
///
/// - Window: periodic Hann over the L samples, w[n] = 0.5 − 0.5·cos(2πn/L). The mean is not
///   removed.
/// - Zero-padded to N = the smallest power of two ≥ L; bins k = 0 … N/2 at k/(N·T) Hz.
/// - Amplitude-corrected: |X_k| is divided by Σw and doubled for 0 < k < N/2, so a sinusoid
///   of amplitude a at a bin frequency reads a (exactly when L = N and the sinusoid is at
///   least two bins from DC and Nyquist; off-bin it reads down to 0.85·a, Hann's scalloping
///   loss of 1.42 dB), and a constant c reads c at DC.
///
/// An empty signal gives an empty spectrum; a single sample reads |x| at DC.
pub fn spectrum(signal: &[f64], period_s: f64) -> Spectrum {
    let len = signal.len();
    if len == 0 {
        return Spectrum::default();
    }
    if len == 1 {
        return Spectrum {
            freq_hz: vec![0.0],
            magnitude: vec![signal[0].abs()],
        };
    }
    let n = len.next_power_of_two();
    let window = |i: usize| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / len as f64).cos();
    let mut buf: Vec<Complex<f64>> = (0..n)
        .map(|i| {
            let x = if i < len { signal[i] * window(i) } else { 0.0 };
            Complex::new(x, 0.0)
        })
        .collect();
    let window_sum: f64 = (0..len).map(window).sum();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let half = n / 2;
    let mut out = Spectrum {
        freq_hz: Vec::with_capacity(half + 1),
        magnitude: Vec::with_capacity(half + 1),
    };
    for (k, x) in buf.iter().take(half + 1).enumerate() {
        let one_sided = if k == 0 || k == half { 1.0 } else { 2.0 };
        out.freq_hz.push(k as f64 / (n as f64 * period_s));
        out.magnitude.push(one_sided * x.norm() / window_sum);
    }
    out
}

/// Welch's averaged spectrum of a real signal handed on one sample at a time, in memory
/// that does not grow with the signal: periodic Hann segments of `L` samples (a power of
/// two), 50 % overlap, |X_k|² averaged over the segments, then amplitude-corrected as
/// [`spectrum`] (a steady sinusoid of amplitude a at a bin frequency reads a; bins are
/// k/(L·T)). Segments lie on the global sample grid: segment k covers global samples
/// [k·L/2, k·L/2 + L); samples never handed on count as 0, so signals that start at
/// different samples of one grid share their segments.
pub struct Welch {
    len: usize,
    ring: Vec<f64>,
    /// Global index of the next sample.
    next: Option<i64>,
    window: Vec<f64>,
    window_sum: f64,
    power: Vec<f64>,
    buf: Vec<Complex<f64>>,
    fft: std::sync::Arc<dyn rustfft::Fft<f64>>,
    /// Segments transformed (those holding at least one sample handed on).
    pub segments: usize,
}

impl Welch {
    /// # Panics
    /// If `len` is not a power of two ≥ 4.
    pub fn new(len: usize) -> Self {
        assert!(len.is_power_of_two() && len >= 4, "segment length {len}");
        let window: Vec<f64> = (0..len)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / len as f64).cos())
            .collect();
        Welch {
            len,
            ring: vec![0.0; len],
            next: None,
            window_sum: window.iter().sum(),
            window,
            power: vec![0.0; len / 2 + 1],
            buf: vec![Complex::new(0.0, 0.0); len],
            fft: FftPlanner::new().plan_fft_forward(len),
            segments: 0,
        }
    }

    fn hop(&self) -> i64 {
        (self.len / 2) as i64
    }

    /// Global sample `n` (one more than the last one handed on, or any for the first).
    pub fn push(&mut self, n: i64, x: f64) {
        debug_assert!(self.next.is_none_or(|m| m == n), "samples in order");
        let l = self.len as i64;
        self.ring[n.rem_euclid(l) as usize] = x;
        self.next = Some(n + 1);
        if (n + 1).rem_euclid(self.hop()) == 0 {
            self.segment(n + 1 - l);
        }
    }

    /// Transforms the segment starting at global sample `start` (its samples in the ring).
    fn segment(&mut self, start: i64) {
        let l = self.len as i64;
        for i in 0..self.len {
            let x = self.ring[(start + i as i64).rem_euclid(l) as usize];
            self.buf[i] = Complex::new(x * self.window[i], 0.0);
        }
        self.fft.process(&mut self.buf);
        for (p, x) in self.power.iter_mut().zip(&self.buf) {
            *p += x.norm_sqr();
        }
        self.segments += 1;
    }

    /// Number of segments that overlap the global samples `lo ..= hi`.
    pub fn segments_over(&self, lo: i64, hi: i64) -> usize {
        let h = self.hop();
        // k·h ≤ hi and k·h + L − 1 ≥ lo
        let first = -(-(lo - self.len as i64 + 1)).div_euclid(h);
        let last = hi.div_euclid(h);
        (last - first + 1).max(0) as usize
    }

    /// The spectrum of the signal on the grid `lo ..= hi` (every sample handed on lies in
    /// it; the ones after the last handed on count as 0): the segments still open are
    /// completed with zeros, and the power is averaged over every segment overlapping the
    /// grid (those without a sample handed on add 0).
    pub fn finish(mut self, lo: i64, hi: i64, period_s: f64) -> Spectrum {
        let count = self.segments_over(lo, hi).max(1);
        if let Some(mut n) = self.next {
            let last_start = hi.div_euclid(self.hop()) * self.hop();
            let l = self.len as i64;
            while n < last_start + l {
                self.push(n, 0.0);
                n += 1;
            }
        }
        let half = self.len / 2;
        let mut out = Spectrum {
            freq_hz: Vec::with_capacity(half + 1),
            magnitude: Vec::with_capacity(half + 1),
        };
        for (k, p) in self.power.iter().enumerate() {
            let one_sided = if k == 0 || k == half { 1.0 } else { 2.0 };
            out.freq_hz.push(k as f64 / (self.len as f64 * period_s));
            out.magnitude
                .push(one_sided * (p / count as f64).sqrt() / self.window_sum);
        }
        out
    }
}

/// Ratio in dB: 20·log10(a / b).
pub fn db(a: f64, b: f64) -> f64 {
    20.0 * (a / b).log10()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    const T: f64 = 1e-3;
    /// The paper's machine (DESIGN.md): (f0 Hz, ζ) for X and Y.
    const X: (f64, f64) = (23.9, 0.0641);
    const Y: (f64, f64) = (39.74, 0.081);

    /// Φ in closed form: e^{−σT}[[c + (σ/ωd)s, s/ωd], [−ω0²s/ωd, c − (σ/ωd)s]],
    /// c = cos ωd·T, s = sin ωd·T, σ = ζω0.
    fn phi_closed_form(f0: f64, zeta: f64, t: f64) -> Matrix2<f64> {
        let w0 = 2.0 * PI * f0;
        let (sig, wd) = (zeta * w0, w0 * (1.0 - zeta * zeta).sqrt());
        let (s, c) = (wd * t).sin_cos();
        let e = (-sig * t).exp();
        Matrix2::new(
            e * (c + sig / wd * s),
            e * s / wd,
            -e * w0 * w0 * s / wd,
            e * (c - sig / wd * s),
        )
    }

    /// Γa = Σ (AT)^k·BT/(k+1)!, Γb = Σ (AT)^k·BT/(k+2)! (the integrals of e^{ATs} against
    /// 1 and s on [0, 1]), summed to 40 terms: ‖AT‖ ≈ 0.25 here, so the tail is < 1e-40.
    fn gammas_by_series(f0: f64, zeta: f64, t: f64) -> (Vector2<f64>, Vector2<f64>) {
        let w0 = 2.0 * PI * f0;
        let at = Matrix2::new(0.0, 1.0, -w0 * w0, -2.0 * zeta * w0) * t;
        let bt = Vector2::new(0.0, w0 * w0 * t);
        let (mut ga, mut gb) = (Vector2::zeros(), Vector2::zeros());
        let mut term = bt; // (AT)^k·BT/k!
        for k in 0..40 {
            ga += term / (k + 1) as f64;
            gb += term / ((k + 1) * (k + 2)) as f64;
            term = at * term / (k + 1) as f64;
        }
        (ga - gb, gb)
    }

    #[test]
    fn discretization_matches_closed_form_and_series() {
        for (f0, zeta) in [X, Y, (12.0, 0.02), (80.0, 0.15)] {
            let m = AxisModel::new(f0, zeta, T);
            // Φ entries range from ~1 to ~ω0²·T ≈ 62: relative 1e-12 with an absolute
            // floor scaled to the entry size.
            let phi = phi_closed_form(f0, zeta, T);
            for (a, b) in m.phi().iter().zip(phi.iter()) {
                assert_relative_eq!(*a, *b, max_relative = 1e-12, epsilon = 1e-15);
            }
            let (g0, g1) = gammas_by_series(f0, zeta, T);
            for (a, b) in m
                .gamma0()
                .iter()
                .chain(m.gamma1().iter())
                .zip(g0.iter().chain(g1.iter()))
            {
                assert_relative_eq!(*a, *b, max_relative = 1e-12, epsilon = 1e-15);
            }
        }
    }

    /// tests/data/plant_foh.json (copied from the main worktree): scipy `expm` of the
    /// augmented matrix, checked there against `cont2discrete(method='foh')`, and an X-axis
    /// smoothstep test vector checked against `solve_ivp` (DOP853, rtol 1e-12).
    #[test]
    fn discretization_and_simulation_match_scipy_reference() {
        let data: serde_json::Value =
            serde_json::from_str(include_str!("../tests/data/plant_foh.json")).unwrap();
        let t = data["T"].as_f64().unwrap();
        let nums = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .flat_map(|x| match x.as_array() {
                    Some(row) => row.iter().map(|y| y.as_f64().unwrap()).collect(),
                    None => vec![x.as_f64().unwrap()],
                })
                .collect()
        };
        for name in ["X", "Y"] {
            let axis = &data["axes"][name];
            let m = AxisModel::new(
                axis["f0_hz"].as_f64().unwrap(),
                axis["zeta"].as_f64().unwrap(),
                t,
            );
            // Row-major in the file; relative 1e-12 (scipy and nalgebra Padé differ in
            // the last few bits).
            let phi = nums(&axis["Phi"]);
            for (i, expected) in phi.iter().enumerate() {
                assert_relative_eq!(m.phi()[(i / 2, i % 2)], *expected, max_relative = 1e-12);
            }
            for (ours, key) in [(m.gamma0(), "Gamma0"), (m.gamma1(), "Gamma1")] {
                for (a, b) in ours.iter().zip(nums(&axis[key])) {
                    assert_relative_eq!(*a, b, max_relative = 1e-12);
                }
            }
        }
        let tv = &data["test_vector"];
        assert_eq!(tv["axis"], "X");
        let m = AxisModel::new(X.0, X.1, t);
        let u = nums(&tv["u"]);
        let resp = m.simulate(&u, 0);
        // Positions ≤ 10 mm, velocities ≤ ~75 mm/s, accelerations ≤ ~1e3 mm/s²: the reference
        // itself agrees with solve_ivp to 9e-15; allow 1e-11 relative to each channel's scale.
        for (ours, key, scale) in [
            (&resp.position, "position", 10.0),
            (&resp.velocity, "velocity", 100.0),
            (&resp.acceleration, "acceleration", 1e3),
        ] {
            let reference = nums(&tv[key]);
            assert_eq!(ours.len(), reference.len());
            for (i, (a, b)) in ours.iter().zip(&reference).enumerate() {
                assert!((a - b).abs() <= 1e-11 * scale, "{key}[{i}]: {a} vs {b}");
            }
        }
    }

    #[test]
    fn dc_gain_is_one() {
        // A fixed point x = (u, 0) for constant u needs Γ0 + Γ1 = (I − Φ)·(1, 0).
        for (f0, zeta) in [X, Y] {
            let m = AxisModel::new(f0, zeta, T);
            let lhs = m.gamma0() + m.gamma1();
            let rhs = (Matrix2::identity() - m.phi()) * Vector2::new(1.0, 0.0);
            assert_relative_eq!(lhs, rhs, epsilon = 1e-13);
            // And a unit step settles at 1 (ζω0·10 s ≫ 1: the decay is < 1e-40).
            let resp = m.simulate(&[0.0, 1.0], 10_000);
            assert_relative_eq!(*resp.position.last().unwrap(), 1.0, epsilon = 1e-13);
        }
    }

    #[test]
    fn constant_command_stays_exactly_at_rest() {
        let m = AxisModel::new(X.0, X.1, T);
        let resp = m.simulate(&[123.456; 500], 500);
        assert_eq!(resp.len(), 1000);
        assert!(resp.position.iter().all(|&y| y == 123.456));
        assert!(resp.velocity.iter().all(|&v| v == 0.0));
        assert!(resp.acceleration.iter().all(|&a| a == 0.0));
        assert!(m.simulate(&[], 10).is_empty());
    }

    /// Response of the plant to the unit ramp u = t (t ≥ 0), closed form:
    /// r(t) = t − 2ζ/ω0 + e^{−σt}·((2ζ/ω0)·cos ωd t + ((2ζ² − 1)/ωd)·sin ωd t).
    fn ramp_response(f0: f64, zeta: f64, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        let w0 = 2.0 * PI * f0;
        let (sig, wd) = (zeta * w0, w0 * (1.0 - zeta * zeta).sqrt());
        t - 2.0 * zeta / w0
            + (-sig * t).exp()
                * (2.0 * zeta / w0 * (wd * t).cos()
                    + (2.0 * zeta * zeta - 1.0) / wd * (wd * t).sin())
    }

    #[test]
    fn step_matches_closed_form_one_sample_ramp() {
        // The drive turns the sampled step (0, 1, 1, …) into a ramp from 0 to 1 over the
        // first sample: y(t) = (r(t) − r(t − T))/T.
        for (f0, zeta) in [X, Y] {
            let m = AxisModel::new(f0, zeta, T);
            let resp = m.simulate(&[0.0, 1.0], 2000);
            let w0 = 2.0 * PI * f0;
            for (i, y) in resp.position.iter().enumerate() {
                let t = i as f64 * T;
                let expected = (ramp_response(f0, zeta, t) - ramp_response(f0, zeta, t - T)) / T;
                // Closed form loses ~1e-16/T·(2ζ/ω0) to cancellation: 1e-11 absolute on a
                // unit step is far below it.
                assert!(
                    (y - expected).abs() < 1e-11,
                    "sample {i}: {y} vs {expected}"
                );
            }
            // The reported acceleration is the plant's y'' = ω0²(u − y) − 2ζω0·y'.
            let i = 37;
            let a = w0 * w0 * (1.0 - resp.position[i]) - 2.0 * zeta * w0 * resp.velocity[i];
            assert_relative_eq!(resp.acceleration[i], a, max_relative = 1e-14);
        }
    }

    #[test]
    fn free_decay_envelope_falls_at_zeta_omega0() {
        // Sample at exactly Td/100 so every 100th sample is one damped period on: there the
        // free decay of a displacement y0 is y0·e^{−ζω0·k·Td} (closed form, cos = 1, sin = 0).
        for (f0, zeta) in [X, Y, (80.0, 0.15)] {
            let w0 = 2.0 * PI * f0;
            let td = 2.0 * PI / (w0 * (1.0 - zeta * zeta).sqrt());
            let m = AxisModel::new(f0, zeta, td / 100.0);
            let resp = m.simulate_from(1.0, 0.0, &[0.0], 1000);
            for k in 0..=10 {
                let expected = (-zeta * w0 * k as f64 * td).exp();
                assert_relative_eq!(resp.position[100 * k], expected, max_relative = 1e-10);
            }
        }
    }

    #[test]
    fn spectrum_reads_amplitude_and_frequency_of_a_sinusoid() {
        // On a bin of a power-of-two record the Hann reading is exact (DESIGN of `spectrum`).
        let n = 4096;
        let f = 100.0 * 1000.0 / n as f64; // bin 100
        let x: Vec<f64> = (0..n)
            .map(|i| 0.5 + 2.5 * (2.0 * PI * f * i as f64 * T + 0.3).sin())
            .collect();
        let s = spectrum(&x, T);
        assert_eq!(s.freq_hz.len(), n / 2 + 1);
        let (fp, mp) = s.peak().unwrap();
        assert_relative_eq!(fp, f, max_relative = 1e-12);
        assert_relative_eq!(mp, 2.5, max_relative = 1e-12);
        assert_relative_eq!(s.magnitude[0], 0.5, max_relative = 1e-12);
        assert_relative_eq!(s.band_peak(20.0, 30.0), 2.5, max_relative = 1e-12);
        // Off-bin and zero-padded (3000 → 4096): within one bin, within the scalloping loss.
        let x: Vec<f64> = (0..3000)
            .map(|i| 1.7 * (2.0 * PI * 23.9 * i as f64 * T).cos())
            .collect();
        let s = spectrum(&x, T);
        let (fp, mp) = s.peak().unwrap();
        assert!((fp - 23.9).abs() <= 1000.0 / 4096.0, "{fp}");
        assert!((1.7 * 0.85..=1.7 * 1.0001).contains(&mp), "{mp}");
        assert_eq!(s.band_peak(600.0, 700.0), 0.0);
    }

    /// Welch's segment count and bins against closed forms, and its magnitudes against a
    /// direct DFT of the zero-filled segments (no FFT) for a signal that starts and stops
    /// inside the grid.
    #[test]
    fn welch_reads_a_steady_sinusoid_and_matches_a_direct_dft() {
        let l = 1024usize;
        let h = (l / 2) as i64;
        let (lo, hi) = (0i64, 9 * h + 100);
        let k0 = 37usize;
        let x = |n: i64| 1.5 * (2.0 * PI * k0 as f64 * n as f64 / l as f64 + 0.4).sin();
        // The grid from h on: the ten segments overlapping it are full of the sinusoid
        // and each reads 1.5 at its bin; the samples from 0 on also complete segment −1
        // (half zeros), which is transformed though it lies before the grid.
        let (lo, hi) = (lo + h, hi);
        let mut w = Welch::new(l);
        let last_start = hi.div_euclid(h) * h;
        for n in 0..last_start + l as i64 {
            w.push(n, x(n));
        }
        let count = w.segments_over(lo, hi);
        assert_eq!(count, 10, "segments k = 0 … 9 overlap 512 … 9·512 + 100");
        // Segment −1 ([−512, 511], half zeros) was transformed too: 11 transformed.
        assert_eq!(w.segments, 11);
        let s = w.finish(lo, hi, T);
        assert!(
            s.magnitude[k0] > 1.5,
            "the half segment adds power: {}",
            s.magnitude[k0]
        );
        assert_relative_eq!(
            s.freq_hz[k0],
            k0 as f64 / (l as f64 * T),
            max_relative = 1e-15
        );

        // A burst from sample 300 to 2000 on the grid 0 … 3000: direct DFT at bin k of
        // every segment overlapping the grid, samples outside the burst 0.
        let burst = |n: i64| {
            if (300..=2000).contains(&n) {
                (0.013 * n as f64).sin() * n as f64
            } else {
                0.0
            }
        };
        let (lo, hi) = (0i64, 3000i64);
        let mut w = Welch::new(l);
        for n in 300..=2000 {
            w.push(n, burst(n));
        }
        let segments = w.segments_over(lo, hi);
        let s = w.finish(lo, hi, T);
        let window = |i: usize| 0.5 - 0.5 * (2.0 * PI * i as f64 / l as f64).cos();
        let wsum: f64 = (0..l).map(window).sum();
        for k in [0usize, 2, 40, 511] {
            let mut power = 0.0;
            let first = -(-(lo - l as i64 + 1)).div_euclid(h);
            for seg in first..=hi.div_euclid(h) {
                let (mut re, mut im) = (0.0, 0.0);
                for i in 0..l {
                    let v = burst(seg * h + i as i64) * window(i);
                    let ph = -2.0 * PI * (k * i) as f64 / l as f64;
                    re += v * ph.cos();
                    im += v * ph.sin();
                }
                power += re * re + im * im;
            }
            let one_sided = if k == 0 || k == l / 2 { 1.0 } else { 2.0 };
            let expected = one_sided * (power / segments as f64).sqrt() / wsum;
            assert_relative_eq!(
                s.magnitude[k],
                expected,
                max_relative = 1e-9,
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn db_and_residuals() {
        assert_relative_eq!(db(1.0, 100.0), -40.0, epsilon = 1e-12);
        let r = Response {
            position: vec![0.0, 3.0, 1.5, 0.5],
            ..Default::default()
        };
        assert_eq!(residual_amplitude(&r, 1.0, 1), 2.0);
        assert_relative_eq!(
            residual_rms(&r, 1.0, 1),
            (4.5f64 / 3.0).sqrt(),
            epsilon = 1e-15
        );
        assert_eq!(residual_amplitude(&r, 1.0, 9), 0.0);
    }

    /// ZVD shaper of DESIGN.md: A = [1, 2K, K²]/(1+K)², t = [0, Td/2, Td].
    fn zvd(f0: f64, zeta: f64) -> ([f64; 3], [f64; 3]) {
        let wd = 2.0 * PI * f0 * (1.0 - zeta * zeta).sqrt();
        let k = (-zeta * PI / (1.0 - zeta * zeta).sqrt()).exp();
        let s = (1.0 + k) * (1.0 + k);
        let td = 2.0 * PI / wd;
        ([1.0 / s, 2.0 * k / s, k * k / s], [0.0, td / 2.0, td])
    }

    #[test]
    fn zvd_helper_matches_design_reference() {
        let (a, t) = zvd(X.0, X.1);
        for (v, r) in a.iter().zip([0.302805083, 0.494944390, 0.202250526]) {
            assert_relative_eq!(*v, r, max_relative = 1e-8);
        }
        assert_relative_eq!(t[2], 0.0419272284, epsilon = 1e-10);
        let (a, t) = zvd(Y.0, Y.1);
        for (v, r) in a.iter().zip([0.317512558, 0.491939938, 0.190547504]) {
            assert_relative_eq!(*v, r, max_relative = 1e-8);
        }
        assert_relative_eq!(t[2], 0.0252465207, epsilon = 1e-10);
    }

    /// A rest-to-rest move: velocity a trapezoid (A, V) or, with `accel = ∞`, a rectangle
    /// (velocity steps). Returns p(t) for a move of `cruise_s` at V starting at `t0`.
    #[derive(Clone, Copy)]
    struct Move {
        t0: f64,
        v: f64,
        accel: f64,
        cruise_s: f64,
    }

    impl Move {
        fn ramp_s(&self) -> f64 {
            if self.accel.is_infinite() {
                0.0
            } else {
                self.v / self.accel
            }
        }
        fn duration_s(&self) -> f64 {
            2.0 * self.ramp_s() + self.cruise_s
        }
        fn length(&self) -> f64 {
            self.v * (self.ramp_s() + self.cruise_s)
        }
        fn position(&self, t: f64) -> f64 {
            let (ta, d) = (self.ramp_s(), self.duration_s());
            let tau = t - self.t0;
            if tau <= 0.0 {
                0.0
            } else if tau < ta {
                0.5 * self.accel * tau * tau
            } else if tau < d - ta {
                self.v * (tau - 0.5 * ta)
            } else if tau < d {
                self.length() - 0.5 * self.accel * (d - tau) * (d - tau)
            } else {
                self.length()
            }
        }
    }

    /// Residual after the unshaped and after the ZVD-shaped (p̃ = Σ Aᵢ·p(t − tᵢ)) move, each
    /// measured from the first sample at which its own command is at rest, over 3 s.
    fn residuals(f0: f64, zeta: f64, mv: Move) -> (f64, f64) {
        let (a, ts) = zvd(f0, zeta);
        let m = AxisModel::new(f0, zeta, T);
        let end_plain = mv.t0 + mv.duration_s();
        let end_shaped = end_plain + ts[2];
        let n = (end_shaped / T).ceil() as usize + 2;
        let plain: Vec<f64> = (0..n).map(|i| mv.position(i as f64 * T)).collect();
        let shaped: Vec<f64> = (0..n)
            .map(|i| {
                (0..3)
                    .map(|j| a[j] * mv.position(i as f64 * T - ts[j]))
                    .sum()
            })
            .collect();
        let from = |end: f64| (end / T).ceil() as usize;
        let extra = 3000;
        let r_plain = residual_amplitude(&m.simulate(&plain, extra), mv.length(), from(end_plain));
        let r_shaped =
            residual_amplitude(&m.simulate(&shaped, extra), mv.length(), from(end_shaped));
        (r_plain, r_shaped)
    }

    #[test]
    fn zvd_shaped_trapezoid_leaves_only_the_sampling_floor() {
        // V = 90 mm/s, A = 300 mm/s² (the paper's), ramps of 0.3 s and a 0.2 s cruise: all
        // four velocity corners share one sub-sample offset, moved across a sample.
        // Floor (DESIGN.md "Sampling floor"): X ≤ 2e-4, Y ≤ 5e-3 of the unshaped residual.
        for (axis, (f0, zeta), floor) in [("X", X, 2e-4), ("Y", Y, 5e-3)] {
            for offset in [0.0, 0.1, 0.5, 0.9] {
                let mv = Move {
                    t0: (10.0 + offset) * T,
                    v: 90.0,
                    accel: 300.0,
                    cruise_s: 0.2,
                };
                let (plain, shaped) = residuals(f0, zeta, mv);
                let ratio = shaped / plain;
                eprintln!(
                    "trapezoid {axis} offset {offset}: unshaped {plain:.3e} mm, shaped {shaped:.3e} mm, {:.1} dB",
                    db(shaped, plain)
                );
                assert!(db(shaped, plain) <= -40.0, "{axis} {offset}: {ratio:e}");
                assert!(
                    ratio <= floor,
                    "{axis} {offset}: {ratio:e} above the floor {floor:e}"
                );
            }
        }
    }

    #[test]
    fn sampling_floor_holds_at_every_hundredth_of_a_sample() {
        // Both move shapes, event offsets 0, 0.01, …, 0.99 of T. Measured worst cases:
        // velocity steps X 1.44e-4 (offset 0.04), Y 2.79e-3 (offset 0.38); trapezoid
        // X 5.2e-7, Y 7.1e-5. Bound: DESIGN.md's floor (X 2e-4, Y 5e-3).
        for (axis, (f0, zeta), floor) in [("X", X, 2e-4), ("Y", Y, 5e-3)] {
            for accel in [300.0, f64::INFINITY] {
                let (mut worst, mut best) = ((0.0, 0.0), f64::INFINITY);
                for k in 0..100 {
                    let offset = k as f64 / 100.0;
                    let mv = Move {
                        t0: (10.0 + offset) * T,
                        v: 50.0,
                        accel,
                        cruise_s: 0.4,
                    };
                    let (plain, shaped) = residuals(f0, zeta, mv);
                    let ratio = shaped / plain;
                    assert!(
                        ratio <= floor,
                        "{axis} A={accel} offset {offset}: {ratio:e}"
                    );
                    if ratio > worst.1 {
                        worst = (offset, ratio);
                    }
                    best = best.min(ratio);
                }
                eprintln!(
                    "{axis} A={accel}: ratio {best:.2e} … {:.2e} (worst at offset {}, {:.1} dB)",
                    worst.1,
                    worst.0,
                    db(worst.1, 1.0)
                );
            }
        }
    }

    #[test]
    fn zvd_shaped_velocity_steps_leave_only_the_sampling_floor() {
        // The planner's corners are velocity steps: a rectangle of velocity (start and stop
        // at V = 50 mm/s within one sample), 0.4 s long, its two steps at one sub-sample
        // offset. Same floor as above.
        for (axis, (f0, zeta), floor) in [("X", X, 2e-4), ("Y", Y, 5e-3)] {
            for offset in [0.0, 0.1, 0.5, 0.9] {
                let mv = Move {
                    t0: (10.0 + offset) * T,
                    v: 50.0,
                    accel: f64::INFINITY,
                    cruise_s: 0.4,
                };
                let (plain, shaped) = residuals(f0, zeta, mv);
                let ratio = shaped / plain;
                eprintln!(
                    "velocity step {axis} offset {offset}: unshaped {plain:.3e} mm, shaped {shaped:.3e} mm, {:.1} dB",
                    db(shaped, plain)
                );
                assert!(db(shaped, plain) <= -40.0, "{axis} {offset}: {ratio:e}");
                assert!(
                    ratio <= floor,
                    "{axis} {offset}: {ratio:e} above the floor {floor:e}"
                );
            }
        }
    }
}
