//! Core tests against a small hand-built forward simulation (its own integrator; it shares no
//! observer code with the estimator): analytic push-force profiles → wheel dynamics → currents in
//! mA and quantized encoder counts → wire samples.

use cpe_protocol::wire::Sample;
use nalgebra::{Matrix2, Vector2};

use super::dynamics::inertia_matrix;
use super::*;

/// A scripted straight run: speed ramp to `v_m_s`, and a push of `force_n` at `x_c_m` (from the
/// left) between `push_s.0` and `push_s.1`.
struct Script {
    v_m_s: f64,
    yaw_rad_s: f64,
    push_s: (f64, f64),
    force_n: f64,
    x_c_m: f64,
    duration_s: f64,
    noise_ma: f64,
}

impl Default for Script {
    fn default() -> Self {
        Self {
            v_m_s: 0.3,
            yaw_rad_s: 0.0,
            push_s: (2.0, 5.0),
            force_n: 12.0,
            x_c_m: 0.1875,
            duration_s: 6.0,
            noise_ma: 5.0,
        }
    }
}

/// Forward-simulate `script` on the reference robot; returns the samples, 1 kHz.
fn simulate(script: &Script) -> Vec<Sample> {
    let (w, r, kt, j, cpr) = (0.375, 0.05, 0.6, 0.004, 4096.0);
    let m: Matrix2<f64> = inertia_matrix(8.0, 0.25, w, r, j, j);
    let m_inv = m.try_inverse().expect("M_w invertible");
    let friction = |om: f64| 0.05 * (om / 0.5).tanh() + 0.002 * om;
    let q = std::f64::consts::TAU / cpr;
    let mut theta = Vector2::<f64>::zeros();
    let mut omega = Vector2::<f64>::zeros();
    let mut prev_counts = [0i64; 2];
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    let mut noise = || {
        // Uniform in [−√3, √3]σ: unit variance.
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * 3f64.sqrt()
    };
    let n = (script.duration_s * 1000.0) as usize;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * 1e-3;
        let ramp = (t / 1.0).min(1.0);
        let v_ref = script.v_m_s * ramp;
        let yaw_ref = script.yaw_rad_s * ramp;
        let w_ref = [
            (v_ref + yaw_ref * w / 2.0) / r,
            (v_ref - yaw_ref * w / 2.0) / r,
        ];
        // Controller from the quantized encoder speed.
        let counts = [(theta[0] / q).floor() as i64, (theta[1] / q).floor() as i64];
        let w_meas = [
            (counts[0] - prev_counts[0]) as f64 * q / 1e-3,
            (counts[1] - prev_counts[1]) as f64 * q / 1e-3,
        ];
        prev_counts = counts;
        let mut i_ref_ma = [0i32; 2];
        let mut i_ma = [0i32; 2];
        for s in 0..2 {
            let tau =
                friction(w_ref[s]) + 0.4 * (w_ref[s] - w_meas[s]) + 0.25 * ramp.min(1.0) * 0.0;
            let ff = if script.push_s.0 <= t && t < script.push_s.1 {
                script.force_n * r / 2.0
            } else {
                0.0
            };
            i_ref_ma[s] = ((tau + ff) / kt * 1000.0).round() as i32;
            i_ma[s] = (f64::from(i_ref_ma[s]) + script.noise_ma * noise()).round() as i32;
        }
        out.push(Sample {
            seq: k as u32,
            t_us: (k * 1000) as u32,
            enc_l: counts[1] as i32,
            enc_r: counts[0] as i32,
            i_l_ma: i_ma[1],
            i_r_ma: i_ma[0],
            iref_l_ma: i_ref_ma[1],
            iref_r_ma: i_ref_ma[0],
        });
        // Integrate 1 ms at 20 kHz with the current held.
        let motor = Vector2::new(
            kt * f64::from(i_ma[0]) * 1e-3,
            kt * f64::from(i_ma[1]) * 1e-3,
        );
        for sub in 0..20 {
            let ts = t + sub as f64 * 5e-5;
            let f = if script.push_s.0 <= ts && ts < script.push_s.1 {
                script.force_n * ((ts - script.push_s.0) / 0.02).min(1.0)
            } else {
                0.0
            };
            // The object's floor friction opposes the velocity of its centre at the bumper point
            // (d, y_c): the push has a lateral part whenever the robot turns.
            let (d, y_c) = (0.2, w / 2.0 - script.x_c_m);
            let v = r * (omega[0] + omega[1]) / 2.0;
            let yaw = r * (omega[0] - omega[1]) / w;
            let (vx, vy) = (v - yaw * y_c, yaw * d);
            let norm = vx.hypot(vy).max(1e-6);
            let (fx, fy) = (-f * vx / norm, -f * vy / norm);
            let mz = d * fy - y_c * fx;
            let ext = Vector2::new(-r * (fx / 2.0 + mz / w), -r * (fx / 2.0 - mz / w));
            let fr = Vector2::new(friction(omega[0]), friction(omega[1]));
            let acc = m_inv * (motor - fr - ext);
            omega += acc * 5e-5;
            theta += omega * 5e-5;
        }
    }
    out
}

/// The reference robot, told what this file's simulator pushes: a point object whose friction
/// acts at the contact point (depth 0), not a box with a depth.
fn point_object_config() -> RobotConfig {
    let mut cfg = RobotConfig::reference();
    cfg.estimator.object_depth_m = 0.0;
    cfg.estimator.object_depth_std_m = 0.005;
    cfg
}

fn run(samples: &[Sample], pipeline: PipelineKind) -> Vec<Output> {
    let mut e = Estimator::new(&point_object_config(), pipeline);
    samples.iter().map(|s| e.step(s)).collect()
}

/// Median |from_left − x_c| over contact samples between `from_s` and `to_s`.
fn median_error_m(outs: &[Output], x_c_m: f64, from_s: f64, to_s: f64) -> f64 {
    let mut errs: Vec<f64> = outs
        .iter()
        .filter(|o| o.contact.t_s >= from_s && o.contact.t_s < to_s)
        .map(|o| {
            o.contact
                .from_left_m
                .map_or(f64::INFINITY, |x| (x - x_c_m).abs())
        })
        .collect();
    assert!(!errs.is_empty());
    errs.sort_by(f64::total_cmp);
    errs[errs.len() / 2]
}

#[test]
fn standing_still_has_zero_reaction_and_no_contact() {
    for p in PipelineKind::ALL {
        let mut e = Estimator::new(&RobotConfig::reference(), p);
        for k in 0..3000u32 {
            let s = Sample {
                seq: k,
                t_us: k * 1000,
                enc_l: 77,
                enc_r: -5,
                ..Sample::default()
            };
            let o = e.step(&s);
            assert!(o.torque.left.reaction_nm.abs() < 1e-9, "{p}: {o:?}");
            assert!(o.torque.right.reaction_nm.abs() < 1e-9, "{p}: {o:?}");
            assert!(!o.contact.in_contact && o.contact.from_left_m.is_none());
            assert_eq!(o.pose.x_m, 0.0);
        }
    }
}

#[test]
fn free_motion_is_not_flagged() {
    let script = Script {
        push_s: (100.0, 100.0),
        yaw_rad_s: 0.5,
        duration_s: 5.0,
        ..Script::default()
    };
    let samples = simulate(&script);
    for p in PipelineKind::ALL {
        let outs = run(&samples, p);
        let flagged = outs.iter().filter(|o| o.contact.in_contact).count();
        assert_eq!(flagged, 0, "{p}: free motion flagged");
        // And it did move: about 0.3 m/s for 4.5 s.
        let last = outs.last().expect("outputs");
        let dist = last.pose.x_m.hypot(last.pose.y_m);
        assert!(dist > 0.8, "{p}: moved only {dist} m");
    }
}

#[test]
fn straight_push_is_located_by_every_pipeline() {
    for x_c in [0.1875, 0.215, 0.08] {
        let script = Script {
            x_c_m: x_c,
            ..Script::default()
        };
        let samples = simulate(&script);
        for p in PipelineKind::ALL {
            let outs = run(&samples, p);
            let first = outs
                .iter()
                .find(|o| o.contact.in_contact)
                .expect("contact detected");
            let latency = first.contact.t_s - script.push_s.0;
            assert!((0.0..0.06).contains(&latency), "{p}: latency {latency}");
            let tol = if p == PipelineKind::Paper {
                0.02
            } else {
                0.005
            };
            let err = median_error_m(&outs, x_c, 2.5, 5.0);
            assert!(err < tol, "{p} at x_c {x_c}: median error {err}");
            // Both distances are published and add up to W.
            let o = &outs[4000];
            let (l, r) = (
                o.contact.from_left_m.expect("left"),
                o.contact.from_right_m.expect("right"),
            );
            assert!((l + r - 0.375).abs() < 1e-12);
            assert!(o.contact.std_m.is_none_or(|s| s > 0.0 && s < 0.05));
            // Force magnitude close to the push.
            assert!(
                (o.contact.force_n - 12.0).abs() < 1.5,
                "{p}: force {}",
                o.contact.force_n
            );
            // Released: the gate opens again and reports nulls.
            let end = outs.last().expect("outputs");
            assert!(
                !end.contact.in_contact && end.contact.from_left_m.is_none(),
                "{p}"
            );
        }
    }
}

#[test]
fn paper_and_coupled_agree_on_a_constant_speed_push() {
    let samples = simulate(&Script {
        x_c_m: 0.215,
        ..Script::default()
    });
    let a = run(&samples, PipelineKind::Paper);
    let b = run(&samples, PipelineKind::Coupled);
    let mean = |outs: &[Output]| {
        let xs: Vec<f64> = outs[3000..5000]
            .iter()
            .filter_map(|o| o.contact.from_left_m)
            .collect();
        assert_eq!(xs.len(), 2000);
        xs.iter().sum::<f64>() / xs.len() as f64
    };
    let (pa, co) = (mean(&a), mean(&b));
    assert!((pa - co).abs() < 0.01, "paper {pa} vs coupled {co}");
}

#[test]
fn lost_samples_do_not_disturb_the_estimate() {
    let samples = simulate(&Script::default());
    let full = run(&samples, PipelineKind::DEFAULT);
    // Drop single samples and one burst of three, inside and outside the contact.
    let dropped: Vec<Sample> = samples
        .iter()
        .enumerate()
        .filter(|(k, _)| !(k % 397 == 5 || (3100..3103).contains(k)))
        .map(|(_, s)| *s)
        .collect();
    let mut e = Estimator::new(&RobotConfig::reference(), PipelineKind::DEFAULT);
    let lossy: Vec<Output> = dropped.iter().map(|s| e.step(s)).collect();
    assert_eq!(e.stats().lost as usize, samples.len() - dropped.len());
    assert_eq!(e.stats().resets, 0);
    for o in lossy.iter().filter(|o| (3.0..5.0).contains(&o.contact.t_s)) {
        let k = o.contact.seq as usize;
        let (a, b) = (
            o.contact.from_left_m.expect("lossy"),
            full[k].contact.from_left_m.expect("full"),
        );
        assert!((a - b).abs() < 0.002, "seq {k}: {a} vs {b}");
    }
}

#[test]
fn wrapped_counters_do_not_disturb_the_estimate() {
    let samples = simulate(&Script::default());
    let full = run(&samples, PipelineKind::DEFAULT);
    let shifted: Vec<Sample> = samples
        .iter()
        .map(|s| Sample {
            seq: s.seq.wrapping_add(u32::MAX - 2500),
            t_us: s.t_us.wrapping_add(u32::MAX - 2_600_000),
            enc_l: s.enc_l.wrapping_add(i32::MAX - 300),
            enc_r: s.enc_r.wrapping_sub(i32::MAX - 300),
            ..*s
        })
        .collect();
    let wrapped = run(&shifted, PipelineKind::DEFAULT);
    for (a, b) in full.iter().zip(&wrapped) {
        assert_eq!(a.contact.from_left_m, b.contact.from_left_m);
        assert_eq!(a.torque.left, b.torque.left);
        assert_eq!(a.pose.x_m, b.pose.x_m);
        assert!((a.contact.t_s - b.contact.t_s).abs() < 1e-9);
        assert_eq!(a.contact.seq + u64::from(u32::MAX - 2500), b.contact.seq);
    }
}

#[test]
fn an_mbed_restart_resets_the_state() {
    let samples = simulate(&Script::default());
    let mut e = Estimator::new(&RobotConfig::reference(), PipelineKind::DEFAULT);
    let mut last = Output::default();
    for s in &samples[..3500] {
        last = e.step(s);
    }
    assert!(last.contact.in_contact);
    // The MBED restarts: counters from zero, robot at rest.
    for k in 0..100u32 {
        last = e.step(&Sample {
            seq: k,
            t_us: k * 1000,
            ..Sample::default()
        });
        assert!(!last.contact.in_contact);
    }
    assert_eq!(e.stats().resets, 1);
    assert!(last.contact.seq > 3500, "unwrapped seq stays monotonic");
}

#[test]
#[ignore = "diagnostic print"]
fn diag_print() {
    let script = Script {
        x_c_m: 0.08,
        ..Script::default()
    };
    let samples = simulate(&script);
    for p in PipelineKind::ALL {
        let outs = run(&samples, p);
        for o in outs.iter().step_by(50) {
            println!(
                "{p} t={:.3} F={:.3} in={} x={:?} tl={:.4} tr={:.4} v={:.3}",
                o.contact.t_s,
                o.contact.force_n,
                o.contact.in_contact,
                o.contact.from_left_m,
                o.torque.left.reaction_nm,
                o.torque.right.reaction_nm,
                o.pose.v_m_s
            );
        }
    }
}
