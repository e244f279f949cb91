//! Sensing: turns the true state into each robot's [`Observation`].
//!
//! Robot i senses every other robot whose centre is within the sensing distance of its own,
//! and every obstacle whose surface is within that distance, as the obstacle's boundary
//! point nearest to i (what a range sensor returns).

use crate::controller::Observation;
use crate::geom::{Shape, Vec2};

/// The observation of robot `i` given the true positions.
pub fn observe(
    positions: &[Vec2],
    obstacles: &[Shape],
    i: usize,
    goal: Vec2,
    sensing_distance: f64,
) -> Observation {
    let p = positions[i];
    let s2 = sensing_distance * sensing_distance;
    let neighbours = positions
        .iter()
        .enumerate()
        .filter(|&(j, q)| j != i && (q - p).norm_squared() <= s2)
        .map(|(_, q)| *q)
        .collect();
    let obstacles = obstacles
        .iter()
        .filter(|o| o.signed_distance(p) <= sensing_distance)
        .map(|o| o.nearest_boundary_point(p))
        .collect();
    Observation {
        position: p,
        neighbours,
        obstacles,
        goal,
    }
}

/// Indices of the robots within sensing distance of each robot (the sensing graph).
pub fn neighbour_lists(positions: &[Vec2], sensing_distance: f64) -> Vec<Vec<usize>> {
    let s2 = sensing_distance * sensing_distance;
    (0..positions.len())
        .map(|i| {
            (0..positions.len())
                .filter(|&j| j != i && (positions[j] - positions[i]).norm_squared() <= s2)
                .collect()
        })
        .collect()
}
