//! Cycle time in mm mode against the paper's Eq. 17 mode at comparable deviation.
//!
//! For each program: plan with `--tolerance-mm D` (default 0.05), then find by bisection
//! (on a log scale, 40 steps between 1e-6 and 100 mm²) the largest δ̂ tolerance whose
//! written command also stays within D everywhere (measured the same way, the largest
//! distance near any junction), and print both cycle times beside the default (10 mm²).
//!
//!     cargo run --release --example tolerance_compare [D] [FILES…]
//!
//! With `--search` first, it compares instead the streamed mm search (a sliding window of
//! blocks, at its default round size and at 128 blocks a round, so that even short
//! programs are searched in several windows) with the whole-program oracle (every pass
//! renders everything): passes, samples rendered over all passes, wall time, the largest
//! measured deviation of each, and the largest difference of a junction speed between
//! them, relative and in units of the search's bracket there (max(1 % of the speed,
//! 0.5 mm/s)); every junction more than a bracket apart is named on standard error:
//!
//!     cargo run --release --example tolerance_compare -- --search [D] [FILES…]
//!
//! Without files: data/paths/{star,pi,mu}.nc and, when ../shared/corpus is there, the
//! corpus programs that plan.

use cornerplan::machine::Machine;
use cornerplan::parse::parse;
use cornerplan::parse::ParseOptions;
use cornerplan::pipeline::{self, Output};
use cornerplan::plan::{build_path, Planner};
use cornerplan::shape::AxisShaping;
use cornerplan::tolerance_mm::{self, oracle, streamed, Rendering};
use cornerplan::tolerance_mm::{MIN_SPEED_MM_S, SPEED_RESOLUTION};
use std::time::Instant;

fn plan(text: &[u8], machine: &Machine) -> Output {
    pipeline::run(text, "program", machine, &ParseOptions::default()).expect("plans")
}

fn cycle(out: &Output) -> f64 {
    let t = &out.trajectory;
    let r = t.runs.last().unwrap();
    t.time(r.offset) + r.motion_s
}

fn max_deviation(out: &Output) -> f64 {
    let measured = match &out.tolerance {
        Some(t) => t.measured_mm.clone(),
        None => tolerance_mm::measure(&out.plan, &out.trajectory, &out.shaping),
    };
    measured.into_iter().fold(0.0, f64::max)
}

fn main() {
    let mut args = std::env::args().skip(1).peekable();
    let search = args.next_if(|a| a == "--search").is_some();
    let d: f64 = args.next().map_or(0.05, |s| s.parse().expect("D in mm"));
    let mut files: Vec<String> = args.collect();
    if files.is_empty() {
        files = ["star.nc", "pi.nc", "mu.nc"]
            .iter()
            .map(|f| format!("data/paths/{f}"))
            .collect();
        let corpus = std::path::Path::new("../shared/corpus");
        if corpus.is_dir() {
            for f in [
                "lcnc-lhchips4-3d.ngc",
                "lcnc-rgh-inch.ngc",
                "lcnc-trochoidal-gcmc.ngc",
                "ugs-arc-rword-sketchucam.gcode",
                "ugs-gates-cambam.nc",
                "ugs-shapeoko-pycam.ngc",
            ] {
                files.push(corpus.join(f).display().to_string());
            }
        }
    }
    if search {
        return compare_search(d, &files);
    }
    println!("D = {d} mm; cycle time = programmed motion, s; deviation = largest measured, mm");
    println!(
        "| file | mm mode: cycle | max dev | passes | Eq. 17 within D: δ̂ tol (mm²) | cycle | max dev | mm vs Eq. 17 | Eq. 17 default 10 mm²: cycle | max dev |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for file in &files {
        let text = std::fs::read(file).expect("readable");
        let mut mm = Machine::paper();
        mm.tolerance_mm = Some(d);
        let out_mm = plan(&text, &mm);
        // Eq. 17 mode everywhere: the program's G64 P must not switch mm mode on.
        let src = strip_g64_p(&String::from_utf8_lossy(&text));
        let eq17 = |tol: f64| {
            let mut m = Machine::paper();
            m.tolerance_mm2 = tol;
            plan(src.as_bytes(), &m)
        };
        let default = eq17(10.0);
        let (mut lo, mut hi) = (1e-6f64.ln(), 100f64.ln());
        let mut best: Option<(f64, Output)> = None;
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            let out = eq17(mid.exp());
            if max_deviation(&out) <= d {
                lo = mid;
                best = Some((mid.exp(), out));
            } else {
                hi = mid;
            }
        }
        let name = std::path::Path::new(file)
            .file_name()
            .unwrap()
            .to_string_lossy();
        let (tol, c, dev) = match &best {
            Some((tol, out)) => (
                format!("{tol:.4}"),
                format!("{:.3}", cycle(out)),
                format!("{:.4}", max_deviation(out)),
            ),
            None => ("none holds".into(), "–".into(), "–".into()),
        };
        let ratio = best.as_ref().map_or("–".into(), |(_, out)| {
            format!("{:+.1} %", 100.0 * (cycle(&out_mm) / cycle(out) - 1.0))
        });
        println!(
            "| {name} | {:.3} | {:.4} | {} | {tol} | {c} | {dev} | {ratio} | {:.3} | {:.4} |",
            cycle(&out_mm),
            max_deviation(&out_mm),
            out_mm.tolerance.as_ref().map_or(0, |t| t.passes),
            cycle(&default),
            max_deviation(&default),
        );
    }
}

/// Drops the P word of every G64 (the Eq. 17 mode runs the program as written otherwise).
fn strip_g64_p(src: &str) -> String {
    src.lines()
        .map(|l| {
            let upper = l.to_ascii_uppercase();
            match upper.find("G64") {
                Some(i) => {
                    let rest = &upper[i + 3..];
                    let rest = rest.trim_start();
                    if let Some(after) = rest.strip_prefix('P') {
                        let end = after
                            .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == ' '))
                            .unwrap_or(after.len());
                        format!("{}G64 {}", &l[..i], &after[end..])
                    } else {
                        l.to_string()
                    }
                }
                None => l.to_string(),
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The streamed search against the whole-program oracle on every file.
fn compare_search(d: f64, files: &[String]) {
    let mut machine = Machine::paper();
    machine.tolerance_mm = Some(d);
    println!("D = {d} mm; streamed search (rounds of {} and of 128 blocks) against the whole-program oracle", streamed::ROUND_BLOCKS);
    println!(
        "| file | junctions | oracle: passes | samples | s | streamed: passes | samples | s | 128-block rounds: passes | s | max dev oracle | streamed | worst speed diff: relative | / bracket |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let (mut worst_rel, mut worst_bracket) = (0.0f64, 0.0f64);
    for file in files {
        let text = std::fs::read(file).expect("reads the program");
        let opts = ParseOptions::default();
        let program = parse(&text, file, &opts).expect("parses");
        let shaping = AxisShaping::for_machine(&machine);
        let path = build_path(
            &program.commands,
            opts.start_mm,
            &machine,
            shaping.safety_pause_s(),
        );
        let planner = Planner::new(&machine, &shaping);
        let timed = |f: &dyn Fn() -> tolerance_mm::Outcome| {
            let t0 = Instant::now();
            let out = f();
            (out, t0.elapsed().as_secs_f64())
        };
        let whole = timed(&|| {
            oracle::plan_whole(&planner, path.clone(), &machine, &shaping, Rendering::Whole)
        });
        let rounds = [streamed::ROUND_BLOCKS, 128].map(|r| {
            timed(&|| streamed::plan_in_memory(&planner, path.clone(), &machine, &shaping, r))
        });
        let (mut rel, mut bracket) = (0.0f64, 0.0f64);
        for (r, (out, _)) in rounds.iter().enumerate() {
            for (j, (&a, &b)) in whole.0.plan.speeds.iter().zip(&out.plan.speeds).enumerate() {
                let top = a.max(b);
                if top > 0.0 {
                    rel = rel.max((a - b).abs() / top);
                }
                let br = (a - b).abs() / (SPEED_RESOLUTION * top).max(MIN_SPEED_MM_S);
                if br > 1.0 {
                    eprintln!(
                        "  {file}: junction {j} (line {}) more than a bracket apart at rounds of {}: oracle {a:.4} mm/s, streamed {b:.4} (caps {:.4} / {:.4}, measured {:.5} / {:.5} mm)",
                        whole.0.plan.path.junctions[j].line,
                        [streamed::ROUND_BLOCKS, 128][r],
                        whole.0.caps_mm_s[j], out.caps_mm_s[j], whole.0.measured_mm[j], out.measured_mm[j]
                    );
                }
                bracket = bracket.max(br);
            }
        }
        worst_rel = worst_rel.max(rel);
        worst_bracket = worst_bracket.max(bracket);
        let dev = |o: &tolerance_mm::Outcome| o.measured_mm.iter().copied().fold(0.0, f64::max);
        println!(
            "| {} | {} | {} | {} | {:.2} | {} | {} | {:.2} | {} | {:.2} | {:.4} | {:.4} | {:.4} | {:.2} |",
            std::path::Path::new(file)
                .file_name()
                .unwrap()
                .to_string_lossy(),
            whole.0.plan.speeds.len(),
            whole.0.passes,
            whole.0.rendered_samples,
            whole.1,
            rounds[0].0.passes,
            rounds[0].0.rendered_samples,
            rounds[0].1,
            rounds[1].0.passes,
            rounds[1].1,
            dev(&whole.0),
            dev(&rounds[0].0),
            rel,
            bracket
        );
    }
    println!("worst over all files: relative {worst_rel:.4}, {worst_bracket:.2} brackets");
}
