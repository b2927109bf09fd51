//! Accuracy benchmark: every simulator scenario through every pipeline, scored against truth.
//!
//! `cargo bench -p cpe-tests --bench accuracy`. Prints a table (median / p95 error of
//! `from_left_m` past settling, settling time, detection latency, false-alarm fraction; the
//! definitions are on `cpe_sim::score::Score`) and ends with one JSON line holding the same
//! figures and a pass/fail per target. Seeds: `CPE_BENCH_SEEDS` (comma-separated, default `1`);
//! with several seeds the figures are pooled as the worst per scenario.
//!
//! Every scenario whose robot has a calibration run (`ScenarioEntry::calibration`) is scored a
//! second time through the default pipeline, with the config that `cpe-estimator calibrate`
//! finds on that run (same seed); both figures are printed side by side (`calibrated` in the
//! JSON).

use cpe_estimator::core::PipelineKind;
use cpe_sim::score::Score;
use cpe_tests::offline::{calibrated_config, run_pipelines, score};
use serde_json::json;

fn group(name: &str) -> &'static str {
    match name {
        "arc_1m" | "arc_2m" | "s_curve" | "demo" | "realistic" => "curve",
        "coarse_encoder" => "coarse",
        "free_motion" => "free",
        _ => "straight",
    }
}

fn fmt_opt(v: Option<f64>, scale: f64, prec: usize, none: &str) -> String {
    v.map_or_else(|| none.to_owned(), |x| format!("{:.*}", prec, x * scale))
}

fn worse(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.max(y)),
        _ => None,
    }
}

fn main() -> anyhow::Result<()> {
    let seeds: Vec<u64> = std::env::var("CPE_BENCH_SEEDS")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .filter(|v: &Vec<u64>| !v.is_empty())
        .unwrap_or_else(|| vec![1]);
    let only: Option<String> = std::env::var("CPE_BENCH_SCENARIO").ok();
    let started = std::time::Instant::now();
    let mut results: Vec<(String, PipelineKind, Score)> = Vec::new();
    // (scenario, seed, nominal, calibrated) for the default pipeline.
    let mut calibrated: Vec<(String, u64, Score, Score)> = Vec::new();
    let mut cal_cache: std::collections::HashMap<
        (&'static str, u64),
        cpe_protocol::config::RobotConfig,
    > = std::collections::HashMap::new();
    for name in cpe_sim::scenario_names() {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let mut per: Vec<Option<Score>> = vec![None; PipelineKind::ALL.len()];
        for &seed in &seeds {
            let runs = run_pipelines(name, seed, &PipelineKind::ALL, |_| {})?;
            if let Some(cal) = cpe_sim::scenario::Scenario::entry(name).and_then(|e| e.calibration)
            {
                let cfg = match cal_cache.get(&(cal, seed)) {
                    Some(c) => c.clone(),
                    None => {
                        let c = calibrated_config(name, seed)?
                            .unwrap_or_else(|| unreachable!("the entry has a calibration run"));
                        cal_cache.insert((cal, seed), c.clone());
                        c
                    }
                };
                let def = PipelineKind::ALL
                    .iter()
                    .position(|&p| p == PipelineKind::DEFAULT)
                    .unwrap_or_default();
                let c = run_pipelines(name, seed, &[PipelineKind::DEFAULT], |c| *c = cfg.clone())?;
                calibrated.push((name.to_owned(), seed, score(&runs[def]), score(&c[0])));
            }
            for (i, run) in runs.iter().enumerate() {
                let s = score(run);
                per[i] = Some(match per[i].take() {
                    None => s,
                    Some(p) => Score {
                        median_mm: worse(p.median_mm, s.median_mm),
                        p95_mm: worse(p.p95_mm, s.p95_mm),
                        coverage: worse(p.coverage.map(|c| -c), s.coverage.map(|c| -c)).map(|c| -c),
                        settling_s: worse(p.settling_s, s.settling_s),
                        all_settled: p.all_settled && s.all_settled,
                        latency_s: worse(p.latency_s, s.latency_s),
                        false_frac: p.false_frac.max(s.false_frac),
                        contacts_true: p.contacts_true + s.contacts_true,
                        contacts_detected: p.contacts_detected + s.contacts_detected,
                        free_periods: p.free_periods + s.free_periods,
                        within_1std: worse(p.within_1std.map(|c| -c), s.within_1std.map(|c| -c))
                            .map(|c| -c),
                        within_2std: worse(p.within_2std.map(|c| -c), s.within_2std.map(|c| -c))
                            .map(|c| -c),
                        force_err_pct: worse(p.force_err_pct, s.force_err_pct),
                        force_err_p95_pct: worse(p.force_err_p95_pct, s.force_err_p95_pct),
                        depth_median_mm: worse(p.depth_median_mm, s.depth_median_mm),
                        depth_p95_mm: worse(p.depth_p95_mm, s.depth_p95_mm),
                        depth_periods: p.depth_periods + s.depth_periods,
                        contacts: [p.contacts, s.contacts].concat(),
                    },
                });
            }
        }
        for (i, s) in per.into_iter().enumerate() {
            if let Some(s) = s {
                results.push((name.to_owned(), PipelineKind::ALL[i], s));
            }
        }
    }

    println!(
        "{:<16} {:<8} {:>9} {:>9} {:>9} {:>10} {:>11} {:>9} {:>8}",
        "scenario",
        "pipeline",
        "median_mm",
        "p95_mm",
        "coverage",
        "settling_s",
        "latency_ms",
        "false_%",
        "contacts"
    );
    for (name, p, s) in &results {
        let settle = if s.contacts_true == 0 {
            "-".to_owned()
        } else {
            fmt_opt(s.settling_s, 1.0, 2, "never")
        };
        let latency = if s.contacts_true == 0 {
            "-".to_owned()
        } else {
            fmt_opt(s.latency_s, 1e3, 0, "missed")
        };
        println!(
            "{:<16} {:<8} {:>9} {:>9} {:>9} {:>10} {:>11} {:>9.3} {:>4}/{:<3}",
            name,
            p.name(),
            fmt_opt(s.median_mm, 1.0, 1, "-"),
            fmt_opt(s.p95_mm, 1.0, 1, "-"),
            fmt_opt(s.coverage, 100.0, 1, "-"),
            settle,
            latency,
            s.false_frac * 100.0,
            s.contacts_detected,
            s.contacts_true,
        );
    }

    println!();
    println!(
        "{:<22} {:>5} {:>13} {:>13} {:>13} {:>13} {:>12} {:>12}",
        "nominal vs calibrated",
        "seed",
        "median_mm",
        "cal_median_mm",
        "p95_mm",
        "cal_p95_mm",
        "force_err_%",
        "cal_force_%"
    );
    for (name, seed, n, c) in &calibrated {
        println!(
            "{:<22} {:>5} {:>13} {:>13} {:>13} {:>13} {:>12} {:>12}",
            name,
            seed,
            fmt_opt(n.median_mm, 1.0, 2, "-"),
            fmt_opt(c.median_mm, 1.0, 2, "-"),
            fmt_opt(n.p95_mm, 1.0, 2, "-"),
            fmt_opt(c.p95_mm, 1.0, 2, "-"),
            fmt_opt(n.force_err_pct, 1.0, 2, "-"),
            fmt_opt(c.force_err_pct, 1.0, 2, "-"),
        );
    }
    let calibrated_json: Vec<_> = calibrated
        .iter()
        .map(|(name, seed, n, c)| {
            json!({
                "scenario": name, "seed": seed, "pipeline": PipelineKind::DEFAULT.name(),
                "nominal": {"median_mm": n.median_mm, "p95_mm": n.p95_mm, "force_err_pct": n.force_err_pct},
                "calibrated": {"median_mm": c.median_mm, "p95_mm": c.p95_mm, "force_err_pct": c.force_err_pct},
            })
        })
        .collect();

    // Targets, for the default pipeline.
    let def = PipelineKind::DEFAULT;
    let of = |p: PipelineKind| results.iter().filter(move |(_, q, _)| *q == p);
    let max_median = |g: &str| {
        of(def)
            .filter(|(n, _, s)| group(n) == g && s.contacts_true > 0)
            .map(|(_, _, s)| s.median_mm.unwrap_or(f64::INFINITY))
            .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))))
    };
    let straight = max_median("straight");
    let curve = max_median("curve");
    let coarse = max_median("coarse");
    let latency = of(def)
        .filter(|(_, _, s)| s.contacts_true > 0)
        .map(|(_, _, s)| s.latency_s.unwrap_or(f64::INFINITY))
        .fold(0.0f64, f64::max);
    let false_frac = of(def).map(|(_, _, s)| s.false_frac).fold(0.0f64, f64::max);
    let beats_paper: Vec<(String, bool)> = of(def)
        .filter(|(_, _, s)| s.contacts_true > 0)
        .map(|(n, _, s)| {
            let paper = results
                .iter()
                .find(|(m, q, _)| m == n && *q == PipelineKind::Paper)
                .and_then(|(_, _, p)| p.median_mm)
                .unwrap_or(f64::INFINITY);
            (n.clone(), s.median_mm.unwrap_or(f64::INFINITY) < paper)
        })
        .collect();
    let pass = |v: Option<f64>, t: f64| v.is_some_and(|x| x <= t);
    let targets = json!({
        "straight_median_le_5mm": {"value_mm": straight, "pass": pass(straight, 5.0)},
        "curve_median_le_15mm": {"value_mm": curve, "pass": pass(curve, 15.0)},
        "coarse_median_le_15mm": {"value_mm": coarse, "pass": pass(coarse, 15.0)},
        "latency_le_60ms": {"value_ms": latency * 1e3, "pass": latency <= 0.060},
        "false_alarms_zero": {"value_frac": false_frac, "pass": false_frac == 0.0},
        "beats_paper_everywhere": {
            "pass": beats_paper.iter().all(|(_, b)| *b),
            "failed": beats_paper.iter().filter(|(_, b)| !*b).map(|(n, _)| n.clone()).collect::<Vec<_>>(),
        },
    });
    println!();
    println!(
        "default pipeline: {def}; seeds {seeds:?}; {:.1} s",
        started.elapsed().as_secs_f64()
    );
    for (k, v) in targets.as_object().into_iter().flatten() {
        println!(
            "  {k:<24} {}",
            if v["pass"].as_bool() == Some(true) {
                "PASS"
            } else {
                "FAIL"
            }
        );
    }
    let table: Vec<_> = results
        .iter()
        .map(|(n, p, s)| {
            json!({
                "scenario": n, "pipeline": p.name(), "median_mm": s.median_mm, "p95_mm": s.p95_mm,
                "coverage": s.coverage, "settling_s": s.settling_s, "all_settled": s.all_settled,
                "latency_ms": s.latency_s.map(|l| l * 1e3), "false_frac": s.false_frac,
                "contacts_true": s.contacts_true, "contacts_detected": s.contacts_detected,
            })
        })
        .collect();
    println!(
        "{}",
        json!({"bench": "accuracy", "default_pipeline": def.name(), "seeds": seeds, "results": table, "calibrated": calibrated_json, "targets": targets})
    );
    Ok(())
}
