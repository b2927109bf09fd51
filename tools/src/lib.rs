//! # cpe-tools: scenarios through the estimation core, scored against truth
//!
//! * [`offline`]: run a simulated scenario through the receive path (wire bytes → decoder →
//!   [`cpe_estimator::core::Estimator`]) and score it with [`cpe_sim::score`]; calibrate a
//!   simulated robot. The accuracy and ensemble benches, the physics tests and the tuning
//!   programs share it.
//! * `src/bin/`: the tuning programs (`cargo run --release -p cpe-tools --bin NAME`):
//!   `tune_contact` (the tracker's `[estimator]` keys over the tuning set), `tuning_scan`,
//!   `ablation` and `diag`.
//!
//! Nothing here opens a network or reads a clock: the same seed gives the same figures.

pub mod offline;
pub mod pushing;
