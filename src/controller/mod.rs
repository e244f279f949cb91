//! Controllers: plain data in, a velocity target (and the method's own diagnostics) out.
//!
//! This module imports neither rapier nor rerun: a controller sees only its own
//! [`Observation`] and is unit-tested without physics.

pub mod baselines;
pub mod cbf;
/// The random source a controller draws from (rand's), re-exported so that a controller
/// written outside the crate needs no dependency but gamenav.
pub use rand::RngCore;
pub mod game;
pub mod hrvo;
pub mod orca;
pub mod social_force;

use crate::geom::Vec2;

/// What one robot knows when it decides: its own state, what it senses, the goal.
#[derive(Clone, Debug)]
pub struct Observation {
    /// The robot's index in the team (0-based, the world file's order): which robot this
    /// observation is of, for controllers that keep something per robot. Sensing gives no
    /// neighbour's index (the robots are communication-free).
    pub robot: usize,
    /// Range of the sensor this observation came from, m (infinite by default: everything
    /// given was sensed, and every robot senses every other). The game models its
    /// neighbours' sensing with it.
    pub sensing_range: f64,
    /// Own position, m.
    pub position: Vec2,
    /// Own velocity, m/s.
    pub velocity: Vec2,
    /// Own heading, radians from +x, for a differential-drive robot (known exactly, as from
    /// odometry; `None` for holonomic robots). The drive tracks the velocity target
    /// whatever the controller does with it (see [`crate::kinematics`]).
    pub heading: Option<f64>,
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
    /// Which of the same obstacles are parts of one object, in the same order: obstacles
    /// with equal values belong together (the blocks of one connected part of a map).
    /// Empty when each sensed obstacle is its own. The game's obstacle term counts a group
    /// once, at its nearest point ([`for_each_obstacle`]).
    pub obstacle_groups: Vec<u32>,
    /// The robot's goal: the team's (known to every robot), or its own.
    pub goal: Vec2,
    /// With per-robot goals, the sensed neighbours' true goals, in the same order (what a
    /// controller may use if the assignment is known; empty with a team goal).
    pub neighbour_goals: Vec<Vec2>,
    /// The control step this observation is made at (0 for the first decision): the
    /// robot's clock, as steps of the world's control period.
    pub step: u64,
    /// The robot's LiDAR scan, when it has one (`sensor.lidar`): the range of each beam,
    /// m, infinite where the beam met nothing within range; beam k points at
    /// `scan_start + k * scan_step` radians from +x. Empty without a LiDAR. The obstacles
    /// above are then read from it.
    pub scan: Vec<f64>,
    /// The first beam's direction, radians from +x.
    pub scan_start: f64,
    /// The angle between two beams, radians.
    pub scan_step: f64,
}

impl Default for Observation {
    fn default() -> Self {
        Self {
            robot: 0,
            sensing_range: f64::INFINITY,
            position: Vec2::zeros(),
            velocity: Vec2::zeros(),
            heading: None,
            neighbours: Vec::new(),
            neighbour_velocities: Vec::new(),
            obstacles: Vec::new(),
            obstacle_shapes: Vec::new(),
            obstacle_groups: Vec::new(),
            goal: Vec2::zeros(),
            neighbour_goals: Vec::new(),
            step: 0,
            scan: Vec::new(),
            scan_start: 0.0,
            scan_step: 0.0,
        }
    }
}

/// What a method reports about one decision beyond the decision itself: its own type (the
/// game's is [`game::GameDiagnostics`]), read back by observers that know it through
/// [`Decision::diagnostics`].
///
/// Named scalar values ([`Diagnostics::values`]) are what every observer can show without
/// knowing the type: the recorder draws each as a per-frame series (mean and max over the
/// robots), so a new controller's own figures appear in the Viewer with no code of ours.
pub trait Diagnostics: std::any::Any + Send + Sync + std::fmt::Debug {
    /// Visits this decision's named scalar values (e.g. `("iterations", 3.0)`).
    fn values(&self, _visit: &mut dyn FnMut(&'static str, f64)) {}

    /// The strategies (points) the controller estimated its sensed neighbours would choose
    /// at this step, one per neighbour in the order of the observation's `neighbours`, if it
    /// estimates them (the game does). The simulator compares them with what the neighbours
    /// chose and where they went ([`crate::metrics::estimation`]).
    fn estimates(&self) -> Option<&[Vec2]> {
        None
    }

    /// The report of the controller this one wraps, if it wraps one (the CBF filter's
    /// wraps its method's): [`Decision::diagnostics`] looks through it.
    fn inner(&self) -> Option<&dyn Diagnostics> {
        None
    }
}

/// A controller's answer for one robot.
#[derive(Debug, Default)]
pub struct Decision {
    /// Velocity target handed to the actuator, m/s (|v| <= max speed).
    pub velocity: Vec2,
    /// The point the robot heads for this control step, for methods that choose one (the
    /// game's strategy x_i).
    pub strategy: Option<Vec2>,
    /// The method's own diagnostics, if it reports any.
    pub report: Option<Box<dyn Diagnostics>>,
}

impl Decision {
    /// A decision with only a velocity target.
    pub fn velocity(velocity: Vec2) -> Self {
        Self {
            velocity,
            ..Self::default()
        }
    }

    /// The method's diagnostics, if it reported diagnostics of type `T`.
    pub fn diagnostics<T: Diagnostics>(&self) -> Option<&T> {
        let mut d: &dyn Diagnostics = self.report.as_deref()?;
        loop {
            let any: &dyn std::any::Any = d;
            if let Some(t) = any.downcast_ref::<T>() {
                return Some(t);
            }
            d = d.inner()?;
        }
    }
}

/// The one interface every method implements: one robot's observation in, its decision
/// out. Implement it outside the crate and run it with
/// [`crate::sim::Builder::controller`] (see `examples/custom_controller.rs`).
pub trait Controller: Send + Sync {
    /// The method's name in summaries, `runs.csv` and recordings (no commas or spaces).
    fn name(&self) -> &str;

    /// Decides one robot's velocity target from its observation. `rng` is this robot's own
    /// stream for this step (a pure function of the run's seed, the step and the robot).
    fn decide(&self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision;

    /// Asks the controller to compute its costly diagnostics (those that do not change its
    /// decisions) only at every `steps`-th control step: 1, the default, at every step.
    /// `eval --gap-every` calls it; the game measures its Nash gap at the steps
    /// [`Observation::step`] a multiple of `steps`. 0: none of them (the game then neither
    /// measures its gap nor keeps its estimates, and its decisions carry no report).
    /// Controllers without such diagnostics ignore it.
    fn diagnose_every(&mut self, steps: u64) {
        let _ = steps;
    }
}

/// A controller of one robot that keeps state of its own (a filter, a plan, a learned
/// policy's hidden state): a run makes one per robot ([`crate::sim::Builder::robot_controllers`])
/// and calls it, `&mut`, only for its robot. Robots' controllers of one step may run on
/// different threads (each on one), hence `Send`.
pub trait RobotController: Send {
    /// Decides this robot's velocity target; `rng` as in [`Controller::decide`].
    fn decide(&mut self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision;

    /// As [`Controller::diagnose_every`].
    fn diagnose_every(&mut self, steps: u64) {
        let _ = steps;
    }
}

/// A boxed [`Controller`] serves as a [`RobotController`] (one controller per robot, each
/// with its own state, from a factory that makes shared-style controllers).
impl<C: Controller + ?Sized> RobotController for Box<C> {
    fn decide(&mut self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision {
        (**self).decide(obs, rng)
    }

    fn diagnose_every(&mut self, steps: u64) {
        (**self).diagnose_every(steps)
    }
}

/// Each robot's own random stream for one step, handed to [`TeamController::decide_all`]:
/// the same streams a [`Controller`] is given robot by robot.
pub trait RobotRngs {
    /// Robot `robot`'s stream for this step.
    fn robot(&mut self, robot: usize) -> &mut dyn rand::RngCore;
}

/// Decides for the whole team in one call: what a batched neural policy or a callback into
/// another language needs ([`crate::sim::Builder::team_controller`]).
pub trait TeamController: Send {
    /// The method's name in summaries, `runs.csv` and recordings (no commas or spaces).
    fn name(&self) -> &str;

    /// Decides for the robots of `observations` (each names its robot,
    /// [`Observation::robot`], in increasing order; robots driven from outside this step
    /// are left out): one decision per observation, in the same order.
    fn decide_all(
        &mut self,
        observations: &[Observation],
        rngs: &mut dyn RobotRngs,
    ) -> Vec<Decision>;

    /// As [`Controller::diagnose_every`].
    fn diagnose_every(&mut self, steps: u64) {
        let _ = steps;
    }
}

/// The built-in controllers a [`Method`] runs (unfiltered).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Base {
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
    /// The social force model (Helbing and Molnar 1995, [`social_force`]).
    SocialForce,
    /// HRVO, the hybrid reciprocal velocity obstacle (Snape et al. 2011, [`hrvo`]).
    Hrvo,
}

impl Base {
    /// Every base, in the order tables list them.
    pub const ALL: [Base; 8] = [
        Base::Game,
        Base::GameNoCohesion,
        Base::GameNoObstacle,
        Base::Greedy,
        Base::Random,
        Base::Orca,
        Base::Hrvo,
        Base::SocialForce,
    ];

    /// The base's name, and the name filtered by the CBF safety filter.
    fn names(self) -> (&'static str, &'static str) {
        match self {
            Base::Game => ("game", "game+cbf"),
            Base::GameNoCohesion => ("game-no-cohesion", "game-no-cohesion+cbf"),
            Base::GameNoObstacle => ("game-no-obstacle", "game-no-obstacle+cbf"),
            Base::Greedy => ("greedy", "greedy+cbf"),
            Base::Random => ("random", "random+cbf"),
            Base::Orca => ("orca", "orca+cbf"),
            Base::SocialForce => ("social-force", "social-force+cbf"),
            Base::Hrvo => ("hrvo", "hrvo+cbf"),
        }
    }
}

/// The methods a world file or the command line can name: a built-in controller, alone
/// (`game`) or wrapped in the CBF safety filter (`game+cbf`, [`cbf::CbfFilter`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Method {
    /// The controller.
    pub base: Base,
    /// Wrapped in the CBF safety filter.
    pub cbf: bool,
}

#[allow(non_upper_case_globals)]
impl Method {
    /// The paper's full game.
    pub const Game: Method = Method::of(Base::Game);
    /// The game with beta2 = 0.
    pub const GameNoCohesion: Method = Method::of(Base::GameNoCohesion);
    /// The game with beta3 = 0.
    pub const GameNoObstacle: Method = Method::of(Base::GameNoObstacle);
    /// Straight towards the goal, within the game's collision-free strategy set.
    pub const Greedy: Method = Method::of(Base::Greedy);
    /// A random direction each step, within the game's collision-free strategy set.
    pub const Random: Method = Method::of(Base::Random);
    /// ORCA.
    pub const Orca: Method = Method::of(Base::Orca);
    /// The social force model.
    pub const SocialForce: Method = Method::of(Base::SocialForce);
    /// HRVO.
    pub const Hrvo: Method = Method::of(Base::Hrvo);

    /// `base` unfiltered.
    pub const fn of(base: Base) -> Method {
        Method { base, cbf: false }
    }

    /// This method wrapped in the CBF safety filter.
    pub const fn filtered(self) -> Method {
        Method {
            base: self.base,
            cbf: true,
        }
    }

    /// The paper's five methods and ORCA: the default evaluation's.
    pub const PAPER_AND_ORCA: [Method; 6] = [
        Method::Game,
        Method::GameNoCohesion,
        Method::GameNoObstacle,
        Method::Greedy,
        Method::Random,
        Method::Orca,
    ];

    /// Every unfiltered method, in the order tables list them (each may also be named with
    /// `+cbf`).
    pub const ALL: [Method; 8] = [
        Method::Game,
        Method::GameNoCohesion,
        Method::GameNoObstacle,
        Method::Greedy,
        Method::Random,
        Method::Orca,
        Method::Hrvo,
        Method::SocialForce,
    ];

    /// The method's name in world files, on the command line and in outputs.
    pub fn name(self) -> &'static str {
        let (plain, filtered) = self.base.names();
        if self.cbf { filtered } else { plain }
    }

    /// The method called `name`: a base's name, or one followed by `+cbf`.
    pub fn parse(name: &str) -> Option<Method> {
        let (base, cbf) = match name.strip_suffix("+cbf") {
            Some(base) => (base, true),
            None => (name, false),
        };
        let base = Base::ALL.into_iter().find(|b| b.names().0 == base)?;
        Some(Method { base, cbf })
    }

    /// The names [`Method::parse`] knows, for messages.
    pub fn known() -> String {
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        format!(
            "{}, each also as NAME+cbf (the CBF safety filter)",
            names.join(", ")
        )
    }

    /// The controller this method runs with the game parameters `params` (the baselines
    /// use alpha and tau; ORCA its defaults with radius tau / 2, the social force and the
    /// CBF filter theirs for tau), heading for its target within `control_period` s at up
    /// to `max_speed` m/s, the filter bounding accelerations by `max_acceleration` m/s^2.
    pub fn controller_for(
        self,
        params: &game::GameParams,
        control_period: f64,
        max_speed: f64,
    ) -> Box<dyn Controller> {
        self.controller_with(
            params,
            &MethodParams::for_tau(params.tau),
            control_period,
            max_speed,
            f64::INFINITY,
        )
    }

    /// [`Method::controller_for`] with the social force's and the filter's parameters
    /// `more` and the actuator's acceleration bound.
    pub fn controller_with(
        self,
        params: &game::GameParams,
        more: &MethodParams,
        control_period: f64,
        max_speed: f64,
        max_acceleration: f64,
    ) -> Box<dyn Controller> {
        let base = Method::of(self.base);
        let game = |params: game::GameParams| -> Box<dyn Controller> {
            Box::new(game::GameController {
                name: base.name(),
                ..game::GameController::new(params, control_period, max_speed)
            })
        };
        let inner: Box<dyn Controller> = match self.base {
            Base::Game => game(params.clone()),
            Base::GameNoCohesion => game(game::GameParams {
                beta2: 0.0,
                ..params.clone()
            }),
            Base::GameNoObstacle => game(game::GameParams {
                beta3: 0.0,
                ..params.clone()
            }),
            Base::Greedy => Box::new(baselines::Greedy {
                params: params.clone(),
                control_period,
                max_speed,
            }),
            Base::Random => Box::new(baselines::RandomWalk {
                params: params.clone(),
                control_period,
                max_speed,
            }),
            Base::Orca => Box::new(orca::Orca::new(
                orca::OrcaParams::for_tau(params.tau),
                control_period,
                max_speed,
            )),
            Base::SocialForce => Box::new(social_force::SocialForce {
                params: more.social_force,
                control_period,
                max_speed,
            }),
            Base::Hrvo => Box::new(hrvo::Hrvo {
                params: more.hrvo,
                control_period,
                max_speed,
            }),
        };
        if self.cbf {
            Box::new(cbf::CbfFilter::new(
                inner,
                more.cbf,
                control_period,
                max_speed,
                max_acceleration,
            ))
        } else {
            inner
        }
    }
}

/// The parameters of the methods that have their own beyond the game's (the world file's
/// `controller.social_force` and `controller.cbf`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MethodParams {
    pub social_force: social_force::SocialForceParams,
    pub hrvo: hrvo::HrvoParams,
    pub cbf: cbf::CbfParams,
}

impl MethodParams {
    /// Both methods' defaults for the collision distance `tau` (agent radius tau / 2, the
    /// filter's safe distances tau and tau / 2).
    pub fn for_tau(tau: f64) -> Self {
        Self {
            social_force: social_force::SocialForceParams {
                radius: tau / 2.0,
                ..Default::default()
            },
            hrvo: hrvo::HrvoParams {
                radius: tau / 2.0,
                ..Default::default()
            },
            cbf: cbf::CbfParams::for_tau(tau),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The sensed obstacles a cost term counts, seen from `from`: each obstacle that `keep`
/// accepts (given its index and squared distance from `from`), or, where the observation
/// groups its obstacles, of each group only the accepted one nearest `from` (the first of
/// equals). Visited in the observation's order, each with its index.
pub fn for_each_obstacle(
    obs: &Observation,
    from: Vec2,
    mut keep: impl FnMut(usize, f64) -> bool,
    mut visit: impl FnMut(usize),
) {
    if obs.obstacle_groups.is_empty() {
        for (k, &o) in obs.obstacles.iter().enumerate() {
            if keep(k, (o - from).norm_squared()) {
                visit(k);
            }
        }
        return;
    }
    // (group, nearest obstacle, its squared distance), in the order the groups are met.
    let mut nearest: smallvec::SmallVec<[(u32, usize, f64); 16]> = smallvec::SmallVec::new();
    for (k, (&o, &g)) in obs.obstacles.iter().zip(&obs.obstacle_groups).enumerate() {
        let d2 = (o - from).norm_squared();
        if !keep(k, d2) {
            continue;
        }
        match nearest.iter_mut().find(|n| n.0 == g) {
            Some(n) if d2 < n.2 => (n.1, n.2) = (k, d2),
            Some(_) => {}
            None => nearest.push((g, k, d2)),
        }
    }
    nearest.sort_unstable_by_key(|n| n.1);
    for n in nearest {
        visit(n.1);
    }
}

/// `v` as a velocity target: zero if not finite, clipped to `max_speed`.
pub fn clip_speed(mut v: Vec2, max_speed: f64) -> Vec2 {
    if !crate::geom::finite(v) {
        v = Vec2::zeros();
    }
    let speed = v.norm();
    if speed > max_speed {
        v *= max_speed / speed;
    }
    v
}

/// The velocity a robot at `position` prefers towards `goal`: full speed, slower in the
/// last control period so as to stop on the goal.
pub fn preferred_velocity(position: Vec2, goal: Vec2, max_speed: f64, control_period: f64) -> Vec2 {
    let to_goal = goal - position;
    to_goal * (max_speed / to_goal.norm().max(1e-12)).min(1.0 / control_period)
}

/// A random vector of length below `max` in a uniformly random direction, from `rng`
/// (the direction drawn first): the small perturbation that breaks symmetric deadlocks.
pub fn random_push(rng: &mut dyn rand::RngCore, max: f64) -> Vec2 {
    let angle = rand::Rng::random_range(rng, 0.0..std::f64::consts::TAU);
    let size = rand::Rng::random_range(rng, 0.0..max);
    Vec2::new(angle.cos(), angle.sin()) * size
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
