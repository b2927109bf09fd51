//! Bad days on the robot (issue 9, part 4), each a test:
//! * a garbage flood on `cpe/r1/raw` (50 k msg/s for 5 s) while the real robot's feed goes on;
//! * the disk fills under `cpe-viewer log --save` and `cpe-bridge serial --record`;
//! * the estimator is SIGKILLed mid-run and restarted.
//!
//! Every Zenoh session is a loopback peer (`tcp/127.0.0.1`, multicast scouting off); children
//! are killed and tmpfs mounts unmounted by drop guards, also when an assertion fails.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cpe_tests::net::{open_listening, open_peer};
use cpe_tests::process::{bin, Child};
use cpe_tests::service::{assert_converges, config, simulate, start_service, Feeder, Observer};
use zenoh::qos::CongestionControl;

const SEED: u64 = 7;

/// One test at a time: the flood fills both cores, and the others time what they see.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
/// Allowed median error of `from_left_m` once the contact has settled, m (as in
/// `estimator_service.rs`).
const TOLERANCE_M: f64 = 0.015;

/// Garbage payload number `i`: never a JSON `RawMsg` (cut JSON, wrong types, binary noise,
/// missing fields, huge numbers, empty), so each must be counted as a bad payload.
fn garbage(i: u64) -> Vec<u8> {
    let good = br#"{"seq":12,"t_us":12000,"enc_l":1,"enc_r":2,"i_l_ma":3,"i_r_ma":4,"iref_l_ma":5,"iref_r_ma":6,"rx_unix_ns":7}"#;
    match i % 7 {
        0 => good[..(i as usize % (good.len() - 1)) + 1].to_vec(),
        1 => br#"{"seq":"x","t_us":1,"enc_l":1,"enc_r":2,"i_l_ma":3,"i_r_ma":4,"iref_l_ma":5,"iref_r_ma":6,"rx_unix_ns":7}"#.to_vec(),
        2 => (0..64u64)
            .map(|k| (i.wrapping_mul(6364136223846793005).wrapping_add(k * 1442695040888963407) >> 56) as u8)
            .collect(),
        3 => br#"{"seq":1,"t_us":1}"#.to_vec(),
        4 => br#"{"seq":1e999,"t_us":1,"enc_l":1,"enc_r":2,"i_l_ma":3,"i_r_ma":4,"iref_l_ma":5,"iref_r_ma":6,"rx_unix_ns":7}"#.to_vec(),
        5 => Vec::new(),
        _ => b"[1,2,3,NaN]".to_vec(),
    }
}

/// When each `contact` message of a robot arrived.
struct Arrivals {
    at: Arc<std::sync::Mutex<Vec<Instant>>>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl Arrivals {
    async fn new(session: &zenoh::Session, robot: &str) -> Self {
        let at: Arc<std::sync::Mutex<Vec<Instant>>> = Arc::default();
        let a = Arc::clone(&at);
        let sub = session
            .declare_subscriber(cpe_protocol::keys::contact(&cpe_tests::net::robot(robot)))
            .callback(move |_| a.lock().expect("lock").push(Instant::now()))
            .await
            .expect("contact subscriber");
        Self { at, _sub: sub }
    }

    /// How many arrived in `[from, to]`, and the longest silence there (edges included).
    fn within(&self, from: Instant, to: Instant) -> (usize, Duration) {
        let at = self.at.lock().expect("lock");
        let inside: Vec<Instant> = at
            .iter()
            .copied()
            .filter(|t| *t >= from && *t <= to)
            .collect();
        let mut edges = vec![from];
        edges.extend(&inside);
        edges.push(to);
        let max_gap = edges
            .windows(2)
            .map(|w| w[1].duration_since(w[0]))
            .max()
            .unwrap_or_default();
        (inside.len(), max_gap)
    }

    /// The first arrival at or after `t`.
    fn first_after(&self, t: Instant) -> Option<Instant> {
        self.at
            .lock()
            .expect("lock")
            .iter()
            .copied()
            .find(|a| *a >= t)
    }
}

/// A flood of garbage on `cpe/r1/raw` at 50 k msg/s for 5 s (at most 250 000 messages, and
/// never more than 8 s of wall time) from a stranger's session, while the simulated robot
/// publishes its run at real time: the estimator stays up, counts every garbage message in
/// `status.bad_payloads`, and estimates every real sample, with contacts arriving throughout
/// the flood.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_flood_is_counted_and_real_estimates_go_on() {
    let _serial = SERIAL.lock().await;
    const RATE_PER_MS: u64 = 50;
    const FLOOD: Duration = Duration::from_secs(5);
    const MAX_MESSAGES: u64 = 250_000;
    let svc = start_service(&[], vec![config("straight_paper", "r1", SEED)]).await;
    let port = svc.port().await;
    let publisher = open_peer(&[port]).await;
    let stranger = open_peer(&[port]).await;
    let client = open_peer(&[port]).await;
    let observer = Observer::new(&client, "r1").await;
    let arrivals = Arrivals::new(&client, "r1").await;
    observer.wait_ready().await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;
    let run = simulate("straight_paper", SEED);
    assert!(
        run.delivered.len() > 9_000,
        "the run outlasts the flood: {} samples",
        run.delivered.len()
    );

    let sent = Arc::new(AtomicU64::new(0));
    let flood = {
        let sent = Arc::clone(&sent);
        let garbage_pub = stranger
            .declare_publisher(cpe_protocol::keys::raw(&cpe_tests::net::robot("r1")))
            .congestion_control(CongestionControl::Block)
            .await
            .expect("the stranger's raw publisher");
        tokio::spawn(async move {
            // The real feed is 2 s in when the flood starts.
            tokio::time::sleep(Duration::from_secs(2)).await;
            let start = Instant::now();
            let mut tick = tokio::time::interval(Duration::from_millis(1));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
            let mut i = 0u64;
            while start.elapsed() < FLOOD && i < MAX_MESSAGES {
                tick.tick().await;
                // Catch up to the 50 k/s schedule, never beyond it.
                let due = ((start.elapsed().as_secs_f64() * 1000.0) as u64 + 1) * RATE_PER_MS;
                while i < due.min(MAX_MESSAGES) {
                    garbage_pub.put(garbage(i)).await.expect("put garbage");
                    i += 1;
                    sent.store(i, Ordering::Relaxed);
                }
                assert!(
                    start.elapsed() < Duration::from_secs(8),
                    "the flood is bounded in time"
                );
            }
            (start, start.elapsed())
        })
    };

    feeder.publish(&run.delivered, 1.0).await;
    let (flood_start, flood_took) = flood.await.expect("flood task");
    let sent = sent.load(Ordering::Relaxed);
    let status = observer.wait_samples(run.delivered.len() as u64).await;
    let rate = sent as f64 / flood_took.as_secs_f64();
    eprintln!(
        "garbage flood: {sent} messages in {:.2} s ({rate:.0} msg/s); status.bad_payloads {}",
        flood_took.as_secs_f64(),
        status.bad_payloads
    );
    assert!(
        sent >= 100_000,
        "the flood reached at least 20 k msg/s: {sent} in {flood_took:?}"
    );

    // The estimator counted every garbage message, and only those.
    let status = {
        let seen = Arc::clone(&observer.seen);
        cpe_tests::net::wait_for(Duration::from_secs(5), || {
            seen.lock()
                .expect("lock")
                .status
                .clone()
                .filter(|s| s.bad_payloads >= sent)
        })
        .await
        .unwrap_or(status)
    };
    assert_eq!(
        status.bad_payloads, sent,
        "every garbage message counted: {status:?}"
    );
    assert_eq!(status.dropped.bad_payload, sent, "{status:?}");
    assert_eq!(status.samples, run.delivered.len() as u64, "{status:?}");
    assert_eq!(
        status.lost, run.gaps,
        "no real sample lost to the flood: {status:?}"
    );

    // The real robot's estimates went on during the flood: contact messages kept arriving
    // (at most 250 ms apart) and converge as without a flood.
    let contacts = observer.contacts();
    assert_converges(&run, &contacts, "during a garbage flood", TOLERANCE_M);
    let (during, max_gap) = arrivals.within(flood_start, flood_start + flood_took);
    eprintln!(
        "during the flood: {during} contact messages, at most {:.0} ms apart",
        max_gap.as_secs_f64() * 1e3
    );
    assert!(
        during as f64 >= 0.8 * flood_took.as_secs_f64() * 1000.0,
        "contacts at about 1 kHz during the flood: {during} in {flood_took:?}"
    );
    assert!(
        max_gap < Duration::from_millis(250),
        "contacts kept arriving during the flood: a {max_gap:?} silence"
    );
    svc.stop().await;
    for s in [publisher, stranger, client] {
        s.close().await.expect("close");
    }
}

/// `cpe-estimator run` for robot r1 (straight_paper's nominal config) as a child process,
/// connecting to the test's router on `port`.
fn spawn_estimator(dir: &std::path::Path, port: u16, n: u32) -> Child {
    let cfg = dir.join("r1.toml");
    if !cfg.exists() {
        let toml = config("straight_paper", "r1", SEED)
            .to_toml_string()
            .expect("config as TOML");
        std::fs::write(&cfg, toml).expect("write the config");
    }
    let connect = cpe_tests::net::endpoint(port);
    Child::spawn(
        &bin("cpe-estimator"),
        &[
            "run",
            "--config",
            cfg.to_str().expect("utf-8 path"),
            "--connect",
            &connect,
            "--status-interval-s",
            "0.2",
        ],
        dir.join(format!("estimator-{n}.stderr")),
    )
}

/// The estimator process is SIGKILLed 3 s into a real-time run and restarted 2 s later. The
/// lab's logger (`cpe-viewer log --save`, here in-process) keeps the feed's truth without a
/// gap, while its contact series has exactly one gap, as long as the outage, broken by a NaN
/// row (not a line drawn across it), read back with the Python rerun-sdk; the first estimate
/// after the restart arrives within 1 s of starting the new process.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estimator_sigkill_and_restart_leave_a_gap_and_resume_within_1s() {
    let _serial = SERIAL.lock().await;
    let tmp = tempfile::tempdir().expect("temp dir");
    let (hub, port) =
        open_listening(cpe_tests::net::peer_args(&[]).with_mode(cpe_runtime::Mode::Router)).await;
    let rrd = tmp.path().join("lab.rrd");
    let logger_session = open_peer(&[port]).await;
    let cancel_logger = tokio_util::sync::CancellationToken::new();
    let logger = tokio::spawn(cpe_viewer::logger::run(
        logger_session,
        cpe_viewer::logger::LogOptions {
            robot: cpe_tests::net::robot("r1").into(),
            save: Some(rrd.clone()),
            status_interval: Some(Duration::from_millis(100)),
            ..Default::default()
        },
        cancel_logger.clone(),
    ));
    let _stop_logger = cancel_logger.clone().drop_guard();

    let mut estimator = spawn_estimator(tmp.path(), port, 1);
    let observer = Observer::new(&hub, "r1").await;
    let arrivals = Arrivals::new(&hub, "r1").await;
    observer.wait_ready().await;
    let publisher = open_peer(&[port]).await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;
    // The logger's liveliness token is declared after all its subscribers. (A subscriber on
    // `pose` alone could be the observer's, or the logger's first of several.)
    cpe_runtime::presence::wait_until_alive(
        &publisher,
        &cpe_tests::net::robot("r1"),
        &["viewer"],
        std::time::Duration::from_secs(60),
        &tokio_util::sync::CancellationToken::new(),
    )
    .await
    .expect("the logger subscribes");

    let mut run = simulate("straight_paper", SEED);
    // Stamped as a bridge reading the port in real time would (the simulation stamps them all
    // at once): the logger places a restarted estimator by these receive times.
    let t0 = cpe_runtime::io::unix_ns_now();
    for (raw, _) in &mut run.delivered {
        raw.rx_unix_ns = t0 + u64::from(raw.sample.t_us) * 1_000;
    }
    let samples = run.delivered.clone();
    let feed = tokio::spawn(async move {
        feeder.publish(&samples, 1.0).await;
        feeder
    });
    // The scenario's own timing (wall clock on purpose): killed 3 s into the real-time run, out
    // for 2 s; the gap in the recording is checked against that outage.
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert!(estimator.is_running(), "{}", estimator.stderr());
    estimator.kill();
    let killed = Instant::now();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let restarted = Instant::now();
    let mut estimator = spawn_estimator(tmp.path(), port, 2);
    let first =
        cpe_tests::net::wait_for(Duration::from_secs(5), || arrivals.first_after(restarted))
            .await
            .unwrap_or_else(|| {
                panic!(
                    "no estimate within 5 s of the restart: {}",
                    estimator.stderr()
                )
            });
    let resume = first.duration_since(restarted);
    let silent = arrivals
        .first_after(killed)
        .map(|f| f.duration_since(killed))
        .unwrap_or_default();
    eprintln!(
        "estimates resumed {:.0} ms after the restart (silent for {:.2} s after the kill)",
        resume.as_secs_f64() * 1e3,
        silent.as_secs_f64()
    );
    assert!(
        resume <= Duration::from_secs(1),
        "estimates resume within 1 s of the restart: {resume:?}"
    );

    let feeder = feed.await.expect("feed task");
    // The restarted estimator estimates the rest: wait until the contact of the last sample fed
    // has arrived (contacts come in order, so every one before it has too).
    let last_fed = u64::from(run.delivered.last().expect("samples").0.sample.seq);
    cpe_tests::net::wait_for(Duration::from_secs(10), || {
        let seen = observer.seen.lock().expect("lock");
        seen.contacts
            .last()
            .filter(|c| c.seq == last_fed)
            .map(|_| ())
    })
    .await;
    assert!(estimator.is_running(), "{}", estimator.stderr());
    // The new estimator counts its time from 0 again: its first contact is where t_s drops.
    let contacts = observer.contacts();
    let restart_at = contacts
        .windows(2)
        .position(|w| w[1].t_s < w[0].t_s - 0.5)
        .map(|i| i + 1)
        .expect("the restarted estimator's contacts");
    let first_seq = contacts[restart_at].seq;
    let after_restart = (contacts.len() - restart_at) as u64;
    let fed_after = run
        .delivered
        .iter()
        .filter(|(r, _)| u64::from(r.sample.seq) >= first_seq)
        .count() as u64;
    assert_eq!(
        after_restart, fed_after,
        "the restarted estimator estimates every sample from its first (seq {first_seq}) on"
    );
    cancel_logger.cancel();
    let report = tokio::time::timeout(Duration::from_secs(60), logger)
        .await
        .expect("the logger stops")
        .expect("logger task")
        .expect("logger ran");
    assert_eq!(report.dropped(), 0, "{report:?}");

    let v = cpe_tests::viewer::check_rrd(&rrd, &["--robot", "r1", "--gaps-over", "0.25"])
        .expect("python check of the lab .rrd");
    let gaps = &v["robots"]["r1"]["gaps"];
    eprintln!("gaps in the lab .rrd: {gaps}");
    let truth_gaps = gaps["truth/force_n"].as_array().expect("truth gaps");
    assert!(
        truth_gaps.is_empty(),
        "the logger kept logging the feed: {gaps}"
    );
    let contact_gaps = gaps["contact/force_n"].as_array().expect("contact gaps");
    assert_eq!(contact_gaps.len(), 1, "one gap, the outage: {gaps}");
    let g = &contact_gaps[0];
    let len_s = g["s"].as_f64().expect("gap length");
    assert!(
        (1.9..=3.5).contains(&len_s),
        "the gap lasts the outage (2 s + the restart): {g}"
    );
    assert_eq!(
        g["broken"], true,
        "a NaN row breaks the line at the gap: {g}"
    );
    drop(feeder);
    for s in [publisher, hub] {
        s.close().await.expect("close");
    }
}

/// A small tmpfs mounted on a fresh temp dir, unmounted when dropped (also when the test
/// fails). Mounting needs root: CI runs as root, where a failing mount is a failure; elsewhere
/// the test is skipped with a message (as `cpe_tests::env::require` does for tools).
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(size: &str, test: &str) -> Option<Self> {
        if !cpe_tests::env::is_root() {
            eprintln!(
                "SKIPPED {test}: mounting a {size} tmpfs to fill needs root (CI runs as root)"
            );
            return None;
        }
        let dir = tempfile::tempdir().expect("temp dir");
        let out = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .output()
            .expect("run mount");
        assert!(
            out.status.success(),
            "mount -t tmpfs -o size={size} failed as root: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Some(Self { dir })
    }

    fn path(&self) -> &std::path::Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        // Lazy: a child still holding a file open must not leave the mount behind.
        let ok = std::process::Command::new("umount")
            .arg("-l")
            .arg(self.dir.path())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok {
            eprintln!("cannot unmount the tmpfs at {}", self.dir.path().display());
        }
    }
}

/// The disk fills under `cpe-viewer log --save` (the real binary, on a 512 KiB tmpfs): it logs
/// one clear ERROR naming the file, goes on receiving and counting everything (its status),
/// stops cleanly on SIGTERM, and the file written so far reads back with the Python rerun-sdk.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn logger_survives_a_full_disk_and_keeps_a_readable_file() {
    let _serial = SERIAL.lock().await;
    let Some(disk) = Tmpfs::mount("512k", "logger_survives_a_full_disk") else {
        return;
    };
    let rrd = disk.path().join("lab.rrd");
    let tmp = tempfile::tempdir().expect("temp dir");
    let mut logger = Child::spawn(
        &bin("cpe-viewer"),
        &[
            "log",
            "--robot",
            "r1",
            "--save",
            rrd.to_str().expect("utf-8"),
            "--listen",
            "tcp/127.0.0.1:0",
            "--status-interval-s",
            "0.1",
        ],
        tmp.path().join("logger.stderr"),
    );
    let listening = logger.wait_endpoint(Duration::from_secs(30));
    let pub_session = cpe_runtime::ZenohArgs::loopback(&[], &[&listening])
        .open()
        .await
        .expect("publisher session");
    // 60 s of a robot at 1 kHz, published ten times faster: far more than 512 KiB of .rrd.
    let msgs = cpe_tests::viewer::synthetic_robot(
        "r1",
        60_000,
        cpe_tests::viewer::SyntheticContact::default(),
    );
    cpe_tests::viewer::wait_subscribed_all(&pub_session, &msgs, Duration::from_secs(15))
        .await
        .unwrap_or_else(|e| panic!("{e}: {}", logger.stderr()));
    cpe_tests::viewer::publish(&pub_session, &msgs, 40)
        .await
        .expect("publish");
    // The logger keeps running: its status counts every message, after the disk filled too.
    cpe_tests::viewer::wait_logged(
        &pub_session,
        cpe_tests::viewer::per_sample_count(&msgs),
        Duration::from_secs(60),
    )
    .await
    .unwrap_or_else(|e| panic!("{e}: {}", logger.stderr()));
    assert!(logger.is_running(), "{}", logger.stderr());
    // SIGTERM: it drains and exits 0 within 30 s, the full disk notwithstanding.
    assert!(logger.signal("TERM"), "kill -TERM");
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(st) = logger.try_status() {
            break st;
        }
        assert!(
            Instant::now() < deadline,
            "the logger did not stop within 30 s of SIGTERM: {}",
            logger.stderr()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let stderr = logger.stderr();
    assert!(status.success(), "the logger exits 0: {status:?}\n{stderr}");
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("ERROR") && l.contains("cannot write the recording"))
        .collect();
    assert_eq!(
        errors.len(),
        1,
        "one clear ERROR for the full disk: {stderr}"
    );
    assert!(errors[0].contains("lab.rrd"), "{}", errors[0]);
    eprintln!("{}", errors[0]);
    for l in stderr.lines().filter(|l| l.contains("ERROR")) {
        eprintln!("stderr: {l}");
    }
    let kept = std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0);
    eprintln!("full disk: {kept} bytes of .rrd kept on a 512 KiB tmpfs");
    assert!(
        kept > 100_000,
        "the file keeps what was written: {kept} bytes"
    );
    let v = cpe_tests::viewer::check_rrd(&rrd, &["--robot", "r1"])
        .expect("the file written so far reads back");
    assert_eq!(v["ok"], true, "{v}");
    eprintln!("read back: newest mbed_time {} s", v["max_mbed_time_s"]);
    assert!(
        v["max_mbed_time_s"].as_f64().unwrap_or(0.0) > 1.0,
        "more than the first second is readable: {v}"
    );
    pub_session.close().await.expect("close");
}

/// The disk fills under `cpe-bridge serial --record`: the bridge logs an ERROR once, keeps
/// publishing every sample, and the record file keeps only complete lines, every one a valid
/// sample in order from the first.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bridge_record_survives_a_full_disk_with_complete_lines() {
    let _serial = SERIAL.lock().await;
    use cpe_protocol::wire::{self, Frame, LineDecoder};
    use serialport::SerialPort;
    const SAMPLES: u32 = 20_000;
    let Some(disk) = Tmpfs::mount("256k", "bridge_record_survives_a_full_disk") else {
        return;
    };
    let record = disk.path().join("robot.rec");
    let tmp = tempfile::tempdir().expect("temp dir");
    let (mut master, slave) = serialport::TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(200))
        .expect("timeout");
    let mut bridge = Child::spawn(
        &bin("cpe-bridge"),
        &[
            "serial",
            "--port",
            &slave.name().expect("slave tty name"),
            "--robot",
            "r1",
            "--record",
            record.to_str().expect("utf-8"),
            "--listen",
            "tcp/127.0.0.1:0",
            "--status-interval-s",
            "0.1",
        ],
        tmp.path().join("bridge.stderr"),
    );
    let listening = bridge.wait_endpoint(Duration::from_secs(30));
    let session = cpe_runtime::ZenohArgs::loopback(&[], &[&listening])
        .open()
        .await
        .expect("test session");
    let raw = Arc::new(AtomicU64::new(0));
    let status = Arc::new(AtomicU64::new(0));
    let (r, s) = (Arc::clone(&raw), Arc::clone(&status));
    let _raw_sub = session
        .declare_subscriber("cpe/r1/raw")
        .callback(move |_| {
            r.fetch_add(1, Ordering::Relaxed);
        })
        .await
        .expect("raw subscriber");
    let _status_sub = session
        .declare_subscriber("cpe/r1/status")
        .callback(move |_| {
            s.fetch_add(1, Ordering::Relaxed);
        })
        .await
        .expect("status subscriber");
    // A status from the bridge: its session and ours know each other.
    cpe_tests::net::wait_for(Duration::from_secs(15), || {
        (status.load(Ordering::Relaxed) > 0).then_some(())
    })
    .await
    .unwrap_or_else(|| panic!("no bridge status within 15 s: {}", bridge.stderr()));

    // 20 000 lines (about 1.4 MB) into a 256 KiB disk, at 5 lines per ms.
    let writer = std::thread::spawn(move || {
        let start = Instant::now();
        for i in 0..SAMPLES {
            let bytes = wire::encode(&cpe_tests::pty::sample(i)).into_bytes();
            cpe_tests::pty::write_all(&mut master, &bytes);
            if i % 5 == 4 {
                let due = start + Duration::from_millis(u64::from(i / 5));
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
            }
        }
        master
    });
    let _master = writer.join().expect("pty writer");
    let got = cpe_tests::net::wait_for(Duration::from_secs(20), || {
        let n = raw.load(Ordering::Relaxed);
        (n >= u64::from(SAMPLES)).then_some(n)
    })
    .await;
    let stderr = bridge.stderr();
    assert_eq!(
        got,
        Some(u64::from(SAMPLES)),
        "the bridge published every sample, after the disk filled too ({} seen): {stderr}",
        raw.load(Ordering::Relaxed)
    );
    assert!(bridge.is_running(), "the bridge still runs: {stderr}");
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("ERROR") && l.contains("cannot append to the record file"))
        .collect();
    assert_eq!(
        errors.len(),
        1,
        "one clear ERROR for the full disk: {stderr}"
    );
    eprintln!("{}", errors[0]);

    let bytes = std::fs::read(&record).expect("the record file is there");
    let mut d = LineDecoder::new();
    d.extend(&bytes);
    let mut seqs = Vec::new();
    while let Some(f) = d.next_frame() {
        match f {
            Frame::Sample(s) => seqs.push(s.seq),
            other => panic!("only complete sample lines in the record: {other:?}"),
        }
    }
    assert!(
        d.pending().is_empty(),
        "no cut line at the end of the record"
    );
    eprintln!(
        "full disk: {} bytes of record kept on a 256 KiB tmpfs: {} complete lines of {SAMPLES}",
        bytes.len(),
        seqs.len()
    );
    assert!(
        seqs.len() > 2_000,
        "the record keeps what fit: {} lines",
        seqs.len()
    );
    assert!(seqs.len() < SAMPLES as usize, "the disk did fill");
    assert!(
        seqs.iter().enumerate().all(|(k, s)| *s as usize == k),
        "the lines kept are the first ones, in order"
    );
    session.close().await.expect("close");
    drop(bridge);
    drop(disk);
}
