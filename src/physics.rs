//! The one module that owns rapier: bodies, colliders, actuation, stepping, contacts.
//!
//! Robots are dynamic rigid bodies with ball colliders and locked rotation; obstacles are
//! fixed colliders (balls for point obstacles, cuboids for squares and rectangles); there is
//! no gravity. A robot's velocity target is tracked by a bounded actuator: every physics
//! step it applies the force that would close the velocity error in one step, capped at
//! mass x max acceleration, and rapier resolves the contacts.

use std::collections::HashSet;

use rapier2d::prelude::*;

use crate::geom::{Shape, Vec2, v2};
use crate::world::World;

const KIND_ROBOT: u128 = 1 << 64;
const KIND_OBSTACLE: u128 = 2 << 64;

/// Which two things touch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ContactPairId {
    /// Robots i < j.
    Robots(u32, u32),
    /// Robot i and obstacle k.
    RobotObstacle(u32, u32),
}

/// Contacts seen over one control step's physics steps.
#[derive(Clone, Debug, Default)]
pub struct ContactReport {
    /// Distinct robot-robot pairs in contact at some physics step of this control step.
    pub robot_robot: u32,
    /// Distinct robot-obstacle pairs in contact at some physics step of this control step.
    pub robot_obstacle: u32,
    /// Pairs that came into contact during this control step.
    pub started: u32,
    /// Of those, robot-robot pairs.
    pub started_robot_robot: u32,
    /// Deepest penetration seen, m (0 when nothing touched).
    pub deepest_penetration: f64,
    /// The pairs in contact (sorted).
    pub pairs: Vec<ContactPairId>,
}

/// A non-finite body that rapier quarantined.
#[derive(Debug, thiserror::Error)]
#[error("physics: robot {robot} went non-finite and was quarantined by rapier")]
pub struct QuarantineError {
    pub robot: usize,
}

/// The rapier world of one run.
pub struct Physics {
    world: PhysicsWorld,
    robots: Vec<RigidBodyHandle>,
    mass: f32,
    max_acceleration: f32,
    substeps: u32,
    /// Pairs in contact after the last physics step.
    touching: HashSet<ContactPairId>,
    targets: Vec<Vec2>,
}

fn to_rapier(v: Vec2) -> Vector {
    Vector::new(v.x as f32, v.y as f32)
}

fn from_rapier(v: Vector) -> Vec2 {
    v2(v.x as f64, v.y as f64)
}

impl Physics {
    /// Builds the bodies and colliders of `world`.
    pub fn new(world: &World) -> Self {
        let mut pw = PhysicsWorld::new();
        pw.gravity = Vector::ZERO;
        pw.integration_parameters.dt = world.physics_dt as f32;
        let t = &world.team;
        let robots = t
            .start
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let body = RigidBodyBuilder::dynamic()
                    .translation(to_rapier(*p))
                    .lock_rotations()
                    .can_sleep(false)
                    .user_data(KIND_ROBOT | i as u128);
                let collider = ColliderBuilder::ball(t.radius as f32)
                    .mass(t.mass as f32)
                    .friction(0.0)
                    .restitution(0.0)
                    .user_data(KIND_ROBOT | i as u128);
                pw.insert(body, collider).0
            })
            .collect();
        for (k, o) in world.obstacles.iter().enumerate() {
            let c = match o {
                Shape::Disk { center, radius } => {
                    ColliderBuilder::ball(*radius as f32).translation(to_rapier(*center))
                }
                Shape::Rect {
                    center,
                    half_extents,
                    angle,
                } => ColliderBuilder::cuboid(half_extents.x as f32, half_extents.y as f32)
                    .translation(to_rapier(*center))
                    .rotation(*angle as f32),
            }
            .friction(0.0)
            .restitution(0.0)
            .user_data(KIND_OBSTACLE | k as u128);
            pw.colliders.insert(c);
        }
        Self {
            world: pw,
            robots,
            mass: t.mass as f32,
            max_acceleration: t.max_acceleration as f32,
            substeps: world.substeps,
            touching: HashSet::new(),
            targets: vec![Vec2::zeros(); t.start.len()],
        }
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.robots.len()
    }

    /// True when there are no robots.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// Robot positions.
    pub fn positions(&self) -> Vec<Vec2> {
        self.robots
            .iter()
            .map(|h| from_rapier(self.world.bodies[*h].translation()))
            .collect()
    }

    /// Robot velocities.
    pub fn velocities(&self) -> Vec<Vec2> {
        self.robots
            .iter()
            .map(|h| from_rapier(self.world.bodies[*h].linvel()))
            .collect()
    }

    /// Sets the velocity targets the actuators track until the next call. Non-finite
    /// targets are replaced by zero (stop) rather than handed to rapier.
    pub fn set_targets(&mut self, targets: &[Vec2]) {
        for (t, v) in self.targets.iter_mut().zip(targets) {
            *t = if v.x.is_finite() && v.y.is_finite() {
                *v
            } else {
                Vec2::zeros()
            };
        }
    }

    /// Runs the physics steps of one control step and reports the contacts seen.
    pub fn step_control(&mut self) -> Result<ContactReport, QuarantineError> {
        let dt = self.world.integration_parameters.dt;
        let max_dv = self.max_acceleration * dt;
        let mut seen: HashSet<ContactPairId> = HashSet::new();
        let mut report = ContactReport::default();
        for _ in 0..self.substeps {
            for (h, target) in self.robots.iter().zip(&self.targets) {
                let body = &mut self.world.bodies[*h];
                let mut dv = to_rapier(*target) - body.linvel();
                let n = dv.length();
                if n > max_dv {
                    dv *= max_dv / n;
                }
                body.reset_forces(false);
                body.add_force(dv * (self.mass / dt), true);
            }
            self.world.step();
            if let Some(h) = self.world.quarantine().bodies().first() {
                let robot = self
                    .robots
                    .iter()
                    .position(|r| r == h)
                    .unwrap_or(usize::MAX);
                return Err(QuarantineError { robot });
            }
            let now = self.contacts_now(&mut report.deepest_penetration);
            for pair in &now {
                if !self.touching.contains(pair) {
                    report.started += 1;
                    if matches!(pair, ContactPairId::Robots(..)) {
                        report.started_robot_robot += 1;
                    }
                }
                seen.insert(*pair);
            }
            self.touching = now;
        }
        let mut pairs: Vec<_> = seen.into_iter().collect();
        pairs.sort();
        report.robot_robot = pairs
            .iter()
            .filter(|p| matches!(p, ContactPairId::Robots(..)))
            .count() as u32;
        report.robot_obstacle = pairs.len() as u32 - report.robot_robot;
        report.pairs = pairs;
        Ok(report)
    }

    /// Pairs whose shapes touch or overlap now (a contact point at distance <= 0).
    fn contacts_now(&self, deepest: &mut f64) -> HashSet<ContactPairId> {
        let mut now = HashSet::new();
        for pair in self.world.narrow_phase.contact_pairs() {
            let Some((_, contact)) = pair.find_deepest_contact() else {
                continue;
            };
            if contact.dist > 0.0 {
                continue;
            }
            let a = self.world.colliders[pair.collider1].user_data;
            let b = self.world.colliders[pair.collider2].user_data;
            let index = |u: u128| (u & 0xffff_ffff) as u32;
            let id = match (a & !0xffff_ffff_ffff_ffff, b & !0xffff_ffff_ffff_ffff) {
                (KIND_ROBOT, KIND_ROBOT) => {
                    let (i, j) = (index(a), index(b));
                    ContactPairId::Robots(i.min(j), i.max(j))
                }
                (KIND_ROBOT, KIND_OBSTACLE) => ContactPairId::RobotObstacle(index(a), index(b)),
                (KIND_OBSTACLE, KIND_ROBOT) => ContactPairId::RobotObstacle(index(b), index(a)),
                _ => continue,
            };
            *deepest = deepest.max(-contact.dist as f64);
            now.insert(id);
        }
        now
    }
}
