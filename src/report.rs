//! The report and the summary as sinks of the stream ([`crate::sink`]): the junction
//! records are written as they come, with the measured deviation of the written command
//! near each (measured on the rows as they pass), and the totals at the end. Nothing grows
//! with the program but the spool of stops and runs (a file, not memory) in the JSON
//! form; the JSON Lines form spools nothing.
//!
//! The measured deviation is the one of [`crate::tolerance_mm::measure`], on the stream:
//! every row's programmed path length s(t − τ) on the global clock, the junction nearest
//! along the path, the distance to the three segments around it and, when that could
//! raise the junction's maximum, to the segments within a path-length window. A row is
//! measured once the blocks up to that window's end have been handed on (or the program
//! has ended), so it sees the same segments as the whole-program measurement.

use crate::geom::point_segment_distance;
use crate::plan::PlanWarning;
use crate::sink::{Event, Header, JunctionRecord, RunInfo, Sink, Totals as StreamTotals};
use crate::trajectory::StatsOnStream;
use crate::write::{JunctionReport, Limits, Totals};
use serde::Serialize;
use std::collections::VecDeque;
use std::fs::File;
use std::io::{self, Seek, Write};

/// Distances below this are recorded from the three segments around the sample without
/// the wider search, mm (as the whole-program measurement).
const FLOOR_MM: f64 = 1e-4;

/// Rows held back waiting for the path ahead, at most (beyond, the oldest is measured with
/// the segments known then: fewer segments, so an upper bound of the distance).
const MAX_HELD_ROWS: usize = 1 << 20;

/// Segments per bounding box of the wider search: a box whose distance from the row is
/// more than the best found so far rules out all of its segments at once.
const BOX_SEGMENTS: usize = 8;

/// Lower bound of the distance from `p` to any point of the box `[lo, hi]`.
fn box_distance(p: [f64; 3], (lo, hi): &([f64; 3], [f64; 3])) -> f64 {
    let mut d2 = 0.0;
    for k in 0..3 {
        let e = (lo[k] - p[k]).max(p[k] - hi[k]).max(0.0);
        d2 += e * e;
    }
    d2.sqrt()
}

/// What the measurement needs to know of the program before its first row.
#[derive(Debug, Clone, Copy)]
pub struct MeasureSetup {
    /// Delay of the programmed position the rows are compared with (τ when shaped), s.
    pub delay_s: f64,
    /// Half-width of the path-length window of the wider search, mm: 1 + 2·F·settle with
    /// F the program's fastest programmed feed.
    pub half_window_mm: f64,
    pub period_s: f64,
}

impl MeasureSetup {
    pub fn new(shaping: &crate::shape::AxisShaping, fastest_feed_mm_s: f64, period_s: f64) -> Self {
        MeasureSetup {
            delay_s: if shaping.is_shaped() {
                shaping.tau_s
            } else {
                0.0
            },
            half_window_mm: 1.0 + 2.0 * fastest_feed_mm_s * shaping.settle_s(),
            period_s,
        }
    }
}

/// A run as the clock needs it.
struct ClockRun {
    offset: i64,
    first_row: i64,
    first_block: usize,
    /// Path length at its first block's start, mm.
    s_first: f64,
}

/// A block as the clock needs it: its run's number, its start in the run, its profile.
struct ClockBlock {
    run: usize,
    start_s: f64,
    phases: crate::profile::Phases,
}

/// The measured deviation near every junction, on rows handed on in order.
struct Measure {
    setup: MeasureSetup,
    /// Vertices `base ..`: the programmed polyline (vertex j is junction j) and its path
    /// length, and blocks `base ..` (block b runs from vertex b to b + 1).
    base: usize,
    points: VecDeque<[f64; 3]>,
    s: VecDeque<f64>,
    blocks: VecDeque<ClockBlock>,
    /// Runs started (their first rows may not have come yet), and the first block of every
    /// run begun by the planner.
    runs: Vec<ClockRun>,
    run_blocks: Vec<usize>,
    run_time: f64,
    /// The program has ended: every block is known.
    ended: bool,
    /// The stream has ended: every row has been measured.
    finished: bool,
    /// Clock: current run and block; measure: segment b; search window lo..=hi.
    run: usize,
    block: usize,
    b: usize,
    lo: usize,
    hi: usize,
    /// Rows waiting for the path ahead: (global index, row, copies).
    held: VecDeque<(i64, [f64; 3], u64)>,
    held_rows: usize,
    /// Largest distance of every junction from `first_open` on.
    first_open: usize,
    open: VecDeque<f64>,
    /// Bounding boxes of segments `g·BOX_SEGMENTS ..` for g from `box_base` on (the box of
    /// vertices g·B ..= g·B + B, or all of space where those were already dropped).
    boxes: VecDeque<([f64; 3], [f64; 3])>,
    box_base: usize,
}

impl Measure {
    fn new(setup: MeasureSetup) -> Self {
        Measure {
            setup,
            base: 0,
            points: VecDeque::new(),
            s: VecDeque::new(),
            blocks: VecDeque::new(),
            runs: Vec::new(),
            run_blocks: Vec::new(),
            run_time: 0.0,
            ended: false,
            finished: false,
            run: 0,
            block: 0,
            b: 0,
            lo: 0,
            hi: 0,
            held: VecDeque::new(),
            held_rows: 0,
            first_open: 0,
            open: VecDeque::new(),
            boxes: VecDeque::new(),
            box_base: 0,
        }
    }

    fn vertices(&self) -> usize {
        self.base + self.points.len()
    }

    fn s_at(&self, j: usize) -> f64 {
        self.s[j - self.base]
    }

    fn point(&self, j: usize) -> [f64; 3] {
        self.points[j - self.base]
    }

    /// A junction's record: its block joins the path.
    #[allow(clippy::needless_range_loop)]
    fn junction(&mut self, r: &JunctionRecord) {
        if self.points.is_empty() {
            let start = r.block.map_or([0.0; 3], |b| b.start_mm);
            self.points.push_back(start);
            self.s.push_back(0.0);
        }
        self.open.push_back(0.0);
        let Some(b) = r.block else {
            self.ended = true;
            return;
        };
        let last = *self.points.back().expect("the start point");
        let d = (0..3).map(|k| (b.end_mm[k] - last[k]).powi(2)).sum::<f64>();
        let s_end = self.s.back().expect("the start point") + d.sqrt();
        self.points.push_back(b.end_mm);
        self.s.push_back(s_end);
        let v = self.vertices() - 1;
        if v % BOX_SEGMENTS == 0 {
            let first = v - BOX_SEGMENTS;
            let mut bx = ([f64::NEG_INFINITY; 3], [f64::INFINITY; 3]);
            if first >= self.base {
                bx = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for j in first..=v {
                    let q = self.point(j);
                    for k in 0..3 {
                        bx.0[k] = bx.0[k].min(q[k]);
                        bx.1[k] = bx.1[k].max(q[k]);
                    }
                }
            }
            self.boxes.push_back(bx);
        }
        if b.new_run {
            self.run_blocks.push(r.index);
            self.run_time = 0.0;
        } else {
            self.run_time += b.pause_s;
        }
        self.blocks.push_back(ClockBlock {
            run: self.run_blocks.len() - 1,
            start_s: self.run_time,
            phases: b.phases,
        });
        self.run_time += b.phases.duration();
    }

    fn run_start(&mut self, offset: i64, first_row: i64) {
        let first_block = self.run_blocks[self.runs.len()];
        let s_first = self.s_at(first_block);
        self.runs.push(ClockRun {
            offset,
            first_row,
            first_block,
            s_first,
        });
    }

    /// Programmed path length at p(t − delay) of global row n (n never decreases).
    fn s_ref(&mut self, n: i64) -> f64 {
        while self.run + 1 < self.runs.len() && n >= self.runs[self.run + 1].first_row {
            self.run += 1;
            self.block = 0;
        }
        let run = &self.runs[self.run];
        let t = (n - run.offset) as f64 * self.setup.period_s - self.setup.delay_s;
        let first = run.first_block;
        loop {
            let next = first + self.block + 1;
            match next.checked_sub(self.base).and_then(|i| self.blocks.get(i)) {
                Some(nb) if nb.run == self.run && t >= nb.start_s => self.block += 1,
                _ => break,
            }
        }
        if t <= 0.0 {
            return run.s_first;
        }
        let b = first + self.block;
        let cb = &self.blocks[b - self.base];
        self.s_at(b) + cb.phases.distance_at(t - cb.start_s)
    }

    /// Whether a row at path length `s_ref` sees every segment it would on the whole path.
    fn can_measure(&self, s_ref: f64) -> bool {
        let n = self.vertices();
        self.ended || (n >= 2 && self.s_at(n - 2) > s_ref + self.setup.half_window_mm)
    }

    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) {
        for (i, row) in rows.iter().enumerate() {
            let n = first_index + i as i64;
            match self.held.back_mut() {
                Some((m, r, copies)) if r == row && *m + *copies as i64 == n => *copies += 1,
                _ => self.held.push_back((n, *row, 1)),
            }
            self.held_rows += 1;
        }
        self.drain(false);
    }

    /// Measures the held rows that can be; all of them with `all`.
    fn drain(&mut self, all: bool) {
        while let Some(&(n, row, copies)) = self.held.front() {
            let s_ref = self.s_ref(n);
            let forced = self.held.len() > MAX_HELD_ROWS;
            if !(all || forced || self.can_measure(s_ref)) {
                return;
            }
            self.measure(row, s_ref);
            if copies > 1 {
                self.held[0] = (n + 1, row, copies - 1);
            } else {
                self.held.pop_front();
            }
            self.held_rows -= 1;
        }
    }

    fn measure(&mut self, p: [f64; 3], s_ref: f64) {
        let n_seg = self.vertices() - 1;
        while self.b + 1 < n_seg && self.s_at(self.b + 1) <= s_ref {
            self.b += 1;
        }
        let b = self.b;
        let j = if s_ref - self.s_at(b) <= self.s_at(b + 1) - s_ref {
            b
        } else {
            b + 1
        };
        let mut d0 = f64::INFINITY;
        for k in b.saturating_sub(1)..=(b + 1).min(n_seg - 1) {
            d0 = d0.min(point_segment_distance(p, self.point(k), self.point(k + 1)).0);
        }
        let slot = j - self.first_open;
        let d = if d0 > self.open[slot] && d0 > FLOOR_MM {
            self.nearest(p, s_ref, d0)
        } else {
            d0
        };
        if d > self.open[slot] {
            self.open[slot] = d;
        }
    }

    /// The distance to the nearest segment within ±half window of `s_ref`, or `d0` (the
    /// three segments' around it) when that is smaller.
    fn nearest(&mut self, p: [f64; 3], s_ref: f64, d0: f64) -> f64 {
        let n = self.vertices() - 1;
        let (from, to) = (
            s_ref - self.setup.half_window_mm,
            s_ref + self.setup.half_window_mm,
        );
        while self.lo + 1 < n && self.s_at(self.lo + 1) < from {
            self.lo += 1;
        }
        self.hi = self.hi.max(self.lo);
        while self.hi + 1 < n && self.s_at(self.hi + 1) <= to {
            self.hi += 1;
        }
        // From the three segments' distance: a segment can only lower it. A box further
        // than that (with a margin far above the rounding of both distances) holds no
        // segment that would, so the minimum is the one of the full scan.
        let mut best = d0;
        let mut k = self.lo;
        while k <= self.hi {
            if k % BOX_SEGMENTS == 0 && k + BOX_SEGMENTS - 1 <= self.hi {
                let g = k / BOX_SEGMENTS;
                if let Some(bx) = g.checked_sub(self.box_base).and_then(|i| self.boxes.get(i)) {
                    if box_distance(p, bx) > best * (1.0 + 1e-12) + 1e-15 {
                        k += BOX_SEGMENTS;
                        continue;
                    }
                }
            }
            let d = point_segment_distance(p, self.point(k), self.point(k + 1)).0;
            if d < best {
                best = d;
            }
            k += 1;
        }
        best
    }

    /// Junctions whose measured deviation no later row can change, in order.
    fn settled(&mut self, out: &mut Vec<(usize, f64)>) {
        // Rows to come lie at b or later: junctions before b are final.
        let until = if self.finished {
            self.first_open + self.open.len()
        } else {
            self.b
        };
        while self.first_open < until {
            let d = self.open.pop_front().expect("an open junction");
            out.push((self.first_open, d));
            self.first_open += 1;
        }
        self.trim();
    }

    /// Drops the vertices and blocks no row to come can read.
    fn trim(&mut self) {
        let mut keep = self.b.saturating_sub(1).min(self.lo);
        if let Some(run) = self.runs.get(self.run) {
            keep = keep.min(run.first_block + self.block);
        }
        if self.runs.len() < self.run_blocks.len() {
            // A run begun by the planner whose start has not come: keep its first block.
            keep = keep.min(self.run_blocks[self.runs.len()]);
        }
        let drop = keep.saturating_sub(self.base);
        if drop > 1024 && drop * 2 > self.points.len() {
            self.points.drain(..drop);
            self.s.drain(..drop);
            self.blocks.drain(..drop.min(self.blocks.len()));
            self.base += drop;
            while (self.box_base + 1) * BOX_SEGMENTS <= self.base && !self.boxes.is_empty() {
                self.boxes.pop_front();
                self.box_base += 1;
            }
        }
    }
}

/// The summary of a run as a sink: the stream's totals, kept at its end (a batch row,
/// `--summary`).
#[derive(Debug, Default)]
pub struct SummarySink {
    pub totals: Option<StreamTotals>,
}

impl Sink for SummarySink {
    fn rows(&mut self, _: i64, _: &[[f64; 3]]) -> io::Result<()> {
        Ok(())
    }

    fn finish(&mut self, totals: &StreamTotals) -> io::Result<()> {
        self.totals = Some(totals.clone());
        Ok(())
    }
}

/// The form of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReportFormat {
    /// One JSON document (the junctions, stops, runs, warnings and totals).
    Json,
    /// JSON Lines: a line per junction, stop and run as they come, then the totals.
    Jsonl,
}

pub use crate::write::ReportHead;

/// A file that holds what is written to it until it is copied out (the stops and runs of
/// the JSON report, which come after the junctions). It has no name: nothing is left.
struct Spool {
    file: Option<io::BufWriter<File>>,
    items: usize,
    dir: std::path::PathBuf,
}

impl Spool {
    fn new(dir: std::path::PathBuf) -> Self {
        Spool {
            file: None,
            items: 0,
            dir,
        }
    }

    fn add(&mut self, item: &impl Serialize) -> io::Result<()> {
        if self.file.is_none() {
            self.file = Some(io::BufWriter::new(unnamed_file(&self.dir)?));
        }
        let w = self.file.as_mut().expect("opened");
        if self.items > 0 {
            w.write_all(b",\n")?;
        }
        write_indented(w, item, 4)?;
        self.items += 1;
        Ok(())
    }

    /// Writes `"key": [ … ]` at depth 1 of the report.
    fn copy_to(&mut self, out: &mut impl Write, key: &str) -> io::Result<()> {
        let Some(w) = self.file.take() else {
            return write!(out, "  \"{key}\": []");
        };
        let mut f = w.into_inner().map_err(|e| e.into_error())?;
        f.rewind()?;
        writeln!(out, "  \"{key}\": [")?;
        io::copy(&mut f, out)?;
        write!(out, "\n  ]")
    }
}

/// A file in `dir` that is removed at once (it lives while open).
fn unnamed_file(dir: &std::path::Path) -> io::Result<File> {
    for attempt in 0..100u32 {
        let path = dir.join(format!(
            ".cornerplan-spool.{}.{attempt}.tmp",
            std::process::id()
        ));
        match File::options()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(f) => {
                std::fs::remove_file(&path)?;
                return Ok(f);
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(io::Error::other("cannot make a spool file"))
}

/// `item` pretty-printed as serde_json does, every line indented by `indent` spaces.
fn write_indented(w: &mut impl Write, item: &impl Serialize, indent: usize) -> io::Result<()> {
    w.write_all(" ".repeat(indent).as_bytes())?;
    write_value(w, item, indent)
}

/// `item` pretty-printed as serde_json does, every line but the first indented by
/// `indent` spaces (a value after its key, or after [`write_indented`]'s first pad).
fn write_value(w: &mut impl Write, item: &impl Serialize, indent: usize) -> io::Result<()> {
    let text = serde_json::to_string_pretty(item).map_err(io::Error::other)?;
    let pad = " ".repeat(indent);
    for (i, line) in text.lines().enumerate() {
        if i > 0 {
            w.write_all(b"\n")?;
            w.write_all(pad.as_bytes())?;
        }
        w.write_all(line.as_bytes())?;
    }
    Ok(())
}

/// The report of `--report` as a sink: the same content as [`crate::write::Report`] of
/// the whole program, written as the stream goes.
pub struct ReportSink<W: Write> {
    out: W,
    format: ReportFormat,
    head: ReportHead,
    limits: Limits,
    measure: Measure,
    stats: StatsOnStream,
    /// Records waiting for their measured deviation.
    waiting: VecDeque<JunctionRecord>,
    settled: Vec<(usize, f64)>,
    junctions: usize,
    stops: Spool,
    runs: Spool,
    first_run: Option<RunInfo>,
    last_run: Option<RunInfo>,
    /// Junction speeds away from stops (the first and last junctions excluded): count,
    /// sum, least, largest.
    speeds: (usize, f64, f64, f64),
    max_delta_mm2: f64,
    max_measured: Option<f64>,
    /// The largest predicted-response deviation of the mm search (`tolerance_on: machine`).
    max_response: Option<f64>,
    tolerance_on: crate::machine::ToleranceOn,
    tolerance_mm: Option<f64>,
    samples: u64,
    first_index: Option<i64>,
}

impl<W: Write> ReportSink<W> {
    /// A report written to `out`; a spool of stops and runs (JSON form) is made in
    /// `spool_dir` when needed and never named.
    pub fn new(
        out: W,
        format: ReportFormat,
        head: ReportHead,
        machine: &crate::machine::Machine,
        setup: MeasureSetup,
        spool_dir: std::path::PathBuf,
    ) -> Self {
        ReportSink {
            out,
            format,
            limits: Limits::of(machine),
            measure: Measure::new(setup),
            stats: StatsOnStream::new(head.period_s),
            head,
            waiting: VecDeque::new(),
            settled: Vec::new(),
            junctions: 0,
            stops: Spool::new(spool_dir.clone()),
            runs: Spool::new(spool_dir),
            first_run: None,
            last_run: None,
            speeds: (0, 0.0, f64::INFINITY, 0.0),
            max_delta_mm2: 0.0,
            max_measured: None,
            max_response: None,
            tolerance_on: machine.tolerance_on,
            tolerance_mm: None,
            samples: 0,
            first_index: None,
        }
    }

    /// The writer, once the report is finished.
    pub fn into_inner(self) -> W {
        self.out
    }

    fn line(&mut self, key: &str, item: &impl Serialize) -> io::Result<()> {
        json_line(&mut self.out, key, item)
    }

    /// Writes the junctions whose measured deviation is final.
    fn write_settled(&mut self) -> io::Result<()> {
        self.measure.settled(&mut self.settled);
        let settled = std::mem::take(&mut self.settled);
        for &(index, measured) in &settled {
            let r = self.waiting.pop_front().expect("a record per junction");
            debug_assert_eq!(r.index, index);
            let (index, line, p) = (r.index, r.line, r.plan);
            self.max_measured = Some(self.max_measured.map_or(measured, |m| m.max(measured)));
            let mut jr = JunctionReport::new(
                index,
                line,
                &p,
                (r.tolerance_mm, r.pause_s, r.stop),
                Some(measured),
            );
            if let Some(d) = r.response_mm {
                jr.response_deviation_mm = Some(d);
                self.max_response = Some(self.max_response.map_or(d, |m| m.max(d)));
            }
            match self.format {
                ReportFormat::Jsonl => self.line("junction", &jr)?,
                ReportFormat::Json => {
                    if self.junctions > 0 {
                        self.out.write_all(b",\n")?;
                    }
                    write_indented(&mut self.out, &jr, 4)?;
                }
            }
            self.junctions += 1;
        }
        self.settled = settled;
        self.settled.clear();
        Ok(())
    }

    fn totals(&self, t: &StreamTotals) -> Totals {
        let period = self.head.period_s;
        let first = self.first_index.unwrap_or(t.first_index);
        let (count, sum, least, most) = self.speeds;
        let (min_v, max_v, mean_v) = if count == 0 {
            (0.0, 0.0, 0.0)
        } else {
            (least, most, sum / count as f64)
        };
        Totals {
            start_mm: t.start_mm,
            end_mm: t.end_mm,
            blocks: t.blocks,
            junctions: self.junctions,
            cycle_time_programmed_s: t.cycle_time_programmed_s,
            cycle_time_written_s: self.samples.saturating_sub(1) as f64 * period,
            samples: self.samples as usize,
            first_sample_t_s: first as f64 * period,
            last_sample_t_s: (first + self.samples as i64 - 1) as f64 * period,
            max_delta_mm2: self.max_delta_mm2,
            min_junction_speed_mm_s: min_v,
            mean_junction_speed_mm_s: mean_v,
            max_junction_speed_mm_s: max_v,
            lead_in_s: self.first_run.as_ref().map_or(0.0, |r| r.lead_in_s),
            tail_s: self.last_run.as_ref().map_or(0.0, |r| r.tail_s),
            command: self.stats.stats,
            limits: self.limits.clone(),
            regulation_passes: 1 + t.regulation_ops,
            tolerance_mm: self.tolerance_mm,
            tolerance_passes: t.tolerance_passes,
            max_measured_deviation_mm: self.max_measured,
            tolerance_on: self.tolerance_mm.map(|_| self.tolerance_on),
            max_response_deviation_mm: self.max_response,
            warnings: t.warnings.len(),
        }
    }
}

/// The last line of the JSON Lines form.
#[derive(Serialize)]
struct End<'a> {
    totals: &'a Totals,
    warnings: &'a [PlanWarning],
}

impl<W: Write> Sink for ReportSink<W> {
    fn begin(&mut self, _header: &Header) -> io::Result<()> {
        match self.format {
            ReportFormat::Jsonl => {
                let head = self.head.clone();
                self.line("report", &head)
            }
            ReportFormat::Json => {
                let text = serde_json::to_string_pretty(&self.head).map_err(io::Error::other)?;
                // The head's fields, then the junctions' list opened.
                let fields = text.trim_end().trim_end_matches('}').trim_end();
                write!(self.out, "{fields},\n  \"junctions\": [\n")
            }
        }
    }

    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        if rows.is_empty() {
            return Ok(());
        }
        self.first_index.get_or_insert(first_index);
        self.samples += rows.len() as u64;
        self.stats.push(rows);
        self.measure.rows(first_index, rows);
        self.write_settled()
    }

    fn event(&mut self, event: &Event) -> io::Result<()> {
        match event {
            Event::Junction(r) => {
                self.measure.junction(r);
                self.max_delta_mm2 = self.max_delta_mm2.max(r.plan.delta_mm2);
                if let Some(t) = r.tolerance_mm {
                    self.tolerance_mm = Some(self.tolerance_mm.map_or(t, |m| m.min(t)));
                }
                // Away from stops, the first and the last junction excluded.
                if r.index > 0 && r.block.is_some() && r.stop.is_none() {
                    let s = &mut self.speeds;
                    let v = r.plan.speed;
                    *s = (s.0 + 1, s.1 + v, s.2.min(v), s.3.max(v));
                }
                self.waiting.push_back((**r).clone());
            }
            Event::RunStart { offset, first } => self.measure.run_start(*offset, *first),
            Event::Run(info) => {
                if self.first_run.is_none() {
                    self.first_run = Some(info.clone());
                }
                self.last_run = Some(info.clone());
                match self.format {
                    ReportFormat::Jsonl => self.line("run", info)?,
                    ReportFormat::Json => self.runs.add(info)?,
                }
            }
            Event::Stop(info) => match self.format {
                ReportFormat::Jsonl => self.line("stop", info)?,
                ReportFormat::Json => self.stops.add(info)?,
            },
        }
        Ok(())
    }

    fn finish(&mut self, t: &StreamTotals) -> io::Result<()> {
        self.measure.drain(true);
        self.measure.finished = true;
        self.write_settled()?;
        let totals = self.totals(t);
        match self.format {
            ReportFormat::Jsonl => self.line(
                "end",
                &End {
                    totals: &totals,
                    warnings: &t.warnings,
                },
            )?,
            ReportFormat::Json => {
                self.out.write_all(b"\n  ],\n")?;
                self.stops.copy_to(&mut self.out, "stops")?;
                self.out.write_all(b",\n")?;
                self.runs.copy_to(&mut self.out, "runs")?;
                self.out.write_all(b",\n  \"warnings\": ")?;
                write_value(&mut self.out, &t.warnings, 2)?;
                self.out.write_all(b",\n  \"totals\": ")?;
                write_value(&mut self.out, &totals, 2)?;
                self.out.write_all(b"\n}\n")?;
            }
        }
        self.out.flush()
    }
}

/// A report held in memory in the JSON Lines form of [`ReportSink`] (its junctions, then
/// its runs and stops, which the stream interleaves as they come).
pub fn write_jsonl(w: &mut dyn Write, r: &crate::write::Report) -> io::Result<()> {
    json_line(w, "report", &r.head)?;
    for j in &r.junctions {
        json_line(w, "junction", j)?;
    }
    for run in &r.runs {
        json_line(w, "run", run)?;
    }
    for stop in &r.stops {
        json_line(w, "stop", stop)?;
    }
    let end = End {
        totals: &r.totals,
        warnings: &r.warnings,
    };
    json_line(w, "end", &end)
}

/// One line of the JSON Lines form: `{"key":item}`.
fn json_line(w: &mut dyn Write, key: &str, item: &impl Serialize) -> io::Result<()> {
    write!(w, "{{\"{key}\":")?;
    serde_json::to_writer(&mut *w, item).map_err(io::Error::other)?;
    w.write_all(b"}\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indented_values_keep_serde_pretty_layout() {
        #[derive(Serialize)]
        struct A {
            x: [f64; 2],
            y: Option<u8>,
        }
        let mut out = Vec::new();
        write_indented(
            &mut out,
            &A {
                x: [1.0, 2.5],
                y: None,
            },
            4,
        )
        .unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(
            text,
            "    {\n      \"x\": [\n        1.0,\n        2.5\n      ],\n      \"y\": null\n    }"
        );
    }
}
