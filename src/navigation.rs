//! The field's standard navigation metrics of a run (as multi-robot navigation papers
//! report them), folded in frame by frame: who arrived when, path efficiency, the closest
//! approach, deadlocks.
//!
//! A robot arrives when it is first within T of its own goal; with a team goal, every robot
//! arrives when the team reaches it (the paper's success: the centroid within T). A robot's
//! straight-line distance is from its start to its own goal; with a team goal, the distance
//! the team's centroid has to cover.

use std::collections::VecDeque;

use crate::geom::Vec2;
use crate::metrics::centroid;
use crate::sim::Frame;
use crate::world::World;

/// Control steps over which a deadlock is judged (5 s at the paper worlds' 10 Hz).
pub const DEADLOCK_WINDOW: u64 = 50;

/// A robot away from its goal that moved less than this over the window is deadlocked, m.
pub const DEADLOCK_DISPLACEMENT: f64 = 0.25;

/// A deadlock: the first step at which robots away from their goals had barely moved for
/// [`DEADLOCK_WINDOW`] steps, and which robots.
#[derive(Clone, Debug, PartialEq)]
pub struct Deadlock {
    pub step: u64,
    pub robots: Vec<usize>,
}

/// Standard metrics of a run so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NavStats {
    straight: Vec<f64>,
    path: Vec<f64>,
    last: Vec<Vec2>,
    arrival: Vec<Option<u64>>,
    window: VecDeque<Vec<Vec2>>,
    /// Smallest surface-to-surface distance between two robots within sensing distance of
    /// each other, over the run, m (infinite if no two ever were).
    pub min_separation: f64,
    /// The first deadlock, if one happened.
    pub deadlock: Option<Deadlock>,
    last_step: u64,
    control_period: f64,
    /// The steps at which a robot crossed the world's gate line, in order.
    crossings: Vec<u64>,
    /// Whether the world has a gate line.
    gated: bool,
}

/// Whether the move from p to q crosses the segment a-b: p and q on either side of its
/// line (q on it counts, p on it does not, so a robot standing on the line crosses once)
/// and the crossing point within the segment.
pub fn crosses(p: Vec2, q: Vec2, a: Vec2, b: Vec2) -> bool {
    let d = b - a;
    let side = |x: Vec2| d.x * (x.y - a.y) - d.y * (x.x - a.x);
    let (sp, sq) = (side(p), side(q));
    if !((sp < 0.0 && sq >= 0.0) || (sp > 0.0 && sq <= 0.0)) {
        return false;
    }
    let t = sp / (sp - sq);
    let x = p + (q - p) * t;
    let along = (x - a).dot(&d) / d.norm_squared();
    (0.0..=1.0).contains(&along)
}

impl NavStats {
    /// Folds one frame in (frame 0 first).
    pub fn observe(&mut self, world: &World, f: &Frame) {
        let n = f.positions.len();
        let goals = world.goal.per_robot();
        if f.step == 0 || self.last.len() != n {
            let team_distance = (world.goal.at(f64::INFINITY).0 - centroid(f.positions)).norm();
            self.straight = (0..n)
                .map(|i| goals.map_or(team_distance, |g| (g[i] - f.positions[i]).norm()))
                .collect();
            self.path = vec![0.0; n];
            self.arrival = vec![None; n];
            self.min_separation = f64::INFINITY;
            self.control_period = world.control_period;
            self.crossings.clear();
            self.gated = world.gate.is_some();
        } else {
            for (i, p) in f.positions.iter().enumerate() {
                self.path[i] += (p - self.last[i]).norm();
                if let Some((a, b)) = world.gate
                    && crosses(self.last[i], *p, a, b)
                {
                    self.crossings.push(f.step);
                }
            }
        }
        self.last = f.positions.to_vec();
        self.last_step = f.step;
        let at_goal = |i: usize| match goals {
            Some(g) => (f.positions[i] - g[i]).norm() < world.reach_threshold,
            None => f.metrics.reached,
        };
        for i in 0..n {
            if self.arrival[i].is_none() && at_goal(i) {
                self.arrival[i] = Some(f.step);
            }
        }
        let r2 = 2.0 * world.team.radius;
        for i in 0..f.neighbours.len() {
            for &j in f.neighbours.of(i) {
                let gap = (f.positions[i] - f.positions[j as usize]).norm() - r2;
                self.min_separation = self.min_separation.min(gap);
            }
        }
        if self.deadlock.is_none() {
            self.window.push_back(f.positions.to_vec());
            if self.window.len() as u64 > DEADLOCK_WINDOW + 1 {
                self.window.pop_front();
            }
            if self.window.len() as u64 == DEADLOCK_WINDOW + 1 {
                let before = &self.window[0];
                let robots: Vec<usize> = (0..n)
                    .filter(|&i| {
                        !at_goal(i) && (f.positions[i] - before[i]).norm() < DEADLOCK_DISPLACEMENT
                    })
                    .collect();
                if !robots.is_empty() {
                    self.deadlock = Some(Deadlock {
                        step: f.step,
                        robots,
                    });
                    self.window.clear();
                }
            }
        }
    }

    /// Crossings of the gate line so far (a robot crossing back counts again; none without a
    /// gate).
    pub fn gate_crossings(&self) -> Option<u64> {
        self.gated.then_some(self.crossings.len() as u64)
    }

    /// Flow rate through the gate, robots per second: (N - 1) / (t_N - t_1) for the N
    /// crossings at times t_1..t_N, as pedestrian and crowd studies measure a bottleneck's
    /// flow (none with fewer than two crossings, or at one step).
    pub fn flow_rate(&self) -> Option<f64> {
        let (first, last) = (self.crossings.first()?, self.crossings.last()?);
        (self.crossings.len() >= 2 && last > first).then(|| {
            (self.crossings.len() - 1) as f64 / ((last - first) as f64 * self.control_period)
        })
    }

    /// Robots that have arrived.
    pub fn arrived(&self) -> usize {
        self.arrival.iter().filter(|a| a.is_some()).count()
    }

    /// The step the last robot arrived, if all did.
    pub fn makespan(&self) -> Option<u64> {
        self.arrival
            .iter()
            .copied()
            .collect::<Option<Vec<u64>>>()
            .and_then(|a| a.into_iter().max())
    }

    /// Mean over the robots that arrived of their arrival time, s.
    pub fn mean_time_to_goal(&self) -> Option<f64> {
        let a: Vec<u64> = self.arrival.iter().flatten().copied().collect();
        (!a.is_empty()).then(|| a.iter().sum::<u64>() as f64 / a.len() as f64 * self.control_period)
    }

    /// Mean over robots of path length over straight-line distance (robots with a zero
    /// straight-line distance left out); NaN before anyone moved.
    pub fn path_length_ratio(&self) -> f64 {
        let r: Vec<f64> = self
            .path
            .iter()
            .zip(&self.straight)
            .filter(|(_, s)| **s > 1e-9)
            .map(|(p, s)| p / s)
            .collect();
        if r.is_empty() {
            f64::NAN
        } else {
            r.iter().sum::<f64>() / r.len() as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;

    #[test]
    fn a_move_crosses_a_gate_once_and_only_within_it() {
        let (a, b) = (v2(0.0, -1.0), v2(0.0, 1.0));
        assert!(crosses(v2(-0.1, 0.0), v2(0.1, 0.0), a, b));
        assert!(crosses(v2(0.1, 0.5), v2(-0.1, 0.5), a, b), "either way");
        assert!(
            !crosses(v2(-0.1, 2.0), v2(0.1, 2.0), a, b),
            "beside the gate"
        );
        assert!(!crosses(v2(-0.3, 0.0), v2(-0.1, 0.0), a, b), "short of it");
        // Onto the line counts, off it again does not: one crossing.
        assert!(crosses(v2(-0.1, 0.0), v2(0.0, 0.0), a, b));
        assert!(!crosses(v2(0.0, 0.0), v2(0.1, 0.0), a, b));
    }
}
