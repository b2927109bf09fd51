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
    // The box's centre of pressure sits under its centre line. The speed loop's yaw jitter
    // (a few mrad/s at ≈ 10 Hz) makes the box's inertia and floor torque rock it on its two
    // corners, which moves the centre of pressure by a few mm; on average it is exact.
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
        let x = mean(w.iter().filter_map(|o| o.truth.from_left_m));
        assert!((x - from_left_m).abs() < 5e-4, "{name}: mean from_left {x}");
        for o in &w {
            let x = o.truth.from_left_m.expect("position in contact");
            assert!((x - from_left_m).abs() < 5e-3, "{name}: from_left {x}");
            assert!(
                o.detail.force_y_n.abs() < 0.05 * want_n,
                "no lateral force when straight"
            );
            assert!(!o.detail.sliding, "{name}: the bumper holds the box");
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

/// The quasi-static force of a box held on the bumper while the robot turns, on the robot,
/// body frame: floor friction `μ·m·g` against the velocity `u` of the box's centre (reduced by
/// the limit surface's rotation share `|u|/√(|u|² + ρ²ω²)`) plus the centripetal inertia `m·ω×u`.
fn held_box_force(m: f64, mu_g: f64, rho: f64, v: f64, w: f64, centre: (f64, f64)) -> (f64, f64) {
    let u = (v - w * centre.1, w * centre.0);
    let speed = u.0.hypot(u.1);
    let fric = m * mu_g / (speed * speed + rho * rho * w * w).sqrt();
    // Force on the box = m·a + friction; on the robot the opposite.
    let on_box = (-m * w * u.1 + fric * u.0, m * w * u.0 + fric * u.1);
    (-on_box.0, -on_box.1)
}

#[test]
fn a_box_with_depth_on_an_arc_pushes_sideways_as_physics_predicts() {
    // docs/physics.md §2: the box's floor friction opposes the velocity of its centre, a distance
    // a ahead of the contact, which on a curve moves sideways at ω·(d + a): f_y/F ≈
    // ω·(d + a)/(v − ω·y_c), plus the box's inertia m·v·ω. Checked per sample against the
    // quasi-static balance at the box's actual centre (its limit-surface share included),
    // within 2 % on the mean: what is left is the controller's speed ripple and the box's own
    // small oscillation on the bumper springs. The physics.md approximation (contact y_c in
    // place of the centre's) is checked within 10 %.
    let mut seen_depths = Vec::new();
    for name in [
        "arc_1m",
        "arc_2m",
        "arc_1m2_box10",
        "arc_2m_box30",
        "arc_2m5_box30",
        "arc_1m8_box28",
        "arc_1m4_box10",
    ] {
        let mut sim = Simulator::new(name, SEED).expect("scenario");
        let d = sim.scenario().truth.bumper_offset_m;
        let half = 0.5 * sim.scenario().truth.track_width_m;
        let plan = sim.scenario().objects[0];
        let spec = sim.scenario().placed_objects()[0].clone();
        let rho = spec.pressure_radius_m();
        let (m, mu_g, a) = (
            plan.mass_kg,
            plan.floor_mu * plant::GRAVITY_M_S2,
            plan.depth_m,
        );
        let (mut got, mut want, mut approx, mut n) = (0.0, 0.0, 0.0, 0.0);
        while let Some(o) = sim.next_sample() {
            if o.truth.t_s < 7.0 || o.truth.t_s > 11.0 {
                continue;
            }
            assert!(o.truth.in_contact, "{name} pushes along the arc");
            assert!(!o.detail.sliding, "{name}: the bumper holds the box");
            assert_eq!(
                o.truth.object_depth_m,
                Some(a),
                "{name}: truth has the depth"
            );
            let (v, w) = (o.detail.v_m_s, o.detail.omega_rad_s);
            let centre = o.detail.object_centre_body_m.expect("a box");
            let (fx, fy) = held_box_force(m, mu_g, rho, v, w, centre);
            let f = o.truth.force_n;
            got += o.detail.force_y_n / f;
            want += fy / fx.hypot(fy);
            // physics.md: friction share ω(d + a)/(v − ω·y_c), inertia m·v·ω over μ·m·g.
            let y_c = half - o.truth.from_left_m.expect("in contact");
            approx += -(w * (d + a) / (v - w * y_c) + v * w / mu_g);
            n += 1.0;
            assert_eq!(
                o.detail.force_y_n.signum(),
                -w.signum(),
                "{name}: lateral force against the turn at {}",
                o.truth.t_s
            );
            // Eq. (7) on the true wheel reaction torques reads x_c − d·f_y/F.
            let (fx, fy, m_z) = (o.detail.force_x_n, o.detail.force_y_n, o.detail.moment_z_nm);
            let x_c = o.truth.from_left_m.expect("in contact");
            let tau_r = -(fx / 2.0 + m_z / (2.0 * half));
            let tau_l = -(fx / 2.0 - m_z / (2.0 * half));
            let x_hat = tau_r * 2.0 * half / (tau_l + tau_r);
            assert!(((x_hat - x_c) - (-d * fy / -fx)).abs() < 1e-6, "{name}");
        }
        let (got, want, approx) = (got / n, want / n, approx / n);
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "{name}: mean f_y/F {got} vs {want}"
        );
        assert!(
            (got / approx - 1.0).abs() < 0.10,
            "{name}: mean f_y/F {got} vs physics.md's {approx}"
        );
        seen_depths.push((a, got.abs()));
    }
    // Deeper boxes on the same arc push harder sideways: arc_2m (a 0.15) vs arc_2m_box30 (a 0.3).
    let (a1, f1) = seen_depths[1];
    let (a2, f2) = seen_depths[3];
    assert!(
        a2 > a1 && f2 > f1 * 1.2,
        "depth {a1}: {f1}, depth {a2}: {f2}"
    );
}

#[test]
fn the_contact_point_is_where_the_box_balances_its_moments() {
    // A square box pushed flush along an arc: its centre of pressure on the bumper is not under
    // its centre. The lateral force T acts at the face, a behind the centre, and the floor
    // resists the box's rotation with τ_f, so the normal force N must act at
    // y_p = y_o + (τ_f − a·T)/N (yaw inertia aside: ω is constant). That is where the truth
    // puts the contact, within 1 mm (what the box's small rocking on its corner springs
    // leaves).
    for name in ["arc_2m_box30", "arc_1m2_box10"] {
        let mut sim = Simulator::new(name, SEED).expect("scenario");
        let half = 0.5 * sim.scenario().truth.track_width_m;
        let plan = sim.scenario().objects[0];
        let spec = sim.scenario().placed_objects()[0].clone();
        let rho = spec.pressure_radius_m();
        let mu_g = plan.floor_mu * plant::GRAVITY_M_S2;
        let (mut shift, mut want, mut n) = (0.0, 0.0, 0.0);
        while let Some(o) = sim.next_sample() {
            if o.truth.t_s < 7.0 || o.truth.t_s > 11.0 {
                continue;
            }
            let centre = o.detail.object_centre_body_m.expect("a box");
            let y_p = half - o.truth.from_left_m.expect("in contact");
            let (v, w) = (o.detail.v_m_s, o.detail.omega_rad_s);
            let u = (v - w * centre.1, w * centre.0);
            let s = (u.0 * u.0 + u.1 * u.1 + rho * rho * w * w).sqrt();
            let tau_f = -plan.mass_kg * mu_g * rho * rho * w / s;
            let (t, nn) = (-o.detail.force_y_n, -o.detail.force_x_n);
            let a = centre.0 - sim.plant().params().bumper_offset_m;
            shift += y_p - centre.1;
            want += (tau_f - a * t) / nn;
            n += 1.0;
        }
        let (shift, want) = (shift / n, want / n);
        assert!(
            (shift - want).abs() < 1e-3,
            "{name}: centre of pressure {shift} m from the centre line, balance says {want}"
        );
        assert!(shift.abs() > 0.01, "{name}: the shift is real: {shift} m");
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
    // The first contact is exact; the onset's yaw kick and the worn robot's tracking shift the
    // path about a centimetre before the second.
    assert!((c[0].from_left_m - 0.10).abs() < 2e-3, "{:?}", c[0]);
    assert!((c[1].from_left_m - 0.28).abs() < 0.015, "{:?}", c[1]);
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
    use scenario::ScenarioKind as K;
    for entry in scenario::REGISTRY {
        let name = entry.name;
        let mut sim = Simulator::new(name, SEED).expect("scenario");
        let plans = sim.scenario().objects.clone();
        let half = 0.5 * sim.scenario().truth.track_width_m;
        let h = sim.scenario().contact.bumper_half_width_m;
        let mut onset_centre: Vec<Option<f64>> = vec![None; plans.len()];
        let mut out = Vec::new();
        while let Some(o) = sim.next_sample() {
            if let Some(i) = o.detail.object {
                // The box's centre at its onset is where it was placed (plus the few mm the
                // true path strays from the nominal one).
                if onset_centre[i].is_none() {
                    onset_centre[i] = o.detail.object_centre_body_m.map(|c| c.1);
                }
                // The face that touches stays on the bumper: no corner in contact is beyond
                // its ends, and the box's rear corners are on it.
                let obj = &sim.plant().objects[i];
                for c in obj.corners.iter().filter(|c| c.active) {
                    assert!(c.body_m[1].abs() <= h, "{name}: corner off the bumper");
                }
                let mut xs: Vec<[f64; 2]> = obj.corners.iter().map(|c| c.body_m).collect();
                xs.sort_by(|a, b| a[0].total_cmp(&b[0]));
                assert!(
                    xs[..2].iter().all(|c| c[1].abs() <= h),
                    "{name}: the box hangs over the bumper's end at {}",
                    o.truth.t_s
                );
            }
            out.push(o);
        }
        let c = sim.contacts();
        assert_eq!(c.len(), plans.len(), "{name}: {c:?}");
        for ((iv, plan), centre) in c.iter().zip(&plans).zip(&onset_centre) {
            let want_y = half - plan.from_left_m;
            let y = centre.expect("a centre at the onset");
            assert!(
                (y - want_y).abs() < 0.01,
                "{name}: centre at {y}, planned {want_y}"
            );
            assert!(
                (iv.start_t_s - plan.contact_t_s).abs() < 0.1,
                "{name}: {iv:?}"
            );
            assert!(iv.end_t_s - iv.start_t_s > 2.0, "{name}: a real push");
            assert_eq!(iv.object_depth_m, plan.depth_m);
            match entry.kind {
                K::Slide => assert!(iv.sliding_frac > 0.5, "{name} slides: {iv:?}"),
                K::Turning => {}
                _ => {
                    // Nothing else slides along the bumper (bar the onset's bounce).
                    assert!(iv.sliding_frac < 0.05, "{name}: {iv:?}");
                    assert!(iv.slide_max_m_s < 0.01, "{name}: {iv:?}");
                }
            }
            if matches!(
                entry.kind,
                K::Straight | K::FieldStraight | K::TorqueConstant
            ) {
                assert!(
                    (iv.from_left_m - plan.from_left_m).abs() < 0.005,
                    "{name}: {iv:?}"
                );
            }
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
        t.yaw_inertia_kg_m2 / n.yaw_inertia_kg_m2,
        t.left.inertia_kg_m2 / n.left.inertia_kg_m2,
        t.right.inertia_kg_m2 / n.right.inertia_kg_m2,
        t.left.coulomb_nm / n.left.coulomb_nm,
        t.right.coulomb_nm / n.right.coulomb_nm,
    ];
    for r in ratios {
        let off = (r - 1.0).abs();
        assert!(off > 0.15 - 1e-9 && off < 0.30 + 1e-9, "ratio {r}");
    }
    assert!(
        ratios.iter().any(|&r| r < 1.0) && ratios.iter().any(|&r| r > 1.0),
        "mixed signs"
    );
    assert_eq!(
        t.mass_kg, n.mass_kg,
        "the mass is weighed, so the config has it right"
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
// Recorded figures of every scenario, and the `realistic` scenario (the field robot).

/// Figures of every scenario at seed 7, recorded from this simulator: stream counters (exact:
/// they depend on the seeded generators only) and physical outcomes (within tolerances, so a
/// platform's libm may differ in the last bits without failing). A deliberate change to a
/// scenario must update this table; the failure prints the new figures.
///
/// Columns: name, samples, dropped, corrupted, final x (m), final y (m), final heading (rad),
/// then per contact (from_left m, mean force N).
const FIGURES: &[FigureRow] = &[
    (
        "straight_center",
        15974,
        26,
        0,
        3.3000,
        0.0000,
        0.0000,
        &[(0.18750, 11.543)],
    ),
    (
        "straight_left",
        15974,
        26,
        0,
        3.3000,
        0.0202,
        -0.0000,
        &[(0.07874, 11.510)],
    ),
    (
        "straight_right",
        15974,
        26,
        0,
        3.3000,
        -0.0186,
        -0.0000,
        &[(0.30170, 11.519)],
    ),
    (
        "straight_paper",
        15974,
        26,
        0,
        3.3000,
        -0.0049,
        -0.0000,
        &[(0.21631, 11.546)],
    ),
    (
        "heavy",
        15974,
        26,
        0,
        2.7374,
        0.0276,
        0.0000,
        &[(0.14827, 57.338)],
    ),
    (
        "arc_1m",
        15974,
        26,
        0,
        1.1862,
        1.6697,
        2.3750,
        &[(0.17919, 11.504)],
    ),
    (
        "arc_2m",
        15974,
        26,
        0,
        2.2649,
        -1.1823,
        -1.1875,
        &[(0.20534, 11.495)],
    ),
    (
        "arc_1m5_box15",
        15974,
        26,
        0,
        1.9386,
        1.4450,
        1.5835,
        &[(0.16761, 14.359)],
    ),
    (
        "arc_2m5_box30",
        15974,
        26,
        0,
        2.7699,
        -1.3828,
        -1.1401,
        &[(0.17081, 11.483)],
    ),
    (
        "arc_1m8_box28",
        15957,
        36,
        7,
        2.0219,
        -0.9959,
        -1.1611,
        &[(0.04863, 14.988)],
    ),
    (
        "arc_1m8_box30_fast",
        15974,
        26,
        0,
        2.2968,
        -1.5414,
        -1.4777,
        &[(0.01853, 11.428)],
    ),
    (
        "arc_1m4_box10",
        15957,
        36,
        7,
        1.7819,
        1.2119,
        1.4929,
        &[(0.24836, 13.393)],
    ),
    (
        "s_curve",
        17951,
        42,
        7,
        3.0675,
        0.7191,
        -0.0000,
        &[(0.20104, 11.582)],
    ),
    (
        "s_curve_2m_box20",
        17951,
        42,
        7,
        3.7301,
        0.7982,
        -0.0000,
        &[(0.13970, 15.413)],
    ),
    (
        "slide_1m",
        15957,
        36,
        7,
        1.1932,
        -1.6714,
        -2.3750,
        &[(0.12428, 11.443)],
    ),
    (
        "tilted_box",
        15974,
        26,
        0,
        2.7375,
        -0.0014,
        0.0000,
        &[(0.20914, 11.486)],
    ),
    ("free_motion", 14975, 25, 0, 0.7831, 0.8611, 2.6249, &[]),
    (
        "two_objects",
        19965,
        35,
        0,
        4.4999,
        -0.0043,
        0.0000,
        &[(0.10093, 12.000), (0.29049, 13.285)],
    ),
    (
        "coarse_encoder",
        15957,
        36,
        7,
        3.3002,
        -0.0111,
        0.0001,
        &[(0.25091, 11.558)],
    ),
    (
        "mismatch",
        16956,
        37,
        7,
        3.6641,
        0.0990,
        0.0000,
        &[(0.11892, 11.483)],
    ),
    (
        "wrap",
        15957,
        36,
        7,
        3.3000,
        -0.0057,
        0.0000,
        &[(0.22133, 11.538)],
    ),
    (
        "demo",
        32947,
        49,
        4,
        3.8656,
        1.9328,
        2.4679,
        &[(0.15036, 11.622), (0.26801, 21.145)],
    ),
    (
        "realistic",
        17951,
        42,
        7,
        3.2321,
        1.4288,
        -0.2599,
        &[(0.11534, 11.611)],
    ),
    (
        "field_arc_tuning",
        15957,
        36,
        7,
        2.1066,
        -1.3257,
        -1.3969,
        &[(0.13579, 13.585)],
    ),
    (
        "field_left_arc_tuning",
        15957,
        36,
        7,
        1.9458,
        1.4401,
        1.5837,
        &[(0.23537, 12.402)],
    ),
    (
        "field_straight_tuning",
        15957,
        36,
        7,
        2.7374,
        -0.0121,
        0.0000,
        &[(0.27170, 11.609)],
    ),
    (
        "kt_push_tuning",
        15974,
        26,
        0,
        2.7375,
        -0.0091,
        0.0000,
        &[(0.24130, 11.537)],
    ),
    (
        "push_left_light",
        16457,
        36,
        7,
        2.8625,
        0.0168,
        -0.0000,
        &[(0.05894, 9.592)],
    ),
    (
        "push_right_6kg",
        15957,
        36,
        7,
        3.2997,
        -0.0394,
        0.0000,
        &[(0.32186, 20.096)],
    ),
    (
        "push_offcentre_fast",
        14965,
        28,
        7,
        4.0250,
        -0.0166,
        0.0000,
        &[(0.24689, 17.229)],
    ),
    (
        "arc_1m2_box10",
        15957,
        36,
        7,
        1.5750,
        1.6068,
        1.9791,
        &[(0.23293, 11.483)],
    ),
    (
        "arc_2m_box30",
        15957,
        36,
        7,
        2.2789,
        -1.1661,
        -1.1875,
        &[(0.06670, 13.346)],
    ),
    (
        "arc_3m_box20_wrap",
        15957,
        36,
        7,
        2.5249,
        0.8289,
        0.7916,
        &[(0.27423, 11.492)],
    ),
    (
        "s_curve_1m8_box25",
        17951,
        42,
        7,
        3.1174,
        0.6123,
        0.0000,
        &[(0.16873, 13.482)],
    ),
    (
        "s_curve_1m2_box05",
        17951,
        42,
        7,
        2.9766,
        0.8749,
        0.0000,
        &[(0.23116, 9.645)],
    ),
    (
        "slide_1m2",
        15957,
        36,
        7,
        1.5781,
        1.6084,
        1.9791,
        &[(0.26744, 11.436)],
    ),
    (
        "kt_push",
        15957,
        36,
        7,
        3.3000,
        0.0055,
        -0.0000,
        &[(0.15864, 19.222)],
    ),
    (
        "field_straight",
        15957,
        36,
        7,
        3.2999,
        0.0173,
        0.0000,
        &[(0.11921, 15.318)],
    ),
    (
        "field_curve",
        15957,
        36,
        7,
        1.7235,
        1.5536,
        1.8267,
        &[(0.25798, 11.310)],
    ),
    ("free_roam", 15957, 36, 7, 2.3279, -0.7769, -3.2299, &[]),
    ("calibration", 49899, 81, 20, -0.6259, 1.0267, 0.5001, &[]),
    (
        "calibration_straight",
        17951,
        42,
        7,
        0.0001,
        0.0014,
        -0.0000,
        &[],
    ),
    (
        "field_calibration",
        49899,
        81,
        20,
        -0.6266,
        1.0273,
        0.5005,
        &[],
    ),
    (
        "kt_calibration",
        49899,
        81,
        20,
        -0.6249,
        1.0250,
        0.5001,
        &[],
    ),
    (
        "ideal_calibration",
        49899,
        81,
        20,
        -0.6251,
        1.0258,
        0.5001,
        &[],
    ),
    (
        "coarse_calibration",
        49899,
        81,
        20,
        -0.6250,
        1.0257,
        0.4999,
        &[],
    ),
    (
        "calibration_push",
        19950,
        42,
        8,
        3.6125,
        0.0013,
        0.0000,
        &[(0.18657, 19.332)],
    ),
    (
        "field_calibration_push",
        19950,
        42,
        8,
        3.6125,
        -0.0007,
        0.0000,
        &[(0.18664, 19.464)],
    ),
    (
        "kt_calibration_push",
        19950,
        42,
        8,
        3.6125,
        -0.0032,
        -0.0000,
        &[(0.18846, 19.338)],
    ),
    (
        "ideal_calibration_push",
        19950,
        42,
        8,
        3.6125,
        0.0000,
        0.0000,
        &[(0.18750, 19.330)],
    ),
    (
        "coarse_calibration_push",
        19950,
        42,
        8,
        3.6125,
        0.0000,
        0.0000,
        &[(0.18750, 19.305)],
    ),
];

/// One [`FIGURES`] row.
type FigureRow = (
    &'static str,
    u64,
    u64,
    u64,
    f64,
    f64,
    f64,
    &'static [(f64, f64)],
);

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
    let r = sim.scenario().realism.clone();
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
        (ml - r.left.sensor.offset_ma).abs() < 1.2,
        "left reads {ml} mA at rest"
    );
    assert!(
        (mr - r.right.sensor.offset_ma).abs() < 1.2,
        "right reads {mr} mA at rest"
    );
    assert!(ml > 7.0 && mr < -4.0, "offsets +9 / −6 mA: {ml} {mr}");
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
    let r = sim.scenario().realism.clone();
    for (left, sensor) in [(true, r.left.sensor), (false, r.right.sensor)] {
        // The true current when the firmware read it (0.6 ms before the encoders).
        let true_ma: Vec<f64> = out
            .iter()
            .map(|o| {
                1000.0
                    * if left {
                        o.detail.current_read_a.0
                    } else {
                        o.detail.current_read_a.1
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
    // The ideal sensor of `straight_center`, same fit: gain 1, no offset.
    let (ideal, _) = run("straight_center", SEED);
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
    let imp = sc.realism.imperfections().expect("imperfections");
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
        .and_then(|i| i.floor.clone())
        .expect("a floor");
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
    let floor2 = reseeded
        .plant()
        .imperfections()
        .and_then(|i| i.floor.clone())
        .expect("a floor");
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
    let drive = sc.realism.left.drive.clone();
    let band = drive.rolling_nm;
    let (r, half) = (sc.truth.wheel_radius_m, 0.5 * sc.truth.track_width_m);
    let mut dev = Vec::new();
    for o in window(&out, 3.4, 4.4) {
        let wl = (o.detail.v_m_s - o.detail.omega_rad_s * half) / r;
        // Everything but the floor: Coulomb, viscous, gear loss (stiction has decayed).
        let gear = drive.gear_loss_fraction * o.detail.motor_torque_nm.0.abs();
        let base = sc.truth.left.friction_nm(wl)
            + gear * (wl / sc.truth.left.coulomb_smoothing_rad_s).tanh();
        dev.push(o.detail.friction_torque_nm.0 - base);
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
        .and_then(|i| i.floor.clone())
        .expect("a floor");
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
        assert!(off > 0.25 - 1e-9 && off < 0.50 + 1e-9, "ratio {r}");
    }
    assert!(ratios.iter().any(|&r| r < 1.0) && ratios.iter().any(|&r| r > 1.0));
    assert!(
        (t.mass_kg / n.mass_kg - 1.02).abs() < 1e-9,
        "2 % unweighed mass"
    );
    let kl = t.left.torque_constant_nm_per_a / n.left.torque_constant_nm_per_a;
    let kr = t.right.torque_constant_nm_per_a / n.right.torque_constant_nm_per_a;
    assert!(
        (kl - 1.03).abs() < 1e-9 && (kr - 0.96).abs() < 1e-9,
        "{kl} {kr}"
    );
    // The field calibration run is the same true robot.
    let cal = Simulator::new("field_calibration", SEED).expect("field_calibration");
    assert_eq!(cal.scenario().truth, sim.scenario().truth);
    assert_eq!(cal.scenario().realism, sim.scenario().realism);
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
    let straight = window(&out, 6.0, 8.4);
    let x = mean(straight.iter().filter_map(|o| o.truth.from_left_m));
    assert!((x - 0.13).abs() < 0.003, "pushed straight at {x}");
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

// ---------------------------------------------------------------------------------------------
// Sliding contacts and turning boxes.

/// Least-squares slope of `y` over `t`.
fn slope(t: &[f64], y: &[f64]) -> f64 {
    fit_line(t, y).0
}

/// The quasi-static slide rate of a flush box along the bumper on a constant arc: the rate
/// `ṡ` (body y of its centre) at which the tangential force the box needs, friction share plus
/// centripetal inertia, is `μ_bumper` times the normal force, with the tangential force against
/// the slide. `centre` is the box's centre (body frame); `rho` its pressure radius.
fn predicted_slide_m_s(v: f64, w: f64, centre: (f64, f64), rho: f64, mu_g: f64, mu_b: f64) -> f64 {
    // Force on the box from the bumper: N = −m·ω·(u_y) − m·ω·ṡ + friction_x,
    // T = m·ω·u_x + friction_y, with u = (v − ω·y_o, ω·x_o + ṡ) and the friction share
    // μ·g·u/√(|u|² + ρ²ω²) per unit mass. Sliding: T = −sign(ṡ)·μ_b·N.
    let residual = |sdot: f64| {
        let u = (v - w * centre.1, w * centre.0 + sdot);
        let share = mu_g / (u.0 * u.0 + u.1 * u.1 + rho * rho * w * w).sqrt();
        let n = -w * u.1 - w * sdot + share * u.0;
        let t = w * u.0 + share * u.1;
        t + sdot.signum() * mu_b * n
    };
    // The slide is outwards: against the turn's lateral drag, −sign(ω).
    let (mut lo, mut hi) = if w > 0.0 { (-0.3, -1e-6) } else { (1e-6, 0.3) };
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if residual(mid).signum() == residual(lo).signum() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn a_sliding_contact_moves_at_its_rate_and_transmits_bumper_friction() {
    // On a plastic bumper (μ 0.25) the box needs more tangential force than the bumper can give,
    // so it slides outwards: the tangential force is exactly μ_bumper·N (both corners slide),
    // against the slide, and the slide rate is the quasi-static one within 10 % (what is left:
    // the box's rocking and the speed loop's ripple). The truth's contact point follows the
    // sliding box sample by sample.
    for (name, sign) in [("slide_1m2", 1.0), ("slide_1m", -1.0)] {
        let mut sim = Simulator::new(name, SEED).expect("scenario");
        let half = 0.5 * sim.scenario().truth.track_width_m;
        let mu_b = sim.scenario().contact.bumper_friction;
        let plan = sim.scenario().objects[0];
        let rho = sim.scenario().placed_objects()[0].pressure_radius_m();
        let mu_g = plan.floor_mu * plant::GRAVITY_M_S2;
        let (mut t, mut xs, mut centres, mut offsets) = (vec![], vec![], vec![], vec![]);
        let (mut ratio, mut want, mut n) = (0.0, 0.0, 0.0);
        while let Some(o) = sim.next_sample() {
            if o.truth.t_s < 7.0 || o.truth.t_s > 11.0 {
                continue;
            }
            let d = &o.detail;
            assert!(d.sliding, "{name} slides at {}", o.truth.t_s);
            let (fx, fy) = (d.force_x_n, d.force_y_n);
            assert!(
                ((fy / fx).abs() / mu_b - 1.0).abs() < 0.01,
                "{name}: tangential {fy} N of normal {fx} N at {}",
                o.truth.t_s
            );
            let x = o.truth.from_left_m.expect("in contact");
            let centre = d.object_centre_body_m.expect("a box");
            assert!(
                d.object_yaw_rel_rad.expect("a box").abs() < 0.02,
                "{name}: flush"
            );
            t.push(o.truth.t_s);
            xs.push(x);
            centres.push(half - centre.1);
            offsets.push(x - (half - centre.1));
            ratio += fy;
            want += predicted_slide_m_s(d.v_m_s, d.omega_rad_s, centre, rho, mu_g, mu_b);
            n += 1.0;
        }
        let rate = slope(&t, &centres);
        let want = -want / n; // from_left grows as the centre's body y falls
        assert!(
            rate * sign > 0.01 && rate.abs() <= 0.03,
            "{name}: {rate} m/s"
        );
        assert!(
            (rate / want - 1.0).abs() < 0.10,
            "{name}: slides at {rate} m/s, quasi-static {want}"
        );
        // The bumper's friction on the robot points along the box's slide (it drags the
        // bumper with it): f_y > 0 when the box moves to +y, i.e. from_left falls.
        assert_eq!(
            (ratio / n).signum(),
            -sign,
            "{name}: friction against the slide"
        );
        // The contact point moves with the box: its offset from the centre line, (τ_f − a·T)/N
        // (some 5 cm here, T = μ_bumper·N), changes by a few mm only as the box's lateral
        // position changes its velocity.
        let (lo, hi) = offsets
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi - lo < 0.006, "{name}: offset {lo}..{hi}");
        assert!((slope(&t, &xs) / rate - 1.0).abs() < 0.05, "{name}");
        let c = &sim.contacts()[0];
        assert!(c.sliding_frac > 0.8, "{c:?}");
        assert!((c.slide_mean_m_s / rate - 1.0).abs() < 0.25, "{c:?}");
        assert!(c.slide_max_m_s <= 0.03 + 1e-9, "at most 30 mm/s: {c:?}");
    }
}

#[test]
fn a_box_touched_at_a_corner_turns_flush_and_slides_on_the_way() {
    // Mason's pushing: a box turned by 20° meets the bumper with its rear-left corner; the push
    // at that corner turns it flush, and the corner slides along the bumper meanwhile (its
    // tangential force at μ_bumper·N). Once flush, both corners press and the contact point
    // is the centre of pressure, under the box's centre.
    let mut sim = Simulator::new("tilted_box", SEED).expect("tilted_box");
    let half = 0.5 * sim.scenario().truth.track_width_m;
    let mu_b = sim.scenario().contact.bumper_friction;
    let plan = sim.scenario().objects[0];
    let (mut first, mut flush_t, mut slid) = (None, None, 0);
    let mut yaw_at_touch = None;
    let mut corner_track = Vec::new();
    let mut settled_offsets = Vec::new();
    while let Some(o) = sim.next_sample() {
        let d = &o.detail;
        let (Some(yaw), Some(centre)) = (d.object_yaw_rel_rad, d.object_centre_body_m) else {
            continue;
        };
        yaw_at_touch.get_or_insert(yaw);
        let pressing = sim.plant().objects[0]
            .corners
            .iter()
            .filter(|c| c.active)
            .count();
        if first.is_none() && pressing > 0 {
            first = o.truth.from_left_m;
        }
        let x = o.truth.from_left_m.expect("in contact");
        match flush_t {
            None if pressing == 1 && o.truth.force_n > 2.0 => {
                if d.sliding {
                    slid += 1;
                    let ratio = (d.force_y_n / d.force_x_n).abs();
                    assert!((ratio / mu_b - 1.0).abs() < 0.01, "{ratio}");
                }
                corner_track.push(x);
            }
            None if pressing == 2 && yaw.abs() < 1e-3 => flush_t = Some(o.truth.t_s),
            Some(t) if o.truth.t_s > t + 1.0 && d.v_m_s > 0.2 => {
                settled_offsets.push(x - (half - centre.1));
            }
            _ => {}
        }
    }
    let yaw0 = yaw_at_touch.expect("it touched");
    assert!(
        (yaw0 - plan.yaw_offset_rad).abs() < 0.03,
        "turned {yaw0} at the touch"
    );
    // The first touch is the rear-left corner: b·cos ψ − a·sin ψ to the left of the centre line.
    let (a, b, psi) = (plan.depth_m, 0.5 * plan.width_m, plan.yaw_offset_rad);
    let corner = plan.from_left_m - (b * psi.cos() - a * psi.sin());
    let x0 = first.expect("a first touch");
    assert!(
        (x0 - corner).abs() < 0.01,
        "first touch at {x0}, corner at {corner}"
    );
    let flush_t = flush_t.expect("it turned flush");
    assert!(
        flush_t - plan.contact_t_s < 1.5,
        "flush after {} s",
        flush_t - plan.contact_t_s
    );
    assert!(slid > 100, "the corner slid for {slid} ms");
    let moved = corner_track[corner_track.len() - 1] - corner_track[0];
    assert!(
        moved.abs() > 0.01,
        "the corner moved {moved} m along the bumper"
    );
    let offset = mean(settled_offsets.iter().copied());
    assert!(
        settled_offsets.len() > 5000 && offset.abs() < 1e-3,
        "{offset}"
    );
}

// ---------------------------------------------------------------------------------------------
// The drive's knobs, each seen in the signals.

/// A scenario on the reference robot whose truth differs by `realism`.
fn custom(
    duration_s: f64,
    profile: scenario::Profile,
    objects: Vec<scenario::ObjectPlan>,
    realism: scenario::Realism,
) -> scenario::Scenario {
    let mut s = scenario::Scenario::base("custom", duration_s, profile, objects);
    s.truth = realism.truth(&s.nominal);
    s.realism = realism;
    s
}

fn run_custom(s: scenario::Scenario) -> Vec<SimOutput> {
    let mut sim = Simulator::from_scenario(s, SEED);
    let mut out = Vec::new();
    while let Some(o) = sim.next_sample() {
        out.push(o);
    }
    out
}

fn centred_box() -> scenario::ObjectPlan {
    scenario::ObjectPlan {
        mass_kg: 3.0,
        floor_mu: 0.4,
        from_left_m: 0.1875,
        depth_m: 0.1,
        width_m: 0.2,
        yaw_inertia_kg_m2: None,
        yaw_offset_rad: 0.0,
        contact_t_s: 4.0,
        lift_t_s: None,
    }
}

fn straight_push_profile() -> scenario::Profile {
    scenario::Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, 0.3, 0.0),
        (12.0, 0.3, 0.0),
        (13.0, 0.0, 0.0),
        (13.3, 0.0, 0.0),
        (14.0, -0.1, 0.0),
        (14.8, 0.0, 0.0),
    ])
}

#[test]
fn gear_loss_takes_its_fraction_of_the_motor_torque() {
    // At constant speed K_t·i = F_c + B·ω + τ_ext + η·K_t·i, so the current needed for the same
    // push grows by 1/(1 − η), on both wheels (within 0.3 %: the speed loop's ripple).
    let eta = 0.08;
    let mut lossy = scenario::Realism::ideal();
    lossy.left.drive.gear_loss_fraction = eta;
    lossy.right.drive.gear_loss_fraction = eta;
    let base = run_custom(custom(
        16.0,
        straight_push_profile(),
        vec![centred_box()],
        scenario::Realism::ideal(),
    ));
    let geared = run_custom(custom(
        16.0,
        straight_push_profile(),
        vec![centred_box()],
        lossy,
    ));
    for left in [true, false] {
        let pick = |o: &&SimOutput| {
            let s = o.detail.formed;
            f64::from(if left { s.i_l_ma } else { s.i_r_ma })
        };
        let i0 = mean(window(&base, 7.0, 11.0).iter().map(pick));
        let i1 = mean(window(&geared, 7.0, 11.0).iter().map(pick));
        assert!(
            (i1 / i0 * (1.0 - eta) - 1.0).abs() < 0.003,
            "left={left}: {i1} mA vs {i0} mA"
        );
        assert!(i0 > 300.0, "a real load: {i0} mA");
    }
    // The same push, the same force: the loss is in the drive, not in the contact.
    let f0 = mean(window(&base, 7.0, 11.0).iter().map(|o| o.truth.force_n));
    let f1 = mean(window(&geared, 7.0, 11.0).iter().map(|o| o.truth.force_n));
    assert!((f1 / f0 - 1.0).abs() < 0.005, "{f0} vs {f1}");
}

#[test]
fn stiction_raises_friction_at_low_speed_and_fades_with_speed() {
    // Slow, slower and fast constant speeds: what the current pays beyond Coulomb + viscous is
    // the Stribeck term breakaway·exp(−(ω/ω_s)²)·tanh(ω/ω_ε) (evaluated on the true wheel speed,
    // since the wheel may stick and slip), within 10 %; at 6 rad/s it is gone; the ideal drive
    // pays nothing extra.
    let profile = scenario::Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, 0.02, 0.0),
        (6.0, 0.02, 0.0),
        (6.5, 0.04, 0.0),
        (10.0, 0.04, 0.0),
        (11.0, 0.3, 0.0),
        (14.0, 0.3, 0.0),
        (15.0, 0.0, 0.0),
    ]);
    let st = plant::Stiction {
        breakaway_nm: 0.03,
        stribeck_speed_rad_s: 0.8,
    };
    let mut sticky = scenario::Realism::ideal();
    sticky.left.drive.stiction = st;
    sticky.right.drive.stiction = st;
    let p = plant::RobotParams::reference();
    let (r, half) = (p.wheel_radius_m, 0.5 * p.track_width_m);
    let excess = |out: &[SimOutput], t0: f64, t1: f64| {
        let w = window(out, t0, t1);
        let mut got = 0.0;
        let mut want = 0.0;
        for o in &w {
            let wl = (o.detail.v_m_s - o.detail.omega_rad_s * half) / r;
            got += p.left.torque_constant_nm_per_a * o.detail.current_a.0 - p.left.friction_nm(wl);
            want += st.extra_nm(wl) * (wl / p.left.coulomb_smoothing_rad_s).tanh();
        }
        (got / w.len() as f64, want / w.len() as f64)
    };
    let ideal = run_custom(custom(
        16.0,
        profile.clone(),
        vec![],
        scenario::Realism::ideal(),
    ));
    let out = run_custom(custom(16.0, profile, vec![], sticky));
    for (t0, t1) in [(3.0, 6.0), (7.0, 10.0)] {
        let (got, want) = excess(&out, t0, t1);
        assert!(want > 0.008, "the Stribeck term matters here: {want} N·m");
        assert!(
            (got / want - 1.0).abs() < 0.10,
            "{t0}–{t1} s: {got} vs {want} N·m"
        );
        let (none, _) = excess(&ideal, t0, t1);
        assert!(none.abs() < 0.1 * want, "ideal drive: {none} N·m");
    }
    let (fast, want) = excess(&out, 11.5, 14.0);
    assert!(want < 1e-6 && fast.abs() < 6e-4, "at speed: {fast} N·m");
}

#[test]
fn the_caster_resists_driving_and_turning_at_its_position() {
    // A caster 0.18 m behind the axle rolls with resistance c·N against its own velocity:
    // driving straight it costs r·c·N of wheel torque in all; turning in place, its lateral
    // force at x_k makes a moment c·N·|x_k| that the wheels pay as 2·r·c·N·|x_k|/W of torque
    // difference. Both within 3 %.
    let caster = plant::Caster {
        x_m: -0.18,
        y_m: 0.0,
        normal_load_n: 22.0,
        rolling_coefficient: 0.035,
        smoothing_m_s: 0.01,
    };
    let profile = scenario::Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (1.5, 0.3, 0.0),
        (5.0, 0.3, 0.0),
        (6.0, 0.0, 0.0),
        (6.5, 0.0, 0.0),
        (7.2, 0.0, 1.5),
        (10.0, 0.0, 1.5),
        (10.7, 0.0, 0.0),
    ]);
    let mut with = scenario::Realism::ideal();
    with.caster = Some(caster);
    let ideal = run_custom(custom(
        12.0,
        profile.clone(),
        vec![],
        scenario::Realism::ideal(),
    ));
    let out = run_custom(custom(12.0, profile, vec![], with));
    let p = plant::RobotParams::reference();
    let (r, w, k) = (
        p.wheel_radius_m,
        p.track_width_m,
        p.left.torque_constant_nm_per_a,
    );
    let cn = caster.rolling_coefficient * caster.normal_load_n;
    let torque = |o: &&SimOutput, sum: bool| {
        let (l, rr) = o.detail.current_a;
        k * if sum { l + rr } else { rr - l }
    };
    let straight = mean(window(&out, 2.5, 4.8).iter().map(|o| torque(o, true)))
        - mean(window(&ideal, 2.5, 4.8).iter().map(|o| torque(o, true)));
    assert!(
        (straight / (r * cn) - 1.0).abs() < 0.03,
        "{straight} vs {}",
        r * cn
    );
    let turn = mean(window(&out, 7.8, 9.8).iter().map(|o| torque(o, false)))
        - mean(window(&ideal, 7.8, 9.8).iter().map(|o| torque(o, false)));
    let want = 2.0 * r * cn * caster.x_m.abs() / w;
    assert!((turn / want - 1.0).abs() < 0.03, "{turn} vs {want}");
    // Its force opposes the caster point's velocity.
    for o in window(&out, 2.5, 9.8) {
        let (v, om) = (o.detail.v_m_s, o.detail.omega_rad_s);
        let u = (v - om * caster.y_m, om * caster.x_m);
        let f = o.detail.caster_force_n;
        if u.0.hypot(u.1) > 0.05 {
            // The last substep's force (from the twist 50 µs before the sample's).
            let want = cn * (u.0.hypot(u.1) / caster.smoothing_m_s).tanh();
            assert!(
                (f.0.hypot(f.1) / want - 1.0).abs() < 1e-4,
                "{f:?} of {want}"
            );
            assert!((f.0 * u.0 + f.1 * u.1) / (f.0.hypot(f.1) * u.0.hypot(u.1)) < -0.9999);
        }
    }
}

/// RMS (mA) of the left current reading against the first-order current loop's value `age_s`
/// before each sample: i(t_k − δ) = i_ref + (i(t_{k−1}) − i_ref)·exp(−(Δ_k − δ)/τ).
fn current_read_rms_ma(out: &[SimOutput], age_s: f64, lag_s: f64) -> f64 {
    let mut sum = 0.0;
    let mut n = 0.0;
    for p in out.windows(2) {
        let (a, b) = (&p[0], &p[1]);
        let dt_s = f64::from(b.detail.formed.t_us.wrapping_sub(a.detail.formed.t_us)) * 1e-6;
        let iref = f64::from(a.detail.formed.iref_l_ma) * 1e-3;
        let pred = iref + (a.detail.current_a.0 - iref) * (-(dt_s - age_s) / lag_s).exp();
        let e = f64::from(b.detail.formed.i_l_ma) - 1000.0 * pred;
        sum += e * e;
        n += 1.0;
    }
    (sum / n).sqrt()
}

#[test]
fn the_current_is_read_before_the_encoders() {
    // With no sensor noise, the reading is the true current 0.6 ms before the sample (where the
    // encoders are read), in whole mA: of the ages 0, 0.1, …, 1 ms, 0.6 ms explains the
    // readings best, to the rounding (0.29 mA RMS); 0 ms is far worse. The same fit on a drive
    // without the delay picks 0.
    let age_s = 0.0006;
    let free = Scenario::by_name("free_motion")
        .expect("free_motion")
        .profile;
    let mut delayed = scenario::Realism::ideal();
    delayed.current_read_age_s = age_s;
    let mut runs = Vec::new();
    for (realism, want_s) in [(delayed, age_s), (scenario::Realism::ideal(), 0.0)] {
        let mut s = custom(15.0, free.clone(), vec![], realism);
        s.stream.current_noise_ma = 0.0;
        let lag_s = s.truth.current_lag_s;
        let out = run_custom(s);
        let fits: Vec<(f64, f64)> = (0..=10)
            .map(|k| {
                let a = f64::from(k) * 1e-4;
                (a, current_read_rms_ma(&out, a, lag_s))
            })
            .collect();
        let best = fits
            .iter()
            .copied()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("fits");
        assert!(
            (best.0 - want_s).abs() < 1e-9,
            "best age {best:?} of {fits:?}"
        );
        assert!(best.1 < 0.35, "to the rounding: {best:?}");
        runs.push(fits);
    }
    let at_zero = runs[0][0].1;
    assert!(
        at_zero > 3.0 * runs[0][6].1,
        "a reading 0.6 ms old: {:?}",
        runs[0]
    );
}

// ---------------------------------------------------------------------------------------------
// Calibration runs: what they excite.

/// Solve the symmetric positive definite `a·x = b` by Cholesky; `None` if it is not.
fn cholesky_solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            if i == j {
                let d = a[i][i] - s;
                if d <= 0.0 {
                    return None;
                }
                l[i][i] = d.sqrt();
            } else {
                l[i][j] = (a[i][j] - s) / l[j][j];
            }
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = (b[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>()) / l[i][i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (y[i] - (i + 1..n).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
    }
    Some(x)
}

/// Eigenvalues of a symmetric matrix (cyclic Jacobi rotations).
fn sym_eigenvalues(a: &[Vec<f64>]) -> Vec<f64> {
    let n = a.len();
    let mut m = a.to_vec();
    for _ in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| m[i][j] * m[i][j])
            .sum();
        if off < 1e-22 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if m[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (m[q][q] - m[p][p]) / (2.0 * m[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in m.iter_mut() {
                    let (mkp, mkq) = (row[p], row[q]);
                    row[p] = c * mkp - s * mkq;
                    row[q] = s * mkp + c * mkq;
                }
                let (rp, rq) = (m[p].clone(), m[q].clone());
                m[p] = rp.iter().zip(&rq).map(|(a, b)| c * a - s * b).collect();
                m[q] = rp.iter().zip(&rq).map(|(a, b)| s * a + c * b).collect();
            }
        }
    }
    (0..n).map(|i| m[i][i]).collect()
}

/// The wheel-space dynamics of docs/physics.md §2, integrated over windows of `n` samples, as a
/// linear regression on [κ_L, c_L, J_L, F_L, B_L, η_L, κ_R, c_R, J_R, F_R, B_R, η_R, J] given the
/// mass: per window and wheel,
/// `r²M/4·(Δω_L + Δω_R) = κ·K_n·∫i − c·T − J_w·Δω − J·(r/W)²·(Δω − Δω_other) − F_c·∫s − B·∫ω
/// − η·K_n·∫|i|·s`, with `i` the *measured* current and `s = tanh(ω/ω_ε)`. With
/// `from_encoders`, the wheel angles are the unwrapped encoder counts and the speeds their
/// central difference over ±10 samples (what a calibration sees); otherwise the true wheel
/// angles and speeds (what the motion excites, free of quantization).
fn calibration_regression(
    out: &[SimOutput],
    p: &plant::RobotParams,
    n: usize,
    from_encoders: bool,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let (r, w) = (p.wheel_radius_m, p.track_width_m);
    let half = 0.5 * w;
    let kn = [
        p.left.torque_constant_nm_per_a,
        p.right.torque_constant_nm_per_a,
    ];
    let eps = [
        p.left.coulomb_smoothing_rad_s,
        p.right.coulomb_smoothing_rad_s,
    ];
    let cpr = [p.left.counts_per_rev, p.right.counts_per_rev];
    let h = 10;
    let f0 = out[0].detail.formed;
    let mut theta = vec![[0.0; 2]; out.len()];
    let mut t = vec![0.0; out.len()];
    let mut last = [f0.enc_l, f0.enc_r];
    let mut acc = [0i64; 2];
    for (k, o) in out.iter().enumerate() {
        let f = o.detail.formed;
        if from_encoders {
            for (j, c) in [f.enc_l, f.enc_r].into_iter().enumerate() {
                acc[j] += i64::from(c.wrapping_sub(last[j]));
                last[j] = c;
                theta[k][j] = acc[j] as f64 * std::f64::consts::TAU / f64::from(cpr[j]);
            }
            t[k] = f64::from(f.t_us.wrapping_sub(f0.t_us)) * 1e-6;
        } else {
            theta[k] = [o.detail.wheel_angle_rad.0, o.detail.wheel_angle_rad.1];
            t[k] = o.truth.t_s;
        }
    }
    let speeds: Vec<[f64; 2]> = (0..out.len())
        .map(|k| {
            if from_encoders {
                if k < h || k + h >= out.len() {
                    return [0.0; 2];
                }
                let dt = t[k + h] - t[k - h];
                [
                    (theta[k + h][0] - theta[k - h][0]) / dt,
                    (theta[k + h][1] - theta[k - h][1]) / dt,
                ]
            } else {
                let (v, om) = (out[k].detail.v_m_s, out[k].detail.omega_rad_s);
                [(v - om * half) / r, (v + om * half) / r]
            }
        })
        .collect();
    let amps = |k: usize| {
        let f = out[k].detail.formed;
        [f64::from(f.i_l_ma) * 1e-3, f64::from(f.i_r_ma) * 1e-3]
    };
    let (mut rows, mut y) = (Vec::new(), Vec::new());
    let mut k0 = h;
    while k0 + n + h < out.len() {
        let k1 = k0 + n;
        let dw = [speeds[k1][0] - speeds[k0][0], speeds[k1][1] - speeds[k0][1]];
        let mut int = [[0.0; 3]; 2]; // ∫i, ∫s, ∫|i|·s
        for k in k0..k1 {
            let dt = t[k + 1] - t[k];
            let (ia, ib) = (amps(k), amps(k + 1));
            for j in 0..2 {
                let (sa, sb) = (
                    (speeds[k][j] / eps[j]).tanh(),
                    (speeds[k + 1][j] / eps[j]).tanh(),
                );
                int[j][0] += 0.5 * (ia[j] + ib[j]) * dt;
                int[j][1] += 0.5 * (sa + sb) * dt;
                int[j][2] += 0.5 * (ia[j].abs() * sa + ib[j].abs() * sb) * dt;
            }
        }
        let target = r * r * p.mass_kg / 4.0 * (dw[0] + dw[1]);
        for j in 0..2 {
            let mut row = vec![0.0; 13];
            let o = 6 * j;
            row[o] = kn[j] * int[j][0];
            row[o + 1] = -(t[k1] - t[k0]);
            row[o + 2] = -dw[j];
            row[o + 3] = -int[j][1];
            row[o + 4] = -(theta[k1][j] - theta[k0][j]);
            row[o + 5] = -kn[j] * int[j][2];
            row[12] = -(r / w) * (r / w) * (dw[j] - dw[1 - j]);
            rows.push(row);
            y.push(target);
        }
        k0 = k1;
    }
    (rows, y)
}

/// A least-squares fit: estimates, their standard errors, the condition number of the
/// column-normalized regressor, and each column's norm after projecting out all the others
/// (how much of it nothing else explains: its own excitation).
struct Fit {
    theta: Vec<f64>,
    std: Vec<f64>,
    cond: f64,
    own: Vec<f64>,
}

fn fit(rows: &[Vec<f64>], y: &[f64]) -> Fit {
    let p = rows[0].len();
    let mut g = vec![vec![0.0; p]; p];
    let mut aty = vec![0.0; p];
    for (row, &yi) in rows.iter().zip(y) {
        for i in 0..p {
            aty[i] += row[i] * yi;
            for j in 0..p {
                g[i][j] += row[i] * row[j];
            }
        }
    }
    let d: Vec<f64> = (0..p).map(|i| g[i][i].sqrt()).collect();
    let gn: Vec<Vec<f64>> = (0..p)
        .map(|i| (0..p).map(|j| g[i][j] / (d[i] * d[j])).collect())
        .collect();
    let ev = sym_eigenvalues(&gn);
    let (lo, hi) = ev
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let cond = (hi / lo.max(1e-300)).sqrt();
    let bn: Vec<f64> = (0..p).map(|i| aty[i] / d[i]).collect();
    let xn = cholesky_solve(&gn, &bn).expect("regular");
    let theta: Vec<f64> = (0..p).map(|i| xn[i] / d[i]).collect();
    let rss: f64 = rows
        .iter()
        .zip(y)
        .map(|(row, &yi)| {
            let e = yi - row.iter().zip(&theta).map(|(a, b)| a * b).sum::<f64>();
            e * e
        })
        .sum();
    let sigma2 = rss / (rows.len() - p) as f64;
    // diag((AᵀA)⁻¹) and the own excitation 1/√((AᵀA)⁻¹_ii) from the normalized inverse.
    let (mut std, mut own) = (vec![0.0; p], vec![0.0; p]);
    for i in 0..p {
        let mut e = vec![0.0; p];
        e[i] = 1.0;
        let col = cholesky_solve(&gn, &e).expect("regular");
        let inv_ii = col[i] / (d[i] * d[i]);
        std[i] = (sigma2 * inv_ii).sqrt();
        own[i] = 1.0 / inv_ii.sqrt();
    }
    Fit {
        theta,
        std,
        cond,
        own,
    }
}

/// The 13-column regression with the mean torque-constant scale fixed at `mean`: κ_L = mean + e,
/// κ_R = mean − e, and the columns become [e, c_L, J_L, F_L, B_L, η_L, c_R, J_R, F_R, B_R, η_R, J].
fn with_mean_kt(rows: &[Vec<f64>], y: &[f64], mean: f64) -> (Vec<Vec<f64>>, Vec<f64>) {
    rows.iter()
        .zip(y)
        .map(|(row, &yi)| {
            let left = row[0] != 0.0 || row[6] == 0.0;
            let ki = if left { row[0] } else { row[6] };
            let mut out = vec![if left { ki } else { -ki }];
            out.extend_from_slice(&row[1..6]);
            out.extend_from_slice(&row[7..13]);
            (out, yi - mean * ki)
        })
        .unzip()
}

const CAL_PARAMS_12: [&str; 12] = [
    "kt_half_difference",
    "offset_nm_l",
    "wheel_inertia_l",
    "coulomb_l",
    "viscous_l",
    "gear_loss_l",
    "offset_nm_r",
    "wheel_inertia_r",
    "coulomb_r",
    "viscous_r",
    "gear_loss_r",
    "yaw_inertia",
];

#[test]
fn free_motion_cannot_tell_a_common_torque_scale_from_the_wheel_inertias() {
    // docs/physics.md §2: M_w·θ̈ = K_t·i − τ_f. Scale K_t, the friction and M_w by λ and the
    // motion is the same. With the mass fixed, M_w = λ·M_w still has a solution: the yaw
    // inertia and the wheel inertias absorb it (J' = (W/r)²·(r²M/4 − λ·M_w,LR),
    // J_w' = λ·M_w,kk − r²M/4 − (r/W)²·J'). So a robot with 10 % stronger motors, 10 % more
    // friction and those inertias sends the same bytes as the worn robot on its calibration
    // run: no free-motion run, however rich, can find the common scale of the torque constants
    // given only the mass (their ratio, the offsets, the friction in amperes and J it can).
    let lambda = 1.1;
    let base = Scenario::by_name("calibration").expect("calibration");
    let mut scaled = base.clone();
    let t = &mut scaled.truth;
    let (r, w, m) = (t.wheel_radius_m, t.track_width_m, t.mass_kg);
    let (q, rm) = ((r / w) * (r / w), r * r * m / 4.0);
    let lr = rm - q * t.yaw_inertia_kg_m2;
    let (ll, rr) = (
        rm + q * t.yaw_inertia_kg_m2 + t.left.inertia_kg_m2,
        rm + q * t.yaw_inertia_kg_m2 + t.right.inertia_kg_m2,
    );
    t.yaw_inertia_kg_m2 = (rm - lambda * lr) / q;
    t.left.inertia_kg_m2 = lambda * ll - rm - q * t.yaw_inertia_kg_m2;
    t.right.inertia_kg_m2 = lambda * rr - rm - q * t.yaw_inertia_kg_m2;
    for wheel in [&mut t.left, &mut t.right] {
        wheel.torque_constant_nm_per_a *= lambda;
        wheel.coulomb_nm *= lambda;
        wheel.viscous_nm_s *= lambda;
    }
    assert!(t.left.inertia_kg_m2 > 0.0 && t.right.inertia_kg_m2 > 0.0 && t.yaw_inertia_kg_m2 > 0.0);
    // The current offset is a reading error (amperes), so it needs no scaling.
    let collect = |s: Scenario| {
        let mut sim = Simulator::from_scenario(s, SEED);
        let mut v = Vec::new();
        while let Some(o) = sim.next_sample() {
            v.push(o.detail.formed);
        }
        v
    };
    let (a, b) = (collect(base.clone()), collect(scaled.clone()));
    assert_eq!(a.len(), b.len());
    // Identical but for rare ±1 flips where a count or a mA sits on a rounding edge.
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| {
            [
                x.enc_l.wrapping_sub(y.enc_l).abs(),
                x.enc_r.wrapping_sub(y.enc_r).abs(),
                (x.i_l_ma - y.i_l_ma).abs(),
                (x.i_r_ma - y.i_r_ma).abs(),
            ]
            .into_iter()
            .max()
            .unwrap_or(0)
        })
        .max()
        .unwrap_or(0);
    assert!(
        differ * 100 < a.len() && worst <= 1,
        "{differ} of {} samples differ, by at most {worst}",
        a.len()
    );
    // A robot that really differs (its yaw inertia 10 % up, nothing else) is told apart.
    let mut other = base.clone();
    other.truth.yaw_inertia_kg_m2 *= 1.1;
    let c = collect(other);
    let differ = a.iter().zip(&c).filter(|(x, y)| x != y).count();
    assert!(differ * 4 > a.len(), "{differ} of {} differ", a.len());
}

#[test]
fn the_calibration_run_identifies_the_worn_robot_given_its_mass_and_mean_torque_constant() {
    // With the scale fixed (the mean torque constant as configured, which the worn robot has
    // right), least squares on the calibration run recovers the rest: the torque constants'
    // difference, the current offsets, Coulomb and viscous friction, the wheel inertias, the yaw
    // inertia and a gear loss of zero, each within a tolerance well above its standard error and
    // well below the 15–30 % mismatch it has to find.
    let (out, sim) = run("calibration", SEED);
    let sc = sim.scenario();
    let (rows, y) = calibration_regression(&out, &sc.nominal, 20, false);
    let (rows, y) = with_mean_kt(&rows, &y, 1.0);
    let f = fit(&rows, &y);
    let t = &sc.truth;
    let k = &sc.realism;
    let kt = |d: &scenario::DriveKnobs| d.torque_constant_scale * d.sensor.gain;
    let truth = [
        0.5 * (kt(&k.left) - kt(&k.right)),
        t.left.torque_constant_nm_per_a * k.left.sensor.offset_ma * 1e-3,
        t.left.inertia_kg_m2,
        t.left.coulomb_nm,
        t.left.viscous_nm_s,
        0.0,
        t.right.torque_constant_nm_per_a * k.right.sensor.offset_ma * 1e-3,
        t.right.inertia_kg_m2,
        t.right.coulomb_nm,
        t.right.viscous_nm_s,
        0.0,
        t.yaw_inertia_kg_m2,
    ];
    // (tolerance, relative?) per parameter.
    let tol = [
        // The difference is determined through the wheels' small coupling only (the reference
        // robot's M/4 ≈ J/W²): ± 0.002; 0.005 of half difference shifts a contact ≤ 0.9 mm.
        (0.005, false),
        (0.0006, false),
        (0.03, true),
        (0.05, true),
        (0.10, true),
        (0.01, false),
        (0.0006, false),
        (0.03, true),
        (0.05, true),
        (0.10, true),
        (0.01, false),
        (0.02, true),
    ];
    for i in 0..12 {
        let err = f.theta[i] - truth[i];
        let bound = if tol[i].1 {
            tol[i].0 * truth[i].abs()
        } else {
            tol[i].0
        };
        assert!(
            err.abs() < bound,
            "{}: {} ± {} vs true {}",
            CAL_PARAMS_12[i],
            f.theta[i],
            f.std[i],
            truth[i]
        );
        assert!(
            f.std[i] < 0.5 * bound,
            "{}: std {} of {bound}",
            CAL_PARAMS_12[i],
            f.std[i]
        );
    }
    assert!(f.cond < 100.0, "condition number {}", f.cond);
    // The config's values are off by more than the tolerance: calibrating matters.
    let n = &sc.nominal;
    assert!((n.yaw_inertia_kg_m2 / truth[11] - 1.0).abs() > 5.0 * tol[11].0);
    assert!((n.left.coulomb_nm / truth[3] - 1.0).abs() > 3.0 * tol[3].0);
    // The torque-constant robot's difference between its wheels (what shifts a contact by
    // x(W − x)/W·Δε) is found too, within 0.5 % (≤ 0.9 mm of contact), whatever its common
    // scale.
    let (out, sim) = run("kt_calibration", SEED);
    let (rows, y) = calibration_regression(&out, &sim.scenario().nominal, 20, false);
    let (rows, y) = with_mean_kt(&rows, &y, 1.0);
    let f = fit(&rows, &y);
    let k = &sim.scenario().realism;
    let want = 0.5 * (kt(&k.left) - kt(&k.right));
    assert!(
        (f.theta[0] - want).abs() < 5e-3,
        "half difference {} ± {} vs {want}",
        f.theta[0],
        f.std[0]
    );
}

#[test]
fn every_calibration_run_excites_every_parameter_and_the_straight_one_not_the_yaw_inertia() {
    // Excitation is a property of the motion: each regressor column's part that no other
    // column explains (`own`), on the true wheel speeds. Every robot's calibration run excites
    // every parameter about as well as the worn robot's, with a condition number below 100.
    let cal = |name: &str, from_encoders: bool| {
        let (out, sim) = run(name, SEED);
        let (rows, y) = calibration_regression(&out, &sim.scenario().nominal, 20, from_encoders);
        let (rows, y) = with_mean_kt(&rows, &y, 1.0);
        fit(&rows, &y)
    };
    let full = cal("calibration", false);
    assert!(
        full.cond < 100.0,
        "calibration: condition number {}",
        full.cond
    );
    for name in [
        "field_calibration",
        "kt_calibration",
        "ideal_calibration",
        "coarse_calibration",
    ] {
        let f = cal(name, false);
        assert!(f.cond < 100.0, "{name}: condition number {}", f.cond);
        for (i, param) in CAL_PARAMS_12.iter().enumerate() {
            assert!(
                f.own[i] > 0.5 * full.own[i],
                "{name}: {} excited {} vs {}",
                param,
                f.own[i],
                full.own[i]
            );
        }
    }
    // Straight only: the yaw inertia's column is nothing but what the speed loop leaves of the
    // wheels' differences, and so is the torque constants' difference (it needs the wheels'
    // coupling). Each wheel's scale then stays ± 2 %, and with it its friction and inertia; the
    // rest is determined within that.
    let straight = cal("calibration_straight", false);
    assert!(
        straight.own[11] < 0.05 * full.own[11],
        "yaw inertia excitation {} vs {}",
        straight.own[11],
        full.own[11]
    );
    assert!(
        straight.std[11] > 20.0 * full.std[11],
        "yaw inertia ± {} on the straight run, ± {} on the full one",
        straight.std[11],
        full.std[11]
    );
    for (i, param) in CAL_PARAMS_12.iter().enumerate().take(11).skip(1) {
        let scale = if matches!(i, 5 | 10) {
            0.05
        } else {
            straight.theta[i].abs()
        };
        assert!(
            straight.std[i] < 0.1 * scale,
            "{}: {} ± {}",
            param,
            straight.theta[i],
            straight.std[i]
        );
    }
    // From the encoders (quantized, differentiated) the straight run's yaw inertia drowns in
    // the quantization and the model's small errors: several times the full run's uncertainty,
    // and an estimate far from the truth.
    let (enc_full, enc_straight) = (cal("calibration", true), cal("calibration_straight", true));
    let j = Scenario::by_name("calibration")
        .expect("calibration")
        .truth
        .yaw_inertia_kg_m2;
    assert!(
        (enc_full.theta[11] / j - 1.0).abs() < 0.02,
        "the full run finds J from the encoders: {} ± {}",
        enc_full.theta[11],
        enc_full.std[11]
    );
    assert!(
        enc_straight.std[11] > 3.0 * enc_full.std[11]
            && (enc_straight.theta[11] / j - 1.0).abs() > 0.2,
        "straight: J {} ± {}; full: ± {}",
        enc_straight.theta[11],
        enc_straight.std[11],
        enc_full.std[11]
    );
}

#[test]
fn new_scenarios_are_deterministic_per_seed() {
    for name in [
        "field_straight",
        "slide_1m2",
        "calibration",
        "arc_3m_box20_wrap",
    ] {
        let (w1, t1, s1) = capture(name, 11);
        let (w2, t2, s2) = capture(name, 11);
        assert!(w1 == w2 && t1 == t2 && s1 == s2, "{name}: deterministic");
        let (w3, _, _) = capture(name, 12);
        assert_ne!(w1, w3, "{name}: the seed matters");
        // Truth lines carry the box's depth while in contact.
        let text = std::str::from_utf8(&t1).expect("utf8");
        for line in text.lines() {
            let t: TruthMsg = serde_json::from_str(line).expect("truth json");
            assert_eq!(t.in_contact, t.object_depth_m.is_some(), "{name}");
        }
    }
}

#[test]
fn a_creeping_bumper_lets_a_held_box_move_below_its_friction_limit() {
    // The generated creeps: a straight push on a floor that falls sideways, against a bumper face
    // that gives way below its friction limit. The box creeps along the bumper steadily, the
    // truth's contact point follows it, and the tangential load stays far below μ_b·N: no corner
    // slides in the Coulomb sense. Quasi-statically the lateral balance is
    // m·g·grade = T + μ·m·g·u/v (the floor's friction against the box's sideways speed u), so
    // u < v·grade/μ.
    let g =
        scenario::generated::tuning_ensemble(&[scenario::generated::Motion::Creep], 2).remove(0);
    let d = g.drawn;
    let mut sim = Simulator::from_scenario(g.scenario.clone(), g.seed);
    let mu_b = sim.scenario().contact.bumper_friction;
    let (mut t, mut xs, mut worst_ratio) = (vec![], vec![], 0.0f64);
    while let Some(o) = sim.next_sample() {
        if o.truth.t_s < 7.0 || o.truth.t_s > 11.0 {
            continue;
        }
        let det = &o.detail;
        assert!(
            !det.sliding,
            "{}: held, not sliding, at {}",
            g.id, o.truth.t_s
        );
        worst_ratio = worst_ratio.max((det.force_y_n / det.force_x_n).abs());
        t.push(o.truth.t_s);
        xs.push(o.truth.from_left_m.expect("in contact"));
    }
    let rate = slope(&t, &xs);
    let bound = d.speed_m_s * d.grade.abs() / d.floor_mu;
    // Positive grade: the box falls to world −y, the robot's right, and from_left grows.
    assert_eq!(rate.signum(), d.grade.signum(), "{}: {rate} m/s", g.id);
    assert!(
        rate.abs() > 0.003 && rate.abs() < bound,
        "{}: creeps at {rate} m/s, bound {bound}",
        g.id
    );
    assert!(
        worst_ratio < 0.5 * mu_b,
        "{}: tangential/normal {worst_ratio} against μ_b {mu_b}",
        g.id
    );
}
