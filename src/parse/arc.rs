//! G2/G3 arcs: finding the centre and cutting the arc into chords.

use std::f64::consts::{FRAC_PI_2, TAU};

/// Working plane of an arc, named by its G code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Plane {
    /// G17: XY, normal Z.
    Xy,
    /// G18: ZX, normal Y.
    Zx,
    /// G19: YZ, normal X.
    Yz,
}

impl Plane {
    /// (first in-plane axis, second in-plane axis, normal axis), right-handed,
    /// so that G3 (counter-clockwise seen from the normal's + end) is a positive angle.
    pub(crate) fn axes(self) -> (usize, usize, usize) {
        match self {
            Plane::Xy => (0, 1, 2),
            Plane::Zx => (2, 0, 1),
            Plane::Yz => (1, 2, 0),
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Plane::Xy => "G17 (XY)",
            Plane::Zx => "G18 (ZX)",
            Plane::Yz => "G19 (YZ)",
        }
    }
}

/// How the arc's centre was programmed.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Centre {
    /// Centre point, absolute, mm (only its in-plane coordinates matter).
    Point([f64; 3]),
    /// R form, mm; negative means the long way round (more than 180°).
    Radius(f64),
}

/// One programmed arc, all in mm, absolute.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Arc {
    pub start: [f64; 3],
    pub end: [f64; 3],
    pub plane: Plane,
    /// G3 when true, G2 otherwise.
    pub ccw: bool,
    pub centre: Centre,
    /// Number of turns (LinuxCNC's P word on G2/G3), at least 1.
    pub turns: u32,
    /// Absolute start/end radius mismatch allowed, mm: LinuxCNC's 0.005 mm,
    /// or 0.0005 in when the program is in inches.
    pub radius_tol_mm: f64,
}

/// Most chords one arc may become; beyond this the tolerance is unreasonable
/// for the radius and the program would need gigabytes.
pub(crate) const MAX_CHORDS: f64 = 1e6;

/// Slack allowed when an R-form chord is longer than the diameter (CAM rounding), mm.
const R_SLACK_MM: f64 = 0.002;

/// Cuts `arc` into equal-angle chords whose sagitta is at most `tol_mm` and
/// calls `out` with each chord's end point. The last point is exactly `arc.end`.
///
/// Chord count n = ceil(sweep / (2·acos(1 − tol/r))), at least 1, with r the
/// larger of start and end radius. When the two radii differ (within the
/// accepted rounding) the radius changes linearly with angle, and the normal
/// axis always moves linearly with angle (helix).
///
/// A tolerance at or above the radius would let one chord stand for a half or whole
/// circle (flattening it or dropping a full circle): the chords are then at most 90°
/// each instead, and the radius is returned (`Some`) for the caller's warning.
pub(crate) fn linearize(
    arc: &Arc,
    tol_mm: f64,
    out: &mut impl FnMut([f64; 3]),
) -> Result<Option<f64>, String> {
    let (a, b, nrm) = arc.plane.axes();
    let (su, sv) = (arc.start[a], arc.start[b]);
    let (eu, ev) = (arc.end[a], arc.end[b]);
    let chord = (eu - su).hypot(ev - sv);
    let (cu, cv) = match arc.centre {
        Centre::Point(c) => (c[a], c[b]),
        Centre::Radius(r) => {
            if chord < 1e-9 {
                return Err(format!(
                    "R-form arc whose end point equals its start in the {} plane: a full circle needs the centre form (I J K)",
                    arc.plane.name()
                ));
            }
            let half = chord / 2.0;
            let rr = r.abs();
            if rr < half - R_SLACK_MM {
                return Err(format!(
                    "arc radius R{r} is too small to reach the end point: the chord is {chord:.4} mm long, so |R| must be at least {half:.4} mm; check R and the end point"
                ));
            }
            let s = (rr * rr - half * half).max(0.0).sqrt();
            let (mu, mv) = ((su + eu) / 2.0, (sv + ev) / 2.0);
            // Left of the chord (start -> end) for G3 with R > 0, right for G2; R < 0 flips.
            let side = if arc.ccw == (r > 0.0) { 1.0 } else { -1.0 };
            let (nu, nv) = (-(ev - sv) / chord, (eu - su) / chord);
            (mu + side * s * nu, mv + side * s * nv)
        }
    };
    let (rsu, rsv) = (su - cu, sv - cv);
    let (reu, rev) = (eu - cu, ev - cv);
    let r_start = rsu.hypot(rsv);
    let r_end = reu.hypot(rev);
    if r_start < 1e-9 {
        return Err(
            "arc centre coincides with its start point (radius 0): check the centre words I J K (incremental unless G90.1)"
                .to_string(),
        );
    }
    // LinuxCNC's rule: too far apart if the difference exceeds both the
    // absolute tolerance and 0.1 % of the radius, or 100 times the absolute tolerance.
    let diff = (r_start - r_end).abs();
    let tol = arc.radius_tol_mm;
    if diff > (0.001 * r_start.max(r_end)).max(tol) || diff > 100.0 * tol {
        return Err(format!(
            "arc start and end radius differ by {diff:.4} mm (start radius {r_start:.4} mm, end radius {r_end:.4} mm): check the centre words I J K (incremental unless G90.1) and the end point"
        ));
    }
    let theta_s = rsv.atan2(rsu);
    let mut sweep = if chord < 1e-9 {
        TAU
    } else {
        // Signed angle start -> end via cross/dot: accurate for tiny arcs on huge radii.
        let cross = rsu * rev - rsv * reu;
        let dot = rsu * reu + rsv * rev;
        let phi = cross.atan2(dot);
        let phi = if arc.ccw { phi } else { -phi };
        if phi <= 0.0 {
            phi + TAU
        } else {
            phi
        }
    };
    sweep += TAU * f64::from(arc.turns.saturating_sub(1));
    let r_max = r_start.max(r_end);
    let half_step = (1.0 - tol_mm / r_max).clamp(-1.0, 1.0).acos();
    let n = (sweep / (2.0 * half_step)).ceil();
    if n.is_nan() || n > MAX_CHORDS {
        return Err(format!(
            "arc of radius {r_max:.4} mm would need more than {MAX_CHORDS:e} chords at tolerance {} mm: raise --arc-tolerance", crate::machine::compact(tol_mm)
        ));
    }
    let coarse = tol_mm >= r_max;
    let n = if coarse {
        n.max((sweep / FRAC_PI_2 - 1e-9).ceil())
    } else {
        n
    };
    let n = (n as usize).max(1);
    let dir = if arc.ccw { 1.0 } else { -1.0 };
    let (ns, ne) = (arc.start[nrm], arc.end[nrm]);
    for k in 1..n {
        let t = k as f64 / n as f64;
        let theta = theta_s + dir * sweep * t;
        let r = r_start + (r_end - r_start) * t;
        let mut p = [0.0; 3];
        p[a] = cu + r * theta.cos();
        p[b] = cv + r * theta.sin();
        p[nrm] = ns + (ne - ns) * t;
        out(p);
    }
    out(arc.end);
    Ok(coarse.then_some(r_max))
}
