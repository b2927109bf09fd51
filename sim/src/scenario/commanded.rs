//! Commanded scenarios: no script. The robot stands still until commands come (`$CMD1` and
//! `$STOP` lines, [`crate::Simulator::command`]), and its firmware model is the firmware's own
//! speed loop and watchdog ([`crate::speed_loop`]).
//!
//! A commanded scenario's profile only places its boxes: a box with `contact_t_s = s` stands
//! where the bumper would be after `s` metres straight ahead ([`Scenario::commanded`]).
//! [`COMMANDED`] lists the named ones; they run until stopped (`duration_s` is infinite), so
//! they are kept apart from [`super::REGISTRY`], whose scenarios are scored and run to the end.

use super::builders::object;
use super::{ObjectPlan, Profile, Robot, Scenario};

/// The speed of the placement path, m/s: a box whose `contact_t_s` is `s` stands `s` metres
/// ahead of the bumper.
pub const PLACEMENT_SPEED_M_S: f64 = 1.0;

/// One named commanded scenario.
#[derive(Debug, Clone, Copy)]
pub struct CommandedEntry {
    /// Its name, as `--scenario` takes it.
    pub name: &'static str,
    /// What it is for, one line.
    pub about: &'static str,
    /// Builds it; the argument is [`CommandedEntry::name`].
    pub build: fn(&'static str) -> Scenario,
}

/// Every named commanded scenario.
pub const COMMANDED: &[CommandedEntry] = &[
    CommandedEntry {
        name: "commanded",
        about: "no script: the worn robot stands still until commands come; nothing to push",
        build: |n| Scenario::commanded(n, Vec::new()).with_robot(Robot::worn()),
    },
    CommandedEntry {
        name: "commanded_box",
        about:
            "no script: the worn robot stands still until commands come; a 3 kg box 0.5 m ahead, \
                its face's centre line 3 cm left of the bumper's centre",
        build: |n| {
            let mut plan = object(0.1575, 0.5);
            plan.depth_m = 0.12;
            Scenario::commanded(n, vec![plan]).with_robot(Robot::worn())
        },
    },
];

impl Scenario {
    /// A commanded scenario on the ideal robot with `objects` placed along the straight
    /// placement path ahead of the robot (a plan's `contact_t_s` is its distance ahead of the
    /// bumper, m; its `from_left_m` its lateral place). It never ends by itself.
    pub fn commanded(name: &'static str, objects: Vec<ObjectPlan>) -> Self {
        let placement = Profile::new(&[
            (0.0, PLACEMENT_SPEED_M_S, 0.0),
            (1e6, PLACEMENT_SPEED_M_S, 0.0),
        ]);
        let mut s = Self::base(name, f64::INFINITY, placement, objects);
        s.commanded = true;
        s
    }

    /// The commanded scenario called `name`, if there is one.
    pub fn commanded_by_name(name: &str) -> Option<Self> {
        COMMANDED
            .iter()
            .find(|e| e.name == name)
            .map(|e| (e.build)(e.name))
    }
}
