//! Downlink latency: a `cmd` put → its `$CMD1` line out of the serial port, against a bare Zenoh
//! hop (put → a subscriber's callback) measured in the same run.
//!
//! `cargo bench -p cpe-tests --bench downlink_latency`. On loopback: a commander session puts a twist
//! every 20 ms (the fastest rate a commander uses, 50 Hz), `cpe-bridge serial` runs in-process
//! with a config (its gate, `[limits]` at their defaults) on one end of a pseudo-terminal pair,
//! and the bench reads the other end, timing each line from the put that caused it. The gate
//! writes a taken command's line at once; its 20 ms ticks write lines too, which the bench tells
//! apart by the wheel speeds (each command asks for new ones). `CPE_BENCH_COMMANDS=N` sets the
//! number of commands (default 1500, 30 s). Prints a table and one JSON line; target: p99 ≤ 5 ms.

use std::io::Read;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_bridge::gate::GateConfig;
use cpe_bridge::serial::SerialOptions;
use cpe_protocol::command::{wheel_speeds_rad_s, CmdMsg};
use cpe_protocol::downlink::{Command, CommandDecoder, Verdict};
use cpe_protocol::{keys, RobotId};
use cpe_tests::latency::{bare_hop, open, stats};
use serialport::SerialPort as _;
use tokio_util::sync::CancellationToken;

/// The twist of command `i`: a slow sweep, so that every command asks for other wheel speeds.
fn twist(i: u64) -> (f64, f64) {
    (0.1 + 0.00005 * (i % 4000) as f64, 0.0)
}

/// Put→line latencies through the serial bridge's downlink, ms, and the lines read.
async fn through_the_bridge(n: u64) -> (Vec<f64>, u64) {
    let robot = RobotId::new("r1").expect("id");
    let config = cpe_protocol::config::RobotConfig::reference();
    let (master, slave) = serialport::TTYPort::pair().expect("pty pair");
    let path = slave.name().expect("pty path");
    let hub = open(&["tcp/127.0.0.1:0"], &[]).await;
    let ep = cpe_runtime::presence::tcp_endpoint(&hub)
        .await
        .expect("endpoint");
    let stop = CancellationToken::new();
    let bridge = tokio::spawn(cpe_bridge::serial::run(
        open(&[], &[ep.as_str()]).await,
        SerialOptions {
            downlink: Some(GateConfig::new(&config, Vec::new())),
            ..SerialOptions::new(path, 921_600, robot.clone())
        },
        stop.clone(),
    ));
    cpe_runtime::presence::wait_until_alive(
        &hub,
        &robot,
        &["bridge"],
        Duration::from_secs(30),
        &CancellationToken::new(),
    )
    .await
    .expect("bridge up");

    // The reader: every $CMD1 line with its arrival, on a thread of its own.
    let lines: Arc<Mutex<Vec<(Instant, i32)>>> = Arc::default();
    let reading = Arc::new(std::sync::atomic::AtomicBool::new(true));
    let reader = {
        let (lines, reading) = (Arc::clone(&lines), Arc::clone(&reading));
        let mut master = master;
        let _ = master.set_timeout(Duration::from_millis(20));
        std::thread::spawn(move || {
            let mut dec = CommandDecoder::new();
            let mut buf = [0u8; 4096];
            while reading.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok(k) = master.read(&mut buf) {
                    let at = Instant::now();
                    dec.extend(&buf[..k]);
                    while let Some(v) = dec.next_verdict() {
                        if let Verdict::Command(Command::Wheels(w)) = v {
                            lines.lock().expect("lines").push((at, w.wl_mrad_s));
                        }
                    }
                }
            }
        })
    };

    // The commands: each one's target wheel speed, the first line that carries it is its own.
    // The ramp (0.5 m/s² at 20 ms steps is 0.2 rad/s a step) must not reach a command's speed
    // before the command: the sweep moves by 2 mrad/s a command, far less than a ramp step, so
    // once at speed every command's own line is the first with its value.
    let publisher = hub
        .declare_publisher(keys::cmd(&robot))
        .await
        .expect("publisher");
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    let mut sent = Vec::new();
    // Warm up: reach the sweep's speed (0.1 m/s at 0.5 m/s²: 0.2 s).
    for i in 0..(n + 50) {
        tick.tick().await;
        let (v, w) = twist(i);
        let msg = CmdMsg {
            seq: i + 1,
            v_m_s: v,
            omega_rad_s: w,
            source: Some("bench".into()),
        };
        let (wl, _) = wheel_speeds_rad_s(
            v,
            w,
            config.robot.track_width_m,
            config.robot.wheel_radius_m,
        );
        let at = Instant::now();
        publisher
            .put(serde_json::to_vec(&msg).expect("json"))
            .await
            .expect("put");
        if i >= 50 {
            sent.push((at, (wl * 1000.0).round() as i32));
        }
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    reading.store(false, std::sync::atomic::Ordering::Relaxed);
    let _ = reader.join();
    stop.cancel();
    let _ = bridge.await;
    drop(slave);

    let lines = lines.lock().expect("lines").clone();
    let mut lat = Vec::new();
    let mut j = 0;
    for (at, wl) in sent {
        while j < lines.len() && lines[j].0 < at {
            j += 1;
        }
        if let Some((got, _)) = lines[j..].iter().find(|(_, l)| *l == wl) {
            lat.push(got.duration_since(at).as_secs_f64() * 1e3);
        }
    }
    (lat, lines.len() as u64)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let n: u64 = std::env::var("CPE_BENCH_COMMANDS")
        .ok()
        .map(|v| v.parse().expect("CPE_BENCH_COMMANDS: a number of commands"))
        .unwrap_or(1500);
    let started = Instant::now();
    let (bare_p50, bare_p99, bare_max, bare_n) =
        stats(bare_hop(n, Duration::from_millis(20)).await);
    let (lat, lines) = through_the_bridge(n).await;
    let (p50, p99, max, matched) = stats(lat);
    println!("downlink latency, {n} commands at 50 Hz on loopback (ms)");
    println!(
        "{:<34} {:>8} {:>8} {:>8} {:>7}",
        "path", "p50", "p99", "max", "n"
    );
    println!(
        "{:<34} {:>8.3} {:>8.3} {:>8.3} {:>7}",
        "bare zenoh hop (put → callback)", bare_p50, bare_p99, bare_max, bare_n
    );
    println!(
        "{:<34} {:>8.3} {:>8.3} {:>8.3} {:>7}",
        "cmd put → $CMD1 out of the pty", p50, p99, max, matched
    );
    println!(
        "ratio to the bare hop: p50 {:.2}×, p99 {:.2}×; {lines} $CMD1 lines read; target p99 ≤ 5 ms: {}",
        p50 / bare_p50,
        p99 / bare_p99,
        if p99 <= 5.0 { "met" } else { "MISSED" }
    );
    let json = serde_json::json!({
        "bench": "downlink_latency",
        "commands": n,
        "bare_hop_ms": {"p50": bare_p50, "p99": bare_p99, "max": bare_max, "n": bare_n},
        "cmd_to_line_ms": {"p50": p50, "p99": p99, "max": max, "n": matched},
        "ratio_p50": p50 / bare_p50,
        "ratio_p99": p99 / bare_p99,
        "lines_read": lines,
        "target_p99_ms": 5.0,
        "met": p99 <= 5.0 && matched as u64 * 10 >= n * 9,
        "elapsed_s": started.elapsed().as_secs_f64(),
    });
    println!("{json}");
}
