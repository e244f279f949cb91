//! The paper's metrics (Section IV), as pure functions of a frame's state.

mod amg;
mod cohesion;
mod connectivity;
pub mod estimation;
mod graph;
mod kernels;
mod lobpcg;
#[cfg(test)]
mod tests;

use crate::geom::{Shape, Vec2};
use crate::sensing::Neighbours;

use cohesion::Cohesion;
use connectivity::Connectivity;

pub use cohesion::{
    COHESION_DIRECTIONS, COHESION_MAX_RELATIVE_ERROR, EXACT_COHESION_MAX, cohesion,
};
pub use connectivity::{
    algebraic_connectivity, algebraic_connectivity_dense, connectivity, laplacian,
};

/// Team metrics of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Metrics {
    /// Mean pairwise distance between robots, m (ideal: R). 0 for a single robot.
    pub cohesion: f64,
    /// 100 * lambda2 / N of the sensing-range graph's Laplacian: 100 for a complete graph,
    /// 0 when disconnected (and for a single robot).
    pub connectivity: f64,
    /// Mean over robots of the surface-to-surface distance to the nearest obstacle, m
    /// (infinite when there are no obstacles).
    pub nearest_obstacle_mean: f64,
    /// The smallest such distance over the robots, m.
    pub nearest_obstacle_min: f64,
    /// Distance from the team's centroid to the goal, m; with per-robot goals, the mean
    /// over robots of the distance to their own goals.
    pub distance_to_goal: f64,
    /// Mean robot speed, m/s.
    pub mean_speed: f64,
    /// The team goal's centroid distance below T (and a moving goal arrived); with per-robot
    /// goals, every robot within T of its own.
    pub reached: bool,
}

impl Metrics {
    /// Visits the named values, in this order: `cohesion`, `connectivity`,
    /// `nearest_obstacle_mean`, `nearest_obstacle_min`, `distance_to_goal`, `mean_speed`,
    /// `reached` (1 or 0).
    pub fn values(&self, visit: &mut dyn FnMut(&'static str, f64)) {
        visit("cohesion", self.cohesion);
        visit("connectivity", self.connectivity);
        visit("nearest_obstacle_mean", self.nearest_obstacle_mean);
        visit("nearest_obstacle_min", self.nearest_obstacle_min);
        visit("distance_to_goal", self.distance_to_goal);
        visit("mean_speed", self.mean_speed);
        visit("reached", if self.reached { 1.0 } else { 0.0 });
    }
}

/// Computes a frame's metrics, keeping what helps the next frame (the previous Fiedler
/// vector, the previous frame's sort orders): the answers do not depend on that state, only
/// the time they take.
#[derive(Debug, Default)]
pub struct Meter {
    cohesion: Cohesion,
    connectivity: Connectivity,
    /// A BVH over the obstacles' boxes, for worlds with many (a map's blocks), and which
    /// obstacles it was built for (their address and count: a run's obstacles stay put).
    obstacle_tree: Option<(usize, usize, parry2d_f64::partitioning::Bvh)>,
    /// Whether to compute on one thread only (the same answers).
    serial: bool,
}

impl Meter {
    /// A meter with nothing to warm-start from.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether large teams' metrics may use rayon's threads (the default), or one thread
    /// only; the answers are the same.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.serial = !parallel;
    }

    /// The metrics of a frame; `neighbours` are the robots' neighbours within the sensing
    /// distance (the connectivity graph's edges).
    #[allow(clippy::too_many_arguments)]
    pub fn measure(
        &mut self,
        positions: &[Vec2],
        neighbours: &Neighbours,
        velocities: &[Vec2],
        robot_radius: f64,
        obstacles: &[Shape],
        goal: Vec2,
        robot_goals: Option<&[Vec2]>,
        goal_final: bool,
        reach_threshold: f64,
    ) -> Metrics {
        let (distance_to_goal, reached) =
            distance_to_goal(positions, goal, robot_goals, reach_threshold);
        let (nearest_obstacle_mean, nearest_obstacle_min) = if obstacles.len()
            >= NEAREST_OBSTACLE_TREE_FROM
        {
            let key = (obstacles.as_ptr() as usize, obstacles.len());
            if self
                .obstacle_tree
                .as_ref()
                .is_none_or(|(p, n, _)| (*p, *n) != key)
            {
                self.obstacle_tree = Some((key.0, key.1, crate::sensing::obstacle_bvh(obstacles)));
            }
            let (_, _, tree) = self.obstacle_tree.as_ref().expect("built above");
            nearest_obstacle_in(tree, positions, robot_radius, obstacles)
        } else {
            nearest_obstacle(positions, robot_radius, obstacles)
        };
        let (cohesion, connectivity) = {
            let Self {
                cohesion,
                connectivity,
                serial,
                ..
            } = self;
            let parallel = !*serial;
            if positions.len() >= PARALLEL_METRICS_FROM && parallel {
                rayon::join(
                    || cohesion.mean_pairwise_distance(positions, parallel),
                    || connectivity.percentage(positions, neighbours),
                )
            } else {
                (
                    cohesion.mean_pairwise_distance(positions, parallel),
                    connectivity.percentage(positions, neighbours),
                )
            }
        };
        Metrics {
            cohesion,
            connectivity,
            nearest_obstacle_mean,
            nearest_obstacle_min,
            distance_to_goal,
            mean_speed: if velocities.is_empty() {
                0.0
            } else {
                velocities.iter().map(|v| v.norm()).sum::<f64>() / velocities.len() as f64
            },
            reached: goal_final && reached,
        }
    }

    /// Iterations of the sparse eigensolver at the last frame (0 when the dense solver or
    /// the connected-components test answered, or the graph was the previous frame's).
    pub fn last_eigensolver_iterations(&self) -> u32 {
        self.connectivity.last_iterations
    }
}

/// The distance to the goal (the centroid's to the team goal, or the mean of the robots' to
/// their own goals) and whether it is reached (the centroid, or every robot, within
/// `reach_threshold`).
pub fn distance_to_goal(
    positions: &[Vec2],
    goal: Vec2,
    robot_goals: Option<&[Vec2]>,
    reach_threshold: f64,
) -> (f64, bool) {
    match robot_goals {
        None => {
            let d = (centroid(positions) - goal).norm();
            (d, d < reach_threshold)
        }
        Some(goals) => {
            let d: Vec<f64> = positions
                .iter()
                .zip(goals)
                .map(|(p, g)| (p - g).norm())
                .collect();
            (
                d.iter().sum::<f64>() / d.len().max(1) as f64,
                d.iter().all(|&x| x < reach_threshold),
            )
        }
    }
}

/// Team size from which cohesion and connectivity are computed side by side (rayon).
const PARALLEL_METRICS_FROM: usize = 500;

pub use crate::geom::centroid;

/// Obstacles from which the nearest-obstacle metric searches a BVH rather than checking
/// each (the same answer): below it, checking each costs about as many instructions; the
/// bench swarms (16 and 50 point obstacles) measure the step's cost with the tree.
const NEAREST_OBSTACLE_TREE_FROM: usize = 16;

/// [`nearest_obstacle`] through `tree`, a BVH over `obstacles`' boxes: the same minimum per
/// robot (a box not holding the robot is searched only if nearer than the best so far, and a
/// shape is never nearer than its box), so the same answer.
pub fn nearest_obstacle_in(
    tree: &parry2d_f64::partitioning::Bvh,
    positions: &[Vec2],
    robot_radius: f64,
    obstacles: &[Shape],
) -> (f64, f64) {
    if obstacles.is_empty() || positions.is_empty() {
        return (f64::INFINITY, f64::INFINITY);
    }
    let mut sum = 0.0;
    let mut min = f64::INFINITY;
    for p in positions {
        use parry2d_f64::query::PointQuery;
        let q = crate::geom::pv(*p);
        let nearest = tree
            .find_best(
                f64::INFINITY,
                |node, _| {
                    let aabb = node.aabb();
                    if aabb.contains_local_point(q) {
                        f64::NEG_INFINITY
                    } else {
                        aabb.distance_to_local_point(q, true)
                    }
                },
                |k, _| Some(obstacles[k as usize].signed_distance(*p)),
            )
            .map_or(f64::INFINITY, |(_, d)| d);
        let d = nearest - robot_radius;
        sum += d;
        min = min.min(d);
    }
    (sum / positions.len() as f64, min)
}

/// Mean and minimum over robots of the surface-to-surface distance to the nearest obstacle.
pub fn nearest_obstacle(positions: &[Vec2], robot_radius: f64, obstacles: &[Shape]) -> (f64, f64) {
    if obstacles.is_empty() || positions.is_empty() {
        return (f64::INFINITY, f64::INFINITY);
    }
    let mut sum = 0.0;
    let mut min = f64::INFINITY;
    for p in positions {
        let d = obstacles
            .iter()
            .map(|o| o.signed_distance(*p) - robot_radius)
            .fold(f64::INFINITY, f64::min);
        sum += d;
        min = min.min(d);
    }
    (sum / positions.len() as f64, min)
}
