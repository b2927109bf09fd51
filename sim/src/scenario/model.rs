//! The scenario types: a [`Scenario`] (its profile, boxes, true robot, bumper and stream), the
//! boxes before placement ([`ObjectPlan`]), the stream's imperfections ([`StreamNoise`]), and
//! the [`ScenarioSet`] and [`ScenarioKind`] a registered scenario belongs to.

use super::{Profile, Realism, Robot};
use crate::plant::{ContactParams, ObjectSpec, RobotParams};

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

/// A complete scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Its name, one of [`REGISTRY`](super::REGISTRY)'s.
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
    /// Driven by commands (`$CMD1`/`$STOP`, [`crate::Simulator::command`]) through the
    /// firmware's speed loop instead of following [`Scenario::profile`], which then only places
    /// the boxes ([`super::COMMANDED`]).
    pub commanded: bool,
}

/// Which use a scenario is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioSet {
    /// Estimator developers may tune on it.
    Tuning,
    /// The registry's scored set (called held-out until docs/decisions/0002): looked at after
    /// each choice, never to make one. It was looked at so often that its figures are
    /// optimistic.
    Validation,
    /// The generated held-out set ([`super::generated::held_out`]): scored once per release,
    /// never looked at to choose a model, never cloned.
    HeldOut,
    /// A free-motion run for identifying a robot (`cpe-estimator calibrate`).
    Calibration,
}

/// What a scenario exercises (a validation scenario's tuning siblings are of the same kind).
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
    /// A contact that creeps along the bumper while the lateral force stays below the bumper's
    /// friction limit (a face that gives way, a floor that falls sideways).
    Creep,
    /// A deep box on a tight arc that bears on one corner of its face.
    Corner,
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
            commanded: false,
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
    pub(super) fn lossy(mut self) -> Self {
        self.stream.corrupt_prob = 0.0005;
        self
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
