//! The scenarios: motion profiles, objects, the true robot and the stream's imperfections.
//!
//! A [`Scenario`] is plain data. [`REGISTRY`] lists every scenario once, with its name, what it
//! is for, the [`ScenarioSet`] it belongs to, its kind, its robot, the calibration run of that
//! robot, and its builder; [`Scenario::by_name`] looks one up. Its [`Profile`] is a list of
//! keyframes of the body twist `(v, ω)` joined by smoothstep ramps, so speed and yaw rate are C¹
//! and every move starts from rest. Arcs keep `ω = v/R` at both ends of every ramp, so their
//! radius stays constant while the speed changes. Objects are boxes placed at rest where the
//! bumper point `(d, y_c)` of the *nominal* path will be at a chosen time.
//!
//! **Robots.** Each scenario drives one of a few named robots ([`Robot`]): the nominal
//! parameters its config gives the estimator, and the [`Realism`] knobs that make the true robot
//! differ from them. `ideal` (truth = config) is kept for a few control scenarios; `worn`
//! (friction and inertias 15–30 % off, current-sensor offsets) drives most scenarios; `kt` has
//! torque constants off by +4.5 % / −3.5 %; `field` has every knob on; `coarse` is the ideal
//! robot with 1024-count encoders. Every robot that pushes has a calibration run (free motion,
//! the same true robot), named in its registry entry.
//!
//! **Sets.** `Tuning` scenarios are for developing and tuning estimators; `Validation` ones
//! (the registry's scored set, called held-out until docs/decisions/0002) are scored by the
//! accuracy benchmark and looked at after each choice, never to make one (each has a `Tuning`
//! sibling of the same kind with other geometry); `Calibration` runs are free motion for
//! identifying a robot. Seeds: tune on [`TUNING_SEEDS`]; validation is scored on
//! [`VALIDATION_SEEDS`]. The **held-out** set (`HeldOut`) is not in the registry: [`generated`]
//! draws it from its own seeds, uniformly over stated ranges, and it is scored once per release.
//!
//! **Commanded scenarios** ([`COMMANDED`], apart from the registry) have no script: the robot
//! stands still until `$CMD1` commands come, and runs until stopped.
//!
//! Its files follow those parts: `model` holds the scenario types, `robots` the named robots,
//! `profiles` the motion profiles, and `registry` the named scenarios, their sets and seeds,
//! each built by a function of `builders`; `generated` draws the held-out set. Every item but
//! `generated`'s is re-exported here.

mod builders;
mod commanded;
pub mod generated;
mod model;
mod profiles;
mod registry;
mod robots;

pub use self::commanded::{CommandedEntry, COMMANDED, PLACEMENT_SPEED_M_S};
pub use self::model::{ObjectPlan, Scenario, ScenarioKind, ScenarioSet, StreamNoise};
pub use self::profiles::{arc_profile, calibration_profile, Key, Profile};
pub use self::registry::{ScenarioEntry, REGISTRY, TUNING_SEEDS, VALIDATION_SEEDS};
pub use self::robots::{CurrentSensor, DriveKnobs, Realism, Robot};
