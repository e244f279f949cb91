//! ORCA (optimal reciprocal collision avoidance, van den Berg, Guy, Lin, Manocha 2011), the
//! field's standard communication-free baseline, through the dodgy_2d crate's per-agent
//! `compute_avoiding_velocity` (not its `Simulator`).
//!
//! Each robot is an ORCA agent of radius tau / 2 (the game's collision distance, so both
//! methods keep the same margin around the robots' bodies) heading for the goal at full
//! speed; its neighbours are the robots it senses, with their sensed positions and
//! velocities; its obstacles are the sensed obstacles' outlines as counter-clockwise polygons
//! (a point obstacle as the octagon around its disk). The velocity ORCA returns is the
//! velocity target.

use std::borrow::Cow;

use dodgy_2d::{Agent, AvoidanceOptions, Obstacle};

use super::{Controller, Decision, Observation};
use crate::geom::{Shape, Vec2};

/// ORCA's parameters (its own, not the game's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrcaParams {
    /// Agent radius, m. Default 0.3; a world's is half its collision distance tau
    /// ([`OrcaParams::for_tau`]), so both methods keep the same margin.
    pub radius: f64,
    /// How far ahead ORCA avoids other robots, s. Default 5.
    pub time_horizon: f64,
    /// How far ahead ORCA avoids obstacles, s. Default 1.
    pub obstacle_time_horizon: f64,
    /// Largest random perturbation of the preferred velocity, m/s. Default 0.01.
    pub perturbation: f64,
}

impl Default for OrcaParams {
    fn default() -> Self {
        Self {
            radius: 0.3,
            time_horizon: 5.0,
            obstacle_time_horizon: 1.0,
            perturbation: 1e-2,
        }
    }
}

impl OrcaParams {
    /// The defaults with the agent radius for the collision distance `tau`: tau / 2.
    pub fn for_tau(tau: f64) -> Self {
        Self {
            radius: tau / 2.0,
            ..Self::default()
        }
    }
}

/// Sides of the polygon that stands for a point obstacle's disk.
pub const POINT_POLYGON_SIDES: usize = 8;

/// The ORCA controller of one robot.
#[derive(Clone, Debug)]
pub struct Orca {
    pub params: OrcaParams,
    pub max_speed: f64,
    pub control_period: f64,
}

impl Orca {
    /// ORCA with `params` and the team's control period and speed limit.
    pub fn new(params: OrcaParams, control_period: f64, max_speed: f64) -> Self {
        Self {
            params,
            max_speed,
            control_period,
        }
    }
}

fn g(v: Vec2) -> dodgy_2d::Vec2 {
    dodgy_2d::Vec2::new(v.x as f32, v.y as f32)
}

/// A shape as a closed counter-clockwise polygon that contains it.
fn polygon(shape: &Shape) -> Obstacle {
    let mut vertices: Vec<dodgy_2d::Vec2> = match shape {
        Shape::Disk { center, radius } => {
            // The circumscribed polygon: its edges touch the disk.
            let r = radius / (std::f64::consts::PI / POINT_POLYGON_SIDES as f64).cos();
            crate::geom::circle(*center, r, POINT_POLYGON_SIDES)
                .into_iter()
                .map(g)
                .collect()
        }
        Shape::Rect { .. } | Shape::Polygon { .. } | Shape::Block { .. } => {
            shape.outline(4).into_iter().map(g).collect()
        }
        // A wall segment's capsule inside the polygon circumscribing its round ends.
        Shape::Wall {
            a,
            b,
            half_thickness,
        } => {
            let n = POINT_POLYGON_SIDES / 2;
            let scale = 1.0 / (std::f64::consts::FRAC_PI_2 / n as f64).cos();
            crate::geom::capsule_outline(*a, *b, *half_thickness, n, scale)
                .into_iter()
                .map(g)
                .collect()
        }
    };
    // The outlines repeat their first point at the end; dodgy closes the loop itself.
    vertices.pop();
    Obstacle::Closed { vertices }
}

impl Controller for Orca {
    fn name(&self) -> &str {
        "orca"
    }

    fn decide(&self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision {
        let agent = |position: Vec2, velocity: Vec2| Agent {
            position: g(position),
            velocity: g(velocity),
            radius: self.params.radius as f32,
            avoidance_responsibility: 1.0,
        };
        let me = agent(obs.position, obs.velocity);
        let neighbours: Vec<Cow<'_, Agent>> = obs
            .neighbours
            .iter()
            .zip(&obs.neighbour_velocities)
            .map(|(p, v)| Cow::Owned(agent(*p, *v)))
            .collect();
        let obstacles: Vec<Cow<'_, Obstacle>> = obs
            .obstacle_shapes
            .iter()
            .map(|s| Cow::Owned(polygon(s)))
            .collect();
        let mut preferred =
            super::preferred_velocity(obs.position, obs.goal, self.max_speed, self.control_period);
        // As RVO2's examples do, a tiny random perturbation (at most `perturbation` m/s, from
        // the robot's own stream) breaks perfect symmetries, in which ORCA deadlocks.
        preferred += super::random_push(rng, self.params.perturbation);
        let v = me.compute_avoiding_velocity(
            &neighbours,
            &obstacles,
            g(preferred),
            self.max_speed as f32,
            self.control_period as f32,
            &AvoidanceOptions {
                obstacle_margin: self.params.radius as f32,
                time_horizon: self.params.time_horizon as f32,
                obstacle_time_horizon: self.params.obstacle_time_horizon as f32,
            },
        );
        // f32 rounding may put |v| a hair above the limit; and never hand on a NaN.
        let velocity = super::clip_speed(Vec2::new(v.x as f64, v.y as f64), self.max_speed);
        // ORCA reports nothing beyond its velocity: it has no strategy point and no game.
        Decision::velocity(velocity)
    }
}
