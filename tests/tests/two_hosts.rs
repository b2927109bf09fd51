//! The robot and the lab PC as two hosts (issue 9, part 1): two network namespaces joined by
//! a veth pair, each with its own address. Only these namespaces are the test's targets.
//!
//! * Robot: the simulated robot writes wire lines into a pseudo-terminal pair (`socat`);
//!   `cpe-bridge serial` reads it and is the Zenoh router (listening on loopback and on the
//!   robot's veth address, `--lossy-interface` on the veth); `cpe-estimator run` is its client
//!   over loopback.
//! * Lab: `cpe-viewer log --save`, a second logger that starts late, and `cpe-estimator query`,
//!   all clients of the robot's router over the veth.
//!
//! The link is congested (`tbf` just above the stream's need, a 20 ms latency limit: it
//! queues and drops real packets), then cut for 10 s (`ip link set … down`). Checked:
//! * the estimator lost no raw sample because of the link: its seq gaps are exactly the
//!   simulated firmware's own (the bridge's), and the bridge dropped nothing;
//! * the lab's `.rrd` has every `contact` and `pose` sample the estimator published, the
//!   outage's included (recovered from the estimator's cache), in order, without duplicates;
//! * every `torque` sample is either in the `.rrd` or counted as missed in the logger's status;
//! * the late logger starts with the last `--history-s` seconds of `contact` and `pose`;
//! * `query` answers within its timeout while the link is congested, and fails clearly within
//!   it during the cut.
//!
//! The second test runs the same with the lean lab recording (`cpe-viewer log --lean`: the
//! estimates from the estimator's batches, no `raw`).
//!
//! It also prints the cache's memory (the estimator's resident memory once the cache is full,
//! against the same process just after start).
//!
//! Skips with a message where namespaces cannot be made (not root). Every child is killed and
//! both namespaces removed by drop guards, also when an assertion fails.

use std::collections::BTreeSet;
use std::path::Path;
use std::time::{Duration, Instant};

use cpe_tests::netns::TwoHosts;
use cpe_tests::process::{bin, rss_kb, Child};

/// 50 s of free motion of the worn robot: speeds both ways, turns, arcs. Its firmware drops
/// samples on purpose, so "no gap caused by the link" is checked against gaps it made itself.
const SCENARIO: &str = "calibration";
const SEED: u64 = 11;
/// The router's port, on both of the robot's addresses.
const PORT: u16 = 7447;
/// `--history-s` of the late logger.
const LATE_HISTORY_S: f64 = 20.0;
/// `cpe-estimator query --timeout-ms`.
const QUERY_TIMEOUT_MS: u64 = 3000;

const CONTACT: &str = "/r1/contact/force_n";
const POSE: &str = "/r1/pose/speed";
const TORQUE: &str = "/r1/torque/left";

/// Sleep until `at` after `start`.
fn sleep_until(start: Instant, at: Duration) {
    let now = start.elapsed();
    if at > now {
        std::thread::sleep(at - now);
    }
}

/// The value of `key=N` in a tracing line that contains `marker`.
fn field(log: &str, marker: &str, key: &str) -> Option<u64> {
    let line = log.lines().rev().find(|l| l.contains(marker))?;
    let pat = format!("{key}=");
    let at = line.find(&pat)? + pat.len();
    line[at..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect::<String>()
        .parse()
        .ok()
}

/// One `cpe-estimator query` from namespace `ns`: (exit ok, stdout, stderr, how long it took).
fn query(ns: &str, endpoint: &str) -> (bool, String, String, Duration) {
    let started = Instant::now();
    let out = TwoHosts::command_with(
        ns,
        bin("cpe-estimator"),
        &[
            "query",
            "r1",
            "--mode",
            "client",
            "--connect",
            endpoint,
            "--timeout-ms",
            &QUERY_TIMEOUT_MS.to_string(),
        ],
    )
    .env("NO_COLOR", "1")
    .output()
    .expect("run cpe-estimator query");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        started.elapsed(),
    )
}

/// How far the estimator on the robot is behind the simulated robot: the time since the run
/// started less the newest contact's `t_s` (the MBED clock since the first sample), asked on
/// the robot's loopback. A robot held up by its lab link would fall behind here.
fn robot_lag(hosts: &TwoHosts, local: &str, start: Instant) -> f64 {
    let (ok, out, err, _) = query(&hosts.robot, local);
    let now_s = start.elapsed().as_secs_f64();
    assert!(ok, "query on the robot itself answers: {err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("latest as JSON");
    let t_s = v["contact"]["t_s"].as_f64().expect("latest contact t_s");
    now_s - t_s
}

/// What a recording holds of each series.
struct Series {
    rows: u64,
    duplicates: u64,
    out_of_order: u64,
    /// For the report only: rerun may order a chunk's rows by another timeline than mbed_time
    /// (the bridge's receive time, extrapolated for rows whose raw sample the link dropped),
    /// so the file's row order is not the delivery order; the logger counts that
    /// (`out_of_order` in its final counters).
    out_of_order_at: String,
    first_s: f64,
    times_ms: BTreeSet<i64>,
}

fn series_of(rrd: &Path) -> std::collections::HashMap<String, Series> {
    let v = cpe_tests::viewer::check_rrd(
        rrd,
        &[
            "--robot",
            "r1",
            "--series-stats",
            &[CONTACT, POSE, TORQUE].join(","),
            "--series-times",
        ],
    )
    .unwrap_or_else(|e| panic!("python check of {}: {e:#}", rrd.display()));
    [CONTACT, POSE, TORQUE]
        .into_iter()
        .map(|path| {
            let s = &v["series"][path];
            let series = Series {
                rows: s["rows"].as_u64().unwrap_or(0),
                duplicates: s["duplicates"].as_u64().unwrap_or(0),
                out_of_order: s["out_of_order"].as_u64().unwrap_or(0),
                out_of_order_at: s["out_of_order_at"].to_string(),
                first_s: s["first_s"].as_f64().unwrap_or(f64::NAN),
                times_ms: s["times_ms"]
                    .as_array()
                    .map(|a| a.iter().filter_map(serde_json::Value::as_i64).collect())
                    .unwrap_or_default(),
            };
            (path.to_owned(), series)
        })
        .collect()
}

#[test]
fn a_congested_then_cut_lab_link_loses_nothing_on_the_robot_or_in_the_lab_recording() {
    congested_then_cut(false);
}

/// The same link, the same checks, with the lean lab recording (docs/interface.md, "Batches"):
/// the loggers take `--lean` (the estimates from `batch/…`, no `raw`), and the estimator keeps
/// no per-sample estimates (`--cache-samples 0`, the setting docs/interface.md gives for a lean
/// lab), the batches' 30 s carrying the recovery.
#[test]
fn a_lean_lab_recording_over_the_same_link_loses_nothing_either() {
    congested_then_cut(true);
}

fn congested_then_cut(lean: bool) {
    if !cpe_tests::env::require(&["socat"], "socat") {
        return;
    }
    let Some(hosts) = TwoHosts::create() else {
        return;
    };
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let cfg = dir.join("r1.toml");
    std::fs::write(
        &cfg,
        cpe_tests::service::config(SCENARIO, "r1", SEED)
            .to_toml_string()
            .expect("config as TOML"),
    )
    .expect("write the config");
    let (sim_port, bridge_port) = (dir.join("mbed-sim"), dir.join("mbed"));
    let local = format!("tcp/127.0.0.1:{PORT}");
    let remote = format!("tcp/{}:{PORT}", hosts.robot_ip);
    let path = |p: &Path| p.display().to_string();

    // ---- The robot.
    let mut socat = Child::start(
        TwoHosts::command_with(
            &hosts.robot,
            Path::new("socat"),
            &[
                "-d",
                "-d",
                &format!("pty,raw,echo=0,link={}", path(&sim_port)),
                &format!("pty,raw,echo=0,link={}", path(&bridge_port)),
            ],
        ),
        dir.join("socat.stderr"),
        None,
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while !(sim_port.exists() && bridge_port.exists()) {
        assert!(
            Instant::now() < deadline && socat.is_running(),
            "socat made no pty pair: {}",
            socat.stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut bridge = Child::start(
        TwoHosts::command_with(
            &hosts.robot,
            bin("cpe-bridge"),
            &[
                "serial",
                "--port",
                &path(&bridge_port),
                "--baud",
                "921600",
                "--robot",
                "r1",
                "--mode",
                "router",
                "--listen",
                &local,
                "--listen",
                &remote,
                "--lossy-interface",
                &hosts.robot_if,
            ],
        ),
        dir.join("bridge.stderr"),
        Some(dir.join("bridge.stdout")),
    );
    let mut estimator = Child::start(
        TwoHosts::command_with(
            &hosts.robot,
            bin("cpe-estimator"),
            &[
                "run",
                "--config",
                &path(&cfg),
                "--mode",
                "client",
                "--connect",
                &local,
                "--cache-samples",
                if lean { "0" } else { "30000" },
            ],
        ),
        dir.join("estimator.stderr"),
        None,
    );
    estimator.wait_stderr(
        "estimator service running",
        Duration::from_secs(30),
        "the estimator",
    );

    // ---- The lab.
    let rrd = dir.join("lab.rrd");
    let logger_args = |file: &Path, history_s: f64| {
        vec![
            "log".to_owned(),
            "--robot".to_owned(),
            "r1".to_owned(),
            "--save".to_owned(),
            path(file),
            "--history-s".to_owned(),
            history_s.to_string(),
            "--mode".to_owned(),
            "client".to_owned(),
            "--connect".to_owned(),
            remote.clone(),
        ]
        .into_iter()
        .chain(lean.then(|| "--lean".to_owned()))
        .collect::<Vec<_>>()
    };
    let spawn_logger = |file: &Path, history_s: f64, name: &str| {
        let args = logger_args(file, history_s);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        Child::start(
            TwoHosts::command_with(&hosts.lab, bin("cpe-viewer"), &args),
            dir.join(format!("{name}.stderr")),
            None,
        )
    };
    let mut logger = spawn_logger(&rrd, 30.0, "logger");
    logger.wait_stderr(
        "logging to rerun",
        Duration::from_secs(30),
        "the lab logger",
    );
    // Its subscriptions reach the router across the link: its liveliness token, declared after
    // them, is seen through the router from the lab.
    let script = cpe_tests::net::workspace_root().join("tests/python/wait_alive.py");
    let alive = TwoHosts::command(&hosts.lab, cpe_tests::net::python())
        .arg(&script)
        .args(["--connect", &remote, "--robot", "r1", "--service", "viewer"])
        .args(["--timeout-s", "30"])
        .output()
        .expect("run tests/python/wait_alive.py");
    assert!(
        alive.status.success(),
        "the lab logger's token never reached the robot's router ({}): {}\n{}",
        alive.status,
        String::from_utf8_lossy(&alive.stderr),
        logger.stderr()
    );

    // ---- The run: the simulated robot, in real time.
    let mut sim = Child::start(
        TwoHosts::command_with(
            &hosts.robot,
            bin("cpe-bridge"),
            &[
                "sim",
                "--scenario",
                SCENARIO,
                "--seed",
                &SEED.to_string(),
                "--robot",
                "r1",
                "--serial-out",
                &path(&sim_port),
                "--baud",
                "921600",
                "--mode",
                "client",
                "--connect",
                &local,
            ],
        ),
        dir.join("sim.stderr"),
        Some(dir.join("sim.stdout")),
    );
    let start = Instant::now();

    sleep_until(start, Duration::from_secs(2));
    let rss_start_kb = rss_kb(estimator.id());
    let tx0 = hosts.robot_tx_bytes().expect("tx bytes");
    sleep_until(start, Duration::from_secs(4));
    let need_bytes_s = hosts
        .robot_tx_bytes()
        .expect("tx bytes")
        .saturating_sub(tx0)
        / 2;
    assert!(
        need_bytes_s > 10_000,
        "the lab link carries the stream ({need_bytes_s} B/s): {}",
        logger.stderr()
    );

    // Congestion: just above the stream's need, a short latency limit.
    let rate_kbit = need_bytes_s * 8 * 102 / 100 / 1000;
    hosts.congest(rate_kbit, 3_000, 1).expect("tbf");
    sleep_until(start, Duration::from_secs(7));
    let congested = query(&hosts.lab, &remote);
    let robot_lag_congested = robot_lag(&hosts, &local, start);
    sleep_until(start, Duration::from_secs(11));
    let qdisc = hosts.qdisc_stats().expect("qdisc stats");
    hosts.uncongest().expect("remove tbf");
    eprintln!(
        "congestion: tbf {rate_kbit} kbit/s for a need of {} kbit/s: {} packets sent, {} dropped, {} over the limit",
        need_bytes_s * 8 / 1000,
        qdisc.sent_packets,
        qdisc.dropped,
        qdisc.overlimits
    );

    // The cut: 10 s with the robot's end down.
    sleep_until(start, Duration::from_secs(14));
    hosts.cut().expect("link down");
    let cut_at = start.elapsed();
    sleep_until(start, Duration::from_secs(17));
    let during_cut = query(&hosts.lab, &remote);
    let robot_lag_cut = robot_lag(&hosts, &local, start);
    sleep_until(start, cut_at + Duration::from_secs(10));
    hosts.restore().expect("link up");
    eprintln!("cut: {:.1} s", (start.elapsed() - cut_at).as_secs_f64());

    // A logger that starts late.
    sleep_until(start, Duration::from_secs(32));
    let late_rrd = dir.join("late.rrd");
    let late_started = Instant::now();
    let mut late = spawn_logger(&late_rrd, LATE_HISTORY_S, "late");

    sleep_until(start, Duration::from_secs(46));
    let rss_full_kb = rss_kb(estimator.id());

    // The scenario ends by itself (50 s); then let the last outputs reach the lab.
    assert!(
        sim.wait(Duration::from_secs(40)).is_some(),
        "the simulated robot did not finish: {}",
        sim.stderr()
    );
    let late_for = late_started.elapsed();
    // Wall clock, kept: the loggers recover what the cut link lost from the estimator's cache;
    // nothing outside the namespaces signals when that recovery is complete.
    std::thread::sleep(Duration::from_secs(3));

    for (child, what) in [(&mut late, "late logger"), (&mut logger, "lab logger")] {
        assert!(
            child.interrupt(Duration::from_secs(60)).is_some(),
            "the {what} did not stop on SIGINT: {}",
            child.stderr()
        );
    }
    assert!(
        estimator.interrupt(Duration::from_secs(20)).is_some(),
        "the estimator did not stop: {}",
        estimator.stderr()
    );
    assert!(
        bridge.interrupt(Duration::from_secs(20)).is_some(),
        "the bridge did not stop: {}",
        bridge.stderr()
    );
    socat.kill();

    // ---- The robot lost nothing because of the link.
    let est_log = estimator.stderr();
    for line in est_log
        .lines()
        .filter(|l| l.contains(" WARN ") || l.contains(" ERROR "))
    {
        eprintln!("estimator: {line}");
    }
    let samples = field(&est_log, "robot done", "samples").expect("the estimator's final counters");
    let est_lost = field(&est_log, "robot done", "lost").expect("lost");
    let bridge_stats: serde_json::Value = serde_json::from_str(bridge.stdout().trim())
        .unwrap_or_else(|e| {
            panic!(
                "the bridge's final counters ({e}): {:?} {}",
                bridge.stdout(),
                bridge.stderr()
            )
        });
    let u = |k: &str| bridge_stats[k].as_u64().unwrap_or(u64::MAX);
    eprintln!(
        "robot: the bridge published {} samples (firmware gaps {}, dropped {}); the estimator estimated {samples} (gaps {est_lost})",
        u("samples"),
        u("lost"),
        u("dropped")
    );
    assert_eq!(u("dropped"), 0, "the bridge's queue never overflowed");
    assert_eq!(
        samples,
        u("samples"),
        "the estimator estimated every sample the bridge published"
    );
    assert_eq!(
        est_lost,
        u("lost"),
        "the estimator's seq gaps are the firmware's own, none from the link"
    );
    assert!(samples > 40_000, "the run lasted ({samples} samples)");

    // ---- The lab recording is complete.
    if let Ok(keep) = std::env::var("CPE_KEEP_RRD") {
        let _ = std::fs::copy(&rrd, format!("{keep}/lab.rrd"));
        let _ = std::fs::copy(&late_rrd, format!("{keep}/late.rrd"));
    }
    let lab = series_of(&rrd);
    let log = logger.stderr();
    let missed = field(&log, "logger stopped", "missed").expect("the logger's final counters");
    let out_of_order = field(&log, "logger stopped", "out_of_order").expect("out_of_order");
    assert_eq!(
        out_of_order, 0,
        "the logger received every estimate stream in order: {log}"
    );
    for path in [CONTACT, POSE] {
        let s = &lab[path];
        eprintln!(
            "lab .rrd {path}: {} rows of {samples}, {} duplicates ({} rows before an earlier one in the file: {})",
            s.rows, s.duplicates, s.out_of_order, s.out_of_order_at
        );
        assert_eq!(s.duplicates, 0, "{path}: no duplicates");
        assert_eq!(
            s.rows, samples,
            "{path}: every sample the estimator published is in the lab's .rrd (the cut's too): {log}"
        );
    }
    assert_eq!(
        lab[CONTACT].times_ms, lab[POSE].times_ms,
        "contact and pose rows sit at the same MBED times (none misplaced)"
    );
    assert!(
        lab[TORQUE].times_ms.is_subset(&lab[CONTACT].times_ms),
        "every torque row sits at the time of a contact row"
    );
    let torque = &lab[TORQUE];
    eprintln!(
        "lab .rrd {TORQUE}: {} rows, {missed} counted missed, of {samples}",
        torque.rows
    );
    assert_eq!(
        torque.rows + missed,
        samples,
        "every torque sample is in the .rrd or counted as missed: {log}"
    );

    // ---- The late logger got the history it asked for, then everything live.
    let late_series = series_of(&late_rrd);
    let contact = &lab[CONTACT].times_ms;
    let last_ms = *contact.last().expect("contacts");
    let late_start_ms = last_ms - late_for.as_millis() as i64;
    for path in [CONTACT, POSE] {
        let s = &late_series[path];
        let back_s = (late_start_ms as f64 - s.first_s * 1e3) / 1e3;
        eprintln!(
            "late .rrd {path}: {} rows from {back_s:.1} s before it started (asked {LATE_HISTORY_S} s)",
            s.rows
        );
        assert_eq!(s.duplicates, 0, "{path}: late, no duplicates");
        assert!(
            (LATE_HISTORY_S - 2.0..=LATE_HISTORY_S + 3.0).contains(&back_s),
            "{path}: the late logger starts about {LATE_HISTORY_S} s back, not {back_s:.1} s: {}",
            late.stderr()
        );
        let first_ms = s.times_ms.first().copied().unwrap_or(i64::MAX);
        let expected: BTreeSet<i64> = lab[path].times_ms.range(first_ms..).copied().collect();
        let lost: Vec<i64> = expected.difference(&s.times_ms).copied().take(20).collect();
        assert!(
            lost.is_empty(),
            "{path}: from its first sample on, the late logger has every sample; it lacks (ms) {lost:?}: {}",
            late.stderr()
        );
        assert_eq!(s.times_ms, expected, "{path}: and nothing else");
    }

    assert_eq!(
        field(&late.stderr(), "logger stopped", "out_of_order"),
        Some(0),
        "the late logger received every stream in order: {}",
        late.stderr()
    );

    // ---- Queries: answered while congested, a clear failure during the cut.
    let timeout = Duration::from_millis(QUERY_TIMEOUT_MS);
    eprintln!(
        "query while congested: {:?} in {:?}; during the cut: {:?} in {:?}",
        congested.0, congested.3, during_cut.0, during_cut.3
    );
    assert!(
        congested.0 && congested.1.contains("\"contact\""),
        "query answers while the link is congested: {} {}",
        congested.1,
        congested.2
    );
    assert!(congested.3 <= timeout + Duration::from_secs(1));
    assert!(
        !during_cut.0,
        "query fails during the cut: {}",
        during_cut.1
    );
    assert!(
        during_cut.2.contains("within 3000 ms"),
        "it says why: {}",
        during_cut.2
    );
    assert!(
        during_cut.3 <= timeout + Duration::from_secs(2),
        "it fails within its timeout: {:?}",
        during_cut.3
    );

    // ---- The robot was never held up by its lab link.
    eprintln!(
        "the estimator on the robot was {robot_lag_congested:.3} s behind the robot while the link was congested, {robot_lag_cut:.3} s during the cut"
    );
    for lag in [robot_lag_congested, robot_lag_cut] {
        assert!(
            lag < 1.0,
            "the estimator keeps up with the robot whatever the lab link does: {lag:.3} s behind"
        );
    }

    // ---- The congestion was real, and what the cache costs.
    assert!(
        qdisc.overlimits > 0,
        "tbf held packets back (the link was at its rate): {qdisc:?}"
    );
    if let (Some(a), Some(b)) = (rss_start_kb, rss_full_kb) {
        eprintln!(
            "estimator memory: {a} kB at 2 s, {b} kB with the caches full ({}): +{} kB",
            if lean {
                "30 s of the contact and pose batches only"
            } else {
                "30 000 contact + 30 000 pose, 30 s of their batches"
            },
            b.saturating_sub(a)
        );
    }
}
