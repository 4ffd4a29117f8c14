//! SVG charts of a simulation (`cornerplan simulate --plot DIR`), drawn with plotters'
//! SVG backend only: text goes out as `<text>` elements (sans-serif), so nothing needs
//! system fonts or C libraries. Exporters are pure: each chart is returned as a string.
//!
//! Charts: the whole path and a corner close-up (programmed, shaped, compensated, model
//! output), feed rate against time, δ̂ per junction against the tolerance, measured corner
//! deviation against √δ̂, the acceleration spectra of the three variants per axis (log
//! scale), and the distortion per axis with and without compensation.

use crate::plan::Plan;
use crate::simulate::{Simulation, COMPENSATED, SHAPED, UNSHAPED, VARIANT_NAMES};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Size of every chart, px.
pub const SIZE: (u32, u32) = (960, 640);
/// Time series are thinned to about this many points per line.
const MAX_POINTS: usize = 4000;

const PROGRAMMED: RGBColor = RGBColor(0, 0, 0);
const C_UNSHAPED: RGBColor = RGBColor(230, 120, 0);
const C_SHAPED: RGBColor = RGBColor(30, 90, 200);
const C_COMPENSATED: RGBColor = RGBColor(0, 150, 60);
const C_MODEL: RGBColor = RGBColor(200, 0, 40);
const VARIANT_COLORS: [RGBColor; 3] = [C_UNSHAPED, C_SHAPED, C_COMPENSATED];

const FONT: &str = "sans-serif";
const AXIS_NAMES: [&str; 3] = ["X", "Y", "Z"];

/// Why a chart could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {chart}: {message}")]
pub struct PlotError {
    pub chart: String,
    pub message: String,
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
/// One line of a chart: points, colour, legend label.
type Line<L> = (Vec<(f64, f64)>, RGBColor, L);
type Draw<T = ()> = Result<T, Box<dyn std::error::Error + 'static>>;

/// One chart: its file name and SVG text.
#[derive(Debug, Clone)]
pub struct Chart {
    pub file_name: String,
    pub svg: String,
}

fn render(name: &str, f: impl FnOnce(&Area) -> Draw) -> Result<Chart, PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        let drawn = root
            .fill(&WHITE)
            .map_err(|e| e.to_string().into())
            .and_then(|_| f(&root))
            .and_then(|_| root.present().map_err(|e| e.to_string().into()));
        drawn.map_err(|e: Box<dyn std::error::Error>| PlotError {
            chart: name.to_string(),
            message: e.to_string(),
        })?;
    }
    Ok(Chart {
        file_name: name.to_string(),
        svg,
    })
}

fn stride(len: usize) -> usize {
    len.div_ceil(MAX_POINTS).max(1)
}

fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> Draw
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()
        .map_err(|e| e.to_string().into())
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Every chart of a simulation.
pub fn charts(sim: &Simulation, plan: &Plan) -> Result<Vec<Chart>, PlotError> {
    let mut out = vec![
        path_chart(sim, None)?,
        corner_chart(sim)?,
        feed_chart(sim)?,
        delta_chart(sim, plan)?,
        corner_deviation_chart(sim)?,
    ];
    for k in 0..sim.axes.len() {
        out.push(spectrum_chart(sim, k)?);
    }
    for k in 0..sim.axes.len() {
        out.push(distortion_chart(sim, k)?);
    }
    Ok(out)
}

/// The XY ranges of a square-ish window with equal scales, for a chart of SIZE.
fn equal_aspect(x: (f64, f64), y: (f64, f64)) -> ((f64, f64), (f64, f64)) {
    // plot area is about (SIZE.0 − 110) × (SIZE.1 − 110) px
    let (w, h) = ((SIZE.0 - 110) as f64, (SIZE.1 - 110) as f64);
    let (dx, dy) = (x.1 - x.0, y.1 - y.0);
    let scale = (dx / w).max(dy / h);
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    (
        (cx - scale * w / 2.0, cx + scale * w / 2.0),
        (cy - scale * h / 2.0, cy + scale * h / 2.0),
    )
}

/// The path in XY: programmed polyline, shaped and compensated commands, model output of
/// the compensated command; the whole path, or the window `zoom` = (centre, half-size mm).
fn path_chart(sim: &Simulation, zoom: Option<([f64; 3], f64, usize)>) -> Result<Chart, PlotError> {
    let name = if zoom.is_some() {
        "corner.svg"
    } else {
        "path.svg"
    };
    render(name, |root| {
        let (xr, yr) = match zoom {
            Some((c, h, _)) => ((c[0] - h, c[0] + h), (c[1] - h, c[1] + h)),
            None => (
                range(sim.polyline.points.iter().map(|p| p[0])),
                range(sim.polyline.points.iter().map(|p| p[1])),
            ),
        };
        let (xr, yr) = equal_aspect(xr, yr);
        let caption = match zoom {
            Some((c, _, j)) => format!(
                "Corner close-up at junction {j} ({:.3}, {:.3}) mm (equal scales)",
                c[0], c[1]
            ),
            None => format!("{}: tool path in XY (equal scales)", sim.report.file),
        };
        let mut chart = ChartBuilder::on(root)
            .caption(caption, (FONT, 22))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        chart
            .configure_mesh()
            .x_desc("X (mm)")
            .y_desc("Y (mm)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        // Cut every line at the window's edge (plotters does not clip lines whose ends
        // lie outside the chart: it would bend them).
        let clip = |rows: &[[f64; 3]]| -> Vec<Vec<(f64, f64)>> {
            let mut parts: Vec<Vec<(f64, f64)>> = Vec::new();
            let mut cur: Vec<(f64, f64)> = Vec::new();
            for w in rows.windows(2) {
                match clip_segment((w[0][0], w[0][1]), (w[1][0], w[1][1]), xr, yr) {
                    Some((p, q)) => {
                        if cur.last() != Some(&p) {
                            if !cur.is_empty() {
                                parts.push(std::mem::take(&mut cur));
                            }
                            cur.push(p);
                        }
                        cur.push(q);
                    }
                    None => {
                        if !cur.is_empty() {
                            parts.push(std::mem::take(&mut cur));
                        }
                    }
                }
            }
            if !cur.is_empty() {
                parts.push(cur);
            }
            parts
        };
        let mut series = |rows: &[[f64; 3]], color: RGBColor, width: u32, label: &str| -> Draw {
            let style = ShapeStyle::from(&color).stroke_width(width);
            for (k, part) in clip(rows).into_iter().enumerate() {
                let s = chart.draw_series(LineSeries::new(part, style))?;
                if k == 0 {
                    s.label(label)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
                }
            }
            Ok(())
        };
        series(&sim.polyline.points, PROGRAMMED, 1, "programmed path")?;
        if zoom.is_some() {
            series(
                &sim.outputs[UNSHAPED],
                C_UNSHAPED,
                2,
                "model output, unshaped command",
            )?;
        }
        series(&sim.commands[SHAPED], C_SHAPED, 2, "shaped command")?;
        series(
            &sim.commands[COMPENSATED],
            C_COMPENSATED,
            2,
            "shaped + compensated command",
        )?;
        series(
            &sim.outputs[COMPENSATED],
            C_MODEL,
            1,
            "model output, compensated command",
        )?;
        // The commands cut the corner on its inside: the legend goes on the outside.
        let pos = match zoom {
            Some((_, _, j)) if j > 0 && j + 1 < sim.polyline.points.len() => {
                let p = &sim.polyline.points;
                let inside: [f64; 2] = std::array::from_fn(|a| {
                    (p[j - 1][a] - p[j][a]) / (sim.polyline.s_mm[j] - sim.polyline.s_mm[j - 1])
                        + (p[j + 1][a] - p[j][a])
                            / (sim.polyline.s_mm[j + 1] - sim.polyline.s_mm[j])
                });
                match (inside[0] > 0.0, inside[1] > 0.0) {
                    (true, true) => SeriesLabelPosition::LowerLeft,
                    (true, false) => SeriesLabelPosition::UpperLeft,
                    (false, true) => SeriesLabelPosition::LowerRight,
                    (false, false) => SeriesLabelPosition::UpperRight,
                }
            }
            _ => SeriesLabelPosition::UpperRight,
        };
        legend(&mut chart, pos)?;
        Ok(())
    })
}

/// The part of the segment p–q inside the rectangle xr × yr (Liang–Barsky), if any.
fn clip_segment(
    p: (f64, f64),
    q: (f64, f64),
    xr: (f64, f64),
    yr: (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (den, num) in [
        (-dx, p.0 - xr.0),
        (dx, xr.1 - p.0),
        (-dy, p.1 - yr.0),
        (dy, yr.1 - p.1),
    ] {
        if den == 0.0 {
            if num < 0.0 {
                return None;
            }
        } else {
            let t = num / den;
            if den < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| (p.0 + t * dx, p.1 + t * dy);
    Some((at(t0), at(t1)))
}

/// The close-up at the corner the shaped command cuts most.
fn corner_chart(sim: &Simulation) -> Result<Chart, PlotError> {
    let worst = sim.report.junctions.iter().max_by(|a, b| {
        a.measured_command
            .shaped_mm
            .total_cmp(&b.measured_command.shaped_mm)
    });
    let (centre, half, j) = match worst {
        Some(c) => {
            let m = c
                .measured_command
                .shaped_mm
                .max(c.measured_model.unshaped_mm)
                .max(c.measured_model.compensated_mm);
            (c.corner_mm, (4.0 * m).max(0.5), c.junction)
        }
        None => (sim.polyline.points[0], 1.0, 0),
    };
    path_chart(sim, Some((centre, half, j)))
}

/// Path speed against time of the programmed profile, the commands and the model output.
fn feed_chart(sim: &Simulation) -> Result<Chart, PlotError> {
    render("feed.svg", |root| {
        let t_s = sim.period_s;
        let speed = |rows: &[[f64; 3]]| -> Vec<(f64, f64)> {
            let st = stride(rows.len());
            (0..rows.len() - 1)
                .step_by(st)
                .map(|i| {
                    let d = (0..3)
                        .map(|a| (rows[i + 1][a] - rows[i][a]).powi(2))
                        .sum::<f64>();
                    (sim.time(i) + 0.5 * t_s, d.sqrt() / t_s)
                })
                .collect()
        };
        let lines = [
            (speed(&sim.programmed), PROGRAMMED, "programmed feed p(t)"),
            (speed(&sim.commands[SHAPED]), C_SHAPED, "shaped command"),
            (
                speed(&sim.commands[COMPENSATED]),
                C_COMPENSATED,
                "shaped + compensated command",
            ),
            (
                speed(&sim.outputs[COMPENSATED]),
                C_MODEL,
                "model output, compensated command",
            ),
        ];
        let (_, vmax) = range(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)));
        let t0 = sim.time(0);
        let t1 = sim.time(sim.len() - 1);
        let mut chart = ChartBuilder::on(root)
            .caption("Feed rate (path speed) against time", (FONT, 22))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, 0.0..vmax.max(1.0) * 1.08)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc("path speed (mm/s)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        for (points, color, label) in lines {
            let style =
                ShapeStyle::from(&color).stroke_width(if color == PROGRAMMED { 2 } else { 1 });
            chart
                .draw_series(LineSeries::new(points, style))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    })
}

/// δ̂ per junction against the tolerance.
fn delta_chart(sim: &Simulation, plan: &Plan) -> Result<Chart, PlotError> {
    render("delta.svg", |root| {
        let js = &sim.report.junctions;
        let points: Vec<(f64, f64)> = js
            .iter()
            .map(|j| (j.junction as f64, j.delta_mm2))
            .collect();
        let tol = plan.tolerance_mm2;
        let ymax = points.iter().map(|p| p.1).fold(tol, f64::max) * 1.15;
        let n = plan.path.junctions.len() as f64;
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Corner deviation index δ̂ (Eq. 17) per junction against the tolerance",
                (FONT, 22),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..n, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc("junction")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_desc("δ̂ (mm²)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        let red = ShapeStyle::from(&C_MODEL).stroke_width(2);
        chart
            .draw_series(LineSeries::new(vec![(0.0, tol), (n, tol)], red))?
            .label(format!("tolerance {tol} mm²"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], red));
        let blue = ShapeStyle::from(&C_SHAPED).filled();
        let size = if points.len() > 60 { 2 } else { 5 };
        chart
            .draw_series(points.iter().map(|&(x, y)| Circle::new((x, y), size, blue)))?
            .label("δ̂ at the planned junction speed")
            .legend(move |(x, y)| Circle::new((x + 12, y), 5, blue));
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// Measured corner deviation per junction beside √δ̂.
fn corner_deviation_chart(sim: &Simulation) -> Result<Chart, PlotError> {
    render("corner_deviation.svg", |root| {
        let js = &sim.report.junctions;
        let n = js.iter().map(|j| j.junction).max().unwrap_or(1) as f64 + 1.0;
        let series: [Line<&str>; 4] = [
            (
                js.iter()
                    .map(|j| (j.junction as f64, j.sqrt_delta_mm))
                    .collect(),
                PROGRAMMED,
                "√δ̂ (Eq. 17 estimate)",
            ),
            (
                js.iter()
                    .map(|j| (j.junction as f64, j.measured_command.shaped_mm))
                    .collect(),
                C_SHAPED,
                "measured, shaped command",
            ),
            (
                js.iter()
                    .map(|j| (j.junction as f64, j.measured_command.compensated_mm))
                    .collect(),
                C_COMPENSATED,
                "measured, compensated command",
            ),
            (
                js.iter()
                    .map(|j| (j.junction as f64, j.measured_model.compensated_mm))
                    .collect(),
                C_MODEL,
                "measured, model output (compensated)",
            ),
        ];
        let ymax = series
            .iter()
            .flat_map(|s| s.0.iter().map(|p| p.1))
            .fold(1e-3, f64::max)
            * 1.15;
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Corner deviation per junction: measured against the estimate",
                (FONT, 22),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..n, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc("junction")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_desc("deviation (mm)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        let size = if js.len() > 60 { 2 } else { 5 };
        for (k, (points, color, label)) in series.into_iter().enumerate() {
            let style = if k == 0 {
                ShapeStyle::from(&color).stroke_width(1)
            } else {
                ShapeStyle::from(&color).filled()
            };
            let s = size - k as i32 % 2;
            let drawn = if k == 0 {
                chart.draw_series(
                    points
                        .iter()
                        .map(move |&(x, y)| Cross::new((x, y), size + 2, style)),
                )?
            } else {
                chart.draw_series(
                    points
                        .into_iter()
                        .map(move |(x, y)| Circle::new((x, y), s.max(2), style)),
                )?
            };
            if k == 0 {
                drawn
                    .label(label)
                    .legend(move |(x, y)| Cross::new((x + 12, y), 6, style));
            } else {
                drawn
                    .label(label)
                    .legend(move |(x, y)| Circle::new((x + 12, y), 5, style));
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// The acceleration spectra of the three variants on one axis, log scale.
fn spectrum_chart(sim: &Simulation, k: usize) -> Result<Chart, PlotError> {
    let ax = &sim.axes[k];
    let name = format!("spectrum_{}.svg", AXIS_NAMES[ax.axis].to_lowercase());
    render(&name, |root| {
        let f_hi = (3.0 * ax.f0_hz).min(0.5 / sim.period_s);
        let top = ax
            .spectra
            .iter()
            .flat_map(|s| s.magnitude.iter().copied())
            .fold(0.0, f64::max)
            .max(1e-12);
        let floor = top * 1e-6;
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "{} axis (f0 = {:.2} Hz, ζ = {:.4}): model acceleration spectrum (Hann window)",
                    AXIS_NAMES[ax.axis], ax.f0_hz, ax.zeta
                ),
                (FONT, 22),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..f_hi, (floor..top * 3.0).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("amplitude (mm/s², log scale)")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        // The resonance band [0.95, 1.05]·f0, shaded.
        let band = ShapeStyle::from(&RGBColor(200, 200, 200).mix(0.4)).filled();
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.95 * ax.f0_hz, floor), (1.05 * ax.f0_hz, top * 3.0)],
                band,
            )))?
            .label("resonance band 0.95–1.05·f0")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], band));
        for v in 0..3 {
            let s = &ax.spectra[v];
            let points: Vec<(f64, f64)> = s
                .freq_hz
                .iter()
                .zip(&s.magnitude)
                .filter(|(f, _)| **f <= f_hi)
                .map(|(f, m)| (*f, m.max(floor)))
                .collect();
            // The shaped and compensated spectra nearly coincide: the shaped one is drawn
            // wider underneath so both show.
            let style = ShapeStyle::from(&VARIANT_COLORS[v]).stroke_width([1, 4, 1][v]);
            let db = sim.report.axes[k].variants[v].resonance_reduction_db;
            let label = if v == UNSHAPED {
                format!("{} command", VARIANT_NAMES[v])
            } else {
                format!("{} command ({db:+.1} dB at f0)", VARIANT_NAMES[v])
            };
            chart
                .draw_series(LineSeries::new(points, style))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// The distortion p(t − τ) − p_out(t) on one axis, with and without compensation.
fn distortion_chart(sim: &Simulation, k: usize) -> Result<Chart, PlotError> {
    let ax = &sim.axes[k];
    let name = format!("distortion_{}.svg", AXIS_NAMES[ax.axis].to_lowercase());
    render(&name, |root| {
        let st = stride(sim.len());
        let lines: Vec<Line<String>> = (0..2)
            .map(|c| {
                let d = &ax.distortion[c];
                let r = &sim.report.axes[k].distortion[c];
                (
                    (0..d.len())
                        .step_by(st)
                        .map(|i| (sim.time(i), d[i] * 1e3))
                        .collect(),
                    [C_SHAPED, C_COMPENSATED][c],
                    format!(
                        "{} command (RMS {:.2} µm, max {:.2} µm)",
                        ["shaped", "shaped + compensated"][c],
                        r.rms_mm * 1e3,
                        r.max_mm * 1e3
                    ),
                )
            })
            .collect();
        let (lo, hi) = range(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)));
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "{} axis: distortion p(t − τ) − p_out(t), τ = {:.2} ms",
                    AXIS_NAMES[ax.axis],
                    sim.tau_s * 1e3
                ),
                (FONT, 22),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(sim.time(0)..sim.time(sim.len() - 1), lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc("distortion (µm)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        for (points, color, label) in lines {
            let style =
                ShapeStyle::from(&color).stroke_width(if color == C_SHAPED { 1 } else { 2 });
            chart
                .draw_series(LineSeries::new(points, style))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// Residual vibration V(f, ζ) of every shaper against frequency for one axis
/// (`cornerplan shapers --plot DIR`), in per cent on a log scale, with the 5 % level.
pub fn shaper_chart(
    axis: &str,
    dynamics: crate::machine::AxisDynamics,
    shapers: &[(String, crate::shape::Shaper)],
) -> Result<Chart, PlotError> {
    const PALETTE: [RGBColor; 12] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
        RGBColor(0, 0, 0),
        RGBColor(120, 60, 0),
    ];
    let name = format!("shapers_{}.svg", axis.to_lowercase());
    render(&name, |root| {
        let (lo, hi) = (0.3 * dynamics.f0_hz, 2.0 * dynamics.f0_hz);
        let (floor, top) = (1e-3, 150.0);
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "{axis} axis (f0 = {:.2} Hz, ζ = {:.4}): residual vibration of each shaper",
                    dynamics.f0_hz, dynamics.zeta
                ),
                (FONT, 22),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(lo..hi, (floor..top).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("residual vibration V (% of unshaped, log scale)")
            .y_label_formatter(&|v| format!("{v}"))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        let five = ShapeStyle::from(&BLACK.mix(0.5)).stroke_width(1);
        chart
            .draw_series(LineSeries::new(vec![(lo, 5.0), (hi, 5.0)], five))?
            .label("5 %")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], five));
        for (i, (label, s)) in shapers.iter().enumerate() {
            let style = ShapeStyle::from(&PALETTE[i % PALETTE.len()]).stroke_width(2);
            let points: Vec<(f64, f64)> = (0..=1400)
                .map(|k| lo + (hi - lo) * k as f64 / 1400.0)
                .map(|f| {
                    (
                        f,
                        (100.0 * s.residual_vibration(f, dynamics.zeta)).clamp(floor, top),
                    )
                })
                .collect();
            chart
                .draw_series(LineSeries::new(points, style))?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    })
}
