//! What each part of the contact estimator is worth: every variant (as configured, without the
//! onset hold-off, without the curve correction) on the tuning scenarios.
//!
//! `cargo run --release -p cpe-tools --bin ablation`

use cpe_estimator::core::PipelineKind;
use cpe_tools::offline::{run_pipelines, score};

fn main() {
    type Tweak = fn(&mut cpe_protocol::config::RobotConfig);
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
