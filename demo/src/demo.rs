//! `cpe-viewer demo`: the whole pipeline in one process, on a simulated robot.
//!
//! ```text
//! live sim ──wire lines──▶ pty A ─┐ relay ┌─▶ pty B ──▶ serial bridge ──raw──▶ estimator
//!     └──────────── truth ────────┴───────┴──── Zenoh on 127.0.0.1 ────────────┘   │
//!                                                   logger (.rrd) ◀── torque/pose/contact
//! ```
//!
//! The simulator and the bridge open the two ends of a pseudo-terminal cable
//! ([`crate::pty::Link`]) by path, as on real hardware. The estimator's session listens on a
//! loopback port that the OS picks; every other session connects to the endpoint it reports
//! (no scouting). A monitor subscribes to `contact` and `truth`, prints progress once a second,
//! and at the end the scorer matches estimates to truth by sample sequence number to give, per
//! contact, the true and estimated position, the error and the detection latency.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::keys::Topic;
use cpe_protocol::msg::{ContactMsg, TruthMsg};
use cpe_protocol::status::StatusMsg;
use cpe_protocol::{RobotId, RobotPattern};
use cpe_runtime::presence::wait_until_alive;
use cpe_runtime::{ZenohArgs, ZenohContext};
use cpe_sim::score::{self, ContactScore};
use cpe_sim::Simulator;
use tokio_util::sync::CancellationToken;

use cpe_viewer::logger::{self, LogOptions, LogReport};
use cpe_viewer::writer::{Geometry, WriterOptions};

/// Baud rate of the demo's pseudo-terminals (a pty ignores it; 1 kHz of lines needs > 500 kbit/s
/// on a real UART).
pub const DEMO_BAUD: u32 = 921_600;

/// Options of the demo.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Stop after this many seconds (default: when the scenario ends).
    pub seconds: Option<f64>,
    /// Scenario (default `demo` if the simulator has it, else `straight_paper`).
    pub scenario: Option<String>,
    /// Output recording (overwritten if it exists: the demo rewrites its own recording).
    pub save: PathBuf,
    /// Also stream to a viewer at this URL (`--rerun`).
    pub rerun: Option<String>,
    /// Simulator seed.
    pub seed: u64,
    /// Robot id.
    pub robot: RobotId,
    /// Real-time factor of the simulator.
    pub speed: f64,
    /// Print progress once a second and the summary table.
    pub print: bool,
    /// Serve the web viewer too (`--web`); it stays up after the scenario until `cancel`.
    pub web: Option<cpe_viewer::web::WebOptions>,
    /// Close the loop (`--push`): the pusher service pushes the scenario's box along
    /// [`demo_path`] over the serial downlink, and the demo ends when the push does. The
    /// scenario must be a commanded one (default `commanded_box`).
    pub push: bool,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            seconds: None,
            scenario: None,
            save: PathBuf::from("cpe-demo.rrd"),
            rerun: None,
            seed: 1,
            robot: RobotId::new("r1").unwrap_or_else(|_| unreachable!("a valid id")),
            speed: 1.0,
            print: true,
            web: None,
            push: false,
        }
    }
}

/// What the demo did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoReport {
    /// Scenario run.
    pub scenario: String,
    /// Wall time, s.
    pub wall_s: f64,
    /// Estimates received by the monitor.
    pub samples: u64,
    /// Gaps in the estimate sequence numbers.
    pub lost: u64,
    /// Truth samples received by the monitor.
    pub truth_samples: u64,
    /// Per-contact results, from the same scorer as the accuracy benchmark.
    pub contacts: Vec<ContactScore>,
    /// The logger's report.
    pub log: LogReport,
    /// The recording.
    pub file: PathBuf,
    /// With `--push`: how the push ended.
    pub push: Option<PushSummary>,
}

/// How a `--push` demo's push ended, scored against the simulator's truth.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PushSummary {
    /// The pusher's last state (`done` or `failed`; `push` if the demo was stopped first).
    pub mode: String,
    /// Its reason, if it failed.
    pub reason: Option<String>,
    /// Recoveries (back off and re-approach) it made.
    pub recoveries: u32,
    /// Distance of the box's true centre from the path's end at the end, m.
    pub final_m: Option<f64>,
    /// The box's true centre's farthest distance from the path, m.
    pub worst_off_path_m: Option<f64>,
}

/// The path a `--push` demo pushes the box along, from the box's true centre `(x, y)` at the
/// start: 0.5 m straight, a 45° left arc of radius 2 m, 0.5 m straight.
pub fn demo_path(x_m: f64, y_m: f64) -> cpe_protocol::push::PathMsg {
    use cpe_protocol::push::{PathMsg, PathSegment, PathStart};
    PathMsg::segments(
        PathStart {
            x_m,
            y_m,
            heading_rad: 0.0,
        },
        vec![
            PathSegment::Line { length_m: 0.5 },
            PathSegment::Arc {
                radius_m: 2.0,
                angle_rad: std::f64::consts::FRAC_PI_4,
            },
            PathSegment::Line { length_m: 0.5 },
        ],
    )
}

#[derive(Default)]
struct Monitor {
    truth: Vec<TruthMsg>,
    est: Vec<ContactMsg>,
    samples: u64,
    lost: u64,
    last_seq: Option<u64>,
    viewer_dropped: u64,
}

impl Monitor {
    fn on_contact(&mut self, c: ContactMsg) {
        if let Some(last) = self.last_seq {
            self.lost += c.seq.saturating_sub(last + 1);
        }
        self.last_seq = Some(c.seq);
        self.samples += 1;
        self.est.push(c);
    }
}

/// The scenario of a `--push` demo unless `--scenario` says otherwise.
pub const PUSH_SCENARIO: &str = "commanded_box";

/// The default scenario: `demo` if the simulator has it, else `straight_paper`.
pub fn default_scenario() -> String {
    if cpe_sim::scenario_names().contains(&"demo") {
        "demo".into()
    } else {
        "straight_paper".into()
    }
}

/// The demo's Zenoh sessions: the estimator's listens on a loopback port the OS picks, and
/// every other session connects to the endpoint it reports (no scouting, no port guessed).
struct Sessions {
    estimator: zenoh::Session,
    bridge: zenoh::Session,
    sim: zenoh::Session,
    logger: zenoh::Session,
    monitor: zenoh::Session,
    pusher: zenoh::Session,
}

impl Sessions {
    async fn open() -> anyhow::Result<Self> {
        let estimator = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[])
            .open()
            .await
            .context("estimator session")?;
        let endpoint = cpe_runtime::presence::tcp_endpoint(&estimator).await?;
        let client = |what: &'static str| {
            let args = ZenohArgs::loopback(&[], &[endpoint.as_str()]);
            async move { args.open().await.context(what) }
        };
        Ok(Self {
            bridge: client("bridge session").await?,
            sim: client("simulator session").await?,
            logger: client("logger session").await?,
            monitor: client("monitor session").await?,
            pusher: client("pusher session").await?,
            estimator,
        })
    }
}

/// The services of the pipeline, each a task that runs until `stop` is cancelled.
struct Services {
    stop: CancellationToken,
    logger: tokio::task::JoinHandle<anyhow::Result<LogReport>>,
    estimator: tokio::task::JoinHandle<anyhow::Result<()>>,
    bridge: tokio::task::JoinHandle<anyhow::Result<cpe_bridge::serial::SerialStats>>,
}

impl Services {
    fn spawn(
        sessions: &Sessions,
        opts: &DemoOptions,
        config: &cpe_protocol::config::RobotConfig,
        bridge_port: PathBuf,
        web: Option<&cpe_viewer::web::WebViewer>,
    ) -> Self {
        let stop = CancellationToken::new();
        let log_opts = LogOptions {
            robot: RobotPattern::One(opts.robot.clone()),
            save: Some(opts.save.clone()),
            rerun: opts
                .rerun
                .clone()
                .into_iter()
                .chain(web.map(cpe_viewer::web::WebViewer::grpc_url))
                .collect(),
            writer: WriterOptions {
                geometry: Geometry::from_config(config),
                ..WriterOptions::default()
            },
            ..LogOptions::default()
        };
        let logger = tokio::spawn(logger::run(sessions.logger.clone(), log_opts, stop.clone()));
        let estimator = tokio::spawn(cpe_estimator::service::run(
            sessions.estimator.clone(),
            vec![config.clone()],
            cpe_estimator::service::ServiceOptions {
                // The simulated firmware drops samples on purpose; the status line counts them.
                warn_lost: false,
                ..cpe_estimator::service::ServiceOptions::default()
            },
            stop.clone(),
        ));
        let bridge = tokio::spawn(cpe_bridge::serial::run(
            sessions.bridge.clone(),
            cpe_bridge::serial::SerialOptions {
                // With --push the bridge takes the pusher's commands down the serial line.
                downlink: opts.push.then(|| {
                    cpe_bridge::gate::GateConfig::new(
                        config,
                        vec![cpe_pusher::service::SOURCE.to_owned()],
                    )
                }),
                ..cpe_bridge::serial::SerialOptions::new(bridge_port, DEMO_BAUD, opts.robot.clone())
            },
            stop.clone(),
        ));
        Self {
            stop,
            logger,
            estimator,
            bridge,
        }
    }

    fn any_finished(&self) -> bool {
        self.estimator.is_finished() || self.bridge.is_finished() || self.logger.is_finished()
    }

    /// Stop the services (they drain) and return the logger's report, or the first failure.
    async fn stop(self) -> anyhow::Result<LogReport> {
        self.stop.cancel();
        let wait = Duration::from_secs(60);
        let bridge = check(
            "serial bridge (cpe_bridge::serial)",
            tokio::time::timeout(wait, self.bridge).await,
        );
        let estimator = check(
            "estimator (cpe_estimator::service)",
            tokio::time::timeout(wait, self.estimator).await,
        );
        let log = check(
            "rerun logger",
            tokio::time::timeout(wait, self.logger).await,
        )?;
        bridge?;
        estimator?;
        Ok(log)
    }
}

/// A task's outcome, awaited with a timeout, as one error that names it.
fn check<T>(
    what: &str,
    r: Result<Result<anyhow::Result<T>, tokio::task::JoinError>, tokio::time::error::Elapsed>,
) -> anyhow::Result<T> {
    match r {
        Ok(Ok(Ok(v))) => Ok(v),
        Ok(Ok(Err(e))) => Err(e.context(format!("{what} failed"))),
        Ok(Err(e)) => Err(anyhow::anyhow!("{what} panicked: {e}")),
        Err(_) => Err(anyhow::anyhow!("{what} did not stop in time")),
    }
}

/// Subscribe the monitor to `contact`, `truth` and `status` (the viewer's drop counter).
async fn subscribe_monitor(
    session: &zenoh::Session,
    robot: &RobotId,
    monitor: &Arc<Mutex<Monitor>>,
) -> anyhow::Result<Vec<zenoh::pubsub::Subscriber<()>>> {
    let mut subs = Vec::new();
    for topic in [Topic::Contact, Topic::Truth, Topic::Status] {
        let m = Arc::clone(monitor);
        let key = topic.key(robot);
        let sub = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                let Ok(mut st) = m.lock() else { return };
                match topic {
                    Topic::Contact => {
                        if let Ok(c) = serde_json::from_slice::<ContactMsg>(&bytes) {
                            st.on_contact(c);
                        }
                    }
                    Topic::Truth => {
                        if let Ok(t) = serde_json::from_slice::<TruthMsg>(&bytes) {
                            st.truth.push(t);
                        }
                    }
                    _ => {
                        if let Ok(StatusMsg::Viewer(v)) = serde_json::from_slice(&bytes) {
                            st.viewer_dropped = v.dropped;
                        }
                    }
                }
            })
            .await
            .zenoh_context(|| format!("cannot subscribe to {key}"))?;
        subs.push(sub);
    }
    Ok(subs)
}

fn fmt_opt_m(v: Option<f64>) -> String {
    v.map(|x| format!("{x:7.3} m"))
        .unwrap_or_else(|| "    —    ".into())
}

/// The once-a-second progress line: the newest estimate beside the truth.
fn print_progress(st: &Monitor) {
    let c = st.est.last().copied();
    let t = st.truth.last().copied();
    let est = c.filter(|c| c.in_contact).and_then(|c| c.from_left_m);
    let std_mm = c
        .and_then(|c| c.std_m)
        .filter(|_| est.is_some())
        .map(|s| format!("±{:4.1} mm", s * 1e3))
        .unwrap_or_else(|| "         ".into());
    println!(
        "t={:6.1} s  est {} {}  truth {}  force {:6.1} N (truth {:6.1} N)  samples {:7}  lost on the wire {:4}  viewer dropped {}",
        c.map(|c| c.t_s).unwrap_or(0.0),
        fmt_opt_m(est),
        std_mm,
        fmt_opt_m(t.filter(|t| t.in_contact).and_then(|t| t.from_left_m)),
        c.map(|c| c.force_n).unwrap_or(0.0),
        t.map(|t| t.force_n).unwrap_or(0.0),
        st.samples,
        st.lost,
        st.viewer_dropped,
    );
}

/// Run the demo until the scenario ends, `--seconds` pass, or `cancel` fires.
pub async fn run(opts: DemoOptions, cancel: CancellationToken) -> anyhow::Result<DemoReport> {
    run_serving(opts, None, cancel).await
}

/// [`run`], serving `web`, a web viewer the caller started, instead of one started from
/// `opts.web`: a caller that asked for port 0 reads the ports it got
/// ([`cpe_viewer::web::WebViewer::web_port`]) before the demo runs.
pub async fn run_with_web(
    opts: DemoOptions,
    web: cpe_viewer::web::WebViewer,
    cancel: CancellationToken,
) -> anyhow::Result<DemoReport> {
    run_serving(opts, Some(web), cancel).await
}

async fn run_serving(
    opts: DemoOptions,
    started: Option<cpe_viewer::web::WebViewer>,
    cancel: CancellationToken,
) -> anyhow::Result<DemoReport> {
    let scenario = opts.scenario.clone().unwrap_or_else(|| {
        if opts.push {
            PUSH_SCENARIO.into()
        } else {
            default_scenario()
        }
    });
    anyhow::ensure!(
        !opts.push || cpe_sim::commanded_names().contains(&scenario.as_str()),
        "--push needs a commanded scenario (one that obeys commands: {}), not {scenario:?}",
        cpe_sim::commanded_names().join(", ")
    );
    let config = Simulator::new(&scenario, opts.seed)?.nominal_config(opts.robot.clone());
    // The demo overwrites its own recording (the README's first command, run again).
    cpe_viewer::sinks::check_writable(&opts.save, true)?;
    let web = match (started, &opts.web) {
        (Some(w), _) => Some(w),
        (None, Some(w)) => Some(
            cpe_viewer::web::WebViewer::start(w)
                .await
                .context("--web")?,
        ),
        (None, None) => None,
    };
    let ptys = crate::pty::Link::open()?;
    let sessions = Sessions::open().await?;
    let services = Services::spawn(
        &sessions,
        &opts,
        &config,
        ptys.bridge_path.clone(),
        web.as_ref(),
    );
    let monitor = Arc::new(Mutex::new(Monitor::default()));
    let subs = subscribe_monitor(&sessions.monitor, &opts.robot, &monitor).await?;

    // The robot starts moving once the bridge, the estimator and the logger say they are up.
    wait_until_alive(
        &sessions.monitor,
        &opts.robot,
        &["bridge", "estimator", "viewer"],
        Duration::from_secs(60),
        &cancel,
    )
    .await?;
    let sim_cancel = CancellationToken::new();
    let sim_task = tokio::spawn(cpe_bridge::live::run(
        sessions.sim.clone(),
        cpe_bridge::live::LiveSimOptions {
            serial_out: Some(ptys.sim_path.clone()),
            speed: opts.speed,
            baud: DEMO_BAUD,
            ..cpe_bridge::live::LiveSimOptions::new(&scenario, opts.seed, opts.robot.clone())
        },
        sim_cancel.clone(),
    ));
    if opts.print {
        println!(
            "cpe demo: scenario {scenario:?}, robot {}, recording {}",
            opts.robot,
            opts.save.display()
        );
        if let Some(w) = &web {
            println!("{}", w.invitation());
        }
    }

    // With --push: the pusher, on a path from where the box truly stands.
    let mut pusher = None;
    let mut path = None;
    let pusher_cancel = CancellationToken::new();
    if opts.push {
        let Some((x_m, y_m)) = wait_box_start(&monitor, Duration::from_secs(30), &cancel).await?
        else {
            anyhow::bail!("no pose of the box from the simulator in 30 s (is {scenario} a scenario with a box?)");
        };
        let p = demo_path(x_m, y_m);
        pusher = Some(tokio::spawn(cpe_pusher::service::run(
            sessions.pusher.clone(),
            cpe_pusher::service::RunOptions {
                path: Some(p.clone()),
                exit_when_done: true,
                ..cpe_pusher::service::RunOptions::new(config.clone())
            },
            pusher_cancel.clone(),
        )));
        if opts.print {
            println!("cpe demo: pushing the box from ({x_m:.2}, {y_m:.2}) m: 0.5 m, a 45° arc of 2 m radius, 0.5 m");
        }
        path = Some(p);
    }

    // Watch until the scenario ends, the time is up, the push ends, or something stops.
    let started = Instant::now();
    let limit = opts.seconds.map(Duration::from_secs_f64);
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.tick().await;
    let mut failure: Option<anyhow::Error> = None;
    loop {
        tokio::select! {
            _ = cancel.cancelled() => break,
            _ = tick.tick() => {}
        }
        if sim_task.is_finished() || pusher.as_ref().is_some_and(|p| p.is_finished()) {
            break;
        }
        if services.any_finished() {
            failure = Some(anyhow::anyhow!("a pipeline service stopped early"));
            break;
        }
        if opts.print {
            if let Ok(st) = monitor.lock() {
                print_progress(&st);
            }
        }
        if limit.is_some_and(|l| started.elapsed() >= l) {
            break;
        }
    }

    // Stop the robot, let the last samples through, then stop the services (they drain).
    let push_report = match pusher {
        Some(task) => {
            // The pusher's last commands are zero: the robot stops before the rest goes.
            pusher_cancel.cancel();
            Some(check(
                "pusher (cpe_pusher::service)",
                tokio::time::timeout(Duration::from_secs(10), task).await,
            ))
        }
        None => None,
    };
    sim_cancel.cancel();
    let sim_result = check(
        "simulated robot (cpe_bridge::live)",
        tokio::time::timeout(Duration::from_secs(10), sim_task).await,
    );
    tokio::time::sleep(Duration::from_millis(500)).await;
    let log = services.stop().await;
    drop(subs);
    ptys.close();
    let log = log?;
    sim_result?;
    if let Some(f) = failure {
        return Err(f);
    }
    let push_report = push_report.transpose()?;

    let report = {
        let st = monitor
            .lock()
            .map_err(|_| anyhow::anyhow!("monitor poisoned"))?;
        DemoReport {
            scenario,
            wall_s: started.elapsed().as_secs_f64(),
            samples: st.samples,
            lost: st.lost,
            truth_samples: st.truth.len() as u64,
            contacts: score::score(&score::join_by_seq(&st.truth, &st.est)).contacts,
            file: opts.save.clone(),
            log,
            push: push_report.map(|r| push_summary(&r, path.as_ref(), &st.truth)),
        }
    };
    if opts.print {
        print_summary(&report);
    }
    if let Some(w) = web {
        if !cancel.is_cancelled() {
            if opts.print {
                println!(
                    "the scenario is over; the web viewer stays at {} until Ctrl-C",
                    w.page_url()
                );
            }
            cancel.cancelled().await;
        }
        w.stop().await;
    }
    Ok(report)
}

/// Print the per-contact table.
pub fn print_summary(r: &DemoReport) {
    println!();
    println!(
        "contacts ({} scenario, {} estimates, {} lost, viewer dropped {}):",
        r.scenario,
        r.samples,
        r.lost,
        r.log.dropped()
    );
    println!(
        "  #   from      to   true (m)   est (m)   median |error| (mm)   p95 (mm)   latency (ms)"
    );
    let or_dash = |v: Option<f64>, width: usize, prec: usize| {
        v.map(|x| format!("{x:width$.prec$}"))
            .unwrap_or_else(|| format!("{:>width$}", "—"))
    };
    for (i, c) in r.contacts.iter().enumerate() {
        println!(
            "  {:<2} {:6.2} s {:6.2} s   {:7.3}   {}   {}   {}   {}",
            i + 1,
            c.start_t_s,
            c.end_t_s,
            c.true_from_left_m,
            or_dash(c.est_from_left_m, 7, 3),
            or_dash(c.median_mm, 19, 1),
            or_dash(c.p95_mm, 8, 1),
            or_dash(c.latency_s.map(|l| l * 1e3), 12, 0),
        );
    }
    println!(
        "  (errors over the loaded contact from {:.1} s after its onset, as in the accuracy benchmark)",
        score::SETTLE_AFTER_ONSET_S
    );
    if r.contacts.is_empty() {
        println!("  (no contact in this run)");
    }
    if let Some(p) = &r.push {
        let m = |v: Option<f64>| v.map_or_else(|| "—".to_owned(), |x| format!("{x:.3} m"));
        println!(
            "push: {}{}, {} recoveries; the box's true centre ended {} from the path's end, at worst {} off the path",
            p.mode,
            p.reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default(),
            p.recoveries,
            m(p.final_m),
            m(p.worst_off_path_m),
        );
    }
    for f in r.log.files() {
        println!(
            "recording: {}  (open it with `rerun {}`)",
            f.display(),
            f.display()
        );
    }
}

/// Wait for the first truth with the box's pose; its centre `(x, y)`.
async fn wait_box_start(
    monitor: &Mutex<Monitor>,
    timeout: Duration,
    cancel: &CancellationToken,
) -> anyhow::Result<Option<(f64, f64)>> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline && !cancel.is_cancelled() {
        let found = monitor
            .lock()
            .map_err(|_| anyhow::anyhow!("monitor poisoned"))?
            .truth
            .iter()
            .find_map(|t| t.object_pose.map(|o| (o.x_m, o.y_m)));
        if found.is_some() {
            return Ok(found);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    Ok(None)
}

/// Score a push against the truth: where the box ended and how far it strayed.
fn push_summary(
    r: &cpe_pusher::service::RunReport,
    path: Option<&cpe_protocol::push::PathMsg>,
    truth: &[TruthMsg],
) -> PushSummary {
    let geometry = path.and_then(|p| cpe_pusher::path::Path::from_msg(p).ok());
    let boxes: Vec<nalgebra::Vector2<f64>> = truth
        .iter()
        .filter_map(|t| t.object_pose.map(|o| nalgebra::Vector2::new(o.x_m, o.y_m)))
        .collect();
    let final_m = geometry
        .as_ref()
        .zip(boxes.last())
        .map(|(g, b)| (b - g.point_at(g.length_m())).norm());
    let worst_off_path_m = geometry.as_ref().filter(|_| !boxes.is_empty()).map(|g| {
        boxes
            .iter()
            .map(|b| g.project(*b, None).distance_m)
            .fold(0.0, f64::max)
    });
    PushSummary {
        mode: r
            .last
            .as_ref()
            .map_or("approach", |m| m.mode.name())
            .to_owned(),
        reason: r.last.as_ref().and_then(|m| m.reason.clone()),
        recoveries: r.last.as_ref().map_or(0, |m| m.recoveries),
        final_m,
        worst_off_path_m,
    }
}
