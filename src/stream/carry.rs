//! The carried axes of one run (`--extra-axes carry`): unshaped values that follow the
//! delay-aligned programmed motion p(t − τ), the reference the compensation of section 4.2
//! aligns the written command to. Inside a block a value goes linearly in the distance
//! travelled along it; before the run's motion it holds the run's start, after it the end.

use crate::plan::Block;
use crate::profile::Phases;
use std::collections::VecDeque;

struct Piece {
    start_s: f64,
    end_s: f64,
    length_mm: f64,
    phases: Phases,
    from: [f64; 7],
    to: [f64; 7],
}

/// The carried values of a run's rows, asked for in order of their local index.
pub struct Track {
    pieces: VecDeque<Piece>,
    t: f64,
    count: usize,
    period_s: f64,
    tau_s: f64,
    /// The run's values at its start.
    pub start: [f64; 7],
    /// Local index of the next row asked for, once the first is known.
    pub next: Option<i64>,
}

/// A block's carried values at its start and end.
pub fn ends(block: &Block) -> ([f64; 7], [f64; 7]) {
    block
        .carry
        .as_ref()
        .map_or(([0.0; 7], [0.0; 7]), |c| (c.from, c.to))
}

impl Track {
    pub fn new(period_s: f64, tau_s: f64) -> Self {
        Track {
            pieces: VecDeque::new(),
            t: 0.0,
            count: 0,
            period_s,
            tau_s,
            start: [0.0; 7],
            next: None,
        }
    }

    /// The run's next block, on the same clock as the renderer's (`RunRender::push`).
    pub fn push(&mut self, block: &Block, phases: &Phases, pause_s: f64) {
        let (from, to) = ends(block);
        if self.count == 0 {
            self.start = from;
        } else {
            self.t += pause_s;
        }
        let start_s = self.t;
        self.t += phases.duration();
        self.count += 1;
        self.pieces.push_back(Piece {
            start_s,
            end_s: self.t,
            length_mm: block.length_mm,
            phases: *phases,
            from,
            to,
        });
    }

    /// The values of the row at local index `n` (rows asked for in increasing order).
    pub fn at(&mut self, n: i64) -> [f64; 7] {
        let t = n as f64 * self.period_s - self.tau_s;
        if t <= 0.0 {
            return self.start;
        }
        while self.pieces.len() > 1 && t >= self.pieces[1].start_s {
            self.pieces.pop_front();
        }
        let Some(p) = self.pieces.front() else {
            return self.start;
        };
        if t >= p.end_s {
            return p.to;
        }
        let f = (p.phases.distance_at(t - p.start_s) / p.length_mm).clamp(0.0, 1.0);
        std::array::from_fn(|a| p.from[a] + (p.to[a] - p.from[a]) * f)
    }
}

/// Appends the values of the axes in `mask` (bit i for `CARRIED[i]`, in that order).
pub fn put(out: &mut Vec<f64>, mask: u8, values: &[f64; 7]) {
    for (a, v) in values.iter().enumerate() {
        if mask & (1 << a) != 0 {
            out.push(*v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Carried;

    fn block(length: f64, from: f64, to: f64) -> Block {
        Block {
            start_mm: [0.0; 3],
            end_mm: [length, 0.0, 0.0],
            length_mm: length,
            dir: [1.0, 0.0, 0.0],
            feed_mm_s: 10.0,
            accel_mm_s2: 100.0,
            rapid: false,
            line: 1,
            carry: Some(Box::new(Carried {
                from: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, from],
                to: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, to],
                axes: 1 << 6,
            })),
        }
    }

    /// A block at constant speed (entry = exit = feed) covers distance v·t: the carried
    /// value is linear in time, from `from` at τ to `to` at τ + L/v; a pause holds the
    /// block's end and the next block starts from its own `from` (a step).
    #[test]
    fn values_follow_the_distance_along_each_block() {
        let (period, tau) = (0.001, 0.05);
        let mut tr = Track::new(period, tau);
        let b1 = block(10.0, 0.0, 2.0);
        let ph1 = b1.phases(10.0, 10.0);
        tr.push(&b1, &ph1, 0.0);
        let b2 = block(5.0, 1.0, 3.0);
        let ph2 = b2.phases(10.0, 10.0);
        tr.push(&b2, &ph2, 0.5);
        let e = |tr: &mut Track, n: i64| tr.at(n)[6];
        assert_eq!(e(&mut tr, -3), 0.0);
        assert_eq!(e(&mut tr, 50), 0.0);
        // t − τ = 0.25 s: 2.5 mm of 10 → a quarter of the way.
        assert!((e(&mut tr, 300) - 0.5).abs() < 1e-12);
        assert!((e(&mut tr, 1049) - 2.0 * 0.999).abs() < 1e-12);
        // in the pause after block 1 (t − τ in [1, 1.5)): its end
        assert_eq!(e(&mut tr, 1300), 2.0);
        // block 2 from 1.5 s: half way at 1.75 s
        assert!((e(&mut tr, 1800) - 2.0).abs() < 1e-12);
        assert_eq!(e(&mut tr, 5000), 3.0);
    }
}
