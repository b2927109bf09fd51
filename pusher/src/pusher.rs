//! The pushing controller's state machine: approach → push ⇄ recover → done, or failed.

use crate::dither::{Dither, DitherConfig};
use crate::law::{self, Law, LawGains, Situation, StableBound};
use crate::limits::{limit, Twist};
use crate::path::{dir, left, wrap, Path, Vec2};
use cpe_protocol::command::LimitsConfig;
use cpe_protocol::config::RobotConfig;
use cpe_protocol::msg::{ContactMsg, PoseMsg};
use cpe_protocol::push::{BoxEstimate, PathError, PathMsg, PushMode, PushMsg};
use serde::{Deserialize, Serialize};

/// Everything the pusher is told: the robot's geometry and limits, the law and its gains, and the
/// thresholds of its modes. [`PusherConfig::for_robot`] fills it from a robot config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PusherConfig {
    /// The steering law.
    pub law: Law,
    /// Its gains.
    pub gains: LawGains,
    /// Where the stable-pushing bound applies.
    pub stable_bound: StableBound,
    /// W, m.
    pub track_width_m: f64,
    /// d, forward from the axle to the bumper line, m.
    pub bumper_offset_m: f64,
    /// Half the bumper's width, m: it spans body y ∈ [−h, h].
    pub bumper_half_width_m: f64,
    /// `[limits]`: never commanded beyond.
    pub limits: LimitsConfig,
    /// Pushing speed, m/s (a path's `speed_m_s` replaces it).
    pub speed_m_s: f64,
    /// Speed towards the box, m/s.
    pub approach_speed_m_s: f64,
    /// With no contact once the bumper's centre is this far past the path's start, the approach
    /// fails, m.
    pub approach_overrun_m: f64,
    /// A contact counts once it has lasted this long, s.
    pub contact_confirm_s: f64,
    /// A contact counts as lost once it has been gone this long, s.
    pub lost_confirm_s: f64,
    /// The bumper's middle band: |contact offset from the bumper's centre| ≤ this, m.
    pub middle_band_m: f64,
    /// Out of the band this long starts a recovery, s.
    pub band_confirm_s: f64,
    /// Out of the band counts only with a `std_m` below this, m.
    pub band_max_std_m: f64,
    /// For this long after a contact begins the box is taken to be turning flush (a box met
    /// with a corner turns until its face lies on the bumper): the robot holds the path's
    /// direction and the band is not checked, s.
    pub settle_s: f64,
    /// Reversing speed when backing off, m/s.
    pub backoff_speed_m_s: f64,
    /// The bumper backs off this far behind the box's face, m ...
    pub backoff_m: f64,
    /// ... plus this much per metre of sideways shift the re-approach needs ...
    pub backoff_per_shift: f64,
    /// ... and at most this far, m.
    pub backoff_max_m: f64,
    /// Speed of the re-approach, m/s.
    pub reapproach_speed_m_s: f64,
    /// Approach and re-approach: the bumper's approach angle to its line is atan(k·e), per m.
    pub approach_gain_per_m: f64,
    /// Where the path turns ahead, the re-approach puts the box this far to the inside of the
    /// bumper's centre (a box slides outwards on a turn), m.
    pub inside_bias_m: f64,
    /// A recovery brings the box this far inside the band's edge (not to its centre: the
    /// smaller the shift, the quicker the manoeuvre), m.
    pub recentre_margin_m: f64,
    /// While backing off, the heading may turn this far from the box's to shift the bumper
    /// sideways, rad.
    pub backoff_max_turn_rad: f64,
    /// While backing off, the heading turns towards the re-approach's line at this rate per
    /// radian of error, 1/s.
    pub backoff_gain_per_s: f64,
    /// More recoveries than this fail the push.
    pub max_recoveries: u32,
    /// Done when the box's centre is this close to the path's end, along it, m.
    pub done_tolerance_m: f64,
    /// The box is brought to rest at the end at this deceleration, m/s².
    pub stop_decel_m_s2: f64,
    /// The box's half-depth where the contact gives none, m.
    pub object_depth_m: f64,
    /// Its standard error, m.
    pub object_depth_std_m: f64,
    /// The bumper's friction against the boxes, for the stable-pushing region.
    pub bumper_friction: f64,
    /// A `std_m` of this halves the corrections, m.
    pub caution_std_m: f64,
    /// The slowest a wide `std_m` makes the push, as a fraction of its speed.
    pub min_speed_fraction: f64,
    /// The robot's measured twist is smoothed over this time constant, s.
    pub twist_smoothing_s: f64,
    /// Turning less than half the commanded yaw rate for this long while the box sits on the
    /// outside of the turn (the wheel on the box's side at its current limit: a heavy box off
    /// the centre) starts a recovery that re-centres it, s.
    pub stall_s: f64,
    /// The depth dither.
    pub dither: DitherConfig,
    /// With no new pose for this long the robot stops (and resumes when poses come back), s.
    pub stale_s: f64,
}

impl Default for PusherConfig {
    fn default() -> Self {
        Self {
            law: Law::Curvature,
            gains: LawGains::default(),
            stable_bound: StableBound::Path,
            track_width_m: 0.375,
            bumper_offset_m: 0.2,
            bumper_half_width_m: 0.3,
            limits: LimitsConfig::default(),
            speed_m_s: 0.25,
            approach_speed_m_s: 0.2,
            approach_overrun_m: 0.15,
            contact_confirm_s: 0.05,
            lost_confirm_s: 0.1,
            middle_band_m: 0.2,
            band_confirm_s: 0.2,
            band_max_std_m: 0.04,
            settle_s: 1.0,
            backoff_speed_m_s: 0.4,
            backoff_m: 0.1,
            backoff_per_shift: 0.5,
            backoff_max_m: 0.16,
            reapproach_speed_m_s: 0.3,
            approach_gain_per_m: 8.0,
            inside_bias_m: 0.05,
            recentre_margin_m: 0.15,
            backoff_max_turn_rad: 0.2,
            backoff_gain_per_s: 4.0,
            max_recoveries: 10,
            done_tolerance_m: 0.02,
            stop_decel_m_s2: 0.3,
            object_depth_m: 0.15,
            object_depth_std_m: 0.1,
            bumper_friction: 0.25,
            caution_std_m: 0.03,
            min_speed_fraction: 0.5,
            twist_smoothing_s: 0.1,
            stall_s: 1.0,
            dither: DitherConfig::default(),
            stale_s: 0.3,
        }
    }
}

impl PusherConfig {
    /// The defaults for robot `cfg`: its geometry, `[limits]`, and the `[estimator]`'s depth prior
    /// and bumper friction where it gives them.
    pub fn for_robot(cfg: &RobotConfig) -> Self {
        let e = &cfg.estimator;
        Self {
            track_width_m: cfg.robot.track_width_m,
            bumper_offset_m: cfg.robot.bumper_offset_m,
            limits: cfg.limits,
            object_depth_m: e.object_depth_m,
            object_depth_std_m: e.object_depth_std_m,
            bumper_friction: e.bumper_friction.unwrap_or(Self::default().bumper_friction),
            ..Self::default()
        }
    }
}

/// Why a pusher cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PusherError {
    /// The path.
    #[error(transparent)]
    Path(#[from] PathError),
    /// A config value.
    #[error("pusher config: {0}: {1}")]
    Config(&'static str, String),
}

/// The path errors of the box's estimated centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PathErrors {
    /// Signed distance from the path, m, positive to the left.
    pub lateral_m: f64,
    /// The robot's heading minus the path's direction at the box, rad.
    pub heading_rad: f64,
}

/// One tick's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// The twist to command, within `[limits]`.
    pub twist: Twist,
    /// The mode after this tick.
    pub mode: PushMode,
    /// Path progress of the box's estimated centre, 0–1.
    pub progress: f64,
    /// The same as arc length, m.
    pub s_m: f64,
    /// The path's length, m.
    pub length_m: f64,
    /// The box's path errors (none before the first contact).
    pub errors: Option<PathErrors>,
    /// The box estimate (none before the first contact).
    pub box_estimate: Option<BoxEstimate>,
    /// Recoveries so far.
    pub recoveries: u32,
    /// Whether the depth dither is on.
    pub dither: bool,
    /// Why the pusher is done or failed.
    pub reason: Option<&'static str>,
}

impl Output {
    /// The `cpe/<robot>/push` message of this tick at time `t_s`.
    pub fn to_msg(&self, t_s: f64) -> PushMsg {
        PushMsg {
            t_s,
            mode: self.mode,
            progress: self.progress,
            s_m: self.s_m,
            length_m: self.length_m,
            lateral_error_m: self.errors.map(|e| e.lateral_m),
            heading_error_rad: self.errors.map(|e| e.heading_rad),
            box_estimate: self.box_estimate,
            recoveries: self.recoveries,
            dither: self.dither,
            v_m_s: self.twist.v_m_s,
            omega_rad_s: self.twist.omega_rad_s,
            reason: self.reason.map(str::to_owned),
            path: None,
        }
    }
}

/// The largest correction from the centre of pressure to the box's centre line, m.
const MAX_COP_SHIFT_M: f64 = 0.15;

/// A box estimate with what the law needs of it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Seen {
    centre: Vec2,
    /// Where the box's centre line meets its face: on the bumper line, whatever the depth.
    face: Vec2,
    heading_rad: f64,
    offset_m: f64,
    depth_m: f64,
    depth_std_m: f64,
    std_m: f64,
    from_left_m: f64,
}

/// Where a recovery is in its manoeuvre.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Reversing until the bumper is `backoff_m` behind the face.
    Backoff,
    /// Driving the bumper's centre along the line onto the face, waiting for the contact.
    Reapproach,
}

/// A recovery's plan, fixed when it starts from the last estimate in contact.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Recovery {
    /// Where the bumper's centre is to meet the face.
    target: Vec2,
    /// The face's normal (the box's heading).
    heading_rad: f64,
    /// How far behind the face the bumper backs off, m.
    backoff_m: f64,
    /// The line the bumper's centre re-approaches along, fixed when the backoff ends (its
    /// heading, rad).
    line_rad: f64,
    phase: Phase,
}

/// The pushing controller. Sans-IO: [`Pusher::tick`] takes the time and the newest estimates and
/// returns the command; it reads no clock and does no I/O.
#[derive(Debug, Clone)]
pub struct Pusher {
    path: Path,
    cfg: PusherConfig,
    mode: PushMode,
    reason: Option<&'static str>,
    last_t_s: Option<f64>,
    last_twist: Twist,
    s_hint_m: f64,
    recoveries: u32,
    contact_since_s: Option<f64>,
    lost_since_s: Option<f64>,
    band_since_s: Option<f64>,
    push_since_s: f64,
    seen: Option<Seen>,
    recovery: Option<Recovery>,
    dither: Dither,
    pose_t_s: f64,
    pose_changed_s: f64,
    /// The measured twist, smoothed.
    measured: Twist,
    stall_since_s: Option<f64>,
}

impl Pusher {
    /// A pusher for `path` with `cfg`, in approach.
    pub fn new(path: &PathMsg, mut cfg: PusherConfig) -> Result<Self, PusherError> {
        let geometry = Path::from_msg(path)?;
        cfg.limits
            .validate()
            .map_err(|(k, p)| PusherError::Config("limits", format!("{k}: {p}")))?;
        for (k, v) in [
            ("track_width_m", cfg.track_width_m),
            ("bumper_offset_m", cfg.bumper_offset_m),
            ("bumper_half_width_m", cfg.bumper_half_width_m),
            ("speed_m_s", cfg.speed_m_s),
            ("approach_speed_m_s", cfg.approach_speed_m_s),
            ("backoff_speed_m_s", cfg.backoff_speed_m_s),
            ("reapproach_speed_m_s", cfg.reapproach_speed_m_s),
            ("middle_band_m", cfg.middle_band_m),
            ("bumper_friction", cfg.bumper_friction),
            ("caution_std_m", cfg.caution_std_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(PusherError::Config(k, format!("must be positive, got {v}")));
            }
        }
        if let Some(v) = path.speed_m_s {
            cfg.speed_m_s = v;
        }
        Ok(Self {
            path: geometry,
            cfg,
            mode: PushMode::Approach,
            reason: None,
            last_t_s: None,
            last_twist: Twist::ZERO,
            s_hint_m: 0.0,
            recoveries: 0,
            contact_since_s: None,
            lost_since_s: None,
            band_since_s: None,
            push_since_s: 0.0,
            seen: None,
            recovery: None,
            dither: Dither::default(),
            pose_t_s: f64::NAN,
            pose_changed_s: 0.0,
            measured: Twist::ZERO,
            stall_since_s: None,
        })
    }

    /// The path's geometry.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The config in force.
    pub fn config(&self) -> &PusherConfig {
        &self.cfg
    }

    /// The mode.
    pub fn mode(&self) -> PushMode {
        self.mode
    }

    fn finish(&mut self, mode: PushMode, reason: &'static str) {
        self.mode = mode;
        self.reason = Some(reason);
        self.recovery = None;
        self.dither.reset();
    }

    /// The box estimate of a contact, if it has a position.
    fn see(&self, pose: &PoseMsg, contact: &ContactMsg) -> Option<Seen> {
        if !contact.in_contact {
            return None;
        }
        let from_left_m = contact.from_left_m.filter(|x| x.is_finite())?;
        let std_m = contact.std_m.filter(|s| s.is_finite()).unwrap_or(0.05);
        let (depth_m, depth_std_m) = match (contact.object_depth_m, contact.object_depth_std_m) {
            (Some(a), Some(s)) if a.is_finite() && s.is_finite() => (a.max(0.0), s.max(0.0)),
            _ => (self.cfg.object_depth_m, self.cfg.object_depth_std_m),
        };
        // The contact is the centre of pressure: on a curve it sits λ·T(a) from the box's
        // centre line, towards the outside (λ from the measured twist).
        let cop_m = 0.5 * self.cfg.track_width_m - from_left_m;
        let Twist {
            v_m_s: v,
            omega_rad_s: w,
        } = self.measured;
        let lambda = if v > 0.05 { w / (v - w * cop_m) } else { 0.0 };
        let shift_m = (lambda * law::cop_lever_m2(self.cfg.bumper_offset_m, depth_m))
            .clamp(-MAX_COP_SHIFT_M, MAX_COP_SHIFT_M);
        let offset_m = cop_m + shift_m;
        let axle = Vec2::new(pose.x_m, pose.y_m);
        Some(Seen {
            face: law::box_centre(axle, pose.heading_rad, self.cfg.bumper_offset_m, offset_m),
            centre: law::box_centre(
                axle,
                pose.heading_rad,
                self.cfg.bumper_offset_m + depth_m,
                offset_m,
            ),
            heading_rad: pose.heading_rad,
            offset_m,
            depth_m,
            depth_std_m,
            std_m,
            from_left_m,
        })
    }

    /// One control tick at `now_s` with the newest pose and contact estimates.
    pub fn tick(&mut self, now_s: f64, pose: &PoseMsg, contact: &ContactMsg) -> Output {
        let dt_s = self.last_t_s.map_or(0.0, |t| now_s - t);
        if self
            .last_t_s
            .is_some_and(|t| dt_s > self.cfg.limits.command_timeout_s && t < now_s)
        {
            // So long without a tick that the bridge's watchdog stopped the wheels.
            self.last_twist = Twist::ZERO;
        }
        if now_s.is_finite() && self.last_t_s.is_none_or(|t| now_s > t) {
            self.last_t_s = Some(now_s);
        }
        if pose.t_s != self.pose_t_s {
            self.pose_t_s = pose.t_s;
            self.pose_changed_s = now_s;
        }
        let pose_ok = [pose.x_m, pose.y_m, pose.heading_rad]
            .iter()
            .all(|v| v.is_finite());
        let stale = !pose_ok || now_s - self.pose_changed_s > self.cfg.stale_s;
        if pose.v_m_s.is_finite() && pose.omega_rad_s.is_finite() && dt_s > 0.0 {
            let alpha = 1.0 - (-dt_s / self.cfg.twist_smoothing_s.max(1e-3)).exp();
            self.measured.v_m_s += alpha * (pose.v_m_s - self.measured.v_m_s);
            self.measured.omega_rad_s += alpha * (pose.omega_rad_s - self.measured.omega_rad_s);
        }

        let seen = if pose_ok {
            self.see(pose, contact)
        } else {
            None
        };
        // The contact's age and loss, debounced.
        if seen.is_some() {
            self.contact_since_s.get_or_insert(now_s);
            self.lost_since_s = None;
        } else {
            self.contact_since_s = None;
            self.lost_since_s.get_or_insert(now_s);
        }
        let confirmed = self
            .contact_since_s
            .is_some_and(|t| now_s - t >= self.cfg.contact_confirm_s);
        let lost = self
            .lost_since_s
            .is_some_and(|t| now_s - t >= self.cfg.lost_confirm_s);

        let axle = Vec2::new(pose.x_m, pose.y_m);
        let heading = pose.heading_rad;
        let want = if stale || self.mode.is_final() {
            Twist::ZERO
        } else {
            match self.mode {
                PushMode::Approach => self.approach(now_s, axle, heading, confirmed),
                PushMode::Push => self.push(now_s, dt_s, axle, heading, seen, lost),
                PushMode::Recover => self.recover(now_s, axle, heading, confirmed),
                PushMode::Done | PushMode::Failed => Twist::ZERO,
            }
        };
        let want = if self.mode.is_final() {
            Twist::ZERO
        } else {
            want
        };
        let twist = limit(
            &self.cfg.limits,
            self.cfg.track_width_m,
            self.last_twist,
            want,
            dt_s,
        );
        self.last_twist = twist;
        self.output(twist, heading)
    }

    fn output(&self, twist: Twist, heading_rad: f64) -> Output {
        let length_m = self.path.length_m();
        let (errors, box_estimate) = match &self.seen {
            Some(b) => {
                let j = self.path.project(b.centre, Some(self.window()));
                (
                    Some(PathErrors {
                        lateral_m: j.lateral_m,
                        heading_rad: wrap(heading_rad - j.heading_rad),
                    }),
                    Some(BoxEstimate {
                        x_m: b.centre.x,
                        y_m: b.centre.y,
                        heading_rad: b.heading_rad,
                        from_left_m: b.from_left_m,
                        std_m: b.std_m,
                        depth_m: b.depth_m,
                        depth_std_m: b.depth_std_m,
                        live: self.mode == PushMode::Push && self.lost_since_s.is_none(),
                    }),
                )
            }
            None => (None, None),
        };
        Output {
            twist,
            mode: self.mode,
            progress: (self.s_hint_m / length_m).clamp(0.0, 1.0),
            s_m: self.s_hint_m,
            length_m,
            errors,
            box_estimate,
            recoveries: self.recoveries,
            dither: self.dither.is_on(),
            reason: self.reason,
        }
    }

    /// The arc lengths the box's projection is looked for in: behind and ahead of the last.
    fn window(&self) -> (f64, f64) {
        (self.s_hint_m - 0.3, self.s_hint_m + 0.6)
    }

    /// The curvature that brings the bumper's centre onto the line through `target` along
    /// `line_heading_rad`.
    fn to_line(&self, axle: Vec2, heading: f64, target: Vec2, line_heading_rad: f64) -> f64 {
        let bumper = axle + dir(heading) * self.cfg.bumper_offset_m;
        let e = (bumper - target).dot(&left(line_heading_rad));
        law::point_curvature(
            heading,
            line_heading_rad,
            e,
            self.cfg.approach_gain_per_m,
            0.7,
            self.cfg.bumper_offset_m,
            0.0,
        )
    }

    fn approach(&mut self, now_s: f64, axle: Vec2, heading: f64, confirmed: bool) -> Twist {
        if confirmed {
            self.start_push(now_s);
            return self.last_twist;
        }
        let start = self.path.point_at(0.0);
        let h0 = self.path.heading_at(0.0);
        let bumper = axle + dir(heading) * self.cfg.bumper_offset_m;
        if (bumper - start).dot(&dir(h0)) > self.cfg.approach_overrun_m {
            self.finish(PushMode::Failed, "no contact on the approach");
            return Twist::ZERO;
        }
        let v = self.cfg.approach_speed_m_s;
        Twist {
            v_m_s: v,
            omega_rad_s: v * self.to_line(axle, heading, start, h0),
        }
    }

    fn start_push(&mut self, now_s: f64) {
        self.mode = PushMode::Push;
        self.push_since_s = now_s;
        self.band_since_s = None;
        self.recovery = None;
        self.dither.reset();
    }

    fn push(
        &mut self,
        now_s: f64,
        dt_s: f64,
        axle: Vec2,
        heading: f64,
        seen: Option<Seen>,
        lost: bool,
    ) -> Twist {
        let Some(b) = seen else {
            if lost {
                self.start_recovery(axle, heading);
                return self.recover(now_s, axle, heading, false);
            }
            // A gap shorter than the loss's debounce: carry on as before.
            return self.last_twist;
        };
        self.seen = Some(b);
        let proj = self.path.project(b.centre, Some(self.window()));
        self.s_hint_m = proj.s_m;
        let length = self.path.length_m();
        if proj.s_m >= length - self.cfg.done_tolerance_m {
            self.finish(PushMode::Done, "the box reached the path's end");
            return Twist::ZERO;
        }
        let settling = now_s - self.push_since_s < self.cfg.settle_s;
        // Out of the middle band (with a std that can tell) for a while: recover.
        let out = !settling
            && b.offset_m.abs() > self.cfg.middle_band_m
            && b.std_m < self.cfg.band_max_std_m;
        if out {
            let since = *self.band_since_s.get_or_insert(now_s);
            if now_s - since >= self.cfg.band_confirm_s {
                self.start_recovery(axle, heading);
                return self.recover(now_s, axle, heading, false);
            }
        } else {
            self.band_since_s = None;
        }
        // The robot cannot turn as asked with the box on the outside of the turn: re-centre it.
        let asked = self.last_twist.omega_rad_s;
        let stalled = !settling
            && b.std_m < self.cfg.band_max_std_m
            && asked.abs() > 0.1
            && self.measured.omega_rad_s * asked.signum() < 0.5 * asked.abs()
            && b.offset_m * asked < 0.0
            && b.offset_m.abs() > 0.04;
        if stalled {
            let since = *self.stall_since_s.get_or_insert(now_s);
            if now_s - since >= self.cfg.stall_s {
                self.stall_since_s = None;
                self.start_recovery(axle, heading);
                return self.recover(now_s, axle, heading, false);
            }
        } else {
            self.stall_since_s = None;
        }

        let caution = 1.0 / (1.0 + (b.std_m / self.cfg.caution_std_m).powi(2));
        let lever_m = self.cfg.bumper_offset_m + b.depth_m;
        let sit = Situation {
            axle,
            heading_rad: heading,
            bumper_offset_m: self.cfg.bumper_offset_m,
            lever_m,
            offset_m: b.offset_m,
            box_centre: b.centre,
            proj,
            path: &self.path,
            caution,
        };
        let g = &self.cfg.gains;
        let kappa = if settling {
            // Straight on until the face is flush.
            0.0
        } else {
            law::curvature(self.cfg.law, g, &sit)
        };
        let kappa = law::bound_curvature(
            kappa,
            self.cfg.stable_bound,
            g,
            &sit,
            self.cfg.bumper_friction,
        );
        // The dither stays where a box as deep as the estimate's upper 1σ stays held.
        let region = law::stable_curvature_bounds(
            lever_m + b.depth_std_m,
            b.offset_m,
            g.stable_margin * self.cfg.bumper_friction,
        );
        let ds_m = self.last_twist.v_m_s * dt_s.max(0.0);
        let kappa = kappa
            + self.dither.step(
                &self.cfg.dither,
                ds_m,
                b.depth_std_m,
                now_s - self.push_since_s,
                kappa,
                region,
            );

        let speed_fraction = caution.sqrt().max(self.cfg.min_speed_fraction);
        let remaining_m = (length - proj.s_m).max(0.0);
        let v = (self.cfg.speed_m_s * speed_fraction)
            .min((2.0 * self.cfg.stop_decel_m_s2 * remaining_m).sqrt())
            .max(0.03);
        // Turning fast enough to need more than the yaw limit: slow down rather than cut it.
        let v = v.min(self.cfg.limits.max_yaw_rate_rad_s / kappa.abs().max(1e-9));
        Twist {
            v_m_s: v,
            omega_rad_s: kappa * v,
        }
    }

    fn start_recovery(&mut self, axle: Vec2, heading: f64) {
        self.dither.reset();
        self.band_since_s = None;
        if self.recoveries >= self.cfg.max_recoveries {
            self.finish(PushMode::Failed, "too many recoveries");
            return;
        }
        let Some(b) = self.seen else {
            self.finish(PushMode::Failed, "lost the box before any estimate of it");
            return;
        };
        self.recoveries += 1;
        self.mode = PushMode::Recover;
        let face = b.face;
        // A box slides outwards on a turn: start it on the inside where the path turns ahead.
        let turn = self.path.peak_curvature(self.s_hint_m, self.s_hint_m + 1.0);
        let inside_m = if turn.abs() > 0.2 {
            self.cfg.inside_bias_m * turn.signum()
        } else {
            0.0
        };
        // Back into the band, not further: the smaller the shift, the quicker the manoeuvre.
        let edge_m = (self.cfg.middle_band_m - self.cfg.recentre_margin_m).max(0.0);
        let aim_m = b.offset_m.clamp(inside_m - edge_m, inside_m + edge_m);
        // The bumper's centre goes where the box's centre line is to sit `aim_m` to its left.
        let target = face - left(b.heading_rad) * aim_m;
        let bumper = axle + dir(heading) * self.cfg.bumper_offset_m;
        let shift_m = (bumper - target).dot(&left(b.heading_rad)).abs();
        self.recovery = Some(Recovery {
            target,
            heading_rad: b.heading_rad,
            backoff_m: (self.cfg.backoff_m + self.cfg.backoff_per_shift * shift_m)
                .min(self.cfg.backoff_max_m),
            line_rad: b.heading_rad,
            phase: Phase::Backoff,
        });
    }

    /// While reversing, once the bumper's ends are clear of the face, turn towards the line the
    /// re-approach will take (from the bumper's centre to its target).
    fn backoff_yaw_rate(&self, bumper: Vec2, heading: f64, r: &Recovery) -> f64 {
        let behind_m = (r.target - bumper).dot(&dir(r.heading_rad));
        let max = self.cfg.backoff_max_turn_rad;
        let clear_m = self.cfg.bumper_half_width_m * max.sin() + 0.02;
        if behind_m < clear_m {
            return 0.0;
        }
        let to = r.target - bumper;
        let line = wrap(to.y.atan2(to.x) - r.heading_rad).clamp(-max, max) + r.heading_rad;
        (self.cfg.backoff_gain_per_s * wrap(line - heading)).clamp(-1.5, 1.5)
    }

    fn recover(&mut self, now_s: f64, axle: Vec2, heading: f64, confirmed: bool) -> Twist {
        let Some(mut r) = self.recovery else {
            return Twist::ZERO;
        };
        let bumper = axle + dir(heading) * self.cfg.bumper_offset_m;
        let ahead_m = (bumper - r.target).dot(&dir(r.heading_rad));
        let twist = match r.phase {
            Phase::Backoff => {
                if -ahead_m >= r.backoff_m {
                    r.phase = Phase::Reapproach;
                    let to = r.target - bumper;
                    let max = self.cfg.backoff_max_turn_rad;
                    r.line_rad =
                        wrap(to.y.atan2(to.x) - r.heading_rad).clamp(-max, max) + r.heading_rad;
                    self.last_twist
                } else {
                    // Reverse as fast as the limits let the robot stop at the backoff distance.
                    let left_m = r.backoff_m + ahead_m;
                    let v = self
                        .cfg
                        .backoff_speed_m_s
                        .min((1.8 * self.cfg.limits.max_decel_m_s2 * left_m.max(0.0)).sqrt())
                        .max(0.03);
                    Twist {
                        v_m_s: -v,
                        omega_rad_s: self.backoff_yaw_rate(bumper, heading, &r),
                    }
                }
            }
            Phase::Reapproach => {
                if confirmed {
                    self.start_push(now_s);
                    return self.last_twist;
                }
                if ahead_m > self.cfg.approach_overrun_m {
                    self.finish(PushMode::Failed, "no contact where the box was estimated");
                    return Twist::ZERO;
                }
                let v = self.cfg.reapproach_speed_m_s;
                Twist {
                    v_m_s: v,
                    omega_rad_s: v * self.to_line(axle, heading, r.target, r.line_rad),
                }
            }
        };
        self.recovery = Some(r);
        twist
    }
}
