//! The Nash gap: what each player could gain by switching to its best response, and
//! how far its strategy lies outside its strategy set.

use super::super::Observation;
#[cfg(doc)]
use super::diagnostics::GameDiagnostics;
use super::diagnostics::{Fallback, PlayerGap};
use super::model::Game;
use super::params::{ActionRule, GameParams};
use super::respond::{SLACK, Scratch, depth_inside};
use crate::geom::Vec2;

impl Game<'_> {
    /// Player a's Nash gap at the strategies x: J_a(x_a, x_-a) - J_a(BR_a(x_-a), x_-a), the
    /// cost a would save by switching to its best response (computed exactly as a round of
    /// Algorithm 1 computes it), at least 0; and how far x_a lies outside a's strategy set, m
    /// (0 inside it).
    ///
    /// J_a is exactly the quadratic J_a(p_a) + grad . d + h_a |d|^2 in a's own strategy
    /// p_a + d (the cohesion targets depend on the others' strategies and a's position
    /// only), so the gap is the difference of two such values. With the clamped action rule
    /// and h_a > 0 the best response is the exact minimiser over the strategy set and the gap
    /// is exact; otherwise it is the best of the candidates and the gap a lower bound.
    ///
    /// x_a is in a's strategy set when it is a strategy of a's action rule (within the step
    /// disk; on the step circle for the unit rule) and breaks the constraints no more than the
    /// best response does, in the best response's own order (hard, then soft); the distance
    /// outside is the larger of how far it lies beyond the rule's disk (or off its circle) and
    /// how much deeper than the best response it lies inside a tau-disk. A relaxed iterate can
    /// lie inside a tau-disk, or inside the unit rule's circle: then it is not an equilibrium
    /// strategy, and its cost may even lie below the best response's.
    pub(super) fn gap(&self, a: usize, x: &[Vec2], scratch: &mut Scratch) -> (f64, f64) {
        let (grad, preferred) = self.preferred(a, x);
        let response = self.respond(a, x, grad, preferred, scratch);
        let br = response.strategy;
        let pa = self.p[a];
        let h = self.curvature(a);
        let rise = |y: Vec2| {
            let d = y - pa;
            grad.dot(&d) + h * d.norm_squared()
        };
        let gap = (rise(x[a]) - rise(br)).max(0.0);
        let pr = self.params;
        // The best response left a's constraints in the scratch.
        let hard = response.hard;
        let qs: &[Vec2] = &scratch.constraints;
        let violation = |y: Vec2| {
            (
                depth_inside(pr.tau, y, &qs[..hard]),
                depth_inside(pr.tau, y, &qs[hard..]),
            )
        };
        // A feasible gradient step keeps tau - SLACK from every constraint: as good as none
        // broken in the comparisons below.
        let (hb, sb) = if response.fallback == Fallback::None {
            (0.0, 0.0)
        } else {
            violation(br)
        };
        let (hx, sx) = violation(x[a]);
        let step = (x[a] - pa).norm();
        let outside_rule = match pr.action {
            ActionRule::Clamped => step - pr.alpha,
            ActionRule::Unit => (step - pr.alpha).abs(),
        };
        let beyond_constraints = if hb <= SLACK {
            hx.max(sx - sb.max(SLACK))
        } else {
            hx - hb
        };
        (gap, outside_rule.max(beyond_constraints).max(0.0))
    }
}

/// Every player's Nash gap in the game robot i builds from `obs`, at the strategies
/// `strategies` (robot i's first, then one per sensed neighbour, in order): the measure
/// [`GameDiagnostics::nash_gap`] takes at the game's final strategies.
pub fn nash_gap(params: &GameParams, obs: &Observation, strategies: &[Vec2]) -> Vec<PlayerGap> {
    assert_eq!(strategies.len(), obs.neighbours.len() + 1);
    let game = Game::new(params, obs);
    let mut scratch = Scratch::default();
    (0..strategies.len())
        .map(|a| {
            let (gap, outside) = game.gap(a, strategies, &mut scratch);
            PlayerGap { gap, outside }
        })
        .collect()
}
