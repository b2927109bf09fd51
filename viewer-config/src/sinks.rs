//! Sink workers: one thread per Rerun destination, each behind its own [`DropOldestQueue`].
//!
//! [`SinkWorker::spawn`] opens a [`SinkTarget`]: a `.rrd` file (optionally rotated into
//! numbered files, see [`Rotation`] and [`numbered_path`]) or the remote sinks (`--rerun`
//! gRPC clients and a `--serve` gRPC server, as one rerun multi-sink). The Zenoh callback only
//! calls [`SinkWorker::push`], which never waits. The worker drains its queue in batches into a
//! [`RerunWriter`], sends buffered columns every [`FLUSH_PERIOD`], flushes the file to disk every
//! [`FILE_SYNC_PERIOD`] (so a logger killed outright leaves a readable file missing at most that
//! much), and on [`SinkWorker::finish`] writes everything and closes the file with its footer.
//! A slow viewer therefore only ever stalls its own worker; the file worker keeps writing.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use rerun::blueprint::BlueprintActivation;
use rerun::sink::LogSink;
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::event::Event;
use crate::layout::{self, APPLICATION_ID};
use crate::queue::{DropOldestQueue, QueueStats};
use crate::writer::{RerunWriter, WriterOptions, WriterStats};

/// Buffered columns are sent at least this often.
pub const FLUSH_PERIOD: Duration = Duration::from_millis(50);
/// A file sink is flushed to the OS at least this often.
pub const FILE_SYNC_PERIOD: Duration = Duration::from_millis(200);
/// How long `finish` waits for a file worker (it writes everything queued, then the footer).
pub const FILE_FINISH_TIMEOUT: Duration = Duration::from_secs(120);
/// How long `finish` waits for a remote worker before abandoning it.
pub const REMOTE_FINISH_TIMEOUT: Duration = Duration::from_secs(5);
/// At most this many events per queue drain.
const DRAIN_BATCH: usize = 8192;

/// When to start a new numbered `.rrd` file.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rotation {
    /// Start a new file after this long.
    pub max_age: Option<Duration>,
    /// Start a new file once the current one holds this many bytes.
    pub max_bytes: Option<u64>,
}

impl Rotation {
    /// Whether any limit is set.
    pub fn is_enabled(&self) -> bool {
        self.max_age.is_some() || self.max_bytes.is_some()
    }

    /// Whether a file that is `age` old and `bytes` long is due for rotation.
    pub fn is_due(&self, age: Duration, bytes: u64) -> bool {
        self.max_age.is_some_and(|m| age >= m) || self.max_bytes.is_some_and(|m| bytes >= m)
    }
}

/// `dir/name.rrd` → `dir/name-0001.rrd` (index 1).
pub fn numbered_path(base: &Path, index: u32) -> PathBuf {
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "cpe".into());
    let ext = base
        .extension()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "rrd".into());
    base.with_file_name(format!("{stem}-{index:04}.{ext}"))
}

/// gRPC server options for `--serve`.
#[derive(Debug, Clone)]
pub struct ServeSpec {
    /// Bind address.
    pub bind_ip: String,
    /// Port.
    pub port: u16,
    /// Memory the server may keep for late viewers, bytes.
    pub memory_limit_bytes: u64,
}

/// Where one worker writes.
#[derive(Debug, Clone)]
pub enum SinkTarget {
    /// An `.rrd` file, possibly rotated.
    File {
        /// Path (or base path when rotating).
        path: PathBuf,
        /// Rotation limits.
        rotation: Rotation,
    },
    /// Remote viewers: gRPC clients (`--rerun URL`) and/or a gRPC server (`--serve`).
    Remote {
        /// `rerun+http://HOST:PORT/proxy` URLs.
        connect: Vec<String>,
        /// The server, if any.
        serve: Option<ServeSpec>,
    },
}

/// Everything a worker needs.
#[derive(Debug, Clone)]
pub struct SinkConfig {
    /// Destination.
    pub target: SinkTarget,
    /// Queue capacity in events.
    pub queue_capacity: usize,
    /// Writer options.
    pub writer: WriterOptions,
    /// Shared recording id (every sink and every rotated file is the same recording).
    pub recording_id: String,
    /// Robots known up front (for the first blueprint).
    pub robots: Vec<String>,
}

/// What a worker did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SinkReport {
    /// `file` or `remote`.
    pub name: String,
    /// Files written (complete), in order.
    pub files: Vec<PathBuf>,
    /// Writer counters.
    pub writer: WriterStats,
    /// Queue counters (`dropped` = rows lost to a slow sink).
    pub queue: QueueStats,
    /// The worker did not end in time and was left behind (an unreachable viewer).
    pub abandoned: bool,
    /// Why the file could not be written any more (a full disk), if it could not: the file
    /// ends at its last write and has no footer.
    pub failed: Option<String>,
    /// Events that arrived after the file failed (not written).
    pub discarded: u64,
}

/// A running sink worker.
pub struct SinkWorker {
    name: String,
    queue: Arc<DropOldestQueue<Arc<Event>>>,
    /// The worker's report arrives here when it ends.
    done: std::sync::Mutex<Option<std::sync::mpsc::Receiver<SinkReport>>>,
    /// How long [`SinkWorker::finish`] waits for the worker.
    finish_timeout: Duration,
}

/// Check that a recording can be written at `path` by `--save`, before any service starts: its
/// folder exists (it is never created), the file does not exist unless `force`, and the folder
/// takes a new file (a probe, removed at once). An unwritable `--save` is then one clear
/// error, said once, and nothing is left behind.
pub fn check_writable(path: &Path, force: bool) -> anyhow::Result<()> {
    cpe_estimator::output::check_output(path, "--save", force)?;
    let probe = cpe_estimator::output::temp_path(path);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .with_context(|| format!("cannot write {}", path.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Check that `--serve` can listen on `bind_ip:port` (Rerun's server binds in the background
/// and only logs when it cannot): a port in use is an error at start-up naming the flag.
pub fn check_serve_port(flag: &str, bind_ip: &str, port: u16) -> anyhow::Result<()> {
    let ip: std::net::IpAddr = bind_ip
        .parse()
        .with_context(|| format!("{flag}: {bind_ip:?} is not an IP address"))?;
    std::net::TcpListener::bind((ip, port)).map(drop).with_context(|| {
        format!("{flag}: cannot listen on {bind_ip}:{port} (port {port}; --serve-port picks another)")
    })
}

/// Check that every `--rerun` value is a viewer URL, before any sink starts.
pub fn check_viewer_urls(urls: &[String]) -> anyhow::Result<()> {
    for url in urls {
        url.parse::<rerun::external::re_uri::ProxyUri>()
            .with_context(|| format!("--rerun {url:?} is not rerun+http://HOST:PORT/proxy"))?;
    }
    Ok(())
}

/// Watch that the viewers of `--rerun URL` answer: a WARN as soon as one does not (and again
/// every 30 s while it does not), an INFO when it does. Events for it are queued and, when the
/// queue is full, dropped (counted in the status); the file is never held up.
pub fn watch_viewers(urls: &[String], stop: tokio_util::sync::CancellationToken) {
    for url in urls {
        let Ok(uri) = url.parse::<rerun::external::re_uri::ProxyUri>() else {
            continue; // reported by open_remote
        };
        let target = format!("{}:{}", uri.origin.host, uri.origin.port);
        let url = url.clone();
        let stop = stop.clone();
        tokio::spawn(async move {
            let mut answered: Option<bool> = None;
            let mut said_at = Instant::now();
            loop {
                let probe = tokio::time::timeout(
                    Duration::from_secs(2),
                    tokio::net::TcpStream::connect(&target),
                )
                .await;
                let up = matches!(probe, Ok(Ok(_)));
                match (answered, up) {
                    (Some(true), true) => {}
                    (_, true) => tracing::info!(url, "the viewer answers"),
                    (Some(false), false) if said_at.elapsed() < Duration::from_secs(30) => {}
                    (_, false) => {
                        let cause = match probe {
                            Ok(Err(e)) => e.to_string(),
                            _ => "no answer within 2 s".to_owned(),
                        };
                        tracing::warn!(url, cause,
                            "nobody answers at this viewer URL; the recording goes on, and its \
                             events wait in the remote queue (the oldest are dropped when it is full)");
                        said_at = Instant::now();
                    }
                }
                answered = Some(up);
                tokio::select! {
                    () = stop.cancelled() => return,
                    () = tokio::time::sleep(Duration::from_secs(if up { 10 } else { 2 })) => {}
                }
            }
        });
    }
}

fn send_blueprint(rec: &RecordingStream, robots: &[String]) {
    if robots.is_empty() {
        return; // `--robot '*'`: the layout is sent once the first robot appears
    }
    let activation = BlueprintActivation {
        make_active: true,
        make_default: true,
    };
    if let Err(err) = layout::blueprint(robots).send(rec, activation) {
        tracing::warn!(cause = %err, "cannot send the blueprint");
    }
}

fn builder(recording_id: &str) -> RecordingStreamBuilder {
    RecordingStreamBuilder::new(APPLICATION_ID)
        .recording_id(recording_id.to_owned())
        .send_properties(true)
        .recording_name("cpe")
}

/// Create the recording file `path` (its folder must exist) and send the layout for `robots`.
pub(crate) fn open_file(
    path: &Path,
    recording_id: &str,
    robots: &[String],
) -> anyhow::Result<RecordingStream> {
    let rec = builder(recording_id)
        .save(path)
        .with_context(|| format!("cannot create recording {}", path.display()))?;
    send_blueprint(&rec, robots);
    Ok(rec)
}

fn open_remote(
    connect: &[String],
    serve: Option<&ServeSpec>,
    recording_id: &str,
    robots: &[String],
) -> anyhow::Result<RecordingStream> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    for url in connect {
        let uri: rerun::external::re_uri::ProxyUri = url
            .parse()
            .with_context(|| format!("--rerun {url:?} is not rerun+http://HOST:PORT/proxy"))?;
        sinks.push(Box::new(rerun::sink::GrpcSink::new(uri)));
    }
    if let Some(s) = serve {
        check_serve_port("--serve", &s.bind_ip, s.port)?;
        let opts = rerun::ServerOptions {
            memory_limit: rerun::MemoryLimit::from_bytes(s.memory_limit_bytes),
            ..Default::default()
        };
        let sink = rerun::grpc_server::GrpcServerSink::new(&s.bind_ip, s.port, opts)
            .with_context(|| format!("bad --serve address {}:{}", s.bind_ip, s.port))?;
        tracing::info!(url = %format!("rerun+http://{}:{}/proxy", s.bind_ip, s.port), "serving gRPC for viewers");
        sinks.push(Box::new(sink));
    }
    let rec = builder(recording_id)
        .set_sinks(sinks)
        .context("cannot start the remote rerun sinks")?;
    send_blueprint(&rec, robots);
    Ok(rec)
}

impl SinkWorker {
    /// Open the target (errors here are the caller's: bad path, bad URL) and start the worker.
    pub fn spawn(cfg: SinkConfig) -> anyhow::Result<Self> {
        let queue = Arc::new(DropOldestQueue::new(cfg.queue_capacity));
        let (name, rec, first_path) = match &cfg.target {
            SinkTarget::File { path, rotation } => {
                let first = if rotation.is_enabled() {
                    numbered_path(path, 1)
                } else {
                    path.clone()
                };
                (
                    "file".to_owned(),
                    open_file(&first, &cfg.recording_id, &cfg.robots)?,
                    Some(first),
                )
            }
            SinkTarget::Remote { connect, serve } => (
                "remote".to_owned(),
                open_remote(connect, serve.as_ref(), &cfg.recording_id, &cfg.robots)?,
                None,
            ),
        };
        let q = Arc::clone(&queue);
        let thread_name = format!("cpe-viewer-{name}");
        let finish_timeout = match cfg.target {
            SinkTarget::File { .. } => FILE_FINISH_TIMEOUT,
            SinkTarget::Remote { .. } => REMOTE_FINISH_TIMEOUT,
        };
        let (tx, rx) = std::sync::mpsc::channel();
        // Detached on purpose: a remote worker stuck on an unreachable viewer must not hold
        // up shutdown (see `finish`).
        let _detached: JoinHandle<()> = std::thread::Builder::new()
            .name(thread_name)
            .spawn(move || {
                let _ = tx.send(worker_loop(cfg, q, rec, first_path));
            })
            .context("cannot spawn a sink thread")?;
        Ok(Self {
            name,
            queue,
            done: std::sync::Mutex::new(Some(rx)),
            finish_timeout,
        })
    }

    /// `file` or `remote`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Hand an event to the worker. Never blocks; when the queue is full the oldest is dropped.
    pub fn push(&self, ev: Arc<Event>) -> bool {
        self.queue.push(ev)
    }

    /// Queue counters.
    pub fn queue_stats(&self) -> QueueStats {
        self.queue.stats()
    }

    /// Drain the queue, write everything, close the file(s) and report. Later pushes are
    /// refused (counted). A worker that does not end in time (a remote viewer that never
    /// answers: rerun's gRPC client blocks) is abandoned with a warning; its queue counters
    /// are reported and `abandoned` is set.
    pub fn finish(&self) -> SinkReport {
        self.queue.close();
        let rx = self.done.lock().ok().and_then(|mut d| d.take());
        let Some(rx) = rx else {
            return SinkReport {
                name: self.name.clone(),
                queue: self.queue.stats(),
                ..SinkReport::default()
            };
        };
        match rx.recv_timeout(self.finish_timeout) {
            Ok(report) => report,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                let queue = self.queue.stats();
                if self.name == "file" {
                    tracing::error!(sink = %self.name, "file sink did not finish in time; its tail may be lost");
                } else {
                    tracing::warn!(sink = %self.name, timeout_s = self.finish_timeout.as_secs_f64(),
                        "remote viewer unreachable; abandoning its sink");
                }
                SinkReport {
                    name: self.name.clone(),
                    queue,
                    abandoned: true,
                    ..SinkReport::default()
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                tracing::error!(sink = %self.name, "sink thread panicked; its tail is lost");
                SinkReport {
                    name: self.name.clone(),
                    queue: self.queue.stats(),
                    ..SinkReport::default()
                }
            }
        }
    }
}

impl Drop for SinkWorker {
    fn drop(&mut self) {
        // Let the worker drain and close its file on its own; never block here.
        self.queue.close();
    }
}

fn file_len(path: &Path) -> u64 {
    std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
}

fn worker_loop(
    cfg: SinkConfig,
    queue: Arc<DropOldestQueue<Arc<Event>>>,
    rec: RecordingStream,
    first_path: Option<PathBuf>,
) -> SinkReport {
    let (base, rotation) = match &cfg.target {
        SinkTarget::File { path, rotation } => (Some(path.clone()), *rotation),
        SinkTarget::Remote { .. } => (None, Rotation::default()),
    };
    let is_file = base.is_some();
    let mut writer = RerunWriter::new(rec, cfg.writer);
    let mut files: Vec<PathBuf> = first_path.into_iter().collect();
    let mut file_started = Instant::now();
    let mut events_at_file_start = 0u64;
    let mut last_flush = Instant::now();
    let mut last_sync = Instant::now();
    let mut buf: Vec<Arc<Event>> = Vec::with_capacity(DRAIN_BATCH);
    let mut known_robots = cfg.robots.clone();
    let mut failed: Option<String> = None;
    let mut discarded = 0u64;
    loop {
        let alive = queue.pop_batch(&mut buf, DRAIN_BATCH, FLUSH_PERIOD);
        if failed.is_some() {
            // The file is gone: the events are only counted.
            discarded += buf.len() as u64;
            buf.clear();
            if !alive {
                break;
            }
            continue;
        }
        for ev in buf.drain(..) {
            writer.handle(&ev);
        }
        if writer.take_new_robots() {
            let robots = writer.robots();
            if robots != known_robots {
                known_robots = robots;
                send_blueprint(writer.stream(), &known_robots);
            }
        }
        if last_flush.elapsed() >= FLUSH_PERIOD {
            writer.flush_series();
            last_flush = Instant::now();
        }
        if is_file && failed.is_none() && last_sync.elapsed() >= FILE_SYNC_PERIOD {
            writer.flush_series();
            if let Err(err) = writer.stream().flush_with_timeout(Duration::from_secs(5)) {
                // Rerun's file writer stops at the first failed write (a full disk): the file
                // keeps what was written before. Say so once and stop feeding it; the logger
                // (its status, the other sinks) goes on.
                let file = files
                    .last()
                    .map(|f| f.display().to_string())
                    .unwrap_or_default();
                tracing::error!(file, cause = %err, kept_bytes = files.last().map(|f| file_len(f)),
                    "cannot write the recording any more (disk full?): it ends here and stays \
                     readable up to its last write; the logger goes on without it");
                failed = Some(format!("{file}: {err}"));
                continue;
            }
            last_sync = Instant::now();
            if let (Some(base), Some(current)) = (&base, files.last()) {
                let has_new_data = writer.stats().events > events_at_file_start;
                if has_new_data && rotation.is_due(file_started.elapsed(), file_len(current)) {
                    let next = numbered_path(base, files.len() as u32 + 1);
                    match open_file(&next, &cfg.recording_id, &known_robots) {
                        Ok(new_rec) => {
                            let old = writer.replace_stream(new_rec);
                            if let Err(err) = old.flush_with_timeout(Duration::from_secs(10)) {
                                tracing::warn!(cause = %err, "flushing a rotated file failed");
                            }
                            drop(old); // writes the footer: the file is complete
                            tracing::info!(file = %next.display(), "rotated the recording");
                            files.push(next);
                            file_started = Instant::now();
                            events_at_file_start = writer.stats().events;
                        }
                        Err(err) => {
                            tracing::warn!(cause = %err, "rotation failed; continuing in the current file")
                        }
                    }
                }
            }
        }
        if !alive {
            break;
        }
    }
    let timeout = if is_file {
        Duration::from_secs(30)
    } else {
        Duration::from_secs(3)
    };
    if failed.is_none() {
        writer.flush_series();
        if let Err(err) = writer.stream().flush_with_timeout(timeout) {
            tracing::warn!(sink = if is_file { "file" } else { "remote" }, cause = %err, "final flush incomplete");
        }
    }
    let stats = writer.stats();
    if failed.is_some() {
        // Closing a stream whose file writer has died can wait on it for minutes (seen once
        // in eight full-disk runs): close it in the background, never holding up shutdown.
        let closing = std::thread::Builder::new()
            .name("cpe-viewer-failed-file".into())
            .spawn(move || drop(writer));
        if let Err(err) = closing {
            tracing::warn!(cause = %err, "cannot close the failed recording in the background");
        }
    } else {
        drop(writer); // closes the stream: the file gets its footer
    }
    SinkReport {
        abandoned: false,
        name: if is_file {
            "file".into()
        } else {
            "remote".into()
        },
        files,
        writer: stats,
        queue: queue.stats(),
        failed,
        discarded,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbered_paths_keep_dir_stem_and_extension() {
        assert_eq!(
            numbered_path(Path::new("/tmp/x/run.rrd"), 1),
            PathBuf::from("/tmp/x/run-0001.rrd")
        );
        assert_eq!(
            numbered_path(Path::new("run.rrd"), 12),
            PathBuf::from("run-0012.rrd")
        );
        assert_eq!(
            numbered_path(Path::new("run"), 3),
            PathBuf::from("run-0003.rrd")
        );
    }

    #[test]
    fn rotation_is_due_on_either_limit() {
        let r = Rotation {
            max_age: Some(Duration::from_secs(60)),
            max_bytes: Some(1000),
        };
        assert!(!r.is_due(Duration::from_secs(59), 999));
        assert!(r.is_due(Duration::from_secs(60), 0));
        assert!(r.is_due(Duration::ZERO, 1000));
        assert!(!Rotation::default().is_due(Duration::from_secs(1 << 20), u64::MAX));
        assert!(!Rotation::default().is_enabled());
    }
}
