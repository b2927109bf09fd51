//! Many robots in one estimator process, with no cross-talk between them.
//!
//! Five simulated robots (different scenarios, contact positions and seeds) publish at the same
//! time into one `service::run`. Each robot's `contact` must converge to its own truth and carry
//! exactly its own samples (the seq sequence on `cpe/<robot>/contact` equals the one published on
//! `cpe/<robot>/raw`), each `status` names its robot, and `cpe/*/latest` answers once per robot.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use cpe_protocol::config::RobotConfig;
use cpe_protocol::keys;
use cpe_protocol::msg::ContactMsg;
use cpe_tests::net::{open_peer, robot};
use cpe_tests::service::{assert_converges, config, simulate, start_service, Feeder, Observer};

const SEED: u64 = 7;
/// Allowed median error of `from_left_m` once the contact has settled, m.
const TOLERANCE_M: f64 = 0.015;

const ROBOTS: [(&str, &str, u64); 5] = [
    ("r1", "straight_paper", 11),
    ("r2", "straight_left", 12),
    ("r3", "straight_right", 13),
    ("r4", "straight_center", 14),
    ("r5", "heavy", 15),
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn five_robots_each_converge_to_their_own_truth_without_cross_talk() {
    let robots: Vec<RobotConfig> = ROBOTS
        .iter()
        .map(|(id, scenario, _)| config(scenario, id, SEED))
        .collect();
    let svc = start_service(&[], robots).await;
    let port = svc.port().await;

    let client = open_peer(&[port]).await;
    let publisher = open_peer(&[port]).await;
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
        let observer = Observer::new(&client, id).await;
        observer.wait_ready().await;
        observers.push(observer);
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
        let sent: Vec<u32> = run
            .delivered
            .iter()
            .map(|(raw, _)| raw.sample.seq)
            .collect();
        assert!(
            got == sent,
            "{id}: cpe/{id}/contact carries exactly the seqs published on cpe/{id}/raw"
        );
        assert_converges(run, &contacts, &format!("{id} ({scenario})"), TOLERANCE_M);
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
        let key = keys::contact(&robot(id));
        let n = all.iter().filter(|(k, _)| *k == key).count();
        assert_eq!(n, run.delivered.len(), "{key}");
    }

    let answers = cpe_estimator::query::query_latest(
        &client,
        &cpe_protocol::RobotPattern::All,
        Duration::from_secs(3),
    )
    .await
    .expect("query");
    assert_eq!(
        answers.ok.len(),
        ROBOTS.len(),
        "cpe/*/latest answers once per robot: {answers:?}"
    );
    for (((id, _, _), run), answer) in ROBOTS.iter().zip(&runs).zip(&answers.ok) {
        assert_eq!(answer.key, keys::latest(&robot(id)));
        assert_eq!(answer.json["robot"], *id);
        let last = run.delivered.last().expect("samples").0.sample.seq;
        assert_eq!(
            answer.json["contact"]["seq"].as_u64().map(|s| s as u32),
            Some(last),
            "{id}: its own newest sample"
        );
    }

    svc.stop().await;
    for s in [client, publisher] {
        s.close().await.expect("close");
    }
}
