//! `cpe-estimator offline`: the estimation core over a recorded capture, no Zenoh.
//!
//! The capture is read exactly as it came off the serial port (or from stdin with `-`), in
//! 64 KiB chunks through [`cpe_protocol::wire::LineDecoder`], so memory stays constant however long
//! the file is. Every decoded sample goes through the same [`Estimator::step`] as the live
//! service, in [`estimate`] (which `cpe-viewer offline` shares to write a Rerun recording
//! instead), and one JSON line `{"torque": …, "pose": …, "contact": …}` (docs/interface.md §2 fields) is
//! written per sample to `--output` or stdout, buffered. A progress bar (by bytes read) is shown
//! on stderr only when stderr is a terminal and the input is a large file; a summary (samples,
//! lost, bad lines by kind, text lines, contacts) goes to stderr at the end. An input in which
//! no sample decodes (an empty file, random bytes, a truth file given as the capture) is an
//! error, so that scripts can tell.
//!
//! The pipeline is `--pipeline`, else `[estimator] pipeline` in the config, else
//! [`PipelineKind::DEFAULT`]. The output depends only on the input bytes and the config.

use std::fs::File;
use std::io::{self, IsTerminal, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::wire::{DecodeStats, Frame, LineDecoder, Sample, FRAME_BATCH};

use crate::contact_log::ContactLog;
use crate::core::{Estimator, Output, PipelineKind, Stats};
use crate::json_line::LineEncoder;

/// Inputs larger than this get a progress bar (when stderr is a terminal).
pub(crate) const PROGRESS_MIN_BYTES: u64 = 8 << 20;
/// Read chunk size.
const CHUNK_BYTES: usize = 64 << 10;
/// The JSON lines are handed to the output in batches of about this many bytes.
const OUT_BATCH_BYTES: usize = 1 << 20;

/// What every offline command reads: a robot config and a raw capture, estimated with one
/// pipeline (`cpe-estimator offline`, `cpe-viewer offline`).
#[derive(Debug, Clone, clap::Args)]
pub struct CaptureArgs {
    /// Robot configuration (TOML): the estimator's parameters (and the drawing's geometry).
    #[arg(long)]
    pub config: PathBuf,
    /// Raw capture, exactly as it came off the serial port (`-` for stdin).
    #[arg(long)]
    pub input: PathBuf,
    /// Observer pipeline: paper, coupled or kalman (default: `[estimator] pipeline` in the
    /// config, else kalman).
    #[arg(long, value_name = "NAME")]
    pub pipeline: Option<PipelineKind>,
    /// Go on (with a WARN) when the firmware's boot banner contradicts the config (its encoder
    /// counts per revolution); without it that is an error.
    #[arg(long)]
    pub ignore_banner: bool,
}

/// A capture opened by [`CaptureArgs::open`].
pub struct Capture {
    /// The loaded, validated config.
    pub cfg: RobotConfig,
    /// `--pipeline`, else the config's.
    pub pipeline: PipelineKind,
    /// The capture's bytes.
    pub input: Box<dyn Read>,
    /// Its size in bytes, when known (not for stdin).
    pub size: Option<u64>,
    /// `--ignore-banner`.
    pub ignore_banner: bool,
}

impl CaptureArgs {
    /// Load the config and open the capture; errors name the file.
    pub fn open(&self) -> anyhow::Result<Capture> {
        let cfg = RobotConfig::load(&self.config)?;
        let pipeline = cfg.pipeline(self.pipeline);
        let (input, size) = open_input(&self.input)?;
        Ok(Capture {
            cfg,
            pipeline,
            input,
            size,
            ignore_banner: self.ignore_banner,
        })
    }
}

/// `cpe-estimator offline` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct OfflineArgs {
    /// The config, the capture and the pipeline.
    #[command(flatten)]
    pub capture: CaptureArgs,
    /// Where to write the JSON lines (default: stdout). Its folder must exist; a run that
    /// fails (no sample decodes) leaves no file.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Overwrite an existing --output.
    #[arg(long)]
    pub force: bool,
}

/// What an offline run saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Summary {
    /// Bytes read.
    pub bytes: u64,
    /// Decoder counters (samples, text lines, bad lines).
    pub decode: DecodeStats,
    /// Estimator counters (samples, lost, resets, contacts).
    pub estimator: Stats,
}

impl Summary {
    /// One line for people: what was read and what came of it.
    pub fn describe(&self, pipeline: PipelineKind) -> String {
        let kinds = self.decode.bad_by_kind.describe();
        format!(
            "offline ({pipeline}): {} samples, {} lost, {} bad lines{}, {} text lines, {} blank \
             lines, {} contacts, {} resets ({} bytes)",
            self.estimator.samples,
            self.estimator.lost,
            self.decode.bad_lines,
            if kinds.is_empty() {
                String::new()
            } else {
                format!(" [{kinds}]")
            },
            self.decode.text_lines,
            self.decode.blank_lines,
            self.estimator.contacts,
            self.estimator.resets,
            self.bytes,
        )
    }
}

/// What [`estimate`] hands its caller, in input order.
#[derive(Debug, Clone, Copy)]
pub enum Step<'a> {
    /// The estimator's output for one decoded sample.
    Output(&'a Output),
    /// A firmware text line (boot and debug prints), without its line ending.
    Text(&'a str),
}

/// What [`read_samples`] read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReadSummary {
    /// Bytes read.
    pub bytes: u64,
    /// Decoder counters (samples, text lines, bad lines).
    pub decode: DecodeStats,
}

/// A decoded item that [`read_frames`] hands on: a sample, or a firmware text line.
enum Item<'a> {
    Sample(&'a Sample),
    Text(&'a str),
}

/// The one capture reader: read `input` (the raw MBED stream, as `cpe-bridge serial --record`
/// writes it) in chunks and hand every sample and firmware text line to `on_item`, in order.
/// Blank and bad lines are counted and skipped. `on_progress` gets the bytes read so far after
/// each chunk.
fn read_frames(
    input: &mut dyn Read,
    mut on_progress: impl FnMut(u64),
    mut on_item: impl FnMut(Item<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<ReadSummary> {
    let mut dec = LineDecoder::new();
    let mut buf = vec![0u8; CHUNK_BYTES];
    let mut frames = Vec::with_capacity(FRAME_BATCH);
    let mut bytes = 0u64;
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e).context("reading the input"),
        };
        bytes += n as u64;
        // Decoded in batches straight from the read (`LineDecoder::next_frames_from`: no copy
        // into the decoder), then handed on: faster than frame by frame (see
        // `LineDecoder::next_frames`), and the same frames in the same order.
        let mut input = &buf[..n];
        loop {
            let got = dec.next_frames_from(&mut input, &mut frames, FRAME_BATCH);
            for frame in frames.drain(..) {
                match frame {
                    Frame::Sample(s) => on_item(Item::Sample(&s))?,
                    Frame::Text(t) => {
                        tracing::trace!(text = %t, "firmware text line");
                        on_item(Item::Text(&t))?;
                    }
                    Frame::Blank => {}
                    Frame::Bad(e) => tracing::debug!(cause = %e, "bad line dropped"),
                }
            }
            if got < FRAME_BATCH {
                break;
            }
        }
        on_progress(bytes);
    }
    if !dec.pending().is_empty() {
        tracing::warn!(
            bytes = dec.pending().len(),
            "input ends inside a line; partial line ignored"
        );
    }
    Ok(ReadSummary {
        bytes,
        decode: dec.stats,
    })
}

/// Read a capture and hand every decoded sample to `on_sample`, in order; firmware text is
/// skipped. The capture reader of `calibrate`.
pub fn read_samples(
    input: &mut dyn Read,
    on_progress: impl FnMut(u64),
    mut on_sample: impl FnMut(&Sample) -> anyhow::Result<()>,
) -> anyhow::Result<ReadSummary> {
    read_frames(input, on_progress, |item| match item {
        Item::Sample(s) => on_sample(s),
        Item::Text(_) => Ok(()),
    })
}

/// Check a firmware text line against `cfg` when it is the boot banner
/// ([`cpe_protocol::banner::Banner`]): a contradiction is an error, or with `ignore` (the
/// `--ignore-banner` flag) a WARN.
pub fn check_banner(cfg: &RobotConfig, line: &str, ignore: bool) -> anyhow::Result<()> {
    let Some(banner) = cpe_protocol::banner::Banner::parse(line) else {
        return Ok(());
    };
    match banner.check(cfg) {
        Ok(()) => Ok(()),
        Err(why) if ignore => {
            tracing::warn!(banner = line, "{why}; going on (--ignore-banner)");
            Ok(())
        }
        Err(why) => {
            bail!("{why}; give the robot's config, or --ignore-banner to go on with a warning")
        }
    }
}

/// The one offline loop: decode `input` in chunks, step the estimator on every sample and hand
/// each output (and each firmware text line) to `on_step`. `on_progress` gets the bytes read so
/// far after each chunk. `cpe-estimator offline` writes JSON lines from it ([`process`]);
/// `cpe-viewer offline` writes a Rerun recording. A boot banner that contradicts `cfg` is an
/// error ([`check_banner`]; [`estimate_with`] can make it a warning).
pub fn estimate(
    cfg: &RobotConfig,
    pipeline: PipelineKind,
    input: &mut dyn Read,
    on_step: impl FnMut(Step<'_>) -> anyhow::Result<()>,
    on_progress: impl FnMut(u64),
) -> anyhow::Result<Summary> {
    estimate_with(cfg, pipeline, false, input, on_step, on_progress)
}

/// [`estimate`], a contradicting boot banner only a WARN if `ignore_banner`.
pub fn estimate_with(
    cfg: &RobotConfig,
    pipeline: PipelineKind,
    ignore_banner: bool,
    input: &mut dyn Read,
    mut on_step: impl FnMut(Step<'_>) -> anyhow::Result<()>,
    on_progress: impl FnMut(u64),
) -> anyhow::Result<Summary> {
    let mut est = Estimator::new(cfg, pipeline);
    let mut contacts = ContactLog::new(cfg.robot.id.clone());
    let read = read_frames(input, on_progress, |item| match item {
        Item::Sample(s) => {
            let o = est.step(s);
            contacts.observe(&o.contact);
            on_step(Step::Output(&o))
        }
        Item::Text(t) => {
            check_banner(cfg, t, ignore_banner)?;
            on_step(Step::Text(t))
        }
    })?;
    Ok(Summary {
        bytes: read.bytes,
        decode: read.decode,
        estimator: est.stats(),
    })
}

/// Estimate over `input`, writing one JSON line per sample to `output` (in batches of about
/// 1 MiB: `output` needs no buffering of its own). `on_progress` gets the bytes read so far
/// after each chunk. When the estimation fails (a read error, a contradicting boot banner), the
/// lines before the fault are still written, then its error is returned.
pub fn process(
    cfg: &RobotConfig,
    pipeline: PipelineKind,
    input: &mut dyn Read,
    output: &mut dyn Write,
    on_progress: impl FnMut(u64),
) -> anyhow::Result<Summary> {
    process_with(cfg, pipeline, false, input, output, on_progress)
}

/// [`process`], a contradicting boot banner only a WARN if `ignore_banner`.
pub fn process_with(
    cfg: &RobotConfig,
    pipeline: PipelineKind,
    ignore_banner: bool,
    input: &mut dyn Read,
    output: &mut dyn Write,
    on_progress: impl FnMut(u64),
) -> anyhow::Result<Summary> {
    // The lines are encoded into one reused buffer (the bytes serde_json writes for a
    // `LatestMsg` without `robot`, by `LineEncoder`) and handed to `output` a mebibyte at a
    // time.
    let mut enc = LineEncoder::new();
    let mut buf: Vec<u8> = Vec::with_capacity(OUT_BATCH_BYTES + (4 << 10));
    let estimated = estimate_with(
        cfg,
        pipeline,
        ignore_banner,
        input,
        |step| {
            if let Step::Output(o) = step {
                enc.push_line(&mut buf, &o.torque, &o.pose, &o.contact);
                if buf.len() >= OUT_BATCH_BYTES {
                    output.write_all(&buf).context("writing the output")?;
                    buf.clear();
                }
            }
            Ok(())
        },
        on_progress,
    );
    // The lines encoded before the end are written, and so are those before a fault (a read
    // error, a contradicting boot banner): on stdout the reader gets every line up to it.
    let written = output.write_all(&buf).and_then(|()| output.flush());
    let summary = estimated?;
    written.context("writing the output")?;
    Ok(summary)
}

/// Open a capture file (`-`: stdin). Returns the reader and the file's size (`None` for stdin).
/// A missing file or a directory is an error that names the path.
pub fn open_input(path: &Path) -> anyhow::Result<(Box<dyn Read>, Option<u64>)> {
    if path.as_os_str() == "-" {
        return Ok((Box::new(io::stdin().lock()), None));
    }
    let f = File::open(path).with_context(|| format!("cannot open input {}", path.display()))?;
    let meta = f
        .metadata()
        .with_context(|| format!("cannot read input {}", path.display()))?;
    if meta.is_dir() {
        bail!(
            "input {} is a directory, not a capture file",
            path.display()
        );
    }
    Ok((Box::new(f), Some(meta.len())))
}

/// Run `work` with a progress bar by bytes read on stderr, when the input has a known size of at
/// least `min_bytes` and stderr is a terminal (never in pipes, logs or tests). `work` gets the
/// callback that reports the bytes read so far.
pub fn with_progress<T>(
    size: Option<u64>,
    min_bytes: u64,
    work: impl FnOnce(&mut dyn FnMut(u64)) -> T,
) -> T {
    let bar = size
        .filter(|&n| n >= min_bytes && io::stderr().is_terminal())
        .map(|n| {
            let bar = indicatif::ProgressBar::new(n);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{bar:40} {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
            ) {
                bar.set_style(style);
            }
            bar
        });
    let out = work(&mut |b| {
        if let Some(bar) = &bar {
            bar.set_position(b);
        }
    });
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    out
}

/// The error for a capture in which no sample decoded (an empty file, random bytes, a truth
/// file given as the capture), so that scripts can tell.
pub fn ensure_samples(summary: &Summary, input: &Path) -> anyhow::Result<()> {
    if summary.estimator.samples == 0 {
        bail!(
            "no sample decoded from {}: it is not a capture of the MBED stream \
             (`$CPE1,…*CS` lines, as `cpe-bridge serial --record` writes them)",
            input.display()
        );
    }
    Ok(())
}

/// Run offline estimation (the `offline` subcommand).
pub fn run(args: OfflineArgs) -> anyhow::Result<()> {
    if let Some(p) = &args.output {
        crate::output::check_output(p, "--output", args.force)?;
    }
    let Capture {
        cfg,
        pipeline,
        mut input,
        size,
        ignore_banner,
    } = args.capture.open()?;
    // Written beside the destination and renamed at the end: a failed run leaves nothing.
    // `process` writes in 1 MiB batches: no buffering on top.
    let (file_out, mut output): (_, Box<dyn Write>) = match &args.output {
        Some(p) => {
            let (out, f) = crate::output::AtomicOutput::create(p, "--output", args.force)?;
            (Some(out), Box::new(f))
        }
        None => (None, Box::new(io::stdout().lock())),
    };
    let summary = with_progress(size, PROGRESS_MIN_BYTES, |progress| {
        process_with(
            &cfg,
            pipeline,
            ignore_banner,
            &mut input,
            &mut output,
            progress,
        )
    })
    .with_context(|| format!("offline estimation of {}", args.capture.input.display()))?;
    drop(output);
    eprintln!("{}", summary.describe(pipeline));
    ensure_samples(&summary, &args.capture.input)?;
    match file_out {
        Some(out) => out.commit(),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::wire::{encode, Sample};

    #[test]
    fn output_is_one_json_line_per_sample_with_interface_fields() {
        let mut input = Vec::new();
        input.extend_from_slice(b"boot v1.2\r\n");
        for k in 0..50u32 {
            input.extend_from_slice(
                encode(&Sample {
                    seq: k,
                    t_us: k * 1000,
                    ..Sample::default()
                })
                .as_bytes(),
            );
        }
        input.extend_from_slice(b"$CPE1,garbage*00\r\n");
        let mut out = Vec::new();
        let s = process(
            &RobotConfig::reference(),
            PipelineKind::DEFAULT,
            &mut input.as_slice(),
            &mut out,
            |_| {},
        )
        .expect("process");
        assert_eq!(s.estimator.samples, 50);
        assert_eq!(s.decode.text_lines, 1);
        assert_eq!(s.decode.bad_lines, 1);
        let text = String::from_utf8(out).expect("utf8");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 50);
        let v: serde_json::Value = serde_json::from_str(lines[49]).expect("json");
        for key in ["t_s", "seq", "left", "right"] {
            assert!(v["torque"].get(key).is_some(), "torque.{key}");
        }
        for key in ["command_nm", "disturbance_nm", "reaction_nm"] {
            assert!(v["torque"]["left"].get(key).is_some(), "torque.left.{key}");
        }
        for key in ["x_m", "y_m", "heading_rad", "v_m_s", "omega_rad_s"] {
            assert!(v["pose"].get(key).is_some(), "pose.{key}");
        }
        assert_eq!(v["contact"]["in_contact"], false);
        assert!(v["contact"]["from_left_m"].is_null() && v["contact"]["from_right_m"].is_null());
        assert!((v["pose"]["t_s"].as_f64().expect("t_s") - 0.049).abs() < 1e-9);
    }

    #[test]
    fn the_lines_before_a_fault_are_written_then_the_error_returned() {
        // 3 000 samples (about 2 MiB of output: one full batch and a partial one), then a boot
        // banner no config has, then samples that must not be estimated.
        let mut input = Vec::new();
        for k in 0..3_000u32 {
            input.extend_from_slice(
                encode(&Sample {
                    seq: k,
                    t_us: k * 1000,
                    ..Sample::default()
                })
                .as_bytes(),
            );
        }
        input.extend_from_slice(b"boot: wire v1, 1000 Hz, cpr 3/3\r\n");
        input.extend_from_slice(encode(&Sample::default()).as_bytes());
        let mut out = Vec::new();
        let err = process(
            &RobotConfig::reference(),
            PipelineKind::DEFAULT,
            &mut input.as_slice(),
            &mut out,
            |_| {},
        )
        .expect_err("a contradicting banner");
        assert!(format!("{err:#}").contains("cpr 3/3"), "{err:#}");
        assert!(out.len() > OUT_BATCH_BYTES, "{} bytes", out.len());
        let text = String::from_utf8(out).expect("utf8");
        assert!(text.ends_with('\n'));
        assert_eq!(text.lines().count(), 3_000);
    }
}
