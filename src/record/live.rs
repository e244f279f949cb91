//! Live sinks beside the recording file: a Rerun Viewer connected to over gRPC (or spawned
//! first), or the standard output. A live sink never holds up or fails a run: a Viewer that
//! was never there, or goes away, is said once on stderr, and the file is written in full.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rerun::sink::{GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};

/// Rerun's default gRPC address of a Viewer (`--connect` without a URL).
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// How long a run waits for a Viewer to accept the connection before it goes on without it.
pub const CONNECT_WAIT: Duration = Duration::from_secs(3);

/// How long a flush waits for the live Viewer (the file's flush waits as long as it takes).
const FLUSH_WAIT: Duration = Duration::from_secs(2);

/// Where a run streams live, beside its file (Rerun's own sink options).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Live {
    /// To a Viewer (or a gRPC server) at this `rerun+http://HOST:PORT/proxy` URL.
    Connect(String),
    /// To a Viewer started for the run (the `rerun` binary on PATH).
    Spawn,
    /// To the standard output, as an `.rrd` stream (`gamenav run --stdout | rerun -`).
    Stdout,
}

/// `url` as a Rerun gRPC address, or a message saying what one looks like.
pub fn parse_url(url: &str) -> Result<rerun::external::re_uri::ProxyUri, String> {
    url.parse().map_err(|e| {
        format!(
            "--connect {url:?}: not a Rerun gRPC URL ({e}); expected e.g. {DEFAULT_CONNECT_URL}"
        )
    })
}

/// Starts the Viewer for [`Live::Spawn`]: a clear error, naming how to install it, when the
/// `rerun` binary is not on PATH.
pub fn spawn_viewer() -> anyhow::Result<String> {
    let on_path = std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|dir| dir.join("rerun").is_file()));
    if !on_path {
        anyhow::bail!(
            "--spawn starts the Rerun Viewer, `rerun`, which is not on PATH; install it with \
             `pip install rerun-sdk==0.36.3` (or `cargo install rerun-cli --version 0.36.3`), \
             or start a Viewer yourself and use --connect"
        );
    }
    let info = rerun::spawn(&rerun::SpawnOptions::default())
        .map_err(|e| anyhow::anyhow!("cannot start the Rerun Viewer: {e}"))?;
    Ok(format!("rerun+http://127.0.0.1:{}/proxy", info.port))
}

/// A Viewer's gRPC sink that drops what it cannot send rather than wait: before the
/// connection, after it is lost, and when a flush takes too long.
pub struct LiveSink {
    inner: GrpcSink,
    url: String,
    lost: Arc<AtomicBool>,
}

impl LiveSink {
    /// Connects to `url`, waiting up to [`CONNECT_WAIT`]; `None` (said on stderr) when no
    /// Viewer answers.
    pub fn connect(url: &str) -> anyhow::Result<Option<Self>> {
        let inner = GrpcSink::new(parse_url(url).map_err(anyhow::Error::msg)?);
        let start = Instant::now();
        loop {
            match inner.status() {
                GrpcSinkConnectionState::Connected => break,
                GrpcSinkConnectionState::Disconnected(_) => {
                    eprintln!("gamenav: no Rerun Viewer at {url}; recording to the file only");
                    return Ok(None);
                }
                GrpcSinkConnectionState::Connecting { .. } if start.elapsed() > CONNECT_WAIT => {
                    eprintln!(
                        "gamenav: no Rerun Viewer answered at {url} within {} s; recording to the file only",
                        CONNECT_WAIT.as_secs()
                    );
                    return Ok(None);
                }
                GrpcSinkConnectionState::Connecting { .. } => {
                    std::thread::sleep(Duration::from_millis(20))
                }
            }
        }
        Ok(Some(Self {
            inner,
            url: url.to_owned(),
            lost: Arc::new(AtomicBool::new(false)),
        }))
    }

    /// Whether the Viewer is still there (said once on stderr when it is not).
    fn usable(&self) -> bool {
        if self.lost.load(Ordering::Relaxed) {
            return false;
        }
        match self.inner.status() {
            GrpcSinkConnectionState::Connected => true,
            _ => {
                self.lose("disconnected");
                false
            }
        }
    }

    fn lose(&self, why: &str) {
        if !self.lost.swap(true, Ordering::Relaxed) {
            eprintln!(
                "gamenav: the live view at {} was lost ({why}); the run goes on, and the recording file is complete",
                self.url
            );
        }
    }
}

impl LogSink for LiveSink {
    fn send(&self, msg: rerun::log::LogMsg) {
        if self.usable() {
            self.inner.send(msg);
        }
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), SinkFlushError> {
        if self.usable()
            && let Err(e) = self.inner.flush_blocking(timeout.min(FLUSH_WAIT))
        {
            self.lose(&e.to_string());
        }
        // Never the run's failure: the file's flush reports its own.
        Ok(())
    }
}
