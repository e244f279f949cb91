//! The paper's metrics (Section IV), as pure functions of a frame's state.

use crate::geom::{Shape, Vec2};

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
    /// Distance from the team's centroid to the goal, m.
    pub distance_to_goal: f64,
    /// Mean robot speed, m/s.
    pub mean_speed: f64,
    /// distance_to_goal < T (and a moving goal has arrived).
    pub reached: bool,
}

/// Computes a frame's metrics.
#[allow(clippy::too_many_arguments)]
pub fn measure(
    positions: &[Vec2],
    velocities: &[Vec2],
    robot_radius: f64,
    obstacles: &[Shape],
    goal: Vec2,
    goal_final: bool,
    reach_threshold: f64,
    sensing_distance: f64,
) -> Metrics {
    let c = centroid(positions);
    let distance_to_goal = (c - goal).norm();
    let (nearest_obstacle_mean, nearest_obstacle_min) =
        nearest_obstacle(positions, robot_radius, obstacles);
    Metrics {
        cohesion: cohesion(positions),
        connectivity: connectivity(positions, sensing_distance),
        nearest_obstacle_mean,
        nearest_obstacle_min,
        distance_to_goal,
        mean_speed: if velocities.is_empty() {
            0.0
        } else {
            velocities.iter().map(|v| v.norm()).sum::<f64>() / velocities.len() as f64
        },
        reached: goal_final && distance_to_goal < reach_threshold,
    }
}

/// Geometric centre of the team.
pub fn centroid(positions: &[Vec2]) -> Vec2 {
    if positions.is_empty() {
        return Vec2::zeros();
    }
    positions.iter().sum::<Vec2>() / positions.len() as f64
}

/// Mean pairwise distance.
pub fn cohesion(positions: &[Vec2]) -> f64 {
    let n = positions.len();
    if n < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            sum += (positions[i] - positions[j]).norm();
        }
    }
    sum / (n * (n - 1) / 2) as f64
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

/// The sensing-range graph's Laplacian: an edge between robots within `range` of each other.
pub fn laplacian(positions: &[Vec2], range: f64) -> nalgebra::DMatrix<f64> {
    let n = positions.len();
    let r2 = range * range;
    let mut l = nalgebra::DMatrix::zeros(n, n);
    for i in 0..n {
        for j in i + 1..n {
            if (positions[i] - positions[j]).norm_squared() <= r2 {
                l[(i, j)] = -1.0;
                l[(j, i)] = -1.0;
                l[(i, i)] += 1.0;
                l[(j, j)] += 1.0;
            }
        }
    }
    l
}

/// Algebraic connectivity lambda2 (the Laplacian's second-smallest eigenvalue), by nalgebra's
/// symmetric eigendecomposition.
pub fn algebraic_connectivity(positions: &[Vec2], range: f64) -> f64 {
    if positions.len() < 2 {
        return 0.0;
    }
    let eig = nalgebra::SymmetricEigen::new(laplacian(positions, range));
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev[1].max(0.0)
}

/// The paper's connectivity percentage: 100 * lambda2 / N.
pub fn connectivity(positions: &[Vec2], range: f64) -> f64 {
    if positions.len() < 2 {
        return 0.0;
    }
    100.0 * algebraic_connectivity(positions, range) / positions.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;

    #[test]
    fn complete_graph_is_100_and_split_graph_is_0() {
        let close: Vec<_> = (0..5).map(|i| v2(i as f64 * 0.1, 0.0)).collect();
        assert!((connectivity(&close, 1.0) - 100.0).abs() < 1e-9);
        let split = vec![v2(0.0, 0.0), v2(0.5, 0.0), v2(10.0, 0.0), v2(10.5, 0.0)];
        assert!(connectivity(&split, 1.0).abs() < 1e-9);
        // A path of 3: lambda2 = 1.
        let path = vec![v2(0.0, 0.0), v2(1.0, 0.0), v2(2.0, 0.0)];
        assert!((algebraic_connectivity(&path, 1.0) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn cohesion_of_a_triangle() {
        let t = vec![v2(0.0, 0.0), v2(1.0, 0.0), v2(0.5, 3f64.sqrt() / 2.0)];
        assert!((cohesion(&t) - 1.0).abs() < 1e-12);
    }
}
