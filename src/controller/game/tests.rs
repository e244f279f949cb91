use super::model::Game;
use super::respond::{SLACK, Scratch, circle_intersections};
use super::*;
use crate::geom::{Vec2, v2};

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

#[test]
fn a_group_of_obstacle_parts_is_weighed_once_at_its_nearest_point() {
    // A wall sensed as five parts of one group, beyond the reach of any strategy (tau +
    // alpha), and a post on its own: the game weighs the wall once, at its nearest part,
    // so it plays as with the nearest part and the post alone.
    let params = GameParams::default();
    let wall: Vec<Vec2> = (0..5).map(|k| v2(1.5 + 0.2 * k as f64, 1.2)).collect();
    let grouped = Observation {
        position: v2(0.0, 0.0),
        neighbours: vec![v2(-1.0, 0.3)],
        obstacles: [wall.clone(), vec![v2(0.5, -1.6)]].concat(),
        obstacle_groups: vec![4, 4, 4, 4, 4, 9],
        goal: v2(10.0, 0.0),
        ..Default::default()
    };
    let nearest = Observation {
        obstacles: vec![wall[0], v2(0.5, -1.6)],
        obstacle_groups: Vec::new(),
        ..grouped.clone()
    };
    let ungrouped = Observation {
        obstacle_groups: Vec::new(),
        ..grouped.clone()
    };
    let g = Game::new(&params, &grouped);
    let counted: Vec<Vec2> = g
        .obstacles_of
        .get(0)
        .iter()
        .map(|&k| g.obstacles[k])
        .collect();
    assert_eq!(counted, [wall[0], v2(0.5, -1.6)]);
    assert_eq!(
        g.curvature(0),
        params.beta1 + params.beta2 - 2.0 * params.beta3
    );
    let decide = |obs: &Observation| {
        let c = GameController::new(params.clone(), 0.1, 1.0);
        use rand::SeedableRng;
        c.decide(obs, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
            .velocity
    };
    assert_eq!(decide(&grouped), decide(&nearest));
    // Each part weighed on its own pulls the strategy elsewhere.
    assert_ne!(decide(&grouped), decide(&ungrouped));
    assert_eq!(Game::new(&params, &ungrouped).obstacles_of.get(0).len(), 6);
}

#[test]
fn without_diagnostics_the_decision_is_the_same_and_carries_no_report() {
    // diagnose_every(0) (the bench's full step, the Python environments) leaves out the
    // report, one allocation per robot and step; the decision itself does not change.
    use rand::SeedableRng;
    let obs = Observation {
        position: v2(0.0, 0.0),
        velocity: v2(0.3, 0.0),
        neighbours: vec![v2(1.2, 0.4), v2(-0.8, 1.1)],
        neighbour_velocities: vec![v2(0.0, 0.0), v2(0.1, -0.2)],
        obstacles: vec![v2(0.9, -0.7)],
        goal: v2(10.0, 2.0),
        ..Default::default()
    };
    let shipped = GameController::new(GameParams::default(), 0.1, 1.0);
    let mut quiet = shipped.clone();
    quiet.diagnose_every(0);
    let decide =
        |c: &GameController| c.decide(&obs, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
    let (loud, silent) = (decide(&shipped), decide(&quiet));
    let g = loud
        .diagnostics::<GameDiagnostics>()
        .expect("a report by default");
    assert_eq!(g.estimates.len(), 2);
    assert!(g.nash_gap.is_some());
    assert!(silent.report.is_none());
    assert_eq!(loud.velocity, silent.velocity);
    assert_eq!(loud.strategy, silent.strategy);
    // Any diagnostic asked for brings the report back.
    let mut gap_only = quiet.clone();
    gap_only.measure_gap = true;
    assert!(decide(&gap_only).diagnostics::<GameDiagnostics>().is_some());
}
