//! Malformed and hostile input (issue 5, item 5): every case ends in a clear message
//! (file:line:column and the word), never a panic, and leaves no file behind.

use super::cli::cornerplan;
use cornerplan::machine::Machine;
use cornerplan::parse::{parse, ParseOptions};
use cornerplan::pipeline;
use proptest::prelude::*;
use std::path::Path;
use std::process::Output;

pub fn describe(args: &[&str], out: &Output) -> String {
    format!(
        "cornerplan {}\nstatus {:?}\nstdout: {}\nstderr: {}",
        args.join(" "),
        out.status.code(),
        String::from_utf8_lossy(&out.stdout)
            .chars()
            .take(2000)
            .collect::<String>(),
        String::from_utf8_lossy(&out.stderr)
            .chars()
            .take(4000)
            .collect::<String>()
    )
}

/// Every file under `dir`, relative, sorted (temporary files included).
pub fn tree(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.push(format!("{}/", p.strip_prefix(root).unwrap().display()));
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

fn no_panic(text: &str) {
    assert!(
        !text.contains("panicked") && !text.contains("RUST_BACKTRACE"),
        "panic text in\n{text}"
    );
}

/// Bad programs: exit 1, the position and the word in the message, no output left.
#[test]
fn malformed_input_is_named_and_leaves_nothing() {
    let mb_number = format!("G1 F600 X1 Y{}\n", "1".repeat(1 << 20));
    let cases: Vec<(&str, Vec<u8>, &str, &str)> = vec![
        ("empty file", b"".to_vec(), "bad.nc: ", "no motion"),
        (
            "comments only",
            b"(header)\n; a comment\n\n".to_vec(),
            "bad.nc: ",
            "no motion",
        ),
        (
            "no motion",
            b"G21 G90\nM3 S1000\nG4 P1\nM5\nM2\n".to_vec(),
            "bad.nc: ",
            "no motion",
        ),
        (
            "zero-length path",
            b"G21\nG1 F600 X0 Y0\nX0\n".to_vec(),
            "bad.nc: ",
            "no motion",
        ),
        (
            "non-UTF-8 bytes",
            b"G1 F600 X1\nG1 X\xff\xfe2\n".to_vec(),
            "bad.nc:2:4:",
            "X",
        ),
        (
            "non-ASCII letter",
            "G1 F600 X1\nG1 X2 \u{e9}3\n".as_bytes().to_vec(),
            "bad.nc:2:7:",
            "\u{e9}",
        ),
        (
            "a 1 MB number",
            mb_number.into_bytes(),
            "bad.nc:1:12:",
            "number out of range",
        ),
        (
            "NaN",
            b"G1 F600 X1\nG1 Xnan Y1\n".to_vec(),
            "bad.nc:2:4:",
            "X",
        ),
        (
            "inf",
            b"G1 F600 X1\nG1 Y-inf\n".to_vec(),
            "bad.nc:2:4:",
            "Y",
        ),
        (
            "1e309",
            b"G1 F600 X1\nG1 X1e309\n".to_vec(),
            "bad.nc:2:6:",
            "no exponent",
        ),
        (
            "400 digits",
            format!("G1 F600 X1\nG1 X{}\n", "9".repeat(400)).into_bytes(),
            "bad.nc:2:4:",
            "number out of range",
        ),
        (
            "two dots",
            b"G1 F600 X1\nG1 X1.2.3\n".to_vec(),
            "bad.nc:2:4:",
            "X1.2.3",
        ),
        (
            "letter with no number",
            b"G1 F600 X1\nG1 X Y2\n".to_vec(),
            "bad.nc:2:4:",
            "letter X has no number",
        ),
        (
            "unknown character",
            b"G1 F600 X1\nG1 X2 &3\n".to_vec(),
            "bad.nc:2:7:",
            "'&'",
        ),
        (
            "unknown G code",
            b"G1 F600 X1\nG7.7 X2\n".to_vec(),
            "bad.nc:2:1:",
            "G7.7",
        ),
        (
            "duplicate words",
            b"G1 F600 X1\nG1 X2 X3\n".to_vec(),
            "bad.nc:2:7:",
            "X3 after X2",
        ),
        (
            "two motion codes",
            b"G1 F600 X1\nG0 G1 X3\n".to_vec(),
            "bad.nc:2:4:",
            "modal group 1",
        ),
        (
            "extra axis",
            b"G1 F600 X1\nG1 X2 A90\n".to_vec(),
            "bad.nc:2:7:",
            "--ignore-extra-axes",
        ),
        (
            "arc radii differ",
            b"G1 F600 X0\nG2 X10 Y1 I5 J0\n".to_vec(),
            "bad.nc:2:1:",
            "radius differ",
        ),
        (
            "unclosed comment",
            b"G1 F600 X1 (no end\n".to_vec(),
            "bad.nc:1:12:",
            "(",
        ),
    ];
    for (what, bytes, at, word) in cases {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("bad.nc"), &bytes).unwrap();
        let args = ["bad.nc", "-o", "out.csv", "--report", "r.json"];
        let out = cornerplan(dir.path(), &args);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(
            out.status.code(),
            Some(1),
            "{what}: {}",
            describe(&args, &out)
        );
        assert!(
            err.starts_with(at),
            "{what}: want {at} at the start of\n{err}"
        );
        assert!(err.contains(word), "{what}: want {word:?} in\n{err}");
        assert!(err.len() < 2000, "{what}: the message stays short");
        no_panic(&err);
        assert_eq!(tree(dir.path()), ["bad.nc"], "{what}: nothing is left");
    }
}

/// The last row of a CSV, as numbers.
fn last_row(csv: &str) -> Vec<f64> {
    csv.lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect()
}

/// Odd but valid paths plan and end exactly on their end point.
#[test]
fn degenerate_paths_plan_to_their_end_point() {
    let mut tiny = String::from("G21 G90 G1 F6000\n");
    // 2000 segments of about 1 µm, zigzagging: far shorter than the shaper's window.
    for i in 1..=2000 {
        tiny.push_str(&format!(
            "X{:.4} Y{:.4}\n",
            i as f64 * 0.001,
            (i % 2) as f64 * 0.001
        ));
    }
    let long_comment = format!("G1 F600 X1 ({})\nG1 X2 Y1\n", "a".repeat(1 << 20));
    let cases: Vec<(&str, String, Vec<&str>, [f64; 2])> = vec![
        ("one segment", "G1 F600 X5 Y2\n".into(), vec![], [5.0, 2.0]),
        (
            "180° reversals",
            "G1 F6000 X50\nX0\nX50\nX10\n".into(),
            vec![],
            [10.0, 0.0],
        ),
        (
            "reversal unshaped",
            "G1 F6000 X50\nX0\n".into(),
            vec!["--shaper", "none"],
            [0.0, 0.0],
        ),
        ("µm segments", tiny, vec![], [2.0, 0.0]),
        (
            "1e6 mm coordinates",
            "G90 G1 F6000 X1000010 Y1000000\nY1000010.5\nX1000000.25 Y1000000\n".into(),
            vec!["--start", "1000000,1000000,0"],
            [1000000.25, 1000000.0],
        ),
        ("a 1 MB comment line", long_comment, vec![], [2.0, 1.0]),
    ];
    for (what, text, extra, end) in cases {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("p.nc"), &text).unwrap();
        let mut args = vec!["p.nc", "-o", "out.csv"];
        args.extend(extra);
        let out = cornerplan(dir.path(), &args);
        assert!(out.status.success(), "{what}: {}", describe(&args, &out));
        no_panic(&String::from_utf8_lossy(&out.stderr));
        let csv = std::fs::read_to_string(dir.path().join("out.csv")).unwrap();
        assert!(!csv.contains("NaN") && !csv.contains("inf"), "{what}");
        let last = last_row(&csv);
        assert_eq!([last[1], last[2]], end, "{what}: ends on the end point");
        assert_eq!(tree(dir.path()), ["out.csv", "p.nc"], "{what}");
    }
}

/// An output that is a folder, or in a folder that cannot be made or written, fails
/// with a message naming it, in single and in batch mode, and leaves nothing.
#[test]
fn unusable_outputs_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("p.nc"), "G1 F600 X5 Y2\n").unwrap();
    std::fs::write(d.join("q.nc"), "G1 F600 X1\n").unwrap();
    std::fs::write(d.join("plain"), "").unwrap();
    std::fs::create_dir(d.join("sub")).unwrap();
    let before = tree(d);
    let cases: Vec<(Vec<&str>, i32, &str)> = vec![
        (vec!["p.nc", "-o", "sub"], 1, "is a directory"),
        (vec!["p.nc", "-o", "plain/out.csv"], 1, "plain"),
        (vec!["p.nc", "-o", "missing/out.csv"], 1, "missing"),
        (
            vec!["p.nc", "q.nc", "-o", "plain/outdir"],
            1,
            "plain/outdir",
        ),
        (vec!["p.nc", "q.nc", "-o", "plain"], 2, "plain is a file"),
        (vec!["p.nc", "q.nc"], 2, "-o OUTDIR"),
        (vec!["p.nc", "q.nc", "-o", "-"], 2, "-o OUTDIR"),
        (vec!["p.nc", "-o", "x.csv", "--report", "sub"], 1, "sub"),
        (
            vec!["p.nc", "q.nc", "-o", "o", "--report", "plain"],
            2,
            "report plain is a file",
        ),
        (
            vec!["p.nc", "-o", "x.csv", "--summary", "s.txt"],
            2,
            "--summary-format",
        ),
        (
            vec!["p.nc", "-o", "x.csv", "--summary", "sub"],
            2,
            "directory",
        ),
    ];
    for (args, code, want) in cases {
        let out = cornerplan(d, &args);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(code), "{}", describe(&args, &out));
        assert!(
            err.contains(want),
            "want {want:?} in {}",
            describe(&args, &out)
        );
        no_panic(&err);
        let now = tree(d);
        // A batch may have made its (empty) output folder before finding the report unusable.
        let extra: Vec<&String> = now
            .iter()
            .filter(|f| !before.contains(f) && *f != "o/")
            .collect();
        assert!(extra.is_empty(), "{args:?} left {extra:?}");
        let _ = std::fs::remove_dir_all(d.join("o"));
    }
}

/// A folder without write permission (only meaningful when not running as root, which
/// ignores permissions: then the check is skipped).
#[cfg(unix)]
#[test]
fn read_only_output_folder_fails_cleanly() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("p.nc"), "G1 F600 X5 Y2\n").unwrap();
    let ro = d.join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    if std::fs::write(ro.join("probe"), "").is_ok() {
        eprintln!("permissions are not enforced here (root?): skipped");
        let _ = std::fs::remove_file(ro.join("probe"));
        return;
    }
    for args in [
        vec!["p.nc", "-o", "ro/out.csv"],
        vec!["p.nc", "p.nc", "-o", "ro"],
    ] {
        let out = cornerplan(d, &args);
        assert!(
            matches!(out.status.code(), Some(1) | Some(2)),
            "{}",
            describe(&args, &out)
        );
        no_panic(&String::from_utf8_lossy(&out.stderr));
        assert!(std::fs::read_dir(&ro).unwrap().next().is_none());
    }
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
}

/// Feeds above the machine's maximum are clamped, with one warning however many there are.
#[test]
fn many_clamped_feeds_give_one_warning() {
    let mut text = String::from("G21 G90\n");
    for i in 1..=50 {
        let f = if i % 2 == 0 { 9991300 } else { 999800 };
        text.push_str(&format!("G1 X{} Y{} F{f}\n", i, i % 3));
    }
    let out = pipeline::run(
        text.as_bytes(),
        "f.nc",
        &Machine::paper(),
        &ParseOptions::default(),
    )
    .unwrap();
    let feed: Vec<_> = out
        .warnings
        .iter()
        .filter(|w| w.message.contains("mm/min"))
        .collect();
    assert_eq!(feed.len(), 1, "{:?}", out.warnings);
    assert_eq!(feed[0].line, 2);
    assert_eq!(
        feed[0].message,
        "feed 999800 mm/min is above the machine's maximum 6000 mm/min: clamped, as are all 50 blocks programmed above the maximum from line 2 on (highest 9991300 mm/min)"
    );
    assert!(out.plan.path.blocks.iter().all(|b| b.feed_mm_s <= 100.0));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// The whole pipeline (not only the parser) never panics on arbitrary bytes.
    #[test]
    fn pipeline_never_panics_on_bytes(src in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = pipeline::run(&src, "p", &Machine::paper(), &ParseOptions::default())
            .map_err(|e| e.to_string());
    }

    /// Nor on text made of G-code words, which often plans (short moves, so it is quick).
    #[test]
    fn pipeline_never_panics_on_gcode_like_text(
        src in "(G[0-4] |G9[01] |G1[789] |X-?[0-9]\\.?[0-9]? |Y-?[0-9]\\.?[0-9]? |Z-?[0-9] |I-?[0-9] |J-?[0-9] |R-?[0-9] |F[0-9]{1,5} |P[0-9] |M[0-2] |\n){0,40}"
    ) {
        let _ = pipeline::run(src.as_bytes(), "p", &Machine::paper(), &ParseOptions::default())
            .map_err(|e| e.to_string());
        let _ = parse(src.as_bytes(), "p", &ParseOptions::default());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    /// Any polyline plans to an output that ends exactly on its last point, with no NaN,
    /// shaped and compensated (the default) and unshaped.
    #[test]
    fn random_polyline_ends_on_its_end_point(
        pts in proptest::collection::vec((-30.0f64..30.0, -30.0f64..30.0), 1..25),
        feed in 60u32..9000,
        unshaped in any::<bool>(),
    ) {
        let mut text = format!("G21 G90 G1 F{feed}\n");
        for (x, y) in &pts {
            text.push_str(&format!("X{x:.3} Y{y:.3}\n"));
        }
        let last: [f64; 2] = {
            let (x, y) = pts.last().unwrap();
            [format!("{x:.3}").parse().unwrap(), format!("{y:.3}").parse().unwrap()]
        };
        prop_assume!(last != [0.0, 0.0] || pts.len() > 1);
        let mut m = Machine::paper();
        if unshaped {
            m.shaper = cornerplan::machine::ShaperKind::None;
        }
        match pipeline::run(text.as_bytes(), "p", &m, &ParseOptions::default()) {
            Ok(out) => {
                let rows = &out.trajectory.rows;
                prop_assert!(rows.iter().all(|r| r.iter().all(|v| v.is_finite())));
                let end = rows.last().unwrap();
                prop_assert_eq!([end[0], end[1]], last);
            }
            // Only a path that never leaves the start may be refused.
            Err(e) => prop_assert!(e.to_string().contains("no motion"), "{}", e),
        }
    }
}

/// A tiny feed or a huge dwell would make an in-memory command of billions of samples:
/// refused before any is made, with the size and the line, not an out-of-memory abort.
#[test]
fn absurdly_long_commands_are_refused_in_memory() {
    for (text, what) in [
        ("G1 X1 F0.0001\n", "600010"),
        ("G1 X10 F600\nG4 P99999999\nG1 X0\n", "1000000"),
    ] {
        let err = pipeline::run(
            text.as_bytes(),
            "long.nc",
            &Machine::paper(),
            &ParseOptions::default(),
        )
        .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.starts_with("long.nc: the command would have about") && msg.contains(what),
            "{msg}"
        );
        assert!(msg.contains("line 1"), "{msg}");
    }
    // `simulate` streams (no in-memory cap): it refuses a grid past 1e10 samples as soon
    // as the block that takes it past is planned. 1 mm at F0.000001 is 6e7 s, 6e10 samples.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("slow.nc"), "G1 X1 F0.000001\n").unwrap();
    let args = ["simulate", "slow.nc"];
    let out = cornerplan(dir.path(), &args);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    let err = String::from_utf8_lossy(&out.stderr);
    no_panic(&err);
    assert!(
        err.contains("slow.nc: the simulation would run past 6.000e10 samples")
            && err.contains("line 1"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}

/// Every numeric flag at a tiny, a huge, a not-a-number and a negative value (and 0):
/// either refused (exit 2 before any work, or 1 where the program cannot be planned at
/// that value; the flag named in the message, nothing written) or a run that ends with a
/// bounded output. No value passes the checks and
/// then aborts, panics or runs away; the message shows an absurd number in exponent form,
/// not hundreds of digits.
#[test]
fn every_numeric_flag_at_absurd_values_is_refused_or_bounded() {
    let dir = tempfile::tempdir().unwrap();
    // a corner, an arc and a three-pass loop: every flag has something to act on
    let program = "G21 G90 G94\nG1 F3000 X5\nY5\nG2 X10 Y5 I2.5 J0\n#1=0\n\
                   o100 while [#1 LT 3]\nG1 X[10+#1] Y6\n#1=[#1+1]\no100 endwhile\nM2\n";
    std::fs::write(dir.path().join("p.nc"), program).unwrap();
    let reals = ["1e-300", "1e300", "NaN", "inf", "-1", "0"];
    let integers = ["0", "18446744073709551615", "NaN", "-1"];
    let flags: [(&str, &[&str]); 11] = [
        ("--tolerance", &reals),
        ("--tolerance-mm", &reals),
        ("--max-feed", &reals),
        ("--accel", &reals),
        ("--sample-period", &reals),
        ("--ei-tolerance", &reals),
        ("--arc-tolerance", &reals),
        ("--precision", &integers),
        ("--jobs", &integers),
        ("--max-loop-iterations", &integers),
        (
            "--start",
            &["1e-300,0,0", "1e300,0,0", "NaN,0,0", "-1e9,0,0"],
        ),
    ];
    let mut refused = 0;
    for (flag, values) in flags {
        for value in values {
            let _ = std::fs::remove_file(dir.path().join("o.csv"));
            let arg = format!("{flag}={value}");
            let args = ["p.nc", arg.as_str(), "-o", "o.csv"];
            let out = cornerplan(dir.path(), &args);
            let err = String::from_utf8_lossy(&out.stderr).into_owned();
            no_panic(&err);
            match out.status.code() {
                Some(0) => {
                    let csv = std::fs::read_to_string(dir.path().join("o.csv")).unwrap();
                    let rows = csv.lines().count();
                    // the program takes under a second at its feeds: well under 1e6 rows
                    assert!(rows > 10 && rows < 1_000_000, "{arg}: {rows} rows");
                }
                // 2: a usage error; 1: the program cannot be planned at that value (an arc
                // at --arc-tolerance 1e-300), said at its line
                Some(1 | 2) => {
                    refused += 1;
                    assert!(err.contains(flag), "{arg}: {}", describe(&args, &out));
                    assert!(err.len() < 600, "{arg}: {err}");
                    assert!(!dir.path().join("o.csv").exists(), "{arg}: output left");
                }
                _ => panic!("{arg}: {}", describe(&args, &out)),
            }
        }
    }
    // the refusals that must be there: every NaN and every negative or zero quantity
    assert!(refused >= 40, "only {refused} refused");
}
