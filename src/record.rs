//! The one module that owns rerun: a recorder fed finished frames.
//!
//! Layout of a recording (entity paths):
//! - `world/robots`: disks of the robots' true radius, one colour per robot;
//!   `world/velocities` arrows; `world/trails` the recent path of each robot;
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
    Blueprint, BlueprintPanel, Grid, Horizontal, SelectionPanel, Spatial2DView, TimePanel,
    TimeSeriesView,
};

use crate::geom::{Shape, Vec2, circle};
use crate::sim::{Frame, Observer};
use crate::world::{Goal, World};

/// How many past frames a trail shows.
pub const DEFAULT_TRAIL: usize = 60;

/// Teams up to this size get trails by default: a trail re-logs its last frames every frame
/// (8 bytes per robot per trail frame), which a paper-size team can afford and a swarm
/// cannot (and would not show legibly).
pub const TRAIL_MAX_ROBOTS: usize = 50;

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
    last: Option<(u64, f64)>,
}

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

/// The Viewer layout: the world beside the metric plots.
pub fn blueprint() -> Blueprint {
    let plot = |title: &str, origin: &str| TimeSeriesView::new(title).with_origin(origin).into();
    Blueprint::new(
        Horizontal::new([
            Spatial2DView::new("World")
                .with_origin("/")
                .with_contents(["+ /world/**"])
                .into(),
            Grid::new([
                plot("Cohesion: mean pairwise distance (m)", "/metrics/cohesion"),
                plot("Connectivity: 100·λ2/N (%)", "/metrics/connectivity"),
                plot("Nearest obstacle (m)", "/metrics/nearest_obstacle"),
                plot("Distance to goal (m)", "/metrics/distance_to_goal"),
                plot("Contacts (pairs)", "/metrics/contacts"),
                plot("Game iterations", "/metrics/game"),
            ])
            .with_grid_columns(2)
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
    pub fn create(dest: &Path, world: &World, trail_len: usize) -> anyhow::Result<Self> {
        let tmp = temp_path(dest);
        let rec = rerun::RecordingStreamBuilder::new("gamenav")
            .with_blueprint(blueprint())
            .save(&tmp)
            .with_context(|| format!("cannot write recording {}", tmp.display()))?;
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
            last: None,
        };
        if let Err(e) = r.log_static(world) {
            r.abandon();
            return Err(e);
        }
        Ok(r)
    }

    fn log_static(&self, world: &World) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.send_recording_name(format!("gamenav: {}", world.name))?;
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
            "world/velocities",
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
    pub fn finish(self) -> anyhow::Result<PathBuf> {
        if let Some((step, time)) = self.last
            && self.history.len() > 1
        {
            self.rec.set_time_sequence("step", step as i64);
            self.rec.set_duration_secs("sim_time", time);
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
        self.rec
            .flush_blocking()
            .map_err(|e| anyhow::anyhow!("cannot flush recording {}: {e}", self.tmp.display()))?;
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

    /// Drops the recording and deletes its temporary file.
    pub fn abandon(self) {
        let Self { rec, tmp, .. } = self;
        drop(rec);
        let _ = std::fs::remove_file(tmp);
    }

    fn scalar(&self, path: &str, x: f64) -> anyhow::Result<()> {
        if x.is_finite() {
            self.rec.log(path, &rerun::Scalars::single(x))?;
        }
        Ok(())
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
    fn on_frame(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.set_time_sequence("step", f.step as i64);
        rec.set_duration_secs("sim_time", f.time);
        let pos: Vec<[f32; 2]> = f.positions.iter().map(|v| p(*v)).collect();
        // Colours and radii are static (logged once); a frame carries 8 bytes of position
        // and 16 of velocity arrow per robot.
        rec.log(
            "world/robots",
            &rerun::Points2D::update_fields().with_positions(pos.iter().copied()),
        )?;
        rec.log(
            "world/velocities",
            // Arrows show the next half second of motion.
            &rerun::Arrows2D::update_fields()
                .with_vectors(f.velocities.iter().map(|v| p(*v * 0.5)))
                .with_origins(pos.iter().copied()),
        )?;
        if f.step.is_multiple_of(PATH_EVERY) {
            self.history.push(pos.clone());
        }
        self.last = Some((f.step, f.time));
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
        rec.log(
            "world/contacts",
            &rerun::Points2D::new(marks)
                .with_radii([0.12_f32])
                .with_colors([rerun::Color::from_rgb(255, 140, 0)])
                .with_labels(labels),
        )?;
        let m = &f.metrics;
        self.scalar("metrics/cohesion/mean_pairwise_distance", m.cohesion)?;
        self.scalar("metrics/cohesion/ideal_R", world.game.ideal_distance)?;
        self.scalar("metrics/connectivity", m.connectivity)?;
        if self.has_obstacles {
            self.scalar("metrics/nearest_obstacle/mean", m.nearest_obstacle_mean)?;
            self.scalar("metrics/nearest_obstacle/min", m.nearest_obstacle_min)?;
        }
        self.scalar("metrics/distance_to_goal/centroid", m.distance_to_goal)?;
        self.scalar(
            "metrics/distance_to_goal/threshold_T",
            world.reach_threshold,
        )?;
        self.scalar("metrics/reached", if m.reached { 1.0 } else { 0.0 })?;
        self.scalar("metrics/mean_speed", m.mean_speed)?;
        let c = f.contacts;
        self.scalar("metrics/contacts/robot_robot", c.robot_robot as f64)?;
        self.scalar("metrics/contacts/robot_obstacle", c.robot_obstacle as f64)?;
        self.scalar("metrics/contacts/started", c.started as f64)?;
        self.scalar("metrics/penetration/deepest", c.deepest_penetration)?;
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
            )?;
            self.scalar(
                "metrics/game/iterations_max",
                it.iter().copied().max().unwrap_or(0) as f64,
            )?;
            let residual = f
                .decisions
                .iter()
                .map(|d| d.diagnostics.nash_residual)
                .fold(0.0, f64::max);
            self.scalar("metrics/nash_residual_max", residual)?;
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
