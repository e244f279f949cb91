//! A decentralized control-barrier-function (CBF) safety filter around any controller
//! (after Wang, Ames and Egerstedt, "Safety barrier certificates for collisions-free
//! multirobot systems", IEEE T-RO 2017, in the single-integrator form of Borrmann, Wang,
//! Ames and Egerstedt 2015, since a robot's input here is its velocity target).
//!
//! Each robot minimally changes its nominal velocity target u_nom (what the wrapped method
//! decided) into u, the solution of the small QP
//!
//! ```text
//! min |u - u_nom|^2   subject to
//!   2 (p - p_j) . u >= -gamma h_j / 2     each sensed neighbour j, h_j = |p - p_j|^2 - Ds^2
//!   2 (p - q_k) . u >= -gamma h_k         each sensed obstacle point k, h_k = |p - q_k|^2 - Do^2
//!   |u| <= v_max                          the speed limit
//!   |u - v| <= a_max dt                   what the actuator reaches in one control period
//! ```
//!
//! The barrier h_j >= 0 keeps the robots' centres at least Ds apart (the game's collision
//! distance tau by default) and h_k keeps a robot's centre Do from an obstacle's boundary
//! (tau / 2, ORCA's agent radius). dh/dt >= -gamma h makes the safe set forward invariant;
//! for a pair of robots the responsibility is shared without communication: each robot
//! takes half of the pair's constraint (as if the neighbour stood still and took the other
//! half), and alone the whole of an obstacle's.
//!
//! The QP is solved exactly ([`project`]): in the plane its answer is u_nom, the projection
//! of u_nom onto one constraint's boundary, or a point where two boundaries meet, so every
//! such candidate is tried and the nearest feasible one kept. When no velocity meets every
//! constraint (the actuator cannot turn in time, or noise put a neighbour inside the safe
//! distance from two sides), the robot brakes as hard as the actuator allows.

use super::{Controller, Decision, Diagnostics, Observation};
use crate::geom::Vec2;

/// The filter's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CbfParams {
    /// The barrier's rate gamma, 1/s: how fast h may fall towards 0 (larger lets robots
    /// come closer faster). Default 2.
    pub gamma: f64,
    /// Safe distance between two robots' centres Ds, m (the world's is the game's tau).
    /// Default 0.6.
    pub robot_distance: f64,
    /// Safe distance from a robot's centre to an obstacle's boundary Do, m (the world's is
    /// tau / 2). Default 0.3.
    pub obstacle_distance: f64,
}

impl Default for CbfParams {
    fn default() -> Self {
        Self {
            gamma: 2.0,
            robot_distance: 0.6,
            obstacle_distance: 0.3,
        }
    }
}

impl CbfParams {
    /// The defaults with the safe distances of the collision distance `tau`.
    pub fn for_tau(tau: f64) -> Self {
        Self {
            robot_distance: tau,
            obstacle_distance: tau / 2.0,
            ..Self::default()
        }
    }
}

/// A convex constraint on the velocity u.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Constraint {
    /// `a . u >= b`.
    HalfPlane { a: Vec2, b: f64 },
    /// `|u - center| <= radius`.
    Disk { center: Vec2, radius: f64 },
}

impl Constraint {
    /// How far `u` breaks the constraint (0 or less when it holds), m/s (a half-plane's
    /// excess measured along its normal).
    fn violation(&self, u: Vec2) -> f64 {
        match *self {
            Constraint::HalfPlane { a, b } => (b - a.dot(&u)) / a.norm(),
            Constraint::Disk { center, radius } => (u - center).norm() - radius,
        }
    }

    /// The point of the constraint's boundary nearest `u`.
    fn project(&self, u: Vec2) -> Vec2 {
        match *self {
            Constraint::HalfPlane { a, b } => u + a * ((b - a.dot(&u)) / a.norm_squared()),
            Constraint::Disk { center, radius } => {
                let d = u - center;
                let n = d.norm();
                if n < 1e-15 {
                    center + Vec2::new(radius, 0.0)
                } else {
                    center + d * (radius / n)
                }
            }
        }
    }
}

/// Points where the boundaries of `c` and `d` meet (none, one or two).
fn meet(c: &Constraint, d: &Constraint, out: &mut Vec<Vec2>) {
    use Constraint::{Disk, HalfPlane};
    match (*c, *d) {
        (HalfPlane { a: a1, b: b1 }, HalfPlane { a: a2, b: b2 }) => {
            let det = a1.x * a2.y - a1.y * a2.x;
            if det.abs() > 1e-12 * a1.norm() * a2.norm() {
                out.push(Vec2::new(
                    (b1 * a2.y - b2 * a1.y) / det,
                    (a1.x * b2 - a2.x * b1) / det,
                ));
            }
        }
        (HalfPlane { a, b }, Disk { center, radius })
        | (Disk { center, radius }, HalfPlane { a, b }) => {
            // The line a . u = b: its point nearest the centre, then along the line.
            let n = a.norm();
            let foot = center + a * ((b - a.dot(&center)) / (n * n));
            let dist = (foot - center).norm();
            if dist <= radius {
                let half = (radius * radius - dist * dist).max(0.0).sqrt();
                let along = Vec2::new(-a.y, a.x) / n;
                out.push(foot + along * half);
                out.push(foot - along * half);
            }
        }
        (
            Disk {
                center: c1,
                radius: r1,
            },
            Disk {
                center: c2,
                radius: r2,
            },
        ) => {
            let d = c2 - c1;
            let l = d.norm();
            if l < 1e-15 || l > r1 + r2 || l < (r1 - r2).abs() {
                return;
            }
            let x = (l * l + r1 * r1 - r2 * r2) / (2.0 * l);
            let h = (r1 * r1 - x * x).max(0.0).sqrt();
            let e = d / l;
            let base = c1 + e * x;
            let perp = Vec2::new(-e.y, e.x);
            out.push(base + perp * h);
            out.push(base - perp * h);
        }
    }
}

/// Tolerance on a constraint, m/s.
const FEASIBLE: f64 = 1e-9;

/// The velocity nearest `nominal` that meets every constraint, `None` when none does: the
/// exact solution of the QP min |u - nominal|^2 over the constraints' intersection (among
/// `nominal`, its projection onto each boundary, and every point where two boundaries
/// meet, the nearest feasible one).
pub fn project(nominal: Vec2, constraints: &[Constraint]) -> Option<Vec2> {
    let feasible = |u: Vec2| constraints.iter().all(|c| c.violation(u) <= FEASIBLE);
    if feasible(nominal) {
        return Some(nominal);
    }
    let mut best: Option<(f64, Vec2)> = None;
    let mut offer = |u: Vec2| {
        let d = (u - nominal).norm_squared();
        if best.is_none_or(|(bd, _)| d < bd) && feasible(u) {
            best = Some((d, u));
        }
    };
    for c in constraints {
        offer(c.project(nominal));
    }
    let mut points = Vec::new();
    for (i, c) in constraints.iter().enumerate() {
        for d in &constraints[i + 1..] {
            points.clear();
            meet(c, d, &mut points);
            for &u in &points {
                offer(u);
            }
        }
    }
    best.map(|(_, u)| u)
}

/// What the filter did at one decision, beside the wrapped method's own report.
#[derive(Debug)]
pub struct CbfDiagnostics {
    /// |u - u_nom|, m/s.
    pub correction: f64,
    /// Barrier constraints in the QP (those the speed disk could break).
    pub constraints: usize,
    /// No velocity met every constraint: the robot braked.
    pub infeasible: bool,
    /// The wrapped method's report.
    pub inner: Option<Box<dyn Diagnostics>>,
}

impl Diagnostics for CbfDiagnostics {
    fn values(&self, visit: &mut dyn FnMut(&'static str, f64)) {
        if let Some(inner) = &self.inner {
            inner.values(visit);
        }
        visit("cbf_correction", self.correction);
        visit("cbf_constraints", self.constraints as f64);
        visit("cbf_infeasible", if self.infeasible { 1.0 } else { 0.0 });
    }

    fn estimates(&self) -> Option<&[Vec2]> {
        self.inner.as_ref()?.estimates()
    }

    fn inner(&self) -> Option<&dyn Diagnostics> {
        self.inner.as_deref()
    }
}

/// The safety filter around `inner`, named `<inner>+cbf`.
pub struct CbfFilter {
    pub inner: Box<dyn Controller>,
    pub params: CbfParams,
    pub control_period: f64,
    pub max_speed: f64,
    /// The actuator's acceleration bound, m/s^2.
    pub max_acceleration: f64,
    name: String,
}

impl CbfFilter {
    /// `inner` filtered with `params`, for robots of `max_speed` and `max_acceleration`
    /// deciding every `control_period` s.
    pub fn new(
        inner: Box<dyn Controller>,
        params: CbfParams,
        control_period: f64,
        max_speed: f64,
        max_acceleration: f64,
    ) -> Self {
        let name = format!("{}+cbf", inner.name());
        Self {
            inner,
            params,
            control_period,
            max_speed,
            max_acceleration,
            name,
        }
    }

    /// The QP's constraints for the robot of `obs`, into `out`: the barriers the speed disk
    /// could break, then the speed limit and the actuator's reach.
    pub fn constraints(&self, obs: &Observation, out: &mut Vec<Constraint>) {
        out.clear();
        let p = obs.position;
        let g = self.params.gamma;
        let mut barrier = |q: Vec2, safe: f64, share: f64| {
            let a = (p - q) * 2.0;
            let h = (p - q).norm_squared() - safe * safe;
            let b = -g * h * share;
            // Met by every velocity within the speed limit: left out.
            if a.norm() * self.max_speed + b > 0.0 && a.norm() > 1e-12 {
                out.push(Constraint::HalfPlane { a, b });
            }
        };
        for &q in &obs.neighbours {
            barrier(q, self.params.robot_distance, 0.5);
        }
        for &q in &obs.obstacles {
            barrier(q, self.params.obstacle_distance, 1.0);
        }
        out.push(Constraint::Disk {
            center: Vec2::zeros(),
            radius: self.max_speed,
        });
        if self.max_acceleration.is_finite() {
            out.push(Constraint::Disk {
                center: obs.velocity,
                radius: self.max_acceleration * self.control_period,
            });
        }
    }

    /// The filtered velocity for the nominal `nominal` and what the filter did.
    pub fn filter(&self, obs: &Observation, nominal: Vec2) -> (Vec2, usize, bool) {
        let mut constraints = Vec::new();
        self.constraints(obs, &mut constraints);
        let barriers = constraints.len()
            - if self.max_acceleration.is_finite() {
                2
            } else {
                1
            };
        match project(nominal, &constraints) {
            Some(u) => (u, barriers, false),
            None => {
                // Brake as hard as the actuator allows.
                let v = obs.velocity;
                let dv = self.max_acceleration * self.control_period;
                let speed = v.norm();
                let u = if speed <= dv {
                    Vec2::zeros()
                } else {
                    v * (1.0 - dv / speed)
                };
                (u, barriers, true)
            }
        }
    }
}

impl Controller for CbfFilter {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(&self, obs: &Observation, rng: &mut dyn rand::RngCore) -> Decision {
        let nominal = self.inner.decide(obs, rng);
        let (mut velocity, constraints, infeasible) = self.filter(obs, nominal.velocity);
        // Rounding may put |u| a hair above the limit.
        let speed = velocity.norm();
        if speed > self.max_speed {
            velocity *= self.max_speed / speed;
        }
        Decision {
            velocity,
            strategy: nominal.strategy,
            report: Some(Box::new(CbfDiagnostics {
                correction: (velocity - nominal.velocity).norm(),
                constraints,
                infeasible,
                inner: nominal.report,
            })),
        }
    }

    fn diagnose_every(&mut self, steps: u64) {
        self.inner.diagnose_every(steps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_qp_has_its_known_answers() {
        let plane = Constraint::HalfPlane {
            a: v2(1.0, 0.0),
            b: 0.5,
        };
        // Feasible: unchanged.
        assert_eq!(project(v2(1.0, 2.0), &[plane]), Some(v2(1.0, 2.0)));
        // Onto the line x = 0.5.
        assert_eq!(project(v2(0.0, 2.0), &[plane]), Some(v2(0.5, 2.0)));
        // Onto the corner of two half-planes x >= 0.5, y >= 1.
        let corner = [
            plane,
            Constraint::HalfPlane {
                a: v2(0.0, 2.0),
                b: 2.0,
            },
        ];
        let u = project(v2(0.0, 0.0), &corner).unwrap();
        assert!((u - v2(0.5, 1.0)).norm() < 1e-12, "{u:?}");
        // Onto a disk, and where a line crosses it.
        let disk = Constraint::Disk {
            center: v2(0.0, 0.0),
            radius: 1.0,
        };
        let u = project(v2(3.0, 4.0), &[disk]).unwrap();
        assert!((u - v2(0.6, 0.8)).norm() < 1e-12);
        let u = project(v2(0.0, 2.0), &[disk, plane]).unwrap();
        assert!((u - v2(0.5, 0.75f64.sqrt())).norm() < 1e-12, "{u:?}");
        // Infeasible: x >= 2 beyond the unit disk.
        let far = Constraint::HalfPlane {
            a: v2(1.0, 0.0),
            b: 2.0,
        };
        assert_eq!(project(v2(0.0, 0.0), &[disk, far]), None);
    }

    #[test]
    fn no_sampled_feasible_velocity_is_nearer_than_the_answer() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut solved = 0;
        for _ in 0..200 {
            let mut cs = vec![Constraint::Disk {
                center: v2(0.0, 0.0),
                radius: 1.0,
            }];
            cs.push(Constraint::Disk {
                center: v2(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)),
                radius: rng.random_range(0.3..1.0),
            });
            for _ in 0..rng.random_range(0..5) {
                let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                cs.push(Constraint::HalfPlane {
                    a: v2(angle.cos(), angle.sin()) * rng.random_range(0.5..3.0),
                    b: rng.random_range(-1.5..0.5),
                });
            }
            let nominal = v2(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
            let answer = project(nominal, &cs);
            let mut nearest_sample: Option<f64> = None;
            for _ in 0..4000 {
                let u = v2(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                if cs.iter().all(|c| c.violation(u) <= 0.0) {
                    let d = (u - nominal).norm();
                    nearest_sample = Some(nearest_sample.map_or(d, |n: f64| n.min(d)));
                }
            }
            match answer {
                Some(u) => {
                    solved += 1;
                    assert!(cs.iter().all(|c| c.violation(u) <= 1e-9));
                    if let Some(n) = nearest_sample {
                        assert!((u - nominal).norm() <= n + 1e-9);
                    }
                }
                // No answer: no sample is feasible either.
                None => assert!(nearest_sample.is_none()),
            }
        }
        assert!(solved > 100, "{solved} of 200 feasible");
    }

    #[test]
    fn head_on_the_filter_slows_both_robots_before_the_safe_distance() {
        struct Straight;
        impl Controller for Straight {
            fn name(&self) -> &str {
                "straight"
            }
            fn decide(&self, obs: &Observation, _: &mut dyn rand::RngCore) -> Decision {
                Decision::velocity((obs.goal - obs.position).normalize())
            }
        }
        let f = CbfFilter::new(Box::new(Straight), CbfParams::for_tau(0.6), 0.1, 1.0, 3.0);
        assert_eq!(f.name(), "straight+cbf");
        // A neighbour 0.8 m ahead: h = 0.64 - 0.36 = 0.28, the robot's half allows
        // 1.6 u_x <= gamma h / 2 = 0.28, u_x <= 0.175 m/s; the actuator reaches it from 1 m/s
        // in one period only down to 0.7 m/s: infeasible, the robot brakes to 0.7.
        let obs = Observation {
            position: v2(0.0, 0.0),
            velocity: v2(1.0, 0.0),
            neighbours: vec![v2(0.8, 0.0)],
            goal: v2(5.0, 0.0),
            ..Default::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let d = f.decide(&obs, &mut rng);
        assert!(
            (d.velocity - v2(0.7, 0.0)).norm() < 1e-12,
            "{:?}",
            d.velocity
        );
        // At rest the constraint binds exactly: u_x = 0.175 m/s.
        let rest = Observation {
            velocity: v2(0.0, 0.0),
            ..obs
        };
        let d = f.decide(&rest, &mut rng);
        assert!(
            (d.velocity - v2(0.175, 0.0)).norm() < 1e-12,
            "{:?}",
            d.velocity
        );
        let report = d.diagnostics::<CbfDiagnostics>().unwrap();
        assert!((report.correction - 0.825).abs() < 1e-12 && !report.infeasible);
    }
}
