//! The command gate: what the bridge lets through to the wheels, as plain math.
//!
//! [`CommandGate`] is a function of (state, inputs, now) → the line to write down (`$CMD1` or
//! `$STOP`, a [`Command`]); it reads no clock and does no I/O, so the serial bridge and the live
//! simulator run the same gate, and tests drive it with a made-up clock. Time is seconds on the
//! host's monotonic clock: the robot's own receive time, never the sender's.
//!
//! * [`CommandGate::on_cmd`]: a `cpe/<robot>/cmd` payload. It is refused, and counted under the
//!   first reason that applies, when it is malformed, has a NaN or infinite speed, comes from a
//!   source that is not one of the `--commander` names (when they are given), arrives while the
//!   e-stop is engaged, is stale (its `seq` not newer than the last one taken from its source,
//!   unless that source was silent for a timeout: a restarted commander), or asks for more than
//!   `[limits]` allows (`|v|` or `|ω|`: refused, not clamped, so that a wrong commander is seen
//!   rather than obeyed at the limit). A command from a source of lower priority than the one
//!   driving (an earlier `--commander`) is preempted. A taken command becomes the target, and
//!   the output moves towards it within the acceleration and deceleration limits; its wheel
//!   speeds are written at once.
//! * [`CommandGate::on_estop`]: engage (latched: every command is refused until a release) or
//!   release. Engaging writes `$STOP` at once; after a release the robot moves only on fresh
//!   commands.
//! * [`CommandGate::on_commander_gone`]: a liveliness token `cpe/<robot>/alive/<source>`
//!   disappeared. If it is the driving commander's and its last command asked for motion, the
//!   dead-man switch engages the e-stop.
//! * [`CommandGate::tick`], every [`TICK`]: the watchdog (no fresh command from the driver for
//!   `command_timeout_s` → `$STOP`), the ramp towards the target, and a `$STOP` once a second
//!   while stopped (the first one at start: it also ends any stream the firmware still follows
//!   from before).

use std::time::Duration;

use cpe_protocol::command::{wheel_speeds_rad_s, CmdMsg, EstopMsg, LimitsConfig};
use cpe_protocol::downlink::{Command, WheelSpeeds, MAX_WHEEL_SPEED_MRAD_S};
use cpe_protocol::status::CommandStats;

/// How often [`CommandGate::tick`] should run: the ramp's step and the keep-alive of `$CMD1`
/// lines while driving (the firmware's own watchdog wants one within 500 ms).
pub const TICK: Duration = Duration::from_millis(20);

/// While stopped, `$STOP` is repeated this often, s.
pub const STOP_REPEAT_S: f64 = 1.0;

/// A ramp step never integrates more than this, s (a late tick does not jump).
const MAX_STEP_S: f64 = 0.1;

/// The robot the gate drives and what it allows.
#[derive(Debug, Clone, PartialEq)]
pub struct GateConfig {
    /// `[limits]` of the robot config.
    pub limits: LimitsConfig,
    /// W, m.
    pub track_width_m: f64,
    /// r, m.
    pub wheel_radius_m: f64,
    /// Commanders allowed to drive, highest priority first (`--commander`); empty: any source,
    /// all of the same priority.
    pub commanders: Vec<String>,
}

impl GateConfig {
    /// The gate of `config`'s robot, with `commanders`.
    pub fn new(config: &cpe_protocol::config::RobotConfig, commanders: Vec<String>) -> Self {
        Self {
            limits: config.limits,
            track_width_m: config.robot.track_width_m,
            wheel_radius_m: config.robot.wheel_radius_m,
            commanders,
        }
    }
}

/// Why a command was not forwarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Not a JSON command.
    Malformed,
    /// NaN or infinite.
    NonFinite,
    /// Not one of the `--commander` names.
    UnknownSource,
    /// The e-stop is engaged.
    Estop,
    /// Not newer than the last command taken from its source.
    Stale,
    /// Beyond `[limits]`.
    OverLimit,
    /// A higher-priority commander drives.
    Preempted,
}

impl Refusal {
    /// Its name in the log and the status.
    pub fn name(self) -> &'static str {
        match self {
            Self::Malformed => "malformed",
            Self::NonFinite => "non_finite",
            Self::UnknownSource => "unknown_source",
            Self::Estop => "estop",
            Self::Stale => "stale",
            Self::OverLimit => "over_limit",
            Self::Preempted => "preempted",
        }
    }
}

/// What the gate knows of one commander.
#[derive(Debug, Clone)]
struct Source {
    name: String,
    last_seq: u64,
    last_at_s: f64,
}

/// The command gate of one robot.
#[derive(Debug, Clone)]
pub struct CommandGate {
    cfg: GateConfig,
    sources: Vec<Source>,
    /// The driving source (index into `sources`) and its target twist.
    driver: Option<(usize, (f64, f64))>,
    /// The last source that drove and whether its last command asked for motion (the dead-man
    /// switch watches its token).
    last_driver: Option<(String, bool)>,
    /// The twist sent down now (after the ramp), and when it was stepped.
    out: (f64, f64),
    stepped_at_s: Option<f64>,
    /// Sending wheel speeds (else stopped).
    moving: bool,
    last_stop_s: Option<f64>,
    downlink_seq: u32,
    stats: CommandStats,
}

impl CommandGate {
    /// A stopped gate.
    pub fn new(cfg: GateConfig) -> Self {
        Self {
            cfg,
            sources: Vec::new(),
            driver: None,
            last_driver: None,
            out: (0.0, 0.0),
            stepped_at_s: None,
            moving: false,
            last_stop_s: None,
            downlink_seq: 0,
            stats: CommandStats::default(),
        }
    }

    /// The counters and state.
    pub fn stats(&self) -> &CommandStats {
        &self.stats
    }

    /// The twist being sent down now (after the ramp), m/s and rad/s.
    pub fn output(&self) -> (f64, f64) {
        self.out
    }

    /// Count a line as written down (`true`) or not (`false`).
    pub fn count_written(&mut self, written: bool) {
        if written {
            self.stats.lines_written += 1;
        } else {
            self.stats.lines_not_written += 1;
        }
    }

    /// A `cmd` payload (`Err` when it did not decode) received at `now_s`. The line to write at
    /// once, or why the command was not forwarded (counted either way).
    pub fn on_cmd(&mut self, cmd: Result<&CmdMsg, ()>, now_s: f64) -> Result<Command, Refusal> {
        self.stats.received += 1;
        let refused = self.check(cmd, now_s);
        match refused {
            Ok(cmd) => {
                let target = (cmd.v_m_s, cmd.omega_rad_s);
                let index = self.source_index(cmd.source.as_deref());
                let src = &mut self.sources[index];
                src.last_seq = cmd.seq;
                src.last_at_s = now_s;
                let name = src.name.clone();
                self.driver = Some((index, target));
                self.last_driver = Some((name.clone(), target != (0.0, 0.0)));
                self.stats.driver = Some(name);
                self.stats.forwarded += 1;
                if !self.moving {
                    self.moving = true;
                    self.stepped_at_s = Some(now_s);
                }
                Ok(self.step(now_s))
            }
            Err(why) => {
                let r = &mut self.stats.refused;
                match why {
                    Refusal::Malformed => r.malformed += 1,
                    Refusal::NonFinite => r.non_finite += 1,
                    Refusal::UnknownSource => r.unknown_source += 1,
                    Refusal::Estop => r.estop += 1,
                    Refusal::Stale => r.stale += 1,
                    Refusal::OverLimit => r.over_limit += 1,
                    Refusal::Preempted => self.stats.preempted += 1,
                }
                Err(why)
            }
        }
    }

    /// The first reason to refuse `cmd`, in the documented order; a preempted command still
    /// advances its source's `seq`.
    fn check<'c>(
        &mut self,
        cmd: Result<&'c CmdMsg, ()>,
        now_s: f64,
    ) -> Result<&'c CmdMsg, Refusal> {
        let cmd = cmd.map_err(|()| Refusal::Malformed)?;
        if !(cmd.v_m_s.is_finite() && cmd.omega_rad_s.is_finite()) {
            return Err(Refusal::NonFinite);
        }
        let rank = self
            .rank(cmd.source.as_deref())
            .ok_or(Refusal::UnknownSource)?;
        if self.stats.estop_engaged {
            return Err(Refusal::Estop);
        }
        let timeout_s = self.cfg.limits.command_timeout_s;
        let index = self.source_index(cmd.source.as_deref());
        let src = &self.sources[index];
        // A source silent for a timeout starts a new stream (a restarted commander).
        let fresh_stream = now_s - src.last_at_s > timeout_s;
        if !fresh_stream && cmd.seq <= src.last_seq {
            return Err(Refusal::Stale);
        }
        let l = &self.cfg.limits;
        if cmd.v_m_s.abs() > l.max_speed_m_s || cmd.omega_rad_s.abs() > l.max_yaw_rate_rad_s {
            return Err(Refusal::OverLimit);
        }
        if let Some((driver, _)) = self.driver {
            let d = &self.sources[driver];
            let driving = now_s - d.last_at_s <= timeout_s;
            let higher = self.rank(Some(d.name.as_str())).is_some_and(|r| r < rank);
            if driver != index && driving && higher {
                let src = &mut self.sources[index];
                src.last_seq = cmd.seq;
                src.last_at_s = now_s;
                return Err(Refusal::Preempted);
            }
        }
        Ok(cmd)
    }

    /// The priority of `source` (0 highest), `None` if it may not command.
    fn rank(&self, source: Option<&str>) -> Option<usize> {
        if self.cfg.commanders.is_empty() {
            return Some(0);
        }
        let name = source?;
        self.cfg.commanders.iter().position(|c| c == name)
    }

    fn source_index(&mut self, source: Option<&str>) -> usize {
        let name = source.unwrap_or("");
        if let Some(i) = self.sources.iter().position(|s| s.name == name) {
            return i;
        }
        self.sources.push(Source {
            name: name.to_owned(),
            last_seq: 0,
            last_at_s: f64::NEG_INFINITY,
        });
        self.sources.len() - 1
    }

    /// An `estop` payload (`Err` when it did not decode) received at `now_s`; the line to write
    /// at once (`$STOP` when it engages).
    pub fn on_estop(&mut self, msg: Result<&EstopMsg, ()>, now_s: f64) -> Option<Command> {
        self.stats.estop_messages += 1;
        let Ok(msg) = msg else {
            self.stats.refused.malformed += 1;
            return None;
        };
        if msg.engage {
            let reason = msg.reason.clone().unwrap_or_else(|| "estop".into());
            Some(self.engage(reason, now_s))
        } else {
            self.stats.estop_engaged = false;
            self.stats.estop_reason = None;
            None
        }
    }

    /// The liveliness token of `source` disappeared at `now_s`. If it drove last and asked for
    /// motion, the dead-man switch engages the e-stop: the line to write at once.
    pub fn on_commander_gone(&mut self, source: &str, now_s: f64) -> Option<Command> {
        let was_moving_it = matches!(&self.last_driver, Some((name, true)) if name == source);
        if !was_moving_it || self.stats.estop_engaged {
            return None;
        }
        self.stats.deadman_stops += 1;
        Some(self.engage(
            format!("dead-man: the commander {source:?} went away while it commanded motion"),
            now_s,
        ))
    }

    fn engage(&mut self, reason: String, now_s: f64) -> Command {
        self.stats.estop_engaged = true;
        self.stats.estop_reason = Some(reason);
        self.stop(now_s)
    }

    /// Stop the wheels now, for a reason of the bridge's own (it is leaving): `$STOP`.
    pub fn stop_now(&mut self, now_s: f64) -> Command {
        self.stop(now_s)
    }

    fn stop(&mut self, now_s: f64) -> Command {
        self.moving = false;
        self.driver = None;
        self.stats.driver = None;
        self.out = (0.0, 0.0);
        self.stepped_at_s = None;
        self.last_stop_s = Some(now_s);
        Command::Stop
    }

    /// Run every [`TICK`]: the line to write now, if any.
    pub fn tick(&mut self, now_s: f64) -> Option<Command> {
        if self.moving {
            let fresh = self.driver.is_some_and(|(i, _)| {
                now_s - self.sources[i].last_at_s <= self.cfg.limits.command_timeout_s
            });
            if !fresh {
                self.stats.watchdog_stops += 1;
                return Some(self.stop(now_s));
            }
            return Some(self.step(now_s));
        }
        let due = self
            .last_stop_s
            .is_none_or(|at| now_s - at >= STOP_REPEAT_S);
        if due {
            self.last_stop_s = Some(now_s);
            Some(Command::Stop)
        } else {
            None
        }
    }

    /// Move the output towards the driver's target within the ramp limits; its `$CMD1`.
    fn step(&mut self, now_s: f64) -> Command {
        let dt_s = self
            .stepped_at_s
            .map_or(0.0, |t| (now_s - t).clamp(0.0, MAX_STEP_S));
        self.stepped_at_s = Some(now_s);
        let target = self.driver.map_or((0.0, 0.0), |(_, t)| t);
        let l = &self.cfg.limits;
        // The yaw rate ramps at the wheels' rate: a wheel at W/2 moves as fast as the centre.
        let half = 0.5 * self.cfg.track_width_m;
        self.out = (
            ramp(
                self.out.0,
                target.0,
                l.max_accel_m_s2,
                l.max_decel_m_s2,
                dt_s,
            ),
            ramp(
                self.out.1,
                target.1,
                l.max_accel_m_s2 / half,
                l.max_decel_m_s2 / half,
                dt_s,
            ),
        );
        let (wl, wr) = wheel_speeds_rad_s(
            self.out.0,
            self.out.1,
            self.cfg.track_width_m,
            self.cfg.wheel_radius_m,
        );
        let mrad = |w: f64| {
            let max = f64::from(MAX_WHEEL_SPEED_MRAD_S);
            (w * 1000.0).round().clamp(-max, max) as i32
        };
        self.downlink_seq = self.downlink_seq.wrapping_add(1);
        Command::Wheels(WheelSpeeds {
            seq: self.downlink_seq,
            wl_mrad_s: mrad(wl),
            wr_mrad_s: mrad(wr),
        })
    }
}

/// `from` moved towards `to` by at most `accel·dt` while its magnitude grows, `decel·dt` while
/// it shrinks (and through zero).
fn ramp(from: f64, to: f64, accel: f64, decel: f64, dt_s: f64) -> f64 {
    let growing = to.abs() > from.abs() && (from == 0.0 || from.signum() == to.signum());
    let rate = if growing { accel } else { decel };
    let max_step = rate * dt_s;
    from + (to - from).clamp(-max_step, max_step)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate(commanders: &[&str]) -> CommandGate {
        CommandGate::new(GateConfig {
            limits: LimitsConfig::default(),
            track_width_m: 0.375,
            wheel_radius_m: 0.05,
            commanders: commanders.iter().map(|s| s.to_string()).collect(),
        })
    }

    fn cmd(seq: u64, v: f64, w: f64, source: Option<&str>) -> CmdMsg {
        CmdMsg {
            seq,
            v_m_s: v,
            omega_rad_s: w,
            source: source.map(str::to_owned),
        }
    }

    fn speeds(c: Command) -> (i32, i32) {
        match c {
            Command::Wheels(w) => (w.wl_mrad_s, w.wr_mrad_s),
            Command::Stop => panic!("a stop, not wheel speeds"),
        }
    }

    /// Tick from `t0` to `t1` every 20 ms; the last line.
    fn run(
        g: &mut CommandGate,
        t0: f64,
        t1: f64,
        every_cmd: Option<(f64, f64)>,
    ) -> Option<Command> {
        let mut last = None;
        let mut t = t0;
        let mut seq = 1000;
        while t <= t1 {
            if let Some((v, w)) = every_cmd {
                seq += 1;
                last = g.on_cmd(Ok(&cmd(seq, v, w, None)), t).ok();
            }
            last = g.tick(t).or(last);
            t += 0.02;
        }
        last
    }

    #[test]
    fn a_taken_command_ramps_within_the_limits_and_reaches_its_wheel_speeds() {
        let mut g = gate(&[]);
        assert_eq!(g.tick(0.0), Some(Command::Stop), "a stop at start");
        let first = g.on_cmd(Ok(&cmd(1, 0.4, 0.0, None)), 0.0).expect("taken");
        assert_eq!(speeds(first), (0, 0), "no jump: the ramp starts at rest");
        // After 0.2 s at 0.5 m/s²: 0.1 m/s.
        let mid = run(&mut g, 0.02, 0.2, Some((0.4, 0.0))).expect("line");
        let (wl, wr) = speeds(mid);
        assert_eq!(wl, wr);
        assert!((wl - 2000).abs() <= 210, "0.1 m/s is 2 rad/s: {wl}");
        let end = run(&mut g, 0.22, 2.0, Some((0.4, 0.0))).expect("line");
        assert_eq!(speeds(end), (8000, 8000), "0.4 m/s on 5 cm wheels");
        assert!(g.output().0 <= g.cfg.limits.max_speed_m_s);
    }

    #[test]
    fn the_watchdog_stops_when_commands_stop_and_only_a_fresh_command_moves_again() {
        let mut g = gate(&[]);
        run(&mut g, 0.0, 1.0, Some((0.3, 0.2)));
        // Silence: moving until the timeout, then one $STOP.
        let mut stopped_at = None;
        let mut t = 1.02;
        while t < 2.0 {
            if g.tick(t) == Some(Command::Stop) && stopped_at.is_none() {
                stopped_at = Some(t);
            }
            t += 0.02;
        }
        let at = stopped_at.expect("the watchdog fired");
        assert!(at > 1.0 + 0.48 && at <= 1.0 + 0.5 + 0.021, "fired at {at}");
        assert_eq!(g.stats().watchdog_stops, 1);
        assert_eq!(g.output(), (0.0, 0.0));
        // While stopped: a $STOP once a second, never wheel speeds.
        assert!(matches!(g.tick(2.6), Some(Command::Stop) | None));
        assert!(g.tick(2.62).is_none());
    }

    #[test]
    fn estop_is_latched_until_an_explicit_release() {
        let mut g = gate(&[]);
        run(&mut g, 0.0, 0.5, Some((0.3, 0.0)));
        let engage = EstopMsg {
            engage: true,
            reason: Some("test".into()),
        };
        assert_eq!(g.on_estop(Ok(&engage), 0.5), Some(Command::Stop));
        for k in 0..100 {
            let r = g.on_cmd(Ok(&cmd(2000 + k, 0.3, 0.0, None)), 0.5 + k as f64 * 0.02);
            assert_eq!(r, Err(Refusal::Estop));
            assert!(!matches!(
                g.tick(0.5 + k as f64 * 0.02),
                Some(Command::Wheels(_))
            ));
        }
        assert_eq!(g.stats().refused.estop, 100);
        assert!(g.stats().estop_engaged);
        let release = EstopMsg {
            engage: false,
            reason: None,
        };
        assert_eq!(g.on_estop(Ok(&release), 3.0), None);
        assert!(
            !matches!(g.tick(3.02), Some(Command::Wheels(_))),
            "no motion without a command"
        );
        assert!(g.on_cmd(Ok(&cmd(5000, 0.1, 0.0, None)), 3.04).is_ok());
    }

    #[test]
    fn bad_commands_are_refused_and_counted_once_each() {
        let mut g = gate(&["pusher", "teleop"]);
        let cases: Vec<(Result<CmdMsg, ()>, Refusal)> = vec![
            (Err(()), Refusal::Malformed),
            (
                Ok(cmd(1, f64::NAN, 0.0, Some("pusher"))),
                Refusal::NonFinite,
            ),
            (
                Ok(cmd(2, 0.1, f64::INFINITY, Some("pusher"))),
                Refusal::NonFinite,
            ),
            (
                Ok(cmd(3, 0.1, 0.0, Some("stranger"))),
                Refusal::UnknownSource,
            ),
            (Ok(cmd(4, 0.1, 0.0, None)), Refusal::UnknownSource),
            (Ok(cmd(5, 0.6, 0.0, Some("pusher"))), Refusal::OverLimit),
            (Ok(cmd(6, 0.1, -2.5, Some("pusher"))), Refusal::OverLimit),
        ];
        for (c, want) in &cases {
            assert_eq!(
                g.on_cmd(c.as_ref().map_err(|_| ()), 0.0),
                Err(*want),
                "{c:?}"
            );
        }
        assert!(g
            .on_cmd(Ok(&cmd(10, 0.1, 0.0, Some("pusher"))), 0.1)
            .is_ok());
        assert_eq!(
            g.on_cmd(Ok(&cmd(10, 0.1, 0.0, Some("pusher"))), 0.12),
            Err(Refusal::Stale),
            "a replay"
        );
        assert_eq!(
            g.on_cmd(Ok(&cmd(50, 0.2, 0.0, Some("teleop"))), 0.14),
            Err(Refusal::Preempted),
            "the pusher drives and ranks higher"
        );
        let s = g.stats();
        assert_eq!(s.received, s.forwarded + s.preempted + s.refused.total());
        assert_eq!(
            (s.refused.non_finite, s.refused.over_limit, s.refused.stale),
            (2, 2, 1)
        );
        // A restarted commander (silent for a timeout) starts a new stream at seq 1.
        assert!(g.on_cmd(Ok(&cmd(1, 0.1, 0.0, Some("pusher"))), 1.0).is_ok());
    }

    #[test]
    fn the_dead_man_engages_when_the_driver_goes_while_it_commands_motion() {
        let mut g = gate(&[]);
        g.on_cmd(Ok(&cmd(1, 0.2, 0.0, Some("pusher"))), 0.0)
            .expect("taken");
        assert_eq!(g.on_commander_gone("teleop", 0.1), None, "not the driver");
        assert_eq!(g.on_commander_gone("pusher", 0.1), Some(Command::Stop));
        assert!(g.stats().estop_engaged && g.stats().deadman_stops == 1);
        // A commander that stops the robot before it leaves does not latch the e-stop.
        let mut g = gate(&[]);
        g.on_cmd(Ok(&cmd(1, 0.2, 0.0, Some("teleop"))), 0.0)
            .expect("taken");
        g.on_cmd(Ok(&cmd(2, 0.0, 0.0, Some("teleop"))), 0.1)
            .expect("taken");
        assert_eq!(g.on_commander_gone("teleop", 0.2), None);
        assert!(!g.stats().estop_engaged);
    }

    #[test]
    fn the_ramp_brakes_at_the_deceleration_limit_through_zero() {
        assert_eq!(ramp(0.0, 1.0, 0.5, 1.0, 0.1), 0.05);
        assert!((ramp(0.5, 0.0, 0.5, 1.0, 0.1) - 0.4).abs() < 1e-12);
        assert!((ramp(0.05, -1.0, 0.5, 1.0, 0.1) - (-0.05)).abs() < 1e-12);
    }
}
