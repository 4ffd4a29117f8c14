//! Machine settings and recordings as people write them (issue 14, items 2, 9, 10): flags
//! and machine-file values refused with the flag or field and a bound that works, partial
//! machine files, and `identify` on the CSV exports loggers write.

use super::cli::cornerplan;
use cornerplan::machine::{Machine, SAMPLE_BUDGET};
use std::f64::consts::PI;
use std::path::Path;

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The sample budget of the machine's rules is the in-memory pipeline's cap.
#[test]
fn the_sample_budget_is_the_in_memory_cap() {
    assert_eq!(
        SAMPLE_BUDGET,
        cornerplan::pipeline::MAX_IN_MEMORY_SAMPLES as f64
    );
}

/// Each absurd flag is refused (exit 2, no panic) by its own name with the bound, and the
/// bound printed is accepted.
#[test]
fn absurd_flags_are_refused_by_name_with_a_number_that_works() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "--sample-period",
            "0.01",
            "--sample-period 0.01: must be below 6.29 ms: axis y's resonance, f0 = 39.74 Hz",
            1e-3,
        ),
        (
            "--accel",
            "1e-6",
            "--accel 0.000001: must be at least 0.00200 mm/s²",
            1.0,
        ),
        (
            "--max-feed",
            "1e-6",
            "--max-feed 0.000001: must be at least 2e-5 mm/s",
            1.0,
        ),
    ];
    for (flag, value, want, unit) in cases {
        let out = cornerplan(dir.path(), &["shapers", flag, value]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(
            err.starts_with(&format!("cornerplan: {want}")),
            "{flag} {value}: {err}"
        );
        let words: Vec<&str> = want.split_whitespace().collect();
        let at = words
            .iter()
            .position(|w| *w == "below" || *w == "least")
            .unwrap();
        let shown: f64 = words[at + 1].parse().unwrap();
        let fixed = format!("{}", shown * unit);
        let ok = cornerplan(dir.path(), &["shapers", flag, &fixed]);
        assert_eq!(ok.status.code(), Some(0), "{flag} {fixed}: {}", stderr(&ok));
    }
    // far below a µs: refused by the sample period's name, whichever rule speaks first
    let out = cornerplan(dir.path(), &["shapers", "--sample-period", "1e-9"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).starts_with("cornerplan: --sample-period 0.000000001: must be at least"),
        "{}",
        stderr(&out)
    );
    let out = cornerplan(dir.path(), &["shapers", "--ei-tolerance", "0.9"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--ei-tolerance 0.9: must be between 0.001 and 0.45"),
        "{}",
        stderr(&out)
    );
    let out = cornerplan(dir.path(), &["shapers", "--start", "1e9,0,0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("out of range"), "{}", stderr(&out));
}

fn with_machine(dir: &Path, json: &str) -> std::process::Output {
    std::fs::write(dir.join("m.json"), json).unwrap();
    cornerplan(dir, &["shapers", "--machine", "m.json"])
}

/// Partial files, a BOM, type errors by path, syntax errors by place (once), absurd
/// values (f0 5e-324 was an assertion in compensate.rs; a cutoff of 1e-9 Hz), the rapid
/// warning.
#[test]
fn machine_files_as_people_write_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ok = with_machine(
        d,
        "\u{feff}{\"accel_mm_s2\": 500, \"axes\": {\"x\": {\"f0_hz\": 30}}}",
    );
    assert_eq!(ok.status.code(), Some(0), "{}", stderr(&ok));
    let out = with_machine(d, r#"{"axes": {"y": {"zeta": "0.05"}}}"#);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        stderr(&out).trim_end(),
        r#"cornerplan: in machine file m.json: axes.y.zeta: expected a number, found "0.05""#
    );
    let out = with_machine(d, "{\n  \"accel_mm_s2\": 300\n  \"k_step\": 0.1\n}");
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.starts_with("cornerplan: m.json:3:3: not valid JSON"),
        "{err}"
    );
    assert_eq!(err.matches('3').count(), 2, "the place once: {err}");
    for (json, field) in [
        (
            r#"{"axes": {"x": {"f0_hz": 5e-324}}}"#,
            "axes.x.f0_hz = 5e-324: must be at least",
        ),
        (
            r#"{"axes": {"x": {"f0_hz": 0.001}}}"#,
            "axes.x.f0_hz = 0.001: must be at least",
        ),
        (
            r#"{"compensation": {"cutoff_hz": 1e-9}}"#,
            "compensation.cutoff_hz = 0.000000001: must be at least 0.00575 Hz",
        ),
        (
            r#"{"axis_limits": {"x": {"max_speed_mm_s": 1e-9}}}"#,
            "axis_limits.x.max_speed_mm_s = 0.000000001: must be at least",
        ),
    ] {
        let out = with_machine(d, json);
        assert_eq!(out.status.code(), Some(2), "{json}: {}", stderr(&out));
        assert!(stderr(&out).contains(field), "{json}: {}", stderr(&out));
    }
    let out = with_machine(d, r#"{"rapid_mm_s": 250}"#);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(
        stderr(&out)
            .matches("warning: rapid_mm_s = 250 is above max_feed_mm_s")
            .count(),
        1,
        "{}",
        stderr(&out)
    );
    // the in-process check says the same as the file
    assert!(Machine::from_json(r#"{"rapid_mm_s": 250}"#).is_ok());
}

/// a(t) = 800·e^{−ζω0t}·cos(ωd·t + 0.7) (the closed-form free decay), at times `t`.
fn decay(f0: f64, zeta: f64, t: f64) -> f64 {
    let w0 = 2.0 * PI * f0;
    let wd = w0 * (1.0 - zeta * zeta).sqrt();
    800.0 * (-zeta * w0 * t).exp() * (wd * t + 0.7).cos()
}

fn identified(dir: &Path, args: &[&str]) -> (f64, f64, String) {
    let mut all = vec!["identify", "rec.csv", "--json"];
    all.extend_from_slice(args);
    let out = cornerplan(dir, &all);
    assert_eq!(out.status.code(), Some(0), "{args:?}: {}", stderr(&out));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    (
        j["f0_hz"].as_f64().unwrap(),
        j["zeta"].as_f64().unwrap(),
        stderr(&out),
    )
}

/// A `t;ax;ay;az` export in ms with decimal commas, the Y column chosen by name and by
/// index: the closed-form decay's f0 and ζ to 1e-3 (identify's bound on closed forms);
/// tab-separated without a header; the columns listed when several and none chosen; a
/// ms time column read as s warned about.
#[test]
fn identify_reads_the_exports_loggers_write() {
    let (f0, zeta) = (31.0, 0.05);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let n = 3000;
    let mut semi = String::from("t;ax;ay;az\n");
    let mut tab = String::new();
    for i in 0..n {
        let t = i as f64 * 1e-3;
        let a = decay(f0, zeta, t);
        semi += &format!("{:.3};{:.6};{:.9};{:.6}\n", t * 1e3, 0.3 * a, a, 0.0).replace('.', ",");
        tab += &format!("{t:.6}\t{a:.9}\n");
    }
    std::fs::write(d.join("rec.csv"), &semi).unwrap();
    for column in ["ay", "3"] {
        let (f, z, _) = identified(d, &["--column", column, "--time-unit", "ms"]);
        assert!((f / f0 - 1.0).abs() < 1e-3, "--column {column}: f0 {f}");
        assert!((z / zeta - 1.0).abs() < 1e-3, "--column {column}: ζ {z}");
    }
    let out = cornerplan(d, &["identify", "rec.csv", "--time-unit", "ms"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("4 columns (t, ax, ay, az); choose the acceleration with --column"),
        "{}",
        stderr(&out)
    );
    let out = cornerplan(d, &["identify", "rec.csv", "--column", "ay"]);
    assert!(
        stderr(&out).contains("pass --time-unit ms"),
        "{}",
        stderr(&out)
    );
    std::fs::write(d.join("rec.csv"), &tab).unwrap();
    let (f, z, _) = identified(d, &[]);
    assert!(
        (f / f0 - 1.0).abs() < 1e-3 && (z / zeta - 1.0).abs() < 1e-3,
        "tab: {f} {z}"
    );
}

/// Timestamps jittered by up to ±20 % of the interval (values taken at the jittered
/// times) are resampled with a note, and the decay's f0 and ζ come out within 0.5 % and
/// 2 %; a dropout (an interval of 2 medians) is refused, naming its line.
#[test]
fn identify_resamples_jittered_timestamps() {
    let (f0, zeta) = (23.9, 0.0641);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut rng = super::common::Rng(7);
    let mut csv = String::from("time_s,accel\n");
    for i in 0..3000 {
        let t = i as f64 * 1e-3
            + if i == 0 {
                0.0
            } else {
                rng.range(-0.2e-3, 0.2e-3)
            };
        csv += &format!("{t:.7},{:.9}\n", decay(f0, zeta, t));
    }
    std::fs::write(d.join("rec.csv"), &csv).unwrap();
    let (f, z, err) = identified(d, &[]);
    assert!(
        err.contains("note:") && err.contains("resampled by linear interpolation"),
        "{err}"
    );
    eprintln!(
        "jittered: f0 {f} ({:+.2e}), ζ {z} ({:+.2e})",
        f / f0 - 1.0,
        z / zeta - 1.0
    );
    assert!((f / f0 - 1.0).abs() < 5e-3, "f0 {f}");
    assert!((z / zeta - 1.0).abs() < 2e-2, "ζ {z}");
    let mut gap = String::new();
    for i in (0..3000).filter(|&i| i != 100) {
        gap += &format!(
            "{:.6},{:.9}\n",
            i as f64 * 1e-3,
            decay(f0, zeta, i as f64 * 1e-3)
        );
    }
    std::fs::write(d.join("rec.csv"), &gap).unwrap();
    let out = cornerplan(d, &["identify", "rec.csv"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("rec.csv:101: sample interval"),
        "{}",
        stderr(&out)
    );
}
