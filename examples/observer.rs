//! An observer of your own: a per-frame metric the crate does not have, written to a CSV.
//!
//! The metric: each robot's distance to its nearest neighbour, its mean and minimum over
//! the team, and the share of robots with a neighbour within the ideal distance R ± 0.25 m
//! (how much of the team sits at the spacing the game's cohesion term asks for).
//!
//! ```text
//! cargo run --release --example observer [WORLD.ron] [OUT.csv]
//! ```

use std::io::Write;

use gamenav::sim::{Flow, Frame, Observer, RunEnd, RunInfo, Simulation};

/// Writes one CSV row per frame. Observers do all of a run's I/O; the simulation never
/// waits for a file, and never sees this one.
struct NearestNeighbour {
    path: std::path::PathBuf,
    out: Option<std::io::BufWriter<std::fs::File>>,
    rows: u64,
}

impl Observer for NearestNeighbour {
    fn on_start(&mut self, _run: &RunInfo) -> anyhow::Result<()> {
        let file = std::fs::File::create(&self.path)?;
        let mut out = std::io::BufWriter::new(file);
        writeln!(out, "step,time,mean_nearest,min_nearest,share_at_R")?;
        self.out = Some(out);
        Ok(())
    }

    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        let r = run.world.game.ideal_distance;
        let n = f.positions.len();
        let mut sum = 0.0;
        let mut min = f64::INFINITY;
        let mut at_r = 0;
        for (i, p) in f.positions.iter().enumerate() {
            // The sensing graph of the frame: every robot's neighbours within range.
            let nearest = f
                .neighbours
                .of(i)
                .iter()
                .map(|&j| (f.positions[j as usize] - p).norm())
                .fold(f64::INFINITY, f64::min);
            if nearest.is_finite() {
                sum += nearest;
                min = min.min(nearest);
            }
            at_r += ((nearest - r).abs() <= 0.25) as usize;
        }
        let out = self.out.as_mut().expect("started");
        writeln!(
            out,
            "{},{:.3},{:.6},{:.6},{:.4}",
            f.step,
            f.time,
            sum / n as f64,
            min,
            at_r as f64 / n as f64
        )?;
        self.rows += 1;
        Ok(Flow::Continue)
    }

    fn on_finish(&mut self, _run: &RunInfo, end: &RunEnd) -> anyhow::Result<()> {
        if let Some(mut out) = self.out.take() {
            out.flush()?;
        }
        if end.is_failure() {
            // A failed run's rows are not to be trusted: leave nothing behind.
            let _ = std::fs::remove_file(&self.path);
        }
        Ok(())
    }
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let world = args.next().unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/worlds/obstacle_field.ron").to_owned()
    });
    let path = args.next().unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/recordings/nearest_neighbour.csv"
        )
        .to_owned()
    });
    let world = gamenav::world::load(world.as_ref())?;
    let mut metric = NearestNeighbour {
        path: path.into(),
        out: None,
        rows: 0,
    };
    let outcome = Simulation::builder(world)
        .observer(&mut metric)
        .run()?
        .ok()?;
    println!(
        "wrote {} rows to {} ({} at step {})",
        metric.rows,
        metric.path.display(),
        outcome.end,
        outcome.steps
    );
    Ok(())
}
