//! The control step, written once: sense -> decide -> actuate -> physics -> measure -> show.
//!
//! Every robot senses and decides on the same snapshot (frame t), then every robot moves
//! (as in RVO2). The [`Schedule`] decides only where each part runs; its contract is that
//! the frames are the same for every schedule (tested bit for bit).

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::schedule::{self, Packet, Plan, Schedule, Shower};
use super::{Observer, RunEnd, RunInfo, Simulation, StopToken};
use crate::controller::{Controller, Decision, Observation};
use crate::geom::Vec2;
use crate::physics::Physics;
use crate::sensing;
use crate::world::{World, stream_seed, streams};

impl Simulation {
    /// The simulation of `world` run by `controller` with sensor noise `noise`, at its
    /// initial snapshot.
    pub(super) fn new(
        world: World,
        controller: Box<dyn Controller>,
        noise: f64,
        max_steps: u64,
        stop: Option<StopToken>,
    ) -> Self {
        let physics = Physics::new(&world);
        let obstacle_index = (world.obstacles.len() >= sensing::OBSTACLE_INDEX_FROM)
            .then(|| sensing::ObstacleIndex::new(&world.obstacles, world.sensor.range));
        let positions = Arc::new(physics.positions());
        let neighbours = Arc::new(sensing::Neighbours::new(&positions, world.sensor.range));
        Self {
            noise_seed: stream_seed(world.seed, world.instance, streams::NOISE),
            controller_seed: stream_seed(world.seed, world.instance, streams::CONTROLLER),
            velocities: Arc::new(physics.velocities()),
            headings: Arc::new(physics.headings()),
            wheels: Arc::new(physics.wheel_speeds()),
            world: Arc::new(world),
            physics,
            controller,
            noise,
            stop,
            max_steps,
            step: 0,
            positions,
            neighbours,
            obstacle_index,
        }
    }

    /// Runs to the end, showing every frame to `observers`; returns how the run ended and
    /// the step of the last frame shown.
    pub(super) fn run(
        &mut self,
        info: &RunInfo,
        schedule: Schedule,
        observers: &mut [&mut dyn Observer],
    ) -> (RunEnd, u64) {
        let n = self.positions.len();
        let shower = Shower::new(observers);
        match schedule.plan(n) {
            Plan::Serial => self.run_on(&mut schedule::Serial::new(shower, info)),
            // The whole run on one of rayon's threads: its parallel parts are then handed
            // between threads that are already awake.
            Plan::Pool { beside, forced } => rayon::scope(|_| {
                self.run_on(&mut schedule::Pool::new(shower, info, beside, forced))
            }),
            Plan::Helper { behind } => match schedule::Helper::new(shower, info, behind) {
                Ok(mut helper) => self.run_on(&mut helper),
                // No second thread to be had: the same frames, one thread.
                Err((shower, _)) => self.run_on(&mut schedule::Serial::new(shower, info)),
            },
        }
    }

    /// The run loop on `schedule`: show the initial frame, then step until the end.
    fn run_on(&mut self, schedule: &mut impl schedule::Run) -> (RunEnd, u64) {
        let sensed = self.neighbours.clone();
        let mut end = schedule.show(self.packet(Vec::new(), Default::default(), sensed));
        while end.is_none() {
            end = self.end_now().or_else(|| match self.step(schedule) {
                Ok(frame) => schedule.show(frame),
                Err(e) => Some(e),
            });
        }
        let end = end.expect("the loop ends with an end");
        schedule.finish(end)
    }

    /// Whether the run ends at the current frame: its step limit, the goal (not checked at
    /// the initial frame), or its stop token.
    fn end_now(&self) -> Option<RunEnd> {
        if self.step >= self.max_steps {
            Some(RunEnd::StepLimit)
        } else if self.step > 0 && self.world.stop_at_goal && self.reached_now() {
            Some(RunEnd::GoalReached)
        } else if self.stop.as_ref().is_some_and(StopToken::is_stopped) {
            Some(RunEnd::Interrupted)
        } else {
            None
        }
    }

    /// One control step: frame t -> frame t + 1, returned to be measured and shown.
    fn step(&mut self, schedule: &mut impl schedule::Run) -> Result<Packet, RunEnd> {
        // Sense and decide: every robot on frame t.
        let (goal, _) = self.goal_now();
        let decisions: Vec<Decision> =
            schedule.map_robots(self.positions.len(), &|i| self.decide(i, goal));
        // Actuate: the velocity targets, checked.
        let targets: Vec<Vec2> = decisions.iter().map(|d| d.velocity).collect();
        if let Some(robot) = targets.iter().position(|v| !crate::geom::finite(*v)) {
            return Err(RunEnd::NonFiniteTarget { robot });
        }
        self.physics.set_targets(&targets);
        // Physics: the control period's physics steps, with real contacts.
        let contacts = schedule
            .physics(&mut self.physics)
            .map_err(RunEnd::Physics)?;
        // Frame t + 1: the new snapshot and its sensing graph.
        self.step += 1;
        self.positions = Arc::new(self.physics.positions());
        self.velocities = Arc::new(self.physics.velocities());
        if !self.headings.is_empty() {
            self.headings = Arc::new(self.physics.headings());
            self.wheels = Arc::new(self.physics.wheel_speeds());
        }
        let sensed = std::mem::replace(
            &mut self.neighbours,
            Arc::new(sensing::Neighbours::build(
                &self.positions,
                self.world.sensor.range,
                schedule,
            )),
        );
        // Measured and shown by the schedule.
        Ok(self.packet(decisions, contacts, sensed))
    }

    /// Robot `i` senses the current snapshot (with noise) and its controller decides.
    fn decide(&self, i: usize, goal: Vec2) -> Decision {
        let w = &self.world;
        OBSERVATION.with_borrow_mut(|obs| {
            sensing::observe_into(
                &self.positions,
                &self.velocities,
                self.neighbours.of(i),
                &w.obstacles,
                self.obstacle_index.as_ref(),
                i,
                goal,
                w.goal.per_robot(),
                w.sensor.range,
                obs,
            );
            obs.heading = self.headings.get(i).copied();
            obs.step = self.step;
            if self.noise > 0.0 {
                sensing::add_noise(
                    obs,
                    self.noise,
                    &mut step_rng(self.noise_seed, self.step, i),
                );
            }
            self.controller
                .decide(obs, &mut LazyRng::new(self.controller_seed, self.step, i))
        })
    }

    /// The current frame, with the decisions and contacts that led to it and the sensing
    /// graph the decisions were made on, to be shown.
    fn packet(
        &self,
        decisions: Vec<Decision>,
        contacts: crate::physics::ContactReport,
        sensed: Arc<sensing::Neighbours>,
    ) -> Packet {
        let (goal, goal_final) = self.goal_now();
        Packet {
            step: self.step,
            time: self.time(),
            goal,
            goal_final,
            positions: self.positions.clone(),
            velocities: self.velocities.clone(),
            headings: self.headings.clone(),
            wheels: self.wheels.clone(),
            neighbours: self.neighbours.clone(),
            sensed,
            decisions,
            contacts,
        }
    }

    /// Simulated time, s.
    fn time(&self) -> f64 {
        self.step as f64 * self.world.control_period
    }

    fn goal_now(&self) -> (Vec2, bool) {
        self.world.goal.at(self.time())
    }

    /// Whether the current frame has reached the goal (the `reached` metric alone).
    fn reached_now(&self) -> bool {
        let (goal, goal_final) = self.goal_now();
        goal_final
            && crate::metrics::distance_to_goal(
                &self.positions,
                goal,
                self.world.goal.per_robot(),
                self.world.reach_threshold,
            )
            .1
    }
}

thread_local! {
    /// The observation being decided on, kept per thread for the next robot's (its
    /// allocations reused).
    static OBSERVATION: std::cell::RefCell<Observation> = std::cell::RefCell::new(Observation::default());
}

/// A robot's own random stream for one step of one of the run's streams: a pure function
/// of (stream seed, step, robot), so results do not depend on the order robots are visited.
fn step_rng(seed: u64, step: u64, robot: usize) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(stream_seed(seed, Some(step), robot as u64))
}

/// A robot's [`step_rng`], seeded only if the controller draws from it (the game does not).
struct LazyRng {
    seed: (u64, u64, usize),
    rng: Option<ChaCha8Rng>,
}

impl LazyRng {
    fn new(seed: u64, step: u64, robot: usize) -> Self {
        Self {
            seed: (seed, step, robot),
            rng: None,
        }
    }

    fn get(&mut self) -> &mut ChaCha8Rng {
        let (seed, step, robot) = self.seed;
        self.rng.get_or_insert_with(|| step_rng(seed, step, robot))
    }
}

impl rand::RngCore for LazyRng {
    fn next_u32(&mut self) -> u32 {
        self.get().next_u32()
    }

    fn next_u64(&mut self) -> u64 {
        self.get().next_u64()
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        self.get().fill_bytes(dst)
    }
}
