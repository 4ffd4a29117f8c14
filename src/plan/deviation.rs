//! The corner deviation estimate (section 3, Eq. 9–17), with every event in the window
//! superposed (DESIGN.md, "Corner deviation estimate").
//!
//! For a shaped axis with shaper (Aᵢ, tᵢ) and plant (ω0, ζ), s̃ and r̃ are the plant's
//! responses to the shaped unit step and shaped unit ramp. With e(u) = 1 − s(u) the
//! unshaped step error, E(x) = ∫₀ˣ e and F(x) = ∫₀ˣ E (both closed form),
//!   I_s(w) = Σ Aᵢ [min(w, tᵢ) + E((w − tᵢ)⁺)],
//!   I_r(w) = Σ Aᵢ [min(w, tᵢ)²/2 + tᵢ (w − tᵢ)⁺ + F((w − tᵢ)⁺)].
//! Both are tabulated once per axis on [0, t_last] and read by cubic Hermite
//! interpolation with their exact derivatives, so each event costs a few multiply-adds.

use crate::machine::AxisDynamics;
use crate::shape::Shaper;
use std::f64::consts::PI;

/// The closed-form step-error integrals of one plant.
#[derive(Debug, Clone, Copy)]
struct Plant {
    /// λ = −σ + iωd, as (re, im).
    lambda: (f64, f64),
    /// c = 1 − iσ/ωd, so that e(u) = Re[c·e^{λu}].
    c: (f64, f64),
}

fn cmul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}
fn cdiv(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let d = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
}

impl Plant {
    fn new(axis: AxisDynamics) -> Self {
        let w0 = 2.0 * PI * axis.f0_hz;
        let sigma = axis.zeta * w0;
        let wd = w0 * (1.0 - axis.zeta * axis.zeta).sqrt();
        Plant {
            lambda: (-sigma, wd),
            c: (1.0, -sigma / wd),
        }
    }

    /// (e(x), E(x), F(x)) for x ≥ 0.
    fn integrals(&self, x: f64) -> (f64, f64, f64) {
        let (re, im) = self.lambda;
        let mag = (re * x).exp();
        let ex = (mag * (im * x).cos(), mag * (im * x).sin());
        let e = cmul(self.c, ex).0;
        let em1 = (ex.0 - 1.0, ex.1);
        let big_e = cmul(self.c, cdiv(em1, self.lambda)).0;
        let l2 = cmul(self.lambda, self.lambda);
        let f_inner = (
            cdiv(em1, l2).0 - cdiv((x, 0.0), self.lambda).0,
            cdiv(em1, l2).1 - cdiv((x, 0.0), self.lambda).1,
        );
        let big_f = cmul(self.c, f_inner).0;
        (e, big_e, big_f)
    }
}

/// Table of I_s, I_r (and their derivatives) for one shaped axis.
#[derive(Debug, Clone)]
pub struct AxisIntegrals {
    shaper: Shaper,
    plant: Plant,
    window_s: f64,
    step: f64,
    /// Per knot: [I_s, I_s', I_r, I_r'] (a fixed length, so a clamped knot index needs no
    /// bounds check).
    table: Box<[[f64; 4]; KNOTS + 1]>,
}

/// Knots of the table; with exact derivatives the cubic Hermite error is far below 1e-9.
const KNOTS: usize = 2048;

impl AxisIntegrals {
    /// Tabulates the axis's integrals over its shaper's window [0, t_last].
    pub fn new(shaper: &Shaper, axis: AxisDynamics) -> Self {
        let mut me = AxisIntegrals {
            shaper: shaper.clone(),
            plant: Plant::new(axis),
            window_s: shaper.duration(),
            step: shaper.duration() / KNOTS as f64,
            table: Box::new([[0.0; 4]; KNOTS + 1]),
        };
        for k in 0..=KNOTS {
            me.table[k] = me.exact(k as f64 * me.step);
        }
        me
    }

    /// The estimate window t_last of this axis.
    pub fn window_s(&self) -> f64 {
        self.window_s
    }

    /// [I_s(w), I_s'(w), I_r(w), I_r'(w)] from the closed forms.
    pub fn exact(&self, w: f64) -> [f64; 4] {
        let mut out = [0.0; 4];
        for (&a, &t) in self.shaper.amplitudes.iter().zip(&self.shaper.times_s) {
            if w <= t {
                out[0] += a * w;
                out[1] += a;
                out[2] += a * w * w / 2.0;
                out[3] += a * w;
            } else {
                let (e, big_e, big_f) = self.plant.integrals(w - t);
                out[0] += a * (t + big_e);
                out[1] += a * e;
                out[2] += a * (t * t / 2.0 + t * (w - t) + big_f);
                out[3] += a * (t + big_e);
            }
        }
        out
    }

    /// (I_s(w), I_r(w)) by Hermite interpolation; 0 for w ≤ 0.
    // Inlined into the δ̂ walk: a call there spills every live float register.
    #[inline(always)]
    pub fn lookup(&self, w: f64) -> (f64, f64) {
        if w <= 0.0 {
            return (0.0, 0.0);
        }
        if self.step == 0.0 {
            return (0.0, 0.0);
        }
        self.interpolate(w)
    }

    /// [`AxisIntegrals::lookup`] for 0 < w (so the table has a step).
    #[inline(always)]
    fn interpolate(&self, w: f64) -> (f64, f64) {
        let x = (w / self.step).min(KNOTS as f64);
        // 0 < x ≤ KNOTS: the narrow cast floors it as the wide one would, with less
        // saturation code
        let k = (x as i32 as usize).min(KNOTS - 1);
        let u = x - k as f64;
        let (p, q) = (&self.table[k], &self.table[k + 1]);
        let h = self.step;
        let u2 = u * u;
        let u3 = u2 * u;
        let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
        let h10 = u3 - 2.0 * u2 + u;
        let h01 = -2.0 * u3 + 3.0 * u2;
        let h11 = u3 - u2;
        let is = h00 * p[0] + h10 * h * p[1] + h01 * q[0] + h11 * h * q[1];
        let ir = h00 * p[2] + h10 * h * p[3] + h01 * q[2] + h11 * h * q[3];
        (is, ir)
    }
}

/// An event of the axis velocity command: a step `s` (mm/s, per axis) and a slope change
/// `r` (mm/s², per axis) at time `tau_s` after the junction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    pub tau_s: f64,
    pub step: [f64; 3],
    pub slope: [f64; 3],
}

/// The estimator of every shaped axis.
#[derive(Debug, Clone)]
pub struct Estimator {
    /// Per axis X, Y, Z: the integrals if the axis is shaped.
    pub axes: [Option<AxisIntegrals>; 3],
}

impl Estimator {
    /// δ̂ₐ for each axis from the events of one window (Eq. 17 superposed); events at or
    /// past an axis's window end do not count (half-open window).
    pub fn per_axis(&self, events: &[Event]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (a, integrals) in self.axes.iter().enumerate() {
            let Some(ax) = integrals else { continue };
            let w = ax.window_s();
            let mut d = 0.0;
            for e in events {
                if e.tau_s >= w {
                    continue;
                }
                let (is, ir) = ax.lookup(w - e.tau_s);
                d += e.step[a] * is + e.slope[a] * ir;
            }
            out[a] = d;
        }
        out
    }

    /// Adds one event's terms to δ̂ₐ per axis: [`Estimator::per_axis`] one event at a time,
    /// with the same expressions, so summing events in order gives the same bits.
    // Inlined into the δ̂ walk, like the lookups.
    #[inline(always)]
    pub fn add(&self, d: &mut [f64; 3], tau_s: f64, step: [f64; 3], slope: [f64; 3]) {
        for (a, integrals) in self.axes.iter().enumerate() {
            let Some(ax) = integrals else { continue };
            let w = ax.window_s();
            if tau_s >= w {
                continue;
            }
            // tau_s < w: w − tau_s > 0, and the window is not empty
            let (is, ir) = ax.interpolate(w - tau_s);
            d[a] += step[a] * is + slope[a] * ir;
        }
    }

    /// The longest window of the shaped axes.
    pub fn window_s(&self) -> f64 {
        self.axes
            .iter()
            .flatten()
            .map(|a| a.window_s())
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    use crate::machine::{PAPER_X as X, PAPER_Y as Y};

    /// DESIGN.md's reference values at w = t_last (6 significant digits).
    #[test]
    fn design_reference_values() {
        let x = AxisIntegrals::new(&Shaper::zvd(X), X);
        let y = AxisIntegrals::new(&Shaper::zvd(Y), Y);
        let common = Shaper::zvd(X).convolve(&Shaper::zvd(Y));
        let cx = AxisIntegrals::new(&common, X);
        let cy = AxisIntegrals::new(&common, Y);
        let cases = [
            (&x, 0.0197093, 0.000567352),
            (&y, 0.0116693, 0.000203158),
            (&cx, 0.0307299, 0.00148811),
            (&cy, 0.0305250, 0.00145247),
        ];
        for (ax, is, ir) in cases {
            let (gs, gr) = ax.lookup(ax.window_s());
            assert_relative_eq!(gs, is, max_relative = 5e-6);
            assert_relative_eq!(gr, ir, max_relative = 5e-6);
        }
    }

    /// scipy reference (tests/data/deviation_integrals.json, numerical ODE integration)
    /// at several window lengths, to 1e-9 relative.
    #[test]
    fn scipy_reference_vectors() {
        let text = include_str!("../../tests/data/deviation_integrals.json");
        let v: serde_json::Value = serde_json::from_str(text).unwrap();
        let cases = v["cases"].as_array().expect("cases");
        assert_eq!(cases.len(), 4);
        for case in cases {
            let axis = AxisDynamics {
                f0_hz: case["f0_hz"].as_f64().unwrap(),
                zeta: case["zeta"].as_f64().unwrap(),
            };
            let floats = |key: &str| -> Vec<f64> {
                case[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            };
            let shaper = Shaper {
                amplitudes: floats("shaper_A"),
                times_s: floats("shaper_t"),
            };
            let ax = AxisIntegrals::new(&shaper, axis);
            let (ws, is_ref, ir_ref) = (floats("w"), floats("I_s"), floats("I_r"));
            for ((&w, &is_want), &ir_want) in ws.iter().zip(&is_ref).zip(&ir_ref) {
                let [is, _, ir, _] = ax.exact(w);
                assert_relative_eq!(is, is_want, max_relative = 1e-9);
                assert_relative_eq!(ir, ir_want, max_relative = 1e-9);
                if w <= ax.window_s() {
                    let (ls, lr) = ax.lookup(w);
                    assert_relative_eq!(ls, is, max_relative = 1e-10);
                    assert_relative_eq!(lr, ir, max_relative = 1e-10);
                }
            }
        }
    }

    /// The table agrees with the closed form between knots.
    #[test]
    fn table_interpolation_is_accurate() {
        let ax = AxisIntegrals::new(&Shaper::zvd(X), X);
        for i in 1..997 {
            let w = ax.window_s() * i as f64 / 997.0;
            let [is, _, ir, _] = ax.exact(w);
            let (ls, lr) = ax.lookup(w);
            assert!((ls - is).abs() < 1e-13, "I_s at {w}");
            assert!((lr - ir).abs() < 1e-15, "I_r at {w}");
        }
    }

    /// E(∞) = 2ζ/ω0 (the plant's ramp lag), and the derivatives are the integrands.
    #[test]
    fn plant_integrals_closed_form_checks() {
        let p = Plant::new(X);
        let w0 = 2.0 * PI * X.f0_hz;
        let (_, e_inf, _) = p.integrals(50.0);
        assert_relative_eq!(e_inf, 2.0 * X.zeta / w0, max_relative = 1e-12);
        let (e0, big_e0, f0) = p.integrals(0.0);
        assert_relative_eq!(e0, 1.0, epsilon = 1e-15);
        assert!(big_e0.abs() < 1e-16 && f0.abs() < 1e-18);
        let h = 1e-6;
        for x in [0.003, 0.02, 0.1] {
            let d_e = (p.integrals(x + h).1 - p.integrals(x - h).1) / (2.0 * h);
            let d_f = (p.integrals(x + h).2 - p.integrals(x - h).2) / (2.0 * h);
            assert_relative_eq!(d_e, p.integrals(x).0, epsilon = 1e-8);
            assert_relative_eq!(d_f, p.integrals(x).1, epsilon = 1e-10);
        }
    }
}
