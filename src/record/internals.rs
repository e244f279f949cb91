//! The game's internals layer: per robot its sensing disk, its strategy, its neighbours'
//! estimated strategies, its cost terms and the values its method reports.

use super::{Recorder, p};
use crate::controller::game::GameDiagnostics;
use crate::geom::{Vec2, circle};
use crate::sim::Frame;
use crate::world::World;

/// State of the internals layer: the previous frame's positions (those the decisions of the
/// next frame were made from; the frame itself names the neighbours they were made on).
#[derive(Default)]
pub(super) struct Internals {
    positions: Vec<Vec2>,
}

impl Recorder {
    /// The internals of this frame's decisions, made from the previous frame's positions
    /// and neighbour lists: per robot its sensing disk, the point it chose (where the
    /// method has one) and the values its method reports as per-robot series; for the
    /// game, its neighbours' estimated strategies with lines from where they were, and its
    /// cost terms.
    pub(super) fn log_internals(&mut self, world: &World, f: &Frame) -> anyhow::Result<()> {
        let Some(state) = self.internals.as_mut() else {
            return Ok(());
        };
        let rec = &self.rec;
        if !f.decisions.is_empty() && state.positions.len() == f.decisions.len() {
            for (i, d) in f.decisions.iter().enumerate() {
                let color = self.colors[i];
                let base = format!("world/internals/robot_{i}");
                let from = state.positions[i];
                if let Some(x) = d.strategy {
                    rec.log(
                        format!("{base}/strategy"),
                        &rerun::Points2D::new([p(x)])
                            .with_radii([0.07_f32])
                            .with_colors([color]),
                    )?;
                }
                rec.log(
                    format!("{base}/sensing"),
                    &rerun::LineStrips2D::new([circle(from, world.sensor.range, 48)
                        .into_iter()
                        .map(p)
                        .collect::<Vec<_>>()])
                    .with_radii([0.01_f32])
                    .with_colors([color]),
                )?;
                let series = format!("robots/robot_{i}");
                if let (Some(theta), Some([left, right])) = (f.headings.get(i), f.wheels.get(i)) {
                    for (name, x) in [
                        ("heading_deg", theta.to_degrees()),
                        ("wheels/left", *left),
                        ("wheels/right", *right),
                    ] {
                        rec.log(format!("{series}/{name}"), &rerun::Scalars::single(x))?;
                    }
                }
                if let Some(g) = d.diagnostics::<GameDiagnostics>() {
                    if !g.estimates.is_empty() {
                        // The neighbours the decision was made on, as the estimates are.
                        let neighbours = f.sensed.of(i);
                        let pairs: Vec<(Vec2, Vec2)> = neighbours
                            .iter()
                            .zip(&g.estimates)
                            .map(|(&j, e)| (state.positions[j as usize], *e))
                            .collect();
                        rec.log(
                            format!("{base}/estimates"),
                            &rerun::Points2D::new(pairs.iter().map(|(_, e)| p(*e)))
                                .with_radii([0.05_f32])
                                .with_colors([color]),
                        )?;
                        rec.log(
                            format!("{base}/estimate_lines"),
                            &rerun::LineStrips2D::new(pairs.iter().map(|(a, e)| [p(*a), p(*e)]))
                                .with_radii([0.01_f32])
                                .with_colors([color]),
                        )?;
                    }
                    for (name, x) in [
                        ("cost/goal", g.cost_terms[0]),
                        ("cost/cohesion", g.cost_terms[1]),
                        ("cost/obstacle", g.cost_terms[2]),
                    ] {
                        if x.is_finite() {
                            rec.log(format!("{series}/{name}"), &rerun::Scalars::single(x))?;
                        }
                    }
                }
                let errors = crate::metrics::estimation::of_robot(f.estimates, i as u32);
                if !errors.is_empty() {
                    let k = errors.len() as f64;
                    for (name, x) in [
                        (
                            "estimation/strategy_error",
                            errors.iter().map(|e| e.strategy).sum::<f64>() / k,
                        ),
                        (
                            "estimation/position_error",
                            errors.iter().map(|e| e.position).sum::<f64>() / k,
                        ),
                    ] {
                        rec.log(format!("{series}/{name}"), &rerun::Scalars::single(x))?;
                    }
                }
                if let Some(r) = d.report.as_deref() {
                    let mut failed = Ok(());
                    r.values(&mut |name, x| {
                        if x.is_finite() && failed.is_ok() {
                            failed = rec
                                .log(format!("{series}/{name}"), &rerun::Scalars::single(x))
                                .map_err(anyhow::Error::from);
                        }
                    });
                    failed?;
                }
            }
        }
        state.positions = f.positions.to_vec();
        Ok(())
    }
}
