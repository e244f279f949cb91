//! Unit tests of the metrics: connectivity (dense, sparse, warm-started, reused), the
//! preconditioners, cohesion (exact and projected).

use super::connectivity::{DENSE_CONNECTIVITY_MAX, long_axis_coordinate};
use super::lobpcg::{EIGEN_MAX_ITERATIONS, LobpcgWork, lobpcg_lambda2_with};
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

#[test]
fn the_nearest_obstacle_through_a_bvh_is_the_nearest_of_all() {
    use crate::geom::Shape;
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    for trial in 0..20 {
        // Blocks, rotated rectangles and disks, some overlapping, and robots anywhere
        // (inside obstacles too).
        let obstacles: Vec<Shape> = (0..100 + trial * 10)
            .map(|k| {
                let center =
                    crate::geom::v2(rng.random_range(0.0..30.0), rng.random_range(0.0..20.0));
                match k % 3 {
                    0 => Shape::Block {
                        center,
                        half_extents: crate::geom::v2(
                            rng.random_range(0.05..2.0),
                            rng.random_range(0.05..0.5),
                        ),
                    },
                    1 => Shape::Rect {
                        center,
                        half_extents: crate::geom::v2(
                            rng.random_range(0.05..1.0),
                            rng.random_range(0.05..1.0),
                        ),
                        angle: rng.random_range(0.0..3.0),
                    },
                    _ => Shape::Disk {
                        center,
                        radius: rng.random_range(0.05..0.8),
                    },
                }
            })
            .collect();
        let positions: Vec<crate::geom::Vec2> = (0..50)
            .map(|_| crate::geom::v2(rng.random_range(-5.0..35.0), rng.random_range(-5.0..25.0)))
            .collect();
        let tree = crate::sensing::obstacle_bvh(&obstacles);
        assert_eq!(
            nearest_obstacle_in(&tree, &positions, 0.25, &obstacles),
            nearest_obstacle(&positions, 0.25, &obstacles),
            "trial {trial}"
        );
    }
}
