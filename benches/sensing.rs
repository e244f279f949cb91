//! What sensing costs on a map world: `cargo bench --bench sensing` senses the obstacles of
//! `worlds/room_map.ron` (a 480 x 280 occupancy image, 10,416 occupied cells) from 2,000
//! free positions across the floor, three ways side by side, alternated over 15 rounds:
//! the map's merged blocks (parry's queries, as the world loads them), the same blocks as
//! hand-written rectangles, and every occupied cell as its own rectangle (through the
//! obstacle grid). It prints the median and fastest round of each, in nanoseconds per
//! robot-observation, and checks that the first two sense the same points. Under
//! `cargo test` (no `--bench` argument) it makes one short round, as a check that it runs.

use gamenav::geom::{Shape, Vec2, v2};
use gamenav::sensing;
use rand::{Rng, SeedableRng};

fn main() {
    let timing = std::env::args().any(|a| a == "--bench");
    let (rounds, repeats) = if timing { (15, 20) } else { (1, 1) };
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let w = gamenav::world::load(&root.join("worlds/room_map.ron")).expect("room_map.ron");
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
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut points: Vec<Vec2> = Vec::new();
    while points.len() < 2000 {
        let p = v2(rng.random_range(0.3..23.7), rng.random_range(0.3..13.7));
        if blocks.iter().all(|o| o.signed_distance(p) > w.team.radius) {
            points.push(p);
        }
    }
    let range = w.sensor.range;
    let settings: [(&str, &[Shape]); 3] = [
        ("map blocks (parry)", &blocks),
        ("the same blocks as rectangles", &rects),
        ("every cell a rectangle", &cells),
    ];
    let indices: Vec<Option<sensing::ObstacleIndex>> = settings
        .iter()
        .map(|(_, o)| {
            (o.len() >= sensing::OBSTACLE_INDEX_FROM).then(|| sensing::ObstacleIndex::new(o, range))
        })
        .collect();
    let sense = |k: usize, p: Vec2, obs: &mut gamenav::controller::Observation| {
        sensing::observe_into(
            &[p],
            &[Vec2::zeros()],
            &[],
            settings[k].1,
            indices[k].as_ref(),
            0,
            w.goal.at(0.0).0,
            None,
            range,
            obs,
        );
    };
    // The blocks sense the same points through parry as through the rectangles' own
    // queries (to f32 rounding at the blocks' scale).
    let mut obs = gamenav::controller::Observation::default();
    let mut sensed = [0usize; 3];
    for &p in &points {
        sense(0, p, &mut obs);
        let a = obs.obstacles.clone();
        sense(1, p, &mut obs);
        assert_eq!(a.len(), obs.obstacles.len(), "at {p:?}");
        for (x, y) in a.iter().zip(&obs.obstacles) {
            assert!((x - y).norm() < 1e-5, "at {p:?}: {x:?} vs {y:?}");
        }
        sensed[0] += a.len();
        sensed[1] += obs.obstacles.len();
        sense(2, p, &mut obs);
        sensed[2] += obs.obstacles.len();
    }
    let mut times = vec![Vec::new(); settings.len()];
    for round in 0..settings.len() * rounds {
        let k = round % settings.len();
        let start = std::time::Instant::now();
        for _ in 0..repeats {
            for &p in &points {
                sense(k, p, &mut obs);
            }
        }
        let per = start.elapsed().as_nanos() as f64 / (repeats * points.len()) as f64;
        times[k].push(per);
    }
    println!(
        "sensing on room_map.ron, {} positions, {rounds} rounds of {repeats} (ns per robot-observation):",
        points.len()
    );
    for (k, (name, o)) in settings.iter().enumerate() {
        let mut t = times[k].clone();
        t.sort_by(f64::total_cmp);
        println!(
            "  {name:<32} {:>6} obstacles, {:>5.1} sensed per robot: median {:>8.0}, fastest {:>8.0}",
            o.len(),
            sensed[k] as f64 / points.len() as f64,
            t[t.len() / 2],
            t[0]
        );
    }
}
