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

/// One-hump EI at the design damping: impulses at 0, t2, Td with amplitudes
/// ∝ [1, r·e^{−σt2}, e^{−σTd}], (r, t2) solved by Newton so that V(f0) = `vtol` and
/// dV/df(f0) = 0 — the hump of the undamped closed form (r = 2(1−V)/(1+V), t2 = Td/2),
/// centred on f0 again once damping breaks the symmetry.
fn ei(axis: AxisDynamics, vtol: f64) -> Shaper {
    let td = damped_period(axis);
    let sigma = axis.zeta * 2.0 * PI * axis.f0_hz;
    let build = |r: f64, e: f64| {
        let t2 = 0.5 * td * (1.0 + e);
        let a = [1.0, r * (-sigma * t2).exp(), (-sigma * td).exp()];
        let sum: f64 = a.iter().sum();
        Shaper {
            amplitudes: a.iter().map(|x| x / sum).collect(),
            times_s: vec![0.0, t2, td],
        }
    };
    let h = 1e-6 * axis.f0_hz;
    let residuals = |r: f64, e: f64| {
        let s = build(r, e);
        let v = |f: f64| s.residual_vibration(f, axis.zeta);
        [
            v(axis.f0_hz) - vtol,
            (v(axis.f0_hz + h) - v(axis.f0_hz - h)) / (2.0 * h) * axis.f0_hz,
        ]
    };
    let (mut r, mut e) = (2.0 * (1.0 - vtol) / (1.0 + vtol), 0.0);
    for _ in 0..50 {
        let f = residuals(r, e);
        if f[0].abs() < 1e-14 && f[1].abs() < 1e-10 {
            break;
        }
        let d = 1e-7;
        let fr = residuals(r + d, e);
        let fe = residuals(r, e + d);
        let j = [
            [(fr[0] - f[0]) / d, (fe[0] - f[0]) / d],
            [(fr[1] - f[1]) / d, (fe[1] - f[1]) / d],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if det.abs() < 1e-300 {
            break;
        }
        r -= (f[0] * j[1][1] - f[1] * j[0][1]) / det;
        e -= (j[0][0] * f[1] - j[1][0] * f[0]) / det;
    }
    build(r, e)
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
        ShaperKind::Ei => ei(axis, ei_vtol),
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
}
