//! The single-file job on the streaming pipeline: rows are planned, encoded on every core
//! and written as they are produced, to a temporary file renamed on success (or to
//! standard output).

use anyhow::{bail, Context, Result};
use cornerplan::machine::Machine;
use cornerplan::parse::{ParseOptions, ReadError, Reader};
use cornerplan::plan::PathBuilder;
use cornerplan::shape::AxisShaping;
use cornerplan::stream::{self, Assume, Summary};
use cornerplan::write::{npy_header, with_parallel_writer, Format, Layout};
use std::fs::File;
use std::io::{self, BufReader, Seek, SeekFrom, Write};
use std::path::Path;

/// What a first pass over the program tells before any row is written.
pub struct Prescan {
    /// Any block moves Z (the output gets a z column).
    pub moves_z: bool,
    /// Some junction has a corner tolerance in mm (G64 P, or the machine's): that mode
    /// renders the command in its search, so it runs in memory, not streamed.
    pub mm_tolerance: bool,
    /// The carried axes the program names (`--extra-axes carry`), bit i for `CARRIED[i]`.
    pub carried_axes: u8,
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
    let mut mm_tolerance = machine.tolerance_mm.is_some();
    let mut read = 0usize;
    loop {
        commands.clear();
        let more = reader.read_into(&mut commands, 4096)?;
        read += commands.len();
        for c in &commands {
            mm_tolerance |= stream::asks_mm_tolerance(c);
            if !builder.push(c) {
                return Ok(Prescan {
                    moves_z: builder.moves_z(),
                    mm_tolerance,
                    carried_axes: builder.carried_axes(),
                });
            }
        }
        if !more || read >= max_commands {
            return Ok(Prescan {
                moves_z: builder.moves_z(),
                mm_tolerance,
                carried_axes: builder.carried_axes(),
            });
        }
        let _ = builder.take();
    }
}

/// Buffer of the output file (only the header is ever buffered: see [`run`]).
pub const WRITE_BUFFER: usize = 1 << 14;

/// Streams `input` to `output` (`-` for standard output) in `layout`, stopping if what
/// `assume` says fails to hold (see [`stream::run_assuming`]).
pub fn run(
    input: &Path,
    file: &str,
    output: &Path,
    settings: &super::plan::Settings,
    layout: Layout,
    assume: Assume,
) -> Result<Result<Summary, stream::Error>> {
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
        let (result, rows, written) = with_parallel_writer(w, layout, threads, |sink| {
            stream::run_assuming(src, file, machine, opts, assume, sink)
        });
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
    let result = (|| -> Result<Result<Summary, stream::Error>> {
        // Small: the encoders hand over pieces of hundreds of kB, which a buffer smaller
        // than them passes straight to the file instead of copying.
        let w = io::BufWriter::with_capacity(WRITE_BUFFER, f);
        let src = open()?;
        let (result, rows, written) = with_parallel_writer(w, layout, threads, |sink| {
            stream::run_assuming(src, file, machine, opts, assume, sink)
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
