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
        Self {
            bvh: crate::sensing::obstacle_bvh(obstacles),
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

/// What a LiDAR beam met.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hit {
    /// Nothing within range.
    Nothing,
    /// Obstacle k of the world.
    Obstacle(u32),
    /// Robot j.
    Robot(u32),
}

/// One robot's LiDAR scan at one frame, noise-free.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scan {
    /// The first beam's direction, radians from +x.
    pub start: f64,
    /// The angle between two beams, radians.
    pub step: f64,
    /// Each beam's range, m (infinite where it met nothing within range).
    pub ranges: Vec<f64>,
    /// What each beam met.
    pub hits: Vec<Hit>,
}

impl Scan {
    /// The point beam `k` returned from, if it met something.
    pub fn point(&self, origin: Vec2, k: usize) -> Option<Vec2> {
        let r = self.ranges[k];
        r.is_finite().then(|| {
            let a = self.start + self.step * k as f64;
            origin + Vec2::new(a.cos(), a.sin()) * r
        })
    }

    /// The obstacle points a robot senses from its scan, ranges `ranges` (the scan's, or
    /// noisy ones): the nearest obstacle return in each of `sectors` equal runs of beams, as
    /// (point, obstacle), in beam order.
    pub fn obstacle_points(&self, origin: Vec2, ranges: &[f64], sectors: u32) -> Vec<(Vec2, u32)> {
        let n = ranges.len();
        let sectors = (sectors as usize).clamp(1, n.max(1));
        (0..sectors)
            .filter_map(|s| {
                let beams = (s * n / sectors)..((s + 1) * n / sectors);
                beams
                    .filter_map(|k| match self.hits[k] {
                        Hit::Obstacle(o) if ranges[k].is_finite() => Some((k, o)),
                        _ => None,
                    })
                    .min_by(|a, b| ranges[a.0].total_cmp(&ranges[b.0]))
                    .map(|(k, o)| {
                        let a = self.start + self.step * k as f64;
                        (origin + Vec2::new(a.cos(), a.sin()) * ranges[k], o)
                    })
            })
            .collect()
    }
}

impl Sight<'_> {
    /// Robot `i`'s scan by `lidar`: each beam the nearest of the obstacles and the disks of
    /// the `near` robots (those within the LiDAR's range of it) it meets. Each object is
    /// cast only along the beams within its bounding disk's angular span (parry's ray casts
    /// against its shape), the obstacles found in the occluders' BVH.
    pub fn scan(&self, i: usize, lidar: &crate::world::Lidar, near: &[u32]) -> Scan {
        let p = self.positions[i];
        let f = self.facing[i];
        let heading = if f == Vec2::zeros() {
            0.0
        } else {
            f.y.atan2(f.x)
        };
        let rays = lidar.rays as usize;
        let full = lidar.fov >= std::f64::consts::TAU;
        let step = lidar.fov / rays as f64;
        let start = if full {
            heading
        } else {
            heading - lidar.fov / 2.0 + step / 2.0
        };
        // The beams' directions: the unit table of k steps, turned by the first beam's.
        let (sin, cos) = start.sin_cos();
        let dirs: Vec<Vec2> = lidar_table(rays, step)
            .iter()
            .map(|b| Vec2::new(cos * b.x - sin * b.y, sin * b.x + cos * b.y))
            .collect();
        let mut best = vec![(lidar.range, Hit::Nothing); rays];
        // The beams that may meet a disk about `c` of radius `r` (all of them from inside).
        let beams = |c: Vec2, r: f64, out: &mut Vec<usize>| {
            out.clear();
            let d = c - p;
            let dist = d.norm();
            if dist <= r {
                out.extend(0..rays);
                return;
            }
            if dist - r > lidar.range {
                return;
            }
            let half = (r / dist).asin() + 1e-9;
            let tau = std::f64::consts::TAU;
            let rel = (d.y.atan2(d.x) - start).rem_euclid(tau);
            if full {
                let lo = ((rel - half) / step).ceil() as i64;
                let hi = ((rel + half) / step).floor() as i64;
                for k in lo..=hi.min(lo + rays as i64 - 1) {
                    out.push(k.rem_euclid(rays as i64) as usize);
                }
            } else {
                // Beams at 0 .. rays - 1 steps from the first; the object's span may also
                // lie a turn below (rel near 2 pi, the object just before the first beam).
                for shift in [0.0, -tau] {
                    let (a, b) = (
                        ((rel + shift - half) / step).ceil(),
                        ((rel + shift + half) / step).floor(),
                    );
                    let (a, b) = (a.max(0.0) as i64, b.min(rays as f64 - 1.0) as i64);
                    out.extend((a..=b).map(|k| k as usize));
                }
            }
        };
        let mut ks = Vec::new();
        let mut cast = |shape: &Shape, c: Vec2, r: f64, hit: Hit, best: &mut [(f64, Hit)]| {
            beams(c, r, &mut ks);
            for &k in &ks {
                if let Some(t) = shape.cast(p, dirs[k], best[k].0)
                    && t < best[k].0
                {
                    best[k] = (t, hit);
                }
            }
        };
        if let Some(o) = self.occluders {
            let reach = parry2d_f64::math::Vector::splat(lidar.range);
            let query = parry2d_f64::bounding_volume::Aabb::new(pv(p) - reach, pv(p) + reach);
            let mut found: Vec<u32> = o.bvh.intersect_aabb(&query).collect();
            found.sort_unstable();
            for k in found {
                let shape = &self.obstacles[k as usize];
                cast(
                    shape,
                    shape.center(),
                    shape.bounding_radius(),
                    Hit::Obstacle(k),
                    &mut best,
                );
            }
        }
        for &j in near {
            let c = self.positions[j as usize];
            let disk = Shape::Disk {
                center: c,
                radius: self.radius,
            };
            cast(&disk, c, self.radius, Hit::Robot(j), &mut best);
        }
        Scan {
            start,
            step,
            ranges: best
                .iter()
                .map(|&(t, h)| if h == Hit::Nothing { f64::INFINITY } else { t })
                .collect(),
            hits: best.into_iter().map(|(_, h)| h).collect(),
        }
    }
}

/// (cos, sin) of k `step`s for k in 0..rays, computed once per thread and LiDAR.
fn lidar_table(rays: usize, step: f64) -> std::rc::Rc<Vec<Vec2>> {
    thread_local! {
        static TABLE: std::cell::RefCell<(usize, u64, std::rc::Rc<Vec<Vec2>>)> =
            std::cell::RefCell::new((0, 0, std::rc::Rc::new(Vec::new())));
    }
    TABLE.with_borrow_mut(|(n, bits, table)| {
        if *n != rays || *bits != step.to_bits() {
            *table = std::rc::Rc::new(
                (0..rays)
                    .map(|k| {
                        let a = step * k as f64;
                        Vec2::new(a.cos(), a.sin())
                    })
                    .collect(),
            );
            (*n, *bits) = (rays, step.to_bits());
        }
        table.clone()
    })
}
