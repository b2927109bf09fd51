//! Offline scenario running and scoring, shared by `tests/tests/physics.rs` and the `accuracy`
//! and `throughput` benches.
//!
//! [`run_scenario`] drives a simulated robot ([`cpe_sim::Simulator`]) through the whole receive
//! path — its wire bytes into a [`LineDecoder`], each decoded sample into the estimation core
//! ([`Estimator::step`]) configured with the scenario's *nominal* config — and keeps, per sample
//! period, the truth beside the newest estimate. [`score`] turns a [`Run`] into the benchmark
//! figures with [`cpe_sim::score`]; the definitions are on [`Score`].

use cpe_estimator::calibrate::{calibrate_reader, Calibration};
use cpe_estimator::core::{Estimator, Output, PipelineKind, Stats};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::wire::{DecodeStats, Frame, LineDecoder, Sample};
use cpe_protocol::RobotId;
use cpe_sim::scenario::Scenario;
use cpe_sim::score::{self, Row, Score};
use cpe_sim::{SimError, Simulator};

/// A finished scenario run.
#[derive(Debug, Clone)]
pub struct Run {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Pipeline.
    pub pipeline: PipelineKind,
    /// Track width of the nominal config, m.
    pub track_width_m: f64,
    /// One row per sample period.
    pub rows: Vec<Row>,
    /// Estimator counters.
    pub stats: Stats,
    /// Decoder counters.
    pub decode: DecodeStats,
}

/// The nominal config of a scenario, for robot `r1`.
pub fn nominal_config(sim: &Simulator) -> RobotConfig {
    sim.nominal_config(RobotId::new("r1").unwrap_or_else(|_| unreachable!("a valid id")))
}

/// Run scenario `name` with `seed` through `pipeline`.
pub fn run_scenario(name: &str, seed: u64, pipeline: PipelineKind) -> Result<Run, SimError> {
    let mut runs = run_pipelines(name, seed, &[pipeline], |_| {})?;
    Ok(runs.remove(0))
}

/// Run one simulation of scenario `name` through several pipelines side by side (each its own
/// estimator on the same bytes). `tweak` may change the nominal config (tuning experiments).
pub fn run_pipelines(
    name: &str,
    seed: u64,
    pipelines: &[PipelineKind],
    tweak: impl Fn(&mut RobotConfig),
) -> Result<Vec<Run>, SimError> {
    Ok(run_simulator(
        Simulator::new(name, seed)?,
        seed,
        pipelines,
        tweak,
    ))
}

/// [`run_pipelines`] on a scenario built or changed by the caller (a registered one with
/// another profile, say), on `seed`.
pub fn run_scenario_value(
    scenario: Scenario,
    seed: u64,
    pipelines: &[PipelineKind],
    tweak: impl Fn(&mut RobotConfig),
) -> Vec<Run> {
    run_simulator(
        Simulator::from_scenario(scenario, seed),
        seed,
        pipelines,
        tweak,
    )
}

fn run_simulator(
    mut sim: Simulator,
    seed: u64,
    pipelines: &[PipelineKind],
    tweak: impl Fn(&mut RobotConfig),
) -> Vec<Run> {
    let name = sim.scenario().name;
    let mut cfg = nominal_config(&sim);
    tweak(&mut cfg);
    let mut ests: Vec<Estimator> = pipelines.iter().map(|&p| Estimator::new(&cfg, p)).collect();
    let mut rows: Vec<Vec<Row>> = vec![Vec::new(); pipelines.len()];
    let mut last = vec![Output::default(); pipelines.len()];
    let mut dec = LineDecoder::new();
    while let Some(out) = sim.next_sample() {
        dec.extend(&out.wire);
        while let Some(frame) = dec.next_frame() {
            if let Frame::Sample(s) = frame {
                for (e, l) in ests.iter_mut().zip(last.iter_mut()) {
                    *l = e.step(&s);
                }
            }
        }
        for (r, l) in rows.iter_mut().zip(&last) {
            r.push(Row::new(&out.truth, Some(&l.contact)));
        }
    }
    pipelines
        .iter()
        .zip(ests)
        .zip(rows)
        .map(|((&pipeline, e), rows)| Run {
            scenario: name.to_owned(),
            seed,
            pipeline,
            track_width_m: cfg.robot.track_width_m,
            rows,
            stats: e.stats(),
            decode: dec.stats,
        })
        .collect()
}

/// Every sample of a scenario as delivered intact (for the throughput bench and fixtures).
pub fn scenario_samples(name: &str, seed: u64) -> Result<(RobotConfig, Vec<Sample>), SimError> {
    let mut sim = Simulator::new(name, seed)?;
    let cfg = nominal_config(&sim);
    let mut v = Vec::new();
    while let Some(out) = sim.next_sample() {
        v.extend(out.sample);
    }
    Ok((cfg, v))
}

/// The wire bytes of scenario `name` with `seed`, as `cpe-bridge sim --output` writes them, and
/// its nominal config.
pub fn capture(name: &str, seed: u64) -> Result<(RobotConfig, Vec<u8>), SimError> {
    let cfg = nominal_config(&Simulator::new(name, seed)?);
    let mut wire = Vec::new();
    cpe_sim::write_capture(name, seed, &mut wire, &mut std::io::sink())?;
    Ok((cfg, wire))
}

/// `cpe-estimator calibrate` (the library call) on the capture of calibration run `name` with
/// `seed`, starting from its nominal config, with that robot's centred push
/// (`Scenario::centred_push_of`, same seed) as `--centred-push` where it has one.
pub fn calibrate(name: &str, seed: u64) -> anyhow::Result<Calibration> {
    let (cfg, wire) = capture(name, seed)?;
    let push = match cpe_sim::scenario::Scenario::centred_push_of(name) {
        Some(e) => Some(capture(e.name, seed)?.1),
        None => None,
    };
    let mut push = push.as_deref();
    calibrate_reader(
        &cfg,
        &mut wire.as_slice(),
        push.as_mut().map(|p| p as &mut dyn std::io::Read),
        |_| {},
    )
}

/// [`calibrate`] on the free-motion run alone (no centred push).
pub fn calibrate_free_motion_only(name: &str, seed: u64) -> anyhow::Result<Calibration> {
    let (cfg, wire) = capture(name, seed)?;
    calibrate_reader(&cfg, &mut wire.as_slice(), None, |_| {})
}

/// The calibrated config for scenario `name`: its robot's calibration run (the registry's
/// `calibration`) through `calibrate`, with `seed`; `None` if the scenario has no calibration run.
pub fn calibrated_config(name: &str, seed: u64) -> anyhow::Result<Option<RobotConfig>> {
    let Some(cal) = cpe_sim::scenario::Scenario::entry(name).and_then(|e| e.calibration) else {
        return Ok(None);
    };
    Ok(Some(calibrate(cal, seed)?.config))
}

/// A benchmark table's cell: `v` × `scale` with `prec` decimals, or `none` where there is no
/// figure.
pub fn fmt_opt(v: Option<f64>, scale: f64, prec: usize, none: &str) -> String {
    v.map_or_else(|| none.to_owned(), |x| format!("{:.*}", prec, x * scale))
}

/// Score a run with the one scorer the demo and the tests share ([`cpe_sim::score`]).
pub fn score(run: &Run) -> Score {
    score::score(&run.rows)
}

/// The files of a simulated capture, as `cpe-bridge sim --output --truth --config-out` writes
/// them.
#[derive(Debug, Clone)]
pub struct CaptureFiles {
    /// The wire bytes (`$CPE1` lines and firmware text), as off the serial port.
    pub wire: std::path::PathBuf,
    /// One truth JSON object per delivered sample.
    pub truth: std::path::PathBuf,
    /// The scenario's nominal config for robot `r1`, TOML.
    pub config: std::path::PathBuf,
    /// Samples written.
    pub samples: u64,
}

/// Write scenario `name`'s capture, truth and nominal config into `dir`.
pub fn write_capture_files(
    dir: &std::path::Path,
    name: &str,
    seed: u64,
) -> anyhow::Result<CaptureFiles> {
    use anyhow::Context;
    let files = CaptureFiles {
        wire: dir.join(format!("{name}.raw")),
        truth: dir.join(format!("{name}.truth.jsonl")),
        config: dir.join(format!("{name}.toml")),
        samples: 0,
    };
    let create = |p: &std::path::Path| {
        std::fs::File::create(p)
            .map(std::io::BufWriter::new)
            .with_context(|| format!("cannot create {}", p.display()))
    };
    let (mut wire, mut truth) = (create(&files.wire)?, create(&files.truth)?);
    let summary = cpe_sim::write_capture(name, seed, &mut wire, &mut truth)?;
    let cfg = nominal_config(&Simulator::new(name, seed)?);
    std::fs::write(&files.config, cfg.to_toml_string()?)
        .with_context(|| format!("cannot write {}", files.config.display()))?;
    Ok(CaptureFiles {
        samples: summary.samples,
        ..files
    })
}
