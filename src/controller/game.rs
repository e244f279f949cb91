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

use super::{Controller, Decision, Diagnostics, Observation};
use crate::geom::Vec2;

/// How a strategy's action is formed from the cost gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionRule {
    /// The paper: a = -grad J / |grad J|, so every step has length alpha.
    Unit,
    /// The minimiser of J over |x - p| <= alpha: the full step far from the optimum, a
    /// shorter one near it.
    Clamped,
}

/// Parameters of the game controller. Units: metres.
#[derive(Clone, Debug, PartialEq)]
pub struct GameParams {
    /// Step length alpha of a strategy x = p + alpha a.
    pub alpha: f64,
    /// Goal weight beta1.
    pub beta1: f64,
    /// Cohesion weight beta2.
    pub beta2: f64,
    /// Obstacle weight beta3.
    pub beta3: f64,
    /// Ideal interaction distance R.
    pub ideal_distance: f64,
    /// Collision distance tau of the strategy constraints.
    pub tau: f64,
    /// Convergence tolerance of Algorithm 1 (largest strategy change), m.
    pub tolerance: f64,
    /// Iteration bound of Algorithm 1.
    pub max_iterations: u32,
    /// Action rule.
    pub action: ActionRule,
    /// Directions on each ring of fallback candidates.
    pub candidate_directions: u32,
    /// Keep tau from the neighbours' estimated strategies as well as from their positions
    /// (soft: where a strategy meeting the position constraints allows).
    pub predictive_constraints: bool,
    /// Relaxation lambda of Algorithm 1's simultaneous best-response iteration,
    /// x <- x + lambda (BR(x) - x), in (0, 1]: 1 is plain best response, which can cycle.
    pub relaxation: f64,
    /// With per-robot goals, the goal a robot assigns each neighbour in its game.
    pub neighbour_goals: NeighbourGoals,
}

/// How a robot models a neighbour's goal when robots have their own goals (with a team goal
/// every player has it, as in the paper).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NeighbourGoals {
    /// The point the neighbour would reach in [`VELOCITY_GOAL_HORIZON`] at its sensed
    /// velocity: what it senses says where the neighbour is going.
    #[default]
    Velocity,
    /// The neighbour's true goal (a known assignment).
    Known,
    /// The robot's own goal.
    Own,
}

/// The Nash gap below which a game counts as at an equilibrium (in cost units, m^2; the
/// solver's rounding is far below it).
pub const EQUILIBRIUM_GAP: f64 = 1e-6;

/// How far outside its strategy set a strategy may lie and still count as in it, m.
pub const EQUILIBRIUM_SLACK: f64 = 1e-6;

/// Horizon of the velocity model of a neighbour's goal, s.
pub const VELOCITY_GOAL_HORIZON: f64 = 10.0;

impl Default for GameParams {
    fn default() -> Self {
        Self {
            alpha: 0.1,
            beta1: 1.0,
            beta2: 2.0,
            beta3: 0.1,
            ideal_distance: 1.5,
            tau: 0.6,
            tolerance: 1e-3,
            max_iterations: 20,
            action: ActionRule::Clamped,
            candidate_directions: 16,
            predictive_constraints: true,
            relaxation: 0.5,
            neighbour_goals: NeighbourGoals::Velocity,
        }
    }
}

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
    /// are made from them. On by default.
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
            report: Some(Box::new(diagnostics)),
        }
    }

    /// `steps` 0: neither the Nash gap nor the estimates (what only diagnostics need).
    fn diagnose_every(&mut self, steps: u64) {
        if steps == 0 {
            self.measure_gap = false;
            self.keep_estimates = false;
        } else {
            self.gap_every = steps;
        }
    }
}

/// Robot i's game, built from its observation. Player 0 is robot i.
struct Game<'a> {
    params: &'a GameParams,
    /// Each player's goal (player 0's is the robot's own; the others' as modelled).
    goals: Vec<Vec2>,
    /// Players' (sensed) positions.
    p: Vec<Vec2>,
    obstacles: &'a [Vec2],
    /// For each player, the other players within sensing distance of it (as i sees them).
    neighbours: Lists,
    /// For each player, the obstacle points within sensing distance of it.
    obstacles_of: Lists,
    /// For each player, the centres of its hard constraints that a strategy in its step
    /// disk could break (see [`Game::constraints`]).
    hard: Lists<Vec2>,
    /// For each player, the players whose strategies may become its soft constraints.
    soft_from: Lists,
    /// Each player's curvature h_a (see [`Game::curvature`]).
    curvatures: Vec<f64>,
    /// Unit directions of the fallback ring, relative to the descent direction.
    ring: std::sync::Arc<[Vec2]>,
}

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
const SLACK: f64 = 1e-9;

/// Per-player lists in one allocation.
struct Lists<T = usize> {
    items: Vec<T>,
    /// End of each player's list in `items`.
    ends: Vec<usize>,
}

impl<T> Default for Lists<T> {
    fn default() -> Self {
        Self {
            items: Vec::new(),
            ends: Vec::new(),
        }
    }
}

impl<T> Lists<T> {
    fn clear(&mut self) {
        self.items.clear();
        self.ends.clear();
    }

    /// Adds an item to the list being built.
    fn add(&mut self, item: T) {
        self.items.push(item);
    }

    /// Ends the list being built: it becomes the next player's.
    fn close(&mut self) {
        self.ends.push(self.items.len());
    }

    fn get(&self, a: usize) -> &[T] {
        let start = if a == 0 { 0 } else { self.ends[a - 1] };
        &self.items[start..self.ends[a]]
    }
}

/// The unit directions of a ring of `k` candidates, computed once per `k` and thread.
fn ring(k: u32) -> std::sync::Arc<[Vec2]> {
    thread_local! {
        static RINGS: std::cell::RefCell<Vec<(u32, std::sync::Arc<[Vec2]>)>> =
            const { std::cell::RefCell::new(Vec::new()) };
    }
    let k = k.max(1);
    RINGS.with(|r| {
        if let Some((_, v)) = r.borrow().iter().find(|(kk, _)| *kk == k) {
            return v.clone();
        }
        let v: std::sync::Arc<[Vec2]> = (0..k)
            .map(|j| {
                let a = std::f64::consts::TAU * j as f64 / k as f64;
                Vec2::new(a.cos(), a.sin())
            })
            .collect();
        r.borrow_mut().push((k, v.clone()));
        v
    })
}

/// The allocations of a [`Game`], kept per thread for the next game (a control step builds
/// one game per robot).
#[derive(Default)]
struct GameBuffers {
    p: Vec<Vec2>,
    goals: Vec<Vec2>,
    curvatures: Vec<f64>,
    neighbours: Lists,
    obstacles_of: Lists,
    hard: Lists<Vec2>,
    soft_from: Lists,
}

thread_local! {
    static POOL: std::cell::RefCell<Vec<GameBuffers>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl Drop for Game<'_> {
    fn drop(&mut self) {
        let buffers = GameBuffers {
            p: std::mem::take(&mut self.p),
            goals: std::mem::take(&mut self.goals),
            curvatures: std::mem::take(&mut self.curvatures),
            neighbours: std::mem::take(&mut self.neighbours),
            obstacles_of: std::mem::take(&mut self.obstacles_of),
            hard: std::mem::take(&mut self.hard),
            soft_from: std::mem::take(&mut self.soft_from),
        };
        // A few games at most are alive at once on a thread.
        POOL.with(|pool| {
            let mut pool = pool.borrow_mut();
            if pool.len() < 4 {
                pool.push(buffers);
            }
        });
    }
}

/// Buffers of the best responses, reused across players and iterations.
#[derive(Default)]
struct Scratch {
    /// The constraint centres of the current player.
    constraints: Vec<Vec2>,
    /// Candidate strategies within the step disk and their costs.
    candidates: Vec<(Vec2, f64)>,
    /// Every player's gradient and preferred strategy in a round of Algorithm 1.
    preferred: Vec<(Vec2, Vec2)>,
    /// Every player's gradient at the first round.
    gradients: Vec<Vec2>,
    /// Robot i's cohesion targets at the final strategies.
    targets: Vec<Vec2>,
}

/// One player's best response.
struct Response {
    strategy: Vec2,
    fallback: Fallback,
    /// Constraints the gradient step broke.
    broken: u32,
    /// How many of the constraints left in [`Scratch::constraints`] are hard (see
    /// [`Game::constraints`]).
    hard: usize,
}

impl<'a> Game<'a> {
    fn new(params: &'a GameParams, obs: &'a Observation) -> Self {
        Self::build(params, obs, obs.goal, usize::MAX)
    }

    /// The game of `obs` with `goal` as the robot's goal, for robot i's own best response
    /// alone: only player 0's lists are built (the others' are empty).
    fn for_robot_alone(params: &'a GameParams, obs: &'a Observation, goal: Vec2) -> Self {
        Self::build(params, obs, goal, 1)
    }

    /// The game, with the lists of the first `listed` players.
    fn build(params: &'a GameParams, obs: &'a Observation, goal: Vec2, listed: usize) -> Self {
        let GameBuffers {
            mut p,
            mut goals,
            mut curvatures,
            mut neighbours,
            mut obstacles_of,
            mut hard,
            mut soft_from,
        } = POOL
            .with(|pool| pool.borrow_mut().pop())
            .unwrap_or_default();
        p.clear();
        goals.clear();
        curvatures.clear();
        neighbours.clear();
        obstacles_of.clear();
        hard.clear();
        soft_from.clear();
        p.push(obs.position);
        p.extend_from_slice(&obs.neighbours);
        // Which players and obstacles player a interacts with: those within the range of the
        // sensor robot i has, as i sees them.
        let s2 = obs.sensing_range * obs.sensing_range;
        let n = p.len();
        let reach = params.tau + params.alpha;
        let r2 = reach * reach;
        // A strategy stays within alpha of its player's position (up to rounding, hence the
        // second alpha), so only players this near can have strategies within reach of a's.
        let far = reach + 2.0 * params.alpha;
        let f2 = far * far;
        // One pass per player: its neighbours in the game (robot i plays against everything
        // it sensed), the hard constraints a strategy in its step disk could break (the
        // other players' positions, then its obstacle points), and the players whose
        // strategies may become soft constraints.
        for a in 0..n {
            if a >= listed {
                neighbours.close();
                obstacles_of.close();
                hard.close();
                soft_from.close();
                continue;
            }
            let pa = p[a];
            for (b, &pb) in p.iter().enumerate() {
                if b == a {
                    continue;
                }
                let d2 = (pb - pa).norm_squared();
                if a == 0 || d2 <= s2 {
                    neighbours.add(b);
                }
                if d2 < r2 {
                    hard.add(pb);
                }
                if d2 < f2 {
                    soft_from.add(b);
                }
            }
            for (k, &o) in obs.obstacles.iter().enumerate() {
                let d2 = (o - pa).norm_squared();
                if a == 0 || d2 <= s2 {
                    obstacles_of.add(k);
                    if d2 < r2 {
                        hard.add(o);
                    }
                }
            }
            neighbours.close();
            obstacles_of.close();
            hard.close();
            soft_from.close();
        }
        curvatures.extend((0..n).map(|a| {
            params.beta1 + params.beta2 * neighbours.get(a).len() as f64
                - params.beta3 * obstacles_of.get(a).len() as f64
        }));
        let ring = ring(params.candidate_directions);
        goals.extend((0..n).map(|a| {
            if a == 0 || obs.neighbour_goals.len() != n - 1 {
                // The robot itself, or a team goal (neighbour goals not given).
                return goal;
            }
            match params.neighbour_goals {
                NeighbourGoals::Own => goal,
                NeighbourGoals::Known => obs.neighbour_goals[a - 1],
                NeighbourGoals::Velocity => {
                    let v = obs
                        .neighbour_velocities
                        .get(a - 1)
                        .copied()
                        .unwrap_or_default();
                    p[a] + v * VELOCITY_GOAL_HORIZON
                }
            }
        }));
        Self {
            params,
            goals,
            p,
            obstacles: &obs.obstacles,
            neighbours,
            obstacles_of,
            hard,
            soft_from,
            curvatures,
            ring,
        }
    }

    /// Curvature h_a: J_a(p_a + d) = J_a(p_a) + grad . d + h_a |d|^2.
    fn curvature(&self, a: usize) -> f64 {
        self.curvatures[a]
    }

    /// Cohesion target z for player `a` with respect to neighbour strategy `xb`: the point
    /// at distance R from `xb` on the axis towards `p_a`.
    #[inline(always)]
    fn cohesion_target(&self, a: usize, b: usize, xb: Vec2) -> Vec2 {
        let u = self.p[a] - xb;
        let n = u.norm();
        let dir = if n > 1e-9 {
            u / n
        } else {
            let w = self.p[a] - self.p[b];
            let m = w.norm();
            if m > 1e-9 {
                w / m
            } else {
                // Coincident: any fixed direction keeps the cost finite.
                Vec2::new(1.0, 0.0)
            }
        };
        xb + dir * self.params.ideal_distance
    }

    /// Gradient of J_a at the point y, given all strategies x.
    #[inline(always)]
    fn gradient_at(&self, a: usize, y: Vec2, x: &[Vec2]) -> Vec2 {
        let targets = self.neighbours.get(a).iter();
        self.gradient_over(a, y, targets.map(|&b| self.cohesion_target(a, b, x[b])))
    }

    /// [`Game::gradient_at`] from player a's cohesion targets (see
    /// [`Game::cohesion_targets`]): the same value.
    fn gradient_with(&self, a: usize, y: Vec2, targets: &[Vec2]) -> Vec2 {
        self.gradient_over(a, y, targets.iter().copied())
    }

    /// The gradient of J_a at y with the cohesion targets `targets` (drawn only with
    /// cohesion).
    #[inline(always)]
    fn gradient_over(&self, a: usize, y: Vec2, targets: impl Iterator<Item = Vec2>) -> Vec2 {
        let pr = self.params;
        let mut g = (y - self.goals[a]) * (2.0 * pr.beta1);
        if pr.beta2 != 0.0 {
            for z in targets {
                g += (y - z) * (2.0 * pr.beta2);
            }
        }
        if pr.beta3 != 0.0 {
            for &k in self.obstacles_of.get(a) {
                g -= (y - self.obstacles[k]) * (2.0 * pr.beta3);
            }
        }
        g
    }

    /// Every player's gradient at its own position while every strategy is still that
    /// position (x = p, the first round of Algorithm 1), into `out`: bit for bit
    /// [`Game::gradient_at`]`(a, p_a, p)`, with each pair's cohesion direction computed once
    /// instead of once per side (the direction from p_a to p_b is minus the one from p_b to
    /// p_a, exactly in floating point, and so are its products).
    ///
    /// The terms are added in each player's own order (goal; cohesion over its neighbours,
    /// ascending; obstacles): player b's terms for its neighbours a < b are added while
    /// player a is visited, before b's own visit adds those for its neighbours above b. That
    /// needs every neighbour relation below to go both ways (c in N(a), c < a => a in N(c)),
    /// which `build` gives: N(0) holds every player, and for a, b > 0 both tests are the
    /// same distance test.
    fn gradients_at_start(&self, out: &mut Vec<Vec2>) {
        let pr = self.params;
        let n = self.p.len();
        out.clear();
        out.extend((0..n).map(|a| (self.p[a] - self.goals[a]) * (2.0 * pr.beta1)));
        if pr.beta2 != 0.0 {
            let w = 2.0 * pr.beta2;
            let r = pr.ideal_distance;
            for a in 0..n {
                let pa = self.p[a];
                for &b in self.neighbours.get(a) {
                    if b < a {
                        debug_assert!(self.neighbours.get(b).binary_search(&a).is_ok());
                        continue;
                    }
                    let pb = self.p[b];
                    let both = self.neighbours.get(b).binary_search(&a).is_ok();
                    let u = pa - pb;
                    let norm = u.norm();
                    if norm > 1e-9 {
                        let dir = u / norm;
                        out[a] += (pa - (pb + dir * r)) * w;
                        if both {
                            out[b] += (pb - (pa + (-dir) * r)) * w;
                        }
                    } else {
                        out[a] += (pa - self.cohesion_target(a, b, pb)) * w;
                        if both {
                            out[b] += (pb - self.cohesion_target(b, a, pa)) * w;
                        }
                    }
                }
            }
        }
        if pr.beta3 != 0.0 {
            for (a, g) in out.iter_mut().enumerate() {
                let pa = self.p[a];
                for &k in self.obstacles_of.get(a) {
                    *g -= (pa - self.obstacles[k]) * (2.0 * pr.beta3);
                }
            }
        }
    }

    /// Player a's cohesion targets for the strategies x, in the order of its neighbours,
    /// into `out` (for several gradients and costs of a at the same x).
    fn cohesion_targets(&self, a: usize, x: &[Vec2], out: &mut Vec<Vec2>) {
        out.clear();
        out.extend(
            self.neighbours
                .get(a)
                .iter()
                .map(|&b| self.cohesion_target(a, b, x[b])),
        );
    }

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
    fn best_response(&self, a: usize, x: &[Vec2], scratch: &mut Scratch) -> Response {
        let (grad, preferred) = self.preferred(a, x);
        self.respond(a, x, grad, preferred, scratch)
    }

    /// Player a's cost gradient at p_a and its preferred strategy (the step of its action
    /// rule, before any constraint), given the strategies x: the first half of
    /// [`Game::best_response`]. Apart so that a round of Algorithm 1 can compute every
    /// player's first (their chains of square roots and divisions overlap in the CPU).
    #[inline(always)]
    fn preferred(&self, a: usize, x: &[Vec2]) -> (Vec2, Vec2) {
        self.step_from(a, self.gradient_at(a, self.p[a], x))
    }

    /// Player a's preferred strategy from its cost gradient `grad` at p_a: (grad, p_a +
    /// the step of its action rule).
    #[inline(always)]
    fn step_from(&self, a: usize, grad: Vec2) -> (Vec2, Vec2) {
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
    fn respond(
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

    /// The goal, cohesion and obstacle terms of J_a(y), given all strategies x.
    fn cost_terms(&self, a: usize, y: Vec2, x: &[Vec2]) -> [f64; 3] {
        let targets = self.neighbours.get(a).iter();
        self.cost_terms_over(a, y, targets.map(|&b| self.cohesion_target(a, b, x[b])))
    }

    /// [`Game::cost_terms`] from player a's cohesion targets: the same values.
    fn cost_terms_with(&self, a: usize, y: Vec2, targets: &[Vec2]) -> [f64; 3] {
        self.cost_terms_over(a, y, targets.iter().copied())
    }

    /// The terms of J_a(y) with the cohesion targets `targets`.
    fn cost_terms_over(&self, a: usize, y: Vec2, targets: impl Iterator<Item = Vec2>) -> [f64; 3] {
        let pr = self.params;
        let goal = pr.beta1 * (y - self.goals[a]).norm_squared();
        let cohesion: f64 = targets.map(|z| pr.beta2 * (y - z).norm_squared()).sum();
        let obstacle: f64 = self
            .obstacles_of
            .get(a)
            .iter()
            .map(|&k| -pr.beta3 * (y - self.obstacles[k]).norm_squared())
            .sum();
        [goal, cohesion, obstacle]
    }

    /// J_a(y) straight from Eq. (cost), given all strategies x.
    fn cost_at(&self, a: usize, y: Vec2, x: &[Vec2]) -> f64 {
        let [goal, cohesion, obstacle] = self.cost_terms(a, y, x);
        goal + cohesion + obstacle
    }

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
    fn gap(&self, a: usize, x: &[Vec2], scratch: &mut Scratch) -> (f64, f64) {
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

/// How far y lies inside the nearest of the tau-disks centred at `qs`: tau minus the
/// nearest distance (one square root), at least 0.
fn depth_inside(tau: f64, y: Vec2, qs: &[Vec2]) -> f64 {
    let nearest = qs
        .iter()
        .map(|q| (y - q).norm_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt();
    (tau - nearest).max(0.0)
}

/// The points where the circles (c1, r1) and (c2, r2) cross (none, or two, possibly equal).
fn circle_intersections(c1: Vec2, r1: f64, c2: Vec2, r2: f64) -> impl Iterator<Item = Vec2> {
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

/// Runs Algorithm 1 for the robot whose observation is `obs`: returns its strategy x_i and
/// the game's diagnostics. With `trace`, the Nash gap after every iteration is kept.
pub fn solve(params: &GameParams, obs: &Observation, trace: bool) -> (Vec2, GameDiagnostics) {
    solve_keeping(params, obs, trace, true, true)
}

/// [`solve`], the estimated neighbour strategies kept in the diagnostics only with
/// `estimates`, the Nash gap measured only with `measure_gap`.
fn solve_keeping(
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

/// Robot i's cost J_i(y, x_-i) of Eq. (cost) in the game built from `obs`, with the
/// neighbours' strategies `neighbour_strategies` (one per sensed neighbour, in order).
pub fn own_cost(
    params: &GameParams,
    obs: &Observation,
    y: Vec2,
    neighbour_strategies: &[Vec2],
) -> f64 {
    let game = Game::new(params, obs);
    let x = strategies(obs, neighbour_strategies);
    game.cost_at(0, y, &x)
}

/// The analytic gradient of [`own_cost`] with respect to y.
pub fn own_gradient(
    params: &GameParams,
    obs: &Observation,
    y: Vec2,
    neighbour_strategies: &[Vec2],
) -> Vec2 {
    let game = Game::new(params, obs);
    let x = strategies(obs, neighbour_strategies);
    game.gradient_at(0, y, &x)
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

fn strategies(obs: &Observation, neighbour_strategies: &[Vec2]) -> Vec<Vec2> {
    assert_eq!(neighbour_strategies.len(), obs.neighbours.len());
    let mut x = vec![obs.position];
    x.extend_from_slice(neighbour_strategies);
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;

    #[test]
    fn closed_form_cost_matches_gradient_model() {
        // J(p + d) - J(p) = grad . d + h |d|^2 exactly, for a concrete game.
        let params = GameParams::default();
        let obs = Observation {
            position: v2(0.0, 0.0),
            neighbours: vec![v2(1.0, 0.2), v2(-0.5, 1.1)],
            obstacles: vec![v2(2.0, -1.0)],
            goal: v2(10.0, 3.0),
            ..Default::default()
        };
        let g = Game::new(&params, &obs);
        let x = g.p.clone();
        let grad = g.gradient_at(0, g.p[0], &x);
        let grad2 = g.gradient_at(0, g.p[0] + v2(0.3, -0.2), &x);
        // Gradient is affine with slope 2h.
        let h = g.curvature(0);
        assert!((grad2 - grad - v2(0.3, -0.2) * (2.0 * h)).norm() < 1e-9);
    }

    // The best response as first written (before the candidate filters and the precomputed
    // constraint lists): the optimised one must choose exactly the same strategy.
    struct RefPick {
        best: Option<(Vec2, f64, f64)>,
        least_bad: (Vec2, f64, f64),
    }

    impl RefPick {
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

    fn reference_constraints(g: &Game, a: usize, x: &[Vec2], out: &mut Vec<Vec2>) -> usize {
        out.clear();
        let pa = g.p[a];
        let reach = g.params.tau + g.params.alpha;
        let r2 = reach * reach;
        let near = |q: &Vec2| (q - pa).norm_squared() < r2;
        out.extend(
            (0..g.p.len())
                .filter(|&b| b != a)
                .map(|b| g.p[b])
                .filter(near),
        );
        out.extend(
            g.obstacles_of
                .get(a)
                .iter()
                .map(|&k| g.obstacles[k])
                .filter(near),
        );
        let hard = out.len();
        if g.params.predictive_constraints {
            out.extend(
                (0..g.p.len())
                    .filter(|&b| b != a && x[b] != g.p[b])
                    .map(|b| x[b])
                    .filter(near),
            );
        }
        hard
    }

    fn reference_best_response(g: &Game, a: usize, x: &[Vec2]) -> Vec2 {
        let scratch = &mut Vec::new();
        let pr = g.params;
        let pa = g.p[a];
        let grad = g.gradient_at(a, pa, x);
        let h = g.curvature(a);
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
        let preferred = pa + step;
        let hard = reference_constraints(g, a, x, scratch);
        let qs: &[Vec2] = scratch;
        let tau = pr.tau;
        // How far inside the nearest of the tau-disks `qs` y is.
        let violation = |y: Vec2| {
            // tau minus the nearest distance of each kind (one square root each).
            let nearest = |qs: &[Vec2]| {
                qs.iter()
                    .map(|q| (y - q).norm_squared())
                    .fold(f64::INFINITY, f64::min)
                    .sqrt()
            };
            (
                (tau - nearest(&qs[..hard])).max(0.0),
                (tau - nearest(&qs[hard..])).max(0.0),
            )
        };
        let broken = qs
            .iter()
            .filter(|q| (preferred - *q).norm_squared() < (tau - SLACK) * (tau - SLACK))
            .count() as u32;
        if broken == 0 {
            return preferred;
        }
        let cost = |y: Vec2| {
            let d = y - pa;
            grad.dot(&d) + h * d.norm_squared()
        };
        let on_circle = pr.action == ActionRule::Unit;
        // Lexicographic choice: meet the hard constraints; then the soft ones, or break
        // them least; then least cost. Without any strategy meeting the hard constraints,
        // break them least.
        let mut pick = RefPick {
            best: None,
            least_bad: (pa, f64::INFINITY, f64::INFINITY),
        };
        let consider = |pick: &mut RefPick, y: Vec2| {
            if !crate::geom::finite(y) || (y - pa).norm() > pr.alpha * (1.0 + 1e-9) {
                return;
            }
            let c = cost(y);
            // A candidate that cannot beat a fully feasible best needs no constraint check.
            if pick.best.is_some_and(|(_, bv, bc)| bv == 0.0 && c >= bc) {
                return;
            }
            let (vh, vs) = violation(y);
            pick.offer(y, vh, vs, c);
        };
        // Exact boundary candidates.
        let optimum = if h > 0.0 && !on_circle {
            pa - grad / (2.0 * h)
        } else {
            preferred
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
                consider(&mut pick, q + dir * tau);
                for q2 in &qs[k + 1..] {
                    for y in circle_intersections(*q, tau, *q2, tau) {
                        consider(&mut pick, y);
                    }
                }
            }
            for y in circle_intersections(pa, pr.alpha, *q, tau) {
                consider(&mut pick, y);
            }
        }
        consider(&mut pick, pa);
        // For a convex cost the candidates above hold the exact optimum of the strategy set
        // with every constraint met; otherwise also try a ring of directions at full and
        // half step.
        let exact = h > 0.0 && !on_circle && pick.best.is_some_and(|(_, bv, _)| bv == 0.0);
        if !exact {
            let u = if gn > 1e-12 { -grad / gn } else { Vec2::x() };
            let lengths: &[f64] = if on_circle { &[1.0] } else { &[1.0, 0.5] };
            for &f in lengths {
                for r in g.ring.iter() {
                    let dir = Vec2::new(u.x * r.x - u.y * r.y, u.x * r.y + u.y * r.x);
                    consider(&mut pick, pa + dir * (pr.alpha * f));
                }
            }
        }
        let best = pick.best;
        let least_bad = pick.least_bad;
        match best {
            Some((y, _, _)) => y,
            None => least_bad.0,
        }
    }

    #[test]
    fn best_response_matches_the_reference_exactly() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut scratch = Scratch::default();
        let mut checked = 0;
        let mut constrained = 0;
        for trial in 0..4000 {
            let params = GameParams {
                action: if trial % 5 == 4 {
                    ActionRule::Unit
                } else {
                    ActionRule::Clamped
                },
                predictive_constraints: trial % 7 != 6,
                beta3: if trial % 11 == 10 { 3.0 } else { 0.1 },
                ..GameParams::default()
            };
            // Crowded games, so that constraints bind: players and obstacle points within
            // about a metre of each other.
            let mut pt = |s: f64| v2(rng.random_range(-s..s), rng.random_range(-s..s));
            let players = 1 + (trial % 6);
            let obs = Observation {
                position: v2(0.0, 0.0),
                neighbours: (0..players).map(|_| pt(1.0)).collect(),
                obstacles: (0..trial % 4).map(|_| pt(1.0)).collect(),
                goal: pt(10.0),
                ..Default::default()
            };
            let game = Game::new(&params, &obs);
            // Strategies: the positions, or positions moved by up to a step.
            let x: Vec<Vec2> = game
                .p
                .iter()
                .map(|p| {
                    if trial % 3 == 0 {
                        *p
                    } else {
                        p + pt(params.alpha)
                    }
                })
                .collect();
            for a in 0..game.p.len() {
                let fast = game.best_response(a, &x, &mut scratch);
                let reference = reference_best_response(&game, a, &x);
                assert_eq!(
                    (fast.strategy.x.to_bits(), fast.strategy.y.to_bits()),
                    (reference.x.to_bits(), reference.y.to_bits()),
                    "trial {trial}, player {a}: {fast:?} vs {reference:?}",
                    fast = fast.strategy
                );
                checked += 1;
                constrained += (fast.broken > 0) as u32;
            }
        }
        // The trials exercise the constrained branch, not only free gradient steps.
        assert!(
            constrained > checked / 4,
            "{constrained} of {checked} constrained"
        );
    }

    /// The first round's gradients, computed pairwise, and the targets-based gradient and
    /// costs of the last round equal the plain per-player ones bit for bit, on games with
    /// players out of each other's range, coincident players and no cohesion.
    #[test]
    fn shared_gradients_equal_the_plain_ones_exactly() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let bits = |v: Vec2| (v.x.to_bits(), v.y.to_bits());
        let mut gradients = Vec::new();
        let mut targets = Vec::new();
        let mut compared = 0;
        for trial in 0..2000 {
            let params = GameParams {
                beta2: if trial % 9 == 8 { 0.0 } else { 1.0 },
                ..GameParams::default()
            };
            let spread = if trial % 2 == 0 { 1.5 } else { 4.0 };
            let mut pt = |s: f64| v2(rng.random_range(-s..s), rng.random_range(-s..s));
            let mut neighbours: Vec<Vec2> = (0..1 + trial % 12).map(|_| pt(spread)).collect();
            if trial % 13 == 12 {
                // Two players at one point: the degenerate direction.
                let first = neighbours[0];
                neighbours.push(first);
            }
            let obs = Observation {
                position: v2(0.0, 0.0),
                neighbours,
                obstacles: (0..trial % 3).map(|_| pt(spread)).collect(),
                goal: pt(10.0),
                ..Default::default()
            };
            let game = Game::new(&params, &obs);
            game.gradients_at_start(&mut gradients);
            for (a, got) in gradients.iter().enumerate() {
                let plain = game.gradient_at(a, game.p[a], &game.p);
                assert_eq!(bits(*got), bits(plain), "trial {trial}, player {a}");
                compared += 1;
            }
            let x: Vec<Vec2> = game.p.iter().map(|p| p + pt(params.alpha)).collect();
            game.cohesion_targets(0, &x, &mut targets);
            for y in [game.p[0], x[0]] {
                assert_eq!(
                    bits(game.gradient_with(0, y, &targets)),
                    bits(game.gradient_at(0, y, &x)),
                    "trial {trial}"
                );
                let (with, plain) = (
                    game.cost_terms_with(0, y, &targets),
                    game.cost_terms(0, y, &x),
                );
                assert_eq!(
                    with.map(f64::to_bits),
                    plain.map(f64::to_bits),
                    "trial {trial}"
                );
            }
        }
        assert!(compared > 10_000, "{compared} gradients compared");
    }
}
