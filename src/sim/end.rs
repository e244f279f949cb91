//! How a run ends ([`RunEnd`], [`Outcome`]) and what a step or an action may fail with.

use crate::physics::QuarantineError;

use super::Stop;

/// How a run ended.
#[derive(Debug)]
pub enum RunEnd {
    /// At the step limit.
    StepLimit,
    /// At the goal (for worlds that stop there).
    GoalReached,
    /// By its [`StopToken`](super::StopToken) (Ctrl-C, SIGTERM).
    Interrupted,
    /// An observer asked to stop (e.g. `--strict` at the first contact).
    Stopped(Stop),
    /// An observer failed (a recording could not be written).
    ObserverFailed(anyhow::Error),
    /// The controller returned a non-finite velocity target.
    NonFiniteTarget {
        /// The robot.
        robot: usize,
    },
    /// The physics produced a non-finite state.
    Physics(QuarantineError),
}

impl RunEnd {
    /// Whether the run failed (its outputs are not to be trusted; a recording is removed).
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            RunEnd::ObserverFailed(_) | RunEnd::NonFiniteTarget { .. } | RunEnd::Physics(_)
        )
    }

    /// The exit code the command line ends with: 0 at the step limit or the goal, 130 when
    /// interrupted, an observer's own code when it stopped the run, 1 on failure.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunEnd::StepLimit | RunEnd::GoalReached => 0,
            RunEnd::Interrupted => 130,
            RunEnd::Stopped(s) => s.exit_code,
            _ => 1,
        }
    }

    /// Whether the run ended early but cleanly (interrupted, or stopped by an observer).
    pub fn is_early(&self) -> bool {
        matches!(self, RunEnd::Interrupted | RunEnd::Stopped(_))
    }
}

impl std::fmt::Display for RunEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunEnd::StepLimit => f.write_str("step limit"),
            RunEnd::GoalReached => f.write_str("goal reached"),
            RunEnd::Interrupted => f.write_str("interrupted by a signal"),
            RunEnd::Stopped(s) => f.write_str(&s.reason),
            RunEnd::ObserverFailed(e) => write!(f, "{e:#}"),
            RunEnd::NonFiniteTarget { robot } => write!(
                f,
                "the controller returned a non-finite velocity target for robot {robot}"
            ),
            RunEnd::Physics(e) => write!(f, "{e}"),
        }
    }
}

/// How a run went.
#[derive(Debug)]
pub struct Outcome {
    /// How it ended.
    pub end: RunEnd,
    /// The step of the last frame the observers saw.
    pub steps: u64,
    /// Wall time of the run, s.
    pub wall_time: f64,
}

impl Outcome {
    /// The outcome, or its failure as an error (naming the step).
    pub fn ok(self) -> anyhow::Result<Outcome> {
        if !self.end.is_failure() {
            return Ok(self);
        }
        let step = self.steps;
        Err(match self.end {
            RunEnd::ObserverFailed(e) => e,
            RunEnd::Physics(e) => anyhow::Error::new(e),
            other => anyhow::anyhow!("step {step}: {other}"),
        })
    }
}

/// A failure that ends a simulation: [`Simulation::step`](super::Simulation::step)'s error.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    /// The controller returned a non-finite velocity target.
    #[error("the controller returned a non-finite velocity target for robot {robot}")]
    NonFiniteTarget {
        /// The robot.
        robot: usize,
    },
    /// The physics produced a non-finite state.
    #[error(transparent)]
    Physics(QuarantineError),
    /// An observer failed (a recording could not be written).
    #[error("{0:#}")]
    Observer(anyhow::Error),
    /// The simulation had failed before (at this step) and cannot go on.
    #[error("the simulation failed at step {step} and cannot go on")]
    Failed {
        /// The step of its last frame.
        step: u64,
    },
}

impl From<StepError> for RunEnd {
    fn from(e: StepError) -> Self {
        match e {
            StepError::NonFiniteTarget { robot } => RunEnd::NonFiniteTarget { robot },
            StepError::Physics(q) => RunEnd::Physics(q),
            StepError::Observer(e) => RunEnd::ObserverFailed(e),
            StepError::Failed { step } => {
                RunEnd::ObserverFailed(anyhow::anyhow!("the simulation failed at step {step}"))
            }
        }
    }
}

/// A velocity target set from outside that cannot be used ([`Simulation::set_action`](super::Simulation::set_action)).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ActionError {
    /// No such robot.
    #[error("robot {robot}: no such robot (the team has {robots})")]
    NoRobot {
        /// The robot asked for.
        robot: usize,
        /// The team's size.
        robots: usize,
    },
    /// A target with a NaN or infinite component.
    #[error("robot {robot}: the velocity target ({x}, {y}) is not finite")]
    NotFinite {
        /// The robot.
        robot: usize,
        /// The target's components.
        x: f64,
        /// The target's components.
        y: f64,
    },
}
