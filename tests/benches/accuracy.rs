//! Accuracy benchmark: the simulator's scenarios through every pipeline, scored against truth.
//!
//! `cargo bench -p cpe-tests --bench accuracy`. `CPE_BENCH_SET` picks the set(s):
//! `validation` (the default: the registry's scored set, `ScenarioSet::Validation`, on
//! `VALIDATION_SEEDS` 101–103, pooled over the seeds; looked at after each choice, never to make
//! one), `held_out` (the generated held-out set, `cpe_sim::scenario::generated::held_out`, each
//! draw on its own seed: score it once per release, never to choose a model), `tuning` (the
//! tuning set on seed 1, what a developer tunes on), `all` (the three), or a comma-separated
//! list. `CPE_BENCH_SCENARIO=<name or id>` keeps one scenario; `CPE_BENCH_SEEDS=a,b` overrides the
//! seeds of the registered sets.
//!
//! Prints a table (median / p95 error of `from_left_m` past settling, the fraction of errors
//! within ±1 / ±2 `std_m`, the median force error, detection latency, false-alarm fraction; the
//! definitions are on `cpe_sim::score::Score`), the targets of the default pipeline, and ends
//! with one JSON line holding the same figures and a pass/fail per target.
//!
//! `CPE_BENCH_KNOWN_BOX=MU` scores what a lab gets that knows its boxes: every run's config is
//! told the scenario's true box depth (`object_depth_m`, σ 10 mm) and `object_floor_mu` = MU
//! (a guess; the boxes' own μ is 0.3–0.5). `CPE_BENCH_KNOWN_BOX_STD_M` sets the depth's σ
//! instead (e.g. 0.1: the true depth as the prior's mean, with the default spread). A scenario
//! whose boxes differ in depth keeps the prior (stderr says so). `CPE_BENCH_KNOWN_BUMPER=SIGMA`
//! also tells it the scenario's true bumper friction (`bumper_friction`, with
//! `bumper_friction_std` = SIGMA): a lab that has measured its bumper.
//! `CPE_BENCH_DEPTH_STD_M=SIGMA` widens (or narrows) the depth prior of every run that is not
//! told its box: `object_depth_std_m` = SIGMA, its mean `object_depth_m` unchanged (a lab
//! whose boxes may be deeper than the default prior allows).
//!
//! Every scenario whose robot has a calibration run is scored a second time through the default
//! pipeline with the config that `cpe-estimator calibrate` finds on that robot's calibration
//! run and centred push (a registered scenario: the same seed; a generated one: once per robot,
//! on `generated::CALIBRATION_SEED`): the `cal_*` columns, `calibrated` in the JSON, and the
//! targets that the issue sets "after calibrate".

use cpe_estimator::core::PipelineKind;
use cpe_protocol::config::RobotConfig;
use cpe_sim::scenario::{ScenarioKind, ScenarioSet};
use cpe_sim::score::{score_runs, Row, Score};
use cpe_tests::offline::{calibrate, fmt_opt, run_scenario_value};
use cpe_tools::cases::{self, set_name, Case};
use serde_json::json;
use std::collections::HashMap;

struct Scored {
    name: String,
    set: ScenarioSet,
    kind: ScenarioKind,
    pipeline: PipelineKind,
    score: Score,
    rows: Vec<Vec<Row>>,
    /// The default pipeline with the calibrated config (default pipeline only).
    calibrated: Option<Score>,
}

fn main() -> anyhow::Result<()> {
    let set = std::env::var("CPE_BENCH_SET").unwrap_or_else(|_| "validation".into());
    let sets = cases::parse_sets(&set).map_err(|e| anyhow::anyhow!("CPE_BENCH_SET: {e}"))?;
    let seeds: Option<Vec<u64>> = match std::env::var("CPE_BENCH_SEEDS") {
        Ok(v) => Some(
            v.split(',')
                .map(|x| {
                    x.trim().parse().map_err(|_| {
                        anyhow::anyhow!("CPE_BENCH_SEEDS: comma-separated seeds, not {x:?}")
                    })
                })
                .collect::<anyhow::Result<_>>()?,
        ),
        Err(_) => None,
    };
    let known_box_mu = positive_env("CPE_BENCH_KNOWN_BOX", "a floor friction coefficient > 0")?;
    let known_box_std_m =
        positive_env("CPE_BENCH_KNOWN_BOX_STD_M", "a depth σ > 0 in m")?.unwrap_or(0.01);
    let known_bumper_std = positive_env("CPE_BENCH_KNOWN_BUMPER", "a bumper-friction σ > 0")?;
    let depth_std_m = positive_env("CPE_BENCH_DEPTH_STD_M", "a depth σ > 0 in m")?;
    let only: Option<String> = std::env::var("CPE_BENCH_SCENARIO").ok();
    let mut all_cases: Vec<Case> = sets
        .iter()
        .flat_map(|&s| cases::of_set(s, seeds.as_deref()))
        .collect();
    if let Some(o) = only.as_deref() {
        if !all_cases.iter().any(|c| c.id == o) {
            let names: Vec<&str> = all_cases.iter().map(|c| c.id.as_str()).collect();
            anyhow::bail!(
                "CPE_BENCH_SCENARIO: no scenario {o:?} in CPE_BENCH_SET={set}; there are: {}",
                names.join(", ")
            );
        }
        all_cases.retain(|c| c.id == o);
    }
    let started = std::time::Instant::now();
    let mut results: Vec<Scored> = Vec::new();
    let mut cal_cache: HashMap<(&'static str, u64), RobotConfig> = HashMap::new();
    // Every calibrated run's rows, for the pooled coverage with calibrated configs.
    let mut cal_pooled_rows: Vec<Vec<Row>> = Vec::new();
    for case in &all_cases {
        let mut per: Vec<Vec<Vec<Row>>> = vec![Vec::new(); PipelineKind::ALL.len()];
        let mut cal_rows: Vec<Vec<Row>> = Vec::new();
        // The known box, if asked for: the scenario's one box depth (its build has no seed).
        let mut known_depth_m: Option<f64> = None;
        let bumper_mu = case.scenario.contact.bumper_friction;
        if known_box_mu.is_some() && !case.scenario.objects.is_empty() {
            known_depth_m = case.box_depth_m();
            if known_depth_m.is_none() {
                eprintln!(
                    "accuracy: {}: its boxes differ in depth; the prior is kept",
                    case.id
                );
            }
        }
        let tell = |c: &mut RobotConfig| {
            if let Some(std) = depth_std_m {
                c.estimator.object_depth_std_m = std;
            }
            if let Some(a) = known_depth_m {
                c.estimator.object_depth_m = a;
                c.estimator.object_depth_std_m = known_box_std_m;
                c.estimator.object_floor_mu = known_box_mu;
            }
            if let Some(std) = known_bumper_std {
                c.estimator.bumper_friction = Some(bumper_mu);
                c.estimator.bumper_friction_std = std;
            }
        };
        for &seed in &case.seeds {
            let runs = run_scenario_value(case.scenario.clone(), seed, &PipelineKind::ALL, tell);
            for (i, run) in runs.into_iter().enumerate() {
                per[i].push(run.rows);
            }
            if let Some(cal) = case.calibration {
                let cal_seed = case.calibration_seed_for(seed);
                let cfg = match cal_cache.get(&(cal, cal_seed)) {
                    Some(c) => c.clone(),
                    None => {
                        let c = calibrate(cal, cal_seed)?.config;
                        cal_cache.insert((cal, cal_seed), c.clone());
                        c
                    }
                };
                let mut c = run_scenario_value(
                    case.scenario.clone(),
                    seed,
                    &[PipelineKind::DEFAULT],
                    |c| {
                        *c = cfg.clone();
                        tell(c);
                    },
                );
                cal_rows.push(c.remove(0).rows);
            }
        }
        let cal_score = (!cal_rows.is_empty()).then(|| {
            let refs: Vec<&[Row]> = cal_rows.iter().map(Vec::as_slice).collect();
            score_runs(&refs)
        });
        cal_pooled_rows.extend(cal_rows);
        for (i, rows) in per.into_iter().enumerate() {
            let refs: Vec<&[Row]> = rows.iter().map(Vec::as_slice).collect();
            let pipeline = PipelineKind::ALL[i];
            results.push(Scored {
                name: case.id.clone(),
                set: case.set,
                kind: case.kind,
                pipeline,
                score: score_runs(&refs),
                rows,
                calibrated: cal_score
                    .clone()
                    .filter(|_| pipeline == PipelineKind::DEFAULT),
            });
        }
        eprintln!(
            "accuracy: {} done ({:.0} s)",
            case.id,
            started.elapsed().as_secs_f64()
        );
    }

    println!(
        "{:<22} {:<10} {:<8} {:>9} {:>7} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>6} {:>6} {:>6}",
        "scenario",
        "set",
        "pipeline",
        "median_mm",
        "p95_mm",
        "±1σ_%",
        "±2σ_%",
        "force_%",
        "lat_ms",
        "false_%",
        "contacts",
        "cal_med",
        "cal_p95",
        "cal_f%",
        "cal±1σ",
        "cal±2σ"
    );
    for r in &results {
        let s = &r.score;
        let latency = if s.contacts_true == 0 {
            "-".to_owned()
        } else {
            fmt_opt(s.latency_s, 1e3, 0, "missed")
        };
        println!(
            "{:<22} {:<10} {:<8} {:>9} {:>7} {:>6} {:>6} {:>8} {:>8} {:>8.3} {:>4}/{:<3} {:>7} {:>7} {:>6} {:>6} {:>6}",
            r.name,
            set_name(r.set),
            r.pipeline.name(),
            fmt_opt(s.median_mm, 1.0, 1, "-"),
            fmt_opt(s.p95_mm, 1.0, 1, "-"),
            fmt_opt(s.within_1std, 100.0, 0, "-"),
            fmt_opt(s.within_2std, 100.0, 0, "-"),
            fmt_opt(s.force_err_pct, 1.0, 1, "-"),
            latency,
            s.false_frac * 100.0,
            s.contacts_detected,
            s.contacts_true,
            fmt_opt(r.calibrated.as_ref().and_then(|c| c.median_mm), 1.0, 1, "-"),
            fmt_opt(r.calibrated.as_ref().and_then(|c| c.p95_mm), 1.0, 1, "-"),
            fmt_opt(r.calibrated.as_ref().and_then(|c| c.force_err_pct), 1.0, 1, "-"),
            fmt_opt(r.calibrated.as_ref().and_then(|c| c.within_1std), 100.0, 0, "-"),
            fmt_opt(r.calibrated.as_ref().and_then(|c| c.within_2std), 100.0, 0, "-"),
        );
    }

    // Targets, for the default pipeline, on the scored set(s).
    let def = PipelineKind::DEFAULT;
    let of = |kinds: &[ScenarioKind]| -> Vec<&Scored> {
        results
            .iter()
            .filter(|r| r.pipeline == def && kinds.contains(&r.kind))
            .collect()
    };
    let worst = |rs: &[&Scored], f: fn(&Score) -> Option<f64>| -> Option<f64> {
        rs.iter()
            .filter(|r| r.score.contacts_true > 0)
            .map(|r| f(&r.score).unwrap_or(f64::INFINITY))
            .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))))
    };
    let straight = of(&[ScenarioKind::Straight]);
    let curves = of(&[ScenarioKind::Arc, ScenarioKind::SCurve]);
    let slide = of(&[ScenarioKind::Slide, ScenarioKind::Creep]);
    let kt = of(&[ScenarioKind::TorqueConstant]);
    let field_s = of(&[ScenarioKind::FieldStraight]);
    let field_c = of(&[ScenarioKind::FieldCurve]);
    let all_def: Vec<&Scored> = results.iter().filter(|r| r.pipeline == def).collect();
    let pooled = {
        let refs: Vec<&[Row]> = all_def
            .iter()
            .flat_map(|r| r.rows.iter().map(Vec::as_slice))
            .collect();
        score_runs(&refs)
    };
    let cal_pooled = {
        let refs: Vec<&[Row]> = cal_pooled_rows.iter().map(Vec::as_slice).collect();
        score_runs(&refs)
    };
    let latency = worst(&all_def, |s| s.latency_s);
    let false_frac = all_def
        .iter()
        .map(|r| r.score.false_frac)
        .fold(0.0f64, f64::max);
    // The same worst-case over the calibrated scores; a scenario without one counts as missing.
    let worst_cal = |rs: &[&Scored], f: fn(&Score) -> Option<f64>| -> Option<f64> {
        rs.iter()
            .filter(|r| r.score.contacts_true > 0)
            .map(|r| r.calibrated.as_ref().and_then(f).unwrap_or(f64::INFINITY))
            .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))))
    };
    let field = of(&[ScenarioKind::FieldStraight, ScenarioKind::FieldCurve]);
    let median = |s: &Score| s.median_mm;
    let p95 = |s: &Score| s.p95_mm;
    let le = |v: Option<f64>, t: f64| json!({"value": v, "target": t, "pass": v.is_some_and(|x| x <= t)});
    let (c1, c2) = (pooled.within_1std, pooled.within_2std);
    let targets = json!({
        "straight_median_le_2mm": le(worst(&straight, median), 2.0),
        "curves_median_le_10mm": le(worst(&curves, median), 10.0),
        "curves_p95_le_20mm": le(worst(&curves, p95), 20.0),
        "slide_median_le_10mm": le(worst(&slide, median), 10.0),
        "kt_nominal_median_le_2mm": le(worst(&kt, median), 2.0),
        "field_straight_nominal_median_le_2mm": le(worst(&field_s, median), 2.0),
        "field_curve_nominal_median_le_12mm": le(worst(&field_c, median), 12.0),
        "kt_calibrated_median_le_2mm": le(worst_cal(&kt, median), 2.0),
        "field_straight_calibrated_median_le_2mm": le(worst_cal(&field_s, median), 2.0),
        "field_curve_calibrated_median_le_12mm": le(worst_cal(&field_c, median), 12.0),
        "field_calibrated_force_err_le_3pct": le(worst_cal(&field, |s| s.force_err_pct), 3.0),
        "coverage_1std_55_to_80pct": {"value": c1, "pass": c1.is_some_and(|c| (0.55..=0.80).contains(&c))},
        "coverage_2std_ge_90pct": {"value": c2, "pass": c2.is_some_and(|c| c >= 0.90)},
        "latency_le_60ms": {"value_ms": latency.map(|l| l * 1e3), "pass": latency.is_some_and(|l| l <= 0.060)},
        "false_alarms_zero": {"value_frac": false_frac, "pass": false_frac == 0.0},
    });
    println!();
    println!(
        "default pipeline: {def}; set {set}{}; {:.1} s; pooled: median {} mm, p95 {} mm, ±1σ {} %, ±2σ {} %",
        known_box_mu.map_or(String::new(), |mu| format!(
            "; boxes known (their depth ± {known_box_std_m} m, object_floor_mu {mu})"
        )) + &known_bumper_std.map_or(String::new(), |std| format!(
            "; bumper friction known (± {std})"
        )) + &depth_std_m.map_or(String::new(), |std| format!(
            "; depth prior σ {std} m"
        )),
        started.elapsed().as_secs_f64(),
        fmt_opt(pooled.median_mm, 1.0, 1, "-"),
        fmt_opt(pooled.p95_mm, 1.0, 1, "-"),
        fmt_opt(c1, 100.0, 0, "-"),
        fmt_opt(c2, 100.0, 0, "-"),
    );
    println!(
        "  with the calibrated configs ({} runs of scenarios with a calibration run): median {} mm, \
         p95 {} mm, ±1σ {} %, ±2σ {} %",
        cal_pooled_rows.len(),
        fmt_opt(cal_pooled.median_mm, 1.0, 1, "-"),
        fmt_opt(cal_pooled.p95_mm, 1.0, 1, "-"),
        fmt_opt(cal_pooled.within_1std, 100.0, 0, "-"),
        fmt_opt(cal_pooled.within_2std, 100.0, 0, "-"),
    );
    for (k, v) in targets.as_object().into_iter().flatten() {
        println!(
            "  {k:<38} {}",
            if v["pass"].as_bool() == Some(true) {
                "PASS"
            } else {
                "FAIL"
            }
        );
    }
    let table: Vec<_> = results
        .iter()
        .map(|r| {
            let s = &r.score;
            json!({
                "scenario": r.name, "set": r.set, "kind": r.kind, "pipeline": r.pipeline.name(),
                "median_mm": s.median_mm, "p95_mm": s.p95_mm, "coverage": s.coverage,
                "within_1std": s.within_1std, "within_2std": s.within_2std,
                "force_err_pct": s.force_err_pct, "depth_median_mm": s.depth_median_mm,
                "settling_s": s.settling_s, "all_settled": s.all_settled,
                "latency_ms": s.latency_s.map(|l| l * 1e3), "false_frac": s.false_frac,
                "contacts_true": s.contacts_true, "contacts_detected": s.contacts_detected,
                "calibrated": r.calibrated.as_ref().map(|c| json!({
                    "median_mm": c.median_mm, "p95_mm": c.p95_mm, "force_err_pct": c.force_err_pct,
                    "within_1std": c.within_1std, "within_2std": c.within_2std,
                })),
            })
        })
        .collect();
    println!(
        "{}",
        json!({"bench": "accuracy", "default_pipeline": def.name(), "set": set, "known_box_mu": known_box_mu, "known_box_std_m": known_box_mu.map(|_| known_box_std_m), "known_bumper_std": known_bumper_std, "depth_std_m": depth_std_m, "results": table, "targets": targets,
            "pooled": {"within_1std": c1, "within_2std": c2, "median_mm": pooled.median_mm, "p95_mm": pooled.p95_mm},
            "calibrated_pooled": {"runs": cal_pooled_rows.len(), "within_1std": cal_pooled.within_1std, "within_2std": cal_pooled.within_2std, "median_mm": cal_pooled.median_mm, "p95_mm": cal_pooled.p95_mm}})
    );
    Ok(())
}

/// The environment variable `name` as a finite number > 0 (`None` if unset); `what` names it in
/// the error.
fn positive_env(name: &str, what: &str) -> anyhow::Result<Option<f64>> {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse()
            .ok()
            .filter(|x: &f64| *x > 0.0 && x.is_finite())
            .map(Some)
            .ok_or_else(|| anyhow::anyhow!("{name}: {what}, not {v:?}")),
        Err(_) => Ok(None),
    }
}
