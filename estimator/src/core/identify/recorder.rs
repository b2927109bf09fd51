//! The input of an identification: a capture's samples, unwrapped as the estimator unwraps
//! them ([`Recorder`]), one [`Segment`] per stretch between restarts.

use cpe_protocol::config::RobotConfig;
use cpe_protocol::wire::Sample;

use crate::core::dynamics::{L, R};
use crate::core::unwrap::{StepKind, Unwrapper};

/// One recorded segment (between restarts) of unwrapped samples, wheels [R, L].
#[derive(Debug, Clone, Default)]
pub(super) struct Segment {
    pub(super) t_s: Vec<f64>,
    pub(super) theta_rad: Vec<[f64; 2]>,
    pub(super) amps: Vec<[f64; 2]>,
}

/// Collects a capture's samples for [`calibrate`](super::calibrate), unwrapped like the
/// estimator does.
#[derive(Debug, Clone)]
pub struct Recorder {
    unwrap: Unwrapper,
    rad_per_count: [f64; 2],
    counts: [i64; 2],
    pub(super) segments: Vec<Segment>,
    samples: u64,
}

impl Recorder {
    /// A recorder for a robot of config `cfg`.
    pub fn new(cfg: &RobotConfig) -> Self {
        let tau = std::f64::consts::TAU;
        Self {
            unwrap: Unwrapper::new(),
            rad_per_count: [
                tau / f64::from(cfg.right.counts_per_rev),
                tau / f64::from(cfg.left.counts_per_rev),
            ],
            counts: [0, 0],
            segments: Vec::new(),
            samples: 0,
        }
    }

    /// Add one sample.
    pub fn push(&mut self, s: &Sample) {
        self.samples += 1;
        let tick = self.unwrap.push(s);
        if tick.kind == StepKind::Start || self.segments.is_empty() {
            self.counts = [0, 0];
            self.segments.push(Segment::default());
        } else {
            self.counts[R] += tick.dcounts[R];
            self.counts[L] += tick.dcounts[L];
        }
        let seg = self.segments.last_mut().unwrap_or_else(|| unreachable!());
        seg.t_s.push(tick.t_s);
        seg.theta_rad.push([
            self.counts[R] as f64 * self.rad_per_count[R],
            self.counts[L] as f64 * self.rad_per_count[L],
        ]);
        seg.amps
            .push([f64::from(s.i_r_ma) * 1e-3, f64::from(s.i_l_ma) * 1e-3]);
    }

    /// Samples pushed.
    pub fn samples(&self) -> u64 {
        self.samples
    }
}
