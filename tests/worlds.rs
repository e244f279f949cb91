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
        let mut inv = Invariants::default();
        let summary = gamenav::run_world(world, None, None, &mut [&mut inv])
            .unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        assert_eq!(summary.steps, limit, "{}", path.display());
        assert_eq!(
            inv.frames,
            limit + 1,
            "{}: every frame observed",
            path.display()
        );
        assert!(summary.games > 0);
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
        let s = gamenav::run_world(world, None, None, &mut [&mut inv]).expect("runs");
        let step = s
            .reached_step
            .unwrap_or_else(|| panic!("{name}: goal not reached in {limit} steps:\n{s}"));
        assert!(
            s.last.reached && s.steps == step,
            "{name}: stops at the goal"
        );
        assert!(s.last.distance_to_goal < 1.0);
        eprintln!("{name}: reached at step {step}\n{s}");
    }
}

#[test]
fn runs_are_deterministic() {
    let path = root().join("worlds/obstacle_field.ron");
    let a = common::Capture {
        step: 120,
        positions: None,
    };
    let b = common::Capture {
        step: 120,
        positions: None,
    };
    let (mut a, mut b) = (a, b);
    gamenav::run_world(
        gamenav::world::load(&path).unwrap(),
        Some(120),
        None,
        &mut [&mut a],
    )
    .unwrap();
    gamenav::run_world(
        gamenav::world::load(&path).unwrap(),
        Some(120),
        None,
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
        let s = gamenav::run_method(
            world,
            gamenav::controller::Method::Orca,
            0.0,
            None,
            None,
            &mut [&mut inv],
        )
        .expect("runs");
        assert!(s.reached_step.is_some(), "{name}: goal not reached:\n{s}");
        assert_eq!(s.contacts_started, 0, "{name}: contacts:\n{s}");
    }
}
