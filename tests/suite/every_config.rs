//! Every valid shaping works in every mode and through every sink (issue 11 item 4): each
//! shaper `cornerplan shapers` lists, and custom shapers of 1 and 40 impulses, per-axis and
//! common. The rows of the streaming and the in-memory runs are checked against the
//! reference evaluator; each CLI output (csv, halstreamer, npy, report, summary) is written
//! and read back.

use super::common::random_path;
use super::stream::compare;
use cornerplan::machine::{CustomShaper, Machine, ShaperKind, ShaperMode, ShaperSpec};
use cornerplan::shapers::ALL;
use std::path::Path;
use std::process::Command;

fn custom(impulses: usize) -> ShaperSpec {
    // Equal taps 2 ms apart: a moving average, the simplest valid train of any length.
    ShaperSpec::Custom {
        custom: CustomShaper {
            amplitudes: vec![1.0 / impulses as f64; impulses],
            times_s: (0..impulses).map(|i| i as f64 * 0.002).collect(),
        },
    }
}

/// The configurations: every named shaper, then the custom ones on X (Y keeps the
/// default), each per-axis and common.
fn machines() -> Vec<(String, Machine)> {
    let mut out = Vec::new();
    for mode in [ShaperMode::PerAxis, ShaperMode::Common] {
        for kind in ALL {
            let mut m = Machine::paper();
            m.shaper = kind;
            m.shaper_mode = mode;
            out.push((format!("{} {mode:?}", kind.name()), m));
        }
        for n in [1, 40] {
            let mut m = Machine::paper();
            m.shaper_mode = mode;
            m.axis_shapers.x = Some(custom(n));
            m.axis_shapers.y = Some(custom(n));
            out.push((format!("custom {n} {mode:?}"), m));
        }
    }
    out
}

#[test]
fn every_shaping_renders_like_the_oracle() {
    let text = random_path(71, 40, 60.0);
    for (name, m) in machines() {
        m.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        eprintln!("{name}");
        compare(&text, &m);
    }
}

fn run(bin: &str, args: &[&str], dir: &Path, what: &str) {
    let o = Command::new(bin)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{what}: cornerplan {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn csv_rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn every_shaping_through_every_sink() {
    let bin = env!("CARGO_BIN_EXE_cornerplan");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("p.nc"), random_path(72, 25, 60.0)).unwrap();
    for (name, m) in machines() {
        if m.shaper == ShaperKind::None && m.shaper_mode == ShaperMode::Common {
            continue; // the same as per-axis
        }
        std::fs::write(d.join("m.json"), serde_json::to_string(&m).unwrap()).unwrap();
        let base = ["p.nc", "--machine", "m.json"];
        let with = |extra: &[&'static str]| [&base[..], extra].concat();
        run(bin, &with(&["-o", "s.csv"]), d, &name);
        run(
            bin,
            &with(&["--format", "halstreamer", "-o", "s.hal"]),
            d,
            &name,
        );
        run(bin, &with(&["--format", "npy", "-o", "s.npy"]), d, &name);
        run(bin, &with(&["-o", "m.csv", "--report", "r.json"]), d, &name);
        run(
            bin,
            &with(&["-o", "u.csv", "--summary", "u.json"]),
            d,
            &name,
        );
        let streamed = csv_rows(&d.join("s.csv"));
        let in_memory = csv_rows(&d.join("m.csv"));
        assert!(streamed.len() > 100, "{name}: {} rows", streamed.len());
        assert_eq!(streamed.len(), in_memory.len(), "{name}");
        for (a, b) in streamed.iter().zip(&in_memory) {
            for (x, y) in a.iter().zip(b) {
                // both printed to the CSV's precision from rows within 1e-9 mm
                assert!((x - y).abs() < 2e-6, "{name}: {x} vs {y}");
            }
        }
        let hal = std::fs::read_to_string(d.join("s.hal")).unwrap();
        assert_eq!(hal.lines().count(), streamed.len(), "{name}");
        let npy = std::fs::read(d.join("s.npy")).unwrap();
        let header = cornerplan::write::NPY_HEADER_LEN;
        assert_eq!((npy.len() - header) / 24, streamed.len(), "{name}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("r.json")).unwrap()).unwrap();
        assert_eq!(
            report["totals"]["samples"].as_u64(),
            Some(streamed.len() as u64),
            "{name}: report {}",
            report
        );
        let summary = std::fs::read_to_string(d.join("u.json")).unwrap();
        assert!(summary.contains("p.nc"), "{name}: {summary}");
    }
}
