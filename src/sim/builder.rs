//! [`Builder`]: what a simulation is made of (the world, its deciders, noise, observers,
//! metrics, schedule), and the start that turns it into a [`Simulation`] at frame 0.

use crate::controller::{Controller, Method, RobotController, TeamController};
use crate::metrics::Metrics;
use crate::world::World;

use super::end::Outcome;
use super::step::Core;
use super::{
    Deciders, Frame, Info, Observer, RunInfo, Schedule, Simulation, StopToken, Watcher, schedule,
};

/// A metric of the library's user (or a new one of the crate's): a named value of every
/// frame. Added with [`Builder::metric`], it is measured after the built-in
/// [`Metrics`] and reaches every observer in [`Frame::extra`] (and
/// [`Frame::metric_values`]): the run summary prints it (final and mean), the recording
/// plots it (under `metrics/user/NAME`), and `run --csv` / `eval` write it as the
/// `NAME_final` and `NAME_mean` columns of `runs.csv` (see `examples/custom_metric.rs`).
pub trait Metric: Send {
    /// The value's name: letters, digits and `_`, not a built-in metric's (it names CSV
    /// columns and an entity path).
    fn name(&self) -> &str;

    /// The value at `frame` (the frame's [`Frame::extra`] is empty here). A metric may keep
    /// state between frames (frame 0 comes first).
    fn measure(&mut self, run: &RunInfo, frame: &Frame) -> f64;
}

/// Whether `name` may name a user's [`Metric`].
pub fn check_metric_name(name: &str) -> anyhow::Result<()> {
    anyhow::ensure!(
        !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
        "metric name {name:?}: use letters, digits and '_' only (it names CSV columns)"
    );
    let mut builtin = false;
    Metrics::default().values(&mut |n, _| builtin |= n == name);
    anyhow::ensure!(!builtin, "metric name {name:?} is a built-in metric's");
    Ok(())
}

/// Builds a simulation (see the module docs): [`Builder::build`] for one to step through,
/// [`Builder::run`] to run it to its end. The defaults: the world's own method, no sensor
/// noise, the world's step limit, no observers, no extra metrics, [`Schedule::Auto`].
pub struct Builder<'o> {
    world: World,
    deciders: Option<Deciders>,
    noise: f64,
    steps: Option<u64>,
    observers: Vec<Watcher<'o>>,
    metrics: Vec<Box<dyn Metric>>,
    schedule: Schedule,
    stop: Option<StopToken>,
    diagnose_every: Option<u64>,
}

impl<'o> Builder<'o> {
    /// A builder of `world` with the defaults ([`Simulation::builder`]).
    pub(super) fn new(world: World) -> Self {
        Builder {
            world,
            deciders: None,
            noise: 0.0,
            steps: None,
            observers: Vec::new(),
            metrics: Vec::new(),
            schedule: Schedule::Auto,
            stop: None,
            diagnose_every: None,
        }
    }

    /// Runs the robots with `controller` (any [`Controller`]; [`Method::controller`] makes
    /// the paper's).
    pub fn controller(mut self, controller: Box<dyn Controller>) -> Self {
        self.deciders = Some(Deciders::Shared(controller));
        self
    }

    /// Runs the robots with one of the built-in methods.
    pub fn method(self, method: Method) -> Self {
        let c = method.controller(&self.world);
        self.controller(c)
    }

    /// Runs each robot with its own controller, `make(robot)` for robots 0..N, called
    /// `name` in the outputs: for controllers that keep state per robot.
    pub fn robot_controllers(
        mut self,
        name: &str,
        mut make: impl FnMut(usize) -> Box<dyn RobotController>,
    ) -> Self {
        let robots = (0..self.world.robot_count())
            .map(|i| std::sync::Mutex::new(make(i)))
            .collect();
        self.deciders = Some(Deciders::PerRobot {
            name: name.to_owned(),
            robots,
        });
        self
    }

    /// Runs the team with `controller`, which decides for every robot of a step in one
    /// call.
    pub fn team_controller(mut self, controller: Box<dyn TeamController>) -> Self {
        self.deciders = Some(Deciders::Team(controller));
        self
    }

    /// Sensor noise: the standard deviation of each sensed position, per axis, as a
    /// fraction of the sensed distance (0.1 = 10%).
    pub fn noise(mut self, noise: f64) -> Self {
        self.noise = noise;
        self
    }

    /// Adds an observer; observers see each frame in the order they were added.
    pub fn observer(mut self, observer: &'o mut dyn Observer) -> Self {
        self.observers.push(Watcher::Borrowed(observer));
        self
    }

    /// Adds an observer the simulation owns (and drops with it).
    pub fn boxed_observer(mut self, observer: Box<dyn Observer + 'o>) -> Self {
        self.observers.push(Watcher::Owned(observer));
        self
    }

    /// Adds a [`Metric`], measured at every frame after the built-in ones.
    pub fn metric(mut self, metric: Box<dyn Metric>) -> Self {
        self.metrics.push(metric);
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

    /// Asks the controller (each robot's, with per-robot controllers) to compute its costly
    /// diagnostics only every `steps` control steps ([`Controller::diagnose_every`]).
    pub fn diagnose_every(mut self, steps: u64) -> Self {
        self.diagnose_every = Some(steps);
        self
    }

    /// The simulation at its initial frame (frame 0), which every observer has been shown
    /// (after its [`Observer::on_start`]), ready for [`Simulation::step`]. Errors when a
    /// metric's name is taken or repeated, or an observer fails to start or to take frame 0
    /// (the observers are then finished with that failure).
    pub fn build(self) -> anyhow::Result<Simulation<'o>> {
        let mut sim = self.start()?;
        match sim.failure.take() {
            None => Ok(sim),
            Some(e) => {
                let text = anyhow::anyhow!("{e}");
                sim.finish_with(e)?;
                Err(text)
            }
        }
    }

    /// Runs to the step limit, the goal (if the world stops there), a stop or a failure.
    /// Errors only when an observer fails to start or finish; how the run itself ended is
    /// [`Outcome::end`].
    pub fn run(self) -> anyhow::Result<Outcome> {
        self.start()?.run()
    }

    /// The simulation with its observers started and shown frame 0; an observer's failure
    /// at frame 0 is kept as the simulation's failure.
    fn start(self) -> anyhow::Result<Simulation<'o>> {
        let Builder {
            world,
            deciders,
            noise,
            steps,
            observers,
            metrics,
            schedule,
            stop,
            diagnose_every,
        } = self;
        let mut names: Vec<String> = Vec::with_capacity(metrics.len());
        for m in &metrics {
            let name = m.name();
            check_metric_name(name)?;
            anyhow::ensure!(
                !names.iter().any(|n| n == name),
                "metric name {name:?} is given twice"
            );
            names.push(name.to_owned());
        }
        let deciders = match deciders {
            Some(d) => d,
            None => Deciders::Shared(world.method.controller(&world)),
        };
        let max_steps = steps.unwrap_or(world.max_steps);
        let start = std::time::Instant::now();
        let name = deciders.name().to_owned();
        let mut core = Core::new(world, deciders, noise, max_steps, stop);
        if let Some(k) = diagnose_every {
            core.diagnose_every(k);
        }
        let mut sim = Simulation {
            shower: schedule::Shower::new(observers, metrics, &names),
            core,
            info: Info {
                name,
                metrics: names,
            },
            schedule,
            start,
            finished: false,
            stopped: None,
            failure: None,
        };
        let world = sim.core.world.clone();
        let info = sim.info.of(&world, &sim.core);
        for o in sim.shower.observers() {
            if let Err(e) = o.on_start(&info) {
                // The run never started: no observer is finished.
                sim.finished = true;
                return Err(e);
            }
        }
        let first = sim.core.first_packet();
        sim.shower.show(&info, first);
        sim.settle_observers();
        Ok(sim)
    }
}
