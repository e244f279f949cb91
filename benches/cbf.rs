//! The CBF safety filter's QP, solved two ways: `cargo bench --bench cbf`.
//!
//! The filter's own exact solver (`controller::cbf::project`: the nominal velocity, its
//! projection onto each constraint's boundary, and every point where two boundaries meet)
//! against the Clarabel interior-point solver (a well-kept conic solver crate: the barriers
//! as linear inequalities, the speed limit and the actuator's reach as second-order cones),
//! on the QPs the filter builds for robots in random crowds (2 to 20 neighbours and 0 to 10
//! obstacle points within 3.5 m, random velocities and nominal targets). Prints the time
//! per QP (median of 15 alternated rounds), how far the two answers lie apart, and whether
//! they agree on feasibility. Under `cargo test` (no `--bench` argument) one short round,
//! as a check that the two agree.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT,
};
use gamenav::controller::cbf::{CbfFilter, CbfParams, Constraint, project};
use gamenav::controller::{Controller, Decision, Observation};
use gamenav::geom::{Vec2, v2};
use rand::{Rng, SeedableRng};

struct Still;

impl Controller for Still {
    fn name(&self) -> &str {
        "still"
    }
    fn decide(&self, _: &Observation, _: &mut dyn rand::RngCore) -> Decision {
        Decision::velocity(Vec2::zeros())
    }
}

/// The QP min |u - nominal|^2 over `constraints` by Clarabel: `None` when infeasible.
fn clarabel(nominal: Vec2, constraints: &[Constraint]) -> Option<Vec2> {
    // Rows of A x + s = b, s in the cones: a . u >= b as -a . u + s = -b, s >= 0; a disk
    // |u - c| <= r as s = (r, u - c) in the second-order cone.
    let (mut rows, mut b, mut cones): (Vec<[f64; 2]>, Vec<f64>, Vec<SupportedConeT<f64>>) =
        (Vec::new(), Vec::new(), Vec::new());
    let planes: Vec<_> = constraints
        .iter()
        .filter_map(|c| match c {
            Constraint::HalfPlane { a, b } => Some((*a, *b)),
            _ => None,
        })
        .collect();
    for (a, bb) in &planes {
        rows.push([-a.x, -a.y]);
        b.push(-bb);
    }
    if !planes.is_empty() {
        cones.push(NonnegativeConeT(planes.len()));
    }
    for c in constraints {
        if let Constraint::Disk { center, radius } = c {
            rows.push([0.0, 0.0]);
            b.push(*radius);
            rows.push([-1.0, 0.0]);
            b.push(-center.x);
            rows.push([0.0, -1.0]);
            b.push(-center.y);
            cones.push(SecondOrderConeT(3));
        }
    }
    let dense: Vec<Vec<f64>> = rows.iter().map(|r| r.to_vec()).collect();
    let a = CscMatrix::from(&dense);
    let p = CscMatrix::from(&[[2.0, 0.0], [0.0, 2.0]]);
    let q = [-2.0 * nominal.x, -2.0 * nominal.y];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Some(v2(solver.solution.x[0], solver.solution.x[1]))
        }
        _ => None,
    }
}

fn main() {
    let timing = std::env::args().any(|a| a == "--bench");
    let (rounds, count) = if timing { (15, 2000) } else { (1, 200) };
    let filter = CbfFilter::new(Box::new(Still), CbfParams::for_tau(0.6), 0.1, 1.0, 3.0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut qps: Vec<(Vec2, Vec<Constraint>)> = Vec::with_capacity(count);
    let mut sizes = 0;
    while qps.len() < count {
        let around = |rng: &mut rand_chacha::ChaCha8Rng, min: f64| loop {
            let q = v2(rng.random_range(-3.5..3.5), rng.random_range(-3.5..3.5));
            if q.norm() > min && q.norm() < 3.5 {
                return q;
            }
        };
        let neighbours: Vec<Vec2> = (0..rng.random_range(2..=20))
            .map(|_| around(&mut rng, 0.55))
            .collect();
        let obstacles: Vec<Vec2> = (0..rng.random_range(0..=10))
            .map(|_| around(&mut rng, 0.3))
            .collect();
        let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let obs = Observation {
            position: Vec2::zeros(),
            velocity: v2(angle.cos(), angle.sin()) * rng.random_range(0.0..1.0),
            neighbour_velocities: vec![Vec2::zeros(); neighbours.len()],
            neighbours,
            obstacles,
            ..Default::default()
        };
        let mut cs = Vec::new();
        filter.constraints(&obs, &mut cs);
        sizes += cs.len();
        let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        qps.push((v2(angle.cos(), angle.sin()), cs));
    }
    // Agreement.
    let (mut both, mut neither, mut differ, mut far) = (0, 0, 0, 0.0f64);
    for (nominal, cs) in &qps {
        match (project(*nominal, cs), clarabel(*nominal, cs)) {
            (Some(a), Some(b)) => {
                both += 1;
                far = far.max((a - b).norm());
            }
            (None, None) => neither += 1,
            _ => differ += 1,
        }
    }
    // Time, alternated.
    let mut times = [Vec::new(), Vec::new()];
    for round in 0..2 * rounds {
        let k = round % 2;
        let start = std::time::Instant::now();
        for (nominal, cs) in &qps {
            let u = if k == 0 {
                project(*nominal, cs)
            } else {
                clarabel(*nominal, cs)
            };
            std::hint::black_box(u);
        }
        times[k].push(start.elapsed().as_nanos() as f64 / qps.len() as f64);
    }
    let median = |t: &mut Vec<f64>| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let (exact, conic) = (median(&mut times[0]), median(&mut times[1]));
    println!(
        "the CBF filter's QP, {count} QPs of {:.1} constraints on average, {rounds} rounds:",
        sizes as f64 / count as f64
    );
    println!("  exact (cbf::project)   median {exact:>10.0} ns per QP");
    println!(
        "  Clarabel 0.11          median {conic:>10.0} ns per QP ({:.1}x)",
        conic / exact
    );
    println!(
        "  agreement: {both} solved by both (answers at most {far:.1e} m/s apart), {neither} infeasible for both, {differ} where they differ"
    );
    // Clarabel's interior point stops at its tolerances (1e-8 on the gap and residuals): on
    // degenerate QPs (two constraints nearly parallel at the answer) its point lies up to a
    // few 1e-5 m/s from the exact one.
    assert!(far < 1e-3, "the two answers differ by {far} m/s");
    assert!(
        differ * 100 <= count,
        "{differ} of {count} QPs judged differently"
    );
}
