//! The static scene: the recording's name and run description, the world's frame, bounds,
//! obstacles and maps, the robots' colours, the goals and the series' styles.

use super::{RUN_PROPERTY, Recorder, RunSpec, p};
use crate::geom::{Shape, Vec2, circle};
use crate::world::{Goal, World};

impl Recorder {
    pub(super) fn log_static(&self, world: &World, spec: Option<&RunSpec>) -> anyhow::Result<()> {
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
        let in_map = |k: usize| world.maps.iter().any(|m| m.obstacles.contains(&k));
        let (disks, areas): (Vec<&Shape>, Vec<&Shape>) = world
            .obstacles
            .iter()
            .enumerate()
            .filter(|(k, o)| !matches!(o, Shape::Block { .. }) && !in_map(*k))
            .map(|(_, o)| o)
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
            // The image's pixel (u, v) at origin + R(yaw) (u r, (h - v) r): scaled, turned
            // about the map's origin, moved there.
            let (r, h) = (layer.resolution, layer.grid.height as f64);
            let (sin, cos) = layer.yaw.sin_cos();
            let top = layer.origin + Vec2::new(-sin * h * r, cos * h * r);
            let path = format!("world/obstacles/maps/{k}");
            rec.log_static(
                path.as_str(),
                &rerun::Transform3D::from_translation_rotation_scale(
                    [top.x as f32, top.y as f32, 0.0],
                    rerun::RotationAxisAngle::new(
                        [0.0, 0.0, 1.0],
                        rerun::Angle::from_radians(layer.yaw as f32),
                    ),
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
}

/// The goal and its threshold circle, static (a fixed goal) or at the current time.
pub(super) fn log_goal(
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
