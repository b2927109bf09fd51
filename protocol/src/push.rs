//! The pushing task: the path a box is to follow ([`PathMsg`], what `cpe-pusher run --path FILE`
//! reads and `cpe/<robot>/path` carries) and the pusher's state ([`PushMsg`], on
//! `cpe/<robot>/push`). See docs/interface.md §5.
//!
//! A path is the path of the **box's centre**, in the world frame of the estimator's pose (x, y of
//! the axle midpoint, heading counter-clockwise from world X; the robot starts at the origin,
//! heading along X). It is either a start pose and a list of segments, straight lines and
//! circular arcs, each starting where the last one ends and tangent to it:
//!
//! ```json
//! {
//!   "start": {"x_m": 0.55, "y_m": 0.0, "heading_rad": 0.0},
//!   "segments": [
//!     {"line": {"length_m": 0.3}},
//!     {"arc": {"radius_m": 1.5, "angle_rad": 1.5708}},
//!     {"line": {"length_m": 0.3}}
//!   ],
//!   "speed_m_s": 0.25
//! }
//! ```
//!
//! or a polyline of points (its corners are followed as the pusher can: a box cannot turn on the
//! spot):
//!
//! ```json
//! {"points_m": [[0.55, 0.0], [2.05, 0.0], [2.05, 1.5]]}
//! ```
//!
//! An arc's `angle_rad` is signed: positive turns left (counter-clockwise), negative right; its
//! `radius_m` is positive. `speed_m_s` (optional) is the pushing speed; the pusher's own default
//! holds where it is absent, and `[limits]` caps it either way. The box is expected near the
//! path's start: the pusher approaches along the path's first tangent, extended backwards.

use serde::{Deserialize, Serialize};

/// The most segments or points a path may have.
pub const MAX_PATH_ELEMENTS: usize = 10_000;

/// A path for the box's centre: `start` + `segments`, or `points_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathMsg {
    /// Where the first segment starts, and its direction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<PathStart>,
    /// Lines and arcs, in order (with `start`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<PathSegment>,
    /// A polyline, world (x, y) in m (instead of `start` + `segments`); at least two points.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub points_m: Vec<[f64; 2]>,
    /// Pushing speed, m/s (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_m_s: Option<f64>,
}

/// The start pose of a segment path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathStart {
    /// World X, m.
    pub x_m: f64,
    /// World Y, m.
    pub y_m: f64,
    /// Direction of the first segment, rad, counter-clockwise from world X.
    pub heading_rad: f64,
}

/// One piece of a segment path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PathSegment {
    /// A straight line along the current direction.
    Line {
        /// Its length, m (> 0).
        length_m: f64,
    },
    /// A circular arc tangent to the current direction.
    Arc {
        /// Its radius, m (> 0).
        radius_m: f64,
        /// The turn, rad: positive left (counter-clockwise), negative right; 0 < |angle| ≤ 2π.
        angle_rad: f64,
    },
}

/// Why a [`PathMsg`] is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// Neither or both of the two forms.
    #[error("a path is either `start` with `segments` or `points_m`, not {0}")]
    Form(&'static str),
    /// Too many elements.
    #[error("a path has at most {MAX_PATH_ELEMENTS} segments or points, this one {0}")]
    TooLong(usize),
    /// A number that is not finite or out of its range.
    #[error("{field}: {problem}")]
    Value {
        /// Which field, e.g. `segments[2].radius_m`.
        field: String,
        /// What is wrong.
        problem: String,
    },
}

impl PathMsg {
    /// A segment path from `start`.
    pub fn segments(start: PathStart, segments: Vec<PathSegment>) -> Self {
        Self {
            start: Some(start),
            segments,
            points_m: Vec::new(),
            speed_m_s: None,
        }
    }

    /// A polyline path.
    pub fn polyline(points_m: Vec<[f64; 2]>) -> Self {
        Self {
            start: None,
            segments: Vec::new(),
            points_m,
            speed_m_s: None,
        }
    }

    /// Parse and check a path file's text (JSON).
    pub fn from_json_str(text: &str) -> Result<Self, PathFileError> {
        let path: Self = serde_json::from_str(text).map_err(PathFileError::Json)?;
        path.validate().map_err(PathFileError::Path)?;
        Ok(path)
    }

    /// Check the path: one form, finite numbers, positive lengths and radii, a turn of at most
    /// a full circle per arc, distinct consecutive points, a positive speed.
    pub fn validate(&self) -> Result<(), PathError> {
        let value = |field: String, problem: String| PathError::Value { field, problem };
        let has_segments = self.start.is_some() || !self.segments.is_empty();
        let has_points = !self.points_m.is_empty();
        match (has_segments, has_points) {
            (true, true) => return Err(PathError::Form("both")),
            (false, false) => return Err(PathError::Form("neither")),
            (true, false) if self.start.is_none() => {
                return Err(PathError::Form("segments without a start"))
            }
            (true, false) if self.segments.is_empty() => {
                return Err(PathError::Form("a start without segments"))
            }
            _ => {}
        }
        let n = self.segments.len().max(self.points_m.len());
        if n > MAX_PATH_ELEMENTS {
            return Err(PathError::TooLong(n));
        }
        if let Some(s) = &self.start {
            for (k, v) in [
                ("x_m", s.x_m),
                ("y_m", s.y_m),
                ("heading_rad", s.heading_rad),
            ] {
                if !v.is_finite() {
                    return Err(value(
                        format!("start.{k}"),
                        format!("must be finite, got {v}"),
                    ));
                }
            }
        }
        for (i, seg) in self.segments.iter().enumerate() {
            match *seg {
                PathSegment::Line { length_m } => {
                    if !(length_m.is_finite() && length_m > 0.0) {
                        return Err(value(
                            format!("segments[{i}].length_m"),
                            format!("must be a positive length, got {length_m}"),
                        ));
                    }
                }
                PathSegment::Arc {
                    radius_m,
                    angle_rad,
                } => {
                    if !(radius_m.is_finite() && radius_m > 0.0) {
                        return Err(value(
                            format!("segments[{i}].radius_m"),
                            format!("must be a positive radius, got {radius_m}"),
                        ));
                    }
                    if !(angle_rad.is_finite()
                        && angle_rad != 0.0
                        && angle_rad.abs() <= std::f64::consts::TAU)
                    {
                        return Err(value(
                            format!("segments[{i}].angle_rad"),
                            format!("must be a turn with 0 < |angle| ≤ 2π, got {angle_rad}"),
                        ));
                    }
                }
            }
        }
        if !self.points_m.is_empty() && self.points_m.len() < 2 {
            return Err(value("points_m".into(), "needs at least two points".into()));
        }
        for (i, p) in self.points_m.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(value(format!("points_m[{i}]"), "must be finite".into()));
            }
            if i > 0 {
                let q = self.points_m[i - 1];
                if (p[0] - q[0]).hypot(p[1] - q[1]) < 1e-6 {
                    return Err(value(
                        format!("points_m[{i}]"),
                        "repeats the point before it".into(),
                    ));
                }
            }
        }
        if let Some(v) = self.speed_m_s {
            if !(v.is_finite() && v > 0.0) {
                return Err(value(
                    "speed_m_s".into(),
                    format!("must be a positive speed, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// Why a path file is refused.
#[derive(Debug, thiserror::Error)]
pub enum PathFileError {
    /// Not the JSON of a [`PathMsg`].
    #[error("not a path: {0}")]
    Json(serde_json::Error),
    /// A [`PathMsg`] that [`PathMsg::validate`] refuses.
    #[error("bad path: {0}")]
    Path(PathError),
}

/// What the pusher is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushMode {
    /// Driving along the path's first tangent towards the box, waiting for the contact.
    Approach,
    /// Pushing the box along the path.
    Push,
    /// The contact left the bumper's middle band or was lost: backing off and re-approaching the
    /// box's estimated position.
    Recover,
    /// The box's estimated centre reached the path's end; the robot stands still.
    Done,
    /// Given up (no contact came, or too many recoveries); the robot stands still.
    Failed,
}

impl PushMode {
    /// Its name as in the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Approach => "approach",
            Self::Push => "push",
            Self::Recover => "recover",
            Self::Done => "done",
            Self::Failed => "failed",
        }
    }

    /// Done or failed: the robot stands still from now on.
    pub fn is_final(self) -> bool {
        matches!(self, Self::Done | Self::Failed)
    }
}

/// The pusher's estimate of the box: its centre (the contact, the estimated half-depth ahead of
/// the bumper), from the newest pose and contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoxEstimate {
    /// World X of the box's centre, m.
    pub x_m: f64,
    /// World Y of the box's centre, m.
    pub y_m: f64,
    /// Heading of the box's face normal (the robot's heading while the face is flush), rad.
    pub heading_rad: f64,
    /// The contact along the axle line from the left wheel, m (the estimator's `from_left_m`).
    pub from_left_m: f64,
    /// Its standard error, m.
    pub std_m: f64,
    /// The box's half-depth used, m (the estimator's, or the pusher's prior where it has none).
    pub depth_m: f64,
    /// Its standard error, m.
    pub depth_std_m: f64,
    /// Whether it comes from a contact now (`false`: the last one, held while recovering).
    pub live: bool,
}

/// `cpe/<robot>/push`: the pusher's state, one per control tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushMsg {
    /// The tick's time, s (the MBED clock of the newest estimate).
    pub t_s: f64,
    /// The mode.
    pub mode: PushMode,
    /// Path progress of the box's estimated centre, 0–1.
    pub progress: f64,
    /// That progress as arc length along the path, m.
    pub s_m: f64,
    /// The path's length, m.
    pub length_m: f64,
    /// Signed distance of the box's estimated centre from the path, m, positive to the left of
    /// the path's direction (`null` before a box estimate exists).
    pub lateral_error_m: Option<f64>,
    /// The robot's heading minus the path's direction at the box, rad (`null` likewise).
    pub heading_error_rad: Option<f64>,
    /// The box's estimate (`null` before the first contact).
    pub box_estimate: Option<BoxEstimate>,
    /// Recoveries so far.
    pub recoveries: u32,
    /// Whether the depth dither is on.
    pub dither: bool,
    /// The commanded forward speed, m/s.
    pub v_m_s: f64,
    /// The commanded yaw rate, rad/s.
    pub omega_rad_s: f64,
    /// Why the pusher is done or failed (`null` otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The path being followed, in the first state after the pusher takes a path and then
    /// once a second (so that a viewer that joins late draws it); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathMsg>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::approx_constant)] // 1.5708 is the documented example's number, not π/2
    fn the_documented_examples_parse_and_check() {
        let seg = PathMsg::from_json_str(
            r#"{
              "start": {"x_m": 0.55, "y_m": 0.0, "heading_rad": 0.0},
              "segments": [
                {"line": {"length_m": 0.3}},
                {"arc": {"radius_m": 1.5, "angle_rad": 1.5708}},
                {"line": {"length_m": 0.3}}
              ],
              "speed_m_s": 0.25
            }"#,
        )
        .expect("segments");
        assert_eq!(seg.segments.len(), 3);
        assert_eq!(
            seg.segments[1],
            PathSegment::Arc {
                radius_m: 1.5,
                angle_rad: 1.5708
            }
        );
        let poly =
            PathMsg::from_json_str(r#"{"points_m": [[0.55, 0.0], [2.05, 0.0], [2.05, 1.5]]}"#)
                .expect("polyline");
        assert_eq!(poly.points_m.len(), 3);
        let back: PathMsg =
            serde_json::from_str(&serde_json::to_string(&seg).expect("json")).expect("round trip");
        assert_eq!(back, seg);
    }

    #[test]
    fn a_bad_path_names_its_field() {
        let err = |t: &str| PathMsg::from_json_str(t).expect_err(t).to_string();
        assert!(err(r#"{"points_m": [[0, 0]]}"#).contains("points_m"));
        assert!(err(r#"{"start": {"x_m": 0, "y_m": 0, "heading_rad": 0},
                        "segments": [{"arc": {"radius_m": -1, "angle_rad": 1}}]}"#)
        .contains("segments[0].radius_m"));
        assert!(err(r#"{"start": {"x_m": 0, "y_m": 0, "heading_rad": 0}}"#).contains("start"));
        assert!(err(r#"{"segments": [{"line": {"length_m": 1}}]}"#).contains("start"));
        assert!(err(
            r#"{"points_m": [[0, 0], [1, 0]], "segments": [{"line": {"length_m": 1}}],
                        "start": {"x_m": 0, "y_m": 0, "heading_rad": 0}}"#
        )
        .contains("both"));
        assert!(err(r#"{"points_m": [[0, 0], [0, 0]]}"#).contains("repeats"));
        assert!(err(r#"{"points_m": [[0, 0], [1, 0]], "speed": 1}"#).contains("unknown field"));
        assert!(err(r#"{"start": {"x_m": 0, "y_m": 0, "heading_rad": 0},
                        "segments": [{"spiral": {"length_m": 1}}]}"#)
        .contains("spiral"));
    }

    #[test]
    fn a_push_message_reads_back_with_its_mode_as_a_word() {
        let msg = PushMsg {
            t_s: 1.0,
            mode: PushMode::Recover,
            progress: 0.5,
            s_m: 1.5,
            length_m: 3.0,
            lateral_error_m: Some(0.01),
            heading_error_rad: None,
            box_estimate: None,
            recoveries: 1,
            dither: false,
            v_m_s: -0.1,
            omega_rad_s: 0.0,
            reason: None,
            path: None,
        };
        let text = serde_json::to_string(&msg).expect("json");
        assert!(text.contains(r#""mode":"recover""#), "{text}");
        assert_eq!(serde_json::from_str::<PushMsg>(&text).expect("back"), msg);
    }
}
