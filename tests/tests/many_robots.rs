//! Many robots in one estimator process, with no cross-talk between them.
//!
//! Five simulated robots (different scenarios, contact positions and seeds) publish at the same
//! time into one `service::run`. Each robot's `contact` must converge to its own truth and carry
//! exactly its own samples (the seq sequence on `cpe/<robot>/contact` equals the one published on
//! `cpe/<robot>/raw`), each `status` names its robot, and `cpe/*/latest` answers once per robot.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use cpe_bridge::msg::{keys, ContactMsg, RawMsg, TruthMsg, ENCODING_JSON};
use cpe_bridge::sim::Simulator;
use cpe_estimator::config::RobotConfig;
use cpe_estimator::service::{self, EstimatorStatus, ServiceOptions};
use cpe_tests::net::{free_port, open_peer, wait_for};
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

const ROBOTS: [(&str, &str, u64); 5] = [
    ("r1", "straight_paper", 11),
    ("r2", "straight_left", 12),
    ("r3", "straight_right", 13),
    ("r4", "straight_center", 14),
    ("r5", "heavy", 15),
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn five_robots_each_converge_to_their_own_truth_without_cross_talk() {
    let port = free_port();
    let est_session = open_peer(Some(port), &[]).await;
    let robots: Vec<RobotConfig> = ROBOTS
        .iter()
        .map(|(id, scenario, _)| config(scenario, id))
        .collect();
    let cancel = CancellationToken::new();
    let task = tokio::spawn(service::run(
        est_session.clone(),
        robots,
        ServiceOptions::default(),
        cancel.clone(),
    ));

    let client = open_peer(None, &[port]).await;
    let publisher = open_peer(None, &[port]).await;
    // Every contact message under cpe/*/contact, with the key it came on.
    let all: Arc<Mutex<Vec<(String, ContactMsg)>>> = Arc::default();
    let all_in = Arc::clone(&all);
    let _all_sub = client
        .declare_subscriber("cpe/*/contact")
        .callback(move |sample| {
            let c: ContactMsg =
                serde_json::from_slice(&sample.payload().to_bytes()).expect("contact JSON");
            all_in
                .lock()
                .expect("lock")
                .push((sample.key_expr().to_string(), c));
        })
        .await
        .expect("wildcard subscriber");
    let mut observers = Vec::new();
    let mut feeders = Vec::new();
    let mut runs = Vec::new();
    for (id, scenario, seed) in ROBOTS {
        observers.push(Observer::new(&client, id).await);
        Observer::wait_alive(&client, id).await;
        let feeder = Feeder::new(&publisher, id).await;
        feeder.wait_matched().await;
        feeders.push(Arc::new(feeder));
        runs.push(Arc::new(simulate(scenario, seed)));
    }

    let mut pubs = Vec::new();
    for (feeder, run) in feeders.iter().zip(&runs) {
        let (feeder, run) = (Arc::clone(feeder), Arc::clone(run));
        pubs.push(tokio::spawn(async move {
            feeder.publish(&run.delivered, 10.0).await
        }));
    }
    for p in pubs {
        p.await.expect("publisher task");
    }

    for (((id, scenario, _), observer), run) in ROBOTS.iter().zip(&observers).zip(&runs) {
        let status = observer.wait_samples(run.delivered.len() as u64).await;
        assert_eq!(&status.robot, id);
        assert_eq!(
            status.samples,
            run.delivered.len() as u64,
            "{id}: its own sample count"
        );
        assert_eq!(status.lost, run.gaps, "{id}: its own seq gaps");
        let contacts = observer.contacts();
        let got: Vec<u32> = contacts.iter().map(|c| c.seq as u32).collect();
        let sent: Vec<u32> = run.delivered.iter().map(|(raw, _)| raw.seq).collect();
        assert!(
            got == sent,
            "{id}: cpe/{id}/contact carries exactly the seqs published on cpe/{id}/raw"
        );
        assert_converges(run, &contacts, &format!("{id} ({scenario})"));
    }

    // The wildcard subscriber saw each robot's messages on that robot's key only.
    let all = all.lock().expect("lock").clone();
    let total: usize = runs.iter().map(|r| r.delivered.len()).sum();
    assert_eq!(
        all.len(),
        total,
        "cpe/*/contact: one message per sample over all robots"
    );
    for ((id, _, _), run) in ROBOTS.iter().zip(&runs) {
        let key = keys::contact(id);
        let n = all.iter().filter(|(k, _)| *k == key).count();
        assert_eq!(n, run.delivered.len(), "{key}");
    }

    let answers = cpe_estimator::query::query_latest(&client, "*", Duration::from_secs(3))
        .await
        .expect("query");
    assert_eq!(
        answers.ok.len(),
        ROBOTS.len(),
        "cpe/*/latest answers once per robot: {answers:?}"
    );
    for (((id, _, _), run), answer) in ROBOTS.iter().zip(&runs).zip(&answers.ok) {
        assert_eq!(answer.key, keys::latest(id));
        assert_eq!(answer.json["robot"], *id);
        let last = run.delivered.last().expect("samples").0.seq;
        assert_eq!(
            answer.json["contact"]["seq"].as_u64().map(|s| s as u32),
            Some(last),
            "{id}: its own newest sample"
        );
    }

    cancel.cancel();
    tokio::time::timeout(Duration::from_secs(10), task)
        .await
        .expect("service drains")
        .expect("service task")
        .expect("service ran without error");
    for s in [est_session, client, publisher] {
        s.close().await.expect("close");
    }
}
