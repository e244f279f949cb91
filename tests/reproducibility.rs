//! Exact reproducibility and numerical safety: the same run gives the same bits at every
//! frame; degenerate geometry never puts NaN into physics or the metrics.

mod common;

use std::hash::Hasher;
use std::path::Path;

use common::{run_method, run_world};
use gamenav::controller::Method;
use gamenav::sim::{Flow, Frame, Observer, RunEnd, RunInfo, Schedule, Simulation, Stop, StopToken};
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
    fn on_frame(&mut self, _: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        self.frames += 1;
        self.h.write_u64(f.step);
        for (p, v) in f.positions.iter().zip(f.velocities) {
            for x in [p.x, p.y, v.x, v.y] {
                self.h.write_u64(x.to_bits());
            }
        }
        for theta in f.headings {
            self.h.write_u64(theta.to_bits());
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
        Ok(Flow::Continue)
    }
}

fn run_hash(world: &World, method: Method, noise: f64) -> (u64, u64) {
    let mut h = FrameHash::default();
    run_method(world.clone(), method, noise, None, &mut [&mut h]).unwrap();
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
    let s = run_world(w, None, &mut [&mut inv]).unwrap();
    assert_eq!(s.stats.reached_step, None);
    assert_eq!(inv.frames, 201);
    assert!(s.stats.last.distance_to_goal.is_finite());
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
    let s = run_world(w, None, &mut [&mut inv]).unwrap();
    assert_eq!(inv.frames, 151);
    // They start within tau of each other: the robots back off rather than freeze.
    assert!(s.stats.games.as_ref().unwrap().escapes > 0);
    assert!(s.stats.last.cohesion > 0.6, "{s}");
}

/// An 80-robot grid team (sensor noise makes some touch): to its step limit, or stopping at
/// a goal it reaches.
fn team80(goal_x: f64, stop: bool, steps: u64) -> World {
    team80_with(goal_x, stop, steps, "Holonomic")
}

/// [`team80`] with the robots' `kinematics`.
fn team80_with(goal_x: f64, stop: bool, steps: u64, kinematics: &str) -> World {
    let text = format!(
        r#"
World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: {steps}, stop_at_goal: {stop}),
    team: (
        start: Grid(count: 80, columns: 10, spacing: 1.5, center: (0.0, 0.0)),
        radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
        kinematics: {kinematics},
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
    );
    gamenav::world::parse(&text, Path::new("team80.ron")).unwrap()
}

/// The hash of every frame of `w` run by `method` with `noise` on `schedule`.
fn schedule_hash(w: &World, method: Method, noise: f64, schedule: Schedule) -> (u64, u64) {
    let mut h = FrameHash {
        with_metrics: true,
        ..Default::default()
    };
    let outcome = Simulation::builder(w.clone())
        .method(method)
        .noise(noise)
        .schedule(schedule)
        .observer(&mut h)
        .run()
        .unwrap();
    assert!(!outcome.end.is_failure(), "{schedule:?}: {}", outcome.end);
    (h.h.finish(), h.frames)
}

/// [`schedule_hash`] on the pool schedule (physics beside the games) in a rayon pool of
/// `threads` threads.
fn pool_hash(w: &World, method: Method, noise: f64, threads: usize) -> (u64, u64) {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| {
            schedule_hash(
                w,
                method,
                noise,
                Schedule::Pool {
                    physics_beside: true,
                },
            )
        })
}

/// The schedules' contract: every way of sharing a step between threads gives the same
/// frames (positions, velocities, targets, metrics, contacts), bit for bit, for any number
/// of rayon threads, to the step limit and to a goal.
#[test]
fn every_schedule_gives_the_same_frames() {
    for (goal_x, stop, steps) in [(30.0, false, 40), (1.6, true, 100)] {
        let w = team80(goal_x, stop, steps);
        for (method, noise) in [
            (Method::Game, 0.1),
            (Method::Random, 0.0),
            (Method::Orca, 0.0),
        ] {
            let reference = schedule_hash(&w, method, noise, Schedule::Serial);
            for schedule in Schedule::ALL.into_iter().chain([Schedule::Auto]) {
                assert_eq!(
                    reference,
                    schedule_hash(&w, method, noise, schedule),
                    "goal at {goal_x}, {method}, {schedule:?}"
                );
            }
            for threads in [1, 2, 4] {
                let in_pool = pool_hash(&w, method, noise, threads);
                assert_eq!(reference, in_pool, "{method}, {threads} threads");
            }
            if !stop {
                assert_eq!(reference.1, 41);
            } else if method == Method::Game {
                assert!(
                    reference.1 < 101,
                    "the team should reach the goal: {reference:?}"
                );
            }
        }
    }
}

/// The same contract with differential-drive robots (their headings are in the hash): every
/// schedule and thread count, and two runs at once on other threads.
#[test]
fn differential_drive_gives_the_same_frames_on_every_schedule_and_thread_count() {
    let drive = "DifferentialDrive(wheel_base: 0.4, max_wheel_speed: 1.0, \
                 max_wheel_acceleration: 3.0, lookahead: 0.1, heading: Degrees(30.0))";
    let w = team80_with(30.0, false, 40, drive);
    let holonomic = team80(30.0, false, 40);
    for (method, noise) in [(Method::Game, 0.1), (Method::Orca, 0.0)] {
        let reference = schedule_hash(&w, method, noise, Schedule::Serial);
        assert_eq!(reference.1, 41);
        assert_ne!(
            reference,
            schedule_hash(&holonomic, method, noise, Schedule::Serial),
            "{method}: the drive changes the run"
        );
        for schedule in Schedule::ALL.into_iter().chain([Schedule::Auto]) {
            assert_eq!(
                reference,
                schedule_hash(&w, method, noise, schedule),
                "{method}, {schedule:?}"
            );
        }
        for threads in [1, 2] {
            let in_pool = pool_hash(&w, method, noise, threads);
            assert_eq!(reference, in_pool, "{method}, {threads} threads");
        }
        let twice: Vec<(u64, u64)> = std::thread::scope(|s| {
            let a = s.spawn(|| schedule_hash(&w, method, noise, Schedule::Serial));
            let b = s.spawn(|| schedule_hash(&w, method, noise, Schedule::Serial));
            vec![a.join().unwrap(), b.join().unwrap()]
        });
        assert!(twice.iter().all(|x| *x == reference), "{method}: {twice:?}");
    }
}

#[test]
fn auto_schedule_on_a_large_team_matches_the_serial_reference() {
    // 520 robots: [`Schedule::Auto`] solves the games in parallel and runs the physics
    // beside the frame (in a pool), or shares them with the helper thread (outside one).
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
    // 400: the team size from which the physics runs beside the games (the schedule's
    // PHYSICS_BESIDE_FROM, kept inside the crate).
    assert!(w.robot_count() >= 400);
    for (method, noise) in [(Method::Game, 0.1), (Method::Random, 0.0)] {
        let serial = schedule_hash(&w, method, noise, Schedule::Serial);
        assert_eq!(serial, schedule_hash(&w, method, noise, Schedule::Auto));
        for threads in [2, 4] {
            let pooled = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| schedule_hash(&w, method, noise, Schedule::Auto));
            assert_eq!(serial, pooled, "{method}, {threads} threads");
        }
        assert_eq!(serial.1, 16);
    }
}

/// Fails (or asks to stop) at one frame; records the frames it was shown.
struct EndAt {
    at: u64,
    stop: bool,
    seen: Vec<u64>,
}

impl Observer for EndAt {
    fn on_frame(&mut self, _: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        self.seen.push(f.step);
        if f.step == self.at {
            if self.stop {
                return Ok(Flow::Stop(Stop {
                    reason: format!("stop at step {}", f.step),
                    exit_code: 3,
                }));
            }
            anyhow::bail!("observer gives up at step {}", f.step);
        }
        Ok(Flow::Continue)
    }
}

/// An observer's error ends the run at that frame, on every schedule: the observers after
/// it do not see that frame, nobody sees a later one, and the run says how it ended. A stop
/// ends it cleanly at that frame, which every observer sees.
#[test]
fn an_observer_ends_the_run_at_its_frame_on_every_schedule() {
    let w = team80(30.0, false, 30);
    for schedule in Schedule::ALL {
        for stop in [false, true] {
            for at in [0, 7, 30] {
                let mut end = EndAt {
                    at,
                    stop,
                    seen: Vec::new(),
                };
                let mut h = FrameHash::default();
                let outcome = Simulation::builder(w.clone())
                    .schedule(schedule)
                    .observer(&mut end)
                    .observer(&mut h)
                    .run()
                    .unwrap();
                let what = format!("{schedule:?}, stop {stop}, at {at}");
                assert_eq!(
                    end.seen,
                    (0..=at).collect::<Vec<_>>(),
                    "{what}: frames shown"
                );
                assert_eq!(outcome.steps, at, "{what}");
                match (&outcome.end, stop) {
                    (RunEnd::Stopped(s), true) => {
                        assert_eq!(s.reason, format!("stop at step {at}"));
                        assert_eq!(outcome.end.exit_code(), 3);
                        assert_eq!(h.frames, at + 1, "{what}");
                    }
                    (RunEnd::ObserverFailed(e), false) => {
                        assert!(format!("{e:#}").contains(&format!("gives up at step {at}")));
                        assert!(outcome.end.is_failure());
                        assert_eq!(h.frames, at, "{what}");
                    }
                    (other, _) => panic!("{what}: ended with {other}"),
                }
            }
        }
    }
}

/// A stop token ends the runs that hold it, and only those: a host program that handled
/// one Ctrl-C runs its next simulations to their ends.
#[test]
fn a_stop_token_ends_only_its_own_runs() {
    let w = team80(30.0, false, 40);
    /// Stops the token at one frame.
    struct Press(StopToken, u64);
    impl Observer for Press {
        fn on_frame(&mut self, _: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
            if f.step == self.1 {
                self.0.stop();
            }
            Ok(Flow::Continue)
        }
    }
    for schedule in Schedule::ALL {
        let token = StopToken::new();
        let mut press = Press(token.clone(), 5);
        let outcome = Simulation::builder(w.clone())
            .schedule(schedule)
            .stop_token(token.clone())
            .observer(&mut press)
            .run()
            .unwrap();
        assert!(
            matches!(outcome.end, RunEnd::Interrupted),
            "{schedule:?}: {}",
            outcome.end
        );
        assert_eq!(outcome.end.exit_code(), 130);
        // Seen at the next step's start; a frame shown beside the physics is seen a step
        // later, one shown behind the loop on the helper up to two.
        assert!(
            (5..=7).contains(&outcome.steps),
            "{schedule:?}: {}",
            outcome.steps
        );
        // The next run, without that token, runs to its limit.
        let next = Simulation::builder(w.clone())
            .schedule(schedule)
            .run()
            .unwrap();
        assert!(
            matches!(next.end, RunEnd::StepLimit),
            "{schedule:?}: {}",
            next.end
        );
        assert_eq!(next.steps, 40);
        // And one given the stopped token ends at once.
        let stopped = Simulation::builder(w.clone())
            .stop_token(token)
            .run()
            .unwrap();
        assert!(matches!(stopped.end, RunEnd::Interrupted));
        assert_eq!(stopped.steps, 0);
    }
}

/// Counts the games with neighbours and those whose estimated neighbour strategies were
/// kept.
#[derive(Default)]
struct Estimates {
    kept: usize,
    decisions: usize,
    /// Estimation errors the frames carried.
    errors: usize,
}

impl Observer for Estimates {
    fn on_frame(&mut self, _: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        self.errors += f.estimates.len();
        for d in f.decisions {
            let g = d
                .diagnostics::<gamenav::controller::game::GameDiagnostics>()
                .expect("the game reports its diagnostics");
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
        Ok(Flow::Continue)
    }
}

/// The game keeps its estimates by default (the run's estimation error is made from them),
/// and without them (`GameController::keep_estimates` off) the trajectory is the same and
/// the frames carry no estimation errors.
#[test]
fn estimates_are_kept_by_default_and_change_no_trajectory() {
    let world = common::load_to_limit(&common::root().join("worlds/obstacle_field.ron"));
    let mut hashes = Vec::new();
    for keep in [true, false] {
        let mut e = Estimates::default();
        let mut hash = FrameHash::default();
        let controller = gamenav::controller::game::GameController {
            keep_estimates: keep,
            ..gamenav::controller::game::GameController::new(
                world.game.clone(),
                world.control_period,
                world.team.max_speed,
            )
        };
        Simulation::builder(world.clone())
            .controller(Box::new(controller))
            .steps(30)
            .observer(&mut e)
            .observer(&mut hash)
            .run()
            .unwrap()
            .ok()
            .unwrap();
        assert!(e.decisions > 0);
        if keep {
            assert_eq!(e.kept, e.decisions);
            assert!(e.errors > 0);
        } else {
            assert_eq!((e.kept, e.errors), (0, 0));
        }
        hashes.push((hash.frames, hash.h.finish()));
    }
    assert!(hashes.windows(2).all(|w| w[0] == w[1]), "{hashes:?}");
}
