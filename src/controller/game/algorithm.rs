//! Algorithm 1: the relaxed simultaneous best-response iteration estimating the
//! neighbours' strategies, then robot i's own best response to them.

use super::super::Observation;
use super::diagnostics::{EQUILIBRIUM_SLACK, GameDiagnostics};
use super::model::Game;
use super::params::GameParams;
use super::respond::Scratch;
use crate::geom::Vec2;

/// Runs Algorithm 1 for the robot whose observation is `obs`: returns its strategy x_i and
/// the game's diagnostics. With `trace`, the Nash gap after every iteration is kept.
pub fn solve(params: &GameParams, obs: &Observation, trace: bool) -> (Vec2, GameDiagnostics) {
    solve_keeping(params, obs, trace, true, true)
}

/// [`solve`], the estimated neighbour strategies kept in the diagnostics only with
/// `estimates`, the Nash gap measured only with `measure_gap`.
pub(super) fn solve_keeping(
    params: &GameParams,
    obs: &Observation,
    trace: bool,
    estimates: bool,
    measure_gap: bool,
) -> (Vec2, GameDiagnostics) {
    let game = Game::new(params, obs);
    let n = game.p.len();
    let (mut x, mut next, mut scratch) = SOLVE.with(|s| s.take());
    // Initialise every strategy with a zero action: x = p.
    x.clear();
    x.extend_from_slice(&game.p);
    next.clear();
    next.extend_from_slice(&game.p);
    let mut diag = GameDiagnostics {
        players: n as u32,
        obstacles: obs.obstacles.len() as u32,
        stable: (0..n).all(|a| game.curvature(a) >= 0.0),
        ..Default::default()
    };
    for it in 1..=params.max_iterations {
        // The first iteration is a plain best response to the null strategies; later ones
        // are relaxed, which damps the two-cycles of symmetric games.
        let lambda = if it == 1 { 1.0 } else { params.relaxation };
        // Every player's best response to the previous iterate, robot i's own included
        // (simultaneous, so every robot that plays the same game predicts the same
        // equilibrium), relaxed towards it by lambda.
        scratch.preferred.clear();
        if it == 1 {
            game.gradients_at_start(&mut scratch.gradients);
            let gradients = &scratch.gradients;
            scratch
                .preferred
                .extend((0..n).map(|a| game.step_from(a, gradients[a])));
        } else {
            scratch
                .preferred
                .extend((0..n).map(|a| game.preferred(a, &x)));
        }
        for a in 0..n {
            let (grad, preferred) = scratch.preferred[a];
            let br = game.respond(a, &x, grad, preferred, &mut scratch).strategy;
            next[a] = x[a] + (br - x[a]) * lambda;
        }
        let change = x
            .iter()
            .zip(&next)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        std::mem::swap(&mut x, &mut next);
        diag.iterations = it;
        if trace {
            let gap = (0..n)
                .map(|a| game.gap(a, &x, &mut scratch).0)
                .fold(0.0, f64::max);
            diag.gap_trace.push(gap);
        }
        if change < params.tolerance {
            diag.converged = true;
            break;
        }
    }
    // Robot i adopts its best response to the estimated strategies: feasible by
    // construction (a relaxed iterate need not be).
    // Its cohesion targets depend on the others' strategies only, which its choice leaves
    // as they are: computed once for its gradient and its cost terms.
    let mut targets = std::mem::take(&mut scratch.targets);
    game.cohesion_targets(0, &x, &mut targets);
    let (grad, preferred) = game.step_from(0, game.gradient_with(0, game.p[0], &targets));
    let own = game.respond(0, &x, grad, preferred, &mut scratch);
    x[0] = own.strategy;
    diag.active_constraints = own.broken;
    diag.fallback = own.fallback;
    // The Nash gap at the final strategies. Robot i's own term is 0: x_0 is its best
    // response to x_-0, and a player's best response does not depend on its own strategy.
    if measure_gap {
        diag.nash_gap = Some(0.0);
    }
    for a in (if measure_gap { 1 } else { n })..n {
        let (gap, outside) = game.gap(a, &x, &mut scratch);
        diag.nash_gap = diag.nash_gap.map(|g| g.max(gap));
        diag.infeasibility = diag.infeasibility.max(outside);
        diag.infeasible_players += (outside > EQUILIBRIUM_SLACK) as u32;
    }
    diag.cost_terms = game.cost_terms_with(0, x[0], &targets);
    scratch.targets = targets;
    if estimates {
        diag.estimates = x[1..].to_vec();
    }
    let own = x[0];
    SOLVE.with(|s| s.set((x, next, scratch)));
    (own, diag)
}

thread_local! {
    /// The iterates and best-response buffers of [`solve`], kept for the next game.
    static SOLVE: std::cell::Cell<(Vec<Vec2>, Vec<Vec2>, Scratch)> =
        std::cell::Cell::new(Default::default());
}
