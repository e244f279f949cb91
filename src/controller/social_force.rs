//! The social force model (Helbing and Molnar, "Social force model for pedestrian dynamics",
//! Phys. Rev. E 51, 1995), in its circular form, as crowd simulators use it: a robot
//! accelerates towards its goal, is pushed away from the neighbours and obstacles it senses,
//! and turns its acceleration into a velocity target.
//!
//! With e the unit vector to the goal, v the robot's velocity and v0 its desired speed:
//! - relaxation: (v0 e - v) / tau, v0 the speed limit, slowing within tau v0 of the goal so
//!   as to stop on it;
//! - each sensed neighbour at gap b (centre distance less the two agents' radii) pushes with
//!   (V0 / sigma) exp(-b / sigma) along the line from it;
//! - each sensed obstacle, at its nearest point at gap b (less the agent's radius), pushes
//!   with (U0 / R) exp(-b / R); an obstacle of parts (a map's component) once, at its
//!   nearest part ([`super::for_each_obstacle`]);
//! - a push from behind, outside the field of view of 2 phi about the direction of motion,
//!   weighs c (the paper's anisotropy);
//! - a fluctuation: a random acceleration of up to `fluctuation` m/s^2 from the robot's own
//!   stream, which breaks symmetric deadlocks.
//!
//! The velocity target is v + a dt over the control period dt, clipped to the speed limit;
//! the actuator's acceleration bound applies as for every method.

use super::{Controller, Decision, Observation, for_each_obstacle};
use crate::geom::Vec2;

/// The social force model's parameters (Helbing and Molnar's values by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SocialForceParams {
    /// Relaxation time tau, s. Default 0.5.
    pub relaxation_time: f64,
    /// Neighbour repulsion strength V0, m^2/s^2. Default 2.1.
    pub neighbour_strength: f64,
    /// Neighbour repulsion range sigma, m. Default 0.3.
    pub neighbour_range: f64,
    /// Obstacle repulsion strength U0, m^2/s^2. Default 10.
    pub obstacle_strength: f64,
    /// Obstacle repulsion range R, m. Default 0.2.
    pub obstacle_range: f64,
    /// Field of view 2 phi, degrees. Default 200.
    pub fov_deg: f64,
    /// Weight of a push from outside the field of view, c in [0, 1]. Default 0.5.
    pub outside_weight: f64,
    /// Largest random acceleration, m/s^2. Default 0.1.
    pub fluctuation: f64,
    /// Agent radius, m: the world's is tau / 2, as ORCA's. Default 0.3.
    pub radius: f64,
}

impl Default for SocialForceParams {
    fn default() -> Self {
        Self {
            relaxation_time: 0.5,
            neighbour_strength: 2.1,
            neighbour_range: 0.3,
            obstacle_strength: 10.0,
            obstacle_range: 0.2,
            fov_deg: 200.0,
            outside_weight: 0.5,
            fluctuation: 0.1,
            radius: 0.3,
        }
    }
}

/// The social force controller of one robot.
#[derive(Clone, Debug)]
pub struct SocialForce {
    pub params: SocialForceParams,
    pub control_period: f64,
    pub max_speed: f64,
}

impl SocialForce {
    /// The acceleration the model gives the robot of `obs`, before the fluctuation.
    pub fn acceleration(&self, obs: &Observation) -> Vec2 {
        let p = &self.params;
        let to_goal = obs.goal - obs.position;
        let d = to_goal.norm();
        let desired = if d > 1e-12 {
            // Full speed, slowing within tau v0 of the goal.
            to_goal * (self.max_speed.min(d / p.relaxation_time) / d)
        } else {
            Vec2::zeros()
        };
        let mut a = (desired - obs.velocity) / p.relaxation_time;
        // The direction of motion: the velocity, or the goal's while still.
        let heading = if obs.velocity.norm() > 1e-9 {
            obs.velocity.normalize()
        } else if d > 1e-12 {
            to_goal / d
        } else {
            Vec2::zeros()
        };
        let cos_phi = (p.fov_deg.to_radians() / 2.0).cos();
        // A push along `away` (unit, from the source to the robot), weighed by where the
        // source lies.
        let weigh = |away: Vec2| {
            if heading == Vec2::zeros() || (-away).dot(&heading) >= cos_phi {
                1.0
            } else {
                p.outside_weight
            }
        };
        for &q in &obs.neighbours {
            let diff = obs.position - q;
            let dist = diff.norm();
            if dist < 1e-12 {
                continue;
            }
            let away = diff / dist;
            let gap = dist - 2.0 * p.radius;
            a += away
                * (p.neighbour_strength / p.neighbour_range
                    * (-gap / p.neighbour_range).exp()
                    * weigh(away));
        }
        for_each_obstacle(
            obs,
            obs.position,
            |_, _| true,
            |k| {
                let diff = obs.position - obs.obstacles[k];
                let dist = diff.norm();
                if dist < 1e-12 {
                    return;
                }
                let away = diff / dist;
                let gap = dist - p.radius;
                a += away
                    * (p.obstacle_strength / p.obstacle_range
                        * (-gap / p.obstacle_range).exp()
                        * weigh(away));
            },
        );
        a
    }
}

impl Controller for SocialForce {
    fn name(&self) -> &str {
        "social-force"
    }

    fn decide(&self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision {
        let mut a = self.acceleration(obs);
        if self.params.fluctuation > 0.0 {
            a += super::random_push(rng, self.params.fluctuation);
        }
        Decision::velocity(super::clip_speed(
            obs.velocity + a * self.control_period,
            self.max_speed,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;

    fn model() -> SocialForce {
        SocialForce {
            params: SocialForceParams {
                fluctuation: 0.0,
                ..Default::default()
            },
            control_period: 0.1,
            max_speed: 1.0,
        }
    }

    fn obs() -> Observation {
        Observation {
            position: v2(0.0, 0.0),
            velocity: v2(0.0, 0.0),
            goal: v2(10.0, 0.0),
            ..Default::default()
        }
    }

    #[test]
    fn alone_it_relaxes_towards_the_goal_at_full_speed_and_slows_near_it() {
        let m = model();
        // From rest: (v0 e - 0) / tau = 2 m/s^2 towards the goal.
        assert!((m.acceleration(&obs()) - v2(2.0, 0.0)).norm() < 1e-12);
        // At full speed towards the goal: no force.
        let moving = Observation {
            velocity: v2(1.0, 0.0),
            ..obs()
        };
        assert!(m.acceleration(&moving).norm() < 1e-12);
        // 0.25 m from the goal the desired speed is 0.25 / 0.5 = 0.5 m/s.
        let near = Observation {
            goal: v2(0.25, 0.0),
            velocity: v2(1.0, 0.0),
            ..obs()
        };
        assert!((m.acceleration(&near) - v2(-1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn neighbours_and_obstacles_push_with_their_exponentials() {
        let m = model();
        let relax = m.acceleration(&obs());
        // A neighbour ahead at 1 m: gap 1 - 0.6 = 0.4 m, push 2.1 / 0.3 exp(-0.4 / 0.3).
        let ahead = Observation {
            neighbours: vec![v2(1.0, 0.0)],
            ..obs()
        };
        let push = 2.1 / 0.3 * (-0.4f64 / 0.3).exp();
        assert!((m.acceleration(&ahead) - relax - v2(-push, 0.0)).norm() < 1e-12);
        // The same neighbour behind (outside the 200 deg view about the goal): half.
        let behind = Observation {
            neighbours: vec![v2(-1.0, 0.0)],
            ..obs()
        };
        assert!((m.acceleration(&behind) - relax - v2(0.5 * push, 0.0)).norm() < 1e-12);
        // An obstacle point 0.5 m to the side (within the view): gap 0.2 m,
        // 10 / 0.2 exp(-1).
        let side = Observation {
            obstacles: vec![v2(0.0, 0.5)],
            ..obs()
        };
        let push = 10.0 / 0.2 * (-1.0f64).exp();
        assert!((m.acceleration(&side) - relax - v2(0.0, -push)).norm() < 1e-12);
        // Three parts of one obstacle push once, from the nearest.
        let parts = Observation {
            obstacles: vec![v2(0.3, 0.9), v2(0.0, 0.5), v2(-0.3, 0.9)],
            obstacle_groups: vec![7, 7, 7],
            ..obs()
        };
        assert!((m.acceleration(&parts) - m.acceleration(&side)).norm() < 1e-12);
    }

    #[test]
    fn the_target_is_clipped_and_the_fluctuation_bounded() {
        use rand::SeedableRng;
        let mut m = model();
        let crowded = Observation {
            neighbours: vec![v2(0.5, 0.0)],
            velocity: v2(0.9, 0.0),
            ..obs()
        };
        let d = m.decide(&crowded, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        assert!(d.velocity.norm() <= 1.0 + 1e-12);
        m.params.fluctuation = 0.1;
        let still = Observation {
            goal: v2(0.0, 0.0),
            ..obs()
        };
        for seed in 0..50 {
            let d = m.decide(&still, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            // At the goal and at rest: only the fluctuation, at most 0.1 m/s^2 over 0.1 s.
            assert!(d.velocity.norm() <= 0.01 + 1e-12, "{:?}", d.velocity);
        }
    }
}
