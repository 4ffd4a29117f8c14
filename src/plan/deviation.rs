//! The corner deviation estimate (section 3, Eq. 9–17), with every event in the window
//! superposed (DESIGN.md, "Corner deviation estimate").
//!
//! For a shaped axis with shaper (Aᵢ, tᵢ) and plant (ω0, ζ), s̃ and r̃ are the plant's
//! responses to the shaped unit step and shaped unit ramp. With e(u) = 1 − s(u) the
//! unshaped step error, E(x) = ∫₀ˣ e and F(x) = ∫₀ˣ E (both closed form),
//!   I_s(w) = Σ Aᵢ [min(w, tᵢ) + E((w − tᵢ)⁺)],
//!   I_r(w) = Σ Aᵢ [min(w, tᵢ)²/2 + tᵢ (w − tᵢ)⁺ + F((w − tᵢ)⁺)].
//! Both are tabulated once per axis on [0, t_last] and read by cubic Hermite
//! interpolation with their exact derivatives, so each event costs a few multiply-adds.

use crate::machine::AxisDynamics;
use crate::shape::Shaper;
use std::f64::consts::PI;

/// The closed-form step-error integrals of one plant.
#[derive(Debug, Clone, Copy)]
struct Plant {
    /// λ = −σ + iωd, as (re, im).
    lambda: (f64, f64),
    /// c = 1 − iσ/ωd, so that e(u) = Re[c·e^{λu}].
    c: (f64, f64),
}

fn cmul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}
fn cdiv(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let d = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
}

impl Plant {
    fn new(axis: AxisDynamics) -> Self {
        let w0 = 2.0 * PI * axis.f0_hz;
        let sigma = axis.zeta * w0;
        let wd = w0 * (1.0 - axis.zeta * axis.zeta).sqrt();
        Plant {
            lambda: (-sigma, wd),
            c: (1.0, -sigma / wd),
        }
    }

    /// (e(x), E(x), F(x)) for x ≥ 0.
    fn integrals(&self, x: f64) -> (f64, f64, f64) {
        let (re, im) = self.lambda;
        let mag = (re * x).exp();
        let ex = (mag * (im * x).cos(), mag * (im * x).sin());
        let e = cmul(self.c, ex).0;
        let em1 = (ex.0 - 1.0, ex.1);
        let big_e = cmul(self.c, cdiv(em1, self.lambda)).0;
        let l2 = cmul(self.lambda, self.lambda);
        let f_inner = (
            cdiv(em1, l2).0 - cdiv((x, 0.0), self.lambda).0,
            cdiv(em1, l2).1 - cdiv((x, 0.0), self.lambda).1,
        );
        let big_f = cmul(self.c, f_inner).0;
        (e, big_e, big_f)
    }
}

/// Table of I_s, I_r (and their derivatives) for one shaped axis.
#[derive(Debug, Clone)]
pub struct AxisIntegrals {
    shaper: Shaper,
    plant: Plant,
    window_s: f64,
    step: f64,
    /// The closed forms split into powers of τ and e^{−λτ} (see [`Sums`]).
    split: Split,
    /// Per knot: [I_s, I_s', I_r, I_r'] (a fixed length, so a clamped knot index needs no
    /// bounds check).
    table: Box<[[f64; 4]; KNOTS + 1]>,
}

/// Knots of the table; with exact derivatives the cubic Hermite error is far below 1e-9.
const KNOTS: usize = 2048;

impl AxisIntegrals {
    /// Tabulates the axis's integrals over its shaper's window [0, t_last].
    pub fn new(shaper: &Shaper, axis: AxisDynamics) -> Self {
        let plant = Plant::new(axis);
        let mut me = AxisIntegrals {
            shaper: shaper.clone(),
            plant,
            window_s: shaper.duration(),
            step: shaper.duration() / KNOTS as f64,
            split: Split::new(plant, shaper),
            table: Box::new([[0.0; 4]; KNOTS + 1]),
        };
        for k in 0..=KNOTS {
            me.table[k] = me.exact(k as f64 * me.step);
        }
        me
    }

    /// The estimate window t_last of this axis.
    pub fn window_s(&self) -> f64 {
        self.window_s
    }

    /// [I_s(w), I_s'(w), I_r(w), I_r'(w)] from the closed forms.
    pub fn exact(&self, w: f64) -> [f64; 4] {
        let mut out = [0.0; 4];
        for (&a, &t) in self.shaper.amplitudes.iter().zip(&self.shaper.times_s) {
            if w <= t {
                out[0] += a * w;
                out[1] += a;
                out[2] += a * w * w / 2.0;
                out[3] += a * w;
            } else {
                let (e, big_e, big_f) = self.plant.integrals(w - t);
                out[0] += a * (t + big_e);
                out[1] += a * e;
                out[2] += a * (t * t / 2.0 + t * (w - t) + big_f);
                out[3] += a * (t + big_e);
            }
        }
        out
    }

    /// (I_s(w), I_r(w)) by Hermite interpolation; 0 for w ≤ 0.
    // Inlined into the δ̂ walk: a call there spills every live float register.
    #[inline(always)]
    pub fn lookup(&self, w: f64) -> (f64, f64) {
        if w <= 0.0 {
            return (0.0, 0.0);
        }
        if self.step == 0.0 {
            return (0.0, 0.0);
        }
        self.interpolate(w)
    }

    /// [`AxisIntegrals::lookup`] for 0 < w (so the table has a step).
    #[inline(always)]
    fn interpolate(&self, w: f64) -> (f64, f64) {
        let x = (w / self.step).min(KNOTS as f64);
        // 0 < x ≤ KNOTS: the narrow cast floors it as the wide one would, with less
        // saturation code
        let k = (x as i32 as usize).min(KNOTS - 1);
        let u = x - k as f64;
        let (p, q) = (&self.table[k], &self.table[k + 1]);
        let h = self.step;
        let u2 = u * u;
        let u3 = u2 * u;
        let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
        let h10 = u3 - 2.0 * u2 + u;
        let h01 = -2.0 * u3 + 3.0 * u2;
        let h11 = u3 - u2;
        let is = h00 * p[0] + h10 * h * p[1] + h01 * q[0] + h11 * h * q[1];
        let ir = h00 * p[2] + h10 * h * p[3] + h01 * q[2] + h11 * h * q[3];
        (is, ir)
    }
}

/// An event of the axis velocity command: a step `s` (mm/s, per axis) and a slope change
/// `r` (mm/s², per axis) at time `tau_s` after the junction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    pub tau_s: f64,
    pub step: [f64; 3],
    pub slope: [f64; 3],
}

/// The estimator of every shaped axis.
#[derive(Debug, Clone)]
pub struct Estimator {
    /// Per axis X, Y, Z: the integrals if the axis is shaped.
    pub axes: [Option<AxisIntegrals>; 3],
    /// Every b and t_last of every axis's split, sorted.
    bounds: Vec<f64>,
}

impl Estimator {
    /// δ̂ₐ for each axis from the events of one window (Eq. 17 superposed); events at or
    /// past an axis's window end do not count (half-open window).
    pub fn per_axis(&self, events: &[Event]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (a, integrals) in self.axes.iter().enumerate() {
            let Some(ax) = integrals else { continue };
            let w = ax.window_s();
            let mut d = 0.0;
            for e in events {
                if e.tau_s >= w {
                    continue;
                }
                let (is, ir) = ax.lookup(w - e.tau_s);
                d += e.step[a] * is + e.slope[a] * ir;
            }
            out[a] = d;
        }
        out
    }

    /// Adds one event's terms to δ̂ₐ per axis: [`Estimator::per_axis`] one event at a time,
    /// with the same expressions, so summing events in order gives the same bits.
    // Inlined into the δ̂ walk, like the lookups.
    #[inline(always)]
    pub fn add(&self, d: &mut [f64; 3], tau_s: f64, step: [f64; 3], slope: [f64; 3]) {
        for (a, integrals) in self.axes.iter().enumerate() {
            let Some(ax) = integrals else { continue };
            let w = ax.window_s();
            if tau_s >= w {
                continue;
            }
            // tau_s < w: w − tau_s > 0, and the window is not empty
            let (is, ir) = ax.interpolate(w - tau_s);
            d[a] += step[a] * is + slope[a] * ir;
        }
    }

    /// The longest window of the shaped axes.
    pub fn window_s(&self) -> f64 {
        self.axes
            .iter()
            .flatten()
            .map(|a| a.window_s())
            .fold(0.0, f64::max)
    }
}

/// e^{z} for complex z = (re, im).
fn cexp(z: (f64, f64)) -> (f64, f64) {
    let m = z.0.exp();
    (m * z.1.cos(), m * z.1.sin())
}

fn cadd(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 + b.0, a.1 + b.1)
}

/// One impulse of the shaper in the split form: amplitude A, time t, b = t_last − t (an
/// event at τ < b has w = t_last − τ past the impulse) and e^{λb}.
#[derive(Debug, Clone, Copy)]
struct Tap {
    amp: f64,
    t: f64,
    b: f64,
    grow: (f64, f64),
}

/// The closed forms of I_s and I_r, split so that a sum over many events needs only their
/// sums of powers of τ and of e^{−λτ}. Per impulse (A, t), with x = w − t:
/// - w ≤ t: A·[S·w + R·w²/2];
/// - w > t: A·[S·(t − Re c₁) + R·(t²/2 − Re c₂) + R·x·(t − Re c₁) + Re(e^{λx}(c₁S + c₂R))],
///
/// with c₁ = c/λ and c₂ = c/λ² (E(x) = Re[c₁(e^{λx} − 1)], F(x) = Re[c₂(e^{λx} − 1)] −
/// x·Re c₁, the integrals of [`Plant::integrals`]); and e^{λx} = e^{λb}·e^{−λτ}.
#[derive(Debug, Clone)]
struct Split {
    lambda: (f64, f64),
    c1: (f64, f64),
    c2: (f64, f64),
    taps: Vec<Tap>,
}

impl Split {
    fn new(plant: Plant, shaper: &Shaper) -> Self {
        let c1 = cdiv(plant.c, plant.lambda);
        let c2 = cdiv(c1, plant.lambda);
        let end = shaper.duration();
        let taps = shaper
            .amplitudes
            .iter()
            .zip(&shaper.times_s)
            .map(|(&amp, &t)| {
                let b = end - t;
                Tap {
                    amp,
                    t,
                    b,
                    grow: cexp((plant.lambda.0 * b, plant.lambda.1 * b)),
                }
            })
            .collect();
        Split {
            lambda: plant.lambda,
            c1,
            c2,
            taps,
        }
    }

    /// e^{−λτ}.
    fn decay(&self, tau: f64) -> (f64, f64) {
        if tau == 0.0 {
            return (1.0, 0.0);
        }
        cexp((-self.lambda.0 * tau, -self.lambda.1 * tau))
    }
}

/// One axis's sums over a run of events, τ from the run's start: Σ S, Σ S·τ, Σ R, Σ R·τ,
/// Σ R·τ², Σ S·e^{−λτ}, Σ R·e^{−λτ}, and e^{−λ·duration} to move a later run's sums onto
/// this run's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisSums {
    s0: f64,
    s1: f64,
    r0: f64,
    r1: f64,
    r2: f64,
    zs: (f64, f64),
    zr: (f64, f64),
    shift: (f64, f64),
}

const NO_SUMS: AxisSums = AxisSums {
    s0: 0.0,
    s1: 0.0,
    r0: 0.0,
    r1: 0.0,
    r2: 0.0,
    zs: (0.0, 0.0),
    zr: (0.0, 0.0),
    shift: (1.0, 0.0),
};

/// What a run of consecutive junctions and blocks adds to δ̂ₐ wherever it lies in an
/// estimate window, as sums that do not depend on where: with them, Eq. 17 superposed over
/// the whole run costs a few operations per shaper impulse rather than some per event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sums {
    /// Duration of the run, s.
    dur: f64,
    /// The run holds a junction that ends every walk through it (a run break or the end).
    blocked: bool,
    axes: [AxisSums; 3],
}

impl Default for Sums {
    fn default() -> Self {
        Sums {
            dur: 0.0,
            blocked: false,
            axes: [NO_SUMS; 3],
        }
    }
}

impl Sums {
    /// Duration of the run, s.
    pub fn duration(&self) -> f64 {
        self.dur
    }

    /// Marks the run as one no walk crosses.
    pub fn block(&mut self) {
        self.blocked = true;
    }
}

/// Local index of the first junction of a walk where the sums of runs may take over from
/// the event-by-event walk: a walk through fewer junctions is bit for bit today's.
pub const DENSE_LEGS: usize = 32;

/// Junctions per leaf of a [`SumTree`].
const BUCKET: usize = 4;

/// The sums of runs of 8·2^l consecutive junctions (level l), aligned on the program's
/// junction numbers (so a window's tree holds the same runs however the program was cut
/// into windows), recomputed only where a junction changed and only when an estimate asks.
/// Built the first time a walk is dense; until then it costs nothing.
#[derive(Debug, Clone, Default)]
pub struct SumTree {
    /// Program junction number of junction 0 of the window.
    base: usize,
    len: usize,
    /// Per level, per node from the level's first (see [`SumTree::first`]): its sums and
    /// whether a junction below changed since.
    levels: Vec<Vec<(Sums, bool)>>,
    /// Per node of level [`BLOCK_LEVEL`] from the level's first: the sums of its buckets
    /// from its start and to its end (see [`Block`]).
    blocks: Vec<Block>,
}

/// The level of the tree whose nodes also hold [`Block`]s: 64 buckets, 256 junctions.
const BLOCK_LEVEL: usize = 6;

/// Buckets per [`Block`].
const BLOCK_BUCKETS: usize = 1 << BLOCK_LEVEL;

/// A node of level [`BLOCK_LEVEL`] with the sums of every run of its buckets that starts
/// at its start (`head[q]`: buckets `0 .. q`) or ends at its end (`tail[q]`: buckets
/// `q ..`), each a chain of the buckets' sums in order: a walk takes the run from anywhere
/// in the block to its end, or from its start to anywhere in it, as one run, where the
/// levels below would take one run per level on each side. A run of `head` or `tail`
/// holds only its own junctions, so its sums do not depend on the junctions around it
/// (nor on how the program was cut into windows).
#[derive(Debug, Clone, Default)]
struct Block {
    head: Vec<Sums>,
    tail: Vec<Sums>,
    /// A junction of the block changed since the sums were made (or they never were).
    stale: bool,
}

impl SumTree {
    /// The program's index of the first node of `level` held.
    fn first(&self, level: usize) -> usize {
        (self.base / BUCKET) >> level
    }

    /// The tree now spans junctions `0 .. len` of the window (those from the old end on are
    /// new).
    pub fn resize(&mut self, len: usize) {
        let old = self.len;
        self.len = len;
        if self.levels.is_empty() || len == 0 {
            return;
        }
        let last = (self.base + len - 1) / BUCKET;
        let mut level = 0;
        loop {
            let count = (last >> level) - self.first(level) + 1;
            if level == self.levels.len() {
                self.levels.push(Vec::new());
            }
            self.levels[level].resize(count, (Sums::default(), false));
            if count == 1 {
                break;
            }
            level += 1;
        }
        let blocks = (last >> BLOCK_LEVEL) - self.first(BLOCK_LEVEL) + 1;
        let stale = Block {
            stale: true,
            ..Block::default()
        };
        self.blocks.resize(blocks, stale);
        // new nodes are marked with their ancestors (a node is marked only with its
        // parent, so that marking can stop at the first marked one)
        self.touch(old.min(len).saturating_sub(1), len - 1);
    }

    /// Junctions `0 .. count` of the window were dropped.
    pub fn drain(&mut self, count: usize) {
        self.base += count;
        self.len -= count;
        self.levels.clear();
        self.blocks.clear();
    }

    /// Junctions `lo ..= hi` of the window changed (marks their buckets and every node
    /// above them, up to the first one already marked: a marked node's ancestors are all
    /// marked).
    pub fn touch(&mut self, lo: usize, hi: usize) {
        if self.levels.is_empty() || self.len == 0 {
            return;
        }
        let hi = hi.min(self.len - 1);
        if lo > hi {
            return;
        }
        let first_block = self.first(BLOCK_LEVEL);
        let blocks = (((self.base + lo) / BUCKET) >> BLOCK_LEVEL)
            ..=(((self.base + hi) / BUCKET) >> BLOCK_LEVEL);
        for b in blocks {
            if let Some(block) = self.blocks.get_mut(b - first_block) {
                block.stale = true;
            }
        }
        let firsts: Vec<usize> = (0..self.levels.len()).map(|l| self.first(l)).collect();
        for bucket in (self.base + lo) / BUCKET..=(self.base + hi) / BUCKET {
            let mut i = bucket;
            for (level, nodes) in self.levels.iter_mut().enumerate() {
                let node = &mut nodes[i - firsts[level]];
                if node.1 {
                    break;
                }
                node.1 = true;
                i /= 2;
            }
        }
    }

    fn build(&mut self) {
        let len = self.len;
        self.len = 0;
        self.levels.push(Vec::new());
        self.resize(len);
    }

    /// Where node `i` (the program's numbering) of `level` is held, recomputed first if a
    /// junction below changed; None where the node is not held.
    fn node(
        &mut self,
        level: usize,
        i: usize,
        est: &Estimator,
        leg: &impl Fn(usize) -> Sums,
    ) -> Option<usize> {
        let at = i.checked_sub(self.first(level))?;
        if !self.levels.get(level)?.get(at)?.1 {
            return Some(at);
        }
        let mut acc = Sums::default();
        if level == 0 {
            let (lo, hi) = (i * BUCKET, (i + 1) * BUCKET);
            if lo < self.base || hi > self.base + self.len {
                // not all inside the window
                acc.blocked = true;
            } else {
                for g in lo..hi {
                    est.append(&mut acc, &leg(g - self.base));
                }
            }
        } else {
            let left = self.node(level - 1, 2 * i, est, leg);
            let right = self.node(level - 1, 2 * i + 1, est, leg);
            match (left, right) {
                (Some(l), Some(r)) => {
                    let below = &self.levels[level - 1];
                    acc = below[l].0;
                    est.append(&mut acc, &below[r].0);
                }
                _ => acc.blocked = true,
            }
        }
        self.levels[level][at] = (acc, false);
        Some(at)
    }

    /// Where block `b` (the program's numbering) is held, its sums made first if a junction
    /// of it changed; None where it is not held. A bucket the tree does not hold counts as
    /// one no walk crosses.
    fn block(&mut self, b: usize, est: &Estimator, leg: &impl Fn(usize) -> Sums) -> Option<usize> {
        let at = b.checked_sub(self.first(BLOCK_LEVEL))?;
        if !self.blocks.get(at)?.stale {
            return Some(at);
        }
        let mut head = std::mem::take(&mut self.blocks[at].head);
        let mut tail = std::mem::take(&mut self.blocks[at].tail);
        let blocked = Sums {
            blocked: true,
            ..Sums::default()
        };
        tail.clear();
        for q in 0..BLOCK_BUCKETS {
            let s = match self.node(0, b * BLOCK_BUCKETS + q, est, leg) {
                Some(k) => self.levels[0][k].0,
                None => blocked,
            };
            tail.push(s);
        }
        tail.push(Sums::default());
        head.clear();
        head.push(Sums::default());
        let mut acc = Sums::default();
        for s in &tail[..BLOCK_BUCKETS] {
            est.append(&mut acc, s);
            head.push(acc);
        }
        for q in (0..BLOCK_BUCKETS).rev() {
            let mut acc = tail[q];
            est.append(&mut acc, &tail[q + 1]);
            tail[q] = acc;
        }
        self.blocks[at] = Block {
            head,
            tail,
            stale: false,
        };
        Some(at)
    }

    /// The longest run starting at junction `j` of the window (a multiple of the bucket in
    /// the program's numbering) that the tree holds whole, that no walk stops inside, and
    /// that ends before `limit` when started at `tau`: its sums and its number of
    /// junctions. Inside a block, the run to the block's end is tried first; at a block's
    /// start, the nodes of the block's level and above, then the longest run of the
    /// block's first buckets; below, the tree's nodes. `level` is the level of the walk's
    /// last run (one above is tried first: runs grow a level at a time, so a walk tries
    /// few nodes that do not fit); `tries` counts the runs looked at.
    #[allow(clippy::too_many_arguments)]
    pub fn run_at(
        &mut self,
        j: usize,
        tau: f64,
        limit: f64,
        est: &Estimator,
        leg: &impl Fn(usize) -> Sums,
        level: &mut usize,
        tries: &mut usize,
    ) -> Option<(Sums, usize)> {
        let g = self.base + j;
        if g % BUCKET != 0 || j >= self.len {
            return None;
        }
        if self.levels.is_empty() {
            self.build();
        }
        let bucket = g / BUCKET;
        let (b, q) = (bucket / BLOCK_BUCKETS, bucket % BLOCK_BUCKETS);
        let fits = |s: &Sums| !s.blocked && tau + s.dur < limit;
        if q != 0 {
            *tries += 1;
            if let Some(at) = self.block(b, est, leg) {
                let s = &self.blocks[at].tail[q];
                if fits(s) {
                    *level = BLOCK_LEVEL - 1;
                    return Some((*s, (BLOCK_BUCKETS - q) * BUCKET));
                }
            }
        } else {
            if let Some(run) =
                self.node_run(bucket, tau, limit, BLOCK_LEVEL, est, leg, level, tries)
            {
                return Some(run);
            }
            *tries += 1;
            if let Some(at) = self.block(b, est, leg) {
                let head = &self.blocks[at].head;
                // head[q] fits for q up to some count (durations grow, blocks stay)
                let count = head[1..].partition_point(fits);
                if count > 0 {
                    *level = 0;
                    return Some((head[count], count * BUCKET));
                }
            }
        }
        self.node_run(bucket, tau, limit, 0, est, leg, level, tries)
    }

    /// [`SumTree::run_at`] from the tree's nodes of `min_level` and above.
    #[allow(clippy::too_many_arguments)]
    fn node_run(
        &mut self,
        bucket: usize,
        tau: f64,
        limit: f64,
        min_level: usize,
        est: &Estimator,
        leg: &impl Fn(usize) -> Sums,
        level: &mut usize,
        tries: &mut usize,
    ) -> Option<(Sums, usize)> {
        let top = (bucket.trailing_zeros() as usize)
            .min(self.levels.len() - 1)
            .min(level.saturating_add(1));
        for l in (min_level..=top).rev() {
            *tries += 1;
            let Some(at) = self.node(l, bucket >> l, est, leg) else {
                continue;
            };
            let s = &self.levels[l][at].0;
            if !s.blocked && tau + s.dur < limit {
                *level = l;
                return Some((*s, BUCKET << l));
            }
        }
        None
    }
}

/// The sums of the runs a walk took whole, gathered between two consecutive boundaries of
/// the split (every b and t_last of every axis), and added to δ̂ₐ when the walk leaves them.
#[derive(Debug, Clone)]
pub struct Gathered {
    /// Index of the boundary the gathered runs lie below.
    upper: usize,
    /// Start of the first gathered run (τ from the junction).
    anchor: f64,
    /// Where the next run must start to be gathered with these.
    next: f64,
    sums: Sums,
    any: bool,
}

impl Estimator {
    /// The estimator of these axes (None: not shaped).
    pub fn new(axes: [Option<AxisIntegrals>; 3]) -> Self {
        // an event's w crosses an impulse of some axis only at one of these
        let mut bounds: Vec<f64> = axes
            .iter()
            .flatten()
            .flat_map(|ax| ax.split.taps.iter().map(|t| t.b).chain([ax.window_s]))
            .collect();
        bounds.sort_by(f64::total_cmp);
        bounds.dedup();
        Estimator { axes, bounds }
    }

    /// The boundaries of the split, sorted (the last is the longest window).
    pub fn bounds(&self) -> &[f64] {
        &self.bounds
    }

    /// Adds one event at `tau` (from the run's start) to a run's sums.
    pub fn push(&self, sums: &mut Sums, tau: f64, step: [f64; 3], slope: [f64; 3]) {
        for (a, integrals) in self.axes.iter().enumerate() {
            let Some(ax) = integrals else { continue };
            let (s, r) = (step[a], slope[a]);
            if s == 0.0 && r == 0.0 {
                continue;
            }
            let e = ax.split.decay(tau);
            let m = &mut sums.axes[a];
            m.s0 += s;
            m.s1 += s * tau;
            m.r0 += r;
            m.r1 += r * tau;
            m.r2 += r * tau * tau;
            m.zs = cadd(m.zs, (s * e.0, s * e.1));
            m.zr = cadd(m.zr, (r * e.0, r * e.1));
        }
    }

    /// Closes a run's sums at its duration.
    pub fn close(&self, sums: &mut Sums, dur: f64) {
        sums.dur = dur;
        for (a, integrals) in self.axes.iter().enumerate() {
            if let Some(ax) = integrals {
                sums.axes[a].shift = ax.split.decay(dur);
            }
        }
    }

    /// `acc` followed by `next`: `next`'s sums moved onto `acc`'s clock.
    fn append(&self, acc: &mut Sums, next: &Sums) {
        let d = acc.dur;
        for (a, integrals) in self.axes.iter().enumerate() {
            if integrals.is_none() {
                continue;
            }
            let (m, n) = (&mut acc.axes[a], &next.axes[a]);
            m.s1 += n.s1 + d * n.s0;
            m.s0 += n.s0;
            m.r2 += n.r2 + 2.0 * d * n.r1 + d * d * n.r0;
            m.r1 += n.r1 + d * n.r0;
            m.r0 += n.r0;
            m.zs = cadd(m.zs, cmul(m.shift, n.zs));
            m.zr = cadd(m.zr, cmul(m.shift, n.zr));
            m.shift = cmul(m.shift, n.shift);
        }
        acc.dur += next.dur;
        acc.blocked |= next.blocked;
    }

    /// Nothing gathered yet.
    pub fn gathered(&self) -> Gathered {
        Gathered {
            upper: 0,
            anchor: 0.0,
            next: 0.0,
            sums: Sums::default(),
            any: false,
        }
    }

    /// Gathers a run of sums starting at `tau` and lying below boundary `upper` (and at or
    /// above the one before); first adds to δ̂ₐ what was gathered elsewhere.
    pub fn gather(&self, g: &mut Gathered, upper: usize, tau: f64, run: &Sums, d: &mut [f64; 3]) {
        if g.any && (g.upper != upper || g.next != tau) {
            self.flush(g, d);
        }
        if !g.any {
            *g = Gathered {
                upper,
                anchor: tau,
                next: tau,
                sums: Sums::default(),
                any: true,
            };
        }
        self.append(&mut g.sums, run);
        g.next = tau + run.dur;
    }

    /// Adds the gathered runs' terms to δ̂ₐ (the split closed forms, per impulse).
    pub fn flush(&self, g: &mut Gathered, d: &mut [f64; 3]) {
        if !g.any {
            return;
        }
        g.any = false;
        let upper = self.bounds[g.upper];
        let anchor = g.anchor;
        for (a, integrals) in self.axes.iter().enumerate() {
            let Some(ax) = integrals else { continue };
            if upper > ax.window_s {
                // at or past this axis's window end
                continue;
            }
            let sp = &ax.split;
            let m = &g.sums.axes[a];
            let back = sp.decay(anchor);
            let z1 = cmul(sp.c1, m.zs);
            let z2 = cmul(sp.c2, m.zr);
            let z = cadd(z1, z2);
            let mut sum = 0.0;
            for tap in &sp.taps {
                let term = if upper <= tap.b {
                    let x0 = tap.b - anchor;
                    let lag = tap.t - sp.c1.0;
                    let poly = m.s0 * lag
                        + m.r0 * (tap.t * tap.t / 2.0 - sp.c2.0)
                        + lag * (x0 * m.r0 - m.r1);
                    poly + cmul(cmul(tap.grow, back), z).0
                } else {
                    let u0 = ax.window_s - anchor;
                    u0 * m.s0 - m.s1 + (u0 * u0 * m.r0 - 2.0 * u0 * m.r1 + m.r2) / 2.0
                };
                sum += tap.amp * term;
            }
            d[a] += sum;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    use crate::machine::{PAPER_X as X, PAPER_Y as Y};

    /// DESIGN.md's reference values at w = t_last (6 significant digits).
    #[test]
    fn design_reference_values() {
        let x = AxisIntegrals::new(&Shaper::zvd(X), X);
        let y = AxisIntegrals::new(&Shaper::zvd(Y), Y);
        let common = Shaper::zvd(X).convolve(&Shaper::zvd(Y));
        let cx = AxisIntegrals::new(&common, X);
        let cy = AxisIntegrals::new(&common, Y);
        let cases = [
            (&x, 0.0197093, 0.000567352),
            (&y, 0.0116693, 0.000203158),
            (&cx, 0.0307299, 0.00148811),
            (&cy, 0.0305250, 0.00145247),
        ];
        for (ax, is, ir) in cases {
            let (gs, gr) = ax.lookup(ax.window_s());
            assert_relative_eq!(gs, is, max_relative = 5e-6);
            assert_relative_eq!(gr, ir, max_relative = 5e-6);
        }
    }

    /// scipy reference (tests/data/deviation_integrals.json, numerical ODE integration)
    /// at several window lengths, to 1e-9 relative.
    #[test]
    fn scipy_reference_vectors() {
        let text = include_str!("../../tests/data/deviation_integrals.json");
        let v: serde_json::Value = serde_json::from_str(text).unwrap();
        let cases = v["cases"].as_array().expect("cases");
        assert_eq!(cases.len(), 4);
        for case in cases {
            let axis = AxisDynamics {
                f0_hz: case["f0_hz"].as_f64().unwrap(),
                zeta: case["zeta"].as_f64().unwrap(),
            };
            let floats = |key: &str| -> Vec<f64> {
                case[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            };
            let shaper = Shaper {
                amplitudes: floats("shaper_A"),
                times_s: floats("shaper_t"),
            };
            let ax = AxisIntegrals::new(&shaper, axis);
            let (ws, is_ref, ir_ref) = (floats("w"), floats("I_s"), floats("I_r"));
            for ((&w, &is_want), &ir_want) in ws.iter().zip(&is_ref).zip(&ir_ref) {
                let [is, _, ir, _] = ax.exact(w);
                assert_relative_eq!(is, is_want, max_relative = 1e-9);
                assert_relative_eq!(ir, ir_want, max_relative = 1e-9);
                if w <= ax.window_s() {
                    let (ls, lr) = ax.lookup(w);
                    assert_relative_eq!(ls, is, max_relative = 1e-10);
                    assert_relative_eq!(lr, ir, max_relative = 1e-10);
                }
            }
        }
    }

    /// The table agrees with the closed form between knots.
    #[test]
    fn table_interpolation_is_accurate() {
        let ax = AxisIntegrals::new(&Shaper::zvd(X), X);
        for i in 1..997 {
            let w = ax.window_s() * i as f64 / 997.0;
            let [is, _, ir, _] = ax.exact(w);
            let (ls, lr) = ax.lookup(w);
            assert!((ls - is).abs() < 1e-13, "I_s at {w}");
            assert!((lr - ir).abs() < 1e-15, "I_r at {w}");
        }
    }

    /// E(∞) = 2ζ/ω0 (the plant's ramp lag), and the derivatives are the integrands.
    #[test]
    fn plant_integrals_closed_form_checks() {
        let p = Plant::new(X);
        let w0 = 2.0 * PI * X.f0_hz;
        let (_, e_inf, _) = p.integrals(50.0);
        assert_relative_eq!(e_inf, 2.0 * X.zeta / w0, max_relative = 1e-12);
        let (e0, big_e0, f0) = p.integrals(0.0);
        assert_relative_eq!(e0, 1.0, epsilon = 1e-15);
        assert!(big_e0.abs() < 1e-16 && f0.abs() < 1e-18);
        let h = 1e-6;
        for x in [0.003, 0.02, 0.1] {
            let d_e = (p.integrals(x + h).1 - p.integrals(x - h).1) / (2.0 * h);
            let d_f = (p.integrals(x + h).2 - p.integrals(x - h).2) / (2.0 * h);
            assert_relative_eq!(d_e, p.integrals(x).0, epsilon = 1e-8);
            assert_relative_eq!(d_f, p.integrals(x).1, epsilon = 1e-10);
        }
    }
}
