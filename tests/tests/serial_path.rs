//! The serial path end to end: wire bytes → pseudo-terminal → `cpe_bridge::serial::run` →
//! Zenoh `cpe/<robot>/raw` → subscriber (→ estimator).
//!
//! A pty pair stands in for the MBED's USB serial port: the test writes into the master, the
//! bridge opens the slave's path exactly as it would open `/dev/serial/by-id/…`. The expected
//! samples and line counts come from decoding the very bytes written with an independent
//! `LineDecoder`, so "every valid sample, in order, nothing dropped" is checked exactly. With
//! `--config`, a boot banner whose encoder counts contradict the config stops the bridge with
//! an error naming both (`--ignore-banner`: a WARN, and it keeps bridging).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_bridge::serial::{SerialOptions, SerialStats};
use cpe_bridge::status::{SeqEvent, SeqTracker};
use cpe_estimator::core::{Estimator, PipelineKind};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::keys;
use cpe_protocol::msg::{LogMsg, RawMsg, TruthMsg};
use cpe_protocol::status::{BridgeStatus, Source};
use cpe_protocol::wire::{self, Frame, LineDecoder, Sample};
use cpe_sim::Simulator;
use cpe_tests::net::{open_listener, open_peer, robot as id, wait_for};
use serialport::{SerialPort, TTYPort};
use tokio_util::sync::CancellationToken;

/// Everything heard on `cpe/<robot>/{raw,status,log}`.
struct Bus {
    raw: Arc<Mutex<Vec<RawMsg>>>,
    status: Arc<Mutex<Vec<BridgeStatus>>>,
    log: Arc<Mutex<Vec<LogMsg>>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn sink<T: serde::de::DeserializeOwned + Send + 'static>(
    store: &Arc<Mutex<Vec<T>>>,
) -> impl Fn(zenoh::sample::Sample) + Send + Sync + 'static {
    let store = store.clone();
    move |s| {
        let bytes = s.payload().to_bytes();
        if let Ok(v) = serde_json::from_slice::<T>(&bytes) {
            store.lock().expect("store").push(v);
        }
    }
}

impl Bus {
    async fn listen(session: &zenoh::Session, robot: &str) -> Self {
        let robot = &id(robot);
        let raw = Arc::default();
        let status = Arc::default();
        let log = Arc::default();
        let mut subs = Vec::new();
        for (key, cb) in [
            (
                keys::raw(robot),
                Box::new(sink::<RawMsg>(&raw)) as Box<dyn Fn(_) + Send + Sync>,
            ),
            (keys::status(robot), Box::new(sink::<BridgeStatus>(&status))),
            (keys::log(robot), Box::new(sink::<LogMsg>(&log))),
        ] {
            subs.push(
                session
                    .declare_subscriber(key)
                    .callback(cb)
                    .await
                    .expect("subscriber"),
            );
        }
        Self {
            raw,
            status,
            log,
            _subs: subs,
        }
    }

    fn raw_len(&self) -> usize {
        self.raw.lock().expect("raw").len()
    }

    fn last_status(&self) -> Option<BridgeStatus> {
        self.status.lock().expect("status").last().cloned()
    }
}

/// What an independent decoder makes of the bytes.
struct Expected {
    samples: Vec<Sample>,
    texts: Vec<String>,
    blank_lines: u64,
    bad_lines: u64,
    bad_checksum: u64,
    stray_cr: u64,
    lost: u64,
}

fn decode_reference(bytes: &[u8]) -> Expected {
    let mut d = LineDecoder::new();
    d.extend(bytes);
    let mut e = Expected {
        samples: vec![],
        texts: vec![],
        blank_lines: 0,
        bad_lines: 0,
        bad_checksum: 0,
        stray_cr: 0,
        lost: 0,
    };
    let mut seq = SeqTracker::new();
    while let Some(f) = d.next_frame() {
        match f {
            Frame::Sample(s) => {
                if let SeqEvent::Gap(n) = seq.observe(s.seq) {
                    e.lost += n;
                }
                e.samples.push(s);
            }
            Frame::Text(t) => e.texts.push(t),
            Frame::Blank => e.blank_lines += 1,
            Frame::Bad(err) => {
                e.bad_lines += 1;
                match err {
                    wire::LineError::BadChecksum => e.bad_checksum += 1,
                    wire::LineError::StrayCr => e.stray_cr += 1,
                    _ => {}
                }
            }
        }
    }
    e
}

/// A bridge reading the slave of a fresh pty pair, and a subscriber session seeing it.
struct Rig {
    master: TTYPort,
    _slave: TTYPort,
    bus: Bus,
    cancel: CancellationToken,
    bridge: tokio::task::JoinHandle<anyhow::Result<SerialStats>>,
    sessions: Vec<zenoh::Session>,
}

async fn rig(robot: &str, record: Option<std::path::PathBuf>) -> Rig {
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(200))
        .expect("timeout");
    let path = slave.name().expect("slave tty name");
    let (bridge_session, port) = open_listener().await;
    let test_session = open_peer(&[port]).await;
    let bus = Bus::listen(&test_session, robot).await;
    let cancel = CancellationToken::new();
    let opts = SerialOptions {
        status_interval: Duration::from_millis(100),
        record,
        ..SerialOptions::new(path, 921_600, id(robot))
    };
    let bridge = tokio::spawn(cpe_bridge::serial::run(
        bridge_session.clone(),
        opts,
        cancel.clone(),
    ));
    // Ready when a status says the port is open: the route to our subscribers exists then.
    let ready = wait_for(Duration::from_secs(15), || {
        bus.last_status().filter(|s| s.port_connected).map(|_| ())
    })
    .await;
    assert!(ready.is_some(), "the bridge never reported an open port");
    Rig {
        master,
        _slave: slave,
        bus,
        cancel,
        bridge,
        sessions: vec![bridge_session, test_session],
    }
}

impl Rig {
    /// Write `bytes` in `periods` equal slices, `per_ms` slices per millisecond.
    fn stream(&mut self, chunks: &[Vec<u8>], per_ms: usize) {
        let start = Instant::now();
        for (i, group) in chunks.chunks(per_ms).enumerate() {
            let due = start + Duration::from_millis(i as u64);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            let bytes: Vec<u8> = group.concat();
            cpe_tests::pty::write_all(&mut self.master, &bytes);
        }
    }

    /// Wait until `n` raw samples arrived and a status counted them, then stop the bridge.
    async fn finish(self, n: usize) -> (Vec<RawMsg>, BridgeStatus, Vec<LogMsg>, SerialStats) {
        let got_all = wait_for(Duration::from_secs(60), || {
            (self.bus.raw_len() >= n).then_some(())
        })
        .await;
        let got = self.bus.raw_len();
        assert!(got_all.is_some(), "only {got} of {n} samples arrived");
        let status = wait_for(Duration::from_secs(10), || {
            self.bus
                .last_status()
                .filter(|s| s.stats.samples >= n as u64)
        })
        .await
        .expect("a status counting every sample");
        // Nothing more may arrive (no duplicates): a wall-clock window on purpose, the claim is
        // that nothing comes within it.
        tokio::time::sleep(Duration::from_millis(300)).await;
        self.cancel.cancel();
        let stats = tokio::time::timeout(Duration::from_secs(10), self.bridge)
            .await
            .expect("bridge stops on cancel")
            .expect("join")
            .expect("bridge result");
        let raw = self.bus.raw.lock().expect("raw").clone();
        let log = self.bus.log.lock().expect("log").clone();
        for s in self.sessions {
            let _ = s.close().await;
        }
        (raw, status, log, stats)
    }
}

/// Hand-made lines: every valid sample arrives, in order, nothing dropped, and every kind of
/// bad line and every text line is counted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_valid_sample_arrives_in_order_and_bad_lines_are_counted() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let record = dir.join("record.txt");
    let mut rig = rig("rpty", Some(record.clone())).await;
    let mut chunks = Vec::new();
    for i in 0..5000u32 {
        let s = cpe_tests::pty::sample(i);
        let mut chunk = wire::encode(&s).into_bytes();
        if i % 97 == 0 {
            chunk.extend_from_slice(format!("fw: tick {i}\r\n").as_bytes());
        }
        if i % 250 == 7 {
            // A corrupted sample line (checksum digit flipped): the one after must survive.
            let mut bad = wire::encode(&Sample { seq: 999_999, ..s }).into_bytes();
            let star = bad.iter().position(|&b| b == b'*').expect("star");
            bad[star + 2] = if bad[star + 2] == b'0' { b'1' } else { b'0' };
            chunk.extend_from_slice(&bad);
        }
        if i % 1000 == 500 {
            chunk.extend_from_slice(b"\x00\xff\xfe garbage\n");
            chunk.extend_from_slice(format!("${}\n", "9".repeat(300)).as_bytes());
            // A blank line, and a sample line with a terminal's doubled carriage return.
            chunk.extend_from_slice(b"\r\n");
            let doubled = wire::encode(&Sample { seq: 999_998, ..s }).replace("\r\n", "\r\r\n");
            chunk.extend_from_slice(doubled.as_bytes());
        }
        chunks.push(chunk);
    }
    let written = chunks.concat();
    let expected = decode_reference(&written);
    assert_eq!(
        expected.samples.len(),
        5000,
        "the reference decoder disagrees with the test"
    );
    rig.stream(&chunks, 10);
    let (raw, status, log, stats) = rig.finish(expected.samples.len()).await;

    let got: Vec<Sample> = raw.iter().map(|r| r.sample).collect();
    assert_eq!(
        got.len(),
        expected.samples.len(),
        "duplicates or extra samples"
    );
    assert!(
        got == expected.samples,
        "samples differ from what was written (order or content)"
    );
    let now_ns = cpe_runtime::io::unix_ns_now();
    assert!(
        raw.windows(2).all(|w| w[0].rx_unix_ns <= w[1].rx_unix_ns),
        "rx time goes backwards"
    );
    assert!(raw
        .iter()
        .all(|r| r.rx_unix_ns <= now_ns && now_ns - r.rx_unix_ns < 120_000_000_000));

    assert_eq!(status.source, Source::Serial);
    assert_eq!(status.stats.lost, 0);
    assert_eq!(status.stats.dropped, 0);
    assert_eq!(status.stats.reconnects, 0);
    assert_eq!(status.stats.bad_lines, expected.bad_lines);
    assert_eq!(status.stats.bad_by_kind.bad_checksum, expected.bad_checksum);
    assert!(status.stats.bad_by_kind.too_long >= 5 && status.stats.bad_by_kind.binary >= 5);
    assert_eq!(status.stats.text_lines, expected.texts.len() as u64);
    assert_eq!((expected.blank_lines, expected.stray_cr), (5, 5));
    assert_eq!(status.stats.blank_lines, expected.blank_lines);
    assert_eq!(status.stats.bad_by_kind.stray_cr, expected.stray_cr);
    assert!(status.port_connected);
    let texts: Vec<String> = log.iter().map(|l| l.text.clone()).collect();
    assert_eq!(texts, expected.texts, "firmware text on cpe/<robot>/log");
    assert_eq!(stats.samples, 5000);
    assert_eq!(stats.bad_lines, expected.bad_lines);
    // --record holds exactly the bytes that came off the port.
    let recorded = std::fs::read(&record).expect("record file");
    assert!(
        recorded == written,
        "record: {} bytes, written {}",
        recorded.len(),
        written.len()
    );
}

/// The simulated robot through the pty (its own drops, corrupted lines and firmware text, plus
/// extra text and corrupted lines mixed in here), then the estimator on what arrived: the
/// contact position must match the truth.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn simulated_robot_over_the_serial_path_gives_the_right_contact_position() {
    let scenario = "straight_center";
    let mut sim = Simulator::new(scenario, 11).expect("scenario");
    let config: RobotConfig = sim.nominal_config(id("rsim"));
    let mut chunks = Vec::new();
    let mut truth: Vec<TruthMsg> = Vec::new();
    let mut n = 0u64;
    while let Some(out) = sim.next_sample() {
        let mut chunk = out.wire.clone();
        if n % 501 == 3 {
            chunk.extend_from_slice(b"mbed: battery 12.1 V\r\n");
        }
        if n % 733 == 5 {
            chunk.extend_from_slice(b"$CPE1,1,2,3,4,5,6,7,8*00\r\n"); // checksum mismatch
            chunk.extend_from_slice(b"$CPE1,12,34\r\n"); // truncated
        }
        chunks.push(chunk);
        truth.push(out.truth);
        n += 1;
    }
    let expected = decode_reference(&chunks.concat());
    assert!(expected.samples.len() > 1000, "scenario too short");

    let mut rig = rig("rsim", None).await;
    // Ten times faster than the robot: the pty applies back-pressure, nothing may be lost.
    rig.stream(&chunks, 10);
    let (raw, status, log, _) = rig.finish(expected.samples.len()).await;

    let got: Vec<Sample> = raw.iter().map(|r| r.sample).collect();
    assert!(
        got == expected.samples,
        "samples differ from what was written (order or content)"
    );
    assert_eq!(status.stats.bad_lines, expected.bad_lines);
    assert!(
        status.stats.bad_lines >= 2 * (n / 733),
        "the corrupted lines were not counted"
    );
    assert_eq!(status.stats.text_lines, expected.texts.len() as u64);
    assert_eq!(log.len(), expected.texts.len());
    assert_eq!(
        status.stats.lost, expected.lost,
        "seq gaps (samples the simulator dropped)"
    );
    assert_eq!(status.stats.dropped, 0);

    // The estimator on the received samples.
    let mut est = Estimator::new(&config, PipelineKind::DEFAULT);
    let truth_by_seq: std::collections::HashMap<u64, TruthMsg> =
        truth.iter().map(|t| (t.seq, *t)).collect();
    let mut errors_m = Vec::new();
    let mut settled = 0usize;
    let mut flagged = 0usize;
    let mut contact_start_s: Option<f64> = None;
    for r in &raw {
        let out = est.step(&r.sample);
        let Some(t) = truth_by_seq.get(&u64::from(r.sample.seq)) else {
            continue;
        };
        if !t.in_contact {
            contact_start_s = None;
            continue;
        }
        let start = *contact_start_s.get_or_insert(t.t_s);
        if t.t_s - start < 1.0 {
            continue; // settling
        }
        settled += 1;
        if let (true, Some(est_m), Some(true_m)) = (
            out.contact.in_contact,
            out.contact.from_left_m,
            t.from_left_m,
        ) {
            flagged += 1;
            errors_m.push((est_m - true_m).abs());
        }
    }
    assert!(
        settled > 1000,
        "the scenario has no settled contact ({settled} samples)"
    );
    assert!(
        flagged as f64 > 0.9 * settled as f64,
        "contact flagged on only {flagged} of {settled} settled samples"
    );
    errors_m.sort_by(f64::total_cmp);
    let median_m = errors_m[errors_m.len() / 2];
    eprintln!(
        "serial path, {scenario}: {} samples, {} bad lines, {} lost; median |from_left_m error| {:.2} mm over {flagged} settled samples",
        got.len(),
        status.stats.bad_lines,
        status.stats.lost,
        median_m * 1e3
    );
    assert!(
        median_m < 0.010,
        "median contact position error {:.1} mm",
        median_m * 1e3
    );
}

/// The bridge on a pty with a banner check against the reference config (4096 counts per
/// revolution); the firmware's boot line says 1024/1024, then a sample follows.
async fn banner_rig(
    ignore: bool,
) -> (
    TTYPort,
    tokio::task::JoinHandle<anyhow::Result<SerialStats>>,
    Bus,
    zenoh::Session,
    TTYPort,
) {
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(200))
        .expect("timeout");
    let path = slave.name().expect("slave tty name");
    let (bridge_session, port) = open_listener().await;
    let test_session = open_peer(&[port]).await;
    let bus = Bus::listen(&test_session, "r1").await;
    let opts = SerialOptions {
        status_interval: Duration::from_millis(100),
        banner: Some(cpe_bridge::outlet::BannerCheck {
            config: RobotConfig::reference(),
            ignore,
        }),
        ..SerialOptions::new(path, 921_600, id("r1"))
    };
    let bridge = tokio::spawn(cpe_bridge::serial::run(
        bridge_session,
        opts,
        CancellationToken::new(),
    ));
    let ready = wait_for(Duration::from_secs(15), || {
        bus.last_status().filter(|s| s.port_connected).map(|_| ())
    })
    .await;
    assert!(ready.is_some(), "the bridge never reported an open port");
    let mut bytes = b"boot: wire v1, 1000 Hz, cpr 1024/1024\r\n".to_vec();
    bytes.extend(wire::encode(&cpe_tests::pty::sample(1)).into_bytes());
    cpe_tests::pty::write_all(&mut master, &bytes);
    (master, bridge, bus, test_session, slave)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_boot_banner_that_contradicts_the_config_stops_the_bridge() {
    let (_master, bridge, _bus, session, _slave) = banner_rig(false).await;
    let result = tokio::time::timeout(Duration::from_secs(10), bridge)
        .await
        .expect("the bridge stops on the banner")
        .expect("join");
    let err = format!("{:#}", result.expect_err("an error"));
    assert!(
        err.contains("cpr 1024/1024") && err.contains("counts_per_rev = 4096"),
        "{err}"
    );
    assert!(err.contains("--ignore-banner"), "{err}");
    let _ = session.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_ignore_banner_a_contradicting_banner_is_a_warning() {
    let (_master, bridge, bus, session, _slave) = banner_rig(true).await;
    let got = wait_for(Duration::from_secs(10), || {
        (bus.raw_len() >= 1).then_some(())
    })
    .await;
    assert!(got.is_some(), "the sample after the banner is bridged");
    assert!(!bridge.is_finished(), "the bridge keeps running");
    bridge.abort();
    let _ = session.close().await;
}
