//! The world file's serde types: they mirror the RON text one to one.
//!
//! Every struct denies unknown fields; every field is either required or carries a
//! `#[serde(default)]` whose value is documented here and in docs/world-schema.md. Validation
//! (`super::validate`) turns a [`WorldFile`] into a checked [`super::World`].

use serde::{Deserialize, Serialize};

use crate::controller::game::GameParams;

/// A 2D point or vector in a world file: `(x, y)`, metres.
pub type P2 = (f64, f64);

/// Top level of a world file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, rename = "World")]
pub struct WorldFile {
    /// Display name; defaults to the file stem.
    #[serde(default)]
    pub name: String,
    /// Seed of the world's random streams (formation jitter). Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Time stepping.
    pub simulation: SimulationSpec,
    /// The robots.
    pub team: TeamSpec,
    /// Where the team goes.
    pub goal: GoalSpec,
    /// The team has reached the goal when its centroid is closer than this (T in the paper), m.
    pub reach_threshold: f64,
    /// Fixed obstacles. Default: none.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// The controller every robot runs.
    pub controller: ControllerSpec,
    /// How instances of this world vary (`gamenav run --instance K`, `gamenav eval`).
    /// Default: no variation.
    #[serde(default)]
    pub randomize: RandomizeSpec,
    /// A gate line, `[(x0, y0), (x1, y1)]` (a door, a hallway's cross-section): the robots
    /// that cross it and the flow rate through it are measured. Default: none (`[]`).
    #[serde(default)]
    pub gate: Vec<P2>,
    /// What the robots' sensors see within their range (`controller.sensing_distance`).
    /// Default: everything in range, in every direction, through obstacles (the paper's
    /// model).
    #[serde(default)]
    pub sensor: SensorSpec,
}

/// The robots' sensing beyond its range: line of sight and field of view.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// What blocks the line of sight to a neighbour or an obstacle point. Default `None`.
    #[serde(default)]
    pub occlusion: Occlusion,
    /// Field of view, degrees, centred on where the robot faces (its heading with a
    /// differential drive; its direction of motion, or towards its goal when nearly
    /// still, for a holonomic robot). Default 360: every direction.
    #[serde(default = "full_circle")]
    pub fov_deg: f64,
    /// Probability that a robot misses, at a step, a neighbour it would otherwise sense
    /// (each robot, neighbour and step its own draw). Default 0.
    #[serde(default)]
    pub dropout: f64,
    /// A robot senses its neighbours as they were this many control steps ago (its own
    /// state and the fixed obstacles are current). Default 0.
    #[serde(default)]
    pub latency: u64,
    /// Standard deviation of each detection's range (neighbours and obstacle points), m.
    /// Default 0.
    #[serde(default)]
    pub range_noise: f64,
    /// Standard deviation of each detection's bearing, degrees. Default 0.
    #[serde(default)]
    pub bearing_noise_deg: f64,
    /// A LiDAR on every robot. Default: none (`rays: 0`).
    #[serde(default)]
    pub lidar: LidarSpec,
}

/// A planar LiDAR: `rays` beams spread evenly over `fov_deg` about where the robot faces,
/// each returning the range to the first obstacle or robot within `range`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LidarSpec {
    /// Beams per scan (0: no LiDAR). Default 0.
    #[serde(default)]
    pub rays: u32,
    /// Maximum range, m. Default 5.
    #[serde(default = "lidar_range")]
    pub range: f64,
    /// Angular span, degrees, centred on where the robot faces. Default 360.
    #[serde(default = "full_circle")]
    pub fov_deg: f64,
    /// Standard deviation of each beam's range, m. Default 0.
    #[serde(default)]
    pub noise: f64,
    /// The obstacles a robot senses from its scan: the nearest obstacle return in each of
    /// this many equal sectors of the scan. Default 16.
    #[serde(default = "lidar_points")]
    pub points: u32,
}

fn lidar_range() -> f64 {
    5.0
}

fn lidar_points() -> u32 {
    16
}

impl Default for LidarSpec {
    fn default() -> Self {
        Self {
            rays: 0,
            range: lidar_range(),
            fov_deg: full_circle(),
            noise: 0.0,
            points: lidar_points(),
        }
    }
}

fn full_circle() -> f64 {
    360.0
}

impl Default for SensorSpec {
    fn default() -> Self {
        Self {
            occlusion: Occlusion::None,
            fov_deg: full_circle(),
            dropout: 0.0,
            latency: 0,
            range_noise: 0.0,
            bearing_noise_deg: 0.0,
            lidar: LidarSpec::default(),
        }
    }
}

/// What blocks a robot's line of sight ([`SensorSpec::occlusion`]).
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
pub enum Occlusion {
    /// Nothing: robots sense through walls and map cells (the paper's model).
    #[default]
    None,
    /// The obstacles (points, boxes, polygons, walls, map cells).
    Obstacles,
    /// The obstacles and the other robots' disks.
    ObstaclesAndRobots,
}

/// Ranges of the randomised instances: each offset is drawn uniformly in [-x, x] x [-y, y].
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RandomizeSpec {
    /// Offset of the whole starting formation, m. Default (0, 0).
    #[serde(default)]
    pub start_offset: P2,
    /// Rotation of the starting formation about its centroid, up to this many degrees either
    /// way. Default 0.
    #[serde(default)]
    pub start_rotation_deg: f64,
    /// Extra offset of each robot, up to this many metres in x and y. Default 0.
    #[serde(default)]
    pub robot_jitter: f64,
    /// Offset of each obstacle, m. Default (0, 0).
    #[serde(default)]
    pub obstacle_offset: P2,
    /// Rotation of each square or rectangle, up to this many degrees either way. Default 0.
    #[serde(default)]
    pub obstacle_rotation_deg: f64,
    /// Offset of the goal (every waypoint of a moving goal by the same amount), m.
    /// Default (0, 0).
    #[serde(default)]
    pub goal_offset: P2,
}

/// Time stepping.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Physics step, s.
    pub physics_dt: f64,
    /// Control period (one game per robot, one recorded frame), s; a multiple of `physics_dt`.
    pub control_period: f64,
    /// Step limit: the run ends after this many control steps.
    pub max_steps: u64,
    /// End the run at the first step the goal is reached. Default true.
    #[serde(default = "yes")]
    pub stop_at_goal: bool,
    /// Accept a tau below the robots' diameter (constraints that let robots overlap), to
    /// study collisions on purpose. Default false.
    #[serde(default)]
    pub allow_collisions: bool,
}

/// The robots: identical disks.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TeamSpec {
    /// Start positions.
    pub start: StartSpec,
    /// Disk radius, m.
    pub radius: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Speed limit of the velocity target, m/s.
    pub max_speed: f64,
    /// Actuator limit: the largest acceleration the drive applies, m/s^2. With
    /// differential drive, the tyres' grip: the largest acceleration their friction gives
    /// the body, forwards or sideways (a contact that pushes harder shoves the robot).
    pub max_acceleration: f64,
    /// How the robots move: `Holonomic` (default: in any direction at once) or
    /// `DifferentialDrive(...)`.
    #[serde(default)]
    pub kinematics: KinematicsSpec,
}

/// How the robots move.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum KinematicsSpec {
    /// In any direction at once: the velocity target is the body's.
    #[default]
    Holonomic,
    /// Two wheels on an axle through the disk's centre: no sideways motion, bounded wheel
    /// speeds and accelerations. The velocity target is tracked by the point `lookahead`
    /// ahead of the axle (feedback linearisation; see `gamenav::kinematics`).
    DifferentialDrive {
        /// Distance between the wheels, m (at most the robot's diameter).
        wheel_base: f64,
        /// Largest wheel speed, m/s.
        max_wheel_speed: f64,
        /// Largest change of a wheel's speed, m/s^2.
        max_wheel_acceleration: f64,
        /// Distance of the tracked point ahead of the axle, m (at most the robot's radius).
        lookahead: f64,
        /// Back up towards a target behind the robot instead of turning in place. Default
        /// false.
        #[serde(default)]
        reverse: bool,
        /// The initial headings. Default `TowardsGoal`.
        #[serde(default)]
        heading: HeadingSpec,
    },
}

/// The robots' initial headings.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum HeadingSpec {
    /// Each robot faces its own goal at the start.
    #[default]
    TowardsGoal,
    /// Every robot faces this way, degrees counter-clockwise from +x.
    Degrees(f64),
    /// One heading per robot, degrees, in robot order.
    PerRobot(Vec<f64>),
}

/// Start positions of the team.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum StartSpec {
    /// `count` robots in rows of `columns`, `spacing` apart, centred on `center`; each
    /// position moved by a uniform offset in [-jitter, jitter]^2 (default 0).
    Grid {
        count: u64,
        columns: u64,
        spacing: f64,
        center: P2,
        #[serde(default)]
        jitter: f64,
    },
    /// `count` robots evenly spaced on a circle.
    Circle { count: u64, radius: f64, center: P2 },
    /// Explicit positions, one per robot.
    Positions(Vec<P2>),
}

/// The team's goal.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum GoalSpec {
    /// A fixed point.
    Fixed(P2),
    /// A goal that starts at the first waypoint and moves along the polyline at `speed`
    /// m/s (as if the team followed a person), stopping at the last waypoint.
    Moving { waypoints: Vec<P2>, speed: f64 },
    /// Each robot its own goal, in robot order (one per robot).
    PerRobot(Vec<P2>),
    /// Each robot's goal is its start reflected through this point: on a circle about it,
    /// the antipode; groups at opposite sides of a junction swap.
    Antipodal(P2),
    /// Each robot's goal is its start mirrored across the vertical line at this x: groups
    /// on either side swap sides, keeping their lanes.
    MirrorX(f64),
}

/// A fixed obstacle.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum ObstacleSpec {
    /// The paper's point obstacle: a small fixed disk.
    Point { center: P2, radius: f64 },
    /// A square of side `side`, rotated by `angle_deg` degrees (default 0).
    Square {
        center: P2,
        side: f64,
        #[serde(default)]
        angle_deg: f64,
    },
    /// A `width` x `height` rectangle, rotated by `angle_deg` degrees (default 0).
    Rect {
        center: P2,
        width: f64,
        height: f64,
        #[serde(default)]
        angle_deg: f64,
    },
    /// A simple polygon, convex or not: at least 3 vertices in either order, not repeating
    /// the first at the end, no edge crossing another.
    Polygon { points: Vec<P2> },
    /// A wall along a polyline (a room outline with gaps for doors is several walls):
    /// every point within `thickness / 2` of one of its segments. Each segment is one
    /// obstacle in sensing, contacts and outputs.
    Wall { points: Vec<P2>, thickness: f64 },
    /// An occupancy map, as ROS's map_server reads one. Either `yaml`, a map_server YAML
    /// file (a path relative to the world file; its `image` relative to the YAML), read
    /// field for field as Nav2's map_server reads it; or the image itself: the PNG `image`
    /// (relative to the world file), `resolution` m per pixel, `origin` the world position of
    /// the image's lower-left corner, and a cell occupied when (255 - grey) / 255 exceeds
    /// `threshold` (default 0.65). Its obstacle cells, merged into blocks, are obstacles.
    /// Docs: docs/world-schema.md, "Map".
    Map {
        /// A map_server YAML file: image, resolution, origin [x, y, yaw], negate,
        /// occupied_thresh, free_thresh, mode (given without `image`, `resolution`,
        /// `origin` and `threshold`).
        #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
        yaml: Option<String>,
        /// The image (without `yaml`).
        #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
        image: Option<String>,
        /// Metres per pixel (without `yaml`).
        #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
        resolution: Option<f64>,
        /// The image's lower-left corner in the world, m (without `yaml`).
        #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
        origin: Option<P2>,
        /// Occupancy above which a cell is an obstacle (without `yaml`). Default 0.65.
        #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
        threshold: Option<f64>,
        /// What a cell map_server calls unknown is to the robots. Default `Obstacle`.
        #[serde(default, skip_serializing_if = "is_default")]
        unknown: UnknownSpec,
        /// How the game weighs the map's blocks in its obstacle term. Default `Components`.
        #[serde(default, skip_serializing_if = "is_default")]
        sensed: SensedSpec,
    },
}

/// What a map's unknown cells (map_server's -1: neither occupied nor free, or not opaque)
/// are to the robots.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
pub enum UnknownSpec {
    /// Obstacles: unknown is what the mapping robot never saw, and a floor's border and
    /// the inside of its shelves are drawn unknown in real maps.
    #[default]
    Obstacle,
    /// Free floor.
    Free,
}

/// How the game's obstacle term (-beta3 sum |x - o|^2) counts a map's blocks.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
pub enum SensedSpec {
    /// Each connected group of obstacle cells (8-connected) once, at its nearest sensed
    /// point, as a polygon is counted: a ragged wall is one obstacle, not dozens. Every
    /// block still constrains the strategies and is given to ORCA.
    #[default]
    Components,
    /// Each block (a rectangle of cells) on its own.
    Blocks,
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// An optional field written bare in a world file (`resolution: 0.05`, not
/// `resolution: Some(0.05)`).
mod bare {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<T: Serialize, S: Serializer>(v: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => v.serialize(s),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, T: Deserialize<'de>, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Option<T>, D::Error> {
        T::deserialize(d).map(Some)
    }
}

/// A PNG map's default occupancy threshold.
pub(crate) const DEFAULT_THRESHOLD: f64 = 0.65;

/// The controller and its parameters (Section III of the paper).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Controller name. Default "game".
    #[serde(default = "game")]
    pub method: String,
    /// Step length alpha of a strategy x = p + alpha a, m.
    pub alpha: f64,
    /// Weight of the goal term.
    pub beta1: f64,
    /// Weight of the cohesion term.
    pub beta2: f64,
    /// Weight of the obstacle term.
    pub beta3: f64,
    /// Ideal interaction distance R, m.
    pub ideal_distance: f64,
    /// Collision distance tau of the strategy constraints, m.
    pub tau: f64,
    /// Sensing distance (neighbours and obstacles), m.
    pub sensing_distance: f64,
    /// Algorithm 1 stops when no strategy moved more than this, m. Default 1e-3.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Algorithm 1's iteration bound. Default 20.
    #[serde(default = "default_iterations")]
    pub max_iterations: u64,
    /// Action rule: `Unit` (the paper: |a| = 1) or `Clamped` (default: the exact
    /// minimiser of the quadratic cost within the disk |x - p| <= alpha).
    #[serde(default)]
    pub action: ActionSpec,
    /// Directions on the ring of fallback strategies when the gradient step is infeasible.
    /// Default 16.
    #[serde(default = "default_directions")]
    pub candidate_directions: u64,
    /// Also keep tau from the neighbours' estimated strategies, not only their positions.
    /// Default true.
    #[serde(default = "yes")]
    pub predictive_constraints: bool,
    /// Relaxation lambda of Algorithm 1's iteration, x <- x + lambda (BR(x) - x), in
    /// (0, 1]. Default 0.5.
    #[serde(default = "default_relaxation")]
    pub relaxation: f64,
    /// With per-robot goals, how a robot models a neighbour's goal in its game. Default
    /// `Velocity`. (With a team goal every player has the team's goal, as in the paper.)
    #[serde(default)]
    pub neighbour_goals: NeighbourGoalsSpec,
    /// The social force model's parameters (`method: "social-force"`); each field
    /// optional, Helbing and Molnar's values by default.
    #[serde(default, skip_serializing_if = "is_default")]
    pub social_force: SocialForceSpec,
    /// The CBF safety filter's parameters (methods named `NAME+cbf`); each optional.
    #[serde(default, skip_serializing_if = "is_default")]
    pub cbf: CbfSpec,
}

/// `controller.social_force`: the social force model's parameters
/// (`controller::social_force::SocialForceParams`, whose defaults apply to fields left out).
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SocialForceSpec {
    /// Relaxation time tau, s (> 0). Default 0.5.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub relaxation_time: Option<f64>,
    /// Neighbour repulsion strength V0, m^2/s^2 (>= 0). Default 2.1.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub neighbour_strength: Option<f64>,
    /// Neighbour repulsion range sigma, m (> 0). Default 0.3.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub neighbour_range: Option<f64>,
    /// Obstacle repulsion strength U0, m^2/s^2 (>= 0). Default 10.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub obstacle_strength: Option<f64>,
    /// Obstacle repulsion range R, m (> 0). Default 0.2.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub obstacle_range: Option<f64>,
    /// Field of view 2 phi, degrees, in (0, 360]. Default 200.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub fov_deg: Option<f64>,
    /// Weight of a push from outside the field of view, in [0, 1]. Default 0.5.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub outside_weight: Option<f64>,
    /// Largest random acceleration, m/s^2 (>= 0). Default 0.1.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub fluctuation: Option<f64>,
}

/// `controller.cbf`: the CBF safety filter's parameters (`controller::cbf::CbfParams`).
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CbfSpec {
    /// The barrier's rate gamma, 1/s (> 0). Default 2.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub gamma: Option<f64>,
    /// Safe distance between robot centres, m (>= 0). Default the collision distance tau.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub robot_distance: Option<f64>,
    /// Safe distance from a robot's centre to an obstacle's boundary, m (>= 0). Default
    /// tau / 2.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "bare")]
    pub obstacle_distance: Option<f64>,
}

/// How a robot models its neighbours' goals when every robot has its own.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
pub enum NeighbourGoalsSpec {
    /// Inferred from the neighbour's sensed velocity: the point it would reach in 10 s at
    /// that velocity (a still neighbour wants to stay). Communication-free and uses only
    /// what the robot senses.
    #[default]
    Velocity,
    /// The neighbour's true goal: the assignment is known to every robot beforehand.
    Known,
    /// The robot's own goal, as if the team shared it (the paper's model).
    Own,
}

/// Action rule of the game controller.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
pub enum ActionSpec {
    /// The paper's a = -grad J / |grad J|: always a full step of length alpha.
    Unit,
    /// The minimiser of the cost over |x - p| <= alpha: a full step far from the optimum,
    /// shorter near it, so robots settle instead of chattering.
    #[default]
    Clamped,
}

fn yes() -> bool {
    GameParams::default().predictive_constraints
}
fn game() -> String {
    "game".to_owned()
}
// The game's defaults are defined once, in `GameParams::default`; the schema takes them from
// there.
fn default_tolerance() -> f64 {
    GameParams::default().tolerance
}
fn default_iterations() -> u64 {
    GameParams::default().max_iterations as u64
}
fn default_directions() -> u64 {
    GameParams::default().candidate_directions as u64
}
fn default_relaxation() -> f64 {
    GameParams::default().relaxation
}
