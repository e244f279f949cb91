//! A player's best response: the preferred step, the constraints, the exact boundary
//! candidates and the ring, and the choice among them.

use super::super::Observation;
use super::diagnostics::{Fallback, GameDiagnostics};
use super::model::Game;
use super::params::{ActionRule, GameParams};
use crate::geom::Vec2;

/// The running choice among candidate strategies: meet the hard constraints; then the soft
/// ones, or break them least; then least cost. Without any candidate meeting the hard
/// constraints, the one that breaks them least.
struct Pick {
    /// (strategy, soft violation, cost) of the best candidate meeting the hard constraints.
    best: Option<(Vec2, f64, f64)>,
    /// (strategy, hard violation, cost) of the candidate breaking them least.
    least_bad: (Vec2, f64, f64),
}

impl Pick {
    fn new(stay: Vec2) -> Self {
        Self {
            best: None,
            least_bad: (stay, f64::INFINITY, f64::INFINITY),
        }
    }

    fn offer(&mut self, y: Vec2, vh: f64, vs: f64, c: f64) {
        if vh <= SLACK {
            let vs = if vs <= SLACK { 0.0 } else { vs };
            if self
                .best
                .is_none_or(|(_, bv, bc)| vs < bv || (vs == bv && c < bc))
            {
                self.best = Some((y, vs, c));
            }
        } else if vh < self.least_bad.1 || (vh == self.least_bad.1 && c < self.least_bad.2) {
            self.least_bad = (y, vh, c);
        }
    }
}

/// How far inside a tau-disk a strategy may lie and still count as feasible (rounding of
/// the computed circle crossings), m.
pub(super) const SLACK: f64 = 1e-9;

/// Buffers of the best responses, reused across players and iterations.
#[derive(Default)]
pub(super) struct Scratch {
    /// The constraint centres of the current player.
    pub(super) constraints: Vec<Vec2>,
    /// Candidate strategies within the step disk and their costs.
    pub(super) candidates: Vec<(Vec2, f64)>,
    /// Every player's gradient and preferred strategy in a round of Algorithm 1.
    pub(super) preferred: Vec<(Vec2, Vec2)>,
    /// Every player's gradient at the first round.
    pub(super) gradients: Vec<Vec2>,
    /// Robot i's cohesion targets at the final strategies.
    pub(super) targets: Vec<Vec2>,
}

/// One player's best response.
pub(super) struct Response {
    pub(super) strategy: Vec2,
    pub(super) fallback: Fallback,
    /// Constraints the gradient step broke.
    pub(super) broken: u32,
    /// How many of the constraints left in [`Scratch::constraints`] are hard (see
    /// [`Game::constraints`]).
    pub(super) hard: usize,
}

impl Game<'_> {
    /// The centres of player a's constraints |y - q| >= tau that some strategy within the
    /// step disk could break. Returns how many of them (the first ones) are hard: the other
    /// players' sensed positions and a's obstacle points. The rest, with predictive
    /// constraints, are the other players' current estimated strategies: soft, kept where a
    /// strategy that meets the hard ones allows.
    fn constraints(&self, a: usize, x: &[Vec2], out: &mut Vec<Vec2>) -> usize {
        out.clear();
        out.extend_from_slice(self.hard.get(a));
        let hard = out.len();
        if self.params.predictive_constraints {
            let pa = self.p[a];
            let reach = self.params.tau + self.params.alpha;
            let r2 = reach * reach;
            out.extend(
                self.soft_from
                    .get(a)
                    .iter()
                    .filter(|&&b| x[b] != self.p[b])
                    .map(|&b| x[b])
                    .filter(|q| (q - pa).norm_squared() < r2),
            );
        }
        hard
    }

    /// Player a's best response to the strategies x of the others.
    ///
    /// The strategy set is the step disk |x - p_a| <= alpha (the circle |x - p_a| = alpha
    /// for the unit rule) minus the open tau-disks of the constraints. When the gradient
    /// step is infeasible, the least-cost feasible strategy lies on the boundary of that
    /// set: at the projection of the unconstrained optimum onto a tau-circle, or where two
    /// of the boundary circles cross. Those points, a ring of directions and staying put are
    /// the candidates; the feasible one of least cost wins. For h_a > 0 the cost is
    /// h_a |x - x*|^2 + const, so this finds the exact constrained optimum.
    pub(super) fn best_response(&self, a: usize, x: &[Vec2], scratch: &mut Scratch) -> Response {
        let (grad, preferred) = self.preferred(a, x);
        self.respond(a, x, grad, preferred, scratch)
    }

    /// Player a's cost gradient at p_a and its preferred strategy (the step of its action
    /// rule, before any constraint), given the strategies x: the first half of
    /// [`Game::best_response`]. Apart so that a round of Algorithm 1 can compute every
    /// player's first (their chains of square roots and divisions overlap in the CPU).
    #[inline(always)]
    pub(super) fn preferred(&self, a: usize, x: &[Vec2]) -> (Vec2, Vec2) {
        self.step_from(a, self.gradient_at(a, self.p[a], x))
    }

    /// Player a's preferred strategy from its cost gradient `grad` at p_a: (grad, p_a +
    /// the step of its action rule).
    #[inline(always)]
    pub(super) fn step_from(&self, a: usize, grad: Vec2) -> (Vec2, Vec2) {
        let pr = self.params;
        let pa = self.p[a];
        let h = self.curvature(a);
        let gn = grad.norm();
        let step = if gn <= 1e-12 || !gn.is_finite() {
            Vec2::zeros()
        } else {
            match pr.action {
                ActionRule::Unit => grad * (-pr.alpha / gn),
                ActionRule::Clamped => {
                    if h > 0.0 && gn / (2.0 * h) <= pr.alpha {
                        grad * (-1.0 / (2.0 * h))
                    } else {
                        grad * (-pr.alpha / gn)
                    }
                }
            }
        };
        (grad, pa + step)
    }

    /// The second half of [`Game::best_response`], from [`Game::preferred`]'s answer.
    pub(super) fn respond(
        &self,
        a: usize,
        x: &[Vec2],
        grad: Vec2,
        preferred: Vec2,
        scratch: &mut Scratch,
    ) -> Response {
        let pr = self.params;
        let pa = self.p[a];
        let h = self.curvature(a);
        let gn = grad.norm();
        let hard = self.constraints(a, x, &mut scratch.constraints);
        let qs: &[Vec2] = &scratch.constraints;
        let tau = pr.tau;
        // How far inside the nearest of the tau-disks `qs` y is.
        let inside = |y: Vec2, qs: &[Vec2]| depth_inside(tau, y, qs);
        let soft_violation = |y: Vec2| inside(y, &qs[hard..]);
        let broken = qs
            .iter()
            .filter(|q| (preferred - *q).norm_squared() < (tau - SLACK) * (tau - SLACK))
            .count() as u32;
        if broken == 0 {
            return Response {
                strategy: preferred,
                fallback: Fallback::None,
                broken: 0,
                hard,
            };
        }
        let cost = |y: Vec2| {
            let d = y - pa;
            grad.dot(&d) + h * d.norm_squared()
        };
        let on_circle = pr.action == ActionRule::Unit;
        // |y - pa| <= alpha (1 + 1e-9), with the square root only near the boundary (the
        // same answer as comparing the norm).
        let limit = pr.alpha * (1.0 + 1e-9);
        let (lo, hi) = (limit * limit * (1.0 - 1e-12), limit * limit * (1.0 + 1e-12));
        let in_reach = |y: Vec2| {
            let d2 = (y - pa).norm_squared();
            crate::geom::finite(y) && (d2 <= lo || (d2 <= hi && d2.sqrt() <= limit))
        };
        // Exact boundary candidates, in a fixed order: per constraint, the projection of the
        // unconstrained optimum onto its tau-circle, its crossings with the later
        // constraints' circles and with the step circle; then staying put.
        let optimum = if h > 0.0 && !on_circle {
            pa - grad / (2.0 * h)
        } else {
            preferred
        };
        let mut candidates = std::mem::take(&mut scratch.candidates);
        candidates.clear();
        {
            let mut add = |y: Vec2| {
                if in_reach(y) {
                    candidates.push((y, cost(y)));
                }
            };
            for (k, q) in qs.iter().enumerate() {
                if !on_circle {
                    let u = optimum - q;
                    let n = u.norm();
                    let dir = if n > 1e-12 {
                        u / n
                    } else {
                        (pa - q).try_normalize(1e-12).unwrap_or(Vec2::x())
                    };
                    add(q + dir * tau);
                    for q2 in &qs[k + 1..] {
                        circle_intersections(*q, tau, *q2, tau).for_each(&mut add);
                    }
                }
                circle_intersections(pa, pr.alpha, *q, tau).for_each(&mut add);
            }
            add(pa);
        }
        // Otherwise the lexicographic choice over every candidate: meet the hard constraints;
        // then the soft ones, or break them least; then least cost. Without any strategy
        // meeting the hard constraints, break them least. The ring of directions at full and
        // half step joins the candidates.
        let mut pick = Pick::new(pa);
        // Whether y keeps tau from q: the test `tau - |y - q| <= SLACK` of `violation`, with
        // the square root only near the boundary.
        let t = tau - SLACK;
        let (t_lo, t_hi) = (t * t * (1.0 - 1e-12), t * t * (1.0 + 1e-12));
        let meets = |y: Vec2, q: &Vec2| {
            let d2 = (y - q).norm_squared();
            d2 >= t_hi || (d2 > t_lo && tau - d2.sqrt() <= SLACK)
        };
        let consider = |pick: &mut Pick, y: Vec2, c: f64| {
            match pick.best {
                // Once a candidate meets every constraint, only a cheaper one that does too
                // can replace it.
                Some((_, 0.0, bc)) => {
                    if c < bc && qs.iter().all(|q| meets(y, q)) {
                        pick.best = Some((y, 0.0, c));
                    }
                }
                // Once one meets the hard constraints, the least-bad one no longer matters:
                // only candidates that meet them are compared.
                Some(_) => {
                    if qs[..hard].iter().all(|q| meets(y, q)) {
                        pick.offer(y, 0.0, soft_violation(y), c);
                    }
                }
                // The soft violation counts only where the hard constraints are met.
                None => {
                    let vh = inside(y, &qs[..hard]);
                    let vs = if vh <= SLACK { soft_violation(y) } else { 0.0 };
                    pick.offer(y, vh, vs, c);
                }
            }
        };
        // Every candidate goes through the comparison, in order. (Comparing each as it is
        // made, without the buffer, and looking first among the cheapest few for one that
        // meets every constraint both find the same strategy, and both cost more
        // instructions in crowded games: see PERFORMANCE.md.)
        for &(y, c) in &candidates {
            consider(&mut pick, y, c);
        }
        scratch.candidates = candidates;
        let exact = h > 0.0 && !on_circle && pick.best.is_some_and(|(_, bv, _)| bv == 0.0);
        if !exact {
            let u = if gn > 1e-12 { -grad / gn } else { Vec2::x() };
            let lengths: &[f64] = if on_circle { &[1.0] } else { &[1.0, 0.5] };
            for &f in lengths {
                for r in self.ring.iter() {
                    let dir = Vec2::new(u.x * r.x - u.y * r.y, u.x * r.y + u.y * r.x);
                    let y = pa + dir * (pr.alpha * f);
                    if in_reach(y) {
                        consider(&mut pick, y, cost(y));
                    }
                }
            }
        }
        let best = pick.best;
        let least_bad = pick.least_bad;
        match best {
            Some((y, _, _)) => Response {
                strategy: y,
                fallback: Fallback::Ring,
                broken,
                hard,
            },
            None => Response {
                strategy: least_bad.0,
                fallback: Fallback::Escape,
                broken,
                hard,
            },
        }
    }
}

/// How far y lies inside the nearest of the tau-disks centred at `qs`: tau minus the
/// nearest distance (one square root), at least 0.
pub(super) fn depth_inside(tau: f64, y: Vec2, qs: &[Vec2]) -> f64 {
    let nearest = qs
        .iter()
        .map(|q| (y - q).norm_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt();
    (tau - nearest).max(0.0)
}

/// The points where the circles (c1, r1) and (c2, r2) cross (none, or two, possibly equal).
pub(super) fn circle_intersections(
    c1: Vec2,
    r1: f64,
    c2: Vec2,
    r2: f64,
) -> impl Iterator<Item = Vec2> {
    let d = c2 - c1;
    let dist = d.norm();
    let mut pts = [Vec2::zeros(); 2];
    let mut n = 0;
    if dist > 1e-12 && dist <= r1 + r2 && dist >= (r1 - r2).abs() {
        let along = (r1 * r1 - r2 * r2 + dist * dist) / (2.0 * dist);
        let across = (r1 * r1 - along * along).max(0.0).sqrt();
        let u = d / dist;
        let mid = c1 + u * along;
        let perp = Vec2::new(-u.y, u.x);
        pts = [mid + perp * across, mid - perp * across];
        n = 2;
    }
    pts.into_iter().take(n)
}

/// The feasible strategy nearest to `target` in the game's strategy set: the step disk of
/// radius alpha around the robot, outside tau of every sensed neighbour and obstacle point
/// (staying put, or breaking the constraints least, when nothing closer is feasible). The
/// baselines move this way; diagnostics report a one-player game.
pub fn constrained_step(
    params: &GameParams,
    obs: &Observation,
    target: Vec2,
) -> (Vec2, GameDiagnostics) {
    let single = GameParams {
        beta1: 1.0,
        beta2: 0.0,
        beta3: 0.0,
        predictive_constraints: false,
        action: ActionRule::Clamped,
        ..params.clone()
    };
    // Only robot i's best response is needed: only its lists.
    let game = Game::for_robot_alone(&single, obs, target);
    let mut scratch = Scratch::default();
    let own = game.best_response(0, &game.p, &mut scratch);
    let diag = GameDiagnostics {
        players: 1,
        obstacles: obs.obstacles.len() as u32,
        iterations: 1,
        converged: true,
        // One player at its best response: at an equilibrium by construction.
        nash_gap: Some(0.0),
        active_constraints: own.broken,
        fallback: own.fallback,
        stable: true,
        ..GameDiagnostics::default()
    };
    (own.strategy, diag)
}
