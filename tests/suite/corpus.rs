//! The twelve real programs of ../shared/corpus (issue 5, item 3): each one either plans
//! to an output that passes the core checks, or is refused at the exact word of the
//! feature that is out of scope. Skipped when the corpus folder is not there.
//! docs/compatibility.md records the same outcomes.

use super::common::root;
use cornerplan::machine::{Machine, ShaperKind};
use cornerplan::parse::{parse, Command, ParseOptions};
use cornerplan::pipeline::{self, Output};
use std::path::PathBuf;

/// Every corpus file and whether it plans (with the default options).
pub const OUTCOMES: &[(&str, bool)] = &[
    ("asyncgcode-slic3r-3dprint.gcode", false),
    ("gcode-ncviewer-fusion-inch.gcode", true),
    ("gcoders-tweakie-nospace.gcode", false),
    ("grblplotter-abs-rel-g91.nc", false),
    ("lcnc-51meander-plasma.ngc", true),
    ("lcnc-cereal-vcarve.ngc", true),
    ("lcnc-lhchips4-3d.ngc", true),
    ("lcnc-rgh-inch.ngc", true),
    ("lcnc-trochoidal-gcmc.ngc", true),
    ("ugs-arc-rword-sketchucam.gcode", true),
    ("ugs-gates-cambam.nc", true),
    ("ugs-shapeoko-pycam.ngc", true),
];

/// The refused files: line, column, the word, and how the message starts.
const REFUSED: &[(&str, usize, usize, &str, &str)] = &[
    (
        "asyncgcode-slic3r-3dprint.gcode",
        21,
        5,
        "E0",
        "unsupported word E0 (extruder axis E of a 3D printer)",
    ),
    (
        "gcoders-tweakie-nospace.gcode",
        3,
        1,
        "G71",
        "unsupported word G71: in LinuxCNC G71 is a lathe roughing cycle",
    ),
    (
        "grblplotter-abs-rel-g91.nc",
        6,
        1,
        "G1",
        "G1 move without a feed rate",
    ),
];

fn corpus() -> Option<PathBuf> {
    let dir = root().join("../shared/corpus");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("corpus folder {} not found: skipped", dir.display());
        None
    }
}

/// The programmed end point: where the last move of the parsed program ends.
fn programmed_end(src: &[u8], name: &str) -> [f64; 3] {
    let p = parse(src, name, &ParseOptions::default()).unwrap();
    p.commands
        .iter()
        .rev()
        .find_map(|c| match c {
            Command::Move { end_mm, .. } => Some(*end_mm),
            _ => None,
        })
        .unwrap()
}

/// The core issue's output checks on one planned program.
fn check_planned(name: &str, out: &Output, end: [f64; 3], machine: &Machine) {
    let rows = &out.trajectory.rows;
    assert!(!rows.is_empty(), "{name}");
    assert!(
        rows.iter().all(|r| r.iter().all(|v| v.is_finite())),
        "{name}: a sample is not finite"
    );
    let last = rows.last().unwrap();
    assert_eq!(
        *last, end,
        "{name}: the output ends on the programmed end point"
    );
    let warned: Vec<usize> = out
        .warnings
        .iter()
        .filter(|w| w.message.contains("corner deviation"))
        .map(|w| w.line)
        .collect();
    for (j, jp) in out.plan.junctions.iter().enumerate() {
        let line = out.plan.path.junctions[j].line;
        assert!(
            jp.delta_mm2 <= machine.tolerance_mm2 || warned.contains(&line),
            "{name}: junction {j} (line {line}) has δ̂ {} > {} without a warning",
            jp.delta_mm2,
            machine.tolerance_mm2
        );
    }
}

#[test]
fn every_corpus_file_plans_or_is_refused_at_the_exact_word() {
    let Some(dir) = corpus() else { return };
    let names: Vec<String> = {
        let mut v: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| cornerplan::batch::is_gcode(std::path::Path::new(n)))
            .collect();
        v.sort();
        v
    };
    let listed: Vec<&str> = OUTCOMES.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, listed, "every corpus file has a recorded outcome");
    let shaped = Machine::paper();
    let mut unshaped = Machine::paper();
    unshaped.shaper = ShaperKind::None;
    let opts = ParseOptions::default();
    for &(name, plans) in OUTCOMES {
        let src = std::fs::read(dir.join(name)).unwrap();
        let result = pipeline::run(&src, name, &shaped, &opts);
        if !plans {
            let e = match result {
                Err(pipeline::Error::Parse(e)) => e,
                Err(e) => panic!("{name}: refused, but not by the parser: {e}"),
                Ok(_) => panic!("{name}: planned, but the table says it is refused"),
            };
            let &(_, line, col, word, msg) = REFUSED.iter().find(|r| r.0 == name).unwrap();
            assert_eq!((e.line, e.column), (line, col), "{name}: {e}");
            assert_eq!(e.word, word, "{name}: {e}");
            assert!(e.message.starts_with(msg), "{name}: {}", e.message);
            let shown = e.to_string();
            assert!(
                shown.starts_with(&format!("{name}:{line}:{col}: ")),
                "{shown}"
            );
            continue;
        }
        let out = result.unwrap_or_else(|e| panic!("{name}: {e}"));
        let end = programmed_end(&src, name);
        check_planned(name, &out, end, &shaped);

        // The unshaped command never exceeds Vmax between samples (3D path speed).
        let out = pipeline::run(&src, name, &unshaped, &opts).unwrap();
        assert_eq!(*out.trajectory.rows.last().unwrap(), end, "{name} unshaped");
        let t = out.trajectory.period_s;
        let vmax = unshaped.max_feed_mm_s;
        for (i, w) in out.trajectory.rows.windows(2).enumerate() {
            let d = ((w[1][0] - w[0][0]).powi(2)
                + (w[1][1] - w[0][1]).powi(2)
                + (w[1][2] - w[0][2]).powi(2))
            .sqrt();
            assert!(
                d / t <= vmax * (1.0 + 1e-9),
                "{name}: unshaped speed {} mm/s > Vmax {vmax} at sample {i}",
                d / t
            );
        }
    }
}

/// Decisions recorded in docs/compatibility.md: the refused files fail only on the
/// recorded feature. Once it is edited out (or a feed added), each plans and passes the
/// checks; the 3D print needs --ignore-extra-axes for its E words as well.
#[test]
fn refused_corpus_files_plan_once_the_named_feature_is_edited_out() {
    let Some(dir) = corpus() else { return };
    let machine = Machine::paper();
    for (name, from, to, ignore_extra) in [
        ("gcoders-tweakie-nospace.gcode", "G71", "G21", false),
        ("gcode-ncviewer-fusion-inch.gcode", "G53", "(G53)", false),
        ("lcnc-cereal-vcarve.ngc", "G53", "(G53)", false),
        ("lcnc-51meander-plasma.ngc", "G28", "(G28)", false),
        ("grblplotter-abs-rel-g91.nc", "G1 Z-5", "G1 Z-5 F100", false),
        ("asyncgcode-slic3r-3dprint.gcode", "G28", "(G28)", true),
    ] {
        let src = std::fs::read(dir.join(name)).unwrap();
        let text = String::from_utf8_lossy(&src).replace(from, to);
        let opts = ParseOptions {
            ignore_extra_axes: ignore_extra,
            ..ParseOptions::default()
        };
        let out = pipeline::run(text.as_bytes(), name, &machine, &opts)
            .unwrap_or_else(|e| panic!("{name} with {from} edited out: {e}"));
        let p = parse(text.as_bytes(), name, &opts).unwrap();
        let end = p
            .commands
            .iter()
            .rev()
            .find_map(|c| match c {
                Command::Move { end_mm, .. } => Some(*end_mm),
                _ => None,
            })
            .unwrap();
        check_planned(name, &out, end, &machine);
    }
}

/// LHchips4 writes F9991300 and F999800 on hundreds of lines: they are clamped to Vmax,
/// and said once.
#[test]
fn absurd_corpus_feeds_are_clamped_with_one_warning() {
    let Some(dir) = corpus() else { return };
    let src = std::fs::read(dir.join("lcnc-lhchips4-3d.ngc")).unwrap();
    let m = Machine::paper();
    let path = {
        let p = parse(&src, "lhchips4", &ParseOptions::default()).unwrap();
        cornerplan::plan::build_path(&p.commands, [0.0; 3], &m, 0.0)
    };
    assert!(path.blocks.iter().all(|b| b.feed_mm_s <= m.max_feed_mm_s));
    let feed: Vec<_> = path
        .warnings
        .iter()
        .filter(|w| w.message.starts_with("feed "))
        .collect();
    assert_eq!(feed.len(), 1, "{feed:?}");
    assert!(
        feed[0]
            .message
            .starts_with("feed 9991300 mm/min is above the machine's maximum 6000 mm/min: clamped"),
        "{}",
        feed[0].message
    );
}
