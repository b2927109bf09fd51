//! How much online friction adaptation could gain at most: every tuning scenario (seeds 1, 2,
//! kalman) with its nominal config, and with the config's Coulomb and viscous friction replaced
//! by the true robot's (all that free motion could teach an adaptation; a load-dependent gear
//! loss it cannot see). Prints per scenario and pooled median / p95 mm and ±1σ coverage.
//!
//! `cargo run --release -p cpe-tests --example friction_oracle`

use cpe_sim::scenario::{Scenario, ScenarioSet, REGISTRY};
use cpe_sim::score::{percentile, Row};
use cpe_tests::offline::{run_pipelines, score};

fn main() {
    let kalman = "kalman".parse().expect("pipeline");
    let mut pooled: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    println!(
        "{:<24} {:>15} {:>15}",
        "scenario", "nominal", "true friction"
    );
    for e in REGISTRY.iter().filter(|e| e.set == ScenarioSet::Tuning) {
        let truth = Scenario::by_name(e.name).expect("registered").truth;
        let mut line = format!("{:<24}", e.name);
        for (i, oracle) in [false, true].into_iter().enumerate() {
            for seed in [1, 2] {
                let run = run_pipelines(e.name, seed, &[kalman], |c| {
                    if oracle {
                        for (w, t) in [(&mut c.left, &truth.left), (&mut c.right, &truth.right)] {
                            w.coulomb_nm = t.coulomb_nm;
                            w.viscous_nm_s = t.viscous_nm_s;
                        }
                    }
                })
                .expect("run")
                .remove(0);
                pooled[i].extend(errors_mm(&run.rows));
                if seed == 1 {
                    let s = score(&run);
                    line += &format!(
                        " {:>6.1} / {:>6.1}",
                        s.median_mm.unwrap_or(f64::NAN),
                        s.p95_mm.unwrap_or(f64::NAN)
                    );
                }
            }
        }
        println!("{line}");
    }
    for (i, label) in ["nominal", "true friction"].iter().enumerate() {
        let v = &mut pooled[i];
        v.sort_by(f64::total_cmp);
        println!(
            "pooled {label}: median {:.2} mm, p95 {:.2} mm ({} periods)",
            percentile(v, 0.5).unwrap_or(f64::NAN),
            percentile(v, 0.95).unwrap_or(f64::NAN),
            v.len()
        );
    }
}

/// |error| in mm of every period in contact with an estimate (not the scorer's window: a
/// coarse pooled view).
fn errors_mm(rows: &[Row]) -> Vec<f64> {
    rows.iter()
        .filter(|r| r.truth_in_contact && r.in_contact)
        .filter_map(|r| Some((r.from_left_m? - r.truth_from_left_m?).abs() * 1e3))
        .collect()
}
