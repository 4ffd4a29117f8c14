//! `cornerplan INPUT -o OUT`: plan one program into samples.

use super::{write_atomically, Exit, PlanningArgs};
use anyhow::{Context, Result};
use clap::Args;
use cornerplan::pipeline;
use cornerplan::write::write_csv;
use std::io::{self, Write};
use std::path::PathBuf;

/// Arguments of the main job.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// G-code program to plan (.nc, .ngc, .gcode, ...).
    #[arg(required = true)]
    pub input: Option<PathBuf>,

    /// Where to write the samples (CSV); `-` is standard output.
    #[arg(short, long, value_name = "FILE", default_value = "-")]
    pub output: PathBuf,

    /// Write a JSON report (junctions, stops, totals) to FILE.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,

    /// Decimals of the written numbers (0–9).
    #[arg(long, value_name = "N", default_value_t = 6, value_parser = clap::value_parser!(u8).range(0..=9))]
    pub precision: u8,

    #[command(flatten)]
    pub planning: PlanningArgs,
}

pub fn run(args: PlanArgs) -> Result<Exit> {
    let machine = match args.planning.machine() {
        Ok(m) => m,
        Err(e) => {
            eprintln!("cornerplan: {e:#}");
            return Ok(Exit::Usage);
        }
    };
    let input = args.input.expect("clap requires the input");
    let file = input.display().to_string();
    let src = match std::fs::read(&input) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("cornerplan: cannot read {file}: {e}");
            return Ok(Exit::InputFailed);
        }
    };
    let out = match pipeline::run(&src, &file, &machine, &args.planning.parse_options()) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            return Ok(Exit::InputFailed);
        }
    };
    for w in &out.warnings {
        eprintln!("{file}:{}: warning: {}", w.line, w.message);
    }
    let with_z = out.plan.path.moves_z;
    let precision = args.precision as usize;
    let write = |w: &mut dyn Write| write_csv(w, &out.trajectory, with_z, precision);
    if args.output.as_os_str() == "-" {
        let stdout = io::stdout();
        let mut lock = io::BufWriter::with_capacity(1 << 20, stdout.lock());
        if let Err(e) = write(&mut lock).and_then(|_| lock.flush()) {
            if e.kind() != io::ErrorKind::BrokenPipe {
                return Err(e).context("cannot write to standard output");
            }
        }
    } else {
        write_atomically(&args.output, write)?;
    }
    if let Some(path) = &args.report {
        let report = pipeline::report(&out, &file, &machine);
        write_atomically(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &report)?;
            w.write_all(b"\n")
        })?;
    }
    Ok(Exit::Ok)
}
