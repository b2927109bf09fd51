//! Print one scenario's truth beside the estimate, every 20 ms in contact, and its score.
//!
//! `cargo run --release -p cpe-tools --bin diag -- SCENARIO PIPELINE [SEED]`
//! (default `straight_center coupled 1`).

use cpe_tools::offline::{run_scenario, score};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("straight_center", String::as_str);
    let pipeline = args
        .get(1)
        .map_or("coupled", String::as_str)
        .parse()
        .expect("pipeline: paper, coupled or kalman");
    let seed = args.get(2).map_or(Ok(1), |s| s.parse()).expect("seed");
    let run = run_scenario(name, seed, pipeline).expect("run");
    for r in run.rows.iter().step_by(20) {
        if r.truth_in_contact || r.in_contact {
            println!(
                "t={:.3} truth={} {:?} F={:.2} | est={} {:?} ±{:?} F={:.2}",
                r.t_s,
                r.truth_in_contact,
                r.truth_from_left_m,
                r.truth_force_n,
                r.in_contact,
                r.from_left_m,
                r.std_m,
                r.force_n
            );
        }
    }
    println!("{:#?}", score(&run));
}
