//! Exact rests (issue 13 item 1): with the default compensation the written command does
//! not move before the motion that leads away from a rest starts, does not pass a rest
//! point along the arrival direction by more than 1 µm, and settles within 1 µm of the
//! program's end at most 10 ms after the uncompensated (shaped-only) command does. The
//! numbers are the targets; the rest points, arrival directions and times come
//! from the plan's own profile (`profile::runs`), the reference command from the same plan
//! with the compensation off.

use super::common::{plan_text, read, root, shipped_path, Rng};
use cornerplan::machine::Machine;
use cornerplan::pipeline::Output;
use cornerplan::profile::runs;

/// Largest overshoot allowed past a rest, mm.
const OVERSHOOT_MM: f64 = 1e-3;
/// Largest settle delay against the uncompensated command, s.
const SETTLE_S: f64 = 0.010;

/// The six paths of docs/rests.md.
fn six_paths() -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = ["star.nc", "pi.nc", "mu.nc"]
        .iter()
        .map(|n| (n.to_string(), read(&shipped_path(n))))
        .collect();
    for n in ["zigzag.nc", "diag.nc", "square.nc"] {
        v.push((n.to_string(), read(&root().join("docs/rests").join(n))));
    }
    v
}

/// A random walk with exact-stop stretches (G61), reversals, dwells and program pauses,
/// so that a run holds many rests of every kind.
fn stops_path(seed: u64, n: usize) -> String {
    let mut rng = Rng(seed);
    let mut s = String::from("G21 G90 G94\nG0 X0 Y0\nG1 F6000\n");
    let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..n {
        let r = rng.uniform();
        if r < 0.05 {
            s.push_str("G61\n");
        } else if r < 0.10 {
            s.push_str("G64\n");
        } else if r < 0.13 {
            // a reversal
            h += std::f64::consts::PI;
        } else if r < 0.15 {
            s.push_str("G4 P0.05\n");
        } else if r < 0.16 {
            s.push_str("M0\n");
        }
        h += rng.range(-50.0, 50.0).to_radians();
        let len = rng.range(0.5, 12.0);
        x += len * h.cos();
        y += len * h.sin();
        s.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
    }
    s.push_str("M2\n");
    s
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// The last time (s) the command is more than 1 µm from its end point.
fn settle_s(out: &Output) -> f64 {
    let t = &out.trajectory;
    let end = *t.rows.last().unwrap();
    let n = t
        .rows
        .iter()
        .rposition(|r| dist(r, &end) > 1e-3)
        .unwrap_or(0);
    (t.first_index + n as i64) as f64 * t.period_s
}

/// The rest figures of a program: rows that move before the shaped command's first move
/// (or precede it), the largest overshoot past a rest (mm), the settle delay (s).
#[derive(Debug)]
struct Rests {
    early_rows: usize,
    overshoot_mm: f64,
    settle_delay_s: f64,
}

/// Asserts the three rest properties of `text` on `machine`.
fn check(what: &str, text: &str, machine: &Machine) -> Rests {
    let r = measure(what, text, machine);
    assert_eq!(r.early_rows, 0, "{what}: rows move before the motion");
    assert!(
        r.overshoot_mm <= OVERSHOOT_MM,
        "{what}: the command passes a rest by {:.3} µm (at most {} µm)",
        r.overshoot_mm * 1e3,
        OVERSHOOT_MM * 1e3
    );
    assert!(
        r.settle_delay_s <= SETTLE_S,
        "{what}: settles {:.1} ms after the uncompensated command (at most {} ms)",
        r.settle_delay_s * 1e3,
        SETTLE_S * 1e3
    );
    r
}

fn measure(what: &str, text: &str, machine: &Machine) -> Rests {
    let comp = plan_text(text, machine);
    let mut off = machine.clone();
    off.compensation.enabled = false;
    let shaped = plan_text(text, &off);
    let (t, s) = (&comp.trajectory, &shaped.trajectory);
    assert!(comp.shaping.is_shaped(), "{what}: the machine shapes");

    // No motion before the first motion: no rows before t = 0 (a lead-in), the row at
    // t = 0 exactly the start point, and up to the shaped command's first move none more
    // than 1 nm from it (the correction of an axis that starts later is 0 to rounding).
    let start = s.rows[0];
    let first_move = s.rows.iter().position(|r| *r != start).unwrap() as i64 + s.first_index;
    let early_rows = (s.first_index - t.first_index).max(0) as usize
        + t.rows
            .iter()
            .enumerate()
            .take_while(|(i, _)| (*i as i64 + t.first_index) < first_move)
            .filter(|(i, r)| {
                let n = *i as i64 + t.first_index;
                if n <= 0 {
                    **r != start
                } else {
                    dist(r, &start) > 1e-6
                }
            })
            .count();
    // Overshoot along the arrival direction past every rest of every run, from a
    // shaper's span before the profile arrives until it leaves again.
    let blocks = &comp.plan.path.blocks;
    let period = t.period_s;
    let span = (comp.shaping.settle_s() / period).ceil() as i64 + 1;
    let all = runs(&comp.plan);
    assert_eq!(all.len(), t.runs.len());
    let mut worst = 0.0f64;
    let mut rests = 0;
    for (run, info) in all.iter().zip(&t.runs) {
        for (i, ph) in run.phases.iter().enumerate() {
            if ph.v_out != 0.0 {
                continue;
            }
            rests += 1;
            let b = &blocks[run.first_block + i];
            let p = b.end_mm;
            let u: [f64; 3] = std::array::from_fn(|k| (b.end_mm[k] - b.start_mm[k]) / b.length_mm);
            let arrive_s = run.block_start_s[i] + ph.duration();
            let leave = match run.block_start_s.get(i + 1) {
                Some(&s) => info.offset + (s / period).floor() as i64,
                None => info.last,
            };
            let from = info.offset + (arrive_s / period).floor() as i64 - span;
            for n in from.max(info.first)..=leave.min(info.last) {
                let r = &t.rows[(n - t.first_index) as usize];
                let along: f64 = (0..3).map(|k| (r[k] - p[k]) * u[k]).sum();
                worst = worst.max(along);
            }
        }
    }
    assert!(rests >= 1, "{what}: no rest found");
    Rests {
        early_rows,
        overshoot_mm: worst,
        settle_delay_s: settle_s(&comp) - settle_s(&shaped),
    }
}

#[test]
fn rests_are_exact_on_the_six_paths() {
    let m = Machine::paper();
    for (name, text) in six_paths() {
        check(&name, &text, &m);
    }
}

#[test]
fn rests_are_exact_on_random_paths_with_stops() {
    let m = Machine::paper();
    for (seed, n) in [(1, 20), (2, 80), (3, 300)] {
        check(&format!("seed {seed}"), &stops_path(seed, n), &m);
    }
}

/// The same measurement fails the paper's compensation on each count (so the checks can
/// fail): on the G61 square it leaves the square at the corners (4.3 µm in docs/rests.md),
/// moves before t = 0 and settles tens of ms late.
#[test]
fn the_papers_compensation_fails_the_rest_checks() {
    let mut m = Machine::paper();
    m.compensation.method = cornerplan::machine::CompensationMethod::Paper;
    let text = read(&root().join("docs/rests/square.nc"));
    let r = measure("square, paper", &text, &m);
    assert!(r.early_rows > 100, "{r:?}");
    assert!(r.overshoot_mm > 2.0 * OVERSHOOT_MM, "{r:?}");
    assert!(r.settle_delay_s > 2.0 * SETTLE_S, "{r:?}");
}

/// Distance from `p` to the programmed polyline of `out`'s plan (every block, brute force).
fn to_path(out: &Output, p: &[f64; 3]) -> f64 {
    out.plan
        .path
        .blocks
        .iter()
        .map(|b| {
            let d: [f64; 3] = std::array::from_fn(|k| b.end_mm[k] - b.start_mm[k]);
            let l2: f64 = d.iter().map(|x| x * x).sum();
            let t = if l2 > 0.0 {
                ((0..3).map(|k| (p[k] - b.start_mm[k]) * d[k]).sum::<f64>() / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q: [f64; 3] = std::array::from_fn(|k| b.start_mm[k] + t * d[k]);
            dist(p, &q)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The 99th percentile of the command's distance to the path, mm.
fn contour_p99(out: &Output) -> f64 {
    let mut v: Vec<f64> = out
        .trajectory
        .rows
        .iter()
        .map(|r| to_path(out, r))
        .collect();
    v.sort_by(f64::total_cmp);
    v[((0.99 * v.len() as f64).ceil() as usize).saturating_sub(1)]
}

/// The compensation's contour gain (issue 13 item 1): on each of the six paths the p99
/// contour error of the compensated command is at most 0.7 of the shaped command's, on
/// the same rows (both have the shaped command's support). Where the shaped command has
/// none to cut — the G61 square, whose exact stops end their runs so that each side is a
/// one-axis move that the shaper keeps on its line — the compensated command keeps it at
/// zero (1 nm): every G61 corner is exact.
#[test]
fn the_compensation_cuts_the_contour_error_on_the_six_paths() {
    let m = Machine::paper();
    let mut off = m.clone();
    off.compensation.enabled = false;
    for (name, text) in six_paths() {
        let comp = plan_text(&text, &m);
        let shaped = plan_text(&text, &off);
        assert_eq!(
            comp.trajectory.rows.len(),
            shaped.trajectory.rows.len(),
            "{name}"
        );
        let (c, s) = (contour_p99(&comp), contour_p99(&shaped));
        if name == "square.nc" {
            let worst = comp
                .trajectory
                .rows
                .iter()
                .chain(&shaped.trajectory.rows)
                .map(|r| to_path(&comp, r))
                .fold(0.0, f64::max);
            assert!(worst < 1e-6, "{name}: a G61 corner is cut by {worst} mm");
        } else {
            assert!(s > 1e-3, "{name}: the shaped command has {s} mm to cut");
            assert!(
                c <= 0.7 * s,
                "{name}: p99 {c} mm compensated, {s} mm shaped"
            );
        }
    }
}
