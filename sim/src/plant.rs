//! The physical robot: a Newton–Euler forward simulation, independent of the estimator.
//!
//! [`Plant`] integrates, with semi-implicit Euler at the substep the caller gives (≥ 10 kHz):
//!
//! * the platform as a rigid body (mass `M`, yaw inertia `J` about the axle midpoint, where the
//!   centre of gravity is), with the no-slip rolling constraint and no lateral slip;
//! * each wheel with its own inertia (wheel + gear + rotor, referred to the wheel), a motor torque
//!   `K_t·i`, and smooth Coulomb (`tanh`) plus viscous friction;
//! * each motor's current loop as a first-order lag towards the commanded current;
//! * pushed objects as point masses on the floor with Coulomb floor friction opposing the
//!   velocity of their own centre, in contact with the bumper through a stiff, unilateral
//!   spring–damper along the bumper normal (body x) and a stick–slip tangential spring (the
//!   object is held where it touched as long as the bumper friction allows).
//!
//! The unknowns of each substep are the platform accelerations `(v̇, ω̇)` and the two wheel
//! traction forces `(F_L, F_R)`. They come from four equations: the platform's linear and
//! angular momentum balance and each wheel's spin balance, tied by the rolling constraint
//! `θ̈_{L,R} = (v̇ ∓ ω̇·W/2)/r`. The coefficient matrix is constant, so it is inverted once.
//! Nothing here shares code with the estimator's wheel-space `M_w` model.
//!
//! [`Plant::with_imperfections`] adds what a real drive has on top of its rigid-body parameters
//! ([`Imperfections`]): torque ripple and cogging at a fixed number of cycles per wheel
//! revolution, a rolling resistance that varies with the distance each wheel has rolled, and
//! object floor friction that varies over the floor. Without it the plant is the ideal one.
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
        }
    }
}

/// Contact and floor model constants.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactParams {
    /// Bumper stiffness along its normal, N/m.
    pub normal_stiffness_n_per_m: f64,
    /// Bumper damping along its normal, N·s/m.
    pub normal_damping_n_s_per_m: f64,
    /// Tangential (holding) stiffness, N/m.
    pub tangential_stiffness_n_per_m: f64,
    /// Tangential damping, N·s/m.
    pub tangential_damping_n_s_per_m: f64,
    /// Friction coefficient between object and bumper (limits the tangential hold).
    pub bumper_friction: f64,
    /// Speed scale of the objects' smooth floor friction, m/s.
    pub floor_smoothing_m_s: f64,
    /// Gap beyond which an object no longer counts as in contact, m.
    pub release_gap_m: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            normal_stiffness_n_per_m: 1.0e5,
            normal_damping_n_s_per_m: 400.0,
            tangential_stiffness_n_per_m: 1.0e5,
            tangential_damping_n_s_per_m: 400.0,
            bumper_friction: 1.0,
            floor_smoothing_m_s: 0.01,
            release_gap_m: 0.002,
        }
    }
}

/// A pushable object as placed in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSpec {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Floor friction coefficient.
    pub floor_mu: f64,
    /// Lateral body coordinate y_c at which the bumper meets it, m (from_left = W/2 − y_c).
    pub lateral_m: f64,
    /// World position of the object's centre (at rest), m.
    pub world_x_m: f64,
    /// World position of the object's centre (at rest), m.
    pub world_y_m: f64,
}

/// A pushable object and its state.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Its specification.
    pub spec: ObjectSpec,
    /// World position, m.
    pub pos_m: [f64; 2],
    /// World velocity, m/s.
    pub vel_m_s: [f64; 2],
    /// Still in the world (false once lifted away).
    pub present: bool,
    /// In contact: from the first touch until the gap exceeds the release gap or it is lifted.
    pub engaged: bool,
    /// Tangential anchor: the lateral offset from `lateral_m` where the bumper holds it, m.
    anchor_m: Option<f64>,
    /// Force of the object on the robot in the body frame, N (last substep).
    pub force_on_robot_body_n: [f64; 2],
    /// Lateral body coordinate of the contact point, m (last substep).
    pub contact_lateral_m: f64,
    /// Acceleration from the last force evaluation, m/s² (world).
    pending_accel: [f64; 2],
}

impl Object {
    fn new(spec: ObjectSpec) -> Self {
        Self {
            pos_m: [spec.world_x_m, spec.world_y_m],
            vel_m_s: [0.0, 0.0],
            present: true,
            engaged: false,
            anchor_m: None,
            force_on_robot_body_n: [0.0, 0.0],
            contact_lateral_m: spec.lateral_m,
            pending_accel: [0.0, 0.0],
            spec,
        }
    }

    /// Magnitude of the contact force, N.
    pub fn force_n(&self) -> f64 {
        self.force_on_robot_body_n[0].hypot(self.force_on_robot_body_n[1])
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

/// Drive imperfections of one wheel (all torques referred to the wheel).
#[derive(Debug, Clone, PartialEq)]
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
    /// Amplitude of the rolling-resistance variation along the floor, N·m (added to Coulomb).
    pub rolling_nm: f64,
}

impl WheelImperfections {
    /// Ripple and cogging torque at wheel angle `theta_rad` for the motor torque `motor_nm`.
    pub fn ripple_nm(&self, theta_rad: f64, motor_nm: f64) -> f64 {
        let x = self.cycles_per_rev * (theta_rad - self.detent_rad);
        // −sin: the cogging torque pulls the wheel back towards the detent (stable at x = 0).
        motor_nm * self.ripple_fraction * (x + self.ripple_phase_rad).sin()
            - self.cogging_nm * x.sin()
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
#[derive(Debug, Clone, PartialEq)]
pub struct Imperfections {
    /// Left drive.
    pub left: WheelImperfections,
    /// Right drive.
    pub right: WheelImperfections,
    /// Floor irregularity.
    pub floor: FloorNoise,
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
    /// Wheel friction torques `(left, right)` of the last substep, N·m (floor variation included).
    pub friction_torque_nm: (f64, f64),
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

    /// Lift object `index` out of the world (explicit release).
    pub fn lift(&mut self, index: usize) {
        if let Some(o) = self.objects.get_mut(index) {
            o.present = false;
            o.engaged = false;
            o.anchor_m = None;
            o.force_on_robot_body_n = [0.0, 0.0];
        }
    }

    /// World → body rotation of a world vector.
    fn to_body(&self, w: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.state.heading_rad.sin_cos();
        [c * w[0] + s * w[1], -s * w[0] + c * w[1]]
    }

    /// Body → world rotation of a body vector.
    fn to_world(&self, b: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.state.heading_rad.sin_cos();
        [c * b[0] - s * b[1], s * b[0] + c * b[1]]
    }

    /// Position and velocity of object `o` relative to its bumper point `(d, y_c)`, body frame.
    fn relative(&self, o: &Object) -> ([f64; 2], [f64; 2]) {
        let st = &self.state;
        let bp = [self.params.bumper_offset_m, o.spec.lateral_m];
        let bp_w = self.to_world(bp);
        let rel_w = [
            o.pos_m[0] - (st.x_m + bp_w[0]),
            o.pos_m[1] - (st.y_m + bp_w[1]),
        ];
        // Velocity of the bumper point: v·x̂ + ω × r.
        let (s, c) = st.heading_rad.sin_cos();
        let vb_w = [
            st.v_m_s * c - st.omega_rad_s * bp_w[1],
            st.v_m_s * s + st.omega_rad_s * bp_w[0],
        ];
        let rel = self.to_body(rel_w);
        let dv = self.to_body([o.vel_m_s[0] - vb_w[0], o.vel_m_s[1] - vb_w[1]]);
        // Derivative in the rotating body frame: subtract ω × rel.
        let rel_dot = [
            dv[0] + st.omega_rad_s * rel[1],
            dv[1] - st.omega_rad_s * rel[0],
        ];
        (rel, rel_dot)
    }

    /// Contact forces of every object; returns (force on robot, body, N) and yaw moment, N·m.
    fn contact_forces(&mut self) -> ([f64; 2], f64) {
        let cp = self.contact.clone();
        let d = self.params.bumper_offset_m;
        let mut total = [0.0, 0.0];
        let mut moment = 0.0;
        for i in 0..self.objects.len() {
            if !self.objects[i].present {
                continue;
            }
            let (rel, rel_dot) = self.relative(&self.objects[i]);
            let o = &mut self.objects[i];
            let depth_m = -rel[0];
            // Only the object's own bumper patch can touch it (it is placed on this line).
            let on_patch = rel[1].abs() < 0.05 && depth_m < 0.05;
            let mut f_obj = [0.0, 0.0];
            if depth_m > 0.0 && on_patch {
                o.engaged = true;
                let normal_n = (cp.normal_stiffness_n_per_m * depth_m
                    - cp.normal_damping_n_s_per_m * rel_dot[0])
                    .max(0.0);
                let anchor = *o.anchor_m.get_or_insert(rel[1]);
                let spring_n = -cp.tangential_stiffness_n_per_m * (rel[1] - anchor);
                let trial_n = spring_n - cp.tangential_damping_n_s_per_m * rel_dot[1];
                let limit_n = cp.bumper_friction * normal_n;
                let tangential_n = if trial_n.abs() > limit_n {
                    // Slip: move the anchor so that the spring alone gives the limit.
                    let f = limit_n.copysign(trial_n);
                    o.anchor_m = Some(rel[1] + f / cp.tangential_stiffness_n_per_m);
                    f
                } else {
                    trial_n
                };
                f_obj = [normal_n, tangential_n];
            } else if o.engaged && (-depth_m > cp.release_gap_m || !on_patch) {
                o.engaged = false;
                o.anchor_m = None;
            }
            let f_robot = [-f_obj[0], -f_obj[1]];
            let y_contact = o.spec.lateral_m + rel[1];
            o.force_on_robot_body_n = f_robot;
            o.contact_lateral_m = y_contact;
            total[0] += f_robot[0];
            total[1] += f_robot[1];
            // M_z = x·f_y − y·f_x at the contact point (d, y_contact).
            moment += d * f_robot[1] - y_contact * f_robot[0];
            // The object's acceleration uses the force on it (in world frame); stored for `step`.
            let f_obj_w = {
                let (s, c) = self.state.heading_rad.sin_cos();
                [c * f_obj[0] - s * f_obj[1], s * f_obj[0] + c * f_obj[1]]
            };
            let o = &mut self.objects[i];
            let speed = o.vel_m_s[0].hypot(o.vel_m_s[1]);
            let mut a = [f_obj_w[0] / o.spec.mass_kg, f_obj_w[1] / o.spec.mass_kg];
            if speed > 1e-12 {
                let mu = match &self.imperfections {
                    Some(imp) => {
                        o.spec.floor_mu * imp.floor.object_mu_factor(o.pos_m[0], o.pos_m[1])
                    }
                    None => o.spec.floor_mu,
                };
                let fric = mu * GRAVITY_M_S2 * (speed / cp.floor_smoothing_m_s).tanh();
                a[0] -= fric * o.vel_m_s[0] / speed;
                a[1] -= fric * o.vel_m_s[1] / speed;
            }
            // Stash the acceleration in the velocity update below (semi-implicit Euler).
            o.pending_accel = a;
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
        let mut fric_l_nm = p.left.friction_nm(wl);
        let mut fric_r_nm = p.right.friction_nm(wr);
        if let Some(imp) = &self.imperfections {
            let r = p.wheel_radius_m;
            motor_l_nm += imp.left.ripple_nm(st.theta_l_rad, motor_l_nm);
            motor_r_nm += imp.right.ripple_nm(st.theta_r_rad, motor_r_nm);
            // Rolling resistance opposes the motion like the Coulomb term and varies along the
            // floor; at rest it is zero.
            fric_l_nm += imp.left.rolling_nm
                * imp.floor.wheel(0, st.theta_l_rad * r)
                * (wl / p.left.coulomb_smoothing_rad_s).tanh();
            fric_r_nm += imp.right.rolling_nm
                * imp.floor.wheel(1, st.theta_r_rad * r)
                * (wr / p.right.coulomb_smoothing_rad_s).tanh();
        }
        self.motor_torque_nm = (motor_l_nm, motor_r_nm);
        self.friction_torque_nm = (fric_l_nm, fric_r_nm);
        let drive_l_nm = motor_l_nm - fric_l_nm;
        let drive_r_nm = motor_r_nm - fric_r_nm;

        let (f_body, m_z) = self.contact_forces();
        let rhs = [f_body[0], m_z, drive_l_nm, drive_r_nm];
        let mut u = [0.0; 4];
        for (ui, row) in u.iter_mut().zip(&self.solve) {
            *ui = row.iter().zip(&rhs).map(|(a, b)| a * b).sum();
        }
        let [v_dot, omega_dot, f_l, f_r] = u;
        self.traction_n = (f_l, f_r);

        for o in self.objects.iter_mut().filter(|o| o.present) {
            o.vel_m_s[0] += o.pending_accel[0] * dt_s;
            o.vel_m_s[1] += o.pending_accel[1] * dt_s;
            o.pos_m[0] += o.vel_m_s[0] * dt_s;
            o.pos_m[1] += o.vel_m_s[1] * dt_s;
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

    /// Cross-check against docs/physics.md §2, a different formulation written out here: the
    /// Newton–Euler substeps must satisfy M_w·θ̈ = K_t·i − τ_f(ω) − τ_ext with
    /// τ_ext,R = −r(f_x/2 + M_z/W), τ_ext,L = −r(f_x/2 − M_z/W), while turning and pushing.
    #[test]
    fn dynamics_match_the_wheel_space_model_of_physics_md() {
        let rp = RobotParams::reference();
        let (r, w) = (rp.wheel_radius_m, rp.track_width_m);
        let (m, j) = (rp.mass_kg, rp.yaw_inertia_kg_m2);
        let object = ObjectSpec {
            mass_kg: 3.0,
            floor_mu: 0.4,
            lateral_m: 0.05,
            world_x_m: rp.bumper_offset_m + 0.02,
            world_y_m: 0.05,
        };
        let mut p = plant(vec![object]);
        let dt = 5e-5;
        let mut pushed = 0;
        let mut max_lateral: f64 = 0.0;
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
            let o = &p.objects[0];
            let [fx, fy] = o.force_on_robot_body_n;
            let m_z = rp.bumper_offset_m * fy - o.contact_lateral_m * fx;
            let ext_r = -r * (fx / 2.0 + m_z / w);
            let ext_l = -r * (fx / 2.0 - m_z / w);
            let rhs_r = rp.right.torque_constant_nm_per_a * after.current_r_a
                - rp.right.friction_nm(wr)
                - ext_r;
            let rhs_l = rp.left.torque_constant_nm_per_a * after.current_l_a
                - rp.left.friction_nm(wl)
                - ext_l;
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
            if fx < -1.0 {
                pushed += 1;
                max_lateral = max_lateral.max(fy.abs());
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
