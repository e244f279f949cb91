//! The per-frame scene: the robots' rows, trails and headings, a moving goal, contacts, the
//! internals, the metric series and the method's reported values; the rows sent in batches.

use anyhow::Context;

use super::scene::log_goal;
use super::{FLUSH_EVERY, LIVE_EVERY, PATH_EVERY, PENDING_POSITIONS_MAX, Recorder, p};
use crate::sim::Frame;
use crate::world::{Goal, World};

impl Recorder {
    pub(super) fn record_frame(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.set_time_sequence("step", f.step as i64);
        rec.set_duration_secs("sim_time", f.time);
        let pos: Vec<[f32; 2]> = f.positions.iter().map(|v| p(*v)).collect();
        // Colours and radii are static (logged once); a frame carries 8 bytes of position
        // and 8 of velocity arrow per robot. Arrows show the next half second of motion.
        self.pending.frame(f.step, f.time);
        self.pending
            .robots(&pos, f.velocities.iter().map(|v| p(*v * 0.5)));
        if f.step.is_multiple_of(PATH_EVERY) {
            self.history.push(pos.clone());
        }
        self.trail.push_back(pos);
        while self.trail.len() > self.trail_len.max(1) {
            self.trail.pop_front();
        }
        if self.trail_len > 0 {
            let strips = (0..f.positions.len())
                .map(|i| self.trail.iter().map(|ps| ps[i]).collect::<Vec<_>>());
            rec.log(
                "world/trails",
                &rerun::LineStrips2D::new(strips)
                    .with_radii([0.03_f32])
                    .with_colors(self.colors.iter().copied()),
            )?;
        }
        if !f.headings.is_empty() {
            // Differential drive: a triangle in each disk points where the robot faces.
            let r = world.team.radius;
            let marks = f.positions.iter().zip(f.headings).map(|(c, theta)| {
                let corner = |angle: f64, length: f64| {
                    p(c + crate::kinematics::heading_vector(theta + angle) * (r * length))
                };
                let tip = corner(0.0, 0.85);
                let spread = 140_f64.to_radians();
                [tip, corner(spread, 0.6), corner(-spread, 0.6), tip]
            });
            rec.log(
                "world/headings",
                &rerun::LineStrips2D::new(marks)
                    .with_radii([(0.12 * r) as f32])
                    .with_draw_order(40.0)
                    .with_colors([rerun::Color::from_rgb(25, 25, 25)]),
            )?;
        }
        if matches!(world.goal, Goal::Moving { .. }) {
            log_goal(rec, f.goal, world.reach_threshold, false)?;
        }
        // Contacts that began in this step, marked where they happened.
        let marks: Vec<[f32; 2]> = f
            .contacts
            .events
            .iter()
            .map(|e| {
                p(crate::physics::contact_point(
                    e.pair,
                    f.positions,
                    &world.obstacles,
                ))
            })
            .collect();
        let labels: Vec<String> = f
            .contacts
            .events
            .iter()
            .map(|e| {
                format!(
                    "{} ({:.0} mm, {:.2} m/s)",
                    crate::physics::describe_pair(e.pair),
                    e.penetration * 1000.0,
                    e.normal_speed
                )
            })
            .collect();
        // Logged only at frames where contacts began, and cleared at the next frame: most
        // frames carry nothing here.
        if !marks.is_empty() {
            rec.log(
                "world/contacts",
                &rerun::Points2D::new(marks)
                    .with_radii([0.12_f32])
                    .with_colors([rerun::Color::from_rgb(255, 140, 0)])
                    .with_labels(labels),
            )?;
            self.contacts_shown = true;
        } else if self.contacts_shown {
            rec.log("world/contacts", &rerun::Clear::flat())?;
            self.contacts_shown = false;
        }
        if self.lidar && !f.scans.is_empty() {
            // Each robot's returns, in its colour: what its LiDAR sees at this frame.
            let (mut points, mut colors) = (Vec::new(), Vec::new());
            for (i, scan) in f.scans.iter().enumerate() {
                for k in 0..scan.ranges.len() {
                    if let Some(q) = scan.point(f.positions[i], k) {
                        points.push(p(q));
                        colors.push(self.colors[i]);
                    }
                }
            }
            rec.log(
                "world/lidar",
                &rerun::Points2D::new(points)
                    .with_radii([0.08_f32])
                    .with_draw_order(35.0)
                    .with_colors(colors),
            )?;
        }
        self.log_internals(world, f)?;
        let m = &f.metrics;
        self.scalar("metrics/cohesion/mean_pairwise_distance", m.cohesion);
        // The reference lines R and T are constant: a point every FLUSH_EVERY frames (and at
        // the last) draws the same line.
        if f.step.is_multiple_of(FLUSH_EVERY) {
            self.constants();
        }
        self.scalar("metrics/connectivity", m.connectivity);
        if self.has_obstacles {
            self.scalar("metrics/nearest_obstacle/mean", m.nearest_obstacle_mean);
            self.scalar("metrics/nearest_obstacle/min", m.nearest_obstacle_min);
        }
        self.scalar("metrics/distance_to_goal/centroid", m.distance_to_goal);
        self.scalar("metrics/reached", if m.reached { 1.0 } else { 0.0 });
        self.scalar("metrics/mean_speed", m.mean_speed);
        for (name, v) in f.extra {
            self.scalar(&format!("metrics/user/{name}"), *v);
        }
        let c = f.contacts;
        self.scalar("metrics/contacts/robot_robot", c.robot_robot as f64);
        self.scalar("metrics/contacts/robot_obstacle", c.robot_obstacle as f64);
        self.scalar("metrics/contacts/started", c.started as f64);
        self.scalar("metrics/penetration/deepest", c.deepest_penetration);
        self.log_reported(f);
        if let Some(e) = f.estimation() {
            self.scalar("metrics/estimation/strategy/mean", e.strategy_mean);
            self.scalar("metrics/estimation/strategy/max", e.strategy_max);
            self.scalar("metrics/estimation/position/mean", e.position_mean);
            self.scalar("metrics/estimation/position/max", e.position_max);
        }
        // The rows kept go out as columns; a write failure (a full disk) surfaces here,
        // within FLUSH_EVERY frames of it, and ends the run with an error; the partial file
        // is removed.
        if f.step > 0 && f.step.is_multiple_of(FLUSH_EVERY) {
            self.pending.send(&self.rec)?;
            self.last_sent = std::time::Instant::now();
            self.flush()
                .with_context(|| format!("at step {}", f.step))?;
        } else if (self.live && self.last_sent.elapsed() >= LIVE_EVERY)
            || self.pending.positions.len() >= PENDING_POSITIONS_MAX
        {
            // A live view gets the rows at least every LIVE_EVERY of wall time (every
            // frame of a run paced to real time; a fast run's in batches, which cost far
            // less); a large team's rows go out sooner, so they never take much memory.
            self.pending.send(&self.rec)?;
            self.last_sent = std::time::Instant::now();
        }
        Ok(())
    }

    /// The mean and max over the robots of each value the method reports (none for a
    /// method that reports nothing), as `metrics/method/<name>/{mean,max}`.
    fn log_reported(&mut self, f: &Frame) {
        // (name, sum, max, count) in the order first met.
        let mut acc: Vec<(&'static str, f64, f64, u32)> = Vec::new();
        for d in f.decisions {
            if let Some(r) = d.report.as_deref() {
                r.values(&mut |name, x| match acc.iter_mut().find(|a| a.0 == name) {
                    Some(a) => {
                        a.1 += x;
                        a.2 = a.2.max(x);
                        a.3 += 1;
                    }
                    None => acc.push((name, x, x, 1)),
                });
            }
        }
        for (name, sum, max, count) in acc {
            let k = match self.reported.iter().position(|r| r.0 == name) {
                Some(k) => k,
                None => {
                    self.reported.push((
                        name,
                        format!("metrics/method/{name}/mean"),
                        format!("metrics/method/{name}/max"),
                    ));
                    self.reported.len() - 1
                }
            };
            let (_, mean_path, max_path) = &self.reported[k];
            for (path, x) in [(mean_path, sum / count as f64), (max_path, max)] {
                if x.is_finite() {
                    self.pending.scalar(path, x);
                }
            }
        }
    }
}
