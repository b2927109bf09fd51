//! [`RerunWriter`]: turns logger [`Event`]s into Rerun data on one [`RecordingStream`].
//!
//! The per-sample streams (torques, contact, truth, speed) are buffered per entity and sent as
//! columns ([`RecordingStream::send_columns`]) on [`RerunWriter::flush_series`], with both
//! timelines (`mbed_time` from `t_s`, `rx_time` from the receive time). The world view
//! (body transform, contact point, force arrow) is logged row by row, but at most every
//! [`WriterOptions::world_period_s`] of MBED time, and the trajectory strips every
//! [`WriterOptions::trajectory_period_s`]. Static data (series names and colours, the body box,
//! the bumper line) is logged once per robot per stream ([`RerunWriter::replace_stream`] re-logs
//! it into a new file after rotation).
//!
//! The pushing loop, where there is one: the pusher's path (`push.path`, drawn again only when
//! it changes), its box estimate and the box's true pose (`truth.object_pose`) in the world view
//! (at most every `world_period_s`), its progress and lateral error as series, a text line per
//! change of mode, and each commander's twist (`cmd`) beside the measured speed. These entities
//! appear on the first `push`, `cmd` or `object_pose` only: a robot without them gets none.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use cpe_protocol::command::CmdMsg;
use cpe_protocol::config::RobotConfig;
use cpe_protocol::msg::{ContactMsg, LogMsg, PoseMsg, TorqueMsg, TruthMsg};
use cpe_protocol::push::{PathError, PathMsg, PushMode, PushMsg};
use rerun::{
    Arrows2D, Boxes2D, LineStrips2D, Points2D, RecordingStream, RecordingStreamError, Scalars,
    SeriesLines, TextLog, TimeColumn, Transform3D,
};

use crate::event::{Event, Payload};
use crate::layout::{paths, StatusGroup, TIMELINE_BRIDGE, TIMELINE_MBED, TIMELINE_RX};

/// Robot geometry used to draw the body, the bumper and the contact point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Track width W, m.
    pub track_width_m: f64,
    /// Axle to bumper line, m.
    pub bumper_offset_m: f64,
}

impl Default for Geometry {
    /// The reference robot ([`RobotConfig::reference`]).
    fn default() -> Self {
        Self::from_config(&RobotConfig::reference())
    }
}

impl Geometry {
    /// From a robot configuration.
    pub fn from_config(cfg: &RobotConfig) -> Self {
        Self {
            track_width_m: cfg.robot.track_width_m,
            bumper_offset_m: cfg.robot.bumper_offset_m,
        }
    }

    /// Body-frame point on the bumper at `from_left_m` (x forward, y left; the left wheel is at
    /// y = +W/2, so y = W/2 − from_left).
    pub fn bumper_point(&self, from_left_m: f64) -> [f32; 2] {
        [
            self.bumper_offset_m as f32,
            (self.track_width_m / 2.0 - from_left_m) as f32,
        ]
    }
}

/// How rows reach Rerun.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Batching {
    /// Buffer per entity and send columns (the default).
    Columns,
    /// One `log` call per row (the benchmark's baseline).
    PerRow,
}

/// Options of a [`RerunWriter`].
#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    /// Geometry for the world view.
    pub geometry: Geometry,
    /// Minimum MBED time between world-view rows of one robot, s.
    pub world_period_s: f64,
    /// Minimum MBED time between trajectory strip updates, s.
    pub trajectory_period_s: f64,
    /// Flush an entity's buffered rows once it holds this many.
    pub max_buffered_rows: usize,
    /// Length of the force arrow per newton, m/N.
    pub arrow_m_per_n: f64,
    /// Batching mode.
    pub batching: Batching,
    /// Log the receive-time timeline (`rx_time`). Off for a capture, which has no wall clock.
    pub rx_timeline: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            geometry: Geometry::default(),
            world_period_s: 0.02,
            trajectory_period_s: 0.2,
            max_buffered_rows: 4096,
            arrow_m_per_n: 0.01,
            batching: Batching::Columns,
            rx_timeline: true,
        }
    }
}

/// Column buffer of one Scalars entity with `width` values per row. `rx_ns` and `bridge_ns`
/// are either as long as `t_s` or empty (rows without that clock).
#[derive(Debug)]
struct Series {
    entity: String,
    width: usize,
    t_s: Vec<f64>,
    rx_ns: Vec<i64>,
    bridge_ns: Vec<i64>,
    values: Vec<f64>,
}

impl Series {
    fn new(entity: String, width: usize) -> Self {
        Self {
            entity,
            width,
            t_s: Vec::new(),
            rx_ns: Vec::new(),
            bridge_ns: Vec::new(),
            values: Vec::new(),
        }
    }

    fn len(&self) -> usize {
        self.t_s.len()
    }

    fn flush(&mut self, rec: &RecordingStream) -> Result<usize, RecordingStreamError> {
        let n = self.len();
        if n == 0 {
            return Ok(0);
        }
        let mut times = vec![TimeColumn::new_duration_secs(
            TIMELINE_MBED,
            self.t_s.drain(..),
        )];
        // Rows without a receive time (a capture) leave `rx_ns` empty.
        if self.rx_ns.len() == n {
            times.push(TimeColumn::new_timestamp_nanos_since_epoch(
                TIMELINE_RX,
                self.rx_ns.drain(..),
            ));
        }
        if self.bridge_ns.len() == n {
            times.push(TimeColumn::new_timestamp_nanos_since_epoch(
                TIMELINE_BRIDGE,
                self.bridge_ns.drain(..),
            ));
        }
        self.rx_ns.clear();
        self.bridge_ns.clear();
        let cols =
            Scalars::new(self.values.drain(..)).columns(std::iter::repeat_n(self.width, n))?;
        rec.send_columns(self.entity.as_str(), times, cols)?;
        Ok(n)
    }
}

/// Trajectory strip with a minimum point spacing and a bounded length.
#[derive(Debug, Default)]
struct Strip {
    points: Vec<[f32; 2]>,
    dirty: bool,
}

impl Strip {
    const MIN_STEP_M: f32 = 0.005;
    const MAX_POINTS: usize = 20_000;

    fn push(&mut self, p: [f32; 2]) {
        if let Some(last) = self.points.last() {
            let (dx, dy) = (p[0] - last[0], p[1] - last[1]);
            if dx * dx + dy * dy < Self::MIN_STEP_M * Self::MIN_STEP_M {
                return;
            }
        }
        if self.points.len() >= Self::MAX_POINTS {
            // Halve the resolution of the history rather than forgetting it.
            let kept: Vec<[f32; 2]> = self.points.iter().step_by(2).copied().collect();
            self.points = kept;
        }
        self.points.push(p);
        self.dirty = true;
    }
}

/// The bridge's receive times of one robot's recent `raw` samples, by wire seq, to place the
/// estimates (whose unwrapped seq keeps the raw seq in its low 32 bits) and the truth (which
/// carries the raw seq) on [`TIMELINE_BRIDGE`].
#[derive(Debug)]
struct BridgeClock {
    /// `(seq, rx_unix_ns)` at `seq % RING`.
    ring: Vec<Option<(u32, i64)>>,
    /// The newest exact match of each stream (estimates, truth): `(t_s, rx_unix_ns)`.
    last: [Option<(f64, i64)>; 4],
}

/// Which stream asks [`BridgeClock::at`] and [`EstimateClock::place`]. Each has its own
/// MBED-time origin (truth) or its own delivery order: after a link outage the recovered
/// `contact` and `pose` arrive after the live `torque` that followed them (docs/interface.md,
/// "Lossy links"), so no stream's times may be judged by another's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stream {
    Torque = 0,
    Pose = 1,
    Contact = 2,
    Truth = 3,
}

impl BridgeClock {
    /// Raw samples remembered: 8 s at 1 kHz.
    const RING: usize = 8192;

    fn new() -> Self {
        Self {
            ring: Vec::new(),
            last: [None; 4],
        }
    }

    fn on_raw(&mut self, seq: u32, rx_unix_ns: u64) {
        if self.ring.is_empty() {
            self.ring = vec![None; Self::RING];
        }
        self.ring[seq as usize % Self::RING] = Some((seq, rx_unix_ns.min(i64::MAX as u64) as i64));
    }

    /// The receive time of the raw sample with this wire seq (low 32 bits), if remembered.
    fn exact(&self, seq: u64) -> Option<i64> {
        let wire_seq = seq as u32;
        match self
            .ring
            .get(wire_seq as usize % Self::RING)
            .copied()
            .flatten()
        {
            Some((s, rx)) if s == wire_seq => Some(rx),
            _ => None,
        }
    }

    /// The bridge time of the row with this seq: the raw sample's receive time, or (raw not
    /// seen, as after an MBED reset, where the unwrapped seq no longer follows the wire seq)
    /// the last match moved on by the MBED time since. `None` before any raw sample matched.
    fn at(&mut self, seq: u64, t_s: f64, stream: Stream) -> Option<i64> {
        let wire_seq = seq as u32; // the low 32 bits: the wire seq
        let slot = self
            .ring
            .get(wire_seq as usize % Self::RING)
            .copied()
            .flatten();
        let last = &mut self.last[stream as usize];
        match slot {
            Some((s, rx)) if s == wire_seq => {
                *last = Some((t_s, rx));
                Some(rx)
            }
            _ => last.map(|(t0, rx0)| rx0.saturating_add(((t_s - t0) * 1e9) as i64)),
        }
    }

    /// The bridge time of MBED time `t_s` of `stream` (as placed), moved on from that stream's
    /// last match: for rows without a seq of their own (the pusher's state).
    fn follow(&self, t_s: f64, stream: Stream) -> Option<i64> {
        self.last[stream as usize].map(|(t0, rx0)| rx0.saturating_add(((t_s - t0) * 1e9) as i64))
    }
}

/// The MBED time of one robot's estimates across estimator restarts. A restarted estimator
/// counts its time from 0 again (its first sample); placed as is, its rows would be drawn over
/// the first run's. Once the time jumps back by more than [`EstimateClock::RESTART_S`], the
/// new run is moved on to follow the old one by the time that passed between them: the
/// bridge's receive times of both samples, or 1 ms per seq without them. The outage is then
/// a gap on the MBED timeline.
#[derive(Debug, Default)]
struct EstimateClock {
    offset_s: f64,
    /// The newest estimate placed: `(seq, placed t_s, bridge receive time)`.
    last: Option<(u64, f64, Option<i64>)>,
}

impl EstimateClock {
    /// A time going back more than this is a restarted estimator (its own clock never does).
    const RESTART_S: f64 = 0.5;

    fn place(&mut self, seq: u64, t_s: f64, bridge_ns: Option<i64>) -> f64 {
        let mut placed = t_s + self.offset_s;
        if let Some((last_seq, last_t, last_bridge)) = self.last {
            if placed < last_t - Self::RESTART_S {
                let passed_s = match (bridge_ns, last_bridge) {
                    (Some(now), Some(then)) if now > then => (now - then) as f64 * 1e-9,
                    _ if seq > last_seq => (seq - last_seq) as f64 * 1e-3,
                    _ => 1e-3,
                };
                self.offset_s = last_t + passed_s - t_s;
                placed = t_s + self.offset_s;
            }
        }
        if self.last.is_none_or(|(_, last_t, _)| placed >= last_t) {
            self.last = Some((seq, placed, bridge_ns));
        }
        placed
    }
}

/// Contact estimates further apart than this (MBED time, s) are a gap in the estimates (the
/// estimator was down): the contact lines are broken there. Well above the spacing of a
/// decimated stream (`--decimate-contact 100` at 1 kHz is 0.1 s).
pub const ESTIMATE_GAP_S: f64 = 0.25;

#[derive(Debug)]
struct RobotState {
    torque_l: Series,
    torque_r: Series,
    contact_pos: Series,
    contact_force: Series,
    contact_force_mag: Series,
    contact_state: Series,
    truth_pos: Series,
    truth_force: Series,
    speed: Series,
    traj: Strip,
    truth_traj: Strip,
    last_world_t_s: f64,
    last_traj_t_s: f64,
    last_contact: Option<ContactMsg>,
    /// Where the last contact row was placed on the MBED timeline.
    last_contact_t_s: Option<f64>,
    last_truth: Option<TruthMsg>,
    contact_drawn: bool,
    truth_drawn: bool,
    /// Newest MBED time seen for this robot: status and text lines are placed there on the
    /// MBED timeline (they carry only a receive time).
    latest_t_s: Option<f64>,
    /// The last contact/truth position row was a value (not a gap).
    contact_open: bool,
    truth_open: bool,
    /// A truth message arrived (its series' styling is logged).
    truth_seen: bool,
    bridge: BridgeClock,
    /// One per estimate stream (torque, pose, contact), indexed by [`Stream`].
    estimate_clock: [EstimateClock; 3],
    /// The ±1σ segment is on screen (cleared when the contact or its σ goes away).
    sigma_drawn: bool,
    /// The pushing loop (pusher state, commands, the true box).
    push: PushState,
}

/// What the writer keeps of one robot's pushing loop.
#[derive(Debug)]
struct PushState {
    /// A `push` message arrived (its series' styling is logged).
    seen: bool,
    /// Commanders seen (their series' styling is logged), sanitized `source`s.
    sources: BTreeSet<String>,
    /// The path last drawn, and whether to draw it again (a new file).
    path: Option<PathMsg>,
    path_dirty: bool,
    /// The mode last written to the text log.
    mode: Option<PushMode>,
    /// MBED time of the last box estimate row, and whether one is on screen.
    last_box_t_s: f64,
    box_drawn: bool,
    /// Truth's MBED time of the last true box row, and whether one is on screen.
    last_truth_box_t_s: f64,
    truth_box_drawn: bool,
}

impl Default for PushState {
    fn default() -> Self {
        Self {
            seen: false,
            sources: BTreeSet::new(),
            path: None,
            path_dirty: false,
            mode: None,
            last_box_t_s: f64::NEG_INFINITY,
            box_drawn: false,
            last_truth_box_t_s: f64::NEG_INFINITY,
            truth_box_drawn: false,
        }
    }
}

/// Spacing of the points of a drawn path's lines and arcs, m.
pub const PATH_STEP_M: f64 = 0.01;
/// The most points a drawn path has (a longer path is drawn with a coarser step).
pub const MAX_PATH_POINTS: usize = 20_000;
/// Length of the heading arrows of the box estimate and the true box, m.
pub const BOX_ARROW_M: f32 = 0.1;

/// The points of a path as a line strip: a polyline's own points; lines and arcs sampled by
/// arc length every [`PATH_STEP_M`] (at most [`MAX_PATH_POINTS`]), from the start to the end.
pub fn path_points(msg: &PathMsg) -> Result<Vec<[f32; 2]>, PathError> {
    if !msg.points_m.is_empty() {
        msg.validate()?;
        return Ok(msg
            .points_m
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32])
            .collect());
    }
    let path = cpe_pusher::path::Path::from_msg(msg)?;
    let len = path.length_m();
    let n = ((len / PATH_STEP_M).ceil() as usize).clamp(1, MAX_PATH_POINTS - 1);
    Ok((0..=n)
        .map(|i| {
            let p = path.point_at(len * i as f64 / n as f64);
            [p.x as f32, p.y as f32]
        })
        .collect())
}

impl RobotState {
    fn new(robot: &str) -> Self {
        Self {
            torque_l: Series::new(paths::torque(robot, "left"), 3),
            torque_r: Series::new(paths::torque(robot, "right"), 3),
            contact_pos: Series::new(paths::contact_from_left(robot), 3),
            contact_force: Series::new(paths::contact_force(robot), 1),
            contact_force_mag: Series::new(paths::contact_force_magnitude(robot), 1),
            contact_state: Series::new(paths::contact_state(robot), 1),
            truth_pos: Series::new(paths::truth_from_left(robot), 1),
            truth_force: Series::new(paths::truth_force(robot), 1),
            speed: Series::new(paths::speed(robot), 2),
            traj: Strip::default(),
            truth_traj: Strip::default(),
            last_world_t_s: f64::NEG_INFINITY,
            last_traj_t_s: f64::NEG_INFINITY,
            last_contact: None,
            last_contact_t_s: None,
            last_truth: None,
            contact_drawn: false,
            truth_drawn: false,
            latest_t_s: None,
            contact_open: false,
            truth_open: false,
            truth_seen: false,
            bridge: BridgeClock::new(),
            estimate_clock: Default::default(),
            sigma_drawn: false,
            push: PushState::default(),
        }
    }

    fn series_mut(&mut self) -> [&mut Series; 9] {
        [
            &mut self.torque_l,
            &mut self.torque_r,
            &mut self.contact_pos,
            &mut self.contact_force,
            &mut self.contact_force_mag,
            &mut self.contact_state,
            &mut self.truth_pos,
            &mut self.truth_force,
            &mut self.speed,
        ]
    }
}

/// Counters of a writer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct WriterStats {
    /// Events handled.
    pub events: u64,
    /// Entity rows sent to Rerun (a Scalars row, a world-view row, a text line…).
    pub rows: u64,
    /// Rerun calls that failed (serialization errors).
    pub errors: u64,
}

/// Where one row sits on the three timelines.
#[derive(Debug, Clone, Copy)]
struct Times {
    t_s: f64,
    rx_ns: i64,
    bridge_ns: Option<i64>,
}

/// Writes events into one recording stream.
pub struct RerunWriter {
    rec: RecordingStream,
    opts: WriterOptions,
    robots: BTreeMap<Arc<str>, RobotState>,
    new_robots: bool,
    stats: WriterStats,
}

impl RerunWriter {
    /// A writer on `rec`.
    pub fn new(rec: RecordingStream, opts: WriterOptions) -> Self {
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        Self {
            rec,
            opts,
            robots: BTreeMap::new(),
            new_robots: false,
            stats: WriterStats::default(),
        }
    }

    /// The stream written to.
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// Counters.
    pub fn stats(&self) -> WriterStats {
        self.stats
    }

    /// Robots seen so far, sorted.
    pub fn robots(&self) -> Vec<String> {
        self.robots.keys().map(|r| r.to_string()).collect()
    }

    /// `true` once after one or more robots appeared (the caller re-sends the blueprint).
    pub fn take_new_robots(&mut self) -> bool {
        std::mem::take(&mut self.new_robots)
    }

    /// Flush buffered rows into the current stream, then switch to `rec` (file rotation) and
    /// log every known robot's static data into it. Returns the old stream.
    pub fn replace_stream(&mut self, rec: RecordingStream) -> RecordingStream {
        self.flush_series();
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let old = std::mem::replace(&mut self.rec, rec);
        let robots: Vec<Arc<str>> = self.robots.keys().cloned().collect();
        for r in robots {
            let res = self.log_statics(&r);
            self.count(res);
            let (truth_seen, push_seen, sources) = match self.robots.get(&r) {
                Some(st) => (
                    st.truth_seen,
                    st.push.seen,
                    st.push.sources.iter().cloned().collect::<Vec<_>>(),
                ),
                None => (false, false, Vec::new()),
            };
            if truth_seen {
                let res = self.log_truth_statics(&r);
                self.count(res);
            }
            if push_seen {
                let res = self.log_push_statics(&r);
                self.count(res);
            }
            for source in sources {
                let res = self.log_command_statics(&r, &source);
                self.count(res);
            }
            if let Some(st) = self.robots.get_mut(&r) {
                // Force a fresh world view and trajectory in the new file.
                st.last_world_t_s = f64::NEG_INFINITY;
                st.last_traj_t_s = f64::NEG_INFINITY;
                st.traj.dirty = true;
                st.truth_traj.dirty = true;
                // And the path, the boxes and the current mode.
                st.push.path_dirty = st.push.path.is_some();
                st.push.mode = None;
                st.push.last_box_t_s = f64::NEG_INFINITY;
                st.push.last_truth_box_t_s = f64::NEG_INFINITY;
            }
        }
        old
    }

    fn count(&mut self, res: Result<usize, RecordingStreamError>) {
        match res {
            Ok(n) => self.stats.rows += n as u64,
            Err(err) => {
                self.stats.errors += 1;
                tracing::warn!(cause = %err, "rerun logging failed");
            }
        }
    }

    fn log_statics(&self, robot: &str) -> Result<usize, RecordingStreamError> {
        let rec = &self.rec;
        let g = self.opts.geometry;
        let wheel_series = SeriesLines::new()
            .with_names(["command", "disturbance", "reaction"])
            .with_colors([[120, 120, 120], [230, 160, 40], [40, 120, 230]]);
        rec.log_static(paths::torque(robot, "left"), &wheel_series)?;
        rec.log_static(paths::torque(robot, "right"), &wheel_series)?;
        rec.log_static(
            paths::contact_from_left(robot),
            &SeriesLines::new()
                .with_names(["estimate", "estimate +1σ", "estimate −1σ"])
                .with_colors([[40, 120, 230], [150, 190, 240], [150, 190, 240]])
                .with_widths([2.0, 1.0, 1.0]),
        )?;
        rec.log_static(
            paths::contact_force(robot),
            &SeriesLines::new()
                .with_names(["push estimate (N)"])
                .with_colors([[40, 120, 230]]),
        )?;
        rec.log_static(
            paths::contact_force_magnitude(robot),
            &SeriesLines::new()
                .with_names(["force magnitude estimate (N)"])
                .with_colors([[150, 70, 200]]),
        )?;
        rec.log_static(
            paths::contact_state(robot),
            &SeriesLines::new()
                .with_names(["in contact"])
                .with_colors([[220, 60, 60]]),
        )?;
        rec.log_static(
            paths::speed(robot),
            &SeriesLines::new().with_names(["v (m/s)", "ω (rad/s)"]),
        )?;
        // Body: from 0.1 m behind the axle to the bumper, a little wider than the track.
        let rear_m = -0.10;
        let half_w = g.track_width_m / 2.0 + 0.03;
        let cx = (rear_m + g.bumper_offset_m) / 2.0;
        let hx = (g.bumper_offset_m - rear_m) / 2.0;
        rec.log_static(
            paths::body(robot),
            &Boxes2D::from_centers_and_half_sizes([[cx as f32, 0.0]], [[hx as f32, half_w as f32]])
                .with_colors([[200, 200, 200]])
                .with_labels([robot]),
        )?;
        rec.log_static(
            paths::bumper(robot),
            &LineStrips2D::new([[
                [g.bumper_offset_m as f32, (g.track_width_m / 2.0) as f32],
                [g.bumper_offset_m as f32, (-g.track_width_m / 2.0) as f32],
            ]])
            .with_colors([[250, 200, 0]])
            .with_radii([0.008]),
        )?;
        Ok(11)
    }

    fn robot_state(&mut self, robot: &Arc<str>) -> &mut RobotState {
        if !self.robots.contains_key(robot) {
            let res = self.log_statics(robot);
            self.count(res);
            self.robots
                .insert(Arc::clone(robot), RobotState::new(robot));
            self.new_robots = true;
        }
        self.robots.get_mut(robot).expect("inserted above")
    }

    /// Log one event (buffered for the per-sample series).
    pub fn handle(&mut self, ev: &Event) {
        self.stats.events += 1;
        let rx_ns = ev.rx_unix_ns.min(i64::MAX as u64) as i64;
        if let Some(t) = ev.payload.t_s() {
            let st = self.robot_state(&ev.robot);
            if st.latest_t_s.is_none_or(|l| t > l) {
                st.latest_t_s = Some(t);
            }
        }
        let res = match &ev.payload {
            Payload::Torque(m) => self.on_torque(&ev.robot, rx_ns, m),
            Payload::Pose(m) => self.on_pose(&ev.robot, rx_ns, m),
            Payload::Contact(m) => self.on_contact(&ev.robot, rx_ns, m),
            Payload::Truth(m) => self.on_truth(&ev.robot, rx_ns, m),
            Payload::Status(m) => self.on_status(&ev.robot, rx_ns, m),
            Payload::Log(m) => self.on_log(&ev.robot, rx_ns, m),
            Payload::Push(m) => self.on_push(&ev.robot, rx_ns, m),
            Payload::Cmd(m) => self.on_cmd(&ev.robot, rx_ns, m),
            // Not drawn: the raw samples only give the bridge's clock.
            Payload::Raw(m) => {
                self.robot_state(&ev.robot)
                    .bridge
                    .on_raw(m.sample.seq, m.rx_unix_ns);
                Ok(0)
            }
            Payload::Latest(_) => Ok(0),
        };
        self.count(res);
        let max = self.opts.max_buffered_rows;
        if let Some(st) = self.robots.get(&ev.robot) {
            let full = [&st.torque_l, &st.contact_pos, &st.speed]
                .iter()
                .any(|s| s.len() >= max);
            if full {
                self.flush_robot(&ev.robot.clone());
            }
        }
    }

    fn push_row(
        &mut self,
        robot: &Arc<str>,
        which: fn(&mut RobotState) -> &mut Series,
        t: Times,
        vals: &[f64],
    ) -> Result<usize, RecordingStreamError> {
        let (batching, rx_timeline) = (self.opts.batching, self.opts.rx_timeline);
        self.robot_state(robot); // creates it (and logs its statics) on first sight
        let rec = &self.rec;
        let st = self.robots.get_mut(robot).expect("created above");
        let s = which(st);
        debug_assert_eq!(vals.len(), s.width);
        match batching {
            Batching::Columns => {
                let mut sent = 0;
                // A column is all rows or none: send what is buffered when the bridge clock
                // appears or goes away.
                if !s.t_s.is_empty() && (s.bridge_ns.len() == s.t_s.len()) != t.bridge_ns.is_some()
                {
                    sent = s.flush(rec)?;
                }
                s.t_s.push(t.t_s);
                if rx_timeline {
                    s.rx_ns.push(t.rx_ns);
                }
                if let Some(b) = t.bridge_ns {
                    s.bridge_ns.push(b);
                }
                s.values.extend_from_slice(vals);
                Ok(sent) // this row is counted when flushed
            }
            Batching::PerRow => {
                let entity = s.entity.clone();
                self.set_times(Some(t.t_s), t.rx_ns, t.bridge_ns);
                self.rec.log(entity, &Scalars::new(vals.iter().copied()))?;
                Ok(1)
            }
        }
    }

    fn set_times(&self, t_s: Option<f64>, rx_ns: i64, bridge_ns: Option<i64>) {
        match t_s {
            Some(t) => self.rec.set_duration_secs(TIMELINE_MBED, t),
            // Without a receive time, a row before the first sample (boot text) sits at 0.
            None if !self.opts.rx_timeline => self.rec.set_duration_secs(TIMELINE_MBED, 0.0),
            None => self.rec.disable_timeline(TIMELINE_MBED),
        }
        if self.opts.rx_timeline {
            self.rec.set_timestamp_nanos_since_epoch(TIMELINE_RX, rx_ns);
        }
        match bridge_ns {
            Some(b) => self.rec.set_timestamp_nanos_since_epoch(TIMELINE_BRIDGE, b),
            None => self.rec.disable_timeline(TIMELINE_BRIDGE),
        }
    }

    fn times(&mut self, robot: &Arc<str>, seq: u64, t_s: f64, rx_ns: i64, stream: Stream) -> Times {
        let st = self.robot_state(robot);
        let t_s = match stream {
            Stream::Truth => t_s,
            estimate => st.estimate_clock[estimate as usize].place(seq, t_s, st.bridge.exact(seq)),
        };
        let bridge_ns = st.bridge.at(seq, t_s, stream);
        Times {
            t_s,
            rx_ns,
            bridge_ns,
        }
    }

    fn on_torque(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &TorqueMsg,
    ) -> Result<usize, RecordingStreamError> {
        let t = self.times(robot, m.seq, m.t_s, rx_ns, Stream::Torque);
        let l = [m.left.command_nm, m.left.disturbance_nm, m.left.reaction_nm];
        let r = [
            m.right.command_nm,
            m.right.disturbance_nm,
            m.right.reaction_nm,
        ];
        let a = self.push_row(robot, |s| &mut s.torque_l, t, &l)?;
        let b = self.push_row(robot, |s| &mut s.torque_r, t, &r)?;
        Ok(a + b)
    }

    fn on_contact(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &ContactMsg,
    ) -> Result<usize, RecordingStreamError> {
        let t = self.times(robot, m.seq, m.t_s, rx_ns, Stream::Contact);
        let mut n = 0;
        let silent = self
            .robot_state(robot)
            .last_contact_t_s
            .is_some_and(|last| t.t_s - last > ESTIMATE_GAP_S);
        self.robot_state(robot).last_contact_t_s = Some(t.t_s);
        if silent {
            // The estimator was silent (killed, restarted, cut off): a NaN row just before this
            // one ends every contact line, so the plots show the gap instead of a straight
            // line across it.
            let brk = Times {
                t_s: t.t_s - 1e-6,
                rx_ns: t.rx_ns.saturating_sub(1),
                bridge_ns: t.bridge_ns.map(|b| b.saturating_sub(1)),
            };
            if self.robot_state(robot).contact_open {
                n += self.push_row(robot, |s| &mut s.contact_pos, brk, &[f64::NAN; 3])?;
                self.robot_state(robot).contact_open = false;
            }
            n += self.push_row(robot, |s| &mut s.contact_force, brk, &[f64::NAN])?;
            n += self.push_row(robot, |s| &mut s.contact_force_mag, brk, &[f64::NAN])?;
            n += self.push_row(robot, |s| &mut s.contact_state, brk, &[f64::NAN])?;
        }
        let open = self.robot_state(robot).contact_open;
        if let (true, Some(x)) = (m.in_contact, m.from_left_m) {
            let s = m.std_m.unwrap_or(0.0);
            n += self.push_row(robot, |s| &mut s.contact_pos, t, &[x, x + s, x - s])?;
            self.robot_state(robot).contact_open = true;
        } else if open {
            // A NaN row ends the line: separate contacts are not joined across the gap.
            n += self.push_row(robot, |s| &mut s.contact_pos, t, &[f64::NAN; 3])?;
            self.robot_state(robot).contact_open = false;
        }
        n += self.push_row(robot, |s| &mut s.contact_force, t, &[m.force_n])?;
        // NaN out of contact: the line shows only where there is a contact force to compare
        // with the truth's (a magnitude).
        let magnitude = m.force_magnitude_n.unwrap_or(f64::NAN);
        n += self.push_row(robot, |s| &mut s.contact_force_mag, t, &[magnitude])?;
        n += self.push_row(
            robot,
            |s| &mut s.contact_state,
            t,
            &[f64::from(u8::from(m.in_contact))],
        )?;
        self.robot_state(robot).last_contact = Some(*m);
        Ok(n)
    }

    /// The truth series' styling, logged when a robot's first truth arrives (a real robot has
    /// none, and its recording gets no truth entity).
    fn log_truth_statics(&self, robot: &str) -> Result<usize, RecordingStreamError> {
        let rec = &self.rec;
        rec.log_static(
            paths::truth_from_left(robot),
            &SeriesLines::new()
                .with_names(["truth"])
                .with_colors([[40, 180, 80]])
                .with_widths([2.0]),
        )?;
        rec.log_static(
            paths::truth_force(robot),
            &SeriesLines::new()
                .with_names(["force truth (N)"])
                .with_colors([[40, 180, 80]]),
        )?;
        Ok(2)
    }

    fn on_truth(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &TruthMsg,
    ) -> Result<usize, RecordingStreamError> {
        let t = self.times(robot, m.seq, m.t_s, rx_ns, Stream::Truth);
        let mut n = 0;
        if !self.robot_state(robot).truth_seen {
            self.robot_state(robot).truth_seen = true;
            n += self.log_truth_statics(robot)?;
        }
        let open = self.robot_state(robot).truth_open;
        if let (true, Some(x)) = (m.in_contact, m.from_left_m) {
            n += self.push_row(robot, |s| &mut s.truth_pos, t, &[x])?;
            self.robot_state(robot).truth_open = true;
        } else if open {
            n += self.push_row(robot, |s| &mut s.truth_pos, t, &[f64::NAN])?;
            self.robot_state(robot).truth_open = false;
        }
        n += self.push_row(robot, |s| &mut s.truth_force, t, &[m.force_n])?;
        let world_period = self.opts.world_period_s;
        let st = self.robot_state(robot);
        st.last_truth = Some(*m);
        st.truth_traj.push([m.x_m as f32, m.y_m as f32]);
        // The true box, at the world view's rate (on the truth's own clock).
        let p = &mut st.push;
        let due = t.t_s - p.last_truth_box_t_s >= world_period || t.t_s < p.last_truth_box_t_s;
        if !due || (m.object_pose.is_none() && !p.truth_box_drawn) {
            return Ok(n);
        }
        p.last_truth_box_t_s = t.t_s;
        p.truth_box_drawn = m.object_pose.is_some();
        self.set_times(Some(t.t_s), rx_ns, t.bridge_ns);
        n += self.log_box(
            &paths::truth_box(robot),
            &paths::truth_box_heading(robot),
            m.object_pose.map(|b| (b.x_m, b.y_m, b.heading_rad)),
            TRUTH_COLOR,
            "box (truth)",
        )?;
        Ok(n)
    }

    /// A box's centre and heading arrow, or (`None`) clear them.
    fn log_box(
        &self,
        centre_path: &str,
        heading_path: &str,
        pose: Option<(f64, f64, f64)>,
        color: [u8; 3],
        label: &str,
    ) -> Result<usize, RecordingStreamError> {
        let rec = &self.rec;
        match pose {
            Some((x, y, h)) => {
                let c = [x as f32, y as f32];
                rec.log(
                    centre_path,
                    &Points2D::new([c])
                        .with_radii([0.02])
                        .with_colors([color])
                        .with_labels([label]),
                )?;
                let h = h as f32;
                rec.log(
                    heading_path,
                    &Arrows2D::from_vectors([[BOX_ARROW_M * h.cos(), BOX_ARROW_M * h.sin()]])
                        .with_origins([c])
                        .with_colors([color]),
                )?;
            }
            None => {
                rec.log(centre_path, &Points2D::clear_fields())?;
                rec.log(heading_path, &Arrows2D::clear_fields())?;
            }
        }
        Ok(2)
    }

    /// The pusher's series' styling, logged on a robot's first `push` (a robot without a
    /// pusher gets no pushing entity).
    fn log_push_statics(&self, robot: &str) -> Result<usize, RecordingStreamError> {
        let rec = &self.rec;
        rec.log_static(
            paths::push_progress(robot),
            &SeriesLines::new()
                .with_names(["push progress (0–1)"])
                .with_colors([PUSH_COLOR]),
        )?;
        rec.log_static(
            paths::push_lateral_error(robot),
            &SeriesLines::new()
                .with_names(["box off the path (m)"])
                .with_colors([[200, 80, 160]]),
        )?;
        Ok(2)
    }

    /// One commander's series' styling, logged on its first `cmd`.
    fn log_command_statics(
        &self,
        robot: &str,
        source: &str,
    ) -> Result<usize, RecordingStreamError> {
        self.rec.log_static(
            paths::command(robot, source),
            &SeriesLines::new()
                .with_names([format!("{source} v (m/s)"), format!("{source} ω (rad/s)")])
                .with_colors([[90, 90, 90], [170, 170, 170]])
                .with_widths([1.5, 1.5]),
        )?;
        Ok(1)
    }

    /// MBED and bridge time of a pusher row stamped `t_s` (the estimator's clock of its newest
    /// estimate): moved as the pose stream is across estimator restarts, and given the bridge
    /// time the pose stream has there.
    fn push_times(&mut self, robot: &Arc<str>, t_s: f64) -> (f64, Option<i64>) {
        let st = self.robot_state(robot);
        let placed = t_s + st.estimate_clock[Stream::Pose as usize].offset_s;
        (placed, st.bridge.follow(placed, Stream::Pose))
    }

    fn on_push(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &PushMsg,
    ) -> Result<usize, RecordingStreamError> {
        let (t_s, bridge_ns) = self.push_times(robot, m.t_s);
        let mut n = 0;
        if !self.robot_state(robot).push.seen {
            self.robot_state(robot).push.seen = true;
            n += self.log_push_statics(robot)?;
        }
        self.set_times(Some(t_s), rx_ns, bridge_ns);
        let world_period = self.opts.world_period_s;
        let st = self.robot_state(robot);
        let p = &mut st.push;
        // The path: when it changes (it comes again once a second), or into a new file.
        let new_path = match &m.path {
            Some(path) if p.path.as_ref() != Some(path) => {
                p.path = Some(path.clone());
                true
            }
            _ => false,
        };
        let draw_path = (new_path || p.path_dirty).then(|| p.path.clone()).flatten();
        p.path_dirty = false;
        let mode_changed = p.mode != Some(m.mode);
        p.mode = Some(m.mode);
        let due = t_s - p.last_box_t_s >= world_period || t_s < p.last_box_t_s;
        let draw_box = due && (m.box_estimate.is_some() || p.box_drawn);
        if draw_box {
            p.last_box_t_s = t_s;
            p.box_drawn = m.box_estimate.is_some();
        }
        let rec = &self.rec;
        if let Some(path) = draw_path {
            match path_points(&path) {
                Ok(points) => {
                    rec.log(
                        paths::push_path(robot),
                        &LineStrips2D::new([points])
                            .with_colors([PUSH_COLOR])
                            .with_radii([0.006])
                            .with_labels(["path"]),
                    )?;
                    n += 1;
                }
                Err(err) => {
                    tracing::warn!(robot = %robot, cause = %err, "the pusher's path cannot be drawn");
                }
            }
        }
        if mode_changed {
            let mut text = format!("pusher: {}", m.mode.name());
            if m.recoveries > 0 {
                text.push_str(&format!(" (recoveries {})", m.recoveries));
            }
            if let Some(reason) = &m.reason {
                text.push_str(&format!(": {reason}"));
            }
            let level = match m.mode {
                PushMode::Failed => rerun::TextLogLevel::ERROR,
                PushMode::Recover => rerun::TextLogLevel::WARN,
                _ => rerun::TextLogLevel::INFO,
            };
            rec.log(
                paths::push_mode(robot),
                &TextLog::new(text).with_level(level),
            )?;
            n += 1;
        }
        rec.log(paths::push_progress(robot), &Scalars::new([m.progress]))?;
        rec.log(
            paths::push_lateral_error(robot),
            &Scalars::new([m.lateral_error_m.unwrap_or(f64::NAN)]),
        )?;
        n += 2;
        if draw_box {
            let label = match m.box_estimate {
                Some(b) if !b.live => "box (estimate, held)",
                _ => "box (estimate)",
            };
            n += self.log_box(
                &paths::box_estimate(robot),
                &paths::box_estimate_heading(robot),
                m.box_estimate.map(|b| (b.x_m, b.y_m, b.heading_rad)),
                PUSH_COLOR,
                label,
            )?;
        }
        Ok(n)
    }

    fn on_cmd(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &CmdMsg,
    ) -> Result<usize, RecordingStreamError> {
        let source = sanitize(m.source.as_deref().unwrap_or("unnamed"));
        let mut n = 0;
        if self.robot_state(robot).push.sources.insert(source.clone()) {
            n += self.log_command_statics(robot, &source)?;
        }
        // A command carries no MBED time: it is placed at the newest pose (or, without one, the
        // newest sample), and on the bridge's clock there.
        let st = self.robot_state(robot);
        let t_s = st.estimate_clock[Stream::Pose as usize]
            .last
            .map(|(_, t, _)| t)
            .or(st.latest_t_s);
        let bridge_ns = t_s.and_then(|t| st.bridge.follow(t, Stream::Pose));
        self.set_times(t_s, rx_ns, bridge_ns);
        self.rec.log(
            paths::command(robot, &source),
            &Scalars::new([m.v_m_s, m.omega_rad_s]),
        )?;
        Ok(n + 1)
    }

    fn on_pose(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &PoseMsg,
    ) -> Result<usize, RecordingStreamError> {
        let t = self.times(robot, m.seq, m.t_s, rx_ns, Stream::Pose);
        let mut n = self.push_row(robot, |s| &mut s.speed, t, &[m.v_m_s, m.omega_rad_s])?;
        let (world_period, traj_period, g, k) = (
            self.opts.world_period_s,
            self.opts.trajectory_period_s,
            self.opts.geometry,
            self.opts.arrow_m_per_n,
        );
        let st = self.robot_state(robot);
        st.traj.push([m.x_m as f32, m.y_m as f32]);
        let draw_world = m.t_s - st.last_world_t_s >= world_period || m.t_s < st.last_world_t_s;
        let draw_traj = m.t_s - st.last_traj_t_s >= traj_period || m.t_s < st.last_traj_t_s;
        if !draw_world && !draw_traj {
            return Ok(n);
        }
        let contact = st
            .last_contact
            .filter(|c| c.in_contact)
            .and_then(|c| c.from_left_m.map(|x| (x, c.force_n, c.std_m)));
        let truth = st
            .last_truth
            .filter(|t| t.in_contact)
            .and_then(|t| t.from_left_m);
        let (was_contact, was_truth, was_sigma) =
            (st.contact_drawn, st.truth_drawn, st.sigma_drawn);
        let traj = (draw_traj && st.traj.dirty).then(|| st.traj.points.clone());
        let truth_traj = (draw_traj && st.truth_traj.dirty).then(|| st.truth_traj.points.clone());
        if draw_world {
            st.last_world_t_s = m.t_s;
            st.contact_drawn = contact.is_some();
            st.truth_drawn = truth.is_some();
            st.sigma_drawn = contact.is_some_and(|c| c.2.is_some());
        }
        if draw_traj {
            st.last_traj_t_s = m.t_s;
            st.traj.dirty = false;
            st.truth_traj.dirty = false;
        }
        self.set_times(Some(m.t_s), rx_ns, t.bridge_ns);
        let rec = &self.rec;
        if draw_world {
            rec.log(
                paths::robot_frame(robot),
                &Transform3D::from_translation_rotation(
                    [m.x_m as f32, m.y_m as f32, 0.0],
                    rerun::RotationAxisAngle::new(
                        [0.0, 0.0, 1.0],
                        rerun::Angle::from_radians(m.heading_rad as f32),
                    ),
                ),
            )?;
            n += 1;
            match contact {
                Some((x, force_n, std_m)) => {
                    let p = g.bumper_point(x);
                    let len = (force_n.max(0.0) * k) as f32;
                    rec.log(
                        paths::contact_point(robot),
                        &Points2D::new([p])
                            .with_radii([0.015])
                            .with_colors([[40, 120, 230]]),
                    )?;
                    // The object pushes back on the bumper: the arrow ends at the contact point.
                    rec.log(
                        paths::force_arrow(robot),
                        &Arrows2D::from_vectors([[-len, 0.0]])
                            .with_origins([[p[0] + len, p[1]]])
                            .with_colors([[230, 60, 60]])
                            .with_labels([format!("{force_n:.1} N")]),
                    )?;
                    n += 2;
                    if let Some(sd) = std_m {
                        // ±1σ along the bumper line, centred on the estimate.
                        rec.log(
                            paths::contact_sigma(robot),
                            &LineStrips2D::new([[g.bumper_point(x - sd), g.bumper_point(x + sd)]])
                                .with_colors([[150, 190, 240]])
                                .with_radii([0.012])
                                .with_labels([format!("±{:.1} mm", sd * 1e3)]),
                        )?;
                        n += 1;
                    }
                }
                None if was_contact => {
                    rec.log(paths::contact_point(robot), &Points2D::clear_fields())?;
                    rec.log(paths::force_arrow(robot), &Arrows2D::clear_fields())?;
                    n += 2;
                }
                None => {}
            }
            if was_sigma && contact.is_none_or(|c| c.2.is_none()) {
                rec.log(paths::contact_sigma(robot), &LineStrips2D::clear_fields())?;
                n += 1;
            }
            match truth {
                Some(x) => {
                    rec.log(
                        paths::truth_point(robot),
                        &Points2D::new([g.bumper_point(x)])
                            .with_radii([0.01])
                            .with_colors([[40, 180, 80]]),
                    )?;
                    n += 1;
                }
                None if was_truth => {
                    rec.log(paths::truth_point(robot), &Points2D::clear_fields())?;
                    n += 1;
                }
                None => {}
            }
        }
        if let Some(points) = traj {
            rec.log(
                paths::trajectory(robot),
                &LineStrips2D::new([points])
                    .with_colors([[40, 120, 230]])
                    .with_radii([0.004]),
            )?;
            n += 1;
        }
        if let Some(points) = truth_traj {
            rec.log(
                paths::truth_trajectory(robot),
                &LineStrips2D::new([points])
                    .with_colors([[40, 180, 80]])
                    .with_radii([0.002]),
            )?;
            n += 1;
        }
        Ok(n)
    }

    fn on_status(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<usize, RecordingStreamError> {
        self.robot_state(robot);
        let service = m
            .get("service")
            .and_then(|v| v.as_str())
            .map(sanitize)
            .unwrap_or_else(|| "service".to_owned());
        let mut counters = Vec::new();
        flatten_numbers("", m, &mut counters);
        let t = self.robot_state(robot).latest_t_s;
        // A status is about the service, not about one sample: no bridge time.
        self.set_times(t, rx_ns, None);
        for (name, v) in &counters {
            let group = StatusGroup::of(name);
            self.rec.log(
                paths::status(robot, &service, group, name),
                &Scalars::new([*v]),
            )?;
        }
        Ok(counters.len())
    }

    fn on_log(
        &mut self,
        robot: &Arc<str>,
        rx_ns: i64,
        m: &LogMsg,
    ) -> Result<usize, RecordingStreamError> {
        let t = self.robot_state(robot).latest_t_s;
        // The bridge stamped the line when it came off the serial port (0: no clock, a capture).
        let bridge = (m.rx_unix_ns > 0).then(|| m.rx_unix_ns.min(i64::MAX as u64) as i64);
        self.set_times(t, rx_ns, bridge);
        self.rec.log(
            paths::log(robot),
            &TextLog::new(m.text.as_str()).with_level(rerun::TextLogLevel::INFO),
        )?;
        Ok(1)
    }

    fn flush_robot(&mut self, robot: &Arc<str>) {
        let Some(st) = self.robots.get_mut(robot) else {
            return;
        };
        let mut rows = 0usize;
        let mut errors = 0u64;
        for s in st.series_mut() {
            match s.flush(&self.rec) {
                Ok(n) => rows += n,
                Err(err) => {
                    errors += 1;
                    tracing::warn!(entity = %s.entity, cause = %err, "rerun send_columns failed");
                }
            }
        }
        self.stats.rows += rows as u64;
        self.stats.errors += errors;
    }

    /// Send every buffered row. Returns the number of rows sent.
    pub fn flush_series(&mut self) -> usize {
        let before = self.stats.rows;
        let robots: Vec<Arc<str>> = self.robots.keys().cloned().collect();
        for r in &robots {
            self.flush_robot(r);
        }
        (self.stats.rows - before) as usize
    }
}

/// The colour of the pusher's entities (path, box estimate, progress).
const PUSH_COLOR: [u8; 3] = [240, 140, 20];
/// The colour of every truth entity.
const TRUTH_COLOR: [u8; 3] = [40, 180, 80];

/// Entity-path-safe name.
fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Every number (and bool, as 0/1) in a JSON object, with nested keys joined by `/`.
fn flatten_numbers(
    prefix: &str,
    m: &serde_json::Map<String, serde_json::Value>,
    out: &mut Vec<(String, f64)>,
) {
    for (k, v) in m {
        let name = if prefix.is_empty() {
            sanitize(k)
        } else {
            format!("{prefix}/{}", sanitize(k))
        };
        match v {
            serde_json::Value::Number(n) => {
                if let Some(f) = n.as_f64() {
                    out.push((name, f));
                }
            }
            serde_json::Value::Bool(b) => out.push((name, f64::from(u8::from(*b)))),
            serde_json::Value::Object(inner) => flatten_numbers(&name, inner, out),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bumper_point_follows_the_left_wheel_convention() {
        let g = Geometry::default();
        assert_eq!(g.bumper_point(0.0), [0.2, 0.1875]); // at the left wheel: +y
        let mid = g.bumper_point(0.1875);
        assert!(mid[1].abs() < 1e-6);
        assert!(g.bumper_point(0.375)[1] < -0.18); // at the right wheel: −y
    }

    #[test]
    fn status_numbers_are_flattened() {
        let v: serde_json::Value = serde_json::json!({
            "service": "bridge", "samples": 10, "lost": 0, "rate_hz": 999.5,
            "ok": true, "name": "x", "inner": {"bad_lines": 3}
        });
        let mut out = Vec::new();
        flatten_numbers("", v.as_object().expect("object"), &mut out);
        out.sort_by(|a, b| a.0.cmp(&b.0));
        let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            ["inner/bad_lines", "lost", "ok", "rate_hz", "samples"]
        );
        assert_eq!(out[3].1, 999.5);
    }

    #[test]
    fn bridge_clock_survives_an_estimator_restart_and_bridges_an_mbed_reset() {
        let t0 = 1_700_000_000_000_000_000u64;
        let mut c = BridgeClock::new();
        assert_eq!(c.at(5, 0.0, Stream::Contact), None, "no raw seen yet");
        // The bridge stamps raw seq 4_000_000_000.. (about to wrap) 1 ms apart.
        let first = 4_294_966_000u32;
        for k in 0..3000u32 {
            c.on_raw(first.wrapping_add(k), t0 + u64::from(k) * 1_000_000);
        }
        // A late-joining (or restarted) estimator unwraps from the raw seq it first saw, with
        // t_s from 0: its rows still land at the bridge's times, across the seq wrap.
        let joined = u64::from(first) + 1500;
        for k in 0..1000u64 {
            let got = c.at(joined + k, k as f64 * 1e-3, Stream::Contact);
            assert_eq!(got, Some((t0 + (1500 + k) * 1_000_000) as i64), "row {k}");
        }
        // Truth carries the wire seq.
        assert_eq!(
            c.at(u64::from(first.wrapping_add(2999)), 9.0, Stream::Truth),
            Some((t0 + 2999 * 1_000_000) as i64)
        );
        // After an MBED reset the unwrapped seq no longer follows the wire seq: the rows move
        // on from the last match by MBED time.
        let last_t = 0.999;
        let after = c.at((1 << 33) + 100_000, last_t + 0.5, Stream::Contact);
        assert_eq!(after, Some((t0 + 2499 * 1_000_000 + 500_000_000) as i64));
    }

    #[test]
    fn estimate_clock_moves_a_restarted_estimator_past_its_outage() {
        let mut c = EstimateClock::default();
        let ns = |s: f64| Some((1e18 + s * 1e9) as i64);
        // The first run: seq 100.., t_s from 0, 1 ms apart.
        for k in 0..3000u64 {
            let t = k as f64 * 1e-3;
            assert_eq!(
                c.place(100 + k, t, ns(t)),
                t,
                "the first run is placed as is"
            );
        }
        // Killed after 2.999 s; restarted 2 s later: seq 5100.., t_s from 0 again.
        let placed = c.place(5100, 0.0, ns(5.0));
        assert!(
            (placed - 5.0).abs() < 1e-6,
            "placed after the outage: {placed}"
        );
        let next = c.place(5101, 1e-3, ns(5.001));
        assert!((next - 5.001).abs() < 1e-6, "{next}");
        // Without the bridge's clock: 1 ms per seq.
        let mut c = EstimateClock::default();
        c.place(10, 4.0, None);
        let placed = c.place(2010, 0.0, None);
        assert!((placed - 6.0).abs() < 1e-9, "{placed}");
        // Small reorderings between streams are not restarts.
        assert!((c.place(2009, -1e-3, None) - 5.999).abs() < 1e-9);
    }

    #[test]
    fn strip_thins_close_points() {
        let mut s = Strip::default();
        for i in 0..100 {
            s.push([i as f32 * 0.001, 0.0]); // 1 mm steps: kept every 5 mm
        }
        assert!(
            s.points.len() >= 19 && s.points.len() <= 21,
            "{}",
            s.points.len()
        );
    }
}
