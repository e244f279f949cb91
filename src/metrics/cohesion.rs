//! Cohesion: the mean pairwise distance, exactly (all pairs) or by the projection formula.

use crate::geom::Vec2;

/// Mean pairwise distance, exactly (all pairs).
pub fn cohesion(positions: &[Vec2]) -> f64 {
    let n = positions.len();
    if n < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    for i in 0..n {
        let p = positions[i];
        // Four partial sums let the compiler vectorise the square roots.
        let mut s = [0.0; 4];
        let rest = &positions[i + 1..];
        let mut chunks = rest.chunks_exact(4);
        for c in &mut chunks {
            for k in 0..4 {
                s[k] += (c[k] - p).norm();
            }
        }
        for q in chunks.remainder() {
            s[0] += (q - p).norm();
        }
        sum += (s[0] + s[1]) + (s[2] + s[3]);
    }
    sum / (n * (n - 1) / 2) as f64
}

/// Team sizes up to which cohesion is the exact all-pairs mean (about 130,000 pairs);
/// above, the projection formula (the mean over 64 directions of the sorted projections).
pub const EXACT_COHESION_MAX: usize = 512;

/// Directions of the projection formula.
pub const COHESION_DIRECTIONS: usize = 64;

/// Worst-case relative error of the projection formula with [`COHESION_DIRECTIONS`]
/// directions (reached only if every pair points the same unlucky way).
pub const COHESION_MAX_RELATIVE_ERROR: f64 = 2.1e-4;

/// Mean pairwise distance of large teams in O(K N) per frame, by Cauchy's projection formula:
/// in the plane |v| = (1/2) of the integral over directions u in [0, pi) of |v . u|, and the
/// sum of |a_i - a_j| over all pairs of numbers is sum_k a_(k) (2k - n + 1) once they are
/// sorted. The integral is the midpoint rule over K directions (relative error at most
/// [`COHESION_MAX_RELATIVE_ERROR`] for any positions); each direction keeps the previous
/// frame's order, so re-sorting the slightly moved projections is nearly linear.
#[derive(Debug, Default)]
pub(super) struct Cohesion {
    /// Per direction, the robots in the previous frame's order of their projections, each
    /// with its projection (the sort moves the pairs, with no lookups through the index).
    orders: Vec<Vec<(f64, u32)>>,
}

impl Cohesion {
    /// The mean pairwise distance; with `parallel`, the directions on rayon's threads.
    pub(super) fn mean_pairwise_distance(&mut self, positions: &[Vec2], parallel: bool) -> f64 {
        let n = positions.len();
        if n <= EXACT_COHESION_MAX {
            return cohesion(positions);
        }
        if self.orders.len() != COHESION_DIRECTIONS || self.orders[0].len() != n {
            self.orders = vec![(0..n as u32).map(|i| (0.0, i)).collect(); COHESION_DIRECTIONS];
        }
        let direction = |(k, order): (usize, &mut Vec<(f64, u32)>)| {
            let angle = (k as f64 + 0.5) * std::f64::consts::PI / COHESION_DIRECTIONS as f64;
            let u = Vec2::new(angle.cos(), angle.sin());
            for (a, i) in order.iter_mut() {
                *a = positions[*i as usize].dot(&u);
            }
            sort_keyed(order);
            order
                .iter()
                .enumerate()
                .map(|(m, &(a, _))| a * (2.0 * m as f64 - n as f64 + 1.0))
                .sum::<f64>()
        };
        let sums: Vec<f64> = if !parallel {
            self.orders.iter_mut().enumerate().map(direction).collect()
        } else {
            use rayon::prelude::*;
            self.orders
                .par_iter_mut()
                .enumerate()
                .map(direction)
                .collect()
        };
        let total =
            sums.iter().sum::<f64>() * std::f64::consts::PI / (2.0 * COHESION_DIRECTIONS as f64);
        total / (n as f64 * (n as f64 - 1.0) / 2.0)
    }
}

/// Sorts (key, index) pairs by key, ties by index: insertion sort while that stays cheap
/// (the order is nearly right: the previous frame's), a full sort otherwise.
fn sort_keyed(order: &mut [(f64, u32)]) {
    let mut budget = 16 * order.len();
    for m in 1..order.len() {
        let x = order[m];
        let mut j = m;
        while j > 0 && x < order[j - 1] {
            order[j] = order[j - 1];
            j -= 1;
            if budget == 0 {
                order[j] = x;
                order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                return;
            }
            budget -= 1;
        }
        order[j] = x;
    }
}
