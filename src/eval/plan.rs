//! What an evaluation runs: its worlds, configurations (a built-in method or your own
//! controller, at a noise level) and instances; shards of it.

use std::path::{Path, PathBuf};

use anyhow::bail;

use crate::controller::Method;
use crate::world::World;
use crate::world::set::Setting;

/// Makes the controller of one run of a world (a [`Method`], or a controller of the
/// library's user: see `examples/custom_controller.rs`).
pub type ControllerFactory =
    std::sync::Arc<dyn Fn(&World) -> Box<dyn crate::controller::Controller> + Send + Sync>;

/// Makes one run's instance of a user's metric ([`crate::sim::Metric`]) for its world.
pub type MetricFactory =
    std::sync::Arc<dyn Fn(&World) -> Box<dyn crate::sim::Metric> + Send + Sync>;

/// A metric of the library's user measured in every run of an evaluation: its name (the
/// `NAME_final` and `NAME_mean` columns of `runs.csv`) and how to make it.
#[derive(Clone)]
pub struct MetricSpec {
    /// The metric's name ([`crate::sim::Metric::name`] of what `factory` makes).
    pub name: String,
    /// Makes it; `None` in a plan read back from `plan.txt`.
    factory: Option<MetricFactory>,
}

impl std::fmt::Debug for MetricSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MetricSpec")
            .field("name", &self.name)
            .finish()
    }
}

impl MetricSpec {
    /// The metric called `name` (see [`crate::sim::check_metric_name`]), made by `make`
    /// for each run's world.
    pub fn new(
        name: &str,
        make: impl Fn(&World) -> Box<dyn crate::sim::Metric> + Send + Sync + 'static,
    ) -> anyhow::Result<Self> {
        crate::sim::check_metric_name(name)?;
        let columns = [format!("{name}_final"), format!("{name}_mean")];
        anyhow::ensure!(
            !super::table::HEADER
                .split(',')
                .any(|c| columns.iter().any(|n| n == c)),
            "metric name {name:?}: its columns {} are runs.csv's own",
            columns.join(", ")
        );
        anyhow::ensure!(
            !super::CURVE_METRICS.contains(&name),
            "metric name {name:?} is a built-in curve's"
        );
        Ok(Self {
            name: name.to_owned(),
            factory: Some(std::sync::Arc::new(make)),
        })
    }

    /// The metric for a run of `world`; errors if it is not called as the spec says.
    pub fn make(&self, world: &World) -> anyhow::Result<Box<dyn crate::sim::Metric>> {
        let Some(f) = &self.factory else {
            bail!(
                "metric {} has no factory (a plan read back from plan.txt)",
                self.name
            )
        };
        let m = f(world);
        anyhow::ensure!(
            m.name() == self.name,
            "metric {:?} is made as one called {:?}",
            self.name,
            m.name()
        );
        Ok(m)
    }
}

/// One compared configuration: a controller at a sensor-noise level.
#[derive(Clone)]
pub struct Config {
    /// The controller's name in outputs.
    pub method: String,
    /// Sensor noise, a fraction of the sensed distance.
    pub noise: f64,
    /// Makes the controller; `None` in a plan read back from `plan.txt` (merging needs only
    /// the names).
    factory: Option<ControllerFactory>,
}

impl std::fmt::Debug for Config {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Config")
            .field("method", &self.method)
            .field("noise", &self.noise)
            .finish()
    }
}

impl PartialEq for Config {
    fn eq(&self, o: &Self) -> bool {
        self.method == o.method && self.noise == o.noise
    }
}

impl Config {
    /// One of the built-in methods at `noise`.
    pub fn method(method: Method, noise: f64) -> Self {
        Self {
            method: method.name().to_owned(),
            noise,
            factory: Some(std::sync::Arc::new(move |w: &World| method.controller(w))),
        }
    }

    /// A controller of the library's user, called `name` in the outputs, at `noise`; `make`
    /// builds it for each run's world. `name` may not be a built-in method's, and must be
    /// a word (letters, digits, `-`, `_`); it is the controller's own
    /// ([`crate::controller::Controller::name`]): a run whose controller is called otherwise
    /// fails before it starts.
    pub fn custom(
        name: &str,
        noise: f64,
        make: impl Fn(&World) -> Box<dyn crate::controller::Controller> + Send + Sync + 'static,
    ) -> anyhow::Result<Self> {
        anyhow::ensure!(
            !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'),
            "controller name {name:?}: use letters, digits, '-' and '_' only (it is a CSV field and a file name)"
        );
        anyhow::ensure!(
            Method::parse(name).is_none(),
            "controller name {name:?} is a built-in method's"
        );
        anyhow::ensure!(
            noise.is_finite() && noise >= 0.0,
            "noise {noise}: must be finite and non-negative"
        );
        Ok(Self {
            method: name.to_owned(),
            noise,
            factory: Some(std::sync::Arc::new(make)),
        })
    }

    /// The built-in method this configuration runs, if it is one.
    pub fn builtin(&self) -> Option<Method> {
        Method::parse(&self.method)
    }

    /// The controller for a run of `world`.
    pub fn controller(
        &self,
        world: &World,
    ) -> anyhow::Result<Box<dyn crate::controller::Controller>> {
        match &self.factory {
            Some(f) => {
                let c = f(world);
                // One name: the configuration's is the controller's (runs.csv's method).
                anyhow::ensure!(
                    c.name() == self.method,
                    "configuration {:?} made a controller called {:?}: Controller::name must be the name given to Config::custom",
                    self.method,
                    c.name()
                );
                Ok(c)
            }
            None => bail!(
                "configuration {} has no controller (a plan read back from plan.txt)",
                self.label()
            ),
        }
    }

    /// Name in file and entity names: `game`, `game_noise0.1`.
    pub fn file_name(&self) -> String {
        if self.noise > 0.0 {
            format!("{}_noise{}", self.method, fmt_num(self.noise))
        } else {
            self.method.clone()
        }
    }

    /// Label used in tables and figures, e.g. `game` or `game +10% noise`.
    pub fn label(&self) -> String {
        if self.noise > 0.0 {
            format!("{} +{}% noise", self.method, fmt_num(self.noise * 100.0))
        } else {
            self.method.clone()
        }
    }
}

/// The default evaluation: the paper's five methods and ORCA without noise, and the game
/// with 10% noise (the paper's evaluation plus ORCA).
pub fn paper_configs() -> Vec<Config> {
    let mut c: Vec<Config> = Method::PAPER_AND_ORCA
        .iter()
        .map(|&m| Config::method(m, 0.0))
        .collect();
    c.insert(1, Config::method(Method::Game, 0.1));
    c
}

/// The paper worlds, the default of `--worlds`.
pub const PAPER_WORLDS: [&str; 3] = [
    "worlds/obstacle_field.ron",
    "worlds/area_obstacles.ron",
    "worlds/dynamic_goal.ron",
];

/// What an evaluation runs: every world, with every combination of the swept settings'
/// values (a *variant* of the world), with every configuration, on instances `0..runs`.
#[derive(Clone, Debug)]
pub struct Plan {
    pub worlds: Vec<PathBuf>,
    /// World-file fields swept (`eval --set PATH=VALUES`): the plan runs the product of their
    /// values, the first setting outermost. Empty: each world as its file says.
    pub settings: Vec<Setting>,
    pub configs: Vec<Config>,
    pub runs: u64,
    /// The game measures its Nash gap in the games of the control steps that are a multiple
    /// of this ([`crate::controller::Controller::diagnose_every`]): [`GAP_EVERY`] by
    /// default, 1 for every game. It changes no trajectory, only the gap columns.
    pub gap_every: u64,
    /// Metrics of the library's user, measured in every run: two `runs.csv` columns each
    /// (`NAME_final`, `NAME_mean`), after the built-in ones. Empty by default.
    pub metrics: Vec<MetricSpec>,
}

/// The evaluation's default [`Plan::gap_every`]: the Nash gap of every 4th step's games,
/// which keeps its cost in `eval --paper` under 10% (see PERFORMANCE.md).
pub const GAP_EVERY: u64 = 4;

/// One run of the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunKey {
    pub world: usize,
    /// Index into [`Plan::variants`] (0 without settings).
    pub variant: usize,
    pub config: usize,
    pub instance: u64,
}

impl Plan {
    /// A plan of `worlds` without settings.
    pub fn new(worlds: Vec<PathBuf>, configs: Vec<Config>, runs: u64) -> Self {
        Self {
            worlds,
            settings: Vec::new(),
            configs,
            runs,
            gap_every: GAP_EVERY,
            metrics: Vec::new(),
        }
    }

    /// The plan with `metric` measured in every run too; errors if its name is taken.
    pub fn with_metric(mut self, metric: MetricSpec) -> anyhow::Result<Self> {
        anyhow::ensure!(
            !self.metrics.iter().any(|m| m.name == metric.name),
            "metric {:?} is given twice",
            metric.name
        );
        self.metrics.push(metric);
        Ok(self)
    }

    /// The metrics drawn as curves (`curves.csv`, `curve_sums.csv`, `curves.rrd`, the
    /// figures), in order: the built-in [`super::CURVE_METRICS`], then the user's metrics.
    pub fn curve_metrics(&self) -> Vec<String> {
        super::CURVE_METRICS
            .iter()
            .map(|m| (*m).to_owned())
            .chain(self.metrics.iter().map(|m| m.name.clone()))
            .collect()
    }

    /// The header of `runs.csv` without setting columns: [`super::table::HEADER`], then
    /// each user metric's two columns.
    pub fn runs_header(&self) -> String {
        let mut h = super::table::HEADER.to_owned();
        for m in &self.metrics {
            h += &format!(",{0}_final,{0}_mean", m.name);
        }
        h
    }

    /// The values of the settings in each variant: the product of the settings' values,
    /// the first setting outermost, the last varying fastest. One empty variant without
    /// settings.
    pub fn variants(&self) -> Vec<Vec<f64>> {
        let mut variants = vec![Vec::new()];
        for s in &self.settings {
            variants = variants
                .iter()
                .flat_map(|v| {
                    s.values.iter().map(move |&x| {
                        let mut next = v.clone();
                        next.push(x);
                        next
                    })
                })
                .collect();
        }
        variants
    }

    /// How many variants [`Self::variants`] gives: the product of the settings' value counts.
    pub fn variant_count(&self) -> usize {
        self.settings.iter().map(|s| s.values.len()).product()
    }

    /// The (path, value) pairs of a variant's values, as [`crate::world::set::apply_to_text`]
    /// takes them.
    pub fn assignments(&self, values: &[f64]) -> Vec<(String, f64)> {
        self.settings
            .iter()
            .zip(values)
            .map(|(s, &v)| (s.path.clone(), v))
            .collect()
    }

    /// The swept paths, in order.
    pub fn setting_paths(&self) -> Vec<String> {
        self.settings.iter().map(|s| s.path.clone()).collect()
    }

    /// A variant's values for labels: `tau=0.6 alpha=0.1` (each path's last name, or the
    /// whole path where two settings share a last name); empty without settings.
    pub fn variant_label(&self, values: &[f64]) -> String {
        let last = |p: &str| p.rsplit('.').next().unwrap_or(p).to_owned();
        let lasts: Vec<String> = self.settings.iter().map(|s| last(&s.path)).collect();
        self.settings
            .iter()
            .zip(values)
            .enumerate()
            .map(|(k, (s, v))| {
                let shared = lasts.iter().filter(|l| **l == lasts[k]).count() > 1;
                let name = if shared {
                    s.path.clone()
                } else {
                    lasts[k].clone()
                };
                format!("{name}={}", fmt_num(*v))
            })
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// A variant's values for file and entity names: `_tau0.6_alpha0.1` (named as in
    /// [`Self::variant_label`]); empty without settings.
    pub fn variant_slug(&self, values: &[f64]) -> String {
        self.variant_label(values)
            .split(' ')
            .filter(|p| !p.is_empty())
            .map(|p| format!("_{}", p.replace('=', "")))
            .collect()
    }

    /// Every run, world-major, then variant, then configuration, then instance.
    pub fn keys(&self) -> Vec<RunKey> {
        let variants = self.variant_count();
        let mut v = Vec::new();
        for world in 0..self.worlds.len() {
            for variant in 0..variants {
                for config in 0..self.configs.len() {
                    for instance in 0..self.runs {
                        v.push(RunKey {
                            world,
                            variant,
                            config,
                            instance,
                        });
                    }
                }
            }
        }
        v
    }

    /// The index in [`Self::keys`] of a run.
    pub(crate) fn index(&self, key: RunKey) -> usize {
        let variants = self.variant_count();
        let runs = self.runs as usize;
        ((key.world * variants + key.variant) * self.configs.len() + key.config) * runs
            + key.instance as usize
    }

    /// The index of a variant in [`Self::variants`] by its values (the first setting the
    /// most significant digit).
    pub(crate) fn variant_index(&self, values: &[f64]) -> Option<usize> {
        if values.len() != self.settings.len() {
            return None;
        }
        self.settings
            .iter()
            .zip(values)
            .try_fold(0, |index, (s, v)| {
                Some(index * s.values.len() + s.values.iter().position(|x| x == v)?)
            })
    }

    /// The plan as text: written as `plan.txt`, compared by `merge`.
    pub fn describe(&self, names: &[String], files: &[Vec<InputFile>]) -> String {
        let mut s = String::new();
        for (k, (path, name)) in self.worlds.iter().zip(names).enumerate() {
            s += &format!("world {name} {}\n", path.display());
            for f in files.get(k).into_iter().flatten() {
                s += &format!("file {} {}\n", f.hash, f.path);
            }
        }
        for set in &self.settings {
            s += &format!("set {}", set.path);
            for v in &set.values {
                s += &format!(" {}", fmt_num(*v));
            }
            s.push('\n');
        }
        for c in &self.configs {
            s += &format!("config {} {}\n", c.method, fmt_num(c.noise));
        }
        s += &format!("runs {}\n", self.runs);
        s += &format!("nash_gap_every {}\n", self.gap_every);
        for m in &self.metrics {
            s += &format!("metric {}\n", m.name);
        }
        s
    }

    /// Index of the configuration (method, noise) in the plan.
    pub(crate) fn config_index(&self, method: &str, noise: f64) -> Option<usize> {
        self.configs
            .iter()
            .position(|c| c.method == method && c.noise == noise)
    }

    /// How many of how many runs a `plan.txt` marked partial (an interrupted evaluation)
    /// says were finished.
    pub(crate) fn partial(text: &str) -> Option<(u64, u64)> {
        text.lines().find_map(
            |l| match l.split_whitespace().collect::<Vec<_>>().as_slice() {
                ["partial", k, "of", n, "runs"] => Some((k.parse().ok()?, n.parse().ok()?)),
                _ => None,
            },
        )
    }

    pub(crate) fn parse(text: &str) -> anyhow::Result<Plan> {
        let mut plan = Plan::new(vec![], vec![], 0);
        // A plan written before the line existed measured every game.
        plan.gap_every = 1;
        for line in text.lines() {
            let parts: Vec<&str> = line.split_whitespace().collect();
            match parts.as_slice() {
                ["world", _name, path] => plan.worlds.push(PathBuf::from(path)),
                ["set", path, values @ ..] if !values.is_empty() => plan.settings.push(Setting {
                    path: (*path).to_owned(),
                    values: values
                        .iter()
                        .map(|v| v.parse::<f64>())
                        .collect::<Result<_, _>>()?,
                }),
                ["config", m, n] => plan.configs.push(Config {
                    method: (*m).to_owned(),
                    noise: n.parse()?,
                    factory: None,
                }),
                ["runs", r] => plan.runs = r.parse()?,
                ["nash_gap_every", k] => plan.gap_every = k.parse()?,
                ["metric", name] => plan.metrics.push(MetricSpec {
                    name: (*name).to_owned(),
                    factory: None,
                }),
                ["partial", _, "of", _, "runs"] => {}
                ["file", _hash, _path, ..] => {}
                _ => bail!("unreadable plan line {line:?}"),
            }
        }
        Ok(plan)
    }
}

pub use crate::text::fmt_num;

/// A file an evaluation's results depend on: a world file, or a file a world makes gamenav
/// read (a map image), with the FNV-1a 64 hash of its bytes in hex. `plan.txt` lists each
/// world's after its `world` line (`file HASH PATH`, the world file first), so that
/// `--resume` and `merge` refuse results made from other files than the ones at hand.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputFile {
    pub hash: String,
    /// As it was opened.
    pub path: String,
}

impl InputFile {
    /// The files of the world file `path` with text `text` that made `world`: the world file,
    /// then the files it reads.
    pub fn of_world(path: &Path, text: &str, world: &World) -> Vec<InputFile> {
        let hex = |h: u64| format!("{h:016x}");
        std::iter::once(InputFile {
            hash: hex(crate::files::Fnv1a::of(text.as_bytes())),
            path: path.display().to_string(),
        })
        .chain(world.files.iter().map(|f| InputFile {
            hash: hex(f.hash),
            path: f.path.display().to_string(),
        }))
        .collect()
    }

    /// The files a `plan.txt` text lists, with the name of the world each belongs to.
    pub fn in_plan(text: &str) -> Vec<(String, InputFile)> {
        let mut world = String::new();
        let mut files = Vec::new();
        for line in text.lines() {
            if let Some(rest) = line.strip_prefix("world ") {
                world = rest.split_whitespace().next().unwrap_or("").to_owned();
            } else if let Some(rest) = line.strip_prefix("file ")
                && let Some((hash, path)) = rest.split_once(' ')
            {
                files.push((
                    world.clone(),
                    InputFile {
                        hash: hash.to_owned(),
                        path: path.to_owned(),
                    },
                ));
            }
        }
        files
    }

    /// Why the files `now` are not the files `then` (each as [`InputFile::in_plan`] gives
    /// them): the first that changed, is gone or is new, named.
    pub fn difference(then: &[(String, InputFile)], now: &[(String, InputFile)]) -> Option<String> {
        for (world, f) in then {
            match now.iter().find(|(w, g)| w == world && g.path == f.path) {
                Some((_, g)) if g.hash == f.hash => {}
                Some((_, g)) => {
                    return Some(format!(
                        "{} (of world {world}) changed: FNV-1a {} then, {} now",
                        f.path, f.hash, g.hash
                    ));
                }
                None => {
                    return Some(format!(
                        "world {world} no longer reads {} (it reads other files)",
                        f.path
                    ));
                }
            }
        }
        now.iter()
            .find(|(w, g)| !then.iter().any(|(v, f)| v == w && f.path == g.path))
            .map(|(w, g)| format!("world {w} now also reads {}", g.path))
    }
}

/// `--shard K/N`: the K-th (1-based) of N interleaved shares of the run list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: expected K/N, e.g. 2/8"))?;
        let k: u64 = k
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: K is not a number"))?;
        let n: u64 = n
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: N is not a number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("{s:?}: need 1 <= K <= N"));
        }
        Ok(Shard { index: k, count: n })
    }
}
