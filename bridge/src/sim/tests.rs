//! Physical and stream facts about the simulator itself (not about any estimator).

use super::*;
use crate::wire::{Frame, LineDecoder};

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

fn decode(bytes: &[u8]) -> (Vec<crate::wire::Sample>, LineDecoder) {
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
    for name in Simulator::scenario_names() {
        assert!(err.contains(name), "{err} lists {name}");
    }
    assert!(Simulator::scenario_names().len() >= 14);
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
    // physics.md §2: the object's friction opposes the velocity of its centre, which on a curve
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
    let wrapped = |f: &dyn Fn(&crate::wire::Sample) -> i64| {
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
    assert!(sim
        .nominal_config_toml("r1")
        .contains("counts_per_rev = 1024"));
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
    for &name in Simulator::scenario_names() {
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
    let cfg = sim.nominal_config_toml("r9");
    assert!(cfg.contains("id = \"r9\""));
    assert!(cfg.contains("mass_kg = 8.0") && cfg.contains("yaw_inertia_kg_m2 = 0.25"));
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
