//! Cycle time in mm mode against the paper's Eq. 17 mode at comparable deviation.
//!
//! For each program: plan with `--tolerance-mm D` (default 0.05), then find by bisection
//! (on a log scale, 40 steps between 1e-6 and 100 mm²) the largest δ̂ tolerance whose
//! written command also stays within D everywhere (measured the same way, the largest
//! distance near any junction), and print both cycle times beside the default (10 mm²).
//!
//!     cargo run --release --example tolerance_compare [D] [FILES…]
//!
//! Without files: data/paths/{star,pi,mu}.nc and, when ../shared/corpus is there, the
//! corpus programs that plan.

use cornerplan::machine::Machine;
use cornerplan::parse::ParseOptions;
use cornerplan::pipeline::{self, Output};
use cornerplan::tolerance_mm;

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
    let mut args = std::env::args().skip(1);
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
