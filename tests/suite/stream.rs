//! The renderer, fed by the streaming pipeline and by a plan in memory, against the
//! reference evaluator (tests/suite/oracle.rs): same sample count, same first index,
//! every coordinate within 1e-9 mm, on random paths of many sizes and modes.

use super::common::{paper_with, plan_text, random_path, Rng};
use super::oracle;
use cornerplan::compensate::Butterworth;
use cornerplan::machine::{CompensationMethod, Machine, ShaperKind, ShaperMode};
use cornerplan::parse::ParseOptions;
use cornerplan::stream::{self, Collect};

/// Every row of `got` within 1e-9 mm of `want`, the same count and first index.
fn assert_rows(what: &str, got: (i64, &[[f64; 3]]), want: (i64, &[[f64; 3]])) {
    assert_eq!(
        got.1.len(),
        want.1.len(),
        "{what}: sample count (first {} vs oracle {})",
        got.0,
        want.0
    );
    assert_eq!(got.0, want.0, "{what}: first index");
    for (i, (a, b)) in got.1.iter().zip(want.1).enumerate() {
        for k in 0..3 {
            assert!(
                (a[k] - b[k]).abs() <= 1e-9,
                "{what}: row {i} axis {k}: {} vs oracle {}",
                a[k],
                b[k]
            );
        }
    }
}

pub fn compare(text: &str, machine: &Machine) {
    let mem = plan_text(text, machine);
    let filter = Butterworth::for_machine(machine, &mem.shaping);
    let (first, rows) = oracle::render(
        &mem.plan,
        &mem.shaping,
        filter.as_ref(),
        machine.sample_period_s,
    );
    let traj = &mem.trajectory;
    assert_rows("in memory", (traj.first_index, &traj.rows), (first, &rows));
    let mut sink = Collect::default();
    let summary = stream::run(
        text.as_bytes(),
        "test.nc",
        machine,
        &ParseOptions::default(),
        &mut sink,
    )
    .expect("streams");
    assert_eq!(summary.blocks, mem.plan.path.blocks.len());
    assert_eq!(summary.first_index, first);
    assert_rows(
        "streamed",
        (sink.first_index.unwrap(), &sink.rows),
        (first, &rows),
    );
    let mem_warn: Vec<_> = mem.warnings.iter().map(|w| w.line).collect();
    let str_warn: Vec<_> = summary.warnings.iter().map(|w| w.line).collect();
    assert_eq!(str_warn, mem_warn, "warning lines");
}

/// A random walk with occasional dwells, pauses and plunges, so runs and safety stops
/// cut the stream too.
fn mixed_path(seed: u64, n: usize) -> String {
    let mut rng = Rng(seed);
    let mut s = String::from("G21 G90 G94\nG1 F6000\n");
    let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        h += rng.range(-70.0, 70.0).to_radians();
        let len = rng.range(0.05, 4.0);
        x += len * h.cos();
        y += len * h.sin();
        s.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
        let r = rng.uniform();
        if r < 0.002 {
            s.push_str("G4 P0.3\n");
        } else if r < 0.004 {
            s.push_str("G1 Z1\nG1 Z0\n");
        } else if r < 0.005 && i % 2 == 0 {
            s.push_str("M0\n");
        }
    }
    s.push_str("M2\n");
    s
}

/// Long segments (15–60 mm) with corners of 15–100°, mixed with runs of short chords:
/// fast enough at the corners that δ̂ binds and the regulation lowers k often.
fn regulated_path(seed: u64, n: usize) -> String {
    let mut rng = Rng(seed);
    let mut s = String::from("G21 G90 G94\nG1 F6000\n");
    let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        let chords = (i / 50) % 3 == 2;
        let (len, turn) = if chords {
            (rng.range(0.2, 0.8), rng.range(-8.0, 8.0))
        } else {
            let t = rng.range(15.0, 100.0);
            (
                rng.range(15.0, 60.0),
                if rng.uniform() < 0.5 { -t } else { t },
            )
        };
        h += turn.to_radians();
        x += len * h.cos();
        y += len * h.sin();
        s.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
    }
    s.push_str("M2\n");
    s
}

#[test]
fn stream_equals_memory_on_regulated_paths() {
    for (seed, n) in [(61, 10), (62, 100), (63, 700)] {
        for mode in [ShaperMode::PerAxis, ShaperMode::Common] {
            for tol in [1.0, 3.0, 10.0] {
                compare(&regulated_path(seed, n), &paper_with(mode, tol));
            }
        }
    }
}

#[test]
fn stream_equals_memory_on_random_walks() {
    for (seed, n) in [(1, 1), (2, 3), (3, 20), (4, 200), (5, 1500), (6, 6000)] {
        for mode in [ShaperMode::PerAxis, ShaperMode::Common] {
            for tol in [3.0, 10.0] {
                compare(&random_path(seed, n, 60.0), &paper_with(mode, tol));
            }
        }
    }
}

#[test]
fn stream_equals_memory_with_dwells_plunges_and_pauses() {
    for (seed, n) in [(11, 50), (12, 800), (13, 5000)] {
        compare(&mixed_path(seed, n), &paper_with(ShaperMode::PerAxis, 3.0));
        compare(&mixed_path(seed, n), &paper_with(ShaperMode::Common, 10.0));
    }
}

#[test]
fn stream_equals_memory_unshaped_and_uncompensated() {
    let text = random_path(21, 3000, 45.0);
    let mut m = Machine::paper();
    m.shaper = ShaperKind::None;
    compare(&text, &m);
    let mut m = Machine::paper();
    m.compensation.enabled = false;
    compare(&text, &m);
}

/// The paper's compensation (`compensation.method` "paper"): lead-in and tail, chunked
/// backward pass, against the oracle's whole-run zero-phase filter.
#[test]
fn stream_equals_memory_with_the_papers_compensation() {
    let mut m = paper_with(ShaperMode::PerAxis, 3.0);
    m.compensation.method = CompensationMethod::Paper;
    compare(&random_path(71, 2000, 60.0), &m);
    compare(&mixed_path(72, 800), &m);
    m.shaper_mode = ShaperMode::Common;
    compare(&regulated_path(73, 300), &m);
}

/// Long straight stretches at full speed with a tight tolerance: long runs with many
/// compensation chunks and a regulation that lowers many junctions.
#[test]
fn stream_equals_memory_on_a_long_dense_program() {
    compare(
        &random_path(31, 40_000, 20.0),
        &paper_with(ShaperMode::Common, 3.0),
    );
}

/// The overlap of the chunked backward pass, derived from the filter's decay, on the
/// paper's machine: the Butterworth at 4.78 Hz has its slowest pole pair at radius
/// √0.97728 ≈ 0.98856, so a 1e-12 mm bound on |d| ≤ Vmax·settle ≈ 4.2 mm needs a few
/// thousand samples (a few seconds at 1 kHz), and every chunk keeps more than that.
#[test]
fn overlap_follows_the_filter_decay() {
    let m = Machine::paper();
    let shaping = cornerplan::shape::AxisShaping::for_machine(&m);
    let f = cornerplan::compensate::Butterworth::for_machine(&m, &shaping).unwrap();
    let d_max = m.max_feed_mm_s * shaping.settle_s();
    let overlap = f.overlap(d_max, 1e-12);
    // r^M·(polynomial) must fall by about ln(4.2·gain/1e-12)/(−ln r) ≈ 2500 samples.
    let r = f.sections.iter().map(|s| s[5].sqrt()).fold(0.0, f64::max);
    let lower = ((1e-12 / d_max).ln() / r.ln()) as usize;
    assert!(
        overlap > lower && overlap < 3 * lower,
        "{overlap} vs {lower}"
    );
    assert!(overlap < cornerplan::stream::render::CHUNK);
    // A tighter tolerance needs a longer overlap.
    assert!(f.overlap(d_max, 1e-15) > overlap);
}

/// halstreamer and npy through the CLI's streaming path agree with the CSV.
#[test]
fn stream_formats_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let prog = dir.path().join("p.nc");
    std::fs::write(&prog, random_path(41, 300, 50.0)).unwrap();
    let bin = env!("CARGO_BIN_EXE_cornerplan");
    let run = |fmt: &str, out: &str| {
        let o = std::process::Command::new(bin)
            .arg(&prog)
            .args(["--format", fmt, "-o"])
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run("csv", "a.csv");
    run("halstreamer", "a.hal");
    run("npy", "a.npy");
    let csv = std::fs::read_to_string(dir.path().join("a.csv")).unwrap();
    let hal = std::fs::read_to_string(dir.path().join("a.hal")).unwrap();
    let csv_rows: Vec<&str> = csv.lines().skip(1).collect();
    let hal_rows: Vec<&str> = hal.lines().collect();
    assert_eq!(csv_rows.len(), hal_rows.len());
    for (c, h) in csv_rows.iter().zip(&hal_rows) {
        let pos: Vec<&str> = c.split(',').skip(1).collect();
        assert_eq!(pos.join(" "), *h);
    }
    let npy = std::fs::read(dir.path().join("a.npy")).unwrap();
    let header = cornerplan::write::NPY_HEADER_LEN;
    assert_eq!((npy.len() - header) % 24, 0);
    assert_eq!((npy.len() - header) / 24, csv_rows.len());
    let dict = String::from_utf8_lossy(&npy[10..header]).replace(' ', "");
    assert!(
        dict.contains(&format!("'shape':({},3)", csv_rows.len())),
        "{dict}"
    );
    let last = &npy[npy.len() - 24..];
    let x = f64::from_le_bytes(last[8..16].try_into().unwrap());
    let want: f64 = csv_rows
        .last()
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    assert!((x - want).abs() < 1e-6);
}

/// A long program where the regulation lowers many corners (ops inside the window, some
/// walking back): the streamed plan is still the whole-program plan.
#[test]
fn stream_equals_memory_with_heavy_regulation() {
    let text = regulated_path(51, 6_000);
    let m = paper_with(ShaperMode::PerAxis, 3.0);
    compare(&text, &m);
    let (_, ops) = stream::plan_only(
        text.as_bytes(),
        "test.nc",
        &m,
        &ParseOptions::default(),
        |_, _| {},
    )
    .unwrap();
    assert!(ops > 1_000, "the regulation lowered only {ops} times");
    // Junction speeds as handed out equal the in-memory plan's, bit for bit.
    let mem = plan_text(&text, &m);
    let mut speeds = Vec::new();
    stream::plan_only(
        text.as_bytes(),
        "test.nc",
        &m,
        &ParseOptions::default(),
        |j, v| {
            assert_eq!(j, speeds.len());
            speeds.push(v)
        },
    )
    .unwrap();
    assert_eq!(speeds, mem.plan.speeds);
}
