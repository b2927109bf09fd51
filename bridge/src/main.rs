//! `cpe-bridge`: serial port, replay or simulated robot → Zenoh.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "cpe-bridge", version, about = "MBED serial stream → Zenoh raw samples")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The simulated robot. With --output it writes a capture file (and --truth) and exits.
    Sim(SimArgs),
}

#[derive(Debug, clap::Args)]
struct SimArgs {
    /// Scenario name (see --list).
    #[arg(long, default_value = "straight_center")]
    scenario: String,
    /// Random seed; the same seed gives the same bytes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the wire lines here, exactly as the serial port would deliver them.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Write ground truth here, one JSON object per sample.
    #[arg(long, requires = "output")]
    truth: Option<PathBuf>,
    /// Write the scenario's nominal robot config (TOML) here.
    #[arg(long)]
    config_out: Option<PathBuf>,
    /// Robot id used in the written config.
    #[arg(long, default_value = "r1")]
    robot: String,
    /// List the scenarios and exit.
    #[arg(long)]
    list: bool,
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Sim(args) => sim(args),
    }
}

fn sim(args: SimArgs) -> anyhow::Result<()> {
    use cpe_bridge::sim::{write_capture, Simulator};
    if args.list {
        for name in Simulator::scenario_names() {
            println!("{name}");
        }
        return Ok(());
    }
    if let Some(path) = &args.config_out {
        let sim = Simulator::new(&args.scenario, args.seed)?;
        std::fs::write(path, sim.nominal_config_toml(&args.robot))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let Some(output) = &args.output else {
        anyhow::bail!("live mode is not built yet: pass --output FILE");
    };
    let create = |p: &PathBuf| {
        File::create(p)
            .map(BufWriter::new)
            .with_context(|| format!("cannot create {}", p.display()))
    };
    let mut wire = create(output)?;
    let mut truth: Box<dyn std::io::Write> = match &args.truth {
        Some(p) => Box::new(create(p)?),
        None => Box::new(std::io::sink()),
    };
    let summary = write_capture(&args.scenario, args.seed, &mut wire, &mut truth)?;
    eprintln!("wrote {} samples to {}", summary.samples, output.display());
    Ok(())
}
