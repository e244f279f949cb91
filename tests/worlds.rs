//! Every world file runs in physics with its invariants checked at every frame; the paper
//! worlds reach their goals with their defaults.

mod common;

use common::*;

/// Worlds with more robots than this run only [`SWARM_STEPS`] steps here.
const SWARM: usize = 1000;
const SWARM_STEPS: u64 = 10;

#[test]
fn every_world_runs_to_its_step_limit_with_invariants_held() {
    let files = world_files();
    assert!(
        files.len() >= 3,
        "expected the paper worlds, found {files:?}"
    );
    for path in files {
        let mut world = load_to_limit(&path);
        if world.robot_count() > SWARM {
            // A swarm's long runs are the bench's business; here its first steps.
            world.max_steps = world.max_steps.min(SWARM_STEPS);
        }
        let limit = world.max_steps;
        let world_method = world.method;
        let mut inv = Invariants::default();
        let summary = run_world(world, None, &mut [&mut inv])
            .unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        assert_eq!(summary.stats.steps, limit, "{}", path.display());
        assert_eq!(
            inv.frames,
            limit + 1,
            "{}: every frame observed",
            path.display()
        );
        if world_method.name().starts_with("game") {
            assert!(
                summary.stats.games.as_ref().is_some_and(|g| g.games > 0),
                "{}",
                path.display()
            );
        }
        eprintln!(
            "{}: max speed {:.3}, deepest overlap robot {:.4} obstacle {:.4}",
            path.display(),
            inv.max_speed_seen,
            inv.deepest_robot_overlap,
            inv.deepest_obstacle_overlap
        );
    }
}

#[test]
fn paper_worlds_reach_their_goals() {
    for name in ["obstacle_field", "area_obstacles", "dynamic_goal"] {
        let path = root().join("worlds").join(format!("{name}.ron"));
        let world = gamenav::world::load(&path).expect("loads");
        let limit = world.max_steps;
        let mut inv = Invariants::default();
        let s = run_world(world, None, &mut [&mut inv]).expect("runs");
        let step = s
            .stats
            .reached_step
            .unwrap_or_else(|| panic!("{name}: goal not reached in {limit} steps:\n{s}"));
        assert!(
            s.stats.last.reached && s.stats.steps == step,
            "{name}: stops at the goal"
        );
        assert!(s.stats.last.distance_to_goal < 1.0);
        eprintln!("{name}: reached at step {step}\n{s}");
    }
}

#[test]
fn runs_are_deterministic() {
    let path = root().join("worlds/obstacle_field.ron");
    let (mut a, mut b) = (common::Capture::at(120), common::Capture::at(120));
    run_world(
        gamenav::world::load(&path).unwrap(),
        Some(120),
        &mut [&mut a],
    )
    .unwrap();
    run_world(
        gamenav::world::load(&path).unwrap(),
        Some(120),
        &mut [&mut b],
    )
    .unwrap();
    assert_eq!(a.positions.unwrap(), b.positions.unwrap());
}

/// ORCA in physics: the paper worlds as written, goals reached, invariants held every
/// frame, and no contact at all (measured: none).
#[test]
fn orca_reaches_the_paper_worlds_goals_without_contact() {
    for name in ["obstacle_field", "area_obstacles", "dynamic_goal"] {
        let path = root().join("worlds").join(format!("{name}.ron"));
        let world = gamenav::world::load(&path).expect("loads");
        let mut inv = Invariants::default();
        let s = run_method(
            world,
            gamenav::controller::Method::Orca,
            0.0,
            None,
            &mut [&mut inv],
        )
        .expect("runs");
        assert!(
            s.stats.reached_step.is_some(),
            "{name}: goal not reached:\n{s}"
        );
        assert_eq!(s.stats.contacts.started, 0, "{name}: contacts:\n{s}");
    }
}

fn world_text(name: &str) -> String {
    std::fs::read_to_string(root().join("worlds").join(format!("{name}.ron"))).unwrap()
}

fn parse(text: &str) -> gamenav::world::World {
    gamenav::world::parse(text, std::path::Path::new("test.ron")).expect("parses")
}

/// `circle` with 8 robots: with ORCA every robot reaches its own antipode, invariants held
/// at every frame; the game's result is reported (it deadlocks: see docs/results.md).
#[test]
fn circle_of_eight_every_robot_arrives_with_orca() {
    let text = world_text("circle").replace("count: 16", "count: 8");
    for method in [
        gamenav::controller::Method::Orca,
        gamenav::controller::Method::Game,
    ] {
        let world = parse(&text);
        assert_eq!(world.robot_count(), 8);
        let mut inv = Invariants::default();
        let s = run_method(world, method, 0.0, None, &mut [&mut inv]).unwrap();
        eprintln!("circle of 8, {method}:\n{s}");
        if method == gamenav::controller::Method::Orca {
            assert_eq!(s.stats.nav.arrived(), 8, "{s}");
            assert!(
                s.stats.reached_step.is_some() && s.stats.nav.makespan() == s.stats.reached_step
            );
            assert_eq!(s.stats.contacts.started, 0, "{s}");
            assert!(s.stats.nav.deadlock.is_none());
        }
    }
}

/// Per-robot goals: robots too far apart to sense each other each reach their own goal
/// (in four different directions), with the game.
#[test]
fn a_robot_with_no_neighbours_reaches_its_own_goal() {
    let text = world_text("circle")
        .replace(
            "start: Circle(count: 16, radius: 6.0, center: (0.0, 0.0)),",
            "start: Positions([(0.0, 0.0), (30.0, 0.0), (0.0, 30.0), (30.0, 30.0)]),",
        )
        .replace(
            "goal: Antipodal((0.0, 0.0)),",
            "goal: PerRobot([(5.0, 0.0), (30.0, -5.0), (-4.0, 33.0), (26.0, 27.0)]),",
        );
    let world = parse(&text);
    let goals = world.goal.per_robot().unwrap().to_vec();
    let mut inv = Invariants::default();
    let s = run_world(world, None, &mut [&mut inv]).unwrap();
    assert_eq!(s.stats.nav.arrived(), 4, "{s}");
    assert!(s.stats.reached_step.is_some(), "{s}");
    assert!(s.stats.last.distance_to_goal < 0.3, "{s}");
    // Straight lines: a lone robot's path is its straight-line distance less the last T
    // (0.3 m of 5 m) it need not cover.
    let ratio = s.stats.nav.path_length_ratio();
    assert!((0.92..1.02).contains(&ratio), "{ratio}: {s}");
    assert_eq!(goals.len(), 4);
}

/// The deadlock detector flags a robot pinned against a wall between it and its goal, and
/// not a run that succeeds.
#[test]
fn deadlock_detector_flags_a_deadlock_and_not_a_success() {
    let text = world_text("circle")
        .replace(
            "start: Circle(count: 16, radius: 6.0, center: (0.0, 0.0)),",
            "start: Positions([(0.0, 0.0)]),",
        )
        .replace(
            "goal: Antipodal((0.0, 0.0)),",
            "goal: PerRobot([(10.0, 0.0)]),",
        )
        .replace(
            "obstacles: [],",
            "obstacles: [Rect(center: (3.0, 0.0), width: 0.5, height: 8.0)],",
        )
        .replace("max_steps: 600,", "max_steps: 300,");
    let s = run_world(parse(&text), None, &mut []).unwrap();
    let d = s
        .stats
        .nav
        .deadlock
        .as_ref()
        .unwrap_or_else(|| panic!("no deadlock flagged:\n{s}"));
    assert_eq!(d.robots, vec![0]);
    assert!(s.timeout(), "{s}");
    let ok = run_world(
        gamenav::world::load(&root().join("worlds/obstacle_field.ron")).unwrap(),
        None,
        &mut [],
    )
    .unwrap();
    assert!(ok.stats.reached_step.is_some());
    assert!(
        ok.stats.nav.deadlock.is_none(),
        "flagged a successful run:\n{ok}"
    );
    assert!(!ok.timeout());
}

/// Per-robot goals are checked: one per robot, finite.
#[test]
fn per_robot_goals_must_match_the_team() {
    let text = world_text("circle").replace(
        "goal: Antipodal((0.0, 0.0)),",
        "goal: PerRobot([(1.0, 0.0), (2.0, 0.0)]),",
    );
    let e = gamenav::world::parse(&text, std::path::Path::new("test.ron"))
        .expect_err("rejected")
        .to_string();
    assert!(
        e.contains("goal") && e.contains("2 goals for 16 robots"),
        "{e}"
    );
}

/// ORCA with two robots head-on in physics (each to the other's start): both arrive,
/// never a contact, invariants held every frame.
#[test]
fn orca_head_on_in_physics() {
    let text = world_text("circle")
        .replace(
            "start: Circle(count: 16, radius: 6.0, center: (0.0, 0.0)),",
            "start: Positions([(-5.0, 0.0), (5.0, 0.0)]),",
        )
        .replace(
            "goal: Antipodal((0.0, 0.0)),",
            "goal: PerRobot([(5.0, 0.0), (-5.0, 0.0)]),",
        );
    let mut inv = Invariants::default();
    let s = run_method(
        parse(&text),
        gamenav::controller::Method::Orca,
        0.0,
        None,
        &mut [&mut inv],
    )
    .unwrap();
    assert_eq!(s.stats.nav.arrived(), 2, "{s}");
    assert_eq!(s.stats.contacts.started, 0, "{s}");
    assert!(s.stats.nav.min_separation > 0.0, "{s}");
}

/// A world file that leaves the game's optional parameters out gets `GameParams::default`'s
/// values: the defaults are defined once.
#[test]
fn schema_defaults_are_the_game_defaults() {
    let text = r#"
World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 10),
    team: (
        start: Positions([(0.0, 0.0)]),
        radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
    ),
    goal: Fixed((5.0, 0.0)),
    reach_threshold: 0.5,
    obstacles: [],
    controller: (
        alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
        sensing_distance: 4.0,
    ),
)
"#;
    let w = parse(text);
    assert_eq!(w.game, gamenav::controller::game::GameParams::default());
    assert_eq!(w.sensor.range, 4.0);
}
