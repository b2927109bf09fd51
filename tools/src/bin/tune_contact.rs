//! The tuning loop of the contact tracker: every **tuning** scenario (never a validation or
//! held-out one) on tuning seeds, the default pipeline, with the `[estimator]` keys given as
//! `key=value` arguments. Prints median / p95 error, ±1σ / ±2σ coverage and the depth error per
//! scenario, and the pooled figures.
//!
//! `cargo run --release -p cpe-tools --bin tune_contact -- contact_slide_rw_m2_s=1e-4`
//! (`CPE_TUNE_SEEDS=1,2,3` picks the seeds, default `1,2`; they must lie in `TUNING_SEEDS`;
//! `CPE_TUNE_PIPELINE=coupled` tunes another pipeline than the default;
//! `CPE_TUNE_GENERATED=creep:4,corner:4` adds that many draws of each named motion from the
//! generated *tuning* ensemble (`cpe_sim::scenario::generated::tuning_ensemble`, its own seeds,
//! never the held-out set's), each on its own seed; `CPE_TUNE_ONLY=generated` scores those alone;
//! `CPE_TUNE_TRUE_FRICTION=1` gives the config the true robot's Coulomb and viscous friction,
//! the bound on what an online friction adaptation could gain: ESTIMATOR.md, "Re-zeroing";
//! `CPE_TRACE=<scenario or id>` prints that scenario's truth, estimate, `std_m` and depth on the
//! first seed, every `CPE_TRACE_STEP` rows, default 250, i.e. every 0.25 s).

use cpe_estimator::core::PipelineKind;
use cpe_protocol::config::RobotConfig;
use cpe_sim::scenario::{ScenarioSet, TUNING_SEEDS};
use cpe_sim::score::{score_runs, Row};
use cpe_tools::cases;
use cpe_tools::offline::run_scenario_value;

fn apply(cfg: &mut RobotConfig, settings: &[(String, f64)]) {
    for (k, v) in settings {
        let e = &mut cfg.estimator;
        match k.as_str() {
            "object_depth_m" => e.object_depth_m = *v,
            "object_depth_std_m" => e.object_depth_std_m = *v,
            "object_floor_mu" => e.object_floor_mu = Some(*v),
            "bumper_friction" => e.bumper_friction = Some(*v),
            "bumper_friction_std" => e.bumper_friction_std = *v,
            "contact_slide_rw_m2_s" => e.contact_slide_rw_m2_s = *v,
            "yaw_inertia_std_kg_m2" => e.yaw_inertia_std_kg_m2 = *v,
            "torque_ratio_std" => e.torque_ratio_std = *v,
            "onset_holdoff_s" => e.onset_holdoff_s = *v,
            "output_filter_rad_s" => e.output_filter_rad_s = *v,
            "kalman_torque_rw_nm2_s" => e.kalman_torque_rw_nm2_s = *v,
            "kalman_moment_rw_nm2_s" => e.kalman_moment_rw_nm2_s = *v,
            other => panic!("unknown key {other}"),
        }
    }
}

fn main() {
    let pipeline = match std::env::var("CPE_TUNE_PIPELINE") {
        Ok(name) => PipelineKind::ALL
            .iter()
            .copied()
            .find(|p| p.name() == name)
            .unwrap_or_else(|| panic!("CPE_TUNE_PIPELINE: no pipeline {name:?}")),
        Err(_) => PipelineKind::DEFAULT,
    };
    let settings: Vec<(String, f64)> = std::env::args()
        .skip(1)
        .map(|a| {
            let (k, v) = a.split_once('=').expect("key=value");
            (k.to_owned(), v.parse().expect("a number"))
        })
        .collect();
    let seeds: Vec<u64> = std::env::var("CPE_TUNE_SEEDS")
        .unwrap_or_else(|_| "1,2".into())
        .split(',')
        .map(|s| s.trim().parse().expect("seed"))
        .collect();
    assert!(
        seeds.iter().all(|s| TUNING_SEEDS.contains(s)),
        "tune only on TUNING_SEEDS"
    );
    let true_friction = std::env::var("CPE_TUNE_TRUE_FRICTION").is_ok_and(|v| v == "1");
    let mut cases = match std::env::var("CPE_TUNE_ONLY").as_deref() {
        Ok("generated") => Vec::new(),
        _ => cases::registered(ScenarioSet::Tuning, Some(&seeds)),
    };
    if let Ok(spec) = std::env::var("CPE_TUNE_GENERATED") {
        cases.extend(
            cases::parse_generated_tuning(&spec)
                .unwrap_or_else(|e| panic!("CPE_TUNE_GENERATED: {e}")),
        );
    }
    assert!(
        cases.iter().all(|c| c.set == ScenarioSet::Tuning),
        "tune only on the tuning set"
    );
    let mut all: Vec<Vec<Row>> = Vec::new();
    for case in &cases {
        let truth = case.scenario.truth.clone();
        let mut runs = Vec::new();
        for &seed in &case.seeds {
            let run = run_scenario_value(case.scenario.clone(), seed, &[pipeline], |c| {
                apply(c, &settings);
                if true_friction {
                    for (w, t) in [(&mut c.left, &truth.left), (&mut c.right, &truth.right)] {
                        w.coulomb_nm = t.coulomb_nm;
                        w.viscous_nm_s = t.viscous_nm_s;
                    }
                }
            });
            if std::env::var("CPE_TRACE").ok().as_deref() == Some(case.id.as_str())
                && seed == case.seeds[0]
            {
                println!("{}: {}", case.id, case.about);
                let step = std::env::var("CPE_TRACE_STEP")
                    .map_or(250, |s| s.parse().expect("CPE_TRACE_STEP: rows"));
                for r in run[0].rows.iter().step_by(step) {
                    println!(
                        "  t {:5.2} truth {:?} est {:?} std {:?} depth {:?}±{:?} (true {:?}) F {:.2} est {:.2}",
                        r.t_s,
                        r.truth_from_left_m.map(|x| (x * 1e3).round()),
                        r.from_left_m.map(|x| (x * 1e3).round()),
                        r.std_m.map(|x| (x * 1e3).round()),
                        r.object_depth_m.map(|x| (x * 1e3).round()),
                        r.object_depth_std_m.map(|x| (x * 1e3).round()),
                        r.truth_object_depth_m,
                        r.truth_force_n,
                        r.force_n,
                    );
                }
            }
            runs.extend(run.into_iter().map(|r| r.rows));
        }
        let refs: Vec<&[Row]> = runs.iter().map(Vec::as_slice).collect();
        let s = score_runs(&refs);
        let f = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.1}"));
        let pct = |v: Option<f64>| v.map_or("-".into(), |x| format!("{:.0}", x * 100.0));
        println!(
            "{:<24} {:?}: median {} p95 {} mm, ±1σ {} % ±2σ {} %, depth {} mm, force {} %{}",
            case.id,
            case.kind,
            f(s.median_mm),
            f(s.p95_mm),
            pct(s.within_1std),
            pct(s.within_2std),
            f(s.depth_median_mm),
            f(s.force_err_pct),
            if s.false_frac > 0.0 {
                format!(", FALSE ALARMS {:.2} %", s.false_frac * 100.0)
            } else if s.contacts_true > s.contacts_detected {
                format!(
                    ", MISSED {} of {}",
                    s.contacts_true - s.contacts_detected,
                    s.contacts_true
                )
            } else {
                String::new()
            },
        );
        all.extend(runs);
    }
    let refs: Vec<&[Row]> = all.iter().map(Vec::as_slice).collect();
    let s = score_runs(&refs);
    println!(
        "ALL: median {:.2} p95 {:.2} mm, ±1σ {:.0} % ±2σ {:.0} %",
        s.median_mm.unwrap_or(f64::NAN),
        s.p95_mm.unwrap_or(f64::NAN),
        s.within_1std.unwrap_or(f64::NAN) * 100.0,
        s.within_2std.unwrap_or(f64::NAN) * 100.0
    );
}
