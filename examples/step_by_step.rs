//! Driving a simulation one control step at a time, as RVO2's `doStep()` or PettingZoo's
//! `step(actions)`: robot 0 is driven from outside (a proportional law towards a point, as
//! an RL policy or a teleoperator would), while the rest of the team plays the world's
//! game; the team's state is printed every 50 steps.
//!
//! ```text
//! cargo run --release --example step_by_step [WORLD.ron] [STEPS]
//! ```

use gamenav::geom::Vec2;
use gamenav::sim::Simulation;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args.next().unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/worlds/obstacle_field.ron").to_owned()
    });
    let steps: u64 = match args.next() {
        Some(s) => s.parse()?,
        None => 300,
    };
    let world = gamenav::world::load(path.as_ref())?;
    let max_speed = world.team.max_speed;
    // Where robot 0 is sent: 3 m to the side of where it starts.
    let target = world.team.start[0] + Vec2::new(0.0, 3.0);

    let mut sim = Simulation::builder(world).steps(steps).build()?;
    println!(
        "{} robots, controller {}, robot 0 driven towards ({:.2}, {:.2})",
        sim.positions().len(),
        sim.controller_name(),
        target.x,
        target.y
    );
    println!(
        "step   time  robot0 x  robot0 y  to target  cohesion  connectivity  arrived  contacts"
    );
    let mut contacts = 0;
    while sim.end().is_none() {
        // A proportional law, at most the team's speed (set_action scales a faster target
        // down to it; a NaN would be refused with the robot named).
        let offset = target - sim.positions()[0];
        sim.set_action(0, offset * 2.0)?;
        // `step` lends the new frame; `frame()` lends it again beside the other readers.
        sim.step()?;
        let frame = sim.frame();
        contacts += frame.contacts.started;
        if frame.step % 50 == 0 {
            let p = frame.positions[0];
            let arrived = sim.arrived().iter().filter(|&&a| a).count();
            println!(
                "{:>4} {:>6.1} {:>9.3} {:>9.3} {:>10.3} {:>9.3} {:>13.2} {:>8} {:>9}",
                frame.step,
                frame.time,
                p.x,
                p.y,
                (target - p).norm(),
                frame.metrics.cohesion,
                frame.metrics.connectivity,
                arrived,
                contacts
            );
        }
        // Robot 0 never exceeds the speed limit it was given.
        let v = sim.velocities()[0].norm();
        anyhow::ensure!(
            v <= max_speed * 1.05,
            "robot 0 at {v} m/s, over {max_speed}"
        );
    }
    let last = sim.positions()[0];
    let outcome = sim.finish()?;
    println!(
        "ended: {} at step {} (robot 0 {:.3} m from its target)",
        outcome.end,
        outcome.steps,
        (target - last).norm()
    );
    Ok(())
}
