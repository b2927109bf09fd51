//! Commands over a lab link that is cut, in two network namespaces (a robot and a lab joined by a
//! veth pair; root only, elsewhere it skips with a message):
//!
//! * on the robot, the simulated robot live (`cpe-bridge sim --scenario commanded --commander
//!   teleop`, the robot's router) and a watcher of its true speed on the robot's loopback
//!   (`tests/python/watch_truth.py`);
//! * in the lab, a commander (`tests/python/commander_loop.py`, stock eclipse-zenoh) that puts
//!   0.2 m/s at 20 Hz and never stops.
//!
//! The link is cut while the robot drives: it is at rest within the bridge's command timeout
//! (0.5 s) and its braking, stopped by the bridge's watchdog, while the lab still commands.
//! The link comes back: the robot moves again, on the commander's fresh commands. Then the link
//! is cut, the commander is killed while it is cut, and the link comes back: nothing commands,
//! and the robot stays at rest (no command queued before the cut drives it afterwards).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use cpe_tests::env::python_zenoh;
use cpe_tests::net::{python, workspace_root};
use cpe_tests::netns::TwoHosts;
use cpe_tests::process::{bin, Child};

const PORT: u16 = 7447;
const V_M_S: f64 = 0.2;
/// At rest: below this true speed, m/s (the firmware's speed loop undershoots by up to 6 mm/s
/// as it settles after braking).
const REST_M_S: f64 = 0.01;
/// Driven: at least this true speed, m/s (a tenth of the commanded).
const DRIVEN_M_S: f64 = 0.02;

fn in_ns(ns: &str, program: impl AsRef<std::ffi::OsStr>, args: &[&str]) -> Command {
    let mut cmd = TwoHosts::command(ns, program);
    cmd.args(args);
    cmd
}

fn script(name: &str) -> PathBuf {
    workspace_root().join("tests/python").join(name)
}

fn now_unix_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// The watcher's `(unix time, v)` lines so far.
fn speeds(stdout: &Path) -> Vec<(f64, f64)> {
    std::fs::read_to_string(stdout)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            Some((it.next()?.parse().ok()?, it.next()?.parse().ok()?))
        })
        .collect()
}

/// Wait until a speed seen after `since` (unix s) satisfies `f`; the time it was seen.
fn wait_speed(
    stdout: &Path,
    since: f64,
    timeout: Duration,
    f: impl Fn(f64) -> bool,
) -> Option<f64> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some((t, _)) = speeds(stdout)
            .into_iter()
            .find(|&(t, v)| t >= since && f(v))
        {
            return Some(t);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_cut_lab_link_stops_the_robot_and_only_fresh_commands_move_it_again() {
    let Some(hosts) = TwoHosts::create() else {
        return;
    };
    let py = python();
    if !python_zenoh(&py) {
        return;
    }
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let remote = format!("tcp/{}:{PORT}", hosts.robot_ip);
    let local = format!("tcp/127.0.0.1:{PORT}");

    let mut sim = Child::start(
        in_ns(
            &hosts.robot,
            bin("cpe-bridge"),
            &[
                "sim",
                "--robot",
                "r1",
                "--scenario",
                "commanded",
                "--commander",
                "teleop",
                "--mode",
                "router",
                "--listen",
                &remote,
                "--listen",
                &local,
            ],
        ),
        dir.join("sim.stderr"),
        None,
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    while !sim.stderr().contains("zenoh session open") {
        assert!(
            sim.is_running(),
            "the simulated robot exited: {}",
            sim.stderr()
        );
        assert!(Instant::now() < deadline, "no session: {}", sim.stderr());
        std::thread::sleep(Duration::from_millis(50));
    }
    let watch_out = dir.join("watch.stdout");
    let _watch = Child::start(
        {
            let mut c = TwoHosts::command(&hosts.robot, &py);
            c.arg(script("watch_truth.py")).args([local.as_str(), "r1"]);
            c
        },
        dir.join("watch.stderr"),
        Some(watch_out.clone()),
    );
    assert!(
        wait_speed(&watch_out, 0.0, Duration::from_secs(30), |v| v.abs()
            < REST_M_S)
        .is_some(),
        "the watcher sees the robot at rest"
    );

    let start_commander = |name: &str| {
        Child::start(
            {
                let mut c = TwoHosts::command(&hosts.lab, &py);
                c.arg(script("commander_loop.py")).args([
                    remote.as_str(),
                    "r1",
                    &V_M_S.to_string(),
                ]);
                c
            },
            dir.join(format!("{name}.stderr")),
            Some(dir.join(format!("{name}.stdout"))),
        )
    };
    let mut commander = start_commander("commander");
    let moving = wait_speed(&watch_out, 0.0, Duration::from_secs(30), |v| {
        v > 0.9 * V_M_S
    });
    assert!(
        moving.is_some(),
        "the lab's commands drive the robot: {}",
        sim.stderr()
    );

    // Cut while it drives and the lab keeps commanding.
    std::thread::sleep(Duration::from_secs(1));
    let cut_at = now_unix_s();
    hosts.cut().expect("cut");
    let rest = wait_speed(&watch_out, cut_at, Duration::from_secs(5), |v| {
        v.abs() < REST_M_S
    });
    let rest_s = rest.map(|t| t - cut_at);
    eprintln!("cut: at rest {rest_s:?} s after the cut");
    let rest_s = rest_s.expect("the robot stops while the link is cut");
    assert!(
        rest_s < 0.5 + 0.4 + 0.2,
        "at rest {rest_s:.2} s after the cut (the timeout 0.5 s, braking from 0.2 m/s at 1 m/s² \
         0.2 s, the watchdog's tick and the watcher's 10 ms)"
    );
    assert!(
        sim.stderr().contains("watchdog"),
        "the bridge's watchdog stopped it: {}",
        sim.stderr()
    );
    // Still at rest a second later, the lab still commanding into the cut.
    std::thread::sleep(Duration::from_secs(1));
    let still = speeds(&watch_out);
    let moved = still
        .iter()
        .filter(|&&(t, _)| t > cut_at + rest_s)
        .any(|&(_, v)| v.abs() >= DRIVEN_M_S);
    assert!(
        !moved,
        "the robot moved again while the link was cut: {:?}",
        still
            .iter()
            .filter(|&&(t, _)| t > cut_at - 0.2)
            .map(|&(t, v)| (((t - cut_at) * 1e3).round() / 1e3, v))
            .collect::<Vec<_>>()
    );

    // Back: the commander's fresh commands move it again.
    let back_at = now_unix_s();
    hosts.restore().expect("restore");
    let again = wait_speed(&watch_out, back_at, Duration::from_secs(30), |v| {
        v > 0.9 * V_M_S
    });
    eprintln!(
        "restored: moving again {:?} s after",
        again.map(|t| t - back_at)
    );
    assert!(
        again.is_some(),
        "the commander's fresh commands drive the robot again after the link comes back: {}",
        sim.stderr()
    );

    // Cut, kill the commander while cut, restore: nothing may drive it.
    std::thread::sleep(Duration::from_secs(1));
    let cut2_at = now_unix_s();
    hosts.cut().expect("cut");
    assert!(
        wait_speed(&watch_out, cut2_at, Duration::from_secs(5), |v| v.abs()
            < REST_M_S)
        .is_some(),
        "the robot stops at the second cut"
    );
    commander.kill();
    std::thread::sleep(Duration::from_secs(1));
    let back2_at = now_unix_s();
    hosts.restore().expect("restore");
    std::thread::sleep(Duration::from_secs(5));
    let after: Vec<(f64, f64)> = speeds(&watch_out)
        .into_iter()
        .filter(|&(t, _)| t >= back2_at)
        .collect();
    let fastest = after.iter().map(|&(_, v)| v.abs()).fold(0.0, f64::max);
    eprintln!(
        "after the commander died in the cut: {} speeds in 5 s, the fastest {fastest:.4} m/s",
        after.len()
    );
    assert!(after.len() > 100, "the watcher kept watching");
    assert!(
        fastest < REST_M_S,
        "a command from before the cut drove the robot after it: {fastest:.4} m/s"
    );
    sim.kill();
}
