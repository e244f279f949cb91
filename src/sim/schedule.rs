//! Where the parts of a step run. The step (`step.rs`) is the same for every schedule; a
//! schedule only decides which thread runs the games, the sensing graph's rows, the physics
//! and the showing of a frame, and never changes a frame (the bit-identity tests are this
//! module's contract, run for every schedule).
//!
//! - [`Schedule::Serial`]: one thread, in order.
//! - [`Schedule::Pool`]: rayon's threads share the games and the sensing rows; with
//!   `physics_beside`, frame t is measured and shown while step t's physics runs.
//! - [`Schedule::Helper`]: one spinning helper thread (see `crew.rs`) shares the games and
//!   rows; with `show_behind`, frame t is measured and shown on the helper while step t's
//!   physics and step t + 1's games run, so a slow frame (a connectivity solve) does not
//!   hold up the step.
//!
//! With the deferred showings an observer's stop or error is seen one step later: the
//! simulation has then computed a step whose frame nobody sees. The frames seen are the
//! same.

use std::ops::Range;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use super::crew::Crew;
use super::{Flow, Frame, Observer, RunEnd, RunInfo};
use crate::controller::Decision;
use crate::geom::Vec2;
use crate::metrics::Meter;
use crate::metrics::estimation::{self, EstimateError};
use crate::physics::{ContactReport, Physics, QuarantineError};
use crate::sensing::{self, NeighbourRows, Split};

/// How a run shares its work between threads. Every schedule gives the same frames, bit
/// for bit; only the time differs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Schedule {
    /// Chosen from the team size and the threads available (the thresholds below).
    #[default]
    Auto,
    /// One thread, in order: the reference.
    Serial,
    /// rayon's threads share the games and the sensing rows; with `physics_beside`, each
    /// frame is measured and shown beside the next step's physics.
    Pool {
        /// Show each frame while the physics runs.
        physics_beside: bool,
    },
    /// A spinning helper thread shares the games and the sensing rows; with
    /// `show_behind`, each frame is measured and shown on the helper behind the loop.
    Helper {
        /// Show each frame on the helper while the loop goes on.
        show_behind: bool,
    },
}

impl Schedule {
    /// Every schedule that [`Schedule::Auto`] can choose, forced (for tests).
    pub const ALL: [Schedule; 5] = [
        Schedule::Serial,
        Schedule::Pool {
            physics_beside: false,
        },
        Schedule::Pool {
            physics_beside: true,
        },
        Schedule::Helper { show_behind: false },
        Schedule::Helper { show_behind: true },
    ];

    /// What a team of `n` robots runs on.
    pub(super) fn plan(self, n: usize) -> Plan {
        match self {
            Schedule::Serial => Plan::Serial,
            Schedule::Pool { physics_beside } => Plan::Pool {
                beside: physics_beside,
                forced: true,
            },
            Schedule::Helper { show_behind } => Plan::Helper {
                behind: show_behind,
            },
            Schedule::Auto => {
                let threads = rayon::current_num_threads();
                let helper = n >= HELPER_FROM
                    && (n < HELPER_UNTIL || threads <= 2)
                    && rayon::current_thread_index().is_none()
                    && threads >= 2
                    && std::thread::available_parallelism().is_ok_and(|c| c.get() >= 2);
                if helper {
                    Plan::Helper { behind: true }
                } else if n >= PARALLEL_GAMES_FROM {
                    Plan::Pool {
                        beside: n >= PHYSICS_BESIDE_FROM,
                        forced: false,
                    }
                } else {
                    Plan::Serial
                }
            }
        }
    }
}

/// Team size from which [`Schedule::Auto`] shares a run with a spinning helper thread. Only
/// for a run started outside rayon's pool (not one of `eval`'s parallel jobs), with rayon
/// allowed two threads or more (`RAYON_NUM_THREADS=1` turns it off) on two cores or more;
/// with more than two threads, only up to [`HELPER_UNTIL`]. Measured in PERFORMANCE.md.
pub(crate) const HELPER_FROM: usize = 50;

/// Team size from which [`Schedule::Auto`] uses rayon's pool instead of the helper when
/// rayon has more than two threads (there a hand-off's cost no longer matters).
pub(crate) const HELPER_UNTIL: usize = 2048;

/// Team size from which [`Schedule::Auto`] solves a step's games on rayon's pool.
pub(crate) const PARALLEL_GAMES_FROM: usize = 200;

/// Team size from which [`Schedule::Auto`] runs the physics beside the frame's showing.
pub(crate) const PHYSICS_BESIDE_FROM: usize = 400;

/// Team size from which the pool builds the sensing graph's rows in parallel.
pub(crate) const PARALLEL_NEIGHBOURS_FROM: usize = 2048;

/// A schedule resolved for a team.
pub(super) enum Plan {
    Serial,
    Pool { beside: bool, forced: bool },
    Helper { behind: bool },
}

/// A frame to be measured and shown, with what it is shown from.
pub(super) struct Packet {
    pub step: u64,
    pub time: f64,
    pub goal: Vec2,
    pub goal_final: bool,
    pub positions: std::sync::Arc<Vec<Vec2>>,
    pub velocities: std::sync::Arc<Vec<Vec2>>,
    pub headings: std::sync::Arc<Vec<f64>>,
    pub wheels: std::sync::Arc<Vec<[f64; 2]>>,
    pub neighbours: std::sync::Arc<sensing::Neighbours>,
    /// The sensing graph the decisions were made on (the previous frame's).
    pub sensed: std::sync::Arc<sensing::Neighbours>,
    /// The robots' LiDAR scans at this frame (empty without a LiDAR).
    pub scans: std::sync::Arc<Vec<crate::sight::Scan>>,
    pub decisions: Vec<Decision>,
    pub contacts: ContactReport,
}

/// Measures frames and shows them to the observers, in order; keeps how an observer ended
/// the run, and the last frame measured (what [`super::Simulation::frame`] lends).
pub(super) struct Shower<'o> {
    meter: Meter,
    observers: Vec<super::Watcher<'o>>,
    /// The run's own metrics, and their values at the last frame.
    metrics: Vec<Box<dyn super::Metric>>,
    extra: Vec<(String, f64)>,
    /// An observer's stop or failure, not yet reported to the loop.
    end: Option<RunEnd>,
    /// Whether an observer ended the run (no frame is shown after that).
    ended: bool,
    /// The step of the last frame shown.
    last_step: u64,
    /// The last frame measured, with its metrics and estimation errors.
    last: Option<Packet>,
    last_metrics: crate::metrics::Metrics,
    last_iterations: u32,
    estimates: Vec<EstimateError>,
}

impl<'o> Shower<'o> {
    pub fn new(
        observers: Vec<super::Watcher<'o>>,
        metrics: Vec<Box<dyn super::Metric>>,
        names: &[String],
    ) -> Self {
        Self {
            meter: Meter::new(),
            observers,
            metrics,
            extra: names.iter().map(|n| (n.clone(), f64::NAN)).collect(),
            end: None,
            ended: false,
            last_step: 0,
            last: None,
            last_metrics: Default::default(),
            last_iterations: 0,
            estimates: Vec::new(),
        }
    }

    /// The observers, in order.
    pub fn observers(&mut self) -> impl Iterator<Item = &mut dyn Observer> {
        self.observers.iter_mut().map(|w| w.get())
    }

    /// An observer's stop or failure at the last showing, taken.
    pub fn take_end(&mut self) -> Option<RunEnd> {
        self.end.take()
    }

    /// The step of the last frame the observers saw.
    pub fn last_step(&self) -> u64 {
        self.last_step
    }

    pub fn last_metrics(&self) -> crate::metrics::Metrics {
        self.last_metrics
    }

    pub fn last_contacts(&self) -> &ContactReport {
        static NONE: std::sync::OnceLock<ContactReport> = std::sync::OnceLock::new();
        match &self.last {
            Some(p) => &p.contacts,
            None => NONE.get_or_init(ContactReport::default),
        }
    }

    /// The last frame measured.
    pub fn last_frame(&self) -> Frame<'_> {
        let p = self
            .last
            .as_ref()
            .expect("a simulation has shown its initial frame");
        frame_of(
            p,
            self.last_metrics,
            self.last_iterations,
            &self.estimates,
            &self.extra,
        )
    }

    /// Measures `p` and shows it to every observer, unless an observer has ended the run;
    /// keeps it as the last frame.
    pub fn show(&mut self, info: &RunInfo, p: Packet) {
        let w = info.world;
        self.last_metrics = self.meter.measure(
            &p.positions,
            &p.neighbours,
            &p.velocities,
            w.team.radius,
            &w.obstacles,
            p.goal,
            w.goal.per_robot(),
            p.goal_final,
            w.reach_threshold,
        );
        self.last_iterations = self.meter.last_eigensolver_iterations();
        estimation::estimate_errors(&p.decisions, &p.sensed, &p.positions, &mut self.estimates);
        // The frame before is freed here (its decisions too), where it is shown.
        self.last = Some(p);
        if !self.metrics.is_empty() {
            let mut metrics = std::mem::take(&mut self.metrics);
            let mut extra = std::mem::take(&mut self.extra);
            {
                let p = self.last.as_ref().expect("just kept");
                let frame = frame_of(
                    p,
                    self.last_metrics,
                    self.last_iterations,
                    &self.estimates,
                    &[],
                );
                for (m, slot) in metrics.iter_mut().zip(&mut extra) {
                    slot.1 = m.measure(info, &frame);
                }
            }
            self.metrics = metrics;
            self.extra = extra;
        }
        if self.ended {
            return;
        }
        let p = self.last.as_ref().expect("just kept");
        self.last_step = p.step;
        let (step, time) = (p.step, p.time);
        let frame = frame_of(
            p,
            self.last_metrics,
            self.last_iterations,
            &self.estimates,
            &self.extra,
        );
        let mut end = self.end.take();
        let mut ended = false;
        for w in self.observers.iter_mut() {
            match w.get().on_frame(info, &frame) {
                Ok(Flow::Continue) => {}
                Ok(Flow::Stop(stop)) => {
                    if end.is_none() && !ended {
                        end = Some(RunEnd::Stopped(stop));
                    }
                    ended = true;
                }
                Err(e) => {
                    // A failure outranks a stop at the same frame; later observers do not
                    // see the frame.
                    end = Some(RunEnd::ObserverFailed(
                        e.context(format!("at step {step} ({time:.1} s)")),
                    ));
                    ended = true;
                    break;
                }
            }
        }
        self.end = end;
        self.ended |= ended;
    }
}

/// The frame `p` with its measurements.
fn frame_of<'s>(
    p: &'s Packet,
    metrics: crate::metrics::Metrics,
    iterations: u32,
    estimates: &'s [EstimateError],
    extra: &'s [(String, f64)],
) -> Frame<'s> {
    Frame {
        step: p.step,
        time: p.time,
        positions: &p.positions,
        velocities: &p.velocities,
        headings: &p.headings,
        wheels: &p.wheels,
        decisions: &p.decisions,
        goal: p.goal,
        metrics,
        contacts: &p.contacts,
        eigensolver_iterations: iterations,
        neighbours: &p.neighbours,
        sensed: &p.sensed,
        scans: &p.scans,
        estimates,
        extra,
    }
}

/// Where the parts of a step run: the games and the physics (and the sensing graph's rows,
/// through [`Split`]).
pub(super) trait Place: Split {
    /// `decide(i)` for every robot, in robot order.
    fn map_robots(
        &mut self,
        n: usize,
        decide: &(dyn Fn(usize) -> Decision + Sync),
    ) -> Vec<Decision>;

    /// The control period's physics steps (and, deferred schedules, the frame before).
    fn physics(&mut self, physics: &mut Physics) -> Result<ContactReport, QuarantineError>;
}

/// A schedule at work on a run: the parts of the step it places, and when each frame is
/// shown.
pub(super) trait Run: Place {
    /// Measures and shows `frame` (now or later); an observer's end of the run, once seen.
    fn show(&mut self, frame: Packet) -> Option<RunEnd>;

    /// Shows what is still to be shown and settles the run's end: an observer's end
    /// outranks the loop's `end`.
    fn finish(&mut self, end: Option<RunEnd>) -> Option<RunEnd>;
}

/// The games of one step shared on rayon's pool from the thresholds (`Schedule::Auto`) or
/// always (a forced pool); the sensing rows likewise.
fn pool_robots(
    n: usize,
    forced: bool,
    decide: &(dyn Fn(usize) -> Decision + Sync),
) -> Vec<Decision> {
    if n < PARALLEL_GAMES_FROM && !forced {
        return (0..n).map(decide).collect();
    }
    // The games of a step are independent given the snapshot, and each robot's draws
    // depend only on (step, robot): the same result for any number of threads.
    use rayon::prelude::*;
    (0..n).into_par_iter().map(decide).collect()
}

fn pool_rows(
    n: usize,
    forced: bool,
    rows: &(dyn Fn(Range<usize>) -> NeighbourRows + Sync),
) -> Vec<NeighbourRows> {
    if n < PARALLEL_NEIGHBOURS_FROM && !forced {
        return sensing::InOrder.rows(n, rows);
    }
    use rayon::prelude::*;
    let floor = if forced { 16 } else { 256 };
    let chunk = n.div_ceil(rayon::current_num_threads() * 4).max(floor);
    (0..n.div_ceil(chunk))
        .into_par_iter()
        .map(|c| rows(c * chunk..((c + 1) * chunk).min(n)))
        .collect()
}

/// One step taken on its own ([`super::Simulation::step`]): serial, or the games and rows
/// on rayon's pool (as [`Schedule::Pool`] without the physics beside), the frame shown
/// after it.
pub(super) struct Now {
    parallel: bool,
    forced: bool,
}

impl Now {
    pub fn new(schedule: Schedule, n: usize) -> Self {
        let (parallel, forced) = match schedule.plan(n) {
            Plan::Serial => (false, false),
            Plan::Pool { forced, .. } => (true, forced),
            // Between steps the caller's code runs: no spinning helper, the pool instead.
            Plan::Helper { .. } => (true, false),
        };
        Self { parallel, forced }
    }
}

impl Split for Now {
    fn rows(
        &mut self,
        n: usize,
        rows: &(dyn Fn(Range<usize>) -> NeighbourRows + Sync),
    ) -> Vec<NeighbourRows> {
        if self.parallel {
            pool_rows(n, self.forced, rows)
        } else {
            sensing::InOrder.rows(n, rows)
        }
    }
}

impl Place for Now {
    fn map_robots(
        &mut self,
        n: usize,
        decide: &(dyn Fn(usize) -> Decision + Sync),
    ) -> Vec<Decision> {
        if self.parallel {
            pool_robots(n, self.forced, decide)
        } else {
            (0..n).map(decide).collect()
        }
    }

    fn physics(&mut self, physics: &mut Physics) -> Result<ContactReport, QuarantineError> {
        physics.step_control()
    }
}

/// [`Schedule::Serial`].
pub(super) struct Serial<'r, 's, 'o> {
    shower: &'s mut Shower<'o>,
    info: &'r RunInfo<'r>,
}

impl<'r, 's, 'o> Serial<'r, 's, 'o> {
    pub fn new(shower: &'s mut Shower<'o>, info: &'r RunInfo<'r>) -> Self {
        Self { shower, info }
    }
}

impl Split for Serial<'_, '_, '_> {
    fn rows(
        &mut self,
        n: usize,
        rows: &(dyn Fn(Range<usize>) -> NeighbourRows + Sync),
    ) -> Vec<NeighbourRows> {
        sensing::InOrder.rows(n, rows)
    }
}

impl Place for Serial<'_, '_, '_> {
    fn map_robots(
        &mut self,
        n: usize,
        decide: &(dyn Fn(usize) -> Decision + Sync),
    ) -> Vec<Decision> {
        (0..n).map(decide).collect()
    }

    fn physics(&mut self, physics: &mut Physics) -> Result<ContactReport, QuarantineError> {
        physics.step_control()
    }
}

impl Run for Serial<'_, '_, '_> {
    fn show(&mut self, frame: Packet) -> Option<RunEnd> {
        self.shower.show(self.info, frame);
        self.shower.end.take()
    }

    fn finish(&mut self, end: Option<RunEnd>) -> Option<RunEnd> {
        self.shower.end.take().or(end)
    }
}

/// [`Schedule::Pool`].
pub(super) struct Pool<'r, 's, 'o> {
    shower: &'s mut Shower<'o>,
    info: &'r RunInfo<'r>,
    beside: bool,
    /// Parallel whatever the team size (a forced schedule), not from the thresholds.
    forced: bool,
    /// The frame to be shown beside the next physics.
    pending: Option<Packet>,
}

impl<'r, 's, 'o> Pool<'r, 's, 'o> {
    pub fn new(
        shower: &'s mut Shower<'o>,
        info: &'r RunInfo<'r>,
        beside: bool,
        forced: bool,
    ) -> Self {
        Self {
            shower,
            info,
            beside,
            forced,
            pending: None,
        }
    }
}

impl Split for Pool<'_, '_, '_> {
    fn rows(
        &mut self,
        n: usize,
        rows: &(dyn Fn(Range<usize>) -> NeighbourRows + Sync),
    ) -> Vec<NeighbourRows> {
        pool_rows(n, self.forced, rows)
    }
}

impl Place for Pool<'_, '_, '_> {
    fn map_robots(
        &mut self,
        n: usize,
        decide: &(dyn Fn(usize) -> Decision + Sync),
    ) -> Vec<Decision> {
        pool_robots(n, self.forced, decide)
    }

    fn physics(&mut self, physics: &mut Physics) -> Result<ContactReport, QuarantineError> {
        let Some(frame) = self.pending.take() else {
            return physics.step_control();
        };
        let (shower, info) = (&mut *self.shower, self.info);
        let (_, stepped) = rayon::join(move || shower.show(info, frame), || physics.step_control());
        stepped
    }
}

impl Run for Pool<'_, '_, '_> {
    fn show(&mut self, frame: Packet) -> Option<RunEnd> {
        if self.beside {
            self.pending = Some(frame);
        } else {
            self.shower.show(self.info, frame);
        }
        self.shower.end.take()
    }

    fn finish(&mut self, end: Option<RunEnd>) -> Option<RunEnd> {
        if let Some(frame) = self.pending.take() {
            self.shower.show(self.info, frame);
        }
        self.shower.end.take().or(end)
    }
}

/// The shower behind its lock, and whether an observer ended the run (readable without
/// the lock, which a frame being shown holds).
struct Shared<'s, 'o> {
    shower: Mutex<&'s mut Shower<'o>>,
    ended: AtomicBool,
}

impl Shared<'_, '_> {
    fn show(&self, info: &RunInfo, frame: Packet) {
        let mut s = self.shower.lock().unwrap_or_else(|e| e.into_inner());
        s.show(info, frame);
        if s.ended {
            self.ended.store(true, Ordering::Release);
        }
    }

    fn take_end(&self) -> Option<RunEnd> {
        self.shower
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .end
            .take()
    }
}

/// [`Schedule::Helper`].
pub(super) struct Helper<'r, 's, 'o> {
    crew: Crew,
    /// On the heap, so that a background job's reference to it stays valid while the
    /// schedule moves; `Drop` waits for the job before it is freed.
    shared: Box<Shared<'s, 'o>>,
    info: &'r RunInfo<'r>,
    behind: bool,
    /// The frame to be shown on the helper from the next physics on.
    pending: Option<Packet>,
}

impl<'r, 's, 'o> Helper<'r, 's, 'o> {
    /// The schedule with its helper thread, or the shower back if no thread can be started.
    #[allow(clippy::result_large_err)]
    pub fn new(
        shower: &'s mut Shower<'o>,
        info: &'r RunInfo<'r>,
        behind: bool,
    ) -> Result<Self, (&'s mut Shower<'o>, std::io::Error)> {
        let crew = match Crew::new() {
            Ok(c) => c,
            Err(e) => return Err((shower, e)),
        };
        // The metrics' own parallel parts would take a third thread: one thing at a time.
        shower.meter.set_parallel(false);
        Ok(Self {
            crew,
            shared: Box::new(Shared {
                shower: Mutex::new(shower),
                ended: AtomicBool::new(false),
            }),
            info,
            behind,
            pending: None,
        })
    }
}

impl Drop for Helper<'_, '_, '_> {
    fn drop(&mut self) {
        // The background job borrows `shared`: done before it is freed, also when
        // unwinding.
        self.crew.settle();
        // The metrics may use rayon's threads again (a later step of the simulation).
        self.shared
            .shower
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .meter
            .set_parallel(true);
    }
}

impl Split for Helper<'_, '_, '_> {
    fn rows(
        &mut self,
        n: usize,
        rows: &(dyn Fn(Range<usize>) -> NeighbourRows + Sync),
    ) -> Vec<NeighbourRows> {
        self.crew.map_chunks(n, n.div_ceil(8).max(16), rows)
    }
}

impl Place for Helper<'_, '_, '_> {
    fn map_robots(
        &mut self,
        n: usize,
        decide: &(dyn Fn(usize) -> Decision + Sync),
    ) -> Vec<Decision> {
        let chunk = (n / 32).clamp(4, 64);
        self.crew
            .map_chunks(n, chunk, |r| r.map(decide).collect::<Vec<_>>())
            .into_iter()
            .flatten()
            .collect()
    }

    fn physics(&mut self, physics: &mut Physics) -> Result<ContactReport, QuarantineError> {
        if let Some(frame) = self.pending.take() {
            let shared: &Shared = &self.shared;
            let info = self.info;
            // SAFETY: the job borrows `shared` and `info`, which outlive the crew's wait:
            // `finish` and `Drop` wait before either goes.
            unsafe { self.crew.spawn(move || shared.show(info, frame)) };
        }
        physics.step_control()
    }
}

impl Run for Helper<'_, '_, '_> {
    fn show(&mut self, frame: Packet) -> Option<RunEnd> {
        if self.behind {
            if self.shared.ended.load(Ordering::Acquire) {
                self.crew.wait();
                return self.shared.take_end();
            }
            self.pending = Some(frame);
            None
        } else {
            self.shared.show(self.info, frame);
            self.shared.take_end()
        }
    }

    fn finish(&mut self, end: Option<RunEnd>) -> Option<RunEnd> {
        self.crew.wait();
        if let Some(frame) = self.pending.take() {
            self.shared.show(self.info, frame);
        }
        let mut s = self.shared.shower.lock().unwrap_or_else(|e| e.into_inner());
        s.end.take().or(end)
    }
}
