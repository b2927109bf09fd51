//! `cpe-bridge serial`: the MBED serial port → `cpe/<robot>/raw`, surviving unplugs.
//!
//! Data flow: a dedicated blocking thread owns the port ([`serialport`]) and a
//! [`LineDecoder`]; it reads with a short timeout, optionally appends the raw lines to the
//! `--record` file, decodes, tracks seq gaps, and hands samples and firmware text to the
//! [`Outlet`] task over a bounded channel. The async runtime is never blocked by the port.
//!
//! * **Unplug.** `Ok(0)`, `BrokenPipe`, `EIO` or any other read error except a timeout is a
//!   disconnect: one WARN, the port is closed, the decoder's partial line is forgotten, and the
//!   path is reopened with a backoff ([`SerialOptions::backoff_min`] doubling to
//!   [`SerialOptions::backoff_max`]); it never spins. Samples sent while unplugged show up as a
//!   seq gap (`lost`). A path that does not exist at start is waited for the same way (the
//!   `/dev/serial/by-id/…` link only appears once the robot is plugged in).
//! * **No silent loss.** The raw publisher blocks instead of dropping (see [`crate::outlet`]); if
//!   the local queue to it is ever full, the sample is counted in `dropped` and logged at ERROR.
//! * **Record.** Complete lines are appended exactly as received and written through to the
//!   file as they complete, so a crash loses at most the line in progress.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::status::Source;
use cpe_protocol::wire::{Frame, LineDecoder};
use cpe_protocol::RobotId;
use cpe_runtime::io::{is_transient, sleep_cancellable, unix_ns_now};
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

use crate::outlet::{Event, Outlet, OutletConfig};
use crate::status::{Counters, SeqEvent, SeqTracker};

/// Counters of a finished (or running) serial bridge (the same counters as the status).
pub type SerialStats = cpe_protocol::status::BridgeStats;

/// The firmware's baud rate: a 1 kHz stream of ~65-byte lines needs about 650 kbit/s with 8N1
/// framing (10 bits a byte), which 921600 carries and 115200 cannot.
pub const DEFAULT_BAUD: u32 = 921_600;

/// While the port is missing, how often the WARN that says so is repeated.
pub const MISSING_WARN_EVERY: Duration = Duration::from_secs(30);

/// Options of the serial bridge. Build with [`SerialOptions::new`], then change fields.
#[derive(Debug, Clone)]
pub struct SerialOptions {
    /// Port path, e.g. `/dev/serial/by-id/usb-mbed_…` (stable across replugs) or a pty.
    pub port: PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Robot id for `cpe/<robot>/…`.
    pub robot: RobotId,
    /// Append exact raw lines here.
    pub record: Option<PathBuf>,
    /// Period of `cpe/<robot>/status`.
    pub status_interval: Duration,
    /// First delay before reopening a lost port.
    pub backoff_min: Duration,
    /// Largest delay between reopen attempts.
    pub backoff_max: Duration,
    /// Read timeout of the port (bounds the shutdown latency; a timeout is not a disconnect).
    pub read_timeout: Duration,
    /// Capacity of the queue from the reader thread to the publisher, in events.
    pub queue_capacity: usize,
    /// Forward `cpe/<robot>/cmd` and `estop` down the port through this gate (`--config`);
    /// `None`: the bridge only listens.
    pub downlink: Option<crate::gate::GateConfig>,
    /// Check the firmware's boot banner against the config (`--config`); `None`: no check.
    pub banner: Option<crate::outlet::BannerCheck>,
}

impl SerialOptions {
    /// Options for `port` at `baud` for `robot`, the rest default.
    pub fn new(port: impl Into<PathBuf>, baud: u32, robot: RobotId) -> Self {
        Self {
            port: port.into(),
            baud,
            robot,
            record: None,
            status_interval: Duration::from_secs(1),
            backoff_min: Duration::from_millis(100),
            backoff_max: Duration::from_secs(2),
            read_timeout: Duration::from_millis(100),
            queue_capacity: 16_384,
            downlink: None,
            banner: None,
        }
    }
}

/// Run the serial bridge until `cancel` fires. Survives the port disappearing.
pub async fn run(
    session: zenoh::Session,
    opts: SerialOptions,
    cancel: CancellationToken,
) -> anyhow::Result<SerialStats> {
    let reading = Reading::start(opts, &cancel)?;
    reading.publish(&session).await
}

/// Like [`run`], but the port is read (and `--record`ed) from the start, while `connect` is
/// still opening the Zenoh session: a client whose router is not up yet records everything and
/// queues up to [`SerialOptions::queue_capacity`] events for when it is; beyond that, samples
/// are dropped and counted, as for any full queue. The session that `connect` opens is closed
/// at the end. If `cancel` fires before it opens, the counters so far are returned.
pub async fn run_connecting(
    connect: impl std::future::Future<Output = anyhow::Result<zenoh::Session>>,
    opts: SerialOptions,
    cancel: CancellationToken,
) -> anyhow::Result<SerialStats> {
    let robot = opts.robot.to_string();
    let reading = Reading::start(opts, &cancel)?;
    tokio::pin!(connect);
    let mut waited = false;
    let opened = loop {
        tokio::select! {
            s = &mut connect => break Some(s),
            () = cancel.cancelled() => break None,
            () = tokio::time::sleep(CONNECT_NOTICE), if !waited => {
                waited = true;
                tracing::warn!(robot, "zenoh is not connected yet (is the router up?); \
                    reading and recording the port meanwhile, publishing once connected");
            }
        }
    };
    let session = match opened {
        Some(Ok(session)) => session,
        Some(Err(e)) => {
            reading.stop().await?;
            return Err(e);
        }
        None => return reading.stop().await,
    };
    if waited {
        tracing::info!(robot, "zenoh connected; publishing");
    }
    let result = reading.publish(&session).await;
    if let Err(e) = session.close().await {
        tracing::warn!(cause = %e, "zenoh session did not close cleanly");
    }
    result
}

/// How long [`run_connecting`] waits for the session before saying so.
const CONNECT_NOTICE: Duration = Duration::from_secs(1);

/// The reader thread, started, and the queue it fills.
struct Reading {
    robot: RobotId,
    baud: u32,
    status_interval: Duration,
    downlink: Option<crate::gate::GateConfig>,
    banner: Option<crate::outlet::BannerCheck>,
    port: PortSlot,
    counters: Arc<Counters>,
    rx: mpsc::Receiver<Event>,
    stop: CancellationToken,
    thread: std::thread::JoinHandle<()>,
}

impl Reading {
    /// Check `opts`, open the record file and start reading the port.
    fn start(opts: SerialOptions, cancel: &CancellationToken) -> anyhow::Result<Self> {
        anyhow::ensure!(opts.baud > 0, "the baud rate must be positive");
        check_could_be_a_port(&opts.port)?;
        anyhow::ensure!(
            opts.queue_capacity > 0,
            "the queue capacity must be positive"
        );
        let recorder = match &opts.record {
            Some(path) => Some(Recorder::open(path)?),
            None => None,
        };
        let counters = Arc::new(Counters::new());
        let (tx, rx) = mpsc::channel(opts.queue_capacity);
        let stop = cancel.child_token();
        let (robot, baud, status_interval) = (opts.robot.clone(), opts.baud, opts.status_interval);
        let downlink = opts.downlink.clone();
        let banner = opts.banner.clone();
        let port = PortSlot::default();
        let thread = {
            let (counters, stop, port) = (counters.clone(), stop.clone(), port.clone());
            std::thread::Builder::new()
                .name(format!("serial-{}", opts.robot))
                .spawn(move || Reader::new(opts, counters, tx, recorder, port).run(&stop))
                .context("cannot start the serial reader thread")?
        };
        Ok(Self {
            robot,
            baud,
            status_interval,
            downlink,
            banner,
            port,
            counters,
            rx,
            stop,
            thread,
        })
    }

    /// Declare the downlink (with `--config`) and the outlet on `session`, and publish until
    /// cancelled (or a publish error).
    async fn publish(self, session: &zenoh::Session) -> anyhow::Result<SerialStats> {
        // The downlink's subscribers before the outlet's liveliness token (docs/interface.md:
        // a commander waits for the token).
        let downlink = match &self.downlink {
            Some(cfg) => {
                let declared = crate::downlink::Downlink::declare(
                    session,
                    &self.robot,
                    cfg.clone(),
                    self.port.clone(),
                    self.counters.clone(),
                )
                .await;
                match declared {
                    Ok(d) => Some(d),
                    Err(e) => {
                        self.stop().await?;
                        return Err(e);
                    }
                }
            }
            None => None,
        };
        let outlet = Outlet::declare(
            session,
            OutletConfig {
                robot: self.robot.clone(),
                source: Source::Serial,
                publish_raw: true,
                status_interval: self.status_interval,
                // 8N1: ten bits on the line per byte.
                line_capacity_bytes_per_s: Some(f64::from(self.baud) / 10.0),
                banner: self.banner.clone(),
            },
        )
        .await;
        let outlet = match outlet {
            Ok(outlet) => outlet,
            Err(e) => {
                self.stop().await?;
                return Err(e);
            }
        };
        let Self {
            counters,
            rx,
            stop,
            thread,
            ..
        } = self;
        let commands = downlink.map(|d| tokio::spawn(d.run(stop.clone())));
        let published = outlet.run(rx, counters.clone()).await;
        // The outlet only ends early on a publish error: stop the reader (and the downlink,
        // which stops the wheels as it leaves) then.
        stop.cancel();
        if let Some(commands) = commands {
            commands.await.context("downlink task join")??;
        }
        join(thread).await?;
        published?;
        Ok(counters.snapshot())
    }

    /// Stop the reader without publishing; the counters so far.
    async fn stop(self) -> anyhow::Result<SerialStats> {
        self.stop.cancel();
        join(self.thread).await?;
        Ok(self.counters.snapshot())
    }
}

/// A path that exists but can never be a serial device (a regular file, a folder) is an error
/// now rather than a port waited for forever. A missing path is fine: the device may be
/// plugged in later.
fn check_could_be_a_port(path: &Path) -> anyhow::Result<()> {
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(());
    };
    let kind = if meta.is_dir() {
        "a folder"
    } else if meta.is_file() {
        "a regular file"
    } else {
        return Ok(());
    };
    anyhow::bail!(
        "--port {} is {kind}, not a serial device (give the MBED's /dev/serial/by-id/usb-… \
         or /dev/ttyACM… path; to publish a recorded capture, use `cpe-bridge replay --input`)",
        path.display()
    )
}

/// Wait for the reader thread without blocking the runtime.
async fn join(thread: std::thread::JoinHandle<()>) -> anyhow::Result<()> {
    tokio::task::spawn_blocking(move || thread.join())
        .await
        .context("serial reader join")?
        .map_err(|_| anyhow::anyhow!("the serial reader thread panicked"))
}

/// The `--record` file: complete lines, exactly as received, written through per line.
struct Recorder {
    path: PathBuf,
    file: File,
    /// Bytes in the file: everything written completely.
    len: u64,
    partial: Vec<u8>,
    /// When the last write failed, while the file cannot be written.
    failed_at: Option<Instant>,
    /// Bytes lost to failed writes.
    not_recorded: u64,
}

/// After a failed write, the record file is tried again this long later.
const RECORD_RETRY: Duration = Duration::from_secs(5);

/// A partial line longer than this is written out as is (garbage without newlines).
const RECORD_PARTIAL_MAX: usize = 4096;

impl Recorder {
    fn open(path: &Path) -> anyhow::Result<Self> {
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open record file {}", path.display()))?;
        let len = file
            .metadata()
            .with_context(|| format!("cannot read the length of {}", path.display()))?
            .len();
        Ok(Self {
            path: path.to_owned(),
            file,
            len,
            partial: Vec::new(),
            failed_at: None,
            not_recorded: 0,
        })
    }

    /// Append the complete lines in `bytes`, keep the tail for later.
    fn write(&mut self, bytes: &[u8]) {
        let Some(last_nl) = bytes.iter().rposition(|&b| b == b'\n') else {
            self.partial.extend_from_slice(bytes);
            if self.partial.len() > RECORD_PARTIAL_MAX {
                let chunk = std::mem::take(&mut self.partial);
                self.append(&chunk);
            }
            return;
        };
        let mut chunk = std::mem::take(&mut self.partial);
        chunk.extend_from_slice(&bytes[..=last_nl]);
        self.append(&chunk);
        self.partial.extend_from_slice(&bytes[last_nl + 1..]);
    }

    fn append(&mut self, chunk: &[u8]) {
        if let Some(at) = self.failed_at {
            // A full disk: retry now and then, not with every line (a disk with a few bytes
            // free would otherwise take a line, refuse the next, and so on).
            if at.elapsed() < RECORD_RETRY {
                self.not_recorded += chunk.len() as u64;
                return;
            }
        }
        // `File` is unbuffered: write_all hands the bytes to the kernel, so a crash of this
        // process cannot lose them.
        match self.file.write_all(chunk) {
            Ok(()) => {
                if self.failed_at.take().is_some() {
                    tracing::info!(file = %self.path.display(), not_recorded_bytes = self.not_recorded,
                        "recording again");
                }
                self.len += chunk.len() as u64;
            }
            Err(e) => {
                // A full disk can take part of the chunk: cut the file back to its last
                // complete line, so what was recorded stays a clean capture.
                let cut = self.file.set_len(self.len);
                self.not_recorded += chunk.len() as u64;
                if self.failed_at.is_none() {
                    tracing::error!(file = %self.path.display(), cause = %e, kept_bytes = self.len,
                        cut_back = cut.is_ok(),
                        "cannot append to the record file (disk full?): its lines so far are kept; \
                         the bridge goes on publishing, and retries the file every 5 s");
                }
                self.failed_at = Some(Instant::now());
            }
        }
    }

    /// The port was lost: the partial line's tail will never come.
    fn forget_partial(&mut self) {
        self.partial.clear();
    }
}

/// The write side of the open port, for the downlink: a second handle of the port the reader
/// opened, replaced when it reopens, empty while it is closed.
#[derive(Clone, Default)]
struct PortSlot(Arc<std::sync::Mutex<Option<serialport::TTYPort>>>);

impl PortSlot {
    fn open(&self, port: &serialport::TTYPort, robot: &str) {
        let clone = port.try_clone_native();
        if let Err(e) = &clone {
            tracing::warn!(robot, cause = %e, "cannot open the serial port for writing: commands are not sent down");
        }
        if let Ok(mut slot) = self.0.lock() {
            *slot = clone.ok();
        }
    }

    fn close(&self) {
        if let Ok(mut slot) = self.0.lock() {
            *slot = None;
        }
    }
}

impl crate::downlink::LineSink for PortSlot {
    /// Write the line down the port now (a line is at most 37 bytes; the port's write waits at
    /// most its timeout). `false` while the port is closed or when the write fails.
    fn send(&self, cmd: &cpe_protocol::downlink::Command) -> bool {
        let Ok(line) = cpe_protocol::downlink::EncodedCommand::new(cmd) else {
            return false;
        };
        let Ok(mut slot) = self.0.lock() else {
            return false;
        };
        let Some(port) = slot.as_mut() else {
            return false;
        };
        match port.write_all(line.as_bytes()) {
            Ok(()) => true,
            Err(e) => {
                tracing::debug!(cause = %e, "cannot write a command line to the serial port");
                false
            }
        }
    }
}

/// Why the port was closed.
enum Closed {
    Cancelled,
    Lost(String),
}

/// The blocking reader: owns the port, the decoder and the recorder.
struct Reader {
    opts: SerialOptions,
    port: PortSlot,
    counters: Arc<Counters>,
    tx: mpsc::Sender<Event>,
    recorder: Option<Recorder>,
    decoder: LineDecoder,
    seq: SeqTracker,
    drop_logged: Option<Instant>,
}

impl Reader {
    fn new(
        opts: SerialOptions,
        counters: Arc<Counters>,
        tx: mpsc::Sender<Event>,
        recorder: Option<Recorder>,
        port: PortSlot,
    ) -> Self {
        Self {
            opts,
            port,
            counters,
            tx,
            recorder,
            decoder: LineDecoder::new(),
            seq: SeqTracker::new(),
            drop_logged: None,
        }
    }

    fn run(mut self, cancel: &CancellationToken) {
        let port_name = self.opts.port.display().to_string();
        let robot = self.opts.robot.to_string();
        let mut backoff = self.opts.backoff_min;
        let mut ever_open = false;
        // Since when the port is unavailable, and when that was last said (WARN, then again
        // every MISSING_WARN_EVERY so that a wait is never silent).
        let mut outage: Option<(Instant, Instant)> = None;
        while !cancel.is_cancelled() {
            let port = serialport::new(port_name.clone(), self.opts.baud)
                .timeout(self.opts.read_timeout)
                .open_native();
            let mut port = match port {
                Ok(port) => port,
                Err(e) => {
                    let now = Instant::now();
                    match &mut outage {
                        None => {
                            tracing::warn!(robot, port = %port_name, cause = %e,
                                "cannot open serial port; retrying with backoff");
                            outage = Some((now, now));
                        }
                        Some((since, said)) if now.duration_since(*said) >= MISSING_WARN_EVERY => {
                            tracing::warn!(robot, port = %port_name, cause = %e,
                                waited_s = now.duration_since(*since).as_secs(),
                                "still waiting for the serial port");
                            *said = now;
                        }
                        Some(_) => {
                            tracing::debug!(robot, port = %port_name, cause = %e, "serial port still unavailable");
                        }
                    }
                    sleep_cancellable(backoff, cancel);
                    backoff = (backoff * 2).min(self.opts.backoff_max);
                    continue;
                }
            };
            if ever_open {
                self.counters.add_reconnect();
                tracing::info!(robot, port = %port_name, "serial port back; resuming");
            } else {
                tracing::info!(robot, port = %port_name, baud = self.opts.baud, "serial port open");
            }
            ever_open = true;
            backoff = self.opts.backoff_min;
            self.decoder.reset();
            if let Some(r) = &mut self.recorder {
                r.forget_partial();
            }
            self.counters.set_port_connected(true);
            self.port.open(&port, &robot);
            let closed = self.read_until_closed(&mut port, cancel);
            self.port.close();
            self.counters.set_port_connected(false);
            drop(port);
            match closed {
                Closed::Cancelled => break,
                Closed::Lost(cause) => {
                    tracing::warn!(robot, port = %port_name, cause = %cause,
                        "serial port lost; reopening with backoff");
                    let now = Instant::now();
                    outage = Some((now, now));
                    // Never spin: wait before the first reopen too.
                    sleep_cancellable(backoff, cancel);
                    backoff = (backoff * 2).min(self.opts.backoff_max);
                }
            }
        }
        tracing::debug!(robot, "serial reader stopped");
    }

    fn read_until_closed(&mut self, port: &mut impl Read, cancel: &CancellationToken) -> Closed {
        let mut buf = [0u8; 4096];
        loop {
            if cancel.is_cancelled() {
                return Closed::Cancelled;
            }
            match port.read(&mut buf) {
                Ok(0) => return Closed::Lost("end of file".into()),
                Ok(n) => self.ingest(&buf[..n]),
                Err(e) if is_transient(&e) => {}
                // BrokenPipe (hang-up), EIO, ENXIO, ENODEV, …: the device is gone.
                Err(e) => return Closed::Lost(e.to_string()),
            }
        }
    }

    fn ingest(&mut self, bytes: &[u8]) {
        let rx_unix_ns = unix_ns_now();
        self.counters.add_bytes(bytes.len());
        if let Some(r) = &mut self.recorder {
            r.write(bytes);
        }
        self.decoder.extend(bytes);
        while let Some(frame) = self.decoder.next_frame() {
            self.counters.add_frame(&frame);
            match frame {
                Frame::Sample(sample) => {
                    let ev = self.seq.observe(sample.seq);
                    if let SeqEvent::Gap(n) = ev {
                        tracing::debug!(robot = %self.opts.robot, seq = sample.seq, missing = n, "seq gap");
                    }
                    self.counters.add_seq_event(ev);
                    self.send(Event::Sample(sample, rx_unix_ns));
                }
                Frame::Text(text) => self.send(Event::Text(text, rx_unix_ns)),
                Frame::Blank => {}
                Frame::Bad(e) => {
                    tracing::debug!(robot = %self.opts.robot, cause = %e, "bad line dropped");
                }
            }
        }
    }

    fn send(&mut self, ev: Event) {
        match self.tx.try_send(ev) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.counters.add_dropped();
                // Data loss: ERROR, at most once a second so a long stall does not flood the log.
                let now = Instant::now();
                if self
                    .drop_logged
                    .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
                {
                    self.drop_logged = Some(now);
                    tracing::error!(robot = %self.opts.robot,
                        dropped = self.counters.snapshot().dropped,
                        "publisher queue full: samples dropped");
                }
            }
            // The outlet has stopped (publish error); the reader is being cancelled.
            Err(mpsc::error::TrySendError::Closed(_)) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A port that returns a scripted sequence of read results.
    struct Script(std::collections::VecDeque<std::io::Result<Vec<u8>>>);

    impl Read for Script {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            match self.0.pop_front() {
                Some(Ok(bytes)) => {
                    buf[..bytes.len()].copy_from_slice(&bytes);
                    Ok(bytes.len())
                }
                Some(Err(e)) => Err(e),
                None => panic!("read past the end of the script: the reader did not stop"),
            }
        }
    }

    fn line(seq: u32) -> Vec<u8> {
        cpe_protocol::wire::encode(&cpe_protocol::wire::Sample {
            seq,
            ..Default::default()
        })
        .into_bytes()
    }

    /// Reads `script` until the reader gives up on the port; returns why, and what was sent.
    fn read_script(
        script: Vec<std::io::Result<Vec<u8>>>,
    ) -> (Option<String>, Vec<Event>, BridgeStatsView) {
        let counters = Arc::new(Counters::new());
        let (tx, mut rx) = mpsc::channel(64);
        let mut reader = Reader::new(options(), counters.clone(), tx, None, PortSlot::default());
        let closed =
            reader.read_until_closed(&mut Script(script.into()), &CancellationToken::new());
        let mut events = Vec::new();
        while let Ok(ev) = rx.try_recv() {
            events.push(ev);
        }
        let why = match closed {
            Closed::Lost(cause) => Some(cause),
            Closed::Cancelled => None,
        };
        (why, events, counters.snapshot())
    }

    type BridgeStatsView = cpe_protocol::status::BridgeStats;

    fn options() -> SerialOptions {
        SerialOptions::new("/dev/null", DEFAULT_BAUD, RobotId::new("r1").expect("id"))
    }

    fn os_error(code: i32) -> std::io::Error {
        std::io::Error::from_raw_os_error(code)
    }

    #[test]
    fn timeouts_are_not_disconnects_but_eof_epipe_and_eio_are() {
        use std::io::ErrorKind;
        for (end, name) in [
            (Ok(Vec::new()), "Ok(0)"),
            (Err(ErrorKind::BrokenPipe.into()), "BrokenPipe"),
            (Err(os_error(libc::EIO)), "EIO"),
            (Err(os_error(libc::ENXIO)), "ENXIO"),
        ] {
            let (why, events, stats) = read_script(vec![
                Ok(line(1)),
                Err(ErrorKind::TimedOut.into()),
                Err(ErrorKind::Interrupted.into()),
                Ok(line(2)[..10].to_vec()),
                Err(ErrorKind::TimedOut.into()),
                Ok(line(2)[10..].to_vec()),
                Ok(line(4)),
                end,
            ]);
            assert!(why.is_some(), "{name} must be a disconnect");
            let seqs: Vec<u32> = events
                .iter()
                .filter_map(|e| match e {
                    Event::Sample(s, _) => Some(s.seq),
                    _ => None,
                })
                .collect();
            assert_eq!(seqs, [1, 2, 4], "{name}: a timeout must not cut a line");
            assert_eq!(stats.lost, 1, "{name}: the seq gap 2 → 4");
        }
    }

    #[test]
    fn a_full_queue_counts_every_dropped_sample() {
        let counters = Arc::new(Counters::new());
        let (tx, _rx) = mpsc::channel(2);
        let mut reader = Reader::new(options(), counters.clone(), tx, None, PortSlot::default());
        let bytes: Vec<u8> = (0..5).flat_map(line).collect();
        reader.ingest(&bytes);
        assert_eq!(counters.snapshot().dropped, 3);
        assert_eq!(
            counters.snapshot().lost,
            0,
            "queue drops are not seq gaps at the port"
        );
    }

    #[test]
    fn files_and_folders_can_never_be_ports_but_missing_paths_can_appear() {
        let dir = tempfile::tempdir().expect("temp dir");
        let file = dir.path().join("capture.log");
        std::fs::write(&file, b"$CPE1...\n").expect("write");
        for (path, kind) in [
            (dir.path().to_owned(), "a folder"),
            (file, "a regular file"),
        ] {
            let err = check_could_be_a_port(&path)
                .expect_err("not a port")
                .to_string();
            assert!(err.contains(kind), "{err}");
        }
        check_could_be_a_port(&dir.path().join("not-plugged-in-yet")).expect("may appear later");
        check_could_be_a_port(Path::new("/dev/null")).expect("a device");
    }

    #[test]
    fn recorder_writes_only_complete_lines_and_forgets_cut_ones() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("rec.txt");
        let mut r = Recorder::open(&path).expect("open");
        r.write(b"$A*00\r\n$B");
        assert_eq!(std::fs::read(&path).expect("read"), b"$A*00\r\n");
        r.write(b"C*11\r\nboot");
        r.forget_partial();
        r.write(b"ok\n");
        assert_eq!(
            std::fs::read(&path).expect("read"),
            b"$A*00\r\n$BC*11\r\nok\n"
        );
    }
}
