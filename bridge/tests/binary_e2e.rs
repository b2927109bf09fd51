//! The `cpe-bridge serial` binary end to end: a pty stands in for the MBED, a Zenoh subscriber
//! in this process receives what the bridge process publishes, `--record` keeps the exact
//! bytes, and SIGTERM ends it with its counters on stdout.

use std::io::Write;
use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_bridge::msg::{keys, RawMsg};
use cpe_bridge::net::ZenohArgs;
use cpe_bridge::status::BridgeStatus;
use cpe_bridge::wire::{self, Sample};
use serialport::{SerialPort, TTYPort};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("bind 127.0.0.1:0")
}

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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_serial_binary_publishes_records_and_stops_on_sigterm() {
    let dir = std::env::temp_dir().join(format!("cpe-bridge-bin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("mkdir");
    let record = dir.join("record.txt");
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(200))
        .expect("timeout");
    let slave_path = slave.name().expect("slave name");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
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
        .args(["--listen", &ep])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn cpe-bridge");

    let session = ZenohArgs::loopback(&[], &[&ep])
        .open()
        .await
        .expect("session");
    let raw: Arc<Mutex<Vec<RawMsg>>> = Arc::default();
    let status: Arc<Mutex<Option<BridgeStatus>>> = Arc::default();
    let _raw_sub = {
        let raw = raw.clone();
        session
            .declare_subscriber(keys::raw("rbin"))
            .callback(move |s| {
                if let Ok(m) = serde_json::from_slice::<RawMsg>(&s.payload().to_bytes()) {
                    raw.lock().expect("raw").push(m);
                }
            })
            .await
            .expect("raw subscriber")
    };
    let _status_sub = {
        let status = status.clone();
        session
            .declare_subscriber(keys::status("rbin"))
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

    let mut written = Vec::new();
    for seq in 0..2000u32 {
        let s = Sample {
            seq,
            t_us: seq * 1000,
            enc_l: seq as i32,
            ..Sample::default()
        };
        written.extend_from_slice(wire::encode(&s).as_bytes());
        if seq % 400 == 0 {
            written.extend_from_slice(b"fw: hello\r\n");
        }
    }
    for chunk in written.chunks(600) {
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
    assert!(
        wait_until(Duration::from_secs(20), || raw.lock().expect("raw").len()
            >= 2000)
        .await,
        "only {} of 2000 samples arrived",
        raw.lock().expect("raw").len()
    );
    let seqs: Vec<u32> = raw.lock().expect("raw").iter().map(|r| r.seq).collect();
    assert!(
        seqs == (0..2000).collect::<Vec<_>>(),
        "samples out of order or missing"
    );

    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(killed.success());
    let out = tokio::task::spawn_blocking(move || child.wait_with_output())
        .await
        .expect("join")
        .expect("output");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}:\n{stderr}", out.status);
    let summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).expect("JSON summary");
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
    let _ = std::fs::remove_dir_all(&dir);
}
