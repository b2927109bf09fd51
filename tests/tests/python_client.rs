//! A real client: the official Python `eclipse-zenoh==1.10.2` against the Rust services.
//!
//! The estimator service (`service::run`) listens on a loopback port the OS picks and a synthetic
//! publisher feeds it the simulator's `straight_paper`. `tests/python/client_check.py`, in client
//! mode and then in peer mode (multicast scouting off), subscribes to `cpe/r1/contact`, queries
//! `cpe/r1/latest` and checks the docs/interface.md §2 fields and types; it exits non-zero on failure.
//! A second test runs the estimator with `--encoding cbor`: the client (with `cbor2`) decodes
//! the CBOR contacts and the `batch/contact` batches, and checks that the batches carry the
//! samples it saw one by one. Without the packages, these tests fail and say how to install them.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cpe_estimator::service::ServiceOptions;
use cpe_protocol::codec::Codec;
use cpe_tests::net::{endpoint, open_peer, python, workspace_root};
use cpe_tests::service::{config, simulate, start_service, start_service_with, Feeder, Run};

const SEED: u64 = 7;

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
    run_client_with(py, mode, &[], port, feeder, run).await;
}

/// [`run_client`] with more flags of client_check.py.
async fn run_client_with(
    py: &str,
    mode: &str,
    flags: &[&str],
    port: u16,
    feeder: &Feeder,
    run: &Run,
) {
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
        .args(flags)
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

    let svc = start_service(&[], vec![config("straight_paper", "r1", SEED)]).await;
    let port = svc.port().await;
    let publisher = open_peer(&[port]).await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;
    let run = simulate("straight_paper", SEED);

    for mode in ["client", "peer"] {
        run_client(&py, mode, port, &feeder, &run).await;
    }

    svc.stop().await;
    publisher.close().await.expect("close");
}

/// The estimator with `--encoding cbor`: a stock Python client (cbor2) reads the per-sample
/// contacts and the batches (CBOR by default), and the batches carry the same samples.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_client_reads_cbor_samples_and_batches() {
    let py = python();
    require_python_zenoh(&py);
    let session = open_peer(&[]).await;
    let svc = start_service_with(
        session,
        vec![config("straight_paper", "r1", SEED)],
        ServiceOptions {
            status_interval: Duration::from_millis(200),
            encoding: Codec::Cbor,
            ..ServiceOptions::default()
        },
    );
    let port = svc.port().await;
    let publisher = open_peer(&[port]).await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;
    let run = simulate("straight_paper", SEED);
    run_client_with(
        &py,
        "client",
        &["--encoding", "cbor", "--batches"],
        port,
        &feeder,
        &run,
    )
    .await;
    svc.stop().await;
    publisher.close().await.expect("close");
}
