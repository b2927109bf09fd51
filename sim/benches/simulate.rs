//! Simulation speed and contact summary of every scenario.
//!
//! `cargo bench -p cpe-sim --bench simulate`. For each registered scenario: its set, kind and
//! robot, the simulated length, the wall time to simulate it (best of `CPE_SIM_REPEAT`, default
//! 3) and that time per simulated second relative to the baseline `straight_center` measured in
//! the same run (the machine is shared; the ratio is what to compare), then each contact's true
//! position range, force, slide rate and sliding fraction. Ends with one JSON line holding the
//! same figures. `CPE_SIM_SCENARIO=name` runs one scenario (and the baseline).

use std::time::Instant;

use cpe_sim::scenario::REGISTRY;
use cpe_sim::{SimSummary, Simulator};
use serde_json::json;

fn simulate(name: &str, seed: u64) -> SimSummary {
    let mut sim = Simulator::new(name, seed).unwrap_or_else(|e| panic!("{e}"));
    while sim.next_sample().is_some() {}
    sim.summary()
}

/// Best wall time of `repeat` runs, s, and the summary.
fn timed(name: &str, repeat: usize) -> (f64, SimSummary) {
    let mut best = f64::INFINITY;
    let mut summary = SimSummary::default();
    for _ in 0..repeat {
        let t0 = Instant::now();
        summary = std::hint::black_box(simulate(name, 1));
        best = best.min(t0.elapsed().as_secs_f64());
    }
    (best, summary)
}

fn main() {
    let repeat: usize = std::env::var("CPE_SIM_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let only = std::env::var("CPE_SIM_SCENARIO").ok();
    let (base_s, base) = timed("straight_center", repeat);
    let base_per_s = base_s / base.duration_s;
    println!(
        "{:<22} {:<12} {:<15} {:<7} {:>6} {:>8} {:>6}  contacts: from_left min..max m, mean force N, slide mean/max mm/s, contact rate max mm/s, sliding %",
        "scenario", "set", "kind", "robot", "sim_s", "wall_ms", "ratio"
    );
    let mut rows = Vec::new();
    for e in REGISTRY {
        if only.as_deref().is_some_and(|o| o != e.name) {
            continue;
        }
        let (wall_s, s) = timed(e.name, repeat);
        let ratio = wall_s / s.duration_s / base_per_s;
        let contacts: Vec<String> = s
            .contacts
            .iter()
            .map(|c| {
                format!(
                    "[{:.3}..{:.3} {:.1}N {:+.1}/{:.1} {:.0} {:.0}%]",
                    c.from_left_min_m.unwrap_or(f64::NAN),
                    c.from_left_max_m.unwrap_or(f64::NAN),
                    c.mean_force_n,
                    c.slide_mean_m_s * 1e3,
                    c.slide_max_m_s * 1e3,
                    c.contact_rate_max_m_s * 1e3,
                    c.sliding_frac * 100.0
                )
            })
            .collect();
        println!(
            "{:<22} {:<12} {:<15} {:<7} {:>6.1} {:>8.1} {:>6.2}  {}",
            e.name,
            format!("{:?}", e.set),
            format!("{:?}", e.kind),
            e.robot,
            s.duration_s,
            wall_s * 1e3,
            ratio,
            contacts.join(" ")
        );
        rows.push(json!({
            "scenario": e.name,
            "set": e.set,
            "kind": e.kind,
            "robot": e.robot,
            "calibration": e.calibration,
            "sim_s": s.duration_s,
            "wall_ms": wall_s * 1e3,
            "ratio_to_baseline": ratio,
            "contacts": s.contacts,
        }));
    }
    let slowest_per_16s = rows
        .iter()
        .filter_map(|r| Some(r["wall_ms"].as_f64()? / r["sim_s"].as_f64()? * 16.0))
        .fold(0.0, f64::max);
    println!(
        "baseline straight_center: {:.1} ms for {:.1} s; slowest scenario per 16 s simulated: {:.1} ms",
        base_s * 1e3,
        base.duration_s,
        slowest_per_16s
    );
    println!(
        "{}",
        json!({
            "bench": "simulate",
            "baseline_ms": base_s * 1e3,
            "slowest_ms_per_16_s": slowest_per_16s,
            "target_ms_per_16_s": 1000.0,
            "pass": slowest_per_16s < 1000.0,
            "scenarios": rows,
        })
    );
}
