//! One figure per world in the paper's layout: four panels (cohesion, connectivity, nearest
//! obstacle, distance to goal), one line per configuration with a shaded 95% confidence band.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{CURVE_METRICS, Config, Curves};
use crate::controller::Method;

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // DejaVu Sans, embedded so that figures render the same on every machine.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("DejaVuSans.ttf"),
        );
    });
}

/// The paper's colours: full approach black, beta2 = 0 green, beta3 = 0 red, noise blue,
/// random black (dashed), greedy purple (dashed); ORCA (not in the paper) orange; a
/// controller of the library's user teal.
fn style(c: &Config) -> (RGBColor, bool) {
    match (c.builtin(), c.noise > 0.0) {
        (Some(Method::Game), false) => (BLACK, false),
        (Some(Method::Game), true) => (RGBColor(30, 90, 230), false),
        (Some(Method::GameNoCohesion), _) => (RGBColor(20, 160, 40), true),
        (Some(Method::GameNoObstacle), _) => (RGBColor(220, 30, 30), true),
        (Some(Method::Random), _) => (RGBColor(90, 90, 90), true),
        (Some(Method::Greedy), _) => (RGBColor(110, 0, 180), true),
        (Some(Method::Orca), _) => (RGBColor(240, 140, 0), false),
        (None, _) => (RGBColor(0, 150, 150), false),
    }
}

const TITLES: [&str; 4] = [
    "Cohesion (m)",
    "Connectivity (%)",
    "Nearest obstacle (m)",
    "Distance to goal (m)",
];

/// Writes `DIR/NAME.svg` and `DIR/NAME.png` for world `w`.
pub fn draw_world(
    dir: &Path,
    name: &str,
    configs: &[Config],
    curves: &Curves,
    w: usize,
    ideal: f64,
) -> anyhow::Result<()> {
    register_font();
    let size = (1800, 460);
    {
        let svg = dir.join(format!("{name}.svg"));
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw(root, name, configs, curves, w, ideal)?;
    }
    {
        let png = dir.join(format!("{name}.png"));
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(root, name, configs, curves, w, ideal)?;
    }
    Ok(())
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing a figure: {e:?}")
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    name: &str,
    configs: &[Config],
    curves: &Curves,
    w: usize,
    ideal: f64,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(name, ("sans-serif", 26).into_font())
        .map_err(err)?;
    let panels = root.split_evenly((1, 4));
    for (k, panel) in panels.iter().enumerate() {
        // (config, [(step, mean, low, high)])
        let mut lines = Vec::new();
        for (c, cfg) in configs.iter().enumerate() {
            let Some(curve) = curves.get(&(w, c)) else {
                continue;
            };
            let pts: Vec<(f64, f64, f64, f64)> = curve
                .iter()
                .enumerate()
                .filter_map(|(step, sums)| {
                    sums[k]
                        .mean_ci()
                        .map(|(m, h)| (step as f64, m, m - h, m + h))
                })
                .collect();
            lines.push((cfg, pts));
        }
        let steps = lines
            .iter()
            .flat_map(|(_, p)| p.last().map(|x| x.0))
            .fold(1.0_f64, f64::max);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, pts) in &lines {
            for p in pts {
                lo = lo.min(p.2);
                hi = hi.max(p.3);
            }
        }
        if k == 0 {
            lo = lo.min(ideal);
            hi = hi.max(ideal);
        }
        if !lo.is_finite() || !hi.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        let pad = ((hi - lo) * 0.05).max(1e-3);
        let y0 = if lo >= 0.0 {
            (lo - pad).max(0.0)
        } else {
            lo - pad
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(TITLES[k], ("sans-serif", 20).into_font())
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..steps, y0..hi + pad)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("control step")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .label_style(("sans-serif", 14).into_font())
            .draw()
            .map_err(err)?;
        if k == 0 {
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, ideal), (steps, ideal)],
                    4,
                    4,
                    RGBColor(160, 160, 160).stroke_width(1),
                ))
                .map_err(err)?
                .label(format!("R = {ideal}"))
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(160, 160, 160)));
        }
        for (cfg, pts) in &lines {
            let (color, dashed) = style(cfg);
            let band: Vec<(f64, f64)> = pts
                .iter()
                .map(|p| (p.0, p.3))
                .chain(pts.iter().rev().map(|p| (p.0, p.2)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    band,
                    color.mix(0.15).filled(),
                )))
                .map_err(err)?;
            let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
            let stroke = color.stroke_width(2);
            let series = if dashed {
                chart
                    .draw_series(DashedLineSeries::new(line, 8, 5, stroke))
                    .map_err(err)?
            } else {
                chart
                    .draw_series(LineSeries::new(line, stroke))
                    .map_err(err)?
            };
            series.label(cfg.label()).legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
        if k == CURVE_METRICS.len() - 1 {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 14).into_font())
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}
