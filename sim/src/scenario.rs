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
//! **Sets.** `Tuning` scenarios are for developing and tuning estimators; `HeldOut` ones are
//! scored by the accuracy benchmark and nobody tunes on them (each has a `Tuning` sibling of
//! the same kind with other geometry); `Calibration` runs are free motion for identifying a
//! robot. Seeds: tune on [`TUNING_SEEDS`]; the benchmark scores [`HELD_OUT_SEEDS`].

use std::ops::RangeInclusive;

use super::plant::{
    Caster, ContactParams, FloorNoise, Imperfections, ObjectSpec, RobotParams, Stiction,
    WheelImperfections,
};

/// Seeds for tuning (noise, jitter, losses and floor fields are drawn from the seed).
pub const TUNING_SEEDS: RangeInclusive<u64> = 1..=99;
/// Seeds the accuracy benchmark scores the held-out scenarios with; nobody tunes on them.
pub const HELD_OUT_SEEDS: [u64; 3] = [101, 102, 103];

/// One keyframe of the body twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// Time, s since the start.
    pub t_s: f64,
    /// Forward speed, m/s.
    pub v_m_s: f64,
    /// Yaw rate, rad/s (CCW positive).
    pub omega_rad_s: f64,
}

/// A smooth motion profile through keyframes (held constant after the last one).
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    keys: Vec<Key>,
}

impl Profile {
    /// Keyframes `(t_s, v_m_s, omega_rad_s)`, in increasing time.
    pub fn new(keys: &[(f64, f64, f64)]) -> Self {
        Self {
            keys: keys
                .iter()
                .map(|&(t_s, v_m_s, omega_rad_s)| Key {
                    t_s,
                    v_m_s,
                    omega_rad_s,
                })
                .collect(),
        }
    }

    /// Reference `(v, ω, v̇, ω̇)` at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64, f64, f64) {
        let (Some(first), Some(last)) = (self.keys.first(), self.keys.last()) else {
            return (0.0, 0.0, 0.0, 0.0);
        };
        if t_s <= first.t_s {
            return (first.v_m_s, first.omega_rad_s, 0.0, 0.0);
        }
        if t_s >= last.t_s {
            return (last.v_m_s, last.omega_rad_s, 0.0, 0.0);
        }
        let i = self.keys.partition_point(|k| k.t_s <= t_s) - 1;
        let (a, b) = (self.keys[i], self.keys[i + 1]);
        let span = b.t_s - a.t_s;
        let s = (t_s - a.t_s) / span;
        let h = s * s * (3.0 - 2.0 * s);
        let dh = 6.0 * s * (1.0 - s) / span;
        (
            a.v_m_s + (b.v_m_s - a.v_m_s) * h,
            a.omega_rad_s + (b.omega_rad_s - a.omega_rad_s) * h,
            (b.v_m_s - a.v_m_s) * dh,
            (b.omega_rad_s - a.omega_rad_s) * dh,
        )
    }

    /// Nominal pose `(x, y, heading)` at `t_s`, integrated from the origin at rest.
    pub fn pose_at(&self, t_s: f64) -> (f64, f64, f64) {
        let dt = 1e-4;
        let n = (t_s / dt).round() as u64;
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..n {
            let (v, w, _, _) = self.at((k as f64 + 0.5) * dt);
            let mid = h + 0.5 * w * dt;
            x += v * mid.cos() * dt;
            y += v * mid.sin() * dt;
            h += w * dt;
        }
        (x, y, h)
    }
}

/// A box of a scenario, before placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPlan {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Floor friction coefficient.
    pub floor_mu: f64,
    /// Where the centre line of the box's rear face meets the bumper, from the left wheel, m:
    /// the true contact point of a square box pushed straight.
    pub from_left_m: f64,
    /// Half-depth `a`: the centre is this far ahead of the face that meets the bumper, m.
    pub depth_m: f64,
    /// Width of that face, m.
    pub width_m: f64,
    /// Yaw inertia about the centre, kg·m² (`None`: a uniform box).
    pub yaw_inertia_kg_m2: Option<f64>,
    /// Heading relative to the robot's at contact, rad (0: square to the bumper; otherwise it
    /// touches with a corner first and turns).
    pub yaw_offset_rad: f64,
    /// Time at which the nominal path's bumper reaches it, s.
    pub contact_t_s: f64,
    /// Lifted away (explicit release) at this time, s.
    pub lift_t_s: Option<f64>,
}

/// Imperfections of the serial stream.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamNoise {
    /// Sample period, µs.
    pub period_us: u32,
    /// Timestamp jitter around the schedule, ± µs (uniform).
    pub jitter_us: i64,
    /// Probability that a period starts a run of lost samples.
    pub drop_prob: f64,
    /// Longest run of lost samples.
    pub drop_burst_max: u32,
    /// Probability that a sample line is corrupted (bad checksum or truncated).
    pub corrupt_prob: f64,
    /// A `dbg:` text line every this many samples (0 = never).
    pub text_every: u64,
    /// Measured-current noise, 1σ, mA.
    pub current_noise_ma: f64,
    /// First sequence number.
    pub seq_start: u32,
    /// First timestamp, µs; `None` draws one from the seed.
    pub t_us_start: Option<u32>,
    /// Encoder counts at the start `(left, right)`; `None` draws small values from the seed.
    pub enc_start: Option<(i32, i32)>,
}

impl Default for StreamNoise {
    fn default() -> Self {
        Self {
            period_us: 1000,
            jitter_us: 20,
            drop_prob: 0.001,
            drop_burst_max: 3,
            corrupt_prob: 0.0,
            text_every: 2000,
            current_noise_ma: 5.0,
            seq_start: 0,
            t_us_start: None,
            enc_start: None,
        }
    }
}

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

/// A complete scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Its name, one of [`REGISTRY`]'s.
    pub name: &'static str,
    /// Length, s.
    pub duration_s: f64,
    /// Motion reference.
    pub profile: Profile,
    /// Boxes to push.
    pub objects: Vec<ObjectPlan>,
    /// The robot's name ([`Robot::name`]).
    pub robot: &'static str,
    /// The true robot (its config's parameters with [`Scenario::realism`]'s scales).
    pub truth: RobotParams,
    /// The robot as the estimator's config describes it.
    pub nominal: RobotParams,
    /// How the true robot differs from its config.
    pub realism: Realism,
    /// Bumper and floor contact constants (the bumper friction knob is here).
    pub contact: ContactParams,
    /// Stream imperfections.
    pub stream: StreamNoise,
    /// Physics substeps per sample.
    pub substeps: u32,
}

/// Which use a scenario is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioSet {
    /// Estimator developers may tune on it.
    Tuning,
    /// Scored by the accuracy benchmark; nobody tunes on it.
    HeldOut,
    /// A free-motion run for identifying a robot (`cpe-estimator calibrate`).
    Calibration,
}

/// What a scenario exercises (a held-out scenario's tuning siblings are of the same kind).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioKind {
    /// Straight pushes.
    Straight,
    /// Pushes along a constant arc.
    Arc,
    /// Pushes through an S-curve.
    SCurve,
    /// A contact that slides along the bumper.
    Slide,
    /// A box that touches with a corner and turns flush.
    Turning,
    /// Torque constants off (pushes).
    TorqueConstant,
    /// The field robot pushing straight.
    FieldStraight,
    /// The field robot pushing on curves.
    FieldCurve,
    /// No object at all.
    FreeMotion,
    /// Several contacts and manoeuvres in one run.
    Mixed,
    /// A calibration run (free motion).
    Calibration,
    /// A calibration push: a box placed at the bumper's centre, pushed straight (the run that
    /// shows the torque-constant ratio, which free motion barely sees).
    CentredPush,
}

/// The usual box: 3 kg on μ = 0.4, half-depth 0.1 m, 0.2 m wide, square to the bumper.
fn object(from_left_m: f64, contact_t_s: f64) -> ObjectPlan {
    ObjectPlan {
        mass_kg: 3.0,
        floor_mu: 0.4,
        from_left_m,
        depth_m: 0.1,
        width_m: 0.2,
        yaw_inertia_kg_m2: None,
        yaw_offset_rad: 0.0,
        contact_t_s,
        lift_t_s: None,
    }
}

/// A box of `mass_kg` on `floor_mu`, half-depth `depth_m`, `width_m` wide.
fn boxed(
    from_left_m: f64,
    contact_t_s: f64,
    mass_kg: f64,
    floor_mu: f64,
    depth_m: f64,
    width_m: f64,
) -> ObjectPlan {
    ObjectPlan {
        mass_kg,
        floor_mu,
        depth_m,
        width_m,
        ..object(from_left_m, contact_t_s)
    }
}

/// Start, ramp to `v`, push from `contact_t` until `stop_t`, stop, back off, rest: a straight run.
fn straight_profile(v: f64, stop_t: f64) -> Profile {
    Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (stop_t, v, 0.0),
        (stop_t + 1.0, 0.0, 0.0),
        (stop_t + 1.3, 0.0, 0.0),
        (stop_t + 2.0, -0.1, 0.0),
        (stop_t + 2.8, 0.0, 0.0),
    ])
}

/// Speed `v` straight, then an arc of signed radius `radius_m` (positive turns left) from 3.5 s
/// to 12 s, stop, back off: 16 s.
pub fn arc_profile(v: f64, radius_m: f64) -> Profile {
    let w = v / radius_m;
    Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (2.5, v, 0.0),
        (3.5, v, w),
        (12.0, v, w),
        (13.0, 0.0, 0.0),
        (13.3, 0.0, 0.0),
        (14.0, -0.1, 0.0),
        (14.8, 0.0, 0.0),
    ])
}

/// Straight to 4 s, a left arc of radius `radius_m` (5–8 s), a right one (9.5–12.5 s),
/// straight, stop, back off: 18 s.
fn s_curve_profile(v: f64, radius_m: f64) -> Profile {
    let w = v / radius_m;
    Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (4.0, v, 0.0),
        (5.0, v, w),
        (8.0, v, w),
        (9.5, v, -w),
        (12.5, v, -w),
        (13.5, v, 0.0),
        (14.0, v, 0.0),
        (15.0, 0.0, 0.0),
        (15.3, 0.0, 0.0),
        (16.0, -0.1, 0.0),
        (16.8, 0.0, 0.0),
    ])
}

/// One registered scenario.
#[derive(Debug, Clone, Copy)]
pub struct ScenarioEntry {
    /// Its name, as `--scenario` takes it.
    pub name: &'static str,
    /// What it is for, one line (`cpe-bridge sim --list` prints it).
    pub about: &'static str,
    /// Who may use it for what.
    pub set: ScenarioSet,
    /// What it exercises.
    pub kind: ScenarioKind,
    /// Its robot ([`Robot::name`]).
    pub robot: &'static str,
    /// The calibration run of the same true robot (`None` for calibration runs themselves and
    /// for runs without a contact).
    pub calibration: Option<&'static str>,
    /// Builds it; the argument is [`ScenarioEntry::name`].
    pub build: fn(&'static str) -> Scenario,
}

use ScenarioKind as K;
use ScenarioSet::{Calibration, HeldOut, Tuning};

/// Every scenario, in a stable order: the one list of names.
pub const REGISTRY: &[ScenarioEntry] = &[
    // ---- Tuning: the original scenarios (their purposes kept) and siblings of the held-out ones.
    ScenarioEntry {
        name: "straight_center",
        about: "control: the ideal robot pushes a 3 kg box straight at the bumper centre (from_left 0.1875 m)",
        set: Tuning,
        kind: K::Straight,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: |n| straight(n, 0.1875).with_robot(Robot::ideal()),
    },
    ScenarioEntry {
        name: "straight_left",
        about: "straight push near the left wheel (from_left 0.08 m), worn robot",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| straight(n, 0.08).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "straight_right",
        about: "straight push near the right wheel (from_left 0.30 m), worn robot",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| straight(n, 0.30).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "straight_paper",
        about: "control: the paper's loaded case, from_left 0.215 m (0.16 m from the right wheel), ideal robot",
        set: Tuning,
        kind: K::Straight,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: |n| straight(n, 0.215).with_robot(Robot::ideal()),
    },
    ScenarioEntry {
        name: "heavy",
        about: "a 12 kg box (half-depth 0.2 m) on mu 0.5 (59 N) at 0.15 m, 0.25 m/s, worn robot",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: heavy,
    },
    ScenarioEntry {
        name: "arc_1m",
        about: "control: the ideal robot pushes a shallow box (half-depth 0.05 m) on a left arc of radius 1 m at 0.16 m",
        set: Tuning,
        kind: K::Arc,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: |n| {
            let b = ObjectPlan {
                depth_m: 0.05,
                ..object(0.16, 5.0)
            };
            arc(n, 0.25, 1.0, b).with_robot(Robot::ideal())
        },
    },
    ScenarioEntry {
        name: "arc_2m",
        about: "push on a right arc of radius 2 m at 0.24 m, box half-depth 0.15 m, worn robot",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            let b = ObjectPlan {
                depth_m: 0.15,
                ..object(0.24, 5.0)
            };
            arc(n, 0.25, -2.0, b).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "arc_1m5_box15",
        about: "a 5 kg box (half-depth 0.15 m, mu 0.3) on a left arc of radius 1.5 m at 0.12 m, worn robot",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.25, 1.5, boxed(0.12, 5.0, 5.0, 0.3, 0.15, 0.2)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "arc_2m5_box30",
        about: "a deep box (half-depth 0.3 m, 0.3 m wide) on a right arc of radius 2.5 m at 0.25 m, worn robot",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.3, -2.5, boxed(0.25, 5.0, 3.0, 0.4, 0.3, 0.3)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "arc_1m8_box28",
        about: "a deep 4.5 kg box (half-depth 0.28 m, 0.3 m wide, mu 0.35) met left of centre on a right arc of radius 1.8 m at 0.14 m, worn robot, a lossy link",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            arc(n, 0.22, -1.8, boxed(0.14, 5.0, 4.5, 0.35, 0.28, 0.3))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "arc_1m8_box30_fast",
        about: "a deep 3 kg box (half-depth 0.3 m, 0.3 m wide, mu 0.4) met at 0.12 m on a right arc of radius 1.8 m at 0.28 m/s, worn robot: its loaded corner near the bumper's friction limit",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.28, -1.8, boxed(0.12, 5.0, 3.0, 0.4, 0.3, 0.3)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "arc_1m4_box10",
        about: "a 3.5 kg box (half-depth 0.1 m, 0.22 m wide) on a left arc of radius 1.4 m at 0.22 m, 0.22 m/s, worn robot, a lossy link",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            arc(n, 0.22, 1.4, boxed(0.22, 5.0, 3.5, 0.4, 0.1, 0.22))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "s_curve",
        about: "push through a left then right R 1.5 m S-curve at 0.20 m, box half-depth 0.1 m, worn robot",
        set: Tuning,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| s_curve(n, 0.25, 1.5, object(0.2, 3.5)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "s_curve_2m_box20",
        about: "an R 2 m S-curve with a box of half-depth 0.2 m (0.24 m wide, 4 kg) at 0.14 m, worn robot",
        set: Tuning,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            s_curve(n, 0.3, 2.0, boxed(0.14, 3.5, 4.0, 0.4, 0.2, 0.24)).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "slide_1m",
        about: "a box (half-depth 0.13 m) on a right R 1 m arc slides along a plastic bumper (mu 0.25) at about 20 mm/s towards the left wheel",
        set: Tuning,
        kind: K::Slide,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| slide(n, -1.0, boxed(0.27, 5.0, 3.0, 0.4, 0.13, 0.2)),
    },
    ScenarioEntry {
        name: "tilted_box",
        about: "a box turned 20 degrees touches with a corner, turns flush and slides along the bumper (Mason), then is pushed straight",
        set: Tuning,
        kind: K::Turning,
        robot: "worn",
        calibration: Some("calibration"),
        build: tilted_box,
    },
    ScenarioEntry {
        name: "free_motion",
        about: "control: no object, ideal robot: hard accelerations, turns, spinning in place, reversing",
        set: Tuning,
        kind: K::FreeMotion,
        robot: "ideal",
        calibration: None,
        build: free_motion,
    },
    ScenarioEntry {
        name: "two_objects",
        about: "a box at 0.10 m lifted away at 8 s, then a 4 kg box at 0.28 m from 11 s, worn robot",
        set: Tuning,
        kind: K::Mixed,
        robot: "worn",
        calibration: Some("calibration"),
        build: two_objects,
    },
    ScenarioEntry {
        name: "coarse_encoder",
        about: "control: 1024 counts/rev and 30 mA current noise (the config says so), push at 0.25 m",
        set: Tuning,
        kind: K::Straight,
        robot: "coarse",
        calibration: Some("coarse_calibration"),
        build: coarse_encoder,
    },
    ScenarioEntry {
        name: "mismatch",
        about: "the worn robot (friction and inertias 15-30 % off its config): S-wiggle, then a push at 0.12 m",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: mismatch,
    },
    ScenarioEntry {
        name: "wrap",
        about: "control: seq, t_us and both encoders wrap mid-push, push at 0.22 m, ideal robot",
        set: Tuning,
        kind: K::Straight,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: wrap,
    },
    ScenarioEntry {
        name: "demo",
        about: "33 s: S-turns, a push at 0.14 m into an R 1.5 m arc, a spin, a 5 kg push at 0.27 m, worn robot",
        set: Tuning,
        kind: K::Mixed,
        robot: "worn",
        calibration: Some("calibration"),
        build: demo,
    },
    ScenarioEntry {
        name: "realistic",
        about: "the field robot (every knob on): a left turn, a push at 0.13 m into a right R 1.5 m arc",
        set: Tuning,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: realistic,
    },
    ScenarioEntry {
        name: "field_arc_tuning",
        about: "the field robot meets a box (half-depth 0.1 m, 3.5 kg) on a right arc of radius 1.7 m at 0.16 m: the contact begins on the arc",
        set: Tuning,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            arc(n, 0.25, -1.7, boxed(0.16, 5.0, 3.5, 0.4, 0.1, 0.24))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_left_arc_tuning",
        about: "the field robot meets a box (half-depth 0.15 m, 3.2 kg) on a left arc of radius 1.5 m at 0.19 m: the contact begins on the arc",
        set: Tuning,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            arc(n, 0.25, 1.5, boxed(0.19, 5.0, 3.2, 0.4, 0.15, 0.22))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_straight_tuning",
        about: "the field robot pushes a 3 kg box (half-depth 0.08 m) straight at 0.27 m, 0.25 m/s",
        set: Tuning,
        kind: K::FieldStraight,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            straight_with(n, 0.25, 12.0, boxed(0.27, 4.0, 3.0, 0.4, 0.08, 0.2))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "kt_push_tuning",
        about: "torque constants +4.5 % / -3.5 %: a 3 kg box pushed straight at 0.24 m",
        set: Tuning,
        kind: K::TorqueConstant,
        robot: "kt",
        calibration: Some("kt_calibration"),
        build: |n| straight_with(n, 0.25, 12.0, object(0.24, 4.0)).with_robot(Robot::kt()),
    },
    // ---- Held out: scored by the accuracy benchmark, never tuned on.
    ScenarioEntry {
        name: "push_left_light",
        about: "held out: a 2 kg box (mu 0.5, half-depth 0.08 m) pushed straight at 0.06 m, 0.25 m/s, worn robot",
        set: HeldOut,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            straight_with(n, 0.25, 12.5, boxed(0.06, 4.5, 2.0, 0.5, 0.08, 0.16))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "push_right_6kg",
        about: "held out: a 6 kg box (mu 0.35, half-depth 0.2 m) pushed straight at 0.32 m, 0.3 m/s, worn robot",
        set: HeldOut,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            straight_with(n, 0.3, 12.0, boxed(0.32, 4.0, 6.0, 0.35, 0.2, 0.24))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "push_offcentre_fast",
        about: "held out: a 4 kg box (mu 0.45, half-depth 0.15 m) pushed straight at 0.245 m, 0.4 m/s, worn robot",
        set: HeldOut,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            straight_with(n, 0.4, 11.0, boxed(0.245, 4.0, 4.0, 0.45, 0.15, 0.2))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "arc_1m2_box10",
        about: "held out: a 3 kg box (half-depth 0.1 m) on a left arc of radius 1.2 m at 0.20 m, worn robot",
        set: HeldOut,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.25, 1.2, object(0.20, 5.0)).with_robot(Robot::worn()).lossy(),
    },
    ScenarioEntry {
        name: "arc_2m_box30",
        about: "held out: a deep 4 kg box (half-depth 0.3 m, 0.3 m wide, mu 0.35) on a right arc of radius 2 m at 0.16 m, worn robot",
        set: HeldOut,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            arc(n, 0.25, -2.0, boxed(0.16, 5.0, 4.0, 0.35, 0.3, 0.3))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "arc_3m_box20_wrap",
        about: "held out: a box (half-depth 0.2 m) on a left arc of radius 3 m at 0.24 m while seq, t_us and both encoders wrap, worn robot",
        set: HeldOut,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: arc_3m_wrap,
    },
    ScenarioEntry {
        name: "s_curve_1m8_box25",
        about: "held out: an R 1.8 m S-curve with a 3.5 kg box of half-depth 0.25 m (0.3 m wide) at 0.17 m, worn robot",
        set: HeldOut,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            s_curve(n, 0.25, 1.8, boxed(0.17, 3.5, 3.5, 0.4, 0.25, 0.3)).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "s_curve_1m2_box05",
        about: "held out: an R 1.2 m S-curve with a shallow 2.5 kg box (half-depth 0.05 m) at 0.23 m, worn robot",
        set: HeldOut,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            s_curve(n, 0.25, 1.2, boxed(0.23, 3.5, 2.5, 0.4, 0.05, 0.2)).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "slide_1m2",
        about: "held out: a box (half-depth 0.2 m) on a left R 1.2 m arc slides along a plastic bumper (mu 0.25) at about 20 mm/s towards the right wheel",
        set: HeldOut,
        kind: K::Slide,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| slide(n, 1.2, boxed(0.10, 5.0, 3.0, 0.4, 0.2, 0.2)),
    },
    ScenarioEntry {
        name: "kt_push",
        about: "held out: torque constants +4.5 % / -3.5 %: a 5 kg box pushed straight at 0.16 m, 0.3 m/s",
        set: HeldOut,
        kind: K::TorqueConstant,
        robot: "kt",
        calibration: Some("kt_calibration"),
        build: |n| {
            straight_with(n, 0.3, 12.0, boxed(0.16, 4.0, 5.0, 0.4, 0.12, 0.2))
                .with_robot(Robot::kt())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_straight",
        about: "held out: the field robot pushes a 4 kg box (half-depth 0.12 m) straight at 0.12 m, 0.3 m/s",
        set: HeldOut,
        kind: K::FieldStraight,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            straight_with(n, 0.3, 12.0, boxed(0.12, 4.0, 4.0, 0.4, 0.12, 0.2))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_curve",
        about: "held out: the field robot pushes a box (half-depth 0.12 m) on a left arc of radius 1.3 m at 0.22 m",
        set: HeldOut,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            arc(n, 0.25, 1.3, boxed(0.22, 5.0, 3.0, 0.4, 0.12, 0.2))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "free_roam",
        about: "held out: no object, worn robot: sprints, stops, turns and spins unlike free_motion's",
        set: HeldOut,
        kind: K::FreeMotion,
        robot: "worn",
        calibration: None,
        build: free_roam,
    },
    // ---- Calibration runs: free motion of each robot that pushes.
    ScenarioEntry {
        name: "calibration",
        about: "calibration run of the worn robot: speeds both ways, accelerations, turns in place both ways, arcs",
        set: Calibration,
        kind: K::Calibration,
        robot: "worn",
        calibration: None,
        build: |n| calibration_run(n, Robot::worn(), true),
    },
    ScenarioEntry {
        name: "calibration_straight",
        about: "the worn robot driving straight only (speeds both ways, accelerations): it must not excite the yaw inertia",
        set: Calibration,
        kind: K::Calibration,
        robot: "worn",
        calibration: None,
        build: |n| calibration_run(n, Robot::worn(), false),
    },
    ScenarioEntry {
        name: "field_calibration",
        about: "calibration run of the field robot (the same true robot and knobs as field_*)",
        set: Calibration,
        kind: K::Calibration,
        robot: "field",
        calibration: None,
        build: |n| calibration_run(n, Robot::field(), true),
    },
    ScenarioEntry {
        name: "kt_calibration",
        about: "calibration run of the robot with torque constants +4.5 % / -3.5 %",
        set: Calibration,
        kind: K::Calibration,
        robot: "kt",
        calibration: None,
        build: |n| calibration_run(n, Robot::kt(), true),
    },
    ScenarioEntry {
        name: "ideal_calibration",
        about: "calibration run of the ideal robot (truth = config): what calibrate must leave alone",
        set: Calibration,
        kind: K::Calibration,
        robot: "ideal",
        calibration: None,
        build: |n| calibration_run(n, Robot::ideal(), true),
    },
    ScenarioEntry {
        name: "coarse_calibration",
        about: "calibration run of the ideal robot with 1024-count encoders and 30 mA current noise",
        set: Calibration,
        kind: K::Calibration,
        robot: "coarse",
        calibration: None,
        build: |n| {
            let mut s = calibration_run(n, Robot::coarse(), true);
            s.stream.current_noise_ma = 30.0;
            s
        },
    },
    // ---- Centred pushes: each calibration run's robot pushing a box placed at the bumper's
    // centre, straight (`<calibration run>_push`, see `Scenario::centred_push_of`).
    ScenarioEntry {
        name: "calibration_push",
        about: "the worn robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "worn",
        calibration: None,
        build: |n| centred_push(n, Robot::worn()),
    },
    ScenarioEntry {
        name: "field_calibration_push",
        about: "the field robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "field",
        calibration: None,
        build: |n| centred_push(n, Robot::field()),
    },
    ScenarioEntry {
        name: "kt_calibration_push",
        about: "the torque-constant robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "kt",
        calibration: None,
        build: |n| centred_push(n, Robot::kt()),
    },
    ScenarioEntry {
        name: "ideal_calibration_push",
        about: "the ideal robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "ideal",
        calibration: None,
        build: |n| centred_push(n, Robot::ideal()),
    },
    ScenarioEntry {
        name: "coarse_calibration_push",
        about: "the coarse-encoder robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "coarse",
        calibration: None,
        build: |n| {
            let mut s = centred_push(n, Robot::coarse());
            s.stream.current_noise_ma = 30.0;
            s
        },
    },
];

/// Start, ramp to 0.3 m/s, push the box from 4 s, stop at 12 s, back off: 16 s (ideal robot).
fn straight(name: &'static str, from_left_m: f64) -> Scenario {
    straight_with(name, 0.3, 12.0, object(from_left_m, 4.0))
}

/// A straight push of `plan` at `v_m_s` until `stop_t_s`, then stop and back off (ideal robot).
fn straight_with(name: &'static str, v_m_s: f64, stop_t_s: f64, plan: ObjectPlan) -> Scenario {
    Scenario::base(
        name,
        stop_t_s + 4.0,
        straight_profile(v_m_s, stop_t_s),
        vec![plan],
    )
}

/// A push of `plan` on an arc of signed radius `radius_m` (positive turns left, CCW) at
/// `v_m_s` (ideal robot).
fn arc(name: &'static str, v_m_s: f64, radius_m: f64, plan: ObjectPlan) -> Scenario {
    Scenario::base(name, 16.0, arc_profile(v_m_s, radius_m), vec![plan])
}

/// A push of `plan` through an S-curve of radius `radius_m` at `v_m_s` (ideal robot).
fn s_curve(name: &'static str, v_m_s: f64, radius_m: f64, plan: ObjectPlan) -> Scenario {
    let mut s = Scenario::base(name, 18.0, s_curve_profile(v_m_s, radius_m), vec![plan]);
    s.stream.corrupt_prob = 0.0005;
    s
}

/// The worn robot pushes `plan` on an arc of signed radius `radius_m` with a plastic bumper
/// (μ 0.25): the box's floor friction needs more tangential force than the bumper can hold, so
/// it slides outwards along the bumper.
fn slide(name: &'static str, radius_m: f64, plan: ObjectPlan) -> Scenario {
    let mut s = arc(name, 0.25, radius_m, plan)
        .with_robot(Robot::worn())
        .lossy();
    s.contact.bumper_friction = 0.25;
    s
}

fn tilted_box(name: &'static str) -> Scenario {
    let plan = ObjectPlan {
        yaw_offset_rad: 0.35,
        ..boxed(0.19, 4.0, 3.0, 0.4, 0.12, 0.24)
    };
    straight_with(name, 0.25, 12.0, plan).with_robot(Robot::worn())
}

fn heavy(name: &'static str) -> Scenario {
    straight_with(name, 0.25, 12.0, boxed(0.15, 4.0, 12.0, 0.5, 0.2, 0.3)).with_robot(Robot::worn())
}

fn free_motion(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        15.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.0, 0.6, 0.0),
            (2.0, 0.6, 0.0),
            (2.5, 0.5, 1.5),
            (3.5, 0.5, 1.5),
            (4.0, 0.5, -1.5),
            (5.0, 0.5, -1.5),
            (5.5, 0.0, 0.0),
            (6.0, 0.0, 0.0),
            (6.5, 0.0, 2.0),
            (7.5, 0.0, 2.0),
            (8.0, 0.0, 0.0),
            (8.5, -0.4, 0.0),
            (9.5, -0.4, 0.5),
            (10.0, 0.0, 0.0),
            (10.5, 0.7, 0.0),
            (11.5, 0.7, 0.0),
            (12.0, 0.0, 0.0),
            (12.5, 0.3, -1.0),
            (13.5, 0.0, 0.0),
        ]),
        vec![],
    )
}

fn free_roam(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        16.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.2, 0.8, 0.0),
            (2.5, 0.8, 0.0),
            (3.0, 0.8, -1.0),
            (4.0, 0.8, -1.0),
            (4.6, 0.2, 0.8),
            (5.6, 0.2, 0.8),
            (6.0, 0.0, 0.0),
            (6.4, 0.0, -2.5),
            (7.6, 0.0, -2.5),
            (8.0, 0.0, 0.0),
            (8.3, 0.0, 0.0),
            (9.0, -0.5, 0.0),
            (9.8, -0.5, -0.6),
            (10.4, 0.0, 0.0),
            (11.0, 0.5, 0.4),
            (12.5, 0.5, 0.4),
            (13.0, 0.0, 0.0),
            (13.4, 0.0, 1.2),
            (14.2, 0.0, 0.0),
        ]),
        vec![],
    )
    .with_robot(Robot::worn())
    .lossy()
}

fn two_objects(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        20.0,
        straight_profile(0.3, 16.0),
        vec![
            ObjectPlan {
                lift_t_s: Some(8.0),
                width_m: 0.16,
                ..object(0.10, 4.0)
            },
            boxed(0.28, 11.0, 4.0, 0.35, 0.1, 0.2),
        ],
    )
    .with_robot(Robot::worn())
}

fn coarse_encoder(name: &'static str) -> Scenario {
    let mut s = straight(name, 0.25).with_robot(Robot::coarse()).lossy();
    s.stream.current_noise_ma = 30.0;
    s
}

fn mismatch(name: &'static str) -> Scenario {
    let v = 0.3;
    Scenario::base(
        name,
        17.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.5, v, 0.0),
            (2.0, v, 0.0),
            (2.7, v, 0.6),
            (3.4, v, -0.6),
            (4.1, v, 0.0),
            (13.0, v, 0.0),
            (14.0, 0.0, 0.0),
            (14.3, 0.0, 0.0),
            (15.0, -0.1, 0.0),
            (15.8, 0.0, 0.0),
        ]),
        vec![object(0.12, 6.0)],
    )
    .with_robot(Robot::worn())
    .lossy()
}

fn wrap(name: &'static str) -> Scenario {
    let mut s = straight(name, 0.22).with_robot(Robot::ideal()).lossy();
    s.stream.seq_start = u32::MAX - 1999; // wraps after 2 s
    s.stream.t_us_start = Some(u32::MAX - 2_999_999); // wraps at 3 s
                                                      // About 13 000 counts per metre: both wrap during the push (≈ 6 s).
    s.stream.enc_start = Some((i32::MAX - 18_000, i32::MAX - 21_000));
    s
}

fn arc_3m_wrap(name: &'static str) -> Scenario {
    let mut s = arc(name, 0.25, 3.0, boxed(0.24, 5.0, 3.0, 0.4, 0.2, 0.24))
        .with_robot(Robot::worn())
        .lossy();
    s.stream.seq_start = u32::MAX - 7999; // wraps at 8 s
    s.stream.t_us_start = Some(u32::MAX - 8_999_999); // wraps at 9 s
                                                      // ≈ 1.44 m driven by 7 s (13 000 counts/m): the encoders wrap at about 6.9 s and 7.4 s.
    s.stream.enc_start = Some((i32::MAX - 17_500, i32::MAX - 19_500));
    s
}

fn demo(name: &'static str) -> Scenario {
    let v = 0.3;
    let w = v / 1.5;
    let mut s = Scenario::base(
        name,
        33.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (2.0, v, 0.0),
            (2.5, v, 0.0),
            (3.0, v, v / 0.8),
            (4.0, v, v / 0.8),
            (4.5, v, 0.0),
            (5.0, v, -v / 0.8),
            (6.0, v, -v / 0.8),
            (6.5, v, 0.0),
            (13.0, v, 0.0),
            (14.0, v, w),
            (17.5, v, w),
            (18.5, v, 0.0),
            (19.0, v, 0.0),
            (20.0, 0.0, 0.0),
            (20.3, 0.0, 0.0),
            (21.0, -0.3, 0.0),
            (21.8, 0.0, 0.0),
            (22.0, 0.0, 0.0),
            (22.5, 0.0, 0.8),
            (23.96, 0.0, 0.8),
            (24.46, 0.0, 0.0),
            (24.6, 0.0, 0.0),
            (25.6, v, 0.0),
            (29.5, v, 0.0),
            (30.5, 0.0, 0.0),
            (30.8, 0.0, 0.0),
            (31.5, -0.15, 0.0),
            (32.3, 0.0, 0.0),
        ]),
        vec![object(0.14, 9.0), boxed(0.27, 26.5, 5.0, 0.45, 0.15, 0.2)],
    )
    .with_robot(Robot::worn());
    s.stream.corrupt_prob = 0.0003;
    s
}

/// The field robot: left turn in free motion, a straight push at 0.13 m from 4.5 s that goes
/// into a right R = 1.5 m arc while pushing, a stop on the arc, back-off (release), 18 s.
fn realistic(name: &'static str) -> Scenario {
    let v = 0.3;
    let w = -v / 1.5;
    Scenario::base(
        name,
        18.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.5, v, 0.0),
            (2.0, v, 0.0),
            (2.4, v, 0.8),
            (2.8, v, 0.8),
            (3.2, v, 0.0),
            (8.5, v, 0.0),
            (9.5, v, w),
            (13.0, v, w),
            (14.0, 0.0, 0.0),
            (14.3, 0.0, 0.0),
            (15.0, -0.1, 0.0),
            (15.8, 0.0, 0.0),
        ]),
        vec![object(0.13, 4.5)],
    )
    .with_robot(Robot::field())
    .lossy()
}

/// The calibration manoeuvre (`turns`: also turns in place and arcs): rest; forward at 0.1,
/// 0.3, 0.6 and 0.2 m/s with accelerations up to ≈ 2 m/s² and a hard brake; the same
/// backwards; turns in place at ±1, ±3 and ±0.5 rad/s with yaw accelerations up to
/// ≈ 12 rad/s²; arcs forward and backward to both sides; pivots about either standing wheel,
/// forward and back. 50 s with turns, 18 s without.
pub fn calibration_profile(turns: bool) -> Profile {
    let mut keys = vec![
        (0.0, 0.0, 0.0),
        (1.0, 0.0, 0.0),
        (2.0, 0.1, 0.0),
        (3.5, 0.1, 0.0),
        (4.0, 0.3, 0.0),
        (5.5, 0.3, 0.0),
        (5.9, 0.6, 0.0),
        (7.0, 0.6, 0.0),
        (7.3, 0.2, 0.0),
        (8.3, 0.2, 0.0),
        (8.8, 0.0, 0.0),
        (9.5, 0.0, 0.0),
        (10.5, -0.1, 0.0),
        (12.0, -0.1, 0.0),
        (12.5, -0.3, 0.0),
        (14.0, -0.3, 0.0),
        (14.4, -0.6, 0.0),
        (15.5, -0.6, 0.0),
        (15.8, -0.2, 0.0),
        (16.8, -0.2, 0.0),
        (17.3, 0.0, 0.0),
        (18.0, 0.0, 0.0),
    ];
    if turns {
        keys.extend_from_slice(&[
            (18.5, 0.0, 1.0),
            (20.0, 0.0, 1.0),
            (20.5, 0.0, 3.0),
            (21.5, 0.0, 3.0),
            (21.8, 0.0, 0.5),
            (22.8, 0.0, 0.5),
            (23.3, 0.0, 0.0),
            (24.0, 0.0, 0.0),
            (24.5, 0.0, -1.0),
            (26.0, 0.0, -1.0),
            (26.5, 0.0, -3.0),
            (27.5, 0.0, -3.0),
            (27.8, 0.0, -0.5),
            (28.8, 0.0, -0.5),
            (29.3, 0.0, 0.0),
            (30.0, 0.0, 0.0),
            (31.0, 0.4, 1.2),
            (32.5, 0.4, 1.2),
            (33.0, 0.4, -1.2),
            (34.5, 0.4, -1.2),
            (35.0, 0.0, 0.0),
            (35.5, 0.0, 0.0),
            (36.5, -0.3, 0.8),
            (38.0, -0.3, 0.8),
            (38.5, -0.3, -0.8),
            (40.0, -0.3, -0.8),
            (40.5, 0.0, 0.0),
            (41.0, 0.0, 0.0),
            // Pivots about one standing wheel, forward and back, both sides: the wheels'
            // coupling (the off-diagonal of M_w) is all the standing wheel feels.
            (41.4, 0.3, 1.6),
            (42.2, 0.3, 1.6),
            (42.5, 0.0, 0.0),
            (43.0, 0.0, 0.0),
            (43.4, 0.3, -1.6),
            (44.2, 0.3, -1.6),
            (44.5, 0.0, 0.0),
            (45.0, 0.0, 0.0),
            (45.4, -0.3, -1.6),
            (46.2, -0.3, -1.6),
            (46.5, 0.0, 0.0),
            (47.0, 0.0, 0.0),
            (47.4, -0.3, 1.6),
            (48.2, -0.3, 1.6),
            (48.5, 0.0, 0.0),
            (50.0, 0.0, 0.0),
        ]);
    }
    Profile::new(&keys)
}

/// A 5 kg box placed at the bumper's centre, pushed straight at 0.15, 0.25 and 0.35 m/s, stop,
/// back off: 20 s. The contact sits at the centre, so the two wheels' external torques are equal
/// (the `calibrate --centred-push` assumption).
fn centred_push(name: &'static str, robot: Robot) -> Scenario {
    let centre = 0.5 * robot.nominal.track_width_m;
    let profile = Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, 0.15, 0.0),
        (7.0, 0.15, 0.0),
        (7.5, 0.25, 0.0),
        (11.5, 0.25, 0.0),
        (12.0, 0.35, 0.0),
        (16.0, 0.35, 0.0),
        (17.0, 0.0, 0.0),
        (17.3, 0.0, 0.0),
        (18.0, -0.1, 0.0),
        (18.8, 0.0, 0.0),
    ]);
    Scenario::base(
        name,
        20.0,
        profile,
        vec![boxed(centre, 4.0, 5.0, 0.4, 0.12, 0.25)],
    )
    .with_robot(robot)
    .lossy()
}

fn calibration_run(name: &'static str, robot: Robot, turns: bool) -> Scenario {
    let duration_s = if turns { 50.0 } else { 18.0 };
    Scenario::base(name, duration_s, calibration_profile(turns), vec![])
        .with_robot(robot)
        .lossy()
}

impl Scenario {
    /// A scenario on the ideal robot with the default bumper and stream.
    pub(crate) fn base(
        name: &'static str,
        duration_s: f64,
        profile: Profile,
        objects: Vec<ObjectPlan>,
    ) -> Self {
        let robot = Robot::ideal();
        Self {
            name,
            duration_s,
            profile,
            objects,
            robot: robot.name,
            truth: robot.truth(),
            nominal: robot.nominal,
            realism: robot.realism,
            contact: ContactParams::default(),
            stream: StreamNoise::default(),
            substeps: 20,
        }
    }

    /// The same scenario driven by `robot`.
    pub fn with_robot(mut self, robot: Robot) -> Self {
        self.robot = robot.name;
        self.truth = robot.truth();
        self.nominal = robot.nominal;
        self.realism = robot.realism;
        self
    }

    /// The same scenario with ≈ 0.05 % of its sample lines corrupted.
    fn lossy(mut self) -> Self {
        self.stream.corrupt_prob = 0.0005;
        self
    }

    /// The centred push of the robot of calibration run `calibration` (`<calibration>_push`), if
    /// it has one.
    pub fn centred_push_of(calibration: &str) -> Option<&'static ScenarioEntry> {
        let name = format!("{calibration}_push");
        REGISTRY
            .iter()
            .find(|e| e.name == name && e.kind == ScenarioKind::CentredPush)
    }

    /// The scenario called `name`, if there is one (see [`REGISTRY`]).
    pub fn by_name(name: &str) -> Option<Self> {
        Self::entry(name).map(|e| (e.build)(e.name))
    }

    /// The registry entry called `name`.
    pub fn entry(name: &str) -> Option<&'static ScenarioEntry> {
        REGISTRY.iter().find(|e| e.name == name)
    }

    /// Lateral body coordinate `y_c = W/2 − from_left`, m.
    pub fn lateral_m(&self, plan: &ObjectPlan) -> f64 {
        0.5 * self.truth.track_width_m - plan.from_left_m
    }

    /// The boxes placed in the world, at rest: the centre line of the rear face where the
    /// nominal path's bumper point `(d, y_c)` is at each box's contact time, the centre the
    /// half-depth ahead (a box turned by its yaw offset touches with its rear-most corner).
    pub fn placed_objects(&self) -> Vec<ObjectSpec> {
        self.objects
            .iter()
            .map(|plan| {
                let (x, y, h) = self.profile.pose_at(plan.contact_t_s);
                let lateral_m = self.lateral_m(plan);
                let d = self.truth.bumper_offset_m;
                let (a, b) = (plan.depth_m, 0.5 * plan.width_m);
                let psi = plan.yaw_offset_rad;
                let ahead = d + a * psi.cos().abs() + b * psi.sin().abs();
                let (s, c) = h.sin_cos();
                ObjectSpec {
                    mass_kg: plan.mass_kg,
                    floor_mu: plan.floor_mu,
                    half_depth_m: a,
                    half_width_m: b,
                    yaw_inertia_kg_m2: plan.yaw_inertia_kg_m2.unwrap_or_else(|| {
                        ObjectSpec::uniform_box_inertia_kg_m2(plan.mass_kg, a, b)
                    }),
                    world_x_m: x + c * ahead - s * lateral_m,
                    world_y_m: y + s * ahead + c * lateral_m,
                    heading_rad: h + psi,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_builds_and_starts_from_rest() {
        let mut names = std::collections::BTreeSet::new();
        for entry in REGISTRY {
            let name = entry.name;
            assert!(names.insert(name), "{name} is registered twice");
            assert!(!entry.about.is_empty(), "{name} says what it is for");
            let s = Scenario::by_name(name).expect(name);
            assert_eq!(s.name, name);
            assert_eq!(s.robot, entry.robot, "{name}: the entry names its robot");
            assert_eq!(
                s.profile.at(0.0),
                (0.0, 0.0, 0.0, 0.0),
                "{name} starts at rest"
            );
            assert!(s.duration_s >= 8.0 && s.duration_s <= 50.0, "{name} length");
            for o in &s.objects {
                assert!(
                    o.contact_t_s >= 3.0,
                    "{name}: free motion before the first contact"
                );
                assert!(o.from_left_m > 0.0 && o.from_left_m < s.truth.track_width_m);
                assert!(
                    (0.05..=0.3).contains(&o.depth_m),
                    "{name}: box half-depth {}",
                    o.depth_m
                );
            }
            assert!(s.realism.current_read_age_s <= 0.001);
        }
        assert!(Scenario::by_name("nope").is_none());
    }

    #[test]
    fn every_pushing_robot_has_a_calibration_run_of_the_same_true_robot() {
        for entry in REGISTRY {
            let s = Scenario::by_name(entry.name).expect("builds");
            match entry.set {
                ScenarioSet::Calibration if entry.kind == ScenarioKind::CentredPush => {
                    assert_eq!(s.objects.len(), 1, "{}: one box", entry.name);
                    let centre = 0.5 * s.truth.track_width_m;
                    assert!((s.objects[0].from_left_m - centre).abs() < 1e-12);
                    assert!(entry.calibration.is_none());
                    let free = entry.name.strip_suffix("_push").expect("named <run>_push");
                    let c = Scenario::by_name(free).expect("its free-motion run");
                    assert_eq!(
                        Scenario::centred_push_of(free).map(|e| e.name),
                        Some(entry.name)
                    );
                    assert_eq!(c.truth, s.truth, "{}: same true robot", entry.name);
                    assert_eq!(c.realism, s.realism, "{}: same knobs", entry.name);
                }
                ScenarioSet::Calibration => {
                    assert!(s.objects.is_empty(), "{}: free motion", entry.name);
                    assert!(entry.calibration.is_none());
                }
                _ if s.objects.is_empty() => {}
                _ => {
                    let cal = entry.calibration.expect("a calibration run");
                    let c = Scenario::by_name(cal).expect("the calibration run exists");
                    assert_eq!(
                        Scenario::entry(cal).map(|e| e.set),
                        Some(ScenarioSet::Calibration),
                        "{cal}"
                    );
                    assert_eq!(c.robot, s.robot, "{}: {cal}", entry.name);
                    assert_eq!(c.truth, s.truth, "{}: same true robot", entry.name);
                    assert_eq!(c.nominal, s.nominal, "{}: same config", entry.name);
                    assert_eq!(c.realism, s.realism, "{}: same knobs", entry.name);
                }
            }
        }
    }

    #[test]
    fn every_held_out_scenario_has_a_tuning_sibling_with_other_geometry() {
        let held: Vec<_> = REGISTRY
            .iter()
            .filter(|e| e.set == ScenarioSet::HeldOut)
            .collect();
        assert!(held.len() >= 10, "{} held out", held.len());
        for h in held {
            let hs = Scenario::by_name(h.name).expect("builds");
            let siblings: Vec<_> = REGISTRY
                .iter()
                .filter(|e| e.set == ScenarioSet::Tuning && e.kind == h.kind)
                .collect();
            assert!(!siblings.is_empty(), "{}: no tuning sibling", h.name);
            for t in siblings {
                let ts = Scenario::by_name(t.name).expect("builds");
                assert!(
                    ts.objects != hs.objects || ts.profile != hs.profile,
                    "{} and {} are the same geometry",
                    h.name,
                    t.name
                );
            }
        }
    }

    #[test]
    fn most_scenarios_are_mismatched_and_the_controls_are_ideal() {
        let ideal: Vec<_> = REGISTRY
            .iter()
            .filter(|e| e.set != ScenarioSet::Calibration)
            .filter(|e| Scenario::by_name(e.name).is_some_and(|s| s.truth == s.nominal))
            .map(|e| e.name)
            .collect();
        let total = REGISTRY
            .iter()
            .filter(|e| e.set != ScenarioSet::Calibration)
            .count();
        assert!(
            ideal.len() * 4 < total,
            "{} of {total} ideal: {ideal:?}",
            ideal.len()
        );
        for name in ideal {
            let e = Scenario::entry(name).expect("entry");
            assert!(e.about.starts_with("control"), "{name} is a control");
            assert_eq!(e.set, ScenarioSet::Tuning, "{name}: controls are tuning");
        }
    }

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

    #[test]
    fn profile_ramps_are_smooth_and_arcs_keep_their_radius() {
        let s = Scenario::by_name("arc_1m").expect("arc_1m");
        // During the curvature ramp and the arc, the speed is constant; at the end ω = v/R.
        let (v, w, _, _) = s.profile.at(8.0);
        assert!((v / w - 1.0).abs() < 1e-12);
        // The derivative matches a finite difference.
        let t = 1.3;
        let h = 1e-6;
        let (v0, ..) = s.profile.at(t - h);
        let (v1, ..) = s.profile.at(t + h);
        let (_, _, a, _) = s.profile.at(t);
        assert!(((v1 - v0) / (2.0 * h) - a).abs() < 1e-5);
    }

    #[test]
    fn the_straight_calibration_never_turns_and_the_full_one_turns_both_ways() {
        let straight = calibration_profile(false);
        let full = calibration_profile(true);
        let (mut max_w, mut min_w) = (0.0f64, 0.0f64);
        for k in 0..50_000 {
            let t = k as f64 * 1e-3;
            assert_eq!(straight.at(t).1, 0.0);
            let (v, w, ..) = full.at(t);
            if v == 0.0 {
                max_w = max_w.max(w);
                min_w = min_w.min(w);
            }
        }
        assert!(max_w >= 3.0 && min_w <= -3.0, "turns in place both ways");
    }
}
