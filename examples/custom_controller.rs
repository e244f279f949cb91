//! A controller written outside the crate, run under rapier's contacts, recorded, and
//! evaluated beside the paper's game on the same paired instances with the same outputs
//! as `gamenav eval` (runs.csv, contacts.csv, curves, summary.md, figures).
//!
//! The controller: an artificial potential field (attraction to the goal, repulsion from
//! every sensed neighbour and obstacle point within a range) with a stop-when-too-close
//! rule: a robot closer than `stop_distance` to something drops the part of its velocity
//! that heads towards it. It reports its own diagnostics (the nearest sensed distance and
//! whether it braked), which the recorder draws without knowing the type.
//!
//! ```text
//! cargo run --release --example custom_controller [-- --runs N --out DIR]
//! ```

use gamenav::controller::{Controller, Decision, Diagnostics, Method, Observation};
use gamenav::eval::{self, Config, Plan};
use gamenav::geom::Vec2;
use gamenav::record::{RecordOptions, Recorder};
use gamenav::sim::Simulation;
use gamenav::summary::Summary;
use gamenav::world::World;

/// Attraction to the goal, repulsion from what is near, and a brake.
#[derive(Clone, Debug)]
struct PotentialField {
    /// Speed limit, m/s (the team's).
    max_speed: f64,
    /// Control period, s: the robot slows so as not to overshoot the goal in one.
    control_period: f64,
    /// Repulsion acts within this distance of a sensed point, m.
    range: f64,
    /// Repulsion gain, m²/s.
    gain: f64,
    /// Closer than this (centre to sensed point), motion towards the point is dropped, m.
    stop_distance: f64,
}

impl PotentialField {
    /// The field for a world: its speed limit and period, repulsion within 2 R, the brake
    /// at the game's collision distance tau.
    fn for_world(w: &World) -> Self {
        Self {
            max_speed: w.team.max_speed,
            control_period: w.control_period,
            range: 2.0 * w.game.ideal_distance,
            gain: 0.6,
            stop_distance: w.game.tau,
        }
    }
}

/// What the potential field reports per decision.
#[derive(Debug)]
struct FieldReport {
    nearest: f64,
    braked: bool,
}

impl Diagnostics for FieldReport {
    fn values(&self, visit: &mut dyn FnMut(&'static str, f64)) {
        if self.nearest.is_finite() {
            visit("nearest_sensed", self.nearest);
        }
        visit("braked", f64::from(u8::from(self.braked)));
    }
}

impl Controller for PotentialField {
    fn name(&self) -> &str {
        "potential-field"
    }

    fn decide(&self, obs: &Observation, _rng: &mut dyn rand::RngCore) -> Decision {
        let p = obs.position;
        let to_goal = obs.goal - p;
        let dist = to_goal.norm();
        // Full speed at the goal, slower in the last control period.
        let mut v = if dist > 1e-9 {
            to_goal * (self.max_speed.min(dist / self.control_period) / dist)
        } else {
            Vec2::zeros()
        };
        let sensed = || obs.neighbours.iter().chain(&obs.obstacles);
        let mut nearest = f64::INFINITY;
        for q in sensed() {
            let away = p - q;
            let d = away.norm().max(1e-6);
            nearest = nearest.min(d);
            if d < self.range {
                v += away / d * (self.gain * (1.0 / d - 1.0 / self.range));
            }
        }
        let mut braked = false;
        for q in sensed() {
            let toward = q - p;
            let d = toward.norm().max(1e-6);
            let along = v.dot(&toward) / d;
            if d < self.stop_distance && along > 0.0 {
                v -= toward / d * along;
                braked = true;
            }
        }
        let speed = v.norm();
        if speed > self.max_speed {
            v *= self.max_speed / speed;
        }
        Decision {
            velocity: v,
            strategy: None,
            report: Some(Box::new(FieldReport { nearest, braked })),
        }
    }
}

fn main() -> anyhow::Result<()> {
    let mut runs = 20u64;
    let mut out = std::path::PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/recordings/custom_controller"
    ));
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--runs" => runs = args.next().and_then(|n| n.parse().ok()).unwrap_or(runs),
            "--out" => out = args.next().map(Into::into).unwrap_or(out),
            other => anyhow::bail!("unknown argument {other:?}; use --runs N --out DIR"),
        }
    }
    std::fs::create_dir_all(&out)?;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));

    // 1. One run of a paper world, recorded: open it with `rerun DIR/obstacle_field.rrd`.
    let world = gamenav::world::load(&root.join("worlds/obstacle_field.ron"))?;
    let rrd = out.join("obstacle_field.rrd");
    let mut recorder =
        Recorder::create(&rrd, &world, &RecordOptions::for_team(world.robot_count()))?;
    let mut summary = Summary::default();
    let controller = Box::new(PotentialField::for_world(&world));
    Simulation::builder(world)
        .controller(controller)
        .observer(&mut summary)
        .observer(&mut recorder)
        .run()?
        .ok()?;
    println!("{summary}\nrecording        {}\n", rrd.display());

    // 2. Evaluated beside the game on the paper worlds' same paired instances.
    let plan = Plan::new(
        eval::PAPER_WORLDS.iter().map(|w| root.join(w)).collect(),
        vec![
            Config::method(Method::Game, 0.0),
            Config::custom("potential-field", 0.0, |w| {
                Box::new(PotentialField::for_world(w))
            })?,
        ],
        runs,
    );
    // As many jobs as cores, unsharded, no failure recordings.
    let opts = eval::Options::new(plan, out.join("eval"));
    let s = eval::evaluate(&opts)?;
    println!(
        "evaluation: {} runs in {:.1} s; {}/summary.md:\n",
        s.runs,
        s.wall,
        opts.out.display()
    );
    print!("{}", std::fs::read_to_string(opts.out.join("summary.md"))?);
    Ok(())
}
