//! The regression: a capture cut into windows ([`motion`]), the rows of the wheel-space
//! dynamics per window and wheel ([`build_rows`], [`Runs::rows`]), and the least squares with
//! its Newey–West standard errors ([`solve`]).

use cpe_protocol::config::RobotConfig;
use nalgebra::{DMatrix, DVector};

use super::recorder::{Recorder, Segment};
use super::{DIRECTION_SPEED_RAD_S, HAC_LAG_ROWS, SPEED_HALF_SPAN, WINDOW};
use crate::core::dynamics::{L, R};

/// Parameter indices in the regression, wheel blocks in core order [R, L].
pub(super) const E: usize = 0;
pub(super) const OFF: usize = 0;
pub(super) const JW: usize = 1;
pub(super) const FC: usize = 2;
pub(super) const BV: usize = 3;
pub(super) const ETA: usize = 4;
pub(super) const JYAW: usize = 11;
pub(super) const NP: usize = 12;

pub(super) const fn wheel_param(wheel: usize, what: usize) -> usize {
    1 + 5 * wheel + what
}

/// The regression rows of one pass: per row, the 12 regressors, the target, and the two
/// integrals the gear-loss regressor is rebuilt from.
pub(super) struct Rows {
    pub a: Vec<[f64; NP]>,
    pub y: Vec<f64>,
    /// Per row: from the centred push (a left-minus-right difference row), not free motion.
    pub push: Vec<bool>,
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
    pub(super) fn residuals(&self, theta: &[f64; NP]) -> Vec<f64> {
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
pub(super) struct WindowData {
    pub t_s: f64,
    /// [R, L] each.
    dw: [f64; 2],
    dtheta: [f64; 2],
    int_i: [f64; 2],
    int_s: [f64; 2],
}

/// What the run moved: windows, and time each wheel turned each way.
pub(super) struct Motion {
    pub windows: Vec<WindowData>,
    /// Per window, per wheel: the samples (for the gear-loss integral): segment index, k0, k1.
    spans: Vec<(usize, usize, usize)>,
    pub forward_s: [f64; 2],
    pub backward_s: [f64; 2],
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

pub(super) fn motion(rec: &Recorder, inv_eps: [f64; 2]) -> Motion {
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
pub(super) struct Fixed {
    /// r²M/4.
    pub rm: f64,
    /// (r/W)².
    pub q: f64,
    /// The config's torque constants, [R, L], N·m/A.
    pub kt: [f64; 2],
    pub inv_eps: [f64; 2],
}

impl Fixed {
    /// The fixed quantities of the robot of `nominal`.
    pub(super) fn new(nominal: &RobotConfig) -> Self {
        let p = &nominal.robot;
        let wheels = [&nominal.right, &nominal.left];
        Self {
            rm: p.wheel_radius_m * p.wheel_radius_m * p.mass_kg / 4.0,
            q: (p.wheel_radius_m / p.track_width_m).powi(2),
            kt: wheels.map(|w| w.torque_constant_nm_per_a),
            inv_eps: wheels.map(|w| 1.0 / w.coulomb_smoothing_rad_s),
        }
    }
}

/// The captures of one identification, cut into windows: the free motion and, where there is
/// one, the centred push.
pub(super) struct Runs<'a> {
    pub rec: &'a Recorder,
    pub m: Motion,
    pub push: Option<(&'a Recorder, Motion)>,
}

impl Runs<'_> {
    /// Free-motion rows, then the centred push's difference rows, with the gear-loss regressor
    /// at torque constants `kt` and offsets `i0`.
    pub(super) fn rows(&self, f: &Fixed, kt: [f64; 2], i0: [f64; 2]) -> Rows {
        let mut rows = build_rows(self.rec, &self.m, f, kt, i0);
        if let Some((p, mp)) = &self.push {
            rows.extend(Rows::difference(build_rows(p, mp, f, kt, i0)));
        }
        rows
    }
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
pub(super) struct Solution {
    pub theta: [f64; NP],
    pub std: [f64; NP],
    /// The covariance of the fitted values (zero rows and columns for fixed ones).
    cov: [[f64; NP]; NP],
    pub residuals: Vec<f64>,
}

impl Solution {
    /// The standard error of the linear combination Σ g_i·θ_i.
    pub(super) fn std_of(&self, g: &[f64; NP]) -> f64 {
        let mut v = 0.0;
        for i in 0..NP {
            for k in 0..NP {
                v += g[i] * self.cov[i][k] * g[k];
            }
        }
        v.max(0.0).sqrt()
    }
}

pub(super) fn solve(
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

pub(super) fn rms(v: &[f64], keep: &[bool]) -> f64 {
    let (s, n) = v
        .iter()
        .zip(keep)
        .filter(|(_, &k)| k)
        .fold((0.0, 0usize), |(s, n), (x, _)| (s + x * x, n + 1));
    (s / n.max(1) as f64).sqrt()
}
