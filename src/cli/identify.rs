//! `cornerplan identify RECORDING.csv`: f0 and ζ of one axis from an accelerometer
//! recording (time in s, acceleration), printed with the machine JSON's axis entry.

use super::Exit;
use anyhow::{Context, Result};
use clap::Args;
use cornerplan::identify::{identify, machine_axis_json, read_csv, Identified};
use serde::Serialize;
use std::io::{self, Write};
use std::path::PathBuf;

/// Arguments of `cornerplan identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Two-column CSV: time in s, acceleration (any unit); a header row and # comments
    /// are allowed. Record a move whose abrupt stop is its most violent event.
    pub recording: PathBuf,

    /// Print one JSON object instead of the text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Out<'a> {
    file: &'a str,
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
    let identified = read_csv(reader, &file).and_then(|(t, a)| {
        let id = identify(&t, &a)?;
        Ok((t.len(), id))
    });
    let (n, id) = match identified {
        Ok(x) => x,
        Err(e) => {
            eprintln!("cornerplan: {e}");
            return Ok(Exit::InputFailed);
        }
    };
    super::output::check_stdout().context("cannot write to standard output")?;
    let stdout = io::stdout();
    let mut lock = io::BufWriter::new(stdout.lock());
    let written = if args.json {
        let out = Out {
            file: &file,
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
        write_text(&mut lock, &file, n, &id)
    }
    .and_then(|_| lock.flush());
    if let Err(e) = written {
        if e.kind() != io::ErrorKind::BrokenPipe {
            return Err(e).context("cannot write to standard output");
        }
    }
    Ok(Exit::Ok)
}
