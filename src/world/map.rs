//! Occupancy maps: a map_server YAML and its image ([`super::map_server`]), or a PNG read as
//! IR-SIM reads one; their obstacle cells merged into blocks ([`Shape::Block`], or
//! [`Shape::Rect`] on a map turned by its origin's yaw) and grouped into connected
//! components.
//!
//! The PNG form: a pixel's occupancy is (255 - v) / 255 for its grey value v (the mean of red, green and
//! blue; alpha ignored), so black is occupied and white free; a cell is an obstacle when
//! that exceeds the threshold. Row 0 of the image is the top of the map: pixel (column c,
//! row r) of an image h pixels high covers x in origin.x + [c, c + 1] x resolution and y in
//! origin.y + [h - 1 - r, h - r] x resolution.
//!
//! The occupied cells are merged into rectangles: runs of occupied cells along each row,
//! and a run continued downwards while the rows below hold the same run. Every occupied
//! cell lies in exactly one block (tested), and the blocks are what sensing, physics, ORCA
//! and the recording see.

use std::path::{Path, PathBuf};

use crate::geom::{Shape, Vec2, v2};

/// Most cells a map may have.
pub const MAX_CELLS: u64 = 4_000_000;

/// An occupancy grid: `occupied[r * width + c]` for row r from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub width: usize,
    pub height: usize,
    pub occupied: Vec<bool>,
}

/// A map as a world holds it for drawing and reporting: its cells and where they lie.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// The obstacle cells (occupied, and unknown where unknown cells are obstacles).
    pub grid: Grid,
    /// map_server's unknown cells, `unknown[r * width + c]` (empty for a PNG map, which has
    /// none).
    pub unknown: Vec<bool>,
    /// Whether the unknown cells are obstacles (in `grid`) or free.
    pub unknown_is_obstacle: bool,
    /// Metres per cell.
    pub resolution: f64,
    /// The lower-left corner of the image's bottom-left cell.
    pub origin: Vec2,
    /// The map's turn about `origin`, radians counter-clockwise (map_server's origin yaw).
    pub yaw: f64,
    /// The world's obstacles that are this map's blocks.
    pub obstacles: std::ops::Range<usize>,
    /// Connected groups (8-connected) of obstacle cells.
    pub components: usize,
    /// Whether the game weighs each component once (`sensed: Components`) or each block.
    pub grouped: bool,
}

impl Layer {
    /// Number of unknown cells.
    pub fn unknown_cells(&self) -> usize {
        self.unknown.iter().filter(|u| **u).count()
    }

    /// The map as a PNG image, the map's own size and orientation: obstacle cells in
    /// `rgba`, unknown cells grey (opaque where they are obstacles, faint where free), free
    /// cells transparent.
    pub fn overlay_png(&self, rgba: [u8; 4]) -> Vec<u8> {
        let mut pixels = Vec::with_capacity(self.grid.occupied.len() * 4);
        let grey: [u8; 4] = if self.unknown_is_obstacle {
            [120, 120, 130, 255]
        } else {
            [120, 120, 130, 40]
        };
        for (k, &o) in self.grid.occupied.iter().enumerate() {
            let unknown = self.unknown.get(k).copied().unwrap_or(false);
            pixels.extend_from_slice(match (o, unknown) {
                (_, true) => &grey,
                (true, false) => &rgba,
                (false, false) => &[0, 0, 0, 0],
            });
        }
        let mut out = Vec::new();
        let mut encoder =
            png::Encoder::new(&mut out, self.grid.width as u32, self.grid.height as u32);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .expect("a PNG header into memory cannot fail");
        writer
            .write_image_data(&pixels)
            .expect("the pixels match the header");
        writer.finish().expect("a PNG into memory cannot fail");
        out
    }
}

/// Why a map could not be read.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a PNG image this decoder reads: {message}")]
    Decode { path: PathBuf, message: String },
    #[error("{path} has {width} x {height} = {cells} cells: at most {MAX_CELLS} are accepted")]
    TooLarge {
        path: PathBuf,
        width: u32,
        height: u32,
        cells: u64,
    },
}

/// Reads the PNG at `path` and marks the cells whose occupancy exceeds `threshold`.
pub fn read(path: &Path, threshold: f64) -> Result<Grid, MapError> {
    decode(path, &read_bytes(path)?, threshold)
}

/// The bytes of the file at `path`.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, MapError> {
    std::fs::read(path).map_err(|source| MapError::Io {
        path: path.to_owned(),
        source,
    })
}

/// [`read`] of the PNG `bytes`, read from `path`.
pub fn decode(path: &Path, bytes: &[u8], threshold: f64) -> Result<Grid, MapError> {
    let decode = |e: png::DecodingError| MapError::Decode {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().map_err(decode)?;
    let (width, height) = (reader.info().width, reader.info().height);
    let cells = width as u64 * height as u64;
    if cells > MAX_CELLS {
        return Err(MapError::TooLarge {
            path: path.to_owned(),
            width,
            height,
            cells,
        });
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| MapError::Decode {
            path: path.to_owned(),
            message: "image too large".into(),
        })?;
    let mut buf = vec![0u8; size];
    let frame = reader.next_frame(&mut buf).map_err(decode)?;
    let channels = frame.color_type.samples();
    let grey = |px: &[u8]| -> f64 {
        match frame.color_type {
            png::ColorType::Grayscale | png::ColorType::GrayscaleAlpha => px[0] as f64,
            _ => (px[0] as f64 + px[1] as f64 + px[2] as f64) / 3.0,
        }
    };
    let (w, h) = (width as usize, height as usize);
    let mut occupied = Vec::with_capacity(w * h);
    for r in 0..h {
        let row = &buf[r * frame.line_size..r * frame.line_size + w * channels];
        occupied.extend(
            row.chunks_exact(channels)
                .map(|px| (255.0 - grey(px)) / 255.0 > threshold),
        );
    }
    Ok(Grid {
        width: w,
        height: h,
        occupied,
    })
}

/// A rectangle of cells: columns `c0..c1`, rows `r0..r1` from the top.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellRect {
    pub c0: usize,
    pub c1: usize,
    pub r0: usize,
    pub r1: usize,
}

/// The occupied cells of `grid` merged into blocks, in world coordinates.
pub fn blocks(grid: &Grid, resolution: f64, origin: Vec2) -> Vec<Shape> {
    shapes(&rects(grid), grid.height, resolution, origin, 0.0)
}

/// The cell rectangles as shapes of a map `height` cells high whose lower-left corner is
/// at `origin`, turned by `yaw` about it: axis-aligned blocks when `yaw` is 0, rotated
/// rectangles otherwise.
pub fn shapes(
    rects: &[CellRect],
    height: usize,
    resolution: f64,
    origin: Vec2,
    yaw: f64,
) -> Vec<Shape> {
    let (sin, cos) = yaw.sin_cos();
    rects
        .iter()
        .map(|r| {
            if yaw == 0.0 {
                let x0 = origin.x + r.c0 as f64 * resolution;
                let x1 = origin.x + r.c1 as f64 * resolution;
                let y0 = origin.y + (height - r.r1) as f64 * resolution;
                let y1 = origin.y + (height - r.r0) as f64 * resolution;
                return Shape::Block {
                    center: v2((x0 + x1) / 2.0, (y0 + y1) / 2.0),
                    half_extents: v2((x1 - x0) / 2.0, (y1 - y0) / 2.0),
                };
            }
            // The centre in the map's frame, turned about its origin.
            let cx = (r.c0 + r.c1) as f64 / 2.0 * resolution;
            let cy = (2 * height - r.r0 - r.r1) as f64 / 2.0 * resolution;
            Shape::Rect {
                center: origin + v2(cos * cx - sin * cy, sin * cx + cos * cy),
                half_extents: v2(
                    (r.c1 - r.c0) as f64 / 2.0 * resolution,
                    (r.r1 - r.r0) as f64 / 2.0 * resolution,
                ),
                angle: yaw,
            }
        })
        .collect()
}

/// The occupied cells of `grid` merged into rectangles: runs of occupied cells along each
/// row, and a run continued downwards while the rows below hold the same run. Every
/// occupied cell lies in exactly one rectangle.
pub fn rects(grid: &Grid) -> Vec<CellRect> {
    // Open rectangles: a run of columns [c0, c1) and the row it began in.
    let mut open: std::collections::BTreeMap<(usize, usize), usize> = Default::default();
    let mut done = Vec::new();
    let mut runs = Vec::new();
    for r in 0..=grid.height {
        runs.clear();
        if r < grid.height {
            let row = &grid.occupied[r * grid.width..(r + 1) * grid.width];
            let mut c = 0;
            while c < grid.width {
                if row[c] {
                    let start = c;
                    while c < grid.width && row[c] {
                        c += 1;
                    }
                    runs.push((start, c));
                } else {
                    c += 1;
                }
            }
        }
        // Rectangles whose run this row does not continue end at the row above.
        let ended: Vec<(usize, usize)> = open
            .keys()
            .filter(|k| runs.binary_search(k).is_err())
            .copied()
            .collect();
        for (c0, c1) in ended {
            let r0 = open.remove(&(c0, c1)).expect("open");
            done.push(CellRect { c0, c1, r0, r1: r });
        }
        for &run in &runs {
            open.entry(run).or_insert(r);
        }
    }
    done
}

/// The connected components of the occupied cells (8-connected): each occupied cell's
/// component, numbered from 0 in the order their first cells are met (row by row), `u32::MAX`
/// for free cells; and the number of components.
pub fn components(grid: &Grid) -> (Vec<u32>, usize) {
    let (w, h) = (grid.width, grid.height);
    let mut label = vec![u32::MAX; w * h];
    let mut count = 0u32;
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !grid.occupied[start] || label[start] != u32::MAX {
            continue;
        }
        label[start] = count;
        stack.push(start);
        while let Some(k) = stack.pop() {
            let (r, c) = (k / w, k % w);
            for dr in -1i64..=1 {
                for dc in -1i64..=1 {
                    let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                    if rr < 0 || cc < 0 || rr >= h as i64 || cc >= w as i64 {
                        continue;
                    }
                    let j = rr as usize * w + cc as usize;
                    if grid.occupied[j] && label[j] == u32::MAX {
                        label[j] = count;
                        stack.push(j);
                    }
                }
            }
        }
        count += 1;
    }
    (label, count as usize)
}

/// Rasterises `blocks` back onto a grid of `width` x `height` cells: a cell is occupied when
/// its centre lies in a block (the inverse of [`blocks`], for tests and checks).
pub fn rasterise(
    blocks: &[Shape],
    width: usize,
    height: usize,
    resolution: f64,
    origin: Vec2,
) -> Grid {
    let mut occupied = vec![false; width * height];
    for b in blocks {
        let Shape::Block {
            center,
            half_extents,
        } = b
        else {
            continue;
        };
        for (r, row) in occupied.chunks_exact_mut(width).enumerate() {
            let y = origin.y + ((height - 1 - r) as f64 + 0.5) * resolution;
            if (y - center.y).abs() >= half_extents.y {
                continue;
            }
            for (c, cell) in row.iter_mut().enumerate() {
                let x = origin.x + (c as f64 + 0.5) * resolution;
                if (x - center.x).abs() < half_extents.x {
                    *cell = true;
                }
            }
        }
    }
    Grid {
        width,
        height,
        occupied,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn blocks_cover_every_occupied_cell_once() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..30 {
            let (w, h) = (rng.random_range(1..40), rng.random_range(1..40));
            let p = rng.random_range(0.0..1.0);
            let grid = Grid {
                width: w,
                height: h,
                occupied: (0..w * h).map(|_| rng.random_bool(p)).collect(),
            };
            let origin = v2(-3.25, 7.5);
            let bs = blocks(&grid, 0.05, origin);
            assert_eq!(rasterise(&bs, w, h, 0.05, origin), grid);
            // No two blocks share a cell: their areas add up to the occupied cells'.
            let area: f64 = bs
                .iter()
                .map(|b| match b {
                    Shape::Block { half_extents, .. } => 4.0 * half_extents.x * half_extents.y,
                    _ => unreachable!(),
                })
                .sum();
            let cells = grid.occupied.iter().filter(|o| **o).count() as f64;
            assert!((area / (0.05 * 0.05) - cells).abs() < 1e-6 * cells.max(1.0));
        }
    }

    #[test]
    fn components_join_cells_that_touch_even_at_a_corner() {
        // Two cells touching at a corner are one component; a cell two columns away is
        // another; every block lies in one component.
        let rows = ["X..X.", ".X...", ".....", "XX..X"];
        let grid = Grid {
            width: 5,
            height: 4,
            occupied: rows
                .iter()
                .flat_map(|r| r.chars().map(|c| c == 'X'))
                .collect(),
        };
        let (labels, count) = components(&grid);
        assert_eq!(count, 4);
        assert_eq!(labels[0], labels[6], "diagonal neighbours");
        assert_ne!(labels[0], labels[3]);
        assert_eq!(labels[15], labels[16]);
        assert_ne!(labels[15], labels[19]);
        assert_eq!(labels[1], u32::MAX);
        for r in rects(&grid) {
            let l = labels[r.r0 * 5 + r.c0];
            for row in r.r0..r.r1 {
                for c in r.c0..r.c1 {
                    assert_eq!(labels[row * 5 + c], l);
                }
            }
        }
    }

    #[test]
    fn a_turned_map_without_a_turn_is_the_axis_aligned_one() {
        let grid = Grid {
            width: 3,
            height: 2,
            occupied: vec![true, true, false, false, true, true],
        };
        let origin = v2(1.0, -2.0);
        let straight = blocks(&grid, 0.5, origin);
        let turned = shapes(&rects(&grid), 2, 0.5, origin, 1e-300);
        for (s, t) in straight.iter().zip(&turned) {
            let (
                Shape::Block {
                    center: a,
                    half_extents: ha,
                },
                Shape::Rect {
                    center: b,
                    half_extents: hb,
                    ..
                },
            ) = (s, t)
            else {
                panic!("{s:?} {t:?}");
            };
            assert!(
                (a - b).norm() < 1e-12 && (ha - hb).norm() < 1e-12,
                "{s:?} {t:?}"
            );
        }
    }
}
