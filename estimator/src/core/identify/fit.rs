//! The steps of [`calibrate`](super::calibrate) after the windows are cut: whether the run
//! moved enough ([`check_motion`]), the config as a parameter vector ([`nominal_theta`]), the
//! three passes of the fit ([`fit`]), what it must have excited ([`check_excitation`]), what is
//! physical ([`plausible`]) and the calibrated config ([`calibrated_config`]).

use cpe_protocol::config::RobotConfig;

use super::regression::{
    rms, solve, wheel_param, Fixed, Motion, Runs, Solution, BV, E, ETA, FC, JW, JYAW, NP, OFF,
};
use super::{
    CalibrateError, Estimate, Missing, DIRECTION_SPEED_RAD_S, MAX_RATIO_HALF_STD, MIN_DIRECTION_S,
    OUTLIER_SIGMAS,
};
use crate::core::dynamics::{L, R};

/// `left` or `right`, for wheel `j`.
fn side(j: usize) -> &'static str {
    if j == L {
        "left"
    } else {
        "right"
    }
}

/// The windows' total length, s, once the run is long enough and turned each wheel both ways
/// (or friction and offset cannot be told apart).
pub(super) fn check_motion(m: &Motion) -> Result<f64, CalibrateError> {
    let seconds: f64 = m.windows.iter().map(|w| w.t_s).sum();
    if m.windows.len() < 100 {
        return Err(CalibrateError::TooShort {
            windows: m.windows.len(),
            seconds,
        });
    }
    // Each wheel both ways, or friction and offset cannot be told apart.
    let mut missing = Vec::new();
    for j in [R, L] {
        if m.forward_s[j] < MIN_DIRECTION_S || m.backward_s[j] < MIN_DIRECTION_S {
            missing.push(Missing {
                key: if j == L {
                    "left.coulomb_nm and left.current_offset_ma"
                } else {
                    "right.coulomb_nm and right.current_offset_ma"
                },
                why: format!(
                    "the {} wheel turned forward {:.1} s and backward {:.1} s faster than {} \
                     rad/s; each way needs at least {} s to tell friction from a current offset",
                    side(j),
                    m.forward_s[j],
                    m.backward_s[j],
                    DIRECTION_SPEED_RAD_S,
                    MIN_DIRECTION_S
                ),
            });
        }
    }
    if !missing.is_empty() {
        return Err(CalibrateError::NotExcited(missing));
    }
    Ok(seconds)
}

/// The config's values, as a parameter vector, and its current offsets [R, L], A.
pub(super) fn nominal_theta(nominal: &RobotConfig) -> ([f64; NP], [f64; 2]) {
    let p = &nominal.robot;
    let wheels = [&nominal.right, &nominal.left];
    let mut nominal_theta = [0.0; NP];
    for j in [R, L] {
        let w = wheels[j];
        nominal_theta[wheel_param(j, OFF)] =
            w.torque_constant_nm_per_a * w.current_offset_ma * 1e-3;
        nominal_theta[wheel_param(j, JW)] = w.inertia_kg_m2;
        nominal_theta[wheel_param(j, FC)] = w.coulomb_nm;
        nominal_theta[wheel_param(j, BV)] = w.viscous_nm_s;
        nominal_theta[wheel_param(j, ETA)] = w.gear_loss_fraction;
    }
    nominal_theta[JYAW] = p.yaw_inertia_kg_m2;
    let i0_nominal = wheels.map(|w| w.current_offset_ma * 1e-3);
    (nominal_theta, i0_nominal)
}

/// The outcome of the three passes.
pub(super) struct Fit {
    /// The last pass's solution.
    pub solution: Solution,
    /// The rows kept (not outliers).
    pub keep: Vec<bool>,
    /// The parameters fitted (the others kept as configured).
    pub free: [bool; NP],
    /// The torque constants [R, L] of the last pass, N·m/A.
    pub kt: [f64; 2],
    /// Notes for people (values kept as configured).
    pub notes: Vec<String>,
}

/// Three passes over `n_rows` rows starting from the config's values: after the first, the
/// outliers are dropped, and each pass rebuilds the gear-loss regressor at the last one's
/// torque constants and offsets. A value the run cannot see is kept as configured (the ratio
/// of the torque constants without a centred push, a gear loss), with a note.
pub(super) fn fit(
    runs: &Runs<'_>,
    f: &Fixed,
    nominal: &RobotConfig,
    nominal_theta: &[f64; NP],
    i0_nominal: [f64; 2],
    n_rows: usize,
    too_short: impl Fn() -> CalibrateError,
) -> Result<Fit, CalibrateError> {
    let p = &nominal.robot;
    let mut free = [true; NP];
    let mut notes = Vec::new();
    let mut kt = f.kt;
    let mut i0 = i0_nominal;
    let mut keep = vec![true; n_rows];
    let mut sol = None;
    for pass in 0..3 {
        let rows = runs.rows(f, kt, i0);
        let mut s = solve(&rows, &keep, &free, nominal_theta).ok_or_else(&too_short)?;
        let mut refit = false;
        // Without a centred push, the torque-constant ratio shows only through the wheels'
        // coupling r²(M/4 − J/W²), which is small on most robots: where the run cannot see it,
        // it stays as configured (with a note; a push is asked for).
        if pass == 0 && runs.push.is_none() && free[E] && s.std[E] > MAX_RATIO_HALF_STD {
            free[E] = false;
            refit = true;
            notes.push(format!(
                "left/right.torque_constant_nm_per_a kept as configured: free motion of this \
                 robot cannot see their ratio (± {:.1} %; the wheels' coupling r²(M/4 − J/W²) is \
                 {:.2e} kg·m²). A torque-constant mismatch moves every contact estimate: record \
                 a straight push of a box placed at the bumper's centre and give it as \
                 --centred-push",
                200.0 * s.std[E],
                f.rm - f.q * p.yaw_inertia_kg_m2,
            ));
        }
        // The gear loss is optional: where the run cannot tell it from Coulomb friction, it
        // stays as configured.
        for j in [R, L] {
            let i = wheel_param(j, ETA);
            if free[i] && s.std[i] > 0.01 {
                free[i] = false;
                refit = true;
                notes.push(format!(
                    "{}.gear_loss_fraction kept as configured: the run cannot tell it from \
                     Coulomb friction (± {:.3}); brake hard while moving, both ways",
                    side(j),
                    s.std[i]
                ));
            }
        }
        if refit {
            s = solve(&rows, &keep, &free, nominal_theta).ok_or_else(&too_short)?;
        }
        if pass == 0 {
            // Free-motion rows and push rows have their own residual scale.
            let group_rms = |g: bool| {
                let sel: Vec<bool> = rows.push.iter().map(|&p| p == g).collect();
                rms(&s.residuals, &sel)
            };
            let sigma = [group_rms(false), group_rms(true)];
            keep = s
                .residuals
                .iter()
                .zip(&rows.push)
                .map(|(r, &p)| r.abs() <= OUTLIER_SIGMAS * sigma[usize::from(p)])
                .collect();
        }
        for j in [R, L] {
            let sign = if j == L { 1.0 } else { -1.0 };
            kt[j] = f.kt[j] * (1.0 + sign * s.theta[E]);
            i0[j] = s.theta[wheel_param(j, OFF)] / kt[j];
        }
        sol = Some(s);
    }
    let s = sol.unwrap_or_else(|| unreachable!("three passes ran"));
    Ok(Fit {
        solution: s,
        keep,
        free,
        kt,
        notes,
    })
}

/// Every fitted value must be determined well enough to be worth writing.
pub(super) fn check_excitation(
    s: &Solution,
    free: &[bool; NP],
    kt: &[f64; 2],
) -> Result<(), CalibrateError> {
    let mut missing = Vec::new();
    let rel = |i: usize, frac: f64, floor: f64| s.std[i] > (frac * s.theta[i].abs()).max(floor);
    // What moves a contact estimate is the ratio of the torques under load: with gear losses,
    // (1 + e)(1 − η_L) over (1 − e)(1 − η_R), whose half-difference is e − (η_L − η_R)/2. A
    // forward push sees that combination, not e and the losses apart.
    let mut under_load = [0.0; NP];
    under_load[E] = 1.0;
    under_load[wheel_param(L, ETA)] = -0.5;
    under_load[wheel_param(R, ETA)] = 0.5;
    let ratio_half_std = s.std_of(&under_load);
    if free[E] && ratio_half_std > MAX_RATIO_HALF_STD {
        missing.push(Missing {
            key: "left/right.torque_constant_nm_per_a (their ratio under load)",
            why: format!(
                "± {:.2} % from these runs; the centred push must be straight, with the box at \
                 the bumper's centre, for several seconds at a steady push force",
                200.0 * ratio_half_std
            ),
        });
    }
    for j in [R, L] {
        let names: [&'static str; 4] = if j == L {
            [
                "left.current_offset_ma",
                "left.inertia_kg_m2",
                "left.coulomb_nm",
                "left.viscous_nm_s",
            ]
        } else {
            [
                "right.current_offset_ma",
                "right.inertia_kg_m2",
                "right.coulomb_nm",
                "right.viscous_nm_s",
            ]
        };
        let off_ma_std = s.std[wheel_param(j, OFF)] / kt[j] * 1e3;
        if off_ma_std > 2.0 {
            missing.push(Missing {
                key: names[0],
                why: format!("± {off_ma_std:.1} mA; drive both ways at several speeds"),
            });
        }
        if rel(wheel_param(j, JW), 0.05, 0.0) {
            missing.push(Missing {
                key: names[1],
                why: "accelerate and brake hard, both ways".into(),
            });
        }
        if rel(wheel_param(j, FC), 0.10, 0.003) {
            missing.push(Missing {
                key: names[2],
                why: "drive both ways at several speeds".into(),
            });
        }
        if rel(wheel_param(j, BV), 0.10, 3e-4) {
            missing.push(Missing {
                key: names[3],
                why: "drive at several speeds, slow and fast".into(),
            });
        }
    }
    if rel(JYAW, 0.05, 0.0) {
        missing.push(Missing {
            key: "robot.yaw_inertia_kg_m2",
            why: format!(
                "± {:.0} % from this run; it needs yaw accelerations: turn in place both ways, \
                 starting and stopping briskly",
                100.0 * s.std[JYAW] / s.theta[JYAW].abs().max(f64::MIN_POSITIVE)
            ),
        });
    }
    if !missing.is_empty() {
        return Err(CalibrateError::NotExcited(missing));
    }
    Ok(())
}

/// Physical plausibility: the fitted values, with a friction a little below zero (within 3 σ)
/// written as zero (and a note).
pub(super) fn plausible(
    s: &Solution,
    notes: &mut Vec<String>,
) -> Result<[f64; NP], CalibrateError> {
    let mut theta = s.theta;
    let impossible = |key, i: usize, why| CalibrateError::NotPhysical {
        key,
        value: s.theta[i],
        std: s.std[i],
        why,
    };
    for (i, key) in [
        (wheel_param(L, JW), "left.inertia_kg_m2"),
        (wheel_param(R, JW), "right.inertia_kg_m2"),
        (JYAW, "robot.yaw_inertia_kg_m2"),
    ] {
        if theta[i] <= 0.0 {
            return Err(impossible(key, i, "an inertia must be positive"));
        }
    }
    for (i, key) in [
        (wheel_param(L, FC), "left.coulomb_nm"),
        (wheel_param(R, FC), "right.coulomb_nm"),
        (wheel_param(L, BV), "left.viscous_nm_s"),
        (wheel_param(R, BV), "right.viscous_nm_s"),
        (wheel_param(L, ETA), "left.gear_loss_fraction"),
        (wheel_param(R, ETA), "right.gear_loss_fraction"),
    ] {
        if theta[i] < 0.0 {
            if theta[i] < -3.0 * s.std[i] {
                return Err(impossible(key, i, "friction cannot drive the wheel"));
            }
            notes.push(format!(
                "{key}: {:.2e} ± {:.2e} is zero within its std; written as 0",
                theta[i], s.std[i]
            ));
            theta[i] = 0.0;
        }
    }
    if theta[wheel_param(L, ETA)] >= 1.0 || theta[wheel_param(R, ETA)] >= 1.0 {
        let i = if theta[wheel_param(L, ETA)] >= 1.0 {
            wheel_param(L, ETA)
        } else {
            wheel_param(R, ETA)
        };
        return Err(impossible(
            "gear_loss_fraction",
            i,
            "a drive cannot lose all its torque",
        ));
    }
    Ok(theta)
}

/// The calibrated config: `nominal` with the identified values `theta` (their stds from `s`;
/// `free`: fitted, not kept), and every value as an [`Estimate`].
pub(super) fn calibrated_config(
    nominal: &RobotConfig,
    f: &Fixed,
    s: &Solution,
    theta: &[f64; NP],
    free: &[bool; NP],
    notes: &mut Vec<String>,
) -> Result<(RobotConfig, Vec<Estimate>), CalibrateError> {
    let p = &nominal.robot;
    let mut cfg = nominal.clone();
    let mut est = Vec::new();
    let mut push = |key: &'static str, nominal: f64, value: f64, std: f64, kept: bool| {
        est.push(Estimate {
            key,
            nominal,
            value: round6(value),
            std,
            kept,
        });
        round6(value)
    };
    for j in [L, R] {
        let sign = if j == L { 1.0 } else { -1.0 };
        let kt_j = f.kt[j] * (1.0 + sign * theta[E]);
        let kt_std = if free[E] { f.kt[j] * s.std[E] } else { 0.0 };
        let off_ma = theta[wheel_param(j, OFF)] / kt_j * 1e3;
        let off_std = s.std[wheel_param(j, OFF)] / kt_j * 1e3;
        let eta_kept = !free[wheel_param(j, ETA)];
        let keys: [&'static str; 6] = if j == L {
            [
                "left.torque_constant_nm_per_a",
                "left.current_offset_ma",
                "left.inertia_kg_m2",
                "left.coulomb_nm",
                "left.viscous_nm_s",
                "left.gear_loss_fraction",
            ]
        } else {
            [
                "right.torque_constant_nm_per_a",
                "right.current_offset_ma",
                "right.inertia_kg_m2",
                "right.coulomb_nm",
                "right.viscous_nm_s",
                "right.gear_loss_fraction",
            ]
        };
        let w = if j == L {
            &mut cfg.left
        } else {
            &mut cfg.right
        };
        w.torque_constant_nm_per_a =
            push(keys[0], w.torque_constant_nm_per_a, kt_j, kt_std, !free[E]);
        w.current_offset_ma = push(keys[1], w.current_offset_ma, off_ma, off_std, false);
        for (key, field, what) in [
            (keys[2], &mut w.inertia_kg_m2, JW),
            (keys[3], &mut w.coulomb_nm, FC),
            (keys[4], &mut w.viscous_nm_s, BV),
        ] {
            let i = wheel_param(j, what);
            *field = push(key, *field, theta[i], s.std[i], false);
        }
        w.gear_loss_fraction = push(
            keys[5],
            w.gear_loss_fraction,
            theta[wheel_param(j, ETA)],
            if eta_kept {
                0.0
            } else {
                s.std[wheel_param(j, ETA)]
            },
            eta_kept,
        );
    }
    cfg.robot.yaw_inertia_kg_m2 = push(
        "robot.yaw_inertia_kg_m2",
        p.yaw_inertia_kg_m2,
        theta[JYAW],
        s.std[JYAW],
        false,
    );
    // What is left of the torque ratio's uncertainty goes into `std_m`. The written ratio under
    // load is (1 + e)(1 − η_L)/((1 − e)(1 − η_R)) ≈ 1 + 2e − η_L + η_R; its std is taken with the
    // terms as if independent. The fit's own combined std (`ratio_half_std`) is smaller, since e
    // and the losses are correlated, but it holds for the fit's values only, not once a loss
    // below zero is written as 0 (on the kt robot: 0.08 % where the written ratio was 0.46 %
    // off).
    if free[E] {
        let eta_std = |j: usize| {
            let i = wheel_param(j, ETA);
            if free[i] {
                s.std[i]
            } else {
                0.0
            }
        };
        let ratio_std =
            round6(((2.0 * s.std[E]).powi(2) + eta_std(L).powi(2) + eta_std(R).powi(2)).sqrt());
        notes.push(format!(
            "estimator.torque_ratio_std = {ratio_std} (the std of the torque ratio under load \
             as written; it was {}): std_m carries it",
            nominal.estimator.torque_ratio_std
        ));
        cfg.estimator.torque_ratio_std = ratio_std;
    }
    if let Err((key, problem)) = cfg.validate() {
        return Err(CalibrateError::Invalid { key, problem });
    }
    Ok((cfg, est))
}

/// Round to 6 significant digits (the std is always far larger than that).
pub(super) fn round6(x: f64) -> f64 {
    format!("{x:.5e}").parse().unwrap_or(x)
}
