//! `cpe-pusher run`: the pushing controller as a Zenoh service. It only moves messages; the
//! control law is [`crate::Pusher`], plain math.
//!
//! ```text
//! cpe/<robot>/pose, contact ──▶ newest of each ─┐
//! cpe/<robot>/path (or --path) ──▶ a Pusher ─────┴─ tick at --rate-hz ─▶ cpe/<robot>/cmd
//!                                                                     └─▶ cpe/<robot>/push
//! ```
//!
//! * **Commands** go on `cpe/<robot>/cmd` at a fixed rate (20 Hz by default) with `source`
//!   `pusher`, under the liveliness token `cpe/<robot>/alive/pusher` that the bridge's dead-man
//!   switch watches (declared after the subscribers). Nothing is sent before there is a path and
//!   an estimate to steer on: the bridge's watchdog keeps the robot stopped meanwhile.
//! * **Safety.** The pusher stops the robot (a zero twist) when its estimates go stale (no new
//!   pose for `PusherConfig::stale_s`: the estimator or the bridge went away), and resumes when
//!   they come back. When the push ends (done or failed) it sends a zero twist for a while and
//!   then nothing, so that its token can go without latching the e-stop. Ctrl-C sends a zero
//!   twist first, too. If the pusher itself dies, the bridge's watchdog and dead-man switch stop
//!   the robot.
//! * **Paths**: `--path FILE` at start, and any time a [`cpe_protocol::push::PathMsg`] put on
//!   `cpe/<robot>/path`, which replaces the path in progress (a path that does not validate is
//!   refused with a WARN and counted).
//! * **State** on `cpe/<robot>/push` each tick ([`cpe_protocol::push::PushMsg`]) and a status
//!   on `cpe/<robot>/status` (`"service": "pusher"`).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::command::CmdMsg;
use cpe_protocol::config::RobotConfig;
use cpe_protocol::msg::{ContactMsg, PoseMsg};
use cpe_protocol::push::{PathMsg, PushMode, PushMsg};
use cpe_protocol::status::{PusherStatus, StatusMsg};
use cpe_protocol::{keys, RobotId};
use cpe_runtime::publish::{json_publisher, liveliness_token, put_json_or_warn};
use cpe_runtime::{StatusArgs, ZenohArgs, ZenohContext};
use tokio_util::sync::CancellationToken;
use zenoh::qos::CongestionControl;

use crate::{Pusher, PusherConfig};

/// The `source` of the pusher's commands and the name of its liveliness token.
pub const SOURCE: &str = "pusher";

/// How long a finished push keeps sending a zero twist before it sends nothing, s.
pub const HOLD_AFTER_END_S: f64 = 1.0;

/// Options of the pusher service.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The robot.
    pub robot: RobotId,
    /// Its config: geometry, `[limits]`, the depth prior.
    pub config: RobotConfig,
    /// The controller's settings (default: [`PusherConfig::for_robot`] of `config`).
    pub pusher: PusherConfig,
    /// A path to start with (else wait for one on `cpe/<robot>/path`).
    pub path: Option<PathMsg>,
    /// Control ticks per second (commands on `cmd`), 10–50.
    pub rate_hz: f64,
    /// Return once a push is done or failed (else wait for the next path).
    pub exit_when_done: bool,
    /// Period of the status.
    pub status_interval: Duration,
}

impl RunOptions {
    /// Options for `robot` of `config`, waiting for a path, at 20 Hz.
    pub fn new(config: RobotConfig) -> Self {
        Self {
            robot: config.robot.id.clone(),
            pusher: PusherConfig::for_robot(&config),
            config,
            path: None,
            rate_hz: 20.0,
            exit_when_done: false,
            status_interval: Duration::from_secs(1),
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RunReport {
    /// The last push's final state (`None` if no push ran).
    pub last: Option<PushMsg>,
    /// Pushes that ended done.
    pub done: u64,
    /// Pushes that ended failed.
    pub failed: u64,
    /// The counters.
    pub status: PusherStatus,
}

/// What the subscribers hand the control loop.
#[derive(Default)]
struct Inbox {
    pose: Option<PoseMsg>,
    contact: Option<ContactMsg>,
    path: Option<PathMsg>,
    paths_received: u64,
    paths_refused: u64,
    estimates: u64,
}

/// A push in progress.
struct Push {
    pusher: Pusher,
    /// The path, as taken.
    path: PathMsg,
    /// When the path last went out with a state (`None`: not yet).
    path_sent: Option<Instant>,
    ended_at: Option<Instant>,
    last: Option<PushMsg>,
}

/// How often the path goes out again with a state, for viewers that join late.
const PATH_EVERY: Duration = Duration::from_secs(1);

/// Run the pusher until `cancel` (or, with `exit_when_done`, the end of a push).
pub async fn run(
    session: zenoh::Session,
    opts: RunOptions,
    cancel: CancellationToken,
) -> anyhow::Result<RunReport> {
    anyhow::ensure!(
        opts.rate_hz.is_finite() && (10.0..=50.0).contains(&opts.rate_hz),
        "--rate-hz must be 10–50 (the bridge's watchdog wants a command at least every {} s), got {}",
        opts.config.limits.command_timeout_s,
        opts.rate_hz
    );
    if let Some(path) = &opts.path {
        Pusher::new(path, opts.pusher.clone()).context("--path")?;
    }
    let robot = opts.robot.clone();
    let inbox = Arc::new(Mutex::new(Inbox::default()));
    let _subs = subscribe(&session, &robot, &inbox).await?;
    let cmd = json_publisher(&session, keys::cmd(&robot), CongestionControl::Drop).await?;
    let push = json_publisher(&session, keys::push(&robot), CongestionControl::Drop).await?;
    let status_pub =
        json_publisher(&session, keys::status(&robot), CongestionControl::Drop).await?;
    let token = liveliness_token(&session, keys::alive(&robot, SOURCE)).await?;
    tracing::info!(%robot, rate_hz = opts.rate_hz, path = opts.path.is_some(),
        "pusher running: commands on {}, state on {}", keys::cmd(&robot), keys::push(&robot));

    let started = Instant::now();
    let mut report = RunReport::default();
    let mut seq = 0u64;
    let mut current: Option<Push> = None;
    let mut pending_path = opts.path.clone();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / opts.rate_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut status_tick = tokio::time::interval(opts.status_interval);
    let mut waiting_since = Some(Instant::now());
    let mut said_waiting = false;
    loop {
        tokio::select! {
            () = cancel.cancelled() => break,
            _ = status_tick.tick() => {
                report.status = status(&inbox, &report, current.as_ref(), started, seq);
                put_json_or_warn(&status_pub, &StatusMsg::Pusher(report.status.clone())).await;
                continue;
            }
            _ = tick.tick() => {}
        }
        let (pose, contact, new_path) = {
            let Ok(mut inbox) = inbox.lock() else { break };
            (inbox.pose, inbox.contact, inbox.path.take())
        };
        if let Some(path) = new_path.or_else(|| pending_path.take()) {
            match Pusher::new(&path, opts.pusher.clone()) {
                Ok(pusher) => {
                    tracing::info!(%robot, length_m = pusher.path().length_m(), "new path: pushing");
                    current = Some(Push {
                        pusher,
                        path,
                        path_sent: None,
                        ended_at: None,
                        last: None,
                    });
                }
                Err(e) => {
                    if let Ok(mut inbox) = inbox.lock() {
                        inbox.paths_refused += 1;
                    }
                    tracing::warn!(%robot, cause = %e, "path refused");
                }
            }
        }
        let Some(p) = current.as_mut() else { continue };
        let (Some(pose), Some(contact)) = (pose, contact) else {
            if waiting_since.is_some_and(|t| t.elapsed() > Duration::from_secs(3)) && !said_waiting
            {
                said_waiting = true;
                tracing::warn!(%robot, "no estimate yet: waiting for the estimator's {} and {} (is cpe-estimator run serving this robot?)",
                    keys::pose(&robot), keys::contact(&robot));
            }
            continue;
        };
        if waiting_since.take().is_some() && said_waiting {
            tracing::info!(%robot, "estimates arriving");
        }
        if p.ended_at
            .is_some_and(|t| t.elapsed().as_secs_f64() > HOLD_AFTER_END_S)
        {
            // Ended: send nothing (the bridge holds the robot stopped).
            if opts.exit_when_done {
                break;
            }
            continue;
        }
        let now_s = started.elapsed().as_secs_f64();
        let out = p.pusher.tick(now_s, &pose, &contact);
        seq += 1;
        let twist = if out.mode.is_final() {
            crate::Twist::ZERO
        } else {
            out.twist
        };
        put_json_or_warn(
            &cmd,
            &CmdMsg {
                seq,
                v_m_s: twist.v_m_s,
                omega_rad_s: twist.omega_rad_s,
                source: Some(SOURCE.into()),
            },
        )
        .await;
        let mut msg = out.to_msg(pose.t_s.max(contact.t_s));
        if p.path_sent.is_none_or(|t| t.elapsed() >= PATH_EVERY) {
            p.path_sent = Some(Instant::now());
            msg.path = Some(p.path.clone());
        }
        put_json_or_warn(&push, &msg).await;
        msg.path = None;
        if out.mode.is_final() && p.ended_at.is_none() {
            p.ended_at = Some(Instant::now());
            match out.mode {
                PushMode::Done => report.done += 1,
                _ => report.failed += 1,
            }
            tracing::info!(%robot, mode = out.mode.name(), reason = out.reason.unwrap_or(""),
                progress = out.progress, recoveries = out.recoveries, "push ended");
        }
        p.last = Some(msg);
        report.last = p.last.clone();
    }
    // Leaving: a zero twist, so that the robot stops now and the token goes without latching
    // the bridge's e-stop.
    for _ in 0..3 {
        seq += 1;
        put_json_or_warn(
            &cmd,
            &CmdMsg {
                seq,
                v_m_s: 0.0,
                omega_rad_s: 0.0,
                source: Some(SOURCE.into()),
            },
        )
        .await;
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    report.status = status(&inbox, &report, current.as_ref(), started, seq);
    put_json_or_warn(&status_pub, &StatusMsg::Pusher(report.status.clone())).await;
    token
        .undeclare()
        .await
        .zenoh_context(|| "cannot undeclare the pusher's liveliness token")?;
    Ok(report)
}

fn status(
    inbox: &Mutex<Inbox>,
    report: &RunReport,
    current: Option<&Push>,
    started: Instant,
    commands: u64,
) -> PusherStatus {
    let inbox = inbox.lock();
    let (paths_received, paths_refused, estimates) = inbox.as_ref().map_or((0, 0, 0), |i| {
        (i.paths_received, i.paths_refused, i.estimates)
    });
    PusherStatus {
        mode: current.map(|p| p.pusher.mode().name().to_owned()),
        commands,
        paths_received,
        paths_refused,
        estimates,
        done: report.done,
        failed: report.failed,
        uptime_s: started.elapsed().as_secs_f64(),
    }
}

async fn subscribe(
    session: &zenoh::Session,
    robot: &RobotId,
    inbox: &Arc<Mutex<Inbox>>,
) -> anyhow::Result<Vec<zenoh::pubsub::Subscriber<()>>> {
    let mut subs = Vec::new();
    for (key, kind) in [
        (keys::pose(robot), 0),
        (keys::contact(robot), 1),
        (keys::path(robot), 2),
    ] {
        let inbox = Arc::clone(inbox);
        let robot = robot.clone();
        subs.push(
            session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    // The estimates in whichever encoding the estimator was told (`--encoding`).
                    let codec = cpe_runtime::publish::codec_of(sample.encoding());
                    let Ok(mut inbox) = inbox.lock() else { return };
                    match kind {
                        0 => {
                            if let Ok(p) = codec.decode::<PoseMsg>(&bytes) {
                                inbox.pose = Some(p);
                                inbox.estimates += 1;
                            }
                        }
                        1 => {
                            if let Ok(c) = codec.decode::<ContactMsg>(&bytes) {
                                inbox.contact = Some(c);
                            }
                        }
                        _ => {
                            inbox.paths_received += 1;
                            match serde_json::from_slice::<PathMsg>(&bytes) {
                                Ok(path) => inbox.path = Some(path),
                                Err(e) => {
                                    inbox.paths_refused += 1;
                                    tracing::warn!(%robot, cause = %e, "a path on cpe/<robot>/path that is not a path: refused");
                                }
                            }
                        }
                    }
                })
                .await
                .zenoh_context(|| format!("cannot subscribe to {key}"))?,
        );
    }
    Ok(subs)
}

/// `cpe-pusher run` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The robot to push with (default: the config's `[robot] id`).
    #[arg(long, value_name = "ID")]
    pub robot: Option<RobotId>,
    /// The robot's configuration (TOML): its geometry, `[limits]` and depth prior.
    #[arg(long, value_name = "FILE", required = true)]
    pub config: PathBuf,
    /// A path to push along at once (JSON, a `PathMsg`); else wait for one on
    /// `cpe/<robot>/path`.
    #[arg(long, value_name = "FILE")]
    pub path: Option<PathBuf>,
    /// Control ticks (commands on `cmd`) per second, 10–50.
    #[arg(long, value_name = "HZ", default_value_t = 20.0)]
    pub rate_hz: f64,
    /// Exit once the push ends (done: status 0; failed: status 1) instead of waiting for the
    /// next path.
    #[arg(long)]
    pub exit_when_done: bool,
    /// How often `status` is published.
    #[command(flatten)]
    pub status: StatusArgs,
    /// Zenoh session flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Load the config and the path, open the session, run until Ctrl-C (or the push's end with
/// `--exit-when-done`). A failed push with `--exit-when-done` is an error.
pub async fn run_cli(args: RunArgs, cancel: CancellationToken) -> anyhow::Result<()> {
    let config = RobotConfig::load(&args.config)
        .with_context(|| format!("--config {}", args.config.display()))?;
    let path = match &args.path {
        Some(file) => {
            let text = std::fs::read_to_string(file)
                .with_context(|| format!("cannot read --path {}", file.display()))?;
            Some(
                PathMsg::from_json_str(&text)
                    .with_context(|| format!("--path {}", file.display()))?,
            )
        }
        None => None,
    };
    let base = RunOptions::new(config);
    let opts = RunOptions {
        robot: args.robot.clone().unwrap_or(base.robot.clone()),
        path,
        rate_hz: args.rate_hz,
        exit_when_done: args.exit_when_done,
        status_interval: args.status.status_interval,
        ..base
    };
    // No Zenoh flag: a peer connecting to the robot's router (the bridge) on 127.0.0.1:7447.
    let zenoh = args
        .zenoh
        .clone()
        .or_default_for(cpe_runtime::zenoh_args::Role::ConnectsToRouter);
    let Some(session) = zenoh.open_until_cancelled(&cancel).await? else {
        return Ok(());
    };
    let result = run(session.clone(), opts, cancel).await;
    if let Err(e) = session.close().await {
        tracing::debug!(cause = %e, "closing the zenoh session");
    }
    let report = result?;
    anyhow::ensure!(
        !args.exit_when_done || report.failed == 0,
        "the push failed: {}",
        report
            .last
            .as_ref()
            .and_then(|m| m.reason.clone())
            .unwrap_or_else(|| "no reason given".into())
    );
    Ok(())
}
