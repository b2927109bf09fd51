//! Viewer benchmark: how many rows per second the Rerun logger writes, and how many robots at
//! 1 kHz that is at full rate.
//!
//! Input: 20 synthetic robots × N samples (torque, pose, contact, truth per sample, plus status
//! and text lines), pre-encoded as the JSON payloads Zenoh delivers. Each case decodes every
//! payload ([`Event::decode`]) and writes it with a [`RerunWriter`], then flushes and closes the
//! stream (the file is complete on disk when the clock stops):
//! * `per-row → file` (baseline): one `log` call per row;
//! * `columns → file`: the logger's mode, `send_columns` per entity;
//! * `columns → null sink`: the same without encoding/writing the file.
//!
//! `robots_1khz_full_rate` = events/s of `columns → file` ÷ 4000 (4 messages per sample).
//!
//! Then the real path, end to end: `logger::run` (file sink) subscribed over loopback Zenoh
//! while a peer publishes the 20 robots paced at 1 kHz for 3 s (congestion control Block, so
//! Zenoh does not drop and a logger that cannot keep up shows as a publisher that falls
//! behind); it reports messages
//! published/received, rows dropped by the queues, and whether the publisher kept pace.
//!
//! Then a capture to a recording (`cpe-viewer offline`) against the same capture to JSON lines
//! (`cpe-estimator offline --output`: its `run`), both in-process on one simulated capture, each run
//! `CPE_BENCH_OFFLINE_REPS` times (default 3, interleaved; the best run counts), beside the
//! bare core (decode + `Estimator::step`, no output) that bounds them both. Capture rows
//! (samples) per second, and the ratio to the JSON path.
//! Env: `CPE_BENCH_SAMPLES` (per robot, default 3000), `CPE_BENCH_ROBOTS` (default 20),
//! `CPE_BENCH_OFFLINE_SCENARIO` (default `demo`).

use std::time::Instant;

use cpe_tests::viewer::synthetic_fleet;
use cpe_viewer::event::Event;
use cpe_viewer::rerun::{self, RecordingStream, RecordingStreamBuilder};
use cpe_viewer::writer::{Batching, RerunWriter, WriterOptions};

struct CaseResult {
    name: &'static str,
    events: u64,
    rows: u64,
    seconds: f64,
    bytes: u64,
}

fn run_case(
    name: &'static str,
    msgs: &[(String, Vec<u8>)],
    batching: Batching,
    rec: RecordingStream,
    file: Option<&std::path::Path>,
) -> CaseResult {
    let opts = WriterOptions {
        batching,
        ..WriterOptions::default()
    };
    let t0 = Instant::now();
    let mut writer = RerunWriter::new(rec, opts);
    let mut last_flush = Instant::now();
    for (key, bytes) in msgs {
        match Event::decode(key, bytes, 1_700_000_000_000_000_000) {
            Ok(Some(ev)) => writer.handle(&ev),
            Ok(None) => {}
            Err(e) => panic!("synthetic payload does not decode: {e}"),
        }
        // As the sink worker does: send buffered columns every 50 ms.
        if last_flush.elapsed().as_millis() >= 50 {
            writer.flush_series();
            last_flush = Instant::now();
        }
    }
    writer.flush_series();
    let stats = writer.stats();
    if let Err(e) = writer.stream().flush_blocking() {
        panic!("flush failed: {e}");
    }
    drop(writer); // closes the file (footer)
    let seconds = t0.elapsed().as_secs_f64();
    assert_eq!(stats.errors, 0, "{name}: rerun errors");
    let bytes = file
        .and_then(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .unwrap_or(0);
    CaseResult {
        name,
        events: stats.events,
        rows: stats.rows,
        seconds,
        bytes,
    }
}

struct E2e {
    published: u64,
    received: u64,
    per_sample_published: u64,
    per_sample: u64,
    dropped: u64,
    file_events: u64,
    publish_wall_s: f64,
    data_s: f64,
}

/// `logger::run` over loopback Zenoh with a paced publisher.
fn zenoh_end_to_end(
    msgs: &[(String, Vec<u8>)],
    data_s: f64,
    per_ms: usize,
    dir: &std::path::Path,
) -> E2e {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("tokio");
    rt.block_on(async {
        let (logger_session, port) = cpe_tests::net::open_listener().await;
        let pub_session = cpe_tests::net::open_peer(&[port]).await;
        let cancel = tokio_util::sync::CancellationToken::new();
        let opts = cpe_viewer::logger::LogOptions {
            robot: cpe_protocol::RobotPattern::All,
            save: Some(dir.join("e2e.rrd")),
            status_interval: Some(std::time::Duration::from_millis(200)),
            ..cpe_viewer::logger::LogOptions::default()
        };
        let task = tokio::spawn(cpe_viewer::logger::run(
            logger_session,
            opts,
            cancel.clone(),
        ));
        let timeout = std::time::Duration::from_secs(60);
        cpe_tests::viewer::wait_subscribed_all(&pub_session, msgs, timeout)
            .await
            .expect("the logger subscribes");
        let t0 = Instant::now();
        cpe_tests::viewer::publish(&pub_session, msgs, per_ms)
            .await
            .expect("publish");
        let publish_wall_s = t0.elapsed().as_secs_f64();
        let want = cpe_tests::viewer::per_sample_count(msgs);
        if let Err(e) = cpe_tests::viewer::wait_logged(&pub_session, want, timeout).await {
            eprintln!("{e:#}");
        }
        cancel.cancel();
        let report = task.await.expect("logger task").expect("logger");
        E2e {
            published: msgs.len() as u64,
            received: report.counts.received,
            per_sample_published: want,
            per_sample: report.counts.per_sample,
            dropped: report.dropped(),
            file_events: report.sinks.iter().map(|s| s.writer.events).sum(),
            publish_wall_s,
            data_s,
        }
    })
}

struct OfflineCase {
    name: &'static str,
    samples: u64,
    seconds: f64,
    writer_rows: u64,
    bytes: u64,
}

/// A capture to JSON lines, to a recording (with and without truth), and the bare core.
fn offline_cases(dir: &std::path::Path, reps: usize) -> (String, Vec<OfflineCase>) {
    use cpe_estimator::offline as est;
    let scenario = std::env::var("CPE_BENCH_OFFLINE_SCENARIO").unwrap_or_else(|_| "demo".into());
    let files = cpe_tests::offline::write_capture_files(dir, &scenario, 1).expect("capture");
    let cfg = cpe_protocol::config::RobotConfig::load(&files.config).expect("config");
    let pipeline = cfg.pipeline(None);
    let open = || std::fs::File::open(&files.wire).expect("capture");
    let mut best: Vec<OfflineCase> = Vec::new();
    let mut keep = |case: OfflineCase| match best.iter_mut().find(|b| b.name == case.name) {
        Some(b) if case.seconds < b.seconds => *b = case,
        Some(_) => {}
        None => best.push(case),
    };
    for _ in 0..reps.max(1) {
        // The bare core: decode and step, nothing written.
        let t0 = Instant::now();
        let s = est::estimate(&cfg, pipeline, &mut open(), |_| Ok(()), |_| {}).expect("core");
        keep(OfflineCase {
            name: "core only (decode + step)",
            samples: s.estimator.samples,
            seconds: t0.elapsed().as_secs_f64(),
            writer_rows: 0,
            bytes: 0,
        });
        // `cpe-estimator offline --output FILE`: the command's own `run` (the config loaded,
        // the capture read, the lines written to a temporary file and renamed), only the
        // process start and the argument parsing left out. A fresh file each time, as a user's
        // run: truncating the previous one would be timed too.
        let json = dir.join("offline.jsonl");
        let _ = std::fs::remove_file(&json);
        let t0 = Instant::now();
        est::run(est::OfflineArgs {
            capture: est::CaptureArgs {
                config: files.config.clone(),
                input: files.wire.clone(),
                pipeline: None,
                ignore_banner: false,
            },
            output: Some(json.clone()),
            force: false,
        })
        .expect("json");
        keep(OfflineCase {
            name: "capture → JSON (estimator)",
            samples: s.estimator.samples,
            seconds: t0.elapsed().as_secs_f64(),
            writer_rows: 0,
            bytes: std::fs::metadata(&json).map(|m| m.len()).unwrap_or(0),
        });
        // `cpe-viewer offline`, without and with the truth.
        for (name, truth) in [
            ("capture → .rrd (viewer)", None),
            ("capture + truth → .rrd", Some(files.truth.clone())),
        ] {
            let save = dir.join("offline.rrd");
            let report = cpe_viewer::offline::run(&cpe_viewer::offline::OfflineArgs {
                capture: cpe_estimator::offline::CaptureArgs {
                    config: files.config.clone(),
                    input: files.wire.clone(),
                    pipeline: None,
                    ignore_banner: false,
                },
                truth,
                save: save.clone(),
                force: true,
            })
            .expect("viewer offline");
            assert_eq!(report.writer.errors, 0, "{name}: rerun errors");
            keep(OfflineCase {
                name,
                samples: report.estimation.estimator.samples,
                seconds: report.wall_s,
                writer_rows: report.writer.rows,
                bytes: std::fs::metadata(&save).map(|m| m.len()).unwrap_or(0),
            });
        }
    }
    (scenario, best)
}

fn main() {
    let samples: u64 = std::env::var("CPE_BENCH_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    let robots: usize = std::env::var("CPE_BENCH_ROBOTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let msgs = synthetic_fleet(robots, samples);
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().to_owned();

    let file_stream = |name: &str| {
        let path = dir.join(name);
        let rec = RecordingStreamBuilder::new("cpe-bench")
            .save(&path)
            .expect("file sink");
        (rec, path)
    };
    let null_stream = || {
        let rec = RecordingStreamBuilder::new("cpe-bench")
            .buffered()
            .expect("stream");
        rec.set_sink(Box::new(rerun::sink::CallbackSink::new(|_msgs| {})));
        rec
    };

    let mut results = Vec::new();
    let (rec, path) = file_stream("per_row.rrd");
    results.push(run_case(
        "per-row → file (baseline)",
        &msgs,
        Batching::PerRow,
        rec,
        Some(&path),
    ));
    let (rec, path) = file_stream("columns.rrd");
    results.push(run_case(
        "columns → file",
        &msgs,
        Batching::Columns,
        rec,
        Some(&path),
    ));
    results.push(run_case(
        "columns → null sink",
        &msgs,
        Batching::Columns,
        null_stream(),
        None,
    ));
    let e2e_samples = 3000u64.min(samples);
    let e2e_msgs = synthetic_fleet(robots, e2e_samples);
    let per_ms = e2e_msgs.len().div_ceil(e2e_samples as usize);
    let e2e = zenoh_end_to_end(&e2e_msgs, e2e_samples as f64 / 1000.0, per_ms, &dir);
    let reps: usize = std::env::var("CPE_BENCH_OFFLINE_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let (offline_scenario, offline) = offline_cases(&dir, reps);
    let _ = std::fs::remove_dir_all(&dir);

    println!(
        "viewer bench: {robots} robots × {samples} samples ({} messages)",
        msgs.len()
    );
    println!(
        "{:<28} {:>10} {:>10} {:>8} {:>12} {:>12} {:>9}",
        "case", "events", "rows", "s", "rows/s", "events/s", "MB"
    );
    for r in &results {
        println!(
            "{:<28} {:>10} {:>10} {:>8.2} {:>12.0} {:>12.0} {:>9.1}",
            r.name,
            r.events,
            r.rows,
            r.seconds,
            r.rows as f64 / r.seconds,
            r.events as f64 / r.seconds,
            r.bytes as f64 / 1e6
        );
    }
    let kept_pace = e2e.publish_wall_s <= e2e.data_s * 1.10;
    let e2e_full_rate = e2e.received >= e2e.published
        && e2e.per_sample == e2e.per_sample_published
        && e2e.dropped == 0
        && e2e.file_events >= e2e.published
        && kept_pace;
    println!(
        "zenoh → logger → file, {robots} robots at 1 kHz for {:.1} s: published {}, received {}, written {}, dropped {}, publisher took {:.2} s ({})",
        e2e.data_s,
        e2e.published,
        e2e.received,
        e2e.file_events,
        e2e.dropped,
        e2e.publish_wall_s,
        if kept_pace { "kept pace" } else { "FELL BEHIND: back-pressure (publishes block) or a CPU-starved publisher" },
    );
    let base = &results[0];
    let main = &results[1];
    let rows_per_s = main.rows as f64 / main.seconds;
    let events_per_s = main.events as f64 / main.seconds;
    let speedup = (main.rows as f64 / main.seconds) / (base.rows as f64 / base.seconds);
    let robots_1khz_full_rate = (events_per_s / 4000.0).floor() as u64;
    println!("columns vs per-row: {speedup:.1}× rows/s; full rate for {robots_1khz_full_rate} robots at 1 kHz (target ≥ 20)");
    let per_s = |c: &OfflineCase| c.samples as f64 / c.seconds;
    let core = &offline[0];
    let json = &offline[1];
    println!(
        "offline, scenario {offline_scenario} ({} samples), best of {reps}:",
        core.samples
    );
    println!(
        "{:<28} {:>8} {:>12} {:>9} {:>9} {:>12} {:>9}",
        "case", "s", "samples/s", "vs JSON", "vs core", "rrd rows/s", "MB"
    );
    for c in &offline {
        println!(
            "{:<28} {:>8.3} {:>12.0} {:>8.2}× {:>8.2}× {:>12} {:>9.1}",
            c.name,
            c.seconds,
            per_s(c),
            per_s(c) / per_s(json),
            per_s(c) / per_s(core),
            if c.writer_rows > 0 {
                format!("{:.0}", c.writer_rows as f64 / c.seconds)
            } else {
                "-".into()
            },
            c.bytes as f64 / 1e6
        );
    }
    let offline_json: serde_json::Map<String, serde_json::Value> = offline
        .iter()
        .map(|c| {
            (
                c.name.to_owned(),
                serde_json::json!({
                    "samples_per_s": per_s(c).round(),
                    "ratio_vs_json": (per_s(c) / per_s(json) * 1000.0).round() / 1000.0,
                    "ratio_vs_core": (per_s(c) / per_s(core) * 1000.0).round() / 1000.0,
                    "rrd_rows_per_s": (c.writer_rows as f64 / c.seconds).round(),
                }),
            )
        })
        .collect();
    println!(
        "{}",
        serde_json::json!({
            "bench": "viewer_offline",
            "scenario": offline_scenario,
            "samples": core.samples,
            "reps": reps,
            "cases": offline_json,
        })
    );
    println!(
        "{}",
        serde_json::json!({
            "bench": "viewer",
            "rows_per_s": rows_per_s.round(),
            "events_per_s": events_per_s.round(),
            "baseline_rows_per_s": (base.rows as f64 / base.seconds).round(),
            "null_sink_rows_per_s": (results[2].rows as f64 / results[2].seconds).round(),
            "speedup_vs_per_row": (speedup * 100.0).round() / 100.0,
            "robots_1khz_full_rate": robots_1khz_full_rate,
            "robots": robots,
            "samples_per_robot": samples,
            "e2e_published": e2e.published,
            "e2e_received": e2e.received,
            "e2e_written": e2e.file_events,
            "e2e_dropped": e2e.dropped,
            "e2e_publish_wall_s": (e2e.publish_wall_s * 1000.0).round() / 1000.0,
            "e2e_full_rate": e2e_full_rate,
        })
    );
}
