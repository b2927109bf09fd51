//! Helpers for the estimator-service tests over loopback Zenoh.
//!
//! A simulated run ([`simulate`]) is published by a [`Feeder`] into an estimator started with
//! [`start_service`]; an [`Observer`] in another session collects what comes out, and
//! [`assert_converges`] scores the contact estimates against the simulator's truth.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use cpe_estimator::service::{self, ServiceOptions};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::keys;
use cpe_protocol::msg::{ContactMsg, RawMsg, TruthMsg};
use cpe_protocol::status::{EstimatorStatus, StatusMsg};
use cpe_runtime::publish::json_publisher;
use cpe_sim::Simulator;
use tokio_util::sync::CancellationToken;
use zenoh::qos::CongestionControl;

use crate::net::{open_peer, port_of, robot as id, wait_for};

/// One simulated run: the delivered samples with their truth, and the true contacts.
pub struct Run {
    /// The samples that arrived, each with the simulator's truth for its period.
    pub delivered: Vec<(RawMsg, TruthMsg)>,
    /// Periods whose sample never arrived (lost or corrupted), between the first and last delivered.
    pub gaps: u64,
    /// `(start_seq, end_seq, from_left_m)` of each true contact.
    pub contacts: Vec<(u32, u32, f64)>,
}

/// Run scenario `name` with `seed` through the simulator to the end.
pub fn simulate(name: &str, seed: u64) -> Run {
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
                delivered.push((RawMsg::new(&s, cpe_runtime::io::unix_ns_now()), out.truth));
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

/// The nominal config of scenario `name` (simulated with `seed`) for robot `robot`.
pub fn config(name: &str, robot: &str, seed: u64) -> RobotConfig {
    Simulator::new(name, seed)
        .expect("scenario exists")
        .nominal_config(id(robot))
}

/// Publishes raw samples and truth for one robot, paced at `speed`× real time in 5 ms batches.
pub struct Feeder {
    raw: zenoh::pubsub::Publisher<'static>,
    truth: zenoh::pubsub::Publisher<'static>,
}

impl Feeder {
    /// Declare the `raw` and `truth` publishers of `robot` on `session`.
    pub async fn new(session: &zenoh::Session, robot: &str) -> Self {
        let robot = id(robot);
        let decl = |key: String| json_publisher(session, key, CongestionControl::Block);
        Self {
            raw: decl(keys::raw(&robot)).await.expect("raw publisher"),
            truth: decl(keys::truth(&robot)).await.expect("truth publisher"),
        }
    }

    /// Wait until the estimator's raw subscriber is reachable.
    pub async fn wait_matched(&self) {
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

    /// Publish `samples` (raw, then truth, for each) at `speed`× real time.
    pub async fn publish(&self, samples: &[(RawMsg, TruthMsg)], speed: f64) {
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
pub struct Seen {
    /// Every `contact` message, in arrival order.
    pub contacts: Vec<ContactMsg>,
    /// The newest `status` message.
    pub status: Option<EstimatorStatus>,
}

/// Subscribes to one robot's `contact` and `status` and collects them into [`Seen`].
pub struct Observer {
    /// What has been seen so far.
    pub seen: Arc<Mutex<Seen>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Observer {
    /// Subscribe to `robot`'s `contact` and `status` on `session`.
    pub async fn new(session: &zenoh::Session, robot: &str) -> Self {
        let robot = id(robot);
        let seen = Arc::new(Mutex::new(Seen::default()));
        let s1 = Arc::clone(&seen);
        let contact = session
            .declare_subscriber(keys::contact(&robot))
            .callback(move |sample| {
                let c: ContactMsg = serde_json::from_slice(&sample.payload().to_bytes())
                    .expect("contact is JSON ContactMsg");
                s1.lock().expect("lock").contacts.push(c);
            })
            .await
            .expect("contact subscriber");
        let s2 = Arc::clone(&seen);
        let status = session
            .declare_subscriber(keys::status(&robot))
            .callback(move |sample| {
                let st: StatusMsg =
                    serde_json::from_slice(&sample.payload().to_bytes()).expect("status is JSON");
                if let StatusMsg::Estimator(st) = st {
                    s2.lock().expect("lock").status = Some(st);
                }
            })
            .await
            .expect("status subscriber");
        Self {
            seen,
            _subs: vec![contact, status],
        }
    }

    /// Wait until the estimator's status has reached this observer: then its subscriptions
    /// (declared before, on the same session) have reached the estimator too.
    pub async fn wait_ready(&self) {
        let seen = Arc::clone(&self.seen);
        wait_for(Duration::from_secs(10), || {
            seen.lock().expect("lock").status.clone()
        })
        .await
        .expect("no status from the estimator within 10 s");
    }

    /// Wait until status reports `samples` estimated (and as many contacts have arrived), and
    /// return it.
    pub async fn wait_samples(&self, samples: u64) -> EstimatorStatus {
        let got = self.samples_within(samples, Duration::from_secs(15)).await;
        let s = self.seen.lock().expect("lock");
        got.unwrap_or_else(|| {
            panic!(
                "status never reached {samples} samples: last {:?}, {} contacts",
                s.status,
                s.contacts.len()
            )
        })
    }

    /// The status once it reports `samples` estimated and as many contacts have arrived, or
    /// `None` if that does not happen within `timeout`.
    pub async fn samples_within(&self, samples: u64, timeout: Duration) -> Option<EstimatorStatus> {
        let seen = Arc::clone(&self.seen);
        wait_for(timeout, || {
            let s = seen.lock().expect("lock");
            s.status
                .clone()
                .filter(|st| st.samples >= samples && s.contacts.len() as u64 >= samples)
        })
        .await
    }

    /// A copy of every contact message seen so far.
    pub fn contacts(&self) -> Vec<ContactMsg> {
        self.seen.lock().expect("lock").contacts.clone()
    }
}

/// Pair each contact message with the sample it came from (same order: nothing is lost or
/// reordered) and check convergence to the true position in the second half of each contact:
/// the median error of `from_left_m` there must be at most `tolerance_m`.
pub fn assert_converges(run: &Run, contacts: &[ContactMsg], label: &str, tolerance_m: f64) {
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
            if raw.sample.seq < settled_from || raw.sample.seq > end.saturating_sub(100) {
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
            median <= tolerance_m,
            "{label}: contact at {true_m:.3} m: median error {:.1} mm > {:.0} mm ({flagged}/{} flagged in contact)",
            median * 1e3,
            tolerance_m * 1e3,
            errors.len()
        );
    }
    // Before the first contact, nothing is flagged.
    let first = run.contacts[0].0;
    let early_flags = run
        .delivered
        .iter()
        .zip(contacts)
        .filter(|((raw, _), c)| raw.sample.seq + 300 < first && c.in_contact)
        .count();
    assert_eq!(
        early_flags, 0,
        "{label}: contact flagged before the object was touched"
    );
}

/// An estimator service (`service::run`) running in this process on its own session.
pub struct Service {
    cancel: CancellationToken,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
    session: zenoh::Session,
}

/// Start the estimator for `robots`, with default options, on a loopback peer session that
/// listens on a port the OS picks ([`Service::port`]) and connects to `connect`.
pub async fn start_service(connect: &[u16], robots: Vec<RobotConfig>) -> Service {
    start_service_on(open_peer(connect).await, robots)
}

/// Start the estimator for `robots`, with default options, on `session` (any mode, any
/// transport: the secure deployment's tests give it a TLS client session).
pub fn start_service_on(session: zenoh::Session, robots: Vec<RobotConfig>) -> Service {
    start_service_with(
        session,
        robots,
        ServiceOptions {
            // Observers wait for a first status before they trust their subscriptions.
            status_interval: Duration::from_millis(200),
            ..ServiceOptions::default()
        },
    )
}

/// Start the estimator for `robots` with `opts` on `session`.
pub fn start_service_with(
    session: zenoh::Session,
    robots: Vec<RobotConfig>,
    opts: ServiceOptions,
) -> Service {
    let cancel = CancellationToken::new();
    let task = tokio::spawn(service::run(session.clone(), robots, opts, cancel.clone()));
    Service {
        cancel,
        task,
        session,
    }
}

impl Service {
    /// The TCP port the service's session listens on (for the other sessions to connect to).
    pub async fn port(&self) -> u16 {
        port_of(&self.session).await
    }

    /// Cancel the service, check that it drains without error within 10 s, and close its session.
    pub async fn stop(self) {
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
