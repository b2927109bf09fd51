//! The pusher without a simulator: its limits over random inputs, and its modes on a robot that
//! integrates its own commands (a unicycle, no box physics).

use cpe_protocol::command::LimitsConfig;
use cpe_protocol::msg::{ContactMsg, PoseMsg};
use cpe_protocol::push::{PathMsg, PathSegment, PathStart, PushMode};
use cpe_pusher::limits::within_limits;
use cpe_pusher::{Pusher, PusherConfig, Twist};
use proptest::prelude::*;

fn straight(length_m: f64) -> PathMsg {
    PathMsg::segments(
        PathStart {
            x_m: 0.7,
            y_m: 0.0,
            heading_rad: 0.0,
        },
        vec![PathSegment::Line { length_m }],
    )
}

/// A robot that does exactly what it is told: (x, y, heading) integrated from the twists.
#[derive(Debug, Clone, Copy, Default)]
struct Unicycle {
    x: f64,
    y: f64,
    h: f64,
    twist: Twist,
}

impl Unicycle {
    fn step(&mut self, dt_s: f64) {
        let mid = self.h + 0.5 * self.twist.omega_rad_s * dt_s;
        self.x += self.twist.v_m_s * mid.cos() * dt_s;
        self.y += self.twist.v_m_s * mid.sin() * dt_s;
        self.h += self.twist.omega_rad_s * dt_s;
    }

    fn pose(&self, t_s: f64) -> PoseMsg {
        PoseMsg {
            t_s,
            seq: (t_s * 1000.0) as u64,
            x_m: self.x,
            y_m: self.y,
            heading_rad: self.h,
            v_m_s: self.twist.v_m_s,
            omega_rad_s: self.twist.omega_rad_s,
        }
    }
}

fn no_contact(t_s: f64) -> ContactMsg {
    ContactMsg {
        t_s,
        ..ContactMsg::default()
    }
}

#[test]
fn a_contact_that_never_comes_fails_the_approach_and_the_robot_stops() {
    let cfg = PusherConfig::default();
    let mut p = Pusher::new(&straight(2.0), cfg.clone()).expect("pusher");
    let mut robot = Unicycle::default();
    let (mut t, dt) = (0.0, 0.02);
    let mut failed_at = None;
    while t < 20.0 {
        let out = p.tick(t, &robot.pose(t), &no_contact(t));
        robot.twist = out.twist;
        if out.mode == PushMode::Failed && failed_at.is_none() {
            failed_at = Some(t);
            assert!(out.reason.is_some_and(|r| r.contains("no contact")));
        }
        if failed_at.is_some_and(|f| t > f + 0.5) {
            assert_eq!(out.twist, Twist::ZERO, "still moving at {t} s");
        }
        robot.step(dt);
        t += dt;
    }
    let f = failed_at.expect("the approach failed");
    // The bumper passed the path's start (0.7 m) by the overrun: the axle at ≈ 0.65 m.
    let bumper_x = robot.x + cfg.bumper_offset_m;
    assert!(
        (bumper_x - (0.7 + cfg.approach_overrun_m)).abs() < 0.06,
        "bumper stopped at {bumper_x} m"
    );
    assert!(f < 10.0, "it gave up in time: {f} s");
}

#[test]
fn a_contact_turns_the_approach_into_a_push_and_the_end_into_done() {
    let cfg = PusherConfig::default();
    let mut p = Pusher::new(&straight(1.0), cfg.clone()).expect("pusher");
    let mut robot = Unicycle::default();
    let (mut t, dt) = (0.0, 0.02);
    let mut modes = Vec::new();
    while t < 30.0 {
        // A box of half-depth 0.1 m centred 0.7 m ahead: touching once the bumper reaches 0.6.
        let bumper = robot.x + cfg.bumper_offset_m;
        let contact = if bumper >= 0.6 {
            ContactMsg {
                t_s: t,
                in_contact: true,
                force_n: 10.0,
                from_left_m: Some(0.1875),
                from_right_m: Some(0.1875),
                std_m: Some(0.003),
                object_depth_m: Some(0.1),
                object_depth_std_m: Some(0.005),
                ..ContactMsg::default()
            }
        } else {
            no_contact(t)
        };
        let out = p.tick(t, &robot.pose(t), &contact);
        if modes.last() != Some(&out.mode) {
            modes.push(out.mode);
        }
        robot.twist = out.twist;
        robot.step(dt);
        t += dt;
    }
    assert_eq!(modes, [PushMode::Approach, PushMode::Push, PushMode::Done]);
    // Done with the box's centre (bumper + 0.1 m) at the path's end, 1.7 m.
    let centre = robot.x + cfg.bumper_offset_m + 0.1;
    assert!((centre - 1.7).abs() < 0.05, "box centre at {centre} m");
}

fn contact_strategy() -> impl Strategy<Value = ContactMsg> {
    (
        any::<bool>(),
        prop::option::of(-0.5..1.0f64),
        prop::option::of(0.0..0.3f64),
        prop::option::of(-0.2..0.6f64),
        prop::option::of(0.0..0.3f64),
    )
        .prop_map(
            |(in_contact, from_left_m, std_m, depth, depth_std)| ContactMsg {
                in_contact,
                from_left_m,
                std_m,
                object_depth_m: depth,
                object_depth_std_m: depth_std,
                ..ContactMsg::default()
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Whatever the estimates say, and however the ticks are spaced, every command keeps to the
    /// limits given the tick's Δt.
    #[test]
    fn the_pusher_never_exceeds_its_limits(
        max_speed in 0.1..1.0f64,
        max_yaw in 0.3..3.0f64,
        accel in 0.1..2.0f64,
        decel in 0.1..3.0f64,
        steps in prop::collection::vec(
            (0.001..0.12f64, -3.0..3.0f64, -3.0..3.0f64, -4.0..4.0f64,
             -1.0..1.0f64, -2.0..2.0f64, contact_strategy()),
            1..300,
        ),
    ) {
        let limits = LimitsConfig {
            max_speed_m_s: max_speed,
            max_yaw_rate_rad_s: max_yaw,
            max_accel_m_s2: accel,
            max_decel_m_s2: decel,
            command_timeout_s: 0.5,
        };
        let cfg = PusherConfig { limits, ..PusherConfig::default() };
        let path = PathMsg::segments(
            PathStart { x_m: 0.6, y_m: 0.0, heading_rad: 0.0 },
            vec![
                PathSegment::Line { length_m: 0.5 },
                PathSegment::Arc { radius_m: 1.0, angle_rad: 1.5 },
            ],
        );
        let mut p = Pusher::new(&path, cfg.clone()).expect("pusher");
        let (mut t, mut last) = (0.0, Twist::ZERO);
        for (dt, x, y, h, v, w, mut contact) in steps {
            t += dt;
            contact.t_s = t;
            let pose = PoseMsg { t_s: t, seq: 0, x_m: x, y_m: y, heading_rad: h,
                                 v_m_s: v, omega_rad_s: w };
            let out = p.tick(t, &pose, &contact);
            let from = if dt > limits.command_timeout_s { Twist::ZERO } else { last };
            prop_assert!(
                within_limits(&limits, cfg.track_width_m, from, out.twist, dt),
                "{from:?} → {:?} in {dt} s ({:?})", out.twist, out.mode
            );
            last = out.twist;
        }
    }
}
