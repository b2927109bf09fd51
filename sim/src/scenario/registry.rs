//! The registry: every named scenario once ([`REGISTRY`], one [`ScenarioEntry`] each, with its
//! set, kind, robot, calibration run and builder), the lookups on it ([`Scenario::by_name`],
//! [`Scenario::entry`], [`Scenario::centred_push_of`]) and the seeds of each set.

use std::ops::RangeInclusive;

use super::builders::*;
use super::{ObjectPlan, Robot, Scenario, ScenarioKind, ScenarioSet};

/// Seeds for tuning (noise, jitter, losses and floor fields are drawn from the seed).
pub const TUNING_SEEDS: RangeInclusive<u64> = 1..=99;
/// Seeds the accuracy benchmark scores the validation scenarios with; nobody tunes on them.
pub const VALIDATION_SEEDS: [u64; 3] = [101, 102, 103];

/// One registered scenario.
#[derive(Debug, Clone, Copy)]
pub struct ScenarioEntry {
    /// Its name, as `--scenario` takes it.
    pub name: &'static str,
    /// What it is for, one line (`cpe-bridge sim --list` prints it).
    pub about: &'static str,
    /// Who may use it for what.
    pub set: ScenarioSet,
    /// What it exercises.
    pub kind: ScenarioKind,
    /// Its robot ([`Robot::name`]).
    pub robot: &'static str,
    /// The calibration run of the same true robot (`None` for calibration runs themselves and
    /// for runs without a contact).
    pub calibration: Option<&'static str>,
    /// Builds it; the argument is [`ScenarioEntry::name`].
    pub build: fn(&'static str) -> Scenario,
}

use ScenarioKind as K;
use ScenarioSet::{Calibration, Tuning, Validation};

/// Every scenario, in a stable order: the one list of names.
pub const REGISTRY: &[ScenarioEntry] = &[
    // ---- Tuning: the original scenarios (their purposes kept) and siblings of the validation ones.
    ScenarioEntry {
        name: "straight_center",
        about: "control: the ideal robot pushes a 3 kg box straight at the bumper centre (from_left 0.1875 m)",
        set: Tuning,
        kind: K::Straight,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: |n| straight(n, 0.1875).with_robot(Robot::ideal()),
    },
    ScenarioEntry {
        name: "straight_left",
        about: "straight push near the left wheel (from_left 0.08 m), worn robot",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| straight(n, 0.08).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "straight_right",
        about: "straight push near the right wheel (from_left 0.30 m), worn robot",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| straight(n, 0.30).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "straight_paper",
        about: "control: the paper's loaded case, from_left 0.215 m (0.16 m from the right wheel), ideal robot",
        set: Tuning,
        kind: K::Straight,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: |n| straight(n, 0.215).with_robot(Robot::ideal()),
    },
    ScenarioEntry {
        name: "heavy",
        about: "a 12 kg box (half-depth 0.2 m) on mu 0.5 (59 N) at 0.15 m, 0.25 m/s, worn robot",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: heavy,
    },
    ScenarioEntry {
        name: "arc_1m",
        about: "control: the ideal robot pushes a shallow box (half-depth 0.05 m) on a left arc of radius 1 m at 0.16 m",
        set: Tuning,
        kind: K::Arc,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: |n| {
            let b = ObjectPlan {
                depth_m: 0.05,
                ..object(0.16, 5.0)
            };
            arc(n, 0.25, 1.0, b).with_robot(Robot::ideal())
        },
    },
    ScenarioEntry {
        name: "arc_2m",
        about: "push on a right arc of radius 2 m at 0.24 m, box half-depth 0.15 m, worn robot",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            let b = ObjectPlan {
                depth_m: 0.15,
                ..object(0.24, 5.0)
            };
            arc(n, 0.25, -2.0, b).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "arc_1m5_box15",
        about: "a 5 kg box (half-depth 0.15 m, mu 0.3) on a left arc of radius 1.5 m at 0.12 m, worn robot",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.25, 1.5, boxed(0.12, 5.0, 5.0, 0.3, 0.15, 0.2)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "arc_2m5_box30",
        about: "a deep box (half-depth 0.3 m, 0.3 m wide) on a right arc of radius 2.5 m at 0.25 m, worn robot",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.3, -2.5, boxed(0.25, 5.0, 3.0, 0.4, 0.3, 0.3)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "arc_1m8_box28",
        about: "a deep 4.5 kg box (half-depth 0.28 m, 0.3 m wide, mu 0.35) met left of centre on a right arc of radius 1.8 m at 0.14 m, worn robot, a lossy link",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            arc(n, 0.22, -1.8, boxed(0.14, 5.0, 4.5, 0.35, 0.28, 0.3))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "arc_1m8_box30_fast",
        about: "a deep 3 kg box (half-depth 0.3 m, 0.3 m wide, mu 0.4) met at 0.12 m on a right arc of radius 1.8 m at 0.28 m/s, worn robot: its loaded corner near the bumper's friction limit",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.28, -1.8, boxed(0.12, 5.0, 3.0, 0.4, 0.3, 0.3)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "arc_1m4_box10",
        about: "a 3.5 kg box (half-depth 0.1 m, 0.22 m wide) on a left arc of radius 1.4 m at 0.22 m, 0.22 m/s, worn robot, a lossy link",
        set: Tuning,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            arc(n, 0.22, 1.4, boxed(0.22, 5.0, 3.5, 0.4, 0.1, 0.22))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "s_curve",
        about: "push through a left then right R 1.5 m S-curve at 0.20 m, box half-depth 0.1 m, worn robot",
        set: Tuning,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| s_curve(n, 0.25, 1.5, object(0.2, 3.5)).with_robot(Robot::worn()),
    },
    ScenarioEntry {
        name: "s_curve_2m_box20",
        about: "an R 2 m S-curve with a box of half-depth 0.2 m (0.24 m wide, 4 kg) at 0.14 m, worn robot",
        set: Tuning,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            s_curve(n, 0.3, 2.0, boxed(0.14, 3.5, 4.0, 0.4, 0.2, 0.24)).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "slide_1m",
        about: "a box (half-depth 0.13 m) on a right R 1 m arc slides along a plastic bumper (mu 0.25) at about 20 mm/s towards the left wheel",
        set: Tuning,
        kind: K::Slide,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| slide(n, -1.0, boxed(0.27, 5.0, 3.0, 0.4, 0.13, 0.2)),
    },
    ScenarioEntry {
        name: "tilted_box",
        about: "a box turned 20 degrees touches with a corner, turns flush and slides along the bumper (Mason), then is pushed straight",
        set: Tuning,
        kind: K::Turning,
        robot: "worn",
        calibration: Some("calibration"),
        build: tilted_box,
    },
    ScenarioEntry {
        name: "free_motion",
        about: "control: no object, ideal robot: hard accelerations, turns, spinning in place, reversing",
        set: Tuning,
        kind: K::FreeMotion,
        robot: "ideal",
        calibration: None,
        build: free_motion,
    },
    ScenarioEntry {
        name: "two_objects",
        about: "a box at 0.10 m lifted away at 8 s, then a 4 kg box at 0.28 m from 11 s, worn robot",
        set: Tuning,
        kind: K::Mixed,
        robot: "worn",
        calibration: Some("calibration"),
        build: two_objects,
    },
    ScenarioEntry {
        name: "coarse_encoder",
        about: "control: 1024 counts/rev and 30 mA current noise (the config says so), push at 0.25 m",
        set: Tuning,
        kind: K::Straight,
        robot: "coarse",
        calibration: Some("coarse_calibration"),
        build: coarse_encoder,
    },
    ScenarioEntry {
        name: "mismatch",
        about: "the worn robot (friction and inertias 15-30 % off its config): S-wiggle, then a push at 0.12 m",
        set: Tuning,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: mismatch,
    },
    ScenarioEntry {
        name: "wrap",
        about: "control: seq, t_us and both encoders wrap mid-push, push at 0.22 m, ideal robot",
        set: Tuning,
        kind: K::Straight,
        robot: "ideal",
        calibration: Some("ideal_calibration"),
        build: wrap,
    },
    ScenarioEntry {
        name: "demo",
        about: "33 s: S-turns, a push at 0.14 m into an R 1.5 m arc, a spin, a 5 kg push at 0.27 m, worn robot",
        set: Tuning,
        kind: K::Mixed,
        robot: "worn",
        calibration: Some("calibration"),
        build: demo,
    },
    ScenarioEntry {
        name: "realistic",
        about: "the field robot (every knob on): a left turn, a push at 0.13 m into a right R 1.5 m arc",
        set: Tuning,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: realistic,
    },
    ScenarioEntry {
        name: "field_arc_tuning",
        about: "the field robot meets a box (half-depth 0.1 m, 3.5 kg) on a right arc of radius 1.7 m at 0.16 m: the contact begins on the arc",
        set: Tuning,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            arc(n, 0.25, -1.7, boxed(0.16, 5.0, 3.5, 0.4, 0.1, 0.24))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_left_arc_tuning",
        about: "the field robot meets a box (half-depth 0.15 m, 3.2 kg) on a left arc of radius 1.5 m at 0.19 m: the contact begins on the arc",
        set: Tuning,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            arc(n, 0.25, 1.5, boxed(0.19, 5.0, 3.2, 0.4, 0.15, 0.22))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_straight_tuning",
        about: "the field robot pushes a 3 kg box (half-depth 0.08 m) straight at 0.27 m, 0.25 m/s",
        set: Tuning,
        kind: K::FieldStraight,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            straight_with(n, 0.25, 12.0, boxed(0.27, 4.0, 3.0, 0.4, 0.08, 0.2))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "kt_push_tuning",
        about: "torque constants +4.5 % / -3.5 %: a 3 kg box pushed straight at 0.24 m",
        set: Tuning,
        kind: K::TorqueConstant,
        robot: "kt",
        calibration: Some("kt_calibration"),
        build: |n| straight_with(n, 0.25, 12.0, object(0.24, 4.0)).with_robot(Robot::kt()),
    },
    // ---- Validation (held out until docs/decisions/0002): scored by the accuracy benchmark, never
    // tuned on.
    ScenarioEntry {
        name: "push_left_light",
        about: "validation: a 2 kg box (mu 0.5, half-depth 0.08 m) pushed straight at 0.06 m, 0.25 m/s, worn robot",
        set: Validation,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            straight_with(n, 0.25, 12.5, boxed(0.06, 4.5, 2.0, 0.5, 0.08, 0.16))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "push_right_6kg",
        about: "validation: a 6 kg box (mu 0.35, half-depth 0.2 m) pushed straight at 0.32 m, 0.3 m/s, worn robot",
        set: Validation,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            straight_with(n, 0.3, 12.0, boxed(0.32, 4.0, 6.0, 0.35, 0.2, 0.24))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "push_offcentre_fast",
        about: "validation: a 4 kg box (mu 0.45, half-depth 0.15 m) pushed straight at 0.245 m, 0.4 m/s, worn robot",
        set: Validation,
        kind: K::Straight,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            straight_with(n, 0.4, 11.0, boxed(0.245, 4.0, 4.0, 0.45, 0.15, 0.2))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "arc_1m2_box10",
        about: "validation: a 3 kg box (half-depth 0.1 m) on a left arc of radius 1.2 m at 0.20 m, worn robot",
        set: Validation,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| arc(n, 0.25, 1.2, object(0.20, 5.0)).with_robot(Robot::worn()).lossy(),
    },
    ScenarioEntry {
        name: "arc_2m_box30",
        about: "validation: a deep 4 kg box (half-depth 0.3 m, 0.3 m wide, mu 0.35) on a right arc of radius 2 m at 0.16 m, worn robot",
        set: Validation,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            arc(n, 0.25, -2.0, boxed(0.16, 5.0, 4.0, 0.35, 0.3, 0.3))
                .with_robot(Robot::worn())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "arc_3m_box20_wrap",
        about: "validation: a box (half-depth 0.2 m) on a left arc of radius 3 m at 0.24 m while seq, t_us and both encoders wrap, worn robot",
        set: Validation,
        kind: K::Arc,
        robot: "worn",
        calibration: Some("calibration"),
        build: arc_3m_wrap,
    },
    ScenarioEntry {
        name: "s_curve_1m8_box25",
        about: "validation: an R 1.8 m S-curve with a 3.5 kg box of half-depth 0.25 m (0.3 m wide) at 0.17 m, worn robot",
        set: Validation,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            s_curve(n, 0.25, 1.8, boxed(0.17, 3.5, 3.5, 0.4, 0.25, 0.3)).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "s_curve_1m2_box05",
        about: "validation: an R 1.2 m S-curve with a shallow 2.5 kg box (half-depth 0.05 m) at 0.23 m, worn robot",
        set: Validation,
        kind: K::SCurve,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| {
            s_curve(n, 0.25, 1.2, boxed(0.23, 3.5, 2.5, 0.4, 0.05, 0.2)).with_robot(Robot::worn())
        },
    },
    ScenarioEntry {
        name: "slide_1m2",
        about: "validation: a box (half-depth 0.2 m) on a left R 1.2 m arc slides along a plastic bumper (mu 0.25) at about 20 mm/s towards the right wheel",
        set: Validation,
        kind: K::Slide,
        robot: "worn",
        calibration: Some("calibration"),
        build: |n| slide(n, 1.2, boxed(0.10, 5.0, 3.0, 0.4, 0.2, 0.2)),
    },
    ScenarioEntry {
        name: "kt_push",
        about: "validation: torque constants +4.5 % / -3.5 %: a 5 kg box pushed straight at 0.16 m, 0.3 m/s",
        set: Validation,
        kind: K::TorqueConstant,
        robot: "kt",
        calibration: Some("kt_calibration"),
        build: |n| {
            straight_with(n, 0.3, 12.0, boxed(0.16, 4.0, 5.0, 0.4, 0.12, 0.2))
                .with_robot(Robot::kt())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_straight",
        about: "validation: the field robot pushes a 4 kg box (half-depth 0.12 m) straight at 0.12 m, 0.3 m/s",
        set: Validation,
        kind: K::FieldStraight,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            straight_with(n, 0.3, 12.0, boxed(0.12, 4.0, 4.0, 0.4, 0.12, 0.2))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "field_curve",
        about: "validation: the field robot pushes a box (half-depth 0.12 m) on a left arc of radius 1.3 m at 0.22 m",
        set: Validation,
        kind: K::FieldCurve,
        robot: "field",
        calibration: Some("field_calibration"),
        build: |n| {
            arc(n, 0.25, 1.3, boxed(0.22, 5.0, 3.0, 0.4, 0.12, 0.2))
                .with_robot(Robot::field())
                .lossy()
        },
    },
    ScenarioEntry {
        name: "free_roam",
        about: "validation: no object, worn robot: sprints, stops, turns and spins unlike free_motion's",
        set: Validation,
        kind: K::FreeMotion,
        robot: "worn",
        calibration: None,
        build: free_roam,
    },
    // ---- Calibration runs: free motion of each robot that pushes.
    ScenarioEntry {
        name: "calibration",
        about: "calibration run of the worn robot: speeds both ways, accelerations, turns in place both ways, arcs",
        set: Calibration,
        kind: K::Calibration,
        robot: "worn",
        calibration: None,
        build: |n| calibration_run(n, Robot::worn(), true),
    },
    ScenarioEntry {
        name: "calibration_straight",
        about: "the worn robot driving straight only (speeds both ways, accelerations): it must not excite the yaw inertia",
        set: Calibration,
        kind: K::Calibration,
        robot: "worn",
        calibration: None,
        build: |n| calibration_run(n, Robot::worn(), false),
    },
    ScenarioEntry {
        name: "field_calibration",
        about: "calibration run of the field robot (the same true robot and knobs as field_*)",
        set: Calibration,
        kind: K::Calibration,
        robot: "field",
        calibration: None,
        build: |n| calibration_run(n, Robot::field(), true),
    },
    ScenarioEntry {
        name: "kt_calibration",
        about: "calibration run of the robot with torque constants +4.5 % / -3.5 %",
        set: Calibration,
        kind: K::Calibration,
        robot: "kt",
        calibration: None,
        build: |n| calibration_run(n, Robot::kt(), true),
    },
    ScenarioEntry {
        name: "ideal_calibration",
        about: "calibration run of the ideal robot (truth = config): what calibrate must leave alone",
        set: Calibration,
        kind: K::Calibration,
        robot: "ideal",
        calibration: None,
        build: |n| calibration_run(n, Robot::ideal(), true),
    },
    ScenarioEntry {
        name: "coarse_calibration",
        about: "calibration run of the ideal robot with 1024-count encoders and 30 mA current noise",
        set: Calibration,
        kind: K::Calibration,
        robot: "coarse",
        calibration: None,
        build: |n| {
            let mut s = calibration_run(n, Robot::coarse(), true);
            s.stream.current_noise_ma = 30.0;
            s
        },
    },
    // ---- Centred pushes: each calibration run's robot pushing a box placed at the bumper's
    // centre, straight (`<calibration run>_push`, see `Scenario::centred_push_of`).
    ScenarioEntry {
        name: "calibration_push",
        about: "the worn robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "worn",
        calibration: None,
        build: |n| centred_push(n, Robot::worn()),
    },
    ScenarioEntry {
        name: "field_calibration_push",
        about: "the field robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "field",
        calibration: None,
        build: |n| centred_push(n, Robot::field()),
    },
    ScenarioEntry {
        name: "kt_calibration_push",
        about: "the torque-constant robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "kt",
        calibration: None,
        build: |n| centred_push(n, Robot::kt()),
    },
    ScenarioEntry {
        name: "ideal_calibration_push",
        about: "the ideal robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "ideal",
        calibration: None,
        build: |n| centred_push(n, Robot::ideal()),
    },
    ScenarioEntry {
        name: "coarse_calibration_push",
        about: "the coarse-encoder robot pushes a 5 kg box placed at the bumper's centre straight, at two speeds",
        set: Calibration,
        kind: K::CentredPush,
        robot: "coarse",
        calibration: None,
        build: |n| {
            let mut s = centred_push(n, Robot::coarse());
            s.stream.current_noise_ma = 30.0;
            s
        },
    },
];

impl Scenario {
    /// The centred push of the robot of calibration run `calibration` (`<calibration>_push`), if
    /// it has one.
    pub fn centred_push_of(calibration: &str) -> Option<&'static ScenarioEntry> {
        let name = format!("{calibration}_push");
        REGISTRY
            .iter()
            .find(|e| e.name == name && e.kind == ScenarioKind::CentredPush)
    }

    /// The scenario called `name`, if there is one: in [`REGISTRY`], or a commanded one
    /// ([`super::COMMANDED`]).
    pub fn by_name(name: &str) -> Option<Self> {
        Self::entry(name)
            .map(|e| (e.build)(e.name))
            .or_else(|| Self::commanded_by_name(name))
    }

    /// The registry entry called `name`.
    pub fn entry(name: &str) -> Option<&'static ScenarioEntry> {
        REGISTRY.iter().find(|e| e.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_builds_and_starts_from_rest() {
        let mut names = std::collections::BTreeSet::new();
        for entry in REGISTRY {
            let name = entry.name;
            assert!(names.insert(name), "{name} is registered twice");
            assert!(!entry.about.is_empty(), "{name} says what it is for");
            let s = Scenario::by_name(name).expect(name);
            assert_eq!(s.name, name);
            assert_eq!(s.robot, entry.robot, "{name}: the entry names its robot");
            assert_eq!(
                s.profile.at(0.0),
                (0.0, 0.0, 0.0, 0.0),
                "{name} starts at rest"
            );
            assert!(s.duration_s >= 8.0 && s.duration_s <= 50.0, "{name} length");
            for o in &s.objects {
                assert!(
                    o.contact_t_s >= 3.0,
                    "{name}: free motion before the first contact"
                );
                assert!(o.from_left_m > 0.0 && o.from_left_m < s.truth.track_width_m);
                assert!(
                    (0.05..=0.3).contains(&o.depth_m),
                    "{name}: box half-depth {}",
                    o.depth_m
                );
            }
            assert!(s.realism.current_read_age_s <= 0.001);
        }
        assert!(Scenario::by_name("nope").is_none());
    }

    #[test]
    fn every_pushing_robot_has_a_calibration_run_of_the_same_true_robot() {
        for entry in REGISTRY {
            let s = Scenario::by_name(entry.name).expect("builds");
            match entry.set {
                ScenarioSet::Calibration if entry.kind == ScenarioKind::CentredPush => {
                    assert_eq!(s.objects.len(), 1, "{}: one box", entry.name);
                    let centre = 0.5 * s.truth.track_width_m;
                    assert!((s.objects[0].from_left_m - centre).abs() < 1e-12);
                    assert!(entry.calibration.is_none());
                    let free = entry.name.strip_suffix("_push").expect("named <run>_push");
                    let c = Scenario::by_name(free).expect("its free-motion run");
                    assert_eq!(
                        Scenario::centred_push_of(free).map(|e| e.name),
                        Some(entry.name)
                    );
                    assert_eq!(c.truth, s.truth, "{}: same true robot", entry.name);
                    assert_eq!(c.realism, s.realism, "{}: same knobs", entry.name);
                }
                ScenarioSet::Calibration => {
                    assert!(s.objects.is_empty(), "{}: free motion", entry.name);
                    assert!(entry.calibration.is_none());
                }
                _ if s.objects.is_empty() => {}
                _ => {
                    let cal = entry.calibration.expect("a calibration run");
                    let c = Scenario::by_name(cal).expect("the calibration run exists");
                    assert_eq!(
                        Scenario::entry(cal).map(|e| e.set),
                        Some(ScenarioSet::Calibration),
                        "{cal}"
                    );
                    assert_eq!(c.robot, s.robot, "{}: {cal}", entry.name);
                    assert_eq!(c.truth, s.truth, "{}: same true robot", entry.name);
                    assert_eq!(c.nominal, s.nominal, "{}: same config", entry.name);
                    assert_eq!(c.realism, s.realism, "{}: same knobs", entry.name);
                }
            }
        }
    }

    #[test]
    fn every_validation_scenario_has_a_tuning_sibling_with_other_geometry() {
        let held: Vec<_> = REGISTRY
            .iter()
            .filter(|e| e.set == ScenarioSet::Validation)
            .collect();
        assert!(held.len() >= 10, "{} validation", held.len());
        for h in held {
            let hs = Scenario::by_name(h.name).expect("builds");
            let siblings: Vec<_> = REGISTRY
                .iter()
                .filter(|e| e.set == ScenarioSet::Tuning && e.kind == h.kind)
                .collect();
            assert!(!siblings.is_empty(), "{}: no tuning sibling", h.name);
            for t in siblings {
                let ts = Scenario::by_name(t.name).expect("builds");
                assert!(
                    ts.objects != hs.objects || ts.profile != hs.profile,
                    "{} and {} are the same geometry",
                    h.name,
                    t.name
                );
            }
        }
    }

    #[test]
    fn most_scenarios_are_mismatched_and_the_controls_are_ideal() {
        let ideal: Vec<_> = REGISTRY
            .iter()
            .filter(|e| e.set != ScenarioSet::Calibration)
            .filter(|e| Scenario::by_name(e.name).is_some_and(|s| s.truth == s.nominal))
            .map(|e| e.name)
            .collect();
        let total = REGISTRY
            .iter()
            .filter(|e| e.set != ScenarioSet::Calibration)
            .count();
        assert!(
            ideal.len() * 4 < total,
            "{} of {total} ideal: {ideal:?}",
            ideal.len()
        );
        for name in ideal {
            let e = Scenario::entry(name).expect("entry");
            assert!(e.about.starts_with("control"), "{name} is a control");
            assert_eq!(e.set, ScenarioSet::Tuning, "{name}: controls are tuning");
        }
    }
}
