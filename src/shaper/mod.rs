//! Input shapers and how they are laid on the axes (DESIGN.md, "ZVD shaper").
//!
//! A shaper is a train of impulses (Aᵢ, tᵢ) with ΣAᵢ = 1. Shaping the velocity and
//! integrating equals, in continuous time, shaping the position:
//! p̃(t) = Σ Aᵢ·p(t − tᵢ − Δ), evaluated from the analytic profile at the shifted times,
//! so it is exact for impulse times off the sample grid and cannot drift.

use crate::machine::{AxisDynamics, Machine, ShaperKind, ShaperMode, ShaperSpec};
pub mod designs;
use designs as shapers;
use std::f64::consts::PI;

/// A train of impulses with positive amplitudes summing to 1, times ascending from 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Shaper {
    pub amplitudes: Vec<f64>,
    pub times_s: Vec<f64>,
}

impl Shaper {
    /// The identity: one unit impulse at t = 0 (an unshaped axis).
    pub fn identity() -> Self {
        Shaper {
            amplitudes: vec![1.0],
            times_s: vec![0.0],
        }
    }

    /// ZVD shaper (Singer & Seering 1990; the paper's section 2):
    /// K = exp(−ζπ/√(1−ζ²)), A = [1, 2K, K²]/(1+K)², t = [0, Td/2, Td], Td = 2π/ωd.
    pub fn zvd(axis: AxisDynamics) -> Self {
        let AxisDynamics { f0_hz, zeta } = axis;
        let root = (1.0 - zeta * zeta).sqrt();
        let k = (-zeta * PI / root).exp();
        let wd = 2.0 * PI * f0_hz * root;
        let td = 2.0 * PI / wd;
        let norm = (1.0 + k) * (1.0 + k);
        Shaper {
            amplitudes: vec![1.0 / norm, 2.0 * k / norm, k * k / norm],
            times_s: vec![0.0, td / 2.0, td],
        }
    }

    /// The convolution of two shapers (every pair of impulses), equal times merged.
    pub fn convolve(&self, other: &Shaper) -> Shaper {
        let mut pairs: Vec<(f64, f64)> = Vec::with_capacity(self.len() * other.len());
        for (a, t) in self.amplitudes.iter().zip(&self.times_s) {
            for (b, u) in other.amplitudes.iter().zip(&other.times_s) {
                pairs.push((t + u, a * b));
            }
        }
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut out = Shaper {
            amplitudes: Vec::new(),
            times_s: Vec::new(),
        };
        for (t, a) in pairs {
            match out.times_s.last() {
                Some(&last) if (t - last).abs() <= 1e-15 => {
                    *out.amplitudes.last_mut().unwrap() += a
                }
                _ => {
                    out.times_s.push(t);
                    out.amplitudes.push(a);
                }
            }
        }
        out
    }

    /// Number of impulses.
    pub fn len(&self) -> usize {
        self.amplitudes.len()
    }

    /// Whether the shaper has no impulse (never, for a valid shaper).
    pub fn is_empty(&self) -> bool {
        self.amplitudes.is_empty()
    }

    /// Mean delay τ = Σ Aᵢ tᵢ: how late the shaped command runs at cruise.
    pub fn mean_delay(&self) -> f64 {
        self.amplitudes
            .iter()
            .zip(&self.times_s)
            .map(|(a, t)| a * t)
            .sum()
    }

    /// Time of the last impulse, t_last.
    pub fn duration(&self) -> f64 {
        *self.times_s.last().unwrap_or(&0.0)
    }

    /// Second central moment Σ Aᵢ (tᵢ − τ)²: how much the shaper spreads a corner.
    pub fn variance(&self) -> f64 {
        let tau = self.mean_delay();
        self.amplitudes
            .iter()
            .zip(&self.times_s)
            .map(|(a, t)| a * (t - tau) * (t - tau))
            .sum()
    }

    /// Residual vibration V(f, ζ) of the plant after the impulse train, relative to a
    /// single unit impulse (Singer & Seering 1990): e^{−ζω t_N}·|Σ Aᵢ e^{ζω tᵢ} e^{iωd tᵢ}|.
    pub fn residual_vibration(&self, f_hz: f64, zeta: f64) -> f64 {
        let w = 2.0 * PI * f_hz;
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let tn = self.duration();
        let (mut c, mut s) = (0.0, 0.0);
        for (a, t) in self.amplitudes.iter().zip(&self.times_s) {
            let e = a * (zeta * w * (t - tn)).exp();
            c += e * (wd * t).cos();
            s += e * (wd * t).sin();
        }
        c.hypot(s)
    }
}

/// The shaping laid on the three axes X, Y, Z: each axis's shaper (identity if the axis
/// is not shaped) and its alignment delay Δₐ = τ − τₐ (DESIGN.md, "Keeping the axes in
/// step"), so every axis's command runs τ late at cruise.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisShaping {
    pub shapers: [Shaper; 3],
    pub delays_s: [f64; 3],
    /// Which axes are shaped for their own dynamics (they get a deviation estimate).
    pub shaped: [bool; 3],
    /// Which axes get the distortion compensation: the shaped ones, and in common mode
    /// every axis (all are filtered alike).
    pub compensated: [bool; 3],
    /// The common delay τ.
    pub tau_s: f64,
}

impl AxisShaping {
    /// No shaping at all, no delays (`--shaper none`).
    pub fn none() -> Self {
        AxisShaping {
            shapers: [Shaper::identity(), Shaper::identity(), Shaper::identity()],
            delays_s: [0.0; 3],
            shaped: [false; 3],
            compensated: [false; 3],
            tau_s: 0.0,
        }
    }

    /// The shaping the machine asks for: each axis with dynamics gets its shaper (the
    /// machine's `shaper`, or its entry in `axis_shapers`), or in common mode the
    /// convolution of all of them.
    pub fn for_machine(machine: &Machine) -> Self {
        if machine.shaper == ShaperKind::None {
            return Self::none();
        }
        let dynamics = machine.axes.as_array();
        let overrides = machine.axis_shapers.as_array();
        let own: Vec<Option<Shaper>> = (0..3)
            .map(|a| {
                let d = dynamics[a]?;
                match overrides[a] {
                    Some(ShaperSpec::Custom { custom }) => Some(Shaper {
                        amplitudes: custom.amplitudes.clone(),
                        times_s: custom.times_s.clone(),
                    }),
                    Some(ShaperSpec::Named(kind)) => shapers::design(
                        *kind,
                        d,
                        machine.sample_period_s,
                        machine.ei_vibration_tolerance,
                    ),
                    None => shapers::design(
                        machine.shaper,
                        d,
                        machine.sample_period_s,
                        machine.ei_vibration_tolerance,
                    ),
                }
            })
            .collect();
        let shaped = [own[0].is_some(), own[1].is_some(), own[2].is_some()];
        if !shaped.iter().any(|&s| s) {
            return Self::none();
        }
        let shapers: [Shaper; 3] = match machine.shaper_mode {
            ShaperMode::PerAxis => {
                std::array::from_fn(|a| own[a].clone().unwrap_or_else(Shaper::identity))
            }
            ShaperMode::Common => {
                let common = own
                    .iter()
                    .flatten()
                    .fold(Shaper::identity(), |acc, s| acc.convolve(s));
                // every axis, Z included, filtered the same way (DESIGN.md, "Common mode"):
                // lines stay exactly on their lines in 3-D too
                std::array::from_fn(|_| common.clone())
            }
        };
        // Compensation follows the shaper: in common mode every axis gets the same
        // correction, so a 3-D line stays on its line after compensation as well.
        let compensated = match machine.shaper_mode {
            ShaperMode::PerAxis => shaped,
            ShaperMode::Common => [true; 3],
        };
        let tau = (0..3)
            .filter(|&a| shaped[a])
            .map(|a| shapers[a].mean_delay())
            .fold(0.0, f64::max);
        let delays_s = std::array::from_fn(|a| tau - shapers[a].mean_delay());
        AxisShaping {
            shapers,
            delays_s,
            shaped,
            compensated,
            tau_s: tau,
        }
    }

    /// Whether any axis is shaped.
    pub fn is_shaped(&self) -> bool {
        self.shaped.iter().any(|&s| s)
    }

    /// How long after the programmed motion ends every axis's command has finished:
    /// maxₐ(Δₐ + t_last,ₐ).
    pub fn settle_s(&self) -> f64 {
        (0..3)
            .map(|a| self.delays_s[a] + self.shapers[a].duration())
            .fold(0.0, f64::max)
    }

    /// The safety pause at plunges, retracts and G0↔G1 changes (DESIGN.md, "Safety
    /// around Z and rapids"): maxₐ(Δₐ + t_last,ₐ) − minₐ Δₐ.
    pub fn safety_pause_s(&self) -> f64 {
        if !self.is_shaped() {
            return 0.0;
        }
        let min_delay = self.delays_s.iter().copied().fold(f64::INFINITY, f64::min);
        self.settle_s() - min_delay
    }

    /// The shaped axes' longest t_last: the reach of a deviation estimate window.
    pub fn window_s(&self) -> f64 {
        (0..3)
            .filter(|&a| self.shaped[a])
            .map(|a| self.shapers[a].duration())
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    use crate::machine::{PAPER_X as X, PAPER_Y as Y};

    /// DESIGN.md's reference values (9 digits).
    #[test]
    fn zvd_matches_design_reference() {
        let x = Shaper::zvd(X);
        for (got, want) in x
            .amplitudes
            .iter()
            .zip([0.302805083, 0.494944390, 0.202250526])
        {
            assert_relative_eq!(*got, want, max_relative = 2e-9);
        }
        for (got, want) in x.times_s.iter().zip([0.0, 0.0209636142, 0.0419272284]) {
            assert_relative_eq!(*got, want, epsilon = 1e-12, max_relative = 5e-9);
        }
        assert_relative_eq!(x.mean_delay(), 0.0188556, max_relative = 1e-5);
        let y = Shaper::zvd(Y);
        for (got, want) in y
            .amplitudes
            .iter()
            .zip([0.317512558, 0.491939938, 0.190547504])
        {
            assert_relative_eq!(*got, want, max_relative = 2e-9);
        }
        for (got, want) in y.times_s.iter().zip([0.0, 0.0126232603, 0.0252465207]) {
            assert_relative_eq!(*got, want, epsilon = 1e-12, max_relative = 5e-9);
        }
        assert_relative_eq!(y.mean_delay(), 0.0110205, max_relative = 1e-5);
    }

    /// Closed form of the mean delay, τ = K·Td/(1+K), and ΣA = 1.
    #[test]
    fn zvd_mean_delay_closed_form() {
        for axis in [
            X,
            Y,
            AxisDynamics {
                f0_hz: 7.0,
                zeta: 0.3,
            },
            AxisDynamics {
                f0_hz: 100.0,
                zeta: 0.0,
            },
        ] {
            let s = Shaper::zvd(axis);
            let root = (1.0 - axis.zeta * axis.zeta).sqrt();
            let k = (-axis.zeta * PI / root).exp();
            let td = 1.0 / (axis.f0_hz * root);
            assert_relative_eq!(s.mean_delay(), k * td / (1.0 + k), max_relative = 1e-13);
            assert_relative_eq!(s.amplitudes.iter().sum::<f64>(), 1.0, epsilon = 1e-15);
        }
    }

    /// The continuous-time residual vibration of ZVD at its design point is zero, and so
    /// is its derivative in frequency (checked by a central difference).
    #[test]
    fn zvd_residual_vibration_at_f0_is_zero() {
        for axis in [X, Y] {
            let s = Shaper::zvd(axis);
            assert!(s.residual_vibration(axis.f0_hz, axis.zeta) < 1e-12);
            let h = 1e-4 * axis.f0_hz;
            let slope = (s.residual_vibration(axis.f0_hz + h, axis.zeta)
                - s.residual_vibration(axis.f0_hz - h, axis.zeta))
                / (2.0 * h);
            assert!(slope.abs() < 1e-6, "slope {slope}");
            // Off-design it is not zero: the test can fail.
            assert!(s.residual_vibration(1.3 * axis.f0_hz, axis.zeta) > 1e-3);
        }
    }

    #[test]
    fn common_shaper_is_nine_impulses_with_summed_delay() {
        let c = Shaper::zvd(X).convolve(&Shaper::zvd(Y));
        assert_eq!(c.len(), 9);
        assert_relative_eq!(c.mean_delay(), 0.0188556 + 0.0110205, max_relative = 1e-4);
        assert_relative_eq!(c.mean_delay(), 0.02988, max_relative = 2e-4);
        assert_relative_eq!(c.amplitudes.iter().sum::<f64>(), 1.0, epsilon = 1e-15);
        // Variances add under convolution.
        assert_relative_eq!(
            c.variance(),
            Shaper::zvd(X).variance() + Shaper::zvd(Y).variance(),
            max_relative = 1e-12
        );
        assert_relative_eq!(Shaper::zvd(X).variance(), 2.18e-4, max_relative = 5e-3);
        assert_relative_eq!(Shaper::zvd(Y).variance(), 0.78e-4, max_relative = 1e-2);
    }

    #[test]
    fn alignment_and_pause_on_the_paper_machine() {
        let s = AxisShaping::for_machine(&Machine::paper());
        assert_relative_eq!(s.tau_s, Shaper::zvd(X).mean_delay(), max_relative = 1e-15);
        assert_eq!(s.delays_s[0], 0.0);
        assert_relative_eq!(s.delays_s[1], 0.0188556 - 0.0110205, max_relative = 1e-4);
        assert_relative_eq!(s.delays_s[2], s.tau_s);
        for a in 0..3 {
            assert_relative_eq!(
                s.shapers[a].mean_delay() + s.delays_s[a],
                s.tau_s,
                max_relative = 1e-14
            );
        }
        // DESIGN.md: 41.9 ms on the paper's machine.
        assert_relative_eq!(s.safety_pause_s(), 0.0419272284, max_relative = 1e-8);
        let mut m = Machine::paper();
        m.shaper_mode = ShaperMode::Common;
        let c = AxisShaping::for_machine(&m);
        assert_eq!(c.delays_s[0], 0.0);
        assert_eq!(c.delays_s[1], 0.0);
        assert_eq!(
            c.delays_s[2], 0.0,
            "common mode: Z gets the common shaper, no extra delay"
        );
        assert_eq!(c.shapers[2], c.shapers[0]);
    }
}
