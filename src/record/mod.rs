//! The one module that owns rerun: a recorder fed finished frames.
//!
//! Layout of a recording (entity paths):
//! - `world/robots`: disks of the robots' true radius, one colour per robot, and their
//!   velocity arrows (whose origins the blueprint maps to the disks' positions);
//!   `world/trails` the recent path of each robot; `world/headings`, for differential-drive
//!   robots, a triangle in each disk pointing where it faces;
//! - `world/goal` (and `world/goal/threshold`, the circle of radius T); a moving goal's
//!   `world/waypoints` (static); `world/obstacles/points` and `world/obstacles/areas` (static),
//!   and `world/obstacles/maps/K`, map K's occupied cells as an image placed by its transform;
//! - `metrics/...`: every metric as a scalar series.
//!
//! Timelines: `step` (control steps) and `sim_time` (simulated seconds). The world is drawn
//! with y up: `world` carries a static flip of the y axis, since Rerun's 2D views put y down.

use std::collections::VecDeque;
use std::path::PathBuf;

use crate::geom::Vec2;
use crate::sim::{Flow, Frame, Observer, RunEnd, RunInfo};

mod args;
mod batch;
mod blueprint;
mod curves;
mod frame;
mod internals;
pub mod live;
mod scene;
mod sink;
mod spec;
mod stdout;

use batch::Pending;
use internals::Internals;

/// The temporary path a recording is written to before it is renamed into place.
pub use crate::files::temp_beside as temp_path;
pub use args::SinkArgs;
pub use blueprint::{blueprint, robot_color};
pub use curves::{CurveSeries, write_curves};
pub use scene::extent;
pub use spec::{RUN_PROPERTY, RunSpec, read_run_spec};

/// How many past frames a trail shows.
pub const DEFAULT_TRAIL: usize = 60;

/// Teams up to this size get trails by default: a trail re-logs its last frames every frame
/// (8 bytes per robot per trail frame), which a paper-size team can afford and a swarm
/// cannot (and would not show legibly).
pub const TRAIL_MAX_ROBOTS: usize = 50;

/// Teams up to this size get the game's internals recorded by default (per robot and frame:
/// its strategy, its neighbours' estimated strategies, its sensing disk, its cost terms).
pub const INTERNALS_MAX_ROBOTS: usize = 100;

/// What a recording holds beyond the world and the team metrics.
#[derive(Clone, Debug, Default)]
pub struct RecordOptions {
    /// Frames of trail per robot (0: none).
    pub trail: usize,
    /// Record the game's internals.
    pub internals: bool,
    /// Draw the robots' LiDAR scans (their returns), in worlds with a LiDAR.
    pub lidar: bool,
    /// The run's description, stored as a recording property (for `run --reproduce`).
    pub spec: Option<RunSpec>,
    /// A live sink beside the file (a Viewer, or the standard output).
    pub live: Option<live::Live>,
}

impl RecordOptions {
    /// The defaults for a team of `robots`: trails and internals for small teams.
    pub fn for_team(robots: usize) -> Self {
        Self {
            trail: default_trail(robots),
            internals: robots <= INTERNALS_MAX_ROBOTS,
            lidar: robots <= INTERNALS_MAX_ROBOTS,
            spec: None,
            live: None,
        }
    }
}

/// The trail length a team of `robots` gets by default.
pub fn default_trail(robots: usize) -> usize {
    if robots <= TRAIL_MAX_ROBOTS {
        DEFAULT_TRAIL
    } else {
        0
    }
}

/// Streams a run into an `.rrd` file, written beside the target and renamed into place by
/// [`Recorder::finish`].
pub struct Recorder {
    rec: rerun::RecordingStream,
    tmp: PathBuf,
    dest: PathBuf,
    /// Whether a file is written (not for a live view alone, `run --no-record --connect`).
    file: bool,
    /// Whether a live sink is attached (the rows then go out at least every
    /// [`LIVE_EVERY`]).
    live: bool,
    /// When the kept rows were last sent.
    last_sent: std::time::Instant,
    trail: VecDeque<Vec<[f32; 2]>>,
    trail_len: usize,
    colors: Vec<rerun::Color>,
    radius: f32,
    has_obstacles: bool,
    /// Every `PATH_EVERY`-th frame's positions, for the full paths drawn at the end.
    history: Vec<Vec<[f32; 2]>>,
    /// The game's internals layer, when recorded.
    internals: Option<Internals>,
    /// Contact markers are on screen (logged at the last frame; cleared at the next).
    contacts_shown: bool,
    /// Draw the LiDAR scans.
    lidar: bool,
    /// The constant reference lines (R, T).
    constants: (f64, f64),
    /// The robots' and the metrics' rows since they were last sent.
    pending: Pending,
    /// The series paths of the method's reported values: (name, mean path, max path).
    reported: Vec<(&'static str, String, String)>,
    /// Finished or abandoned (otherwise dropping the recorder removes its file).
    done: bool,
    /// Set once the standard output a `--stdout` stream goes to is closed.
    stdout_closed: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// Frames between the recorder's checks that the file is being written (the rows kept for
/// sending as columns go out then too).
const FLUSH_EVERY: u64 = 100;

/// Wall time between the sends of the kept rows to a live view at most (20 updates a
/// second).
const LIVE_EVERY: std::time::Duration = std::time::Duration::from_millis(50);

/// Robot positions kept for sending at most (2 MB; 26 frames of 10,000 robots).
const PENDING_POSITIONS_MAX: usize = 1 << 18;

/// Frames between the samples of the full paths logged at the last frame.
const PATH_EVERY: u64 = 5;

fn p(v: Vec2) -> [f32; 2] {
    [v.x as f32, v.y as f32]
}

impl Observer for Recorder {
    /// A run with metrics of its own gets a plot of them (`metrics/user`) in the layout.
    fn on_start(&mut self, run: &RunInfo) -> anyhow::Result<()> {
        if !run.metrics.is_empty() {
            blueprint::blueprint_with_user_metrics(true).send(
                &self.rec,
                rerun::blueprint::BlueprintActivation {
                    make_active: true,
                    make_default: true,
                },
            )?;
        }
        Ok(())
    }

    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        self.record_frame(run.world, f)?;
        if self
            .stdout_closed
            .as_ref()
            .is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed))
        {
            // Nobody reads the stream any more: end the run here, the file (if any) whole.
            self.stdout_closed = None;
            return Ok(Flow::Stop(crate::sim::Stop {
                reason: format!(
                    "the standard output the recording streamed to (--stdout) was closed; the run stopped at step {}",
                    f.step
                ),
                exit_code: 1,
            }));
        }
        Ok(Flow::Continue)
    }

    /// Finishes the file (renamed into place), or removes it when the run failed.
    fn on_finish(&mut self, _run: &RunInfo, end: &RunEnd) -> anyhow::Result<()> {
        if end.is_failure() {
            self.abandon();
        } else {
            self.finish()?;
        }
        Ok(())
    }
}

/// Whether the file at `path` starts like a Rerun recording (what a run may overwrite
/// without being forced).
pub fn is_recording(path: &std::path::Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 3];
    std::fs::File::open(path)
        .is_ok_and(|mut f| f.read_exact(&mut magic).is_ok() && &magic == b"RRF")
}
