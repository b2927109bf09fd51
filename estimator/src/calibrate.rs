//! `cpe-estimator calibrate`: identify a robot's drive parameters from a free-motion capture.
//!
//! A thin adapter around the pure identification in [`crate::core::identify`] (where the fit
//! and its refusals are described): the capture is read by the same reader as `offline`
//! ([`crate::offline::read_samples`]) into a [`Recorder`], and [`calibrate`] runs on it. The
//! output is the input config with the identified values, written with
//! [`RobotConfig::to_toml_string`] to a temporary file, loaded back and compared, then renamed
//! over the output; the capture and the config themselves are never overwritten.
//!
//! A `--centred-push` that makes the fit refuse while the free run alone calibrates is the
//! cause, and the error says so: where its contact is, estimated with the free run's
//! calibration (e.g. "59 mm right of the bumper's centre"), not a parameter of the free run.

use std::fmt::Write as _;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use cpe_protocol::config::RobotConfig;

use crate::offline::{open_input, read_samples, with_progress};

pub use crate::core::identify::{
    calibrate, CalibrateError, Calibration, Estimate, Missing, Recorder, DIRECTION_SPEED_RAD_S,
    HAC_LAG_ROWS, MAX_RATIO_HALF_STD, MIN_DIRECTION_S, OUTLIER_SIGMAS, SPEED_HALF_SPAN, WINDOW,
};

/// `cpe-estimator calibrate` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// The nominal robot configuration (TOML): its mass and mean torque constant are kept.
    #[arg(long)]
    pub config: PathBuf,
    /// A free-motion capture (the raw MBED stream, `-` for stdin): speeds both ways,
    /// accelerations and hard braking, turns in place both ways, pivots (ESTIMATOR.md).
    #[arg(long)]
    pub input: PathBuf,
    /// A capture of the robot pushing a box placed at the bumper's centre, straight (optional;
    /// `-` is not allowed here). It shows the torque-constant ratio, which free motion barely
    /// sees; without it the ratio stays as configured.
    #[arg(long, value_name = "CAPTURE")]
    pub centred_push: Option<PathBuf>,
    /// Where to write the calibrated config (never the config or the captures themselves).
    #[arg(long)]
    pub output: PathBuf,
    /// Overwrite an existing --output.
    #[arg(long)]
    pub force: bool,
}

/// Read a capture into a [`Recorder`]; `what` names it in errors.
fn record(
    nominal: &RobotConfig,
    input: &mut dyn Read,
    what: &str,
    on_progress: impl FnMut(u64),
) -> anyhow::Result<Recorder> {
    let mut rec = Recorder::new(nominal);
    read_samples(input, on_progress, |s| {
        rec.push(s);
        Ok(())
    })
    .with_context(|| format!("reading the {what}"))?;
    if rec.samples() == 0 {
        bail!(
            "no sample decoded from the {what}: it is not a capture of the MBED stream \
             (`$CPE1,…*CS` lines, as `cpe-bridge serial --record` writes them)"
        );
    }
    Ok(rec)
}

/// Calibrate from a free-motion capture read from `input` and, if given, a centred push read
/// from `push`.
pub fn calibrate_reader(
    nominal: &RobotConfig,
    input: &mut dyn Read,
    push: Option<&mut dyn Read>,
    mut on_progress: impl FnMut(u64),
) -> anyhow::Result<Calibration> {
    let mut first = 0u64;
    let rec = record(nominal, input, "free-motion capture", |b| {
        first = b;
        on_progress(b);
    })?;
    let push = match push {
        Some(p) => {
            let mut samples = Vec::new();
            let mut keep = std::io::Cursor::new(Vec::new());
            std::io::copy(p, &mut keep).context("reading the centred push")?;
            keep.set_position(0);
            let rec = record(nominal, &mut keep, "centred push", |b| {
                on_progress(first + b)
            })?;
            keep.set_position(0);
            read_samples(
                &mut keep,
                |_| {},
                |s| {
                    samples.push(*s);
                    Ok(())
                },
            )?;
            Some((rec, samples))
        }
        None => None,
    };
    let with_push = match calibrate(nominal, &rec, push.as_ref().map(|(r, _)| r)) {
        Ok(cal) => return Ok(cal),
        Err(e) => e,
    };
    // A refusal with a push, where the free run alone calibrates: the push is the cause.
    let (Some((_, samples)), Ok(free)) = (&push, calibrate(nominal, &rec, None)) else {
        return Err(with_push.into());
    };
    Err(blame_the_push(&free.config, samples, &with_push))
}

/// A contact this far from the bumper's centre is not a centred push, m.
pub const CENTRED_PUSH_TOLERANCE_M: f64 = 0.01;

/// The error for a `--centred-push` that breaks a fit the free run passes alone: where its
/// contact is, estimated with the free run's calibration (the median over the samples in
/// contact, as an offset from the bumper's centre).
fn blame_the_push(
    free: &RobotConfig,
    samples: &[cpe_protocol::wire::Sample],
    with_push: &CalibrateError,
) -> anyhow::Error {
    let mut est = crate::core::Estimator::new(free, crate::core::PipelineKind::DEFAULT);
    let mut offsets: Vec<f64> = samples
        .iter()
        .filter_map(|s| {
            let c = est.step(s).contact;
            match (c.in_contact, c.from_left_m, c.from_right_m) {
                (true, Some(l), Some(r)) => Some((l - r) / 2.0),
                _ => None,
            }
        })
        .collect();
    let tail = format!(
        "the free-motion capture calibrates on its own, and with this push the fit is refused \
         ({with_push}). Record a straight push of a box placed at the bumper's centre, or leave \
         --centred-push out"
    );
    if offsets.is_empty() {
        return anyhow::anyhow!(
            "the --centred-push capture is not a centred push: no contact is seen in it; {tail}"
        );
    }
    offsets.sort_by(f64::total_cmp);
    let off = offsets[offsets.len() / 2];
    if off.abs() > CENTRED_PUSH_TOLERANCE_M {
        anyhow::anyhow!(
            "the --centred-push capture is not a centred push: its contact is {:.0} mm {} of the \
             bumper's centre (estimated with the free run's calibration); {tail}",
            off.abs() * 1e3,
            if off > 0.0 { "right" } else { "left" }
        )
    } else {
        anyhow::anyhow!(
            "the --centred-push capture breaks the fit: its contact is {:.0} mm from the bumper's \
             centre, but the push is not straight and steady enough; {tail}",
            off.abs() * 1e3
        )
    }
}

/// The same file, for an output that may not exist yet.
fn same_file(a: &Path, b: &Path) -> bool {
    let canon = |p: &Path| {
        p.canonicalize().ok().or_else(|| {
            let parent = p.parent().filter(|d| !d.as_os_str().is_empty());
            let dir = parent.map_or_else(|| Path::new(".").canonicalize(), Path::canonicalize);
            dir.ok().zip(p.file_name()).map(|(d, n)| d.join(n))
        })
    };
    match (canon(a), canon(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// Write `cfg` to `path` atomically: a temporary file beside it, loaded back and compared, then
/// renamed. `header` goes first, as TOML comments.
pub fn write_config(cfg: &RobotConfig, header: &str, path: &Path) -> anyhow::Result<()> {
    let body = cfg
        .to_toml_string()
        .context("serializing the calibrated config")?;
    let mut text = String::new();
    for line in header.lines() {
        let _ = writeln!(text, "# {line}");
    }
    text.push('\n');
    text.push_str(&body);
    let name = path
        .file_name()
        .with_context(|| format!("output {} is not a file name", path.display()))?;
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        f.write_all(text.as_bytes())
            .and_then(|()| f.sync_all())
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        let back = RobotConfig::load(&tmp).context("the written config does not load back")?;
        if back != *cfg {
            bail!("the written config reads back different values (serializer round trip)");
        }
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Run a calibration (the `calibrate` subcommand).
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("capture", &args.input), ("config", &args.config)];
    if let Some(p) = &args.centred_push {
        inputs.push(("centred push", p));
    }
    for (what, p) in inputs {
        if same_file(p, &args.output) {
            bail!(
                "refusing to overwrite the {what} {} with the calibrated config: give another \
                 --output",
                p.display()
            );
        }
    }
    crate::output::check_output(&args.output, "--output", args.force)?;
    let nominal = RobotConfig::load(&args.config)?;
    let (mut input, size) = open_input(&args.input)?;
    let mut push = match &args.centred_push {
        Some(p) if p.as_os_str() == "-" => bail!("--centred-push must be a file, not stdin"),
        Some(p) => Some(open_input(p)?),
        None => None,
    };
    let total = size
        .zip(push.as_ref().map_or(Some(0), |p| p.1))
        .map(|(a, b)| a + b);
    let cal = with_progress(total, crate::offline::PROGRESS_MIN_BYTES, |progress| {
        calibrate_reader(
            &nominal,
            &mut input,
            push.as_mut().map(|p| &mut *p.0 as &mut dyn Read),
            progress,
        )
    })
    .with_context(|| format!("calibrating from {}", args.input.display()))?;
    let table = cal.describe();
    print!("{table}");
    let header = format!(
        "Calibrated by cpe-estimator calibrate from {} on {} (mass and mean torque constant as \
         configured).\n{table}",
        args.input.display(),
        args.config.display()
    );
    write_config(&cal.config, &header, &args.output)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!("calibrated config written to {}", args.output.display());
    Ok(())
}
