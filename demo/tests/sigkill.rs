//! A `cpe-viewer log` killed outright (SIGKILL) still leaves a `.rrd` that the official Python
//! rerun-sdk reads, up to the last few hundred ms of what it received; one stopped with
//! SIGTERM leaves a complete file (footer) with everything.
//!
//! The test listens on a loopback port the OS picks, starts the real binary connected to it,
//! waits for the logger's liveliness token (it is declared after all its subscribers), publishes
//! synthetic torque/pose/contact messages at 1 kHz for ~3 s, waits 0.8 s, sends SIGKILL, and
//! reads the file with `tests/python/check_rrd.py` (`$CPE_PYTHON` or `python3`; a missing
//! rerun-sdk fails the test with the install hint).

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cpe_protocol::keys;
use cpe_protocol::msg::{ContactMsg, PoseMsg, TorqueMsg, ENCODING_JSON};
use cpe_protocol::status::StatusMsg;
use cpe_runtime::ZenohArgs;
use tokio_util::sync::CancellationToken;

/// A session listening on a loopback port the OS picks, and its endpoint for the logger.
async fn listen() -> (zenoh::Session, String) {
    let session = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .open()
        .await
        .expect("zenoh");
    let endpoint = cpe_runtime::presence::tcp_endpoint(&session)
        .await
        .expect("the session listens on tcp");
    (session, endpoint)
}

/// Wait until the logger for r1 holds its liveliness token: all its subscribers are declared
/// and have reached `session`.
async fn wait_logger(session: &zenoh::Session) {
    cpe_runtime::presence::wait_until_alive(
        session,
        &cpe_protocol::RobotId::new("r1").expect("robot id"),
        &["viewer"],
        Duration::from_secs(60),
        &CancellationToken::new(),
    )
    .await
    .expect("the logger subscribes");
}

/// Wait until a viewer's status (on `cpe/*/status`) counts `per_sample` messages received.
async fn wait_received(session: &zenoh::Session, per_sample: u64) {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let _sub = session
        .declare_subscriber("cpe/*/status")
        .callback(move |s| {
            if let Ok(StatusMsg::Viewer(v)) = serde_json::from_slice(&s.payload().to_bytes()) {
                let _ = tx.send(v.counts.per_sample);
            }
        })
        .await
        .expect("status subscriber");
    let all = async {
        while let Some(n) = rx.recv().await {
            if n >= per_sample {
                return;
            }
        }
    };
    tokio::time::timeout(Duration::from_secs(30), all)
        .await
        .unwrap_or_else(|_| panic!("the logger did not count {per_sample} messages within 30 s"));
}

async fn publish_for(session: &zenoh::Session, samples: u64) -> f64 {
    let start = Instant::now();
    let mut last_t_s = 0.0;
    for seq in 0..samples {
        let t_s = seq as f64 * 0.001;
        last_t_s = t_s;
        let torque = TorqueMsg {
            t_s,
            seq,
            ..TorqueMsg::default()
        };
        let pose = PoseMsg {
            t_s,
            seq,
            x_m: 0.2 * t_s,
            v_m_s: 0.2,
            ..PoseMsg::default()
        };
        let contact = ContactMsg {
            t_s,
            seq,
            force_n: 1.0,
            ..ContactMsg::default()
        };
        for (key, bytes) in [
            (
                keys::torque(&cpe_protocol::RobotId::new("r1").expect("robot id")),
                serde_json::to_vec(&torque),
            ),
            (
                keys::pose(&cpe_protocol::RobotId::new("r1").expect("robot id")),
                serde_json::to_vec(&pose),
            ),
            (
                keys::contact(&cpe_protocol::RobotId::new("r1").expect("robot id")),
                serde_json::to_vec(&contact),
            ),
        ] {
            session
                .put(key, bytes.expect("json"))
                .encoding(ENCODING_JSON)
                .await
                .expect("put");
        }
        let due = start + Duration::from_millis(seq + 1);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            tokio::time::sleep(wait).await;
        }
    }
    last_t_s
}

fn spawn_logger(rrd: &std::path::Path, endpoint: &str) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_cpe-viewer"))
        .args(["log", "--robot", "r1", "--save"])
        .arg(rrd)
        .args(["--connect", endpoint, "--status-interval-s", "0.1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn cpe-viewer")
}

fn check(rrd: &std::path::Path, args: &[&str]) {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/python/check_rrd.py");
    let python = std::env::var("CPE_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(&python)
        .arg(&script)
        .arg(rrd)
        .args(args)
        .output()
        .expect("run python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(
        out.status.code(),
        Some(2),
        "pip install -r tests/python/requirements.txt\n{stderr}"
    );
    assert!(
        out.status.success(),
        "recording check failed:\n{stdout}\n{stderr}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_closes_a_complete_file() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let rrd = dir.join("term.rrd");
    let (session, endpoint) = listen().await;
    let mut child = spawn_logger(&rrd, &endpoint);
    wait_logger(&session).await;
    let last_t_s = publish_for(&session, 1500).await;
    // Everything has arrived (torque, pose and contact of each sample) before the SIGTERM.
    wait_received(&session, 3 * 1500).await;
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill -TERM");
    assert!(status.success());
    let exit = child.wait().expect("wait");
    assert!(exit.success(), "SIGTERM is a clean stop: {exit:?}");
    // Complete (footer) and holding the data up to the last sample.
    let min_t = format!("{}", last_t_s - 0.01);
    check(
        &rrd,
        &[
            "--robot",
            "r1",
            "--require-blueprint",
            "--require-footer",
            "--min-t-s",
            &min_t,
        ],
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkilled_logger_leaves_a_readable_file() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let rrd = dir.join("killed.rrd");
    let (session, endpoint) = listen().await;

    let mut child = Command::new(env!("CARGO_BIN_EXE_cpe-viewer"))
        .args(["log", "--robot", "r1", "--save"])
        .arg(&rrd)
        .args(["--connect", &endpoint])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn cpe-viewer");
    wait_logger(&session).await;

    let start = Instant::now();
    let mut last_t_s = 0.0;
    for seq in 0..3000u64 {
        let t_s = seq as f64 * 0.001;
        last_t_s = t_s;
        let torque = TorqueMsg {
            t_s,
            seq,
            ..TorqueMsg::default()
        };
        let pose = PoseMsg {
            t_s,
            seq,
            x_m: 0.2 * t_s,
            v_m_s: 0.2,
            ..PoseMsg::default()
        };
        let contact = ContactMsg {
            t_s,
            seq,
            force_n: 1.0,
            ..ContactMsg::default()
        };
        for (key, bytes) in [
            (
                keys::torque(&cpe_protocol::RobotId::new("r1").expect("robot id")),
                serde_json::to_vec(&torque),
            ),
            (
                keys::pose(&cpe_protocol::RobotId::new("r1").expect("robot id")),
                serde_json::to_vec(&pose),
            ),
            (
                keys::contact(&cpe_protocol::RobotId::new("r1").expect("robot id")),
                serde_json::to_vec(&contact),
            ),
        ] {
            session
                .put(key, bytes.expect("json"))
                .encoding(ENCODING_JSON)
                .await
                .expect("put");
        }
        let due = start + Duration::from_millis(seq + 1);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            tokio::time::sleep(wait).await;
        }
    }
    // Wall clock on purpose: the claim is what the file holds 0.8 s after the last publication.
    tokio::time::sleep(Duration::from_millis(800)).await;
    child.kill().expect("SIGKILL"); // std's kill() is SIGKILL on Unix
    let _ = child.wait();

    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/python/check_rrd.py");
    let python = std::env::var("CPE_PYTHON").unwrap_or_else(|_| "python3".into());
    // Everything up to 0.5 s before the last published sample must be in the file.
    let min_t = format!("{}", last_t_s - 0.5);
    let out = Command::new(&python)
        .arg(&script)
        .arg(&rrd)
        .args(["--robot", "r1", "--require-blueprint", "--min-t-s", &min_t])
        .output()
        .expect("run python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(
        out.status.code(),
        Some(2),
        "pip install -r tests/python/requirements.txt\n{stderr}"
    );
    assert!(
        out.status.success(),
        "killed logger's file not readable enough:\n{stdout}\n{stderr}"
    );
}
