//! A real client: the official Python `eclipse-zenoh==1.10.2` against the Rust services.
//!
//! The estimator service (`service::run`) listens on a free loopback port and a synthetic
//! publisher feeds it the simulator's `straight_paper`. `tests/python/client_check.py`, in client
//! mode and then in peer mode (multicast scouting off), subscribes to `cpe/r1/contact`, queries
//! `cpe/r1/latest` and checks the interface §2 fields and types; it exits non-zero on failure.
//! Without the package, this test fails and says how to install it.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cpe_bridge::msg::{keys, RawMsg, TruthMsg, ENCODING_JSON};
use cpe_bridge::sim::Simulator;
use cpe_estimator::config::RobotConfig;
use cpe_estimator::service::{self, ServiceOptions};
use cpe_tests::net::{endpoint, free_port, open_peer, python, workspace_root};
use tokio_util::sync::CancellationToken;
use zenoh::qos::CongestionControl;

const SEED: u64 = 7;

/// One simulated run: the delivered samples with their truth, and the true contacts.
/// (Same shape as in `estimator_service.rs`; this test only publishes `delivered`.)
#[allow(dead_code)]
struct Run {
    delivered: Vec<(RawMsg, TruthMsg)>,
    /// Periods whose sample never arrived (lost or corrupted), between the first and last delivered.
    gaps: u64,
    /// `(start_seq, end_seq, from_left_m)` of each true contact.
    contacts: Vec<(u32, u32, f64)>,
}

fn simulate(name: &str, seed: u64) -> Run {
    let mut sim = Simulator::new(name, seed).expect("scenario exists");
    let mut delivered = Vec::new();
    let mut gaps = 0;
    let mut pending_gap = 0;
    while let Some(out) = sim.next_sample() {
        match out.sample {
            Some(s) => {
                if !delivered.is_empty() {
                    gaps += pending_gap;
                }
                pending_gap = 0;
                delivered.push((RawMsg::new(&s, cpe_bridge::msg::unix_ns_now()), out.truth));
            }
            None => pending_gap += 1,
        }
    }
    let contacts = sim
        .summary()
        .contacts
        .iter()
        .map(|c| (c.start_seq, c.end_seq, c.from_left_m))
        .collect();
    Run {
        delivered,
        gaps,
        contacts,
    }
}

fn config(name: &str, robot: &str) -> RobotConfig {
    let sim = Simulator::new(name, SEED).expect("scenario exists");
    RobotConfig::from_toml_str(&sim.nominal_config_toml(robot)).expect("nominal config is valid")
}

/// Publishes raw samples and truth for one robot, paced at `speed`× real time in 5 ms batches.
struct Feeder {
    raw: zenoh::pubsub::Publisher<'static>,
    truth: zenoh::pubsub::Publisher<'static>,
}

impl Feeder {
    async fn new(session: &zenoh::Session, robot: &str) -> Self {
        let decl = |key: String| {
            session
                .declare_publisher(key)
                .encoding(zenoh::bytes::Encoding::from(ENCODING_JSON))
                .congestion_control(CongestionControl::Block)
        };
        Self {
            raw: decl(keys::raw(robot)).await.expect("raw publisher"),
            truth: decl(keys::truth(robot)).await.expect("truth publisher"),
        }
    }

    /// Wait until the estimator's raw subscriber is reachable.
    async fn wait_matched(&self) {
        for _ in 0..500 {
            if self
                .raw
                .matching_status()
                .await
                .map(|m| m.matching())
                .unwrap_or(false)
            {
                return;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        panic!(
            "no estimator subscribed to {} within 5 s",
            self.raw.key_expr()
        );
    }

    async fn publish(&self, samples: &[(RawMsg, TruthMsg)], speed: f64) {
        let per_batch = ((5.0 * speed).round() as usize).max(1);
        let mut tick = tokio::time::interval(Duration::from_millis(5));
        for batch in samples.chunks(per_batch) {
            tick.tick().await;
            for (raw, truth) in batch {
                let raw_json = serde_json::to_vec(raw).expect("encode raw");
                self.raw.put(raw_json).await.expect("put raw");
                let truth_json = serde_json::to_vec(truth).expect("encode truth");
                self.truth.put(truth_json).await.expect("put truth");
            }
        }
    }
}

fn require_python_zenoh(py: &str) {
    let out = Command::new(py)
        .args([
            "-c",
            "import importlib.metadata as m, zenoh; print(m.version('eclipse-zenoh'))",
        ])
        .output();
    let version = match out {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).trim().to_owned(),
        Ok(o) => panic!(
            "the Python package eclipse-zenoh is not importable with {py}: {}\n\
             install it with: pip install -r tests/python/requirements.txt (or set CPE_PYTHON)",
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => panic!("cannot run {py} ({e}); install Python 3 and pip install -r tests/python/requirements.txt, or set CPE_PYTHON"),
    };
    assert_eq!(
        version, "1.10.2",
        "eclipse-zenoh {version} is installed, the tests need 1.10.2: pip install -r tests/python/requirements.txt"
    );
}

/// Run client_check.py in `mode` while the feeder publishes the whole scenario once.
async fn run_client(py: &str, mode: &str, port: u16, feeder: &Feeder, run: &Run) {
    let script = workspace_root().join("tests/python/client_check.py");
    let mut child = Command::new(py)
        .arg(&script)
        .args([
            "--connect",
            &endpoint(port),
            "--robot",
            "r1",
            "--mode",
            mode,
            "--timeout-s",
            "40",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {py} {}: {e}", script.display()));
    let stdout = child.stdout.take().expect("child stdout");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(45);
    let mut lines = Vec::new();
    loop {
        match rx.try_recv() {
            Ok(line) if line == "READY" => break,
            Ok(line) => lines.push(line),
            Err(_) => {
                if let Ok(Some(status)) = child.try_wait() {
                    let err = child.stderr.take().map(|mut e| {
                        let mut s = String::new();
                        std::io::Read::read_to_string(&mut e, &mut s).ok();
                        s
                    });
                    panic!("client_check.py ({mode}) exited before READY with {status}: {err:?}");
                }
                assert!(
                    Instant::now() < deadline,
                    "client_check.py ({mode}) not READY within 45 s"
                );
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    }
    feeder.publish(&run.delivered, 10.0).await;
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for client_check.py") {
            break status;
        }
        if Instant::now() > deadline {
            child.kill().ok();
            panic!("client_check.py ({mode}) did not finish within 45 s");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    reader.join().expect("stdout reader");
    lines.extend(rx.try_iter());
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        std::io::Read::read_to_string(&mut e, &mut err).ok();
    }
    assert!(
        status.success(),
        "client_check.py ({mode}) failed ({status}): {err}\nstdout: {lines:?}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(lines.last().expect("a summary line")).expect("summary JSON");
    assert_eq!(summary["ok"], true);
    assert!(
        summary["in_contact"].as_u64().unwrap_or(0) > 0,
        "the client saw contact: {summary}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_client_subscribes_and_queries_in_client_and_peer_mode() {
    let py = python();
    require_python_zenoh(&py);

    let port = free_port();
    let est = open_peer(Some(port), &[]).await;
    let cancel = CancellationToken::new();
    let task = tokio::spawn(service::run(
        est.clone(),
        vec![config("straight_paper", "r1")],
        ServiceOptions::default(),
        cancel.clone(),
    ));
    let publisher = open_peer(None, &[port]).await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;
    let run = simulate("straight_paper", SEED);

    for mode in ["client", "peer"] {
        run_client(&py, mode, port, &feeder, &run).await;
    }

    cancel.cancel();
    tokio::time::timeout(Duration::from_secs(10), task)
        .await
        .expect("service drains")
        .expect("service task")
        .expect("service ran without error");
    publisher.close().await.expect("close");
    est.close().await.expect("close");
}
