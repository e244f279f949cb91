//! The `gamenav` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use gamenav::controller::Method;
use gamenav::eval::{self, Config, Plan, Shard};
use gamenav::files;
use gamenav::sim::{Flow, Frame, Observer, RunInfo, Simulation, Stop, StopToken};
use gamenav::summary::Summary;
use gamenav::world::{self, WorldError};

/// `println!` through [`say_line`].
macro_rules! say {
    ($($t:tt)*) => {
        say_line(format_args!($($t)*))
    };
}

/// A bad command-line value found after parsing (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadArgument(String);

fn parse_method(s: &str) -> Result<Method, String> {
    Method::parse(s).ok_or_else(|| format!("unknown method {s:?}; known: {}", Method::known()))
}

fn parse_noise(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && (0.0..=10.0).contains(&x) => Ok(x),
        _ => Err(format!(
            "{s:?}: noise is a fraction of the sensed distance, from 0 to 10"
        )),
    }
}

/// gamenav: multi-robot navigation through distributed games, in rapier2d physics,
/// recorded for the Rerun Viewer.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate one world and write its recording.
    ///
    /// Prints a summary at the end: steps, simulated and wall time, the step the goal was
    /// reached, final and mean metrics, contacts and game iterations. Open the recording
    /// with `rerun recordings/<world>.rrd`.
    Run(RunArgs),
    /// Evaluate methods over randomised instances of worlds, in parallel, and write
    /// runs.csv, contacts.csv, curves.csv, summary.md and figures into DIR.
    ///
    /// Without --methods and --noise it runs the paper's evaluation and ORCA: the paper's
    /// five methods and `orca` without noise, and `game` with 10% noise (--paper leaves
    /// ORCA out). With either, it runs every method at every noise level.
    Eval(EvalArgs),
    /// Combine the output directories of `eval --shard` runs into the files an unsharded
    /// evaluation writes.
    Merge(MergeArgs),
    /// Measure what a swarm costs: physics only, the full headless simulation and the full
    /// simulation with recording, side by side, on the generated swarm world.
    ///
    /// Prints, per team size, the real-time factor of each variant, robot-steps per second,
    /// the ratios full/physics and recorded/full, recording bytes per robot per frame, peak
    /// memory, and game and eigensolver iterations (medians of --repeats alternating runs).
    Bench(BenchArgs),
    /// Load and validate a world file, and print what it holds.
    Check(CheckArgs),
}

/// `gamenav run`: one world simulated and recorded.
#[derive(Args, Debug)]
struct RunArgs {
    /// World file (RON) [default: worlds/obstacle_field.ron]; none with --reproduce, whose
    /// recording holds its world.
    #[arg(conflicts_with = "reproduce")]
    world: Option<PathBuf>,
    /// Recording to write [default: recordings/<world file stem>.rrd].
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Replace the world file's seed.
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Set a numeric world-file field, by its path in the schema (e.g.
    /// `--set controller.tau=0.7 --set team.max_acceleration=2`); the changed world is
    /// validated, and its recording carries it (`--reproduce` re-runs it). Repeatable.
    #[arg(long = "set", value_name = "PATH=VALUE", conflicts_with = "reproduce")]
    set: Vec<world::set::Setting>,
    /// Replace the world's step limit (control steps).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=world::MAX_STEPS))]
    steps: Option<u64>,
    /// Do not write a recording.
    #[arg(long)]
    no_record: bool,
    /// Measure the game's Nash gap only in the games of every N-th control step (it
    /// never changes a decision; each measured game costs about a third more); 1: every
    /// game.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..), conflicts_with = "reproduce")]
    gap_every: u64,
    /// Run randomised instance K of the world (see `randomize` in the world file)
    /// instead of the file as written.
    #[arg(long, value_name = "K")]
    instance: Option<u64>,
    /// Method to run instead of the world's own: game, game-no-cohesion,
    /// game-no-obstacle, greedy, random, orca.
    #[arg(long, value_name = "M", value_parser = parse_method)]
    method: Option<Method>,
    /// Sensor noise: standard deviation of each sensed position, per axis, as a fraction
    /// of the sensed distance (0.1 = 10%).
    #[arg(long, value_name = "X", default_value = "0", value_parser = parse_noise)]
    noise: f64,
    /// Stop with exit code 3 at the first contact between a robot and another robot or
    /// an obstacle, saying where (the recording keeps the frames up to it).
    #[arg(long)]
    strict: bool,
    /// Overwrite --out FILE even if it is not a Rerun recording, and an existing --csv FILE
    /// (never a directory, a device or a file the run reads).
    #[arg(long)]
    force: bool,
    /// Also write the run's row of runs.csv (with its header) to FILE (a new file, or an
    /// existing one with --force).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Re-run exactly the run FILE.rrd records (its world file's text, seed, instance,
    /// method, noise and step limit are stored in it), recording to --out [default:
    /// FILE.reproduced.rrd beside it]. The trajectory is bit-identical: compare the
    /// summaries' trajectory hashes.
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["seed", "instance", "method", "noise", "steps"])]
    reproduce: Option<PathBuf>,
    /// Record the game's internals (each robot's strategy, its neighbours' estimated
    /// strategies, its sensing disk, its cost terms, Nash residual and iterations)
    /// [default: for teams of up to 100 robots].
    #[arg(long, conflicts_with = "no_internals")]
    internals: bool,
    /// Do not record the game's internals.
    #[arg(long)]
    no_internals: bool,
    /// The recording's sinks beside its file: `--connect [URL]`, `--spawn`, `--stdout`,
    /// `--save`.
    #[command(flatten)]
    sink: gamenav::record::SinkArgs,
    /// Pace the run so that simulated time advances at FACTOR times wall time [default
    /// FACTOR: 1], for watching it live; without it the run goes as fast as it can.
    #[arg(long, value_name = "FACTOR", num_args = 0..=1, default_missing_value = "1",
          value_parser = parse_factor)]
    realtime: Option<f64>,
}

/// `gamenav eval`: methods evaluated over randomised instances of worlds.
#[derive(Args, Debug)]
struct EvalArgs {
    /// World files [default: the three paper worlds].
    #[arg(long, num_args = 1.., value_name = "W")]
    worlds: Vec<PathBuf>,
    /// Methods [default: the paper's five and orca].
    #[arg(long, num_args = 1.., value_name = "M", value_parser = parse_method)]
    methods: Vec<Method>,
    /// Sensor-noise levels [default: 0, and 0.1 for game].
    #[arg(long, num_args = 1.., value_name = "X", value_parser = parse_noise)]
    noise: Vec<f64>,
    /// Exactly the paper's evaluation: its five methods without noise and `game` with
    /// 10% noise, without ORCA (1,800 runs on the paper worlds).
    #[arg(long, conflicts_with_all = ["methods", "noise"])]
    paper: bool,
    /// Instances per world and configuration.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    runs: u64,
    /// Output directory.
    #[arg(long, default_value = "eval", value_name = "DIR")]
    out: PathBuf,
    /// Parallel jobs [default: the number of cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=1024))]
    jobs: Option<u64>,
    /// Run only the K-th of N interleaved shares of the run list (1 <= K <= N); combine
    /// the shard directories with `gamenav merge`.
    #[arg(long, value_name = "K/N")]
    shard: Option<Shard>,
    /// Also write a recording (with the game's internals) of every failed run (goal not
    /// reached, contact, deadlock, timeout) into DIR/failures/, listed in summary.md
    /// with the command that replays each.
    #[arg(long)]
    record_failures: bool,
    /// Continue the evaluation in DIR (interrupted, or stopped by a time limit): run
    /// only the runs its journal lacks, with the same options (and --shard) as before;
    /// refused when DIR holds another evaluation. In a fresh DIR it starts one.
    #[arg(long)]
    resume: bool,
    /// Write into a DIR that is not empty and holds no gamenav evaluation (only files of
    /// the names an evaluation writes are replaced). A previous evaluation's DIR needs no
    /// --force: what it wrote is removed first, unless --resume continues it.
    #[arg(long)]
    force: bool,
    /// Sweep a numeric world-file field over VALUES, a list (`controller.tau=0.6,0.7`)
    /// or an inclusive range START:STOP:STEP (`controller.tau=0.6:0.8:0.05`).
    /// Repeatable: the evaluation runs every combination of the values with every
    /// configuration, on the same instances; runs.csv gets a column per PATH.
    #[arg(long = "set", value_name = "PATH=VALUES")]
    set: Vec<world::set::Setting>,
    /// Measure the game's Nash gap in the games of every N-th control step (1: every
    /// game). The gap never changes a run, only the gap columns; each measured game
    /// costs about a third more.
    #[arg(long, value_name = "N", default_value_t = eval::GAP_EVERY, value_parser = clap::value_parser!(u64).range(1..))]
    gap_every: u64,
}

/// `gamenav merge`: the shards of an evaluation combined.
#[derive(Args, Debug)]
struct MergeArgs {
    /// Shard directories.
    #[arg(required = true, num_args = 1..)]
    dirs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "eval", value_name = "DIR")]
    out: PathBuf,
}

/// `gamenav bench`: what a swarm costs.
#[derive(Args, Debug)]
struct BenchArgs {
    /// Team sizes.
    #[arg(long, value_delimiter = ',', default_value = "100,1000,10000", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    robots: Vec<u64>,
    /// Simulated seconds per run.
    #[arg(long, default_value_t = 10.0, value_parser = parse_seconds)]
    seconds: f64,
    /// Runs of each variant (the median is reported).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=100))]
    repeats: u64,
    /// Methods, compared side by side.
    #[arg(long, value_delimiter = ',', default_value = "game", value_parser = parse_method)]
    method: Vec<Method>,
    /// The robots' drives, measured side by side (each repeat runs every drive):
    /// `holonomic` (the swarm world's) and `diff-drive` (the same swarm with the
    /// differential drive of the *_diff_drive.ron worlds).
    #[arg(long, value_delimiter = ',', default_value = "holonomic", value_parser = gamenav::bench::Drive::parse_arg)]
    drive: Vec<gamenav::bench::Drive>,
    /// What the robots sense, side by side: `range` (everything in range, the swarm
    /// world's), `occlusion` (obstacles hide), `occlusion-robots` (robots too), `lidar`.
    #[arg(long, value_delimiter = ',', default_value = "range", value_parser = gamenav::bench::Sensing::parse_arg)]
    sensing: Vec<gamenav::bench::Sensing>,
    /// Where the recordings are written while measuring (deleted afterwards).
    #[arg(long, default_value = "recordings", value_name = "DIR")]
    scratch: PathBuf,
    /// Print the swarm world of N robots as RON (worlds/swarm_10k.ron is N = 10000)
    /// and exit.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    world_text: Option<u64>,
}

/// `gamenav check`: a world file validated.
#[derive(Args, Debug)]
struct CheckArgs {
    /// World file (RON).
    world: PathBuf,
    /// Set a numeric world-file field first (as `run --set`). Repeatable.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<world::set::Setting>,
}

/// The (field, value) pairs of `--set` options that give one value each.
fn single_values(set: &[world::set::Setting]) -> Result<Vec<(String, f64)>, BadArgument> {
    set.iter()
        .map(|s| match s.values.as_slice() {
            [v] => Ok((s.path.clone(), *v)),
            many => Err(BadArgument(format!(
                "--set {}: one value here, got {} (sweeping values is `eval`'s)",
                s.path,
                many.len()
            ))),
        })
        .collect()
}

fn parse_factor(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x <= 1e6 => Ok(x),
        _ => Err(format!(
            "{s:?}: the real-time factor must be above 0 and at most 1000000"
        )),
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x <= 1e5 => Ok(x),
        _ => Err(format!(
            "{s:?}: simulated seconds must be above 0 and at most 100000"
        )),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap exits 0 for --help/--version and 2 for bad arguments.
            e.exit();
        }
    };
    match execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<Exit>().is_some() => {
            ExitCode::from(e.downcast_ref::<Exit>().map_or(1, |x| x.0))
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<WorldError>().is_some()
                || e.downcast_ref::<BadArgument>().is_some()
                || e.downcast_ref::<eval::BadInput>().is_some()
            {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

/// Prints a line on the standard output as `println!` does, but a closed pipe (`gamenav check
/// w.ron | head -1`) is no panic: what is left unprinted is dropped, as Unix tools do, and
/// the command goes on to its end (its files and exit code as if it had been read).
fn say_line(args: std::fmt::Arguments) {
    use std::io::Write;
    use std::sync::atomic::{AtomicBool, Ordering};
    static CLOSED: AtomicBool = AtomicBool::new(false);
    if CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out
        .write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
    {
        CLOSED.store(true, Ordering::Relaxed);
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("gamenav: cannot write to the standard output: {e}");
        }
    }
}

fn default_recording(world: &Path) -> PathBuf {
    let stem = world
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into());
    Path::new("recordings").join(format!("{stem}.rrd"))
}

/// Runs the subcommand.
fn execute(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(args) => run(args),
        Command::Eval(args) => eval(args),
        Command::Merge(args) => merge(args),
        Command::Bench(args) => bench(args),
        Command::Check(args) => check(args),
    }
}

/// `gamenav run`: simulates one world (or re-runs the run a recording describes), records
/// it and prints its summary; a run that ends early exits with its code (3 under --strict).
fn run(args: RunArgs) -> anyhow::Result<()> {
    let RunArgs {
        world,
        out,
        seed,
        set,
        steps,
        no_record,
        gap_every,
        instance,
        method,
        noise,
        csv,
        strict,
        force,
        reproduce,
        internals,
        no_internals,
        sink,
        realtime,
    } = args;
    let world = world.unwrap_or_else(|| PathBuf::from("worlds/obstacle_field.ron"));
    let out = out.or(sink.save());
    let live = sink.live().map_err(BadArgument)?;
    // The run: from the world file and the flags, or as a recording describes it.
    let (spec, mut w, reproduced_from) = match &reproduce {
        Some(rrd) => {
            let spec =
                gamenav::record::read_run_spec(rrd).map_err(|e| BadArgument(format!("{e:#}")))?;
            let w =
                world::parse_with_seed(&spec.world_text, Path::new(&spec.world_file), spec.seed)?;
            if let Some(why) = spec.changed_file(&w) {
                return Err(BadArgument(format!("{}: {why}", rrd.display())).into());
            }
            (spec, w, Some(rrd.clone()))
        }
        None => {
            let text = world::read_text(&world)?;
            let text = if set.is_empty() {
                text
            } else {
                world::set::apply_to_text(&text, &world, &single_values(&set)?)?
            };
            let w = world::parse_with_seed(&text, &world, seed)?;
            let method = method.unwrap_or(w.method);
            let spec = gamenav::record::RunSpec::new(
                &world,
                &text,
                seed,
                instance,
                method.name(),
                noise,
                steps,
            );
            let spec = gamenav::record::RunSpec {
                nash_gap_every: gap_every,
                ..spec
            }
            .with_files(&w);
            (spec, w, None)
        }
    };
    if let Some(k) = spec.instance {
        w = w.instance(k).map_err(BadArgument)?;
    }
    let method = Method::parse(&spec.method)
        .ok_or_else(|| BadArgument(format!("unknown method {:?} in the recording", spec.method)))?;
    let (noise, steps) = (spec.noise, spec.steps);
    if csv.is_some() && spec.instance.is_none() {
        return Err(
            BadArgument("--csv needs --instance: runs.csv rows describe instances".into()).into(),
        );
    }
    // What the run reads: no output may replace it.
    let inputs: Vec<&Path> = match &reproduced_from {
        Some(rrd) => vec![rrd.as_path()],
        None => vec![world.as_path()],
    };
    let recording = if no_record {
        None
    } else {
        let path = out.unwrap_or_else(|| match &reproduced_from {
            Some(rrd) => rrd.with_extension("reproduced.rrd"),
            None => default_recording(&world),
        });
        // A recording may replace a recording; anything else only with --force, and never
        // the world file, the recording reproduced or anything but a regular file.
        files::check_target(
            &path,
            "--out",
            force,
            gamenav::record::is_recording,
            &inputs,
        )
        .map_err(BadArgument)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| anyhow::anyhow!("cannot create directory {}: {e}", dir.display()))?;
        }
        Some(path)
    };
    if let Some(csv) = &csv {
        files::check_target(csv, "--csv", force, |_| false, &inputs).map_err(BadArgument)?;
        if let Some(dir) = csv.parent().filter(|d| !d.as_os_str().is_empty())
            && !dir.is_dir()
        {
            return Err(BadArgument(format!(
                "--csv {}: directory {} does not exist",
                csv.display(),
                dir.display()
            ))
            .into());
        }
        if recording
            .as_ref()
            .is_some_and(|r| r == csv || files::same_file(r, csv))
        {
            return Err(BadArgument(format!(
                "--csv {} is also --out; name two files",
                csv.display()
            ))
            .into());
        }
    }
    let mut options = gamenav::record::RecordOptions::for_team(w.robot_count());
    options.internals = (options.internals || internals) && !no_internals;
    options.live = live;
    let spec_gap_every = spec.nash_gap_every;
    options.spec = Some(spec);
    let mut recorder = match &recording {
        Some(path) => Some(gamenav::record::Recorder::create(path, &w, &options)?),
        None if options.live.is_some() => Some(gamenav::record::Recorder::live_only(&w, &options)?),
        None => None,
    };
    let mut pace = realtime.map(gamenav::sim::RealTime::new);
    let stop = StopToken::new();
    let on_signal = stop.clone();
    let _ = ctrlc::set_handler(move || on_signal.stop());
    let mut summary = Summary::default();
    // The runs.csv row is built only when asked for.
    let mut row = csv.is_some().then(eval::RowObserver::new);
    let mut strict_check = StrictContacts;
    let mut controller = method.controller(&w);
    controller.diagnose_every(spec_gap_every);
    let mut run = Simulation::builder(w)
        .controller(controller)
        .noise(noise)
        .stop_token(stop)
        .observer(&mut summary);
    if let Some(r) = recorder.as_mut() {
        run = run.observer(r);
    }
    if let Some(r) = row.as_mut() {
        run = run.observer(r);
    }
    if strict {
        run = run.observer(&mut strict_check);
    }
    if let Some(p) = pace.as_mut() {
        run = run.observer(p);
    }
    if let Some(n) = steps {
        run = run.steps(n);
    }
    let outcome = run.run()?.ok()?;
    // With the recording streamed to stdout, the summary goes to stderr.
    let say = |line: &str| {
        if sink.stdout() {
            eprintln!("{line}");
        } else {
            say!("{line}");
        }
    };
    say(&summary.to_string());
    if let (Some(path), Some(row)) = (csv, row) {
        let record = row.record();
        let text = format!("{}\n{}\n", record.header(), record.to_csv());
        files::write_replacing(&path, text.as_bytes())
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    if let Some(path) = recording {
        let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        say(&format!(
            "recording        {} ({:.1} kB); open it with: rerun {}",
            path.display(),
            size as f64 / 1e3,
            path.display()
        ));
    }
    if outcome.end.is_early() {
        eprintln!(
            "gamenav: {}",
            summary
                .stopped
                .as_ref()
                .map_or_else(|| outcome.end.to_string(), |s| s.0.clone())
        );
        return Err(Exit(outcome.end.exit_code()).into());
    }
    Ok(())
}

/// `gamenav eval`: runs the evaluation and says what it wrote (exit code 130 when
/// interrupted).
fn eval(args: EvalArgs) -> anyhow::Result<()> {
    let EvalArgs {
        worlds,
        methods,
        noise,
        paper,
        runs,
        out,
        jobs,
        shard,
        record_failures,
        resume,
        force,
        set,
        gap_every,
    } = args;
    let worlds = if worlds.is_empty() {
        eval::PAPER_WORLDS.iter().map(PathBuf::from).collect()
    } else {
        worlds
    };
    let configs = if paper {
        eval::paper_configs()
            .into_iter()
            .filter(|c| c.builtin() != Some(Method::Orca))
            .collect()
    } else if methods.is_empty() && noise.is_empty() {
        eval::paper_configs()
    } else {
        let methods = if methods.is_empty() {
            Method::ALL.to_vec()
        } else {
            methods
        };
        let noise = if noise.is_empty() { vec![0.0] } else { noise };
        methods
            .iter()
            .flat_map(|&method| {
                noise
                    .iter()
                    .map(move |&noise| Config::method(method, noise))
            })
            .collect()
    };
    let jobs = jobs
        .map(|j| j as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    // SIGINT or SIGTERM (Slurm's, at a time limit) stops the evaluation: the runs in
    // flight are abandoned and the files describe the finished ones. A second one
    // ends the process at once (the journal keeps every finished run).
    let stop = StopToken::new();
    let on_signal = stop.clone();
    let _ = ctrlc::set_handler(move || {
        if on_signal.is_stopped() {
            eprintln!("eval: stopped at once; resume with --resume");
            std::process::exit(130);
        }
        on_signal.stop();
        eprintln!("eval: stopping: writing the finished runs (a second Ctrl-C quits at once)");
    });
    let opts = eval::Options {
        plan: Plan {
            worlds,
            settings: set,
            configs,
            runs,
            gap_every,
            metrics: Vec::new(),
        },
        out: out.clone(),
        jobs,
        shard,
        progress_bar: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        record_failures,
        resume,
        stop: Some(stop),
        force,
    };
    let s = eval::evaluate(&opts)?;
    if s.runs > 0 || !s.interrupted {
        say!(
            "eval: {} runs, {} robot control steps in {:.1} s wall ({:.0} robot-steps/s, {:.1} runs/s, {} jobs)",
            s.runs,
            s.robot_steps,
            s.wall,
            s.robot_steps as f64 / s.wall.max(1e-9),
            s.runs as f64 / s.wall.max(1e-9),
            jobs
        );
    }
    if s.interrupted {
        say!(
            "eval: interrupted: {} of {} runs finished, written to {} (marked partial); run the same command with --resume to complete it",
            s.finished,
            s.total,
            out.display()
        );
        return Err(Exit(130).into());
    }
    if s.resumed == s.total && s.runs == 0 && resume {
        say!(
            "eval: {} already holds the complete evaluation ({} runs)",
            out.display(),
            s.total
        );
    } else if shard.is_some() {
        say!(
            "eval: shard written to {}; combine shards with `gamenav merge`",
            out.display()
        );
    } else {
        say!(
            "eval: wrote {}/plan.txt, runs.csv, contacts.csv, curves.csv, curve_sums.csv, curves.rrd, summary.md, figures/",
            out.display()
        );
    }
    Ok(())
}

/// `gamenav merge`: combines shard directories.
fn merge(args: MergeArgs) -> anyhow::Result<()> {
    let MergeArgs { dirs, out } = args;
    eval::merge(&dirs, &out)?;
    say!(
        "merge: wrote {}/plan.txt, runs.csv, contacts.csv, curves.csv, curve_sums.csv, curves.rrd, summary.md, figures/",
        out.display()
    );
    Ok(())
}

/// `gamenav bench`: measures the swarm, or prints its world.
fn bench(args: BenchArgs) -> anyhow::Result<()> {
    let BenchArgs {
        robots,
        seconds,
        repeats,
        method,
        drive,
        sensing,
        scratch,
        world_text,
    } = args;
    if let Some(n) = world_text {
        print!("{}", gamenav::bench::swarm_world_text(n as usize));
        return Ok(());
    }
    std::fs::create_dir_all(&scratch)
        .map_err(|e| anyhow::anyhow!("cannot create directory {}: {e}", scratch.display()))?;
    let robots: Vec<usize> = robots.iter().map(|&n| n as usize).collect();
    say!(
        "bench: swarm world, {} simulated s per run, {repeats} alternating repeats, {} threads",
        seconds,
        rayon::current_num_threads()
    );
    let rows = gamenav::bench::run(
        &robots,
        &method,
        &drive,
        &sensing,
        seconds,
        repeats as usize,
        &scratch,
        &mut |line| eprintln!("bench: {line}"),
    )?;
    print!("{}", gamenav::bench::table(&rows));
    Ok(())
}

/// `gamenav check`: loads and validates a world file, and prints what it holds.
fn check(args: CheckArgs) -> anyhow::Result<()> {
    let CheckArgs { world, set } = args;
    let text = world::read_text(&world)?;
    let text = if set.is_empty() {
        text
    } else {
        world::set::apply_to_text(&text, &world, &single_values(&set)?)?
    };
    let w = world::parse(&text, &world)?;
    say!("{}: ok", world.display());
    say!("{}", w.describe());
    for warning in w.warnings() {
        eprintln!("warning: {}: {warning}", world.display());
    }
    Ok(())
}

/// Ends the process with this exit code after everything was written.
#[derive(Debug, thiserror::Error)]
#[error("exit {0}")]
struct Exit(u8);

/// `--strict`: stops the run at the first contact.
struct StrictContacts;

impl Observer for StrictContacts {
    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        let Some(e) = f.contacts.events.first() else {
            return Ok(Flow::Continue);
        };
        let at = gamenav::physics::contact_point(e.pair, f.positions, &run.world.obstacles);
        Ok(Flow::Stop(Stop {
            reason: format!(
                "--strict: step {} ({:.1} s): {} came into contact at ({:.3}, {:.3}), penetration {:.4} m, normal speed {:.3} m/s",
                f.step,
                f.time,
                gamenav::physics::describe_pair(e.pair),
                at.x,
                at.y,
                e.penetration,
                e.normal_speed
            ),
            exit_code: 3,
        }))
    }
}
