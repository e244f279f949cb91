//! The run summary: an observer that folds every frame into totals and means.

use std::fmt;

use crate::controller::Fallback;
use crate::metrics::Metrics;
use crate::sim::{Frame, Observer};
use crate::world::World;

/// Running means of the metrics over the frames after the initial one.
#[derive(Clone, Debug, Default)]
pub struct MetricMeans {
    pub cohesion: f64,
    pub connectivity: f64,
    pub nearest_obstacle_mean: f64,
    pub nearest_obstacle_min: f64,
    pub distance_to_goal: f64,
    pub mean_speed: f64,
}

/// Totals of a run.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    pub world: String,
    /// "method, noise, instance" of the run.
    pub run: String,
    pub robots: usize,
    /// Control steps taken.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_time: f64,
    /// Wall time, s (filled in by the caller).
    pub wall_time: f64,
    /// First step at which the goal was reached.
    pub reached_step: Option<u64>,
    pub initial: Metrics,
    pub last: Metrics,
    pub means: MetricMeans,
    /// Sum over steps of the robot-robot pairs in contact in that step.
    pub robot_robot_contact_steps: u64,
    /// Sum over steps of the robot-obstacle pairs in contact in that step.
    pub robot_obstacle_contact_steps: u64,
    /// Contacts that began.
    pub contacts_started: u64,
    /// Deepest penetration seen, m.
    pub deepest_penetration: f64,
    /// Games played (robots x steps).
    pub games: u64,
    pub iterations_total: u64,
    pub iterations_max: u32,
    pub games_converged: u64,
    pub stability_failures: u64,
    pub max_nash_residual: f64,
    /// Games whose gradient step was infeasible (ring fallback or escape).
    pub constrained_games: u64,
    /// Games in which no candidate was feasible.
    pub escapes: u64,
    /// Largest robot speed seen, m/s.
    pub max_speed_seen: f64,
    /// Set when the run ended early and cleanly: the reason and the exit code to use.
    pub stopped: Option<(String, u8)>,
    /// The first contact that began: step, pair, penetration (m), normal speed (m/s).
    pub first_contact: Option<(u64, crate::physics::ContactPairId, f64, f64)>,
    /// The standard navigation metrics.
    pub nav: crate::navigation::NavStats,
    /// The world's step limit.
    pub max_steps: u64,
    /// FNV-1a 64 over the bits of every frame's positions and velocities: equal for
    /// bit-identical trajectories.
    pub trajectory_hash: u64,
}

impl Summary {
    /// Whether the run ran to its step limit without reaching the goal.
    pub fn timeout(&self) -> bool {
        self.reached_step.is_none() && self.steps >= self.max_steps && self.stopped.is_none()
    }

    /// Mean Algorithm 1 iterations per game.
    pub fn iterations_mean(&self) -> f64 {
        if self.games == 0 {
            0.0
        } else {
            self.iterations_total as f64 / self.games as f64
        }
    }
}

impl Observer for Summary {
    fn wants_estimates(&self) -> bool {
        false
    }

    fn on_frame(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        self.nav.observe(world, f);
        if f.step == 0 {
            self.trajectory_hash = 0xcbf2_9ce4_8422_2325;
        }
        for v in f.positions.iter().chain(f.velocities) {
            for x in [v.x, v.y] {
                for b in x.to_bits().to_le_bytes() {
                    self.trajectory_hash =
                        (self.trajectory_hash ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        }
        if f.step == 0 {
            self.max_steps = world.max_steps;
            self.world = world.name.clone();
            self.robots = f.positions.len();
            self.initial = f.metrics;
            self.last = f.metrics;
            return Ok(());
        }
        self.steps = f.step;
        self.sim_time = f.time;
        let m = &f.metrics;
        if m.reached && self.reached_step.is_none() {
            self.reached_step = Some(f.step);
        }
        let k = f.step as f64;
        let upd = |mean: &mut f64, x: f64| *mean += (x - *mean) / k;
        upd(&mut self.means.cohesion, m.cohesion);
        upd(&mut self.means.connectivity, m.connectivity);
        upd(
            &mut self.means.nearest_obstacle_mean,
            m.nearest_obstacle_mean,
        );
        upd(&mut self.means.nearest_obstacle_min, m.nearest_obstacle_min);
        upd(&mut self.means.distance_to_goal, m.distance_to_goal);
        upd(&mut self.means.mean_speed, m.mean_speed);
        self.last = *m;
        let c = f.contacts;
        self.robot_robot_contact_steps += c.robot_robot as u64;
        self.robot_obstacle_contact_steps += c.robot_obstacle as u64;
        self.contacts_started += c.started as u64;
        self.deepest_penetration = self.deepest_penetration.max(c.deepest_penetration);
        if self.first_contact.is_none()
            && let Some(e) = c.events.first()
        {
            self.first_contact = Some((f.step, e.pair, e.penetration, e.normal_speed));
        }
        for d in f.decisions {
            let g = &d.diagnostics;
            self.games += 1;
            self.iterations_total += g.iterations as u64;
            self.iterations_max = self.iterations_max.max(g.iterations);
            self.games_converged += g.converged as u64;
            self.stability_failures += (!g.stable) as u64;
            self.max_nash_residual = self.max_nash_residual.max(g.nash_residual);
            self.constrained_games += (g.fallback != Fallback::None) as u64;
            self.escapes += (g.fallback == Fallback::Escape) as u64;
        }
        for v in f.velocities {
            self.max_speed_seen = self.max_speed_seen.max(v.norm());
        }
        Ok(())
    }
}

fn fmt_dist(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "n/a (no obstacles)".into()
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "world            {} ({} robots)",
            self.world, self.robots
        )?;
        writeln!(
            f,
            "steps            {} ({:.1} s simulated, {:.2} s wall, {:.1}x real time)",
            self.steps,
            self.sim_time,
            self.wall_time,
            if self.wall_time > 0.0 {
                self.sim_time / self.wall_time
            } else {
                0.0
            }
        )?;
        if let Some((reason, _)) = &self.stopped {
            writeln!(f, "stopped          {reason}")?;
        }
        match self.reached_step {
            Some(s) => writeln!(f, "goal             reached at step {s}")?,
            None if self.timeout() => writeln!(f, "goal             not reached (timeout)")?,
            None => writeln!(f, "goal             not reached")?,
        }
        let nav = &self.nav;
        writeln!(
            f,
            "navigation       {}/{} robots arrived, makespan {}, mean time to goal {}, path-length ratio {:.3}, min separation (m) {}",
            nav.arrived(),
            self.robots,
            nav.makespan().map_or("-".into(), |s| format!("step {s}")),
            nav.mean_time_to_goal()
                .map_or("-".into(), |t| format!("{t:.1} s")),
            nav.path_length_ratio(),
            if nav.min_separation.is_finite() {
                format!("{:.3}", nav.min_separation)
            } else {
                "- (no two robots ever within sensing distance)".into()
            }
        )?;
        match &nav.deadlock {
            Some(d) => writeln!(
                f,
                "deadlock         at step {}: robots {:?} moved less than {} m in {} steps away from their goals",
                d.step,
                d.robots,
                crate::navigation::DEADLOCK_DISPLACEMENT,
                crate::navigation::DEADLOCK_WINDOW
            )?,
            None => writeln!(f, "deadlock         none")?,
        }
        let m = &self.last;
        let a = &self.means;
        writeln!(f, "metric                        final        mean")?;
        writeln!(
            f,
            "  cohesion (m)          {:>12.3} {:>11.3}",
            m.cohesion, a.cohesion
        )?;
        writeln!(
            f,
            "  connectivity (%)      {:>12.2} {:>11.2}",
            m.connectivity, a.connectivity
        )?;
        writeln!(
            f,
            "  nearest obstacle (m)  {:>12} {:>11}   (mean over robots)",
            fmt_dist(m.nearest_obstacle_mean),
            fmt_dist(a.nearest_obstacle_mean)
        )?;
        writeln!(
            f,
            "  nearest obstacle (m)  {:>12} {:>11}   (closest robot)",
            fmt_dist(m.nearest_obstacle_min),
            fmt_dist(a.nearest_obstacle_min)
        )?;
        writeln!(
            f,
            "  distance to goal (m)  {:>12.3} {:>11.3}",
            m.distance_to_goal, a.distance_to_goal
        )?;
        writeln!(
            f,
            "  mean speed (m/s)      {:>12.3} {:>11.3}   (fastest robot seen: {:.3})",
            m.mean_speed, a.mean_speed, self.max_speed_seen
        )?;
        writeln!(
            f,
            "contacts         robot-robot {} pair-steps, robot-obstacle {} pair-steps, {} started, deepest penetration {:.4} m",
            self.robot_robot_contact_steps,
            self.robot_obstacle_contact_steps,
            self.contacts_started,
            self.deepest_penetration
        )?;
        if let Some((step, pair, depth, speed)) = &self.first_contact {
            writeln!(
                f,
                "first contact    step {step}: {}, penetration {depth:.4} m, normal speed {speed:.3} m/s",
                crate::physics::describe_pair(*pair)
            )?;
        }
        writeln!(
            f,
            "games            {} played, iterations mean {:.2} max {}, converged {:.1}%, max Nash residual {:.3}",
            self.games,
            self.iterations_mean(),
            self.iterations_max,
            if self.games > 0 {
                100.0 * self.games_converged as f64 / self.games as f64
            } else {
                0.0
            },
            self.max_nash_residual
        )?;
        writeln!(
            f,
            "                 stability condition failed in {} games; gradient step infeasible in {} ({} without any feasible strategy)",
            self.stability_failures, self.constrained_games, self.escapes
        )?;
        write!(f, "trajectory hash  {:016x}", self.trajectory_hash)
    }
}
