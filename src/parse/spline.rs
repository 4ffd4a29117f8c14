//! G5 cubic and G5.1 quadratic splines (LinuxCNC's Bézier forms) cut into chords.
//!
//! G5: control points P0 = start, P1 = start + (I, J), P2 = end + (P, Q), P3 = end, the
//! cubic Bézier B(t) = (1−t)³P0 + 3(1−t)²t P1 + 3(1−t)t² P2 + t³P3. G5.1: P0 = start,
//! P1 = start + (I, J), P2 = end, the quadratic B(t) = (1−t)²P0 + 2(1−t)t P1 + t²P2.
//!
//! The chord over a parameter step h lies within h²·M/8 of the curve, with M the largest
//! |B''| on the step (the error bound of linear interpolation), so n equal parameter steps
//! with n = ⌈√(M / (8·tol))⌉ keep every chord within the tolerance; for the cubic B'' is
//! linear in t and M is the larger of its end values 6|P0 − 2P1 + P2| and 6|P1 − 2P2 + P3|.

/// Most chords one spline may become (as for arcs).
const MAX_CHORDS: f64 = 1e6;

/// Cuts the Bézier with control points `ctrl` (3 for quadratic, 4 for cubic; in-plane
/// coordinates) into chords within `tol_mm` and calls `out` with each chord end (the last
/// is exactly the last control point).
pub(crate) fn linearize(
    ctrl: &[[f64; 2]],
    tol_mm: f64,
    out: &mut impl FnMut([f64; 2]),
) -> Result<(), String> {
    let second = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        (p[0] - 2.0 * q[0] + r[0]).hypot(p[1] - 2.0 * q[1] + r[1])
    };
    let m = match ctrl.len() {
        3 => 2.0 * second(ctrl[0], ctrl[1], ctrl[2]),
        4 => 6.0 * second(ctrl[0], ctrl[1], ctrl[2]).max(second(ctrl[1], ctrl[2], ctrl[3])),
        _ => unreachable!("a spline has 3 or 4 control points"),
    };
    let n = (m / (8.0 * tol_mm)).sqrt().ceil();
    if n.is_nan() || n > MAX_CHORDS {
        return Err(format!(
            "spline would need more than {MAX_CHORDS:e} chords at tolerance {} mm: raise --arc-tolerance", crate::machine::compact(tol_mm)
        ));
    }
    let n = (n as usize).max(1);
    for k in 1..n {
        out(eval(ctrl, k as f64 / n as f64));
    }
    out(*ctrl.last().unwrap());
    Ok(())
}

/// The Bézier point at parameter `t` (de Casteljau).
pub(crate) fn eval(ctrl: &[[f64; 2]], t: f64) -> [f64; 2] {
    let mut p = [[0.0; 2]; 4];
    p[..ctrl.len()].copy_from_slice(ctrl);
    for level in (1..ctrl.len()).rev() {
        for i in 0..level {
            let next = p[i + 1];
            p[i][0] += t * (next[0] - p[i][0]);
            p[i][1] += t * (next[1] - p[i][1]);
        }
    }
    p[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed form of the cubic at t = 1/2: (P0 + 3P1 + 3P2 + P3) / 8.
    #[test]
    fn eval_matches_the_bernstein_form() {
        let c = [[0.0, 0.0], [3.0, 5.0], [7.0, 5.0], [10.0, 0.0]];
        let p = eval(&c, 0.5);
        assert!((p[0] - 5.0).abs() < 1e-12 && (p[1] - 3.75).abs() < 1e-12);
        let q = [[0.0, 0.0], [5.0, 5.0], [10.0, 0.0]];
        let p = eval(&q, 0.25);
        // (1-t)^2*0 + 2(1-t)t*5 + t^2*10 = 1.875 + 0.625 = 2.5 in x; y = 2(0.75)(0.25)5 = 1.875
        assert!((p[0] - 2.5).abs() < 1e-12 && (p[1] - 1.875).abs() < 1e-12);
    }

    /// Sampled densely, the curve stays within the tolerance of the polyline, and the
    /// chords are not needlessly fine (the worst distance is above an eighth of the
    /// tolerance).
    #[test]
    fn chords_stay_within_the_tolerance() {
        let c = [[0.0, 0.0], [3.0, 5.0], [7.0, -5.0], [10.0, 0.0]];
        for tol in [0.1, 0.01, 0.001] {
            let mut pts = vec![c[0]];
            linearize(&c, tol, &mut |p| pts.push(p)).unwrap();
            assert_eq!(*pts.last().unwrap(), c[3]);
            let n = pts.len() - 1;
            let mut worst: f64 = 0.0;
            for k in 0..n {
                for j in 0..=20 {
                    let t = (k as f64 + j as f64 / 20.0) / n as f64;
                    let p = eval(&c, t);
                    let (a, b) = (pts[k], pts[k + 1]);
                    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                    let l2 = dx * dx + dy * dy;
                    let s = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
                    let d = (p[0] - a[0] - s * dx).hypot(p[1] - a[1] - s * dy);
                    worst = worst.max(d);
                }
            }
            assert!(worst <= tol, "tol {tol}: {worst}");
            assert!(worst > tol / 8.0, "tol {tol}: {worst} with {n} chords");
        }
    }

    #[test]
    fn a_straight_spline_is_one_chord() {
        let c = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]];
        let mut pts = Vec::new();
        linearize(&c, 0.001, &mut |p| pts.push(p)).unwrap();
        assert_eq!(pts, vec![[3.0, 0.0]]);
    }
}
