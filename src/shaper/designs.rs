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
//!   (1+V)/4] at 0, Td/2, Td; the 2-hump and 3-hump EI (Singhose, Seering & Singer 1997),
//!   undamped closed forms at half periods. On a damped axis all three are solved
//!   (`solve_ei`: damped Newton from the undamped form, ζ stepped up): every hump at the
//!   vibration tolerance V with zero slope, every minimum beside a hump an exact zero.
//!
//! Sampling-aware designs (this project's): taps on the sample grid. The residual
//! vibration of the sampled plant (first-order hold) after a shaped command is the
//! unshaped residual times H(z_p) = Σ hₖ z_p^{−k}, z_p = e^{(−σ+iωd)T} its pole. The
//! grid ZV puts three nonnegative taps at 0, m, m+1 with θm ≤ π < θ(m+1), θ = ωd·T, solved
//! so that H(z_p) = 0; the grid ZVD (ZVD's derivative condition: a double zero) is grid
//! ZV ⊗ grid ZV, ZVDD three of them.

use super::Shaper;
use crate::machine::{AxisDynamics, ShaperKind};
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

/// A frequency condition of an EI design, as a ratio r = f/f0.
#[derive(Clone, Copy, PartialEq)]
enum Mark {
    /// V = the tolerance with zero slope (a hump).
    Hump,
    /// V = 0 (a zero: real and imaginary part of the residual phasor).
    Zero,
}

/// An EI design's conditions in order of frequency: (mark, r, whether r is an unknown).
type Marks = [(Mark, f64, bool)];

/// Solves an EI design (Singhose, Seering & Singer): n impulses with a1 = 1 − Σ the others,
/// t1 = 0, and each of `marks` met at the axis's ζ. Unknowns: the n − 1 other amplitudes,
/// the n − 1 other times (in periods 1/f0), the free frequencies of `marks`; two equations
/// per mark (a hump: ln V − ln V_tol and ω·d ln V/dω; a zero: the phasor's real and
/// imaginary parts, in closed form by [`log_residual_and_slope`] and [`residual_phasor`]),
/// so the system is square when the marks are. Damped Newton from the undamped start
/// (`a`, `t`, the marks' r), following the solution from ζ = 0 up to the axis's ζ in steps
/// of 0.01. `None` if it does not converge to a shaper (positive amplitudes, increasing
/// times, the marks' frequencies positive and in order).
fn solve_ei(axis: AxisDynamics, vtol: f64, a: &[f64], t: &[f64], marks: &Marks) -> Option<Shaper> {
    let w0 = 2.0 * PI * axis.f0_hz;
    let n = a.len();
    let mut p: Vec<f64> = a[1..].iter().chain(&t[1..]).copied().collect();
    p.extend(marks.iter().filter(|m| m.2).map(|m| m.1));
    let dim = p.len();
    let build = |p: &[f64]| {
        let mut a = vec![1.0 - p[..n - 1].iter().sum::<f64>()];
        a.extend_from_slice(&p[..n - 1]);
        let mut t = vec![0.0];
        t.extend(p[n - 1..2 * n - 2].iter().map(|x| x / axis.f0_hz));
        let mut free = p[2 * n - 2..].iter();
        let r: Vec<f64> = marks
            .iter()
            .map(|m| if m.2 { *free.next().unwrap() } else { m.1 })
            .collect();
        (a, t, r)
    };
    let residual = |zeta: f64, p: &[f64]| {
        let (a, t, r) = build(p);
        let mut f = Vec::with_capacity(dim);
        for (m, r) in marks.iter().zip(r) {
            if m.0 == Mark::Hump {
                let (ln_v, slope) = log_residual_and_slope(&a, &t, zeta, r * w0);
                f.extend([ln_v - vtol.ln(), slope]);
            } else {
                let y = residual_phasor(&a, &t, zeta, r * w0);
                f.extend([y.re, y.im]);
            }
        }
        f
    };
    let norm = |f: &[f64]| f.iter().map(|x| x * x).sum::<f64>().sqrt();
    let is_shaper = |p: &[f64]| {
        let (a, t, r) = build(p);
        a.iter().all(|&x| x > 0.0)
            && t.windows(2).all(|w| w[1] > w[0])
            && r[0] > 0.0
            && r.windows(2).all(|w| w[1] > w[0])
    };
    assert_eq!(
        residual(0.0, &p).len(),
        dim,
        "an EI design is a square system"
    );
    let steps = (axis.zeta / 0.002).ceil().max(1.0) as usize;
    for k in 1..=steps {
        let zeta = axis.zeta * k as f64 / steps as f64;
        let mut f = residual(zeta, &p);
        for _ in 0..100 {
            if norm(&f) < 1e-14 {
                break;
            }
            let h = 1e-7;
            let mut jac = nalgebra::DMatrix::<f64>::zeros(dim, dim);
            for j in 0..dim {
                let (mut hi, mut lo) = (p.clone(), p.clone());
                hi[j] += h;
                lo[j] -= h;
                let (fh, fl) = (residual(zeta, &hi), residual(zeta, &lo));
                for i in 0..dim {
                    jac[(i, j)] = (fh[i] - fl[i]) / (2.0 * h);
                }
            }
            let step = jac.lu().solve(&nalgebra::DVector::from_vec(f.clone()))?;
            // damped: the step halved until the residual falls (it cannot, once at the
            // rounding level: then the check below decides)
            let mut lambda = 1.0;
            let mut improved = false;
            while lambda > 1e-6 {
                let q: Vec<f64> = p.iter().zip(&step).map(|(x, s)| x - lambda * s).collect();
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
    let (amplitudes, times_s, _) = build(&p);
    Some(Shaper {
        amplitudes,
        times_s,
    })
}

/// One-hump EI: three impulses with V(f0) = `vtol`, dV/df = 0 at f0 (the hump sits on
/// f0), and V = 0 at two frequencies f_l < f0 < f_h. Undamped it is the closed form
/// [(1+V)/4, (1−V)/2, (1+V)/4] at 0, T/2, T with zeros where cos(πf/f0) = −(1−V)/(1+V);
/// with damping [`solve_ei`] solves it from there. `None` where that fails;
/// [`crate::machine`]'s validation keeps (ζ, V) where it does not (tests below sweep
/// that range).
pub fn ei(axis: AxisDynamics, vtol: f64) -> Option<Shaper> {
    let xl = (-(1.0 - vtol) / (1.0 + vtol)).acos() / PI;
    let a = [(1.0 + vtol) / 4.0, (1.0 - vtol) / 2.0, (1.0 + vtol) / 4.0];
    let marks = [
        (Mark::Zero, xl, true),
        (Mark::Hump, 1.0, false),
        (Mark::Zero, 2.0 - xl, true),
    ];
    solve_ei(axis, vtol, &a, &[0.0, 0.5, 1.0], &marks)
}

/// 2-hump EI: four impulses, V = 0 at f0 and at f_l, f_h around it, a hump at the
/// tolerance (V = `vtol`, zero slope) between each pair. Undamped (Singhose et al. 1997),
/// at 0, T/2, T, 3T/2: X = (V²(√(1−V²)+1))^{1/3}, A1 = A4 = (3X² + 2X + 3V²)/(16X),
/// A2 = A3 = ½ − A1, where V(r) = |c·(2A1(4c² − 3) + 2A2)|, c = cos(πr/2): zeros at
/// c = 0, c² = (3 − A2/A1)/4, humps at c² = (3A1 − A2)/(12A1). With damping [`solve_ei`].
fn ei2(axis: AxisDynamics, v: f64) -> Option<Shaper> {
    let x = (v * v * ((1.0 - v * v).sqrt() + 1.0)).cbrt();
    let a1 = (3.0 * x * x + 2.0 * x + 3.0 * v * v) / (16.0 * x);
    let a2 = 0.5 - a1;
    let r = |c2: f64| 2.0 * c2.sqrt().acos() / PI;
    let (rz, rh) = (r((3.0 - a2 / a1) / 4.0), r((3.0 * a1 - a2) / (12.0 * a1)));
    let marks = [
        (Mark::Zero, rz, true),
        (Mark::Hump, rh, true),
        (Mark::Zero, 1.0, false),
        (Mark::Hump, 2.0 - rh, true),
        (Mark::Zero, 2.0 - rz, true),
    ];
    solve_ei(axis, v, &[a1, a2, a2, a1], &[0.0, 0.5, 1.0, 1.5], &marks)
}

/// 3-hump EI: five impulses, a hump at the tolerance on f0 and one on each side, V = 0
/// between the humps and beyond them. Undamped (Singhose et al. 1997), at 0, T/2, …, 2T:
/// A1 = A5 = (1 + 3V + 2√(2V(V+1)))/16, A2 = A4 = (1 − V)/4, A3 = 1 − 2(A1 + A2), where
/// V(r) = |2A1(2c² − 1) + 2A2·c + A3|, c = cos(πr): the side humps at c = −A2/(4A1), the
/// zeros at the roots of 4A1c² + 2A2c + A3 − 2A1. With damping [`solve_ei`].
fn ei3(axis: AxisDynamics, v: f64) -> Option<Shaper> {
    let a1 = (1.0 + 3.0 * v + 2.0 * (2.0 * v * (v + 1.0)).sqrt()) / 16.0;
    let a2 = (1.0 - v) / 4.0;
    let a3 = 1.0 - 2.0 * (a1 + a2);
    let disc = (4.0 * a2 * a2 - 16.0 * a1 * (a3 - 2.0 * a1)).sqrt();
    let r = |c: f64| c.acos() / PI;
    // r decreases with c: the zero of the larger root lies lowest
    let (z_lo, z_in) = (
        r((-2.0 * a2 + disc) / (8.0 * a1)),
        r((-2.0 * a2 - disc) / (8.0 * a1)),
    );
    let rh = r(-a2 / (4.0 * a1));
    let marks = [
        (Mark::Zero, z_lo, true),
        (Mark::Hump, rh, true),
        (Mark::Zero, z_in, true),
        (Mark::Hump, 1.0, false),
        (Mark::Zero, 2.0 - z_in, true),
        (Mark::Hump, 2.0 - rh, true),
        (Mark::Zero, 2.0 - z_lo, true),
    ];
    let a = [a1, a2, a3, a2, a1];
    solve_ei(axis, v, &a, &[0.0, 0.5, 1.0, 1.5, 2.0], &marks)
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
        ShaperKind::Ei2 => ei2(axis, ei_vtol)
            .expect("the machine's validation keeps (ζ, V) where the 2-hump EI solve converges"),
        ShaperKind::Ei3 => ei3(axis, ei_vtol)
            .expect("the machine's validation keeps (ζ, V) where the 3-hump EI solve converges"),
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
    // the 2- and 3-hump EI where they exist for this axis (the machine refuses them as
    // the axis's shaper beyond; the table leaves them out)
    let mut list: Vec<(String, Shaper)> = ALL
        .iter()
        .filter(|&&k| ei_vtol <= crate::machine::ei_max_tolerance(k, axis.zeta))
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
    use crate::machine::{EI2_LIMITS, EI3_LIMITS, EI_TOLERANCE_RANGE};
    use approx::assert_relative_eq;

    const SWEEP_V: [f64; 9] = [0.001, 0.01, 0.05, 0.1, 0.2, 0.25, 0.3, 0.4, 0.45];
    const SWEEP_ZETA: [f64; 9] = [0.0, 0.02, 0.04, 0.0641, 0.081, 0.1, 0.12, 0.135, 0.15];

    /// 2- and 3-hump EI over every (ζ, V) of the sweep that machine::EI2_LIMITS /
    /// EI3_LIMITS accept, V(f) scanned numerically over 0.05–2.5·f0: exactly 2 (3) humps
    /// below 0.8 under 1.8·f0, each at V within 1e-6 relative; the minima beside every hump (between
    /// them and around them) at most 1e-9; V(f0) = 0 (2-hump) or V (3-hump); positive
    /// amplitudes summing to 1, increasing taps from 0.
    #[test]
    fn multi_hump_ei_humps_are_at_the_tolerance_over_the_range() {
        let mut solved = 0;
        for (kind, rows, want) in [
            (ShaperKind::Ei2, &EI2_LIMITS[..], 2),
            (ShaperKind::Ei3, &EI3_LIMITS[..], 3),
        ] {
            for zeta in SWEEP_ZETA {
                let vmax = crate::machine::ei_max_tolerance(kind, zeta);
                assert!(vmax >= 0.1 && vmax <= EI_TOLERANCE_RANGE.1, "{rows:?}");
                let axis = AxisDynamics { f0_hz: 30.0, zeta };
                let mut worst: (f64, f64) = (0.0, 0.0);
                for vtol in SWEEP_V.into_iter().filter(|&v| v <= vmax) {
                    let s = design(kind, axis, 0.001, vtol).unwrap();
                    let what = format!("{kind:?} ζ {zeta} V {vtol}: {s:?}");
                    assert_eq!(s.amplitudes.len(), want + 2, "{what}");
                    assert!(s.amplitudes.iter().all(|&a| a > 0.0), "{what}");
                    assert_relative_eq!(s.amplitudes.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
                    assert_eq!(s.times_s[0], 0.0);
                    assert!(s.times_s.windows(2).all(|w| w[1] > w[0]), "{what}");
                    let (maxima, minima) = extrema(&s, axis, 0.05, 2.5);
                    // the humps of the band (above 1.8·f0 the damped lobes of the second
                    // harmonic)
                    let humps: Vec<_> = maxima
                        .iter()
                        .filter(|m| m.1 < 0.8 && m.0 < 1.8 * axis.f0_hz)
                        .collect();
                    assert_eq!(humps.len(), want, "{what}: {maxima:?}");
                    for h in &humps {
                        let off = (h.1 / vtol - 1.0).abs();
                        assert!(off < 1e-6, "{what}: hump {h:?}");
                        worst.0 = worst.0.max(off);
                        let below = minima.iter().rfind(|m| m.0 < h.0);
                        let above = minima.iter().find(|m| m.0 > h.0);
                        for m in [below, above] {
                            let m = m.unwrap_or_else(|| panic!("{what}: no minimum by {h:?}"));
                            assert!(m.1 <= 1e-9, "{what}: minimum {m:?} by {h:?}");
                            worst.1 = worst.1.max(m.1);
                        }
                    }
                    let at_f0 = s.residual_vibration(axis.f0_hz, zeta);
                    match kind {
                        ShaperKind::Ei2 => assert!(at_f0 < 1e-12, "{what}: {at_f0}"),
                        _ => assert_relative_eq!(at_f0, vtol, max_relative = 1e-9),
                    }
                    solved += 1;
                }
                eprintln!(
                    "{kind:?} ζ {zeta} V ≤ {vmax}: humps off V ≤ {:.1e} (relative), \
                     minima ≤ {:.1e}",
                    worst.0, worst.1
                );
            }
        }
        assert!(solved > 100, "{solved}");
    }

    /// Just beyond the limits the damped solve fails, so the machine's refusal is where
    /// the designs end (and not sooner than the sweep above shows).
    #[test]
    fn multi_hump_ei_limits_are_where_the_solve_ends() {
        let axis = |zeta| AxisDynamics { f0_hz: 30.0, zeta };
        assert!(ei2(axis(0.15), 0.25).is_none());
        assert!(ei2(axis(0.1), 0.45).is_none());
        assert!(ei3(axis(0.15), 0.2).is_none());
        assert!(ei3(axis(0.0641), 0.4).is_none());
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
