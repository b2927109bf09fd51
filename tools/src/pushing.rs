//! The pushing benchmark's harness, shared by `cargo bench -p cpe-tests --bench pushing` and
//! `cargo run --release -p cpe-tools --bin push_trial`.
//!
//! A **grid** ([`GridFile`], a JSON file) names paths, robots and the ranges a box is drawn from;
//! [`GridFile::trials`] draws its trials from the grid's seed, deterministically. Each
//! [`TrialSpec`] is run in the in-process simulator ([`cpe_sim::Simulator`], a commanded
//! scenario: no Zenoh) by one of three [`Controller`]s on the same box and seed:
//!
//! - **open loop**: the pusher on the estimator's pose and a box it assumes centred on the bumper
//!   at the prior depth, always in contact: it follows the path and ignores the box;
//! - **cpe**: the pusher on the estimator's pose and contact from the simulated sensors (the
//!   wire bytes through [`LineDecoder`] into [`Estimator::step`], as the service does);
//! - **oracle**: the same pusher on the simulator's true pose and contact (position, depth).
//!
//! The control tick is 50 Hz; each tick's twist goes down as a `$CMD1` ([`Simulator::command`]).
//! [`run_trial`] scores a trial against the box's true pose ([`TrialResult`]); [`pooled`] pools
//! results by path kind.
//!
//! **Placement.** The robot starts at the origin, heading along X; its bumper is `gap_m` behind
//! the box's rear-most point. The path starts at the box's centre's X on the line y = 0 and the
//! box's centre stands `offset_m` to its side, turned by `yaw_rad`: the box the pusher meets is
//! off the bumper's centre by the offset, and the pusher must bring it onto the path.

use cpe_estimator::core::{Estimator, PipelineKind};
use cpe_protocol::downlink::{Command, WheelSpeeds};
use cpe_protocol::msg::{ContactMsg, PoseMsg};
use cpe_protocol::push::{PathMsg, PathSegment, PathStart, PushMode};
use cpe_protocol::wire::{Frame, LineDecoder};
use cpe_protocol::RobotId;
use cpe_pusher::path::{Path, Vec2};
use cpe_pusher::{Output, Pusher, PusherConfig};
use cpe_sim::rng::Rng;
use cpe_sim::scenario::{ObjectPlan, Robot, Scenario};
use cpe_sim::Simulator;
use serde::{Deserialize, Serialize};

/// The control tick, s.
pub const TICK_S: f64 = 0.02;
/// A box out of contact this long after its first contact is lost, s.
pub const LOST_CONTACT_S: f64 = 2.0;
/// A box whose centre is this far from the path is lost, m.
pub const LOST_OFF_PATH_M: f64 = 0.3;
/// Success: the box's centre ends this close to the path's end, m.
pub const SUCCESS_FINAL_M: f64 = 0.10;

/// A path of the grid, in the frame of its start (the box's centre, heading along X).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PathSpec {
    /// A straight line.
    Straight {
        /// Its length, m.
        length_m: f64,
    },
    /// A line, a circular arc, a line.
    Arc {
        /// The arc's radius, m.
        radius_m: f64,
        /// Its turn, degrees: positive left.
        angle_deg: f64,
        /// The lines before and after it, m (0: none, a constant arc from the start).
        lead_m: f64,
    },
    /// A line, an arc one way, an arc the other way, a line.
    SCurve {
        /// The arcs' radius, m.
        radius_m: f64,
        /// Each arc's turn, degrees: the first one's sign is its direction.
        angle_deg: f64,
        /// The lines before and after, m.
        lead_m: f64,
    },
    /// A polyline with one corner.
    Corner {
        /// Each leg's length, m.
        leg_m: f64,
        /// The corner's turn, degrees: positive left.
        angle_deg: f64,
    },
}

impl PathSpec {
    /// The kind the results are pooled by.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Straight { .. } => "straight",
            Self::Arc { .. } => "arc",
            Self::SCurve { .. } => "s_curve",
            Self::Corner { .. } => "corner",
        }
    }

    /// A short label, e.g. `arc R1.5 +90`.
    pub fn label(&self) -> String {
        match self {
            Self::Straight { length_m } => format!("straight {length_m:.1}"),
            Self::Arc {
                radius_m,
                angle_deg,
                ..
            } => format!("arc R{radius_m:.1} {angle_deg:+.0}"),
            Self::SCurve {
                radius_m,
                angle_deg,
                ..
            } => format!("s R{radius_m:.1} {angle_deg:+.0}"),
            Self::Corner { angle_deg, .. } => format!("corner {angle_deg:+.0}"),
        }
    }

    /// Whether the path turns.
    pub fn is_curved(&self) -> bool {
        !matches!(self, Self::Straight { .. })
    }

    /// The path message from `start` (x, y, heading).
    pub fn to_msg(&self, start: PathStart) -> PathMsg {
        let rad = f64::to_radians;
        match *self {
            Self::Straight { length_m } => {
                PathMsg::segments(start, vec![PathSegment::Line { length_m }])
            }
            Self::Arc {
                radius_m,
                angle_deg,
                lead_m,
            } => {
                let arc = PathSegment::Arc {
                    radius_m,
                    angle_rad: rad(angle_deg),
                };
                let lead = PathSegment::Line { length_m: lead_m };
                PathMsg::segments(
                    start,
                    if lead_m > 0.0 {
                        vec![lead, arc, lead]
                    } else {
                        vec![arc]
                    },
                )
            }
            Self::SCurve {
                radius_m,
                angle_deg,
                lead_m,
            } => PathMsg::segments(
                start,
                vec![
                    PathSegment::Line { length_m: lead_m },
                    PathSegment::Arc {
                        radius_m,
                        angle_rad: rad(angle_deg),
                    },
                    PathSegment::Arc {
                        radius_m,
                        angle_rad: -rad(angle_deg),
                    },
                    PathSegment::Line { length_m: lead_m },
                ],
            ),
            Self::Corner { leg_m, angle_deg } => {
                let (x, y, h) = (start.x_m, start.y_m, start.heading_rad);
                let corner = [x + leg_m * h.cos(), y + leg_m * h.sin()];
                let h2 = h + rad(angle_deg);
                PathMsg::polyline(vec![
                    [x, y],
                    corner,
                    [corner[0] + leg_m * h2.cos(), corner[1] + leg_m * h2.sin()],
                ])
            }
        }
    }
}

/// A closed range `[lo, hi]` a value is drawn from, uniformly.
pub type Range = [f64; 2];

/// The ranges a grid's boxes are drawn from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxRanges {
    /// Half-depth, m.
    pub depth_m: Range,
    /// Width of the face that meets the bumper, m.
    pub width_m: Range,
    /// Mass, kg.
    pub mass_kg: Range,
    /// Floor friction.
    pub floor_mu: Range,
    /// Bumper friction.
    pub bumper_mu: Range,
    /// The box centre's side offset from the path (and from the bumper's centre), m.
    pub offset_m: Range,
    /// The box's yaw, degrees.
    pub yaw_deg: Range,
    /// With a value h, the offset drawn is scaled down where it would put the face over the
    /// end of a bumper of half-width h (with 2 cm to spare): |offset| ≤ h − 0.02 − width/2. The
    /// simulator's bumper holds a box by the box's corners that lie on it, and has no end that
    /// holds a face overhanging it: such a box turns through the robot.
    #[serde(default)]
    pub fit_bumper_half_width_m: Option<f64>,
}

/// One trial: a path, a robot, a box, a seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialSpec {
    /// Its number in the grid.
    pub id: usize,
    /// The path.
    pub path: PathSpec,
    /// `ideal`, `worn` or `field`.
    pub robot: String,
    /// Half-depth, m.
    pub depth_m: f64,
    /// Width, m.
    pub width_m: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Floor friction.
    pub floor_mu: f64,
    /// Bumper friction.
    pub bumper_mu: f64,
    /// Side offset of the box's centre from the path's start, m (positive left).
    pub offset_m: f64,
    /// Yaw of the box, rad.
    pub yaw_rad: f64,
    /// The bumper starts this far behind the box, m.
    pub gap_m: f64,
    /// The simulator's seed.
    pub seed: u64,
}

/// A grid file: what `--grid FILE` (or `CPE_PUSH_GRID`) reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridFile {
    /// Its name, for the report.
    pub name: String,
    /// What it is for.
    #[serde(default)]
    pub about: String,
    /// The seed its trials are drawn from (and their simulator seeds).
    pub seed: u64,
    /// Trials per (path, robot).
    pub trials_per_cell: usize,
    /// The paths.
    pub paths: Vec<PathSpec>,
    /// The robots.
    pub robots: Vec<String>,
    /// The boxes' ranges.
    pub boxes: BoxRanges,
    /// The bumper starts this far behind the box, m.
    pub gap_m: f64,
    /// Trials given one by one, after the drawn ones.
    #[serde(default)]
    pub trials: Vec<TrialSpec>,
    /// The dither's study: deep boxes on constant arcs, run by cpe with and without the dither.
    #[serde(default)]
    pub dither_study: Vec<TrialSpec>,
}

impl GridFile {
    /// Read and check a grid file.
    pub fn read(path: &std::path::Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the grid {}", path.display()))?;
        let grid: Self = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a grid file", path.display()))?;
        for r in &grid.robots {
            robot(r)?;
        }
        Ok(grid)
    }

    /// Every trial: for each path and robot, `trials_per_cell` boxes drawn from the ranges, then
    /// the listed ones.
    pub fn trials(&self) -> Vec<TrialSpec> {
        let mut rng = Rng::new(self.seed, 0x9054);
        let b = &self.boxes;
        let mut out = Vec::new();
        for path in &self.paths {
            for r in &self.robots {
                for _ in 0..self.trials_per_cell {
                    let mut draw = |range: Range| range[0] + (range[1] - range[0]) * rng.uniform();
                    let spec = TrialSpec {
                        id: out.len(),
                        path: path.clone(),
                        robot: r.clone(),
                        depth_m: draw(b.depth_m),
                        width_m: draw(b.width_m),
                        mass_kg: draw(b.mass_kg),
                        floor_mu: draw(b.floor_mu),
                        bumper_mu: draw(b.bumper_mu),
                        offset_m: 0.0,
                        yaw_rad: draw(b.yaw_deg).to_radians(),
                        gap_m: self.gap_m,
                        seed: 0,
                    };
                    let mut offset_m = draw(b.offset_m);
                    if let Some(h) = b.fit_bumper_half_width_m {
                        let widest = b.offset_m[0].abs().max(b.offset_m[1].abs());
                        let room = (h - 0.02 - 0.5 * spec.width_m).max(0.0);
                        if widest > room {
                            offset_m *= room / widest;
                        }
                    }
                    let seed = self.seed * 100_000 + spec.id as u64;
                    out.push(TrialSpec {
                        seed,
                        offset_m,
                        ..spec
                    });
                }
            }
        }
        for t in &self.trials {
            out.push(TrialSpec {
                id: out.len(),
                ..t.clone()
            });
        }
        out
    }
}

/// Lynch and Mason's bound for a trial: how far its box must slide along the bumper, against
/// how far it can.
///
/// A flush box whose centre is L = d + a ahead of the axle, carried round an arc of radius R,
/// moves at sin β = L/R to the bumper's normal; its floor friction then asks the bumper for the
/// tangential-to-normal ratio tan β. The bumper holds at most μ_b (β ≤ atan μ_b): beyond it the
/// box slides outwards along the bumper, by L − R·sin(atan μ_b) per radian of turn, whatever the
/// robot does on the path (quasi-statically; the box's inertia adds to it). The box can slide
/// from the bumper's centre until its face's end passes the bumper's end: `play_m` = h − width/2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlideBound {
    /// The largest slide one arc of the path asks for, m.
    pub slide_m: f64,
    /// The room the box has, from the bumper's centre to where its face's end passes the
    /// bumper's end, m.
    pub play_m: f64,
}

impl SlideBound {
    /// Whether the path can be pushed without a recovery from a centred start.
    pub fn within(&self) -> bool {
        self.slide_m <= self.play_m
    }
}

/// The [`SlideBound`] of `spec` on the reference robot's bumper (d 0.2 m, half-width 0.3 m).
pub fn slide_bound(spec: &TrialSpec) -> SlideBound {
    let (d, h) = (0.2, 0.3);
    let lever = d + spec.depth_m;
    let sin_b = spec.bumper_mu / (1.0 + spec.bumper_mu * spec.bumper_mu).sqrt();
    let per_rad = |r: f64| (lever - r * sin_b).max(0.0);
    let slide_m = match spec.path {
        PathSpec::Straight { .. } => 0.0,
        PathSpec::Arc {
            radius_m,
            angle_deg,
            ..
        }
        | PathSpec::SCurve {
            radius_m,
            angle_deg,
            ..
        } => angle_deg.to_radians().abs() * per_rad(radius_m),
        // A corner within the path's 0.3 m of tolerance: a turn of radius at most
        // 0.3/(√2 − 1) m.
        PathSpec::Corner { angle_deg, .. } => {
            angle_deg.to_radians().abs() * per_rad(LOST_OFF_PATH_M / (2f64.sqrt() - 1.0))
        }
    };
    SlideBound {
        slide_m,
        play_m: h - 0.5 * spec.width_m,
    }
}

/// The named robot.
pub fn robot(name: &str) -> anyhow::Result<Robot> {
    Ok(match name {
        "ideal" => Robot::ideal(),
        "worn" => Robot::worn(),
        "field" => Robot::field(),
        other => anyhow::bail!("robot {other:?}: one of ideal, worn, field"),
    })
}

/// Who drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    /// The pusher on the estimated pose and an assumed centred box: follows the path, ignores
    /// the box.
    OpenLoop,
    /// The pusher on cpe's estimates.
    Cpe,
    /// The pusher on the simulator's truth.
    Oracle,
}

impl Controller {
    /// The three, in report order.
    pub const ALL: [Self; 3] = [Self::OpenLoop, Self::Cpe, Self::Oracle];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::OpenLoop => "open_loop",
            Self::Cpe => "cpe",
            Self::Oracle => "oracle",
        }
    }
}

/// How a trial went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// The trial's id.
    pub id: usize,
    /// Its path kind.
    pub kind: String,
    /// Its path label.
    pub path: String,
    /// Its robot.
    pub robot: String,
    /// Who drove.
    pub controller: Controller,
    /// The box ended within 0.10 m of the path's end and was never lost.
    pub success: bool,
    /// Lost: out of contact for more than 2 s after the first contact, or its centre more than
    /// 0.3 m off the path.
    pub lost: bool,
    /// Largest distance of the box's centre from the path, m.
    pub max_lateral_m: f64,
    /// RMS of that distance over the control ticks from the first contact, m.
    pub rms_lateral_m: f64,
    /// Distance of the box's centre from the path's end at the end, m.
    pub final_m: f64,
    /// Time to the pusher's done (or to the trial's end), s.
    pub time_s: f64,
    /// The pusher's recoveries.
    pub recoveries: u32,
    /// Lynch and Mason's bound for the trial.
    pub bound: SlideBound,
    /// The longest time out of contact after the first contact, before the pusher's end, s.
    pub longest_gap_s: f64,
    /// Times the true contact came back after a gap of at least 0.2 s (a box re-acquired).
    pub reacquired: u32,
    /// Mean |true contact offset from the bumper's centre| over the last 2 s before the
    /// pusher's end, m.
    pub end_offset_m: Option<f64>,
    /// The robot's true speed when the trial ends (1 s after the pusher's done or failed), m/s.
    pub end_speed_m_s: f64,
    /// The pusher's last mode.
    pub mode: PushMode,
    /// Median |estimated − true| contact position while both are in contact (cpe), m.
    pub contact_median_m: Option<f64>,
    /// Median |estimated − true| depth where both have one, after the first 1.5 s of the
    /// contact (cpe), m.
    pub depth_median_m: Option<f64>,
    /// The depth estimate at the end of the push (cpe), m.
    pub depth_final_m: Option<f64>,
    /// Fraction of the ticks in push mode with the dither on.
    pub dither_fraction: f64,
}

/// Knobs of a run beside the controller.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Merged into the pusher's config ([`PusherConfig::for_robot`] of the trial's robot, as
    /// JSON): `{"gains": {"lateral_gain_per_m": 3}}`. `null`: none.
    pub patch: serde_json::Value,
    /// Print a trace line every this many ticks (0: none).
    pub trace_every: usize,
    /// Added to the `from_left_m` the pusher is given (a biased estimate), m.
    pub contact_bias_m: f64,
    /// Over this interval of the simulator's time, s, the pusher is told there is no contact
    /// (the contact estimate lost).
    pub contact_dropout_s: Option<(f64, f64)>,
}

/// `patch` merged into `base`: objects key by key, anything else replaced.
pub fn merge(base: &mut serde_json::Value, patch: &serde_json::Value) {
    match (base, patch) {
        (serde_json::Value::Object(b), serde_json::Value::Object(p)) => {
            for (k, v) in p {
                merge(b.entry(k.clone()).or_insert(serde_json::Value::Null), v);
            }
        }
        (_, serde_json::Value::Null) => {}
        (b, p) => *b = p.clone(),
    }
}

/// The pusher's config for robot config `cfg` with `patch` merged in.
pub fn pusher_config(
    cfg: &cpe_protocol::config::RobotConfig,
    patch: &serde_json::Value,
) -> anyhow::Result<PusherConfig> {
    let base = PusherConfig::for_robot(cfg);
    if patch.is_null() {
        return Ok(base);
    }
    let mut v = serde_json::to_value(&base)?;
    merge(&mut v, patch);
    Ok(serde_json::from_value(v)?)
}

/// The scenario and the path of a trial.
pub fn build(spec: &TrialSpec) -> anyhow::Result<(Scenario, PathMsg)> {
    let robot = robot(&spec.robot)?;
    let half_track = 0.5 * robot.nominal.track_width_m;
    let plan = ObjectPlan {
        mass_kg: spec.mass_kg,
        floor_mu: spec.floor_mu,
        from_left_m: half_track - spec.offset_m,
        depth_m: spec.depth_m,
        width_m: spec.width_m,
        yaw_inertia_kg_m2: None,
        yaw_offset_rad: spec.yaw_rad,
        contact_t_s: spec.gap_m,
        lift_t_s: None,
    };
    let mut scenario = Scenario::commanded("push_trial", vec![plan]).with_robot(robot);
    scenario.contact.bumper_friction = spec.bumper_mu;
    let placed = scenario
        .placed_objects()
        .first()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("no box placed"))?;
    let start = PathStart {
        x_m: placed.world_x_m,
        y_m: 0.0,
        heading_rad: 0.0,
    };
    Ok((scenario, spec.path.to_msg(start)))
}

fn wheels(seq: u32, v_m_s: f64, omega_rad_s: f64, track_m: f64, radius_m: f64) -> Command {
    let (wl, wr) = cpe_protocol::command::wheel_speeds_rad_s(v_m_s, omega_rad_s, track_m, radius_m);
    Command::Wheels(WheelSpeeds {
        seq,
        wl_mrad_s: (wl * 1000.0).round() as i32,
        wr_mrad_s: (wr * 1000.0).round() as i32,
    })
}

fn median(mut xs: Vec<f64>) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    xs.sort_by(f64::total_cmp);
    Some(xs[xs.len() / 2])
}

/// Run one trial with `controller`.
pub fn run_trial(
    spec: &TrialSpec,
    controller: Controller,
    opts: &RunOptions,
) -> anyhow::Result<TrialResult> {
    let (scenario, path_msg) = build(spec)?;
    let mut sim = Simulator::from_scenario(scenario, spec.seed);
    let cfg = sim.nominal_config(RobotId::new("r1")?);
    let mut pcfg = pusher_config(&cfg, &opts.patch)?;
    if controller == Controller::OpenLoop {
        // It ignores the box: no dither, no recovery.
        pcfg.dither.enabled = false;
        pcfg.middle_band_m = 1e3;
        pcfg.stall_s = 1e9;
    }
    let (track_m, radius_m) = (cfg.robot.track_width_m, cfg.robot.wheel_radius_m);
    let mut pusher = Pusher::new(&path_msg, pcfg.clone())?;
    let geometry = Path::from_msg(&path_msg)?;
    let end = geometry.point_at(geometry.length_m());
    let mut est = Estimator::new(&cfg, PipelineKind::Kalman);
    let mut dec = LineDecoder::new();
    let mut pose = PoseMsg::default();
    let mut contact = ContactMsg::default();
    let max_time_s = 25.0 + 4.0 * geometry.length_m() / pcfg.speed_m_s;
    let ticks_per = (TICK_S * 1000.0).round() as u64;

    let mut seq = 0u32;
    let mut out: Option<Output> = None;
    let mut first_contact_s: Option<f64> = None;
    let mut contact_gone_s: Option<f64> = None;
    let mut lost = false;
    let mut longest_gap_s = 0.0_f64;
    let mut reacquired = 0u32;
    let mut offsets: Vec<(f64, f64)> = Vec::new();
    let (mut max_lat, mut sum_lat2, mut n_lat) = (0.0_f64, 0.0, 0usize);
    let mut s_hint = 0.0_f64;
    let mut done_s: Option<f64> = None;
    let (mut contact_err, mut depth_err) = (Vec::new(), Vec::new());
    let mut contact_onset_s: Option<f64> = None;
    let mut depth_final = None;
    let (mut push_ticks, mut dither_ticks) = (0usize, 0usize);
    let mut tick = 0usize;
    let mut period = 0u64;
    let mut end_speed_m_s = 0.0;
    while let Some(o) = sim.next_sample() {
        period += 1;
        if controller != Controller::Oracle {
            dec.extend(&o.wire);
            while let Some(frame) = dec.next_frame() {
                if let Frame::Sample(s) = frame {
                    let e = est.step(&s);
                    pose = e.pose;
                    contact = e.contact;
                }
            }
        }
        let t = o.truth.t_s;
        end_speed_m_s = o.detail.v_m_s;
        // Contact-loss bookkeeping on the truth.
        if o.truth.in_contact {
            first_contact_s.get_or_insert(t);
            if contact_gone_s.is_some_and(|since| t - since >= 0.2) {
                reacquired += 1;
            }
            contact_gone_s = None;
            if done_s.is_none() {
                if let Some(x) = o.truth.from_left_m {
                    offsets.push((t, (0.5 * track_m - x).abs()));
                }
            }
        } else if first_contact_s.is_some() && done_s.is_none() {
            let since = *contact_gone_s.get_or_insert(t);
            longest_gap_s = longest_gap_s.max(t - since);
            if t - since > LOST_CONTACT_S {
                lost = true;
            }
        }
        if controller == Controller::Cpe && o.truth.in_contact {
            contact_onset_s.get_or_insert(t);
            if let (Some(e), Some(x)) = (contact.from_left_m, o.truth.from_left_m) {
                if contact.in_contact {
                    contact_err.push((e - x).abs());
                }
            }
            if let (Some(e), Some(a)) = (contact.object_depth_m, o.truth.object_depth_m) {
                if contact_onset_s.is_some_and(|t0| t - t0 > 1.5) && done_s.is_none() {
                    depth_err.push((e - a).abs());
                }
            }
        } else if !o.truth.in_contact {
            contact_onset_s = None;
        }
        if !period.is_multiple_of(ticks_per) {
            continue;
        }
        tick += 1;
        let (p, c) = match controller {
            Controller::Cpe => (pose, contact),
            Controller::OpenLoop => (
                pose,
                ContactMsg {
                    t_s: pose.t_s,
                    seq: pose.seq,
                    in_contact: true,
                    force_n: 0.0,
                    force_magnitude_n: None,
                    from_left_m: Some(0.5 * track_m),
                    from_right_m: Some(0.5 * track_m),
                    std_m: Some(0.002),
                    object_depth_m: Some(pcfg.object_depth_m),
                    object_depth_std_m: Some(0.002),
                },
            ),
            Controller::Oracle => {
                let tp = PoseMsg {
                    t_s: t,
                    seq: o.truth.seq,
                    x_m: o.truth.x_m,
                    y_m: o.truth.y_m,
                    heading_rad: o.truth.heading_rad,
                    v_m_s: o.detail.v_m_s,
                    omega_rad_s: o.detail.omega_rad_s,
                };
                let tc = ContactMsg {
                    t_s: t,
                    seq: o.truth.seq,
                    in_contact: o.truth.in_contact,
                    force_n: o.truth.force_n,
                    force_magnitude_n: None,
                    from_left_m: o.truth.from_left_m,
                    from_right_m: o.truth.from_left_m.map(|x| track_m - x),
                    std_m: o.truth.from_left_m.map(|_| 0.002),
                    object_depth_m: o.truth.object_depth_m,
                    object_depth_std_m: o.truth.object_depth_m.map(|_| 0.002),
                };
                (tp, tc)
            }
        };
        let mut c = c;
        if let Some(x) = c.from_left_m.as_mut() {
            *x += opts.contact_bias_m;
        }
        if opts
            .contact_dropout_s
            .is_some_and(|(from, to)| (from..to).contains(&t))
        {
            c = ContactMsg {
                in_contact: false,
                from_left_m: None,
                from_right_m: None,
                std_m: None,
                object_depth_m: None,
                object_depth_std_m: None,
                force_magnitude_n: None,
                ..c
            };
        }
        let r = pusher.tick(t, &p, &c);
        if r.mode == PushMode::Push {
            push_ticks += 1;
            if r.dither {
                dither_ticks += 1;
            }
            if controller == Controller::Cpe {
                depth_final = c.object_depth_m.or(depth_final);
            }
        }
        seq += 1;
        sim.command(&wheels(
            seq,
            r.twist.v_m_s,
            r.twist.omega_rad_s,
            track_m,
            radius_m,
        ))
        .map_err(|e| anyhow::anyhow!("the simulated firmware refused a command: {e:?}"))?;

        // The box's true centre against the path.
        let b = &sim.plant().objects[0];
        let centre = Vec2::new(b.pos_m[0], b.pos_m[1]);
        let j = geometry.project(centre, Some((s_hint - 0.3, s_hint + 0.6)));
        s_hint = j.s_m;
        let dist = j.distance_m;
        if first_contact_s.is_some() {
            max_lat = max_lat.max(dist);
            sum_lat2 += dist * dist;
            n_lat += 1;
        }
        if dist > LOST_OFF_PATH_M {
            lost = true;
        }
        if opts.trace_every > 0 && tick.is_multiple_of(opts.trace_every) {
            let est_centre = r.box_estimate.map(|e| (e.x_m, e.y_m));
            let rel = o
                .detail
                .object_centre_body_m
                .zip(o.detail.object_yaw_rel_rad)
                .map_or("-".into(), |((x, y), h)| {
                    format!("body ({x:.3},{y:+.3}) yaw {h:+.3}")
                });
            println!(
                "t {t:6.2} {:8} s {:5.2} | {rel} | robot ({:6.3},{:6.3}) h {:6.3} | box ({:6.3},{:6.3}) est {} lat {:+.3} | x_c true {} est {} ±{} | a true {} est {} ±{} | v {:+.3} ω {:+.3} dith {}",
                r.mode.name(),
                r.s_m,
                o.truth.x_m,
                o.truth.y_m,
                o.truth.heading_rad,
                centre.x,
                centre.y,
                est_centre.map_or("-".into(), |(x, y)| format!("({x:6.3},{y:6.3})")),
                j.lateral_m,
                fmt_mm(o.truth.from_left_m),
                fmt_mm(c.from_left_m),
                fmt_mm(c.std_m),
                fmt_mm(o.truth.object_depth_m),
                fmt_mm(c.object_depth_m),
                fmt_mm(c.object_depth_std_m),
                r.twist.v_m_s,
                r.twist.omega_rad_s,
                u8::from(r.dither),
            );
        }
        let mode = r.mode;
        out = Some(r);
        if mode.is_final() && done_s.is_none() {
            done_s = Some(t);
        }
        // After done or failed: let the robot come to rest, then score.
        if done_s.is_some_and(|d| t - d > 1.0) || t > max_time_s {
            break;
        }
    }
    let b = &sim.plant().objects[0];
    let final_m = (Vec2::new(b.pos_m[0], b.pos_m[1]) - end).norm();
    let out = out.ok_or_else(|| anyhow::anyhow!("the trial never ticked"))?;
    let t_end = done_s.unwrap_or(max_time_s);
    Ok(TrialResult {
        id: spec.id,
        kind: spec.path.kind().to_owned(),
        path: spec.path.label(),
        robot: spec.robot.clone(),
        controller,
        success: !lost && final_m <= SUCCESS_FINAL_M,
        lost,
        max_lateral_m: max_lat,
        rms_lateral_m: if n_lat > 0 {
            (sum_lat2 / n_lat as f64).sqrt()
        } else {
            0.0
        },
        final_m,
        time_s: t_end,
        recoveries: out.recoveries,
        bound: slide_bound(spec),
        longest_gap_s,
        reacquired,
        end_speed_m_s,
        end_offset_m: {
            let tail: Vec<f64> = offsets
                .iter()
                .filter(|(ts, _)| *ts >= t_end - 2.0)
                .map(|(_, o)| *o)
                .collect();
            (!tail.is_empty()).then(|| tail.iter().sum::<f64>() / tail.len() as f64)
        },
        mode: out.mode,
        contact_median_m: median(contact_err),
        depth_median_m: median(depth_err),
        depth_final_m: depth_final,
        dither_fraction: if push_ticks > 0 {
            dither_ticks as f64 / push_ticks as f64
        } else {
            0.0
        },
    })
}

fn fmt_mm(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |x| format!("{:.0}", x * 1e3))
}

/// Run `specs` × `controllers` over `threads` threads; the results in the order of the specs,
/// then the controllers.
pub fn run_all(
    specs: &[TrialSpec],
    controllers: &[Controller],
    opts: &RunOptions,
    threads: usize,
) -> anyhow::Result<Vec<TrialResult>> {
    let jobs: Vec<(usize, Controller)> = (0..specs.len())
        .flat_map(|i| controllers.iter().map(move |&c| (i, c)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new((0..jobs.len()).map(|_| None).collect::<Vec<_>>());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&(i, c)) = jobs.get(k) else { break };
                let r = run_trial(&specs[i], c, opts);
                if let Ok(mut all) = results.lock() {
                    all[k] = Some(r);
                }
            });
        }
    });
    let all = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a trial thread panicked"))?;
    all.into_iter()
        .map(|r| r.unwrap_or_else(|| Err(anyhow::anyhow!("a trial did not run"))))
        .collect()
}

/// Pooled figures of a set of results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pooled {
    /// Trials.
    pub trials: usize,
    /// Fraction of successes.
    pub success: f64,
    /// Median over trials of the max lateral deviation, m.
    pub max_lateral_median_m: f64,
    /// 90th percentile over trials of the max lateral deviation, m.
    pub max_lateral_p90_m: f64,
    /// Median over trials of the RMS lateral deviation, m.
    pub rms_lateral_median_m: f64,
    /// Median final distance, m.
    pub final_median_m: f64,
    /// Median time, s.
    pub time_median_s: f64,
    /// Mean recoveries per trial.
    pub recoveries_mean: f64,
}

fn quantile(mut xs: Vec<f64>, q: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    xs[((xs.len() - 1) as f64 * q).round() as usize]
}

/// Pool `results`.
pub fn pooled<'a>(results: impl IntoIterator<Item = &'a TrialResult>) -> Pooled {
    let rs: Vec<&TrialResult> = results.into_iter().collect();
    let n = rs.len();
    let f = |g: fn(&TrialResult) -> f64| rs.iter().map(|r| g(r)).collect::<Vec<f64>>();
    Pooled {
        trials: n,
        success: rs.iter().filter(|r| r.success).count() as f64 / n.max(1) as f64,
        max_lateral_median_m: quantile(f(|r| r.max_lateral_m), 0.5),
        max_lateral_p90_m: quantile(f(|r| r.max_lateral_m), 0.9),
        rms_lateral_median_m: quantile(f(|r| r.rms_lateral_m), 0.5),
        final_median_m: quantile(f(|r| r.final_m), 0.5),
        time_median_s: quantile(f(|r| r.time_s), 0.5),
        recoveries_mean: rs.iter().map(|r| f64::from(r.recoveries)).sum::<f64>() / n.max(1) as f64,
    }
}

fn mm(v: f64) -> String {
    if v.is_finite() {
        format!("{:.0}", v * 1e3)
    } else {
        "-".into()
    }
}

/// The grid's report: a table by path kind and controller, the targets, and the JSON of it all.
pub fn report(grid: &str, results: &[TrialResult]) -> (String, serde_json::Value) {
    use std::fmt::Write;
    let mut kinds: Vec<&str> = Vec::new();
    for r in results {
        if !kinds.contains(&r.kind.as_str()) {
            kinds.push(&r.kind);
        }
    }
    let mut t = String::new();
    let _ = writeln!(
        t,
        "grid {grid}: {} trials × {} controllers",
        results
            .iter()
            .filter(|r| r.controller == Controller::Cpe)
            .count(),
        Controller::ALL.len()
    );
    let _ = writeln!(
        t,
        "{:<9} {:<10} {:>6} {:>8} {:>9} {:>9} {:>8} {:>9} {:>7} {:>6}",
        "kind",
        "controller",
        "trials",
        "success",
        "max med",
        "max p90",
        "rms med",
        "final med",
        "time",
        "recov"
    );
    let _ = writeln!(
        t,
        "{:<9} {:<10} {:>6} {:>8} {:>9} {:>9} {:>8} {:>9} {:>7} {:>6}",
        "", "", "", "%", "mm", "mm", "mm", "mm", "s", "/trial"
    );
    let mut json_kinds = serde_json::Map::new();
    let all_kinds: Vec<Option<&str>> = kinds
        .iter()
        .map(|k| Some(*k))
        .chain(std::iter::once(None))
        .collect();
    let row = |t: &mut String, label: &str, c: Controller, rs: &[&TrialResult]| {
        let p = pooled(rs.iter().copied());
        let _ = writeln!(
            t,
            "{:<9} {:<10} {:>6} {:>8.1} {:>9} {:>9} {:>8} {:>9} {:>7.1} {:>6.2}",
            label,
            c.name(),
            p.trials,
            100.0 * p.success,
            mm(p.max_lateral_median_m),
            mm(p.max_lateral_p90_m),
            mm(p.rms_lateral_median_m),
            mm(p.final_median_m),
            p.time_median_s,
            p.recoveries_mean
        );
        serde_json::to_value(&p).unwrap_or_default()
    };
    for kind in &all_kinds {
        let mut per = serde_json::Map::new();
        for c in Controller::ALL {
            let rs: Vec<&TrialResult> = results
                .iter()
                .filter(|r| r.controller == c && kind.is_none_or(|k| r.kind == k))
                .collect();
            if !rs.is_empty() {
                per.insert(c.name().into(), row(&mut t, kind.unwrap_or("all"), c, &rs));
            }
        }
        json_kinds.insert(kind.unwrap_or("all").into(), serde_json::Value::Object(per));
    }
    // The trials Lynch and Mason's bound allows without a recovery (see `SlideBound`).
    let mut per = serde_json::Map::new();
    for c in Controller::ALL {
        let rs: Vec<&TrialResult> = results
            .iter()
            .filter(|r| r.controller == c && r.bound.within())
            .collect();
        if !rs.is_empty() {
            per.insert(c.name().into(), row(&mut t, "in bound", c, &rs));
        }
    }
    json_kinds.insert("within_slide_bound".into(), serde_json::Value::Object(per));
    let of =
        |c: Controller, curved: Option<bool>| {
            pooled(results.iter().filter(|r| {
                r.controller == c && curved.is_none_or(|cv| (r.kind != "straight") == cv)
            }))
        };
    let (cpe, oracle, open) = (
        of(Controller::Cpe, None),
        of(Controller::Oracle, None),
        of(Controller::OpenLoop, None),
    );
    let open_curved = of(Controller::OpenLoop, Some(true));
    let time_ratio = cpe.time_median_s / open.time_median_s;
    let checks = [
        (
            "cpe success ≥ 95 %",
            cpe.success >= 0.95,
            format!("{:.1} %", 100.0 * cpe.success),
        ),
        (
            "cpe success ≥ 0.97 × oracle's",
            cpe.success >= 0.97 * oracle.success,
            format!(
                "{:.3} × ({:.1} % vs {:.1} %)",
                cpe.success / oracle.success,
                100.0 * cpe.success,
                100.0 * oracle.success
            ),
        ),
        (
            "cpe max lateral median ≤ 1.2 × oracle's",
            cpe.max_lateral_median_m <= 1.2 * oracle.max_lateral_median_m,
            format!(
                "{:.2} × ({} vs {} mm)",
                cpe.max_lateral_median_m / oracle.max_lateral_median_m,
                mm(cpe.max_lateral_median_m),
                mm(oracle.max_lateral_median_m)
            ),
        ),
        (
            "open loop fails ≥ 30 % of curved trials",
            open_curved.trials == 0 || open_curved.success <= 0.70,
            format!("{:.1} % fail", 100.0 * (1.0 - open_curved.success)),
        ),
    ];
    let all_three = Controller::ALL
        .iter()
        .all(|c| results.iter().any(|r| r.controller == *c));
    for (what, ok, fig) in &checks {
        if all_three {
            let _ = writeln!(t, "{} {what}: {fig}", if *ok { "PASS" } else { "FAIL" });
        }
    }
    if all_three {
        let _ = writeln!(
            t,
            "     cpe time to the goal (median) {:.1} s against open loop's {:.1} s: {:.2} ×",
            cpe.time_median_s, open.time_median_s, time_ratio
        );
    }
    let json = serde_json::json!({
        "grid": grid,
        "by_kind": json_kinds,
        "targets": checks.iter().map(|(w, ok, f)| serde_json::json!({"target": w, "pass": ok, "figure": f})).collect::<Vec<_>>(),
        "time_ratio_cpe_over_open_loop": time_ratio,
    });
    (t, json)
}

/// One row of the dither study: a trial run by cpe without and with the dither.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DitherRow {
    /// The trial.
    pub spec: TrialSpec,
    /// Without the dither.
    pub off: TrialResult,
    /// With it.
    pub on: TrialResult,
}

/// Run the dither study: each of `specs` by cpe with the dither off and on.
pub fn dither_study(
    specs: &[TrialSpec],
    opts: &RunOptions,
    threads: usize,
) -> anyhow::Result<Vec<DitherRow>> {
    let mut off_opts = opts.clone();
    if off_opts.patch.is_null() {
        off_opts.patch = serde_json::json!({});
    }
    merge(
        &mut off_opts.patch,
        &serde_json::json!({"dither": {"enabled": false}}),
    );
    let off = run_all(specs, &[Controller::Cpe], &off_opts, threads)?;
    let on = run_all(specs, &[Controller::Cpe], opts, threads)?;
    Ok(specs
        .iter()
        .zip(off.into_iter().zip(on))
        .map(|(s, (off, on))| DitherRow {
            spec: s.clone(),
            off,
            on,
        })
        .collect())
}

/// The dither study's table and JSON.
pub fn dither_report(rows: &[DitherRow]) -> (String, serde_json::Value) {
    use std::fmt::Write;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "dither study (cpe): depth / contact error medians, max / RMS lateral, time; off → on"
    );
    let _ = writeln!(
        t,
        "{:<4} {:<14} {:>5} {:<5} {:>15} {:>13} {:>13} {:>11} {:>13} {:>7}",
        "id",
        "path",
        "a mm",
        "robot",
        "depth err mm",
        "contact mm",
        "max lat mm",
        "rms mm",
        "time s",
        "ok"
    );
    let o = |v: Option<f64>| v.map_or(f64::NAN, |x| x);
    for r in rows {
        let _ = writeln!(
            t,
            "{:<4} {:<14} {:>5.0} {:<5} {:>6} → {:>6} {:>5} → {:>5} {:>5} → {:>5} {:>4} → {:>4} {:>5.1} → {:>5.1} {}{}",
            r.spec.id,
            r.spec.path.label(),
            r.spec.depth_m * 1e3,
            r.spec.robot,
            mm(o(r.off.depth_median_m)),
            mm(o(r.on.depth_median_m)),
            mm(o(r.off.contact_median_m)),
            mm(o(r.on.contact_median_m)),
            mm(r.off.max_lateral_m),
            mm(r.on.max_lateral_m),
            mm(r.off.rms_lateral_m),
            mm(r.on.rms_lateral_m),
            r.off.time_s,
            r.on.time_s,
            u8::from(r.off.success),
            u8::from(r.on.success),
        );
    }
    let med = |f: &dyn Fn(&DitherRow) -> f64| quantile(rows.iter().map(f).collect(), 0.5);
    let summary = serde_json::json!({
        "runs": rows.len(),
        "depth_median_m": {"off": med(&|r| o(r.off.depth_median_m)), "on": med(&|r| o(r.on.depth_median_m))},
        "contact_median_m": {"off": med(&|r| o(r.off.contact_median_m)), "on": med(&|r| o(r.on.contact_median_m))},
        "max_lateral_median_m": {"off": med(&|r| r.off.max_lateral_m), "on": med(&|r| r.on.max_lateral_m)},
        "rms_lateral_median_m": {"off": med(&|r| r.off.rms_lateral_m), "on": med(&|r| r.on.rms_lateral_m)},
        "time_median_s": {"off": med(&|r| r.off.time_s), "on": med(&|r| r.on.time_s)},
    });
    let _ = writeln!(
        t,
        "medians: depth {} → {} mm, contact {} → {} mm, max lateral {} → {} mm, RMS {} → {} mm, time {:.1} → {:.1} s",
        mm(med(&|r| o(r.off.depth_median_m))),
        mm(med(&|r| o(r.on.depth_median_m))),
        mm(med(&|r| o(r.off.contact_median_m))),
        mm(med(&|r| o(r.on.contact_median_m))),
        mm(med(&|r| r.off.max_lateral_m)),
        mm(med(&|r| r.on.max_lateral_m)),
        mm(med(&|r| r.off.rms_lateral_m)),
        mm(med(&|r| r.on.rms_lateral_m)),
        med(&|r| r.off.time_s),
        med(&|r| r.on.time_s),
    );
    (t, summary)
}
