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
//! definitions are on `cpe_sim::score::Score`), and per set the generated table and the targets
//! of the default pipeline (each judged on its kinds' runs pooled). Each curve (arc, S-curve,
//! field curve, corner) is also run told its box's depth ± 10 mm: the hinted figures.
//!
//! It writes `docs/accuracy/results.json` (`cpe_tools::accuracy::Results`: per set scored, the
//! commit, the date, the seeds and every figure; the sets it did not score are kept) and splices
//! the table rendered from that whole file into `README.md` and `docs/accuracy.md` between their
//! generated markers. A variant run (`CPE_BENCH_SCENARIO`, `CPE_BENCH_SEEDS`, `CPE_BENCH_KNOWN_*`,
//! `CPE_BENCH_DEPTH_STD_M`) or `CPE_BENCH_WRITE=0` writes nothing.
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
use cpe_tools::accuracy;
use cpe_tools::cases::{self, set_name, Case};
use std::collections::HashMap;

struct Scored {
    name: String,
    about: String,
    seeds: Vec<u64>,
    set: ScenarioSet,
    kind: ScenarioKind,
    pipeline: PipelineKind,
    score: Score,
    rows: Vec<Vec<Row>>,
    /// The default pipeline with the calibrated config (default pipeline only).
    calibrated: Option<Score>,
    cal_rows: Vec<Vec<Row>>,
    /// The default pipeline told the box's depth ± 10 mm (curves, default pipeline only).
    hinted: Option<Score>,
    hinted_rows: Vec<Vec<Row>>,
}

/// The kinds whose depth matters: a told depth is scored on them (`hinted`).
const CURVES: [ScenarioKind; 4] = [
    ScenarioKind::Arc,
    ScenarioKind::SCurve,
    ScenarioKind::FieldCurve,
    ScenarioKind::Corner,
];
/// The σ of a hinted depth, m.
const HINT_STD_M: f64 = 0.01;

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
    for case in &all_cases {
        let mut per: Vec<Vec<Vec<Row>>> = vec![Vec::new(); PipelineKind::ALL.len()];
        let mut cal_rows: Vec<Vec<Row>> = Vec::new();
        let mut hinted_rows: Vec<Vec<Row>> = Vec::new();
        // The told-depth run of a curve (not when every run is told its box anyway).
        let hint_depth_m = (known_box_mu.is_none() && CURVES.contains(&case.kind))
            .then(|| case.box_depth_m())
            .flatten();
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
            if let Some(a) = hint_depth_m {
                let mut h = run_scenario_value(
                    case.scenario.clone(),
                    seed,
                    &[PipelineKind::DEFAULT],
                    |c| {
                        tell(c);
                        c.estimator.object_depth_m = a;
                        c.estimator.object_depth_std_m = HINT_STD_M;
                    },
                );
                hinted_rows.push(h.remove(0).rows);
            }
        }
        let pool = |rows: &[Vec<Row>]| {
            (!rows.is_empty()).then(|| {
                let refs: Vec<&[Row]> = rows.iter().map(Vec::as_slice).collect();
                score_runs(&refs)
            })
        };
        let cal_score = pool(&cal_rows);
        let hinted_score = pool(&hinted_rows);
        for (i, rows) in per.into_iter().enumerate() {
            let refs: Vec<&[Row]> = rows.iter().map(Vec::as_slice).collect();
            let pipeline = PipelineKind::ALL[i];
            let def = pipeline == PipelineKind::DEFAULT;
            results.push(Scored {
                name: case.id.clone(),
                about: case.about.clone(),
                seeds: case.seeds.clone(),
                set: case.set,
                kind: case.kind,
                pipeline,
                score: score_runs(&refs),
                rows,
                calibrated: cal_score.clone().filter(|_| def),
                cal_rows: if def { cal_rows.clone() } else { Vec::new() },
                hinted: hinted_score.clone().filter(|_| def),
                hinted_rows: if def { hinted_rows.clone() } else { Vec::new() },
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

    // Per set: the default pipeline's pooled figures and targets, into the results file.
    let def = PipelineKind::DEFAULT;
    let variant = only.is_some()
        || seeds.is_some()
        || known_box_mu.is_some()
        || known_bumper_std.is_some()
        || depth_std_m.is_some();
    let (commit, date) = (commit(), today_utc());
    let mut file_sets = Vec::new();
    for &s in &sets {
        let scored: Vec<&Scored> = results.iter().filter(|r| r.set == s).collect();
        let set_results = set_results(&scored, def, &commit, &date);
        println!();
        println!(
            "set {}: {} scenarios; default pipeline {def}; {:.1} s",
            set_name(s),
            set_results.scenarios.len(),
            started.elapsed().as_secs_f64()
        );
        print!("{}", accuracy::render_set(set_name(s), &set_results));
        file_sets.push((set_name(s).to_owned(), set_results));
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let path = root.join(accuracy::RESULTS_PATH);
    if variant || std::env::var("CPE_BENCH_WRITE").is_ok_and(|v| v == "0") {
        eprintln!(
            "accuracy: not writing {} (a variant run: CPE_BENCH_SCENARIO, _SEEDS, _KNOWN_*, \
             _DEPTH_STD_M or CPE_BENCH_WRITE=0)",
            accuracy::RESULTS_PATH
        );
    } else {
        let mut file = match std::fs::read_to_string(&path) {
            Ok(text) => accuracy::Results::from_json(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
            Err(_) => accuracy::Results::default(),
        };
        file.bench = "accuracy".into();
        for (name, set) in file_sets {
            file.sets.insert(name, set);
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(&path, file.to_json())?;
        let table = accuracy::render(&file);
        for doc in accuracy::TABLE_DOCS {
            let p = root.join(doc);
            let text = std::fs::read_to_string(&p)?;
            let spliced = accuracy::splice(&text, &table)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            std::fs::write(&p, spliced)?;
        }
        eprintln!(
            "accuracy: wrote {} and the tables of {}",
            accuracy::RESULTS_PATH,
            accuracy::TABLE_DOCS.join(" and ")
        );
    }
    Ok(())
}

fn figures(s: &Score) -> accuracy::Figures {
    accuracy::Figures {
        median_mm: s.median_mm,
        p95_mm: s.p95_mm,
        within_1std: s.within_1std,
        within_2std: s.within_2std,
        force_err_pct: s.force_err_pct,
        depth_median_mm: s.depth_median_mm,
        latency_ms: s.latency_s.map(|l| l * 1e3),
        false_frac: s.false_frac,
        contacts_true: s.contacts_true,
        contacts_detected: s.contacts_detected,
    }
}

/// Every run of `scored` of one of `kinds`, pooled (the rows `pick` chooses: nominal,
/// calibrated or hinted).
fn pooled<'a>(
    scored: &[&'a Scored],
    kinds: &[ScenarioKind],
    pick: fn(&'a Scored) -> &'a [Vec<Row>],
) -> Option<Score> {
    let refs: Vec<&[Row]> = scored
        .iter()
        .filter(|r| kinds.contains(&r.kind))
        .flat_map(|r| pick(r).iter().map(Vec::as_slice))
        .collect();
    (!refs.is_empty()).then(|| score_runs(&refs))
}

fn nominal(r: &Scored) -> &[Vec<Row>] {
    &r.rows
}

fn calibrated(r: &Scored) -> &[Vec<Row>] {
    &r.cal_rows
}

fn hinted(r: &Scored) -> &[Vec<Row>] {
    &r.hinted_rows
}

fn mm(v: Option<f64>) -> String {
    fmt_opt(v, 1.0, 1, "-")
}

fn pct(v: Option<f64>) -> String {
    fmt_opt(v, 100.0, 0, "-")
}

/// One set's results: each scenario, the pooled figures and the targets of the issue, on the
/// default pipeline `def`'s runs pooled over each target's kinds.
fn set_results(
    scored: &[&Scored],
    def: PipelineKind,
    commit: &str,
    date: &str,
) -> accuracy::SetResults {
    use accuracy::Target;
    use ScenarioKind as K;
    let defs: Vec<&Scored> = scored
        .iter()
        .copied()
        .filter(|r| r.pipeline == def)
        .collect();
    let mut scenarios = Vec::new();
    for d in &defs {
        let pipelines = scored
            .iter()
            .filter(|r| r.name == d.name)
            .map(|r| (r.pipeline.name().to_owned(), figures(&r.score)))
            .collect();
        scenarios.push(accuracy::ScenarioResult {
            id: d.name.clone(),
            kind: serde_json::to_value(d.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default(),
            about: d.about.clone(),
            seeds: d.seeds.clone(),
            pipelines,
            calibrated: d.calibrated.as_ref().map(figures),
            hinted: d.hinted.as_ref().map(figures),
        });
    }
    let every: Vec<ScenarioKind> = defs.iter().map(|r| r.kind).collect();
    let all = pooled(&defs, &every, nominal).unwrap_or_default();
    let all_cal = pooled(&defs, &every, calibrated).unwrap_or_default();
    let mut targets = Vec::new();
    let mut target = |what: &str, goal: &str, value: Option<String>, pass: Option<bool>| {
        targets.push(Target {
            what: what.to_owned(),
            target: goal.to_owned(),
            value: value.unwrap_or_else(|| "—".to_owned()),
            pass,
        });
    };
    let le = |v: Option<f64>, t: f64| v.map(|x| x <= t);
    let ge = |v: Option<f64>, t: f64| v.map(|x| x >= t);
    let both = |a: Option<bool>, b: Option<bool>| match (a, b) {
        (Some(a), Some(b)) => Some(a && b),
        _ => None,
    };
    let straight = pooled(&defs, &[K::Straight], nominal);
    target(
        "straight pushes, median",
        "≤ 2 mm",
        straight.as_ref().map(|s| format!("{} mm", mm(s.median_mm))),
        straight.as_ref().and_then(|s| le(s.median_mm, 2.0)),
    );
    let curves = pooled(&defs, &[K::Arc, K::SCurve], nominal);
    target(
        "curves with the depth unknown, median / p95",
        "≤ 10 / ≤ 20 mm",
        curves
            .as_ref()
            .map(|s| format!("{} / {} mm", mm(s.median_mm), mm(s.p95_mm))),
        curves
            .as_ref()
            .and_then(|s| both(le(s.median_mm, 10.0), le(s.p95_mm, 20.0))),
    );
    let told = pooled(&defs, &[K::Arc, K::SCurve], hinted);
    target(
        "curves with the depth hinted ± 10 mm, median / p95",
        "≤ 4 / ≤ 10 mm",
        told.as_ref()
            .map(|s| format!("{} / {} mm", mm(s.median_mm), mm(s.p95_mm))),
        told.as_ref()
            .and_then(|s| both(le(s.median_mm, 4.0), le(s.p95_mm, 10.0))),
    );
    let slide = pooled(&defs, &[K::Slide, K::Creep], nominal);
    target(
        "sliding and creeping contacts, median; within ±2σ",
        "≤ 10 mm; ≥ 90 %",
        slide
            .as_ref()
            .map(|s| format!("{} mm; {} %", mm(s.median_mm), pct(s.within_2std))),
        slide
            .as_ref()
            .and_then(|s| both(le(s.median_mm, 10.0), ge(s.within_2std, 0.9))),
    );
    let corner = pooled(&defs, &[K::Corner], nominal);
    target(
        "corner-bearing boxes, p95; within ±2σ",
        "≤ 30 mm; ≥ 90 %",
        corner
            .as_ref()
            .map(|s| format!("{} mm; {} %", mm(s.p95_mm), pct(s.within_2std))),
        corner
            .as_ref()
            .and_then(|s| both(le(s.p95_mm, 30.0), ge(s.within_2std, 0.9))),
    );
    target(
        "coverage ±1σ / ±2σ, every run pooled",
        "55–80 % / ≥ 90 %",
        Some(format!(
            "{} % / {} %",
            pct(all.within_1std),
            pct(all.within_2std)
        )),
        both(
            all.within_1std.map(|c| (0.55..=0.80).contains(&c)),
            ge(all.within_2std, 0.9),
        ),
    );
    let false_frac = defs
        .iter()
        .map(|r| r.score.false_frac)
        .fold(0.0f64, f64::max);
    let with_contacts: Vec<&&Scored> = defs.iter().filter(|r| r.score.contacts_true > 0).collect();
    let latency = with_contacts
        .iter()
        .map(|r| r.score.latency_s.unwrap_or(f64::INFINITY))
        .fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
    target(
        "false alarms (worst scenario); detection latency (worst contact)",
        "0; ≤ 60 ms",
        Some(format!(
            "{:.2} %; {}",
            false_frac * 100.0,
            latency.map_or("-".to_owned(), |l| if l.is_finite() {
                format!("{:.0} ms", l * 1e3)
            } else {
                "a contact missed".to_owned()
            })
        )),
        Some(false_frac == 0.0 && latency.is_none_or(|l| l <= 0.060)),
    );
    let fs = pooled(&defs, &[K::FieldStraight], calibrated);
    let fc = pooled(&defs, &[K::FieldCurve], calibrated);
    let ff = pooled(&defs, &[K::FieldStraight, K::FieldCurve], calibrated);
    let field_value = (fs.is_some() || fc.is_some()).then(|| {
        format!(
            "{} mm, {} mm, {} %",
            mm(fs.as_ref().and_then(|s| s.median_mm)),
            mm(fc.as_ref().and_then(|s| s.median_mm)),
            fmt_opt(ff.as_ref().and_then(|s| s.force_err_pct), 1.0, 1, "-")
        )
    });
    let field_pass = field_value.as_ref().map(|_| {
        fs.as_ref()
            .is_none_or(|s| le(s.median_mm, 2.0) == Some(true))
            && fc
                .as_ref()
                .is_none_or(|s| le(s.median_mm, 12.0) == Some(true))
            && ff
                .as_ref()
                .is_some_and(|s| le(s.force_err_pct, 3.0) == Some(true))
    });
    target(
        "the field robot after `calibrate`: straight, curves (medians), force",
        "≤ 2 mm, ≤ 12 mm, ≤ 3 %",
        field_value,
        field_pass,
    );
    let kt = pooled(&defs, &[K::TorqueConstant], calibrated);
    target(
        "torque constants off by 3–5 %, after `calibrate`, median",
        "≤ 2 mm",
        kt.as_ref().map(|s| format!("{} mm", mm(s.median_mm))),
        kt.as_ref().and_then(|s| le(s.median_mm, 2.0)),
    );
    let mut seeds: Vec<u64> = defs.iter().flat_map(|r| r.seeds.iter().copied()).collect();
    seeds.sort_unstable();
    seeds.dedup();
    let generated = defs.first().is_some_and(|r| r.set == ScenarioSet::HeldOut);
    accuracy::SetResults {
        commit: commit.to_owned(),
        date: date.to_owned(),
        default_pipeline: def.name().to_owned(),
        seeds,
        calibration_seeds: if generated {
            cpe_sim::scenario::generated::CALIBRATION_SEED.to_string()
        } else {
            "each run's own".to_owned()
        },
        scenarios,
        pooled: figures(&all),
        calibrated_pooled: figures(&all_cal),
        targets,
    }
}

/// The commit the bench runs on, `+dirty` if tracked files have changes (`unknown` without git).
fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
    };
    match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(hash) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{hash}+dirty")
            } else {
                hash
            }
        }
        None => "unknown".to_owned(),
    }
}

/// Today's date, UTC, `YYYY-MM-DD` (the civil-from-days algorithm).
fn today_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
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
