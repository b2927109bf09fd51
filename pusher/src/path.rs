//! The box's path as geometry: lines and arcs by arc length, and the projection of a point onto
//! it (its progress, the path's direction and curvature there, the signed lateral error).

use cpe_protocol::push::{PathError, PathMsg, PathSegment};
use nalgebra::Vector2;
use std::f64::consts::{PI, TAU};

/// A 2-D point or vector, m.
pub type Vec2 = Vector2<f64>;

/// The unit vector of heading `h`.
pub fn dir(h_rad: f64) -> Vec2 {
    Vec2::new(h_rad.cos(), h_rad.sin())
}

/// The left normal of heading `h`.
pub fn left(h_rad: f64) -> Vec2 {
    Vec2::new(-h_rad.sin(), h_rad.cos())
}

/// `a` wrapped to (−π, π].
pub fn wrap(a_rad: f64) -> f64 {
    let w = (a_rad + PI).rem_euclid(TAU) - PI;
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// One piece of constant curvature (0: a line), by arc length from `s0_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    s0_m: f64,
    length_m: f64,
    p0: Vec2,
    h0_rad: f64,
    curvature_per_m: f64,
}

impl Piece {
    fn point_at(&self, u_m: f64) -> Vec2 {
        let k = self.curvature_per_m;
        if k == 0.0 {
            self.p0 + dir(self.h0_rad) * u_m
        } else {
            self.p0 + (left(self.h0_rad) - left(self.h0_rad + k * u_m)) / k
        }
    }

    fn heading_at(&self, u_m: f64) -> f64 {
        wrap(self.h0_rad + self.curvature_per_m * u_m)
    }

    /// The arc length within the piece (clamped to it) nearest to `p`.
    fn nearest_u(&self, p: Vec2) -> f64 {
        let k = self.curvature_per_m;
        if k == 0.0 {
            return (p - self.p0)
                .dot(&dir(self.h0_rad))
                .clamp(0.0, self.length_m);
        }
        let centre = self.p0 + left(self.h0_rad) / k;
        let q = p - centre;
        if q.norm() < 1e-12 {
            return 0.0;
        }
        // The heading whose radius points at p: centre − n(h)/k = the point, so n(h) = −k·q̂.
        // n(h) = (−sin h, cos h).
        let n = -q.normalize() * k.signum();
        let h = (-n.x).atan2(n.y);
        let base = wrap(h - self.h0_rad) / k;
        let turn_m = TAU / k.abs();
        let mut best = (f64::INFINITY, 0.0);
        for j in -2..=2 {
            let u = (base + f64::from(j) * turn_m).clamp(0.0, self.length_m);
            let d2 = (self.point_at(u) - p).norm_squared();
            if d2 < best.0 {
                best = (d2, u);
            }
        }
        best.1
    }
}

/// Where a point stands relative to the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the nearest path point, m (0 … length).
    pub s_m: f64,
    /// That point.
    pub point: Vec2,
    /// The path's direction there, rad.
    pub heading_rad: f64,
    /// The path's signed curvature there, 1/m (positive turning left).
    pub curvature_per_m: f64,
    /// Signed distance of the point from the path, m, positive to the left of its direction.
    pub lateral_m: f64,
    /// Euclidean distance of the point from the nearest path point, m.
    pub distance_m: f64,
}

/// A path: pieces of constant curvature, joined end to end.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pieces: Vec<Piece>,
    length_m: f64,
}

impl Path {
    /// The geometry of a [`PathMsg`] (checked with [`PathMsg::validate`]).
    pub fn from_msg(msg: &PathMsg) -> Result<Self, PathError> {
        msg.validate()?;
        let mut pieces = Vec::new();
        let mut s0_m = 0.0;
        if let Some(start) = msg.start {
            let mut p0 = Vec2::new(start.x_m, start.y_m);
            let mut h0_rad = wrap(start.heading_rad);
            for seg in &msg.segments {
                let (length_m, curvature_per_m) = match *seg {
                    PathSegment::Line { length_m } => (length_m, 0.0),
                    PathSegment::Arc {
                        radius_m,
                        angle_rad,
                    } => (radius_m * angle_rad.abs(), angle_rad.signum() / radius_m),
                };
                let piece = Piece {
                    s0_m,
                    length_m,
                    p0,
                    h0_rad,
                    curvature_per_m,
                };
                p0 = piece.point_at(length_m);
                h0_rad = piece.heading_at(length_m);
                s0_m += length_m;
                pieces.push(piece);
            }
        } else {
            for w in msg.points_m.windows(2) {
                let (a, b) = (Vec2::new(w[0][0], w[0][1]), Vec2::new(w[1][0], w[1][1]));
                let length_m = (b - a).norm();
                pieces.push(Piece {
                    s0_m,
                    length_m,
                    p0: a,
                    h0_rad: (b.y - a.y).atan2(b.x - a.x),
                    curvature_per_m: 0.0,
                });
                s0_m += length_m;
            }
        }
        Ok(Self {
            pieces,
            length_m: s0_m,
        })
    }

    /// Its length, m.
    pub fn length_m(&self) -> f64 {
        self.length_m
    }

    fn piece_at(&self, s_m: f64) -> &Piece {
        let i = self
            .pieces
            .partition_point(|p| p.s0_m + p.length_m < s_m)
            .min(self.pieces.len() - 1);
        &self.pieces[i]
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn point_at(&self, s_m: f64) -> Vec2 {
        let s = s_m.clamp(0.0, self.length_m);
        let p = self.piece_at(s);
        p.point_at(s - p.s0_m)
    }

    /// The direction at arc length `s` (clamped), rad.
    pub fn heading_at(&self, s_m: f64) -> f64 {
        let s = s_m.clamp(0.0, self.length_m);
        let p = self.piece_at(s);
        p.heading_at(s - p.s0_m)
    }

    /// The curvature at arc length `s` (clamped), 1/m.
    pub fn curvature_at(&self, s_m: f64) -> f64 {
        self.piece_at(s_m.clamp(0.0, self.length_m)).curvature_per_m
    }

    /// The largest |curvature| over arc lengths `from … to`, 1/m.
    pub fn max_abs_curvature(&self, from_m: f64, to_m: f64) -> f64 {
        self.pieces
            .iter()
            .filter(|p| p.s0_m <= to_m && p.s0_m + p.length_m >= from_m)
            .map(|p| p.curvature_per_m.abs())
            .fold(0.0, f64::max)
    }

    /// The signed curvature of largest magnitude over `from … to`, 1/m (0 on lines).
    pub fn peak_curvature(&self, from_m: f64, to_m: f64) -> f64 {
        self.pieces
            .iter()
            .filter(|p| p.s0_m <= to_m && p.s0_m + p.length_m >= from_m)
            .map(|p| p.curvature_per_m)
            .fold(0.0, |a: f64, k| if k.abs() > a.abs() { k } else { a })
    }

    /// The projection of `p` onto the path, searching the arc lengths `window` (all of it with
    /// `None`): the nearest point, first in arc length on a tie.
    pub fn project(&self, p: Vec2, window: Option<(f64, f64)>) -> Projection {
        let (lo, hi) = window.unwrap_or((0.0, self.length_m));
        let mut best: Option<(f64, &Piece, f64)> = None;
        for piece in &self.pieces {
            if piece.s0_m > hi || piece.s0_m + piece.length_m < lo {
                continue;
            }
            let u = piece.nearest_u(p).clamp(
                (lo - piece.s0_m).max(0.0),
                (hi - piece.s0_m).min(piece.length_m),
            );
            let d2 = (piece.point_at(u) - p).norm_squared();
            if best.is_none_or(|b| d2 < b.0 - 1e-12) {
                best = Some((d2, piece, u));
            }
        }
        let (d2, piece, u) = best.unwrap_or_else(|| {
            let last = &self.pieces[self.pieces.len() - 1];
            let u = last.length_m;
            ((last.point_at(u) - p).norm_squared(), last, u)
        });
        let point = piece.point_at(u);
        let heading_rad = piece.heading_at(u);
        Projection {
            s_m: piece.s0_m + u,
            point,
            heading_rad,
            curvature_per_m: piece.curvature_per_m,
            lateral_m: (p - point).dot(&left(heading_rad)),
            distance_m: d2.sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cpe_protocol::push::PathStart;

    fn arc_path(radius_m: f64, angle_rad: f64) -> Path {
        Path::from_msg(&PathMsg::segments(
            PathStart {
                x_m: 1.0,
                y_m: 0.0,
                heading_rad: 0.0,
            },
            vec![
                PathSegment::Line { length_m: 0.5 },
                PathSegment::Arc {
                    radius_m,
                    angle_rad,
                },
            ],
        ))
        .expect("path")
    }

    #[test]
    fn a_quarter_circle_ends_where_geometry_says() {
        let p = arc_path(2.0, PI / 2.0);
        assert!((p.length_m() - (0.5 + PI)).abs() < 1e-12);
        let end = p.point_at(p.length_m());
        assert!((end - Vec2::new(3.5, 2.0)).norm() < 1e-9, "{end}");
        assert!((p.heading_at(p.length_m()) - PI / 2.0).abs() < 1e-12);
        let right = arc_path(2.0, -PI / 2.0);
        let end = right.point_at(right.length_m());
        assert!((end - Vec2::new(3.5, -2.0)).norm() < 1e-9, "{end}");
    }

    #[test]
    fn a_point_inside_a_left_arc_is_to_the_left() {
        let p = arc_path(2.0, PI / 2.0);
        // Centre of the arc (1.5, 2); the point halfway round, 0.1 m towards the centre.
        let mid = Vec2::new(1.5, 2.0) + dir(-PI / 4.0) * 1.9;
        let j = p.project(mid, None);
        assert!((j.lateral_m - 0.1).abs() < 1e-9, "{j:?}");
        assert!((j.s_m - (0.5 + PI / 2.0)).abs() < 1e-9, "{j:?}");
        assert!((j.curvature_per_m - 0.5).abs() < 1e-12);
        // On the line, to the right.
        let j = p.project(Vec2::new(1.2, -0.05), None);
        assert!((j.lateral_m + 0.05).abs() < 1e-12 && (j.s_m - 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_window_keeps_an_s_curve_from_jumping() {
        let p = Path::from_msg(&PathMsg::polyline(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))
            .expect("path");
        let q = Vec2::new(0.95, 0.3);
        assert!((p.project(q, None).s_m - 1.3).abs() < 1e-12);
        let windowed = p.project(q, Some((0.0, 1.0)));
        assert!((windowed.s_m - 0.95).abs() < 1e-12, "{windowed:?}");
    }

    #[test]
    fn wrap_stays_in_the_half_open_interval() {
        for a in [-7.0, -PI, -1.0, 0.0, PI, 4.0, 13.0] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} → {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-12);
        }
    }
}
