//! Running a world: the [`Simulation`] builder, the [`Observer`]s that see every frame, and
//! how a run ends ([`RunEnd`]).
//!
//! ```no_run
//! use gamenav::sim::Simulation;
//! use gamenav::summary::Summary;
//!
//! let world = gamenav::world::load("worlds/obstacle_field.ron".as_ref())?;
//! let mut summary = Summary::default();
//! let outcome = Simulation::builder(world)
//!     .noise(0.1)
//!     .observer(&mut summary)
//!     .steps(500)
//!     .run()?;
//! println!("{summary}\nended: {}", outcome.end);
//! # anyhow::Ok(())
//! ```
//!
//! The step itself is written once, in `step.rs`; `schedule.rs` holds the ways to run it on
//! two threads, none of which may change a frame.

pub(crate) mod crew;
pub mod schedule;
mod step;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::controller::{Controller, Decision, Method};
use crate::geom::Vec2;
use crate::metrics::Metrics;
use crate::physics::{ContactReport, Physics, QuarantineError};
use crate::sensing;
use crate::world::World;

pub use schedule::Schedule;

/// One finished control step (frame 0 is the initial state, before any decision).
#[derive(Clone, Debug)]
pub struct Frame<'a> {
    /// Control steps taken.
    pub step: u64,
    /// Simulated time, s.
    pub time: f64,
    /// True robot positions after the step.
    pub positions: &'a [Vec2],
    /// True robot velocities after the step.
    pub velocities: &'a [Vec2],
    /// True robot headings after the step, radians (differential drive; empty for
    /// holonomic robots).
    pub headings: &'a [f64],
    /// Every robot's wheel speeds [left, right] after the step, m/s (differential drive;
    /// empty for holonomic robots).
    pub wheels: &'a [[f64; 2]],
    /// The decisions that drove this step (empty for frame 0).
    pub decisions: &'a [Decision],
    /// The goal at this frame's time.
    pub goal: Vec2,
    /// Team metrics of this frame.
    pub metrics: Metrics,
    /// Contacts during this step's physics steps.
    pub contacts: &'a ContactReport,
    /// Iterations the sparse eigensolver took for this frame's connectivity (0 when the
    /// dense solver or the connected-components test answered, or the sensing graph was the
    /// previous frame's).
    pub eigensolver_iterations: u32,
    /// Every robot's neighbours within sensing distance at this frame's positions.
    pub neighbours: &'a sensing::Neighbours,
    /// How wrong the decisions' estimates of the neighbours were, per (robot, sensed
    /// neighbour) pair, grouped by robot (empty for frame 0 and for methods that estimate
    /// nothing): see [`crate::metrics::estimation`].
    pub estimates: &'a [crate::metrics::estimation::EstimateError],
}

impl Frame<'_> {
    /// Mean and max over this frame's pairs of the estimation errors, if any pair had one.
    pub fn estimation(&self) -> Option<crate::metrics::estimation::EstimationStats> {
        crate::metrics::estimation::EstimationStats::of(self.estimates)
    }
}

/// What every observer of a run is told about it.
#[derive(Clone, Copy, Debug)]
pub struct RunInfo<'a> {
    /// The world being run.
    pub world: &'a World,
    /// The controller's name ([`Controller::name`]).
    pub controller: &'a str,
    /// Sensor noise: standard deviation as a fraction of the sensed distance.
    pub noise: f64,
    /// The run's step limit.
    pub max_steps: u64,
}

/// What an observer wants after a frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// End the run cleanly at this frame (the other observers still see it).
    Stop(Stop),
}

/// An observer's request to end a run early: not a failure of the simulation (the
/// recording and the summary keep every frame up to here).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Stop {
    /// Why, for the user.
    pub reason: String,
    /// Process exit code the command line should end with.
    pub exit_code: u8,
}

/// Sees a run: its start, every frame in order, and how it ended. Observers do all of a
/// run's I/O; they never reach back into the simulation.
///
/// Frames may be shown on another thread than the one that started the run (one frame at a
/// time, in order), hence `Send`.
pub trait Observer: Send {
    /// Called once before the initial frame.
    fn on_start(&mut self, _run: &RunInfo) -> anyhow::Result<()> {
        Ok(())
    }

    /// Called once per frame, in order. An error ends the run
    /// ([`RunEnd::ObserverFailed`]); so does [`Flow::Stop`], cleanly.
    fn on_frame(&mut self, run: &RunInfo, frame: &Frame) -> anyhow::Result<Flow>;

    /// Called once after the last frame shown, with how the run ended (also after a
    /// failure: a recorder removes its partial file then).
    fn on_finish(&mut self, _run: &RunInfo, _end: &RunEnd) -> anyhow::Result<()> {
        Ok(())
    }
}

/// How a run ended.
#[derive(Debug)]
pub enum RunEnd {
    /// At the step limit.
    StepLimit,
    /// At the goal (for worlds that stop there).
    GoalReached,
    /// By its [`StopToken`] (Ctrl-C, SIGTERM).
    Interrupted,
    /// An observer asked to stop (e.g. `--strict` at the first contact).
    Stopped(Stop),
    /// An observer failed (a recording could not be written).
    ObserverFailed(anyhow::Error),
    /// The controller returned a non-finite velocity target.
    NonFiniteTarget {
        /// The robot.
        robot: usize,
    },
    /// The physics produced a non-finite state.
    Physics(QuarantineError),
}

impl RunEnd {
    /// Whether the run failed (its outputs are not to be trusted; a recording is removed).
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            RunEnd::ObserverFailed(_) | RunEnd::NonFiniteTarget { .. } | RunEnd::Physics(_)
        )
    }

    /// The exit code the command line ends with: 0 at the step limit or the goal, 130 when
    /// interrupted, an observer's own code when it stopped the run, 1 on failure.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunEnd::StepLimit | RunEnd::GoalReached => 0,
            RunEnd::Interrupted => 130,
            RunEnd::Stopped(s) => s.exit_code,
            _ => 1,
        }
    }

    /// Whether the run ended early but cleanly (interrupted, or stopped by an observer).
    pub fn is_early(&self) -> bool {
        matches!(self, RunEnd::Interrupted | RunEnd::Stopped(_))
    }
}

impl std::fmt::Display for RunEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunEnd::StepLimit => f.write_str("step limit"),
            RunEnd::GoalReached => f.write_str("goal reached"),
            RunEnd::Interrupted => f.write_str("interrupted by a signal"),
            RunEnd::Stopped(s) => f.write_str(&s.reason),
            RunEnd::ObserverFailed(e) => write!(f, "{e:#}"),
            RunEnd::NonFiniteTarget { robot } => write!(
                f,
                "the controller returned a non-finite velocity target for robot {robot}"
            ),
            RunEnd::Physics(e) => write!(f, "{e}"),
        }
    }
}

/// How a run went.
#[derive(Debug)]
pub struct Outcome {
    /// How it ended.
    pub end: RunEnd,
    /// The step of the last frame the observers saw.
    pub steps: u64,
    /// Wall time of the run, s.
    pub wall_time: f64,
}

impl Outcome {
    /// The outcome, or its failure as an error (naming the step).
    pub fn ok(self) -> anyhow::Result<Outcome> {
        if !self.end.is_failure() {
            return Ok(self);
        }
        let step = self.steps;
        Err(match self.end {
            RunEnd::ObserverFailed(e) => e,
            RunEnd::Physics(e) => anyhow::Error::new(e),
            other => anyhow::anyhow!("step {step}: {other}"),
        })
    }
}

/// Ends runs from outside, cleanly: a signal handler (or any thread) calls
/// [`StopToken::stop`], and every run given the token ends at its next control step with
/// [`RunEnd::Interrupted`]. Each token is its own: a run without one never stops this way.
#[derive(Clone, Debug, Default)]
pub struct StopToken(Arc<AtomicBool>);

impl StopToken {
    /// A token not yet stopped.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks every run holding this token to stop.
    pub fn stop(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether [`StopToken::stop`] was called.
    pub fn is_stopped(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Builds and runs a simulation (see the module docs). The defaults: the world's own method,
/// no sensor noise, the world's step limit, no observers, [`Schedule::Auto`].
pub struct Builder<'o> {
    world: World,
    controller: Option<Box<dyn Controller>>,
    noise: f64,
    steps: Option<u64>,
    observers: Vec<&'o mut dyn Observer>,
    schedule: Schedule,
    stop: Option<StopToken>,
}

impl<'o> Builder<'o> {
    /// Runs the robots with `controller` (any [`Controller`]; [`Method::controller`] makes
    /// the paper's).
    pub fn controller(mut self, controller: Box<dyn Controller>) -> Self {
        self.controller = Some(controller);
        self
    }

    /// Runs the robots with one of the built-in methods.
    pub fn method(self, method: Method) -> Self {
        let c = method.controller(&self.world);
        self.controller(c)
    }

    /// Sensor noise: the standard deviation of each sensed position, per axis, as a
    /// fraction of the sensed distance (0.1 = 10%).
    pub fn noise(mut self, noise: f64) -> Self {
        self.noise = noise;
        self
    }

    /// Adds an observer; observers see each frame in the order they were added.
    pub fn observer(mut self, observer: &'o mut dyn Observer) -> Self {
        self.observers.push(observer);
        self
    }

    /// Runs at most `steps` control steps (default: the world's limit).
    pub fn steps(mut self, steps: u64) -> Self {
        self.steps = Some(steps);
        self
    }

    /// How the step's work is shared between threads; never changes a frame.
    pub fn schedule(mut self, schedule: Schedule) -> Self {
        self.schedule = schedule;
        self
    }

    /// Ends the run cleanly when `token` is stopped.
    pub fn stop_token(mut self, token: StopToken) -> Self {
        self.stop = Some(token);
        self
    }

    /// Runs to the step limit, the goal (if the world stops there), a stop or a failure.
    /// Errors only when an observer fails to start or finish; how the run itself ended is
    /// [`Outcome::end`].
    pub fn run(self) -> anyhow::Result<Outcome> {
        let Builder {
            world,
            controller,
            noise,
            steps,
            mut observers,
            schedule,
            stop,
        } = self;
        let controller = match controller {
            Some(c) => c,
            None => world.method.controller(&world),
        };
        let max_steps = steps.unwrap_or(world.max_steps);
        let start = std::time::Instant::now();
        let mut sim = Simulation::new(world, controller, noise, max_steps, stop);
        let world = sim.world.clone();
        let name = sim.controller.name().to_owned();
        let info = RunInfo {
            world: &world,
            controller: &name,
            noise,
            max_steps,
        };
        for o in observers.iter_mut() {
            o.on_start(&info)?;
        }
        let (end, steps) = sim.run(&info, schedule, &mut observers);
        let mut finished = Ok(());
        for o in observers.iter_mut() {
            let r = o.on_finish(&info, &end);
            if finished.is_ok() {
                finished = r;
            }
        }
        finished?;
        Ok(Outcome {
            end,
            steps,
            wall_time: start.elapsed().as_secs_f64(),
        })
    }
}

/// A run's state: the world, its physics, the controller and the current snapshot.
pub struct Simulation {
    world: Arc<World>,
    physics: Physics,
    controller: Box<dyn Controller>,
    noise: f64,
    noise_seed: u64,
    controller_seed: u64,
    stop: Option<StopToken>,
    max_steps: u64,
    step: u64,
    /// The current snapshot (shared with the frame being shown).
    positions: Arc<Vec<Vec2>>,
    velocities: Arc<Vec<Vec2>>,
    /// Headings and wheel speeds of differential-drive robots (empty otherwise).
    headings: Arc<Vec<f64>>,
    wheels: Arc<Vec<[f64; 2]>>,
    /// Every robot's neighbours within sensing distance at the current positions.
    neighbours: Arc<sensing::Neighbours>,
    /// The obstacles by grid cell, for sensing in worlds with many obstacles.
    obstacle_index: Option<sensing::ObstacleIndex>,
}

impl Simulation {
    /// Starts building a run of `world`.
    pub fn builder<'o>(world: World) -> Builder<'o> {
        Builder {
            world,
            controller: None,
            noise: 0.0,
            steps: None,
            observers: Vec::new(),
            schedule: Schedule::Auto,
            stop: None,
        }
    }
}

/// Paces a run so that simulated time advances at `factor` times wall time (for watching a
/// run live): an observer that waits, at each frame, until the frame's time is due.
#[derive(Debug)]
pub struct RealTime {
    factor: f64,
    start: Option<std::time::Instant>,
}

impl RealTime {
    /// Simulated time at `factor` times wall time (1: real time).
    pub fn new(factor: f64) -> Self {
        Self {
            factor,
            start: None,
        }
    }
}

impl Observer for RealTime {
    fn on_start(&mut self, _run: &RunInfo) -> anyhow::Result<()> {
        self.start = Some(std::time::Instant::now());
        Ok(())
    }

    fn on_frame(&mut self, _run: &RunInfo, frame: &Frame) -> anyhow::Result<Flow> {
        let start = *self.start.get_or_insert_with(std::time::Instant::now);
        let due = std::time::Duration::from_secs_f64(frame.time / self.factor);
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        Ok(Flow::Continue)
    }
}
