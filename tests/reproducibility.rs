//! Exact reproducibility and numerical safety: the same run gives the same bits at every
//! frame; degenerate geometry never puts NaN into physics or the metrics.

mod common;

use std::hash::Hasher;
use std::path::Path;

use gamenav::controller::Method;
use gamenav::sim::{Frame, Observer};
use gamenav::world::World;

/// Hashes every frame's positions, velocities and velocity targets, bit for bit, and with
/// `with_metrics` its metrics and contact counts too.
#[derive(Default)]
struct FrameHash {
    h: std::collections::hash_map::DefaultHasher,
    frames: u64,
    with_metrics: bool,
}

impl Observer for FrameHash {
    fn wants_estimates(&self) -> bool {
        false
    }

    fn on_frame(&mut self, _: &World, f: &Frame) -> anyhow::Result<()> {
        self.frames += 1;
        self.h.write_u64(f.step);
        for (p, v) in f.positions.iter().zip(f.velocities) {
            for x in [p.x, p.y, v.x, v.y] {
                self.h.write_u64(x.to_bits());
            }
        }
        for d in f.decisions {
            self.h.write_u64(d.velocity.x.to_bits());
            self.h.write_u64(d.velocity.y.to_bits());
        }
        if self.with_metrics {
            let m = &f.metrics;
            for x in [
                m.cohesion,
                m.connectivity,
                m.nearest_obstacle_mean,
                m.nearest_obstacle_min,
                m.distance_to_goal,
                m.mean_speed,
            ] {
                self.h.write_u64(x.to_bits());
            }
            self.h.write_u8(m.reached as u8);
            self.h.write_u32(f.contacts.started);
            self.h.write_u32(f.contacts.robot_robot);
        }
        Ok(())
    }
}

fn run_hash(world: &World, method: Method, noise: f64) -> (u64, u64) {
    let mut h = FrameHash::default();
    gamenav::run_method(world.clone(), method, noise, None, None, &mut [&mut h]).unwrap();
    (h.h.finish(), h.frames)
}

#[test]
fn every_frame_is_bit_identical_across_runs_and_threads() {
    let w = gamenav::world::load(&common::root().join("worlds/area_obstacles.ron"))
        .unwrap()
        .instance(7)
        .unwrap();
    for (method, noise) in [
        (Method::Game, 0.0),
        (Method::Game, 0.1),
        (Method::Random, 0.0),
    ] {
        let here = run_hash(&w, method, noise);
        // The same run on other threads, two at once.
        let there: Vec<(u64, u64)> = std::thread::scope(|s| {
            let a = s.spawn(|| run_hash(&w, method, noise));
            let b = s.spawn(|| run_hash(&w, method, noise));
            vec![a.join().unwrap(), b.join().unwrap()]
        });
        assert!(
            there.iter().all(|x| *x == here),
            "{method} {noise}: {here:?} vs {there:?}"
        );
        assert!(here.1 > 10);
    }
    // And a different noise level is a different run.
    assert_ne!(
        run_hash(&w, Method::Game, 0.0).0,
        run_hash(&w, Method::Game, 0.1).0
    );
}

#[test]
fn a_goal_inside_an_obstacle_runs_without_nan() {
    let good = std::fs::read_to_string(common::root().join("worlds/area_obstacles.ron")).unwrap();
    // The goal in the middle of a square.
    let text = good
        .replacen("goal: Fixed((25.0, 0.0)),", "goal: Fixed((8.0, 3.0)),", 1)
        .replacen("max_steps: 1200,", "max_steps: 200,", 1);
    let w = gamenav::world::parse(&text, Path::new("inside.ron")).unwrap();
    assert!(w.goal_inside_obstacle());
    assert!(
        w.warnings()
            .iter()
            .any(|m| m.contains("inside an obstacle"))
    );
    let mut inv = common::Invariants::default();
    let s = gamenav::run_world(w, None, None, &mut [&mut inv]).unwrap();
    assert_eq!(s.reached_step, None);
    assert_eq!(inv.frames, 201);
    assert!(s.last.distance_to_goal.is_finite());
}

#[test]
fn robots_touching_at_the_start_and_an_obstacle_at_a_robot_stay_finite() {
    // Robots exactly a diameter apart (touching) and an obstacle surface touching a robot's
    // disk: allowed starts, the hardest geometry the validation lets through.
    let text = r#"
World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 150, stop_at_goal: false),
    team: (
        start: Positions([(0.0, 0.0), (0.5, 0.0), (0.25, 0.4331)]),
        radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
    ),
    goal: Fixed((0.25, 0.15)),
    reach_threshold: 0.5,
    obstacles: [Point(center: (-0.4001, 0.0), radius: 0.15)],
    controller: (
        alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
        sensing_distance: 3.5,
    ),
)
"#;
    let w = gamenav::world::parse(text, Path::new("tight.ron")).unwrap();
    let mut inv = common::Invariants::default();
    let s = gamenav::run_world(w, None, None, &mut [&mut inv]).unwrap();
    assert_eq!(inv.frames, 151);
    // They start within tau of each other: the robots back off rather than freeze.
    assert!(s.escapes > 0);
    assert!(s.last.cohesion > 0.6, "{s}");
}

#[test]
fn a_body_rapier_quarantines_ends_the_run_with_an_error() {
    let w = gamenav::world::load(&common::root().join("worlds/obstacle_field.ron")).unwrap();
    let mut physics = gamenav::physics::Physics::new(&w);
    assert!(physics.step_control().is_ok());
    physics.corrupt_velocity_for_tests(3);
    let err = physics
        .step_control()
        .expect_err("a NaN body must not pass silently");
    assert_eq!(err.robot, 3);
    assert!(err.to_string().contains("robot 3"), "{err}");
    // The other robots stay finite.
    assert!(
        physics
            .positions()
            .iter()
            .all(|p| p.x.is_finite() && p.y.is_finite())
    );
}

#[test]
fn parallel_games_give_the_same_frames_for_any_thread_count() {
    // 520 robots: above the size from which a step's games are solved in parallel (and the
    // physics runs alongside the frame).
    let text = r#"
World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 15, stop_at_goal: false),
    team: (
        start: Grid(count: 520, columns: 26, spacing: 1.5, center: (0.0, 0.0)),
        radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
    ),
    goal: Fixed((60.0, 0.0)),
    reach_threshold: 1.0,
    obstacles: [Point(center: (21.0, 0.7), radius: 0.15), Square(center: (22.0, -5.0), side: 2.0)],
    controller: (
        alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
        sensing_distance: 3.5,
    ),
)
"#;
    let w = gamenav::world::parse(text, Path::new("team520.ron")).unwrap();
    assert!(w.robot_count() >= gamenav::sim::PARALLEL_GAMES_FROM);
    let in_pool = |threads: usize, method: Method, noise: f64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_hash(&w, method, noise))
    };
    // Outside any pool, with the spinning helper thread forced on (the default for this
    // team size outside a pool) and off.
    let with_helper = |helper: bool, method: Method, noise: f64| {
        let mut sim = gamenav::sim::Simulation::with(w.clone(), method, noise);
        sim.set_helper(helper);
        let mut h = FrameHash::default();
        sim.run(w.max_steps, &mut [&mut h]).unwrap();
        (h.h.finish(), h.frames)
    };
    for (method, noise) in [(Method::Game, 0.1), (Method::Random, 0.0)] {
        let one = in_pool(1, method, noise);
        assert_eq!(one, in_pool(2, method, noise), "{method}");
        assert_eq!(one, in_pool(4, method, noise), "{method}");
        assert_eq!(one, with_helper(true, method, noise), "{method}, helper");
        assert_eq!(
            one,
            with_helper(false, method, noise),
            "{method}, no helper"
        );
        assert_eq!(one.1, 16);
    }
}

#[test]
fn physics_alongside_the_frame_or_a_helper_thread_changes_no_frame() {
    // 80 robots in a 10 x 8 grid with sensor noise (some touch); one world runs to its step
    // limit, the other stops at a goal it reaches.
    let world = |goal_x: f64, stop: bool, steps: u64| {
        format!(
            r#"
World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: {steps}, stop_at_goal: {stop}),
    team: (
        start: Grid(count: 80, columns: 10, spacing: 1.5, center: (0.0, 0.0)),
        radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
    ),
    goal: Fixed(({goal_x}, 0.0)),
    reach_threshold: 1.0,
    obstacles: [Point(center: (8.0, 0.7), radius: 0.15), Square(center: (9.0, -3.0), side: 2.0)],
    controller: (
        alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
        sensing_distance: 3.5,
    ),
)
"#
        )
    };
    for (goal_x, stop, steps) in [(30.0, false, 40), (1.6, true, 100)] {
        let w =
            gamenav::world::parse(&world(goal_x, stop, steps), Path::new("team80.ron")).unwrap();
        let run = |alongside: bool, helper: bool| {
            let mut sim = gamenav::sim::Simulation::with(w.clone(), Method::Game, 0.1);
            sim.set_physics_alongside(alongside);
            sim.set_helper(helper);
            let mut h = FrameHash {
                with_metrics: true,
                ..Default::default()
            };
            sim.run(w.max_steps, &mut [&mut h]).unwrap();
            (h.h.finish(), h.frames)
        };
        // One thread; physics beside the frame on rayon's threads; the spinning helper
        // thread sharing the games, with the physics after the frame or beside it.
        let before = run(false, false);
        for (alongside, helper) in [(true, false), (false, true), (true, true)] {
            assert_eq!(
                before,
                run(alongside, helper),
                "goal at {goal_x}, alongside {alongside}, helper {helper}"
            );
        }
        if stop {
            assert!(
                before.1 < 101,
                "the team should reach the goal: {} frames",
                before.1
            );
        } else {
            assert_eq!(before.1, 41);
        }
    }
}

/// Fails at one frame; counts the frames it was shown.
struct FailAt {
    at: u64,
    seen: Vec<u64>,
}

impl Observer for FailAt {
    fn on_frame(&mut self, _: &World, f: &Frame) -> anyhow::Result<()> {
        self.seen.push(f.step);
        if f.step == self.at {
            anyhow::bail!("observer gives up at step {}", f.step);
        }
        Ok(())
    }
}

#[test]
fn an_observer_error_ends_the_run_at_that_frame_with_or_without_the_helper() {
    let text = r#"
World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 30),
    team: (
        start: Grid(count: 80, columns: 10, spacing: 1.5, center: (0.0, 0.0)),
        radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
    ),
    goal: Fixed((30.0, 0.0)),
    reach_threshold: 1.0,
    obstacles: [],
    controller: (
        alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
        sensing_distance: 3.5,
    ),
)
"#;
    let w = gamenav::world::parse(text, Path::new("team80.ron")).unwrap();
    for helper in [false, true] {
        for at in [0, 7, 30] {
            let mut sim = gamenav::sim::Simulation::with(w.clone(), Method::Game, 0.0);
            sim.set_helper(helper);
            let mut fail = FailAt {
                at,
                seen: Vec::new(),
            };
            // A second observer after the failing one sees no frame the first failed on.
            let mut h = FrameHash::default();
            let err = sim
                .run(w.max_steps, &mut [&mut fail, &mut h])
                .expect_err("the observer's error ends the run");
            assert!(
                err.to_string().contains(&format!("gives up at step {at}")),
                "helper {helper}: {err}"
            );
            assert_eq!(
                fail.seen,
                (0..=at).collect::<Vec<_>>(),
                "helper {helper}: frames shown"
            );
            assert_eq!(h.frames, at, "helper {helper}");
            // The simulation stopped at most one step past the frame that failed.
            assert!(
                (at..=at + 1).contains(&sim.frame().step),
                "helper {helper}: at step {}",
                sim.frame().step
            );
        }
    }
}

/// Counts the games with neighbours and those whose estimated neighbour strategies were
/// kept; says whether it reads them.
struct Estimates {
    wants: bool,
    kept: usize,
    decisions: usize,
}

impl Observer for Estimates {
    fn on_frame(&mut self, _: &World, f: &Frame) -> anyhow::Result<()> {
        for d in f.decisions {
            let g = &d.diagnostics;
            if g.players > 1 {
                self.decisions += 1;
                if !g.estimates.is_empty() {
                    assert_eq!(g.estimates.len() + 1, g.players as usize);
                    self.kept += 1;
                }
            } else {
                assert!(g.estimates.is_empty());
            }
        }
        Ok(())
    }

    fn wants_estimates(&self) -> bool {
        self.wants
    }
}

/// The games keep their estimates when an observer of the run reads them, and only then; the
/// trajectory is the same either way.
#[test]
fn estimates_are_kept_only_for_observers_that_read_them() {
    let world = common::load_to_limit(&common::root().join("worlds/obstacle_field.ron"));
    let mut hashes = Vec::new();
    for wants in [[true, false], [false, false], [false, true]] {
        let mut sim = gamenav::sim::Simulation::new(world.clone());
        let (mut a, mut b) = (
            Estimates {
                wants: wants[0],
                kept: 0,
                decisions: 0,
            },
            Estimates {
                wants: wants[1],
                kept: 0,
                decisions: 0,
            },
        );
        let mut hash = FrameHash::default();
        sim.run(30, &mut [&mut a, &mut b, &mut hash])
            .expect("the run");
        let any = wants.contains(&true);
        assert!(a.decisions > 0);
        if any {
            assert_eq!(a.kept, a.decisions);
        } else {
            assert_eq!(a.kept, 0);
        }
        assert_eq!((a.kept, a.decisions), (b.kept, b.decisions));
        hashes.push((hash.frames, hash.h.finish()));
    }
    assert!(hashes.windows(2).all(|w| w[0] == w[1]), "{hashes:?}");
}
