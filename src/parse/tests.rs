//! Tests for the G-code parser.

use super::*;

#[test]
fn corpus_dump() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus");
    let Ok(rd) = std::fs::read_dir(&dir) else {
        return;
    };
    let mut names: Vec<_> = rd.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    names.sort();
    for p in names {
        if p.extension().is_some_and(|e| e == "md") {
            continue;
        }
        let src = std::fs::read(&p).unwrap();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        for ign in [false, true] {
            let o = ParseOptions {
                ignore_extra_axes: ign,
                ..Default::default()
            };
            let t = std::time::Instant::now();
            match parse(&src, &name, &o) {
                Ok(pr) => println!(
                    "{name} ign={ign}: OK {} commands, {} lines, {} warnings {:?} ({:.1} MB/s)",
                    pr.commands.len(),
                    pr.lines,
                    pr.warnings.len(),
                    pr.warnings.first(),
                    src.len() as f64 / t.elapsed().as_secs_f64() / 1e6
                ),
                Err(e) => println!("{name} ign={ign}: ERR\n{e}"),
            }
        }
    }
}
