//! The batching of rows: the robots' and the metric series' rows of several frames, sent
//! as columns.

use super::Recorder;

/// The per-frame rows of the robots and of the metric series, kept for up to
/// [`FLUSH_EVERY`] frames and sent as columns (a chunk per entity): far less work per frame
/// than a log call per entity and frame, for the recorder and for Rerun's batcher.
///
/// [`FLUSH_EVERY`]: super::FLUSH_EVERY
#[derive(Default)]
pub(super) struct Pending {
    /// The current (last begun) frame's step and simulated time.
    pub(super) now: Option<(u64, f64)>,
    /// Each frame's step and simulated time, for the robots' rows.
    steps: Vec<i64>,
    times: Vec<f64>,
    /// Robots per frame.
    counts: Vec<usize>,
    /// Every frame's positions and velocity arrows, one after another.
    pub(super) positions: Vec<[f32; 2]>,
    arrows: Vec<[f32; 2]>,
    /// The scalar series (entity path, rows), in the order first met.
    series: Vec<(String, Series)>,
}

/// One scalar series' rows: (step, simulated time, value).
#[derive(Default)]
struct Series {
    steps: Vec<i64>,
    times: Vec<f64>,
    values: Vec<f64>,
}

impl Pending {
    /// Begins the frame at `step` and simulated `time`.
    pub(super) fn frame(&mut self, step: u64, time: f64) {
        self.now = Some((step, time));
    }

    /// The robots' rows of the current frame: positions and velocity arrows.
    pub(super) fn robots(
        &mut self,
        positions: &[[f32; 2]],
        arrows: impl Iterator<Item = [f32; 2]>,
    ) {
        let Some((step, time)) = self.now else {
            return;
        };
        self.steps.push(step as i64);
        self.times.push(time);
        self.counts.push(positions.len());
        self.positions.extend_from_slice(positions);
        self.arrows.extend(arrows);
    }

    /// Adds `x` to the series at `path` at the current frame.
    pub(super) fn scalar(&mut self, path: &str, x: f64) {
        let Some((step, time)) = self.now else {
            return;
        };
        let k = match self.series.iter().position(|(p, _)| p == path) {
            Some(k) => k,
            None => {
                self.series.push((path.to_owned(), Series::default()));
                self.series.len() - 1
            }
        };
        let s = &mut self.series[k].1;
        s.steps.push(step as i64);
        s.times.push(time);
        s.values.push(x);
    }

    /// Sends every row kept as columns, and forgets them.
    pub(super) fn send(&mut self, rec: &rerun::RecordingStream) -> anyhow::Result<()> {
        let clocks = |steps: &[i64], times: &[f64]| {
            [
                rerun::TimeColumn::new_sequence("step", steps.iter().copied()),
                rerun::TimeColumn::new_duration_secs("sim_time", times.iter().copied()),
            ]
        };
        if !self.steps.is_empty() {
            rec.send_columns(
                "world/robots",
                clocks(&self.steps, &self.times),
                rerun::Points2D::update_fields()
                    .with_positions(self.positions.iter().copied())
                    .columns(self.counts.iter().copied())?
                    .chain(
                        rerun::Arrows2D::update_fields()
                            .with_vectors(self.arrows.iter().copied())
                            .columns(self.counts.iter().copied())?,
                    ),
            )?;
        }
        for (path, s) in &mut self.series {
            if !s.steps.is_empty() {
                rec.send_columns(
                    path.as_str(),
                    clocks(&s.steps, &s.times),
                    rerun::Scalars::new(s.values.iter().copied()).columns_of_unit_batches()?,
                )?;
            }
            s.steps.clear();
            s.times.clear();
            s.values.clear();
        }
        self.steps.clear();
        self.times.clear();
        self.counts.clear();
        self.positions.clear();
        self.arrows.clear();
        Ok(())
    }
}

impl Recorder {
    /// The constant reference series at the current frame.
    pub(super) fn constants(&mut self) {
        let (r, t) = self.constants;
        self.scalar("metrics/cohesion/ideal_R", r);
        self.scalar("metrics/distance_to_goal/threshold_T", t);
    }

    /// A metric's value at the current frame (none where it is not finite).
    pub(super) fn scalar(&mut self, path: &str, x: f64) {
        if x.is_finite() {
            self.pending.scalar(path, x);
        }
    }
}
