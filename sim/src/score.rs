//! Scoring contact estimates against the simulator's ground truth: the one scorer that the
//! accuracy benchmark, the tests and the demo's final table share.
//!
//! The input is a sequence of [`Row`]s, one per sample period: the truth at that period beside
//! the newest estimate ([`ContactMsg`]) for it. [`score`] turns them into a [`Score`]; its
//! per-contact breakdown ([`ContactScore`]) is what the demo prints. [`join_by_seq`] builds the
//! rows from two streams received separately (truth and contact, matched by sample sequence
//! number), as the demo receives them over Zenoh.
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
    /// Truth: push force, N.
    pub truth_force_n: f64,
    /// Estimate: gate closed.
    pub in_contact: bool,
    /// Estimate: contact point from the left wheel, m.
    pub from_left_m: Option<f64>,
    /// Estimate: its standard error, m.
    pub std_m: Option<f64>,
    /// Estimate: force, N.
    pub force_n: f64,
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
    let intervals = contact_intervals(rows);
    let mut errs_m = Vec::new();
    let mut scored_periods = 0usize;
    let mut detected = 0usize;
    let mut worst_latency: Option<f64> = Some(0.0);
    let mut worst_settle: Option<f64> = Some(0.0);
    let mut all_settled = true;
    let mut contacts = Vec::with_capacity(intervals.len());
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
        let mut estimates_m = Vec::new();
        for r in run.iter().filter(|r| scored(r, t0)) {
            scored_periods += 1;
            if let (Some(x), Some(xt)) = (r.from_left_m, r.truth_from_left_m) {
                contact_errs_m.push((x - xt).abs());
                estimates_m.push(x);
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
        contact_errs_m.sort_by(f64::total_cmp);
        contacts.push(ContactScore {
            start_t_s: t0,
            end_t_s: run[run.len() - 1].t_s,
            true_from_left_m: median(&mut truths).unwrap_or(f64::NAN),
            est_from_left_m: median(&mut estimates_m),
            median_mm: percentile(&contact_errs_m, 0.5).map(|e| e * 1e3),
            p95_mm: percentile(&contact_errs_m, 0.95).map(|e| e * 1e3),
            latency_s,
        });
        errs_m.extend(contact_errs_m);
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
        median_mm: percentile(&errs_m, 0.5).map(|e| e * 1e3),
        p95_mm: percentile(&errs_m, 0.95).map(|e| e * 1e3),
        coverage: (scored_periods > 0).then(|| errs_m.len() as f64 / scored_periods as f64),
        settling_s: worst_settle,
        all_settled: all_settled && !intervals.is_empty(),
        latency_s: worst_latency,
        false_frac: if free > 0 {
            flagged as f64 / free as f64
        } else {
            0.0
        },
        free_periods: free,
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
