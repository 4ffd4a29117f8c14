//! `--extra-axes carry` (issue 12, item 6): a 3D printer's E travels as an extra output
//! column, linear in the distance along each block and unshaped. The expected values are
//! the program's own E words (with G92's meaning: the machine value goes on through a
//! reset), checked at every written row against the programmed polyline.

use super::cli::cornerplan;
use super::common::root;

/// A Slic3r-like print: absolute E (M82), G92 E0 resets, E-only retractions and primes,
/// a travel move, a Z lift.
const PRINT: &str = "; generated like Slic3r
G21
G90
M82
G92 E0
G1 Z0.3 F7800
G1 E-2 F2400
G92 E0
G1 X10 Y5 F7800
G1 E2 F2400
G1 F1800
G1 X20 Y5 E2.5
G1 X20 Y15 E3.1
G1 X10 Y15 E3.9
G1 X10 Y5 E4.6
G1 E2.6 F2400
G0 X30 Y30
G1 E4.6
G1 X40 Y30 E5.2 F1800
M84
";

/// The programmed blocks of [`PRINT`]: start, end, E at the start and at the end (the
/// machine value: the programmed E plus the G92 offset, −2 from line 8 on). Between two
/// blocks E may step (the E-only lines).
const BLOCKS: &[([f64; 3], [f64; 3], f64, f64)] = &[
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.3], 0.0, 0.0),
    ([0.0, 0.0, 0.3], [10.0, 5.0, 0.3], -2.0, -2.0),
    ([10.0, 5.0, 0.3], [20.0, 5.0, 0.3], 0.0, 0.5),
    ([20.0, 5.0, 0.3], [20.0, 15.0, 0.3], 0.5, 1.1),
    ([20.0, 15.0, 0.3], [10.0, 15.0, 0.3], 1.1, 1.9),
    ([10.0, 15.0, 0.3], [10.0, 5.0, 0.3], 1.9, 2.6),
    ([10.0, 5.0, 0.3], [30.0, 30.0, 0.3], 0.6, 0.6),
    ([30.0, 30.0, 0.3], [40.0, 30.0, 0.3], 2.6, 3.2),
];

/// The fraction of the way along block `b` of point `p`, if `p` lies on it (within `eps`).
fn on_block(b: usize, p: [f64; 3], eps: f64) -> Option<f64> {
    let (s, e, _, _) = BLOCKS[b];
    let d: [f64; 3] = std::array::from_fn(|a| e[a] - s[a]);
    let len2: f64 = d.iter().map(|v| v * v).sum();
    let f = ((0..3).map(|a| (p[a] - s[a]) * d[a]).sum::<f64>() / len2).clamp(0.0, 1.0);
    let off: f64 = (0..3)
        .map(|a| (s[a] + d[a] * f - p[a]).powi(2))
        .sum::<f64>()
        .sqrt();
    (off <= eps).then_some(f)
}

/// Walks the rows (x, y, z, e) in time order: each lies on the current block or the next,
/// with e = the block's E at its start plus the change times the fraction of the way.
/// Returns the number of rows checked.
fn check_rows(rows: &[[f64; 4]], eps_mm: f64, eps_e: f64) -> usize {
    let mut b = 0;
    for (n, r) in rows.iter().enumerate() {
        let p = [r[0], r[1], r[2]];
        loop {
            if let Some(f) = on_block(b, p, eps_mm) {
                let (_, _, e0, e1) = BLOCKS[b];
                if (r[3] - (e0 + (e1 - e0) * f)).abs() <= eps_e {
                    break;
                }
            }
            assert!(
                b + 1 < BLOCKS.len(),
                "row {n} {r:?}: not on block {b} with its E, and no block after"
            );
            b += 1;
        }
    }
    assert_eq!(b, BLOCKS.len() - 1, "the rows reach the last block");
    let last = rows.last().unwrap();
    assert_eq!(last[3], 3.2, "the last row holds the program's last E");
    rows.len()
}

#[test]
fn e_is_carried_linearly_along_every_block_through_csv_and_npy() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("print.gcode"), PRINT).unwrap();
    let base = ["print.gcode", "--extra-axes", "carry", "--shaper", "none"];
    let run = |more: &[&str]| {
        let args: Vec<&str> = base.iter().chain(more).copied().collect();
        let o = cornerplan(d, &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run(&["-o", "p.csv", "--precision", "9"]);
    let csv = std::fs::read_to_string(d.join("p.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,x,y,z,e"));
    let rows: Vec<[f64; 4]> = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(v.len(), 5, "{l}");
            [v[1], v[2], v[3], v[4]]
        })
        .collect();
    let n_csv = check_rows(&rows, 1e-8, 1e-8);
    assert!(n_csv > 1000);

    run(&["--format", "npy", "-o", "p.npy"]);
    let npy = std::fs::read(d.join("p.npy")).unwrap();
    let header = 10 + u16::from_le_bytes([npy[8], npy[9]]) as usize;
    let dict = String::from_utf8_lossy(&npy[10..header]);
    assert!(dict.contains(&format!(" {n_csv}, 5)")), "{dict}");
    let vals: Vec<f64> = npy[header..]
        .chunks(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let rows: Vec<[f64; 4]> = vals.chunks(5).map(|c| [c[1], c[2], c[3], c[4]]).collect();
    assert_eq!(check_rows(&rows, 1e-9, 1e-9), n_csv);

    run(&["--format", "halstreamer", "-o", "p.hal"]);
    let hal = std::fs::read_to_string(d.join("p.hal")).unwrap();
    assert_eq!(hal.lines().count(), n_csv);
    assert!(hal.lines().all(|l| l.split(' ').count() == 4));
}

/// With a shaper the E column is still the unshaped E, on the delay-aligned programmed
/// motion: it never leaves the range of the block it is in, and it ends on the last E.
#[test]
fn shaped_runs_carry_e_too_and_without_the_flag_the_refusal_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("print.gcode"), PRINT).unwrap();
    let o = cornerplan(d, &["print.gcode", "--extra-axes", "carry", "-o", "p.csv"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(d.join("p.csv")).unwrap();
    let es: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(*es.last().unwrap(), 3.2);
    assert!(es.iter().all(|&e| (-2.0..=3.2).contains(&e)));
    let o = cornerplan(d, &["print.gcode", "-o", "q.csv"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("print.gcode:5:5") && err.contains("--extra-axes carry"),
        "{err}"
    );
    assert!(!d.join("q.csv").exists());
}

/// The corpus's Slic3r print plans with the flag; its E column ends on the program's
/// last E as the machine has it (absolute E, each G92 E0 adding the value at the reset).
#[test]
fn the_corpus_slic3r_print_plans_with_carried_e() {
    let path = root().join("../shared/corpus/asyncgcode-slic3r-3dprint.gcode");
    if !path.exists() {
        eprintln!("{} not found: skipped", path.display());
        return;
    }
    let text = std::fs::read_to_string(&path).unwrap();
    let (mut e, mut offset) = (0.0f64, 0.0f64);
    for line in text.lines() {
        let code = line.split(';').next().unwrap();
        let words: Vec<&str> = code.split_whitespace().collect();
        let Some(ev) = words.iter().find_map(|w| w.strip_prefix('E')) else {
            continue;
        };
        let v: f64 = ev.parse().unwrap();
        if words[0] == "G92" {
            offset = e - v;
        } else {
            e = v + offset;
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let o = cornerplan(
        dir.path(),
        &[
            path.to_str().unwrap(),
            "--extra-axes",
            "carry",
            "-o",
            "s.csv",
            "--precision",
            "5",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("s.csv")).unwrap();
    assert!(csv.starts_with("t,x,y,z,e\n"));
    let last: f64 = csv
        .lines()
        .last()
        .unwrap()
        .rsplit(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((last - e).abs() < 1e-5, "last E {last}, program {e}");
    assert!(e > 100.0, "{e}");
}
