//! `cornerplan shapers`: every shaper's impulses and vibration figures for the configured
//! machine's shaped axes.

use super::{Exit, PlanningArgs};
use anyhow::{Context, Result};
use clap::Args;
use cornerplan::machine::{ei_max_tolerance, Machine, ShaperKind, ShaperSpec, EI_MAX_ZETA};
use cornerplan::shape::Shaper;
use cornerplan::shapers::{figures, ShaperFigures};
use serde::Serialize;
use std::path::Path;

#[derive(Debug, Args)]
pub struct ShapersArgs {
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,

    /// Write an SVG chart of V against frequency for every shaper, one per axis, into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<std::path::PathBuf>,

    #[command(flatten)]
    pub planning: PlanningArgs,
}

#[derive(Serialize)]
struct AxisTable {
    axis: &'static str,
    f0_hz: f64,
    zeta: f64,
    shapers: Vec<ShaperFigures>,
    /// The designs that do not exist on this axis at the configured tolerance, and why.
    unavailable: Vec<Unavailable>,
}

#[derive(Serialize)]
struct Unavailable {
    shaper: &'static str,
    reason: String,
}

/// The 2- and 3-hump EI designs that do not exist for damping `zeta` at vibration tolerance
/// `v` (the rows of `EI2_LIMITS` / `EI3_LIMITS`, which the README's `--ei-tolerance` lists),
/// with the reason and the tolerance that would work.
fn unavailable(zeta: f64, v: f64) -> Vec<Unavailable> {
    cornerplan::shapers::ALL
        .iter()
        .filter_map(|&k| {
            let max = ei_max_tolerance(k, zeta);
            if v <= max {
                return None;
            }
            let limits = match k {
                ShaperKind::Ei3 => "EI3_LIMITS",
                _ => "EI2_LIMITS",
            };
            let fix = if max > 0.0 {
                format!("it exists up to --ei-tolerance {max} at this ζ")
            } else {
                format!("it is designed for ζ ≤ {EI_MAX_ZETA} only")
            };
            Some(Unavailable {
                shaper: k.name(),
                reason: format!(
                    "none for ζ = {zeta} at --ei-tolerance {v}: {fix}; see {limits} \
                     (README, --ei-tolerance)"
                ),
            })
        })
        .collect()
}

fn pct(v: f64) -> String {
    format!("{:.2}", 100.0 * v)
}

pub fn run(args: ShapersArgs) -> Result<Exit> {
    let machine = match args.planning.machine() {
        Ok(m) => m,
        Err(e) => {
            eprintln!("cornerplan: {e:#}");
            return Ok(Exit::Usage);
        }
    };
    let tables = axis_tables(&machine);
    if let Some(dir) = &args.plot {
        plot(dir, &tables)?;
    }
    if args.json {
        crate::outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "sample_period_s": machine.sample_period_s,
                "ei_vibration_tolerance": machine.ei_vibration_tolerance,
                "axes": tables,
            }))?
        )?;
        return Ok(Exit::Ok);
    }
    for t in &tables {
        print_table(t, machine.sample_period_s)?;
    }
    Ok(Exit::Ok)
}

/// The figures of every shaper family (and the axis's custom shaper) on every axis the
/// machine has.
fn axis_tables(machine: &Machine) -> Vec<AxisTable> {
    let mut tables = Vec::new();
    for (a, (name, dynamics)) in ["x", "y", "z"]
        .iter()
        .zip(machine.axes.as_array())
        .enumerate()
    {
        let Some(d) = dynamics else { continue };
        let custom = match machine.axis_shapers.as_array()[a] {
            Some(ShaperSpec::Custom { custom }) => Some(Shaper {
                amplitudes: custom.amplitudes.clone(),
                times_s: custom.times_s.clone(),
            }),
            _ => None,
        };
        tables.push(AxisTable {
            axis: name,
            f0_hz: d.f0_hz,
            zeta: d.zeta,
            shapers: figures(
                d,
                machine.sample_period_s,
                machine.ei_vibration_tolerance,
                custom.as_ref(),
            ),
            unavailable: unavailable(d.zeta, machine.ei_vibration_tolerance),
        });
    }
    tables
}

/// `--plot DIR`: one chart of every axis's shapers.
fn plot(dir: &Path, tables: &[AxisTable]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for t in tables {
        let d = cornerplan::machine::AxisDynamics {
            f0_hz: t.f0_hz,
            zeta: t.zeta,
        };
        let list: Vec<(String, Shaper)> = t
            .shapers
            .iter()
            .map(|s| {
                (
                    s.shaper.clone(),
                    Shaper {
                        amplitudes: s.amplitudes.clone(),
                        times_s: s.times_s.clone(),
                    },
                )
            })
            .collect();
        let chart = cornerplan::plot::shaper_chart(&t.axis.to_uppercase(), d, &list)?;
        let path = dir.join(&chart.file_name);
        super::write_atomically(&path, |w| w.write_all(chart.svg.as_bytes()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// One axis's table on standard output: the figures of each shaper, the families
/// without a design here, then the impulses.
fn print_table(t: &AxisTable, period_s: f64) -> Result<()> {
    crate::outln!(
        "axis {} (f0 {} Hz, ζ {}), T = {} s",
        t.axis,
        t.f0_hz,
        t.zeta,
        period_s
    )?;
    crate::outln!(
        "{:<13} {:>4} {:>9} {:>9} {:>7} {:>7} {:>7} {:>7} {:>7} {:>17} {:>12}",
        "shaper",
        "imp",
        "dur ms",
        "delay ms",
        "V-20%",
        "V-10%",
        "V@f0",
        "V+10%",
        "V+20%",
        "V≤5% band Hz",
        "sampled dB"
    )?;
    for s in &t.shapers {
        let band = s
            .band_5pct_hz
            .map_or("-".to_string(), |(lo, hi)| format!("{lo:.2}–{hi:.2}"));
        crate::outln!(
            "{:<13} {:>4} {:>9.3} {:>9.3} {:>7} {:>7} {:>7} {:>7} {:>7} {:>17} {:>12.1}",
            s.shaper,
            s.amplitudes.len(),
            1e3 * s.duration_s,
            1e3 * s.mean_delay_s,
            pct(s.vibration[0]),
            pct(s.vibration[1]),
            pct(s.vibration[2]),
            pct(s.vibration[3]),
            pct(s.vibration[4]),
            band,
            20.0 * s.sampled_residual.max(1e-300).log10()
        )?;
    }
    for u in &t.unavailable {
        crate::outln!("{:<13} {}", u.shaper, u.reason)?;
    }
    crate::outln!(
        "  V in % of the unshaped residual (continuous time); sampled dB: worst residual of the"
    )?;
    crate::outln!(
        "  sampled plant (linear between samples) against the unshaped move, over the move's"
    )?;
    crate::outln!("  position within a sample.")?;
    crate::outln!()?;
    for s in &t.shapers {
        let imp: Vec<String> = s
            .amplitudes
            .iter()
            .zip(&s.times_s)
            .map(|(a, t)| format!("{a:.6}@{:.3}ms", 1e3 * t))
            .collect();
        crate::outln!("  {:<13} {}", s.shaper, imp.join("  "))?;
    }
    crate::outln!()?;
    Ok(())
}
