//! The real binary, each test in its own temporary folder.

use super::common::{random_path, shipped_path};
use super::hostile::describe;
use std::path::Path;
use std::process::{Command, Output};

pub fn cornerplan(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_cornerplan"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("runs the binary");
    if std::env::var_os("CORNERPLAN_TEST_VERBOSE").is_some() {
        eprintln!(
            "$ cornerplan {}\nstatus {:?}\n--- stdout\n{}\n--- stderr\n{}",
            args.join(" "),
            out.status.code(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    out
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn plans_the_star_to_a_csv_that_ends_on_the_end_point() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let args = [
        star.to_str().unwrap(),
        "-o",
        "out.csv",
        "--report",
        "report.json",
    ];
    let out = cornerplan(dir.path(), &args);
    assert!(out.status.success(), "{}", describe(&args, &out));
    let csv = std::fs::read_to_string(dir.path().join("out.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,x,y"));
    let first = lines.next().unwrap();
    // The default (rest-exact) compensation has no lead-in: the first row is t = 0.
    assert!(
        first.starts_with("0.000000,"),
        "the first sample is at t = 0: {first}"
    );
    assert!(first.ends_with(",0.000000,0.000000"), "{first}");
    let last = csv.lines().last().unwrap();
    assert!(last.ends_with(",0.000000,50.000000"), "{last}");
    // t = n·T on a 1 ms grid with t = 0 present
    assert!(csv.lines().any(|l| l.starts_with("0.000000,")));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    let n_rows = csv.lines().count() - 1;
    assert_eq!(
        report["totals"]["samples"].as_u64().unwrap() as usize,
        n_rows
    );
    let j = &report["junctions"][3];
    for key in [
        "line",
        "q_deg",
        "eta",
        "k",
        "v1_mm_s",
        "v2_mm_s",
        "v3_mm_s",
        "speed_mm_s",
        "delta_mm2",
    ] {
        assert!(!j[key].is_null(), "junction field {key} missing: {j}");
    }
    assert_eq!(
        files_in(dir.path()),
        ["out.csv", "report.json"],
        "no temporary files are left"
    );
}

#[test]
fn dash_writes_standard_output() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let args = [
        star.to_str().unwrap(),
        "-o",
        "-",
        "--shaper",
        "none",
        "--precision",
        "3",
    ];
    let out = cornerplan(dir.path(), &args);
    assert!(out.status.success(), "{}", describe(&args, &out));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.starts_with("t,x,y\n0.000,0.000,0.000\n"),
        "{}",
        &text[..40]
    );
    assert!(text.trim_end().ends_with(",0.000,50.000"));
    assert!(files_in(dir.path()).is_empty());
}

/// Bad G-code exits 1, names file:line:column and the word, and writes no output file.
#[test]
fn bad_gcode_is_reported_with_its_position_and_leaves_no_file() {
    let cases = [
        ("G21 G90\nG1 F600 X1\nG1 X10 G41 Y5\n", 3, 8, "G41"),
        ("G21\nG1 F600\nX1.2.3 Y4\n", 3, 1, "X"),
        ("G21\n\nG1 F600 X\n", 3, 9, "X"),
        ("G1 F600 X1 Y2\nG2 X3 Y4 I1 J0 Q\n", 2, 16, "Q"),
    ];
    for (text, line, col, word) in cases {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("bad.nc"), text).unwrap();
        let args = ["bad.nc", "-o", "out.csv", "--report", "r.json"];
        let out = cornerplan(dir.path(), &args);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
        assert!(
            err.contains(&format!("bad.nc:{line}:{col}:")),
            "want bad.nc:{line}:{col}: in\n{err}"
        );
        assert!(err.contains(word), "the word {word} is named in\n{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(
            files_in(dir.path()),
            ["bad.nc"],
            "no output or temporary file is left"
        );
    }
}

#[test]
fn output_that_is_a_directory_or_in_a_missing_folder_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    for target in ["sub", "missing/out.csv"] {
        let args = [star.to_str().unwrap(), "-o", target];
        let out = cornerplan(dir.path(), &args);
        assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(target.split('/').next().unwrap()), "{err}");
    }
    assert_eq!(files_in(dir.path()), ["sub"]);
    assert!(files_in(&dir.path().join("sub")).is_empty());
}

#[test]
fn bad_machine_or_flags_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("data/machines/paper-2dof.json"),
    )
    .unwrap()
    .replace("\"zeta\": 0.081", "\"zeta\": 1.5");
    std::fs::write(dir.path().join("m.json"), text).unwrap();
    for args in [
        vec![star.to_str().unwrap(), "--machine", "m.json", "-o", "o.csv"],
        vec![star.to_str().unwrap(), "--tolerance=0", "-o", "o.csv"],
        vec![star.to_str().unwrap(), "--shaper", "zv9", "-o", "o.csv"],
        vec![
            star.to_str().unwrap(),
            "--machine",
            "nope.json",
            "-o",
            "o.csv",
        ],
    ] {
        let out = cornerplan(dir.path(), &args);
        assert_eq!(out.status.code(), Some(2), "{}", describe(&args, &out));
    }
    let out = cornerplan(
        dir.path(),
        &[star.to_str().unwrap(), "--machine", "m.json", "-o", "o.csv"],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("axes.y.zeta") && err.contains("1.5"), "{err}");
    assert!(!dir.path().join("o.csv").exists());
}

#[test]
fn shipped_machine_file_gives_the_same_output_as_the_embedded_one() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let machine = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/machines/paper-2dof.json");
    let a = cornerplan(dir.path(), &[star.to_str().unwrap(), "-o", "-"]);
    let b = cornerplan(
        dir.path(),
        &[
            star.to_str().unwrap(),
            "-o",
            "-",
            "--machine",
            machine.to_str().unwrap(),
        ],
    );
    assert!(a.status.success() && b.status.success());
    assert!(a.stdout == b.stdout);
}

/// `cornerplan check`: one line per case against the shipped goldens; with a folder of
/// the user's own goldens, bless then check, and a changed golden fails with a diff.
#[test]
fn check_runs_the_regression_set() {
    let dir = tempfile::tempdir().unwrap();
    let out = cornerplan(dir.path(), &["check"]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{}", describe(&["check"], &out));
    assert_eq!(
        text.lines().filter(|l| l.starts_with("ok ")).count(),
        12,
        "{text}"
    );

    let args = ["check", "--golden", "mine", "--bless"];
    let out = cornerplan(dir.path(), &args);
    assert!(out.status.success(), "{}", describe(&args, &out));
    assert_eq!(files_in(&dir.path().join("mine")).len(), 12);
    let file = dir.path().join("mine/star-tol3-common.json");
    let mut golden: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    golden["max_delta_mm2"] = serde_json::json!(2.5);
    std::fs::write(&file, golden.to_string()).unwrap();
    let out = cornerplan(dir.path(), &["check", "--golden", "mine"]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("FAIL    star-tol3-common") && text.contains("max_delta_mm2: golden 2.5"),
        "{text}"
    );
    assert_eq!(text.lines().filter(|l| l.starts_with("ok ")).count(), 11);
}

/// `cornerplan shapers` names the 2- and 3-hump EI designs that do not exist on an axis at
/// the configured tolerance, with the tolerance that would work (the README's
/// `--ei-tolerance` limits: at V 0.45, ei2 exists up to ζ 0.0641 and then V ≤ 0.4 up to ζ
/// 0.081; ei3 V ≤ 0.3 up to ζ 0.081), instead of leaving them out silently.
#[test]
fn shapers_lists_the_ei_designs_that_do_not_exist() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["shapers", "--ei-tolerance", "0.45"];
    let out = cornerplan(dir.path(), &args);
    assert!(out.status.success(), "{}", describe(&args, &out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let lines = |name: &str| -> Vec<&str> {
        text.lines()
            .filter(|l| l.starts_with(&format!("{name} ")))
            .collect()
    };
    // x (ζ 0.0641): ei2 designed, ei3 not; y (ζ 0.081): neither
    let ei2 = lines("ei2");
    assert_eq!(ei2.len(), 2, "{text}");
    assert!(!ei2[0].contains("none"), "{text}");
    assert!(
        ei2[1].contains("none for ζ = 0.081 at --ei-tolerance 0.45: it exists up to --ei-tolerance 0.4 at this ζ; see EI2_LIMITS"),
        "{text}"
    );
    let ei3 = lines("ei3");
    assert_eq!(ei3.len(), 2, "{text}");
    for (line, zeta) in ei3.iter().zip(["0.0641", "0.081"]) {
        assert!(
            line.contains(&format!("none for ζ = {zeta} at --ei-tolerance 0.45: it exists up to --ei-tolerance 0.3 at this ζ; see EI3_LIMITS")),
            "{text}"
        );
    }
    let args = ["shapers", "--ei-tolerance", "0.45", "--json"];
    let out = cornerplan(dir.path(), &args);
    assert!(out.status.success(), "{}", describe(&args, &out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names = |axis: usize, key: &str| -> Vec<String> {
        v["axes"][axis][key]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["shaper"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(names(0, "unavailable"), ["ei3"]);
    assert_eq!(names(1, "unavailable"), ["ei2", "ei3"]);
    assert!(names(0, "shapers").contains(&"ei2".to_string()));
    assert!(!names(1, "shapers").contains(&"ei2".to_string()));
    // at the default tolerance every design exists on the paper's axes
    let out = cornerplan(dir.path(), &["shapers", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for axis in 0..2 {
        assert_eq!(v["axes"][axis]["unavailable"].as_array().unwrap().len(), 0);
    }
}

/// `cornerplan shapers` lists every shaper for both axes; `--shaper` accepts each name and
/// refuses an unknown one with the list of names.
#[test]
fn shapers_table_and_every_shaper_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = cornerplan(dir.path(), &["shapers"]);
    assert!(out.status.success(), "{}", describe(&["shapers"], &out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    for name in [
        "zv ",
        "zvd ",
        "zvdd ",
        "zvddd ",
        "mzv ",
        "ei ",
        "ei2 ",
        "ei3 ",
        "zv-sampled",
        "zvd-sampled",
        "zvdd-sampled",
    ] {
        assert_eq!(
            text.lines().filter(|l| l.starts_with(name)).count(),
            2,
            "{name} in\n{text}"
        );
    }
    let out = cornerplan(dir.path(), &["shapers", "--plot", "charts"]);
    assert!(
        out.status.success(),
        "{}",
        describe(&["shapers", "--plot", "charts"], &out)
    );
    for axis in ["x", "y"] {
        let svg =
            std::fs::read_to_string(dir.path().join(format!("charts/shapers_{axis}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg")
                && svg.contains("zvd-sampled")
                && svg.contains("frequency (Hz)")
        );
    }
    let out = cornerplan(dir.path(), &["shapers", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["axes"].as_array().unwrap().len(), 2);
    let star = shipped_path("star.nc");
    for name in ["zv", "mzv", "ei", "ei3", "zvd-sampled", "none"] {
        let args = [star.to_str().unwrap(), "--shaper", name, "-o", "o.csv"];
        let out = cornerplan(dir.path(), &args);
        assert!(out.status.success(), "{}", describe(&args, &out));
    }
    let out = cornerplan(
        dir.path(),
        &[star.to_str().unwrap(), "--shaper", "zvx", "-o", "o.csv"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("zvdd-sampled"));
}

/// A single-file run streams unless something needs the whole plan; a corner tolerance in
/// mm (the flag or a G64 P in the program) runs in memory: either way the CSV and the
/// summary are the same with and without `--report` (which always runs in memory). A file output starts
/// streaming after a look at the program's first 20 000 commands: a Z move or a G64 P
/// after them makes it start again (with a z column, or in memory).
#[test]
fn streamed_and_in_memory_runs_write_the_same_rows() {
    let dir = tempfile::tempdir().unwrap();
    let star = shipped_path("star.nc");
    let text = std::fs::read_to_string(&star)
        .unwrap()
        .replacen("G1", "G64 P0.05\nG1", 1);
    std::fs::write(dir.path().join("g64.nc"), text).unwrap();
    let long = random_path(11, 25_000, 4.0);
    let late = |tail: &str| long.replace("M2\n", tail);
    std::fs::write(dir.path().join("late_z.nc"), late("G1 Z-1\nG1 X0 Y0\nM2\n")).unwrap();
    std::fs::write(
        dir.path().join("late_g64.nc"),
        late("G64 P0.05\nG1 X0 Y0\nM2\n"),
    )
    .unwrap();
    std::fs::write(dir.path().join("flat.nc"), random_path(12, 300, 30.0)).unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["late_z.nc"],
        vec!["late_g64.nc"],
        vec!["flat.nc"],
        vec![star.to_str().unwrap()],
        vec![star.to_str().unwrap(), "--tolerance-mm", "0.05"],
        vec!["g64.nc"],
        vec![
            star.to_str().unwrap(),
            "--shaper-mode",
            "common",
            "--tolerance",
            "3",
        ],
    ];
    for case in cases {
        let mut a = case.clone();
        a.extend(["-o", "a.csv", "--summary", "a.json"]);
        let mut b = case.clone();
        b.extend(["-o", "b.csv", "--report", "r.json", "--summary", "b.json"]);
        for args in [&a, &b] {
            let out = cornerplan(dir.path(), args);
            assert!(out.status.success(), "{}", describe(args, &out));
        }
        let (x, y) = (
            std::fs::read(dir.path().join("a.csv")).unwrap(),
            std::fs::read(dir.path().join("b.csv")).unwrap(),
        );
        assert!(x == y, "{case:?}: streamed and in-memory outputs differ");
        let summary = |name: &str| std::fs::read_to_string(dir.path().join(name)).unwrap();
        assert_eq!(
            summary("a.json"),
            summary("b.json"),
            "{case:?}: summaries differ"
        );
        let header = x.split(|&b| b == b'\n').next().unwrap();
        let want: &[u8] = if case[0] == "late_z.nc" {
            b"t,x,y,z"
        } else {
            b"t,x,y"
        };
        assert_eq!(header, want, "{case:?}");
    }
}
