//! Bytes on the robot → lab link, per key and in all, for each wire setting (issue 32).
//!
//! `cargo bench -p cpe-tests --bench wire` (as root: it makes two network namespaces, a robot
//! and a lab joined by a veth pair; it skips otherwise). The robot: `cpe-bridge replay` of the
//! `demo` scenario's capture (33 s at 1 kHz: S-turns, two pushes, a spin; raw, firmware text and
//! status, as `cpe-bridge serial` publishes them; no truth) as the Zenoh router, listening on
//! loopback and on its veth address, and `cpe-estimator run` as its client on loopback. The
//! lab: a stock Python client (`tests/python/wire_sub.py`: eclipse-zenoh and cbor2) subscribed
//! to one key at a time, then the real lab logger (`cpe-viewer log --save`, which subscribes to
//! everything of the robot, with zenoh-ext's advanced subscribers on contact, pose and torque).
//!
//! For each phase the bench counts the bytes the robot's veth end transmitted
//! (`/sys/class/net/<if>/statistics/tx_bytes`: Zenoh's framing, TCP/IP and Ethernet headers
//! included) over a window while the subscriber runs, and what the subscriber decoded (every
//! sample must decode). The `idle` phase (nothing subscribed in the lab) is the link's floor:
//! Zenoh's keep-alives. The `heartbeats` phase subscribes to zenoh-ext's `…/@adv/**` keys.
//!
//! Settings (the estimator's `--encoding`, Zenoh's transport compression on the router and the
//! lab, and what the logger subscribes to) are compared in one run: each one restarts the robot.
//! `CPE_BENCH_WIRE_SETTINGS=json,cbor` picks some; `CPE_BENCH_WIRE_WINDOW_S` sets the window
//! (default 2 s). Prints a table and one JSON line (`{"bench":"wire",…}`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use cpe_tests::netns::TwoHosts;
use cpe_tests::process::{bin, rss_kb, Child};

/// The router's port, on both of the robot's addresses.
const PORT: u16 = 7447;
const SCENARIO: &str = "demo";
const SEED: u64 = 1;

/// One wire setting.
struct Setting {
    name: &'static str,
    /// Extra flags of `cpe-estimator run`.
    estimator: &'static [&'static str],
    /// Extra flags of the robot's router (`cpe-bridge replay`) and of every lab client.
    zenoh: &'static [&'static str],
    /// Extra flags of `cpe-viewer log`.
    logger: &'static [&'static str],
}

const SETTINGS: &[Setting] = &[
    Setting {
        name: "json",
        estimator: &[],
        zenoh: &[],
        logger: &[],
    },
    Setting {
        name: "json+lz4",
        estimator: &[],
        zenoh: &["--compress"],
        logger: &[],
    },
    Setting {
        name: "cbor",
        estimator: &["--encoding", "cbor"],
        zenoh: &[],
        logger: &[],
    },
    Setting {
        name: "cbor+lz4",
        estimator: &["--encoding", "cbor"],
        zenoh: &["--compress"],
        logger: &[],
    },
    Setting {
        name: "lean",
        estimator: &["--cache-samples", "1000"],
        zenoh: &[],
        logger: &["--lean"],
    },
    Setting {
        name: "lean+lz4",
        estimator: &["--cache-samples", "1000"],
        zenoh: &["--compress"],
        logger: &["--lean"],
    },
    Setting {
        name: "lean-batchcache",
        estimator: &["--cache-samples", "0"],
        zenoh: &[],
        logger: &["--lean"],
    },
    Setting {
        name: "lean-nocache",
        estimator: &["--cache-samples", "0", "--batch-cache-samples", "0"],
        zenoh: &[],
        logger: &["--lean"],
    },
    Setting {
        name: "json-batch",
        estimator: &["--cache-samples", "1000", "--batch-encoding", "json"],
        zenoh: &[],
        logger: &["--lean"],
    },
];

/// The keys subscribed one at a time, and what each phase is called.
const PHASES: &[(&str, &str)] = &[
    ("raw", "cpe/r1/raw"),
    ("torque", "cpe/r1/torque"),
    ("pose", "cpe/r1/pose"),
    ("contact", "cpe/r1/contact"),
    ("status", "cpe/r1/status"),
    ("log", "cpe/r1/log"),
    ("b/torque", "cpe/r1/batch/torque"),
    ("b/pose", "cpe/r1/batch/pose"),
    ("b/contact", "cpe/r1/batch/contact"),
    ("heartbeats", "cpe/r1/*/@adv/**"),
];

/// What one phase measured.
#[derive(Debug, serde::Serialize)]
struct Phase {
    phase: String,
    bytes_per_s: f64,
    /// Samples the lab subscriber received per second (`None` for idle and the logger).
    samples_per_s: Option<f64>,
    /// Payload bytes per second as the subscriber saw them.
    payload_bytes_per_s: Option<f64>,
    undecodable: u64,
}

/// The robot of one setting: the replaying router and the estimator.
struct Robot {
    _replay: Child,
    estimator: Child,
    /// The estimator's resident memory once it runs, kB.
    rss_start_kb: u64,
    started: Instant,
}

fn start_robot(hosts: &TwoHosts, dir: &Path, capture: &Path, cfg: &Path, s: &Setting) -> Robot {
    let local = format!("tcp/127.0.0.1:{PORT}");
    let remote = format!("tcp/{}:{PORT}", hosts.robot_ip);
    let capture = capture.display().to_string();
    let mut args = vec![
        "replay", "--input", &capture, "--robot", "r1", "--mode", "router", "--listen", &local,
        "--listen", &remote,
    ];
    args.extend_from_slice(s.zenoh);
    let replay = Child::start(
        TwoHosts::command_with(&hosts.robot, bin("cpe-bridge"), &args),
        dir.join(format!("{}-replay.stderr", s.name)),
        None,
    );
    let cfg = cfg.display().to_string();
    let mut args = vec![
        "run",
        "--config",
        &cfg,
        "--mode",
        "client",
        "--connect",
        &local,
    ];
    args.extend_from_slice(s.estimator);
    let mut estimator = Child::start(
        TwoHosts::command_with(&hosts.robot, bin("cpe-estimator"), &args),
        dir.join(format!("{}-estimator.stderr", s.name)),
        None,
    );
    estimator.wait_stderr(
        "estimator service running",
        Duration::from_secs(30),
        "the estimator",
    );
    // `ip netns exec` execs the program: the child's pid is the estimator's.
    let rss_start_kb = rss_kb(estimator.id()).unwrap_or(0);
    Robot {
        _replay: replay,
        estimator,
        rss_start_kb,
        started: Instant::now(),
    }
}

/// Bytes per second the robot's veth end sent over `window`.
fn rate(hosts: &TwoHosts, window: Duration) -> f64 {
    let t0 = Instant::now();
    let b0 = hosts.robot_tx_bytes().expect("tx bytes");
    std::thread::sleep(window);
    let b1 = hosts.robot_tx_bytes().expect("tx bytes");
    (b1 - b0) as f64 / t0.elapsed().as_secs_f64()
}

fn python_phase(hosts: &TwoHosts, s: &Setting, name: &str, key: &str, window: Duration) -> Phase {
    let remote = format!("tcp/{}:{PORT}", hosts.robot_ip);
    let script = cpe_tests::net::workspace_root().join("tests/python/wire_sub.py");
    let lead = Duration::from_millis(700);
    let duration = lead + window + Duration::from_millis(300);
    let mut cmd = TwoHosts::command(&hosts.lab, cpe_tests::net::python());
    cmd.arg(&script)
        .args(["--connect", &remote, "--key", key])
        .args(["--duration-s", &duration.as_secs_f64().to_string()]);
    if s.zenoh.contains(&"--compress") {
        cmd.arg("--compress");
    }
    let child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run tests/python/wire_sub.py");
    std::thread::sleep(lead);
    let bytes_per_s = rate(hosts, window);
    let out = child.wait_with_output().expect("wire_sub.py");
    assert!(
        out.status.success(),
        "wire_sub.py on {key} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "wire_sub.py printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    let secs = duration.as_secs_f64();
    let undecodable = v["undecodable"].as_u64().unwrap_or(u64::MAX);
    assert_eq!(
        undecodable, 0,
        "{}: {name}: undecodable samples: {v}",
        s.name
    );
    Phase {
        phase: name.to_owned(),
        bytes_per_s,
        samples_per_s: v["samples"].as_f64().map(|n| n / secs),
        payload_bytes_per_s: v["payload_bytes"].as_f64().map(|n| n / secs),
        undecodable,
    }
}

fn logger_phase(hosts: &TwoHosts, dir: &Path, s: &Setting, window: Duration) -> Phase {
    let remote = format!("tcp/{}:{PORT}", hosts.robot_ip);
    let rrd = dir.join(format!("{}.rrd", s.name));
    let rrd = rrd.display().to_string();
    let mut args = vec![
        "log",
        "--robot",
        "r1",
        "--save",
        &rrd,
        "--mode",
        "client",
        "--connect",
        &remote,
    ];
    args.extend_from_slice(s.zenoh);
    args.extend_from_slice(s.logger);
    let mut logger = Child::start(
        TwoHosts::command_with(&hosts.lab, bin("cpe-viewer"), &args),
        dir.join(format!("{}-logger.stderr", s.name)),
        None,
    );
    logger.wait_stderr(
        "logging to rerun",
        Duration::from_secs(30),
        "the lab logger",
    );
    std::thread::sleep(Duration::from_millis(700));
    let bytes_per_s = rate(hosts, window);
    logger.interrupt(Duration::from_secs(10));
    let err = logger.stderr();
    let decode_errors = err
        .lines()
        .rev()
        .find(|l| l.contains("decode_errors="))
        .and_then(|l| {
            let at = l.find("decode_errors=")? + "decode_errors=".len();
            l[at..]
                .chars()
                .take_while(char::is_ascii_digit)
                .collect::<String>()
                .parse()
                .ok()
        })
        .unwrap_or(0);
    assert_eq!(
        decode_errors, 0,
        "{}: the logger could not decode: {err}",
        s.name
    );
    Phase {
        phase: "logger".to_owned(),
        bytes_per_s,
        samples_per_s: None,
        payload_bytes_per_s: None,
        undecodable: decode_errors,
    }
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken.
    let Some(hosts) = TwoHosts::create() else {
        return;
    };
    assert!(
        cpe_tests::env::python_zenoh(&cpe_tests::net::python()),
        "the wire bench needs Python with eclipse-zenoh and cbor2 (pip install -r tests/python/requirements.txt)"
    );
    let window = Duration::from_secs_f64(
        std::env::var("CPE_BENCH_WIRE_WINDOW_S")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(2.0),
    );
    let wanted: Option<Vec<String>> = std::env::var("CPE_BENCH_WIRE_SETTINGS")
        .ok()
        .map(|s| s.split(',').map(str::to_owned).collect());
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir: PathBuf = tmp.path().to_owned();
    let capture = dir.join("demo.cap");
    let cfg = dir.join("r1.toml");
    let out = Command::new(bin("cpe-bridge"))
        .args(["sim", "--scenario", SCENARIO, "--seed", &SEED.to_string()])
        .arg("--output")
        .arg(&capture)
        .arg("--config-out")
        .arg(&cfg)
        .output()
        .expect("cpe-bridge sim --output");
    assert!(
        out.status.success(),
        "cannot make the capture: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let started = Instant::now();
    let mut results = Vec::new();
    for s in SETTINGS {
        if wanted
            .as_ref()
            .is_some_and(|w| !w.iter().any(|n| n == s.name))
        {
            continue;
        }
        eprintln!("setting {}", s.name);
        // The capture lasts 33 s: one robot for the Python phases, a fresh one for the logger
        // (whose estimator's caches are full 30 s after it started).
        let robot = start_robot(&hosts, &dir, &capture, &cfg, s);
        std::thread::sleep(Duration::from_millis(500));
        let mut phases = vec![Phase {
            phase: "idle".to_owned(),
            bytes_per_s: rate(&hosts, window),
            samples_per_s: None,
            payload_bytes_per_s: None,
            undecodable: 0,
        }];
        for (name, key) in PHASES {
            let p = python_phase(&hosts, s, name, key, window);
            eprintln!("  {name:<10} {:>9.0} B/s", p.bytes_per_s);
            phases.push(p);
        }
        drop(robot);
        std::thread::sleep(Duration::from_millis(500));
        let mut robot = start_robot(&hosts, &dir, &capture, &cfg, s);
        let p = logger_phase(&hosts, &dir, s, window);
        eprintln!("  {:<10} {:>9.0} B/s", "logger", p.bytes_per_s);
        phases.push(p);
        let full = Duration::from_secs(31);
        if let Some(left) = full.checked_sub(robot.started.elapsed()) {
            std::thread::sleep(left);
        }
        assert!(
            robot.estimator.is_running(),
            "{}: the estimator died: {}",
            s.name,
            robot.estimator.stderr()
        );
        let growth_kb = rss_kb(robot.estimator.id())
            .unwrap_or(0)
            .saturating_sub(robot.rss_start_kb);
        let after_s = robot.started.elapsed().as_secs_f64();
        eprintln!("  estimator memory +{growth_kb} kB after {after_s:.0} s");
        results.push((s.name, phases, growth_kb));
        drop(robot);
        std::thread::sleep(Duration::from_millis(500));
    }

    println!();
    println!(
        "robot → lab, bytes on the veth (kbit/s), demo capture at 1 kHz, window {window:?}; \
         rss_growth: the estimator's resident memory 31 s after its start less at its start (kB)"
    );
    let mut header = format!("{:<10}", "phase");
    for (name, _, _) in &results {
        header.push_str(&format!(" {name:>12}"));
    }
    println!("{header}");
    if let Some((_, first, _)) = results.first() {
        for (i, p) in first.iter().enumerate() {
            let mut line = format!("{:<10}", p.phase);
            for (_, phases, _) in &results {
                line.push_str(&format!(" {:>12.0}", phases[i].bytes_per_s * 8.0 / 1000.0));
            }
            println!("{line}");
        }
        let mut line = format!("{:<10}", "rss kB");
        for (_, _, kb) in &results {
            line.push_str(&format!(" {kb:>12}"));
        }
        println!("{line}");
    }
    let json = serde_json::json!({
        "bench": "wire",
        "scenario": SCENARIO,
        "window_s": window.as_secs_f64(),
        "elapsed_s": started.elapsed().as_secs_f64(),
        "settings": results
            .iter()
            .map(|(name, phases, kb)| {
                serde_json::json!({"setting": name, "phases": phases, "rss_growth_kb": kb})
            })
            .collect::<Vec<_>>(),
    });
    println!("{json}");
}
