//! Command-line habits: every default in `--help`, negative numbers as flag values,
//! a mistyped subcommand named, and the checks a run's inputs and outputs pass before
//! anything is read or written.

use super::output::{check_distinct, check_stdout, is_std};
use super::plan::PlanArgs;
use anyhow::Result;
use clap::{ArgAction, Command};
use cornerplan::machine::{Machine, ShaperMode, ToleranceOn};
use std::ffi::OsString;
use std::path::Path;

/// A usage error found before the run: exit 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

fn usage<T>(message: impl Into<String>) -> Result<T> {
    Err(UsageError(message.into()).into())
}

/// The defaults of the flags whose value otherwise comes from the machine file, as the
/// embedded paper machine has them.
fn machine_defaults() -> Vec<(&'static str, String)> {
    let m = Machine::paper();
    vec![
        ("tolerance", format!("{} mm²", m.tolerance_mm2)),
        (
            "tolerance_mm",
            m.tolerance_mm
                .map_or("none (δ̂ regulation)".into(), |v| format!("{v} mm")),
        ),
        (
            "tolerance_on",
            match m.tolerance_on {
                ToleranceOn::Command => "command".into(),
                ToleranceOn::Machine => "machine".into(),
            },
        ),
        ("max_feed", format!("{} mm/s", m.max_feed_mm_s)),
        ("accel", format!("{} mm/s²", m.accel_mm_s2)),
        ("sample_period", format!("{} s", m.sample_period_s)),
        ("shaper", m.shaper.name().to_string()),
        ("ei_tolerance", format!("{}", m.ei_vibration_tolerance)),
        (
            "shaper_mode",
            match m.shaper_mode {
                ShaperMode::PerAxis => "per-axis".into(),
                ShaperMode::Common => "common".into(),
            },
        ),
        ("start", "0,0,0".into()),
        ("output", "- (standard output) for one input".into()),
        ("summary_format", "by the --summary file's extension".into()),
    ]
}

/// `cmd` with every default in its help (the machine's values say where they come
/// from) and negative numbers accepted as flag values (`--start -10,0,0`, `--accel -1`
/// reaching the range check rather than being read as a flag), in every subcommand.
pub fn with_defaults(cmd: Command) -> Command {
    let defaults = machine_defaults();
    let mut cmd = cmd;
    let ids: Vec<String> = cmd
        .get_arguments()
        .map(|a| a.get_id().to_string())
        .collect();
    for id in ids {
        cmd = cmd.mut_arg(&id, |a| {
            let takes_value = matches!(a.get_action(), ArgAction::Set | ArgAction::Append);
            let mut a = if takes_value && !a.is_positional() {
                a.allow_negative_numbers(true)
            } else {
                a
            };
            if id == "start" {
                a = a.allow_hyphen_values(true);
            }
            if let Some((_, value)) = defaults.iter().find(|(k, _)| *k == id) {
                let from_machine = !matches!(id.as_str(), "start" | "output" | "summary_format");
                let note = if from_machine {
                    format!("[default: the machine file's; paper machine: {value}]")
                } else {
                    format!("[default: {value}]")
                };
                if let Some(h) = a.get_help().map(|h| h.to_string()) {
                    a = a.help(format!("{h} {note}"));
                }
                if let Some(h) = a.get_long_help().map(|h| h.to_string()) {
                    a = a.long_help(format!("{h}\n\n{note}"));
                }
            }
            a
        });
    }
    let subs: Vec<String> = cmd
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .collect();
    for name in subs {
        cmd = cmd.mut_subcommand(&name, with_defaults);
    }
    cmd
}

/// The message for a first argument that is not a file but looks like a mistyped
/// subcommand (`cornerplan simualte star.nc`), else None.
pub fn mistyped_subcommand(argv: &[OsString], names: &[String]) -> Option<String> {
    let first = argv.get(1)?.to_str()?;
    if first.starts_with('-') || first.len() < 3 || Path::new(first).exists() {
        return None;
    }
    if names.iter().any(|n| n == first) {
        return None;
    }
    let best = names
        .iter()
        .map(|n| (strsim::damerau_levenshtein(first, n), n))
        .min()?;
    (best.0 <= 2 && best.0 < best.1.len() / 2 + 1).then(|| {
        format!(
            "unknown command '{first}' (and no such file): did you mean '{}'? \
             (`cornerplan --help` lists the commands)",
            best.1
        )
    })
}

/// The most `--max-loop-iterations` accepts: an endless loop runs that many iterations
/// before it is refused, a few µs each (the default, 1e7, takes some tens of seconds), so
/// a larger limit would let a mistyped loop run for hours.
pub const MAX_LOOP_ITERATIONS_LIMIT: u64 = 100_000_000;

/// `--max-loop-iterations` within 1 ..= [`MAX_LOOP_ITERATIONS_LIMIT`].
pub fn check_loop_limit(n: u64) -> Result<()> {
    if n == 0 || n > MAX_LOOP_ITERATIONS_LIMIT {
        return usage(format!(
            "--max-loop-iterations {n}: must be 1 to {MAX_LOOP_ITERATIONS_LIMIT}: an endless \
             loop runs that many iterations before it is refused (a few µs each, so the \
             largest takes some minutes); give the iterations the program's longest loop needs"
        ));
    }
    Ok(())
}

/// The checks of a planning run before anything is read or written: standard input at
/// most once and alone, standard output taken by one output at most and open, no output
/// that is an input or another output (also through links).
pub fn preflight(args: &PlanArgs) -> Result<()> {
    super::warnings::note_tolerance_flag(args.planning.tolerance);
    check_loop_limit(args.planning.max_loop_iterations)?;
    let stdin_inputs = args.inputs.iter().filter(|p| is_std(p)).count();
    if stdin_inputs > 0 && args.inputs.len() > 1 {
        return usage(
            "- (standard input) must be the only input: give the other files in another run",
        );
    }
    let batch = args.inputs.len() > 1 || args.inputs.iter().any(|p| p.is_dir());
    let mut on_stdout = Vec::new();
    if !batch && args.output.as_deref().is_none_or(is_std) {
        on_stdout.push("the samples (-o -)");
    }
    if args.report.as_deref().is_some_and(is_std) {
        on_stdout.push("--report -");
    }
    if args.summary.as_deref().is_some_and(is_std) {
        on_stdout.push("--summary -");
    }
    if on_stdout.len() > 1 {
        return usage(format!(
            "{} would all write to standard output: send all but one to files",
            on_stdout.join(" and ")
        ));
    }
    if batch && args.report.as_deref().is_some_and(is_std) {
        return usage("in batch mode --report needs a folder, not - (standard output)");
    }
    if batch {
        for (what, dir) in [("-o", &args.output), ("--report", &args.report)] {
            let Some(dir) = dir.as_deref().filter(|d| !is_std(d)) else {
                continue;
            };
            let ext = dir.extension().and_then(|e| e.to_str()).unwrap_or("");
            let file_like = ["csv", "json", "npy", "txt"]
                .iter()
                .any(|x| ext.eq_ignore_ascii_case(x));
            if dir.exists() && !dir.is_dir() {
                return usage(format!(
                    "{what} {} is a file, but several inputs or a folder need a folder there \
                     (one output per program): give a folder name",
                    dir.display()
                ));
            }
            if !dir.exists() && file_like {
                return usage(format!(
                    "{what} {} looks like a file name, but several inputs or a folder need a \
                     folder there (one output per program): give a folder name such as {}",
                    dir.display(),
                    dir.with_extension("").display()
                ));
            }
        }
    }
    if !on_stdout.is_empty() || (batch && !args.quiet) {
        check_stdout()?;
    }
    let inputs: Vec<(&str, &Path)> = args
        .inputs
        .iter()
        .filter(|p| !p.is_dir())
        .map(|p| ("input", p.as_path()))
        .collect();
    let mut outputs: Vec<(&str, &Path)> = Vec::new();
    if !batch {
        outputs.extend(args.output.as_deref().map(|p| ("-o", p)));
        outputs.extend(args.report.as_deref().map(|p| ("--report", p)));
    }
    outputs.extend(args.summary.as_deref().map(|p| ("--summary", p)));
    check_distinct(&inputs, &outputs).map_err(|e| UsageError(e.to_string()).into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(a: &[&str]) -> Vec<OsString> {
        a.iter().map(OsString::from).collect()
    }

    #[test]
    fn a_mistyped_subcommand_is_named() {
        let names: Vec<String> = ["check", "shapers", "simulate", "identify"]
            .map(String::from)
            .into();
        let m = mistyped_subcommand(&argv(&["cp", "simualte", "star.nc"]), &names).unwrap();
        assert!(m.contains("did you mean 'simulate'"), "{m}");
        assert!(mistyped_subcommand(&argv(&["cp", "shaper"]), &names).is_some());
        // Far from every name, a flag, or a subcommand as spelled: not ours to judge.
        assert!(mistyped_subcommand(&argv(&["cp", "star.nc"]), &names).is_none());
        assert!(mistyped_subcommand(&argv(&["cp", "--check"]), &names).is_none());
        assert!(mistyped_subcommand(&argv(&["cp", "check"]), &names).is_none());
        // An existing file of that name is a file.
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("chek");
        std::fs::write(&f, "G0 X1\n").unwrap();
        let a = vec![OsString::from("cp"), f.into_os_string()];
        assert!(mistyped_subcommand(&a, &names).is_none());
    }
}
