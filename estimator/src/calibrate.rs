//! `cpe-estimator calibrate`: identify a robot's drive parameters from a free-motion capture.
//!
//! The capture is read by the same reader as `offline` ([`crate::offline::read_samples`]) and
//! unwrapped by the estimator's own [`Unwrapper`]. The fit is linear least squares on the
//! wheel-space dynamics of [`crate::core::dynamics`] (docs/physics.md §2), integrated over
//! windows of [`WINDOW`] samples so that no acceleration has to be differentiated twice. Per
//! window and wheel j (o the other wheel, s = tanh(ω/ω_ε), τ_m = K_t·(i − i₀)):
//!
//! ```text
//! r²M/4·(Δω_j + Δω_o) + (r/W)²·J·(Δω_j − Δω_o) + J_j·Δω_j
//!     = κ_j·K_j·∫i − o_j·T − F_j·∫s − B_j·Δθ_j − η_j·∫|τ_m|·s
//! ```
//!
//! with the mass M from the config (anyone can weigh a robot), and the unknowns: the
//! half-difference e of the torque-constant scales (κ_L = κ̄ + e, κ_R = κ̄ − e), per wheel the
//! offset torque o_j = κ_j·K_j·i₀,j (so the current offset i₀), the wheel inertia J_j, Coulomb
//! F_j and viscous B_j friction and the gear loss η_j, and the yaw inertia J. The mean scale κ̄
//! stays at the config's (1): scaling K_t, the friction and M_w together leaves free motion
//! unchanged, and with M fixed the inertias absorb it, so no free-motion run can find it
//! (`sim` has a test that sends the same bytes from both robots). A common K_t error does not
//! move a contact estimate (a ratio of torques), it scales the force by the same factor.
//!
//! Speeds are central differences of the encoder angles over ±[`SPEED_HALF_SPAN`] samples. Each
//! row is divided by its window length, so residuals are mean torques (N·m). After a first fit,
//! rows beyond 5 σ of the residual (a bump, a lost stretch) are dropped and the gear-loss
//! regressor, which depends on K_t and i₀, is rebuilt; three passes in all. Standard errors are
//! the sandwich (Newey–West, Bartlett weights over [`HAC_LAG_ROWS`] rows) estimate, which
//! allows the residual's heteroscedasticity and its correlation between neighbouring windows
//! (adjacent windows share a speed estimate).
//!
//! A run that does not excite a parameter is refused, naming it and what the manoeuvre lacks
//! ([`CalibrateError::NotExcited`]); the gear loss alone is optional (kept as configured when
//! the run cannot tell it from Coulomb friction). The output is the input config with the
//! identified values, written with [`RobotConfig::to_toml_string`] to a temporary file, loaded
//! back and compared, then renamed over the output; the capture and the config themselves are
//! never overwritten.

use std::fmt::Write as _;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use cpe_protocol::config::RobotConfig;
use cpe_protocol::wire::Sample;
use nalgebra::{DMatrix, DVector};

use crate::core::dynamics::{L, R};
use crate::core::unwrap::{StepKind, Unwrapper};
use crate::offline::{open_input, read_samples, with_progress};

/// Samples per regression window.
pub const WINDOW: usize = 100;
/// Half-span of the central difference that estimates wheel speeds, samples.
pub const SPEED_HALF_SPAN: usize = 25;
/// Lag (rows) of the Newey–West standard errors: two windows of both wheels.
pub const HAC_LAG_ROWS: usize = 4;
/// Wheel speed above which a wheel counts as turning in one direction, rad/s.
pub const DIRECTION_SPEED_RAD_S: f64 = 2.0;
/// Time each wheel must turn each way, s.
pub const MIN_DIRECTION_S: f64 = 1.0;
/// Largest standard error of the torque ratio's half-difference under load (e − (η_L − η_R)/2,
/// with κ_L = 1 + e, κ_R = 1 − e and the gear losses η) that is worth writing: 0.75 % on e is 1.5 % on the ratio. A ratio error Δε moves a contact at
/// x by x(W − x)/W·Δε, at most W/4·Δε: 1.4 mm on the reference robot (W = 0.375 m).
pub const MAX_RATIO_HALF_STD: f64 = 0.0075;
/// Rows whose residual exceeds this many σ are dropped after the first pass.
pub const OUTLIER_SIGMAS: f64 = 5.0;

/// `cpe-estimator calibrate` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// The nominal robot configuration (TOML): its mass and mean torque constant are kept.
    #[arg(long)]
    pub config: PathBuf,
    /// A free-motion capture (the raw MBED stream, `-` for stdin): speeds both ways,
    /// accelerations and hard braking, turns in place both ways, pivots (ESTIMATOR.md).
    #[arg(long)]
    pub input: PathBuf,
    /// A capture of the robot pushing a box placed at the bumper's centre, straight (optional;
    /// `-` is not allowed here). It shows the torque-constant ratio, which free motion barely
    /// sees; without it the ratio stays as configured.
    #[arg(long, value_name = "CAPTURE")]
    pub centred_push: Option<PathBuf>,
    /// Where to write the calibrated config (never the config or the captures themselves).
    #[arg(long)]
    pub output: PathBuf,
}

/// Parameter indices in the regression, wheel blocks in core order [R, L].
const E: usize = 0;
const OFF: usize = 0;
const JW: usize = 1;
const FC: usize = 2;
const BV: usize = 3;
const ETA: usize = 4;
const JYAW: usize = 11;
const NP: usize = 12;

const fn wheel_param(wheel: usize, what: usize) -> usize {
    1 + 5 * wheel + what
}

/// One recorded segment (between restarts) of unwrapped samples, wheels [R, L].
#[derive(Debug, Clone, Default)]
struct Segment {
    t_s: Vec<f64>,
    theta_rad: Vec<[f64; 2]>,
    amps: Vec<[f64; 2]>,
}

/// Collects a capture's samples for [`calibrate`], unwrapped like the estimator does.
#[derive(Debug, Clone)]
pub struct Recorder {
    unwrap: Unwrapper,
    rad_per_count: [f64; 2],
    counts: [i64; 2],
    segments: Vec<Segment>,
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

/// One identified value.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The config key it goes to (`left.coulomb_nm`, `robot.yaw_inertia_kg_m2`, …).
    pub key: &'static str,
    /// The input config's value.
    pub nominal: f64,
    /// The identified value.
    pub value: f64,
    /// Its standard error (0 for a value kept as configured).
    pub std: f64,
    /// Kept as configured (not identifiable from this run), not fitted.
    pub kept: bool,
}

/// A parameter that the run does not excite.
#[derive(Debug, Clone, PartialEq)]
pub struct Missing {
    /// Its config key(s).
    pub key: &'static str,
    /// What the run lacks, for people.
    pub why: String,
}

/// Why a calibration was refused.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// Too few samples for any fit.
    #[error(
        "the capture has {windows} usable windows of {WINDOW} samples ({seconds:.1} s): too \
         short for a calibration (record the whole manoeuvre, about a minute)"
    )]
    TooShort {
        /// Usable windows.
        windows: usize,
        /// Their total length, s.
        seconds: f64,
    },
    /// Parameters the run does not excite.
    #[error("refused: the run does not excite {}", describe_missing(.0))]
    NotExcited(Vec<Missing>),
    /// A fitted value that is physically impossible.
    #[error(
        "refused: the fit gives {key} = {value:.6} ± {std:.6}, which is impossible ({why}); \
         the capture is not free motion of this robot, or the config's geometry is wrong"
    )]
    NotPhysical {
        /// The key.
        key: &'static str,
        /// The fitted value.
        value: f64,
        /// Its standard error.
        std: f64,
        /// Why it is impossible.
        why: &'static str,
    },
    /// The calibrated values together do not make a valid config.
    #[error("refused: the calibrated config is invalid: key `{key}` {problem}")]
    Invalid {
        /// The dotted key.
        key: String,
        /// What is wrong with it.
        problem: String,
    },
}

fn describe_missing(m: &[Missing]) -> String {
    m.iter()
        .map(|m| format!("{} ({})", m.key, m.why))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The result of a calibration.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The calibrated config (the input config with the identified values).
    pub config: RobotConfig,
    /// Every identified value.
    pub estimates: Vec<Estimate>,
    /// RMS residual of the fit, as a mean torque per window, N·m.
    pub residual_nm: f64,
    /// RMS residual of the input config's values on the same rows, N·m.
    pub nominal_residual_nm: f64,
    /// Windows × wheels used.
    pub rows: usize,
    /// Rows dropped as outliers.
    pub dropped: usize,
    /// Notes for people (kept values, clamped values).
    pub notes: Vec<String>,
}

impl Calibration {
    /// The estimate for `key`.
    pub fn get(&self, key: &str) -> Option<&Estimate> {
        self.estimates.iter().find(|e| e.key == key)
    }

    /// A table for people: each value with its std, and the fit residual.
    pub fn describe(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<32} {:>12} {:>12} {:>11}",
            "key", "nominal", "calibrated", "std"
        );
        for e in &self.estimates {
            let std = if e.kept {
                "kept".to_owned()
            } else {
                format!("{:.3e}", e.std)
            };
            let _ = writeln!(
                s,
                "{:<32} {:>12.6} {:>12.6} {:>11}",
                e.key, e.nominal, e.value, std
            );
        }
        let _ = writeln!(
            s,
            "fit residual: RMS {:.2} mN·m per window ({} rows, {} dropped as outliers); the \
             config's values give {:.2} mN·m",
            self.residual_nm * 1e3,
            self.rows,
            self.dropped,
            self.nominal_residual_nm * 1e3
        );
        for n in &self.notes {
            let _ = writeln!(s, "note: {n}");
        }
        s
    }
}

/// The regression rows of one pass: per row, the 12 regressors, the target, and the two
/// integrals the gear-loss regressor is rebuilt from.
struct Rows {
    a: Vec<[f64; NP]>,
    y: Vec<f64>,
    /// Per row: from the centred push (a left-minus-right difference row), not free motion.
    push: Vec<bool>,
}

impl Rows {
    /// The centred push's rows: per window, the left row minus the right row. A force at the
    /// bumper's centre loads both wheels with the same torque, so the difference has no
    /// unknown in it, and the torque-constant ratio shows at the size of the push torque.
    fn difference(w: Rows) -> Rows {
        let n = w.y.len() / 2;
        let mut d = Rows {
            a: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            push: vec![true; n],
        };
        for k in 0..n {
            let (r, l) = (2 * k + R, 2 * k + L);
            let a: [f64; NP] = std::array::from_fn(|i| w.a[l][i] - w.a[r][i]);
            d.a.push(a);
            d.y.push(w.y[l] - w.y[r]);
        }
        d
    }

    /// Each row's residual y − a·θ at the parameters `theta`.
    fn residuals(&self, theta: &[f64; NP]) -> Vec<f64> {
        self.a
            .iter()
            .zip(&self.y)
            .map(|(a, y)| y - a.iter().zip(theta).map(|(x, t)| x * t).sum::<f64>())
            .collect()
    }

    fn extend(&mut self, o: Rows) {
        self.a.extend(o.a);
        self.y.extend(o.y);
        self.push.extend(o.push);
    }
}

/// Per window and wheel, what the regressors are made of.
#[derive(Debug, Clone, Copy)]
struct WindowData {
    t_s: f64,
    /// [R, L] each.
    dw: [f64; 2],
    dtheta: [f64; 2],
    int_i: [f64; 2],
    int_s: [f64; 2],
}

/// What the run moved: windows, and time each wheel turned each way.
struct Motion {
    windows: Vec<WindowData>,
    /// Per window, per wheel: the samples (for the gear-loss integral): segment index, k0, k1.
    spans: Vec<(usize, usize, usize)>,
    forward_s: [f64; 2],
    backward_s: [f64; 2],
    speeds: Vec<Vec<[f64; 2]>>,
}

fn speeds(seg: &Segment) -> Vec<[f64; 2]> {
    let n = seg.t_s.len();
    let h = SPEED_HALF_SPAN;
    (0..n)
        .map(|k| {
            if k < h || k + h >= n {
                return [0.0; 2];
            }
            let dt = seg.t_s[k + h] - seg.t_s[k - h];
            [
                (seg.theta_rad[k + h][R] - seg.theta_rad[k - h][R]) / dt,
                (seg.theta_rad[k + h][L] - seg.theta_rad[k - h][L]) / dt,
            ]
        })
        .collect()
}

/// The running integral (trapezoid) of `f(k)` over a segment's samples, per wheel.
fn cumulative(t_s: &[f64], f: impl Fn(usize) -> [f64; 2]) -> Vec<[f64; 2]> {
    let mut c = Vec::with_capacity(t_s.len());
    let mut acc = [0.0; 2];
    c.push(acc);
    let mut prev = f(0);
    for k in 1..t_s.len() {
        let x = f(k);
        let dt = t_s[k] - t_s[k - 1];
        for j in [R, L] {
            acc[j] += 0.5 * (prev[j] + x[j]) * dt;
        }
        c.push(acc);
        prev = x;
    }
    c
}

/// The mean of `c` over the samples k − h … k + h (trapezoid weights): the same window that the
/// speed estimate at k averages over.
fn centred_mean(c: &[[f64; 2]], k: usize, j: usize) -> f64 {
    let h = SPEED_HALF_SPAN;
    let sum: f64 = c[k - h..=k + h].iter().map(|x| x[j]).sum();
    (sum - 0.5 * (c[k - h][j] + c[k + h][j])) / (2 * h) as f64
}

/// The change of the running integral `c` over the window k0 → k1, seen through the speed
/// estimate's averaging window. The speed at k is the mean speed over k ± h, so its change over
/// a window is the dynamics integrated over that window shifted by every u in ±h and averaged;
/// integrating the torques the same way keeps the two sides of the regression consistent
/// (without it, the smoothing of the speeds biases the inertias).
fn window_integral(c: &[[f64; 2]], k0: usize, k1: usize, j: usize) -> f64 {
    centred_mean(c, k1, j) - centred_mean(c, k0, j)
}

fn motion(rec: &Recorder, inv_eps: [f64; 2]) -> Motion {
    let h = SPEED_HALF_SPAN;
    let mut m = Motion {
        windows: Vec::new(),
        spans: Vec::new(),
        forward_s: [0.0; 2],
        backward_s: [0.0; 2],
        speeds: Vec::new(),
    };
    for (si, seg) in rec.segments.iter().enumerate() {
        let w = speeds(seg);
        let n = seg.t_s.len();
        let ci = cumulative(&seg.t_s, |k| seg.amps[k]);
        let cs = cumulative(&seg.t_s, |k| {
            [(w[k][R] * inv_eps[R]).tanh(), (w[k][L] * inv_eps[L]).tanh()]
        });
        let mut k0 = 2 * h;
        while k0 + WINDOW + 2 * h < n {
            let k1 = k0 + WINDOW;
            let mut d = WindowData {
                t_s: seg.t_s[k1] - seg.t_s[k0],
                dw: [w[k1][R] - w[k0][R], w[k1][L] - w[k0][L]],
                dtheta: [0.0; 2],
                int_i: [0.0; 2],
                int_s: [0.0; 2],
            };
            for j in [R, L] {
                d.dtheta[j] = window_integral(&seg.theta_rad, k0, k1, j);
                d.int_i[j] = window_integral(&ci, k0, k1, j);
                d.int_s[j] = window_integral(&cs, k0, k1, j);
            }
            for (k, wk) in w.iter().enumerate().take(k1).skip(k0) {
                let dt = seg.t_s[k + 1] - seg.t_s[k];
                for j in [R, L] {
                    if wk[j] > DIRECTION_SPEED_RAD_S {
                        m.forward_s[j] += dt;
                    } else if wk[j] < -DIRECTION_SPEED_RAD_S {
                        m.backward_s[j] += dt;
                    }
                }
            }
            m.windows.push(d);
            m.spans.push((si, k0, k1));
            k0 = k1;
        }
        m.speeds.push(w);
    }
    m
}

/// The dynamics' fixed quantities.
struct Fixed {
    /// r²M/4.
    rm: f64,
    /// (r/W)².
    q: f64,
    /// The config's torque constants, [R, L], N·m/A.
    kt: [f64; 2],
    inv_eps: [f64; 2],
}

/// Build the rows with the gear-loss regressor at torque constants `kt` and offsets `i0_a`.
fn build_rows(rec: &Recorder, m: &Motion, f: &Fixed, kt: [f64; 2], i0_a: [f64; 2]) -> Rows {
    let mut rows = Rows {
        a: Vec::with_capacity(2 * m.windows.len()),
        y: Vec::with_capacity(2 * m.windows.len()),
        push: vec![false; 2 * m.windows.len()],
    };
    // The gear-loss integrand depends on the torque constants and offsets of this pass.
    let cg: Vec<Vec<[f64; 2]>> = rec
        .segments
        .iter()
        .zip(&m.speeds)
        .map(|(seg, w)| {
            cumulative(&seg.t_s, |k| {
                [R, L].map(|j| {
                    (kt[j] * (seg.amps[k][j] - i0_a[j])).abs() * (w[k][j] * f.inv_eps[j]).tanh()
                })
            })
        })
        .collect();
    for (d, &(si, k0, k1)) in m.windows.iter().zip(&m.spans) {
        let int_g = [R, L].map(|j| window_integral(&cg[si], k0, k1, j));
        for j in [R, L] {
            let o = 1 - j;
            let sign = if j == L { 1.0 } else { -1.0 };
            let mut a = [0.0; NP];
            a[E] = sign * f.kt[j] * d.int_i[j];
            a[wheel_param(j, OFF)] = -d.t_s;
            a[wheel_param(j, JW)] = -d.dw[j];
            a[wheel_param(j, FC)] = -d.int_s[j];
            a[wheel_param(j, BV)] = -d.dtheta[j];
            a[wheel_param(j, ETA)] = -int_g[j];
            a[JYAW] = -f.q * (d.dw[j] - d.dw[o]);
            let y = f.rm * (d.dw[j] + d.dw[o]) - f.kt[j] * d.int_i[j];
            let inv_t = 1.0 / d.t_s;
            rows.a.push(a.map(|x| x * inv_t));
            rows.y.push(y * inv_t);
        }
    }
    rows
}

/// A least-squares solution over the `free` columns, the others fixed at `fixed_values`.
struct Solution {
    theta: [f64; NP],
    std: [f64; NP],
    /// The covariance of the fitted values (zero rows and columns for fixed ones).
    cov: [[f64; NP]; NP],
    residuals: Vec<f64>,
}

impl Solution {
    /// The standard error of the linear combination Σ g_i·θ_i.
    fn std_of(&self, g: &[f64; NP]) -> f64 {
        let mut v = 0.0;
        for i in 0..NP {
            for k in 0..NP {
                v += g[i] * self.cov[i][k] * g[k];
            }
        }
        v.max(0.0).sqrt()
    }
}

fn solve(
    rows: &Rows,
    keep: &[bool],
    free: &[bool; NP],
    fixed_values: &[f64; NP],
) -> Option<Solution> {
    let cols: Vec<usize> = (0..NP).filter(|&i| free[i]).collect();
    let idx: Vec<usize> = (0..rows.a.len()).filter(|&k| keep[k]).collect();
    let (n, p) = (idx.len(), cols.len());
    if n <= p + 1 {
        return None;
    }
    let mut a = DMatrix::<f64>::zeros(n, p);
    let mut y = DVector::<f64>::zeros(n);
    for (r, &k) in idx.iter().enumerate() {
        let mut yk = rows.y[k];
        for i in 0..NP {
            if !free[i] {
                yk -= rows.a[k][i] * fixed_values[i];
            }
        }
        y[r] = yk;
        for (c, &i) in cols.iter().enumerate() {
            a[(r, c)] = rows.a[k][i];
        }
    }
    // Normalize the columns; solve through the eigen-decomposition of the normal matrix, so
    // that an unexcited direction shows as a huge standard error instead of a failure.
    let norms: Vec<f64> = (0..p)
        .map(|c| a.column(c).norm().max(f64::MIN_POSITIVE))
        .collect();
    for (c, &s) in norms.iter().enumerate() {
        a.column_mut(c).scale_mut(1.0 / s);
    }
    let g = a.transpose() * &a;
    let eig = g.symmetric_eigen();
    let lmax = eig.eigenvalues.max().max(f64::MIN_POSITIVE);
    let floor = lmax * 1e-14;
    let inv_l = eig.eigenvalues.map(|l| 1.0 / l.max(floor));
    let g_inv = &eig.eigenvectors * DMatrix::from_diagonal(&inv_l) * eig.eigenvectors.transpose();
    let xn = &g_inv * (a.transpose() * &y);
    let e = &y - &a * &xn;
    // Newey–West meat.
    let gk: Vec<DVector<f64>> = (0..n).map(|r| a.row(r).transpose() * e[r]).collect();
    let mut meat = DMatrix::<f64>::zeros(p, p);
    for v in &gk {
        meat += v * v.transpose();
    }
    for lag in 1..=HAC_LAG_ROWS {
        let w = 1.0 - lag as f64 / (HAC_LAG_ROWS as f64 + 1.0);
        for r in lag..n {
            let c = &gk[r] * gk[r - lag].transpose();
            meat += (&c + c.transpose()) * w;
        }
    }
    let cov = &g_inv * meat * &g_inv * (n as f64 / (n - p) as f64);
    let mut theta = *fixed_values;
    let mut std = [0.0; NP];
    let mut cov_full = [[0.0; NP]; NP];
    for (c, &i) in cols.iter().enumerate() {
        theta[i] = xn[c] / norms[c];
        std[i] = cov[(c, c)].max(0.0).sqrt() / norms[c];
        for (d, &k) in cols.iter().enumerate() {
            cov_full[i][k] = cov[(c, d)] / (norms[c] * norms[d]);
        }
    }
    let residuals = rows.residuals(&theta);
    Some(Solution {
        theta,
        std,
        cov: cov_full,
        residuals,
    })
}

fn rms(v: &[f64], keep: &[bool]) -> f64 {
    let (s, n) = v
        .iter()
        .zip(keep)
        .filter(|(_, &k)| k)
        .fold((0.0, 0usize), |(s, n), (x, _)| (s + x * x, n + 1));
    (s / n.max(1) as f64).sqrt()
}

/// Round to 6 significant digits (the std is always far larger than that).
fn round6(x: f64) -> f64 {
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// Identify the drive parameters of the robot of `nominal` from the free motion in `rec` and,
/// if given, a straight push of a box placed at the bumper's centre in `push` (which shows the
/// torque-constant ratio; without it the ratio stays as configured, with a note).
pub fn calibrate(
    nominal: &RobotConfig,
    rec: &Recorder,
    push: Option<&Recorder>,
) -> Result<Calibration, CalibrateError> {
    let p = &nominal.robot;
    let wheels = [&nominal.right, &nominal.left];
    let f = Fixed {
        rm: p.wheel_radius_m * p.wheel_radius_m * p.mass_kg / 4.0,
        q: (p.wheel_radius_m / p.track_width_m).powi(2),
        kt: wheels.map(|w| w.torque_constant_nm_per_a),
        inv_eps: wheels.map(|w| 1.0 / w.coulomb_smoothing_rad_s),
    };
    let m = motion(rec, f.inv_eps);
    let mp = push.map(|p| (p, motion(p, f.inv_eps)));
    // Free-motion rows, then the centred push's difference rows.
    let all_rows = |kt: [f64; 2], i0: [f64; 2]| {
        let mut rows = build_rows(rec, &m, &f, kt, i0);
        if let Some((p, mp)) = &mp {
            rows.extend(Rows::difference(build_rows(p, mp, &f, kt, i0)));
        }
        rows
    };
    let seconds: f64 = m.windows.iter().map(|w| w.t_s).sum();
    if m.windows.len() < 100 {
        return Err(CalibrateError::TooShort {
            windows: m.windows.len(),
            seconds,
        });
    }
    let side = |j: usize| if j == L { "left" } else { "right" };
    // Each wheel both ways, or friction and offset cannot be told apart.
    let mut missing = Vec::new();
    for j in [R, L] {
        if m.forward_s[j] < MIN_DIRECTION_S || m.backward_s[j] < MIN_DIRECTION_S {
            missing.push(Missing {
                key: if j == L {
                    "left.coulomb_nm and left.current_offset_ma"
                } else {
                    "right.coulomb_nm and right.current_offset_ma"
                },
                why: format!(
                    "the {} wheel turned forward {:.1} s and backward {:.1} s faster than {} \
                     rad/s; each way needs at least {} s to tell friction from a current offset",
                    side(j),
                    m.forward_s[j],
                    m.backward_s[j],
                    DIRECTION_SPEED_RAD_S,
                    MIN_DIRECTION_S
                ),
            });
        }
    }
    if !missing.is_empty() {
        return Err(CalibrateError::NotExcited(missing));
    }

    // The config's values, as a parameter vector.
    let mut nominal_theta = [0.0; NP];
    for j in [R, L] {
        let w = wheels[j];
        nominal_theta[wheel_param(j, OFF)] =
            w.torque_constant_nm_per_a * w.current_offset_ma * 1e-3;
        nominal_theta[wheel_param(j, JW)] = w.inertia_kg_m2;
        nominal_theta[wheel_param(j, FC)] = w.coulomb_nm;
        nominal_theta[wheel_param(j, BV)] = w.viscous_nm_s;
        nominal_theta[wheel_param(j, ETA)] = w.gear_loss_fraction;
    }
    nominal_theta[JYAW] = p.yaw_inertia_kg_m2;
    let i0_nominal = wheels.map(|w| w.current_offset_ma * 1e-3);
    let nominal_rows = all_rows(f.kt, i0_nominal);
    let all = vec![true; nominal_rows.y.len()];
    let nominal_res = nominal_rows.residuals(&nominal_theta);

    let mut free = [true; NP];
    let mut notes = Vec::new();
    let mut kt = f.kt;
    let mut i0 = i0_nominal;
    let mut keep = all.clone();
    let mut sol = None;
    for pass in 0..3 {
        let rows = all_rows(kt, i0);
        let mut s = solve(&rows, &keep, &free, &nominal_theta).ok_or(CalibrateError::TooShort {
            windows: m.windows.len(),
            seconds,
        })?;
        let mut refit = false;
        // Without a centred push, the torque-constant ratio shows only through the wheels'
        // coupling r²(M/4 − J/W²), which is small on most robots: where the run cannot see it,
        // it stays as configured (with a note; a push is asked for).
        if pass == 0 && push.is_none() && free[E] && s.std[E] > MAX_RATIO_HALF_STD {
            free[E] = false;
            refit = true;
            notes.push(format!(
                "left/right.torque_constant_nm_per_a kept as configured: free motion of this \
                 robot cannot see their ratio (± {:.1} %; the wheels' coupling r²(M/4 − J/W²) is \
                 {:.2e} kg·m²). A torque-constant mismatch moves every contact estimate: record \
                 a straight push of a box placed at the bumper's centre and give it as \
                 --centred-push",
                200.0 * s.std[E],
                f.rm - f.q * p.yaw_inertia_kg_m2,
            ));
        }
        // The gear loss is optional: where the run cannot tell it from Coulomb friction, it
        // stays as configured.
        for j in [R, L] {
            let i = wheel_param(j, ETA);
            if free[i] && s.std[i] > 0.01 {
                free[i] = false;
                refit = true;
                notes.push(format!(
                    "{}.gear_loss_fraction kept as configured: the run cannot tell it from \
                     Coulomb friction (± {:.3}); brake hard while moving, both ways",
                    side(j),
                    s.std[i]
                ));
            }
        }
        if refit {
            s = solve(&rows, &keep, &free, &nominal_theta).ok_or(CalibrateError::TooShort {
                windows: m.windows.len(),
                seconds,
            })?;
        }
        if pass == 0 {
            // Free-motion rows and push rows have their own residual scale.
            let group_rms = |g: bool| {
                let sel: Vec<bool> = rows.push.iter().map(|&p| p == g).collect();
                rms(&s.residuals, &sel)
            };
            let sigma = [group_rms(false), group_rms(true)];
            keep = s
                .residuals
                .iter()
                .zip(&rows.push)
                .map(|(r, &p)| r.abs() <= OUTLIER_SIGMAS * sigma[usize::from(p)])
                .collect();
        }
        for j in [R, L] {
            let sign = if j == L { 1.0 } else { -1.0 };
            kt[j] = f.kt[j] * (1.0 + sign * s.theta[E]);
            i0[j] = s.theta[wheel_param(j, OFF)] / kt[j];
        }
        sol = Some(s);
    }
    let s = sol.unwrap_or_else(|| unreachable!("three passes ran"));

    // Excitation: every fitted value must be determined well enough to be worth writing.
    let mut missing = Vec::new();
    let rel = |i: usize, frac: f64, floor: f64| s.std[i] > (frac * s.theta[i].abs()).max(floor);
    // What moves a contact estimate is the ratio of the torques under load: with gear losses,
    // (1 + e)(1 − η_L) over (1 − e)(1 − η_R), whose half-difference is e − (η_L − η_R)/2. A
    // forward push sees that combination, not e and the losses apart.
    let mut under_load = [0.0; NP];
    under_load[E] = 1.0;
    under_load[wheel_param(L, ETA)] = -0.5;
    under_load[wheel_param(R, ETA)] = 0.5;
    let ratio_half_std = s.std_of(&under_load);
    if free[E] && ratio_half_std > MAX_RATIO_HALF_STD {
        missing.push(Missing {
            key: "left/right.torque_constant_nm_per_a (their ratio under load)",
            why: format!(
                "± {:.2} % from these runs; the centred push must be straight, with the box at \
                 the bumper's centre, for several seconds at a steady push force",
                200.0 * ratio_half_std
            ),
        });
    }
    for j in [R, L] {
        let names: [&'static str; 4] = if j == L {
            [
                "left.current_offset_ma",
                "left.inertia_kg_m2",
                "left.coulomb_nm",
                "left.viscous_nm_s",
            ]
        } else {
            [
                "right.current_offset_ma",
                "right.inertia_kg_m2",
                "right.coulomb_nm",
                "right.viscous_nm_s",
            ]
        };
        let off_ma_std = s.std[wheel_param(j, OFF)] / kt[j] * 1e3;
        if off_ma_std > 2.0 {
            missing.push(Missing {
                key: names[0],
                why: format!("± {off_ma_std:.1} mA; drive both ways at several speeds"),
            });
        }
        if rel(wheel_param(j, JW), 0.05, 0.0) {
            missing.push(Missing {
                key: names[1],
                why: "accelerate and brake hard, both ways".into(),
            });
        }
        if rel(wheel_param(j, FC), 0.10, 0.003) {
            missing.push(Missing {
                key: names[2],
                why: "drive both ways at several speeds".into(),
            });
        }
        if rel(wheel_param(j, BV), 0.10, 3e-4) {
            missing.push(Missing {
                key: names[3],
                why: "drive at several speeds, slow and fast".into(),
            });
        }
    }
    if rel(JYAW, 0.05, 0.0) {
        missing.push(Missing {
            key: "robot.yaw_inertia_kg_m2",
            why: format!(
                "± {:.0} % from this run; it needs yaw accelerations: turn in place both ways, \
                 starting and stopping briskly",
                100.0 * s.std[JYAW] / s.theta[JYAW].abs().max(f64::MIN_POSITIVE)
            ),
        });
    }
    if !missing.is_empty() {
        return Err(CalibrateError::NotExcited(missing));
    }

    // Physical plausibility; a friction a little below zero (within 3 σ) is zero.
    let mut theta = s.theta;
    let impossible = |key, i: usize, why| CalibrateError::NotPhysical {
        key,
        value: s.theta[i],
        std: s.std[i],
        why,
    };
    for (i, key) in [
        (wheel_param(L, JW), "left.inertia_kg_m2"),
        (wheel_param(R, JW), "right.inertia_kg_m2"),
        (JYAW, "robot.yaw_inertia_kg_m2"),
    ] {
        if theta[i] <= 0.0 {
            return Err(impossible(key, i, "an inertia must be positive"));
        }
    }
    for (i, key) in [
        (wheel_param(L, FC), "left.coulomb_nm"),
        (wheel_param(R, FC), "right.coulomb_nm"),
        (wheel_param(L, BV), "left.viscous_nm_s"),
        (wheel_param(R, BV), "right.viscous_nm_s"),
        (wheel_param(L, ETA), "left.gear_loss_fraction"),
        (wheel_param(R, ETA), "right.gear_loss_fraction"),
    ] {
        if theta[i] < 0.0 {
            if theta[i] < -3.0 * s.std[i] {
                return Err(impossible(key, i, "friction cannot drive the wheel"));
            }
            notes.push(format!(
                "{key}: {:.2e} ± {:.2e} is zero within its std; written as 0",
                theta[i], s.std[i]
            ));
            theta[i] = 0.0;
        }
    }
    if theta[wheel_param(L, ETA)] >= 1.0 || theta[wheel_param(R, ETA)] >= 1.0 {
        let i = if theta[wheel_param(L, ETA)] >= 1.0 {
            wheel_param(L, ETA)
        } else {
            wheel_param(R, ETA)
        };
        return Err(impossible(
            "gear_loss_fraction",
            i,
            "a drive cannot lose all its torque",
        ));
    }

    // The calibrated config.
    let mut cfg = nominal.clone();
    let mut est = Vec::new();
    let mut push = |key: &'static str, nominal: f64, value: f64, std: f64, kept: bool| {
        est.push(Estimate {
            key,
            nominal,
            value: round6(value),
            std,
            kept,
        });
        round6(value)
    };
    for j in [L, R] {
        let sign = if j == L { 1.0 } else { -1.0 };
        let kt_j = f.kt[j] * (1.0 + sign * theta[E]);
        let kt_std = if free[E] { f.kt[j] * s.std[E] } else { 0.0 };
        let off_ma = theta[wheel_param(j, OFF)] / kt_j * 1e3;
        let off_std = s.std[wheel_param(j, OFF)] / kt_j * 1e3;
        let eta_kept = !free[wheel_param(j, ETA)];
        let keys: [&'static str; 6] = if j == L {
            [
                "left.torque_constant_nm_per_a",
                "left.current_offset_ma",
                "left.inertia_kg_m2",
                "left.coulomb_nm",
                "left.viscous_nm_s",
                "left.gear_loss_fraction",
            ]
        } else {
            [
                "right.torque_constant_nm_per_a",
                "right.current_offset_ma",
                "right.inertia_kg_m2",
                "right.coulomb_nm",
                "right.viscous_nm_s",
                "right.gear_loss_fraction",
            ]
        };
        let w = if j == L {
            &mut cfg.left
        } else {
            &mut cfg.right
        };
        w.torque_constant_nm_per_a =
            push(keys[0], w.torque_constant_nm_per_a, kt_j, kt_std, !free[E]);
        w.current_offset_ma = push(keys[1], w.current_offset_ma, off_ma, off_std, false);
        for (key, field, what) in [
            (keys[2], &mut w.inertia_kg_m2, JW),
            (keys[3], &mut w.coulomb_nm, FC),
            (keys[4], &mut w.viscous_nm_s, BV),
        ] {
            let i = wheel_param(j, what);
            *field = push(key, *field, theta[i], s.std[i], false);
        }
        w.gear_loss_fraction = push(
            keys[5],
            w.gear_loss_fraction,
            theta[wheel_param(j, ETA)],
            if eta_kept {
                0.0
            } else {
                s.std[wheel_param(j, ETA)]
            },
            eta_kept,
        );
    }
    cfg.robot.yaw_inertia_kg_m2 = push(
        "robot.yaw_inertia_kg_m2",
        p.yaw_inertia_kg_m2,
        theta[JYAW],
        s.std[JYAW],
        false,
    );
    // What is left of the torque ratio's uncertainty goes into `std_m`. The written ratio under
    // load is (1 + e)(1 − η_L)/((1 − e)(1 − η_R)) ≈ 1 + 2e − η_L + η_R; its std is taken with the
    // terms as if independent. The fit's own combined std (`ratio_half_std`) is smaller, since e
    // and the losses are correlated, but it holds for the fit's values only, not once a loss
    // below zero is written as 0 (on the kt robot: 0.08 % where the written ratio was 0.46 %
    // off).
    if free[E] {
        let eta_std = |j: usize| {
            let i = wheel_param(j, ETA);
            if free[i] {
                s.std[i]
            } else {
                0.0
            }
        };
        let ratio_std =
            round6(((2.0 * s.std[E]).powi(2) + eta_std(L).powi(2) + eta_std(R).powi(2)).sqrt());
        notes.push(format!(
            "estimator.torque_ratio_std = {ratio_std} (the std of the torque ratio under load \
             as written; it was {}): std_m carries it",
            nominal.estimator.torque_ratio_std
        ));
        cfg.estimator.torque_ratio_std = ratio_std;
    }
    if let Err((key, problem)) = cfg.validate() {
        return Err(CalibrateError::Invalid { key, problem });
    }
    Ok(Calibration {
        config: cfg,
        estimates: est,
        residual_nm: rms(&s.residuals, &keep),
        nominal_residual_nm: rms(&nominal_res, &keep),
        rows: keep.iter().filter(|&&k| k).count(),
        dropped: keep.iter().filter(|&&k| !k).count(),
        notes,
    })
}

/// Read a capture into a [`Recorder`]; `what` names it in errors.
fn record(
    nominal: &RobotConfig,
    input: &mut dyn Read,
    what: &str,
    on_progress: impl FnMut(u64),
) -> anyhow::Result<Recorder> {
    let mut rec = Recorder::new(nominal);
    read_samples(input, on_progress, |s| {
        rec.push(s);
        Ok(())
    })
    .with_context(|| format!("reading the {what}"))?;
    if rec.samples() == 0 {
        bail!(
            "no sample decoded from the {what}: it is not a capture of the MBED stream \
             (`$CPE1,…*CS` lines, as `cpe-bridge serial --record` writes them)"
        );
    }
    Ok(rec)
}

/// Calibrate from a free-motion capture read from `input` and, if given, a centred push read
/// from `push`.
pub fn calibrate_reader(
    nominal: &RobotConfig,
    input: &mut dyn Read,
    push: Option<&mut dyn Read>,
    mut on_progress: impl FnMut(u64),
) -> anyhow::Result<Calibration> {
    let mut first = 0u64;
    let rec = record(nominal, input, "free-motion capture", |b| {
        first = b;
        on_progress(b);
    })?;
    let push = match push {
        Some(p) => Some(record(nominal, p, "centred push", |b| {
            on_progress(first + b)
        })?),
        None => None,
    };
    Ok(calibrate(nominal, &rec, push.as_ref())?)
}

/// The same file, for an output that may not exist yet.
fn same_file(a: &Path, b: &Path) -> bool {
    let canon = |p: &Path| {
        p.canonicalize().ok().or_else(|| {
            let parent = p.parent().filter(|d| !d.as_os_str().is_empty());
            let dir = parent.map_or_else(|| Path::new(".").canonicalize(), Path::canonicalize);
            dir.ok().zip(p.file_name()).map(|(d, n)| d.join(n))
        })
    };
    match (canon(a), canon(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// Write `cfg` to `path` atomically: a temporary file beside it, loaded back and compared, then
/// renamed. `header` goes first, as TOML comments.
pub fn write_config(cfg: &RobotConfig, header: &str, path: &Path) -> anyhow::Result<()> {
    let body = cfg
        .to_toml_string()
        .context("serializing the calibrated config")?;
    let mut text = String::new();
    for line in header.lines() {
        let _ = writeln!(text, "# {line}");
    }
    text.push('\n');
    text.push_str(&body);
    let name = path
        .file_name()
        .with_context(|| format!("output {} is not a file name", path.display()))?;
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        f.write_all(text.as_bytes())
            .and_then(|()| f.sync_all())
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        let back = RobotConfig::load(&tmp).context("the written config does not load back")?;
        if back != *cfg {
            bail!("the written config reads back different values (serializer round trip)");
        }
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Run a calibration (the `calibrate` subcommand).
pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    let mut inputs = vec![("capture", &args.input), ("config", &args.config)];
    if let Some(p) = &args.centred_push {
        inputs.push(("centred push", p));
    }
    for (what, p) in inputs {
        if same_file(p, &args.output) {
            bail!(
                "refusing to overwrite the {what} {} with the calibrated config: give another \
                 --output",
                p.display()
            );
        }
    }
    let nominal = RobotConfig::load(&args.config)?;
    let (mut input, size) = open_input(&args.input)?;
    let mut push = match &args.centred_push {
        Some(p) if p.as_os_str() == "-" => bail!("--centred-push must be a file, not stdin"),
        Some(p) => Some(open_input(p)?),
        None => None,
    };
    let total = size
        .zip(push.as_ref().map_or(Some(0), |p| p.1))
        .map(|(a, b)| a + b);
    let cal = with_progress(total, crate::offline::PROGRESS_MIN_BYTES, |progress| {
        calibrate_reader(
            &nominal,
            &mut input,
            push.as_mut().map(|p| &mut *p.0 as &mut dyn Read),
            progress,
        )
    })
    .with_context(|| format!("calibrating from {}", args.input.display()))?;
    let table = cal.describe();
    print!("{table}");
    let header = format!(
        "Calibrated by cpe-estimator calibrate from {} on {} (mass and mean torque constant as \
         configured).\n{table}",
        args.input.display(),
        args.config.display()
    );
    write_config(&cal.config, &header, &args.output)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!("calibrated config written to {}", args.output.display());
    Ok(())
}
