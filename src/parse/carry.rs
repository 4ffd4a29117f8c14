//! `--extra-axes carry`: the axes cornerplan does not plan (A B C U V W, and E of 3D
//! printers) carried along as values that go linearly, in path length, along the moves of
//! the line that programs them, and step where a line moves them alone.

use super::Command;

/// The carried axes in their column order (LinuxCNC's A B C U V W, then a printer's E).
pub const CARRIED: [u8; 7] = *b"ABCUVWE";

/// The index of `letter` in [`CARRIED`].
pub fn index(letter: u8) -> Option<usize> {
    CARRIED.iter().position(|&c| c == letter)
}

/// The carried axes' state of an interpreter.
#[derive(Debug, Clone, Default)]
pub struct Carry {
    /// Machine values (program value plus the G92 offset), mm or degrees.
    pub pos: [f64; 7],
    /// G92 offsets of the carried axes.
    g92: [f64; 7],
    /// M83 (true) / M82 (false) since the last G90/G91: E's distance mode; None: E
    /// follows G90/G91 (as Marlin's G90/G91 reset it).
    e_relative: Option<bool>,
    /// Axes named so far (bit i for `CARRIED[i]`).
    pub used: u8,
    /// The words of the line being read.
    pub words: [Option<f64>; 7],
}

/// What else a line did that changes how its carried words are read.
pub struct LineModes {
    /// G91 in force after the line.
    pub incremental: bool,
    /// G20 in force after the line.
    pub inch: bool,
    /// The line has G90 or G91.
    pub distance_word: bool,
    /// The line has M82 (Some(false)) or M83 (Some(true)).
    pub e_mode: Option<bool>,
    /// The line has G92 (set the offsets from its words).
    pub g92: bool,
    /// The line has G92.1 or G92.2 (offsets off).
    pub g92_off: bool,
}

impl Carry {
    /// Applies the line's words (taken from `self.words`) after the line was interpreted:
    /// `out[before..]` are the commands it made, `start` the position before it. The
    /// values go linearly in path length along the line's moves; a line without a move
    /// steps them (a [`Command::Carry`] with no move after it).
    pub fn finish_line(
        &mut self,
        modes: &LineModes,
        start: [f64; 3],
        no: usize,
        before: usize,
        out: &mut Vec<Command>,
    ) {
        if modes.distance_word {
            self.e_relative = None;
        }
        if let Some(rel) = modes.e_mode {
            self.e_relative = Some(rel);
        }
        if modes.g92_off {
            self.g92 = [0.0; 7];
        }
        let words = std::mem::take(&mut self.words);
        if words.iter().all(Option::is_none) {
            return;
        }
        let mut target = self.pos;
        for (a, w) in words.iter().enumerate() {
            let Some(v) = *w else { continue };
            self.used |= 1 << a;
            // A B C are angles (degrees, not scaled by G20), U V W and E lengths.
            let v = if modes.inch && a >= 3 { v * 25.4 } else { v };
            if modes.g92 {
                self.g92[a] = self.pos[a] - v;
                continue;
            }
            let relative = if CARRIED[a] == b'E' {
                self.e_relative.unwrap_or(modes.incremental)
            } else {
                modes.incremental
            };
            target[a] = if relative {
                self.pos[a] + v
            } else {
                v + self.g92[a]
            };
        }
        if target == self.pos {
            return;
        }
        let from = self.pos;
        self.pos = target;
        let used = self.used;
        let carry = |end: [f64; 7], step: bool| Command::Carry {
            end,
            axes: used,
            step,
            line: no,
        };
        // The line's path length, then a value before each of its moves.
        let mut total = 0.0;
        let mut p = start;
        for c in &out[before..] {
            if let Command::Move { end_mm, .. } = c {
                total += super::norm3(p, *end_mm);
                p = *end_mm;
            }
        }
        if total == 0.0 {
            out.push(carry(target, true));
            return;
        }
        let made: Vec<Command> = out.drain(before..).collect();
        let mut done = 0.0;
        let mut p = start;
        let last = made
            .iter()
            .rposition(|c| matches!(c, Command::Move { .. }))
            .expect("a move");
        for (k, c) in made.into_iter().enumerate() {
            if let Command::Move { end_mm, .. } = c {
                done += super::norm3(p, end_mm);
                p = end_mm;
                let f = done / total;
                let end = if k == last {
                    target
                } else {
                    std::array::from_fn(|a| from[a] + (target[a] - from[a]) * f)
                };
                out.push(carry(end, false));
            }
            out.push(c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{parse, Command, ParseOptions};
    use std::f64::consts::PI;

    fn carried(src: &str) -> Vec<Command> {
        let opts = ParseOptions {
            carry_extra_axes: true,
            ..ParseOptions::default()
        };
        parse(src.as_bytes(), "t.gcode", &opts).unwrap().commands
    }

    /// (end, step) of every Carry, with the E value (index 6).
    fn e_values(cmds: &[Command]) -> Vec<(f64, bool)> {
        cmds.iter()
            .filter_map(|c| match c {
                Command::Carry { end, step, .. } => Some((end[6], *step)),
                _ => None,
            })
            .collect()
    }

    /// Absolute E (M82), G92 E0 (the machine value goes on: the offset is the value at
    /// the reset), an E-only retraction (a step), relative E (M83) and G20 (E in inches).
    #[test]
    fn e_follows_the_printer_modes() {
        let src = "G21 G90 M82\nG92 E0\nG1 X10 E2 F600\nG1 E1\nG92 E0\nG1 X20 E3\nM83\nG1 X30 E0.5\nG20\nG1 X1.5 E0.1\n";
        let p = parse(
            src.as_bytes(),
            "t.gcode",
            &ParseOptions {
                carry_extra_axes: true,
                ..ParseOptions::default()
            },
        )
        .unwrap();
        // M82/M83 are read, not warned about as ignored
        assert!(
            p.warnings.iter().all(|w| !w.message.contains("M8")),
            "{:?}",
            p.warnings
        );
        let cmds = p.commands;
        let got = e_values(&cmds);
        let want = [
            (2.0, false),
            (1.0, true),
            (4.0, false),
            (4.5, false),
            (4.5 + 2.54, false),
        ];
        assert_eq!(got.len(), want.len(), "{got:?}");
        for (g, w) in got.iter().zip(want) {
            assert!((g.0 - w.0).abs() < 1e-12 && g.1 == w.1, "{got:?}");
        }
        // every non-step Carry comes right before its move
        for (k, c) in cmds.iter().enumerate() {
            if let Command::Carry { step: false, .. } = c {
                assert!(matches!(cmds[k + 1], Command::Move { .. }));
            }
        }
    }

    /// An arc's chords: E at each chord end is the programmed change times the arc length
    /// so far over the whole arc (the angle so far over the arc's angle), and A (degrees,
    /// G91) goes the same way.
    #[test]
    fn values_go_linearly_in_path_length_along_an_arc() {
        let cmds = carried("G1 X10 Y0 F600\nG91 G3 X-20 Y0 I-10 J0 E5 A90\n");
        let mut n = 0;
        for (k, c) in cmds.iter().enumerate() {
            let Command::Carry { end, axes, .. } = c else {
                continue;
            };
            assert_eq!(*axes, 1 | 1 << 6);
            let Command::Move { end_mm, .. } = cmds[k + 1] else {
                panic!("a move after a carry");
            };
            let angle = end_mm[1].atan2(end_mm[0]);
            let f = angle / PI;
            let f = if end_mm[1] < 1e-12 && end_mm[0] < 0.0 {
                1.0
            } else {
                f
            };
            assert!((end[6] - 5.0 * f).abs() < 1e-9, "{end:?} at {end_mm:?}");
            assert!((end[0] - 90.0 * f).abs() < 1e-9);
            n += 1;
        }
        assert!(n > 10, "{n} chords");
    }

    /// A line naming an extra axis but not changing it makes no Carry; without the option
    /// the word is refused naming both options.
    #[test]
    fn unchanged_values_make_nothing_and_the_refusal_names_the_options() {
        assert!(e_values(&carried("G1 X1 E0 F60\n")).is_empty());
        let e = parse(b"G1 X1 E1 F60\n", "t.gcode", &ParseOptions::default()).unwrap_err();
        assert!(
            e.message.contains("--extra-axes carry") && e.message.contains("--ignore-extra-axes")
        );
    }
}
