//! The estimator service end to end over Zenoh on loopback.
//!
//! A synthetic publisher (the simulator, `straight_paper`, paced at 20× real time) puts
//! `cpe/r1/raw` and `cpe/r1/truth`; `cpe_estimator::service::run` estimates; a subscriber in
//! another session checks that `contact` converges to the simulator's truth, that `latest`
//! answers with all three parts, that seq gaps are counted as lost, and that a restart of the
//! publisher (seq from 0 again) or of the estimator is survived.

use std::sync::Arc;
use std::time::Duration;

use cpe_estimator::service::{self, ServiceOptions};
use cpe_protocol::keys;
use cpe_protocol::msg::ContactMsg;
use cpe_runtime::Mode;
use cpe_tests::net::{open_listening, open_peer, peer_args, robot, wait_for};
use cpe_tests::service::{assert_converges, config, simulate, start_service, Feeder, Observer};
use tokio_util::sync::CancellationToken;

const SEED: u64 = 7;
/// Allowed median error of `from_left_m` once the contact has settled, m.
const TOLERANCE_M: f64 = 0.015;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn contact_converges_and_latest_has_all_parts() {
    let svc = start_service(&[], vec![config("straight_paper", "r1", SEED)]).await;
    let port = svc.port().await;
    let publisher = open_peer(&[port]).await;
    let client = open_peer(&[port]).await;
    let observer = Observer::new(&client, "r1").await;
    observer.wait_ready().await;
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
    assert_eq!(status.robot, "r1");
    assert!(status.contacts >= 1, "a contact was detected: {status:?}");
    assert_converges(&run, &observer.contacts(), "straight_paper", TOLERANCE_M);

    let answers =
        cpe_estimator::query::query_latest(&client, &robot("r1").into(), Duration::from_secs(3))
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
    let last_seq = run.delivered.last().expect("samples").0.sample.seq;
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
    let svc = start_service(&[], vec![config("straight_paper", "r1", SEED)]).await;
    let port = svc.port().await;
    let publisher = open_peer(&[port]).await;
    let client = open_peer(&[port]).await;
    let observer = Observer::new(&client, "r1").await;
    observer.wait_ready().await;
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
    run.delivered.retain(|(raw, _)| {
        !holes
            .iter()
            .any(|&(a, b)| raw.sample.seq >= a && raw.sample.seq < b)
    });
    let cut = (before - run.delivered.len()) as u64;
    assert!(cut >= 150, "the test removed samples ({cut})");

    feeder.publish(&run.delivered, 20.0).await;
    let status = observer.wait_samples(run.delivered.len() as u64).await;
    assert_eq!(
        status.lost,
        run.gaps + cut,
        "every missing seq is counted as lost"
    );
    assert_converges(
        &run,
        &observer.contacts(),
        "straight_paper with holes",
        TOLERANCE_M,
    );

    svc.stop().await;
    publisher.close().await.expect("close");
    client.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn publisher_restart_and_estimator_restart_are_survived() {
    // A router in the middle, as in a lab: the estimator, the bridges and the observer all
    // connect to it, so each of them can come and go.
    let (client, port) = open_listening(peer_args(&[]).with_mode(Mode::Router)).await;
    let svc = start_service(&[port], vec![config("straight_paper", "r1", SEED)]).await;
    let observer = Observer::new(&client, "r1").await;
    observer.wait_ready().await;

    // First bridge: publishes the first 7 s (into the contact), then goes away.
    let run = simulate("straight_paper", SEED);
    let first_part: Vec<_> = run
        .delivered
        .iter()
        .filter(|(raw, _)| raw.sample.seq < 7000)
        .copied()
        .collect();
    {
        let publisher = open_peer(&[port]).await;
        let feeder = Feeder::new(&publisher, "r1").await;
        feeder.wait_matched().await;
        feeder.publish(&first_part, 20.0).await;
        observer.wait_samples(first_part.len() as u64).await;
        publisher.close().await.expect("close first publisher");
    }
    let before_restart = observer.contacts().len();

    // Second bridge: the robot was rebooted, so seq and t_us start from 0 again.
    let publisher = open_peer(&[port]).await;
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
    assert_converges(&run, &after, "after the bridge restart", TOLERANCE_M);

    // The estimator restarts: a new process (session) on the same robot, same publisher.
    svc.stop().await;
    let svc2 = start_service(&[port], vec![config("straight_paper", "r1", SEED)]).await;
    let observer2 = Observer::new(&client, "r1").await;
    observer2.wait_ready().await;
    feeder.wait_matched().await;
    feeder.publish(&run.delivered, 20.0).await;
    observer2.wait_samples(run.delivered.len() as u64).await;
    assert_converges(
        &run,
        &observer2.contacts(),
        "after the estimator restart",
        TOLERANCE_M,
    );

    svc2.stop().await;
    publisher.close().await.expect("close");
    client.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn decimated_outputs_still_carry_every_contact_change_and_latest_is_newest() {
    let cfg = config("straight_paper", "r1", SEED);
    let opts = ServiceOptions {
        decimation: service::Decimation {
            torque: 100,
            pose: 1,
            contact: 10,
        },
        ..ServiceOptions::default()
    };
    let (session, port) = open_listening(peer_args(&[])).await;
    let cancel = CancellationToken::new();
    let task = tokio::spawn(service::run(
        session.clone(),
        vec![cfg.clone()],
        opts,
        cancel.clone(),
    ));
    let publisher = open_peer(&[port]).await;
    let client = open_peer(&[port]).await;
    let observer = Observer::new(&client, "r1").await;
    let torques = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let t = Arc::clone(&torques);
    let _torque_sub = client
        .declare_subscriber(keys::torque(&robot("r1")))
        .callback(move |_| {
            t.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .await
        .expect("torque subscriber");
    observer.wait_ready().await;
    let feeder = Feeder::new(&publisher, "r1").await;
    feeder.wait_matched().await;

    let run = simulate("straight_paper", SEED);
    let n = run.delivered.len() as u64;
    // The same core, undecimated, in-process: where does in_contact change?
    let mut core = cpe_estimator::core::Estimator::new(
        &cfg,
        cfg.pipeline(ServiceOptions::default().pipeline_override),
    );
    let mut changes = Vec::new();
    let mut state = false;
    for (raw, _) in &run.delivered {
        let out = core.step(&raw.sample);
        if out.contact.in_contact != state {
            state = out.contact.in_contact;
            changes.push((raw.sample.seq, state));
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
    let answers =
        cpe_estimator::query::query_latest(&client, &robot("r1").into(), Duration::from_secs(3))
            .await
            .expect("query");
    let last = run.delivered.last().expect("samples").0.sample.seq;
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
