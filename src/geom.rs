//! Plain 2D geometry shared by the world, sensing, the controller and the metrics.
//!
//! Everything above the physics layer works in `f64` with nalgebra's `Vector2`; the physics
//! module converts to rapier's `f32` glam vectors at its boundary.

/// The one vector type of every layer above physics.
pub type Vec2 = nalgebra::Vector2<f64>;

/// Shorthand constructor.
pub fn v2(x: f64, y: f64) -> Vec2 {
    Vec2::new(x, y)
}

/// A fixed obstacle's shape, in world coordinates (metres, radians).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A disk: the paper's point obstacle, given a small physical radius.
    Disk { center: Vec2, radius: f64 },
    /// A rectangle rotated by `angle` (radians, counter-clockwise) about its centre.
    Rect {
        center: Vec2,
        half_extents: Vec2,
        angle: f64,
    },
    /// A simple polygon, convex or not: its vertices counter-clockwise, the first not
    /// repeated at the end (validation orders and checks them).
    Polygon { points: Vec<Vec2> },
    /// One segment of a wall: the points within `half_thickness` of the segment a-b (a
    /// capsule, so that the segments of a polyline join without gaps).
    Wall {
        a: Vec2,
        b: Vec2,
        half_thickness: f64,
    },
    /// An axis-aligned block of a map's occupied cells (see `world::map`).
    Block { center: Vec2, half_extents: Vec2 },
}

/// `v` in parry's f32 vectors.
fn pv(v: Vec2) -> parry2d::math::Vector {
    parry2d::math::Vector::new(v.x as f32, v.y as f32)
}

/// A parry f32 vector back in f64.
fn from_pv(v: parry2d::math::Vector) -> Vec2 {
    v2(v.x as f64, v.y as f64)
}

/// The nearest boundary point to `p` of a shape parry knows and whether `p` is inside, with
/// the query made in f32 about `origin` (the shape's own frame, so that f32 rounds at the
/// shape's scale, not the world's).
fn project(
    origin: Vec2,
    p: Vec2,
    query: impl FnOnce(parry2d::math::Vector) -> parry2d::query::PointProjection,
) -> (Vec2, bool) {
    let proj = query(pv(p - origin));
    (origin + from_pv(proj.point), proj.is_inside)
}

impl Shape {
    /// The boundary point nearest `p` and whether `p` lies inside, for the shapes parry's
    /// queries answer (polygons and walls).
    fn parry_projection(&self, p: Vec2) -> Option<(Vec2, bool)> {
        use parry2d::query::PointQuery;
        match self {
            Shape::Disk { .. } | Shape::Rect { .. } => None,
            Shape::Block {
                center,
                half_extents,
            } => Some(project(*center, p, |pl| {
                parry2d::shape::Cuboid::new(pv(*half_extents)).project_local_point(pl, false)
            })),
            Shape::Polygon { points } => {
                let origin = points[0];
                let local: Vec<parry2d::math::Vector> =
                    points.iter().map(|q| pv(q - origin)).collect();
                let pl = pv(p - origin);
                // The nearest point over the edges' segments; inside by the polygon's
                // winding.
                let mut best: Option<(f32, parry2d::math::Vector)> = None;
                for k in 0..local.len() {
                    let seg = parry2d::shape::Segment::new(local[k], local[(k + 1) % local.len()]);
                    let q = seg.project_local_point(pl, false).point;
                    let d = (q - pl).length_squared();
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, q));
                    }
                }
                let (_, q) = best.expect("a polygon has edges");
                let inside = parry2d::utils::point_in_poly2d(pl, &local);
                Some((origin + from_pv(q), inside))
            }
            Shape::Wall {
                a,
                b,
                half_thickness,
            } => Some(project(*a, p, |pl| {
                parry2d::shape::Capsule::new(pv(Vec2::zeros()), pv(b - a), *half_thickness as f32)
                    .project_local_point(pl, false)
            })),
        }
    }
}

impl Shape {
    /// Centre of the shape (a polygon's: the mean of its vertices; a wall segment's: its
    /// midpoint).
    pub fn center(&self) -> Vec2 {
        match self {
            Shape::Disk { center, .. }
            | Shape::Rect { center, .. }
            | Shape::Block { center, .. } => *center,
            Shape::Polygon { points } => {
                points.iter().fold(Vec2::zeros(), |s, q| s + q) / points.len() as f64
            }
            Shape::Wall { a, b, .. } => (a + b) / 2.0,
        }
    }

    /// Signed distance from `p` to the shape's boundary: negative inside.
    pub fn signed_distance(&self, p: Vec2) -> f64 {
        match self {
            Shape::Disk { center, radius } => (p - center).norm() - radius,
            Shape::Rect {
                center,
                half_extents,
                angle,
            } => {
                let local = rotate(p - center, -angle);
                let q = v2(
                    local.x.abs() - half_extents.x,
                    local.y.abs() - half_extents.y,
                );
                let outside = v2(q.x.max(0.0), q.y.max(0.0)).norm();
                let inside = q.x.max(q.y).min(0.0);
                outside + inside
            }
            Shape::Polygon { .. } | Shape::Wall { .. } | Shape::Block { .. } => {
                let (q, inside) = self.parry_projection(p).expect("parry answers");
                let d = (p - q).norm();
                if inside { -d } else { d }
            }
        }
    }

    /// The boundary point a range sensor at `p` returns, if the shape lies within `range`
    /// of it: [`Shape::nearest_boundary_point`] where [`Shape::signed_distance`] is at most
    /// `range`, with one projection for the shapes parry answers.
    pub fn sensed_point(&self, p: Vec2, range: f64) -> Option<Vec2> {
        match self.parry_projection(p) {
            None => (self.signed_distance(p) <= range).then(|| self.nearest_boundary_point(p)),
            Some((q, inside)) => (inside || (p - q).norm() <= range).then_some(q),
        }
    }

    /// The point of the shape's boundary nearest to `p`: what a range sensor at `p` returns.
    pub fn nearest_boundary_point(&self, p: Vec2) -> Vec2 {
        match self {
            Shape::Disk { center, radius } => {
                let d = p - center;
                let n = d.norm();
                if n > 1e-12 {
                    center + d * (radius / n)
                } else {
                    center + v2(*radius, 0.0)
                }
            }
            Shape::Rect {
                center,
                half_extents,
                angle,
            } => {
                let local = rotate(p - center, -angle);
                let (hx, hy) = (half_extents.x, half_extents.y);
                let inside = local.x.abs() <= hx && local.y.abs() <= hy;
                let b = if inside {
                    // Push out through the nearest face.
                    let dx = hx - local.x.abs();
                    let dy = hy - local.y.abs();
                    if dx <= dy {
                        v2(hx.copysign(local.x), local.y)
                    } else {
                        v2(local.x, hy.copysign(local.y))
                    }
                } else {
                    v2(local.x.clamp(-hx, hx), local.y.clamp(-hy, hy))
                };
                center + rotate(b, *angle)
            }
            Shape::Polygon { .. } | Shape::Wall { .. } | Shape::Block { .. } => {
                self.parry_projection(p).expect("parry answers").0
            }
        }
    }

    /// Closed outline for drawing: a polygon (the first point repeated at the end).
    pub fn outline(&self, segments: usize) -> Vec<Vec2> {
        match self {
            Shape::Disk { center, radius } => circle(*center, *radius, segments),
            Shape::Rect {
                center,
                half_extents,
                angle,
            } => rect_outline(*center, *half_extents, *angle),
            Shape::Polygon { points } => {
                let mut v = points.clone();
                v.push(points[0]);
                v
            }
            Shape::Block {
                center,
                half_extents,
            } => rect_outline(*center, *half_extents, 0.0),
            Shape::Wall {
                a,
                b,
                half_thickness,
            } => capsule_outline(*a, *b, *half_thickness, segments, 1.0),
        }
    }

    /// The same shape moved by `offset`.
    pub fn translated(&self, offset: Vec2) -> Shape {
        let mut s = self.clone();
        match &mut s {
            Shape::Disk { center, .. }
            | Shape::Rect { center, .. }
            | Shape::Block { center, .. } => *center += offset,
            Shape::Polygon { points } => points.iter_mut().for_each(|q| *q += offset),
            Shape::Wall { a, b, .. } => {
                *a += offset;
                *b += offset;
            }
        }
        s
    }

    /// Radius of the smallest disk about the centre that holds the shape.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Disk { radius, .. } => *radius,
            Shape::Rect { half_extents, .. } | Shape::Block { half_extents, .. } => {
                half_extents.norm()
            }
            Shape::Polygon { points } => {
                let c = self.center();
                points.iter().map(|q| (q - c).norm()).fold(0.0, f64::max)
            }
            Shape::Wall {
                a,
                b,
                half_thickness,
            } => (b - a).norm() / 2.0 + half_thickness,
        }
    }
}

/// The closed outline of the rectangle of `half_extents` about `center`, rotated by `angle`.
fn rect_outline(center: Vec2, half_extents: Vec2, angle: f64) -> Vec<Vec2> {
    let (hx, hy) = (half_extents.x, half_extents.y);
    [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy)]
        .iter()
        .map(|&(x, y)| center + rotate(v2(x, y), angle))
        .collect()
}

/// The closed outline of the capsule a-b of radius r: each end's half circle in `segments`
/// pieces (at least 2), its vertices at `scale` x r from the end (1 on the capsule; above
/// 1, a polygon that contains it).
pub fn capsule_outline(a: Vec2, b: Vec2, r: f64, segments: usize, scale: f64) -> Vec<Vec2> {
    let d = b - a;
    let base = d.y.atan2(d.x);
    let n = segments.max(2);
    let mut v = Vec::with_capacity(2 * n + 3);
    for (end, from) in [
        (b, base - std::f64::consts::FRAC_PI_2),
        (a, base + std::f64::consts::FRAC_PI_2),
    ] {
        for k in 0..=n {
            let t = from + std::f64::consts::PI * k as f64 / n as f64;
            v.push(end + v2(t.cos(), t.sin()) * (r * scale));
        }
    }
    v.push(v[0]);
    v
}

/// Rotates `v` by `angle` radians counter-clockwise.
pub fn rotate(v: Vec2, angle: f64) -> Vec2 {
    let (s, c) = angle.sin_cos();
    v2(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// A closed polygon approximating a circle.
pub fn circle(center: Vec2, radius: f64, segments: usize) -> Vec<Vec2> {
    let n = segments.max(3);
    (0..=n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            center + v2(radius * a.cos(), radius * a.sin())
        })
        .collect()
}

/// True if every component is finite.
pub fn finite(v: Vec2) -> bool {
    v.x.is_finite() && v.y.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_distance_and_nearest_point_agree() {
        let r = Shape::Rect {
            center: v2(1.0, 2.0),
            half_extents: v2(2.0, 1.0),
            angle: 0.3,
        };
        for k in 0..200 {
            let a = k as f64 * 0.37;
            let p = v2(
                1.0 + 4.0 * a.cos() * (k as f64 / 100.0),
                2.0 + 3.0 * a.sin(),
            );
            let q = r.nearest_boundary_point(p);
            let d = r.signed_distance(p);
            assert!(
                (d.abs() - (p - q).norm()).abs() < 1e-9,
                "at {p:?}: {d} vs {q:?}"
            );
            assert!(r.signed_distance(q).abs() < 1e-9);
        }
    }

    #[test]
    fn disk_distance() {
        let d = Shape::Disk {
            center: v2(0.0, 0.0),
            radius: 1.0,
        };
        assert!((d.signed_distance(v2(3.0, 0.0)) - 2.0).abs() < 1e-12);
        assert!((d.signed_distance(v2(0.0, 0.0)) + 1.0).abs() < 1e-12);
        assert!((d.nearest_boundary_point(v2(0.0, 5.0)) - v2(0.0, 1.0)).norm() < 1e-12);
    }

    /// The distance from p to the segment a-b, in f64.
    fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
        let d = b - a;
        let t = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
        (p - (a + d * t)).norm()
    }

    /// Whether p is inside the polygon, by its winding number, in f64.
    fn winding_inside(p: Vec2, poly: &[Vec2]) -> bool {
        let mut winding = 0i32;
        for k in 0..poly.len() {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            let side = (b.x - a.x) * (p.y - a.y) - (p.x - a.x) * (b.y - a.y);
            if a.y <= p.y && b.y > p.y && side > 0.0 {
                winding += 1;
            } else if a.y > p.y && b.y <= p.y && side < 0.0 {
                winding -= 1;
            }
        }
        winding != 0
    }

    #[test]
    fn polygon_and_wall_queries_match_brute_force_on_random_points() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        // An L-shaped room corner (not convex), away from the origin as in a real map.
        let l: Vec<Vec2> = [
            (0.0, 0.0),
            (4.0, 0.0),
            (4.0, 1.0),
            (1.0, 1.0),
            (1.0, 3.0),
            (0.0, 3.0),
        ]
        .iter()
        .map(|&(x, y)| v2(x + 20.0, y - 7.0))
        .collect();
        let polygon = Shape::Polygon { points: l.clone() };
        let (a, b, h) = (v2(18.0, -9.0), v2(25.0, -4.5), 0.15);
        let wall = Shape::Wall {
            a,
            b,
            half_thickness: h,
        };
        // f32 queries about the shape's own first point: errors of a few micrometres.
        let tol = 2e-5;
        let mut inside = [0, 0];
        for _ in 0..3000 {
            let p = v2(rng.random_range(16.0..27.0), rng.random_range(-11.0..-2.0));
            // The polygon: distance to the nearest edge, signed by the winding number.
            let edges = (0..l.len())
                .map(|k| segment_distance(p, l[k], l[(k + 1) % l.len()]))
                .fold(f64::INFINITY, f64::min);
            let inner = winding_inside(p, &l);
            let want = if inner { -edges } else { edges };
            let got = polygon.signed_distance(p);
            if edges > tol {
                assert!(
                    (got - want).abs() < tol,
                    "polygon at {p:?}: {got} vs {want}"
                );
            }
            let q = polygon.nearest_boundary_point(p);
            assert!((p - q).norm() - edges < tol, "polygon at {p:?}: {q:?}");
            inside[0] += inner as usize;
            // The wall: the capsule around its segment.
            let want = segment_distance(p, a, b) - h;
            let got = wall.signed_distance(p);
            assert!((got - want).abs() < tol, "wall at {p:?}: {got} vs {want}");
            let q = wall.nearest_boundary_point(p);
            assert!(
                (segment_distance(q, a, b) - h).abs() < tol,
                "wall at {p:?}: {q:?}"
            );
            inside[1] += (want < 0.0) as usize;
        }
        assert!(
            inside[0] > 100 && inside[1] > 20,
            "points inside too: {inside:?}"
        );
        // Outlines lie on the boundary.
        for s in [&polygon, &wall] {
            for q in s.outline(8) {
                assert!(s.signed_distance(q).abs() < tol, "{s:?}: {q:?}");
            }
            assert!(
                s.outline(8)
                    .iter()
                    .all(|q| (q - s.center()).norm() <= s.bounding_radius() + 1e-9)
            );
        }
    }
}
