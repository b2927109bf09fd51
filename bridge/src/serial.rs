//! `cpe-bridge serial`. STUB: the bridge-services helper replaces this file; the API is the contract.

use std::path::PathBuf;

use tokio_util::sync::CancellationToken;

/// Options of the serial bridge.
#[derive(Debug, Clone)]
pub struct SerialOptions {
    /// Port path, e.g. `/dev/serial/by-id/usb-mbed_…` or a pty.
    pub port: PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Robot id for `cpe/<robot>/…`.
    pub robot: String,
    /// Append exact raw lines here.
    pub record: Option<PathBuf>,
}

/// Counters of a finished (or running) bridge.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SerialStats {
    /// Samples published.
    pub samples: u64,
}

/// Run the serial bridge until `cancel` fires. Survives the port disappearing.
pub async fn run(
    _session: zenoh::Session,
    _opts: SerialOptions,
    _cancel: CancellationToken,
) -> anyhow::Result<SerialStats> {
    anyhow::bail!("not implemented yet")
}
