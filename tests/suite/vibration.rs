//! Vibration suppression checked by simulation: a second-order model of each axis (the
//! exact first-order-hold discretization of cornerplan::sim) driven by the written command.

use super::common::{plan_text, random_path, read, shipped_path};
use cornerplan::machine::{AxisDynamics, Machine, ShaperKind};
use cornerplan::pipeline::render_plan;
use cornerplan::shape::AxisShaping;
use cornerplan::sim::{db, residual_amplitude, spectrum, AxisModel};
use cornerplan::trajectory::Trajectory;

/// Model of each axis over the command plus 1.5 s of rest: (band peak of the acceleration
/// spectrum in [0.95, 1.05]·f0, ringing amplitude after the command comes to rest).
///
/// The ringing is the free vibration's amplitude √(e² + ((ė + σe)/ωd)²) (e = y − u_end,
/// σ = ζω0) at the command's last row, referred back to the end of the programmed motion
/// by e^{σ·Δt}: a free vibration decays at the same rate whenever it is measured, so
/// commands that come to rest at different times (the compensation's tail) compare fairly.
fn response(traj: &Trajectory, axis: usize, dynamics: AxisDynamics) -> (f64, f64) {
    let u: Vec<f64> = traj.rows.iter().map(|r| r[axis]).collect();
    let model = AxisModel::new(dynamics.f0_hz, dynamics.zeta, traj.period_s);
    let extra = (1.5 / traj.period_s) as usize;
    let resp = model.simulate(&u, extra);
    let spec = spectrum(&resp.acceleration, traj.period_s);
    let peak = spec.band_peak(0.95 * dynamics.f0_hz, 1.05 * dynamics.f0_hz);
    let w0 = 2.0 * std::f64::consts::PI * dynamics.f0_hz;
    let sigma = dynamics.zeta * w0;
    let wd = w0 * (1.0 - dynamics.zeta * dynamics.zeta).sqrt();
    let i = u.len() - 1;
    let e = resp.position[i] - u[i];
    let v = resp.velocity[i];
    let amplitude = (e * e + ((v + sigma * e) / wd).powi(2)).sqrt();
    let run = traj.runs.last().unwrap();
    let motion_end = traj.time(run.offset) + run.motion_s;
    let rest_at = traj.time(traj.first_index + i as i64);
    // the test's own sanity: the free vibration really is free from there on
    assert!(residual_amplitude(&resp, u[i], i) <= amplitude * (1.0 + 1e-6) + 1e-15);
    (peak, amplitude * (sigma * (rest_at - motion_end)).exp())
}

fn axes(m: &Machine) -> [(usize, AxisDynamics); 2] {
    [(0, m.axes.x.unwrap()), (1, m.axes.y.unwrap())]
}

/// Issue 2's bar: against `--shaper none`, the resonance peak is ≥ 30 dB lower and the
/// ringing after the final stop ≥ 40 dB lower on both axes (the star, and a few thousand
/// random short segments); both against the unshaped run of the same junction speeds and
/// against the plain `--shaper none` plan.
#[test]
fn shaped_command_does_not_excite_either_axis() {
    let m = Machine::paper();
    let mut none = m.clone();
    none.shaper = ShaperKind::None;
    for (name, text) in [("star", read(&shipped_path("star.nc"))), ("random", random_path(21, 3000, 70.0))] {
        let shaped = plan_text(&text, &m);
        let same_plan_unshaped = render_plan(&shaped.plan, &m, &AxisShaping::none());
        let plain_unshaped = plan_text(&text, &none).trajectory;
        for (label, reference) in [("same plan", &same_plan_unshaped), ("--shaper none", &plain_unshaped)] {
            for (axis, dynamics) in axes(&m) {
                let (p0, r0) = response(reference, axis, dynamics);
                let (p1, r1) = response(&shaped.trajectory, axis, dynamics);
                let peak_db = db(p1, p0);
                let ring_db = db(r1, r0);
                assert!(peak_db < -30.0, "{name} vs {label}, axis {axis}: peak {peak_db:.1} dB");
                assert!(ring_db < -40.0, "{name} vs {label}, axis {axis}: ringing {ring_db:.1} dB");
            }
        }
    }
}

/// One straight move along one axis whose end falls at different fractions of a sample:
/// the shaped command (compensated or not) rings at least 40 dB less than the unshaped
/// one after the move, on both axes (DESIGN.md's sampling floor is about −46 dB at worst).
#[test]
fn residual_vibration_floor_across_the_sample_grid() {
    for comp in [false, true] {
        let mut m = Machine::paper();
        m.compensation.enabled = comp;
        for (axis, dynamics) in axes(&m) {
            let word = ["X", "Y"][axis];
            for k in 0..8 {
                // 100 mm at 100 mm/s: the motion ends 1.333… s + L/100 after t = 0; each k
                // moves it by an eighth of a sample.
                let length = 100.0 + 0.1 * k as f64 / 8.0;
                let text = format!("G1 F6000 {word}{length:.6}\n");
                let shaped = plan_text(&text, &m);
                let unshaped = render_plan(&shaped.plan, &m, &AxisShaping::none());
                let (_, r0) = response(&unshaped, axis, dynamics);
                let (_, r1) = response(&shaped.trajectory, axis, dynamics);
                let ring_db = db(r1, r0);
                assert!(ring_db < -40.0, "axis {axis}, k {k}, comp {comp}: {ring_db:.1} dB");
            }
        }
    }
}
