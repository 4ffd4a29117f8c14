//! THE ORACLE, not a production path: the whole-program search (one window holding the
//! whole program, nothing fixed, the whole command in memory), as the mm mode ran before
//! it streamed. The tests and `examples/tolerance_compare` hold the streamed search
//! ([`super::streamed`]) against it: the same junction speeds within the search's bracket.

use super::search::{Search, Window};
use super::{fastest_feed, Outcome, Rendering};
use crate::compensate::Butterworth;
use crate::machine::Machine;
use crate::plan::{Path, Planner};
use crate::shape::AxisShaping;

/// The whole-program search with the given rendering of its passes.
pub fn plan_whole(
    planner: &Planner,
    path: Path,
    machine: &Machine,
    shaping: &AxisShaping,
    rendering: Rendering,
) -> Outcome {
    let filter = Butterworth::for_machine(machine, shaping);
    let search = Search::new(
        planner,
        shaping,
        filter.as_ref(),
        fastest_feed(&path),
        rendering,
    );
    let settled = search.run(Window {
        path: &path,
        fixed: &[],
    });
    let mut plan = settled.plan;
    plan.warnings
        .extend(settled.not_held.into_iter().map(|(_, w)| w));
    Outcome {
        plan,
        trajectory: settled.trajectory,
        measured_mm: settled.measured,
        response_mm: settled.response,
        passes: settled.passes,
        pauses: settled.extra_pause_s.iter().filter(|&&p| p > 0.0).count(),
        rendered_samples: settled.rendered,
        caps_mm_s: settled.caps,
        extra_pause_s: settled.extra_pause_s,
    }
}
