//! Offline scenario running and scoring, shared by `tests/tests/physics.rs` and the `accuracy`
//! and `throughput` benches.
//!
//! [`run_scenario`] drives a simulated robot ([`cpe_bridge::sim::Simulator`]) through the whole
//! receive path — its wire bytes into a [`LineDecoder`], each decoded sample into the estimation
//! core ([`Estimator::step`]) configured with the scenario's *nominal* config — and keeps, per
//! sample period, the truth beside the newest estimate. [`score`] turns a [`Run`] into the
//! benchmark figures; the definitions are on [`Score`].

use anyhow::Context;
use cpe_bridge::sim::Simulator;
use cpe_bridge::wire::{DecodeStats, Frame, LineDecoder, Sample};
use cpe_estimator::config::RobotConfig;
use cpe_estimator::core::{Estimator, Output, PipelineKind, Stats};

/// Settling allowance: errors are scored from this long after the true onset, s.
pub const SETTLE_AFTER_ONSET_S: f64 = 0.5;
/// Error band for the settling time, m.
pub const SETTLED_BAND_M: f64 = 0.010;
/// Free-motion time right after a true release that is not scored for false alarms, s.
pub const RELEASE_GUARD_S: f64 = 0.3;
/// A touching object pressing with less than this is unobservable from torques (for example the
/// robot standing still against it); such periods are not scored for position, N.
pub const LOADED_FORCE_N: f64 = 2.0;

/// One sample period: truth and the newest estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Truth time, s since the first sample.
    pub t_s: f64,
    /// Truth: object in contact.
    pub truth_in_contact: bool,
    /// Truth: contact point from the left wheel, m.
    pub truth_from_left_m: Option<f64>,
    /// Truth: push force, N.
    pub truth_force_n: f64,
    /// Estimate: gate closed.
    pub in_contact: bool,
    /// Estimate: contact point from the left wheel, m.
    pub from_left_m: Option<f64>,
    /// Estimate: force, N.
    pub force_n: f64,
}

/// A finished scenario run.
#[derive(Debug, Clone)]
pub struct Run {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Pipeline.
    pub pipeline: PipelineKind,
    /// Track width of the nominal config, m.
    pub track_width_m: f64,
    /// One row per sample period.
    pub rows: Vec<Row>,
    /// Estimator counters.
    pub stats: Stats,
    /// Decoder counters.
    pub decode: DecodeStats,
}

/// The nominal config of a scenario, parsed and validated.
pub fn nominal_config(sim: &Simulator) -> anyhow::Result<RobotConfig> {
    RobotConfig::from_toml_str(&sim.nominal_config_toml("r1"))
        .context("nominal config of the simulator")
}

/// Run scenario `name` with `seed` through `pipeline`.
pub fn run_scenario(name: &str, seed: u64, pipeline: PipelineKind) -> anyhow::Result<Run> {
    let mut runs = run_pipelines(name, seed, &[pipeline], |_| {})?;
    runs.pop().context("one run")
}

/// Run one simulation of scenario `name` through several pipelines side by side (each its own
/// estimator on the same bytes). `tweak` may change the nominal config (tuning experiments).
pub fn run_pipelines(
    name: &str,
    seed: u64,
    pipelines: &[PipelineKind],
    tweak: impl Fn(&mut RobotConfig),
) -> anyhow::Result<Vec<Run>> {
    let mut sim = Simulator::new(name, seed)?;
    let mut cfg = nominal_config(&sim)?;
    tweak(&mut cfg);
    let mut ests: Vec<Estimator> = pipelines.iter().map(|&p| Estimator::new(&cfg, p)).collect();
    let mut rows: Vec<Vec<Row>> = vec![Vec::new(); pipelines.len()];
    let mut last = vec![Output::default(); pipelines.len()];
    let mut dec = LineDecoder::new();
    while let Some(out) = sim.next_sample() {
        dec.extend(&out.wire);
        while let Some(frame) = dec.next_frame() {
            if let Frame::Sample(s) = frame {
                for (e, l) in ests.iter_mut().zip(last.iter_mut()) {
                    *l = e.step(&s);
                }
            }
        }
        let t = out.truth;
        for (r, l) in rows.iter_mut().zip(&last) {
            r.push(Row {
                t_s: t.t_s,
                truth_in_contact: t.in_contact,
                truth_from_left_m: t.from_left_m,
                truth_force_n: t.force_n,
                in_contact: l.contact.in_contact,
                from_left_m: l.contact.from_left_m,
                force_n: l.contact.force_n,
            });
        }
    }
    Ok(pipelines
        .iter()
        .zip(ests)
        .zip(rows)
        .map(|((&pipeline, e), rows)| Run {
            scenario: name.to_owned(),
            seed,
            pipeline,
            track_width_m: cfg.robot.track_width_m,
            rows,
            stats: e.stats(),
            decode: dec.stats,
        })
        .collect())
}

/// Every sample of a scenario as delivered intact (for the throughput bench and fixtures).
pub fn scenario_samples(name: &str, seed: u64) -> anyhow::Result<(RobotConfig, Vec<Sample>)> {
    let mut sim = Simulator::new(name, seed)?;
    let cfg = nominal_config(&sim)?;
    let mut v = Vec::new();
    while let Some(out) = sim.next_sample() {
        v.extend(out.sample);
    }
    Ok((cfg, v))
}

/// Figures of one run.
///
/// * Contacts are the maximal runs of truth `in_contact`.
/// * A period is *loaded* when truth is in contact with a force ≥ [`LOADED_FORCE_N`] (a touching
///   object that does not press, as when the robot stops against it, cannot be located from
///   torques by any method).
/// * **Error** (`median_mm`, `p95_mm`): |estimated − true `from_left_m`| over the loaded periods
///   of a true contact from [`SETTLE_AFTER_ONSET_S`] after its onset to its end, over the periods
///   where the estimator reports a position; `coverage` is the fraction of those periods that
///   have one (the rest are missed, not scored as errors).
/// * **Settling** (`settling_s`, worst contact): time after the true onset until the error stays
///   ≤ [`SETTLED_BAND_M`] over every later loaded period of that contact that has a position
///   (periods without one count in `coverage`); `None` = never.
/// * **Latency** (`latency_s`, worst contact): first estimated `in_contact` at or after the true
///   onset, minus the onset; `None` = a contact was missed.
/// * **False alarms** (`false_frac`): fraction of truth-free periods flagged `in_contact`,
///   excluding [`RELEASE_GUARD_S`] after each true release.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Score {
    /// True contacts.
    pub contacts_true: usize,
    /// True contacts detected.
    pub contacts_detected: usize,
    /// Contacts detected by the estimator (gate closings), from the stats.
    pub gate_closings: u64,
    /// Median absolute error, mm.
    pub median_mm: Option<f64>,
    /// 95th percentile absolute error, mm.
    pub p95_mm: Option<f64>,
    /// Fraction of scored periods with a position.
    pub coverage: Option<f64>,
    /// Worst settling time, s; `None` if some contact never settles (or there is none).
    pub settling_s: Option<f64>,
    /// Whether every contact settled.
    pub all_settled: bool,
    /// Worst detection latency, s; `None` if some contact was missed (or there is none).
    pub latency_s: Option<f64>,
    /// Free-motion time wrongly flagged, fraction.
    pub false_frac: f64,
    /// Free-motion periods scored.
    pub free_periods: usize,
}

fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    Some(sorted[i.min(sorted.len() - 1)])
}

/// Score a run (definitions on [`Score`]).
pub fn score(run: &Run) -> Score {
    let rows = &run.rows;
    // True contact intervals as [start, end) row indices.
    let mut intervals = Vec::new();
    let mut start = None;
    for (i, r) in rows.iter().enumerate() {
        match (start, r.truth_in_contact) {
            (None, true) => start = Some(i),
            (Some(s), false) => {
                intervals.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        intervals.push((s, rows.len()));
    }

    let mut errs_m = Vec::new();
    let mut scored = 0usize;
    let mut detected = 0usize;
    let mut worst_latency: Option<f64> = Some(0.0);
    let mut worst_settle: Option<f64> = Some(0.0);
    let mut all_settled = true;
    for &(s, e) in &intervals {
        let t0 = rows[s].t_s;
        // Latency.
        match rows[s..e].iter().find(|r| r.in_contact) {
            Some(r) => {
                detected += 1;
                worst_latency = worst_latency.map(|w| w.max(r.t_s - t0));
            }
            None => worst_latency = None,
        }
        // Errors past settling.
        for r in &rows[s..e] {
            if r.t_s < t0 + SETTLE_AFTER_ONSET_S || r.truth_force_n < LOADED_FORCE_N {
                continue;
            }
            scored += 1;
            if let (Some(x), Some(xt)) = (r.from_left_m, r.truth_from_left_m) {
                errs_m.push((x - xt).abs());
            }
        }
        // Settling: the last period that is out of band.
        let bad = |r: &Row| {
            r.truth_force_n >= LOADED_FORCE_N
                && match (r.from_left_m, r.truth_from_left_m) {
                    (Some(x), Some(xt)) => (x - xt).abs() > SETTLED_BAND_M,
                    // No position: a coverage gap, not a position error.
                    _ => false,
                }
        };
        match rows[s..e].iter().rposition(bad) {
            None => {
                // Never out of band: settled as soon as the first position is reported.
                if let Some(r) = rows[s..e].iter().find(|r| r.from_left_m.is_some()) {
                    worst_settle = worst_settle.map(|w| w.max(r.t_s - t0));
                }
            }
            Some(k) if s + k + 1 < e => {
                let settle = rows[s + k + 1].t_s - t0;
                worst_settle = worst_settle.map(|w| w.max(settle));
            }
            Some(_) => {
                all_settled = false;
                worst_settle = None;
            }
        }
    }
    if intervals.is_empty() {
        worst_latency = None;
        worst_settle = None;
    }

    // False alarms outside contact, with a guard band after each release.
    let mut free = 0usize;
    let mut flagged = 0usize;
    let mut last_release_t = f64::NEG_INFINITY;
    let mut prev_truth = false;
    for r in rows {
        if prev_truth && !r.truth_in_contact {
            last_release_t = r.t_s;
        }
        prev_truth = r.truth_in_contact;
        if r.truth_in_contact || r.t_s < last_release_t + RELEASE_GUARD_S {
            continue;
        }
        free += 1;
        if r.in_contact {
            flagged += 1;
        }
    }

    errs_m.sort_by(f64::total_cmp);
    Score {
        contacts_true: intervals.len(),
        contacts_detected: detected,
        gate_closings: run.stats.contacts,
        median_mm: percentile(&errs_m, 0.5).map(|e| e * 1e3),
        p95_mm: percentile(&errs_m, 0.95).map(|e| e * 1e3),
        coverage: (scored > 0).then(|| errs_m.len() as f64 / scored as f64),
        settling_s: worst_settle,
        all_settled: all_settled && !intervals.is_empty(),
        latency_s: worst_latency,
        false_frac: if free > 0 {
            flagged as f64 / free as f64
        } else {
            0.0
        },
        free_periods: free,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t_s: f64, truth: bool, est: Option<f64>) -> Row {
        Row {
            t_s,
            truth_in_contact: truth,
            truth_from_left_m: truth.then_some(0.2),
            truth_force_n: if truth { 10.0 } else { 0.0 },
            in_contact: est.is_some(),
            from_left_m: est,
            force_n: 0.0,
        }
    }

    #[test]
    fn scoring_counts_latency_error_and_false_alarms() {
        let mut rows = Vec::new();
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let truth = (1.0..2.0).contains(&t);
            let est = if (1.02..2.01).contains(&t) {
                Some(if t < 1.3 { 0.25 } else { 0.203 })
            } else if (2.5..2.6).contains(&t) {
                Some(0.1)
            } else {
                None
            };
            rows.push(row(t, truth, est));
        }
        let run = Run {
            scenario: "synthetic".into(),
            seed: 0,
            pipeline: PipelineKind::Coupled,
            track_width_m: 0.375,
            rows,
            stats: Stats::default(),
            decode: DecodeStats::default(),
        };
        let s = score(&run);
        assert_eq!(s.contacts_true, 1);
        assert_eq!(s.contacts_detected, 1);
        assert!((s.latency_s.expect("latency") - 0.02).abs() < 1.5e-3);
        assert!((s.median_mm.expect("median") - 3.0).abs() < 1e-6);
        assert!((s.settling_s.expect("settles") - 0.3).abs() < 1.5e-3);
        // Free: [0,1) and [2.3,3): 1000 + 700 periods; flagged 100.
        assert_eq!(s.free_periods, 1700);
        assert!((s.false_frac - 100.0 / 1700.0).abs() < 1e-9);
    }
}
