//! The builders of the registered scenarios: each takes its registry name and returns the
//! [`Scenario`] (boxes from [`object`] and [`boxed`], paths from [`super::profiles`], robots from
//! [`Robot`]).

use super::profiles::{s_curve_profile, straight_profile};
use super::{arc_profile, calibration_profile, ObjectPlan, Profile, Robot, Scenario};

/// The usual box: 3 kg on μ = 0.4, half-depth 0.1 m, 0.2 m wide, square to the bumper.
pub(super) fn object(from_left_m: f64, contact_t_s: f64) -> ObjectPlan {
    ObjectPlan {
        mass_kg: 3.0,
        floor_mu: 0.4,
        from_left_m,
        depth_m: 0.1,
        width_m: 0.2,
        yaw_inertia_kg_m2: None,
        yaw_offset_rad: 0.0,
        contact_t_s,
        lift_t_s: None,
    }
}

/// A box of `mass_kg` on `floor_mu`, half-depth `depth_m`, `width_m` wide.
pub(super) fn boxed(
    from_left_m: f64,
    contact_t_s: f64,
    mass_kg: f64,
    floor_mu: f64,
    depth_m: f64,
    width_m: f64,
) -> ObjectPlan {
    ObjectPlan {
        mass_kg,
        floor_mu,
        depth_m,
        width_m,
        ..object(from_left_m, contact_t_s)
    }
}

/// Start, ramp to 0.3 m/s, push the box from 4 s, stop at 12 s, back off: 16 s (ideal robot).
pub(super) fn straight(name: &'static str, from_left_m: f64) -> Scenario {
    straight_with(name, 0.3, 12.0, object(from_left_m, 4.0))
}

/// A straight push of `plan` at `v_m_s` until `stop_t_s`, then stop and back off (ideal robot).
pub(super) fn straight_with(
    name: &'static str,
    v_m_s: f64,
    stop_t_s: f64,
    plan: ObjectPlan,
) -> Scenario {
    Scenario::base(
        name,
        stop_t_s + 4.0,
        straight_profile(v_m_s, stop_t_s),
        vec![plan],
    )
}

/// A push of `plan` on an arc of signed radius `radius_m` (positive turns left, CCW) at
/// `v_m_s` (ideal robot).
pub(super) fn arc(name: &'static str, v_m_s: f64, radius_m: f64, plan: ObjectPlan) -> Scenario {
    Scenario::base(name, 16.0, arc_profile(v_m_s, radius_m), vec![plan])
}

/// A push of `plan` through an S-curve of radius `radius_m` at `v_m_s` (ideal robot).
pub(super) fn s_curve(name: &'static str, v_m_s: f64, radius_m: f64, plan: ObjectPlan) -> Scenario {
    let mut s = Scenario::base(name, 18.0, s_curve_profile(v_m_s, radius_m), vec![plan]);
    s.stream.corrupt_prob = 0.0005;
    s
}

/// The worn robot pushes `plan` on an arc of signed radius `radius_m` with a plastic bumper
/// (μ 0.25): the box's floor friction needs more tangential force than the bumper can hold, so
/// it slides outwards along the bumper.
pub(super) fn slide(name: &'static str, radius_m: f64, plan: ObjectPlan) -> Scenario {
    let mut s = arc(name, 0.25, radius_m, plan)
        .with_robot(Robot::worn())
        .lossy();
    s.contact.bumper_friction = 0.25;
    s
}

pub(super) fn tilted_box(name: &'static str) -> Scenario {
    let plan = ObjectPlan {
        yaw_offset_rad: 0.35,
        ..boxed(0.19, 4.0, 3.0, 0.4, 0.12, 0.24)
    };
    straight_with(name, 0.25, 12.0, plan).with_robot(Robot::worn())
}

pub(super) fn heavy(name: &'static str) -> Scenario {
    straight_with(name, 0.25, 12.0, boxed(0.15, 4.0, 12.0, 0.5, 0.2, 0.3)).with_robot(Robot::worn())
}

pub(super) fn free_motion(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        15.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.0, 0.6, 0.0),
            (2.0, 0.6, 0.0),
            (2.5, 0.5, 1.5),
            (3.5, 0.5, 1.5),
            (4.0, 0.5, -1.5),
            (5.0, 0.5, -1.5),
            (5.5, 0.0, 0.0),
            (6.0, 0.0, 0.0),
            (6.5, 0.0, 2.0),
            (7.5, 0.0, 2.0),
            (8.0, 0.0, 0.0),
            (8.5, -0.4, 0.0),
            (9.5, -0.4, 0.5),
            (10.0, 0.0, 0.0),
            (10.5, 0.7, 0.0),
            (11.5, 0.7, 0.0),
            (12.0, 0.0, 0.0),
            (12.5, 0.3, -1.0),
            (13.5, 0.0, 0.0),
        ]),
        vec![],
    )
}

pub(super) fn free_roam(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        16.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.2, 0.8, 0.0),
            (2.5, 0.8, 0.0),
            (3.0, 0.8, -1.0),
            (4.0, 0.8, -1.0),
            (4.6, 0.2, 0.8),
            (5.6, 0.2, 0.8),
            (6.0, 0.0, 0.0),
            (6.4, 0.0, -2.5),
            (7.6, 0.0, -2.5),
            (8.0, 0.0, 0.0),
            (8.3, 0.0, 0.0),
            (9.0, -0.5, 0.0),
            (9.8, -0.5, -0.6),
            (10.4, 0.0, 0.0),
            (11.0, 0.5, 0.4),
            (12.5, 0.5, 0.4),
            (13.0, 0.0, 0.0),
            (13.4, 0.0, 1.2),
            (14.2, 0.0, 0.0),
        ]),
        vec![],
    )
    .with_robot(Robot::worn())
    .lossy()
}

pub(super) fn two_objects(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        20.0,
        straight_profile(0.3, 16.0),
        vec![
            ObjectPlan {
                lift_t_s: Some(8.0),
                width_m: 0.16,
                ..object(0.10, 4.0)
            },
            boxed(0.28, 11.0, 4.0, 0.35, 0.1, 0.2),
        ],
    )
    .with_robot(Robot::worn())
}

pub(super) fn coarse_encoder(name: &'static str) -> Scenario {
    let mut s = straight(name, 0.25).with_robot(Robot::coarse()).lossy();
    s.stream.current_noise_ma = 30.0;
    s
}

pub(super) fn mismatch(name: &'static str) -> Scenario {
    let v = 0.3;
    Scenario::base(
        name,
        17.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.5, v, 0.0),
            (2.0, v, 0.0),
            (2.7, v, 0.6),
            (3.4, v, -0.6),
            (4.1, v, 0.0),
            (13.0, v, 0.0),
            (14.0, 0.0, 0.0),
            (14.3, 0.0, 0.0),
            (15.0, -0.1, 0.0),
            (15.8, 0.0, 0.0),
        ]),
        vec![object(0.12, 6.0)],
    )
    .with_robot(Robot::worn())
    .lossy()
}

pub(super) fn wrap(name: &'static str) -> Scenario {
    let mut s = straight(name, 0.22).with_robot(Robot::ideal()).lossy();
    s.stream.seq_start = u32::MAX - 1999; // wraps after 2 s
    s.stream.t_us_start = Some(u32::MAX - 2_999_999); // wraps at 3 s
                                                      // About 13 000 counts per metre: both wrap during the push (≈ 6 s).
    s.stream.enc_start = Some((i32::MAX - 18_000, i32::MAX - 21_000));
    s
}

pub(super) fn arc_3m_wrap(name: &'static str) -> Scenario {
    let mut s = arc(name, 0.25, 3.0, boxed(0.24, 5.0, 3.0, 0.4, 0.2, 0.24))
        .with_robot(Robot::worn())
        .lossy();
    s.stream.seq_start = u32::MAX - 7999; // wraps at 8 s
    s.stream.t_us_start = Some(u32::MAX - 8_999_999); // wraps at 9 s
                                                      // ≈ 1.44 m driven by 7 s (13 000 counts/m): the encoders wrap at about 6.9 s and 7.4 s.
    s.stream.enc_start = Some((i32::MAX - 17_500, i32::MAX - 19_500));
    s
}

pub(super) fn demo(name: &'static str) -> Scenario {
    let v = 0.3;
    let w = v / 1.5;
    let mut s = Scenario::base(
        name,
        33.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (2.0, v, 0.0),
            (2.5, v, 0.0),
            (3.0, v, v / 0.8),
            (4.0, v, v / 0.8),
            (4.5, v, 0.0),
            (5.0, v, -v / 0.8),
            (6.0, v, -v / 0.8),
            (6.5, v, 0.0),
            (13.0, v, 0.0),
            (14.0, v, w),
            (17.5, v, w),
            (18.5, v, 0.0),
            (19.0, v, 0.0),
            (20.0, 0.0, 0.0),
            (20.3, 0.0, 0.0),
            (21.0, -0.3, 0.0),
            (21.8, 0.0, 0.0),
            (22.0, 0.0, 0.0),
            (22.5, 0.0, 0.8),
            (23.96, 0.0, 0.8),
            (24.46, 0.0, 0.0),
            (24.6, 0.0, 0.0),
            (25.6, v, 0.0),
            (29.5, v, 0.0),
            (30.5, 0.0, 0.0),
            (30.8, 0.0, 0.0),
            (31.5, -0.15, 0.0),
            (32.3, 0.0, 0.0),
        ]),
        vec![object(0.14, 9.0), boxed(0.27, 26.5, 5.0, 0.45, 0.15, 0.2)],
    )
    .with_robot(Robot::worn());
    s.stream.corrupt_prob = 0.0003;
    s
}

/// The field robot: left turn in free motion, a straight push at 0.13 m from 4.5 s that goes
/// into a right R = 1.5 m arc while pushing, a stop on the arc, back-off (release), 18 s.
pub(super) fn realistic(name: &'static str) -> Scenario {
    let v = 0.3;
    let w = -v / 1.5;
    Scenario::base(
        name,
        18.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.5, v, 0.0),
            (2.0, v, 0.0),
            (2.4, v, 0.8),
            (2.8, v, 0.8),
            (3.2, v, 0.0),
            (8.5, v, 0.0),
            (9.5, v, w),
            (13.0, v, w),
            (14.0, 0.0, 0.0),
            (14.3, 0.0, 0.0),
            (15.0, -0.1, 0.0),
            (15.8, 0.0, 0.0),
        ]),
        vec![object(0.13, 4.5)],
    )
    .with_robot(Robot::field())
    .lossy()
}

/// A 5 kg box placed at the bumper's centre, pushed straight at 0.15, 0.25 and 0.35 m/s, stop,
/// back off: 20 s. The contact sits at the centre, so the two wheels' external torques are equal
/// (the `calibrate --centred-push` assumption).
pub(super) fn centred_push(name: &'static str, robot: Robot) -> Scenario {
    let centre = 0.5 * robot.nominal.track_width_m;
    let profile = Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, 0.15, 0.0),
        (7.0, 0.15, 0.0),
        (7.5, 0.25, 0.0),
        (11.5, 0.25, 0.0),
        (12.0, 0.35, 0.0),
        (16.0, 0.35, 0.0),
        (17.0, 0.0, 0.0),
        (17.3, 0.0, 0.0),
        (18.0, -0.1, 0.0),
        (18.8, 0.0, 0.0),
    ]);
    Scenario::base(
        name,
        20.0,
        profile,
        vec![boxed(centre, 4.0, 5.0, 0.4, 0.12, 0.25)],
    )
    .with_robot(robot)
    .lossy()
}

pub(super) fn calibration_run(name: &'static str, robot: Robot, turns: bool) -> Scenario {
    let duration_s = if turns { 50.0 } else { 18.0 };
    Scenario::base(name, duration_s, calibration_profile(turns), vec![])
        .with_robot(robot)
        .lossy()
}
