//! The paper's distributed game (Section III) and its solver, Algorithm 1.
//!
//! Robot i builds the game G_i from what it senses: the players are i (index 0 here) and its
//! sensed neighbours; the obstacles are its sensed obstacle points. Every player `a` has the
//! cost of Eq. (cost):
//!
//! ```text
//! J_a(x_a, x_-a) = b1 |x_a - g|^2 + b2 sum_n |x_a - z_n|^2 - b3 sum_o |x_a - o|^2,
//! z_n = x_n + R (p_a - x_n) / |p_a - x_n|
//! ```
//!
//! (the paper prints z_n without the `x_n +`, which is a direction, not a point; see the
//! docs/deviations.md). z_n is computed from the current position p_a, so J_a is a quadratic
//! in x_a with the isotropic Hessian 2 h_a I, h_a = b1 + n_a b2 - o_a b3:
//!
//! ```text
//! J_a(p_a + d) = J_a(p_a) + grad_a . d + h_a |d|^2,   grad_a = grad J_a at p_a.
//! ```
//!
//! That closed form makes every best response exact: on the circle |d| = alpha (the paper's
//! unit action) the minimiser is d = -alpha grad_a / |grad_a|, and on the disk |d| <= alpha it
//! is the Newton step -grad_a / (2 h_a) clipped to length alpha (when h_a > 0).

mod algorithm;
mod cost;
mod diagnostics;
mod gap;
mod model;
mod params;
mod respond;

pub use algorithm::solve;
pub use cost::{own_cost, own_gradient};
pub use diagnostics::{EQUILIBRIUM_GAP, EQUILIBRIUM_SLACK, Fallback, GameDiagnostics, PlayerGap};
pub use gap::nash_gap;
pub use params::{ActionRule, GameParams, NeighbourGoals, VELOCITY_GOAL_HORIZON};
pub use respond::constrained_step;

use super::{Controller, Decision, Observation};
use algorithm::solve_keeping;

/// The game controller: solves G_i and heads for the chosen strategy within one control
/// period.
#[derive(Clone, Debug)]
pub struct GameController {
    /// The method's name in outputs (`game`, or a variant's).
    pub name: &'static str,
    pub params: GameParams,
    /// Control period, s: the strategy is reached at velocity (x - p) / period.
    pub control_period: f64,
    /// Speed limit of the velocity target, m/s.
    pub max_speed: f64,
    /// Whether the decisions carry the estimated neighbour strategies
    /// ([`GameDiagnostics::estimates`], one allocation per robot and step): the run's
    /// estimation error ([`crate::metrics::estimation`]) and the recorder's internals layer
    /// are made from them. On by default. With neither this nor `measure_gap`, a decision
    /// carries no [`GameDiagnostics`] at all (what [`Controller::diagnose_every`] 0 asks).
    pub keep_estimates: bool,
    /// Whether each game measures its Nash gap at its final strategies
    /// ([`GameDiagnostics::nash_gap`]: one more best response per neighbour). On by default.
    pub measure_gap: bool,
    /// With `measure_gap`, the games measured: those of the control steps that are a
    /// multiple of this (1, the default: every game; `eval` measures every 4th step's, see
    /// [`Controller::diagnose_every`]). The gap never changes a decision.
    pub gap_every: u64,
}

impl GameController {
    /// The paper's game with `params`, its estimates kept.
    pub fn new(params: GameParams, control_period: f64, max_speed: f64) -> Self {
        Self {
            name: "game",
            params,
            control_period,
            max_speed,
            keep_estimates: true,
            measure_gap: true,
            gap_every: 1,
        }
    }
}

impl Controller for GameController {
    fn name(&self) -> &str {
        self.name
    }

    fn decide(&self, obs: &Observation, _rng: &mut dyn rand::RngCore) -> Decision {
        let (strategy, diagnostics) = solve_keeping(
            &self.params,
            obs,
            false,
            self.keep_estimates,
            self.measure_gap && obs.step.is_multiple_of(self.gap_every.max(1)),
        );
        Decision {
            velocity: super::velocity_towards(
                obs.position,
                strategy,
                self.control_period,
                self.max_speed,
            ),
            strategy: Some(strategy),
            // Without the gap and the estimates nothing is diagnosed, and the report (one
            // allocation per robot and step, freed where the frame is shown) is left out.
            report: (self.keep_estimates || self.measure_gap)
                .then(|| Box::new(diagnostics) as Box<dyn super::Diagnostics>),
        }
    }

    /// `steps` 0: neither the Nash gap nor the estimates (what only diagnostics need), and
    /// so no report at all.
    fn diagnose_every(&mut self, steps: u64) {
        if steps == 0 {
            self.measure_gap = false;
            self.keep_estimates = false;
        } else {
            self.gap_every = steps;
        }
    }
}

#[cfg(test)]
mod tests;
