//! One fold of a run ([`RunStats`]), shared by the printed [`Summary`] and `runs.csv`'s
//! row ([`crate::eval::RunRecord`]); the [`Summary`] observer around it.

use std::fmt;

use crate::controller::game::{Fallback, GameDiagnostics};
use crate::metrics::Metrics;
use crate::sim::{Flow, Frame, Observer, RunEnd, RunInfo};

/// FNV-1a, 64 bits, fed in pieces: the one hash of world texts and trajectories.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fnv1a(pub u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// Feeds `bytes`.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// Feeds a frame's positions and velocities, bit for bit (the trajectory hash).
    pub fn write_frame(
        &mut self,
        positions: &[crate::geom::Vec2],
        velocities: &[crate::geom::Vec2],
    ) {
        for v in positions.iter().chain(velocities) {
            for x in [v.x, v.y] {
                self.write(&x.to_bits().to_le_bytes());
            }
        }
    }

    /// The hash of `bytes` alone.
    pub fn of(bytes: &[u8]) -> u64 {
        let mut h = Self::default();
        h.write(bytes);
        h.0
    }
}

/// Running means of the metrics over the frames after the initial one.
#[derive(Clone, Debug, Default)]
pub struct MetricMeans {
    pub cohesion: f64,
    /// Mean |cohesion - R|.
    pub abs_cohesion_error: f64,
    pub connectivity: f64,
    pub nearest_obstacle_mean: f64,
    pub nearest_obstacle_min: f64,
    pub distance_to_goal: f64,
    pub mean_speed: f64,
}

/// Totals of the games played (from decisions that report [`GameDiagnostics`]: the game's
/// and the baselines' one-player games).
#[derive(Clone, Debug, Default)]
pub struct GameTotals {
    /// Games played (robots x steps).
    pub games: u64,
    pub iterations_total: u64,
    pub iterations_max: u32,
    pub converged: u64,
    pub stability_failures: u64,
    pub max_nash_residual: f64,
    /// Games whose gradient step was infeasible (ring fallback or escape).
    pub constrained: u64,
    /// Games in which no candidate was feasible.
    pub escapes: u64,
}

impl GameTotals {
    /// Mean Algorithm 1 iterations per game.
    pub fn iterations_mean(&self) -> f64 {
        if self.games == 0 {
            0.0
        } else {
            self.iterations_total as f64 / self.games as f64
        }
    }

    fn add(&mut self, g: &GameDiagnostics) {
        self.games += 1;
        self.iterations_total += g.iterations as u64;
        self.iterations_max = self.iterations_max.max(g.iterations);
        self.converged += g.converged as u64;
        self.stability_failures += (!g.stable) as u64;
        self.max_nash_residual = self.max_nash_residual.max(g.nash_residual);
        self.constrained += (g.fallback != Fallback::None) as u64;
        self.escapes += (g.fallback == Fallback::Escape) as u64;
    }
}

/// Contact totals of a run.
#[derive(Clone, Debug, Default)]
pub struct ContactTotals {
    /// Sum over steps of the robot-robot pairs in contact in that step.
    pub robot_robot_pair_steps: u64,
    /// Sum over steps of the robot-obstacle pairs in contact in that step.
    pub robot_obstacle_pair_steps: u64,
    /// Contacts that began.
    pub started: u64,
    /// Of those, between two robots.
    pub started_robot_robot: u64,
    /// Deepest penetration seen, m.
    pub deepest_penetration: f64,
    /// The first contact that began: step, pair, penetration (m), normal speed (m/s).
    pub first: Option<(u64, crate::physics::ContactPairId, f64, f64)>,
}

/// Everything a run's outputs are computed from, folded in frame by frame.
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    /// Frames after the initial one.
    pub frames: u64,
    /// Control steps taken.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_time: f64,
    /// First step at which the goal was reached.
    pub reached_step: Option<u64>,
    pub initial: Metrics,
    pub last: Metrics,
    pub means: MetricMeans,
    /// Smallest robot-obstacle surface distance over every frame, the initial one too, m.
    pub min_nearest_obstacle: f64,
    pub contacts: ContactTotals,
    /// Totals of the games, when the method reports them.
    pub games: Option<GameTotals>,
    /// Largest robot speed seen, m/s.
    pub max_speed_seen: f64,
    /// The standard navigation metrics.
    pub nav: crate::navigation::NavStats,
    /// FNV-1a 64 over the bits of every frame's positions and velocities: equal for
    /// bit-identical trajectories.
    pub trajectory_hash: u64,
    hash: Fnv1a,
}

impl RunStats {
    /// Folds one frame in (frame 0 first).
    pub fn observe(&mut self, run: &RunInfo, f: &Frame) {
        let world = run.world;
        self.nav.observe(world, f);
        if f.step == 0 {
            self.hash = Fnv1a::default();
            self.min_nearest_obstacle = f64::INFINITY;
        }
        self.hash.write_frame(f.positions, f.velocities);
        self.trajectory_hash = self.hash.0;
        let m = &f.metrics;
        self.last = *m;
        self.min_nearest_obstacle = self.min_nearest_obstacle.min(m.nearest_obstacle_min);
        if f.step == 0 {
            self.initial = *m;
            return;
        }
        self.steps = f.step;
        self.sim_time = f.time;
        if m.reached && self.reached_step.is_none() {
            self.reached_step = Some(f.step);
        }
        self.frames += 1;
        let k = self.frames as f64;
        let upd = |mean: &mut f64, x: f64| *mean += (x - *mean) / k;
        let a = &mut self.means;
        upd(&mut a.cohesion, m.cohesion);
        upd(
            &mut a.abs_cohesion_error,
            (m.cohesion - world.game.ideal_distance).abs(),
        );
        upd(&mut a.connectivity, m.connectivity);
        upd(&mut a.nearest_obstacle_mean, m.nearest_obstacle_mean);
        upd(&mut a.nearest_obstacle_min, m.nearest_obstacle_min);
        upd(&mut a.distance_to_goal, m.distance_to_goal);
        upd(&mut a.mean_speed, m.mean_speed);
        let c = f.contacts;
        let t = &mut self.contacts;
        t.robot_robot_pair_steps += c.robot_robot as u64;
        t.robot_obstacle_pair_steps += c.robot_obstacle as u64;
        t.started += c.started as u64;
        t.started_robot_robot += c.started_robot_robot as u64;
        t.deepest_penetration = t.deepest_penetration.max(c.deepest_penetration);
        if t.first.is_none()
            && let Some(e) = c.events.first()
        {
            t.first = Some((f.step, e.pair, e.penetration, e.normal_speed));
        }
        for d in f.decisions {
            if let Some(g) = d.diagnostics::<GameDiagnostics>() {
                self.games.get_or_insert_with(Default::default).add(g);
            }
        }
        for v in f.velocities {
            self.max_speed_seen = self.max_speed_seen.max(v.norm());
        }
    }
}

/// The run summary `gamenav run` prints: an observer around [`RunStats`].
#[derive(Clone, Debug, Default)]
pub struct Summary {
    pub world: String,
    /// "method, noise, instance" of the run.
    pub run: String,
    pub robots: usize,
    /// Wall time, s (from the run's start to its end).
    pub wall_time: f64,
    /// The world's step limit.
    pub max_steps: u64,
    /// The fold of the run's frames.
    pub stats: RunStats,
    /// Set when the run ended early and cleanly: the reason and the exit code to use.
    pub stopped: Option<(String, u8)>,
    started: Option<std::time::Instant>,
}

impl Summary {
    /// Whether the run ran to its step limit without reaching the goal.
    pub fn timeout(&self) -> bool {
        self.stats.reached_step.is_none()
            && self.stats.steps >= self.max_steps
            && self.stopped.is_none()
    }
}

impl Observer for Summary {
    fn on_start(&mut self, run: &RunInfo) -> anyhow::Result<()> {
        self.started = Some(std::time::Instant::now());
        self.world = run.world.name.clone();
        self.robots = run.world.robot_count();
        self.max_steps = run.max_steps;
        self.run = format!(
            "method {}, sensor noise {}, {}",
            run.controller,
            run.noise,
            run.world
                .instance
                .map_or("the world file as written".to_owned(), |k| format!(
                    "instance {k}"
                ))
        );
        Ok(())
    }

    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        self.stats.observe(run, f);
        Ok(Flow::Continue)
    }

    fn on_finish(&mut self, _run: &RunInfo, end: &RunEnd) -> anyhow::Result<()> {
        self.wall_time = self.started.map_or(0.0, |t| t.elapsed().as_secs_f64());
        let reason = match end {
            RunEnd::Interrupted => Some(format!(
                "interrupted by a signal after step {}",
                self.stats.steps
            )),
            RunEnd::Stopped(s) => Some(s.reason.clone()),
            _ => None,
        };
        self.stopped = reason.map(|r| (r, end.exit_code()));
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
            self.stats.steps,
            self.stats.sim_time,
            self.wall_time,
            if self.wall_time > 0.0 {
                self.stats.sim_time / self.wall_time
            } else {
                0.0
            }
        )?;
        if let Some((reason, _)) = &self.stopped {
            writeln!(f, "stopped          {reason}")?;
        }
        match self.stats.reached_step {
            Some(s) => writeln!(f, "goal             reached at step {s}")?,
            None if self.timeout() => writeln!(f, "goal             not reached (timeout)")?,
            None => writeln!(f, "goal             not reached")?,
        }
        let nav = &self.stats.nav;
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
        let st = &self.stats;
        let m = &st.last;
        let a = &st.means;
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
            m.mean_speed, a.mean_speed, st.max_speed_seen
        )?;
        let c = &st.contacts;
        writeln!(
            f,
            "contacts         robot-robot {} pair-steps, robot-obstacle {} pair-steps, {} started, deepest penetration {:.4} m",
            c.robot_robot_pair_steps, c.robot_obstacle_pair_steps, c.started, c.deepest_penetration
        )?;
        if let Some((step, pair, depth, speed)) = &c.first {
            writeln!(
                f,
                "first contact    step {step}: {}, penetration {depth:.4} m, normal speed {speed:.3} m/s",
                crate::physics::describe_pair(*pair)
            )?;
        }
        // Only what the method reports: ORCA plays no game.
        if let Some(g) = &st.games {
            writeln!(
                f,
                "games            {} played, iterations mean {:.2} max {}, converged {:.1}%, max Nash residual {:.3}",
                g.games,
                g.iterations_mean(),
                g.iterations_max,
                if g.games > 0 {
                    100.0 * g.converged as f64 / g.games as f64
                } else {
                    0.0
                },
                g.max_nash_residual
            )?;
            writeln!(
                f,
                "                 stability condition failed in {} games; gradient step infeasible in {} ({} without any feasible strategy)",
                g.stability_failures, g.constrained, g.escapes
            )?;
        }
        write!(f, "trajectory hash  {:016x}", st.trajectory_hash)
    }
}
