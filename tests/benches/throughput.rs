//! Throughput benchmark: samples/s through parse + estimate on one core, per pipeline.
//!
//! `cargo bench -p cpe-tests --bench throughput`. A capture is generated in memory before any
//! timing (simulated scenarios re-encoded back to back with continuous counters, firmware text
//! and all), then timed through: the parser alone (the baseline), and parser + `Estimator::step`
//! for every pipeline. Each figure is the best of several passes. The final line is JSON with
//! `samples_per_s` (the default pipeline's) and the per-pipeline figures.

use std::hint::black_box;
use std::time::Instant;

use cpe_estimator::core::{Estimator, PipelineKind};
use cpe_protocol::wire::{encode, Frame, LineDecoder, Sample};
use cpe_tests::offline::scenario_samples;
use serde_json::json;

const TARGET_SAMPLES: usize = 2_000_000;
const PASSES: usize = 5;
const CHUNK_BYTES: usize = 64 << 10;

fn build_capture() -> anyhow::Result<(cpe_protocol::config::RobotConfig, Vec<u8>, usize)> {
    let mut cfg = None;
    let mut base: Vec<Sample> = Vec::new();
    for name in [
        "straight_paper",
        "arc_1m",
        "s_curve",
        "free_motion",
        "two_objects",
    ] {
        let (c, s) = scenario_samples(name, 1)?;
        cfg.get_or_insert(c);
        base.extend(s);
    }
    let cfg = cfg.ok_or_else(|| anyhow::anyhow!("no scenario"))?;
    let mut bytes = Vec::with_capacity(TARGET_SAMPLES * 64);
    let (mut seq, mut t_us, mut enc_l, mut enc_r) = (0u32, 0u32, 0i32, 0i32);
    let mut prev: Option<Sample> = None;
    let mut n = 0usize;
    'outer: loop {
        for s in &base {
            // Continue the counters across scenario boundaries: same deltas, no restarts.
            let (dl, dr, dt) = match prev {
                Some(p) if s.seq.wrapping_sub(p.seq) < 100 => (
                    s.enc_l.wrapping_sub(p.enc_l),
                    s.enc_r.wrapping_sub(p.enc_r),
                    s.t_us.wrapping_sub(p.t_us),
                ),
                _ => (0, 0, 1000),
            };
            prev = Some(*s);
            seq = seq.wrapping_add(1);
            t_us = t_us.wrapping_add(dt);
            enc_l = enc_l.wrapping_add(dl);
            enc_r = enc_r.wrapping_add(dr);
            bytes.extend_from_slice(
                encode(&Sample {
                    seq,
                    t_us,
                    enc_l,
                    enc_r,
                    ..*s
                })
                .as_bytes(),
            );
            n += 1;
            if n.is_multiple_of(5000) {
                bytes.extend_from_slice(b"dbg: ctrl loop ok\r\n");
            }
            if n >= TARGET_SAMPLES {
                break 'outer;
            }
        }
    }
    Ok((cfg, bytes, n))
}

/// Best-of-`PASSES` samples per second of `f`, which returns how many samples it handled.
fn best_rate(mut f: impl FnMut() -> u64) -> (f64, u64) {
    let mut best = 0.0f64;
    let mut count = 0;
    for _ in 0..PASSES {
        let t = Instant::now();
        count = f();
        let rate = count as f64 / t.elapsed().as_secs_f64();
        best = best.max(rate);
    }
    (best, count)
}

fn parse_only(bytes: &[u8]) -> u64 {
    let mut dec = LineDecoder::new();
    let mut n = 0u64;
    for chunk in bytes.chunks(CHUNK_BYTES) {
        dec.extend(chunk);
        while let Some(f) = dec.next_frame() {
            if let Frame::Sample(s) = f {
                black_box(&s);
                n += 1;
            }
        }
    }
    n
}

fn parse_and_estimate(bytes: &[u8], est: &mut Estimator) -> u64 {
    let mut dec = LineDecoder::new();
    let mut n = 0u64;
    for chunk in bytes.chunks(CHUNK_BYTES) {
        dec.extend(chunk);
        while let Some(f) = dec.next_frame() {
            if let Frame::Sample(s) = f {
                black_box(est.step(&s));
                n += 1;
            }
        }
    }
    n
}

fn estimate_only(samples: &[Sample], est: &mut Estimator) -> u64 {
    for s in samples {
        black_box(est.step(s));
    }
    samples.len() as u64
}

fn main() -> anyhow::Result<()> {
    let (cfg, bytes, n) = build_capture()?;
    let mut samples = Vec::with_capacity(n);
    let mut dec = LineDecoder::new();
    dec.extend(&bytes);
    while let Some(f) = dec.next_frame() {
        if let Frame::Sample(s) = f {
            samples.push(s);
        }
    }
    println!("capture: {n} samples, {:.1} MB, generated before timing; best of {PASSES} passes, one thread", bytes.len() as f64 / 1e6);
    let (parse_rate, parsed) = best_rate(|| parse_only(&bytes));
    anyhow::ensure!(parsed as usize == n, "parser lost samples: {parsed} of {n}");
    println!(
        "{:<10} {:>16} {:>16} {:>18} {:>14}",
        "pipeline", "parse+est /s", "estimate-only /s", "ns/sample (est)", "vs parse-only"
    );
    println!(
        "{:<10} {:>16.0} {:>16} {:>18} {:>14}",
        "parse-only", parse_rate, "-", "-", "1.00"
    );
    let mut per = serde_json::Map::new();
    let mut default_rate = 0.0;
    for p in PipelineKind::ALL {
        let (rate, count) = best_rate(|| parse_and_estimate(&bytes, &mut Estimator::new(&cfg, p)));
        anyhow::ensure!(count as usize == n);
        let (est_rate, _) = best_rate(|| estimate_only(&samples, &mut Estimator::new(&cfg, p)));
        println!(
            "{:<10} {:>16.0} {:>16.0} {:>18.1} {:>14.2}",
            p.name(),
            rate,
            est_rate,
            1e9 / est_rate,
            rate / parse_rate
        );
        per.insert(
            p.name().into(),
            json!({"samples_per_s": rate, "estimate_only_samples_per_s": est_rate, "ratio_to_parse_only": rate / parse_rate}),
        );
        if p == PipelineKind::DEFAULT {
            default_rate = rate;
        }
    }
    let target = 5e6;
    println!(
        "default ({}): {:.2} M samples/s parse + estimate; target ≥ {:.0} M: {}",
        PipelineKind::DEFAULT,
        default_rate / 1e6,
        target / 1e6,
        if default_rate >= target {
            "PASS"
        } else {
            "FAIL"
        }
    );
    println!(
        "{}",
        json!({
            "bench": "throughput", "samples": n, "default_pipeline": PipelineKind::DEFAULT.name(),
            "samples_per_s": default_rate, "parse_only_samples_per_s": parse_rate,
            "pipelines": per, "target_samples_per_s": target, "pass": default_rate >= target,
        })
    );
    Ok(())
}
