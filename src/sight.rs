//! Line of sight and field of view: which of the robots and obstacle points within a
//! robot's sensing range it actually sees (the world file's `sensor` section).
//!
//! A neighbour or an obstacle point is seen when it lies within the robot's field of view
//! (centred on where the robot faces) and the segment from the robot's centre to it crosses
//! no obstacle (with `Occlusion::Obstacles`) and no other robot's disk (with
//! `Occlusion::ObstaclesAndRobots`). The segment tests are parry's ray casts against the
//! obstacles' parry shapes ([`Shape::blocks`]), the candidates found in parry's
//! bounding-volume hierarchy over the obstacles' boxes. With no occlusion and a full field
//! of view (the paper's model, every world's default) nothing here runs.

use crate::geom::{Shape, Vec2, pv};
use crate::sensing::Neighbours;
use crate::world::Sensor;
use crate::world::schema::Occlusion;

/// Below this speed, m/s, a holonomic robot faces its goal rather than its velocity.
pub const STILL_SPEED: f64 = 0.05;

/// The obstacles as line-of-sight blockers: parry's BVH over their bounding boxes.
pub struct Occluders {
    bvh: parry2d_f64::partitioning::Bvh,
}

impl Occluders {
    /// The blockers of `obstacles` (in their order).
    pub fn new(obstacles: &[Shape]) -> Self {
        use parry2d_f64::bounding_volume::Aabb;
        let boxes: Vec<Aabb> = obstacles
            .iter()
            .map(|o| {
                let (lo, hi) = o.aabb();
                Aabb::new(pv(lo), pv(hi))
            })
            .collect();
        Self {
            bvh: parry2d_f64::partitioning::Bvh::from_leaves(
                parry2d_f64::partitioning::BvhBuildStrategy::Binned,
                &boxes,
            ),
        }
    }

    /// Whether an obstacle of `obstacles` other than `except` crosses the segment a-b.
    pub fn blocked(&self, obstacles: &[Shape], a: Vec2, b: Vec2, except: Option<usize>) -> bool {
        let lo = a.inf(&b);
        let hi = a.sup(&b);
        let query = parry2d_f64::bounding_volume::Aabb::new(pv(lo), pv(hi));
        self.bvh
            .intersect_aabb(&query)
            .any(|k| Some(k as usize) != except && obstacles[k as usize].blocks(a, b))
    }
}

/// What a frame's robots see from: their positions, the directions they face, and the
/// obstacles.
pub struct Sight<'a> {
    pub sensor: &'a Sensor,
    pub positions: &'a [Vec2],
    /// Each robot's facing direction (unit), or zero when it faces nowhere in particular
    /// (it then sees in every direction).
    pub facing: &'a [Vec2],
    pub radius: f64,
    pub obstacles: &'a [Shape],
    pub occluders: Option<&'a Occluders>,
    /// The robots within range of each robot (the candidates of robot occlusion).
    pub in_range: &'a Neighbours,
}

impl Sight<'_> {
    /// Whether robot `i` sees the point `q` (of obstacle `obstacle`, or of robot `robot`).
    pub fn sees(&self, i: usize, q: Vec2, obstacle: Option<usize>, robot: Option<usize>) -> bool {
        let p = self.positions[i];
        if !in_view(self.facing[i], q - p, self.sensor.fov) {
            return false;
        }
        if self.sensor.occlusion == Occlusion::None {
            return true;
        }
        if let Some(o) = self.occluders
            && o.blocked(self.obstacles, p, q, obstacle)
        {
            return false;
        }
        if self.sensor.occlusion == Occlusion::ObstaclesAndRobots {
            for &k in self.in_range.of(i) {
                let k = k as usize;
                let disk = Shape::Disk {
                    center: self.positions[k],
                    radius: self.radius,
                };
                if Some(k) != robot && disk.blocks(p, q) {
                    return false;
                }
            }
        }
        true
    }

    /// The neighbours each robot sees, of those in range (`in_range`), in the same order.
    pub fn visible(&self) -> Neighbours {
        Neighbours::from_rows((0..self.in_range.len()).map(|i| {
            self.in_range
                .of(i)
                .iter()
                .copied()
                .filter(move |&j| self.sees(i, self.positions[j as usize], None, Some(j as usize)))
        }))
    }
}

/// Whether the direction `d` lies within a field of view `fov` (radians) centred on
/// `facing` (unit; zero: every direction is in view).
pub fn in_view(facing: Vec2, d: Vec2, fov: f64) -> bool {
    if fov >= std::f64::consts::TAU || facing == Vec2::zeros() {
        return true;
    }
    let n = d.norm();
    if n == 0.0 {
        return true;
    }
    facing.dot(&d) >= n * (fov / 2.0).cos()
}

/// Where each robot faces: its heading (differential drive: `headings` not empty), else its
/// direction of motion, or towards its goal when slower than [`STILL_SPEED`] (zero on the
/// goal itself).
pub fn facing(
    positions: &[Vec2],
    velocities: &[Vec2],
    headings: &[f64],
    goals: &dyn Fn(usize) -> Vec2,
) -> Vec<Vec2> {
    (0..positions.len())
        .map(|i| {
            if let Some(h) = headings.get(i) {
                return Vec2::new(h.cos(), h.sin());
            }
            let v = velocities[i];
            let s = v.norm();
            if s >= STILL_SPEED {
                return v / s;
            }
            let g = goals(i) - positions[i];
            let n = g.norm();
            if n > 0.0 { g / n } else { Vec2::zeros() }
        })
        .collect()
}
