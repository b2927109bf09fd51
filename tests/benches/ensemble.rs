//! Coverage over an ensemble of boxes: does `std_m` mean what it says across many boxes whose
//! depth the estimator does not know?
//!
//! `cargo bench -p cpe-tests --bench ensemble`. Each run pushes one box on an arc that the robot
//! is already on when the contact begins, so the torques never see the box's depth (the hard
//! case of issue 7: on a constant arc only x_c + k·a is measured). Per run, from its seed
//! (1001, 1002, …: neither the tuning seeds nor the held-out ones):
//!
//! - the box's half-depth: drawn from the estimator's default prior, N(0.15, 0.1²) m, kept
//!   within the 0.05–0.3 m that a lab's boxes have (`CPE_ENSEMBLE_DEPTH=uniform`: uniform on
//!   0.05–0.3 m instead);
//! - its mass 2–5 kg, floor μ 0.3–0.5, width 0.15–0.35 m, where it meets the bumper (0.10–0.28 m
//!   from the left wheel) and when (4.5–6 s, the arc being constant from 3.5 s);
//! - the arc: radius 1.2–3 m to either side, 0.2–0.3 m/s; the worn robot of `arc_2m5_box30`.
//!
//! Every run is scored twice through the default pipeline: with the default config (the depth
//! unknown), and told the box (`object_depth_m` = its depth, σ 10 mm): what the physics allows.
//! A single scenario has one depth, so its errors sit where that depth sits in the prior, run
//! after run (README, Accuracy); over the ensemble the prior's own spread is what `std_m`
//! claims to cover. Prints one row per run, the pooled figures, the pooled figures by how far
//! the depth is from the prior's mean (|z| = |a − 0.15|/0.1), and one JSON line.
//!
//! `CPE_ENSEMBLE_RUNS=N` (1–1000, default 60) sets the number of runs; `CPE_ENSEMBLE_TRACE=SEED`
//! also prints that run's truth, estimate, `std_m` and depth every 0.25 s (both configs).

use cpe_estimator::core::PipelineKind;
use cpe_protocol::config::EstimatorConfig;
use cpe_sim::rng::Rng;
use cpe_sim::scenario::{arc_profile, Scenario};
use cpe_sim::score::{score_runs, Row, Score};
use cpe_tests::offline::{fmt_opt, run_scenario_value};
use serde_json::json;

/// The depths a lab's boxes have (issue 7), m.
const DEPTH_RANGE_M: (f64, f64) = (0.05, 0.3);
/// The first seed: above the tuning seeds (1–99) and the held-out ones (101–103).
const FIRST_SEED: u64 = 1001;
/// The scenario each run starts from (its robot, bumper, stream and duration).
const BASE: &str = "arc_2m5_box30";

struct Drawn {
    depth_m: f64,
    radius_m: f64,
    v_m_s: f64,
}

/// The estimator's default depth prior (docs/interface.md, `[estimator]`): mean and σ, m.
fn prior() -> (f64, f64) {
    let e = EstimatorConfig::default();
    (e.object_depth_m, e.object_depth_std_m)
}

impl Drawn {
    /// How far the box's depth is from the prior's mean, in prior σ.
    fn z(&self) -> f64 {
        let (mean, std) = prior();
        (self.depth_m - mean) / std
    }
}

/// One run's scenario, drawn from `seed`.
fn draw(seed: u64, uniform_depth: bool) -> anyhow::Result<(Scenario, Drawn)> {
    let mut rng = Rng::new(seed, 0xE5E3B1E);
    let (lo, hi) = DEPTH_RANGE_M;
    let depth_m = if uniform_depth {
        lo + (hi - lo) * rng.uniform()
    } else {
        // The prior, truncated to the boxes that exist (rejection: P(inside) ≈ 0.77).
        let (mean, std) = prior();
        loop {
            let a = mean + std * rng.normal();
            if (lo..=hi).contains(&a) {
                break a;
            }
        }
    };
    let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
    let radius_m = side * (1.2 + 1.8 * rng.uniform());
    let v_m_s = 0.2 + 0.1 * rng.uniform();
    let mut s =
        Scenario::by_name(BASE).ok_or_else(|| anyhow::anyhow!("{BASE} is not registered"))?;
    s.profile = arc_profile(v_m_s, radius_m);
    let plan = s
        .objects
        .first_mut()
        .ok_or_else(|| anyhow::anyhow!("{BASE} has no box"))?;
    plan.depth_m = depth_m;
    plan.mass_kg = 2.0 + 3.0 * rng.uniform();
    plan.floor_mu = 0.3 + 0.2 * rng.uniform();
    plan.width_m = 0.15 + 0.2 * rng.uniform();
    plan.from_left_m = 0.10 + 0.18 * rng.uniform();
    plan.contact_t_s = 4.5 + 1.5 * rng.uniform();
    plan.yaw_inertia_kg_m2 = None;
    Ok((
        s,
        Drawn {
            depth_m,
            radius_m,
            v_m_s,
        },
    ))
}

fn fmt(v: Option<f64>, scale: f64, prec: usize) -> String {
    fmt_opt(v, scale, prec, "-")
}

/// Truth and both estimates every 0.25 s while either sees a contact, mm.
fn print_trace(unknown: &[Row], told: &[Row]) {
    let mm = |v: Option<f64>| fmt(v, 1e3, 0);
    for (u, t) in unknown.iter().zip(told).step_by(250) {
        if u.truth_in_contact || u.in_contact {
            println!(
                "  t {:5.2} truth {:>5} F {:5.1} | unknown {:>5} ±{:>4} a {:>4} | told {:>5} ±{:>4}",
                u.t_s,
                mm(u.truth_from_left_m),
                u.truth_force_n,
                mm(u.from_left_m),
                mm(u.std_m),
                mm(u.object_depth_m),
                mm(t.from_left_m),
                mm(t.std_m),
            );
        }
    }
}

fn pooled(rows: &[&Vec<Row>]) -> Score {
    let slices: Vec<&[Row]> = rows.iter().map(|r| r.as_slice()).collect();
    score_runs(&slices)
}

fn score_json(s: &Score) -> serde_json::Value {
    json!({
        "median_mm": s.median_mm,
        "p95_mm": s.p95_mm,
        "within_1std": s.within_1std,
        "within_2std": s.within_2std,
    })
}

fn main() -> anyhow::Result<()> {
    let runs: u64 = match std::env::var("CPE_ENSEMBLE_RUNS") {
        Ok(v) => match v.trim().parse() {
            Ok(n @ 1..=1000) => n,
            _ => anyhow::bail!("CPE_ENSEMBLE_RUNS: a number of runs from 1 to 1000, not {v:?}"),
        },
        Err(_) => 60,
    };
    let uniform_depth = match std::env::var("CPE_ENSEMBLE_DEPTH").as_deref() {
        Ok("uniform") => true,
        Ok("prior") | Err(_) => false,
        Ok(other) => anyhow::bail!("CPE_ENSEMBLE_DEPTH: prior or uniform, not {other:?}"),
    };
    let trace: Option<u64> = match std::env::var("CPE_ENSEMBLE_TRACE") {
        Ok(v) => Some(
            v.trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("CPE_ENSEMBLE_TRACE: a seed, not {v:?}"))?,
        ),
        Err(_) => None,
    };
    let depth_law = if uniform_depth { "uniform" } else { "prior" };
    let started = std::time::Instant::now();
    let pipeline = PipelineKind::DEFAULT;
    println!(
        "ensemble: {runs} boxes met on a constant arc, depth drawn from the {depth_law}, \
         pipeline {}, seeds {FIRST_SEED}–{}",
        pipeline.name(),
        FIRST_SEED + runs - 1
    );
    println!(
        "{:>5} {:>6} {:>5} {:>6} {:>5} | {:>6} {:>6} {:>5} {:>5} | told: {:>6} {:>6} {:>5}",
        "seed", "R m", "v", "a mm", "z", "med", "p95", "±1σ", "±2σ", "med", "p95", "±2σ"
    );
    let mut drawn = Vec::new();
    let mut unknown_rows = Vec::new();
    let mut told_rows = Vec::new();
    // Runs whose own ±2σ coverage is under 90 %, and whose p95 is over 20 mm (depth unknown).
    let (mut short_2std, mut over_20mm) = (Vec::new(), Vec::new());
    for i in 0..runs {
        let seed = FIRST_SEED + i;
        let (scenario, d) = draw(seed, uniform_depth)?;
        let unknown = run_scenario_value(scenario.clone(), seed, &[pipeline], |_| {})
            .remove(0)
            .rows;
        let depth_m = d.depth_m;
        let told = run_scenario_value(scenario, seed, &[pipeline], |c| {
            c.estimator.object_depth_m = depth_m;
            c.estimator.object_depth_std_m = 0.01;
        })
        .remove(0)
        .rows;
        if trace == Some(seed) {
            print_trace(&unknown, &told);
        }
        let (u, t) = (score_runs(&[&unknown]), score_runs(&[&told]));
        println!(
            "{:>5} {:>6.2} {:>5.2} {:>6.0} {:>5.2} | {:>6} {:>6} {:>4}% {:>4}% | told: {:>6} {:>6} {:>4}%",
            seed,
            d.radius_m,
            d.v_m_s,
            d.depth_m * 1e3,
            d.z(),
            fmt(u.median_mm, 1.0, 1),
            fmt(u.p95_mm, 1.0, 1),
            fmt(u.within_1std, 100.0, 0),
            fmt(u.within_2std, 100.0, 0),
            fmt(t.median_mm, 1.0, 1),
            fmt(t.p95_mm, 1.0, 1),
            fmt(t.within_2std, 100.0, 0),
        );
        if u.within_2std.is_some_and(|c| c < 0.9) {
            short_2std.push(seed);
        }
        if u.p95_mm.is_some_and(|p| p > 20.0) {
            over_20mm.push(seed);
        }
        drawn.push(d);
        unknown_rows.push(unknown);
        told_rows.push(told);
    }
    let all_unknown = pooled(&unknown_rows.iter().collect::<Vec<_>>());
    let all_told = pooled(&told_rows.iter().collect::<Vec<_>>());
    let line = |what: &str, s: &Score| {
        println!(
            "{what:<34} median {} p95 {} mm, ±1σ {} % ±2σ {} %",
            fmt(s.median_mm, 1.0, 1),
            fmt(s.p95_mm, 1.0, 1),
            fmt(s.within_1std, 100.0, 0),
            fmt(s.within_2std, 100.0, 0),
        );
    };
    line("pooled, depth unknown:", &all_unknown);
    line("pooled, told the box:", &all_told);
    // By how far the box is from the prior's mean, in prior σ.
    let bins = [(0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, f64::INFINITY)];
    let mut bin_json = Vec::new();
    for (lo, hi) in bins {
        let inside: Vec<&Vec<Row>> = drawn
            .iter()
            .zip(&unknown_rows)
            .filter(|(d, _)| (lo..hi).contains(&d.z().abs()))
            .map(|(_, r)| r)
            .collect();
        if inside.is_empty() {
            continue;
        }
        let s = pooled(&inside);
        line(
            &format!("|z| {lo:.1}–{hi:.1} ({} runs), unknown:", inside.len()),
            &s,
        );
        bin_json.push(json!({
            "z_from": lo,
            "z_to": if hi.is_finite() { Some(hi) } else { None },
            "runs": inside.len(),
            "score": score_json(&s),
        }));
    }
    println!(
        "runs with their own ±2σ under 90 %: {} of {runs} {short_2std:?}; p95 over 20 mm: {} \
         {over_20mm:?}",
        short_2std.len(),
        over_20mm.len()
    );
    let in_band = all_unknown
        .within_1std
        .is_some_and(|c| (0.55..=0.80).contains(&c));
    let covered = all_unknown.within_2std.is_some_and(|c| c >= 0.90);
    println!(
        "targets (issue 7, over the ensemble): ±1σ in 55–80 %: {}; ±2σ ≥ 90 %: {}",
        if in_band { "pass" } else { "FAIL" },
        if covered { "pass" } else { "FAIL" },
    );
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "{}",
        json!({
            "bench": "ensemble",
            "pipeline": pipeline.name(),
            "runs": runs,
            "depth": depth_law,
            "first_seed": FIRST_SEED,
            "unknown": score_json(&all_unknown),
            "told": score_json(&all_told),
            "by_depth_z": bin_json,
            "seeds_within_2std_under_90": short_2std,
            "seeds_p95_over_20mm": over_20mm,
            "targets": { "within_1std_55_80": in_band, "within_2std_ge_90": covered },
            "seconds": seconds,
        })
    );
    Ok(())
}
