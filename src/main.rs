//! The `gamenav` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use gamenav::world::{self, WorldError};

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
    Run {
        /// World file (RON).
        #[arg(default_value = "worlds/obstacle_field.ron")]
        world: PathBuf,
        /// Recording to write [default: recordings/<world file stem>.rrd].
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
        /// Replace the world file's seed.
        #[arg(long, value_name = "N")]
        seed: Option<u64>,
        /// Replace the world's step limit (control steps).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=world::MAX_STEPS))]
        steps: Option<u64>,
        /// Do not write a recording.
        #[arg(long)]
        no_record: bool,
    },
    /// Load and validate a world file, and print what it holds.
    Check {
        /// World file (RON).
        world: PathBuf,
    },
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
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<WorldError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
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

fn execute(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Check { world } => {
            let w = world::load(&world)?;
            println!("{}: ok", world.display());
            println!("{}", w.describe());
            Ok(())
        }
        Command::Run {
            world,
            out,
            seed,
            steps,
            no_record,
        } => {
            let w = world::load_with_seed(&world, seed)?;
            let recording = if no_record {
                None
            } else {
                let path = out.unwrap_or_else(|| default_recording(&world));
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|e| {
                        anyhow::anyhow!("cannot create directory {}: {e}", dir.display())
                    })?;
                }
                Some(path)
            };
            let summary = gamenav::run_world(w, steps, recording.as_deref(), &mut [])?;
            println!("{summary}");
            if let Some(path) = recording {
                let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
                println!(
                    "recording        {} ({:.1} kB); open it with: rerun {}",
                    path.display(),
                    size as f64 / 1e3,
                    path.display()
                );
            }
            Ok(())
        }
    }
}
