//! HRVO, the hybrid reciprocal velocity obstacle (Snape, van den Berg, Guy and Manocha,
//! "The Hybrid Reciprocal Velocity Obstacle", IEEE T-RO 27(4), 2011), as the authors' HRVO
//! library computes it (`Agent::computeNewVelocity`): communication-free, each robot
//! reading its neighbours' positions and velocities.
//!
//! For each sensed neighbour j, with combined radius r = 2 r_agent at relative position
//! p_j - p, the velocity obstacle is the cone of half-angle asin(r / |p_j - p|) about the
//! line to j. Its apex is the reciprocal velocity obstacle's (v + v_j) / 2, moved along the
//! leg on the side the robot prefers to pass to where it meets the leg of the plain
//! velocity obstacle (apex v_j) on the other side: the hybrid that removes RVO's
//! reciprocal dance. Overlapping robots get a half-plane through (v + v_j) / 2 instead.
//!
//! The HRVO library has no static obstacles; here each sensed obstacle within
//! `obstacle_horizon` s at full speed (every part of an obstacle of parts) is a still
//! obstacle: a plain velocity obstacle with apex 0 (a still obstacle shares no
//! responsibility), the cone of its shape's tangents from the robot widened by the robot's
//! radius.
//!
//! The new velocity is the candidate nearest the preferred velocity that lies outside
//! every obstacle: the preferred velocity, its projections onto every leg, the legs'
//! crossings with the speed limit's circle and with each other. When every candidate lies
//! in some obstacle, the library's rule: the candidate whose first obstacle met (nearest
//! neighbour first) is the farthest.

use super::{Controller, Decision, Observation};
use crate::geom::{Shape, Vec2};

/// HRVO's parameters (the HRVO library's, with the agent radius the world's tau / 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HrvoParams {
    /// Agent radius, m. Default 0.3 (a world's is tau / 2, as ORCA's).
    pub radius: f64,
    /// Most neighbours considered, the nearest. Default 10 (the library's examples).
    pub max_neighbours: usize,
    /// How far ahead a still obstacle counts, s at full speed: only the part of it within
    /// r + max speed x this of the robot (ORCA's obstacle horizon). Default 1.
    pub obstacle_horizon: f64,
}

impl Default for HrvoParams {
    fn default() -> Self {
        Self {
            radius: 0.3,
            max_neighbours: 10,
            obstacle_horizon: 1.0,
        }
    }
}

/// A velocity obstacle: the cone from `apex` between the legs `side1` (clockwise) and
/// `side2` (counter-clockwise), unit vectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityObstacle {
    pub apex: Vec2,
    pub side1: Vec2,
    pub side2: Vec2,
}

fn det(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

impl VelocityObstacle {
    /// Whether `v` lies strictly inside.
    #[inline]
    pub fn contains(&self, v: Vec2) -> bool {
        let d = v - self.apex;
        det(self.side2, d) < 0.0 && det(self.side1, d) > 0.0
    }

    /// The hybrid reciprocal velocity obstacle that a robot at `p` with velocity `v` and
    /// preferred velocity `preferred` sees from a neighbour at `q` with velocity `w`, the
    /// two radii adding to `r`.
    pub fn hybrid(p: Vec2, v: Vec2, preferred: Vec2, q: Vec2, w: Vec2, r: f64) -> Self {
        let rel = q - p;
        let dist = rel.norm();
        if dist <= r {
            // Overlapping: a half-plane through the reciprocal apex, away from the other.
            let n = Vec2::new(rel.y, -rel.x) / dist.max(1e-12);
            return Self {
                apex: (v + w) * 0.5,
                side1: n,
                side2: -n,
            };
        }
        let angle = rel.y.atan2(rel.x);
        let opening = (r / dist).asin();
        let side1 = Vec2::new((angle - opening).cos(), (angle - opening).sin());
        let side2 = Vec2::new((angle + opening).cos(), (angle + opening).sin());
        let d = 2.0 * opening.sin() * opening.cos();
        let apex = if det(rel, preferred - w) > 0.0 {
            let s = 0.5 * det(v - w, side2) / d;
            w + side1 * s
        } else {
            let s = 0.5 * det(v - w, side1) / d;
            w + side2 * s
        };
        Self { apex, side1, side2 }
    }

    /// The velocity obstacle of a still point `q` to a robot of radius `r` at `p`.
    pub fn still(p: Vec2, q: Vec2, r: f64) -> Self {
        Self::of_points(p, q, &[], r)
    }

    /// The velocity obstacle of the still obstacle `shape` to a robot of radius `r` at `p`,
    /// `q` the shape's point nearest `p`: the cone of the shape's tangents from `p`, each
    /// side widened by the robot's radius (a disk's exactly, other shapes' through their
    /// outline's vertices); a half-plane when the robot touches it.
    ///
    /// Only the part of the shape within `reach` of `p` counts (what the robot could meet
    /// within the obstacle horizon): the outline's edges are clipped to that disk.
    pub fn of_shape(p: Vec2, shape: &Shape, q: Vec2, r: f64, reach: f64) -> Self {
        if let Shape::Disk { center, radius } = shape {
            return Self::of_points(p, *center, &[], radius + r);
        }
        let outline = shape.outline(8);
        let mut points = Vec::with_capacity(outline.len() + 4);
        for edge in outline.windows(2) {
            if let Some((a, b)) = clip(edge[0], edge[1], p, reach) {
                points.push(a);
                points.push(b);
            }
        }
        Self::of_points(p, q, &points, r)
    }

    /// The cone from the origin of the velocities towards `q` or any of `points` from `p`,
    /// each widened by `r`; a half-plane when one is within `r` or the cone would open to
    /// half the plane.
    fn of_points(p: Vec2, q: Vec2, points: &[Vec2], r: f64) -> Self {
        let rel = q - p;
        let dist = rel.norm();
        let half_plane = || {
            let n = Vec2::new(rel.y, -rel.x) / dist.max(1e-12);
            Self {
                apex: Vec2::zeros(),
                side1: n,
                side2: -n,
            }
        };
        if dist <= r {
            return half_plane();
        }
        let u = rel / dist;
        let (mut lo, mut hi) = (-(r / dist).asin(), (r / dist).asin());
        for &v in points {
            let d = v - p;
            let n = d.norm();
            if n <= r {
                return half_plane();
            }
            let angle = det(u, d).atan2(u.dot(&d));
            let widen = (r / n).asin();
            lo = lo.min(angle - widen);
            hi = hi.max(angle + widen);
        }
        if hi - lo >= std::f64::consts::PI {
            return half_plane();
        }
        let turn = |a: f64| Vec2::new(u.x * a.cos() - u.y * a.sin(), u.x * a.sin() + u.y * a.cos());
        Self {
            apex: Vec2::zeros(),
            side1: turn(lo),
            side2: turn(hi),
        }
    }
}

/// The part of the segment a-b within `reach` of `p`, if any.
fn clip(a: Vec2, b: Vec2, p: Vec2, reach: f64) -> Option<(Vec2, Vec2)> {
    // |a + t (b - a) - p|^2 = reach^2: t^2 |d|^2 + 2 t (a - p).d + |a - p|^2 - reach^2 = 0.
    let d = b - a;
    let f = a - p;
    let (qa, qb, qc) = (
        d.norm_squared(),
        2.0 * f.dot(&d),
        f.norm_squared() - reach * reach,
    );
    if qa < 1e-24 {
        return (qc <= 0.0).then_some((a, a));
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    let root = disc.sqrt();
    let (t0, t1) = ((-qb - root) / (2.0 * qa), (-qb + root) / (2.0 * qa));
    let (t0, t1) = (t0.max(0.0), t1.min(1.0));
    (t0 <= t1).then(|| (a + d * t0, a + d * t1))
}

/// The velocity nearest `preferred` within `max_speed` outside every obstacle of `vos`
/// (ordered by priority, the nearest first), by the HRVO library's candidates. A candidate
/// on an obstacle's leg is not checked against that obstacle (it lies on its boundary).
pub fn choose(preferred: Vec2, max_speed: f64, vos: &[VelocityObstacle]) -> Vec2 {
    const NONE: usize = usize::MAX;
    let m2 = max_speed * max_speed * (1.0 + 1e-12);
    // (velocity, the obstacles whose legs it lies on).
    let mut candidates: Vec<(Vec2, usize, usize)> =
        Vec::with_capacity(1 + 6 * vos.len() + 2 * vos.len().pow(2));
    if preferred.norm_squared() <= m2 {
        candidates.push((preferred, NONE, NONE));
    } else {
        candidates.push((preferred * (max_speed / preferred.norm()), NONE, NONE));
    }
    for (k, vo) in vos.iter().enumerate() {
        for side in [vo.side1, vo.side2] {
            // The preferred velocity's projection onto the leg.
            let t = (preferred - vo.apex).dot(&side);
            if t > 0.0 {
                let c = vo.apex + side * t;
                if c.norm_squared() <= m2 {
                    candidates.push((c, k, NONE));
                }
            }
            // The leg's crossings with the speed limit's circle.
            let disc = max_speed * max_speed - det(vo.apex, side).powi(2);
            if disc > 0.0 {
                let root = disc.sqrt();
                for t in [-vo.apex.dot(&side) + root, -vo.apex.dot(&side) - root] {
                    if t >= 0.0 {
                        candidates.push((vo.apex + side * t, k, NONE));
                    }
                }
            }
        }
    }
    for (i, a) in vos.iter().enumerate() {
        for (j, b) in vos.iter().enumerate().skip(i + 1) {
            for sa in [a.side1, a.side2] {
                for sb in [b.side1, b.side2] {
                    let denom = det(sb, sa);
                    if denom.abs() < 1e-12 {
                        continue;
                    }
                    let s = det(a.apex - b.apex, sb) / denom;
                    let t = det(a.apex - b.apex, sa) / denom;
                    if s >= 0.0 && t >= 0.0 {
                        let c = a.apex + sa * s;
                        if c.norm_squared() <= m2 {
                            candidates.push((c, i, j));
                        }
                    }
                }
            }
        }
    }
    // The nearest candidate outside every obstacle; else the one whose first obstacle met
    // is the farthest down the list (nearest the preferred velocity among equals).
    let mut best: Option<(f64, Vec2)> = None;
    let mut fallback: Option<(usize, f64, Vec2)> = None;
    for &(c, on1, on2) in &candidates {
        let d = (c - preferred).norm_squared();
        let first = vos
            .iter()
            .enumerate()
            .position(|(k, vo)| k != on1 && k != on2 && vo.contains(c));
        match first {
            None => {
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, c));
                }
            }
            Some(k) => {
                if fallback.is_none_or(|(fk, fd, _)| k > fk || (k == fk && d < fd)) {
                    fallback = Some((k, d, c));
                }
            }
        }
    }
    best.map(|(_, c)| c)
        .or(fallback.map(|(_, _, c)| c))
        .unwrap_or(Vec2::zeros())
}

/// The HRVO controller of one robot.
#[derive(Clone, Debug)]
pub struct Hrvo {
    pub params: HrvoParams,
    pub control_period: f64,
    pub max_speed: f64,
}

impl Hrvo {
    /// The robot's velocity obstacles, the nearest first: its neighbours', then the still
    /// obstacles' within the horizon.
    pub fn velocity_obstacles(&self, obs: &Observation, preferred: Vec2) -> Vec<VelocityObstacle> {
        let p = obs.position;
        let r = self.params.radius;
        let mut near = crate::geom::nearest_first(p, &obs.neighbours);
        near.truncate(self.params.max_neighbours);
        let mut vos: Vec<(f64, VelocityObstacle)> = near
            .iter()
            .map(|&(d2, k)| {
                let w = obs.neighbour_velocities.get(k).copied().unwrap_or_default();
                (
                    d2,
                    VelocityObstacle::hybrid(
                        p,
                        obs.velocity,
                        preferred,
                        obs.neighbours[k],
                        w,
                        2.0 * r,
                    ),
                )
            })
            .collect();
        let reach = r + self.max_speed * self.params.obstacle_horizon;
        for (k, &q) in obs.obstacles.iter().enumerate() {
            let d2 = (q - p).norm_squared();
            if d2 > reach * reach {
                continue;
            }
            let vo = match obs.obstacle_shapes.get(k) {
                Some(shape) => VelocityObstacle::of_shape(p, shape, q, r, reach),
                None => VelocityObstacle::still(p, q, r),
            };
            vos.push((d2, vo));
        }
        vos.sort_by(|a, b| a.0.total_cmp(&b.0));
        vos.into_iter().map(|(_, vo)| vo).collect()
    }
}

impl Controller for Hrvo {
    fn name(&self) -> &str {
        "hrvo"
    }

    fn decide(&self, obs: &Observation, _rng: &mut dyn rand::RngCore) -> Decision {
        let preferred =
            super::preferred_velocity(obs.position, obs.goal, self.max_speed, self.control_period);
        let vos = self.velocity_obstacles(obs, preferred);
        Decision::velocity(super::clip_speed(
            choose(preferred, self.max_speed, &vos),
            self.max_speed,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;

    #[test]
    fn a_still_point_ahead_gives_the_cone_of_its_tangents() {
        // A point 2 m ahead, radius 1: the cone of half-angle 30 deg about +x.
        let vo = VelocityObstacle::still(v2(0.0, 0.0), v2(2.0, 0.0), 1.0);
        let s = 30f64.to_radians();
        assert!((vo.side1 - v2(s.cos(), -s.sin())).norm() < 1e-12);
        assert!((vo.side2 - v2(s.cos(), s.sin())).norm() < 1e-12);
        assert!(vo.contains(v2(1.0, 0.0)));
        assert!(vo.contains(v2(1.0, 0.5)));
        assert!(!vo.contains(v2(1.0, 0.6)));
        assert!(!vo.contains(v2(-1.0, 0.0)));
        // Straight at it, the nearest free velocity is on a leg: the projection of (1, 0),
        // length cos 30 deg, at -30 or +30 deg.
        let v = choose(v2(1.0, 0.0), 1.0, &[vo]);
        assert!((v.norm() - s.cos()).abs() < 1e-9, "{v:?}");
        assert!((v.y.abs() - s.cos() * s.sin()).abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn a_block_ahead_gives_the_cone_of_its_corners_widened_by_the_radius() {
        // A 2 x 2 m block centred 3 m ahead: its near corners at (2, +-1), far ones at
        // (4, +-1); the widest are the near corners, at atan(1/2) each side, widened by
        // asin(0.3 / |(2, 1)|).
        let block = Shape::Block {
            center: v2(3.0, 0.0),
            half_extents: v2(1.0, 1.0),
        };
        let vo = VelocityObstacle::of_shape(v2(0.0, 0.0), &block, v2(2.0, 0.0), 0.3, 10.0);
        let half = 0.5f64.atan() + (0.3 / 5f64.sqrt()).asin();
        assert!(
            (vo.side2.y.atan2(vo.side2.x) - half).abs() < 1e-12,
            "{vo:?}"
        );
        assert!(
            (vo.side1.y.atan2(vo.side1.x) + half).abs() < 1e-12,
            "{vo:?}"
        );
        // A velocity at its corner's direction is blocked; one beyond the widened side free.
        assert!(vo.contains(v2(2.0, 1.0) * 0.3));
        assert!(!vo.contains(v2(half.cos(), half.sin() + 0.01)));
        // Touching: a half-plane that forbids moving towards the block.
        let touching = VelocityObstacle::of_shape(v2(1.8, 0.0), &block, v2(2.0, 0.0), 0.3, 10.0);
        assert!(touching.contains(v2(0.1, 0.5)));
        assert!(!touching.contains(v2(-0.1, 0.5)));
        // Beside a long wall only its part within reach counts: 1 m to its side, reach 1.3
        // m, the wall's near part spans up to atan2(1, sqrt(1.3^2 - 1)) from straight ahead.
        let wall = Shape::Wall {
            a: v2(-10.0, 1.0),
            b: v2(10.0, 1.0),
            half_thickness: 0.0,
        };
        let vo = VelocityObstacle::of_shape(v2(0.0, 0.0), &wall, v2(0.0, 1.0), 0.3, 1.3);
        let far = 1.0f64.atan2((1.3f64 * 1.3 - 1.0).sqrt());
        let widen = (0.3f64 / 1.3).asin();
        assert!(
            (vo.side1.y.atan2(vo.side1.x) - (far - widen)).abs() < 1e-9,
            "{vo:?}"
        );
        // Straight ahead along the wall is free.
        assert!(!vo.contains(v2(1.0, 0.0)));
    }

    #[test]
    fn head_on_the_apex_is_shifted_to_the_side_not_preferred() {
        // Two robots head-on, 4 m apart, each at 1 m/s towards the other, radii adding to 1.
        let (p, q) = (v2(0.0, 0.0), v2(4.0, 0.0));
        let (v, w) = (v2(1.0, 0.0), v2(-1.0, 0.0));
        // Preferring to pass a little to the left of the line (det > 0): the apex moves
        // along side1 (the right leg) from w.
        let vo = VelocityObstacle::hybrid(p, v, v2(1.0, 0.01), q, w, 1.0);
        let rvo_apex = (v + w) * 0.5;
        // The HRVO apex lies on the VO's right leg through w and on the RVO's left leg
        // through (v + w) / 2.
        assert!(det(vo.side1, vo.apex - w).abs() < 1e-12);
        assert!(det(vo.side2, vo.apex - rvo_apex).abs() < 1e-12);
        assert!(vo.apex.y < 0.0, "{:?}", vo.apex);
        // The chosen velocity leaves the cone, turning left, and keeps most of the speed.
        let chosen = choose(v2(1.0, 0.0), 1.0, &[vo]);
        assert!(!vo.contains(chosen));
        assert!(chosen.y > 0.0 && chosen.norm() > 0.5, "{chosen:?}");
    }

    #[test]
    fn nothing_near_keeps_the_preferred_velocity() {
        let h = Hrvo {
            params: HrvoParams::default(),
            control_period: 0.1,
            max_speed: 1.0,
        };
        let obs = Observation {
            position: v2(0.0, 0.0),
            goal: v2(5.0, 0.0),
            obstacles: vec![v2(0.0, 20.0)],
            ..Default::default()
        };
        use rand::SeedableRng;
        let d = h.decide(&obs, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
        assert!((d.velocity - v2(1.0, 0.0)).norm() < 1e-12);
    }
}
