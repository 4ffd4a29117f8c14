//! Batch mode through the real binary: folders and several files, the mirrored layout,
//! one bad file among good ones, the summary, and output independent of `--jobs`.

use super::cli::cornerplan;
use super::common::{random_path, root, shipped_path};
use super::hostile::{describe, tree};
use std::path::Path;

fn corpus_dir() -> Option<std::path::PathBuf> {
    let dir = root().join("../shared/corpus");
    dir.is_dir().then_some(dir)
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// A small folder: the shipped paths, random walks in subfolders, a note that is skipped.
fn small_tree(dir: &Path) {
    for name in ["star.nc", "mu.nc", "pi.nc"] {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::copy(shipped_path(name), dir.join(name)).unwrap();
    }
    write(&dir.join("walks/a.ngc"), &random_path(3, 300, 70.0));
    write(&dir.join("walks/deep/b.gcode"), &random_path(4, 200, 30.0));
    write(&dir.join("walks/README.txt"), "not G-code\n");
}

/// The acceptance test: a batch over the corpus folder with one deliberately
/// broken file completes the rest, exits 1, and names the broken file and line. Without
/// the corpus, the same over generated files.
#[test]
fn one_broken_file_does_not_stop_the_batch() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    let mut expect_ok: Vec<String> = Vec::new();
    let mut expect_failed: Vec<String> = vec!["sub/broken.nc".into()];
    if let Some(corpus) = corpus_dir() {
        for e in std::fs::read_dir(&corpus).unwrap() {
            let p = e.unwrap().path();
            if cornerplan::batch::is_gcode(&p) {
                std::fs::create_dir_all(&input).unwrap();
                std::fs::copy(&p, input.join(p.file_name().unwrap())).unwrap();
            }
        }
        for (name, ok) in super::corpus::OUTCOMES {
            if *ok {
                expect_ok.push(name.to_string());
            } else {
                expect_failed.push(name.to_string());
            }
        }
    } else {
        small_tree(&input);
        expect_ok.extend(
            [
                "star.nc",
                "mu.nc",
                "pi.nc",
                "walks/a.ngc",
                "walks/deep/b.gcode",
            ]
            .map(String::from),
        );
    }
    write(
        &input.join("sub/broken.nc"),
        "G21 G90\nG1 F600 X1\nG1 X2 Y1.2.3\nG1 X5\n",
    );
    let args = [
        "in",
        "-o",
        "out",
        "--summary",
        "summary.json",
        "--report",
        "reports",
        "-j",
        "2",
    ];
    let out = cornerplan(dir.path(), &args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    assert!(!stderr.contains("panicked"), "{stderr}");
    // The broken file is named with its line and column, on stderr and in the table.
    let broken = Path::new("in").join("sub/broken.nc").display().to_string();
    let at = format!("{broken}:3:7:");
    assert!(stderr.contains(&at), "want {at} in\n{stderr}");
    let row = stdout
        .lines()
        .find(|l| l.starts_with(&broken))
        .unwrap_or_else(|| panic!("no row for {broken} in\n{stdout}"));
    assert!(row.contains("FAILED") && row.contains(&at), "{row}");
    let n = expect_ok.len() + expect_failed.len();
    assert!(
        stdout.ends_with(&format!(
            "{n} files: {} ok, {} failed\n",
            expect_ok.len(),
            expect_failed.len()
        )),
        "{stdout}"
    );
    // Every good file has its output and report at the mirrored place; the failed ones none.
    let outputs = tree(&dir.path().join("out"));
    for name in &expect_ok {
        let csv = Path::new(name).with_extension("csv").display().to_string();
        assert!(outputs.contains(&csv), "{csv} missing from {outputs:?}");
        let json = Path::new(name).with_extension("json");
        assert!(dir.path().join("reports").join(json).is_file());
    }
    let written: Vec<&String> = outputs.iter().filter(|f| !f.ends_with('/')).collect();
    assert_eq!(
        written.len(),
        expect_ok.len(),
        "only good files: {outputs:?}"
    );
    assert!(outputs.iter().all(|f| !f.contains(".tmp")));
    // The summary file holds every file, in order.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["files"], n);
    assert_eq!(summary["failed"], expect_failed.len());
    let rows = summary["rows"].as_array().unwrap();
    let files: Vec<&str> = rows.iter().map(|r| r["file"].as_str().unwrap()).collect();
    let mut sorted = files.clone();
    sorted.sort();
    assert_eq!(files, sorted, "rows follow the sorted walk");
    for r in rows {
        let ok = r["status"] == "ok";
        assert_eq!(r["blocks"].is_null(), !ok, "{r}");
        assert_eq!(r["error"].is_null(), ok, "{r}");
        if ok {
            assert!(r["samples"].as_u64().unwrap() > 0);
            assert!(r["cycle_time_s"].as_f64().unwrap() > 0.0);
        }
    }
}

/// The same folder planned with one worker and with two gives byte-identical outputs,
/// reports and summaries.
#[test]
fn output_is_identical_whatever_the_number_of_jobs() {
    let dir = tempfile::tempdir().unwrap();
    small_tree(&dir.path().join("in"));
    let mut stdouts = Vec::new();
    for jobs in ["1", "2"] {
        let o = format!("out{jobs}");
        let r = format!("rep{jobs}");
        let s = format!("sum{jobs}.csv");
        let args = [
            "in",
            "-o",
            &o,
            "--report",
            &r,
            "--summary",
            &s,
            "--jobs",
            jobs,
        ];
        let out = cornerplan(dir.path(), &args);
        assert!(out.status.success(), "{}", describe(&args, &out));
        stdouts.push(out.stdout);
    }
    assert_eq!(stdouts[0], stdouts[1], "the summary table");
    for (a, b) in [("out1", "out2"), ("rep1", "rep2")] {
        let (ta, tb) = (tree(&dir.path().join(a)), tree(&dir.path().join(b)));
        assert_eq!(ta, tb);
        assert!(ta.len() >= 5 + 2, "{ta:?}");
        for f in ta.iter().filter(|f| !f.ends_with('/')) {
            let x = std::fs::read(dir.path().join(a).join(f)).unwrap();
            let y = std::fs::read(dir.path().join(b).join(f)).unwrap();
            assert!(x == y, "{f} differs between --jobs 1 and 2");
        }
    }
    let s1 = std::fs::read(dir.path().join("sum1.csv")).unwrap();
    assert_eq!(s1, std::fs::read(dir.path().join("sum2.csv")).unwrap());
    // The layout is mirrored, extensions replaced, the note skipped.
    assert_eq!(
        tree(&dir.path().join("out1")),
        [
            "mu.csv",
            "pi.csv",
            "star.csv",
            "walks/",
            "walks/a.csv",
            "walks/deep/",
            "walks/deep/b.csv"
        ]
    );
    // And each batch output is the one single mode writes.
    let single = cornerplan(dir.path(), &["in/walks/a.ngc", "-o", "-"]);
    assert!(single.status.success());
    assert!(single.stdout == std::fs::read(dir.path().join("out1/walks/a.csv")).unwrap());
}

/// Several given files go to OUTDIR/<name>.csv; two inputs with one output name are a
/// usage error, and so is a folder with no G-code in it.
#[test]
fn given_files_and_name_clashes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(&d.join("x/a.nc"), "G1 F600 X5\n");
    write(&d.join("y/a.ngc"), "G1 F600 Y5\n");
    write(&d.join("y/c.nc"), "G1 F600 Y5 X1\n");
    write(&d.join("empty/notes.txt"), "\n");
    let out = cornerplan(d, &["x/a.nc", "y/c.nc", "-o", "o", "--summary", "s.csv"]);
    assert!(out.status.success(), "{}", describe(&[], &out));
    assert_eq!(tree(&d.join("o")), ["a.csv", "c.csv"]);
    let s = std::fs::read_to_string(d.join("s.csv")).unwrap();
    assert!(s.starts_with("file,status,blocks,samples,cycle_time_s,max_delta_mm2,warnings,error\n"));
    assert_eq!(s.lines().count(), 3);

    for (args, want) in [
        (vec!["x", "y", "-o", "o2"], "would both be written to a.csv"),
        (
            vec!["x/a.nc", "y/a.ngc", "-o", "o2"],
            "would both be written to a.csv",
        ),
        (
            vec!["x/a.nc", "x/a.nc", "-o", "o2"],
            "would both be written",
        ),
        (vec!["empty", "-o", "o2"], "no G-code files"),
    ] {
        let out = cornerplan(d, &args);
        assert_eq!(out.status.code(), Some(2), "{}", describe(&args, &out));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "want {want:?} in {err}");
        assert!(!d.join("o2").exists(), "a refused run writes nothing");
    }
    // A missing input in a batch is one failed file, not the end of the run.
    let out = cornerplan(d, &["x/a.nc", "nope.nc", "-o", "o3"]);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&[], &out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("nope.nc") && stdout.contains("cannot read"),
        "{stdout}"
    );
    assert_eq!(tree(&d.join("o3")), ["a.csv"]);
}

/// Warnings go to stderr prefixed by the file name; --quiet drops them; --summary-format
/// overrides the extension.
#[test]
fn warnings_are_prefixed_and_quiet_drops_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(&d.join("in/fast.nc"), "G21\nG1 F99999 X10\nG1 X20 Y3\n");
    write(&d.join("in/slow.nc"), "G21\nG1 F600 X10\n");
    let out = cornerplan(d, &["in", "-o", "o"]);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let fast = Path::new("in").join("fast.nc").display().to_string();
    assert!(
        err.contains(&format!("{fast}:2: warning: feed 99999 mm/min")),
        "{err}"
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.lines().next().unwrap().starts_with("file"), "{table}");
    let out = cornerplan(
        d,
        &[
            "in",
            "-o",
            "o",
            "-q",
            "--summary",
            "s.txt",
            "--summary-format",
            "json",
        ],
    );
    assert!(out.status.success());
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.txt")).unwrap()).unwrap();
    assert_eq!(v["rows"][0]["warnings"], 1);
    assert_eq!(v["rows"][1]["warnings"], 0);
}

/// --arc-tolerance reaches the parser: a tighter tolerance cuts more chords; a
/// non-positive one is a usage error. --ignore-extra-axes turns the error into a warning.
#[test]
fn arc_tolerance_and_extra_axes_flags() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(
        &d.join("arc.nc"),
        "G21 G17 G90\nG1 F3000 X10\nG3 X10 Y0 I-10 J0\n",
    );
    write(&d.join("rot.nc"), "G21\nG1 F600 X10 A90\nX20 A180\n");
    let blocks = |tol: &str| -> u64 {
        let out = cornerplan(
            d,
            &[
                "arc.nc",
                "-o",
                "a.csv",
                "--arc-tolerance",
                tol,
                "--summary",
                "s.json",
            ],
        );
        assert!(out.status.success(), "{}", describe(&[], &out));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
        v["rows"][0]["blocks"].as_u64().unwrap()
    };
    // A full circle of R = 10 in chords of sagitta ≤ tol: n = ⌈π/acos(1 − tol/R)⌉, plus the G1.
    let chords = |tol: f64| (std::f64::consts::PI / (1.0 - tol / 10.0).acos()).ceil() as u64;
    assert_eq!(blocks("0.001"), 1 + chords(0.001));
    assert_eq!(blocks("0.1"), 1 + chords(0.1));
    for bad in ["0", "-0.1", "nan"] {
        let out = cornerplan(d, &["arc.nc", "-o", "a.csv", "--arc-tolerance", bad]);
        assert_eq!(out.status.code(), Some(2), "{bad}");
    }
    let out = cornerplan(d, &["rot.nc", "-o", "r.csv"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("rot.nc:2:13: unsupported word A90"),
        "{err}"
    );
    assert!(!d.join("r.csv").exists());
    let out = cornerplan(d, &["rot.nc", "-o", "r.csv", "--ignore-extra-axes"]);
    assert!(out.status.success(), "{}", describe(&[], &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rot.nc:2: warning: A words"), "{err}");
    let csv = std::fs::read_to_string(d.join("r.csv")).unwrap();
    assert!(csv.trim_end().ends_with(",20.000000,0.000000"));
}

/// Without `--report` each file of a batch streams; with it, each is planned in memory.
/// Both give the same outputs and the same summary (its cycle time and max δ̂ to the last
/// bit), on programs with several runs of motion (a dwell, an M0, a plunge), one whose Z
/// first moves after the streaming's first look, and one with a `G64 P` (in memory
/// either way).
#[test]
fn streamed_batch_matches_the_in_memory_batch() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    small_tree(&input);
    let walk = random_path(21, 600, 40.0);
    let runs = walk
        .replacen("G1 X", "G4 P0.25\nG1 X", 40)
        .replacen("G4 P0.25", "M0", 3)
        .replace("M2\n", "G1 Z-1\nG1 X0 Y0\nG4 P0.5\nM2\n");
    write(&input.join("runs.nc"), &runs);
    let long = random_path(22, 25_000, 4.0);
    write(
        &input.join("late_z.nc"),
        &long.replace("M2\n", "G1 Z-1\nG1 X0 Y0\nM2\n"),
    );
    write(
        &input.join("g64.nc"),
        &random_path(23, 300, 30.0).replacen("G1 X", "G64 P0.05\nG1 X", 1),
    );
    let summary = |out: &str, report: bool| {
        let mut args = vec!["in", "-o", out, "--summary"];
        let name = format!("{out}.json");
        args.push(&name);
        let rdir = format!("{out}_reports");
        if report {
            args.extend(["--report", &rdir]);
        }
        let o = cornerplan(dir.path(), &args);
        assert!(o.status.success(), "{}", describe(&args, &o));
        std::fs::read_to_string(dir.path().join(&name)).unwrap()
    };
    let (streamed, in_memory) = (summary("a", false), summary("b", true));
    assert_eq!(streamed, in_memory);
    let v: serde_json::Value = serde_json::from_str(&streamed).unwrap();
    assert_eq!(v["rows"].as_array().unwrap().len(), 8);
    let files = tree(&dir.path().join("a"));
    assert_eq!(files.iter().filter(|f| f.ends_with(".csv")).count(), 8);
    for rel in files.iter().filter(|f| !f.ends_with('/')) {
        let a = std::fs::read(dir.path().join("a").join(rel)).unwrap();
        let b = std::fs::read(dir.path().join("b").join(rel)).unwrap();
        assert!(a == b, "{rel}: streamed and in-memory outputs differ");
    }
}
