//! The robot configuration file (TOML), loaded and validated, and the choice of pipeline.
//!
//! [`RobotConfig::load`] reads a file; [`RobotConfig::from_toml_str`] parses text. Every error
//! names the offending key (`left.counts_per_rev`, `robot.mass_kg`, …), and an invalid config
//! never reaches the estimator. [`RobotConfig::reference`] is the reference robot, read from the
//! shipped `protocol/configs/r1.toml`: that file is the one place its values are written.
//! [`RobotConfig::to_toml_string`] writes a config back (the simulator writes its nominal
//! configs this way).

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize};

use crate::keys::RobotId;

/// Which observer pipeline turns currents and encoders into reaction torques
/// (`[estimator] pipeline`, `--pipeline`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PipelineKind {
    /// The paper's per-wheel DOB → RTOB → minus model torque → eq. (7).
    Paper,
    /// The coupled reaction-torque observer.
    Coupled,
    /// The Kalman state estimator (the default).
    Kalman,
}

impl PipelineKind {
    /// Every pipeline, in benchmark order.
    pub const ALL: [PipelineKind; 3] = [Self::Paper, Self::Coupled, Self::Kalman];
    /// The default pipeline (the best on the accuracy benchmark).
    pub const DEFAULT: PipelineKind = Self::Kalman;
    /// Lower-case name, as in the config and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Coupled => "coupled",
            Self::Kalman => "kalman",
        }
    }
}

impl fmt::Display for PipelineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A pipeline name that is not one of [`PipelineKind::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown pipeline {0:?} (expected paper, coupled or kalman)")]
pub struct UnknownPipeline(pub String);

impl FromStr for PipelineKind {
    type Err = UnknownPipeline;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownPipeline(s.to_owned()))
    }
}

/// Everything that can be wrong with a config.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {}: {cause}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// TOML syntax error, a missing key or a value of the wrong type.
    #[error("invalid config{}: {message}", path.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Parse {
        /// The file, if the text came from one.
        path: Option<PathBuf>,
        /// What toml/serde said; it names the key.
        message: String,
    },
    /// A value that is physically impossible.
    #[error("invalid config{}: key `{key}` {problem}", path.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Value {
        /// The file, if the text came from one.
        path: Option<PathBuf>,
        /// Dotted key, for example `left.counts_per_rev`.
        key: String,
        /// What is wrong with it.
        problem: String,
    },
    /// The config could not be written as TOML.
    #[error("cannot write the config as TOML: {0}")]
    Write(#[from] toml::ser::Error),
}

/// `robot.id` through [`RobotId`]'s validation, with an error that names the key.
fn robot_id<'de, D: Deserializer<'de>>(d: D) -> Result<RobotId, D::Error> {
    let text = String::deserialize(d)?;
    RobotId::new(text).map_err(|e| serde::de::Error::custom(format!("key `robot.id`: {e}")))
}

/// `[robot]`: platform parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformConfig {
    /// Robot id used in Zenoh keys (`cpe/<id>/…`).
    #[serde(deserialize_with = "robot_id")]
    pub id: RobotId,
    /// Distance between the wheel contact points, m.
    pub track_width_m: f64,
    /// Wheel radius, m.
    pub wheel_radius_m: f64,
    /// Platform mass, kg.
    pub mass_kg: f64,
    /// Platform yaw inertia about the axle midpoint, kg·m².
    pub yaw_inertia_kg_m2: f64,
    /// Forward distance from the axle to the bumper contact line, m.
    pub bumper_offset_m: f64,
}

/// `[left]` / `[right]`: one drive wheel, everything referred to the wheel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelConfig {
    /// Wheel + gear + rotor inertia, kg·m².
    pub inertia_kg_m2: f64,
    /// Torque constant (motor K_t × gear ratio × efficiency), N·m/A.
    pub torque_constant_nm_per_a: f64,
    /// Encoder counts per wheel revolution.
    pub counts_per_rev: u32,
    /// Coulomb friction torque, N·m.
    pub coulomb_nm: f64,
    /// Viscous friction, N·m·s/rad.
    pub viscous_nm_s: f64,
    /// Speed scale of the smooth Coulomb term tanh(ω/ω_ε), rad/s.
    #[serde(default = "default_coulomb_smoothing")]
    pub coulomb_smoothing_rad_s: f64,
    /// Current-sensor offset, mA: the reading at zero current. The motor torque is
    /// K_t·(i − offset). Optional (0); `cpe-estimator calibrate` identifies it.
    #[serde(default)]
    pub current_offset_ma: f64,
    /// Load-dependent gear loss: a friction torque of this fraction of the motor torque |K_t·i|,
    /// against the motion (0.05 = 5 %). Optional (0); `cpe-estimator calibrate` identifies it.
    #[serde(default)]
    pub gear_loss_fraction: f64,
}

fn default_coulomb_smoothing() -> f64 {
    0.5
}

/// `[estimator]`: tuning, all optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Which pipeline runs. `None` is [`PipelineKind::DEFAULT`].
    pub pipeline: Option<PipelineKind>,
    /// Observer bandwidth g, rad/s (coupled pipeline; 50 measured best on the accuracy bench).
    pub observer_gain_rad_s: f64,
    /// Force below which contact is never declared, N.
    pub min_contact_force_n: f64,
    /// Current sensor noise (1σ), mA, used to scale the gate and the Kalman filter.
    pub current_noise_ma: f64,
    /// Bandwidth of the second, output low-pass stage on the observer torques, rad/s (paper and
    /// coupled). It removes the high-frequency encoder-quantization noise that g·M_w·ω carries.
    #[serde(default = "default_output_filter")]
    pub output_filter_rad_s: f64,
    /// Prior mean of the pushed object's depth `a`: how far ahead of the contact point its
    /// floor friction acts (a box's half-depth), m. It matters only on curves.
    #[serde(default = "default_object_depth")]
    pub object_depth_m: f64,
    /// Prior standard deviation of `object_depth_m`, m. On a constant arc the depth is not
    /// observable, and this spread is carried into `std_m` (about d·σ_a·|κ|).
    #[serde(default = "default_object_depth_std")]
    pub object_depth_std_m: f64,
    /// Floor friction coefficient of the pushed objects, for their centripetal force on curves:
    /// m·v·ω against the push μ·m·g is v·ω/(μ·g), and the mass cancels. Unset (the default), the
    /// force is not modelled: set it together with `object_depth_m` when the boxes are known.
    /// With the default depth prior the unmodelled force happens to cancel part of the prior's
    /// error, and a sliding box is followed better without it (ESTIMATOR.md, "The box's
    /// centripetal force").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_floor_mu: Option<f64>,
    /// Friction coefficient between the pushed objects and the bumper face. A box that needs
    /// more lateral force than μ_b times the push (a deep box on a tight curve) slides along the
    /// bumper, and the bumper then carries exactly μ_b of the push sideways: set, the curve
    /// correction saturates there and the contact gets a velocity state, so that a slide is
    /// followed without lag. Unset (the default), neither is modelled: the depth estimate
    /// absorbs a slide instead, which works when the depth is free to move (ESTIMATOR.md, "A box
    /// sliding along the bumper"). Set it with `object_depth_m` when the boxes are known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bumper_friction: Option<f64>,
    /// Standard deviation of `bumper_friction`: while a box slides, it moves the estimate by
    /// d·σ (d the bumper's offset ahead of the axle), and `std_m` carries that.
    #[serde(default = "default_bumper_friction_std")]
    pub bumper_friction_std: f64,
    /// How fast a contact may slide along the bumper: the random-walk intensity of its position
    /// in the tracking filter, m²/s (0 holds a contact still).
    #[serde(default = "default_slide_rw")]
    pub contact_slide_rw_m2_s: f64,
    /// Uncertainty of the yaw inertia that the wheel torques carry while turning: the robot's
    /// own (after `calibrate`, small) plus the pushed object's about the robot (never known),
    /// kg·m². Where the yaw rate changes, the unmodelled moment σ·|ω̇| is carried into the
    /// position filter's measurement noise, so that it neither moves the estimate nor teaches
    /// it a depth. 0 turns it off.
    #[serde(default = "default_yaw_inertia_std")]
    pub yaw_inertia_std_kg_m2: f64,
    /// Standard error of the ratio of the wheels' torques under load, as a fraction (0.05 =
    /// 5 %): the torque constants' and gear losses' left-right mismatch that the config does not
    /// know. A mismatch Δε moves a contact at x by x(W − x)/W·Δε, an error that no averaging
    /// removes, so `std_m` carries it. `cpe-estimator calibrate` writes the std it reached (a
    /// few tenths of a percent); 0 leaves it out.
    #[serde(default = "default_torque_ratio_std")]
    pub torque_ratio_std: f64,
    /// Time after the contact gate closes during which samples weigh little in the position
    /// estimate (the onset transient), s.
    #[serde(default = "default_onset_holdoff")]
    pub onset_holdoff_s: f64,
    /// Kalman pipeline: random-walk intensity of the external torques' sum (the push force
    /// times r, over √2), N²·m²/s.
    #[serde(default = "default_kalman_rw")]
    pub kalman_torque_rw_nm2_s: f64,
    /// Kalman pipeline: random-walk intensity of the external torques' difference (the moment
    /// that places the contact, over √2), N²·m²/s. Faster than the sum's, so that a contact
    /// sliding along the bumper is followed without lag while the force stays smooth.
    #[serde(default = "default_kalman_moment_rw")]
    pub kalman_moment_rw_nm2_s: f64,
    /// Paper pipeline: DOB bandwidth g, rad/s (its own best tuning on the accuracy bench).
    #[serde(default = "default_paper_gain")]
    pub paper_observer_gain_rad_s: f64,
    /// Paper pipeline: output low-pass bandwidth, rad/s.
    #[serde(default = "default_paper_output")]
    pub paper_output_filter_rad_s: f64,
    /// Correct the lateral-friction bias of eq. (7) on curves (coupled and kalman pipelines).
    #[serde(default = "default_true")]
    pub curve_correction: bool,
}

fn default_paper_gain() -> f64 {
    50.0
}
fn default_paper_output() -> f64 {
    20.0
}
fn default_true() -> bool {
    true
}

fn default_output_filter() -> f64 {
    50.0
}
fn default_object_depth() -> f64 {
    0.15
}
fn default_object_depth_std() -> f64 {
    0.10
}
fn default_bumper_friction_std() -> f64 {
    0.05
}
fn default_slide_rw() -> f64 {
    1e-5
}
fn default_yaw_inertia_std() -> f64 {
    0.1
}
fn default_torque_ratio_std() -> f64 {
    0.05
}
fn default_onset_holdoff() -> f64 {
    0.15
}
fn default_kalman_rw() -> f64 {
    1e-3
}
fn default_kalman_moment_rw() -> f64 {
    0.3
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            pipeline: None,
            observer_gain_rad_s: 50.0,
            min_contact_force_n: 3.0,
            current_noise_ma: 10.0,
            output_filter_rad_s: default_output_filter(),
            object_depth_m: default_object_depth(),
            object_depth_std_m: default_object_depth_std(),
            object_floor_mu: None,
            bumper_friction: None,
            bumper_friction_std: default_bumper_friction_std(),
            contact_slide_rw_m2_s: default_slide_rw(),
            yaw_inertia_std_kg_m2: default_yaw_inertia_std(),
            torque_ratio_std: default_torque_ratio_std(),
            onset_holdoff_s: default_onset_holdoff(),
            kalman_torque_rw_nm2_s: default_kalman_rw(),
            kalman_moment_rw_nm2_s: default_kalman_moment_rw(),
            paper_observer_gain_rad_s: default_paper_gain(),
            paper_output_filter_rad_s: default_paper_output(),
            curve_correction: true,
        }
    }
}

/// A complete, validated robot configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// `[robot]`.
    pub robot: PlatformConfig,
    /// `[left]`.
    pub left: WheelConfig,
    /// `[right]`.
    pub right: WheelConfig,
    /// `[estimator]` (optional).
    #[serde(default)]
    pub estimator: EstimatorConfig,
    /// `[limits]` (optional): what the bridge lets through to the wheels.
    #[serde(default)]
    pub limits: crate::command::LimitsConfig,
}

/// The reference robot (the paper's platform), as shipped in `protocol/configs/r1.toml`.
pub const REFERENCE_TOML: &str = include_str!("../configs/r1.toml");

impl RobotConfig {
    /// The reference robot with id `r1` ([`REFERENCE_TOML`]).
    pub fn reference() -> Self {
        // The shipped file is checked by a unit test; a broken file cannot reach a release.
        #[allow(clippy::expect_used)]
        Self::from_toml_str(REFERENCE_TOML).expect("protocol/configs/r1.toml is a valid config")
    }

    /// The pipeline to run: `flag` if given, else `[estimator] pipeline`, else the default.
    pub fn pipeline(&self, flag: Option<PipelineKind>) -> PipelineKind {
        flag.or(self.estimator.pipeline)
            .unwrap_or(PipelineKind::DEFAULT)
    }

    /// Read and validate a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
            path: path.to_owned(),
            cause,
        })?;
        Self::parse(&text, Some(path))
    }

    /// Parse and validate TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        Self::parse(text, None)
    }

    /// Serialize back to TOML (every key, defaults included).
    pub fn to_toml_string(&self) -> Result<String, ConfigError> {
        Ok(toml::to_string(self)?)
    }

    fn parse(text: &str, path: Option<&Path>) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.map(Path::to_owned),
            message: e.to_string().trim_end().to_owned(),
        })?;
        cfg.validate()
            .map_err(|(key, problem)| ConfigError::Value {
                path: path.map(Path::to_owned),
                key,
                problem,
            })?;
        Ok(cfg)
    }

    /// Check physical plausibility. Returns the dotted key and the problem.
    pub fn validate(&self) -> Result<(), (String, String)> {
        fn positive(key: &str, v: f64) -> Result<(), (String, String)> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((
                    key.to_owned(),
                    format!("must be a positive number, got {v}"),
                ))
            }
        }
        fn non_negative(key: &str, v: f64) -> Result<(), (String, String)> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((key.to_owned(), format!("must be zero or positive, got {v}")))
            }
        }
        let r = &self.robot;
        positive("robot.track_width_m", r.track_width_m)?;
        positive("robot.wheel_radius_m", r.wheel_radius_m)?;
        positive("robot.mass_kg", r.mass_kg)?;
        positive("robot.yaw_inertia_kg_m2", r.yaw_inertia_kg_m2)?;
        non_negative("robot.bumper_offset_m", r.bumper_offset_m)?;
        for (side, w) in [("left", &self.left), ("right", &self.right)] {
            positive(&format!("{side}.inertia_kg_m2"), w.inertia_kg_m2)?;
            positive(
                &format!("{side}.torque_constant_nm_per_a"),
                w.torque_constant_nm_per_a,
            )?;
            if w.counts_per_rev == 0 {
                return Err((
                    format!("{side}.counts_per_rev"),
                    "must be at least 1, got 0".into(),
                ));
            }
            non_negative(&format!("{side}.coulomb_nm"), w.coulomb_nm)?;
            non_negative(&format!("{side}.viscous_nm_s"), w.viscous_nm_s)?;
            positive(
                &format!("{side}.coulomb_smoothing_rad_s"),
                w.coulomb_smoothing_rad_s,
            )?;
            if !w.current_offset_ma.is_finite() {
                return Err((
                    format!("{side}.current_offset_ma"),
                    format!("must be a finite number, got {}", w.current_offset_ma),
                ));
            }
            if !(w.gear_loss_fraction.is_finite() && (0.0..1.0).contains(&w.gear_loss_fraction)) {
                return Err((
                    format!("{side}.gear_loss_fraction"),
                    format!("must be in [0, 1), got {}", w.gear_loss_fraction),
                ));
            }
        }
        let e = &self.estimator;
        positive("estimator.observer_gain_rad_s", e.observer_gain_rad_s)?;
        non_negative("estimator.min_contact_force_n", e.min_contact_force_n)?;
        non_negative("estimator.current_noise_ma", e.current_noise_ma)?;
        positive("estimator.output_filter_rad_s", e.output_filter_rad_s)?;
        non_negative("estimator.object_depth_m", e.object_depth_m)?;
        positive("estimator.object_depth_std_m", e.object_depth_std_m)?;
        if let Some(mu) = e.object_floor_mu {
            positive("estimator.object_floor_mu", mu)?;
        }
        if let Some(mu) = e.bumper_friction {
            positive("estimator.bumper_friction", mu)?;
            if mu > 2.0 {
                return Err((
                    "estimator.bumper_friction".into(),
                    format!("is a friction coefficient (plastic about 0.25) and must be at most 2, got {mu}"),
                ));
            }
        }
        non_negative("estimator.bumper_friction_std", e.bumper_friction_std)?;
        non_negative("estimator.contact_slide_rw_m2_s", e.contact_slide_rw_m2_s)?;
        non_negative("estimator.yaw_inertia_std_kg_m2", e.yaw_inertia_std_kg_m2)?;
        non_negative("estimator.torque_ratio_std", e.torque_ratio_std)?;
        if e.torque_ratio_std >= 1.0 {
            return Err((
                "estimator.torque_ratio_std".into(),
                format!(
                    "is a fraction (0.05 = 5 %) and must be below 1, got {}",
                    e.torque_ratio_std
                ),
            ));
        }
        non_negative("estimator.onset_holdoff_s", e.onset_holdoff_s)?;
        positive("estimator.kalman_torque_rw_nm2_s", e.kalman_torque_rw_nm2_s)?;
        positive("estimator.kalman_moment_rw_nm2_s", e.kalman_moment_rw_nm2_s)?;
        positive(
            "estimator.paper_observer_gain_rad_s",
            e.paper_observer_gain_rad_s,
        )?;
        positive(
            "estimator.paper_output_filter_rad_s",
            e.paper_output_filter_rad_s,
        )?;
        self.limits.validate()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference robot without comments, as a fixture to edit key by key.
    const BASE: &str = r#"[robot]
id = "r1"
track_width_m = 0.375
wheel_radius_m = 0.05
mass_kg = 8.0
yaw_inertia_kg_m2 = 0.25
bumper_offset_m = 0.20

[left]
inertia_kg_m2 = 0.004
torque_constant_nm_per_a = 0.6
counts_per_rev = 4096
coulomb_nm = 0.05
viscous_nm_s = 0.002

[right]
inertia_kg_m2 = 0.004
torque_constant_nm_per_a = 0.6
counts_per_rev = 4096
coulomb_nm = 0.05
viscous_nm_s = 0.002
"#;

    #[test]
    fn the_fixture_is_the_shipped_reference_robot() {
        assert_eq!(
            RobotConfig::from_toml_str(BASE).expect("parse"),
            RobotConfig::reference()
        );
    }

    #[test]
    fn reference_config_loads() {
        let c = RobotConfig::reference();
        assert_eq!(c.robot.id.as_str(), "r1");
        assert_eq!(c.left.counts_per_rev, 4096);
        assert_eq!(c.estimator, EstimatorConfig::default());
        // A file without the calibration keys: no current offset, no gear loss.
        for w in [&c.left, &c.right] {
            assert_eq!((w.current_offset_ma, w.gear_loss_fraction), (0.0, 0.0));
        }
    }

    #[test]
    fn a_written_config_reads_back_the_same() {
        let mut c = RobotConfig::reference();
        c.estimator.pipeline = Some(PipelineKind::Coupled);
        c.left.coulomb_nm = 0.061;
        c.right.current_offset_ma = -3.25;
        c.left.gear_loss_fraction = 0.04;
        let text = c.to_toml_string().expect("toml");
        assert_eq!(RobotConfig::from_toml_str(&text).expect("parse"), c);
        // An optional key: absent unless set, and kept when set.
        assert!(!text.contains("object_floor_mu"), "{text}");
        c.estimator.object_floor_mu = Some(0.35);
        let text = c.to_toml_string().expect("toml");
        assert_eq!(RobotConfig::from_toml_str(&text).expect("parse"), c);
    }

    #[test]
    fn bumper_friction_is_a_friction_coefficient() {
        for bad in ["0.0", "-0.3", "2.5", "nan"] {
            let text = format!("{BASE}\n[estimator]\nbumper_friction = {bad}\n");
            let err = RobotConfig::from_toml_str(&text)
                .expect_err(bad)
                .to_string();
            assert!(err.contains("estimator.bumper_friction"), "{bad}: {err}");
        }
        let text = format!("{BASE}\n[estimator]\nbumper_friction_std = -0.1\n");
        let err = RobotConfig::from_toml_str(&text)
            .expect_err("negative std")
            .to_string();
        assert!(err.contains("estimator.bumper_friction_std"), "{err}");
        let text = format!("{BASE}\n[estimator]\nbumper_friction = 0.25\n");
        let c = RobotConfig::from_toml_str(&text).expect("parse");
        assert_eq!(c.estimator.bumper_friction, Some(0.25));
        assert_eq!(c.estimator.bumper_friction_std, 0.05);
    }

    #[test]
    fn object_floor_mu_must_be_positive() {
        for bad in ["0.0", "-0.3"] {
            let text = format!("{BASE}\n[estimator]\nobject_floor_mu = {bad}\n");
            let err = RobotConfig::from_toml_str(&text)
                .expect_err(bad)
                .to_string();
            assert!(err.contains("estimator.object_floor_mu"), "{err}");
        }
        let text = format!("{BASE}\n[estimator]\nobject_floor_mu = 0.4\n");
        let c = RobotConfig::from_toml_str(&text).expect("parse");
        assert_eq!(c.estimator.object_floor_mu, Some(0.4));
    }

    #[test]
    fn pipeline_is_typed_and_the_flag_wins() {
        let text = format!("{BASE}\n[estimator]\npipeline = \"paper\"\n");
        let c = RobotConfig::from_toml_str(&text).expect("parse");
        assert_eq!(c.pipeline(None), PipelineKind::Paper);
        assert_eq!(c.pipeline(Some(PipelineKind::Kalman)), PipelineKind::Kalman);
        assert_eq!(
            RobotConfig::reference().pipeline(None),
            PipelineKind::DEFAULT
        );
        let bad = format!("{BASE}\n[estimator]\npipeline = \"fast\"\n");
        let err = RobotConfig::from_toml_str(&bad)
            .expect_err("unknown")
            .to_string();
        assert!(err.contains("pipeline") && err.contains("fast"), "{err}");
        assert_eq!("coupled".parse(), Ok(PipelineKind::Coupled));
        assert!("Kalman".parse::<PipelineKind>().is_err());
    }

    #[test]
    fn missing_key_is_named() {
        let text = BASE.replace("mass_kg = 8.0\n", "");
        let err = RobotConfig::from_toml_str(&text)
            .expect_err("must fail")
            .to_string();
        assert!(err.contains("mass_kg"), "{err}");
    }

    #[test]
    fn impossible_values_are_named() {
        let cases = [
            ("mass_kg = 8.0", "mass_kg = -1.0", "robot.mass_kg"),
            (
                "counts_per_rev = 4096\ncoulomb_nm = 0.05\nviscous_nm_s = 0.002\n\n[right]",
                "counts_per_rev = 0\ncoulomb_nm = 0.05\nviscous_nm_s = 0.002\n\n[right]",
                "left.counts_per_rev",
            ),
            (
                "track_width_m = 0.375",
                "track_width_m = 0.0",
                "robot.track_width_m",
            ),
            ("id = \"r1\"", "id = \"r 1/x\"", "robot.id"),
            (
                "viscous_nm_s = 0.002\n\n[right]",
                "viscous_nm_s = 0.002\ngear_loss_fraction = 1.5\n\n[right]",
                "left.gear_loss_fraction",
            ),
        ];
        for (from, to, key) in cases {
            let text = BASE.replacen(from, to, 1);
            assert_ne!(text, BASE, "case {key} did not apply");
            let err = RobotConfig::from_toml_str(&text)
                .expect_err(key)
                .to_string();
            assert!(err.contains(key), "{err}");
        }
    }

    #[test]
    fn unknown_key_and_wrong_type_are_named() {
        let text = BASE.replace("mass_kg = 8.0", "mass_kg = 8.0\nmas_kg = 1.0");
        let err = RobotConfig::from_toml_str(&text)
            .expect_err("unknown")
            .to_string();
        assert!(err.contains("mas_kg"), "{err}");
        let text = BASE.replace("mass_kg = 8.0", "mass_kg = \"heavy\"");
        let err = RobotConfig::from_toml_str(&text)
            .expect_err("type")
            .to_string();
        assert!(err.contains("mass_kg"), "{err}");
    }

    #[test]
    fn missing_file_is_a_read_error() {
        let err = RobotConfig::load(Path::new("/nonexistent/r1.toml")).expect_err("missing");
        assert!(err.to_string().contains("/nonexistent/r1.toml"));
    }
}
