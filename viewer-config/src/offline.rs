//! `cpe-viewer offline`: a recorded capture straight to a Rerun recording, no Zenoh.
//!
//! ```text
//! CAPTURE ─▶ cpe_estimator::offline::estimate (decode + Estimator::step) ─▶ Event per output
//!     (torque, contact, pose; firmware text → log; truth file lines beside them)
//!     ─▶ RerunWriter (the live logger's writer) ─▶ OUT.rrd with the live layout (blueprint)
//! ```
//!
//! The estimation is the estimator's own offline loop ([`cpe_estimator::offline::estimate`]),
//! so the recording holds exactly what `cpe-estimator offline` prints. The entities are the live
//! logger's ([`RerunWriter`], [`crate::layout::paths`]), on the MBED clock (`mbed_time`). A
//! capture carries no wall clock, so the recording has no `rx_time` or `bridge_time` timeline.
//!
//! With `--truth` (what `cpe-bridge sim --truth` writes: one [`TruthMsg`] JSON line per sample)
//! the truth rows are merged in by `t_s`, so that each truth row is written before the estimate
//! of the same MBED time, as the live logger would see them. A progress bar (by bytes) is shown
//! on stderr when it is a terminal; a summary (rows, contacts, duration, rows/s) at the end.
//! A capture in which no sample decodes is an error, and the half-written recording is removed.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use cpe_estimator::offline::{self as est_offline, Step};
use cpe_protocol::config::{PipelineKind, RobotConfig};
use cpe_protocol::decode::Payload;
use cpe_protocol::msg::{LogMsg, TruthMsg};

use crate::event::Event;
use crate::writer::{Geometry, RerunWriter, WriterOptions, WriterStats};

/// Captures at least this large get a progress bar (when stderr is a terminal).
const PROGRESS_MIN_BYTES: u64 = 1 << 20;
/// Send the buffered columns after this many samples (the live sink flushes every 50 ms).
const FLUSH_EVERY_SAMPLES: u64 = 4096;

/// `cpe-viewer offline` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct OfflineArgs {
    /// The config, the capture and the pipeline.
    #[command(flatten)]
    pub capture: est_offline::CaptureArgs,
    /// Ground truth, one JSON object per sample (`cpe-bridge sim --truth FILE`), drawn beside
    /// the estimate.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// The recording to write (its folder must exist; a failed run leaves no file).
    #[arg(long, value_name = "OUT.rrd")]
    pub save: PathBuf,
    /// Overwrite an existing --save.
    #[arg(long)]
    pub force: bool,
}

/// What an offline recording run did.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct OfflineReport {
    /// The observer pipeline used.
    pub pipeline: PipelineKind,
    /// What the estimation saw (bytes, decoder and estimator counters).
    pub estimation: est_offline::Summary,
    /// Truth rows written.
    pub truth_rows: u64,
    /// Writer counters (rows = entity rows sent to Rerun).
    pub writer: WriterStats,
    /// MBED time covered, s (the last sample's `t_s`).
    pub mbed_s: f64,
    /// Wall time of the run, until the file was complete.
    pub wall_s: f64,
}

impl OfflineReport {
    /// Samples per second of wall time.
    pub fn samples_per_s(&self) -> f64 {
        self.estimation.estimator.samples as f64 / self.wall_s.max(1e-9)
    }

    /// Entity rows per second of wall time.
    pub fn rows_per_s(&self) -> f64 {
        self.writer.rows as f64 / self.wall_s.max(1e-9)
    }

    /// One line for people.
    pub fn describe(&self, save: &Path) -> String {
        format!(
            "{}\nwrote {}: {} rows ({} truth rows), {} contacts, {:.1} s of MBED time in {:.2} s \
             ({:.0} samples/s, {:.0} rows/s)",
            self.estimation.describe(self.pipeline),
            save.display(),
            self.writer.rows,
            self.truth_rows,
            self.estimation.estimator.contacts,
            self.mbed_s,
            self.wall_s,
            self.samples_per_s(),
            self.rows_per_s(),
        )
    }
}

/// Truth JSON lines, read one at a time.
struct TruthReader {
    path: PathBuf,
    lines: std::io::Lines<BufReader<std::fs::File>>,
    line_no: u64,
    next: Option<TruthMsg>,
}

impl TruthReader {
    fn open(path: &Path) -> anyhow::Result<Self> {
        let f = std::fs::File::open(path)
            .with_context(|| format!("cannot open truth {}", path.display()))?;
        let mut r = Self {
            path: path.to_owned(),
            lines: BufReader::with_capacity(1 << 16, f).lines(),
            line_no: 0,
            next: None,
        };
        r.advance()?;
        anyhow::ensure!(
            r.next.is_some(),
            "truth {} holds no truth line (one JSON object per sample, as `cpe-bridge sim \
             --truth` writes)",
            path.display()
        );
        Ok(r)
    }

    fn advance(&mut self) -> anyhow::Result<()> {
        self.next = None;
        for line in self.lines.by_ref() {
            self.line_no += 1;
            let line =
                line.with_context(|| format!("cannot read truth {}", self.path.display()))?;
            if line.trim().is_empty() {
                continue;
            }
            let m: TruthMsg = serde_json::from_str(&line).with_context(|| {
                format!(
                    "truth {} line {} is not a truth object ({{\"t_s\", \"seq\", \
                     \"in_contact\", …}})",
                    self.path.display(),
                    self.line_no
                )
            })?;
            self.next = Some(m);
            break;
        }
        Ok(())
    }

    /// The next truth row if it is at or before `t_s`.
    fn pop_until(&mut self, t_s: f64) -> anyhow::Result<Option<TruthMsg>> {
        match self.next {
            Some(m) if m.t_s <= t_s + 1e-9 => {
                self.advance()?;
                Ok(Some(m))
            }
            _ => Ok(None),
        }
    }
}

/// Estimate over `input` and write the recording through `writer` (the caller owns the stream
/// and closes it). `truth`, when given, is merged in by MBED time. Returns the estimation
/// summary, the truth rows written and the last sample's MBED time.
fn record(
    cfg: &RobotConfig,
    pipeline: PipelineKind,
    ignore_banner: bool,
    input: &mut dyn std::io::Read,
    mut truth: Option<TruthReader>,
    writer: &mut RerunWriter,
    on_progress: impl FnMut(u64),
) -> anyhow::Result<(est_offline::Summary, u64, f64)> {
    let robot: Arc<str> = Arc::from(cfg.robot.id.as_str());
    let mut truth_rows = 0u64;
    let mut samples = 0u64;
    let mut last_t_s = 0.0f64;
    let event = |payload| Event {
        robot: Arc::clone(&robot),
        rx_unix_ns: 0, // no wall clock in a capture (the writer has no rx timeline here)
        payload,
    };
    let summary = est_offline::estimate_with(
        cfg,
        pipeline,
        ignore_banner,
        input,
        |step| {
            match step {
                Step::Output(o) => {
                    let t_s = o.torque.t_s;
                    if let Some(tr) = truth.as_mut() {
                        while let Some(m) = tr.pop_until(t_s)? {
                            writer.handle(&event(Payload::Truth(m)));
                            truth_rows += 1;
                        }
                    }
                    writer.handle(&event(Payload::Torque(o.torque)));
                    writer.handle(&event(Payload::Contact(o.contact)));
                    writer.handle(&event(Payload::Pose(o.pose)));
                    samples += 1;
                    last_t_s = t_s;
                    if samples.is_multiple_of(FLUSH_EVERY_SAMPLES) {
                        writer.flush_series();
                    }
                }
                Step::Text(text) => writer.handle(&event(Payload::Log(LogMsg {
                    rx_unix_ns: 0,
                    text: text.to_owned(),
                }))),
            }
            Ok(())
        },
        on_progress,
    )?;
    // Truth past the last estimate (the capture was cut short) is still the truth.
    if let Some(tr) = truth.as_mut() {
        while let Some(m) = tr.pop_until(f64::INFINITY)? {
            writer.handle(&event(Payload::Truth(m)));
            truth_rows += 1;
        }
    }
    writer.flush_series();
    Ok((summary, truth_rows, last_t_s))
}

/// Run `cpe-viewer offline`: write `args.save` and return what was done.
pub fn run(args: &OfflineArgs) -> anyhow::Result<OfflineReport> {
    let t0 = Instant::now();
    let est_offline::Capture {
        cfg,
        pipeline,
        mut input,
        size,
        ignore_banner,
    } = args.capture.open()?;
    // A bad truth file fails before the recording is created.
    let truth = args.truth.as_deref().map(TruthReader::open).transpose()?;
    // Written beside the destination and renamed at the end: a failed run leaves nothing and
    // a refused one leaves the old file as it was.
    crate::sinks::check_writable(&args.save, args.force)?;
    let out = cpe_estimator::output::AtomicOutput::new(&args.save, "--save", args.force)?;
    let robots = vec![cfg.robot.id.to_string()];
    let rec = crate::sinks::open_file(
        out.temp(),
        &format!("cpe-offline-{}", cpe_runtime::io::unix_ns_now()),
        &robots,
    )?;
    let opts = WriterOptions {
        geometry: Geometry::from_config(&cfg),
        rx_timeline: false,
        ..WriterOptions::default()
    };
    let mut writer = RerunWriter::new(rec, opts);
    let result = est_offline::with_progress(size, PROGRESS_MIN_BYTES, |progress| {
        record(
            &cfg,
            pipeline,
            ignore_banner,
            &mut input,
            truth,
            &mut writer,
            progress,
        )
    });
    let checked = result
        .with_context(|| format!("offline recording of {}", args.capture.input.display()))
        .and_then(|r| {
            est_offline::ensure_samples(&r.0, &args.capture.input)?;
            Ok(r)
        });
    let (estimation, truth_rows, mbed_s) = match checked {
        Ok(r) => r,
        Err(e) => {
            drop(writer);
            // Not a recording of anything: leave no file that looks like one (`out` removes
            // the temporary file).
            return Err(e);
        }
    };
    let stats = writer.stats();
    writer
        .stream()
        .flush_with_timeout(Duration::from_secs(60))
        .with_context(|| format!("cannot write {}", args.save.display()))?;
    drop(writer); // closes the file: footer written
    out.commit()?;
    Ok(OfflineReport {
        pipeline,
        estimation,
        truth_rows,
        writer: stats,
        mbed_s,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// [`run`], then the summary on stderr (the `offline` subcommand).
pub fn run_cli(args: &OfflineArgs) -> anyhow::Result<()> {
    let report = run(args)?;
    eprintln!("{}", report.describe(&args.save));
    Ok(())
}
