//! The reference evaluator the renderer is tested against: slow and obviously correct.
//! Every run of a plan is sampled whole from the analytic profile (p̃ₐ(nT) = Σᵢ Aᵢ·pₐ(nT −
//! tᵢ − Δₐ), one lookup per impulse and sample), its distortion filtered zero-phase over
//! the whole run at once (no chunks, no overlap), and the runs laid end to end on the
//! global grid with the rests between them. src/ has one renderer
//! (cornerplan::stream::assemble); this is the independent second one, kept only here.
//!
//! The rest-exact form (docs/rests.md) is evaluated the slow way too: each sequence over
//! the whole run as a vector, the window from the distance to every rest of the run, and
//! every look-up between samples a Catmull-Rom cubic written out per impulse.

use cornerplan::compensate::{Butterworth, RestExact, CUT_MM};
use cornerplan::plan::{Block, Plan};
use cornerplan::profile::{runs, Cursor, Run};
use cornerplan::shape::AxisShaping;

/// The shaped command of one run at local samples 0..=n_end.
fn sample_run(run: &Run, blocks: &[Block], shaping: &AxisShaping, period_s: f64) -> Vec<[f64; 3]> {
    // One sample past the ceiling, so rounding of n·T cannot leave an axis short of the end.
    let n_end = ((run.end_s + shaping.settle_s()) / period_s).ceil() as usize + 1;
    // A cursor per impulse: the lookups of each move forward only.
    let mut cursors: [Vec<Cursor>; 3] =
        std::array::from_fn(|a| vec![Cursor::default(); shaping.shapers[a].len()]);
    let mut rows: Vec<[f64; 3]> = (0..=n_end)
        .map(|n| {
            let t = n as f64 * period_s;
            std::array::from_fn(|a| {
                let sh = &shaping.shapers[a];
                // As offsets from the start, so that an axis at rest is exactly at rest.
                let origin = run.start_mm[a];
                let mut acc = 0.0;
                for ((amp, ti), cur) in sh.amplitudes.iter().zip(&sh.times_s).zip(&mut cursors[a]) {
                    let p = run.coordinate(blocks, a, t - ti - shaping.delays_s[a], cur);
                    acc += amp * (p - origin);
                }
                origin + acc
            })
        })
        .collect();
    rows[0] = run.start_mm;
    rows[n_end] = run.end_mm;
    rows
}

/// LP(p(t − τ) − p̃(t)) of axis `a` over the whole run, zero phase: (lead, y) as
/// [`Butterworth::zero_phase`] gives them.
fn filtered_distortion(
    run: &Run,
    blocks: &[Block],
    shaping: &AxisShaping,
    filter: &Butterworth,
    shaped: &[[f64; 3]],
    a: usize,
    period_s: f64,
) -> (usize, Vec<f64>) {
    let mut cur = Cursor::default();
    let e: Vec<f64> = (0..shaped.len())
        .map(|n| {
            let t = n as f64 * period_s - shaping.tau_s;
            run.coordinate(blocks, a, t, &mut cur) - shaped[n][a]
        })
        .collect();
    filter.zero_phase(&e)
}

/// p_out = p̃ + LP(d), d(t) = p(t − τ) − p̃(t), zero phase over the whole run: (first
/// local index, rows); the first and last rows are the run's exact rest points.
fn compensate_run(
    run: &Run,
    blocks: &[Block],
    shaping: &AxisShaping,
    filter: &Butterworth,
    shaped: &[[f64; 3]],
    period_s: f64,
) -> (i64, Vec<[f64; 3]>) {
    let n_end = shaped.len() - 1;
    let (mut lo, mut hi) = (0i64, n_end as i64);
    let mut filtered: [Option<(usize, Vec<f64>)>; 3] = [None, None, None];
    for a in (0..3).filter(|&a| shaping.compensated[a]) {
        let (lead, y) = filtered_distortion(run, blocks, shaping, filter, shaped, a, period_s);
        if let Some(first) = y.iter().position(|v| v.abs() >= CUT_MM) {
            let last = y.iter().rposition(|v| v.abs() >= CUT_MM).unwrap();
            lo = lo.min(first as i64 - lead as i64);
            hi = hi.max(last as i64 - lead as i64);
        }
        filtered[a] = Some((lead, y));
    }
    let first = lo - 1;
    let mut rows: Vec<[f64; 3]> = (first..=hi + 1)
        .map(|n| {
            let mut row = match n {
                n if n < 0 => run.start_mm,
                n => *shaped.get(n as usize).unwrap_or(&run.end_mm),
            };
            for (a, f) in filtered.iter().enumerate() {
                if let Some((lead, y)) = f {
                    let k = n + *lead as i64;
                    if k >= 0 && (k as usize) < y.len() {
                        row[a] += y[k as usize];
                    }
                }
            }
            row
        })
        .collect();
    rows[0] = run.start_mm;
    *rows.last_mut().unwrap() = run.end_mm;
    (first, rows)
}

/// The rest intervals of a run's profile (local time): before its start, each junction
/// at standstill or pause, after its end.
fn rest_intervals(run: &Run) -> Vec<(f64, f64)> {
    let mut rests = vec![(f64::NEG_INFINITY, 0.0)];
    for (i, ph) in run.phases.iter().enumerate() {
        let start = run.block_start_s[i];
        let end = start + ph.duration();
        if i > 0 {
            let prev_end = run.block_start_s[i - 1] + run.phases[i - 1].duration();
            if ph.v_in == 0.0 || start > prev_end {
                rests.push((prev_end, start));
            }
        }
        if ph.v_out == 0.0 {
            rests.push((end, end));
        }
    }
    rests.push((run.end_s, f64::INFINITY));
    rests
}

/// The value at fractional sample `u` of `v` (0 outside it) through the Catmull-Rom cubic
/// of its four neighbours.
fn cubic(v: &[f64], u: f64) -> f64 {
    let k = u.floor();
    let f = u - k;
    let get = |i: f64| -> f64 {
        if i >= 0.0 && (i as usize) < v.len() {
            v[i as usize]
        } else {
            0.0
        }
    };
    let (p0, p1, p2, p3) = (get(k - 1.0), get(k), get(k + 1.0), get(k + 2.0));
    p1 + 0.5
        * f
        * (p2 - p0 + f * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + f * (3.0 * (p1 - p2) + p3 - p0)))
}

/// p_out = S * (p + d), d(t) = w(t)·y(t + τ), y = LP(p(t − τ) − p̃(t)) zero phase over the
/// whole run, then d ← d + w·(y − S * d)(· + τ) `iterations` times; every sequence taken on
/// samples 0..=n_end and 0 outside. The rows have the shaped command's support.
fn compensate_run_rests(
    run: &Run,
    blocks: &[Block],
    shaping: &AxisShaping,
    filter: &Butterworth,
    rest: RestExact,
    shaped: &[[f64; 3]],
    period_s: f64,
) -> Vec<[f64; 3]> {
    let n_end = shaped.len() - 1;
    let rests = rest_intervals(run);
    let window = rest_window(&rests, rest.ramp_s, n_end, period_s);
    let moment_window = if rest.moment_ramp_s > 0.0 {
        rest_window(&rests, rest.moment_ramp_s, n_end, period_s)
    } else {
        vec![0.0; n_end + 1]
    };
    let moments: Vec<[f64; 3]> = (0..=n_end)
        .map(|m| moment_correction(run, blocks, shaping, m as f64 * period_s))
        .collect();
    let mut rows = shaped.to_vec();
    let tau = shaping.tau_s / period_s;
    for a in (0..3).filter(|&a| shaping.compensated[a]) {
        let (lead, y) = filtered_distortion(run, blocks, shaping, filter, shaped, a, period_s);
        let y = &y[lead..lead + n_end + 1];
        let sh = &shaping.shapers[a];
        let shape = |d: &[f64], n: usize| -> f64 {
            sh.amplitudes
                .iter()
                .zip(&sh.times_s)
                .map(|(amp, ti)| amp * cubic(d, n as f64 - (ti + shaping.delays_s[a]) / period_s))
                .sum()
        };
        let mut d: Vec<f64> = (0..=n_end)
            .map(|m| {
                window[m] * cubic(y, m as f64 + tau)
                    + (1.0 - window[m]) * moment_window[m] * moments[m][a]
            })
            .collect();
        for _ in 0..rest.iterations {
            let r: Vec<f64> = (0..=n_end).map(|n| y[n] - shape(&d, n)).collect();
            for m in 0..=n_end {
                d[m] += window[m] * cubic(&r, m as f64 + tau);
            }
        }
        for (n, row) in rows.iter_mut().enumerate() {
            row[a] += shape(&d, n);
        }
    }
    rows[0] = run.start_mm;
    rows[n_end] = run.end_mm;
    rows
}

/// The rest window on samples 0..=n_end: 0 inside the rests, 1 from `ramp_s` away from
/// every rest, between them the smootherstep 6x⁵ − 15x⁴ + 10x³ of the distance x (in
/// units of `ramp_s`) to the nearest rest.
fn rest_window(rests: &[(f64, f64)], ramp_s: f64, n_end: usize, period_s: f64) -> Vec<f64> {
    (0..=n_end)
        .map(|m| {
            let t = m as f64 * period_s;
            let r = rests
                .iter()
                .map(|&(a, b)| (a - t).max(t - b).max(0.0))
                .fold(f64::INFINITY, f64::min);
            let x = (r / ramp_s).clamp(0.0, 1.0);
            x * x * x * (x * (6.0 * x - 15.0) + 10.0)
        })
        .collect()
}

/// The moment correction at run time t: inside a phase of constant acceleration A along
/// u, axis a's shaped command is p(t − τ) + ½·Vₐ·A·uₐ with Vₐ = Σ aᵢ(tᵢ + Δₐ − τ)², so the
/// correction −½(Vₐ − Σ u_b²·V_b)·A·uₐ puts it back on the line (zero where an
/// uncompensated axis moves, at rest and while cruising).
fn moment_correction(run: &Run, blocks: &[Block], shaping: &AxisShaping, t: f64) -> [f64; 3] {
    if t <= 0.0 || t >= run.end_s {
        return [0.0; 3];
    }
    let i = run.block_start_s.iter().rposition(|&s| s <= t).unwrap_or(0);
    let ph = &run.phases[i];
    let tau = t - run.block_start_s[i];
    let accel = if tau < ph.t_acc {
        ph.accel
    } else if tau < ph.t_acc + ph.t_cruise {
        0.0
    } else if tau < ph.duration() {
        -ph.accel
    } else {
        0.0
    };
    let b = &blocks[run.first_block + i];
    let u: [f64; 3] = std::array::from_fn(|a| (b.end_mm[a] - b.start_mm[a]) / b.length_mm);
    if accel == 0.0 || (0..3).any(|a| u[a] != 0.0 && !shaping.compensated[a]) {
        return [0.0; 3];
    }
    let var: [f64; 3] = std::array::from_fn(|a| {
        let sh = &shaping.shapers[a];
        (0..sh.len())
            .map(|k| {
                sh.amplitudes[k] * (sh.times_s[k] + shaping.delays_s[a] - shaping.tau_s).powi(2)
            })
            .sum()
    });
    let mean: f64 = (0..3).map(|a| u[a] * u[a] * var[a]).sum();
    std::array::from_fn(|a| -0.5 * (var[a] - mean) * accel * u[a])
}

/// Samples held at a rest of `seconds`.
fn hold_samples(seconds: f64, period_s: f64) -> i64 {
    if seconds <= 0.0 {
        0
    } else {
        (seconds / period_s - 1e-9).ceil().max(1.0) as i64
    }
}

/// The written command of a plan: (global index of the first row, rows).
pub fn render(
    plan: &Plan,
    shaping: &AxisShaping,
    filter: Option<&Butterworth>,
    period_s: f64,
) -> (i64, Vec<[f64; 3]>) {
    let junctions = &plan.path.junctions;
    let blocks = &plan.path.blocks;
    let all = runs(plan);
    let mut rows: Vec<[f64; 3]> = Vec::new();
    let mut first_index = 0;
    for (k, run) in all.iter().enumerate() {
        let shaped = sample_run(run, blocks, shaping, period_s);
        let (first, local) = match filter {
            Some(f) if shaping.is_shaped() && f.rests.is_some() => (
                0,
                compensate_run_rests(run, blocks, shaping, f, f.rests.unwrap(), &shaped, period_s),
            ),
            Some(f) if shaping.is_shaped() => {
                compensate_run(run, blocks, shaping, f, &shaped, period_s)
            }
            _ => (0, shaped),
        };
        let h = hold_samples(junctions[run.first_block].dwell_s, period_s);
        if k == 0 {
            first_index = first - h;
            rows.extend(std::iter::repeat_n(run.start_mm, h as usize));
            rows.extend_from_slice(&local);
        } else if h == 0 {
            // The run's first row is the rest point the previous run ended on.
            rows.extend_from_slice(&local[1..]);
        } else {
            rows.extend(std::iter::repeat_n(run.start_mm, h as usize - 1));
            rows.extend_from_slice(&local);
        }
    }
    let h = hold_samples(junctions[blocks.len()].dwell_s, period_s);
    let end = *rows.last().unwrap();
    rows.extend(std::iter::repeat_n(end, h as usize));
    (first_index, rows)
}
