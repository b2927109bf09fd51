//! Offline estimation. STUB: the core helper replaces this file.

/// `cpe-estimator offline` arguments.
#[derive(Debug, clap::Args)]
pub struct OfflineArgs {
    /// Robot configuration (TOML).
    #[arg(long)]
    pub config: std::path::PathBuf,
}

/// Run offline estimation.
pub fn run(_args: OfflineArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
