//! An aggregation multigrid preconditioner for the shifted graph Laplacian L + sigma I: the
//! preconditioner of the sparse lambda2 solver on large teams (see [`crate::metrics`]).
//!
//! Levels are built by greedy aggregation (a node and its free neighbours form an
//! aggregate; left-over nodes join a neighbouring one), with the piecewise-constant
//! prolongation P and the Galerkin coarse matrix P^T A P, down to at most
//! [`COARSEST`] nodes, where the matrix is factorised (Cholesky). One application is a
//! symmetric V-cycle: damped Jacobi sweeps before and after the coarse correction, so the
//! preconditioner is symmetric and positive definite, as LOBPCG needs.

/// Size at or below which a level is solved directly.
const COARSEST: usize = 200;
/// Damped Jacobi sweeps before (and after) each coarse correction.
const SWEEPS: usize = 1;
/// Jacobi damping.
const OMEGA: f64 = 0.6;
/// Scale of the coarse correction. Piecewise-constant prolongation undershoots the smooth
/// error (plain aggregation's known weakness); over-correcting makes up for much of it. The
/// preconditioner stays symmetric positive definite for any positive scale (the correction
/// is scale x P C P^T with C symmetric positive definite, so the cycle's error propagation
/// stays below one in the A-norm). 1.8 cuts the LOBPCG iterations on large teams (figures in
/// PERFORMANCE.md; `cargo test --release --lib lambda2_preconditioners -- --nocapture`).
const COARSE_CORRECTION: f64 = 1.8;

/// A symmetric sparse matrix in compressed rows, with its diagonal apart.
#[derive(Debug, Default)]
struct Csr {
    start: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
    diag: Vec<f64>,
    /// The finest level, L + sigma I with unit weights, as padded rows (see [`Ell`]).
    ell: Option<(std::rc::Rc<Ell>, f64)>,
}

/// A graph Laplacian's neighbour lists padded to one width: row i lists its neighbours,
/// then i itself up to the width. Then (L x)_i = w x_i - sum over the row, with the same
/// work in every row: no branch on the row's length, so the products run at the speed of
/// the loads (the lists of a neighbour graph have 6 to 12 entries).
#[derive(Debug, Default)]
pub struct Ell {
    width: usize,
    cols: Vec<u32>,
}

impl Ell {
    pub fn new<'a>(n: usize, of: impl Fn(usize) -> &'a [u32]) -> Self {
        let width = (0..n).map(|i| of(i).len()).max().unwrap_or(0).max(1);
        let mut cols = Vec::with_capacity(n * width);
        for i in 0..n {
            let row = of(i);
            assert!(
                row.iter().all(|&j| (j as usize) < n),
                "row {i} lists a robot past {n}"
            );
            cols.extend_from_slice(row);
            cols.extend(std::iter::repeat_n(i as u32, width - row.len()));
        }
        Self { width, cols }
    }

    /// y = (L + shift I) x.
    pub fn apply(&self, shift: f64, x: &[f64], y: &mut [f64]) {
        // The usual widths with the row length known to the compiler (unrolled, no
        // per-row loop); the same sums in the same order either way.
        match self.width {
            4 => self.apply_width::<4>(shift, x, y),
            5 => self.apply_width::<5>(shift, x, y),
            6 => self.apply_width::<6>(shift, x, y),
            7 => self.apply_width::<7>(shift, x, y),
            8 => self.apply_width::<8>(shift, x, y),
            9 => self.apply_width::<9>(shift, x, y),
            10 => self.apply_width::<10>(shift, x, y),
            11 => self.apply_width::<11>(shift, x, y),
            12 => self.apply_width::<12>(shift, x, y),
            13 => self.apply_width::<13>(shift, x, y),
            14 => self.apply_width::<14>(shift, x, y),
            15 => self.apply_width::<15>(shift, x, y),
            16 => self.apply_width::<16>(shift, x, y),
            _ => {
                let w = self.width as f64 + shift;
                for ((yi, xi), row) in y.iter_mut().zip(x).zip(self.cols.chunks_exact(self.width)) {
                    let s: f64 = row.iter().map(|&j| x[j as usize]).sum();
                    *yi = w * xi - s;
                }
            }
        }
    }

    /// [`Ell::apply`] for rows `W` wide.
    fn apply_width<const W: usize>(&self, shift: f64, x: &[f64], y: &mut [f64]) {
        let w = W as f64 + shift;
        // Every column is below n (the rows are neighbour lists of the n robots): clamping
        // to the last entry changes nothing, and lets the compiler drop the bounds checks.
        let last = x.len().saturating_sub(1);
        for ((yi, xi), row) in y.iter_mut().zip(x).zip(self.cols.chunks_exact(W)) {
            let row: &[u32; W] = row.try_into().expect("rows are W wide");
            let s: f64 = row.iter().map(|&j| x[(j as usize).min(last)]).sum();
            *yi = w * xi - s;
        }
    }
}

impl Csr {
    fn len(&self) -> usize {
        self.diag.len()
    }

    /// y = A x.
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        if let Some((ell, sigma)) = &self.ell {
            return ell.apply(*sigma, x, y);
        }
        for (i, yi) in y.iter_mut().enumerate() {
            let (a, b) = (self.start[i], self.start[i + 1]);
            let mut s = self.diag[i] * x[i];
            for (c, v) in self.cols[a..b].iter().zip(&self.vals[a..b]) {
                s += v * x[*c as usize];
            }
            *yi = s;
        }
    }
}

#[derive(Debug)]
struct Level {
    a: Csr,
    /// Each node's aggregate on the next level.
    aggregate: Vec<u32>,
    /// Work vectors: iterate, residual.
    x: Vec<f64>,
    r: Vec<f64>,
    /// OMEGA / diagonal: the damped Jacobi step's factors.
    step: Vec<f64>,
}

/// The multigrid hierarchy of one graph.
#[derive(Debug)]
pub struct Amg {
    levels: Vec<Level>,
    /// Cholesky factor of the coarsest matrix.
    coarsest: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    /// Right-hand sides and solutions of the levels below the first.
    rhs: Vec<Vec<f64>>,
    sol: Vec<Vec<f64>>,
    /// The coarsest level's right-hand side, solved in place.
    coarse: nalgebra::DVector<f64>,
}

impl Amg {
    /// The hierarchy of L + sigma I, L the Laplacian of the graph with the neighbour lists
    /// `of(i)` (symmetric, unit weights), sigma > 0; `ell` the same lists as padded rows
    /// (the finest level's products go through them, shared with the caller's).
    pub fn new<'a>(
        n: usize,
        of: impl Fn(usize) -> &'a [u32],
        sigma: f64,
        ell: std::rc::Rc<Ell>,
    ) -> Option<Self> {
        let mut a = Csr::default();
        a.start.push(0);
        for i in 0..n {
            let row = of(i);
            a.cols.extend_from_slice(row);
            a.vals.extend(std::iter::repeat_n(-1.0, row.len()));
            a.start.push(a.cols.len());
            a.diag.push(row.len() as f64 + sigma);
        }
        a.ell = Some((ell, sigma));
        let mut levels = Vec::new();
        while a.len() > COARSEST {
            let (aggregate, count) = aggregate(&a);
            if count as f64 > 0.9 * a.len() as f64 {
                // Coarsening has stalled (a graph without edges, say): solve directly.
                break;
            }
            let coarse = galerkin(&a, &aggregate, count);
            let n = a.len();
            levels.push(Level {
                step: a.diag.iter().map(|d| OMEGA / d).collect(),
                a,
                aggregate,
                x: vec![0.0; n],
                r: vec![0.0; n],
            });
            a = coarse;
        }
        let m = a.len();
        let mut dense = nalgebra::DMatrix::zeros(m, m);
        for i in 0..m {
            dense[(i, i)] = a.diag[i];
            for k in a.start[i]..a.start[i + 1] {
                dense[(i, a.cols[k] as usize)] += a.vals[k];
            }
        }
        let coarsest = nalgebra::Cholesky::new(dense)?;
        let mut rhs: Vec<Vec<f64>> = levels
            .iter()
            .skip(1)
            .map(|l| vec![0.0; l.a.len()])
            .collect();
        rhs.push(vec![0.0; m]);
        let sol = rhs.clone();
        Some(Self {
            levels,
            coarsest,
            rhs,
            sol,
            coarse: nalgebra::DVector::zeros(m),
        })
    }

    /// z = M^-1 r, M the V-cycle's approximation of L + sigma I.
    pub fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        if self.levels.is_empty() {
            self.solve_coarsest(r, z);
            return;
        }
        self.cycle(0, r, z);
    }

    /// The coarsest level's exact solve of `b`, into `out`.
    fn solve_coarsest(&mut self, b: &[f64], out: &mut [f64]) {
        self.coarse.as_mut_slice().copy_from_slice(b);
        self.coarsest.solve_mut(&mut self.coarse);
        out.copy_from_slice(self.coarse.as_slice());
    }

    /// One V-cycle on level `k` for the right-hand side `b`, into `out`.
    fn cycle(&mut self, k: usize, b: &[f64], out: &mut [f64]) {
        {
            let level = &mut self.levels[k];
            let n = level.a.len();
            let (x, r, step) = (&mut level.x[..n], &mut level.r[..n], &level.step[..n]);
            // Pre-smoothing from x = 0 (its first sweep is x = step b).
            for sweep in 0..SWEEPS {
                if sweep == 0 {
                    for i in 0..n {
                        x[i] = step[i] * b[i];
                    }
                } else {
                    level.a.apply(x, r);
                    for i in 0..n {
                        x[i] += step[i] * (b[i] - r[i]);
                    }
                }
            }
            // Coarse correction: restrict the residual (sum over each aggregate), solve
            // below, prolong (add to every member).
            level.a.apply(x, r);
            let coarse_b = &mut self.rhs[k];
            coarse_b.fill(0.0);
            for i in 0..n {
                coarse_b[level.aggregate[i] as usize] += b[i] - r[i];
            }
        }
        let coarse_b = std::mem::take(&mut self.rhs[k]);
        let mut coarse_x = std::mem::take(&mut self.sol[k]);
        if k + 1 < self.levels.len() {
            self.cycle(k + 1, &coarse_b, &mut coarse_x);
        } else {
            self.solve_coarsest(&coarse_b, &mut coarse_x);
        }
        self.rhs[k] = coarse_b;
        let level = &mut self.levels[k];
        let n = level.a.len();
        let (x, r, step) = (&mut level.x[..n], &mut level.r[..n], &level.step[..n]);
        for i in 0..n {
            x[i] += COARSE_CORRECTION * coarse_x[level.aggregate[i] as usize];
        }
        self.sol[k] = coarse_x;
        // Post-smoothing (the same sweeps: a symmetric preconditioner).
        for _ in 0..SWEEPS {
            level.a.apply(x, r);
            for i in 0..n {
                x[i] += step[i] * (b[i] - r[i]);
            }
        }
        out.copy_from_slice(x);
    }
}

/// Greedy aggregation: returns each node's aggregate and the number of aggregates.
fn aggregate(a: &Csr) -> (Vec<u32>, usize) {
    const FREE: u32 = u32::MAX;
    let n = a.len();
    let mut agg = vec![FREE; n];
    let mut count = 0u32;
    let row = |i: usize| &a.cols[a.start[i]..a.start[i + 1]];
    // A free node whose neighbours are all free starts an aggregate with them.
    for i in 0..n {
        if agg[i] != FREE || row(i).iter().any(|&j| agg[j as usize] != FREE) {
            continue;
        }
        agg[i] = count;
        for &j in row(i) {
            agg[j as usize] = count;
        }
        count += 1;
    }
    // The rest join a neighbouring aggregate, or form their own.
    for i in 0..n {
        if agg[i] != FREE {
            continue;
        }
        match row(i).iter().map(|&j| agg[j as usize]).find(|&g| g != FREE) {
            Some(g) => agg[i] = g,
            None => {
                agg[i] = count;
                for &j in row(i) {
                    if agg[j as usize] == FREE {
                        agg[j as usize] = count;
                    }
                }
                count += 1;
            }
        }
    }
    (agg, count as usize)
}

/// P^T A P for the piecewise-constant P of `agg`.
fn galerkin(a: &Csr, agg: &[u32], count: usize) -> Csr {
    // Members of each aggregate.
    let mut first = vec![0usize; count + 1];
    for &g in agg {
        first[g as usize + 1] += 1;
    }
    for g in 0..count {
        first[g + 1] += first[g];
    }
    let mut members = vec![0u32; agg.len()];
    let mut fill = first.clone();
    for (i, &g) in agg.iter().enumerate() {
        members[fill[g as usize]] = i as u32;
        fill[g as usize] += 1;
    }
    let mut c = Csr::default();
    c.start.push(0);
    // Sparse accumulator: the position of each coarse column in the current row.
    let mut slot = vec![usize::MAX; count];
    let mut touched: Vec<u32> = Vec::new();
    for g in 0..count {
        let mut diag = 0.0;
        let row_start = c.cols.len();
        for &i in &members[first[g]..first[g + 1]] {
            let i = i as usize;
            diag += a.diag[i];
            for k in a.start[i]..a.start[i + 1] {
                let h = agg[a.cols[k] as usize] as usize;
                let v = a.vals[k];
                if h == g {
                    diag += v;
                } else if slot[h] == usize::MAX {
                    slot[h] = c.cols.len();
                    c.cols.push(h as u32);
                    c.vals.push(v);
                    touched.push(h as u32);
                } else {
                    c.vals[slot[h]] += v;
                }
            }
        }
        debug_assert!(c.cols.len() >= row_start);
        for &h in &touched {
            slot[h as usize] = usize::MAX;
        }
        touched.clear();
        c.diag.push(diag);
        c.start.push(c.cols.len());
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Laplacian of a path of n nodes, as neighbour lists.
    fn path(n: usize) -> Vec<Vec<u32>> {
        (0..n)
            .map(|i| {
                let mut v = Vec::new();
                if i > 0 {
                    v.push(i as u32 - 1);
                }
                if i + 1 < n {
                    v.push(i as u32 + 1);
                }
                v
            })
            .collect()
    }

    #[test]
    fn preconditioner_is_symmetric_positive_definite_and_approximates_the_inverse() {
        // A 40 x 40 grid graph (1,600 nodes: three levels and a direct solve).
        let side = 40;
        let n = side * side;
        let lists: Vec<Vec<u32>> = (0..n)
            .map(|i| {
                let (r, c) = (i / side, i % side);
                let mut v = Vec::new();
                if r > 0 {
                    v.push((i - side) as u32);
                }
                if r + 1 < side {
                    v.push((i + side) as u32);
                }
                if c > 0 {
                    v.push((i - 1) as u32);
                }
                if c + 1 < side {
                    v.push((i + 1) as u32);
                }
                v
            })
            .collect();
        let sigma = 1e-3;
        let mut amg = Amg::new(
            n,
            |i| &lists[i],
            sigma,
            std::rc::Rc::new(Ell::new(n, |i| &lists[i])),
        )
        .expect("SPD");
        assert!(amg.levels.len() >= 2, "{} levels", amg.levels.len());
        let a = |x: &[f64]| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    (lists[i].len() as f64 + sigma) * x[i]
                        - lists[i].iter().map(|&j| x[j as usize]).sum::<f64>()
                })
                .collect()
        };
        let u: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.5)
            .collect();
        let v: Vec<f64> = (0..n)
            .map(|i| ((i * 104729) % 97) as f64 / 97.0 - 0.5)
            .collect();
        let (mut mu, mut mv) = (vec![0.0; n], vec![0.0; n]);
        amg.apply(&u, &mut mu);
        amg.apply(&v, &mut mv);
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        // Symmetric: v . M^-1 u = u . M^-1 v; positive: u . M^-1 u > 0.
        let (s1, s2) = (dot(&v, &mu), dot(&u, &mv));
        assert!((s1 - s2).abs() < 1e-9 * s1.abs().max(1.0), "{s1} vs {s2}");
        assert!(dot(&u, &mu) > 0.0);
        // A good preconditioner for a conjugate-gradient-type solver (LOBPCG is one): ten
        // steps of preconditioned CG on A x = u reduce the residual a thousandfold, and far
        // more than ten steps of plain CG do.
        let cg = |amg: &mut Option<&mut Amg>| {
            let mut r = u.clone();
            let mut z = vec![0.0; n];
            let mut precondition = |r: &[f64], z: &mut [f64]| match amg {
                Some(amg) => amg.apply(r, z),
                None => z.copy_from_slice(r),
            };
            precondition(&r, &mut z);
            let mut p = z.clone();
            let mut rz = dot(&r, &z);
            for _ in 0..10 {
                let ap = a(&p);
                let step = rz / dot(&p, &ap);
                for i in 0..n {
                    r[i] -= step * ap[i];
                }
                precondition(&r, &mut z);
                let next = dot(&r, &z);
                for i in 0..n {
                    p[i] = z[i] + next / rz * p[i];
                }
                rz = next;
            }
            dot(&r, &r).sqrt() / dot(&u, &u).sqrt()
        };
        let (with, plain) = (cg(&mut Some(&mut amg)), cg(&mut None));
        assert!(with < 1e-3, "residual reduced only to {with:e}");
        assert!(with < plain / 100.0, "{with:e} against {plain:e} without");
    }

    #[test]
    fn small_graphs_are_solved_directly() {
        let lists = path(50);
        let mut amg = Amg::new(
            50,
            |i| &lists[i],
            0.5,
            std::rc::Rc::new(Ell::new(50, |i| &lists[i])),
        )
        .expect("SPD");
        assert!(amg.levels.is_empty());
        let b: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let mut x = vec![0.0; 50];
        amg.apply(&b, &mut x);
        // Exact: (L + 0.5 I) x = b.
        for i in 0..50 {
            let lx = (lists[i].len() as f64 + 0.5) * x[i]
                - lists[i].iter().map(|&j| x[j as usize]).sum::<f64>();
            assert!((lx - b[i]).abs() < 1e-9, "row {i}: {lx} vs {}", b[i]);
        }
    }
}
