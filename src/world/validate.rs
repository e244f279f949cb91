//! Validation: a parsed [`WorldFile`] becomes a checked [`World`], every field checked
//! with a message naming it, so nothing downstream re-checks input.

use crate::controller::Method;
use crate::controller::game::{ActionRule, GameParams, NeighbourGoals};
use std::path::Path;

use crate::geom::{Shape, Vec2, v2};
use crate::kinematics::{DiffDrive, Heading, Kinematics};

use super::schema::*;
use super::*;

pub(super) use super::checks::*;

fn count(field: &str, n: u64) -> Check<usize> {
    if n == 0 {
        return bad(field, "the team is empty: at least one robot is needed");
    }
    if n as usize > MAX_ROBOTS || n > MAX_ROBOTS as u64 {
        return bad(
            field,
            format!("{n} robots: at most {MAX_ROBOTS} are supported"),
        );
    }
    Ok(n as usize)
}

/// Turns a parsed world file into a checked world. Errors name the field and the value.
/// Map images are read relative to the current directory ([`validate_in`] for a world
/// file's own).
pub fn validate(f: WorldFile, default_name: &str) -> Check<World> {
    validate_in(f, default_name, Path::new(""))
}

/// [`validate`], with map images read relative to `dir` (the world file's directory).
pub fn validate_in(f: WorldFile, default_name: &str, dir: &Path) -> Check<World> {
    let s = &f.simulation;
    let (physics_dt, control_period, substeps) = simulation(s)?;
    let team = team(&f.team, f.seed)?;
    let goal = goal(&f.goal, &team.start)?;
    let reach_threshold = positive("reach_threshold", f.reach_threshold)?;
    let super::obstacles::Obstacles {
        shapes: obstacles,
        maps,
        files,
        groups: obstacle_groups,
    } = super::obstacles::obstacles(&f.obstacles, dir)?;
    let (method, game, sensor) = controller(&f.controller, team.radius, s.allow_collisions)?;
    let method_params = method_params(&f.controller, game.tau)?;
    let sensor = sensing(&f.sensor, sensor)?;
    let randomize = randomize(&f.randomize)?;
    check_start(&team, &obstacles)?;
    let gate = gate(&f.gate)?;
    let name = if f.name.is_empty() {
        default_name.to_owned()
    } else {
        f.name.clone()
    };
    Ok(World {
        name,
        seed: f.seed,
        physics_dt,
        control_period,
        substeps: substeps as u32,
        max_steps: s.max_steps,
        stop_at_goal: s.stop_at_goal,
        team,
        goal,
        reach_threshold,
        obstacles,
        obstacle_groups,
        maps,
        sensor,
        method,
        game,
        method_params,
        randomize,
        gate,
        instance: None,
        files,
    })
}

/// The simulation block: the physics step, the control period (a whole number of physics
/// steps, returned as `substeps`) and the step limit.
fn simulation(s: &SimulationSpec) -> Check<(f64, f64, f64)> {
    let physics_dt = positive("simulation.physics_dt", s.physics_dt)?;
    let control_period = positive("simulation.control_period", s.control_period)?;
    let ratio = control_period / physics_dt;
    let substeps = ratio.round();
    if (ratio - substeps).abs() > 1e-6 * ratio.max(1.0) || substeps < 1.0 {
        return bad(
            "simulation.control_period",
            format!(
                "{control_period} s is not a whole multiple of simulation.physics_dt = {physics_dt} s"
            ),
        );
    }
    if substeps > 10_000.0 {
        return bad(
            "simulation.control_period",
            format!("{substeps} physics steps per control step: at most 10000"),
        );
    }
    if s.max_steps == 0 || s.max_steps > MAX_STEPS {
        return bad(
            "simulation.max_steps",
            format!("must be between 1 and {MAX_STEPS}, got {}", s.max_steps),
        );
    }
    Ok((physics_dt, control_period, substeps))
}

/// The team: the robots' size, mass, limits, drive and start positions.
fn team(t: &TeamSpec, seed: u64) -> Check<Team> {
    let radius = positive("team.radius", t.radius)?;
    let mass = positive("team.mass", t.mass)?;
    if mass > MAX_MASS {
        return bad(
            "team.mass",
            format!(
                "{} kg: at most {MAX_MASS:e} kg (rapier's f32 mass and inertia overflow beyond)",
                crate::text::fmt_err(mass)
            ),
        );
    }
    let max_speed = positive("team.max_speed", t.max_speed)?;
    let max_acceleration = positive("team.max_acceleration", t.max_acceleration)?;
    let kinematics = kinematics(&t.kinematics, radius)?;
    let start = start_positions(&t.start, seed)?;
    Ok(Team {
        start,
        radius,
        mass,
        max_speed,
        max_acceleration,
        kinematics,
    })
}

/// The robots' start positions (a grid's jitter drawn from the world's `seed`).
fn start_positions(spec: &StartSpec, seed: u64) -> Check<Vec<Vec2>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = match spec {
        StartSpec::Grid {
            count: n,
            columns,
            spacing,
            center,
            jitter,
        } => {
            let n = count("team.start.Grid.count", *n)?;
            if *columns == 0 {
                return bad("team.start.Grid.columns", "must be at least 1, got 0");
            }
            let columns = (*columns).min(n as u64) as usize;
            let spacing = positive("team.start.Grid.spacing", *spacing)?;
            let center = point("team.start.Grid.center", *center)?;
            let jitter = range("team.start.Grid.jitter", *jitter)?;
            let rows = n.div_ceil(columns);
            let origin = center
                - v2(
                    (columns - 1) as f64 * spacing / 2.0,
                    (rows - 1) as f64 * spacing / 2.0,
                );
            (0..n)
                .map(|k| {
                    let mut p = origin + v2((k % columns) as f64, (k / columns) as f64) * spacing;
                    if jitter > 0.0 {
                        p += v2(
                            rng.random_range(-jitter..=jitter),
                            rng.random_range(-jitter..=jitter),
                        );
                    }
                    p
                })
                .collect::<Vec<_>>()
        }
        StartSpec::Circle {
            count: n,
            radius: r,
            center,
        } => {
            let n = count("team.start.Circle.count", *n)?;
            let r = positive("team.start.Circle.radius", *r)?;
            let c = point("team.start.Circle.center", *center)?;
            (0..n)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / n as f64;
                    c + v2(r * a.cos(), r * a.sin())
                })
                .collect()
        }
        StartSpec::Positions(ps) => {
            count("team.start", ps.len() as u64)?;
            ps.iter()
                .enumerate()
                .map(|(k, p)| point(&format!("team.start[{k}]"), *p))
                .collect::<Check<Vec<_>>>()?
        }
    };
    Ok(start)
}

/// Where the team goes, given the robots' `start` (for goals per robot).
fn goal(spec: &GoalSpec, start: &[Vec2]) -> Check<Goal> {
    let goal = match spec {
        GoalSpec::Fixed(g) => Goal::Fixed(point("goal", *g)?),
        GoalSpec::Moving { waypoints, speed } => {
            if waypoints.is_empty() {
                return bad("goal.waypoints", "needs at least one waypoint");
            }
            let waypoints = waypoints
                .iter()
                .enumerate()
                .map(|(k, p)| point(&format!("goal.waypoints[{k}]"), *p))
                .collect::<Check<Vec<_>>>()?;
            let speed = positive("goal.speed", *speed)?;
            Goal::Moving { waypoints, speed }
        }
        GoalSpec::PerRobot(list) => {
            if list.len() != start.len() {
                return bad(
                    "goal",
                    format!(
                        "PerRobot lists {} goals for {} robots: give one per robot",
                        list.len(),
                        start.len()
                    ),
                );
            }
            let goals = list
                .iter()
                .enumerate()
                .map(|(k, p)| point(&format!("goal[{k}]"), *p))
                .collect::<Check<Vec<_>>>()?;
            Goal::PerRobot {
                goals,
                rule: GoalRule::Listed,
            }
        }
        GoalSpec::Antipodal(c) => {
            let rule = GoalRule::Antipodal(point("goal", *c)?);
            per_robot_by_rule(rule, start)?
        }
        GoalSpec::MirrorX(x) => {
            let x = point("goal", (*x, 0.0))?.x;
            per_robot_by_rule(GoalRule::MirrorX(x), start)?
        }
    };
    Ok(goal)
}

/// The controller: its method, the game's parameters (checked against the robots'
/// `radius`) and the sensor.
fn controller(
    c: &ControllerSpec,
    radius: f64,
    allow_collisions: bool,
) -> Check<(Method, GameParams, Sensor)> {
    let Some(method) = Method::parse(&c.method) else {
        return bad(
            "controller.method",
            format!("unknown method {:?}; known: {}", c.method, Method::known()),
        );
    };
    let game = game_params(c)?;
    if game.tau < 2.0 * radius && !allow_collisions {
        return bad(
            "controller.tau",
            format!(
                "{} m is below the robots' diameter {} m, so the strategy constraints let robots overlap; to study collisions on purpose set simulation.allow_collisions: true",
                game.tau,
                2.0 * radius
            ),
        );
    }
    let sensor = Sensor {
        occlusion: super::schema::Occlusion::None,
        fov: std::f64::consts::TAU,
        dropout: 0.0,
        latency: 0,
        range_noise: 0.0,
        bearing_noise: 0.0,
        lidar: None,
        range: positive("controller.sensing_distance", c.sensing_distance)?,
    };
    if sensor.range <= game.ideal_distance {
        return bad(
            "controller.sensing_distance",
            format!(
                "{} must exceed controller.ideal_distance = {}: robots at the ideal distance must sense each other",
                sensor.range, game.ideal_distance
            ),
        );
    }
    Ok((method, game, sensor))
}

/// The social force's and the CBF filter's parameters, each given one in its range.
fn method_params(c: &ControllerSpec, tau: f64) -> Check<crate::controller::MethodParams> {
    let mut m = crate::controller::MethodParams::for_tau(tau);
    let sf = &c.social_force;
    let set = |field: &str, v: Option<f64>, default: f64, ok: &dyn Fn(f64) -> bool, range: &str| {
        match v {
            None => Ok(default),
            Some(x) if x.is_finite() && ok(x) => Ok(x),
            Some(x) => bad(
                format!("controller.{field}"),
                format!("{}: must be {range}", crate::text::fmt_err(x)),
            ),
        }
    };
    let pos = |x: f64| x > 0.0;
    let nonneg = |x: f64| x >= 0.0;
    let p = &mut m.social_force;
    p.relaxation_time = set(
        "social_force.relaxation_time",
        sf.relaxation_time,
        p.relaxation_time,
        &pos,
        "positive",
    )?;
    p.neighbour_strength = set(
        "social_force.neighbour_strength",
        sf.neighbour_strength,
        p.neighbour_strength,
        &nonneg,
        "zero or positive",
    )?;
    p.neighbour_range = set(
        "social_force.neighbour_range",
        sf.neighbour_range,
        p.neighbour_range,
        &pos,
        "positive",
    )?;
    p.obstacle_strength = set(
        "social_force.obstacle_strength",
        sf.obstacle_strength,
        p.obstacle_strength,
        &nonneg,
        "zero or positive",
    )?;
    p.obstacle_range = set(
        "social_force.obstacle_range",
        sf.obstacle_range,
        p.obstacle_range,
        &pos,
        "positive",
    )?;
    p.fov_deg = set(
        "social_force.fov_deg",
        sf.fov_deg,
        p.fov_deg,
        &|x| x > 0.0 && x <= 360.0,
        "in (0, 360]",
    )?;
    p.outside_weight = set(
        "social_force.outside_weight",
        sf.outside_weight,
        p.outside_weight,
        &|x| (0.0..=1.0).contains(&x),
        "in [0, 1]",
    )?;
    p.fluctuation = set(
        "social_force.fluctuation",
        sf.fluctuation,
        p.fluctuation,
        &nonneg,
        "zero or positive",
    )?;
    let f = &c.cbf;
    let q = &mut m.cbf;
    q.gamma = set("cbf.gamma", f.gamma, q.gamma, &pos, "positive")?;
    q.robot_distance = set(
        "cbf.robot_distance",
        f.robot_distance,
        q.robot_distance,
        &nonneg,
        "zero or positive",
    )?;
    q.obstacle_distance = set(
        "cbf.obstacle_distance",
        f.obstacle_distance,
        q.obstacle_distance,
        &nonneg,
        "zero or positive",
    )?;
    Ok(m)
}

/// The game's parameters, each in its range.
fn game_params(c: &ControllerSpec) -> Check<GameParams> {
    let game = GameParams {
        alpha: positive("controller.alpha", c.alpha)?,
        beta1: non_negative("controller.beta1", c.beta1)?,
        beta2: non_negative("controller.beta2", c.beta2)?,
        beta3: non_negative("controller.beta3", c.beta3)?,
        ideal_distance: positive("controller.ideal_distance", c.ideal_distance)?,
        tau: non_negative("controller.tau", c.tau)?,
        tolerance: positive("controller.tolerance", c.tolerance)?,
        max_iterations: match c.max_iterations {
            1..=1000 => c.max_iterations as u32,
            n => {
                return bad(
                    "controller.max_iterations",
                    format!("must be 1 to 1000, got {n}"),
                );
            }
        },
        action: match c.action {
            ActionSpec::Unit => ActionRule::Unit,
            ActionSpec::Clamped => ActionRule::Clamped,
        },
        candidate_directions: match c.candidate_directions {
            4..=360 => c.candidate_directions as u32,
            n => {
                return bad(
                    "controller.candidate_directions",
                    format!("must be 4 to 360, got {n}"),
                );
            }
        },
        predictive_constraints: c.predictive_constraints,
        relaxation: match c.relaxation {
            r if r > 0.0 && r <= 1.0 => r,
            r => {
                return bad(
                    "controller.relaxation",
                    format!("must be in (0, 1], got {r}"),
                );
            }
        },
        neighbour_goals: match c.neighbour_goals {
            NeighbourGoalsSpec::Velocity => NeighbourGoals::Velocity,
            NeighbourGoalsSpec::Known => NeighbourGoals::Known,
            NeighbourGoalsSpec::Own => NeighbourGoals::Own,
        },
    };
    Ok(game)
}

/// The ranges of the randomised instances.
fn randomize(r: &RandomizeSpec) -> Check<Randomize> {
    let randomize = Randomize {
        start_offset: range_point("randomize.start_offset", r.start_offset)?,
        start_rotation: angle_range("randomize.start_rotation_deg", r.start_rotation_deg)?
            .to_radians(),
        robot_jitter: range("randomize.robot_jitter", r.robot_jitter)?,
        obstacle_offset: range_point("randomize.obstacle_offset", r.obstacle_offset)?,
        obstacle_rotation: angle_range("randomize.obstacle_rotation_deg", r.obstacle_rotation_deg)?
            .to_radians(),
        goal_offset: range_point("randomize.goal_offset", r.goal_offset)?,
    };
    Ok(randomize)
}

/// A distance drawn within [-x, x]: zero or positive and at most the coordinates' range.
fn range(field: &str, x: f64) -> Check<f64> {
    let x = non_negative(field, x)?;
    if x > 2.0 * MAX_COORD {
        return bad(
            field,
            format!(
                "{} m: at most {} m (the coordinates lie within +-{MAX_COORD} m)",
                crate::text::fmt_err(x),
                2.0 * MAX_COORD
            ),
        );
    }
    Ok(x)
}

/// [`range`] of both coordinates.
fn range_point(field: &str, p: P2) -> Check<Vec2> {
    Ok(v2(range(field, p.0)?, range(field, p.1)?))
}

/// An angle drawn within [-x, x] degrees: zero to 180.
fn angle_range(field: &str, x: f64) -> Check<f64> {
    let x = non_negative(field, x)?;
    if x > 180.0 {
        return bad(
            field,
            format!(
                "{} degrees: at most 180 (every way)",
                crate::text::fmt_err(x)
            ),
        );
    }
    Ok(x)
}

/// The team's start in the world: each robot within the coordinates' range, a heading per
/// robot when listed, obstacles and robots of a size the physics resolves, and the robots
/// apart from each other and from the obstacles.
fn check_start(team: &Team, obstacles: &[Shape]) -> Check<()> {
    let (start, radius, kinematics) = (&team.start, team.radius, &team.kinematics);
    for (i, p) in start.iter().enumerate() {
        within(&format!("team.start (robot {i})"), *p)?;
    }
    if let Some(DiffDrive {
        heading: Heading::PerRobot(headings),
        ..
    }) = kinematics.differential()
        && headings.len() != start.len()
    {
        return bad(
            "team.kinematics.DifferentialDrive.heading",
            format!(
                "PerRobot lists {} headings for {} robots: give one per robot",
                headings.len(),
                start.len()
            ),
        );
    }
    for (k, o) in obstacles.iter().enumerate() {
        if o.bounding_radius() > MAX_COORD {
            return bad(
                format!("obstacles[{k}]"),
                format!("larger than {MAX_COORD} m"),
            );
        }
    }
    if radius > MAX_COORD {
        return bad("team.radius", format!("{radius} m: at most {MAX_COORD} m"));
    }
    check_placement(start, radius, obstacles)?;
    Ok(())
}

/// The gate line, if any: two distinct points.
fn gate(points: &[P2]) -> Check<Option<(Vec2, Vec2)>> {
    let gate = match points {
        [] => None,
        [a, b] => {
            let (a, b) = (point("gate[0]", *a)?, point("gate[1]", *b)?);
            if (b - a).norm() < super::obstacles::MIN_EDGE {
                return bad(
                    "gate",
                    "the gate's two points are the same: it has no length",
                );
            }
            Some((a, b))
        }
        other => {
            return bad(
                "gate",
                format!("{} points: a gate line has exactly 2", other.len()),
            );
        }
    };
    Ok(gate)
}

/// The robots' drive, checked against their radius (wheels and tracked point within the
/// disk).
fn kinematics(k: &KinematicsSpec, radius: f64) -> Check<Kinematics> {
    let KinematicsSpec::DifferentialDrive {
        wheel_base,
        max_wheel_speed,
        max_wheel_acceleration,
        lookahead,
        reverse,
        heading,
    } = k
    else {
        return Ok(Kinematics::Holonomic);
    };
    let field = |name: &str| format!("team.kinematics.DifferentialDrive.{name}");
    let wheel_base = positive(&field("wheel_base"), *wheel_base)?;
    if wheel_base > 2.0 * radius {
        return bad(
            field("wheel_base"),
            format!(
                "{wheel_base} m: the wheels must fit under the robot, at most its diameter {} m",
                2.0 * radius
            ),
        );
    }
    let lookahead = positive(&field("lookahead"), *lookahead)?;
    if lookahead > radius {
        return bad(
            field("lookahead"),
            format!(
                "{lookahead} m: the tracked point must lie within the robot, at most its radius {radius} m"
            ),
        );
    }
    let heading = match heading {
        HeadingSpec::TowardsGoal => Heading::TowardsGoal,
        HeadingSpec::Degrees(d) => {
            Heading::Angle(finite(&field("heading.Degrees"), *d)?.to_radians())
        }
        HeadingSpec::PerRobot(ds) => Heading::PerRobot(
            ds.iter()
                .enumerate()
                .map(|(k, d)| {
                    Ok(finite(&field(&format!("heading.PerRobot[{k}]")), *d)?.to_radians())
                })
                .collect::<Check<_>>()?,
        ),
    };
    Ok(Kinematics::DifferentialDrive(DiffDrive {
        wheel_base,
        max_wheel_speed: positive(&field("max_wheel_speed"), *max_wheel_speed)?,
        max_wheel_acceleration: positive(
            &field("max_wheel_acceleration"),
            *max_wheel_acceleration,
        )?,
        lookahead,
        reverse: *reverse,
        heading,
    }))
}

/// The heaviest robot accepted, kg (the largest mass the property test of accepted worlds
/// runs; at 1e308 rapier's f32 mass is infinite and the robot goes non-finite).
const MAX_MASS: f64 = 1e9;

/// Robots must start apart from each other and outside every obstacle.
pub(super) fn check_placement(start: &[Vec2], radius: f64, obstacles: &[Shape]) -> Check<()> {
    // Robots closer than a diameter share or neighbour a grid cell of that size.
    let cell = 2.0 * radius;
    let key = |p: &Vec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> =
        std::collections::HashMap::new();
    for (i, p) in start.iter().enumerate() {
        let (cx, cy) = key(p);
        let mut first: Option<(usize, f64)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                let k = (cx.saturating_add(dx), cy.saturating_add(dy));
                for &j in grid.get(&k).map_or(&[][..], |v| v) {
                    let d = (p - start[j]).norm();
                    if d < 2.0 * radius && first.is_none_or(|(fj, _)| j < fj) {
                        first = Some((j, d));
                    }
                }
            }
        }
        if let Some((j, d)) = first {
            return bad(
                "team.start",
                format!(
                    "robots {j} and {i} overlap at the start: centres {d:.3} m apart, diameter {:.3} m",
                    2.0 * radius
                ),
            );
        }
        grid.entry((cx, cy)).or_default().push(i);
        for (k, o) in obstacles.iter().enumerate() {
            let d = o.signed_distance(*p);
            if d < radius {
                return bad(
                    "team.start",
                    format!(
                        "robot {i} starts inside or touching obstacle {k} (surface {d:.3} m from its centre, radius {radius})"
                    ),
                );
            }
        }
    }
    Ok(())
}

/// Attempts at drawing an instance whose robots start clear of each other and of the
/// obstacles before giving up.
pub(super) const INSTANCE_ATTEMPTS: u64 = 1000;

/// Per-robot goals by `rule` from `start`.
pub(super) fn per_robot_by_rule(rule: GoalRule, start: &[Vec2]) -> Check<Goal> {
    let goals = rule.apply(start).expect("a rule gives goals");
    for (k, g) in goals.iter().enumerate() {
        point(&format!("goal (robot {k}'s)"), (g.x, g.y))?;
    }
    Ok(Goal::PerRobot { goals, rule })
}

/// Most beams of `sensor.lidar.rays`.
pub const MAX_RAYS: u32 = 4096;

/// Most control steps of `sensor.latency` (the steps a run keeps of its past).
pub const MAX_LATENCY: u64 = 100;

/// The sensor's line of sight, field of view and faults (`sensor`), beside its range.
fn sensing(spec: &super::schema::SensorSpec, range: Sensor) -> Check<Sensor> {
    let fov = spec.fov_deg;
    if !(fov.is_finite() && fov > 0.0 && fov <= 360.0) {
        return bad(
            "sensor.fov_deg",
            format!(
                "must be above 0 and at most 360 degrees, got {}",
                crate::text::fmt_err(fov)
            ),
        );
    }
    if !(spec.dropout.is_finite() && (0.0..1.0).contains(&spec.dropout)) {
        return bad(
            "sensor.dropout",
            format!(
                "must be a probability from 0 up to (not including) 1, got {}",
                crate::text::fmt_err(spec.dropout)
            ),
        );
    }
    if spec.latency > MAX_LATENCY {
        return bad(
            "sensor.latency",
            format!("at most {MAX_LATENCY} control steps, got {}", spec.latency),
        );
    }
    non_negative("sensor.range_noise", spec.range_noise)?;
    non_negative("sensor.bearing_noise_deg", spec.bearing_noise_deg)?;
    let l = &spec.lidar;
    let lidar = if l.rays == 0 {
        None
    } else {
        if l.rays > MAX_RAYS {
            return bad(
                "sensor.lidar.rays",
                format!("at most {MAX_RAYS} beams, got {}", l.rays),
            );
        }
        let range = positive("sensor.lidar.range", l.range)?;
        if range > crate::world::MAX_COORD {
            return bad(
                "sensor.lidar.range",
                format!("at most {} m", crate::world::MAX_COORD),
            );
        }
        if !(l.fov_deg.is_finite() && l.fov_deg > 0.0 && l.fov_deg <= 360.0) {
            return bad(
                "sensor.lidar.fov_deg",
                format!(
                    "must be above 0 and at most 360 degrees, got {}",
                    crate::text::fmt_err(l.fov_deg)
                ),
            );
        }
        non_negative("sensor.lidar.noise", l.noise)?;
        if l.points == 0 || l.points > l.rays {
            return bad(
                "sensor.lidar.points",
                format!(
                    "from 1 to the number of rays ({}), got {}",
                    l.rays, l.points
                ),
            );
        }
        Some(crate::world::Lidar {
            rays: l.rays,
            range,
            fov: if l.fov_deg == 360.0 {
                std::f64::consts::TAU
            } else {
                l.fov_deg.to_radians()
            },
            noise: l.noise,
            points: l.points,
        })
    };
    Ok(Sensor {
        lidar,
        dropout: spec.dropout,
        latency: spec.latency,
        range_noise: spec.range_noise,
        bearing_noise: spec.bearing_noise_deg.to_radians(),
        occlusion: spec.occlusion,
        fov: if fov == 360.0 {
            std::f64::consts::TAU
        } else {
            fov.to_radians()
        },
        ..range
    })
}
