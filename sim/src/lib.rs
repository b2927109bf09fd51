//! # cpe-sim: the simulated robot, an independent forward simulation
//!
//! It emits the MBED wire lines a real robot would send, and the ground truth beside them. It
//! shares no code with the estimator (it depends on `cpe-protocol` only): otherwise the tests
//! would only check that code inverts itself.
//!
//! [`Simulator`] runs one [`scenario`] (selected by name, seeded, deterministic). Each call to
//! [`Simulator::next_sample`] is one 1 kHz firmware period:
//!
//! 1. the [`plant`] (Newton–Euler platform + wheels + motors + pushed objects) is integrated with
//!    `substeps` steps (20 kHz) from the previous sample instant to this one, whose timestamp
//!    carries jitter;
//! 2. the firmware samples the noisy, mA-quantized currents (in some scenarios up to 1 ms
//!    before the encoders) and the quantized encoders;
//! 3. the [`control`] loop computes the next current references from the counts (the firmware's
//!    own speed loop, driven by `$CMD1` commands, is modelled in [`speed_loop`]);
//! 4. the sample is encoded as a wire line ([`cpe_protocol::wire::encode`]), unless it is lost (a seq
//!    gap) or corrupted (bad checksum or truncated), with firmware text lines around it;
//! 5. ground truth ([`TruthMsg`]) is taken at the same instant.
//!
//! [`write_capture`] runs a scenario to its end and writes the wire bytes and the truth (one JSON
//! line per *delivered* sample, so truth lines pair one-to-one with the valid wire samples, and
//! also carry the same `seq`). [`SimSummary::contacts`] lists each contact's true position and
//! interval. The simulator shares no code with the estimator.

pub mod control;
pub mod plant;
pub mod rng;
pub mod scenario;
pub mod score;
pub mod speed_loop;

/// What can go wrong running the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// No scenario has this name.
    #[error("unknown scenario {name:?}; valid scenarios: {}; commanded: {}",
        scenario_names().join(", "), commanded_names().join(", "))]
    UnknownScenario {
        /// The name asked for.
        name: String,
    },
    /// Writing the capture or the truth failed.
    #[error("cannot write the {what}")]
    Write {
        /// `wire capture` or `truth`.
        what: &'static str,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// Every scripted scenario name, in the registry's order.
pub fn scenario_names() -> Vec<&'static str> {
    scenario::REGISTRY.iter().map(|e| e.name).collect()
}

/// Every commanded scenario name ([`scenario::COMMANDED`]).
pub fn commanded_names() -> Vec<&'static str> {
    scenario::COMMANDED.iter().map(|e| e.name).collect()
}

/// Why [`Simulator::command`] did not take a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    /// The scenario is scripted: its robot follows its profile, not commands.
    #[error("the scenario is scripted; only a commanded scenario takes commands")]
    Scripted,
    /// The firmware's speed loop refused it (over its speed limit, or a stale seq).
    #[error("the firmware refused the command: {}", .0.name())]
    Refused(speed_loop::Refusal),
}

use std::io::Write;

use cpe_protocol::config::RobotConfig;
use cpe_protocol::msg::{ObjectPose, TruthMsg};
use cpe_protocol::wire::{encode, Sample};
use cpe_protocol::RobotId;

use control::{Controller, ControllerGains};
use plant::Plant;
use rng::Rng;
use scenario::{Scenario, StreamNoise};

/// What happened to a period's sample on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SampleFate {
    /// Sent intact.
    #[default]
    Sent,
    /// Lost: nothing on the wire, seq still advanced.
    Dropped,
    /// Sent damaged (bad checksum or truncated): the receiver must reject it.
    Corrupted,
}

/// Extra truth of one period, beyond [`TruthMsg`] (for tests, benchmarks and viewers).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimDetail {
    /// What happened to the sample.
    pub fate: SampleFate,
    /// The sample as the firmware formed it (also when dropped or corrupted).
    pub formed: Sample,
    /// True forward speed, m/s.
    pub v_m_s: f64,
    /// True yaw rate, rad/s.
    pub omega_rad_s: f64,
    /// Total object force on the robot, body x, N (negative when pushing).
    pub force_x_n: f64,
    /// Total object force on the robot, body y, N.
    pub force_y_n: f64,
    /// Index (into the scenario's objects) of the object in contact.
    pub object: Option<usize>,
    /// True motor currents `(left, right)`, A.
    pub current_a: (f64, f64),
    /// True wheel angles `(left, right)`, rad.
    pub wheel_angle_rad: (f64, f64),
    /// True motor torques at the wheels `(left, right)`, N·m (`K_t·i` plus ripple and cogging;
    /// last substep before the sample).
    pub motor_torque_nm: (f64, f64),
    /// True wheel friction torques `(left, right)`, N·m (Coulomb, viscous, stiction, gear loss,
    /// floor variation).
    pub friction_torque_nm: (f64, f64),
    /// Moment of the object forces on the robot about the axle midpoint, N·m.
    pub moment_z_nm: f64,
    /// The caster's force on the platform, body frame, N.
    pub caster_force_n: (f64, f64),
    /// The true currents at the instant the firmware read them `(left, right)`, A (older than
    /// `current_a` by the scenario's current-read age).
    pub current_read_a: (f64, f64),
    /// The contacting box's centre in the body frame, m.
    pub object_centre_body_m: Option<(f64, f64)>,
    /// The contacting box's heading relative to the robot, rad.
    pub object_yaw_rel_rad: Option<f64>,
    /// Whether the contact slides along the bumper (some pressing corner is at its friction
    /// limit).
    pub sliding: bool,
}

/// One emitted sample period.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutput {
    /// Exact bytes to put on the serial line for this period: the sample's wire line (unless it
    /// was dropped), possibly with firmware text or corrupted lines around it.
    pub wire: Vec<u8>,
    /// The sample as delivered, `None` if this period's sample was dropped or corrupted.
    pub sample: Option<Sample>,
    /// Ground truth at this sample time.
    pub truth: TruthMsg,
    /// More truth about this period.
    pub detail: SimDetail,
}

/// One contact of a run: from the first touch to the release.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ContactInterval {
    /// Index of the object in the scenario.
    pub object: usize,
    /// True contact point from the left wheel, m (mean over the interval).
    pub from_left_m: f64,
    /// True contact point from the right wheel, m.
    pub from_right_m: f64,
    /// First period in contact, s since the first sample.
    pub start_t_s: f64,
    /// Last period in contact, s.
    pub end_t_s: f64,
    /// seq of the first period in contact (as sent, wrapping).
    pub start_seq: u32,
    /// seq of the last period in contact.
    pub end_seq: u32,
    /// Mean force over the interval, N.
    pub mean_force_n: f64,
    /// Peak force (the onset transient), N.
    pub peak_force_n: f64,
    /// Object mass, kg.
    pub mass_kg: f64,
    /// Object floor friction coefficient.
    pub floor_mu: f64,
    /// The box's half-depth: its centre is this far ahead of the face on the bumper, m.
    pub object_depth_m: f64,
    /// The box's width, m.
    pub object_width_m: f64,
    /// Friction coefficient between box and bumper.
    pub bumper_friction: f64,
    /// Smallest and largest true `from_left_m` over the *pushing* periods: loaded, from
    /// [`score::SETTLE_AFTER_ONSET_S`] after the onset, the robot moving at ≥ 0.05 m/s (so the
    /// release and a stop against the box are left out), m (`None` if there are none).
    pub from_left_min_m: Option<f64>,
    /// See `from_left_min_m`.
    pub from_left_max_m: Option<f64>,
    /// Mean rate at which the box slides along the bumper over the pushing periods (the change of
    /// its centre's position along the bumper from the first to the last, over the time), m/s;
    /// positive towards the right wheel.
    pub slide_mean_m_s: f64,
    /// Fastest |slide rate| over any 100 ms of pushing periods, m/s.
    pub slide_max_m_s: f64,
    /// Fastest |rate| of the contact point (`from_left_m`) over any 100 ms of pushing periods,
    /// m/s: it moves when the box slides, and also when the lateral force shifts the centre of
    /// pressure across a flush face (curves).
    pub contact_rate_max_m_s: f64,
    /// Fraction of the loaded periods in which the contact slides along the bumper.
    pub sliding_frac: f64,
}

/// Summary of a finished simulation.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SimSummary {
    /// Samples emitted intact (valid wire sample lines).
    pub samples: u64,
    /// Firmware periods simulated (samples + dropped + corrupted).
    pub periods: u64,
    /// Simulated time from the first to the last period, s.
    pub duration_s: f64,
    /// Samples lost (seq gaps).
    pub dropped_samples: u64,
    /// Sample lines sent corrupted.
    pub corrupted_lines: u64,
    /// Firmware text lines.
    pub text_lines: u64,
    /// Bytes written to the wire.
    pub wire_bytes: u64,
    /// Every contact, in order.
    pub contacts: Vec<ContactInterval>,
}

/// What [`Simulator::track_contact`] needs of one period beyond the contact.
#[derive(Debug, Clone, Copy)]
struct PeriodTruth {
    force_n: f64,
    /// The contact slides along the bumper.
    sliding: bool,
    /// The robot moves (≥ 0.05 m/s): the box centre's position along the bumper (from the left
    /// wheel), m.
    pushing: Option<f64>,
    t_s: f64,
    seq: u32,
}

#[derive(Debug, Clone)]
struct OpenContact {
    interval: ContactInterval,
    sum_from_left_m: f64,
    sum_force_n: f64,
    periods: u64,
    loaded: u64,
    sliding: u64,
    /// First (t, from_left, centre from_left) of the pushing periods past the settling allowance.
    first_settled: Option<(f64, f64, f64)>,
    /// The last 100 ms of those, for the fastest rates.
    recent: std::collections::VecDeque<(f64, f64, f64)>,
}

/// The firmware's control of the wheels: a scripted scenario's reference through the
/// simulator's wheel-speed controller, or a commanded scenario's `$CMD1` commands through the
/// firmware's own speed loop and watchdog (created at the first sample, from its counts).
#[derive(Debug)]
enum Drive {
    Scripted(Controller),
    Commanded(Option<speed_loop::SpeedLoop>, speed_loop::SpeedLoopParams),
}

/// A seeded, deterministic simulated robot running one scenario.
#[derive(Debug)]
pub struct Simulator {
    scenario: Scenario,
    plant: Plant,
    drive: Drive,
    rng_jitter: Rng,
    rng_current: Rng,
    rng_loss: Rng,
    rng_text: Rng,
    period: u64,
    periods_total: u64,
    /// Unwrapped µs of the first and the current sample.
    t0_us: u64,
    t_us: u64,
    enc_offset: (i64, i64),
    iref_ma: (i32, i32),
    drop_left: u32,
    lifted: Vec<bool>,
    /// True currents `(t_us, left, right)` at each substep of the last two periods (for a
    /// current read older than the encoder read).
    current_history: std::collections::VecDeque<(f64, f64, f64)>,
    summary: SimSummary,
    open: Option<OpenContact>,
    /// Firmware text lines to send before the next sample (the commanded firmware's reports).
    fw_text: Vec<String>,
    /// The firmware's decoder of the host's lines ([`Simulator::receive_serial`]).
    rx_decoder: cpe_protocol::downlink::CommandDecoder,
}

impl Simulator {
    /// Start scenario `name` with `seed`.
    pub fn new(name: &str, seed: u64) -> Result<Self, SimError> {
        let scenario = Scenario::by_name(name).ok_or_else(|| SimError::UnknownScenario {
            name: name.to_owned(),
        })?;
        Ok(Self::from_scenario(scenario, seed))
    }

    /// Start a custom scenario (for tests and experiments).
    pub fn from_scenario(scenario: Scenario, seed: u64) -> Self {
        let mut rng_start = Rng::new(seed, 0);
        let t_start = scenario
            .stream
            .t_us_start
            .unwrap_or_else(|| rng_start.range_i64(1_000_000, 900_000_000) as u32);
        let enc = scenario.stream.enc_start.unwrap_or_else(|| {
            (
                rng_start.range_i64(-5000, 5000) as i32,
                rng_start.range_i64(-5000, 5000) as i32,
            )
        });
        let mut plant = Plant::new(
            scenario.truth.clone(),
            scenario.contact.clone(),
            scenario.placed_objects(),
        );
        if let Some(mut imperfections) = scenario.realism.imperfections() {
            if let Some(floor) = &mut imperfections.floor {
                floor.seed = Rng::new(seed, 5).next_u64();
            }
            plant = plant.with_imperfections(imperfections);
        }
        let drive = if scenario.commanded {
            let params = speed_loop::SpeedLoopParams {
                counts_per_rev: scenario.nominal.left.counts_per_rev,
                ..speed_loop::SpeedLoopParams::default()
            };
            Drive::Commanded(None, params)
        } else {
            Drive::Scripted(Controller::new(
                scenario.nominal.clone(),
                ControllerGains::default(),
            ))
        };
        let periods_total =
            (scenario.duration_s * 1e6 / f64::from(scenario.stream.period_us)).round() as u64;
        let lifted = vec![false; scenario.objects.len()];
        Self {
            plant,
            drive,
            rng_jitter: Rng::new(seed, 1),
            rng_current: Rng::new(seed, 2),
            rng_loss: Rng::new(seed, 3),
            rng_text: Rng::new(seed, 4),
            period: 0,
            periods_total,
            t0_us: u64::from(t_start),
            t_us: u64::from(t_start),
            enc_offset: (i64::from(enc.0), i64::from(enc.1)),
            iref_ma: (0, 0),
            drop_left: 0,
            lifted,
            current_history: std::collections::VecDeque::new(),
            summary: SimSummary::default(),
            open: None,
            fw_text: Vec::new(),
            rx_decoder: cpe_protocol::downlink::CommandDecoder::new(),
            scenario,
        }
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Take a command line's [`Command`](cpe_protocol::downlink::Command) (`$CMD1`, `$STOP`), as
    /// the firmware does when the line arrives: at its clock now, the instant of the last sample.
    /// The sans-IO downlink: what a bridge writes down the serial line, without the line. Only a
    /// commanded scenario takes commands.
    pub fn command(&mut self, cmd: &cpe_protocol::downlink::Command) -> Result<(), CommandError> {
        let now_us = self.t_us as u32;
        let Drive::Commanded(speed_loop, params) = &mut self.drive else {
            return Err(CommandError::Scripted);
        };
        let Some(speed_loop) = speed_loop else {
            // Before the first sample the firmware has not started: check the command alone.
            return match cmd {
                cpe_protocol::downlink::Command::Wheels(w) => {
                    speed_loop::check_limit(w, params.max_speed_mrad_s)
                        .map_err(CommandError::Refused)?;
                    let mut fresh = speed_loop::SpeedLoop::new(params.clone(), now_us, 0, 0)
                        .unwrap_or_else(|_| unreachable!("the reference robot's parameters"));
                    fresh.command(cmd, now_us).map_err(CommandError::Refused)
                }
                cpe_protocol::downlink::Command::Stop => Ok(()),
            };
        };
        let taken = speed_loop.command(cmd, now_us);
        if let Err(refusal) = taken {
            self.fw_text
                .push(format!("cpe-fw: cmd refused {}", refusal.name()));
        }
        taken.map_err(CommandError::Refused)
    }

    /// Bytes the firmware's serial port received (the host's `$CMD1` / `$STOP` lines, or
    /// garbage), as the firmware takes them: each complete line is decoded
    /// ([`cpe_protocol::downlink::CommandDecoder`]) and its command taken
    /// ([`Simulator::command`]); a refused line, or a command the speed loop refuses, is reported
    /// in a `cpe-fw:` text line before the next sample. The commands taken.
    pub fn receive_serial(&mut self, bytes: &[u8]) -> u64 {
        use cpe_protocol::downlink::Verdict;
        self.rx_decoder.extend(bytes);
        let mut taken = 0;
        while let Some(verdict) = self.rx_decoder.next_verdict() {
            match verdict {
                Verdict::Command(cmd) => {
                    // The speed loop's own refusals are reported by `command`.
                    if self.command(&cmd).is_ok() {
                        taken += 1;
                    }
                }
                Verdict::Blank => {}
                Verdict::Refused(why) => self
                    .fw_text
                    .push(format!("cpe-fw: cmd refused {}", why.name())),
            }
        }
        taken
    }

    /// The firmware's speed-loop mode of a commanded scenario (`None` for a scripted one, or
    /// before the first sample).
    pub fn drive_mode(&self) -> Option<speed_loop::Mode> {
        match &self.drive {
            Drive::Commanded(Some(l), _) => Some(l.mode()),
            _ => None,
        }
    }

    /// The physical plant (true state, objects).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The scenario's nominal robot configuration: the robot as the estimator is told it is.
    pub fn nominal_config(&self, robot: RobotId) -> RobotConfig {
        let mut cfg = self.scenario.nominal.to_config(robot);
        cfg.estimator.current_noise_ma = self.scenario.stream.current_noise_ma;
        cfg
    }

    /// Sample period, s (nominal).
    pub fn sample_period_s(&self) -> f64 {
        f64::from(self.scenario.stream.period_us) * 1e-6
    }

    /// Periods in the whole scenario.
    pub fn total_periods(&self) -> u64 {
        self.periods_total
    }

    /// The contacts so far (the last one may still be open).
    pub fn contacts(&self) -> Vec<ContactInterval> {
        let mut v = self.summary.contacts.clone();
        if let Some(open) = &self.open {
            v.push(open.interval.clone());
        }
        v
    }

    /// Counters so far.
    pub fn summary(&self) -> SimSummary {
        let mut s = self.summary.clone();
        s.contacts = self.contacts();
        s
    }

    fn quantize_counts(theta_rad: f64, cpr: u32, offset: i64) -> i32 {
        let counts = (theta_rad / std::f64::consts::TAU * f64::from(cpr)).floor() as i64;
        // Two's-complement wrap, as the firmware's i32 counter does.
        offset.wrapping_add(counts) as i32
    }

    /// The firmware's current reading of wheel `left`/right: noise, whole mA and the sensor's
    /// gain and offset ([`scenario::Realism`]). (The drive's own current loop regulates the true
    /// current; only the reading is off.)
    fn measured_ma(&mut self, current_a: f64, left: bool) -> i32 {
        let noise = self.scenario.stream.current_noise_ma * self.rng_current.normal();
        let r = &self.scenario.realism;
        let sensor = if left { r.left.sensor } else { r.right.sensor };
        if sensor == scenario::CurrentSensor::EXACT {
            (current_a * 1000.0 + noise).round() as i32
        } else {
            (sensor.gain * current_a * 1000.0 + sensor.offset_ma + noise).round() as i32
        }
    }

    /// The true currents `(left, right)` at `t_us` (within the last two periods), by linear
    /// interpolation between substeps.
    fn current_at(&self, t_us: f64) -> (f64, f64) {
        let h = &self.current_history;
        let Some(&last) = h.back() else {
            let st = &self.plant.state;
            return (st.current_l_a, st.current_r_a);
        };
        if t_us >= last.0 {
            return (last.1, last.2);
        }
        for (a, b) in h.iter().zip(h.iter().skip(1)).rev() {
            if t_us >= a.0 {
                let f = (t_us - a.0) / (b.0 - a.0);
                return (a.1 + (b.1 - a.1) * f, a.2 + (b.2 - a.2) * f);
            }
        }
        let first = h[0];
        (first.1, first.2)
    }

    /// Advance one sample period. `None` when the scenario is over.
    pub fn next_sample(&mut self) -> Option<SimOutput> {
        if self.period >= self.periods_total {
            return None;
        }
        let stream = self.scenario.stream.clone();
        if self.period > 0 {
            self.integrate_period(&stream);
        }
        let t_s = (self.t_us - self.t0_us) as f64 * 1e-6;
        self.lift_objects(t_s);
        let (sample, current_read_a) = self.run_firmware(t_s, &stream);
        let (wire, fate) = self.transmit(&sample, &stream);
        self.summary.wire_bytes += wire.len() as u64;
        self.summary.periods += 1;
        self.summary.duration_s = t_s;
        let (truth, detail) = self.observe_truth(t_s, sample, fate, current_read_a);
        self.period += 1;
        Some(SimOutput {
            wire,
            sample: (fate == SampleFate::Sent).then_some(sample),
            truth,
            detail,
        })
    }

    /// The plant, integrated with `substeps` steps from the previous sample instant to this
    /// period's, whose timestamp carries jitter (and the true currents of each substep recorded
    /// where the firmware reads them early).
    fn integrate_period(&mut self, stream: &StreamNoise) {
        let jitter = self
            .rng_jitter
            .range_i64(-stream.jitter_us, stream.jitter_us);
        let scheduled =
            self.t0_us as i64 + self.period as i64 * i64::from(stream.period_us) + jitter;
        let next_us = scheduled.max(self.t_us as i64 + 1) as u64;
        let dt_s = (next_us - self.t_us) as f64 * 1e-6 / f64::from(self.scenario.substeps);
        let (il, ir) = (
            f64::from(self.iref_ma.0) * 1e-3,
            f64::from(self.iref_ma.1) * 1e-3,
        );
        let record = self.scenario.realism.current_read_age_s > 0.0;
        let keep = 2 * self.scenario.substeps as usize + 2;
        for k in 0..self.scenario.substeps {
            self.plant.step(dt_s, il, ir);
            if record {
                let st = &self.plant.state;
                let t = self.t_us as f64 + f64::from(k + 1) * dt_s * 1e6;
                self.current_history
                    .push_back((t, st.current_l_a, st.current_r_a));
                while self.current_history.len() > keep {
                    self.current_history.pop_front();
                }
            }
        }
        self.t_us = next_us;
    }

    /// Lift away the boxes whose lift time has come.
    fn lift_objects(&mut self, t_s: f64) {
        for (i, plan) in self.scenario.objects.iter().enumerate() {
            if !self.lifted[i] && plan.lift_t_s.is_some_and(|t| t_s >= t) {
                self.lifted[i] = true;
                self.plant.lift(i);
            }
        }
    }

    /// Firmware: sample the sensors, then run the control loop. The sample, and the true
    /// currents `(left, right)` at the instant they were read, A.
    fn run_firmware(&mut self, t_s: f64, stream: &StreamNoise) -> (Sample, (f64, f64)) {
        let st = self.plant.state;
        let cpr = (
            self.plant.params().left.counts_per_rev,
            self.plant.params().right.counts_per_rev,
        );
        let enc_l = Self::quantize_counts(st.theta_l_rad, cpr.0, self.enc_offset.0);
        let enc_r = Self::quantize_counts(st.theta_r_rad, cpr.1, self.enc_offset.1);
        // The firmware reads the currents first, `current_read_age_s` before the encoders.
        let age_s = self.scenario.realism.current_read_age_s;
        let current_read_a = if age_s > 0.0 {
            self.current_at(self.t_us as f64 - age_s * 1e6)
        } else {
            (st.current_l_a, st.current_r_a)
        };
        let i_l_ma = self.measured_ma(current_read_a.0, true);
        let i_r_ma = self.measured_ma(current_read_a.1, false);
        self.iref_ma = match &mut self.drive {
            Drive::Scripted(controller) => {
                controller.step(t_s, enc_l, enc_r, self.scenario.profile.at(t_s))
            }
            Drive::Commanded(speed_loop, params) => {
                let now_us = self.t_us as u32;
                let speed_loop = speed_loop.get_or_insert_with(|| {
                    speed_loop::SpeedLoop::new(params.clone(), now_us, enc_l, enc_r)
                        .unwrap_or_else(|_| unreachable!("the reference robot's parameters"))
                });
                let out = speed_loop.step(enc_l, enc_r, now_us);
                if let Some(after_us) = out.timed_out_after_us {
                    self.fw_text.push(format!(
                        "cpe-fw: watchdog: no command for {} ms, stopping",
                        after_us / 1000
                    ));
                }
                (out.iref_l_ma, out.iref_r_ma)
            }
        };
        let seq = stream.seq_start.wrapping_add(self.period as u32);
        let sample = Sample {
            seq,
            t_us: self.t_us as u32,
            enc_l,
            enc_r,
            i_l_ma,
            i_r_ma,
            iref_l_ma: self.iref_ma.0,
            iref_r_ma: self.iref_ma.1,
        };
        (sample, current_read_a)
    }

    /// The serial stream: text lines, then the sample (or its loss or corruption). The period's
    /// bytes and what happened to its sample.
    fn transmit(&mut self, sample: &Sample, stream: &StreamNoise) -> (Vec<u8>, SampleFate) {
        let seq = sample.seq;
        let mut wire = Vec::with_capacity(80);
        if self.period == 0 {
            let cpr = (
                self.plant.params().left.counts_per_rev,
                self.plant.params().right.counts_per_rev,
            );
            for line in [
                "MBED CPE firmware 1.4.2 boot".to_owned(),
                format!(
                    "boot: wire v1, {} Hz, cpr {}/{}",
                    1_000_000 / stream.period_us,
                    cpr.0,
                    cpr.1
                ),
            ] {
                self.push_text(&mut wire, &line);
            }
        } else if stream.text_every > 0 && self.period.is_multiple_of(stream.text_every) {
            let vbat = 24.0 + 0.2 * self.rng_text.normal();
            let line = format!(
                "dbg: seq={seq} vbat={vbat:.2}V loop_us={}",
                60 + self.rng_text.range_i64(0, 25)
            );
            self.push_text(&mut wire, &line);
        }
        for line in std::mem::take(&mut self.fw_text) {
            self.push_text(&mut wire, &line);
        }
        let fate = if self.drop_left > 0 {
            self.drop_left -= 1;
            SampleFate::Dropped
        } else if self.period > 0 && self.rng_loss.chance(stream.drop_prob) {
            self.drop_left =
                self.rng_loss
                    .range_i64(1, i64::from(stream.drop_burst_max.max(1))) as u32
                    - 1;
            SampleFate::Dropped
        } else if self.period > 0 && self.rng_loss.chance(stream.corrupt_prob) {
            SampleFate::Corrupted
        } else {
            SampleFate::Sent
        };
        let line = encode(sample);
        match fate {
            SampleFate::Sent => {
                wire.extend_from_slice(line.as_bytes());
                self.summary.samples += 1;
            }
            SampleFate::Dropped => self.summary.dropped_samples += 1,
            SampleFate::Corrupted => {
                wire.extend_from_slice(&self.corrupt(line.as_bytes()));
                self.summary.corrupted_lines += 1;
            }
        }
        (wire, fate)
    }

    /// Truth at this instant: the message, the period's detail, and the contact it continues or
    /// starts ([`Self::track_contact`]).
    fn observe_truth(
        &mut self,
        t_s: f64,
        sample: Sample,
        fate: SampleFate,
        current_read_a: (f64, f64),
    ) -> (TruthMsg, SimDetail) {
        let st = self.plant.state;
        let seq = sample.seq;
        let p = self.plant.params();
        let half_w = 0.5 * p.track_width_m;
        let d = p.bumper_offset_m;
        let engaged = self
            .plant
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.present && o.engaged)
            .max_by(|a, b| a.1.force_n().total_cmp(&b.1.force_n()));
        let (mut fx, mut fy, mut mz) = (0.0, 0.0, 0.0);
        for o in self.plant.objects.iter().filter(|o| o.present && o.engaged) {
            fx += o.force_on_robot_body_n[0];
            fy += o.force_on_robot_body_n[1];
            mz += o.moment_on_robot_nm;
        }
        // Where the transmitted force's line of action crosses the bumper line: with one box,
        // its own contact point; with several, their resultant's (what the torques measure).
        let contact = engaged.map(|(i, o)| {
            let y_c = if fx < -1e-9 {
                (d * fy - mz) / fx
            } else {
                o.contact_lateral_m
            };
            (i, half_w - y_c)
        });
        let force_n = fx.hypot(fy);
        let object = engaged.map(|(i, _)| i);
        let truth = TruthMsg {
            t_s,
            seq: u64::from(seq),
            in_contact: contact.is_some(),
            from_left_m: contact.map(|c| c.1),
            force_n,
            x_m: st.x_m,
            y_m: st.y_m,
            heading_rad: st.heading_rad,
            object_depth_m: engaged.map(|(_, o)| o.spec.half_depth_m),
            v_m_s: st.v_m_s,
            omega_rad_s: st.omega_rad_s,
            object_pose: self
                .plant
                .objects
                .iter()
                .find(|o| o.present)
                .map(|o| ObjectPose {
                    x_m: o.pos_m[0],
                    y_m: o.pos_m[1],
                    heading_rad: o.heading_rad,
                }),
        };
        let sliding = engaged.is_some_and(|(_, o)| o.sliding());
        let pose = object.and_then(|i| self.plant.object_in_body(i));
        let pushing = (st.v_m_s.abs() >= 0.05)
            .then(|| pose.map(|(c, _)| half_w - c[1]))
            .flatten();
        self.track_contact(
            contact,
            PeriodTruth {
                force_n,
                sliding,
                pushing,
                t_s,
                seq,
            },
            2.0 * half_w,
        );
        let detail = SimDetail {
            fate,
            formed: sample,
            v_m_s: st.v_m_s,
            omega_rad_s: st.omega_rad_s,
            force_x_n: fx,
            force_y_n: fy,
            object,
            current_a: (st.current_l_a, st.current_r_a),
            wheel_angle_rad: (st.theta_l_rad, st.theta_r_rad),
            motor_torque_nm: self.plant.motor_torque_nm,
            friction_torque_nm: self.plant.friction_torque_nm,
            moment_z_nm: mz,
            caster_force_n: (
                self.plant.caster_force_body_n[0],
                self.plant.caster_force_body_n[1],
            ),
            current_read_a,
            object_centre_body_m: pose.map(|(c, _)| (c[0], c[1])),
            object_yaw_rel_rad: pose.map(|(_, y)| y),
            sliding,
        };
        (truth, detail)
    }

    fn push_text(&mut self, wire: &mut Vec<u8>, line: &str) {
        wire.extend_from_slice(line.as_bytes());
        wire.extend_from_slice(b"\r\n");
        self.summary.text_lines += 1;
    }

    /// A damaged copy of `line` (which ends in `\r\n`): a flipped digit or a truncation.
    fn corrupt(&mut self, line: &[u8]) -> Vec<u8> {
        let body = line.strip_suffix(b"\r\n").unwrap_or(line);
        let star = body.iter().rposition(|&b| b == b'*').unwrap_or(body.len());
        let digits: Vec<usize> = (6..star).filter(|&i| body[i].is_ascii_digit()).collect();
        let mut out = if !digits.is_empty() && self.rng_loss.chance(0.5) {
            // Change one payload digit to another: the checksum no longer matches.
            let mut v = body.to_vec();
            let i = digits[self.rng_loss.range_i64(0, digits.len() as i64 - 1) as usize];
            v[i] = b'0' + (v[i] - b'0' + 1 + self.rng_loss.range_i64(0, 8) as u8) % 10;
            v
        } else {
            // Cut short: at least one checksum digit is lost.
            let cut = self.rng_loss.range_i64(1, (body.len() as i64 - 2).max(1)) as usize;
            body[..cut.min(body.len())].to_vec()
        };
        out.extend_from_slice(b"\r\n");
        out
    }

    fn track_contact(
        &mut self,
        contact: Option<(usize, f64)>,
        now: PeriodTruth,
        track_width_m: f64,
    ) {
        let PeriodTruth {
            force_n,
            sliding,
            pushing,
            t_s,
            seq,
        } = now;
        let same =
            matches!((&self.open, contact), (Some(o), Some((i, _))) if o.interval.object == i);
        if !same {
            if let Some(done) = self.open.take() {
                self.summary.contacts.push(done.interval);
            }
            if let Some((object, from_left_m)) = contact {
                let plan = &self.scenario.objects[object];
                self.open = Some(OpenContact {
                    interval: ContactInterval {
                        object,
                        from_left_m,
                        from_right_m: track_width_m - from_left_m,
                        start_t_s: t_s,
                        end_t_s: t_s,
                        start_seq: seq,
                        end_seq: seq,
                        mean_force_n: force_n,
                        peak_force_n: force_n,
                        mass_kg: plan.mass_kg,
                        floor_mu: plan.floor_mu,
                        object_depth_m: plan.depth_m,
                        object_width_m: plan.width_m,
                        bumper_friction: self.scenario.contact.bumper_friction,
                        from_left_min_m: None,
                        from_left_max_m: None,
                        slide_mean_m_s: 0.0,
                        slide_max_m_s: 0.0,
                        contact_rate_max_m_s: 0.0,
                        sliding_frac: 0.0,
                    },
                    sum_from_left_m: 0.0,
                    sum_force_n: 0.0,
                    periods: 0,
                    loaded: 0,
                    sliding: 0,
                    first_settled: None,
                    recent: std::collections::VecDeque::new(),
                });
            }
        }
        if let (Some(open), Some((_, from_left_m))) = (&mut self.open, contact) {
            open.periods += 1;
            open.sum_from_left_m += from_left_m;
            open.sum_force_n += force_n;
            let n = open.periods as f64;
            let iv = &mut open.interval;
            iv.end_t_s = t_s;
            iv.end_seq = seq;
            iv.from_left_m = open.sum_from_left_m / n;
            iv.from_right_m = track_width_m - iv.from_left_m;
            iv.mean_force_n = open.sum_force_n / n;
            iv.peak_force_n = iv.peak_force_n.max(force_n);
            if force_n >= score::LOADED_FORCE_N {
                open.loaded += 1;
                open.sliding += u64::from(sliding);
                iv.sliding_frac = open.sliding as f64 / open.loaded as f64;
                let settled = t_s >= iv.start_t_s + score::SETTLE_AFTER_ONSET_S;
                if let Some(centre_m) = pushing.filter(|_| settled) {
                    let now = (t_s, from_left_m, centre_m);
                    let first = *open.first_settled.get_or_insert(now);
                    iv.from_left_min_m = Some(
                        iv.from_left_min_m
                            .map_or(from_left_m, |m| m.min(from_left_m)),
                    );
                    iv.from_left_max_m = Some(
                        iv.from_left_max_m
                            .map_or(from_left_m, |m| m.max(from_left_m)),
                    );
                    if t_s > first.0 {
                        iv.slide_mean_m_s = (centre_m - first.2) / (t_s - first.0);
                    }
                    open.recent.push_back(now);
                    while open.recent.front().is_some_and(|r| t_s - r.0 > 0.1 + 1e-6) {
                        open.recent.pop_front();
                    }
                    if let Some(&(t0, x0, c0)) = open.recent.front() {
                        if t_s - t0 >= 0.095 {
                            let dt = t_s - t0;
                            iv.slide_max_m_s = iv.slide_max_m_s.max((centre_m - c0).abs() / dt);
                            iv.contact_rate_max_m_s =
                                iv.contact_rate_max_m_s.max((from_left_m - x0).abs() / dt);
                        }
                    }
                } else {
                    // A gap in the pushing periods: rates span only contiguous ones.
                    open.recent.clear();
                }
            } else {
                open.recent.clear();
            }
        }
    }
}

/// Run a scenario to the end, writing the wire bytes to `wire` and truth as JSON lines (one per
/// delivered sample, in order).
pub fn write_capture(
    name: &str,
    seed: u64,
    wire: &mut dyn Write,
    truth: &mut dyn Write,
) -> Result<SimSummary, SimError> {
    let mut sim = Simulator::new(name, seed)?;
    let wire_err = |source| SimError::Write {
        what: "wire capture",
        source,
    };
    let truth_err = |source| SimError::Write {
        what: "truth",
        source,
    };
    while let Some(out) = sim.next_sample() {
        wire.write_all(&out.wire).map_err(wire_err)?;
        if out.sample.is_some() {
            serde_json::to_writer(&mut *truth, &out.truth)
                .map_err(|e| truth_err(std::io::Error::other(e)))?;
            truth.write_all(b"\n").map_err(truth_err)?;
        }
    }
    wire.flush().map_err(wire_err)?;
    truth.flush().map_err(truth_err)?;
    Ok(sim.summary())
}

/// Run a scenario silently and return its contacts (true positions and intervals).
pub fn scenario_contacts(name: &str, seed: u64) -> Result<Vec<ContactInterval>, SimError> {
    let mut sim = Simulator::new(name, seed)?;
    while sim.next_sample().is_some() {}
    Ok(sim.contacts())
}

#[cfg(test)]
mod tests;
