//! The `cpe-estimator run` and `query` command lines, as a user meets them.
//!
//! Each test starts the real binary on loopback (explicit endpoints; ports the OS picks, or held
//! for the test with `ReservedPort` where nothing may answer yet) and checks what
//! it prints and how it exits: a query nobody answers, a bad config, a port in use, and boot
//! order (an estimator started before its router or its bridge keeps running, estimates once the
//! other side appears, answers a `query` process that reaches it only through the router, and
//! stops cleanly on SIGTERM).

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use cpe_protocol::config::REFERENCE_TOML;
use cpe_protocol::keys;
use cpe_protocol::msg::{RawMsg, ENCODING_JSON};
use cpe_runtime::testing::ReservedPort;
use cpe_runtime::{Mode, ZenohArgs};

const BIN: &str = env!("CARGO_BIN_EXE_cpe-estimator");
/// A listener on a port the OS picks (these tests never connect to it).
const ANY_PORT: &str = "tcp/127.0.0.1:0";

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A config file with `text`, in a fresh folder under the temp dir.
fn write_config(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cpe-service-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("robot.toml");
    std::fs::write(&path, text).expect("write config");
    path
}

/// Run to completion, killing it after `limit`.
fn run_bounded(args: &[&str], limit: Duration) -> (Output, Duration) {
    let started = Instant::now();
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cpe-estimator");
    loop {
        if child.try_wait().expect("wait").is_some() {
            break;
        }
        if started.elapsed() > limit {
            child.kill().ok();
            panic!("cpe-estimator {args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let elapsed = started.elapsed();
    (child.wait_with_output().expect("output"), elapsed)
}

fn stderr_of(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `query r1 --timeout-ms 700` with `zenoh` flags, which must fail: one error line, nothing on
/// stdout, and over within 10 s (the timeout plus session start-up and shutdown). Its stderr.
fn failing_query(zenoh: &[&str]) -> String {
    let mut args = vec!["query", "r1", "--timeout-ms", "700"];
    args.extend_from_slice(zenoh);
    let (out, elapsed) = run_bounded(&args, Duration::from_secs(20));
    let err = stderr_of(&out);
    assert!(!out.status.success(), "query {zenoh:?} must fail: {err}");
    assert_eq!(err.matches("error: ").count(), 1, "one error: {err}");
    assert!(
        out.stdout.is_empty(),
        "nothing on stdout: {:?}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(elapsed < Duration::from_secs(10), "query took {elapsed:?}");
    err
}

#[test]
fn query_to_an_unreachable_endpoint_says_it_is_unreachable() {
    // Nothing listens there (connections are refused), and no other test can start to.
    let nobody = ReservedPort::new().expect("reserve a port");
    let err = failing_query(&["--connect", &nobody.endpoint()]);
    assert!(
        err.contains(&format!("cannot reach {}", nobody.endpoint()))
            && err.contains("within 700 ms"),
        "stderr: {err}"
    );
    assert!(!err.contains("no estimator answered"), "stderr: {err}");
}

/// Reaching a router where no estimator runs is another failure than reaching nothing: the
/// message says it is connected, and that no estimator is up.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn query_connected_to_a_router_without_an_estimator_says_so() {
    let router = ZenohArgs::loopback(&[ANY_PORT], &[])
        .with_mode(Mode::Router)
        .open()
        .await
        .expect("router");
    let ep = cpe_runtime::presence::tcp_endpoint(&router)
        .await
        .expect("tcp");
    let err = tokio::task::spawn_blocking(move || failing_query(&["--connect", &ep]))
        .await
        .expect("join");
    assert!(
        err.contains("no estimator answered cpe/r1/latest within 700 ms")
            && err.contains("connected")
            && err.contains("no estimator is up"),
        "stderr: {err}"
    );
    router.close().await.expect("close");
}

/// An endpoint that cannot be valid is refused at once, naming its flag, by `run` and by
/// `query`: a port above 65535, a link protocol this build does not have, no port.
#[test]
fn impossible_endpoints_are_refused_at_start_naming_the_flag() {
    let path = write_config("impossible", REFERENCE_TOML);
    let config = path.to_str().expect("utf-8 path");
    for (flags, says) in [
        (vec!["--connect", "tcp/127.0.0.1:99999"], "out of range"),
        (vec!["--listen", "tcp/127.0.0.1:99999"], "out of range"),
        (
            vec!["--connect", "quic/127.0.0.1:7447"],
            "unknown link protocol",
        ),
        (vec!["--connect", "tcp/127.0.0.1"], "no port"),
    ] {
        for command in [vec!["run", "--config", config], vec!["query", "r1"]] {
            let args: Vec<&str> = command.iter().chain(&flags).copied().collect();
            let (out, elapsed) = run_bounded(&args, Duration::from_secs(20));
            let err = stderr_of(&out);
            assert!(!out.status.success(), "{args:?} must fail: {err}");
            assert!(
                err.contains(&format!("{} {}", flags[0], flags[1])) && err.contains(says),
                "{args:?}: {err}"
            );
            assert!(
                elapsed < Duration::from_secs(5),
                "{args:?} took {elapsed:?}"
            );
        }
    }
}

/// A peer whose endpoint answers nothing does not wait in silence: after a few seconds it says
/// so, naming the endpoint, and that no raw sample came on its robot's key; a run that ends
/// without a sample says that too.
#[test]
fn a_run_with_nobody_at_its_endpoint_warns_naming_it_and_the_key() {
    let path = write_config("nobody", REFERENCE_TOML);
    let nobody = ReservedPort::new().expect("reserve a port");
    let log = path.with_file_name("nobody.stderr");
    let mut child = spawn_run(
        &path,
        &["--connect", &nobody.endpoint(), "--listen", ANY_PORT],
        &log,
    );
    wait_logged(
        &mut child,
        &log,
        &format!("nothing answers at {}", nobody.endpoint()),
    );
    wait_logged(&mut child, &log, "no raw sample on cpe/r1/raw after 4 s");
    terminate(child, &log);
    let err = std::fs::read_to_string(&log).expect("log");
    for line in ["nothing answers at", "no raw sample on cpe/r1/raw"] {
        let found = err.lines().find(|l| l.contains(line)).expect("line");
        assert!(found.contains(" WARN "), "{found}");
        assert_eq!(err.matches(line).count(), 1, "said once: {err}");
    }
    assert!(
        err.contains("robot done: no raw sample ever arrived on cpe/r1/raw"),
        "{err}"
    );
}

/// A client whose router is not up says so after a few seconds, naming the endpoint.
#[test]
fn a_client_whose_router_is_down_warns_naming_it() {
    let path = write_config("router-down", REFERENCE_TOML);
    let router = ReservedPort::new().expect("reserve a port");
    let log = path.with_file_name("router-down.stderr");
    let mut child = spawn_run(
        &path,
        &["--mode", "client", "--connect", &router.endpoint()],
        &log,
    );
    wait_logged(
        &mut child,
        &log,
        &format!("no zenoh router answers at {}", router.endpoint()),
    );
    terminate(child, &log);
}

#[test]
fn a_bad_config_names_the_key_and_does_not_start() {
    let cases = [
        (
            "negative-mass",
            REFERENCE_TOML.replace("mass_kg = 8.0", "mass_kg = -8.0"),
            "robot.mass_kg",
        ),
        (
            "missing-radius",
            REFERENCE_TOML
                .lines()
                .filter(|l| !l.starts_with("wheel_radius_m"))
                .collect::<Vec<_>>()
                .join("\n"),
            "wheel_radius_m",
        ),
        (
            "zero-counts",
            REFERENCE_TOML.replacen("counts_per_rev = 4096", "counts_per_rev = 0", 1),
            "counts_per_rev",
        ),
    ];
    for (name, text, key) in cases {
        assert_ne!(text, REFERENCE_TOML, "{name}: the case changed the config");
        let path = write_config(name, &text);
        let (out, _) = run_bounded(
            &[
                "run",
                "--config",
                path.to_str().expect("utf-8 path"),
                "--listen",
                ANY_PORT,
            ],
            Duration::from_secs(20),
        );
        let err = stderr_of(&out);
        assert!(!out.status.success(), "{name}: must not start");
        assert!(err.contains(key), "{name}: the error names `{key}`: {err}");
    }
}

#[test]
fn duplicate_robot_ids_are_an_error() {
    let path = write_config("dup", REFERENCE_TOML);
    let p = path.to_str().expect("utf-8 path");
    let (out, _) = run_bounded(
        &["run", "--config", p, "--config", p, "--listen", ANY_PORT],
        Duration::from_secs(20),
    );
    let err = stderr_of(&out);
    assert!(!out.status.success());
    assert!(err.contains("duplicate robot id \"r1\""), "stderr: {err}");
}

#[test]
fn a_port_in_use_is_one_clear_error() {
    let busy = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = busy.local_addr().expect("addr").port();
    let path = write_config("busy", REFERENCE_TOML);
    let (out, _) = run_bounded(
        &[
            "run",
            "--config",
            path.to_str().expect("utf-8 path"),
            "--listen",
            &endpoint(port),
        ],
        Duration::from_secs(20),
    );
    let err = stderr_of(&out);
    assert!(!out.status.success(), "must not run on a busy port");
    assert!(err.contains("cannot open zenoh session"), "stderr: {err}");
    assert!(
        err.contains(&endpoint(port)),
        "the error names the endpoint: {err}"
    );
    assert_eq!(
        err.matches("error: ").count(),
        1,
        "exactly one error: {err}"
    );
    drop(busy);
}

/// Start `cpe-estimator run` in the background, its stderr into `log`.
fn spawn_run(config: &Path, zenoh: &[&str], log: &Path) -> Child {
    Command::new(BIN)
        .args(["run", "--config", config.to_str().expect("utf-8 path")])
        .args(zenoh)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("stderr file"))
        .spawn()
        .expect("start cpe-estimator run")
}

/// Wait until `child` has logged `text` into `log` (its signal handlers are in place before
/// its first line); panics if it exits first or within 20 s it does not.
fn wait_logged(child: &mut Child, log: &Path, text: &str) {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let err = std::fs::read_to_string(log).unwrap_or_default();
        if err.contains(text) {
            return;
        }
        if let Some(exit) = child.try_wait().expect("wait") {
            panic!("cpe-estimator exited ({exit}) before logging {text:?}: {err}");
        }
        assert!(
            Instant::now() < deadline,
            "cpe-estimator did not log {text:?} within 20 s: {err}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// SIGTERM the child (its stderr in `log`) and expect a clean exit within 10 s.
fn terminate(mut child: Child, log: &Path) {
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill -TERM");
    assert!(status.success());
    let started = Instant::now();
    let exit = loop {
        if let Some(exit) = child.try_wait().expect("wait") {
            break exit;
        }
        if started.elapsed() > Duration::from_secs(10) {
            child.kill().ok();
            panic!("cpe-estimator did not stop within 10 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = std::fs::read_to_string(log).unwrap_or_default();
    assert!(exit.success(), "clean exit on SIGTERM ({exit}): {err}");
}

/// Open `other` (the late bridge side), publish raw samples for r1 and wait for contact; the
/// session is handed back open.
async fn late_side_gets_estimates(other: ZenohArgs) -> zenoh::Session {
    let session = other.open().await.expect("late session");
    let got = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let got_in = std::sync::Arc::clone(&got);
    let _sub = session
        .declare_subscriber(keys::contact(
            &cpe_protocol::RobotId::new("r1").expect("robot id"),
        ))
        .callback(move |_| {
            got_in.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .await
        .expect("contact subscriber");
    let raw = session
        .declare_publisher(keys::raw(
            &cpe_protocol::RobotId::new("r1").expect("robot id"),
        ))
        .encoding(zenoh::bytes::Encoding::from(ENCODING_JSON))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await
        .expect("raw publisher");
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut seq = 0u32;
    while got.load(std::sync::atomic::Ordering::Relaxed) < 100 {
        assert!(
            Instant::now() < deadline,
            "no estimates within 20 s of the late side coming up"
        );
        for _ in 0..10 {
            let s = cpe_protocol::wire::Sample {
                seq,
                t_us: seq.wrapping_mul(1000),
                ..cpe_protocol::wire::Sample::default()
            };
            raw.put(serde_json::to_vec(&RawMsg::new(&s, 0)).expect("json"))
                .await
                .expect("put");
            seq += 1;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    session
}

/// `cpe-estimator query r1 --connect <router>`, as the README's lab PC runs it: a separate
/// process whose query reaches the estimator only through the router.
async fn query_through(ep: String) -> serde_json::Value {
    let (out, _) = tokio::task::spawn_blocking(move || {
        run_bounded(
            &["query", "r1", "--timeout-ms", "3000", "--connect", &ep],
            Duration::from_secs(30),
        )
    })
    .await
    .expect("query task");
    assert!(
        out.status.success(),
        "query through the router failed ({}): {}",
        out.status,
        stderr_of(&out)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "one robot, one line: {stdout}");
    serde_json::from_str(lines[0]).expect("query prints JSON")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn boot_order_does_not_matter_and_sigterm_stops_cleanly() {
    let path = write_config("boot", REFERENCE_TOML);
    for mode in [Mode::Client, Mode::Peer] {
        // Refused until the other side listens there; no other test can take it meanwhile.
        let port = ReservedPort::new().expect("reserve a port");
        let mut zenoh_flags = vec!["--connect".to_owned(), port.endpoint()];
        if mode == Mode::Client {
            zenoh_flags.extend(["--mode".to_owned(), "client".to_owned()]);
        }
        let flags: Vec<&str> = zenoh_flags.iter().map(String::as_str).collect();
        let log = path.with_file_name(format!("boot-{}.stderr", mode.as_str()));
        let started = Instant::now();
        let mut child = spawn_run(&path, &flags, &log);
        // Up: a client waits for its router from here on, a peer serves and connects in the
        // background.
        let ready = match mode {
            Mode::Client => "opening zenoh session",
            _ => "estimator service running",
        };
        wait_logged(&mut child, &log, ready);
        // Wall clock on purpose: the claim is that it keeps running while nothing is up.
        if let Some(rest) = Duration::from_millis(1500).checked_sub(started.elapsed()) {
            tokio::time::sleep(rest).await;
        }
        assert!(
            child.try_wait().expect("wait").is_none(),
            "{mode:?}: the estimator keeps running while nothing is up at {}",
            port.endpoint()
        );
        // Now the router (for a client) or the bridge peer comes up on that port.
        let other = ZenohArgs {
            listen: vec![port.endpoint()],
            mode: Some(if mode == Mode::Client {
                Mode::Router
            } else {
                Mode::Peer
            }),
            ..ZenohArgs::default()
        };
        let session = late_side_gets_estimates(other).await;
        if mode == Mode::Client {
            // The README's deployment: bridge as router, estimator as its client, the lab PC's
            // query a third process connected to the router.
            let latest = query_through(port.endpoint()).await;
            assert!(
                latest["contact"]["seq"].is_u64() && latest["pose"]["seq"].is_u64(),
                "latest has the estimator's contact and pose: {latest}"
            );
            assert!(
                latest["torque"]["left"]["reaction_nm"].is_number(),
                "latest has the torques: {latest}"
            );
        }
        session.close().await.expect("close");
        terminate(child, &log);
    }
}

/// A client whose router never comes up still stops cleanly on SIGTERM while it waits.
#[test]
fn a_client_waiting_for_its_router_stops_on_sigterm() {
    let path = write_config("waiting", REFERENCE_TOML);
    let router = ReservedPort::new().expect("reserve a port");
    let log = path.with_file_name("waiting.stderr");
    let mut child = spawn_run(
        &path,
        &["--mode", "client", "--connect", &router.endpoint()],
        &log,
    );
    // From this line on it waits for its router (and handles SIGTERM).
    wait_logged(&mut child, &log, "opening zenoh session");
    terminate(child, &log);
}

/// A client query whose router is down fails within its timeout instead of waiting forever.
#[test]
fn a_client_query_without_its_router_fails_within_the_timeout() {
    let router = ReservedPort::new().expect("reserve a port");
    let err = failing_query(&["--mode", "client", "--connect", &router.endpoint()]);
    assert!(
        err.contains(&format!("cannot reach {}", router.endpoint())) && err.contains("700 ms"),
        "stderr: {err}"
    );
}
