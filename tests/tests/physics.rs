//! Physical facts about the estimator, checked on the simulated robot (`cpe_bridge::sim`), which
//! shares no model or observer code with the estimator. Each test can fail.

use cpe_estimator::core::PipelineKind;
use cpe_tests::offline::{run_pipelines, run_scenario, score, Run};

fn contact_rows(run: &Run, from_s: f64) -> impl Iterator<Item = &cpe_tests::offline::Row> {
    let onset = run
        .rows
        .iter()
        .find(|r| r.truth_in_contact)
        .map_or(f64::INFINITY, |r| r.t_s);
    run.rows
        .iter()
        .filter(move |r| r.truth_in_contact && r.truth_force_n > 2.0 && r.t_s >= onset + from_s)
}

fn mean_from_left(run: &Run, from_s: f64) -> f64 {
    let xs: Vec<f64> = contact_rows(run, from_s)
        .filter_map(|r| r.from_left_m)
        .collect();
    assert!(
        xs.len() > 1000,
        "{}: only {} positions",
        run.scenario,
        xs.len()
    );
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[test]
fn free_motion_is_never_flagged() {
    // Hard accelerations, spins on the spot, reversing and curves, no object.
    for run in run_pipelines(
        "free_motion",
        1,
        &[
            PipelineKind::DEFAULT,
            PipelineKind::Kalman,
            PipelineKind::Coupled,
        ],
        |_| {},
    )
    .expect("run")
    {
        let flagged = run.rows.iter().filter(|r| r.in_contact).count();
        assert_eq!(flagged, 0, "{}: {flagged} periods flagged", run.pipeline);
        assert_eq!(run.stats.contacts, 0);
        assert!(run.rows.iter().all(|r| r.from_left_m.is_none()));
    }
}

#[test]
fn a_centred_push_is_found_at_half_the_track() {
    let run = run_scenario("straight_center", 1, PipelineKind::DEFAULT).expect("run");
    let w = run.track_width_m;
    let x = mean_from_left(&run, 0.5);
    assert!(
        (x - w / 2.0).abs() < 0.005,
        "from_left {x} vs W/2 {}",
        w / 2.0
    );
}

#[test]
fn the_papers_case_is_0_215_from_left_and_0_16_from_right() {
    let run = run_scenario("straight_paper", 1, PipelineKind::DEFAULT).expect("run");
    let x = mean_from_left(&run, 0.5);
    assert!((x - 0.215).abs() < 0.005, "from_left {x}");
    assert!(
        (run.track_width_m - x - 0.16).abs() < 0.005,
        "from_right {}",
        run.track_width_m - x
    );
}

#[test]
fn wrapped_counters_do_not_disturb_the_estimate() {
    // `wrap` wraps seq, t_us and both encoders during the run, with the push at 0.22 m.
    let run = run_scenario("wrap", 1, PipelineKind::DEFAULT).expect("run");
    assert_eq!(run.stats.resets, 0, "a wrap must not restart the estimator");
    let s = score(&run);
    assert_eq!(s.contacts_detected, 1);
    assert!(s.median_mm.expect("positions") < 5.0, "{s:?}");
    assert!(s.p95_mm.expect("positions") < 10.0, "{s:?}");
}

#[test]
fn lost_samples_are_counted_and_bridged() {
    // The simulator drops samples; every seq gap is counted and none restarts the estimator.
    let run = run_scenario("straight_left", 1, PipelineKind::DEFAULT).expect("run");
    assert!(run.stats.lost > 0, "the scenario drops samples");
    assert_eq!(run.stats.resets, 0);
    let x = mean_from_left(&run, 0.5);
    assert!((x - 0.08).abs() < 0.005, "from_left {x}");
}

#[test]
fn paper_and_coupled_agree_on_a_straight_constant_speed_push() {
    let runs = run_pipelines(
        "straight_center",
        1,
        &[PipelineKind::Paper, PipelineKind::Coupled],
        |_| {},
    )
    .expect("run");
    let (p, c) = (mean_from_left(&runs[0], 1.0), mean_from_left(&runs[1], 1.0));
    assert!((p - c).abs() < 0.01, "paper {p} vs coupled {c}");
}

#[test]
fn the_default_pipeline_beats_the_paper_on_an_arc() {
    let runs = run_pipelines(
        "arc_1m",
        1,
        &[PipelineKind::Paper, PipelineKind::DEFAULT],
        |_| {},
    )
    .expect("run");
    let (p, d) = (score(&runs[0]), score(&runs[1]));
    let (pm, dm) = (p.median_mm.expect("paper"), d.median_mm.expect("default"));
    assert!(dm < 15.0 && dm < pm, "default {dm} mm vs paper {pm} mm");
}

#[test]
#[ignore = "diagnostic dump: CPE_DIAG=scenario:pipeline"]
fn diag_dump() {
    let spec = std::env::var("CPE_DIAG").unwrap_or_else(|_| "straight_center:coupled".into());
    let (name, p) = spec.split_once(':').expect("scenario:pipeline");
    let run = run_scenario(name, 1, p.parse().expect("pipeline")).expect("run");
    for r in run.rows.iter().step_by(20) {
        if r.truth_in_contact || r.in_contact {
            println!(
                "t={:.3} truth={} {:?} F={:.2} | est={} {:?} F={:.2}",
                r.t_s,
                r.truth_in_contact,
                r.truth_from_left_m,
                r.truth_force_n,
                r.in_contact,
                r.from_left_m,
                r.force_n
            );
        }
    }
    println!("{:?}", score(&run));
}

#[test]
#[ignore = "ablation table for ESTIMATOR.md: cargo test --release -p cpe-tests --test physics ablation -- --ignored --nocapture"]
fn ablation() {
    type Tweak = fn(&mut cpe_estimator::config::RobotConfig);
    let variants: [(&str, Tweak); 3] = [
        ("as configured", |_| {}),
        ("no onset hold-off", |c| c.estimator.onset_holdoff_s = 0.0),
        ("no curve correction", |c| {
            c.estimator.curve_correction = false
        }),
    ];
    for name in [
        "straight_left",
        "heavy",
        "arc_1m",
        "arc_2m",
        "s_curve",
        "coarse_encoder",
        "mismatch",
    ] {
        for (label, tweak) in variants {
            let runs = run_pipelines(
                name,
                1,
                &[PipelineKind::Coupled, PipelineKind::Kalman],
                tweak,
            )
            .expect("run");
            for run in &runs {
                let s = score(run);
                println!(
                    "{name:<15} {:<8} {label:<20} median {:>6.2} mm  p95 {:>6.2} mm  settling {:?} s",
                    run.pipeline.name(),
                    s.median_mm.unwrap_or(f64::NAN),
                    s.p95_mm.unwrap_or(f64::NAN),
                    s.settling_s
                );
            }
        }
    }
}
