//! The simulation loop: sense -> decide -> actuate -> physics steps -> measure -> observers.
//!
//! Observers (the recorder, the summary, test invariant checkers) receive every finished
//! frame and never reach back into the simulation.

use crate::controller::game::GameController;
use crate::controller::{Controller, Decision};
use crate::geom::Vec2;
use crate::metrics::{self, Metrics};
use crate::physics::{ContactReport, Physics, QuarantineError};
use crate::sensing;
use crate::world::World;

/// One finished control step (frame 0 is the initial state, before any decision).
#[derive(Clone, Debug)]
pub struct Frame<'a> {
    /// Control steps taken.
    pub step: u64,
    /// Simulated time, s.
    pub time: f64,
    /// True robot positions after the step.
    pub positions: &'a [Vec2],
    /// True robot velocities after the step.
    pub velocities: &'a [Vec2],
    /// The decisions that drove this step (empty for frame 0).
    pub decisions: &'a [Decision],
    /// The goal at this frame's time.
    pub goal: Vec2,
    /// Team metrics of this frame.
    pub metrics: Metrics,
    /// Contacts during this step's physics steps.
    pub contacts: &'a ContactReport,
}

/// Receives every frame of a run.
pub trait Observer {
    /// Called once per frame, in order.
    fn on_frame(&mut self, world: &World, frame: &Frame) -> anyhow::Result<()>;
}

/// What can end a run early with an error.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Quarantine(#[from] QuarantineError),
    #[error("step {step}: the controller returned a non-finite velocity target for robot {robot}")]
    NonFiniteTarget { step: u64, robot: usize },
}

/// A run in progress.
pub struct Simulation {
    world: World,
    physics: Physics,
    controller: Box<dyn Controller>,
    step: u64,
    positions: Vec<Vec2>,
    velocities: Vec<Vec2>,
    decisions: Vec<Decision>,
    contacts: ContactReport,
    metrics: Metrics,
}

/// The controller a world names.
pub fn controller_for(world: &World) -> Box<dyn Controller> {
    // Validation admits only the methods in `world::METHODS`; "game" is the only one yet.
    Box::new(GameController {
        params: world.game.clone(),
        control_period: world.control_period,
        max_speed: world.team.max_speed,
    })
}

impl Simulation {
    /// Builds the physics of `world` and measures the initial frame.
    pub fn new(world: World) -> Self {
        let physics = Physics::new(&world);
        let controller = controller_for(&world);
        let positions = physics.positions();
        let velocities = physics.velocities();
        let mut sim = Self {
            world,
            physics,
            controller,
            step: 0,
            positions,
            velocities,
            decisions: Vec::new(),
            contacts: ContactReport::default(),
            metrics: Metrics::default(),
        };
        sim.metrics = sim.measure();
        sim
    }

    /// The world being simulated.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.world.control_period
    }

    fn goal_now(&self) -> (Vec2, bool) {
        self.world.goal.at(self.time())
    }

    fn measure(&self) -> Metrics {
        let (goal, goal_final) = self.goal_now();
        metrics::measure(
            &self.positions,
            &self.velocities,
            self.world.team.radius,
            &self.world.obstacles,
            goal,
            goal_final,
            self.world.reach_threshold,
            self.world.game.sensing_distance,
        )
    }

    /// The current frame.
    pub fn frame(&self) -> Frame<'_> {
        Frame {
            step: self.step,
            time: self.time(),
            positions: &self.positions,
            velocities: &self.velocities,
            decisions: &self.decisions,
            goal: self.goal_now().0,
            metrics: self.metrics,
            contacts: &self.contacts,
        }
    }

    /// One control step: every robot senses and decides on the same snapshot, then every
    /// robot moves.
    pub fn step(&mut self) -> Result<(), SimError> {
        let (goal, _) = self.goal_now();
        let w = &self.world;
        self.decisions = (0..self.positions.len())
            .map(|i| {
                let obs = sensing::observe(
                    &self.positions,
                    &w.obstacles,
                    i,
                    goal,
                    w.game.sensing_distance,
                );
                self.controller.decide(&obs)
            })
            .collect();
        let targets: Vec<Vec2> = self.decisions.iter().map(|d| d.velocity).collect();
        if let Some(robot) = targets.iter().position(|v| !crate::geom::finite(*v)) {
            return Err(SimError::NonFiniteTarget {
                step: self.step,
                robot,
            });
        }
        self.physics.set_targets(&targets);
        self.contacts = self.physics.step_control()?;
        self.step += 1;
        self.positions = self.physics.positions();
        self.velocities = self.physics.velocities();
        self.metrics = self.measure();
        Ok(())
    }

    /// Runs to the step limit (or the goal, if the world stops there), showing every frame,
    /// the initial one included, to the observers.
    pub fn run(
        &mut self,
        max_steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> anyhow::Result<()> {
        for o in observers.iter_mut() {
            o.on_frame(&self.world, &self.frame())?;
        }
        while self.step < max_steps {
            self.step()?;
            let frame = self.frame();
            for o in observers.iter_mut() {
                o.on_frame(&self.world, &frame)?;
            }
            if self.world.stop_at_goal && self.metrics.reached {
                break;
            }
        }
        Ok(())
    }
}
