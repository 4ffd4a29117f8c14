//! Canned drilling cycles (G81 G82 G83 G73 G85 G86 G89) as the moves LinuxCNC makes.
//!
//! The sequences are those of LinuxCNC's interpreter (rs274ngc's `convert_cycle_*`),
//! checked against its `rs274` canonical output: for each hole the caller first makes the
//! rapid to the hole at the current level and down to the R level; [`drill`] then makes the
//! cycle's own moves along the drill axis (the plane's normal), all in machine coordinates.

/// Which cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Cycle {
    /// Drill: feed to the bottom, rapid out.
    G81,
    /// Drill with a dwell at the bottom.
    G82,
    /// Peck drill, retracting to R after each peck.
    G83,
    /// Chip-break drill, retracting by a small distance after each peck.
    G73,
    /// Bore: feed in, feed out to R.
    G85,
    /// Bore, spindle stop at the bottom (after the dwell), rapid out.
    G86,
    /// Bore with a dwell, feed out to R.
    G89,
}

impl Cycle {
    pub(crate) fn from_code10(code: u32) -> Option<Cycle> {
        Some(match code {
            810 => Cycle::G81,
            820 => Cycle::G82,
            830 => Cycle::G83,
            730 => Cycle::G73,
            850 => Cycle::G85,
            860 => Cycle::G86,
            890 => Cycle::G89,
            _ => return None,
        })
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Cycle::G81 => "G81",
            Cycle::G82 => "G82",
            Cycle::G83 => "G83",
            Cycle::G73 => "G73",
            Cycle::G85 => "G85",
            Cycle::G86 => "G86",
            Cycle::G89 => "G89",
        }
    }

    /// Whether the cycle pecks and so needs Q.
    pub(crate) fn pecks(self) -> bool {
        matches!(self, Cycle::G83 | Cycle::G73)
    }

    /// Whether the cycle dwells at the bottom and so uses P.
    pub(crate) fn dwells(self) -> bool {
        matches!(self, Cycle::G82 | Cycle::G86 | Cycle::G89)
    }
}

/// One move or dwell of a cycle: a level on the drill axis (machine coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Step {
    Rapid(f64),
    Feed(f64),
    Dwell(f64),
}

/// Levels of one hole on the drill axis, machine coordinates, `bottom <= r`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Levels {
    /// The R (retract) level.
    pub r: f64,
    /// The hole's bottom (Z word).
    pub bottom: f64,
    /// Where the tool goes after the hole: R under G99, max(R, the level the cycle
    /// started from) under G98.
    pub clear: f64,
}

/// LinuxCNC's G83/G73 rapid clearance above the last depth: 0.010 in (its
/// G83_RAPID_DELTA), in mm.
pub(crate) const RAPID_DELTA_MM: f64 = 0.254;

/// Most pecks one cycle block may take over all its holes (a Q far too small for the
/// depth is refused by the caller).
pub(crate) const MAX_PECKS: f64 = 1e5;

/// Number of pecks of a peck cycle: the depths r − q, r − 2q, … strictly above the bottom.
pub(crate) fn pecks(lv: &Levels, q: f64) -> f64 {
    ((lv.r - lv.bottom) / q).ceil() - 1.0
}

/// The cycle's moves for one hole, from the R level: `q` is the peck depth (G83/G73, > 0),
/// `dwell_s` the P dwell (G82/G86/G89), `delta` the peck clearance.
pub(crate) fn drill(
    cycle: Cycle,
    lv: Levels,
    q: f64,
    dwell_s: f64,
    delta: f64,
    out: &mut impl FnMut(Step),
) {
    match cycle {
        Cycle::G81 => {
            out(Step::Feed(lv.bottom));
            out(Step::Rapid(lv.clear));
        }
        Cycle::G82 | Cycle::G86 => {
            // G86 also stops the spindle at the bottom and restarts it at the top; the
            // motion is G82's.
            out(Step::Feed(lv.bottom));
            out(Step::Dwell(dwell_s));
            out(Step::Rapid(lv.clear));
        }
        Cycle::G83 | Cycle::G73 => {
            // Depths r − k·q while above the bottom (counted, so that a q below the
            // numbers' resolution cannot loop forever; the caller bounds the count).
            let mut k = 1.0;
            loop {
                let depth = lv.r - k * q;
                if depth <= lv.bottom || depth.is_nan() || k > MAX_PECKS {
                    break;
                }
                out(Step::Feed(depth));
                if cycle == Cycle::G83 {
                    out(Step::Rapid(lv.r));
                }
                out(Step::Rapid(depth + delta));
                k += 1.0;
            }
            out(Step::Feed(lv.bottom));
            out(Step::Rapid(lv.clear));
        }
        Cycle::G85 | Cycle::G89 => {
            out(Step::Feed(lv.bottom));
            if cycle == Cycle::G89 {
                out(Step::Dwell(dwell_s));
            }
            out(Step::Feed(lv.r));
            out(Step::Rapid(lv.clear));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn levels(r: f64, bottom: f64, clear: f64) -> Levels {
        Levels { r, bottom, clear }
    }

    fn steps(cycle: Cycle, lv: Levels, q: f64, p: f64) -> Vec<Step> {
        let mut v = Vec::new();
        drill(cycle, lv, q, p, RAPID_DELTA_MM, &mut |s| v.push(s));
        v
    }

    /// The G83 sequence rs274 prints for `G83 X4 Y4 Z-3 R2 Q1.2` under G99:
    /// feeds to 0.8, -0.4, -1.6, -2.8, -3 with a rapid to R and back to 0.254 above
    /// the last depth between them.
    #[test]
    fn g83_matches_linuxcnc() {
        let lv = levels(2.0, -3.0, 2.0);
        let s = steps(Cycle::G83, lv, 1.2, 0.0);
        let want = [
            Step::Feed(0.8),
            Step::Rapid(2.0),
            Step::Rapid(1.054),
            Step::Feed(-0.4),
            Step::Rapid(2.0),
            Step::Rapid(-0.146),
            Step::Feed(-1.6),
            Step::Rapid(2.0),
            Step::Rapid(-1.346),
            Step::Feed(-2.8),
            Step::Rapid(2.0),
            Step::Rapid(-2.546),
            Step::Feed(-3.0),
            Step::Rapid(2.0),
        ];
        assert_eq!(s.len(), want.len());
        for (a, b) in s.iter().zip(want) {
            match (a, b) {
                (Step::Feed(x), Step::Feed(y)) | (Step::Rapid(x), Step::Rapid(y)) => {
                    assert!((x - y).abs() < 1e-9, "{a:?} vs {b:?}")
                }
                _ => panic!("{a:?} vs {b:?}"),
            }
        }
        assert_eq!(pecks(&lv, 1.2), 4.0);
    }

    /// rs274 for `G73 Z-2 R1 Q0.7`: feeds to 0.3, -0.4, -1.1, -1.8, -2, each followed
    /// by a rapid 0.254 up; then the rapid to R.
    #[test]
    fn g73_breaks_chips_by_the_rapid_delta() {
        let lv = levels(1.0, -2.0, 1.0);
        let s = steps(Cycle::G73, lv, 0.7, 0.0);
        let feeds: Vec<f64> = s
            .iter()
            .filter_map(|s| match s {
                Step::Feed(z) => Some(*z),
                _ => None,
            })
            .collect();
        let want = [0.3, -0.4, -1.1, -1.8, -2.0];
        assert_eq!(feeds.len(), want.len());
        for (a, b) in feeds.iter().zip(want) {
            assert!((a - b).abs() < 1e-9);
        }
        assert!(matches!(s[1], Step::Rapid(z) if (z - 0.554).abs() < 1e-9));
        assert_eq!(*s.last().unwrap(), Step::Rapid(1.0));
    }

    #[test]
    fn bores_feed_out_and_dwell() {
        let lv = levels(1.0, -1.0, 5.0);
        assert_eq!(
            steps(Cycle::G89, lv, 0.0, 0.5),
            vec![
                Step::Feed(-1.0),
                Step::Dwell(0.5),
                Step::Feed(1.0),
                Step::Rapid(5.0)
            ]
        );
        assert_eq!(
            steps(Cycle::G85, lv, 0.0, 0.5),
            vec![Step::Feed(-1.0), Step::Feed(1.0), Step::Rapid(5.0)]
        );
        assert_eq!(
            steps(Cycle::G82, lv, 0.0, 0.25),
            vec![Step::Feed(-1.0), Step::Dwell(0.25), Step::Rapid(5.0)]
        );
        assert_eq!(
            steps(Cycle::G81, lv, 0.0, 0.0),
            vec![Step::Feed(-1.0), Step::Rapid(5.0)]
        );
    }
}
