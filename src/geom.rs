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
}

impl Shape {
    /// Centre of the shape.
    pub fn center(&self) -> Vec2 {
        match self {
            Shape::Disk { center, .. } | Shape::Rect { center, .. } => *center,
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
            } => {
                let (hx, hy) = (half_extents.x, half_extents.y);
                [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy)]
                    .iter()
                    .map(|&(x, y)| center + rotate(v2(x, y), *angle))
                    .collect()
            }
        }
    }

    /// The same shape moved by `offset`.
    pub fn translated(&self, offset: Vec2) -> Shape {
        let mut s = self.clone();
        match &mut s {
            Shape::Disk { center, .. } | Shape::Rect { center, .. } => *center += offset,
        }
        s
    }

    /// Radius of the smallest disk about the centre that holds the shape.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Disk { radius, .. } => *radius,
            Shape::Rect { half_extents, .. } => half_extents.norm(),
        }
    }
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
}
