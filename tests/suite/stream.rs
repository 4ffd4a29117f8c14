//! The streaming pipeline against the in-memory one (the oracle): same sample count, same
//! first index, every coordinate within 1e-9 mm, on random paths of many sizes and modes.

use super::common::{paper_with, plan_text, random_path, Rng};
use cornerplan::machine::{Machine, ShaperKind, ShaperMode};
use cornerplan::parse::ParseOptions;
use cornerplan::stream::{self, Collect};

fn compare(text: &str, machine: &Machine) {
    let mem = plan_text(text, machine);
    let mut sink = Collect::default();
    let summary = stream::run(
        text.as_bytes(),
        "test.nc",
        machine,
        &ParseOptions::default(),
        &mut sink,
    )
    .expect("streams");
    let traj = &mem.trajectory;
    assert_eq!(summary.blocks, mem.plan.path.blocks.len());
    assert_eq!(
        sink.rows.len(),
        traj.rows.len(),
        "sample count (stream first {:?}, memory first {})",
        sink.first_index,
        traj.first_index
    );
    assert_eq!(sink.first_index, Some(traj.first_index));
    assert_eq!(summary.first_index, traj.first_index);
    let mut worst = 0.0f64;
    for (i, (a, b)) in sink.rows.iter().zip(&traj.rows).enumerate() {
        for k in 0..3 {
            let e = (a[k] - b[k]).abs();
            worst = worst.max(e);
            assert!(
                e <= 1e-9,
                "row {i} axis {k}: stream {} vs memory {}",
                a[k],
                b[k]
            );
        }
    }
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

/// Long straight stretches at full speed with a tight tolerance: long runs with many
/// compensation chunks and a regulation that lowers many junctions.
#[test]
fn stream_equals_memory_on_a_long_dense_program() {
    compare(
        &random_path(31, 40_000, 20.0),
        &paper_with(ShaperMode::Common, 3.0),
    );
}
