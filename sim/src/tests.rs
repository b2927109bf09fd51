//! Physical and stream facts about the simulator itself (not about any estimator).

use super::*;
use cpe_protocol::wire::{Frame, LineDecoder, Sample};

const SEED: u64 = 7;

fn run(name: &str, seed: u64) -> (Vec<SimOutput>, Simulator) {
    let mut sim = Simulator::new(name, seed).expect("known scenario");
    let mut out = Vec::new();
    while let Some(o) = sim.next_sample() {
        out.push(o);
    }
    (out, sim)
}

fn window(out: &[SimOutput], t0: f64, t1: f64) -> Vec<&SimOutput> {
    out.iter()
        .filter(|o| o.truth.t_s >= t0 && o.truth.t_s <= t1)
        .collect()
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    assert!(n > 0, "empty window");
    s / n as f64
}

fn decode(bytes: &[u8]) -> (Vec<Sample>, LineDecoder) {
    let mut d = LineDecoder::new();
    d.extend(bytes);
    let mut samples = Vec::new();
    while let Some(f) = d.next_frame() {
        if let Frame::Sample(s) = f {
            samples.push(s);
        }
    }
    (samples, d)
}

fn capture(name: &str, seed: u64) -> (Vec<u8>, Vec<u8>, SimSummary) {
    let (mut wire, mut truth) = (Vec::new(), Vec::new());
    let summary = write_capture(name, seed, &mut wire, &mut truth).expect("capture");
    (wire, truth, summary)
}

#[test]
fn unknown_scenario_is_an_error_that_lists_the_names() {
    let err = Simulator::new("nope", 1).expect_err("unknown").to_string();
    for name in scenario_names() {
        assert!(err.contains(name), "{err} lists {name}");
    }
    assert!(scenario_names().len() >= 14);
}

#[test]
fn at_rest_with_zero_reference_nothing_moves() {
    let (out, _) = run("free_motion", SEED);
    let rest = window(&out, 0.0, 0.45);
    assert!(rest.len() > 400);
    let first = rest[0].detail.formed;
    for o in &rest {
        let s = o.detail.formed;
        assert_eq!(
            (s.enc_l, s.enc_r),
            (first.enc_l, first.enc_r),
            "encoders still"
        );
        assert_eq!((s.iref_l_ma, s.iref_r_ma), (0, 0), "zero current reference");
        assert_eq!(
            (o.truth.x_m, o.truth.y_m, o.truth.heading_rad),
            (0.0, 0.0, 0.0)
        );
        // Only sensor noise on the measured current (5 mA, 1σ).
        assert!(s.i_l_ma.abs() < 40 && s.i_r_ma.abs() < 40);
    }
}

#[test]
fn straight_free_motion_keeps_heading_and_equal_counts() {
    let (out, sim) = run("straight_center", SEED);
    let cpr = f64::from(sim.scenario().truth.left.counts_per_rev);
    let r = sim.scenario().truth.wheel_radius_m;
    let first = out[0].detail.formed;
    let before_contact = window(&out, 0.0, 3.9);
    let last = before_contact.last().expect("samples");
    assert!(last.truth.x_m > 0.5, "it moved: x = {}", last.truth.x_m);
    for o in &before_contact {
        let s = o.detail.formed;
        let dl = s.enc_l.wrapping_sub(first.enc_l);
        let dr = s.enc_r.wrapping_sub(first.enc_r);
        assert!(
            (dl - dr).abs() <= 1,
            "left {dl} right {dr} counts at {}",
            o.truth.t_s
        );
        assert!(
            o.truth.heading_rad.abs() < 1e-6,
            "heading {}",
            o.truth.heading_rad
        );
        assert!(!o.truth.in_contact);
        let want = o.truth.x_m / (std::f64::consts::TAU * r) * cpr;
        assert!(
            (f64::from(dl) - want).abs() <= 1.5,
            "counts {dl} for {want}"
        );
    }
}

#[test]
fn arcs_follow_their_radius() {
    for (name, radius_m) in [("arc_1m", 1.0), ("arc_2m", -2.0)] {
        let (out, _) = run(name, SEED);
        let w = window(&out, 6.0, 11.0);
        let path_m: f64 = w
            .windows(2)
            .map(|p| (p[1].truth.x_m - p[0].truth.x_m).hypot(p[1].truth.y_m - p[0].truth.y_m))
            .sum();
        let turn_rad = w[w.len() - 1].truth.heading_rad - w[0].truth.heading_rad;
        let measured = path_m / turn_rad;
        assert!(
            (measured / radius_m - 1.0).abs() < 0.05,
            "{name}: radius {measured:.3} m, want {radius_m}"
        );
        assert!(
            w.iter().all(|o| o.truth.in_contact),
            "{name} pushes along the arc"
        );
    }
}

#[test]
fn steady_straight_push_force_is_mu_m_g_at_the_true_point() {
    for (name, from_left_m) in [("straight_center", 0.1875), ("straight_paper", 0.215)] {
        let (out, _) = run(name, SEED);
        let w = window(&out, 7.0, 11.0);
        assert!(w.iter().all(|o| o.truth.in_contact), "{name}: in contact");
        let want_n = 0.4 * 3.0 * plant::GRAVITY_M_S2;
        let f = mean(w.iter().map(|o| o.truth.force_n));
        assert!(
            (f / want_n - 1.0).abs() < 0.02,
            "{name}: force {f} vs {want_n}"
        );
        for o in &w {
            let x = o.truth.from_left_m.expect("position in contact");
            assert!((x - from_left_m).abs() < 1e-3, "{name}: from_left {x}");
            assert!(
                o.detail.force_y_n.abs() < 0.05 * want_n,
                "no lateral force when straight"
            );
        }
    }
}

#[test]
fn heavy_object_needs_its_friction_force() {
    let (out, _) = run("heavy", SEED);
    let f = mean(window(&out, 7.0, 11.0).iter().map(|o| o.truth.force_n));
    let want_n = 0.5 * 12.0 * plant::GRAVITY_M_S2;
    assert!((f / want_n - 1.0).abs() < 0.02, "force {f} vs {want_n}");
}

#[test]
fn contact_onset_is_a_force_transient() {
    let (_, sim) = run("straight_center", SEED);
    let c = &sim.contacts()[0];
    let steady_n = 0.4 * 3.0 * plant::GRAVITY_M_S2;
    assert!(
        c.peak_force_n > 3.0 * steady_n,
        "peak {} vs steady {steady_n}",
        c.peak_force_n
    );
    assert!(
        (c.start_t_s - 4.0).abs() < 0.1,
        "contact at {}",
        c.start_t_s
    );
}

#[test]
fn object_friction_on_curves_pushes_sideways_as_physics_predicts() {
    // docs/physics.md §2: the object's friction opposes the velocity of its centre, which on a curve
    // has the lateral part ω·d in the body frame. The force on the robot then has
    // f_y/F = −ω·d/|v_p|, and eq. (7) on its torques would read x̂ = x_c − d·f_y/F.
    for name in ["arc_1m", "arc_2m"] {
        let (out, sim) = run(name, SEED);
        let d = sim.scenario().truth.bumper_offset_m;
        let half = 0.5 * sim.scenario().truth.track_width_m;
        let plan = sim.scenario().objects[0];
        let (m, mu_g) = (plan.mass_kg, plan.floor_mu * plant::GRAVITY_M_S2);
        let (mut got_sum, mut want_sum, mut n) = (0.0, 0.0, 0.0);
        for o in window(&out, 7.0, 11.0) {
            let x_c = o.truth.from_left_m.expect("in contact");
            let y_c = half - x_c;
            let w = o.detail.omega_rad_s;
            // Velocity of the object's centre (held at the bumper point), body frame.
            let (vx, vy) = (o.detail.v_m_s - w * y_c, w * d);
            let speed = vx.hypot(vy);
            // Force on the robot = −(floor friction + centripetal inertia of the object).
            let want_fy = -(m * w * vx + m * mu_g * vy / speed);
            got_sum += o.detail.force_y_n;
            want_sum += want_fy;
            n += 1.0;
            assert_eq!(
                o.detail.force_y_n.signum(),
                -w.signum(),
                "{name}: lateral force against the turn at {}",
                o.truth.t_s
            );
            // Eq. (7) on the true wheel reaction torques is biased by −d·f_y/F, towards the
            // outside of the turn.
            let (fx, fy) = (o.detail.force_x_n, o.detail.force_y_n);
            let m_z = d * fy - y_c * fx;
            let tau_r = -(fx / 2.0 + m_z / (2.0 * half));
            let tau_l = -(fx / 2.0 - m_z / (2.0 * half));
            let x_hat = tau_r * 2.0 * half / (tau_l + tau_r);
            assert!(((x_hat - x_c) - (-d * fy / -fx)).abs() < 1e-9);
            assert_eq!((x_hat - x_c).signum(), w.signum());
        }
        let (got, want) = (got_sum / n, want_sum / n);
        assert!(
            (got / want - 1.0).abs() < 0.05,
            "{name}: mean f_y {got} N vs {want} N"
        );
        // The friction part alone is the bulk of it (d/R ≈ 0.2 or 0.1 of the push force).
        assert!(got.abs() > 0.08 * m * mu_g, "{name}: f_y {got}");
    }
}

#[test]
fn wrap_scenario_wraps_seq_t_us_and_both_encoders() {
    let (out, _) = run("wrap", SEED);
    let formed: Vec<_> = out.iter().map(|o| o.detail.formed).collect();
    let wrapped = |f: &dyn Fn(&Sample) -> i64| {
        formed
            .windows(2)
            .filter(|p| f(&p[1]) < f(&p[0]) - (1 << 30))
            .count()
    };
    assert_eq!(wrapped(&|s| i64::from(s.seq)), 1, "seq wraps once");
    assert_eq!(wrapped(&|s| i64::from(s.t_us)), 1, "t_us wraps once");
    assert_eq!(wrapped(&|s| i64::from(s.enc_l)), 1, "enc_l wraps once");
    assert_eq!(wrapped(&|s| i64::from(s.enc_r)), 1, "enc_r wraps once");
    // The wraps happen while the robot drives forward, and the truth clock never jumps.
    for p in out.windows(2) {
        let dt = p[1].truth.t_s - p[0].truth.t_s;
        assert!(dt > 0.0009 && dt < 0.0011, "dt {dt}");
    }
    let (_, _, summary) = capture("wrap", SEED);
    assert!(summary.corrupted_lines > 0 && summary.dropped_samples > 0);
}

#[test]
fn same_seed_gives_identical_bytes_and_another_seed_differs() {
    let (w1, t1, s1) = capture("demo", SEED);
    let (w2, t2, s2) = capture("demo", SEED);
    assert!(w1 == w2 && t1 == t2 && s1 == s2, "deterministic");
    let (w3, _, _) = capture("demo", SEED + 1);
    assert_ne!(w1, w3);
}

#[test]
fn every_wire_line_parses_except_the_corrupted_ones() {
    let runs = [
        ("demo", SEED),
        ("wrap", 1),
        ("wrap", 2),
        ("coarse_encoder", 3),
        ("straight_left", 4),
    ];
    for (name, seed) in runs {
        let (wire, truth, summary) = capture(name, seed);
        let (samples, d) = decode(&wire);
        assert!(d.pending().is_empty(), "{name}: no partial line at the end");
        assert_eq!(d.stats.samples, summary.samples, "{name}");
        assert_eq!(d.stats.bad_lines, summary.corrupted_lines, "{name}");
        assert_eq!(d.stats.text_lines, summary.text_lines, "{name}");
        assert!(summary.text_lines >= 2, "{name}: boot banner");
        // Truth pairs one-to-one with the delivered samples.
        let truths: Vec<TruthMsg> = std::str::from_utf8(&truth)
            .expect("utf8")
            .lines()
            .map(|l| serde_json::from_str(l).expect("truth json"))
            .collect();
        assert_eq!(truths.len(), samples.len(), "{name}");
        for (t, s) in truths.iter().zip(&samples) {
            assert_eq!(t.seq, u64::from(s.seq));
            assert_eq!(t.in_contact, t.from_left_m.is_some());
        }
        assert_eq!(
            summary.samples + summary.dropped_samples + summary.corrupted_lines,
            summary.periods
        );
    }
    let (_, _, demo) = capture("demo", SEED);
    assert!(demo.corrupted_lines > 0, "demo has corrupted lines");
}

#[test]
fn lost_samples_are_seq_gaps() {
    let (wire, _, summary) = capture("demo", SEED);
    let (samples, _) = decode(&wire);
    let missing: u64 = samples
        .windows(2)
        .map(|p| u64::from(p[1].seq.wrapping_sub(p[0].seq)) - 1)
        .sum();
    assert!(
        summary.dropped_samples > 5,
        "drops: {}",
        summary.dropped_samples
    );
    assert_eq!(missing, summary.dropped_samples + summary.corrupted_lines);
    // The timestamps of the gap span the missing periods.
    for p in samples.windows(2) {
        let periods = p[1].seq.wrapping_sub(p[0].seq);
        let dt_us = p[1].t_us.wrapping_sub(p[0].t_us);
        assert!(
            dt_us.abs_diff(periods * 1000) <= 40,
            "gap {periods} over {dt_us} µs"
        );
    }
}

#[test]
fn coarse_encoder_has_1024_counts_per_rev_and_30_ma_noise() {
    let (out, sim) = run("coarse_encoder", SEED);
    let cfg = sim.nominal_config(RobotId::new("r1").expect("id"));
    assert_eq!(
        (cfg.left.counts_per_rev, cfg.right.counts_per_rev),
        (1024, 1024)
    );
    assert_eq!(cfg.estimator.current_noise_ma, 30.0);
    let r = sim.scenario().truth.wheel_radius_m;
    let w = window(&out, 2.0, 11.0);
    let (a, b) = (w[0], w[w.len() - 1]);
    let counts = f64::from(b.detail.formed.enc_l.wrapping_sub(a.detail.formed.enc_l));
    let dist_m = b.truth.x_m - a.truth.x_m;
    let cpr = counts * std::f64::consts::TAU * r / dist_m;
    assert!((cpr / 1024.0 - 1.0).abs() < 0.005, "counts per rev {cpr}");
    let resid: Vec<f64> = out
        .iter()
        .map(|o| f64::from(o.detail.formed.i_l_ma) - o.detail.current_a.0 * 1000.0)
        .collect();
    let sd = mean(resid.iter().map(|x| x * x)).sqrt();
    assert!((sd / 30.0 - 1.0).abs() < 0.1, "current noise {sd} mA");
}

#[test]
fn two_objects_are_pushed_released_and_pushed() {
    let (out, sim) = run("two_objects", SEED);
    let c = sim.contacts();
    assert_eq!(c.len(), 2, "{c:?}");
    // The first contact is exact; the onset's yaw kick shifts the path a few mm before the second.
    assert!((c[0].from_left_m - 0.10).abs() < 1e-3, "{:?}", c[0]);
    assert!((c[1].from_left_m - 0.28).abs() < 0.01, "{:?}", c[1]);
    assert!(
        (c[0].end_t_s - 8.0).abs() < 0.01,
        "released by lifting at 8 s: {}",
        c[0].end_t_s
    );
    assert!((c[1].start_t_s - 11.0).abs() < 0.1);
    assert!(window(&out, 8.01, 10.9)
        .iter()
        .all(|o| !o.truth.in_contact && o.truth.force_n == 0.0));
    // The second contact ends when the robot backs off.
    assert!(
        c[1].end_t_s > 16.5 && c[1].end_t_s < 18.5,
        "back-off release at {}",
        c[1].end_t_s
    );
}

#[test]
fn free_motion_is_never_in_contact_but_moves_hard() {
    let (out, _) = run("free_motion", SEED);
    assert!(out
        .iter()
        .all(|o| !o.truth.in_contact && o.truth.force_n == 0.0));
    let max_w = out
        .iter()
        .map(|o| o.detail.omega_rad_s.abs())
        .fold(0.0, f64::max);
    let max_a = out
        .windows(2)
        .map(|p| (p[1].detail.v_m_s - p[0].detail.v_m_s).abs() / 0.001)
        .fold(0.0, f64::max);
    assert!(max_w > 1.4, "turns hard: {max_w}");
    assert!(max_a > 1.0, "accelerates hard: {max_a}");
}

#[test]
fn every_scenario_meets_its_objects_where_planned() {
    for name in scenario_names() {
        let (out, sim) = run(name, SEED);
        let plans = sim.scenario().objects.clone();
        let c = sim.contacts();
        assert_eq!(c.len(), plans.len(), "{name}: {c:?}");
        for (iv, plan) in c.iter().zip(&plans) {
            assert!(
                (iv.from_left_m - plan.from_left_m).abs() < 0.01,
                "{name}: {iv:?}"
            );
            assert!(
                (iv.start_t_s - plan.contact_t_s).abs() < 0.1,
                "{name}: {iv:?}"
            );
            assert!(iv.end_t_s - iv.start_t_s > 2.0, "{name}: a real push");
        }
        // Never in contact in the first three seconds (the estimator settles).
        assert!(
            window(&out, 0.0, 3.0).iter().all(|o| !o.truth.in_contact),
            "{name}"
        );
        // And at rest at the end, out of contact.
        let last = out.last().expect("samples");
        assert!(
            !last.truth.in_contact && last.detail.v_m_s.abs() < 0.01,
            "{name}"
        );
    }
}

#[test]
fn mismatch_config_is_nominal_while_the_true_robot_differs() {
    let sim = Simulator::new("mismatch", SEED).expect("mismatch");
    let cfg = sim.nominal_config(RobotId::new("r9").expect("id"));
    assert_eq!(cfg.robot.id.as_str(), "r9");
    let reference = RobotConfig::reference();
    assert_eq!(
        (cfg.robot.mass_kg, cfg.robot.yaw_inertia_kg_m2),
        (8.0, 0.25)
    );
    assert_eq!(
        cfg.left, reference.left,
        "the estimator is given the reference wheels"
    );
    // Written with the config type's serializer, it reads back as the same config.
    let text = cfg.to_toml_string().expect("toml");
    assert_eq!(RobotConfig::from_toml_str(&text).expect("valid"), cfg);
    let t = &sim.scenario().truth;
    let n = &sim.scenario().nominal;
    let ratios = [
        t.mass_kg / n.mass_kg,
        t.yaw_inertia_kg_m2 / n.yaw_inertia_kg_m2,
        t.left.inertia_kg_m2 / n.left.inertia_kg_m2,
        t.left.coulomb_nm / n.left.coulomb_nm,
        t.right.coulomb_nm / n.right.coulomb_nm,
    ];
    for r in ratios {
        let off = (r - 1.0).abs();
        assert!(off > 0.05 - 1e-9 && off < 0.20 + 1e-9, "ratio {r}");
    }
    assert!(
        ratios.iter().any(|&r| r < 1.0) && ratios.iter().any(|&r| r > 1.0),
        "mixed signs"
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]

    /// For any seed, a lossy, corrupting stream stays decodable: every valid line is exactly a
    /// delivered sample, every corrupted line is rejected, and the seq gaps add up.
    #[test]
    fn any_seed_gives_a_consistent_stream(seed in proptest::prelude::any::<u64>()) {
        let mut scenario = scenario::Scenario::by_name("wrap").expect("wrap");
        scenario.duration_s = 3.0;
        scenario.stream.drop_prob = 0.01;
        scenario.stream.corrupt_prob = 0.01;
        scenario.stream.text_every = 250;
        let mut sim = Simulator::from_scenario(scenario, seed);
        let mut wire = Vec::new();
        let mut delivered = Vec::new();
        while let Some(o) = sim.next_sample() {
            wire.extend_from_slice(&o.wire);
            delivered.extend(o.sample);
        }
        let summary = sim.summary();
        let (decoded, d) = decode(&wire);
        proptest::prop_assert_eq!(&decoded, &delivered);
        proptest::prop_assert_eq!(d.stats.bad_lines, summary.corrupted_lines);
        proptest::prop_assert_eq!(d.stats.text_lines, summary.text_lines);
        let gaps: u64 = decoded
            .windows(2)
            .map(|p| u64::from(p[1].seq.wrapping_sub(p[0].seq)) - 1)
            .sum();
        // Losses after the last delivered sample are not visible as gaps.
        let hidden = summary.periods - 1 - u64::from(decoded[decoded.len() - 1].seq.wrapping_sub(decoded[0].seq));
        proptest::prop_assert_eq!(gaps + hidden, summary.dropped_samples + summary.corrupted_lines);
    }
}

// ---------------------------------------------------------------------------------------------
// The `realistic` scenario, and the promise that adding it left every other scenario unchanged.

/// Figures of every scenario at seed 7, recorded from this simulator: stream counters (exact:
/// they depend on the seeded generators only) and physical outcomes (within tolerances, so a
/// platform's libm may differ in the last bits without failing). A deliberate change to a
/// scenario must update this table; the failure prints the new figures.
///
/// Columns: name, samples, dropped, corrupted, final x (m), final y (m), final heading (rad),
/// then per contact (from_left m, mean force N).
const FIGURES: &[(&str, u64, u64, u64, f64, f64, f64, &[(f64, f64)])] = &[
    (
        "straight_center",
        15974,
        26,
        0,
        3.3001,
        0.0000,
        0.0000,
        &[(0.18750, 11.202)],
    ),
    (
        "straight_left",
        15974,
        26,
        0,
        3.3000,
        0.0190,
        0.0000,
        &[(0.08002, 11.225)],
    ),
    (
        "straight_right",
        15974,
        26,
        0,
        3.3000,
        -0.0199,
        0.0000,
        &[(0.29998, 11.228)],
    ),
    (
        "straight_paper",
        15974,
        26,
        0,
        3.3000,
        -0.0049,
        0.0000,
        &[(0.21499, 11.202)],
    ),
    (
        "heavy",
        15974,
        26,
        0,
        2.7374,
        0.0274,
        0.0000,
        &[(0.14999, 56.485)],
    ),
    (
        "arc_1m",
        15974,
        26,
        0,
        1.1832,
        1.6701,
        2.3750,
        &[(0.16003, 11.120)],
    ),
    (
        "arc_2m",
        15974,
        26,
        0,
        2.2604,
        -1.1878,
        -1.1875,
        &[(0.23997, 11.124)],
    ),
    (
        "s_curve",
        17951,
        42,
        7,
        3.0678,
        0.7179,
        0.0000,
        &[(0.20000, 11.311)],
    ),
    ("free_motion", 14975, 25, 0, 0.7831, 0.8611, 2.6249, &[]),
    (
        "two_objects",
        19965,
        35,
        0,
        4.4999,
        -0.0059,
        0.0000,
        &[(0.10004, 12.024), (0.28746, 12.824)],
    ),
    (
        "coarse_encoder",
        15957,
        36,
        7,
        3.3002,
        -0.0111,
        0.0000,
        &[(0.24993, 11.244)],
    ),
    (
        "mismatch",
        16956,
        37,
        7,
        3.6641,
        0.0989,
        0.0000,
        &[(0.12061, 11.140)],
    ),
    (
        "wrap",
        15957,
        36,
        7,
        3.3000,
        -0.0058,
        0.0000,
        &[(0.21999, 11.202)],
    ),
    (
        "demo",
        32947,
        49,
        4,
        3.9348,
        2.0229,
        2.4681,
        &[(0.14004, 11.336), (0.26477, 20.205)],
    ),
    (
        "realistic",
        17951,
        42,
        7,
        3.2339,
        1.4233,
        -0.2599,
        &[(0.13013, 11.346)],
    ),
];

/// One scenario's recorded figures (a [`FIGURES`] row without its name).
type Figures = (u64, u64, u64, f64, f64, f64, &'static [(f64, f64)]);

/// This scenario's figures now, as a [`FIGURES`] row, and whether they match `want` within the
/// tolerances: pose 1 mm / 1 mrad, contact position 0.1 mm, force 1 %.
fn figures(name: &str, want: Option<Figures>) -> (bool, String) {
    let (out, sim) = run(name, SEED);
    let s = sim.summary();
    let last = out.last().expect("samples").truth;
    let contacts: Vec<(f64, f64)> = s
        .contacts
        .iter()
        .map(|c| (c.from_left_m, c.mean_force_n))
        .collect();
    let row = format!(
        "    (\"{name}\", {}, {}, {}, {:.4}, {:.4}, {:.4}, &[{}]),",
        s.samples,
        s.dropped_samples,
        s.corrupted_lines,
        last.x_m,
        last.y_m,
        last.heading_rad,
        contacts
            .iter()
            .map(|(x, f)| format!("({x:.5}, {f:.3})"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let ok = want.is_some_and(|(samples, dropped, corrupted, x, y, h, want_contacts)| {
        (s.samples, s.dropped_samples, s.corrupted_lines) == (samples, dropped, corrupted)
            && (last.x_m - x).abs() < 1e-3
            && (last.y_m - y).abs() < 1e-3
            && (last.heading_rad - h).abs() < 1e-3
            && contacts.len() == want_contacts.len()
            && contacts
                .iter()
                .zip(want_contacts)
                .all(|(a, b)| (a.0 - b.0).abs() < 1e-4 && (a.1 / b.1 - 1.0).abs() < 0.01)
    });
    (ok, row)
}

#[test]
fn every_scenario_gives_its_recorded_figures() {
    let mut table = Vec::new();
    let mut changed = Vec::new();
    for name in scenario_names() {
        let want = FIGURES
            .iter()
            .find(|f| f.0 == name)
            .map(|&(_, a, b, c, x, y, h, k)| (a, b, c, x, y, h, k));
        let (ok, row) = figures(name, want);
        if !ok {
            changed.push(name);
        }
        table.push(row);
    }
    assert!(
        changed.is_empty() && FIGURES.len() == table.len(),
        "scenarios changed or unrecorded: {changed:?}; the figures now:\n{}",
        table.join("\n")
    );
}

/// Amplitude of the `order`-per-revolution component of `y` over wheel angle `theta_rad`
/// (Hann-weighted, mean removed): the spatial spectrum line of a signal sampled at about
/// constant wheel speed.
fn order_amplitude(theta_rad: &[f64], y: &[f64], order: f64) -> f64 {
    let n = y.len();
    let hann: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / (n - 1) as f64).cos())
        .collect();
    let wsum: f64 = hann.iter().sum();
    let ym = y.iter().zip(&hann).map(|(y, w)| y * w).sum::<f64>() / wsum;
    let (mut re, mut im) = (0.0, 0.0);
    for ((&th, &v), &w) in theta_rad.iter().zip(y).zip(&hann) {
        re += w * (v - ym) * (order * th).cos();
        im += w * (v - ym) * (order * th).sin();
    }
    2.0 * re.hypot(im) / wsum
}

/// Median amplitude over the orders `lo..=hi` except near `skip` (the noise floor around a line).
fn floor_amplitude(theta_rad: &[f64], y: &[f64], lo: u32, hi: u32, skip: u32) -> f64 {
    let mut a: Vec<f64> = (lo..=hi)
        .filter(|k| k.abs_diff(skip) > 2)
        .map(|k| order_amplitude(theta_rad, y, f64::from(k)))
        .collect();
    a.sort_by(f64::total_cmp);
    a[a.len() / 2]
}

#[test]
fn realistic_at_rest_the_current_readings_show_the_sensor_offsets() {
    let (out, sim) = run("realistic", SEED);
    let r = sim
        .scenario()
        .realism
        .clone()
        .expect("realistic has realism");
    let rest = window(&out, 0.0, 0.45);
    assert!(rest.len() > 400);
    let first = rest[0].detail.formed;
    for o in &rest {
        let s = o.detail.formed;
        assert_eq!((s.iref_l_ma, s.iref_r_ma), (0, 0), "zero current reference");
        assert_eq!((s.enc_l, s.enc_r), (first.enc_l, first.enc_r), "still");
        assert_eq!(o.detail.current_a, (0.0, 0.0), "no true current");
        assert_eq!(o.detail.motor_torque_nm, (0.0, 0.0), "cogging detent");
    }
    let ml = mean(rest.iter().map(|o| f64::from(o.detail.formed.i_l_ma)));
    let mr = mean(rest.iter().map(|o| f64::from(o.detail.formed.i_r_ma)));
    // 5 mA noise over > 400 samples: the standard error is ≈ 0.25 mA.
    assert!(
        (ml - r.sensor_left.offset_ma).abs() < 1.2,
        "left reads {ml} mA at rest"
    );
    assert!(
        (mr - r.sensor_right.offset_ma).abs() < 1.2,
        "right reads {mr} mA at rest"
    );
    assert!(ml > 4.0 && mr < -2.0, "offsets +6 / −4 mA: {ml} {mr}");
    // The ideal robot's readings average to zero at rest.
    let (ideal, _) = run("free_motion", SEED);
    let ideal_rest = window(&ideal, 0.0, 0.45);
    let m0 = mean(ideal_rest.iter().map(|o| f64::from(o.detail.formed.i_l_ma)));
    assert!(m0.abs() < 1.2, "ideal sensor at rest: {m0} mA");
}

/// Least-squares slope and intercept of y on x.
fn fit_line(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let slope = sxy / sxx;
    (slope, my - slope * mx)
}

#[test]
fn realistic_current_readings_have_the_sensor_gain_and_offset() {
    let (out, sim) = run("realistic", SEED);
    let r = sim.scenario().realism.clone().expect("realism");
    for (left, sensor) in [(true, r.sensor_left), (false, r.sensor_right)] {
        let true_ma: Vec<f64> = out
            .iter()
            .map(|o| {
                1000.0
                    * if left {
                        o.detail.current_a.0
                    } else {
                        o.detail.current_a.1
                    }
            })
            .collect();
        let read_ma: Vec<f64> = out
            .iter()
            .map(|o| {
                let s = o.detail.formed;
                f64::from(if left { s.i_l_ma } else { s.i_r_ma })
            })
            .collect();
        let span = true_ma.iter().copied().fold(f64::MIN, f64::max)
            - true_ma.iter().copied().fold(f64::MAX, f64::min);
        assert!(span > 500.0, "the run exercises the sensor: {span} mA");
        let (gain, offset) = fit_line(&true_ma, &read_ma);
        assert!(
            (gain - sensor.gain).abs() < 0.002,
            "left={left}: gain {gain}"
        );
        assert!(
            (offset - sensor.offset_ma).abs() < 0.5,
            "left={left}: offset {offset}"
        );
        assert!((gain - 1.0).abs() > 0.01, "a real gain error");
    }
    // The ideal sensor of `mismatch`, same fit: gain 1, no offset.
    let (ideal, _) = run("mismatch", SEED);
    let x: Vec<f64> = ideal
        .iter()
        .map(|o| 1000.0 * o.detail.current_a.0)
        .collect();
    let y: Vec<f64> = ideal
        .iter()
        .map(|o| f64::from(o.detail.formed.i_l_ma))
        .collect();
    let (gain, offset) = fit_line(&x, &y);
    assert!(
        (gain - 1.0).abs() < 0.002 && offset.abs() < 0.5,
        "{gain} {offset}"
    );
}

/// (wheel angle, motor torque, true current) of wheel `left` over `t0..t1`.
fn wheel_series(out: &[SimOutput], t0: f64, t1: f64, left: bool) -> [Vec<f64>; 3] {
    let w = window(out, t0, t1);
    let pick = |p: (f64, f64)| if left { p.0 } else { p.1 };
    [
        w.iter().map(|o| pick(o.detail.wheel_angle_rad)).collect(),
        w.iter().map(|o| pick(o.detail.motor_torque_nm)).collect(),
        w.iter().map(|o| pick(o.detail.current_a)).collect(),
    ]
}

#[test]
fn realistic_wheel_torque_ripples_at_24_cycles_per_revolution() {
    let (out, sim) = run("realistic", SEED);
    let sc = sim.scenario().clone();
    let imp = sc.realism.clone().expect("realism").plant;
    // Constant speed 0.3 m/s, straight, no contact: 3.4–4.4 s.
    let w = window(&out, 3.4, 4.4);
    assert!(w.iter().all(|o| !o.truth.in_contact));
    assert!(w.iter().all(|o| (o.detail.v_m_s - 0.3).abs() < 0.01));
    for left in [true, false] {
        let (wheel, kt) = if left {
            (&imp.left, sc.truth.left.torque_constant_nm_per_a)
        } else {
            (&imp.right, sc.truth.right.torque_constant_nm_per_a)
        };
        let [theta, torque, current] = wheel_series(&out, 3.4, 4.4, left);
        let revs = (theta[theta.len() - 1] - theta[0]) / std::f64::consts::TAU;
        assert!(revs > 0.9, "about a revolution: {revs}");
        // The ripple + cogging part alone: its 24/rev line has the stated size, and phase.
        let ripple: Vec<f64> = torque
            .iter()
            .zip(&current)
            .map(|(t, i)| t - kt * i)
            .collect();
        let mean_motor_nm = kt * current.iter().sum::<f64>() / current.len() as f64;
        let (ph, a, c) = (
            wheel.ripple_phase_rad,
            wheel.ripple_fraction,
            wheel.cogging_nm,
        );
        let want = (a * mean_motor_nm * ph.cos() - c).hypot(a * mean_motor_nm * ph.sin());
        let got = order_amplitude(&theta, &ripple, 24.0);
        assert!(
            (got / want - 1.0).abs() < 0.1,
            "left={left}: ripple {got} N·m vs {want}"
        );
        assert!(want > 0.008, "cogging dominates at this load: {want}");
        // The total motor torque (what the wheel gets) carries the line far above its neighbours.
        let line = order_amplitude(&theta, &torque, 24.0);
        let floor = floor_amplitude(&theta, &torque, 8, 40, 24);
        assert!(
            line > 0.004 && line > 8.0 * floor,
            "left={left}: {line} vs {floor}"
        );
        // At 0.3 m/s the line is at ≈ 23 Hz, above the speed loop's bandwidth, and moves the
        // wheel by < 0.1 count: the firmware barely reacts, so the current (and `K_t·i`) misses
        // it. It reaches the estimator as an unmodelled torque, not as a current.
        let line_a = order_amplitude(&theta, &current, 24.0);
        assert!(
            kt * line_a < 0.5 * line,
            "left={left}: {} N·m in K_t·i",
            kt * line_a
        );
    }
    // The ideal drive of `mismatch` at the same speed has no such line.
    let (ideal, _) = run("mismatch", SEED);
    let [theta, torque, ..] = wheel_series(&ideal, 4.9, 5.9, true);
    let line = order_amplitude(&theta, &torque, 24.0);
    let floor = floor_amplitude(&theta, &torque, 8, 40, 24);
    // Its torque is not clean either (the speed loop acts on count-quantized speed), but order 24
    // is no different from its neighbours.
    assert!(
        line < 3.0 * floor && line < 0.003,
        "ideal drive: {line} vs {floor} N·m"
    );
}

#[test]
fn realistic_floor_noise_is_smooth_bounded_and_seeded() {
    let sim = Simulator::new("realistic", SEED).expect("realistic");
    let floor = sim
        .plant()
        .imperfections()
        .expect("imperfections")
        .floor
        .clone();
    let xs: Vec<f64> = (0..20_000)
        .map(|i| floor.wheel(0, i as f64 * 1e-3))
        .collect();
    let max = xs.iter().copied().fold(f64::MIN, f64::max);
    let min = xs.iter().copied().fold(f64::MAX, f64::min);
    assert!(max <= 1.0 && min >= -1.0);
    assert!(max > 0.6 && min < -0.6, "it uses its range: {min}..{max}");
    // C¹ value noise with 5 cm knots changes by at most 3·(1 mm / 5 cm) per mm.
    let step = xs
        .windows(2)
        .map(|p| (p[1] - p[0]).abs())
        .fold(0.0, f64::max);
    assert!(
        step <= 3.0 * 1e-3 / floor.wheel_knot_m + 1e-12,
        "smooth: {step} per mm"
    );
    let other: Vec<f64> = (0..20_000)
        .map(|i| floor.wheel(1, i as f64 * 1e-3))
        .collect();
    assert_ne!(xs, other, "each wheel has its own floor");
    let reseeded = Simulator::new("realistic", SEED + 1).expect("realistic");
    let floor2 = &reseeded
        .plant()
        .imperfections()
        .expect("imperfections")
        .floor;
    assert_ne!(
        floor.wheel(0, 0.123),
        floor2.wheel(0, 0.123),
        "each seed its own floor"
    );
    assert_eq!(floor.wheel(0, 0.123), floor.wheel(0, 0.123));
    for i in 0..400 {
        let f = floor.object_mu_factor(0.013 * f64::from(i), -0.007 * f64::from(i));
        assert!((0.9..=1.1).contains(&f), "object friction factor {f}");
    }
}

#[test]
fn realistic_wheel_friction_varies_along_the_floor_within_its_band() {
    let (out, sim) = run("realistic", SEED);
    let sc = sim.scenario().clone();
    let band = sc.realism.clone().expect("realism").plant.left.rolling_nm;
    let (r, half) = (sc.truth.wheel_radius_m, 0.5 * sc.truth.track_width_m);
    let mut dev = Vec::new();
    for o in window(&out, 3.4, 4.4) {
        let wl = (o.detail.v_m_s - o.detail.omega_rad_s * half) / r;
        dev.push(o.detail.friction_torque_nm.0 - sc.truth.left.friction_nm(wl));
    }
    let max = dev.iter().copied().fold(f64::MIN, f64::max);
    let min = dev.iter().copied().fold(f64::MAX, f64::min);
    assert!(
        max < band + 1e-3 && min > -band - 1e-3,
        "within ±{band}: {min}..{max}"
    );
    assert!(
        max - min > 0.25 * band,
        "it varies over 0.3 m of floor: {min}..{max}"
    );
}

#[test]
fn realistic_object_friction_follows_the_floor_along_its_path() {
    let mut sim = Simulator::new("realistic", SEED).expect("realistic");
    let floor = sim
        .plant()
        .imperfections()
        .expect("imperfections")
        .floor
        .clone();
    let plan = sim.scenario().objects[0];
    let nominal_n = plan.floor_mu * plan.mass_kg * plant::GRAVITY_M_S2;
    // Straight push at constant speed, 6.0–8.4 s: force = μ(x, y)·m·g, 20 ms means.
    let (mut got, mut want) = (Vec::new(), Vec::new());
    let (mut fsum, mut ksum, mut n) = (0.0, 0.0, 0);
    while let Some(o) = sim.next_sample() {
        if o.truth.t_s < 6.0 || o.truth.t_s > 8.4 {
            continue;
        }
        assert!(o.truth.in_contact);
        let p = sim.plant().objects[0].pos_m;
        fsum += o.truth.force_n;
        ksum += floor.object_mu_factor(p[0], p[1]);
        n += 1;
        if n == 20 {
            got.push(fsum / 20.0 / nominal_n);
            want.push(ksum / 20.0);
            (fsum, ksum, n) = (0.0, 0.0, 0);
        }
    }
    assert!(got.len() > 100);
    for (g, w) in got.iter().zip(&want) {
        assert!(
            (g - w).abs() < 0.02,
            "push force {g} of μmg where the floor says {w}"
        );
    }
    let max = got.iter().copied().fold(f64::MIN, f64::max);
    let min = got.iter().copied().fold(f64::MAX, f64::min);
    assert!(max < 1.11 && min > 0.89, "±10 %: {min}..{max}");
    assert!(
        max - min > 0.04,
        "it varies along 0.7 m of path: {min}..{max}"
    );
}

#[test]
fn realistic_true_robot_differs_from_its_nominal_config() {
    let sim = Simulator::new("realistic", SEED).expect("realistic");
    let id = RobotId::new("r1").expect("id");
    let cfg = sim.nominal_config(id.clone());
    let reference = Simulator::new("mismatch", SEED)
        .expect("mismatch")
        .nominal_config(id);
    assert_eq!(cfg, reference, "the estimator gets the reference robot");
    let (t, n) = (&sim.scenario().truth, &sim.scenario().nominal);
    let ratios = [
        t.mass_kg / n.mass_kg,
        t.yaw_inertia_kg_m2 / n.yaw_inertia_kg_m2,
        t.left.inertia_kg_m2 / n.left.inertia_kg_m2,
        t.right.inertia_kg_m2 / n.right.inertia_kg_m2,
        t.left.coulomb_nm / n.left.coulomb_nm,
        t.right.coulomb_nm / n.right.coulomb_nm,
        t.left.viscous_nm_s / n.left.viscous_nm_s,
        t.right.viscous_nm_s / n.right.viscous_nm_s,
    ];
    for r in ratios {
        let off = (r - 1.0).abs();
        assert!(off > 0.05 - 1e-9 && off < 0.20 + 1e-9, "ratio {r}");
    }
    assert!(ratios.iter().any(|&r| r < 1.0) && ratios.iter().any(|&r| r > 1.0));
    let kl = t.left.torque_constant_nm_per_a / n.left.torque_constant_nm_per_a;
    let kr = t.right.torque_constant_nm_per_a / n.right.torque_constant_nm_per_a;
    assert!(
        (kl - 1.03).abs() < 1e-9 && (kr - 0.98).abs() < 1e-9,
        "{kl} {kr}"
    );
}

#[test]
fn realistic_is_deterministic_and_its_stream_is_lossy_but_valid() {
    let (w1, t1, s1) = capture("realistic", SEED);
    let (w2, t2, s2) = capture("realistic", SEED);
    assert!(w1 == w2 && t1 == t2 && s1 == s2, "deterministic");
    let (w3, _, _) = capture("realistic", SEED + 1);
    assert_ne!(w1, w3);
    let (samples, d) = decode(&w1);
    assert_eq!(d.stats.samples, s1.samples);
    assert_eq!(d.stats.bad_lines, s1.corrupted_lines);
    assert!(s1.corrupted_lines > 0 && s1.dropped_samples > 0 && s1.text_lines > 5);
    assert_eq!(samples.len() as u64, s1.samples);
    assert!((s1.duration_s - 18.0).abs() < 0.01);
}

#[test]
fn realistic_pushes_straight_then_along_a_1_5_m_arc_then_releases() {
    let (out, sim) = run("realistic", SEED);
    let c = sim.contacts();
    assert_eq!(c.len(), 1, "{c:?}");
    assert!((c[0].from_left_m - 0.13).abs() < 0.01, "{:?}", c[0]);
    assert!(c[0].start_t_s > 4.0 && c[0].start_t_s < 5.0, "{:?}", c[0]);
    assert!(
        c[0].end_t_s > 14.0 && c[0].end_t_s < 16.0,
        "released: {:?}",
        c[0]
    );
    // Free motion first, with a left turn.
    let free = window(&out, 0.0, 4.0);
    assert!(free.iter().all(|o| !o.truth.in_contact));
    assert!(
        free.iter().any(|o| o.detail.omega_rad_s > 0.7),
        "turns left before the push"
    );
    // Pushing along a right arc of radius 1.5 m.
    let arc = window(&out, 10.0, 12.5);
    assert!(
        arc.iter().all(|o| o.truth.in_contact),
        "pushes along the arc"
    );
    let path_m: f64 = arc
        .windows(2)
        .map(|p| (p[1].truth.x_m - p[0].truth.x_m).hypot(p[1].truth.y_m - p[0].truth.y_m))
        .sum();
    let turn_rad = arc[arc.len() - 1].truth.heading_rad - arc[0].truth.heading_rad;
    let radius = path_m / turn_rad;
    assert!((radius / -1.5 - 1.0).abs() < 0.05, "radius {radius} m");
}
