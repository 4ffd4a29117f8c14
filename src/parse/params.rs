//! The interpreter's state as LinuxCNC's read-only parameters: the current position
//! (#5420-#5428, `#<_x>` ...), the modes (`#<_metric>`, `#<_motion_mode>` ...), the active
//! coordinate system (#5220, `#<_coord_system>`) and the stored positions and offsets
//! (#5161-#5169 G28, #5181-#5189 G30, #5211-#5219 G92, #5221-#5389 G54-G59.3).
//!
//! Positions are in program units (G20/G21 in force) in the current coordinate system.
//! The stored positions and offsets read 0 (LinuxCNC's start-up state) until the
//! interpreter models them; writes to them are stored as ordinary parameters.

use super::arc::Plane;
use super::expr::MachineParams;
use super::{Interp, Motion};

impl MachineParams for Interp<'_> {
    fn numbered(&self, n: u32) -> Option<f64> {
        let unit = if self.inch { 25.4 } else { 1.0 };
        match n {
            5420..=5422 => Some(self.pos[(n - 5420) as usize] / unit),
            // A B C U V W: the machine has none, so they stay 0.
            5423..=5428 => Some(0.0),
            // The coordinate system as 1 (G54) ..= 9 (G59.3).
            5220 => Some(f64::from(coord_index(self.coord_sys))),
            _ => None,
        }
    }

    fn named(&self, name: &str) -> Option<f64> {
        let unit = if self.inch { 25.4 } else { 1.0 };
        let flag = |b: bool| Some(f64::from(u8::from(b)));
        match name {
            "_x" => Some(self.pos[0] / unit),
            "_y" => Some(self.pos[1] / unit),
            "_z" => Some(self.pos[2] / unit),
            "_a" | "_b" | "_c" | "_u" | "_v" | "_w" => Some(0.0),
            "_coord_system" => Some(f64::from(self.coord_sys)),
            "_metric" => flag(!self.inch),
            "_imperial" => flag(self.inch),
            "_absolute" => flag(!self.incremental),
            "_incremental" => flag(self.incremental),
            "_inverse_time" => flag(false),
            "_units_per_minute" => flag(true),
            "_units_per_rev" => flag(false),
            "_feed" => Some(self.feed_mm_s.map_or(0.0, |f| f * 60.0 / unit)),
            "_rpm" | "_speed" => Some(0.0),
            "_motion_mode" => Some(match self.motion {
                None => 800.0,
                Some(Motion::Rapid) => 0.0,
                Some(Motion::Linear) => 10.0,
                Some(Motion::Cw) => 20.0,
                Some(Motion::Ccw) => 30.0,
            }),
            "_plane" => Some(match self.plane {
                Plane::Xy => 170.0,
                Plane::Zx => 180.0,
                Plane::Yz => 190.0,
            }),
            "_ccomp" => Some(400.0),
            _ => None,
        }
    }

    fn write(&mut self, _n: u32, _value: f64) -> bool {
        false
    }
}

/// G54 → 1 ... G59 → 6, G59.1 → 7, G59.2 → 8, G59.3 → 9 (the code ×10).
fn coord_index(code: u32) -> u32 {
    match code {
        540..=590 => (code - 540) / 10 + 1,
        591..=593 => code - 591 + 7,
        _ => 1,
    }
}
