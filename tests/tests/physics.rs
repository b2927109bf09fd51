//! Physical facts about the estimator, checked on the simulated robot (`cpe_sim`), which shares
//! no model or observer code with the estimator. Each test can fail.

use cpe_estimator::core::PipelineKind;
use cpe_protocol::config::RobotConfig;
use cpe_tests::offline::{run_pipelines, run_scenario, score, Run};

fn contact_rows(run: &Run, from_s: f64) -> impl Iterator<Item = &cpe_sim::score::Row> {
    let onset = run
        .rows
        .iter()
        .find(|r| r.truth_in_contact)
        .map_or(f64::INFINITY, |r| r.t_s);
    run.rows
        .iter()
        .filter(move |r| r.truth_in_contact && r.truth_force_n > 2.0 && r.t_s >= onset + from_s)
}

/// The rows in true contact with `from_s ≤ t < to_s` (absolute times).
fn in_contact_between(
    run: &Run,
    from_s: f64,
    to_s: f64,
) -> impl Iterator<Item = &cpe_sim::score::Row> {
    run.rows
        .iter()
        .filter(move |r| r.truth_in_contact && r.t_s >= from_s && r.t_s < to_s)
}

fn mean_from_left(run: &Run, from_s: f64) -> f64 {
    let xs: Vec<f64> = contact_rows(run, from_s)
        .filter_map(|r| r.from_left_m)
        .collect();
    assert!(
        xs.len() > 1000,
        "{}: only {} positions",
        run.scenario,
        xs.len()
    );
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[test]
fn free_motion_is_never_flagged() {
    // Hard accelerations, spins on the spot, reversing and curves, no object.
    for run in run_pipelines(
        "free_motion",
        1,
        &[
            PipelineKind::DEFAULT,
            PipelineKind::Kalman,
            PipelineKind::Coupled,
        ],
        |_| {},
    )
    .expect("run")
    {
        let flagged = run.rows.iter().filter(|r| r.in_contact).count();
        assert_eq!(flagged, 0, "{}: {flagged} periods flagged", run.pipeline);
        assert_eq!(run.stats.contacts, 0);
        assert!(run.rows.iter().all(|r| r.from_left_m.is_none()));
    }
}

#[test]
fn a_centred_push_is_found_at_half_the_track() {
    let run = run_scenario("straight_center", 1, PipelineKind::DEFAULT).expect("run");
    let w = run.track_width_m;
    let x = mean_from_left(&run, 0.5);
    assert!(
        (x - w / 2.0).abs() < 0.005,
        "from_left {x} vs W/2 {}",
        w / 2.0
    );
}

#[test]
fn the_papers_case_is_0_215_from_left_and_0_16_from_right() {
    let run = run_scenario("straight_paper", 1, PipelineKind::DEFAULT).expect("run");
    let x = mean_from_left(&run, 0.5);
    assert!((x - 0.215).abs() < 0.005, "from_left {x}");
    assert!(
        (run.track_width_m - x - 0.16).abs() < 0.005,
        "from_right {}",
        run.track_width_m - x
    );
}

#[test]
fn wrapped_counters_do_not_disturb_the_estimate() {
    // `wrap` wraps seq, t_us and both encoders during the run, with the push at 0.22 m.
    let run = run_scenario("wrap", 1, PipelineKind::DEFAULT).expect("run");
    assert_eq!(run.stats.resets, 0, "a wrap must not restart the estimator");
    let s = score(&run);
    assert_eq!(s.contacts_detected, 1);
    assert!(s.median_mm.expect("positions") < 5.0, "{s:?}");
    assert!(s.p95_mm.expect("positions") < 10.0, "{s:?}");
}

#[test]
fn lost_samples_are_counted_and_bridged() {
    // The simulator drops samples; every seq gap is counted and none restarts the estimator.
    let run = run_scenario("straight_left", 1, PipelineKind::DEFAULT).expect("run");
    assert!(run.stats.lost > 0, "the scenario drops samples");
    assert_eq!(run.stats.resets, 0);
    let x = mean_from_left(&run, 0.5);
    assert!((x - 0.08).abs() < 0.005, "from_left {x}");
}

#[test]
fn paper_and_coupled_agree_on_a_straight_constant_speed_push() {
    let runs = run_pipelines(
        "straight_center",
        1,
        &[PipelineKind::Paper, PipelineKind::Coupled],
        |_| {},
    )
    .expect("run");
    let (p, c) = (mean_from_left(&runs[0], 1.0), mean_from_left(&runs[1], 1.0));
    assert!((p - c).abs() < 0.01, "paper {p} vs coupled {c}");
}

#[test]
fn the_default_pipeline_beats_the_paper_on_an_arc() {
    let runs = run_pipelines(
        "arc_1m",
        1,
        &[PipelineKind::Paper, PipelineKind::DEFAULT],
        |_| {},
    )
    .expect("run");
    let (p, d) = (score(&runs[0]), score(&runs[1]));
    let (pm, dm) = (p.median_mm.expect("paper"), d.median_mm.expect("default"));
    // arc_1m's box is 0.05 m deep and the contact starts on the arc, where the depth is not
    // observable: the default prior (0.15 ± 0.1 m) leaves about d·Δa·κ = 20 mm, which the
    // paper's 55 mm still exceeds by far — and std_m must say so.
    assert!(dm < pm / 2.0, "default {dm} mm vs paper {pm} mm");
    let w2 = d.within_2std.expect("a coverage");
    assert!(w2 >= 0.9, "only {w2} of the errors within 2 std_m");
}

#[test]
fn a_robot_standing_still_has_zero_reaction_torque() {
    // Every scenario starts with the robot at rest for 0.5 s; nothing touches it.
    for name in ["straight_paper", "free_motion", "coarse_encoder"] {
        let run = run_scenario(name, 3, PipelineKind::DEFAULT).expect("run");
        let still: Vec<_> = run
            .rows
            .iter()
            .filter(|r| r.t_s > 0.05 && r.t_s < 0.45)
            .collect();
        assert!(still.len() > 300);
        for r in still {
            assert!(
                !r.in_contact && r.from_left_m.is_none(),
                "{name} at {}",
                r.t_s
            );
            assert!(
                r.force_n.abs() < 0.5,
                "{name} at {}: force {} N",
                r.t_s,
                r.force_n
            );
        }
    }
}

/// Run the default pipeline over `samples`, returning (seq offset-free index, output).
fn estimate(
    cfg: &cpe_protocol::config::RobotConfig,
    samples: &[cpe_protocol::wire::Sample],
) -> Vec<cpe_estimator::core::Output> {
    let mut e = cpe_estimator::core::Estimator::new(cfg, PipelineKind::DEFAULT);
    samples.iter().map(|s| e.step(s)).collect()
}

#[test]
fn wrapping_the_counters_changes_nothing_but_seq() {
    let (cfg, samples) =
        cpe_tests::offline::scenario_samples("straight_paper", 1).expect("samples");
    let base = estimate(&cfg, &samples);
    // Shift every counter so that seq, t_us and both encoders wrap during the push.
    let k0 = samples.len() as u32 / 2;
    let s0 = samples[k0 as usize];
    let shifted: Vec<_> = samples
        .iter()
        .map(|s| cpe_protocol::wire::Sample {
            seq: s.seq.wrapping_add(u32::MAX - s0.seq),
            t_us: s.t_us.wrapping_add(u32::MAX - s0.t_us),
            enc_l: s.enc_l.wrapping_add(i32::MAX - s0.enc_l),
            enc_r: s.enc_r.wrapping_sub(s0.enc_r.wrapping_sub(i32::MIN)),
            ..*s
        })
        .collect();
    let wrapped = estimate(&cfg, &shifted);
    for (a, b) in base.iter().zip(&wrapped) {
        assert_eq!(a.contact.from_left_m, b.contact.from_left_m);
        assert_eq!(a.contact.in_contact, b.contact.in_contact);
        assert_eq!(a.torque.right.reaction_nm, b.torque.right.reaction_nm);
        assert_eq!(a.pose.x_m, b.pose.x_m);
        assert!((a.pose.t_s - b.pose.t_s).abs() < 1e-6);
    }
}

#[test]
fn losing_samples_barely_moves_the_estimate() {
    let (cfg, samples) = cpe_tests::offline::scenario_samples("straight_left", 2).expect("samples");
    let base = estimate(&cfg, &samples);
    // Drop one sample in 150 and a burst of 5 in the middle of the push.
    let mid = samples.len() / 2;
    let keep: Vec<usize> = (0..samples.len())
        .filter(|k| k % 150 != 7 && !(mid..mid + 5).contains(k))
        .collect();
    let lossy_in: Vec<_> = keep.iter().map(|&k| samples[k]).collect();
    let lossy = estimate(&cfg, &lossy_in);
    let mut compared = 0;
    for (out, &k) in lossy.iter().zip(&keep) {
        if let (Some(a), Some(b)) = (out.contact.from_left_m, base[k].contact.from_left_m) {
            if base[k].contact.t_s > 5.0 {
                assert!((a - b).abs() < 0.002, "sample {k}: {a} vs {b}");
                compared += 1;
            }
        }
    }
    assert!(compared > 3000, "{compared}");
}

/// Counts heap allocations per thread, to check that `Estimator::step` never allocates.
#[allow(unsafe_code)]
mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        pub static ALLOCS: Cell<u64> = const { Cell::new(0) };
    }

    pub struct Counting;

    // SAFETY: forwards every call to the system allocator unchanged; only counts.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCS.try_with(|a| a.set(a.get() + 1));
            // SAFETY: same contract as the caller's.
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: same contract as the caller's.
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            let _ = ALLOCS.try_with(|a| a.set(a.get() + 1));
            // SAFETY: same contract as the caller's.
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }
}

#[global_allocator]
static GLOBAL: counting::Counting = counting::Counting;

#[test]
fn the_per_sample_path_does_not_allocate() {
    // The counter itself works.
    let c0 = counting::ALLOCS.with(|a| a.get());
    std::hint::black_box(vec![0u8; 64]);
    assert!(
        counting::ALLOCS.with(|a| a.get()) > c0,
        "allocation counter is not counting"
    );
    // Contact, release, lost samples, wraps: `two_objects` and `wrap` cover every branch.
    for name in ["two_objects", "wrap"] {
        let (cfg, samples) = cpe_tests::offline::scenario_samples(name, 1).expect("samples");
        for p in PipelineKind::ALL {
            let mut e = cpe_estimator::core::Estimator::new(&cfg, p);
            let before = counting::ALLOCS.with(|a| a.get());
            let mut contacts = 0;
            for s in &samples {
                contacts += usize::from(e.step(s).contact.in_contact);
            }
            let after = counting::ALLOCS.with(|a| a.get());
            assert!(contacts > 1000, "{name}/{p}: the run must include contact");
            assert_eq!(
                after - before,
                0,
                "{name}/{p}: {} allocations in {} steps",
                after - before,
                samples.len()
            );
        }
    }
}

/// Seed 1 of scenario `name` through the default pipeline, with `tweak` applied to its config.
fn default_with(name: &str, tweak: impl Fn(&mut RobotConfig)) -> Run {
    run_pipelines(name, 1, &[PipelineKind::DEFAULT], tweak)
        .expect("run")
        .remove(0)
}

/// The default pipeline on `name` (seed 1) told its box's true depth (σ 10 mm) and
/// `object_floor_mu` = `floor_mu`, and with `bumper` its bumper's true friction (± 0.05).
fn box_told(name: &str, floor_mu: Option<f64>, bumper: bool) -> Run {
    let scenario = cpe_sim::scenario::Scenario::by_name(name).expect("registered");
    let depth_m = scenario.objects[0].depth_m;
    let mu_b = scenario.contact.bumper_friction;
    default_with(name, move |c| {
        c.estimator.object_depth_m = depth_m;
        c.estimator.object_depth_std_m = 0.01;
        c.estimator.object_floor_mu = floor_mu;
        if bumper {
            c.estimator.bumper_friction = Some(mu_b);
            c.estimator.bumper_friction_std = 0.05;
        }
    })
}

/// Mean signed error (estimate − truth) of the contact positions past `from_s` after the onset.
fn mean_signed_error(run: &Run, from_s: f64) -> f64 {
    let e = signed_errors(run, from_s);
    assert!(e.len() > 3000, "only {} positions", e.len());
    e.iter().sum::<f64>() / e.len() as f64
}

/// Signed errors (estimate − truth) of the contact positions past `from_s` after the onset.
fn signed_errors(run: &Run, from_s: f64) -> Vec<f64> {
    contact_rows(run, from_s)
        .filter_map(|r| Some(r.from_left_m? - r.truth_from_left_m?))
        .collect()
}

#[test]
fn on_a_straight_push_the_depth_prior_changes_nothing() {
    let runs: Vec<Run> = [0.05, 0.3]
        .iter()
        .map(|&a| {
            default_with("straight_left", |c| {
                c.estimator.object_depth_m = a;
                c.estimator.object_depth_std_m = a / 2.0;
            })
        })
        .collect();
    let (a, b) = (&runs[0].rows, &runs[1].rows);
    assert_eq!(a.len(), b.len());
    let positions = a.iter().filter(|r| r.from_left_m.is_some()).count();
    assert!(positions > 1000, "only {positions} positions");
    // The two priors differ by 0.25 m: on a 1 m arc that would move the estimate by ~50 mm.
    // On a straight push only the small yaw corrections of an off-centre push let it in.
    let mut diffs: Vec<f64> = a
        .iter()
        .zip(b)
        .filter_map(|(x, y)| Some((x.from_left_m? - y.from_left_m?).abs()))
        .collect();
    assert!(diffs.len() > 1000, "only {} positions", diffs.len());
    let median = cpe_sim::score::median(&mut diffs).expect("a median");
    assert!(
        median < 5e-4,
        "the depth prior moved a straight push by {median} m (median)"
    );
}

#[test]
fn on_an_arc_with_a_known_depth_the_estimate_is_unbiased() {
    // arc_1m5_box15: a box of half-depth 0.15 m (μ 0.3) on a 1.5 m arc. Told the box (its depth,
    // and a guess of its floor friction, as a lab that knows its boxes would set them), the
    // curve correction leaves only what it does not model:
    // * the box's centripetal force m·v²·κ against its floor friction μ·m·g shifts the estimate
    //   by d·v²κ/(μg) = 0.2·0.25²/1.5/(0.3·9.81) = 2.8 mm; with `object_floor_mu` = 0.4 the
    //   estimator models it, which leaves 0.7 mm (without it the bias is 4.1 mm in all);
    // * the box's centre line is λ·T(a) ≈ 44 mm off the centre of pressure, where the curve
    //   factor takes its lateral offset (about 3 % of it, 1.4 mm), and the worn robot's own
    //   model error.
    // Told a wrong depth (0.05 m, held tight), a bias of about d·Δa·κ = 0.2·0.1/1.5 = 13 mm
    // more appears, so the test can tell.
    let mean_err = |depth: f64| {
        let run = default_with("arc_1m5_box15", |c| {
            c.estimator.object_depth_m = depth;
            c.estimator.object_depth_std_m = 0.005;
            c.estimator.object_floor_mu = Some(0.4);
        });
        mean_signed_error(&run, 3.0)
    };
    let known = mean_err(0.15);
    let wrong = mean_err(0.05);
    eprintln!("mean signed error: true depth {known} m, wrong depth {wrong} m");
    assert!(known.abs() < 0.003, "bias with the true depth: {known} m");
    assert!(
        (wrong - known).abs() > 0.008,
        "a wrong depth should bias: {wrong} vs {known} m"
    );
}

#[test]
fn through_an_s_curves_change_of_direction_the_box_inertia_is_carried() {
    // s_curve_2m_box20 (tuning set): an R 2 m S-curve whose yaw rate goes from +v/R to −v/R over
    // 8–9.5 s, ω̇ = −0.1 rad/s², with a 4 kg box of half-depth 0.2 m (μ 0.4). The true contact
    // moves by 0.1 m along the bumper as the curve factor changes sign. Told the box, so that
    // the depth is not what is measured, the quasi-static model misses its inertia there: its
    // centre is accelerated sideways by (d + a)·ω̇ against a push of μ·m·g, a curve factor
    // ω̇/(μ·g) = −0.025 1/m more (λ' in `box_lambda`), which moves the torques' moment by about
    // (d·(d + a) + T(a))·0.025 ≈ 4 mm. Measured 2026-12-24, seed 1, 8–10 s: mean |error|
    // 4.1 mm with it, 7.1 mm without (λ' = λ), peaks 9 and 13 mm.
    let run = box_told("s_curve_2m_box20", Some(0.4), false);
    let turn: Vec<f64> = in_contact_between(&run, 8.0, 10.0)
        .filter_map(|r| Some(r.from_left_m? - r.truth_from_left_m?))
        .collect();
    assert!(turn.len() > 1500, "only {} positions", turn.len());
    let mean_abs = turn.iter().map(|e| e.abs()).sum::<f64>() / turn.len() as f64;
    eprintln!("change of direction (8–10 s): mean |error| {mean_abs} m");
    assert!(
        mean_abs < 0.005,
        "mean |error| {mean_abs} m through the change of direction"
    );
}

#[test]
fn on_a_constant_arc_the_std_grows_with_the_depth_spread() {
    // Late in a constant arc only x_c + k·a is measured; std_m must carry d·σ_a·|κ|.
    let late_std = |sigma_a: f64| {
        let run = default_with("arc_2m5_box30", |c| {
            c.estimator.object_depth_std_m = sigma_a;
        });
        let mut s: Vec<f64> = in_contact_between(&run, 8.0, 11.5)
            .filter_map(|r| r.std_m)
            .collect();
        assert!(s.len() > 1000, "only {} stds", s.len());
        cpe_sim::score::median(&mut s).expect("a median")
    };
    let (narrow, wide) = (late_std(0.02), late_std(0.2));
    // d·σ_a·|κ| = 0.2·0.2/2.5 = 16 mm for the wide prior.
    assert!(wide > 0.006, "wide prior: std {wide} m");
    assert!(wide > 2.0 * narrow, "std {wide} vs {narrow} m");
}

#[test]
fn a_sliding_contact_is_tracked_within_its_stated_std() {
    // slide_1m (tuning set): the box slides outwards along a plastic bumper on a 1 m arc, by
    // several centimetres. A filter that holds the contact still (no slide detection) lags by
    // centimetres; the default one follows it, and its std covers the error it has.
    let run = run_scenario("slide_1m", 1, PipelineKind::DEFAULT).expect("run");
    let rows: Vec<_> = contact_rows(&run, 3.0)
        .filter(|r| r.from_left_m.is_some() && r.truth_from_left_m.is_some())
        .collect();
    assert!(rows.len() > 3000, "only {} positions", rows.len());
    let truth: Vec<f64> = rows.iter().filter_map(|r| r.truth_from_left_m).collect();
    let travel = truth.iter().cloned().fold(f64::MIN, f64::max)
        - truth.iter().cloned().fold(f64::MAX, f64::min);
    assert!(travel > 0.03, "the contact slides: {travel} m");
    let mut errs: Vec<f64> = rows
        .iter()
        .filter_map(|r| Some((r.from_left_m? - r.truth_from_left_m?).abs()))
        .collect();
    let within_2std = rows
        .iter()
        .filter(|r| {
            let (x, t, s) = (
                r.from_left_m.unwrap_or(0.0),
                r.truth_from_left_m.unwrap_or(0.0),
                r.std_m.unwrap_or(0.0),
            );
            (x - t).abs() <= 2.0 * s
        })
        .count() as f64
        / rows.len() as f64;
    let median = cpe_sim::score::median(&mut errs).expect("a median");
    eprintln!("slide travel {travel} m, median error {median} m, within ±2σ {within_2std}");
    assert!(
        median < 0.015,
        "median error {median} m while sliding {travel} m"
    );
    assert!(
        within_2std > 0.9,
        "only {within_2std} of the errors within ±2 std"
    );
}

#[test]
fn a_steady_slide_is_followed_without_lag() {
    // slide_1m (tuning set) slides at about 23 mm/s for seven seconds. The moment (the torques'
    // difference, which places the contact) is a faster random walk in the Kalman filter than
    // the force: with the force's own rate the position lagged by 0.4 s, about 9 mm all along.
    let fast = mean_signed_error(&default_with("slide_1m", |_| {}), 1.0);
    let slow = mean_signed_error(
        &default_with("slide_1m", |c| {
            c.estimator.kalman_moment_rw_nm2_s = c.estimator.kalman_torque_rw_nm2_s;
        }),
        1.0,
    );
    eprintln!("mean signed error while sliding: {fast} m; with the force's random walk {slow} m");
    assert!(
        fast.abs() < 0.003,
        "the estimate lags the slide by {fast} m"
    );
    assert!(
        slow.abs() > 2.0 * fast.abs(),
        "the scenario does not show the lag: {slow} m vs {fast} m"
    );
}

#[test]
fn a_told_depth_follows_a_slide_once_the_bumper_friction_is_told() {
    // slide_1m (tuning set), its box's depth told (σ 10 mm). The box slides because it needs
    // more lateral force than the bumper can carry, λ·(d + a) ≈ 0.3 against μ_b = 0.25: the
    // bumper then carries exactly μ_b of the push. With the depth held tight and the bumper not
    // modelled, the estimate is off by centimetres while std_m claims millimetres (the default
    // free depth hides this by absorbing the slide). Told the bumper's friction (± 0.05), the
    // lateral force saturates there and the contact has a velocity state: the slide is followed
    // and std_m carries d·σ_μ.
    let (without, with) = (
        box_told("slide_1m", None, false),
        box_told("slide_1m", None, true),
    );
    let (bias_without, bias_with) = (
        mean_signed_error(&without, 1.0),
        mean_signed_error(&with, 1.0),
    );
    let (s_without, s_with) = (score(&without), score(&with));
    eprintln!(
        "slide_1m, depth told: bias {bias_without} m, ±2σ {:?}; with the bumper's friction: \
         bias {bias_with} m, median {:?} mm, ±1σ {:?}, ±2σ {:?}",
        s_without.within_2std, s_with.median_mm, s_with.within_1std, s_with.within_2std
    );
    assert!(
        bias_without.abs() > 0.015 && s_without.within_2std.expect("scored") < 0.5,
        "the scenario does not show the failure: bias {bias_without} m"
    );
    assert!(
        bias_with.abs() < 0.003,
        "bias {bias_with} m with the bumper told"
    );
    assert!(s_with.median_mm.expect("scored") < 3.0, "{s_with:?}");
    assert!(s_with.within_2std.expect("scored") >= 0.9, "{s_with:?}");
}

#[test]
fn a_still_contact_stays_still_when_the_bumper_friction_is_told() {
    // arc_2m (tuning set), its box told (depth and floor friction): the box needs a lateral
    // force of about κ·(d + a) = (0.2 + 0.15)/2 = 0.18 of the push, under what its bumper
    // carries, so it does not slide. Told the bumper's friction, the contact gets a speed along
    // the bumper, but that speed may only walk while the lateral force is saturated: here it
    // never is, and the estimate is as steady as without the bumper told (p95 3.65 mm both).
    // With the speed walking at every sample, as before 2026-12-24, the p95 was 5.31 mm.
    let (without, with) = (
        score(&box_told("arc_2m", Some(0.4), false)),
        score(&box_told("arc_2m", Some(0.4), true)),
    );
    eprintln!("arc_2m, depth told: {without:?}; with the bumper's friction: {with:?}");
    let (p95_without, p95_with) = (
        without.p95_mm.expect("scored"),
        with.p95_mm.expect("scored"),
    );
    assert!(
        p95_with <= 1.1 * p95_without + 0.2,
        "p95 {p95_with} mm with the bumper told, {p95_without} mm without"
    );
    assert!(
        with.median_mm.expect("scored") <= 1.1 * without.median_mm.expect("scored") + 0.2,
        "{with:?} against {without:?}"
    );
}

#[test]
fn on_an_arc_the_force_magnitude_carries_the_lateral_friction() {
    // arc_1m5_box15 with its depth known: on the 1.5 m arc the box's floor friction pulls
    // sideways by about κ·(d + a) = (0.2 + 0.15)/1.5 = 0.23 of the push, so the contact force is
    // about 2.7 % larger than the push along the heading that the wheels' sum measures.
    let run = default_with("arc_1m5_box15", |c| {
        c.estimator.object_depth_m = 0.15;
        c.estimator.object_depth_std_m = 0.005;
    });
    let rel = |pick: &dyn Fn(&cpe_sim::score::Row) -> Option<f64>| {
        let mut e: Vec<f64> = contact_rows(&run, 1.0)
            .filter_map(|r| Some((pick(r)? - r.truth_force_n).abs() / r.truth_force_n))
            .collect();
        assert!(e.len() > 3000, "only {} forces", e.len());
        cpe_sim::score::median(&mut e).expect("a median")
    };
    let push = rel(&|r| Some(r.force_n));
    let magnitude = rel(&|r| r.force_magnitude_n);
    eprintln!("median force error: push {push}, magnitude {magnitude}");
    assert!(push > 0.02, "the arc shows no lateral force: {push}");
    assert!(magnitude < 0.01, "force magnitude off by {magnitude}");
}

#[test]
fn on_a_fast_arc_std_m_carries_the_unmodelled_centripetal_lever() {
    // arc_2m5_box30 (tuning set): a 0.3 m deep box, 1.5σ off the depth prior, pushed at 0.3 m/s
    // round a 2.5 m arc, with the config that `calibrate` finds for its robot. The depth cannot
    // be seen on a constant arc, so the error is the lever's: the depth's, and the box's
    // centripetal force m·v·ω, which the default config does not model and which lengthens
    // the lever by v²/(μ·g) ≈ 23 mm. With std_m carrying the depth's σ alone, 64 % of the
    // errors were within ±2σ (seed 1); with the centripetal lever in it, 95 %.
    //
    // What makes the case is the truth, checked on the scenario itself (not on the estimate's
    // error, which may shrink as the estimator gets better): a box far from the depth prior that
    // the config is not told about, and no `object_floor_mu`, so the lever is unmodelled.
    let cfg = cpe_tests::offline::calibrated_config("arc_2m5_box30", 1)
        .expect("calibrate")
        .expect("a calibration run");
    let plan = cpe_sim::scenario::Scenario::by_name("arc_2m5_box30").expect("registered");
    let prior = cpe_protocol::config::EstimatorConfig::default();
    let depth_z = (plan.objects[0].depth_m - prior.object_depth_m) / prior.object_depth_std_m;
    assert!(
        depth_z >= 1.5 - 1e-9,
        "the box is within the prior ({depth_z:.2}σ)"
    );
    assert_eq!(cfg.estimator.object_floor_mu, None, "the lever is modelled");
    assert_eq!(
        cfg.estimator.object_depth_m, prior.object_depth_m,
        "told the depth"
    );
    let run = default_with("arc_2m5_box30", |c| *c = cfg.clone());
    let s = score(&run);
    eprintln!(
        "arc_2m5_box30, calibrated: median {:?} mm, ±1σ {:?}, ±2σ {:?}",
        s.median_mm, s.within_1std, s.within_2std
    );
    assert!(s.within_2std.expect("scored") >= 0.9, "{s:?}");
}

#[test]
fn a_torque_ratio_error_is_carried_into_the_std() {
    // kt_push_tuning (tuning set): the kt robot's torque constants differ from its config by
    // several percent, in opposite directions, which moves the estimate at x by x(W − x)/W·Δε,
    // a bias of millimetres that no averaging removes. With the default `torque_ratio_std`
    // (5 %) std_m covers it; without the term (0), the filter's own std is far too small.
    let within_2std = |sigma: f64| {
        let run = default_with("kt_push_tuning", |c| {
            c.estimator.torque_ratio_std = sigma;
        });
        let s = score(&run);
        eprintln!(
            "torque_ratio_std {sigma}: median {:?} mm, within ±1σ {:?}, ±2σ {:?}",
            s.median_mm, s.within_1std, s.within_2std
        );
        s.within_2std.expect("scored")
    };
    let default = cpe_protocol::config::EstimatorConfig::default().torque_ratio_std;
    let (with, without) = (within_2std(default), within_2std(0.0));
    assert!(with >= 0.9, "with the ratio term: {with} within ±2 std");
    assert!(without < 0.5, "without it: {without} within ±2 std");
}

#[test]
fn a_contact_that_moves_at_a_curvature_change_is_followed_and_teaches_the_depth() {
    // s_curve (tuning set): as the robot turns into each arc, the contact moves along the bumper
    // by 2–3 cm, just where the curvature changes. That move is the box's physics, not noise:
    // the bumper turns the box by a lateral force at a lever a behind its centre and holds its
    // floor friction torque, and both move the centre of pressure by λ·(a·(d + a) + ρ²)
    // (ESTIMATOR.md, "The box on a curve"). Read as depth alone (the filter before), the move
    // sent the depth to 0.33 m (true 0.1 m) and left the position 15 mm off; with only process
    // noise for it, the position followed but the depth stayed 127 mm off and the median error
    // was 8.6 mm. Modelled, the same move places the contact and teaches the depth.
    let run = run_scenario("s_curve", 1, PipelineKind::DEFAULT).expect("run");
    let s = score(&run);
    eprintln!(
        "s_curve: median {:?} mm, p95 {:?} mm, within ±1σ {:?}, ±2σ {:?}, depth error {:?} mm",
        s.median_mm, s.p95_mm, s.within_1std, s.within_2std, s.depth_median_mm
    );
    let within_2std = s.within_2std.expect("scored");
    assert!(within_2std >= 0.9, "only {within_2std} within ±2 std");
    let median = s.median_mm.expect("scored");
    assert!(median < 5.0, "median error {median} mm");
    let depth_err = s.depth_median_mm.expect("a depth estimate");
    assert!(depth_err < 70.0, "the depth is {depth_err} mm off (median)");
}

#[test]
fn on_a_constant_arc_the_impact_teaches_no_depth() {
    // arc_1m8_box28 (tuning set): a deep box (half-depth 0.28 m) met left of centre on a constant
    // 1.8 m arc. The off-centre impact yaws the robot and its controller turns it back, so the
    // curvature changes for about half a second; but the box is being struck and turned onto
    // the bumper then, not carried round a curve, and its centre of pressure follows only part
    // of the modelled move (`COP_SETTLE_S`). On a constant arc nothing else can teach the depth,
    // so its σ must stay near the prior's, and std_m must cover the bias that the prior leaves
    // (d·Δa·κ ≈ 0.2·0.13/1.8 = 14 mm). With the full move modelled from the first sample, the
    // depth's σ fell to 0.080 m and only 29 % of the errors were within ±2 std_m.
    let run = run_scenario("arc_1m8_box28", 1, PipelineKind::DEFAULT).expect("run");
    let prior = cpe_protocol::config::EstimatorConfig::default().object_depth_std_m;
    let mut depth_std: Vec<f64> = contact_rows(&run, 1.0)
        .filter_map(|r| r.object_depth_std_m)
        .collect();
    assert!(depth_std.len() > 3000, "only {} depths", depth_std.len());
    let depth_std = cpe_sim::score::median(&mut depth_std).expect("a median");
    let s = score(&run);
    eprintln!(
        "arc_1m8_box28: depth σ {depth_std} m (prior {prior}), median {:?} mm, within ±1σ {:?}, ±2σ {:?}",
        s.median_mm, s.within_1std, s.within_2std
    );
    assert!(
        depth_std > 0.9 * prior,
        "the depth's σ fell to {depth_std} m on a constant arc (prior {prior} m)"
    );
    let within_2std = s.within_2std.expect("scored");
    assert!(within_2std >= 0.9, "only {within_2std} within ±2 std");
}

#[test]
fn a_slide_that_stops_is_held_still_once_the_bumper_friction_is_told() {
    // slide_1m (tuning set) with its arc cut short: on the R 1 m arc (3.5–7 s) the box slides
    // along the bumper, the path then straightens (7–8 s) and the box is pushed straight, held
    // by the bumper. Told the box and the bumper's friction, the contact has a speed along the
    // bumper that walks only while the lateral force is saturated; out of saturation it keeps
    // its value and covariance, so the measurements must bring it back to zero. Measured
    // 2026-12-24, seed 1: the estimate undershoots by about 5 mm at 8.5–9.5 s and is back by
    // 10 s (10–12 s: mean error −1.0 mm, drift 1.4 mm, all within ±2σ). With the speed held
    // out of saturation and never corrected (its covariance zeroed), −14 mm and 22 %.
    use cpe_sim::scenario::{Profile, Scenario};
    let mut s = Scenario::by_name("slide_1m").expect("registered");
    let (v, w) = (0.25, -0.25);
    s.profile = Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (2.5, v, 0.0),
        (3.5, v, w),
        (7.0, v, w),
        (8.0, v, 0.0),
        (12.0, v, 0.0),
        (13.0, 0.0, 0.0),
        (13.3, 0.0, 0.0),
        (14.0, -0.1, 0.0),
        (14.8, 0.0, 0.0),
    ]);
    let (depth_m, mu_b) = (s.objects[0].depth_m, s.contact.bumper_friction);
    let run = cpe_tests::offline::run_scenario_value(s, 1, &[PipelineKind::DEFAULT], |c| {
        c.estimator.object_depth_m = depth_m;
        c.estimator.object_depth_std_m = 0.01;
        c.estimator.bumper_friction = Some(mu_b);
        c.estimator.bumper_friction_std = 0.05;
    })
    .remove(0);
    let window = |from_s, to_s| in_contact_between(&run, from_s, to_s);
    let span = |xs: Vec<f64>| {
        let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        hi - lo
    };
    // The scenario: the box slides on the arc, and is still once the path is straight.
    let slid = span(
        window(5.5, 7.0)
            .filter_map(|r| r.truth_from_left_m)
            .collect(),
    );
    let still = span(
        window(9.0, 12.0)
            .filter_map(|r| r.truth_from_left_m)
            .collect(),
    );
    let (errors, within_2std): (Vec<f64>, Vec<bool>) = window(10.0, 12.0)
        .filter_map(|r| {
            let e = r.from_left_m? - r.truth_from_left_m?;
            Some((e, e.abs() <= 2.0 * r.std_m?))
        })
        .unzip();
    let est = |t_s: f64| {
        window(t_s, t_s + 0.1)
            .find_map(|r| r.from_left_m)
            .expect("an estimate")
    };
    let drift = est(12.0 - 0.1) - est(10.0);
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let covered = within_2std.iter().filter(|&&c| c).count() as f64 / within_2std.len() as f64;
    eprintln!(
        "slide then stick: truth slid {slid} m, then moved {still} m; after the stop mean \
         error {mean} m, drift {drift} m, ±2σ {covered}"
    );
    assert!(
        slid > 0.025 && still < 0.005,
        "the scenario: slid {slid} m, then {still} m"
    );
    assert!(errors.len() > 1500, "only {} estimates", errors.len());
    assert!(
        mean.abs() < 0.002,
        "mean error {mean} m after the slide stopped"
    );
    assert!(
        drift.abs() < 0.003,
        "the estimate drifts {drift} m on a still contact"
    );
    assert!(
        covered >= 0.95,
        "only {covered} within ±2σ after the slide stopped"
    );
}
