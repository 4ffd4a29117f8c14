//! The regression set of the paper's paths: {star, π, μ} × tolerance {10, 3} mm² ×
//! shaper mode {per-axis, common} on the paper's machine, each summarized into figures
//! that a golden file pins down (`cornerplan check`, and the test suite).

use crate::machine::{Machine, ShaperMode};
use crate::parse::ParseOptions;
use crate::pipeline::{self, Output};
use crate::write::moving_junction_speeds;
use serde::{Deserialize, Serialize};

/// The shipped test paths (data/paths/, made by examples/make_paths.rs).
pub const PATHS: [(&str, &str); 3] = [
    ("star", include_str!("../data/paths/star.nc")),
    ("pi", include_str!("../data/paths/pi.nc")),
    ("mu", include_str!("../data/paths/mu.nc")),
];

/// The blessed summaries shipped with the crate (tests/golden/), for `cornerplan check`.
pub const GOLDENS: [(&str, &str); 12] = [
    (
        "mu-tol10-common",
        include_str!("../tests/golden/mu-tol10-common.json"),
    ),
    (
        "mu-tol10-per-axis",
        include_str!("../tests/golden/mu-tol10-per-axis.json"),
    ),
    (
        "mu-tol3-common",
        include_str!("../tests/golden/mu-tol3-common.json"),
    ),
    (
        "mu-tol3-per-axis",
        include_str!("../tests/golden/mu-tol3-per-axis.json"),
    ),
    (
        "pi-tol10-common",
        include_str!("../tests/golden/pi-tol10-common.json"),
    ),
    (
        "pi-tol10-per-axis",
        include_str!("../tests/golden/pi-tol10-per-axis.json"),
    ),
    (
        "pi-tol3-common",
        include_str!("../tests/golden/pi-tol3-common.json"),
    ),
    (
        "pi-tol3-per-axis",
        include_str!("../tests/golden/pi-tol3-per-axis.json"),
    ),
    (
        "star-tol10-common",
        include_str!("../tests/golden/star-tol10-common.json"),
    ),
    (
        "star-tol10-per-axis",
        include_str!("../tests/golden/star-tol10-per-axis.json"),
    ),
    (
        "star-tol3-common",
        include_str!("../tests/golden/star-tol3-common.json"),
    ),
    (
        "star-tol3-per-axis",
        include_str!("../tests/golden/star-tol3-per-axis.json"),
    ),
];

/// One regression case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Case {
    pub path: &'static str,
    pub tolerance_mm2: f64,
    pub mode: ShaperMode,
}

impl Case {
    /// File-name-safe name, e.g. `star-tol10-per-axis`.
    pub fn name(&self) -> String {
        let mode = match self.mode {
            ShaperMode::PerAxis => "per-axis",
            ShaperMode::Common => "common",
        };
        format!("{}-tol{}-{}", self.path, self.tolerance_mm2, mode)
    }

    /// The paper's machine with this case's tolerance and mode.
    pub fn machine(&self) -> Machine {
        let mut m = Machine::paper();
        m.tolerance_mm2 = self.tolerance_mm2;
        m.shaper_mode = self.mode;
        m
    }

    /// The program text.
    pub fn source(&self) -> &'static str {
        PATHS
            .iter()
            .find(|(n, _)| *n == self.path)
            .map(|p| p.1)
            .expect("a shipped path")
    }

    /// Plans the case.
    pub fn run(&self) -> Output {
        pipeline::run(
            self.source().as_bytes(),
            self.path,
            &self.machine(),
            &ParseOptions::default(),
        )
        .expect("the shipped paths plan")
    }
}

/// The 12 cases.
pub fn cases() -> Vec<Case> {
    let mut v = Vec::new();
    for (path, _) in PATHS {
        for tolerance_mm2 in [10.0, 3.0] {
            for mode in [ShaperMode::PerAxis, ShaperMode::Common] {
                v.push(Case {
                    path,
                    tolerance_mm2,
                    mode,
                });
            }
        }
    }
    v
}

/// Every how many rows a sampled row is kept in the summary.
pub const ROW_STRIDE: usize = 250;

/// The figures a golden file pins down.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    pub case: String,
    pub cycle_time_programmed_s: f64,
    pub cycle_time_written_s: f64,
    pub samples: usize,
    pub first_sample_t_s: f64,
    pub junctions: usize,
    pub min_junction_speed_mm_s: f64,
    pub mean_junction_speed_mm_s: f64,
    pub max_junction_speed_mm_s: f64,
    pub max_delta_mm2: f64,
    pub regulation_passes: usize,
    pub end_mm: [f64; 3],
    /// Every junction's speed, mm/s.
    pub junction_speeds_mm_s: Vec<f64>,
    /// Every [`ROW_STRIDE`]-th row and the last: [index, x, y, z].
    pub sampled_rows: Vec<[f64; 4]>,
}

/// Summarizes a planned case.
pub fn summarize(case: &Case, out: &Output) -> Summary {
    let traj = &out.trajectory;
    let speeds = moving_junction_speeds(&out.plan);
    let mut sampled: Vec<[f64; 4]> = traj
        .rows
        .iter()
        .enumerate()
        .step_by(ROW_STRIDE)
        .map(|(i, r)| [i as f64, r[0], r[1], r[2]])
        .collect();
    let last = traj.rows.len() - 1;
    if last % ROW_STRIDE != 0 {
        let r = traj.rows[last];
        sampled.push([last as f64, r[0], r[1], r[2]]);
    }
    let run = traj.runs.last().expect("a run");
    Summary {
        case: case.name(),
        cycle_time_programmed_s: traj.time(run.offset) + run.motion_s,
        cycle_time_written_s: traj.written_s(),
        samples: traj.rows.len(),
        first_sample_t_s: traj.time(traj.first_index),
        junctions: out.plan.junctions.len(),
        min_junction_speed_mm_s: speeds.iter().copied().fold(f64::INFINITY, f64::min),
        mean_junction_speed_mm_s: speeds.iter().sum::<f64>() / speeds.len().max(1) as f64,
        max_junction_speed_mm_s: speeds.iter().copied().fold(0.0, f64::max),
        max_delta_mm2: out
            .plan
            .junctions
            .iter()
            .map(|j| j.delta_mm2)
            .fold(0.0, f64::max),
        regulation_passes: out.plan.passes,
        end_mm: *traj.rows.last().unwrap(),
        junction_speeds_mm_s: out.plan.speeds.clone(),
        sampled_rows: sampled,
    }
}

/// Relative tolerance of the comparison (and 1e-9 absolute, for values near zero).
pub const REL_TOL: f64 = 1e-9;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= REL_TOL * a.abs().max(b.abs()) + 1e-9
}

/// The differences between a golden summary and a new one, one readable line each
/// (empty when they agree).
pub fn compare(golden: &Summary, got: &Summary) -> Vec<String> {
    let mut d = Vec::new();
    let mut num = |name: &str, a: f64, b: f64| {
        if !close(a, b) {
            d.push(format!(
                "{name}: golden {a} now {b} (change {:+.3e})",
                b - a
            ));
        }
    };
    num(
        "cycle_time_programmed_s",
        golden.cycle_time_programmed_s,
        got.cycle_time_programmed_s,
    );
    num(
        "cycle_time_written_s",
        golden.cycle_time_written_s,
        got.cycle_time_written_s,
    );
    num("samples", golden.samples as f64, got.samples as f64);
    num(
        "first_sample_t_s",
        golden.first_sample_t_s,
        got.first_sample_t_s,
    );
    num("junctions", golden.junctions as f64, got.junctions as f64);
    num(
        "min_junction_speed_mm_s",
        golden.min_junction_speed_mm_s,
        got.min_junction_speed_mm_s,
    );
    num(
        "mean_junction_speed_mm_s",
        golden.mean_junction_speed_mm_s,
        got.mean_junction_speed_mm_s,
    );
    num(
        "max_junction_speed_mm_s",
        golden.max_junction_speed_mm_s,
        got.max_junction_speed_mm_s,
    );
    num("max_delta_mm2", golden.max_delta_mm2, got.max_delta_mm2);
    num(
        "regulation_passes",
        golden.regulation_passes as f64,
        got.regulation_passes as f64,
    );
    for a in 0..3 {
        num(&format!("end_mm[{a}]"), golden.end_mm[a], got.end_mm[a]);
    }
    if golden.junction_speeds_mm_s.len() != got.junction_speeds_mm_s.len() {
        d.push(format!(
            "junction_speeds_mm_s: golden has {} junctions, now {}",
            golden.junction_speeds_mm_s.len(),
            got.junction_speeds_mm_s.len()
        ));
    } else {
        let bad: Vec<String> = golden
            .junction_speeds_mm_s
            .iter()
            .zip(&got.junction_speeds_mm_s)
            .enumerate()
            .filter(|(_, (a, b))| !close(**a, **b))
            .map(|(j, (a, b))| format!("#{j} {a:.6}→{b:.6}"))
            .collect();
        if !bad.is_empty() {
            let shown: Vec<&str> = bad.iter().take(8).map(|s| s.as_str()).collect();
            d.push(format!(
                "junction speeds differ at {} junctions: {}",
                bad.len(),
                shown.join(", ")
            ));
        }
    }
    if golden.sampled_rows.len() != got.sampled_rows.len() {
        d.push(format!(
            "sampled_rows: golden {} rows, now {}",
            golden.sampled_rows.len(),
            got.sampled_rows.len()
        ));
    } else if let Some((g, n)) = golden
        .sampled_rows
        .iter()
        .zip(&got.sampled_rows)
        .find(|(g, n)| (0..4).any(|k| !close(g[k], n[k])))
    {
        d.push(format!(
            "sampled row {}: golden {:?} now {:?}",
            g[0],
            &g[1..],
            &n[1..]
        ));
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twelve_cases_with_distinct_names() {
        let names: std::collections::BTreeSet<String> = cases().iter().map(|c| c.name()).collect();
        assert_eq!(names.len(), 12);
        assert!(names.contains("pi-tol3-common"));
    }

    #[test]
    fn compare_names_what_changed() {
        let case = cases()[0];
        let out = case.run();
        let a = summarize(&case, &out);
        assert!(compare(&a, &a).is_empty());
        let mut b = a.clone();
        b.max_delta_mm2 *= 1.0 + 1e-6;
        b.junction_speeds_mm_s[3] += 0.5;
        let diff = compare(&a, &b);
        assert_eq!(diff.len(), 2, "{diff:?}");
        assert!(diff[0].starts_with("max_delta_mm2: golden"));
        assert!(diff[1].contains("#3"));
    }
}
