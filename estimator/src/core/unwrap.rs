//! Counter unwrapping: the MBED's wrapping `seq`, `t_us` and encoder counters become monotonic
//! 64-bit values, Δt comes from `t_us` (never the host clock), and seq gaps are counted.
//!
//! [`Unwrapper::push`] classifies every sample as the first one, a normal step (possibly after a
//! few lost samples, which only lengthen Δt), or a restart (a huge gap, or seq or time going
//! backwards, as after an MBED reset) after which the estimator state must be rebuilt.

use cpe_protocol::wire::Sample;

/// Largest seq gap (in samples) that is bridged by a longer Δt instead of a reset.
pub const MAX_BRIDGED_GAP: u32 = 200;
/// Longest Δt that is bridged instead of a reset, µs.
pub const MAX_BRIDGED_DT_US: u32 = 250_000;

/// What kind of step a sample is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepKind {
    /// The first sample ever, or the first after a restart: no Δt yet, the state starts here.
    Start,
    /// A normal step with a valid Δt.
    Step,
}

/// One unwrapped sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Start or step.
    pub kind: StepKind,
    /// Unwrapped sample counter.
    pub seq: u64,
    /// Seconds on the unwrapped MBED clock since the first sample.
    pub t_s: f64,
    /// Time since the previous sample, s (0 on a start).
    pub dt_s: f64,
    /// Δt in whole µs (0 on a start); lets callers cache functions of Δt exactly.
    pub dt_us: u32,
    /// Encoder counts moved since the previous sample, [right, left] (0 on a start).
    pub dcounts: [i64; 2],
    /// Samples lost just before this one (seq gap − 1).
    pub lost_before: u64,
    /// True if this sample restarted the state (not counted for the very first sample).
    pub reset: bool,
}

/// Keeps the previous raw counters and the unwrapped totals.
#[derive(Debug, Clone, Default)]
pub struct Unwrapper {
    prev: Option<Sample>,
    seq: u64,
    t_us: u64,
}

impl Unwrapper {
    /// A fresh unwrapper.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget everything: the next sample is a first sample again (time restarts at 0).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// Unwrap one sample.
    pub fn push(&mut self, s: &Sample) -> Tick {
        let Some(prev) = self.prev.replace(*s) else {
            self.seq = u64::from(s.seq);
            self.t_us = 0;
            return self.start(false);
        };
        let dseq = s.seq.wrapping_sub(prev.seq);
        let dt_us = s.t_us.wrapping_sub(prev.t_us);
        let backwards = dseq == 0 || dseq > u32::MAX / 2 || dt_us == 0 || dt_us > u32::MAX / 2;
        if backwards || dseq > MAX_BRIDGED_GAP || dt_us > MAX_BRIDGED_DT_US {
            // A restarted MBED or a long outage: keep the unwrapped counters monotonic (the
            // output stays sortable) and begin a new state from this sample.
            self.seq += 1;
            self.t_us += 1_000;
            return self.start(true);
        }
        self.seq += u64::from(dseq);
        self.t_us += u64::from(dt_us);
        let d_r = i64::from(s.enc_r.wrapping_sub(prev.enc_r));
        let d_l = i64::from(s.enc_l.wrapping_sub(prev.enc_l));
        Tick {
            kind: StepKind::Step,
            seq: self.seq,
            t_s: self.t_us as f64 * 1e-6,
            dt_s: f64::from(dt_us) * 1e-6,
            dt_us,
            dcounts: [d_r, d_l],
            lost_before: u64::from(dseq - 1),
            reset: false,
        }
    }

    fn start(&self, reset: bool) -> Tick {
        Tick {
            kind: StepKind::Start,
            seq: self.seq,
            t_s: self.t_us as f64 * 1e-6,
            dt_s: 0.0,
            dt_us: 0,
            dcounts: [0, 0],
            lost_before: 0,
            reset,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seq: u32, t_us: u32, enc_l: i32, enc_r: i32) -> Sample {
        Sample {
            seq,
            t_us,
            enc_l,
            enc_r,
            ..Sample::default()
        }
    }

    #[test]
    fn counters_unwrap_across_2_pow_32() {
        let mut u = Unwrapper::new();
        let a = u.push(&sample(
            u32::MAX,
            u32::MAX - 498,
            i32::MAX - 1,
            i32::MIN + 2,
        ));
        assert_eq!(a.kind, StepKind::Start);
        assert_eq!(a.seq, u64::from(u32::MAX));
        let b = u.push(&sample(0, 501, i32::MIN + 3, i32::MAX - 2));
        assert_eq!(b.kind, StepKind::Step);
        assert_eq!(b.seq, u64::from(u32::MAX) + 1);
        assert_eq!(b.dt_us, 1000);
        assert!((b.t_s - 1e-3).abs() < 1e-12);
        assert_eq!(b.dcounts, [-5, 5]);
        assert_eq!(b.lost_before, 0);
    }

    #[test]
    fn small_gap_is_a_longer_step_and_counted() {
        let mut u = Unwrapper::new();
        u.push(&sample(10, 1_000, 0, 0));
        let t = u.push(&sample(13, 4_000, 30, 30));
        assert_eq!(t.kind, StepKind::Step);
        assert_eq!(t.lost_before, 2);
        assert_eq!(t.dt_us, 3_000);
        assert_eq!(t.seq, 13);
    }

    #[test]
    fn backwards_or_huge_gap_restarts() {
        let mut u = Unwrapper::new();
        u.push(&sample(1000, 5_000_000, 0, 0));
        let t = u.push(&sample(0, 10, 0, 0));
        assert!(t.reset);
        assert_eq!(t.kind, StepKind::Start);
        assert_eq!(t.seq, 1001, "unwrapped seq stays monotonic");
        let t = u.push(&sample(1, 1_010, 0, 0));
        assert_eq!(t.kind, StepKind::Step);
        let t = u.push(&sample(100_000, 1_020, 0, 0));
        assert!(t.reset, "huge seq gap restarts");
        let t = u.push(&sample(100_001, 2_000_000, 0, 0));
        assert!(t.reset, "huge time gap restarts");
    }
}
