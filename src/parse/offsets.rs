//! The machine state that turns program coordinates into machine coordinates: the nine
//! work coordinate systems (G54–G59.3), the G92 offset, the stored G28/G30 positions and
//! the tool length offset, with LinuxCNC's parameter numbers for each.
//!
//! All values are in mm. LinuxCNC keeps its parameters in the program's units: a caller
//! that reads or writes them while G20 is in force converts (÷ or × 25.4).
//!
//! A machine position is the program position plus [`Offsets::origin`]:
//! `machine = program + g5x[active] + g92 (when on) + tool`, axis by axis (LinuxCNC's
//! canonical interface; coordinate rotation is not modelled and refused by the caller).

/// Axes LinuxCNC keeps state for, in its parameter order: X Y Z A B C U V W.
pub(crate) const AXES: usize = 9;

/// The nine work coordinate systems' codes ×10 (G54 … G59.3), index 0 = G54.
pub(crate) const SYSTEMS: [u32; 9] = [540, 550, 560, 570, 580, 590, 591, 592, 593];

/// Offsets and stored positions, mm (see the module notes).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Offsets {
    /// Work offsets of G54 … G59.3 (parameters 5221 + 20·k + axis).
    pub g5x: [[f64; AXES]; 9],
    /// Index of the coordinate system in force, 0 = G54 (parameter 5220 holds index + 1).
    pub active: usize,
    /// G92 offset (parameters 5211–5219).
    pub g92: [f64; AXES],
    /// Whether the G92 offset applies (parameter 5210).
    pub g92_on: bool,
    /// G28 position, machine coordinates (parameters 5161–5169).
    pub g28: [f64; AXES],
    /// G30 position, machine coordinates (parameters 5181–5189).
    pub g30: [f64; AXES],
    /// Tool length offset in force (G43 / G43.1; zero after G49), parameters 5401–5409.
    pub tool: [f64; AXES],
    /// Tool number in the spindle (parameter 5400).
    pub tool_number: u32,
}

impl Default for Offsets {
    /// LinuxCNC's start-up state with an empty parameter file: everything zero, G54.
    fn default() -> Self {
        Offsets {
            g5x: [[0.0; AXES]; 9],
            active: 0,
            g92: [0.0; AXES],
            g92_on: false,
            g28: [0.0; AXES],
            g30: [0.0; AXES],
            tool: [0.0; AXES],
            tool_number: 0,
        }
    }
}

// The parameter accessors are the interface of the expression layer's predefined
// parameters (#5161 … #5428); until it reads them only the tests do.
#[allow(dead_code)]
impl Offsets {
    /// Where program coordinate 0 of `axis` is in machine coordinates.
    pub(crate) fn origin(&self, axis: usize) -> f64 {
        let g92 = if self.g92_on { self.g92[axis] } else { 0.0 };
        self.g5x[self.active][axis] + g92 + self.tool[axis]
    }

    /// The program coordinate of machine position `machine` on `axis`.
    pub(crate) fn to_program(&self, axis: usize, machine: f64) -> f64 {
        machine - self.origin(axis)
    }

    /// Index of a work coordinate system from its code ×10 (540 → 0, 593 → 8).
    pub(crate) fn system_index(code10: u32) -> Option<usize> {
        SYSTEMS.iter().position(|&c| c == code10)
    }

    /// Value of LinuxCNC parameter `n` (mm, or a count/flag), when it is one of the
    /// offset parameters kept here. 5420–5428 (the current position) need the position:
    /// see [`Offsets::position_param`].
    pub(crate) fn param(&self, n: u32) -> Option<f64> {
        let axis = |base: u32| (n >= base && n < base + AXES as u32).then(|| (n - base) as usize);
        if let Some(a) = axis(5161) {
            return Some(self.g28[a]);
        }
        if let Some(a) = axis(5181) {
            return Some(self.g30[a]);
        }
        if n == 5210 {
            return Some(if self.g92_on { 1.0 } else { 0.0 });
        }
        if let Some(a) = axis(5211) {
            return Some(self.g92[a]);
        }
        if n == 5220 {
            return Some((self.active + 1) as f64);
        }
        if (5221..5400).contains(&n) {
            let (k, r) = ((n - 5221) / 20, (n - 5221) % 20);
            return match r {
                0..=8 => Some(self.g5x[k as usize][r as usize]),
                // 5230 + 20·k: the XY rotation, never set here.
                9 => Some(0.0),
                _ => None,
            };
        }
        if n == 5400 {
            return Some(f64::from(self.tool_number));
        }
        if let Some(a) = axis(5401) {
            return Some(self.tool[a]);
        }
        None
    }

    /// Sets LinuxCNC parameter `n` (as `#n = v` does); false when `n` is not one kept
    /// here or is read-only (5400–5409, 5420–5428, the rotations, and 5220 outside 1–9).
    pub(crate) fn set_param(&mut self, n: u32, v: f64) -> bool {
        let axis = |base: u32| (n >= base && n < base + AXES as u32).then(|| (n - base) as usize);
        if let Some(a) = axis(5161) {
            self.g28[a] = v;
        } else if let Some(a) = axis(5181) {
            self.g30[a] = v;
        } else if n == 5210 {
            self.g92_on = v != 0.0;
        } else if let Some(a) = axis(5211) {
            self.g92[a] = v;
        } else if n == 5220 {
            if !(1.0..=9.0).contains(&v) || v.fract() != 0.0 {
                return false;
            }
            self.active = v as usize - 1;
        } else if (5221..5400).contains(&n) && (n - 5221) % 20 <= 8 {
            self.g5x[((n - 5221) / 20) as usize][((n - 5221) % 20) as usize] = v;
        } else {
            return false;
        }
        true
    }

    /// Parameters 5420–5428: the current position in program coordinates, from the
    /// machine position of X Y Z (other axes read 0).
    pub(crate) fn position_param(&self, n: u32, machine_xyz: [f64; 3]) -> Option<f64> {
        if !(5420..5420 + AXES as u32).contains(&n) {
            return None;
        }
        let a = (n - 5420) as usize;
        Some(if a < 3 {
            self.to_program(a, machine_xyz[a])
        } else {
            0.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn origin_adds_the_active_system_g92_and_tool() {
        let mut o = Offsets::default();
        o.g5x[1] = [10.0, 20.0, 30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        o.active = 1;
        o.g92[0] = -5.0;
        o.tool[2] = 7.0;
        assert_eq!(o.origin(0), 10.0);
        o.g92_on = true;
        assert_eq!(o.origin(0), 5.0);
        assert_eq!(o.origin(2), 37.0);
        assert_eq!(o.to_program(0, 5.0), 0.0);
    }

    /// The numbers of LinuxCNC's parameter table (its manual, "Numbered Parameters").
    #[test]
    fn parameters_follow_linuxcnc_numbering() {
        let mut o = Offsets::default();
        assert!(o.set_param(5241, 1.5)); // G55 X
        assert!(o.set_param(5383, -2.0)); // G59.3 Z
        assert!(o.set_param(5163, 4.0)); // G28 Z
        assert!(o.set_param(5181, 3.0)); // G30 X
        assert!(o.set_param(5212, 6.0)); // G92 Y
        assert!(o.set_param(5220, 2.0)); // G55 active
        assert_eq!(o.g5x[1][0], 1.5);
        assert_eq!(o.g5x[8][2], -2.0);
        assert_eq!(o.g28[2], 4.0);
        assert_eq!(o.g30[0], 3.0);
        assert_eq!(o.g92[1], 6.0);
        assert_eq!(o.active, 1);
        assert_eq!(o.param(5220), Some(2.0));
        assert_eq!(o.param(5250), Some(0.0)); // G55 rotation
        assert_eq!(o.param(5241), Some(1.5));
        assert!(!o.set_param(5220, 10.0));
        assert!(!o.set_param(5230, 1.0));
        assert!(!o.set_param(5401, 1.0));
        assert_eq!(o.param(5100), None);
        assert_eq!(
            o.position_param(5420, [3.0, 0.0, 0.0]),
            Some(3.0 - o.origin(0))
        );
    }
}
