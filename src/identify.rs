//! Axis identification: the natural frequency f0 and damping ratio ζ of one axis from an
//! accelerometer recording of an aggressive move (the paper measures f0 by the FFT of such a
//! recording; ζ comes from the decay).
//!
//! Method, on the free decay (the recording from its global |a| maximum onward, taken as
//! the last large excitation — record a move whose abrupt stop is its most violent event,
//! or trim the recording):
//! 1. The DC offset is first the decay's mean, then refined (step 4).
//! 2. FFT of the decay (rectangular window: the decay starts at its largest value and dies
//!    out by itself; zero-padded to 8× the next power of two), peak with sub-bin
//!    interpolation by a parabola through the log magnitudes of the three top bins:
//!    `f_fft_hz`. The half-power band of the same spectrum gives `zeta_half_power`.
//! 3. The extremum of every half cycle is tracked from one to the next (a window of
//!    ± a quarter period around the expected place), its time and value refined by a
//!    least-squares parabola over ± 1/16 cycle. The first extremum is skipped: it may still
//!    be part of the excitation. For a damped sinusoid the extrema of |a| are exactly Td/2
//!    apart and lie exactly on the envelope C·e^{−ζω0·t}, so two weighted least-squares
//!    lines (weights E², the inverse variance of ln E under additive noise) give
//!    Td/2 (times against index) and ζω0 (ln E against time): the logarithmic decrement
//!    over every usable cycle. f_d = 1/Td, ω0 = √(ωd² + (ζω0)²), ζ = ζω0/ω0, which is
//!    f0 = f_d/√(1 − ζ²).
//! 4. With (ζω0, ωd) fixed, the offset and the decay's amplitude and phase are fitted by
//!    linear least squares over the whole decay; the residual RMS is the noise estimate, and
//!    only extrema whose envelope is at least 5 noise RMS are used. Steps 3–4 repeat until
//!    the estimate settles: `zeta_envelope`, `f_damped_extrema_hz`.
//! 5. From there, the model a = c + e^{−σt}(p·cos ωd t + q·sin ωd t) is fitted to every
//!    sample of the decay by Levenberg–Marquardt (maximum likelihood under white noise,
//!    offset included): `f_damped_hz`, `zeta`, `f0_hz`. The extrema are biased by noise
//!    (the largest of noisy samples reads high), the full fit is not: at 1 % noise it halves
//!    the worst ζ error and cuts the worst f0 error fourfold.
//!
//! Why not the FFT peak as f_d: the magnitude peak of a decaying sinusoid is pulled from ωd
//! by its negative-frequency image by up to ζ²/2 (1.1 % at ζ = 0.15), more than the 0.5 % the
//! planner needs. `f_fft_hz` is kept as a cross-check and starts the tracking; it and
//! `zeta_half_power` are finally taken on the decay down to the noise RMS only.
//!
//! Accuracy reached (tests below; 1 kHz; recordings from the FOH model of `crate::sim`
//! after an abrupt stop, with a DC offset of 3 % of the peak; three noise seeds; worst over
//! (f0, ζ) ∈ {(23.9, 0.0641), (39.74, 0.081), (12, 0.02), (80, 0.15)}):
//! - 1 % Gaussian noise (of the peak): f0 within 0.25 %, ζ within 2.2 %;
//! - 5 % noise: f0 within 1.4 %, ζ within 10.3 % (both on 80 Hz, ζ 0.15, whose decay sinks
//!   into the noise within two cycles; the other axes: f0 0.56 %, ζ 7 %);
//! - the closed-form free decay without noise: f0 and ζ to 1e-15 (required: 1e-3).

use nalgebra::{Matrix3, Vector3};
use rustfft::{num_complex::Complex, FftPlanner};
use std::f64::consts::PI;

/// The fewest samples a recording may have.
pub const MIN_SAMPLES: usize = 64;
/// The largest allowed deviation of a sample interval from the median interval (1 %).
pub const MAX_JITTER: f64 = 0.01;
/// The fewest usable half-cycle extrema (for the starting value; the final fit uses every
/// sample).
pub const MIN_EXTREMA: usize = 3;
/// Extrema whose fitted envelope is below this many noise RMS are not used.
const NOISE_MARGIN: f64 = 5.0;

/// One axis's identified dynamics.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// Damped natural frequency f_d = ωd/2π from the fit of the whole decay (Hz).
    pub f_damped_hz: f64,
    /// Undamped natural frequency f0 = f_d/√(1 − ζ²) (Hz): the machine JSON's `f0_hz`.
    pub f0_hz: f64,
    /// Damping ratio ζ = σ/ω0 from the fit of the whole decay (the machine JSON's `zeta`).
    pub zeta: f64,
    /// Damping ratio from the weighted least-squares line through the log of the extrema
    /// (logarithmic decrement over `decay_cycles_used` cycles): the fit's starting value.
    pub zeta_envelope: f64,
    /// Damped frequency from the spacing of the extrema (Hz): the fit's starting value.
    pub f_damped_extrema_hz: f64,
    /// Damping ratio from the half-power bandwidth of the decay's spectrum (a cross-check;
    /// NaN when a band edge cannot be found). It widens when the decay is short or noisy.
    pub zeta_half_power: f64,
    /// Whole damped cycles spanned by the extrema used in the fits.
    pub decay_cycles_used: usize,
    /// Number of half-cycle extrema used in the fits.
    pub extrema_used: usize,
    /// FFT peak of the decay, interpolated between bins (Hz); a cross-check of f_d.
    pub f_fft_hz: f64,
    /// Time at which the free decay was taken to start (the global |a| maximum, s).
    pub decay_start_s: f64,
    /// The DC offset of the recording, fitted with the decay (acceleration unit).
    pub offset: f64,
    /// Noise estimate: RMS residual of the fitted decay model (acceleration unit).
    pub noise_rms: f64,
    /// Weighted RMS residual of the log-envelope line (dimensionless, ≈ relative error of one
    /// extremum's amplitude).
    pub envelope_fit_rms: f64,
}

/// Why a recording could not be read or identified. In-memory data passed to [`identify`]
/// is reported as file `(samples)` with `line` the 1-based sample number.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error("{file}:{line}: cannot read the recording: {source}")]
    Read {
        file: String,
        line: u64,
        #[source]
        source: csv::Error,
    },
    #[error(
        "{file}:{line}: expected {expected} columns as in the first row (time, then the \
         values), found {found}"
    )]
    Columns {
        file: String,
        line: u64,
        expected: usize,
        found: usize,
    },
    #[error("{file}:{line}: {problem}")]
    ColumnChoice {
        file: String,
        line: u64,
        problem: String,
    },
    #[error("{file}:{line}: {column} '{text}' is not a finite number")]
    NotANumber {
        file: String,
        line: u64,
        column: String,
        text: String,
    },
    #[error(
        "{file}:{line}: time {t_s} s does not increase (previous sample at {prev_s} s); \
         sort the recording by time and remove duplicate samples"
    )]
    NonMonotonicTime {
        file: String,
        line: u64,
        t_s: f64,
        prev_s: f64,
    },
    #[error(
        "{file}:{line}: sample interval {dt_s} s differs from the median interval \
         {median_dt_s} s by {jitter_percent:.2} %: {hint}"
    )]
    NonUniformSampling {
        file: String,
        line: u64,
        dt_s: f64,
        median_dt_s: f64,
        jitter_percent: f64,
        hint: &'static str,
    },
    #[error("{file}: {found} samples, at least {needed} are needed to identify an axis")]
    TooFewSamples {
        file: String,
        found: usize,
        needed: usize,
    },
    #[error("time and acceleration have different lengths ({time} and {accel} samples)")]
    LengthMismatch { time: usize, accel: usize },
    #[error(
        "no usable free decay: {reason}; record a longer or stronger decay after an abrupt \
         stop, with the stop the largest acceleration in the recording"
    )]
    NoDecay { reason: String },
}

const IN_MEMORY: &str = "(samples)";

/// The unit of a recording's time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TimeUnit {
    #[default]
    Seconds,
    Milliseconds,
}

/// How to read a recording: everything is detected unless given.
#[derive(Debug, Clone, Default)]
pub struct CsvOptions {
    /// The field separator; `None`: a tab if the first data row has one, else `;` if it
    /// has one, else `,`.
    pub delimiter: Option<u8>,
    /// The acceleration column: a header name, or a 1-based index (1 is time). `None`:
    /// the second column of a two-column file.
    pub column: Option<String>,
    /// The unit of the time column (the first).
    pub time_unit: TimeUnit,
}

/// A recording read by [`read_csv`]: uniform samples, and what was done to get them.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Sample times, s, uniform (resampled if the file's were jittered).
    pub t_s: Vec<f64>,
    /// The chosen column's values at `t_s`.
    pub accel: Vec<f64>,
    /// The separator read, and whether the numbers had decimal commas.
    pub delimiter: u8,
    pub decimal_comma: bool,
    /// The column used: its header name, or `column N`.
    pub column: String,
    /// Samples in the file.
    pub rows: usize,
    /// What was done to the data (resampling), one sentence each.
    pub notes: Vec<String>,
    /// What looks wrong but was read anyway (a rate that looks like ms read as s).
    pub warnings: Vec<String>,
}

/// Intervals up to this many median intervals are jitter (resampled); a longer one is a
/// gap in the recording (refused: interpolating across it would invent a decay).
pub const MAX_GAP: f64 = 1.5;

/// A sample rate below this (Hz) read with time in s is warned about: such a recording
/// cannot resolve a machine axis's resonance, and a time column in ms read as s gives
/// exactly such rates (1 kHz in ms reads as 1 Hz).
pub const SLOW_RATE_HZ: f64 = 50.0;

/// Reads a recording: a time column first and one or more value columns, separated by
/// `,` `;` or tab (detected, or `options.delimiter`), decimal commas accepted when the
/// separator is not a comma; blanks trimmed; `#` comment lines, a UTF-8 byte-order mark
/// and a first header row (the column names) allowed. `file` names the source in errors.
/// Rejects bad rows and non-increasing time with the offending line, gaps longer than
/// [`MAX_GAP`] intervals, and recordings under [`MIN_SAMPLES`]; timestamps jittered by
/// more than [`MAX_JITTER`] are resampled by linear interpolation onto the uniform grid
/// of the mean interval, with a note.
pub fn read_csv(
    mut reader: impl std::io::Read,
    file: &str,
    options: &CsvOptions,
) -> Result<Recording, IdentifyError> {
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|e| IdentifyError::Read {
            file: file.to_owned(),
            line: 0,
            source: csv::Error::from(e),
        })?;
    let body = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes);
    let delimiter = options.delimiter.unwrap_or_else(|| detect_delimiter(body));
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .delimiter(delimiter)
        .from_reader(body);
    let mut decimal_comma = false;
    let mut number = |text: &str| -> Option<f64> {
        let v = if delimiter != b',' && text.contains(',') && !text.contains('.') {
            decimal_comma = true;
            text.replacen(',', ".", 1).parse::<f64>()
        } else {
            text.parse::<f64>()
        };
        v.ok().filter(|x| x.is_finite())
    };
    let scale = match options.time_unit {
        TimeUnit::Seconds => 1.0,
        TimeUnit::Milliseconds => 1e-3,
    };
    let (mut t, mut a, mut lines) = (Vec::new(), Vec::new(), Vec::new());
    let mut header: Option<Vec<String>> = None;
    let mut layout: Option<(usize, usize, String)> = None; // (columns, chosen, its name)
    for (i, record) in rdr.records().enumerate() {
        let record = record.map_err(|source| IdentifyError::Read {
            file: file.to_owned(),
            line: source.position().map_or(0, |p| p.line()),
            source,
        })?;
        let line = record.position().map_or(0, |p| p.line());
        if i == 0 && !record.iter().all(|f| number(f).is_some()) {
            // A first row that is not all numbers is a header.
            header = Some(record.iter().map(str::to_owned).collect());
            continue;
        }
        let (columns, chosen, _) = match &layout {
            Some(l) => l.clone(),
            None => {
                let l = choose_column(file, line, record.len(), header.as_deref(), options)?;
                layout = Some(l.clone());
                l
            }
        };
        if record.len() != columns {
            return Err(IdentifyError::Columns {
                file: file.to_owned(),
                line,
                expected: columns,
                found: record.len(),
            });
        }
        match (number(&record[0]), number(&record[chosen])) {
            (Some(ti), Some(ai)) => {
                t.push(ti * scale);
                a.push(ai);
                lines.push(line);
            }
            (None, _) => {
                return Err(IdentifyError::NotANumber {
                    file: file.to_owned(),
                    line,
                    column: "time".into(),
                    text: record[0].to_owned(),
                })
            }
            (_, None) => {
                return Err(IdentifyError::NotANumber {
                    file: file.to_owned(),
                    line,
                    column: layout.as_ref().map_or(String::new(), |l| l.2.clone()),
                    text: record[chosen].to_owned(),
                })
            }
        }
    }
    if t.len() < MIN_SAMPLES {
        return Err(IdentifyError::TooFewSamples {
            file: file.to_owned(),
            found: t.len(),
            needed: MIN_SAMPLES,
        });
    }
    let column = layout.map_or(String::new(), |l| l.2);
    let rows = t.len();
    let mut notes = Vec::new();
    let mut warnings = Vec::new();
    let sampling = sampling(&t, file, |i| lines[i])?;
    if options.time_unit == TimeUnit::Seconds && 1.0 / sampling.median_s < SLOW_RATE_HZ {
        warnings.push(format!(
            "{file}: the sample interval is {} s ({:.3} Hz), too slow for a machine axis; \
             if the time column is in milliseconds, pass --time-unit ms",
            sampling.median_s,
            1.0 / sampling.median_s
        ));
    }
    let (t, a) = if sampling.worst_jitter > MAX_JITTER {
        let (i, dt) = (
            sampling.worst_index,
            t[sampling.worst_index] - t[sampling.worst_index - 1],
        );
        if dt > MAX_GAP * sampling.median_s {
            return Err(IdentifyError::NonUniformSampling {
                file: file.to_owned(),
                line: lines[i],
                dt_s: dt,
                median_dt_s: sampling.median_s,
                jitter_percent: 100.0 * sampling.worst_jitter,
                hint: "a gap in the recording (intervals up to 1.5 times the median are \
                       resampled); record without dropouts, or cut the recording at the gap",
            });
        }
        let (u, v) = resample(&t, &a);
        notes.push(format!(
            "{file}: sample intervals differ from the median {} s by up to {:.2} % (line {}); \
             resampled by linear interpolation onto a uniform grid of {} samples every {} s",
            sampling.median_s,
            100.0 * sampling.worst_jitter,
            lines[i],
            u.len(),
            u[1] - u[0]
        ));
        (u, v)
    } else {
        (t, a)
    };
    Ok(Recording {
        t_s: t,
        accel: a,
        delimiter,
        decimal_comma,
        column,
        rows,
        notes,
        warnings,
    })
}

/// The separator of the first row that is not a comment: tab, else `;`, else `,`.
fn detect_delimiter(body: &[u8]) -> u8 {
    let first = body
        .split(|&b| b == b'\n')
        .map(|l| l.trim_ascii())
        .find(|l| !l.is_empty() && l[0] != b'#')
        .unwrap_or(b"");
    if first.contains(&b'\t') {
        b'\t'
    } else if first.contains(&b';') {
        b';'
    } else {
        b','
    }
}

/// (columns, index of the acceleration column, its name) from the first data row's width,
/// the header and `--column`.
fn choose_column(
    file: &str,
    line: u64,
    columns: usize,
    header: Option<&[String]>,
    options: &CsvOptions,
) -> Result<(usize, usize, String), IdentifyError> {
    let names = || match header {
        Some(h) => h.join(", "),
        None => format!("no header; columns 1 to {columns}"),
    };
    let bad = |problem: String| IdentifyError::ColumnChoice {
        file: file.to_owned(),
        line,
        problem,
    };
    if columns < 2 {
        return Err(bad(format!(
            "{columns} column; a recording has the time first, then the acceleration"
        )));
    }
    let name_of = |i: usize| match header.and_then(|h| h.get(i)) {
        Some(name) => name.clone(),
        None if columns == 2 => "acceleration".into(),
        None => format!("column {}", i + 1),
    };
    let chosen = match options.column.as_deref() {
        None if columns == 2 => 1,
        None => {
            return Err(bad(format!(
                "{columns} columns ({}); choose the acceleration with --column NAME or \
                 --column INDEX (1-based; 1 is time)",
                names()
            )))
        }
        Some(c) => match c.trim().parse::<usize>() {
            Ok(n) if (2..=columns).contains(&n) => n - 1,
            Ok(n) => {
                return Err(bad(format!(
                    "--column {n}: the index must be between 2 and {columns} (1 is time; \
                     columns: {})",
                    names()
                )))
            }
            Err(_) => {
                let h = header.unwrap_or(&[]);
                let found = h
                    .iter()
                    .position(|x| x == c)
                    .or_else(|| h.iter().position(|x| x.eq_ignore_ascii_case(c)));
                match found {
                    Some(0) => {
                        return Err(bad(format!(
                            "--column {c}: that is the time column; choose an acceleration \
                             ({})",
                            names()
                        )))
                    }
                    Some(i) => i,
                    None => return Err(bad(format!("--column {c}: no such column ({})", names()))),
                }
            }
        },
    };
    Ok((columns, chosen, name_of(chosen)))
}

/// Linear interpolation of (t, a) onto t0 + k·dt, dt the mean interval, k = 0..n−1.
fn resample(t: &[f64], a: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    let dt = (t[n - 1] - t[0]) / (n - 1) as f64;
    let mut j = 0;
    let mut u = Vec::with_capacity(n);
    let mut v = Vec::with_capacity(n);
    for k in 0..n {
        let tk = if k == n - 1 {
            t[n - 1]
        } else {
            t[0] + k as f64 * dt
        };
        while j + 2 < n && t[j + 1] < tk {
            j += 1;
        }
        let w = ((tk - t[j]) / (t[j + 1] - t[j])).clamp(0.0, 1.0);
        u.push(tk);
        v.push(a[j] + w * (a[j + 1] - a[j]));
    }
    (u, v)
}

/// Median interval and the worst deviation from it, of increasing times.
struct Sampling {
    median_s: f64,
    worst_jitter: f64,
    worst_index: usize,
    mean_s: f64,
}

/// Checks that time increases; the median interval and the worst relative deviation from
/// it; `line_of` maps a sample index to the line reported.
fn sampling(
    t_s: &[f64],
    file: &str,
    line_of: impl Fn(usize) -> u64,
) -> Result<Sampling, IdentifyError> {
    for i in 1..t_s.len() {
        if t_s[i].partial_cmp(&t_s[i - 1]) != Some(std::cmp::Ordering::Greater) {
            return Err(IdentifyError::NonMonotonicTime {
                file: file.to_owned(),
                line: line_of(i),
                t_s: t_s[i],
                prev_s: t_s[i - 1],
            });
        }
    }
    let mut dts: Vec<f64> = t_s.windows(2).map(|w| w[1] - w[0]).collect();
    dts.sort_by(f64::total_cmp);
    let median = dts[dts.len() / 2];
    let (mut worst, mut at) = (0.0, 1);
    for i in 1..t_s.len() {
        let jitter = ((t_s[i] - t_s[i - 1]) - median).abs() / median;
        if jitter > worst {
            (worst, at) = (jitter, i);
        }
    }
    Ok(Sampling {
        median_s: median,
        worst_jitter: worst,
        worst_index: at,
        // with jitter bounded, the best period for the whole record
        mean_s: (t_s[t_s.len() - 1] - t_s[0]) / (t_s.len() - 1) as f64,
    })
}

/// Checks that time increases and that every interval is within [`MAX_JITTER`] of the
/// median interval; returns the mean interval.
fn check_sampling(
    t_s: &[f64],
    file: &str,
    line_of: impl Fn(usize) -> u64,
) -> Result<f64, IdentifyError> {
    let s = sampling(t_s, file, &line_of)?;
    if s.worst_jitter > MAX_JITTER {
        let i = s.worst_index;
        return Err(IdentifyError::NonUniformSampling {
            file: file.to_owned(),
            line: line_of(i),
            dt_s: t_s[i] - t_s[i - 1],
            median_dt_s: s.median_s,
            jitter_percent: 100.0 * s.worst_jitter,
            hint: "at most 1 % is allowed; resample the samples uniformly (read_csv does)",
        });
    }
    Ok(s.mean_s)
}

/// One half-cycle extremum of the decay: time from the decay's start (s) and |a − offset|.
#[derive(Debug, Clone, Copy)]
struct Extremum {
    t_s: f64,
    value: f64,
}

/// Identifies f0 and ζ of one axis from its acceleration `accel` sampled at times `t_s`
/// (uniform within 1 %). See the module documentation for the method.
pub fn identify(t_s: &[f64], accel: &[f64]) -> Result<Identified, IdentifyError> {
    if t_s.len() != accel.len() {
        return Err(IdentifyError::LengthMismatch {
            time: t_s.len(),
            accel: accel.len(),
        });
    }
    if t_s.len() < MIN_SAMPLES {
        return Err(IdentifyError::TooFewSamples {
            file: IN_MEMORY.to_owned(),
            found: t_s.len(),
            needed: MIN_SAMPLES,
        });
    }
    for (column, data) in [("time", t_s), ("acceleration", accel)] {
        if let Some(i) = data.iter().position(|x| !x.is_finite()) {
            return Err(IdentifyError::NotANumber {
                file: IN_MEMORY.to_owned(),
                line: i as u64 + 1,
                column: column.into(),
                text: data[i].to_string(),
            });
        }
    }
    let dt = check_sampling(t_s, IN_MEMORY, |i| i as u64 + 1)?;

    let mut sorted = accel.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let start = (0..accel.len())
        .max_by(|&i, &j| {
            (accel[i] - median)
                .abs()
                .total_cmp(&(accel[j] - median).abs())
        })
        .unwrap_or(0);
    let decay = &accel[start..];
    if decay.len() < MIN_SAMPLES {
        return Err(IdentifyError::NoDecay {
            reason: format!(
                "only {} samples follow the largest acceleration at {} s",
                decay.len(),
                t_s[start]
            ),
        });
    }

    let mut offset = decay.iter().sum::<f64>() / decay.len() as f64;
    let centred: Vec<f64> = decay.iter().map(|a| a - offset).collect();
    let (f_fft_hz, zeta_half_power) = decay_spectrum(&centred, dt)?;

    let mut fd_hz = f_fft_hz;
    let mut threshold: Option<f64> = None;
    let mut fit = None;
    for _ in 0..8 {
        let extrema = track_extrema(decay, offset, fd_hz, dt);
        let used = select(&extrema, threshold);
        if used.len() < MIN_EXTREMA {
            return Err(IdentifyError::NoDecay {
                reason: format!(
                    "{} half-cycle extrema above the noise, at least {MIN_EXTREMA} needed",
                    used.len()
                ),
            });
        }
        let f = fit_extrema(used);
        let (c, noise, _) = fit_linear(decay, f.sigma, f.omega_d, dt);
        let settled = fit.as_ref().is_some_and(|p: &(ExtremaFit, usize, f64)| {
            p.1 == used.len()
                && (p.0.omega_d - f.omega_d).abs() <= 1e-12 * f.omega_d
                && (p.0.sigma - f.sigma).abs() <= 1e-10 * f.sigma.abs().max(1e-9)
        });
        fd_hz = f.omega_d / (2.0 * PI);
        offset = c;
        threshold = Some(NOISE_MARGIN * noise);
        fit = Some((f, used.len(), noise));
        if settled {
            break;
        }
    }
    let (f, used, _) = fit.expect("the loop runs at least once");
    let (th, noise) = fit_decay(decay, dt, f.sigma, f.omega_d);
    let (sigma, omega_d) = (th[3], th[4]);
    if !(sigma > 0.0 && omega_d > 0.0) {
        return Err(IdentifyError::NoDecay {
            reason: format!(
                "the decay fit did not converge (σ = {sigma} 1/s, ωd = {omega_d} rad/s)"
            ),
        });
    }
    // The cross-checks again, on the decay down to the noise only: a long noise tail would
    // bury a short decay's spectrum.
    let amplitude = th[1].hypot(th[2]);
    let useful_s = (amplitude / noise).ln().max(0.0) / sigma;
    let n_useful = ((useful_s / dt) as usize).clamp(MIN_SAMPLES, decay.len());
    let centred: Vec<f64> = decay[..n_useful].iter().map(|a| a - th[0]).collect();
    let (f_fft_hz, zeta_half_power) =
        decay_spectrum(&centred, dt).unwrap_or((f_fft_hz, zeta_half_power));
    let omega0 = (omega_d * omega_d + sigma * sigma).sqrt();
    let envelope_omega0 = (f.omega_d * f.omega_d + f.sigma * f.sigma).sqrt();
    let td = 2.0 * PI / omega_d;
    Ok(Identified {
        f_damped_hz: omega_d / (2.0 * PI),
        f0_hz: omega0 / (2.0 * PI),
        zeta: sigma / omega0,
        zeta_envelope: f.sigma / envelope_omega0,
        f_damped_extrema_hz: f.omega_d / (2.0 * PI),
        zeta_half_power,
        decay_cycles_used: (f.span_s / td + 1e-9).floor() as usize,
        extrema_used: used,
        f_fft_hz,
        decay_start_s: t_s[start],
        offset: th[0],
        noise_rms: noise,
        envelope_fit_rms: f.log_rms,
    })
}

/// FFT peak (sub-bin, parabola on log magnitude) and half-power damping of a centred decay.
fn decay_spectrum(decay: &[f64], dt: f64) -> Result<(f64, f64), IdentifyError> {
    let n = 8 * decay.len().next_power_of_two();
    let mut buf: Vec<Complex<f64>> = (0..n)
        .map(|i| Complex::new(decay.get(i).copied().unwrap_or(0.0), 0.0))
        .collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let mag: Vec<f64> = buf[..=n / 2].iter().map(|x| x.norm()).collect();
    // Skip the lowest two resolution cells (8 padded bins each): leakage of the offset.
    let lo = 16.min(n / 2 - 1);
    let k = (lo..n / 2)
        .max_by(|&i, &j| mag[i].total_cmp(&mag[j]))
        .unwrap_or(lo);
    if k == lo || k + 1 >= mag.len() || mag[k] <= 0.0 {
        return Err(IdentifyError::NoDecay {
            reason: "the spectrum of the decay has no resonance peak".to_owned(),
        });
    }
    let (l0, l1, l2) = (mag[k - 1].ln(), mag[k].ln(), mag[k + 1].ln());
    let delta = 0.5 * (l0 - l2) / (l0 - 2.0 * l1 + l2);
    let bin_hz = 1.0 / (n as f64 * dt);
    let f_peak = (k as f64 + delta) * bin_hz;

    let half = mag[k] / std::f64::consts::SQRT_2;
    let crossing = |step: isize| -> Option<f64> {
        let mut i = k as isize;
        loop {
            let j = i + step;
            if j < lo as isize || j as usize >= mag.len() {
                return None;
            }
            let (mi, mj) = (mag[i as usize], mag[j as usize]);
            if mj < half {
                let frac = (mi - half) / (mi - mj);
                return Some((i as f64 + frac * step as f64) * bin_hz);
            }
            i = j;
        }
    };
    let zeta_hp = match (crossing(-1), crossing(1)) {
        (Some(f1), Some(f2)) => {
            // Lorentzian: half power at ω = ωd ± ζω0.
            let sigma = PI * (f2 - f1);
            let omega = 2.0 * PI * f_peak;
            sigma / (sigma * sigma + omega * omega).sqrt()
        }
        _ => f64::NAN,
    };
    Ok((f_peak, zeta_hp))
}

/// Tracks the extremum of every half cycle after the first, from one to the next.
fn track_extrema(decay: &[f64], offset: f64, fd_hz: f64, dt: f64) -> Vec<Extremum> {
    let half = 0.5 / (fd_hz * dt); // samples per half cycle
    let reach = (0.5 * half).floor().max(1.0) as usize;
    let m = ((2.0 * half / 16.0).floor() as usize).max(1);
    let sign0 = (decay[0] - offset).signum();
    let mut out = Vec::new();
    let mut pos = 0.0;
    for k in 1.. {
        let sign = if k % 2 == 0 { sign0 } else { -sign0 };
        let expected = (pos + half).round() as usize;
        let (lo, hi) = (expected.saturating_sub(reach), expected + reach);
        if lo < m || hi + m >= decay.len() {
            break;
        }
        let y = |i: usize| sign * (decay[i] - offset);
        let j = (lo..=hi).max_by(|&a, &b| y(a).total_cmp(&y(b))).unwrap();
        // Least-squares parabola y = p + q·x + r·x² over x = −m … m around j.
        let (mut s0, mut s2, mut s4, mut sy, mut sxy, mut sxxy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for x in -(m as isize)..=(m as isize) {
            let (xf, v) = (x as f64, y((j as isize + x) as usize));
            s0 += 1.0;
            s2 += xf * xf;
            s4 += xf * xf * xf * xf;
            sy += v;
            sxy += xf * v;
            sxxy += xf * xf * v;
        }
        let q = sxy / s2;
        let det = s0 * s4 - s2 * s2;
        let p = (sy * s4 - s2 * sxxy) / det;
        let r = (s0 * sxxy - s2 * sy) / det;
        let (delta, value) = if r < 0.0 && (-q / (2.0 * r)).abs() <= 0.5 {
            (-q / (2.0 * r), p - q * q / (4.0 * r))
        } else {
            (0.0, y(j))
        };
        if value <= 0.0 {
            break;
        }
        pos = j as f64 + delta;
        out.push(Extremum {
            t_s: pos * dt,
            value,
        });
    }
    out
}

/// The leading run of extrema to fit: with no noise estimate yet, down to 30 % of the
/// largest (at least [`MIN_EXTREMA`]); then every one from the start down to the first
/// below the threshold.
fn select(extrema: &[Extremum], threshold: Option<f64>) -> &[Extremum] {
    let largest = extrema.iter().map(|e| e.value).fold(0.0, f64::max);
    let floor = threshold.unwrap_or(0.3 * largest).max(1e-12 * largest);
    let end = extrema
        .iter()
        .position(|e| e.value < floor)
        .unwrap_or(extrema.len());
    let end = if threshold.is_none() {
        end.max(MIN_EXTREMA)
    } else {
        end
    };
    &extrema[..end.min(extrema.len())]
}

#[derive(Debug, Clone, Copy)]
struct ExtremaFit {
    sigma: f64,
    omega_d: f64,
    span_s: f64,
    log_rms: f64,
}

/// Weighted least-squares line y = b + s·x; returns (b, s, weighted RMS residual).
fn weighted_line(points: impl Iterator<Item = (f64, f64, f64)> + Clone) -> (f64, f64, f64) {
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (x, y, w) in points.clone() {
        sw += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let (mx, my) = (sx / sw, sy / sw);
    let slope = (sxy - sw * mx * my) / (sxx - sw * mx * mx);
    let intercept = my - slope * mx;
    let ss: f64 = points
        .map(|(x, y, w)| w * (y - intercept - slope * x).powi(2))
        .sum();
    (intercept, slope, (ss / sw).sqrt())
}

fn fit_extrema(extrema: &[Extremum]) -> ExtremaFit {
    let weight = |e: &Extremum| e.value * e.value;
    let (_, half_period, _) = weighted_line(
        extrema
            .iter()
            .enumerate()
            .map(|(k, e)| (k as f64, e.t_s, weight(e))),
    );
    let (_, slope, log_rms) =
        weighted_line(extrema.iter().map(|e| (e.t_s, e.value.ln(), weight(e))));
    ExtremaFit {
        sigma: -slope,
        omega_d: PI / half_period,
        span_s: extrema[extrema.len() - 1].t_s - extrema[0].t_s,
        log_rms,
    }
}

/// Linear least squares of a = c + e^{−σt}(p·cos ωd t + q·sin ωd t) over the decay with
/// (σ, ωd) fixed; returns (c, RMS residual, (p, q)).
fn fit_linear(decay: &[f64], sigma: f64, omega_d: f64, dt: f64) -> (f64, f64, [f64; 2]) {
    let basis = |i: usize| {
        let t = i as f64 * dt;
        let e = (-sigma * t).exp();
        let (s, c) = (omega_d * t).sin_cos();
        Vector3::new(1.0, e * c, e * s)
    };
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for (i, a) in decay.iter().enumerate() {
        let b = basis(i);
        ata += b * b.transpose();
        atb += b * *a;
    }
    let Some(x) = ata.lu().solve(&atb) else {
        let mean = decay.iter().sum::<f64>() / decay.len() as f64;
        return (mean, f64::INFINITY, [0.0, 0.0]);
    };
    let ss: f64 = decay
        .iter()
        .enumerate()
        .map(|(i, a)| (a - basis(i).dot(&x)).powi(2))
        .sum();
    (x[0], (ss / decay.len() as f64).sqrt(), [x[1], x[2]])
}

/// The decay model a = c + e^{−σt}(p·cos ωd t + q·sin ωd t) fitted by Levenberg–Marquardt
/// over every sample of the decay, from (σ, ωd) of the extrema fits. Least squares on the
/// samples themselves is the maximum-likelihood fit under white Gaussian noise: unlike the
/// extrema, it is not biased by picking maxima of noisy samples.
fn fit_decay(decay: &[f64], dt: f64, sigma: f64, omega_d: f64) -> ([f64; 5], f64) {
    let model = |th: &[f64; 5], i: usize| -> (f64, [f64; 5]) {
        let t = i as f64 * dt;
        let e = (-th[3] * t).exp();
        let (s, c) = (th[4] * t).sin_cos();
        let osc = th[1] * c + th[2] * s;
        let value = th[0] + e * osc;
        let grad = [
            1.0,
            e * c,
            e * s,
            -t * e * osc,
            t * e * (th[2] * c - th[1] * s),
        ];
        (value, grad)
    };
    let cost = |th: &[f64; 5]| -> f64 {
        decay
            .iter()
            .enumerate()
            .map(|(i, a)| (a - model(th, i).0).powi(2))
            .sum()
    };
    let (c0, _, amp) = fit_linear(decay, sigma, omega_d, dt);
    let mut th = [c0, amp[0], amp[1], sigma, omega_d];
    let mut current = cost(&th);
    let mut lambda = 1e-3;
    for _ in 0..200 {
        let mut jtj = nalgebra::Matrix5::<f64>::zeros();
        let mut jtr = nalgebra::Vector5::<f64>::zeros();
        for (i, a) in decay.iter().enumerate() {
            let (v, g) = model(&th, i);
            let g = nalgebra::Vector5::from_row_slice(&g);
            jtj += g * g.transpose();
            jtr += g * (a - v);
        }
        let mut damped = jtj;
        for k in 0..5 {
            damped[(k, k)] *= 1.0 + lambda;
        }
        let Some(step) = damped.lu().solve(&jtr) else {
            break;
        };
        let mut trial = th;
        for k in 0..5 {
            trial[k] += step[k];
        }
        let trial_cost = cost(&trial);
        if trial_cost.is_finite() && trial_cost <= current {
            let small =
                step[3].abs() <= 1e-12 * th[3].abs().max(1e-6) && step[4].abs() <= 1e-13 * th[4];
            th = trial;
            current = trial_cost;
            lambda = (lambda / 3.0).max(1e-12);
            if small {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    (th, (current / decay.len() as f64).sqrt())
}

/// The axis entry for the machine JSON: `{"f0_hz": …, "zeta": …}`.
pub fn machine_axis_json(id: &Identified) -> String {
    serde_json::json!({ "f0_hz": id.f0_hz, "zeta": id.zeta }).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::AxisModel;

    const T: f64 = 1e-3;
    const AXES: [(f64, f64); 4] = [(23.9, 0.0641), (39.74, 0.081), (12.0, 0.02), (80.0, 0.15)];

    /// Deterministic standard normal deviates: xorshift64* and Box–Muller.
    struct Gaussian(u64);

    impl Gaussian {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let r = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
            ((r >> 11) as f64 + 0.5) / (1u64 << 53) as f64 // in (0, 1)
        }
        fn next(&mut self) -> f64 {
            let (u1, u2) = (self.uniform(), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
        }
    }

    /// An accelerometer recording of an aggressive move on the FOH model: a raised-cosine
    /// velocity ramp to 50 mm/s over 0.2 s (gentle), 0.1 s cruise, then an abrupt stop
    /// within one sample; recorded until the decay has fallen by e^{−7} (at least 2 s).
    /// Adds a DC offset of 3 % of the peak and Gaussian noise of `noise` × the peak.
    fn recording(f0: f64, zeta: f64, noise: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let (v, ramp_s, cruise_s) = (50.0, 0.2, 0.1);
        let t0 = 0.05;
        let pos = |t: f64| {
            let tau = t - t0;
            if tau <= 0.0 {
                0.0
            } else if tau < ramp_s {
                0.5 * v * (tau - ramp_s / PI * (PI * tau / ramp_s).sin())
            } else {
                0.5 * v * ramp_s + v * (tau - ramp_s).min(cruise_s)
            }
        };
        let n_move = ((t0 + ramp_s + cruise_s) / T).ceil() as usize + 1;
        let u: Vec<f64> = (0..n_move).map(|i| pos(i as f64 * T)).collect();
        let decay_s = (7.0 / (zeta * 2.0 * PI * f0)).max(2.0);
        let resp = AxisModel::new(f0, zeta, T).simulate(&u, (decay_s / T) as usize);
        let peak = resp
            .acceleration
            .iter()
            .fold(0.0, |m: f64, a| m.max(a.abs()));
        let mut g = Gaussian(seed);
        let a = resp
            .acceleration
            .iter()
            .map(|a| a + 0.03 * peak + noise * peak * g.next())
            .collect();
        let t = (0..resp.len()).map(|i| 0.25 + i as f64 * T).collect();
        (t, a)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// Worst relative errors (f0, ζ, ζ half-power) over the four axes and three seeds.
    fn worst_errors(noise: f64) -> (f64, f64, f64) {
        let mut worst = (0.0f64, 0.0f64, 0.0f64);
        for (f0, zeta) in AXES {
            for seed in [0x9E37_79B9_7F4A_7C15, 0xD1B5_4A32_D192_ED03, 12345] {
                let (t, a) = recording(f0, zeta, noise, seed);
                let id = identify(&t, &a).unwrap();
                let e = (
                    rel(id.f0_hz, f0),
                    rel(id.zeta, zeta),
                    rel(id.zeta_half_power, zeta),
                );
                eprintln!(
                    "noise {noise}: f0 {f0} ζ {zeta}: f0 {:.4} ({:.2e}), ζ {:.5} ({:.2e}), \
                     ζ_hp {:.5} ({:.2e}), f_fft {:.3}, {} cycles",
                    id.f0_hz,
                    e.0,
                    id.zeta,
                    e.1,
                    id.zeta_half_power,
                    e.2,
                    id.f_fft_hz,
                    id.decay_cycles_used
                );
                worst = (worst.0.max(e.0), worst.1.max(e.1), worst.2.max(e.2));
            }
        }
        eprintln!(
            "noise {noise}: worst f0 {:.2e}, ζ {:.2e}, ζ_hp {:.2e}",
            worst.0, worst.1, worst.2
        );
        worst
    }

    #[test]
    fn recovers_axes_at_one_percent_noise() {
        // Required (brief): f0 within 0.5 %, ζ within 10 %. Measured worst: f0 2.5e-3,
        // ζ 2.2e-2.
        let (f0, zeta, _) = worst_errors(0.01);
        assert!(f0 <= 0.005, "f0 {f0}");
        assert!(zeta <= 0.10, "ζ {zeta}");
    }

    #[test]
    fn recovers_axes_at_five_percent_noise() {
        // Measured worst: f0 1.4e-2, ζ 1.0e-1, both on (80 Hz, ζ 0.15), whose decay falls
        // into 5 % noise within two cycles.
        let (f0, zeta, _) = worst_errors(0.05);
        assert!(f0 <= 0.02, "f0 {f0}");
        assert!(zeta <= 0.15, "ζ {zeta}");
    }

    #[test]
    fn reads_csv_with_header_comments_and_reports_bad_rows_by_line() {
        let mut text = String::from("# recorded on X\ntime_s, accel_mm_s2\n");
        for i in 0..100 {
            text += &format!("{}, {}\n", i as f64 * 1e-3, (i as f64).sin());
        }
        let rec = read_csv(text.as_bytes(), "x.csv", &CsvOptions::default()).unwrap();
        let (t, a) = (rec.t_s, rec.accel);
        assert_eq!((t.len(), a.len()), (100, 100));
        assert_eq!(a[3], 3f64.sin());
        let lines = |n: usize, bad: &str| {
            let mut s = String::new();
            for i in 0..n {
                if i == 10 {
                    s += bad;
                } else {
                    s += &format!("{},0\n", i as f64 * 1e-3);
                }
            }
            s
        };
        let err = |s: String| {
            read_csv(s.as_bytes(), "r.csv", &CsvOptions::default())
                .unwrap_err()
                .to_string()
        };
        // Line numbers are 1-based: sample 10 sits on line 11.
        assert_eq!(
            err(lines(100, "0.010,abc\n")),
            "r.csv:11: acceleration 'abc' is not a finite number"
        );
        assert!(err(lines(100, "0.010,1,2\n")).starts_with("r.csv:11: expected 2 columns"));
        assert!(err(lines(100, "0.005,0\n"))
            .starts_with("r.csv:11: time 0.005 s does not increase (previous sample at 0.009"));
        // a gap (an interval of 2 medians) is refused; jitter is resampled (test below)
        assert!(err(lines(100, "")).starts_with("r.csv:11: sample interval"));
        assert_eq!(
            err(lines(20, "0.010,0\n")),
            "r.csv: 20 samples, at least 64 are needed to identify an axis"
        );
    }

    #[test]
    fn rejects_bad_in_memory_input() {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * T).collect();
        let mut a = vec![0.0; 100];
        assert!(matches!(
            identify(&t, &a[..99]),
            Err(IdentifyError::LengthMismatch { .. })
        ));
        a[5] = f64::NAN;
        assert!(matches!(
            identify(&t, &a),
            Err(IdentifyError::NotANumber { line: 6, .. })
        ));
        let mut t2 = t.clone();
        t2[50] = t2[49];
        assert!(matches!(
            identify(&t2, &vec![0.0; 100]),
            Err(IdentifyError::NonMonotonicTime { line: 51, .. })
        ));
    }

    #[test]
    fn prints_the_machine_json_axis_entry() {
        let (t, a) = recording(23.9, 0.0641, 0.01, 7);
        let id = identify(&t, &a).unwrap();
        let v: serde_json::Value = serde_json::from_str(&machine_axis_json(&id)).unwrap();
        assert_eq!(v.as_object().unwrap().len(), 2);
        assert_eq!(v["f0_hz"].as_f64().unwrap(), id.f0_hz);
        assert_eq!(v["zeta"].as_f64().unwrap(), id.zeta);
    }

    #[test]
    fn recovers_closed_form_free_decay_exactly() {
        // a(t) = e^{−ζω0 t}·cos(ωd t + 0.7), no noise, no offset: 1e-3 relative (brief).
        for (f0, zeta) in AXES {
            let w0 = 2.0 * PI * f0;
            let wd = w0 * (1.0 - zeta * zeta).sqrt();
            let n = (10.0 / (zeta * w0) / T) as usize;
            let t: Vec<f64> = (0..n).map(|i| i as f64 * T).collect();
            let a: Vec<f64> = t
                .iter()
                .map(|t| 800.0 * (-zeta * w0 * t).exp() * (wd * t + 0.7).cos())
                .collect();
            let id = identify(&t, &a).unwrap();
            eprintln!(
                "closed form f0 {f0} ζ {zeta}: f0 {:.2e}, ζ {:.2e}, fd {:.2e}, ζ_hp {:.2e}, f_fft {:.2e}",
                rel(id.f0_hz, f0),
                rel(id.zeta, zeta),
                rel(id.f_damped_hz, wd / (2.0 * PI)),
                rel(id.zeta_half_power, zeta),
                rel(id.f_fft_hz, wd / (2.0 * PI)),
            );
            assert!(rel(id.f0_hz, f0) <= 1e-3);
            assert!(rel(id.zeta, zeta) <= 1e-3);
        }
    }
}
