//! Assembly on the global grid: the blocks whose speeds are final go in, one run at a
//! time, and come out as rows laid end to end with the rests between runs, plus an event
//! per run and per stop. This is the one renderer: the streaming pipeline feeds it from
//! the look-ahead window as blocks become final, and a plan held in memory feeds it
//! every block at once (`trajectory::render`).
//!
//! Global sample n is at t = n·T; t = 0 is the start of the programmed motion, so the
//! first run's lead-in has negative indices. Between two runs the command holds the rest
//! point for the dwell (G4: its full time once the motion before has settled; M0/M1: no
//! time, but the command is exactly at rest there).

use super::carry::{self, Track};
use super::render::RunRender;
use crate::compensate::Butterworth;
use crate::plan::{Block, StopReason};
use crate::profile::Phases;
use crate::shape::AxisShaping;
use crate::sink::Sink as RowSink;
pub use crate::sink::{Event, RunInfo, StopInfo};
use std::io;

/// Rows are handed to the sink in batches of about this many.
pub const BATCH_ROWS: usize = 1 << 16;

/// A stop at a block's end junction, as the planner knows it (not yet on the grid).
#[derive(Debug, Clone, Copy)]
pub struct Stop {
    /// Global junction index.
    pub junction: usize,
    pub line: usize,
    pub reason: StopReason,
    pub pause_s: f64,
    pub dwell_s: f64,
}

/// A block whose junction speeds are final: the renderer's input.
#[derive(Debug, Clone)]
pub struct Final {
    pub block: Block,
    pub phases: Phases,
    /// The block starts a run (the first block, or one after a run break).
    pub new_run: bool,
    /// Pause at the start junction inside a run, s (0 when the block starts a run).
    pub pause_s: f64,
    /// Dwell at the start junction, s.
    pub dwell_s: f64,
    /// The stop at the block's end junction, if there is one.
    pub stop: Option<Stop>,
}

/// What the renderer laid down.
#[derive(Debug, Clone, Copy)]
pub struct Rendered {
    /// Rows handed to the sink.
    pub samples: u64,
    /// Global index of the first row.
    pub first_index: i64,
    /// Programmed motion, t = 0 to the end of the last block, s.
    pub programmed_s: f64,
}

/// Samples held at a rest of `seconds`: none for no time, else at least one.
pub fn hold_samples(seconds: f64, period_s: f64) -> i64 {
    if seconds <= 0.0 {
        0
    } else {
        (seconds / period_s - 1e-9).ceil().max(1.0) as i64
    }
}

/// Samples the chunked backward pass of the compensation runs past a chunk, for a path
/// speed of at most `v_max_mm_s`: |d| ≤ V·max(τ, settle) (each impulse lies at most that
/// far from the mean delay), and the restart moves no kept sample by more than 1e-12 mm.
pub fn overlap(filter: Option<&Butterworth>, shaping: &AxisShaping, v_max_mm_s: f64) -> usize {
    filter.map_or(0, |f| {
        f.overlap(v_max_mm_s * shaping.settle_s().max(shaping.tau_s), 1e-12)
    })
}

/// Lays runs end to end on the global grid and hands rows on in batches.
struct Assembler<'s, S: RowSink> {
    sink: &'s mut S,
    out: Vec<[f64; 3]>,
    /// Global index of `out[0]`.
    out_first: i64,
    started: bool,
    lead_hold: i64,
    /// Rows of the current run still to skip (the shared rest row between runs).
    skip: usize,
    samples: u64,
    period_s: f64,
    last_row: [f64; 3],
    /// The carried axes the sink writes (bit i for `CARRIED[i]`), their values for the
    /// rows in `out`, and the last row's.
    carried: u8,
    carry_out: Vec<f64>,
    carry_last: [f64; 7],
}

impl<S: RowSink> Assembler<'_, S> {
    fn flush(&mut self, force: bool) -> io::Result<()> {
        if self.out.len() >= BATCH_ROWS || (force && !self.out.is_empty()) {
            if self.carried != 0 {
                self.sink.carried(self.out_first, &self.carry_out)?;
                self.carry_out.clear();
            }
            self.sink.rows(self.out_first, &self.out)?;
            self.out_first += self.out.len() as i64;
            self.samples += self.out.len() as u64;
            self.out.clear();
        }
        Ok(())
    }

    /// Takes the rows a run has ready, a bounded batch at a time; returns how many of the
    /// run's own rows were taken (the shared rest row included). `announce` (the run's
    /// base, see [`Open::base`]) when none has been taken yet: a [`Event::RunStart`] goes
    /// before the first.
    fn take(
        &mut self,
        run: &mut RunRender,
        track: &mut Track,
        announce: Option<Option<i64>>,
        buf: &mut Vec<[f64; 3]>,
    ) -> io::Result<usize> {
        let mut taken = 0;
        loop {
            if self.started
                && self.skip == 0
                && self.carried == 0
                && (taken > 0 || announce.is_none())
            {
                // Nothing to put before the rows or beside them: the run appends them
                // straight to the batch (no copy through `buf`).
                let start = self.out.len();
                let more = run.drain(&mut self.out);
                if let Some(&last) = self.out[start..].last() {
                    taken += self.out.len() - start;
                    self.last_row = last;
                    self.flush(false)?;
                }
                if !more {
                    return Ok(taken);
                }
                continue;
            }
            buf.clear();
            let more = run.drain(buf);
            if !buf.is_empty() {
                if let (0, Some(base)) = (taken, announce) {
                    // The run's first rows: its start goes before them.
                    let first = run.first.expect("first rows set it");
                    let offset = base.map_or(0, |b| b - first);
                    self.sink.event(&Event::RunStart {
                        offset,
                        first: offset + first,
                    })?;
                }
                taken += buf.len();
                if !self.started {
                    self.started = true;
                    let first = run.first.expect("first rows set it");
                    self.out_first = first - self.lead_hold;
                    self.hold(run.start_mm, track.start, self.lead_hold as usize)?;
                }
                let skip = self.skip.min(buf.len());
                if self.carried != 0 {
                    let mut n = *track
                        .next
                        .get_or_insert(run.first.expect("first rows set it"));
                    for k in 0..buf.len() {
                        let v = track.at(n);
                        if k >= skip {
                            carry::put(&mut self.carry_out, self.carried, &v);
                        }
                        self.carry_last = v;
                        n += 1;
                    }
                    track.next = Some(n);
                }
                self.skip -= skip;
                self.out.extend_from_slice(&buf[skip..]);
                self.last_row = *buf.last().unwrap();
                self.flush(false)?;
            }
            if !more {
                return Ok(taken);
            }
        }
    }

    /// Starts a later run: `dwell_s` held at its start. Returns the global index its
    /// first row takes (h samples after the previous run's last row, or that same row).
    fn next_run(&mut self, start_mm: [f64; 3], carry: [f64; 7], dwell_s: f64) -> io::Result<i64> {
        let h = hold_samples(dwell_s, self.period_s);
        let base = self.out_first + self.out.len() as i64 - 1 + h;
        if h == 0 {
            self.skip = 1;
        } else {
            self.hold(start_mm, carry, h as usize - 1)?;
        }
        Ok(base)
    }

    /// `count` rows of `row` (a dwell), handed on in batches like any rows, so that a
    /// long dwell takes no more memory than a short one.
    fn hold(&mut self, row: [f64; 3], carry: [f64; 7], mut count: usize) -> io::Result<()> {
        while count > 0 {
            let k = count.min(BATCH_ROWS.saturating_sub(self.out.len()).max(1));
            self.out.extend(std::iter::repeat_n(row, k));
            if self.carried != 0 {
                for _ in 0..k {
                    carry::put(&mut self.carry_out, self.carried, &carry);
                }
                self.carry_last = carry;
            }
            count -= k;
            self.flush(false)?;
        }
        Ok(())
    }
}

/// The run being rendered, with what its events need.
struct Open<'s> {
    render: RunRender<'s>,
    /// Its carried axes' values (`--extra-axes carry`).
    track: Track,
    /// Global index its first row takes (None: the first run, whose local sample 0 is
    /// global sample 0).
    base: Option<i64>,
    /// Rows taken from it so far.
    rows: usize,
    /// Blocks pushed.
    blocks: usize,
    /// Its stops: the stop, local time of the block's end, the block's number in the run.
    stops: Vec<(Stop, f64, usize)>,
}

/// Shapes, compensates and assembles the blocks handed to it, in order, into rows and
/// events for a sink.
pub struct Renderer<'s, S: RowSink> {
    asm: Assembler<'s, S>,
    shaping: &'s AxisShaping,
    filter: Option<&'s Butterworth>,
    overlap: usize,
    open: Option<Open<'s>>,
    pushed: usize,
    buf: Vec<[f64; 3]>,
}

impl<'s, S: RowSink> Renderer<'s, S> {
    /// A renderer writing to `sink`; `overlap` as [`overlap`] gives it.
    pub fn new(
        sink: &'s mut S,
        shaping: &'s AxisShaping,
        filter: Option<&'s Butterworth>,
        period_s: f64,
        overlap: usize,
    ) -> Self {
        let carried = sink.carried_axes();
        Renderer {
            asm: Assembler {
                sink,
                out: Vec::with_capacity(BATCH_ROWS),
                out_first: 0,
                started: false,
                lead_hold: 0,
                skip: 0,
                samples: 0,
                period_s,
                last_row: [0.0; 3],
                carried,
                carry_out: Vec::new(),
                carry_last: [0.0; 7],
            },
            shaping,
            filter,
            overlap,
            open: None,
            pushed: 0,
            buf: Vec::new(),
        }
    }

    /// The sink, for events of the caller's own (a junction's record before its block).
    pub fn sink_mut(&mut self) -> &mut S {
        self.asm.sink
    }

    /// Takes the next block; rows become ready as the blocks after it arrive.
    pub fn push(&mut self, f: Final) -> io::Result<()> {
        let period = self.asm.period_s;
        if f.new_run {
            let base = match self.open.take() {
                Some(open) => {
                    self.close(open)?;
                    let carry = carry::ends(&f.block).0;
                    Some(self.asm.next_run(f.block.start_mm, carry, f.dwell_s)?)
                }
                None => {
                    self.asm.lead_hold = hold_samples(f.dwell_s, period);
                    None
                }
            };
            self.open = Some(Open {
                render: RunRender::new(self.shaping, self.filter, period, self.overlap),
                track: Track::new(period, self.shaping.tau_s),
                base,
                rows: 0,
                blocks: 0,
                stops: Vec::new(),
            });
        }
        let open = self.open.as_mut().expect("a run is open");
        if self.asm.carried != 0 {
            open.track.push(&f.block, &f.phases, f.pause_s);
        }
        open.render.push(f.block, f.phases, f.pause_s);
        open.blocks += 1;
        if let Some(stop) = f.stop {
            open.stops.push((stop, open.render.clock_s(), open.blocks));
        }
        self.pushed += 1;
        if self.pushed % 256 == 0 {
            self.ready()?;
        }
        Ok(())
    }

    /// Hands on the rows that are final now.
    pub fn ready(&mut self) -> io::Result<()> {
        if let Some(open) = self.open.as_mut() {
            let announce = (open.rows == 0).then_some(open.base);
            open.rows +=
                self.asm
                    .take(&mut open.render, &mut open.track, announce, &mut self.buf)?;
        }
        Ok(())
    }

    /// Ends the open run: its last rows, then its events.
    fn close(&mut self, mut open: Open<'s>) -> io::Result<f64> {
        open.render.end();
        let announce = (open.rows == 0).then_some(open.base);
        open.rows += self
            .asm
            .take(&mut open.render, &mut open.track, announce, &mut self.buf)?;
        debug_assert!(open.render.done);
        let period = self.asm.period_s;
        let first = open.render.first.expect("rows taken");
        let offset = open.base.map_or(0, |b| b - first);
        let last_local = first + open.rows as i64 - 1;
        let motion_s = open.render.motion_s();
        self.asm.sink.event(&Event::Run(RunInfo {
            offset,
            first: offset + first,
            last: offset + last_local,
            lead_in_s: -(first as f64) * period,
            tail_s: last_local as f64 * period - motion_s,
            motion_s,
        }))?;
        for (stop, t, number) in open.stops {
            self.asm.sink.event(&Event::Stop(StopInfo {
                junction: stop.junction,
                line: stop.line,
                reason: stop.reason,
                sample: offset + (t / period).round() as i64,
                rest_sample: (number == open.blocks).then_some(offset + last_local),
                pause_s: stop.pause_s,
                dwell_s: stop.dwell_s,
            }))?;
        }
        Ok(offset as f64 * period + motion_s)
    }

    /// No more blocks: the last run's rest, then the dwell at the program's last
    /// junction held on its end point.
    pub fn finish(mut self, dwell_s: f64) -> io::Result<Rendered> {
        let open = self.open.take().expect("a program with motion has a run");
        let programmed_s = self.close(open)?;
        let last = self.asm.last_row;
        let hold = hold_samples(dwell_s, self.asm.period_s);
        self.asm.hold(last, self.asm.carry_last, hold as usize)?;
        self.asm.flush(true)?;
        Ok(Rendered {
            samples: self.asm.samples,
            first_index: self.asm.out_first - self.asm.samples as i64,
            programmed_s,
        })
    }
}
