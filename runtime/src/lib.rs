//! # cpe-runtime: what every cpe service does the same way
//!
//! The plumbing shared by `cpe-bridge`, `cpe-estimator`, `cpe-viewer` and the demo, so that each service
//! is only its own data flow:
//!
//! * [`zenoh_args`]: the Zenoh flags of every networked command ([`ZenohArgs`]): multicast
//!   scouting off unless `--scout`, loopback listeners unless `--listen`, endpoints retried
//!   forever, and a session open that a shutdown signal can interrupt.
//! * [`publish`]: JSON publishers and liveliness tokens, declared with one clear error.
//! * [`error`]: zenoh errors as `anyhow` causes that keep their chain ([`ZenohContext`]).
//! * [`flags`]: the other shared flags (`--status-interval-s`) and value parsers.
//! * [`app`]: logging set-up, Ctrl-C/SIGTERM, and the process exit status.
//! * [`io`]: the transient-I/O check, the host clock, cancellable sleeps.
//! * [`presence`]: the endpoints a session really listens on, and waiting for services'
//!   liveliness tokens.
//! * [`testing`]: for the services' tests: ports held so that no other test takes them, and
//!   the endpoints a child process reports in its log.

pub mod app;
pub mod error;
pub mod flags;
pub mod io;
pub mod presence;
pub mod publish;
pub mod testing;
pub mod zenoh_args;

pub use error::ZenohContext;
pub use flags::StatusArgs;
pub use zenoh_args::{Mode, ZenohArgs};
