//! `gamenav.World`: a world file's text, where it came from, and the world it parses to.

use std::path::{Path, PathBuf};

use gamenav::world;
use pyo3::prelude::*;

use crate::errors::{GamenavError, world_error};

/// A world: what a world file says (after any `set`), parsed and validated.
///
/// Load one with `World.load(path)` or `World.from_str(text, name=...)`; change a numeric
/// field with `world.set("controller.tau", 0.7)` (the command line's `--set` paths).
#[pyclass(module = "gamenav._native", name = "World")]
#[derive(Clone)]
pub struct PyWorld {
    /// The world file's path (its name in errors; relative paths in it start beside it).
    pub path: PathBuf,
    /// The text the world was parsed from (the file's, with settings applied).
    pub text: String,
    /// The seed given instead of the file's (`run --seed`).
    pub seed: Option<u64>,
    /// The settings applied, in order.
    pub settings: Vec<(String, f64)>,
    pub world: world::World,
}

impl PyWorld {
    fn parse(path: PathBuf, text: String, seed: Option<u64>) -> PyResult<Self> {
        let world = world::parse_with_seed(&text, &path, seed).map_err(world_error)?;
        Ok(Self {
            path,
            text,
            seed,
            settings: Vec::new(),
            world,
        })
    }
}

#[pymethods]
impl PyWorld {
    /// Reads and validates the world file at `path`; `seed` replaces the file's seed.
    /// Raises `gamenav.WorldError` naming the file, line, column and field of a fault.
    #[staticmethod]
    #[pyo3(signature = (path, seed=None))]
    fn load(path: PathBuf, seed: Option<u64>) -> PyResult<Self> {
        let text = world::read_text(&path).map_err(world_error)?;
        Self::parse(path, text, seed)
    }

    /// Parses world-file text; `name` is its file name in errors (and where relative
    /// paths in it, a map's image, start: the current directory for a bare name).
    #[staticmethod]
    #[pyo3(signature = (text, name="<string>.ron", seed=None))]
    fn from_str(text: String, name: &str, seed: Option<u64>) -> PyResult<Self> {
        Self::parse(PathBuf::from(name), text, seed)
    }

    /// Sets the numeric field `path` to `value`, validated as if the file said so
    /// (`controller.tau`, `team.max_speed`, `team.start.Grid.count`: the `--set` paths of
    /// the command line). Raises `gamenav.WorldError` for no such field or a value the
    /// field does not accept, and then leaves the world as it was. A simulation made
    /// before keeps the world it was made with.
    fn set(&mut self, path: &str, value: f64) -> PyResult<()> {
        let setting = vec![(path.to_owned(), value)];
        let text =
            world::set::apply_to_text(&self.text, &self.path, &setting).map_err(world_error)?;
        let mut w = Self::parse(self.path.clone(), text, self.seed)?;
        w.settings = std::mem::take(&mut self.settings);
        w.settings.extend(setting);
        *self = w;
        Ok(())
    }

    /// A copy of this world (`set` on it leaves this one as it is).
    fn copy(&self) -> Self {
        self.clone()
    }

    /// The value of the numeric field `path` (a `set` path), or None if the file has none.
    fn get(&self, path: &str) -> Option<f64> {
        world::set::value_in(&self.text, &self.path, path)
    }

    /// Randomised instance `k` of this world (its `randomize` section): the world a
    /// `Simulation(world, instance=k)` runs.
    fn instance(&self, k: u64) -> PyResult<Self> {
        let mut w = self.clone();
        w.world = self
            .world
            .instance(k)
            .map_err(|e| GamenavError::new_err(format!("{}: {e}", self.path.display())))?;
        Ok(w)
    }

    /// The world's name.
    #[getter]
    fn name(&self) -> &str {
        &self.world.name
    }

    /// The world file's path.
    #[getter]
    fn path(&self) -> &Path {
        &self.path
    }

    /// The world file's text, with the settings applied.
    #[getter]
    fn text(&self) -> &str {
        &self.text
    }

    /// The world's seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.world.seed
    }

    /// Which randomised instance this is (None: the file as written).
    #[getter]
    fn instance_index(&self) -> Option<u64> {
        self.world.instance
    }

    /// Robots in the team.
    #[getter]
    fn robot_count(&self) -> usize {
        self.world.robot_count()
    }

    /// The world's own method (`controller.method`).
    #[getter]
    fn method(&self) -> &'static str {
        self.world.method.name()
    }

    /// Control period, s.
    #[getter]
    fn control_period(&self) -> f64 {
        self.world.control_period
    }

    /// The step limit (control steps).
    #[getter]
    fn max_steps(&self) -> u64 {
        self.world.max_steps
    }

    /// The robots' speed limit, m/s.
    #[getter]
    fn max_speed(&self) -> f64 {
        self.world.team.max_speed
    }

    /// The robots' radius, m.
    #[getter]
    fn radius(&self) -> f64 {
        self.world.team.radius
    }

    /// Sensing distance, m (infinite: every robot senses everything).
    #[getter]
    fn sensing_range(&self) -> f64 {
        self.world.sensor.range
    }

    /// The game's ideal distance R and collision distance tau, m.
    #[getter]
    fn ideal_distance(&self) -> f64 {
        self.world.game.ideal_distance
    }

    #[getter]
    fn tau(&self) -> f64 {
        self.world.game.tau
    }

    /// Whether the robots have a differential drive (else holonomic).
    #[getter]
    fn differential_drive(&self) -> bool {
        !matches!(
            self.world.team.kinematics,
            gamenav::kinematics::Kinematics::Holonomic
        )
    }

    /// What `gamenav check` prints of the world.
    fn describe(&self) -> String {
        self.world.describe()
    }

    /// The warnings `gamenav check` prints (the paper's stability condition, say).
    fn warnings(&self) -> Vec<String> {
        self.world.warnings()
    }

    fn __repr__(&self) -> String {
        format!(
            "World(name={:?}, path={:?}, robots={})",
            self.world.name,
            self.path.display().to_string(),
            self.world.robot_count()
        )
    }
}
