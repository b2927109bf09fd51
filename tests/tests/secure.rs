//! The secure deployment (`deploy/`), with real Zenoh sessions over TLS on loopback.
//!
//! `deploy/make-certs.sh` makes a test CA and the robot's (CN `r1`), a lab's (CN `lab-pc`) and a
//! stranger's certificate (another CA) in a temporary folder. The router is opened from the
//! shipped `deploy/zenoh/robot-router.json5`, the robot's services from `robot-service.json5`,
//! the lab's clients from `lab-client.json5` (only their certificate paths rewritten, and the
//! endpoints given as flags): the same files and flags a user runs the services with.
//!
//! * Without a certificate, with a certificate of another CA, or over plain TCP, a client never
//!   opens a session; the lab's own certificate does (the control).
//! * A lab client's `put` on `cpe/r1/raw` never reaches the estimator, its fake `contact` never
//!   reaches another lab client, its `latest` queryable never answers and its liveliness token
//!   is never seen. Control, in the same test: the same router file with the ACL disabled lets
//!   each of them through.
//! * The robot's publisher → estimator → lab client works end to end over TLS with the ACL on:
//!   contact converges to the truth, `latest` answers.
//! * Only a commander drives: a lab client's commands (with its own liveliness token, from an
//!   allowed `source`) never move the simulated robot, and its path never reaches the robot;
//!   a commander's (`commander-client.json5`) do. Control, in the same test: with the ACL
//!   disabled the lab's commands move it.
//!
//! Skipped (with a message) when `openssl` is missing and this is not root; fails as root.

use std::time::Duration;

use cpe_protocol::keys;
use cpe_protocol::msg::{ContactMsg, RawMsg};
use cpe_runtime::publish::{json_publisher, liveliness_token};
use cpe_runtime::{Mode, ZenohArgs};
use cpe_tests::net::{robot, wait_for};
use cpe_tests::secure::{tls_endpoint, try_open, Deployment, Role, ROBOT};
use cpe_tests::service::{
    assert_converges, config, simulate, start_service_on, Feeder, Observer, Service,
};
use zenoh::qos::CongestionControl;
use zenoh::query::ConsolidationMode;

const SEED: u64 = 3;
/// Allowed median error of `from_left_m` once the contact has settled, m.
const TOLERANCE_M: f64 = 0.015;
/// How long a client that must be refused is given to connect.
const REFUSED_WITHIN: Duration = Duration::from_secs(3);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_without_a_certificate_of_the_ca_cannot_connect() {
    let Some(d) = Deployment::make() else { return };
    let (router, port) = d.open_router(true).await;

    // Control: the shipped lab config, with its certificate, connects.
    let lab = try_open(&d.client_args(d.config(Role::Lab), port), REFUSED_WITHIN)
        .await
        .expect("the lab's certificate is accepted");

    let refused = [
        (
            "no client certificate",
            d.client_args(
                d.config_with(
                    Role::Lab,
                    "no-cert",
                    &[("enable_mtls: true", "enable_mtls: false")],
                ),
                port,
            ),
        ),
        (
            "a certificate of another CA",
            d.client_args(
                d.config_with(
                    Role::Lab,
                    "stranger",
                    &[
                        ("lab-pc.pem", "stranger.pem"),
                        ("lab-pc.key", "stranger.key"),
                    ],
                ),
                port,
            ),
        ),
        (
            "plain TCP to the TLS port",
            ZenohArgs::loopback(&[], &[format!("tcp/127.0.0.1:{port}").as_str()])
                .with_mode(Mode::Client),
        ),
    ];
    for (what, args) in refused {
        match try_open(&args, REFUSED_WITHIN).await {
            Ok(session) => {
                let _ = session.close().await;
                panic!("a client with {what} opened a session with the router");
            }
            Err(e) => eprintln!("refused as it should be ({what}): {e:#}"),
        }
    }
    lab.close().await.expect("close lab");
    router.close().await.expect("close router");
}

/// The robot side of the deployment and a lab observer.
struct Deployed {
    port: u16,
    router: zenoh::Session,
    svc: Service,
    lab: zenoh::Session,
    observer: Observer,
}

/// The router from the shipped file (ACL on or off) on a port the OS picks, the estimator as a robot
/// client, and a lab client observing it (once the estimator's first status has reached it).
async fn deploy(d: &Deployment, acl: bool) -> Deployed {
    let (router, port) = d.open_router(acl).await;
    let svc = start_service_on(
        d.open_client(Role::RobotService, port).await,
        vec![config("straight_paper", ROBOT, SEED)],
    );
    let lab = d.open_client(Role::Lab, port).await;
    let observer = Observer::new(&lab, ROBOT).await;
    observer.wait_ready().await;
    Deployed {
        port,
        router,
        svc,
        lab,
        observer,
    }
}

/// What one lab intruder attempt got through to the others.
#[derive(Debug)]
struct Leaks {
    /// The estimator's sample count, after the robot's `robot_samples`.
    estimated: u64,
    robot_samples: u64,
    fake_contact_seen: bool,
    /// Answers to one `get` on `cpe/r1/latest` (no consolidation), the intruder's and the
    /// estimator's.
    fake_latest_answers: usize,
    real_latest_answers: usize,
    fake_token_seen: bool,
}

/// A router from the shipped file (ACL on or off), the estimator and the robot's publisher as
/// robot clients, an observer lab client, and an intruder lab client that puts raw samples and a
/// fake contact, serves a fake `latest` and declares a liveliness token.
async fn intrude(d: &Deployment, acl: bool) -> Leaks {
    const FAKE: usize = 40;
    const FAKE_SEQ: u64 = 4_000_000_000;
    let Deployed {
        port,
        router,
        svc,
        lab,
        observer,
    } = deploy(d, acl).await;
    let r1 = robot(ROBOT);

    let intruder = d.open_client(Role::Lab, port).await;
    let raw = json_publisher(&intruder, keys::raw(&r1), CongestionControl::Block)
        .await
        .expect("declare raw");
    let contact = json_publisher(&intruder, keys::contact(&r1), CongestionControl::Block)
        .await
        .expect("declare contact");
    // The intruder knows there are subscribers (the ACL lets the lab see declarations), so its
    // puts really leave it: what stops them must be the router.
    for p in [&raw, &contact] {
        let matched = wait_for(Duration::from_secs(5), || {
            zenoh::Wait::wait(p.matching_status())
                .ok()
                .filter(|m| m.matching())
        })
        .await;
        assert!(
            matched.is_some(),
            "acl {acl}: the intruder's {} publisher never matched the subscriber",
            p.key_expr()
        );
    }
    let _queryable = intruder
        .declare_queryable(keys::latest(&r1))
        .callback(|query| {
            let _ = zenoh::Wait::wait(query.reply(query.key_expr().clone(), r#"{"fake":true}"#));
        })
        .await
        .expect("declare queryable");
    let _token = liveliness_token(&intruder, keys::alive(&r1, "fake"))
        .await
        .expect("declare token");

    let run = simulate("straight_paper", SEED);
    for (i, (sample, _)) in run.delivered.iter().take(FAKE).enumerate() {
        let mut fake: RawMsg = *sample;
        fake.sample.seq = 1_000_000 + i as u32;
        raw.put(serde_json::to_vec(&fake).expect("json"))
            .await
            .expect("put raw");
    }
    let fake_contact = ContactMsg {
        seq: FAKE_SEQ,
        in_contact: true,
        force_n: 99.0,
        from_left_m: Some(0.0),
        ..ContactMsg::default()
    };
    contact
        .put(serde_json::to_vec(&fake_contact).expect("json"))
        .await
        .expect("put contact");
    // Give the intruder's samples time to arrive (or be refused) before the robot's.
    let seen = observer
        .samples_within(FAKE as u64, Duration::from_secs(2))
        .await;
    assert_eq!(
        seen.is_some(),
        !acl,
        "acl {acl}: the intruder's raw samples reached the estimator: {seen:?}"
    );

    let publisher = d.open_client(Role::RobotService, port).await;
    let feeder = Feeder::new(&publisher, ROBOT).await;
    feeder.wait_matched().await;
    let robot_samples = 300;
    feeder.publish(&run.delivered[..robot_samples], 20.0).await;
    let expected = robot_samples as u64 + if acl { 0 } else { FAKE as u64 };
    observer.wait_samples(expected).await;
    // Three more status periods: nothing else arrives. (A wall-clock bound on purpose: the claim
    // is that nothing more comes within this time.)
    tokio::time::sleep(Duration::from_millis(700)).await;
    let estimated = observer
        .seen
        .lock()
        .expect("lock")
        .status
        .as_ref()
        .map(|s| s.samples)
        .unwrap_or(0);
    let fake_contact_seen = observer.contacts().iter().any(|c| c.seq == FAKE_SEQ);

    // No consolidation: both answers share the key `cpe/r1/latest`, and the default
    // (latest per key) would keep either one of them, whichever came first.
    let replies = lab
        .get(keys::latest(&r1))
        .consolidation(ConsolidationMode::None)
        .timeout(Duration::from_secs(2))
        .await
        .expect("get latest");
    let (mut fake_latest_answers, mut real_latest_answers) = (0, 0);
    while let Ok(reply) = replies.recv_async().await {
        let sample = reply.result().expect("latest answers without error");
        let json: serde_json::Value =
            serde_json::from_slice(&sample.payload().to_bytes()).expect("latest is JSON");
        if json.get("fake").is_some() {
            fake_latest_answers += 1;
        } else {
            assert_eq!(json["robot"], ROBOT, "acl {acl}: {json}");
            real_latest_answers += 1;
        }
    }
    let tokens = lab
        .liveliness()
        .get(keys::alive_pattern(&r1.clone().into()))
        .timeout(Duration::from_secs(2))
        .await
        .expect("liveliness get");
    let mut fake_token_seen = false;
    while let Ok(reply) = tokens.recv_async().await {
        if let Ok(s) = reply.result() {
            fake_token_seen |= s.key_expr().as_str() == keys::alive(&r1, "fake");
        }
    }

    svc.stop().await;
    for s in [intruder, publisher, lab, router] {
        s.close().await.expect("close");
    }
    Leaks {
        estimated,
        robot_samples: robot_samples as u64,
        fake_contact_seen,
        fake_latest_answers,
        real_latest_answers,
        fake_token_seen,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lab_client_publishes_nothing_under_cpe() {
    let Some(d) = Deployment::make() else { return };
    // Control: the same router file with `access_control.enabled: false` lets everything in.
    let open = intrude(&d, false).await;
    eprintln!("ACL off: {open:?}");
    assert_eq!(open.estimated, open.robot_samples + 40, "{open:?}");
    assert!(open.fake_contact_seen, "{open:?}");
    assert_eq!(open.fake_latest_answers, 1, "{open:?}");
    assert_eq!(open.real_latest_answers, 1, "{open:?}");
    assert!(open.fake_token_seen, "{open:?}");

    let closed = intrude(&d, true).await;
    eprintln!("ACL on: {closed:?}");
    assert_eq!(
        closed.estimated, closed.robot_samples,
        "only the robot's samples are estimated: {closed:?}"
    );
    assert!(!closed.fake_contact_seen, "{closed:?}");
    assert_eq!(closed.fake_latest_answers, 0, "{closed:?}");
    assert_eq!(
        closed.real_latest_answers, 1,
        "the estimator answers: {closed:?}"
    );
    assert!(!closed.fake_token_seen, "{closed:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_pipeline_works_end_to_end_over_tls() {
    let Some(d) = Deployment::make() else { return };
    let Deployed {
        port,
        router,
        svc,
        lab,
        observer,
    } = deploy(&d, true).await;
    let r1 = robot(ROBOT);
    // The lean lab recording's stream goes through the ACL too: every sample, in batches.
    let batch_rows = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let rows = std::sync::Arc::clone(&batch_rows);
    let batches = lab
        .declare_subscriber(cpe_protocol::keys::Topic::ContactBatch.key(&r1))
        .callback(move |sample| {
            let codec = cpe_runtime::publish::codec_of(sample.encoding());
            let bytes = sample.payload().to_bytes();
            if let Ok(r) =
                cpe_protocol::decode::all(codec, cpe_protocol::keys::Topic::ContactBatch, &bytes)
            {
                rows.fetch_add(r.len() as u64, std::sync::atomic::Ordering::Relaxed);
            }
        })
        .await
        .expect("subscribe to batch/contact");
    // Declared before the feeder starts, as the observer's subscription is.
    let publisher = d.open_client(Role::RobotService, port).await;
    let feeder = Feeder::new(&publisher, ROBOT).await;
    feeder.wait_matched().await;

    let run = simulate("straight_paper", SEED);
    feeder.publish(&run.delivered, 20.0).await;
    let status = observer.wait_samples(run.delivered.len() as u64).await;
    // The last, partial batch goes out 100–200 ms after the samples stop.
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while batch_rows.load(std::sync::atomic::Ordering::Relaxed) < run.delivered.len() as u64
        && std::time::Instant::now() < deadline
    {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(
        batch_rows.load(std::sync::atomic::Ordering::Relaxed),
        run.delivered.len() as u64,
        "the lab receives every sample in batch/contact through the ACL"
    );
    batches.undeclare().await.expect("undeclare");
    assert_eq!(status.samples, run.delivered.len() as u64);
    assert_eq!(status.lost, run.gaps);
    assert_eq!(status.dropped.bad_payload + status.dropped.publish_error, 0);
    assert_converges(
        &run,
        &observer.contacts(),
        "straight_paper over TLS",
        TOLERANCE_M,
    );

    let answers =
        cpe_estimator::query::query_latest(&lab, &r1.clone().into(), Duration::from_secs(3))
            .await
            .expect("query latest");
    assert_eq!(answers.ok.len(), 1, "{answers:?}");
    let latest = &answers.ok[0].json;
    assert_eq!(latest["robot"], ROBOT, "{latest}");
    assert_eq!(
        latest["contact"]["seq"],
        run.delivered.last().expect("samples").0.sample.seq,
        "latest is the last sample: {latest}"
    );
    eprintln!(
        "over {}: {} samples estimated, {} contacts detected",
        tls_endpoint(port),
        status.samples,
        status.contacts
    );

    svc.stop().await;
    for s in [publisher, lab, router] {
        s.close().await.expect("close");
    }
}

/// The simulated robot (`commanded`, taking `cmd` from source `teleop` through the bridge's
/// gate) as a robot client; a lab client's session watching its truth; then `driver` (a client
/// with the shipped config of its role) holds the token `alive/teleop` and commands 0.3 m/s at
/// 20 Hz for 3 s, and puts a path on `cpe/r1/path`. The fastest true forward speed seen
/// meanwhile, m/s, and whether a robot client received the path.
async fn drive_as(d: &Deployment, acl: bool, driver: Role) -> (f64, bool) {
    let (router, port) = d.open_router(acl).await;
    let r1 = robot(ROBOT);
    let sim_stop = tokio_util::sync::CancellationToken::new();
    let sim = tokio::spawn(cpe_bridge::live::run(
        d.open_client(Role::RobotService, port).await,
        cpe_bridge::live::LiveSimOptions {
            commanders: vec!["teleop".into()],
            ..cpe_bridge::live::LiveSimOptions::new("commanded", SEED, r1.clone())
        },
        sim_stop.clone(),
    ));
    let lab = d.open_client(Role::Lab, port).await;
    let fastest = std::sync::Arc::new(std::sync::Mutex::new(None::<f64>));
    let _truth = {
        let fastest = std::sync::Arc::clone(&fastest);
        lab.declare_subscriber(keys::truth(&r1))
            .callback(move |s| {
                if let Ok(t) =
                    serde_json::from_slice::<cpe_protocol::msg::TruthMsg>(&s.payload().to_bytes())
                {
                    let mut f = fastest.lock().expect("fastest");
                    *f = Some(f.map_or(t.v_m_s, |v| v.max(t.v_m_s)));
                }
            })
            .await
            .expect("subscribe truth")
    };
    assert!(
        wait_for(Duration::from_secs(20), || *fastest
            .lock()
            .expect("fastest"))
        .await
        .is_some(),
        "acl {acl}: no truth reached the lab"
    );
    // A robot service (the pusher's place) listening for paths.
    let robot_side = d.open_client(Role::RobotService, port).await;
    let path_seen = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let _path_sub = {
        let seen = std::sync::Arc::clone(&path_seen);
        robot_side
            .declare_subscriber(keys::path(&r1))
            .callback(move |_| seen.store(true, std::sync::atomic::Ordering::SeqCst))
            .await
            .expect("subscribe path")
    };
    let session = d.open_client(driver, port).await;
    let _token = liveliness_token(&session, keys::alive(&r1, "teleop"))
        .await
        .expect("declare token");
    let cmd = json_publisher(&session, keys::cmd(&r1), CongestionControl::Block)
        .await
        .expect("declare cmd");
    let path = json_publisher(&session, keys::path(&r1), CongestionControl::Block)
        .await
        .expect("declare path");
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    for seq in 1..=60u64 {
        if seq % 20 == 1 {
            path.put(r#"{"points_m": [[0.5, 0.0], [2.0, 0.0]]}"#)
                .await
                .expect("put path");
        }
        tick.tick().await;
        let msg = cpe_protocol::command::CmdMsg {
            seq,
            v_m_s: 0.3,
            omega_rad_s: 0.0,
            source: Some("teleop".into()),
        };
        cmd.put(serde_json::to_vec(&msg).expect("json"))
            .await
            .expect("put cmd");
    }
    let v = fastest.lock().expect("fastest").unwrap_or(0.0);
    sim_stop.cancel();
    let _ = tokio::time::timeout(Duration::from_secs(10), sim).await;
    for s in [session, robot_side, lab, router] {
        s.close().await.expect("close");
    }
    (v, path_seen.load(std::sync::atomic::Ordering::SeqCst))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_a_commander_drives_the_robot() {
    let Some(d) = Deployment::make() else { return };
    let (lab_open, lab_open_path) = drive_as(&d, false, Role::Lab).await;
    let (lab, lab_path) = drive_as(&d, true, Role::Lab).await;
    let (commander, commander_path) = drive_as(&d, true, Role::Commander).await;
    eprintln!(
        "fastest true speed: lab, ACL off {lab_open:.3} m/s; lab {lab:.3} m/s; commander {commander:.3} m/s; \
         path received: {lab_open_path} / {lab_path} / {commander_path}"
    );
    assert!(
        lab_open_path,
        "control: with the ACL off the lab's path arrives"
    );
    assert!(!lab_path, "a lab client's path reached the robot");
    assert!(commander_path, "the commander's path reaches the robot");
    assert!(
        lab_open > 0.25,
        "control: with the ACL off the lab's commands drive the robot ({lab_open:.3} m/s)"
    );
    assert!(
        lab < 0.005,
        "a lab client's commands moved the robot: {lab:.3} m/s"
    );
    assert!(
        commander > 0.25,
        "the commander's commands drive the robot: {commander:.3} m/s"
    );
}
