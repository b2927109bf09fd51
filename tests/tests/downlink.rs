//! Commands down to the wheels, end to end, against the simulated robot's true motion:
//!
//! * a commanded twist is reached within 5 % in steady state, through the serial line
//!   (Zenoh → `cpe-bridge serial` with a config → pty → the simulated firmware's speed loop);
//! * each watchdog fires on its own: a commander that hangs → the bridge's watchdog stops the
//!   robot within the timeout + 100 ms; one SIGKILLed → its liveliness token goes and the
//!   dead-man switch stops it (sooner) and latches the e-stop; the bridge SIGKILLed → the
//!   firmware model stops it within its own timeout;
//! * the e-stop holds while commands keep coming, and only an explicit put releases it;
//! * 100 000 garbage, out-of-range and NaN commands in 10 s move nothing, and each is counted;
//! * the README's Python teleop example (`tests/python/teleop.py`, stock eclipse-zenoh) drives
//!   the robot forward, turns it and stops it.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_bridge::gate::GateConfig;
use cpe_bridge::live::LiveSimOptions;
use cpe_bridge::serial::SerialOptions;
use cpe_protocol::command::{CmdMsg, EstopMsg};
use cpe_protocol::msg::TruthMsg;
use cpe_protocol::status::{CommandStats, StatusMsg};
use cpe_protocol::{keys, RobotId};
use cpe_sim::Simulator;
use cpe_tests::env::python_zenoh;
use cpe_tests::net::{client_of as peer, hub};
use cpe_tests::process::{bin, Child};
use tokio_util::sync::CancellationToken;

const BAUD: u32 = 921_600;

fn robot() -> RobotId {
    RobotId::new("r1").expect("id")
}

/// The commanded scenario's nominal config, for robot r1.
fn config() -> cpe_protocol::config::RobotConfig {
    Simulator::new("commanded", 1)
        .expect("scenario")
        .nominal_config(robot())
}

/// Truth and the bridge's command counters, as they arrive (with the host time of arrival).
#[derive(Default)]
struct Seen {
    truth: Vec<(Instant, TruthMsg)>,
    commands: Option<CommandStats>,
    cmd_at: Vec<Instant>,
    log: Vec<String>,
}

async fn observe(
    session: &zenoh::Session,
) -> (Arc<Mutex<Seen>>, Vec<zenoh::pubsub::Subscriber<()>>) {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let mut subs = Vec::new();
    let r = robot();
    for (key, kind) in [
        (keys::truth(&r), 0),
        (keys::status(&r), 1),
        (keys::cmd(&r), 2),
        (keys::log(&r), 3),
    ] {
        let seen = Arc::clone(&seen);
        subs.push(
            session
                .declare_subscriber(key)
                .callback(move |s| {
                    let bytes = s.payload().to_bytes();
                    let Ok(mut st) = seen.lock() else { return };
                    match kind {
                        0 => {
                            if let Ok(t) = serde_json::from_slice::<TruthMsg>(&bytes) {
                                st.truth.push((Instant::now(), t));
                            }
                        }
                        1 => {
                            if let Ok(StatusMsg::Bridge(b) | StatusMsg::Sim(b)) =
                                serde_json::from_slice(&bytes)
                            {
                                if b.commands.is_some() {
                                    st.commands = b.commands;
                                }
                            }
                        }
                        2 => st.cmd_at.push(Instant::now()),
                        _ => {
                            if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes) {
                                st.log.push(v["text"].as_str().unwrap_or("").to_owned());
                            }
                        }
                    }
                })
                .await
                .expect("subscribe"),
        );
    }
    (seen, subs)
}

/// A commander in this process: puts `(v, ω)` at 20 Hz from `source`, holding its token.
struct Commander {
    stop: CancellationToken,
    task: Option<tokio::task::JoinHandle<()>>,
    twist: Arc<Mutex<(f64, f64)>>,
    token: zenoh::liveliness::LivelinessToken,
}

impl Commander {
    async fn start(session: &zenoh::Session, source: &str) -> Self {
        let token = session
            .liveliness()
            .declare_token(keys::alive(&robot(), source))
            .await
            .expect("token");
        let publisher = session
            .declare_publisher(keys::cmd(&robot()))
            .await
            .expect("publisher");
        let stop = CancellationToken::new();
        let twist = Arc::new(Mutex::new((0.0, 0.0)));
        let task = {
            let (stop, twist, source) = (stop.clone(), Arc::clone(&twist), source.to_owned());
            tokio::spawn(async move {
                let mut seq = 0;
                let mut tick = tokio::time::interval(Duration::from_millis(50));
                while !stop.is_cancelled() {
                    tick.tick().await;
                    seq += 1;
                    let (v, w) = *twist.lock().expect("twist");
                    let msg = CmdMsg {
                        seq,
                        v_m_s: v,
                        omega_rad_s: w,
                        source: Some(source.clone()),
                    };
                    let _ = publisher.put(serde_json::to_vec(&msg).expect("json")).await;
                }
            })
        };
        Self {
            stop,
            task: Some(task),
            twist,
            token,
        }
    }

    /// Send nothing more, but keep the token: a commander that hangs.
    async fn hang(&mut self) {
        self.stop.cancel();
        if let Some(task) = self.task.take() {
            let _ = task.await;
        }
    }

    fn set(&self, v: f64, w: f64) {
        *self.twist.lock().expect("twist") = (v, w);
    }

    async fn stop(mut self) {
        self.hang().await;
        let _ = self.token.undeclare().await;
    }
}

/// The mean true (v, ω) over the truth that arrived in `[from, to)` after `t0`.
fn mean_twist(seen: &Seen, t0: Instant, from_s: f64, to_s: f64) -> (f64, f64) {
    let xs: Vec<(f64, f64)> = seen
        .truth
        .iter()
        .filter(|(at, _)| {
            let t = at.duration_since(t0).as_secs_f64();
            (from_s..to_s).contains(&t)
        })
        .map(|(_, t)| (t.v_m_s, t.omega_rad_s))
        .collect();
    assert!(
        xs.len() > 100,
        "truth arrived in [{from_s}, {to_s}) s: {}",
        xs.len()
    );
    let n = xs.len() as f64;
    (
        xs.iter().map(|x| x.0).sum::<f64>() / n,
        xs.iter().map(|x| x.1).sum::<f64>() / n,
    )
}

/// The first truth after `after` whose speed is below `v`; its arrival.
fn slowed_below(seen: &Seen, after: Instant, v: f64) -> Option<Instant> {
    seen.truth
        .iter()
        .find(|(at, t)| *at >= after && t.v_m_s.abs() < v)
        .map(|(at, _)| *at)
}

async fn wait_for(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    f()
}

/// The simulated robot at one end of a pseudo-terminal cable, the bridge to be started at the
/// other end.
struct SerialRig {
    hub: zenoh::Session,
    endpoint: String,
    link: Option<cpe_demo::pty::Link>,
    sim_stop: CancellationToken,
    sim: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl SerialRig {
    async fn start(scenario: &str) -> Self {
        let (hub, endpoint) = hub().await;
        let link = cpe_demo::pty::Link::open().expect("pty cable");
        let sim_stop = CancellationToken::new();
        let sim = tokio::spawn(cpe_bridge::live::run(
            peer(&endpoint).await,
            LiveSimOptions {
                serial_out: Some(link.sim_path.clone()),
                baud: BAUD,
                ..LiveSimOptions::new(scenario, 1, robot())
            },
            sim_stop.clone(),
        ));
        Self {
            hub,
            endpoint,
            link: Some(link),
            sim_stop,
            sim,
        }
    }

    fn bridge_path(&self) -> PathBuf {
        self.link.as_ref().expect("link").bridge_path.clone()
    }

    async fn stop(mut self) {
        self.sim_stop.cancel();
        let _ = tokio::time::timeout(Duration::from_secs(10), self.sim).await;
        if let Some(link) = self.link.take() {
            link.close();
        }
        let _ = self.hub.close().await;
    }
}

/// `cpe-bridge serial` in this process, with the commanded scenario's config.
fn serial_bridge(
    session: zenoh::Session,
    port: PathBuf,
    cancel: CancellationToken,
) -> tokio::task::JoinHandle<anyhow::Result<cpe_bridge::serial::SerialStats>> {
    tokio::spawn(cpe_bridge::serial::run(
        session,
        SerialOptions {
            downlink: Some(GateConfig::new(&config(), Vec::new())),
            ..SerialOptions::new(port, BAUD, robot())
        },
        cancel,
    ))
}

async fn wait_alive(session: &zenoh::Session, services: &[&str]) {
    cpe_runtime::presence::wait_until_alive(
        session,
        &robot(),
        services,
        Duration::from_secs(30),
        &CancellationToken::new(),
    )
    .await
    .expect("services up");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_commanded_twist_is_reached_within_5_percent_through_the_serial_line() {
    let rig = SerialRig::start("commanded").await;
    let (seen, _subs) = observe(&rig.hub).await;
    let stop = CancellationToken::new();
    let bridge = serial_bridge(peer(&rig.endpoint).await, rig.bridge_path(), stop.clone());
    wait_alive(&rig.hub, &["bridge", "sim"]).await;
    let commander_session = peer(&rig.endpoint).await;
    let commander = Commander::start(&commander_session, "test").await;
    let t0 = Instant::now();
    commander.set(0.3, 0.0);
    tokio::time::sleep(Duration::from_secs(4)).await;
    commander.set(0.2, 0.8);
    tokio::time::sleep(Duration::from_secs(4)).await;
    commander.set(0.0, 0.0);
    tokio::time::sleep(Duration::from_secs(1)).await;
    commander.stop().await;

    {
        let st = seen.lock().expect("seen");
        for ((v, w), from_s) in [((0.3, 0.0), 2.5), ((0.2, 0.8), 6.5)] {
            let (v_ss, w_ss) = mean_twist(&st, t0, from_s, from_s + 1.4);
            assert!(
                (v_ss - v).abs() <= 0.05 * v,
                "v: commanded {v} m/s, the true robot {v_ss:.4}"
            );
            assert!(
                (w_ss - w).abs() <= 0.05 * f64::max(w, 0.3),
                "ω: commanded {w} rad/s, the true robot {w_ss:.4}"
            );
        }
        let (v_end, _) = mean_twist(&st, t0, 8.7, 9.0);
        assert!(v_end.abs() < 0.01, "stopped on a zero twist: {v_end}");
        let c = st.commands.clone().expect("the bridge's command counters");
        assert!(c.forwarded > 150, "{c:?}");
        assert_eq!(c.received, c.forwarded + c.preempted + c.refused.total());
    }
    stop.cancel();
    bridge.await.expect("join").expect("bridge");
    rig.stop().await;
}

/// Braking (below 90 % of `v_cruise`) within the timeout + 100 ms of `last_cmd`, and at rest
/// later (braking from v at the firmware's 2 m/s² takes v/2 s more); the two delays, s.
fn assert_stopped_in_time(seen: &Seen, last_cmd: Instant, v_cruise: f64, what: &str) -> (f64, f64) {
    let timeout = config().limits.command_timeout_s;
    let braking = slowed_below(seen, last_cmd, 0.9 * v_cruise).expect("the robot slowed");
    let braking_s = braking.duration_since(last_cmd).as_secs_f64();
    assert!(
        braking_s <= timeout + 0.1,
        "{what}: braking {braking_s:.3} s after the last command (timeout {timeout} s + 100 ms)"
    );
    let rest = slowed_below(seen, last_cmd, 0.005).expect("the robot stopped");
    (braking_s, rest.duration_since(last_cmd).as_secs_f64())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_bridge_stops_the_robot_when_its_commander_hangs_or_is_killed() {
    let py = cpe_tests::net::python();
    if !python_zenoh(&py) {
        return;
    }
    let rig = SerialRig::start("commanded").await;
    let (seen, _subs) = observe(&rig.hub).await;
    let stop = CancellationToken::new();
    let bridge = serial_bridge(peer(&rig.endpoint).await, rig.bridge_path(), stop.clone());
    wait_alive(&rig.hub, &["bridge", "sim"]).await;
    let driving = |v: f64| {
        let seen = Arc::clone(&seen);
        move || {
            let st = seen.lock().expect("seen");
            st.truth.last().is_some_and(|(_, t)| t.v_m_s > v)
        }
    };

    // A commander that hangs: it holds its token and sends nothing more. The watchdog.
    let session = peer(&rig.endpoint).await;
    let mut hung = Commander::start(&session, "test").await;
    hung.set(0.3, 0.0);
    assert!(
        wait_for(Duration::from_secs(20), driving(0.29)).await,
        "driving"
    );
    hung.hang().await;
    let silent = Instant::now();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    {
        let st = seen.lock().expect("seen");
        let last_cmd = *st
            .cmd_at
            .iter()
            .rev()
            .find(|at| **at <= silent)
            .expect("commands");
        let (braking_s, rest_s) = assert_stopped_in_time(&st, last_cmd, 0.3, "a hung commander");
        let c = st.commands.clone().expect("counters");
        assert_eq!(
            (c.watchdog_stops, c.deadman_stops),
            (1, 0),
            "stopped by the bridge's watchdog: {c:?}"
        );
        eprintln!("a hung commander: braking {braking_s:.3} s, at rest {rest_s:.3} s after its last command");
    }
    // Its token goes now, after the stop: the dead-man latches (it last asked for motion);
    // release it for the next commander.
    hung.stop().await;
    let status = |f: fn(&CommandStats) -> bool| {
        let seen = Arc::clone(&seen);
        move || {
            let st = seen.lock().expect("seen");
            st.commands.as_ref().is_some_and(f)
        }
    };
    assert!(
        wait_for(
            Duration::from_secs(10),
            status(|c| c.deadman_stops == 1 && c.estop_engaged)
        )
        .await,
        "the hung commander's token went while it last asked for motion: e-stop latched"
    );
    let releaser = peer(&rig.endpoint).await;
    releaser
        .put(
            keys::estop(&robot()),
            serde_json::to_vec(&EstopMsg {
                engage: false,
                reason: None,
            })
            .expect("json"),
        )
        .await
        .expect("release");
    assert!(
        wait_for(Duration::from_secs(10), status(|c| !c.estop_engaged)).await,
        "released"
    );

    // The README's teleop program, SIGKILLed 0.7 s into its forward leg: its token goes at
    // once, and the dead-man switch stops the robot before the watchdog would.
    let dir = tempfile::tempdir().expect("dir");
    let mut teleop = Child::spawn(
        std::path::Path::new(&py),
        &[
            teleop_script().to_str().expect("utf-8"),
            "r1",
            &rig.endpoint,
        ],
        dir.path().join("teleop.err"),
    );
    assert!(
        wait_for(Duration::from_secs(20), driving(0.19)).await,
        "the teleop program drives: {}",
        teleop.stderr()
    );
    tokio::time::sleep(Duration::from_millis(700)).await;
    teleop.kill();
    let killed = Instant::now();
    tokio::time::sleep(Duration::from_secs(2)).await;

    {
        let st = seen.lock().expect("seen");
        let last_cmd = *st
            .cmd_at
            .iter()
            .rev()
            .find(|at| **at <= killed + Duration::from_millis(100))
            .expect("commands");
        let (braking_s, rest_s) = assert_stopped_in_time(&st, last_cmd, 0.2, "a killed commander");
        let c = st.commands.clone().expect("counters");
        assert!(
            c.estop_engaged
                && c.deadman_stops == 2
                && c.watchdog_stops == 1
                && c.estop_messages == 1,
            "the dead-man switch stopped it and latched the e-stop: {c:?}"
        );
        assert!(
            !st.log.iter().any(|l| l.contains("cpe-fw: watchdog")),
            "the bridge stopped it, never the firmware's own watchdog: {:?}",
            st.log
        );
        eprintln!("a killed commander: braking {braking_s:.3} s, at rest {rest_s:.3} s after its last command");
    }
    stop.cancel();
    bridge.await.expect("join").expect("bridge");
    rig.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_firmware_stops_the_robot_when_the_bridge_is_killed() {
    let rig = SerialRig::start("commanded").await;
    let (seen, _subs) = observe(&rig.hub).await;
    let dir = tempfile::tempdir().expect("dir");
    let cfg_path = dir.path().join("r1.toml");
    std::fs::write(&cfg_path, config().to_toml_string().expect("toml")).expect("write config");
    let port = rig.bridge_path();
    let mut bridge = Child::spawn(
        &bin("cpe-bridge"),
        &[
            "serial",
            "--port",
            port.to_str().expect("utf-8"),
            "--robot",
            "r1",
            "--config",
            cfg_path.to_str().expect("utf-8"),
            "--connect",
            &rig.endpoint,
        ],
        dir.path().join("bridge.err"),
    );
    wait_alive(&rig.hub, &["bridge", "sim"]).await;
    let commander_session = peer(&rig.endpoint).await;
    let commander = Commander::start(&commander_session, "test").await;
    commander.set(0.3, 0.0);
    assert!(
        wait_for(Duration::from_secs(20), || {
            let st = seen.lock().expect("seen");
            st.truth.last().is_some_and(|(_, t)| t.v_m_s > 0.29)
        })
        .await,
        "driving: {}",
        bridge.stderr()
    );
    bridge.kill();
    let killed = Instant::now();
    tokio::time::sleep(Duration::from_secs(2)).await;
    commander.stop().await;

    {
        let st = seen.lock().expect("seen");
        // The firmware took its last command before the kill; its own 0.5 s timeout stops it.
        let fw_timeout_s = cpe_sim::speed_loop::SpeedLoopParams::default().timeout_us as f64 * 1e-6;
        let half = slowed_below(&st, killed, 0.15).expect("the robot slowed");
        let stop_s = half.duration_since(killed).as_secs_f64();
        assert!(
            stop_s <= fw_timeout_s + 0.1,
            "half speed {stop_s:.3} s after the bridge died (firmware timeout {fw_timeout_s} s)"
        );
        let moving_after = st
            .truth
            .iter()
            .filter(|(at, _)| at.duration_since(killed).as_secs_f64() > fw_timeout_s + 0.3)
            .map(|(_, t)| t.v_m_s.abs())
            .fold(0.0, f64::max);
        assert!(
            moving_after < 0.005,
            "at rest after the firmware's stop: {moving_after}"
        );
    }
    rig.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn estop_holds_while_commands_keep_coming_until_an_explicit_release() {
    let (hub, endpoint) = hub().await;
    let (seen, _subs) = observe(&hub).await;
    let sim_stop = CancellationToken::new();
    let sim = tokio::spawn(cpe_bridge::live::run(
        peer(&endpoint).await,
        LiveSimOptions::new("commanded", 2, robot()),
        sim_stop.clone(),
    ));
    wait_alive(&hub, &["bridge"]).await;
    let session = peer(&endpoint).await;
    let commander = Commander::start(&session, "test").await;
    commander.set(0.3, 0.0);
    assert!(
        wait_for(Duration::from_secs(20), || seen
            .lock()
            .expect("seen")
            .truth
            .last()
            .is_some_and(|(_, t)| t.v_m_s > 0.29))
        .await
    );
    let estop = |engage: bool| EstopMsg {
        engage,
        reason: Some("test".into()),
    };
    session
        .put(
            keys::estop(&robot()),
            serde_json::to_vec(&estop(true)).expect("json"),
        )
        .await
        .expect("put");
    let engaged = Instant::now();
    // Commands keep coming at 20 Hz for 3 s.
    tokio::time::sleep(Duration::from_secs(3)).await;
    {
        let st = seen.lock().expect("seen");
        let after: Vec<&TruthMsg> = st
            .truth
            .iter()
            .filter(|(at, _)| at.duration_since(engaged).as_secs_f64() > 0.5)
            .map(|(_, t)| t)
            .collect();
        assert!(after.len() > 2000);
        let vmax = after.iter().map(|t| t.v_m_s.abs()).fold(0.0, f64::max);
        let (first, last) = (after[0], after[after.len() - 1]);
        let moved = (last.x_m - first.x_m).hypot(last.y_m - first.y_m);
        assert!(
            vmax < 0.005 && moved < 0.002,
            "held still: v ≤ {vmax}, moved {moved} m"
        );
        let c = st.commands.clone().expect("counters");
        assert!(
            c.estop_engaged && c.refused.estop > 40,
            "refused while engaged: {c:?}"
        );
    }
    session
        .put(
            keys::estop(&robot()),
            serde_json::to_vec(&estop(false)).expect("json"),
        )
        .await
        .expect("put");
    let released = Instant::now();
    tokio::time::sleep(Duration::from_secs(2)).await;
    commander.stop().await;
    {
        let st = seen.lock().expect("seen");
        assert!(
            st.truth
                .iter()
                .any(|(at, t)| *at > released && t.v_m_s > 0.25),
            "moves again on fresh commands after the release"
        );
    }
    sim_stop.cancel();
    sim.await.expect("join").expect("sim");
    hub.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_hundred_thousand_bad_commands_in_10_s_move_nothing_and_each_is_counted() {
    let (hub, endpoint) = hub().await;
    let (seen, _subs) = observe(&hub).await;
    let sim_stop = CancellationToken::new();
    let sim = tokio::spawn(cpe_bridge::live::run(
        peer(&endpoint).await,
        LiveSimOptions::new("commanded", 3, robot()),
        sim_stop.clone(),
    ));
    wait_alive(&hub, &["bridge"]).await;
    let session = peer(&endpoint).await;
    let publisher = session
        .declare_publisher(keys::cmd(&robot()))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await
        .expect("publisher");
    let bad: Vec<Vec<u8>> = vec![
        b"\x00\xff garbage".to_vec(),
        b"{\"seq\": 1, \"v_m_s\": NaN, \"omega_rad_s\": 0}".to_vec(),
        b"{\"seq\": 2, \"v_m_s\": 0.1, \"omega_rad_s\": Infinity}".to_vec(),
        b"{\"seq\": 3, \"v_m_s\": 1e999, \"omega_rad_s\": 0}".to_vec(),
        br#"{"seq": 4, "v_m_s": 5.0, "omega_rad_s": 0}"#.to_vec(),
        br#"{"seq": 5, "v_m_s": 0.1, "omega_rad_s": -40}"#.to_vec(),
        br#"{"seq": 6, "v_m_s": "fast"}"#.to_vec(),
        br#"[1, 2, 3]"#.to_vec(),
    ];
    const N: usize = 100_000;
    let started = Instant::now();
    for i in 0..N {
        publisher
            .put(bad[i % bad.len()].clone())
            .await
            .expect("put");
        // 100 000 in 10 s: 10 per ms.
        if i % 10 == 9 {
            let due = started + Duration::from_micros(100 * (i as u64 + 1));
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                tokio::time::sleep(wait).await;
            }
        }
    }
    let sent_s = started.elapsed().as_secs_f64();
    assert!(
        wait_for(Duration::from_secs(10), || seen
            .lock()
            .expect("seen")
            .commands
            .as_ref()
            .is_some_and(|c| c.received >= N as u64))
        .await,
        "every command reached the gate: {:?}",
        seen.lock().expect("seen").commands
    );
    {
        let st = seen.lock().expect("seen");
        let c = st.commands.clone().expect("counters");
        assert_eq!(c.received, N as u64, "{c:?}");
        assert_eq!(
            c.refused.total(),
            N as u64,
            "every one refused and counted: {c:?}"
        );
        assert_eq!(c.forwarded, 0);
        assert!(c.refused.malformed > 0 && c.refused.over_limit > 0, "{c:?}");
        let vmax = st
            .truth
            .iter()
            .map(|(_, t)| t.v_m_s.abs())
            .fold(0.0, f64::max);
        let wmax = st
            .truth
            .iter()
            .map(|(_, t)| t.omega_rad_s.abs())
            .fold(0.0, f64::max);
        assert!(
            vmax < 1e-4 && wmax < 1e-3,
            "nothing moved: v ≤ {vmax}, ω ≤ {wmax}"
        );
        eprintln!("{N} bad commands in {sent_s:.1} s: {:?}", c.refused);
    }
    sim_stop.cancel();
    sim.await.expect("join").expect("sim");
    hub.close().await.expect("close");
}

fn teleop_script() -> PathBuf {
    cpe_tests::net::workspace_root().join("tests/python/teleop.py")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_readme_python_teleop_drives_forward_turns_and_stops() {
    let py = cpe_tests::net::python();
    if !python_zenoh(&py) {
        return;
    }
    let script = std::fs::read_to_string(teleop_script()).expect("teleop.py");
    let readme = std::fs::read_to_string(cpe_tests::net::workspace_root().join("README.md"))
        .expect("README");
    assert!(
        readme.contains(script.trim()),
        "the README shows tests/python/teleop.py verbatim"
    );
    let (hub, endpoint) = hub().await;
    let (seen, _subs) = observe(&hub).await;
    let sim_stop = CancellationToken::new();
    let sim = tokio::spawn(cpe_bridge::live::run(
        peer(&endpoint).await,
        LiveSimOptions::new("commanded", 4, robot()),
        sim_stop.clone(),
    ));
    wait_alive(&hub, &["bridge"]).await;
    let out = tokio::task::spawn_blocking({
        let (py, endpoint) = (py.clone(), endpoint.clone());
        move || {
            std::process::Command::new(py)
                .arg(teleop_script())
                .args(["r1", &endpoint])
                .output()
                .expect("run teleop.py")
        }
    })
    .await
    .expect("join");
    assert!(
        out.status.success(),
        "teleop.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    tokio::time::sleep(Duration::from_millis(300)).await;
    {
        let st = seen.lock().expect("seen");
        let last = st.truth.last().expect("truth").1;
        // 3 s at 0.2 m/s (a 0.4 s ramp at 0.5 m/s² costs 4 cm), then 2 s at 1 rad/s in place.
        assert!(
            (0.5..0.62).contains(&last.x_m),
            "forward about 0.56 m: x = {:.3} m",
            last.x_m
        );
        assert!(
            last.y_m.abs() < 0.03,
            "straight, then turned in place: y = {:.3}",
            last.y_m
        );
        assert!(
            (1.7..2.05).contains(&last.heading_rad),
            "turned left about 1.9 rad: {:.3}",
            last.heading_rad
        );
        assert!(
            last.v_m_s.abs() < 0.005 && last.omega_rad_s.abs() < 0.01,
            "stopped"
        );
        let c = st.commands.clone().expect("counters");
        assert!(
            !c.estop_engaged,
            "a commander that stops before it leaves latches no e-stop: {c:?}"
        );
    }
    sim_stop.cancel();
    sim.await.expect("join").expect("sim");
    hub.close().await.expect("close");
}
