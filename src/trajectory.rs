//! The written command held in memory: a plan's blocks handed to the one renderer
//! ([`crate::stream::assemble`]) and everything it hands on kept, rows, runs and stops.

use crate::compensate::Butterworth;
use crate::plan::Plan;
use crate::shape::AxisShaping;
use crate::sink::{BlockInfo, JunctionRecord};
use crate::stream::{self, Event, Final, Renderer, RowSink};
pub use crate::stream::{RunInfo, StopInfo};
use serde::Serialize;
use std::io;

/// The sampled command.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Global index of `rows[0]`.
    pub first_index: i64,
    pub rows: Vec<[f64; 3]>,
    pub period_s: f64,
    pub runs: Vec<RunInfo>,
    pub stops: Vec<StopInfo>,
    /// The carried axes (`--extra-axes carry`, bit i for [`crate::parse::CARRIED`]\[i\])
    /// and their values, `carried_axes.count_ones()` a row.
    pub carried_axes: u8,
    pub carried: Vec<f64>,
}

/// The sink that keeps everything: a [`Trajectory`].
impl RowSink for Trajectory {
    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        if self.rows.is_empty() {
            self.first_index = first_index;
        }
        self.rows.extend_from_slice(rows);
        Ok(())
    }

    fn carried_axes(&self) -> u8 {
        self.carried_axes
    }

    fn carried(&mut self, _first_index: i64, values: &[f64]) -> io::Result<()> {
        self.carried.extend_from_slice(values);
        Ok(())
    }

    fn event(&mut self, event: &Event) -> io::Result<()> {
        match event {
            Event::Run(r) => self.runs.push(r.clone()),
            Event::Stop(s) => self.stops.push(s.clone()),
            Event::Junction(_) | Event::RunStart { .. } => {}
        }
        Ok(())
    }
}

/// Renders a plan with the given shaping, compensated through `filter` if given: every
/// block handed to the one renderer ([`stream::Renderer`]) in order.
pub fn render(
    plan: &Plan,
    shaping: &AxisShaping,
    filter: Option<&Butterworth>,
    period_s: f64,
) -> Trajectory {
    let mut traj = Trajectory {
        first_index: 0,
        rows: Vec::new(),
        period_s,
        runs: Vec::new(),
        stops: Vec::new(),
        carried_axes: plan
            .path
            .blocks
            .iter()
            .filter_map(|b| b.carry.as_ref())
            .fold(0, |m, c| m | c.axes),
        carried: Vec::new(),
    };
    let feed = feed_plan(plan, shaping, filter, period_s, &mut traj, false);
    feed.expect("a trajectory takes every row");
    traj
}

/// Hands a plan's blocks to the one renderer and its rows and events to `sink`, in the
/// stream's order of calls; with `records`, each block after its junction's record (the
/// report's and simulate's meters read them; a trajectory does not).
pub fn feed_plan<S: RowSink>(
    plan: &Plan,
    shaping: &AxisShaping,
    filter: Option<&Butterworth>,
    period_s: f64,
    sink: &mut S,
    records: bool,
) -> io::Result<()> {
    let blocks = &plan.path.blocks;
    let junctions = &plan.path.junctions;
    let phases: Vec<_> = (0..blocks.len())
        .map(|b| blocks[b].phases(plan.speeds[b], plan.speeds[b + 1]))
        .collect();
    let v_max = phases.iter().fold(0.0f64, |v, p| v.max(p.v_peak));
    let overlap = stream::assemble::overlap(filter, shaping, v_max);
    let record = |j: usize, block: Option<BlockInfo>| {
        let jn = &junctions[j];
        Event::Junction(Box::new(JunctionRecord {
            index: j,
            line: jn.line,
            plan: plan.junctions[j],
            tolerance_mm: jn.tolerance_mm,
            pause_s: jn.pause_s,
            stop: jn.stop,
            block,
            response_mm: None,
        }))
    };
    let mut renderer = Renderer::new(sink, shaping, filter, period_s, overlap);
    for (b, ph) in phases.into_iter().enumerate() {
        let start = &junctions[b];
        let new_run = b == 0 || start.run_break;
        let pause_s = if new_run { 0.0 } else { start.pause_s };
        let info = BlockInfo {
            start_mm: blocks[b].start_mm,
            end_mm: blocks[b].end_mm,
            feed_mm_s: blocks[b].feed_mm_s,
            phases: ph,
            new_run,
            pause_s,
        };
        if records {
            renderer.sink_mut().event(&record(b, Some(info)))?;
        }
        renderer.push(Final {
            block: blocks[b].clone(),
            phases: ph,
            new_run,
            pause_s,
            dwell_s: start.dwell_s,
            stop: stream::stop_at(b + 1, &junctions[b + 1]),
        })?;
    }
    if records {
        renderer.sink_mut().event(&record(blocks.len(), None))?;
    }
    renderer.finish(junctions[blocks.len()].dwell_s)?;
    Ok(())
}

/// Figures of the written command beside the machine's limits.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct CommandStats {
    /// Largest path speed between consecutive samples, mm/s.
    pub max_path_speed_mm_s: f64,
    /// Largest speed of each axis, mm/s.
    pub max_axis_speed_mm_s: [f64; 3],
    /// Largest change of an axis's velocity from one sample interval to the next, mm/s.
    pub max_axis_velocity_step_mm_s: [f64; 3],
}

impl Trajectory {
    /// Time of global sample n.
    pub fn time(&self, n: i64) -> f64 {
        n as f64 * self.period_s
    }

    /// Time of the last row minus the first: the written command's duration.
    pub fn written_s(&self) -> f64 {
        (self.rows.len().saturating_sub(1)) as f64 * self.period_s
    }

    /// Speeds and velocity steps of the command.
    pub fn stats(&self) -> CommandStats {
        let mut acc = StatsOnStream::new(self.period_s);
        acc.push(&self.rows);
        acc.stats
    }
}

/// [`CommandStats`] of rows handed on in batches: the same figures as over the whole
/// command at once (each batch continues from the last row of the one before).
#[derive(Debug, Clone)]
pub struct StatsOnStream {
    pub stats: CommandStats,
    period_s: f64,
    last: Option<[f64; 3]>,
    last_v: Option<[f64; 3]>,
}

impl StatsOnStream {
    pub fn new(period_s: f64) -> Self {
        StatsOnStream {
            stats: CommandStats::default(),
            period_s,
            last: None,
            last_v: None,
        }
    }

    /// The next rows of the command.
    pub fn push(&mut self, rows: &[[f64; 3]]) {
        let s = &mut self.stats;
        for row in rows {
            let Some(prev) = self.last.replace(*row) else {
                continue;
            };
            let v: [f64; 3] = std::array::from_fn(|a| (row[a] - prev[a]) / self.period_s);
            let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            s.max_path_speed_mm_s = s.max_path_speed_mm_s.max(speed);
            for a in 0..3 {
                s.max_axis_speed_mm_s[a] = s.max_axis_speed_mm_s[a].max(v[a].abs());
                if let Some(p) = self.last_v {
                    s.max_axis_velocity_step_mm_s[a] =
                        s.max_axis_velocity_step_mm_s[a].max((v[a] - p[a]).abs());
                }
            }
            self.last_v = Some(v);
        }
    }
}
