//! Writes the data behind the paper's figures as CSV files:
//! `cargo run --release --example paper_figures -- OUTDIR`.
//!
//! | file | paper figure |
//! |---|---|
//! | `trajectory_<path>.csv`: programmed, shaped and compensated XY at tolerance 10 and 3 | Fig. 7, 8 (star), 10, 11 (π, μ) |
//! | `closeup_<path>.csv`: the same rows within 4 mm of the path's sharpest corner | the close-ups of Fig. 7, 8, 10, 11 |
//! | `feed_<path>.csv`: path speed of the written command against time, tolerance 10 and 3 | Fig. 9, 14a, 15a, 16a, 17a |
//! | `deviation_<path>.csv`: δ̂ per junction at tolerance 10 and 3, with the tolerances | Fig. 14b, 15b, 16b, 17b |
//! | `distortion_<path>.csv`: p(t − τ) − p_out(t) per axis, without and with compensation | Fig. 18, 19, 20, 21 |
//!
//! The star runs in common mode (the paper's simulation, section 5); π and μ with
//! per-axis shapers (the experiments on the 2-axis machine, section 6).

use cornerplan::machine::ShaperMode;
use cornerplan::pipeline::Output;
use cornerplan::plan::Plan;
use cornerplan::profile::{runs, Cursor};
use cornerplan::regress::Case;
use cornerplan::trajectory::{render, Trajectory};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Programmed position delayed by τ, p(t − τ), at every row of the trajectory.
fn delayed_programmed(plan: &Plan, traj: &Trajectory, tau: f64) -> Vec<[f64; 3]> {
    let all = runs(plan);
    let blocks = &plan.path.blocks;
    let mut out = Vec::with_capacity(traj.rows.len());
    let mut r = 0;
    let mut cursors = [Cursor::default(); 3];
    for i in 0..traj.rows.len() {
        let n = traj.first_index + i as i64;
        while r + 1 < all.len() && n > traj.runs[r].last {
            r += 1;
            cursors = [Cursor::default(); 3];
        }
        let t = (n - traj.runs[r].offset) as f64 * traj.period_s - tau;
        out.push(std::array::from_fn(|a| {
            all[r].coordinate(blocks, a, t, &mut cursors[a])
        }));
    }
    out
}

fn write(dir: &Path, name: &str, text: String, written: &mut Vec<PathBuf>) {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
    written.push(path);
}

/// The uncompensated command of the same plan.
fn uncompensated(out: &Output, period_s: f64) -> Trajectory {
    render(&out.plan, &out.shaping, None, period_s)
}

fn main() {
    let dir = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "figures".into()));
    for path in write_figures(&dir) {
        println!("wrote {}", path.display());
    }
}

/// Writes every figure's data into `dir`; returns the files written.
pub fn write_figures(dir: &Path) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    let mut written = Vec::new();
    for (path, mode) in [
        ("star", ShaperMode::Common),
        ("pi", ShaperMode::PerAxis),
        ("mu", ShaperMode::PerAxis),
    ] {
        let cases: Vec<Case> = [10.0, 3.0]
            .iter()
            .map(|&tolerance_mm2| Case {
                path,
                tolerance_mm2,
                mode,
            })
            .collect();
        let outs: Vec<Output> = cases.iter().map(|c| c.run()).collect();
        let period = outs[0].trajectory.period_s;

        // Trajectories and the close-up around the sharpest corner.
        let mut traj = String::from("tolerance_mm2,t_s,programmed_x,programmed_y,shaped_x,shaped_y,compensated_x,compensated_y\n");
        let mut close = traj.clone();
        let plan0 = &outs[0].plan;
        let sharpest = (1..plan0.path.blocks.len())
            .filter(|&j| plan0.path.junctions[j].stop.is_none())
            .max_by(|&a, &b| {
                plan0.junctions[a]
                    .q_rad
                    .total_cmp(&plan0.junctions[b].q_rad)
            })
            .unwrap_or(1);
        let corner = plan0.path.blocks[sharpest - 1].end_mm;
        for (case, out) in cases.iter().zip(&outs) {
            let shaped = uncompensated(out, period);
            let prog = delayed_programmed(&out.plan, &out.trajectory, out.shaping.tau_s);
            let shaped_at = |n: i64| -> [f64; 3] {
                let i = n - shaped.first_index;
                if i < 0 {
                    shaped.rows[0]
                } else {
                    *shaped
                        .rows
                        .get(i as usize)
                        .unwrap_or(shaped.rows.last().unwrap())
                }
            };
            for (i, c) in out.trajectory.rows.iter().enumerate() {
                let n = out.trajectory.first_index + i as i64;
                let s = shaped_at(n);
                let p = prog[i];
                let line = format!(
                    "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}\n",
                    case.tolerance_mm2,
                    out.trajectory.time(n),
                    p[0],
                    p[1],
                    s[0],
                    s[1],
                    c[0],
                    c[1]
                );
                if (c[0] - corner[0]).hypot(c[1] - corner[1]) < 4.0 {
                    close.push_str(&line);
                }
                traj.push_str(&line);
            }
        }
        write(dir, &format!("trajectory_{path}.csv"), traj, &mut written);
        write(dir, &format!("closeup_{path}.csv"), close, &mut written);

        // Feed rate against time.
        let mut feed = String::from("tolerance_mm2,t_s,feed_mm_s\n");
        for (case, out) in cases.iter().zip(&outs) {
            let t = &out.trajectory;
            for (i, w) in t.rows.windows(2).enumerate() {
                let v =
                    ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt() / t.period_s;
                let _ = writeln!(
                    feed,
                    "{},{:.4},{:.6}",
                    case.tolerance_mm2,
                    t.time(t.first_index + i as i64) + t.period_s / 2.0,
                    v
                );
            }
        }
        write(dir, &format!("feed_{path}.csv"), feed, &mut written);

        // δ̂ per junction against the tolerance.
        let mut dev = String::from("junction,line,q_deg,delta_tol10_mm2,speed_tol10_mm_s,delta_tol3_mm2,speed_tol3_mm_s,tolerance_a_mm2,tolerance_b_mm2\n");
        for j in 0..outs[0].plan.junctions.len() {
            let (a, b) = (&outs[0].plan.junctions[j], &outs[1].plan.junctions[j]);
            let _ = writeln!(
                dev,
                "{j},{},{:.3},{:.6},{:.4},{:.6},{:.4},10,3",
                outs[0].plan.path.junctions[j].line,
                a.q_rad.to_degrees(),
                a.delta_mm2,
                a.speed,
                b.delta_mm2,
                b.speed
            );
        }
        write(dir, &format!("deviation_{path}.csv"), dev, &mut written);

        // Distortion without and with compensation, at tolerance 10.
        let out = &outs[0];
        let shaped = uncompensated(out, period);
        let mut dist = String::from("variant,t_s,distortion_x_mm,distortion_y_mm\n");
        for (label, t) in [("uncompensated", &shaped), ("compensated", &out.trajectory)] {
            let prog = delayed_programmed(&out.plan, t, out.shaping.tau_s);
            for (i, r) in t.rows.iter().enumerate() {
                let _ = writeln!(
                    dist,
                    "{label},{:.4},{:.9},{:.9}",
                    t.time(t.first_index + i as i64),
                    prog[i][0] - r[0],
                    prog[i][1] - r[1]
                );
            }
        }
        write(dir, &format!("distortion_{path}.csv"), dist, &mut written);
    }
    written
}
