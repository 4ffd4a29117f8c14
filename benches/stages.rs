//! Criterion benchmarks per stage of the pipeline, on one deterministic program of short
//! chords (the whole-program figures come from `examples/bench_large.rs`).
//!
//! Run: `cargo bench --bench stages` (add `-- parse` etc. to pick one).

use cornerplan::machine::Machine;
use cornerplan::parse::{parse, ParseOptions};
use cornerplan::pipeline::{plan_commands, render_plan};
use cornerplan::stream::{self, RowSink};
use cornerplan::write::{Format, Layout};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;

fn program(segments: usize) -> String {
    let mut s = String::from("G21 G90 G94\nG1 F6000\n");
    let (mut x, mut y, mut h, mut turn, mut r) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 1u64);
    for _ in 0..segments {
        r ^= r << 13;
        r ^= r >> 7;
        r ^= r << 17;
        let u = (r >> 11) as f64 / (1u64 << 53) as f64;
        turn = (turn + (u - 0.5) * 4.0).clamp(-12.0, 12.0);
        h += turn.to_radians();
        let len = 0.1 + 0.4 * u;
        x += len * h.cos();
        y += len * h.sin();
        s.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
    }
    s.push_str("M2\n");
    s
}

struct Drop(u64);
impl RowSink for Drop {
    fn rows(&mut self, _: i64, rows: &[[f64; 3]]) -> std::io::Result<()> {
        self.0 += rows.len() as u64;
        Ok(())
    }
}

fn stages(c: &mut Criterion) {
    let n = 20_000;
    let text = program(n);
    let m = Machine::paper();
    let opts = ParseOptions::default();
    let mut g = c.benchmark_group("stages");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("parse", |b| {
        b.iter(|| parse(black_box(text.as_bytes()), "b.nc", &opts).unwrap())
    });
    let program = parse(text.as_bytes(), "b.nc", &opts).unwrap();
    g.bench_function("plan", |b| {
        b.iter(|| plan_commands(black_box(&program.commands), [0.0; 3], &m))
    });
    g.bench_function("parse+plan streaming", |b| {
        b.iter(|| stream::plan_only(text.as_bytes(), "b.nc", &m, &opts, |_, _| {}).unwrap())
    });
    let (plan, shaping) = plan_commands(&program.commands, [0.0; 3], &m);
    let traj = render_plan(&plan, &m, &shaping);
    g.throughput(Throughput::Elements(traj.rows.len() as u64));
    g.bench_function("shape+compensate (in memory)", |b| {
        b.iter(|| render_plan(black_box(&plan), &m, &shaping))
    });
    g.bench_function("whole pipeline streaming, rows dropped", |b| {
        b.iter(|| {
            let mut sink = Drop(0);
            stream::run(text.as_bytes(), "b.nc", &m, &opts, &mut sink).unwrap();
            sink.0
        })
    });
    let layout = Layout::new(Format::Csv, false, 6, m.sample_period_s);
    g.bench_function("format CSV (one thread)", |b| {
        let mut buf = Vec::with_capacity(traj.rows.len() * 32);
        b.iter(|| {
            buf.clear();
            layout.encode(&mut buf, traj.first_index, black_box(&traj.rows));
            buf.len()
        })
    });
    g.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
