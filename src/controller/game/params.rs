//! The game's parameters: the weights, the step, the constraints, the action rule and
//! the model of a neighbour's goal.

/// How a strategy's action is formed from the cost gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionRule {
    /// The paper: a = -grad J / |grad J|, so every step has length alpha.
    Unit,
    /// The minimiser of J over |x - p| <= alpha: the full step far from the optimum, a
    /// shorter one near it.
    Clamped,
}

/// Parameters of the game controller. Units: metres.
#[derive(Clone, Debug, PartialEq)]
pub struct GameParams {
    /// Step length alpha of a strategy x = p + alpha a.
    pub alpha: f64,
    /// Goal weight beta1.
    pub beta1: f64,
    /// Cohesion weight beta2.
    pub beta2: f64,
    /// Obstacle weight beta3.
    pub beta3: f64,
    /// Ideal interaction distance R.
    pub ideal_distance: f64,
    /// Collision distance tau of the strategy constraints.
    pub tau: f64,
    /// Convergence tolerance of Algorithm 1 (largest strategy change), m.
    pub tolerance: f64,
    /// Iteration bound of Algorithm 1.
    pub max_iterations: u32,
    /// Action rule.
    pub action: ActionRule,
    /// Directions on each ring of fallback candidates.
    pub candidate_directions: u32,
    /// Keep tau from the neighbours' estimated strategies as well as from their positions
    /// (soft: where a strategy meeting the position constraints allows).
    pub predictive_constraints: bool,
    /// Relaxation lambda of Algorithm 1's simultaneous best-response iteration,
    /// x <- x + lambda (BR(x) - x), in (0, 1]: 1 is plain best response, which can cycle.
    pub relaxation: f64,
    /// With per-robot goals, the goal a robot assigns each neighbour in its game.
    pub neighbour_goals: NeighbourGoals,
}

/// How a robot models a neighbour's goal when robots have their own goals (with a team goal
/// every player has it, as in the paper).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NeighbourGoals {
    /// The point the neighbour would reach in [`VELOCITY_GOAL_HORIZON`] at its sensed
    /// velocity: what it senses says where the neighbour is going.
    #[default]
    Velocity,
    /// The neighbour's true goal (a known assignment).
    Known,
    /// The robot's own goal.
    Own,
}

/// Horizon of the velocity model of a neighbour's goal, s.
pub const VELOCITY_GOAL_HORIZON: f64 = 10.0;

impl Default for GameParams {
    fn default() -> Self {
        Self {
            alpha: 0.1,
            beta1: 1.0,
            beta2: 2.0,
            beta3: 0.1,
            ideal_distance: 1.5,
            tau: 0.6,
            tolerance: 1e-3,
            max_iterations: 20,
            action: ActionRule::Clamped,
            candidate_directions: 16,
            predictive_constraints: true,
            relaxation: 0.5,
            neighbour_goals: NeighbourGoals::Velocity,
        }
    }
}
