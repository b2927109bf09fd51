//! The README's one-host recipe, with no Zenoh flag at all: `cpe-bridge sim --robot r1` (the
//! robot's router on 127.0.0.1:7447 by default), `cpe-estimator run --config r1.toml` and
//! `cpe-estimator query r1` (both connecting there by default) find each other, and the query
//! answers within 5 s of the bridge's start.
//!
//! The defaults bind the fixed port 7447, so everything runs in a network namespace of its own
//! (only `lo`, up): the machine and the tests running beside this one are untouched. Not root:
//! skipped, saying so.

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use cpe_tests::netns::OneHost;
use cpe_tests::process::{bin, Child};

/// Wait until `child`'s stderr contains `text`, or fail with its log.
fn wait_logged(child: &mut Child, text: &str, deadline: Instant) -> String {
    loop {
        let log = child.stderr();
        if log.contains(text) {
            return log;
        }
        assert!(child.is_running(), "exited before logging {text:?}:\n{log}");
        assert!(Instant::now() < deadline, "no {text:?} in time:\n{log}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The line of `log` that contains `text`.
fn line_with<'a>(log: &'a str, text: &str) -> &'a str {
    log.lines()
        .find(|l| l.contains(text))
        .unwrap_or_else(|| panic!("no line with {text:?} in:\n{log}"))
}

#[test]
fn the_readme_one_host_recipe_needs_no_zenoh_flag() {
    let Some(host) = OneHost::create() else {
        return;
    };
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let config = dir.join("r1.toml");
    let nominal = cpe_sim::Simulator::new("straight_center", 1)
        .expect("scenario")
        .nominal_config(cpe_tests::net::robot("r1"));
    std::fs::write(&config, nominal.to_toml_string().expect("toml")).expect("write r1.toml");
    let config = config.to_str().expect("utf-8 path");

    let start = Instant::now();
    let deadline = start + Duration::from_secs(5);
    let spawn = |program: &str, args: &[&str], log: &Path| {
        let mut cmd = host.command(bin(program));
        cmd.args(args);
        Child::start(cmd, log.to_path_buf(), None)
    };
    let mut bridge = spawn(
        "cpe-bridge",
        &["sim", "--robot", "r1"],
        &dir.join("bridge.err"),
    );
    let mut estimator = spawn(
        "cpe-estimator",
        &["run", "--config", config],
        &dir.join("estimator.err"),
    );

    // The addresses really used are in the log: the bridge is the router on 7447, the
    // estimator a peer that connects there.
    let log = wait_logged(&mut bridge, "zenoh session open", deadline);
    let open = line_with(&log, "zenoh session open");
    assert!(open.contains("mode=router"), "{open}");
    assert!(open.contains("tcp/127.0.0.1:7447"), "{open}");
    let log = wait_logged(&mut estimator, "estimator service running", deadline);
    let open = line_with(&log, "zenoh session open");
    assert!(open.contains("mode=peer"), "{open}");
    assert!(open.contains(r#"connect=["tcp/127.0.0.1:7447"]"#), "{open}");

    // Ask until an estimate comes back (an estimator that has no sample yet answers with an
    // error), within 5 s of the bridge's start.
    let answer = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "no answer within 5 s of the start\nbridge:\n{}\nestimator:\n{}",
            bridge.stderr(),
            estimator.stderr()
        );
        let out = host
            .command(bin("cpe-estimator"))
            .args(["query", "r1", "--timeout-ms"])
            .arg(left.as_millis().max(1).to_string())
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .output()
            .expect("run cpe-estimator query");
        if out.status.success() {
            break String::from_utf8_lossy(&out.stdout).into_owned();
        }
        let err = String::from_utf8_lossy(&out.stderr);
        // Connected, but no sample yet: that is the only failure allowed before the deadline.
        assert!(
            err.contains("no sample received yet"),
            "query failed for another reason: {err}\nbridge:\n{}\nestimator:\n{}",
            bridge.stderr(),
            estimator.stderr()
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let json: serde_json::Value =
        serde_json::from_str(answer.lines().next().expect("one line")).expect("json answer");
    assert_eq!(json["robot"], "r1", "{json}");
    assert!(json["contact"].is_object(), "{json}");
    assert!(start.elapsed() < Duration::from_secs(5));

    // Nothing was left waiting: neither side warned that it is waiting for the other.
    for (name, child) in [("bridge", &bridge), ("estimator", &estimator)] {
        let log = child.stderr();
        for waiting in [
            "nothing answers",
            "no zenoh router answers",
            "no estimator for",
            "no raw sample",
        ] {
            assert!(!log.contains(waiting), "{name} said {waiting:?}:\n{log}");
        }
    }
    estimator.interrupt(Duration::from_secs(10));
    bridge.interrupt(Duration::from_secs(10));
}

/// A bridge for robot r2 and an estimator configured for r1, on one router: each side says,
/// once and at WARN, that its counterpart is missing and which robot the other side serves.
/// (Explicit ports: no namespace needed.)
#[test]
fn a_robot_id_mismatch_is_said_on_both_sides() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let config = dir.join("r1.toml");
    let nominal = cpe_sim::Simulator::new("straight_center", 1)
        .expect("scenario")
        .nominal_config(cpe_tests::net::robot("r1"));
    std::fs::write(&config, nominal.to_toml_string().expect("toml")).expect("write r1.toml");
    let mut bridge = Child::spawn(
        &bin("cpe-bridge"),
        &[
            "sim",
            "--robot",
            "r2",
            "--mode",
            "router",
            "--listen",
            "tcp/127.0.0.1:0",
        ],
        dir.join("bridge.err"),
    );
    let router = bridge.wait_endpoint(Duration::from_secs(20));
    let mut estimator = Child::spawn(
        &bin("cpe-estimator"),
        &[
            "run",
            "--config",
            config.to_str().expect("utf-8"),
            "--connect",
            &router,
            "--listen",
            "tcp/127.0.0.1:0",
        ],
        dir.join("estimator.err"),
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    let log = wait_logged(&mut estimator, "no raw sample on cpe/r1/raw", deadline);
    let line = line_with(&log, "no raw sample on cpe/r1/raw");
    assert!(line.contains(" WARN "), "{line}");
    assert!(
        line.contains("bridges are up only for other robots: r2"),
        "{line}"
    );
    assert!(line.contains(&router), "names where it connects: {line}");
    let log = wait_logged(&mut bridge, "no estimator for robot r2", deadline);
    let line = line_with(&log, "no estimator for robot r2");
    assert!(line.contains(" WARN "), "{line}");
    assert!(line.contains("cpe/r2/alive/estimator"), "{line}");
    assert!(line.contains("r1 (estimator)"), "{line}");
    estimator.interrupt(Duration::from_secs(10));
    bridge.interrupt(Duration::from_secs(10));
    let log = estimator.stderr();
    assert_eq!(
        log.matches("no raw sample on cpe/r1/raw after").count(),
        1,
        "once:\n{log}"
    );
}
