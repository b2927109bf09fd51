//! Throughput benchmark: samples/s through parse + estimate on one core, per pipeline.
//!
//! `cargo bench -p cpe-tests --bench throughput`. A capture is generated in memory before any
//! timing (simulated scenarios re-encoded back to back with continuous counters, firmware text
//! and all), then timed through: the parser alone (the baseline), and parser + `Estimator::step`
//! for every pipeline, as `cpe-estimator offline` runs them (frames decoded straight from each
//! read in batches of `FRAME_BATCH`, each batch then stepped; the target is judged on this), and
//! frame by frame as the bridge decodes (each read copied into the decoder with `extend`, each
//! frame stepped as soon as it is decoded, reported beside it: about 15 % slower, the two loops'
//! code evicting each other). The parser alone decodes as the judged loop does. Each figure is the best of several passes. Where valgrind is installed,
//! the bench then runs itself under `valgrind --tool=callgrind` on a 100 k-sample capture and
//! counts the instructions per sample of parse + estimate (collected inside
//! `parse_and_estimate` only), a figure that does not depend on the machine's load. The
//! capture's counters start at 0, as they always have (the figures' history); the parser alone
//! and the default pipeline are then timed and counted again on a capture whose counters are
//! where a robot's are after an hour (longer lines). The final line is JSON with
//! `samples_per_s` (the default pipeline's), the per-pipeline figures,
//! `instructions_per_sample` and `an_hour`.

use std::hint::black_box;
use std::time::Instant;

use cpe_estimator::core::{Estimator, PipelineKind};
use cpe_protocol::wire::{encode, Frame, LineDecoder, Sample, FRAME_BATCH};
use cpe_tests::offline::scenario_samples;
use serde_json::json;

const TARGET_SAMPLES: usize = 2_000_000;
const PASSES: usize = 5;
const CHUNK_BYTES: usize = 64 << 10;

/// Samples of the capture that callgrind counts over.
const COUNT_SAMPLES: usize = 100_000;
/// The environment variable that makes the bench the counted child (its value: a pipeline).
const COUNT_ENV: &str = "CPE_THROUGHPUT_CALLGRIND";

/// Where the capture's counters start: at 0 (the figures' history), or where a robot's are
/// after an hour at 1 kHz (its lines are longer: seq 3.6·10⁶, t_us 3.6·10⁹, and the encoders
/// ±1.2·10⁷ counts, about 900 m driven).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Counters {
    Zero,
    AnHour,
}

impl Counters {
    /// The value of [`COUNTERS_ENV`] that selects it in the counted child.
    fn name(self) -> &'static str {
        match self {
            Counters::Zero => "zero",
            Counters::AnHour => "an-hour",
        }
    }

    /// seq, t_us, enc_l, enc_r at the start.
    fn start(self) -> (u32, u32, i32, i32) {
        match self {
            Counters::Zero => (0, 0, 0, 0),
            Counters::AnHour => (3_600_000, 3_600_000_000, -11_700_000, 11_650_000),
        }
    }
}

/// The environment variable that tells the counted child which capture to count over.
const COUNTERS_ENV: &str = "CPE_THROUGHPUT_COUNTERS";

fn build_capture(
    target_samples: usize,
    counters: Counters,
) -> anyhow::Result<(cpe_protocol::config::RobotConfig, Vec<u8>, usize)> {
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
    let mut bytes = Vec::with_capacity(target_samples * 64);
    let (mut seq, mut t_us, mut enc_l, mut enc_r) = counters.start();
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
            if n >= target_samples {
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

#[inline(never)]
fn parse_only(bytes: &[u8]) -> u64 {
    let mut dec = LineDecoder::new();
    let mut frames = Vec::with_capacity(FRAME_BATCH);
    let mut n = 0u64;
    for chunk in bytes.chunks(CHUNK_BYTES) {
        let mut input = chunk;
        loop {
            let got = dec.next_frames_from(&mut input, &mut frames, FRAME_BATCH);
            for f in frames.drain(..) {
                if let Frame::Sample(s) = f {
                    black_box(&s);
                    n += 1;
                }
            }
            if got < FRAME_BATCH {
                break;
            }
        }
    }
    n
}

/// Parse + estimate as `cpe-estimator offline` runs them: each chunk decoded straight from the
/// read (`LineDecoder::next_frames_from`) in batches of `FRAME_BATCH` frames, each batch then
/// stepped through the estimator.
#[inline(never)]
fn parse_and_estimate(bytes: &[u8], est: &mut Estimator) -> u64 {
    let mut dec = LineDecoder::new();
    let mut frames = Vec::with_capacity(FRAME_BATCH);
    let mut n = 0u64;
    for chunk in bytes.chunks(CHUNK_BYTES) {
        let mut input = chunk;
        loop {
            let got = dec.next_frames_from(&mut input, &mut frames, FRAME_BATCH);
            for f in frames.drain(..) {
                if let Frame::Sample(s) = f {
                    // By reference, as the parser's sample above: passing the 256-byte Output
                    // by value would time a copy of it into black_box's argument too.
                    black_box(&est.step(&s));
                    n += 1;
                }
            }
            if got < FRAME_BATCH {
                break;
            }
        }
    }
    n
}

/// Parse + estimate frame by frame (each frame stepped as soon as it is decoded): reported
/// beside the batched figure, which is faster because each loop's code stays hot.
#[inline(never)]
fn parse_and_estimate_per_frame(bytes: &[u8], est: &mut Estimator) -> u64 {
    let mut dec = LineDecoder::new();
    let mut n = 0u64;
    for chunk in bytes.chunks(CHUNK_BYTES) {
        dec.extend(chunk);
        while let Some(f) = dec.next_frame() {
            if let Frame::Sample(s) = f {
                // By reference, as the parser's sample above: passing the 256-byte Output by
                // value would time a copy of it into black_box's argument too.
                black_box(&est.step(&s));
                n += 1;
            }
        }
    }
    n
}

fn estimate_only(samples: &[Sample], est: &mut Estimator) -> u64 {
    for s in samples {
        black_box(&est.step(s));
    }
    samples.len() as u64
}

/// Under callgrind: parse + estimate once over a small capture with `pipeline`.
fn counted_child(pipeline: &str) -> anyhow::Result<()> {
    let counters = match std::env::var(COUNTERS_ENV).as_deref() {
        Ok("an-hour") => Counters::AnHour,
        Ok("zero") | Err(_) => Counters::Zero,
        Ok(other) => anyhow::bail!("{COUNTERS_ENV}: no capture {other:?} (zero or an-hour)"),
    };
    if pipeline == "parse-only" {
        let (_, bytes, n) = build_capture(COUNT_SAMPLES, counters)?;
        anyhow::ensure!(parse_only(&bytes) as usize == n, "parser lost samples");
        println!("{n}");
        return Ok(());
    }
    let p = PipelineKind::ALL
        .iter()
        .copied()
        .find(|p| p.name() == pipeline)
        .ok_or_else(|| anyhow::anyhow!("{COUNT_ENV}: no pipeline {pipeline:?}"))?;
    let (cfg, bytes, n) = build_capture(COUNT_SAMPLES, counters)?;
    let count = parse_and_estimate(&bytes, &mut Estimator::new(&cfg, p));
    anyhow::ensure!(count as usize == n, "parser lost samples");
    println!("{n}");
    Ok(())
}

/// Instructions per sample of parse + estimate with `pipeline` (`parse-only`: the parser
/// alone), by callgrind; `None` (with a message) where valgrind is not installed.
fn instructions_per_sample(pipeline: &str, counters: Counters) -> anyhow::Result<Option<f64>> {
    let exe = std::env::current_exe()?;
    let out = match std::process::Command::new("valgrind")
        .args([
            "--tool=callgrind",
            "--callgrind-out-file=/dev/null",
            if pipeline == "parse-only" {
                "--toggle-collect=*parse_only*"
            } else {
                "--toggle-collect=*parse_and_estimate*"
            },
        ])
        .arg(&exe)
        .env(COUNT_ENV, pipeline)
        .env(COUNTERS_ENV, counters.name())
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            println!("valgrind is not installed: no instruction count (apt-get install valgrind)");
            return Ok(None);
        }
        Err(e) => return Err(e.into()),
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    anyhow::ensure!(out.status.success(), "callgrind run failed: {stderr}");
    let n: f64 = String::from_utf8_lossy(&out.stdout).trim().parse()?;
    let collected = stderr
        .lines()
        .find_map(|l| {
            l.split_once("Collected :")
                .map(|(_, v)| v.trim().to_owned())
        })
        .ok_or_else(|| anyhow::anyhow!("no 'Collected' line from callgrind: {stderr}"))?;
    let instructions: f64 = collected.parse()?;
    Ok(Some(instructions / n))
}

fn main() -> anyhow::Result<()> {
    if let Ok(p) = std::env::var(COUNT_ENV) {
        return counted_child(&p);
    }
    let (cfg, bytes, n) = build_capture(TARGET_SAMPLES, Counters::Zero)?;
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
        "{:<10} {:>16} {:>16} {:>16} {:>18} {:>14}",
        "pipeline",
        "parse+est /s",
        "(per frame) /s",
        "estimate-only /s",
        "ns/sample (est)",
        "vs parse-only"
    );
    println!(
        "{:<10} {:>16.0} {:>16} {:>16} {:>18} {:>14}",
        "parse-only", parse_rate, "-", "-", "-", "1.00"
    );
    let mut per = serde_json::Map::new();
    let mut default_rate = 0.0;
    for p in PipelineKind::ALL {
        let (rate, count) = best_rate(|| parse_and_estimate(&bytes, &mut Estimator::new(&cfg, p)));
        anyhow::ensure!(count as usize == n);
        let (frame_rate, count) =
            best_rate(|| parse_and_estimate_per_frame(&bytes, &mut Estimator::new(&cfg, p)));
        anyhow::ensure!(count as usize == n);
        let (est_rate, _) = best_rate(|| estimate_only(&samples, &mut Estimator::new(&cfg, p)));
        println!(
            "{:<10} {:>16.0} {:>16.0} {:>16.0} {:>18.1} {:>14.2}",
            p.name(),
            rate,
            frame_rate,
            est_rate,
            1e9 / est_rate,
            rate / parse_rate
        );
        per.insert(
            p.name().into(),
            json!({"samples_per_s": rate, "per_frame_samples_per_s": frame_rate,
                   "estimate_only_samples_per_s": est_rate, "ratio_to_parse_only": rate / parse_rate}),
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
    let mut instructions = serde_json::Map::new();
    let names = std::iter::once("parse-only").chain(PipelineKind::ALL.iter().map(|p| p.name()));
    for name in names {
        if let Some(i) = instructions_per_sample(name, Counters::Zero)? {
            println!(
                "{name:<10} {i:.0} instructions per sample (callgrind, {COUNT_SAMPLES} samples)"
            );
            instructions.insert(name.into(), json!(i));
        }
    }
    // The same for the default pipeline on a capture whose counters are an hour on: a robot's
    // lines are longer than the zero-start capture's (the SSE2 reader takes fields of up to 64
    // bytes; an hour's are about 60).
    drop(samples);
    let (_, hour_bytes, hour_n) = build_capture(TARGET_SAMPLES, Counters::AnHour)?;
    let (hour_parse_rate, parsed) = best_rate(|| parse_only(&hour_bytes));
    anyhow::ensure!(
        parsed as usize == hour_n,
        "parser lost samples: {parsed} of {hour_n}"
    );
    let (hour_rate, count) = best_rate(|| {
        parse_and_estimate(
            &hour_bytes,
            &mut Estimator::new(&cfg, PipelineKind::DEFAULT),
        )
    });
    anyhow::ensure!(count as usize == hour_n);
    let hour_parse_i = instructions_per_sample("parse-only", Counters::AnHour)?;
    let hour_i = instructions_per_sample(PipelineKind::DEFAULT.name(), Counters::AnHour)?;
    let count_text = |i: Option<f64>| i.map_or("-".to_owned(), |i| format!("{i:.0}"));
    println!(
        "an hour's counters ({:.1} MB): parse-only {:.2} M/s, {} {:.2} M/s ({}; target ≥ {:.0} M); \
         instructions per sample: parse-only {}, {} {}",
        hour_bytes.len() as f64 / 1e6,
        hour_parse_rate / 1e6,
        PipelineKind::DEFAULT,
        hour_rate / 1e6,
        if hour_rate >= target { "PASS" } else { "FAIL" },
        target / 1e6,
        count_text(hour_parse_i),
        PipelineKind::DEFAULT,
        count_text(hour_i),
    );
    println!(
        "{}",
        json!({
            "bench": "throughput", "samples": n, "default_pipeline": PipelineKind::DEFAULT.name(),
            "samples_per_s": default_rate, "parse_only_samples_per_s": parse_rate,
            "pipelines": per, "target_samples_per_s": target, "pass": default_rate >= target,
            "instructions_per_sample": instructions,
            "an_hour": {"samples_per_s": hour_rate, "parse_only_samples_per_s": hour_parse_rate,
                        "pass": hour_rate >= target,
                        "instructions_per_sample": {"parse-only": hour_parse_i,
                                                    PipelineKind::DEFAULT.name(): hour_i}},
        })
    );
    Ok(())
}
