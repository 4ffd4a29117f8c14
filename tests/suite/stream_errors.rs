//! The streaming pipeline's failure modes, through the real binary where the behaviour is
//! the CLI's: a G-code error deep in a file, a write error mid-run, a reader that stops
//! early, a batch in which one large file fails, outputs that are not regular files, and
//! the memory and number-format promises of the stream and the CSV writer.
//!
//! Expected values come from README.md (exit codes 0 success, 1 an input could not be
//! planned or written with a `file:line:column` message, 2 usage; "a failed run never
//! leaves a partial output"; `-o OUT` is where the CSV goes) and from the documentation
//! of `cornerplan::stream` and `cornerplan::write`.

use super::cli::cornerplan;
use super::common::{make_fifo, random_path};
use super::hostile::describe;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// Names in `dir` (hidden ones included: temporary files start with a dot), sorted.
fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

/// A smooth random walk of `n` segments whose line `line` (1-based; past the streaming's
/// first look of 20 000 commands) is replaced by `G1 X1 Q?5`: the word `Q` at column 7
/// has no number. Line 1 to 3 of `random_path` are its preamble, so line k ≥ 4 is a move.
fn with_error_at(seed: u64, n: usize, line: usize) -> String {
    let text = random_path(seed, n, 4.0);
    let mut lines: Vec<&str> = text.lines().collect();
    assert!(
        line >= 4 && line <= n + 3,
        "line {line} is a move of the walk"
    );
    lines[line - 1] = "G1 X1 Q?5";
    let mut s = lines.join("\n");
    s.push('\n');
    s
}

/// Runs the binary with the file size limited (RLIMIT_FSIZE, `ulimit -f` blocks of 512
/// bytes under dash, 1 kB under bash) and SIGXFSZ ignored, so that a write past the limit
/// fails with EFBIG as a full disk fails with ENOSPC. Works whoever runs the tests
/// (a read-only folder does not stop root).
fn cornerplan_with_file_limit(dir: &Path, blocks: u64, args: &[&str]) -> Output {
    Command::new("sh")
        .current_dir(dir)
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f {blocks} && exec \"$0\" \"$@\""
        ))
        .arg(env!("CARGO_BIN_EXE_cornerplan"))
        .args(args)
        .output()
        .expect("runs the binary under sh")
}

/// A G-code error 30 000 lines into a file written with `-o`: the streaming has started
/// (it looks at 20 000 commands first), yet the run ends with exit 1, a message naming
/// `file:line:column`, and no output and no temporary file in the folder.
/// The same after a restart (Z first moves at line 21 000, so the stream starts again
/// with a z column before it reaches the error).
#[test]
fn gcode_error_deep_in_a_file_output_leaves_nothing() {
    let plain = with_error_at(31, 30_500, 30_000);
    let mut lines: Vec<&str> = plain.lines().collect();
    lines[21_000 - 1] = "G1 Z-1";
    let late_z = lines.join("\n") + "\n";
    for text in [plain.as_str(), late_z.as_str()] {
        let dir = tempfile::tempdir().unwrap();
        write(&dir.path().join("in.nc"), text);
        let args = ["in.nc", "-o", "out.csv"];
        let out = cornerplan(dir.path(), &args);
        assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("in.nc:30000:7"), "{}", describe(&args, &out));
        assert!(out.stdout.is_empty(), "{}", describe(&args, &out));
        assert_eq!(names_in(dir.path()), ["in.nc"]);
    }
}

/// The same program to standard output: the error is reported before any output.
#[test]
fn gcode_error_deep_in_a_file_writes_nothing_to_stdout() {
    let dir = tempfile::tempdir().unwrap();
    write(
        &dir.path().join("in.nc"),
        &with_error_at(32, 30_500, 30_000),
    );
    let args = ["in.nc", "-o", "-"];
    let out = cornerplan(dir.path(), &args);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    assert!(String::from_utf8_lossy(&out.stderr).contains("in.nc:30000:7"));
    assert!(out.stdout.is_empty(), "{}", describe(&args, &out));
}

/// A program that cannot be planned (it has no motion) fails with exit 1 and, as on the
/// in-memory path, leaves no partial output: not even the CSV header on standard output.
#[test]
fn unplannable_program_writes_nothing_to_stdout() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("still.nc"), "G21 G90\nG0 X0 Y0\nM2\n");
    for extra in [&[][..], &["--summary", "s.json"][..]] {
        let mut args = vec!["still.nc"];
        args.extend_from_slice(extra);
        let out = cornerplan(dir.path(), &args);
        assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
        assert!(
            out.stdout.is_empty(),
            "partial output on stdout: {}",
            describe(&args, &out)
        );
    }
}

/// `cornerplan big.nc | head -c 100`: the reader going away is not an error (exit 0, no
/// error text), and the binary does not hang.
#[test]
fn stdout_reader_stopping_early_is_not_an_error() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("big.nc"), &random_path(33, 25_000, 4.0));
    let mut child = Command::new(env!("CARGO_BIN_EXE_cornerplan"))
        .current_dir(dir.path())
        .args(["big.nc", "-o", "-"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 100];
    child.stdout.take().unwrap().read_exact(&mut head).unwrap();
    // The pipe's read end is closed here.
    assert!(head.starts_with(b"t,x,y\n"));
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A write error mid-run (the file size limit reached after some 0.5–1 MB of a ~40 MB
/// output, as a disk filling up): exit 1, a message naming the output, and no output and
/// no temporary file left behind; the run does not hang.
#[cfg(unix)]
#[test]
fn write_error_mid_run_exits_1_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("big.nc"), &random_path(34, 25_000, 4.0));
    let args = ["big.nc", "-o", "out.csv"];
    let out = cornerplan_with_file_limit(dir.path(), 1024, &args);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("out.csv"), "{}", describe(&args, &out));
    assert_eq!(names_in(dir.path()), ["big.nc"]);
}

/// A batch in which one large file has a G-code error past the streaming's first look:
/// the others are complete (the same bytes as planned alone), the failed one leaves
/// nothing, the batch exits 1 and names the failure's `file:line:column`.
#[test]
fn batch_with_one_file_failing_mid_stream() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    write(&input.join("a.nc"), &random_path(35, 200, 30.0));
    write(&input.join("b.nc"), &with_error_at(36, 25_500, 25_000));
    write(&input.join("c.nc"), &random_path(37, 300, 20.0));
    let args = ["in", "-o", "out", "-j", "2"];
    let out = cornerplan(dir.path(), &args);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("b.nc:25000:7"), "{}", describe(&args, &out));
    assert_eq!(names_in(&dir.path().join("out")), ["a.csv", "c.csv"]);
    for name in ["a", "c"] {
        // The reference: the file alone, in memory (a report forces that pipeline).
        let src = format!("in/{name}.nc");
        let want = format!("{name}_ref.csv");
        let one = [src.as_str(), "-o", &want, "--report", "r.json"];
        let o = cornerplan(dir.path(), &one);
        assert!(o.status.success(), "{}", describe(&one, &o));
        let got = std::fs::read(dir.path().join("out").join(format!("{name}.csv"))).unwrap();
        let want = std::fs::read(dir.path().join(&want)).unwrap();
        assert!(got == want, "{name}.csv is not complete");
    }
}

/// A batch in which one large file cannot be written (the file size limit reached mid
/// stream) while the small ones fit: the small ones are complete, the large one leaves
/// nothing (no temporary file either), the batch exits 1.
#[cfg(unix)]
#[test]
fn batch_with_one_file_failing_to_write() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    write(&input.join("a.nc"), &random_path(38, 30, 30.0));
    write(&input.join("big.nc"), &random_path(39, 25_000, 4.0));
    write(&input.join("c.nc"), &random_path(40, 30, 20.0));
    // Outputs of the small files alone, without a limit.
    for name in ["a", "c"] {
        let src = format!("in/{name}.nc");
        let want = format!("{name}_ref.csv");
        let one = [src.as_str(), "-o", &want];
        let o = cornerplan(dir.path(), &one);
        assert!(o.status.success(), "{}", describe(&one, &o));
        let len = std::fs::metadata(dir.path().join(&want)).unwrap().len();
        assert!(
            len < 400_000,
            "{name}: {len} bytes, more than the limit allows"
        );
    }
    let args = ["in", "-o", "out", "-j", "2"];
    let out = cornerplan_with_file_limit(dir.path(), 1024, &args);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("big"), "{}", describe(&args, &out));
    assert_eq!(names_in(&dir.path().join("out")), ["a.csv", "c.csv"]);
    for name in ["a", "c"] {
        let got = std::fs::read(dir.path().join("out").join(format!("{name}.csv"))).unwrap();
        let want = std::fs::read(dir.path().join(format!("{name}_ref.csv"))).unwrap();
        assert!(got == want, "{name}.csv is not complete");
    }
}

/// `-o` naming a FIFO (as `-o /dev/stdout`, a pipe, or a device would be): the CSV goes
/// into it and the FIFO stays a FIFO; it is not replaced by a regular file (run as root
/// with `-o /dev/null` or `-o /dev/full`, that would replace the device node).
#[cfg(unix)]
#[test]
fn output_to_a_fifo_writes_into_it() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("in.nc"), &random_path(41, 40, 30.0));
    if !make_fifo(&dir.path().join("out.fifo")) {
        eprintln!("no mkfifo: skipped");
        return;
    }
    // The reader copies the FIFO into a file (a pipe back to this test would fill up and
    // stall it before the end).
    let mut cat = Command::new("sh")
        .current_dir(dir.path())
        .args(["-c", "cat out.fifo > copy.csv"])
        .spawn()
        .unwrap();
    let reference = ["in.nc", "-o", "ref.csv"];
    let o = cornerplan(dir.path(), &reference);
    assert!(o.status.success(), "{}", describe(&reference, &o));
    let args = ["in.nc", "-o", "out.fifo"];
    let out = cornerplan(dir.path(), &args);
    let still_fifo = std::fs::symlink_metadata(dir.path().join("out.fifo"))
        .map(|m| m.file_type().is_fifo())
        .unwrap_or(false);
    // cat only ends once something opened the FIFO for writing and closed it.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while cat.try_wait().unwrap().is_none() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = cat.kill();
    let _ = cat.wait();
    assert_eq!(out.status.code(), Some(0), "{}", describe(&args, &out));
    assert!(
        still_fifo,
        "the FIFO out.fifo was replaced by a regular file"
    );
    let want = std::fs::read(dir.path().join("ref.csv")).unwrap();
    let piped = std::fs::read(dir.path().join("copy.csv")).unwrap_or_default();
    assert!(
        piped == want,
        "the FIFO's reader got {} of {} bytes",
        piped.len(),
        want.len()
    );
}

/// `-o` naming a link to /dev/full (what `-o /dev/full` asks, without touching /dev):
/// the device cannot take the CSV, so the run fails with exit 1 and a message, and the
/// link is left as it was (not replaced by a regular file holding the CSV).
#[cfg(unix)]
#[test]
fn output_through_a_link_to_dev_full_fails() {
    if !Path::new("/dev/full").exists() {
        eprintln!("no /dev/full: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("in.nc"), &random_path(42, 40, 30.0));
    std::os::unix::fs::symlink("/dev/full", dir.path().join("out.csv")).unwrap();
    let args = ["in.nc", "-o", "out.csv"];
    let out = cornerplan(dir.path(), &args);
    let link = std::fs::symlink_metadata(dir.path().join("out.csv")).unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&args, &out));
    assert!(!out.stderr.is_empty());
    assert!(
        link.file_type().is_symlink(),
        "the link out.csv was replaced by a regular file"
    );
}

/// A sink that records the largest batch it was handed.
struct Largest {
    largest: usize,
    rows: u64,
}

impl cornerplan::stream::RowSink for Largest {
    fn rows(&mut self, _first: i64, rows: &[[f64; 3]]) -> std::io::Result<()> {
        self.largest = self.largest.max(rows.len());
        self.rows += rows.len() as u64;
        Ok(())
    }
}

/// The stream hands rows out "in batches of about" `BATCH_ROWS`, "in memory that does not
/// grow with the program" (README): a long dwell, at the start, inside a run, between
/// runs or at the end, is no exception (the README sends a program with a huge dwell to the stream). Ten minutes
/// of dwell are 600 000 samples at 1 kHz.
#[test]
fn long_dwells_stream_in_bounded_batches() {
    use cornerplan::machine::Machine;
    use cornerplan::parse::ParseOptions;
    let programs = [
        "G21 G90\nG1 X10 F600\nG4 P600\nM2\n",
        "G21 G90\nG4 P600\nG1 X10 F600\nM2\n",
        "G21 G90\nG1 X10 F600\nG4 P600\nG1 X20\nM2\n",
        "G21 G90\nG1 X10 F600\nG4 P600\nG1 Z-1\nG1 X20\nM2\n",
    ];
    let mut failures = Vec::new();
    for text in programs {
        let mut sink = Largest {
            largest: 0,
            rows: 0,
        };
        let summary = cornerplan::stream::run(
            text.as_bytes(),
            "dwell.nc",
            &Machine::paper(),
            &ParseOptions::default(),
            &mut sink,
        )
        .expect("streams");
        assert!(sink.rows > 600_000, "{text:?}: {} rows", sink.rows);
        assert_eq!(summary.samples, sink.rows);
        if sink.largest > 2 * cornerplan::stream::BATCH_ROWS {
            failures.push(format!(
                "{text:?}: a batch of {} rows (BATCH_ROWS = {})",
                sink.largest,
                cornerplan::stream::BATCH_ROWS
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The CSV time column is t = n·T in fixed decimals (write.rs: "the same text as
/// `put_fixed(n·T, d)`", half away from zero on the f64 product, which is `{:.6}` away
/// from ties), whatever the period: here T = 1.0000000005 ms (the time column gets 6
/// decimals, the positions' precision), where n·T drifts from n·1 ms by 1 µs every
/// 2 000 000 samples.
#[test]
fn csv_times_are_n_times_the_period() {
    use cornerplan::write::{Format, Layout};
    for period in [0.001, 0.0010000000005, 0.00025, 0.0005000000002] {
        let layout = Layout::new(Format::Csv, false, 6, period);
        for n in [
            0i64, 1, 999_999, 2_000_000, 2_002_363, 7_654_321, 40_000_000,
        ] {
            let mut buf = Vec::new();
            layout.encode(&mut buf, n, &[[0.0; 3]]);
            let text = String::from_utf8(buf).unwrap();
            let t = text.split(',').next().unwrap();
            let want = format!("{:.*}", layout.time_decimals, n as f64 * period);
            assert_eq!(t, want, "T = {period}, n = {n}");
        }
    }
}

/// `-o` naming a link to a regular file: the file it names gets the CSV (through a
/// temporary file beside it), and the link stays a link, streamed or in memory.
#[cfg(unix)]
#[test]
fn output_through_a_link_to_a_file_keeps_the_link() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir.path().join("in.nc"), &random_path(43, 40, 30.0));
    std::fs::create_dir(dir.path().join("real")).unwrap();
    std::fs::write(dir.path().join("real/data.csv"), "old\n").unwrap();
    std::os::unix::fs::symlink("real/data.csv", dir.path().join("out.csv")).unwrap();
    let reference = ["in.nc", "-o", "ref.csv"];
    let o = cornerplan(dir.path(), &reference);
    assert!(o.status.success(), "{}", describe(&reference, &o));
    let want = std::fs::read(dir.path().join("ref.csv")).unwrap();
    for args in [
        vec!["in.nc", "-o", "out.csv"],
        vec!["in.nc", "-o", "out.csv", "--report", "r.json"],
    ] {
        let out = cornerplan(dir.path(), &args);
        assert!(out.status.success(), "{}", describe(&args, &out));
        let link = std::fs::symlink_metadata(dir.path().join("out.csv")).unwrap();
        assert!(
            link.file_type().is_symlink(),
            "{args:?}: the link was replaced"
        );
        let got = std::fs::read(dir.path().join("real/data.csv")).unwrap();
        assert!(got == want, "{args:?}: the linked file did not get the CSV");
        let left: Vec<_> = std::fs::read_dir(dir.path().join("real"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left.len(), 1, "{args:?}: {left:?}");
    }
}
