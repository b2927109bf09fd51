//! `cpe-viewer log`: Zenoh `cpe/<robot>/…` → Rerun sinks.
//!
//! [`run`] opens the sink workers ([`crate::sinks`]), subscribes with callbacks that decode
//! each sample by its encoding, JSON or CBOR ([`Event::decode_all`]: a batch gives its rows),
//! apply `--decimate`, and push the events into every worker's drop-oldest queue, so the Zenoh
//! receive path never waits on Rerun.
//!
//! The estimator's outputs come through `zenoh-ext` `AdvancedSubscriber`s (docs/interface.md,
//! "Lossy links"): `contact` and `pose` are recovered from the estimator's cache after a link
//! outage and delivered in order, and a logger that starts late first gets the cache's history
//! (`--history-s`); of `torque`, which is not cached, every sample missed is counted
//! (`status.missed`). With `--lean` ([`LogOptions::lean`]) the same three come from their
//! batches (`batch/…`), and `raw` is not subscribed. The other topics come through one plain
//! subscriber per key, best effort: `raw`, `truth`, `status`, `log`, and the pushing loop's
//! `push` (the pusher's state) and `cmd` (every commander's twist), which `--decimate` never
//! thins. About once a second it publishes its own counters on `cpe/<robot>/status`
//! (`"service": "viewer"`, with `dropped` = events the sinks lost) and warns when drops grow.
//! On cancel it drains and closes the sinks (the `.rrd` gets its footer) and returns a
//! [`LogReport`].

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::decode::Payload;
use cpe_protocol::keys::{self, Topic};
use cpe_protocol::msg::{LatestMsg, ENCODING_JSON};
use cpe_protocol::status::{StatusMsg, ViewerCounts, ViewerStatus};
use cpe_protocol::{RobotId, RobotPattern};
use cpe_runtime::io::unix_ns_now;
use cpe_runtime::ZenohContext;
use tokio_util::sync::CancellationToken;

use crate::event::Event;
use crate::sinks::{Rotation, ServeSpec, SinkConfig, SinkReport, SinkTarget, SinkWorker};
use crate::writer::WriterOptions;

/// Options of the logger.
#[derive(Debug, Clone)]
pub struct LogOptions {
    /// One robot, or every robot (`*`).
    pub robot: RobotPattern,
    /// `--save FILE.rrd`.
    pub save: Option<PathBuf>,
    /// `--rerun URL` (repeatable).
    pub rerun: Vec<String>,
    /// `--serve`.
    pub serve: Option<ServeSpec>,
    /// File rotation.
    pub rotation: Rotation,
    /// Keep 1 in N per-sample messages (1 = full rate).
    pub decimate: u32,
    /// Queue capacity per sink, in events.
    pub queue_capacity: usize,
    /// Writer options (geometry, rates).
    pub writer: WriterOptions,
    /// Publish the viewer's status on Zenoh this often (`None`: never).
    pub status_interval: Option<Duration>,
    /// At start, fetch this much `contact` and `pose` history from the estimator's cache
    /// (`None`: none).
    pub history: Option<Duration>,
    /// `--lean`: record the estimates from `batch/…` (every sample, fewer and smaller messages
    /// on the link) and leave `raw` out.
    pub lean: bool,
}

impl Default for LogOptions {
    fn default() -> Self {
        Self {
            robot: RobotPattern::All,
            save: None,
            rerun: Vec::new(),
            serve: None,
            rotation: Rotation::default(),
            decimate: 1,
            queue_capacity: 200_000,
            writer: WriterOptions::default(),
            status_interval: Some(Duration::from_secs(1)),
            history: Some(DEFAULT_HISTORY),
            lean: false,
        }
    }
}

/// Default of `--history-s`: the estimator's default cache (30 s at 1 kHz).
pub const DEFAULT_HISTORY: Duration = Duration::from_secs(30);

/// How much more history the logger asks the estimators' caches for than it keeps. What is
/// kept is cut on the estimates' own clock ([`Cutoff`]); the caches' oldest edge, where
/// zenoh-ext 1.10 was seen to lose a sample (the second of the history, reported as missed, in
/// the two-host test), then falls outside it.
const HISTORY_MARGIN: Duration = Duration::from_secs(2);

/// The streams that come through advanced subscribers, and whether they are recovered
/// (cached by the estimator) or only counted when missed.
const ADVANCED: [(Topic, bool); 3] = [
    (Topic::Contact, true),
    (Topic::Pose, true),
    (Topic::Torque, false),
];

/// [`ADVANCED`] with `--lean`: the same streams, as batches.
const ADVANCED_LEAN: [(Topic, bool); 3] = [
    (Topic::ContactBatch, true),
    (Topic::PoseBatch, true),
    (Topic::TorqueBatch, false),
];

/// The topics that come through plain subscribers, best effort (one subscriber each: a
/// subscription to `cpe/<robot>/**` would also pull the streams this logger does not record,
/// the per-sample ones with `--lean`, the batches without, across the link).
const PLAIN: [Topic; 6] = [
    Topic::Raw,
    Topic::Truth,
    Topic::Status,
    Topic::Log,
    Topic::Push,
    Topic::Cmd,
];

/// [`PLAIN`] with `--lean`: without `raw`.
const PLAIN_LEAN: [Topic; 5] = [
    Topic::Truth,
    Topic::Status,
    Topic::Log,
    Topic::Push,
    Topic::Cmd,
];

/// What the logger did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LogReport {
    /// The counters, as in its last status.
    #[serde(flatten)]
    pub counts: ViewerCounts,
    /// One report per sink.
    pub sinks: Vec<SinkReport>,
}

impl LogReport {
    /// Events lost to slow sinks, summed over sinks.
    pub fn dropped(&self) -> u64 {
        self.sinks.iter().map(|s| s.queue.dropped).sum()
    }
    /// Every complete file written.
    pub fn files(&self) -> Vec<PathBuf> {
        self.sinks
            .iter()
            .flat_map(|s| s.files.iter().cloned())
            .collect()
    }
}

#[derive(Default)]
struct Counters {
    received: AtomicU64,
    per_sample: AtomicU64,
    decode_errors: AtomicU64,
    decimated: AtomicU64,
    missed: AtomicU64,
    out_of_order: AtomicU64,
}

impl Counters {
    fn snapshot(&self) -> ViewerCounts {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        ViewerCounts {
            received: get(&self.received),
            per_sample: get(&self.per_sample),
            decode_errors: get(&self.decode_errors),
            decimated: get(&self.decimated),
            missed: get(&self.missed),
            out_of_order: get(&self.out_of_order),
        }
    }
}

/// The receive path shared by every subscriber: decode, decimate, hand to the sinks.
struct Intake {
    workers: Arc<Vec<SinkWorker>>,
    counters: Arc<Counters>,
    seen: Arc<Mutex<Vec<RobotId>>>,
    decimate: u64,
    per_stream: Mutex<HashMap<String, u64>>,
    /// The newest `seq` delivered per robot and estimate stream (contact 0, pose 1, torque 2).
    last_seq: Mutex<HashMap<(Arc<str>, u8), u64>>,
    /// Per robot: the `contact` and `pose` published before this logger started that it does
    /// not want (older than `--history-s`).
    before_start: HashMap<String, Cutoff>,
}

/// What a logger that starts late keeps of the estimates published before it started: those
/// at most `history` older than the newest then (`latest`). zenoh-ext 1.10's heartbeat
/// recovery may send a new subscriber the whole cache (a heartbeat that races the history
/// query asks for every sample up to its sequence number), so the cut is made here, on the
/// MBED clock of the estimates themselves (no clock of the lab PC involved).
#[derive(Debug)]
struct Cutoff {
    /// Newest `seq` published when the logger started: later samples are always kept (a
    /// restarted estimator starts its `t_s` at 0 again, but the firmware's `seq` goes on).
    seq: u64,
    /// Samples up to `seq` older than this `t_s` are dropped, until one is kept: from then on
    /// (samples arrive in `seq` order) every later one is kept too, whatever the jitter of
    /// the MBED clock.
    t_s: f64,
    /// Per stream (contact, pose): a sample has been kept.
    open: [std::sync::atomic::AtomicBool; 2],
}

impl Cutoff {
    fn new(seq: u64, t_s: f64) -> Self {
        Self {
            seq,
            t_s,
            open: Default::default(),
        }
    }

    fn drops(&self, stream: usize, seq: u64, t_s: f64) -> bool {
        let open = &self.open[stream];
        if open.load(Ordering::Relaxed) {
            return false;
        }
        if seq <= self.seq && t_s < self.t_s {
            return true;
        }
        open.store(true, Ordering::Relaxed);
        false
    }
}

/// Ask every estimator of `robots` for its newest estimates, and cut `history` before them.
/// No answer (no estimator yet) is no cut: then nothing was published before.
async fn cutoffs(
    session: &zenoh::Session,
    robots: &RobotPattern,
    history: Duration,
) -> HashMap<String, Cutoff> {
    let key = Topic::Latest.pattern(robots);
    let mut out = HashMap::new();
    let replies = match session.get(&key).timeout(Duration::from_secs(2)).await {
        Ok(replies) => replies,
        Err(e) => {
            tracing::warn!(key, cause = %e, "cannot ask for the newest estimates: history is not cut");
            return out;
        }
    };
    while let Ok(reply) = replies.recv_async().await {
        let Ok(sample) = reply.result() else { continue };
        let Some((robot, _)) = keys::split(sample.key_expr().as_str()) else {
            continue;
        };
        let Ok(latest) = serde_json::from_slice::<LatestMsg>(&sample.payload().to_bytes()) else {
            continue;
        };
        let newest = &latest.contact;
        let cut = Cutoff::new(
            newest.seq.max(latest.pose.seq),
            newest.t_s.max(latest.pose.t_s) - history.as_secs_f64(),
        );
        tracing::debug!(robot = %robot, ?cut, "history before this is not logged");
        out.insert(robot.to_string(), cut);
    }
    out
}

impl Intake {
    /// Take one Zenoh sample; returns the samples it held (a batch's rows; 0 if undecodable).
    fn on_sample(&self, sample: &zenoh::sample::Sample) -> u64 {
        let counters = &self.counters;
        counters.received.fetch_add(1, Ordering::Relaxed);
        let key = sample.key_expr().as_str();
        let bytes = sample.payload().to_bytes();
        let codec = cpe_runtime::publish::codec_of(sample.encoding());
        let events = match Event::decode_all(key, codec, &bytes, unix_ns_now()) {
            Ok(events) => events,
            Err(err) => {
                counters.decode_errors.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(key, cause = %err, "undecodable sample skipped");
                return 0;
            }
        };
        let n = events.len() as u64;
        for ev in events {
            self.on_event(key, ev);
        }
        n
    }

    fn on_event(&self, key: &str, ev: Event) {
        let counters = &self.counters;
        // The estimate streams, numbered as `last_seq` and `Cutoff::open` number them.
        let estimate = match &ev.payload {
            Payload::Contact(m) => Some((0, m.seq, m.t_s)),
            Payload::Pose(m) => Some((1, m.seq, m.t_s)),
            Payload::Torque(m) => Some((2, m.seq, m.t_s)),
            _ => None,
        };
        if let Some((stream, seq, t_s)) = estimate {
            // Torque is not cached: nothing of it comes from before the start.
            if stream < 2
                && self
                    .before_start
                    .get(&*ev.robot)
                    .is_some_and(|cut| cut.drops(usize::from(stream), seq, t_s))
            {
                return;
            }
            let mut last = self
                .last_seq
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            if let Some(prev) = last.insert((Arc::clone(&ev.robot), stream), seq) {
                if seq <= prev {
                    counters.out_of_order.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        if ev.payload.is_per_sample() {
            counters.per_sample.fetch_add(1, Ordering::Relaxed);
        }
        if self.decimate > 1 && ev.payload.is_per_sample() {
            let mut per_stream = self
                .per_stream
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            let n = per_stream.entry(key.to_owned()).or_insert(0);
            *n += 1;
            if !(*n - 1).is_multiple_of(self.decimate) {
                counters.decimated.fetch_add(1, Ordering::Relaxed);
                return;
            }
        }
        if let Ok(mut s) = self.seen.lock() {
            if !s.iter().any(|r| r.as_str() == &*ev.robot) {
                if let Ok(id) = RobotId::new(&*ev.robot) {
                    s.push(id);
                }
            }
        }
        tracing::trace!(key, "event");
        let ev = Arc::new(ev);
        for w in self.workers.iter() {
            w.push(Arc::clone(&ev));
        }
    }
}

/// The advanced subscribers and their miss listeners (kept alive together).
type Advanced = Vec<(
    zenoh_ext::AdvancedSubscriber<()>,
    zenoh_ext::SampleMissListener<()>,
)>;

/// Declare the [`ADVANCED`] subscribers for `robots`.
async fn subscribe_advanced(
    session: &zenoh::Session,
    robots: &RobotPattern,
    history: Option<Duration>,
    lean: bool,
    intake: &Arc<Intake>,
) -> anyhow::Result<Advanced> {
    use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig, RecoveryConfig};
    let mut subs = Vec::new();
    let streams = if lean { ADVANCED_LEAN } else { ADVANCED };
    for (topic, recovered) in streams {
        let key = topic.pattern(robots);
        // Samples per message on this key: 1, or the most rows a batch brought (a missed batch
        // counts as that many missed samples; only a partial batch, flushed when samples
        // stopped, holds fewer).
        let rows_per_message = Arc::new(AtomicU64::new(1));
        let on_sample = {
            let intake = Arc::clone(intake);
            let rows = Arc::clone(&rows_per_message);
            move |sample: zenoh::sample::Sample| {
                let n = intake.on_sample(&sample);
                rows.fetch_max(n, Ordering::Relaxed);
            }
        };
        let builder = session.declare_subscriber(key.clone()).callback(on_sample);
        let subscriber = match (recovered, history) {
            (true, Some(age)) => {
                builder
                    .recovery(RecoveryConfig::default().heartbeat())
                    .history(
                        HistoryConfig::default()
                            .detect_late_publishers()
                            .max_age((age + HISTORY_MARGIN).as_secs_f64()),
                    )
                    .await
            }
            (true, None) => {
                builder
                    .recovery(RecoveryConfig::default().heartbeat())
                    .await
            }
            (false, _) => builder.advanced().await,
        }
        .zenoh_context(|| format!("cannot subscribe to {key}"))?;
        let counters = Arc::clone(&intake.counters);
        let missed_key = key.clone();
        let listener = subscriber
            .sample_miss_listener()
            .callback(move |miss| {
                let n = u64::from(miss.nb()) * rows_per_message.load(Ordering::Relaxed);
                let total = counters.missed.fetch_add(n, Ordering::Relaxed) + n;
                tracing::warn!(key = %missed_key, missed = n, messages = miss.nb(), total, "samples missed (not recovered)");
            })
            .await
            .zenoh_context(|| format!("cannot listen for missed samples on {key}"))?;
        subs.push((subscriber, listener));
    }
    Ok(subs)
}

/// Build the sink workers for these options.
pub fn spawn_sinks(opts: &LogOptions) -> anyhow::Result<Vec<SinkWorker>> {
    let recording_id = format!("cpe-{}", unix_ns_now());
    let robots: Vec<String> = opts
        .robot
        .one()
        .map(RobotId::to_string)
        .into_iter()
        .collect();
    // The remote sinks are checked before the file is created: a bad URL or a busy port
    // leaves no file behind.
    crate::sinks::check_viewer_urls(&opts.rerun)?;
    if let Some(s) = &opts.serve {
        crate::sinks::check_serve_port("--serve", &s.bind_ip, s.port)?;
    }
    let mut targets = Vec::new();
    if let Some(path) = &opts.save {
        targets.push(SinkTarget::File {
            path: path.clone(),
            rotation: opts.rotation,
        });
    }
    if !opts.rerun.is_empty() || opts.serve.is_some() {
        targets.push(SinkTarget::Remote {
            connect: opts.rerun.clone(),
            serve: opts.serve.clone(),
        });
    }
    anyhow::ensure!(
        !targets.is_empty(),
        "no sink: give --save FILE.rrd, --rerun URL, --serve and/or --web"
    );
    targets
        .into_iter()
        .map(|target| {
            SinkWorker::spawn(SinkConfig {
                target,
                queue_capacity: opts.queue_capacity,
                writer: opts.writer,
                recording_id: recording_id.clone(),
                robots: robots.clone(),
            })
        })
        .collect()
}

/// How long the logger may receive nothing before it says so (WARN, once).
pub const NOTHING_RECEIVED_WARN_AFTER: Duration = Duration::from_secs(4);

/// The shortest time between two progress lines (INFO, only when the count changed).
pub const PROGRESS_EVERY: Duration = Duration::from_secs(5);

/// Run until `cancel` fires, then drain and close every sink.
pub async fn run(
    session: zenoh::Session,
    opts: LogOptions,
    cancel: CancellationToken,
) -> anyhow::Result<LogReport> {
    let workers = Arc::new(spawn_sinks(&opts)?);
    let viewers_watch = cancel.child_token();
    crate::sinks::watch_viewers(&opts.rerun, viewers_watch.clone());
    let counters = Arc::new(Counters::default());
    let seen: Arc<Mutex<Vec<RobotId>>> = Arc::new(Mutex::new(Vec::new()));
    let key = keys::everything(&opts.robot);
    let intake = Arc::new(Intake {
        workers: Arc::clone(&workers),
        counters: Arc::clone(&counters),
        seen: Arc::clone(&seen),
        decimate: u64::from(opts.decimate.max(1)),
        per_stream: Mutex::new(HashMap::new()),
        last_seq: Mutex::new(HashMap::new()),
        before_start: cutoffs(&session, &opts.robot, opts.history.unwrap_or_default()).await,
    });
    let advanced =
        subscribe_advanced(&session, &opts.robot, opts.history, opts.lean, &intake).await?;
    let plain: &[Topic] = if opts.lean { &PLAIN_LEAN } else { &PLAIN };
    let mut subscribers = Vec::with_capacity(plain.len());
    for topic in plain {
        let intake = Arc::clone(&intake);
        let key = topic.pattern(&opts.robot);
        subscribers.push(
            session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    intake.on_sample(&sample);
                })
                .await
                .zenoh_context(|| format!("cannot subscribe to {key}"))?,
        );
    }
    // Declared once the subscriber is: whoever sees it knows the logger is listening. (With
    // `--robot '*'` there is no single robot to name.)
    let token = match opts.robot.one() {
        Some(id) => {
            Some(cpe_runtime::publish::liveliness_token(&session, keys::alive(id, "viewer")).await?)
        }
        None => None,
    };
    tracing::info!(key = %key, sinks = workers.len(), "logging to rerun");

    let started = Instant::now();
    let mut last_dropped = 0u64;
    let mut tick = tokio::time::interval(opts.status_interval.unwrap_or(Duration::from_secs(1)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Nothing waits in silence: WARN once if nothing came, INFO at the first message after
    // that, and a progress line at most every PROGRESS_EVERY when the count changed.
    let mut silence_said = false;
    let mut progress = (started, 0u64);
    loop {
        tokio::select! {
            _ = cancel.cancelled() => break,
            _ = tick.tick() => {}
        }
        let received = counters.received.load(Ordering::Relaxed);
        if received == 0 && !silence_said && started.elapsed() >= NOTHING_RECEIVED_WARN_AFTER {
            silence_said = true;
            tracing::warn!(key = %key,
                "nothing received on {key} after {} s (is the robot's bridge or estimator up, \
                 for this --robot?); this session is {}",
                NOTHING_RECEIVED_WARN_AFTER.as_secs(),
                cpe_runtime::presence::whereabouts(&session).await);
        }
        if received > 0 && progress.1 == 0 && silence_said {
            tracing::info!(key = %key, "the first message arrived; logging");
        }
        if received != progress.1 && progress.0.elapsed() >= PROGRESS_EVERY {
            tracing::info!(key = %key, received, new = received - progress.1, "progress");
            progress = (Instant::now(), received);
        } else if progress.1 == 0 && received > 0 {
            progress.1 = received;
        }
        let dropped: u64 = workers.iter().map(|w| w.queue_stats().dropped).sum();
        if dropped > last_dropped {
            tracing::warn!(
                dropped,
                new = dropped - last_dropped,
                "rerun sinks are behind: oldest rows dropped"
            );
            last_dropped = dropped;
        }
        if opts.status_interval.is_some() {
            let mut status = ViewerStatus {
                counts: counters.snapshot(),
                dropped,
                uptime_s: started.elapsed().as_secs_f64(),
                ..ViewerStatus::default()
            };
            for w in workers.iter() {
                let q = w.queue_stats();
                let (queued, lost) = match w.name() {
                    "file" => (&mut status.file_queued, &mut status.file_dropped),
                    _ => (&mut status.remote_queued, &mut status.remote_dropped),
                };
                *queued = Some(q.len as u64);
                *lost = Some(q.dropped);
            }
            let robots: Vec<RobotId> = seen.lock().map(|s| s.clone()).unwrap_or_default();
            let payload = match serde_json::to_vec(&StatusMsg::Viewer(status)) {
                Ok(p) => p,
                Err(e) => {
                    tracing::warn!(cause = %e, "cannot encode the viewer status");
                    continue;
                }
            };
            for r in robots {
                if let Err(e) = session
                    .put(keys::status(&r), payload.clone())
                    .encoding(ENCODING_JSON)
                    .await
                {
                    tracing::warn!(cause = %e, "cannot publish viewer status");
                }
            }
        }
    }
    viewers_watch.cancel();
    if let Some(token) = token {
        if let Err(e) = token.undeclare().await {
            tracing::debug!(cause = %e, "cannot undeclare the liveliness token");
        }
    }
    for subscriber in subscribers {
        if let Err(e) = subscriber.undeclare().await {
            tracing::warn!(cause = %e, "cannot undeclare a subscriber");
        }
    }
    for (subscriber, listener) in advanced {
        if let Err(e) = listener.undeclare().await {
            tracing::debug!(cause = %e, "cannot undeclare a sample-miss listener");
        }
        if let Err(e) = subscriber.undeclare().await {
            tracing::warn!(cause = %e, "cannot undeclare an advanced subscriber");
        }
    }
    let sinks: Vec<SinkReport> =
        tokio::task::spawn_blocking(move || workers.iter().map(SinkWorker::finish).collect())
            .await
            .context("sink shutdown task failed")?;
    Ok(LogReport {
        counts: counters.snapshot(),
        sinks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_stream_comes_through_one_subscriber_and_lean_leaves_out_raw_and_per_sample() {
        for (advanced, plain, lean) in [
            (&ADVANCED, &PLAIN[..], false),
            (&ADVANCED_LEAN, &PLAIN_LEAN[..], true),
        ] {
            let mut all: Vec<Topic> = advanced.iter().map(|(t, _)| *t).collect();
            all.extend_from_slice(plain);
            let mut names: Vec<&str> = all.iter().map(|t| t.name()).collect();
            names.sort_unstable();
            names.dedup();
            assert_eq!(
                names.len(),
                all.len(),
                "a topic subscribed twice: {names:?}"
            );
            for t in [
                Topic::Truth,
                Topic::Status,
                Topic::Log,
                Topic::Push,
                Topic::Cmd,
            ] {
                assert!(all.contains(&t), "{t:?} missing (lean {lean})");
            }
            let per_sample = [Topic::Raw, Topic::Torque, Topic::Pose, Topic::Contact];
            let batches = [Topic::TorqueBatch, Topic::PoseBatch, Topic::ContactBatch];
            let (absent, present): (&[Topic], &[Topic]) = if lean {
                (&per_sample, &batches)
            } else {
                (&batches, &per_sample)
            };
            for t in absent {
                assert!(!all.contains(t), "{t:?} subscribed (lean {lean})");
            }
            for t in present {
                assert!(all.contains(t), "{t:?} missing (lean {lean})");
            }
            // Contact and pose are recovered; torque only counted.
            for (t, recovered) in advanced {
                let counted_only = matches!(t, Topic::Torque | Topic::TorqueBatch);
                assert_eq!(*recovered, !counted_only, "{t:?}");
            }
        }
    }

    #[test]
    fn a_late_logger_drops_only_what_was_published_too_long_before_it_started() {
        let cut = Cutoff::new(40_000, 20.0);
        assert!(
            cut.drops(0, 10_000, 10.0),
            "older than the history, before the start"
        );
        assert!(!cut.drops(0, 30_000, 25.0), "within the history");
        assert!(
            !cut.drops(0, 30_001, 19.999),
            "once one is kept, so are the later ones (the MBED clock jitters)"
        );
        assert!(cut.drops(1, 10_000, 10.0), "each stream on its own");
        let cut = Cutoff::new(40_000, 20.0);
        assert!(
            !cut.drops(0, 40_001, 0.5),
            "a restarted estimator's early t_s, published after the start"
        );
    }
}
