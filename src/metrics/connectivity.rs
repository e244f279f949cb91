//! Connectivity: the sensing graph's Laplacian, lambda2 by the dense and the sparse
//! solvers, the paper's percentage.

use super::lobpcg::{LobpcgWork, lobpcg_lambda2, ripple};
use crate::geom::{Vec2, centroid};
use crate::sensing::Neighbours;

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
pub(crate) const DENSE_CONNECTIVITY_MAX: usize = 64;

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
///
/// [`MULTIGRID_FROM`]: super::MULTIGRID_FROM
#[derive(Debug, Default)]
pub(super) struct Connectivity {
    /// The graph of the last frame solved for, and its lambda2.
    last: Option<(Neighbours, f64)>,
    fiedler: Vec<f64>,
    work: LobpcgWork,
    pub(super) last_iterations: u32,
}

impl Connectivity {
    pub(super) fn percentage(&mut self, positions: &[Vec2], graph: &Neighbours) -> f64 {
        if positions.len() < 2 {
            return 0.0;
        }
        100.0 * self.lambda2(positions, graph) / positions.len() as f64
    }

    pub(super) fn lambda2(&mut self, positions: &[Vec2], graph: &Neighbours) -> f64 {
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
pub(super) fn long_axis_coordinate(positions: &[Vec2]) -> Vec<f64> {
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
