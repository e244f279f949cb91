//! Controllers: plain data in, a velocity target and diagnostics out.
//!
//! This module imports neither rapier nor rerun: a controller sees only its own
//! [`Observation`] and is unit-tested without physics.

pub mod baselines;
pub mod game;
pub mod orca;

use crate::geom::Vec2;

/// What one robot knows when it decides: its own state, what it senses, the goal.
#[derive(Clone, Debug, Default)]
pub struct Observation {
    /// Own position, m.
    pub position: Vec2,
    /// Own velocity, m/s.
    pub velocity: Vec2,
    /// Sensed positions of the neighbours within sensing distance.
    pub neighbours: Vec<Vec2>,
    /// Sensed velocities of the same neighbours, in the same order (used by ORCA; the game
    /// estimates strategies from positions alone).
    pub neighbour_velocities: Vec<Vec2>,
    /// Sensed obstacle points within sensing distance: each obstacle's nearest boundary point.
    pub obstacles: Vec<Vec2>,
    /// The same obstacles' shapes, in the same order, moved by the same sensing error as
    /// their points (used by ORCA, which avoids polygons).
    pub obstacle_shapes: Vec<crate::geom::Shape>,
    /// The robot's goal: the team's (known to every robot), or its own.
    pub goal: Vec2,
    /// With per-robot goals, the sensed neighbours' true goals, in the same order (what a
    /// controller may use if the assignment is known; empty with a team goal).
    pub neighbour_goals: Vec<Vec2>,
}

/// Why the chosen strategy is not the plain gradient step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Fallback {
    /// The gradient step was feasible.
    #[default]
    None,
    /// The gradient step broke a constraint; the least-cost feasible candidate was taken
    /// (possibly staying put).
    Ring,
    /// No candidate was feasible (the robot already stood within tau of something): the
    /// candidate that breaks the constraints least was taken.
    Escape,
}

/// Diagnostics of one robot's game at one control step.
#[derive(Clone, Debug, Default)]
pub struct GameDiagnostics {
    /// Players in the game (the robot and its sensed neighbours): N'.
    pub players: u32,
    /// Obstacle points in the game: O.
    pub obstacles: u32,
    /// Iterations of Algorithm 1's loop.
    pub iterations: u32,
    /// Whether the strategies stopped changing by less than the tolerance within the bound.
    pub converged: bool,
    /// max over the game's players of |grad_i J_i| at the final strategies (before
    /// normalisation).
    pub nash_residual: f64,
    /// Constraints the main player's gradient step broke at the final iteration.
    pub active_constraints: u32,
    /// How the main player's strategy was chosen.
    pub fallback: Fallback,
    /// Whether the paper's stability condition (second derivative of every player's cost
    /// non-negative: beta1 + n beta2 - o beta3 >= 0) held for every player of the game.
    pub stable: bool,
    /// Nash residual after each iteration (only when tracing was asked for).
    pub residual_trace: Vec<f64>,
    /// The neighbours' estimated strategies at the end of the game, in the order of the
    /// observation's neighbours (empty for methods without a game, and when no observer of
    /// the run reads them: see [`Controller::keep_estimates`]).
    pub estimates: Vec<Vec2>,
    /// Goal, cohesion and obstacle terms of the robot's own cost at its chosen strategy
    /// (zero for methods without a game).
    pub cost_terms: [f64; 3],
}

/// A controller's answer for one robot.
#[derive(Clone, Debug, Default)]
pub struct Decision {
    /// The chosen strategy x_i: the point the robot heads for this control step.
    pub strategy: Vec2,
    /// Velocity target handed to the actuator, m/s (|v| <= max speed).
    pub velocity: Vec2,
    /// The game's diagnostics.
    pub diagnostics: GameDiagnostics,
}

/// The one interface every method implements.
pub trait Controller: Send + Sync {
    /// Decides one robot's velocity target from its observation. `rng` is this robot's own
    /// stream for this step (used by randomised methods only).
    fn decide(&self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision;

    /// Whether the decisions carry the game's estimated neighbour strategies (see
    /// [`GameDiagnostics::estimates`]; on unless a run's observers all say they do not
    /// read them). Methods without a game ignore it.
    fn keep_estimates(&mut self, _keep: bool) {}
}

/// The methods a world file or the command line can name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// The paper's full game.
    Game,
    /// The game with beta2 = 0.
    GameNoCohesion,
    /// The game with beta3 = 0.
    GameNoObstacle,
    /// Straight towards the goal, within the game's collision-free strategy set.
    Greedy,
    /// A random direction each step, within the game's collision-free strategy set.
    Random,
    /// ORCA (van den Berg et al. 2011) through dodgy_2d: the standard communication-free
    /// collision avoidance, heading for the goal at full speed.
    Orca,
}

impl Method {
    /// Every method, in the order tables list them.
    pub const ALL: [Method; 6] = [
        Method::Game,
        Method::GameNoCohesion,
        Method::GameNoObstacle,
        Method::Greedy,
        Method::Random,
        Method::Orca,
    ];

    /// The method's name in world files, on the command line and in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Method::Game => "game",
            Method::GameNoCohesion => "game-no-cohesion",
            Method::GameNoObstacle => "game-no-obstacle",
            Method::Greedy => "greedy",
            Method::Random => "random",
            Method::Orca => "orca",
        }
    }

    /// The method called `name`.
    pub fn parse(name: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The controller this method runs with the world's game parameters.
    pub fn controller(
        self,
        params: &game::GameParams,
        control_period: f64,
        max_speed: f64,
    ) -> Box<dyn Controller> {
        let game = |params: game::GameParams| -> Box<dyn Controller> {
            Box::new(game::GameController {
                params,
                control_period,
                max_speed,
                keep_estimates: true,
            })
        };
        match self {
            Method::Game => game(params.clone()),
            Method::GameNoCohesion => game(game::GameParams {
                beta2: 0.0,
                ..params.clone()
            }),
            Method::GameNoObstacle => game(game::GameParams {
                beta3: 0.0,
                ..params.clone()
            }),
            Method::Greedy => Box::new(baselines::Greedy {
                params: params.clone(),
                control_period,
                max_speed,
            }),
            Method::Random => Box::new(baselines::RandomWalk {
                params: params.clone(),
                control_period,
                max_speed,
            }),
            Method::Orca => Box::new(orca::Orca::new(params, control_period, max_speed)),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The velocity that reaches `strategy` from `position` in one control period, clipped to
/// `max_speed`.
pub fn velocity_towards(
    position: Vec2,
    strategy: Vec2,
    control_period: f64,
    max_speed: f64,
) -> Vec2 {
    let mut v = (strategy - position) / control_period;
    let speed = v.norm();
    if speed > max_speed {
        v *= max_speed / speed;
    }
    v
}
