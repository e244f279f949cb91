//! LOBPCG for lambda2 on the complement of the constant vector, Jacobi- or
//! multigrid-preconditioned.

use super::amg;
use super::kernels::{deflate, dot, dots, fused};
use crate::sensing::Neighbours;

/// The sparse solver stops when the eigen-residual |L x - theta x| is below this fraction of
/// theta (theta is then within that fraction of an eigenvalue).
pub(crate) const EIGEN_TOLERANCE: f64 = 1e-7;

/// Iteration bound of the sparse solver.
pub(crate) const EIGEN_MAX_ITERATIONS: u32 = 5000;

/// A deterministic pseudo-random number in [0, 1) for robot `i`.
pub(super) fn ripple(i: usize) -> f64 {
    ((i as f64) * 0.618_033_988_75).fract()
}

/// The vectors of [`lobpcg_lambda2`], kept from frame to frame (no allocation per
/// iteration).
#[derive(Debug, Default)]
pub(super) struct LobpcgWork {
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
pub(super) fn lobpcg_lambda2(
    graph: &Neighbours,
    x: &mut Vec<f64>,
    work: &mut LobpcgWork,
) -> (f64, u32) {
    lobpcg_lambda2_with(graph, x, work, graph.len() >= MULTIGRID_FROM)
}

/// Team size from which the sparse solver's preconditioner is the aggregation multigrid
/// V-cycle of L + sigma I (`metrics/amg.rs`) instead of the diagonal (Jacobi): from here
/// it needs several times fewer iterations and the frame costs less (measured in
/// PERFORMANCE.md; `cargo test --release --lib lambda2_preconditioners -- --nocapture`).
pub(crate) const MULTIGRID_FROM: usize = 400;

/// [`lobpcg_lambda2`] with the multigrid preconditioner or the Jacobi one.
pub(super) fn lobpcg_lambda2_with(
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
