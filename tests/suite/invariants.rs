//! Physical and geometric invariants of the planned command (issue 2, item 10).

use super::common::{paper_with, plan_text, random_path, read, shipped_path};
use cornerplan::machine::{Machine, ShaperKind, ShaperMode};
use cornerplan::pipeline::{plan_commands, render_plan};
use cornerplan::profile::Phases;

/// Distance of point p from the line through the origin along the unit vector u.
fn off_line(p: &[f64; 3], u: [f64; 3]) -> f64 {
    let along = p[0] * u[0] + p[1] * u[1] + p[2] * u[2];
    (0..3)
        .map(|a| (p[a] - along * u[a]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// A straight line of collinear pieces of uneven length along the unit vector u, 300 mm
/// long (Z words only when the line moves Z).
fn collinear_line(u: [f64; 3]) -> String {
    let mut text = String::from("G21 G90\nG1 F6000\n");
    let mut d = 0.0;
    for i in 0..40 {
        d += 3.0 + 12.0 * ((i * 7) % 5) as f64 / 4.0;
        let d = d.min(300.0);
        text.push_str(&format!("X{:.6} Y{:.6}", d * u[0], d * u[1]));
        if u[2] != 0.0 {
            text.push_str(&format!(" Z{:.6}", d * u[2]));
        }
        text.push('\n');
    }
    text
}

fn planar(deg: f64) -> [f64; 3] {
    [deg.to_radians().cos(), deg.to_radians().sin(), 0.0]
}

/// DESIGN.md: in common mode every axis — Z too — is filtered the same way, so a straight
/// line of collinear pieces stays exactly on its line (to 1e-6 mm, compensated or not): in
/// the plane at several angles, and along an XZ and an XYZ direction.
#[test]
fn lines_stay_on_their_lines_in_common_mode() {
    let dirs = [
        planar(45.0),
        planar(30.0),
        planar(-63.0),
        [0.6, 0.0, -0.8],
        [0.48, 0.6, -0.64],
    ];
    for u in dirs {
        let text = collinear_line(u);
        for comp in [true, false] {
            let mut m = paper_with(ShaperMode::Common, 10.0);
            m.compensation.enabled = comp;
            let out = plan_text(&text, &m);
            let worst = out
                .trajectory
                .rows
                .iter()
                .map(|p| off_line(p, u))
                .fold(0.0, f64::max);
            assert!(worst < 1e-6, "{u:?} comp={comp}: {worst} mm off the line");
        }
    }
}

/// DESIGN.md: with per-axis shapers a diagonal leaves its line by about A·Δvar/4 ≈ 10 µm
/// while accelerating (bounded here by 15 µm everywhere, compensated or not), and at
/// cruise the uncompensated command is exactly on it (1e-6 mm).
#[test]
fn diagonal_stays_in_step_with_per_axis_shapers() {
    let u = planar(45.0);
    let text = collinear_line(u);
    let m = Machine::paper();
    let out = plan_text(&text, &m);
    let worst = out
        .trajectory
        .rows
        .iter()
        .map(|p| off_line(p, u))
        .fold(0.0, f64::max);
    assert!(worst < 15e-3, "compensated: {worst} mm off the line");
    assert!(
        worst > 1e-4,
        "per-axis shapers must leave the line a little: {worst} (the test could not fail)"
    );

    let mut m = Machine::paper();
    m.compensation.enabled = false;
    let out = plan_text(&text, &m);
    let traj = &out.trajectory;
    let worst = traj.rows.iter().map(|p| off_line(p, u)).fold(0.0, f64::max);
    assert!(worst < 15e-3, "uncompensated: {worst} mm off the line");
    // Cruise: one block chain from rest to rest at 100 mm/s; accelerating takes 1/3 s.
    // A sample is at cruise when every shifted time t − tᵢ − Δₐ lies in the cruise.
    let settle = out.shaping.settle_s();
    let end = out.trajectory.runs[0].motion_s;
    let mut checked = 0;
    for (i, p) in traj.rows.iter().enumerate() {
        let t = traj.time(traj.first_index + i as i64);
        if t > 1.0 / 3.0 + settle + 1e-6 && t < end - 1.0 / 3.0 - 1e-6 {
            assert!(
                off_line(p, u) < 1e-6,
                "at cruise, t = {t}: {} mm",
                off_line(p, u)
            );
            checked += 1;
        }
    }
    assert!(checked > 2000, "only {checked} cruise samples");
}

/// The written command starts and ends exactly on the programmed points, in every mode.
#[test]
fn end_point_is_exact() {
    let text = random_path(7, 500, 60.0);
    let end: Vec<f64> = text
        .lines()
        .rev()
        .find(|l| l.starts_with("G1 X"))
        .unwrap()
        .split_whitespace()
        .skip(1)
        .map(|w| w[1..].parse().unwrap())
        .collect();
    for (mode, shaper, comp) in [
        (ShaperMode::PerAxis, ShaperKind::Zvd, true),
        (ShaperMode::Common, ShaperKind::Zvd, true),
        (ShaperMode::PerAxis, ShaperKind::Zvd, false),
        (ShaperMode::PerAxis, ShaperKind::None, false),
    ] {
        let mut m = paper_with(mode, 3.0);
        m.shaper = shaper;
        m.compensation.enabled = comp;
        let out = plan_text(&text, &m);
        let rows = &out.trajectory.rows;
        assert_eq!(rows[0], [0.0, 0.0, 0.0]);
        let last = rows.last().unwrap();
        assert_eq!(
            [last[0], last[1]],
            [end[0], end[1]],
            "{mode:?} {shaper:?} comp={comp}"
        );
    }
}

/// Every junction's δ̂ is within the tolerance (none of these paths warns).
#[test]
fn every_junction_holds_the_tolerance() {
    let paths = [
        read(&shipped_path("star.nc")),
        random_path(11, 3000, 90.0),
        random_path(12, 2000, 20.0),
    ];
    for text in &paths {
        for mode in [ShaperMode::PerAxis, ShaperMode::Common] {
            for tol in [10.0, 3.0, 1.5] {
                let out = plan_text(text, &paper_with(mode, tol));
                assert!(out.warnings.is_empty(), "{:?}", out.warnings);
                for (j, jp) in out.plan.junctions.iter().enumerate() {
                    assert!(
                        jp.delta_mm2 <= tol,
                        "junction {j}: δ̂ {} > {tol} ({mode:?})",
                        jp.delta_mm2
                    );
                }
            }
        }
    }
}

/// The unshaped profile never exceeds Vmax in path speed nor A in tangential
/// acceleration: every block's trapezoid is feasible between its junction speeds, and the
/// sampled `--shaper none` command never moves faster than Vmax.
#[test]
fn unshaped_profile_respects_vmax_and_accel() {
    for seed in 1..6 {
        let text = random_path(seed, 800, 120.0);
        let mut m = Machine::paper();
        m.shaper = ShaperKind::None;
        let out = plan_text(&text, &m);
        let plan = &out.plan;
        for (b, block) in plan.path.blocks.iter().enumerate() {
            let (vi, vo) = (plan.speeds[b], plan.speeds[b + 1]);
            assert!(vi <= m.max_feed_mm_s + 1e-12 && vo <= m.max_feed_mm_s + 1e-12);
            assert!(
                (vo * vo - vi * vi).abs()
                    <= 2.0 * m.accel_mm_s2 * block.length_mm * (1.0 + 1e-12) + 1e-12
            );
            let ph = Phases::new(block.length_mm, vi, vo, block.feed_mm_s, m.accel_mm_s2);
            assert!(ph.v_peak <= m.max_feed_mm_s + 1e-12);
            assert!((ph.distance_at(ph.duration()) - block.length_mm).abs() < 1e-9);
            // the distance covered by the phases equals the length: A is never exceeded
            let covered = ph.t_acc * (vi + ph.v_peak) / 2.0
                + ph.t_cruise * ph.v_peak
                + ph.t_dec * (ph.v_peak + vo) / 2.0;
            assert!(
                (covered - block.length_mm).abs() < 1e-9 * block.length_mm.max(1.0),
                "block {b}"
            );
        }
        let t = &out.trajectory;
        for w in t.rows.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            assert!(
                d / t.period_s <= m.max_feed_mm_s * (1.0 + 1e-9),
                "speed {}",
                d / t.period_s
            );
        }
    }
}

/// A chain of 0.2 mm chords of an R = 5 mm circle: the curvature cap keeps the normal
/// acceleration V²/R within A, i.e. V ≤ √(A·R) ≈ 38.7 mm/s (without it Eq. 21 would
/// allow 99.96 mm/s, DESIGN.md).
#[test]
fn curvature_cap_holds_on_small_circle_chords() {
    let r = 5.0;
    let n = (2.0 * std::f64::consts::PI * r / 0.2).round() as usize;
    let mut text = format!("G21 G90\nG0 X{r} Y0\nG1 F6000\n");
    for i in 1..=2 * n {
        let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        text.push_str(&format!("X{:.9} Y{:.9}\n", r * a.cos(), r * a.sin()));
    }
    let m = Machine::paper();
    let out = plan_text(&text, &m);
    let limit = (m.accel_mm_s2 * r).sqrt();
    let mut fastest: f64 = 0.0;
    for (j, jp) in out.plan.junctions.iter().enumerate() {
        assert!(
            jp.speed <= limit * (1.0 + 1e-6),
            "junction {j}: {} > {limit}",
            jp.speed
        );
        fastest = fastest.max(jp.speed);
    }
    // the cap is what binds, not something else far below it
    assert!(fastest > 0.95 * limit, "fastest {fastest} vs {limit}");
}

/// Nothing moves during a G4 dwell: the command holds the programmed point, exactly, for
/// at least the dwell's time, and compensation does not cross it.
#[test]
fn nothing_moves_during_a_dwell() {
    let text = "G21 G90\nG1 F6000 X40 Y10\nX60 Y30\nG4 P0.5\nX20 Y50\nX0 Y0\n";
    for mode in [ShaperMode::PerAxis, ShaperMode::Common] {
        let out = plan_text(text, &paper_with(mode, 10.0));
        let rows = &out.trajectory.rows;
        let at = [60.0, 30.0, 0.0];
        let mut longest = 0;
        let mut run = 0;
        for r in rows {
            if *r == at {
                run += 1;
                longest = longest.max(run);
            } else {
                run = 0;
            }
        }
        // 0.5 s at 1 ms: 500 intervals, so 501 rows at the point.
        assert!(longest > 500, "{mode:?}: held for {longest} rows");
        assert_eq!(out.trajectory.runs.len(), 2);
    }
}

/// η(π) = 0 makes a reversal a stop; the report marks it.
#[test]
fn reversal_is_a_stop() {
    let out = plan_text("G1 F6000 X10\nX0\n", &Machine::paper());
    assert_eq!(out.plan.speeds, vec![0.0, 0.0, 0.0]);
    assert_eq!(
        out.plan.path.junctions[1].stop,
        Some(cornerplan::plan::StopReason::Reversal)
    );
}

/// At a tolerance that binds nowhere, the shaped and unshaped runs share every junction
/// speed: regulation is the only thing the shaper changes in the plan.
#[test]
fn loose_tolerance_gives_the_unshaped_speeds() {
    for text in [random_path(3, 1500, 45.0), read(&shipped_path("star.nc"))] {
        let loose = paper_with(ShaperMode::Common, 1e9);
        let mut none = loose.clone();
        none.shaper = ShaperKind::None;
        let a = plan_text(&text, &loose);
        let b = plan_text(&text, &none);
        assert!(a.plan.speeds == b.plan.speeds, "speeds differ");
    }
    // On the star the paper's tolerance does bind, so the comparison can fail.
    let star = read(&shipped_path("star.nc"));
    let a = plan_text(&star, &paper_with(ShaperMode::Common, 1e9));
    let c = plan_text(&star, &paper_with(ShaperMode::Common, 10.0));
    assert!(a.plan.speeds != c.plan.speeds);
}

/// The in-memory render is a pure function of the plan: rendering twice gives the same
/// rows, and rendering the plan of `plan_commands` equals the pipeline's output.
#[test]
fn render_is_deterministic() {
    let text = random_path(5, 300, 60.0);
    let m = Machine::paper();
    let out = plan_text(&text, &m);
    let program = cornerplan::parse::parse(text.as_bytes(), "t", &Default::default()).unwrap();
    let (plan, shaping) = plan_commands(&program.commands, [0.0; 3], &m);
    let again = render_plan(&plan, &m, &shaping);
    assert_eq!(again.rows, out.trajectory.rows);
    assert_eq!(again.first_index, out.trajectory.first_index);
}

/// Per-axis limits (issue 7): along a block no axis exceeds its speed or acceleration
/// limit, and at a junction no axis's velocity steps by more than its limit; Vmax and A
/// stay the path's limits.
#[test]
fn per_axis_limits_hold() {
    use cornerplan::machine::AxisLimits;
    let mut m = Machine::paper();
    m.shaper = ShaperKind::None;
    m.axis_limits.x = Some(AxisLimits {
        max_speed_mm_s: Some(40.0),
        max_accel_mm_s2: Some(100.0),
        max_velocity_step_mm_s: Some(15.0),
    });
    m.axis_limits.z = Some(AxisLimits {
        max_speed_mm_s: Some(5.0),
        max_accel_mm_s2: Some(50.0),
        max_velocity_step_mm_s: None,
    });
    let text = "G21 G90\nG1 F6000 X60 Y60\nX120 Y0\nX160\nZ-3\n";
    let out = plan_text(text, &m);
    let blocks = &out.plan.path.blocks;
    let r = std::f64::consts::FRAC_1_SQRT_2;
    // 45° blocks: X at 40 mm/s caps the path at 40/cos 45°; its accel at 100/cos 45°
    assert!((blocks[0].feed_mm_s - 40.0 / r).abs() < 1e-9);
    assert!((blocks[0].accel_mm_s2 - 100.0 / r).abs() < 1e-9);
    assert!(
        (blocks[2].feed_mm_s - 40.0).abs() < 1e-9 && (blocks[2].accel_mm_s2 - 100.0).abs() < 1e-9
    );
    assert!(
        (blocks[3].feed_mm_s - 5.0).abs() < 1e-9 && (blocks[3].accel_mm_s2 - 50.0).abs() < 1e-9
    );
    // junction 1 (a 90° turn): X's velocity steps by V·|u'x − ux| = V·0 — Y by V·√2, no Y
    // limit, so only the others bind; junction 2 (45° into +X): X steps by V·(1 − r)
    let v2 = out.plan.speeds[2];
    assert!(v2 * (1.0 - r) <= 15.0 + 1e-9, "X step {}", v2 * (1.0 - r));
    // the sampled unshaped command: X speed ≤ 40, Z speed ≤ 5 between samples
    let t = &out.trajectory;
    for w in t.rows.windows(2) {
        assert!((w[1][0] - w[0][0]).abs() / t.period_s <= 40.0 * (1.0 + 1e-9));
        assert!((w[1][2] - w[0][2]).abs() / t.period_s <= 5.0 * (1.0 + 1e-9));
    }
    // and at the 90° corner the X velocity change between samples is its allowed step
    let steps: Vec<f64> = t
        .rows
        .windows(3)
        .map(|w| ((w[2][0] - w[1][0]) - (w[1][0] - w[0][0])).abs() / t.period_s)
        .collect();
    let biggest = steps.iter().copied().fold(0.0, f64::max);
    assert!(
        biggest <= 15.0 + 100.0 * t.period_s * 2.0 + 1e-6,
        "X velocity step {biggest}"
    );
}

/// An M0 at the very end keeps its own reason (the report lists it), and a Z-only
/// reversal waits the safety pause like any Z reversal.
#[test]
fn end_pause_and_z_only_reversal_keep_their_rules() {
    use cornerplan::plan::StopReason;
    let out = plan_text("G1 X10 F6000\nM0\n", &Machine::paper());
    let n = out.plan.path.blocks.len();
    assert_eq!(out.plan.path.junctions[n].stop, Some(StopReason::M0));
    assert!(out
        .trajectory
        .stops
        .iter()
        .any(|s| s.reason == StopReason::M0 && s.rest_sample.is_some()));
    let out = plan_text("G1 Z-5 F600\nZ0\n", &Machine::paper());
    let j = &out.plan.path.junctions[1];
    assert_eq!(j.stop, Some(StopReason::ZReversal));
    assert!((j.pause_s - out.shaping.safety_pause_s()).abs() < 1e-15 && j.pause_s > 0.04);
}

/// The look-ahead window's cap (issue 14): 200 000 collinear 1 nm segments at F3000 lie
/// inside one braking distance (16.8 mm on the paper machine), more than the window holds
/// (`plan::regulate::WINDOW_CAP_BLOCKS`). The stream holds at most the cap and one chunk
/// of 2 048 commands, warns once (naming a line), and the written command never exceeds
/// the machine's acceleration: its second differences over the sample period stay within
/// A, unshaped (the profile itself) and ZVD-shaped (a convex sum of delayed profiles),
/// compensation off; the speed stays within F and the end point is reached.
#[test]
fn capped_window_keeps_the_acceleration_limit() {
    use cornerplan::parse::ParseOptions;
    use cornerplan::plan::regulate::WINDOW_CAP_BLOCKS;
    use cornerplan::sink::Collect;
    let n = 200_000;
    let mut text = String::from("G21 G90 G94\nG1 F3000\n");
    for i in 1..=n {
        text.push_str(&format!("G1 X{:.6}\n", i as f64 * 1e-6));
    }
    text.push_str("M2\n");
    for shaper in [ShaperKind::None, Machine::paper().shaper] {
        let mut m = Machine::paper();
        m.shaper = shaper;
        m.compensation.enabled = false;
        let mut sink = Collect::default();
        let opts = ParseOptions::default();
        let summary = cornerplan::stream::run(text.as_bytes(), "dense.nc", &m, &opts, &mut sink)
            .expect("streams");
        assert_eq!(summary.blocks, n);
        assert!(
            summary.max_window_blocks <= WINDOW_CAP_BLOCKS + 2048,
            "{}",
            summary.max_window_blocks
        );
        let cap: Vec<_> = summary
            .warnings
            .iter()
            .filter(|w| w.message.contains("look-ahead window holds"))
            .collect();
        assert_eq!(cap.len(), 1, "{:?}", summary.warnings);
        let t = m.sample_period_s;
        let rows = &sink.rows;
        let a = m.accel_mm_s2;
        for w in rows.windows(3) {
            let acc = (w[2][0] - 2.0 * w[1][0] + w[0][0]) / (t * t);
            assert!(
                acc.abs() <= a * (1.0 + 1e-6) + 1e-6,
                "{shaper:?}: {acc} mm/s²"
            );
            assert!(w[1][1].abs() < 1e-12);
        }
        for w in rows.windows(2) {
            let v = (w[1][0] - w[0][0]) / t;
            assert!(
                (-1e-9..=50.0 * (1.0 + 1e-9)).contains(&v),
                "{shaper:?}: {v} mm/s"
            );
        }
        let end = rows.last().unwrap();
        assert!((end[0] - n as f64 * 1e-6).abs() < 1e-9, "{end:?}");
    }
}
