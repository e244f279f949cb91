//! The smallest use of the library: load a world, run it, print the summary.
//!
//! ```text
//! cargo run --release --example minimal [WORLD.ron]
//! ```

use gamenav::sim::Simulation;
use gamenav::summary::Summary;

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/worlds/obstacle_field.ron").to_owned()
    });
    let world = gamenav::world::load(path.as_ref())?;
    let mut summary = Summary::default();
    // The world's own method, no noise, its own step limit; `.ok()` turns a failed run
    // (a non-finite state, an observer's error) into an error.
    let outcome = Simulation::builder(world)
        .observer(&mut summary)
        .run()?
        .ok()?;
    println!("{summary}");
    println!("ended            {} at step {}", outcome.end, outcome.steps);
    Ok(())
}
