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
fn nash_gap_falls_over_the_inner_iterations() {
    // A game near its equilibrium (no step saturates), solved to a tight tolerance.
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
    let (own, d) = game::solve(&params, &obs, true);
    let t = &d.gap_trace;
    assert!(t.len() >= 3, "trace {t:?}");
    assert!(
        t[0] > 1e-3,
        "the first iterate is far from the equilibrium: {t:?}"
    );
    assert!(
        *t.last().unwrap() < 1e-9 * t[0],
        "the gap did not fall: {t:?}"
    );
    // The reported gap, at the final strategies (robot i's best response to the
    // converged estimates), is the one `nash_gap` computes there, and at solver precision.
    let mut x = vec![own];
    x.extend_from_slice(&d.estimates);
    let gaps = game::nash_gap(&params, &obs, &x);
    assert_eq!(gaps[0].gap, 0.0, "robot i plays its best response");
    let max = gaps.iter().map(|g| g.gap).fold(0.0, f64::max);
    assert_eq!(d.nash_gap, Some(max));
    assert!(max < 1e-12, "{max}");
    assert!(gaps.iter().all(|g| g.outside < 1e-9) && d.infeasible_players == 0);
}

/// Two robots 1.3 m apart on the x axis, the team goal midway: J_a(y) = b1 |y|^2 +
/// b2 |y - z_a|^2 with z_a = x_b + R (p_a - x_b) / |p_a - x_b|. By symmetry x_b = -x_a,
/// and the mutual best responses solve x = b2 (-x - R) / (b1 + b2) for robot 0 (on the
/// left): x = -b2 R / (b1 + 2 b2) = -0.6 m, within a step of p_0 = -0.65 m and clear of
/// every constraint. There the gap is 0; moving robot 1's strategy 5 cm off lets robot 1
/// gain h |5 cm|^2 (h = b1 + b2) and robot 0 gain what its moved best response saves.
#[test]
fn nash_gap_is_zero_at_an_equilibrium_and_what_a_player_can_gain_elsewhere() {
    let params = GameParams::default();
    let (b1, b2, r) = (params.beta1, params.beta2, params.ideal_distance);
    let obs = Observation {
        position: v2(-0.65, 0.0),
        neighbours: vec![v2(0.65, 0.0)],
        goal: v2(0.0, 0.0),
        ..Default::default()
    };
    let e = -b2 * r / (b1 + 2.0 * b2);
    assert!((e + 0.6).abs() < 1e-12);
    let at = game::nash_gap(&params, &obs, &[v2(e, 0.0), v2(-e, 0.0)]);
    for g in &at {
        assert!(g.gap < 1e-12 && g.outside == 0.0, "{at:?}");
    }
    // Robot 1's strategy at 0.55 m instead of 0.6 m.
    let off = game::nash_gap(&params, &obs, &[v2(e, 0.0), v2(0.55, 0.0)]);
    let h = b1 + b2;
    assert!((off[1].gap - h * 0.05 * 0.05).abs() < 1e-12, "{off:?}");
    // Robot 0's best response to 0.55 m: z = 0.55 - R, y* = b2 z / (b1 + b2).
    let y = b2 * (0.55 - r) / (b1 + b2);
    assert!(
        (off[0].gap - h * (y - e) * (y - e)).abs() < 1e-12,
        "{off:?}"
    );
    assert!(off.iter().all(|g| g.outside == 0.0));
    // A strategy beyond a step of its robot is no strategy of the game.
    let far = game::nash_gap(&params, &obs, &[v2(e, 0.0), v2(0.3, 0.0)]);
    assert!(
        (far[1].outside - (0.35 - params.alpha)).abs() < 1e-12,
        "{far:?}"
    );
    // The solver finds the same equilibrium: robot 0 plays it and estimates it for
    // robot 1, at a gap within its tolerance.
    let (own, d) = game::solve(&params, &obs, false);
    assert!((own - v2(e, 0.0)).norm() < 1e-3, "{own:?}");
    assert!(
        (d.estimates[0] - v2(-e, 0.0)).norm() < 1e-2,
        "{:?}",
        d.estimates
    );
    assert!(d.nash_gap.is_some_and(|g| g < 1e-4), "{d:?}");
}

/// On crowded random games the reported gap is `nash_gap` at the final strategies, never
/// negative, and small where the game converged.
#[test]
fn reported_nash_gap_is_the_gap_at_the_final_strategies() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let params = GameParams::default();
    let (mut converged, mut small) = (0, 0);
    for _ in 0..500 {
        let (n, m) = (rng.random_range(1..8), rng.random_range(0..4));
        let obs = random_observation(&mut rng, n, m);
        let (own, d) = game::solve(&params, &obs, false);
        let mut x = vec![own];
        x.extend_from_slice(&d.estimates);
        let gaps = game::nash_gap(&params, &obs, &x);
        assert_eq!(gaps[0].gap, 0.0);
        assert!(gaps.iter().all(|g| g.gap >= 0.0 && g.gap.is_finite()));
        let gap = gaps.iter().map(|g| g.gap).fold(0.0, f64::max);
        assert_eq!(d.nash_gap, Some(gap), "{obs:?}");
        assert_eq!(
            d.infeasible_players as usize,
            gaps[1..]
                .iter()
                .filter(|g| g.outside > game::EQUILIBRIUM_SLACK)
                .count()
        );
        // Robot i's own strategy is its best response: in its set up to the rounding of
        // the circle crossings; the reported figure is over its neighbours.
        assert!(gaps[0].outside < 1e-9, "{:?}", gaps[0]);
        assert_eq!(
            d.infeasibility,
            gaps[1..].iter().map(|g| g.outside).fold(0.0, f64::max)
        );
        if d.converged {
            converged += 1;
            small += (gap < 0.05) as u32;
        }
    }
    assert!(converged > 100, "{converged}");
    assert!(small * 10 > converged * 9, "{small} of {converged}");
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
        assert!(g.nash_gap.is_some_and(|x| x.is_finite() && x >= 0.0));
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
