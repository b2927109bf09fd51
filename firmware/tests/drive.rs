//! The firmware's C wheel-speed loop and watchdog (`cpe_drive.c`) held against the Rust model,
//! `cpe_sim::speed_loop`: the same parameters, commands, encoder counts and times must give the
//! same current references, reference speeds, modes and watchdog events, step for step, and the
//! same refusals. The model's own tests show what those numbers do to a wheel.

use cpe_firmware::{drive_params_check, seq_newer, status, Drive, DriveOut};
use cpe_protocol::downlink::{Command, WheelSpeeds};
use cpe_sim::speed_loop::{Mode, Refusal, SpeedLoop, SpeedLoopOutput, SpeedLoopParams};
use proptest::prelude::*;

/// Parameters within their ranges, often at the ends.
fn any_params() -> impl Strategy<Value = SpeedLoopParams> {
    let gain = || {
        prop_oneof![
            0i32..=1_000_000_000,
            Just(0),
            Just(1_000_000_000),
            0i32..100_000
        ]
    };
    let limit = |hi: i32| prop_oneof![1..=hi, Just(1), Just(hi), 1..1000];
    (
        (
            prop_oneof![1u32..=65_536, Just(1u32), Just(65_536u32), Just(4096u32)],
            limit(100_000),
            limit(10_000_000),
            limit(10_000_000),
            prop_oneof![0i32..=100_000, Just(0), Just(100_000)],
            prop_oneof![1u32..=60_000_000, 1u32..3000, Just(500_000u32)],
        ),
        (gain(), gain(), gain(), gain(), gain(), 1u8..=16),
    )
        .prop_map(
            |((cpr, vmax, amax, dmax, imax, timeout), (kp, ki, kv, ka, kc, win))| SpeedLoopParams {
                counts_per_rev: cpr,
                max_speed_mrad_s: vmax,
                max_accel_mrad_s2: amax,
                max_decel_mrad_s2: dmax,
                max_current_ma: imax,
                timeout_us: timeout,
                kp_ua_per_rad_s: kp,
                ki_ua_per_rad: ki,
                kv_ua_per_rad_s: kv,
                ka_ua_per_rad_s2: ka,
                coulomb_ua: kc,
                speed_window: win,
            },
        )
}

/// The reference robot's parameters, or arbitrary valid ones.
fn params() -> impl Strategy<Value = SpeedLoopParams> {
    prop_oneof![1 => Just(SpeedLoopParams::default()), 2 => any_params()]
}

/// What happens between two samples.
#[derive(Debug, Clone)]
enum Event {
    /// A sample: time advances by `dt_us`, the encoders by these counts.
    Step {
        dt_us: u32,
        dl: i32,
        dr: i32,
    },
    /// A `$CMD1` whose seq is the last one + `seq_step` (0 or a wrap-around: stale).
    Wheels {
        seq_step: u32,
        wl: i32,
        wr: i32,
    },
    Stop,
    Release,
}

fn any_event() -> impl Strategy<Value = Event> {
    let dt = prop_oneof![8 => 900u32..1100, 1 => Just(0u32), 1 => 0u32..100_000, 1 => any::<u32>()];
    let counts = prop_oneof![8 => -60i32..60, 1 => any::<i32>(), 1 => -70_000i32..70_000];
    let speed = prop_oneof![-20_000i32..=20_000, -120_000i32..=120_000, Just(0)];
    let seq_step = prop_oneof![8 => Just(1u32), 1 => Just(0u32), 1 => any::<u32>()];
    prop_oneof![
        20 => (dt, counts.clone(), counts).prop_map(|(dt_us, dl, dr)| Event::Step { dt_us, dl, dr }),
        4 => (seq_step, speed.clone(), speed).prop_map(|(seq_step, wl, wr)| Event::Wheels { seq_step, wl, wr }),
        1 => Just(Event::Stop),
        1 => Just(Event::Release),
    ]
}

fn mode_code(m: Mode) -> u8 {
    match m {
        Mode::Idle => 0,
        Mode::Running => 1,
        Mode::Stopping => 2,
    }
}

/// The model's step as the C loop reports it.
fn as_c(o: &SpeedLoopOutput) -> DriveOut {
    DriveOut {
        iref_l_ma: o.iref_l_ma,
        iref_r_ma: o.iref_r_ma,
        ref_l_urad_s: o.ref_l_urad_s,
        ref_r_urad_s: o.ref_r_urad_s,
        timeout_after_us: o.timed_out_after_us.unwrap_or(0),
        mode: mode_code(o.mode),
        events: u8::from(o.timed_out_after_us.is_some()) * DriveOut::TIMEOUT
            + u8::from(o.stopped) * DriveOut::STOPPED,
    }
}

fn status_of(r: Result<(), Refusal>) -> i32 {
    match r {
        Ok(()) => status::WHEELS,
        Err(Refusal::OverLimit(_)) => status::OVER_LIMIT,
        Err(Refusal::Stale { .. }) => status::STALE,
    }
}

/// Run both on the same events; every step and every command must agree. Returns the C loop's
/// outputs.
fn run_both(
    p: &SpeedLoopParams,
    t0: u32,
    c0: (i32, i32),
    events: &[Event],
) -> Result<Vec<DriveOut>, TestCaseError> {
    let mut model = SpeedLoop::new(p.clone(), t0, c0.0, c0.1).expect("valid");
    let mut c = Drive::new(p, t0, c0.0, c0.1).expect("valid");
    let (mut t, mut el, mut er, mut seq) = (t0, c0.0, c0.1, 0u32);
    let mut outs = Vec::new();
    for (k, e) in events.iter().enumerate() {
        match *e {
            Event::Step { dt_us, dl, dr } => {
                t = t.wrapping_add(dt_us);
                el = el.wrapping_add(dl);
                er = er.wrapping_add(dr);
                let want = as_c(&model.step(el, er, t));
                let got = c.step(el, er, t);
                prop_assert_eq!(got, want, "step at event {}", k);
                outs.push(got);
            }
            Event::Wheels { seq_step, wl, wr } => {
                seq = seq.wrapping_add(seq_step);
                let w = WheelSpeeds {
                    seq,
                    wl_mrad_s: wl,
                    wr_mrad_s: wr,
                };
                let want = status_of(model.command(&Command::Wheels(w), t));
                prop_assert_eq!(c.wheels(&w, t), want, "command at event {}", k);
                prop_assert_eq!(c.last_seq(), model.last_seq());
            }
            Event::Stop => {
                prop_assert_eq!(model.command(&Command::Stop, t), Ok(()));
                c.stop();
            }
            Event::Release => {
                model.release();
                c.release();
            }
        }
    }
    Ok(outs)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2048))]

    #[test]
    fn c_loop_equals_the_model_step_for_step(
        p in params(),
        t0: u32,
        c0: (i32, i32),
        events in proptest::collection::vec(any_event(), 0..400),
    ) {
        let outs = run_both(&p, t0, c0, &events)?;
        for o in outs {
            prop_assert!(o.iref_l_ma.abs() <= p.max_current_ma && o.iref_r_ma.abs() <= p.max_current_ma);
            prop_assert!(o.ref_l_urad_s.unsigned_abs() <= p.max_speed_mrad_s.unsigned_abs() * 1000);
        }
    }

    #[test]
    fn c_and_model_check_parameters_alike(p in any_params(), which in 0usize..13, v: i64) {
        // Push one parameter (or none) anywhere, in range or not.
        let mut p = p;
        let i32v = v as i32;
        match which {
            0 => p.counts_per_rev = v as u32,
            1 => p.max_speed_mrad_s = i32v,
            2 => p.max_accel_mrad_s2 = i32v,
            3 => p.max_decel_mrad_s2 = i32v,
            4 => p.max_current_ma = i32v,
            5 => p.timeout_us = v as u32,
            6 => p.kp_ua_per_rad_s = i32v,
            7 => p.ki_ua_per_rad = i32v,
            8 => p.kv_ua_per_rad_s = i32v,
            9 => p.ka_ua_per_rad_s2 = i32v,
            10 => p.coulomb_ua = i32v,
            11 => p.speed_window = v as u8,
            _ => {}
        }
        let names = [
            "counts_per_rev", "max_speed_mrad_s", "max_accel_mrad_s2", "max_decel_mrad_s2",
            "max_current_ma", "timeout_us", "kp_ua_per_rad_s", "ki_ua_per_rad",
            "kv_ua_per_rad_s", "ka_ua_per_rad_s2", "coulomb_ua", "speed_window",
        ];
        let want = match p.validate() {
            Ok(()) => 0,
            Err(e) => 1 + names.iter().position(|&n| n == e.name).expect("a listed name") as i32,
        };
        prop_assert_eq!(drive_params_check(&p), want);
        prop_assert_eq!(Drive::new(&p, 0, 0, 0).err().unwrap_or(0), want);
    }

    #[test]
    fn seq_newer_agrees(seq: u32, last: u32) {
        prop_assert_eq!(seq_newer(seq, last), cpe_sim::speed_loop::seq_newer(seq, last));
    }
}

/// A 1 kHz command stream that stops: the C loop's watchdog fires on the step at which the
/// timeout has passed, and its ramp down takes |w| / decel.
#[test]
fn the_c_watchdog_fires_at_the_timeout_and_ramps_down() {
    let p = SpeedLoopParams::default();
    let mut events = Vec::new();
    for k in 0..300u32 {
        if k % 20 == 0 {
            events.push(Event::Wheels {
                seq_step: 1,
                wl: 12_000,
                wr: -12_000,
            });
        }
        events.push(Event::Step {
            dt_us: 1000,
            dl: 9,
            dr: -9,
        });
    }
    // The last command came just before step 280 (at the time of step 279); nothing after it.
    for _ in 0..1500 {
        events.push(Event::Step {
            dt_us: 1000,
            dl: 5,
            dr: -5,
        });
    }
    let outs = run_both(
        &p,
        u32::MAX - 400_000,
        (i32::MAX - 1000, i32::MIN + 1000),
        &events,
    )
    .expect("the C loop equals the model");
    let fired: Vec<usize> = (0..outs.len())
        .filter(|&k| outs[k].events & DriveOut::TIMEOUT != 0)
        .collect();
    assert_eq!(
        fired,
        vec![279 + 500],
        "once, 500 ms after the last command"
    );
    assert_eq!(outs[779].timeout_after_us, p.timeout_us);
    let stopped: Vec<usize> = (0..outs.len())
        .filter(|&k| outs[k].events & DriveOut::STOPPED != 0)
        .collect();
    // 12 rad/s at 40 rad/s² is 300 steps, the first in the step the watchdog fires.
    assert_eq!(stopped, vec![779 + 299]);
    assert!(outs[1078..]
        .iter()
        .all(|o| (o.iref_l_ma, o.iref_r_ma, o.mode) == (0, 0, 0)));
}
