//! The whole pipeline on one program held in memory: parse → plan → profile → shape →
//! compensate. Each stage is its own module; this one only chains them.

use crate::compensate::Butterworth;
use crate::machine::{Machine, ShaperKind, ShaperMode};
use crate::parse::{parse, Command, ParseError, ParseOptions};
use crate::plan::{build_path, Plan, PlanWarning, Planner};
use crate::shape::AxisShaping;
use crate::tolerance_mm;
use crate::trajectory::{render, Trajectory};
use crate::write::Report;

/// Why a program could not be planned.
#[derive(Debug, Clone, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Parse(#[from] ParseError),
    #[error(
        "{file}: the program has no motion (no move that changes the position); nothing to plan"
    )]
    NoMotion { file: String },
    #[error(
        "{file}: the command would have about {samples} samples ({hours:.1} h at the sample period), more than \
         the {limit} this in-memory run holds; check for a tiny feed or a huge G4 dwell (the longest \
         block or dwell is near line {line}), or plan it with the streaming output of a plain `cornerplan FILE -o OUT`"
    )]
    TooLong {
        file: String,
        samples: u64,
        hours: f64,
        limit: u64,
        line: usize,
    },
}

/// The most samples an in-memory run builds (about 5 GB of working memory; 14 h at 1 kHz).
pub const MAX_IN_MEMORY_SAMPLES: u64 = 50_000_000;

/// Refuses plans whose command would not fit in memory, before any sample is made.
fn check_size(
    plan: &Plan,
    machine: &Machine,
    shaping: &AxisShaping,
    file: &str,
) -> Result<(), Error> {
    let runs = crate::profile::runs(plan);
    // every run: its motion, the shaper's settle and a generous lead-in and tail
    let per_run = shaping.settle_s() + 10.0;
    let dwell: f64 = plan.path.junctions.iter().map(|j| j.dwell_s).sum();
    let total_s: f64 = runs.iter().map(|r| r.end_s + per_run).sum::<f64>() + dwell;
    let samples = (total_s / machine.sample_period_s).min(1e18) as u64;
    if samples <= MAX_IN_MEMORY_SAMPLES {
        return Ok(());
    }
    // the longest block or dwell, to point at
    let mut line = 0;
    let mut longest = 0.0;
    for r in &runs {
        for (i, ph) in r.phases.iter().enumerate() {
            if ph.duration() > longest {
                longest = ph.duration();
                line = plan.path.blocks[r.first_block + i].line;
            }
        }
    }
    for j in &plan.path.junctions {
        if j.dwell_s > longest {
            longest = j.dwell_s;
            line = j.line;
        }
    }
    Err(Error::TooLong {
        file: file.to_string(),
        samples,
        hours: total_s / 3600.0,
        limit: MAX_IN_MEMORY_SAMPLES,
        line,
    })
}

/// A planned and rendered program.
#[derive(Debug, Clone)]
pub struct Output {
    pub plan: Plan,
    pub shaping: AxisShaping,
    pub trajectory: Trajectory,
    /// Parser and planner warnings, in line order.
    pub warnings: Vec<PlanWarning>,
    /// The corner tolerance in mm, when any junction carries one.
    pub tolerance: Option<ToleranceInfo>,
}

/// What the mm-tolerance search found ([`crate::tolerance_mm`]).
#[derive(Debug, Clone)]
pub struct ToleranceInfo {
    /// Measured deviation of the written command near every junction, mm.
    pub measured_mm: Vec<f64>,
    /// The same of the axis models' predicted response (None without a model).
    pub response_mm: Option<Vec<f64>>,
    /// Passes run (plan + render + measure).
    pub passes: usize,
    /// Junctions given a stop and a pause to hold the tolerance.
    pub pauses: usize,
}

/// Plans and renders commands: in mm mode ([`crate::tolerance_mm`]) when any junction
/// carries a corner tolerance in mm, else the paper's Eq. 17 regulation.
/// Fails with [`Error::NoMotion`] when nothing moves and [`Error::TooLong`] before any
/// sample is made when the command would not fit in memory.
pub fn plan_and_render(
    commands: &[Command],
    start_mm: [f64; 3],
    machine: &Machine,
    file: &str,
) -> Result<(Plan, AxisShaping, Trajectory, Option<ToleranceInfo>), Error> {
    let shaping = AxisShaping::for_machine(machine);
    let path = build_path(commands, start_mm, machine, shaping.safety_pause_s());
    if path.blocks.is_empty() {
        return Err(Error::NoMotion {
            file: file.to_string(),
        });
    }
    let planner = Planner::new(machine, &shaping);
    if path.junctions.iter().all(|j| j.tolerance_mm.is_none()) {
        let plan = planner.plan(path);
        check_size(&plan, machine, &shaping, file)?;
        let trajectory = render_plan(&plan, machine, &shaping);
        return Ok((plan, shaping, trajectory, None));
    }
    // mm mode only lowers speeds and adds short pauses: the Eq. 17-free first plan bounds
    // nothing, so size the command on the plain plan first
    check_size(&planner.plan(path.clone()), machine, &shaping, file)?;
    let out = tolerance_mm::plan(&planner, path, machine, &shaping);
    let info = ToleranceInfo {
        measured_mm: out.measured_mm,
        response_mm: out.response_mm,
        passes: out.passes,
        pauses: out.pauses,
    };
    Ok((out.plan, shaping, out.trajectory, Some(info)))
}

/// Plans commands on a machine: blocks, caps, look-ahead and regulation.
pub fn plan_commands(
    commands: &[Command],
    start_mm: [f64; 3],
    machine: &Machine,
) -> (Plan, AxisShaping) {
    let shaping = AxisShaping::for_machine(machine);
    let path = build_path(commands, start_mm, machine, shaping.safety_pause_s());
    let plan = Planner::new(machine, &shaping).plan(path);
    (plan, shaping)
}

/// Samples a plan with a shaping (and compensation as the machine says).
pub fn render_plan(plan: &Plan, machine: &Machine, shaping: &AxisShaping) -> Trajectory {
    let filter = Butterworth::for_machine(machine, shaping);
    render(plan, shaping, filter.as_ref(), machine.sample_period_s)
}

/// Parses, plans and renders one program.
pub fn run(
    src: &[u8],
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
) -> Result<Output, Error> {
    let program = parse(src, file, opts)?;
    let (plan, shaping, trajectory, tolerance) =
        plan_and_render(&program.commands, opts.start_mm, machine, file)?;
    let mut warnings: Vec<PlanWarning> = program
        .warnings
        .iter()
        .map(|w| PlanWarning {
            line: w.line,
            message: w.message.clone(),
        })
        .collect();
    warnings.extend(plan.warnings.iter().cloned());
    warnings.sort_by_key(|w| w.line);
    Ok(Output {
        plan,
        shaping,
        trajectory,
        warnings,
        tolerance,
    })
}

/// A short name of the shaping in use, e.g. `zvd per-axis`.
pub fn shaper_name(machine: &Machine) -> String {
    if machine.shaper == ShaperKind::None {
        return "none".into();
    }
    let mode = match machine.shaper_mode {
        ShaperMode::PerAxis => "per-axis",
        ShaperMode::Common => "common",
    };
    let overridden = machine.axis_shapers.as_array().iter().any(|s| s.is_some());
    format!(
        "{}{} {mode}",
        machine.shaper.name(),
        if overridden {
            " (with per-axis overrides)"
        } else {
            ""
        }
    )
}

/// The report of one output, with the measured deviation of the written command near
/// every junction beside the Eq. 17 estimate (measured here in Eq. 17 mode).
pub fn report(out: &Output, file: &str, machine: &Machine) -> Report {
    let measured = match &out.tolerance {
        Some(t) => t.measured_mm.clone(),
        None => tolerance_mm::measure(&out.plan, &out.trajectory, &out.shaping),
    };
    let report = Report::new(
        file,
        machine,
        &shaper_name(machine),
        Butterworth::for_machine(machine, &out.shaping).is_some(),
        out.shaping.tau_s,
        &out.plan,
        &out.trajectory,
        out.warnings.clone(),
    );
    let report = report.with_measured(
        &measured,
        &out.plan,
        out.tolerance.as_ref().map_or(0, |t| t.passes),
    );
    match &out.tolerance {
        Some(t) => report.with_response(machine.tolerance_on, t.response_mm.as_deref()),
        None => report,
    }
}
