//! Port loss: the USB cable is pulled mid-stream and plugged back in at the same path.
//!
//! The bridge opens a symlink (like `/dev/serial/by-id/…`) that points at a pty slave. The test
//! streams samples into the master, then closes the pty (both ends) in the middle of a line,
//! lets the samples of that outage go nowhere, creates a new pty pair and re-points the
//! symlink at the new slave. The same bridge — never restarted — must resume, count one
//! reconnect, report the samples it never saw as lost (a seq gap), and deliver every sample
//! written while connected, in order.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_bridge::serial::SerialOptions;
use cpe_protocol::keys;
use cpe_protocol::msg::RawMsg;
use cpe_protocol::status::BridgeStatus;
use cpe_protocol::wire::{self, Sample};
use cpe_tests::net::{open_listener, open_peer, robot as id, wait_for};
use serialport::{SerialPort, TTYPort};
use tokio_util::sync::CancellationToken;

fn sample(seq: u32) -> Sample {
    Sample {
        seq,
        t_us: seq.wrapping_mul(1000),
        enc_l: seq as i32,
        enc_r: seq as i32,
        i_l_ma: 10,
        i_r_ma: 10,
        iref_l_ma: 12,
        iref_r_ma: 12,
    }
}

fn pty() -> (TTYPort, TTYPort, PathBuf) {
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(200))
        .expect("timeout");
    let path = PathBuf::from(slave.name().expect("slave name"));
    (master, slave, path)
}

/// Point `link` at `target` atomically (the way udev swaps a by-id link).
fn point(link: &Path, target: &Path) {
    let tmp = link.with_extension("new");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).expect("symlink");
    std::fs::rename(&tmp, link).expect("rename symlink");
}

/// Write samples `seqs` at about 2 kHz.
fn stream(master: &mut TTYPort, seqs: std::ops::Range<u32>) {
    let start = Instant::now();
    for (i, seq) in seqs.enumerate() {
        if i % 2 == 0 {
            let due = start + Duration::from_millis(i as u64 / 2);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        cpe_tests::pty::write_all(master, wire::encode(&sample(seq)).as_bytes());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unplug_and_replug_at_the_same_path_resumes_and_reports_the_gap() {
    let robot = &id("rloss");
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let link = dir.join("usb-mbed_Microcontroller_0001-if01");

    let (mut master, slave, slave_path) = pty();
    point(&link, &slave_path);

    let (bridge_session, port) = open_listener().await;
    let test_session = open_peer(&[port]).await;
    let raw: Arc<Mutex<Vec<RawMsg>>> = Arc::default();
    let status: Arc<Mutex<Vec<BridgeStatus>>> = Arc::default();
    let _raw_sub = {
        let raw = raw.clone();
        test_session
            .declare_subscriber(keys::raw(robot))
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
        test_session
            .declare_subscriber(keys::status(robot))
            .callback(move |s| {
                if let Ok(m) = serde_json::from_slice::<BridgeStatus>(&s.payload().to_bytes()) {
                    status.lock().expect("status").push(m);
                }
            })
            .await
            .expect("status subscriber")
    };
    let last_status = || status.lock().expect("status").last().cloned();
    let raw_len = || raw.lock().expect("raw").len();

    let cancel = CancellationToken::new();
    let opts = SerialOptions {
        status_interval: Duration::from_millis(100),
        backoff_min: Duration::from_millis(50),
        backoff_max: Duration::from_millis(400),
        ..SerialOptions::new(&link, 921_600, robot.clone())
    };
    let bridge = tokio::spawn(cpe_bridge::serial::run(
        bridge_session.clone(),
        opts,
        cancel.clone(),
    ));
    assert!(
        wait_for(Duration::from_secs(15), || last_status()
            .filter(|s| s.port_connected))
        .await
        .is_some(),
        "the bridge never opened the port"
    );

    // Connected: 0..1000.
    stream(&mut master, 0..1000);
    assert!(
        wait_for(Duration::from_secs(20), || (raw_len() >= 1000)
            .then_some(()))
        .await
        .is_some(),
        "only {} of the first 1000 samples arrived",
        raw_len()
    );

    // Unplug in the middle of sample 1000's line: its tail never comes.
    let line = wire::encode(&sample(1000));
    cpe_tests::pty::write_all(&mut master, &line.as_bytes()[..line.len() / 2]);
    drop(master);
    drop(slave);
    let _ = std::fs::remove_file(&link); // the by-id link vanishes with the device
    assert!(
        wait_for(Duration::from_secs(10), || last_status()
            .filter(|s| !s.port_connected))
        .await
        .is_some(),
        "the bridge did not notice the unplug"
    );
    // Samples 1000..1500 are sent while unplugged: they go nowhere. (A wall-clock bound on
    // purpose: the claim is that the bridge stays up through an outage of this length.)
    tokio::time::sleep(Duration::from_millis(800)).await;
    assert!(!bridge.is_finished(), "the bridge ended on an unplug");

    // Plug back in: a new device node, the same stable path.
    let (mut master, _slave, new_path) = pty();
    point(&link, &new_path);
    assert!(
        wait_for(Duration::from_secs(15), || last_status()
            .filter(|s| s.port_connected))
        .await
        .is_some(),
        "the bridge did not reopen the port"
    );
    stream(&mut master, 1500..2500);
    assert!(
        wait_for(Duration::from_secs(20), || (raw_len() >= 2000)
            .then_some(()))
        .await
        .is_some(),
        "only {} of 2000 samples arrived",
        raw_len()
    );
    let status = wait_for(Duration::from_secs(10), || {
        last_status().filter(|s| s.stats.samples >= 2000)
    })
    .await
    .expect("a status counting every sample");

    let seqs: Vec<u32> = {
        let got = raw.lock().expect("raw");
        got.iter().map(|r| r.sample.seq).collect()
    };
    let want: Vec<u32> = (0..1000).chain(1500..2500).collect();
    assert!(
        seqs == want,
        "delivered seqs differ from those written while connected"
    );
    assert_eq!(status.stats.reconnects, 1);
    assert_eq!(
        status.stats.lost, 500,
        "the outage's samples are reported as a seq gap"
    );
    assert_eq!(
        status.stats.bad_lines, 0,
        "the cut line must be forgotten, not glued to the next"
    );
    assert_eq!(status.stats.dropped, 0);
    assert!(status.port_connected);

    cancel.cancel();
    let stats = tokio::time::timeout(Duration::from_secs(10), bridge)
        .await
        .expect("the bridge stops on cancel")
        .expect("join")
        .expect("bridge result");
    assert_eq!(stats.reconnects, 1);
    assert_eq!(stats.lost, 500);
    assert_eq!(stats.samples, 2000);
    let _ = bridge_session.close().await;
    let _ = test_session.close().await;
}
