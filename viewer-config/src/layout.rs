//! The viewer layout (blueprint) and the entity paths it shows.
//!
//! [`paths`] names every entity the logger writes, under one root per robot (`/r1/…`).
//! [`robot_views`] describes the views of one robot as plain data ([`ViewSpec`]), so the layout
//! can be tested without a viewer; [`blueprint`] turns it into a rerun [`Blueprint`]:
//! torque plots per wheel, the contact plot with its ±1σ band and the truth, force and
//! in-contact state, the 2D world view, the firmware text log and the status counters.

use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Tabs, TextLogView, TimePanel,
    TimeSeriesView, Vertical,
};

/// The MBED clock timeline (`t_s`, seconds since the first sample).
pub const TIMELINE_MBED: &str = "mbed_time";
/// The host receive-time timeline (wall clock at the logger).
pub const TIMELINE_RX: &str = "rx_time";
/// Rerun application id of every cpe recording.
pub const APPLICATION_ID: &str = "cpe";

/// Entity paths, all under the robot root `/<robot>`.
pub mod paths {
    /// `/<robot>`.
    pub fn root(robot: &str) -> String {
        format!("/{robot}")
    }
    /// Torques of one wheel (`"left"`/`"right"`): Scalars [command, disturbance, reaction], N·m.
    pub fn torque(robot: &str, wheel: &str) -> String {
        format!("/{robot}/torque/{wheel}")
    }
    /// Estimated contact position from the left wheel: Scalars [estimate, +1σ, −1σ], m.
    pub fn contact_from_left(robot: &str) -> String {
        format!("/{robot}/contact/from_left_m")
    }
    /// Estimated push force, N.
    pub fn contact_force(robot: &str) -> String {
        format!("/{robot}/contact/force_n")
    }
    /// Contact gate state, 0 or 1.
    pub fn contact_state(robot: &str) -> String {
        format!("/{robot}/contact/in_contact")
    }
    /// True contact position from the left wheel, m (only when `truth` is published).
    pub fn truth_from_left(robot: &str) -> String {
        format!("/{robot}/truth/from_left_m")
    }
    /// True push force, N.
    pub fn truth_force(robot: &str) -> String {
        format!("/{robot}/truth/force_n")
    }
    /// Speed and yaw rate: Scalars [v_m_s, omega_rad_s].
    pub fn speed(robot: &str) -> String {
        format!("/{robot}/pose/speed")
    }
    /// The 2D world (origin of the world view).
    pub fn world(robot: &str) -> String {
        format!("/{robot}/world")
    }
    /// Dead-reckoned trajectory, LineStrips2D in world coordinates.
    pub fn trajectory(robot: &str) -> String {
        format!("/{robot}/world/trajectory")
    }
    /// True trajectory, LineStrips2D.
    pub fn truth_trajectory(robot: &str) -> String {
        format!("/{robot}/world/truth_trajectory")
    }
    /// The robot's body frame: Transform3D (x, y, heading about z).
    pub fn robot_frame(robot: &str) -> String {
        format!("/{robot}/world/robot")
    }
    /// The body outline, Boxes2D in the body frame.
    pub fn body(robot: &str) -> String {
        format!("/{robot}/world/robot/body")
    }
    /// The bumper contact line, LineStrips2D in the body frame.
    pub fn bumper(robot: &str) -> String {
        format!("/{robot}/world/robot/bumper")
    }
    /// The estimated contact point, Points2D in the body frame.
    pub fn contact_point(robot: &str) -> String {
        format!("/{robot}/world/robot/contact")
    }
    /// The estimated force, Arrows2D in the body frame.
    pub fn force_arrow(robot: &str) -> String {
        format!("/{robot}/world/robot/force")
    }
    /// The true contact point, Points2D in the body frame.
    pub fn truth_point(robot: &str) -> String {
        format!("/{robot}/world/robot/truth_contact")
    }
    /// Status counters of one service: `/<robot>/status/<service>/<counter>`.
    pub fn status(robot: &str, service: &str, counter: &str) -> String {
        format!("/{robot}/status/{service}/{counter}")
    }
    /// Status root.
    pub fn status_root(robot: &str) -> String {
        format!("/{robot}/status")
    }
    /// Firmware text, TextLog.
    pub fn log(robot: &str) -> String {
        format!("/{robot}/log")
    }
}

/// Kind of a view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewKind {
    /// Time series plot.
    TimeSeries,
    /// 2D spatial view.
    Spatial2D,
    /// Text log.
    TextLog,
}

/// One view: what it is, its title, its space origin and its contents queries.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSpec {
    /// Kind.
    pub kind: ViewKind,
    /// Title.
    pub name: String,
    /// Space origin.
    pub origin: String,
    /// Entity path queries (`+ path`, `$origin/**`, …).
    pub contents: Vec<String>,
}

impl ViewSpec {
    fn new(kind: ViewKind, name: impl Into<String>, origin: String, contents: Vec<String>) -> Self {
        Self {
            kind,
            name: name.into(),
            origin,
            contents,
        }
    }
}

/// The views of one robot, left column first then right column.
pub fn robot_views(robot: &str) -> (Vec<ViewSpec>, Vec<ViewSpec>) {
    use ViewKind::*;
    let left = vec![
        ViewSpec::new(
            TimeSeries,
            format!("{robot}: left wheel torque (N·m)"),
            paths::torque(robot, "left"),
            vec!["$origin/**".into()],
        ),
        ViewSpec::new(
            TimeSeries,
            format!("{robot}: right wheel torque (N·m)"),
            paths::torque(robot, "right"),
            vec!["$origin/**".into()],
        ),
        ViewSpec::new(
            TimeSeries,
            format!("{robot}: contact position from left (m)"),
            paths::root(robot),
            vec![
                paths::contact_from_left(robot),
                paths::truth_from_left(robot),
            ],
        ),
        ViewSpec::new(
            TimeSeries,
            format!("{robot}: force (N) and in-contact"),
            paths::root(robot),
            vec![
                paths::contact_force(robot),
                paths::truth_force(robot),
                paths::contact_state(robot),
            ],
        ),
    ];
    let right = vec![
        ViewSpec::new(
            Spatial2D,
            format!("{robot}: world (m)"),
            paths::world(robot),
            vec!["$origin/**".into()],
        ),
        ViewSpec::new(
            TextLog,
            format!("{robot}: firmware log"),
            paths::log(robot),
            vec!["$origin/**".into()],
        ),
        ViewSpec::new(
            TimeSeries,
            format!("{robot}: status counters"),
            paths::status_root(robot),
            vec!["$origin/**".into()],
        ),
    ];
    (left, right)
}

fn to_container(v: &ViewSpec) -> ContainerLike {
    let contents = v.contents.clone();
    match v.kind {
        ViewKind::TimeSeries => TimeSeriesView::new(v.name.clone())
            .with_origin(v.origin.as_str())
            .with_contents(contents)
            .into(),
        ViewKind::Spatial2D => Spatial2DView::new(v.name.clone())
            .with_origin(v.origin.as_str())
            .with_contents(contents)
            .into(),
        ViewKind::TextLog => TextLogView::new(v.name.clone())
            .with_origin(v.origin.as_str())
            .with_contents(contents)
            .into(),
    }
}

fn robot_container(robot: &str) -> ContainerLike {
    let (left, right) = robot_views(robot);
    let left = Vertical::new(left.iter().map(to_container));
    let right = Vertical::new(right.iter().map(to_container)).with_row_shares([3.0, 1.0, 1.0]);
    Horizontal::new([left.into(), right.into()])
        .with_name(robot.to_owned())
        .with_column_shares([1.2, 1.0])
        .into()
}

/// The blueprint for these robots: one tab per robot (a single robot gets no tab bar), with the
/// MBED timeline selected. With no robot yet, rerun's automatic layout.
pub fn blueprint(robots: &[String]) -> Blueprint {
    let bp = match robots {
        [] => return Blueprint::auto(),
        [one] => Blueprint::new(robot_container(one)),
        many => Blueprint::new(Tabs::new(many.iter().map(|r| robot_container(r)))),
    };
    bp.with_auto_views(false)
        .with_time_panel(TimePanel::new().with_timeline(TIMELINE_MBED))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_layout_has_the_required_views() {
        let (left, right) = robot_views("r1");
        let all: Vec<&ViewSpec> = left.iter().chain(&right).collect();
        let count = |k: ViewKind| all.iter().filter(|v| v.kind == k).count();
        assert_eq!(count(ViewKind::Spatial2D), 1, "one world view");
        assert_eq!(count(ViewKind::TextLog), 1, "one firmware log");
        assert!(
            count(ViewKind::TimeSeries) >= 4,
            "torque L/R, contact, force"
        );

        let shows = |path: &str| {
            all.iter().any(|v| {
                v.contents
                    .iter()
                    .any(|c| c == path || (c == "$origin/**" && path.starts_with(&v.origin)))
            })
        };
        for p in [
            paths::torque("r1", "left"),
            paths::torque("r1", "right"),
            paths::contact_from_left("r1"),
            paths::truth_from_left("r1"),
            paths::contact_force("r1"),
            paths::contact_state("r1"),
            paths::trajectory("r1"),
            paths::body("r1"),
            paths::contact_point("r1"),
            paths::force_arrow("r1"),
            paths::log("r1"),
            paths::status("r1", "viewer", "dropped"),
        ] {
            assert!(shows(&p), "no view shows {p}");
        }
        // The contact plot holds the estimate and the truth side by side.
        let contact = all
            .iter()
            .find(|v| v.name.contains("contact position"))
            .expect("contact plot");
        assert_eq!(contact.kind, ViewKind::TimeSeries);
        assert!(contact.contents.contains(&paths::truth_from_left("r1")));
        // Every view of a robot stays inside its root: no cross-robot leakage.
        assert!(all.iter().all(|v| v.origin.starts_with("/r1")));
        assert!(all.iter().all(|v| v
            .contents
            .iter()
            .all(|c| c.starts_with("$origin") || c.starts_with("/r1/"))));
    }

    #[test]
    fn blueprint_builds_for_zero_one_and_many_robots() {
        // Building must not panic and must differ by robot count (smoke check of the mapping).
        let _ = blueprint(&[]);
        let one = format!("{:?}", blueprint(&["r1".into()]));
        let two = format!("{:?}", blueprint(&["r1".into(), "r2".into()]));
        assert!(one.contains("r1: world"));
        assert!(!one.contains("Tabs"));
        assert!(two.contains("r2: world") && two.contains("Tabs"));
    }
}
