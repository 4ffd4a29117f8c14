//! `cornerplan INPUT -o OUT`: plan one program into samples.

use super::{write_atomically, Exit, PlanningArgs};
use anyhow::{Context, Result};
use clap::Args;
use cornerplan::pipeline;
use cornerplan::write::{write_csv, Format, Layout};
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

    /// Sample file format: `csv` (t,x,y[,z]), `halstreamer` (x y [z], no header, for
    /// LinuxCNC's halstreamer) or `npy` (float64 rows t, x, y[, z]).
    #[arg(long, value_enum, default_value = "csv")]
    pub format: FormatArg,

    #[command(flatten)]
    pub planning: PlanningArgs,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FormatArg {
    Csv,
    Halstreamer,
    Npy,
}

impl FormatArg {
    fn format(self) -> Format {
        match self {
            FormatArg::Csv => Format::Csv,
            FormatArg::Halstreamer => Format::Halstreamer,
            FormatArg::Npy => Format::Npy,
        }
    }
}

/// Without a report nothing needs the whole plan: stream it (same rows as in memory).
fn run_streaming(args: &PlanArgs, machine: &cornerplan::machine::Machine) -> Result<Exit> {
    let input = args.input.as_ref().expect("clap requires the input");
    let file = input.display().to_string();
    let opts = args.planning.parse_options();
    let with_z = match super::stream_out::moves_z(input, &file, machine, &opts) {
        Ok(z) => z,
        Err(e) => {
            eprintln!("{e}");
            return Ok(Exit::InputFailed);
        }
    };
    let layout = Layout::new(
        args.format.format(),
        with_z,
        args.precision as usize,
        machine.sample_period_s,
    );
    match super::stream_out::run(input, &file, &args.output, machine, &opts, layout)? {
        Ok(summary) => {
            for w in &summary.warnings {
                eprintln!("{file}:{}: warning: {}", w.line, w.message);
            }
            Ok(Exit::Ok)
        }
        Err(cornerplan::stream::Error::Write(e)) if e.kind() == io::ErrorKind::BrokenPipe => {
            Ok(Exit::Ok)
        }
        Err(e @ cornerplan::stream::Error::Write(_)) => Err(e.into()),
        Err(e) => {
            eprintln!("{e}");
            Ok(Exit::InputFailed)
        }
    }
}

pub fn run(args: PlanArgs) -> Result<Exit> {
    let machine = match args.planning.machine() {
        Ok(m) => m,
        Err(e) => {
            eprintln!("cornerplan: {e:#}");
            return Ok(Exit::Usage);
        }
    };
    if args.report.is_none() {
        return run_streaming(&args, &machine);
    }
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
    let layout = Layout::new(
        args.format.format(),
        with_z,
        precision,
        out.trajectory.period_s,
    );
    let write = |w: &mut dyn Write| match layout.format {
        Format::Csv => write_csv(w, &out.trajectory, with_z, precision),
        _ => {
            let traj = &out.trajectory;
            w.write_all(&layout.header(traj.rows.len() as u64))?;
            let mut buf = Vec::new();
            for (i, rows) in traj.rows.chunks(1 << 14).enumerate() {
                buf.clear();
                layout.encode(&mut buf, traj.first_index + (i << 14) as i64, rows);
                w.write_all(&buf)?;
            }
            w.flush()
        }
    };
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
