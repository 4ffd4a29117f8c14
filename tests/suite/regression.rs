//! The paper's paths: golden summaries (bless with `CORNERPLAN_BLESS=1 cargo test
//! regression`) and the invariants that hold across the 12 cases (issue 3).

use cornerplan::machine::{Machine, ShaperKind, ShaperMode};
use cornerplan::parse::ParseOptions;
use cornerplan::pipeline::{self, Output};
use cornerplan::regress::{cases, compare, summarize, Case, Summary};
use std::collections::HashMap;
use std::path::PathBuf;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn blessing() -> bool {
    std::env::var_os("CORNERPLAN_BLESS").is_some() && std::env::var_os("CI").is_none()
}

fn all_runs() -> HashMap<String, (Case, Output)> {
    cases()
        .into_iter()
        .map(|c| (c.name(), (c, c.run())))
        .collect()
}

/// Each case against its golden file; a readable diff when anything moved.
#[test]
fn golden_summaries() {
    let dir = golden_dir();
    let mut failures = Vec::new();
    for case in cases() {
        let got = summarize(&case, &case.run());
        let file = dir.join(format!("{}.json", case.name()));
        if blessing() {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&file, serde_json::to_string_pretty(&got).unwrap() + "\n").unwrap();
            continue;
        }
        let Ok(text) = std::fs::read_to_string(&file) else {
            failures.push(format!(
                "{}: no golden file {}; bless with CORNERPLAN_BLESS=1 cargo test regression",
                case.name(),
                file.display()
            ));
            continue;
        };
        let golden: Summary = serde_json::from_str(&text).expect("golden parses");
        let diff = compare(&golden, &got);
        if !diff.is_empty() {
            failures.push(format!("{}:\n  {}", case.name(), diff.join("\n  ")));
        }
    }
    assert!(
        failures.is_empty(),
        "regression differs from the goldens (after an intended change: CORNERPLAN_BLESS=1 cargo test regression):\n{}",
        failures.join("\n")
    );
}

/// Every δ̂ ≤ tolerance; the output ends on the path's end point.
#[test]
fn every_case_holds_its_tolerance_and_ends_on_the_end_point() {
    for (name, (case, out)) in all_runs() {
        assert!(out.warnings.is_empty(), "{name}: {:?}", out.warnings);
        for (j, jp) in out.plan.junctions.iter().enumerate() {
            assert!(
                jp.delta_mm2 <= case.tolerance_mm2,
                "{name} junction {j}: {}",
                jp.delta_mm2
            );
        }
        let end = out.plan.path.blocks.last().unwrap().end_mm;
        assert_eq!(*out.trajectory.rows.last().unwrap(), end, "{name}");
    }
}

/// At tolerance 3 no junction is faster than at 10, and every junction whose δ̂ at 10
/// exceeds 3 is slower (on the star in common mode that is every corner).
#[test]
fn tighter_tolerance_is_never_faster() {
    let runs = all_runs();
    for (path, _) in cornerplan::regress::PATHS {
        for mode in ["per-axis", "common"] {
            let (_, loose) = &runs[&format!("{path}-tol10-{mode}")];
            let (_, tight) = &runs[&format!("{path}-tol3-{mode}")];
            let mut slower = 0;
            for (j, (a, b)) in loose
                .plan
                .junctions
                .iter()
                .zip(&tight.plan.junctions)
                .enumerate()
            {
                assert!(
                    b.speed <= a.speed,
                    "{path} {mode} junction {j}: {} at 3 > {} at 10",
                    b.speed,
                    a.speed
                );
                if a.delta_mm2 > 3.0 {
                    assert!(
                        b.speed < a.speed,
                        "{path} {mode} junction {j}: δ̂ {} at 10 but not slower",
                        a.delta_mm2
                    );
                    slower += 1;
                }
            }
            if path == "star" && mode == "common" {
                // the 10 corners of the star, less the start vertex which is a stop
                assert_eq!(slower, 9, "every star corner binds at 3 in common mode");
            }
        }
    }
}

/// DESIGN.md's scale for the star: per-axis δ̂ at k = 1 is 1.7–4.6 mm² (3 binds at five
/// corners, 10 at none); common mode 9.9–10.9 mm² (10 binds at about six of nine).
#[test]
fn star_deviation_scale_matches_design() {
    let runs = all_runs();
    let (_, per_axis) = &runs["star-tol10-per-axis"];
    let corners: Vec<f64> = (2..11)
        .map(|j| per_axis.plan.junctions[j].delta_mm2)
        .collect();
    assert!(
        corners.iter().all(|&d| (1.6..=4.7).contains(&d)),
        "{corners:?}"
    );
    assert!(per_axis.plan.junctions.iter().all(|j| j.k == 1.0));
    let (_, tight) = &runs["star-tol3-per-axis"];
    let bound = tight.plan.junctions.iter().filter(|j| j.k < 1.0).count();
    assert_eq!(bound, 5, "3 mm² binds at five corners");
    // common mode at k = 1: re-plan with a tolerance that binds nowhere
    let mut m = Machine::paper();
    m.shaper_mode = ShaperMode::Common;
    m.tolerance_mm2 = 1e9;
    let text = cornerplan::regress::PATHS[0].1;
    let free = pipeline::run(text.as_bytes(), "star", &m, &ParseOptions::default()).unwrap();
    let corners: Vec<f64> = (2..11).map(|j| free.plan.junctions[j].delta_mm2).collect();
    assert!(
        corners.iter().all(|&d| (9.8..=11.0).contains(&d)),
        "{corners:?}"
    );
    let (_, common) = &runs["star-tol10-common"];
    let bound = common.plan.junctions.iter().filter(|j| j.k < 1.0).count();
    assert!(
        (4..=8).contains(&bound),
        "10 mm² binds at about six of nine: {bound}"
    );
    let (_, common3) = &runs["star-tol3-common"];
    for j in 2..11 {
        let k = common3.plan.junctions[j].k;
        assert!(
            (0.3..=0.7).contains(&k),
            "k near 0.5 at 3 mm²: junction {j} k {k}"
        );
    }
}

/// At a tolerance that binds nowhere, `--shaper none` and ZVD runs share the same junction
/// speeds, on every path and mode.
#[test]
fn unbound_tolerance_shares_the_unshaped_speeds() {
    for case in cases() {
        let mut m = case.machine();
        m.tolerance_mm2 = 1e9;
        let mut none = m.clone();
        none.shaper = ShaperKind::None;
        let opts = ParseOptions::default();
        let a = pipeline::run(case.source().as_bytes(), case.path, &m, &opts).unwrap();
        let b = pipeline::run(case.source().as_bytes(), case.path, &none, &opts).unwrap();
        assert!(a.plan.speeds == b.plan.speeds, "{}", case.name());
    }
}

/// A deliberate change to c or the k step moves the goldens (the suite can fail).
#[test]
fn a_change_to_c_or_the_k_step_is_caught() {
    let case = cases()
        .into_iter()
        .find(|c| c.name() == "star-tol3-common")
        .unwrap();
    let golden = summarize(&case, &case.run());
    for change in [
        |m: &mut Machine| m.eta_c = 3.2,
        |m: &mut Machine| m.k_step = 0.04,
    ] {
        let mut m = case.machine();
        change(&mut m);
        let out = pipeline::run(
            case.source().as_bytes(),
            case.path,
            &m,
            &ParseOptions::default(),
        )
        .unwrap();
        let diff = compare(&golden, &summarize(&case, &out));
        assert!(!diff.is_empty());
        assert!(
            diff.iter().any(|l| l.contains("junction speeds differ")),
            "{diff:?}"
        );
    }
}

#[allow(dead_code)]
#[path = "../../examples/make_paths.rs"]
mod make_paths;

/// data/paths/ is what examples/make_paths.rs generates, byte for byte.
#[test]
fn shipped_paths_are_regenerated_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let stats = make_paths::write_all(dir.path());
    assert_eq!(stats.len(), 5);
    for name in ["star.nc", "pi.nc", "mu.nc", "spiral.nc", "random.nc"] {
        let want = std::fs::read(
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("data/paths")
                .join(name),
        )
        .unwrap();
        let got = std::fs::read(dir.path().join(name)).unwrap_or_default();
        assert!(got == want, "{name} differs from what make_paths writes");
    }
}

#[allow(dead_code)]
#[path = "../../examples/paper_figures.rs"]
mod paper_figures;

/// The figures example writes every figure's data, and the distortion it writes shrinks
/// with compensation (Fig. 18–21).
#[test]
fn paper_figures_writes_every_figure() {
    let dir = tempfile::tempdir().unwrap();
    let files = paper_figures::write_figures(dir.path());
    assert_eq!(files.len(), 15);
    for kind in ["trajectory", "closeup", "feed", "deviation", "distortion"] {
        for path in ["star", "pi", "mu"] {
            let f = dir.path().join(format!("{kind}_{path}.csv"));
            let text = std::fs::read_to_string(&f).unwrap();
            assert!(text.lines().count() > 5, "{} is nearly empty", f.display());
        }
    }
    for path in ["star", "pi", "mu"] {
        let text =
            std::fs::read_to_string(dir.path().join(format!("distortion_{path}.csv"))).unwrap();
        let mut sums: HashMap<String, (f64, usize)> = HashMap::new();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let (x, y): (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
            let e = sums.entry(f[0].to_string()).or_default();
            e.0 += x * x + y * y;
            e.1 += 1;
        }
        // total squared distortion: the compensated command is longer (lead-in and tail), so
        // a mean would flatter it
        let energy = |k: &str| sums[k].0;
        assert!(
            energy("compensated") < energy("uncompensated"),
            "{path}: {} vs {}",
            energy("compensated"),
            energy("uncompensated")
        );
    }
}
