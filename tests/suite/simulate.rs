//! `cornerplan simulate` and `cornerplan identify`: the analysis (cornerplan::simulate),
//! its charts (cornerplan::plot) and the two commands.

use super::cli::cornerplan;
use super::common::{plan_text, read, shipped_path, Rng};
use cornerplan::geom::TIE_MM;
use cornerplan::machine::Machine;
use cornerplan::parse::ParseOptions;
use cornerplan::plot;
use cornerplan::profile::{runs, Cursor};
use cornerplan::sim::AxisModel;
use cornerplan::simulate::{
    point_segment_distance, simulate, simulate_plan, simulate_stream, simulate_stream_with, Limits,
    NearSearch, Polyline, SimReport, Simulation, COMPENSATED, SHAPED, UNSHAPED,
};

fn simulate_path(name: &str, machine: &Machine) -> (Simulation, cornerplan::pipeline::Output) {
    let out = plan_text(&read(&shipped_path(name)), machine);
    let sim = simulate(&out.plan, machine, &out.shaping, name);
    (sim, out)
}

/// Issue 4's bar on star, π and μ at the paper's settings (the embedded machine): against
/// the unshaped command of the same junction speeds, the resonance peak
/// ([0.95, 1.05]·f0) falls by more than 30 dB on both axes for the shaped and the
/// compensated command (DESIGN.md: "far below"; measured 34.6–39.9 dB), the wide band
/// ([0.8, 1.2]·f0) by more than 25 dB (measured 27.2–30.8 dB), and compensation moves the
/// peak by less than 1 dB. The residual vibration is at the sampling floor: more than
/// 40 dB below the unshaped command's (DESIGN.md's floor is about −46 dB at worst for one
/// event; measured −42.2 dB at worst, π's Y), for the shaped command at the common settle
/// instant and for the compensated one once at rest. Compensation lowers the distortion's
/// RMS and max on every axis. Every chart renders.
#[test]
fn simulate_meets_the_issue_bar_on_star_pi_and_mu() {
    let m = Machine::paper();
    for name in ["star.nc", "pi.nc", "mu.nc"] {
        let (sim, out) = simulate_path(name, &m);
        let r = &sim.report;
        assert_eq!(r.axes.len(), 2, "{name}: X and Y are modelled, Z is not");
        for ax in &r.axes {
            let what = format!("{name} axis {}", ax.axis);
            let (shaped, comp) = (&ax.variants[SHAPED], &ax.variants[COMPENSATED]);
            for v in [shaped, comp] {
                assert!(
                    v.resonance_reduction_db < -30.0,
                    "{what} {}: resonance peak {:.1} dB",
                    v.variant,
                    v.resonance_reduction_db
                );
                assert!(
                    v.band_reduction_db < -25.0,
                    "{what} {}: band peak {:.1} dB",
                    v.variant,
                    v.band_reduction_db
                );
            }
            let gap = comp.resonance_reduction_db - shaped.resonance_reduction_db;
            assert!(
                gap.abs() < 1.0,
                "{what}: compensation moves the peak {gap:.2} dB"
            );
            assert!(
                shaped.residual_at_settle_db < -40.0,
                "{what}: shaped residual {:.1} dB",
                shaped.residual_at_settle_db
            );
            assert!(
                comp.residual_at_rest_db < -40.0,
                "{what}: compensated residual at rest {:.1} dB",
                comp.residual_at_rest_db
            );
            let (ds, dc) = (&ax.distortion[0], &ax.distortion[1]);
            assert_eq!((ds.variant, dc.variant), ("shaped", "compensated"));
            assert!(
                dc.rms_mm < ds.rms_mm,
                "{what}: distortion RMS {} vs {}",
                dc.rms_mm,
                ds.rms_mm
            );
            assert!(
                dc.max_mm < ds.max_mm,
                "{what}: distortion max {} vs {}",
                dc.max_mm,
                ds.max_mm
            );
        }
        // The unshaped command is the programmed path: it never leaves the polyline.
        assert!(r.variants[UNSHAPED].contour_command.max_mm < 1e-9, "{name}");
        // Every variant runs the same programmed motion.
        for v in &r.variants {
            assert!(
                (v.cycle_time_programmed_s - r.variants[0].cycle_time_programmed_s).abs() < 1e-12
            );
        }
        let charts = plot::charts(&sim, &out.plan).expect("charts render");
        let names: Vec<&str> = charts.iter().map(|c| c.file_name.as_str()).collect();
        assert_eq!(
            names,
            [
                "path.svg",
                "corner.svg",
                "feed.svg",
                "delta.svg",
                "corner_deviation.svg",
                "spectrum_x.svg",
                "spectrum_y.svg",
                "distortion_x.svg",
                "distortion_y.svg"
            ]
        );
        for c in &charts {
            assert!(c.svg.starts_with("<svg"), "{name} {}", c.file_name);
            assert!(c.svg.contains("<text"), "{name} {}: labels", c.file_name);
            assert!(c.svg.contains("<polyline") || c.svg.contains("<circle"));
        }
    }
}

/// Whether a streamed figure equals the in-memory one: the streamed rows agree with the
/// whole-program rows to 1e-9 mm (tests/suite/stream.rs), so lengths within 1e-8 mm plus
/// a relative 1e-6, and dB within 0.05 dB where the reference is above the residual's
/// sampling floor (it is a ratio of two figures each within those bounds).
fn close(what: &str, a: f64, b: f64) {
    assert!(
        (a - b).abs() <= 1e-8 + 1e-6 * a.abs().max(b.abs()),
        "{what}: in memory {a:e}, streamed {b:e}"
    );
}

/// Largest difference of a resonance or band reduction between Welch's spectrum and the
/// whole-grid one allowed by [`welch_moves_the_reductions_by_little`], dB.
const WELCH_DB: f64 = 2.5;

/// Every figure of the report, streamed against held in memory. `exact`: the streamed
/// spectrum and percentiles are the exact ones (else Welch's spectrum, whose reductions
/// may move by [`WELCH_DB`], and the histogram's percentile, within 1.2e-4 relative).
fn same_report(name: &str, held: &SimReport, streamed: &SimReport, exact: bool) {
    assert_eq!(held.grid_samples, streamed.grid_samples, "{name}");
    if exact {
        assert_eq!(held.spectrum_bins, streamed.spectrum_bins, "{name}");
    }
    close("grid", held.grid_first_s, streamed.grid_first_s);
    close(
        "settle instant",
        held.residual_at_settle_s,
        streamed.residual_at_settle_s,
    );
    let p99 = |what: &str, a: f64, b: f64| {
        if exact {
            close(what, a, b)
        } else {
            assert!((a - b).abs() <= 1e-8 + 1.3e-4 * a, "{what}: {a:e} vs {b:e}");
        }
    };
    for (h, s) in held.variants.iter().zip(&streamed.variants) {
        let what = format!("{name} {}", h.variant);
        close(
            &format!("{what} max"),
            h.contour_command.max_mm,
            s.contour_command.max_mm,
        );
        p99(
            &format!("{what} p99"),
            h.contour_command.p99_mm,
            s.contour_command.p99_mm,
        );
        close(
            &format!("{what} model max"),
            h.contour_model.max_mm,
            s.contour_model.max_mm,
        );
        p99(
            &format!("{what} model p99"),
            h.contour_model.p99_mm,
            s.contour_model.p99_mm,
        );
        close(
            &format!("{what} motion"),
            h.cycle_time_programmed_s,
            s.cycle_time_programmed_s,
        );
        close(
            &format!("{what} written"),
            h.cycle_time_written_s,
            s.cycle_time_written_s,
        );
        close(
            &format!("{what} speed"),
            h.max_path_speed_mm_s,
            s.max_path_speed_mm_s,
        );
    }
    for (h, s) in held.axes.iter().zip(&streamed.axes) {
        for (hv, sv) in h.variants.iter().zip(&s.variants) {
            let what = format!("{name} {} {}", h.axis, hv.variant);
            let bound = if exact { 0.05 } else { WELCH_DB };
            if exact {
                close(
                    &format!("{what} peak"),
                    hv.resonance_peak_mm_s2,
                    sv.resonance_peak_mm_s2,
                );
                close(
                    &format!("{what} band"),
                    hv.band_peak_mm_s2,
                    sv.band_peak_mm_s2,
                );
            } else if hv.variant != "unshaped" {
                eprintln!(
                    "{what}: resonance {:.2} dB whole grid, {:.2} dB Welch; band {:.2} / {:.2} dB",
                    hv.resonance_reduction_db,
                    sv.resonance_reduction_db,
                    hv.band_reduction_db,
                    sv.band_reduction_db
                );
            }
            let (dr, db) = (
                hv.resonance_reduction_db - sv.resonance_reduction_db,
                hv.band_reduction_db - sv.band_reduction_db,
            );
            assert!(
                dr.abs() < bound && db.abs() < bound,
                "{what}: {dr:.3} dB, {db:.3} dB"
            );
            close(
                &format!("{what} settle"),
                hv.residual_at_settle_mm,
                sv.residual_at_settle_mm,
            );
            close(
                &format!("{what} rest"),
                hv.residual_at_rest_mm,
                sv.residual_at_rest_mm,
            );
            close(&format!("{what} at rest"), hv.at_rest_s, sv.at_rest_s);
        }
        for (hd, sd) in h.distortion.iter().zip(&s.distortion) {
            let what = format!("{name} {} distortion {}", h.axis, hd.variant);
            close(&format!("{what} rms"), hd.rms_mm, sd.rms_mm);
            close(&format!("{what} max"), hd.max_mm, sd.max_mm);
        }
    }
    assert_eq!(held.junctions.len(), streamed.junctions.len(), "{name}");
    for (h, s) in held.junctions.iter().zip(&streamed.junctions) {
        let what = format!("{name} junction {}", h.junction);
        assert_eq!((h.junction, h.line), (s.junction, s.line), "{what}");
        close(&format!("{what} speed"), h.speed_mm_s, s.speed_mm_s);
        close(&format!("{what} delta"), h.delta_mm2, s.delta_mm2);
        for (hm, sm) in [
            (&h.measured_command, &s.measured_command),
            (&h.measured_model, &s.measured_model),
        ] {
            close(&format!("{what} unshaped"), hm.unshaped_mm, sm.unshaped_mm);
            close(&format!("{what} shaped"), hm.shaped_mm, sm.shaped_mm);
            close(
                &format!("{what} compensated"),
                hm.compensated_mm,
                sm.compensated_mm,
            );
        }
    }
}

/// The shipped paths and the corpus programs that plan (with the default options).
fn programs() -> Vec<(String, String)> {
    let mut programs: Vec<(String, String)> = ["star.nc", "pi.nc", "mu.nc"]
        .iter()
        .map(|n| (n.to_string(), read(&shipped_path(n))))
        .collect();
    let corpus = super::common::root().join("../shared/corpus");
    if let Ok(dir) = std::fs::read_dir(&corpus) {
        let mut names: Vec<_> = dir.filter_map(|e| e.ok()).map(|e| e.path()).collect();
        names.sort();
        for path in names {
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if name.ends_with(".md") {
                continue;
            }
            if let Ok(text) = std::fs::read_to_string(&path) {
                programs.push((name, text));
            }
        }
    }
    programs
}

/// Welch's spectrum (forced on the shipped paths, each shorter than one segment of 16.4 s,
/// so the power is averaged over the two or three segments overlapping the grid) moves
/// the resonance and band reductions by less than [`WELCH_DB`] against the whole-grid
/// spectrum; every other figure stays (the percentiles within the histogram's error).
#[test]
fn welch_moves_the_reductions_by_little() {
    let m = Machine::paper();
    let limits = Limits {
        exact_max: 0,
        ..Limits::default()
    };
    for (name, text) in programs().iter().take(3) {
        let opts = ParseOptions::default();
        let out = cornerplan::pipeline::run(text.as_bytes(), name, &m, &opts).unwrap();
        let held = simulate(&out.plan, &m, &out.shaping, name).report;
        let mut open = || Ok::<_, std::io::Error>(std::io::Cursor::new(text.as_bytes().to_vec()));
        let welch = simulate_stream_with(&mut open, name, &m, &opts, limits)
            .unwrap()
            .report;
        assert!(welch.spectrum_method.starts_with("Welch"), "{name}");
        assert_eq!(welch.spectrum_bins, Limits::default().welch_len / 2 + 1);
        same_report(name, &held, &welch, false);
    }
}

/// The streamed simulation (each variant streamed from the program's text into a
/// measuring sink, the models stepped sample by sample) gives the figures of the
/// whole-program simulation held in memory, on star, π and μ and on every corpus program
/// that plans (all within the exact limit of 2^20 samples); and so does the same measuring
/// sink fed from a plan held in memory (the route of a corner tolerance in mm).
#[test]
fn streamed_figures_equal_the_in_memory_ones() {
    let m = Machine::paper();
    for (name, text) in &programs() {
        let opts = ParseOptions::default();
        let Ok(out) = cornerplan::pipeline::run(text.as_bytes(), name, &m, &opts) else {
            continue;
        };
        let held = simulate(&out.plan, &m, &out.shaping, name).report;
        let mut open = || Ok::<_, std::io::Error>(std::io::Cursor::new(text.as_bytes().to_vec()));
        let streamed = simulate_stream(&mut open, name, &m, &opts).unwrap().report;
        let exact = held.grid_samples <= cornerplan::simulate::EXACT_MAX_SAMPLES;
        eprintln!("{name}: {} samples, exact {exact}", held.grid_samples);
        same_report(name, &held, &streamed, exact);
        let replayed = simulate_plan(&out.plan, &m, &out.shaping, name);
        same_report(name, &held, &replayed, exact);
    }
}

/// The unshaped variant runs the shaped plan's junction speeds: its rows are p(nT) of that
/// plan (to 1e-9 mm), and the chord speed over the sample interval holding each junction's
/// passage is at most the planned V_j + A·T and at least V_j·cos(q/2) − A·T (the path turns
/// by q inside that interval, so the chord is shorter than the arc; at the star's 144°
/// corners that lower bound is only 31 % of V_j — the upper bound is the sharp part).
#[test]
fn unshaped_variant_runs_the_shaped_plans_junction_speeds() {
    let m = Machine::paper();
    let (sim, out) = simulate_path("star.nc", &m);
    let traj = &sim.trajectories[UNSHAPED];
    let all = runs(&out.plan);
    assert_eq!(all.len(), 1);
    let run = &all[0];
    let blocks = &out.plan.path.blocks;
    let t = traj.period_s;
    for (k, row) in traj.rows.iter().enumerate() {
        let n = traj.first_index + k as i64;
        for (a, value) in row.iter().enumerate() {
            let p = run.coordinate(blocks, a, n as f64 * t, &mut Cursor::default());
            assert!((value - p).abs() < 1e-9, "row {n} axis {a}: {value} vs {p}");
        }
    }
    let tol = out.plan.accel_mm_s2 * t + 1e-9;
    for j in 1..blocks.len() {
        let passage = run.block_start_s[j];
        let n = (passage / t).floor() as i64;
        let (r0, r1) = (
            traj.rows[(n - traj.first_index) as usize],
            traj.rows[(n + 1 - traj.first_index) as usize],
        );
        let v = (0..3).map(|a| (r1[a] - r0[a]).powi(2)).sum::<f64>().sqrt() / t;
        // Over the interval the path turns: the chord is shorter than the arc.
        let speed = out.plan.speeds[j];
        let turn = out.plan.junctions[j].q_rad;
        let chord_floor = speed * (turn / 2.0).cos() - tol;
        assert!(
            v <= speed + tol && v >= chord_floor.min(speed - tol),
            "junction {j}: {v} mm/s vs planned {speed} mm/s"
        );
    }
}

/// Hand-computed geometry: distances to segments (inside, past either end, in 3D), and a
/// polyline's nearest segment.
#[test]
fn distance_to_the_polyline_by_hand() {
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    // Perpendicular foot inside the segment: (1, 1) over (0, 0)–(2, 0) is 1 away, at u = ½.
    let (d, u) = point_segment_distance([1.0, 1.0, 0.0], [0.0; 3], [2.0, 0.0, 0.0]);
    assert!(close(d, 1.0) && close(u, 0.5));
    // Past the start: (−3, 4) is 5 from the start point (3-4-5 triangle).
    let (d, u) = point_segment_distance([-3.0, 4.0, 0.0], [0.0; 3], [2.0, 0.0, 0.0]);
    assert!(close(d, 5.0) && close(u, 0.0));
    // Past the end: (5, −4) is 5 from (2, 0).
    let (d, u) = point_segment_distance([5.0, -4.0, 0.0], [0.0; 3], [2.0, 0.0, 0.0]);
    assert!(close(d, 5.0) && close(u, 1.0));
    // 3D: (1, 2, 2) over (0, 0, 0)–(4, 0, 0): foot at x = 1, distance √8.
    let (d, u) = point_segment_distance([1.0, 2.0, 2.0], [0.0; 3], [4.0, 0.0, 0.0]);
    assert!(close(d, 8f64.sqrt()) && close(u, 0.25));
    // A right-angle corner (0,0)–(10,0)–(10,10): inside the corner at (9, 2) the nearest
    // segment is the second (1 mm) and the nearest junction is the corner (u = 0.2 < ½ on
    // segment 1 gives junction 1); outside at (12, −1) the corner point is √5 away.
    let line = Polyline::new(vec![[0.0; 3], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]]);
    assert!(close(line.s_mm[2], 20.0));
    let n = line.nearest_global([9.0, 2.0, 0.0]);
    assert!(close(n.distance_mm, 1.0) && n.segment == 1 && n.junction() == 1);
    let n = line.nearest_global([12.0, -1.0, 0.0]);
    assert!(close(n.distance_mm, 5f64.sqrt()) && n.junction() == 1);
    let n = line.nearest_global([3.0, 0.5, 0.0]);
    assert!(close(n.distance_mm, 0.5) && n.segment == 0 && n.junction() == 0);
}

/// The windowed search is the search over every segment within ±10 mm of path length of
/// the reference, for points within 0.7 mm of the path taken in order along it. The global
/// nearest point is never farther; it differs only where the path comes back near itself:
/// on the star only near (0, 50), where the outline closes (the G0 from the origin and
/// the last edge meet the first edge there); π retraces its bar.
#[test]
fn windowed_search_is_the_search_over_the_window() {
    for (name, retraces) in [("star.nc", false), ("pi.nc", true)] {
        let out = plan_text(&read(&shipped_path(name)), &Machine::paper());
        let line = Polyline::of_plan(&out.plan);
        let mut rng = Rng(7);
        let w = 10.0;
        let mut search = NearSearch::new(&line, w);
        let total = *line.s_mm.last().unwrap();
        let (mut s, mut b, mut differ) = (0.0, 0, 0);
        while s < total {
            while line.s_mm[b + 1] < s {
                b += 1;
            }
            let u = (s - line.s_mm[b]) / (line.s_mm[b + 1] - line.s_mm[b]);
            let (p0, p1) = (line.points[b], line.points[b + 1]);
            let p = std::array::from_fn(|a| {
                let on = p0[a] + u * (p1[a] - p0[a]);
                if a < 2 {
                    on + rng.range(-0.7, 0.7)
                } else {
                    on
                }
            });
            let local = search.nearest(p, s);
            let brute = (0..line.segments())
                .filter(|&k| line.s_mm[k + 1] >= s - w && line.s_mm[k] <= s + w)
                .map(|k| point_segment_distance(p, line.points[k], line.points[k + 1]).0)
                .fold(f64::INFINITY, f64::min);
            // A tie within TIE_MM goes to the passage nearer along the path.
            assert!(
                (local.distance_mm - brute).abs() <= TIE_MM,
                "{name} at s = {s}: {local:?} vs {brute}"
            );
            let global = line.nearest_global(p);
            assert!(global.distance_mm <= local.distance_mm + TIE_MM);
            if (global.distance_mm - local.distance_mm).abs() > TIE_MM {
                differ += 1;
                if !retraces {
                    let r = (p[0].powi(2) + (p[1] - 50.0).powi(2)).sqrt();
                    assert!(r < 5.0, "{name}: differs at {p:?}");
                }
            }
            s += rng.range(0.01, 0.2);
        }
        assert!(
            differ > 0,
            "{name}: the path comes back near itself somewhere"
        );
    }
}

/// A path that retraces itself puts a sample at the same distance from a segment and its
/// retrace, up to rounding: which one is nearest, and so which corner the sample is near,
/// must not hang on rounding (π's junction 52 took the retrace of its bar in one route and
/// not in the other, 1e-15 mm apart). Out over corners at (2, 0) and (4, 1) and back over
/// the same points: a point 1 µm off the second segment, moved by 1e-13 mm at random, goes
/// to the passage whose programmed path length is nearer the sample's — the second
/// segment and corner 1 going out, its retrace (segment 4) and corner 5 coming back.
#[test]
fn a_retraced_path_is_attributed_to_the_passage_not_to_rounding() {
    let pts = [
        [0.0, 0.0],
        [2.0, 0.0],
        [4.0, 1.0],
        [6.0, 1.0],
        [4.0, 1.0],
        [2.0, 0.0],
        [0.0, 0.0],
    ];
    let line = Polyline::new(pts.iter().map(|p| [p[0], p[1], 0.0]).collect());
    let mut rng = Rng(11);
    let (out_s, back_s) = (line.s_mm[1] + 0.3, line.s_mm[5] - 0.3);
    for _ in 0..500 {
        let u = rng.range(0.05, 0.45);
        let p = [
            2.0 + 2.0 * u - 1e-3 / 5f64.sqrt() + rng.range(-1e-13, 1e-13),
            u + 2e-3 / 5f64.sqrt() + rng.range(-1e-13, 1e-13),
            0.0,
        ];
        for (s_ref, segment, junction) in [(out_s, 1, 1), (back_s, 4, 5)] {
            let n = NearSearch::new(&line, 10.0).nearest(p, s_ref);
            assert!((n.distance_mm - 1e-3).abs() < 1e-9, "{n:?}");
            assert_eq!(
                (n.segment, n.junction()),
                (segment, junction),
                "{p:?} at {s_ref}"
            );
        }
    }
}

/// A program out and back over its own corners (a random walk of 60 segments, then the
/// same points in reverse): the streamed simulation gives the in-memory figures, every
/// junction's measured deviation included.
#[test]
fn streamed_figures_equal_the_in_memory_ones_on_a_retraced_path() {
    let m = Machine::paper();
    let walk = super::common::random_path(5, 60, 40.0);
    let points: Vec<&str> = walk.lines().filter(|l| l.starts_with("G1 X")).collect();
    let mut text = walk.trim_end().trim_end_matches("M2").to_string();
    for l in points.iter().rev().skip(1) {
        text.push_str(l);
        text.push('\n');
    }
    text.push_str("G1 X0 Y0\nM2\n");
    let opts = ParseOptions::default();
    let out = cornerplan::pipeline::run(text.as_bytes(), "retrace.nc", &m, &opts).unwrap();
    let held = simulate(&out.plan, &m, &out.shaping, "retrace.nc").report;
    let mut open = || Ok::<_, std::io::Error>(std::io::Cursor::new(text.as_bytes().to_vec()));
    let streamed = simulate_stream(&mut open, "retrace.nc", &m, &opts)
        .unwrap()
        .report;
    assert!(held.junctions.len() > 100);
    same_report("retrace.nc", &held, &streamed, true);
}

/// `cornerplan simulate --json --plot DIR` writes one JSON object and nine SVG charts; the
/// table names its units.
#[test]
fn simulate_command_prints_json_and_writes_the_charts() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let args = [
        "simulate",
        star.to_str().unwrap(),
        "--json",
        "--plot",
        "plots",
    ];
    let out = cornerplan(dir.path(), &args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["axes"].as_array().unwrap().len(), 2);
    assert_eq!(v["variants"].as_array().unwrap().len(), 3);
    assert_eq!(v["junctions"].as_array().unwrap().len(), 10);
    let x = &v["axes"][0]["variants"][1];
    assert_eq!(x["variant"], "shaped");
    assert!(x["resonance_reduction_db"].as_f64().unwrap() < -30.0);
    let files = std::fs::read_dir(dir.path().join("plots")).unwrap().count();
    assert_eq!(files, 9);
    let table = cornerplan(dir.path(), &["simulate", star.to_str().unwrap()]);
    assert!(table.status.success());
    let text = String::from_utf8_lossy(&table.stdout);
    for header in [
        "peak 0.95–1.05 f0 mm/s²",
        "residual at settle µm",
        "command max mm",
        "RMS compensated µm",
        "δ̂ mm²",
    ] {
        assert!(text.contains(header), "missing {header} in\n{text}");
    }
}

/// `cornerplan identify` on a synthetic accelerometer recording of the FOH axis model
/// (f0 = 31 Hz, ζ = 0.05; a move at 40 mm/s stopped within one sample, 1 kHz, 3 s, a DC
/// offset and 1 % Gaussian noise of the peak): f0 within 0.5 % and ζ within 5 %
/// (src/identify.rs states 0.25 % and 2.2 % at 1 % noise over its test axes), and the
/// printed machine entry is JSON with the same numbers.
#[test]
fn identify_command_recovers_f0_and_zeta_from_a_noisy_recording() {
    let (f0, zeta, t) = (31.0, 0.05, 1e-3);
    let model = AxisModel::new(f0, zeta, t);
    // Smooth start (raised-cosine velocity over 0.25 s), cruise 0.1 s, abrupt stop.
    let v = 40.0;
    let u: Vec<f64> = (0..400)
        .map(|i| {
            let tau = i as f64 * t;
            let ramp = 0.25;
            if tau < ramp {
                0.5 * v
                    * (tau
                        - ramp / std::f64::consts::PI * (std::f64::consts::PI * tau / ramp).sin())
            } else {
                0.5 * v * ramp + v * (tau - ramp).min(0.1)
            }
        })
        .collect();
    let resp = model.simulate(&u, 2600);
    let peak = resp.acceleration.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    let mut rng = Rng(11);
    let mut csv = String::from("time_s,accel_mm_s2\n");
    for (i, a) in resp.acceleration.iter().enumerate() {
        // Box–Muller standard normal.
        let (u1, u2) = (rng.uniform().max(1e-300), rng.uniform());
        let g = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
        let value = a + 0.03 * peak + 0.01 * peak * g;
        csv.push_str(&format!("{:.6},{value:.6}\n", i as f64 * t));
    }
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("rec.csv"), csv).unwrap();
    let out = cornerplan(dir.path(), &["identify", "rec.csv", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (f, z) = (j["f0_hz"].as_f64().unwrap(), j["zeta"].as_f64().unwrap());
    eprintln!(
        "identify: f0 {f} Hz ({:+.3} %), zeta {z} ({:+.2} %)",
        100.0 * (f / f0 - 1.0),
        100.0 * (z / zeta - 1.0)
    );
    assert!((f / f0 - 1.0).abs() < 5e-3, "f0 {f} Hz");
    assert!((z / zeta - 1.0).abs() < 5e-2, "zeta {z}");
    assert_eq!(j["machine_axis"]["f0_hz"].as_f64(), Some(f));
    let text = cornerplan(dir.path(), &["identify", "rec.csv"]);
    assert!(text.status.success());
    let stdout = String::from_utf8_lossy(&text.stdout);
    let entry: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap()).expect("last line is the entry");
    assert_eq!(entry["zeta"].as_f64(), Some(z));
    assert!(stdout.contains("ζ half-power"));
    // A broken recording fails with exit code 1 and names the line.
    std::fs::write(dir.path().join("bad.csv"), "0,1\n0.001,x\n").unwrap();
    let bad = cornerplan(dir.path(), &["identify", "bad.csv"]);
    assert_eq!(bad.status.code(), Some(1));
}

/// The points of the `<polyline>`s of an SVG drawn in `color` (e.g. "#000000").
fn polyline_points(svg: &str, color: &str) -> Vec<Vec<(i32, i32)>> {
    svg.split("<polyline")
        .skip(1)
        .map(|s| &s[..s.find("/>").unwrap()])
        .filter(|tag| tag.contains(&format!("stroke=\"{color}\"")))
        .map(|tag| {
            let pts = tag.split("points=\"").nth(1).unwrap();
            pts[..pts.find('"').unwrap()]
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect()
        })
        .collect()
}

fn chart<'a>(charts: &'a [plot::Chart], name: &str) -> &'a str {
    &charts.iter().find(|c| c.file_name == name).unwrap().svg
}

/// A long program (1500 random segments at F600: about a quarter of a million samples per
/// series) draws every chart under 2 MB: series are reduced per pixel column, the path
/// within half a pixel and a point budget, markers per column.
#[test]
fn charts_of_a_long_program_stay_small() {
    let text = super::common::random_path(11, 1500, 50.0).replace("F6000", "F600");
    let m = Machine::paper();
    let out = plan_text(&text, &m);
    let sim = simulate(&out.plan, &m, &out.shaping, "long.nc");
    assert!(sim.len() > 200_000, "{} samples", sim.len());
    for c in plot::charts(&sim, &out.plan).unwrap() {
        assert!(
            c.svg.len() < 2_000_000,
            "{}: {} bytes",
            c.file_name,
            c.svg.len()
        );
    }
}

/// A window stretches its stretch of the program over the whole time axis: the feed
/// curve of t = 1–2 s spans the same pixel columns as the whole program's and its
/// caption names the window; the junction range 2:4 draws the δ̂ of exactly those three
/// junctions.
#[test]
fn a_window_restricts_the_charts() {
    let m = Machine::paper();
    let (sim, out) = simulate_path("star.nc", &m);
    let whole = plot::charts(&sim, &out.plan).unwrap();
    let win = plot::charts_in(&sim, &out.plan, plot::Window::Time(Some(1.0), Some(2.0))).unwrap();
    let extent = |svg: &str| {
        let pts: Vec<(i32, i32)> = polyline_points(svg, "#000000")
            .into_iter()
            .filter(|l| l.len() > 2)
            .flatten()
            .collect();
        (
            pts.iter().map(|p| p.0).min().unwrap(),
            pts.iter().map(|p| p.0).max().unwrap(),
        )
    };
    let feed = chart(&win, "feed.svg");
    assert!(feed.contains("t = 1.000–2.000 s"));
    assert_eq!(extent(feed), extent(chart(&whole, "feed.svg")));
    // The whole program draws the programmed feed over 5.1 s, the window over 1 s: the
    // window's curve has fewer corners but fills the axis all the same.
    assert_ne!(feed, chart(&whole, "feed.svg"));
    let js = plot::charts_in(&sim, &out.plan, plot::Window::Junctions(Some(2), Some(4))).unwrap();
    let dots = chart(&js, "delta.svg").matches("fill=\"#1E5AC8\"").count();
    assert_eq!(dots, 3 + 1, "three junctions and the legend's sample");
    assert_eq!(
        chart(&whole, "delta.svg")
            .matches("fill=\"#1E5AC8\"")
            .count(),
        10 + 1
    );
}

/// The corner close-up marks the programmed corner: the ring's centre is a vertex of the
/// programmed path drawn there, and the legend names it.
#[test]
fn the_corner_close_up_marks_the_corner() {
    let m = Machine::paper();
    let (sim, out) = simulate_path("star.nc", &m);
    let charts = plot::charts(&sim, &out.plan).unwrap();
    let svg = chart(&charts, "corner.svg");
    assert!(svg.contains("programmed corner"));
    let ring = svg
        .split("<circle")
        .skip(1)
        .find(|c| c.contains("r=\"7\"") && c.contains("stroke=\"#010101\""))
        .expect("a ring at the corner");
    let attr = |name: &str| -> i32 {
        let v = ring.split(&format!("{name}=\"")).nth(1).unwrap();
        v[..v.find('"').unwrap()].parse().unwrap()
    };
    let (cx, cy) = (attr("cx"), attr("cy"));
    let path = polyline_points(svg, "#000000");
    assert!(
        path.iter()
            .flatten()
            .any(|p| (p.0 - cx).abs() <= 1 && (p.1 - cy).abs() <= 1),
        "ring at ({cx}, {cy}) is not on the programmed path"
    );
}

/// `--window` and `--junctions` through the command line: charts written for a valid
/// window; refused with exit 2, the flag named and nothing written, for a window outside
/// the simulated time, a junction beyond the last, an empty or reversed range, and either
/// flag without --plot.
#[test]
fn simulate_window_flags_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let star = star.to_str().unwrap();
    let ok = cornerplan(
        dir.path(),
        &["simulate", star, "--plot", "w", "--window", "-0.5:2"],
    );
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_eq!(std::fs::read_dir(dir.path().join("w")).unwrap().count(), 9);
    let ok = cornerplan(
        dir.path(),
        &["simulate", star, "--plot", "j", "--junctions", "3:"],
    );
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    for (args, needle) in [
        (
            vec!["--plot", "bad", "--window", "50:60"],
            "--window 50:60: the simulation runs from",
        ),
        (
            vec!["--plot", "bad", "--junctions", "2:400"],
            "--junctions 2:400: the program has junctions 0 to 11",
        ),
        (
            vec!["--plot", "bad", "--window", "3:1"],
            "must end after it starts",
        ),
        (
            vec!["--plot", "bad", "--junctions", "4:2"],
            "must not be after the last",
        ),
        (vec!["--plot", "bad", "--window", "1-2"], "expected T0:T1"),
        (vec!["--window", "1:2"], "--plot"),
        (
            vec!["--plot", "bad", "--window", "1:2", "--junctions", "1:2"],
            "cannot be used with",
        ),
    ] {
        let mut all = vec!["simulate", star];
        all.extend(&args);
        let out = cornerplan(dir.path(), &all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!dir.path().join("bad").exists(), "{args:?} wrote charts");
    }
}
