//! The paper's metrics (Section IV), as pure functions of a frame's state.

mod amg;
pub mod estimation;

use crate::geom::{Shape, Vec2};
use crate::sensing::Neighbours;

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
        let (nearest_obstacle_mean, nearest_obstacle_min) =
            nearest_obstacle(positions, robot_radius, obstacles);
        let (cohesion, connectivity) = {
            let Self {
                cohesion,
                connectivity,
                serial,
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
struct Cohesion {
    /// Per direction, the robots in the previous frame's order of their projections, each
    /// with its projection (the sort moves the pairs, with no lookups through the index).
    orders: Vec<Vec<(f64, u32)>>,
}

impl Cohesion {
    /// The mean pairwise distance; with `parallel`, the directions on rayon's threads.
    fn mean_pairwise_distance(&mut self, positions: &[Vec2], parallel: bool) -> f64 {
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
/// dense symmetric eigendecomposition: O(N^3), the reference the sparse solver is tested
/// against.
pub fn algebraic_connectivity_dense(positions: &[Vec2], range: f64) -> f64 {
    if positions.len() < 2 {
        return 0.0;
    }
    second_smallest_eigenvalue(laplacian(positions, range))
}

/// lambda2 of a dense Laplacian (at least 2 x 2), clamped at 0 against rounding.
fn second_smallest_eigenvalue(l: nalgebra::DMatrix<f64>) -> f64 {
    // Eigenvalues only: the same QR iterations as the full decomposition, without
    // accumulating the eigenvectors.
    let mut ev: Vec<f64> = l.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev[1].max(0.0)
}

/// lambda2 of the neighbour graph by the dense eigendecomposition.
fn dense_lambda2(graph: &Neighbours) -> f64 {
    let n = graph.len();
    let mut l = nalgebra::DMatrix::zeros(n, n);
    for i in 0..n {
        l[(i, i)] = graph.degree(i);
        for &j in graph.of(i) {
            l[(i, j as usize)] = -1.0;
        }
    }
    second_smallest_eigenvalue(l)
}

/// Algebraic connectivity lambda2, by whichever solver suits the team size.
pub fn algebraic_connectivity(positions: &[Vec2], range: f64) -> f64 {
    Connectivity::default().lambda2(positions, &Neighbours::new(positions, range))
}

/// The paper's connectivity percentage: 100 * lambda2 / N.
pub fn connectivity(positions: &[Vec2], range: f64) -> f64 {
    Connectivity::default().percentage(positions, &Neighbours::new(positions, range))
}

/// Team sizes up to which lambda2 comes from the dense eigendecomposition; above, from the
/// sparse solver (the two cost the same near 60 robots: `cargo test --release --lib
/// lambda2_timing -- --nocapture`).
pub const DENSE_CONNECTIVITY_MAX: usize = 64;

/// The sparse solver stops when the eigen-residual |L x - theta x| is below this fraction of
/// theta (theta is then within that fraction of an eigenvalue).
pub const EIGEN_TOLERANCE: f64 = 1e-7;

/// Iteration bound of the sparse solver.
pub const EIGEN_MAX_ITERATIONS: u32 = 5000;

/// lambda2 of the sensing graph, warm-started from the previous frame's Fiedler vector.
///
/// lambda2 is a function of the graph alone (the edges are unweighted), so a frame whose
/// sensing graph is the previous frame's gets the previous answer without solving: in a
/// team moving in formation most frames do. A disconnected graph has lambda2 = 0 exactly
/// (found by a breadth-first search). Otherwise the sparse solver is LOBPCG with one vector
/// (Knyazev 2001) on the complement of the constant vector (the Laplacian's null space),
/// preconditioned by the diagonal (Jacobi) or, from [`MULTIGRID_FROM`] robots, a multigrid
/// V-cycle: every
/// iteration one sparse product L w over the neighbour lists and a 3 x 3 Rayleigh-Ritz
/// problem. Its start is the previous frame's Fiedler vector, or, at the first frame, the
/// robots' coordinate along the team's long axis (the shape of the Fiedler vector of an
/// elongated team).
#[derive(Debug, Default)]
struct Connectivity {
    /// The graph of the last frame solved for, and its lambda2.
    last: Option<(Neighbours, f64)>,
    fiedler: Vec<f64>,
    work: LobpcgWork,
    last_iterations: u32,
}

/// The neighbour lists as the sensing graph.
impl Neighbours {
    fn degree(&self, i: usize) -> f64 {
        self.of(i).len() as f64
    }

    fn connected(&self) -> bool {
        let n = self.len();
        let mut seen = vec![false; n];
        let mut stack = vec![0usize];
        seen[0] = true;
        let mut count = 1;
        while let Some(i) = stack.pop() {
            for &j in self.of(i) {
                if !seen[j as usize] {
                    seen[j as usize] = true;
                    count += 1;
                    stack.push(j as usize);
                }
            }
        }
        count == n
    }
}

/// The sum of eight lane sums, pairwise (the order every eight-lane sum here uses).
#[inline(always)]
fn lane_sum(a: &[f64; 8]) -> f64 {
    ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]))
}

/// A fused pass over vectors of length `n` with K sums: `body(j, len, acc)` handles entries
/// j..j + len (adding entry j + k's terms to acc[s][k]), eight at a time and then the rest;
/// returns the K sums. Eight lanes, as in [`dot`]: the additions overlap and, the length of
/// a whole chunk being known, the loops vectorise.
#[inline(always)]
fn fused<const K: usize>(
    n: usize,
    mut body: impl FnMut(usize, usize, &mut [[f64; 8]; K]),
) -> [f64; K] {
    let mut acc = [[0.0f64; 8]; K];
    let whole = n - n % 8;
    let mut j = 0;
    while j < whole {
        body(j, 8, &mut acc);
        j += 8;
    }
    body(whole, n - whole, &mut acc);
    acc.map(|a| lane_sum(&a))
}

/// Several dot products in one pass over the vectors, each exactly [`dot`]'s.
fn dots<const K: usize>(pairs: [(&[f64], &[f64]); K]) -> [f64; K] {
    let n = pairs.first().map_or(0, |p| p.0.len());
    let mut acc = [[0.0f64; 8]; K];
    let whole = n - n % 8;
    let mut start = 0;
    while start < whole {
        for (acc, (a, b)) in acc.iter_mut().zip(&pairs) {
            let (x, y) = (&a[start..start + 8], &b[start..start + 8]);
            for k in 0..8 {
                acc[k] += x[k] * y[k];
            }
        }
        start += 8;
    }
    std::array::from_fn(|j| {
        let (a, b) = pairs[j];
        let acc = &acc[j];
        let tail: f64 = a[whole..].iter().zip(&b[whole..]).map(|(x, y)| x * y).sum();
        lane_sum(acc) + tail
    })
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Eight partial sums: the additions overlap and vectorise (one running sum is bound by
    // the latency of each addition).
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    lane_sum(&acc) + tail
}

/// Removes the mean (the component along the constant vector).
fn deflate(x: &mut [f64]) {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    x.iter_mut().for_each(|v| *v -= mean);
}

impl Connectivity {
    fn percentage(&mut self, positions: &[Vec2], graph: &Neighbours) -> f64 {
        if positions.len() < 2 {
            return 0.0;
        }
        100.0 * self.lambda2(positions, graph) / positions.len() as f64
    }

    fn lambda2(&mut self, positions: &[Vec2], graph: &Neighbours) -> f64 {
        self.last_iterations = 0;
        let n = positions.len();
        if n < 2 {
            return 0.0;
        }
        if let Some((g, lambda2)) = &self.last
            && g == graph
        {
            return *lambda2;
        }
        let lambda2 = self.solve(positions, graph);
        match &mut self.last {
            Some((g, l)) => {
                g.clone_from(graph);
                *l = lambda2;
            }
            None => self.last = Some((graph.clone(), lambda2)),
        }
        lambda2
    }

    /// lambda2 of `graph` (of at least two robots at `positions`), solved.
    fn solve(&mut self, positions: &[Vec2], graph: &Neighbours) -> f64 {
        let n = positions.len();
        if n <= DENSE_CONNECTIVITY_MAX {
            return dense_lambda2(graph);
        }
        if !graph.connected() {
            return 0.0;
        }
        if self.fiedler.len() != n {
            self.fiedler = long_axis_coordinate(positions);
        }
        let (theta, iterations) = lobpcg_lambda2(graph, &mut self.fiedler, &mut self.work);
        self.last_iterations = iterations;
        theta.max(0.0)
    }
}

/// Each robot's coordinate along the principal axis of the team's positions.
fn long_axis_coordinate(positions: &[Vec2]) -> Vec<f64> {
    let c = centroid(positions);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in positions {
        let d = p - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let u = Vec2::new(angle.cos(), angle.sin());
    // A small deterministic ripple keeps the start away from exact symmetries.
    positions
        .iter()
        .enumerate()
        .map(|(i, p)| (p - c).dot(&u) + 1e-3 * ripple(i))
        .collect()
}

/// A deterministic pseudo-random number in [0, 1) for robot `i`.
fn ripple(i: usize) -> f64 {
    ((i as f64) * 0.618_033_988_75).fract()
}

/// The vectors of [`lobpcg_lambda2`], kept from frame to frame (no allocation per
/// iteration).
#[derive(Debug, Default)]
struct LobpcgWork {
    inv_degree: Vec<f64>,
    lx: Vec<f64>,
    w: Vec<f64>,
    lw: Vec<f64>,
    p: Vec<f64>,
    lp: Vec<f64>,
}

/// LOBPCG for the smallest eigenvalue of L on the complement of the constant vector, from
/// (and into) `x`. Returns (lambda, iterations).
///
/// Every iteration: the preconditioned residual w (Jacobi), made orthonormal to x; the
/// previous direction p, made orthonormal to x and w; one sparse product L w (L p and L x
/// follow from the recurrences); the 3 x 3 Rayleigh-Ritz problem on [x, w, p]. The vector
/// work is fused into a few passes.
fn lobpcg_lambda2(graph: &Neighbours, x: &mut Vec<f64>, work: &mut LobpcgWork) -> (f64, u32) {
    lobpcg_lambda2_with(graph, x, work, graph.len() >= MULTIGRID_FROM)
}

/// Team size from which the sparse solver's preconditioner is the aggregation multigrid
/// V-cycle of L + sigma I (`metrics/amg.rs`) instead of the diagonal (Jacobi): from here
/// it needs several times fewer iterations and the frame costs less (measured in
/// PERFORMANCE.md; `cargo test --release --lib lambda2_preconditioners -- --nocapture`).
pub const MULTIGRID_FROM: usize = 400;

/// [`lobpcg_lambda2`] with the multigrid preconditioner or the Jacobi one.
fn lobpcg_lambda2_with(
    graph: &Neighbours,
    x: &mut Vec<f64>,
    work: &mut LobpcgWork,
    multigrid: bool,
) -> (f64, u32) {
    let n = graph.len();
    let LobpcgWork {
        inv_degree,
        lx,
        w,
        lw,
        p,
        lp,
    } = work;
    inv_degree.clear();
    inv_degree.resize(n, 1.0);
    if !multigrid {
        // The Jacobi preconditioner.
        for (i, d) in inv_degree.iter_mut().enumerate() {
            *d = 1.0 / graph.degree(i).max(1.0);
        }
    }
    for v in [&mut *lx, &mut *w, &mut *lw, &mut *p, &mut *lp] {
        v.clear();
        v.resize(n, 0.0);
    }
    deflate(x);
    let norm = dot(x, x).sqrt();
    if norm == 0.0 || !norm.is_finite() {
        *x = (0..n).map(ripple).collect();
        deflate(x);
    }
    let norm = dot(x, x).sqrt();
    x.iter_mut().for_each(|a| *a /= norm);
    // Every vector is exactly n long (so the loops below need no bounds checks).
    let (x, lx, w, lw, p, lp, inv_degree) = (
        &mut x[..n],
        &mut lx[..n],
        &mut w[..n],
        &mut lw[..n],
        &mut p[..n],
        &mut lp[..n],
        &inv_degree[..n],
    );
    // L as padded rows: every product below goes through it.
    let ell = std::rc::Rc::new(amg::Ell::new(n, |i| graph.of(i)));
    let apply = |x: &[f64], y: &mut [f64]| ell.apply(0.0, x, y);
    apply(x, lx);
    let mut theta = dot(x, lx);
    // The multigrid hierarchy of L + sigma I, sigma a tenth of the start's Rayleigh quotient
    // (the previous frame's lambda2 when warm): below lambda2, so the low modes are
    // approximated well, yet positive.
    let mut amg = if multigrid {
        let sigma = (0.1 * theta).max(1e-9);
        amg::Amg::new(n, |i| graph.of(i), sigma, ell.clone())
    } else {
        None
    };
    // Whether p holds a direction (not at the first iteration, nor after a breakdown).
    let mut have_p = false;
    let mut iterations = 0;
    while iterations < EIGEN_MAX_ITERATIONS {
        if iterations % 64 == 63 {
            // Refresh L x: the recurrences accumulate rounding.
            apply(x, lx);
            theta = dot(x, lx);
        }
        // Residual r = L x - theta x (into w), its norm.
        let [rr] = fused(n, |j, len, acc| {
            let (w, lx, x) = (&mut w[j..j + len], &lx[j..j + len], &x[j..j + len]);
            for k in 0..len {
                w[k] = lx[k] - theta * x[k];
                acc[0][k] += w[k] * w[k];
            }
        });
        if rr.sqrt() <= EIGEN_TOLERANCE * theta.abs() {
            break;
        }
        iterations += 1;
        // w = T r (T the preconditioner), off the constant vector and orthogonal to x
        // (classical Gram-Schmidt against both at once, repeated when it cancelled most of
        // w: x is orthogonal to the constant vector), normalised.
        match amg.as_mut() {
            Some(amg) => {
                amg.apply(w, lw);
                w.copy_from_slice(lw);
            }
            None => {
                for i in 0..n {
                    w[i] *= inv_degree[i];
                }
            }
        }
        let mut norm = f64::NAN;
        let mut before = f64::NAN;
        for pass in 0..2 {
            let [sum, xw, ww] = fused(n, |j, len, acc| {
                let (w, x) = (&w[j..j + len], &x[j..j + len]);
                for k in 0..len {
                    acc[0][k] += w[k];
                    acc[1][k] += x[k] * w[k];
                    acc[2][k] += w[k] * w[k];
                }
            });
            let (mean, c, last) = (sum / n as f64, xw, ww.sqrt());
            if pass == 0 {
                before = last;
            }
            let [after] = fused(n, |j, len, acc| {
                let (w, x) = (&mut w[j..j + len], &x[j..j + len]);
                for k in 0..len {
                    w[k] -= mean + c * x[k];
                    acc[0][k] += w[k] * w[k];
                }
            });
            norm = after.sqrt();
            if pass == 0 && norm > 0.5 * last {
                break;
            }
        }
        if norm == 0.0 || norm <= 1e-10 * before || !norm.is_finite() {
            break;
        }
        let scale = 1.0 / norm;
        w.iter_mut().for_each(|a| *a *= scale);
        apply(w, lw);
        // p orthonormal to x and w, with L p alongside.
        if have_p {
            let mut norm = f64::NAN;
            let mut before = f64::NAN;
            for pass in 0..2 {
                let [pp, cx, cw] = dots([(&*p, &*p), (&*x, &*p), (&*w, &*p)]);
                let last = pp.sqrt();
                if pass == 0 {
                    before = last;
                }
                let [after] = fused(n, |j, len, acc| {
                    let (p, lp) = (&mut p[j..j + len], &mut lp[j..j + len]);
                    let (x, lx, w, lw) = (
                        &x[j..j + len],
                        &lx[j..j + len],
                        &w[j..j + len],
                        &lw[j..j + len],
                    );
                    for k in 0..len {
                        p[k] -= cx * x[k] + cw * w[k];
                        lp[k] -= cx * lx[k] + cw * lw[k];
                        acc[0][k] += p[k] * p[k];
                    }
                });
                norm = after.sqrt();
                if pass == 0 && norm > 0.5 * last {
                    break;
                }
            }
            if norm == 0.0 || norm <= 1e-10 * before || !norm.is_finite() {
                have_p = false;
            } else {
                let scale = 1.0 / norm;
                for i in 0..n {
                    p[i] *= scale;
                    lp[i] *= scale;
                }
            }
        }
        // The Rayleigh-Ritz problem on [x, w, p] (symmetrised).
        let m = if have_p { 3 } else { 2 };
        let mut a = nalgebra::DMatrix::zeros(m, m);
        a[(0, 0)] = theta;
        if have_p {
            let [ww, xlw, wlx, pp, xlp, plx, wlp, plw] = dots([
                (&*w, &*lw),
                (&*x, &*lw),
                (&*w, &*lx),
                (&*p, &*lp),
                (&*x, &*lp),
                (&*p, &*lx),
                (&*w, &*lp),
                (&*p, &*lw),
            ]);
            a[(1, 1)] = ww;
            let xw = 0.5 * (xlw + wlx);
            a[(0, 1)] = xw;
            a[(1, 0)] = xw;
            a[(2, 2)] = pp;
            let xp = 0.5 * (xlp + plx);
            let wp = 0.5 * (wlp + plw);
            a[(0, 2)] = xp;
            a[(2, 0)] = xp;
            a[(1, 2)] = wp;
            a[(2, 1)] = wp;
        } else {
            let [ww, xlw, wlx] = dots([(&*w, &*lw), (&*x, &*lw), (&*w, &*lx)]);
            a[(1, 1)] = ww;
            let xw = 0.5 * (xlw + wlx);
            a[(0, 1)] = xw;
            a[(1, 0)] = xw;
        }
        let eig = nalgebra::SymmetricEigen::new(a);
        let k = (0..m)
            .min_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]))
            .expect("non-empty basis");
        let c = eig.eigenvectors.column(k);
        theta = eig.eigenvalues[k];
        // New p = c1 w + c2 p (the part of the new x outside the old one); new x = c0 x + p;
        // the L-products alike; then x normalised.
        let (c0, c1, c2) = (c[0], c[1], if have_p { c[2] } else { 0.0 });
        let [xx] = fused(n, |j, len, acc| {
            let (p, lp, x, lx) = (
                &mut p[j..j + len],
                &mut lp[j..j + len],
                &mut x[j..j + len],
                &mut lx[j..j + len],
            );
            let (w, lw) = (&w[j..j + len], &lw[j..j + len]);
            for k in 0..len {
                p[k] = c1 * w[k] + c2 * p[k];
                lp[k] = c1 * lw[k] + c2 * lp[k];
                x[k] = c0 * x[k] + p[k];
                lx[k] = c0 * lx[k] + lp[k];
                acc[0][k] += x[k] * x[k];
            }
        });
        have_p = true;
        let scale = 1.0 / xx.sqrt();
        for i in 0..n {
            x[i] *= scale;
            lx[i] *= scale;
        }
    }
    (theta, iterations)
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

    fn random_team(rng: &mut rand_chacha::ChaCha8Rng, n: usize, spacing: f64) -> Vec<Vec2> {
        use rand::Rng;
        let columns = (n as f64).sqrt().ceil() as usize;
        (0..n)
            .map(|k| {
                v2(
                    (k % columns) as f64 * spacing + rng.random_range(-0.4..0.4) * spacing,
                    (k / columns) as f64 * spacing + rng.random_range(-0.4..0.4) * spacing,
                )
            })
            .collect()
    }

    #[test]
    fn sparse_lambda2_matches_the_dense_answer() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut checked = 0;
        for case in 0..60 {
            let n = rng.random_range(DENSE_CONNECTIVITY_MAX + 1..=300);
            let team = random_team(&mut rng, n, 1.0);
            let range = rng.random_range(1.2..3.0);
            let dense = algebraic_connectivity_dense(&team, range);
            let mut c = Connectivity::default();
            let sparse = c.lambda2(&team, &Neighbours::new(&team, range));
            if dense < 1e-9 {
                assert_eq!(sparse, 0.0, "case {case}: disconnected graph");
                continue;
            }
            let rel = (sparse - dense).abs() / dense;
            assert!(
                rel < 1e-6,
                "case {case}: n {n}: sparse {sparse} dense {dense} rel {rel:e}"
            );
            // Warm-started from this answer after a small move, it still agrees.
            let moved: Vec<Vec2> = team
                .iter()
                .map(|p| p + v2(rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05)))
                .collect();
            let dense = algebraic_connectivity_dense(&moved, range);
            let sparse = c.lambda2(&moved, &Neighbours::new(&moved, range));
            if dense > 1e-9 {
                let rel = (sparse - dense).abs() / dense;
                assert!(
                    rel < 1e-6,
                    "case {case} moved: sparse {sparse} dense {dense}"
                );
                checked += 1;
            }
        }
        assert!(checked > 30, "only {checked} connected cases");
    }

    #[test]
    fn a_split_team_has_zero_connectivity_at_any_size() {
        let mut team: Vec<Vec2> = (0..100).map(|i| v2(i as f64 * 0.5, 0.0)).collect();
        team.extend((0..100).map(|i| v2(i as f64 * 0.5, 50.0)));
        assert_eq!(algebraic_connectivity(&team, 1.0), 0.0);
    }

    #[test]
    fn projected_cohesion_is_within_its_bound() {
        use rand::{Rng, SeedableRng};
        // The bound itself: the midpoint rule for a single pair at its worst angle.
        let k = COHESION_DIRECTIONS as f64;
        let worst = (0..1000)
            .map(|s| {
                let phi = s as f64 / 1000.0 * std::f64::consts::PI / k;
                let sum: f64 = (0..COHESION_DIRECTIONS)
                    .map(|j| {
                        ((j as f64 + 0.5) * std::f64::consts::PI / k - phi)
                            .cos()
                            .abs()
                    })
                    .sum();
                (sum * std::f64::consts::PI / (2.0 * k) - 1.0).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < COHESION_MAX_RELATIVE_ERROR, "worst case {worst:e}");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut c = Cohesion::default();
        for case in 0..4 {
            let n = EXACT_COHESION_MAX + 1 + rng.random_range(0..500);
            let mut team = random_team(&mut rng, n, 1.5);
            for frame in 0..3 {
                let exact = cohesion(&team);
                let fast = c.mean_pairwise_distance(&team, true);
                let rel = (fast - exact).abs() / exact;
                assert!(
                    rel < COHESION_MAX_RELATIVE_ERROR,
                    "case {case} frame {frame}: {rel:e}"
                );
                for p in team.iter_mut() {
                    *p += v2(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1));
                }
            }
        }
        // All pairs along one line: the projection is exact up to the bound too.
        let line: Vec<Vec2> = (0..EXACT_COHESION_MAX + 10)
            .map(|i| v2(i as f64, 0.0))
            .collect();
        let rel = (Cohesion::default().mean_pairwise_distance(&line, true) - cohesion(&line)).abs()
            / cohesion(&line);
        assert!(rel < COHESION_MAX_RELATIVE_ERROR, "line: {rel:e}");
    }

    /// Timing of the dense and sparse solvers, and of the sparse one warm-started, where
    /// the switch-over size comes from
    /// (`cargo test --release --lib lambda2_timing -- --nocapture`); the answers agree.
    #[test]
    fn lambda2_timing() {
        use rand::{Rng, SeedableRng};
        use std::time::Instant;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for n in [32, 48, 64, 96, 128, 200, 300] {
            let team = random_team(&mut rng, n, 1.5);
            let t = Instant::now();
            let d = algebraic_connectivity_dense(&team, 2.3);
            let dense = t.elapsed().as_secs_f64();
            let mut c = Connectivity::default();
            let t = Instant::now();
            let s = c.lambda2(&team, &Neighbours::new(&team, 2.3));
            let sparse = t.elapsed().as_secs_f64();
            println!(
                "n {n}: dense {:.3} ms, sparse cold {:.3} ms ({} it), lambda2 {d:.6} {s:.6}",
                dense * 1e3,
                sparse * 1e3,
                c.last_iterations
            );
            assert!(
                d == 0.0 && s == 0.0 || (s - d).abs() < 1e-6 * d,
                "n {n}: {s} vs {d}"
            );
        }
        let mut team = random_team(&mut rng, 1000, 1.5);
        let mut c = Connectivity::default();
        for frame in 0..4 {
            let graph = Neighbours::new(&team, 2.3);
            let t = Instant::now();
            let warm = c.lambda2(&team, &graph);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let cold = Connectivity::default().lambda2(&team, &graph);
            println!(
                "n 1000 frame {frame}: warm {ms:.2} ms, {} iterations, lambda2 {warm:.6e}",
                c.last_iterations
            );
            assert!(
                (warm - cold).abs() < 1e-6 * cold,
                "frame {frame}: {warm} vs {cold}"
            );
            for p in team.iter_mut() {
                *p += v2(
                    0.1 + rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                );
            }
        }
    }

    /// A frame whose sensing graph is the previous frame's reuses its lambda2 (no solve, the
    /// same answer a solve gives); a frame whose graph differs in one edge is solved again.
    #[test]
    fn lambda2_of_an_unchanged_graph_is_reused() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut team = random_team(&mut rng, 300, 1.5);
        let mut c = Connectivity::default();
        let first = c.lambda2(&team, &Neighbours::new(&team, 2.3));
        assert!(c.last_iterations > 0);
        // The whole team translated: the same graph.
        for p in team.iter_mut() {
            *p += v2(0.37, -0.21);
        }
        let graph = Neighbours::new(&team, 2.3);
        let again = c.lambda2(&team, &graph);
        assert_eq!(c.last_iterations, 0, "an unchanged graph was solved again");
        assert_eq!(again, first);
        let dense = algebraic_connectivity_dense(&team, 2.3);
        assert!((again - dense).abs() < 1e-6 * dense, "{again} vs {dense}");
        // One edge fewer: robot 0's farthest neighbour moved just out of range.
        let j = *graph
            .of(0)
            .iter()
            .max_by(|&&a, &&b| {
                let d = |k: u32| (team[k as usize] - team[0]).norm();
                d(a).total_cmp(&d(b))
            })
            .expect("robot 0 has neighbours") as usize;
        let u = (team[j] - team[0]).normalize();
        team[j] = team[0] + u * 2.31;
        let changed = Neighbours::new(&team, 2.3);
        assert_ne!(changed, graph);
        let solved = c.lambda2(&team, &changed);
        let dense = algebraic_connectivity_dense(&team, 2.3);
        assert!(
            dense == 0.0 && solved == 0.0 || c.last_iterations > 0,
            "a changed graph was not solved"
        );
        assert!(
            (solved - dense).abs() < 1e-6 * dense.max(1e-12),
            "{solved} vs {dense}"
        );
    }

    /// The multigrid preconditioner against the Jacobi one (and, at 300 robots, the dense
    /// answer): the same lambda2, in far fewer iterations; where the switch-over size comes
    /// from (`cargo test --release --lib lambda2_preconditioners -- --nocapture`).
    #[test]
    fn lambda2_preconditioners() {
        use rand::SeedableRng;
        use std::time::Instant;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for n in [300, 1000, 1500, 3000, 10000] {
            let team = random_team(&mut rng, n, 1.5);
            let graph = Neighbours::new(&team, 2.3);
            assert!(graph.connected());
            let mut results = Vec::new();
            for multigrid in [false, true] {
                let mut x = long_axis_coordinate(&team);
                let t = Instant::now();
                let (l, it) =
                    lobpcg_lambda2_with(&graph, &mut x, &mut LobpcgWork::default(), multigrid);
                let ms = t.elapsed().as_secs_f64() * 1e3;
                println!("n {n}: multigrid {multigrid}: {it} iterations, {ms:.2} ms, {l:.9e}");
                assert!(it < EIGEN_MAX_ITERATIONS, "n {n}: no convergence");
                results.push((l, it));
            }
            let ((jacobi, jit), (mg, mgit)) = (results[0], results[1]);
            assert!(
                (mg - jacobi).abs() < 1e-6 * jacobi,
                "n {n}: {mg} vs {jacobi}"
            );
            assert!(mgit * 3 < jit, "n {n}: {mgit} vs {jit} iterations");
            if n == 300 {
                let dense = algebraic_connectivity_dense(&team, 2.3);
                assert!((mg - dense).abs() < 1e-6 * dense, "{mg} vs dense {dense}");
            }
        }
    }

    #[test]
    fn cohesion_of_a_triangle() {
        let t = vec![v2(0.0, 0.0), v2(1.0, 0.0), v2(0.5, 3f64.sqrt() / 2.0)];
        assert!((cohesion(&t) - 1.0).abs() < 1e-12);
    }
}
