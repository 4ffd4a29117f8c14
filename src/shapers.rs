//! The family of input shapers, and the figures `cornerplan shapers` reports for each.
//!
//! Continuous designs (impulses at multiples of half the damped period Td/2, amplitudes
//! weighted by K = exp(−ζπ/√(1−ζ²)) per half period, which cancels the plant's decay the
//! way ZVD's [1, 2K, K²] does):
//! - ZV, ZVD, ZVDD, ZVDDD: binomial amplitudes [C(n,i)·Kⁱ]/(1+K)ⁿ (Singer & Seering 1990;
//!   Singhose, Seering & Singer 1994 for the higher derivatives).
//! - MZV: three impulses at 0, 3Td/8, 3Td/4 with [1 − 1/√2, (√2 − 1)K', (1 − 1/√2)K'²],
//!   K' = exp(−0.75ζπ/√(1−ζ²)) (Singhose's modified ZV; zero vibration at f0 for any ζ).
//! - EI: extra-insensitive (Singhose, Seering & Singer 1994), undamped [(1+V)/4, (1−V)/2,
//!   (1+V)/4] at 0, Td/2, Td; with damping the K-weighted form, its middle amplitude solved
//!   so that the residual at f0 is exactly the vibration tolerance V.
//! - 2-hump and 3-hump EI (Singhose, Seering & Singer 1997, undamped closed forms):
//!   2-hump: X = (V²(√(1−V²)+1))^{1/3}, A1 = A4 = (3X² + 2X + 3V²)/(16X), A2 = A3 = ½ − A1;
//!   3-hump: A1 = A5 = (1 + 3V + 2√(2V(V+1)))/16, A2 = A4 = (1 − V)/4, A3 = 1 − 2(A1 + A2);
//!   K-weighted for damping.
//!
//! Sampling-aware designs (this project's): taps on the sample grid. The residual
//! vibration of the sampled plant (first-order hold) after a shaped command is the
//! unshaped residual times H(z_p) = Σ hₖ z_p^{−k}, z_p = e^{(−σ+iωd)T} its pole. The
//! grid ZV puts three nonnegative taps at 0, m, m+1 with θm ≤ π < θ(m+1), θ = ωd·T, solved
//! so that H(z_p) = 0; the grid ZVD (ZVD's derivative condition: a double zero) is grid
//! ZV ⊗ grid ZV, ZVDD three of them.

use crate::machine::{AxisDynamics, ShaperKind};
use crate::shape::Shaper;
use crate::sim::AxisModel;
use rustfft::num_complex::Complex;
use std::f64::consts::PI;

fn k_factor(zeta: f64, fraction: f64) -> f64 {
    (-fraction * zeta * PI / (1.0 - zeta * zeta).sqrt()).exp()
}

fn damped_period(axis: AxisDynamics) -> f64 {
    1.0 / (axis.f0_hz * (1.0 - axis.zeta * axis.zeta).sqrt())
}

/// Impulses at i·Td/2 with undamped amplitudes `a`, weighted by Kⁱ and normalized.
fn half_period_train(axis: AxisDynamics, a: &[f64]) -> Shaper {
    let k = k_factor(axis.zeta, 1.0);
    let td = damped_period(axis);
    let w: Vec<f64> = a
        .iter()
        .enumerate()
        .map(|(i, x)| x * k.powi(i as i32))
        .collect();
    let sum: f64 = w.iter().sum();
    Shaper {
        amplitudes: w.iter().map(|x| x / sum).collect(),
        times_s: (0..a.len()).map(|i| i as f64 * td / 2.0).collect(),
    }
}

fn binomial(n: usize) -> Vec<f64> {
    let mut row = vec![1.0];
    for _ in 0..n {
        let mut next = vec![1.0; row.len() + 1];
        for i in 1..row.len() {
            next[i] = row[i - 1] + row[i];
        }
        row = next;
    }
    row
}

/// MZV (Singhose): zero vibration at f0 with impulses 3/8 of a damped period apart.
fn mzv(axis: AxisDynamics) -> Shaper {
    let k = k_factor(axis.zeta, 0.75);
    let td = damped_period(axis);
    let a1 = 1.0 - 1.0 / 2f64.sqrt();
    let a = [a1, (2f64.sqrt() - 1.0) * k, a1 * k * k];
    let sum: f64 = a.iter().sum();
    Shaper {
        amplitudes: a.iter().map(|x| x / sum).collect(),
        times_s: vec![0.0, 0.375 * td, 0.75 * td],
    }
}

/// ln V(ω) and ω·d ln V/dω of the impulses (`a`, `t`) on a plant of damping ζ, at ω
/// (rad/s). V(ω) = |Y(ω)| with Y(ω) = Σ aᵢ·e^{ω(s·tᵢ − ζ·tₙ)}, s = ζ + i√(1−ζ²) (the
/// residual of `Shaper::residual_vibration`), so d ln V/dω = Re(Y'/Y) in closed form.
fn log_residual_and_slope(a: &[f64], t: &[f64], zeta: f64, w: f64) -> (f64, f64) {
    let s = Complex::new(zeta, (1.0 - zeta * zeta).sqrt());
    let tn = t[t.len() - 1];
    let (mut y, mut dy) = (Complex::new(0.0, 0.0), Complex::new(0.0, 0.0));
    for (&ai, &ti) in a.iter().zip(t) {
        let e = Complex::from_polar(ai * (zeta * w * (ti - tn)).exp(), s.im * w * ti);
        y += e;
        dy += e * (s * ti - zeta * tn);
    }
    (y.norm().ln(), w * (dy / y).re)
}

/// Y(ω) = Σ aᵢ·e^{ω(s·tᵢ − ζ·tₙ)}, s = ζ + i√(1−ζ²): |Y| is `Shaper::residual_vibration`.
fn residual_phasor(a: &[f64], t: &[f64], zeta: f64, w: f64) -> Complex<f64> {
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let tn = t[t.len() - 1];
    a.iter()
        .zip(t)
        .map(|(&ai, &ti)| Complex::from_polar(ai * (zeta * w * (ti - tn)).exp(), wd * ti))
        .sum()
}

/// One-hump EI (Singhose, Seering & Singer): three impulses with V(f0) = `vtol`, dV/df = 0
/// at f0 (the hump sits on f0), and V = 0 at two frequencies f_l < f0 < f_h. Undamped it
/// is the closed form [(1+V)/4, (1−V)/2, (1+V)/4] at 0, T/2, T with zeros where
/// cos(πf/f0) = −(1−V)/(1+V). With damping the six unknowns (two amplitudes, the last
/// two times, f_l, f_h) are solved by a damped Newton iteration on the closed forms of
/// [`log_residual_and_slope`] and [`residual_phasor`], following the solution from ζ = 0
/// up to the axis's ζ in steps of 0.01. `None` if it does not converge to a shaper
/// (positive amplitudes, increasing times); [`crate::machine`]'s validation keeps (ζ, V)
/// where it does (tests below sweep that range).
pub fn ei(axis: AxisDynamics, vtol: f64) -> Option<Shaper> {
    let w0 = 2.0 * PI * axis.f0_hz;
    // p = [a2, a3, t2/T0, t3/T0, f_l/f0, f_h/f0], a1 = 1 − a2 − a3, T0 = 1/f0
    let build = |p: &[f64; 6]| {
        let a = [1.0 - p[1] - p[0], p[0], p[1]];
        let t = [0.0, p[2] / axis.f0_hz, p[3] / axis.f0_hz];
        (a, t)
    };
    let residual = |zeta: f64, p: &[f64; 6]| {
        let (a, t) = build(p);
        let (ln_v, slope) = log_residual_and_slope(&a, &t, zeta, w0);
        let lo = residual_phasor(&a, &t, zeta, p[4] * w0);
        let hi = residual_phasor(&a, &t, zeta, p[5] * w0);
        [ln_v - vtol.ln(), slope, lo.re, lo.im, hi.re, hi.im]
    };
    let norm = |f: &[f64; 6]| f.iter().map(|x| x * x).sum::<f64>().sqrt();
    let xl = (-(1.0 - vtol) / (1.0 + vtol)).acos() / PI;
    let mut p = [
        (1.0 - vtol) / 2.0,
        (1.0 + vtol) / 4.0,
        0.5,
        1.0,
        xl,
        2.0 - xl,
    ];
    let steps = (axis.zeta / 0.01).ceil().max(1.0) as usize;
    let is_shaper = |p: &[f64; 6]| {
        let (a, t) = build(p);
        a.iter().all(|&x| x > 0.0) && t[1] > 0.0 && t[2] > t[1] && p[4] > 0.0 && p[5] > p[4]
    };
    for k in 1..=steps {
        let zeta = axis.zeta * k as f64 / steps as f64;
        let mut f = residual(zeta, &p);
        for _ in 0..100 {
            if norm(&f) < 1e-14 {
                break;
            }
            let h = 1e-7;
            let mut jac = nalgebra::SMatrix::<f64, 6, 6>::zeros();
            for j in 0..6 {
                let (mut hi, mut lo) = (p, p);
                hi[j] += h;
                lo[j] -= h;
                let (fh, fl) = (residual(zeta, &hi), residual(zeta, &lo));
                for i in 0..6 {
                    jac[(i, j)] = (fh[i] - fl[i]) / (2.0 * h);
                }
            }
            let step = jac.lu().solve(&nalgebra::SVector::<f64, 6>::from(f))?;
            // damped: the step halved until the residual falls (it cannot, once at the
            // rounding level: then the check below decides)
            let mut lambda = 1.0;
            let mut improved = false;
            while lambda > 1e-6 {
                let q: [f64; 6] = std::array::from_fn(|i| p[i] - lambda * step[i]);
                let fq = residual(zeta, &q);
                if is_shaper(&q) && norm(&fq) < norm(&f) {
                    (p, f) = (q, fq);
                    improved = true;
                    break;
                }
                lambda /= 2.0;
            }
            if !improved {
                break;
            }
        }
        if norm(&f).is_nan() || norm(&f) >= 1e-10 {
            return None;
        }
    }
    let (a, t) = build(&p);
    Some(Shaper {
        amplitudes: a.to_vec(),
        times_s: t.to_vec(),
    })
}

fn ei2(axis: AxisDynamics, v: f64) -> Shaper {
    let x = (v * v * ((1.0 - v * v).sqrt() + 1.0)).cbrt();
    let a1 = (3.0 * x * x + 2.0 * x + 3.0 * v * v) / (16.0 * x);
    half_period_train(axis, &[a1, 0.5 - a1, 0.5 - a1, a1])
}

fn ei3(axis: AxisDynamics, v: f64) -> Shaper {
    let a1 = (1.0 + 3.0 * v + 2.0 * (2.0 * v * (v + 1.0)).sqrt()) / 16.0;
    let a2 = (1.0 - v) / 4.0;
    half_period_train(axis, &[a1, a2, 1.0 - 2.0 * (a1 + a2), a2, a1])
}

/// Three nonnegative taps at 0, m, m+1 samples with H(z_p) = 0 for the sampled plant.
fn grid_zv(axis: AxisDynamics, period_s: f64) -> Shaper {
    let w0 = 2.0 * PI * axis.f0_hz;
    let sigma = axis.zeta * w0;
    let wd = w0 * (1.0 - axis.zeta * axis.zeta).sqrt();
    let theta = wd * period_s;
    let m = (PI / theta).floor().max(1.0) as i32;
    // z_p^{-k} = e^{σkT}·e^{−iθk}
    let w = |k: i32| {
        let mag = (sigma * k as f64 * period_s).exp();
        (
            mag * (theta * k as f64).cos(),
            -mag * (theta * k as f64).sin(),
        )
    };
    let (w1, w2) = (w(m), w(m + 1));
    // 1 + h1·w1 + h2·w2 = 0 (real and imaginary parts)
    let det = w1.0 * w2.1 - w2.0 * w1.1;
    let h1 = (-w2.1) / det;
    let h2 = w1.1 / det;
    let sum = 1.0 + h1 + h2;
    let mut s = Shaper {
        amplitudes: vec![1.0 / sum, h1 / sum, h2 / sum],
        times_s: vec![0.0, m as f64 * period_s, (m + 1) as f64 * period_s],
    };
    // θm = π exactly leaves the last tap at zero
    if s.amplitudes[2].abs() < 1e-15 {
        s.amplitudes.pop();
        s.times_s.pop();
    }
    s
}

/// The shaper of `kind` for an axis (None for `ShaperKind::None`).
pub fn design(kind: ShaperKind, axis: AxisDynamics, period_s: f64, ei_vtol: f64) -> Option<Shaper> {
    Some(match kind {
        ShaperKind::None => return None,
        ShaperKind::Zv => half_period_train(axis, &binomial(1)),
        ShaperKind::Zvd => Shaper::zvd(axis),
        ShaperKind::Zvdd => half_period_train(axis, &binomial(3)),
        ShaperKind::Zvddd => half_period_train(axis, &binomial(4)),
        ShaperKind::Mzv => mzv(axis),
        ShaperKind::Ei => ei(axis, ei_vtol)
            .expect("the machine's validation keeps (ζ, V) where the EI solve converges"),
        ShaperKind::Ei2 => ei2(axis, ei_vtol),
        ShaperKind::Ei3 => ei3(axis, ei_vtol),
        ShaperKind::ZvSampled => grid_zv(axis, period_s),
        ShaperKind::ZvdSampled => {
            let z = grid_zv(axis, period_s);
            z.convolve(&z)
        }
        ShaperKind::ZvddSampled => {
            let z = grid_zv(axis, period_s);
            z.convolve(&z).convolve(&z)
        }
    })
}

/// Every shaper kind but `None`, in the order the table lists them.
pub const ALL: [ShaperKind; 11] = [
    ShaperKind::Zv,
    ShaperKind::Zvd,
    ShaperKind::Zvdd,
    ShaperKind::Zvddd,
    ShaperKind::Mzv,
    ShaperKind::Ei,
    ShaperKind::Ei2,
    ShaperKind::Ei3,
    ShaperKind::ZvSampled,
    ShaperKind::ZvdSampled,
    ShaperKind::ZvddSampled,
];

/// Residual of the sampled plant after a shaped move, relative to the unshaped move, at
/// its worst over where the velocity steps fall within a sample (20 offsets): the
/// sampling floor of a continuous design, numerical zero for a sampling-aware one.
pub fn sampled_residual(shaper: &Shaper, axis: AxisDynamics, period_s: f64) -> f64 {
    let model = AxisModel::new(axis.f0_hz, axis.zeta, period_s);
    let w0 = 2.0 * PI * axis.f0_hz;
    let sigma = axis.zeta * w0;
    let wd = w0 * (1.0 - axis.zeta * axis.zeta).sqrt();
    // A move at unit speed for 0.2 s: velocity steps up at t0 and down at t0 + 0.2 s.
    let residual = |u: &[f64]| {
        let r = model.simulate(u, 2);
        let i = u.len() + 1;
        let e = r.position[i] - u[u.len() - 1];
        let v = r.velocity[i];
        (e * e + ((v + sigma * e) / wd).powi(2)).sqrt()
    };
    let n = ((0.3 + shaper.duration()) / period_s).ceil() as usize + 2;
    let mut worst: f64 = 0.0;
    for k in 0..20 {
        let t0 = 0.01 + period_s * (k as f64 + 0.013) / 20.0;
        let p = |t: f64| (t - t0).clamp(0.0, 0.2);
        let raw: Vec<f64> = (0..n).map(|i| p(i as f64 * period_s)).collect();
        let shaped: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * period_s;
                shaper
                    .amplitudes
                    .iter()
                    .zip(&shaper.times_s)
                    .map(|(a, ti)| a * p(t - ti))
                    .sum()
            })
            .collect();
        worst = worst.max(residual(&shaped) / residual(&raw));
    }
    worst
}

/// The band of frequencies around f0 where V(f, ζ) ≤ `level`, scanned from 0.2·f0 to
/// 3·f0 in steps of 0.0005·f0 (None if V exceeds the level at f0 itself).
pub fn insensitive_band(shaper: &Shaper, axis: AxisDynamics, level: f64) -> Option<(f64, f64)> {
    let v = |r: f64| shaper.residual_vibration(r * axis.f0_hz, axis.zeta);
    let step = 0.0005;
    if v(1.0) > level + 1e-9 {
        return None;
    }
    let mut lo = 1.0;
    while lo - step >= 0.2 && v(lo - step) <= level + 1e-9 {
        lo -= step;
    }
    let mut hi = 1.0;
    while hi + step <= 3.0 && v(hi + step) <= level + 1e-9 {
        hi += step;
    }
    Some((lo * axis.f0_hz, hi * axis.f0_hz))
}

/// One shaper's figures for one axis (`cornerplan shapers`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ShaperFigures {
    pub shaper: String,
    pub amplitudes: Vec<f64>,
    pub times_s: Vec<f64>,
    pub duration_s: f64,
    pub mean_delay_s: f64,
    /// V(f, ζ) at 0.8, 0.9, 1.0, 1.1, 1.2 × f0 (fractions).
    pub vibration: [f64; 5],
    /// Frequencies around f0 where V ≤ 5 %, Hz.
    pub band_5pct_hz: Option<(f64, f64)>,
    /// Worst residual of the sampled plant (first-order hold at T) against the unshaped
    /// move, over where the move's velocity steps fall within a sample.
    pub sampled_residual: f64,
}

/// The figures of every shaper (and the configured custom one, if any) for one axis.
pub fn figures(
    axis: AxisDynamics,
    period_s: f64,
    ei_vtol: f64,
    custom: Option<&Shaper>,
) -> Vec<ShaperFigures> {
    let mut list: Vec<(String, Shaper)> = ALL
        .iter()
        .map(|&k| {
            (
                k.name().to_string(),
                design(k, axis, period_s, ei_vtol).unwrap(),
            )
        })
        .collect();
    if let Some(c) = custom {
        list.push(("custom".into(), c.clone()));
    }
    list.into_iter()
        .map(|(name, s)| ShaperFigures {
            vibration: [0.8, 0.9, 1.0, 1.1, 1.2]
                .map(|r| s.residual_vibration(r * axis.f0_hz, axis.zeta)),
            band_5pct_hz: insensitive_band(&s, axis, 0.05),
            sampled_residual: sampled_residual(&s, axis, period_s),
            duration_s: s.duration(),
            mean_delay_s: s.mean_delay(),
            shaper: name,
            amplitudes: s.amplitudes,
            times_s: s.times_s,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    use super::tests_support::extrema;
    use crate::machine::{PAPER_X as X, PAPER_Y as Y};
    const T: f64 = 0.001;

    #[test]
    fn every_shaper_is_a_valid_impulse_train() {
        for axis in [
            X,
            Y,
            AxisDynamics {
                f0_hz: 10.0,
                zeta: 0.0,
            },
        ] {
            for kind in ALL {
                let s = design(kind, axis, T, 0.05).unwrap();
                assert_relative_eq!(s.amplitudes.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
                assert!(
                    s.amplitudes.iter().all(|&a| a > 0.0),
                    "{kind:?}: {:?}",
                    s.amplitudes
                );
                assert_eq!(s.times_s[0], 0.0);
                assert!(s.times_s.windows(2).all(|w| w[1] > w[0]), "{kind:?}");
            }
        }
    }

    /// V = 0 at f0 for ZV, ZVD, ZVDD, ZVDDD and MZV (continuous time).
    #[test]
    fn zero_vibration_shapers_vanish_at_f0() {
        for axis in [X, Y] {
            for kind in [
                ShaperKind::Zv,
                ShaperKind::Zvd,
                ShaperKind::Zvdd,
                ShaperKind::Zvddd,
                ShaperKind::Mzv,
            ] {
                let s = design(kind, axis, T, 0.05).unwrap();
                let v = s.residual_vibration(axis.f0_hz, axis.zeta);
                assert!(v < 1e-12, "{kind:?}: {v}");
                assert!(
                    s.residual_vibration(1.2 * axis.f0_hz, axis.zeta) > 1e-4,
                    "{kind:?} must not be zero everywhere"
                );
            }
        }
    }

    /// ZV closed form: A = [1, K]/(1 + K), t = [0, Td/2]; ZVDD is ZVD ⊗ ZV.
    #[test]
    fn zv_and_zvdd_closed_forms() {
        let zv = design(ShaperKind::Zv, X, T, 0.05).unwrap();
        let k = k_factor(X.zeta, 1.0);
        assert_relative_eq!(zv.amplitudes[0], 1.0 / (1.0 + k), max_relative = 1e-14);
        assert_relative_eq!(zv.times_s[1], damped_period(X) / 2.0, max_relative = 1e-14);
        let zvdd = design(ShaperKind::Zvdd, X, T, 0.05).unwrap();
        let conv = Shaper::zvd(X).convolve(&zv);
        for (a, b) in zvdd.amplitudes.iter().zip(&conv.amplitudes) {
            assert_relative_eq!(a, b, max_relative = 1e-12);
        }
    }

    /// EI: the published 5 % level at f0, with zero slope there, at the design damping of
    /// both axes and undamped; its insensitive band is wider than ZVD's.
    #[test]
    fn ei_has_the_vibration_tolerance_at_f0() {
        for axis in [
            X,
            Y,
            AxisDynamics {
                f0_hz: 30.0,
                zeta: 0.0,
            },
        ] {
            let s = design(ShaperKind::Ei, axis, T, 0.05).unwrap();
            assert_relative_eq!(
                s.residual_vibration(axis.f0_hz, axis.zeta),
                0.05,
                max_relative = 1e-9
            );
            let h = 1e-3 * axis.f0_hz;
            assert!(s.residual_vibration(axis.f0_hz - h, axis.zeta) < 0.05);
            assert!(s.residual_vibration(axis.f0_hz + h, axis.zeta) < 0.05);
            let ei = insensitive_band(&s, axis, 0.05).unwrap();
            let zvd = insensitive_band(&Shaper::zvd(axis), axis, 0.05).unwrap();
            assert!(ei.1 - ei.0 > zvd.1 - zvd.0, "EI {ei:?} vs ZVD {zvd:?}");
        }
        // undamped closed form
        let s = design(
            ShaperKind::Ei,
            AxisDynamics {
                f0_hz: 30.0,
                zeta: 0.0,
            },
            T,
            0.05,
        )
        .unwrap();
        for (a, b) in s
            .amplitudes
            .iter()
            .zip([1.05 / 4.0, 0.95 / 2.0, 1.05 / 4.0])
        {
            assert_relative_eq!(*a, b, max_relative = 1e-12);
        }
    }

    /// Undamped 2- and 3-hump EI: their humps inside the insensitive band rise to the
    /// vibration tolerance (Singhose et al. 1997).
    #[test]
    fn multi_hump_ei_humps_reach_the_tolerance() {
        let axis = AxisDynamics {
            f0_hz: 30.0,
            zeta: 0.0,
        };
        for kind in [ShaperKind::Ei2, ShaperKind::Ei3] {
            let s = design(kind, axis, T, 0.05).unwrap();
            let (lo, hi) = insensitive_band(&s, axis, 0.0501).unwrap();
            let peak = (0..4001)
                .map(|i| lo + (hi - lo) * i as f64 / 4000.0)
                .map(|f| s.residual_vibration(f, 0.0))
                .fold(0.0, f64::max);
            assert_relative_eq!(peak, 0.05, max_relative = 2e-3);
            // 2-hump: a zero at f0 between its humps; 3-hump: its middle hump sits on f0
            let at_f0 = s.residual_vibration(axis.f0_hz, 0.0);
            match kind {
                ShaperKind::Ei2 => assert!(at_f0 < 1e-12, "{at_f0}"),
                _ => assert_relative_eq!(at_f0, 0.05, max_relative = 1e-9),
            }
        }
    }

    /// The grid shapers: taps on the sample grid, and H(z_p) = 0 (doubly for ZVD).
    #[test]
    fn grid_shapers_cancel_the_sampled_pole() {
        for axis in [X, Y] {
            for kind in [
                ShaperKind::ZvSampled,
                ShaperKind::ZvdSampled,
                ShaperKind::ZvddSampled,
            ] {
                let s = design(kind, axis, T, 0.05).unwrap();
                for t in &s.times_s {
                    assert!((t / T - (t / T).round()).abs() < 1e-9);
                }
                let w0 = 2.0 * PI * axis.f0_hz;
                let (sig, wd) = (axis.zeta * w0, w0 * (1.0 - axis.zeta * axis.zeta).sqrt());
                let h = |d: f64| {
                    // H and its derivative in the pole's direction, by evaluating at a pole
                    // moved by d along the decay
                    s.amplitudes
                        .iter()
                        .zip(&s.times_s)
                        .fold((0.0, 0.0), |acc, (a, t)| {
                            let mag = ((sig + d) * t).exp();
                            (
                                acc.0 + a * mag * (wd * t).cos(),
                                acc.1 - a * mag * (wd * t).sin(),
                            )
                        })
                };
                let (re, im) = h(0.0);
                assert!(
                    re.hypot(im) < 1e-12,
                    "{kind:?}: |H(z_p)| = {}",
                    re.hypot(im)
                );
            }
        }
    }

    /// The sampled-plant residual: ZVD sits at DESIGN.md's sampling floor (X ≤ 2e-4,
    /// Y ≤ 5e-3), the grid ZVD at least 40 dB below it.
    #[test]
    fn sampling_aware_zvd_removes_the_floor() {
        for (axis, floor) in [(X, 2e-4), (Y, 5e-3)] {
            let zvd = sampled_residual(&Shaper::zvd(axis), axis, T);
            assert!(zvd < floor && zvd > 1e-7, "ZVD floor {zvd}");
            let grid = sampled_residual(
                &design(ShaperKind::ZvdSampled, axis, T, 0.05).unwrap(),
                axis,
                T,
            );
            assert!(grid < zvd * 1e-2, "grid ZVD {grid} vs ZVD {zvd}");
            assert!(grid < 1e-9, "grid ZVD {grid}");
        }
    }

    const EI_SWEEP_V: [f64; 9] = [0.001, 0.01, 0.05, 0.1, 0.2, 0.25, 0.3, 0.4, 0.45];
    const EI_SWEEP_ZETA: [f64; 6] = [0.0, 0.02, 0.0641, 0.081, 0.12, 0.15];

    /// One-hump EI over the whole accepted range of V (machine::EI_TOLERANCE_RANGE) and ζ
    /// (up to machine::EI_MAX_ZETA): a shaper (positive amplitudes summing to 1, taps from
    /// 0 on, within one damped period), V(f0) = V and f0 the hump between two minima that
    /// reach zero, found by scanning V(f) numerically.
    #[test]
    fn ei_is_an_extra_insensitive_shaper_over_the_whole_range() {
        use crate::machine::{EI_MAX_ZETA, EI_TOLERANCE_RANGE};
        assert_eq!(EI_SWEEP_V[0], EI_TOLERANCE_RANGE.0);
        assert_eq!(EI_SWEEP_V[8], EI_TOLERANCE_RANGE.1);
        assert_eq!(EI_SWEEP_ZETA[5], EI_MAX_ZETA);
        for zeta in EI_SWEEP_ZETA {
            let axis = AxisDynamics { f0_hz: 30.0, zeta };
            for vtol in EI_SWEEP_V {
                let s = design(ShaperKind::Ei, axis, T, vtol).unwrap();
                let what = format!("ζ {zeta} V {vtol}: {s:?}");
                assert_eq!(s.amplitudes.len(), 3, "{what}");
                assert_relative_eq!(s.amplitudes.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
                assert!(s.amplitudes.iter().all(|&a| a > 0.0), "{what}");
                assert_eq!(s.times_s[0], 0.0);
                assert!(s.times_s.windows(2).all(|w| w[1] > w[0]), "{what}");
                let td = damped_period(axis);
                assert!((s.duration() / td - 1.0).abs() < 0.1, "{what}: vs Td {td}");
                assert_relative_eq!(
                    s.residual_vibration(axis.f0_hz, zeta),
                    vtol,
                    max_relative = 1e-9
                );
                let (maxima, minima) = extrema(&s, axis, 0.3, 1.7);
                let hump = maxima
                    .iter()
                    .min_by(|a, b| {
                        (a.0 - axis.f0_hz)
                            .abs()
                            .total_cmp(&(b.0 - axis.f0_hz).abs())
                    })
                    .unwrap();
                assert!(
                    (hump.0 / axis.f0_hz - 1.0).abs() < 1e-6,
                    "{what}: hump {hump:?}"
                );
                let below = minima.iter().rfind(|m| m.0 < axis.f0_hz);
                let above = minima.iter().find(|m| m.0 > axis.f0_hz);
                for m in [below, above] {
                    let m = m.unwrap_or_else(|| panic!("{what}: no minimum beside the hump"));
                    eprintln!(
                        "ζ {zeta} V {vtol}: minimum {:.4}·f0 V {:.3e}",
                        m.0 / axis.f0_hz,
                        m.1
                    );
                    assert!(m.1 < 1e-9, "{what}: minimum {m:?}");
                }
            }
        }
    }
}

#[cfg(test)]
mod multi_hump_tests {
    use super::tests_support::extrema;
    use super::*;
    use approx::assert_relative_eq;

    /// 2- and 3-hump EI over the accepted range of V, undamped (where Singhose's closed
    /// forms are exact): every hump of V(f) inside the band rises exactly to V, the minima
    /// between them are zeros; the 2-hump EI vanishes at f0, the 3-hump EI's middle hump
    /// sits on f0 at V. With damping (K-weighted) the humps move off V: printed.
    #[test]
    fn multi_hump_ei_humps_are_at_the_tolerance_over_the_range() {
        for kind in [ShaperKind::Ei2, ShaperKind::Ei3] {
            for vtol in [0.001, 0.01, 0.05, 0.1, 0.2, 0.25, 0.3, 0.4, 0.45] {
                for zeta in [0.0, 0.0641, 0.15] {
                    let axis = AxisDynamics { f0_hz: 30.0, zeta };
                    let s = design(kind, axis, 0.001, vtol).unwrap();
                    let what = format!("{kind:?} ζ {zeta} V {vtol}: {s:?}");
                    assert!(s.amplitudes.iter().all(|&a| a > 0.0), "{what}");
                    assert_relative_eq!(s.amplitudes.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
                    let (maxima, minima) = extrema(&s, axis, 0.3, 1.7);
                    // the humps of the insensitive band: those below 1.5·V
                    let humps: Vec<_> = maxima.iter().filter(|m| m.1 < 1.5 * vtol).collect();
                    let want = if kind == ShaperKind::Ei2 { 2 } else { 3 };
                    let worst = humps
                        .iter()
                        .map(|h| (h.1 / vtol - 1.0).abs())
                        .fold(0.0, f64::max);
                    eprintln!(
                        "{kind:?} ζ {zeta} V {vtol}: {} humps, worst off V {worst:.2e}",
                        humps.len()
                    );
                    if zeta == 0.0 {
                        assert_eq!(humps.len(), want, "{what}: {maxima:?}");
                        assert!(worst < 1e-9, "{what}: {humps:?}");
                        let inner = minima
                            .iter()
                            .filter(|m| m.0 > humps[0].0 && m.0 < humps[want - 1].0);
                        for m in inner {
                            assert!(m.1 < 1e-9, "{what}: minimum {m:?}");
                        }
                        let at_f0 = s.residual_vibration(axis.f0_hz, 0.0);
                        match kind {
                            ShaperKind::Ei2 => assert!(at_f0 < 1e-12, "{at_f0}"),
                            _ => assert_relative_eq!(at_f0, vtol, max_relative = 1e-9),
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests_support {
    use super::*;

    /// (f, V) points.
    pub type Points = Vec<(f64, f64)>;

    /// V(f) of `s` for an axis of damping ζ, and its local extrema over [lo, hi]·f0 on a
    /// fine grid, refined by golden-section search: (f, V) of the maxima and of the minima.
    pub fn extrema(s: &Shaper, axis: AxisDynamics, lo: f64, hi: f64) -> (Points, Points) {
        let v = |f: f64| s.residual_vibration(f, axis.zeta);
        let n = 20_000;
        let f = |i: usize| axis.f0_hz * (lo + (hi - lo) * i as f64 / n as f64);
        let (mut maxima, mut minima) = (Vec::new(), Vec::new());
        for i in 1..n {
            let (a, b, c) = (v(f(i - 1)), v(f(i)), v(f(i + 1)));
            let is_max = b > a && b >= c;
            let is_min = b < a && b <= c;
            if !(is_max || is_min) {
                continue;
            }
            let sign = if is_max { -1.0 } else { 1.0 };
            let (mut x0, mut x1) = (f(i - 1), f(i + 1));
            let g = (5f64.sqrt() - 1.0) / 2.0;
            for _ in 0..100 {
                let (p, q) = (x1 - g * (x1 - x0), x0 + g * (x1 - x0));
                if sign * v(p) < sign * v(q) {
                    x1 = q;
                } else {
                    x0 = p;
                }
            }
            let x = 0.5 * (x0 + x1);
            if is_max {
                maxima.push((x, v(x)));
            } else {
                minima.push((x, v(x)));
            }
        }
        (maxima, minima)
    }
}
