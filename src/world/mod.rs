//! World files: loading (RON), validation, and the checked [`World`] everything downstream uses.

mod checks;
pub mod map;
pub mod map_server;
mod obstacles;
pub mod schema;
pub mod set;
mod validate;

use validate::{INSTANCE_ATTEMPTS, check_placement};
pub use validate::{validate, validate_in};

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::controller::Method;
use crate::controller::game::GameParams;
use crate::geom::{Shape, Vec2, v2};
use schema::*;

/// Largest team a world may hold.
pub const MAX_ROBOTS: usize = 100_000;
/// Largest coordinate magnitude, m: physics runs in f32, whose resolution at 10 km is 1 mm.
pub const MAX_COORD: f64 = 1e4;
/// Largest step limit a world may ask for.
pub const MAX_STEPS: u64 = 10_000_000;

/// What went wrong reading a world file.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The file could not be read.
    #[error("{path}: cannot read world file{looked}")]
    Io {
        path: PathBuf,
        /// Where a relative path was looked for (empty for an absolute one).
        looked: String,
        source: std::io::Error,
    },
    /// RON syntax or type error, with its position.
    #[error("{path}:{line}:{col}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        col: usize,
        message: String,
    },
    /// The file parsed but a value is not acceptable.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// A `--set PATH=VALUE` that cannot apply: no such field, or not a number.
    #[error("{path}: --set {field}={}: {message}", crate::text::fmt_num(*value))]
    Setting {
        path: PathBuf,
        field: String,
        value: f64,
        message: String,
    },
}

/// The goal: the team's (fixed, or moving along waypoints), or one per robot.
#[derive(Clone, Debug)]
pub enum Goal {
    Fixed(Vec2),
    Moving {
        waypoints: Vec<Vec2>,
        speed: f64,
    },
    /// Robot i's goal is `goals[i]`, listed or given by `rule` from the start.
    PerRobot {
        goals: Vec<Vec2>,
        rule: GoalRule,
    },
}

/// Where per-robot goals come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GoalRule {
    /// Listed in the world file.
    Listed,
    /// The start reflected through this point.
    Antipodal(Vec2),
    /// The start mirrored across the vertical line at this x.
    MirrorX(f64),
}

impl GoalRule {
    /// The goals this rule gives robots starting at `start` (None for listed goals).
    pub fn apply(&self, start: &[Vec2]) -> Option<Vec<Vec2>> {
        match *self {
            GoalRule::Listed => None,
            GoalRule::Antipodal(c) => Some(start.iter().map(|p| c * 2.0 - p).collect()),
            GoalRule::MirrorX(x) => Some(start.iter().map(|p| v2(2.0 * x - p.x, p.y)).collect()),
        }
    }
}

impl Goal {
    /// Each robot's own goal, when robots have their own.
    pub fn per_robot(&self) -> Option<&[Vec2]> {
        match self {
            Goal::PerRobot { goals, .. } => Some(goals),
            _ => None,
        }
    }

    /// Goal position at simulated time `t` (s), and whether the goal has finished moving;
    /// with per-robot goals, their centroid.
    pub fn at(&self, t: f64) -> (Vec2, bool) {
        match self {
            Goal::Fixed(g) => (*g, true),
            Goal::PerRobot { goals, .. } => (crate::geom::centroid(goals), true),
            Goal::Moving { waypoints, speed } => {
                let mut left = speed * t.max(0.0);
                for w in waypoints.windows(2) {
                    let seg = w[1] - w[0];
                    let len = seg.norm();
                    if left <= len {
                        let f = if len > 0.0 { left / len } else { 0.0 };
                        return (w[0] + seg * f, false);
                    }
                    left -= len;
                }
                (*waypoints.last().unwrap_or(&Vec2::zeros()), true)
            }
        }
    }
}

/// The robots' physical properties.
#[derive(Clone, Debug)]
pub struct Team {
    /// Start positions, one per robot.
    pub start: Vec<Vec2>,
    pub radius: f64,
    pub mass: f64,
    pub max_speed: f64,
    pub max_acceleration: f64,
    /// How the robots move (holonomic unless the world gives them a differential drive).
    pub kinematics: crate::kinematics::Kinematics,
}

/// The robots' range sensor: what sensing, the connectivity metric and the recorder's
/// sensing disks use (sensor noise is a property of a run: [`crate::sim::Builder::noise`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensor {
    /// Sensing distance, m: neighbours and obstacles within it are sensed.
    pub range: f64,
    /// What blocks the line of sight (the world file's `sensor.occlusion`).
    pub occlusion: schema::Occlusion,
    /// Field of view, radians, centred on where the robot faces (`sensor.fov_deg`; 2 pi:
    /// every direction).
    pub fov: f64,
    /// Probability of missing a neighbour at a step (`sensor.dropout`).
    pub dropout: f64,
    /// Control steps by which the neighbours are sensed late (`sensor.latency`).
    pub latency: u64,
    /// Standard deviations of each detection's range, m, and bearing, radians.
    pub range_noise: f64,
    pub bearing_noise: f64,
    /// A LiDAR on every robot (`sensor.lidar`), if any.
    pub lidar: Option<Lidar>,
}

/// A planar LiDAR (`sensor.lidar`): its beams and how obstacles are read from its scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lidar {
    pub rays: u32,
    /// Maximum range, m.
    pub range: f64,
    /// Angular span, radians, centred on where the robot faces.
    pub fov: f64,
    /// Standard deviation of each beam's range, m.
    pub noise: f64,
    /// Sectors of the scan, each giving its nearest obstacle return as an obstacle point.
    pub points: u32,
}

impl Sensor {
    /// Whether the robots sense everything within range (no occlusion, a full field of
    /// view): the paper's model.
    pub fn sees_everything(&self) -> bool {
        !self.limits_view() && self.dropout == 0.0
    }

    /// Whether the line of sight or the field of view hides anything in range.
    pub fn limits_view(&self) -> bool {
        self.occlusion != schema::Occlusion::None || self.fov < std::f64::consts::TAU
    }

    /// Whether detections get range or bearing noise.
    pub fn detection_noise(&self) -> bool {
        self.range_noise > 0.0 || self.bearing_noise > 0.0
    }
}

/// A validated world: every value checked, units SI, angles in radians.
#[derive(Clone, Debug)]
pub struct World {
    pub name: String,
    pub seed: u64,
    pub physics_dt: f64,
    pub control_period: f64,
    /// Physics steps per control step.
    pub substeps: u32,
    pub max_steps: u64,
    pub stop_at_goal: bool,
    pub team: Team,
    pub goal: Goal,
    pub reach_threshold: f64,
    pub obstacles: Vec<Shape>,
    /// Which obstacles are parts of one: `obstacle_groups[k]` is obstacle k's group, shared
    /// by the blocks of one connected component of a map (`sensed: Components`); empty when
    /// every obstacle is its own. The game weighs a group once in its obstacle term.
    pub obstacle_groups: Vec<u32>,
    /// The occupancy maps whose blocks are among `obstacles`, for drawing (shared: a map
    /// can hold millions of cells, and every instance of a world has the same maps).
    pub maps: Vec<std::sync::Arc<map::Layer>>,
    /// The robots' sensor (the world file's `controller.sensing_distance`).
    pub sensor: Sensor,
    /// The method the world names (the command line may replace it).
    pub method: Method,
    pub game: GameParams,
    /// The social force's and the CBF safety filter's parameters (`controller.social_force`,
    /// `controller.cbf`).
    pub method_params: crate::controller::MethodParams,
    /// Ranges of randomised instances.
    pub randomize: Randomize,
    /// The gate line whose crossings are counted ([`crate::navigation`]), if any.
    pub gate: Option<(Vec2, Vec2)>,
    /// The instance this world is (None: the file as written).
    pub instance: Option<u64>,
    /// The files other than the world file that it was made from (its map images), in the
    /// order read: what a result of this world depends on besides the world file's text.
    pub files: Vec<FileRead>,
}

/// A file a world was made from, besides the world file itself.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileRead {
    /// As it was opened (the world file's directory joined with the name the file gives).
    pub path: std::path::PathBuf,
    /// FNV-1a 64 of its bytes ([`crate::files::Fnv1a`]).
    pub hash: u64,
}

/// Checked ranges of randomised instances (see [`schema::RandomizeSpec`]); angles in radians.
#[derive(Clone, Debug, Default)]
pub struct Randomize {
    pub start_offset: Vec2,
    pub start_rotation: f64,
    pub robot_jitter: f64,
    pub obstacle_offset: Vec2,
    pub obstacle_rotation: f64,
    pub goal_offset: Vec2,
}

impl Randomize {
    /// Whether every range is zero: the world has no randomised instances but itself.
    pub fn is_empty(&self) -> bool {
        let zero = |v: Vec2| v.x == 0.0 && v.y == 0.0;
        zero(self.start_offset)
            && self.start_rotation == 0.0
            && self.robot_jitter == 0.0
            && zero(self.obstacle_offset)
            && self.obstacle_rotation == 0.0
            && zero(self.goal_offset)
    }
}

/// A seed for stream `stream` of instance `instance` of a world seeded `seed`: the world's
/// random streams (instance generation, sensor noise, controllers) never share numbers.
pub fn stream_seed(seed: u64, instance: Option<u64>, stream: u64) -> u64 {
    // SplitMix64 finaliser over the combined inputs.
    let mut z =
        seed ^ instance.map_or(0x9e37_79b9_7f4a_7c15, |k| {
            k.wrapping_mul(0xbf58_476d_1ce4_e5b9)
        }) ^ stream.wrapping_mul(0x94d0_49bb_1331_11eb);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The directory of the world file at `path` (map images are read relative to it).
pub(crate) fn dir_of(path: &Path) -> PathBuf {
    path.parent().map(Path::to_path_buf).unwrap_or_default()
}

/// Stream numbers of [`stream_seed`].
pub mod streams {
    pub const INSTANCE: u64 = 1;
    pub const NOISE: u64 = 2;
    pub const CONTROLLER: u64 = 3;
    /// The sensor's dropout draws (`sensor.dropout`).
    pub const DROPOUT: u64 = 4;
    /// The sensor's range and bearing noise (`sensor.range_noise`, `bearing_noise_deg`).
    pub const DETECTION: u64 = 5;
    /// The LiDAR's range noise (`sensor.lidar.noise`).
    pub const LIDAR: u64 = 6;
}

/// Reads, parses and validates the world file at `path`.
pub fn load(path: &Path) -> Result<World, WorldError> {
    load_with_seed(path, None)
}

/// Like [`load`], with the file's seed replaced by `seed` when given.
pub fn load_with_seed(path: &Path, seed: Option<u64>) -> Result<World, WorldError> {
    parse_with_seed(&read_text(path)?, path, seed)
}

/// Reads a world file's text (UTF-8, or an error naming where it stops being so).
pub fn read_text(path: &Path) -> Result<String, WorldError> {
    let text = std::fs::read(path).map_err(|source| WorldError::Io {
        path: path.to_owned(),
        looked: match std::env::current_dir() {
            Ok(dir) if path.is_relative() => format!(
                " (looked in {}: paths are relative to the current directory)",
                dir.display()
            ),
            _ => String::new(),
        },
        source,
    })?;
    String::from_utf8(text).map_err(|e| {
        let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let s = String::from_utf8_lossy(valid);
        let line = 1 + s.matches('\n').count();
        let col = 1 + s.rsplit('\n').next().map_or(0, |l| l.chars().count());
        WorldError::Parse {
            path: path.to_owned(),
            line,
            col,
            message: "the file is not UTF-8 text".into(),
        }
    })
}

/// Parses and validates world-file text; `path` names it in errors and gives the default name.
pub fn parse(text: &str, path: &Path) -> Result<World, WorldError> {
    parse_with_seed(text, path, None)
}

/// Like [`parse`], with the file's seed replaced by `seed` when given.
pub fn parse_with_seed(text: &str, path: &Path, seed: Option<u64>) -> Result<World, WorldError> {
    let mut file = parse_file(text, path)?;
    if let Some(seed) = seed {
        file.seed = seed;
    }
    validate_in(file, &stem(path), &dir_of(path)).map_err(|(field, message)| WorldError::Invalid {
        path: path.to_owned(),
        field,
        message,
    })
}

/// World-file text parsed into its serde types, not yet validated.
pub(crate) fn parse_file(text: &str, path: &Path) -> Result<WorldFile, WorldError> {
    ron::Options::default()
        .from_str(text)
        .map_err(|e| WorldError::Parse {
            path: path.to_owned(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })
}

/// The default world name of the file at `path`: its stem.
pub(crate) fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "world".into())
}

impl World {
    /// Warnings about parameters that are valid but likely not what the author meant.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        let g = &self.game;
        if g.beta3 > 0.0 {
            // beta1 + n beta2 - o beta3 >= 0: a lone robot fails it beyond beta1 / beta3
            // obstacle points.
            let lone = (g.beta1 / g.beta3).floor() as usize;
            // The game counts a group of parts once.
            let counted = match self.obstacle_groups.iter().max() {
                Some(&m) => m as usize + 1,
                None => self.obstacles.len(),
            };
            if counted > lone {
                w.push(format!(
                    "the paper's stability condition beta1 + n beta2 - o beta3 >= 0 can fail: a robot with n neighbours fails it when it senses more than (beta1 + n beta2) / beta3 obstacle points, a lone robot beyond {lone}, and the world has {counted} obstacles",
                ));
            }
        }
        if g.alpha > self.team.max_speed * self.control_period * (1.0 + 1e-9) {
            w.push(format!(
                "alpha = {} m is more than a control period at max speed ({} m): robots cannot reach their strategies in one step",
                g.alpha,
                self.team.max_speed * self.control_period
            ));
        }
        if self.goal_inside_obstacle() {
            w.push("the goal lies inside an obstacle: the team cannot reach it".into());
        }
        w
    }

    /// Whether the (final) goal, or some robot's goal, lies inside an obstacle.
    pub fn goal_inside_obstacle(&self) -> bool {
        let final_goal = [self.goal.at(f64::INFINITY).0];
        let goals = self.goal.per_robot().unwrap_or(&final_goal);
        goals
            .iter()
            .any(|g| self.obstacles.iter().any(|o| o.signed_distance(*g) < 0.0))
    }

    /// Instance `k` of this world: the start, obstacles and goal moved within the world's
    /// `randomize` ranges by draws that depend only on (world file, k). The same for every
    /// method and noise level. Draws that would make robots overlap each other or an
    /// obstacle are redrawn.
    pub fn instance(&self, k: u64) -> Result<World, String> {
        let r = &self.randomize;
        let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(self.seed, Some(k), streams::INSTANCE));
        let sym = |rng: &mut ChaCha8Rng, x: f64| {
            if x > 0.0 {
                rng.random_range(-x..=x)
            } else {
                0.0
            }
        };
        let mut beyond = false;
        for _ in 0..INSTANCE_ATTEMPTS {
            let offset = v2(
                sym(&mut rng, r.start_offset.x),
                sym(&mut rng, r.start_offset.y),
            );
            let rot = sym(&mut rng, r.start_rotation);
            let c = crate::geom::centroid(&self.team.start);
            let start: Vec<Vec2> = self
                .team
                .start
                .iter()
                .map(|p| {
                    let j = v2(sym(&mut rng, r.robot_jitter), sym(&mut rng, r.robot_jitter));
                    c + crate::geom::rotate(p - c, rot) + offset + j
                })
                .collect();
            let obstacles: Vec<Shape> = self
                .obstacles
                .iter()
                .enumerate()
                .map(|(k, o)| {
                    if self.maps.iter().any(|m| m.obstacles.contains(&k)) {
                        // A map's blocks (rectangles on a turned map) stay, as maps do.
                        return o.clone();
                    }
                    let mut offset = || {
                        v2(
                            sym(&mut rng, r.obstacle_offset.x),
                            sym(&mut rng, r.obstacle_offset.y),
                        )
                    };
                    match o {
                        Shape::Disk { center, radius } => Shape::Disk {
                            center: center + offset(),
                            radius: *radius,
                        },
                        Shape::Rect {
                            center,
                            half_extents,
                            angle,
                        } => {
                            let center = center + offset();
                            Shape::Rect {
                                center,
                                half_extents: *half_extents,
                                angle: angle + sym(&mut rng, r.obstacle_rotation),
                            }
                        }
                        // Walls, polygons and maps are the map: no instance moves them (and
                        // they draw nothing from the stream, so the other obstacles' draws
                        // stay as before).
                        Shape::Polygon { .. } | Shape::Wall { .. } | Shape::Block { .. } => {
                            o.clone()
                        }
                    }
                })
                .collect();
            let g = v2(
                sym(&mut rng, r.goal_offset.x),
                sym(&mut rng, r.goal_offset.y),
            );
            let goal = match &self.goal {
                Goal::Fixed(p) => Goal::Fixed(p + g),
                Goal::Moving { waypoints, speed } => Goal::Moving {
                    waypoints: waypoints.iter().map(|w| w + g).collect(),
                    speed: *speed,
                },
                // Rule goals follow the moved start; listed goals move by the offset.
                Goal::PerRobot { goals, rule } => Goal::PerRobot {
                    goals: rule
                        .apply(&start)
                        .unwrap_or_else(|| goals.iter().map(|p| p + g).collect()),
                    rule: *rule,
                },
            };
            // Every moved point within the coordinates' range, or the draw is redrawn.
            let far = |p: &Vec2| p.x.abs() > MAX_COORD || p.y.abs() > MAX_COORD;
            let goal_points: Vec<Vec2> = match &goal {
                Goal::Fixed(p) => vec![*p],
                Goal::Moving { waypoints, .. } => waypoints.clone(),
                Goal::PerRobot { goals, .. } => goals.clone(),
            };
            let moved_obstacles = obstacles.iter().filter_map(|o| match o {
                Shape::Disk { center, .. } | Shape::Rect { center, .. } => Some(*center),
                _ => None,
            });
            if start.iter().chain(&goal_points).any(far) || moved_obstacles.clone().any(|c| far(&c))
            {
                beyond = true;
                continue;
            }
            if check_placement(&start, self.team.radius, &obstacles).is_ok() {
                let mut w = self.clone();
                w.team.start = start;
                w.obstacles = obstacles;
                w.goal = goal;
                w.instance = Some(k);
                return Ok(w);
            }
        }
        Err(format!(
            "world {:?}: no placement of instance {k} within {INSTANCE_ATTEMPTS} draws keeps the robots clear of each other and the obstacles{}; narrow the randomize ranges",
            self.name,
            if beyond {
                format!(" and every point within +-{MAX_COORD} m")
            } else {
                String::new()
            }
        ))
    }

    /// Number of robots.
    pub fn robot_count(&self) -> usize {
        self.team.start.len()
    }

    /// A short human-readable description (used by `gamenav check`).
    pub fn describe(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "world {:?}", self.name);
        let _ = writeln!(
            s,
            "  simulation: physics dt {} s, control period {} s ({} physics steps), at most {} steps ({} s), stop at goal: {}",
            self.physics_dt,
            self.control_period,
            self.substeps,
            self.max_steps,
            self.max_steps as f64 * self.control_period,
            self.stop_at_goal
        );
        let t = &self.team;
        let _ = writeln!(
            s,
            "  team: {} robots, radius {} m, mass {} kg, max speed {} m/s, max acceleration {} m/s^2",
            t.start.len(),
            t.radius,
            t.mass,
            t.max_speed,
            t.max_acceleration
        );
        if let Some(d) = t.kinematics.differential() {
            let heading = match &d.heading {
                crate::kinematics::Heading::TowardsGoal => "towards the goal".to_owned(),
                crate::kinematics::Heading::Angle(a) => format!("{} deg", a.to_degrees()),
                crate::kinematics::Heading::PerRobot(_) => "one per robot".to_owned(),
            };
            let _ = writeln!(
                s,
                "  kinematics: differential drive, wheel base {} m, wheel speed {} m/s, wheel acceleration {} m/s^2, tracked point {} m ahead, {}, heading {heading}",
                d.wheel_base,
                d.max_wheel_speed,
                d.max_wheel_acceleration,
                d.lookahead,
                if d.reverse {
                    "reverses"
                } else {
                    "forward only"
                },
            );
        }
        match &self.goal {
            Goal::Fixed(g) => {
                let _ = writeln!(s, "  goal: fixed at ({}, {})", g.x, g.y);
            }
            Goal::Moving { waypoints, speed } => {
                let _ = writeln!(
                    s,
                    "  goal: moving through {} waypoints at {} m/s",
                    waypoints.len(),
                    speed
                );
            }
            Goal::PerRobot { rule, .. } => {
                let how = match rule {
                    GoalRule::Listed => "listed".to_owned(),
                    GoalRule::Antipodal(c) => format!("antipodal through ({}, {})", c.x, c.y),
                    GoalRule::MirrorX(x) => format!("mirrored across x = {x}"),
                };
                let _ = writeln!(s, "  goal: one per robot, {how}");
            }
        }
        let _ = writeln!(s, "  reach threshold T: {} m", self.reach_threshold);
        // Points, squares and rectangles, polygons, wall segments, map blocks.
        let mut kinds = [0usize; 5];
        for (k, o) in self.obstacles.iter().enumerate() {
            let in_map = self.maps.iter().any(|m| m.obstacles.contains(&k));
            kinds[match o {
                _ if in_map => 4,
                Shape::Disk { .. } => 0,
                Shape::Rect { .. } => 1,
                Shape::Polygon { .. } => 2,
                Shape::Wall { .. } => 3,
                Shape::Block { .. } => 4,
            }] += 1;
        }
        let [disks, rects, polygons, walls, blocks] = kinds;
        let _ = writeln!(
            s,
            "  obstacles: {} ({disks} points, {rects} squares/rectangles, {polygons} polygons, {walls} wall segments, {blocks} map blocks)",
            self.obstacles.len(),
        );
        for (k, m) in self.maps.iter().enumerate() {
            let turn = if m.yaw == 0.0 {
                String::new()
            } else {
                format!(", turned {} deg", crate::text::fmt_num(m.yaw.to_degrees()))
            };
            let unknown = match (m.unknown_cells(), m.unknown_is_obstacle) {
                (0, _) => "no unknown cells".to_owned(),
                (n, true) => format!("{n} unknown cells, obstacles"),
                (n, false) => format!("{n} unknown cells, free"),
            };
            let weighed = if m.grouped {
                "the game weighs each component once"
            } else {
                "the game weighs each block"
            };
            let _ = writeln!(
                s,
                "  map {k}: {} x {} cells at {} m, origin ({}, {}){turn}; {} obstacle cells in {} blocks, {} components ({weighed}); {unknown}",
                m.grid.width,
                m.grid.height,
                m.resolution,
                m.origin.x,
                m.origin.y,
                m.grid.occupied.iter().filter(|o| **o).count(),
                m.obstacles.len(),
                m.components,
            );
        }
        let g = &self.game;
        let _ = writeln!(
            s,
            "  controller: {} (alpha {}, beta1 {}, beta2 {}, beta3 {}, R {}, tau {}, sensing {} m, tolerance {}, at most {} iterations, {:?} actions)",
            self.method,
            g.alpha,
            g.beta1,
            g.beta2,
            g.beta3,
            g.ideal_distance,
            g.tau,
            self.sensor.range,
            g.tolerance,
            g.max_iterations,
            g.action
        );
        let _ = writeln!(
            s,
            "  sensor: range {} m, occlusion {:?}, field of view {} deg",
            self.sensor.range,
            self.sensor.occlusion,
            crate::text::fmt_num(self.sensor.fov.to_degrees())
        );
        let f = &self.sensor;
        if let Some(l) = &f.lidar {
            let _ = writeln!(
                s,
                "  lidar: {} beams over {} deg, range {} m, range noise {} m, obstacles as the nearest return of {} sectors",
                l.rays,
                crate::text::fmt_num(l.fov.to_degrees()),
                l.range,
                l.noise,
                l.points
            );
        }
        if f.dropout > 0.0 || f.latency > 0 || f.detection_noise() {
            let _ = writeln!(
                s,
                "  sensor faults: dropout {}, latency {} steps, range noise {} m, bearing noise {} deg",
                f.dropout,
                f.latency,
                f.range_noise,
                crate::text::fmt_num(f.bearing_noise.to_degrees())
            );
        }
        let r = &self.randomize;
        let _ = writeln!(
            s,
            "  randomize (instances): start offset +-({}, {}) m, rotation +-{} deg, robot jitter +-{} m, obstacle offset +-({}, {}) m, rotation +-{} deg, goal offset +-({}, {}) m",
            r.start_offset.x,
            r.start_offset.y,
            r.start_rotation.to_degrees(),
            r.robot_jitter,
            r.obstacle_offset.x,
            r.obstacle_offset.y,
            r.obstacle_rotation.to_degrees(),
            r.goal_offset.x,
            r.goal_offset.y
        );
        if let Some((a, b)) = self.gate {
            let _ = writeln!(s, "  gate: ({}, {}) to ({}, {})", a.x, a.y, b.x, b.y);
        }
        let _ = write!(s, "  seed: {}", self.seed);
        s
    }
}

/// The built-in methods as the world runs them (here, beside the world they read, so that
/// `controller` never looks up to `world`).
impl crate::controller::Method {
    /// The controller this method runs in `world` (with the world's game parameters,
    /// control period and speed limit). With differential-drive robots, ORCA's agent radius
    /// grows by the tracking law's margin ([`crate::kinematics::orca_margin`]).
    pub fn controller(self, world: &World) -> Box<dyn crate::controller::Controller> {
        use crate::controller::{Base, cbf::CbfFilter, orca};
        let (period, speed) = (world.control_period, world.team.max_speed);
        let accel = world.team.max_acceleration;
        match (self.base, world.team.kinematics.differential()) {
            (Base::Orca, Some(drive)) => {
                let mut params = orca::OrcaParams::for_tau(world.game.tau);
                params.radius += crate::kinematics::orca_margin(drive, period);
                let orca = Box::new(orca::Orca::new(params, period, speed));
                if self.cbf {
                    Box::new(CbfFilter::new(
                        orca,
                        world.method_params.cbf,
                        period,
                        speed,
                        accel,
                    ))
                } else {
                    orca
                }
            }
            _ => self.controller_with(&world.game, &world.method_params, period, speed, accel),
        }
    }
}
