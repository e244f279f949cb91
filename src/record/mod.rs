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
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::controller::game::GameDiagnostics;
use crate::geom::{Shape, Vec2, circle};
use crate::sim::{Flow, Frame, Observer, RunEnd, RunInfo};
use crate::world::{Goal, World};

mod blueprint;
mod curves;
pub mod live;
mod spec;

pub use blueprint::{blueprint, robot_color};
pub use curves::{CurveSeries, write_curves};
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
    /// The constant reference lines (R, T).
    constants: (f64, f64),
    /// The robots' and the metrics' rows since they were last sent.
    pending: Pending,
    /// The series paths of the method's reported values: (name, mean path, max path).
    reported: Vec<(&'static str, String, String)>,
    /// Finished or abandoned (otherwise dropping the recorder removes its file).
    done: bool,
}

/// The per-frame rows of the robots and of the metric series, kept for up to
/// [`FLUSH_EVERY`] frames and sent as columns (a chunk per entity): far less work per frame
/// than a log call per entity and frame, for the recorder and for Rerun's batcher.
#[derive(Default)]
struct Pending {
    /// The current (last begun) frame's step and simulated time.
    now: Option<(u64, f64)>,
    /// Each frame's step and simulated time, for the robots' rows.
    steps: Vec<i64>,
    times: Vec<f64>,
    /// Robots per frame.
    counts: Vec<usize>,
    /// Every frame's positions and velocity arrows, one after another.
    positions: Vec<[f32; 2]>,
    arrows: Vec<[f32; 2]>,
    /// The scalar series (entity path, rows), in the order first met.
    series: Vec<(String, Series)>,
}

/// One scalar series' rows: (step, simulated time, value).
#[derive(Default)]
struct Series {
    steps: Vec<i64>,
    times: Vec<f64>,
    values: Vec<f64>,
}

impl Pending {
    /// Begins the frame at `step` and simulated `time`.
    fn frame(&mut self, step: u64, time: f64) {
        self.now = Some((step, time));
    }

    /// The robots' rows of the current frame: positions and velocity arrows.
    fn robots(&mut self, positions: &[[f32; 2]], arrows: impl Iterator<Item = [f32; 2]>) {
        let Some((step, time)) = self.now else {
            return;
        };
        self.steps.push(step as i64);
        self.times.push(time);
        self.counts.push(positions.len());
        self.positions.extend_from_slice(positions);
        self.arrows.extend(arrows);
    }

    /// Adds `x` to the series at `path` at the current frame.
    fn scalar(&mut self, path: &str, x: f64) {
        let Some((step, time)) = self.now else {
            return;
        };
        let k = match self.series.iter().position(|(p, _)| p == path) {
            Some(k) => k,
            None => {
                self.series.push((path.to_owned(), Series::default()));
                self.series.len() - 1
            }
        };
        let s = &mut self.series[k].1;
        s.steps.push(step as i64);
        s.times.push(time);
        s.values.push(x);
    }

    /// Sends every row kept as columns, and forgets them.
    fn send(&mut self, rec: &rerun::RecordingStream) -> anyhow::Result<()> {
        let clocks = |steps: &[i64], times: &[f64]| {
            [
                rerun::TimeColumn::new_sequence("step", steps.iter().copied()),
                rerun::TimeColumn::new_duration_secs("sim_time", times.iter().copied()),
            ]
        };
        if !self.steps.is_empty() {
            rec.send_columns(
                "world/robots",
                clocks(&self.steps, &self.times),
                rerun::Points2D::update_fields()
                    .with_positions(self.positions.iter().copied())
                    .columns(self.counts.iter().copied())?
                    .chain(
                        rerun::Arrows2D::update_fields()
                            .with_vectors(self.arrows.iter().copied())
                            .columns(self.counts.iter().copied())?,
                    ),
            )?;
        }
        for (path, s) in &mut self.series {
            if !s.steps.is_empty() {
                rec.send_columns(
                    path.as_str(),
                    clocks(&s.steps, &s.times),
                    rerun::Scalars::new(s.values.iter().copied()).columns_of_unit_batches()?,
                )?;
            }
            s.steps.clear();
            s.times.clear();
            s.values.clear();
        }
        self.steps.clear();
        self.times.clear();
        self.counts.clear();
        self.positions.clear();
        self.arrows.clear();
        Ok(())
    }
}

/// State of the internals layer: the previous frame's positions and neighbour lists (the
/// ones the decisions of the next frame were made from).
#[derive(Default)]
struct Internals {
    positions: Vec<Vec2>,
    neighbours: crate::sensing::Neighbours,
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

/// The temporary path a recording is written to before it is renamed to `dest`.
pub fn temp_path(dest: &Path) -> PathBuf {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording.rrd".into());
    dest.with_file_name(format!(".{name}.{}.partial", std::process::id()))
}

impl Recorder {
    /// Opens the temporary file beside `dest` (and the live sink of `options`, if any) and
    /// logs the static parts of `world`.
    pub fn create(dest: &Path, world: &World, options: &RecordOptions) -> anyhow::Result<Self> {
        Self::open(Some(dest), world, options)
    }

    /// A recorder that streams to the live sink of `options` alone, writing no file.
    pub fn live_only(world: &World, options: &RecordOptions) -> anyhow::Result<Self> {
        anyhow::ensure!(
            options.live.is_some(),
            "a live-only recorder needs a live sink"
        );
        Self::open(None, world, options)
    }

    fn open(dest: Option<&Path>, world: &World, options: &RecordOptions) -> anyhow::Result<Self> {
        let trail_len = options.trail;
        let tmp = dest.map(temp_path).unwrap_or_default();
        let builder = rerun::RecordingStreamBuilder::new("gamenav").with_blueprint(blueprint());
        let rec = match &options.live {
            None => builder
                .save(&tmp)
                .with_context(|| format!("cannot write recording {}", tmp.display()))?,
            Some(live) => {
                // One stream, both sinks: the blueprint and everything after it reach the
                // live view as they reach the file.
                // The live sink first: a Viewer that cannot be started stops the run before
                // any file is made.
                let mut sinks: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
                let url = match live {
                    live::Live::Connect(url) => Some(url.clone()),
                    live::Live::Spawn => Some(live::spawn_viewer()?),
                    live::Live::Stdout => {
                        sinks
                            .push(Box::new(rerun::sink::FileSink::stdout().context(
                                "cannot stream the recording to the standard output",
                            )?));
                        None
                    }
                };
                if let Some(url) = url
                    && let Some(s) = live::LiveSink::connect(&url)?
                {
                    sinks.push(Box::new(s));
                }
                if dest.is_some() {
                    sinks.insert(
                        0,
                        Box::new(rerun::sink::FileSink::new(&tmp).with_context(|| {
                            format!("cannot write recording {}", tmp.display())
                        })?),
                    );
                }
                let rec = builder.buffered()?;
                rec.set_sinks(sinks);
                rec
            }
        };
        // The recording's clocks are `step` and `sim_time`; the wall clock of each log call
        // (`log_time`) would add 8 bytes to every row and say nothing about the run.
        rec.set_log_time_enabled(false);
        let n = world.robot_count();
        let r = Self {
            rec,
            tmp,
            dest: dest.map(Path::to_owned).unwrap_or_default(),
            file: dest.is_some(),
            live: options.live.is_some(),
            last_sent: std::time::Instant::now(),
            trail: VecDeque::with_capacity(trail_len + 1),
            trail_len,
            colors: (0..n).map(robot_color).collect(),
            radius: world.team.radius as f32,
            has_obstacles: !world.obstacles.is_empty(),
            history: Vec::new(),
            internals: options.internals.then(Internals::default),
            contacts_shown: false,
            constants: (world.game.ideal_distance, world.reach_threshold),
            pending: Pending::default(),
            reported: Vec::new(),
            done: false,
        };
        // The static parts are written before the run starts (also a first check that the
        // file can be written), not encoded by Rerun's threads while the run's own threads
        // are busy.
        if let Err(e) = r
            .log_static(world, options.spec.as_ref())
            .and_then(|()| r.flush())
        {
            let mut r = r;
            r.abandon();
            return Err(e);
        }
        Ok(r)
    }

    fn log_static(&self, world: &World, spec: Option<&RunSpec>) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.send_recording_name(format!("gamenav: {}", world.name))?;
        if let Some(spec) = spec {
            rec.send_property(
                RUN_PROPERTY,
                &rerun::TextDocument::new(ron::ser::to_string_pretty(
                    spec,
                    ron::ser::PrettyConfig::default(),
                )?),
            )?;
            rec.log_static(
                "run/info",
                &rerun::TextDocument::from_markdown(spec.markdown()),
            )?;
            rec.log_static(
                "run/world_file",
                &rerun::TextDocument::new(spec.world_text.clone()),
            )?;
        }
        rec.log_static("world", &rerun::Transform3D::from_scale([1.0, -1.0, 1.0]))?;
        // A faint frame around everything the run can reach, so the 2D view opens on the
        // whole world rather than on the robots' first positions.
        let (lo, hi) = extent(world);
        rec.log_static(
            "world/bounds",
            &rerun::LineStrips2D::new([[
                [lo.x as f32, lo.y as f32],
                [hi.x as f32, lo.y as f32],
                [hi.x as f32, hi.y as f32],
                [lo.x as f32, hi.y as f32],
                [lo.x as f32, lo.y as f32],
            ]])
            .with_radii([0.02_f32])
            .with_colors([rerun::Color::from_rgb(70, 70, 70)]),
        )?;
        // A map's blocks are drawn as its filled cells (below), not as outlines.
        let (disks, areas): (Vec<&Shape>, Vec<&Shape>) = world
            .obstacles
            .iter()
            .filter(|o| !matches!(o, Shape::Block { .. }))
            .partition(|o| matches!(o, Shape::Disk { .. }));
        let blue = rerun::Color::from_rgb(40, 90, 200);
        if !disks.is_empty() {
            rec.log_static(
                "world/obstacles/points",
                &rerun::Points2D::new(disks.iter().map(|o| p(o.center())))
                    .with_radii(disks.iter().map(|o| o.bounding_radius() as f32))
                    .with_colors([blue]),
            )?;
        }
        if !areas.is_empty() {
            rec.log_static(
                "world/obstacles/areas",
                &rerun::LineStrips2D::new(
                    areas
                        .iter()
                        .map(|o| o.outline(8).into_iter().map(p).collect::<Vec<_>>()),
                )
                .with_radii([0.06_f32])
                .with_colors([blue]),
            )?;
        }
        for (k, layer) in world.maps.iter().enumerate() {
            // The image's pixel (u, v) at x = origin.x + u r, y = origin.y + (h - v) r.
            let (r, h) = (layer.resolution, layer.grid.height as f64);
            let path = format!("world/obstacles/maps/{k}");
            rec.log_static(
                path.as_str(),
                &rerun::Transform3D::from_translation_scale(
                    [layer.origin.x as f32, (layer.origin.y + h * r) as f32, 0.0],
                    rerun::Scale3D::from([r as f32, -r as f32, 1.0]),
                ),
            )?;
            rec.log_static(
                path.as_str(),
                &rerun::EncodedImage::from_file_contents(layer.overlay_png([40, 90, 200, 255]))
                    .with_media_type(rerun::MediaType::PNG)
                    .with_draw_order(-10.0),
            )?;
        }
        rec.log_static(
            "world/robots",
            &rerun::Points2D::update_fields()
                .with_radii([self.radius])
                .with_colors(self.colors.iter().copied()),
        )?;
        rec.log_static(
            "world/robots",
            &rerun::Arrows2D::update_fields()
                .with_radii([0.02_f32])
                .with_colors(self.colors.iter().copied()),
        )?;
        if let Goal::Fixed(g) = &world.goal {
            // A fixed goal is logged once, not every frame.
            log_goal(rec, *g, world.reach_threshold, true)?;
        }
        if let Some(goals) = world.goal.per_robot() {
            // Each robot's goal, in the robot's colour, with its reach circle.
            rec.log_static(
                "world/goals",
                &rerun::Points2D::new(goals.iter().map(|g| p(*g)))
                    .with_radii([0.12_f32])
                    .with_colors(self.colors.iter().copied()),
            )?;
            rec.log_static(
                "world/goals/threshold",
                &rerun::LineStrips2D::new(goals.iter().map(|g| {
                    circle(*g, world.reach_threshold, 24)
                        .into_iter()
                        .map(p)
                        .collect::<Vec<_>>()
                }))
                .with_radii([0.01_f32])
                .with_colors(self.colors.iter().copied()),
            )?;
        }
        if let Goal::Moving { waypoints, .. } = &world.goal {
            rec.log_static(
                "world/waypoints",
                &rerun::LineStrips2D::new([waypoints.iter().map(|w| p(*w)).collect::<Vec<_>>()])
                    .with_radii([0.03_f32])
                    .with_colors([rerun::Color::from_rgb(230, 150, 150)]),
            )?;
        }
        for (path, name) in [
            ("metrics/cohesion/mean_pairwise_distance", "cohesion"),
            ("metrics/cohesion/ideal_R", "R"),
            ("metrics/connectivity", "connectivity"),
            ("metrics/nearest_obstacle/mean", "mean over robots"),
            ("metrics/nearest_obstacle/min", "closest robot"),
            ("metrics/distance_to_goal/centroid", "centroid to goal"),
            ("metrics/distance_to_goal/threshold_T", "T"),
            ("metrics/contacts/robot_robot", "robot-robot"),
            ("metrics/contacts/robot_obstacle", "robot-obstacle"),
            ("metrics/contacts/started", "started"),
            ("metrics/estimation/strategy/mean", "strategy, mean"),
            ("metrics/estimation/strategy/max", "strategy, max"),
            ("metrics/estimation/position/mean", "position, mean"),
            ("metrics/estimation/position/max", "position, max"),
        ] {
            let mut style = rerun::SeriesLines::new().with_names([name]);
            if name == "R" || name == "T" {
                // Reference lines in grey.
                style = style.with_colors([rerun::Color::from_rgb(150, 150, 150)]);
            }
            rec.log_static(path, &style)?;
        }
        Ok(())
    }

    /// Logs the robots' full paths at the last frame, flushes the recording and renames it
    /// into place (on failure, removes it).
    pub fn finish(&mut self) -> anyhow::Result<PathBuf> {
        if let Err(e) = self.finish_inner() {
            self.abandon();
            return Err(e);
        }
        self.done = true;
        // Dropping the stream writes the file's end.
        drop(std::mem::replace(
            &mut self.rec,
            rerun::RecordingStream::disabled(),
        ));
        if !self.file {
            return Ok(self.dest.clone());
        }
        std::fs::rename(&self.tmp, &self.dest).with_context(|| {
            format!(
                "cannot move recording {} to {}",
                self.tmp.display(),
                self.dest.display()
            )
        })?;
        Ok(self.dest.clone())
    }

    /// The full paths and the final flush.
    fn finish_inner(&mut self) -> anyhow::Result<()> {
        let Some((step, time)) = self.pending.now else {
            return self.flush();
        };
        self.rec.set_time_sequence("step", step as i64);
        self.rec.set_duration_secs("sim_time", time);
        // The reference lines end at the last frame.
        self.constants();
        self.pending.send(&self.rec)?;
        if self.history.len() > 1 {
            let n = self.colors.len();
            self.rec.log(
                "world/paths",
                &rerun::LineStrips2D::new(
                    (0..n).map(|i| self.history.iter().map(|ps| ps[i]).collect::<Vec<_>>()),
                )
                .with_radii([0.015_f32])
                .with_colors(self.colors.iter().copied()),
            )?;
        }
        self.flush()
    }

    /// Writes out what is buffered; an error means the file could not be written (a full
    /// disk, a file-size limit, a vanished directory).
    fn flush(&self) -> anyhow::Result<()> {
        self.rec.flush_blocking().map_err(|e| {
            anyhow::anyhow!(
                "writing the recording {} failed (disk full or file too large?): {e}",
                self.tmp.display()
            )
        })
    }

    /// Drops the recording and deletes its temporary file.
    pub fn abandon(&mut self) {
        if self.done {
            return;
        }
        self.done = true;
        drop(std::mem::replace(
            &mut self.rec,
            rerun::RecordingStream::disabled(),
        ));
        if self.file {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }

    /// The internals of this frame's decisions, made from the previous frame's positions
    /// and neighbour lists: per robot its sensing disk, the point it chose (where the
    /// method has one) and the values its method reports as per-robot series; for the
    /// game, its neighbours' estimated strategies with lines from where they were, and its
    /// cost terms.
    fn log_internals(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        let Some(state) = self.internals.as_mut() else {
            return Ok(());
        };
        let rec = &self.rec;
        if !f.decisions.is_empty() && state.positions.len() == f.decisions.len() {
            for (i, d) in f.decisions.iter().enumerate() {
                let color = self.colors[i];
                let base = format!("world/internals/robot_{i}");
                let from = state.positions[i];
                if let Some(x) = d.strategy {
                    rec.log(
                        format!("{base}/strategy"),
                        &rerun::Points2D::new([p(x)])
                            .with_radii([0.07_f32])
                            .with_colors([color]),
                    )?;
                }
                rec.log(
                    format!("{base}/sensing"),
                    &rerun::LineStrips2D::new([circle(from, world.sensor.range, 48)
                        .into_iter()
                        .map(p)
                        .collect::<Vec<_>>()])
                    .with_radii([0.01_f32])
                    .with_colors([color]),
                )?;
                let series = format!("robots/robot_{i}");
                if let (Some(theta), Some([left, right])) = (f.headings.get(i), f.wheels.get(i)) {
                    for (name, x) in [
                        ("heading_deg", theta.to_degrees()),
                        ("wheels/left", *left),
                        ("wheels/right", *right),
                    ] {
                        rec.log(format!("{series}/{name}"), &rerun::Scalars::single(x))?;
                    }
                }
                if let Some(g) = d.diagnostics::<GameDiagnostics>() {
                    if !g.estimates.is_empty() {
                        let neighbours = state.neighbours.of(i);
                        let pairs: Vec<(Vec2, Vec2)> = neighbours
                            .iter()
                            .zip(&g.estimates)
                            .map(|(&j, e)| (state.positions[j as usize], *e))
                            .collect();
                        rec.log(
                            format!("{base}/estimates"),
                            &rerun::Points2D::new(pairs.iter().map(|(_, e)| p(*e)))
                                .with_radii([0.05_f32])
                                .with_colors([color]),
                        )?;
                        rec.log(
                            format!("{base}/estimate_lines"),
                            &rerun::LineStrips2D::new(pairs.iter().map(|(a, e)| [p(*a), p(*e)]))
                                .with_radii([0.01_f32])
                                .with_colors([color]),
                        )?;
                    }
                    for (name, x) in [
                        ("cost/goal", g.cost_terms[0]),
                        ("cost/cohesion", g.cost_terms[1]),
                        ("cost/obstacle", g.cost_terms[2]),
                    ] {
                        if x.is_finite() {
                            rec.log(format!("{series}/{name}"), &rerun::Scalars::single(x))?;
                        }
                    }
                }
                let errors = crate::metrics::estimation::of_robot(f.estimates, i as u32);
                if !errors.is_empty() {
                    let k = errors.len() as f64;
                    for (name, x) in [
                        (
                            "estimation/strategy_error",
                            errors.iter().map(|e| e.strategy).sum::<f64>() / k,
                        ),
                        (
                            "estimation/position_error",
                            errors.iter().map(|e| e.position).sum::<f64>() / k,
                        ),
                    ] {
                        rec.log(format!("{series}/{name}"), &rerun::Scalars::single(x))?;
                    }
                }
                if let Some(r) = d.report.as_deref() {
                    let mut failed = Ok(());
                    r.values(&mut |name, x| {
                        if x.is_finite() && failed.is_ok() {
                            failed = rec
                                .log(format!("{series}/{name}"), &rerun::Scalars::single(x))
                                .map_err(anyhow::Error::from);
                        }
                    });
                    failed?;
                }
            }
        }
        state.positions = f.positions.to_vec();
        state.neighbours = f.neighbours.clone();
        Ok(())
    }

    /// The mean and max over the robots of each value the method reports (none for a
    /// method that reports nothing), as `metrics/method/<name>/{mean,max}`.
    fn log_reported(&mut self, f: &Frame) {
        // (name, sum, max, count) in the order first met.
        let mut acc: Vec<(&'static str, f64, f64, u32)> = Vec::new();
        for d in f.decisions {
            if let Some(r) = d.report.as_deref() {
                r.values(&mut |name, x| match acc.iter_mut().find(|a| a.0 == name) {
                    Some(a) => {
                        a.1 += x;
                        a.2 = a.2.max(x);
                        a.3 += 1;
                    }
                    None => acc.push((name, x, x, 1)),
                });
            }
        }
        for (name, sum, max, count) in acc {
            let k = match self.reported.iter().position(|r| r.0 == name) {
                Some(k) => k,
                None => {
                    self.reported.push((
                        name,
                        format!("metrics/method/{name}/mean"),
                        format!("metrics/method/{name}/max"),
                    ));
                    self.reported.len() - 1
                }
            };
            let (_, mean_path, max_path) = &self.reported[k];
            for (path, x) in [(mean_path, sum / count as f64), (max_path, max)] {
                if x.is_finite() {
                    self.pending.scalar(path, x);
                }
            }
        }
    }

    /// The constant reference series at the current frame.
    fn constants(&mut self) {
        let (r, t) = self.constants;
        self.scalar("metrics/cohesion/ideal_R", r);
        self.scalar("metrics/distance_to_goal/threshold_T", t);
    }

    /// A metric's value at the current frame (none where it is not finite).
    fn scalar(&mut self, path: &str, x: f64) {
        if x.is_finite() {
            self.pending.scalar(path, x);
        }
    }
}

/// The goal and its threshold circle, static (a fixed goal) or at the current time.
fn log_goal(
    rec: &rerun::RecordingStream,
    goal: Vec2,
    threshold: f64,
    fixed: bool,
) -> anyhow::Result<()> {
    let point = rerun::Points2D::new([p(goal)])
        .with_radii([0.2_f32])
        .with_colors([rerun::Color::from_rgb(220, 30, 30)])
        .with_labels(["goal"]);
    let circle = rerun::LineStrips2D::new([circle(goal, threshold, 48)
        .into_iter()
        .map(p)
        .collect::<Vec<_>>()])
    .with_radii([0.02_f32])
    .with_colors([rerun::Color::from_rgb(220, 30, 30)]);
    if fixed {
        rec.log_static("world/goal", &point)?;
        rec.log_static("world/goal/threshold", &circle)?;
    } else {
        rec.log("world/goal", &point)?;
        rec.log("world/goal/threshold", &circle)?;
    }
    Ok(())
}

impl Drop for Recorder {
    /// A recorder neither finished nor abandoned (a run that never started) leaves no file.
    fn drop(&mut self) {
        self.abandon();
    }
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

impl Recorder {
    fn record_frame(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.set_time_sequence("step", f.step as i64);
        rec.set_duration_secs("sim_time", f.time);
        let pos: Vec<[f32; 2]> = f.positions.iter().map(|v| p(*v)).collect();
        // Colours and radii are static (logged once); a frame carries 8 bytes of position
        // and 8 of velocity arrow per robot. Arrows show the next half second of motion.
        self.pending.frame(f.step, f.time);
        self.pending
            .robots(&pos, f.velocities.iter().map(|v| p(*v * 0.5)));
        if f.step.is_multiple_of(PATH_EVERY) {
            self.history.push(pos.clone());
        }
        self.trail.push_back(pos);
        while self.trail.len() > self.trail_len.max(1) {
            self.trail.pop_front();
        }
        if self.trail_len > 0 {
            let strips = (0..f.positions.len())
                .map(|i| self.trail.iter().map(|ps| ps[i]).collect::<Vec<_>>());
            rec.log(
                "world/trails",
                &rerun::LineStrips2D::new(strips)
                    .with_radii([0.03_f32])
                    .with_colors(self.colors.iter().copied()),
            )?;
        }
        if !f.headings.is_empty() {
            // Differential drive: a triangle in each disk points where the robot faces.
            let r = world.team.radius;
            let marks = f.positions.iter().zip(f.headings).map(|(c, theta)| {
                let corner = |angle: f64, length: f64| {
                    p(c + crate::kinematics::heading_vector(theta + angle) * (r * length))
                };
                let tip = corner(0.0, 0.85);
                let spread = 140_f64.to_radians();
                [tip, corner(spread, 0.6), corner(-spread, 0.6), tip]
            });
            rec.log(
                "world/headings",
                &rerun::LineStrips2D::new(marks)
                    .with_radii([(0.12 * r) as f32])
                    .with_draw_order(40.0)
                    .with_colors([rerun::Color::from_rgb(25, 25, 25)]),
            )?;
        }
        if matches!(world.goal, Goal::Moving { .. }) {
            log_goal(rec, f.goal, world.reach_threshold, false)?;
        }
        // Contacts that began in this step, marked where they happened.
        let marks: Vec<[f32; 2]> = f
            .contacts
            .events
            .iter()
            .map(|e| {
                p(crate::physics::contact_point(
                    e.pair,
                    f.positions,
                    &world.obstacles,
                ))
            })
            .collect();
        let labels: Vec<String> = f
            .contacts
            .events
            .iter()
            .map(|e| {
                format!(
                    "{} ({:.0} mm, {:.2} m/s)",
                    crate::physics::describe_pair(e.pair),
                    e.penetration * 1000.0,
                    e.normal_speed
                )
            })
            .collect();
        // Logged only at frames where contacts began, and cleared at the next frame: most
        // frames carry nothing here.
        if !marks.is_empty() {
            rec.log(
                "world/contacts",
                &rerun::Points2D::new(marks)
                    .with_radii([0.12_f32])
                    .with_colors([rerun::Color::from_rgb(255, 140, 0)])
                    .with_labels(labels),
            )?;
            self.contacts_shown = true;
        } else if self.contacts_shown {
            rec.log("world/contacts", &rerun::Clear::flat())?;
            self.contacts_shown = false;
        }
        self.log_internals(world, f)?;
        let m = &f.metrics;
        self.scalar("metrics/cohesion/mean_pairwise_distance", m.cohesion);
        // The reference lines R and T are constant: a point every FLUSH_EVERY frames (and at
        // the last) draws the same line.
        if f.step.is_multiple_of(FLUSH_EVERY) {
            self.constants();
        }
        self.scalar("metrics/connectivity", m.connectivity);
        if self.has_obstacles {
            self.scalar("metrics/nearest_obstacle/mean", m.nearest_obstacle_mean);
            self.scalar("metrics/nearest_obstacle/min", m.nearest_obstacle_min);
        }
        self.scalar("metrics/distance_to_goal/centroid", m.distance_to_goal);
        self.scalar("metrics/reached", if m.reached { 1.0 } else { 0.0 });
        self.scalar("metrics/mean_speed", m.mean_speed);
        for (name, v) in f.extra {
            self.scalar(&format!("metrics/user/{name}"), *v);
        }
        let c = f.contacts;
        self.scalar("metrics/contacts/robot_robot", c.robot_robot as f64);
        self.scalar("metrics/contacts/robot_obstacle", c.robot_obstacle as f64);
        self.scalar("metrics/contacts/started", c.started as f64);
        self.scalar("metrics/penetration/deepest", c.deepest_penetration);
        self.log_reported(f);
        if let Some(e) = f.estimation() {
            self.scalar("metrics/estimation/strategy/mean", e.strategy_mean);
            self.scalar("metrics/estimation/strategy/max", e.strategy_max);
            self.scalar("metrics/estimation/position/mean", e.position_mean);
            self.scalar("metrics/estimation/position/max", e.position_max);
        }
        // The rows kept go out as columns; a write failure (a full disk) surfaces here,
        // within FLUSH_EVERY frames of it, and ends the run with an error; the partial file
        // is removed.
        if f.step > 0 && f.step.is_multiple_of(FLUSH_EVERY) {
            self.pending.send(&self.rec)?;
            self.last_sent = std::time::Instant::now();
            self.flush()
                .with_context(|| format!("at step {}", f.step))?;
        } else if (self.live && self.last_sent.elapsed() >= LIVE_EVERY)
            || self.pending.positions.len() >= PENDING_POSITIONS_MAX
        {
            // A live view gets the rows at least every LIVE_EVERY of wall time (every
            // frame of a run paced to real time; a fast run's in batches, which cost far
            // less); a large team's rows go out sooner, so they never take much memory.
            self.pending.send(&self.rec)?;
            self.last_sent = std::time::Instant::now();
        }
        Ok(())
    }
}

/// Lower and upper corners of a box holding the start, the goal's path and the obstacles,
/// with a margin.
pub fn extent(world: &World) -> (Vec2, Vec2) {
    let mut lo = Vec2::repeat(f64::INFINITY);
    let mut hi = Vec2::repeat(f64::NEG_INFINITY);
    let mut add = |q: Vec2, r: f64| {
        lo = lo.inf(&(q - Vec2::repeat(r)));
        hi = hi.sup(&(q + Vec2::repeat(r)));
    };
    for q in &world.team.start {
        add(*q, world.team.radius);
    }
    match &world.goal {
        Goal::Fixed(g) => add(*g, world.reach_threshold),
        Goal::Moving { waypoints, .. }
        | Goal::PerRobot {
            goals: waypoints, ..
        } => {
            for w in waypoints {
                add(*w, world.reach_threshold);
            }
        }
    }
    for o in &world.obstacles {
        add(o.center(), o.bounding_radius());
    }
    let margin = 2.0 * world.game.ideal_distance;
    (lo - Vec2::repeat(margin), hi + Vec2::repeat(margin))
}
