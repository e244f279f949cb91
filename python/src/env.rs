//! The environments' Rust side: a team whose robots (all, or some) are driven by a policy's
//! velocity targets, with fixed-size observations and the rewards computed in Rust, one
//! world (`TeamEnv`) or many stepped at once on rayon's threads (`VectorEnv`). The
//! PettingZoo and Gymnasium classes (python/gamenav/env.py) are thin layers over them.

use gamenav::controller::{Method, Observation};
use gamenav::geom::Vec2;
use gamenav::sim::{ContactPairId, Schedule, Simulation};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

use crate::arrays::{array, read_f64};
use crate::errors::{GamenavError, error};
use crate::world::PyWorld;

/// What an environment is made of (shared by its resets and by every world of a vector).
#[derive(Clone)]
struct EnvSpec {
    world: gamenav::world::World,
    /// The robots the policy drives (the others run `method`).
    agents: Vec<usize>,
    method: Method,
    noise: f64,
    max_steps: u64,
    /// Nearest neighbours and obstacle points in an observation.
    k_neighbours: usize,
    k_obstacles: usize,
    weights: Weights,
}

/// The reward's weights (see `reward`).
#[derive(Clone, Copy)]
struct Weights {
    goal: f64,
    cohesion: f64,
    obstacle: f64,
    contact: f64,
    arrival: f64,
}

impl EnvSpec {
    fn obs_dim(&self) -> usize {
        4 + 5 * self.k_neighbours + 3 * self.k_obstacles
    }

    /// Observation of robot `i` from `obs`, into `out` (obs_dim values), relative to it:
    /// goal offset (2), own velocity (2), the K nearest sensed neighbours' offsets and
    /// relative velocities with a presence flag (5 each), the L nearest sensed obstacle
    /// points' offsets with a presence flag (3 each); absent ones zero.
    fn write_obs(&self, obs: &Observation, out: &mut [f32]) {
        out.fill(0.0);
        let p = obs.position;
        let g = obs.goal - p;
        out[0] = g.x as f32;
        out[1] = g.y as f32;
        out[2] = obs.velocity.x as f32;
        out[3] = obs.velocity.y as f32;
        let order = gamenav::geom::nearest_first(p, &obs.neighbours);
        for (slot, &(_, j)) in order.iter().take(self.k_neighbours).enumerate() {
            let d = obs.neighbours[j] - p;
            let v = obs.neighbour_velocities[j] - obs.velocity;
            let o = &mut out[4 + 5 * slot..4 + 5 * slot + 5];
            o.copy_from_slice(&[d.x as f32, d.y as f32, v.x as f32, v.y as f32, 1.0]);
        }
        let base = 4 + 5 * self.k_neighbours;
        let order = gamenav::geom::nearest_first(p, &obs.obstacles);
        for (slot, &(_, j)) in order.iter().take(self.k_obstacles).enumerate() {
            let d = obs.obstacles[j] - p;
            let o = &mut out[base + 3 * slot..base + 3 * slot + 3];
            o.copy_from_slice(&[d.x as f32, d.y as f32, 1.0]);
        }
    }
}

/// One world's episode.
struct Episode {
    sim: Simulation<'static>,
    /// Each agent's distance to its goal at the current frame.
    distance: Vec<f64>,
    /// Agents that have arrived (terminated).
    done: Vec<bool>,
    /// The observations of the current frame (agents x obs_dim).
    obs: Vec<f32>,
    /// Reused observation.
    scratch: Observation,
}

/// What one step gives back, per agent.
#[derive(Default, Clone)]
struct StepOut {
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: bool,
    contacts: Vec<u32>,
}

impl Episode {
    fn start(spec: &EnvSpec, instance: u64) -> anyhow::Result<Self> {
        let w = if spec.world.randomize.is_empty() {
            // A world without randomised instances: every episode is the file as written
            // (its sensor noise still seeded by the instance).
            let mut w = spec.world.clone();
            w.instance = Some(instance);
            w
        } else {
            spec.world
                .instance(instance)
                .map_err(|e| anyhow::anyhow!("instance {instance}: {e}"))?
        };
        let mut c = spec.method.controller(&w);
        // The reward never reads the game's Nash gap.
        c.diagnose_every(0);
        let sim = Simulation::builder(w)
            .controller(c)
            .noise(spec.noise)
            .steps(spec.max_steps)
            .schedule(Schedule::Serial)
            .build()?;
        let mut e = Episode {
            distance: Vec::new(),
            done: vec![false; spec.agents.len()],
            obs: vec![0.0; spec.agents.len() * spec.obs_dim()],
            scratch: Observation::default(),
            sim,
        };
        e.distance = e.distances(spec);
        e.observe(spec);
        Ok(e)
    }

    fn distances(&self, spec: &EnvSpec) -> Vec<f64> {
        let goals = self.sim.goals();
        let p = self.sim.positions();
        spec.agents
            .iter()
            .map(|&i| (p[i] - goals[i]).norm())
            .collect()
    }

    fn observe(&mut self, spec: &EnvSpec) {
        let d = spec.obs_dim();
        for (a, &i) in spec.agents.iter().enumerate() {
            self.sim.observe_into(i, &mut self.scratch);
            spec.write_obs(&self.scratch, &mut self.obs[a * d..(a + 1) * d]);
        }
    }

    /// One step with the agents' targets `actions` (agents x 2; arrived agents hold still).
    fn step(&mut self, spec: &EnvSpec, actions: &[f64]) -> anyhow::Result<StepOut> {
        for (a, &i) in spec.agents.iter().enumerate() {
            let v = if self.done[a] {
                Vec2::zeros()
            } else {
                Vec2::new(actions[2 * a], actions[2 * a + 1])
            };
            self.sim.set_action(i, v)?;
        }
        self.sim.step()?;
        let n = self.sim.positions().len();
        let mut touching = vec![0u32; n];
        for p in &self.sim.contacts().pairs {
            match *p {
                ContactPairId::Robots(i, j) => {
                    touching[i as usize] += 1;
                    touching[j as usize] += 1;
                }
                ContactPairId::RobotObstacle(i, _) => touching[i as usize] += 1,
            }
        }
        self.observe(spec);
        let distance = self.distances(spec);
        let arrived = self.sim.arrived();
        let w = &spec.weights;
        let world = self.sim.world();
        let (ideal, tau, radius) = (world.game.ideal_distance, world.game.tau, world.team.radius);
        let mut out = StepOut {
            truncated: self.sim.step_count() >= spec.max_steps,
            ..StepOut::default()
        };
        for (a, &i) in spec.agents.iter().enumerate() {
            if self.done[a] {
                out.reward.push(0.0);
                out.terminated.push(true);
                out.contacts.push(0);
                continue;
            }
            self.sim.observe_into(i, &mut self.scratch);
            let o = &self.scratch;
            // The paper's cohesion measure, per robot: its mean distance to the neighbours
            // it senses, against the ideal distance R.
            let cohesion = if o.neighbours.is_empty() {
                0.0
            } else {
                let mean = o
                    .neighbours
                    .iter()
                    .map(|q| (q - o.position).norm())
                    .sum::<f64>()
                    / o.neighbours.len() as f64;
                let e = (mean - ideal) / ideal;
                e * e
            };
            let clearance = o
                .obstacles
                .iter()
                .map(|q| (q - o.position).norm() - radius)
                .fold(f64::INFINITY, f64::min);
            let too_close = if clearance < tau {
                (tau - clearance.max(0.0)) / tau
            } else {
                0.0
            };
            let arrives = arrived[i];
            let r = w.goal * (self.distance[a] - distance[a])
                - w.cohesion * cohesion * world.control_period
                - w.obstacle * too_close
                - w.contact * f64::from(touching[i])
                + if arrives { w.arrival } else { 0.0 };
            out.reward.push(r as f32);
            out.terminated.push(arrives);
            out.contacts.push(touching[i]);
            self.done[a] = arrives;
        }
        self.distance = distance;
        Ok(out)
    }
}

#[allow(clippy::too_many_arguments)]
fn build_spec(
    world: &PyWorld,
    agents: Option<Vec<usize>>,
    method: Option<&str>,
    noise: f64,
    max_steps: Option<u64>,
    k_neighbours: usize,
    k_obstacles: usize,
    weights: Option<&Bound<'_, PyDict>>,
) -> PyResult<EnvSpec> {
    let w = world.world.clone();
    let n = w.robot_count();
    let agents = agents.unwrap_or_else(|| (0..n).collect());
    if agents.is_empty() || agents.iter().any(|&i| i >= n) {
        return Err(PyValueError::new_err(format!(
            "agents {agents:?}: robot indices below {n}, at least one"
        )));
    }
    let mut sorted = agents.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != agents.len() {
        return Err(PyValueError::new_err("agents: each robot once"));
    }
    if !(noise.is_finite() && (0.0..=10.0).contains(&noise)) {
        return Err(PyValueError::new_err(format!(
            "noise {noise}: from 0 to 10"
        )));
    }
    let method = match method {
        Some(m) => Method::parse(m)
            .ok_or_else(|| PyValueError::new_err(format!("unknown method {m:?}")))?,
        None => w.method,
    };
    let p = &w.game;
    let mut weights_ = Weights {
        goal: p.beta1,
        cohesion: p.beta2,
        obstacle: p.beta3 * 10.0,
        contact: 1.0,
        arrival: 1.0,
    };
    if let Some(d) = weights {
        for (k, v) in d.iter() {
            let k: String = k.extract()?;
            let v: f64 = v.extract()?;
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "reward weight {k}: not finite"
                )));
            }
            match k.as_str() {
                "goal" => weights_.goal = v,
                "cohesion" => weights_.cohesion = v,
                "obstacle" => weights_.obstacle = v,
                "contact" => weights_.contact = v,
                "arrival" => weights_.arrival = v,
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "reward weight {k:?}: one of goal, cohesion, obstacle, contact, arrival"
                    )));
                }
            }
        }
    }
    let max_steps = max_steps.unwrap_or(w.max_steps);
    if !(1..=gamenav::world::MAX_STEPS).contains(&max_steps) {
        return Err(PyValueError::new_err(format!(
            "max_steps {max_steps}: at least 1"
        )));
    }
    Ok(EnvSpec {
        world: w,
        agents,
        method,
        noise,
        max_steps,
        k_neighbours,
        k_obstacles,
        weights: weights_,
    })
}

/// The Rust side of `gamenav.env.parallel_env` and `single_agent_env`: one world whose
/// `agents` are driven by actions (the other robots run `method`, default the world's).
#[pyclass(module = "gamenav._native", name = "TeamEnv")]
pub struct PyTeamEnv {
    spec: EnvSpec,
    episode: std::sync::Mutex<Option<Episode>>,
}

fn obs_array<'py>(
    py: Python<'py>,
    obs: &[f32],
    rows: usize,
    dim: usize,
) -> PyResult<Bound<'py, PyAny>> {
    array(py, obs.iter().copied(), &[rows, dim])
}

#[pymethods]
impl PyTeamEnv {
    #[new]
    #[pyo3(signature = (world, agents=None, method=None, noise=0.0, max_steps=None,
                        k_neighbours=6, k_obstacles=6, weights=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        world: PyRef<'_, PyWorld>,
        agents: Option<Vec<usize>>,
        method: Option<&str>,
        noise: f64,
        max_steps: Option<u64>,
        k_neighbours: usize,
        k_obstacles: usize,
        weights: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let spec = build_spec(
            &world,
            agents,
            method,
            noise,
            max_steps,
            k_neighbours,
            k_obstacles,
            weights,
        )?;
        Ok(Self {
            spec,
            episode: std::sync::Mutex::new(None),
        })
    }

    /// Robots the policy drives, in order.
    #[getter]
    fn agents(&self) -> Vec<usize> {
        self.spec.agents.clone()
    }

    /// Length of one agent's observation vector.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim()
    }

    #[getter]
    fn max_speed(&self) -> f64 {
        self.spec.world.team.max_speed
    }

    #[getter]
    fn max_steps(&self) -> u64 {
        self.spec.max_steps
    }

    /// Starts an episode on randomised instance `instance` of the world (the file as
    /// written, for a world without `randomize`); returns the observations (agents x
    /// obs_dim, float32).
    fn reset<'py>(&self, py: Python<'py>, instance: u64) -> PyResult<Bound<'py, PyAny>> {
        let spec = &self.spec;
        let e = py
            .detach(|| Episode::start(spec, instance))
            .map_err(error)?;
        let a = obs_array(py, &e.obs, spec.agents.len(), spec.obs_dim());
        *self.episode.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
        a
    }

    /// One step with `actions` (agents x 2 velocity targets; those of arrived agents are
    /// ignored). Returns (observations, rewards, terminated, truncated, contacts): per
    /// agent but `truncated` (the step limit, for all).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        bool,
        Bound<'py, PyAny>,
    )> {
        let spec = &self.spec;
        let m = spec.agents.len();
        let (shape, v) = read_f64(actions, "actions")?;
        if shape != [m, 2] {
            return Err(crate::errors::ActionError::new_err(format!(
                "actions: expected shape ({m}, 2), got {shape:?}"
            )));
        }
        let mut guard = self.episode.lock().unwrap_or_else(|p| p.into_inner());
        let e = guard
            .as_mut()
            .ok_or_else(|| GamenavError::new_err("step before reset"))?;
        let out = py.detach(|| e.step(spec, &v)).map_err(error)?;
        Ok((
            obs_array(py, &e.obs, m, spec.obs_dim())?,
            array(py, out.reward.iter().copied(), &[m])?,
            array(py, out.terminated.iter().copied(), &[m])?,
            out.truncated,
            array(py, out.contacts.iter().map(|&c| c as i64), &[m])?,
        ))
    }

    /// The robots' true positions now (N x 2), for drawing.
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let guard = self.episode.lock().unwrap_or_else(|p| p.into_inner());
        let e = guard
            .as_ref()
            .ok_or_else(|| GamenavError::new_err("no episode: reset first"))?;
        crate::arrays::points(py, e.sim.positions())
    }

    /// Every robot's goal now (N x 2).
    fn goals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let guard = self.episode.lock().unwrap_or_else(|p| p.into_inner());
        let e = guard
            .as_ref()
            .ok_or_else(|| GamenavError::new_err("no episode: reset first"))?;
        crate::arrays::points(py, &e.sim.goals())
    }
}

/// Many worlds stepped at once in Rust (rayon's threads, one Python call a step): every
/// robot of every world is an agent. A world whose episode ends (every agent arrived, or
/// the step limit) starts its next instance at once (its last observation is in the
/// step's `final_obs`).
#[pyclass(module = "gamenav._native", name = "VectorEnv")]
pub struct PyVectorEnv {
    spec: EnvSpec,
    episodes: std::sync::Mutex<Vec<Episode>>,
    next_instance: std::sync::atomic::AtomicU64,
}

#[pymethods]
impl PyVectorEnv {
    #[new]
    #[pyo3(signature = (world, num_envs, method=None, noise=0.0, max_steps=None,
                        k_neighbours=6, k_obstacles=6, weights=None, seed=0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        world: PyRef<'_, PyWorld>,
        num_envs: usize,
        method: Option<&str>,
        noise: f64,
        max_steps: Option<u64>,
        k_neighbours: usize,
        k_obstacles: usize,
        weights: Option<&Bound<'_, PyDict>>,
        seed: u64,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs: at least 1"));
        }
        let spec = build_spec(
            &world,
            None,
            method,
            noise,
            max_steps,
            k_neighbours,
            k_obstacles,
            weights,
        )?;
        let s = &spec;
        let episodes = py
            .detach(|| {
                (0..num_envs as u64)
                    .into_par_iter()
                    .map(|k| Episode::start(s, seed + k))
                    .collect::<anyhow::Result<Vec<_>>>()
            })
            .map_err(error)?;
        Ok(Self {
            spec,
            episodes: std::sync::Mutex::new(episodes),
            next_instance: (seed + num_envs as u64).into(),
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.episodes
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .len()
    }

    /// Agents per world (its robots).
    #[getter]
    fn agents(&self) -> usize {
        self.spec.agents.len()
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim()
    }

    #[getter]
    fn max_speed(&self) -> f64 {
        self.spec.world.team.max_speed
    }

    /// The observations now, (num_envs, agents, obs_dim) float32.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let eps = self.episodes.lock().unwrap_or_else(|p| p.into_inner());
        let (m, d) = (self.spec.agents.len(), self.spec.obs_dim());
        array(
            py,
            eps.iter()
                .flat_map(|e| e.obs.iter().copied())
                .collect::<Vec<_>>()
                .into_iter(),
            &[eps.len(), m, d],
        )
    }

    /// One step of every world: `actions` (num_envs, agents, 2) velocity targets, or None
    /// for every robot to run the method (the built-in controller: for timing it). Returns
    /// (observations, rewards, terminated, truncated, ended): observations (num_envs,
    /// agents, obs_dim), rewards and terminated (num_envs, agents), truncated and ended
    /// (num_envs,): `ended` worlds were reset to a new instance after this step.
    #[pyo3(signature = (actions=None))]
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
    )> {
        let spec = &self.spec;
        let mut eps = self.episodes.lock().unwrap_or_else(|p| p.into_inner());
        let (e_n, m, d) = (eps.len(), spec.agents.len(), spec.obs_dim());
        let v = match actions {
            Some(a) if !a.is_none() => {
                let (shape, v) = read_f64(a, "actions")?;
                if shape != [e_n, m, 2] {
                    return Err(crate::errors::ActionError::new_err(format!(
                        "actions: expected shape ({e_n}, {m}, 2), got {shape:?}"
                    )));
                }
                Some(v)
            }
            _ => None,
        };
        let next = &self.next_instance;
        let all: &mut Vec<Episode> = &mut eps;
        let outs = py
            .detach(|| {
                all.par_iter_mut()
                    .enumerate()
                    .map(|(k, e)| -> anyhow::Result<(StepOut, bool)> {
                        let out = match &v {
                            Some(v) => e.step(spec, &v[k * m * 2..(k + 1) * m * 2])?,
                            None => builtin_step(e, spec)?,
                        };
                        let ended = out.truncated || out.terminated.iter().all(|&t| t);
                        if ended {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            *e = Episode::start(spec, i)?;
                        }
                        Ok((out, ended))
                    })
                    .collect::<anyhow::Result<Vec<_>>>()
            })
            .map_err(error)?;
        let obs = array(
            py,
            eps.iter()
                .flat_map(|e| e.obs.iter().copied())
                .collect::<Vec<_>>()
                .into_iter(),
            &[e_n, m, d],
        )?;
        let rewards = array(
            py,
            outs.iter()
                .flat_map(|(o, _)| o.reward.iter().copied())
                .collect::<Vec<_>>()
                .into_iter(),
            &[e_n, m],
        )?;
        let terminated = array(
            py,
            outs.iter()
                .flat_map(|(o, _)| o.terminated.iter().copied())
                .collect::<Vec<_>>()
                .into_iter(),
            &[e_n, m],
        )?;
        let truncated = array(py, outs.iter().map(|(o, _)| o.truncated), &[e_n])?;
        let ended = array(py, outs.iter().map(|(_, e)| *e), &[e_n])?;
        Ok((obs, rewards, terminated, truncated, ended))
    }
}

/// A step in which every robot runs the method (no actions), observed as an agent step.
fn builtin_step(e: &mut Episode, spec: &EnvSpec) -> anyhow::Result<StepOut> {
    e.sim.clear_actions();
    e.sim.step()?;
    e.observe(spec);
    let m = spec.agents.len();
    let arrived = e.sim.arrived();
    Ok(StepOut {
        reward: vec![0.0; m],
        terminated: spec.agents.iter().map(|&i| arrived[i]).collect(),
        truncated: e.sim.step_count() >= spec.max_steps,
        contacts: vec![0; m],
    })
}
