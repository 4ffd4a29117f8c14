//! `cornerplan identify RECORDING.csv`: f0 and ζ of one axis from an accelerometer
//! recording (time, then one or more columns), printed with the machine JSON's axis entry.

use super::Exit;
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use cornerplan::identify::{
    identify, machine_axis_json, read_csv, CsvOptions, Identified, TimeUnit,
};
use serde::Serialize;
use std::io::{self, Write};
use std::path::PathBuf;

/// Arguments of `cornerplan identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// CSV: time first, then the acceleration (any unit) or several columns (pick one with
    /// --column); `,` `;` or tab separated (detected), decimal commas accepted; a header
    /// row and # comments are allowed. Record a move whose abrupt stop is its most violent
    /// event.
    pub recording: PathBuf,

    /// The acceleration column: a header name (`ay`) or a 1-based index (1 is time);
    /// needed when the file has more than two columns.
    #[arg(long, value_name = "NAME|INDEX")]
    pub column: Option<String>,

    /// The field separator [default: detected: tab, else `;`, else `,`].
    #[arg(long, value_enum)]
    pub delimiter: Option<DelimiterArg>,

    /// The unit of the time column.
    #[arg(long, value_enum, default_value_t = TimeUnitArg::S)]
    pub time_unit: TimeUnitArg,

    /// Print one JSON object instead of the text.
    #[arg(long)]
    pub json: bool,
}

/// `--delimiter`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum DelimiterArg {
    /// `,`
    Comma,
    /// `;`
    Semicolon,
    /// a tab
    Tab,
}

/// `--time-unit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TimeUnitArg {
    /// seconds
    S,
    /// milliseconds
    Ms,
}

#[derive(Serialize)]
struct Out<'a> {
    file: &'a str,
    column: &'a str,
    samples: usize,
    f_damped_hz: f64,
    f0_hz: f64,
    zeta: f64,
    zeta_envelope: f64,
    zeta_half_power: Option<f64>,
    f_fft_hz: f64,
    decay_start_s: f64,
    decay_cycles_used: usize,
    noise_rms: f64,
    machine_axis: serde_json::Value,
}

fn write_text(w: &mut dyn Write, file: &str, n: usize, id: &Identified) -> io::Result<()> {
    writeln!(
        w,
        "{file}: {n} samples, free decay from t = {:.4} s",
        id.decay_start_s
    )?;
    writeln!(
        w,
        "damped frequency f_d   {:.4} Hz (FFT peak {:.4} Hz)",
        id.f_damped_hz, id.f_fft_hz
    )?;
    writeln!(
        w,
        "natural frequency f0   {:.4} Hz  (f_d/√(1 − ζ²))",
        id.f0_hz
    )?;
    writeln!(
        w,
        "damping ratio ζ        {:.5}  (fit of the whole decay; log decrement over {} cycles: {:.5})",
        id.zeta, id.decay_cycles_used, id.zeta_envelope
    )?;
    if id.zeta_half_power.is_finite() {
        writeln!(
            w,
            "ζ half-power           {:.5}  (cross-check)",
            id.zeta_half_power
        )?;
    } else {
        writeln!(w, "ζ half-power           n/a  (a band edge was not found)")?;
    }
    writeln!(w, "noise RMS              {:.4e}", id.noise_rms)?;
    writeln!(w, "machine JSON axis entry:")?;
    writeln!(w, "{}", machine_axis_json(id))
}

pub fn run(args: IdentifyArgs) -> Result<Exit> {
    let file = args.recording.display().to_string();
    let reader = match std::fs::File::open(&args.recording) {
        Ok(f) => io::BufReader::new(f),
        Err(e) => {
            eprintln!("cornerplan: cannot read {file}: {e}");
            return Ok(Exit::InputFailed);
        }
    };
    let options = CsvOptions {
        delimiter: args.delimiter.map(|d| match d {
            DelimiterArg::Comma => b',',
            DelimiterArg::Semicolon => b';',
            DelimiterArg::Tab => b'\t',
        }),
        column: args.column.clone(),
        time_unit: match args.time_unit {
            TimeUnitArg::S => TimeUnit::Seconds,
            TimeUnitArg::Ms => TimeUnit::Milliseconds,
        },
    };
    let identified = read_csv(reader, &file, &options).and_then(|rec| {
        for w in &rec.warnings {
            eprintln!("cornerplan: warning: {w}");
        }
        for n in &rec.notes {
            eprintln!("cornerplan: note: {n}");
        }
        let id = identify(&rec.t_s, &rec.accel)?;
        Ok((rec, id))
    });
    let (rec, id) = match identified {
        Ok(x) => x,
        Err(e) => {
            eprintln!("cornerplan: {e}");
            return Ok(Exit::InputFailed);
        }
    };
    super::output::check_stdout().context("cannot write to standard output")?;
    let n = rec.t_s.len();
    let stdout = io::stdout();
    let mut lock = io::BufWriter::new(stdout.lock());
    let written = if args.json {
        let out = Out {
            file: &file,
            column: &rec.column,
            samples: n,
            f_damped_hz: id.f_damped_hz,
            f0_hz: id.f0_hz,
            zeta: id.zeta,
            zeta_envelope: id.zeta_envelope,
            zeta_half_power: id.zeta_half_power.is_finite().then_some(id.zeta_half_power),
            f_fft_hz: id.f_fft_hz,
            decay_start_s: id.decay_start_s,
            decay_cycles_used: id.decay_cycles_used,
            noise_rms: id.noise_rms,
            machine_axis: serde_json::from_str(&machine_axis_json(&id))
                .expect("machine_axis_json writes JSON"),
        };
        serde_json::to_writer_pretty(&mut lock, &out)
            .map_err(io::Error::from)
            .and_then(|_| lock.write_all(b"\n"))
    } else {
        write_text(&mut lock, &format!("{file} ({})", rec.column), n, &id)
    }
    .and_then(|_| lock.flush());
    if let Err(e) = written {
        if e.kind() != io::ErrorKind::BrokenPipe {
            return Err(e).context("cannot write to standard output");
        }
    }
    Ok(Exit::Ok)
}
