//! Validation: a parsed [`WorldFile`] becomes a checked [`World`], every field checked
//! with a message naming it, so nothing downstream re-checks input.

use crate::controller::Method;
use crate::controller::game::{ActionRule, GameParams, NeighbourGoals};
use std::path::Path;

use crate::geom::{Shape, Vec2, v2};
use crate::kinematics::{DiffDrive, Heading, Kinematics};

use super::schema::*;
use super::*;

pub(super) type Check<T> = Result<T, (String, String)>;

fn bad<T>(field: impl Into<String>, message: impl Into<String>) -> Check<T> {
    Err((field.into(), message.into()))
}

fn finite(field: &str, x: f64) -> Check<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        bad(field, format!("must be a finite number, got {x}"))
    }
}

fn positive(field: &str, x: f64) -> Check<f64> {
    finite(field, x)?;
    if x > 0.0 {
        Ok(x)
    } else {
        bad(field, format!("must be positive, got {x}"))
    }
}

fn non_negative(field: &str, x: f64) -> Check<f64> {
    finite(field, x)?;
    if x >= 0.0 {
        Ok(x)
    } else {
        bad(field, format!("must be zero or positive, got {x}"))
    }
}

fn point(field: &str, p: P2) -> Check<Vec2> {
    if !(p.0.is_finite() && p.1.is_finite()) {
        return bad(
            field,
            format!("must be a finite point, got ({}, {})", p.0, p.1),
        );
    }
    within(field, v2(p.0, p.1))
}

fn within(field: &str, p: Vec2) -> Check<Vec2> {
    if p.x.abs() > MAX_COORD || p.y.abs() > MAX_COORD {
        return bad(
            field,
            format!(
                "({}, {}) lies beyond +-{MAX_COORD} m, where f32 physics loses millimetre resolution",
                p.x, p.y
            ),
        );
    }
    Ok(p)
}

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
    let (obstacles, maps) = obstacles(&f.obstacles, dir)?;
    let (method, game, sensor) = controller(&f.controller, team.radius, s.allow_collisions)?;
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
        maps,
        sensor,
        method,
        game,
        randomize,
        gate,
        instance: None,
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
            let n = count("team.start.count", *n)?;
            if *columns == 0 {
                return bad("team.start.columns", "must be at least 1, got 0");
            }
            let columns = (*columns).min(n as u64) as usize;
            let spacing = positive("team.start.spacing", *spacing)?;
            let center = point("team.start.center", *center)?;
            let jitter = non_negative("team.start.jitter", *jitter)?;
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
            let n = count("team.start.count", *n)?;
            let r = positive("team.start.radius", *r)?;
            let c = point("team.start.center", *center)?;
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

/// The obstacles as shapes, and the map layers they include (images read relative to
/// `dir`).
fn obstacles(
    specs: &[ObstacleSpec],
    dir: &Path,
) -> Check<(Vec<Shape>, Vec<std::sync::Arc<map::Layer>>)> {
    let mut obstacles = Vec::with_capacity(specs.len());
    let mut maps = Vec::new();
    for (k, o) in specs.iter().enumerate() {
        let field = |name: &str| format!("obstacles[{k}].{name}");
        let shape = match o {
            ObstacleSpec::Polygon { points } => {
                obstacles.push(polygon(&field("points"), points)?);
                continue;
            }
            ObstacleSpec::Map {
                image,
                resolution,
                origin,
                threshold,
            } => {
                let resolution = positive(&field("resolution"), *resolution)?;
                let origin = point(&field("origin"), *origin)?;
                let threshold = finite(&field("threshold"), *threshold)?;
                if !(0.0..1.0).contains(&threshold) {
                    return bad(
                        field("threshold"),
                        format!("{threshold}: an occupancy in [0, 1)"),
                    );
                }
                let path = dir.join(image);
                let grid = super::map::read(&path, threshold)
                    .map_err(|e| (field("image"), e.to_string()))?;
                let far = origin + v2(grid.width as f64, grid.height as f64) * resolution;
                within(&field("resolution"), far)?;
                obstacles.extend(super::map::blocks(&grid, resolution, origin));
                maps.push(std::sync::Arc::new(super::map::Layer {
                    grid,
                    resolution,
                    origin,
                }));
                continue;
            }
            ObstacleSpec::Wall { points, thickness } => {
                let half = positive(&field("thickness"), *thickness)? / 2.0;
                let ps = vertices(&field("points"), points, 2)?;
                for (j, w) in ps.windows(2).enumerate() {
                    if (w[1] - w[0]).norm() < MIN_EDGE {
                        return bad(
                            field("points"),
                            format!("segment {j} from point {j} to {} has zero length", j + 1),
                        );
                    }
                    obstacles.push(Shape::Wall {
                        a: w[0],
                        b: w[1],
                        half_thickness: half,
                    });
                }
                continue;
            }
            ObstacleSpec::Point { center, radius } => Shape::Disk {
                center: point(&field("center"), *center)?,
                radius: positive(&field("radius"), *radius)?,
            },
            ObstacleSpec::Square {
                center,
                side,
                angle_deg,
            } => {
                let h = positive(&field("side"), *side)? / 2.0;
                Shape::Rect {
                    center: point(&field("center"), *center)?,
                    half_extents: v2(h, h),
                    angle: finite(&field("angle_deg"), *angle_deg)?.to_radians(),
                }
            }
            ObstacleSpec::Rect {
                center,
                width,
                height,
                angle_deg,
            } => Shape::Rect {
                center: point(&field("center"), *center)?,
                half_extents: v2(
                    positive(&field("width"), *width)? / 2.0,
                    positive(&field("height"), *height)? / 2.0,
                ),
                angle: finite(&field("angle_deg"), *angle_deg)?.to_radians(),
            },
        };
        obstacles.push(shape);
    }
    Ok((obstacles, maps))
}

/// The controller: its method, the game's parameters (checked against the robots'
/// `radius`) and the sensor.
fn controller(
    c: &ControllerSpec,
    radius: f64,
    allow_collisions: bool,
) -> Check<(Method, GameParams, Sensor)> {
    let Some(method) = Method::parse(&c.method) else {
        let known: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        return bad(
            "controller.method",
            format!("unknown method {:?}; known: {}", c.method, known.join(", ")),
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
        start_offset: non_negative_point("randomize.start_offset", r.start_offset)?,
        start_rotation: non_negative("randomize.start_rotation_deg", r.start_rotation_deg)?
            .to_radians(),
        robot_jitter: non_negative("randomize.robot_jitter", r.robot_jitter)?,
        obstacle_offset: non_negative_point("randomize.obstacle_offset", r.obstacle_offset)?,
        obstacle_rotation: non_negative(
            "randomize.obstacle_rotation_deg",
            r.obstacle_rotation_deg,
        )?
        .to_radians(),
        goal_offset: non_negative_point("randomize.goal_offset", r.goal_offset)?,
    };
    Ok(randomize)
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
            if (b - a).norm() < MIN_EDGE {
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

/// The shortest edge or wall segment accepted, m.
const MIN_EDGE: f64 = 1e-6;

/// The points of a polygon or a wall, at least `min` of them, each finite and within the
/// world.
fn vertices(field: &str, points: &[P2], min: usize) -> Check<Vec<Vec2>> {
    if points.len() < min {
        return bad(
            field,
            format!("{} points: at least {min} are needed", points.len()),
        );
    }
    points
        .iter()
        .enumerate()
        .map(|(k, p)| point(&format!("{field}[{k}]"), *p))
        .collect()
}

/// A simple polygon from its vertices, counter-clockwise.
fn polygon(field: &str, points: &[P2]) -> Check<Shape> {
    let mut ps = vertices(field, points, 3)?;
    let n = ps.len();
    for k in 0..n {
        if (ps[(k + 1) % n] - ps[k]).norm() < MIN_EDGE {
            return bad(
                field,
                format!("edge {k} from point {k} to {} has zero length", (k + 1) % n),
            );
        }
    }
    // Edges that are not neighbours must not touch; neighbours meet only at their vertex.
    for i in 0..n {
        for j in i + 1..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            let (a, b) = (ps[i], ps[(i + 1) % n]);
            let (c, d) = (ps[j], ps[(j + 1) % n]);
            let crossing = if adjacent {
                // Folding back along the other edge: both leave their shared vertex the
                // same way.
                let (u, w) = if j == i + 1 {
                    (a - b, d - c)
                } else {
                    (b - a, c - d)
                };
                let cross = u.x * w.y - u.y * w.x;
                cross.abs() <= 1e-12 * u.norm() * w.norm() && u.dot(&w) > 0.0
            } else {
                segments_touch(a, b, c, d)
            };
            if crossing {
                return bad(
                    field,
                    format!("edges {i} and {j} cross: the polygon must be simple"),
                );
            }
        }
    }
    let twice_area: f64 = (0..n)
        .map(|k| {
            let (p, q) = (ps[k], ps[(k + 1) % n]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    if twice_area < 0.0 {
        ps.reverse();
    }
    Ok(Shape::Polygon { points: ps })
}

/// Whether the segments a-b and c-d share a point.
fn segments_touch(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let orient = |p: Vec2, q: Vec2, r: Vec2| {
        let v = (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x);
        if v.abs() <= 1e-12 { 0.0 } else { v.signum() }
    };
    let on = |p: Vec2, q: Vec2, r: Vec2| {
        r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    (o1 != o2 && o3 != o4)
        || (o1 == 0.0 && on(a, b, c))
        || (o2 == 0.0 && on(a, b, d))
        || (o3 == 0.0 && on(c, d, a))
        || (o4 == 0.0 && on(c, d, b))
}

fn non_negative_point(field: &str, p: P2) -> Check<Vec2> {
    Ok(v2(non_negative(field, p.0)?, non_negative(field, p.1)?))
}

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
