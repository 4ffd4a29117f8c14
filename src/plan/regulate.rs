//! The regulation loop of section 4.1 as a worklist over a window of blocks, shared by the
//! in-memory planner (one window: the whole program) and the streaming one.
//!
//! **The order.** k starts at 1 everywhere. While some junction's δ̂ exceeds the tolerance
//! (and it is not a stop and its k is not yet 0), the one with the *lowest index* is
//! lowered by the k step (or straight to the largest k on the grid whose V3 falls below its
//! current speed: the jump rule of DESIGN.md); the look-ahead is re-run from it only as far
//! as W and V change, and δ̂ is re-estimated exactly at the junctions whose window can see a
//! changed speed. So the state is always the pure function of the k's: W the backward pass
//! of the caps, V the forward pass of W, δ̂ the estimate of V. One junction is lowered at a
//! time, so the result does not depend on how the program is cut into windows.
//!
//! **Why a window gives the whole-program result.** Let D = Vmax²/2A (braking distance) and
//! S = 1.01·D + 1 µm. A window whose end is treated as a stop has W (and so V) equal to the
//! whole program's, bit for bit, at every junction at least S before its end: the provisional
//! W is never above the true one, and the first junction (going back from the end) where the
//! provisional chain reaches its cap has W = cap in both; past S the chain is above Vmax ≥
//! every cap, so such a junction exists. δ̂ of a junction reads speeds only up to one estimate
//! window at the fastest feed (Vf·t_last) ahead, so it is exact wherever that stretch is
//! exact. Lowering junction v changes W only behind v and V only up to S past v. Hence,
//! with the whole program's ops made in order and all of them inside the exact prefix, the
//! window holds the same state; the lowest violator of the exact prefix is the whole
//! program's lowest violator. When it is too close to the window's end, more blocks are read.
//!
//! **Finality.** A later op can still walk back (lowering v can raise δ̂ up to S + Vf·t_last
//! behind it). A junction is handed out once it lies [`Regulator::lag_mm`] (four such
//! hops) and [`LAG_JUNCTIONS`] junctions behind the lowest junction that can still change; if an op ever reaches a handed-out junction, the window
//! was too short and [`Regulator::overrun`] says so (the streaming pipeline fails rather than
//! write a different plan).
//!
//! **Cost linear in the program.** Two rules keep the work per junction independent of how
//! many junctions one shaper window or one braking distance holds (20 000 collinear 1 nm
//! segments are all inside both):
//! - *Held back.* Taking in blocks re-runs W, V and the legs over the junctions within
//!   S + Vf·t_last of the old end (the tail); [`Regulator::extend`] holds new blocks back
//!   until they are at least as many as the tail, so each take-in costs at most about
//!   twice the blocks it brings. Holding back is cutting the program into longer windows,
//!   which does not change the result.
//! - *Estimated once exact.* A junction is estimated first when [`Regulator::settle`] may
//!   lower it (it lies before `ok_until`, so every speed its walk reads is exact), and
//!   afterwards only when an op changes a speed it reads; before, its δ̂ would be redone
//!   at every take-in. Every run of the tree such a walk takes lies inside the window (it
//!   fits in the estimate window, so it ends within Vf·t_last of the junction), so the walk
//!   is the whole program's, bit for bit. With no lowering, each junction is estimated once.
//!
//! **The window's cap.** Where more than [`WINDOW_CAP_BLOCKS`] blocks lie inside one
//! braking distance or one δ̂ window (a million 1 nm segments), no junction is final until
//! the dense stretch ends, and the window would hold all of it. Instead, once it holds the
//! cap, [`Regulator::force_out`] hands out its older half as a finite planner buffer does:
//! the speeds were planned with the window's end a stop (W = 0 there), so from every
//! speed handed out the machine can still stop within the blocks held. The violators
//! among them are lowered first; then their speeds are *pinned*: the forward pass keeps
//! them, so later blocks (which only raise W) and later ops cannot change a speed handed
//! out. An op whose lowered W the last pinned speed could not brake to is refused and its
//! junction no longer regulated (its δ̂ is then reported above the tolerance): the
//! acceleration is never exceeded. What is *not* exact there: a δ̂ handed out by force is
//! the estimate on the speeds held at that moment; its walk reads speeds of the held half
//! that later blocks may still raise (in a window this dense, one shaper window reaches
//! past the held blocks, so they cannot all be pinned without stopping). The tests check
//! the δ̂ on the final speeds against the tolerance on every class of dense program. The
//! cap costs speed only where the pieces are that dense (the first such corner is warned
//! about, with its speed and its caps); the work and the memory per piece no longer grow
//! with them. Below the cap the pin is never set and the plan is the exact one above.

use super::deviation::SumTree;
use super::{eta, turning_angle, Block, Junction, Leg, Planner, Segments};

/// The working state over blocks `base .. base + blocks.len()` of the program. Local index
/// i is global junction/block `base + i`; junction `blocks.len()` is the window's end (the
/// program's end once `ended`).
pub struct Regulator<'p> {
    planner: &'p Planner,
    base: usize,
    blocks: Vec<Block>,
    junctions: Vec<Junction>,
    ended: bool,
    /// Distance from the window's start to each junction, mm.
    pos: Vec<f64>,
    q: Vec<f64>,
    eta: Vec<f64>,
    static_cap: Vec<f64>,
    v3_unit: Vec<f64>,
    steps: Vec<u32>,
    cap: Vec<f64>,
    w: Vec<f64>,
    v: Vec<f64>,
    delta: Vec<f64>,
    delta_axis: Vec<[f64; 3]>,
    /// Per block: what the δ̂ estimates read of its profile at the current speeds.
    segs: Vec<Segments>,
    /// Per junction: what the δ̂ walks read there at the current speeds.
    legs: Vec<Leg>,
    /// Runs of the legs, for walks through dense windows.
    tree: SumTree,
    /// Whether walks take runs from the tree (off: event by event, as before the tree;
    /// for the tests that compare the two).
    dense: bool,
    /// Junctions and runs visited by the δ̂ walks: in all, and at most by one walk.
    visits: usize,
    max_visits: usize,
    /// δ̂ estimates made, and junctions the look-ahead passes and the leg renewals visited.
    estimates: usize,
    pass_steps: usize,
    /// Per junction: how many junctions past it its last δ̂ estimate read a speed of.
    reads: Vec<usize>,
    /// Per junction: above the tolerance and can still be lowered.
    violator: Vec<bool>,
    violators: usize,
    /// No junction below this one is a violator.
    violator_floor: usize,
    /// Local junctions `..frozen` have been handed out.
    frozen: usize,
    /// Local junctions `..fresh` hold the estimate of the current speeds (and `reads`,
    /// `violator` with it); those from `fresh` on are estimated once the speeds they read
    /// are exact (see the module notes).
    fresh: usize,
    /// Blocks and junctions given to [`Regulator::extend`] and not yet taken into the
    /// window (see the module notes).
    pending_blocks: Vec<Block>,
    pending_junctions: Vec<Junction>,
    ops: usize,
    overrun: bool,
    k_steps_max: u32,
    /// η(0), the Eq. 20 normalisation.
    eta0: f64,
    /// S of the module notes, mm.
    settle_mm: f64,
    /// Vf·t_last: how far ahead a δ̂ estimate reads, mm.
    reach_mm: f64,
    /// Extra caps and the regulated junctions, by global index (in-memory use only).
    options: super::PlanOptions,
    /// Most blocks the window holds before it hands junctions out by force (see the
    /// module notes, *The window's cap*).
    cap_blocks: usize,
    /// Local junctions `..pin` were handed out by force: their speeds are fixed (0: none;
    /// the exact mode).
    pin: usize,
    /// Local junctions `..forced` were handed out by force.
    forced: usize,
    /// Per junction: a lowering was refused because the pinned speeds could not brake to
    /// it; the junction is no longer regulated.
    stuck: Vec<bool>,
    /// The cap's warning, once, when it first slowed the plan.
    warnings: Vec<super::PlanWarning>,
    warned: bool,
}

/// The window's cap on the blocks it holds ([`Regulator::extend`] and
/// [`Regulator::settle`]; see the module notes): past it the planner hands out the older
/// half of the window as a finite planner buffer would.
pub const WINDOW_CAP_BLOCKS: usize = 1 << 16;

/// A handed-out junction also lies at least this many junctions behind the lowest one
/// that can still change: on long blocks a walk back of a few ops covers few millimetres
/// per junction but still one or two junctions per op.
pub const LAG_JUNCTIONS: usize = 256;

/// One junction's figures in the window ([`Regulator::figures`]); V2 needs the block
/// before, which the window may have dropped, so the caller forms it.
#[derive(Debug, Clone, Copy)]
pub struct Figures {
    pub q_rad: f64,
    pub eta: f64,
    pub k: f64,
    /// Backward-pass candidate V1 = √(W_{j+1}² + 2·A·L), mm/s (0 at the window's end).
    pub v1: f64,
    /// Eq. 21 cap V3 = k·Vmax·η(q)/η(0), mm/s.
    pub v3: f64,
    pub cap: f64,
    pub speed: f64,
    pub delta_mm2: f64,
    pub delta_axis_mm: [f64; 3],
}

/// The regulator's work, counted ([`Regulator::work`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Work {
    /// δ̂ estimates made.
    pub estimates: usize,
    /// Junctions visited by the look-ahead passes and the renewals of the legs.
    pub pass_steps: usize,
    /// Junctions and runs visited by the δ̂ walks.
    pub visits: usize,
}

/// Everything the in-memory planner takes from a finished regulator.
pub struct Parts {
    pub blocks: Vec<Block>,
    pub junctions: Vec<Junction>,
    pub q: Vec<f64>,
    pub eta: Vec<f64>,
    pub k: Vec<f64>,
    pub v3_unit: Vec<f64>,
    pub cap: Vec<f64>,
    pub w: Vec<f64>,
    pub v: Vec<f64>,
    pub delta: Vec<f64>,
    pub delta_axis: Vec<[f64; 3]>,
    pub ops: usize,
}

impl<'p> Regulator<'p> {
    pub fn new(planner: &'p Planner) -> Self {
        let m = &planner.machine;
        let k_steps_max = ((1.0 / m.k_step) - 1e-9).ceil() as u32;
        let vmax = m.max_feed_mm_s.max(m.rapid_speed());
        let window = planner.estimator.as_ref().map_or(0.0, |e| e.window_s());
        Regulator {
            planner,
            base: 0,
            blocks: Vec::new(),
            junctions: Vec::new(),
            ended: false,
            pos: Vec::new(),
            q: Vec::new(),
            eta: Vec::new(),
            static_cap: Vec::new(),
            v3_unit: Vec::new(),
            steps: Vec::new(),
            cap: Vec::new(),
            w: Vec::new(),
            v: Vec::new(),
            delta: Vec::new(),
            delta_axis: Vec::new(),
            segs: Vec::new(),
            legs: Vec::new(),
            tree: SumTree::default(),
            dense: true,
            visits: 0,
            max_visits: 0,
            estimates: 0,
            pass_steps: 0,
            reads: Vec::new(),
            violator: Vec::new(),
            violators: 0,
            violator_floor: 0,
            frozen: 0,
            fresh: 0,
            pending_blocks: Vec::new(),
            pending_junctions: Vec::new(),
            ops: 0,
            overrun: false,
            k_steps_max,
            eta0: eta(0.0, m.eta_c),
            // the weakest block acceleration: per-axis limits only lower A along a block,
            // never below the smallest axis limit
            settle_mm: 1.01 * vmax * vmax
                / (2.0
                    * m.axis_limits
                        .as_array()
                        .iter()
                        .filter_map(|l| l.max_accel_mm_s2)
                        .fold(m.accel_mm_s2, f64::min))
                + 1e-3,
            reach_mm: vmax * window,
            options: super::PlanOptions::default(),
            cap_blocks: WINDOW_CAP_BLOCKS,
            pin: 0,
            forced: 0,
            stuck: Vec::new(),
            warnings: Vec::new(),
            warned: false,
        }
    }

    /// Sets the window's cap on the blocks it holds (at least 64; for the tests).
    pub fn set_window_cap(&mut self, blocks: usize) {
        self.cap_blocks = blocks.max(64);
    }

    /// The cap's warning (at most one), taken.
    pub fn take_warnings(&mut self) -> Vec<super::PlanWarning> {
        std::mem::take(&mut self.warnings)
    }

    /// S of the module notes: the braking distance from Vmax and a margin, mm.
    pub fn settle_mm(&self) -> f64 {
        self.settle_mm
    }

    /// How far behind the lowest junction that can still change a junction is final, mm.
    pub fn lag_mm(&self) -> f64 {
        4.0 * (self.settle_mm + self.reach_mm) + 1.0
    }

    fn k_of(&self, steps: u32) -> f64 {
        if steps >= self.k_steps_max {
            0.0
        } else {
            (1.0 - steps as f64 * self.planner.machine.k_step).max(0.0)
        }
    }

    fn nb(&self) -> usize {
        self.blocks.len()
    }

    /// The per-junction numbers that grow and shrink with the window.
    fn columns(&mut self) -> [&mut Vec<f64>; 8] {
        [
            &mut self.q,
            &mut self.eta,
            &mut self.static_cap,
            &mut self.v3_unit,
            &mut self.cap,
            &mut self.w,
            &mut self.v,
            &mut self.delta,
        ]
    }

    /// Whether local junction j is a stop (the window's open end counts as one).
    fn is_stop(&self, j: usize) -> bool {
        j == self.nb() || self.junctions[j].stop.is_some()
    }

    /// Static caps of local junction j (everything but k) and the k = 1 value of V3.
    fn set_static(&mut self, j: usize) {
        let m = &self.planner.machine;
        let (mut q, mut e, mut v3, mut sc) = (0.0, 0.0, 0.0, 0.0);
        if j == 0 && self.base > 0 {
            return;
        }
        if j > 0 && j < self.nb() {
            let (a, b) = (&self.blocks[j - 1], &self.blocks[j]);
            q = turning_angle(a.dir, b.dir);
            e = eta(q, m.eta_c) / self.eta0;
            v3 = m.max_feed_mm_s * e;
            if self.junctions[j].stop.is_none() {
                let half = (q / 2.0).sin();
                let curvature = if half > 0.0 {
                    (m.normal_accel() * a.length_mm.min(b.length_mm) / (2.0 * half)).sqrt()
                } else {
                    f64::INFINITY
                };
                // each axis's velocity step V·|u'ₐ − uₐ| within its limit
                let du = [
                    b.dir[0] - a.dir[0],
                    b.dir[1] - a.dir[1],
                    b.dir[2] - a.dir[2],
                ];
                let step = super::along(
                    du,
                    m.axis_limits.as_array().map(|l| l.max_velocity_step_mm_s),
                );
                sc = curvature
                    .min(a.feed_mm_s)
                    .min(b.feed_mm_s)
                    .min(m.max_feed_mm_s)
                    .min(step);
            }
        }
        self.q[j] = q;
        self.eta[j] = e;
        self.v3_unit[j] = v3;
        if let Some(extra) = &self.options.extra_caps {
            sc = sc.min(extra[self.base + j]);
        }
        self.static_cap[j] = sc;
        self.cap[j] = sc.min(self.k_of(self.steps[j]) * v3);
    }

    fn backward_at(&self, j: usize) -> f64 {
        if j == self.nb() {
            return 0.0;
        }
        let reach = (self.w[j + 1] * self.w[j + 1]
            + 2.0 * self.blocks[j].accel_mm_s2 * self.blocks[j].length_mm)
            .sqrt();
        self.cap[j].min(reach)
    }

    fn forward_at(&self, j: usize) -> f64 {
        if j == 0 {
            // The program start, or the last handed-out junction: fixed.
            return if self.base == 0 { 0.0 } else { self.v[0] };
        }
        if j < self.pin {
            return self.v[j];
        }
        let reach = (self.v[j - 1] * self.v[j - 1]
            + 2.0 * self.blocks[j - 1].accel_mm_s2 * self.blocks[j - 1].length_mm)
            .sqrt();
        self.w[j].min(reach)
    }

    /// Re-runs the backward pass from local `j` down while W changes (always down to
    /// `force_to`); returns the lowest junction whose W changed.
    fn backward_from(&mut self, j: usize, force_to: usize) -> Option<usize> {
        let mut lowest = None;
        let mut i = j;
        loop {
            self.pass_steps += 1;
            let new = self.backward_at(i);
            if new != self.w[i] {
                self.w[i] = new;
                lowest = Some(i);
            } else if i <= force_to {
                break;
            }
            if i == 0 {
                break;
            }
            i -= 1;
        }
        lowest
    }

    /// Re-runs the forward pass from `lo` until past `hi` and V stops changing; returns the
    /// range of junctions whose V changed.
    fn forward_from(&mut self, lo: usize, hi: usize) -> Option<(usize, usize)> {
        let mut changed: Option<(usize, usize)> = None;
        for i in lo..=self.nb() {
            self.pass_steps += 1;
            let new = self.forward_at(i);
            if new == self.v[i] {
                if i > hi {
                    break;
                }
                continue;
            }
            self.v[i] = new;
            changed = Some(changed.map_or((i, i), |(a, _)| (a, i)));
        }
        changed
    }

    /// Rebuilds the profile segments of blocks `lo .. hi` and the legs of junctions
    /// `lo ..= hi` from the current speeds.
    fn renew_segments(&mut self, lo: usize, hi: usize) {
        if self.planner.estimator.is_none() {
            return;
        }
        let hi = hi.min(self.nb());
        self.pass_steps += hi + 1 - lo.min(hi + 1);
        for b in lo..hi {
            let ph = self.blocks[b].phases(self.v[b], self.v[b + 1]);
            self.segs[b] = Segments::of(&ph);
        }
        for j in lo..=hi {
            self.legs[j] = Leg::new(&self.blocks, &self.junctions, &self.v, &self.segs, j);
        }
        self.tree.touch(lo, hi);
    }

    fn set_violator(&mut self, j: usize, on: bool) {
        if self.violator[j] != on {
            self.violator[j] = on;
            if on {
                self.violators += 1;
                self.violator_floor = self.violator_floor.min(j);
            } else {
                self.violators -= 1;
            }
        }
    }

    /// The lowest violator (local index).
    fn first_violator(&mut self) -> Option<usize> {
        if self.violators == 0 {
            return None;
        }
        while !self.violator[self.violator_floor] {
            self.violator_floor += 1;
        }
        Some(self.violator_floor)
    }

    /// Re-estimates δ̂ at local junctions `lo ..= hi` whose estimate can read a speed in
    /// `changed` (local junctions whose V changed): the others would read what they read
    /// last time and give the same δ̂.
    /// Junctions from `fresh` on are left alone: they are estimated once, when settled.
    fn estimate_seeing(&mut self, lo: usize, hi: usize, changed: Option<(usize, usize)>) {
        let Some((a, b)) = changed else { return };
        let end = (hi.min(self.nb()).min(b + 1) + 1).min(self.fresh);
        // junction j reads speeds j − 1 ..= j + reads[j]
        for j in lo..end {
            if j + self.reads[j] >= a {
                self.estimate_at(j);
            }
        }
    }

    fn estimate_at(&mut self, j: usize) {
        let tol = self.planner.machine.tolerance_mm2;
        let tree = self.dense.then_some(&mut self.tree);
        let walk = self.planner.delta_walk(&self.legs, tree, j);
        self.estimates += 1;
        let d = walk.delta;
        self.delta[j] = d;
        self.delta_axis[j] = walk.axis;
        self.reads[j] = walk.read - j;
        self.visits += walk.visits;
        self.max_visits = self.max_visits.max(walk.visits);
        let g = self.base + j;
        let regulated = self.options.regulated.as_ref().is_none_or(|r| r[g]);
        let free = j >= self.pin && !self.stuck[j];
        let on =
            d > tol && regulated && free && !self.is_stop(j) && self.steps[j] < self.k_steps_max;
        self.set_violator(j, on);
    }

    /// Whether speeds changed only past the pin while the last junctions handed out were
    /// handed out by force: their speeds cannot change, and their δ̂ is the estimate at
    /// hand-out (module notes), so the change is no overrun.
    fn behind_pin(&self, changed: Option<(usize, usize)>) -> bool {
        self.pin > 0 && self.pin >= self.frozen && changed.is_none_or(|(a, _)| a >= self.pin)
    }

    /// The first junction whose δ̂ window can see a speed at `lo`.
    fn reach_back(&self, lo: usize) -> usize {
        let mut first = lo.saturating_sub(1);
        let target = self.pos[first] - self.reach_mm;
        while first > 0 && self.pos[first] > target {
            first -= 1;
        }
        first.saturating_sub(1)
    }

    /// After W or V changed at `[lo, hi]` (V at `changed`): re-estimates every δ̂ that can
    /// see it.
    fn after_change(&mut self, lo: usize, hi: usize, changed: Option<(usize, usize)>) {
        let first = self.reach_back(lo);
        if self.frozen > 0 && first < self.frozen && !self.behind_pin(changed) {
            self.overrun = true;
        }
        self.estimate_seeing(first.max(self.frozen), hi + 1, changed);
    }

    /// Appends blocks with their starting junctions (`junctions.len() == blocks.len()`, or
    /// one more when `ended`: the end junction). The junction that starts the first new
    /// block replaces the window's open end. Until the program has ended, blocks are held
    /// back while they are fewer than the junctions at the window's end that taking them
    /// in would revisit (see the module notes).
    pub fn extend(&mut self, blocks: Vec<Block>, junctions: Vec<Junction>, ended: bool) {
        self.pending_blocks.extend(blocks);
        self.pending_junctions.extend(junctions);
        let held = self.nb() + self.pending_blocks.len();
        if !ended && self.pending_blocks.len() < self.tail() && held < self.cap_blocks {
            return;
        }
        let blocks = std::mem::take(&mut self.pending_blocks);
        let junctions = std::mem::take(&mut self.pending_junctions);
        self.take_in(blocks, junctions, ended);
    }

    /// Junctions at the window's end whose speeds or estimates taking in more blocks can
    /// change: those within S + Vf·t_last of the end.
    fn tail(&self) -> usize {
        let Some(&end) = self.pos.last() else {
            return 0;
        };
        let from = end - (self.settle_mm + self.reach_mm);
        self.pos.len() - self.pos.partition_point(|&p| p < from)
    }

    /// [`Regulator::extend`] with the blocks taken in now.
    fn take_in(&mut self, blocks: Vec<Block>, junctions: Vec<Junction>, ended: bool) {
        let old = self.nb();
        if self.junctions.len() > old {
            self.junctions.pop();
        }
        let added = blocks.len();
        self.blocks.extend(blocks);
        self.junctions.extend(junctions);
        if self.junctions.len() == self.blocks.len() {
            // Open end: a placeholder until the next call.
            self.junctions.push(Junction::free(
                self.blocks.last().map_or(0, |b| b.line),
                None,
            ));
        }
        debug_assert_eq!(self.junctions.len(), self.blocks.len() + 1);
        self.ended = ended;
        let n = self.nb();
        let mut p = *self.pos.last().unwrap_or(&0.0);
        if self.pos.is_empty() {
            self.pos.push(0.0);
        }
        for b in &self.blocks[old..] {
            p += b.length_mm;
            self.pos.push(p);
        }
        for vec in self.columns() {
            vec.resize(n + 1, 0.0);
        }
        self.steps.resize(n + 1, 0);
        self.delta_axis.resize(n + 1, [0.0; 3]);
        self.segs.resize(n + 1, Segments::default());
        self.legs.resize(n + 1, Leg::default());
        self.tree.resize(n + 1);
        self.reads.resize(n + 1, 0);
        self.violator.resize(n + 1, false);
        self.stuck.resize(n + 1, false);
        if added == 0 && old == n && !ended {
            return;
        }
        for j in old..=n {
            self.set_static(j);
        }
        // W from the new end down, as far as it changes; V from there up.
        let lo_w = self.backward_from(n, old).unwrap_or(old);
        let lo_v = match self.forward_from(lo_w, n) {
            Some((lo, _)) => lo.min(old),
            None => old,
        };
        // the new blocks and every block whose end speeds changed
        self.renew_segments(lo_v.saturating_sub(1), n);
        // The old end's flags changed too: every walk that read it, or a renewed leg, is
        // re-estimated (a walk that stopped short of `lo_v` reads what it read before).
        let first = self.reach_back(lo_v);
        if self.frozen > 0 && first < self.frozen && !self.behind_pin(Some((lo_v, n))) {
            self.overrun = true;
        }
        if self.planner.estimator.is_some() && n > 0 {
            self.estimate_seeing(first.max(self.frozen), n, Some((lo_v, n)));
        }
    }

    /// Local index of the last junction whose speed is exact (see the module notes).
    fn exact_speeds(&self) -> usize {
        let n = self.nb();
        if self.ended {
            return n;
        }
        let end = self.pos[n];
        self.pos
            .partition_point(|&p| end - p >= self.settle_mm)
            .saturating_sub(1)
    }

    /// Lowers junctions, lowest violator first, while the op is inside the exact prefix.
    /// Returns the lowest local junction that can still change (None: no junction left
    /// that may change). A window past its cap then hands out its older half by force
    /// ([`Regulator::force_out`]).
    pub fn settle(&mut self) -> Option<usize> {
        let open = self.settle_exact();
        if !self.ended && self.nb() >= self.cap_blocks {
            self.force_out();
        }
        open
    }

    fn settle_exact(&mut self) -> Option<usize> {
        let cs = self.exact_speeds();
        let ok_until = if self.ended {
            f64::INFINITY
        } else {
            self.pos[cs] - self.reach_mm.max(self.settle_mm)
        };
        // every junction an op may be made at reads exact speeds only: estimate those not
        // yet estimated (a violator past them is past `ok_until` too)
        let upto = self.first_uncertain(ok_until);
        self.estimate_upto(upto);
        loop {
            let Some(j) = self.first_violator() else {
                return (!self.ended).then(|| self.first_uncertain(ok_until));
            };
            if self.pos[j] > ok_until {
                return Some(self.first_uncertain(ok_until).min(j));
            }
            self.lower(j);
        }
    }

    /// Estimates the junctions `fresh .. upto` not estimated yet.
    fn estimate_upto(&mut self, upto: usize) {
        if self.planner.estimator.is_some() {
            for j in self.fresh..upto {
                self.estimate_at(j);
            }
        }
        self.fresh = self.fresh.max(upto);
    }

    /// One op: lowers the k of violator j by a step (or the jump), then the look-ahead and
    /// the estimates that can see it. Refused (and j no longer regulated) when the speeds
    /// pinned by a forced hand-out could not brake to the lowered W.
    fn lower(&mut self, j: usize) {
        let k_step = self.planner.machine.k_step;
        // k may jump to the largest grid value whose V3 falls below the speed.
        let mut s = self.steps[j] + 1;
        let v3 = self.v3_unit[j];
        if self.k_of(s) * v3 >= self.v[j] && v3 > 0.0 {
            let x = (1.0 - self.v[j] / v3) / k_step;
            s = s.max((x.floor() as u32).saturating_add(1));
            // rounding in x can land exactly on the speed: step on until V3 is below it
            while s < self.k_steps_max && self.k_of(s) * v3 >= self.v[j] {
                s += 1;
            }
        }
        let (steps, cap) = (self.steps[j], self.cap[j]);
        self.steps[j] = s.min(self.k_steps_max);
        self.cap[j] = self.static_cap[j].min(self.k_of(self.steps[j]) * v3);
        let lowest = self.backward_from(j, j);
        if lowest.is_some_and(|l| l <= self.pin) && !self.brakes_from_pin() {
            self.steps[j] = steps;
            self.cap[j] = cap;
            self.backward_from(j, j);
            self.stuck[j] = true;
            self.set_violator(j, false);
            return;
        }
        self.ops += 1;
        let mut lo = j;
        let mut hi = j;
        let mut changed = None;
        if let Some(l) = lowest {
            lo = l;
            changed = self.forward_from(l, j);
            if let Some((a, b)) = changed {
                lo = lo.min(a);
                hi = b;
                self.renew_segments(a.saturating_sub(1), b + 1);
            }
        }
        self.after_change(lo, hi, changed);
        if self.steps[j] >= self.k_steps_max {
            self.set_violator(j, false);
        }
    }

    /// Whether the last pinned speed can brake to W at the first free junction along the
    /// block between them (always, when nothing is pinned).
    fn brakes_from_pin(&self) -> bool {
        let p = self.pin;
        if p == 0 || p > self.nb() {
            return true;
        }
        let b = &self.blocks[p - 1];
        let reach = (self.w[p] * self.w[p] + 2.0 * b.accel_mm_s2 * b.length_mm).sqrt();
        reach >= self.v[p - 1]
    }

    /// The window's cap (module notes): hands out the older half of a window that holds
    /// `cap_blocks` blocks or more, as a finite planner buffer does. Its speeds were
    /// planned with the window's end a stop, so the machine can stop within the blocks
    /// held; the violators among them are lowered first, then their speeds are pinned, so
    /// that no later block or op changes what was handed out.
    fn force_out(&mut self) {
        let n = self.nb();
        let f = n - self.cap_blocks / 2;
        if f <= self.frozen.max(self.forced) {
            return;
        }
        self.estimate_upto(f);
        while let Some(j) = self.first_violator() {
            if j >= f {
                break;
            }
            self.lower(j);
        }
        if !self.warned {
            self.warn_slowed(f);
        }
        self.pin = f;
        self.forced = f;
    }

    /// The cap's warning, at the last junction handed out by force (`f − 1`) when its
    /// speed is the backward pass's W below its caps with no stop between it and the
    /// window's end: the held end is what holds it back.
    fn warn_slowed(&mut self, f: usize) {
        let j = f - 1;
        let (v, cap) = (self.v[j], self.cap[j]);
        let held_back = v >= self.w[j] && v < cap * (1.0 - 1e-9);
        if !held_back || (f..self.nb()).any(|i| self.junctions[i].stop.is_some()) {
            return;
        }
        self.warned = true;
        self.warnings.push(super::PlanWarning {
            line: self.junctions[j].line,
            message: format!(
                "{} blocks lie within one braking distance here, as many as the look-ahead \
                 window holds: like a finite planner buffer it plans the speeds it hands out \
                 so that the machine can stop within the blocks it holds, {v:.3} mm/s at this \
                 corner where its caps allow {cap:.3} mm/s; the program is slowed wherever \
                 its pieces are this dense (fewer, longer pieces avoid it)",
                self.nb()
            ),
        });
    }

    fn first_uncertain(&self, ok_until: f64) -> usize {
        self.pos.partition_point(|&p| p <= ok_until)
    }

    /// How many junctions (global, from 0) are final, given the lowest local junction that
    /// can still change (`settle`'s answer).
    pub fn final_count(&self, lowest_open: Option<usize>) -> usize {
        let local = match lowest_open {
            None => self.nb() + 1,
            Some(l) => {
                let l = l.min(self.nb());
                let target = self.pos[l] - self.lag_mm();
                self.pos
                    .partition_point(|&p| p <= target)
                    .min(l.saturating_sub(LAG_JUNCTIONS))
            }
        };
        self.base + local.max(self.frozen).max(self.forced)
    }

    /// Marks the first `count` junctions (global) handed out, and drops what no later op
    /// can need.
    pub fn freeze(&mut self, count: usize) {
        self.frozen = self.frozen.max(count - self.base);
        if self.pin < self.frozen {
            self.pin = 0;
        }
        let drop = self.frozen.saturating_sub(1);
        if drop > 4096.min(self.cap_blocks / 4) && (drop * 2 > self.nb() || self.forced > 0) {
            self.drain(drop);
        }
    }

    fn drain(&mut self, k: usize) {
        self.blocks.drain(..k);
        self.junctions.drain(..k);
        let shift = self.pos[k];
        self.pos.drain(..k);
        for p in &mut self.pos {
            *p -= shift;
        }
        for vec in self.columns() {
            vec.drain(..k);
        }
        self.steps.drain(..k);
        self.delta_axis.drain(..k);
        self.segs.drain(..k);
        self.legs.drain(..k);
        self.tree.drain(k);
        self.reads.drain(..k);
        let dropped = self.violator.drain(..k).filter(|&v| v).count();
        self.violators -= dropped;
        self.violator_floor = self.violator_floor.saturating_sub(k);
        self.base += k;
        self.frozen -= k;
        self.fresh -= k;
        self.stuck.drain(..k);
        self.pin = self.pin.saturating_sub(k);
        self.forced = self.forced.saturating_sub(k);
    }

    /// Global junction g's figures as the report lists them (it must still be in the
    /// window, and so must block g when g is not the window's end).
    pub fn figures(&self, g: usize) -> Figures {
        let j = g - self.base;
        let v1 = if j < self.nb() {
            let b = &self.blocks[j];
            (self.w[j + 1] * self.w[j + 1] + 2.0 * b.accel_mm_s2 * b.length_mm).sqrt()
        } else {
            0.0
        };
        let k = self.k_of(self.steps[j]);
        Figures {
            q_rad: self.q[j],
            eta: self.eta[j],
            k,
            v1,
            v3: k * self.v3_unit[j],
            cap: self.cap[j],
            speed: self.v[j],
            delta_mm2: self.delta[j],
            delta_axis_mm: self.delta_axis[j],
        }
    }

    /// Global block g (it must still be in the window).
    pub fn block(&self, g: usize) -> &Block {
        &self.blocks[g - self.base]
    }

    /// Global junction g (it must still be in the window).
    pub fn junction(&self, g: usize) -> &Junction {
        &self.junctions[g - self.base]
    }

    /// The G-code line of the window's first block (0 when it holds none).
    pub fn first_line(&self) -> usize {
        self.blocks.first().map_or(0, |b| b.line)
    }

    /// Extra caps and the regulated junctions, by global index (the in-memory mm mode).
    pub fn set_options(&mut self, options: super::PlanOptions) {
        self.options = options;
    }

    /// Junctions and runs visited by the δ̂ walks: in all, and at most by one walk.
    pub fn visits(&self) -> (usize, usize) {
        (self.visits, self.max_visits)
    }

    /// The regulator's work so far, counted: δ̂ estimates made, junctions visited by the
    /// look-ahead passes and the renewals of what the estimates read, and junctions and runs
    /// visited by the δ̂ walks.
    pub fn work(&self) -> Work {
        Work {
            estimates: self.estimates,
            pass_steps: self.pass_steps,
            visits: self.visits,
        }
    }

    /// Single-junction lowerings made so far.
    pub fn ops(&self) -> usize {
        self.ops
    }

    /// Whether a lowering reached back past the window's start (the streamed plan would
    /// differ from the whole-program one).
    pub fn overrun(&self) -> bool {
        self.overrun
    }

    /// Blocks held by the window (with those held back).
    pub fn window_blocks(&self) -> usize {
        self.nb() + self.pending_blocks.len()
    }

    /// Global junction g's speed (it must still be in the window).
    pub fn speed(&self, g: usize) -> f64 {
        self.v[g - self.base]
    }

    /// Global junction g's δ̂ (it must still be in the window).
    pub fn delta_at(&self, g: usize) -> f64 {
        self.delta[g - self.base]
    }

    pub fn into_parts(self) -> Parts {
        let k = self.steps.iter().map(|&s| self.k_of(s)).collect();
        Parts {
            blocks: self.blocks,
            junctions: self.junctions,
            q: self.q,
            eta: self.eta,
            k,
            v3_unit: self.v3_unit,
            cap: self.cap,
            w: self.w,
            v: self.v,
            delta: self.delta,
            delta_axis: self.delta_axis,
            ops: self.ops,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::machine::Machine;
    use crate::parse::{parse, ParseOptions};
    use crate::plan::build_path;
    use crate::shape::AxisShaping;

    /// Corners of 10–100° on 3–40 mm segments between runs of short chords, with a dwell
    /// and a plunge now and then: δ̂ binds at a low tolerance, so the regulation lowers
    /// many junctions and re-estimates their neighbours many times.
    fn program() -> String {
        let mut s = String::from("G21 G90 G94\nG1 F6000\n");
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
        let mut seed = 12345u64;
        let mut uniform = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for i in 0..1500 {
            let chords = (i / 40) % 3 == 2;
            let (len, turn) = if chords {
                (0.2 + 0.6 * uniform(), 16.0 * uniform() - 8.0)
            } else {
                (3.0 + 37.0 * uniform(), 10.0 + 90.0 * uniform())
            };
            h += if uniform() < 0.5 { -turn } else { turn }.to_radians();
            x += len * h.cos();
            y += len * h.sin();
            s.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
            if i % 400 == 399 {
                s.push_str("G4 P0.2\nG1 Z1\nG1 Z0\n");
            }
        }
        s.push_str("M2\n");
        s
    }

    /// Every δ̂ the regulator keeps (cached profile segments, re-estimated only where a
    /// speed it reads changed) equals, bit for bit, the reference walk over the event list
    /// (the estimator before the cache) on the final speeds, per axis too; fed whole and
    /// in chunks of 97 blocks, the regulator makes the same lowerings.
    #[test]
    fn kept_estimates_equal_the_reference_walk() {
        let mut m = Machine::paper();
        m.tolerance_mm2 = 0.05;
        let shaping = AxisShaping::for_machine(&m);
        let planner = Planner::new(&m, &shaping);
        let text = program();
        let prog = parse(text.as_bytes(), "t.nc", &ParseOptions::default()).unwrap();
        let path = build_path(&prog.commands, [0.0; 3], &m, shaping.safety_pause_s());
        let mut whole = Regulator::new(&planner);
        whole.extend(path.blocks.clone(), path.junctions.clone(), true);
        whole.settle();
        assert!(whole.ops > 200, "only {} lowerings", whole.ops);
        let mut buf = Vec::new();
        for j in 0..=whole.nb() {
            let (d, da) = planner.delta(&whole.blocks, &whole.junctions, &whole.v, j, &mut buf);
            assert_eq!(whole.delta[j].to_bits(), d.to_bits(), "δ̂ at {j}");
            let bits = |x: [f64; 3]| x.map(f64::to_bits);
            assert_eq!(bits(whole.delta_axis[j]), bits(da), "δ̂ₐ at {j}");
        }
        let (reg, speeds) = streamed(&planner, &path, 97);
        same_as_whole(&reg, &speeds, &whole);
    }

    /// The streaming use: the path's blocks fed `chunk` at a time, each junction's speed
    /// and δ̂ taken when it is handed out, handed-out junctions dropped.
    fn streamed<'p>(
        planner: &'p Planner,
        path: &crate::plan::Path,
        chunk: usize,
    ) -> (Regulator<'p>, Vec<(f64, f64)>) {
        let (reg, speeds, _) = capped(planner, path, chunk, WINDOW_CAP_BLOCKS);
        (reg, speeds)
    }

    /// [`streamed`] with the window's cap at `cap` blocks; also the most blocks held.
    fn capped<'p>(
        planner: &'p Planner,
        path: &crate::plan::Path,
        chunk: usize,
        cap: usize,
    ) -> (Regulator<'p>, Vec<(f64, f64)>, usize) {
        let mut reg = Regulator::new(planner);
        reg.set_window_cap(cap);
        let mut held = 0;
        let n = path.blocks.len();
        let mut speeds = Vec::new();
        let mut at = 0;
        while at < n {
            let end = (at + chunk).min(n);
            let done = end == n;
            let junctions = path.junctions[at..if done { end + 1 } else { end }].to_vec();
            reg.extend(path.blocks[at..end].to_vec(), junctions, done);
            held = held.max(reg.window_blocks());
            at = end;
            let open = reg.settle();
            assert!(!reg.overrun);
            let count = reg.final_count(open);
            while speeds.len() < count {
                let g = speeds.len();
                speeds.push((reg.speed(g), reg.delta_at(g)));
            }
            if !done {
                reg.freeze(count);
            }
        }
        assert_eq!(speeds.len(), n + 1);
        (reg, speeds, held)
    }

    /// The streamed speeds and δ̂ are the whole program's, bit for bit, after as many
    /// lowerings.
    fn same_as_whole(reg: &Regulator, speeds: &[(f64, f64)], whole: &Regulator) {
        assert_eq!(reg.ops, whole.ops);
        assert_eq!(speeds.len(), whole.nb() + 1);
        for (g, &(v, d)) in speeds.iter().enumerate() {
            assert_eq!(v.to_bits(), whole.v[g].to_bits(), "speed at {g}");
            assert_eq!(d.to_bits(), whole.delta[g].to_bits(), "δ̂ at {g}");
        }
    }

    /// Runs of tiny segments (collinear, or chords turning a little), then corners on
    /// longer segments, with plunges (safety pauses) and a dwell: windows of hundreds of
    /// junctions, where the walks take runs from the tree.
    fn dense_program(seed: u64, n: usize) -> String {
        let mut s = String::from("G21 G90 G94\nG1 F3000\n");
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.3f64);
        let mut seed = seed;
        let mut uniform = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for i in 0..n {
            let (len, turn) = match (i / 300) % 4 {
                0 => (1e-4 + 1e-3 * uniform(), 0.0),
                1 => (2e-3 + 3e-3 * uniform(), 0.02 * uniform()),
                2 => (0.5 + 2.0 * uniform(), 0.3 + uniform()),
                _ => (1e-3 + 1e-2 * uniform(), 0.2 * uniform() - 0.1),
            };
            h += turn;
            x += len * h.cos();
            y += len * h.sin();
            s.push_str(&format!("G1 X{x:.7} Y{y:.7}\n"));
            if i % 700 == 699 {
                s.push_str("G1 Z0.5\nG1 Z0\n");
            }
            if i == n / 2 {
                s.push_str("G4 P0.1\n");
            }
        }
        s.push_str("M2\n");
        s
    }

    fn settled<'p>(planner: &'p Planner, text: &str, dense: bool) -> Regulator<'p> {
        let m = &planner.machine;
        let prog = parse(text.as_bytes(), "t.nc", &ParseOptions::default()).unwrap();
        let pause = planner.shaping.safety_pause_s();
        let path = build_path(&prog.commands, [0.0; 3], m, pause);
        let mut reg = Regulator::new(planner);
        reg.dense = dense;
        reg.extend(path.blocks, path.junctions, true);
        reg.settle();
        reg
    }

    /// On dense windows the walks that take runs from the tree give every junction the
    /// speed and the δ̂ₐ of the event-by-event walk (the algorithm before the tree, still
    /// fast at this size), per-axis and common shapers, within 1e-9 mm (what is measured
    /// is ~1e-14 mm: the split closed forms against the table's Hermite interpolation),
    /// and δ̂ equals the reference walk over the event list on the final speeds.
    #[test]
    fn dense_walks_agree_with_the_event_walk() {
        for (seed, common) in [(1, false), (2, true), (3, false)] {
            let mut m = Machine::paper();
            m.tolerance_mm2 = 0.02;
            if common {
                m.shaper_mode = crate::machine::ShaperMode::Common;
            }
            let shaping = AxisShaping::for_machine(&m);
            let planner = Planner::new(&m, &shaping);
            let text = dense_program(seed, 2400);
            let old = settled(&planner, &text, false);
            let new = settled(&planner, &text, true);
            assert!(old.max_visits > 200, "not dense: {}", old.max_visits);
            assert!(new.max_visits < old.max_visits, "{}", new.max_visits);
            assert!(old.ops > 20, "only {} lowerings", old.ops);
            assert_eq!(old.nb(), new.nb());
            let mut buf = Vec::new();
            for j in 0..=new.nb() {
                let tol = 1e-9;
                assert!((old.v[j] - new.v[j]).abs() <= tol, "speed at {j}");
                for a in 0..3 {
                    let (o, n) = (old.delta_axis[j][a], new.delta_axis[j][a]);
                    assert!((o - n).abs() <= tol, "δ̂ₐ at {j}: {o} vs {n}");
                }
                let (d, _) = planner.delta(&new.blocks, &new.junctions, &new.v, j, &mut buf);
                assert!((d - new.delta[j]).abs() <= 1e-9 * d.max(1e-3), "δ̂ at {j}");
            }
        }
    }

    /// The work of a δ̂ estimate does not grow with the junctions in its window: 2 000 and
    /// 20 000 collinear 1 nm segments (the whole program inside one window) cost at most a
    /// few hundred junctions and runs visited per estimate, where the event-by-event walk
    /// visits every junction of the window.
    #[test]
    fn estimate_work_is_bounded() {
        let m = Machine::paper();
        let shaping = AxisShaping::for_machine(&m);
        let planner = Planner::new(&m, &shaping);
        let program = |n: usize| {
            let mut s = String::from("G21 G90 G94\nG1 F3000\n");
            for i in 1..=n {
                s.push_str(&format!("G1 X{:.6}\n", i as f64 * 1e-6));
            }
            s + "M2\n"
        };
        let small = settled(&planner, &program(2000), true);
        let large = settled(&planner, &program(20000), true);
        let per = |r: &Regulator| r.visits as f64 / (r.nb() + 1) as f64;
        assert!(large.max_visits <= 300, "{}", large.max_visits);
        assert!(per(&large) <= 300.0, "{}", per(&large));
        assert!(small.max_visits <= 300, "{}", small.max_visits);
        // the event-by-event walk on the small one: every junction of the window
        let old = settled(&planner, &program(2000), false);
        assert!(old.max_visits >= 2000, "{}", old.max_visits);
    }

    /// A 2 mm circle cut into chords of sagitta 1e-9 mm (70 250 blocks, ~8 000 junctions in
    /// one estimate window) and of 1e-7 mm (7 026): every 97th kept δ̂ₐ equals the brute-force
    /// sum over the window's event list (the reference walk) to 1e-9 relative, and the
    /// junctions and runs one estimate visits stay below 150 at either density, where the
    /// event list holds over ten times as many events.
    #[test]
    fn fine_circle_estimates_equal_the_brute_force_sum() {
        let m = Machine::paper();
        let shaping = AxisShaping::for_machine(&m);
        let planner = Planner::new(&m, &shaping);
        let text = "G21 G90 G94\nG0 X0 Y0\nG1 F3000 X1\nG2 X1 Y0 I-1 J0\nM2\n";
        for sagitta in [1e-7, 1e-9] {
            let opts = ParseOptions {
                arc_tolerance_mm: sagitta,
                ..ParseOptions::default()
            };
            let prog = parse(text.as_bytes(), "t.nc", &opts).unwrap();
            let path = build_path(&prog.commands, [0.0; 3], &m, shaping.safety_pause_s());
            let mut reg = Regulator::new(&planner);
            reg.extend(path.blocks, path.junctions, true);
            reg.settle();
            // the lead-in line and the chords of a sagitta at most this one
            let chords = (2.0 * std::f64::consts::PI / (2.0 * (1.0 - sagitta).acos())).ceil();
            assert_eq!(reg.nb(), 1 + chords as usize);
            assert!(reg.max_visits < 150, "{sagitta}: {}", reg.max_visits);
            let mut buf = Vec::new();
            let mut longest = 0;
            for j in (0..=reg.nb()).step_by(97) {
                let (_, want) = planner.delta(&reg.blocks, &reg.junctions, &reg.v, j, &mut buf);
                longest = longest.max(buf.len());
                for a in 0..3 {
                    let (got, want) = (reg.delta_axis[j][a], want[a]);
                    let scale = want.abs().max(1e-6);
                    assert!(
                        (got - want).abs() <= 1e-9 * scale,
                        "δ̂ₐ at {j}: {got} vs {want}"
                    );
                }
            }
            assert!(longest > 10 * reg.max_visits, "{longest} events");
        }
    }

    /// The programs of one class at n pieces: collinear 1 nm segments, 1 µm segments
    /// turning 1e-7 rad each, zig-zags of 1 µm, and 1 µm semicircles (all of them inside
    /// one estimate window and one braking distance at 10 000 pieces).
    fn class_program(class: usize, n: usize) -> String {
        let mut s = String::from("G21 G90 G94\nG1 F3000\n");
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
        for i in 1..=n {
            match class {
                0 => s.push_str(&format!("G1 X{:.6}\n", i as f64 * 1e-6)),
                1 => {
                    h += 1e-7;
                    x += 1e-3 * h.cos();
                    y += 1e-3 * h.sin();
                    s.push_str(&format!("G1 X{x:.12} Y{y:.15}\n"));
                }
                2 => s.push_str(&format!(
                    "G1 X{:.6} Y{:.6}\n",
                    i as f64 * 1e-3,
                    (i % 2) as f64 * 1e-3
                )),
                _ => s.push_str(&format!("G2 X{:.6} Y0 I0.001 J0\n", i as f64 * 2e-3)),
            }
        }
        s + "M2\n"
    }

    /// The class behind issue 14's 20 000 collinear 1 nm segments (many pieces inside one
    /// shaper window and one braking distance), streamed in the pipeline's chunks of 2048
    /// commands: the regulator's counted work per junction is bounded alike at 2 500 and
    /// 20 000 pieces — δ̂ estimates (×8 pieces, ≤ ×8.8 estimates; with no lowering exactly
    /// one per junction), junctions visited by the look-ahead passes and the leg renewals
    /// (≤ 12 per junction), junctions and runs visited per walk (≤ 150) — and the plan is
    /// the whole program's, bit for bit.
    #[test]
    fn work_grows_linearly_with_the_pieces_of_one_window() {
        let m = Machine::paper();
        let shaping = AxisShaping::for_machine(&m);
        let planner = Planner::new(&m, &shaping);
        let pause = shaping.safety_pause_s();
        for class in 0..4 {
            let mut work = Vec::new();
            for n in [2500, 20000] {
                let prog = parse(
                    class_program(class, n).as_bytes(),
                    "t.nc",
                    &ParseOptions::default(),
                )
                .unwrap();
                let path = build_path(&prog.commands, [0.0; 3], &m, pause);
                let (reg, speeds) = streamed(&planner, &path, 2048);
                let mut whole = Regulator::new(&planner);
                whole.extend(path.blocks.clone(), path.junctions.clone(), true);
                whole.settle();
                same_as_whole(&reg, &speeds, &whole);
                let junctions = path.blocks.len() + 1;
                let w = reg.work();
                if reg.ops == 0 {
                    assert_eq!(w.estimates, junctions, "class {class}, {n}");
                }
                work.push((junctions, w));
            }
            let (small, large) = (work[0], work[1]);
            let pieces = large.0 as f64 / small.0 as f64;
            assert!(pieces >= 7.9, "class {class}: {pieces}");
            let estimates = large.1.estimates as f64 / small.1.estimates as f64;
            assert!(estimates <= 1.1 * pieces, "class {class}: {work:?}");
            for &(junctions, w) in &work {
                // a take-in revisits at most as many junctions as it brings
                assert!(w.pass_steps <= 12 * junctions, "class {class}: {work:?}");
                assert!(w.visits <= 150 * w.estimates, "class {class}: {work:?}");
            }
        }
    }

    /// Dense windows fed in chunks of 97 blocks (held back and taken in together, estimated
    /// once their speeds are exact) give the whole program's plan, bit for bit.
    #[test]
    fn dense_windows_streamed_equal_the_whole_program() {
        for (seed, tolerance) in [(4, 0.02), (5, 0.5)] {
            let mut m = Machine::paper();
            m.tolerance_mm2 = tolerance;
            let shaping = AxisShaping::for_machine(&m);
            let planner = Planner::new(&m, &shaping);
            let text = dense_program(seed, 2400);
            let prog = parse(text.as_bytes(), "t.nc", &ParseOptions::default()).unwrap();
            let path = build_path(&prog.commands, [0.0; 3], &m, shaping.safety_pause_s());
            let whole = settled(&planner, &text, true);
            let (reg, speeds) = streamed(&planner, &path, 97);
            same_as_whole(&reg, &speeds, &whole);
        }
    }

    /// Every block of the streamed plan is feasible between its end speeds (the change of
    /// V² within 2·A·L: the acceleration is never exceeded) and no speed is above its
    /// junction's caps (the cap at the last junction is 0: it ends at rest).
    fn assert_feasible(path: &crate::plan::Path, speeds: &[(f64, f64)], reg: &Regulator) {
        for (b, block) in path.blocks.iter().enumerate() {
            let (vi, vo) = (speeds[b].0, speeds[b + 1].0);
            let room = 2.0 * block.accel_mm_s2 * block.length_mm;
            assert!(
                (vo * vo - vi * vi).abs() <= room * (1.0 + 1e-9) + 1e-12,
                "block {b}: {vi} → {vo} over {} mm",
                block.length_mm
            );
            assert!(vi <= block.feed_mm_s * (1.0 + 1e-12), "junction {b}: {vi}");
        }
        assert_eq!(speeds.last().unwrap().0, 0.0);
        assert_eq!(reg.v[reg.nb()], 0.0);
    }

    /// The window's cap holds what the window keeps (at most the cap and one chunk of
    /// blocks, where uncapped it holds the whole program) on 30 000 collinear 1 nm segments
    /// (class 0) and on dense windows with corners and 13 000 lowerings: the streamed plan
    /// stays feasible (acceleration within A on every block, speeds within their caps), the
    /// δ̂ of the reference walk over the final speeds stays within the tolerance wherever
    /// the whole program's plan holds it (and below that plan's δ̂ elsewhere), and the
    /// cap's warning names a corner at most once (once on the collinear segments).
    #[test]
    fn window_cap_bounds_the_blocks_held_and_keeps_the_limits() {
        let paper = Machine::paper().tolerance_mm2;
        let chunk = 500;
        for (text, tolerance, cap) in [
            (class_program(0, 30000), paper, 2048),
            (dense_program(6, 9000), 0.02, 1024),
        ] {
            let mut m = Machine::paper();
            m.tolerance_mm2 = tolerance;
            let shaping = AxisShaping::for_machine(&m);
            let planner = Planner::new(&m, &shaping);
            let pause = shaping.safety_pause_s();
            let prog = parse(text.as_bytes(), "t.nc", &ParseOptions::default()).unwrap();
            let path = build_path(&prog.commands, [0.0; 3], &m, pause);
            let (mut reg, speeds, held) = capped(&planner, &path, chunk, cap);
            assert!(held <= cap + chunk, "held {held}");
            let (_, _, uncapped) = capped(&planner, &path, chunk, 1 << 30);
            assert!(uncapped > 2 * held, "the program is not dense: {uncapped}");
            assert_feasible(&path, &speeds, &reg);
            let warnings = reg.take_warnings();
            assert!(warnings.len() <= 1, "{warnings:?}");
            let named = warnings
                .iter()
                .all(|w| w.message.contains("as many as the look-ahead"));
            assert!(named, "{warnings:?}");
            if tolerance == paper {
                assert_eq!(warnings.len(), 1);
            }
            // where the whole program's plan holds the tolerance, the capped one does
            let whole = settled(&planner, &text, true);
            let v: Vec<f64> = speeds.iter().map(|s| s.0).collect();
            let mut buf = Vec::new();
            for j in (1..path.blocks.len()).step_by(37) {
                let (d, _) = planner.delta(&path.blocks, &path.junctions, &v, j, &mut buf);
                let bound = m.tolerance_mm2.max(whole.delta[j]);
                assert!(d <= bound * (1.0 + 1e-9), "δ̂ at {j}: {d} (whole: {bound})");
            }
        }
    }

    /// Past the cap the counted work is linear in the pieces of every class of dense
    /// program (×4 pieces: at most ×4.2 δ̂ estimates, look-ahead steps and walk visits),
    /// where uncapped the visits of a walk grow with the junctions inside its window.
    #[test]
    fn capped_work_grows_linearly_with_the_pieces() {
        let m = Machine::paper();
        let shaping = AxisShaping::for_machine(&m);
        let planner = Planner::new(&m, &shaping);
        let pause = shaping.safety_pause_s();
        for class in 0..4 {
            let mut work = Vec::new();
            for n in [20000, 80000] {
                let text = class_program(class, n);
                let prog = parse(text.as_bytes(), "t.nc", &ParseOptions::default()).unwrap();
                let path = build_path(&prog.commands, [0.0; 3], &m, pause);
                let (reg, speeds, held) = capped(&planner, &path, 2048, 4096);
                assert!(held <= 4096 + 2048, "class {class}: held {held}");
                assert_feasible(&path, &speeds, &reg);
                work.push((path.blocks.len() + 1, reg.work()));
            }
            let (small, large) = (work[0], work[1]);
            let pieces = large.0 as f64 / small.0 as f64;
            let ratio = |f: fn(&Work) -> usize| f(&large.1) as f64 / f(&small.1) as f64;
            for (what, r) in [
                ("estimates", ratio(|w| w.estimates)),
                ("pass steps", ratio(|w| w.pass_steps)),
                ("visits", ratio(|w| w.visits)),
            ] {
                assert!(r <= 1.05 * pieces, "class {class}, {what}: ×{r}, {work:?}");
            }
        }
    }
}
