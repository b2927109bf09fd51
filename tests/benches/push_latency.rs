//! Estimate → command latency of the pusher service: from the put of the newest pose and contact
//! estimate that a control tick steered on to the arrival of that tick's `cmd`, against a bare
//! Zenoh hop measured in the same run.
//!
//! `cargo bench -p cpe-tests --bench push_latency`. On loopback: a stand-in for the estimator
//! puts a pose and a contact every millisecond (the estimator's 1 kHz; the box held at the
//! bumper's centre, the robot creeping forward), `cpe-pusher run` runs in-process on its own
//! session with a straight path, and a monitor on the estimator's session times each `cmd` from
//! the put of the estimate its tick used. The tick's `push` state names that estimate (its `t_s`)
//! and follows its `cmd` on the same link. `CPE_BENCH_SECONDS=S` sets the run (default 30 s, 600
//! ticks). Prints a table and one JSON line; target: p99 ≤ 20 ms.
//!
//! The pusher ticks at 20 Hz, so a change in the estimate reaches a command after up to one tick
//! (50 ms) plus this latency; this measures how stale the estimate a command was computed from
//! is when the command arrives.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_protocol::config::RobotConfig;
use cpe_protocol::msg::{ContactMsg, PoseMsg};
use cpe_protocol::push::{PathMsg, PathSegment, PathStart, PushMsg};
use cpe_protocol::{keys, RobotId};
use cpe_pusher::service::{run, RunOptions};
use cpe_tests::latency::{bare_hop, open, stats};
use tokio_util::sync::CancellationToken;

/// The estimate stand-in's rate, Hz.
const ESTIMATE_HZ: u64 = 1000;

#[derive(Default)]
struct Seen {
    /// Put time of estimate `i` (its `t_s` = i / ESTIMATE_HZ).
    sent: Vec<Instant>,
    /// Arrival of the newest `cmd`.
    last_cmd: Option<Instant>,
    /// Estimate → command, ms.
    lat: Vec<f64>,
    ticks: u64,
}

async fn through_the_pusher(seconds: f64) -> (Vec<f64>, u64) {
    let est = open(&["tcp/127.0.0.1:0"], &[]).await;
    let ep = cpe_runtime::presence::tcp_endpoint(&est)
        .await
        .expect("endpoint");
    let pusher_session = open(&[], &[ep.as_str()]).await;
    let config = RobotConfig::reference();
    let robot: RobotId = config.robot.id.clone();
    let seen: Arc<Mutex<Seen>> = Arc::default();
    let mut subs = Vec::new();
    for is_cmd in [true, false] {
        let seen = Arc::clone(&seen);
        let key = if is_cmd {
            keys::cmd(&robot)
        } else {
            keys::push(&robot)
        };
        subs.push(
            est.declare_subscriber(key)
                .callback(move |s| {
                    let now = Instant::now();
                    let Ok(mut st) = seen.lock() else { return };
                    if is_cmd {
                        st.last_cmd = Some(now);
                        return;
                    }
                    let Ok(p) = serde_json::from_slice::<PushMsg>(&s.payload().to_bytes()) else {
                        return;
                    };
                    st.ticks += 1;
                    let i = (p.t_s * ESTIMATE_HZ as f64).round() as usize;
                    if let (Some(sent), Some(cmd)) = (st.sent.get(i).copied(), st.last_cmd) {
                        let ms = cmd.saturating_duration_since(sent).as_secs_f64() * 1e3;
                        st.lat.push(ms);
                    }
                })
                .await
                .expect("subscribe"),
        );
    }
    let start_x = config.robot.bumper_offset_m + 0.1;
    let path = PathMsg::segments(
        PathStart {
            x_m: start_x,
            y_m: 0.0,
            heading_rad: 0.0,
        },
        vec![PathSegment::Line { length_m: 1000.0 }],
    );
    let cancel = CancellationToken::new();
    let pusher = tokio::spawn(run(
        pusher_session.clone(),
        RunOptions {
            path: Some(path),
            ..RunOptions::new(config.clone())
        },
        cancel.clone(),
    ));
    cpe_runtime::presence::wait_until_alive(
        &est,
        &robot,
        &["pusher"],
        Duration::from_secs(30),
        &CancellationToken::new(),
    )
    .await
    .expect("the pusher's token");
    let pose_pub = cpe_runtime::publish::json_publisher(
        &est,
        keys::pose(&robot),
        zenoh::qos::CongestionControl::Block,
    )
    .await
    .expect("pose publisher");
    let contact_pub = cpe_runtime::publish::json_publisher(
        &est,
        keys::contact(&robot),
        zenoh::qos::CongestionControl::Block,
    )
    .await
    .expect("contact publisher");
    let half_w = config.robot.track_width_m / 2.0;
    let n = (seconds * ESTIMATE_HZ as f64) as u64;
    let mut tick = tokio::time::interval(Duration::from_micros(1_000_000 / ESTIMATE_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    for i in 0..n {
        tick.tick().await;
        let t_s = i as f64 / ESTIMATE_HZ as f64;
        let pose = PoseMsg {
            t_s,
            seq: i,
            x_m: 0.05 * t_s,
            y_m: 0.0,
            heading_rad: 0.0,
            v_m_s: 0.05,
            omega_rad_s: 0.0,
        };
        let contact = ContactMsg {
            t_s,
            seq: i,
            in_contact: true,
            force_n: 10.0,
            force_magnitude_n: Some(10.0),
            from_left_m: Some(half_w),
            from_right_m: Some(half_w),
            std_m: Some(0.003),
            ..ContactMsg::default()
        };
        // The contact first, then the pose: a tick that sees this pose sees this contact too.
        seen.lock().expect("seen").sent.push(Instant::now());
        contact_pub
            .put(serde_json::to_vec(&contact).expect("json"))
            .await
            .expect("put");
        pose_pub
            .put(serde_json::to_vec(&pose).expect("json"))
            .await
            .expect("put");
    }
    cancel.cancel();
    let _ = tokio::time::timeout(Duration::from_secs(10), pusher).await;
    drop(subs);
    let st = seen.lock().expect("seen");
    (st.lat.clone(), st.ticks)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let seconds: f64 = std::env::var("CPE_BENCH_SECONDS")
        .ok()
        .map(|v| v.parse().expect("CPE_BENCH_SECONDS: a number of seconds"))
        .unwrap_or(30.0);
    let started = Instant::now();
    let hops = (seconds * 20.0) as u64;
    let (bare_p50, bare_p99, bare_max, bare_n) =
        stats(bare_hop(hops, Duration::from_millis(50)).await);
    let (lat, ticks) = through_the_pusher(seconds).await;
    let (p50, p99, max, matched) = stats(lat);
    println!("estimate → command latency, {seconds} s of 1 kHz estimates on loopback (ms)");
    println!(
        "{:<40} {:>8} {:>8} {:>8} {:>7}",
        "path", "p50", "p99", "max", "n"
    );
    println!(
        "{:<40} {:>8.3} {:>8.3} {:>8.3} {:>7}",
        "bare zenoh hop (put → callback)", bare_p50, bare_p99, bare_max, bare_n
    );
    println!(
        "{:<40} {:>8.3} {:>8.3} {:>8.3} {:>7}",
        "estimate put → the tick's cmd arrives", p50, p99, max, matched
    );
    let met = p99 <= 20.0 && matched as u64 * 10 >= ticks * 9 && ticks > 0;
    println!(
        "ratio to the bare hop: p50 {:.2}×, p99 {:.2}×; {ticks} ticks; target p99 ≤ 20 ms: {}",
        p50 / bare_p50,
        p99 / bare_p99,
        if met { "met" } else { "MISSED" }
    );
    let json = serde_json::json!({
        "bench": "push_latency",
        "seconds": seconds,
        "bare_hop_ms": {"p50": bare_p50, "p99": bare_p99, "max": bare_max, "n": bare_n},
        "estimate_to_cmd_ms": {"p50": p50, "p99": p99, "max": max, "n": matched},
        "ratio_p50": p50 / bare_p50,
        "ratio_p99": p99 / bare_p99,
        "ticks": ticks,
        "target_p99_ms": 20.0,
        "met": met,
        "elapsed_s": started.elapsed().as_secs_f64(),
    });
    println!("{json}");
}
