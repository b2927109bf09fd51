//! # cpe-demo: the `cpe-viewer` binary and the whole pipeline in one command
//!
//! The app crate of the lab side. Its binary, `cpe-viewer`, carries the logger's own
//! subcommands ([`cpe_viewer::cli::ViewerCommand`]: `log`, `offline`, `blueprint`) and adds
//! `demo`, which runs every stage on a simulated robot:
//!
//! ```text
//! cpe-sim (cpe_bridge::live) ─▶ pty ─▶ cpe_bridge::serial ─▶ cpe_estimator::service ─▶ cpe_viewer::logger ─▶ .rrd
//! ```
//!
//! * [`demo`]: [`demo::run`], the pipeline, its monitor and the per-contact summary.
//! * [`pty`]: a serial cable of two pseudo-terminals ([`pty::Link`]), both ways.
//! * [`cli`]: the command line ([`cli::Cli`]) and [`cli::run`].
//!
//! Only this crate depends on the simulator, the bridge, the estimator service and the logger
//! at once; each of them stays free of the others.

pub mod cli;
pub mod demo;
pub mod pty;
