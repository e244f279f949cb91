//! The recording's sinks and files: opening them, the temporary path, finishing (renamed
//! into place) or abandoning (removed).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::batch::Pending;
use super::internals::Internals;
use super::{RecordOptions, Recorder, blueprint, live, robot_color};
use crate::world::World;

impl Recorder {
    /// Opens the temporary file beside `dest` (and the live sink of `options`, if any) and
    /// logs the static parts of `world`.
    pub fn create(dest: &Path, world: &World, options: &RecordOptions) -> anyhow::Result<Self> {
        Self::open(Some(dest), world, options)
    }

    /// A recorder that streams to the live sink of `options` alone, writing no file.
    pub fn live_only(world: &World, options: &RecordOptions) -> anyhow::Result<Self> {
        anyhow::ensure!(
            options.live.is_some(),
            "a live-only recorder needs a live sink"
        );
        Self::open(None, world, options)
    }

    fn open(dest: Option<&Path>, world: &World, options: &RecordOptions) -> anyhow::Result<Self> {
        let trail_len = options.trail;
        let tmp = dest.map(crate::files::temp_beside).unwrap_or_default();
        let builder = rerun::RecordingStreamBuilder::new("gamenav").with_blueprint(blueprint());
        let (rec, stdout_closed) = match &options.live {
            None => (
                builder
                    .save(&tmp)
                    .with_context(|| format!("cannot write recording {}", tmp.display()))?,
                None,
            ),
            Some(live) => {
                // One stream, both sinks: the blueprint and everything after it reach the
                // live view as they reach the file.
                // The live sink first: a Viewer that cannot be started stops the run before
                // any file is made.
                let mut sinks: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
                let mut stdout_closed = None;
                let url = match live {
                    live::Live::Connect(url) => Some(url.clone()),
                    live::Live::Spawn => Some(live::spawn_viewer()?),
                    live::Live::Stdout => {
                        let (sink, closed) = super::stdout::StdoutSink::new()
                            .context("cannot stream the recording to the standard output")?;
                        sinks.push(Box::new(sink));
                        stdout_closed = Some(closed);
                        None
                    }
                };
                if let Some(url) = url
                    && let Some(s) = live::LiveSink::connect(&url)?
                {
                    sinks.push(Box::new(s));
                }
                if dest.is_some() {
                    sinks.insert(
                        0,
                        Box::new(rerun::sink::FileSink::new(&tmp).with_context(|| {
                            format!("cannot write recording {}", tmp.display())
                        })?),
                    );
                }
                let rec = builder.buffered()?;
                rec.set_sinks(sinks);
                (rec, stdout_closed)
            }
        };
        // The recording's clocks are `step` and `sim_time`; the wall clock of each log call
        // (`log_time`) would add 8 bytes to every row and say nothing about the run.
        rec.set_log_time_enabled(false);
        let n = world.robot_count();
        let r = Self {
            rec,
            tmp,
            dest: dest.map(Path::to_owned).unwrap_or_default(),
            file: dest.is_some(),
            live: options.live.is_some(),
            last_sent: std::time::Instant::now(),
            trail: VecDeque::with_capacity(trail_len + 1),
            trail_len,
            colors: (0..n).map(robot_color).collect(),
            radius: world.team.radius as f32,
            has_obstacles: !world.obstacles.is_empty(),
            history: Vec::new(),
            internals: options.internals.then(Internals::default),
            contacts_shown: false,
            lidar: options.lidar && world.sensor.lidar.is_some(),
            constants: (world.game.ideal_distance, world.reach_threshold),
            pending: Pending::default(),
            reported: Vec::new(),
            done: false,
            stdout_closed,
        };
        // The static parts are written before the run starts (also a first check that the
        // file can be written), not encoded by Rerun's threads while the run's own threads
        // are busy.
        if let Err(e) = r
            .log_static(world, options.spec.as_ref())
            .and_then(|()| r.flush())
        {
            let mut r = r;
            r.abandon();
            return Err(e);
        }
        Ok(r)
    }

    /// Logs the robots' full paths at the last frame, flushes the recording and renames it
    /// into place (on failure, removes it).
    pub fn finish(&mut self) -> anyhow::Result<PathBuf> {
        if let Err(e) = self.finish_inner() {
            self.abandon();
            return Err(e);
        }
        self.done = true;
        // Dropping the stream writes the file's end.
        drop(std::mem::replace(
            &mut self.rec,
            rerun::RecordingStream::disabled(),
        ));
        if !self.file {
            return Ok(self.dest.clone());
        }
        std::fs::rename(&self.tmp, &self.dest).with_context(|| {
            format!(
                "cannot move recording {} to {}",
                self.tmp.display(),
                self.dest.display()
            )
        })?;
        Ok(self.dest.clone())
    }

    /// The full paths and the final flush.
    fn finish_inner(&mut self) -> anyhow::Result<()> {
        let Some((step, time)) = self.pending.now else {
            return self.flush();
        };
        self.rec.set_time_sequence("step", step as i64);
        self.rec.set_duration_secs("sim_time", time);
        // The reference lines end at the last frame.
        self.constants();
        self.pending.send(&self.rec)?;
        if self.history.len() > 1 {
            let n = self.colors.len();
            self.rec.log(
                "world/paths",
                &rerun::LineStrips2D::new(
                    (0..n).map(|i| self.history.iter().map(|ps| ps[i]).collect::<Vec<_>>()),
                )
                .with_radii([0.015_f32])
                .with_colors(self.colors.iter().copied()),
            )?;
        }
        self.flush()
    }

    /// Writes out what is buffered; an error means the file could not be written (a full
    /// disk, a file-size limit, a vanished directory).
    pub(super) fn flush(&self) -> anyhow::Result<()> {
        self.rec.flush_blocking().map_err(|e| {
            anyhow::anyhow!(
                "writing the recording {} failed (disk full or file too large?): {e}",
                self.tmp.display()
            )
        })
    }

    /// Drops the recording and deletes its temporary file.
    pub fn abandon(&mut self) {
        if self.done {
            return;
        }
        self.done = true;
        drop(std::mem::replace(
            &mut self.rec,
            rerun::RecordingStream::disabled(),
        ));
        if self.file {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

impl Drop for Recorder {
    /// A recorder neither finished nor abandoned (a run that never started) leaves no file.
    fn drop(&mut self) {
        self.abandon();
    }
}
