//! The viewer layout (blueprint) and the entity paths it shows.
//!
//! [`paths`] names every entity the logger writes, under one root per robot (`/r1/…`).
//! [`robot_views`] describes the views of one robot as plain data ([`RobotLayout`],
//! [`ViewSpec`]), so the layout can be tested without a viewer; [`blueprint`] turns it into a
//! rerun [`Blueprint`]: torque plots per wheel, the contact plot with its ±1σ band and the
//! truth, force and in-contact state, the commands beside the measured speed with the pusher's
//! progress, the 2D world view (the contact as a point on the bumper with its ±1σ segment and a
//! force arrow; the pusher's path and box estimate, the true box), the text log (firmware lines
//! and the pusher's mode changes), and the status: one tab per service, its rates in one plot
//! and its counters in another. Many robots: one tab each.
//!
//! Three timelines: [`TIMELINE_MBED`] (the MBED clock as the estimator unwrapped it),
//! [`TIMELINE_BRIDGE`] (the bridge's wall clock when the sample came off the serial port) and
//! [`TIMELINE_RX`] (the logger's wall clock when the message arrived).

use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Tabs, TextLogView, TimePanel,
    TimeSeriesView, Vertical,
};

/// The MBED clock timeline (`t_s`, seconds since the first sample the estimator saw: it
/// starts again at 0 when an estimator restarts or joins late).
pub const TIMELINE_MBED: &str = "mbed_time";
/// The bridge's wall clock: `rx_unix_ns` of the `raw` sample each row was estimated from (or
/// of the firmware text line). It survives restarts and lines up several robots. Not in a
/// recording made from a capture file (`cpe-viewer offline`), which has no wall clock.
pub const TIMELINE_BRIDGE: &str = "bridge_time";
/// The host receive-time timeline (wall clock at the logger).
pub const TIMELINE_RX: &str = "rx_time";

/// The services whose status gets a tab of its own (any other service shares one).
pub const STATUS_SERVICES: [&str; 5] = ["bridge", "sim", "estimator", "pusher", "viewer"];

/// Which status plot a status number goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusGroup {
    /// Per-second rates (`…_hz`, `…_per_s`, `rates/…`).
    Rates,
    /// Everything else: counters that only grow, flags, uptime.
    Counters,
}

impl StatusGroup {
    /// The group of a flattened status field name (`rates/samples_hz`, `lost`, …).
    pub fn of(name: &str) -> Self {
        let last = name.rsplit('/').next().unwrap_or(name);
        if name.starts_with("rates/") || last.ends_with("_hz") || last.ends_with("_per_s") {
            Self::Rates
        } else {
            Self::Counters
        }
    }

    /// Path segment.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Rates => "rates",
            Self::Counters => "counters",
        }
    }
}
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
    /// Estimated magnitude of the contact force (the push with its lateral part on a curve), N;
    /// NaN out of contact. The truth's force is a magnitude too.
    pub fn contact_force_magnitude(robot: &str) -> String {
        format!("/{robot}/contact/force_magnitude_n")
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
    /// The ±1σ of the estimated contact along the bumper, LineStrips2D in the body frame.
    pub fn contact_sigma(robot: &str) -> String {
        format!("/{robot}/world/robot/contact_sigma")
    }
    /// The estimated force, Arrows2D in the body frame.
    pub fn force_arrow(robot: &str) -> String {
        format!("/{robot}/world/robot/force")
    }
    /// The true contact point, Points2D in the body frame.
    pub fn truth_point(robot: &str) -> String {
        format!("/{robot}/world/robot/truth_contact")
    }
    /// One status number of a service: `/<robot>/status/<rates|counters>/<service>/<name>`.
    pub fn status(robot: &str, service: &str, group: super::StatusGroup, name: &str) -> String {
        format!("/{robot}/status/{}/{service}/{name}", group.as_str())
    }
    /// The rates or the counters of one service.
    pub fn status_service(robot: &str, group: super::StatusGroup, service: &str) -> String {
        format!("/{robot}/status/{}/{service}", group.as_str())
    }
    /// The rates or the counters of every service.
    pub fn status_group(robot: &str, group: super::StatusGroup) -> String {
        format!("/{robot}/status/{}", group.as_str())
    }
    /// Status root.
    pub fn status_root(robot: &str) -> String {
        format!("/{robot}/status")
    }
    /// Firmware text, TextLog.
    pub fn log(robot: &str) -> String {
        format!("/{robot}/log")
    }
    /// One commander's body twist (`cpe/<robot>/cmd`, by its `source`): Scalars
    /// [v_m_s, omega_rad_s].
    pub fn command(robot: &str, source: &str) -> String {
        format!("/{robot}/command/{source}")
    }
    /// Every commander's twist.
    pub fn command_root(robot: &str) -> String {
        format!("/{robot}/command")
    }
    /// The pusher's state (`cpe/<robot>/push`) outside the world view.
    pub fn push_root(robot: &str) -> String {
        format!("/{robot}/push")
    }
    /// The box's path progress, 0–1, Scalars.
    pub fn push_progress(robot: &str) -> String {
        format!("/{robot}/push/progress")
    }
    /// The box's signed distance from the path, m, Scalars (NaN before a box estimate).
    pub fn push_lateral_error(robot: &str) -> String {
        format!("/{robot}/push/lateral_error_m")
    }
    /// The pusher's mode, a TextLog line per change (with the reason when done or failed).
    pub fn push_mode(robot: &str) -> String {
        format!("/{robot}/push/mode")
    }
    /// The path the box is pushed along, LineStrips2D in world coordinates.
    pub fn push_path(robot: &str) -> String {
        format!("/{robot}/world/push/path")
    }
    /// The pusher's estimate of the box's centre, Points2D in world coordinates.
    pub fn box_estimate(robot: &str) -> String {
        format!("/{robot}/world/push/box_estimate")
    }
    /// Its heading (the face normal), Arrows2D from the centre.
    pub fn box_estimate_heading(robot: &str) -> String {
        format!("/{robot}/world/push/box_estimate_heading")
    }
    /// The box's true centre (`truth.object_pose`), Points2D in world coordinates.
    pub fn truth_box(robot: &str) -> String {
        format!("/{robot}/world/truth_box")
    }
    /// Its true heading (the depth axis), Arrows2D from the centre.
    pub fn truth_box_heading(robot: &str) -> String {
        format!("/{robot}/world/truth_box_heading")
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

/// One robot's status tab: a service and its views (rates, counters).
#[derive(Debug, Clone, PartialEq)]
pub struct StatusPanel {
    /// Tab title.
    pub name: String,
    /// Its views.
    pub views: Vec<ViewSpec>,
}

/// The views of one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLayout {
    /// Left column: torques, contact position, force.
    pub left: Vec<ViewSpec>,
    /// Right column, above the status: the world, the commands and the pusher's progress, and
    /// the text log (firmware, pusher). (The left column's four equal plots are where
    /// tests/browser/check.mjs looks for the contact plot.)
    pub right: Vec<ViewSpec>,
    /// Bottom right: one tab per service.
    pub status: Vec<StatusPanel>,
}

impl RobotLayout {
    /// Every view, in order.
    pub fn views(&self) -> impl Iterator<Item = &ViewSpec> {
        self.left
            .iter()
            .chain(&self.right)
            .chain(self.status.iter().flat_map(|p| &p.views))
    }
}

/// The views of one robot.
pub fn robot_views(robot: &str) -> RobotLayout {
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
                paths::contact_force_magnitude(robot),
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
            TimeSeries,
            format!("{robot}: command, speed and pushing"),
            paths::root(robot),
            vec![
                format!("{}/**", paths::command_root(robot)),
                paths::speed(robot),
                paths::push_progress(robot),
                paths::push_lateral_error(robot),
            ],
        ),
        ViewSpec::new(
            TextLog,
            format!("{robot}: firmware log and pusher mode"),
            paths::root(robot),
            vec![paths::log(robot), paths::push_mode(robot)],
        ),
    ];
    let mut status: Vec<StatusPanel> = STATUS_SERVICES
        .iter()
        .map(|service| StatusPanel {
            name: (*service).to_owned(),
            views: [StatusGroup::Rates, StatusGroup::Counters]
                .iter()
                .map(|g| {
                    ViewSpec::new(
                        TimeSeries,
                        format!("{robot}: {service} {}", g.as_str()),
                        paths::status_service(robot, *g, service),
                        vec!["$origin/**".into()],
                    )
                })
                .collect(),
        })
        .collect();
    // Any other service, rates and counters apart too.
    let others = |g: StatusGroup| {
        let mut c = vec!["$origin/**".to_owned()];
        c.extend(
            STATUS_SERVICES
                .iter()
                .map(|s| format!("- {}/**", paths::status_service(robot, g, s))),
        );
        ViewSpec::new(
            TimeSeries,
            format!("{robot}: other services' {}", g.as_str()),
            paths::status_group(robot, g),
            c,
        )
    };
    status.push(StatusPanel {
        name: "other".to_owned(),
        views: vec![others(StatusGroup::Rates), others(StatusGroup::Counters)],
    });
    RobotLayout {
        left,
        right,
        status,
    }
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
    let layout = robot_views(robot);
    let left = Vertical::new(layout.left.iter().map(to_container));
    let status = Tabs::new(layout.status.iter().map(|p| {
        Vertical::new(p.views.iter().map(to_container))
            .with_name(p.name.clone())
            .into()
    }))
    .with_name(format!("{robot}: status"));
    let right = Vertical::new(
        layout
            .right
            .iter()
            .map(to_container)
            .chain(std::iter::once(status.into())),
    )
    .with_row_shares([3.0, 1.2, 0.8, 1.5]);
    Horizontal::new([left.into(), right.into()])
        .with_name(robot.to_owned())
        .with_column_shares([1.2, 1.0])
        .into()
}

/// The timeline the time panel starts on: the MBED clock for one robot (exact sample spacing),
/// the bridge's wall clock for several (their MBED clocks start at different moments).
pub fn default_timeline(robots: usize) -> &'static str {
    if robots > 1 {
        TIMELINE_BRIDGE
    } else {
        TIMELINE_MBED
    }
}

/// The blueprint for these robots: one tab per robot (a single robot gets no tab bar), with
/// [`default_timeline`] selected. With no robot yet, rerun's automatic layout.
pub fn blueprint(robots: &[String]) -> Blueprint {
    let bp = match robots {
        [] => return Blueprint::auto(),
        [one] => Blueprint::new(robot_container(one)),
        many => Blueprint::new(Tabs::new(many.iter().map(|r| robot_container(r)))),
    };
    bp.with_auto_views(false)
        .with_time_panel(TimePanel::new().with_timeline(default_timeline(robots.len())))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether view `v` shows entity `path` (its `$origin/**` or an explicit path, minus its
    /// `- …/**` exclusions).
    fn view_shows(v: &ViewSpec, path: &str) -> bool {
        let under = |root: &str| path == root || path.starts_with(&format!("{root}/"));
        let excluded = v.contents.iter().any(|c| {
            c.strip_prefix("- ")
                .and_then(|c| c.strip_suffix("/**"))
                .is_some_and(under)
        });
        let included = v.contents.iter().any(|c| {
            c == path
                || (c == "$origin/**" && under(&v.origin))
                || c.strip_suffix("/**")
                    .is_some_and(|root| !c.starts_with("- ") && under(root))
        });
        included && !excluded
    }

    #[test]
    fn robot_layout_has_the_required_views() {
        let layout = robot_views("r1");
        let all: Vec<&ViewSpec> = layout.views().collect();
        let count = |k: ViewKind| all.iter().filter(|v| v.kind == k).count();
        assert_eq!(count(ViewKind::Spatial2D), 1, "one world view");
        assert_eq!(count(ViewKind::TextLog), 1, "one text log");
        assert_eq!(
            layout.left.len(),
            4,
            "four equal plots on the left: tests/browser/check.mjs finds the contact plot there"
        );
        // The pusher's world entities are in the world view, its text in the text log.
        let world = all
            .iter()
            .find(|v| v.kind == ViewKind::Spatial2D)
            .expect("world view");
        for p in [
            paths::push_path("r1"),
            paths::box_estimate("r1"),
            paths::truth_box("r1"),
        ] {
            assert!(view_shows(world, &p), "the world view lacks {p}");
        }
        let text = all
            .iter()
            .find(|v| v.kind == ViewKind::TextLog)
            .expect("text log");
        assert!(view_shows(text, &paths::push_mode("r1")));
        assert!(view_shows(text, &paths::log("r1")));
        assert!(
            count(ViewKind::TimeSeries) >= 4,
            "torque L/R, contact, force"
        );
        let shows = |path: &str| all.iter().any(|v| view_shows(v, path));
        for p in [
            paths::torque("r1", "left"),
            paths::torque("r1", "right"),
            paths::contact_from_left("r1"),
            paths::truth_from_left("r1"),
            paths::contact_force("r1"),
            paths::contact_force_magnitude("r1"),
            paths::contact_state("r1"),
            paths::trajectory("r1"),
            paths::body("r1"),
            paths::contact_point("r1"),
            paths::contact_sigma("r1"),
            paths::force_arrow("r1"),
            paths::log("r1"),
            paths::command("r1", "pusher"),
            paths::command("r1", "teleop"),
            paths::speed("r1"),
            paths::push_progress("r1"),
            paths::push_lateral_error("r1"),
            paths::push_mode("r1"),
            paths::push_path("r1"),
            paths::box_estimate("r1"),
            paths::box_estimate_heading("r1"),
            paths::truth_box("r1"),
            paths::truth_box_heading("r1"),
            paths::status("r1", "viewer", StatusGroup::Counters, "dropped"),
            paths::status("r1", "someone", StatusGroup::Rates, "x_hz"),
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
        assert!(all
            .iter()
            .all(|v| v.contents.iter().all(|c| c.starts_with("$origin")
                || c.starts_with("/r1/")
                || c.starts_with("- /r1/"))));
    }

    #[test]
    fn status_has_a_tab_per_service_with_rates_apart_from_counters() {
        let layout = robot_views("r1");
        let names: Vec<&str> = layout.status.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            ["bridge", "sim", "estimator", "pusher", "viewer", "other"]
        );
        let status_views: Vec<&ViewSpec> = layout.status.iter().flat_map(|p| &p.views).collect();
        // Each status number is in exactly one plot: its service's plot of its group.
        for (service, name) in [
            ("bridge", "rate_hz"),
            ("bridge", "bytes_per_s"),
            ("bridge", "stats/samples"),
            ("estimator", "rates/samples_hz"),
            ("estimator", "samples"),
            ("viewer", "received"),
            ("pusher", "ticks"),
            ("newcomer", "lost"),
            ("newcomer", "speed_hz"),
        ] {
            let group = StatusGroup::of(name);
            let path = paths::status("r1", service, group, name);
            let showing: Vec<&str> = status_views
                .iter()
                .filter(|v| view_shows(v, &path))
                .map(|v| v.name.as_str())
                .collect();
            assert_eq!(showing.len(), 1, "{path} is shown by {showing:?}");
            assert!(
                showing[0].ends_with(group.as_str()),
                "{path} in {}",
                showing[0]
            );
        }
        assert_eq!(StatusGroup::of("rate_hz"), StatusGroup::Rates);
        assert_eq!(StatusGroup::of("rates/pose_hz"), StatusGroup::Rates);
        assert_eq!(StatusGroup::of("bytes_per_s"), StatusGroup::Rates);
        assert_eq!(StatusGroup::of("samples"), StatusGroup::Counters);
        assert_eq!(StatusGroup::of("uptime_s"), StatusGroup::Counters);
    }

    #[test]
    fn blueprint_builds_for_zero_one_and_many_robots() {
        // Building must not panic and must differ by robot count (smoke check of the mapping).
        let _ = blueprint(&[]);
        let one = format!("{:?}", blueprint(&["r1".into()]));
        let two = format!("{:?}", blueprint(&["r1".into(), "r2".into()]));
        assert!(one.contains("r1: world") && one.contains("r1: bridge rates"));
        assert!(two.contains("r2: world") && two.contains("r2: estimator counters"));
        assert_eq!(default_timeline(1), TIMELINE_MBED);
        assert_eq!(default_timeline(3), TIMELINE_BRIDGE);
    }
}
