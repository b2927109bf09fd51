//! Robot ids and the Zenoh key expressions `cpe/<robot>/…` built from them.
//!
//! A [`RobotId`] is validated once, where it enters the system (a config file, a command-line
//! flag, a key received from Zenoh): non-empty, at most [`RobotId::MAX_LEN`] bytes, letters,
//! digits, `-` and `_` only. So `*`, `a/b` or `r 1` can never end up inside a key such as
//! `cpe/*/raw`. A [`RobotPattern`] is what commands that watch several robots accept: one id,
//! or `*` for every robot.
//!
//! The key builders take a [`RobotId`] (or a [`RobotPattern`] for the `*_pattern` forms used by
//! subscribers and queries), so every key the services use is spelled in this one file.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The first segment of every key.
pub const PREFIX: &str = "cpe";

/// Why a string is not a robot id.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RobotIdError {
    /// The empty string.
    #[error("a robot id must not be empty")]
    Empty,
    /// Longer than [`RobotId::MAX_LEN`].
    #[error("robot id {0:?} is longer than {max} bytes", max = RobotId::MAX_LEN)]
    TooLong(String),
    /// A character other than a letter, a digit, `-` or `_`.
    #[error(
        "robot id {id:?} has {bad:?}: use only letters, digits, '-' and '_' \
         (the id becomes a Zenoh key segment, cpe/<id>/…)"
    )]
    BadChar {
        /// The rejected id.
        id: String,
        /// The first offending character.
        bad: char,
    },
}

/// A validated robot id: the `<robot>` segment of `cpe/<robot>/…`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct RobotId(String);

impl RobotId {
    /// Longest accepted id, bytes.
    pub const MAX_LEN: usize = 64;

    /// Validate `id`.
    pub fn new(id: impl Into<String>) -> Result<Self, RobotIdError> {
        let id = id.into();
        if id.is_empty() {
            return Err(RobotIdError::Empty);
        }
        if id.len() > Self::MAX_LEN {
            return Err(RobotIdError::TooLong(id));
        }
        if let Some(bad) = id
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_'))
        {
            return Err(RobotIdError::BadChar { id, bad });
        }
        Ok(Self(id))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl AsRef<str> for RobotId {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

impl PartialEq<str> for RobotId {
    fn eq(&self, other: &str) -> bool {
        self.0 == other
    }
}

impl PartialEq<&str> for RobotId {
    fn eq(&self, other: &&str) -> bool {
        self.0 == *other
    }
}

impl FromStr for RobotId {
    type Err = RobotIdError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl TryFrom<String> for RobotId {
    type Error = RobotIdError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        Self::new(s)
    }
}

impl From<RobotId> for String {
    fn from(id: RobotId) -> Self {
        id.0
    }
}

/// One robot, or every robot (`*`): what `query`, `log` and other watchers accept.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum RobotPattern {
    /// Every robot.
    All,
    /// One robot.
    One(RobotId),
}

impl RobotPattern {
    /// The key segment: the id, or `*`.
    pub fn segment(&self) -> &str {
        match self {
            Self::All => "*",
            Self::One(id) => id.as_str(),
        }
    }

    /// Whether `id` matches.
    pub fn matches(&self, id: &str) -> bool {
        match self {
            Self::All => true,
            Self::One(want) => want.as_str() == id,
        }
    }

    /// The single robot, if this is not `*`.
    pub fn one(&self) -> Option<&RobotId> {
        match self {
            Self::All => None,
            Self::One(id) => Some(id),
        }
    }
}

impl fmt::Display for RobotPattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.segment())
    }
}

impl FromStr for RobotPattern {
    type Err = RobotIdError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "*" {
            Ok(Self::All)
        } else {
            RobotId::new(s).map(Self::One)
        }
    }
}

impl From<RobotId> for RobotPattern {
    fn from(id: RobotId) -> Self {
        Self::One(id)
    }
}

/// The topics under `cpe/<robot>/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `raw`: one [`crate::msg::RawMsg`] per sample, from the bridge.
    Raw,
    /// `torque`: [`crate::msg::TorqueMsg`], from the estimator.
    Torque,
    /// `pose`: [`crate::msg::PoseMsg`], from the estimator.
    Pose,
    /// `contact`: [`crate::msg::ContactMsg`], from the estimator.
    Contact,
    /// `latest`: queryable answering [`crate::msg::LatestMsg`].
    Latest,
    /// `status`: [`crate::status::StatusMsg`] from each service, about once a second.
    Status,
    /// `truth`: [`crate::msg::TruthMsg`], from the synthetic publisher only.
    Truth,
    /// `log`: firmware text lines ([`crate::msg::LogMsg`]).
    Log,
    /// `push`: the pusher's state, one per control tick ([`crate::push::PushMsg`]).
    Push,
    /// `cmd`: a commander's body twist ([`crate::command::CmdMsg`]).
    Cmd,
    /// `batch/torque`: consecutive torques as columns ([`crate::batch::TorqueBatch`]).
    TorqueBatch,
    /// `batch/pose`: consecutive poses as columns ([`crate::batch::PoseBatch`]).
    PoseBatch,
    /// `batch/contact`: consecutive contacts as columns ([`crate::batch::ContactBatch`]).
    ContactBatch,
}

impl Topic {
    /// Every topic with a fixed name (`alive/<service>` is built by [`alive`]).
    pub const ALL: [Topic; 13] = [
        Self::Raw,
        Self::Torque,
        Self::Pose,
        Self::Contact,
        Self::Latest,
        Self::Status,
        Self::Truth,
        Self::Log,
        Self::Push,
        Self::Cmd,
        Self::TorqueBatch,
        Self::PoseBatch,
        Self::ContactBatch,
    ];

    /// The key after `cpe/<robot>/` (one segment, or `batch/<stream>`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Raw => "raw",
            Self::Torque => "torque",
            Self::Pose => "pose",
            Self::Contact => "contact",
            Self::Latest => "latest",
            Self::Status => "status",
            Self::Truth => "truth",
            Self::Log => "log",
            Self::Push => "push",
            Self::Cmd => "cmd",
            Self::TorqueBatch => "batch/torque",
            Self::PoseBatch => "batch/pose",
            Self::ContactBatch => "batch/contact",
        }
    }

    /// The topic called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// `cpe/<robot>/<topic>`.
    pub fn key(self, robot: &RobotId) -> String {
        format!("{PREFIX}/{robot}/{}", self.name())
    }

    /// `cpe/<robot or *>/<topic>`, for subscribers and queries.
    pub fn pattern(self, robots: &RobotPattern) -> String {
        format!("{PREFIX}/{robots}/{}", self.name())
    }
}

/// `cpe/<robot>/raw`.
pub fn raw(robot: &RobotId) -> String {
    Topic::Raw.key(robot)
}
/// `cpe/<robot>/torque`.
pub fn torque(robot: &RobotId) -> String {
    Topic::Torque.key(robot)
}
/// `cpe/<robot>/pose`.
pub fn pose(robot: &RobotId) -> String {
    Topic::Pose.key(robot)
}
/// `cpe/<robot>/contact`.
pub fn contact(robot: &RobotId) -> String {
    Topic::Contact.key(robot)
}
/// `cpe/<robot>/latest`.
pub fn latest(robot: &RobotId) -> String {
    Topic::Latest.key(robot)
}
/// `cpe/<robot>/status`.
pub fn status(robot: &RobotId) -> String {
    Topic::Status.key(robot)
}
/// `cpe/<robot>/truth`.
pub fn truth(robot: &RobotId) -> String {
    Topic::Truth.key(robot)
}
/// `cpe/<robot>/log`.
pub fn log(robot: &RobotId) -> String {
    Topic::Log.key(robot)
}
/// `cpe/<robot>/cmd`: a commander's body twist ([`crate::command::CmdMsg`]).
pub fn cmd(robot: &RobotId) -> String {
    Topic::Cmd.key(robot)
}
/// `cpe/<robot>/estop`: engage or release the e-stop ([`crate::command::EstopMsg`]).
pub fn estop(robot: &RobotId) -> String {
    format!("{PREFIX}/{robot}/estop")
}
/// `cpe/<robot>/path`: the path for the pusher (`push::PathMsg`, put by the lab).
pub fn path(robot: &RobotId) -> String {
    format!("{PREFIX}/{robot}/path")
}
/// `cpe/<robot>/push`: the pusher's state, one per control tick (`push::PushMsg`).
pub fn push(robot: &RobotId) -> String {
    Topic::Push.key(robot)
}
/// `cpe/<robot>/alive/<service>`: liveliness token of a running service.
pub fn alive(robot: &RobotId, service: &str) -> String {
    format!("{PREFIX}/{robot}/alive/{service}")
}
/// `cpe/<robot or *>/alive/**`: every liveliness token of the matching robots.
pub fn alive_pattern(robots: &RobotPattern) -> String {
    format!("{PREFIX}/{robots}/alive/**")
}
/// `cpe/<robot or *>/**`: everything about the matching robots.
pub fn everything(robots: &RobotPattern) -> String {
    format!("{PREFIX}/{robots}/**")
}

/// A received key `cpe/<robot>/<rest>`, split. `None` if it does not have that shape or the
/// robot segment is not a valid [`RobotId`].
pub fn split(key: &str) -> Option<(RobotId, &str)> {
    let rest = key.strip_prefix(PREFIX)?.strip_prefix('/')?;
    let (robot, topic) = rest.split_once('/')?;
    Some((RobotId::new(robot).ok()?, topic))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_validated() {
        for good in ["r1", "robot-7", "A_b-9"] {
            assert_eq!(RobotId::new(good).map(String::from), Ok(good.to_owned()));
        }
        assert_eq!(RobotId::new(""), Err(RobotIdError::Empty));
        for (bad, ch) in [
            ("*", '*'),
            ("a/b", '/'),
            ("r 1", ' '),
            ("r1**", '*'),
            ("é", 'é'),
        ] {
            match RobotId::new(bad) {
                Err(RobotIdError::BadChar { bad: c, .. }) => assert_eq!(c, ch, "{bad}"),
                other => panic!("{bad:?} gave {other:?}"),
            }
        }
        assert!(matches!(
            RobotId::new("x".repeat(65)),
            Err(RobotIdError::TooLong(_))
        ));
        let err = RobotId::new("a/b").expect_err("bad").to_string();
        assert!(err.contains("a/b") && err.contains("letters"), "{err}");
    }

    #[test]
    fn ids_deserialize_through_validation() {
        let ok: RobotId = serde_json::from_str("\"r2\"").expect("valid");
        assert_eq!(ok.as_str(), "r2");
        assert!(serde_json::from_str::<RobotId>("\"r/2\"").is_err());
    }

    #[test]
    fn keys_and_patterns() {
        let r7 = RobotId::new("r7").expect("id");
        assert_eq!(contact(&r7), "cpe/r7/contact");
        assert_eq!(push(&r7), "cpe/r7/push");
        assert_eq!(cmd(&r7), "cpe/r7/cmd");
        assert_eq!(Topic::from_name("push"), Some(Topic::Push));
        assert_eq!(Topic::from_name("cmd"), Some(Topic::Cmd));
        assert_eq!(
            Topic::from_name("estop"),
            None,
            "a command, not a payload topic"
        );
        assert_eq!(alive(&r7, "bridge"), "cpe/r7/alive/bridge");
        let all: RobotPattern = "*".parse().expect("star");
        assert_eq!(Topic::Latest.pattern(&all), "cpe/*/latest");
        assert_eq!(everything(&RobotPattern::One(r7.clone())), "cpe/r7/**");
        assert!("a/b".parse::<RobotPattern>().is_err());
        assert_eq!(
            split("cpe/r7/alive/bridge"),
            Some((r7.clone(), "alive/bridge"))
        );
        assert_eq!(split("other/r1/raw"), None);
        assert_eq!(split("cpe/r 1/raw"), None);
        for t in Topic::ALL {
            assert_eq!(Topic::from_name(t.name()), Some(t));
        }
    }
}
