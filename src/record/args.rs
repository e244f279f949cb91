//! The recording's sink flags of `gamenav run` (`--connect [URL]`, `--spawn`, `--stdout`,
//! `--save`), one `clap::Args` struct an application flattens into its own, the way Rerun's
//! `rerun::clap::RerunArgs` is: it never looks inside, and asks the struct for the live sink
//! the flags choose ([`RecordOptions::live`](super::RecordOptions::live)), the file they
//! name and where the run's text goes.

use std::path::PathBuf;

use super::live::{self, Live};

/// Where a run's recording goes besides its file: a Viewer connected to or spawned, or the
/// standard output (Rerun's own sink flags, `#[command(flatten)]`ed into a command's args).
#[derive(clap::Args, Debug)]
pub struct SinkArgs {
    /// Also stream the run live to a Rerun Viewer (or gRPC server) at URL, beside the
    /// recording file (Rerun's --connect) [default URL:
    /// rerun+http://127.0.0.1:9876/proxy]. A Viewer that is not there or goes away is
    /// said once on stderr; the run goes on and the file is complete.
    #[arg(long, value_name = "URL", num_args = 0..=1,
          default_missing_value = live::DEFAULT_CONNECT_URL,
          conflicts_with_all = ["spawn", "stdout"])]
    connect: Option<String>,
    /// Start a Rerun Viewer (the `rerun` binary on PATH) and stream the run live to it,
    /// beside the recording file (Rerun's --spawn).
    #[arg(long, conflicts_with = "stdout")]
    spawn: bool,
    /// Stream the recording to the standard output as well (Rerun's --stdout), e.g.
    /// `gamenav run --stdout | rerun -`; the summary then goes to stderr.
    #[arg(long, short = 'o')]
    stdout: bool,
    /// The recording file (Rerun's --save; the same as --out).
    // `out` is the id of the application's own recording-file argument, `--out`.
    #[arg(long, value_name = "FILE", conflicts_with = "out")]
    save: Option<PathBuf>,
}

impl SinkArgs {
    /// The live sink the flags choose (`--connect`, `--spawn` or `--stdout`; clap lets only
    /// one of them through), or a message saying why the flags cannot be used: `--stdout`
    /// into a terminal, or a `--connect` URL that is no Rerun gRPC address.
    pub fn live(&self) -> Result<Option<Live>, String> {
        if self.stdout && std::io::IsTerminal::is_terminal(&std::io::stdout()) {
            return Err(
                "--stdout writes the recording's bytes to the standard output: pipe it into a Viewer, e.g. `gamenav run --stdout | rerun -`".into(),
            );
        }
        if let Some(url) = &self.connect {
            live::parse_url(url)?;
        }
        Ok(match (&self.connect, self.spawn, self.stdout) {
            (Some(url), _, _) => Some(Live::Connect(url.clone())),
            (None, true, _) => Some(Live::Spawn),
            (None, false, true) => Some(Live::Stdout),
            (None, false, false) => None,
        })
    }

    /// The recording file `--save` names (Rerun's name for the application's `--out`).
    pub fn save(&self) -> Option<PathBuf> {
        self.save.clone()
    }

    /// Whether the recording streams to the standard output (`--stdout`): the run's own
    /// text then goes to stderr.
    pub fn stdout(&self) -> bool {
        self.stdout
    }
}
