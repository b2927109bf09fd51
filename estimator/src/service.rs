//! `cpe-estimator run`: the estimation core as a Zenoh service, for one or many robots.
//!
//! Data flow per robot (all keys under `cpe/<robot>/`, docs/interface.md §2):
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
//! * Nothing waits in silence: a robot whose `raw` has brought nothing after
//!   [`ServiceOptions::silence_warn_after`] is said once at WARN, with the key, where the
//!   session listens and connects, and the robots whose bridges *are* up (a `--robot` that is
//!   not the config's `robot.id`); its first sample is said at INFO. Every [`PROGRESS_EVERY`]
//!   at most, a robot whose counts changed gets one INFO line (samples in, estimates out,
//!   contacts).
//! * [`RunArgs`] and [`run_cli`] are the command line; `main` stays thin. With no Zenoh flag
//!   the service is a peer connecting to the robot's router, `tcp/127.0.0.1:7447`.
//!
//! The per-robot logic is in [`robot`], free of Zenoh, and unit-tested there.

pub mod robot;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::codec::Codec;
use cpe_protocol::config::RobotConfig;
use cpe_protocol::keys::{self, Topic};
use cpe_protocol::msg::ENCODING_JSON;
use cpe_protocol::status::{Dropped, EstimatorStatus, Published, Rates, StatusMsg};
use cpe_runtime::publish::{
    advanced_publisher, json_publisher, liveliness_token, put_json_or_warn, Recovery,
};
use cpe_runtime::zenoh_args::Role;
use cpe_runtime::{StatusArgs, ZenohArgs, ZenohContext};
use tokio_util::sync::CancellationToken;
use tracing::{debug, error, info, trace, warn};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use crate::core::PipelineKind;
pub use robot::{Decimation, RobotState};

/// Congestion control of the estimator's outputs (`torque`, `pose`, `contact`).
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
    /// Pipeline for every robot, whatever its config says (`--pipeline`); else each config's
    /// `[estimator] pipeline`, else [`PipelineKind::DEFAULT`].
    pub pipeline_override: Option<PipelineKind>,
    /// Publish every n-th output per key.
    pub decimation: Decimation,
    /// Encoding of `torque`, `pose` and `contact` (`latest` and `status` stay JSON).
    pub encoding: Codec,
    /// Encoding of the `batch/…` messages.
    pub batch_encoding: Codec,
    /// Samples per `batch/…` message (0: no batches). A partial batch goes out within two
    /// [`BATCH_FLUSH_AFTER`] of its last sample, and at the end.
    pub batch_samples: usize,
    /// Samples of `batch/contact` and of `batch/pose` each kept, in whole batches (0: none).
    pub batch_cache_samples: usize,
    /// Congestion control of the outputs.
    pub output_congestion: OutputCongestion,
    /// Period of `status`.
    pub status_interval: Duration,
    /// Samples of `contact` and of `pose` each kept for subscribers that missed them (a lab
    /// logger behind a cut link) or that join late; 0 keeps none. `torque` is never kept: a
    /// lab subscriber only counts what it missed of it.
    pub cache_samples: usize,
    /// WARN when samples are lost upstream (at once, then at most every [`LOST_WARN_EVERY`]);
    /// off, they are only counted in `status.lost` (the demo, whose simulated firmware drops
    /// samples on purpose, shows them in its status line instead).
    pub warn_lost: bool,
    /// WARN when a robot's `raw` has brought nothing for this long (once; INFO when the first
    /// sample comes); `None`: never.
    pub silence_warn_after: Option<Duration>,
}

impl Default for ServiceOptions {
    fn default() -> Self {
        Self {
            pipeline_override: None,
            decimation: Decimation::default(),
            encoding: Codec::Json,
            batch_encoding: Codec::Cbor,
            batch_samples: DEFAULT_BATCH_SAMPLES,
            batch_cache_samples: DEFAULT_CACHE_SAMPLES,
            output_congestion: OutputCongestion::default(),
            status_interval: Duration::from_secs(1),
            cache_samples: DEFAULT_CACHE_SAMPLES,
            warn_lost: true,
            silence_warn_after: Some(SILENCE_WARN_AFTER),
        }
    }
}

/// Default of [`ServiceOptions::silence_warn_after`].
pub const SILENCE_WARN_AFTER: Duration = Duration::from_secs(4);

/// The shortest time between two progress lines of a robot (INFO, only when its counts
/// changed).
pub const PROGRESS_EVERY: Duration = Duration::from_secs(5);

/// Default of `--cache-samples`: 30 s of `contact` and of `pose` at 1 kHz, the longest lab-link
/// outage after which a lab recording is still complete (docs/interface.md, "Lossy links").
pub const DEFAULT_CACHE_SAMPLES: usize = 30_000;

/// Default of `--batch-samples`: 50 ms of samples at 1 kHz per `batch/…` message.
pub const DEFAULT_BATCH_SAMPLES: usize = 50;

/// How often the partial batches are looked at: one that no sample has filled since the last look
/// is published, 100–200 ms after its last sample (a robot that stopped sending still has its
/// last samples in the lab's recording).
pub const BATCH_FLUSH_AFTER: Duration = Duration::from_millis(100);

/// Period of the outputs' heartbeat (their last sequence number): a subscriber learns within
/// this time that it missed the last samples before a silence.
pub const HEARTBEAT: Duration = Duration::from_millis(250);

/// Counters of what a robot's outputs did, updated after each `put` (outside the lock).
#[derive(Debug, Default)]
struct Puts {
    torque: AtomicU64,
    pose: AtomicU64,
    contact: AtomicU64,
    errors: AtomicU64,
}

impl Puts {
    fn published(&self) -> Published {
        Published {
            torque: self.torque.load(Ordering::Relaxed),
            pose: self.pose.load(Ordering::Relaxed),
            contact: self.contact.load(Ordering::Relaxed),
        }
    }
}

/// One robot's Zenoh side: its state and its pre-declared publishers.
struct RobotIo {
    state: Mutex<RobotState>,
    /// Held from the end of a sample's estimation to the end of its puts (see `on_raw`).
    publish_turn: Mutex<()>,
    puts: Puts,
    torque: zenoh_ext::AdvancedPublisher<'static>,
    pose: zenoh_ext::AdvancedPublisher<'static>,
    contact: zenoh_ext::AdvancedPublisher<'static>,
    /// `batch/torque`, `batch/pose`, `batch/contact`; `None` without batches.
    batches: Option<BatchPublishers>,
    /// Samples estimated when a batch was last published or looked at by the flush.
    batch_mark: AtomicU64,
}

/// The three batch publishers of a robot.
struct BatchPublishers {
    torque: zenoh_ext::AdvancedPublisher<'static>,
    pose: zenoh_ext::AdvancedPublisher<'static>,
    contact: zenoh_ext::AdvancedPublisher<'static>,
}

fn lock(m: &Mutex<RobotState>) -> MutexGuard<'_, RobotState> {
    // A panic while holding the lock leaves counters that are still meaningful.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl RobotIo {
    /// The per-sample path: runs on Zenoh's receive path, inside the subscriber callback. The
    /// lock is held only to step and encode; the `put`s happen after it is released.
    fn on_raw(&self, sample: &zenoh::sample::Sample) {
        let payload = sample.payload().to_bytes();
        // The outputs' sequence numbers (zenoh-ext) must follow the samples' order: a
        // subscriber that recovers missed samples delivers them by sequence number. Should
        // zenoh ever run this callback on two threads at once (raw arriving over two links),
        // the publish turn is taken before the state is released, so puts keep the order in
        // which the samples were estimated.
        let (emit, _turn) = {
            let mut st = lock(&self.state);
            match st.on_raw(&payload) {
                Ok(emit) => {
                    trace!(robot = %st.id, samples = st.stats().samples, "estimated a sample");
                    let turn = match self.publish_turn.try_lock() {
                        Ok(turn) => turn,
                        Err(_) => {
                            static SAID: std::sync::Once = std::sync::Once::new();
                            SAID.call_once(|| {
                                warn!(robot = %st.id, "raw samples arrive on two threads at once; their outputs are published in order")
                            });
                            self.publish_turn
                                .lock()
                                .unwrap_or_else(|poisoned| poisoned.into_inner())
                        }
                    };
                    (emit, turn)
                }
                Err(e) => {
                    if st.bad_payloads == 1 {
                        error!(robot = %st.id, key = %sample.key_expr(), cause = %e, "dropped a raw payload (counted in status.dropped.bad_payload)");
                    }
                    return;
                }
            }
        };
        // Contact first: it is the product, and the one a robot controller waits for.
        for (publisher, payload, counter) in [
            (&self.contact, emit.contact, &self.puts.contact),
            (&self.torque, emit.torque, &self.puts.torque),
            (&self.pose, emit.pose, &self.puts.pose),
        ] {
            let Some(payload) = payload else { continue };
            self.put(publisher, payload, Some(counter));
        }
        if let Some(batches) = emit.batches {
            self.put_batches(batches);
        }
    }

    fn put(
        &self,
        publisher: &zenoh_ext::AdvancedPublisher<'static>,
        payload: Vec<u8>,
        counter: Option<&AtomicU64>,
    ) {
        match publisher.put(payload).wait() {
            Ok(()) => {
                if let Some(counter) = counter {
                    counter.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(e) => {
                if self.puts.errors.fetch_add(1, Ordering::Relaxed) == 0 {
                    error!(key = %publisher.key_expr(), cause = %e, "dropped an output (counted in status.dropped.publish_error)");
                }
            }
        }
    }

    /// Publish encoded batches (called with the publish turn held, or from the flush).
    fn put_batches(&self, b: crate::service::robot::BatchEmit) {
        let Some(p) = &self.batches else { return };
        self.put(&p.contact, b.contact, None);
        self.put(&p.pose, b.pose, None);
        self.put(&p.torque, b.torque, None);
    }

    /// Publish the partial batches when no sample came since the last look (see
    /// [`BATCH_FLUSH_AFTER`]), or at once with `force` (at the end).
    fn flush_batches(&self, force: bool) {
        if self.batches.is_none() {
            return;
        }
        let (taken, _turn) = {
            let mut st = lock(&self.state);
            let samples = st.stats().samples;
            let before = self.batch_mark.swap(samples, Ordering::Relaxed);
            if samples != before && !force {
                return;
            }
            let turn = self
                .publish_turn
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            (st.take_batches(), turn)
        };
        if let Some(b) = taken {
            self.put_batches(b);
        }
    }

    fn dropped(&self, st: &RobotState) -> Dropped {
        Dropped {
            bad_payload: st.bad_payloads,
            publish_error: self.puts.errors.load(Ordering::Relaxed),
        }
    }
}

/// How often the WARN about samples lost upstream may repeat (the first loss is said at once).
pub const LOST_WARN_EVERY: Duration = Duration::from_secs(60);

/// Counters at the previous status tick, for rates and for logging what changed.
#[derive(Debug, Clone, Copy, Default)]
struct Previous {
    samples: u64,
    resets: u64,
    dropped: u64,
    published: Published,
    /// Lost samples already reported, and when.
    lost_said: u64,
    lost_said_at: Option<Instant>,
}

/// What the service has said about one robot's input and progress.
#[derive(Debug, Clone, Copy, Default)]
struct Said {
    /// The "nothing on raw" warning was given.
    silence: bool,
    /// The first sample was seen.
    first_sample: bool,
    /// When the last progress line was logged, and the samples, outputs and contacts it showed.
    progress_at: Option<Instant>,
    progress: (u64, u64, u64),
}

fn status_of(
    io: &RobotIo,
    prev: &mut Previous,
    dt_s: f64,
    uptime_s: f64,
    warn_lost: bool,
) -> EstimatorStatus {
    let st = lock(&io.state);
    let stats = st.stats();
    let published = io.puts.published();
    let dropped = io.dropped(&st);
    let per_s = |now: u64, before: u64| {
        if dt_s > 0.0 {
            now.saturating_sub(before) as f64 / dt_s
        } else {
            0.0
        }
    };
    let rates = Rates {
        samples_hz: per_s(stats.samples, prev.samples),
        torque_hz: per_s(published.torque, prev.published.torque),
        pose_hz: per_s(published.pose, prev.published.pose),
        contact_hz: per_s(published.contact, prev.published.contact),
    };
    // Samples lost upstream: said at once the first time, then at most every LOST_WARN_EVERY
    // (a robot that loses a sample now and then must not fill the log; status counts them all).
    let now = Instant::now();
    if warn_lost
        && stats.lost > prev.lost_said
        && prev
            .lost_said_at
            .is_none_or(|t| now.duration_since(t) >= LOST_WARN_EVERY)
    {
        warn!(robot = %st.id, lost = stats.lost - prev.lost_said, total_lost = stats.lost,
            "samples lost upstream (seq gaps; counted in status.lost)");
        prev.lost_said = stats.lost;
        prev.lost_said_at = Some(now);
    }
    if stats.resets > prev.resets {
        warn!(robot = %st.id, resets = stats.resets, "estimator restarted (the sample stream restarted)");
    }
    if dropped.total() > prev.dropped {
        error!(robot = %st.id, dropped = dropped.total() - prev.dropped, bad_payload = dropped.bad_payload, publish_error = dropped.publish_error, "messages dropped by the estimator");
    }
    prev.samples = stats.samples;
    prev.resets = stats.resets;
    prev.dropped = dropped.total();
    prev.published = published;
    EstimatorStatus {
        robot: st.id.clone(),
        pipeline: st.pipeline,
        samples: stats.samples,
        lost: stats.lost,
        resets: stats.resets,
        dropped,
        bad_payloads: st.bad_payloads,
        published,
        contacts: stats.contacts,
        in_contact: st.in_contact(),
        rates,
        uptime_s,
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
            cfg.robot.id.as_str()
        );
    }
    let started = Instant::now();
    let congestion = opts.output_congestion.zenoh();
    let json = || zenoh::bytes::Encoding::from(ENCODING_JSON);
    // Every output carries a sequence number, so that a subscriber knows what it missed;
    // contact and pose are also kept, so that it can fetch them again.
    let kept = Recovery {
        cache_samples: opts.cache_samples,
        heartbeat: HEARTBEAT,
    };
    let counted = Recovery {
        cache_samples: 0,
        heartbeat: HEARTBEAT,
    };
    // The batches keep as many samples as the per-sample caches, in fewer messages.
    let kept_batches = Recovery {
        cache_samples: opts.batch_cache_samples.div_ceil(opts.batch_samples.max(1)),
        heartbeat: HEARTBEAT,
    };
    let per_sample = zenoh::bytes::Encoding::from(opts.encoding.mime());
    let batched = zenoh::bytes::Encoding::from(opts.batch_encoding.mime());

    let mut ios = Vec::with_capacity(robots.len());
    let mut subscribers = Vec::with_capacity(robots.len());
    let mut queryables = Vec::with_capacity(robots.len());
    let mut tokens = Vec::with_capacity(robots.len());
    let mut status_pubs = Vec::with_capacity(robots.len());
    for cfg in &robots {
        let id = &cfg.robot.id;
        let pipeline = cfg.pipeline(opts.pipeline_override);
        let publisher = |topic: Topic, recovery: Recovery| {
            let encoding = if matches!(
                topic,
                Topic::TorqueBatch | Topic::PoseBatch | Topic::ContactBatch
            ) {
                batched.clone()
            } else {
                per_sample.clone()
            };
            advanced_publisher(&session, topic.key(id), encoding, congestion, recovery)
        };
        let batches = if opts.batch_samples > 0 {
            Some(BatchPublishers {
                torque: publisher(Topic::TorqueBatch, counted).await?,
                pose: publisher(Topic::PoseBatch, kept_batches).await?,
                contact: publisher(Topic::ContactBatch, kept_batches).await?,
            })
        } else {
            None
        };
        let io = Arc::new(RobotIo {
            state: Mutex::new(RobotState::new(cfg, pipeline, opts.decimation).with_output(
                opts.encoding,
                opts.batch_samples,
                opts.batch_encoding,
            )),
            publish_turn: Mutex::new(()),
            puts: Puts::default(),
            torque: publisher(Topic::Torque, counted).await?,
            pose: publisher(Topic::Pose, kept).await?,
            contact: publisher(Topic::Contact, kept).await?,
            batches,
            batch_mark: AtomicU64::new(0),
        });
        status_pubs
            .push(json_publisher(&session, keys::status(id), CongestionControl::Block).await?);
        let latest_key = keys::latest(id);
        let raw_key = keys::raw(id);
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
                                "{{\"error\":\"no sample received yet on {raw_key}\"}}"
                            ))
                            .encoding(json())
                            .wait(),
                    };
                    if let Err(e) = sent {
                        warn!(key = %reply_key, cause = %e, "cannot answer a latest query");
                    }
                })
                .await
                .zenoh_context(|| format!("cannot declare the queryable {latest_key}"))?,
        );
        let s_io = Arc::clone(&io);
        subscribers.push(
            session
                .declare_subscriber(keys::raw(id))
                .callback(move |sample| s_io.on_raw(&sample))
                .await
                .zenoh_context(|| format!("cannot subscribe to {}", keys::raw(id)))?,
        );
        // The token comes last: whoever waits for it knows the robot is served.
        tokens.push(liveliness_token(&session, keys::alive(id, "estimator")).await?);
        info!(robot = %id, pipeline = pipeline.name(), "serving robot");
        ios.push(io);
    }
    info!(robots = ios.len(), zid = %session.zid(), "estimator service running");

    let mut prev = vec![Previous::default(); ios.len()];
    let mut last_tick = Instant::now();
    let mut interval = tokio::time::interval(opts.status_interval);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    interval.tick().await;
    let publish_status = |prev: &mut [Previous], last_tick: &mut Instant| {
        let now = Instant::now();
        let dt_s = now.duration_since(*last_tick).as_secs_f64();
        *last_tick = now;
        let uptime_s = started.elapsed().as_secs_f64();
        ios.iter()
            .zip(prev.iter_mut())
            .map(|(io, p)| StatusMsg::Estimator(status_of(io, p, dt_s, uptime_s, opts.warn_lost)))
            .collect::<Vec<_>>()
    };
    let mut said = vec![Said::default(); ios.len()];
    let mut watch = tokio::time::interval(Duration::from_millis(500));
    watch.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut flush = tokio::time::interval(BATCH_FLUSH_AFTER);
    flush.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = cancel.cancelled() => break,
            _ = flush.tick(), if opts.batch_samples > 0 => {
                for io in &ios {
                    io.flush_batches(false);
                }
            }
            _ = interval.tick() => {
                publish_all(publish_status(&mut prev, &mut last_tick), &status_pubs).await;
            }
            _ = watch.tick() => {
                for (io, said) in ios.iter().zip(said.iter_mut()) {
                    watch_robot(&session, io, said, started, opts.silence_warn_after).await;
                }
            }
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
    for io in &ios {
        io.flush_batches(true);
    }
    publish_all(publish_status(&mut prev, &mut last_tick), &status_pubs).await;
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
        if stats.samples == 0 && st.bad_payloads == 0 {
            warn!(robot = %st.id, key = %keys::raw(&st.id), samples = 0,
                "robot done: no raw sample ever arrived on {}", keys::raw(&st.id));
        } else {
            info!(robot = %st.id, samples = stats.samples, lost = stats.lost, dropped = io.dropped(&st).total(), "robot done");
        }
    }
    Ok(())
}

/// Say what one robot's input is doing: WARN once when nothing came for `silence_after`
/// (naming the key, the session's endpoints and the robots whose bridges are up), INFO at the
/// first sample after that, and a progress line at most every [`PROGRESS_EVERY`] when the
/// counts changed.
async fn watch_robot(
    session: &zenoh::Session,
    io: &RobotIo,
    said: &mut Said,
    started: Instant,
    silence_after: Option<Duration>,
) {
    let (id, samples, contacts) = {
        let st = lock(&io.state);
        let stats = st.stats();
        (
            st.id.clone(),
            stats.samples + st.bad_payloads,
            stats.contacts,
        )
    };
    let published = io.puts.published();
    let outputs = published.torque + published.pose + published.contact;
    let raw = keys::raw(&id);
    if samples > 0 && !said.first_sample {
        said.first_sample = true;
        said.progress_at = Some(Instant::now());
        if said.silence {
            info!(robot = %id, key = %raw, "the first raw sample arrived; estimating");
        } else {
            debug!(robot = %id, key = %raw, "the first raw sample arrived");
        }
    }
    if let Some(after) = silence_after {
        if samples == 0 && !said.silence && started.elapsed() >= after {
            said.silence = true;
            let bridges = cpe_runtime::presence::alive_robots(session, "bridge").await;
            let others = if bridges.is_empty() {
                String::from("no bridge is up for any robot")
            } else if bridges.iter().any(|r| r == id.as_str()) {
                format!("the bridge of {id} is up (is its port or capture sending?)")
            } else {
                format!(
                    "bridges are up only for other robots: {} (is the bridge's --robot this \
                     config's robot.id?)",
                    bridges.join(", ")
                )
            };
            warn!(robot = %id, key = %raw,
                "no raw sample on {raw} after {} s: {others}; this session is {}",
                after.as_secs(), cpe_runtime::presence::whereabouts(session).await);
        }
    }
    let now_counts = (samples, outputs, contacts);
    if let Some(at) = said.progress_at {
        if now_counts != said.progress && at.elapsed() >= PROGRESS_EVERY {
            info!(robot = %id, samples, new = samples.saturating_sub(said.progress.0),
                torque = published.torque, pose = published.pose, contact = published.contact,
                contacts, "progress");
            said.progress = now_counts;
            said.progress_at = Some(Instant::now());
        }
    }
}

/// Publish each robot's status on its own publisher.
async fn publish_all(statuses: Vec<StatusMsg>, publishers: &[zenoh::pubsub::Publisher<'static>]) {
    for (status, publisher) in statuses.iter().zip(publishers) {
        put_json_or_warn(publisher, status).await;
    }
}

/// `cpe-estimator run` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Robot configuration (TOML), or a folder of `*.toml` configs (repeatable).
    #[arg(long = "config", value_name = "FILE|DIR", required = true)]
    pub config: Vec<PathBuf>,
    /// Observer pipeline for every robot (paper, coupled or kalman); overrides the configs.
    #[arg(long, value_name = "NAME")]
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
    /// Encoding of torque, pose and contact: json or cbor (latest and status are always JSON).
    /// Subscribers read it from each sample's encoding.
    #[arg(long, value_name = "NAME", default_value_t = Codec::Json)]
    pub encoding: Codec,
    /// Encoding of the batch/… messages: cbor or json.
    #[arg(long, value_name = "NAME", default_value_t = Codec::Cbor)]
    pub batch_encoding: Codec,
    /// Samples per cpe/<robot>/batch/{torque,pose,contact} message, every sample whatever the
    /// --decimate-* flags (0: no batches). A lab logger with --lean records from these.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_BATCH_SAMPLES)]
    pub batch_samples: usize,
    /// Samples of batch/contact and of batch/pose each kept for subscribers that missed them or
    /// join late, in whole batches (30000: 30 s at 1 kHz); 0 keeps none.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_CACHE_SAMPLES)]
    pub batch_cache_samples: usize,
    /// Samples of contact and of pose each kept for subscribers that missed them or join late
    /// (30000: 30 s at 1 kHz, about 32 MB per robot; 0 when every lab logger records the
    /// batches, `--lean`, whose own cache is --batch-cache-samples); 0 keeps none.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_CACHE_SAMPLES)]
    pub cache_samples: usize,
    /// How often `status` is published.
    #[command(flatten)]
    pub status: StatusArgs,
    /// Zenoh session flags.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

impl RunArgs {
    /// The service options these flags describe.
    pub fn options(&self) -> ServiceOptions {
        ServiceOptions {
            pipeline_override: self.pipeline,
            decimation: Decimation {
                torque: self.decimate_torque,
                pose: self.decimate_pose,
                contact: self.decimate_contact,
            },
            output_congestion: self.output_congestion,
            encoding: self.encoding,
            batch_encoding: self.batch_encoding,
            batch_samples: self.batch_samples,
            batch_cache_samples: self.batch_cache_samples,
            status_interval: self.status.status_interval,
            cache_samples: self.cache_samples,
            warn_lost: true,
            silence_warn_after: Some(SILENCE_WARN_AFTER),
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
    // Timestamped outputs: a late subscriber's `--history-s` is cut by age at the cache. No
    // Zenoh flag: a peer connecting to the robot's router (the bridge) on 127.0.0.1:7447.
    let zenoh = ZenohArgs {
        timestamps: true,
        ..args.zenoh.clone().or_default_for(Role::ConnectsToRouter)
    };
    // A client waits here for its router (retrying forever); Ctrl-C/SIGTERM still ends it.
    let Some(session) = zenoh.open_until_cancelled(&cancel).await? else {
        return Ok(());
    };
    let result = run(session.clone(), robots, opts, cancel).await;
    if let Err(e) = session.close().await {
        debug!(cause = %e, "closing the zenoh session");
    }
    result
}
