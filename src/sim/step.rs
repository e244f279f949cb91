//! The control step, written once: sense -> decide -> actuate -> physics -> measure -> show.
//!
//! Every robot senses and decides on the same snapshot (frame t), then every robot moves
//! (as in RVO2). The [`Schedule`] decides only where each part runs; its contract is that
//! the frames are the same for every schedule (tested bit for bit).

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::schedule::{self, Packet, Plan, Schedule, Shower};
use super::{Deciders, RunEnd, RunInfo, StopToken};
use crate::controller::{Decision, Observation, RobotRngs};
use crate::geom::Vec2;
use crate::physics::Physics;
use crate::sensing;
use crate::world::{World, stream_seed, streams};

/// A run's state: the world, its physics, what decides, and the current snapshot.
pub(super) struct Core {
    pub(super) world: Arc<World>,
    physics: Physics,
    deciders: Deciders,
    pub(super) noise: f64,
    noise_seed: u64,
    controller_seed: u64,
    stop: Option<StopToken>,
    pub(super) max_steps: u64,
    pub(super) step: u64,
    /// The current snapshot (shared with the frame being shown).
    pub(super) positions: Arc<Vec<Vec2>>,
    pub(super) velocities: Arc<Vec<Vec2>>,
    /// Headings and wheel speeds of differential-drive robots (empty otherwise).
    pub(super) headings: Arc<Vec<f64>>,
    pub(super) wheels: Arc<Vec<[f64; 2]>>,
    /// Every robot's neighbours within sensing distance at the current positions.
    pub(super) neighbours: Arc<sensing::Neighbours>,
    /// Of those, the ones each robot sees (line of sight, field of view): the same graph
    /// when the world's sensor sees everything in range.
    seen: Arc<sensing::Neighbours>,
    /// The obstacles as line-of-sight blockers, when obstacles occlude.
    occluders: Option<crate::sight::Occluders>,
    /// Where each robot faces now, for a field of view short of the circle (else empty).
    facing: Vec<Vec2>,
    /// With a sensor latency of k steps, the last k + 1 frames' positions, velocities and
    /// seen graphs, oldest first (what the robots sense their neighbours from); else empty.
    past: std::collections::VecDeque<Past>,
    dropout_seed: u64,
    detection_seed: u64,
    lidar_seed: u64,
    /// Every robot's LiDAR scan at the current snapshot (empty without a LiDAR).
    scans: Arc<Vec<crate::sight::Scan>>,
    /// The obstacles by grid cell, for sensing in worlds with many obstacles.
    obstacle_index: Option<sensing::ObstacleIndex>,
    /// Velocity targets set from outside for the next step, per robot.
    pub(super) actions: Vec<Option<Vec2>>,
    /// The observations of a team controller's step (their allocations reused).
    team_observations: Vec<Observation>,
}

impl Core {
    /// The simulation of `world` run by `deciders` with sensor noise `noise`, at its
    /// initial snapshot.
    pub(super) fn new(
        world: World,
        deciders: Deciders,
        noise: f64,
        max_steps: u64,
        stop: Option<StopToken>,
    ) -> Self {
        let physics = Physics::new(&world);
        let obstacle_index = (world.obstacles.len() >= sensing::OBSTACLE_INDEX_FROM)
            .then(|| sensing::ObstacleIndex::new(&world.obstacles, world.sensor.range));
        let positions = Arc::new(physics.positions());
        let neighbours = Arc::new(sensing::Neighbours::new(&positions, world.sensor.range));
        let occluders = (world.sensor.occlusion != crate::world::schema::Occlusion::None
            || world.sensor.lidar.is_some())
        .then(|| crate::sight::Occluders::new(&world.obstacles));
        let mut core = Self {
            dropout_seed: stream_seed(world.seed, world.instance, streams::DROPOUT),
            lidar_seed: stream_seed(world.seed, world.instance, streams::LIDAR),
            scans: Default::default(),
            detection_seed: stream_seed(world.seed, world.instance, streams::DETECTION),
            noise_seed: stream_seed(world.seed, world.instance, streams::NOISE),
            controller_seed: stream_seed(world.seed, world.instance, streams::CONTROLLER),
            velocities: Arc::new(physics.velocities()),
            headings: Arc::new(physics.headings()),
            wheels: Arc::new(physics.wheel_speeds()),
            actions: vec![None; positions.len()],
            world: Arc::new(world),
            physics,
            deciders,
            noise,
            stop,
            max_steps,
            step: 0,
            positions,
            seen: neighbours.clone(),
            neighbours,
            occluders,
            facing: Vec::new(),
            past: Default::default(),
            obstacle_index,
            team_observations: Vec::new(),
        };
        core.update_sight();
        core
    }

    /// What each robot sees at the current snapshot ([`Core::seen`], [`Core::facing`]): the
    /// neighbours in range themselves when the sensor sees everything in range.
    fn update_sight(&mut self) {
        let sensor = self.world.sensor;
        if sensor.limits_view() || sensor.lidar.is_some() {
            self.facing = if sensor.fov >= std::f64::consts::TAU && sensor.lidar.is_none() {
                vec![Vec2::zeros(); self.positions.len()]
            } else {
                let (goal, _) = self.goal_now();
                let goals = self.world.goal.per_robot();
                crate::sight::facing(&self.positions, &self.velocities, &self.headings, &|i| {
                    goals.map_or(goal, |g| g[i])
                })
            };
        }
        if let Some(lidar) = &sensor.lidar {
            // The robots a beam may meet: those within its range (and a radius) of the robot.
            let near =
                sensing::Neighbours::new(&self.positions, lidar.range + self.world.team.radius);
            let sight = self.sight();
            self.scans = Arc::new(
                (0..self.positions.len())
                    .map(|i| sight.scan(i, lidar, near.of(i)))
                    .collect(),
            );
        }
        self.seen = if sensor.sees_everything() {
            self.neighbours.clone()
        } else {
            let visible = if sensor.limits_view() {
                Arc::new(self.sight().visible())
            } else {
                self.neighbours.clone()
            };
            if sensor.dropout > 0.0 {
                // Each robot's own draws at this step, one per neighbour it would sense.
                let (seed, step) = (self.dropout_seed, self.step);
                Arc::new(sensing::Neighbours::from_rows((0..visible.len()).map(
                    |i| {
                        let mut rng = step_rng(seed, step, i);
                        visible
                            .of(i)
                            .iter()
                            .copied()
                            .filter(move |_| rand::Rng::random::<f64>(&mut rng) >= sensor.dropout)
                            .collect::<Vec<u32>>()
                            .into_iter()
                    },
                )))
            } else {
                visible
            }
        };
        if sensor.latency > 0 {
            self.past.push_back(Past {
                positions: self.positions.clone(),
                velocities: self.velocities.clone(),
                seen: self.seen.clone(),
            });
            while self.past.len() > sensor.latency as usize + 1 {
                self.past.pop_front();
            }
        }
    }

    /// The graph the robots decide on at the current snapshot: what they see now, or with
    /// a latency what they saw then.
    fn decision_graph(&self) -> Arc<sensing::Neighbours> {
        self.past
            .front()
            .map_or_else(|| self.seen.clone(), |p| p.seen.clone())
    }

    /// Line of sight at the current snapshot (when the sensor does not see everything).
    fn sight(&self) -> crate::sight::Sight<'_> {
        crate::sight::Sight {
            sensor: &self.world.sensor,
            positions: &self.positions,
            facing: &self.facing,
            radius: self.world.team.radius,
            obstacles: &self.world.obstacles,
            occluders: self.occluders.as_ref(),
            in_range: &self.neighbours,
        }
    }

    /// Asks the controller to compute its costly diagnostics only every `steps` steps.
    pub(super) fn diagnose_every(&mut self, steps: u64) {
        match &mut self.deciders {
            Deciders::Shared(c) => c.diagnose_every(steps),
            Deciders::PerRobot { robots, .. } => robots.iter_mut().for_each(|r| {
                r.get_mut()
                    .unwrap_or_else(|e| e.into_inner())
                    .diagnose_every(steps)
            }),
            Deciders::Team(t) => t.diagnose_every(steps),
        }
    }

    /// Runs until the run's end, a failure or the step `until` (then `None`), showing every
    /// frame after the current one through `shower` on `schedule`.
    pub(super) fn run(
        &mut self,
        info: &RunInfo,
        schedule: Schedule,
        shower: &mut Shower,
        until: Option<u64>,
    ) -> Option<RunEnd> {
        let n = self.positions.len();
        match schedule.plan(n) {
            Plan::Serial => self.run_on(&mut schedule::Serial::new(shower, info), until),
            // The whole run on one of rayon's threads: its parallel parts are then handed
            // between threads that are already awake.
            Plan::Pool { beside, forced } => rayon::scope(|_| {
                self.run_on(
                    &mut schedule::Pool::new(shower, info, beside, forced),
                    until,
                )
            }),
            Plan::Helper { behind } => match schedule::Helper::new(shower, info, behind) {
                Ok(mut helper) => self.run_on(&mut helper, until),
                // No second thread to be had: the same frames, one thread.
                Err((shower, _)) => self.run_on(&mut schedule::Serial::new(shower, info), until),
            },
        }
    }

    /// The run loop on `schedule`: step until the end (or `until`), showing each frame.
    fn run_on(&mut self, schedule: &mut impl schedule::Run, until: Option<u64>) -> Option<RunEnd> {
        let mut end = None;
        while end.is_none() {
            if until.is_some_and(|u| self.step >= u) {
                break;
            }
            end = self.end_now().or_else(|| match self.advance(schedule) {
                Ok(frame) => schedule.show(frame),
                Err(e) => Some(e),
            });
        }
        schedule.finish(end)
    }

    /// Whether the run ends at the current frame: its step limit, the goal (not checked at
    /// the initial frame), or its stop token.
    pub(super) fn end_now(&self) -> Option<RunEnd> {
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
    pub(super) fn advance(
        &mut self,
        schedule: &mut impl schedule::Place,
    ) -> Result<Packet, RunEnd> {
        // Sense and decide: every robot on frame t (but those driven from outside).
        let (goal, _) = self.goal_now();
        let decisions = self.decide_all(schedule, goal);
        self.actions.iter_mut().for_each(|a| *a = None);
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
        self.neighbours = Arc::new(sensing::Neighbours::build(
            &self.positions,
            self.world.sensor.range,
            schedule,
        ));
        let sensed = self.decision_graph();
        self.update_sight();
        // Measured and shown by the schedule.
        Ok(self.packet(decisions, contacts, sensed))
    }

    /// Every robot's decision at the current snapshot: its target set from outside, or its
    /// controller's.
    fn decide_all(&mut self, schedule: &mut impl schedule::Place, goal: Vec2) -> Vec<Decision> {
        if matches!(self.deciders, Deciders::Team(_)) {
            return self.decide_team(goal);
        }
        let n = self.positions.len();
        let view = self.view(goal);
        let actions = &self.actions;
        let outside = |i: usize| actions[i].map(Decision::velocity);
        match &self.deciders {
            Deciders::Shared(c) => schedule.map_robots(n, &|i| {
                outside(i).unwrap_or_else(|| view.decide(i, |obs, rng| c.decide(obs, rng)))
            }),
            Deciders::PerRobot { robots, .. } => schedule.map_robots(n, &|i| {
                outside(i).unwrap_or_else(|| {
                    // Robot i's controller is only ever used for robot i: never contended.
                    let mut c = robots[i].lock().unwrap_or_else(|e| e.into_inner());
                    view.decide(i, |obs, rng| c.decide(obs, rng))
                })
            }),
            Deciders::Team(_) => unreachable!("a team controller decides above"),
        }
    }

    /// A team controller's step: the observations of every robot not driven from outside,
    /// one call.
    fn decide_team(&mut self, goal: Vec2) -> Vec<Decision> {
        let n = self.positions.len();
        let mut observations = std::mem::take(&mut self.team_observations);
        let asked: Vec<usize> = (0..n).filter(|&i| self.actions[i].is_none()).collect();
        observations.resize_with(asked.len(), Observation::default);
        let view = self.view(goal);
        for (obs, &i) in observations.iter_mut().zip(&asked) {
            view.observe_into(i, obs);
        }
        let mut rngs = StepRngs {
            seed: self.controller_seed,
            step: self.step,
            rngs: Vec::new(),
        };
        let Deciders::Team(team) = &mut self.deciders else {
            unreachable!("decide_team is called for a team controller")
        };
        let mut answers = team.decide_all(&observations, &mut rngs).into_iter();
        self.team_observations = observations;
        let mut decisions = Vec::with_capacity(n);
        for i in 0..n {
            decisions.push(match self.actions[i] {
                Some(v) => Decision::velocity(v),
                // A team controller that answers too few robots: a non-finite target, which
                // ends the run naming the first robot left without an answer.
                None => answers
                    .next()
                    .unwrap_or_else(|| Decision::velocity(Vec2::new(f64::NAN, f64::NAN))),
            });
        }
        decisions
    }

    /// Robot `i`'s observation at the current snapshot (with noise), into `obs`.
    pub(super) fn observe_into(&self, i: usize, obs: &mut Observation) {
        let (goal, _) = self.goal_now();
        self.view(goal).observe_into(i, obs);
    }

    /// What the robots sense from, at the current snapshot.
    fn view(&self, goal: Vec2) -> View<'_> {
        View {
            world: &self.world,
            positions: &self.positions,
            velocities: &self.velocities,
            headings: &self.headings,
            neighbours: self.past.front().map_or(&self.seen, |p| &p.seen),
            late: self
                .past
                .front()
                .map(|p| (p.positions.as_slice(), p.velocities.as_slice())),
            sight: self.world.sensor.limits_view().then(|| self.sight()),
            detection_seed: self.detection_seed,
            scans: &self.scans,
            lidar_seed: self.lidar_seed,
            obstacle_index: self.obstacle_index.as_ref(),
            goal,
            step: self.step,
            noise: self.noise,
            noise_seed: self.noise_seed,
            controller_seed: self.controller_seed,
        }
    }

    /// The initial frame's packet, to be shown.
    pub(super) fn first_packet(&self) -> Packet {
        self.packet(Vec::new(), Default::default(), self.decision_graph())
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
            scans: self.scans.clone(),
            decisions,
            contacts,
        }
    }

    /// Simulated time, s.
    pub(super) fn time(&self) -> f64 {
        self.step as f64 * self.world.control_period
    }

    pub(super) fn goal_now(&self) -> (Vec2, bool) {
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

/// One past frame a latent sensor reads its neighbours from.
struct Past {
    positions: Arc<Vec<Vec2>>,
    velocities: Arc<Vec<Vec2>>,
    seen: Arc<sensing::Neighbours>,
}

/// The snapshot the robots sense at one step (shared by the threads deciding).
struct View<'a> {
    world: &'a World,
    positions: &'a [Vec2],
    velocities: &'a [Vec2],
    headings: &'a [f64],
    neighbours: &'a sensing::Neighbours,
    /// With a sensor latency, the positions and velocities the neighbours are sensed at.
    late: Option<(&'a [Vec2], &'a [Vec2])>,
    /// Line of sight, when it or the field of view hides anything.
    sight: Option<crate::sight::Sight<'a>>,
    detection_seed: u64,
    /// The robots' scans, with a LiDAR (else empty).
    scans: &'a [crate::sight::Scan],
    lidar_seed: u64,
    obstacle_index: Option<&'a sensing::ObstacleIndex>,
    goal: Vec2,
    step: u64,
    noise: f64,
    noise_seed: u64,
    controller_seed: u64,
}

impl View<'_> {
    /// Robot `i`'s observation (with noise), written into `obs`.
    fn observe_into(&self, i: usize, obs: &mut Observation) {
        let w = self.world;
        // With a LiDAR the obstacles are read from its scan below, not sensed here.
        let (obstacles, groups, index) = match w.sensor.lidar {
            Some(_) => (&[][..], &[][..], None),
            None => (
                &w.obstacles[..],
                &w.obstacle_groups[..],
                self.obstacle_index,
            ),
        };
        sensing::observe_into(
            self.positions,
            self.velocities,
            self.neighbours.of(i),
            obstacles,
            groups,
            index,
            i,
            self.goal,
            w.goal.per_robot(),
            w.sensor.range,
            obs,
        );
        obs.heading = self.headings.get(i).copied();
        obs.step = self.step;
        if let Some((positions, velocities)) = self.late {
            // The neighbours where they were `latency` steps ago (the robots seen then).
            let row = self.neighbours.of(i);
            obs.neighbours.clear();
            obs.neighbours
                .extend(row.iter().map(|&j| positions[j as usize]));
            obs.neighbour_velocities.clear();
            obs.neighbour_velocities
                .extend(row.iter().map(|&j| velocities[j as usize]));
        }
        if let (Some(lidar), Some(scan)) = (&w.sensor.lidar, self.scans.get(i)) {
            // The obstacles as the scan shows them: each sector's nearest obstacle return,
            // with the shape it came from (for ORCA); the beams' ranges with their noise.
            obs.scan.clear();
            obs.scan.extend_from_slice(&scan.ranges);
            if lidar.noise > 0.0 {
                use rand_distr::{Distribution, StandardNormal};
                let mut rng = step_rng(self.lidar_seed, self.step, i);
                for r in obs.scan.iter_mut() {
                    let e: f64 = StandardNormal.sample(&mut rng);
                    if r.is_finite() {
                        *r = (*r + e * lidar.noise).max(0.0);
                    }
                }
            }
            obs.scan_start = scan.start;
            obs.scan_step = scan.step;
            for (q, o) in scan.obstacle_points(obs.position, &obs.scan, lidar.points) {
                obs.obstacles.push(q);
                obs.obstacle_shapes.push(w.obstacles[o as usize].clone());
                if let Some(&g) = w.obstacle_groups.get(o as usize) {
                    obs.obstacle_groups.push(g);
                }
            }
        } else if let Some(sight) = &self.sight {
            // Only the obstacle points in view and in sight (the neighbours were chosen
            // so already): a point is its own obstacle's nearest, which cannot hide it.
            let mut k = 0;
            let shapes = &mut obs.obstacle_shapes;
            let groups = &mut obs.obstacle_groups;
            obs.obstacles.retain(|&q| {
                let keep = sight.sees(i, q, None, None);
                if !keep {
                    shapes.remove(k);
                    if !groups.is_empty() {
                        groups.remove(k);
                    }
                } else {
                    k += 1;
                }
                keep
            });
        }
        if self.noise > 0.0 {
            sensing::add_noise(
                obs,
                self.noise,
                &mut step_rng(self.noise_seed, self.step, i),
            );
        }
        let sensor = &self.world.sensor;
        if sensor.detection_noise() {
            sensing::add_detection_noise(
                obs,
                sensor.range_noise,
                sensor.bearing_noise,
                &mut step_rng(self.detection_seed, self.step, i),
            );
        }
    }

    /// Robot `i` senses and `decide` answers, with the robot's own stream.
    fn decide(
        &self,
        i: usize,
        decide: impl FnOnce(&Observation, &mut dyn rand::RngCore) -> Decision,
    ) -> Decision {
        OBSERVATION.with_borrow_mut(|obs| {
            self.observe_into(i, obs);
            decide(obs, &mut LazyRng::new(self.controller_seed, self.step, i))
        })
    }
}

/// The robots' streams of one step for a team controller, each seeded when first asked.
struct StepRngs {
    seed: u64,
    step: u64,
    rngs: Vec<Option<ChaCha8Rng>>,
}

impl RobotRngs for StepRngs {
    fn robot(&mut self, robot: usize) -> &mut dyn rand::RngCore {
        if self.rngs.len() <= robot {
            self.rngs.resize_with(robot + 1, || None);
        }
        let (seed, step) = (self.seed, self.step);
        self.rngs[robot].get_or_insert_with(|| step_rng(seed, step, robot))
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
