//! `Estimator::step` on arbitrary sample sequences: never a panic, every published number is
//! finite or `None`, the contact fields keep their documented shape, and the unwrapped `seq`
//! and `t_s` only grow (the outputs stay sortable, even across restarts).
//!
//! The sequence is built with `arbitrary`: each step is either a whole arbitrary sample (wild
//! jumps, restarts, wrap-arounds) or a change to the previous one (a plausible stream), held for
//! up to 1024 samples (contacts open within 10 ms; the least squares settle within 3 s).
#![no_main]

use arbitrary::Arbitrary;
use cpe_estimator::core::{Estimator, PipelineKind};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::wire::Sample;
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

/// At most this many samples per input, to keep each run short.
const MAX_SAMPLES: usize = 5_000;

/// Makes the next sample from the previous one.
type NextSample = Box<dyn Fn(&Sample) -> Sample>;

#[derive(Debug, Arbitrary)]
enum Step {
    /// One arbitrary sample.
    Raw {
        seq: u32,
        t_us: u32,
        enc_l: i32,
        enc_r: i32,
        i_l_ma: i32,
        i_r_ma: i32,
        iref_l_ma: i32,
        iref_r_ma: i32,
    },
    /// `repeat + 1` samples, each `d*` away from the previous one; the currents are set.
    Hold {
        repeat: u16,
        dseq: u8,
        dt_us: u16,
        denc_l: i16,
        denc_r: i16,
        i_l_ma: i16,
        i_r_ma: i16,
        iref_l_ma: i16,
        iref_r_ma: i16,
    },
}

#[derive(Debug, Arbitrary)]
struct Input {
    pipeline: u8,
    curve_correction: bool,
    steps: Vec<Step>,
}

fuzz_target!(|input: Input| {
    static REFERENCE: OnceLock<RobotConfig> = OnceLock::new();
    let mut cfg = REFERENCE.get_or_init(RobotConfig::reference).clone();
    cfg.estimator.curve_correction = input.curve_correction;
    let pipeline = PipelineKind::ALL[usize::from(input.pipeline % 3)];
    let mut est = Estimator::new(&cfg, pipeline);
    let mut prev = Sample::default();
    let mut last: Option<(u64, f64)> = None;
    let mut n = 0usize;
    for step in &input.steps {
        let (count, next): (usize, NextSample) = match *step {
            Step::Raw {
                seq,
                t_us,
                enc_l,
                enc_r,
                i_l_ma,
                i_r_ma,
                iref_l_ma,
                iref_r_ma,
            } => {
                let s = Sample {
                    seq,
                    t_us,
                    enc_l,
                    enc_r,
                    i_l_ma,
                    i_r_ma,
                    iref_l_ma,
                    iref_r_ma,
                };
                (1, Box::new(move |_| s))
            }
            Step::Hold {
                repeat,
                dseq,
                dt_us,
                denc_l,
                denc_r,
                i_l_ma,
                i_r_ma,
                iref_l_ma,
                iref_r_ma,
            } => (
                usize::from(repeat % 1024) + 1,
                Box::new(move |p: &Sample| Sample {
                    seq: p.seq.wrapping_add(u32::from(dseq)),
                    t_us: p.t_us.wrapping_add(u32::from(dt_us)),
                    enc_l: p.enc_l.wrapping_add(i32::from(denc_l)),
                    enc_r: p.enc_r.wrapping_add(i32::from(denc_r)),
                    i_l_ma: i32::from(i_l_ma),
                    i_r_ma: i32::from(i_r_ma),
                    iref_l_ma: i32::from(iref_l_ma),
                    iref_r_ma: i32::from(iref_r_ma),
                }),
            ),
        };
        for _ in 0..count {
            if n == MAX_SAMPLES {
                return;
            }
            n += 1;
            let s = next(&prev);
            let out = est.step(&s);
            prev = s;
            cpe_fuzz::check_published(&out.torque, &out.pose, &out.contact);
            let (seq, t_s) = (out.torque.seq, out.torque.t_s);
            assert_eq!((out.pose.seq, out.contact.seq), (seq, seq));
            assert_eq!((out.pose.t_s, out.contact.t_s), (t_s, t_s));
            if let Some((seq0, t0)) = last {
                assert!(seq > seq0, "seq went from {seq0} to {seq}");
                assert!(t_s >= t0, "t_s went from {t0} to {t_s}");
            }
            last = Some((seq, t_s));
        }
    }
});
