//! # cpe-viewer: the Rerun logger and the viewer layout.
//!
//! Data flow of `cpe-viewer log`:
//!
//! ```text
//! Zenoh cpe/<robot>/** ─▶ [logger] decode (event) ─▶ DropOldestQueue per sink (queue)
//!     ─▶ sink thread (sinks): RerunWriter (writer) ─▶ .rrd file (rotated) | gRPC viewer | gRPC server
//! ```
//!
//! * [`event`]: Zenoh sample → [`event::Event`] (check-first JSON decoding).
//! * [`queue`]: the bounded drop-oldest queue that keeps Zenoh from ever waiting on Rerun.
//! * [`writer`]: [`writer::RerunWriter`], events → entities, batched with `send_columns`.
//! * [`sinks`]: one worker thread per destination, file flushing and rotation.
//! * [`layout`]: entity paths and the blueprint (torque, contact, world, command and pushing,
//!   text log, status).
//! * [`logger`]: `cpe-viewer log`, [`logger::run`].
//! * [`offline`]: `cpe-viewer offline`, [`offline::run`]: a capture → estimator core → `.rrd`.
//! * [`web`]: `--web`, the Rerun web viewer served with a `Content-Security-Policy`.
//! * [`blueprint_file`]: `cpe-viewer blueprint --out FILE.rbl`.
//! * [`cli`]: the logger's subcommands (`log`, `offline`, `blueprint`) and [`cli::run`].
//!
//! The `cpe-viewer` binary is built by the app crate `cpe-demo` (`demo/`), which adds the
//! whole-pipeline `demo` subcommand; this crate depends on no bridge and no simulator.

pub mod cli;
pub mod event;
pub mod layout;
pub mod logger;
pub mod offline;
pub mod queue;
pub mod sinks;
pub mod web;
pub mod writer;

/// The rerun crate this logger is built on (for benches and tests that build streams).
pub use rerun;

/// Writing the layout alone, as a `.rbl` blueprint file.
pub mod blueprint_file {
    use std::path::Path;

    use anyhow::Context;
    use cpe_protocol::RobotId;
    use rerun::blueprint::BlueprintActivation;

    use crate::layout::{self, APPLICATION_ID};

    /// Write the blueprint for `robots` to `path` (only the blueprint store, no recording).
    pub fn write(path: &Path, robots: &[RobotId]) -> anyhow::Result<usize> {
        let robots: Vec<String> = robots.iter().map(RobotId::to_string).collect();
        let (rec, storage) = rerun::RecordingStreamBuilder::new(APPLICATION_ID)
            .send_properties(false)
            .memory()
            .context("cannot create an in-memory stream")?;
        layout::blueprint(&robots)
            .send(
                &rec,
                BlueprintActivation {
                    make_active: true,
                    make_default: true,
                },
            )
            .context("cannot build the blueprint")?;
        rec.flush_blocking().context("cannot flush the blueprint")?;
        let msgs: Vec<_> = storage
            .take()
            .into_iter()
            .filter(|m| m.store_id().kind() == rerun::StoreKind::Blueprint)
            .collect();
        anyhow::ensure!(!msgs.is_empty(), "the blueprint produced no messages");
        let n = msgs.len();
        let sink = rerun::sink::FileSink::new(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        for m in msgs {
            sink.send(m);
        }
        sink.flush_blocking(std::time::Duration::from_secs(10))
            .with_context(|| format!("cannot write {}", path.display()))?;
        drop(sink);
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn blueprint_file_holds_only_the_blueprint_store() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("cpe.rbl");
        let robots = ["r1", "r2"].map(|r| cpe_protocol::RobotId::new(r).expect("id"));
        let n = crate::blueprint_file::write(&path, &robots).expect("write");
        // Two robots × 7 views plus containers, viewport, time panel, store info, activation.
        assert!(n > 14, "only {n} blueprint messages");
        let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "file too small: {len} bytes");
    }
}
