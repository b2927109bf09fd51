//! The `cpe-bridge` command line, run as a real process: subcommands, a missing port is waited
//! for, session errors are one clear error and a non-zero exit, `sim --output` is deterministic.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_cpe-bridge");
/// A listener on a port the OS picks (nothing in these tests connects to it, or the test reads
/// the port the bridge got from its log).
const ANY_PORT: &str = "tcp/127.0.0.1:0";

fn bridge(args: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(args).env("RUST_LOG", "info").stdin(Stdio::null());
    c
}

/// Wait for the child to exit within `timeout`; kill it and panic otherwise.
fn wait_exit(mut child: Child, timeout: Duration) -> Output {
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait().expect("try_wait") {
            Some(_) => return child.wait_with_output().expect("output"),
            None if Instant::now() > deadline => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("output");
                panic!(
                    "still running after {timeout:?}; stderr:\n{}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            None => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// Wait until the log file `log` of `child` holds `text` `times` times; panics if the child
/// exits first or within 30 s it does not.
fn wait_logged(child: &mut Child, log: &Path, text: &str, times: usize) -> String {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let err = std::fs::read_to_string(log).unwrap_or_default();
        if err.matches(text).count() >= times {
            return err;
        }
        if let Some(status) = child.try_wait().expect("try_wait") {
            panic!("exited ({status}) before logging {text:?} {times} times:\n{err}");
        }
        assert!(
            Instant::now() < deadline,
            "did not log {text:?} {times} times within 30 s:\n{err}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The child's stderr after killing it.
fn kill_and_stderr(mut child: Child) -> String {
    let _ = child.kill();
    let _ = child.wait();
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    err
}

/// Lines of stderr that report an error (ours start with `error:`; zenoh's own at ERROR level).
fn error_lines(stderr: &str) -> usize {
    stderr
        .lines()
        .filter(|l| l.starts_with("error:") || l.contains(" ERROR "))
        .count()
}

#[test]
fn help_lists_the_subcommands_and_flags() {
    let out = bridge(&["--help"]).output().expect("run");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in ["serial", "replay", "sim"] {
        assert!(text.contains(sub), "--help lacks {sub}:\n{text}");
    }
    let out = bridge(&["serial", "--help"]).output().expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--port",
        "--baud",
        "--robot",
        "--record",
        "--connect",
        "--listen",
        "--mode",
        "--zenoh-config",
        "--scout",
        "/dev/serial/by-id",
    ] {
        assert!(text.contains(flag), "serial --help lacks {flag}:\n{text}");
    }
    let out = bridge(&["replay", "--help"]).output().expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in ["--input", "--speed", "--max"] {
        assert!(text.contains(flag), "replay --help lacks {flag}:\n{text}");
    }
}

/// A port that does not exist (robot not plugged in yet) is waited for, not an exit.
#[test]
fn serial_with_a_missing_port_keeps_retrying_until_killed() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let log = tmp.path().join("stderr.txt");
    let mut child = bridge(&[
        "serial",
        "--port",
        "/dev/cpe-no-such-port",
        "--robot",
        "r1",
        "--listen",
        ANY_PORT,
    ])
    // Each retry after the first is a DEBUG line: wait for the attempts, not for the clock.
    .env("RUST_LOG", "info,cpe_bridge=debug")
    .stderr(std::fs::File::create(&log).expect("stderr file"))
    .stdout(Stdio::null())
    .spawn()
    .expect("spawn");
    wait_logged(&mut child, &log, "serial port still unavailable", 4);
    assert!(
        child.try_wait().expect("try_wait").is_none(),
        "serial exited on a missing port"
    );
    let _ = kill_and_stderr(child);
    let err = std::fs::read_to_string(&log).expect("stderr");
    // One WARN for the outage, not one per retry (5 attempts and more by now).
    assert_eq!(
        err.matches("cannot open serial port").count(),
        1,
        "stderr:\n{err}"
    );
}

#[test]
fn a_malformed_endpoint_is_one_clear_error() {
    let child = bridge(&[
        "serial",
        "--port",
        "/dev/cpe-no-such-port",
        "--robot",
        "r1",
        "--listen",
        "tcp/nonsense",
    ])
    .stderr(Stdio::piped())
    .stdout(Stdio::null())
    .spawn()
    .expect("spawn");
    let out = wait_exit(child, Duration::from_secs(20));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(error_lines(&err), 1, "stderr:\n{err}");
    assert!(
        err.contains("tcp/nonsense"),
        "the error does not name the endpoint:\n{err}"
    );
}

#[test]
fn a_port_already_in_use_is_one_clear_error() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let log = tmp.path().join("first.stderr");
    let first = bridge(&[
        "serial",
        "--port",
        "/dev/cpe-no-such-port",
        "--robot",
        "r1",
        "--listen",
        ANY_PORT,
    ])
    .stderr(std::fs::File::create(&log).expect("stderr file"))
    .stdout(Stdio::null())
    .spawn()
    .expect("spawn first");
    // The first one listens once it says where.
    let listen = cpe_runtime::testing::wait_reported_endpoint(&log, "tcp", Duration::from_secs(20))
        .unwrap_or_else(|e| panic!("the first bridge never listened: {e:#}"));
    let second = bridge(&[
        "serial",
        "--port",
        "/dev/cpe-no-such-port",
        "--robot",
        "r2",
        "--listen",
        &listen,
    ])
    .stderr(Stdio::piped())
    .stdout(Stdio::null())
    .spawn()
    .expect("spawn second");
    let out = wait_exit(second, Duration::from_secs(20));
    let _ = kill_and_stderr(first);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(error_lines(&err), 1, "stderr:\n{err}");
    assert!(err.contains("cannot open zenoh session"), "stderr:\n{err}");
    assert!(
        err.contains(&listen),
        "the error does not name the endpoint:\n{err}"
    );
}

#[test]
fn replay_of_a_missing_file_is_one_clear_error() {
    let out = bridge(&[
        "replay",
        "--input",
        "/nonexistent/capture.txt",
        "--robot",
        "r1",
        "--listen",
        ANY_PORT,
    ])
    .output()
    .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/capture.txt"), "stderr:\n{err}");
}

#[test]
fn sim_output_is_deterministic() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let scenarios = bridge(&["sim", "--list"]).output().expect("run");
    assert!(scenarios.status.success());
    let list = String::from_utf8_lossy(&scenarios.stdout).to_string();
    // One scenario per line: its name, then what it is for.
    let scenario = list
        .lines()
        .next()
        .and_then(|l| l.split_whitespace().next())
        .expect("sim --list names at least one scenario")
        .to_owned();
    let run = |seed: &str, name: &str| {
        let wire = dir.join(format!("{name}.txt"));
        let truth = dir.join(format!("{name}.jsonl"));
        let out = bridge(&[
            "sim",
            "--scenario",
            &scenario,
            "--seed",
            seed,
            "--output",
            wire.to_str().expect("utf8"),
            "--truth",
            truth.to_str().expect("utf8"),
        ])
        .output()
        .expect("run");
        assert!(
            out.status.success(),
            "sim failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            std::fs::read(wire).expect("wire"),
            std::fs::read(truth).expect("truth"),
        )
    };
    let a = run("7", "a");
    let b = run("7", "b");
    let c = run("8", "c");
    assert!(!a.0.is_empty(), "empty capture");
    assert_eq!(a, b, "same seed, different bytes");
    assert_ne!(a.0, c.0, "a different seed gave the same bytes");
}

/// `serial` on a port that does not exist, with `zenoh` flags: once it has logged each of
/// `ready` and at least `at_least` has passed, still running; then SIGTERM ends it within 10 s,
/// successfully, with no error line and a JSON summary on stdout.
fn serial_until_sigterm(zenoh: &[&str], ready: &[&str], at_least: Duration) -> serde_json::Value {
    let tmp = tempfile::tempdir().expect("temp dir");
    let log = tmp.path().join("stderr.txt");
    let mut args = vec!["serial", "--port", "/dev/cpe-no-such-port", "--robot", "r1"];
    args.extend_from_slice(zenoh);
    let started = Instant::now();
    let mut child = bridge(&args)
        .stderr(std::fs::File::create(&log).expect("stderr file"))
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn");
    for text in ready {
        wait_logged(&mut child, &log, text, 1);
    }
    if let Some(rest) = at_least.checked_sub(started.elapsed()) {
        std::thread::sleep(rest);
    }
    if child.try_wait().expect("try_wait").is_some() {
        let _ = kill_and_stderr(child);
        let err = std::fs::read_to_string(&log).unwrap_or_default();
        panic!("{zenoh:?}: exited before SIGTERM:\n{err}");
    }
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(killed.success());
    let out = wait_exit(child, Duration::from_secs(10));
    let err = std::fs::read_to_string(&log).expect("stderr");
    assert!(
        out.status.success(),
        "exit after SIGTERM {:?}:\n{err}",
        out.status
    );
    assert_eq!(error_lines(&err), 0, "stderr:\n{err}");
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim())
        .unwrap_or_else(|e| panic!("a JSON summary on stdout ({e}):\n{err}"))
}

#[test]
fn sigterm_shuts_down_gracefully_with_a_summary() {
    // Up once its session is open and its serial loop has tried the port.
    let summary = serial_until_sigterm(
        &["--listen", ANY_PORT],
        &["zenoh session open", "cannot open serial port"],
        Duration::ZERO,
    );
    assert_eq!(summary["samples"], 0);
    assert_eq!(summary["reconnects"], 0);
}

/// Zenoh clients exit at once when their router is down, by default; ours keep retrying, and
/// SIGTERM still stops them cleanly while they wait.
#[test]
fn a_client_whose_router_is_down_keeps_waiting_and_stops_on_sigterm() {
    // Nothing listens there (connections are refused), and no other test can start to.
    let router = cpe_runtime::testing::ReservedPort::new().expect("reserve a port");
    // It says it waits; and 3 s on it still does (wall clock on purpose: the claim is that it
    // keeps waiting, where zenoh's default client gives up at once).
    let summary = serial_until_sigterm(
        &["--mode", "client", "--connect", &router.endpoint()],
        &["zenoh is not connected yet"],
        Duration::from_secs(3),
    );
    assert_eq!(summary["samples"], 0);
}

#[test]
fn a_broken_zenoh_config_file_is_one_clear_error_naming_it() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let file = dir.join("broken.json5");
    std::fs::write(&file, "{ mode: 'peer', listen: ").expect("write");
    let out = bridge(&[
        "serial",
        "--port",
        "/dev/cpe-no-such-port",
        "--robot",
        "r1",
        "--zenoh-config",
        file.to_str().expect("utf8"),
    ])
    .output()
    .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(error_lines(&err), 1, "stderr:\n{err}");
    assert!(err.contains("broken.json5"), "stderr:\n{err}");
}

/// What a new user trips on is one clear error, at once: a robot id that cannot be a key
/// segment, a negative speed, a port path that is a file or a folder, a capture with no sample.
#[test]
fn bad_arguments_are_one_clear_error() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let capture = dir.join("capture.log");
    std::fs::write(&capture, b"not a sample\r\n\r\n").expect("write");
    let input = capture.to_str().expect("utf8");
    let folder = dir.to_str().expect("utf8");
    for (args, says) in [
        (vec!["replay", "--input", input, "--robot", "*"], "robot id"),
        (
            vec!["replay", "--input", input, "--robot", "a/b"],
            "letters, digits",
        ),
        (
            vec!["sim", "--robot", "r 1", "--output", "x"],
            "letters, digits",
        ),
        (
            vec!["replay", "--input", input, "--robot", "r1", "--speed", "-1"],
            "positive",
        ),
        (
            vec!["serial", "--port", input, "--robot", "r1"],
            "regular file",
        ),
        (vec!["serial", "--port", folder, "--robot", "r1"], "folder"),
        (
            vec!["replay", "--input", input, "--robot", "r1", "--max"],
            "no valid sample",
        ),
    ] {
        // Explicit flags: with none, the bridge would be the router on the fixed 7447.
        let mut args = args;
        if args[0] != "sim" {
            args.extend(["--listen", ANY_PORT]);
        }
        let child = bridge(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        let out = wait_exit(child, Duration::from_secs(30));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} exited 0:\n{err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
    }
}

/// The baud rate defaults to the firmware's (921600), not 115200.
#[test]
fn the_default_baud_is_the_firmwares() {
    let out = bridge(&["serial", "--help"]).output().expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("default: 921600"), "{text}");
}

/// An endpoint that cannot be valid is refused at once, naming its flag: a port above 65535,
/// a link protocol this build does not have.
#[test]
fn impossible_endpoints_are_refused_at_start_naming_the_flag() {
    for (flags, says) in [
        (["--connect", "tcp/127.0.0.1:99999"], "out of range"),
        (["--listen", "tcp/127.0.0.1:99999"], "out of range"),
        (
            ["--connect", "quic/127.0.0.1:7447"],
            "unknown link protocol",
        ),
    ] {
        let mut args = vec!["sim", "--robot", "r1"];
        args.extend(flags);
        let child = bridge(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        let out = wait_exit(child, Duration::from_secs(10));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} exited 0:\n{err}");
        assert!(
            err.contains(&format!("{} {}", flags[0], flags[1])) && err.contains(says),
            "{args:?}: {err}"
        );
    }
}

/// A bridge that publishes for a robot no estimator serves says so, naming the token it waits
/// for; it logs a progress line of its counts; the simulated firmware's periodic `dbg:` lines
/// are DEBUG (not in an INFO log) while its boot banner is INFO.
#[test]
fn a_bridge_without_its_estimator_warns_and_reports_progress() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let log = tmp.path().join("sim.stderr");
    let mut child = bridge(&["sim", "--robot", "r1", "--listen", ANY_PORT])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).expect("log file"))
        .spawn()
        .expect("spawn");
    wait_logged(&mut child, &log, "no estimator for robot r1 after 4 s", 1);
    let err = wait_logged(&mut child, &log, "progress", 1);
    let _ = child.kill();
    let _ = child.wait();
    let warning = err
        .lines()
        .find(|l| l.contains("no estimator for robot r1"))
        .expect("the warning");
    assert!(warning.contains(" WARN "), "{warning}");
    assert!(warning.contains("cpe/r1/alive/estimator"), "{warning}");
    assert!(warning.contains("listening on"), "{warning}");
    let progress = err
        .lines()
        .find(|l| l.contains("progress"))
        .expect("progress");
    assert!(progress.contains("samples="), "{progress}");
    assert!(
        err.contains("MBED CPE firmware"),
        "the boot banner is INFO:\n{err}"
    );
    assert!(
        !err.contains("dbg:"),
        "periodic firmware lines are DEBUG:\n{err}"
    );
}

/// `sim`'s outputs (`--output`, `--truth`, `--config-out`) refuse an existing file unless
/// `--force` (and then nothing is written: the others are left as they were), and a missing
/// folder is an error (not created).
#[test]
fn sim_outputs_refuse_to_overwrite_unless_forced_and_never_create_folders() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();
    let s = |p: &Path| p.to_str().expect("utf8").to_owned();
    let (wire, truth, config) = (dir.join("w.txt"), dir.join("t.jsonl"), dir.join("c.toml"));
    let sim = |force: bool| {
        let (w, t, c) = (s(&wire), s(&truth), s(&config));
        let mut a = vec![
            "sim",
            "--scenario",
            "straight_paper",
            "--output",
            &w,
            "--truth",
            &t,
            "--config-out",
            &c,
        ];
        if force {
            a.push("--force");
        }
        bridge(&a).output().expect("run")
    };
    std::fs::write(&truth, b"old truth").expect("old");
    let o = sim(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("t.jsonl") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&truth).expect("read"), b"old truth");
    assert!(!wire.exists() && !config.exists(), "a refused run wrote");

    let o = sim(true);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&truth).expect("read").len() > 1000);
    assert!(wire.exists() && config.exists());

    let nested = dir.join("nope").join("w.txt");
    let o = bridge(&["sim", "--output", &s(&nested)])
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--output") && err.contains("does not exist"),
        "{err}"
    );
    assert!(!dir.join("nope").exists());
    let mut left: Vec<String> = std::fs::read_dir(dir)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["c.toml", "t.jsonl", "w.txt"], "temporary files left");
}
