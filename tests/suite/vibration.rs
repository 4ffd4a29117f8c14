//! Vibration suppression checked by simulation: a second-order model of each axis (the
//! exact first-order-hold discretization of cornerplan::sim) driven by the written command.

use super::common::{plan_text, random_path, read, shipped_path};
use cornerplan::machine::{AxisDynamics, Machine, ShaperKind};
use cornerplan::pipeline::render_plan;
use cornerplan::shape::AxisShaping;
use cornerplan::sim::{db, spectrum, AxisModel};
use cornerplan::trajectory::Trajectory;

/// Model of each axis over the command plus 1.5 s of rest: (band peak of the acceleration
/// spectrum in [0.95, 1.05]·f0, ringing amplitude at time `t_ref`).
///
/// The ringing is the free vibration's amplitude √(e² + ((ė + σe)/ωd)²), with e = y − u
/// and ė = ẏ − u̇ against the command (σ = ζω0), at `t_ref`: the moment every shaped axis's
/// command has finished (the end of the programmed motion plus the shapers' settle). All
/// variants are measured at the same instant, so none gains from decaying longer; where
/// the compensated command still creeps through its tail, its tracking error counts too.
fn response(traj: &Trajectory, axis: usize, dynamics: AxisDynamics, t_ref: f64) -> (f64, f64) {
    let u: Vec<f64> = traj.rows.iter().map(|r| r[axis]).collect();
    let model = AxisModel::new(dynamics.f0_hz, dynamics.zeta, traj.period_s);
    let extra = (1.5 / traj.period_s) as usize;
    let resp = model.simulate(&u, extra);
    let spec = spectrum(&resp.acceleration, traj.period_s);
    let peak = spec.band_peak(0.95 * dynamics.f0_hz, 1.05 * dynamics.f0_hz);
    let w0 = 2.0 * std::f64::consts::PI * dynamics.f0_hz;
    let sigma = dynamics.zeta * w0;
    let wd = w0 * (1.0 - dynamics.zeta * dynamics.zeta).sqrt();
    // one sample past t_ref, so the segment ending there is the command's last move
    let i = ((t_ref / traj.period_s).ceil() as i64 + 1 - traj.first_index) as usize;
    assert!(i + 1 < resp.position.len(), "t_ref past the simulation");
    let cmd = |k: usize| u[k.min(u.len() - 1)];
    let e = resp.position[i] - cmd(i);
    let v = resp.velocity[i] - (cmd(i + 1) - cmd(i)) / traj.period_s;
    (peak, (e * e + ((v + sigma * e) / wd).powi(2)).sqrt())
}

/// End of the programmed motion plus the shapers' settle.
fn settled_at(out: &cornerplan::pipeline::Output) -> f64 {
    let run = out.trajectory.runs.last().unwrap();
    out.trajectory.time(run.offset) + run.motion_s + out.shaping.settle_s()
}

fn axes(m: &Machine) -> [(usize, AxisDynamics); 2] {
    [(0, m.axes.x.unwrap()), (1, m.axes.y.unwrap())]
}

/// Issue 2's bar: against `--shaper none`, the resonance peak is ≥ 30 dB lower and the
/// ringing after the final stop ≥ 40 dB lower on both axes (the star, and a few thousand
/// random short segments); against the unshaped run of the same junction speeds and
/// against the plain `--shaper none` plan.
///
/// Ringing is measured two ways. Without compensation, at the same instant for both
/// commands (the shaped one's settle), where both are at rest: the strict check. With
/// compensation (the default output), the command still creeps through its 1.3 s tail
/// then, so its ringing is taken once it is at rest (its last row) and compared with the
/// unshaped command's at its own final stop: the residual a user sees after each command
/// ends. Compensation must not raise the spectrum peak by 1 dB or more.
#[test]
fn shaped_command_does_not_excite_either_axis() {
    let m = Machine::paper();
    let mut none = m.clone();
    none.shaper = ShaperKind::None;
    let mut raw = m.clone();
    raw.compensation.enabled = false;
    for (name, text) in [
        ("star", read(&shipped_path("star.nc"))),
        ("random", random_path(21, 3000, 70.0)),
    ] {
        let shaped = plan_text(&text, &m);
        let uncompensated = plan_text(&text, &raw);
        assert!(shaped.plan.speeds == uncompensated.plan.speeds);
        let t_ref = settled_at(&shaped);
        let same_plan_unshaped = render_plan(&shaped.plan, &m, &AxisShaping::none());
        let plain_unshaped = plan_text(&text, &none).trajectory;
        for (label, reference) in [
            ("same plan", &same_plan_unshaped),
            ("--shaper none", &plain_unshaped),
        ] {
            for (axis, dynamics) in axes(&m) {
                let (p0, r0) = response(reference, axis, dynamics, t_ref);
                let (p1, r1) = response(&uncompensated.trajectory, axis, dynamics, t_ref);
                let (p2, _) = response(&shaped.trajectory, axis, dynamics, t_ref);
                let (_, r0_own) = response(reference, axis, dynamics, at_rest(reference));
                let (_, r2_own) = response(
                    &shaped.trajectory,
                    axis,
                    dynamics,
                    at_rest(&shaped.trajectory),
                );
                let what = format!("{name} vs {label}, axis {axis}");
                assert!(db(p1, p0) < -30.0, "{what}: peak {:.1} dB", db(p1, p0));
                assert!(
                    db(p2, p0) < -30.0,
                    "{what}: compensated peak {:.1} dB",
                    db(p2, p0)
                );
                assert!(
                    db(p2, p1) < 1.0,
                    "{what}: compensation raises the peak {:.2} dB",
                    db(p2, p1)
                );
                assert!(db(r1, r0) < -40.0, "{what}: ringing {:.1} dB", db(r1, r0));
                assert!(
                    db(r2_own, r0_own) < -40.0,
                    "{what}: compensated ringing {:.1} dB",
                    db(r2_own, r0_own)
                );
            }
        }
    }
}

/// Time of a command's last row (it is at rest from there on).
fn at_rest(traj: &Trajectory) -> f64 {
    traj.time(traj.first_index + traj.rows.len() as i64 - 2)
}

/// One straight move along one axis whose end falls at eight fractions of a sample: the
/// shaped command rings at least 40 dB less than the unshaped one after the move, on both
/// axes, measured at the same instant with both at rest (DESIGN.md's sampling floor is
/// about −46 dB at worst).
#[test]
fn residual_vibration_floor_across_the_sample_grid() {
    let mut m = Machine::paper();
    m.compensation.enabled = false;
    for (axis, dynamics) in axes(&m) {
        let word = ["X", "Y"][axis];
        for k in 0..8 {
            // 100 mm at 100 mm/s: the motion ends 1.333… s + L/100 after t = 0; each k
            // moves it by an eighth of a sample.
            let length = 100.0 + 0.1 * k as f64 / 8.0;
            let text = format!("G1 F6000 {word}{length:.6}\n");
            let shaped = plan_text(&text, &m);
            let unshaped = render_plan(&shaped.plan, &m, &AxisShaping::none());
            let t_ref = settled_at(&shaped);
            let (_, r0) = response(&unshaped, axis, dynamics, t_ref);
            let (_, r1) = response(&shaped.trajectory, axis, dynamics, t_ref);
            assert!(
                db(r1, r0) < -40.0,
                "axis {axis}, k {k}: {:.1} dB",
                db(r1, r0)
            );
        }
    }
}

/// Every shaper through the whole pipeline (compensation off): after a move along one
/// axis, the model rings at the shaper's design level relative to the unshaped move (zero
/// for the zero-vibration designs, 5 % for EI, the middle hump for 3-hump EI), up to the
/// sampling floor; the sampling-aware ones at least 40 dB below ZVD's sampling floor.
///
/// Measured at one instant for both commands, the ratio is |H(s_p)|·e^{σΔₐ} =
/// V(f0, ζ)·e^{σ(t_N + Δₐ)} (V is Singer–Seering's, taken after the last impulse t_N; Δₐ
/// the alignment delay).
#[test]
fn every_shaper_rings_at_its_design_level() {
    use cornerplan::shapers::{design, ALL};
    for axis_index in [0usize, 1] {
        let mut zvd_floor: f64 = 0.0;
        let mut sampled_worst: f64 = 0.0;
        for kind in ALL {
            let mut m = Machine::paper();
            m.compensation.enabled = false;
            m.shaper = kind;
            let dynamics = [m.axes.x.unwrap(), m.axes.y.unwrap()][axis_index];
            let shaper =
                design(kind, dynamics, m.sample_period_s, m.ei_vibration_tolerance).unwrap();
            let delay = AxisShaping::for_machine(&m).delays_s[axis_index];
            let sigma = dynamics.zeta * 2.0 * std::f64::consts::PI * dynamics.f0_hz;
            let v_design = shaper.residual_vibration(dynamics.f0_hz, dynamics.zeta)
                * (sigma * (shaper.duration() + delay)).exp();
            let word = ["X", "Y"][axis_index];
            let mut worst_err: f64 = 0.0;
            for k in 0..6 {
                let text = format!("G1 F6000 {word}{:.6}\n", 80.0 + 0.1 * k as f64 / 6.0);
                let shaped = plan_text(&text, &m);
                let unshaped = render_plan(&shaped.plan, &m, &AxisShaping::none());
                let t_ref = settled_at(&shaped);
                let (_, r0) = response(&unshaped, axis_index, dynamics, t_ref);
                let (_, r1) = response(&shaped.trajectory, axis_index, dynamics, t_ref);
                let ratio = r1 / r0;
                worst_err = worst_err.max((ratio - v_design).abs());
                match kind {
                    ShaperKind::Zvd => zvd_floor = zvd_floor.max(ratio),
                    ShaperKind::ZvSampled | ShaperKind::ZvdSampled | ShaperKind::ZvddSampled => {
                        sampled_worst = sampled_worst.max(ratio)
                    }
                    _ => {}
                }
            }
            // DESIGN.md's sampling floor: 2e-4 on X, 5e-3 on Y at worst
            let floor = [2e-4, 5e-3][axis_index];
            assert!(
                worst_err <= floor,
                "{kind:?} axis {axis_index}: off its design level {v_design} by {worst_err}"
            );
        }
        assert!(zvd_floor > 1e-7, "ZVD shows a sampling floor: {zvd_floor}");
        assert!(
            sampled_worst < zvd_floor * 1e-2,
            "axis {axis_index}: sampled {sampled_worst} vs floor {zvd_floor}"
        );
    }
}
