//! `cpe-estimator run`. STUB: the estimator-service helper replaces this file; the API is the contract.

use tokio_util::sync::CancellationToken;

use crate::config::RobotConfig;
use crate::core::PipelineKind;

/// Options of the estimator service.
#[derive(Debug, Clone)]
pub struct ServiceOptions {
    /// Observer pipeline.
    pub pipeline: PipelineKind,
}

impl Default for ServiceOptions {
    fn default() -> Self {
        Self { pipeline: PipelineKind::DEFAULT }
    }
}

/// Serve every robot in `robots` until `cancel` fires, then drain and return.
pub async fn run(
    _session: zenoh::Session,
    _robots: Vec<RobotConfig>,
    _opts: ServiceOptions,
    _cancel: CancellationToken,
) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
