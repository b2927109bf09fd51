//! The firmware's wheel-speed loop and command watchdog: the simulator's model of
//! `firmware/cpe_drive.c`, which the host tests of `cpe-firmware` hold step for step to this
//! one (the same integers out of the same inputs).
//!
//! [`SpeedLoop`] is plain math, with no clock of its own: time comes in as `now_us`, the
//! firmware's wrapping microsecond ticker.
//!
//! * [`SpeedLoop::command`] takes a decoded [`Command`] at `now_us`. A `$CMD1` over the
//!   firmware's own speed limit is refused ([`Refusal::OverLimit`]), and so is one whose `seq`
//!   is not newer than the last one taken while driving ([`Refusal::Stale`]); a taken one sets
//!   the wheels' targets and feeds the watchdog. `$STOP` ramps both wheels down.
//! * [`SpeedLoop::step`], once per sample (1 kHz), takes the encoder counts at `now_us` and
//!   returns the current reference of each wheel in mA ([`SpeedLoopOutput`]):
//!   1. the watchdog: no taken command for [`SpeedLoopParams::timeout_us`] → [`Mode::Stopping`];
//!   2. each wheel's reference speed moves toward its target at most at the acceleration limit
//!      (growing) or the deceleration limit (shrinking);
//!   3. the PI: feed-forward (Coulomb, viscous and inertial, from the reference) + `kp` × (the
//!      reference − the speed measured over a window of samples) + `ki` × the angle error (the
//!      integral of the speed error, exact in counts), clamped to the current limit. Anti-windup:
//!      the integral term alone is clamped to the current limit, and the integral does not grow
//!      further into a saturated output (conditional integration);
//!   4. once a stop has ramped both references to 0, [`Mode::Idle`]: zero current, the wheels
//!      free.
//!
//! Units are integers, as on the Cortex-M3 (no FPU): speeds in µrad/s inside and mrad/s on the
//! wire, gains in µA, currents out in whole mA.

use cpe_protocol::downlink::{Command, Field, WheelSpeeds, MAX_WHEEL_SPEED_MRAD_S};

/// The longest speed window, samples (`CPE_DRIVE_WINDOW_MAX`).
pub const WINDOW_MAX: usize = 16;

/// A step's Δt is taken as at most this, µs (`CPE_DRIVE_MAX_DT_US`): a late step integrates no
/// more than 20 ms.
pub const MAX_DT_US: u32 = 20_000;

/// 2π·10¹² (prad per revolution), rounded.
const TAU_PRAD: i64 = 6_283_185_307_180;
/// Encoder counts one step may move, either way; a bigger jump is a glitch, taken as this.
const MAX_STEP_COUNTS: i64 = 1 << 16;
/// Counts the speed window may span, either way.
const MAX_WINDOW_COUNTS: i64 = 1 << 20;
/// The angle error is kept within ±100 rad (whatever `ki`).
const MAX_ANGLE_ERR_RAD: i64 = 100;
const MICRO: i64 = 1_000_000;

/// The firmware's own limits and gains (`cpe_drive_params_t`). [`Default`] is the reference
/// robot's, as in `firmware/mbed/pins.h`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpeedLoopParams {
    /// Encoder counts (x4) per wheel revolution, 1–65536.
    pub counts_per_rev: u32,
    /// A `$CMD1` speed beyond this either way is refused (`over_limit`), mrad/s, 1–100000.
    pub max_speed_mrad_s: i32,
    /// Ramp limit while a wheel's reference speed grows, mrad/s², 1–10⁷.
    pub max_accel_mrad_s2: i32,
    /// Ramp limit while it shrinks (a stop, the watchdog), mrad/s², 1–10⁷.
    pub max_decel_mrad_s2: i32,
    /// The current reference is clamped to ± this, mA, 0–100000.
    pub max_current_ma: i32,
    /// No taken command for this long: stop, µs, 1–60 000 000.
    pub timeout_us: u32,
    /// Proportional gain, µA per rad/s of speed error, 0–10⁹.
    pub kp_ua_per_rad_s: i32,
    /// Integral gain, µA per rad of angle error (the integral of the speed error), 0–10⁹.
    pub ki_ua_per_rad: i32,
    /// Feed-forward of viscous friction, µA per rad/s of reference speed, 0–10⁹.
    pub kv_ua_per_rad_s: i32,
    /// Feed-forward of inertia, µA per rad/s² of reference acceleration, 0–10⁹.
    pub ka_ua_per_rad_s2: i32,
    /// Feed-forward of Coulomb friction, µA in the direction of the reference speed, 0–10⁹.
    pub coulomb_ua: i32,
    /// Samples the measured speed is averaged over, 1–[`WINDOW_MAX`].
    pub speed_window: u8,
}

impl Default for SpeedLoopParams {
    /// The reference robot (protocol/configs/r1.toml: 5 cm wheels, 8 kg, 0.6 N·m/A at the
    /// wheel, 4096 counts per revolution): 1 m/s, 1 m/s² up and 2 m/s² down, 3 A, 0.5 s. The
    /// gains are the simulator's wheel-speed loop's (0.4 N·m·s/rad, 6 N·m/rad) over 0.6 N·m/A;
    /// the feed-forward is a wheel's share of the nominal friction and inertia.
    fn default() -> Self {
        Self {
            counts_per_rev: 4096,
            max_speed_mrad_s: 20_000,
            max_accel_mrad_s2: 20_000,
            max_decel_mrad_s2: 40_000,
            max_current_ma: 3_000,
            timeout_us: 500_000,
            kp_ua_per_rad_s: 666_667,
            ki_ua_per_rad: 10_000_000,
            kv_ua_per_rad_s: 3_333,
            ka_ua_per_rad_s2: 23_333,
            coulomb_ua: 83_333,
            speed_window: 10,
        }
    }
}

/// A parameter outside its documented range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("speed loop parameter {name} is out of its range")]
pub struct ParamError {
    /// The parameter's name.
    pub name: &'static str,
}

impl SpeedLoopParams {
    /// Check every parameter against its range (`cpe_drive_params_check`). The arithmetic of
    /// [`SpeedLoop`] cannot overflow within them.
    pub fn validate(&self) -> Result<(), ParamError> {
        const G: i32 = 1_000_000_000;
        let checks: [(&'static str, bool); 12] = [
            (
                "counts_per_rev",
                (1..=65_536).contains(&self.counts_per_rev),
            ),
            (
                "max_speed_mrad_s",
                (1..=MAX_WHEEL_SPEED_MRAD_S).contains(&self.max_speed_mrad_s),
            ),
            (
                "max_accel_mrad_s2",
                (1..=10_000_000).contains(&self.max_accel_mrad_s2),
            ),
            (
                "max_decel_mrad_s2",
                (1..=10_000_000).contains(&self.max_decel_mrad_s2),
            ),
            (
                "max_current_ma",
                (0..=100_000).contains(&self.max_current_ma),
            ),
            ("timeout_us", (1..=60_000_000).contains(&self.timeout_us)),
            ("kp_ua_per_rad_s", (0..=G).contains(&self.kp_ua_per_rad_s)),
            ("ki_ua_per_rad", (0..=G).contains(&self.ki_ua_per_rad)),
            ("kv_ua_per_rad_s", (0..=G).contains(&self.kv_ua_per_rad_s)),
            ("ka_ua_per_rad_s2", (0..=G).contains(&self.ka_ua_per_rad_s2)),
            ("coulomb_ua", (0..=G).contains(&self.coulomb_ua)),
            (
                "speed_window",
                (1..=WINDOW_MAX as u8).contains(&self.speed_window),
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some(&(name, _)) => Err(ParamError { name }),
            None => Ok(()),
        }
    }
}

/// What the loop is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// No command (at boot, after a stop ramped down, after [`SpeedLoop::release`]): zero
    /// current, the wheels free.
    Idle,
    /// Driving toward the last taken command's speeds.
    Running,
    /// A stop (`$STOP` or the watchdog): both references ramp to 0 at the deceleration limit,
    /// then [`Mode::Idle`].
    Stopping,
}

/// Why a decoded command was not taken (beyond the line's own faults, which the decoder
/// refuses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum Refusal {
    /// A speed beyond [`SpeedLoopParams::max_speed_mrad_s`].
    #[error("{0} is over the firmware's speed limit")]
    OverLimit(Field),
    /// While driving, a `seq` not newer (modulo 2^32) than the last one taken.
    #[error("seq {seq} is not newer than {last_seq}")]
    Stale {
        /// The refused command's.
        seq: u32,
        /// The last taken one's.
        last_seq: u32,
    },
}

impl Refusal {
    /// The name the firmware reports it under (`cpe_cmd_status_name`).
    pub fn name(self) -> &'static str {
        match self {
            Refusal::OverLimit(_) => "over_limit",
            Refusal::Stale { .. } => "stale",
        }
    }
}

/// Whether `seq` is newer than `last`: `(seq − last) mod 2^32` in 1..2^31.
pub fn seq_newer(seq: u32, last: u32) -> bool {
    (1..=i32::MAX as u32).contains(&seq.wrapping_sub(last))
}

/// The first speed of `w` beyond `max_speed_mrad_s` either way.
pub fn check_limit(w: &WheelSpeeds, max_speed_mrad_s: i32) -> Result<(), Refusal> {
    for (field, v) in [(Field::Left, w.wl_mrad_s), (Field::Right, w.wr_mrad_s)] {
        if v.unsigned_abs() > max_speed_mrad_s.unsigned_abs() {
            return Err(Refusal::OverLimit(field));
        }
    }
    Ok(())
}

/// One step's result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SpeedLoopOutput {
    /// Left current reference, mA, positive for forward torque.
    pub iref_l_ma: i32,
    /// Right current reference, mA.
    pub iref_r_ma: i32,
    /// Left reference speed after the ramp, µrad/s.
    pub ref_l_urad_s: i32,
    /// Right reference speed after the ramp, µrad/s.
    pub ref_r_urad_s: i32,
    /// The mode after this step.
    pub mode: Mode,
    /// The watchdog fired in this step: the time since the last taken command, µs.
    pub timed_out_after_us: Option<u32>,
    /// A stop finished in this step: both references reached 0, now [`Mode::Idle`].
    pub stopped: bool,
}

#[derive(Debug, Clone, Default)]
struct Wheel {
    last_count: i32,
    /// Encoder counts at the samples of the window ring (`SpeedLoop::hist_t_us`).
    hist_counts: [u32; WINDOW_MAX + 1],
    target_urad_s: i64,
    ref_urad_s: i64,
    /// ∫(reference − measured speed) dt, in prad × counts_per_rev (exact in counts).
    angle_err: i64,
}

/// The wheel-speed loop and watchdog of both wheels (`cpe_drive_t`).
#[derive(Debug, Clone)]
pub struct SpeedLoop {
    params: SpeedLoopParams,
    mode: Mode,
    last_step_us: u32,
    last_cmd_us: u32,
    last_seq: u32,
    hist_t_us: [u32; WINDOW_MAX + 1],
    /// Index of the newest sample in the ring.
    head: usize,
    /// Valid samples in the ring, 1..=speed_window + 1.
    filled: usize,
    wheels: [Wheel; 2],
}

impl SpeedLoop {
    /// An idle loop (`cpe_drive_init`) whose first sample is the counts `enc_l`, `enc_r` at
    /// `now_us`.
    pub fn new(
        params: SpeedLoopParams,
        now_us: u32,
        enc_l: i32,
        enc_r: i32,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        let mut wheels = [Wheel::default(), Wheel::default()];
        for (w, enc) in wheels.iter_mut().zip([enc_l, enc_r]) {
            w.last_count = enc;
            w.hist_counts[0] = enc as u32;
        }
        let mut hist_t_us = [0; WINDOW_MAX + 1];
        hist_t_us[0] = now_us;
        Ok(Self {
            params,
            mode: Mode::Idle,
            last_step_us: now_us,
            last_cmd_us: now_us,
            last_seq: 0,
            hist_t_us,
            head: 0,
            filled: 1,
            wheels,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SpeedLoopParams {
        &self.params
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The last taken command's `seq` (0 before the first).
    pub fn last_seq(&self) -> u32 {
        self.last_seq
    }

    /// Take a decoded command received at `now_us` (`cpe_drive_wheels`, `cpe_drive_stop`).
    pub fn command(&mut self, cmd: &Command, now_us: u32) -> Result<(), Refusal> {
        match cmd {
            Command::Stop => {
                if self.mode == Mode::Running {
                    self.mode = Mode::Stopping;
                    for w in &mut self.wheels {
                        w.target_urad_s = 0;
                    }
                }
                Ok(())
            }
            Command::Wheels(ws) => {
                check_limit(ws, self.params.max_speed_mrad_s)?;
                if self.mode == Mode::Running && !seq_newer(ws.seq, self.last_seq) {
                    return Err(Refusal::Stale {
                        seq: ws.seq,
                        last_seq: self.last_seq,
                    });
                }
                for (w, v) in self.wheels.iter_mut().zip([ws.wl_mrad_s, ws.wr_mrad_s]) {
                    w.target_urad_s = i64::from(v) * 1000;
                }
                self.last_cmd_us = now_us;
                self.last_seq = ws.seq;
                self.mode = Mode::Running;
                Ok(())
            }
        }
    }

    /// Drop to [`Mode::Idle`] at once, without a ramp (`cpe_drive_release`): the bring-up
    /// commands take the motors over.
    pub fn release(&mut self) {
        self.mode = Mode::Idle;
        for w in &mut self.wheels {
            w.target_urad_s = 0;
            w.ref_urad_s = 0;
            w.angle_err = 0;
        }
    }

    /// One sample period (`cpe_drive_step`): the encoder counts at `now_us` in, the current
    /// references out.
    pub fn step(&mut self, enc_l: i32, enc_r: i32, now_us: u32) -> SpeedLoopOutput {
        let p = self.params.clone();
        let dt_us = now_us.wrapping_sub(self.last_step_us).min(MAX_DT_US);
        self.last_step_us = now_us;

        let ring = WINDOW_MAX + 1;
        self.head = (self.head + 1) % ring;
        self.hist_t_us[self.head] = now_us;
        self.filled = (self.filled + 1).min(usize::from(p.speed_window) + 1);
        let oldest = (self.head + ring - (self.filled - 1)) % ring;
        let window_us = self.hist_t_us[self.head].wrapping_sub(self.hist_t_us[oldest]);

        let mut step_counts = [0i64; 2];
        for (k, (w, enc)) in self.wheels.iter_mut().zip([enc_l, enc_r]).enumerate() {
            w.hist_counts[self.head] = enc as u32;
            step_counts[k] =
                i64::from(enc.wrapping_sub(w.last_count)).clamp(-MAX_STEP_COUNTS, MAX_STEP_COUNTS);
            w.last_count = enc;
        }

        let mut timed_out_after_us = None;
        if self.mode == Mode::Running {
            let since = now_us.wrapping_sub(self.last_cmd_us);
            if since >= p.timeout_us {
                self.mode = Mode::Stopping;
                timed_out_after_us = Some(since);
                for w in &mut self.wheels {
                    w.target_urad_s = 0;
                }
            }
        }

        let mut old_ref = [0i64; 2];
        for (k, w) in self.wheels.iter_mut().enumerate() {
            old_ref[k] = w.ref_urad_s;
            w.ref_urad_s = ramp(w.ref_urad_s, w.target_urad_s, dt_us, &p);
        }

        let mut stopped = false;
        if self.mode == Mode::Stopping && self.wheels.iter().all(|w| w.ref_urad_s == 0) {
            self.mode = Mode::Idle;
            stopped = true;
        }

        let mut iref_ma = [0i32; 2];
        if self.mode == Mode::Idle {
            for w in &mut self.wheels {
                w.target_urad_s = 0;
                w.ref_urad_s = 0;
                w.angle_err = 0;
            }
        } else {
            for (k, w) in self.wheels.iter_mut().enumerate() {
                let window_counts = i64::from(
                    (w.hist_counts[self.head].wrapping_sub(w.hist_counts[oldest])) as i32,
                )
                .clamp(-MAX_WINDOW_COUNTS, MAX_WINDOW_COUNTS);
                let omega_urad_s = if window_us == 0 {
                    0
                } else {
                    (window_counts * TAU_PRAD
                        / (i64::from(p.counts_per_rev) * i64::from(window_us)))
                    .clamp(-i64::from(i32::MAX), i64::from(i32::MAX))
                };
                iref_ma[k] = pi(w, &p, old_ref[k], step_counts[k], omega_urad_s, dt_us);
            }
        }

        SpeedLoopOutput {
            iref_l_ma: iref_ma[0],
            iref_r_ma: iref_ma[1],
            ref_l_urad_s: self.wheels[0].ref_urad_s as i32,
            ref_r_urad_s: self.wheels[1].ref_urad_s as i32,
            mode: self.mode,
            timed_out_after_us,
            stopped,
        }
    }
}

/// `reference` moved toward `target` over `dt_us`: at most the acceleration limit while its
/// magnitude grows, the deceleration limit while it shrinks, and never across 0 in one step.
fn ramp(reference: i64, target: i64, dt_us: u32, p: &SpeedLoopParams) -> i64 {
    if reference == target {
        return reference;
    }
    let growing = (reference >= 0 && target > reference) || (reference <= 0 && target < reference);
    // mrad/s² × µs / 1000 = µrad/s.
    let limit = if growing {
        p.max_accel_mrad_s2
    } else {
        p.max_decel_mrad_s2
    };
    let step = i64::from(limit) * i64::from(dt_us) / 1000;
    if growing {
        if target > reference {
            (reference + step).min(target)
        } else {
            (reference - step).max(target)
        }
    } else if reference > 0 {
        (reference - step).max(target.max(0))
    } else {
        (reference + step).min(target.min(0))
    }
}

/// The integral term of an angle error, µA.
fn integral_ua(angle_err: i64, p: &SpeedLoopParams) -> i64 {
    let urad = angle_err / (i64::from(p.counts_per_rev) * MICRO);
    i64::from(p.ki_ua_per_rad) * urad / MICRO
}

/// One wheel's PI step; returns the current reference, mA.
fn pi(
    w: &mut Wheel,
    p: &SpeedLoopParams,
    old_ref_urad_s: i64,
    step_counts: i64,
    omega_urad_s: i64,
    dt_us: u32,
) -> i32 {
    let cpr = i64::from(p.counts_per_rev);
    let max_ua = i64::from(p.max_current_ma) * 1000;
    // The reference angle over the last interval (the reference that held during it) less the
    // angle the encoder saw, both in prad × counts_per_rev.
    let inc = old_ref_urad_s * i64::from(dt_us) * cpr - step_counts * TAU_PRAD;
    let e_old = w.angle_err;
    let max_err = MAX_ANGLE_ERR_RAD * 1_000_000_000_000 * cpr;
    let mut e = (e_old + inc).clamp(-max_err, max_err);
    let mut i_ua = integral_ua(e, p);
    if i_ua.abs() > max_ua {
        // Clamped integrator: hold the angle error where the integral term is at the limit.
        let bound_urad = max_ua * MICRO / i64::from(p.ki_ua_per_rad);
        e = e.signum() * bound_urad * cpr * MICRO;
        i_ua = integral_ua(e, p);
    }
    let reference = w.ref_urad_s;
    let p_ua = i64::from(p.kp_ua_per_rad_s) * (reference - omega_urad_s) / MICRO;
    let mut ff_ua = i64::from(p.kv_ua_per_rad_s) * reference / MICRO
        + i64::from(p.coulomb_ua) * reference.signum();
    if dt_us > 0 {
        ff_ua += i64::from(p.ka_ua_per_rad_s2) * (reference - old_ref_urad_s) / i64::from(dt_us);
    }
    let mut u_ua = ff_ua + p_ua + i_ua;
    if u_ua.abs() > max_ua && e != e_old && (e - e_old).signum() == u_ua.signum() {
        // Conditional integration: the output is saturated, do not wind further into it.
        e = e_old;
        u_ua = ff_ua + p_ua + integral_ua(e, p);
    }
    w.angle_err = e;
    let u_ua = u_ua.clamp(-max_ua, max_ua);
    // Whole mA, half away from zero; |u| ≤ 10⁸ µA.
    (if u_ua >= 0 { u_ua + 500 } else { u_ua - 500 } / 1000) as i32
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const DT_US: u32 = 1000;

    /// One wheel on the ground, as the speed loop sees it: J ω̇ = kt·i − b·ω − c·sign(ω),
    /// integrated at 20 kHz; the encoder counts floor(θ · cpr / 2π).
    #[derive(Debug, Clone)]
    struct ToyWheel {
        j_kg_m2: f64,
        kt_nm_per_a: f64,
        viscous_nm_s: f64,
        coulomb_nm: f64,
        cpr: f64,
        theta_rad: f64,
        omega_rad_s: f64,
        blocked: bool,
    }

    impl ToyWheel {
        /// A wheel's share of the reference robot (r1.toml) going straight.
        fn reference() -> Self {
            Self {
                j_kg_m2: 0.004 + 8.0 * 0.05 * 0.05 / 2.0,
                kt_nm_per_a: 0.6,
                viscous_nm_s: 0.002,
                coulomb_nm: 0.05,
                cpr: 4096.0,
                theta_rad: 0.0,
                omega_rad_s: 0.0,
                blocked: false,
            }
        }

        fn advance(&mut self, iref_ma: i32) {
            const SUB: usize = 20;
            let h = f64::from(DT_US) * 1e-6 / SUB as f64;
            for _ in 0..SUB {
                if self.blocked {
                    self.omega_rad_s = 0.0;
                    continue;
                }
                let drive = self.kt_nm_per_a * f64::from(iref_ma) * 1e-3;
                let friction = self.viscous_nm_s * self.omega_rad_s
                    + self.coulomb_nm * self.omega_rad_s.signum();
                let before = self.omega_rad_s;
                self.omega_rad_s += (drive - friction) / self.j_kg_m2 * h;
                // Coulomb friction stops a wheel; it does not reverse it.
                if before != 0.0
                    && before.signum() != self.omega_rad_s.signum()
                    && drive.abs() < self.coulomb_nm
                {
                    self.omega_rad_s = 0.0;
                }
                self.theta_rad += self.omega_rad_s * h;
            }
        }

        fn counts(&self) -> i32 {
            (self.theta_rad * self.cpr / std::f64::consts::TAU).floor() as i64 as i32
        }
    }

    /// The loop driving two toy wheels; `commands(k)` may give a command at step `k`.
    struct Rig {
        lp: SpeedLoop,
        wheels: [ToyWheel; 2],
        now_us: u32,
    }

    impl Rig {
        fn new(t0_us: u32) -> Self {
            let wheels = [ToyWheel::reference(), ToyWheel::reference()];
            let lp = SpeedLoop::new(SpeedLoopParams::default(), t0_us, 0, 0).expect("valid");
            Self {
                lp,
                wheels,
                now_us: t0_us,
            }
        }

        fn step(&mut self) -> SpeedLoopOutput {
            self.now_us = self.now_us.wrapping_add(DT_US);
            let out = self.lp.step(
                self.wheels[0].counts(),
                self.wheels[1].counts(),
                self.now_us,
            );
            self.wheels[0].advance(out.iref_l_ma);
            self.wheels[1].advance(out.iref_r_ma);
            out
        }

        fn command(&mut self, seq: u32, wl: i32, wr: i32) -> Result<(), Refusal> {
            let cmd = Command::Wheels(WheelSpeeds {
                seq,
                wl_mrad_s: wl,
                wr_mrad_s: wr,
            });
            self.lp.command(&cmd, self.now_us)
        }
    }

    #[test]
    fn default_params_are_valid_and_each_range_is_checked() {
        assert_eq!(SpeedLoopParams::default().validate(), Ok(()));
        let bad = |f: fn(&mut SpeedLoopParams)| {
            let mut p = SpeedLoopParams::default();
            f(&mut p);
            p.validate().map_err(|e| e.name)
        };
        assert_eq!(bad(|p| p.counts_per_rev = 0), Err("counts_per_rev"));
        assert_eq!(
            bad(|p| p.max_speed_mrad_s = 100_001),
            Err("max_speed_mrad_s")
        );
        assert_eq!(bad(|p| p.max_decel_mrad_s2 = 0), Err("max_decel_mrad_s2"));
        assert_eq!(bad(|p| p.ki_ua_per_rad = -1), Err("ki_ua_per_rad"));
        assert_eq!(bad(|p| p.speed_window = 17), Err("speed_window"));
        assert!(SpeedLoop::new(
            SpeedLoopParams {
                timeout_us: 0,
                ..Default::default()
            },
            0,
            0,
            0
        )
        .is_err());
    }

    #[test]
    fn idle_holds_zero_current_however_the_wheels_move() {
        let mut lp = SpeedLoop::new(SpeedLoopParams::default(), 0, 0, 0).expect("valid");
        for k in 1..2000u32 {
            // Pushed by hand, both ways.
            let enc = (k as i32 * 37) % 5000 - 2500;
            let out = lp.step(enc, -enc, k * DT_US);
            assert_eq!((out.iref_l_ma, out.iref_r_ma, out.mode), (0, 0, Mode::Idle));
        }
    }

    #[test]
    fn a_commanded_speed_is_reached_within_the_ramp_and_current_limits() {
        let mut rig = Rig::new(0);
        let p = SpeedLoopParams::default();
        let (wl, wr) = (10_000, -6_000); // mrad/s
        let mut max_ref_step = 0i64;
        let mut last_ref = 0i64;
        let mut max_i = 0;
        for k in 0..3000u32 {
            if k.is_multiple_of(50) {
                rig.command(k + 1, wl, wr).expect("taken");
            }
            let out = rig.step();
            max_ref_step = max_ref_step.max((i64::from(out.ref_l_urad_s) - last_ref).abs());
            last_ref = out.ref_l_urad_s.into();
            max_i = max_i.max(out.iref_l_ma.abs()).max(out.iref_r_ma.abs());
            assert_eq!(out.mode, Mode::Running);
        }
        // The reference grew at the acceleration limit: 20 rad/s² is 20 000 µrad/s a ms.
        assert_eq!(max_ref_step, i64::from(p.max_accel_mrad_s2) * 1000 / 1000);
        assert!(max_i <= p.max_current_ma, "{max_i} mA");
        for (w, want) in rig.wheels.iter().zip([wl, wr]) {
            let want = f64::from(want) * 1e-3;
            assert!(
                (w.omega_rad_s - want).abs() < 0.02 * want.abs(),
                "wheel at {} rad/s, commanded {want}",
                w.omega_rad_s
            );
        }
    }

    #[test]
    fn the_watchdog_stops_the_wheels_at_the_decel_limit_then_frees_them() {
        let mut rig = Rig::new(u32::MAX - 700_000); // the ticker wraps during the run
        let p = SpeedLoopParams::default();
        rig.command(1, 8_000, 8_000).expect("taken");
        let cmd_us = rig.now_us;
        let mut fired_at = None;
        let mut stopped_at = None;
        let mut last_ref = 0i64;
        for k in 1..=2000u32 {
            let out = rig.step();
            let r = i64::from(out.ref_l_urad_s);
            if let Some(after) = out.timed_out_after_us {
                assert!(fired_at.is_none(), "fires once");
                assert_eq!(after, p.timeout_us, "on the first step at the timeout");
                assert_eq!(rig.now_us.wrapping_sub(cmd_us), p.timeout_us);
                fired_at = Some(k);
            }
            if fired_at.is_some() && stopped_at.is_none() {
                // Ramping down, at most at the deceleration limit.
                assert!(
                    last_ref - r <= i64::from(p.max_decel_mrad_s2),
                    "{last_ref} -> {r}"
                );
                assert!(r <= last_ref);
            }
            if out.stopped {
                stopped_at = Some(k);
            }
            if stopped_at.is_some() {
                assert_eq!((out.iref_l_ma, out.iref_r_ma, out.mode), (0, 0, Mode::Idle));
            }
            last_ref = r;
        }
        let (fired, stopped) = (fired_at.expect("fired"), stopped_at.expect("stopped"));
        // 8 rad/s at 40 rad/s² is 200 steps of ramp, the first in the step the watchdog fires.
        assert_eq!(stopped - fired + 1, 200);
        // Freed with little speed left: the PI braked it down with the reference.
        assert!(
            rig.wheels[0].omega_rad_s.abs() < 0.2,
            "{}",
            rig.wheels[0].omega_rad_s
        );
    }

    #[test]
    fn fresh_commands_keep_it_running_and_a_stop_ends_the_stream() {
        let mut rig = Rig::new(0);
        for k in 0..2000u32 {
            if k.is_multiple_of(100) {
                rig.command(k + 10, 2_000, 2_000).expect("taken");
            }
            let out = rig.step();
            assert_eq!(out.mode, Mode::Running);
            assert_eq!(out.timed_out_after_us, None);
        }
        // Not newer: refused while driving, and the watchdog is not fed by it.
        let last = rig.lp.last_seq();
        assert_eq!(
            rig.command(last, 2_000, 2_000),
            Err(Refusal::Stale {
                seq: last,
                last_seq: last
            })
        );
        assert_eq!(
            rig.command(last.wrapping_sub(5), 0, 0)
                .map_err(Refusal::name),
            Err("stale")
        );
        rig.lp.command(&Command::Stop, rig.now_us).expect("a stop");
        assert_eq!(rig.step().mode, Mode::Stopping);
        // After a stop any seq starts a new stream.
        rig.command(3, 1_000, 1_000).expect("taken");
        assert_eq!(rig.step().mode, Mode::Running);
    }

    #[test]
    fn speeds_over_the_firmware_limit_are_refused_and_move_nothing() {
        let mut rig = Rig::new(0);
        let max = SpeedLoopParams::default().max_speed_mrad_s;
        assert_eq!(
            rig.command(1, max + 1, 0),
            Err(Refusal::OverLimit(Field::Left))
        );
        assert_eq!(
            rig.command(1, 0, -max - 1),
            Err(Refusal::OverLimit(Field::Right))
        );
        for _ in 0..100 {
            let out = rig.step();
            assert_eq!((out.iref_l_ma, out.mode), (0, Mode::Idle));
        }
        rig.command(1, max, -max).expect("at the limit is taken");
    }

    #[test]
    fn a_blocked_wheel_does_not_wind_the_integrator_up() {
        let mut rig = Rig::new(0);
        let p = SpeedLoopParams::default();
        rig.wheels[0].blocked = true;
        let mut k = 0u32;
        let drive = |rig: &mut Rig, k: &mut u32| {
            if k.is_multiple_of(50) {
                rig.command(*k + 1, 5_000, 5_000).expect("taken");
            }
            *k += 1;
            rig.step()
        };
        for _ in 0..1000 {
            drive(&mut rig, &mut k);
        }
        // Held against the block at the current limit, not beyond.
        let out = drive(&mut rig, &mut k);
        assert_eq!(out.iref_l_ma, p.max_current_ma);
        rig.wheels[0].blocked = false;
        let mut peak = 0.0f64;
        for _ in 0..1500 {
            drive(&mut rig, &mut k);
            peak = peak.max(rig.wheels[0].omega_rad_s);
        }
        // Without a bound the angle error after 1 s blocked would be 5 rad (50 A of integral
        // term); clamped, the overshoot once freed is that of 0.3 rad at most.
        assert!(peak < 5.0 * 1.4, "peak {peak} rad/s");
        let w = rig.wheels[0].omega_rad_s;
        assert!((w - 5.0).abs() < 0.1, "settles: {w} rad/s");
    }

    #[test]
    fn release_frees_the_wheels_at_once() {
        let mut rig = Rig::new(0);
        rig.command(1, 5_000, 5_000).expect("taken");
        for _ in 0..300 {
            rig.step();
        }
        rig.lp.release();
        let out = rig.step();
        assert_eq!((out.iref_l_ma, out.iref_r_ma, out.mode), (0, 0, Mode::Idle));
    }

    #[test]
    fn seq_newer_is_modulo_2_32() {
        assert!(seq_newer(1, 0));
        assert!(seq_newer(0, u32::MAX));
        assert!(!seq_newer(5, 5));
        assert!(!seq_newer(4, 5));
        assert!(seq_newer(5 + (1 << 31) - 1, 5));
        assert!(!seq_newer(5 + (1 << 31), 5));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// The loop sees only differences of counts and of times: shifting every count and every
        /// time by a constant (across their wraps) changes nothing.
        #[test]
        fn prop_outputs_do_not_depend_on_where_the_counters_wrap(
            t_shift: u32, c_shift: i32,
            events in proptest::collection::vec((0u32..1500, -30i32..30, -30i32..30, 0u8..40), 1..300),
        ) {
            let p = SpeedLoopParams::default();
            let mut a = SpeedLoop::new(p.clone(), 0, 0, 0).expect("valid");
            let mut b = SpeedLoop::new(p, t_shift, c_shift, c_shift).expect("valid");
            let (mut t, mut el, mut er) = (0u32, 0i32, 0i32);
            for (k, (dt, dl, dr, what)) in events.into_iter().enumerate() {
                t = t.wrapping_add(dt);
                el = el.wrapping_add(dl);
                er = er.wrapping_add(dr);
                if what < 8 {
                    let cmd = Command::Wheels(WheelSpeeds {
                        seq: k as u32,
                        wl_mrad_s: i32::from(what) * 2_500 - 10_000,
                        wr_mrad_s: 10_000 - i32::from(what) * 2_500,
                    });
                    prop_assert_eq!(a.command(&cmd, t), b.command(&cmd, t.wrapping_add(t_shift)));
                } else if what == 8 {
                    prop_assert_eq!(a.command(&Command::Stop, t), b.command(&Command::Stop, t.wrapping_add(t_shift)));
                }
                let oa = a.step(el, er, t);
                let ob = b.step(el.wrapping_add(c_shift), er.wrapping_add(c_shift), t.wrapping_add(t_shift));
                prop_assert_eq!(oa, ob);
                prop_assert!(oa.iref_l_ma.abs() <= a.params().max_current_ma);
            }
        }
    }
}
