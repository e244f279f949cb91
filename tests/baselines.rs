//! The baselines the field compares against, in physics: HRVO on the RVO2/HRVO circle, the
//! social force head-on and through obstacles, and the CBF safety filter around the game
//! and ORCA, with the invariants checked at every frame; their names and parameters.

mod common;

use common::*;
use gamenav::controller::Method;

fn world(name: &str) -> gamenav::world::World {
    gamenav::world::load(&root().join(format!("worlds/{name}.ron"))).unwrap()
}

/// The smallest gap between two robots' surfaces at any frame.
#[derive(Default)]
struct Closest(f64);

impl gamenav::sim::Observer for Closest {
    fn on_frame(
        &mut self,
        _: &gamenav::sim::RunInfo,
        f: &gamenav::sim::Frame,
    ) -> anyhow::Result<gamenav::sim::Flow> {
        if f.step == 0 {
            self.0 = f64::INFINITY;
        }
        for (i, p) in f.positions.iter().enumerate() {
            for q in &f.positions[..i] {
                self.0 = self.0.min((p - q).norm() - 0.5);
            }
        }
        Ok(gamenav::sim::Flow::Continue)
    }
}

#[test]
fn hrvo_takes_every_robot_of_the_circle_to_its_antipode_without_overlap() {
    // RVO2's and the HRVO library's standard scenario: 16 robots swap across a circle. As
    // the library's examples run it (velocities reached at once: no acceleration bound),
    // every robot arrives and no two ever touch.
    let mut w = world("circle");
    w.team.max_acceleration = 1e4;
    let mut inv = Invariants::default();
    let mut closest = Closest::default();
    let s = run_method(w, Method::Hrvo, 0.0, None, &mut [&mut inv, &mut closest]).unwrap();
    assert_eq!(s.stats.nav.arrived(), 16, "every robot arrives");
    assert!(s.stats.reached_step.is_some());
    assert_eq!(s.stats.contacts.started, 0);
    assert!(
        closest.0 > 0.0,
        "robots never touch: closest gap {} m",
        closest.0
    );
    // With the world's actuator (3 m/s^2) the robots lag their choices: they still all
    // arrive with no contact beginning, but brush to within the contact solver's slop.
    let mut inv = Invariants::default();
    let mut closest = Closest::default();
    let s = run_method(
        world("circle"),
        Method::Hrvo,
        0.0,
        None,
        &mut [&mut inv, &mut closest],
    )
    .unwrap();
    assert_eq!(s.stats.nav.arrived(), 16);
    assert_eq!(s.stats.contacts.started_robot_robot, 0);
    assert!(closest.0 > -1e-3, "closest gap {} m", closest.0);
}

#[test]
fn the_social_force_passes_head_on_and_crosses_the_obstacle_field() {
    let text = std::fs::read_to_string(root().join("worlds/circle.ron"))
        .unwrap()
        .replace(
            "Circle(count: 16, radius: 6.0, center: (0.0, 0.0))",
            "Circle(count: 2, radius: 4.0, center: (0.0, 0.0))",
        );
    let dir = tempdir().unwrap();
    let path = dir.path().join("pair.ron");
    std::fs::write(&path, text).unwrap();
    let pair = gamenav::world::load(&path).unwrap();
    let mut inv = Invariants::default();
    let s = run_method(pair, Method::SocialForce, 0.0, None, &mut [&mut inv]).unwrap();
    assert_eq!(s.stats.nav.arrived(), 2);
    assert_eq!(s.stats.contacts.started, 0);
    let mut inv = Invariants::default();
    let s = run_method(
        world("obstacle_field"),
        Method::SocialForce,
        0.0,
        None,
        &mut [&mut inv],
    )
    .unwrap();
    assert!(
        s.stats.reached_step.is_some(),
        "the team crosses obstacle_field"
    );
    assert_eq!(s.stats.contacts.robot_obstacle_pair_steps, 0);
}

#[test]
fn the_filter_keeps_the_safe_distance_the_game_alone_breaks() {
    // The circle's 16 robots, the game with and without the filter: alone it comes within
    // a few centimetres; filtered the closest surfaces stay tau - 2 r = 0.1 m apart, less
    // the physics' rounding (the filter's barrier acts on the velocity targets, which the
    // actuator reaches within its acceleration bound: the filter's QP includes that bound).
    let mut gaps = Vec::new();
    for method in [
        Method::Game,
        Method::Game.filtered(),
        Method::Orca.filtered(),
    ] {
        let mut inv = Invariants::default();
        let mut closest = Closest::default();
        let s = run_method(
            world("circle"),
            method,
            0.0,
            Some(300),
            &mut [&mut inv, &mut closest],
        )
        .unwrap();
        assert!(s.run.contains(method.name()), "{}", s.run);
        gaps.push(closest.0);
    }
    assert!(gaps[0] < 0.05, "the game alone: {gaps:?}");
    assert!(gaps[1] > 0.1 - 1e-3, "game+cbf: {gaps:?}");
    assert!(gaps[2] > 0.1 - 1e-3, "orca+cbf: {gaps:?}");
}

#[test]
fn the_filter_is_named_wherever_a_method_is_and_its_parameters_are_checked() {
    assert_eq!(Method::parse("game+cbf"), Some(Method::Game.filtered()));
    assert_eq!(
        Method::parse("hrvo+cbf").map(|m| m.name()),
        Some("hrvo+cbf")
    );
    assert_eq!(Method::parse("game+cbf+cbf"), None);
    for m in Method::ALL {
        assert_eq!(Method::parse(m.name()), Some(m));
        assert_eq!(Method::parse(m.filtered().name()), Some(m.filtered()));
    }
    // A world file naming a filtered method, with the filter's and the social force's
    // parameters.
    let dir = tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("worlds/obstacle_field.ron")).unwrap();
    let with = |method: &str, extra: &str| {
        text.replace(
            "method: \"game\",",
            &format!("method: \"{method}\", {extra}"),
        )
    };
    let path = dir.path().join("w.ron");
    std::fs::write(
        &path,
        with(
            "social-force+cbf",
            "cbf: (gamma: 4.0), social_force: (relaxation_time: 0.8),",
        ),
    )
    .unwrap();
    let w = gamenav::world::load(&path).unwrap();
    assert_eq!(w.method.name(), "social-force+cbf");
    assert_eq!(w.method_params.cbf.gamma, 4.0);
    assert_eq!(w.method_params.cbf.robot_distance, w.game.tau);
    assert_eq!(w.method_params.social_force.relaxation_time, 0.8);
    assert_eq!(w.method.controller(&w).name(), "social-force+cbf");
    for (extra, field) in [
        ("cbf: (gamma: 0.0),", "controller.cbf.gamma"),
        (
            "social_force: (fov_deg: 400.0),",
            "controller.social_force.fov_deg",
        ),
        (
            "social_force: (outside_weight: -1.0),",
            "controller.social_force.outside_weight",
        ),
    ] {
        std::fs::write(&path, with("game", extra)).unwrap();
        let ran = gamenav(["check", path.to_str().unwrap()]);
        assert_eq!(ran.code, Some(2), "{extra}: {}", ran.stderr);
        assert!(ran.stderr.contains(field), "{field} in {}", ran.stderr);
    }
    std::fs::write(&path, with("game+filter", "")).unwrap();
    let ran = gamenav(["check", path.to_str().unwrap()]);
    assert_eq!(ran.code, Some(2));
    assert!(
        ran.stderr.contains("each also as NAME+cbf"),
        "{}",
        ran.stderr
    );
    // On the command line and in eval, and every method records.
    let rrd = dir.path().join("r.rrd");
    for method in ["hrvo", "social-force", "game+cbf"] {
        let ran = gamenav([
            "run",
            root().join("worlds/circle.ron").to_str().unwrap(),
            "--method",
            method,
            "--steps",
            "30",
            "--out",
            rrd.to_str().unwrap(),
        ]);
        assert_eq!(ran.code, Some(0), "{method}: {}", ran.stderr);
        assert!(rrd.exists());
        if let Some(tools) = rerun_tools() {
            tools.verify(&rrd);
        }
        std::fs::remove_file(&rrd).unwrap();
    }
    let out = dir.path().join("eval");
    let ran = gamenav([
        "eval",
        "--worlds",
        root().join("worlds/circle.ron").to_str().unwrap(),
        "--methods",
        "game",
        "game+cbf",
        "orca",
        "hrvo",
        "social-force",
        "--runs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(ran.code, Some(0), "{}", ran.stderr);
    let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    for m in ["game+cbf", "hrvo", "social-force"] {
        assert_eq!(
            runs.lines()
                .filter(|l| l.contains(&format!(",{m},")))
                .count(),
            2,
            "{m}"
        );
    }
    for f in ["summary.md", "contacts.csv", "plan.txt"] {
        assert!(out.join(f).exists(), "{f}");
    }
}
