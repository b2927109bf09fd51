//! # cpe-tests: end-to-end tests and benchmarks against the simulated robot.
//!
//! Helpers shared by the tests in `tests/` and the benches in `benches/`:
//! * [`offline`]: run a scenario through the core and score it against truth (re-exported
//!   from `cpe-tools`, which the tuning programs share).
//! * [`pushing`]: the pushing benchmark's harness: grids of trials, the pusher closing the loop
//!   on the simulated robot, scores (re-exported from `cpe-tools`, which `push_trial` shares).
//! * [`latency`]: percentiles and the bare Zenoh hop the latency benches compare against.
//! * [`env`]: which tools the machine has, and when a test may skip without them.
//! * [`net`]: loopback Zenoh sessions on ports the OS picks (and reported back), ports held for a
//!   test ([`net::ReservedPort`]), polling helpers.
//! * [`netns`]: two hosts in network namespaces joined by a veth pair, to congest or cut.
//! * [`process`]: the workspace's binaries as child processes (killed when dropped).
//! * [`service`]: the estimator service in-process, fed by the simulator and observed.
//! * [`pty`]: feeding a bridge through a pseudo-terminal.
//! * [`viewer`]: helpers for the Rerun logger tests.
//! * [`secure`]: the TLS + ACL deployment of `deploy/`: test certificates, the shipped configs.

pub mod env;
pub mod latency;
pub mod net;
pub mod netns;
pub use cpe_tools::offline;
pub use cpe_tools::pushing;
pub mod process;
pub mod pty;
pub mod secure;
pub mod service;
pub mod viewer;
