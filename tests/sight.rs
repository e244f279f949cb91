//! Line of sight and field of view (the world file's `sensor` section): what a robot senses
//! across a wall, a map cell and another robot, and inside or outside its field of view;
//! and that a run with them keeps its invariants and its determinism.

mod common;

use gamenav::geom::Vec2;
use gamenav::sim::Simulation;
use gamenav::world::{self, World};

/// Two robots 2 m apart on either side of `between` (an obstacle line of the world file),
/// with a `sensor` section.
fn facing_pair(between: &str, sensor: &str, dir: &std::path::Path) -> World {
    let text = format!(
        r#"World(
    name: "pair",
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 50, stop_at_goal: false),
    team: (start: Positions([(-1.0, 0.0), (1.0, 0.0)]), radius: 0.25, mass: 5.0, max_speed: 1.0,
           max_acceleration: 3.0),
    goal: Fixed((0.0, 5.0)),
    reach_threshold: 0.5,
    obstacles: [{between}],
    controller: (alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
                 sensing_distance: 3.5),
    sensor: {sensor},
)"#
    );
    let path = dir.join("pair.ron");
    std::fs::write(&path, text).unwrap();
    world::load(&path).unwrap()
}

fn observation(w: World, robot: usize) -> gamenav::controller::Observation {
    Simulation::builder(w).build().unwrap().observation(robot)
}

const WALL: &str = "Wall(points: [(0.0, -2.0), (0.0, 2.0)], thickness: 0.2)";

#[test]
fn robots_across_a_wall_sense_each_other_only_without_occlusion() {
    let dir = common::tempdir().unwrap();
    let through = observation(facing_pair(WALL, "(occlusion: None)", dir.path()), 0);
    assert_eq!(through.neighbours, vec![Vec2::new(1.0, 0.0)]);
    let blocked = observation(facing_pair(WALL, "(occlusion: Obstacles)", dir.path()), 0);
    assert!(blocked.neighbours.is_empty(), "{:?}", blocked.neighbours);
    assert!(blocked.neighbour_velocities.is_empty());
    // The wall itself is still seen: its nearest point, which nothing hides.
    assert_eq!(blocked.obstacles.len(), 1);
    assert!((blocked.obstacles[0] - Vec2::new(-0.1, 0.0)).norm() < 1e-9);
    // Robot 1 the same from its side.
    let other = observation(facing_pair(WALL, "(occlusion: Obstacles)", dir.path()), 1);
    assert!(other.neighbours.is_empty());
}

#[test]
fn robots_across_a_map_cell_sense_each_other_only_without_occlusion() {
    let dir = common::tempdir().unwrap();
    // A map 4 m x 4 m of 10 cm cells, its origin at (-2, -2): one column of occupied cells
    // at x in [-0.1, 0.1], y in [-1, 1].
    common::write_png(&dir.path().join("cell.png"), 40, 40, |c, r| {
        let x = -2.0 + (c as f64 + 0.5) * 0.1;
        let y = 2.0 - (r as f64 + 0.5) * 0.1;
        if x.abs() < 0.1 && y.abs() < 1.0 {
            0
        } else {
            255
        }
    });
    let map = r#"Map(image: "cell.png", resolution: 0.1, origin: (-2.0, -2.0), threshold: 0.5)"#;
    let through = observation(facing_pair(map, "(occlusion: None)", dir.path()), 0);
    assert_eq!(through.neighbours.len(), 1);
    let blocked = observation(facing_pair(map, "(occlusion: Obstacles)", dir.path()), 0);
    assert!(blocked.neighbours.is_empty(), "{:?}", blocked.neighbours);
    assert!(
        !blocked.obstacles.is_empty(),
        "the cells facing the robot are seen"
    );
    // Every obstacle point seen lies on the robot's side of the cells.
    assert!(
        blocked.obstacles.iter().all(|q| q.x < 0.0),
        "{:?}",
        blocked.obstacles
    );
    assert!(through.obstacles.len() >= blocked.obstacles.len());
}

#[test]
fn a_robot_hides_the_robot_behind_it_only_with_robot_occlusion() {
    let dir = common::tempdir().unwrap();
    let text = |occlusion: &str| {
        format!(
            r#"World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 50),
    team: (start: Positions([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (1.0, 1.5)]), radius: 0.25,
           mass: 5.0, max_speed: 1.0, max_acceleration: 3.0),
    goal: Fixed((0.0, 5.0)),
    reach_threshold: 0.5,
    controller: (alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
                 sensing_distance: 3.5),
    sensor: (occlusion: {occlusion}),
)"#
        )
    };
    let path = dir.path().join("line.ron");
    std::fs::write(&path, text("Obstacles")).unwrap();
    let obs = observation(world::load(&path).unwrap(), 0);
    assert_eq!(obs.neighbours.len(), 3, "{:?}", obs.neighbours);
    std::fs::write(&path, text("ObstaclesAndRobots")).unwrap();
    let obs = observation(world::load(&path).unwrap(), 0);
    // Robot 2, straight behind robot 1, is hidden; robot 3, off the line, is not.
    assert_eq!(
        obs.neighbours,
        vec![Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.5)],
        "{:?}",
        obs.neighbours
    );
}

#[test]
fn the_field_of_view_is_about_where_the_robot_faces() {
    let dir = common::tempdir().unwrap();
    // Holonomic robots at rest face their goal, (0, 5): straight up. With a 90 degree field
    // of view neither sees the other (each is at 90 degrees from its goal direction)...
    let w = facing_pair("", "(fov_deg: 90)", dir.path());
    assert!(observation(w, 0).neighbours.is_empty());
    // ...with 181 degrees each does.
    let w = facing_pair("", "(fov_deg: 181)", dir.path());
    assert_eq!(observation(w, 0).neighbours.len(), 1);
    // Moving, a robot faces its direction of motion: robot 0 driven towards robot 1 sees it
    // after a few steps, and robot 1 (at rest, facing up) still does not see robot 0.
    let w = facing_pair("", "(fov_deg: 90)", dir.path());
    let mut sim = Simulation::builder(w).build().unwrap();
    for _ in 0..5 {
        sim.set_action(0, Vec2::new(0.5, 0.0)).unwrap();
        sim.set_action(1, Vec2::zeros()).unwrap();
        sim.step().unwrap();
    }
    assert_eq!(sim.observation(0).neighbours.len(), 1);
    assert!(sim.observation(1).neighbours.is_empty());
}

#[test]
fn a_field_of_view_out_of_range_is_refused_naming_the_field() {
    let dir = common::tempdir().unwrap();
    for bad in ["(fov_deg: 0)", "(fov_deg: 361)", "(fov_deg: -10)"] {
        let path = dir.path().join("bad.ron");
        let text = std::fs::read_to_string(common::root().join("worlds/doorway.ron"))
            .unwrap()
            .replace(
                "sensor: (occlusion: None, fov_deg: 360)",
                &format!("sensor: {bad}"),
            );
        std::fs::write(&path, text).unwrap();
        let e = world::load(&path).unwrap_err().to_string();
        assert!(e.contains("sensor.fov_deg"), "{e}");
    }
    let path = dir.path().join("bad.ron");
    let text = std::fs::read_to_string(common::root().join("worlds/doorway.ron"))
        .unwrap()
        .replace("occlusion: None", "occlusion: Walls");
    std::fs::write(&path, text).unwrap();
    let e = world::load(&path).unwrap_err().to_string();
    assert!(e.contains("Walls"), "{e}");
}

#[test]
fn runs_with_occlusion_keep_their_invariants_and_are_deterministic() {
    for name in ["doorway", "room_map"] {
        let path = common::root().join(format!("worlds/{name}.ron"));
        let text = std::fs::read_to_string(&path).unwrap().replace(
            "sensor: (occlusion: None, fov_deg: 360)",
            "sensor: (occlusion: ObstaclesAndRobots, fov_deg: 200)",
        );
        assert!(text.contains("ObstaclesAndRobots"));
        let run = |text: &str| {
            let w = world::parse(text, &path).unwrap();
            let r = w.team.radius;
            let v_max = w.team.max_speed;
            let mut sim = Simulation::builder(w)
                .noise(0.1)
                .steps(300)
                .build()
                .unwrap();
            let mut hash = gamenav::files::Fnv1a::default();
            let mut seen_fewer = false;
            while sim.end().is_none() {
                sim.step().unwrap();
                let f = sim.frame();
                hash.write_frame(f.positions, f.velocities);
                for (i, p) in f.positions.iter().enumerate() {
                    assert!(p.x.is_finite() && p.y.is_finite());
                    assert!(f.velocities[i].norm() <= v_max * 1.05);
                    for q in &f.positions[i + 1..] {
                        assert!((p - q).norm() > 2.0 * r - 0.05, "{name}: robots overlap");
                    }
                }
                let n = f.positions.len();
                seen_fewer |=
                    (0..n).any(|i| sim.observation(i).neighbours.len() < f.neighbours.of(i).len());
            }
            (hash.0, seen_fewer)
        };
        let (a, fewer) = run(&text);
        let (b, _) = run(&text);
        assert_eq!(a, b, "{name}: not deterministic");
        assert!(fewer, "{name}: occlusion hid no neighbour in the whole run");
        let original = std::fs::read_to_string(&path).unwrap();
        assert_ne!(run(&original).0, a, "{name}: occlusion changed nothing");
    }
}

/// obstacle_field.ron with `sensor` replaced by `sensor` (its 12 robots in a 4 x 3 grid
/// 1.5 m apart: each senses several others).
fn field_with(sensor: &str) -> World {
    let path = common::root().join("worlds/obstacle_field.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    let i = text.rfind(')').unwrap();
    let text = format!("{}    sensor: {sensor},\n{}", &text[..i], &text[i..]);
    world::parse(&text, &path).unwrap()
}

#[test]
fn dropout_misses_neighbours_at_its_rate_reproducibly() {
    let count = |w: World| {
        let mut sim = Simulation::builder(w).steps(200).build().unwrap();
        let (mut seen, mut in_range) = (0usize, 0usize);
        let mut rows = Vec::new();
        while sim.end().is_none() {
            let n = sim.positions().len();
            let r: Vec<usize> = (0..n).map(|i| sim.frame().neighbours.of(i).len()).collect();
            for (i, &k) in r.iter().enumerate() {
                let o = sim.observation(i);
                assert!(o.neighbours.len() <= k);
                seen += o.neighbours.len();
                in_range += k;
                rows.push(o.neighbours);
            }
            sim.step().unwrap();
        }
        (seen as f64 / in_range as f64, in_range, rows)
    };
    let (all, n, _) = count(field_with("(dropout: 0.0)"));
    assert_eq!(all, 1.0);
    let (kept, m, a) = count(field_with("(dropout: 0.3)"));
    assert!(m > 1000, "{m}");
    // 0.7 kept, within 5 standard deviations of the binomial.
    let sd = (0.3 * 0.7 / m as f64).sqrt();
    assert!(
        (kept - 0.7).abs() < 5.0 * sd + 0.01,
        "kept {kept} of {m} (n {n})"
    );
    let (_, _, b) = count(field_with("(dropout: 0.3)"));
    assert_eq!(a, b, "dropout draws are not reproducible");
}

#[test]
fn latency_senses_the_neighbours_where_they_were() {
    let w = field_with("(latency: 3)");
    let mut sim = Simulation::builder(w).build().unwrap();
    let mut history: Vec<Vec<Vec2>> = Vec::new();
    for step in 0..30u64 {
        history.push(sim.positions().to_vec());
        let o = sim.observation(5);
        // Its own position is current; its neighbours are where they were 3 steps ago (or
        // at the start, before 3 steps).
        assert_eq!(o.position, sim.positions()[5]);
        let then = &history[step.saturating_sub(3) as usize];
        for q in &o.neighbours {
            assert!(
                then.iter().any(|p| p == q),
                "step {step}: {q:?} not a position of then"
            );
        }
        if step >= 4 {
            let now = sim.positions();
            assert!(
                o.neighbours.iter().all(|q| !now.contains(q)),
                "step {step}: a neighbour sensed where it is now"
            );
        }
        sim.step().unwrap();
    }
}

#[test]
fn range_and_bearing_noise_have_their_standard_deviations() {
    let w = field_with("(range_noise: 0.1, bearing_noise_deg: 2.0)");
    let mut sim = Simulation::builder(w).build().unwrap();
    let (mut dr, mut db) = (Vec::new(), Vec::new());
    for _ in 0..40 {
        let n = sim.positions().len();
        for i in 0..n {
            let o = sim.observation(i);
            assert_eq!(o.neighbours.len(), sim.frame().neighbours.of(i).len());
            let p = o.position;
            for (q, &j) in o.neighbours.iter().zip(sim.frame().neighbours.of(i)) {
                let t = sim.positions()[j as usize] - p;
                let d = q - p;
                dr.push(d.norm() - t.norm());
                let mut a = d.y.atan2(d.x) - t.y.atan2(t.x);
                if a > std::f64::consts::PI {
                    a -= std::f64::consts::TAU;
                } else if a < -std::f64::consts::PI {
                    a += std::f64::consts::TAU;
                }
                db.push(a.to_degrees());
            }
        }
        sim.step().unwrap();
    }
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
    };
    assert!(dr.len() > 1000, "{}", dr.len());
    assert!((sd(&dr) - 0.1).abs() < 0.01, "range sd {}", sd(&dr));
    assert!((sd(&db) - 2.0).abs() < 0.2, "bearing sd {}", sd(&db));
}

#[test]
fn bad_fault_values_are_refused_naming_the_field() {
    let path = common::root().join("worlds/obstacle_field.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    let i = text.rfind(')').unwrap();
    for (sensor, field) in [
        ("(dropout: 1.0)", "sensor.dropout"),
        ("(dropout: -0.1)", "sensor.dropout"),
        ("(latency: 101)", "sensor.latency"),
        ("(range_noise: -1.0)", "sensor.range_noise"),
        ("(bearing_noise_deg: -1.0)", "sensor.bearing_noise_deg"),
    ] {
        let t = format!("{}    sensor: {sensor},\n{}", &text[..i], &text[i..]);
        let e = world::parse(&t, &path).unwrap_err().to_string();
        assert!(e.contains(field), "{sensor}: {e}");
    }
}

#[test]
fn every_schedule_gives_the_same_frames_with_every_sensor_option() {
    use gamenav::sim::Schedule;
    let sensor = "(occlusion: ObstaclesAndRobots, fov_deg: 270, dropout: 0.2, latency: 2, \
                  range_noise: 0.05, bearing_noise_deg: 1.0, \
                  lidar: (rays: 32, range: 4.0, noise: 0.01, points: 8))";
    let hash = |schedule: Schedule| {
        let mut sim = Simulation::builder(field_with(sensor))
            .noise(0.1)
            .steps(80)
            .schedule(schedule)
            .build()
            .unwrap();
        let mut h = gamenav::files::Fnv1a::default();
        while sim.end().is_none() {
            let f = sim.step().unwrap();
            h.write_frame(f.positions, f.velocities);
        }
        h.0
    };
    let serial = hash(Schedule::Serial);
    for s in Schedule::ALL {
        assert_eq!(hash(s), serial, "{s:?}");
    }
}

/// One robot at the origin heading for (10, 0) (so facing +x), a wall whose face is at
/// x = 1.9, another robot at (0, 1.5), and `sensor`.
fn lidar_world(sensor: &str, dir: &std::path::Path) -> World {
    let text = format!(
        r#"World(
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 50, stop_at_goal: false),
    team: (start: Positions([(0.0, 0.0), (0.0, 1.5)]), radius: 0.25, mass: 5.0, max_speed: 1.0,
           max_acceleration: 3.0),
    goal: PerRobot([(10.0, 0.0), (10.0, 1.5)]),
    reach_threshold: 0.5,
    obstacles: [Wall(points: [(2.0, -5.0), (2.0, 5.0)], thickness: 0.2)],
    controller: (alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
                 sensing_distance: 3.5),
    sensor: {sensor},
)"#
    );
    let path = dir.join("lidar.ron");
    std::fs::write(&path, text).unwrap();
    world::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_lidar_scan_measures_the_ranges_to_walls_and_robots() {
    let dir = common::tempdir().unwrap();
    let w = lidar_world("(lidar: (rays: 8, range: 5.0, points: 8))", dir.path());
    let o = observation(w, 0);
    assert_eq!(o.scan.len(), 8);
    assert!(o.scan_start.abs() < 1e-12, "{}", o.scan_start);
    assert!((o.scan_step - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    let diag = 1.9 / std::f64::consts::FRAC_PI_4.cos();
    let expect = [
        1.9,
        diag,
        1.25, // the other robot, 1.5 m up, radius 0.25
        f64::INFINITY,
        f64::INFINITY,
        f64::INFINITY,
        f64::INFINITY,
        diag,
    ];
    for (k, (r, e)) in o.scan.iter().zip(expect).enumerate() {
        assert!(
            (r == &e) || (r - e).abs() < 1e-9,
            "beam {k}: {r} against {e} ({:?})",
            o.scan
        );
    }
    // The obstacles are the scan's wall returns (one per sector of one beam), not the robot.
    assert_eq!(o.obstacles.len(), 3, "{:?}", o.obstacles);
    assert!(
        o.obstacles.iter().all(|q| (q.x - 1.9).abs() < 1e-9),
        "{:?}",
        o.obstacles
    );
    assert_eq!(o.obstacle_shapes.len(), 3);
    // The neighbour is still sensed as a detection.
    assert_eq!(o.neighbours, vec![Vec2::new(0.0, 1.5)]);
    // Fewer sectors: the nearest return of each (beam 0 in the first half, nothing but beams
    // 7's wall in the second: two points).
    let w = lidar_world("(lidar: (rays: 8, range: 5.0, points: 2))", dir.path());
    let o = observation(w, 0);
    assert_eq!(o.obstacles.len(), 2, "{:?}", o.obstacles);
    assert!((o.obstacles[0] - Vec2::new(1.9, 0.0)).norm() < 1e-9);
}

#[test]
fn a_narrow_lidar_looks_ahead_and_its_noise_is_reproducible() {
    let dir = common::tempdir().unwrap();
    let w = lidar_world(
        "(lidar: (rays: 5, range: 5.0, fov_deg: 40, points: 5))",
        dir.path(),
    );
    let o = observation(w, 0);
    // Beams at -16, -8, 0, 8, 16 degrees: all meet the wall.
    assert!(
        (o.scan_start + 16f64.to_radians()).abs() < 1e-12,
        "{}",
        o.scan_start
    );
    for (k, r) in o.scan.iter().enumerate() {
        let a = o.scan_start + o.scan_step * k as f64;
        assert!((r - 1.9 / a.cos()).abs() < 1e-9, "beam {k}: {r}");
    }
    let noisy = "(lidar: (rays: 64, range: 5.0, noise: 0.02))";
    let a = observation(lidar_world(noisy, dir.path()), 0);
    let b = observation(lidar_world(noisy, dir.path()), 0);
    let exact = observation(
        lidar_world("(lidar: (rays: 64, range: 5.0))", dir.path()),
        0,
    );
    assert_eq!(a.scan, b.scan);
    let diffs: Vec<f64> = a
        .scan
        .iter()
        .zip(&exact.scan)
        .filter(|(x, _)| x.is_finite())
        .map(|(x, y)| x - y)
        .collect();
    assert!(diffs.len() > 20 && diffs.iter().any(|d| *d != 0.0));
    assert!(diffs.iter().all(|d| d.abs() < 0.02 * 6.0), "{diffs:?}");
}

#[test]
fn bad_lidars_are_refused_naming_the_field() {
    let dir = common::tempdir().unwrap();
    for (sensor, field) in [
        ("(lidar: (rays: 8, range: 0.0))", "sensor.lidar.range"),
        ("(lidar: (rays: 8, fov_deg: 400))", "sensor.lidar.fov_deg"),
        ("(lidar: (rays: 8, points: 9))", "sensor.lidar.points"),
        ("(lidar: (rays: 5000))", "sensor.lidar.rays"),
        ("(lidar: (rays: 8, noise: -1.0))", "sensor.lidar.noise"),
    ] {
        let text = std::fs::read_to_string(common::root().join("worlds/doorway.ron"))
            .unwrap()
            .replace(
                "sensor: (occlusion: None, fov_deg: 360)",
                &format!("sensor: {sensor}"),
            );
        let path = dir.path().join("bad.ron");
        std::fs::write(&path, text).unwrap();
        let e = world::load(&path).unwrap_err().to_string();
        assert!(e.contains(field), "{sensor}: {e}");
    }
}

#[test]
fn room_map_with_a_lidar_runs_and_records_its_scans() {
    let dir = common::tempdir().unwrap();
    let path = common::root().join("worlds/room_map.ron");
    let text = std::fs::read_to_string(&path).unwrap().replace(
        "sensor: (occlusion: None, fov_deg: 360)",
        "sensor: (lidar: (rays: 64, range: 4.0))",
    );
    let w = world::parse(&text, &path).unwrap();
    let rrd = dir.path().join("lidar.rrd");
    let mut rec = gamenav::record::Recorder::create(
        &rrd,
        &w,
        &gamenav::record::RecordOptions::for_team(w.robot_count()),
    )
    .unwrap();
    let mut summary = gamenav::summary::Summary::default();
    Simulation::builder(w)
        .observer(&mut summary)
        .observer(&mut rec)
        .steps(120)
        .run()
        .unwrap()
        .ok()
        .unwrap();
    drop(rec);
    assert!(summary.stats.steps > 0);
    let Some(tools) = common::rerun_tools() else {
        return;
    };
    tools.verify(&rrd);
    let frames = tools.entity_rows(&rrd, "/world/lidar");
    assert_eq!(
        frames,
        summary.stats.steps + 1,
        "one scan drawing per frame"
    );
}
