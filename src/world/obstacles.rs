//! Validation of the obstacles: each [`ObstacleSpec`] becomes shapes (a map's cells
//! blocks, a wall's segments), polygons checked simple and thick enough for the physics.

use std::path::Path;

use super::checks::{Check, bad, finite, point, positive, within};
use super::schema::{ObstacleSpec, P2, SensedSpec, UnknownSpec};
use super::{FileRead, map};
use crate::geom::{Shape, Vec2, v2};

/// The obstacles as shapes, the map layers they include, the files read for them, and each
/// obstacle's group (empty when every obstacle is its own: see [`super::World::obstacle_groups`]).
pub(super) struct Obstacles {
    pub shapes: Vec<Shape>,
    pub maps: Vec<std::sync::Arc<map::Layer>>,
    pub files: Vec<FileRead>,
    pub groups: Vec<u32>,
}

/// A map read: its obstacle cells, unknown cells, resolution, origin and yaw.
type MapRead = (map::Grid, Vec<bool>, f64, Vec2, f64);

/// The obstacles as shapes, the map layers they include (images read relative to `dir`),
/// and the files read for them.
pub(super) fn obstacles(specs: &[ObstacleSpec], dir: &Path) -> Check<Obstacles> {
    let mut obstacles = Vec::with_capacity(specs.len());
    let mut maps = Vec::new();
    let mut files = Vec::new();
    // Each map block's component (`u32::MAX`: its own), filled as the obstacles are.
    let mut groups: Vec<u32> = Vec::new();
    for (k, o) in specs.iter().enumerate() {
        groups.resize(obstacles.len(), u32::MAX);
        let field = |name: &str| format!("obstacles[{k}].{name}");
        let shape = match o {
            ObstacleSpec::Polygon { points } => {
                obstacles.push(polygon(&field("points"), points)?);
                continue;
            }
            ObstacleSpec::Map {
                yaml,
                image,
                resolution,
                origin,
                threshold,
                unknown,
                sensed,
            } => {
                let map = match yaml {
                    Some(yaml) => {
                        for (name, given) in [
                            ("image", image.is_some()),
                            ("resolution", resolution.is_some()),
                            ("origin", origin.is_some()),
                            ("threshold", threshold.is_some()),
                        ] {
                            if given {
                                return bad(
                                    field(name),
                                    format!(
                                        "given with `yaml`: the map_server file {yaml:?} says it"
                                    ),
                                );
                            }
                        }
                        map_server(&field("yaml"), &dir.join(yaml), *unknown, &mut files)?
                    }
                    None => png_map(
                        &field,
                        dir,
                        image,
                        (*resolution, *origin, *threshold),
                        &mut files,
                    )?,
                };
                let (grid, unknown_cells, resolution, origin, yaw) = map;
                let far = [v2(1.0, 0.0), v2(0.0, 1.0), v2(1.0, 1.0)].map(|c| {
                    let (s, c2) = yaw.sin_cos();
                    let local = v2(c.x * grid.width as f64, c.y * grid.height as f64) * resolution;
                    origin + v2(c2 * local.x - s * local.y, s * local.x + c2 * local.y)
                });
                for corner in far {
                    within(
                        &field(if yaml.is_some() { "yaml" } else { "resolution" }),
                        corner,
                    )?;
                }
                let rects = map::rects(&grid);
                let (labels, components) = map::components(&grid);
                let first = obstacles.len();
                obstacles.extend(map::shapes(&rects, grid.height, resolution, origin, yaw));
                let grouped = *sensed == SensedSpec::Components;
                let base = groups.len() as u32;
                for r in &rects {
                    groups.push(if grouped {
                        base + labels[r.r0 * grid.width + r.c0]
                    } else {
                        u32::MAX
                    });
                }
                maps.push(std::sync::Arc::new(map::Layer {
                    grid,
                    unknown: unknown_cells,
                    unknown_is_obstacle: *unknown == UnknownSpec::Obstacle,
                    resolution,
                    origin,
                    yaw,
                    obstacles: first..obstacles.len(),
                    components,
                    grouped,
                }));
                continue;
            }
            ObstacleSpec::Wall { points, thickness } => {
                let half = positive(&field("thickness"), *thickness)? / 2.0;
                let ps = vertices(&field("points"), points, 2)?;
                for (j, w) in ps.windows(2).enumerate() {
                    if (w[1] - w[0]).norm() < MIN_EDGE {
                        return bad(
                            field("points"),
                            format!("segment {j} from point {j} to {} has zero length", j + 1),
                        );
                    }
                    obstacles.push(Shape::Wall {
                        a: w[0],
                        b: w[1],
                        half_thickness: half,
                    });
                }
                continue;
            }
            ObstacleSpec::Point { center, radius } => Shape::Disk {
                center: point(&field("center"), *center)?,
                radius: positive(&field("radius"), *radius)?,
            },
            ObstacleSpec::Square {
                center,
                side,
                angle_deg,
            } => {
                let h = positive(&field("side"), *side)? / 2.0;
                Shape::Rect {
                    center: point(&field("center"), *center)?,
                    half_extents: v2(h, h),
                    angle: finite(&field("angle_deg"), *angle_deg)?.to_radians(),
                }
            }
            ObstacleSpec::Rect {
                center,
                width,
                height,
                angle_deg,
            } => Shape::Rect {
                center: point(&field("center"), *center)?,
                half_extents: v2(
                    positive(&field("width"), *width)? / 2.0,
                    positive(&field("height"), *height)? / 2.0,
                ),
                angle: finite(&field("angle_deg"), *angle_deg)?.to_radians(),
            },
        };
        obstacles.push(shape);
    }
    groups.resize(obstacles.len(), u32::MAX);
    // Every obstacle its own group but a grouped map's blocks, which share their
    // component's: numbered in obstacle order.
    let groups = if groups.iter().all(|&g| g == u32::MAX) {
        Vec::new()
    } else {
        renumber(&groups)
    };
    Ok(Obstacles {
        shapes: obstacles,
        maps,
        files,
        groups,
    })
}

/// Group ids numbered 0, 1, ... in obstacle order: `u32::MAX` a group of its own, other
/// values shared by the obstacles that carry them.
fn renumber(groups: &[u32]) -> Vec<u32> {
    let mut next = 0u32;
    let mut seen = std::collections::HashMap::new();
    let mut ids = Vec::with_capacity(groups.len());
    for &g in groups {
        let id = if g == u32::MAX {
            None
        } else {
            seen.get(&g).copied()
        };
        ids.push(id.unwrap_or_else(|| {
            if g != u32::MAX {
                seen.insert(g, next);
            }
            next += 1;
            next - 1
        }));
    }
    ids
}

/// A PNG map (`Map(image, resolution, origin, threshold)`).
fn png_map(
    field: &dyn Fn(&str) -> String,
    dir: &Path,
    image: &Option<String>,
    (resolution, origin, threshold): (Option<f64>, Option<P2>, Option<f64>),
    files: &mut Vec<FileRead>,
) -> Check<MapRead> {
    let missing = |name: &str| {
        bad(
            field(name),
            "missing: a map is `yaml: \"map.yaml\"` (map_server's file), or `image`, `resolution` and `origin`",
        )
    };
    let Some(image) = image else {
        return missing("image");
    };
    let Some(resolution) = resolution else {
        return missing("resolution");
    };
    let Some(origin) = origin else {
        return missing("origin");
    };
    let resolution = positive(&field("resolution"), resolution)?;
    let origin = point(&field("origin"), origin)?;
    let threshold = finite(
        &field("threshold"),
        threshold.unwrap_or(super::schema::DEFAULT_THRESHOLD),
    )?;
    if !(0.0..1.0).contains(&threshold) {
        return bad(
            field("threshold"),
            format!("{threshold}: an occupancy in [0, 1)"),
        );
    }
    let path = dir.join(image);
    let bytes = map::read_bytes(&path).map_err(|e| (field("image"), e.to_string()))?;
    let grid =
        map::decode(&path, &bytes, threshold).map_err(|e| (field("image"), e.to_string()))?;
    files.push(FileRead {
        hash: crate::files::Fnv1a::of(&bytes),
        path,
    });
    Ok((grid, Vec::new(), resolution, origin, 0.0))
}

/// A map_server map: the YAML at `path`, and the image it names.
fn map_server(
    field: &str,
    path: &Path,
    unknown: UnknownSpec,
    files: &mut Vec<FileRead>,
) -> Check<MapRead> {
    use super::map_server as ms;
    let err = |e: ms::MapServerError| (field.to_owned(), e.to_string());
    let read = |p: &Path| super::map::read_bytes(p).map_err(|e| err(e.into()));
    let text = read(path)?;
    let yaml = ms::parse_yaml(path, &String::from_utf8_lossy(&text)).map_err(err)?;
    let bytes = read(&yaml.image)?;
    let occupancy = ms::occupancy(&yaml.image, &bytes, &yaml).map_err(err)?;
    files.push(FileRead {
        hash: crate::files::Fnv1a::of(&text),
        path: path.to_owned(),
    });
    files.push(FileRead {
        hash: crate::files::Fnv1a::of(&bytes),
        path: yaml.image.clone(),
    });
    let [x, y, yaw] = yaml.origin;
    let origin = within(field, v2(x, y))?;
    Ok((
        occupancy.obstacles(unknown == UnknownSpec::Obstacle),
        occupancy.unknown(),
        yaml.resolution,
        origin,
        yaw,
    ))
}

/// The shortest edge or wall segment accepted, m.
pub(super) const MIN_EDGE: f64 = 1e-6;

/// The thinnest polygon accepted, m: across every edge, some vertex lies at least this far
/// from the edge's line (a sliver thinner than that is no obstacle the f32 physics resolves,
/// and parry's convex decomposition of it fails).
const MIN_WIDTH: f64 = 1e-3;

/// The points of a polygon or a wall, at least `min` of them, each finite and within the
/// world.
fn vertices(field: &str, points: &[P2], min: usize) -> Check<Vec<Vec2>> {
    if points.len() < min {
        return bad(
            field,
            format!("{} points: at least {min} are needed", points.len()),
        );
    }
    points
        .iter()
        .enumerate()
        .map(|(k, p)| point(&format!("{field}[{k}]"), *p))
        .collect()
}

/// A simple polygon from its vertices, counter-clockwise.
fn polygon(field: &str, points: &[P2]) -> Check<Shape> {
    let mut ps = vertices(field, points, 3)?;
    let n = ps.len();
    for k in 0..n {
        if (ps[(k + 1) % n] - ps[k]).norm() < MIN_EDGE {
            return bad(
                field,
                format!("edge {k} from point {k} to {} has zero length", (k + 1) % n),
            );
        }
    }
    // Edges that are not neighbours must not touch; neighbours meet only at their vertex.
    for i in 0..n {
        for j in i + 1..n {
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            let (a, b) = (ps[i], ps[(i + 1) % n]);
            let (c, d) = (ps[j], ps[(j + 1) % n]);
            let crossing = if adjacent {
                // Folding back along the other edge: both leave their shared vertex the
                // same way.
                let (u, w) = if j == i + 1 {
                    (a - b, d - c)
                } else {
                    (b - a, c - d)
                };
                let cross = u.x * w.y - u.y * w.x;
                cross.abs() <= 1e-12 * u.norm() * w.norm() && u.dot(&w) > 0.0
            } else {
                segments_touch(a, b, c, d)
            };
            if crossing {
                return bad(
                    field,
                    format!("edges {i} and {j} cross: the polygon must be simple"),
                );
            }
        }
    }
    let twice_area: f64 = (0..n)
        .map(|k| {
            let (p, q) = (ps[k], ps[(k + 1) % n]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    for k in 0..n {
        let (a, b) = (ps[k], ps[(k + 1) % n]);
        let along = (b - a) / (b - a).norm();
        let across = ps
            .iter()
            .map(|p| (along.x * (p.y - a.y) - along.y * (p.x - a.x)).abs())
            .fold(0.0, f64::max);
        if across < MIN_WIDTH {
            return bad(
                field,
                format!(
                    "the polygon is {} m thin across edge {k}: at least {MIN_WIDTH} m",
                    crate::text::fmt_err(across)
                ),
            );
        }
    }
    if twice_area < 0.0 {
        ps.reverse();
    }
    Ok(Shape::Polygon { points: ps })
}

/// Whether the segments a-b and c-d share a point.
fn segments_touch(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let orient = |p: Vec2, q: Vec2, r: Vec2| {
        let v = (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x);
        if v.abs() <= 1e-12 { 0.0 } else { v.signum() }
    };
    let on = |p: Vec2, q: Vec2, r: Vec2| {
        r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    (o1 != o2 && o3 != o4)
        || (o1 == 0.0 && on(a, b, c))
        || (o2 == 0.0 && on(a, b, d))
        || (o3 == 0.0 && on(c, d, a))
        || (o4 == 0.0 && on(c, d, b))
}
