//! `cpe-bridge sim` live mode. STUB: the bridge-services helper replaces this file.

use std::path::PathBuf;

use tokio_util::sync::CancellationToken;

/// Options of the live simulated robot.
#[derive(Debug, Clone)]
pub struct LiveSimOptions {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Robot id for `cpe/<robot>/…`.
    pub robot: String,
    /// Write wire lines to this serial device instead of publishing `raw` (truth is still
    /// published on Zenoh).
    pub serial_out: Option<PathBuf>,
    /// Real-time factor (1.0 = real time).
    pub speed: f64,
}

/// Run the simulated robot in real time until the scenario ends or `cancel` fires.
pub async fn run(
    _session: zenoh::Session,
    _opts: LiveSimOptions,
    _cancel: CancellationToken,
) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
