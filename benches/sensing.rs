//! What sensing the fixed obstacles costs: `cargo bench --bench sensing`.
//!
//! 1. On `worlds/room_map.ron` (a 480 x 280 occupancy image, 10,416 occupied cells), from
//!    2,000 free positions across the floor: the map's 14 merged blocks, the same blocks as
//!    rectangles, and every occupied cell as its own rectangle, each through sensing's
//!    `observe_into` as a run calls it (the obstacle index from
//!    `sensing::OBSTACLE_INDEX_FROM` obstacles on).
//! 2. The obstacle lookups side by side on the same obstacles and positions: every obstacle
//!    checked, and the two structures of `sensing::ObstacleIndex`: the uniform grid
//!    (`ObstacleIndex::grid`: cells of the sensing distance, each listing every obstacle
//!    whose bounding disk grown by that distance touches it) and parry's BVH over the
//!    obstacles' bounding boxes (`ObstacleIndex::tree`); `*` marks the one
//!    `ObstacleIndex::new` picks. On the map, on `intersection.ron`'s 8 wall segments, `dynamic_goal.ron`'s
//!    10 and `obstacle_field.ron`'s 20 obstacles, `swarm_10k.ron`'s 50, and 400 long walls
//!    at random angles. Each lookup must sense the same points in the same order as checking
//!    every obstacle (asserted).
//!
//! 3. The world file's `sensor` options on `room_map.ron` in whole control steps (its 12
//!    robots, 150 steps, the game deciding): as written (everything in range), the line of
//!    sight (`occlusion: Obstacles`), robots hiding too, and a 64-beam LiDAR of the sensing
//!    distance's range, in microseconds per step and against the first.
//!
//! 4. What a map costs, on `room_map.ron` (a PNG), Nav2's `depot.ron` and `warehouse.ron`
//!    (map_server YAML and PGM): loading the world file (reading and decoding the image,
//!    merging the cells, labelling the components), building a simulation (its colliders
//!    and obstacle index), sensing per robot (at the team's positions over a run), and a
//!    whole control step per robot-step (serial, the game deciding, 150 steps).
//!
//! Alternated over 15 rounds; prints the median and the fastest round, in nanoseconds per
//! robot-observation. Under `cargo test` (no `--bench` argument) it makes one short round,
//! as a check that it runs and that the lookups agree.

use gamenav::geom::{Shape, Vec2, v2};
use gamenav::sensing;
use rand::{Rng, SeedableRng};

/// A set of obstacles, positions to sense them from, and the lookups over them.
struct Case {
    name: String,
    obstacles: Vec<Shape>,
    points: Vec<Vec2>,
    range: f64,
    grid: sensing::ObstacleIndex,
    tree: sensing::ObstacleIndex,
    /// Whether `ObstacleIndex::new` picks the grid for these obstacles.
    picks_grid: bool,
}

impl Case {
    fn new(name: &str, obstacles: Vec<Shape>, range: f64, radius: f64, seed: u64) -> Self {
        let (mut lo, mut hi) = (v2(f64::MAX, f64::MAX), v2(f64::MIN, f64::MIN));
        for o in &obstacles {
            let (a, b) = o.aabb();
            lo = lo.inf(&a);
            hi = hi.sup(&b);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::new();
        while points.len() < 2000 {
            let p = v2(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
            if obstacles.iter().all(|o| o.signed_distance(p) > radius) {
                points.push(p);
            }
        }
        Self {
            name: name.into(),
            grid: sensing::ObstacleIndex::grid(&obstacles, range),
            tree: sensing::ObstacleIndex::tree(&obstacles, range),
            picks_grid: sensing::ObstacleIndex::new(&obstacles, range).is_grid(),
            obstacles,
            points,
            range,
        }
    }

    /// The points sensed from `p` into `out`: lookup 0 checks every obstacle, 1 the
    /// index's grid, 2 its BVH.
    fn sense(&self, how: usize, p: Vec2, out: &mut Vec<Vec2>) {
        out.clear();
        let mut sense = |s: &Shape| {
            if let Some(q) = s.sensed_point(p, self.range) {
                out.push(q);
            }
        };
        match how {
            0 => self.obstacles.iter().for_each(sense),
            1 => self
                .grid
                .for_each_candidate(p, |k| sense(&self.obstacles[k as usize])),
            _ => self
                .tree
                .for_each_candidate(p, |k| sense(&self.obstacles[k as usize])),
        }
    }
}

/// Median and fastest of `t`.
fn stats(t: &[f64]) -> (f64, f64) {
    let mut t = t.to_vec();
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[0])
}

fn main() {
    let timing = std::env::args().any(|a| a == "--bench");
    let (rounds, repeats) = if timing { (15, 10) } else { (1, 1) };
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let load = |name: &str| gamenav::world::load(&root.join("worlds").join(name)).expect(name);
    let w = load("room_map.ron");
    let range = w.sensor.range;
    let blocks = w.obstacles.clone();
    let rects: Vec<Shape> = blocks
        .iter()
        .map(|b| match b {
            Shape::Block {
                center,
                half_extents,
            } => Shape::Rect {
                center: *center,
                half_extents: *half_extents,
                angle: 0.0,
            },
            other => other.clone(),
        })
        .collect();
    let grid = gamenav::world::map::read(&root.join("worlds/maps/room_map.png"), 0.65).unwrap();
    let res = 0.05;
    let cells: Vec<Shape> = (0..grid.height)
        .flat_map(|r| (0..grid.width).map(move |c| (c, r)))
        .filter(|&(c, r)| grid.occupied[r * grid.width + c])
        .map(|(c, r)| Shape::Rect {
            center: v2(
                (c as f64 + 0.5) * res,
                ((grid.height - 1 - r) as f64 + 0.5) * res,
            ),
            half_extents: v2(res / 2.0, res / 2.0),
            angle: 0.0,
        })
        .collect();

    // The obstacle sets and positions (the map's blocks first: section 1 senses from its
    // positions too).
    let mut walls_rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let walls: Vec<Shape> = (0..400)
        .map(|_| {
            let a = v2(
                walls_rng.random_range(0.0..60.0),
                walls_rng.random_range(0.0..60.0),
            );
            let t: f64 = walls_rng.random_range(0.0..std::f64::consts::PI);
            let l = walls_rng.random_range(2.0..8.0);
            Shape::Wall {
                a,
                b: a + v2(t.cos(), t.sin()) * l,
                half_thickness: 0.05,
            }
        })
        .collect();
    let field = load("obstacle_field.ron");
    let cross = load("intersection.ron");
    let moving = load("dynamic_goal.ron");
    let swarm = load("swarm_10k.ron");
    let cases = [
        Case::new(
            "room map, 14 blocks",
            blocks.clone(),
            range,
            w.team.radius,
            7,
        ),
        Case::new(
            "room map, 10,416 cells",
            cells.clone(),
            range,
            w.team.radius,
            7,
        ),
        Case::new(
            "intersection, 8 wall segments",
            cross.obstacles.clone(),
            cross.sensor.range,
            cross.team.radius,
            11,
        ),
        Case::new(
            "dynamic_goal, 10 obstacles",
            moving.obstacles.clone(),
            moving.sensor.range,
            moving.team.radius,
            12,
        ),
        Case::new(
            "obstacle_field, 20 disks",
            field.obstacles.clone(),
            field.sensor.range,
            field.team.radius,
            8,
        ),
        Case::new(
            "swarm_10k, 50 obstacles",
            swarm.obstacles.clone(),
            swarm.sensor.range,
            swarm.team.radius,
            9,
        ),
        Case::new("400 walls at random angles", walls, 2.0, 0.2, 10),
    ];

    // 1. Sensing as a run does it, on the map world.
    let settings: [(&str, &[Shape]); 3] = [
        ("map blocks", &blocks),
        ("the same blocks as rectangles", &rects),
        ("every cell a rectangle", &cells),
    ];
    let points = &cases[0].points;
    let indices: Vec<Option<sensing::ObstacleIndex>> = settings
        .iter()
        .map(|(_, o)| {
            (o.len() >= sensing::OBSTACLE_INDEX_FROM).then(|| sensing::ObstacleIndex::new(o, range))
        })
        .collect();
    let observe = |k: usize, p: Vec2, obs: &mut gamenav::controller::Observation| {
        sensing::observe_into(
            &[p],
            &[Vec2::zeros()],
            &[],
            settings[k].1,
            &[],
            indices[k].as_ref(),
            0,
            w.goal.at(0.0).0,
            None,
            range,
            obs,
        );
    };
    // The blocks sense the same points as the same rectangles.
    let mut obs = gamenav::controller::Observation::default();
    let mut sensed = [0usize; 3];
    for &p in points {
        observe(0, p, &mut obs);
        let a = obs.obstacles.clone();
        observe(1, p, &mut obs);
        assert_eq!(a, obs.obstacles, "at {p:?}");
        sensed[0] += a.len();
        sensed[1] += obs.obstacles.len();
        observe(2, p, &mut obs);
        sensed[2] += obs.obstacles.len();
    }
    let mut times = vec![Vec::new(); settings.len()];
    for round in 0..settings.len() * rounds {
        let k = round % settings.len();
        let start = std::time::Instant::now();
        for _ in 0..repeats {
            for &p in points {
                observe(k, p, &mut obs);
            }
        }
        times[k].push(start.elapsed().as_nanos() as f64 / (repeats * points.len()) as f64);
    }

    // 2. The lookups side by side.
    let (mut want, mut got) = (Vec::new(), Vec::new());
    for case in &cases {
        for &p in &case.points {
            case.sense(0, p, &mut want);
            for how in 1..3 {
                case.sense(how, p, &mut got);
                assert_eq!(want, got, "{} (lookup {how}) at {p:?}", case.name);
            }
        }
    }
    let mut lookup_times = vec![[Vec::new(), Vec::new(), Vec::new()]; cases.len()];
    let mut out = Vec::new();
    for round in 0..3 * rounds {
        let how = round % 3;
        for (c, case) in cases.iter().enumerate() {
            // One pass over the points for the thousands of cells.
            let reps = if case.obstacles.len() > 1000 {
                1
            } else {
                repeats
            };
            let start = std::time::Instant::now();
            for _ in 0..reps {
                for &p in &case.points {
                    case.sense(how, p, &mut out);
                }
            }
            lookup_times[c][how]
                .push(start.elapsed().as_nanos() as f64 / (reps * case.points.len()) as f64);
        }
    }

    println!(
        "sensing on room_map.ron, {} positions, {rounds} rounds of {repeats} (ns per robot-observation):",
        points.len()
    );
    for (k, (name, o)) in settings.iter().enumerate() {
        let (median, fastest) = stats(&times[k]);
        println!(
            "  {name:<32} {:>6} obstacles, {:>5.1} sensed per robot: median {median:>8.0}, fastest {fastest:>8.0}",
            o.len(),
            sensed[k] as f64 / points.len() as f64,
        );
    }
    println!(
        "obstacle lookups (ns per robot-observation, median / fastest; grid and BVH against checking each):"
    );
    println!(
        "  {:<30} {:>7} {:>17} {:>17} {:>17} {:>10}",
        "obstacles", "sensed", "each checked", "grid", "BVH", "BVH/grid"
    );
    for (c, case) in cases.iter().enumerate() {
        let mut n = 0;
        for &p in &case.points {
            case.sense(0, p, &mut out);
            n += out.len();
        }
        let s: Vec<(f64, f64)> = lookup_times[c].iter().map(|t| stats(t)).collect();
        println!(
            "  {:<30} {:>7.1} {:>8.0} / {:>6.0} {:>8.0} / {:>6.0}{} {:>8.0} / {:>6.0}{} {:>9.2}",
            case.name,
            n as f64 / case.points.len() as f64,
            s[0].0,
            s[0].1,
            s[1].0,
            s[1].1,
            if case.picks_grid { "*" } else { " " },
            s[2].0,
            s[2].1,
            if case.picks_grid { " " } else { "*" },
            s[2].0 / s[1].0
        );
    }

    // 3. The sensor's options in whole steps.
    let variants: Vec<(&str, gamenav::world::World)> = {
        use gamenav::world::schema::Occlusion;
        let mut base = load("room_map.ron");
        base.stop_at_goal = false;
        let with = |f: &dyn Fn(&mut gamenav::world::World)| {
            let mut w = base.clone();
            f(&mut w);
            w
        };
        vec![
            ("everything in range", base.clone()),
            (
                "line of sight",
                with(&|w| w.sensor.occlusion = Occlusion::Obstacles),
            ),
            (
                "line of sight, robots too",
                with(&|w| w.sensor.occlusion = Occlusion::ObstaclesAndRobots),
            ),
            (
                "64-beam LiDAR",
                with(&|w| {
                    w.sensor.lidar = Some(gamenav::world::Lidar {
                        rays: 64,
                        range: w.sensor.range,
                        fov: std::f64::consts::TAU,
                        noise: 0.0,
                        points: 16,
                    })
                }),
            ),
        ]
    };
    let steps = if timing { 150 } else { 10 };
    let mut step_times = vec![Vec::new(); variants.len()];
    for round in 0..variants.len() * rounds {
        let k = round % variants.len();
        let mut sim = gamenav::sim::Simulation::builder(variants[k].1.clone())
            .schedule(gamenav::sim::Schedule::Serial)
            .steps(steps)
            .build()
            .unwrap();
        let start = std::time::Instant::now();
        sim.run_for(steps).unwrap();
        step_times[k].push(start.elapsed().as_nanos() as f64 / 1e3 / steps as f64);
    }
    println!(
        "the sensor's options on room_map.ron, {steps} steps, serial (microseconds per step):"
    );
    let first = stats(&step_times[0]).0;
    for (k, (name, _)) in variants.iter().enumerate() {
        let (median, fastest) = stats(&step_times[k]);
        println!(
            "  {name:<28} median {median:>8.1}, fastest {fastest:>8.1}, {:>5.2}x",
            median / first
        );
    }
    // 4. What a map costs.
    let maps = ["room_map.ron", "depot.ron", "warehouse.ron"];
    let mut costs = vec![[Vec::new(), Vec::new(), Vec::new(), Vec::new()]; maps.len()];
    for round in 0..maps.len() * rounds {
        let k = round % maps.len();
        let start = std::time::Instant::now();
        let mut world = load(maps[k]);
        costs[k][0].push(start.elapsed().as_secs_f64() * 1e3);
        world.stop_at_goal = false;
        let start = std::time::Instant::now();
        let mut sim = gamenav::sim::Simulation::builder(world.clone())
            .schedule(gamenav::sim::Schedule::Serial)
            .steps(steps)
            .build()
            .unwrap();
        costs[k][1].push(start.elapsed().as_secs_f64() * 1e3);
        let start = std::time::Instant::now();
        sim.run_for(steps).unwrap();
        let robots = world.robot_count() as f64;
        costs[k][3].push(start.elapsed().as_nanos() as f64 / 1e3 / (steps as f64 * robots));
        // Sensing alone, at the positions the team passed through.
        let index = (world.obstacles.len() >= sensing::OBSTACLE_INDEX_FROM)
            .then(|| sensing::ObstacleIndex::new(&world.obstacles, world.sensor.range));
        let positions: Vec<Vec2> = sim.positions().to_vec();
        let velocities = vec![Vec2::zeros(); positions.len()];
        let mut obs = gamenav::controller::Observation::default();
        let start = std::time::Instant::now();
        for _ in 0..repeats * 20 {
            for i in 0..positions.len() {
                sensing::observe_into(
                    &positions,
                    &velocities,
                    &[],
                    &world.obstacles,
                    &world.obstacle_groups,
                    index.as_ref(),
                    i,
                    world.goal.at(0.0).0,
                    None,
                    world.sensor.range,
                    &mut obs,
                );
                std::hint::black_box(&obs);
            }
        }
        costs[k][2].push(
            start.elapsed().as_nanos() as f64 / 1e3 / (repeats * 20 * positions.len()) as f64,
        );
    }
    println!(
        "what a map costs (medians; load and build in ms, sensing and the step in microseconds):"
    );
    println!(
        "  {:<14} {:>9} {:>6} {:>10} {:>8} {:>8} {:>14} {:>14}",
        "world",
        "cells",
        "blocks",
        "components",
        "load",
        "build",
        "sensing/robot",
        "step/robot-step"
    );
    for (k, name) in maps.iter().enumerate() {
        let w = load(name);
        let m = &w.maps[0];
        println!(
            "  {:<14} {:>9} {:>6} {:>10} {:>8.2} {:>8.2} {:>14.2} {:>14.2}",
            name.trim_end_matches(".ron"),
            m.grid.width * m.grid.height,
            m.obstacles.len(),
            m.components,
            stats(&costs[k][0]).0,
            stats(&costs[k][1]).0,
            stats(&costs[k][2]).0,
            stats(&costs[k][3]).0,
        );
    }
}
