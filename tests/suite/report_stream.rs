//! The streamed report (`cornerplan::report::ReportSink`, written as the stream goes)
//! against the report of the whole program held in memory (`pipeline::report`, the code
//! path every report went through before): the same content, value for value, in both
//! forms, on the shipped paths, random paths in every shaper mode, and corpus files.
//! Integers, strings and nulls are equal; real numbers equal to 1e-9 relative (the
//! streamed plan's sums start at its window, the in-memory plan's at the program's start,
//! which moves the last bits).

use super::common::{paper_with, plan_text, random_path, read, root, shipped_path};
use cornerplan::machine::{Machine, ShaperMode};
use cornerplan::parse::ParseOptions;
use cornerplan::pipeline;
use cornerplan::report::{MeasureSetup, ReportFormat, ReportHead, ReportSink};
use cornerplan::stream;
use serde_json::Value;

/// The streamed report of `text` in `format`, as the JSON value of the one-document form
/// (JSON Lines are put together into it).
fn streamed(text: &str, machine: &Machine, format: ReportFormat) -> Value {
    let mem = plan_text(text, machine);
    let fastest = mem
        .plan
        .path
        .blocks
        .iter()
        .map(|b| b.feed_mm_s)
        .fold(0.0, f64::max);
    let head = ReportHead {
        file: "test.nc".into(),
        machine: machine.name.clone(),
        shaper: pipeline::shaper_name(machine),
        compensation: cornerplan::compensate::Butterworth::for_machine(machine, &mem.shaping)
            .is_some(),
        period_s: machine.sample_period_s,
        tau_s: mem.shaping.tau_s,
    };
    let setup = MeasureSetup::new(&mem.shaping, fastest, machine.sample_period_s);
    let mut sink = ReportSink::new(
        Vec::new(),
        format,
        head,
        machine,
        setup,
        std::env::temp_dir(),
    );
    stream::run(
        text.as_bytes(),
        "test.nc",
        machine,
        &ParseOptions::default(),
        &mut sink,
    )
    .expect("streams");
    let bytes = sink.into_inner();
    match format {
        ReportFormat::Json => serde_json::from_slice(&bytes).expect("one JSON document"),
        ReportFormat::Jsonl => {
            let mut doc = serde_json::Map::new();
            let (mut junctions, mut stops, mut runs) = (vec![], vec![], vec![]);
            for line in String::from_utf8(bytes).unwrap().lines() {
                let v: Value = serde_json::from_str(line).expect("a JSON line");
                let (key, value) = v.as_object().unwrap().iter().next().unwrap();
                match key.as_str() {
                    "report" => doc.extend(value.as_object().unwrap().clone()),
                    "junction" => junctions.push(value.clone()),
                    "stop" => stops.push(value.clone()),
                    "run" => runs.push(value.clone()),
                    "end" => doc.extend(value.as_object().unwrap().clone()),
                    other => panic!("unknown line kind {other}"),
                }
            }
            doc.insert("junctions".into(), Value::Array(junctions));
            doc.insert("stops".into(), Value::Array(stops));
            doc.insert("runs".into(), Value::Array(runs));
            Value::Object(doc)
        }
    }
}

/// Today's report of the whole program in memory.
fn in_memory(text: &str, machine: &Machine) -> Value {
    let out = plan_text(text, machine);
    serde_json::to_value(pipeline::report(&out, "test.nc", machine)).unwrap()
}

/// The path and both values of the first place where `got` and `want` differ.
fn first_difference(path: &str, got: &Value, want: &Value) -> Option<String> {
    match (got, want) {
        (Value::Object(g), Value::Object(w)) => {
            for (k, v) in w {
                let here = format!("{path}.{k}");
                match g.get(k) {
                    None => return Some(format!("{here}: missing")),
                    Some(gv) => {
                        if let Some(d) = first_difference(&here, gv, v) {
                            return Some(d);
                        }
                    }
                }
            }
            g.keys()
                .find(|k| !w.contains_key(*k))
                .map(|k| format!("{path}.{k}: not in the in-memory report"))
        }
        (Value::Array(g), Value::Array(w)) => {
            for (i, (gv, wv)) in g.iter().zip(w).enumerate() {
                if let Some(d) = first_difference(&format!("{path}[{i}]"), gv, wv) {
                    return Some(d);
                }
            }
            (g.len() != w.len()).then(|| format!("{path}: {} items, not {}", g.len(), w.len()))
        }
        (Value::Number(g), Value::Number(w)) if g.is_f64() || w.is_f64() => {
            let (a, b) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            // The streamed plan is the whole-program plan to rounding: its window starts
            // elsewhere, so sums run from another origin (the rows agree to 1e-9 mm too,
            // tests/suite/stream.rs).
            let close = (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0);
            (!close).then(|| format!("{path}: streamed {a}, in memory {b}"))
        }
        _ => (got != want).then(|| format!("{path}: streamed {got}, in memory {want}")),
    }
}

fn same_report(what: &str, text: &str, machine: &Machine) {
    let want = in_memory(text, machine);
    for format in [ReportFormat::Json, ReportFormat::Jsonl] {
        let got = streamed(text, machine, format);
        for key in ["runs", "stops"] {
            if let Some(d) = first_difference(key, &got[key], &want[key]) {
                panic!("{what} ({format:?}): {d}");
            }
        }
        if let Some(d) = first_difference("", &got, &want) {
            panic!("{what} ({format:?}): {d}");
        }
    }
}

#[test]
fn streamed_report_is_the_in_memory_report_on_the_shipped_paths() {
    for name in ["star.nc", "pi.nc", "mu.nc"] {
        let text = read(&shipped_path(name));
        for mode in [ShaperMode::PerAxis, ShaperMode::Common] {
            same_report(name, &text, &paper_with(mode, 0.003));
        }
    }
}

#[test]
fn streamed_report_is_the_in_memory_report_on_random_paths() {
    for (seed, n) in [(1u64, 50usize), (2, 400), (3, 3000)] {
        let text = random_path(seed, n, 150.0);
        same_report(&format!("random {seed}"), &text, &Machine::paper());
    }
}

#[test]
fn streamed_report_is_the_in_memory_report_on_corpus_files() {
    let dir = root().join("../shared/corpus");
    if !dir.is_dir() {
        eprintln!("corpus folder {} not found: skipped", dir.display());
        return;
    }
    for name in ["ugs-gates-cambam.nc", "ugs-shapeoko-pycam.ngc"] {
        let text = read(&dir.join(name));
        same_report(name, &text, &Machine::paper());
    }
}
