//! The machine model: axis dynamics and the planner's limits and knobs.
//!
//! The embedded default is the paper's 2-axis Cartesian machine (DESIGN.md, "Units and
//! conventions"); `--machine FILE.json` replaces it with a file of the same shape
//! (`data/machines/paper-2dof.json`). Every value is validated before the planner sees it.

use serde::{Deserialize, Serialize};

/// Dynamics of one axis: the unity-gain second-order plant the shaper is tuned to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisDynamics {
    /// Undamped natural frequency f0 in Hz (ω0 = 2π f0).
    pub f0_hz: f64,
    /// Damping ratio ζ, 0 ≤ ζ < 1.
    pub zeta: f64,
}

/// X of the paper's machine (DESIGN.md, "Units and conventions").
pub const PAPER_X: AxisDynamics = AxisDynamics {
    f0_hz: 23.9,
    zeta: 0.0641,
};
/// Y of the paper's machine.
pub const PAPER_Y: AxisDynamics = AxisDynamics {
    f0_hz: 39.74,
    zeta: 0.081,
};

/// The machine's axes. An axis without dynamics is not shaped (Z by default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    pub x: Option<AxisDynamics>,
    pub y: Option<AxisDynamics>,
    #[serde(default)]
    pub z: Option<AxisDynamics>,
}

impl Axes {
    /// The axes in X, Y, Z order.
    pub fn as_array(&self) -> [Option<AxisDynamics>; 3] {
        [self.x, self.y, self.z]
    }
}

/// Limits of one axis (any may be absent). Block feeds and accelerations are lowered so
/// that along the block's direction no axis exceeds its own (as grbl limits acceleration
/// per axis); a junction's speed so that no axis's velocity steps by more than its limit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisLimits {
    #[serde(default)]
    pub max_speed_mm_s: Option<f64>,
    #[serde(default)]
    pub max_accel_mm_s2: Option<f64>,
    /// Largest velocity step of the axis at a junction, mm/s.
    #[serde(default)]
    pub max_velocity_step_mm_s: Option<f64>,
}

/// Per-axis limits of X, Y and Z.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisLimitsSet {
    #[serde(default)]
    pub x: Option<AxisLimits>,
    #[serde(default)]
    pub y: Option<AxisLimits>,
    #[serde(default)]
    pub z: Option<AxisLimits>,
}

impl AxisLimitsSet {
    pub fn as_array(&self) -> [AxisLimits; 3] {
        [
            self.x.unwrap_or_default(),
            self.y.unwrap_or_default(),
            self.z.unwrap_or_default(),
        ]
    }
}

/// Which shaper the shaped axes get (formulas and sources in `shapers`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShaperKind {
    /// Zero vibration, two impulses.
    Zv,
    /// Zero-vibration-derivative shaper, three impulses (the paper's, section 2).
    Zvd,
    /// ZV with two derivatives, four impulses.
    Zvdd,
    /// ZV with three derivatives, five impulses.
    Zvddd,
    /// Modified ZV, three impulses 3/8 of a period apart.
    Mzv,
    /// Extra-insensitive, three impulses, residual = the vibration tolerance at f0.
    Ei,
    /// Two-hump extra-insensitive, four impulses.
    Ei2,
    /// Three-hump extra-insensitive, five impulses.
    Ei3,
    /// ZV with taps on the sample grid, exact for the sampled plant.
    ZvSampled,
    /// ZVD with taps on the sample grid (a double zero on the sampled plant's pole).
    ZvdSampled,
    /// ZVDD with taps on the sample grid.
    ZvddSampled,
    /// No shaping at all: the unshaped baseline (DESIGN.md: no δ̂, no alignment, no
    /// compensation, no lead-in).
    None,
}

impl ShaperKind {
    /// The name used in the JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ShaperKind::Zv => "zv",
            ShaperKind::Zvd => "zvd",
            ShaperKind::Zvdd => "zvdd",
            ShaperKind::Zvddd => "zvddd",
            ShaperKind::Mzv => "mzv",
            ShaperKind::Ei => "ei",
            ShaperKind::Ei2 => "ei2",
            ShaperKind::Ei3 => "ei3",
            ShaperKind::ZvSampled => "zv-sampled",
            ShaperKind::ZvdSampled => "zvd-sampled",
            ShaperKind::ZvddSampled => "zvdd-sampled",
            ShaperKind::None => "none",
        }
    }
}

/// A user-given shaper: impulse amplitudes (summing to 1) and times (ascending from 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CustomShaper {
    pub amplitudes: Vec<f64>,
    pub times_s: Vec<f64>,
}

/// The shaper of one axis in the machine file: a named design or a custom train.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ShaperSpec {
    Named(ShaperKind),
    Custom { custom: CustomShaper },
}

/// Per-axis shaper choices that override `shaper` for that axis.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisShapers {
    #[serde(default)]
    pub x: Option<ShaperSpec>,
    #[serde(default)]
    pub y: Option<ShaperSpec>,
    #[serde(default)]
    pub z: Option<ShaperSpec>,
}

impl AxisShapers {
    pub fn as_array(&self) -> [Option<&ShaperSpec>; 3] {
        [self.x.as_ref(), self.y.as_ref(), self.z.as_ref()]
    }
}

/// How the shapers are laid on the axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShaperMode {
    /// Each shaped axis its own shaper, delays aligned (default).
    PerAxis,
    /// The convolution of the shaped axes' shapers on every shaped axis (the paper's
    /// simulation setting).
    Common,
}

/// Distortion compensation (section 4.2): zero-phase Butterworth low-pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Compensation {
    /// Whether to compensate at all.
    #[serde(default = "default_true")]
    pub enabled: bool,
    /// Butterworth order.
    #[serde(default = "default_order")]
    pub order: usize,
    /// Cutoff in Hz; `None` means the lowest shaped f0 divided by 5 (the paper's fifth).
    #[serde(default)]
    pub cutoff_hz: Option<f64>,
}

fn default_true() -> bool {
    true
}
fn default_order() -> usize {
    4
}

impl Default for Compensation {
    fn default() -> Self {
        Compensation {
            enabled: true,
            order: 4,
            cutoff_hz: None,
        }
    }
}

/// The whole machine description (the JSON file's shape).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Machine {
    /// Free text naming the machine.
    #[serde(default)]
    pub name: String,
    pub axes: Axes,
    /// Path (tangential) acceleration A, mm/s².
    pub accel_mm_s2: f64,
    /// Normal acceleration limit for the curvature cap, mm/s² (default: A).
    #[serde(default)]
    pub normal_accel_mm_s2: Option<f64>,
    /// Maximum path speed Vmax, mm/s. Programmed feeds above it are clamped.
    pub max_feed_mm_s: f64,
    /// Per-axis speed, acceleration and velocity-step limits (Vmax and A stay the path's).
    #[serde(default)]
    pub axis_limits: AxisLimitsSet,
    /// Speed of G0 moves, mm/s (default: Vmax; never above Vmax).
    #[serde(default)]
    pub rapid_mm_s: Option<f64>,
    /// Output sample period T, s.
    pub sample_period_s: f64,
    /// c of η(q) = tanh(c·(1 − |q|/π)) (Eq. 20 with the sign settled in DESIGN.md).
    pub eta_c: f64,
    /// Step by which k is lowered in the regulation loop (section 4.1).
    pub k_step: f64,
    /// Tolerance on δ̂ = Σₐ δ̂ₐ², mm² (the paper's unit and numbers).
    pub tolerance_mm2: f64,
    /// Corner tolerance in mm (LinuxCNC's G64 P meaning: the written command stays within
    /// this distance of the programmed path); set, it applies to every junction and
    /// replaces the δ̂ regulation (null: Eq. 17 mode, unless the program sets G64 P).
    #[serde(default)]
    pub tolerance_mm: Option<f64>,
    /// The shaper of every shaped axis (unless `axis_shapers` says otherwise).
    #[serde(default = "default_shaper")]
    pub shaper: ShaperKind,
    /// Per-axis shaper overrides (named or custom).
    #[serde(default)]
    pub axis_shapers: AxisShapers,
    /// Vibration tolerance of the EI shapers (fraction, default 0.05).
    #[serde(default = "default_vtol")]
    pub ei_vibration_tolerance: f64,
    #[serde(default = "default_mode")]
    pub shaper_mode: ShaperMode,
    #[serde(default)]
    pub compensation: Compensation,
    /// The machine state a G-code program may rely on (stored work offsets, G28/G30
    /// positions, tool table, spin-up time); absent: LinuxCNC's start-up state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setup: Option<Setup>,
}

/// One tool of the machine file's tool table: its length offsets, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tool {
    /// Tool number (the T word).
    pub t: u32,
    /// Length offset along Z (what G43 adds to Z).
    #[serde(default)]
    pub z_mm: f64,
    /// Offset along X (lathe tools; G43 adds it to X).
    #[serde(default)]
    pub x_mm: f64,
}

/// Stored machine state: what LinuxCNC keeps in its parameter file and tool table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// Work offsets by coordinate system ("G54" … "G59.3"): X, Y, Z of its origin in
    /// machine coordinates, mm. A system not listed has offset 0 (and a program that
    /// selects it is warned).
    #[serde(default)]
    pub g5x_offsets: std::collections::BTreeMap<String, [f64; 3]>,
    /// The G28 position, machine coordinates, mm.
    #[serde(default)]
    pub g28_mm: Option<[f64; 3]>,
    /// The G30 position, machine coordinates, mm.
    #[serde(default)]
    pub g30_mm: Option<[f64; 3]>,
    /// Where the machine is after homing (grbl `$H`), machine coordinates, mm (default 0).
    #[serde(default)]
    pub home_mm: Option<[f64; 3]>,
    /// The tool table; absent: every tool has offset 0 (with a warning when used).
    #[serde(default)]
    pub tools: Option<Vec<Tool>>,
    /// Time the spindle takes to reach speed after M3/M4, s: a dwell there (default 0).
    #[serde(default)]
    pub spin_up_s: Option<f64>,
}

/// The codes `Setup::g5x_offsets` may name, in LinuxCNC's order.
pub const WORK_SYSTEMS: [&str; 9] = [
    "G54", "G55", "G56", "G57", "G58", "G59", "G59.1", "G59.2", "G59.3",
];

impl Setup {
    /// Checks every value: finite, known coordinate systems, unique tools, a sane spin-up.
    pub fn validate(&self) -> Result<(), MachineError> {
        let bad = |field: String, value: String, problem: &str| MachineError {
            field,
            value,
            problem: problem.into(),
        };
        let finite = |field: String, p: &[f64]| {
            if p.iter().all(|v| v.is_finite() && v.abs() <= 1e9) {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("{p:?}"),
                    "must be finite numbers of mm, at most 1e9 in size",
                ))
            }
        };
        for (name, p) in &self.g5x_offsets {
            if !WORK_SYSTEMS.contains(&name.as_str()) {
                return Err(bad(
                    format!("setup.g5x_offsets.{name}"),
                    format!("{p:?}"),
                    "is not a work coordinate system: use G54, G55, G56, G57, G58, G59, G59.1, G59.2 or G59.3",
                ));
            }
            finite(format!("setup.g5x_offsets.{name}"), p)?;
        }
        for (field, p) in [
            ("setup.g28_mm", self.g28_mm),
            ("setup.g30_mm", self.g30_mm),
            ("setup.home_mm", self.home_mm),
        ] {
            if let Some(p) = p {
                finite(field.into(), &p)?;
            }
        }
        if let Some(tools) = &self.tools {
            for (i, t) in tools.iter().enumerate() {
                finite(format!("setup.tools[{i}]"), &[t.z_mm, t.x_mm])?;
                if tools[..i].iter().any(|u| u.t == t.t) {
                    return Err(bad(
                        format!("setup.tools[{i}].t"),
                        t.t.to_string(),
                        "tool number listed twice: keep one entry per tool",
                    ));
                }
            }
        }
        if let Some(s) = self.spin_up_s {
            if !(s.is_finite() && (0.0..=600.0).contains(&s)) {
                return Err(bad(
                    "setup.spin_up_s".into(),
                    s.to_string(),
                    "must be between 0 and 600 s",
                ));
            }
        }
        Ok(())
    }
}

fn default_shaper() -> ShaperKind {
    ShaperKind::Zvd
}
fn default_vtol() -> f64 {
    0.05
}
fn default_mode() -> ShaperMode {
    ShaperMode::PerAxis
}

/// A machine description that failed validation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("machine: {field} = {value}: {problem}")]
pub struct MachineError {
    pub field: String,
    pub value: String,
    pub problem: String,
}

impl Default for Machine {
    fn default() -> Self {
        Machine::paper()
    }
}

impl Machine {
    /// The paper's machine (Cho et al. 2018, section 5–6), with T = 1 ms.
    pub fn paper() -> Self {
        Machine {
            name: "paper 2-DOF Cartesian machine (Cho et al. 2018)".into(),
            axes: Axes {
                x: Some(PAPER_X),
                y: Some(PAPER_Y),
                z: None,
            },
            accel_mm_s2: 300.0,
            normal_accel_mm_s2: None,
            max_feed_mm_s: 100.0,
            axis_limits: AxisLimitsSet::default(),
            rapid_mm_s: None,
            sample_period_s: 0.001,
            eta_c: 3.0,
            k_step: 0.05,
            tolerance_mm2: 10.0,
            tolerance_mm: None,
            shaper: ShaperKind::Zvd,
            axis_shapers: AxisShapers::default(),
            ei_vibration_tolerance: 0.05,
            shaper_mode: ShaperMode::PerAxis,
            compensation: Compensation::default(),
            setup: None,
        }
    }

    /// Parses a machine JSON document and validates it.
    pub fn from_json(text: &str) -> Result<Self, MachineError> {
        let m: Machine = serde_json::from_str(text).map_err(|e| MachineError {
            field: "(file)".into(),
            value: format!("line {} column {}", e.line(), e.column()),
            problem: e.to_string(),
        })?;
        m.validate()?;
        Ok(m)
    }

    /// The normal acceleration limit A_n of the curvature cap.
    pub fn normal_accel(&self) -> f64 {
        self.normal_accel_mm_s2.unwrap_or(self.accel_mm_s2)
    }

    /// The G0 speed, never above Vmax.
    pub fn rapid_speed(&self) -> f64 {
        self.rapid_mm_s
            .unwrap_or(self.max_feed_mm_s)
            .min(self.max_feed_mm_s)
    }

    /// Checks every value; the error names the field, its value and the rule.
    pub fn validate(&self) -> Result<(), MachineError> {
        fn bad(field: &str, value: f64, problem: &str) -> MachineError {
            MachineError {
                field: field.into(),
                value: format!("{value}"),
                problem: problem.into(),
            }
        }
        let positive = |field: &str, v: f64| -> Result<(), MachineError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, v, "must be a finite number greater than 0"))
            }
        };
        for (name, axis) in ["x", "y", "z"].iter().zip(self.axes.as_array()) {
            if let Some(a) = axis {
                positive(&format!("axes.{name}.f0_hz"), a.f0_hz)?;
                if !(a.zeta.is_finite() && (0.0..1.0).contains(&a.zeta)) {
                    return Err(bad(
                        &format!("axes.{name}.zeta"),
                        a.zeta,
                        "must satisfy 0 <= zeta < 1",
                    ));
                }
                // The sampled command cannot carry content near Nyquist.
                if a.f0_hz * self.sample_period_s >= 0.25 && self.sample_period_s > 0.0 {
                    return Err(bad(
                        &format!("axes.{name}.f0_hz"),
                        a.f0_hz,
                        "must be below a quarter of the sample rate (1/sample_period_s/4)",
                    ));
                }
            }
        }
        positive("accel_mm_s2", self.accel_mm_s2)?;
        if let Some(v) = self.normal_accel_mm_s2 {
            positive("normal_accel_mm_s2", v)?;
        }
        positive("max_feed_mm_s", self.max_feed_mm_s)?;
        for (name, l) in ["x", "y", "z"].iter().zip(self.axis_limits.as_array()) {
            for (key, v) in [
                ("max_speed_mm_s", l.max_speed_mm_s),
                ("max_accel_mm_s2", l.max_accel_mm_s2),
                ("max_velocity_step_mm_s", l.max_velocity_step_mm_s),
            ] {
                if let Some(v) = v {
                    positive(&format!("axis_limits.{name}.{key}"), v)?;
                }
            }
        }
        if let Some(v) = self.rapid_mm_s {
            positive("rapid_mm_s", v)?;
        }
        positive("sample_period_s", self.sample_period_s)?;
        if self.sample_period_s > 0.1 {
            return Err(bad(
                "sample_period_s",
                self.sample_period_s,
                "must be at most 0.1 s",
            ));
        }
        positive("eta_c", self.eta_c)?;
        positive("k_step", self.k_step)?;
        if self.k_step > 1.0 {
            return Err(bad("k_step", self.k_step, "must be at most 1"));
        }
        positive("tolerance_mm2", self.tolerance_mm2)?;
        if let Some(d) = self.tolerance_mm {
            positive("tolerance_mm", d)?;
        }
        if !(self.ei_vibration_tolerance.is_finite()
            && self.ei_vibration_tolerance > 0.0
            && self.ei_vibration_tolerance < 0.5)
        {
            return Err(bad(
                "ei_vibration_tolerance",
                self.ei_vibration_tolerance,
                "must be between 0 and 0.5 (a fraction: 0.05 is 5 %)",
            ));
        }
        for (name, spec) in ["x", "y", "z"].iter().zip(self.axis_shapers.as_array()) {
            let field = format!("axis_shapers.{name}");
            match spec {
                None => {}
                Some(ShaperSpec::Named(ShaperKind::None)) => {
                    return Err(MachineError { field, value: "none".into(), problem: "an axis shaper cannot be none; set axes.{name} to null to leave the axis unshaped".replace("{name}", name) });
                }
                Some(_)
                    if self.axes.as_array()
                        [["x", "y", "z"].iter().position(|n| n == name).unwrap()]
                    .is_none() =>
                {
                    return Err(MachineError { field, value: "(set)".into(), problem: format!("axis {name} has no dynamics (axes.{name} is null), so it cannot be shaped") });
                }
                Some(ShaperSpec::Named(_)) => {}
                Some(ShaperSpec::Custom { custom }) => {
                    let (a, t) = (&custom.amplitudes, &custom.times_s);
                    let problem = if a.is_empty() || a.len() != t.len() {
                        Some("needs as many amplitudes as times, at least one".to_string())
                    } else if a.iter().chain(t).any(|v| !v.is_finite()) {
                        Some("every amplitude and time must be a finite number".to_string())
                    } else if (a.iter().sum::<f64>() - 1.0).abs() > 1e-9 {
                        Some(format!(
                            "amplitudes must sum to 1 (they sum to {})",
                            a.iter().sum::<f64>()
                        ))
                    } else if t[0] != 0.0 || t.windows(2).any(|w| w[1] <= w[0]) {
                        Some("times must start at 0 and increase".to_string())
                    } else if *t.last().unwrap() > 1.0 {
                        Some("the shaper must end within 1 s".to_string())
                    } else {
                        None
                    };
                    if let Some(problem) = problem {
                        return Err(MachineError {
                            field,
                            value: format!("{a:?} at {t:?}"),
                            problem,
                        });
                    }
                }
            }
        }
        let c = &self.compensation;
        if !(1..=12).contains(&c.order) {
            return Err(bad(
                "compensation.order",
                c.order as f64,
                "must be between 1 and 12",
            ));
        }
        if let Some(fc) = c.cutoff_hz {
            positive("compensation.cutoff_hz", fc)?;
            if fc * self.sample_period_s >= 0.5 {
                return Err(bad(
                    "compensation.cutoff_hz",
                    fc,
                    "must be below the Nyquist frequency",
                ));
            }
        }
        if let Some(setup) = &self.setup {
            setup.validate()?;
        }
        Ok(())
    }

    /// The compensation cutoff: the configured one, or the lowest shaped f0 / 5.
    pub fn compensation_cutoff_hz(&self) -> Option<f64> {
        self.compensation.cutoff_hz.or_else(|| {
            self.axes
                .as_array()
                .iter()
                .flatten()
                .map(|a| a.f0_hz / 5.0)
                .min_by(|a, b| a.total_cmp(b))
        })
    }

    /// The embedded default as pretty JSON (what `data/machines/paper-2dof.json` holds).
    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).expect("a machine always serializes")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_json_is_the_embedded_default() {
        let text = include_str!("../data/machines/paper-2dof.json");
        assert_eq!(Machine::from_json(text).unwrap(), Machine::paper());
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let mut v: serde_json::Value =
            serde_json::from_str(&Machine::paper().to_json_pretty()).unwrap();
        v["acel_mm_s2"] = 1.0.into();
        let err = Machine::from_json(&v.to_string()).unwrap_err();
        assert!(err.problem.contains("unknown field"), "{err}");
    }

    #[test]
    fn every_bad_value_is_named() {
        type Change = Box<dyn Fn(&mut Machine)>;
        let cases: Vec<(&str, Change)> = vec![
            (
                "axes.x.f0_hz",
                Box::new(|m| m.axes.x.as_mut().unwrap().f0_hz = 0.0),
            ),
            (
                "axes.y.zeta",
                Box::new(|m| m.axes.y.as_mut().unwrap().zeta = 1.0),
            ),
            (
                "axes.x.zeta",
                Box::new(|m| m.axes.x.as_mut().unwrap().zeta = -0.1),
            ),
            ("accel_mm_s2", Box::new(|m| m.accel_mm_s2 = -3.0)),
            ("max_feed_mm_s", Box::new(|m| m.max_feed_mm_s = f64::NAN)),
            ("sample_period_s", Box::new(|m| m.sample_period_s = 0.0)),
            ("tolerance_mm2", Box::new(|m| m.tolerance_mm2 = 0.0)),
            ("tolerance_mm", Box::new(|m| m.tolerance_mm = Some(-0.05))),
            ("k_step", Box::new(|m| m.k_step = 0.0)),
            ("eta_c", Box::new(|m| m.eta_c = f64::INFINITY)),
            ("compensation.order", Box::new(|m| m.compensation.order = 0)),
            (
                "compensation.cutoff_hz",
                Box::new(|m| m.compensation.cutoff_hz = Some(600.0)),
            ),
        ];
        for (field, change) in cases {
            let mut m = Machine::paper();
            change(&mut m);
            let err = m.validate().unwrap_err();
            assert_eq!(err.field, field, "{err}");
        }
    }

    #[test]
    fn per_axis_and_custom_shapers_parse_and_validate() {
        let mut v: serde_json::Value =
            serde_json::from_str(&Machine::paper().to_json_pretty()).unwrap();
        v["axis_shapers"] = serde_json::json!({
            "x": "ei",
            "y": {"custom": {"amplitudes": [0.5, 0.5], "times_s": [0.0, 0.0126]}}
        });
        let m = Machine::from_json(&v.to_string()).unwrap();
        assert_eq!(m.axis_shapers.x, Some(ShaperSpec::Named(ShaperKind::Ei)));
        let bad_cases = [
            (
                serde_json::json!({"y": {"custom": {"amplitudes": [0.5, 0.4], "times_s": [0.0, 0.01]}}}),
                "sum to 1",
            ),
            (
                serde_json::json!({"y": {"custom": {"amplitudes": [0.5, 0.5], "times_s": [0.01, 0.0]}}}),
                "start at 0",
            ),
            (
                serde_json::json!({"y": {"custom": {"amplitudes": [1.0], "times_s": []}}}),
                "as many",
            ),
            (serde_json::json!({"x": "none"}), "cannot be none"),
            (serde_json::json!({"z": "zvd"}), "no dynamics"),
        ];
        for (spec, problem) in bad_cases {
            v["axis_shapers"] = spec;
            let err = Machine::from_json(&v.to_string()).unwrap_err();
            assert!(err.problem.contains(problem), "{err}");
            assert!(err.field.starts_with("axis_shapers."), "{err}");
        }
    }

    #[test]
    fn default_cutoff_is_lowest_f0_over_five() {
        let fc = Machine::paper().compensation_cutoff_hz().unwrap();
        assert!((fc - 23.9 / 5.0).abs() < 1e-12);
    }
}
