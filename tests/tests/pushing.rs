//! The pusher closing the loop on the simulated robot, in-process (no Zenoh): facts about the
//! box's true motion that would fail if the pusher ignored the estimate, never re-centred or
//! re-acquired a box, or kept driving without one. Release only: each trial simulates 10–25 s at
//! 20 kHz. The harness is `cpe_tools::pushing` (the pushing benchmark's).

use cpe_protocol::push::PushMode;
use cpe_tools::pushing::{run_trial, Controller, PathSpec, RunOptions, TrialSpec, SUCCESS_FINAL_M};

/// A 3 kg box, half-depth 0.1 m, 0.2 m wide, μ 0.4 on the floor and 0.3 on the bumper, centred,
/// square; the worn robot; 0.3 m of approach.
fn trial(id: usize, path: PathSpec) -> TrialSpec {
    TrialSpec {
        id,
        path,
        robot: "worn".into(),
        depth_m: 0.1,
        width_m: 0.2,
        mass_kg: 3.0,
        floor_mu: 0.4,
        bumper_mu: 0.3,
        offset_m: 0.0,
        yaw_rad: 0.0,
        gap_m: 0.3,
        seed: 7000 + id as u64,
    }
}

fn straight() -> PathSpec {
    PathSpec::Straight { length_m: 3.0 }
}

fn arc() -> PathSpec {
    PathSpec::Arc {
        radius_m: 1.5,
        angle_deg: 90.0,
        lead_m: 0.3,
    }
}

#[test]
fn an_estimate_biased_by_30_mm_pushes_the_box_off_its_path() {
    for (spec, min_growth_m) in [(trial(1, straight()), 0.015), (trial(2, arc()), 0.01)] {
        let fair = run_trial(&spec, Controller::Cpe, &RunOptions::default()).expect("trial");
        let biased = run_trial(
            &spec,
            Controller::Cpe,
            &RunOptions {
                contact_bias_m: 0.03,
                ..RunOptions::default()
            },
        )
        .expect("trial");
        eprintln!(
            "{}: RMS lateral {:.1} → {:.1} mm with the bias",
            spec.path.label(),
            fair.rms_lateral_m * 1e3,
            biased.rms_lateral_m * 1e3
        );
        assert!(fair.success, "the fair run succeeds: {fair:?}");
        // The pusher believes the box 30 mm to the right of where it is and steers it 30 mm to
        // the left of the path: the true path error grows by about that.
        assert!(
            biased.rms_lateral_m > fair.rms_lateral_m + min_growth_m,
            "{}: RMS lateral {:.1} mm fair, {:.1} mm biased",
            spec.path.label(),
            fair.rms_lateral_m * 1e3,
            biased.rms_lateral_m * 1e3
        );
    }
}

#[test]
fn a_box_pushed_off_centre_on_a_straight_path_is_brought_back_to_the_middle_band() {
    // A narrow box (its face fits on the bumper) 0.21 m left of the bumper's centre: outside
    // the 0.2 m middle band.
    let spec = TrialSpec {
        width_m: 0.15,
        offset_m: 0.21,
        ..trial(3, straight())
    };
    let r = run_trial(&spec, Controller::Cpe, &RunOptions::default()).expect("trial");
    eprintln!(
        "off-centre: {} recoveries, the contact ends {:?} m from the centre",
        r.recoveries, r.end_offset_m
    );
    assert!(r.recoveries >= 1, "a recovery re-centred it: {r:?}");
    let end = r.end_offset_m.expect("a contact at the end");
    assert!(
        end < 0.15,
        "the true contact ends {:.0} mm from the bumper's centre",
        end * 1e3
    );
    assert!(r.success && r.mode == PushMode::Done, "{r:?}");
}

#[test]
fn a_lost_box_is_reacquired() {
    // The contact estimate vanishes for 0.4 s mid-push: the pusher backs off (the true contact
    // opens), re-approaches the box where it estimated it, touches it again and finishes.
    let spec = trial(4, straight());
    let r = run_trial(
        &spec,
        Controller::Cpe,
        &RunOptions {
            contact_dropout_s: Some((6.0, 6.4)),
            ..RunOptions::default()
        },
    )
    .expect("trial");
    eprintln!(
        "lost: {} recoveries, re-acquired {}, out of contact {:.2} s, final {:.3} m",
        r.recoveries, r.reacquired, r.longest_gap_s, r.final_m
    );
    assert!(r.recoveries >= 1, "{r:?}");
    assert!(r.reacquired >= 1, "the true contact came back: {r:?}");
    assert!(
        r.longest_gap_s > 0.2 && r.longest_gap_s < 2.0,
        "out of contact for {:.2} s",
        r.longest_gap_s
    );
    assert!(r.success, "it still reaches the end: {r:?}");
    assert!(r.final_m < SUCCESS_FINAL_M);
}

#[test]
fn with_no_box_ahead_the_approach_fails_and_the_robot_stops() {
    // The box stands 1 m beside the path's start: the approach along the path meets nothing.
    let spec = TrialSpec {
        offset_m: 1.0,
        ..trial(5, straight())
    };
    let r = run_trial(&spec, Controller::Cpe, &RunOptions::default()).expect("trial");
    assert_eq!(r.mode, PushMode::Failed, "{r:?}");
    assert!(!r.success);
    assert!(
        r.time_s < 10.0,
        "it gave up after {:.1} s, not at the timeout",
        r.time_s
    );
    assert!(
        r.end_speed_m_s.abs() < 0.01,
        "and the robot stands still: {:.3} m/s",
        r.end_speed_m_s
    );
}
