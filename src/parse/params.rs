//! The interpreter's state as LinuxCNC's read-only parameters: the current position
//! (#5420-#5428, `#<_x>` ...), the modes (`#<_metric>`, `#<_motion_mode>` ...), the active
//! coordinate system (#5220, `#<_coord_system>`) and the stored positions and offsets
//! (#5161-#5169 G28, #5181-#5189 G30, #5211-#5219 G92, #5221-#5389 G54-G59.3).
//!
//! Positions are in program units (G20/G21 in force) in the current coordinate system;
//! the stored positions and offsets are the interpreter's [`super::offsets::Offsets`]
//! (mm there, converted here), and writing one of them (`#5221 = 10`) sets it.

use super::arc::Plane;
use super::cycles::Cycle;
use super::expr::MachineParams;
use super::{FeedMode, Interp, Motion};

impl MachineParams for Interp<'_> {
    fn numbered(&self, n: u32) -> Option<f64> {
        let unit = self.unit();
        if let Some(v) = self.off.position_param(n, self.pos) {
            return Some(v / unit);
        }
        // The coordinate system index and the G92 flag are not lengths.
        if matches!(n, 5210 | 5220) {
            return self.off.param(n);
        }
        self.off.param(n).map(|v| v / unit)
    }

    fn named(&self, name: &str) -> Option<f64> {
        let unit = self.unit();
        let flag = |b: bool| Some(f64::from(u8::from(b)));
        match name {
            "_x" => self.numbered(5420),
            "_y" => self.numbered(5421),
            "_z" => self.numbered(5422),
            "_a" | "_b" | "_c" | "_u" | "_v" | "_w" => Some(0.0),
            "_coord_system" => Some(f64::from(super::offsets::SYSTEMS[self.off.active])),
            "_metric" => flag(!self.m.inch),
            "_imperial" => flag(self.m.inch),
            "_absolute" => flag(!self.m.incremental),
            "_incremental" => flag(self.m.incremental),
            "_inverse_time" => flag(self.m.feed_mode == FeedMode::InverseTime),
            "_units_per_minute" => flag(self.m.feed_mode == FeedMode::PerMinute),
            "_units_per_rev" => flag(self.m.feed_mode == FeedMode::PerRev),
            "_feed" => Some(self.m.feed_mm_s.map_or(0.0, |f| f * 60.0 / unit)),
            "_rpm" | "_speed" => Some(self.m.spindle_rpm.unwrap_or(0.0)),
            "_motion_mode" => Some(match self.motion {
                None => 800.0,
                Some(Motion::Rapid) => 0.0,
                Some(Motion::Linear) => 10.0,
                Some(Motion::Cw) => 20.0,
                Some(Motion::Ccw) => 30.0,
                Some(Motion::Cubic) => 50.0,
                Some(Motion::Quadratic) => 51.0,
                Some(Motion::Cycle(c)) => cycle_code(c),
            }),
            "_plane" => Some(match self.m.plane {
                Plane::Xy => 170.0,
                Plane::Zx => 180.0,
                Plane::Yz => 190.0,
            }),
            "_ccomp" => Some(400.0),
            _ => None,
        }
    }

    fn write(&mut self, n: u32, value: f64) -> bool {
        let v = if matches!(n, 5210 | 5220) {
            value
        } else {
            value * self.unit()
        };
        self.off.set_param(n, v)
    }
}

impl Interp<'_> {
    /// mm per program unit.
    fn unit(&self) -> f64 {
        if self.m.inch {
            25.4
        } else {
            1.0
        }
    }
}

/// `#<_motion_mode>` of a canned cycle: its G code ×10.
fn cycle_code(c: Cycle) -> f64 {
    match c {
        Cycle::G73 => 730.0,
        Cycle::G81 => 810.0,
        Cycle::G82 => 820.0,
        Cycle::G83 => 830.0,
        Cycle::G85 => 850.0,
        Cycle::G86 => 860.0,
        Cycle::G89 => 890.0,
    }
}
