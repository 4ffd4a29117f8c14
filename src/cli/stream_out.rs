//! The single-file job on the streaming pipeline: rows are planned, encoded on every core
//! and written as they are produced, to a temporary file renamed on success (or to
//! standard output).

use anyhow::{bail, Context, Result};
use cornerplan::machine::Machine;
use cornerplan::parse::{ParseOptions, ReadError, Reader};
use cornerplan::plan::{Block, Junction, PathBuilder};
use cornerplan::shape::AxisShaping;
use cornerplan::sink::{Discard, Sink, Tee};
use cornerplan::stream::{self, Assume, Summary};
use cornerplan::tolerance_mm::streamed::{self, MmRun};
use cornerplan::write::{npy_header, with_parallel_writer, Format, Layout};
use std::fs::File;
use std::io::{self, BufReader, Seek, SeekFrom, Write};
use std::path::Path;

/// What a first pass over the program tells before any row is written.
pub struct Prescan {
    /// Any block moves Z (the output gets a z column).
    pub moves_z: bool,
    /// Some junction has a corner tolerance in mm (G64 P, or the machine's): that mode
    /// measures with the whole program's fastest feed, so it is scanned to the end first.
    pub mm_tolerance: bool,
    /// The whole program was scanned (not only its first commands).
    pub whole: bool,
    /// The carried axes the program names (`--extra-axes carry`), bit i for `CARRIED[i]`.
    pub carried_axes: u8,
    /// The fastest programmed feed of the blocks seen, mm/s (the measured deviation's
    /// search window of the report).
    pub fastest_feed_mm_s: f64,
    /// At least this many rows follow from the blocks and dwells seen (each block takes
    /// at least its length over its feed), and the line of the longest block or dwell.
    pub rows_at_least: f64,
    pub longest_line: usize,
    pub longest_s: f64,
}

impl Prescan {
    fn add_blocks(&mut self, period_s: f64, blocks: &[Block], junctions: &[Junction]) {
        for b in blocks {
            self.fastest_feed_mm_s = self.fastest_feed_mm_s.max(b.feed_mm_s);
            let t = if b.feed_mm_s > 0.0 {
                b.length_mm / b.feed_mm_s
            } else {
                0.0
            };
            self.note(period_s, t, b.line);
        }
        for j in junctions {
            self.note(period_s, j.dwell_s, j.line);
        }
    }

    fn note(&mut self, period_s: f64, seconds: f64, line: usize) {
        self.rows_at_least += seconds / period_s;
        if seconds > self.longest_s {
            self.longest_s = seconds;
            self.longest_line = line;
        }
    }
}

/// Above this many rows an output is warned about before it starts (issue 11, item 3).
pub const ENORMOUS_ROWS: f64 = 1e10;

/// The warning for an output of more than [`ENORMOUS_ROWS`] rows, naming the line of the
/// longest block or dwell; None for a smaller one.
pub fn enormous_output(file: &str, p: &Prescan, period_s: f64) -> Option<String> {
    (p.rows_at_least > ENORMOUS_ROWS).then(|| {
        let hours = p.rows_at_least * period_s / 3600.0;
        format!(
            "{file}:{}: warning: the output will have at least {:.2e} rows ({hours:.0} h at the {period_s} s sample period); \
             the move ending on this line, or the dwell after it, alone takes {:.0} s: check for a tiny feed (F) \
             or a huge G4 dwell, or press Ctrl-C (nothing is kept of a stopped run)",
            p.longest_line, p.rows_at_least, p.longest_s
        )
    })
}

/// The parser and block cutter alone over the first `max_commands` commands of the
/// program (all of them with `usize::MAX`, which also reports every G-code error before
/// any output exists).
pub fn prescan(
    input: &Path,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    max_commands: usize,
) -> Result<Prescan, ReadError> {
    let src = super::output::open_input(input).map_err(|source| ReadError::Io {
        file: file.to_string(),
        source,
    })?;
    let mut reader = Reader::new(BufReader::with_capacity(1 << 20, src), file, opts)?;
    let shaping = AxisShaping::for_machine(machine);
    let mut builder = PathBuilder::new(opts.start_mm, machine, shaping.safety_pause_s());
    let mut commands = Vec::new();
    let mut scan = Prescan {
        moves_z: false,
        mm_tolerance: machine.tolerance_mm.is_some(),
        whole: false,
        carried_axes: 0,
        fastest_feed_mm_s: 0.0,
        rows_at_least: 0.0,
        longest_line: 0,
        longest_s: 0.0,
    };
    let period = machine.sample_period_s;
    let mut read = 0usize;
    loop {
        commands.clear();
        let more = reader.read_into(&mut commands, 4096)?;
        read += commands.len();
        let mut ended = false;
        for c in &commands {
            scan.mm_tolerance |= stream::asks_mm_tolerance(c);
            if !builder.push(c) {
                ended = true;
                break;
            }
        }
        let (blocks, junctions) = builder.take();
        scan.add_blocks(period, &blocks, &junctions);
        if ended || !more || read >= max_commands {
            if ended || !more {
                builder.close();
                let (blocks, junctions) = builder.take();
                scan.add_blocks(period, &blocks, &junctions);
                scan.add_blocks(period, &[], &[builder.take_last_junction()]);
            }
            scan.moves_z = builder.moves_z();
            scan.carried_axes = builder.carried_axes();
            scan.whole = ended || !more;
            return Ok(scan);
        }
    }
}

/// Buffer of the output file (only the header is ever buffered: see [`run`]).
pub const WRITE_BUFFER: usize = 1 << 14;

/// Streams `input` to `output` (`-` for standard output) in `layout`, and to `extra` (the
/// report, or nothing) beside it, stopping if what `assume` says fails to hold (see
/// [`stream::run_assuming`]), in mm mode when `mm` is given. When standard output closes
/// early, `extra` still gets the whole program (the run ends as if all was written).
#[allow(clippy::too_many_arguments)]
pub fn run(
    input: &Path,
    file: &str,
    output: &Path,
    settings: &super::settings::Settings,
    layout: Layout,
    assume: Assume,
    mm: Option<MmRun>,
    extra: Option<&mut dyn Sink>,
) -> Result<Result<Summary, stream::Error>> {
    let keep = extra.is_some();
    let mut discard = Discard;
    let extra: &mut dyn Sink = extra.unwrap_or(&mut discard);
    let (machine, opts) = (&settings.machine, &settings.opts);
    let threads = settings.encoders;
    let open = || -> Result<BufReader<File>> {
        Ok(BufReader::with_capacity(
            1 << 20,
            super::output::open_input(input).with_context(|| format!("cannot read {file}"))?,
        ))
    };
    if output.as_os_str() == "-" {
        if layout.format == Format::Npy {
            bail!("--format npy needs a file to write to (-o FILE.npy), not standard output");
        }
        // Encoded on every core as for a file; a reader that stops early (`| head`) is
        // not an error.
        let w = io::BufWriter::with_capacity(WRITE_BUFFER, io::stdout());
        let src = open()?;
        let ((result, closed), rows, written) = with_parallel_writer(w, layout, threads, |sink| {
            let mut tee = Tee::new(sink, &mut *extra, keep);
            let result = run_mode(src, file, machine, opts, assume, mm, &mut tee);
            (result, tee.a_failed())
        });
        if let (Ok(summary), Some(_)) = (&result, closed) {
            // The reader stopped early; what else was asked for has the whole program.
            return Ok(Ok(summary.clone()));
        }
        let header = |mut w: io::BufWriter<io::Stdout>| {
            w.write_all(&layout.header(0))?;
            w.flush()
        };
        match written.and_then(|w| match &result {
            Ok(_) if rows == 0 => header(w),
            _ => Ok(()),
        }) {
            Err(e) if e.kind() == io::ErrorKind::BrokenPipe => {
                return Ok(Err(stream::Error::Write(e)))
            }
            Err(e) => return Err(e).context("cannot write to standard output"),
            Ok(()) => {}
        }
        return Ok(result);
    }
    let (f, staged) = super::Staged::open(output)?;
    super::output::injected_fault("write", output);
    let result = (|| -> Result<Result<Summary, stream::Error>> {
        // Small: the encoders hand over pieces of hundreds of kB, which a buffer smaller
        // than them passes straight to the file instead of copying.
        let w = io::BufWriter::with_capacity(WRITE_BUFFER, f);
        let src = open()?;
        let (result, rows, written) = with_parallel_writer(w, layout, threads, |sink| {
            let mut tee = Tee::new(sink, &mut *extra, false);
            run_mode(src, file, machine, opts, assume, mm, &mut tee)
        });
        let mut w = written.with_context(|| format!("cannot write {}", output.display()))?;
        let Ok(summary) = result else {
            return Ok(result);
        };
        if rows == 0 {
            w.write_all(&layout.header(0))?;
        }
        let mut f = w.into_inner().map_err(|e| e.into_error())?;
        if layout.format == Format::Npy {
            f.seek(SeekFrom::Start(0))
                .with_context(|| format!("cannot write the .npy header of {}", output.display()))?;
            f.write_all(&npy_header(rows, layout.columns()))?;
        }
        Ok(Ok(summary))
    })();
    match result {
        Ok(Ok(summary)) => {
            staged.commit()?;
            Ok(Ok(summary))
        }
        other => {
            staged.abandon();
            other
        }
    }
}

/// The streaming pipeline in the default mode, or in mm mode (`mm`: what it needs of the
/// whole program).
fn run_mode<R: io::BufRead + Send, S: Sink>(
    src: R,
    file: &str,
    machine: &Machine,
    opts: &ParseOptions,
    assume: Assume,
    mm: Option<MmRun>,
    sink: &mut S,
) -> Result<Summary, stream::Error> {
    match mm {
        Some(mm) => streamed::run(src, file, machine, opts, assume, mm, sink),
        None => stream::run_assuming(src, file, machine, opts, assume, sink),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 20 mm at F0.00006 (10⁻⁶ mm/s) is at least 20/10⁻⁶ s = 2·10⁷ s, 2·10¹⁰ rows at 1 ms:
    /// warned about, naming its line; 1 mm of it beside a 2·10⁷ s dwell names the dwell's.
    #[test]
    fn enormous_outputs_are_warned_naming_the_longest_line() {
        let machine = Machine::paper();
        let period = machine.sample_period_s;
        let opts = ParseOptions::default();
        let dir = std::env::temp_dir().join(format!("cornerplan-enormous-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scan = |text: &str| {
            let path = dir.join("p.nc");
            std::fs::write(&path, text).unwrap();
            prescan(&path, "p.nc", &machine, &opts, usize::MAX).unwrap()
        };
        let slow = scan("G21 G90\nG1 X1 F600\nG1 X21 F0.00006\nG1 X22 F600\nM2\n");
        let want = 20.0 / 1e-6 / period;
        assert!(slow.rows_at_least >= want, "{} rows", slow.rows_at_least);
        let warning = enormous_output("p.nc", &slow, period).expect("warned");
        assert!(warning.starts_with("p.nc:3: warning:"), "{warning}");
        // A dwell is held at the junction that ends the move before it: its line.
        let dwell = scan("G21 G90\nG1 X1 F600\nG1 X2 F0.00006\nG1 X3 F600\nG4 P20000000\nM2\n");
        let warning = enormous_output("p.nc", &dwell, period).expect("warned");
        assert!(warning.starts_with("p.nc:4: warning:"), "{warning}");
        assert!(warning.contains("alone takes 20000000 s"), "{warning}");
        let small = scan("G21 G90\nG1 X10 F600\nG4 P2\nM2\n");
        assert!(enormous_output("p.nc", &small, period).is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
