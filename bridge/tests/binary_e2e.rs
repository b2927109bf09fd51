//! The `cpe-bridge serial` binary end to end: a pty stands in for the MBED, a Zenoh subscriber
//! in this process receives what the bridge process publishes, `--record` keeps the exact
//! bytes, and SIGTERM ends it with its counters on stdout. A client whose router is not up yet
//! still reads and records the port, and publishes what it queued once the router appears.

use std::io::Write;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_protocol::keys;
use cpe_protocol::msg::RawMsg;
use cpe_protocol::status::BridgeStatus;
use cpe_protocol::wire::{self, Sample};
use cpe_protocol::RobotId;
use cpe_runtime::testing::ReservedPort;
use cpe_runtime::{Mode, ZenohArgs};
use serialport::{SerialPort, TTYPort};

async fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    f()
}

/// `n` wire lines (seq 0..n), with a firmware text line before every 400th sample.
fn capture(n: u32) -> Vec<u8> {
    let mut bytes = Vec::new();
    for seq in 0..n {
        let s = Sample {
            seq,
            t_us: seq * 1000,
            enc_l: seq as i32,
            ..Sample::default()
        };
        bytes.extend_from_slice(wire::encode(&s).as_bytes());
        if seq % 400 == 0 {
            bytes.extend_from_slice(b"fw: hello\r\n");
        }
    }
    bytes
}

/// Write `bytes` into the pty master in 600-byte chunks, about one per millisecond.
fn write_pty(master: &mut TTYPort, bytes: &[u8]) {
    for chunk in bytes.chunks(600) {
        let mut rest = chunk;
        while !rest.is_empty() {
            match master.write(rest) {
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) => panic!("pty write: {e}"),
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Subscribe to `cpe/<robot>/raw`, collecting every sample.
async fn collect_raw(
    session: &zenoh::Session,
    robot: &str,
) -> (zenoh::pubsub::Subscriber<()>, Arc<Mutex<Vec<RawMsg>>>) {
    let raw: Arc<Mutex<Vec<RawMsg>>> = Arc::default();
    let sink = raw.clone();
    let sub = session
        .declare_subscriber(keys::raw(&RobotId::new(robot).expect("robot id")))
        .callback(move |s| {
            if let Ok(m) = serde_json::from_slice::<RawMsg>(&s.payload().to_bytes()) {
                sink.lock().expect("raw").push(m);
            }
        })
        .await
        .expect("raw subscriber");
    (sub, raw)
}

/// Kills the child if the test panics before [`Running::take`].
struct Running(Option<std::process::Child>);

impl Running {
    fn take(&mut self) -> std::process::Child {
        self.0.take().expect("the child is still ours")
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// SIGTERM `child`; its exit status must be success. Returns the JSON summary and stderr.
async fn terminate(child: std::process::Child) -> (serde_json::Value, String) {
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(killed.success());
    let out = tokio::task::spawn_blocking(move || child.wait_with_output())
        .await
        .expect("join")
        .expect("output");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "exit {:?}:\n{stderr}", out.status);
    let summary = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim())
        .unwrap_or_else(|e| panic!("no JSON summary on stdout ({e}):\n{stderr}"));
    (summary, stderr)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_serial_binary_publishes_records_and_stops_on_sigterm() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let record = dir.join("record.txt");
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(200))
        .expect("timeout");
    let slave_path = slave.name().expect("slave name");
    // The test's session listens on a port the OS picks; the bridge connects to it.
    let session = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .open()
        .await
        .expect("session");
    let ep = cpe_runtime::presence::tcp_endpoint(&session)
        .await
        .expect("the session listens on tcp");
    let child = Command::new(env!("CARGO_BIN_EXE_cpe-bridge"))
        .args([
            "serial",
            "--port",
            &slave_path,
            "--baud",
            "921600",
            "--robot",
            "rbin",
        ])
        .args([
            "--record",
            record.to_str().expect("utf8"),
            "--status-interval-s",
            "0.1",
        ])
        .args(["--connect", &ep])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn cpe-bridge");

    let (_raw_sub, raw) = collect_raw(&session, "rbin").await;
    let status: Arc<Mutex<Option<BridgeStatus>>> = Arc::default();
    let _status_sub = {
        let status = status.clone();
        session
            .declare_subscriber(keys::status(&RobotId::new("rbin").expect("robot id")))
            .callback(move |s| {
                if let Ok(m) = serde_json::from_slice::<BridgeStatus>(&s.payload().to_bytes()) {
                    *status.lock().expect("status") = Some(m);
                }
            })
            .await
            .expect("status subscriber")
    };
    let connected = || {
        status
            .lock()
            .expect("status")
            .as_ref()
            .is_some_and(|s| s.port_connected)
    };
    assert!(
        wait_until(Duration::from_secs(20), connected).await,
        "the bridge process never reported an open port"
    );

    let written = capture(2000);
    write_pty(&mut master, &written);
    assert!(
        wait_until(Duration::from_secs(20), || raw.lock().expect("raw").len()
            >= 2000)
        .await,
        "only {} of 2000 samples arrived",
        raw.lock().expect("raw").len()
    );
    let seqs: Vec<u32> = {
        let got = raw.lock().expect("raw");
        got.iter().map(|r| r.sample.seq).collect()
    };
    assert!(
        seqs == (0..2000).collect::<Vec<_>>(),
        "samples out of order or missing"
    );

    let (summary, stderr) = terminate(child).await;
    assert_eq!(summary["samples"], 2000);
    assert_eq!(summary["text_lines"], 5);
    assert_eq!(summary["lost"], 0);
    // Firmware text is logged at INFO with the robot id.
    assert!(
        stderr.contains("fw: hello") && stderr.contains("rbin"),
        "stderr:\n{stderr}"
    );
    let recorded = std::fs::read(&record).expect("record file");
    assert!(
        recorded == written,
        "record: {} bytes, written {}",
        recorded.len(),
        written.len()
    );
    drop(slave);
    let _ = session.close().await;
}

/// Forward TCP connections on the port `from` reserved to 127.0.0.1:`to`, from now on.
fn forward(from: ReservedPort, to: u16) {
    let listener = from.listen().expect("the forwarder listens");
    std::thread::spawn(move || {
        for conn in listener.incoming() {
            let Ok(a) = conn else { continue };
            let Ok(b) = std::net::TcpStream::connect(("127.0.0.1", to)) else {
                continue;
            };
            let (a2, b2) = (a.try_clone().expect("clone"), b.try_clone().expect("clone"));
            pipe(a, b);
            pipe(b2, a2);
        }
    });
}

/// Copy `from` into `to` on a thread until `from` ends, then end `to`'s write side.
fn pipe(from: std::net::TcpStream, to: std::net::TcpStream) {
    std::thread::spawn(move || {
        let _ = std::io::copy(&mut &from, &mut &to);
        let _ = to.shutdown(std::net::Shutdown::Write);
    });
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_records_while_its_router_is_down_and_publishes_the_queue_once_it_is_up() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (record, log) = (dir.join("record.txt"), dir.join("stderr.txt"));
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(200))
        .expect("timeout");
    let slave_path = slave.name().expect("slave name");
    // The bridge's endpoint: held (connections are refused) until the forwarder listens there.
    let front = ReservedPort::new().expect("reserve a port");
    let mut child = Running(Some(
        Command::new(env!("CARGO_BIN_EXE_cpe-bridge"))
            .args(["serial", "--port", &slave_path, "--robot", "rq"])
            .args(["--record", record.to_str().expect("utf8")])
            .args(["--mode", "client", "--connect"])
            .arg(front.endpoint())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).expect("stderr file"))
            .spawn()
            .expect("spawn cpe-bridge"),
    ));
    let stderr = || std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        wait_until(Duration::from_secs(20), || stderr()
            .contains("serial port open"))
        .await,
        "the port is opened while the router is down:\n{}",
        stderr()
    );

    let written = capture(2000);
    write_pty(&mut master, &written);
    let recorded = || std::fs::read(&record).unwrap_or_default();
    assert!(
        wait_until(Duration::from_secs(20), || recorded() == written).await,
        "record: {} of {} bytes while the router is down",
        recorded().len(),
        written.len()
    );
    assert!(
        wait_until(Duration::from_secs(10), || stderr()
            .contains("zenoh is not connected yet"))
        .await,
        "the wait is reported:\n{}",
        stderr()
    );

    // The router comes up with its subscriber declared before any route to it exists; only then
    // does the bridge's endpoint start to answer.
    let router = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .with_mode(Mode::Router)
        .open()
        .await
        .expect("router");
    let router_ep = cpe_runtime::presence::tcp_endpoint(&router)
        .await
        .expect("the router listens on tcp");
    let router_port = cpe_runtime::testing::port_of(&router_ep).expect("a port");
    let (_raw_sub, raw) = collect_raw(&router, "rq").await;
    forward(front, router_port);
    assert!(
        wait_until(Duration::from_secs(30), || raw.lock().expect("raw").len()
            >= 2000)
        .await,
        "only {} of the 2000 queued samples arrived once the router was up:\n{}",
        raw.lock().expect("raw").len(),
        stderr()
    );
    let seqs: Vec<u32> = {
        let got = raw.lock().expect("raw");
        got.iter().map(|r| r.sample.seq).collect()
    };
    assert!(
        seqs == (0..2000).collect::<Vec<_>>(),
        "queued samples out of order or duplicated"
    );
    let (summary, _) = terminate(child.take()).await;
    assert_eq!(summary["samples"], 2000, "{summary}");
    assert_eq!(summary["dropped"], 0, "{summary}");
    drop(slave);
    let _ = router.close().await;
}
