//! Whole-program benchmark of the streaming pipeline on large generated programs.
//!
//! Run (release; the CLI binary is measured too, so build both):
//!   cargo build --release --bin cornerplan --example bench_large
//!   target/release/examples/bench_large [SEGMENTS...]      (default: 10000 1000000 10000000)
//!
//! For each size it writes a deterministic engraving-like program (smooth random curves of
//! 0.1–0.5 mm chords at F6000 with a retract and plunge every 5000 segments) to a temporary
//! folder, then, each in a fresh child process so that peak memory is its own, with the
//! outputs of the previous step deleted and `sync`ed first (so that no write-back of an
//! earlier file competes):
//! - `plan`: parse and plan only (junction speeds) → blocks/s;
//! - `cli`: the real binary, `cornerplan PROGRAM -o out.csv` (parse, plan, shape,
//!   compensate, CSV to a file, encoding on all cores) → samples/s, peak RSS (VmHWM of the
//!   child, read every 5 ms while it runs), CPU seconds;
//! - `produce`: the library's streaming pipeline without writing (rows dropped) →
//!   samples/s of the planning side;
//! - `fmt`: format and write the same rows alone, with the same parallel writer (read back
//!   from an .npy of them, written beforehand and not timed) → samples/s, and the ratio
//!   cli/fmt.
//!
//! `BENCH_TOLERANCE=0.3` plans with that δ̂ tolerance (mm²) instead of the default 10, so
//! that the regulation lowers most corners (plan and produce only).
//!
//! Instruction counts (repeatable on a shared machine):
//!   bench_large --gen 100000 /tmp/p.nc
//!   valgrind --tool=callgrind bench_large --child produce /tmp/p.nc /dev/null
//!
//! Then a batch: 16 copies of a 50 000-segment program in one folder, run by the CLI's
//! batch mode with `--jobs 1` and then with one job per core; it prints both wall times,
//! the speed-up and the CPU seconds per wall second of each.

use cornerplan::machine::Machine;
use cornerplan::parse::ParseOptions;
use cornerplan::stream::{self, RowSink};
use cornerplan::write::{npy_header, with_parallel_writer, Format, Layout, NPY_HEADER_LEN};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn generate(path: &Path, segments: usize) {
    let mut w = BufWriter::with_capacity(1 << 20, File::create(path).unwrap());
    writeln!(w, "G21 G90 G94\nG0 X0 Y0 Z1\nG1 Z0 F6000").unwrap();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut x, mut y, mut h, mut turn) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..segments {
        turn = (turn + (rng.next() - 0.5) * 4.0).clamp(-12.0, 12.0);
        h += turn.to_radians();
        let len = 0.1 + 0.4 * rng.next();
        x += len * h.cos();
        y += len * h.sin();
        // Stay within a 200 mm square: turn back toward the middle.
        if x.abs() > 100.0 || y.abs() > 100.0 {
            h = (-y).atan2(-x);
        }
        writeln!(w, "G1 X{x:.4} Y{y:.4}").unwrap();
        if i % 5000 == 4999 {
            writeln!(w, "G1 Z1\nG1 Z0").unwrap();
        }
    }
    writeln!(w, "M2").unwrap();
}

fn peak_rss_kb() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn threads() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get())
}

/// Child: one measurement, printed as `key=value` words.
fn child(mode: &str, input: &Path, out: &Path) {
    let mut m = Machine::paper();
    // BENCH_TOLERANCE=0.3 (mm²) makes the regulation lower most corners.
    if let Some(t) = std::env::var("BENCH_TOLERANCE")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        m.tolerance_mm2 = t;
    }
    let opts = ParseOptions::default();
    let src = || BufReader::with_capacity(1 << 20, File::open(input).unwrap());
    let t0 = Instant::now();
    match mode {
        "plan" => {
            let mut sum = 0.0;
            let (blocks, ops) =
                stream::plan_only(src(), "bench.nc", &m, &opts, |_, v| sum += v).unwrap();
            let dt = t0.elapsed().as_secs_f64();
            println!(
                "blocks={blocks} ops={ops} secs={dt:.3} blocks_per_s={:.0} rss_kb={} check={sum:.3}",
                blocks as f64 / dt,
                peak_rss_kb()
            );
        }
        "npy" => {
            let format = Format::Npy;
            let layout = Layout::new(format, true, 6, m.sample_period_s);
            // As the CLI: pieces larger than the buffer go straight to the file.
            let w = BufWriter::with_capacity(1 << 14, File::create(out).unwrap());
            let (res, rows, w) = with_parallel_writer(w, layout, threads(), |sink| {
                stream::run(src(), "bench.nc", &m, &opts, sink)
            });
            let summary = res.unwrap();
            let mut f = w.unwrap().into_inner().unwrap();
            if format == Format::Npy {
                use std::io::{Seek, SeekFrom};
                f.seek(SeekFrom::Start(0)).unwrap();
                f.write_all(&npy_header(rows, 4)).unwrap();
            }
            drop(f);
            let dt = t0.elapsed().as_secs_f64();
            println!(
                "blocks={} samples={rows} secs={dt:.3} samples_per_s={:.0} blocks_per_s={:.0} rss_kb={} window={}",
                summary.blocks,
                rows as f64 / dt,
                summary.blocks as f64 / dt,
                peak_rss_kb(),
                summary.max_window_blocks
            );
        }
        "produce" => {
            // Parse, plan, shape and compensate; the rows are dropped.
            struct Drop(u64);
            impl RowSink for Drop {
                fn rows(&mut self, _: i64, rows: &[[f64; 3]]) -> std::io::Result<()> {
                    self.0 += rows.len() as u64;
                    Ok(())
                }
            }
            let mut sink = Drop(0);
            let summary = stream::run(src(), "bench.nc", &m, &opts, &mut sink).unwrap();
            let dt = t0.elapsed().as_secs_f64();
            println!(
                "samples={} secs={dt:.3} samples_per_s={:.0} ops={}",
                sink.0,
                sink.0 as f64 / dt,
                summary.regulation_ops
            );
        }
        "fmt" => {
            // Rows from the .npy written by "npy"; formatted and written as "run" does.
            let mut r = BufReader::with_capacity(1 << 20, File::open(input).unwrap());
            let mut header = vec![0u8; NPY_HEADER_LEN];
            r.read_exact(&mut header).unwrap();
            let layout = Layout::new(Format::Csv, true, 6, m.sample_period_s);
            // As the CLI: pieces larger than the buffer go straight to the file.
            let w = BufWriter::with_capacity(1 << 14, File::create(out).unwrap());
            let t0 = Instant::now();
            let (_, rows, w) = with_parallel_writer(w, layout, threads(), |sink| {
                let mut raw = vec![0u8; 32 * 65536];
                let mut rows = Vec::with_capacity(65536);
                let mut first = None;
                loop {
                    let mut got = 0;
                    while got < raw.len() {
                        match r.read(&mut raw[got..]).unwrap() {
                            0 => break,
                            n => got += n,
                        }
                    }
                    if got == 0 {
                        break;
                    }
                    rows.clear();
                    for rec in raw[..got].chunks_exact(32) {
                        let v = |k: usize| {
                            f64::from_le_bytes(rec[k * 8..k * 8 + 8].try_into().unwrap())
                        };
                        if first.is_none() {
                            first = Some((v(0) / m.sample_period_s).round() as i64);
                        }
                        rows.push([v(1), v(2), v(3)]);
                    }
                    let f = first.unwrap();
                    sink.rows(f, &rows).unwrap();
                    first = Some(f + rows.len() as i64);
                }
            });
            w.unwrap();
            let dt = t0.elapsed().as_secs_f64();
            println!(
                "samples={rows} secs={dt:.3} samples_per_s={:.0}",
                rows as f64 / dt
            );
        }
        _ => panic!("unknown mode {mode}"),
    }
}

fn measure(mode: &str, input: &Path, out: &Path) -> String {
    let exe = std::env::current_exe().unwrap();
    let o = Command::new(exe)
        .args(["--child", mode])
        .arg(input)
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap().trim().to_string()
}

/// Deletes `files` and waits for the disk to take what is still in the page cache.
fn flush_disk(files: &[&Path]) {
    for f in files {
        let _ = std::fs::remove_file(f);
    }
    let _ = Command::new("sync").status();
}

struct CliRun {
    secs: f64,
    rss_kb: u64,
    cpu_s: f64,
}

/// CPU seconds of the waited-for children of this process (utime + stime of
/// /proc/self/stat, in clock ticks of 1/100 s).
fn children_cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name in parentheses: cutime and cstime are the 14th and
    // 15th of them.
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest
        .split_whitespace()
        .map(|w| w.parse().unwrap_or(0.0))
        .collect();
    (f.get(13).unwrap_or(&0.0) + f.get(14).unwrap_or(&0.0)) / 100.0
}

/// Runs the CLI binary (next to this example's folder) with `args`: wall time, peak RSS
/// and CPU time.
fn measure_cli(args: &[&std::ffi::OsStr]) -> CliRun {
    let exe = std::env::current_exe().unwrap();
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join("cornerplan");
    assert!(
        bin.exists(),
        "{} not found: build it with `cargo build --release --bin cornerplan`",
        bin.display()
    );
    let cpu0 = children_cpu_s();
    let t0 = Instant::now();
    let mut child = Command::new(&bin)
        .args(args)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status = format!("/proc/{}/status", child.id());
    let mut rss_kb = 0;
    let code = loop {
        if let Some(code) = child.try_wait().unwrap() {
            break code;
        }
        let s = std::fs::read_to_string(&status).unwrap_or_default();
        if let Some(v) = s
            .lines()
            .find(|l| l.starts_with("VmHWM:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
        {
            rss_kb = rss_kb.max(v);
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    let secs = t0.elapsed().as_secs_f64();
    assert!(code.success(), "cornerplan {args:?} failed");
    CliRun {
        secs,
        rss_kb,
        cpu_s: children_cpu_s() - cpu0,
    }
}

fn field(s: &str, key: &str) -> f64 {
    s.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")))
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--gen") {
        // Just the program: `--gen SEGMENTS FILE` (for valgrind runs of `--child produce`).
        generate(Path::new(&args[2]), args[1].parse().expect("segments"));
        return;
    }
    if args.first().map(String::as_str) == Some("--child") {
        child(&args[1], Path::new(&args[2]), Path::new(&args[3]));
        return;
    }
    let sizes: Vec<usize> = if args.is_empty() {
        vec![10_000, 1_000_000, 10_000_000]
    } else {
        args.iter()
            .map(|a| a.parse().expect("segment counts"))
            .collect()
    };
    let dir = std::env::temp_dir().join(format!("cornerplan-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    println!("{} threads; folder {}", threads(), dir.display());
    let mut programs: Vec<(usize, PathBuf)> = Vec::new();
    for &n in &sizes {
        let p = dir.join(format!("prog_{n}.nc"));
        generate(&p, n);
        programs.push((n, p));
        let csv = dir.join("out.csv");
        let npy = dir.join("out.npy");
        let plan = measure("plan", &programs.last().unwrap().1, &csv);
        flush_disk(&[&csv]);
        let cli = measure_cli(&[
            programs.last().unwrap().1.as_os_str(),
            "-o".as_ref(),
            csv.as_os_str(),
        ]);
        flush_disk(&[&csv]);
        let produce = measure("produce", &programs.last().unwrap().1, &csv);
        measure("npy", &programs.last().unwrap().1, &npy);
        flush_disk(&[]);
        let fmt = measure("fmt", &npy, &csv);
        let samples = field(&produce, "samples");
        let ratio = cli.secs / field(&fmt, "secs");
        println!("{n:>9} segments  plan: {plan}");
        println!(
            "{n:>9} segments  cli:  samples={samples} secs={:.3} samples_per_s={:.0} rss_kb={} cpu_s={:.2}",
            cli.secs,
            samples / cli.secs,
            cli.rss_kb,
            cli.cpu_s
        );
        println!("{n:>9} segments  produce (no output): {produce}");
        println!("{n:>9} segments  fmt:  {fmt}  cli/fmt={ratio:.2}");
        flush_disk(&[&csv, &npy, &dir.join(format!("prog_{n}.nc"))]);
        programs.last_mut().unwrap().1 = PathBuf::new();
    }
    // Batch: many files of a typical size, one job and then one job per core.
    let files = 16;
    let src = dir.join("batch");
    std::fs::create_dir_all(&src).unwrap();
    for i in 0..files {
        generate(&src.join(format!("f{i:02}.nc")), 50_000);
    }
    let out = dir.join("batch_out");
    let mut secs = Vec::new();
    for jobs in [1, threads()] {
        let _ = std::fs::remove_dir_all(&out);
        flush_disk(&[]);
        let jobs_arg = jobs.to_string();
        let r = measure_cli(&[
            src.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--jobs".as_ref(),
            jobs_arg.as_ref(),
            "--quiet".as_ref(),
        ]);
        println!(
            "batch {files} x 50000 segments, --jobs {jobs}: {:.2} s, CPU {:.2} s ({:.2} cores busy), rss_kb={}",
            r.secs,
            r.cpu_s,
            r.cpu_s / r.secs,
            r.rss_kb
        );
        secs.push(r.secs);
    }
    println!(
        "batch speed-up with {} jobs: {:.2}",
        threads(),
        secs[0] / secs[1]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
