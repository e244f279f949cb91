//! The estimation error of the game's estimates of the neighbours' strategies, measured
//! during runs: 0 (to solver precision) when every robot plays the same game, larger with
//! noise or a short sensor, absent for methods that estimate nothing.

mod common;

use gamenav::controller::Method;
use gamenav::metrics::estimation::EstimationStats;
use gamenav::sim::{Flow, Frame, Observer, RunInfo};
use gamenav::world::World;

/// Six robots in two rows, a fixed team goal, no obstacles: with a sensor that reaches
/// every robot, every robot's game has the same players, goals and terms (only their
/// order differs), so every robot predicts the same equilibrium.
fn one_game_world(range: f64, tolerance: f64) -> World {
    let text = format!(
        "World(
            name: \"one_game\",
            seed: 3,
            simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 120),
            team: (
                start: Positions([(0.0, 0.0), (1.5, 0.0), (3.0, 0.0),
                                  (0.0, 1.5), (1.5, 1.5), (3.0, 1.5)]),
                radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
            ),
            goal: Fixed((20.0, 4.0)),
            reach_threshold: 0.3,
            obstacles: [],
            controller: (alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5,
                         tau: 0.6, sensing_distance: {range:?}, tolerance: {tolerance:e},
                         max_iterations: 1000),
        )"
    );
    gamenav::world::parse(&text, "one_game.ron".as_ref()).expect("the test world parses")
}

/// Every frame's estimation stats, with the pair count checked against the sensing graph.
#[derive(Default)]
struct Errors {
    frames: Vec<EstimationStats>,
    /// Frames after the initial one without a single estimate.
    without: u64,
}

impl Observer for Errors {
    fn on_frame(&mut self, _run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        for e in f.estimates {
            anyhow::ensure!(
                e.strategy.is_finite() && e.position.is_finite() && e.strategy >= 0.0,
                "step {}: {e:?}",
                f.step
            );
            anyhow::ensure!(e.robot != e.neighbour, "step {}: {e:?}", f.step);
        }
        match f.estimation() {
            Some(s) => self.frames.push(s),
            None if f.step > 0 => self.without += 1,
            None => {}
        }
        Ok(Flow::Continue)
    }
}

fn errors(world: World, method: Method, noise: f64) -> Errors {
    let mut e = Errors::default();
    common::run_method(world, method, noise, None, &mut [&mut e]).expect("the run succeeds");
    e
}

fn mean_of(frames: &[EstimationStats], f: impl Fn(&EstimationStats) -> f64) -> f64 {
    frames.iter().map(f).sum::<f64>() / frames.len() as f64
}

#[test]
fn estimates_are_exact_when_every_robot_plays_the_same_game() {
    // Solved to a tight tolerance: the estimate robot i makes of j is j's last iterate in
    // i's game, and j's choice is its best response in its own, the same, game.
    let e = errors(one_game_world(1000.0, 1e-12), Method::Game, 0.0);
    assert_eq!(e.frames.len(), 120, "every step estimates");
    assert_eq!(e.without, 0);
    for (t, s) in e.frames.iter().enumerate() {
        assert_eq!(
            s.pairs,
            30,
            "frame {}: every robot senses the five others",
            t + 1
        );
        assert!(
            s.strategy_max < 1e-9,
            "frame {}: strategy error {} m",
            t + 1,
            s.strategy_max
        );
        // Where the neighbour went is not where it chose to go: the actuator's acceleration
        // limit and the physics step stand between.
        assert!(s.position_max.is_finite());
    }
    // At the default tolerance the error is of its order; with sensor noise far larger.
    let default = errors(one_game_world(1000.0, 1e-3), Method::Game, 0.0);
    let noisy = errors(one_game_world(1000.0, 1e-3), Method::Game, 0.1);
    let (d, n) = (
        mean_of(&default.frames, |s| s.strategy_mean),
        mean_of(&noisy.frames, |s| s.strategy_mean),
    );
    assert!(d < 5e-3, "mean strategy error {d} m at tolerance 1e-3");
    assert!(n > 10.0 * d, "noise 0.1: {n} m against {d} m without");
}

#[test]
fn a_short_sensor_makes_the_games_differ() {
    // With a 2 m sensor the robots at the rows' ends sense different teams: their games
    // differ and so do their estimates.
    let exact = errors(one_game_world(1000.0, 1e-12), Method::Game, 0.0);
    let short = errors(one_game_world(2.0, 1e-12), Method::Game, 0.0);
    let worst = |e: &Errors| e.frames.iter().map(|s| s.strategy_max).fold(0.0, f64::max);
    assert!(
        worst(&short) > 1e3 * worst(&exact).max(1e-12),
        "short sensor {} m, full {} m",
        worst(&short),
        worst(&exact)
    );
    assert!(short.frames.iter().all(|s| s.pairs < 30));
}

#[test]
fn methods_that_estimate_nothing_have_no_estimation_error() {
    for method in [Method::Orca, Method::Greedy] {
        let e = errors(one_game_world(1000.0, 1e-3), method, 0.0);
        assert!(e.frames.is_empty(), "{method}: {:?}", e.frames.first());
        assert_eq!(e.without, 120);
    }
}

/// The summary and `runs.csv` carry the run's Nash gap and estimation error.
#[test]
fn summary_and_record_carry_the_gap_and_the_errors() {
    let world = one_game_world(1000.0, 1e-3);
    let summary = common::run_method(world, Method::Game, 0.05, None, &mut []).expect("runs");
    let text = summary.to_string();
    assert!(text.contains("Nash gap         mean"), "{text}");
    assert!(
        text.contains("estimates        strategy error mean"),
        "{text}"
    );
    let games = summary.stats.games.as_ref().expect("the game plays games");
    assert_eq!(games.multiplayer, games.games, "every robot senses others");
    let share = games.equilibrium_share().expect("games with neighbours");
    assert!((0.0..=1.0).contains(&share));
    let record =
        gamenav::eval::RunRecord::from_stats("one_game", 0, "game", 0.05, &summary.stats, 120);
    let row = record.to_csv();
    let back = gamenav::eval::RunRecord::from_csv(&row).expect("the row reads back");
    // (Compared as rows: a world without obstacles has a NaN mean nearest obstacle.)
    assert_eq!(back.to_csv(), row);
    assert_eq!(back.nash_gap_max, record.nash_gap_max);
    assert_eq!(back.estimation_error_mean, record.estimation_error_mean);
    assert!(record.estimation_error_mean.is_some_and(|x| x > 0.0));
    assert_eq!(record.nash_gap_mean, games.nash_gap_mean());
}
