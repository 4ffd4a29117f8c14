//! The corner tolerance in millimetres (issue 7, item 3): with `--tolerance-mm D` (or
//! `G64 P D`) the written command never leaves the D band around the programmed path.
//!
//! The band is checked independently of the planner: the programmed polyline is rebuilt
//! from the parser's moves (not the planner's blocks), and every sample's distance to the
//! whole polyline is found through a uniform grid of buckets (each segment filed in every
//! cell its D-widened bounding box touches, so any segment within D of a sample is in the
//! sample's cell: the check is exact for "≤ D"), not the planner's local search.

use super::common::{read, root, shipped_path};
use cornerplan::machine::{CompensationMethod, Machine, ShaperMode};
use cornerplan::parse::{parse, Command, ParseOptions};
use cornerplan::pipeline::{self, render_plan, Output};
use cornerplan::plan::{build_path, Planner, StopReason};
use cornerplan::shape::AxisShaping;
use cornerplan::tolerance_mm;
use cornerplan::trajectory::Trajectory;
use std::collections::HashMap;

/// Rounding slack of the check, mm (the distances are computed in f64 from the same
/// numbers; 1 nm is far below any tolerance).
const SLACK_MM: f64 = 1e-9;

fn seg_dist(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab: [f64; 3] = std::array::from_fn(|k| b[k] - a[k]);
    let ap: [f64; 3] = std::array::from_fn(|k| p[k] - a[k]);
    let l2: f64 = ab.iter().map(|v| v * v).sum();
    let u = if l2 > 0.0 {
        (ap.iter().zip(&ab).map(|(x, y)| x * y).sum::<f64>() / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (0..3)
        .map(|k| (ap[k] - u * ab[k]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The programmed polyline from the parser: the start point and every move's end.
fn programmed(commands: &[Command], start: [f64; 3]) -> Vec<[f64; 3]> {
    let mut pts = vec![start];
    for c in commands {
        if let Command::Move { end_mm, .. } = c {
            if *end_mm != *pts.last().unwrap() {
                pts.push(*end_mm);
            }
        }
    }
    pts
}

/// Distances of samples to a polyline, through an XY grid of buckets.
struct Band {
    pts: Vec<[f64; 3]>,
    cell_mm: f64,
    cells: HashMap<(i64, i64), Vec<u32>>,
}

impl Band {
    fn new(pts: Vec<[f64; 3]>, d_mm: f64) -> Self {
        let cell_mm = (4.0 * d_mm).max(0.25);
        let mut cells: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        let key = |v: f64| (v / cell_mm).floor() as i64;
        for (i, w) in pts.windows(2).enumerate() {
            let (a, b) = (w[0], w[1]);
            let (x0, x1) = (a[0].min(b[0]) - d_mm, a[0].max(b[0]) + d_mm);
            let (y0, y1) = (a[1].min(b[1]) - d_mm, a[1].max(b[1]) + d_mm);
            // the cells whose square can hold a point within d of the segment
            let reach = d_mm + cell_mm * std::f64::consts::SQRT_2 / 2.0;
            for cx in key(x0)..=key(x1) {
                for cy in key(y0)..=key(y1) {
                    let c = [(cx as f64 + 0.5) * cell_mm, (cy as f64 + 0.5) * cell_mm];
                    let flat = |p: [f64; 3]| [p[0], p[1], 0.0];
                    if seg_dist([c[0], c[1], 0.0], flat(a), flat(b)) <= reach {
                        cells.entry((cx, cy)).or_default().push(i as u32);
                    }
                }
            }
        }
        Band {
            pts,
            cell_mm,
            cells,
        }
    }

    /// The distance from `p` to the polyline if it is at most the band's D; otherwise
    /// some value above D (the nearest segment among the cell's, or infinity).
    fn distance(&self, p: [f64; 3]) -> f64 {
        let key = (
            (p[0] / self.cell_mm).floor() as i64,
            (p[1] / self.cell_mm).floor() as i64,
        );
        self.cells.get(&key).map_or(f64::INFINITY, |segs| {
            segs.iter()
                .map(|&i| seg_dist(p, self.pts[i as usize], self.pts[i as usize + 1]))
                .fold(f64::INFINITY, f64::min)
        })
    }

    /// The largest distance of any sample (exact when it is at most D) and the index of
    /// that sample.
    fn worst(&self, traj: &Trajectory) -> (f64, usize) {
        let mut worst = (0.0, 0);
        for (i, p) in traj.rows.iter().enumerate() {
            let d = self.distance(*p);
            if d > worst.0 {
                worst = (d, i);
            }
        }
        worst
    }
}

fn run(text: &str, machine: &Machine) -> (Output, Vec<[f64; 3]>) {
    let opts = ParseOptions::default();
    let program = parse(text.as_bytes(), "test.nc", &opts).expect("parses");
    let pts = programmed(&program.commands, opts.start_mm);
    let out = pipeline::run(text.as_bytes(), "test.nc", machine, &opts).expect("plans");
    (out, pts)
}

/// The program, the machine's shaping and the planner's path of a program's text.
fn parsed_path(
    text: &str,
    name: &str,
    m: &Machine,
) -> (
    cornerplan::parse::Program,
    AxisShaping,
    cornerplan::plan::Path,
) {
    let opts = ParseOptions::default();
    let program = parse(text.as_bytes(), name, &opts).unwrap();
    let shaping = AxisShaping::for_machine(m);
    let path = build_path(
        &program.commands,
        opts.start_mm,
        m,
        shaping.safety_pause_s(),
    );
    (program, shaping, path)
}

fn machine_mm(d: f64) -> Machine {
    let mut m = Machine::paper();
    m.tolerance_mm = Some(d);
    m
}

/// Star, π and μ at D = 0.05 (the issue's figure), 0.02 and 0.2 on the paper's machine
/// (per-axis ZVD, compensated), and at 0.01 with the common shaper and no compensation:
/// no sample leaves the band. (0.01 is below what the compensated per-axis command can
/// hold at rest points: see docs/tolerance_mm.md.)
#[test]
fn paper_paths_stay_in_the_band() {
    let mut common = Machine::paper();
    common.shaper_mode = ShaperMode::Common;
    common.compensation.enabled = false;
    let cases = [
        (Machine::paper(), 0.05),
        (Machine::paper(), 0.02),
        (Machine::paper(), 0.2),
        (common, 0.01),
    ];
    for name in ["star.nc", "pi.nc", "mu.nc"] {
        let text = read(&shipped_path(name));
        for (machine, d) in &cases {
            let (d, mut machine) = (*d, machine.clone());
            machine.tolerance_mm = Some(d);
            let (out, pts) = run(&text, &machine);
            let band = Band::new(pts, d);
            let (worst, i) = band.worst(&out.trajectory);
            let info = out.tolerance.as_ref().expect("mm mode");
            eprintln!(
                "{name} D={d}: max distance {worst:.5} mm, {} passes, {} pauses, cycle {:.3} s",
                info.passes,
                info.pauses,
                out.trajectory.runs.last().unwrap().motion_s
            );
            assert!(
                worst <= d + SLACK_MM,
                "{name} D={d}: sample {i} is {worst} mm from the path"
            );
            // The planner's own (local, upper-bound) measure holds it too.
            let measured = info.measured_mm.iter().copied().fold(0.0, f64::max);
            assert!(
                measured <= d && worst <= measured + SLACK_MM,
                "{measured} {worst}"
            );
            assert!(!out.warnings.iter().any(|w| w.message.contains("not held")));
        }
    }
}

/// The lowered speeds are the largest that hold: raising any lowered junction's cap by
/// 10 % takes the written command out of the band, and 5 % does at most of them. The
/// search's resolution is 1 %, but the sampled deviation is not monotone in the speed at
/// the µm level (the shaped command's kinks fall between samples differently at each
/// speed: on the star, junction 10 measures 0.0466 mm at its speed, 0.0493 at +2 %,
/// 0.0486 at +5 %, 0.0516 at +10 %), so the bisection stops at the first failure it meets.
#[test]
fn lowered_speeds_are_the_largest_that_hold() {
    // Under the paper's compensation 5 % more breaks the band at most lowered corners; under
    // the rest-exact default 10 % more breaks it at every one (the 5 % count is printed).
    for (method, quarters_broken_at_5) in [
        (CompensationMethod::Paper, 3),
        (CompensationMethod::Rests, 0),
    ] {
        largest_that_hold(method, quarters_broken_at_5);
    }
}

fn largest_that_hold(method: CompensationMethod, quarters_broken_at_5: usize) {
    let d = 0.05;
    let mut m = machine_mm(d);
    m.compensation.method = method;
    let text = read(&shipped_path("star.nc"));
    let opts = ParseOptions::default();
    let (program, shaping, path) = parsed_path(&text, "star.nc", &m);
    let planner = Planner::new(&m, &shaping);
    let out = tolerance_mm::plan(&planner, path, &m, &shaping);
    let band = Band::new(programmed(&program.commands, opts.start_mm), d);
    assert!(band.worst(&out.trajectory).0 <= d + SLACK_MM);
    // The final plan is what its options re-plan.
    let again = planner.plan_with(out.plan.path.clone(), &out.options());
    assert_eq!(again.speeds, out.plan.speeds);
    let lowered: Vec<usize> = (0..out.caps_mm_s.len())
        .filter(|&j| out.caps_mm_s[j].is_finite() && out.plan.speeds[j] > 0.0)
        .collect();
    assert!(
        lowered.len() >= 5,
        "the star's corners are lowered: {lowered:?}"
    );
    let mut broken_at_5 = 0;
    for (&j, factor) in lowered.iter().flat_map(|j| [(j, 1.05), (j, 1.10)]) {
        let mut options = out.options();
        options.extra_caps.as_mut().unwrap()[j] *= factor;
        let plan = planner.plan_with(out.plan.path.clone(), &options);
        assert!(
            plan.speeds[j] > out.plan.speeds[j] * (factor - 0.01),
            "junction {j}"
        );
        let traj = render_plan(&plan, &m, &shaping);
        // The search's own criterion: the distance to the path near the corner (the star
        // closes on itself and its G0 lead crosses it, so the distance to the whole path
        // can be smaller than to the corner's own stretch).
        let measured = tolerance_mm::measure_held_by_search(&plan, &traj, &shaping);
        let worst = measured.iter().copied().fold(0.0, f64::max);
        if factor < 1.08 {
            broken_at_5 += usize::from(worst > d);
            continue;
        }
        assert!(
            worst > d,
            "junction {j}: 10 % faster ({:.2} mm/s) still holds ({worst} mm)",
            plan.speeds[j]
        );
    }
    eprintln!(
        "{method:?}: +5 % breaks the band at {broken_at_5} of {} lowered junctions",
        lowered.len()
    );
    assert!(
        broken_at_5 * 4 >= lowered.len() * quarters_broken_at_5,
        "{method:?}: {broken_at_5} of {}",
        lowered.len()
    );
}

/// A sharp corner at high acceleration: even a stop cuts it by more than a tight D (the
/// shaper spreads the braking into the next block's start), so the corner gets a pause,
/// and the shortest one: half of the added pause breaks the band.
#[test]
fn a_stop_that_cannot_hold_gets_the_shortest_pause() {
    // The common shaper keeps lines on their lines, and without compensation nothing
    // overshoots a rest: the corner alone decides.
    let d = 0.01;
    let mut m = machine_mm(d);
    m.accel_mm_s2 = 3000.0;
    m.shaper_mode = ShaperMode::Common;
    m.compensation.enabled = false;
    let text = "G21 G90 G94\nG1 X40 Y0 F6000\nG1 X2 Y12\nG1 X40 Y20\nM2\n";
    let opts = ParseOptions::default();
    let program = parse(text.as_bytes(), "sharp.nc", &opts).unwrap();
    let shaping = AxisShaping::for_machine(&m);
    let path = build_path(
        &program.commands,
        opts.start_mm,
        &m,
        shaping.safety_pause_s(),
    );
    let planner = Planner::new(&m, &shaping);
    let band = Band::new(programmed(&program.commands, opts.start_mm), d);

    // A plain stop at the corners does not hold D.
    let mut stopped = path.clone();
    for j in [1, 2] {
        stopped.junctions[j].stop = Some(StopReason::ExactStop);
    }
    let plain = planner.plan_with(stopped, &Default::default());
    let (worst_stop, _) = band.worst(&render_plan(&plain, &m, &shaping));
    assert!(worst_stop > d, "a stop holds already: {worst_stop}");

    let out = tolerance_mm::plan(&planner, path, &m, &shaping);
    let (worst, _) = band.worst(&out.trajectory);
    assert!(worst <= d + SLACK_MM, "{worst}");
    assert!(out.pauses >= 1);
    for j in [1, 2] {
        let extra = out.extra_pause_s[j];
        if extra == 0.0 {
            continue;
        }
        assert_eq!(out.plan.path.junctions[j].stop, Some(StopReason::Tolerance));
        assert_eq!(out.plan.speeds[j], 0.0);
        eprintln!("junction {j}: pause {:.1} ms", extra * 1e3);
        // Shorter than the shaper's whole span plus the alignment (42 ms here).
        assert!(
            extra <= shaping.settle_s() + 2.0 * m.sample_period_s,
            "{extra}"
        );
        let mut half = out.plan.path.clone();
        half.junctions[j].pause_s -= 0.5 * extra;
        let plan = planner.plan_with(half, &out.options());
        let (w, _) = band.worst(&render_plan(&plan, &m, &shaping));
        assert!(w > d, "junction {j}: half the pause still holds ({w} mm)");
    }
    // The report names the pause.
    assert!(out
        .trajectory
        .stops
        .iter()
        .any(|s| s.reason == StopReason::Tolerance && s.pause_s > 0.0));
}

/// `G64 P D` in the program: mm mode from there on, the Eq. 17 regulation before it;
/// `--tolerance-mm` overrides it everywhere; G61 keeps every corner a stop.
#[test]
fn g64_p_in_the_program() {
    let star = read(&shipped_path("star.nc"));
    // the star's moves after its first two lines
    let moves: Vec<&str> = star
        .lines()
        .filter(|l| l.trim_start().starts_with("G1") || l.trim_start().starts_with("X"))
        .collect();
    assert!(moves.len() >= 8, "{moves:?}");
    let half = moves.len() / 2;
    let text = format!(
        "G21 G90 G94 F6000\n{}\nG64 P0.02\n{}\nM2\n",
        moves[..half].join("\n"),
        moves[half..].join("\n")
    );
    let (out, _) = run(&text, &Machine::paper());
    let info = out.tolerance.as_ref().expect("G64 P turns mm mode on");
    let g64_line = half + 2;
    let junctions = &out.plan.path.junctions;
    for (j, jn) in junctions.iter().enumerate() {
        if jn.line > g64_line {
            assert_eq!(jn.tolerance_mm, Some(0.02), "junction {j}");
            assert!(info.measured_mm[j] <= 0.02, "junction {j}");
        } else if jn.line < g64_line {
            assert_eq!(jn.tolerance_mm, None, "junction {j}");
        }
    }
    assert!(!out.warnings.iter().any(|w| w.message.contains("not yet")));
    let report = pipeline::report(&out, "g64.nc", &Machine::paper());
    assert_eq!(report.totals.tolerance_mm, Some(0.02));
    assert!(report
        .junctions
        .iter()
        .all(|j| j.measured_deviation_mm.is_some()));

    // The flag wins over the program's P, with a warning.
    let (out, pts) = run(&text, &machine_mm(0.05));
    assert!(out
        .plan
        .path
        .junctions
        .iter()
        .all(|j| j.tolerance_mm == Some(0.05)));
    assert!(out
        .warnings
        .iter()
        .any(|w| w.message.contains("overridden")));
    assert!(Band::new(pts, 0.05).worst(&out.trajectory).0 <= 0.05 + SLACK_MM);

    // G61: every corner is a stop in mm mode too.
    let g61 = format!("G21 G90 G94 G61 F6000\n{}\nM2\n", moves.join("\n"));
    let (out, pts) = run(&g61, &machine_mm(0.05));
    assert!(out.plan.path.junctions.iter().all(|j| j.stop.is_some()));
    assert!(Band::new(pts, 0.05).worst(&out.trajectory).0 <= 0.05 + SLACK_MM);
}

/// The Eq. 17 mode stays the default: no tolerance in mm, no search, and the report still
/// gives each junction's measured deviation beside δ̂.
#[test]
fn eq17_mode_is_the_default() {
    let text = read(&shipped_path("star.nc"));
    let (out, _) = run(&text, &Machine::paper());
    assert!(out.tolerance.is_none());
    assert!(out
        .plan
        .path
        .junctions
        .iter()
        .all(|j| j.tolerance_mm.is_none()));
    let report = pipeline::report(&out, "star.nc", &Machine::paper());
    assert_eq!(report.totals.tolerance_passes, 0);
    assert_eq!(report.totals.tolerance_mm, None);
    for j in &report.junctions {
        assert!(j.measured_deviation_mm.is_some());
        assert!((j.sqrt_delta_mm - j.delta_mm2.sqrt()).abs() < 1e-15);
    }
    assert!(report.totals.max_measured_deviation_mm.unwrap() > 0.05);
}

/// Every corpus program that plans holds the 0.05 mm band (skipped without the corpus).
#[test]
fn corpus_stays_in_the_band() {
    let dir = root().join("../shared/corpus");
    if !dir.is_dir() {
        eprintln!("corpus folder {} not found: skipped", dir.display());
        return;
    }
    let d = 0.05;
    for (name, plans) in super::corpus::OUTCOMES {
        if !plans {
            continue;
        }
        let text = read(&dir.join(name));
        let (out, pts) = run(&text, &machine_mm(d));
        let band = Band::new(pts, d);
        let (worst, i) = band.worst(&out.trajectory);
        let info = out.tolerance.as_ref().unwrap();
        eprintln!(
            "{name}: max distance {worst:.5} mm, {} passes, {} pauses",
            info.passes, info.pauses
        );
        assert!(
            worst <= d + SLACK_MM,
            "{name}: sample {i} is {worst} mm away"
        );
        assert!(!out.warnings.iter().any(|w| w.message.contains("not held")));
    }
}

/// The flag through the real binary: the report carries the mm figures; `--tolerance` and
/// `--tolerance-mm` together are a usage error.
#[test]
fn cli_flag_and_report() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let star = star.to_str().unwrap();
    let out = super::cli::cornerplan(
        dir.path(),
        &[
            star,
            "--tolerance-mm",
            "0.05",
            "-o",
            "s.csv",
            "--report",
            "r.json",
        ],
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&read(&dir.path().join("r.json"))).unwrap();
    let totals = &report["totals"];
    assert_eq!(totals["tolerance_mm"], 0.05);
    assert!(totals["tolerance_passes"].as_u64().unwrap() > 1);
    assert!(totals["max_measured_deviation_mm"].as_f64().unwrap() <= 0.05);
    for j in report["junctions"].as_array().unwrap() {
        assert!(j["measured_deviation_mm"].as_f64().unwrap() <= 0.05);
        assert!(j["sqrt_delta_mm"].is_number());
    }
    let both = super::cli::cornerplan(
        dir.path(),
        &[
            star,
            "--tolerance-mm",
            "0.05",
            "--tolerance",
            "3",
            "-o",
            "t.csv",
        ],
    );
    assert_eq!(both.status.code(), Some(2));
    let bad = super::cli::cornerplan(dir.path(), &[star, "--tolerance-mm", "0", "-o", "u.csv"]);
    assert_eq!(bad.status.code(), Some(2));
}

/// A random walk of `n` segments of 0.1–0.5 mm turning up to ±12° a segment at F6000
/// (the shape of `examples/bench_large`'s programs), with a plunge and retract every 1000
/// segments: long enough that the streamed search works on several windows.
fn random_walk(n: usize) -> String {
    let mut g = String::from("G21 G90 G94\nG0 X0 Y0 Z1\nG1 Z0 F6000\n");
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut x, mut y, mut h, mut turn) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        turn = (turn + (next() - 0.5) * 4.0).clamp(-12.0, 12.0);
        h += turn.to_radians();
        let len = 0.1 + 0.4 * next();
        x += len * h.cos();
        y += len * h.sin();
        g.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
        if i % 1000 == 999 {
            g.push_str("G1 Z1\nG1 Z0\n");
        }
    }
    g.push_str("M2\n");
    g
}

/// The streamed search (a sliding window of blocks; at its default round size, and at
/// 128 blocks a round, so that every program is searched in several windows) against the
/// whole-program oracle (one window, every pass renders everything): on star, π, μ and a
/// 6000-segment random walk at D = 0.05 and 0.02 on the paper's machine the junction
/// speeds agree within the search's bracket (max(1 % of the speed, 0.5 mm/s)), and the
/// streamed plan's written command stays in the band, checked by the bucket grid on the
/// whole output.
#[test]
fn streamed_search_matches_the_whole_program_search() {
    let mut programs: Vec<(String, String)> = ["star.nc", "pi.nc", "mu.nc"]
        .iter()
        .map(|n| (n.to_string(), read(&shipped_path(n))))
        .collect();
    programs.push(("walk".into(), random_walk(6000)));
    for (name, text) in &programs {
        for d in [0.05, 0.02] {
            let mut machine = Machine::paper();
            machine.tolerance_mm = Some(d);
            let opts = ParseOptions::default();
            let (program, shaping, path) = parsed_path(text, name, &machine);
            let planner = Planner::new(&machine, &shaping);
            let whole = tolerance_mm::oracle::plan_whole(
                &planner,
                path.clone(),
                &machine,
                &shaping,
                tolerance_mm::Rendering::Whole,
            );
            let band = Band::new(programmed(&program.commands, opts.start_mm), d);
            for rounds in [tolerance_mm::streamed::ROUND_BLOCKS, 128] {
                let streamed = tolerance_mm::streamed::plan_in_memory(
                    &planner,
                    path.clone(),
                    &machine,
                    &shaping,
                    rounds,
                );
                assert_eq!(whole.plan.speeds.len(), streamed.plan.speeds.len());
                let mut worst = 0.0f64;
                for (j, (&a, &b)) in whole
                    .plan
                    .speeds
                    .iter()
                    .zip(&streamed.plan.speeds)
                    .enumerate()
                {
                    let bracket = (tolerance_mm::SPEED_RESOLUTION * a.max(b))
                        .max(tolerance_mm::MIN_SPEED_MM_S);
                    worst = worst.max((a - b).abs() / bracket);
                    assert!(
                        (a - b).abs() <= bracket,
                        "{name} D={d} rounds of {rounds}: junction {j}: whole {a} mm/s, streamed {b} mm/s"
                    );
                }
                let (far, i) = band.worst(&streamed.trajectory);
                assert!(
                    far <= d + SLACK_MM,
                    "{name} D={d} rounds of {rounds}: sample {i} is {far} mm out"
                );
                // What the search measured is what the band sees, at most.
                let measured = streamed.measured_mm.iter().copied().fold(0.0, f64::max);
                assert!(far <= measured + SLACK_MM, "{far} {measured}");
                eprintln!(
                    "{name} D={d} rounds of {rounds}: passes whole {} streamed {}, samples rendered {} / {}, worst speed difference {worst:.2} brackets",
                    whole.passes, streamed.passes, whole.rendered_samples, streamed.rendered_samples
                );
            }
        }
    }
}

/// `--tolerance-on machine` (issue 13, item 2) at D = 0.05 mm with a fast curvature limit
/// (`normal_accel_mm_s2` 1e5) on the star, the 500-chord spiral and the 2000-segment random
/// walk of data/paths/, checked independently of the search: the final plan rendered by
/// the oracle (tests/suite/oracle.rs), every axis with dynamics simulated on the whole
/// command from rest ([`AxisModel::simulate`], 2 s past the end), and every sample's
/// distance to the whole polyline through the bucket grid. The response stays in the band;
/// under `--tolerance-on command` it leaves it on all three. The command stays in the band
/// too, but for the random walk, whose search (in both modes) ends at its pass limit with
/// junctions a fraction of a µm out, each of them warned about.
#[test]
fn machine_tolerance_holds_the_response_in_the_band() {
    use cornerplan::machine::ToleranceOn;
    use cornerplan::sim::AxisModel;
    let d = 0.05;
    for name in ["star.nc", "spiral.nc", "random.nc"] {
        let text = read(&shipped_path(name));
        let mut cycle = [0.0; 2];
        for (k, on) in [ToleranceOn::Command, ToleranceOn::Machine]
            .into_iter()
            .enumerate()
        {
            let mut m = machine_mm(d);
            m.normal_accel_mm_s2 = Some(1e5);
            m.tolerance_on = on;
            let (out, pts) = run(&text, &m);
            let band = Band::new(pts, d);
            let filter = cornerplan::compensate::Butterworth::for_machine(&m, &out.shaping);
            let (first, rows) =
                super::oracle::render(&out.plan, &out.shaping, filter.as_ref(), m.sample_period_s);
            assert_eq!(first, out.trajectory.first_index);
            let extra = (2.0 / m.sample_period_s) as usize;
            let mut response: Vec<[f64; 3]> = rows.clone();
            response.resize(rows.len() + extra, *rows.last().unwrap());
            for (a, axis) in m.axes.as_array().into_iter().enumerate() {
                let Some(axis) = axis else { continue };
                let model = AxisModel::new(axis.f0_hz, axis.zeta, m.sample_period_s);
                let u: Vec<f64> = rows.iter().map(|r| r[a]).collect();
                for (r, y) in response.iter_mut().zip(model.simulate(&u, extra).position) {
                    r[a] = y;
                }
            }
            let worst =
                |rows: &[[f64; 3]]| rows.iter().map(|p| band.distance(*p)).fold(0.0, f64::max);
            let (command, machine) = (worst(&rows), worst(&response));
            let report = pipeline::report(&out, name, &m);
            let t = &report.totals;
            cycle[k] = t.cycle_time_programmed_s;
            eprintln!(
                "{name} {on:?}: command {command:.5} mm, response {machine:.5} mm (reported \
                 {:.5} / {:.5}), {} passes, cycle {:.3} s, {} warnings",
                t.max_measured_deviation_mm.unwrap(),
                t.max_response_deviation_mm.unwrap(),
                t.tolerance_passes,
                t.cycle_time_programmed_s,
                t.warnings
            );
            assert_eq!(t.tolerance_on, Some(on));
            // The search's local measure is an upper bound of the distance to the whole
            // polyline, for the command and the response alike.
            assert!(machine <= t.max_response_deviation_mm.unwrap() + SLACK_MM);
            assert!(command <= t.max_measured_deviation_mm.unwrap() + SLACK_MM);
            assert!(report
                .junctions
                .iter()
                .all(|j| j.response_deviation_mm.is_some()));
            match on {
                ToleranceOn::Command => {
                    assert!(
                        machine > d,
                        "{name}: the response holds already ({machine})"
                    )
                }
                ToleranceOn::Machine => {
                    assert!(machine <= d + SLACK_MM, "{name}: response {machine} mm out")
                }
            }
            let warned: Vec<usize> = out
                .warnings
                .iter()
                .filter(|w| w.message.contains("not held"))
                .map(|w| w.line)
                .collect();
            if warned.is_empty() {
                assert!(command <= d + SLACK_MM, "{name}: command {command} mm out");
            } else {
                // Only at the pass limit, only by a fraction of a µm, every such junction named.
                assert_eq!(name, "random.nc");
                assert_eq!(t.tolerance_passes, tolerance_mm::MAX_PASSES);
                assert!(command <= d + 5e-4, "{name}: command {command} mm out");
                let info = out.tolerance.as_ref().unwrap();
                for (j, &c) in info.measured_mm.iter().enumerate() {
                    if c > d {
                        assert!(warned.contains(&out.plan.path.junctions[j].line), "{j}");
                    }
                }
            }
        }
        eprintln!(
            "{name}: cycle {:.3} s on the command, {:.3} s on the machine (+{:.2} %)",
            cycle[0],
            cycle[1],
            100.0 * (cycle[1] / cycle[0] - 1.0)
        );
    }
}

/// `tolerance_on` in the machine file and `--tolerance-on` on the command line: the flag
/// wins; `machine` without any axis dynamics is refused, naming the flag.
#[test]
fn tolerance_on_flag_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let star = star.to_str().unwrap();
    let file = dir.path().join("m.json");
    std::fs::write(
        &file,
        r#"{"tolerance_on": "machine", "tolerance_mm": 0.05}"#,
    )
    .unwrap();
    let on = |args: &[&str]| -> serde_json::Value {
        let mut a = vec![star, "-o", "s.csv", "--report", "r.json"];
        a.extend_from_slice(args);
        let out = super::cli::cornerplan(dir.path(), &a);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let r: serde_json::Value = serde_json::from_str(&read(&dir.path().join("r.json"))).unwrap();
        r["totals"]["tolerance_on"].clone()
    };
    let m = file.to_str().unwrap();
    assert_eq!(on(&["--machine", m]), "machine");
    assert_eq!(
        on(&["--machine", m, "--tolerance-on", "command"]),
        "command"
    );
    assert_eq!(
        on(&["--tolerance-mm", "0.05", "--tolerance-on", "machine"]),
        "machine"
    );
    // Eq. 17 mode: nothing is held in mm, the field is null.
    assert_eq!(on(&["--tolerance-on", "machine"]), serde_json::Value::Null);
    let bare = dir.path().join("bare.json");
    std::fs::write(&bare, r#"{"axes": {"x": null, "y": null}}"#).unwrap();
    let out = super::cli::cornerplan(
        dir.path(),
        &[
            star,
            "--machine",
            bare.to_str().unwrap(),
            "--tolerance-on",
            "machine",
            "-o",
            "u.csv",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--tolerance-on machine") && err.contains("dynamics"),
        "{err}"
    );
    assert!(!dir.path().join("u.csv").exists());
}
