//! `cornerplan simulate INPUT`: plan once, write the command unshaped, shaped and
//! compensated on the same junction speeds, drive the axis models with each, and report
//! (table, `--json`) and draw (`--plot DIR`) what the machine would do.

use super::{write_atomically, Exit, PlanningArgs};
use anyhow::{Context, Result};
use clap::Args;
use cornerplan::{pipeline, plot, simulate};
use std::io::{self, Write};
use std::path::PathBuf;

/// Arguments of `cornerplan simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// G-code program to simulate (.nc, .ngc, .gcode, ...).
    pub input: PathBuf,

    /// Print the figures as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,

    /// Write SVG charts (path, corner, feed, δ̂, spectra, distortion) into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,

    /// With --plot: draw only T0 to T1 seconds of the programmed motion (t = 0 at its
    /// start; `2.5:` or `:10` leave an end open) in the path, corner, feed, δ̂ and
    /// distortion charts. The spectra stay those of the whole program.
    #[arg(long, value_name = "T0:T1", requires = "plot", conflicts_with = "junctions",
          value_parser = plot::Window::parse_time, allow_hyphen_values = true)]
    pub window: Option<plot::Window>,

    /// With --plot: draw only junctions A to B (the numbers of the JSON report; 0 is the
    /// start point; `A:` or `:B` leave an end open), with the time around them.
    #[arg(long, value_name = "A:B", requires = "plot", value_parser = plot::Window::parse_junctions)]
    pub junctions: Option<plot::Window>,

    #[command(flatten)]
    pub planning: PlanningArgs,
}

pub fn run(args: SimulateArgs) -> Result<Exit> {
    let machine = match args.planning.machine() {
        Ok(m) => m,
        Err(e) => {
            eprintln!("cornerplan: {e:#}");
            return Ok(Exit::Usage);
        }
    };
    let file = args.input.display().to_string();
    let opts = args.planning.parse_options(&machine);
    // The figures come from the stream (each variant streamed once more from the file),
    // in memory that does not grow with the program.
    let mut open = || std::fs::File::open(&args.input).map(io::BufReader::new);
    let sim = match simulate::simulate_stream(&mut open, &file, &machine, &opts) {
        Ok(s) => s,
        Err(simulate::Error::Open { source, .. }) => {
            eprintln!("cornerplan: cannot read {file}: {source}");
            return Ok(Exit::InputFailed);
        }
        Err(e) => {
            eprintln!("{e}");
            return Ok(Exit::InputFailed);
        }
    };
    eprint!("{}", super::warnings::render(&file, &sim.warnings));
    if let Some(dir) = &args.plot {
        // The charts still draw from the whole program held in memory.
        let src = std::fs::read(&args.input).with_context(|| format!("cannot read {file}"))?;
        let out = match pipeline::run(&src, &file, &machine, &opts) {
            Ok(o) => o,
            Err(e) => {
                eprintln!("{e}");
                return Ok(Exit::InputFailed);
            }
        };
        let held = simulate::simulate(&out.plan, &machine, &out.shaping, &file);
        let window = args.window.or(args.junctions).unwrap_or_default();
        let charts = match plot::charts_in(&held, &out.plan, window) {
            Ok(c) => c,
            Err(plot::ChartsError::Window(e)) => {
                eprintln!("cornerplan: {e}");
                return Ok(Exit::Usage);
            }
            Err(e) => return Err(e.into()),
        };
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the plot folder {}", dir.display()))?;
        for chart in charts {
            let path = dir.join(&chart.file_name);
            write_atomically(&path, |w| w.write_all(chart.svg.as_bytes()))?;
            eprintln!("wrote {}", path.display());
        }
    }
    super::output::check_stdout().context("cannot write to standard output")?;
    let stdout = io::stdout();
    let mut lock = io::BufWriter::new(stdout.lock());
    let written = if args.json {
        serde_json::to_writer_pretty(&mut lock, &sim.report)
            .map_err(io::Error::from)
            .and_then(|_| lock.write_all(b"\n"))
    } else {
        simulate::write_table(&mut lock, &sim.report)
    }
    .and_then(|_| lock.flush());
    if let Err(e) = written {
        if e.kind() != io::ErrorKind::BrokenPipe {
            return Err(e).context("cannot write to standard output");
        }
    }
    Ok(Exit::Ok)
}
