//! The named robots ([`Robot`]): the parameters a robot's config gives the estimator, and the
//! [`Realism`] knobs (per drive [`DriveKnobs`], its [`CurrentSensor`]) that make the true robot
//! differ from them.

use crate::plant::{Caster, FloorNoise, Imperfections, RobotParams, Stiction, WheelImperfections};

/// Per-wheel current-sensor errors: the firmware reads `gain·i + offset` (plus noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentSensor {
    /// Constant bias, mA.
    pub offset_ma: f64,
    /// Gain (1.0 is exact).
    pub gain: f64,
}

impl CurrentSensor {
    /// An exact sensor.
    pub const EXACT: Self = Self {
        offset_ma: 0.0,
        gain: 1.0,
    };
}

/// The knobs of one drive (wheel, gear, motor, current sensor). Scales are true / nominal.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveKnobs {
    /// The current sensor (offset mA, gain).
    pub sensor: CurrentSensor,
    /// True torque constant `K_t` / the config's (1.03: 3 % stronger than configured).
    pub torque_constant_scale: f64,
    /// True Coulomb friction torque / the config's.
    pub coulomb_scale: f64,
    /// True viscous friction / the config's.
    pub viscous_scale: f64,
    /// True wheel + gear + rotor inertia / the config's.
    pub inertia_scale: f64,
    /// The drive's physical extras: torque ripple (fraction of `K_t·i`) and cogging (N·m) at
    /// `cycles_per_rev`, floor rolling resistance (N·m), gear loss (fraction of `|τ_m|`), Stribeck
    /// stiction (N·m above Coulomb, decaying over rad/s).
    pub drive: WheelImperfections,
}

impl DriveKnobs {
    /// A drive exactly as configured.
    pub fn exact() -> Self {
        Self {
            sensor: CurrentSensor::EXACT,
            torque_constant_scale: 1.0,
            coulomb_scale: 1.0,
            viscous_scale: 1.0,
            inertia_scale: 1.0,
            drive: WheelImperfections::default(),
        }
    }
}

/// Every way a scenario's true robot differs from its config, one named knob each. The ideal
/// robot is [`Realism::ideal`].
///
/// | knob | unit | what it does |
/// |---|---|---|
/// | `left/right.sensor.offset_ma`, `.gain` | mA, 1 | the current reading is `gain·i + offset` (the drive regulates the true current) |
/// | `left/right.torque_constant_scale` | 1 | true `K_t` / configured |
/// | `left/right.coulomb_scale`, `.viscous_scale`, `.inertia_scale` | 1 | true wheel friction and inertia / configured |
/// | `left/right.drive.gear_loss_fraction` | 1 | friction torque `η·|τ_m|` against the motion |
/// | `left/right.drive.stiction` | N·m, rad/s | breakaway above Coulomb, `exp(−(ω/ω_s)²)` |
/// | `left/right.drive.ripple_fraction`, `.cogging_nm`, `.cycles_per_rev` | 1, N·m, 1/rev | torque ripple and cogging |
/// | `left/right.drive.rolling_nm` | N·m | floor rolling-resistance variation (needs `floor`) |
/// | `mass_scale`, `yaw_inertia_scale` | 1 | true platform mass and yaw inertia / configured |
/// | `caster` | m, N, 1 | rolling resistance at the caster, against its velocity |
/// | `current_read_age_s` | s | the current is read this long before the encoders (0–0.001) |
/// | `floor` | m, 1 | object friction ± fraction over the floor; wheel rolling noise |
#[derive(Debug, Clone, PartialEq)]
pub struct Realism {
    /// Left drive.
    pub left: DriveKnobs,
    /// Right drive.
    pub right: DriveKnobs,
    /// True platform mass / configured.
    pub mass_scale: f64,
    /// True platform yaw inertia / configured.
    pub yaw_inertia_scale: f64,
    /// A caster's rolling resistance.
    pub caster: Option<Caster>,
    /// How much older the current reading is than the encoder reading, s (the firmware samples
    /// the currents first); 0–0.001.
    pub current_read_age_s: f64,
    /// Floor irregularity. `seed` is replaced by one drawn from the simulator's seed, so each
    /// seed has its own floor.
    pub floor: Option<FloorNoise>,
}

impl Realism {
    /// The robot exactly as configured, with exact sensors.
    pub fn ideal() -> Self {
        Self {
            left: DriveKnobs::exact(),
            right: DriveKnobs::exact(),
            mass_scale: 1.0,
            yaw_inertia_scale: 1.0,
            caster: None,
            current_read_age_s: 0.0,
            floor: None,
        }
    }

    /// Whether every knob is at its ideal value.
    pub fn is_ideal(&self) -> bool {
        *self == Self::ideal()
    }

    /// The true robot of this realism on the `nominal` one.
    pub fn truth(&self, nominal: &RobotParams) -> RobotParams {
        let mut t = nominal.clone();
        t.mass_kg *= self.mass_scale;
        t.yaw_inertia_kg_m2 *= self.yaw_inertia_scale;
        for (w, k) in [(&mut t.left, &self.left), (&mut t.right, &self.right)] {
            w.torque_constant_nm_per_a *= k.torque_constant_scale;
            w.coulomb_nm *= k.coulomb_scale;
            w.viscous_nm_s *= k.viscous_scale;
            w.inertia_kg_m2 *= k.inertia_scale;
        }
        t
    }

    /// The plant's imperfections, `None` when it has none (the ideal plant).
    pub fn imperfections(&self) -> Option<Imperfections> {
        let imp = Imperfections {
            left: self.left.drive.clone(),
            right: self.right.drive.clone(),
            caster: self.caster,
            floor: self.floor.clone(),
        };
        (imp != Imperfections::default()).then_some(imp)
    }
}

/// A named robot: its config (what the estimator is told) and how the true one differs.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Its name (`ideal`, `worn`, `kt`, `field`, `coarse`).
    pub name: &'static str,
    /// The robot as its config describes it.
    pub nominal: RobotParams,
    /// How the true robot differs.
    pub realism: Realism,
}

impl Robot {
    /// The true robot.
    pub fn truth(&self) -> RobotParams {
        self.realism.truth(&self.nominal)
    }

    /// The reference robot, exactly as configured (the controls).
    pub fn ideal() -> Self {
        Self {
            name: "ideal",
            nominal: RobotParams::reference(),
            realism: Realism::ideal(),
        }
    }

    /// The ideal robot with 1024-count encoders (its config says so too).
    pub fn coarse() -> Self {
        let mut r = Self::ideal();
        r.name = "coarse";
        r.nominal.left.counts_per_rev = 1024;
        r.nominal.right.counts_per_rev = 1024;
        r
    }

    /// A robot whose friction and inertias drifted 15–30 % from its config, with small
    /// current-sensor offsets; torque constants and mass as configured.
    pub fn worn() -> Self {
        let mut k = Realism::ideal();
        k.yaw_inertia_scale = 1.25;
        k.left.inertia_scale = 1.20;
        k.right.inertia_scale = 0.85;
        k.left.coulomb_scale = 1.25;
        k.right.coulomb_scale = 0.80;
        k.left.viscous_scale = 0.80;
        k.right.viscous_scale = 1.30;
        k.left.sensor.offset_ma = 5.0;
        k.right.sensor.offset_ma = -3.0;
        Self {
            name: "worn",
            nominal: RobotParams::reference(),
            realism: k,
        }
    }

    /// Torque constants off by +4.5 % (left) and −3.5 % (right); nothing else.
    pub fn kt() -> Self {
        let mut k = Realism::ideal();
        k.left.torque_constant_scale = 1.045;
        k.right.torque_constant_scale = 0.965;
        Self {
            name: "kt",
            nominal: RobotParams::reference(),
            realism: k,
        }
    }

    /// A field robot with every knob on: friction and inertias 25–50 % off, torque constants
    /// +3 % / −4 %, current-sensor offsets and gains, gear loss, stiction, a caster, a current
    /// read 0.6 ms before the encoders, ripple, cogging and an irregular floor.
    pub fn field() -> Self {
        let drive = |ripple_phase_rad: f64,
                     detent_rad: f64,
                     gear_loss_fraction: f64,
                     stiction: Stiction| WheelImperfections {
            cycles_per_rev: 24.0,
            ripple_fraction: 0.02,
            ripple_phase_rad,
            cogging_nm: 0.01,
            detent_rad,
            rolling_nm: 0.02,
            gear_loss_fraction,
            stiction,
        };
        let knobs = |offset_ma: f64, gain: f64, scales: [f64; 4], drive| DriveKnobs {
            sensor: CurrentSensor { offset_ma, gain },
            torque_constant_scale: scales[0],
            coulomb_scale: scales[1],
            viscous_scale: scales[2],
            inertia_scale: scales[3],
            drive,
        };
        let k = Realism {
            left: knobs(
                9.0,
                1.015,
                [1.03, 1.45, 1.50, 1.35],
                drive(
                    0.9,
                    0.011,
                    0.05,
                    Stiction {
                        breakaway_nm: 0.03,
                        stribeck_speed_rad_s: 0.8,
                    },
                ),
            ),
            right: knobs(
                -6.0,
                0.988,
                [0.96, 0.70, 0.75, 1.50],
                drive(
                    2.4,
                    0.037,
                    0.07,
                    Stiction {
                        breakaway_nm: 0.025,
                        stribeck_speed_rad_s: 1.0,
                    },
                ),
            ),
            mass_scale: 1.02,
            yaw_inertia_scale: 1.40,
            caster: Some(Caster {
                x_m: -0.18,
                y_m: 0.0,
                normal_load_n: 22.0,
                rolling_coefficient: 0.035,
                smoothing_m_s: 0.01,
            }),
            current_read_age_s: 0.0006,
            floor: Some(FloorNoise {
                seed: 0,
                wheel_knot_m: 0.05,
                object_cell_m: 0.10,
                object_mu_fraction: 0.10,
            }),
        };
        Self {
            name: "field",
            nominal: RobotParams::reference(),
            realism: k,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robots_are_off_by_what_they_say() {
        let ratios = |r: &Robot| {
            let (t, n) = (r.truth(), r.nominal.clone());
            [
                t.yaw_inertia_kg_m2 / n.yaw_inertia_kg_m2,
                t.left.inertia_kg_m2 / n.left.inertia_kg_m2,
                t.right.inertia_kg_m2 / n.right.inertia_kg_m2,
                t.left.coulomb_nm / n.left.coulomb_nm,
                t.right.coulomb_nm / n.right.coulomb_nm,
                t.left.viscous_nm_s / n.left.viscous_nm_s,
                t.right.viscous_nm_s / n.right.viscous_nm_s,
            ]
        };
        for r in ratios(&Robot::worn()) {
            assert!(
                (0.15 - 1e-9..=0.30 + 1e-9).contains(&(r - 1.0).abs()),
                "{r}"
            );
        }
        for r in ratios(&Robot::field()) {
            assert!(
                (0.25 - 1e-9..=0.50 + 1e-9).contains(&(r - 1.0).abs()),
                "{r}"
            );
        }
        let kt = Robot::kt().truth();
        let n = RobotParams::reference();
        let (kl, kr) = (
            kt.left.torque_constant_nm_per_a / n.left.torque_constant_nm_per_a,
            kt.right.torque_constant_nm_per_a / n.right.torque_constant_nm_per_a,
        );
        assert!((0.03..=0.05).contains(&(kl - 1.0).abs()) && kl > 1.0);
        assert!((0.03..=0.05).contains(&(kr - 1.0).abs()) && kr < 1.0);
        assert!(Robot::ideal().realism.is_ideal());
        assert!(Robot::ideal().realism.imperfections().is_none());
        let f = Robot::field().realism;
        let imp = f.imperfections().expect("field imperfections");
        assert!(imp.caster.is_some() && imp.floor.is_some());
        assert!(imp.left.gear_loss_fraction > 0.0 && imp.right.stiction.breakaway_nm > 0.0);
        assert!(f.current_read_age_s > 0.0 && f.left.sensor.offset_ma != 0.0);
    }
}
