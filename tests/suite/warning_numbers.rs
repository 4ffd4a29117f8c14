//! The numbers a warning names are the numbers the report lists (issue 14, item 7): the
//! pause of a stop that cannot hold its mm tolerance, the measured deviation and the
//! tolerance there, the δ̂ index of a junction Eq. 17 cannot regulate, and the G64 P value.
//! Every check parses the number out of the warning's text and finds it in the report's
//! `junctions[]` / `stops[]` for the warning's line, to the digits the warning prints.

use super::common::read;
use serde_json::Value;
use std::path::Path;

/// A plunge, a square, a retract, a rapid and a second plunge: safety pauses at the
/// plunges, retracts and G0↔G1 changes, and a tolerance far below what the shaper's
/// braking leaves at a stop, so every corner becomes a stop with a pause that still fails.
const PLUNGES: &str = "G21 G90 G17\nG1 Z-1 F300\nG1 X10 F3000\nG1 Y10\nG1 X0\nG1 Y0\n\
                       G0 Z5\nG0 X20\nG1 Z-1 F300\nG1 X30 Y5 F3000\nM2\n";

/// Feeds above the machine's maximum, then a program `G64 P`.
const G64: &str = "G21 G90 G17\nG1 X10 F999800\nG1 Y10\nG64 P0.02\nG1 X0 Y0 F2000\nG1 X5 Y-3\nM2\n";

/// Runs the binary on `text` with `flags` and returns the report and standard error.
fn plan(dir: &Path, text: &str, flags: &[&str]) -> (Value, String) {
    std::fs::write(dir.join("p.nc"), text).unwrap();
    let mut args = vec!["p.nc", "-o", "p.csv", "--report", "r.json"];
    args.extend_from_slice(flags);
    let out = super::cli::cornerplan(dir, &args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let report = serde_json::from_str(&read(&dir.join("r.json"))).unwrap();
    (report, stderr)
}

/// The number right after `before` in `message`, with the count of its decimals.
fn number_after(message: &str, before: &str) -> Option<(f64, usize)> {
    let rest = &message[message.find(before)? + before.len()..];
    let text: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.')
        .collect();
    let text = text.trim_end_matches('.');
    let decimals = text.split('.').nth(1).map_or(0, str::len);
    Some((text.parse().ok()?, decimals))
}

/// Whether `printed` (with `decimals` decimals) is `value` as the warning prints it.
fn prints_as(printed: (f64, usize), value: f64) -> bool {
    let (x, decimals) = printed;
    (x - value).abs() <= 0.5 * 10f64.powi(-(decimals as i32)) + 1e-12
}

/// The report's warnings (all of them: standard error counts the repeated ones).
fn warnings(report: &Value) -> Vec<(u64, String)> {
    report["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            (
                w["line"].as_u64().unwrap(),
                w["message"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// The report's junctions on G-code line `line`.
fn junctions_on(report: &Value, line: u64) -> Vec<&Value> {
    report["junctions"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|j| j["line"].as_u64() == Some(line))
        .collect()
}

/// Every warning shown on standard error is one of the report's, word for word.
fn shown_are_reported(stderr: &str, report: &Value) {
    let listed = warnings(report);
    for l in stderr.lines().filter(|l| !l.contains("more like it")) {
        let Some((head, message)) = l.split_once(": warning: ") else {
            continue;
        };
        let line: u64 = head.rsplit(':').next().unwrap().parse().unwrap();
        assert!(
            listed.iter().any(|(n, m)| *n == line && m == message),
            "shown but not in the report: {l}"
        );
    }
}

#[test]
fn the_pause_a_tolerance_warning_names_is_the_reported_pause() {
    // The paper's compensation overshoots every rest by microns, so at 0.5 µm the search
    // pauses at the square's corners, the plunges, the retract and the G0↔G1 changes; the
    // default (rest-exact) holds most of them, and its few warnings must match too.
    for (method, at_least) in [("paper", 7), ("rests", 0)] {
        pauses_named_are_reported(method, at_least);
    }
}

fn pauses_named_are_reported(method: &str, at_least: usize) {
    let dir = tempfile::tempdir().unwrap();
    let flags = ["--tolerance-mm", "0.0005", "--compensation", method];
    let (report, stderr) = plan(dir.path(), PLUNGES, &flags);
    shown_are_reported(&stderr, &report);
    let stops = report["stops"].as_array().unwrap();
    let mut named = 0;
    for (line, message) in warnings(&report) {
        let Some(pause) = number_after(&message, "with a pause of ") else {
            continue;
        };
        named += 1;
        let deviation = number_after(&message, "the written command is ").unwrap();
        let tolerance = number_after(&message, "corner tolerance ").unwrap();
        let here = junctions_on(&report, line);
        assert!(
            here.iter().any(|j| {
                prints_as(pause, j["pause_s"].as_f64().unwrap())
                    && prints_as(deviation, j["measured_deviation_mm"].as_f64().unwrap())
                    && prints_as(tolerance, j["tolerance_mm"].as_f64().unwrap())
            }),
            "line {line}: {message}\nreport: {here:?}"
        );
        assert!(
            stops.iter().any(|s| s["line"].as_u64() == Some(line)
                && prints_as(pause, s["pause_s"].as_f64().unwrap())),
            "line {line}: {message}\nstops: {stops:?}"
        );
    }
    assert!(
        named >= at_least,
        "{method}: {named} warnings name a pause:\n{stderr}"
    );
}

#[test]
fn delta_and_g64_numbers_are_the_reported_ones() {
    let dir = tempfile::tempdir().unwrap();
    let (report, stderr) = plan(dir.path(), G64, &["--tolerance", "0.0000001"]);
    shown_are_reported(&stderr, &report);
    let (mut deltas, mut g64) = (0, 0);
    for (line, message) in warnings(&report) {
        if let Some(delta) = number_after(&message, "corner deviation index ") {
            deltas += 1;
            assert!(
                junctions_on(&report, line)
                    .iter()
                    .any(|j| prints_as(delta, j["delta_mm2"].as_f64().unwrap())),
                "line {line}: {message}"
            );
            let tol = number_after(&message, "exceeds the tolerance ").unwrap();
            assert!(prints_as(tol, 1e-7), "{message}");
        }
        if let Some(p) = number_after(&message, "G64 P") {
            g64 += 1;
            assert!(
                junctions_on(&report, line)
                    .iter()
                    .all(|j| prints_as(p, j["tolerance_mm"].as_f64().unwrap())),
                "line {line}: {message}"
            );
        }
    }
    assert!(deltas >= 1 && g64 == 1, "{stderr}");

    // --tolerance-mm over the program's G64 P: the tolerance named is every junction's.
    let (report, stderr) = plan(dir.path(), G64, &["--tolerance-mm", "0.05"]);
    shown_are_reported(&stderr, &report);
    let (_, message) = warnings(&report)
        .into_iter()
        .find(|(_, m)| m.contains("overridden"))
        .expect("a G64 P overridden warning");
    let d = number_after(&message, "the corner tolerance is ").unwrap();
    for j in report["junctions"].as_array().unwrap() {
        assert!(prints_as(d, j["tolerance_mm"].as_f64().unwrap()), "{j}");
    }
    assert!(prints_as(
        d,
        report["totals"]["tolerance_mm"].as_f64().unwrap()
    ));
}
