//! The pure estimation core. STUB: the core helper replaces this file; the API is the contract.

use cpe_bridge::msg::{ContactMsg, PoseMsg, TorqueMsg};
use cpe_bridge::wire::Sample;

use crate::config::RobotConfig;

/// Which observer pipeline turns currents and encoders into reaction torques.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PipelineKind {
    /// The paper's per-wheel DOB → RTOB → minus model torque → eq. (7).
    Paper,
    /// The coupled reaction-torque observer (physics.md §3).
    Coupled,
    /// The Kalman state estimator (physics.md §4).
    Kalman,
}

impl PipelineKind {
    /// Every pipeline, in benchmark order.
    pub const ALL: [PipelineKind; 3] = [Self::Paper, Self::Coupled, Self::Kalman];
    /// The default pipeline.
    pub const DEFAULT: PipelineKind = Self::Coupled;
    /// Lower-case name, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Coupled => "coupled",
            Self::Kalman => "kalman",
        }
    }
}

impl std::str::FromStr for PipelineKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown pipeline {s:?} (expected paper, coupled or kalman)"))
    }
}

/// What one [`Estimator::step`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Output {
    /// Torques per wheel.
    pub torque: TorqueMsg,
    /// Dead-reckoned pose.
    pub pose: PoseMsg,
    /// Contact estimate.
    pub contact: ContactMsg,
    /// Samples lost (seq gap) just before this one.
    pub lost_before: u64,
}

/// Running counters of one estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Stats {
    /// Samples stepped.
    pub samples: u64,
    /// Samples lost, from seq gaps.
    pub lost: u64,
    /// Times the estimator restarted (large time gap, seq going backwards).
    pub resets: u64,
    /// Contacts detected.
    pub contacts: u64,
}

/// One robot's estimator.
#[derive(Debug, Clone)]
pub struct Estimator {
    stats: Stats,
}

impl Estimator {
    /// A fresh estimator for one robot.
    pub fn new(_cfg: &RobotConfig, _pipeline: PipelineKind) -> Self {
        Self { stats: Stats::default() }
    }
    /// Process one sample.
    pub fn step(&mut self, s: &Sample) -> Output {
        self.stats.samples += 1;
        let mut o = Output::default();
        o.torque.seq = u64::from(s.seq);
        o
    }
    /// Counters so far.
    pub fn stats(&self) -> Stats {
        self.stats
    }
}
