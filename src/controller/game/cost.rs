//! The cost J_a of Eq. (cost): its curvature, cohesion targets, gradient and terms.

use super::super::Observation;
use super::model::Game;
use super::params::GameParams;
use crate::geom::Vec2;

impl Game<'_> {
    /// Curvature h_a: J_a(p_a + d) = J_a(p_a) + grad . d + h_a |d|^2.
    pub(super) fn curvature(&self, a: usize) -> f64 {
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
    pub(super) fn gradient_at(&self, a: usize, y: Vec2, x: &[Vec2]) -> Vec2 {
        let targets = self.neighbours.get(a).iter();
        self.gradient_over(a, y, targets.map(|&b| self.cohesion_target(a, b, x[b])))
    }

    /// [`Game::gradient_at`] from player a's cohesion targets (see
    /// [`Game::cohesion_targets`]): the same value.
    pub(super) fn gradient_with(&self, a: usize, y: Vec2, targets: &[Vec2]) -> Vec2 {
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
    pub(super) fn gradients_at_start(&self, out: &mut Vec<Vec2>) {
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
    pub(super) fn cohesion_targets(&self, a: usize, x: &[Vec2], out: &mut Vec<Vec2>) {
        out.clear();
        out.extend(
            self.neighbours
                .get(a)
                .iter()
                .map(|&b| self.cohesion_target(a, b, x[b])),
        );
    }

    /// The goal, cohesion and obstacle terms of J_a(y), given all strategies x.
    pub(super) fn cost_terms(&self, a: usize, y: Vec2, x: &[Vec2]) -> [f64; 3] {
        let targets = self.neighbours.get(a).iter();
        self.cost_terms_over(a, y, targets.map(|&b| self.cohesion_target(a, b, x[b])))
    }

    /// [`Game::cost_terms`] from player a's cohesion targets: the same values.
    pub(super) fn cost_terms_with(&self, a: usize, y: Vec2, targets: &[Vec2]) -> [f64; 3] {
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

fn strategies(obs: &Observation, neighbour_strategies: &[Vec2]) -> Vec<Vec2> {
    assert_eq!(neighbour_strategies.len(), obs.neighbours.len());
    let mut x = vec![obs.position];
    x.extend_from_slice(neighbour_strategies);
    x
}
