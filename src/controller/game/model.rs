//! Robot i's game built from its observation: the players, their goals and the
//! per-player lists, from a per-thread pool of buffers.

use super::super::Observation;
use super::params::{GameParams, NeighbourGoals, VELOCITY_GOAL_HORIZON};
use crate::geom::Vec2;

/// Robot i's game, built from its observation. Player 0 is robot i.
pub(super) struct Game<'a> {
    pub(super) params: &'a GameParams,
    /// Each player's goal (player 0's is the robot's own; the others' as modelled).
    pub(super) goals: Vec<Vec2>,
    /// Players' (sensed) positions.
    pub(super) p: Vec<Vec2>,
    pub(super) obstacles: &'a [Vec2],
    /// For each player, the other players within sensing distance of it (as i sees them).
    pub(super) neighbours: Lists,
    /// For each player, the obstacle points within sensing distance of it.
    pub(super) obstacles_of: Lists,
    /// For each player, the centres of its hard constraints that a strategy in its step
    /// disk could break (see [`Game::constraints`]).
    pub(super) hard: Lists<Vec2>,
    /// For each player, the players whose strategies may become its soft constraints.
    pub(super) soft_from: Lists,
    /// Each player's curvature h_a (see [`Game::curvature`]).
    pub(super) curvatures: Vec<f64>,
    /// Unit directions of the fallback ring, relative to the descent direction.
    pub(super) ring: std::sync::Arc<[Vec2]>,
}

/// Per-player lists in one allocation.
pub(super) struct Lists<T = usize> {
    items: Vec<T>,
    /// End of each player's list in `items`.
    ends: Vec<usize>,
}

impl<T> Default for Lists<T> {
    fn default() -> Self {
        Self {
            items: Vec::new(),
            ends: Vec::new(),
        }
    }
}

impl<T> Lists<T> {
    fn clear(&mut self) {
        self.items.clear();
        self.ends.clear();
    }

    /// Adds an item to the list being built.
    fn add(&mut self, item: T) {
        self.items.push(item);
    }

    /// Ends the list being built: it becomes the next player's.
    fn close(&mut self) {
        self.ends.push(self.items.len());
    }

    pub(super) fn get(&self, a: usize) -> &[T] {
        let start = if a == 0 { 0 } else { self.ends[a - 1] };
        &self.items[start..self.ends[a]]
    }
}

/// The unit directions of a ring of `k` candidates, computed once per `k` and thread.
fn ring(k: u32) -> std::sync::Arc<[Vec2]> {
    thread_local! {
        static RINGS: std::cell::RefCell<Vec<(u32, std::sync::Arc<[Vec2]>)>> =
            const { std::cell::RefCell::new(Vec::new()) };
    }
    let k = k.max(1);
    RINGS.with(|r| {
        if let Some((_, v)) = r.borrow().iter().find(|(kk, _)| *kk == k) {
            return v.clone();
        }
        let v: std::sync::Arc<[Vec2]> = (0..k)
            .map(|j| {
                let a = std::f64::consts::TAU * j as f64 / k as f64;
                Vec2::new(a.cos(), a.sin())
            })
            .collect();
        r.borrow_mut().push((k, v.clone()));
        v
    })
}

/// The allocations of a [`Game`], kept per thread for the next game (a control step builds
/// one game per robot).
#[derive(Default)]
struct GameBuffers {
    p: Vec<Vec2>,
    goals: Vec<Vec2>,
    curvatures: Vec<f64>,
    neighbours: Lists,
    obstacles_of: Lists,
    hard: Lists<Vec2>,
    soft_from: Lists,
}

thread_local! {
    static POOL: std::cell::RefCell<Vec<GameBuffers>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl Drop for Game<'_> {
    fn drop(&mut self) {
        let buffers = GameBuffers {
            p: std::mem::take(&mut self.p),
            goals: std::mem::take(&mut self.goals),
            curvatures: std::mem::take(&mut self.curvatures),
            neighbours: std::mem::take(&mut self.neighbours),
            obstacles_of: std::mem::take(&mut self.obstacles_of),
            hard: std::mem::take(&mut self.hard),
            soft_from: std::mem::take(&mut self.soft_from),
        };
        // A few games at most are alive at once on a thread.
        POOL.with(|pool| {
            let mut pool = pool.borrow_mut();
            if pool.len() < 4 {
                pool.push(buffers);
            }
        });
    }
}

impl<'a> Game<'a> {
    pub(super) fn new(params: &'a GameParams, obs: &'a Observation) -> Self {
        Self::build(params, obs, obs.goal, usize::MAX)
    }

    /// The game of `obs` with `goal` as the robot's goal, for robot i's own best response
    /// alone: only player 0's lists are built (the others' are empty).
    pub(super) fn for_robot_alone(
        params: &'a GameParams,
        obs: &'a Observation,
        goal: Vec2,
    ) -> Self {
        Self::build(params, obs, goal, 1)
    }

    /// The game, with the lists of the first `listed` players.
    fn build(params: &'a GameParams, obs: &'a Observation, goal: Vec2, listed: usize) -> Self {
        let GameBuffers {
            mut p,
            mut goals,
            mut curvatures,
            mut neighbours,
            mut obstacles_of,
            mut hard,
            mut soft_from,
        } = POOL
            .with(|pool| pool.borrow_mut().pop())
            .unwrap_or_default();
        p.clear();
        goals.clear();
        curvatures.clear();
        neighbours.clear();
        obstacles_of.clear();
        hard.clear();
        soft_from.clear();
        p.push(obs.position);
        p.extend_from_slice(&obs.neighbours);
        // Which players and obstacles player a interacts with: those within the range of the
        // sensor robot i has, as i sees them.
        let s2 = obs.sensing_range * obs.sensing_range;
        let n = p.len();
        let reach = params.tau + params.alpha;
        let r2 = reach * reach;
        // A strategy stays within alpha of its player's position (up to rounding, hence the
        // second alpha), so only players this near can have strategies within reach of a's.
        let far = reach + 2.0 * params.alpha;
        let f2 = far * far;
        // One pass per player: its neighbours in the game (robot i plays against everything
        // it sensed), the hard constraints a strategy in its step disk could break (the
        // other players' positions, then its obstacle points), and the players whose
        // strategies may become soft constraints.
        for a in 0..n {
            if a >= listed {
                neighbours.close();
                obstacles_of.close();
                hard.close();
                soft_from.close();
                continue;
            }
            let pa = p[a];
            for (b, &pb) in p.iter().enumerate() {
                if b == a {
                    continue;
                }
                let d2 = (pb - pa).norm_squared();
                if a == 0 || d2 <= s2 {
                    neighbours.add(b);
                }
                if d2 < r2 {
                    hard.add(pb);
                }
                if d2 < f2 {
                    soft_from.add(b);
                }
            }
            // Every sensed obstacle point near enough constrains the strategy; the cost
            // counts each obstacle (or group of parts) once.
            for &o in &obs.obstacles {
                let d2 = (o - pa).norm_squared();
                if (a == 0 || d2 <= s2) && d2 < r2 {
                    hard.add(o);
                }
            }
            crate::controller::for_each_obstacle(
                obs,
                pa,
                |_, d2| a == 0 || d2 <= s2,
                |k| obstacles_of.add(k),
            );
            neighbours.close();
            obstacles_of.close();
            hard.close();
            soft_from.close();
        }
        curvatures.extend((0..n).map(|a| {
            params.beta1 + params.beta2 * neighbours.get(a).len() as f64
                - params.beta3 * obstacles_of.get(a).len() as f64
        }));
        let ring = ring(params.candidate_directions);
        goals.extend((0..n).map(|a| {
            if a == 0 || obs.neighbour_goals.len() != n - 1 {
                // The robot itself, or a team goal (neighbour goals not given).
                return goal;
            }
            match params.neighbour_goals {
                NeighbourGoals::Own => goal,
                NeighbourGoals::Known => obs.neighbour_goals[a - 1],
                NeighbourGoals::Velocity => {
                    let v = obs
                        .neighbour_velocities
                        .get(a - 1)
                        .copied()
                        .unwrap_or_default();
                    p[a] + v * VELOCITY_GOAL_HORIZON
                }
            }
        }));
        Self {
            params,
            goals,
            p,
            obstacles: &obs.obstacles,
            neighbours,
            obstacles_of,
            hard,
            soft_from,
            curvatures,
            ring,
        }
    }
}
