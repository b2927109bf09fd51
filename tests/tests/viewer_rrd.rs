//! Rerun logger end to end: recordings read back with the official Python `rerun-sdk==0.36.3`
//! (`tests/python/check_rrd.py`; `$CPE_PYTHON` or `python3`). A missing rerun-sdk FAILS the
//! test with the install hint.
//!
//! * `demo_recording_reads_back_in_python`: the real pipeline (`cpe_demo::demo::run`: sim →
//!   pty → bridge → estimator → logger) for a few seconds; entities, blueprint, and the
//!   contact series ends near the truth.
//! * `logger_takes_every_robot_under_its_own_root`: `--robot '*'` with two synthetic robots.
//! * `rotation_writes_complete_numbered_files`: `--rotate-minutes` → several complete files,
//!   each with the blueprint.
//! * `absent_viewer_does_not_stall_the_file`: `--connect` to a closed port beside `--save`.

use std::time::Duration;

use cpe_protocol::RobotPattern;
use cpe_tests::net::{open_listener, open_peer, robot, ReservedPort};
use cpe_tests::viewer::{
    check_rrd, per_sample_count, publish, synthetic_fleet, synthetic_robot, wait_logged,
    wait_subscribed_all, SyntheticContact,
};
use cpe_viewer::logger::{self, LogOptions};
use cpe_viewer::sinks::Rotation;
use tokio_util::sync::CancellationToken;

/// The tests run one at a time: they are real-time pipelines on a 2-core machine, and a
/// starved simulator would fall behind the wall clock.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn demo_recording_reads_back_in_python() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let rrd = dir.join("demo.rrd");
    let opts = cpe_demo::demo::DemoOptions {
        seconds: None, // the whole scenario: approach, push, stop
        scenario: Some("straight_paper".into()),
        save: rrd.clone(),
        print: false,
        ..cpe_demo::demo::DemoOptions::default()
    };
    let report = tokio::time::timeout(
        Duration::from_secs(120),
        cpe_demo::demo::run(opts, CancellationToken::new()),
    )
    .await
    .expect("demo finishes")
    .expect("demo runs");
    assert!(
        report.samples > 5_000,
        "the estimator published {} contact samples",
        report.samples
    );
    eprintln!(
        "demo report: samples {} lost {} truth {} contacts {:?}",
        report.samples, report.lost, report.truth_samples, report.contacts
    );
    assert_eq!(report.log.dropped(), 0, "the file sink kept up");
    assert!(
        !report.contacts.is_empty(),
        "the scenario's contact was seen in the truth"
    );
    let c = report.contacts[0];
    assert!(
        c.est_from_left_m.is_some() && c.latency_s.is_some(),
        "the contact was detected: {c:?}"
    );

    let v = check_rrd(
        &rrd,
        &[
            "--robot",
            "r1",
            "--require-blueprint",
            "--require-truth",
            "--require-footer",
            "--min-t-s",
            "5",
        ],
    )
    .expect("python check");
    assert_eq!(v["ok"], true, "{v}");
    assert!(
        v["robots"]["r1"]["contact_rows"].as_u64().unwrap_or(0) > 1000,
        "{v}"
    );
}

/// Run the logger on its own session, publish `msgs` into it once it subscribes, and stop it
/// once its status says every per-sample message has arrived.
async fn run_logger_with(
    mut opts: LogOptions,
    msgs: Vec<(String, Vec<u8>)>,
    per_ms: usize,
) -> logger::LogReport {
    opts.status_interval = Some(Duration::from_millis(100));
    let (logger_session, port) = open_listener().await;
    let pub_session = open_peer(&[port]).await;
    let cancel = CancellationToken::new();
    let task = tokio::spawn(logger::run(logger_session, opts, cancel.clone()));
    wait_subscribed_all(&pub_session, &msgs, Duration::from_secs(15))
        .await
        .expect("the logger subscribes");
    publish(&pub_session, &msgs, per_ms).await.expect("publish");
    wait_logged(
        &pub_session,
        per_sample_count(&msgs),
        Duration::from_secs(60),
    )
    .await
    .expect("the logger receives everything");
    cancel.cancel();
    tokio::time::timeout(Duration::from_secs(60), task)
        .await
        .expect("logger stops after cancel")
        .expect("logger task")
        .expect("logger ran")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn logger_takes_every_robot_under_its_own_root() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let rrd = dir.join("fleet.rrd");
    let msgs = synthetic_fleet(2, 2500);
    let n = msgs.len() as u64;
    let opts = LogOptions {
        robot: RobotPattern::All,
        save: Some(rrd.clone()),
        ..LogOptions::default()
    };
    let report = run_logger_with(opts, msgs, 8).await;
    assert!(
        report.counts.received >= n,
        "received {} of {n}",
        report.counts.received
    );
    assert_eq!(report.counts.decode_errors, 0);
    assert_eq!(report.dropped(), 0);
    // Two robots, each with its own root, blueprint with both (≥ 8 views), estimates near truth.
    let v = check_rrd(
        &rrd,
        &[
            "--robot",
            "r1,r2",
            "--require-truth",
            "--require-blueprint",
            "--truth-tol-m",
            "0.005",
        ],
    )
    .expect("python check");
    assert_eq!(v["ok"], true, "{v}");
    assert!(
        (v["robots"]["r2"]["truth_m"].as_f64().unwrap_or(0.0) - 0.06).abs() < 1e-9,
        "{v}"
    );
}

/// The bridge's receive time of sample `i` in [`live_messages`] (1 ms apart).
const BRIDGE_T0_NS: u64 = 1_700_000_000_000_000_000;

/// The live logger's messages for a capture: what the bridge publishes for each sample (raw,
/// received 1 ms apart from [`BRIDGE_T0_NS`]), what `cpe-estimator run` publishes for it
/// (torque, contact, pose), the firmware text, and the truth merged in by MBED time.
fn live_messages(files: &cpe_tests::offline::CaptureFiles) -> Vec<(String, Vec<u8>)> {
    use cpe_estimator::offline::{estimate, Step};
    use cpe_protocol::keys;
    use cpe_protocol::msg::{LogMsg, RawMsg, TruthMsg};
    use cpe_protocol::wire::{Frame, LineDecoder};
    let cfg = cpe_protocol::config::RobotConfig::load(&files.config).expect("config");
    let r = cfg.robot.id.clone();
    let truth_text = std::fs::read_to_string(&files.truth).expect("truth");
    let mut truth = truth_text
        .lines()
        .map(|l| serde_json::from_str::<TruthMsg>(l).expect("truth line"))
        .peekable();
    fn json<T: serde::Serialize>(v: &T) -> Vec<u8> {
        serde_json::to_vec(v).expect("json")
    }
    let mut dec = LineDecoder::new();
    dec.extend(&std::fs::read(&files.wire).expect("capture"));
    let mut samples = std::iter::from_fn(|| dec.next_frame()).filter_map(|f| match f {
        Frame::Sample(s) => Some(s),
        _ => None,
    });
    let mut out = Vec::new();
    let mut i = 0u64;
    let mut input = std::fs::File::open(&files.wire).expect("capture");
    estimate(
        &cfg,
        cfg.pipeline(None),
        &mut input,
        |step| {
            match step {
                Step::Output(o) => {
                    let sample = samples.next().expect("one sample per output");
                    let rx = BRIDGE_T0_NS + i * 1_000_000;
                    i += 1;
                    out.push((keys::raw(&r), json(&RawMsg::new(&sample, rx))));
                    while let Some(t) = truth.next_if(|t| t.t_s <= o.torque.t_s + 1e-9) {
                        out.push((keys::truth(&r), json(&t)));
                    }
                    out.push((keys::torque(&r), json(&o.torque)));
                    out.push((keys::contact(&r), json(&o.contact)));
                    out.push((keys::pose(&r), json(&o.pose)));
                }
                Step::Text(text) => out.push((
                    keys::log(&r),
                    json(&LogMsg {
                        rx_unix_ns: BRIDGE_T0_NS + i * 1_000_000,
                        text: text.to_owned(),
                    }),
                )),
            }
            Ok(())
        },
        |_| {},
    )
    .expect("estimate");
    out
}

/// Entity paths of a recording, without the status counters (the live services publish theirs,
/// a capture has none).
fn drawn_entities(v: &serde_json::Value) -> Vec<String> {
    v["entity_paths"]
        .as_array()
        .expect("entity_paths")
        .iter()
        .filter_map(|p| p.as_str())
        .filter(|p| !p.contains("/status/"))
        .map(str::to_owned)
        .collect()
}

/// `cpe-viewer offline` on a simulated capture writes what the live logger writes for it: the
/// same entity paths (read back with rerun-sdk), the blueprint, a complete file; the truth
/// beside the estimate with `--truth`, and no truth entity without it.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn offline_recording_has_the_live_loggers_entities() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let files = cpe_tests::offline::write_capture_files(dir, "straight_paper", 3).expect("capture");
    let (with_truth, without_truth, live) = (
        dir.join("offline-truth.rrd"),
        dir.join("offline.rrd"),
        dir.join("live.rrd"),
    );
    let args = |truth: bool, save: &std::path::Path| cpe_viewer::offline::OfflineArgs {
        capture: cpe_estimator::offline::CaptureArgs {
            config: files.config.clone(),
            input: files.wire.clone(),
            pipeline: None,
            ignore_banner: false,
        },
        truth: truth.then(|| files.truth.clone()),
        save: save.to_owned(),
        force: false,
    };
    let report = cpe_viewer::offline::run(&args(true, &with_truth)).expect("offline with truth");
    eprintln!("{}", report.describe(&with_truth));
    assert_eq!(report.estimation.estimator.samples, files.samples);
    assert_eq!(report.truth_rows, files.samples, "one truth row per sample");
    assert!(report.estimation.estimator.contacts >= 1, "{report:?}");
    assert_eq!(report.writer.errors, 0);
    let bare = cpe_viewer::offline::run(&args(false, &without_truth)).expect("offline");
    assert_eq!(bare.truth_rows, 0);

    // The live logger, over Zenoh, fed the same estimates.
    let msgs = live_messages(&files);
    let opts = LogOptions {
        robot: robot("r1").into(),
        save: Some(live.clone()),
        ..LogOptions::default()
    };
    let live_report = run_logger_with(opts, msgs, 24).await;
    assert_eq!(live_report.dropped(), 0);

    let required = [
        "--robot",
        "r1",
        "--require-blueprint",
        "--require-footer",
        "--require-truth",
        "--truth-tol-m",
        "0.03",
    ];
    let v_truth = check_rrd(&with_truth, &required).expect("offline recording with truth");
    let v_live = check_rrd(&live, &required).expect("live recording");
    assert_eq!(
        drawn_entities(&v_truth),
        drawn_entities(&v_live),
        "offline and live recordings differ in entities"
    );
    assert_eq!(
        v_truth["robots"]["r1"]["contact_rows"], v_live["robots"]["r1"]["contact_rows"],
        "the same contact series"
    );
    // The live recording has the bridge's clock on every per-sample entity; a capture has no
    // wall clock: the offline recording is on the MBED clock alone.
    for e in [
        "/r1/torque/left",
        "/r1/contact/from_left_m",
        "/r1/world/robot",
        "/r1/truth/force_n",
    ] {
        let live_t = &v_live["entity_timelines"][e];
        assert_eq!(
            *live_t,
            serde_json::json!(["bridge_time", "mbed_time", "rx_time"]),
            "live {e}"
        );
        let off_t = &v_truth["entity_timelines"][e];
        assert_eq!(*off_t, serde_json::json!(["mbed_time"]), "offline {e}");
    }
    assert_eq!(
        v_truth["timelines"],
        serde_json::json!(["mbed_time"]),
        "{v_truth}"
    );
    let max_t = v_truth["max_mbed_time_s"].as_f64().unwrap_or(0.0);
    // The last delivered sample's time (the stream may lose samples, so not samples × 1 ms).
    let truth_text = std::fs::read_to_string(&files.truth).expect("truth file");
    let last_truth: serde_json::Value =
        serde_json::from_str(truth_text.lines().last().expect("a truth line")).expect("json");
    let last_t = last_truth["t_s"].as_f64().expect("t_s");
    assert!(
        (max_t - last_t).abs() < 0.01,
        "the recording covers the capture on the MBED clock: {max_t} s vs {last_t} s"
    );
    let v_bare = check_rrd(
        &without_truth,
        &["--robot", "r1", "--require-blueprint", "--require-footer"],
    )
    .expect("offline recording without truth");
    let bare_entities = drawn_entities(&v_bare);
    assert!(
        bare_entities.iter().all(|p| !p.contains("truth")),
        "no truth entity without --truth: {bare_entities:?}"
    );
    let truth_entities: Vec<String> = drawn_entities(&v_truth)
        .into_iter()
        .filter(|p| p.contains("truth"))
        .collect();
    for p in [
        "/r1/truth/from_left_m",
        "/r1/truth/force_n",
        "/r1/world/truth_trajectory",
    ] {
        assert!(
            truth_entities.iter().any(|e| e == p),
            "{p} missing with --truth: {truth_entities:?}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn rotation_writes_complete_numbered_files() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let base = dir.join("long.rrd");
    let msgs = synthetic_robot(
        "r1",
        3500,
        SyntheticContact {
            start_s: 0.2,
            ..SyntheticContact::default()
        },
    );
    let opts = LogOptions {
        robot: robot("r1").into(),
        save: Some(base.clone()),
        rotation: Rotation {
            max_age: Some(Duration::from_millis(1000)),
            max_bytes: None,
        },
        ..LogOptions::default()
    };
    let report = run_logger_with(opts, msgs, 4).await;
    let files = report.files();
    assert!(files.len() >= 3, "3.5 s of data, 1 s per file: {files:?}");
    assert!(
        !base.exists(),
        "with rotation only numbered files are written"
    );
    let mut newest_t_s = 0.0f64;
    for (i, f) in files.iter().enumerate() {
        assert_eq!(*f, cpe_viewer::sinks::numbered_path(&base, i as u32 + 1));
        // Each file stands alone: complete (footer), with the blueprint and the static drawing.
        // The last one may hold only the tail (status lines after the data stopped).
        let mut args = vec!["--robot", "r1", "--require-footer", "--require-blueprint"];
        if i + 1 == files.len() {
            args.push("--statics-only");
        }
        let v = check_rrd(f, &args).expect("python check");
        assert_eq!(v["ok"], true, "{}: {v}", f.display());
        newest_t_s = newest_t_s.max(v["max_mbed_time_s"].as_f64().unwrap_or(0.0));
    }
    assert!(
        newest_t_s > 3.4,
        "the files together hold the data up to its end: {newest_t_s}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn absent_viewer_does_not_stall_the_file() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let rrd = dir.join("absent.rrd");
    // Nothing listens there, and no other test can start to while this is held: the viewer is
    // refused at once, every time.
    let closed = ReservedPort::new().expect("reserve a port");
    let msgs = synthetic_robot("r1", 2000, SyntheticContact::default());
    let n = msgs.len() as u64;
    let opts = LogOptions {
        robot: robot("r1").into(),
        save: Some(rrd.clone()),
        rerun: vec![format!("rerun+http://127.0.0.1:{}/proxy", closed.port())],
        queue_capacity: 1000,
        ..LogOptions::default()
    };
    let report = run_logger_with(opts, msgs, 4).await;
    assert!(
        report.counts.received >= n,
        "Zenoh delivered everything: {} of {n}",
        report.counts.received
    );
    let file = report
        .sinks
        .iter()
        .find(|s| s.name == "file")
        .expect("file sink");
    let remote = report
        .sinks
        .iter()
        .find(|s| s.name == "remote")
        .expect("remote sink");
    assert_eq!(
        file.queue.dropped, 0,
        "the file sink is not held back by the absent viewer"
    );
    assert!(
        file.writer.events >= n,
        "file wrote {} of {n} events",
        file.writer.events
    );
    // Whatever the remote sink could not take is counted, never silently lost.
    let q = remote.queue;
    assert!(
        q.pushed >= n,
        "remote was offered every event: {} of {n}",
        q.pushed
    );
    assert_eq!(
        q.pushed,
        q.popped + q.dropped + q.len as u64,
        "every event written, queued or counted as dropped: {q:?}"
    );
    assert!(
        remote.abandoned || q.len == 0,
        "a remote sink that finished drained its queue: {remote:?}"
    );
    eprintln!(
        "absent viewer: remote queue {q:?}, abandoned {}",
        remote.abandoned
    );
    let v = check_rrd(
        &rrd,
        &["--robot", "r1", "--require-truth", "--require-footer"],
    )
    .expect("python check");
    assert_eq!(v["ok"], true, "{v}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn decimate_keeps_one_in_n_per_sample_messages() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let rrd = dir.join("dec.rrd");
    let samples = 2000u64;
    let msgs = synthetic_robot("r1", samples, SyntheticContact::default());
    let per_sample = samples * 4; // torque, pose, contact, truth
    let opts = LogOptions {
        robot: robot("r1").into(),
        save: Some(rrd.clone()),
        decimate: 10,
        ..LogOptions::default()
    };
    let report = run_logger_with(opts, msgs, 4).await;
    assert_eq!(
        report.counts.decimated,
        per_sample - per_sample / 10,
        "9 in 10 per-sample messages skipped"
    );
    let file = report
        .sinks
        .iter()
        .find(|s| s.name == "file")
        .expect("file sink");
    let others = report.counts.received - per_sample; // status and text lines are never decimated
    assert_eq!(file.writer.events, per_sample / 10 + others);
    let v = check_rrd(&rrd, &["--robot", "r1", "--require-truth"]).expect("python check");
    assert_eq!(v["ok"], true, "{v}");
    let rows = v["robots"]["r1"]["truth_rows"].as_u64().unwrap_or(0);
    assert!(
        (90..=110).contains(&rows),
        "1 s of contact at 1 kHz / 10 ≈ 100 truth rows, got {rows}"
    );
}

/// A child in a process group of its own, ended with its children (`python -m rerun` runs the
/// real viewer binary as a subprocess) by SIGTERM to the group when dropped, also on a panic.
struct ProcessGroup(std::process::Child);

impl ProcessGroup {
    fn spawn(command: &mut std::process::Command) -> Self {
        use std::os::unix::process::CommandExt;
        Self(
            command
                .process_group(0)
                .spawn()
                .expect("start `python -m rerun` (pip install -r tests/python/requirements.txt)"),
        )
    }
}

impl Drop for ProcessGroup {
    fn drop(&mut self) {
        let group = format!("-{}", self.0.id());
        let _ = std::process::Command::new("kill")
            .args(["-TERM", "--", &group])
            .status();
        let _ = self.0.wait();
    }
}

/// `--rerun URL` really reaches a Rerun viewer: the official `rerun` CLI (from the
/// rerun-sdk wheel, `python -m rerun`) runs as a gRPC server saving what it receives.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn connect_streams_to_a_real_rerun_server() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let received = dir.join("received.rrd");
    // rerun's server binds the port it is given and cannot report one the OS picked: the port is
    // held for it (a reservation the server's own bind shares, `ReservedPort`), so no other
    // test takes it before the server listens.
    let reserved = ReservedPort::new().expect("reserve a port");
    let port = reserved.port();
    let py = cpe_tests::net::python();
    let _ = std::process::Command::new(&py)
        .args(["-m", "rerun", "analytics", "disable"])
        .output();
    let server = ProcessGroup::spawn(
        std::process::Command::new(&py)
            .args([
                "-m",
                "rerun",
                "--serve-grpc",
                "--bind",
                "127.0.0.1",
                "--port",
            ])
            .arg(port.to_string())
            .arg("--save")
            .arg(&received)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null()),
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while tokio::net::TcpStream::connect(("127.0.0.1", port))
        .await
        .is_err()
    {
        assert!(
            std::time::Instant::now() < deadline,
            "the rerun server never listened on {port}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let msgs = synthetic_robot("r1", 2000, SyntheticContact::default());
    let opts = LogOptions {
        robot: robot("r1").into(),
        rerun: vec![format!("rerun+http://127.0.0.1:{port}/proxy")],
        ..LogOptions::default()
    };
    let report = run_logger_with(opts, msgs, 4).await;
    let remote = report
        .sinks
        .iter()
        .find(|s| s.name == "remote")
        .expect("remote sink");
    assert!(
        !remote.abandoned,
        "a live viewer accepts the stream: {remote:?}"
    );
    assert_eq!(remote.queue.dropped, 0);
    // The server saves as it receives: poll its file until it holds the whole stream.
    let args = ["--robot", "r1", "--require-truth", "--require-blueprint"];
    let mut v = serde_json::Value::Null;
    for _ in 0..60 {
        if let Ok(got) = check_rrd(&received, &args) {
            v = got;
            if v["ok"] == true {
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    drop(server);
    drop(reserved);
    assert_eq!(v["ok"], true, "what the viewer received: {v}");
}
