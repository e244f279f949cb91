//! Plain 2D geometry shared by the world, sensing, the controller and the metrics.
//!
//! Everything above the physics layer works in `f64` with nalgebra's `Vector2`; the physics
//! module converts to rapier's `f32` glam vectors at its boundary.
//!
//! Every obstacle query (signed distance, nearest boundary point, inside or not, outline)
//! is answered by parry, in its 64-bit build `parry2d-f64` (the same library rapier's
//! colliders use, at the precision of this layer): a disk is a `Ball`, a rectangle or a map
//! block a `Cuboid`, a wall segment a `Capsule`, a polygon its edges' `Segment`s with
//! parry's winding-number test for the inside.

use parry::query::PointQuery;
use parry2d_f64 as parry;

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

/// `v` as parry's vector.
pub(crate) fn pv(v: Vec2) -> parry::math::Vector {
    parry::math::Vector::new(v.x, v.y)
}

/// A parry vector as ours.
fn from_pv(v: parry::math::Vector) -> Vec2 {
    v2(v.x, v.y)
}

/// A [`Shape`] as parry sees it: one of its shapes posed at a point and an angle, or a
/// polygon's vertices (answered edge by edge).
enum Parry<'a> {
    Posed(Local, Vec2, f64),
    Polygon(&'a [Vec2]),
}

/// The parry shapes a [`Shape`] other than a polygon is.
enum Local {
    Ball(parry::shape::Ball),
    Cuboid(parry::shape::Cuboid),
    Capsule(parry::shape::Capsule),
}

impl Local {
    fn query(&self) -> &dyn PointQuery {
        match self {
            Local::Ball(s) => s,
            Local::Cuboid(s) => s,
            Local::Capsule(s) => s,
        }
    }
}

impl Shape {
    /// The shape as parry's: posed at its centre and rotation (a wall segment's capsule in
    /// world coordinates), or a polygon's vertices.
    fn parry(&self) -> Parry<'_> {
        use parry::shape::{Ball, Capsule, Cuboid};
        let (shape, origin, angle) = match self {
            Shape::Disk { center, radius } => (Local::Ball(Ball::new(*radius)), *center, 0.0),
            Shape::Rect {
                center,
                half_extents,
                angle,
            } => (
                Local::Cuboid(Cuboid::new(pv(*half_extents))),
                *center,
                *angle,
            ),
            Shape::Block {
                center,
                half_extents,
            } => (Local::Cuboid(Cuboid::new(pv(*half_extents))), *center, 0.0),
            Shape::Wall {
                a,
                b,
                half_thickness,
            } => (
                Local::Capsule(Capsule::new(pv(*a), pv(*b), *half_thickness)),
                Vec2::zeros(),
                0.0,
            ),
            Shape::Polygon { points } => return Parry::Polygon(points),
        };
        Parry::Posed(shape, origin, angle)
    }

    /// The boundary point nearest `p` and whether `p` lies inside.
    fn projection(&self, p: Vec2) -> (Vec2, bool) {
        let (shape, origin, angle) = match self.parry() {
            Parry::Posed(shape, origin, angle) => (shape, origin, angle),
            Parry::Polygon(points) => return polygon_projection(points, p),
        };
        let pl = to_frame(p - origin, angle);
        if let Local::Ball(ball) = &shape
            && pl == Vec2::zeros()
        {
            // Every boundary point is nearest the centre; parry's direction is 0/0 there.
            return (origin + to_world(v2(ball.radius, 0.0), angle), true);
        }
        let proj = shape.query().project_local_point(pv(pl), false);
        (
            origin + to_world(from_pv(proj.point), angle),
            proj.is_inside,
        )
    }
}

/// `v` in a frame rotated by `angle` (the identity for 0, as in the world's own frame).
fn to_frame(v: Vec2, angle: f64) -> Vec2 {
    if angle == 0.0 { v } else { rotate(v, -angle) }
}

/// A vector of a frame rotated by `angle` back in the world's frame.
fn to_world(v: Vec2, angle: f64) -> Vec2 {
    if angle == 0.0 { v } else { rotate(v, angle) }
}

/// The nearest boundary point of the polygon `points` to `p` (over its edges' segments)
/// and whether `p` is inside (by parry's winding number).
fn polygon_projection(points: &[Vec2], p: Vec2) -> (Vec2, bool) {
    let pl = pv(p);
    let mut best: Option<(f64, parry::math::Vector)> = None;
    for k in 0..points.len() {
        let seg = parry::shape::Segment::new(pv(points[k]), pv(points[(k + 1) % points.len()]));
        let q = seg.project_local_point(pl, false).point;
        let d = (q - pl).length_squared();
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, q));
        }
    }
    let (_, q) = best.expect("a polygon has edges");
    let vertices: Vec<parry::math::Vector> = points.iter().map(|q| pv(*q)).collect();
    (from_pv(q), parry::utils::point_in_poly2d(pl, &vertices))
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
        match self.parry() {
            Parry::Posed(shape, origin, angle) => shape
                .query()
                .distance_to_local_point(pv(to_frame(p - origin, angle)), false),
            Parry::Polygon(points) => {
                let (q, inside) = polygon_projection(points, p);
                let d = (p - q).norm();
                if inside { -d } else { d }
            }
        }
    }

    /// The boundary point a range sensor at `p` returns, if the shape lies within `range`
    /// of it (or `p` is inside it): [`Shape::nearest_boundary_point`], from one projection.
    pub fn sensed_point(&self, p: Vec2, range: f64) -> Option<Vec2> {
        let (q, inside) = self.projection(p);
        (inside || (p - q).norm() <= range).then_some(q)
    }

    /// The point of the shape's boundary nearest to `p`: what a range sensor at `p` returns.
    pub fn nearest_boundary_point(&self, p: Vec2) -> Vec2 {
        self.projection(p).0
    }

    /// Closed outline for drawing: a polygon (the first point repeated at the end), each
    /// round end or disk in `segments` pieces.
    pub fn outline(&self, segments: usize) -> Vec<Vec2> {
        let mut v: Vec<Vec2> = match self.parry() {
            Parry::Polygon(points) => points.to_vec(),
            Parry::Posed(shape, origin, angle) => {
                let n = segments.max(2) as u32;
                let local = match &shape {
                    Local::Ball(s) => s.to_polyline(n.max(3)),
                    Local::Cuboid(s) => s.to_polyline(),
                    Local::Capsule(s) => s.to_polyline(n),
                };
                local
                    .into_iter()
                    .map(|q| origin + to_world(from_pv(q), angle))
                    .collect()
            }
        };
        v.push(v[0]);
        v
    }

    /// Where a ray from `a` along `dir` first meets the shape, as a multiple of `dir` up to
    /// `max` (parry's ray cast, solid: 0 from inside), or `None`.
    pub fn cast(&self, a: Vec2, dir: Vec2, max: f64) -> Option<f64> {
        use parry::query::{Ray, RayCast};
        match self.parry() {
            Parry::Posed(shape, origin, angle) => {
                let ray = Ray::new(pv(to_frame(a - origin, angle)), pv(to_frame(dir, angle)));
                match &shape {
                    Local::Ball(s) => s.cast_local_ray(&ray, max, true),
                    Local::Cuboid(s) => s.cast_local_ray(&ray, max, true),
                    Local::Capsule(s) => s.cast_local_ray(&ray, max, true),
                }
            }
            Parry::Polygon(points) => {
                let ray = Ray::new(pv(a), pv(dir));
                (0..points.len())
                    .filter_map(|k| {
                        parry::shape::Segment::new(
                            pv(points[k]),
                            pv(points[(k + 1) % points.len()]),
                        )
                        .cast_local_ray(&ray, max, true)
                    })
                    .min_by(f64::total_cmp)
            }
        }
    }

    /// Whether the segment from `a` to `b` passes through the shape before reaching `b`
    /// (parry's ray cast, solid: a segment starting inside is blocked).
    pub fn blocks(&self, a: Vec2, b: Vec2) -> bool {
        use parry::query::{Ray, RayCast};
        // The segment up to a micrometre before `b`: a point on this shape's boundary (or
        // on a neighbouring map block's shared edge) does not hide itself.
        let d = b - a;
        let max = 1.0 - 1e-6 / d.norm().max(1e-6);
        if max <= 0.0 {
            return false;
        }
        match self.parry() {
            Parry::Posed(shape, origin, angle) => {
                let ray = Ray::new(pv(to_frame(a - origin, angle)), pv(to_frame(d, angle)));
                match &shape {
                    Local::Ball(s) => s.intersects_local_ray(&ray, max),
                    Local::Cuboid(s) => s.intersects_local_ray(&ray, max),
                    Local::Capsule(s) => s.intersects_local_ray(&ray, max),
                }
            }
            Parry::Polygon(points) => {
                let ray = Ray::new(pv(a), pv(d));
                (0..points.len()).any(|k| {
                    parry::shape::Segment::new(pv(points[k]), pv(points[(k + 1) % points.len()]))
                        .intersects_local_ray(&ray, max)
                })
            }
        }
    }

    /// The smallest axis-aligned box holding the shape: its lower and upper corners
    /// (parry's bounding box of the posed shape).
    pub fn aabb(&self) -> (Vec2, Vec2) {
        use parry::shape::Shape as _;
        let aabb = match self.parry() {
            Parry::Posed(shape, origin, angle) => {
                let pose = parry::math::Pose::new(pv(origin), angle);
                match &shape {
                    Local::Ball(s) => s.compute_aabb(&pose),
                    Local::Cuboid(s) => s.compute_aabb(&pose),
                    Local::Capsule(s) => s.compute_aabb(&pose),
                }
            }
            Parry::Polygon(points) => {
                parry::bounding_volume::Aabb::from_points(points.iter().map(|q| pv(*q)))
            }
        };
        (from_pv(aabb.mins), from_pv(aabb.maxs))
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

/// The indices of `points`, nearest to `origin` first (ties by index), each with its squared
/// distance: the order in which sensors and controllers take their nearest k.
pub fn nearest_first(origin: Vec2, points: &[Vec2]) -> Vec<(f64, usize)> {
    let mut order: Vec<(f64, usize)> = points
        .iter()
        .enumerate()
        .map(|(k, q)| ((q - origin).norm_squared(), k))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    order
}

/// True if every component is finite.
pub fn finite(v: Vec2) -> bool {
    v.x.is_finite() && v.y.is_finite()
}

/// Geometric centre of points (the origin for none).
pub fn centroid(positions: &[Vec2]) -> Vec2 {
    if positions.is_empty() {
        return Vec2::zeros();
    }
    positions.iter().sum::<Vec2>() / positions.len() as f64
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
        // parry's f64 queries against these f64 references.
        let tol = 1e-9;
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
