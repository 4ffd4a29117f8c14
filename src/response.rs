//! The machine's predicted motion under the written command (issue 13, item 2): every
//! modelled axis is the second-order plant `simulate` uses ([`crate::sim::AxisModel`], the
//! exact discretization for the drive's linear interpolation between samples), with that
//! axis's f0 and ζ, started at rest at the command's first row and driven by the command
//! row by row. The axes without a model follow the command.
//!
//! A command that starts at rest (a whole program, or a window of the mm search, which
//! starts at a rest of its own) fixes the plant's state: y = u, y' = 0. A window that
//! starts inside a run differs from the whole command only before its blocks' motion, and
//! the plant forgets that difference as e^{−ζω0·t}: [`Plants::memory_s`] is the lead a
//! window needs for the forgotten part to be below e^{−[`MEMORY_TIME_CONSTANTS`]} of it.

use crate::machine::Machine;
use crate::shape::AxisShaping;
use crate::sim::AxisModel;
use crate::trajectory::Trajectory;

/// The lead a window of the mm search gets before the samples it measures, in time
/// constants 1/(ζω0) of the slowest-decaying modelled axis: the response there differs
/// from the whole program's by at most e^{−12} (6.1e-6) of the plant's state error at the
/// window's start (1.25 s on the paper's X axis; measured in the unit test
/// `a_window_response_measures_as_the_whole_response` and docs/tolerance_mm.md).
pub const MEMORY_TIME_CONSTANTS: f64 = 12.0;

/// The longest memory, s: an axis damped so little that its memory is longer (ζ = 0:
/// infinite) is still held on the whole command by the search's confirming pass, its
/// windows are only less exact.
pub const MAX_MEMORY_S: f64 = 10.0;

/// How long the response is followed past the command's last row (the command held), at
/// most, s: the plant's catching up with the end point and its ringing there.
pub const MAX_TAIL_S: f64 = 2.0;

/// The axes `simulate` and the response model: those with dynamics that are shaped, or
/// every axis with dynamics when nothing is shaped.
pub fn modelled_axes(machine: &Machine, shaping: &AxisShaping) -> [bool; 3] {
    let dynamics = machine.axes.as_array();
    std::array::from_fn(|a| dynamics[a].is_some() && (shaping.shaped[a] || !shaping.is_shaped()))
}

/// The plants of the modelled axes.
#[derive(Debug, Clone)]
pub struct Plants {
    models: [Option<AxisModel>; 3],
    /// [`MEMORY_TIME_CONSTANTS`] / min(ζω0), at most [`MAX_MEMORY_S`], s.
    memory_s: f64,
}

impl Plants {
    /// The plants of the machine's modelled axes ([`modelled_axes`]); None when no axis
    /// has a model.
    pub fn for_machine(machine: &Machine, shaping: &AxisShaping) -> Option<Self> {
        let dynamics = machine.axes.as_array();
        let modelled = modelled_axes(machine, shaping);
        let models: [Option<AxisModel>; 3] = std::array::from_fn(|a| {
            let d = dynamics[a].filter(|_| modelled[a])?;
            Some(AxisModel::new(d.f0_hz, d.zeta, machine.sample_period_s))
        });
        let slowest = models
            .iter()
            .flatten()
            .map(|m| m.zeta() * 2.0 * std::f64::consts::PI * m.f0_hz())
            .reduce(f64::min)?;
        Some(Plants {
            models,
            memory_s: (MEMORY_TIME_CONSTANTS / slowest).min(MAX_MEMORY_S),
        })
    }

    /// The lead before a sample for the plant's state there to be known from the command
    /// within e^{−[`MEMORY_TIME_CONSTANTS`]} of its error at the lead's start, s.
    pub fn memory_s(&self) -> f64 {
        self.memory_s
    }

    /// The predicted response to `command` on the same sample grid (same first index,
    /// runs and stops), followed past its last row, the command held there, for
    /// [`Plants::memory_s`] (at most [`MAX_TAIL_S`]). The plants start at rest at the
    /// first row.
    pub fn respond(&self, command: &Trajectory) -> Trajectory {
        let n = command.rows.len();
        let Some(&last) = command.rows.last() else {
            return command.clone();
        };
        let extra = (self.memory_s.min(MAX_TAIL_S) / command.period_s).ceil() as usize;
        let mut rows = command.rows.clone();
        rows.resize(n + extra, last);
        for (a, model) in self.models.iter().enumerate() {
            let Some(model) = model else { continue };
            let u: Vec<f64> = command.rows.iter().map(|r| r[a]).collect();
            for (row, y) in rows.iter_mut().zip(model.simulate(&u, extra).position) {
                row[a] = y;
            }
        }
        Trajectory {
            first_index: command.first_index,
            rows,
            period_s: command.period_s,
            runs: command.runs.clone(),
            stops: command.stops.clone(),
            carried_axes: 0,
            carried: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::machine::PAPER_X;

    fn line(rows: Vec<[f64; 3]>) -> Trajectory {
        Trajectory {
            first_index: 7,
            rows,
            period_s: 1e-3,
            runs: Vec::new(),
            stops: Vec::new(),
            carried_axes: 0,
            carried: Vec::new(),
        }
    }

    /// A ramp at v on X, Y still: the plant tracks it with the lag 2ζv/ω0 of the ramp
    /// response's closed form (r(t) = t − 2ζ/ω0 + decaying terms), Y stays on the command
    /// (unmodelled here), and the tail holds the end point the plant settles on.
    #[test]
    fn a_ramp_is_followed_with_the_closed_form_lag() {
        let mut m = Machine::paper();
        m.axes.y = None;
        let shaping = AxisShaping::for_machine(&m);
        assert_eq!(modelled_axes(&m, &shaping), [true, false, false]);
        let plants = Plants::for_machine(&m, &shaping).unwrap();
        let w0 = 2.0 * std::f64::consts::PI * PAPER_X.f0_hz;
        let memory = MEMORY_TIME_CONSTANTS / (PAPER_X.zeta * w0);
        assert!((plants.memory_s() - memory).abs() < 1e-12);
        let v = 50.0;
        let n = 3000;
        let rows: Vec<[f64; 3]> = (0..n)
            .map(|i| [v * (i as f64 * 1e-3).min(2.0), 3.0, 0.0])
            .collect();
        let r = plants.respond(&line(rows));
        assert_eq!(r.first_index, 7);
        assert_eq!(
            r.rows.len(),
            n + (memory.min(MAX_TAIL_S) / 1e-3).ceil() as usize
        );
        // 1.9 s in: 18 time constants, the transient below 1e-7 of its start.
        let i = 1900;
        let lag = v * 1e-3 * i as f64 - r.rows[i][0];
        let expected = 2.0 * PAPER_X.zeta * v / w0;
        assert!((lag - expected).abs() < 1e-6, "{lag} vs {expected}");
        assert!(r.rows.iter().all(|p| p[1] == 3.0 && p[2] == 0.0));
        let end = r.rows.last().unwrap()[0];
        assert!((end - 100.0).abs() < 1e-3, "{end}");
    }

    /// No dynamics on any modelled axis: no plants.
    #[test]
    fn no_model_no_plants() {
        let mut m = Machine::paper();
        m.axes.x = None;
        m.axes.y = None;
        let shaping = AxisShaping::for_machine(&m);
        assert!(Plants::for_machine(&m, &shaping).is_none());
    }
}
