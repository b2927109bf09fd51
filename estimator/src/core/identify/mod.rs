//! Identify a robot's drive parameters from free motion: the pure part of
//! `cpe-estimator calibrate` (no I/O, no files, no clock).
//!
//! A [`Recorder`] takes the decoded samples of a free-motion capture (and of a centred push,
//! where there is one), unwrapped by the estimator's own
//! [`Unwrapper`](crate::core::unwrap::Unwrapper); [`calibrate`] takes them with the nominal
//! config and returns a [`Calibration`] (the config with the identified values, each with its
//! standard error) or the refusal as a [`CalibrateError`]. The command line around it
//! (`crate::calibrate`, feature `app`) reads the captures and writes the TOML.
//!
//! The fit is linear least squares on the wheel-space dynamics of [`crate::core::dynamics`]
//! (docs/physics.md §2), integrated over windows of [`WINDOW`] samples so that no acceleration
//! has to be differentiated twice. Per window and wheel j (o the other wheel,
//! s = tanh(ω/ω_ε), τ_m = K_t·(i − i₀)):
//!
//! ```text
//! r²M/4·(Δω_j + Δω_o) + (r/W)²·J·(Δω_j − Δω_o) + J_j·Δω_j
//!     = κ_j·K_j·∫i − o_j·T − F_j·∫s − B_j·Δθ_j − η_j·∫|τ_m|·s
//! ```
//!
//! with the mass M from the config (anyone can weigh a robot), and the unknowns: the
//! half-difference e of the torque-constant scales (κ_L = κ̄ + e, κ_R = κ̄ − e), per wheel the
//! offset torque o_j = κ_j·K_j·i₀,j (so the current offset i₀), the wheel inertia J_j, Coulomb
//! F_j and viscous B_j friction and the gear loss η_j, and the yaw inertia J. The mean scale κ̄
//! stays at the config's (1): scaling K_t, the friction and M_w together leaves free motion
//! unchanged, and with M fixed the inertias absorb it, so no free-motion run can find it
//! (`sim` has a test that sends the same bytes from both robots). A common K_t error does not
//! move a contact estimate (a ratio of torques), it scales the force by the same factor.
//!
//! Speeds are central differences of the encoder angles over ±[`SPEED_HALF_SPAN`] samples. Each
//! row is divided by its window length, so residuals are mean torques (N·m). After a first fit,
//! rows beyond 5 σ of the residual (a bump, a lost stretch) are dropped and the gear-loss
//! regressor, which depends on K_t and i₀, is rebuilt; three passes in all. Standard errors are
//! the sandwich (Newey–West, Bartlett weights over [`HAC_LAG_ROWS`] rows) estimate, which
//! allows the residual's heteroscedasticity and its correlation between neighbouring windows
//! (adjacent windows share a speed estimate).
//!
//! A run that does not excite a parameter is refused, naming it and what the manoeuvre lacks
//! ([`CalibrateError::NotExcited`]); the gear loss alone is optional (kept as configured when
//! the run cannot tell it from Coulomb friction).
//!
//! The files follow the steps: `recorder` (the samples, unwrapped, segment by segment),
//! `regression` (windows, rows and the least squares with its standard errors) and `fit` (the
//! passes, what a run must excite, what is physical, and the calibrated config).

mod fit;
mod recorder;
mod regression;

use std::fmt::Write as _;

use cpe_protocol::config::RobotConfig;

use self::fit::{calibrated_config, check_excitation, check_motion, fit, nominal_theta, plausible};
use self::regression::{motion, rms, Fixed, Runs};

pub use self::recorder::Recorder;

/// Samples per regression window.
pub const WINDOW: usize = 100;
/// Half-span of the central difference that estimates wheel speeds, samples.
pub const SPEED_HALF_SPAN: usize = 25;
/// Lag (rows) of the Newey–West standard errors: two windows of both wheels.
pub const HAC_LAG_ROWS: usize = 4;
/// Wheel speed above which a wheel counts as turning in one direction, rad/s.
pub const DIRECTION_SPEED_RAD_S: f64 = 2.0;
/// Time each wheel must turn each way, s.
pub const MIN_DIRECTION_S: f64 = 1.0;
/// Largest standard error of the torque ratio's half-difference under load (e − (η_L − η_R)/2,
/// with κ_L = 1 + e, κ_R = 1 − e and the gear losses η) that is worth writing: 0.75 % on e is 1.5 % on the ratio. A ratio error Δε moves a contact at
/// x by x(W − x)/W·Δε, at most W/4·Δε: 1.4 mm on the reference robot (W = 0.375 m).
pub const MAX_RATIO_HALF_STD: f64 = 0.0075;
/// Rows whose residual exceeds this many σ are dropped after the first pass.
pub const OUTLIER_SIGMAS: f64 = 5.0;

/// One identified value.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The config key it goes to (`left.coulomb_nm`, `robot.yaw_inertia_kg_m2`, …).
    pub key: &'static str,
    /// The input config's value.
    pub nominal: f64,
    /// The identified value.
    pub value: f64,
    /// Its standard error (0 for a value kept as configured).
    pub std: f64,
    /// Kept as configured (not identifiable from this run), not fitted.
    pub kept: bool,
}

/// A parameter that the run does not excite.
#[derive(Debug, Clone, PartialEq)]
pub struct Missing {
    /// Its config key(s).
    pub key: &'static str,
    /// What the run lacks, for people.
    pub why: String,
}

/// Why a calibration was refused.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// Too few samples for any fit.
    #[error(
        "the capture has {windows} usable windows of {WINDOW} samples ({seconds:.1} s): too \
         short for a calibration (record the whole manoeuvre, about a minute)"
    )]
    TooShort {
        /// Usable windows.
        windows: usize,
        /// Their total length, s.
        seconds: f64,
    },
    /// Parameters the run does not excite.
    #[error("refused: the run does not excite {}", describe_missing(.0))]
    NotExcited(Vec<Missing>),
    /// A fitted value that is physically impossible.
    #[error(
        "refused: the fit gives {key} = {value:.6} ± {std:.6}, which is impossible ({why}); \
         the capture is not free motion of this robot, or the config's geometry is wrong"
    )]
    NotPhysical {
        /// The key.
        key: &'static str,
        /// The fitted value.
        value: f64,
        /// Its standard error.
        std: f64,
        /// Why it is impossible.
        why: &'static str,
    },
    /// The calibrated values together do not make a valid config.
    #[error("refused: the calibrated config is invalid: key `{key}` {problem}")]
    Invalid {
        /// The dotted key.
        key: String,
        /// What is wrong with it.
        problem: String,
    },
}

fn describe_missing(m: &[Missing]) -> String {
    m.iter()
        .map(|m| format!("{} ({})", m.key, m.why))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The result of a calibration.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The calibrated config (the input config with the identified values).
    pub config: RobotConfig,
    /// Every identified value.
    pub estimates: Vec<Estimate>,
    /// RMS residual of the fit, as a mean torque per window, N·m.
    pub residual_nm: f64,
    /// RMS residual of the input config's values on the same rows, N·m.
    pub nominal_residual_nm: f64,
    /// Windows × wheels used.
    pub rows: usize,
    /// Rows dropped as outliers.
    pub dropped: usize,
    /// Notes for people (kept values, clamped values).
    pub notes: Vec<String>,
}

impl Calibration {
    /// The estimate for `key`.
    pub fn get(&self, key: &str) -> Option<&Estimate> {
        self.estimates.iter().find(|e| e.key == key)
    }

    /// A table for people: each value with its std, and the fit residual.
    pub fn describe(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<32} {:>12} {:>12} {:>11}",
            "key", "nominal", "calibrated", "std"
        );
        for e in &self.estimates {
            let std = if e.kept {
                "kept".to_owned()
            } else {
                format!("{:.3e}", e.std)
            };
            let _ = writeln!(
                s,
                "{:<32} {:>12.6} {:>12.6} {:>11}",
                e.key, e.nominal, e.value, std
            );
        }
        let _ = writeln!(
            s,
            "fit residual: RMS {:.2} mN·m per window ({} rows, {} dropped as outliers); the \
             config's values give {:.2} mN·m",
            self.residual_nm * 1e3,
            self.rows,
            self.dropped,
            self.nominal_residual_nm * 1e3
        );
        for n in &self.notes {
            let _ = writeln!(s, "note: {n}");
        }
        s
    }
}

/// Identify the drive parameters of the robot of `nominal` from the free motion in `rec` and,
/// if given, a straight push of a box placed at the bumper's centre in `push` (which shows the
/// torque-constant ratio; without it the ratio stays as configured, with a note).
pub fn calibrate(
    nominal: &RobotConfig,
    rec: &Recorder,
    push: Option<&Recorder>,
) -> Result<Calibration, CalibrateError> {
    let f = Fixed::new(nominal);
    let m = motion(rec, f.inv_eps);
    let mp = push.map(|p| (p, motion(p, f.inv_eps)));
    let seconds = check_motion(&m)?;
    let windows = m.windows.len();
    let runs = Runs { rec, m, push: mp };

    // The config's values, as a parameter vector, and their residuals.
    let (nominal_theta, i0_nominal) = nominal_theta(nominal);
    let nominal_rows = runs.rows(&f, f.kt, i0_nominal);
    let nominal_res = nominal_rows.residuals(&nominal_theta);

    let too_short = || CalibrateError::TooShort { windows, seconds };
    let mut fitted = fit(
        &runs,
        &f,
        nominal,
        &nominal_theta,
        i0_nominal,
        nominal_rows.y.len(),
        too_short,
    )?;
    let s = &fitted.solution;
    check_excitation(s, &fitted.free, &fitted.kt)?;
    let theta = plausible(s, &mut fitted.notes)?;
    let (config, estimates) =
        calibrated_config(nominal, &f, s, &theta, &fitted.free, &mut fitted.notes)?;
    let keep = &fitted.keep;
    Ok(Calibration {
        config,
        estimates,
        residual_nm: rms(&s.residuals, keep),
        nominal_residual_nm: rms(&nominal_res, keep),
        rows: keep.iter().filter(|&&k| k).count(),
        dropped: keep.iter().filter(|&&k| !k).count(),
        notes: fitted.notes,
    })
}
