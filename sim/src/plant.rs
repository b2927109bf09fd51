//! The physical robot: a Newton–Euler forward simulation, independent of the estimator.
//!
//! [`Plant`] integrates, with semi-implicit Euler at the substep the caller gives (≥ 10 kHz):
//!
//! * the platform as a rigid body (mass `M`, yaw inertia `J` about the axle midpoint, where the
//!   centre of gravity is), with the no-slip rolling constraint and no lateral slip;
//! * each wheel with its own inertia (wheel + gear + rotor, referred to the wheel), a motor torque
//!   `K_t·i`, and smooth Coulomb (`tanh`) plus viscous friction;
//! * each motor's current loop as a first-order lag towards the commanded current;
//! * pushed objects as planar rigid boxes ([`ObjectSpec`]): mass, yaw inertia, a footprint
//!   `2a × 2b` whose centre is the half-depth `a` ahead of the face that meets the bumper, and
//!   floor friction from a uniform pressure patch. The floor's friction wrench follows Lynch and
//!   Mason's ellipsoidal limit surface: the force opposes the velocity of the box's centre
//!   (isotropic Coulomb), the torque opposes its rotation, and together they never exceed
//!   `μ·m·g` and `μ·m·g·ρ` (`ρ` the footprint's mean distance from its centre). A box at rest
//!   sticks while the wrench on it stays inside that limit (Karnopp's stick band), so a box the
//!   robot stops against keeps its place and its load.
//! * the contact between a box and the bumper (the straight segment `x = d`, `|y| ≤ h` of the
//!   body frame) at each of the box's four corners that is on the bumper and behind its line:
//!   a stiff, unilateral spring–damper along the bumper normal (body x) and a stick–slip
//!   tangential spring along it (body y), limited to `μ_bumper·N` ([`ContactParams`]). A flush
//!   face touches at its two corners, and the resultant acts at its centre of pressure; a box
//!   that is turned touches at one corner, turns (Mason's pushing) and can slide along the
//!   bumper; a box whose required tangential force exceeds `μ_bumper·N` slides.
//!
//! Each contact force acts on the robot at the contact point and, equal and opposite, on the
//! box: the force and moment the platform feels are exactly what the boxes' floor friction,
//! inertia (`m·v·ω` on curves) and yaw inertia demand through the contact. The truth position of
//! a contact ([`Object::contact_lateral_m`]) is where the line of action of the transmitted force
//! crosses the bumper line, i.e. the `y_c` for which `M_z = d·f_y − y_c·f_x` holds exactly.
//!
//! The unknowns of each substep are the platform accelerations `(v̇, ω̇)` and the two wheel
//! traction forces `(F_L, F_R)`. They come from four equations: the platform's linear and
//! angular momentum balance and each wheel's spin balance, tied by the rolling constraint
//! `θ̈_{L,R} = (v̇ ∓ ω̇·W/2)/r`. The coefficient matrix is constant, so it is inverted once.
//! Nothing here shares code with the estimator's wheel-space `M_w` model.
//!
//! [`Plant::with_imperfections`] adds what a real drive has on top of its rigid-body parameters
//! ([`Imperfections`]): torque ripple and cogging at a fixed number of cycles per wheel
//! revolution, a load-dependent gear loss, Stribeck stiction, a caster's rolling resistance, a
//! rolling resistance that varies with the distance each wheel has rolled, and object floor
//! friction that varies over the floor. Without it the plant is the ideal one.
//!
//! Frames (docs/physics.md §1): body x forward, y left; heading CCW from world X; the left wheel is
//! at y = +W/2.

use cpe_protocol::config::{EstimatorConfig, PlatformConfig, RobotConfig, WheelConfig};
use cpe_protocol::RobotId;

/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f64 = 9.81;

/// One drive wheel, everything referred to the wheel.
#[derive(Debug, Clone, PartialEq)]
pub struct WheelParams {
    /// Wheel + gear + rotor inertia, kg·m².
    pub inertia_kg_m2: f64,
    /// Motor torque constant × gear ratio × efficiency, N·m/A.
    pub torque_constant_nm_per_a: f64,
    /// Encoder counts per wheel revolution.
    pub counts_per_rev: u32,
    /// Coulomb friction torque, N·m.
    pub coulomb_nm: f64,
    /// Viscous friction, N·m·s/rad.
    pub viscous_nm_s: f64,
    /// Speed scale of the smooth Coulomb term `tanh(ω/ω_ε)`, rad/s.
    pub coulomb_smoothing_rad_s: f64,
}

impl WheelParams {
    /// A wheel as a config file describes it.
    pub fn from_config(w: &WheelConfig) -> Self {
        Self {
            inertia_kg_m2: w.inertia_kg_m2,
            torque_constant_nm_per_a: w.torque_constant_nm_per_a,
            counts_per_rev: w.counts_per_rev,
            coulomb_nm: w.coulomb_nm,
            viscous_nm_s: w.viscous_nm_s,
            coulomb_smoothing_rad_s: w.coulomb_smoothing_rad_s,
        }
    }

    /// The config file's description of this wheel.
    pub fn to_config(&self) -> WheelConfig {
        WheelConfig {
            inertia_kg_m2: self.inertia_kg_m2,
            torque_constant_nm_per_a: self.torque_constant_nm_per_a,
            counts_per_rev: self.counts_per_rev,
            coulomb_nm: self.coulomb_nm,
            viscous_nm_s: self.viscous_nm_s,
            coulomb_smoothing_rad_s: self.coulomb_smoothing_rad_s,
            // The simulated drives' offsets and gear losses are knobs of the true robot
            // (`scenario::Realism`), never part of what a config describes.
            current_offset_ma: 0.0,
            gear_loss_fraction: 0.0,
        }
    }

    /// Friction torque at wheel speed `omega_rad_s`, N·m (opposes the motion when subtracted).
    pub fn friction_nm(&self, omega_rad_s: f64) -> f64 {
        self.coulomb_nm * (omega_rad_s / self.coulomb_smoothing_rad_s).tanh()
            + self.viscous_nm_s * omega_rad_s
    }
}

/// The robot's physical parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotParams {
    /// Distance between the wheel contact points, m.
    pub track_width_m: f64,
    /// Wheel radius, m.
    pub wheel_radius_m: f64,
    /// Platform mass (everything that translates), kg.
    pub mass_kg: f64,
    /// Platform yaw inertia about the axle midpoint, kg·m².
    pub yaw_inertia_kg_m2: f64,
    /// Forward distance from the axle to the bumper contact line, m.
    pub bumper_offset_m: f64,
    /// Left wheel (y = +W/2).
    pub left: WheelParams,
    /// Right wheel (y = −W/2).
    pub right: WheelParams,
    /// Time constant of each motor's current loop, s.
    pub current_lag_s: f64,
}

impl RobotParams {
    /// The reference robot ([`RobotConfig::reference`]), with a 1 ms current loop.
    pub fn reference() -> Self {
        Self::from_config(&RobotConfig::reference())
    }

    /// A robot as a config file describes it, with a 1 ms current loop.
    pub fn from_config(c: &RobotConfig) -> Self {
        Self {
            track_width_m: c.robot.track_width_m,
            wheel_radius_m: c.robot.wheel_radius_m,
            mass_kg: c.robot.mass_kg,
            yaw_inertia_kg_m2: c.robot.yaw_inertia_kg_m2,
            bumper_offset_m: c.robot.bumper_offset_m,
            left: WheelParams::from_config(&c.left),
            right: WheelParams::from_config(&c.right),
            current_lag_s: 0.001,
        }
    }

    /// The config file that describes this robot (with default `[estimator]` settings).
    pub fn to_config(&self, id: RobotId) -> RobotConfig {
        RobotConfig {
            robot: PlatformConfig {
                id,
                track_width_m: self.track_width_m,
                wheel_radius_m: self.wheel_radius_m,
                mass_kg: self.mass_kg,
                yaw_inertia_kg_m2: self.yaw_inertia_kg_m2,
                bumper_offset_m: self.bumper_offset_m,
            },
            left: self.left.to_config(),
            right: self.right.to_config(),
            estimator: EstimatorConfig::default(),
            limits: Default::default(),
        }
    }
}

/// Contact and floor model constants.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactParams {
    /// Bumper stiffness along its normal, per contact corner, N/m.
    pub normal_stiffness_n_per_m: f64,
    /// Bumper damping along its normal, per contact corner, N·s/m.
    pub normal_damping_n_s_per_m: f64,
    /// Tangential (holding) stiffness, per contact corner, N/m.
    pub tangential_stiffness_n_per_m: f64,
    /// Tangential damping, per contact corner, N·s/m.
    pub tangential_damping_n_s_per_m: f64,
    /// Friction coefficient between an object and the bumper face: a sliding contact transmits
    /// `bumper_friction·N` along the bumper, against the sliding. A plastic bumper is about
    /// 0.1–0.3; rubber 0.5–1.
    pub bumper_friction: f64,
    /// Creep of the bumper face below its friction limit, m/s per N of tangential load at a
    /// corner: a face that gives way sideways (free rollers, a soft cover) lets a held box move
    /// along it at this rate times the load, however far below `bumper_friction·N` the load is.
    /// 0 (the default): a held corner holds.
    pub bumper_creep_m_s_per_n: f64,
    /// Sideways grade of the floor under the boxes (rise over run, world +y uphill): each box
    /// feels `m·g·grade/√(1 + grade²)` towards world −y, which its floor friction and the bumper
    /// must hold. The robot is not affected (its wheels hold it sideways, and the scenarios that
    /// use it push along world x). 0: a level floor.
    pub floor_grade_y: f64,
    /// Half the bumper's lateral extent, m: it spans body `y ∈ [−h, h]` at `x = d`.
    pub bumper_half_width_m: f64,
    /// Stick band of the objects' floor friction (Karnopp): a box slower than this (centre
    /// speed and `ρ·ω` combined) whose applied wrench is inside the limit surface sticks, m/s.
    pub floor_stick_speed_m_s: f64,
    /// Gap beyond which an object no longer counts as in contact, m.
    pub release_gap_m: f64,
    /// A corner further behind the bumper line than this is not on the bumper (it is beside or
    /// behind the robot), m.
    pub max_penetration_m: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            normal_stiffness_n_per_m: 1.0e5,
            normal_damping_n_s_per_m: 400.0,
            tangential_stiffness_n_per_m: 1.0e5,
            tangential_damping_n_s_per_m: 400.0,
            bumper_friction: 0.3,
            bumper_creep_m_s_per_n: 0.0,
            floor_grade_y: 0.0,
            bumper_half_width_m: 0.3,
            floor_stick_speed_m_s: 0.002,
            release_gap_m: 0.002,
            max_penetration_m: 0.05,
        }
    }
}

/// A pushable box as placed in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSpec {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Floor friction coefficient.
    pub floor_mu: f64,
    /// Half-depth `a`: the centre is this far ahead of the face that meets the bumper, m.
    pub half_depth_m: f64,
    /// Half-width `b` of that face, m.
    pub half_width_m: f64,
    /// Yaw inertia about the centre, kg·m².
    pub yaw_inertia_kg_m2: f64,
    /// World position of the centre (at rest), m.
    pub world_x_m: f64,
    /// World position of the centre (at rest), m.
    pub world_y_m: f64,
    /// World heading of the box's x axis (its depth direction), rad.
    pub heading_rad: f64,
}

impl ObjectSpec {
    /// Yaw inertia of a uniform box of footprint `2a × 2b`, kg·m².
    pub fn uniform_box_inertia_kg_m2(mass_kg: f64, half_depth_m: f64, half_width_m: f64) -> f64 {
        mass_kg * (half_depth_m * half_depth_m + half_width_m * half_width_m) / 3.0
    }

    /// Mean distance of the footprint's points from its centre, m: under uniform pressure the
    /// largest floor friction torque is `μ·m·g` times this.
    pub fn pressure_radius_m(&self) -> f64 {
        // Midpoint rule on one quadrant (the others are mirror images).
        let n = 64;
        let (a, b) = (self.half_depth_m, self.half_width_m);
        let mut sum = 0.0;
        for i in 0..n {
            let x = a * (i as f64 + 0.5) / n as f64;
            for j in 0..n {
                let y = b * (j as f64 + 0.5) / n as f64;
                sum += x.hypot(y);
            }
        }
        sum / (n * n) as f64
    }
}

/// Box corners in the box frame, as multiples of `(a, b)`: rear-left, rear-right, front-left,
/// front-right (the rear face is the one that meets the bumper when the box is square to it).
const CORNERS: [[f64; 2]; 4] = [[-1.0, 1.0], [-1.0, -1.0], [1.0, 1.0], [1.0, -1.0]];

/// One box corner against the bumper (last substep).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CornerContact {
    /// On the bumper and behind its line: pressing.
    pub active: bool,
    /// Position in the body frame, m.
    pub body_m: [f64; 2],
    /// Normal force on the box, along body +x, N.
    pub normal_n: f64,
    /// Tangential force on the box, along body +y, N.
    pub tangential_n: f64,
    /// Sliding along the bumper (the tangential force is at its limit `μ_bumper·N`).
    pub sliding: bool,
    /// Velocity of the box's corner relative to the bumper, along body y, m/s.
    pub slip_velocity_m_s: f64,
}

/// A pushable box and its state.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Its specification.
    pub spec: ObjectSpec,
    /// World position of the centre, m.
    pub pos_m: [f64; 2],
    /// World heading, rad.
    pub heading_rad: f64,
    /// World velocity of the centre, m/s.
    pub vel_m_s: [f64; 2],
    /// Yaw rate, rad/s.
    pub omega_rad_s: f64,
    /// Still in the world (false once lifted away).
    pub present: bool,
    /// In contact: from the first touch until every corner's gap exceeds the release gap, it
    /// leaves the bumper or it is lifted.
    pub engaged: bool,
    /// Each corner's tangential anchor: the body y where the bumper holds it, m.
    anchors_m: [Option<f64>; 4],
    /// Each corner's contact (last substep).
    pub corners: [CornerContact; 4],
    /// Force of the box on the robot in the body frame, N (last substep).
    pub force_on_robot_body_n: [f64; 2],
    /// Moment of that force about the axle midpoint, N·m (last substep).
    pub moment_on_robot_nm: f64,
    /// Body y where the line of action of the force on the robot crosses the bumper line
    /// `x = d`: the true contact point, m (last substep with a force; kept while the force is 0).
    pub contact_lateral_m: f64,
    pressure_radius_m: f64,
    /// Acceleration from the last force evaluation: world x, world y (m/s²), yaw (rad/s²).
    pending_accel: [f64; 3],
    /// Held by static floor friction (last substep).
    pub stuck: bool,
}

impl Object {
    fn new(spec: ObjectSpec) -> Self {
        Self {
            pos_m: [spec.world_x_m, spec.world_y_m],
            heading_rad: spec.heading_rad,
            vel_m_s: [0.0, 0.0],
            omega_rad_s: 0.0,
            present: true,
            engaged: false,
            anchors_m: [None; 4],
            corners: [CornerContact::default(); 4],
            force_on_robot_body_n: [0.0, 0.0],
            moment_on_robot_nm: 0.0,
            contact_lateral_m: f64::NAN,
            pressure_radius_m: spec.pressure_radius_m(),
            pending_accel: [0.0; 3],
            stuck: false,
            spec,
        }
    }

    /// Magnitude of the contact force, N.
    pub fn force_n(&self) -> f64 {
        self.force_on_robot_body_n[0].hypot(self.force_on_robot_body_n[1])
    }

    /// Whether the contact slides along the bumper: every pressing corner is at its friction
    /// limit (one corner slipping while the other holds is a partial slip, not a slide).
    pub fn sliding(&self) -> bool {
        let mut active = self.corners.iter().filter(|c| c.active).peekable();
        active.peek().is_some() && active.all(|c| c.sliding)
    }
}

/// The robot's continuous state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotState {
    /// World X of the axle midpoint, m.
    pub x_m: f64,
    /// World Y of the axle midpoint, m.
    pub y_m: f64,
    /// Heading, rad, CCW from world X (not wrapped).
    pub heading_rad: f64,
    /// Forward speed, m/s.
    pub v_m_s: f64,
    /// Yaw rate, rad/s.
    pub omega_rad_s: f64,
    /// Left wheel angle, rad, positive rolling forward.
    pub theta_l_rad: f64,
    /// Right wheel angle, rad.
    pub theta_r_rad: f64,
    /// Left motor current, A.
    pub current_l_a: f64,
    /// Right motor current, A.
    pub current_r_a: f64,
}

/// Wheel speeds `(left, right)`, rad/s, of a body twist.
pub fn wheel_speeds_rad_s(p: &RobotParams, v_m_s: f64, omega_rad_s: f64) -> (f64, f64) {
    let half = 0.5 * p.track_width_m;
    (
        (v_m_s - omega_rad_s * half) / p.wheel_radius_m,
        (v_m_s + omega_rad_s * half) / p.wheel_radius_m,
    )
}

/// Stribeck stiction: extra Coulomb-like torque at low speed, `breakaway·exp(−(ω/ω_s)²)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stiction {
    /// Breakaway torque above the Coulomb torque, at rest, N·m.
    pub breakaway_nm: f64,
    /// Stribeck speed: the extra torque decays as `exp(−(ω/ω_s)²)`, rad/s of wheel speed.
    pub stribeck_speed_rad_s: f64,
}

impl Stiction {
    /// The extra friction magnitude at wheel speed `omega_rad_s`, N·m.
    pub fn extra_nm(&self, omega_rad_s: f64) -> f64 {
        if self.breakaway_nm == 0.0 {
            return 0.0;
        }
        let x = omega_rad_s / self.stribeck_speed_rad_s;
        self.breakaway_nm * (-x * x).exp()
    }
}

/// Drive imperfections of one wheel (all torques referred to the wheel).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WheelImperfections {
    /// Torque ripple and cogging cycles per wheel revolution.
    pub cycles_per_rev: f64,
    /// Torque ripple amplitude as a fraction of the motor torque `K_t·i`.
    pub ripple_fraction: f64,
    /// Phase of the ripple relative to the cogging, rad.
    pub ripple_phase_rad: f64,
    /// Cogging (detent) torque amplitude, N·m.
    pub cogging_nm: f64,
    /// A stable cogging detent, rad of wheel angle; the wheel starts at rest there.
    pub detent_rad: f64,
    /// Amplitude of the rolling-resistance variation along the floor, N·m (added to Coulomb;
    /// needs [`Imperfections::floor`]).
    pub rolling_nm: f64,
    /// Load-dependent gear loss: a friction torque of this fraction of the transmitted motor
    /// torque `|τ_m|`, opposing the wheel's motion (0.05 = 5 %).
    pub gear_loss_fraction: f64,
    /// Stribeck stiction.
    pub stiction: Stiction,
}

impl WheelImperfections {
    /// Ripple and cogging torque at wheel angle `theta_rad` for the motor torque `motor_nm`.
    pub fn ripple_nm(&self, theta_rad: f64, motor_nm: f64) -> f64 {
        if self.ripple_fraction == 0.0 && self.cogging_nm == 0.0 {
            return 0.0;
        }
        let x = self.cycles_per_rev * (theta_rad - self.detent_rad);
        // −sin: the cogging torque pulls the wheel back towards the detent (stable at x = 0).
        motor_nm * self.ripple_fraction * (x + self.ripple_phase_rad).sin()
            - self.cogging_nm * x.sin()
    }

    /// Friction torque of wheel `w` at speed `omega_rad_s` with motor torque `motor_nm` and the
    /// floor's extra rolling resistance `rolling_nm`, N·m: every Coulomb-like part
    /// (Coulomb, stiction, gear loss, rolling) times `tanh(ω/ω_ε)`, plus viscous.
    pub fn friction_nm(
        &self,
        w: &WheelParams,
        omega_rad_s: f64,
        motor_nm: f64,
        rolling_nm: f64,
    ) -> f64 {
        let coulomb = w.coulomb_nm
            + self.stiction.extra_nm(omega_rad_s)
            + self.gear_loss_fraction * motor_nm.abs()
            + rolling_nm;
        coulomb * (omega_rad_s / w.coulomb_smoothing_rad_s).tanh() + w.viscous_nm_s * omega_rad_s
    }
}

/// A passive caster: rolling resistance at its position, opposing that point's velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Caster {
    /// Position in the body frame (forward of the axle), m; behind the axle is negative.
    pub x_m: f64,
    /// Lateral position in the body frame, m.
    pub y_m: f64,
    /// Normal load on the caster, N.
    pub normal_load_n: f64,
    /// Rolling-resistance coefficient (force / normal load).
    pub rolling_coefficient: f64,
    /// Speed scale of the smooth (`tanh`) resistance, m/s.
    pub smoothing_m_s: f64,
}

impl Caster {
    /// Force on the platform, body frame, N, at body twist `(v, ω)`.
    pub fn force_body_n(&self, v_m_s: f64, omega_rad_s: f64) -> [f64; 2] {
        let u = [v_m_s - omega_rad_s * self.y_m, omega_rad_s * self.x_m];
        let speed = u[0].hypot(u[1]);
        if speed < 1e-12 {
            return [0.0, 0.0];
        }
        let f = self.rolling_coefficient * self.normal_load_n * (speed / self.smoothing_m_s).tanh()
            / speed;
        [-f * u[0], -f * u[1]]
    }
}

/// Floor irregularity: smooth value noise along each wheel's rolled distance and over the floor
/// under the objects. Deterministic in `seed`.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorNoise {
    /// Seed of the noise fields.
    pub seed: u64,
    /// Knot spacing of each wheel's rolling-resistance noise, m of rolled distance.
    pub wheel_knot_m: f64,
    /// Grid spacing of the object floor-friction field, m.
    pub object_cell_m: f64,
    /// Relative amplitude of the objects' floor friction variation (0.1 = ±10 %).
    pub object_mu_fraction: f64,
}

/// A uniform value in [−1, 1) for integer knot `k` of noise field `stream`.
fn knot_value(seed: u64, stream: u64, k: [i64; 2]) -> f64 {
    let mut h = seed ^ stream.wrapping_mul(0xA24B_AED4_963E_E407);
    h ^= (k[0] as u64).wrapping_mul(0x9FB2_1C65_1E98_DF25);
    h = super::rng::splitmix64(&mut h);
    h ^= (k[1] as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    let z = super::rng::splitmix64(&mut h);
    (z >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

/// C¹ smoothstep weight.
fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

impl FloorNoise {
    /// 1-D value noise in [−1, 1] at `x` (in knot units) of field `stream`: uniform knots joined
    /// by smoothstep, so it is C¹ and band-limited to wavelengths of about two knots and more.
    pub fn noise_1d(&self, stream: u64, x: f64) -> f64 {
        let k = x.floor();
        let t = smooth(x - k);
        let k = k as i64;
        let a = knot_value(self.seed, stream, [k, 0]);
        let b = knot_value(self.seed, stream, [k + 1, 0]);
        a + (b - a) * t
    }

    /// 2-D value noise in [−1, 1] at `(x, y)` (in cell units) of field `stream`.
    pub fn noise_2d(&self, stream: u64, x: f64, y: f64) -> f64 {
        let (kx, ky) = (x.floor(), y.floor());
        let (tx, ty) = (smooth(x - kx), smooth(y - ky));
        let (kx, ky) = (kx as i64, ky as i64);
        let v = |i: i64, j: i64| knot_value(self.seed, stream, [kx + i, ky + j]);
        let lo = v(0, 0) + (v(1, 0) - v(0, 0)) * tx;
        let hi = v(0, 1) + (v(1, 1) - v(0, 1)) * tx;
        lo + (hi - lo) * ty
    }

    /// Rolling-resistance variation (unit amplitude) of wheel `wheel` (0 left, 1 right) after
    /// rolling `distance_m` (signed: backing up goes back over the same floor).
    pub fn wheel(&self, wheel: u64, distance_m: f64) -> f64 {
        self.noise_1d(1 + wheel, distance_m / self.wheel_knot_m)
    }

    /// Floor friction factor of an object centred at world `(x, y)`: 1 ± `object_mu_fraction`.
    pub fn object_mu_factor(&self, x_m: f64, y_m: f64) -> f64 {
        1.0 + self.object_mu_fraction
            * self.noise_2d(3, x_m / self.object_cell_m, y_m / self.object_cell_m)
    }
}

/// What a real robot has beyond the rigid-body parameters of [`RobotParams`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Imperfections {
    /// Left drive.
    pub left: WheelImperfections,
    /// Right drive.
    pub right: WheelImperfections,
    /// A caster's rolling resistance.
    pub caster: Option<Caster>,
    /// Floor irregularity (wheel rolling resistance and object friction along the floor).
    pub floor: Option<FloorNoise>,
}

/// Invert a 4×4 matrix by Gauss–Jordan elimination with partial pivoting.
fn invert4(mut a: [[f64; 4]; 4]) -> Option<[[f64; 4]; 4]> {
    let mut inv = [[0.0; 4]; 4];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for col in 0..4 {
        let pivot = (col..4).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        inv.swap(col, pivot);
        let d = a[col][col];
        for k in 0..4 {
            a[col][k] /= d;
            inv[col][k] /= d;
        }
        for row in 0..4 {
            if row != col {
                let f = a[row][col];
                for k in 0..4 {
                    a[row][k] -= f * a[col][k];
                    inv[row][k] -= f * inv[col][k];
                }
            }
        }
    }
    Some(inv)
}

/// The simulated robot and the objects around it.
#[derive(Debug, Clone)]
pub struct Plant {
    params: RobotParams,
    contact: ContactParams,
    /// Inverse of the constant coefficient matrix of `(v̇, ω̇, F_L, F_R)`.
    solve: [[f64; 4]; 4],
    /// Robot state.
    pub state: RobotState,
    /// Objects in the world.
    pub objects: Vec<Object>,
    /// Traction forces `(left, right)` of the last substep, N (floor on wheel, forward).
    pub traction_n: (f64, f64),
    /// Motor torques `(left, right)` at the wheel of the last substep, N·m: `K_t·i` plus ripple
    /// and cogging.
    pub motor_torque_nm: (f64, f64),
    /// Wheel friction torques `(left, right)` of the last substep, N·m (Coulomb, viscous,
    /// stiction, gear loss and floor variation).
    pub friction_torque_nm: (f64, f64),
    /// The caster's force on the platform, body frame, N (last substep).
    pub caster_force_body_n: [f64; 2],
    /// Every external force on the platform (objects and caster), body frame, N (last substep).
    pub external_force_body_n: [f64; 2],
    /// Their moment about the axle midpoint, N·m (last substep).
    pub external_moment_nm: f64,
    imperfections: Option<Imperfections>,
}

impl Plant {
    /// A robot at rest at the origin, heading along world X.
    pub fn new(params: RobotParams, contact: ContactParams, objects: Vec<ObjectSpec>) -> Self {
        let r = params.wheel_radius_m;
        let half = 0.5 * params.track_width_m;
        let jl = params.left.inertia_kg_m2;
        let jr = params.right.inertia_kg_m2;
        // Rows: platform forward, platform yaw, left wheel spin, right wheel spin.
        // Columns: v̇, ω̇, F_L, F_R.
        let a = [
            [params.mass_kg, 0.0, -1.0, -1.0],
            [0.0, params.yaw_inertia_kg_m2, half, -half],
            [jl / r, -jl * half / r, r, 0.0],
            [jr / r, jr * half / r, 0.0, r],
        ];
        // Positive masses and inertias make this matrix regular; fall back to zeros defensively.
        let solve = invert4(a).unwrap_or([[0.0; 4]; 4]);
        Self {
            params,
            contact,
            solve,
            state: RobotState::default(),
            objects: objects.into_iter().map(Object::new).collect(),
            traction_n: (0.0, 0.0),
            motor_torque_nm: (0.0, 0.0),
            friction_torque_nm: (0.0, 0.0),
            caster_force_body_n: [0.0, 0.0],
            external_force_body_n: [0.0, 0.0],
            external_moment_nm: 0.0,
            imperfections: None,
        }
    }

    /// The same plant with a real drive's imperfections; each wheel starts at rest in a cogging
    /// detent, so zero current keeps it at rest.
    pub fn with_imperfections(mut self, imperfections: Imperfections) -> Self {
        self.state.theta_l_rad = imperfections.left.detent_rad;
        self.state.theta_r_rad = imperfections.right.detent_rad;
        self.imperfections = Some(imperfections);
        self
    }

    /// The imperfections, if any.
    pub fn imperfections(&self) -> Option<&Imperfections> {
        self.imperfections.as_ref()
    }

    /// The physical parameters.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// The contact and floor constants.
    pub fn contact_params(&self) -> &ContactParams {
        &self.contact
    }

    /// Lift object `index` out of the world (explicit release).
    pub fn lift(&mut self, index: usize) {
        if let Some(o) = self.objects.get_mut(index) {
            o.present = false;
            o.engaged = false;
            o.anchors_m = [None; 4];
            o.corners = [CornerContact::default(); 4];
            o.force_on_robot_body_n = [0.0, 0.0];
            o.moment_on_robot_nm = 0.0;
        }
    }

    /// Object `index`'s centre in the body frame (m) and its heading relative to the robot
    /// (rad).
    pub fn object_in_body(&self, index: usize) -> Option<([f64; 2], f64)> {
        let o = self.objects.get(index)?;
        let st = &self.state;
        let (s, c) = st.heading_rad.sin_cos();
        let (dx, dy) = (o.pos_m[0] - st.x_m, o.pos_m[1] - st.y_m);
        Some((
            [c * dx + s * dy, -s * dx + c * dy],
            o.heading_rad - st.heading_rad,
        ))
    }

    /// Contact forces of every object; returns their total force on the robot (body, N) and its
    /// moment about the axle midpoint (N·m). Stores each object's acceleration for `step`.
    fn contact_forces(&mut self, dt_s: f64) -> ([f64; 2], f64) {
        let cp = &self.contact;
        let st = self.state;
        let d = self.params.bumper_offset_m;
        let (s, c) = st.heading_rad.sin_cos();
        let floor = self.imperfections.as_ref().and_then(|i| i.floor.as_ref());
        let mut total = [0.0, 0.0];
        let mut moment = 0.0;
        for o in self.objects.iter_mut().filter(|o| o.present) {
            // The box in the body frame: centre, velocity of the centre, relative heading.
            let (dx, dy) = (o.pos_m[0] - st.x_m, o.pos_m[1] - st.y_m);
            let centre = [c * dx + s * dy, -s * dx + c * dy];
            let u = [
                c * o.vel_m_s[0] + s * o.vel_m_s[1],
                -s * o.vel_m_s[0] + c * o.vel_m_s[1],
            ];
            let (sr, cr) = (o.heading_rad - st.heading_rad).sin_cos();
            let (a, b) = (o.spec.half_depth_m, o.spec.half_width_m);
            let mut f_box = [0.0, 0.0]; // on the box, body axes
            let mut torque_box = 0.0; // on the box, about its centre
            let mut f_robot = [0.0, 0.0];
            let mut m_robot = 0.0;
            let mut pressing = false;
            let mut min_gap = f64::INFINITY;
            for (k, q) in CORNERS.iter().enumerate() {
                let q = [q[0] * a, q[1] * b];
                // Corner offset from the centre and position, body frame.
                let r = [cr * q[0] - sr * q[1], sr * q[0] + cr * q[1]];
                let p = [centre[0] + r[0], centre[1] + r[1]];
                let pen = d - p[0];
                let on_bumper = p[1].abs() <= cp.bumper_half_width_m;
                if !on_bumper || pen <= 0.0 || pen > cp.max_penetration_m {
                    if on_bumper && pen <= 0.0 {
                        min_gap = min_gap.min(-pen);
                    }
                    o.anchors_m[k] = None;
                    o.corners[k] = CornerContact {
                        body_m: p,
                        ..CornerContact::default()
                    };
                    continue;
                }
                pressing = true;
                // Velocity of the box's material point at the corner relative to the robot's
                // material point there, body axes.
                let v_box = [u[0] - o.omega_rad_s * r[1], u[1] + o.omega_rad_s * r[0]];
                let v_robot = [st.v_m_s - st.omega_rad_s * p[1], st.omega_rad_s * p[0]];
                let rel = [v_box[0] - v_robot[0], v_box[1] - v_robot[1]];
                let normal_n = (cp.normal_stiffness_n_per_m * pen
                    - cp.normal_damping_n_s_per_m * rel[0])
                    .max(0.0);
                let anchor = *o.anchors_m[k].get_or_insert(p[1]);
                let trial_n = -cp.tangential_stiffness_n_per_m * (p[1] - anchor)
                    - cp.tangential_damping_n_s_per_m * rel[1];
                let limit_n = cp.bumper_friction * normal_n;
                let (tangential_n, sliding) = if trial_n.abs() > limit_n {
                    // Slip: move the anchor so that the spring alone gives the limit.
                    let f = limit_n.copysign(trial_n);
                    o.anchors_m[k] = Some(p[1] + f / cp.tangential_stiffness_n_per_m);
                    (f, true)
                } else {
                    // Held; a creeping face gives way in the direction the box pushes it.
                    if cp.bumper_creep_m_s_per_n > 0.0 {
                        o.anchors_m[k] = Some(anchor - cp.bumper_creep_m_s_per_n * trial_n * dt_s);
                    }
                    (trial_n, false)
                };
                o.corners[k] = CornerContact {
                    active: true,
                    body_m: p,
                    normal_n,
                    tangential_n,
                    sliding,
                    slip_velocity_m_s: rel[1],
                };
                f_box[0] += normal_n;
                f_box[1] += tangential_n;
                torque_box += r[0] * tangential_n - r[1] * normal_n;
                // On the robot: equal and opposite, at the same point.
                f_robot[0] -= normal_n;
                f_robot[1] -= tangential_n;
                m_robot += p[0] * -tangential_n - p[1] * -normal_n;
            }
            if pressing {
                o.engaged = true;
            } else if o.engaged && min_gap > cp.release_gap_m {
                // Every corner on the bumper is clear of it (or none is on it any more).
                o.engaged = false;
            }
            o.force_on_robot_body_n = f_robot;
            o.moment_on_robot_nm = m_robot;
            if f_robot[0] < -1e-9 {
                // Where the line of action crosses x = d: M_z = d·f_y − y_c·f_x.
                o.contact_lateral_m = (d * f_robot[1] - m_robot) / f_robot[0];
            } else if pressing && !o.contact_lateral_m.is_finite() {
                let active: Vec<f64> = o
                    .corners
                    .iter()
                    .filter(|k| k.active)
                    .map(|k| k.body_m[1])
                    .collect();
                o.contact_lateral_m = active.iter().sum::<f64>() / active.len() as f64;
            }
            total[0] += f_robot[0];
            total[1] += f_robot[1];
            moment += m_robot;

            // The box's accelerations: contact (world) plus floor friction (limit surface).
            let mut fw = [c * f_box[0] - s * f_box[1], s * f_box[0] + c * f_box[1]];
            if cp.floor_grade_y != 0.0 {
                let g = cp.floor_grade_y;
                fw[1] -= o.spec.mass_kg * GRAVITY_M_S2 * g / (1.0 + g * g).sqrt();
            }
            let mut torque = torque_box;
            let mu = match floor {
                Some(f) => o.spec.floor_mu * f.object_mu_factor(o.pos_m[0], o.pos_m[1]),
                None => o.spec.floor_mu,
            };
            let f_max = mu * o.spec.mass_kg * GRAVITY_M_S2;
            let rho = o.pressure_radius_m;
            let w = o.omega_rad_s;
            let speed =
                (o.vel_m_s[0] * o.vel_m_s[0] + o.vel_m_s[1] * o.vel_m_s[1] + rho * rho * w * w)
                    .sqrt();
            o.stuck = false;
            if speed >= cp.floor_stick_speed_m_s {
                // Sliding: the limit-surface wrench against the motion.
                let k = f_max / speed;
                fw[0] -= k * o.vel_m_s[0];
                fw[1] -= k * o.vel_m_s[1];
                torque -= k * rho * rho * w;
            } else {
                // In the stick band: held while the applied wrench is inside the limit surface;
                // otherwise it breaks away against the limit.
                let m_max = f_max * rho;
                let load = (fw[0] * fw[0] + fw[1] * fw[1]) / (f_max * f_max)
                    + torque * torque / (m_max * m_max);
                if load <= 1.0 {
                    o.stuck = true;
                    fw = [0.0, 0.0];
                    torque = 0.0;
                } else {
                    let keep = 1.0 - 1.0 / load.sqrt();
                    fw = [fw[0] * keep, fw[1] * keep];
                    torque *= keep;
                }
            }
            o.pending_accel = [
                fw[0] / o.spec.mass_kg,
                fw[1] / o.spec.mass_kg,
                torque / o.spec.yaw_inertia_kg_m2,
            ];
        }
        (total, moment)
    }

    /// Advance by `dt_s` with the commanded currents `(left, right)`, A.
    pub fn step(&mut self, dt_s: f64, iref_l_a: f64, iref_r_a: f64) {
        let p = &self.params;
        let lag = 1.0 - (-dt_s / p.current_lag_s).exp();
        let st = &mut self.state;
        st.current_l_a += (iref_l_a - st.current_l_a) * lag;
        st.current_r_a += (iref_r_a - st.current_r_a) * lag;
        let (wl, wr) = wheel_speeds_rad_s(p, st.v_m_s, st.omega_rad_s);
        let mut motor_l_nm = p.left.torque_constant_nm_per_a * st.current_l_a;
        let mut motor_r_nm = p.right.torque_constant_nm_per_a * st.current_r_a;
        let (fric_l_nm, fric_r_nm, caster_n) = match &self.imperfections {
            None => (p.left.friction_nm(wl), p.right.friction_nm(wr), [0.0, 0.0]),
            Some(imp) => {
                let r = p.wheel_radius_m;
                motor_l_nm += imp.left.ripple_nm(st.theta_l_rad, motor_l_nm);
                motor_r_nm += imp.right.ripple_nm(st.theta_r_rad, motor_r_nm);
                // Rolling resistance varies along the floor; at rest it is zero.
                let (roll_l, roll_r) = imp.floor.as_ref().map_or((0.0, 0.0), |f| {
                    (
                        imp.left.rolling_nm * f.wheel(0, st.theta_l_rad * r),
                        imp.right.rolling_nm * f.wheel(1, st.theta_r_rad * r),
                    )
                });
                (
                    imp.left.friction_nm(&p.left, wl, motor_l_nm, roll_l),
                    imp.right.friction_nm(&p.right, wr, motor_r_nm, roll_r),
                    imp.caster
                        .map_or([0.0, 0.0], |k| k.force_body_n(st.v_m_s, st.omega_rad_s)),
                )
            }
        };
        self.motor_torque_nm = (motor_l_nm, motor_r_nm);
        self.friction_torque_nm = (fric_l_nm, fric_r_nm);
        let drive_l_nm = motor_l_nm - fric_l_nm;
        let drive_r_nm = motor_r_nm - fric_r_nm;

        let (f_obj, m_obj) = self.contact_forces(dt_s);
        let (kx, ky) = self
            .imperfections
            .as_ref()
            .and_then(|i| i.caster)
            .map_or((0.0, 0.0), |k| (k.x_m, k.y_m));
        self.caster_force_body_n = caster_n;
        let f_body = [f_obj[0] + caster_n[0], f_obj[1] + caster_n[1]];
        let m_z = m_obj + kx * caster_n[1] - ky * caster_n[0];
        self.external_force_body_n = f_body;
        self.external_moment_nm = m_z;
        let rhs = [f_body[0], m_z, drive_l_nm, drive_r_nm];
        let mut u = [0.0; 4];
        for (ui, row) in u.iter_mut().zip(&self.solve) {
            *ui = row.iter().zip(&rhs).map(|(a, b)| a * b).sum();
        }
        let [v_dot, omega_dot, f_l, f_r] = u;
        self.traction_n = (f_l, f_r);

        for o in self.objects.iter_mut().filter(|o| o.present) {
            if o.stuck {
                o.vel_m_s = [0.0, 0.0];
                o.omega_rad_s = 0.0;
                continue;
            }
            o.vel_m_s[0] += o.pending_accel[0] * dt_s;
            o.vel_m_s[1] += o.pending_accel[1] * dt_s;
            o.omega_rad_s += o.pending_accel[2] * dt_s;
            o.pos_m[0] += o.vel_m_s[0] * dt_s;
            o.pos_m[1] += o.vel_m_s[1] * dt_s;
            o.heading_rad += o.omega_rad_s * dt_s;
        }

        let p = &self.params;
        let st = &mut self.state;
        st.v_m_s += v_dot * dt_s;
        st.omega_rad_s += omega_dot * dt_s;
        let (wl, wr) = wheel_speeds_rad_s(p, st.v_m_s, st.omega_rad_s);
        st.theta_l_rad += wl * dt_s;
        st.theta_r_rad += wr * dt_s;
        let mid = st.heading_rad + 0.5 * st.omega_rad_s * dt_s;
        st.x_m += st.v_m_s * mid.cos() * dt_s;
        st.y_m += st.v_m_s * mid.sin() * dt_s;
        st.heading_rad += st.omega_rad_s * dt_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant(objects: Vec<ObjectSpec>) -> Plant {
        Plant::new(RobotParams::reference(), ContactParams::default(), objects)
    }

    #[test]
    fn at_rest_with_zero_current_stays_exactly_at_rest() {
        let mut p = plant(vec![]);
        for _ in 0..20_000 {
            p.step(5e-5, 0.0, 0.0);
        }
        assert_eq!(p.state, RobotState::default());
    }

    #[test]
    fn equal_currents_drive_straight_and_match_momentum() {
        let mut p = plant(vec![]);
        let dt = 5e-5;
        let n = 10_000; // 0.5 s
        for _ in 0..n {
            p.step(dt, 1.0, 1.0);
        }
        let s = p.state;
        assert!(s.heading_rad.abs() < 1e-12, "heading {}", s.heading_rad);
        assert!(s.y_m.abs() < 1e-12);
        assert!((s.theta_l_rad - s.theta_r_rad).abs() < 1e-9);
        assert!(s.v_m_s > 0.0);
        // Energy-free check of the rolling dynamics: with friction, the speed must stay below the
        // frictionless value K_t·i·2/(r·(M + 2J_w/r²))·t (current lag makes it smaller still).
        let rp = RobotParams::reference();
        let r = rp.wheel_radius_m;
        let m_eff = rp.mass_kg + 2.0 * rp.left.inertia_kg_m2 / (r * r);
        let v_free = 2.0 * rp.left.torque_constant_nm_per_a / r / m_eff * (n as f64 * dt);
        assert!(
            s.v_m_s < v_free && s.v_m_s > 0.8 * v_free,
            "v {} vs {v_free}",
            s.v_m_s
        );
    }

    #[test]
    fn opposite_currents_spin_in_place_counter_clockwise_when_right_leads() {
        let mut p = plant(vec![]);
        for _ in 0..10_000 {
            p.step(5e-5, -0.5, 0.5);
        }
        let s = p.state;
        assert!(
            s.omega_rad_s > 0.1,
            "CCW yaw when the right wheel drives forward"
        );
        assert!(s.v_m_s.abs() < 1e-9);
        assert!(s.x_m.abs() < 1e-9 && s.y_m.abs() < 1e-9);
    }

    /// The friction of docs/physics.md §2 plus the drive's extras, written out independently of
    /// [`WheelImperfections::friction_nm`].
    fn friction_formula(w: &WheelParams, imp: &WheelImperfections, omega: f64, motor: f64) -> f64 {
        let st = imp.stiction;
        let stiction = st.breakaway_nm * (-(omega / st.stribeck_speed_rad_s).powi(2)).exp();
        (w.coulomb_nm + stiction + imp.gear_loss_fraction * motor.abs())
            * (omega / w.coulomb_smoothing_rad_s).tanh()
            + w.viscous_nm_s * omega
    }

    /// Cross-check against docs/physics.md §2, a different formulation written out here: the
    /// Newton–Euler substeps must satisfy M_w·θ̈ = K_t·i − τ_f(ω) − τ_ext with
    /// τ_ext,R = −r(f_x/2 + M_z/W), τ_ext,L = −r(f_x/2 − M_z/W), while turning and pushing a box
    /// with a depth, with gear loss, stiction, ripple and a caster; f and M_z are summed here
    /// from the box's corner forces and the caster law.
    #[test]
    fn dynamics_match_the_wheel_space_model_of_physics_md() {
        let rp = RobotParams::reference();
        let (r, w) = (rp.wheel_radius_m, rp.track_width_m);
        let (m, j) = (rp.mass_kg, rp.yaw_inertia_kg_m2);
        let d = rp.bumper_offset_m;
        let (a, b) = (0.15, 0.1);
        let object = ObjectSpec {
            mass_kg: 3.0,
            floor_mu: 0.4,
            half_depth_m: a,
            half_width_m: b,
            yaw_inertia_kg_m2: ObjectSpec::uniform_box_inertia_kg_m2(3.0, a, b),
            world_x_m: d + a + 0.02,
            world_y_m: 0.05,
            heading_rad: 0.0,
        };
        let drive = |detent_rad: f64| WheelImperfections {
            cycles_per_rev: 24.0,
            ripple_fraction: 0.02,
            ripple_phase_rad: 0.7,
            cogging_nm: 0.01,
            detent_rad,
            rolling_nm: 0.0,
            gear_loss_fraction: 0.06,
            stiction: Stiction {
                breakaway_nm: 0.03,
                stribeck_speed_rad_s: 0.8,
            },
        };
        let caster = Caster {
            x_m: -0.18,
            y_m: 0.01,
            normal_load_n: 20.0,
            rolling_coefficient: 0.04,
            smoothing_m_s: 0.01,
        };
        let imp = Imperfections {
            left: drive(0.01),
            right: drive(0.03),
            caster: Some(caster),
            floor: None,
        };
        let mut p = plant(vec![object]).with_imperfections(imp.clone());
        let dt = 5e-5;
        let mut pushed = 0;
        let mut max_lateral: f64 = 0.0;
        let mut max_caster: f64 = 0.0;
        for k in 0..40_000 {
            let before = p.state;
            let (il, ir) = (1.0, 1.0 + 0.2 * (k as f64 * dt).min(1.0));
            p.step(dt, il, ir);
            let after = p.state;
            let v_dot = (after.v_m_s - before.v_m_s) / dt;
            let w_dot = (after.omega_rad_s - before.omega_rad_s) / dt;
            let acc_r = (v_dot + w_dot * w / 2.0) / r;
            let acc_l = (v_dot - w_dot * w / 2.0) / r;
            let (wl, wr) = wheel_speeds_rad_s(&rp, before.v_m_s, before.omega_rad_s);
            // External force and moment, summed from the corners and the caster law.
            let (mut fx, mut m_z) = (0.0, 0.0);
            for c in p.objects[0].corners.iter().filter(|c| c.active) {
                let (cx, cy) = (-c.normal_n, -c.tangential_n);
                fx += cx;
                m_z += c.body_m[0] * cy - c.body_m[1] * cx;
            }
            let u = [
                before.v_m_s - before.omega_rad_s * caster.y_m,
                before.omega_rad_s * caster.x_m,
            ];
            let speed = u[0].hypot(u[1]);
            if speed > 0.0 {
                let f = caster.rolling_coefficient
                    * caster.normal_load_n
                    * (speed / caster.smoothing_m_s).tanh();
                let (cx, cy) = (-f * u[0] / speed, -f * u[1] / speed);
                fx += cx;
                m_z += caster.x_m * cy - caster.y_m * cx;
                max_caster = max_caster.max(f);
            }
            let ext_r = -r * (fx / 2.0 + m_z / w);
            let ext_l = -r * (fx / 2.0 - m_z / w);
            let kt_r = rp.right.torque_constant_nm_per_a * after.current_r_a;
            let kt_l = rp.left.torque_constant_nm_per_a * after.current_l_a;
            let motor_r = kt_r + imp.right.ripple_nm(before.theta_r_rad, kt_r);
            let motor_l = kt_l + imp.left.ripple_nm(before.theta_l_rad, kt_l);
            let rhs_r = motor_r - friction_formula(&rp.right, &imp.right, wr, motor_r) - ext_r;
            let rhs_l = motor_l - friction_formula(&rp.left, &imp.left, wl, motor_l) - ext_l;
            let a = r * r * (m / 4.0 + j / (w * w));
            let b = r * r * (m / 4.0 - j / (w * w));
            let lhs_r = (a + rp.right.inertia_kg_m2) * acc_r + b * acc_l;
            let lhs_l = b * acc_r + (a + rp.left.inertia_kg_m2) * acc_l;
            assert!(
                (lhs_r - rhs_r).abs() < 1e-6 * (1.0 + rhs_r.abs()),
                "R {lhs_r} vs {rhs_r}"
            );
            assert!(
                (lhs_l - rhs_l).abs() < 1e-6 * (1.0 + rhs_l.abs()),
                "L {lhs_l} vs {rhs_l}"
            );
            // The truth's contact point is where that force's line of action crosses x = d.
            let o = &p.objects[0];
            let f = o.force_on_robot_body_n;
            if f[0] < -1.0 {
                pushed += 1;
                max_lateral = max_lateral.max(f[1].abs());
                let m_obj = o.moment_on_robot_nm;
                let y_c = o.contact_lateral_m;
                assert!(
                    (d * f[1] - y_c * f[0] - m_obj).abs() < 1e-9 * (1.0 + m_obj.abs()),
                    "M_z = d·f_y − y_c·f_x"
                );
            }
        }
        assert!(
            pushed > 20_000,
            "it pushed for most of the run: {pushed} substeps"
        );
        assert!(
            max_lateral > 0.5,
            "and the turn produced a lateral force: {max_lateral} N"
        );
        assert!(max_caster > 0.7, "the caster resisted: {max_caster} N");
    }

    #[test]
    fn a_uniform_square_patch_has_the_known_mean_radius() {
        // Mean distance from the centre of a unit square: (√2 + ln(1 + √2))/6 ≈ 0.3826.
        let spec = ObjectSpec {
            mass_kg: 1.0,
            floor_mu: 0.4,
            half_depth_m: 0.5,
            half_width_m: 0.5,
            yaw_inertia_kg_m2: 1.0,
            world_x_m: 0.0,
            world_y_m: 0.0,
            heading_rad: 0.0,
        };
        let want = (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 6.0;
        assert!((spec.pressure_radius_m() - want).abs() < 1e-4);
    }

    #[test]
    fn floor_friction_of_a_free_box_stops_its_sliding_and_its_spinning() {
        // A box sliding and spinning on its own: the limit surface's wrench never exceeds
        // μ·m·g and μ·m·g·ρ, and brings both motions to rest.
        let spec = ObjectSpec {
            mass_kg: 2.0,
            floor_mu: 0.5,
            half_depth_m: 0.1,
            half_width_m: 0.15,
            yaw_inertia_kg_m2: ObjectSpec::uniform_box_inertia_kg_m2(2.0, 0.1, 0.15),
            world_x_m: 5.0,
            world_y_m: 5.0,
            heading_rad: 0.3,
        };
        let rho = spec.pressure_radius_m();
        let mut p = plant(vec![spec.clone()]);
        p.objects[0].vel_m_s = [0.5, 0.0];
        p.objects[0].omega_rad_s = 3.0;
        let g = 0.5 * GRAVITY_M_S2;
        let dt = 5e-5;
        for _ in 0..40_000 {
            let (v0, w0) = (p.objects[0].vel_m_s, p.objects[0].omega_rad_s);
            p.step(dt, 0.0, 0.0);
            let o = &p.objects[0];
            if o.stuck {
                // Entering the stick band zeroes what is left of the motion (< 2 mm/s).
                let band = p.contact_params().floor_stick_speed_m_s;
                assert!(v0[0].hypot(v0[1]) < band && (w0 * rho).abs() < band);
                continue;
            }
            let acc = (o.vel_m_s[0] - v0[0]).hypot(o.vel_m_s[1] - v0[1]) / dt;
            let alpha = (o.omega_rad_s - w0).abs() / dt;
            assert!(acc <= g * (1.0 + 1e-9), "deceleration {acc} ≤ μg");
            let alpha_max = g * spec.mass_kg * rho / spec.yaw_inertia_kg_m2;
            assert!(alpha <= alpha_max * (1.0 + 1e-9), "{alpha} ≤ {alpha_max}");
            // Friction never reverses a motion.
            assert!(o.vel_m_s[0] >= -1e-6 && o.omega_rad_s >= -1e-6);
        }
        let o = &p.objects[0];
        assert_eq!(
            (o.vel_m_s, o.omega_rad_s),
            ([0.0, 0.0], 0.0),
            "at rest: it sticks"
        );
        assert!(o.stuck && !o.engaged, "nothing touched it");
        assert_eq!(p.state, RobotState::default(), "the robot felt nothing");
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn inverse_solves_the_coefficient_matrix() {
        let a = [
            [8.0, 0.0, -1.0, -1.0],
            [0.0, 0.25, 0.1875, -0.1875],
            [0.08, -0.015, 0.05, 0.0],
            [0.08, 0.015, 0.0, 0.05],
        ];
        let inv = invert4(a).expect("regular");
        for (i, row) in a.iter().enumerate() {
            for j in 0..4 {
                let v: f64 = (0..4).map(|k| row[k] * inv[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-12, "({i},{j}) = {v}");
            }
        }
    }
}
