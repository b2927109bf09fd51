//! The pushing loop closed over Zenoh, against the simulated robot's true motion: the live
//! simulator (`commanded_box`, which obeys commands on `cpe/r1/cmd` through the bridge's gate),
//! the estimator service and the pusher service, each on its own session through one router.
//!
//! * the pusher takes the box along a line and an arc to the path's end: the push ends `done`,
//!   the box's **true** centre ends within the pushing benchmark's success distance of the
//!   path's end and never strays beyond its lost distance, and the robot is at rest after;
//! * the estimator goes away mid-push → the pusher's estimates go stale → it commands zero and
//!   the robot is at rest within a second, while the pusher is still running;
//! * `cpe-viewer demo --push` (the whole loop, the commands going down the serial line) ends
//!   with the push done, and its report scores the box against the truth.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cpe_bridge::live::LiveSimOptions;
use cpe_protocol::msg::TruthMsg;
use cpe_protocol::push::{PathMsg, PathSegment, PathStart, PushMode, PushMsg};
use cpe_protocol::{keys, RobotId};
use cpe_pusher::path::Path;
use cpe_pusher::service::{run as run_pusher, RunOptions, RunReport};
use cpe_sim::Simulator;
use cpe_tests::net::{client_of as client, hub};
use cpe_tests::pushing::{LOST_OFF_PATH_M, SUCCESS_FINAL_M};
use nalgebra::Vector2;
use tokio_util::sync::CancellationToken;

const SCENARIO: &str = "commanded_box";

fn robot() -> RobotId {
    RobotId::new("r1").expect("id")
}

#[derive(Default)]
struct Seen {
    truth: Vec<(Instant, TruthMsg)>,
    push: Vec<PushMsg>,
}

async fn observe(
    session: &zenoh::Session,
) -> (Arc<Mutex<Seen>>, Vec<zenoh::pubsub::Subscriber<()>>) {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let mut subs = Vec::new();
    for (key, is_truth) in [(keys::truth(&robot()), true), (keys::push(&robot()), false)] {
        let seen = Arc::clone(&seen);
        subs.push(
            session
                .declare_subscriber(key)
                .callback(move |s| {
                    let bytes = s.payload().to_bytes();
                    let Ok(mut st) = seen.lock() else { return };
                    if is_truth {
                        if let Ok(t) = serde_json::from_slice::<TruthMsg>(&bytes) {
                            st.truth.push((Instant::now(), t));
                        }
                    } else if let Ok(p) = serde_json::from_slice::<PushMsg>(&bytes) {
                        st.push.push(p);
                    }
                })
                .await
                .expect("subscribe"),
        );
    }
    (seen, subs)
}

async fn wait_for(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    f()
}

/// The simulator, the estimator and a hub, running; the box's true start.
struct Rig {
    hub: zenoh::Session,
    endpoint: String,
    seen: Arc<Mutex<Seen>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
    sim_stop: CancellationToken,
    sim: tokio::task::JoinHandle<anyhow::Result<()>>,
    est_stop: CancellationToken,
    est: tokio::task::JoinHandle<anyhow::Result<()>>,
    config: cpe_protocol::config::RobotConfig,
    box_start: Vector2<f64>,
}

impl Rig {
    async fn start(seed: u64) -> Self {
        let (hub, endpoint) = hub().await;
        let (seen, subs) = observe(&hub).await;
        let config = Simulator::new(SCENARIO, seed)
            .expect("scenario")
            .nominal_config(robot());
        let est_stop = CancellationToken::new();
        let est = tokio::spawn(cpe_estimator::service::run(
            client(&endpoint).await,
            vec![config.clone()],
            cpe_estimator::service::ServiceOptions::default(),
            est_stop.clone(),
        ));
        cpe_runtime::presence::wait_until_alive(
            &hub,
            &robot(),
            &["estimator"],
            Duration::from_secs(30),
            &CancellationToken::new(),
        )
        .await
        .expect("the estimator's token");
        let sim_stop = CancellationToken::new();
        let sim = tokio::spawn(cpe_bridge::live::run(
            client(&endpoint).await,
            LiveSimOptions {
                commanders: vec![cpe_pusher::service::SOURCE.into()],
                ..LiveSimOptions::new(SCENARIO, seed, robot())
            },
            sim_stop.clone(),
        ));
        let box_start =
            {
                let mut start = None;
                assert!(
                    wait_for(Duration::from_secs(30), || {
                        start =
                            seen.lock().expect("seen").truth.iter().find_map(|(_, t)| {
                                t.object_pose.map(|o| Vector2::new(o.x_m, o.y_m))
                            });
                        start.is_some()
                    })
                    .await,
                    "no truth with the box's pose from the simulator"
                );
                start.expect("start")
            };
        Self {
            hub,
            endpoint,
            seen,
            _subs: subs,
            sim_stop,
            sim,
            est_stop,
            est,
            config,
            box_start,
        }
    }

    /// A path from the box's true start: `lead_m` straight ahead, then an arc.
    fn path(&self, lead_m: f64, radius_m: f64, angle_rad: f64) -> PathMsg {
        PathMsg::segments(
            PathStart {
                x_m: self.box_start.x,
                y_m: self.box_start.y,
                heading_rad: 0.0,
            },
            vec![
                PathSegment::Line { length_m: lead_m },
                PathSegment::Arc {
                    radius_m,
                    angle_rad,
                },
            ],
        )
    }

    fn pusher(
        &self,
        path: PathMsg,
        session: zenoh::Session,
        cancel: CancellationToken,
    ) -> tokio::task::JoinHandle<anyhow::Result<RunReport>> {
        tokio::spawn(run_pusher(
            session,
            RunOptions {
                path: Some(path),
                exit_when_done: true,
                ..RunOptions::new(self.config.clone())
            },
            cancel,
        ))
    }

    fn at_rest_since(&self, since: Instant) -> bool {
        let st = self.seen.lock().expect("seen");
        st.truth
            .iter()
            .next_back()
            .filter(|(at, _)| *at >= since)
            .is_some_and(|(_, t)| t.v_m_s.abs() < 0.005 && t.omega_rad_s.abs() < 0.02)
    }

    async fn stop(self) {
        self.sim_stop.cancel();
        self.est_stop.cancel();
        let _ = tokio::time::timeout(Duration::from_secs(10), self.sim).await;
        let _ = tokio::time::timeout(Duration::from_secs(10), self.est).await;
        let _ = self.hub.close().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_pusher_takes_the_box_along_a_line_and_an_arc_on_its_own_estimates() {
    let rig = Rig::start(11).await;
    let path = rig.path(0.5, 2.0, 0.5);
    let geometry = Path::from_msg(&path).expect("path");
    let end = geometry.point_at(geometry.length_m());
    let task = rig.pusher(path, client(&rig.endpoint).await, CancellationToken::new());
    let report = tokio::time::timeout(Duration::from_secs(120), task)
        .await
        .expect("the push ends within 120 s")
        .expect("join")
        .expect("the pusher runs");
    let ended = Instant::now();
    let last = report.last.clone().expect("a push ran");
    assert_eq!(
        (report.done, report.failed, last.mode),
        (1, 0, PushMode::Done),
        "the push ended done: {last:?}"
    );
    assert!(
        wait_for(Duration::from_secs(2), || rig.at_rest_since(ended)).await,
        "the robot is at rest after the push"
    );
    {
        let st = rig.seen.lock().expect("seen");
        let boxes: Vec<Vector2<f64>> = st
            .truth
            .iter()
            .filter_map(|(_, t)| t.object_pose.map(|o| Vector2::new(o.x_m, o.y_m)))
            .collect();
        let worst_m = boxes
            .iter()
            .map(|b| geometry.project(*b, None).distance_m)
            .fold(0.0, f64::max);
        let last_box = *boxes.last().expect("box poses");
        let final_m = (last_box - end).norm();
        eprintln!(
            "pushed: final {:.3} m from the end, worst {:.3} m off the path, {} push states, recoveries {}",
            final_m,
            worst_m,
            st.push.len(),
            last.recoveries
        );
        assert!(
            final_m <= SUCCESS_FINAL_M,
            "the box's true centre ends {final_m:.3} m from the path's end (success ≤ {SUCCESS_FINAL_M} m)"
        );
        assert!(
            worst_m <= LOST_OFF_PATH_M,
            "the box strays {worst_m:.3} m from the path (lost beyond {LOST_OFF_PATH_M} m)"
        );
        assert!(
            st.push.iter().any(|p| p.mode == PushMode::Push),
            "the pusher's state went out on cpe/r1/push"
        );
    }
    rig.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_estimator_gone_mid_push_stops_the_robot_while_the_pusher_runs() {
    let rig = Rig::start(12).await;
    let path = rig.path(2.0, 2.0, 0.3);
    let cancel = CancellationToken::new();
    let task = rig.pusher(path, client(&rig.endpoint).await, cancel.clone());
    assert!(
        wait_for(Duration::from_secs(60), || {
            let st = rig.seen.lock().expect("seen");
            st.push.iter().any(|p| p.mode == PushMode::Push)
                && st.truth.last().is_some_and(|(_, t)| t.v_m_s > 0.1)
        })
        .await,
        "the push is under way"
    );
    rig.est_stop.cancel();
    let gone = Instant::now();
    assert!(
        wait_for(Duration::from_secs(3), || rig.at_rest_since(gone)).await,
        "the robot stops once its estimates go stale"
    );
    let stopped_s = rig
        .seen
        .lock()
        .expect("seen")
        .truth
        .iter()
        .find(|(at, t)| *at >= gone && t.v_m_s.abs() < 0.005 && t.omega_rad_s.abs() < 0.02)
        .map(|(at, _)| at.duration_since(gone).as_secs_f64())
        .expect("at rest");
    eprintln!("at rest {stopped_s:.2} s after the estimator went");
    assert!(
        stopped_s < 1.0,
        "at rest {stopped_s:.2} s after the estimator went (want < 1 s: stale after 0.3 s, then the ramp)"
    );
    assert!(!task.is_finished(), "the pusher still runs, waiting");
    cancel.cancel();
    let report = tokio::time::timeout(Duration::from_secs(10), task)
        .await
        .expect("the pusher ends on cancel")
        .expect("join")
        .expect("the pusher runs");
    assert_eq!(report.done, 0, "no push finished: {report:?}");
    rig.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn demo_push_ends_done_with_the_box_at_the_path_end() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let opts = cpe_demo::demo::DemoOptions {
        push: true,
        save: tmp.path().join("push.rrd"),
        print: false,
        ..cpe_demo::demo::DemoOptions::default()
    };
    let report = tokio::time::timeout(
        Duration::from_secs(180),
        cpe_demo::demo::run(opts, CancellationToken::new()),
    )
    .await
    .expect("the demo ends with the push")
    .expect("the demo runs");
    let push = report.push.expect("a push report");
    eprintln!("demo --push: {push:?}");
    assert_eq!(push.mode, "done", "{push:?}");
    let final_m = push.final_m.expect("scored against the truth");
    let worst_m = push.worst_off_path_m.expect("scored against the truth");
    assert!(final_m <= SUCCESS_FINAL_M, "{push:?}");
    assert!(worst_m <= LOST_OFF_PATH_M, "{push:?}");
    assert!(
        std::fs::metadata(tmp.path().join("push.rrd"))
            .map(|m| m.len())
            .unwrap_or(0)
            > 10_000,
        "the recording was written"
    );
}
