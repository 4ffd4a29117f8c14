//! Targets that cannot be rewound (issue 14 item 4): a Z move or a `G64 P` that first
//! shows up after the look at the program's start restarts a run into a file (written under
//! a temporary name), but never into a pipe or a FIFO: there the whole program is read
//! first, so exactly one CSV, with the z column, arrives. `--format npy` to such a target
//! is refused before anything is opened.

use super::common::make_fifo;
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// 20 500 short XY moves (past the 20 000 commands looked at first), then a Z move.
fn late_z() -> String {
    let mut s = String::from("G21 G90 G94\nG1 F3000\n");
    for i in 0..20_500 {
        let x = (i % 2) as f64 * 0.5;
        let y = i as f64 * 0.01;
        s.push_str(&format!("G1 X{x:.3} Y{y:.3}\n"));
    }
    s.push_str("G1 Z-1\nM2\n");
    s
}

/// One CSV: a single header line `t,x,y,z`, then rows of four numbers.
fn assert_one_csv_with_z(out: &str) {
    let mut lines = out.lines();
    assert_eq!(lines.next(), Some("t,x,y,z"));
    let mut rows = 0;
    for l in lines {
        assert_eq!(l.split(',').count(), 4, "not a row: {l}");
        assert!(
            l.split(',').all(|v| v.parse::<f64>().is_ok()),
            "not a row: {l}"
        );
        rows += 1;
    }
    assert!(rows > 20_500, "{rows} rows");
}

#[test]
fn late_z_into_a_pipe_writes_one_csv() {
    let dir = tempfile::tempdir().unwrap();
    let prog = dir.path().join("p.nc");
    std::fs::write(&prog, late_z()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_cornerplan"))
        .arg(&prog)
        .args(["-o", "/dev/stdout"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_one_csv_with_z(&String::from_utf8(o.stdout).unwrap());
}

#[test]
fn late_z_into_a_fifo_writes_one_csv_and_ends() {
    let dir = tempfile::tempdir().unwrap();
    let prog = dir.path().join("p.nc");
    std::fs::write(&prog, late_z()).unwrap();
    let fifo = dir.path().join("out.fifo");
    assert!(make_fifo(&fifo), "mkfifo");
    let mut child = Command::new(env!("CARGO_BIN_EXE_cornerplan"))
        .arg(&prog)
        .arg("-o")
        .arg(&fifo)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || {
            let mut s = String::new();
            std::fs::File::open(fifo)
                .unwrap()
                .read_to_string(&mut s)
                .unwrap();
            s
        })
    };
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(300) {
            child.kill().unwrap();
            panic!("cornerplan into a FIFO did not end");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success());
    assert_one_csv_with_z(&reader.join().unwrap());
}

#[test]
fn npy_into_a_fifo_is_refused_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let prog = dir.path().join("p.nc");
    std::fs::write(&prog, "G1 F3000 X10\nM2\n").unwrap();
    let fifo = dir.path().join("out.fifo");
    assert!(make_fifo(&fifo), "mkfifo");
    // Nobody reads the FIFO: opening it for writing would block, so a pass means the
    // refusal came before any open.
    let o = Command::new(env!("CARGO_BIN_EXE_cornerplan"))
        .arg(&prog)
        .args(["--format", "npy", "-o"])
        .arg(&fifo)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--format npy needs a regular file"), "{err}");
    assert!(o.stdout.is_empty());
}
