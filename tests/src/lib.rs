//! # cpe-tests: end-to-end tests and benchmarks against the simulated robot.
//!
//! `util` holds the helpers shared by the tests in `tests/` and the benches in `benches/`.
