//! The game controller without physics: gradient, equilibria, constraints, degenerate input.

use gamenav::controller::game::{self, Fallback, GameController, GameDiagnostics, GameParams};
use gamenav::controller::{Controller, Observation};
use gamenav::geom::{Vec2, v2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_observation(rng: &mut ChaCha8Rng, neighbours: usize, obstacles: usize) -> Observation {
    let mut pt = |s: f64| v2(rng.random_range(-s..s), rng.random_range(-s..s));
    Observation {
        sensing_range: 10.0,
        position: pt(1.0),
        neighbours: (0..neighbours).map(|_| pt(3.0)).collect(),
        obstacles: (0..obstacles).map(|_| pt(3.0)).collect(),
        goal: pt(20.0),
        ..Default::default()
    }
}

#[test]
fn analytic_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let params = GameParams::default();
    for _ in 0..200 {
        let n = rng.random_range(0..6);
        let m = rng.random_range(0..4);
        let obs = random_observation(&mut rng, n, m);
        let xs: Vec<Vec2> = obs
            .neighbours
            .iter()
            .map(|p| p + v2(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)))
            .collect();
        let y = obs.position + v2(rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2));
        let g = game::own_gradient(&params, &obs, y, &xs);
        let h = 1e-5;
        let fd = v2(
            (game::own_cost(&params, &obs, y + v2(h, 0.0), &xs)
                - game::own_cost(&params, &obs, y - v2(h, 0.0), &xs))
                / (2.0 * h),
            (game::own_cost(&params, &obs, y + v2(0.0, h), &xs)
                - game::own_cost(&params, &obs, y - v2(0.0, h), &xs))
                / (2.0 * h),
        );
        let err = (g - fd).norm() / g.norm().max(1.0);
        assert!(err < 1e-6, "gradient {g:?} vs finite differences {fd:?}");
    }
}

#[test]
fn lone_robot_without_cohesion_or_obstacle_terms_heads_straight_to_the_goal() {
    let params = GameParams {
        beta2: 0.0,
        beta3: 0.0,
        ..GameParams::default()
    };
    let c = GameController::new(params, 0.1, 1.0);
    for goal in [v2(10.0, 0.0), v2(-3.0, 7.0), v2(0.05, -0.02)] {
        let obs = Observation {
            position: v2(0.0, 0.0),
            goal,
            ..Default::default()
        };
        let d = c.decide(&obs, &mut ChaCha8Rng::seed_from_u64(0));
        let dir = goal / goal.norm();
        let v = d.velocity;
        assert!(
            (v / v.norm() - dir).norm() < 1e-9,
            "velocity {v:?} not towards {goal:?}"
        );
        // Full speed when far, exactly onto the goal when within one step.
        let expected = (goal.norm() / 0.1).min(1.0);
        assert!(
            (v.norm() - expected).abs() < 1e-9,
            "speed {} vs {expected}",
            v.norm()
        );
        assert!(d.diagnostics::<GameDiagnostics>().unwrap().converged);
    }
}

/// Sensing range of the kinematic tests' robots, m.
const SENSING: f64 = 4.0;

/// Moves every robot to its chosen strategy, without physics.
fn kinematic_steps(params: &GameParams, positions: &mut [Vec2], goal: Vec2, steps: usize) {
    for _ in 0..steps {
        let next: Vec<Vec2> = (0..positions.len())
            .map(|i| {
                let obs = Observation {
                    position: positions[i],
                    neighbours: positions
                        .iter()
                        .enumerate()
                        .filter(|&(j, q)| j != i && (q - positions[i]).norm() <= SENSING)
                        .map(|(_, q)| *q)
                        .collect(),
                    obstacles: vec![],
                    goal,
                    sensing_range: SENSING,
                    ..Default::default()
                };
                game::solve(params, &obs, false).0
            })
            .collect();
        positions.copy_from_slice(&next);
    }
}

#[test]
fn two_robots_settle_at_the_ideal_distance() {
    // Without the goal term, cohesion alone must bring two robots to distance R, from
    // closer and from farther.
    let params = GameParams {
        beta1: 0.0,
        beta3: 0.0,
        ..GameParams::default()
    };
    for start in [0.7, 1.0, 2.5, 3.4] {
        let mut p = vec![v2(0.0, 0.0), v2(start, 0.3 * start)];
        kinematic_steps(&params, &mut p, v2(0.0, 0.0), 300);
        let d = (p[0] - p[1]).norm();
        assert!(
            (d - params.ideal_distance).abs() < 1e-3,
            "from {start} m the robots settled at {d} m, not R = {}",
            params.ideal_distance
        );
    }
}

#[test]
fn nash_residual_falls_over_the_inner_iterations() {
    // A game near its equilibrium (no step saturates), so the residual measures only how
    // far the players' strategies are from mutual best responses.
    let params = GameParams {
        alpha: 2.0,
        beta3: 0.0,
        tolerance: 1e-12,
        max_iterations: 60,
        ..GameParams::default()
    };
    let obs = Observation {
        position: v2(0.0, 0.0),
        neighbours: vec![v2(1.4, 0.1), v2(-0.2, 1.45), v2(1.1, 1.2)],
        obstacles: vec![],
        goal: v2(0.5, 0.6),
        ..Default::default()
    };
    let (_, d) = game::solve(&params, &obs, true);
    let t = &d.residual_trace;
    assert!(t.len() >= 3, "trace {t:?}");
    assert!(
        t.last().unwrap() < &(0.01 * t[0]),
        "residual did not fall: {t:?}"
    );
    for w in t.windows(2) {
        assert!(w[1] <= w[0] * 1.0001 + 1e-12, "residual rose: {t:?}");
    }
    // The reported residual is taken after robot i adopts its best response to the
    // converged estimates.
    assert!(
        d.nash_residual < 0.01 * t[0],
        "{} vs {t:?}",
        d.nash_residual
    );
}

#[test]
fn chosen_strategy_keeps_tau_from_sensed_neighbours_and_obstacles() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let params = GameParams::default();
    let mut constrained = 0;
    for _ in 0..2000 {
        // Crowded games whose own position is feasible.
        let (n, m) = (rng.random_range(1..8), rng.random_range(0..5));
        let mut obs = random_observation(&mut rng, n, m);
        obs.neighbours
            .iter_mut()
            .chain(obs.obstacles.iter_mut())
            .for_each(|q| *q *= 0.4);
        let feasible_start = obs
            .neighbours
            .iter()
            .chain(&obs.obstacles)
            .all(|q| (q - obs.position).norm() >= params.tau);
        if !feasible_start {
            continue;
        }
        let (x, d) = game::solve(&params, &obs, false);
        assert_ne!(d.fallback, Fallback::Escape, "staying put was feasible");
        for q in obs.neighbours.iter().chain(&obs.obstacles) {
            assert!(
                (x - q).norm() >= params.tau - 1e-9,
                "strategy {x:?} within tau of {q:?}"
            );
        }
        assert!((x - obs.position).norm() <= params.alpha + 1e-9);
        constrained += (d.fallback == Fallback::Ring) as u32;
    }
    assert!(
        constrained > 50,
        "the constraints were rarely exercised ({constrained})"
    );
}

#[test]
fn escape_moves_away_from_a_robot_already_too_close() {
    let params = GameParams::default();
    let obs = Observation {
        position: v2(0.0, 0.0),
        neighbours: vec![v2(0.3, 0.0)],
        obstacles: vec![],
        goal: v2(10.0, 0.0),
        ..Default::default()
    };
    let (x, d) = game::solve(&params, &obs, false);
    assert_eq!(d.fallback, Fallback::Escape);
    assert!(
        (x - obs.neighbours[0]).norm() > 0.3,
        "did not back off: {x:?}"
    );
}

#[test]
fn degenerate_games_stay_finite() {
    let c = GameController::new(GameParams::default(), 0.1, 1.0);
    let cases = [
        // Coincident robots.
        Observation {
            position: v2(1.0, 1.0),
            neighbours: vec![v2(1.0, 1.0), v2(1.0, 1.0)],
            obstacles: vec![],
            goal: v2(5.0, 0.0),
            ..Default::default()
        },
        // Exactly on the goal.
        Observation {
            position: v2(2.0, 3.0),
            neighbours: vec![],
            obstacles: vec![],
            goal: v2(2.0, 3.0),
            ..Default::default()
        },
        // No neighbours, no obstacles.
        Observation {
            position: v2(0.0, 0.0),
            goal: v2(-4.0, 0.0),
            ..Default::default()
        },
        // On an obstacle point, and the goal on it too.
        Observation {
            position: v2(0.0, 0.0),
            neighbours: vec![],
            obstacles: vec![v2(0.0, 0.0)],
            goal: v2(0.0, 0.0),
            ..Default::default()
        },
    ];
    for obs in &cases {
        let d = c.decide(obs, &mut ChaCha8Rng::seed_from_u64(0));
        assert!(
            d.velocity.x.is_finite() && d.velocity.y.is_finite(),
            "{obs:?}: {d:?}"
        );
        let x = d.strategy.expect("the game chooses a strategy");
        assert!(x.x.is_finite() && x.y.is_finite());
        let g = d
            .diagnostics::<GameDiagnostics>()
            .expect("the game's diagnostics");
        assert!(g.nash_residual.is_finite());
        assert!(d.velocity.norm() <= 1.0 + 1e-12);
    }
}

/// ORCA with two robots head-on, each heading for the other's start (kinematic: the
/// velocity targets are integrated exactly): both arrive and they never come closer than
/// the game's collision distance minus what one control step of f32 rounding allows.
#[test]
fn orca_head_on_both_arrive_without_contact() {
    use gamenav::controller::orca::{Orca, OrcaParams};
    let params = GameParams::default();
    let orca = Orca::new(OrcaParams::for_tau(params.tau), 0.1, 1.0);
    let mut p = [v2(-5.0, 0.0), v2(5.0, 0.0)];
    let mut v = [Vec2::zeros(); 2];
    let goals = [v2(5.0, 0.0), v2(-5.0, 0.0)];
    let mut closest = f64::INFINITY;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for _ in 0..300 {
        let d: Vec<_> = (0..2)
            .map(|i| {
                let j = 1 - i;
                let obs = Observation {
                    position: p[i],
                    velocity: v[i],
                    neighbours: vec![p[j]],
                    neighbour_velocities: vec![v[j]],
                    goal: goals[i],
                    ..Default::default()
                };
                orca.decide(&obs, &mut rng)
            })
            .collect();
        for i in 0..2 {
            assert!(d[i].velocity.norm() <= 1.0 + 1e-9, "speed limit");
            v[i] = d[i].velocity;
            p[i] += v[i] * 0.1;
        }
        closest = closest.min((p[0] - p[1]).norm());
    }
    for i in 0..2 {
        assert!((p[i] - goals[i]).norm() < 0.05, "robot {i} at {:?}", p[i]);
    }
    assert!(closest >= params.tau - 0.01, "closest approach {closest}");
    // Head-on, they must have swerved: the straight line would have met at 0.
    assert!(closest < 2.0, "they never met: {closest}");
}

/// ORCA keeps the obstacle's polygon at its margin, and sensor noise moves its answer.
#[test]
fn orca_goes_around_an_obstacle_and_hears_the_noise() {
    use gamenav::controller::orca::{Orca, OrcaParams};
    use gamenav::geom::Shape;
    let params = GameParams::default();
    let orca = Orca::new(OrcaParams::for_tau(params.tau), 0.1, 1.0);
    let rock = Shape::Disk {
        center: v2(0.0, 0.0),
        radius: 0.5,
    };
    let mut p = v2(-4.0, 0.05);
    let mut v = Vec2::zeros();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut closest = f64::INFINITY;
    for _ in 0..200 {
        let obs = Observation {
            position: p,
            velocity: v,
            obstacles: vec![rock.nearest_boundary_point(p)],
            obstacle_shapes: vec![rock.clone()],
            goal: v2(4.0, 0.0),
            ..Default::default()
        };
        v = orca.decide(&obs, &mut rng).velocity;
        p += v * 0.1;
        closest = closest.min(rock.signed_distance(p));
    }
    assert!((p - v2(4.0, 0.0)).norm() < 0.05, "at {p:?}");
    assert!(
        closest > 0.25,
        "came within {closest} m of the obstacle's surface"
    );
    let obs = Observation {
        position: v2(-1.0, 0.0),
        velocity: v2(1.0, 0.0),
        neighbours: vec![v2(0.0, 0.1)],
        neighbour_velocities: vec![v2(-1.0, 0.0)],
        goal: v2(4.0, 0.0),
        ..Default::default()
    };
    let clean = orca.decide(&obs, &mut rng).velocity;
    let mut noisy_obs = obs.clone();
    gamenav::sensing::add_noise(&mut noisy_obs, 0.1, &mut ChaCha8Rng::seed_from_u64(4));
    assert_ne!(noisy_obs.neighbour_velocities, obs.neighbour_velocities);
    let noisy = orca.decide(&noisy_obs, &mut rng).velocity;
    assert!((noisy - clean).norm() > 1e-6, "noise changed nothing");
}
