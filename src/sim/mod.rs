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

mod builder;
pub(crate) mod crew;
mod end;
mod schedule;
mod step;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::controller::{Controller, Decision, RobotController, TeamController};
use crate::geom::Vec2;
use crate::metrics::Metrics;
use crate::sensing;
use crate::world::World;

pub use crate::physics::{ContactEvent, ContactPairId, ContactReport, QuarantineError};
pub use builder::{Builder, Metric, check_metric_name};
pub use end::{ActionError, Outcome, RunEnd, StepError};
pub use schedule::Schedule;
use step::Core;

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
    pub(crate) eigensolver_iterations: u32,
    /// Every robot's neighbours within sensing distance at this frame's positions.
    pub neighbours: &'a sensing::Neighbours,
    /// The neighbours each robot sensed for this step's decisions, in its observation's
    /// order: the previous frame's neighbours in range, of them those in its line of sight
    /// and field of view (the world's `sensor`; all of them by default).
    pub sensed: &'a sensing::Neighbours,
    /// Every robot's LiDAR scan at this frame, noise-free (empty without a LiDAR): what
    /// the robots decide the next step on.
    pub scans: &'a [crate::sight::Scan],
    /// How wrong the decisions' estimates of the neighbours were, per (robot, sensed
    /// neighbour) pair, grouped by robot (empty for frame 0 and for methods that estimate
    /// nothing): see [`crate::metrics::estimation`].
    pub estimates: &'a [crate::metrics::estimation::EstimateError],
    /// The values of the run's [`Metric`]s at this frame, named, in the order they were
    /// added.
    pub extra: &'a [(String, f64)],
}

impl Frame<'_> {
    /// Visits every named metric of this frame: the built-in [`Metrics`]
    /// ([`Metrics::values`]), then the run's own ([`Frame::extra`]).
    pub fn metric_values(&self, visit: &mut dyn FnMut(&str, f64)) {
        self.metrics.values(&mut |n, v| visit(n, v));
        for (n, v) in self.extra {
            visit(n, *v);
        }
    }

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
    /// The names of the run's [`Metric`]s, in [`Frame::extra`]'s order.
    pub metrics: &'a [String],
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

/// What decides for the robots of a run: one shared [`Controller`], a [`RobotController`]
/// per robot, or a [`TeamController`] for the whole team.
pub(crate) enum Deciders {
    Shared(Box<dyn Controller>),
    PerRobot {
        name: String,
        robots: Vec<std::sync::Mutex<Box<dyn RobotController>>>,
    },
    Team(Box<dyn TeamController>),
}

impl Deciders {
    fn name(&self) -> &str {
        match self {
            Deciders::Shared(c) => c.name(),
            Deciders::PerRobot { name, .. } => name,
            Deciders::Team(t) => t.name(),
        }
    }
}

/// An observer the run borrows, or one it owns.
enum Watcher<'o> {
    Borrowed(&'o mut dyn Observer),
    Owned(Box<dyn Observer + 'o>),
}

impl Watcher<'_> {
    fn get(&mut self) -> &mut dyn Observer {
        match self {
            Watcher::Borrowed(o) => &mut **o,
            Watcher::Owned(o) => &mut **o,
        }
    }
}

/// The parts of [`RunInfo`] a simulation owns.
struct Info {
    name: String,
    metrics: Vec<String>,
}

impl Info {
    fn of<'a>(&'a self, world: &'a World, core: &Core) -> RunInfo<'a> {
        RunInfo {
            world,
            controller: &self.name,
            noise: core.noise,
            max_steps: core.max_steps,
            metrics: &self.metrics,
        }
    }
}

/// A run in progress: built by [`Builder::build`] at its initial frame, advanced one control
/// step at a time by [`Simulation::step`] (or to its end by [`Simulation::run`]), its state
/// readable between steps. Observers see every frame [`Simulation::step`] makes, as in a
/// whole run; [`Simulation::finish`] (or dropping the simulation) tells them the run ended.
///
/// ```no_run
/// use gamenav::sim::Simulation;
///
/// let world = gamenav::world::load("worlds/obstacle_field.ron".as_ref())?;
/// let mut sim = Simulation::builder(world).build()?;
/// while sim.end().is_none() {
///     // Robot 0 is driven from outside; the others play the world's game.
///     sim.set_action(0, gamenav::geom::Vec2::new(0.1, 0.0))?;
///     let frame = sim.step()?;
///     println!("step {} cohesion {:.3}", frame.step, frame.metrics.cohesion);
/// }
/// let outcome = sim.finish()?;
/// # anyhow::Ok(())
/// ```
pub struct Simulation<'o> {
    core: Core,
    shower: schedule::Shower<'o>,
    info: Info,
    schedule: Schedule,
    start: std::time::Instant,
    /// Whether the observers were told the run ended.
    finished: bool,
    /// An observer's request to end the run (the run is still sound).
    stopped: Option<Stop>,
    /// What ended the simulation, if it failed (not yet told to the observers).
    failure: Option<RunEnd>,
}

impl<'o> Simulation<'o> {
    /// Starts building a run of `world`.
    pub fn builder(world: World) -> Builder<'o> {
        Builder::new(world)
    }

    /// The world being run (this instance's).
    pub fn world(&self) -> &World {
        &self.core.world
    }

    /// The controller's name ([`Controller::name`], or the name given with
    /// [`Builder::robot_controllers`]).
    pub fn controller_name(&self) -> &str {
        &self.info.name
    }

    /// The names of the [`Metric`]s added to the run, in [`Frame::extra`]'s order.
    pub fn metric_names(&self) -> &[String] {
        &self.info.metrics
    }

    /// Control steps taken (the current frame's step).
    pub fn step_count(&self) -> u64 {
        self.core.step
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.core.time()
    }

    /// The robots' true positions, m.
    pub fn positions(&self) -> &[Vec2] {
        &self.core.positions
    }

    /// The robots' true velocities, m/s.
    pub fn velocities(&self) -> &[Vec2] {
        &self.core.velocities
    }

    /// The robots' headings, radians (differential drive; empty for holonomic robots).
    pub fn headings(&self) -> &[f64] {
        &self.core.headings
    }

    /// The robots' wheel speeds [left, right], m/s (differential drive; empty otherwise).
    pub fn wheels(&self) -> &[[f64; 2]] {
        &self.core.wheels
    }

    /// The team's goal at the current time (with per-robot goals, their centroid's place
    /// is the world's; see [`Simulation::goals`]).
    pub fn goal(&self) -> Vec2 {
        self.core.goal_now().0
    }

    /// Every robot's goal at the current time: its own, or the team's.
    pub fn goals(&self) -> Vec<Vec2> {
        let w = &self.core.world;
        match w.goal.per_robot() {
            Some(g) => g.to_vec(),
            None => vec![self.goal(); self.core.positions.len()],
        }
    }

    /// Which robots are at their goal now: within the reach threshold T of it (of their own
    /// goal, or of the team's goal at its final place).
    pub fn arrived(&self) -> Vec<bool> {
        let (goal, last) = self.core.goal_now();
        let w = &self.core.world;
        let t = w.reach_threshold;
        match w.goal.per_robot() {
            Some(g) => self
                .core
                .positions
                .iter()
                .zip(g)
                .map(|(p, g)| (p - g).norm() < t)
                .collect(),
            None => self
                .core
                .positions
                .iter()
                .map(|p| last && (p - goal).norm() < t)
                .collect(),
        }
    }

    /// The current frame's metrics.
    pub fn metrics(&self) -> Metrics {
        self.shower.last_metrics()
    }

    /// The contacts of the last step's physics (none at frame 0).
    pub fn contacts(&self) -> &ContactReport {
        self.shower.last_contacts()
    }

    /// The current frame, as the observers were shown it.
    pub fn frame(&self) -> Frame<'_> {
        self.shower.last_frame()
    }

    /// What robot `robot` senses at the current frame, noise included: the observation its
    /// controller decides the next step on (noise is a pure function of the run's seed, the
    /// step and the robot, so asking changes nothing). For a policy driving robots from
    /// outside ([`Simulation::set_action`]). Panics if `robot` is not in the team.
    pub fn observation(&self, robot: usize) -> crate::controller::Observation {
        let mut obs = crate::controller::Observation::default();
        self.observe_into(robot, &mut obs);
        obs
    }

    /// [`Simulation::observation`] into `obs`, reusing its allocations.
    pub fn observe_into(&self, robot: usize, obs: &mut crate::controller::Observation) {
        assert!(
            robot < self.core.positions.len(),
            "robot {robot} is not in the team"
        );
        self.core.observe_into(robot, obs);
    }

    /// Sets robot `robot`'s velocity target for the next step from outside: the robot does
    /// not sense or decide then, and its decision is this target (an RL policy, a
    /// teleoperator, a test). A target faster than the team's maximum speed is scaled
    /// down to it (as every built-in controller's); a target that is not finite is refused,
    /// as is a robot not in the team. The target holds for one step.
    pub fn set_action(&mut self, robot: usize, velocity: Vec2) -> Result<(), ActionError> {
        let n = self.core.positions.len();
        if robot >= n {
            return Err(ActionError::NoRobot { robot, robots: n });
        }
        if !crate::geom::finite(velocity) {
            return Err(ActionError::NotFinite {
                robot,
                x: velocity.x,
                y: velocity.y,
            });
        }
        let max = self.core.world.team.max_speed;
        let speed = velocity.norm();
        let v = if speed > max {
            velocity * (max / speed)
        } else {
            velocity
        };
        self.core.actions[robot] = Some(v);
        Ok(())
    }

    /// Sets every robot's velocity target for the next step (one per robot, in team order),
    /// as [`Simulation::set_action`] does; nothing is set if one is refused.
    pub fn set_actions(&mut self, velocities: &[Vec2]) -> Result<(), ActionError> {
        let n = self.core.positions.len();
        if velocities.len() != n {
            return Err(ActionError::NoRobot {
                robot: velocities.len().min(n),
                robots: n,
            });
        }
        let kept = self.core.actions.clone();
        for (i, v) in velocities.iter().enumerate() {
            if let Err(e) = self.set_action(i, *v) {
                self.core.actions = kept;
                return Err(e);
            }
        }
        Ok(())
    }

    /// Forgets the targets set for the next step: every robot decides with its controller.
    pub fn clear_actions(&mut self) {
        self.core.actions.iter_mut().for_each(|a| *a = None);
    }

    /// Whether (and how) the run has ended at the current frame: its step limit, the goal
    /// (if the world stops there), its stop token, or an observer's request. The
    /// simulation can still be stepped past it ([`Simulation::run`] stops here).
    pub fn end(&self) -> Option<RunEnd> {
        if let Some(stop) = &self.stopped {
            return Some(RunEnd::Stopped(stop.clone()));
        }
        self.core.end_now()
    }

    /// One control step: every robot senses frame t and decides (or takes its target set
    /// from outside), the physics runs the control period, and frame t + 1 is measured,
    /// shown to the observers and lent back. A failure (a non-finite target from the
    /// controller, a non-finite physics state, an observer's error) ends the simulation:
    /// later calls return [`StepError::Failed`].
    pub fn step(&mut self) -> Result<Frame<'_>, StepError> {
        if self.failure.is_some() || self.finished {
            return Err(StepError::Failed {
                step: self.core.step,
            });
        }
        let world = self.core.world.clone();
        let info = self.info.of(&world, &self.core);
        let mut now = schedule::Now::new(self.schedule, self.core.positions.len());
        match self.core.advance(&mut now) {
            Ok(packet) => self.shower.show(&info, packet),
            Err(e) => {
                let err = match &e {
                    RunEnd::NonFiniteTarget { robot } => {
                        StepError::NonFiniteTarget { robot: *robot }
                    }
                    RunEnd::Physics(q) => StepError::Physics(q.clone()),
                    _ => StepError::Failed {
                        step: self.core.step,
                    },
                };
                self.failure = Some(e);
                return Err(err);
            }
        }
        self.settle_observers();
        if let Some(e) = &self.failure {
            return Err(StepError::Observer(anyhow::anyhow!("{e}")));
        }
        Ok(self.shower.last_frame())
    }

    /// Takes an observer's stop or failure from the last showing.
    fn settle_observers(&mut self) {
        match self.shower.take_end() {
            Some(RunEnd::Stopped(s)) => self.stopped = self.stopped.take().or(Some(s)),
            Some(e) => self.failure = Some(e),
            None => {}
        }
    }

    /// Runs to the end ([`Simulation::end`]) or a failure on the builder's [`Schedule`]
    /// (the same frames as stepping), then finishes the run.
    pub fn run(mut self) -> anyhow::Result<Outcome> {
        let end = self
            .run_until(None)
            .unwrap_or_else(|| unreachable!("a run without a step bound ends"));
        self.finish_with(end)
    }

    /// Runs at most `steps` more control steps on the builder's [`Schedule`], stopping
    /// earlier at the run's end ([`Simulation::end`]) or a failure: `Ok(None)` if it can go
    /// on, `Ok(Some(end))` at its end. The observers are not finished
    /// ([`Simulation::finish`]).
    pub fn run_for(&mut self, steps: u64) -> Result<Option<RunEnd>, StepError> {
        if self.failure.is_some() || self.finished {
            return Err(StepError::Failed {
                step: self.core.step,
            });
        }
        let until = self.core.step.saturating_add(steps);
        match self.run_until(Some(until)) {
            Some(end) if end.is_failure() => {
                let err = match &end {
                    RunEnd::NonFiniteTarget { robot } => {
                        StepError::NonFiniteTarget { robot: *robot }
                    }
                    RunEnd::Physics(q) => StepError::Physics(q.clone()),
                    other => StepError::Observer(anyhow::anyhow!("{other}")),
                };
                self.failure = Some(end);
                Err(err)
            }
            end => Ok(end),
        }
    }

    /// The run loop: steps on the builder's schedule until the run's end, a failure, or
    /// the step `until` (then `None`), with every frame shown.
    fn run_until(&mut self, until: Option<u64>) -> Option<RunEnd> {
        if let Some(e) = self.failure.take() {
            return Some(e);
        }
        if let Some(stop) = &self.stopped {
            return Some(RunEnd::Stopped(stop.clone()));
        }
        let world = self.core.world.clone();
        let info = self.info.of(&world, &self.core);
        let end = self.core.run(&info, self.schedule, &mut self.shower, until);
        if let Some(RunEnd::Stopped(s)) = &end {
            self.stopped = Some(s.clone());
        }
        end
    }

    /// Tells every observer the run ended ([`Simulation::end`], a failure, or, if neither,
    /// [`RunEnd::Stopped`] by the caller) and returns the outcome. Errors when an observer
    /// fails to finish.
    pub fn finish(mut self) -> anyhow::Result<Outcome> {
        self.close()
    }

    /// [`Simulation::finish`] without giving the simulation up: the observers are told the
    /// run ended (a recording is complete), the state stays readable, and later steps
    /// return [`StepError::Failed`]. Errors when it was finished already, or as `finish`.
    pub fn close(&mut self) -> anyhow::Result<Outcome> {
        anyhow::ensure!(!self.finished, "the run has finished already");
        let end = match self.failure.take() {
            Some(e) => e,
            None => self.end().unwrap_or_else(|| {
                RunEnd::Stopped(Stop {
                    reason: "ended by the caller".into(),
                    exit_code: 0,
                })
            }),
        };
        self.finish_with(end)
    }

    /// Whether the observers were told the run ended ([`Simulation::close`]).
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    fn finish_with(&mut self, end: RunEnd) -> anyhow::Result<Outcome> {
        self.finished = true;
        let world = self.core.world.clone();
        let info = self.info.of(&world, &self.core);
        let mut finished = Ok(());
        for o in self.shower.observers() {
            let r = o.on_finish(&info, &end);
            if finished.is_ok() {
                finished = r;
            }
        }
        finished?;
        Ok(Outcome {
            end,
            steps: self.shower.last_step(),
            wall_time: self.start.elapsed().as_secs_f64(),
        })
    }
}

impl Drop for Simulation<'_> {
    /// A simulation dropped before [`Simulation::finish`] finishes its observers as
    /// `finish` would (their errors are lost then: call `finish` to see them).
    fn drop(&mut self) {
        if !self.finished {
            let _ = self.close();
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
