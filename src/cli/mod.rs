//! The command line: the shared planning flags and the helpers every subcommand uses.
//! Each subcommand lives in its own file; main.rs only parses and dispatches.

pub mod args;
pub mod check;
pub mod identify;
pub mod output;
pub mod plan;
pub mod settings;
pub mod shapers;
pub mod simulate;
pub mod stream_out;
pub mod warnings;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use cornerplan::machine::{
    CompensationMethod, Machine, ShaperKind, ShaperMode, ToleranceOn, MAX_COORDINATE_MM,
};
use cornerplan::parse::ParseOptions;
use std::path::PathBuf;

/// The planning knobs shared by every command that plans.
#[derive(Debug, Args)]
pub struct PlanningArgs {
    /// Machine description (JSON); default: the paper's machine, embedded.
    #[arg(long, value_name = "FILE.json")]
    pub machine: Option<PathBuf>,

    /// Corner deviation tolerance on δ̂ = Σₐ δ̂ₐ², in mm² (the paper's unit; default 10).
    #[arg(long, value_name = "MM2", conflicts_with = "tolerance_mm")]
    pub tolerance: Option<f64>,

    /// Corner tolerance in mm, everywhere (LinuxCNC's G64 P meaning): each junction gets
    /// the largest speed for which the written command stays within it of the programmed
    /// path, measured on the output; it overrides the program's G64 P and replaces the
    /// δ̂ regulation. Without it, a G64 P in the program sets it from there on.
    #[arg(long, value_name = "MM", value_parser = parse_positive)]
    pub tolerance_mm: Option<f64>,

    /// What the corner tolerance in mm is held on: `command`, the written command; or
    /// `machine`, the written command and the predicted response of each axis model (the
    /// second-order plants of `simulate`, each axis's f0 and ζ) driven by it, both within
    /// the tolerance. Only with a corner tolerance in mm (--tolerance-mm, G64 P).
    #[arg(long, value_enum, value_name = "ON")]
    pub tolerance_on: Option<ToleranceOnArg>,

    /// Maximum path speed Vmax, mm/s (programmed feeds above it are clamped).
    #[arg(long, value_name = "MM_S")]
    pub max_feed: Option<f64>,

    /// Path acceleration A, mm/s².
    #[arg(long, value_name = "MM_S2")]
    pub accel: Option<f64>,

    /// Output sample period T, s.
    #[arg(long, value_name = "S")]
    pub sample_period: Option<f64>,

    /// Input shaper of every shaped axis: zv, zvd, zvdd, zvddd, mzv, ei, ei2, ei3,
    /// zv-sampled, zvd-sampled, zvdd-sampled, or none (the unshaped baseline).
    #[arg(long, value_name = "NAME", value_parser = parse_shaper)]
    pub shaper: Option<ShaperKind>,

    /// Vibration tolerance of the EI shapers, as a fraction (0.05 = 5 %).
    #[arg(long, value_name = "FRACTION")]
    pub ei_tolerance: Option<f64>,

    /// Each axis its own shaper (delays aligned), or their convolution on every axis.
    #[arg(long, value_enum)]
    pub shaper_mode: Option<ModeArg>,

    /// Skip the distortion compensation (section 4.2).
    #[arg(long)]
    pub no_compensation: bool,

    /// How the distortion compensation enters the command: `rests` (default) corrects the
    /// profile before shaping and vanishes at every rest (no lead-in, no tail, no
    /// overshoot past a stop); `paper` adds the low-passed distortion after shaping
    /// (section 4.2 as published).
    #[arg(long, value_enum, value_name = "METHOD")]
    pub compensation: Option<CompensationArg>,

    /// Where the machine is before the program starts, mm.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_point)]
    pub start: Option<[f64; 3]>,

    /// Largest distance (sagitta) of an arc's chords from the arc, mm: G2/G3 are cut into
    /// chords within it before planning.
    #[arg(long, value_name = "MM", default_value_t = 0.001, value_parser = parse_positive)]
    pub arc_tolerance: f64,

    /// Drop the words of axes the machine lacks (A B C U V W, a 3D printer's E), with one
    /// warning per letter, instead of rejecting the file.
    #[arg(long, conflicts_with = "extra_axes")]
    pub ignore_extra_axes: bool,

    /// What to do with the words of axes the machine does not plan (A B C U V W, a 3D
    /// printer's E): `carry` writes them as extra output columns (a b c u v w e, those the
    /// program names), linear along each block and unshaped; `ignore` is --ignore-extra-axes.
    #[arg(long, value_enum, value_name = "HOW")]
    pub extra_axes: Option<ExtraAxes>,

    /// Read G70 as inch (G20) and G71 as mm (G21), as Heidenhain, Fagor and old Fanuc
    /// controls do; LinuxCNC (and cornerplan without this flag) refuses them.
    #[arg(long)]
    pub g70_g71_units: bool,

    /// The feed of G1/G2/G3 moves before the program's first F word, mm/min (as if the
    /// program began with that F in G21); without it such a move is refused.
    #[arg(long, value_name = "MM_PER_MIN", value_parser = parse_positive)]
    pub default_feed: Option<f64>,

    /// A folder searched for NAME.ngc when the program calls a subroutine o<NAME> it does
    /// not define (LinuxCNC's convention); repeat the flag for more folders, searched in order.
    #[arg(long, value_name = "DIR")]
    pub subroutine_path: Vec<PathBuf>,

    /// Most iterations of one O-word loop (while, do, repeat) before the program is
    /// refused as endless.
    #[arg(long, value_name = "N", default_value_t = cornerplan::parse::DEFAULT_MAX_LOOP_ITERATIONS)]
    pub max_loop_iterations: u64,
}

/// `--extra-axes`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExtraAxes {
    /// Extra output columns, linear along each block, unshaped.
    Carry,
    /// Dropped, with one warning per letter (as --ignore-extra-axes).
    Ignore,
}

/// A shaper name as the machine JSON spells it.
fn parse_shaper(s: &str) -> Result<ShaperKind, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string())).map_err(|_| {
        let names: Vec<&str> = cornerplan::shapers::ALL
            .iter()
            .map(|k| k.name())
            .chain(std::iter::once("none"))
            .collect();
        format!("unknown shaper '{s}'; one of: {}", names.join(", "))
    })
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum CompensationArg {
    Rests,
    Paper,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ToleranceOnArg {
    Command,
    Machine,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ModeArg {
    PerAxis,
    Common,
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(_) => Err(format!("expected a positive number of mm, got '{s}'")),
        Err(e) => Err(format!("'{s}' is not a number: {e}")),
    }
}

fn parse_point(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected X,Y,Z (three numbers in mm separated by commas), got '{s}'"
        ));
    }
    let mut p = [0.0; 3];
    for (v, part) in p.iter_mut().zip(parts) {
        *v = part
            .trim()
            .parse::<f64>()
            .map_err(|e| format!("'{part}' is not a number: {e}"))?;
        if !v.is_finite() {
            return Err(format!("'{part}' is not a finite number"));
        }
        if v.abs() > MAX_COORDINATE_MM {
            return Err(format!(
                "'{part}' mm is out of range: a coordinate must be within ±{MAX_COORDINATE_MM:e} mm \
                 (1 km; beyond it f64 positions are coarser than the 1e-9 mm the planner resolves)"
            ));
        }
    }
    Ok(p)
}

impl PlanningArgs {
    /// The validated machine: the file or the embedded default, with the flags applied.
    /// An error names the file once (`FILE:LINE:COLUMN` for a JSON syntax error, the field
    /// path otherwise), or the flag when a flag's value breaks a rule. Warnings about the
    /// settings go to standard error.
    pub fn machine(&self) -> Result<Machine> {
        let mut m = match &self.machine {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read machine file {}", path.display()))?;
                Machine::from_json(&text).map_err(|e| match e.line_column {
                    Some((line, column)) => {
                        anyhow::anyhow!("{}:{line}:{column}: {}", path.display(), e.problem)
                    }
                    None => anyhow::anyhow!("in machine file {}: {e}", path.display()),
                })?
            }
            None => Machine::paper(),
        };
        // (field, flag) of every flag given, for the error to speak of the flag
        let mut given: Vec<(&str, String)> = Vec::new();
        let mut flag =
            |field: &'static str, name: &str, v: f64| given.push((field, format!("{name} {v}")));
        if let Some(v) = self.tolerance {
            m.tolerance_mm2 = v;
            // the δ̂ tolerance asked for on the command line: the Eq. 17 mode
            m.tolerance_mm = None;
            flag("tolerance_mm2", "--tolerance", v);
        }
        if let Some(v) = self.tolerance_mm {
            m.tolerance_mm = Some(v);
            flag("tolerance_mm", "--tolerance-mm", v);
        }
        if let Some(v) = self.max_feed {
            m.max_feed_mm_s = v;
            flag("max_feed_mm_s", "--max-feed", v);
        }
        if let Some(v) = self.accel {
            m.accel_mm_s2 = v;
            flag("accel_mm_s2", "--accel", v);
        }
        if let Some(v) = self.sample_period {
            m.sample_period_s = v;
            flag("sample_period_s", "--sample-period", v);
        }
        if let Some(s) = self.shaper {
            // the flag sets every axis: per-axis choices of the machine file give way
            m.shaper = s;
            m.axis_shapers = Default::default();
        }
        if let Some(v) = self.ei_tolerance {
            m.ei_vibration_tolerance = v;
            flag("ei_vibration_tolerance", "--ei-tolerance", v);
        }
        if let Some(mode) = self.shaper_mode {
            m.shaper_mode = match mode {
                ModeArg::PerAxis => ShaperMode::PerAxis,
                ModeArg::Common => ShaperMode::Common,
            };
        }
        if self.no_compensation {
            m.compensation.enabled = false;
        }
        if let Some(c) = self.compensation {
            m.compensation.method = match c {
                CompensationArg::Rests => CompensationMethod::Rests,
                CompensationArg::Paper => CompensationMethod::Paper,
            };
        }
        if let Some(on) = self.tolerance_on {
            m.tolerance_on = match on {
                ToleranceOnArg::Command => ToleranceOn::Command,
                ToleranceOnArg::Machine => ToleranceOn::Machine,
            };
            let name = on.to_possible_value().map(|v| v.get_name().to_string());
            given.push((
                "tolerance_on",
                format!("--tolerance-on {}", name.unwrap_or_default()),
            ));
        }
        let fields: Vec<&str> = given.iter().map(|(f, _)| *f).collect();
        if let Err(e) = m.validate_blaming(&fields) {
            return Err(match given.iter().find(|(f, _)| *f == e.field) {
                Some((_, flag)) => anyhow::anyhow!("{flag}: {}", e.problem),
                None => match &self.machine {
                    Some(path) => anyhow::anyhow!("in machine file {}: {e}", path.display()),
                    None => anyhow::anyhow!("invalid machine settings: {e}"),
                },
            });
        }
        for w in m.warnings() {
            eprintln!("cornerplan: warning: {w}");
        }
        Ok(m)
    }

    /// How the program is read on `machine` (whose `setup` gives the stored machine state).
    pub fn parse_options(&self, machine: &Machine) -> ParseOptions {
        ParseOptions {
            start_mm: self.start.unwrap_or([0.0; 3]),
            arc_tolerance_mm: self.arc_tolerance,
            ignore_extra_axes: self.ignore_extra_axes || self.extra_axes == Some(ExtraAxes::Ignore),
            carry_extra_axes: self.extra_axes == Some(ExtraAxes::Carry),
            g70_g71_units: self.g70_g71_units,
            default_feed_mm_min: self.default_feed,
            subroutine_path: self.subroutine_path.clone(),
            max_loop_iterations: self.max_loop_iterations,
            setup: machine.setup.clone(),
        }
    }
}

/// How a run ends: 0 all good, 1 some input failed, 2 usage or configuration error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Exit {
    Ok = 0,
    InputFailed = 1,
    Usage = 2,
}

impl Exit {
    /// The code of two outcomes together: the worse one wins.
    pub fn merge(self, other: Exit) -> Exit {
        self.max(other)
    }

    /// The code of a run whose files gave `rows`.
    pub fn of_rows(rows: &[cornerplan::batch::Row]) -> Exit {
        use cornerplan::batch::Status;
        rows.iter()
            .map(|r| match r.status {
                Status::Ok => Exit::Ok,
                Status::Failed => Exit::InputFailed,
            })
            .fold(Exit::Ok, Exit::merge)
    }
}

#[cfg(test)]
mod exit_tests {
    use super::Exit::{self, *};
    use cornerplan::batch::Row;

    #[test]
    fn exit_codes_merge_to_the_worst() {
        let rows = [
            Row::ok("a/b.nc".into(), 12, 3456, 1.25, 2.5, 1),
            Row::failed("c.ngc".into(), "c.ngc:3:5: unsupported word G41", 0),
        ];
        assert_eq!(Ok.merge(Ok), Ok);
        assert_eq!(Ok.merge(InputFailed), InputFailed);
        assert_eq!(Usage.merge(InputFailed), Usage);
        assert_eq!(InputFailed.merge(Usage), Usage);
        assert_eq!(Ok as u8, 0);
        assert_eq!(InputFailed as u8, 1);
        assert_eq!(Usage as u8, 2);
        assert_eq!(Exit::of_rows(&rows[..1]), Ok);
        assert_eq!(Exit::of_rows(&rows), InputFailed);
        assert_eq!(Exit::of_rows(&[]), Ok);
    }
}

pub use args::{mistyped_subcommand, preflight, with_defaults, UsageError};
pub use output::{write_atomically, Staged};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_point_parses() {
        assert_eq!(parse_point("1,2.5,-3").unwrap(), [1.0, 2.5, -3.0]);
        assert!(parse_point("1,2").is_err());
        assert!(parse_point("1,x,3").is_err());
        assert!(parse_point("1,inf,3").is_err());
        assert_eq!(parse_positive("0.01").unwrap(), 0.01);
        for bad in ["0", "-1", "nan", "inf", "x"] {
            assert!(parse_positive(bad).is_err(), "{bad}");
        }
    }
}
