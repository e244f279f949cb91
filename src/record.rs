//! The one module that owns rerun: a recorder fed finished frames.
//!
//! Layout of a recording (entity paths):
//! - `world/robots`: disks of the robots' true radius, one colour per robot, and their
//!   velocity arrows (whose origins the blueprint maps to the disks' positions);
//!   `world/trails` the recent path of each robot;
//! - `world/goal` (and `world/goal/threshold`, the circle of radius T); a moving goal's
//!   `world/waypoints` (static); `world/obstacles/points` and `world/obstacles/areas` (static);
//! - `metrics/...`: every metric as a scalar series.
//!
//! Timelines: `step` (control steps) and `sim_time` (simulated seconds). The world is drawn
//! with y up: `world` carries a static flip of the y axis, since Rerun's 2D views put y down.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anyhow::Context;
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, Grid, Horizontal, SelectionPanel, Spatial2DView, Tabs, TimePanel,
    TimeSeriesView,
};

use crate::geom::{Shape, Vec2, circle};
use crate::sim::{Frame, Observer};
use crate::world::{Goal, World};

/// Name of the recording property that holds the [`RunSpec`] (under `__properties`).
pub const RUN_PROPERTY: &str = "gamenav_run";

/// What a recording holds to be re-run exactly: the world file's text and hash, the run's
/// choices, and the build that made it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunSpec {
    /// The world file as given on the command line.
    pub world_file: String,
    /// Its text, whole.
    pub world_text: String,
    /// FNV-1a 64 of the text, hex.
    pub world_hash: String,
    /// `--seed`, if it replaced the file's.
    pub seed: Option<u64>,
    /// `--instance`, if a randomised instance ran.
    pub instance: Option<u64>,
    pub method: String,
    pub noise: f64,
    /// `--steps`, if it replaced the world's limit.
    pub steps: Option<u64>,
    pub gamenav_version: String,
    pub git_revision: String,
}

/// FNV-1a, 64 bits.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl RunSpec {
    /// The spec of a run of the world file `world_file` (text `world_text`).
    pub fn new(
        world_file: &Path,
        world_text: &str,
        seed: Option<u64>,
        instance: Option<u64>,
        method: crate::controller::Method,
        noise: f64,
        steps: Option<u64>,
    ) -> Self {
        Self {
            world_file: world_file.display().to_string(),
            world_text: world_text.to_owned(),
            world_hash: format!("{:016x}", fnv1a(world_text.as_bytes())),
            seed,
            instance,
            method: method.name().to_owned(),
            noise,
            steps,
            gamenav_version: env!("CARGO_PKG_VERSION").to_owned(),
            git_revision: env!("GAMENAV_GIT_REVISION").to_owned(),
        }
    }

    /// A short Markdown description, for the Viewer.
    fn markdown(&self) -> String {
        format!(
            "# gamenav run\n\n| | |\n|---|---|\n| world file | `{}` |\n| world hash (FNV-1a 64) | `{}` |\n| seed | {} |\n| instance | {} |\n| method | {} |\n| noise | {} |\n| step limit | {} |\n| gamenav | {} ({}) |\n\nReplay: `gamenav run --reproduce THIS.rrd`\n",
            self.world_file,
            self.world_hash,
            self.seed.map_or("the file's".into(), |s| s.to_string()),
            self.instance
                .map_or("the file as written".into(), |k| k.to_string()),
            self.method,
            self.noise,
            self.steps.map_or("the world's".into(), |s| s.to_string()),
            self.gamenav_version,
            self.git_revision
        )
    }
}

/// Reads the [`RunSpec`] back from a recording gamenav wrote.
pub fn read_run_spec(path: &Path) -> anyhow::Result<RunSpec> {
    use arrow::array::{Array, ListArray, StringArray};
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot open recording {}", path.display()))?;
    let messages = re_log_encoding::DecoderApp::decode_eager(std::io::BufReader::new(file))
        .with_context(|| format!("{} is not a Rerun recording", path.display()))?;
    let wanted = format!("/__properties/{RUN_PROPERTY}");
    for msg in messages {
        let msg = msg.with_context(|| format!("{}: damaged recording", path.display()))?;
        let re_log_types::LogMsg::ArrowMsg(_, arrow_msg) = msg else {
            continue;
        };
        let batch = &arrow_msg.batch;
        let entity = batch.schema().metadata().get("rerun:entity_path").cloned();
        if entity.as_deref() != Some(wanted.as_str()) {
            continue;
        }
        for (field, column) in batch.schema().fields().iter().zip(batch.columns()) {
            if !field.name().ends_with(":text") {
                continue;
            }
            let Some(list) = column.as_any().downcast_ref::<ListArray>() else {
                continue;
            };
            let values = list.values();
            if let Some(text) = values.as_any().downcast_ref::<StringArray>()
                && !text.is_empty()
            {
                return ron::from_str(text.value(0)).with_context(|| {
                    format!("{}: unreadable gamenav run properties", path.display())
                });
            }
        }
    }
    anyhow::bail!(
        "{} holds no gamenav run properties (not written by gamenav, or by a version before --reproduce)",
        path.display()
    )
}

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
}

impl RecordOptions {
    /// The defaults for a team of `robots`: trails and internals for small teams.
    pub fn for_team(robots: usize) -> Self {
        Self {
            trail: default_trail(robots),
            internals: robots <= INTERNALS_MAX_ROBOTS,
            spec: None,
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
    series: Vec<(&'static str, Series)>,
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
    fn scalar(&mut self, path: &'static str, x: f64) {
        let Some((step, time)) = self.now else {
            return;
        };
        let k = match self.series.iter().position(|(p, _)| *p == path) {
            Some(k) => k,
            None => {
                self.series.push((path, Series::default()));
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
                    *path,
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

/// Robot positions kept for sending at most (2 MB; 26 frames of 10,000 robots).
const PENDING_POSITIONS_MAX: usize = 1 << 18;

/// Frames between the samples of the full paths logged at the last frame.
const PATH_EVERY: u64 = 5;

fn p(v: Vec2) -> [f32; 2] {
    [v.x as f32, v.y as f32]
}

/// A distinct colour per robot (golden-ratio hues).
pub fn robot_color(i: usize) -> rerun::Color {
    let h = (i as f64 * 0.618_033_988_75).fract() * 6.0;
    let (s, v) = (0.65, 0.9);
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to = |u: f64| ((u + m) * 255.0).round() as u8;
    rerun::Color::from_rgb(to(r), to(g), to(b))
}

/// The Viewer layout: the world beside the team metrics first; the game's internals in
/// second tabs (the world with every robot's strategy, estimates and sensing disk, and the
/// robots' cost terms), hidden until their tab is opened.
pub fn blueprint() -> Blueprint {
    let plot = |title: &str, origin: &str| TimeSeriesView::new(title).with_origin(origin).into();
    // The robots' velocity arrows start at the robots: their origins are the robots'
    // positions, mapped in the viewer rather than written twice per frame.
    let robots = || {
        use rerun::blueprint::VisualizableArchetype as _;
        [
            rerun::Points2D::update_fields().visualizer(),
            rerun::Arrows2D::update_fields()
                .visualizer()
                .with_mappings([
                    rerun::blueprint::components::VisualizerComponentMapping::from(
                        rerun::blueprint::VisualizerComponentMapping::new_source_component(
                            "Arrows2D:origins",
                            "Points2D:positions",
                        ),
                    ),
                ]),
        ]
    };
    Blueprint::new(
        Horizontal::new([
            Tabs::new([
                Spatial2DView::new("World")
                    .with_origin("/")
                    .with_contents(["+ /world/**", "- /world/internals/**"])
                    .with_overrides("world/robots", robots())
                    .into(),
                Spatial2DView::new("World + game internals")
                    .with_origin("/")
                    .with_contents(["+ /world/**"])
                    .with_overrides("world/robots", robots())
                    .into(),
            ])
            .into(),
            Tabs::new([
                Grid::new([
                    plot("Cohesion: mean pairwise distance (m)", "/metrics/cohesion"),
                    plot("Connectivity: 100·λ2/N (%)", "/metrics/connectivity"),
                    plot("Nearest obstacle (m)", "/metrics/nearest_obstacle"),
                    plot("Distance to goal (m)", "/metrics/distance_to_goal"),
                    plot("Contacts (pairs)", "/metrics/contacts"),
                    plot("Game iterations", "/metrics/game"),
                ])
                .with_grid_columns(2)
                .with_name("Team metrics")
                .into(),
                TimeSeriesView::new("Robots: cost terms, Nash residual, iterations")
                    .with_origin("/robots")
                    .into(),
            ])
            .into(),
        ])
        .with_column_shares([0.55, 0.45]),
    )
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
    .with_time_panel(
        TimePanel::new()
            .with_state(PanelState::Expanded)
            .with_timeline("step")
            .with_play_state(PlayState::Following),
    )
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
    /// Opens the temporary file beside `dest` and logs the static parts of `world`.
    pub fn create(dest: &Path, world: &World, options: &RecordOptions) -> anyhow::Result<Self> {
        let trail_len = options.trail;
        let tmp = temp_path(dest);
        let rec = rerun::RecordingStreamBuilder::new("gamenav")
            .with_blueprint(blueprint())
            .save(&tmp)
            .with_context(|| format!("cannot write recording {}", tmp.display()))?;
        // The recording's clocks are `step` and `sim_time`; the wall clock of each log call
        // (`log_time`) would add 8 bytes to every row and say nothing about the run.
        rec.set_log_time_enabled(false);
        let n = world.robot_count();
        let r = Self {
            rec,
            tmp,
            dest: dest.to_owned(),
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
        };
        // The static parts are written before the run starts (also a first check that the
        // file can be written), not encoded by Rerun's threads while the run's own threads
        // are busy.
        if let Err(e) = r
            .log_static(world, options.spec.as_ref())
            .and_then(|()| r.flush())
        {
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
        let (disks, areas): (Vec<&Shape>, Vec<&Shape>) = world
            .obstacles
            .iter()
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
                        .map(|o| o.outline(4).into_iter().map(p).collect::<Vec<_>>()),
                )
                .with_radii([0.06_f32])
                .with_colors([blue]),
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
            ("metrics/game/iterations_mean", "mean"),
            ("metrics/game/iterations_max", "max"),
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
    /// into place.
    pub fn finish(mut self) -> anyhow::Result<PathBuf> {
        match self.finish_inner() {
            Ok(()) => {}
            Err(e) => {
                self.abandon();
                return Err(e);
            }
        }
        let Self { rec, tmp, dest, .. } = self;
        drop(rec);
        std::fs::rename(&tmp, &dest).with_context(|| {
            format!(
                "cannot move recording {} to {}",
                tmp.display(),
                dest.display()
            )
        })?;
        Ok(dest)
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
    pub fn abandon(self) {
        let Self { rec, tmp, .. } = self;
        drop(rec);
        let _ = std::fs::remove_file(tmp);
    }

    /// The game's internals of this frame's decisions, made from the previous frame's
    /// positions and neighbour lists: per robot its strategy, its neighbours' estimated
    /// strategies with lines from where they were, its sensing disk, and as scalars its cost
    /// terms, Nash residual and iterations.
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
                rec.log(
                    format!("{base}/strategy"),
                    &rerun::Points2D::new([p(d.strategy)])
                        .with_radii([0.07_f32])
                        .with_colors([color]),
                )?;
                let neighbours = state.neighbours.of(i);
                let pairs: Vec<(Vec2, Vec2)> = neighbours
                    .iter()
                    .zip(&d.diagnostics.estimates)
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
                rec.log(
                    format!("{base}/sensing"),
                    &rerun::LineStrips2D::new([circle(from, world.game.sensing_distance, 48)
                        .into_iter()
                        .map(p)
                        .collect::<Vec<_>>()])
                    .with_radii([0.01_f32])
                    .with_colors([color]),
                )?;
                let g = &d.diagnostics;
                let series = format!("robots/robot_{i}");
                for (name, x) in [
                    ("cost/goal", g.cost_terms[0]),
                    ("cost/cohesion", g.cost_terms[1]),
                    ("cost/obstacle", g.cost_terms[2]),
                    ("nash_residual", g.nash_residual),
                    ("iterations", g.iterations as f64),
                ] {
                    if x.is_finite() {
                        rec.log(format!("{series}/{name}"), &rerun::Scalars::single(x))?;
                    }
                }
            }
        }
        state.positions = f.positions.to_vec();
        state.neighbours = f.neighbours.clone();
        Ok(())
    }

    /// The constant reference series at the current frame.
    fn constants(&mut self) {
        let (r, t) = self.constants;
        self.scalar("metrics/cohesion/ideal_R", r);
        self.scalar("metrics/distance_to_goal/threshold_T", t);
    }

    /// A metric's value at the current frame (none where it is not finite).
    fn scalar(&mut self, path: &'static str, x: f64) {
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

impl Observer for Recorder {
    /// Only the game-internals layer draws the estimates.
    fn wants_estimates(&self) -> bool {
        self.internals.is_some()
    }

    fn on_frame(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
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
        if matches!(world.goal, Goal::Moving { .. }) {
            log_goal(rec, f.goal, world.reach_threshold, false)?;
        }
        // Contacts that began in this step, marked where they happened.
        let marks: Vec<[f32; 2]> = f
            .contacts
            .events
            .iter()
            .map(|e| match e.pair {
                crate::physics::ContactPairId::Robots(i, j) => {
                    p((f.positions[i as usize] + f.positions[j as usize]) / 2.0)
                }
                crate::physics::ContactPairId::RobotObstacle(i, k) => {
                    p(world.obstacles[k as usize].nearest_boundary_point(f.positions[i as usize]))
                }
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
        let c = f.contacts;
        self.scalar("metrics/contacts/robot_robot", c.robot_robot as f64);
        self.scalar("metrics/contacts/robot_obstacle", c.robot_obstacle as f64);
        self.scalar("metrics/contacts/started", c.started as f64);
        self.scalar("metrics/penetration/deepest", c.deepest_penetration);
        if !f.decisions.is_empty() {
            let n = f.decisions.len() as f64;
            let it: Vec<u32> = f
                .decisions
                .iter()
                .map(|d| d.diagnostics.iterations)
                .collect();
            self.scalar(
                "metrics/game/iterations_mean",
                it.iter().map(|&x| x as f64).sum::<f64>() / n,
            );
            self.scalar(
                "metrics/game/iterations_max",
                it.iter().copied().max().unwrap_or(0) as f64,
            );
            let residual = f
                .decisions
                .iter()
                .map(|d| d.diagnostics.nash_residual)
                .fold(0.0, f64::max);
            self.scalar("metrics/nash_residual_max", residual);
        }
        // The rows kept go out as columns; a write failure (a full disk) surfaces here,
        // within FLUSH_EVERY frames of it, and ends the run with an error; the partial file
        // is removed.
        if f.step > 0 && f.step.is_multiple_of(FLUSH_EVERY) {
            self.pending.send(&self.rec)?;
            self.flush()
                .with_context(|| format!("at step {}", f.step))?;
        } else if self.pending.positions.len() >= PENDING_POSITIONS_MAX {
            // A large team's rows go out sooner, so they never take much memory.
            self.pending.send(&self.rec)?;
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

/// One series of `curves.rrd`: the mean of a metric over an evaluation's runs of one world
/// and configuration, per step, with its 95% confidence band.
pub struct CurveSeries {
    pub world: String,
    pub metric: &'static str,
    /// Entity-path-safe configuration name (`game`, `game_noise0.1`, ...).
    pub config: String,
    /// (step, mean, CI half-width).
    pub points: Vec<(u64, f64, f64)>,
    /// The configuration's index: its colour, the same in every plot.
    pub color: usize,
}

/// Writes an evaluation's curves as a recording: `curves/<world>/<metric>/<config>` (the
/// mean) with `/ci_low` and `/ci_high` beside it, on the `step` timeline; one plot per world
/// and metric. Written to a temporary file and renamed into place.
pub fn write_curves(
    dest: &Path,
    worlds: &[String],
    metrics: &[&str],
    series: &[CurveSeries],
) -> anyhow::Result<()> {
    let tmp = temp_path(dest);
    let views: Vec<rerun::blueprint::ContainerLike> = worlds
        .iter()
        .flat_map(|w| {
            metrics.iter().map(move |m| {
                TimeSeriesView::new(format!("{w}: {m}"))
                    .with_origin(format!("/curves/{w}/{m}"))
                    .into()
            })
        })
        .collect();
    let blueprint = Blueprint::new(Grid::new(views).with_grid_columns(metrics.len() as u32))
        .with_time_panel(TimePanel::new().with_timeline("step"));
    let rec = rerun::RecordingStreamBuilder::new("gamenav-eval")
        .with_blueprint(blueprint)
        .save(&tmp)
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    let result = (|| -> anyhow::Result<()> {
        rec.send_recording_name("gamenav evaluation curves")?;
        for s in series {
            let base = format!("curves/{}/{}/{}", s.world, s.metric, s.config);
            let color = robot_color(s.color);
            rec.log_static(
                base.as_str(),
                &rerun::SeriesLines::new()
                    .with_names([s.config.as_str()])
                    .with_colors([color])
                    .with_widths([2.0_f32]),
            )?;
            for band in ["ci_low", "ci_high"] {
                rec.log_static(
                    format!("{base}/{band}"),
                    &rerun::SeriesLines::new()
                        .with_names([format!("{} {band}", s.config)])
                        .with_colors([color])
                        .with_widths([0.5_f32]),
                )?;
            }
            // One column per series: a chunk each, not a row per step.
            let points: Vec<&(u64, f64, f64)> = s
                .points
                .iter()
                .filter(|(_, m, h)| m.is_finite() && h.is_finite())
                .collect();
            let steps = || {
                rerun::TimeColumn::new_sequence("step", points.iter().map(|(k, _, _)| *k as i64))
            };
            for (path, values) in [
                (
                    base.clone(),
                    points.iter().map(|(_, m, _)| *m).collect::<Vec<f64>>(),
                ),
                (
                    format!("{base}/ci_low"),
                    points.iter().map(|(_, m, h)| m - h).collect(),
                ),
                (
                    format!("{base}/ci_high"),
                    points.iter().map(|(_, m, h)| m + h).collect(),
                ),
            ] {
                rec.send_columns(
                    path,
                    [steps()],
                    rerun::Scalars::new(values).columns_of_unit_batches()?,
                )?;
            }
        }
        rec.flush_blocking()
            .map_err(|e| anyhow::anyhow!("cannot flush {}: {e}", tmp.display()))?;
        Ok(())
    })();
    drop(rec);
    match result {
        Ok(()) => std::fs::rename(&tmp, dest)
            .with_context(|| format!("cannot move {} to {}", tmp.display(), dest.display())),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}
