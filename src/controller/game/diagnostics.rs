//! What a game reports: its diagnostics, how the chosen strategy was found, and the
//! measure of an equilibrium (the Nash gap's thresholds, one player's term).

#[cfg(doc)]
use super::super::Decision;
use super::super::Diagnostics;
#[cfg(doc)]
use super::{GameController, nash_gap};
use crate::geom::Vec2;

/// The Nash gap below which a game counts as at an equilibrium (in cost units, m^2; the
/// solver's rounding is far below it).
pub const EQUILIBRIUM_GAP: f64 = 1e-6;

/// How far outside its strategy set a strategy may lie and still count as in it, m.
pub const EQUILIBRIUM_SLACK: f64 = 1e-6;

/// Why the chosen strategy is not the plain gradient step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Fallback {
    /// The gradient step was feasible.
    #[default]
    None,
    /// The gradient step broke a constraint; the least-cost feasible candidate was taken
    /// (possibly staying put).
    Ring,
    /// No candidate was feasible (the robot already stood within tau of something): the
    /// candidate that breaks the constraints least was taken.
    Escape,
}

/// Diagnostics of one robot's game at one control step (the game's and the baselines'
/// one-player game's report, [`Decision::diagnostics`]).
#[derive(Clone, Debug, Default)]
pub struct GameDiagnostics {
    /// Players in the game (the robot and its sensed neighbours): N'.
    pub players: u32,
    /// Obstacle points in the game: O.
    pub obstacles: u32,
    /// Iterations of Algorithm 1's loop.
    pub iterations: u32,
    /// Whether the strategies stopped changing by less than the tolerance within the bound.
    pub converged: bool,
    /// The game's Nash gap (exploitability) at its final strategies: max over its players
    /// a of J_a(x_a, x_-a) - J_a(BR_a(x_-a), x_-a), what a could gain by switching to its
    /// exact best response ([`nash_gap`] computes it); 0 at an exact (generalised) Nash equilibrium.
    /// Robot i's own term is 0 by construction (it adopts its best response), so this is
    /// the largest gain left to one of its modelled neighbours. `None` when the controller
    /// does not measure it ([`GameController::measure_gap`]).
    pub nash_gap: Option<f64>,
    /// How far the final strategy furthest outside its player's strategy set lies outside
    /// it, m ([`PlayerGap::outside`]): a relaxed iterate can lie inside a tau-disk its player's best
    /// response keeps out of.
    pub infeasibility: f64,
    /// Players whose final strategy lies more than [`EQUILIBRIUM_SLACK`] outside their
    /// strategy set: not an equilibrium, whatever the gap.
    pub infeasible_players: u32,
    /// Constraints the main player's gradient step broke at the final iteration.
    pub active_constraints: u32,
    /// How the main player's strategy was chosen.
    pub fallback: Fallback,
    /// Whether the paper's stability condition (second derivative of every player's cost
    /// non-negative: beta1 + n beta2 - o beta3 >= 0) held for every player of the game.
    pub stable: bool,
    /// The Nash gap of Algorithm 1's iterate after each iteration, over every player robot
    /// i's own too (only when tracing was asked for).
    pub gap_trace: Vec<f64>,
    /// The neighbours' estimated strategies at the end of the game, in the order of the
    /// observation's neighbours (only when the controller keeps them:
    /// [`GameController::keep_estimates`]).
    pub estimates: Vec<Vec2>,
    /// Goal, cohesion and obstacle terms of the robot's own cost at its chosen strategy.
    pub cost_terms: [f64; 3],
}

impl Diagnostics for GameDiagnostics {
    fn values(&self, visit: &mut dyn FnMut(&'static str, f64)) {
        visit("iterations", self.iterations as f64);
        if let Some(gap) = self.nash_gap {
            visit("nash_gap", gap);
        }
    }

    fn estimates(&self) -> Option<&[Vec2]> {
        // Kept (one per neighbour), or not kept; a one-player game estimates nobody.
        (self.players > 1 && self.estimates.len() + 1 == self.players as usize)
            .then_some(&self.estimates[..])
    }
}

/// One player's term of [`nash_gap`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlayerGap {
    /// J_a(x_a, x_-a) - J_a(BR_a(x_-a), x_-a), at least 0.
    pub gap: f64,
    /// How far x_a lies outside a's strategy set, m (see
    /// [`GameDiagnostics::infeasibility`]).
    pub outside: f64,
}
