//! gamenav: a physics-backed testbed for decentralized, communication-free multi-robot
//! navigation through distributed games (Reily, Mott, Zhang).
//!
//! The step reads straight through:
//! world file --[`world::load`]--> [`world::World`] --[`sim::Simulation::new`]--> run;
//! each control step: [`sensing`] -> [`controller`] -> [`physics`] -> [`metrics`] ->
//! observers ([`record::Recorder`], [`summary::Summary`]).

mod amg;
pub mod bench;
pub mod controller;
pub mod crew;
pub mod eval;
pub mod geom;
pub mod metrics;
pub mod navigation;
pub mod physics;
pub mod record;
pub mod sensing;
pub mod sim;
pub mod summary;
pub mod world;

use std::path::Path;
use std::time::Instant;

use sim::{Observer, Simulation};
use summary::Summary;
use world::World;

/// Runs `world` for up to `max_steps` control steps (its own limit when `None`), recording
/// to `recording` when given (written to a temporary file and renamed into place at the end;
/// removed on failure). Returns the run's summary.
pub fn run_world(
    world: World,
    max_steps: Option<u64>,
    recording: Option<&Path>,
    extra: &mut [&mut dyn Observer],
) -> anyhow::Result<Summary> {
    let method = world.method;
    run_method(world, method, 0.0, max_steps, recording, extra)
}

/// Like [`run_world`], with `method` instead of the world's own and sensor noise `noise`
/// (standard deviation as a fraction of the sensed distance); a recording gets the team
/// size's default layers.
pub fn run_method(
    world: World,
    method: controller::Method,
    noise: f64,
    max_steps: Option<u64>,
    recording: Option<&Path>,
    extra: &mut [&mut dyn Observer],
) -> anyhow::Result<Summary> {
    let options = record::RecordOptions::for_team(world.robot_count());
    run_recorded(
        world,
        method,
        noise,
        max_steps,
        recording.map(|p| (p, options)),
        extra,
    )
}

/// Like [`run_method`], recording to a path with the given options.
pub fn run_recorded(
    world: World,
    method: controller::Method,
    noise: f64,
    max_steps: Option<u64>,
    recording: Option<(&Path, record::RecordOptions)>,
    extra: &mut [&mut dyn Observer],
) -> anyhow::Result<Summary> {
    let steps = max_steps.unwrap_or(world.max_steps);
    let mut recorder = match recording {
        Some((path, options)) => Some(record::Recorder::create(path, &world, &options)?),
        None => None,
    };
    let mut summary = Summary::default();
    let start = Instant::now();
    let mut sim = Simulation::with(world, method, noise);
    let result = {
        let mut observers: Vec<&mut dyn Observer> = Vec::with_capacity(extra.len() + 2);
        observers.push(&mut summary);
        if let Some(r) = recorder.as_mut() {
            observers.push(r);
        }
        for e in extra.iter_mut() {
            observers.push(&mut **e);
        }
        sim.run(steps, &mut observers)
    };
    summary.wall_time = start.elapsed().as_secs_f64();
    summary.run = format!(
        "method {}, sensor noise {}, {}",
        method,
        noise,
        sim.world()
            .instance
            .map_or("the world file as written".to_owned(), |k| format!(
                "instance {k}"
            ))
    );
    // A clean stop (Ctrl-C, --strict) keeps the recording and the summary so far.
    let result = match result {
        Err(e) if e.downcast_ref::<sim::StopRun>().is_some() => {
            let stop = e.downcast::<sim::StopRun>().expect("checked");
            summary.stopped = Some((stop.reason, stop.exit_code));
            Ok(())
        }
        other => other,
    };
    match (result, recorder) {
        (Ok(()), Some(r)) => {
            r.finish()?;
        }
        (Err(e), Some(r)) => {
            r.abandon();
            return Err(e);
        }
        (Err(e), None) => return Err(e),
        (Ok(()), None) => {}
    }
    Ok(summary)
}
