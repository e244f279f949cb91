//! The cost of one robot's game, without physics or scheduling: `cargo bench --bench game
//! [-- N]` takes the observations of the N-robot bench swarm (default 1,000) at step 30 and
//! times the game controller's decision on each, 15 rounds of 10 of each of three settings,
//! alternated: as shipped (the estimated neighbour strategies kept and the Nash gap
//! measured), without the gap, and without either; prints the median and the fastest round
//! of each, in nanoseconds per decision. Under `cargo test` (no
//! `--bench` argument) it makes one short round of each, as a check that it still runs.

use gamenav::controller::game::{GameController, GameDiagnostics};
use gamenav::controller::{Controller, Observation};
use gamenav::sim::{Flow, Frame, Observer, RunInfo, Simulation};

/// Every robot's observation at one frame.
struct Grab {
    at: u64,
    observations: Vec<Observation>,
}

impl Observer for Grab {
    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        let w = run.world;
        if f.step == self.at {
            for i in 0..f.positions.len() {
                self.observations.push(gamenav::sensing::observe(
                    f.positions,
                    f.velocities,
                    f.neighbours.of(i),
                    &w.obstacles,
                    i,
                    f.goal,
                    w.goal.per_robot(),
                    w.sensor.range,
                ));
            }
        }
        Ok(Flow::Continue)
    }
}

fn main() {
    let timing = std::env::args().any(|a| a == "--bench");
    let n: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(if timing { 1000 } else { 100 });
    let (rounds, per_round) = if timing { (15, 10) } else { (1, 1) };
    let w = gamenav::bench::swarm_world(n).expect("the bench swarm");
    let mut grab = Grab {
        at: 30,
        observations: Vec::new(),
    };
    Simulation::builder(w.clone())
        .steps(grab.at)
        .observer(&mut grab)
        .run()
        .expect("the run");
    let shipped = GameController::new(w.game.clone(), w.control_period, w.team.max_speed);
    let settings = [
        ("as shipped", shipped.clone()),
        (
            "without the gap",
            GameController {
                measure_gap: false,
                ..shipped.clone()
            },
        ),
        (
            "without the gap and the estimates",
            GameController {
                measure_gap: false,
                keep_estimates: false,
                ..shipped
            },
        ),
    ];
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let mut times = vec![Vec::new(); settings.len()];
    for round in 0..settings.len() * rounds {
        let k = round % settings.len();
        let controller = &settings[k].1;
        let start = std::time::Instant::now();
        for _ in 0..per_round {
            for o in &grab.observations {
                let d = controller.decide(o, &mut rng);
                assert!(gamenav::geom::finite(d.velocity), "non-finite velocity");
                match d.diagnostics::<GameDiagnostics>() {
                    Some(g) => {
                        assert_eq!(
                            g.estimates.len(),
                            if controller.keep_estimates {
                                o.neighbours.len()
                            } else {
                                0
                            }
                        );
                        assert_eq!(g.nash_gap.is_some(), controller.measure_gap);
                    }
                    // Without the gap and the estimates the game reports nothing.
                    None => assert!(
                        !controller.keep_estimates && !controller.measure_gap,
                        "a game with diagnostics on left out its report"
                    ),
                }
                std::hint::black_box(d);
            }
        }
        let decisions = (per_round * grab.observations.len()) as f64;
        times[k].push(start.elapsed().as_secs_f64() / decisions * 1e9);
    }
    for t in &mut times {
        t.sort_by(f64::total_cmp);
    }
    let neighbours = grab
        .observations
        .iter()
        .map(|o| o.neighbours.len())
        .sum::<usize>() as f64
        / grab.observations.len() as f64;
    println!(
        "{} games, {neighbours:.1} neighbours each on average; ns per decision, median (fastest round):",
        grab.observations.len()
    );
    for ((name, _), t) in settings.iter().zip(&times) {
        println!(
            "  {name:<34} {:>6.0} ({:.0}), {:.3} of as shipped",
            t[t.len() / 2],
            t[0],
            t[t.len() / 2] / times[0][times[0].len() / 2]
        );
    }
}
