//! `cpe-bridge replay`: a recorded capture → `cpe/<robot>/raw`, with its original timing.
//!
//! Data flow: a blocking thread reads the file in chunks through a [`LineDecoder`] (constant
//! memory), paces each sample by its `t_us` (unwrapped modulo 2^32, scaled by
//! [`ReplayOptions::speed`], or not at all with [`Pace::Max`]), and hands it to the
//! [`Outlet`] task, which publishes exactly as the serial bridge does (raw, log, status,
//! liveliness). A file is never dropped from: the reader waits for the publisher. At EOF it
//! returns a [`ReplaySummary`].
//!
//! Timing uses absolute deadlines from the first sample, so sleeping late never accumulates
//! drift. A `t_us` that goes backwards (a firmware restart inside the capture) does not wait.

use std::fs::File;
use std::io::Read;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_protocol::status::{BridgeStats, Source};
use cpe_protocol::wire::{Frame, LineDecoder};
use cpe_protocol::RobotId;
use cpe_runtime::io::{sleep_until, unix_ns_now};
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

use crate::outlet::{Event, Outlet, OutletConfig};
use crate::status::{Counters, SeqTracker};

/// How fast to replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Original timing scaled by this factor (2.0 = twice as fast).
    Speed(f64),
    /// As fast as the publisher takes them.
    Max,
}

/// Options of a replay. Build with [`ReplayOptions::new`], then change fields.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The capture, raw lines exactly as they came off the port (e.g. a `--record` file).
    pub input: PathBuf,
    /// Robot id for `cpe/<robot>/…`.
    pub robot: RobotId,
    /// Timing.
    pub pace: Pace,
    /// Period of `cpe/<robot>/status`.
    pub status_interval: Duration,
}

impl ReplayOptions {
    /// Replay `input` for `robot` in real time.
    pub fn new(input: impl Into<PathBuf>, robot: RobotId) -> Self {
        Self {
            input: input.into(),
            robot,
            pace: Pace::Speed(1.0),
            status_interval: Duration::from_secs(1),
        }
    }
}

/// What a replay did.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ReplaySummary {
    /// The counters (flattened).
    #[serde(flatten)]
    pub stats: BridgeStats,
    /// MBED time spanned by the published samples, s.
    pub capture_s: f64,
    /// Wall time the replay took, s.
    pub wall_s: f64,
    /// Whether it reached the end of the file (false if cancelled).
    pub complete: bool,
}

/// Turns wrapping `t_us` values into a monotone offset from the first sample, in µs.
#[derive(Debug, Clone, Copy, Default)]
pub struct TimeUnwrapper {
    last: Option<u32>,
    offset_us: u64,
}

impl TimeUnwrapper {
    /// Offset of this `t_us` from the first one, µs. Backwards steps count as zero.
    pub fn offset_us(&mut self, t_us: u32) -> u64 {
        if let Some(prev) = self.last {
            let d = t_us.wrapping_sub(prev);
            if d <= 1 << 31 {
                self.offset_us += u64::from(d);
            }
        }
        self.last = Some(t_us);
        self.offset_us
    }
}

/// Replay `opts.input` until its end or until `cancel` fires.
pub async fn run(
    session: zenoh::Session,
    opts: ReplayOptions,
    cancel: CancellationToken,
) -> anyhow::Result<ReplaySummary> {
    if let Pace::Speed(x) = opts.pace {
        anyhow::ensure!(
            x.is_finite() && x > 0.0,
            "--speed must be a positive number, got {x}"
        );
    }
    let file = File::open(&opts.input)
        .with_context(|| format!("cannot open capture {}", opts.input.display()))?;
    let outlet = Outlet::declare(
        &session,
        OutletConfig {
            robot: opts.robot.clone(),
            source: Source::Replay,
            publish_raw: true,
            status_interval: opts.status_interval,
            line_capacity_bytes_per_s: None,
            banner: None,
        },
    )
    .await?;
    let counters = Arc::new(Counters::new());
    counters.set_port_connected(true);
    let (tx, rx) = mpsc::channel(1024);
    let stop = cancel.child_token();
    let started = Instant::now();
    let reader = {
        let (counters, stop, opts) = (counters.clone(), stop.clone(), opts.clone());
        tokio::task::spawn_blocking(move || read_file(file, &opts, &counters, &tx, &stop))
    };
    let published = outlet.run(rx, counters.clone()).await;
    stop.cancel();
    let read = reader.await.context("replay reader join")?;
    published?;
    let (capture_us, complete) = read?;
    let summary = ReplaySummary {
        stats: counters.snapshot(),
        capture_s: capture_us as f64 * 1e-6,
        wall_s: started.elapsed().as_secs_f64(),
        complete,
    };
    tracing::info!(
        robot = %opts.robot,
        samples = summary.stats.samples,
        lost = summary.stats.lost,
        bad_lines = summary.stats.bad_lines,
        text_lines = summary.stats.text_lines,
        capture_s = summary.capture_s,
        wall_s = summary.wall_s,
        complete,
        "replay finished"
    );
    if complete && summary.stats.samples == 0 {
        anyhow::bail!(
            "{} holds no valid sample ({} bytes: {} bad lines{}, {} firmware text lines, {} blank \
             lines): is it a capture of the MBED stream (a `cpe-bridge serial --record` file)?",
            opts.input.display(),
            summary.stats.bytes,
            summary.stats.bad_lines,
            match summary.stats.bad_by_kind.describe() {
                d if d.is_empty() => String::new(),
                d => format!(" [{d}]"),
            },
            summary.stats.text_lines,
            summary.stats.blank_lines,
        );
    }
    Ok(summary)
}

/// Returns the last sample's time offset (µs) and whether EOF was reached.
fn read_file(
    mut file: File,
    opts: &ReplayOptions,
    counters: &Counters,
    tx: &mpsc::Sender<Event>,
    cancel: &CancellationToken,
) -> anyhow::Result<(u64, bool)> {
    let mut decoder = LineDecoder::new();
    let mut seq = SeqTracker::new();
    let mut clock = TimeUnwrapper::default();
    let mut buf = vec![0u8; 64 * 1024];
    let mut start: Option<Instant> = None;
    let mut offset_us = 0;
    loop {
        let n = match file.read(&mut buf) {
            Ok(0) => return Ok((offset_us, true)),
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => {
                return Err(e).with_context(|| format!("cannot read {}", opts.input.display()))
            }
        };
        counters.add_bytes(n);
        decoder.extend(&buf[..n]);
        while let Some(frame) = decoder.next_frame() {
            if cancel.is_cancelled() {
                return Ok((offset_us, false));
            }
            counters.add_frame(&frame);
            let ev = match frame {
                Frame::Sample(sample) => {
                    offset_us = clock.offset_us(sample.t_us);
                    if let Pace::Speed(x) = opts.pace {
                        let t0 = *start.get_or_insert_with(Instant::now);
                        let due = t0 + Duration::from_secs_f64(offset_us as f64 * 1e-6 / x);
                        if !sleep_until(due, cancel) {
                            return Ok((offset_us, false));
                        }
                    }
                    counters.add_seq_event(seq.observe(sample.seq));
                    Event::Sample(sample, unix_ns_now())
                }
                Frame::Text(text) => Event::Text(text, unix_ns_now()),
                Frame::Blank => continue,
                Frame::Bad(e) => {
                    tracing::debug!(robot = %opts.robot, cause = %e, "bad line dropped");
                    continue;
                }
            };
            // A file can wait: block instead of dropping.
            if tx.blocking_send(ev).is_err() {
                return Ok((offset_us, false));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_unwraps_across_2_pow_32() {
        let mut c = TimeUnwrapper::default();
        assert_eq!(c.offset_us(u32::MAX - 499), 0);
        assert_eq!(c.offset_us(u32::MAX), 499);
        assert_eq!(c.offset_us(500), 1000);
        // Backwards (firmware restart): no wait, no negative time.
        assert_eq!(c.offset_us(100), 1000);
        assert_eq!(c.offset_us(1100), 2000);
    }
}
