//! Outputs and standard streams (issue 14 items 1, 4, 8): closed pipes, full devices and a
//! closed standard output; outputs that are inputs or each other; temporary files after
//! signals, panics and failed renames; FIFOs and bad links in batch folders; command-line
//! habits (standard input, `--summary -`, negative values, typos, completions, man page).

use super::cli::cornerplan;
use super::common::{make_fifo, random_path, shipped_path};
use super::hostile::{describe, tree};
use cornerplan::machine::Machine;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cornerplan"))
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// Runs the binary in `dir`, requires success and gives its standard error.
fn stderr_of_success(dir: &Path, args: &[&str]) -> String {
    let out = cornerplan(dir, args);
    assert!(out.status.success(), "{}", describe(args, &out));
    text(&out.stderr)
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn no_panic(out: &Output) {
    let err = text(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(!err.contains("internal error"), "{err}");
}

/// A small folder of good programs for batch runs.
fn two_programs(dir: &Path) {
    write(&dir.join("progs/a.nc"), &random_path(1, 30, 40.0));
    write(&dir.join("progs/b.nc"), &random_path(2, 30, 40.0));
}

/// Runs the binary in `dir` with standard output a pipe whose reader has gone.
fn with_closed_pipe(dir: &Path, args: &[&str]) -> Output {
    let mut child = bin()
        .current_dir(dir)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    child.wait_with_output().unwrap()
}

/// Runs the binary in `dir` with a panic injected at `fault` (see `CORNERPLAN_FAULT`).
fn with_fault(dir: &Path, args: &[&str], fault: &str) -> Output {
    bin()
        .current_dir(dir)
        .args(args)
        .env("CORNERPLAN_FAULT", fault)
        .output()
        .unwrap()
}

/// Runs the binary in `dir` with standard output /dev/full (every write: ENOSPC).
fn to_dev_full(dir: &Path, args: &[&str]) -> Option<Output> {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .ok()?;
    Some(
        bin()
            .current_dir(dir)
            .args(args)
            .stdout(full)
            .output()
            .unwrap(),
    )
}

/// Runs the binary in `dir` with standard output closed (`>&-`).
fn with_stdout_closed(dir: &Path, args: &[&str]) -> Output {
    Command::new("sh")
        .current_dir(dir)
        .arg("-c")
        .arg("exec \"$0\" \"$@\" >&-")
        .arg(env!("CARGO_BIN_EXE_cornerplan"))
        .args(args)
        .output()
        .unwrap()
}

/// Every printing path: a closed pipe is a quiet exit 0, a full device exit 1 with a
/// message, a closed standard output an error; never a panic.
#[test]
fn printing_never_panics_on_a_closed_pipe_a_full_device_or_a_closed_stdout() {
    let dir = tempfile::tempdir().unwrap();
    two_programs(dir.path());
    let star = shipped_path("star.nc");
    let star = star.to_str().unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["shapers"],
        vec!["shapers", "--json"],
        vec!["progs", "-o", "out"],
        vec![star, "-o", "-"],
        vec![star, "-o", "-", "--report", "r.json"],
        vec!["completions", "bash"],
        vec!["manpage"],
        vec!["--help"],
    ];
    for args in &cases {
        let out = with_closed_pipe(dir.path(), args);
        assert_eq!(
            out.status.code(),
            Some(0),
            "closed pipe: {}",
            describe(args, &out)
        );
        no_panic(&out);
        if let Some(out) = to_dev_full(dir.path(), args) {
            assert_eq!(
                out.status.code(),
                Some(1),
                "/dev/full: {}",
                describe(args, &out)
            );
            no_panic(&out);
            let err = text(&out.stderr);
            assert!(
                err.contains("No space left on device"),
                "{}",
                describe(args, &out)
            );
        }
        let out = with_stdout_closed(dir.path(), args);
        assert_eq!(out.status.code(), Some(1), ">&-: {}", describe(args, &out));
        assert!(
            text(&out.stderr).contains("standard output is closed"),
            "{}",
            describe(args, &out)
        );
        no_panic(&out);
    }
    // -q: no table, so a batch to files does not need standard output.
    let out = with_stdout_closed(dir.path(), &["progs", "-o", "out2", "-q"]);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&["-q"], &out));
    // Nothing of a failed write is left: only the batch outputs and r.json are there.
    let files = tree(dir.path());
    assert!(files.iter().all(|f| !f.contains(".tmp")), "{files:?}");
}

#[test]
fn check_output_to_a_full_device_fails_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["check"];
    let Some(out) = to_dev_full(dir.path(), &args) else {
        eprintln!("no /dev/full: skipped");
        return;
    };
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    assert!(text(&out.stderr).contains("No space left on device"));
    no_panic(&out);
}

/// An output that is the input, or another output, is refused before anything is
/// written, also through a symbolic or a hard link; the program is left as it was.
#[test]
fn an_output_that_is_an_input_or_another_output_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let program = random_path(3, 20, 30.0);
    write(&dir.path().join("prog.nc"), &program);
    std::os::unix::fs::symlink("prog.nc", dir.path().join("soft.nc")).unwrap();
    std::fs::hard_link(dir.path().join("prog.nc"), dir.path().join("hard.nc")).unwrap();
    let cases: [(&[&str], &str); 8] = [
        (&["prog.nc", "-o", "prog.nc"], "is the input"),
        (&["prog.nc", "-o", "./soft.nc"], "is the input"),
        (&["prog.nc", "-o", "hard.nc"], "is the input"),
        (&["soft.nc", "-o", "prog.nc"], "is the input"),
        (
            &["prog.nc", "-o", "out.csv", "--report", "prog.nc"],
            "is the input",
        ),
        (
            &["prog.nc", "-o", "out.csv", "--report", "out.csv"],
            "same file",
        ),
        (
            &["prog.nc", "-o", "out.csv", "--summary", "./out.csv"],
            "same file",
        ),
        (
            &["prog.nc", "prog2.nc", "-o", "d", "--summary", "hard.nc"],
            "is the input",
        ),
    ];
    write(&dir.path().join("prog2.nc"), &program);
    for (args, want) in cases {
        let out = cornerplan(dir.path(), args);
        assert_eq!(out.status.code(), Some(2), "{}", describe(args, &out));
        assert!(text(&out.stderr).contains(want), "{}", describe(args, &out));
        assert_eq!(
            std::fs::read_to_string(dir.path().join("prog.nc")).unwrap(),
            program
        );
    }
    assert_eq!(
        tree(dir.path()),
        ["hard.nc", "prog.nc", "prog2.nc", "soft.nc"]
    );
    // A batch whose output folder is its input folder, with an input named like an output.
    write(&dir.path().join("b/x.csv"), &program);
    let args = ["b/x.csv", "prog.nc", "-o", "b"];
    let out = cornerplan(dir.path(), &args);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&args, &out));
    assert!(
        text(&out.stderr).contains("is the input"),
        "{}",
        describe(&args, &out)
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("b/x.csv")).unwrap(),
        program
    );
}

/// No temporary file after a failed final rename, a long name works, and a panic (injected)
/// leaves nothing and says "internal error".
#[test]
fn temporary_files_never_stay_and_long_names_work() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("in.nc"), &random_path(4, 20, 30.0));
    let args = ["in.nc", "-o", "x.csv/"];
    let out = cornerplan(dir.path(), &args);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    assert!(
        text(&out.stderr).contains("names a folder"),
        "{}",
        describe(&args, &out)
    );
    assert_eq!(tree(dir.path()), ["in.nc"]);

    let long = format!("{}.csv", "n".repeat(245));
    assert_eq!(long.len(), 249);
    for extra in [&[][..], &["--report", "r.json"][..]] {
        let mut args = vec!["in.nc", "-o", long.as_str()];
        args.extend_from_slice(extra);
        let out = cornerplan(dir.path(), &args);
        assert!(out.status.success(), "{}", describe(&args, &out));
        assert!(dir.path().join(&long).is_file());
        std::fs::remove_file(dir.path().join(&long)).unwrap();
    }
    let _ = std::fs::remove_file(dir.path().join("r.json"));

    let args = ["in.nc", "-o", "out.csv", "--report", "r.json"];
    let out = with_fault(dir.path(), &args, "write:out.csv");
    assert_eq!(out.status.code(), Some(101), "{}", describe(&args, &out));
    let err = text(&out.stderr);
    assert!(
        err.contains("cornerplan: internal error: injected fault"),
        "{err}"
    );
    assert!(!err.contains("RUST_BACKTRACE"), "{err}");
    assert_eq!(tree(dir.path()), ["in.nc"]);
}

/// SIGINT, SIGTERM and SIGHUP during a long write: the shell's exit code, nothing left.
#[test]
fn a_signal_during_a_write_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // 1 m at 0.1 mm/min: 600 000 s of samples, far more than is written before the signal.
    write(&dir.path().join("slow.nc"), "G21 G90\nG1 X1000 F0.1\nM2\n");
    for (sig, code) in [("INT", 130), ("TERM", 143), ("HUP", 129)] {
        let mut child = bin()
            .current_dir(dir.path())
            .args(["slow.nc", "-o", "out.csv"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(500));
        let killed = Command::new("sh")
            .args(["-c", &format!("kill -{sig} {}", child.id())])
            .status()
            .unwrap();
        assert!(killed.success());
        let status = child.wait().unwrap();
        let mut err = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        assert_eq!(status.code(), Some(code), "SIG{sig}: {err}");
        assert_eq!(tree(dir.path()), ["slow.nc"], "SIG{sig}");
    }
}

/// A FIFO, a dangling link and a link loop in a folder are reported in the table and the
/// summary, never opened; a FIFO given on the command line is read.
#[test]
fn special_files_in_a_batch_folder_are_reported_not_opened() {
    let dir = tempfile::tempdir().unwrap();
    two_programs(dir.path());
    let p = dir.path().join("progs");
    if !make_fifo(&p.join("pipe.nc")) {
        eprintln!("no mkfifo: skipped");
        return;
    }
    std::os::unix::fs::symlink("missing.nc", p.join("dangling.nc")).unwrap();
    std::os::unix::fs::symlink("loop2.nc", p.join("loop1.nc")).unwrap();
    std::os::unix::fs::symlink("loop1.nc", p.join("loop2.nc")).unwrap();
    let args = ["progs", "-o", "out", "--summary", "s.json"];
    let out = cornerplan(dir.path(), &args);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    let table = text(&out.stdout);
    for (name, why) in [
        ("pipe.nc", "a FIFO"),
        ("dangling.nc", "dangling symbolic link"),
        ("loop1.nc", "symbolic link loop"),
        ("loop2.nc", "symbolic link loop"),
    ] {
        let row = table
            .lines()
            .find(|l| l.contains(name))
            .unwrap_or_else(|| panic!("no row for {name}:\n{table}"));
        assert!(row.contains("FAILED") && row.contains(why), "{row}");
    }
    assert!(table.contains("6 files: 2 ok, 4 failed"), "{table}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("s.json")).unwrap()).unwrap();
    assert_eq!(summary["files"], 6);
    assert_eq!(summary["failed"], 4);
    assert!(dir.path().join("out/a.csv").is_file());

    // Given explicitly, a FIFO is read (a writer feeds it).
    let fifo = dir.path().join("given.fifo");
    assert!(make_fifo(&fifo), "mkfifo");
    let mut feeder = Command::new("sh")
        .current_dir(dir.path())
        .args(["-c", "cat progs/a.nc > given.fifo"])
        .spawn()
        .unwrap();
    let args = ["given.fifo", "-o", "fifo.csv"];
    let out = cornerplan(dir.path(), &args);
    feeder.wait().unwrap();
    assert!(out.status.success(), "{}", describe(&args, &out));
    let direct = cornerplan(dir.path(), &["progs/a.nc", "-o", "-"]);
    assert_eq!(
        std::fs::read(dir.path().join("fifo.csv")).unwrap(),
        direct.stdout
    );
}

/// `-` reads standard input (the same rows as the file), `--summary -` writes the summary
/// to standard output (the table then on standard error, or nowhere with -q).
#[test]
fn standard_input_and_a_summary_on_standard_output() {
    let dir = tempfile::tempdir().unwrap();
    two_programs(dir.path());
    let direct = cornerplan(dir.path(), &["progs/a.nc"]);
    assert!(direct.status.success());
    for extra in [&[][..], &["--report", "r.json"][..]] {
        let mut child = bin()
            .current_dir(dir.path())
            .arg("-")
            .args(extra)
            .stdin(std::fs::File::open(dir.path().join("progs/a.nc")).unwrap())
            .output()
            .unwrap();
        assert!(child.status.success(), "{}", describe(&["-"], &child));
        assert_eq!(std::mem::take(&mut child.stdout), direct.stdout);
    }
    let args = [
        "progs",
        "-o",
        "out",
        "--summary",
        "-",
        "--summary-format",
        "csv",
        "-q",
    ];
    let out = cornerplan(dir.path(), &args);
    assert!(out.status.success(), "{}", describe(&args, &out));
    let csv = text(&out.stdout);
    assert!(csv.starts_with("file,status,blocks"), "{csv}");
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(out.stderr.is_empty(), "{}", describe(&args, &out));
    let args = [
        "progs",
        "-o",
        "out",
        "--summary",
        "-",
        "--summary-format",
        "json",
    ];
    let out = cornerplan(dir.path(), &args);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ok"], 2);
    assert!(text(&out.stderr).contains("2 files: 2 ok, 0 failed"));
    // Two things on standard output, or - beside other inputs: refused.
    for args in [
        &["progs/a.nc", "--summary", "-", "--summary-format", "json"][..],
        &["-", "progs/a.nc", "-o", "out"][..],
    ] {
        let out = cornerplan(dir.path(), args);
        assert_eq!(out.status.code(), Some(2), "{}", describe(args, &out));
    }
}

/// Negative values without `=`, a mistyped subcommand, every default in --help, and the
/// completion script and man page.
#[test]
fn command_line_habits() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("in.nc"), &random_path(5, 20, 30.0));
    let spaced = cornerplan(dir.path(), &["in.nc", "--start", "-10,0,0"]);
    let joined = cornerplan(dir.path(), &["in.nc", "--start=-10,0,0"]);
    assert!(
        spaced.status.success(),
        "{}",
        describe(&["--start"], &spaced)
    );
    assert_eq!(spaced.stdout, joined.stdout);
    let plain = cornerplan(dir.path(), &["in.nc"]);
    assert_ne!(plain.stdout, spaced.stdout, "the start point is used");
    // A negative number reaches the value check and is refused there, as a number.
    let out = cornerplan(dir.path(), &["in.nc", "--tolerance-mm", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("positive"),
        "{}",
        text(&out.stderr)
    );

    let args = ["simualte", "in.nc"];
    let out = cornerplan(dir.path(), &args);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&args, &out));
    assert!(
        text(&out.stderr).contains("did you mean 'simulate'"),
        "{}",
        describe(&args, &out)
    );

    let help = text(&cornerplan(dir.path(), &["--help"]).stdout);
    let m = Machine::paper();
    for want in [
        format!("paper machine: {} mm²", m.tolerance_mm2),
        format!("paper machine: {} mm/s]", m.max_feed_mm_s),
        format!("paper machine: {} mm/s²", m.accel_mm_s2),
        format!("paper machine: {} s]", m.sample_period_s),
        format!("paper machine: {}]", m.shaper.name()),
        format!("paper machine: {}]", m.ei_vibration_tolerance),
        "[default: 0,0,0]".to_string(),
        "[default: 0.001]".to_string(),
        "[default: 6]".to_string(),
    ] {
        assert!(help.contains(&want), "--help lacks {want}:\n{help}");
    }
    let shapers_help = text(&cornerplan(dir.path(), &["shapers", "--help"]).stdout);
    assert!(shapers_help.contains(&format!("paper machine: {} s]", m.sample_period_s)));

    let bash = cornerplan(dir.path(), &["completions", "bash"]);
    assert!(bash.status.success());
    assert!(text(&bash.stdout).contains("--tolerance-mm"));
    let man = cornerplan(dir.path(), &["manpage"]);
    assert!(man.status.success());
    let man = text(&man.stdout);
    assert!(
        man.starts_with(".ie") || man.contains(".TH cornerplan"),
        "{}",
        &man[..200]
    );
}

/// In batch mode -o and --report name folders: an existing file, or a new name that looks
/// like a file, is refused rather than turned into a folder.
#[test]
fn batch_outputs_that_name_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    two_programs(dir.path());
    write(&dir.path().join("exists.txt"), "keep\n");
    for args in [
        &["progs", "-o", "exists.txt"][..],
        &["progs", "-o", "out", "--report", "exists.txt"][..],
        &["progs", "-o", "all.csv"][..],
        &["progs", "-o", "out", "--report", "reports.json"][..],
    ] {
        let out = cornerplan(dir.path(), args);
        assert_eq!(out.status.code(), Some(2), "{}", describe(args, &out));
        assert!(
            text(&out.stderr).contains("folder"),
            "{}",
            describe(args, &out)
        );
    }
    assert_eq!(
        tree(dir.path()),
        ["exists.txt", "progs/", "progs/a.nc", "progs/b.nc"]
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("exists.txt")).unwrap(),
        "keep\n"
    );
}

/// A panic inside one file of a batch (injected) is that file's error; the others and
/// the summary go on.
#[test]
fn a_panic_in_one_batch_file_spares_the_others() {
    let dir = tempfile::tempdir().unwrap();
    two_programs(dir.path());
    let args = [
        "progs",
        "-o",
        "out",
        "--report",
        "rep",
        "--summary",
        "s.csv",
        "-j",
        "2",
    ];
    let out = with_fault(dir.path(), &args, "write:a.csv");
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    let table = text(&out.stdout);
    let row_a = table.lines().find(|l| l.contains("a.nc")).unwrap();
    assert!(
        row_a.contains("FAILED") && row_a.contains("internal error"),
        "{table}"
    );
    assert!(table.contains("2 files: 1 ok, 1 failed"), "{table}");
    let summary = std::fs::read_to_string(dir.path().join("s.csv")).unwrap();
    assert_eq!(summary.lines().count(), 3, "{summary}");
    let files = tree(dir.path());
    assert!(files.contains(&"out/b.csv".to_string()), "{files:?}");
    assert!(files.contains(&"rep/b.json".to_string()), "{files:?}");
    assert!(!files.contains(&"out/a.csv".to_string()), "{files:?}");
    assert!(files.iter().all(|f| !f.contains(".tmp")), "{files:?}");
}

/// Item 7 through the binary: one kind of warning over many junctions is shown three
/// times, then counted, with the hint; `--tolerance` beside a program's `G64 P` says
/// which wins, and the report lists that warning too.
#[test]
fn warnings_are_counted_and_say_which_tolerance_wins() {
    let dir = tempfile::tempdir().unwrap();
    // A zigzag of 40 right-angle corners at full feed: far above a 1e-9 mm² δ̂ tolerance.
    let mut zigzag = String::from("G21 G90 G94\nG1 F6000\n");
    for i in 1..=40 {
        zigzag.push_str(&format!(
            "G1 X{} Y{}\n",
            i * 5,
            if i % 2 == 1 { 5 } else { 0 }
        ));
    }
    zigzag.push_str("M2\n");
    write(&dir.path().join("zig.nc"), &zigzag);
    let args = [
        "zig.nc",
        "-o",
        "z.csv",
        "--tolerance",
        "1e-9",
        "--report",
        "z.json",
    ];
    let err = stderr_of_success(dir.path(), &args);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("z.json")).unwrap()).unwrap();
    let listed = report["warnings"].as_array().unwrap().len();
    let exceed = err
        .lines()
        .filter(|l| l.contains("exceeds the tolerance"))
        .count();
    if listed > 3 {
        assert_eq!(exceed, 3 + 1, "three shown, one counting line:\n{err}");
        assert!(
            err.contains(&format!("… and {} more like it", listed - 3)),
            "{listed} warnings in the report:\n{err}"
        );
        assert!(
            err.contains("hint:") && err.contains("--tolerance-mm"),
            "{err}"
        );
    } else {
        panic!("the zigzag should give more than 3 warnings; the report has {listed}:\n{err}");
    }

    let g64 = format!("G64 P0.05\n{zigzag}");
    write(&dir.path().join("g64.nc"), &g64);
    let args = [
        "g64.nc",
        "-o",
        "g.csv",
        "--tolerance",
        "5",
        "--report",
        "g.json",
    ];
    let err = stderr_of_success(dir.path(), &args);
    assert!(
        err.contains("G64 P0.05 (a corner tolerance of 0.05 mm) wins over --tolerance 5 mm²"),
        "{err}"
    );
    let report = std::fs::read_to_string(dir.path().join("g.json")).unwrap();
    assert!(
        report.contains("wins over --tolerance 5"),
        "the report lists it"
    );
    // Without --tolerance there is nothing to say.
    let out = cornerplan(dir.path(), &["g64.nc", "-o", "g2.csv"]);
    assert!(!text(&out.stderr).contains("wins over"));
}
