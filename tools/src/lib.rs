//! # cpe-tools: scenarios through the estimation core, scored against truth
//!
//! * [`accuracy`]: the accuracy bench's results file (`docs/accuracy/results.json`) and the
//!   tables `README.md` and `docs/accuracy.md` show from it.
//! * [`cases`]: the scored cases of each set (tuning, validation, the generated held-out set) in
//!   one shape, with their seeds and calibration runs.
//! * [`offline`]: run a simulated scenario through the receive path (wire bytes → decoder →
//!   [`cpe_estimator::core::Estimator`]) and score it with [`cpe_sim::score`]; calibrate a
//!   simulated robot. The accuracy and ensemble benches, the physics tests and the tuning
//!   programs share it.
//! * `src/bin/`: the tuning programs (`cargo run --release -p cpe-tools --bin NAME`):
//!   `tune_contact` (the tracker's `[estimator]` keys over the tuning set), `tuning_scan`,
//!   `ablation` and `diag`.
//!
//! Nothing here opens a network or reads a clock: the same seed gives the same figures.

pub mod accuracy;
pub mod cases;
pub mod offline;
pub mod pushing;
