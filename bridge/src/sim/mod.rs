//! The simulated robot. STUB: the simulator helper replaces this module; the API is the contract.

use std::io::Write;

use crate::msg::TruthMsg;
use crate::wire::Sample;

/// One emitted sample period.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutput {
    /// Exact bytes to put on the serial line for this period: the sample's wire line (unless it
    /// was dropped), possibly with firmware text or corrupted lines around it.
    pub wire: Vec<u8>,
    /// The sample as sent, `None` if this period's sample was dropped.
    pub sample: Option<Sample>,
    /// Ground truth at this sample time.
    pub truth: TruthMsg,
}

/// Summary of a finished simulation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimSummary {
    /// Samples emitted.
    pub samples: u64,
}

/// A seeded, deterministic simulated robot running one scenario.
#[derive(Debug)]
pub struct Simulator {}

impl Simulator {
    /// Every scenario name.
    pub fn scenario_names() -> &'static [&'static str] {
        &[]
    }
    /// Start scenario `name` with `seed`.
    pub fn new(name: &str, _seed: u64) -> anyhow::Result<Self> {
        anyhow::bail!("unknown scenario {name:?}")
    }
    /// The scenario's nominal robot configuration, as the estimator should be given it (TOML).
    pub fn nominal_config_toml(&self, _robot_id: &str) -> String {
        String::new()
    }
    /// Sample period, s (nominal).
    pub fn sample_period_s(&self) -> f64 {
        0.001
    }
    /// Advance one sample period. `None` when the scenario is over.
    pub fn next_sample(&mut self) -> Option<SimOutput> {
        None
    }
}

/// Run a scenario to the end, writing the wire bytes to `wire` and truth as JSON lines.
pub fn write_capture(
    name: &str,
    seed: u64,
    wire: &mut dyn Write,
    truth: &mut dyn Write,
) -> anyhow::Result<SimSummary> {
    let _ = (wire, truth);
    Simulator::new(name, seed)?;
    Ok(SimSummary::default())
}
