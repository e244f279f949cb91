//! `gamenav.Simulation`: a run stepped or run from Python, with the world's controller, a
//! built-in method or a Python callable, and velocity targets set from Python.

use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

use gamenav::controller::{Decision, Method, Observation, RobotRngs, TeamController};
use gamenav::geom::Vec2;
use gamenav::record::{RecordOptions, Recorder, RunSpec};
use gamenav::sim::{Flow, Frame, Observer, Outcome, RunEnd, RunInfo, Simulation, StopToken};
use gamenav::summary::Summary;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::arrays::{array, points, read_f64};
use crate::errors::{ActionError, GamenavError, error};
use crate::observe::team_arrays;
use crate::world::PyWorld;

/// A Python exception raised inside a run (a controller's or an observer's), kept to be
/// raised again when the run returns to Python.
type Raised = Arc<Mutex<Option<PyErr>>>;

fn keep(raised: &Raised, e: PyErr) {
    let mut r = raised.lock().unwrap_or_else(|p| p.into_inner());
    if r.is_none() {
        *r = Some(e);
    }
}

fn take(raised: &Raised) -> Option<PyErr> {
    raised.lock().unwrap_or_else(|p| p.into_inner()).take()
}

/// A Python callable deciding for the whole team at once.
struct PyController {
    name: String,
    callable: Py<PyAny>,
    max_speed: f64,
    raised: Raised,
}

impl PyController {
    fn answer(&self, py: Python<'_>, observations: &[Observation]) -> PyResult<Vec<Decision>> {
        let m = observations.len();
        let obs = team_arrays(py, observations)?;
        let out = self.callable.bind(py).call1((obs,))?;
        let (shape, v) = read_f64(&out, "the controller's answer")?;
        if shape != [m, 2] {
            return Err(PyValueError::new_err(format!(
                "the controller {:?} returned an array of shape {shape:?}; expected ({m}, 2): \
                 one velocity target per observation, in the order of obs['robot']",
                self.name
            )));
        }
        Ok(v.chunks_exact(2)
            .map(|c| {
                let mut v = Vec2::new(c[0], c[1]);
                // As a target set from outside: scaled down to the team's speed limit.
                let speed = v.norm();
                if speed > self.max_speed {
                    v *= self.max_speed / speed;
                }
                Decision::velocity(v)
            })
            .collect())
    }
}

impl TeamController for PyController {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide_all(
        &mut self,
        observations: &[Observation],
        _rngs: &mut dyn RobotRngs,
    ) -> Vec<Decision> {
        Python::attach(|py| match self.answer(py, observations) {
            Ok(d) => d,
            Err(e) => {
                keep(&self.raised, e);
                // Non-finite targets end the run; the exception is raised in its place.
                observations
                    .iter()
                    .map(|_| Decision::velocity(Vec2::new(f64::NAN, f64::NAN)))
                    .collect()
            }
        })
    }
}

/// One frame as a Python observer is given it (copied: the observer may keep it).
#[pyclass(module = "gamenav._native", name = "Frame", frozen)]
pub struct PyFrame {
    /// Control steps taken.
    #[pyo3(get)]
    step: u64,
    /// Simulated time, s.
    #[pyo3(get)]
    time: f64,
    positions_: Vec<Vec2>,
    velocities_: Vec<Vec2>,
    headings_: Vec<f64>,
    metrics_: Vec<(String, f64)>,
    /// Contact pairs that began in this step.
    #[pyo3(get)]
    contacts_started: u32,
}

impl PyFrame {
    fn of(f: &Frame) -> Self {
        let mut metrics_ = Vec::new();
        f.metric_values(&mut |n, v| metrics_.push((n.to_owned(), v)));
        Self {
            step: f.step,
            time: f.time,
            positions_: f.positions.to_vec(),
            velocities_: f.velocities.to_vec(),
            headings_: f.headings.to_vec(),
            metrics_,
            contacts_started: f.contacts.started,
        }
    }
}

#[pymethods]
impl PyFrame {
    /// True positions, (N, 2), m.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points(py, &self.positions_)
    }

    /// True velocities, (N, 2), m/s.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points(py, &self.velocities_)
    }

    /// Headings, (N,), radians (empty for holonomic robots).
    #[getter]
    fn headings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array(py, self.headings_.iter().copied(), &[self.headings_.len()])
    }

    /// The frame's metrics by name (the built-in ones, then the run's own).
    #[getter]
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (n, v) in &self.metrics_ {
            d.set_item(n, v)?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!("Frame(step={}, time={:.3})", self.step, self.time)
    }
}

/// What every Python simulation observes: the run summary the command line prints, and
/// the Python observers of the `run` call in progress.
#[derive(Default)]
struct Hub {
    summary: Summary,
    observers: Vec<Py<PyAny>>,
}

struct HubObserver {
    hub: Arc<Mutex<Hub>>,
    raised: Raised,
}

impl HubObserver {
    fn hub(&self) -> MutexGuard<'_, Hub> {
        self.hub.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Observer for HubObserver {
    fn on_start(&mut self, run: &RunInfo) -> anyhow::Result<()> {
        self.hub().summary.on_start(run)
    }

    fn on_frame(&mut self, run: &RunInfo, frame: &Frame) -> anyhow::Result<Flow> {
        let mut hub = self.hub();
        hub.summary.on_frame(run, frame)?;
        if hub.observers.is_empty() {
            return Ok(Flow::Continue);
        }
        let observers: Vec<Py<PyAny>> =
            Python::attach(|py| hub.observers.iter().map(|o| o.clone_ref(py)).collect());
        drop(hub);
        let shown = Python::attach(|py| -> PyResult<bool> {
            let f = Py::new(py, PyFrame::of(frame))?;
            let mut go_on = true;
            for o in &observers {
                let o = o.bind(py);
                let r = if o.hasattr("on_frame")? {
                    o.call_method1("on_frame", (f.clone_ref(py),))?
                } else {
                    o.call1((f.clone_ref(py),))?
                };
                // An observer returning False ends the run cleanly at this frame.
                if r.is_instance_of::<pyo3::types::PyBool>() && !r.extract::<bool>()? {
                    go_on = false;
                }
            }
            Ok(go_on)
        });
        match shown {
            Ok(true) => Ok(Flow::Continue),
            Ok(false) => Ok(Flow::Stop(gamenav::sim::Stop {
                reason: format!("stopped by a Python observer at step {}", frame.step),
                exit_code: 0,
            })),
            Err(e) => {
                keep(&self.raised, e);
                anyhow::bail!(
                    "a Python observer raised an exception at step {}",
                    frame.step
                )
            }
        }
    }

    fn on_finish(&mut self, run: &RunInfo, end: &RunEnd) -> anyhow::Result<()> {
        self.hub().summary.on_finish(run, end)
    }
}

/// A run's summary: what `gamenav run` prints (`str(summary)`), and its figures.
#[pyclass(module = "gamenav._native", name = "RunSummary", frozen)]
pub struct PyRunSummary {
    summary: Summary,
    /// How the run ended ("step limit", "goal reached", ...), or None if it has not.
    #[pyo3(get)]
    end: Option<String>,
}

#[pymethods]
impl PyRunSummary {
    /// FNV-1a 64 over every frame's positions and velocities (and headings), as 16 hex
    /// digits: the command line's `trajectory hash`, equal for bit-identical runs.
    #[getter]
    fn trajectory_hash(&self) -> String {
        format!("{:016x}", self.summary.stats.trajectory_hash)
    }

    /// Control steps taken.
    #[getter]
    fn steps(&self) -> u64 {
        self.summary.stats.steps
    }

    /// Simulated time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.summary.stats.sim_time
    }

    /// Whether the team reached the goal, and at which step first.
    #[getter]
    fn reached(&self) -> bool {
        self.summary.stats.reached_step.is_some()
    }

    #[getter]
    fn reached_step(&self) -> Option<u64> {
        self.summary.stats.reached_step
    }

    /// Contact pairs that began during the run, and of them robot-robot ones.
    #[getter]
    fn contacts(&self) -> u64 {
        self.summary.stats.contacts.started
    }

    #[getter]
    fn robot_robot_contacts(&self) -> u64 {
        self.summary.stats.contacts.started_robot_robot
    }

    /// Wall time of the run, s.
    #[getter]
    fn wall_time(&self) -> f64 {
        self.summary.wall_time
    }

    /// The metrics at the last frame, by name.
    #[getter]
    fn final_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let mut r = Ok(());
        self.summary.stats.last.values(&mut |n, v| {
            if r.is_ok() {
                r = d.set_item(n, v);
            }
        });
        r?;
        for e in &self.summary.stats.extra {
            d.set_item(&e.name, e.last)?;
        }
        Ok(d)
    }

    /// The metrics' means over the frames after the initial one, by name.
    #[getter]
    fn mean_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.summary.stats.means;
        let d = PyDict::new(py);
        d.set_item("cohesion", m.cohesion)?;
        d.set_item("abs_cohesion_error", m.abs_cohesion_error)?;
        d.set_item("connectivity", m.connectivity)?;
        d.set_item("nearest_obstacle_mean", m.nearest_obstacle_mean)?;
        d.set_item("nearest_obstacle_min", m.nearest_obstacle_min)?;
        d.set_item("distance_to_goal", m.distance_to_goal)?;
        d.set_item("mean_speed", m.mean_speed)?;
        for e in &self.summary.stats.extra {
            d.set_item(&e.name, e.mean)?;
        }
        Ok(d)
    }

    fn __str__(&self) -> String {
        self.summary.to_string()
    }

    fn __repr__(&self) -> String {
        format!(
            "RunSummary(steps={}, end={}, trajectory_hash={:?})",
            self.summary.stats.steps,
            self.end
                .as_ref()
                .map_or("None".to_owned(), |e| format!("{e:?}")),
            self.trajectory_hash()
        )
    }
}

/// A simulation of a world, stepped (`step`) or run (`run`) from Python.
///
/// `Simulation(world, method=None, noise=0.0, instance=None, record=None,
/// controller=None, steps=None, gap_every=1, internals=None)`:
///
/// - `method`: a built-in method's name (`game`, `game-no-cohesion`, `game-no-obstacle`,
///   `greedy`, `random`, `orca`); default the world's own;
/// - `noise`: sensor noise, the standard deviation of each sensed position per axis as a
///   fraction of the sensed distance (the paper's 0.1);
/// - `instance`: run randomised instance k of the world (default: the file as written, as
///   `gamenav run` without `--instance`);
/// - `record`: a path to write the run's Rerun recording to (as `gamenav run --out`);
/// - `controller`: a Python callable deciding for the whole team in one call (see
///   `gamenav.Controller`), instead of a method;
/// - `steps`: the step limit instead of the world's; `gap_every`: measure the game's Nash
///   gap every so many steps (1, as `gamenav run`); `internals`: record the game's
///   internals (default: for teams of up to 100 robots).
#[pyclass(module = "gamenav._native", name = "Simulation")]
pub struct PySimulation {
    sim: Mutex<Simulation<'static>>,
    hub: Arc<Mutex<Hub>>,
    raised: Raised,
    stop: StopToken,
    world: PyWorld,
    robots: usize,
    max_speed: f64,
    outcome: Mutex<Option<(String, u64)>>,
}

fn parse_method(name: &str) -> PyResult<Method> {
    Method::parse(name).ok_or_else(|| {
        let known: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        PyValueError::new_err(format!(
            "unknown method {name:?}; the methods are {}",
            known.join(", ")
        ))
    })
}

impl PySimulation {
    fn lock(&self) -> PyResult<MutexGuard<'_, Simulation<'static>>> {
        self.sim.try_lock().map_err(|_| {
            GamenavError::new_err(
                "the simulation is running: an observer reads the frame it is given, not the \
                 simulation",
            )
        })
    }

    /// The error of a failed step or run: the Python exception that caused it, if any.
    fn failed(&self, e: impl std::fmt::Display) -> PyErr {
        take(&self.raised).unwrap_or_else(|| GamenavError::new_err(e.to_string()))
    }

    fn outcome(&self, o: &Outcome) {
        *self.outcome.lock().unwrap_or_else(|p| p.into_inner()) =
            Some((o.end.to_string(), o.steps));
    }

    fn summary(&self) -> PyRunSummary {
        let hub = self.hub.lock().unwrap_or_else(|p| p.into_inner());
        let end = self
            .outcome
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map(|(e, _)| e.clone());
        PyRunSummary {
            summary: hub.summary.clone(),
            end,
        }
    }

    /// Sets the actions of the next step: an (N, 2) array, or a dict robot -> (vx, vy).
    fn set_actions(
        &self,
        sim: &mut Simulation<'static>,
        actions: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let action_error = |e: gamenav::sim::ActionError| ActionError::new_err(e.to_string());
        if let Ok(d) = actions.cast::<PyDict>() {
            let mut set = Vec::with_capacity(d.len());
            for (k, v) in d.iter() {
                let robot: usize = k.extract().map_err(|_| {
                    ActionError::new_err(format!("actions: the key {k} is not a robot index"))
                })?;
                let (shape, xy) = read_f64(&v, &format!("actions[{robot}]"))?;
                if xy.len() != 2 || shape.len() != 1 {
                    return Err(ActionError::new_err(format!(
                        "actions[{robot}]: a velocity target is two numbers (vx, vy), got shape {shape:?}"
                    )));
                }
                set.push((robot, Vec2::new(xy[0], xy[1])));
            }
            // All or none: check every target before setting any.
            sim.clear_actions();
            for (robot, v) in set {
                if let Err(e) = sim.set_action(robot, v) {
                    sim.clear_actions();
                    return Err(action_error(e));
                }
            }
            return Ok(());
        }
        let (shape, v) = read_f64(actions, "actions")?;
        if shape != [self.robots, 2] {
            return Err(ActionError::new_err(format!(
                "actions: expected an array of shape ({}, 2), one velocity target per robot, or a \
                 dict robot -> target; got shape {shape:?}",
                self.robots
            )));
        }
        let targets: Vec<Vec2> = v.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect();
        sim.set_actions(&targets).map_err(action_error)
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (world, method=None, noise=0.0, instance=None, record=None,
                        controller=None, steps=None, gap_every=1, internals=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        world: PyRef<'_, PyWorld>,
        method: Option<&str>,
        noise: f64,
        instance: Option<u64>,
        record: Option<PathBuf>,
        controller: Option<Py<PyAny>>,
        steps: Option<u64>,
        gap_every: u64,
        internals: Option<bool>,
    ) -> PyResult<Self> {
        if !(noise.is_finite() && (0.0..=10.0).contains(&noise)) {
            return Err(PyValueError::new_err(format!(
                "noise {noise}: a fraction of the sensed distance from 0 to 10"
            )));
        }
        if let Some(n) = steps
            && !(1..=gamenav::world::MAX_STEPS).contains(&n)
        {
            return Err(PyValueError::new_err(format!(
                "steps {n}: from 1 to {}",
                gamenav::world::MAX_STEPS
            )));
        }
        if gap_every == 0 {
            return Err(PyValueError::new_err("gap_every: at least 1"));
        }
        if controller.is_some() && method.is_some() {
            return Err(PyValueError::new_err(
                "give a method or a controller, not both",
            ));
        }
        let pw = world.clone();
        let mut w = pw.world.clone();
        if let Some(k) = instance {
            w = w
                .instance(k)
                .map_err(|e| GamenavError::new_err(format!("{}: {e}", pw.path.display())))?;
        }
        let method = match method {
            Some(m) => parse_method(m)?,
            None => w.method,
        };
        let raised = Raised::default();
        let stop = StopToken::new();
        let hub = Arc::new(Mutex::new(Hub::default()));
        let robots = w.robot_count();
        let max_speed = w.team.max_speed;
        let mut b = Simulation::builder(w.clone())
            .noise(noise)
            .stop_token(stop.clone());
        let name = match controller {
            Some(c) => {
                let c = c.bind(py);
                if !c.is_callable() {
                    return Err(PyTypeError::new_err(
                        "controller: a callable taking the team's observations (a dict of \
                         arrays) and returning an (M, 2) array of velocity targets",
                    ));
                }
                let name = match c.getattr("name") {
                    Ok(n) if n.is_instance_of::<pyo3::types::PyString>() => n.extract()?,
                    _ => "python".to_owned(),
                };
                if name.is_empty() || name.contains([',', ' ', '\n']) {
                    return Err(PyValueError::new_err(format!(
                        "controller name {name:?}: no commas or spaces (it names outputs)"
                    )));
                }
                b = b.team_controller(Box::new(PyController {
                    name: name.clone(),
                    callable: c.clone().unbind(),
                    max_speed,
                    raised: raised.clone(),
                }));
                name
            }
            None => {
                let mut c = method.controller(&w);
                c.diagnose_every(gap_every);
                b = b.controller(c);
                method.name().to_owned()
            }
        };
        if let Some(n) = steps {
            b = b.steps(n);
        }
        b = b.boxed_observer(Box::new(HubObserver {
            hub: hub.clone(),
            raised: raised.clone(),
        }));
        if let Some(path) = &record {
            gamenav::files::check_target(
                path,
                "record",
                false,
                gamenav::record::is_recording,
                &[pw.path.as_path()],
            )
            .map_err(PyValueError::new_err)?;
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| {
                    GamenavError::new_err(format!("cannot create directory {}: {e}", dir.display()))
                })?;
            }
            let spec = RunSpec::new(&pw.path, &pw.text, pw.seed, instance, &name, noise, steps);
            let spec = RunSpec {
                nash_gap_every: gap_every,
                ..spec
            }
            .with_files(&w);
            let mut options = RecordOptions::for_team(robots);
            if let Some(i) = internals {
                options.internals = i;
            }
            options.spec = Some(spec);
            let recorder = Recorder::create(path, &w, &options).map_err(error)?;
            b = b.boxed_observer(Box::new(recorder));
        }
        let sim = py.detach(|| b.build()).map_err(error)?;
        Ok(Self {
            sim: Mutex::new(sim),
            hub,
            raised,
            stop,
            world: PyWorld { world: w, ..pw },
            robots,
            max_speed,
            outcome: Mutex::new(None),
        })
    }

    /// One control step. `actions`: None (every robot decides with the controller), an
    /// (N, 2) array of velocity targets for every robot, or a dict robot -> (vx, vy) for
    /// some of them (the rest decide with the controller). A target faster than the team's
    /// speed limit is scaled down to it; one that is not finite raises `ActionError` naming
    /// the robot, and then no target is set. Returns the new step count.
    #[pyo3(signature = (actions=None))]
    fn step(&self, py: Python<'_>, actions: Option<&Bound<'_, PyAny>>) -> PyResult<u64> {
        let mut sim = self.lock()?;
        if sim.is_finished() {
            return Err(GamenavError::new_err(
                "the run has finished (run() to its end, or close()); make a new Simulation",
            ));
        }
        match actions {
            Some(a) if !a.is_none() => self.set_actions(&mut sim, a)?,
            _ => sim.clear_actions(),
        }
        let sim = &mut *sim;
        let r = py.detach(|| sim.step().map(|f| f.step).map_err(|e| e.to_string()));
        r.map_err(|e| self.failed(e))
    }

    /// Runs until the run ends (its step limit, or the goal for worlds that stop there),
    /// or at most `steps` more steps, showing each frame to `observers` (callables, or
    /// objects with `on_frame(frame)`; one returning False ends the run there). A run that
    /// reaches its end is finished: its recording is complete. Ctrl-C ends the run within
    /// a step (the recording then keeps every frame up to it) and raises
    /// `KeyboardInterrupt`. Returns the run's summary so far.
    #[pyo3(signature = (steps=None, observers=None))]
    fn run(
        &self,
        py: Python<'_>,
        steps: Option<u64>,
        observers: Option<&Bound<'_, PyList>>,
    ) -> PyResult<PyRunSummary> {
        let mut guard = self.lock()?;
        if guard.is_finished() {
            return Err(GamenavError::new_err(
                "the run has finished (run() to its end, or close()); make a new Simulation",
            ));
        }
        {
            let mut hub = self.hub.lock().unwrap_or_else(|p| p.into_inner());
            hub.observers = observers
                .map(|l| l.iter().map(|o| o.unbind()).collect())
                .unwrap_or_default();
        }
        guard.clear_actions();
        let sim: &mut Simulation<'static> = &mut guard;
        let mut interrupt = None;
        // The run goes on another thread, so that this one (Python's main thread, which
        // alone sees signals) can check for Ctrl-C while it runs.
        let result = crate::watch_signals(py, &self.stop, &mut interrupt, move || {
            sim.run_for(steps.unwrap_or(u64::MAX))
        });
        self.hub
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .observers
            .clear();
        let result = match result {
            Ok(r) => r,
            Err(_) => return Err(GamenavError::new_err("the run panicked")),
        };
        let ended = match result {
            Ok(end) => end.is_some(),
            Err(e) => {
                let err = self.failed(e);
                let sim: &mut Simulation<'static> = &mut guard;
                let _ = py.detach(|| sim.close());
                return Err(interrupt.unwrap_or(err));
            }
        };
        if ended || interrupt.is_some() {
            let sim: &mut Simulation<'static> = &mut guard;
            let o = py.detach(|| sim.close()).map_err(error)?;
            self.outcome(&o);
        }
        drop(guard);
        if let Some(e) = interrupt {
            return Err(e);
        }
        if let Some(e) = take(&self.raised) {
            return Err(e);
        }
        Ok(self.summary())
    }

    /// Ends the run here: the observers are told (a recording is complete), the state
    /// stays readable. Returns the summary.
    fn close(&self, py: Python<'_>) -> PyResult<PyRunSummary> {
        let mut guard = self.lock()?;
        let sim: &mut Simulation<'static> = &mut guard;
        if !sim.is_finished() {
            let o = py.detach(|| sim.close()).map_err(error)?;
            self.outcome(&o);
        }
        drop(guard);
        Ok(self.summary())
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&self, py: Python<'_>, _args: &Bound<'_, pyo3::types::PyTuple>) -> PyResult<()> {
        self.close(py).map(|_| ())
    }

    /// The summary of the run so far (what `gamenav run` prints: `str(summary)`).
    #[getter]
    fn summary_so_far(&self) -> PyRunSummary {
        self.summary()
    }

    /// How the run has ended at the current frame ("step limit", "goal reached", ...), or
    /// None if it can go on.
    #[getter]
    fn end(&self) -> PyResult<Option<String>> {
        Ok(self.lock()?.end().map(|e| e.to_string()))
    }

    /// Whether the run was finished (run to its end, or closed).
    #[getter]
    fn finished(&self) -> PyResult<bool> {
        Ok(self.lock()?.is_finished())
    }

    /// The world being run (the instance, if one was asked for).
    #[getter]
    fn world(&self) -> PyWorld {
        self.world.clone()
    }

    /// Robots in the team.
    #[getter]
    fn robot_count(&self) -> usize {
        self.robots
    }

    /// The team's speed limit, m/s.
    #[getter]
    fn max_speed(&self) -> f64 {
        self.max_speed
    }

    /// The controller's name.
    #[getter]
    fn controller_name(&self) -> PyResult<String> {
        Ok(self.lock()?.controller_name().to_owned())
    }

    /// True positions, (N, 2) float64, m.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points(py, self.lock()?.positions())
    }

    /// True velocities, (N, 2) float64, m/s.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points(py, self.lock()?.velocities())
    }

    /// Headings, (N,) float64, radians (differential drive; empty for holonomic robots).
    #[getter]
    fn headings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let sim = self.lock()?;
        let h = sim.headings();
        array(py, h.iter().copied(), &[h.len()])
    }

    /// The team's goal now, (2,) float64.
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = self.lock()?.goal();
        array(py, [g.x, g.y].into_iter(), &[2])
    }

    /// Every robot's goal now, (N, 2): its own, or the team's.
    #[getter]
    fn goals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        points(py, &self.lock()?.goals())
    }

    /// Simulated time, s.
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(self.lock()?.time())
    }

    /// Control steps taken.
    #[getter]
    fn step_count(&self) -> PyResult<u64> {
        Ok(self.lock()?.step_count())
    }

    /// The current frame's metrics by name (the built-in ones: cohesion, connectivity,
    /// nearest_obstacle_mean, nearest_obstacle_min, distance_to_goal, mean_speed, reached).
    #[getter]
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let sim = self.lock()?;
        let d = PyDict::new(py);
        let mut r = Ok(());
        sim.frame().metric_values(&mut |n, v| {
            if r.is_ok() {
                r = d.set_item(n, v);
            }
        });
        r?;
        Ok(d)
    }

    /// The last step's contacts: counts, the deepest penetration, and the pairs in contact
    /// (`("robots", i, j)` or `("obstacle", robot, obstacle)`).
    #[getter]
    fn contacts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let sim = self.lock()?;
        let c = sim.contacts();
        let d = PyDict::new(py);
        d.set_item("robot_robot", c.robot_robot)?;
        d.set_item("robot_obstacle", c.robot_obstacle)?;
        d.set_item("started", c.started)?;
        d.set_item("started_robot_robot", c.started_robot_robot)?;
        d.set_item("deepest_penetration", c.deepest_penetration)?;
        let pairs = PyList::empty(py);
        for p in &c.pairs {
            match p {
                gamenav::sim::ContactPairId::Robots(i, j) => pairs.append(("robots", *i, *j))?,
                gamenav::sim::ContactPairId::RobotObstacle(i, k) => {
                    pairs.append(("obstacle", *i, *k))?
                }
            }
        }
        d.set_item("pairs", pairs)?;
        Ok(d)
    }

    /// Which robots are at their goal now, (N,) bool.
    #[getter]
    fn arrived<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let a = self.lock()?.arrived();
        array(py, a.iter().copied(), &[a.len()])
    }

    /// What the robots sense now (noise included): the dict of padded arrays a Python
    /// controller is given (see `gamenav.Controller`), for every robot.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let sim = self.lock()?;
        let obs: Vec<Observation> = (0..self.robots).map(|i| sim.observation(i)).collect();
        team_arrays(py, &obs)
    }

    fn __repr__(&self) -> String {
        format!(
            "Simulation(world={:?}, robots={})",
            self.world.world.name, self.robots
        )
    }
}
