//! The paper's baselines, restricted to the game's collision-free strategy set.

use rand::Rng;

use super::game::{GameParams, constrained_step};
use super::{Controller, Decision, Observation, velocity_towards};
use crate::geom::Vec2;

/// Straight towards the goal: the feasible strategy nearest to a full step at the goal.
#[derive(Clone, Debug)]
pub struct Greedy {
    /// The game's parameters: alpha, tau and the sensing distance are used.
    pub params: GameParams,
    pub control_period: f64,
    pub max_speed: f64,
}

impl Controller for Greedy {
    fn name(&self) -> &str {
        "greedy"
    }

    fn decide(&self, obs: &Observation, _rng: &mut dyn rand::RngCore) -> Decision {
        let (strategy, diagnostics) = constrained_step(&self.params, obs, obs.goal);
        Decision {
            velocity: velocity_towards(obs.position, strategy, self.control_period, self.max_speed),
            strategy: Some(strategy),
            report: Some(Box::new(diagnostics)),
        }
    }
}

/// A uniformly random direction each control step: the feasible strategy nearest to a full
/// step that way.
#[derive(Clone, Debug)]
pub struct RandomWalk {
    pub params: GameParams,
    pub control_period: f64,
    pub max_speed: f64,
}

impl Controller for RandomWalk {
    fn name(&self) -> &str {
        "random"
    }

    fn decide(&self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision {
        let angle = rng.random_range(0.0..std::f64::consts::TAU);
        let target = obs.position + Vec2::new(angle.cos(), angle.sin()) * self.params.alpha;
        let (strategy, diagnostics) = constrained_step(&self.params, obs, target);
        Decision {
            velocity: velocity_towards(obs.position, strategy, self.control_period, self.max_speed),
            strategy: Some(strategy),
            report: Some(Box::new(diagnostics)),
        }
    }
}
