//! The estimator service end to end over Zenoh on loopback.
//!
//! A synthetic publisher (the simulator, `straight_paper`, paced at 20× real time) puts
//! `cpe/r1/raw` and `cpe/r1/truth`; `cpe_estimator::service::run` estimates; a subscriber in
//! another session checks that `contact` converges to the simulator's truth, that `latest`
//! answers with all three parts, that seq gaps are counted as lost, and that a restart of the
//! publisher (seq from 0 again) or of the estimator is survived.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use cpe_bridge::msg::{keys, ContactMsg, RawMsg, TruthMsg, ENCODING_JSON};
use cpe_bridge::net::{Mode, ZenohArgs};
use cpe_bridge::sim::Simulator;
use cpe_estimator::config::RobotConfig;
use cpe_estimator::service::{self, EstimatorStatus, ServiceOptions};
use cpe_tests::net::{free_port, open_peer, peer_args, wait_for};
use tokio_util::sync::CancellationToken;
use zenoh::qos::CongestionControl;

const SEED: u64 = 7;
/// Allowed median error of `from_left_m` once the contact has settled, m.
const TOLERANCE_M: f64 = 0.015;

/// One simulated run: the delivered samples with their truth, and the true contacts.
struct Run {
    delivered: Vec<(RawMsg, TruthMsg)>,
    /// Periods whose sample never arrived (lost or corrupted), between the first and last delivered.
    gaps: u64,
    /// `(start_seq, end_seq, from_left_m)` of each true contact.
    contacts: Vec<(u32, u32, f64)>,
}

fn simulate(name: &str, seed: u64) -> Run {
    let mut sim = Simulator::new(name, seed).expect("scenario exists");
    let mut delivered = Vec::new();
    let mut gaps = 0;
    let mut pending_gap = 0;
    while let Some(out) = sim.next_sample() {
        match out.sample {
            Some(s) => {
                if !delivered.is_empty() {
                    gaps += pending_gap;
                }
                pending_gap = 0;
                delivered.push((RawMsg::new(&s, cpe_bridge::msg::unix_ns_now()), out.truth));
            }
            None => pending_gap += 1,
        }
    }
    let contacts = sim
        .summary()
        .contacts
        .iter()
        .map(|c| (c.start_seq, c.end_seq, c.from_left_m))
        .collect();
    Run {
        delivered,
        gaps,
        contacts,
    }
}

fn config(name: &str, robot: &str) -> RobotConfig {
    let sim = Simulator::new(name, SEED).expect("scenario exists");
    RobotConfig::from_toml_str(&sim.nominal_config_toml(robot)).expect("nominal config is valid")
}

/// Publishes raw samples and truth for one robot, paced at `speed`× real time in 5 ms batches.
struct Feeder {
    raw: zenoh::pubsub::Publisher<'static>,
    truth: zenoh::pubsub::Publisher<'static>,
}

impl Feeder {
    async fn new(session: &zenoh::Session, robot: &str) -> Self {
        let decl = |key: String| {
            session
                .declare_publisher(key)
                .encoding(zenoh::bytes::Encoding::from(ENCODING_JSON))
                .congestion_control(CongestionControl::Block)
        };
        Self {
            raw: decl(keys::raw(robot)).await.expect("raw publisher"),
            truth: decl(keys::truth(robot)).await.expect("truth publisher"),
        }
    }

    /// Wait until the estimator's raw subscriber is reachable.
    async fn wait_matched(&self) {
        for _ in 0..500 {
            if self
                .raw
                .matching_status()
                .await
                .map(|m| m.matching())
                .unwrap_or(false)
            {
                return;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        panic!(
            "no estimator subscribed to {} within 5 s",
            self.raw.key_expr()
        );
    }

    async fn publish(&self, samples: &[(RawMsg, TruthMsg)], speed: f64) {
        let per_batch = ((5.0 * speed).round() as usize).max(1);
        let mut tick = tokio::time::interval(Duration::from_millis(5));
        for batch in samples.chunks(per_batch) {
            tick.tick().await;
            for (raw, truth) in batch {
                let raw_json = serde_json::to_vec(raw).expect("encode raw");
                self.raw.put(raw_json).await.expect("put raw");
                let truth_json = serde_json::to_vec(truth).expect("encode truth");
                self.truth.put(truth_json).await.expect("put truth");
            }
        }
    }
}

/// Everything the observer session sees of one robot.
#[derive(Default)]
struct Seen {
    contacts: Vec<ContactMsg>,
    status: Option<EstimatorStatus>,
}

struct Observer {
    seen: Arc<Mutex<Seen>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Observer {
    async fn new(session: &zenoh::Session, robot: &str) -> Self {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let s1 = Arc::clone(&seen);
        let contact = session
            .declare_subscriber(keys::contact(robot))
            .callback(move |sample| {
                let c: ContactMsg = serde_json::from_slice(&sample.payload().to_bytes())
                    .expect("contact is JSON ContactMsg");
                s1.lock().expect("lock").contacts.push(c);
            })
            .await
            .expect("contact subscriber");
        let s2 = Arc::clone(&seen);
        let status = session
            .declare_subscriber(keys::status(robot))
            .callback(move |sample| {
                let st: EstimatorStatus =
                    serde_json::from_slice(&sample.payload().to_bytes()).expect("status is JSON");
                s2.lock().expect("lock").status = Some(st);
            })
            .await
            .expect("status subscriber");
        Self {
            seen,
            _subs: vec![contact, status],
        }
    }

    /// Wait until the estimator's liveliness token is visible (the sessions are connected).
    async fn wait_alive(session: &zenoh::Session, robot: &str) {
        for _ in 0..500 {
            let replies = session
                .liveliness()
                .get(keys::alive(robot, "estimator"))
                .await
                .expect("liveliness get");
            if replies.recv_async().await.is_ok() {
                // Give our own subscriptions a moment to reach the estimator too.
                tokio::time::sleep(Duration::from_millis(300)).await;
                return;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        panic!("estimator liveliness token for {robot} not seen within 5 s");
    }

    /// Wait until status reports `samples` estimated, and return it.
    async fn wait_samples(&self, samples: u64) -> EstimatorStatus {
        let seen = Arc::clone(&self.seen);
        let got = wait_for(Duration::from_secs(15), || {
            let s = seen.lock().expect("lock");
            s.status
                .clone()
                .filter(|st| st.samples >= samples && s.contacts.len() as u64 >= samples)
        })
        .await;
        let s = self.seen.lock().expect("lock");
        got.unwrap_or_else(|| {
            panic!(
                "status never reached {samples} samples: last {:?}, {} contacts",
                s.status,
                s.contacts.len()
            )
        })
    }

    fn contacts(&self) -> Vec<ContactMsg> {
        self.seen.lock().expect("lock").contacts.clone()
    }
}

/// Pair each contact message with the sample it came from (same order: nothing is lost or
/// reordered) and check convergence to the true position in the second half of each contact.
fn assert_converges(run: &Run, contacts: &[ContactMsg], label: &str) {
    assert_eq!(
        contacts.len(),
        run.delivered.len(),
        "{label}: one contact message per sample"
    );
    assert!(
        !run.contacts.is_empty(),
        "{label}: the scenario has a contact"
    );
    for &(start, end, true_m) in &run.contacts {
        let settled_from = start + (end - start) / 2;
        let mut errors: Vec<f64> = Vec::new();
        let mut flagged = 0usize;
        for ((raw, _), c) in run.delivered.iter().zip(contacts) {
            if raw.seq < settled_from || raw.seq > end.saturating_sub(100) {
                continue;
            }
            if c.in_contact {
                flagged += 1;
                if let Some(m) = c.from_left_m {
                    errors.push((m - true_m).abs());
                }
            } else {
                errors.push(f64::INFINITY);
            }
        }
        assert!(
            errors.len() > 500,
            "{label}: too few settled samples ({})",
            errors.len()
        );
        errors.sort_by(f64::total_cmp);
        let median = errors[errors.len() / 2];
        assert!(
            median <= TOLERANCE_M,
            "{label}: contact at {true_m:.3} m: median error {:.1} mm > {:.0} mm ({flagged}/{} flagged in contact)",
            median * 1e3,
            TOLERANCE_M * 1e3,
            errors.len()
        );
    }
    // Before the first contact, nothing is flagged.
    let first = run.contacts[0].0;
    let early_flags = run
        .delivered
        .iter()
        .zip(contacts)
        .filter(|((raw, _), c)| raw.seq + 300 < first && c.in_contact)
        .count();
    assert_eq!(
        early_flags, 0,
        "{label}: contact flagged before the object was touched"
    );
}

struct Service {
    cancel: CancellationToken,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
    session: zenoh::Session,
}

async fn start_service(listen: Option<u16>, connect: &[u16], robots: Vec<RobotConfig>) -> Service {
    let session = peer_args(listen, connect)
        .open()
        .await
        .expect("estimator session");
    let cancel = CancellationToken::new();
    let task = tokio::spawn(service::run(
        session.clone(),
        robots,
        ServiceOptions::default(),
        cancel.clone(),
    ));
    Service {
        cancel,
        task,
        session,
    }
}

impl Service {
    async fn stop(self) {
        self.cancel.cancel();
        let result = tokio::time::timeout(Duration::from_secs(10), self.task)
            .await
            .expect("service drains within 10 s");
        result
            .expect("service task")
            .expect("service ran without error");
        self.session.close().await.expect("close estimator session");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn contact_converges_and_latest_has_all_parts() {
    let port = free_port();
    let svc = start_service(Some(port), &[], vec![config("straight_paper", "r1")]).await;
    let publisher = open_peer(None, &[port]).await;
    let client = open_peer(None, &[port]).await;
    let observer = Observer::new(&client, "r1").await;
    Observer::wait_alive(&client, "r1").await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;

    let run = simulate("straight_paper", SEED);
    feeder.publish(&run.delivered, 20.0).await;
    let status = observer.wait_samples(run.delivered.len() as u64).await;
    assert_eq!(status.samples, run.delivered.len() as u64);
    assert_eq!(
        status.lost, run.gaps,
        "status.lost counts the simulator's own seq gaps"
    );
    assert_eq!(status.dropped.bad_payload + status.dropped.publish_error, 0);
    assert_eq!(status.service, "estimator");
    assert!(status.contacts >= 1, "a contact was detected: {status:?}");
    assert_converges(&run, &observer.contacts(), "straight_paper");

    let answers = cpe_estimator::query::query_latest(&client, "r1", Duration::from_secs(3))
        .await
        .expect("query");
    assert_eq!(answers.ok.len(), 1, "one answer for r1: {answers:?}");
    assert_eq!(answers.ok[0].key, "cpe/r1/latest");
    let latest = &answers.ok[0].json;
    for wheel in ["left", "right"] {
        for field in ["command_nm", "disturbance_nm", "reaction_nm"] {
            assert!(
                latest["torque"][wheel][field].is_number(),
                "torque.{wheel}.{field} in {latest}"
            );
        }
    }
    for field in [
        "t_s",
        "seq",
        "x_m",
        "y_m",
        "heading_rad",
        "v_m_s",
        "omega_rad_s",
    ] {
        assert!(
            latest["pose"][field].is_number(),
            "pose.{field} in {latest}"
        );
    }
    for field in ["t_s", "seq", "force_n"] {
        assert!(
            latest["contact"][field].is_number(),
            "contact.{field} in {latest}"
        );
    }
    assert!(latest["contact"]["in_contact"].is_boolean());
    let last_seq = run.delivered.last().expect("samples").0.seq;
    assert_eq!(
        latest["contact"]["seq"].as_u64().map(|s| s as u32),
        Some(last_seq),
        "latest is the newest sample"
    );

    svc.stop().await;
    publisher.close().await.expect("close");
    client.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn seq_gaps_are_counted_and_the_estimate_recovers() {
    let port = free_port();
    let svc = start_service(Some(port), &[], vec![config("straight_paper", "r1")]).await;
    let publisher = open_peer(None, &[port]).await;
    let client = open_peer(None, &[port]).await;
    let observer = Observer::new(&client, "r1").await;
    Observer::wait_alive(&client, "r1").await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;

    let mut run = simulate("straight_paper", SEED);
    let (start, end, _) = run.contacts[0];
    // Cut three holes: before the contact, right after its onset, and in its middle.
    let holes = [
        (1500u32, 1540u32),
        (start + 200, start + 300),
        (start + (end - start) / 3, start + (end - start) / 3 + 25),
    ];
    let before = run.delivered.len();
    run.delivered
        .retain(|(raw, _)| !holes.iter().any(|&(a, b)| raw.seq >= a && raw.seq < b));
    let cut = (before - run.delivered.len()) as u64;
    assert!(cut >= 150, "the test removed samples ({cut})");

    feeder.publish(&run.delivered, 20.0).await;
    let status = observer.wait_samples(run.delivered.len() as u64).await;
    assert_eq!(
        status.lost,
        run.gaps + cut,
        "every missing seq is counted as lost"
    );
    assert_converges(&run, &observer.contacts(), "straight_paper with holes");

    svc.stop().await;
    publisher.close().await.expect("close");
    client.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn publisher_restart_and_estimator_restart_are_survived() {
    // A router in the middle, as in a lab: the estimator, the bridges and the observer all
    // connect to it, so each of them can come and go.
    let port = free_port();
    let hub_args = ZenohArgs {
        mode: Some(Mode::Router),
        ..peer_args(Some(port), &[])
    };
    let client = hub_args.open().await.expect("router session");
    let svc = start_service(None, &[port], vec![config("straight_paper", "r1")]).await;
    let observer = Observer::new(&client, "r1").await;
    Observer::wait_alive(&client, "r1").await;

    // First bridge: publishes the first 7 s (into the contact), then goes away.
    let run = simulate("straight_paper", SEED);
    let first_part: Vec<_> = run
        .delivered
        .iter()
        .filter(|(raw, _)| raw.seq < 7000)
        .copied()
        .collect();
    {
        let publisher = open_peer(None, &[port]).await;
        let feeder = Feeder::new(&publisher, "r1").await;
        feeder.wait_matched().await;
        feeder.publish(&first_part, 20.0).await;
        observer.wait_samples(first_part.len() as u64).await;
        publisher.close().await.expect("close first publisher");
    }
    let before_restart = observer.contacts().len();

    // Second bridge: the robot was rebooted, so seq and t_us start from 0 again.
    let publisher = open_peer(None, &[port]).await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;
    feeder.publish(&run.delivered, 20.0).await;
    let total = (first_part.len() + run.delivered.len()) as u64;
    let status = observer.wait_samples(total).await;
    assert!(
        status.resets >= 1,
        "the restart of the stream was noticed: {status:?}"
    );
    assert!(
        status.lost <= 2 * run.gaps + 10,
        "a restart is not counted as billions of lost samples: lost {} (sim gaps {} per run)",
        status.lost,
        run.gaps
    );
    let after: Vec<ContactMsg> = observer.contacts()[before_restart..].to_vec();
    assert_converges(&run, &after, "after the bridge restart");

    // The estimator restarts: a new process (session) on the same robot, same publisher.
    svc.stop().await;
    let svc2 = start_service(None, &[port], vec![config("straight_paper", "r1")]).await;
    let observer2 = Observer::new(&client, "r1").await;
    Observer::wait_alive(&client, "r1").await;
    feeder.wait_matched().await;
    feeder.publish(&run.delivered, 20.0).await;
    observer2.wait_samples(run.delivered.len() as u64).await;
    assert_converges(&run, &observer2.contacts(), "after the estimator restart");

    svc2.stop().await;
    publisher.close().await.expect("close");
    client.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn decimated_outputs_still_carry_every_contact_change_and_latest_is_newest() {
    let port = free_port();
    let cfg = config("straight_paper", "r1");
    let opts = ServiceOptions {
        decimation: service::Decimation {
            torque: 100,
            pose: 1,
            contact: 10,
        },
        ..ServiceOptions::default()
    };
    let session = peer_args(Some(port), &[])
        .open()
        .await
        .expect("estimator session");
    let cancel = CancellationToken::new();
    let task = tokio::spawn(service::run(
        session.clone(),
        vec![cfg.clone()],
        opts,
        cancel.clone(),
    ));
    let publisher = open_peer(None, &[port]).await;
    let client = open_peer(None, &[port]).await;
    let observer = Observer::new(&client, "r1").await;
    let torques = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let t = Arc::clone(&torques);
    let _torque_sub = client
        .declare_subscriber(keys::torque("r1"))
        .callback(move |_| {
            t.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .await
        .expect("torque subscriber");
    Observer::wait_alive(&client, "r1").await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;

    let run = simulate("straight_paper", SEED);
    let n = run.delivered.len() as u64;
    // The same core, undecimated, in-process: where does in_contact change?
    let mut core = cpe_estimator::core::Estimator::new(
        &cfg,
        service::pipeline_for(&cfg, &ServiceOptions::default()).expect("pipeline"),
    );
    let mut changes = Vec::new();
    let mut state = false;
    for (raw, _) in &run.delivered {
        let out = core.step(&raw.sample());
        if out.contact.in_contact != state {
            state = out.contact.in_contact;
            changes.push((raw.seq, state));
        }
    }
    assert!(
        changes.len() >= 2,
        "the scenario makes and breaks contact: {changes:?}"
    );

    feeder.publish(&run.delivered, 20.0).await;
    let seen = Arc::clone(&observer.seen);
    let status = wait_for(Duration::from_secs(15), || {
        seen.lock()
            .expect("lock")
            .status
            .clone()
            .filter(|s| s.samples >= n && s.published.contact > 0)
    })
    .await
    .expect("status reaches every sample");
    assert_eq!(
        status.published.torque,
        n.div_ceil(100),
        "every 100th torque"
    );
    assert_eq!(status.published.pose, n, "pose not decimated");
    let contacts = wait_for(Duration::from_secs(5), || {
        let c = observer.contacts();
        (c.len() as u64 >= status.published.contact).then_some(c)
    })
    .await
    .expect("all published contacts arrive");
    assert_eq!(contacts.len() as u64, status.published.contact);
    assert!(
        contacts.len() as u64 >= n / 10
            && (contacts.len() as u64) <= n / 10 + 1 + changes.len() as u64,
        "every 10th contact plus the changes: {} of {n} samples, {} changes",
        contacts.len(),
        changes.len()
    );
    for (seq, state) in &changes {
        assert!(
            contacts
                .iter()
                .any(|c| c.seq as u32 == *seq && c.in_contact == *state),
            "the change to in_contact={state} at seq {seq} was published"
        );
    }
    wait_for(Duration::from_secs(2), || {
        let t = torques.load(std::sync::atomic::Ordering::Relaxed);
        (t == n.div_ceil(100)).then_some(())
    })
    .await
    .expect("every published torque arrives");
    let answers = cpe_estimator::query::query_latest(&client, "r1", Duration::from_secs(3))
        .await
        .expect("query");
    let last = run.delivered.last().expect("samples").0.seq;
    assert_eq!(
        answers.ok[0].json["torque"]["seq"]
            .as_u64()
            .map(|s| s as u32),
        Some(last),
        "latest torque is the newest even when decimated"
    );

    cancel.cancel();
    tokio::time::timeout(Duration::from_secs(10), task)
        .await
        .expect("drains")
        .expect("task")
        .expect("service ran");
    for s in [session, publisher, client] {
        s.close().await.expect("close");
    }
}
