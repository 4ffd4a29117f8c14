//! `cornerplan INPUT... -o OUT`: plan one program into samples, or a batch of them.
//!
//! One file input writes to `-o FILE` (or `-`, standard output). Several inputs or any
//! folder is a batch: `-o` is a folder, each file's samples go to its relative path under
//! it with the extension `.csv`, files run in parallel, and a summary table ends the run.

use super::settings::Settings;
use super::{write_atomically, Exit, PlanningArgs};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use cornerplan::batch::{self, Job, Row, SummaryFormat};
use cornerplan::compensate::Butterworth;
use cornerplan::pipeline;
use cornerplan::plan::PlanWarning;
use cornerplan::report::{MeasureSetup, ReportFormat, ReportHead, ReportSink};
use cornerplan::shape::AxisShaping;
use cornerplan::stream::{Assume, Broken};
use cornerplan::tolerance_mm::streamed::MmRun;
use cornerplan::write::{Format, Layout};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::io::{self, IsTerminal, Write};
use std::path::{Path, PathBuf};

/// Arguments of the main job.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// G-code programs or folders to plan. Folders are walked for
    /// .nc .ngc .gcode .tap .cnc files; several inputs or a folder mean batch mode.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,

    /// Where to write the samples (CSV): a file or `-` (standard output) for one input;
    /// in batch mode a folder (created if missing) that mirrors the inputs' layout.
    #[arg(short, long, value_name = "OUT")]
    pub output: Option<PathBuf>,

    /// Write a JSON report (junctions, stops, totals) to FILE; in batch mode a folder
    /// laid out like the output one, one `.json` per file.
    #[arg(long, value_name = "FILE|DIR")]
    pub report: Option<PathBuf>,

    /// Form of the `--report`: `json`, one document (the default, or by a `.json`
    /// name), or `jsonl`, JSON Lines written as the run goes: a line per junction, stop
    /// and run, then the totals (the default for a `.jsonl` name).
    #[arg(long, value_enum, value_name = "FORM", requires = "report")]
    pub report_format: Option<ReportFormatArg>,

    /// Write the run's summary (file, status, blocks, samples, cycle time, max δ̂,
    /// warnings, error) to FILE, as JSON or CSV by its extension.
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,

    /// Format of the `--summary` file, whatever its extension.
    #[arg(long, value_enum, value_name = "FORMAT", requires = "summary")]
    pub summary_format: Option<SummaryFormatArg>,

    /// Files planned at once in batch mode (default: one per CPU). The output is the
    /// same whatever the number.
    #[arg(short, long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,

    /// No warnings and no progress bar on standard error (errors are still shown).
    #[arg(short, long)]
    pub quiet: bool,

    /// Decimals of the written numbers (0–9).
    #[arg(long, value_name = "N", default_value_t = 6, value_parser = clap::value_parser!(u8).range(0..=9))]
    pub precision: u8,

    /// Sample file format: `csv` (t,x,y[,z]), `halstreamer` (x y [z], no header, for
    /// LinuxCNC's halstreamer) or `npy` (float64 rows t, x, y[, z]; needs a file).
    #[arg(long, value_enum, default_value = "csv")]
    pub format: FormatArg,

    #[command(flatten)]
    pub planning: PlanningArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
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

/// Commands read before a file output starts streaming (see [`run_streaming`]).
const FIRST_LOOK: usize = 20_000;

/// One file: streamed (see [`stream_file`]), with its report and summary: its summary row
/// and exit.
fn run_streaming(args: &PlanArgs, s: &Settings) -> Result<(Row, Exit)> {
    let input = &args.inputs[0];
    let file = input.display().to_string();
    let output = args.output.clone().unwrap_or_else(|| PathBuf::from("-"));
    let report = args.report.as_deref().map(|path| ReportTarget {
        path,
        format: args.report_format(path),
    });
    // A summary needs the whole program even when standard output closes early.
    let keep_going = args.summary.is_some();
    match stream_file(input, &file, &output, s, report, keep_going)? {
        Streamed::Done(summary) => {
            print_warnings(&file, &summary.warnings, s.quiet, &mut |m| eprint!("{m}"));
            Ok((streamed_row(file, &summary), Exit::Ok))
        }
        // Standard output closed early (`| head`): not an error.
        Streamed::Failed(cornerplan::stream::Error::Write(e))
            if e.kind() == io::ErrorKind::BrokenPipe =>
        {
            Ok((Row::failed(file, "standard output closed", 0), Exit::Ok))
        }
        Streamed::Failed(e @ cornerplan::stream::Error::Write(_)) => Err(e.into()),
        Streamed::Failed(e) => {
            let message = e.to_string();
            eprintln!("{message}");
            Ok((Row::failed(file, &message, 0), Exit::InputFailed))
        }
    }
}

/// Where a file's report goes, and in which form.
#[derive(Debug, Clone, Copy)]
struct ReportTarget<'a> {
    path: &'a Path,
    format: ReportFormat,
}

/// The summary row of a streamed file.
fn streamed_row(file: String, summary: &cornerplan::stream::Summary) -> Row {
    Row::ok(
        file,
        summary.blocks,
        summary.samples as usize,
        summary.cycle_time_programmed_s,
        summary.max_delta_mm2,
        summary.warnings.len(),
    )
}

/// How a streamed file ended.
enum Streamed {
    Done(cornerplan::stream::Summary),
    Failed(cornerplan::stream::Error),
}

/// Whether rows written to `output` can be taken back: a regular file (or a new one) is
/// written under a temporary name and renamed at the end; standard output, a pipe, a FIFO
/// or a device receive every row as it is written.
pub fn rewindable(output: &Path) -> bool {
    output.as_os_str() != "-" && std::fs::metadata(output).map_or(true, |m| m.is_file())
}

/// Streams one program to `output` (`-`: standard output) in the settings' format, and
/// its report beside it when asked. `keep_going`: the run goes on to the end when
/// standard output closes early (its summary is wanted).
///
/// A target that cannot be rewound ([`rewindable`]) is never restarted: the whole program
/// is read first, so that a G-code error is reported before any row and the z column is
/// known. A file is written under a temporary name, so a look at the program's start is
/// enough: if Z shows up later, the run stops and starts again knowing. A report, and
/// the mm mode (`--tolerance-mm`, or a `G64 P` in the look), read the whole program
/// first too (their measurement needs the fastest feed); a `G64 P` past the look starts
/// the run again in mm mode after a scan of the whole program.
fn stream_file(
    input: &Path,
    file: &str,
    output: &Path,
    s: &Settings,
    report: Option<ReportTarget>,
    keep_going: bool,
) -> Result<Streamed> {
    let rewind = rewindable(output);
    let look = if rewind && report.is_none() && !s.opts.carry_extra_axes {
        FIRST_LOOK
    } else {
        usize::MAX
    };
    let prescan = |look| super::stream_out::prescan(input, file, &s.machine, &s.opts, look);
    let scan = match prescan(look) {
        Ok(p) if p.mm_tolerance && !p.whole => prescan(usize::MAX),
        other => other,
    };
    let mut scan = match scan {
        Ok(p) => p,
        Err(e) => return Ok(Streamed::Failed(e.into())),
    };
    if !s.quiet {
        let period = s.machine.sample_period_s;
        if let Some(warning) = super::stream_out::enormous_output(file, &scan, period) {
            eprintln!("{warning}");
        }
    }
    let mut with_z = scan.moves_z;
    let carried = scan.carried_axes;
    loop {
        let layout = Layout::new(s.format, with_z, s.precision, s.machine.sample_period_s)
            .with_carried(carried);
        let mm = scan.mm_tolerance.then_some(MmRun {
            fastest_feed_mm_s: scan.fastest_feed_mm_s,
            tolerance_flag: super::warnings::tolerance_flag(),
        });
        let assume = Assume {
            z_still: !with_z,
            no_mm_tolerance: mm.is_none(),
        };
        let run = Run { layout, assume, mm };
        let out = match report {
            Some(target) => stream_with_report(input, file, output, s, run, target, &scan)?,
            None if keep_going => {
                let mut summary = cornerplan::report::SummarySink::default();
                let extra: &mut dyn cornerplan::sink::Sink = &mut summary;
                run.stream(input, file, output, s, Some(extra))?
            }
            None => run.stream(input, file, output, s, None)?,
        };
        match out {
            Ok(summary) => return Ok(Streamed::Done(summary)),
            Err(cornerplan::stream::Error::Assumption { what, .. }) if !rewind => {
                // The whole program was read first, so this cannot happen; never write a
                // second output after the first.
                bail!(
                    "{file}: {what} only after the program's start, and {} cannot be rewound to write it again",
                    output.display()
                )
            }
            Err(cornerplan::stream::Error::Assumption {
                what: Broken::MovesZ,
                ..
            }) => with_z = true,
            Err(cornerplan::stream::Error::Assumption {
                what: Broken::MmTolerance,
                ..
            }) => match prescan(usize::MAX) {
                Ok(p) => scan = p,
                Err(e) => return Ok(Streamed::Failed(e.into())),
            },
            Err(e) => return Ok(Streamed::Failed(e)),
        }
    }
}

/// How one streamed run lays out its rows and plans.
#[derive(Clone, Copy)]
struct Run {
    layout: Layout,
    assume: Assume,
    /// The mm mode's needs, when the program plans in it.
    mm: Option<MmRun>,
}

impl Run {
    /// [`super::stream_out::run`] with these settings.
    fn stream(
        self,
        input: &Path,
        file: &str,
        output: &Path,
        s: &Settings,
        extra: Option<&mut dyn cornerplan::sink::Sink>,
    ) -> Result<Result<cornerplan::stream::Summary, cornerplan::stream::Error>> {
        let Run { layout, assume, mm } = self;
        super::stream_out::run(input, file, output, s, layout, assume, mm, extra)
    }
}

/// [`super::stream_out::run`] with the report written beside the samples as the stream
/// goes, under a temporary name renamed once both are complete (or to standard output).
fn stream_with_report(
    input: &Path,
    file: &str,
    output: &Path,
    s: &Settings,
    run: Run,
    target: ReportTarget,
    scan: &super::stream_out::Prescan,
) -> Result<Result<cornerplan::stream::Summary, cornerplan::stream::Error>> {
    let machine = &s.machine;
    let shaping = AxisShaping::for_machine(machine);
    let head = ReportHead {
        file: file.to_string(),
        machine: machine.name.clone(),
        shaper: pipeline::shaper_name(machine),
        compensation: Butterworth::for_machine(machine, &shaping).is_some(),
        period_s: machine.sample_period_s,
        tau_s: shaping.tau_s,
    };
    let setup = MeasureSetup::new(&shaping, scan.fastest_feed_mm_s, machine.sample_period_s);
    let stream = |w: &mut dyn Write, spool: PathBuf| {
        let mut sink = ReportSink::new(w, target.format, head.clone(), machine, setup, spool);
        let extra: &mut dyn cornerplan::sink::Sink = &mut sink;
        run.stream(input, file, output, s, Some(extra))
    };
    if target.path.as_os_str() == "-" {
        let stdout = io::stdout();
        let mut w = io::BufWriter::with_capacity(1 << 16, stdout.lock());
        return stream(&mut w, std::env::temp_dir());
    }
    let (f, staged) = super::Staged::open(target.path)?;
    let spool = target
        .path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let mut w = io::BufWriter::with_capacity(1 << 16, f);
    let out = stream(&mut w, spool);
    let flushed = w.flush();
    drop(w);
    match (out, flushed) {
        (Ok(Ok(summary)), Ok(())) => match staged.commit() {
            Ok(()) => Ok(Ok(summary)),
            Err(e) => {
                // A failed run leaves no output of its own behind.
                if output.as_os_str() != "-" {
                    let _ = std::fs::remove_file(output);
                }
                Err(e)
            }
        },
        (Ok(Ok(_)), Err(e)) => {
            staged.abandon();
            if output.as_os_str() != "-" {
                let _ = std::fs::remove_file(output);
            }
            Err(e).with_context(|| format!("cannot write {}", target.path.display()))
        }
        (other, _) => {
            staged.abandon();
            other
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ReportFormatArg {
    Json,
    Jsonl,
}

impl PlanArgs {
    /// The form of the report written to `path`: `--report-format`, else by its name.
    fn report_format(&self, path: &Path) -> ReportFormat {
        match self.report_format {
            Some(ReportFormatArg::Json) => ReportFormat::Json,
            Some(ReportFormatArg::Jsonl) => ReportFormat::Jsonl,
            None if path.extension().is_some_and(|e| e == "jsonl") => ReportFormat::Jsonl,
            None => ReportFormat::Json,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SummaryFormatArg {
    Json,
    Csv,
}

fn usage(message: impl std::fmt::Display) -> Result<Exit> {
    eprintln!("cornerplan: {message}");
    Ok(Exit::Usage)
}

pub fn run(args: PlanArgs) -> Result<Exit> {
    let machine = match args.planning.machine() {
        Ok(m) => m,
        Err(e) => return usage(format!("{e:#}")),
    };
    if let Some(p) = &args.summary {
        if p.is_dir() {
            return usage(format!(
                "summary {} is a directory; give a file name such as {}/summary.json",
                p.display(),
                p.display()
            ));
        }
    }
    let summary_format = match (&args.summary, args.summary_format) {
        (None, _) => None,
        (Some(_), Some(SummaryFormatArg::Json)) => Some(SummaryFormat::Json),
        (Some(_), Some(SummaryFormatArg::Csv)) => Some(SummaryFormat::Csv),
        (Some(p), None) => match SummaryFormat::from_path(p) {
            Some(f) => Some(f),
            None => {
                return usage(format!(
                    "cannot tell the format of the summary file {} from its name: end it in .json or .csv, or give --summary-format",
                    p.display()
                ))
            }
        },
    };
    let batch_mode = args.inputs.len() > 1 || args.inputs.iter().any(|p| p.is_dir());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let settings = Settings {
        format: args.format.format(),
        opts: args.planning.parse_options(&machine),
        machine,
        precision: args.precision as usize,
        quiet: args.quiet,
        encoders: if batch_mode {
            (cores / job_count(&args)).max(1)
        } else {
            cores
        },
    };
    let to_stdout = args.output.as_ref().is_none_or(|o| o.as_os_str() == "-");
    if !batch_mode && to_stdout && matches!(args.format, FormatArg::Npy) {
        return usage("--format npy needs a file to write to (-o FILE.npy), not standard output");
    }
    if let (false, FormatArg::Npy, Some(out)) = (batch_mode, args.format, &args.output) {
        if !to_stdout && !rewindable(out) {
            return usage(format!(
                "--format npy needs a regular file to write to (its header gives the row count, \
                 written once the rows are); {} is a pipe, FIFO or device: use --format csv or halstreamer there",
                out.display()
            ));
        }
    }
    if !batch_mode && to_stdout && args.report.as_ref().is_some_and(|r| r.as_os_str() == "-") {
        return usage(
            "the samples and the report cannot both go to standard output: give -o FILE or --report FILE",
        );
    }
    // One file streams, its report and summary too, in every mode.
    let mut table = Ok(());
    let (rows, exit) = if !batch_mode {
        let (row, exit) = run_streaming(&args, &settings)?;
        (vec![row], exit)
    } else {
        match run_batch(&args, &settings)? {
            Ok(rows) => {
                // Written after the summary: a closed table reader does not lose it.
                table = super::output::print_table(&rows, args.quiet, args.summary.as_deref());
                let exit = Exit::of_rows(&rows);
                (rows, exit)
            }
            Err(exit) => return Ok(exit),
        }
    };
    if let (Some(path), Some(format)) = (&args.summary, summary_format) {
        write_atomically(path, |w| match format {
            SummaryFormat::Json => batch::write_json(w, &rows),
            SummaryFormat::Csv => batch::write_csv(w, &rows),
        })?;
    }
    table.context("the batch table")?;
    Ok(exit)
}

fn print_warnings(file: &str, warnings: &[PlanWarning], quiet: bool, emit: &mut dyn FnMut(&str)) {
    if quiet || warnings.is_empty() {
        return;
    }
    emit(&super::warnings::render(file, warnings));
}

/// Several inputs or a folder. `Err(exit)` when the run cannot start (the message is shown).
fn run_batch(args: &PlanArgs, s: &Settings) -> Result<Result<Vec<Row>, Exit>> {
    let Some(out_dir) = args.output.as_deref().filter(|o| o.as_os_str() != "-") else {
        usage(
            "several inputs or a folder need an output folder: add -o OUTDIR (standard output takes one file only)",
        )?;
        return Ok(Err(Exit::Usage));
    };
    for (what, dir) in [
        ("output", Some(out_dir)),
        ("report", args.report.as_deref()),
    ] {
        if let Some(dir) = dir {
            if dir.exists() && !dir.is_dir() {
                usage(format!(
                    "{what} {} is a file, but several inputs or a folder need a {what} folder",
                    dir.display()
                ))?;
                return Ok(Err(Exit::Usage));
            }
        }
    }
    let jobs = batch::discover(&args.inputs);
    if let Err(e) = batch::check_jobs(&jobs, &args.inputs, "csv")
        .map_err(|e| e.to_string())
        .and_then(|_| {
            super::output::check_batch(
                &jobs,
                out_dir,
                args.report.as_deref(),
                args.summary.as_deref(),
            )
        })
    {
        usage(e)?;
        return Ok(Err(Exit::Usage));
    }
    for dir in [Some(out_dir), args.report.as_deref()]
        .into_iter()
        .flatten()
    {
        if let Err(e) = ensure_writable_dir(dir) {
            eprintln!("cornerplan: {e:#}");
            return Ok(Err(Exit::InputFailed));
        }
    }
    let threads = job_count(args);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the worker threads")?;
    let bar = if !s.quiet && io::stderr().is_terminal() {
        let bar =
            ProgressBar::with_draw_target(Some(jobs.len() as u64), ProgressDrawTarget::stderr());
        if let Ok(style) =
            ProgressStyle::with_template("{bar:30} {pos}/{len} files  {elapsed}  {wide_msg}")
        {
            bar.set_style(style);
        }
        bar
    } else {
        ProgressBar::hidden()
    };
    // The largest files start first, so that one big file does not finish alone at the end;
    // rows are put back in discovery order.
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    let size = |j: &Job| std::fs::metadata(&j.input).map_or(0, |m| m.len());
    order.sort_by_key(|&i| std::cmp::Reverse(size(&jobs[i])));
    let done: Vec<(usize, Row)> = pool.install(|| {
        order
            .par_iter()
            .with_max_len(1)
            .map(|&i| {
                let job = &jobs[i];
                let row = super::output::catch_panic(|| {
                    let report = args.report.as_deref().map(|d| (d, args.report_format(d)));
                    run_job(job, out_dir, report, s, &bar)
                })
                .unwrap_or_else(|e| Row::failed(job.display(), &e, 0));
                bar.inc(1);
                bar.set_message(job.display());
                (i, row)
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut rows: Vec<Option<Row>> = vec![None; jobs.len()];
    for (i, row) in done {
        rows[i] = Some(row);
    }
    Ok(Ok(rows.into_iter().flatten().collect()))
}

/// Files planned at once in batch mode: `--jobs`, or one per core.
fn job_count(args: &PlanArgs) -> usize {
    args.jobs
        .map_or_else(
            || std::thread::available_parallelism().map_or(1, |n| n.get()),
            usize::from,
        )
        .max(1)
}

/// Creates `dir` if needed and checks that a file can be made in it.
fn ensure_writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the folder {}", dir.display()))?;
    let probe = dir.join(format!(".cornerplan-probe.{}.tmp", std::process::id()));
    std::fs::File::create(&probe)
        .with_context(|| format!("cannot write in the folder {}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Plans one file of a batch and writes its outputs; every failure becomes a row.
fn run_job(
    job: &Job,
    out_dir: &Path,
    report_dir: Option<(&Path, ReportFormat)>,
    s: &Settings,
    bar: &ProgressBar,
) -> Row {
    let file = job.display();
    let fail = |message: String, warnings: usize| {
        bar.suspend(|| eprintln!("{message}"));
        Row::failed(file.clone(), &message, warnings)
    };
    if let Some(problem) = &job.problem {
        return fail(problem.clone(), 0);
    }
    let csv_path = out_dir.join(batch::output_rel(&job.rel, "csv"));
    let report_path = report_dir.map(|(dir, format)| {
        let ext = match format {
            ReportFormat::Json => "json",
            ReportFormat::Jsonl => "jsonl",
        };
        (dir.join(batch::output_rel(&job.rel, ext)), format)
    });
    // Stream, in memory that does not grow with the file, the report beside it.
    let parents = create_parent(&csv_path).and_then(|_| match &report_path {
        Some((p, _)) => create_parent(p),
        None => Ok(()),
    });
    if let Err(e) = parents {
        return fail(format!("{file}: {e:#}"), 0);
    }
    let report = report_path.as_ref().map(|(path, format)| ReportTarget {
        path,
        format: *format,
    });
    match stream_file(&job.input, &file, &csv_path, s, report, false) {
        Err(e) => fail(format!("{file}: {e:#}"), 0),
        Ok(Streamed::Failed(e)) => fail(e.to_string(), 0),
        Ok(Streamed::Done(summary)) => {
            print_warnings(&file, &summary.warnings, s.quiet, &mut |m| {
                bar.suspend(|| eprint!("{m}"))
            });
            streamed_row(file, &summary)
        }
    }
}

fn create_parent(path: &Path) -> Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create the folder {}", parent.display()))?;
    }
    Ok(())
}
