//! `cpe-viewer log`: Zenoh `cpe/<robot>/**` → Rerun sinks.
//!
//! [`run`] opens the sink workers ([`crate::sinks`]), subscribes with a callback that decodes
//! each sample ([`Event::decode`]), applies `--decimate`, and pushes the event into every
//! worker's drop-oldest queue, so the Zenoh receive path never waits on Rerun. About once a
//! second it publishes its own counters on `cpe/<robot>/status` (`"service": "viewer"`, with
//! `dropped` = events the sinks lost) and warns when drops grow. On cancel it drains and closes
//! the sinks (the `.rrd` gets its footer) and returns a [`LogReport`].

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::msg::ENCODING_JSON;
use cpe_protocol::status::{StatusMsg, ViewerStatus};
use cpe_protocol::{keys, RobotId, RobotPattern};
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
    /// `--connect URL` (repeatable).
    pub connect: Vec<String>,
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
}

impl Default for LogOptions {
    fn default() -> Self {
        Self {
            robot: RobotPattern::All,
            save: None,
            connect: Vec::new(),
            serve: None,
            rotation: Rotation::default(),
            decimate: 1,
            queue_capacity: 200_000,
            writer: WriterOptions::default(),
            status_interval: Some(Duration::from_secs(1)),
        }
    }
}

/// What the logger did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LogReport {
    /// Samples received from Zenoh.
    pub received: u64,
    /// Of `received`: the per-sample messages (torque, pose, contact, truth).
    pub per_sample: u64,
    /// Samples that did not decode.
    pub decode_errors: u64,
    /// Samples skipped by `--decimate`.
    pub decimated: u64,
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
    let mut targets = Vec::new();
    if let Some(path) = &opts.save {
        targets.push(SinkTarget::File {
            path: path.clone(),
            rotation: opts.rotation,
        });
    }
    if !opts.connect.is_empty() || opts.serve.is_some() {
        targets.push(SinkTarget::Remote {
            connect: opts.connect.clone(),
            serve: opts.serve.clone(),
        });
    }
    anyhow::ensure!(
        !targets.is_empty(),
        "no sink: give --save FILE.rrd, --connect URL and/or --serve"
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

/// Run until `cancel` fires, then drain and close every sink.
pub async fn run(
    session: zenoh::Session,
    opts: LogOptions,
    cancel: CancellationToken,
) -> anyhow::Result<LogReport> {
    let workers = Arc::new(spawn_sinks(&opts)?);
    let viewers_watch = cancel.child_token();
    crate::sinks::watch_viewers(&opts.connect, viewers_watch.clone());
    let counters = Arc::new(Counters::default());
    let seen: Arc<Mutex<Vec<RobotId>>> = Arc::new(Mutex::new(Vec::new()));
    let key = keys::everything(&opts.robot);
    let decimate = u64::from(opts.decimate.max(1));
    let subscriber = {
        let workers = Arc::clone(&workers);
        let counters = Arc::clone(&counters);
        let seen = Arc::clone(&seen);
        let mut per_stream: HashMap<String, u64> = HashMap::new();
        session
            .declare_subscriber(key.clone())
            .callback_mut(move |sample| {
                counters.received.fetch_add(1, Ordering::Relaxed);
                let key = sample.key_expr().as_str();
                let bytes = sample.payload().to_bytes();
                let ev = match Event::decode(key, &bytes, unix_ns_now()) {
                    Ok(Some(ev)) => ev,
                    Ok(None) => return,
                    Err(err) => {
                        counters.decode_errors.fetch_add(1, Ordering::Relaxed);
                        tracing::debug!(key, cause = %err, "undecodable sample skipped");
                        return;
                    }
                };
                if ev.payload.is_per_sample() {
                    counters.per_sample.fetch_add(1, Ordering::Relaxed);
                }
                if decimate > 1 && ev.payload.is_per_sample() {
                    let n = per_stream.entry(key.to_owned()).or_insert(0);
                    *n += 1;
                    if !(*n - 1).is_multiple_of(decimate) {
                        counters.decimated.fetch_add(1, Ordering::Relaxed);
                        return;
                    }
                }
                if let Ok(mut s) = seen.lock() {
                    if !s.iter().any(|r| r.as_str() == &*ev.robot) {
                        if let Ok(id) = RobotId::new(&*ev.robot) {
                            s.push(id);
                        }
                    }
                }
                tracing::trace!(key, "event");
                let ev = Arc::new(ev);
                for w in workers.iter() {
                    w.push(Arc::clone(&ev));
                }
            })
            .await
            .zenoh_context(|| format!("cannot subscribe to {key}"))?
    };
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
    loop {
        tokio::select! {
            _ = cancel.cancelled() => break,
            _ = tick.tick() => {}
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
                received: counters.received.load(Ordering::Relaxed),
                per_sample: counters.per_sample.load(Ordering::Relaxed),
                decode_errors: counters.decode_errors.load(Ordering::Relaxed),
                decimated: counters.decimated.load(Ordering::Relaxed),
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
    if let Err(e) = subscriber.undeclare().await {
        tracing::warn!(cause = %e, "cannot undeclare the subscriber");
    }
    let sinks: Vec<SinkReport> =
        tokio::task::spawn_blocking(move || workers.iter().map(SinkWorker::finish).collect())
            .await
            .context("sink shutdown task failed")?;
    Ok(LogReport {
        received: counters.received.load(Ordering::Relaxed),
        per_sample: counters.per_sample.load(Ordering::Relaxed),
        decode_errors: counters.decode_errors.load(Ordering::Relaxed),
        decimated: counters.decimated.load(Ordering::Relaxed),
        sinks,
    })
}
