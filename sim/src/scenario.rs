//! The scenarios: motion profiles, objects, the true robot and the stream's imperfections.
//!
//! A [`Scenario`] is plain data. [`REGISTRY`] lists every scenario once, with its name, what it
//! is for and its builder; [`Scenario::by_name`] looks one up. Its
//! [`Profile`] is a list of keyframes of the body twist `(v, ω)` joined by smoothstep ramps, so
//! speed and yaw rate are C¹ and every move starts from rest. Arcs keep `ω = v/R` at both ends of
//! every ramp, so their radius stays constant while the speed changes. Objects are placed at rest
//! where the bumper point `(d, y_c)` of the *nominal* path will be at a chosen time.
//!
//! Most scenarios use the ideal robot (the true parameters are the nominal ones). `mismatch`
//! changes the true inertias and friction; `realistic` adds on top what a real drive has
//! ([`Realism`]): current-sensor offset and gain errors, torque-constant errors, torque ripple and
//! cogging, and an irregular floor.

use super::plant::{FloorNoise, Imperfections, ObjectSpec, RobotParams, WheelImperfections};

/// One keyframe of the body twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// Time, s since the start.
    pub t_s: f64,
    /// Forward speed, m/s.
    pub v_m_s: f64,
    /// Yaw rate, rad/s (CCW positive).
    pub omega_rad_s: f64,
}

/// A smooth motion profile through keyframes (held constant after the last one).
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    keys: Vec<Key>,
}

impl Profile {
    /// Keyframes `(t_s, v_m_s, omega_rad_s)`, in increasing time.
    pub fn new(keys: &[(f64, f64, f64)]) -> Self {
        Self {
            keys: keys
                .iter()
                .map(|&(t_s, v_m_s, omega_rad_s)| Key {
                    t_s,
                    v_m_s,
                    omega_rad_s,
                })
                .collect(),
        }
    }

    /// Reference `(v, ω, v̇, ω̇)` at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64, f64, f64) {
        let (Some(first), Some(last)) = (self.keys.first(), self.keys.last()) else {
            return (0.0, 0.0, 0.0, 0.0);
        };
        if t_s <= first.t_s {
            return (first.v_m_s, first.omega_rad_s, 0.0, 0.0);
        }
        if t_s >= last.t_s {
            return (last.v_m_s, last.omega_rad_s, 0.0, 0.0);
        }
        let i = self.keys.partition_point(|k| k.t_s <= t_s) - 1;
        let (a, b) = (self.keys[i], self.keys[i + 1]);
        let span = b.t_s - a.t_s;
        let s = (t_s - a.t_s) / span;
        let h = s * s * (3.0 - 2.0 * s);
        let dh = 6.0 * s * (1.0 - s) / span;
        (
            a.v_m_s + (b.v_m_s - a.v_m_s) * h,
            a.omega_rad_s + (b.omega_rad_s - a.omega_rad_s) * h,
            (b.v_m_s - a.v_m_s) * dh,
            (b.omega_rad_s - a.omega_rad_s) * dh,
        )
    }

    /// Nominal pose `(x, y, heading)` at `t_s`, integrated from the origin at rest.
    pub fn pose_at(&self, t_s: f64) -> (f64, f64, f64) {
        let dt = 1e-4;
        let n = (t_s / dt).round() as u64;
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..n {
            let (v, w, _, _) = self.at((k as f64 + 0.5) * dt);
            let mid = h + 0.5 * w * dt;
            x += v * mid.cos() * dt;
            y += v * mid.sin() * dt;
            h += w * dt;
        }
        (x, y, h)
    }
}

/// An object of a scenario, before placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPlan {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Floor friction coefficient.
    pub floor_mu: f64,
    /// True contact point from the left wheel, m.
    pub from_left_m: f64,
    /// Time at which the nominal path's bumper reaches it, s.
    pub contact_t_s: f64,
    /// Lifted away (explicit release) at this time, s.
    pub lift_t_s: Option<f64>,
}

/// Imperfections of the serial stream.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamNoise {
    /// Sample period, µs.
    pub period_us: u32,
    /// Timestamp jitter around the schedule, ± µs (uniform).
    pub jitter_us: i64,
    /// Probability that a period starts a run of lost samples.
    pub drop_prob: f64,
    /// Longest run of lost samples.
    pub drop_burst_max: u32,
    /// Probability that a sample line is corrupted (bad checksum or truncated).
    pub corrupt_prob: f64,
    /// A `dbg:` text line every this many samples (0 = never).
    pub text_every: u64,
    /// Measured-current noise, 1σ, mA.
    pub current_noise_ma: f64,
    /// First sequence number.
    pub seq_start: u32,
    /// First timestamp, µs; `None` draws one from the seed.
    pub t_us_start: Option<u32>,
    /// Encoder counts at the start `(left, right)`; `None` draws small values from the seed.
    pub enc_start: Option<(i32, i32)>,
}

impl Default for StreamNoise {
    fn default() -> Self {
        Self {
            period_us: 1000,
            jitter_us: 20,
            drop_prob: 0.001,
            drop_burst_max: 3,
            corrupt_prob: 0.0,
            text_every: 2000,
            current_noise_ma: 5.0,
            seq_start: 0,
            t_us_start: None,
            enc_start: None,
        }
    }
}

/// Per-wheel current-sensor errors: the firmware reads `gain·i + offset` (plus noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentSensor {
    /// Constant bias, mA.
    pub offset_ma: f64,
    /// Gain (1.0 is exact).
    pub gain: f64,
}

/// A real robot's imperfections beyond its rigid-body parameters (the `realistic` scenario).
#[derive(Debug, Clone, PartialEq)]
pub struct Realism {
    /// Left current sensor.
    pub sensor_left: CurrentSensor,
    /// Right current sensor.
    pub sensor_right: CurrentSensor,
    /// Ripple, cogging and floor of the plant. `floor.seed` is replaced by one drawn from the
    /// simulator's seed, so each seed has its own floor.
    pub plant: Imperfections,
}

/// A complete scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Its name, one of [`REGISTRY`]'s.
    pub name: &'static str,
    /// Length, s.
    pub duration_s: f64,
    /// Motion reference.
    pub profile: Profile,
    /// Objects to push.
    pub objects: Vec<ObjectPlan>,
    /// The true robot.
    pub truth: RobotParams,
    /// The robot as the estimator's config describes it.
    pub nominal: RobotParams,
    /// Stream imperfections.
    pub stream: StreamNoise,
    /// Physics substeps per sample.
    pub substeps: u32,
    /// Sensor, drive and floor imperfections (`None`: ideal sensors, drive and floor).
    pub realism: Option<Realism>,
}

/// The usual object: 3 kg on μ = 0.4.
fn object(from_left_m: f64, contact_t_s: f64) -> ObjectPlan {
    ObjectPlan {
        mass_kg: 3.0,
        floor_mu: 0.4,
        from_left_m,
        contact_t_s,
        lift_t_s: None,
    }
}

/// Start, ramp to `v`, push from `contact_t` until `stop_t`, stop, back off, rest: a straight run.
fn straight_profile(v: f64, stop_t: f64) -> Profile {
    Profile::new(&[
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (2.0, v, 0.0),
        (stop_t, v, 0.0),
        (stop_t + 1.0, 0.0, 0.0),
        (stop_t + 1.3, 0.0, 0.0),
        (stop_t + 2.0, -0.1, 0.0),
        (stop_t + 2.8, 0.0, 0.0),
    ])
}

/// One registered scenario.
#[derive(Debug, Clone, Copy)]
pub struct ScenarioEntry {
    /// Its name, as `--scenario` takes it.
    pub name: &'static str,
    /// What it is for, one line (`cpe-bridge sim --list` prints it).
    pub about: &'static str,
    /// Builds it; the argument is [`ScenarioEntry::name`].
    pub build: fn(&'static str) -> Scenario,
}

/// Every scenario, in a stable order: the one list of names.
pub const REGISTRY: &[ScenarioEntry] = &[
    ScenarioEntry {
        name: "straight_center",
        about: "straight push of a 3 kg box at the bumper centre (from_left 0.1875 m)",
        build: |n| straight(n, 0.1875),
    },
    ScenarioEntry {
        name: "straight_left",
        about: "straight push near the left wheel (from_left 0.08 m)",
        build: |n| straight(n, 0.08),
    },
    ScenarioEntry {
        name: "straight_right",
        about: "straight push near the right wheel (from_left 0.30 m)",
        build: |n| straight(n, 0.30),
    },
    ScenarioEntry {
        name: "straight_paper",
        about: "the paper's loaded case: from_left 0.215 m (0.16 m from the right wheel)",
        build: |n| straight(n, 0.215),
    },
    ScenarioEntry {
        name: "heavy",
        about: "a 12 kg box on mu 0.5 (59 N) at 0.15 m, 0.25 m/s",
        build: heavy,
    },
    ScenarioEntry {
        name: "arc_1m",
        about: "push on a left arc of radius 1 m at 0.16 m",
        build: |n| arc(n, 1.0, 0.16),
    },
    ScenarioEntry {
        name: "arc_2m",
        about: "push on a right arc of radius 2 m at 0.24 m",
        build: |n| arc(n, -2.0, 0.24),
    },
    ScenarioEntry {
        name: "s_curve",
        about: "push through a left then right R 1.5 m S-curve at 0.20 m",
        build: s_curve,
    },
    ScenarioEntry {
        name: "free_motion",
        about: "no object: hard accelerations, turns, spinning in place, reversing",
        build: free_motion,
    },
    ScenarioEntry {
        name: "two_objects",
        about: "a box at 0.10 m lifted away at 8 s, then a 4 kg box at 0.28 m from 11 s",
        build: two_objects,
    },
    ScenarioEntry {
        name: "coarse_encoder",
        about: "1024 counts/rev and 30 mA current noise, push at 0.25 m",
        build: coarse_encoder,
    },
    ScenarioEntry {
        name: "mismatch",
        about: "the true robot's friction and inertia 5-20 % off its config, push at 0.12 m",
        build: mismatch,
    },
    ScenarioEntry {
        name: "wrap",
        about: "seq, t_us and both encoders wrap mid-run, push at 0.22 m",
        build: wrap,
    },
    ScenarioEntry {
        name: "demo",
        about: "33 s: S-turns, a push at 0.14 m into an R 1.5 m arc, a spin, a 5 kg push at 0.27 m",
        build: demo,
    },
    ScenarioEntry {
        name: "realistic",
        about: "a real drive: sensor offsets and gains, K_t errors, ripple, cogging, floor noise, an arc",
        build: Scenario::realistic,
    },
];

/// Start, ramp to 0.3 m/s, push from 4 s, stop at 12 s, back off: 16 s.
fn straight(name: &'static str, from_left_m: f64) -> Scenario {
    Scenario::base(
        name,
        16.0,
        straight_profile(0.3, 12.0),
        vec![object(from_left_m, 4.0)],
    )
}

/// A push at `from_left_m` on an arc of signed radius `radius_m` (positive turns left, CCW).
fn arc(name: &'static str, radius_m: f64, from_left_m: f64) -> Scenario {
    let v = 0.25;
    let w = v / radius_m;
    Scenario::base(
        name,
        16.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (2.0, v, 0.0),
            (2.5, v, 0.0),
            (3.5, v, w),
            (12.0, v, w),
            (13.0, 0.0, 0.0),
            (13.3, 0.0, 0.0),
            (14.0, -0.1, 0.0),
            (14.8, 0.0, 0.0),
        ]),
        vec![object(from_left_m, 5.0)],
    )
}

fn heavy(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        16.0,
        straight_profile(0.25, 12.0),
        vec![ObjectPlan {
            mass_kg: 12.0,
            floor_mu: 0.5,
            ..object(0.15, 4.0)
        }],
    )
}

fn s_curve(name: &'static str) -> Scenario {
    let v = 0.25;
    let w = v / 1.5;
    let mut s = Scenario::base(
        name,
        18.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (2.0, v, 0.0),
            (4.0, v, 0.0),
            (5.0, v, w),
            (8.0, v, w),
            (9.5, v, -w),
            (12.5, v, -w),
            (13.5, v, 0.0),
            (14.0, v, 0.0),
            (15.0, 0.0, 0.0),
            (15.3, 0.0, 0.0),
            (16.0, -0.1, 0.0),
            (16.8, 0.0, 0.0),
        ]),
        vec![object(0.2, 3.5)],
    );
    s.stream.corrupt_prob = 0.0005;
    s
}

fn free_motion(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        15.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.0, 0.6, 0.0),
            (2.0, 0.6, 0.0),
            (2.5, 0.5, 1.5),
            (3.5, 0.5, 1.5),
            (4.0, 0.5, -1.5),
            (5.0, 0.5, -1.5),
            (5.5, 0.0, 0.0),
            (6.0, 0.0, 0.0),
            (6.5, 0.0, 2.0),
            (7.5, 0.0, 2.0),
            (8.0, 0.0, 0.0),
            (8.5, -0.4, 0.0),
            (9.5, -0.4, 0.5),
            (10.0, 0.0, 0.0),
            (10.5, 0.7, 0.0),
            (11.5, 0.7, 0.0),
            (12.0, 0.0, 0.0),
            (12.5, 0.3, -1.0),
            (13.5, 0.0, 0.0),
        ]),
        vec![],
    )
}

fn two_objects(name: &'static str) -> Scenario {
    Scenario::base(
        name,
        20.0,
        straight_profile(0.3, 16.0),
        vec![
            ObjectPlan {
                lift_t_s: Some(8.0),
                ..object(0.10, 4.0)
            },
            ObjectPlan {
                mass_kg: 4.0,
                floor_mu: 0.35,
                ..object(0.28, 11.0)
            },
        ],
    )
}

fn coarse_encoder(name: &'static str) -> Scenario {
    let mut s = straight(name, 0.25);
    for w in [
        &mut s.truth.left,
        &mut s.truth.right,
        &mut s.nominal.left,
        &mut s.nominal.right,
    ] {
        w.counts_per_rev = 1024;
    }
    s.stream.current_noise_ma = 30.0;
    s.stream.corrupt_prob = 0.0005;
    s
}

fn mismatch(name: &'static str) -> Scenario {
    let v = 0.3;
    let mut s = Scenario::base(
        name,
        17.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (1.5, v, 0.0),
            (2.0, v, 0.0),
            (2.7, v, 0.6),
            (3.4, v, -0.6),
            (4.1, v, 0.0),
            (13.0, v, 0.0),
            (14.0, 0.0, 0.0),
            (14.3, 0.0, 0.0),
            (15.0, -0.1, 0.0),
            (15.8, 0.0, 0.0),
        ]),
        vec![object(0.12, 6.0)],
    );
    let t = &mut s.truth;
    t.mass_kg *= 0.92;
    t.yaw_inertia_kg_m2 *= 1.20;
    t.left.inertia_kg_m2 *= 1.12;
    t.right.inertia_kg_m2 *= 1.08;
    t.left.coulomb_nm *= 1.15;
    t.right.coulomb_nm *= 0.90;
    t.left.viscous_nm_s *= 1.10;
    t.right.viscous_nm_s *= 0.85;
    s.stream.corrupt_prob = 0.0005;
    s
}

fn wrap(name: &'static str) -> Scenario {
    let mut s = straight(name, 0.22);
    s.stream.seq_start = u32::MAX - 1999; // wraps after 2 s
    s.stream.t_us_start = Some(u32::MAX - 2_999_999); // wraps at 3 s
                                                      // About 13 000 counts per metre: both wrap during the push (≈ 6 s).
    s.stream.enc_start = Some((i32::MAX - 18_000, i32::MAX - 21_000));
    s.stream.corrupt_prob = 0.0005;
    s
}

fn demo(name: &'static str) -> Scenario {
    let v = 0.3;
    let w = v / 1.5;
    let mut s = Scenario::base(
        name,
        33.0,
        Profile::new(&[
            (0.0, 0.0, 0.0),
            (0.5, 0.0, 0.0),
            (2.0, v, 0.0),
            (2.5, v, 0.0),
            (3.0, v, v / 0.8),
            (4.0, v, v / 0.8),
            (4.5, v, 0.0),
            (5.0, v, -v / 0.8),
            (6.0, v, -v / 0.8),
            (6.5, v, 0.0),
            (13.0, v, 0.0),
            (14.0, v, w),
            (17.5, v, w),
            (18.5, v, 0.0),
            (19.0, v, 0.0),
            (20.0, 0.0, 0.0),
            (20.3, 0.0, 0.0),
            (21.0, -0.15, 0.0),
            (21.8, 0.0, 0.0),
            (22.0, 0.0, 0.0),
            (22.5, 0.0, 0.8),
            (23.96, 0.0, 0.8),
            (24.46, 0.0, 0.0),
            (24.6, 0.0, 0.0),
            (25.6, v, 0.0),
            (29.5, v, 0.0),
            (30.5, 0.0, 0.0),
            (30.8, 0.0, 0.0),
            (31.5, -0.15, 0.0),
            (32.3, 0.0, 0.0),
        ]),
        vec![
            object(0.14, 9.0),
            ObjectPlan {
                mass_kg: 5.0,
                floor_mu: 0.45,
                ..object(0.27, 26.5)
            },
        ],
    );
    s.stream.corrupt_prob = 0.0003;
    s
}

impl Scenario {
    pub(crate) fn base(
        name: &'static str,
        duration_s: f64,
        profile: Profile,
        objects: Vec<ObjectPlan>,
    ) -> Self {
        Self {
            name,
            duration_s,
            profile,
            objects,
            truth: RobotParams::reference(),
            nominal: RobotParams::reference(),
            stream: StreamNoise::default(),
            substeps: 20,
            realism: None,
        }
    }

    /// The scenario called `name`, if there is one (see [`REGISTRY`]).
    pub fn by_name(name: &str) -> Option<Self> {
        REGISTRY
            .iter()
            .find(|e| e.name == name)
            .map(|e| (e.build)(e.name))
    }

    /// The `realistic` scenario: a real MBED robot's imperfections on a mismatched robot.
    ///
    /// Left turn in free motion, a straight push at 0.13 m from 4.5 s that goes into a right
    /// R = 1.5 m arc while pushing, a stop on the arc, back-off (release), 18 s.
    fn realistic(name: &'static str) -> Self {
        let v = 0.3;
        let w = -v / 1.5;
        let mut s = Self::base(
            name,
            18.0,
            Profile::new(&[
                (0.0, 0.0, 0.0),
                (0.5, 0.0, 0.0),
                (1.5, v, 0.0),
                (2.0, v, 0.0),
                (2.4, v, 0.8),
                (2.8, v, 0.8),
                (3.2, v, 0.0),
                (8.5, v, 0.0),
                (9.5, v, w),
                (13.0, v, w),
                (14.0, 0.0, 0.0),
                (14.3, 0.0, 0.0),
                (15.0, -0.1, 0.0),
                (15.8, 0.0, 0.0),
            ]),
            vec![object(0.13, 4.5)],
        );
        let t = &mut s.truth;
        t.mass_kg *= 1.10;
        t.yaw_inertia_kg_m2 *= 0.85;
        t.left.inertia_kg_m2 *= 1.15;
        t.right.inertia_kg_m2 *= 0.92;
        t.left.coulomb_nm *= 1.20;
        t.right.coulomb_nm *= 0.88;
        t.left.viscous_nm_s *= 0.90;
        t.right.viscous_nm_s *= 1.18;
        t.left.torque_constant_nm_per_a *= 1.03;
        t.right.torque_constant_nm_per_a *= 0.98;
        let drive = |ripple_phase_rad: f64, detent_rad: f64| WheelImperfections {
            cycles_per_rev: 24.0,
            ripple_fraction: 0.02,
            ripple_phase_rad,
            cogging_nm: 0.01,
            detent_rad,
            rolling_nm: 0.02,
        };
        s.realism = Some(Realism {
            sensor_left: CurrentSensor {
                offset_ma: 6.0,
                gain: 1.015,
            },
            sensor_right: CurrentSensor {
                offset_ma: -4.0,
                gain: 0.988,
            },
            plant: Imperfections {
                left: drive(0.9, 0.011),
                right: drive(2.4, 0.037),
                floor: FloorNoise {
                    seed: 0,
                    wheel_knot_m: 0.05,
                    object_cell_m: 0.10,
                    object_mu_fraction: 0.10,
                },
            },
        });
        s.stream.corrupt_prob = 0.0005;
        s
    }

    /// Lateral body coordinate `y_c = W/2 − from_left`, m.
    pub fn lateral_m(&self, plan: &ObjectPlan) -> f64 {
        0.5 * self.truth.track_width_m - plan.from_left_m
    }

    /// The objects placed in the world: at rest where the nominal path's bumper point
    /// `(d, y_c)` is at each object's contact time.
    pub fn placed_objects(&self) -> Vec<ObjectSpec> {
        self.objects
            .iter()
            .map(|plan| {
                let (x, y, h) = self.profile.pose_at(plan.contact_t_s);
                let lateral_m = self.lateral_m(plan);
                let d = self.truth.bumper_offset_m;
                let (s, c) = h.sin_cos();
                ObjectSpec {
                    mass_kg: plan.mass_kg,
                    floor_mu: plan.floor_mu,
                    lateral_m,
                    world_x_m: x + c * d - s * lateral_m,
                    world_y_m: y + s * d + c * lateral_m,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_builds_and_starts_from_rest() {
        let mut names = std::collections::BTreeSet::new();
        for entry in REGISTRY {
            let name = entry.name;
            assert!(names.insert(name), "{name} is registered twice");
            assert!(!entry.about.is_empty(), "{name} says what it is for");
            let s = Scenario::by_name(name).expect(name);
            assert_eq!(s.name, name);
            assert_eq!(
                s.profile.at(0.0),
                (0.0, 0.0, 0.0, 0.0),
                "{name} starts at rest"
            );
            assert!(s.duration_s >= 8.0 && s.duration_s <= 35.0, "{name} length");
            for o in &s.objects {
                assert!(
                    o.contact_t_s >= 3.0,
                    "{name}: free motion before the first contact"
                );
                assert!(o.from_left_m > 0.0 && o.from_left_m < s.truth.track_width_m);
            }
        }
        assert!(Scenario::by_name("nope").is_none());
    }

    #[test]
    fn profile_ramps_are_smooth_and_arcs_keep_their_radius() {
        let s = Scenario::by_name("arc_1m").expect("arc_1m");
        // During the curvature ramp and the arc, the speed is constant; at the end ω = v/R.
        let (v, w, _, _) = s.profile.at(8.0);
        assert!((v / w - 1.0).abs() < 1e-12);
        // The derivative matches a finite difference.
        let t = 1.3;
        let h = 1e-6;
        let (v0, ..) = s.profile.at(t - h);
        let (v1, ..) = s.profile.at(t + h);
        let (_, _, a, _) = s.profile.at(t);
        assert!(((v1 - v0) / (2.0 * h) - a).abs() < 1e-5);
    }
}
