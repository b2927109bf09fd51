//! Scoring contact estimates against the simulator's ground truth: the one scorer that the
//! accuracy benchmark, the tests and the demo's final table share.
//!
//! The input is a sequence of [`Row`]s, one per sample period: the truth at that period beside
//! the newest estimate ([`ContactMsg`]) for it. [`score`] turns them into a [`Score`]; its
//! per-contact breakdown ([`ContactScore`]) is what the demo prints. [`join_by_seq`] builds the
//! rows from two streams received separately (truth and contact, matched by sample sequence
//! number), as the demo receives them over Zenoh. [`score_runs`] pools several runs (seeds or
//! scenarios) into one [`Score`].
//!
//! The definitions are on [`Score`].

use std::collections::HashMap;

use cpe_protocol::msg::{ContactMsg, TruthMsg};

/// Errors are scored from this long after the true onset, s.
pub const SETTLE_AFTER_ONSET_S: f64 = 0.5;
/// Error band for the settling time, m.
pub const SETTLED_BAND_M: f64 = 0.010;
/// Free-motion time right after a true release that is not scored for false alarms, s.
pub const RELEASE_GUARD_S: f64 = 0.3;
/// A touching object pressing with less than this is unobservable from torques (for example the
/// robot standing still against it); such periods are not scored for position, N.
pub const LOADED_FORCE_N: f64 = 2.0;

/// One sample period: truth and the newest estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    /// Truth time, s since the first sample.
    pub t_s: f64,
    /// Truth: object in contact.
    pub truth_in_contact: bool,
    /// Truth: contact point from the left wheel, m.
    pub truth_from_left_m: Option<f64>,
    /// Truth: the contact force's magnitude, N.
    pub truth_force_n: f64,
    /// Estimate: gate closed.
    pub in_contact: bool,
    /// Estimate: contact point from the left wheel, m.
    pub from_left_m: Option<f64>,
    /// Estimate: its standard error, m.
    pub std_m: Option<f64>,
    /// Estimate: force, N.
    pub force_n: f64,
    /// Estimate: the contact force's magnitude, N (in contact; else `force_n` is scored).
    pub force_magnitude_n: Option<f64>,
    /// Truth: the pushed box's half-depth, m.
    pub truth_object_depth_m: Option<f64>,
    /// Estimate: the box's half-depth, m.
    pub object_depth_m: Option<f64>,
    /// Estimate: its standard error, m.
    pub object_depth_std_m: Option<f64>,
}

impl Row {
    /// The truth of one period beside its estimate (`None`: no estimate for this period).
    pub fn new(truth: &TruthMsg, est: Option<&ContactMsg>) -> Self {
        Self {
            t_s: truth.t_s,
            truth_in_contact: truth.in_contact,
            truth_from_left_m: truth.from_left_m,
            truth_force_n: truth.force_n,
            in_contact: est.is_some_and(|c| c.in_contact),
            from_left_m: est.and_then(|c| c.from_left_m),
            std_m: est.and_then(|c| c.std_m),
            force_n: est.map_or(0.0, |c| c.force_n),
            force_magnitude_n: est.and_then(|c| c.force_magnitude_n),
            truth_object_depth_m: truth.object_depth_m,
            object_depth_m: est.and_then(|c| c.object_depth_m),
            object_depth_std_m: est.and_then(|c| c.object_depth_std_m),
        }
    }
}

/// Rows for `truth`, each with the estimate of the same sample (matched by `seq` modulo 2^32:
/// truth carries the wire counter, estimates the unwrapped one).
pub fn join_by_seq(truth: &[TruthMsg], est: &[ContactMsg]) -> Vec<Row> {
    let by_seq: HashMap<u32, &ContactMsg> = est.iter().map(|c| (c.seq as u32, c)).collect();
    truth
        .iter()
        .map(|t| Row::new(t, by_seq.get(&(t.seq as u32)).copied()))
        .collect()
}

/// The result for one true contact.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ContactScore {
    /// Start of the contact (truth), s.
    pub start_t_s: f64,
    /// End of the contact (truth), s.
    pub end_t_s: f64,
    /// True position, median over the contact, m.
    pub true_from_left_m: f64,
    /// Estimated position, median over the scored periods, m.
    pub est_from_left_m: Option<f64>,
    /// Median absolute error over the scored periods, mm.
    pub median_mm: Option<f64>,
    /// 95th percentile absolute error, mm.
    pub p95_mm: Option<f64>,
    /// From the true onset to the first in-contact estimate, s; `None` if it was missed.
    pub latency_s: Option<f64>,
    /// Fraction of the scored periods with a position whose error is within 1 `std_m`.
    pub within_1std: Option<f64>,
    /// Within 2 `std_m`.
    pub within_2std: Option<f64>,
    /// Median force magnitude error over the scored periods, % of the true force.
    pub force_err_pct: Option<f64>,
    /// True half-depth of the box, median over the contact, m (`None` if truth has none).
    pub true_depth_m: Option<f64>,
    /// Median absolute error of the estimated half-depth, mm.
    pub depth_median_mm: Option<f64>,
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
/// * **Std coverage** (`within_1std`, `within_2std`): over the scored periods with a position,
///   the fraction whose error is ≤ 1·`std_m` (≤ 2·`std_m`). A position without a `std_m` is
///   not covered. An honest Gaussian std gives 68 % and 95 %.
/// * **Force error** (`force_err_pct`, `force_err_p95_pct`): |F̂ − F|/F in % over the scored
///   (loaded, settled) periods, F the truth's contact-force magnitude and F̂ the estimate's
///   `force_magnitude_n`, or its `force_n` where it has none (0 where there is no estimate);
///   median and 95th percentile.
/// * **Depth error** (`depth_median_mm`, `depth_p95_mm`): |â − a| of `object_depth_m` over the
///   scored periods where the truth and the estimate both have one; `depth_periods` counts them.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Score {
    /// True contacts.
    pub contacts_true: usize,
    /// True contacts detected.
    pub contacts_detected: usize,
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
    /// Fraction of the scored positions within 1 `std_m` of the truth.
    pub within_1std: Option<f64>,
    /// Within 2 `std_m`.
    pub within_2std: Option<f64>,
    /// Median force magnitude error, % of the true force.
    pub force_err_pct: Option<f64>,
    /// 95th percentile force magnitude error, %.
    pub force_err_p95_pct: Option<f64>,
    /// Median absolute half-depth error, mm.
    pub depth_median_mm: Option<f64>,
    /// 95th percentile absolute half-depth error, mm.
    pub depth_p95_mm: Option<f64>,
    /// Periods scored for depth.
    pub depth_periods: usize,
    /// Each true contact.
    pub contacts: Vec<ContactScore>,
}

/// The `p`-quantile (0..=1) of sorted values, nearest rank.
pub fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    Some(sorted[i.min(sorted.len() - 1)])
}

/// The median of `values` (sorted in place).
pub fn median(values: &mut [f64]) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(values[n / 2]),
        _ => Some(0.5 * (values[n / 2 - 1] + values[n / 2])),
    }
}

/// True contact intervals as `[start, end)` row indices.
fn contact_intervals(rows: &[Row]) -> Vec<(usize, usize)> {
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
    intervals
}

/// Whether a row is scored for position: loaded, and past the settling allowance.
fn scored(r: &Row, onset_t_s: f64) -> bool {
    r.t_s >= onset_t_s + SETTLE_AFTER_ONSET_S && r.truth_force_n >= LOADED_FORCE_N
}

/// Score a run (definitions on [`Score`]).
pub fn score(rows: &[Row]) -> Score {
    score_runs(&[rows])
}

/// Fraction of `errs` (each `(|error|, std)`) within `k` std; `None` if empty.
fn within(errs: &[(f64, Option<f64>)], k: f64) -> Option<f64> {
    (!errs.is_empty()).then(|| {
        errs.iter()
            .filter(|(e, s)| s.is_some_and(|s| *e <= k * s))
            .count() as f64
            / errs.len() as f64
    })
}

/// Score several runs (seeds, scenarios) as one: the percentiles and fractions pool every
/// scored period, the latency and settling are the worst, and the contacts are listed in order.
pub fn score_runs(runs: &[&[Row]]) -> Score {
    let mut errs_m = Vec::new();
    let mut std_errs: Vec<(f64, Option<f64>)> = Vec::new();
    let mut force_errs = Vec::new();
    let mut depth_errs_m = Vec::new();
    let mut scored_periods = 0usize;
    let mut contacts_true = 0usize;
    let mut detected = 0usize;
    let mut worst_latency: Option<f64> = Some(0.0);
    let mut worst_settle: Option<f64> = Some(0.0);
    let mut all_settled = true;
    let mut contacts = Vec::new();
    let mut free = 0usize;
    let mut flagged = 0usize;
    for rows in runs {
        let intervals = contact_intervals(rows);
        contacts_true += intervals.len();
        for &(s, e) in &intervals {
            let run = &rows[s..e];
            let t0 = run[0].t_s;
            let latency_s = run.iter().find(|r| r.in_contact).map(|r| r.t_s - t0);
            match latency_s {
                Some(l) => {
                    detected += 1;
                    worst_latency = worst_latency.map(|w| w.max(l));
                }
                None => worst_latency = None,
            }
            let mut contact_errs_m = Vec::new();
            let mut contact_std = Vec::new();
            let mut contact_force = Vec::new();
            let mut contact_depth_m = Vec::new();
            let mut estimates_m = Vec::new();
            for r in run.iter().filter(|r| scored(r, t0)) {
                scored_periods += 1;
                let force = r.force_magnitude_n.unwrap_or(r.force_n);
                contact_force.push((force - r.truth_force_n).abs() / r.truth_force_n * 100.0);
                if let (Some(x), Some(xt)) = (r.from_left_m, r.truth_from_left_m) {
                    contact_errs_m.push((x - xt).abs());
                    contact_std.push(((x - xt).abs(), r.std_m));
                    estimates_m.push(x);
                }
                if let (Some(a), Some(at)) = (r.object_depth_m, r.truth_object_depth_m) {
                    contact_depth_m.push((a - at).abs());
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
            match run.iter().rposition(bad) {
                None => {
                    // Never out of band: settled as soon as the first position is reported.
                    if let Some(r) = run.iter().find(|r| r.from_left_m.is_some()) {
                        worst_settle = worst_settle.map(|w| w.max(r.t_s - t0));
                    }
                }
                Some(k) if k + 1 < run.len() => {
                    let settle = run[k + 1].t_s - t0;
                    worst_settle = worst_settle.map(|w| w.max(settle));
                }
                Some(_) => {
                    all_settled = false;
                    worst_settle = None;
                }
            }
            let mut truths: Vec<f64> = run.iter().filter_map(|r| r.truth_from_left_m).collect();
            let mut depths: Vec<f64> = run.iter().filter_map(|r| r.truth_object_depth_m).collect();
            contact_errs_m.sort_by(f64::total_cmp);
            contacts.push(ContactScore {
                start_t_s: t0,
                end_t_s: run[run.len() - 1].t_s,
                true_from_left_m: median(&mut truths).unwrap_or(f64::NAN),
                est_from_left_m: median(&mut estimates_m),
                median_mm: percentile(&contact_errs_m, 0.5).map(|e| e * 1e3),
                p95_mm: percentile(&contact_errs_m, 0.95).map(|e| e * 1e3),
                latency_s,
                within_1std: within(&contact_std, 1.0),
                within_2std: within(&contact_std, 2.0),
                force_err_pct: median(&mut contact_force.clone()),
                true_depth_m: median(&mut depths),
                depth_median_mm: median(&mut contact_depth_m.clone()).map(|e| e * 1e3),
            });
            errs_m.extend(contact_errs_m);
            std_errs.extend(contact_std);
            force_errs.extend(contact_force);
            depth_errs_m.extend(contact_depth_m);
        }

        // False alarms outside contact, with a guard band after each release.
        let mut last_release_t = f64::NEG_INFINITY;
        let mut prev_truth = false;
        for r in rows.iter() {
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
    }
    if contacts_true == 0 {
        worst_latency = None;
        worst_settle = None;
    }

    errs_m.sort_by(f64::total_cmp);
    force_errs.sort_by(f64::total_cmp);
    depth_errs_m.sort_by(f64::total_cmp);
    Score {
        contacts_true,
        contacts_detected: detected,
        median_mm: percentile(&errs_m, 0.5).map(|e| e * 1e3),
        p95_mm: percentile(&errs_m, 0.95).map(|e| e * 1e3),
        coverage: (scored_periods > 0).then(|| errs_m.len() as f64 / scored_periods as f64),
        settling_s: worst_settle,
        all_settled: all_settled && contacts_true > 0,
        latency_s: worst_latency,
        false_frac: if free > 0 {
            flagged as f64 / free as f64
        } else {
            0.0
        },
        free_periods: free,
        within_1std: within(&std_errs, 1.0),
        within_2std: within(&std_errs, 2.0),
        force_err_pct: median(&mut force_errs.clone()),
        force_err_p95_pct: percentile(&force_errs, 0.95),
        depth_median_mm: median(&mut depth_errs_m.clone()).map(|e| e * 1e3),
        depth_p95_mm: percentile(&depth_errs_m, 0.95).map(|e| e * 1e3),
        depth_periods: depth_errs_m.len(),
        contacts,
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
            std_m: None,
            force_n: 0.0,
            ..Row::default()
        }
    }

    /// A loaded, settled period (truth in contact at 0.2 m, 10 N, half-depth 0.1 m) with an
    /// estimate at `x` of std `std`, force `f` and depth `depth`.
    fn scored_row(t_s: f64, x: Option<f64>, std: Option<f64>, f: f64, depth: Option<f64>) -> Row {
        Row {
            t_s,
            truth_in_contact: true,
            truth_from_left_m: Some(0.2),
            truth_force_n: 10.0,
            in_contact: true,
            from_left_m: x,
            std_m: std,
            force_n: f,
            force_magnitude_n: None,
            truth_object_depth_m: Some(0.1),
            object_depth_m: depth,
            object_depth_std_m: depth.map(|_| 0.05),
        }
    }

    /// One contact from 1 s: 500 ms unscored, then `rows` (one per ms), then free motion.
    fn contact_run(scored: impl Fn(usize) -> Row, n: usize) -> Vec<Row> {
        let mut rows: Vec<Row> = (0..1000)
            .map(|k| row(k as f64 * 1e-3, false, None))
            .collect();
        for k in 0..500 {
            // The settling allowance: wildly wrong, and not scored.
            rows.push(scored_row(
                1.0 + k as f64 * 1e-3,
                Some(0.9),
                Some(1e-6),
                99.0,
                Some(0.9),
            ));
        }
        for k in 0..n {
            let mut r = scored(k);
            r.t_s = 1.5 + k as f64 * 1e-3;
            rows.push(r);
        }
        let end = 1.5 + n as f64 * 1e-3;
        rows.extend((0..1000).map(|k| row(end + k as f64 * 1e-3, false, None)));
        rows
    }

    #[test]
    fn std_coverage_counts_errors_within_one_and_two_std() {
        // 100 scored periods, errors 0.05, 0.15, …, 9.95 mm with std 2 mm: 20 within 2 mm, 40
        // within 4 mm; then 20 periods with no std (never covered) and 30 without a
        // position (not scored for coverage at all).
        let rows = contact_run(
            |k| match k {
                0..100 => scored_row(
                    0.0,
                    Some(0.2 + (k as f64 + 0.5) * 1e-4),
                    Some(0.002),
                    10.0,
                    None,
                ),
                100..120 => scored_row(0.0, Some(0.2), None, 10.0, None),
                _ => scored_row(0.0, None, None, 10.0, None),
            },
            150,
        );
        let s = score(&rows);
        let w1 = s.within_1std.expect("coverage");
        let w2 = s.within_2std.expect("coverage");
        assert!((w1 - 20.0 / 120.0).abs() < 1e-9, "{w1}");
        assert!((w2 - 40.0 / 120.0).abs() < 1e-9, "{w2}");
        assert!((s.coverage.expect("coverage") - 120.0 / 150.0).abs() < 1e-9);
        let c = s.contacts[0];
        assert_eq!(
            (c.within_1std, c.within_2std),
            (s.within_1std, s.within_2std)
        );
        // An empty run has no coverage figure.
        assert_eq!(score(&[row(0.0, false, None)]).within_1std, None);
    }

    #[test]
    fn force_error_is_the_median_relative_error_over_loaded_periods() {
        // Truth 10 N. Estimates: 60 at 10.5 N (5 %), 40 at 8 N (20 %), and 1 period below the
        // loaded threshold (not scored) at 0 N.
        let mut rows = contact_run(
            |k| {
                scored_row(
                    0.0,
                    Some(0.2),
                    Some(0.01),
                    if k < 60 { 10.5 } else { 8.0 },
                    None,
                )
            },
            100,
        );
        let unloaded = rows
            .iter_mut()
            .rev()
            .find(|r| r.truth_in_contact)
            .expect("a row");
        unloaded.truth_force_n = 1.0;
        unloaded.force_n = 0.0;
        let s = score(&rows);
        assert!((s.force_err_pct.expect("force") - 5.0).abs() < 1e-9);
        assert!((s.force_err_p95_pct.expect("p95") - 20.0).abs() < 1e-9);
        assert!((s.contacts[0].force_err_pct.expect("force") - 5.0).abs() < 1e-9);
        // No estimate at all is a 100 % error, not a missing one.
        let none = contact_run(
            |_| Row {
                in_contact: false,
                from_left_m: None,
                force_n: 0.0,
                ..scored_row(0.0, None, None, 0.0, None)
            },
            50,
        );
        assert!((score(&none).force_err_pct.expect("force") - 100.0).abs() < 1e-9);
        // Where the estimate has a magnitude (the push plus the lateral part), that is scored.
        let with_magnitude = contact_run(
            |_| Row {
                force_magnitude_n: Some(10.2),
                ..scored_row(0.0, Some(0.2), Some(0.01), 9.0, None)
            },
            50,
        );
        assert!((score(&with_magnitude).force_err_pct.expect("force") - 2.0).abs() < 1e-9);
    }

    #[test]
    fn depth_error_is_scored_where_truth_and_estimate_both_have_one() {
        // Truth 0.1 m; 30 estimates at 0.12 m (20 mm), 20 at 0.095 m (5 mm), 50 without one.
        let rows = contact_run(
            |k| {
                let depth = match k {
                    0..30 => Some(0.12),
                    30..50 => Some(0.095),
                    _ => None,
                };
                scored_row(0.0, Some(0.2), Some(0.01), 10.0, depth)
            },
            100,
        );
        let s = score(&rows);
        assert_eq!(s.depth_periods, 50);
        assert!((s.depth_median_mm.expect("depth") - 20.0).abs() < 1e-6);
        assert!((s.depth_p95_mm.expect("p95") - 20.0).abs() < 1e-6);
        let c = s.contacts[0];
        assert!((c.true_depth_m.expect("true depth") - 0.1).abs() < 1e-12);
        // Without an estimate of it, there is no depth figure.
        let blind = contact_run(|_| scored_row(0.0, Some(0.2), Some(0.01), 10.0, None), 100);
        assert_eq!(score(&blind).depth_median_mm, None);
        assert_eq!(score(&blind).depth_periods, 0);
    }

    #[test]
    fn pooled_runs_pool_their_periods_and_keep_each_runs_release_guard() {
        let a = contact_run(
            |_| scored_row(0.0, Some(0.201), Some(0.002), 10.0, None),
            100,
        );
        let b = contact_run(
            |_| scored_row(0.0, Some(0.205), Some(0.003), 11.0, None),
            300,
        );
        let s = score_runs(&[&a, &b]);
        assert_eq!(s.contacts_true, 2);
        assert_eq!(s.contacts.len(), 2);
        // 100 errors of 1 mm (std 2 mm) and 300 of 5 mm (std 3 mm): the median is 5 mm, 1/4
        // within 1 std and all within 2.
        assert!((s.median_mm.expect("median") - 5.0).abs() < 1e-6);
        assert!((s.within_1std.expect("w1") - 0.25).abs() < 1e-9);
        assert!((s.within_2std.expect("w2") - 1.0).abs() < 1e-9);
        // Free periods: each run's own, with its own guard after its release.
        assert_eq!(
            s.free_periods,
            score(&a).free_periods + score(&b).free_periods
        );
        assert_eq!(score_runs(&[&a]), score(&a));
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
        let s = score(&rows);
        assert_eq!(s.contacts_true, 1);
        assert_eq!(s.contacts_detected, 1);
        assert!((s.latency_s.expect("latency") - 0.02).abs() < 1.5e-3);
        assert!((s.median_mm.expect("median") - 3.0).abs() < 1e-6);
        assert!((s.settling_s.expect("settles") - 0.3).abs() < 1.5e-3);
        // Free: [0,1) and [2.3,3): 1000 + 700 periods; flagged 100.
        assert_eq!(s.free_periods, 1700);
        assert!((s.false_frac - 100.0 / 1700.0).abs() < 1e-9);
        let c = s.contacts[0];
        assert!((c.true_from_left_m - 0.2).abs() < 1e-12);
        assert!((c.est_from_left_m.expect("estimate") - 0.203).abs() < 1e-12);
        assert!((c.start_t_s - 1.0).abs() < 1.5e-3 && (c.end_t_s - 2.0).abs() < 1.5e-3);
    }

    #[test]
    fn streams_are_joined_by_seq_modulo_2_pow_32() {
        let truth = |seq: u64, in_contact: bool| TruthMsg {
            seq,
            t_s: seq as f64 * 1e-3,
            in_contact,
            from_left_m: in_contact.then_some(0.1),
            force_n: 5.0,
            ..TruthMsg::default()
        };
        let est = |seq: u64| ContactMsg {
            seq,
            in_contact: true,
            from_left_m: Some(0.11),
            ..ContactMsg::default()
        };
        // The truth's wire counter wrapped; the estimate's unwrapped one did not.
        let t = [
            truth(u64::from(u32::MAX), true),
            truth(0, true),
            truth(1, false),
        ];
        let e = [est(u64::from(u32::MAX)), est(1 << 32)];
        let rows = join_by_seq(&t, &e);
        assert_eq!(rows.len(), 3);
        assert!(rows[0].in_contact && rows[1].in_contact);
        assert!(!rows[2].in_contact, "no estimate for seq 1");
        assert_eq!(rows[1].from_left_m, Some(0.11));
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&mut []), None);
    }
}
