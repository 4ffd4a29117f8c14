//! `cornerplan check`: the regression set of the paper's paths against golden summaries,
//! one line per case, for CI scripts and for users who keep their own goldens.

use super::Exit;
use anyhow::{Context, Result};
use clap::Args;
use cornerplan::regress::{cases, compare, summarize, Summary, GOLDENS};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Folder of golden summaries (<case>.json); default: the ones shipped with cornerplan.
    #[arg(long, value_name = "DIR")]
    pub golden: Option<PathBuf>,

    /// Write the current summaries into --golden DIR instead of comparing.
    #[arg(long, requires = "golden")]
    pub bless: bool,
}

pub fn run(args: CheckArgs) -> Result<Exit> {
    let mut failed = 0;
    for case in cases() {
        let name = case.name();
        let got = summarize(&case, &case.run());
        let line = format!(
            "cycle {:.4} s, {} samples, {} junctions, speed {:.2}/{:.2}/{:.2} mm/s, max δ̂ {:.3} mm²",
            got.cycle_time_programmed_s,
            got.samples,
            got.junctions,
            got.min_junction_speed_mm_s,
            got.mean_junction_speed_mm_s,
            got.max_junction_speed_mm_s,
            got.max_delta_mm2
        );
        if args.bless {
            let dir = args.golden.as_ref().expect("clap requires --golden");
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            let file = dir.join(format!("{name}.json"));
            std::fs::write(&file, serde_json::to_string_pretty(&got)? + "\n")
                .with_context(|| format!("cannot write {}", file.display()))?;
            crate::outln!("blessed {name:<22} {line}")?;
            continue;
        }
        let text = match &args.golden {
            Some(dir) => {
                let file = dir.join(format!("{name}.json"));
                match std::fs::read_to_string(&file) {
                    Ok(t) => t,
                    Err(e) => {
                        crate::outln!("FAIL    {name:<22} no golden {}: {e}", file.display())?;
                        failed += 1;
                        continue;
                    }
                }
            }
            None => GOLDENS
                .iter()
                .find(|(n, _)| *n == name)
                .map(|g| g.1.to_string())
                .unwrap_or_default(),
        };
        let golden: Summary = match serde_json::from_str(&text) {
            Ok(g) => g,
            Err(e) => {
                crate::outln!("FAIL    {name:<22} golden does not parse: {e}")?;
                failed += 1;
                continue;
            }
        };
        let diff = compare(&golden, &got);
        if diff.is_empty() {
            crate::outln!("ok      {name:<22} {line}")?;
        } else {
            failed += 1;
            crate::outln!("FAIL    {name:<22} {line}")?;
            for d in diff {
                crate::outln!("          {d}")?;
            }
        }
    }
    if failed > 0 {
        crate::outln!(
            "{failed} of {} cases differ from the goldens",
            cases().len()
        )?;
        Ok(Exit::InputFailed)
    } else {
        Ok(Exit::Ok)
    }
}
