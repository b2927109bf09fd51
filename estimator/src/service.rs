//! `cpe-estimator run`: the estimation core as a Zenoh service, for one or many robots.
//!
//! Data flow per robot (all keys under `cpe/<robot>/`, interface §2):
//!
//! ```text
//! raw (RawMsg JSON) ──callback──▶ RobotState::on_raw ── Estimator::step ──▶ torque, pose, contact
//!                                        │                                   (pre-declared publishers)
//!                                        └── newest outputs ──▶ queryable `latest`
//! status task (≈1 Hz) ──▶ status          liveliness token ──▶ alive/estimator
//! ```
//!
//! * [`run`] declares, per robot, a **callback** subscriber on `raw` (no channel that can fill
//!   and block or drop; the estimator runs directly on the receive path, which is cheaper than a
//!   task hop per sample), three publishers, a queryable on the exact `latest` key (so a query
//!   on `cpe/*/latest` gets one reply per robot), a liveliness token and a status publisher.
//! * Outputs use [`OutputCongestion::Block`] by default: nothing the estimator publishes is
//!   dropped silently; a stalled consumer applies back-pressure instead. Whatever this service
//!   does drop (undecodable payloads, failed `put`s) is counted in `status` and logged at ERROR.
//! * [`RunArgs`] and [`run_cli`] are the command line; `main` stays thin.
//!
//! The per-robot logic is in [`robot`], free of Zenoh, and unit-tested there.

pub mod robot;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_bridge::msg::{keys, ENCODING_JSON};
use cpe_bridge::net::ZenohArgs;
use serde::{Deserialize, Serialize};
use tokio_util::sync::CancellationToken;
use tracing::{debug, error, info, trace, warn};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use crate::config::RobotConfig;
use crate::core::PipelineKind;
pub use robot::{Decimation, Dropped, Published, RobotState};

/// Congestion control of the estimator's outputs (`torque`, `pose`, `contact`, `status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OutputCongestion {
    /// Never drop: a consumer that cannot keep up slows the estimator down (and, through
    /// `raw`'s own blocking, the bridge). Zenoh closes a link blocked for more than
    /// `queue/congestion_control/block/wait_before_close` (5 s by default).
    #[default]
    Block,
    /// Let Zenoh drop outputs after `wait_before_drop` (1 ms) when a link is congested. Zenoh
    /// does not report these drops, so they cannot be counted: use only for telemetry you can lose.
    Drop,
}

impl OutputCongestion {
    fn zenoh(self) -> CongestionControl {
        match self {
            Self::Block => CongestionControl::Block,
            Self::Drop => CongestionControl::Drop,
        }
    }
}

/// Options of the estimator service.
#[derive(Debug, Clone)]
pub struct ServiceOptions {
    /// Observer pipeline for robots whose config names none (`[estimator] pipeline`).
    pub pipeline: PipelineKind,
    /// Pipeline for every robot, whatever its config says (`--pipeline`).
    pub pipeline_override: Option<PipelineKind>,
    /// Publish every n-th output per key.
    pub decimation: Decimation,
    /// Congestion control of the outputs.
    pub output_congestion: OutputCongestion,
    /// Period of `status`.
    pub status_period: Duration,
}

impl Default for ServiceOptions {
    fn default() -> Self {
        Self {
            pipeline: PipelineKind::DEFAULT,
            pipeline_override: None,
            decimation: Decimation::default(),
            output_congestion: OutputCongestion::default(),
            status_period: Duration::from_secs(1),
        }
    }
}

/// Sample rates over the last status period, Hz.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Rates {
    /// Raw samples estimated per second.
    pub samples_hz: f64,
    /// `torque` messages per second.
    pub torque_hz: f64,
    /// `pose` messages per second.
    pub pose_hz: f64,
    /// `contact` messages per second.
    pub contact_hz: f64,
}

/// `cpe/<robot>/status` of the estimator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorStatus {
    /// Always `"estimator"`.
    pub service: String,
    /// Robot id.
    pub robot: String,
    /// Observer pipeline.
    pub pipeline: String,
    /// Samples estimated.
    pub samples: u64,
    /// Samples lost upstream (seq gaps).
    pub lost: u64,
    /// Estimator restarts (seq going backwards, large time gaps: a restarted bridge).
    pub resets: u64,
    /// Messages this service dropped, by reason.
    pub dropped: Dropped,
    /// Raw payloads that were not a JSON `RawMsg`.
    pub bad_payloads: u64,
    /// Outputs published per key.
    pub published: Published,
    /// Contacts detected.
    pub contacts: u64,
    /// Whether the newest estimate is in contact.
    pub in_contact: bool,
    /// Rates over the last status period.
    pub rates: Rates,
    /// Seconds since the service started.
    pub uptime_s: f64,
}

/// One robot's Zenoh side: its state and its pre-declared publishers.
struct RobotIo {
    state: Mutex<RobotState>,
    torque: zenoh::pubsub::Publisher<'static>,
    pose: zenoh::pubsub::Publisher<'static>,
    contact: zenoh::pubsub::Publisher<'static>,
}

fn lock(m: &Mutex<RobotState>) -> MutexGuard<'_, RobotState> {
    // A panic while holding the lock leaves counters that are still meaningful.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl RobotIo {
    /// The per-sample path: runs on Zenoh's receive path, inside the subscriber callback.
    fn on_raw(&self, sample: &zenoh::sample::Sample) {
        let payload = sample.payload().to_bytes();
        let mut st = lock(&self.state);
        let emit = match st.on_raw(&payload) {
            Ok(emit) => emit,
            Err(e) => {
                if st.bad_payloads == 1 {
                    error!(robot = %st.id, key = %sample.key_expr(), cause = %e, "dropped a raw payload (counted in status.dropped.bad_payload)");
                }
                return;
            }
        };
        trace!(robot = %st.id, samples = st.stats().samples, "estimated a sample");
        let st = &mut *st;
        // Contact first: it is the product, and the one a robot controller waits for.
        if emit.contact {
            put(
                &self.contact,
                &st.contact_json,
                &mut st.dropped,
                &mut st.published.contact,
                &st.id,
            );
        }
        if emit.torque {
            put(
                &self.torque,
                &st.torque_json,
                &mut st.dropped,
                &mut st.published.torque,
                &st.id,
            );
        }
        if emit.pose {
            put(
                &self.pose,
                &st.pose_json,
                &mut st.dropped,
                &mut st.published.pose,
                &st.id,
            );
        }
    }
}

fn put(
    publisher: &zenoh::pubsub::Publisher<'static>,
    json: &[u8],
    dropped: &mut Dropped,
    published: &mut u64,
    robot: &str,
) {
    match publisher.put(json).wait() {
        Ok(()) => *published += 1,
        Err(e) => {
            dropped.publish_error += 1;
            if dropped.publish_error == 1 {
                error!(robot, key = %publisher.key_expr(), cause = %e, "dropped an output (counted in status.dropped.publish_error)");
            }
        }
    }
}

/// Counters at the previous status tick, for rates and for logging what changed.
#[derive(Debug, Clone, Copy, Default)]
struct Previous {
    samples: u64,
    lost: u64,
    resets: u64,
    dropped: u64,
    published: Published,
}

fn status_of(st: &RobotState, prev: &mut Previous, dt_s: f64, uptime_s: f64) -> EstimatorStatus {
    let stats = st.stats();
    let per_s = |now: u64, before: u64| {
        if dt_s > 0.0 {
            now.saturating_sub(before) as f64 / dt_s
        } else {
            0.0
        }
    };
    let rates = Rates {
        samples_hz: per_s(stats.samples, prev.samples),
        torque_hz: per_s(st.published.torque, prev.published.torque),
        pose_hz: per_s(st.published.pose, prev.published.pose),
        contact_hz: per_s(st.published.contact, prev.published.contact),
    };
    if stats.lost > prev.lost {
        warn!(robot = %st.id, lost = stats.lost - prev.lost, total_lost = stats.lost, "samples lost upstream (seq gaps)");
    }
    if stats.resets > prev.resets {
        warn!(robot = %st.id, resets = stats.resets, "estimator restarted (the sample stream restarted)");
    }
    if st.dropped.total() > prev.dropped {
        error!(robot = %st.id, dropped = st.dropped.total() - prev.dropped, bad_payload = st.dropped.bad_payload, publish_error = st.dropped.publish_error, "messages dropped by the estimator");
    }
    *prev = Previous {
        samples: stats.samples,
        lost: stats.lost,
        resets: stats.resets,
        dropped: st.dropped.total(),
        published: st.published,
    };
    EstimatorStatus {
        service: "estimator".to_owned(),
        robot: st.id.clone(),
        pipeline: st.pipeline.name().to_owned(),
        samples: stats.samples,
        lost: stats.lost,
        resets: stats.resets,
        dropped: st.dropped,
        bad_payloads: st.bad_payloads,
        published: st.published,
        contacts: stats.contacts,
        in_contact: st.in_contact(),
        rates,
        uptime_s,
    }
}

/// The pipeline a robot runs: `--pipeline`, else its config's, else the service default.
pub fn pipeline_for(cfg: &RobotConfig, opts: &ServiceOptions) -> anyhow::Result<PipelineKind> {
    if let Some(p) = opts.pipeline_override {
        return Ok(p);
    }
    match &cfg.estimator.pipeline {
        Some(name) => name.parse().map_err(|e: String| {
            anyhow::anyhow!("robot {}: key `estimator.pipeline`: {e}", cfg.robot.id)
        }),
        None => Ok(opts.pipeline),
    }
}

/// Serve every robot in `robots` until `cancel` fires, then drain and return.
///
/// Robot ids come from each config's `robot.id`; a duplicate id is an error. The session is
/// not closed: the caller owns it.
pub async fn run(
    session: zenoh::Session,
    robots: Vec<RobotConfig>,
    opts: ServiceOptions,
    cancel: CancellationToken,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        !robots.is_empty(),
        "no robot configured: give at least one --config"
    );
    let mut ids = std::collections::BTreeSet::new();
    for cfg in &robots {
        anyhow::ensure!(
            ids.insert(cfg.robot.id.clone()),
            "duplicate robot id {:?} (key `robot.id`)",
            cfg.robot.id
        );
        zenoh::key_expr::KeyExpr::try_from(keys::raw(&cfg.robot.id)).map_err(|e| {
            anyhow::anyhow!(
                "robot id {:?} (key `robot.id`) is not usable in a Zenoh key: {e}",
                cfg.robot.id
            )
        })?;
    }
    let started = Instant::now();
    let congestion = opts.output_congestion.zenoh();
    let json = || zenoh::bytes::Encoding::from(ENCODING_JSON);
    let zerr = |what: String| move |e: zenoh::Error| anyhow::anyhow!("cannot declare {what}: {e}");

    let mut ios = Vec::with_capacity(robots.len());
    let mut subscribers = Vec::with_capacity(robots.len());
    let mut queryables = Vec::with_capacity(robots.len());
    let mut tokens = Vec::with_capacity(robots.len());
    let mut status_pubs = Vec::with_capacity(robots.len());
    for cfg in &robots {
        let id = cfg.robot.id.as_str();
        let pipeline = pipeline_for(cfg, &opts)?;
        let io = Arc::new(RobotIo {
            state: Mutex::new(RobotState::new(cfg, pipeline, opts.decimation)),
            torque: cpe_bridge::outlet::json_publisher(&session, keys::torque(id), congestion)
                .await?,
            pose: cpe_bridge::outlet::json_publisher(&session, keys::pose(id), congestion).await?,
            contact: cpe_bridge::outlet::json_publisher(&session, keys::contact(id), congestion)
                .await?,
        });
        status_pubs.push(
            cpe_bridge::outlet::json_publisher(
                &session,
                keys::status(id),
                CongestionControl::Block,
            )
            .await?,
        );
        let latest_key = keys::latest(id);
        let q_io = Arc::clone(&io);
        let reply_key = latest_key.clone();
        queryables.push(
            session
                .declare_queryable(latest_key.clone())
                .callback(move |query| {
                    let latest = lock(&q_io.state).latest_json();
                    let sent = match latest {
                        Some(bytes) => query
                            .reply(reply_key.clone(), bytes)
                            .encoding(json())
                            .wait(),
                        None => query
                            .reply_err(format!(
                                "{{\"error\":\"no sample received yet on {}\"}}",
                                reply_key.replace("/latest", "/raw")
                            ))
                            .encoding(json())
                            .wait(),
                    };
                    if let Err(e) = sent {
                        warn!(key = %reply_key, cause = %e, "cannot answer a latest query");
                    }
                })
                .await
                .map_err(zerr(latest_key))?,
        );
        let s_io = Arc::clone(&io);
        subscribers.push(
            session
                .declare_subscriber(keys::raw(id))
                .callback(move |sample| s_io.on_raw(&sample))
                .await
                .map_err(zerr(keys::raw(id)))?,
        );
        tokens.push(
            session
                .liveliness()
                .declare_token(keys::alive(id, "estimator"))
                .await
                .map_err(zerr(keys::alive(id, "estimator")))?,
        );
        info!(robot = id, pipeline = pipeline.name(), "serving robot");
        ios.push(io);
    }
    info!(robots = ios.len(), zid = %session.zid(), "estimator service running");

    let mut prev = vec![Previous::default(); ios.len()];
    let mut last_tick = Instant::now();
    let mut interval = tokio::time::interval(opts.status_period);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    interval.tick().await;
    let publish_status = |prev: &mut [Previous], last_tick: &mut Instant| {
        let now = Instant::now();
        let dt_s = now.duration_since(*last_tick).as_secs_f64();
        *last_tick = now;
        let uptime_s = started.elapsed().as_secs_f64();
        for ((io, p), publisher) in ios.iter().zip(prev.iter_mut()).zip(&status_pubs) {
            let status = status_of(&lock(&io.state), p, dt_s, uptime_s);
            match serde_json::to_vec(&status) {
                Ok(bytes) => {
                    if let Err(e) = publisher.put(bytes).wait() {
                        warn!(robot = %status.robot, cause = %e, "cannot publish status");
                    }
                }
                Err(e) => warn!(robot = %status.robot, cause = %e, "cannot encode status"),
            }
        }
    };
    loop {
        tokio::select! {
            _ = cancel.cancelled() => break,
            _ = interval.tick() => publish_status(&mut prev, &mut last_tick),
        }
    }

    // Drain: stop the input first, so that every sample received is estimated and published,
    // then report the final counters and withdraw the rest.
    info!("estimator service stopping");
    for sub in subscribers {
        if let Err(e) = sub.undeclare().await {
            debug!(cause = %e, "undeclare subscriber");
        }
    }
    publish_status(&mut prev, &mut last_tick);
    for q in queryables {
        if let Err(e) = q.undeclare().await {
            debug!(cause = %e, "undeclare queryable");
        }
    }
    for t in tokens {
        if let Err(e) = t.undeclare().await {
            debug!(cause = %e, "undeclare liveliness token");
        }
    }
    for io in &ios {
        let st = lock(&io.state);
        let stats = st.stats();
        info!(robot = %st.id, samples = stats.samples, lost = stats.lost, dropped = st.dropped.total(), "robot done");
    }
    Ok(())
}

/// `cpe-estimator run` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Robot configuration (TOML), or a folder of `*.toml` configs (repeatable).
    #[arg(long = "config", value_name = "FILE|DIR", required = true)]
    pub config: Vec<PathBuf>,
    /// Observer pipeline for every robot (paper, coupled or kalman); overrides the configs.
    #[arg(long)]
    pub pipeline: Option<PipelineKind>,
    /// Publish every N-th torque.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub decimate_torque: u32,
    /// Publish every N-th pose.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub decimate_pose: u32,
    /// Publish every N-th contact (contact state changes are always published at once).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub decimate_contact: u32,
    /// Congestion control of the outputs.
    #[arg(long, value_enum, default_value_t = OutputCongestion::Block)]
    pub output_congestion: OutputCongestion,
    /// Period of `status`, ms.
    #[arg(long, value_name = "MS", default_value_t = 1000, value_parser = clap::value_parser!(u64).range(10..))]
    pub status_period_ms: u64,
    /// Zenoh session flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

impl RunArgs {
    /// The service options these flags describe.
    pub fn options(&self) -> ServiceOptions {
        ServiceOptions {
            pipeline: PipelineKind::DEFAULT,
            pipeline_override: self.pipeline,
            decimation: Decimation {
                torque: self.decimate_torque,
                pose: self.decimate_pose,
                contact: self.decimate_contact,
            },
            output_congestion: self.output_congestion,
            status_period: Duration::from_millis(self.status_period_ms),
        }
    }
}

/// Load every config: files as given, folders as their `*.toml` files in name order.
pub fn load_configs(paths: &[PathBuf]) -> anyhow::Result<Vec<RobotConfig>> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(path)
                .with_context(|| format!("cannot read config folder {}", path.display()))?
                .filter_map(|entry| entry.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|ext| ext == "toml") && p.is_file())
                .collect();
            found.sort();
            anyhow::ensure!(
                !found.is_empty(),
                "config folder {} holds no *.toml file",
                path.display()
            );
            files.extend(found);
        } else {
            files.push(path.clone());
        }
    }
    files.iter().map(|f| load_one(f)).collect()
}

fn load_one(path: &Path) -> anyhow::Result<RobotConfig> {
    Ok(RobotConfig::load(path)?)
}

/// `cpe-estimator run`: load the configs, open the session, serve until `cancel`.
pub async fn run_cli(args: RunArgs, cancel: CancellationToken) -> anyhow::Result<()> {
    let robots = load_configs(&args.config)?;
    let opts = args.options();
    for cfg in &robots {
        pipeline_for(cfg, &opts)?;
    }
    // A client waits here for its router (retrying forever); Ctrl-C/SIGTERM still ends it.
    let Some(session) = args.zenoh.open_until_cancelled(&cancel).await? else {
        return Ok(());
    };
    let result = run(session.clone(), robots, opts, cancel).await;
    if let Err(e) = session.close().await {
        debug!(cause = %e, "closing the zenoh session");
    }
    result
}
