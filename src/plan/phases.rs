//! The trapezoidal feed profile of one block between its two junction speeds: the phases
//! the planner's δ̂ estimates read and the renderer evaluates (re-exported by
//! [`crate::profile`], which lays them into runs).

/// Phases shorter than this are ignored as events (DESIGN.md).
pub const MIN_PHASE_S: f64 = 1e-9;

/// The feed profile of one block between its entry and exit speeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phases {
    pub length_mm: f64,
    pub v_in: f64,
    pub v_peak: f64,
    pub v_out: f64,
    pub accel: f64,
    pub t_acc: f64,
    pub t_cruise: f64,
    pub t_dec: f64,
    /// 0.5·accel, and the distances at the end of the acceleration and of the cruise:
    /// the constants of [`Phases::distance_at`], evaluated once.
    half_a: f64,
    s_acc: f64,
    s_cruise_end: f64,
}

impl Phases {
    /// Trapezoid (or triangle when the block is too short to reach `v_max`) from `v_in`
    /// to `v_out` at acceleration `accel`. The look-ahead guarantees
    /// |v_out² − v_in²| ≤ 2·accel·length; rounding beyond that is absorbed.
    pub fn new(length_mm: f64, v_in: f64, v_out: f64, v_max: f64, accel: f64) -> Self {
        let triangle = ((2.0 * accel * length_mm + v_in * v_in + v_out * v_out) / 2.0).sqrt();
        let v_peak = triangle.min(v_max).max(v_in).max(v_out);
        let d_acc = (v_peak * v_peak - v_in * v_in) / (2.0 * accel);
        let d_dec = (v_peak * v_peak - v_out * v_out) / (2.0 * accel);
        let cruise = (length_mm - d_acc - d_dec).max(0.0);
        let t_cruise = if v_peak > 0.0 { cruise / v_peak } else { 0.0 };
        let t_acc = (v_peak - v_in) / accel;
        let half_a = 0.5 * accel;
        let s_acc = t_acc * (v_in + half_a * t_acc);
        Phases {
            length_mm,
            v_in,
            v_peak,
            v_out,
            accel,
            t_acc,
            t_cruise,
            t_dec: (v_peak - v_out) / accel,
            half_a,
            s_acc,
            s_cruise_end: s_acc + v_peak * t_cruise,
        }
    }

    /// Acceleration along the block at time τ after its start, mm/s² (0 outside the block
    /// and while cruising).
    pub fn accel_at(&self, tau: f64) -> f64 {
        if tau < 0.0 || self.length_mm <= 0.0 {
            0.0
        } else if tau < self.t_acc {
            self.accel
        } else if tau < self.t_acc + self.t_cruise {
            0.0
        } else if tau < self.duration() {
            -self.accel
        } else {
            0.0
        }
    }

    /// Time to run the block.
    pub fn duration(&self) -> f64 {
        self.t_acc + self.t_cruise + self.t_dec
    }

    /// Distance along the block at time τ after its start, clamped to [0, L]: the one
    /// evaluator of p(t) (section 4.3's trapezoid, piecewise quadratic in τ).
    #[inline(always)]
    pub fn distance_at(&self, tau: f64) -> f64 {
        let s = if tau <= 0.0 {
            0.0
        } else if self.accelerating(tau) {
            self.distance_accelerating(tau)
        } else if self.cruising(tau) {
            self.distance_cruising(tau)
        } else {
            self.distance_decelerating(tau)
        };
        self.clamp_distance(s)
    }

    /// τ lies in the acceleration (for τ > 0; true, then false as τ grows).
    #[inline(always)]
    pub fn accelerating(&self, tau: f64) -> bool {
        tau < self.t_acc
    }

    /// τ lies before the deceleration (true, then false as τ grows).
    #[inline(always)]
    pub fn cruising(&self, tau: f64) -> bool {
        tau - self.t_acc < self.t_cruise
    }

    /// [`Phases::distance_at`]'s quadratic of the acceleration, before the clamp.
    #[inline(always)]
    pub fn distance_accelerating(&self, tau: f64) -> f64 {
        tau * (self.v_in + self.half_a * tau)
    }

    /// [`Phases::distance_at`]'s line of the cruise, before the clamp.
    #[inline(always)]
    pub fn distance_cruising(&self, tau: f64) -> f64 {
        self.s_acc + self.v_peak * (tau - self.t_acc)
    }

    /// [`Phases::distance_at`]'s quadratic of the deceleration (held at its end), before
    /// the clamp.
    #[inline(always)]
    pub fn distance_decelerating(&self, tau: f64) -> f64 {
        let td = ((tau - self.t_acc) - self.t_cruise).min(self.t_dec);
        self.s_cruise_end + td * (self.v_peak - self.half_a * td)
    }

    /// A distance clamped to [0, L]: f64::clamp without its min ≤ max check (the same
    /// result: L ≥ 0, s never NaN).
    #[inline(always)]
    pub fn clamp_distance(&self, s: f64) -> f64 {
        if s < 0.0 {
            0.0
        } else if s > self.length_mm {
            self.length_mm
        } else {
            s
        }
    }

    /// Path speed at time τ after the block's start.
    pub fn speed_at(&self, tau: f64) -> f64 {
        if tau < self.t_acc {
            self.v_in + self.accel * tau.max(0.0)
        } else if tau < self.t_acc + self.t_cruise {
            self.v_peak
        } else {
            (self.v_peak - self.accel * (tau - self.t_acc - self.t_cruise)).max(self.v_out)
        }
    }

    /// The phases that last at least [`MIN_PHASE_S`], as (duration, path acceleration).
    pub fn segments(&self) -> impl Iterator<Item = (f64, f64)> {
        [
            (self.t_acc, self.accel),
            (self.t_cruise, 0.0),
            (self.t_dec, -self.accel),
        ]
        .into_iter()
        .filter(|(d, _)| *d >= MIN_PHASE_S)
    }

    /// Path acceleration of the first phase that counts (0 if none does).
    pub fn first_accel(&self) -> f64 {
        self.segments().next().map_or(0.0, |s| s.1)
    }

    /// Path acceleration of the last phase that counts (0 if none does).
    pub fn last_accel(&self) -> f64 {
        self.segments().last().map_or(0.0, |s| s.1)
    }
}
