//! SVG charts of a simulation (`cornerplan simulate --plot DIR`) and of the shaper family
//! (`cornerplan shapers --plot DIR`), drawn with plotters' SVG backend only: text goes out
//! as `<text>` elements (sans-serif), so nothing needs system fonts or C libraries.
//! Exporters are pure: each chart is returned as a string.
//!
//! Charts: the whole path and a corner close-up (programmed, shaped, compensated, model
//! output), feed rate against time, δ̂ per junction against the tolerance, measured corner
//! deviation against √δ̂, the acceleration spectra of the three variants per axis (log
//! scale), and the distortion per axis with and without compensation.
//!
//! **Size.** Every series is reduced in pixel space before it is written, so a chart's
//! size is bounded by its pixels, not by the program's length:
//! - a series against time (or frequency, or junction) keeps at most its minimum and its
//!   maximum in each pixel column, in their order, and its first and last point
//!   ([`decimate_columns`]): every peak stays where it is, and a million samples become
//!   about two thousand points;
//! - a path in XY is cut to the window, reduced to the points a line within half a pixel
//!   needs ([`simplify`]), and if a chart still holds more than [`PATH_POINT_BUDGET`]
//!   points (a long program whose path crosses itself over and over), pieces of path drawn
//!   more than once are drawn once, on a pixel grid coarsened until the budget holds;
//! - markers (one per junction) keep the lowest and the highest of each pixel column.
//!
//! **Legends** sit below the chart, outside the data area: no curve is ever hidden under
//! a legend box. Curves that may coincide differ by width and dash (`stroke-dasharray`),
//! not only by colour.
//!
//! **Window.** [`Window`] restricts the path chart, the corner close-up and every time
//! chart to a stretch of the programmed clock or a range of junctions; the spectra stay
//! those of the whole program.

use crate::plan::Plan;
use crate::profile::runs;
use crate::simulate::{Simulation, COMPENSATED, SHAPED, UNSHAPED, VARIANT_NAMES};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::HashSet;

/// Size of every chart without its legend, px; the legend adds rows below.
pub const SIZE: (u32, u32) = (960, 640);
/// Most points a path chart writes (about 9 bytes each in the SVG, so ≲ 1.2 MB).
pub const PATH_POINT_BUDGET: usize = 130_000;
/// A path is simplified to within this distance of every sample, px.
const PATH_TOLERANCE_PX: f64 = 0.5;

const PROGRAMMED: RGBColor = RGBColor(0, 0, 0);
const C_UNSHAPED: RGBColor = RGBColor(230, 120, 0);
const C_SHAPED: RGBColor = RGBColor(30, 90, 200);
const C_COMPENSATED: RGBColor = RGBColor(0, 150, 60);
const C_MODEL: RGBColor = RGBColor(200, 0, 40);
const C_CORNER: RGBColor = RGBColor(1, 1, 1);
const VARIANT_COLORS: [RGBColor; 3] = [C_UNSHAPED, C_SHAPED, C_COMPENSATED];

const FONT: &str = "sans-serif";
const AXIS_NAMES: [&str; 3] = ["X", "Y", "Z"];
const DASH: &str = "9 5";

/// Why a chart could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {chart}: {message}")]
pub struct PlotError {
    pub chart: String,
    pub message: String,
}

/// A window that cannot be shown: the flag's value and what is wrong with it.
#[derive(Debug, thiserror::Error)]
#[error("{flag} {value}: {message}")]
pub struct WindowError {
    pub flag: &'static str,
    pub value: String,
    pub message: String,
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Draw<T = ()> = Result<T, Box<dyn std::error::Error + 'static>>;
type Px = (i32, i32);
/// A chart on an SVG area with coordinates X × Y.
type Cartesian<'a, 'b, X, Y> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<
        <X as plotters::coord::ranged1d::AsRangedCoord>::CoordDescType,
        <Y as plotters::coord::ranged1d::AsRangedCoord>::CoordDescType,
    >,
>;

/// One chart: its file name and SVG text.
#[derive(Debug, Clone)]
pub struct Chart {
    pub file_name: String,
    pub svg: String,
}

/// The stretch of the program the charts show. Either end of a range may be open.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub enum Window {
    /// The whole program.
    #[default]
    Whole,
    /// `--window T0:T1`: seconds on the programmed clock (t = 0 at the start of motion).
    Time(Option<f64>, Option<f64>),
    /// `--junctions A:B`: junctions A to B inclusive (0 is the start point).
    Junctions(Option<usize>, Option<usize>),
}

fn split_range(s: &str) -> Option<(&str, &str)> {
    let (a, b) = s.split_once(':')?;
    Some((a.trim(), b.trim()))
}

impl Window {
    /// Parses `--window T0:T1` (seconds; `2.5:` and `:10` leave an end open).
    pub fn parse_time(s: &str) -> Result<Window, String> {
        let bad = || {
            format!("expected T0:T1 in seconds, e.g. 1.5:3 or 2: (an end may be left out), found \"{s}\"")
        };
        let (a, b) = split_range(s).ok_or_else(bad)?;
        let num = |v: &str| -> Result<Option<f64>, String> {
            if v.is_empty() {
                return Ok(None);
            }
            match v.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(bad()),
            }
        };
        let (t0, t1) = (num(a)?, num(b)?);
        if let (Some(t0), Some(t1)) = (t0, t1) {
            if t0 >= t1 {
                return Err(format!(
                    "the window must end after it starts, found {t0} s to {t1} s"
                ));
            }
        }
        Ok(Window::Time(t0, t1))
    }

    /// Parses `--junctions A:B` (junction indices, inclusive; `A:` and `:B` allowed).
    pub fn parse_junctions(s: &str) -> Result<Window, String> {
        let bad = || {
            format!("expected A:B, two junction numbers as the JSON report lists them, e.g. 10:20 or 10: (an end may be left out), found \"{s}\"")
        };
        let (a, b) = split_range(s).ok_or_else(bad)?;
        let num = |v: &str| -> Result<Option<usize>, String> {
            if v.is_empty() {
                Ok(None)
            } else {
                v.parse::<usize>().map(Some).map_err(|_| bad())
            }
        };
        let (a, b) = (num(a)?, num(b)?);
        if let (Some(a), Some(b)) = (a, b) {
            if a > b {
                return Err(format!(
                    "the first junction must not be after the last, found {a}:{b}"
                ));
            }
        }
        Ok(Window::Junctions(a, b))
    }
}

/// The programmed motion on one variant's clock: each junction's passage time and the
/// plan's feed as the corners of its piecewise linear speed (exact: the profile is
/// trapezoidal per block, section 4.3).
struct Timeline {
    passage_s: Vec<f64>,
    feed: Vec<(f64, f64)>,
}

fn timeline(sim: &Simulation, plan: &Plan, variant: usize) -> Timeline {
    let n = plan.path.junctions.len();
    let delay = if variant == UNSHAPED { 0.0 } else { sim.tau_s };
    let infos = &sim.trajectories[variant].runs;
    let mut passage_s = vec![0.0; n];
    let mut feed = vec![(sim.time(0), 0.0)];
    for (run, info) in runs(plan).iter().zip(infos) {
        let base = info.offset as f64 * sim.period_s + delay;
        for (i, ph) in run.phases.iter().enumerate() {
            let b = run.first_block + i;
            let ts = base + run.block_start_s[i];
            if i == 0 {
                passage_s[b] = ts;
            }
            feed.extend([
                (ts, ph.v_in),
                (ts + ph.t_acc, ph.v_peak),
                (ts + ph.t_acc + ph.t_cruise, ph.v_peak),
                (ts + ph.duration(), ph.v_out),
            ]);
            passage_s[b + 1] = ts + ph.duration();
        }
    }
    feed.push((sim.time(sim.len() - 1), 0.0));
    Timeline { passage_s, feed }
}

/// A window made concrete: the time span on the programmed (unshaped) clock and on the
/// shaped clock, and the junctions shown.
#[derive(Debug, Clone)]
struct Span {
    /// [t0, t1] on the programmed clock, s.
    programmed: (f64, f64),
    /// The same stretch of path on the shaped and compensated commands' clock, s.
    delayed: (f64, f64),
    /// Time axis of the time charts, s.
    axis: (f64, f64),
    /// Junctions shown, inclusive.
    junctions: (usize, usize),
    /// Caption suffix.
    label: Option<String>,
}

/// The passage times of all three clocks and the span a window covers.
struct Layout {
    clocks: [Timeline; 3],
    span: Span,
}

impl Span {
    fn whole(sim: &Simulation) -> Span {
        let grid = (sim.time(0), sim.time(sim.len() - 1));
        Span {
            programmed: grid,
            delayed: grid,
            axis: grid,
            junctions: (0, usize::MAX),
            label: None,
        }
    }
}

fn layout(sim: &Simulation, plan: &Plan, window: Window) -> Result<Layout, WindowError> {
    let clocks: [Timeline; 3] = std::array::from_fn(|v| timeline(sim, plan, v));
    let grid = (sim.time(0), sim.time(sim.len() - 1));
    let last_junction = plan.path.junctions.len() - 1;
    let shift = sim.tau_s;
    let span = match window {
        Window::Whole => Span {
            junctions: (0, last_junction),
            ..Span::whole(sim)
        },
        Window::Time(a, b) => {
            let value = format!("{}:{}", opt(a), opt(b));
            let t0 = a.unwrap_or(grid.0).max(grid.0);
            let t1 = b.unwrap_or(grid.1).min(grid.1);
            if t0 >= t1 {
                return Err(WindowError {
                    flag: "--window",
                    value,
                    message: format!(
                        "the simulation runs from {:.3} s to {:.3} s; give a window inside it",
                        grid.0, grid.1
                    ),
                });
            }
            let pass = &clocks[UNSHAPED].passage_s;
            let j0 = pass.partition_point(|&t| t < t0);
            let j1 = pass.partition_point(|&t| t <= t1);
            Span {
                programmed: (t0, t1),
                delayed: (t0 + shift, t1 + shift),
                axis: (t0, t1),
                junctions: if j1 > j0 {
                    (j0, j1 - 1)
                } else {
                    (j0.min(last_junction), j0.min(last_junction))
                },
                label: Some(format!("t = {t0:.3}–{t1:.3} s")),
            }
        }
        Window::Junctions(a, b) => {
            let (j0, j1) = (a.unwrap_or(0), b.unwrap_or(last_junction));
            if j1 > last_junction {
                return Err(WindowError {
                    flag: "--junctions",
                    value: format!("{}:{}", opt(a), opt(b)),
                    message: format!(
                        "the program has junctions 0 to {last_junction} (0 is the start point)"
                    ),
                });
            }
            let margin = sim.report.corner_window_s;
            let at = |v: usize, j: usize| clocks[v].passage_s[j];
            let programmed = (at(UNSHAPED, j0) - margin, at(UNSHAPED, j1) + margin);
            let delayed = (at(SHAPED, j0) - margin, at(COMPENSATED, j1) + margin);
            Span {
                programmed,
                delayed,
                axis: (programmed.0.max(grid.0), delayed.1.min(grid.1)),
                junctions: (j0, j1),
                label: Some(format!("junctions {j0}–{j1}")),
            }
        }
    };
    Ok(Layout { clocks, span })
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

// ---------------------------------------------------------------------------------------
// Reduction in pixel space.

/// Reduces a series whose x never decreases (pixel coordinates) to at most two points per
/// pixel column: the first lowest and the first highest point of the column, in the order
/// they come, plus the series' first and last point. Extremes and order are kept, so the
/// drawn line covers exactly the pixels of every column the full series covers.
pub fn decimate_columns(points: &[Px]) -> Vec<Px> {
    let mut out: Vec<Px> = Vec::with_capacity(points.len().min(4096));
    let Some(&first) = points.first() else {
        return out;
    };
    out.push(first);
    let mut i = 0;
    while i < points.len() {
        let col = points[i].0;
        let (mut lo, mut hi) = (i, i);
        let mut k = i;
        while k < points.len() && points[k].0 == col {
            if points[k].1 < points[lo].1 {
                lo = k;
            }
            if points[k].1 > points[hi].1 {
                hi = k;
            }
            k += 1;
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        for idx in [a, b] {
            if out.last() != Some(&points[idx]) {
                out.push(points[idx]);
            }
        }
        i = k;
    }
    let last = points[points.len() - 1];
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// Markers: the lowest and the highest of each pixel column, duplicates dropped.
fn decimate_markers(points: &[Px]) -> Vec<Px> {
    let mut seen = HashSet::new();
    let mut by_col: std::collections::BTreeMap<i32, (i32, i32)> = Default::default();
    for &(x, y) in points {
        let e = by_col.entry(x).or_insert((y, y));
        e.0 = e.0.min(y);
        e.1 = e.1.max(y);
    }
    by_col
        .into_iter()
        .flat_map(|(x, (lo, hi))| [(x, lo), (x, hi)])
        .filter(|p| seen.insert(*p))
        .collect()
}

/// The points of a polyline (pixel coordinates) a line within `tol` px of every point
/// needs, in order (the cone-intersection method: a point is dropped while one straight
/// line from the last kept point can pass within `tol` of it and of all dropped since;
/// a reversal is always kept, so no spike is lost).
pub fn simplify(points: &[Px], tol: f64) -> Vec<Px> {
    let mut out: Vec<Px> = Vec::new();
    let Some(&first) = points.first() else {
        return out;
    };
    out.push(first);
    let mut anchor = first;
    let mut last = first;
    // Allowed directions from the anchor (relative to `reference`), and the farthest
    // distance reached since the anchor.
    let mut cone: Option<(f64, f64)> = None;
    let mut reference = 0.0f64;
    let mut reach = 0.0f64;
    let wrap = |a: f64| {
        let t = std::f64::consts::TAU;
        let r = a.rem_euclid(t);
        if r > std::f64::consts::PI {
            r - t
        } else {
            r
        }
    };
    for &p in &points[1..] {
        if p == last {
            continue;
        }
        let (dx, dy) = ((p.0 - anchor.0) as f64, (p.1 - anchor.1) as f64);
        let d = dx.hypot(dy);
        let inside = match cone {
            _ if d <= tol => d + tol >= reach || cone.is_none(),
            None => true,
            Some((lo, hi)) => {
                let rel = wrap(dy.atan2(dx) - reference);
                rel >= lo && rel <= hi && d + tol >= reach
            }
        };
        if !inside {
            out.push(last);
            anchor = last;
            cone = None;
            reach = 0.0;
        }
        let (dx, dy) = ((p.0 - anchor.0) as f64, (p.1 - anchor.1) as f64);
        let d = dx.hypot(dy);
        if d > tol {
            let h = (tol / d).asin();
            cone = Some(match cone {
                None => {
                    reference = dy.atan2(dx);
                    (-h, h)
                }
                Some((lo, hi)) => {
                    let rel = wrap(dy.atan2(dx) - reference);
                    (lo.max(rel - h), hi.min(rel + h))
                }
            });
        }
        reach = reach.max(d);
        last = p;
    }
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// The pieces of `parts` on a grid of `cell` px, each piece of path between two cells
/// drawn once (the first time it comes), simplified again.
fn merge_on_grid(parts: &[Vec<Px>], cell: i32) -> Vec<Vec<Px>> {
    let snap = |p: Px| {
        (
            p.0.div_euclid(cell) * cell + cell / 2,
            p.1.div_euclid(cell) * cell + cell / 2,
        )
    };
    let mut seen: HashSet<(Px, Px)> = HashSet::new();
    let mut out = Vec::new();
    for part in parts {
        let mut cur: Vec<Px> = Vec::new();
        let mut prev: Option<Px> = None;
        for &p in part {
            let c = snap(p);
            match prev {
                Some(a) if a == c => continue,
                Some(a) => {
                    let key = if a < c { (a, c) } else { (c, a) };
                    if seen.insert(key) {
                        if cur.is_empty() {
                            cur.push(a);
                        }
                        cur.push(c);
                    } else if !cur.is_empty() {
                        out.push(simplify(&std::mem::take(&mut cur), PATH_TOLERANCE_PX));
                    }
                }
                None => {}
            }
            prev = Some(c);
        }
        if !cur.is_empty() {
            out.push(simplify(&cur, PATH_TOLERANCE_PX));
        }
    }
    out
}

/// Points a set of polylines writes, counting a polyline's own markup as ten points.
fn cost(lines: &[Vec<Vec<Px>>]) -> usize {
    lines.iter().flatten().map(|part| part.len() + 10).sum()
}

/// Brings the path series of one chart within [`PATH_POINT_BUDGET`]: simplified to half a
/// pixel; if that is not enough, every series merged on a pixel grid (1, 2, 4, ... px)
/// until the chart fits.
fn thin_paths(lines: Vec<Vec<Vec<Px>>>) -> Vec<Vec<Vec<Px>>> {
    let simplified: Vec<Vec<Vec<Px>>> = lines
        .into_iter()
        .map(|parts| {
            parts
                .iter()
                .map(|p| simplify(p, PATH_TOLERANCE_PX))
                .filter(|p| !p.is_empty())
                .collect()
        })
        .collect();
    let mut cell = 1;
    let mut current = simplified.clone();
    while cost(&current) > PATH_POINT_BUDGET && cell <= 1 << 12 {
        current = simplified.iter().map(|s| merge_on_grid(s, cell)).collect();
        cell *= 2;
    }
    current
}

// ---------------------------------------------------------------------------------------
// Legends and drawing.

/// How a series is drawn (and shown in the legend).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mark {
    /// A line of this width.
    Line(u32),
    /// Filled dots of this radius.
    Dot(u32),
    /// Crosses of this half-size.
    Cross(u32),
    /// A shaded band.
    Band,
    /// A ring around a point.
    Ring,
}

/// One entry of a legend: what the series is and how it is drawn.
#[derive(Debug, Clone)]
struct Key {
    label: String,
    color: RGBColor,
    mark: Mark,
    /// Dashed line (`stroke-dasharray`); the colour must be this key's alone.
    dashed: bool,
}

fn key(label: impl Into<String>, color: RGBColor, mark: Mark) -> Key {
    Key {
        label: label.into(),
        color,
        mark,
        dashed: false,
    }
}

fn dashed(label: impl Into<String>, color: RGBColor, width: u32) -> Key {
    Key {
        dashed: true,
        ..key(label, color, Mark::Line(width))
    }
}

impl Key {
    fn style(&self) -> ShapeStyle {
        match self.mark {
            Mark::Line(w) => ShapeStyle::from(&self.color).stroke_width(w),
            Mark::Dot(_) | Mark::Band => ShapeStyle::from(&self.color).filled(),
            Mark::Cross(_) => ShapeStyle::from(&self.color).stroke_width(1),
            Mark::Ring => ShapeStyle::from(&self.color).stroke_width(2),
        }
    }

    /// Draws this key's mark at pixel `p` (a legend sample, or a marker of the series).
    fn draw_at(&self, area: &Area, p: Px, sample: bool) -> Draw {
        let style = self.style();
        match self.mark {
            Mark::Line(_) => {
                if sample {
                    area.draw(&PathElement::new(vec![(p.0, p.1), (p.0 + 30, p.1)], style))?;
                }
            }
            Mark::Dot(r) => area.draw(&Circle::new(
                (p.0 + if sample { 15 } else { 0 }, p.1),
                r,
                style,
            ))?,
            Mark::Cross(r) => area.draw(&Cross::new(
                (p.0 + if sample { 15 } else { 0 }, p.1),
                r as i32,
                style,
            ))?,
            Mark::Band => area.draw(&Rectangle::new(
                [(p.0, p.1 - 7), (p.0 + 30, p.1 + 7)],
                style,
            ))?,
            Mark::Ring => {
                let c = (p.0 + if sample { 15 } else { 0 }, p.1);
                area.draw(&Circle::new(c, 7, style))?;
                area.draw(&Circle::new(c, 2, style.filled()))?;
            }
        }
        Ok(())
    }
}

/// Columns and rows of a legend laid out below a chart.
fn legend_grid(keys: &[Key]) -> (usize, usize) {
    if keys.is_empty() {
        return (1, 0);
    }
    let widest = keys
        .iter()
        .map(|k| k.label.chars().count())
        .max()
        .unwrap_or(0);
    let col_px = 8.5 * widest as f64 + 56.0;
    let cols = ((SIZE.0 as f64 - 40.0) / col_px).floor().clamp(1.0, 4.0) as usize;
    let cols = cols.min(keys.len());
    (cols, keys.len().div_ceil(cols))
}

const LEGEND_ROW_PX: u32 = 24;

fn legend_height(keys: &[Key]) -> u32 {
    let (_, rows) = legend_grid(keys);
    if rows == 0 {
        0
    } else {
        12 + LEGEND_ROW_PX * rows as u32
    }
}

fn draw_legend(area: &Area, keys: &[Key]) -> Draw {
    let (cols, _) = legend_grid(keys);
    let col_px = (SIZE.0 as i32 - 80) / cols as i32;
    let font = (FONT, 16)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (i, k) in keys.iter().enumerate() {
        let (c, r) = ((i % cols) as i32, (i / cols) as i32);
        let p = (
            60 + c * col_px,
            6 + LEGEND_ROW_PX as i32 / 2 + r * LEGEND_ROW_PX as i32,
        );
        k.draw_at(area, p, true)?;
        area.draw(&Text::new(k.label.clone(), (p.0 + 40, p.1), font.clone()))?;
    }
    Ok(())
}

/// Draws a chart of SIZE with its legend below it, and gives every dashed key's colour a
/// dash pattern in the SVG.
fn render(name: &str, keys: &[Key], f: impl FnOnce(&Area) -> Draw) -> Result<Chart, PlotError> {
    let mut svg = String::new();
    let err = |e: Box<dyn std::error::Error>| PlotError {
        chart: name.to_string(),
        message: e.to_string(),
    };
    {
        let height = SIZE.1 + legend_height(keys);
        let root = SVGBackend::with_string(&mut svg, (SIZE.0, height)).into_drawing_area();
        let drawn = root
            .fill(&WHITE)
            .map_err(|e| e.to_string().into())
            .and_then(|_| {
                let (top, bottom) = root.split_vertically(SIZE.1);
                f(&top)?;
                draw_legend(&bottom, keys)
            })
            .and_then(|_| root.present().map_err(|e| e.to_string().into()));
        drawn.map_err(err)?;
    }
    for k in keys.iter().filter(|k| k.dashed) {
        let (r, g, b) = k.color.rgb();
        let attr = format!("stroke=\"#{r:02X}{g:02X}{b:02X}\"");
        debug_assert!(
            keys.iter().all(|o| o.dashed || o.color != k.color),
            "a dashed key's colour is its own"
        );
        svg = svg.replace(&attr, &format!("{attr} stroke-dasharray=\"{DASH}\""));
    }
    Ok(Chart {
        file_name: name.to_string(),
        svg,
    })
}

/// Builds the cartesian chart every chart uses (caption, margins, label areas).
fn cartesian<'a, 'b, X, Y>(
    area: &'a Area<'b>,
    caption: &str,
    x: X,
    y: Y,
) -> Draw<Cartesian<'a, 'b, X, Y>>
where
    X: plotters::coord::ranged1d::AsRangedCoord,
    Y: plotters::coord::ranged1d::AsRangedCoord,
{
    Ok(ChartBuilder::on(area)
        .caption(caption, (FONT, 22))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(90)
        .build_cartesian_2d(x, y)?)
}

/// Pixel size of the data area of a chart with this caption.
fn data_area_px(caption: &str) -> (u32, u32) {
    let mut scratch = String::new();
    let root = SVGBackend::with_string(&mut scratch, SIZE).into_drawing_area();
    cartesian(&root, caption, 0.0..1.0, 0.0..1.0)
        .map(|c| c.plotting_area().dim_in_pixel())
        .unwrap_or((SIZE.0 - 120, SIZE.1 - 120))
}

/// Draws a series of points (data coordinates) with `key`'s mark: lines decimated per pixel
/// column, markers per column.
fn draw_curve<X, Y>(
    root: &Area,
    chart: &ChartContext<SVGBackend, Cartesian2d<X, Y>>,
    points: &[(f64, f64)],
    k: &Key,
) -> Draw
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let px: Vec<Px> = points.iter().map(|p| chart.backend_coord(p)).collect();
    match k.mark {
        Mark::Line(_) => {
            let line = decimate_columns(&px);
            if line.len() > 1 {
                root.draw(&PathElement::new(line, k.style()))?;
            }
        }
        _ => {
            for p in decimate_markers(&px) {
                k.draw_at(root, p, false)?;
            }
        }
    }
    Ok(())
}

/// The part of a time series inside [t0, t1], cut exactly at the ends (linear between
/// points).
fn clip_time(points: &[(f64, f64)], (t0, t1): (f64, f64)) -> Vec<(f64, f64)> {
    let lerp = |a: (f64, f64), b: (f64, f64), t: f64| {
        let u = if b.0 > a.0 {
            (t - a.0) / (b.0 - a.0)
        } else {
            0.0
        };
        (t, a.1 + u * (b.1 - a.1))
    };
    let mut out = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        if p.0 < t0 {
            continue;
        }
        if p.0 > t1 {
            if i > 0 && points[i - 1].0 <= t1 && points[i - 1].0 >= t0 {
                out.push(lerp(points[i - 1], p, t1));
            } else if i > 0 && points[i - 1].0 < t0 {
                out.push(lerp(points[i - 1], p, t0));
                out.push(lerp(points[i - 1], p, t1));
            }
            break;
        }
        if out.is_empty() && i > 0 && p.0 > t0 {
            out.push(lerp(points[i - 1], p, t0));
        }
        out.push(p);
    }
    out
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

/// A chart of series against time (or any increasing x): each curve clipped to `x`,
/// decimated per pixel column, legend below.
fn series_chart(
    name: &str,
    caption: &str,
    (x_desc, y_desc): (&str, &str),
    x: (f64, f64),
    y: (f64, f64),
    curves: &[(Vec<(f64, f64)>, Key)],
) -> Result<Chart, PlotError> {
    let keys: Vec<Key> = curves.iter().map(|c| c.1.clone()).collect();
    render(name, &keys, |root| {
        let mut chart = cartesian(root, caption, x.0..x.1, y.0..y.1)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        for (points, k) in curves {
            draw_curve(root, &chart, &clip_time(points, x), k)?;
        }
        Ok(())
    })
}

/// A chart of one series against sample index: for tests and callers with plain data.
pub fn line_chart(name: &str, caption: &str, values: &[f64]) -> Result<Chart, PlotError> {
    let points: Vec<(f64, f64)> = values
        .iter()
        .enumerate()
        .map(|(i, &v)| (i as f64, v))
        .collect();
    let x = (0.0, (values.len().max(2) - 1) as f64);
    let y = range(values.iter().copied());
    series_chart(
        name,
        caption,
        ("sample", "value"),
        x,
        y,
        &[(points, key("series", C_SHAPED, Mark::Line(1)))],
    )
}

// ---------------------------------------------------------------------------------------
// The charts of a simulation.

/// Every chart of a simulation, over the whole program.
pub fn charts(sim: &Simulation, plan: &Plan) -> Result<Vec<Chart>, PlotError> {
    charts_in(sim, plan, Window::Whole).map_err(|e| match e {
        ChartsError::Plot(p) => p,
        ChartsError::Window(w) => PlotError {
            chart: "the charts".into(),
            message: w.to_string(),
        },
    })
}

/// Why the charts of a window could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum ChartsError {
    #[error(transparent)]
    Window(#[from] WindowError),
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// Every chart of a simulation within `window` (the spectra are always the whole
/// program's).
pub fn charts_in(sim: &Simulation, plan: &Plan, window: Window) -> Result<Vec<Chart>, ChartsError> {
    let lay = layout(sim, plan, window)?;
    let mut out = vec![
        path_chart(sim, &lay, None)?,
        corner_chart(sim, &lay)?,
        feed_chart(sim, &lay)?,
        delta_chart(sim, plan, &lay)?,
        corner_deviation_chart(sim, &lay)?,
    ];
    for k in 0..sim.axes.len() {
        out.push(spectrum_chart(sim, k)?);
    }
    for k in 0..sim.axes.len() {
        out.push(distortion_chart(sim, k, &lay)?);
    }
    Ok(out)
}

/// The XY ranges of a window with equal scales in a data area of `px`.
fn equal_aspect(x: (f64, f64), y: (f64, f64), px: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (px.0.max(1) as f64, px.1.max(1) as f64);
    let (dx, dy) = (x.1 - x.0, y.1 - y.0);
    let scale = (dx / w).max(dy / h);
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    (
        (cx - scale * w / 2.0, cx + scale * w / 2.0),
        (cy - scale * h / 2.0, cy + scale * h / 2.0),
    )
}

/// The rows of a series on the common grid whose time lies in `t`.
fn rows_in<'a>(sim: &Simulation, rows: &'a [[f64; 3]], t: (f64, f64)) -> &'a [[f64; 3]] {
    let i0 = ((t.0 / sim.period_s).ceil() as i64 - sim.n_lo).clamp(0, rows.len() as i64) as usize;
    let i1 = ((t.1 / sim.period_s).floor() as i64 - sim.n_lo + 1)
        .clamp(i0 as i64, rows.len() as i64) as usize;
    &rows[i0..i1]
}

/// The programmed polyline within the span: the programmed position at its ends and every
/// corner passed in between.
fn programmed_in(sim: &Simulation, lay: &Layout, span: &Span) -> Vec<[f64; 3]> {
    let pts = &sim.polyline.points;
    if span.label.is_none() {
        return pts.clone();
    }
    let (t0, t1) = span.programmed;
    let pass = &lay.clocks[UNSHAPED].passage_s;
    let inside = rows_in(sim, &sim.programmed, (t0, t1));
    let mut out = Vec::new();
    out.extend(inside.first().copied());
    for (j, &t) in pass.iter().enumerate() {
        if t > t0 && t < t1 && j < pts.len() {
            out.push(pts[j]);
        }
    }
    out.extend(inside.last().copied());
    out
}

/// The path in XY: programmed polyline, shaped and compensated commands, model output of
/// the compensated command; in the span, or the close-up `zoom` = (centre, half-size mm,
/// junction).
fn path_chart(
    sim: &Simulation,
    lay: &Layout,
    zoom: Option<([f64; 3], f64, usize)>,
) -> Result<Chart, PlotError> {
    let name = if zoom.is_some() {
        "corner.svg"
    } else {
        "path.svg"
    };
    // The close-up shows every passage of the corner's neighbourhood, whatever the span.
    let whole = Span::whole(sim);
    let span = if zoom.is_some() { &whole } else { &lay.span };
    let programmed = programmed_in(sim, lay, span);
    let delayed = |rows| rows_in(sim, rows, span.delayed);
    let mut series: Vec<(&[[f64; 3]], Key)> = vec![(
        &programmed,
        key("programmed path", PROGRAMMED, Mark::Line(1)),
    )];
    if zoom.is_some() {
        series.push((
            rows_in(sim, &sim.outputs[UNSHAPED], span.programmed),
            key("model output, unshaped command", C_UNSHAPED, Mark::Line(2)),
        ));
    }
    series.push((
        delayed(&sim.commands[SHAPED]),
        key("shaped command", C_SHAPED, Mark::Line(3)),
    ));
    series.push((
        delayed(&sim.commands[COMPENSATED]),
        key("shaped + compensated command", C_COMPENSATED, Mark::Line(2)),
    ));
    series.push((
        delayed(&sim.outputs[COMPENSATED]),
        dashed("model output, compensated command", C_MODEL, 2),
    ));
    let caption = match zoom {
        Some((c, _, j)) => {
            let line = sim
                .report
                .junctions
                .iter()
                .find(|r| r.junction == j)
                .map_or(0, |r| r.line);
            format!(
                "Corner close-up at junction {j}, line {line} ({:.3}, {:.3}) mm (equal scales)",
                c[0], c[1]
            )
        }
        None => match &span.label {
            Some(l) => format!("{}: tool path in XY, {l} (equal scales)", sim.report.file),
            None => format!("{}: tool path in XY (equal scales)", sim.report.file),
        },
    };
    let mut keys: Vec<Key> = series.iter().map(|s| s.1.clone()).collect();
    let corner_key = key("programmed corner", C_CORNER, Mark::Ring);
    if zoom.is_some() {
        keys.push(corner_key.clone());
    }
    let px = data_area_px(&caption);
    render(name, &keys, |root| {
        let (xr, yr) = match zoom {
            Some((c, h, _)) => ((c[0] - h, c[0] + h), (c[1] - h, c[1] + h)),
            None => {
                let all = || series.iter().flat_map(|s| s.0.iter());
                (range(all().map(|p| p[0])), range(all().map(|p| p[1])))
            }
        };
        let (xr, yr) = equal_aspect(xr, yr, px);
        let mut chart = cartesian(root, &caption, xr.0..xr.1, yr.0..yr.1)?;
        chart
            .configure_mesh()
            .x_desc("X (mm)")
            .y_desc("Y (mm)")
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        // Cut every line at the window's edge (plotters does not clip lines whose ends
        // lie outside the chart: it would bend them), then thin in pixels.
        let lines: Vec<Vec<Vec<Px>>> = series
            .iter()
            .map(|(rows, _)| {
                clip_polyline(rows, xr, yr)
                    .iter()
                    .map(|part| part.iter().map(|p| chart.backend_coord(p)).collect())
                    .collect()
            })
            .collect();
        for (parts, (_, k)) in thin_paths(lines).iter().zip(&series) {
            for part in parts.iter().filter(|p| p.len() > 1) {
                root.draw(&PathElement::new(part.clone(), k.style()))?;
            }
        }
        if let Some((c, _, _)) = zoom {
            corner_key.draw_at(root, chart.backend_coord(&(c[0], c[1])), false)?;
        }
        Ok(())
    })
}

/// The pieces of a polyline inside the rectangle xr × yr.
fn clip_polyline(rows: &[[f64; 3]], xr: (f64, f64), yr: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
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

/// The close-up at the corner the shaped command cuts most, among the junctions shown.
fn corner_chart(sim: &Simulation, lay: &Layout) -> Result<Chart, PlotError> {
    let (j0, j1) = lay.span.junctions;
    let worst = sim
        .report
        .junctions
        .iter()
        .filter(|c| c.junction >= j0 && c.junction <= j1)
        .max_by(|a, b| {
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
        None => (
            sim.polyline.points[j0.min(sim.polyline.points.len() - 1)],
            1.0,
            j0,
        ),
    };
    path_chart(sim, lay, Some((centre, half, j)))
}

/// Path speed of sampled rows over each sample interval, at the interval's middle.
fn chord_speed(sim: &Simulation, rows: &[[f64; 3]]) -> Vec<(f64, f64)> {
    let t_s = sim.period_s;
    rows.windows(2)
        .enumerate()
        .map(|(i, w)| {
            let d = (0..3).map(|a| (w[1][a] - w[0][a]).powi(2)).sum::<f64>();
            (sim.time(i) + 0.5 * t_s, d.sqrt() / t_s)
        })
        .collect()
}

/// The plan's feed against time (exact, from the profile), and the path speed of the
/// commands and the model output over each sample interval.
fn feed_chart(sim: &Simulation, lay: &Layout) -> Result<Chart, PlotError> {
    let x = lay.span.axis;
    let curves = [
        (
            lay.clocks[UNSHAPED].feed.clone(),
            key(
                "programmed feed (the plan's profile)",
                PROGRAMMED,
                Mark::Line(2),
            ),
        ),
        (
            chord_speed(sim, &sim.commands[SHAPED]),
            key("shaped command", C_SHAPED, Mark::Line(3)),
        ),
        (
            chord_speed(sim, &sim.commands[COMPENSATED]),
            key("shaped + compensated command", C_COMPENSATED, Mark::Line(1)),
        ),
        (
            chord_speed(sim, &sim.outputs[COMPENSATED]),
            dashed("model output, compensated command", C_MODEL, 1),
        ),
    ];
    let vmax = curves
        .iter()
        .flat_map(|c| clip_time(&c.0, x))
        .map(|p| p.1)
        .fold(1.0, f64::max);
    let caption = match &lay.span.label {
        Some(l) => format!("Feed rate (path speed) against time, {l}"),
        None => "Feed rate (path speed) against time".to_string(),
    };
    series_chart(
        "feed.svg",
        &caption,
        ("t (s)", "path speed (mm/s)"),
        x,
        (0.0, vmax * 1.08),
        &curves,
    )
}

/// A chart of one value per junction (markers), x from junction j0 to j1.
fn junction_chart(
    name: &str,
    caption: &str,
    y_desc: &str,
    (j0, j1): (usize, usize),
    y_max: f64,
    series: &[(Vec<(f64, f64)>, Key)],
    level: Option<(f64, Key)>,
) -> Result<Chart, PlotError> {
    let mut keys: Vec<Key> = level.iter().map(|l| l.1.clone()).collect();
    keys.extend(series.iter().map(|s| s.1.clone()));
    let x = (j0 as f64 - 0.5, j1 as f64 + 0.5);
    render(name, &keys, |root| {
        let mut chart = cartesian(root, caption, x.0..x.1, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("junction")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_desc(y_desc)
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        if let Some((v, k)) = &level {
            draw_curve(root, &chart, &[(x.0, *v), (x.1, *v)], k)?;
        }
        for (points, k) in series {
            let inside: Vec<(f64, f64)> = points
                .iter()
                .copied()
                .filter(|p| p.0 >= x.0 && p.0 <= x.1)
                .collect();
            draw_curve(root, &chart, &inside, k)?;
        }
        Ok(())
    })
}

fn marker_size(sim: &Simulation, lay: &Layout) -> u32 {
    let (j0, j1) = lay.span.junctions;
    if j1.min(sim.report.junctions.len() + 1).saturating_sub(j0) > 60 {
        2
    } else {
        5
    }
}

/// δ̂ per junction against the tolerance.
fn delta_chart(sim: &Simulation, plan: &Plan, lay: &Layout) -> Result<Chart, PlotError> {
    let js = &sim.report.junctions;
    let points: Vec<(f64, f64)> = js
        .iter()
        .map(|j| (j.junction as f64, j.delta_mm2))
        .collect();
    let tol = plan.tolerance_mm2;
    let (j0, j1) = lay.span.junctions;
    let shown = points
        .iter()
        .filter(|p| p.0 >= j0 as f64 && p.0 <= j1 as f64);
    let ymax = shown.map(|p| p.1).fold(tol, f64::max) * 1.15;
    let size = marker_size(sim, lay);
    junction_chart(
        "delta.svg",
        "Corner deviation index δ̂ (Eq. 17) per junction against the tolerance",
        "δ̂ (mm²)",
        lay.span.junctions,
        ymax,
        &[(
            points,
            key("δ̂ at the planned junction speed", C_SHAPED, Mark::Dot(size)),
        )],
        Some((
            tol,
            key(format!("tolerance {tol} mm²"), C_MODEL, Mark::Line(2)),
        )),
    )
}

/// Measured corner deviation per junction beside √δ̂.
fn corner_deviation_chart(sim: &Simulation, lay: &Layout) -> Result<Chart, PlotError> {
    let js = &sim.report.junctions;
    let size = marker_size(sim, lay);
    let col = |f: &dyn Fn(&crate::simulate::CornerReport) -> f64| -> Vec<(f64, f64)> {
        js.iter().map(|j| (j.junction as f64, f(j))).collect()
    };
    let series = [
        (
            col(&|j| j.sqrt_delta_mm),
            key("√δ̂ (Eq. 17 estimate)", PROGRAMMED, Mark::Cross(size + 2)),
        ),
        (
            col(&|j| j.measured_command.shaped_mm),
            key("measured, shaped command", C_SHAPED, Mark::Dot(size + 1)),
        ),
        (
            col(&|j| j.measured_command.compensated_mm),
            key(
                "measured, compensated command",
                C_COMPENSATED,
                Mark::Dot(size),
            ),
        ),
        (
            col(&|j| j.measured_model.compensated_mm),
            key(
                "measured, model output (compensated)",
                C_MODEL,
                Mark::Dot(size.saturating_sub(1).max(2)),
            ),
        ),
    ];
    let (j0, j1) = lay.span.junctions;
    let ymax = series
        .iter()
        .flat_map(|s| s.0.iter())
        .filter(|p| p.0 >= j0 as f64 && p.0 <= j1 as f64)
        .map(|p| p.1)
        .fold(1e-3, f64::max)
        * 1.15;
    junction_chart(
        "corner_deviation.svg",
        "Corner deviation per junction: measured against the estimate",
        "deviation (mm)",
        lay.span.junctions,
        ymax,
        &series,
        None,
    )
}

/// The acceleration spectra of the three variants on one axis, log scale.
fn spectrum_chart(sim: &Simulation, k: usize) -> Result<Chart, PlotError> {
    let ax = &sim.axes[k];
    let name = format!("spectrum_{}.svg", AXIS_NAMES[ax.axis].to_lowercase());
    let f_hi = (3.0 * ax.f0_hz).min(0.5 / sim.period_s);
    let top = ax
        .spectra
        .iter()
        .flat_map(|s| s.magnitude.iter().copied())
        .fold(0.0, f64::max)
        .max(1e-12);
    let floor = top * 1e-6;
    let band = key(
        "resonance band 0.95–1.05·f0",
        RGBColor(220, 220, 220),
        Mark::Band,
    );
    let curves: Vec<(Vec<(f64, f64)>, Key)> = (0..3)
        .map(|v| {
            let s = &ax.spectra[v];
            let points = s
                .freq_hz
                .iter()
                .zip(&s.magnitude)
                .filter(|(f, _)| **f <= f_hi)
                .map(|(f, m)| (*f, m.max(floor)))
                .collect();
            // The shaped and compensated spectra nearly coincide: the shaped one is drawn
            // wider underneath, the compensated one dashed on top, so both show.
            let db = sim.report.axes[k].variants[v].resonance_reduction_db;
            let label = if v == UNSHAPED {
                format!("{} command", VARIANT_NAMES[v])
            } else {
                format!("{} command ({db:+.1} dB at f0)", VARIANT_NAMES[v])
            };
            let k = match v {
                COMPENSATED => dashed(label, VARIANT_COLORS[v], 2),
                SHAPED => key(label, VARIANT_COLORS[v], Mark::Line(4)),
                _ => key(label, VARIANT_COLORS[v], Mark::Line(1)),
            };
            (points, k)
        })
        .collect();
    let mut keys = vec![band.clone()];
    keys.extend(curves.iter().map(|c| c.1.clone()));
    let caption = format!(
        "{} axis (f0 = {:.2} Hz, ζ = {:.4}): model acceleration spectrum (Hann window)",
        AXIS_NAMES[ax.axis], ax.f0_hz, ax.zeta
    );
    render(&name, &keys, |root| {
        let mut chart = cartesian(root, &caption, 0.0..f_hi, (floor..top * 3.0).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("amplitude (mm/s², log scale)")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(0.95 * ax.f0_hz, floor), (1.05 * ax.f0_hz, top * 3.0)],
            band.style(),
        )))?;
        for (points, k) in &curves {
            draw_curve(root, &chart, points, k)?;
        }
        Ok(())
    })
}

/// The distortion p(t − τ) − p_out(t) on one axis, with and without compensation.
fn distortion_chart(sim: &Simulation, k: usize, lay: &Layout) -> Result<Chart, PlotError> {
    let ax = &sim.axes[k];
    let name = format!("distortion_{}.svg", AXIS_NAMES[ax.axis].to_lowercase());
    let x = lay.span.axis;
    let curves: Vec<(Vec<(f64, f64)>, Key)> = (0..2)
        .map(|c| {
            let d = &ax.distortion[c];
            let r = &sim.report.axes[k].distortion[c];
            let label = format!(
                "{} command (RMS {:.2} µm, max {:.2} µm over the whole program)",
                ["shaped", "shaped + compensated"][c],
                r.rms_mm * 1e3,
                r.max_mm * 1e3
            );
            (
                d.iter()
                    .enumerate()
                    .map(|(i, v)| (sim.time(i), v * 1e3))
                    .collect(),
                key(label, [C_SHAPED, C_COMPENSATED][c], Mark::Line([1, 2][c])),
            )
        })
        .collect();
    let y = range(curves.iter().flat_map(|c| clip_time(&c.0, x)).map(|p| p.1));
    let mut caption = format!(
        "{} axis: distortion p(t − τ) − p_out(t), τ = {:.2} ms",
        AXIS_NAMES[ax.axis],
        sim.tau_s * 1e3
    );
    if let Some(l) = &lay.span.label {
        caption.push_str(&format!(", {l}"));
    }
    series_chart(&name, &caption, ("t (s)", "distortion (µm)"), x, y, &curves)
}

// ---------------------------------------------------------------------------------------
// The shaper family.

/// Residual vibration V(f, ζ) of every shaper against frequency for one axis
/// (`cornerplan shapers --plot DIR`), in per cent on a log scale, with the 5 % level.
/// A `-sampled` shaper takes its continuous twin's hue, darker and dashed on top of it
/// (the two coincide over most of the band).
pub fn shaper_chart(
    axis: &str,
    dynamics: crate::machine::AxisDynamics,
    shapers: &[(String, crate::shape::Shaper)],
) -> Result<Chart, PlotError> {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(188, 189, 34),
    ];
    let name = format!("shapers_{}.svg", axis.to_lowercase());
    let (lo, hi) = (0.3 * dynamics.f0_hz, 2.0 * dynamics.f0_hz);
    let (floor, top) = (1e-3, 150.0);
    let families: Vec<&str> = {
        let mut f: Vec<&str> = Vec::new();
        for (label, _) in shapers {
            let base = label.strip_suffix("-sampled").unwrap_or(label);
            if !f.contains(&base) {
                f.push(base);
            }
        }
        f
    };
    let curves: Vec<(Vec<(f64, f64)>, Key)> = shapers
        .iter()
        .map(|(label, s)| {
            let sampled = label.ends_with("-sampled");
            let base = label.strip_suffix("-sampled").unwrap_or(label);
            let i = families.iter().position(|f| *f == base).unwrap_or(0);
            let c = PALETTE[i % PALETTE.len()];
            // A family beyond the palette goes darker each round, so colours stay unique.
            let round = (i / PALETTE.len()) as u8;
            let shade = |v: u8, k: u8| v.saturating_sub(k.saturating_mul(40));
            let c = RGBColor(shade(c.0, round), shade(c.1, round), shade(c.2, round));
            let k = if sampled {
                let dark = RGBColor(c.0 / 2, c.1 / 2, c.2 / 2 + 1);
                dashed(label.clone(), dark, 2)
            } else {
                key(label.clone(), c, Mark::Line(4))
            };
            let points = (0..=1400)
                .map(|n| lo + (hi - lo) * n as f64 / 1400.0)
                .map(|f| {
                    (
                        f,
                        (100.0 * s.residual_vibration(f, dynamics.zeta)).clamp(floor, top),
                    )
                })
                .collect();
            (points, k)
        })
        .collect();
    let five = key("5 %", RGBColor(128, 128, 128), Mark::Line(1));
    let mut keys = vec![five.clone()];
    keys.extend(curves.iter().map(|c| c.1.clone()));
    let caption = format!(
        "{axis} axis (f0 = {:.2} Hz, ζ = {:.4}): residual vibration of each shaper",
        dynamics.f0_hz, dynamics.zeta
    );
    render(&name, &keys, |root| {
        let mut chart = cartesian(root, &caption, lo..hi, (floor..top).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc("residual vibration V (% of unshaped, log scale)")
            .y_label_formatter(&|v| format!("{v}"))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .draw()?;
        draw_curve(root, &chart, &[(lo, 5.0), (hi, 5.0)], &five)?;
        // Continuous shapers first (wide), their sampled twins on top (dashed).
        for sampled in [false, true] {
            for (points, k) in curves.iter().filter(|c| c.1.dashed == sampled) {
                draw_curve(root, &chart, points, k)?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::machine::Machine;

    /// The points of every `<polyline>` of an SVG, per polyline, with its attributes.
    fn polylines(svg: &str) -> Vec<(String, Vec<Px>)> {
        svg.split("<polyline")
            .skip(1)
            .map(|s| {
                let tag = &s[..s.find("/>").unwrap()];
                let pts = tag.split("points=\"").nth(1).unwrap();
                let pts = &pts[..pts.find('"').unwrap()];
                let pts = pts
                    .split_whitespace()
                    .map(|p| {
                        let (x, y) = p.split_once(',').unwrap();
                        (x.parse().unwrap(), y.parse().unwrap())
                    })
                    .collect();
                (tag.to_string(), pts)
            })
            .collect()
    }

    fn simulate_text(text: &str) -> (Simulation, Plan) {
        let m = Machine::paper();
        let out =
            crate::pipeline::run(text.as_bytes(), "t.nc", &m, &Default::default()).expect("plans");
        let sim = crate::simulate::simulate(&out.plan, &m, &out.shaping, "t.nc");
        (sim, out.plan)
    }

    fn star() -> (Simulation, Plan) {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/paths/star.nc");
        simulate_text(&std::fs::read_to_string(path).unwrap())
    }

    /// A million samples of a noisy sine with one spike up and one down: the chart is far
    /// below 2 MB, the line keeps at most two points per pixel column (plus the ends), and
    /// its highest and lowest pixels are those plotters gives the series' extremes.
    #[test]
    fn a_million_samples_draw_in_a_small_svg_with_their_extremes() {
        let n = 1_000_000;
        let mut v: Vec<f64> = (0..n)
            .map(|i| (i as f64 * 1e-4).sin() + 0.01 * ((i * 7919 % 1000) as f64 / 1000.0))
            .collect();
        v[123_457] = 3.0;
        v[876_543] = -2.5;
        let chart = line_chart("t.svg", "test", &v).unwrap();
        assert!(chart.svg.len() < 2_000_000, "{} bytes", chart.svg.len());
        let lines = polylines(&chart.svg);
        let (_, data) = lines
            .iter()
            .filter(|l| l.0.contains("#1E5AC8"))
            .max_by_key(|l| l.1.len())
            .unwrap();
        let (w, _) = data_area_px("test");
        assert!(data.len() <= 2 * w as usize + 4, "{} points", data.len());
        // The extremes' pixels, through plotters' own mapping on an identical chart.
        let (lo, hi) = (-2.5, 3.0);
        let ext = line_chart("e.svg", "test", &{
            let mut e = vec![v[0]; n];
            e[123_457] = hi;
            e[876_543] = lo;
            e[n - 1] = v[n - 1];
            e
        })
        .unwrap();
        let ext_lines = polylines(&ext.svg);
        let ext_data = &ext_lines
            .iter()
            .find(|l| l.0.contains("#1E5AC8") && l.1.len() > 2)
            .unwrap()
            .1;
        let ys = |p: &[Px]| {
            (
                p.iter().map(|p| p.1).min().unwrap(),
                p.iter().map(|p| p.1).max().unwrap(),
            )
        };
        assert_eq!(ys(data), ys(ext_data));
        // And x runs in order from the first to the last column.
        assert!(data.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    /// Per column: the minimum and maximum in their order; the first and last point kept.
    #[test]
    fn columns_keep_min_and_max_in_order() {
        let pts = [
            (0, 5),
            (0, 9),
            (0, 1),
            (0, 4),
            (1, 3),
            (1, 3),
            (2, 8),
            (2, 2),
            (2, 6),
        ];
        assert_eq!(
            decimate_columns(&pts),
            vec![(0, 5), (0, 9), (0, 1), (1, 3), (2, 8), (2, 2), (2, 6)]
        );
    }

    /// Distance from a point to a polyline, px.
    fn distance(p: Px, line: &[Px]) -> f64 {
        let p = (p.0 as f64, p.1 as f64);
        line.windows(2)
            .map(|w| {
                let (a, b) = (
                    (w[0].0 as f64, w[0].1 as f64),
                    (w[1].0 as f64, w[1].1 as f64),
                );
                let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                let l2 = dx * dx + dy * dy;
                let u = if l2 > 0.0 {
                    (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (p.0 - a.0 - u * dx).hypot(p.1 - a.1 - u * dy)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// A random walk and a path with a spike and a reversal: every input point lies within
    /// the tolerance of the simplified line, and smooth runs lose most of their points.
    #[test]
    fn simplified_paths_stay_within_half_a_pixel() {
        let mut rng = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng % 1000) as f64 / 1000.0
        };
        let (mut x, mut y, mut h) = (400.0f64, 300.0f64, 0.0f64);
        let mut walk = Vec::new();
        for _ in 0..20_000 {
            h += (next() - 0.5) * 0.3;
            x += 0.4 * h.cos();
            y += 0.4 * h.sin();
            walk.push((x.round() as i32, y.round() as i32));
        }
        let spike = vec![
            (0, 0),
            (10, 0),
            (20, 0),
            (30, 0),
            (20, 0),
            (25, 0),
            (40, 0),
            (40, 9),
            (40, 0),
            (60, 0),
        ];
        for pts in [walk, spike] {
            let s = simplify(&pts, 0.5);
            assert_eq!((s[0], s[s.len() - 1]), (pts[0], pts[pts.len() - 1]));
            for &p in &pts {
                assert!(
                    distance(p, &s) <= 0.5 + 1e-9,
                    "{p:?} is {} px off",
                    distance(p, &s)
                );
            }
            assert!(s.len() < pts.len());
        }
    }

    /// A scribble that crosses the chart 20 000 times (far beyond the budget once
    /// simplified) is thinned to the budget, and still covers the same area.
    #[test]
    fn path_charts_stay_within_the_point_budget() {
        let mut parts = Vec::new();
        let mut p = Vec::new();
        for k in 0..20_000i32 {
            let y = (k * 37) % 500;
            p.push((0, y));
            p.push((k % 7 * 100 + 100, (y + 250) % 500));
        }
        parts.push(p.clone());
        let lines = vec![parts.clone(), parts];
        let thin = thin_paths(lines);
        assert!(cost(&thin) <= PATH_POINT_BUDGET, "{}", cost(&thin));
        let xs: Vec<i32> = thin.iter().flatten().flatten().map(|p| p.0).collect();
        assert!(*xs.iter().max().unwrap() >= 690 && *xs.iter().min().unwrap() <= 1);
    }

    /// The `<text>` elements holding the given label.
    fn text_y(svg: &str, label: &str) -> Vec<i32> {
        svg.split("<text")
            .skip(1)
            .filter(|t| t.contains(&format!(">{label}<")) || t.contains(&format!(">\n{label}\n<")))
            .map(|t| {
                let y = t.split("y=\"").nth(1).unwrap();
                y[..y.find('"').unwrap()].parse().unwrap()
            })
            .collect()
    }

    /// Every legend label of every chart of the star sits below the data area (y beyond
    /// SIZE.1), and every data line and marker inside it: no legend box over a curve.
    #[test]
    fn legends_sit_outside_the_data() {
        let (sim, plan) = star();
        for chart in charts(&sim, &plan).unwrap() {
            for label in [
                "shaped command",
                "programmed path",
                "δ̂ at the planned junction speed",
            ] {
                for y in text_y(&chart.svg, label) {
                    assert!(y > SIZE.1 as i32, "{}: {label} at y = {y}", chart.file_name);
                }
            }
            for (_, pts) in polylines(&chart.svg) {
                let below = pts.iter().filter(|p| p.1 > SIZE.1 as i32).count();
                // Legend samples are two-point lines; data lines stay above.
                assert!(
                    below == 0 || pts.len() == 2,
                    "{}: {below} points below the chart",
                    chart.file_name
                );
            }
        }
    }

    /// The programmed feed is the plan's profile: at every junction's passage it equals
    /// the planned junction speed V_j exactly (a difference quotient of samples across the
    /// corner would read the shorter chord), and on one straight move it is the trapezoid
    /// of the closed form (accelerate at A to F, cruise, brake).
    #[test]
    fn programmed_feed_is_the_plans_profile() {
        let (sim, plan) = star();
        let tl = timeline(&sim, &plan, UNSHAPED);
        for (j, &t) in tl.passage_s.iter().enumerate() {
            let at: Vec<f64> = tl
                .feed
                .iter()
                .filter(|p| (p.0 - t).abs() < 1e-12)
                .map(|p| p.1)
                .collect();
            assert!(!at.is_empty(), "junction {j}");
            for v in at {
                assert!(
                    (v - plan.speeds[j]).abs() < 1e-9,
                    "junction {j}: {v} against {}",
                    plan.speeds[j]
                );
            }
        }
        // One move of 100 mm at F6000 (100 mm/s) from rest to rest.
        let (sim, plan) = simulate_text("G21 G90 G94\nG1 X100 F6000\nM2\n");
        let a = plan.path.blocks[0].phases(0.0, 0.0).accel;
        let tl = timeline(&sim, &plan, UNSHAPED);
        let corners: Vec<(f64, f64)> = tl.feed[1..tl.feed.len() - 1].to_vec();
        let expect = [
            (0.0, 0.0),
            (100.0 / a, 100.0),
            (1.0, 100.0),
            (1.0 + 100.0 / a, 0.0),
        ];
        for (p, e) in corners.iter().zip(expect) {
            assert!(
                (p.0 - e.0).abs() < 1e-9 && (p.1 - e.1).abs() < 1e-9,
                "{p:?} against {e:?}"
            );
        }
    }

    /// Coinciding curves are told apart by dash and width: each `-sampled` shaper is
    /// dashed and narrower than its continuous twin, which is solid.
    #[test]
    fn sampled_shapers_are_dashed_over_their_twins() {
        let m = Machine::paper();
        let d = m.axes.x.unwrap();
        let list: Vec<(String, crate::shape::Shaper)> =
            crate::shapers::figures(d, m.sample_period_s, m.ei_vibration_tolerance, None)
                .into_iter()
                .map(|f| {
                    (
                        f.shaper.clone(),
                        crate::shape::Shaper {
                            amplitudes: f.amplitudes,
                            times_s: f.times_s,
                        },
                    )
                })
                .collect();
        assert!(list.iter().any(|l| l.0 == "zv-sampled"));
        let chart = shaper_chart("X", d, &list).unwrap();
        let lines = polylines(&chart.svg);
        let data = |dashed: bool| -> Vec<&String> {
            lines
                .iter()
                .filter(|l| l.1.len() > 2 && l.0.contains("stroke-dasharray") == dashed)
                .map(|l| &l.0)
                .collect()
        };
        assert_eq!(data(true).len(), 3, "zv-, zvd-, zvdd-sampled dashed");
        for tag in data(true) {
            assert!(tag.contains("stroke-width=\"2\""));
        }
        assert!(
            data(false)
                .iter()
                .filter(|t| t.contains("stroke-width=\"4\""))
                .count()
                == list.len() - 3
        );
    }
}
