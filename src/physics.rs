//! The one module that owns rapier: bodies, colliders, actuation, stepping, contacts.
//!
//! Robots are dynamic rigid bodies with ball colliders; obstacles are fixed colliders (balls
//! for point obstacles, cuboids for squares, rectangles and map blocks, a polygon's convex
//! decomposition, a capsule per wall segment); there is no gravity.
//!
//! - **Holonomic robots** have their rotation locked. A robot's velocity target is tracked
//!   by a bounded actuator: every physics step it applies the force that would close the
//!   velocity error in one step, capped at mass x max acceleration, and rapier resolves the
//!   contacts.
//! - **Differential-drive robots** turn. Every physics step the tracking law
//!   ([`crate::kinematics`]) turns the velocity target into wheel speeds from the robot's
//!   current heading; each wheel's speed moves towards its target by at most the wheel
//!   acceleration limit; and the force and torque are applied that give the body that
//!   forward speed and turn rate with its velocity along its heading at the end of the step
//!   (the wheels' no-slip constraint). Both are capped by the tyres' grip (the team's max
//!   acceleration, and the torque the same traction gives at the wheels), so a contact that
//!   pushes harder shoves the robot, sideways too. Their colliders have some friction
//!   ([`DIFF_DRIVE_FRICTION`]), so a glancing contact also turns them.

use std::collections::HashSet;

use rapier2d::prelude::*;

use crate::geom::{Shape, Vec2, v2};
use crate::kinematics::{DiffDrive, Heading, heading_vector};
use crate::world::World;

/// Friction coefficient of a differential-drive robot's collider (a rubber bumper; rapier
/// averages it with the other collider's: obstacles and holonomic robots have none).
pub const DIFF_DRIVE_FRICTION: f32 = 0.3;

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

/// "robots 3 and 7" or "robot 2 and obstacle 5".
pub fn describe_pair(p: ContactPairId) -> String {
    match p {
        ContactPairId::Robots(i, j) => format!("robots {i} and {j}"),
        ContactPairId::RobotObstacle(i, k) => format!("robot {i} and obstacle {k}"),
    }
}

/// Where the contact of `pair` is, at `positions`: between two robots, the midpoint of
/// their centres; between a robot and an obstacle, the obstacle's boundary point nearest
/// the robot.
pub fn contact_point(pair: ContactPairId, positions: &[Vec2], obstacles: &[Shape]) -> Vec2 {
    match pair {
        ContactPairId::Robots(i, j) => (positions[i as usize] + positions[j as usize]) / 2.0,
        ContactPairId::RobotObstacle(i, k) => {
            obstacles[k as usize].nearest_boundary_point(positions[i as usize])
        }
    }
}

/// A contact that began: which pair, how deep they overlapped and how fast they met.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactEvent {
    pub pair: ContactPairId,
    /// Penetration depth at the physics step the contact began, m.
    pub penetration: f64,
    /// Relative speed along the contact normal at that step, m/s.
    pub normal_speed: f64,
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
    /// The contacts that began, in the order they began.
    pub events: Vec<ContactEvent>,
}

/// A non-finite body that rapier quarantined.
#[derive(Clone, Debug, thiserror::Error)]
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
    /// Robot velocities before the current physics step.
    before: Vec<Vector>,
    /// The robots' drive, when they have two wheels (otherwise holonomic).
    drive: Option<DiffDrive>,
    /// Robot radius, m.
    radius: f64,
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
        let drive = t.kinematics.differential().cloned();
        let headings = drive.as_ref().map(|d| initial_headings(world, &d.heading));
        let robots = t
            .start
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let body = RigidBodyBuilder::dynamic()
                    .translation(to_rapier(*p))
                    .can_sleep(false)
                    .user_data(KIND_ROBOT | i as u128);
                let collider = ColliderBuilder::ball(t.radius as f32)
                    .mass(t.mass as f32)
                    .restitution(0.0)
                    .user_data(KIND_ROBOT | i as u128);
                let (body, collider) = match &headings {
                    None => (body.lock_rotations(), collider.friction(0.0)),
                    Some(h) => (
                        body.rotation(h[i] as f32),
                        collider.friction(DIFF_DRIVE_FRICTION),
                    ),
                };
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
                Shape::Block {
                    center,
                    half_extents,
                } => ColliderBuilder::cuboid(half_extents.x as f32, half_extents.y as f32)
                    .translation(to_rapier(*center)),
                // A simple polygon as the convex pieces of its decomposition.
                Shape::Polygon { points } => {
                    let vertices: Vec<Vector> = points.iter().map(|q| to_rapier(*q)).collect();
                    let n = vertices.len() as u32;
                    let edges: Vec<[u32; 2]> = (0..n).map(|k| [k, (k + 1) % n]).collect();
                    ColliderBuilder::convex_decomposition(&vertices, &edges)
                }
                Shape::Wall {
                    a,
                    b,
                    half_thickness,
                } => ColliderBuilder::capsule_from_endpoints(
                    to_rapier(*a),
                    to_rapier(*b),
                    *half_thickness as f32,
                ),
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
            before: Vec::with_capacity(t.start.len()),
            drive,
            radius: t.radius,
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

    /// Robot headings, radians (empty for holonomic robots, which have none).
    pub fn headings(&self) -> Vec<f64> {
        if self.drive.is_none() {
            return Vec::new();
        }
        self.robots
            .iter()
            .map(|h| self.world.bodies[*h].rotation().angle() as f64)
            .collect()
    }

    /// Every robot's wheel speeds [left, right], m/s, from its body's forward speed and
    /// turn rate (empty for holonomic robots).
    pub fn wheel_speeds(&self) -> Vec<[f64; 2]> {
        let Some(d) = &self.drive else {
            return Vec::new();
        };
        self.robots
            .iter()
            .map(|h| {
                let body = &self.world.bodies[*h];
                let heading = heading_vector(body.rotation().angle() as f64);
                d.wheels(
                    from_rapier(body.linvel()).dot(&heading),
                    body.angvel() as f64,
                )
            })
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

    /// Corrupts robot `robot`'s velocity with NaN, bypassing every guard (the quarantine
    /// path's test).
    #[cfg(test)]
    fn corrupt_velocity(&mut self, robot: usize) {
        self.world.bodies[self.robots[robot]].set_linvel(Vector::new(f32::NAN, 0.0), true);
    }

    /// Runs the physics steps of one control step and reports the contacts seen.
    pub fn step_control(&mut self) -> Result<ContactReport, QuarantineError> {
        let dt = self.world.integration_parameters.dt;
        let max_dv = self.max_acceleration * dt;
        let mut seen: HashSet<ContactPairId> = HashSet::new();
        let mut report = ContactReport::default();
        for _ in 0..self.substeps {
            match &self.drive {
                None => {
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
                }
                Some(d) => {
                    for (h, target) in self.robots.iter().zip(&self.targets) {
                        let body = &mut self.world.bodies[*h];
                        let (force, torque) = wheel_drive(
                            d,
                            body,
                            *target,
                            dt as f64,
                            self.mass as f64,
                            self.radius,
                            self.max_acceleration as f64,
                        );
                        body.reset_forces(false);
                        body.reset_torques(false);
                        body.add_force(to_rapier(force), true);
                        body.add_torque(torque as f32, true);
                    }
                }
            }
            // Velocities before the step: contacts that begin in it met at these speeds
            // (after it the solver has already stopped them).
            self.before.clear();
            self.before
                .extend(self.robots.iter().map(|h| self.world.bodies[*h].linvel()));
            self.world.step();
            if let Some(h) = self.world.quarantine().bodies().first() {
                let robot = self
                    .robots
                    .iter()
                    .position(|r| r == h)
                    .unwrap_or(usize::MAX);
                return Err(QuarantineError { robot });
            }
            let now = self.contacts_now(&self.before, &mut report.deepest_penetration);
            let mut started: Vec<ContactEvent> = now
                .iter()
                .filter(|(pair, _)| !self.touching.contains(*pair))
                .map(|(pair, (penetration, normal_speed))| ContactEvent {
                    pair: *pair,
                    penetration: *penetration,
                    normal_speed: *normal_speed,
                })
                .collect();
            started.sort_by_key(|e| e.pair);
            for e in &started {
                report.started += 1;
                if matches!(e.pair, ContactPairId::Robots(..)) {
                    report.started_robot_robot += 1;
                }
            }
            report.events.extend(started);
            seen.extend(now.keys().copied());
            self.touching = now.into_keys().collect();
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

    /// Pairs whose shapes touch or overlap now (a contact point at distance <= 0), with their
    /// penetration depth and relative normal speed.
    fn contacts_now(
        &self,
        velocities: &[Vector],
        deepest: &mut f64,
    ) -> std::collections::HashMap<ContactPairId, (f64, f64)> {
        let mut now = std::collections::HashMap::new();
        for pair in self.world.narrow_phase.contact_pairs() {
            let Some((manifold, contact)) = pair.find_deepest_contact() else {
                continue;
            };
            if contact.dist > 0.0 {
                continue;
            }
            let c1 = &self.world.colliders[pair.collider1];
            let c2 = &self.world.colliders[pair.collider2];
            let (a, b) = (c1.user_data, c2.user_data);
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
            let vel = |u: u128| {
                if u & !0xffff_ffff_ffff_ffff == KIND_ROBOT {
                    velocities[index(u) as usize]
                } else {
                    Vector::ZERO
                }
            };
            let normal_speed = (vel(a) - vel(b)).dot(manifold.data.normal).abs() as f64;
            let penetration = (-contact.dist as f64).max(0.0);
            *deepest = deepest.max(penetration);
            now.insert(id, (penetration, normal_speed));
        }
        now
    }
}

/// Every robot's initial heading, radians: as the world gives them, or towards each robot's
/// goal at time 0 (0 where a robot starts on its goal).
fn initial_headings(world: &World, heading: &Heading) -> Vec<f64> {
    let start = &world.team.start;
    match heading {
        Heading::Angle(a) => vec![*a; start.len()],
        Heading::PerRobot(h) => h.clone(),
        Heading::TowardsGoal => {
            let (team_goal, _) = world.goal.at(0.0);
            let goals = world.goal.per_robot();
            start
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let g = goals.map_or(team_goal, |g| g[i]);
                    let d = g - p;
                    if d.norm() > 1e-9 { d.y.atan2(d.x) } else { 0.0 }
                })
                .collect()
        }
    }
}

/// The force and torque one physics step of `dt` applies to a differential-drive robot
/// `body` tracking the velocity target `target` (see the module's documentation): the
/// wheels move towards the tracking law's speeds within their acceleration limit, and the
/// body gets the resulting forward speed along its heading at the end of the step and the
/// resulting turn rate, both within the tyres' grip `grip` (m/s^2).
fn wheel_drive(
    d: &DiffDrive,
    body: &RigidBody,
    target: Vec2,
    dt: f64,
    mass: f64,
    radius: f64,
    grip: f64,
) -> (Vec2, f64) {
    let theta = body.rotation().angle() as f64;
    let velocity = from_rapier(body.linvel());
    let omega = body.angvel() as f64;
    let forward = velocity.dot(&heading_vector(theta));
    let now = d.wheels(forward, omega);
    let (v, w) = d.track(target, theta);
    let wanted = d.wheels(v, w);
    let step = d.max_wheel_acceleration * dt;
    let next = [0, 1].map(|k| now[k] + (wanted[k] - now[k]).clamp(-step, step));
    let (v1, w1) = d.unicycle(next);
    // Rapier integrates the new velocities: the heading at the end of the step is
    // theta + w1 dt, and the velocity along it leaves no sideways slip there.
    let mut dv = heading_vector(theta + w1 * dt) * v1 - velocity;
    let most = grip * dt;
    if dv.norm() > most {
        dv *= most / dv.norm();
    }
    // A disk's moment of inertia, and the largest turn rate change the same traction
    // gives at the wheels (force m grip at b / 2 from the centre).
    let inertia = 0.5 * mass * radius * radius;
    let most_turn = mass * grip * d.wheel_base / 2.0 / inertia * dt;
    let dw = (w1 - omega).clamp(-most_turn, most_turn);
    (dv * (mass / dt), dw * (inertia / dt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_rapier_quarantines_is_an_error_naming_the_robot() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/worlds/obstacle_field.ron");
        let w = crate::world::load(path.as_ref()).unwrap();
        let mut physics = Physics::new(&w);
        assert!(physics.step_control().is_ok());
        physics.corrupt_velocity(3);
        let err = physics
            .step_control()
            .expect_err("a NaN body must not pass silently");
        assert_eq!(err.robot, 3);
        assert!(err.to_string().contains("robot 3"), "{err}");
        // The other robots stay finite.
        assert!(
            physics
                .positions()
                .iter()
                .all(|p| p.x.is_finite() && p.y.is_finite())
        );
    }
}
