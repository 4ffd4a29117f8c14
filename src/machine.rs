//! The machine model: axis dynamics and the planner's limits and knobs.
//!
//! The embedded default is the paper's 2-axis Cartesian machine (DESIGN.md, "Units and
//! conventions"); `--machine FILE.json` replaces it with a file of the same shape
//! (`data/machines/paper-2dof.json`). Every value is validated before the planner sees it.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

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
    /// Cutoff in Hz; `None` means the lowest shaped f0 divided by [`Compensation::cutoff_divisor`]
    /// (the paper's fifth for `paper`, a half for `rests`).
    #[serde(default)]
    pub cutoff_hz: Option<f64>,
    /// How the low-passed distortion enters the command (docs/rests.md).
    #[serde(default)]
    pub method: CompensationMethod,
    /// `rests`: time over which the correction rises from 0 at a rest to its full value, s.
    #[serde(default = "default_ramp_s")]
    pub ramp_s: f64,
    /// `rests`: fixed-point steps that bring the shaped correction onto the low-passed
    /// distortion.
    #[serde(default = "default_iterations")]
    pub iterations: usize,
    /// `rests`: time over which the moment correction (the part of the distortion normal
    /// to the path in acceleration phases, applied where w is below 1) rises from 0 at a
    /// rest, s; 0 turns it off.
    #[serde(default = "default_moment_ramp_s")]
    pub moment_ramp_s: f64,
}

/// What the corner tolerance in mm (`tolerance_mm`, `G64 P`) is held on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ToleranceOn {
    /// The written command stays within D of the programmed path (default).
    #[default]
    Command,
    /// The written command and the predicted response of every modelled axis to it (the
    /// second-order plants of `simulate`, each axis's f0 and ζ) stay within D.
    Machine,
}

/// How the compensation is applied.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CompensationMethod {
    /// p_out = S * (p + d), d = w·LP(e)(t + τ), w = 0 at every rest: the command starts,
    /// stops and settles with the shaped one and never passes a rest (default).
    #[default]
    Rests,
    /// The paper's p_out = p̃ + LP(e) (section 4.2): lead-in before t = 0, a tail after
    /// the shaped command settles, ringing past rests.
    Paper,
}

impl Compensation {
    /// The default cutoff is the lowest shaped f0 divided by this: the paper's fifth for
    /// its own form (the unshaped correction must stay clear of f0), a half for the
    /// rest-exact form, whose correction is shaped and so keeps the shaper's zeros
    /// (measured in docs/rests.md: the resonance within 1 dB, the contour error lower).
    pub fn cutoff_divisor(&self) -> f64 {
        match self.method {
            CompensationMethod::Rests => 2.0,
            CompensationMethod::Paper => 5.0,
        }
    }
}

fn default_ramp_s() -> f64 {
    0.15
}
fn default_iterations() -> usize {
    3
}
fn default_moment_ramp_s() -> f64 {
    0.05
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
            method: CompensationMethod::Rests,
            ramp_s: default_ramp_s(),
            iterations: default_iterations(),
            moment_ramp_s: default_moment_ramp_s(),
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
    /// What the corner tolerance in mm is held on: the written command (default), or the
    /// command and the axis models' predicted response to it (src/response.rs).
    #[serde(default)]
    pub tolerance_on: ToleranceOn,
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
            line_column: None,
        };
        let finite = |field: String, p: &[f64]| {
            if p.iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_COORDINATE_MM)
            {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("{p:?}"),
                    "must be finite numbers of mm, at most 1e6 in size (float spacing beyond is coarser than the planner works to)",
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

/// A machine description that failed validation: the field (its path in the file, e.g.
/// `axes.y.zeta`), its value (empty when the file's text is at fault), and what is wrong
/// with the fix. A JSON syntax error has `line_column` and `field` "(JSON)".
#[derive(Debug, Clone, PartialEq)]
pub struct MachineError {
    pub field: String,
    pub value: String,
    pub problem: String,
    pub line_column: Option<(usize, usize)>,
}

impl std::fmt::Display for MachineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some((line, column)) = self.line_column {
            write!(f, "{line}:{column}: ")?;
        }
        if self.value.is_empty() {
            write!(f, "{}: {}", self.field, self.problem)
        } else {
            write!(f, "{} = {}: {}", self.field, self.value, self.problem)
        }
    }
}

impl std::error::Error for MachineError {}

/// The most samples one elementary piece of a plan may span (a ramp from rest to full
/// speed, a millimetre at full speed, a shaper, the compensation filter's settling): the
/// in-memory pipeline's whole budget (`pipeline::MAX_IN_MEMORY_SAMPLES`, about 14 h at
/// 1 kHz; a test keeps the two equal), so a machine that validates never asks a stage for
/// a single piece it cannot hold.
pub const SAMPLE_BUDGET: f64 = 5e7;

/// The largest |coordinate| in mm (`--start`): below it the spacing of f64 positions,
/// 2⁻⁵²·|p| (1.2e-10 mm at 1e6 mm), stays under the 1e-9 mm at which the compensation
/// cuts its lead-in and tail, so the stages can resolve what they measure.
pub const MAX_COORDINATE_MM: f64 = 1e6;

/// The vibration tolerances for which every EI design of `shapers` is a shaper (positive
/// amplitudes, taps from 0 on, humps at the tolerance): `shapers`' tests sweep it, with
/// ζ up to [`EI_MAX_ZETA`] (the 2- and 3-hump EI within [`EI2_LIMITS`], [`EI3_LIMITS`]). Beyond (V 0.5 at ζ 0.15, V 0.4 at ζ 0.2, V 0.3 at ζ 0.25) the
/// one-hump EI's solve leaves the shapers.
pub const EI_TOLERANCE_RANGE: (f64, f64) = (0.001, 0.45);

/// The largest damping ratio the EI designs are solved for over the whole
/// [`EI_TOLERANCE_RANGE`] (`shapers`' tests sweep up to it).
pub const EI_MAX_ZETA: f64 = 0.15;

/// Where the 2- and 3-hump EI designs exist on a damped axis: (ζ_max, V_max) rows, a
/// design (ζ, V) accepted when some row has ζ ≤ ζ_max and V ≤ V_max. Beyond, the
/// damped solve of `shapers` leaves the shapers (an outer zero or an amplitude is lost);
/// `shapers`' tests sweep every row's rectangle.
pub const EI2_LIMITS: [(f64, f64); 4] = [(0.0641, 0.45), (0.081, 0.4), (0.12, 0.3), (0.15, 0.2)];
/// See [`EI2_LIMITS`].
pub const EI3_LIMITS: [(f64, f64); 5] = [
    (0.02, 0.45),
    (0.081, 0.3),
    (0.1, 0.25),
    (0.12, 0.2),
    (0.15, 0.1),
];

/// The largest vibration tolerance the EI design `kind` accepts at damping ζ (≤
/// [`EI_MAX_ZETA`]): the whole [`EI_TOLERANCE_RANGE`] for the one-hump EI.
pub fn ei_max_tolerance(kind: ShaperKind, zeta: f64) -> f64 {
    let rows: &[(f64, f64)] = match kind {
        ShaperKind::Ei2 => &EI2_LIMITS,
        ShaperKind::Ei3 => &EI3_LIMITS,
        _ => return EI_TOLERANCE_RANGE.1,
    };
    rows.iter()
        .filter(|r| zeta <= r.0)
        .map(|r| r.1)
        .fold(0.0, f64::max)
}

/// A number as an error message shows it: as written for the usual magnitudes, in
/// exponent form where the plain form would run to dozens of digits (`1e300`, `1e-300`).
pub fn compact(value: f64) -> String {
    let a = value.abs();
    if a >= 1e15 || (a > 0.0 && a < 1e-12) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// What is wrong with a custom shaper of amplitudes `a` at times `t` (None: nothing).
fn custom_shaper_problem(a: &[f64], t: &[f64]) -> Option<String> {
    Some(if a.is_empty() || a.len() != t.len() {
        "needs as many amplitudes as times, at least one".to_string()
    } else if a.iter().chain(t).any(|v| !v.is_finite()) {
        "every amplitude and time must be a finite number".to_string()
    } else if (a.iter().sum::<f64>() - 1.0).abs() > 1e-9 {
        format!(
            "amplitudes must sum to 1 (they sum to {})",
            a.iter().sum::<f64>()
        )
    } else if t[0] != 0.0 || t.windows(2).any(|w| w[1] <= w[0]) {
        "times must start at 0 and increase".to_string()
    } else if *t.last().unwrap() > 1.0 {
        "the shaper must end within 1 s".to_string()
    } else {
        return None;
    })
}

/// `v` must be finite and above 0.
fn positive(field: &str, v: f64) -> Result<(), MachineError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, v, "must be a finite number greater than 0"))
    }
}

fn bad(field: &str, value: f64, problem: &str) -> MachineError {
    MachineError {
        field: field.into(),
        value: compact(value),
        problem: problem.into(),
        line_column: None,
    }
}

/// One side of a rule tying several fields: `field` (now `value`) must be below / at least
/// `bound`, the others held.
struct Term {
    field: String,
    value: f64,
    below: bool,
    bound: f64,
    unit: fn(f64, bool) -> String,
}

impl Term {
    fn below(field: &str, value: f64, bound: f64, unit: fn(f64, bool) -> String) -> Self {
        Term {
            field: field.into(),
            value,
            below: true,
            bound,
            unit,
        }
    }
    fn above(field: &str, value: f64, bound: f64, unit: fn(f64, bool) -> String) -> Self {
        Term {
            field: field.into(),
            value,
            below: false,
            bound,
            unit,
        }
    }
    fn holds(&self) -> bool {
        if self.below {
            self.value < self.bound
        } else {
            self.value >= self.bound
        }
    }
}

/// One inequality between fields, written once per field it can be read as; the first
/// term decides, the blamed one speaks.
struct Rule {
    why: String,
    terms: Vec<Term>,
}

impl Rule {
    fn check(self, given: &[&str]) -> Result<(), MachineError> {
        if self.terms[0].holds() {
            return Ok(());
        }
        let blamed = self
            .terms
            .iter()
            .find(|t| given.contains(&t.field.as_str()))
            .unwrap_or(&self.terms[0]);
        // the bound rounded towards the side that holds, so that the number given works
        let shown = (blamed.unit)(blamed.bound, !blamed.below);
        let side = if blamed.below { "below" } else { "at least" };
        Err(MachineError {
            field: blamed.field.clone(),
            value: compact(blamed.value),
            problem: format!("must be {side} {shown}: {}", self.why),
            line_column: None,
        })
    }
}

/// `x` to three significant digits, rounded up or down.
fn sig3(x: f64, up: bool) -> String {
    if !x.is_finite() || x == 0.0 {
        return format!("{x}");
    }
    let e = x.abs().log10().floor() as i32;
    let scale = 10f64.powi(2 - e);
    // a product that is a whole number but for rounding stays that number
    let m = x * scale;
    let m = if (m - m.round()).abs() < 1e-9 * m.abs() {
        m.round()
    } else if up {
        m.ceil()
    } else {
        m.floor()
    };
    let r = m / scale;
    if !(-4..6).contains(&e) {
        // the three digits as a mantissa (m / scale would show 1.4999999999999998e7)
        format!("{}e{e}", m / 100.0)
    } else {
        format!("{:.*}", (2 - e).max(0) as usize, r)
    }
}

fn fmt_t(t: f64) -> String {
    format!("{} s", compact(t))
}
fn seconds(s: f64, up: bool) -> String {
    if s >= 1.0 {
        format!("{} s", sig3(s, up))
    } else if s >= 1e-3 {
        format!("{} ms", sig3(s * 1e3, up))
    } else if s >= 1e-6 {
        format!("{} µs", sig3(s * 1e6, up))
    } else {
        format!("{} s", sig3(s, up))
    }
}
fn hertz(f: f64, up: bool) -> String {
    format!("{} Hz", sig3(f, up))
}
fn mm_s(v: f64, up: bool) -> String {
    format!("{} mm/s", sig3(v, up))
}
fn mm_s2(v: f64, up: bool) -> String {
    format!("{} mm/s²", sig3(v, up))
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
            tolerance_on: ToleranceOn::Command,
            shaper: ShaperKind::Zvd,
            axis_shapers: AxisShapers::default(),
            ei_vibration_tolerance: 0.05,
            shaper_mode: ShaperMode::PerAxis,
            compensation: Compensation::default(),
            setup: None,
        }
    }

    /// Parses a machine JSON document and validates it. The document may be partial: every
    /// field it omits, at any depth (`axes.x.zeta`, `compensation.order`), takes the
    /// embedded paper machine's value ([`Machine::paper`]); a `null` is a value (an axis
    /// without dynamics, "no limit"). A UTF-8 byte-order mark is skipped. Errors name the
    /// field by its path (`axes.y.zeta`) and, for a JSON syntax error, the line and column.
    pub fn from_json(text: &str) -> Result<Self, MachineError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let given: serde_json::Value = serde_json::from_str(text).map_err(|e| MachineError {
            field: "(JSON)".into(),
            value: String::new(),
            problem: format!("not valid JSON: {}", strip_position(&e.to_string())),
            line_column: Some((e.line(), e.column())),
        })?;
        if !given.is_object() {
            return Err(MachineError {
                field: "(file)".into(),
                value: json_kind(&given),
                problem: "a machine file is one JSON object, { \"accel_mm_s2\": 300, ... }".into(),
                line_column: None,
            });
        }
        let mut merged = serde_json::to_value(Machine::paper()).expect("a machine serializes");
        merge(&mut merged, given);
        let m: Machine = serde_path_to_error::deserialize(merged).map_err(|e| {
            let path = e.path().to_string();
            MachineError {
                field: if path == "." { "(file)".into() } else { path },
                value: String::new(),
                problem: plain_serde_message(&e.into_inner().to_string()),
                line_column: None,
            }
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
        self.validate_blaming(&[])
    }

    /// [`Machine::validate`], where a rule that ties several fields together (the sample
    /// period against an axis's f0, the acceleration against Vmax and T, ...) blames the
    /// first of them that is in `given` (the fields the user just set, e.g. by a flag),
    /// with the bound that field would have to meet; otherwise the rule's first field.
    pub fn validate_blaming(&self, given: &[&str]) -> Result<(), MachineError> {
        let t = self.sample_period_s;
        positive("sample_period_s", t)?;
        if t > 0.1 {
            return Err(bad("sample_period_s", t, "must be at most 0.1 s"));
        }
        self.validate_axes(given)?;
        self.validate_speeds(given)?;
        self.validate_planning()?;
        self.validate_shapers()?;
        self.validate_compensation()?;
        self.validate_filter(given)
    }

    /// Every axis's dynamics, and against the sample period.
    fn validate_axes(&self, given: &[&str]) -> Result<(), MachineError> {
        let t = self.sample_period_s;
        for (name, axis) in ["x", "y", "z"].iter().zip(self.axes.as_array()) {
            let Some(a) = axis else { continue };
            let f0_field = format!("axes.{name}.f0_hz");
            positive(&f0_field, a.f0_hz)?;
            if !(a.zeta.is_finite() && (0.0..1.0).contains(&a.zeta)) {
                return Err(bad(
                    &format!("axes.{name}.zeta"),
                    a.zeta,
                    "must satisfy 0 <= zeta < 1",
                ));
            }
            // The sampled command cannot carry content near Nyquist: f0·T < 1/4.
            Rule {
                why: format!(
                    "axis {name}'s resonance, f0 = {} Hz, must stay below a quarter of the \
                     sample rate 1/T, T = {}",
                    a.f0_hz,
                    fmt_t(t)
                ),
                terms: vec![
                    Term::below("sample_period_s", t, 0.25 / a.f0_hz, seconds),
                    Term::below(&f0_field, a.f0_hz, 0.25 / t, hertz),
                ],
            }
            .check(given)?;
            // The longest shapers (ZVDDD, EI3, three grid ZVs) last about two damped
            // periods: 2/(f0·√(1−ζ²)) ≤ SAMPLE_BUDGET·T.
            let fd_min = 2.0 / (SAMPLE_BUDGET * t);
            let damped = (1.0 - a.zeta * a.zeta).sqrt();
            Rule {
                why: format!(
                    "the shapers of axis {name} last up to two damped periods, \
                     2/(f0·√(1−ζ²)), which must span at most {SAMPLE_BUDGET:e} samples of T"
                ),
                terms: vec![
                    Term::above(&f0_field, a.f0_hz, fd_min / damped, hertz),
                    Term::above(
                        "sample_period_s",
                        t,
                        2.0 / (SAMPLE_BUDGET * a.f0_hz * damped),
                        seconds,
                    ),
                ],
            }
            .check(given)?;
        }
        Ok(())
    }

    /// Feeds, accelerations and the axis limits, each within the sample budget.
    fn validate_speeds(&self, given: &[&str]) -> Result<(), MachineError> {
        positive("max_feed_mm_s", self.max_feed_mm_s)?;
        positive("accel_mm_s2", self.accel_mm_s2)?;
        let rule = |r: Rule| r.check(given);
        rule(self.mm_at("max_feed_mm_s", self.max_feed_mm_s))?;
        rule(self.ramp("accel_mm_s2", self.accel_mm_s2, self.max_feed_mm_s))?;
        if let Some(v) = self.normal_accel_mm_s2 {
            positive("normal_accel_mm_s2", v)?;
            rule(self.ramp("normal_accel_mm_s2", v, self.max_feed_mm_s))?;
        }
        for (name, l) in ["x", "y", "z"].iter().zip(self.axis_limits.as_array()) {
            let field = |key: &str| format!("axis_limits.{name}.{key}");
            if let Some(v) = l.max_speed_mm_s {
                positive(&field("max_speed_mm_s"), v)?;
                rule(self.mm_at(&field("max_speed_mm_s"), v))?;
            }
            if let Some(v) = l.max_accel_mm_s2 {
                positive(&field("max_accel_mm_s2"), v)?;
                let top = l
                    .max_speed_mm_s
                    .unwrap_or(f64::INFINITY)
                    .min(self.max_feed_mm_s);
                rule(self.ramp(&field("max_accel_mm_s2"), v, top))?;
            }
            if let Some(v) = l.max_velocity_step_mm_s {
                positive(&field("max_velocity_step_mm_s"), v)?;
            }
        }
        if let Some(v) = self.rapid_mm_s {
            positive("rapid_mm_s", v)?;
            rule(self.mm_at("rapid_mm_s", v))?;
        }
        Ok(())
    }

    /// A millimetre at speed `v` (of `field`) within the sample budget:
    /// v·T·budget ≥ 1 mm.
    fn mm_at(&self, field: &str, v: f64) -> Rule {
        let t = self.sample_period_s;
        Rule {
            why: format!(
                "a millimetre at {field} must take at most {SAMPLE_BUDGET:e} samples of T = {}",
                fmt_t(t)
            ),
            terms: vec![
                Term::above(field, v, 1.0 / (SAMPLE_BUDGET * t), mm_s),
                Term::above("sample_period_s", t, 1.0 / (SAMPLE_BUDGET * v), seconds),
            ],
        }
    }

    /// The ramp from rest to `v` at acceleration `a` (of `field`) within the budget:
    /// v/(a·T) ≤ budget.
    fn ramp(&self, field: &str, a: f64, v: f64) -> Rule {
        let t = self.sample_period_s;
        Rule {
            why: format!(
                "the ramp from rest to {} mm/s at {field} = {} must take at most \
                 {SAMPLE_BUDGET:e} samples of T = {}",
                compact(v),
                compact(a),
                fmt_t(t)
            ),
            terms: vec![
                Term::above(field, a, v / (SAMPLE_BUDGET * t), mm_s2),
                Term::below(
                    "max_feed_mm_s",
                    self.max_feed_mm_s,
                    a * SAMPLE_BUDGET * t,
                    mm_s,
                ),
                Term::above("sample_period_s", t, v / (SAMPLE_BUDGET * a), seconds),
            ],
        }
    }

    /// The planner's constants and the corner tolerances.
    fn validate_planning(&self) -> Result<(), MachineError> {
        positive("eta_c", self.eta_c)?;
        positive("k_step", self.k_step)?;
        if self.k_step > 1.0 {
            return Err(bad("k_step", self.k_step, "must be at most 1"));
        }
        positive("tolerance_mm2", self.tolerance_mm2)?;
        if let Some(d) = self.tolerance_mm {
            positive("tolerance_mm", d)?;
        }
        if self.tolerance_on == ToleranceOn::Machine
            && self.axes.as_array().iter().all(Option::is_none)
        {
            return Err(MachineError {
                field: "tolerance_on".into(),
                value: "machine".into(),
                problem: "needs the dynamics of at least one axis (axes.x/y/z with f0_hz and \
                          zeta) to predict the machine's response; give them, or hold the \
                          tolerance on the command"
                    .into(),
                line_column: None,
            });
        }
        Ok(())
    }

    /// The compensation's own fields.
    fn validate_compensation(&self) -> Result<(), MachineError> {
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
        }
        positive("compensation.ramp_s", c.ramp_s)?;
        if c.ramp_s > 10.0 {
            return Err(bad(
                "compensation.ramp_s",
                c.ramp_s,
                "must be at most 10 s (the correction would never reach a short block)",
            ));
        }
        if !(c.moment_ramp_s >= 0.0 && c.moment_ramp_s <= 10.0) {
            return Err(bad(
                "compensation.moment_ramp_s",
                c.moment_ramp_s,
                "must be between 0 (off) and 10 s",
            ));
        }
        if c.iterations > 20 {
            return Err(bad(
                "compensation.iterations",
                c.iterations as f64,
                "must be at most 20 (3 bring the correction within microns)",
            ));
        }
        Ok(())
    }

    /// With compensation on, its Butterworth filter against the sample period: below
    /// Nyquist, and settled within the sample budget.
    fn validate_filter(&self, given: &[&str]) -> Result<(), MachineError> {
        let c = &self.compensation;
        let t = self.sample_period_s;
        let compensated = c.enabled && self.shaper != ShaperKind::None;
        let (true, Some(fc)) = (compensated, self.compensation_cutoff_hz()) else {
            return Ok(());
        };
        let field = if c.cutoff_hz.is_some() {
            "compensation.cutoff_hz"
        } else if c.method == CompensationMethod::Paper {
            "compensation.cutoff_hz (null: the lowest f0 / 5)"
        } else {
            "compensation.cutoff_hz (null: the lowest f0 / 2)"
        };
        // with the default cutoff, the lowest f0 is what sets it
        let lowest = ["x", "y", "z"]
            .iter()
            .zip(self.axes.as_array())
            .filter_map(|(n, a)| a.map(|a| (format!("axes.{n}.f0_hz"), a.f0_hz)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|_| c.cutoff_hz.is_none());
        let terms = |bound: f64, fc_term: Term, t_term: Term| {
            let mut v = Vec::new();
            if let Some((f, f0)) = &lowest {
                v.push(if fc_term.below {
                    Term::below(f, *f0, c.cutoff_divisor() * bound, hertz)
                } else {
                    Term::above(f, *f0, c.cutoff_divisor() * bound, hertz)
                });
            }
            v.push(fc_term);
            v.push(t_term);
            v
        };
        Rule {
            why: format!(
                "the compensation's Butterworth filter must stay below the Nyquist \
                 frequency 1/(2T), T = {}",
                fmt_t(t)
            ),
            terms: terms(
                0.5 / t,
                Term::below(field, fc, 0.5 / t, hertz),
                Term::below("sample_period_s", t, 0.5 / fc, seconds),
            ),
        }
        .check(given)?;
        // Its slowest pole, at ωc·sin(π/2n) from the imaginary axis, must decay by
        // 1e-300 (where the filter's runs stop) within the sample budget.
        let n = c.order as f64;
        let rate = 2.0 * PI * (PI / (2.0 * n)).sin();
        let r_min = 1e300f64.ln() / (rate * SAMPLE_BUDGET);
        Rule {
            why: format!(
                "the compensation's order-{} Butterworth filter at {fc} Hz must settle \
                 within {SAMPLE_BUDGET:e} samples of T = {} (fc·T ≥ {r_min:.3e}); \
                 or turn the compensation off",
                c.order,
                fmt_t(t)
            ),
            terms: terms(
                r_min / t,
                Term::above(field, fc, r_min / t, hertz),
                Term::above("sample_period_s", t, r_min / fc, seconds),
            ),
        }
        .check(given)
    }

    /// The EI tolerance and the per-axis shaper choices.
    fn validate_shapers(&self) -> Result<(), MachineError> {
        let (lo, hi) = EI_TOLERANCE_RANGE;
        let v = self.ei_vibration_tolerance;
        if !(v.is_finite() && v >= lo && v <= hi) {
            return Err(bad(
                "ei_vibration_tolerance",
                v,
                &format!(
                    "must be between {lo} and {hi} (a fraction: 0.05 is 5 %); outside it no \
                     EI shaper of this family exists"
                ),
            ));
        }
        let names = ["x", "y", "z"];
        let dynamics = self.axes.as_array();
        for (i, spec) in self.axis_shapers.as_array().into_iter().enumerate() {
            let name = names[i];
            let field = format!("axis_shapers.{name}");
            let problem = match spec {
                None => continue,
                Some(ShaperSpec::Named(ShaperKind::None)) => format!(
                    "an axis shaper cannot be none; set axes.{name} to null to leave the axis \
                     unshaped"
                ),
                Some(_) if dynamics[i].is_none() => format!(
                    "axis {name} has no dynamics (axes.{name} is null), so it cannot be shaped"
                ),
                Some(ShaperSpec::Named(_)) => continue,
                Some(ShaperSpec::Custom { custom }) => {
                    let (a, t) = (&custom.amplitudes, &custom.times_s);
                    let Some(problem) = custom_shaper_problem(a, t) else {
                        continue;
                    };
                    return Err(MachineError {
                        field,
                        value: format!("{a:?} at {t:?}"),
                        problem,
                        line_column: None,
                    });
                }
            };
            return Err(MachineError {
                field,
                value: "(set)".into(),
                problem,
                line_column: None,
            });
        }
        self.validate_ei()?;
        if let Some(setup) = &self.setup {
            setup.validate()?;
        }
        Ok(())
    }

    /// The EI designs of the axes that use one: solved up to [`EI_MAX_ZETA`], and up to
    /// the vibration tolerance where an EI shaper of the family exists.
    fn validate_ei(&self) -> Result<(), MachineError> {
        let names = ["x", "y", "z"];
        let dynamics = self.axes.as_array();
        let ei_kinds = [ShaperKind::Ei, ShaperKind::Ei2, ShaperKind::Ei3];
        for (i, axis) in dynamics.iter().enumerate() {
            let Some(a) = axis else { continue };
            let kind = match self.axis_shapers.as_array()[i] {
                Some(ShaperSpec::Named(k)) => *k,
                Some(ShaperSpec::Custom { .. }) => continue,
                None => self.shaper,
            };
            if ei_kinds.contains(&kind) && a.zeta > EI_MAX_ZETA {
                return Err(bad(
                    &format!("axes.{}.zeta", names[i]),
                    a.zeta,
                    &format!(
                        "the {} shaper is designed for 0 <= zeta <= {EI_MAX_ZETA}; choose \
                         another shaper (zvd, zvdd) for this axis",
                        kind.name()
                    ),
                ));
            }
            let vmax = ei_max_tolerance(kind, a.zeta);
            if ei_kinds.contains(&kind) && self.ei_vibration_tolerance > vmax {
                return Err(bad(
                    "ei_vibration_tolerance",
                    self.ei_vibration_tolerance,
                    &format!(
                        "the {} shaper exists for axis {} (zeta {}) only up to a vibration \
                         tolerance of {vmax}; set ei_vibration_tolerance (--ei-tolerance) \
                         between {} and {vmax}, or choose another shaper for this axis",
                        kind.name(),
                        names[i],
                        a.zeta,
                        EI_TOLERANCE_RANGE.0
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Settings that are valid but probably not what was meant, one sentence each.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if let Some(r) = self.rapid_mm_s.filter(|&r| r > self.max_feed_mm_s) {
            w.push(format!(
                "rapid_mm_s = {r} is above max_feed_mm_s = {}: G0 moves run at {} mm/s \
                 (rapids never exceed Vmax); raise max_feed_mm_s or lower rapid_mm_s",
                self.max_feed_mm_s, self.max_feed_mm_s
            ));
        }
        w
    }

    /// The compensation cutoff: the configured one, or the lowest shaped f0 divided by
    /// [`Compensation::cutoff_divisor`] (f0/5 for the paper's form, f0/2 for the
    /// rest-exact one, whose correction is shaped: docs/rests.md).
    pub fn compensation_cutoff_hz(&self) -> Option<f64> {
        let k = self.compensation.cutoff_divisor();
        self.compensation.cutoff_hz.or_else(|| {
            self.axes
                .as_array()
                .iter()
                .flatten()
                .map(|a| a.f0_hz / k)
                .min_by(|a, b| a.total_cmp(b))
        })
    }

    /// The embedded default as pretty JSON (what `data/machines/paper-2dof.json` holds).
    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).expect("a machine always serializes")
    }
}

/// Lays `given` over `base`: objects field by field (recursively), anything else replaced.
fn merge(base: &mut serde_json::Value, given: serde_json::Value) {
    match (base, given) {
        (serde_json::Value::Object(b), serde_json::Value::Object(g)) => {
            for (k, v) in g {
                match b.get_mut(&k) {
                    Some(slot) if slot.is_object() && v.is_object() => merge(slot, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, g) => *b = g,
    }
}

/// What a JSON value is, for an error message (`"0.05"`, `a number 3`, `an array`).
fn json_kind(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => "null".into(),
        serde_json::Value::Bool(b) => format!("{b}"),
        serde_json::Value::Number(n) => format!("{n}"),
        serde_json::Value::String(s) => format!("{s:?}"),
        serde_json::Value::Array(_) => "an array".into(),
        serde_json::Value::Object(_) => "an object".into(),
    }
}

/// serde_json's message without its trailing " at line L column C" (given separately).
fn strip_position(msg: &str) -> &str {
    msg.rfind(" at line ").map_or(msg, |i| &msg[..i])
}

/// serde's "invalid type: string \"0.05\", expected f64" as a person says it:
/// "expected a number, found \"0.05\"".
fn plain_serde_message(msg: &str) -> String {
    let msg = strip_position(msg);
    let Some(rest) = msg
        .strip_prefix("invalid type: ")
        .or_else(|| msg.strip_prefix("invalid value: "))
    else {
        return msg.to_string();
    };
    let Some((found, expected)) = rest.split_once(", expected ") else {
        return msg.to_string();
    };
    let found = found
        .strip_prefix("string ")
        .or_else(|| {
            found
                .strip_prefix("floating point `")
                .map(|f| f.trim_end_matches('`'))
        })
        .or_else(|| {
            found
                .strip_prefix("integer `")
                .map(|f| f.trim_end_matches('`'))
        })
        .unwrap_or(found);
    let expected = match expected {
        "f64" => "a number",
        "usize" => "a whole number (0, 1, 2, ...)",
        "a boolean" => "true or false",
        other => other,
    };
    format!("expected {expected}, found {found}")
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
    fn default_cutoff_is_lowest_f0_over_five_or_two() {
        let mut m = Machine::paper();
        let fc = m.compensation_cutoff_hz().unwrap();
        assert!((fc - 23.9 / 2.0).abs() < 1e-12);
        m.compensation.method = CompensationMethod::Paper;
        let fc = m.compensation_cutoff_hz().unwrap();
        assert!((fc - 23.9 / 5.0).abs() < 1e-12);
    }

    /// A partial file takes the paper machine's value for every field it omits, at any
    /// depth; a null is kept as a value.
    #[test]
    fn partial_files_take_the_paper_machine_for_what_they_omit() {
        let m = Machine::from_json(r#"{"accel_mm_s2": 500}"#).unwrap();
        assert_eq!(
            m,
            Machine {
                accel_mm_s2: 500.0,
                ..Machine::paper()
            }
        );
        let m = Machine::from_json(
            r#"{"axes": {"x": {"f0_hz": 30}, "y": null}, "compensation": {"order": 2}}"#,
        )
        .unwrap();
        let mut want = Machine::paper();
        want.axes.x = Some(AxisDynamics {
            f0_hz: 30.0,
            zeta: PAPER_X.zeta,
        });
        want.axes.y = None;
        want.compensation.order = 2;
        assert_eq!(m, want);
        assert_eq!(Machine::from_json("{}").unwrap(), Machine::paper());
        // a byte-order mark is skipped
        assert_eq!(Machine::from_json("\u{feff}{}").unwrap(), Machine::paper());
    }

    /// Type errors name the field by its path; syntax errors give line and column once.
    #[test]
    fn file_errors_name_the_field_path_or_the_place() {
        let e = Machine::from_json(r#"{"axes": {"y": {"zeta": "0.05"}}}"#).unwrap_err();
        assert_eq!(
            e.to_string(),
            r#"axes.y.zeta: expected a number, found "0.05""#
        );
        let e = Machine::from_json(r#"{"compensation": {"order": 2.5}}"#).unwrap_err();
        assert_eq!(e.field, "compensation.order");
        assert!(e.problem.starts_with("expected a whole number"), "{e}");
        let e = Machine::from_json(r#"{"axis_limits": {"x": {"max_sped_mm_s": 1}}}"#).unwrap_err();
        assert_eq!(e.field, "axis_limits.x.max_sped_mm_s");
        assert!(e.problem.contains("unknown field `max_sped_mm_s`"), "{e}");
        let e = Machine::from_json("{\n  \"accel_mm_s2\": 300,\n  \"k_step\" 0.1\n}").unwrap_err();
        assert_eq!(e.line_column, Some((3, 12)));
        assert!(!e.to_string().contains("line 3"), "the place once: {e}");
        let e = Machine::from_json("[1, 2]").unwrap_err();
        assert!(e.problem.contains("one JSON object"), "{e}");
    }

    #[test]
    fn a_rapid_above_vmax_is_warned_about() {
        let mut m = Machine::paper();
        assert!(m.warnings().is_empty());
        m.rapid_mm_s = Some(250.0);
        let w = m.warnings();
        assert_eq!(w.len(), 1);
        assert!(
            w[0].contains("rapid_mm_s = 250 is above max_feed_mm_s = 100"),
            "{w:?}"
        );
    }

    /// Each multi-field rule: the bound it prints for the blamed field is a value at which
    /// the rule holds (rounded to the side that holds).
    #[test]
    fn absurd_settings_are_refused_with_a_bound_that_works() {
        type Set = fn(&mut Machine, f64);
        let cases: [(&str, Set, f64); 9] = [
            ("sample_period_s", |m, v| m.sample_period_s = v, 0.01),
            ("sample_period_s", |m, v| m.sample_period_s = v, 1e-9),
            ("accel_mm_s2", |m, v| m.accel_mm_s2 = v, 1e-6),
            ("max_feed_mm_s", |m, v| m.max_feed_mm_s = v, 1e-6),
            (
                "axes.x.f0_hz",
                |m, v| m.axes.x.as_mut().unwrap().f0_hz = v,
                0.001,
            ),
            (
                "axes.x.f0_hz",
                |m, v| m.axes.x.as_mut().unwrap().f0_hz = v,
                5e-324,
            ),
            (
                "compensation.cutoff_hz",
                |m, v| m.compensation.cutoff_hz = Some(v),
                1e-9,
            ),
            (
                "axis_limits.y.max_speed_mm_s",
                |m, v| {
                    m.axis_limits.y = Some(AxisLimits {
                        max_speed_mm_s: Some(v),
                        ..Default::default()
                    })
                },
                1e-9,
            ),
            (
                "axis_limits.y.max_accel_mm_s2",
                |m, v| {
                    m.axis_limits.y = Some(AxisLimits {
                        max_accel_mm_s2: Some(v),
                        ..Default::default()
                    })
                },
                1e-9,
            ),
        ];
        for (field, set, absurd) in cases {
            let mut m = Machine::paper();
            set(&mut m, absurd);
            let e = m.validate_blaming(&[field]).unwrap_err();
            assert_eq!(e.field, field, "{e}");
            // the number after "must be below/at least"
            let shown: f64 = e
                .problem
                .split_whitespace()
                .nth(if e.problem.starts_with("must be below") {
                    3
                } else {
                    4
                })
                .unwrap()
                .parse()
                .unwrap_or_else(|_| panic!("{e}"));
            let unit = if e.problem.contains(" ms:") {
                1e-3
            } else if e.problem.contains(" µs:") {
                1e-6
            } else {
                1.0
            };
            let mut fixed = Machine::paper();
            set(&mut fixed, shown * unit);
            eprintln!("{field} = {absurd}: {e}");
            // the rule holds at the number shown (another rule may then speak)
            let why = |e: &MachineError| e.problem.split_once(": ").unwrap().1.to_string();
            if let Err(e2) = fixed.validate_blaming(&[field]) {
                assert_ne!(why(&e2), why(&e), "{e}: {} does not work", shown * unit);
            }
        }
    }

    /// The flag's own words: the sample period is blamed when it was given, the axis's
    /// f0 otherwise (DESIGN.md's T < 1/(4·f0)).
    #[test]
    fn a_rule_blames_the_field_that_was_given() {
        let mut m = Machine::paper();
        m.sample_period_s = 0.01;
        let e = m.validate_blaming(&["sample_period_s"]).unwrap_err();
        assert_eq!(e.field, "sample_period_s");
        assert!(
            e.problem
                .starts_with("must be below 6.29 ms: axis y's resonance, f0 = 39.74 Hz"),
            "{e}"
        );
        let e = m.validate_blaming(&["axes.x.f0_hz"]).unwrap_err();
        assert_eq!(e.field, "sample_period_s", "x is fine, y breaks: {e}");
        m.sample_period_s = 0.001;
        m.axes.y.as_mut().unwrap().f0_hz = 300.0;
        let e = m.validate().unwrap_err();
        assert_eq!(e.field, "sample_period_s");
        let e = m.validate_blaming(&["axes.y.f0_hz"]).unwrap_err();
        assert_eq!(e.field, "axes.y.f0_hz");
        assert!(e.problem.starts_with("must be below 250 Hz"), "{e}");
    }

    #[test]
    fn ei_tolerance_outside_the_family_is_refused_with_the_range() {
        for v in [0.0, 0.0005, 0.46, 0.9, f64::NAN] {
            let m = Machine {
                ei_vibration_tolerance: v,
                ..Machine::paper()
            };
            let e = m.validate().unwrap_err();
            assert_eq!(e.field, "ei_vibration_tolerance");
            assert!(e.problem.contains("between 0.001 and 0.45"), "{e}");
        }
        let mut m = Machine {
            shaper: ShaperKind::Ei,
            ..Machine::paper()
        };
        m.axes.x.as_mut().unwrap().zeta = 0.2;
        assert_eq!(m.validate().unwrap_err().field, "axes.x.zeta");
        m.shaper = ShaperKind::Zvd;
        assert_eq!(m.validate(), Ok(()));
    }

    /// The 2- and 3-hump EI beyond their damped limits (EI2_LIMITS, EI3_LIMITS: the paper
    /// machine's x at ζ 0.0641, y at 0.081) are refused by name, with the bound that works.
    #[test]
    fn multi_hump_ei_beyond_its_damped_limit_is_refused() {
        for (kind, v, ok, axis, bound) in [
            (ShaperKind::Ei2, 0.45, 0.4, "y", "0.4"),
            (ShaperKind::Ei3, 0.4, 0.3, "x", "0.3"),
        ] {
            let m = Machine {
                shaper: kind,
                ei_vibration_tolerance: v,
                ..Machine::paper()
            };
            let e = m.validate().unwrap_err();
            assert_eq!(e.field, "ei_vibration_tolerance", "{e}");
            assert!(e.problem.contains(&format!("axis {axis} ")), "{e}");
            assert!(
                e.problem.contains(&format!("between 0.001 and {bound}")),
                "{e}"
            );
            assert!(e.problem.contains("--ei-tolerance"), "{e}");
            let m = Machine {
                ei_vibration_tolerance: ok,
                ..m
            };
            assert_eq!(m.validate(), Ok(()));
        }
    }
}
