//! The simulation loop: sense -> decide -> actuate -> physics steps -> measure -> observers.
//!
//! Observers (the recorder, the summary, test invariant checkers) receive every finished
//! frame and never reach back into the simulation.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::controller::{Controller, Decision, Method, Observation};
use crate::crew::Crew;
use crate::geom::Vec2;
use crate::metrics::{self, Metrics};
use crate::physics::{ContactReport, Physics, QuarantineError};
use crate::sensing;
use crate::world::{World, stream_seed, streams};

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
    /// Iterations the sparse eigensolver took for this frame's connectivity (0 when the
    /// dense solver or the connected-components test answered, or the sensing graph was the
    /// previous frame's).
    pub eigensolver_iterations: u32,
    /// Every robot's neighbours within sensing distance at this frame's positions.
    pub neighbours: &'a sensing::Neighbours,
}

/// Receives every frame of a run (on whichever thread shows the frame).
pub trait Observer: Send {
    /// Called once per frame, in order.
    fn on_frame(&mut self, world: &World, frame: &Frame) -> anyhow::Result<()>;

    /// Whether this observer reads the games' estimated neighbour strategies
    /// (`GameDiagnostics::estimates`). When no observer of a run does, the games do not
    /// collect them (one allocation per robot and step saved); the default says it does.
    fn wants_estimates(&self) -> bool {
        true
    }
}

/// Set by a signal handler (Ctrl-C, SIGTERM): runs stop cleanly at the next control step.
pub static INTERRUPT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// An observer's or a signal's request to end the run early, cleanly: the recording and the
/// summary keep every frame up to here. Not a failure of the simulation.
#[derive(Debug, thiserror::Error)]
#[error("{reason}")]
pub struct StopRun {
    /// Why, for the user.
    pub reason: String,
    /// Process exit code the command line should end with.
    pub exit_code: u8,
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
    /// The world (shared with the frame being shown behind the loop).
    world: std::sync::Arc<World>,
    physics: Physics,
    controller: Box<dyn Controller>,
    method: Method,
    noise: f64,
    noise_seed: u64,
    controller_seed: u64,
    step: u64,
    positions: Vec<Vec2>,
    velocities: Vec<Vec2>,
    decisions: Vec<Decision>,
    contacts: ContactReport,
    metrics: Metrics,
    meter: metrics::Meter,
    /// Every robot's neighbours within sensing distance at the current positions (shared
    /// with the frame being shown behind the loop).
    neighbours: std::sync::Arc<sensing::Neighbours>,
    /// Whether `metrics` are those of the current snapshot.
    measured: bool,
    /// Forces the physics to run alongside the frame's measuring and showing, or not
    /// (default: from [`PHYSICS_ALONGSIDE_FROM`] robots).
    alongside: Option<bool>,
    /// The obstacles by grid cell, for sensing in worlds with many obstacles.
    obstacle_index: Option<sensing::ObstacleIndex>,
    /// Forces a run to use a spinning helper thread ([`Crew`]), or not (default: see
    /// [`HELPER_FROM`]).
    helper: Option<bool>,
}

/// Team sizes from which a run shares its steps with a spinning helper thread ([`Crew`]):
/// the games and the neighbour index are shared chunk by chunk, and each frame is measured
/// and shown on the helper behind the loop (see [`Simulation::run`]). Only for a run
/// started outside rayon's pool (not one of `eval`'s parallel jobs), with rayon allowed two
/// threads or more (`RAYON_NUM_THREADS=1` turns the helper off) on a machine with two cores
/// or more; with more than two threads, only up to [`HELPER_UNTIL`]. Measured on the bench
/// swarm (`run` of `bench --world-text N` for 300 simulated s without recording, with and
/// without the helper, alternated, three pairs on a busy host): at 20 robots about 1,930
/// against 1,940-2,050 times real time (no clear gain); at 40, 980-1,020 against
/// 1,030-1,230; at 100, 405-440 against 445-540.
pub const HELPER_FROM: usize = 50;

/// Team size from which a run uses rayon's pool instead of a [`Crew`] when rayon has more
/// than two threads: there a step takes milliseconds, a hand-off's cost no longer matters,
/// and rayon solves the games on every core. With two threads the crew is the faster at
/// every size (10,000 robots, 100 steps: 4.1 against 3.8 times real time, two pairs).
pub const HELPER_UNTIL: usize = 2048;

/// Team size from which a step's games are solved in parallel (rayon); smaller teams are not
/// worth the scheduling. Measured on the bench swarm (`run` of `bench --world-text N`
/// without recording, 300 simulated s, the settings alternated, medians of five; the run on
/// rayon's threads): at 100 robots both take 0.80 s; at 200, 0.75 s one after another
/// against 0.72 s in parallel; at 400, 1.13 s against 0.92 s.
pub const PARALLEL_GAMES_FROM: usize = 200;

/// Team size from which the physics of a step runs beside the frame's measuring and
/// showing, on the other thread. Measured as for [`PARALLEL_GAMES_FROM`]: at 200 robots it
/// costs more than it saves (0.75 s against 0.72 s; a physics step takes about 0.2 ms); at
/// 400 it saves a little (0.88 s against 0.92 s), at 1,000 a fifth (1.27 s against 1.60 s
/// for 60 simulated s).
pub const PHYSICS_ALONGSIDE_FROM: usize = 400;

/// A robot's own random stream for one step of one of the run's streams: a pure function
/// of (stream seed, step, robot), so results do not depend on the order robots are visited.
fn step_rng(seed: u64, step: u64, robot: usize) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(stream_seed(seed, Some(step), robot as u64))
}

/// A robot's [`step_rng`], seeded only if the controller draws from it (the game does not):
/// the same draws, without seeding a generator per robot and step for nothing.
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

/// Perturbs every sensed position of `obs` by Gaussian noise whose standard deviation, per
/// axis, is `noise` times the sensed distance; each sensed obstacle's shape moves with its
/// point; each sensed neighbour velocity gets Gaussian noise of `noise` times its speed per
/// axis (drawn after the positions, so the positions' draws do not depend on it).
pub fn add_sensor_noise(obs: &mut Observation, noise: f64, rng: &mut ChaCha8Rng) {
    let p = obs.position;
    let mut gaussian = |sd: f64| {
        let dx: f64 = StandardNormal.sample(rng);
        let dy: f64 = StandardNormal.sample(rng);
        Vec2::new(dx, dy) * sd
    };
    for q in obs.neighbours.iter_mut() {
        *q += gaussian(noise * (*q - p).norm());
    }
    for (k, q) in obs.obstacles.iter_mut().enumerate() {
        let e = gaussian(noise * (*q - p).norm());
        *q += e;
        if let Some(s) = obs.obstacle_shapes.get_mut(k) {
            *s = s.translated(e);
        }
    }
    for v in obs.neighbour_velocities.iter_mut() {
        *v += gaussian(noise * v.norm());
    }
}

/// The metrics of a snapshot.
fn measure(
    meter: &mut metrics::Meter,
    world: &World,
    positions: &[Vec2],
    velocities: &[Vec2],
    neighbours: &sensing::Neighbours,
    goal: Vec2,
    goal_final: bool,
) -> Metrics {
    meter.measure(
        positions,
        neighbours,
        velocities,
        world.team.radius,
        &world.obstacles,
        goal,
        world.goal.per_robot(),
        goal_final,
        world.reach_threshold,
    )
}

thread_local! {
    /// The observation being decided on, kept per thread for the next robot's (its
    /// allocations reused).
    static OBSERVATION: std::cell::RefCell<Observation> = std::cell::RefCell::new(Observation::default());
}

/// What the robots' decisions at one step read: the snapshot and the run's streams.
struct Snapshot<'a> {
    world: &'a World,
    controller: &'a dyn Controller,
    positions: &'a [Vec2],
    velocities: &'a [Vec2],
    neighbours: &'a sensing::Neighbours,
    obstacle_index: Option<&'a sensing::ObstacleIndex>,
    step: u64,
    noise: f64,
    noise_seed: u64,
    controller_seed: u64,
    goal: Vec2,
}

impl Snapshot<'_> {
    /// Every robot senses and decides: shared with the crew's helper if there is one.
    fn decide_all(&self, crew: Option<&mut Crew>) -> Vec<Decision> {
        let w = self.world;
        let decide = |i: usize| {
            OBSERVATION.with_borrow_mut(|obs| {
                sensing::observe_into(
                    self.positions,
                    self.velocities,
                    self.neighbours.of(i),
                    &w.obstacles,
                    self.obstacle_index,
                    i,
                    self.goal,
                    w.goal.per_robot(),
                    w.game.sensing_distance,
                    obs,
                );
                if self.noise > 0.0 {
                    add_sensor_noise(
                        obs,
                        self.noise,
                        &mut step_rng(self.noise_seed, self.step, i),
                    );
                }
                self.controller
                    .decide(obs, &mut LazyRng::new(self.controller_seed, self.step, i))
            })
        };
        let n = self.positions.len();
        // The games of a step are independent given the snapshot: solve them in parallel on
        // large teams (each robot's draws depend only on (step, robot), so the result is the
        // same for any number of threads).
        if let Some(crew) = crew {
            let chunk = (n / 32).clamp(4, 64);
            crew.map_chunks(n, chunk, |r| r.map(decide).collect::<Vec<_>>())
                .into_iter()
                .flatten()
                .collect()
        } else if n >= PARALLEL_GAMES_FROM {
            use rayon::prelude::*;
            (0..n).into_par_iter().map(decide).collect()
        } else {
            (0..n).map(decide).collect()
        }
    }
}

impl Simulation {
    /// Builds the physics of `world` with the world's own method and no sensor noise.
    pub fn new(world: World) -> Self {
        let method = world.method;
        Self::with(world, method, 0.0)
    }

    /// Builds the physics of `world`, run by `method` with sensor noise `noise` (a fraction
    /// of the sensed distance), and measures the initial frame.
    pub fn with(world: World, method: Method, noise: f64) -> Self {
        let physics = Physics::new(&world);
        let controller = method.controller(&world.game, world.control_period, world.team.max_speed);
        let noise_seed = stream_seed(world.seed, world.instance, streams::NOISE);
        let controller_seed = stream_seed(world.seed, world.instance, streams::CONTROLLER);
        let positions = physics.positions();
        let velocities = physics.velocities();
        let mut sim = Self {
            world: std::sync::Arc::new(world),
            physics,
            controller,
            method,
            noise,
            noise_seed,
            controller_seed,
            step: 0,
            positions,
            velocities,
            decisions: Vec::new(),
            contacts: ContactReport::default(),
            metrics: Metrics::default(),
            meter: metrics::Meter::new(),
            neighbours: Default::default(),
            measured: false,
            alongside: None,
            obstacle_index: None,
            helper: None,
        };
        if sim.world.obstacles.len() >= sensing::OBSTACLE_INDEX_FROM {
            sim.obstacle_index = Some(sensing::ObstacleIndex::new(
                &sim.world.obstacles,
                sim.world.game.sensing_distance,
            ));
        }
        sim.index_snapshot(None);
        sim.complete_metrics();
        sim
    }

    /// Runs the physics of each step beside the frame's measuring and showing, on the other
    /// of rayon's threads when it is free (`true`), or after it (`false`), whatever the team
    /// size: the frames are the
    /// same either way (tested); only the time differs.
    pub fn set_physics_alongside(&mut self, alongside: bool) {
        self.alongside = Some(alongside);
    }

    /// Runs with a spinning helper thread (`true`: whatever the team size, if the helper
    /// thread can be started), or never (`false`); the frames are the same either way
    /// (tested), only the time differs.
    pub fn set_helper(&mut self, helper: bool) {
        self.helper = Some(helper);
    }

    /// Whether a run uses a [`Crew`] (see [`HELPER_FROM`]).
    fn wants_helper(&self) -> bool {
        self.helper.unwrap_or_else(|| {
            let n = self.positions.len();
            let threads = rayon::current_num_threads();
            n >= HELPER_FROM
                && (n < HELPER_UNTIL || threads <= 2)
                && rayon::current_thread_index().is_none()
                && threads >= 2
                && std::thread::available_parallelism().is_ok_and(|c| c.get() >= 2)
        })
    }

    /// The world being simulated.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The method running the robots.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The sensor noise level.
    pub fn noise(&self) -> f64 {
        self.noise
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.world.control_period
    }

    fn goal_now(&self) -> (Vec2, bool) {
        self.world.goal.at(self.time())
    }

    /// Indexes the current positions' neighbours (the sensing graph of the next games and
    /// of the connectivity metric); the frame's metrics are still to be measured.
    fn index_snapshot(&mut self, crew: Option<&mut Crew>) {
        let range = self.world.game.sensing_distance;
        self.neighbours = std::sync::Arc::new(match crew {
            Some(crew) => sensing::Neighbours::new_shared(&self.positions, range, crew),
            None => sensing::Neighbours::new(&self.positions, range),
        });
        self.measured = false;
    }

    /// Measures the current frame's metrics (once).
    fn complete_metrics(&mut self) {
        self.split().1.measure();
    }

    /// The physics apart from everything a frame is measured and shown from, so the two can
    /// be used at once.
    fn split(&mut self) -> (&mut Physics, Showing<'_>) {
        let (goal, goal_final) = self.goal_now();
        let time = self.time();
        let Self {
            world,
            physics,
            meter,
            metrics,
            measured,
            positions,
            velocities,
            decisions,
            contacts,
            neighbours,
            step,
            ..
        } = self;
        (
            physics,
            Showing {
                world,
                meter,
                metrics,
                measured,
                positions,
                velocities,
                decisions,
                contacts,
                neighbours,
                step: *step,
                time,
                goal,
                goal_final,
            },
        )
    }

    /// Whether the current frame has reached the goal (the `reached` metric, without the
    /// others).
    fn reached_now(&self) -> bool {
        let (goal, goal_final) = self.goal_now();
        goal_final
            && metrics::distance_to_goal(
                &self.positions,
                goal,
                self.world.goal.per_robot(),
                self.world.reach_threshold,
            )
            .1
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
            eigensolver_iterations: self.meter.last_eigensolver_iterations(),
            neighbours: &self.neighbours,
        }
    }

    /// Runs to the step limit (or the goal, if the world stops there), showing every frame,
    /// the initial one included, to the observers.
    ///
    /// A control step: every robot senses and decides on the current snapshot (frame t),
    /// then every robot moves. Frame t is measured and shown to the observers while the
    /// physics of step t runs, which changes nothing but the time it takes:
    /// - with a spinning helper thread ([`HELPER_FROM`]), on the helper, which may go on
    ///   into step t + 1's games (the loop waits for frame t only before frame t + 1 is
    ///   shown; an observer's error stops the run one step later, past the last frame
    ///   shown);
    /// - on large teams otherwise, on the other of rayon's threads (the physics is
    ///   sequential, and the connectivity solver mostly so).
    ///
    /// Observers are called on whichever thread shows the frame, one frame at a time, in
    /// order.
    pub fn run(
        &mut self,
        max_steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> anyhow::Result<()> {
        let estimates = observers.iter().any(|o| o.wants_estimates());
        self.controller.keep_estimates(estimates);
        if self.wants_helper()
            && let Ok(mut crew) = Crew::new()
        {
            // The metrics' own parallel parts would take a third thread: one at a time.
            self.meter.set_parallel(false);
            let run = if self.alongside == Some(false) {
                self.run_on(max_steps, observers, Some(&mut crew))
            } else {
                self.run_behind(max_steps, observers, &mut crew)
            };
            self.meter.set_parallel(true);
            return run;
        }
        // The whole run on one of rayon's threads: the step's parallel work (the games, the
        // physics beside the frame) is then handed between two threads that are already
        // awake, not from a thread outside the pool that must sleep and be woken each time.
        rayon::scope(|_| self.run_on(max_steps, observers, None))
    }

    /// The run loop, with the crew's helper sharing the games and neighbour lists if there
    /// is one (the frame then shown before the physics), otherwise with rayon's pool.
    fn run_on(
        &mut self,
        max_steps: u64,
        observers: &mut [&mut dyn Observer],
        mut crew: Option<&mut Crew>,
    ) -> anyhow::Result<()> {
        let large = self
            .alongside
            .unwrap_or(self.positions.len() >= PHYSICS_ALONGSIDE_FROM);
        loop {
            // The last frame: the step limit, or the goal (not checked at the initial frame).
            let last = self.step >= max_steps
                || (self.step > 0 && self.world.stop_at_goal && self.reached_now());
            let interrupted = !last && INTERRUPT.load(std::sync::atomic::Ordering::Relaxed);
            if last || interrupted {
                self.show(observers)?;
                if interrupted {
                    return Err(StopRun {
                        reason: format!("interrupted by a signal after step {}", self.step),
                        exit_code: 130,
                    }
                    .into());
                }
                return Ok(());
            }
            let (goal, _) = self.goal_now();
            let decisions = self.decide(goal, crew.as_deref_mut());
            let targets: Vec<Vec2> = decisions.iter().map(|d| d.velocity).collect();
            if let Some(robot) = targets.iter().position(|v| !crate::geom::finite(*v)) {
                self.show(observers)?;
                return Err(SimError::NonFiniteTarget {
                    step: self.step,
                    robot,
                }
                .into());
            }
            let contacts = if large {
                self.show_while_stepping(&targets, observers, decisions)?
            } else {
                self.show(observers)?;
                self.physics.set_targets(&targets);
                self.decisions = decisions;
                self.physics.step_control()?
            };
            self.contacts = contacts;
            self.step += 1;
            self.positions = self.physics.positions();
            self.velocities = self.physics.velocities();
            self.index_snapshot(crew.as_deref_mut());
        }
    }

    /// The run loop with the crew's helper showing each frame behind the loop: frame t is
    /// measured and shown on the helper while step t's physics runs and step t + 1's
    /// sensing and games begin (the helper joins the games when it is done), and the loop
    /// waits for it only when frame t + 1 is to be shown. The observers see the same frames
    /// in the same order; a frame whose show takes longer than the physics (a connectivity
    /// solve) no longer holds up the step. An observer's error stops the loop at the next
    /// step (the simulation is then one step past the last frame shown).
    fn run_behind(
        &mut self,
        max_steps: u64,
        observers: &mut [&mut dyn Observer],
        crew: &mut Crew,
    ) -> anyhow::Result<()> {
        let behind = BehindShared {
            state: std::sync::Mutex::new(Behind {
                meter: std::mem::take(&mut self.meter),
                metrics: self.metrics,
                observers,
                failed: None,
            }),
            failed: std::sync::atomic::AtomicBool::new(false),
        };
        let end = {
            // Declared after `behind`, so dropped (waiting for the frame being shown) before
            // it, also when unwinding.
            let crew = Settle(crew);
            let end = self.loop_behind(max_steps, &behind, crew.0);
            crew.0.wait();
            end
        };
        let Behind {
            meter,
            metrics,
            observers,
            failed,
        } = behind.state.into_inner().unwrap_or_else(|e| e.into_inner());
        self.meter = meter;
        // The last frame shown's metrics (the current frame's are measured when shown).
        self.metrics = metrics;
        if let Some(e) = failed {
            return Err(e);
        }
        match end? {
            End::Last => self.show(observers),
            End::Interrupted => {
                self.show(observers)?;
                Err(StopRun {
                    reason: format!("interrupted by a signal after step {}", self.step),
                    exit_code: 130,
                }
                .into())
            }
            End::NonFinite(robot) => {
                self.show(observers)?;
                Err(SimError::NonFiniteTarget {
                    step: self.step,
                    robot,
                }
                .into())
            }
            End::Failed => Ok(()),
        }
    }

    /// [`Self::run_behind`]'s loop, up to its last frame (which the caller shows once the
    /// frames behind are done).
    fn loop_behind(
        &mut self,
        max_steps: u64,
        behind: &BehindShared<'_, '_>,
        crew: &mut Crew,
    ) -> anyhow::Result<End> {
        loop {
            let last = self.step >= max_steps
                || (self.step > 0 && self.world.stop_at_goal && self.reached_now());
            if last {
                return Ok(End::Last);
            }
            if INTERRUPT.load(std::sync::atomic::Ordering::Relaxed) {
                return Ok(End::Interrupted);
            }
            let (goal, goal_final) = self.goal_now();
            let decisions = self.decide(goal, Some(crew));
            let targets: Vec<Vec2> = decisions.iter().map(|d| d.velocity).collect();
            if let Some(robot) = targets.iter().position(|v| !crate::geom::finite(*v)) {
                return Ok(End::NonFinite(robot));
            }
            // Frame t, with the decisions and contacts that led to it, goes to the helper.
            let frame = Packet {
                step: self.step,
                time: self.time(),
                goal,
                goal_final,
                positions: self.positions.clone(),
                velocities: self.velocities.clone(),
                neighbours: self.neighbours.clone(),
                decisions: std::mem::replace(&mut self.decisions, decisions),
                contacts: std::mem::take(&mut self.contacts),
                metrics: self.measured.then_some(self.metrics),
            };
            self.measured = false;
            let world = self.world.clone();
            // SAFETY: the job owns its frame and world; `behind` outlives the crew's wait in
            // `run_behind`, which comes before it is dropped, on every path.
            unsafe { crew.spawn(move || frame.show(&world, behind)) };
            // Frame t - 1 has been shown (spawn waits for it): stop if that failed. (Not
            // through the lock, which frame t's show holds.)
            if behind.failed.load(std::sync::atomic::Ordering::Acquire) {
                return Ok(End::Failed);
            }
            self.physics.set_targets(&targets);
            self.contacts = self.physics.step_control()?;
            self.step += 1;
            self.positions = self.physics.positions();
            self.velocities = self.physics.velocities();
            self.index_snapshot(Some(crew));
        }
    }

    /// Every robot senses and decides on the current snapshot, with `goal` the goal now
    /// (the work shared with the crew's helper, if there is one).
    fn decide(&self, goal: Vec2, crew: Option<&mut Crew>) -> Vec<Decision> {
        Snapshot {
            world: &self.world,
            controller: &*self.controller,
            positions: &self.positions,
            velocities: &self.velocities,
            neighbours: &self.neighbours,
            obstacle_index: self.obstacle_index.as_ref(),
            step: self.step,
            noise: self.noise,
            noise_seed: self.noise_seed,
            controller_seed: self.controller_seed,
            goal,
        }
        .decide_all(crew)
    }

    /// Measures the current frame and shows it to the observers.
    fn show(&mut self, observers: &mut [&mut dyn Observer]) -> anyhow::Result<()> {
        self.split().1.show(observers)
    }

    /// [`Self::show`] while the physics steps with `targets`, then `decisions` become the
    /// current ones (`rayon::join`: on the other
    /// thread when it is free); returns the step's contacts.
    fn show_while_stepping(
        &mut self,
        targets: &[Vec2],
        observers: &mut [&mut dyn Observer],
        decisions: Vec<Decision>,
    ) -> anyhow::Result<ContactReport> {
        // The frame shows the decisions that drove it; they are freed where it is shown,
        // beside the physics.
        let shown_decisions = std::mem::replace(&mut self.decisions, decisions);
        let (physics, showing) = self.split();
        let show = move || {
            let mut showing: Showing<'_> = showing;
            showing.decisions = &shown_decisions;
            let shown = showing.show(observers);
            drop(shown_decisions);
            shown
        };
        let step = || {
            physics.set_targets(targets);
            physics.step_control()
        };
        // On rayon's threads (kept from step to step, and otherwise idle now), not a thread
        // spawned per step.
        let (shown, stepped) = rayon::join(show, step);
        shown?;
        Ok(stepped?)
    }
}

/// What measuring and showing the current frame reads and writes: all of a simulation but
/// its physics.
struct Showing<'a> {
    world: &'a World,
    meter: &'a mut metrics::Meter,
    metrics: &'a mut Metrics,
    measured: &'a mut bool,
    positions: &'a [Vec2],
    velocities: &'a [Vec2],
    decisions: &'a [Decision],
    contacts: &'a ContactReport,
    neighbours: &'a sensing::Neighbours,
    step: u64,
    time: f64,
    goal: Vec2,
    goal_final: bool,
}

impl Showing<'_> {
    /// Measures the frame's metrics (once).
    fn measure(&mut self) {
        if !*self.measured {
            *self.metrics = measure(
                self.meter,
                self.world,
                self.positions,
                self.velocities,
                self.neighbours,
                self.goal,
                self.goal_final,
            );
            *self.measured = true;
        }
    }

    /// Measures the frame and shows it to the observers.
    fn show(mut self, observers: &mut [&mut dyn Observer]) -> anyhow::Result<()> {
        self.measure();
        let frame = Frame {
            step: self.step,
            time: self.time,
            positions: self.positions,
            velocities: self.velocities,
            decisions: self.decisions,
            goal: self.goal,
            metrics: *self.metrics,
            contacts: self.contacts,
            eigensolver_iterations: self.meter.last_eigensolver_iterations(),
            neighbours: self.neighbours,
        };
        for o in observers.iter_mut() {
            o.on_frame(self.world, &frame)?;
        }
        Ok(())
    }
}

/// How [`Simulation::loop_behind`] ended.
enum End {
    /// At the last frame, still to be shown.
    Last,
    /// By a signal, at a frame still to be shown.
    Interrupted,
    /// A non-finite velocity target for this robot, at a frame still to be shown.
    NonFinite(usize),
    /// An observer failed on a frame shown behind the loop.
    Failed,
}

/// What the frames shown behind the loop need from the run: the meter, the last frame's
/// metrics, the observers, and the first observer error.
struct Behind<'o, 'p> {
    meter: metrics::Meter,
    metrics: Metrics,
    observers: &'o mut [&'p mut dyn Observer],
    failed: Option<anyhow::Error>,
}

/// [`Behind`] behind its lock, and whether an observer failed (readable without the lock).
struct BehindShared<'o, 'p> {
    state: std::sync::Mutex<Behind<'o, 'p>>,
    failed: std::sync::atomic::AtomicBool,
}

/// A frame to be shown behind the loop, with what it is shown from.
struct Packet {
    step: u64,
    time: f64,
    goal: Vec2,
    goal_final: bool,
    positions: Vec<Vec2>,
    velocities: Vec<Vec2>,
    neighbours: std::sync::Arc<sensing::Neighbours>,
    decisions: Vec<Decision>,
    contacts: ContactReport,
    /// The frame's metrics, when already measured (the initial frame's).
    metrics: Option<Metrics>,
}

impl Packet {
    /// Measures the frame and shows it to the observers, unless an earlier frame failed.
    fn show(self, world: &World, behind: &BehindShared<'_, '_>) {
        let mut b = behind.state.lock().unwrap_or_else(|e| e.into_inner());
        let b = &mut *b;
        if b.failed.is_some() {
            return;
        }
        let mut measured = self.metrics.is_some();
        if let Some(m) = self.metrics {
            b.metrics = m;
        }
        let shown = Showing {
            world,
            meter: &mut b.meter,
            metrics: &mut b.metrics,
            measured: &mut measured,
            positions: &self.positions,
            velocities: &self.velocities,
            decisions: &self.decisions,
            contacts: &self.contacts,
            neighbours: &self.neighbours,
            step: self.step,
            time: self.time,
            goal: self.goal,
            goal_final: self.goal_final,
        }
        .show(b.observers);
        if let Err(e) = shown {
            b.failed = Some(e);
            behind
                .failed
                .store(true, std::sync::atomic::Ordering::Release);
        }
    }
}

/// Waits for the crew's background job when dropped (when unwinding, without resuming
/// its panic).
struct Settle<'a>(&'a mut Crew);

impl Drop for Settle<'_> {
    fn drop(&mut self) {
        self.0.settle();
    }
}
