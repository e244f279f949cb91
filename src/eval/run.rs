//! Running an evaluation's runs in parallel, each folded into its record, curve values and
//! contact rows; failed runs re-run with a recording.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;

use super::*;
use crate::sim::{Flow, Frame, Observer, RunInfo, Simulation};
use crate::world::{self, World};

/// Header of `contacts.csv`: one row per contact that began. `a` is a robot; `b` the other
/// robot (kind `robot-robot`) or the obstacle's index (kind `robot-obstacle`).
pub const CONTACTS_HEADER: &str =
    "world,instance,method,noise,step,kind,a,b,penetration,normal_speed";

/// Folds one run into its record, its per-step curve values and its `contacts.csv` rows.
struct RunObserver {
    row: RowObserver,
    series: Vec<[f64; 4]>,
    contacts: Vec<String>,
}

impl Observer for RunObserver {
    fn on_start(&mut self, run: &RunInfo) -> anyhow::Result<()> {
        self.row.on_start(run)
    }

    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        for e in &f.contacts.events {
            let (kind, a, b) = match e.pair {
                crate::physics::ContactPairId::Robots(i, j) => ("robot-robot", i, j),
                crate::physics::ContactPairId::RobotObstacle(i, k) => ("robot-obstacle", i, k),
            };
            self.contacts.push(format!(
                "{},{},{},{},{},{kind},{a},{b},{},{}",
                run.world.name,
                run.world.instance.unwrap_or(0),
                run.controller,
                fmt_num(run.noise),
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
        self.row.on_frame(run, f)
    }
}

/// Builds a run's `runs.csv` record while it runs (`gamenav run --csv`, and every run of
/// an evaluation).
#[derive(Default)]
pub struct RowObserver {
    stats: crate::summary::RunStats,
    id: Option<(String, u64, String, f64, u64)>,
}

impl RowObserver {
    /// An observer for the next run.
    pub fn new() -> Self {
        Self::default()
    }

    /// The record of the run observed.
    pub fn record(&self) -> RunRecord {
        let (world, instance, method, noise, max_steps) = self
            .id
            .clone()
            .unwrap_or_else(|| (String::new(), 0, String::new(), 0.0, 0));
        RunRecord::from_stats(&world, instance, &method, noise, &self.stats, max_steps)
    }
}

impl Observer for RowObserver {
    fn on_start(&mut self, run: &RunInfo) -> anyhow::Result<()> {
        self.id = Some((
            run.world.name.clone(),
            run.world.instance.unwrap_or(0),
            run.controller.to_owned(),
            run.noise,
            run.max_steps,
        ));
        Ok(())
    }

    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        self.stats.observe(run, f);
        Ok(Flow::Continue)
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

/// Runs one (world instance, configuration) without recording.
pub fn run_one(world: &World, instance: u64, config: &Config) -> anyhow::Result<RunOutput> {
    let w = world.instance(instance).map_err(anyhow::Error::msg)?;
    let mut obs = RunObserver {
        row: RowObserver::new(),
        series: Vec::with_capacity(w.max_steps as usize + 1),
        contacts: Vec::new(),
    };
    let controller = config.controller(&w)?;
    Simulation::builder(w)
        .controller(controller)
        .noise(config.noise)
        .observer(&mut obs)
        .run()?
        .ok()?;
    Ok(RunOutput {
        record: obs.row.record(),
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

pub(super) fn load_worlds(plan: &Plan) -> anyhow::Result<Vec<World>> {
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
            let config = &opts.plan.configs[key.config];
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
                let config = &opts.plan.configs[key.config];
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
                    &config.method,
                    config.noise,
                    None,
                ));
                let path = dir.join(&name);
                let mut recorder = crate::record::Recorder::create(&path, &w, &options)?;
                let controller = config.controller(&w)?;
                let mut stats = RowObserver::new();
                Simulation::builder(w)
                    .controller(controller)
                    .noise(config.noise)
                    .observer(&mut stats)
                    .observer(&mut recorder)
                    .run()?
                    .ok()?;
                let s = stats.record();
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
