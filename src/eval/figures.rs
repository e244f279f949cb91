//! One figure per world in the paper's layout: four panels (cohesion, connectivity, nearest
//! obstacle, distance to goal), one line per configuration with a shaded 95% confidence band.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::table::TableRow;
use super::{Config, Curves, Plan, fmt_num};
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
/// random black (dashed), greedy purple (dashed); ORCA (not in the paper) orange, HRVO magenta, the
/// social force brown; a controller of the library's user teal. A method in the CBF safety filter
/// is drawn in its method's colour, lighter and dashed.
fn style(c: &Config) -> (RGBColor, bool) {
    use crate::controller::Base;
    let Some(m) = c.builtin() else {
        return (RGBColor(0, 150, 150), false);
    };
    let (colour, dashed) = match (m.base, c.noise > 0.0) {
        (Base::Game, false) => (BLACK, false),
        (Base::Game, true) => (RGBColor(30, 90, 230), false),
        (Base::GameNoCohesion, _) => (RGBColor(20, 160, 40), true),
        (Base::GameNoObstacle, _) => (RGBColor(220, 30, 30), true),
        (Base::Random, _) => (RGBColor(90, 90, 90), true),
        (Base::Greedy, _) => (RGBColor(110, 0, 180), true),
        (Base::Orca, _) => (RGBColor(240, 140, 0), false),
        (Base::SocialForce, _) => (RGBColor(140, 80, 30), false),
        (Base::Hrvo, _) => (RGBColor(200, 60, 160), false),
    };
    if m.cbf {
        let light = |v: u8| (v as u16 + (255 - v as u16) * 2 / 5) as u8;
        (
            RGBColor(light(colour.0), light(colour.1), light(colour.2)),
            true,
        )
    } else {
        (colour, dashed)
    }
}

/// The built-in curves' panel titles ([`super::CURVE_METRICS`]'s order); a user metric's panel is
/// titled with its name.
const TITLES: [&str; 4] = [
    "Cohesion (m)",
    "Connectivity (%)",
    "Nearest obstacle (m)",
    "Distance to goal (m)",
];

/// One line of a world's curves: a configuration in a variant.
struct Line {
    variant: usize,
    config: usize,
    label: String,
    color: RGBColor,
    dashed: bool,
}

/// The lines of world `w`'s figure: without settings, one per configuration in the paper's
/// colours; in a sweep, one per configuration and variant, each its own colour.
fn lines(plan: &Plan, curves: &Curves, w: usize) -> Vec<Line> {
    let variants = plan.variants();
    let mut out = Vec::new();
    for (v, values) in variants.iter().enumerate() {
        for (c, cfg) in plan.configs.iter().enumerate() {
            if !curves.contains_key(&(w, v, c)) {
                continue;
            }
            let (color, dashed) = if plan.settings.is_empty() {
                style(cfg)
            } else {
                let k = v * plan.configs.len() + c;
                let p = Palette99::pick(k).to_rgba();
                (RGBColor(p.0, p.1, p.2), c > 0 && plan.configs.len() > 1)
            };
            let settings = plan.variant_label(values);
            out.push(Line {
                variant: v,
                config: c,
                label: if settings.is_empty() {
                    cfg.label()
                } else {
                    format!("{} {settings}", cfg.label())
                },
                color,
                dashed,
            });
        }
    }
    out
}

/// Writes `DIR/NAME.svg` and `DIR/NAME.png` for world `w` (`ideal`: R per world variant,
/// world-major).
pub fn draw_world(
    dir: &Path,
    name: &str,
    plan: &Plan,
    curves: &Curves,
    w: usize,
    ideal: &[f64],
) -> anyhow::Result<()> {
    register_font();
    let n = lines(plan, curves, w).len() as u32;
    // 450 pixels a panel: the built-in four, then one per user metric.
    let size = (
        450 * plan.curve_metrics().len() as u32,
        460.max(120 + 22 * n),
    );
    let variants = plan.variants().len();
    let mut rs: Vec<f64> = ideal[w * variants..(w + 1) * variants].to_vec();
    rs.sort_by(f64::total_cmp);
    rs.dedup();
    {
        let svg = dir.join(format!("{name}.svg"));
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw(root, name, plan, curves, w, &rs)?;
    }
    {
        let png = dir.join(format!("{name}.png"));
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(root, name, plan, curves, w, &rs)?;
    }
    Ok(())
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing a figure: {e:?}")
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    name: &str,
    plan: &Plan,
    curves: &Curves,
    w: usize,
    ideals: &[f64],
) -> anyhow::Result<()> {
    let all = lines(plan, curves, w);
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(name, ("sans-serif", 26).into_font())
        .map_err(err)?;
    let metrics = plan.curve_metrics();
    let panels = root.split_evenly((1, metrics.len()));
    for (k, panel) in panels.iter().enumerate() {
        let title = TITLES.get(k).copied().unwrap_or(&metrics[k]);
        // (line, [(step, mean, low, high)])
        let mut lines = Vec::new();
        for line in &all {
            let Some(curve) = curves.get(&(w, line.variant, line.config)) else {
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
            lines.push((line, pts));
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
            for &ideal in ideals {
                lo = lo.min(ideal);
                hi = hi.max(ideal);
            }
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
            .caption(title, ("sans-serif", 20).into_font())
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
            for &ideal in ideals {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(0.0, ideal), (steps, ideal)],
                        4,
                        4,
                        RGBColor(160, 160, 160).stroke_width(1),
                    ))
                    .map_err(err)?
                    .label(format!("R = {ideal}"))
                    .legend(|(x, y)| {
                        PathElement::new([(x, y), (x + 20, y)], RGBColor(160, 160, 160))
                    });
            }
        }
        for (spec, pts) in &lines {
            let (color, dashed) = (spec.color, spec.dashed);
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
            series.label(spec.label.clone()).legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
        if k == metrics.len() - 1 {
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

/// A point of a trade-off panel: one configuration in one variant.
struct Point {
    /// Contacts per run and its half-width; mean |cohesion - R| and its half-width.
    contacts: (f64, f64),
    cohesion: (f64, f64),
    /// Success: Wilson interval low, rate, high (percent).
    y: (f64, f64, f64),
    config: usize,
    variant: usize,
    defaults: bool,
}

/// A variant's colour in the trade-off figure.
fn variant_color(v: usize) -> RGBColor {
    let p = Palette99::pick(v).to_rgba();
    RGBColor(p.0, p.1, p.2)
}

/// A configuration's marker in the trade-off figure.
#[derive(Clone, Copy)]
enum Shape {
    Circle,
    Triangle,
    Square,
    Cross,
}

/// ORCA a triangle; of the others, the first a circle, the next a square, the rest crosses.
fn shape(plan: &Plan, c: usize) -> Shape {
    if plan.configs[c].builtin() == Some(Method::Orca) {
        return Shape::Triangle;
    }
    let rank = plan.configs[..c]
        .iter()
        .filter(|o| o.builtin() != Some(Method::Orca))
        .count();
    match rank {
        0 => Shape::Circle,
        1 => Shape::Square,
        _ => Shape::Cross,
    }
}

/// Draws a marker of `shape` at `at` (in the area's coordinates).
fn draw_marker<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    shape: Shape,
    at: CT::From,
    color: RGBColor,
) -> anyhow::Result<()>
where
    CT::From: Clone,
{
    match shape {
        Shape::Circle => area.draw(&Circle::new(at, 6, color.filled())),
        Shape::Triangle => area.draw(&TriangleMarker::new(at, 8, color.filled())),
        Shape::Square => {
            area.draw(&(EmptyElement::at(at) + Rectangle::new([(-5, -5), (5, 5)], color.filled())))
        }
        Shape::Cross => area.draw(&Cross::new(at, 6, color.stroke_width(2))),
    }
    .map_err(err)
}

/// Writes `DIR/NAME_tradeoffs.svg` and `.png`: the success rate of every configuration and
/// variant (its 95% Wilson interval) against its robot-robot contacts per run, and against
/// its mean |cohesion - R| (95% intervals of the means), the Pareto front of each panel
/// dashed; a colour per variant, a marker per configuration (ORCA a triangle), the world
/// file's own values (`defaults`: the paper's parameters in the paper worlds) ringed.
pub fn draw_tradeoffs(
    dir: &Path,
    name: &str,
    plan: &Plan,
    rows: &[TableRow],
    defaults: Option<usize>,
) -> anyhow::Result<()> {
    register_font();
    let points: Vec<Point> = rows
        .iter()
        .filter(|r| r.runs > 0)
        .map(|r| {
            let (lo, hi) = r.success_interval();
            Point {
                contacts: (r.robot_robot_contacts_per_run, r.robot_robot_contacts_ci),
                cohesion: (r.mean_abs_cohesion_error, r.mean_abs_cohesion_error_ci),
                y: (lo, r.success_rate, hi),
                config: r.config,
                variant: r.variant,
                defaults: defaults == Some(r.variant),
            }
        })
        .collect();
    let legend = plan.variants().len() + plan.configs.len() + 1;
    let size = (1800, 620.max(160 + 20 * legend as u32));
    let svg = dir.join(format!("{name}_tradeoffs.svg"));
    draw_tradeoff_panels(
        SVGBackend::new(&svg, size).into_drawing_area(),
        name,
        plan,
        &points,
    )?;
    let png = dir.join(format!("{name}_tradeoffs.png"));
    draw_tradeoff_panels(
        BitMapBackend::new(&png, size).into_drawing_area(),
        name,
        plan,
        &points,
    )
}

fn draw_tradeoff_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    name: &str,
    plan: &Plan,
    points: &[Point],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(
            &format!(
                "{name}: success against contacts and cohesion (95% intervals; Pareto front dashed)"
            ),
            ("sans-serif", 24).into_font(),
        )
        .map_err(err)?;
    let (plots, key) = root.split_horizontally(1420);
    let panels = plots.split_evenly((1, 2));
    for (k, panel) in panels.iter().enumerate() {
        let xs: Vec<(f64, f64)> = points
            .iter()
            .map(|p| if k == 0 { p.contacts } else { p.cohesion })
            .collect();
        let x_hi = xs
            .iter()
            .map(|(x, h)| x + h)
            .fold(0.0_f64, f64::max)
            .max(1e-3)
            * 1.08;
        let x_lo = -0.02 * x_hi;
        let mut chart = ChartBuilder::on(panel)
            .caption(
                if k == 0 {
                    "Success against robot-robot contacts"
                } else {
                    "Success against cohesion error"
                },
                ("sans-serif", 20).into_font(),
            )
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d(x_lo..x_hi, -3.0..103.0)
            .map_err(err)?;
        chart
            .configure_mesh()
            .light_line_style(WHITE)
            .x_desc(if k == 0 {
                "robot-robot contacts per run"
            } else {
                "mean |cohesion - R| (m)"
            })
            .y_desc("success (%)")
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 14).into_font())
            .draw()
            .map_err(err)?;
        let front = super::table::pareto(
            &xs.iter()
                .zip(points)
                .map(|((x, _), p)| (*x, p.y.1))
                .collect::<Vec<_>>(),
        );
        // The front as a staircase: each front point holds its success until the next.
        let mut stairs = Vec::new();
        for (n, &i) in front.iter().enumerate() {
            stairs.push((xs[i].0, points[i].y.1));
            if let Some(&next) = front.get(n + 1) {
                stairs.push((xs[next].0, points[i].y.1));
            }
        }
        chart
            .draw_series(DashedLineSeries::new(
                stairs,
                6,
                4,
                RGBColor(120, 120, 120).stroke_width(2),
            ))
            .map_err(err)?;
        for (p, (x, h)) in points.iter().zip(&xs) {
            let color = variant_color(p.variant);
            let style = color.mix(0.6).stroke_width(1);
            // The 95% intervals, vertical (success) and horizontal.
            chart
                .draw_series([
                    PathElement::new([(*x, p.y.0), (*x, p.y.2)], style),
                    PathElement::new([(x - h, p.y.1), (x + h, p.y.1)], style),
                ])
                .map_err(err)?;
            draw_marker(
                chart.plotting_area(),
                shape(plan, p.config),
                (*x, p.y.1),
                color,
            )?;
            if p.defaults {
                chart
                    .draw_series([Circle::new((*x, p.y.1), 12, BLACK.stroke_width(2))])
                    .map_err(err)?;
            }
        }
    }
    // The key: a colour per variant, a marker per configuration.
    let mut y = 60;
    let font = ("sans-serif", 15).into_font();
    key.draw(&Text::new("variants", (10, y), font.clone()))
        .map_err(err)?;
    for (v, values) in plan.variants().iter().enumerate() {
        y += 20;
        key.draw(&Circle::new((18, y + 7), 6, variant_color(v).filled()))
            .map_err(err)?;
        key.draw(&Text::new(
            plan.variant_label(values),
            (32, y),
            font.clone(),
        ))
        .map_err(err)?;
    }
    y += 32;
    key.draw(&Text::new("configurations", (10, y), font.clone()))
        .map_err(err)?;
    for (c, cfg) in plan.configs.iter().enumerate() {
        y += 20;
        draw_marker(&key, shape(plan, c), (18, y + 7), BLACK)?;
        key.draw(&Text::new(cfg.label(), (32, y), font.clone()))
            .map_err(err)?;
    }
    y += 24;
    key.draw(&Circle::new((18, y + 7), 10, BLACK.stroke_width(2)))
        .map_err(err)?;
    key.draw(&Text::new("the world file's own values", (34, y), font))
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `DIR/NAME_METHOD_heatmap.svg` and `.png` per configuration when the plan sweeps
/// one or two settings: robot-robot contacts per run and success rate over the grid of
/// their values, each cell printed. Nothing for three settings or more (the trade-off
/// figure shows those).
pub fn draw_heatmaps(dir: &Path, name: &str, plan: &Plan, rows: &[TableRow]) -> anyhow::Result<()> {
    if plan.settings.is_empty() || plan.settings.len() > 2 {
        return Ok(());
    }
    register_font();
    for (c, cfg) in plan.configs.iter().enumerate() {
        let cells: Vec<&TableRow> = rows.iter().filter(|r| r.config == c).collect();
        let file = format!("{name}_{}_heatmap", cfg.file_name());
        let ny = if plan.settings.len() == 2 {
            plan.settings[1].values.len() as u32
        } else {
            1
        };
        let size = (1500, 260 + 44 * ny.min(20));
        let svg = dir.join(format!("{file}.svg"));
        draw_heatmap(
            SVGBackend::new(&svg, size).into_drawing_area(),
            name,
            plan,
            cfg,
            &cells,
        )?;
        let png = dir.join(format!("{file}.png"));
        draw_heatmap(
            BitMapBackend::new(&png, size).into_drawing_area(),
            name,
            plan,
            cfg,
            &cells,
        )?;
    }
    Ok(())
}

fn draw_heatmap<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    name: &str,
    plan: &Plan,
    cfg: &Config,
    cells: &[&TableRow],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(
            &format!("{name}, {}: over the swept settings", cfg.label()),
            ("sans-serif", 24).into_font(),
        )
        .map_err(err)?;
    let xs = &plan.settings[0].values;
    let ys: Vec<f64> = plan.settings.get(1).map_or(vec![0.0], |s| s.values.clone());
    let variants = plan.variants();
    let max_contacts = cells
        .iter()
        .map(|r| r.robot_robot_contacts_per_run)
        .fold(0.0_f64, f64::max)
        .max(1e-9);
    let panels = root.split_evenly((1, 2));
    for (k, panel) in panels.iter().enumerate() {
        let mut chart = ChartBuilder::on(panel)
            .caption(
                if k == 0 {
                    "robot-robot contacts per run"
                } else {
                    "success (%)"
                },
                ("sans-serif", 20).into_font(),
            )
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(if ys.len() > 1 { 70 } else { 20 })
            .build_cartesian_2d(0.0..xs.len() as f64, 0.0..ys.len() as f64)
            .map_err(err)?;
        let x_labels = xs.clone();
        let y_labels = ys.clone();
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(xs.len() * 2 + 1)
            .y_labels(ys.len() * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x - 0.5;
                if (i - i.round()).abs() < 1e-9 && i >= 0.0 && (i as usize) < x_labels.len() {
                    fmt_num(x_labels[i as usize])
                } else {
                    String::new()
                }
            })
            .y_label_formatter(&|y| {
                let i = y - 0.5;
                if y_labels.len() > 1
                    && (i - i.round()).abs() < 1e-9
                    && i >= 0.0
                    && (i as usize) < y_labels.len()
                {
                    fmt_num(y_labels[i as usize])
                } else {
                    String::new()
                }
            })
            .x_desc(plan.settings[0].path.as_str())
            .y_desc(plan.settings.get(1).map_or("", |s| s.path.as_str()))
            .label_style(("sans-serif", 14).into_font())
            .draw()
            .map_err(err)?;
        for r in cells {
            let values = &variants[r.variant];
            let i = xs.iter().position(|x| *x == values[0]).unwrap_or(0) as f64;
            let j = values
                .get(1)
                .and_then(|y| ys.iter().position(|v| v == y))
                .unwrap_or(0) as f64;
            let (share, text) = if k == 0 {
                (
                    r.robot_robot_contacts_per_run / max_contacts,
                    format!("{:.2}", r.robot_robot_contacts_per_run),
                )
            } else {
                (r.success_rate / 100.0, format!("{:.0}%", r.success_rate))
            };
            // White to red (contacts) or to green (success).
            let t = share.clamp(0.0, 1.0);
            let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
            let color = if k == 0 {
                RGBColor(mix(255, 200), mix(255, 30), mix(255, 30))
            } else {
                RGBColor(mix(255, 30), mix(255, 150), mix(255, 60))
            };
            chart
                .draw_series([Rectangle::new([(i, j), (i + 1.0, j + 1.0)], color.filled())])
                .map_err(err)?;
            let ink = if t > 0.6 { WHITE } else { BLACK };
            chart
                .draw_series([Text::new(
                    text,
                    (i + 0.38, j + 0.58),
                    ("sans-serif", 15).into_font().color(&ink),
                )])
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}
