//! Sensing: turns the true state into each robot's [`Observation`].
//!
//! Robot i senses every other robot whose centre is within the sensing distance of its own,
//! and every obstacle whose surface is within that distance, as the obstacle's boundary
//! point nearest to i (what a range sensor returns).

use crate::controller::Observation;
use crate::geom::{Shape, Vec2};

/// A uniform grid over the robots' positions with cells one sensing distance wide: the
/// robots within that distance of a point lie in its cell and the eight around it, so a
/// query costs the same however large the team is at a fixed density.
pub struct Grid {
    cell: f64,
    /// Robot indices sorted by cell, and the cells' ranges in that order.
    order: Vec<usize>,
    cells: std::collections::HashMap<(i64, i64), (usize, usize)>,
}

impl Grid {
    /// Indexes `positions` for queries within `range`.
    pub fn new(positions: &[Vec2], range: f64) -> Self {
        let cell = range.max(1e-9);
        let key = |p: &Vec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
        let mut order: Vec<usize> = (0..positions.len()).collect();
        order.sort_by_key(|&i| (key(&positions[i]), i));
        let mut cells = std::collections::HashMap::new();
        let mut start = 0;
        while start < order.len() {
            let k = key(&positions[order[start]]);
            let mut end = start + 1;
            while end < order.len() && key(&positions[order[end]]) == k {
                end += 1;
            }
            cells.insert(k, (start, end));
            start = end;
        }
        Self { cell, order, cells }
    }

    /// Indices of the robots other than `i` within `range` of robot `i`, ascending: the
    /// same list, in the same order, as the all-pairs scan.
    pub fn neighbours(&self, positions: &[Vec2], i: usize, range: f64, out: &mut Vec<usize>) {
        out.clear();
        let p = positions[i];
        let r2 = range * range;
        let (cx, cy) = (
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
        );
        for dx in -1..=1 {
            for dy in -1..=1 {
                let k = (cx.saturating_add(dx), cy.saturating_add(dy));
                if let Some(&(a, b)) = self.cells.get(&k) {
                    out.extend(
                        self.order[a..b]
                            .iter()
                            .copied()
                            .filter(|&j| j != i && (positions[j] - p).norm_squared() <= r2),
                    );
                }
            }
        }
        out.sort_unstable();
    }
}

/// The observation of robot `i`, finding its neighbours through `grid`.
pub fn observe(
    positions: &[Vec2],
    grid: &Grid,
    obstacles: &[Shape],
    i: usize,
    goal: Vec2,
    sensing_distance: f64,
    scratch: &mut Vec<usize>,
) -> Observation {
    let p = positions[i];
    grid.neighbours(positions, i, sensing_distance, scratch);
    Observation {
        position: p,
        neighbours: scratch.iter().map(|&j| positions[j]).collect(),
        obstacles: obstacles
            .iter()
            .filter(|o| o.signed_distance(p) <= sensing_distance)
            .map(|o| o.nearest_boundary_point(p))
            .collect(),
        goal,
    }
}

/// Indices of the robots within sensing distance of each robot, by all-pairs scan: the
/// reference the grid is tested against.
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn grid_neighbours_equal_the_all_pairs_answer() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for case in 0..40 {
            let n = rng.random_range(1..400);
            let extent = rng.random_range(1.0..60.0);
            let range = rng.random_range(0.5..8.0);
            let positions: Vec<Vec2> = (0..n)
                .map(|_| {
                    Vec2::new(
                        rng.random_range(-extent..extent),
                        rng.random_range(-extent..extent),
                    )
                })
                .collect();
            let grid = Grid::new(&positions, range);
            let all = neighbour_lists(&positions, range);
            let mut got = Vec::new();
            for (i, want) in all.iter().enumerate() {
                grid.neighbours(&positions, i, range, &mut got);
                assert_eq!(&got, want, "case {case}, robot {i}");
            }
        }
    }
}
