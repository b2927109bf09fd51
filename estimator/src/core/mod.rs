//! The pure estimation core: one [`Estimator`] per robot turns raw MBED [`Sample`]s into
//! torques, a dead-reckoned pose and a contact estimate. No I/O, no clock, no async: time comes
//! only from the samples' own `t_us`, and the per-sample path does not allocate.
//!
//! Data flow of [`Estimator::step`]:
//! 1. [`unwrap::Unwrapper`]: seq / t_us / encoder counters → monotonic values, Δt, lost samples,
//!    restarts;
//! 2. [`kinematics`]: wheel speeds → body velocity, dead reckoning (midpoint heading);
//! 3. [`observer`]: one of three pipelines ([`PipelineKind`]) → per-wheel reaction torques, using
//!    the [`dynamics::Model`] (M_w, K_t, friction) of the nominal config;
//! 4. [`contact::ContactEstimator`]: re-zeroing, gate, least squares, curve correction →
//!    [`ContactMsg`].
//!
//! [`identify`] is the core's other pure part: the drive-parameter fit behind
//! `cpe-estimator calibrate`, from a capture's samples and the nominal config.
//!
//! Wheel order inside the core is [R, L]; the messages speak left/right.

pub mod contact;
pub mod dynamics;
pub mod identify;
pub mod kinematics;
pub mod observer;
pub mod unwrap;

use cpe_protocol::config::RobotConfig;
use cpe_protocol::msg::{ContactMsg, PoseMsg, TorqueMsg, WheelTorque};
use cpe_protocol::wire::Sample;
use nalgebra::Vector2;

use self::contact::{ContactEstimator, ContactParams, EntryTest, PositionMethod};
use self::dynamics::{Model, L, R};
use self::kinematics::DeadReckoning;
use self::observer::coupled::CoupledObserver;
use self::observer::kalman::KalmanObserver;
use self::observer::paper::PaperObserver;
use self::observer::{ObsInput, ObsOutput, Observer};
use self::unwrap::{StepKind, Unwrapper};

pub use cpe_protocol::config::PipelineKind;

/// Standard gravity, m/s².
const GRAVITY_M_S2: f64 = 9.80665;

/// What one [`Estimator::step`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Torques per wheel.
    pub torque: TorqueMsg,
    /// Dead-reckoned pose.
    pub pose: PoseMsg,
    /// Contact estimate.
    pub contact: ContactMsg,
    /// Samples lost (seq gap) just before this one.
    pub lost_before: u64,
}

/// Running counters of one estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Stats {
    /// Samples stepped.
    pub samples: u64,
    /// Samples lost, from seq gaps.
    pub lost: u64,
    /// Times the estimator restarted (large time gap, seq going backwards).
    pub resets: u64,
    /// Contacts detected.
    pub contacts: u64,
}

/// The observer of the chosen pipeline (static dispatch, no heap; one per robot, so the size
/// difference between variants does not matter).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum AnyObserver {
    Paper(PaperObserver),
    Coupled(CoupledObserver),
    Kalman(KalmanObserver),
}

impl AnyObserver {
    // A match, not `&mut dyn Observer`: each arm inlines into `step`.
    #[inline]
    fn start(&mut self, motor_nm: &Vector2<f64>) {
        match self {
            Self::Paper(o) => o.start(motor_nm),
            Self::Coupled(o) => o.start(motor_nm),
            Self::Kalman(o) => o.start(motor_nm),
        }
    }

    #[inline]
    fn update(&mut self, inp: &ObsInput) -> ObsOutput {
        match self {
            Self::Paper(o) => o.update(inp),
            Self::Coupled(o) => o.update(inp),
            Self::Kalman(o) => o.update(inp),
        }
    }
}

/// One robot's estimator.
#[derive(Debug, Clone)]
pub struct Estimator {
    pipeline: PipelineKind,
    model: Model,
    unwrap: Unwrapper,
    observer: AnyObserver,
    contact: ContactEstimator,
    pose: DeadReckoning,
    /// Counts since the state started, [R, L].
    counts: [i64; 2],
    stats: Stats,
}

impl Estimator {
    /// A fresh estimator for one robot.
    pub fn new(cfg: &RobotConfig, pipeline: PipelineKind) -> Self {
        let model = Model::new(cfg);
        let e = &cfg.estimator;
        let paper = pipeline == PipelineKind::Paper;
        // The paper baseline has its own best-tuned bandwidths (see ESTIMATOR.md).
        let (g_rad_s, out_rad_s) = if paper {
            (e.paper_observer_gain_rad_s, e.paper_output_filter_rad_s)
        } else {
            (e.observer_gain_rad_s, e.output_filter_rad_s)
        };
        let observer = match pipeline {
            PipelineKind::Paper => {
                AnyObserver::Paper(PaperObserver::new(model.clone(), g_rad_s, out_rad_s))
            }
            PipelineKind::Coupled => {
                AnyObserver::Coupled(CoupledObserver::new(model.clone(), g_rad_s, out_rad_s))
            }
            PipelineKind::Kalman => AnyObserver::Kalman(KalmanObserver::new(
                model.clone(),
                e.current_noise_ma,
                e.kalman_torque_rw_nm2_s,
                e.kalman_moment_rw_nm2_s,
            )),
        };
        let params = ContactParams {
            track_width_m: model.track_width_m,
            wheel_radius_m: model.wheel_radius_m,
            bumper_offset_m: model.bumper_offset_m,
            min_force_n: e.min_contact_force_n,
            enter_sigmas: 6.0,
            noise_floor_n: 0.05,
            exit_ratio: 0.5,
            enter_dwell_s: 0.010,
            exit_dwell_s: 0.020,
            entry: if pipeline == PipelineKind::Kalman {
                EntryTest::Cusum
            } else {
                EntryTest::Dwell
            },
            method: if paper {
                PositionMethod::Instant
            } else {
                PositionMethod::Tracking
            },
            object_depth_m: e.object_depth_m,
            object_depth_std_m: e.object_depth_std_m,
            inertia_lever_per_v2: e
                .object_floor_mu
                .map_or(0.0, |mu| 1.0 / (mu * GRAVITY_M_S2)),
            bumper_mu: e.bumper_friction.unwrap_or(0.0),
            bumper_mu_std: e.bumper_friction_std,
            slide_rw_m2_s: e.contact_slide_rw_m2_s,
            yaw_inertia_std_kg_m2: e.yaw_inertia_std_kg_m2,
            torque_ratio_std: e.torque_ratio_std,
            onset_holdoff_s: e.onset_holdoff_s,
            noise_corr_s: 1.0 / out_rad_s,
            noise_tc_s: 0.3,
            rezero: !paper,
            rezero_tc_s: 1.0,
            curve_correction: !paper && e.curve_correction,
        };
        Self {
            pipeline,
            model,
            unwrap: Unwrapper::new(),
            observer,
            contact: ContactEstimator::new(params),
            pose: DeadReckoning::default(),
            counts: [0, 0],
            stats: Stats::default(),
        }
    }

    /// The pipeline this estimator runs.
    pub fn pipeline(&self) -> PipelineKind {
        self.pipeline
    }

    /// The nominal model it uses.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Start over as if no sample had been seen (counters are kept).
    pub fn reset(&mut self) {
        self.unwrap.clear();
        self.restart_state();
        self.pose = DeadReckoning::default();
    }

    fn restart_state(&mut self) {
        self.counts = [0, 0];
        self.contact.reset();
        self.observer.start(&Vector2::zeros());
    }

    /// Process one sample.
    pub fn step(&mut self, s: &Sample) -> Output {
        self.stats.samples += 1;
        let tick = self.unwrap.push(s);
        self.stats.lost += tick.lost_before;
        let motor_nm = self.model.motor_nm(s.i_r_ma, s.i_l_ma);
        let command_nm = self.model.command_nm(s.iref_r_ma, s.iref_l_ma);
        let t_s = tick.t_s;
        let seq = tick.seq;

        let (obs, contact, v_m_s, yaw_rad_s) = match tick.kind {
            StepKind::Start => {
                if tick.reset {
                    self.stats.resets += 1;
                }
                self.restart_state();
                (ObsOutput::default(), None, 0.0, 0.0)
            }
            StepKind::Step => {
                self.counts[R] += tick.dcounts[R];
                self.counts[L] += tick.dcounts[L];
                let q = self.model.rad_per_count;
                let dtheta =
                    Vector2::new(tick.dcounts[R] as f64 * q[R], tick.dcounts[L] as f64 * q[L]);
                let theta =
                    Vector2::new(self.counts[R] as f64 * q[R], self.counts[L] as f64 * q[L]);
                let (ds_m, dphi_rad) = self.model.body_motion(dtheta[R], dtheta[L]);
                self.pose.advance(ds_m, dphi_rad);
                // 1/Δt once for the speeds and the contact's rates (a step's Δt is ≥ 1 µs: the
                // unwrapper restarts on a zero or backwards one).
                let inv_dt = 1.0 / tick.dt_s.max(1e-6);
                let inp = ObsInput {
                    dt_s: tick.dt_s,
                    omega_rad_s: dtheta * inv_dt,
                    theta_rad: theta,
                    motor_nm,
                };
                let obs = self.observer.update(&inp);
                let (v, yaw) = self
                    .model
                    .body_motion(obs.omega_rad_s[R], obs.omega_rad_s[L]);
                let c = self
                    .contact
                    .update(&obs.reaction_nm, tick.dt_s, inv_dt, v, yaw);
                if c.entered {
                    self.stats.contacts += 1;
                }
                (obs, Some(c), v, yaw)
            }
        };

        let offset = self.contact.offset_nm();
        let reaction = contact.map_or(Vector2::zeros(), |c| c.reaction_nm);
        let wheel = |i: usize| WheelTorque {
            command_nm: command_nm[i],
            disturbance_nm: obs.disturbance_nm[i] - offset[i],
            reaction_nm: reaction[i],
        };
        let c = contact.unwrap_or_default();
        // One literal, not `Output::default()` patched field by field: the overlapping stores
        // of the default, read back at once, stalled store forwarding (10 % of the step).
        Output {
            torque: TorqueMsg {
                t_s,
                seq,
                left: wheel(L),
                right: wheel(R),
            },
            pose: PoseMsg {
                t_s,
                seq,
                x_m: self.pose.x_m,
                y_m: self.pose.y_m,
                heading_rad: self.pose.heading_rad,
                v_m_s,
                omega_rad_s: yaw_rad_s,
            },
            contact: ContactMsg {
                t_s,
                seq,
                in_contact: c.in_contact,
                force_n: c.force_n,
                force_magnitude_n: c.force_magnitude_n,
                from_left_m: c.from_left_m,
                from_right_m: c.from_left_m.map(|x| self.model.track_width_m - x),
                std_m: c.std_m,
                object_depth_m: c.object_depth_m,
                object_depth_std_m: c.object_depth_std_m,
            },
            lost_before: tick.lost_before,
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> Stats {
        self.stats
    }
}

#[cfg(test)]
mod tests;
