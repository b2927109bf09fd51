//! The 3 × 3 scan of observer bandwidths that chose the `paper` and `coupled` defaults.
//!
//! `cargo run --release -p cpe-tools --bin tuning_scan -- paper|coupled`

use cpe_estimator::core::PipelineKind;
use cpe_tools::offline::{run_pipelines, score};

fn main() {
    let p: PipelineKind = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "paper".into())
        .parse()
        .expect("pipeline: paper or coupled");
    for g in [50.0, 100.0, 200.0] {
        for out in [20.0, 50.0, 150.0] {
            let mut line = format!("{p} g {g:>5} out {out:>5}:");
            for name in [
                "straight_left",
                "straight_paper",
                "arc_2m",
                "coarse_encoder",
                "realistic",
            ] {
                let run = run_pipelines(name, 1, &[p], |c| {
                    if p == PipelineKind::Paper {
                        c.estimator.paper_observer_gain_rad_s = g;
                        c.estimator.paper_output_filter_rad_s = out;
                    } else {
                        c.estimator.observer_gain_rad_s = g;
                        c.estimator.output_filter_rad_s = out;
                    }
                })
                .expect("run");
                let s = score(&run[0]);
                line += &format!(
                    " {name} {:.1}mm/{:.0}ms/{:.1}%",
                    s.median_mm.unwrap_or(f64::NAN),
                    s.latency_s.unwrap_or(f64::NAN) * 1e3,
                    s.false_frac * 100.0
                );
            }
            println!("{line}");
        }
    }
}
