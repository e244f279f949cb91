//! `gamenav eval`: every (world, method, noise, instance) run of an evaluation, in parallel,
//! folded into `runs.csv`, `contacts.csv`, `curves.csv`, `summary.md` and one figure per world.
//!
//! Curves are accumulated as runs finish, in exact fixed-point sums (`curve_sums.csv`), so
//! the result is the same for any number of jobs, and shards merge into exactly the files an
//! unsharded evaluation writes.

mod figures;
pub mod table;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, bail};

use crate::controller::Method;
use crate::sim::{Frame, Observer, Simulation};
use crate::world::{self, World};
pub use table::RunRecord;

/// One compared configuration: a method at a sensor-noise level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    pub method: Method,
    pub noise: f64,
}

impl Config {
    /// Label used in tables and figures, e.g. `game` or `game +10% noise`.
    pub fn label(&self) -> String {
        if self.noise > 0.0 {
            format!("{} +{}% noise", self.method, fmt_num(self.noise * 100.0))
        } else {
            self.method.to_string()
        }
    }
}

/// The default evaluation: the paper's five methods and ORCA without noise, and the game
/// with 10% noise (the paper's evaluation plus ORCA).
pub fn paper_configs() -> Vec<Config> {
    let mut c: Vec<Config> = Method::ALL
        .iter()
        .map(|&method| Config { method, noise: 0.0 })
        .collect();
    c.insert(
        1,
        Config {
            method: Method::Game,
            noise: 0.1,
        },
    );
    c
}

/// The paper worlds, the default of `--worlds`.
pub const PAPER_WORLDS: [&str; 3] = [
    "worlds/obstacle_field.ron",
    "worlds/area_obstacles.ron",
    "worlds/dynamic_goal.ron",
];

/// What an evaluation runs.
#[derive(Clone, Debug)]
pub struct Plan {
    pub worlds: Vec<PathBuf>,
    pub configs: Vec<Config>,
    pub runs: u64,
}

/// One run of the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunKey {
    pub world: usize,
    pub config: usize,
    pub instance: u64,
}

impl Plan {
    /// Every run, world-major, then configuration, then instance.
    pub fn keys(&self) -> Vec<RunKey> {
        let mut v = Vec::new();
        for world in 0..self.worlds.len() {
            for config in 0..self.configs.len() {
                for instance in 0..self.runs {
                    v.push(RunKey {
                        world,
                        config,
                        instance,
                    });
                }
            }
        }
        v
    }

    /// The plan as text: written as `plan.txt`, compared by `merge`.
    pub fn describe(&self, names: &[String]) -> String {
        let mut s = String::new();
        for (path, name) in self.worlds.iter().zip(names) {
            s += &format!("world {name} {}\n", path.display());
        }
        for c in &self.configs {
            s += &format!("config {} {}\n", c.method, fmt_num(c.noise));
        }
        s += &format!("runs {}\n", self.runs);
        s
    }

    /// Index of the configuration (method, noise) in the plan.
    fn config_index(&self, method: Method, noise: f64) -> Option<usize> {
        self.configs
            .iter()
            .position(|c| c.method == method && c.noise == noise)
    }

    fn parse(text: &str) -> anyhow::Result<Plan> {
        let mut plan = Plan {
            worlds: vec![],
            configs: vec![],
            runs: 0,
        };
        for line in text.lines() {
            let parts: Vec<&str> = line.split_whitespace().collect();
            match parts.as_slice() {
                ["world", _name, path] => plan.worlds.push(PathBuf::from(path)),
                ["config", m, n] => plan.configs.push(Config {
                    method: Method::parse(m).with_context(|| format!("unknown method {m}"))?,
                    noise: n.parse()?,
                }),
                ["runs", r] => plan.runs = r.parse()?,
                _ => bail!("unreadable plan line {line:?}"),
            }
        }
        Ok(plan)
    }
}

/// Formats a number the way outputs print it: the shortest text that reads back the same.
pub fn fmt_num(x: f64) -> String {
    format!("{x}")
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

/// The metrics drawn as curves, in figure order.
pub const CURVE_METRICS: [&str; 4] = [
    "cohesion",
    "connectivity",
    "nearest_obstacle",
    "distance_to_goal",
];

/// Fixed-point scale of the exact curve sums: 1e-9 of the metric's unit.
const SCALE: f64 = 1e9;

/// Exact sums of one metric at one step over the runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sums {
    pub n: u64,
    pub sum: i128,
    pub sumsq: i128,
}

impl Sums {
    fn add(&mut self, x: f64) {
        if x.is_finite() {
            let q = (x * SCALE).round() as i128;
            self.n += 1;
            self.sum += q;
            self.sumsq += q * q;
        }
    }

    fn merge(&mut self, o: &Sums) {
        self.n += o.n;
        self.sum += o.sum;
        self.sumsq += o.sumsq;
    }

    /// Mean and the half-width of its 95% confidence interval (normal approximation,
    /// 1.96 standard errors; 0 for fewer than two runs).
    pub fn mean_ci(&self) -> Option<(f64, f64)> {
        if self.n == 0 {
            return None;
        }
        let n = self.n as f64;
        let mean = self.sum as f64 / SCALE / n;
        if self.n < 2 {
            return Some((mean, 0.0));
        }
        // Variance from the exact sums: (sumsq - sum^2/n) / (n - 1), in scaled units.
        let nn = self.n as i128;
        let num = self.sumsq * nn - self.sum * self.sum;
        let var = (num as f64) / (n * (n - 1.0)) / (SCALE * SCALE);
        Some((mean, 1.96 * var.max(0.0).sqrt() / n.sqrt()))
    }
}

/// Curve sums per (world, config): one `[Sums; 4]` per step.
pub type Curves = BTreeMap<(usize, usize), Vec<[Sums; 4]>>;

/// Header of `contacts.csv`: one row per contact that began. `a` is a robot; `b` the other
/// robot (kind `robot-robot`) or the obstacle's index (kind `robot-obstacle`).
pub const CONTACTS_HEADER: &str =
    "world,instance,method,noise,step,kind,a,b,penetration,normal_speed";

/// Folds one run into its record, its per-step curve values and its `contacts.csv` rows.
struct RunObserver {
    row: RunObserverHandle,
    series: Vec<[f64; 4]>,
    contacts: Vec<String>,
}

impl Observer for RunObserver {
    fn wants_estimates(&self) -> bool {
        false
    }

    fn on_frame(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        for e in &f.contacts.events {
            let (kind, a, b) = match e.pair {
                crate::physics::ContactPairId::Robots(i, j) => ("robot-robot", i, j),
                crate::physics::ContactPairId::RobotObstacle(i, k) => ("robot-obstacle", i, k),
            };
            let r = &self.row.record;
            self.contacts.push(format!(
                "{},{},{},{},{},{kind},{a},{b},{},{}",
                r.world,
                r.instance,
                r.method,
                fmt_num(r.noise),
                f.step,
                fmt_num(e.penetration),
                fmt_num(e.normal_speed)
            ));
        }
        let m = &f.metrics;
        self.series.push([
            m.cohesion,
            m.connectivity,
            m.nearest_obstacle_mean,
            m.distance_to_goal,
        ]);
        self.row.on_frame(world, f)
    }
}

/// Builds a run's `runs.csv` record while it runs (for `gamenav run --csv`).
pub struct RunObserverHandle {
    record: RunRecord,
    ideal: f64,
}

impl RunObserverHandle {
    /// A record for a run of `world` (an instance) with `method` and `noise`.
    pub fn new(world: &World, method: Method, noise: f64) -> Self {
        Self {
            record: RunRecord::new(&world.name, world.instance.unwrap_or(0), method, noise),
            ideal: world.game.ideal_distance,
        }
    }

    /// The completed record.
    pub fn finish(mut self) -> RunRecord {
        self.record.finish();
        self.record
    }
}

impl Observer for RunObserverHandle {
    fn wants_estimates(&self) -> bool {
        false
    }

    fn on_frame(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        self.record.observe(world, f, self.ideal);
        Ok(())
    }
}

/// What one run of an evaluation yields.
pub struct RunOutput {
    /// Its `runs.csv` record.
    pub record: RunRecord,
    /// Its curve values, one per frame.
    pub series: Vec<[f64; 4]>,
    /// Its `contacts.csv` rows, in the order the contacts began.
    pub contacts: Vec<String>,
}

/// Runs one (world instance, method, noise) without recording.
pub fn run_one(world: &World, instance: u64, config: Config) -> anyhow::Result<RunOutput> {
    let w = world.instance(instance).map_err(anyhow::Error::msg)?;
    let mut obs = RunObserver {
        row: RunObserverHandle::new(&w, config.method, config.noise),
        series: Vec::with_capacity(w.max_steps as usize + 1),
        contacts: Vec::new(),
    };
    let max = w.max_steps;
    let mut sim = Simulation::with(w, config.method, config.noise);
    sim.run(max, &mut [&mut obs])?;
    Ok(RunOutput {
        record: obs.row.finish(),
        series: obs.series,
        contacts: obs.contacts,
    })
}

/// Options of `gamenav eval`.
pub struct Options {
    pub plan: Plan,
    pub out: PathBuf,
    pub jobs: usize,
    pub shard: Option<Shard>,
    /// Show a progress bar (a terminal) instead of plain progress lines.
    pub progress_bar: bool,
    /// Re-run every failed run with a recording (game internals included) into
    /// `out/failures/`, and list them in `summary.md`.
    pub record_failures: bool,
}

/// A failed run with its recording (`--record-failures`).
#[derive(Clone, Debug)]
pub struct Failure {
    pub world: String,
    pub config: String,
    pub instance: u64,
    /// Why it failed: goal not reached, contact, deadlock, timeout.
    pub reasons: Vec<&'static str>,
    /// The recording, relative to the evaluation directory.
    pub recording: PathBuf,
}

/// Why a run failed, if it did: the goal not reached, a contact, a deadlock, a timeout.
pub fn failure_reasons(r: &RunRecord) -> Vec<&'static str> {
    let mut why = Vec::new();
    if !r.reached {
        why.push("goal not reached");
    }
    if r.contacts_robot_robot + r.contacts_robot_obstacle > 0 {
        why.push("contact");
    }
    if r.deadlock_step.is_some() {
        why.push("deadlock");
    }
    if r.timeout {
        why.push("timeout");
    }
    why
}

/// What an evaluation (or a merge) holds before it is written.
struct Results {
    plan: Plan,
    names: Vec<String>,
    max_steps: Vec<u64>,
    ideal: Vec<f64>,
    records: Vec<Option<RunRecord>>,
    /// Each run's `contacts.csv` rows, in run-list order.
    contacts: Vec<Vec<String>>,
    curves: Curves,
}

fn load_worlds(plan: &Plan) -> anyhow::Result<Vec<World>> {
    plan.worlds
        .iter()
        .map(|p| world::load(p).map_err(anyhow::Error::from))
        .collect()
}

/// Runs an evaluation and writes its files into `opts.out`.
pub fn evaluate(opts: &Options) -> anyhow::Result<Summary> {
    let worlds = load_worlds(&opts.plan)?;
    let keys: Vec<(usize, RunKey)> = opts
        .plan
        .keys()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| {
            opts.shard
                .is_none_or(|s| (*i as u64) % s.count == s.index - 1)
        })
        .collect();
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let total_runs = opts.plan.keys().len();
    let results = Mutex::new(Results {
        plan: opts.plan.clone(),
        names: worlds.iter().map(|w| w.name.clone()).collect(),
        max_steps: worlds.iter().map(|w| w.max_steps).collect(),
        ideal: worlds.iter().map(|w| w.game.ideal_distance).collect(),
        records: vec![None; total_runs],
        contacts: vec![Vec::new(); total_runs],
        curves: Curves::new(),
    });
    let progress = Progress::new(keys.len() as u64, opts.progress_bar);
    let start = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()?;
    let steps = std::sync::atomic::AtomicU64::new(0);
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    pool.install(|| {
        use rayon::prelude::*;
        // One task per run: rayon's default splitting hands out long stretches of runs that
        // cannot be stolen once started, which left a core idle at the end.
        keys.par_iter().with_max_len(1).for_each(|(index, key)| {
            let world = &worlds[key.world];
            let config = opts.plan.configs[key.config];
            match run_one(world, key.instance, config) {
                Ok(run) => {
                    steps.fetch_add(
                        run.record.steps * world.robot_count() as u64,
                        std::sync::atomic::Ordering::Relaxed,
                    );
                    let mut r = results.lock().expect("results lock");
                    let max = r.max_steps[key.world] as usize;
                    let curve = r
                        .curves
                        .entry((key.world, key.config))
                        .or_insert_with(|| vec![[Sums::default(); 4]; max + 1]);
                    add_series(curve, &run.series);
                    r.records[*index] = Some(run.record);
                    r.contacts[*index] = run.contacts;
                }
                Err(e) => {
                    let mut slot = first_error.lock().expect("error lock");
                    if slot.is_none() {
                        *slot = Some(e.context(format!(
                            "run {} instance {} {}",
                            world.name,
                            key.instance,
                            config.label()
                        )));
                    }
                }
            }
            progress.tick();
        });
    });
    progress.finish();
    if let Some(e) = first_error.into_inner().expect("error lock") {
        return Err(e);
    }
    let wall = start.elapsed().as_secs_f64();
    let results = results.into_inner().expect("results lock");
    let failures = if opts.record_failures {
        record_failures(opts, &worlds, &keys, &results.records, &pool)?
    } else {
        Vec::new()
    };
    write_outputs(&opts.out, &results, opts.shard, &failures)?;
    Ok(Summary {
        runs: keys.len() as u64,
        robot_steps: steps.into_inner(),
        wall,
    })
}

/// Adds one run's per-frame values to its curve; a run that stopped early (at its goal)
/// holds its last values to the step limit.
fn add_series(curve: &mut [[Sums; 4]], series: &[[f64; 4]]) {
    let Some(last) = series.last() else { return };
    for (step, sums) in curve.iter_mut().enumerate() {
        let v = series.get(step).unwrap_or(last);
        for k in 0..4 {
            sums[k].add(v[k]);
        }
    }
}

/// Figures of an evaluation, for the closing print.
pub struct Summary {
    pub runs: u64,
    pub robot_steps: u64,
    pub wall: f64,
}

fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Re-runs every failed run with a recording into `out/failures/` (in parallel); each
/// re-run must retrace its run (same step count), or the evaluation is in error.
fn record_failures(
    opts: &Options,
    worlds: &[World],
    keys: &[(usize, RunKey)],
    records: &[Option<RunRecord>],
    pool: &rayon::ThreadPool,
) -> anyhow::Result<Vec<Failure>> {
    let dir = opts.out.join("failures");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let texts: Vec<String> = opts
        .plan
        .worlds
        .iter()
        .map(|p| world::read_text(p).map_err(anyhow::Error::from))
        .collect::<anyhow::Result<_>>()?;
    let failed: Vec<(&RunKey, &RunRecord, Vec<&'static str>)> = keys
        .iter()
        .filter_map(|(i, key)| {
            let r = records[*i].as_ref()?;
            let why = failure_reasons(r);
            (!why.is_empty()).then_some((key, r, why))
        })
        .collect();
    use rayon::prelude::*;
    pool.install(|| {
        failed
            .par_iter()
            .map(|(key, record, why)| {
                let config = opts.plan.configs[key.config];
                let name = format!(
                    "{}_{}{}_{}.rrd",
                    worlds[key.world].name,
                    config.method,
                    if config.noise > 0.0 {
                        format!("_noise{}", fmt_num(config.noise))
                    } else {
                        String::new()
                    },
                    key.instance
                );
                let w = worlds[key.world]
                    .instance(key.instance)
                    .map_err(anyhow::Error::msg)?;
                let mut options = crate::record::RecordOptions::for_team(w.robot_count());
                options.internals = true;
                options.spec = Some(crate::record::RunSpec::new(
                    &opts.plan.worlds[key.world],
                    &texts[key.world],
                    None,
                    Some(key.instance),
                    config.method,
                    config.noise,
                    None,
                ));
                let path = dir.join(&name);
                let s = crate::run_recorded(
                    w,
                    config.method,
                    config.noise,
                    None,
                    Some((&path, options)),
                    &mut [],
                )?;
                anyhow::ensure!(
                    s.steps == record.steps,
                    "the recorded re-run of {name} took {} steps, the run {}",
                    s.steps,
                    record.steps
                );
                Ok(Failure {
                    world: worlds[key.world].name.clone(),
                    config: config.label(),
                    instance: key.instance,
                    reasons: why.clone(),
                    recording: Path::new("failures").join(name),
                })
            })
            .collect()
    })
}

fn write_outputs(
    out: &Path,
    r: &Results,
    shard: Option<Shard>,
    failures: &[Failure],
) -> anyhow::Result<()> {
    write_atomically(&out.join("plan.txt"), r.plan.describe(&r.names).as_bytes())?;
    let shard_file = out.join("shard.txt");
    match shard {
        Some(s) => write_atomically(&shard_file, format!("{}/{}\n", s.index, s.count).as_bytes())?,
        None => {
            let _ = std::fs::remove_file(&shard_file);
        }
    }
    // runs.csv, in run-list order.
    let mut csv = String::from(table::HEADER);
    csv.push('\n');
    for rec in r.records.iter().flatten() {
        csv += &rec.to_csv();
        csv.push('\n');
    }
    write_atomically(&out.join("runs.csv"), csv.as_bytes())?;
    // contacts.csv, in run-list order.
    let mut contacts = String::from(CONTACTS_HEADER);
    contacts.push('\n');
    for line in r.contacts.iter().flatten() {
        contacts += line;
        contacts.push('\n');
    }
    write_atomically(&out.join("contacts.csv"), contacts.as_bytes())?;
    // Exact sums, for merging.
    let mut sums = String::from("world,method,noise,step,metric,n,sum,sumsq\n");
    for ((w, c), curve) in &r.curves {
        let cfg = r.plan.configs[*c];
        for (step, row) in curve.iter().enumerate() {
            for (k, s) in row.iter().enumerate() {
                sums += &format!(
                    "{},{},{},{},{},{},{},{}\n",
                    r.names[*w],
                    cfg.method,
                    fmt_num(cfg.noise),
                    step,
                    CURVE_METRICS[k],
                    s.n,
                    s.sum,
                    s.sumsq
                );
            }
        }
    }
    write_atomically(&out.join("curve_sums.csv"), sums.as_bytes())?;
    if shard.is_some() {
        // A shard's curves and tables would be partial: `gamenav merge` writes them.
        return Ok(());
    }
    // Mean and 95% CI per world, config and step.
    let mut curves = String::from("world,method,noise,step,n");
    for m in CURVE_METRICS {
        curves += &format!(",{m}_mean,{m}_ci_low,{m}_ci_high");
    }
    curves.push('\n');
    for ((w, c), curve) in &r.curves {
        let cfg = r.plan.configs[*c];
        for (step, row) in curve.iter().enumerate() {
            curves += &format!(
                "{},{},{},{},{}",
                r.names[*w],
                cfg.method,
                fmt_num(cfg.noise),
                step,
                row[0].n
            );
            for s in row {
                match s.mean_ci() {
                    Some((m, h)) => curves += &format!(",{:.6},{:.6},{:.6}", m, m - h, m + h),
                    None => curves += ",,,",
                }
            }
            curves.push('\n');
        }
    }
    write_atomically(&out.join("curves.csv"), curves.as_bytes())?;
    // The same curves for the Viewer.
    let series: Vec<crate::record::CurveSeries> =
        r.curves
            .iter()
            .flat_map(|((w, c), curve)| {
                let cfg = r.plan.configs[*c];
                let config = if cfg.noise > 0.0 {
                    format!("{}_noise{}", cfg.method, fmt_num(cfg.noise))
                } else {
                    cfg.method.to_string()
                };
                CURVE_METRICS.iter().enumerate().map(move |(k, metric)| {
                    crate::record::CurveSeries {
                        world: r.names[*w].clone(),
                        metric,
                        config: config.clone(),
                        points: curve
                            .iter()
                            .enumerate()
                            .filter_map(|(step, row)| {
                                row[k].mean_ci().map(|(m, h)| (step as u64, m, h))
                            })
                            .collect(),
                        color: *c,
                    }
                })
            })
            .collect();
    crate::record::write_curves(&out.join("curves.rrd"), &r.names, &CURVE_METRICS, &series)?;
    let records: Vec<RunRecord> = r.records.iter().flatten().cloned().collect();
    let mut md = table::summary_markdown(&r.plan, &r.names, &r.ideal, &records);
    if !failures.is_empty() {
        md += &format!(
            "## Failed runs ({})\n\nEach recorded with the game's internals; replay one exactly with the command beside it (from this directory).\n\n| world | method | instance | why | recording | replay |\n|---|---|---|---|---|---|\n",
            failures.len()
        );
        for f in failures {
            md += &format!(
                "| {} | {} | {} | {} | [{}]({}) | `gamenav run --reproduce {}` |\n",
                f.world,
                f.config,
                f.instance,
                f.reasons.join(", "),
                f.recording.display(),
                f.recording.display(),
                f.recording.display()
            );
        }
    }
    write_atomically(&out.join("summary.md"), md.as_bytes())?;
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir)?;
    for (w, name) in r.names.iter().enumerate() {
        figures::draw_world(&fig_dir, name, &r.plan.configs, &r.curves, w, r.ideal[w])?;
    }
    Ok(())
}

/// `gamenav merge`: combines shard directories into `out`, writing exactly the files an
/// unsharded evaluation of the same plan writes.
pub fn merge(dirs: &[PathBuf], out: &Path) -> anyhow::Result<()> {
    if dirs.is_empty() {
        bail!("merge needs at least one shard directory");
    }
    let plan_text = std::fs::read_to_string(dirs[0].join("plan.txt"))
        .with_context(|| format!("{}: not an evaluation directory", dirs[0].display()))?;
    for d in &dirs[1..] {
        let t = std::fs::read_to_string(d.join("plan.txt"))
            .with_context(|| format!("{}: not an evaluation directory", d.display()))?;
        if t != plan_text {
            bail!(
                "{} holds a different evaluation plan than {}",
                d.display(),
                dirs[0].display()
            );
        }
    }
    let plan = Plan::parse(&plan_text)?;
    let names: Vec<String> = plan_text
        .lines()
        .filter_map(|l| {
            l.strip_prefix("world ")
                .and_then(|r| r.split_whitespace().next())
        })
        .map(str::to_owned)
        .collect();
    let keys = plan.keys();
    let index_of = |world: &str, method: Method, noise: f64, instance: u64| -> Option<usize> {
        let w = names.iter().position(|n| n == world)?;
        let c = plan.config_index(method, noise)?;
        keys.iter()
            .position(|k| k.world == w && k.config == c && k.instance == instance)
    };
    let mut records: Vec<Option<RunRecord>> = vec![None; keys.len()];
    let mut contacts: Vec<Vec<String>> = vec![Vec::new(); keys.len()];
    let mut curves = Curves::new();
    // The world parameters the outputs need, from the world files (as an evaluation does).
    let worlds = load_worlds(&plan)?;
    for d in dirs {
        let text = std::fs::read_to_string(d.join("runs.csv"))
            .with_context(|| format!("cannot read {}", d.join("runs.csv").display()))?;
        for line in text.lines().skip(1) {
            let rec = RunRecord::from_csv(line)
                .with_context(|| format!("{}: bad row {line:?}", d.display()))?;
            let i = index_of(&rec.world, rec.method, rec.noise, rec.instance)
                .with_context(|| format!("{}: row outside the plan: {line:?}", d.display()))?;
            if records[i].is_some() {
                bail!("run {line:?} appears in more than one shard");
            }
            records[i] = Some(rec);
        }
        let text = std::fs::read_to_string(d.join("contacts.csv"))
            .with_context(|| format!("cannot read {}", d.join("contacts.csv").display()))?;
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let run = |f: &[&str]| {
                if f.len() != 10 {
                    return None;
                }
                index_of(
                    f[0],
                    Method::parse(f[2])?,
                    f[3].parse().ok()?,
                    f[1].parse().ok()?,
                )
            };
            let i = run(&f).with_context(|| {
                format!(
                    "{}: bad contacts row or one outside the plan: {line:?}",
                    d.display()
                )
            })?;
            contacts[i].push(line.to_owned());
        }
        let sums = std::fs::read_to_string(d.join("curve_sums.csv"))
            .with_context(|| format!("cannot read {}", d.join("curve_sums.csv").display()))?;
        for line in sums.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            anyhow::ensure!(f.len() == 8, "bad curve_sums row {line:?}");
            let w = names
                .iter()
                .position(|n| n == f[0])
                .with_context(|| format!("unknown world in {line:?}"))?;
            let method = Method::parse(f[1]).with_context(|| format!("bad method in {line:?}"))?;
            let noise: f64 = f[2].parse()?;
            let c = plan
                .config_index(method, noise)
                .with_context(|| format!("config outside the plan in {line:?}"))?;
            let step: usize = f[3].parse()?;
            let k = CURVE_METRICS
                .iter()
                .position(|m| *m == f[4])
                .with_context(|| format!("unknown metric in {line:?}"))?;
            let s = Sums {
                n: f[5].parse()?,
                sum: f[6].parse()?,
                sumsq: f[7].parse()?,
            };
            let max = worlds[w].max_steps as usize;
            let curve = curves
                .entry((w, c))
                .or_insert_with(|| vec![[Sums::default(); 4]; max + 1]);
            anyhow::ensure!(
                step <= max,
                "step {step} beyond the world's limit in {line:?}"
            );
            curve[step][k].merge(&s);
        }
    }
    let missing = records.iter().filter(|r| r.is_none()).count();
    if missing > 0 {
        bail!("{missing} of {} runs are in none of the shards", keys.len());
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let results = Results {
        plan,
        names,
        max_steps: worlds.iter().map(|w| w.max_steps).collect(),
        ideal: worlds.iter().map(|w| w.game.ideal_distance).collect(),
        records,
        contacts,
        curves,
    };
    write_outputs(out, &results, None, &[])
}

/// Progress on stderr: a bar with ETA on a terminal, plain lines otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    total: u64,
    done: std::sync::atomic::AtomicU64,
    start: Instant,
    last_line: Mutex<Instant>,
}

impl Progress {
    fn new(total: u64, bar: bool) -> Self {
        let bar = bar.then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40}] {pos}/{len} runs, ETA {eta}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            b
        });
        Self {
            bar,
            total,
            done: 0.into(),
            start: Instant::now(),
            last_line: Mutex::new(Instant::now()),
        }
    }

    fn tick(&self) {
        let done = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if let Some(b) = &self.bar {
            b.inc(1);
            return;
        }
        let mut last = self.last_line.lock().expect("progress lock");
        if done == self.total || last.elapsed().as_secs_f64() >= 5.0 {
            *last = Instant::now();
            let t = self.start.elapsed().as_secs_f64();
            let eta = t / done as f64 * (self.total - done) as f64;
            let mut err = std::io::stderr().lock();
            let _ = writeln!(
                err,
                "eval: {done}/{} runs, {t:.0} s elapsed, ETA {eta:.0} s",
                self.total
            );
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
