//! `cpe-bridge replay` and `cpe-bridge sim` (live) in-process on loopback: what they publish is
//! exactly what the capture or the simulator holds, in order, with the timing asked for.

use std::io::Read;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_bridge::live::{LiveSimOptions, LiveSummary};
use cpe_bridge::replay::{Pace, ReplayOptions};
use cpe_protocol::keys;
use cpe_protocol::msg::{LogMsg, RawMsg, TruthMsg};
use cpe_protocol::status::{Source, StatusMsg};
use cpe_protocol::wire::{self, Sample};
use cpe_protocol::RobotId;
use cpe_runtime::ZenohArgs;
use cpe_sim::Simulator;
use serialport::{SerialPort, TTYPort};
use tokio_util::sync::CancellationToken;

fn id(robot: &str) -> RobotId {
    RobotId::new(robot).expect("robot id")
}

/// A service session listening on a port the OS picks and a test session connected to it.
async fn pair() -> (zenoh::Session, zenoh::Session) {
    let service = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
        .open()
        .await
        .expect("service session");
    let ep = cpe_runtime::presence::tcp_endpoint(&service)
        .await
        .expect("the service session listens on tcp");
    let test = ZenohArgs::loopback(&[], &[&ep])
        .open()
        .await
        .expect("test session");
    (service, test)
}

type Store<T> = Arc<Mutex<Vec<T>>>;

async fn collect<T: serde::de::DeserializeOwned + Send + 'static>(
    session: &zenoh::Session,
    key: String,
) -> (zenoh::pubsub::Subscriber<()>, Store<T>) {
    let store: Store<T> = Arc::default();
    let sink = store.clone();
    let sub = session
        .declare_subscriber(key)
        .callback(move |s| {
            if let Ok(v) = serde_json::from_slice::<T>(&s.payload().to_bytes()) {
                sink.lock().expect("store").push(v);
            }
        })
        .await
        .expect("subscriber");
    (sub, store)
}

/// Wait (10 s at most) until `arrived` holds: what the service published has reached us.
async fn until(mut arrived: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !arrived() && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Whether the newest status in `status` is a bridge's counting `samples`.
fn last_counts(status: &Store<StatusMsg>, samples: usize) -> bool {
    matches!(
        status.lock().expect("status").last(),
        Some(StatusMsg::Bridge(s)) if s.stats.samples == samples as u64
    )
}

/// Wait until the service session knows our subscribers.
async fn settle(test: &zenoh::Session, service: &zenoh::Session) {
    cpe_runtime::publish::wait_declarations_reach(test, service, Duration::from_secs(10))
        .await
        .expect("the sessions connect");
}

fn sample(seq: u32, t_us: u32) -> Sample {
    Sample {
        seq,
        t_us,
        enc_l: seq as i32,
        enc_r: -(seq as i32),
        i_l_ma: 5,
        i_r_ma: 6,
        iref_l_ma: 7,
        iref_r_ma: 8,
    }
}

/// A capture of `n` samples 1 ms apart whose t_us wraps in the middle, with a gap of 3, text
/// and two bad lines.
fn capture(n: u32) -> (Vec<u8>, Vec<Sample>) {
    let mut bytes = b"boot: cpe fw 1.0\r\n".to_vec();
    let mut samples = Vec::new();
    let t0 = u32::MAX - 1000 * (n / 2);
    for i in 0..n {
        if (100..103).contains(&i) {
            continue; // lost on the robot
        }
        let s = sample(i, t0.wrapping_add(1000 * i));
        bytes.extend_from_slice(wire::encode(&s).as_bytes());
        samples.push(s);
        if i == 50 {
            bytes.extend_from_slice(b"$CPE1,garbage*00\r\n\x01\x02\n");
        }
    }
    (bytes, samples)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_publishes_every_sample_in_order_with_its_timing() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (bytes, want) = capture(600);
    let file = dir.join("capture.txt");
    std::fs::write(&file, &bytes).expect("write capture");
    let (service, test) = pair().await;
    let (_r, raw) = collect::<RawMsg>(&test, keys::raw(&id("rrep"))).await;
    let (_l, log) = collect::<LogMsg>(&test, keys::log(&id("rrep"))).await;
    let (_s, status) = collect::<StatusMsg>(&test, keys::status(&id("rrep"))).await;
    settle(&test, &service).await;

    let opts = ReplayOptions {
        pace: Pace::Speed(2.0),
        status_interval: Duration::from_millis(100),
        ..ReplayOptions::new(&file, id("rrep"))
    };
    let summary = cpe_bridge::replay::run(service.clone(), opts, CancellationToken::new())
        .await
        .expect("replay");
    assert!(summary.complete);
    assert_eq!(summary.stats.samples, want.len() as u64);
    assert_eq!(summary.stats.lost, 3);
    assert_eq!(summary.stats.bad_lines, 2);
    assert_eq!(summary.stats.text_lines, 1);
    // 599 ms of MBED time across the t_us wrap...
    assert!(
        (summary.capture_s - 0.599).abs() < 1e-9,
        "capture_s {}",
        summary.capture_s
    );
    // ...replayed at twice the speed cannot take less than half of it (pacing happened).
    assert!(
        summary.wall_s >= 0.95 * 0.599 / 2.0,
        "wall_s {}",
        summary.wall_s
    );

    until(|| raw.lock().expect("raw").len() >= want.len() && last_counts(&status, want.len()))
        .await;
    let got: Vec<Sample> = raw.lock().expect("raw").iter().map(|r| r.sample).collect();
    assert!(
        got == want,
        "replayed samples differ ({} of {})",
        got.len(),
        want.len()
    );
    assert_eq!(
        log.lock()
            .expect("log")
            .first()
            .map(|l| l.text.clone())
            .as_deref(),
        Some("boot: cpe fw 1.0")
    );
    let last = status
        .lock()
        .expect("status")
        .last()
        .cloned()
        .expect("a status");
    let StatusMsg::Bridge(last) = last else {
        panic!("not a bridge status: {last:?}")
    };
    assert_eq!(last.source, Source::Replay);
    assert_eq!(last.stats.samples, want.len() as u64);
    let _ = service.close().await;
    let _ = test.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_max_is_not_paced_and_still_loses_nothing() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (bytes, want) = capture(3000);
    let file = dir.join("capture.txt");
    std::fs::write(&file, &bytes).expect("write capture");
    let (service, test) = pair().await;
    let (_r, raw) = collect::<RawMsg>(&test, keys::raw(&id("rmax"))).await;
    settle(&test, &service).await;
    let opts = ReplayOptions {
        pace: Pace::Max,
        ..ReplayOptions::new(&file, id("rmax"))
    };
    let summary = cpe_bridge::replay::run(service.clone(), opts, CancellationToken::new())
        .await
        .expect("replay");
    assert!(summary.complete);
    assert!(summary.capture_s > 2.9);
    let deadline = Instant::now() + Duration::from_secs(10);
    while raw.lock().expect("raw").len() < want.len() && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let got: Vec<Sample> = raw.lock().expect("raw").iter().map(|r| r.sample).collect();
    assert!(
        got == want,
        "replayed samples differ ({} of {})",
        got.len(),
        want.len()
    );
    let _ = service.close().await;
    let _ = test.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_cancel_stops_a_long_capture_early() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (bytes, _) = capture(20_000); // 20 s at speed 1
    let file = dir.join("capture.txt");
    std::fs::write(&file, &bytes).expect("write capture");
    let (service, test) = pair().await;
    let cancel = CancellationToken::new();
    let stopper = cancel.clone();
    tokio::spawn(async move {
        // Wall clock on purpose: cancelled half a second into a 20 s replay.
        tokio::time::sleep(Duration::from_millis(500)).await;
        stopper.cancel();
    });
    let summary = tokio::time::timeout(
        Duration::from_secs(10),
        cpe_bridge::replay::run(
            service.clone(),
            ReplayOptions::new(&file, id("rcan")),
            cancel,
        ),
    )
    .await
    .expect("replay stops on cancel")
    .expect("replay");
    assert!(!summary.complete);
    assert!(summary.stats.samples > 0 && summary.stats.samples < 20_000);
    let _ = service.close().await;
    let _ = test.close().await;
}

/// Equal up to JSON's float round trip (serde_json's default parser may be 1 ulp off).
fn same_truth(a: &TruthMsg, b: &TruthMsg) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0);
    a.seq == b.seq
        && a.in_contact == b.in_contact
        && match (a.from_left_m, b.from_left_m) {
            (Some(x), Some(y)) => close(x, y),
            (None, None) => true,
            _ => false,
        }
        && close(a.t_s, b.t_s)
        && close(a.force_n, b.force_n)
        && close(a.x_m, b.x_m)
        && close(a.y_m, b.y_m)
        && close(a.heading_rad, b.heading_rad)
}

/// What the simulator emits for (scenario, seed), straight from the library.
fn reference(scenario: &str, seed: u64) -> (Vec<Sample>, Vec<TruthMsg>, Vec<u8>) {
    let mut sim = Simulator::new(scenario, seed).expect("scenario");
    let (mut samples, mut truth, mut wire) = (Vec::new(), Vec::new(), Vec::new());
    while let Some(out) = sim.next_sample() {
        samples.extend(out.sample);
        truth.push(out.truth);
        wire.extend_from_slice(&out.wire);
    }
    (samples, truth, wire)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_sim_publishes_the_simulator_samples_and_truth_in_real_time() {
    let (scenario, seed, speed) = ("straight_center", 3, 8.0);
    let (want_samples, want_truth, _) = reference(scenario, seed);
    let (service, test) = pair().await;
    let (_r, raw) = collect::<RawMsg>(&test, keys::raw(&id("rlive"))).await;
    let (_t, truth) = collect::<TruthMsg>(&test, keys::truth(&id("rlive"))).await;
    let (_s, status) = collect::<StatusMsg>(&test, keys::status(&id("rlive"))).await;
    settle(&test, &service).await;
    let opts = LiveSimOptions {
        speed,
        status_interval: Duration::from_millis(200),
        ..LiveSimOptions::new(scenario, seed, id("rlive"))
    };
    let started = Instant::now();
    let summary: LiveSummary =
        cpe_bridge::live::run_summary(service.clone(), opts, CancellationToken::new())
            .await
            .expect("live sim");
    let wall_s = started.elapsed().as_secs_f64();
    assert!(summary.complete);
    assert_eq!(summary.periods, want_truth.len() as u64);
    // Real time, scaled: the run cannot be shorter than the scenario / speed.
    let scenario_s = want_truth.len() as f64 * 1e-3;
    assert!(
        wall_s >= 0.95 * scenario_s / speed,
        "took {wall_s} s for {scenario_s} s at x{speed}"
    );
    eprintln!(
        "live sim: {} periods in {wall_s:.2} s at x{speed} (ideal {:.2} s), max late {:.2} ms",
        summary.periods,
        scenario_s / speed,
        summary.max_late_s * 1e3
    );
    until(|| {
        raw.lock().expect("raw").len() >= want_samples.len()
            && truth.lock().expect("truth").len() >= want_truth.len()
            && last_counts(&status, want_samples.len())
    })
    .await;
    let got: Vec<Sample> = raw.lock().expect("raw").iter().map(|r| r.sample).collect();
    assert!(
        got == want_samples,
        "published samples differ ({} of {})",
        got.len(),
        want_samples.len()
    );
    let got_truth = truth.lock().expect("truth").clone();
    assert_eq!(got_truth.len(), want_truth.len(), "truth messages");
    for (g, w) in got_truth.iter().zip(&want_truth) {
        assert!(same_truth(g, w), "truth differs: got {g:?}, want {w:?}");
    }
    let last = status
        .lock()
        .expect("status")
        .last()
        .cloned()
        .expect("a status");
    let StatusMsg::Bridge(last) = last else {
        panic!("not a bridge status: {last:?}")
    };
    assert_eq!(last.source, Source::Sim);
    assert_eq!(last.stats.samples, want_samples.len() as u64);
    let _ = service.close().await;
    let _ = test.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_sim_serial_out_writes_the_exact_wire_bytes_to_the_device() {
    let (scenario, seed, speed) = ("straight_left", 5, 16.0);
    let (_, want_truth, want_wire) = reference(scenario, seed);
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master
        .set_timeout(Duration::from_millis(100))
        .expect("timeout");
    let slave_path = PathBuf::from(slave.name().expect("slave name"));
    let (service, test) = pair().await;
    let (_r, raw) = collect::<RawMsg>(&test, keys::raw(&id("rser"))).await;
    let (_t, truth) = collect::<TruthMsg>(&test, keys::truth(&id("rser"))).await;
    settle(&test, &service).await;

    let reader = std::thread::spawn(move || {
        let mut got = Vec::new();
        let mut buf = [0u8; 4096];
        let deadline = Instant::now() + Duration::from_secs(30);
        while got.len() < want_wire.len() && Instant::now() < deadline {
            match master.read(&mut buf) {
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) => panic!("pty read: {e}"),
            }
        }
        (got, want_wire)
    });
    let opts = LiveSimOptions {
        speed,
        serial_out: Some(slave_path),
        ..LiveSimOptions::new(scenario, seed, id("rser"))
    };
    let summary = cpe_bridge::live::run_summary(service.clone(), opts, CancellationToken::new())
        .await
        .expect("live sim");
    assert!(summary.complete);
    let (got, want_wire) = reader.join().expect("reader");
    assert_eq!(got.len(), want_wire.len(), "bytes on the device");
    assert!(
        got == want_wire,
        "the device got different bytes than the simulator's wire"
    );
    // Every truth message has arrived, so would any raw put before it.
    until(|| truth.lock().expect("truth").len() >= want_truth.len()).await;
    assert!(
        raw.lock().expect("raw").is_empty(),
        "--serial-out must not publish raw"
    );
    assert_eq!(truth.lock().expect("truth").len(), want_truth.len());
    drop(slave);
    let _ = service.close().await;
    let _ = test.close().await;
}

/// Keys of the liveliness tokens alive now under `pattern`.
async fn alive(session: &zenoh::Session, pattern: &str) -> Vec<String> {
    let replies = session
        .liveliness()
        .get(pattern)
        .timeout(Duration::from_secs(2))
        .await
        .expect("liveliness get");
    let mut keys = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            keys.push(sample.key_expr().to_string());
        }
    }
    keys
}

/// Poll the tokens matching `pattern` until they are `want` (5 s at most); the last answer.
async fn alive_becomes(session: &zenoh::Session, pattern: &str, want: &[&str]) -> Vec<String> {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let now = alive(session, pattern).await;
        if now == want || Instant::now() >= deadline {
            return now;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_liveliness_token_lives_exactly_as_long_as_the_service() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let (bytes, _) = capture(2_000); // 2 s at speed 1
    let file = dir.join("capture.txt");
    std::fs::write(&file, &bytes).expect("write capture");
    let (service, test) = pair().await;
    settle(&test, &service).await;
    assert!(alive(&test, "cpe/ralive/alive/*").await.is_empty());
    let task = tokio::spawn(cpe_bridge::replay::run(
        service.clone(),
        ReplayOptions::new(&file, id("ralive")),
        CancellationToken::new(),
    ));
    assert_eq!(
        alive_becomes(&test, "cpe/ralive/alive/*", &["cpe/ralive/alive/bridge"]).await,
        ["cpe/ralive/alive/bridge"]
    );
    let summary = task.await.expect("join").expect("replay");
    assert!(summary.complete);
    assert!(
        alive_becomes(&test, "cpe/ralive/alive/*", &[])
            .await
            .is_empty(),
        "token still alive after the service ended"
    );
    let _ = service.close().await;
    let _ = test.close().await;
}
