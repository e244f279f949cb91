//! The curves of an evaluation: exact fixed-point sums per step, so that they are the same
//! for any number of jobs and shards merge exactly.

use std::collections::BTreeMap;

/// The metrics drawn as curves, in figure order.
pub const CURVE_METRICS: [&str; 4] = [
    "cohesion",
    "connectivity",
    "nearest_obstacle",
    "distance_to_goal",
];

/// Fixed-point scale of the exact curve sums: 1e-9 of the metric's unit.
const SCALE: f64 = 1e9;

/// Exact sums of one metric at one step over the runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sums {
    pub n: u64,
    pub sum: i128,
    pub sumsq: i128,
}

impl Sums {
    pub(crate) fn add(&mut self, x: f64) {
        if x.is_finite() {
            let q = (x * SCALE).round() as i128;
            self.n += 1;
            self.sum += q;
            self.sumsq += q * q;
        }
    }

    pub(crate) fn merge(&mut self, o: &Sums) {
        self.n += o.n;
        self.sum += o.sum;
        self.sumsq += o.sumsq;
    }

    /// Mean and the half-width of its 95% confidence interval (normal approximation,
    /// 1.96 standard errors; 0 for fewer than two runs).
    pub fn mean_ci(&self) -> Option<(f64, f64)> {
        if self.n == 0 {
            return None;
        }
        let n = self.n as f64;
        let mean = self.sum as f64 / SCALE / n;
        if self.n < 2 {
            return Some((mean, 0.0));
        }
        // Variance from the exact sums: (sumsq - sum^2/n) / (n - 1), in scaled units.
        let nn = self.n as i128;
        let num = self.sumsq * nn - self.sum * self.sum;
        let var = (num as f64) / (n * (n - 1.0)) / (SCALE * SCALE);
        Some((mean, 1.96 * var.max(0.0).sqrt() / n.sqrt()))
    }
}

/// Curve sums per (world, variant, config) (indices into the plan's worlds,
/// [`super::Plan::variants`] and configs): one `[Sums; 4]` per step.
pub type Curves = BTreeMap<(usize, usize, usize), Vec<[Sums; 4]>>;
