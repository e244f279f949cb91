//! ROS map_server maps: a YAML file and the image it names, read as Nav2's map_server
//! (`nav2_map_server/src/map_io.cpp`) reads them.
//!
//! The YAML's fields: `image` (relative to the YAML file), `resolution` (m per pixel),
//! `origin` [x, y, yaw] (the pose of the image's lower-left corner), `negate` (0/1 or a
//! bool), `occupied_thresh`, `free_thresh` and `mode` (`trinary`, the default, `scale` or
//! `raw`); keys map_server ignores are ignored here too. The image is decoded by the
//! `image` crate: PGM (P2 and P5, 8- and 16-bit) and PNG of every colour type.
//!
//! Each pixel becomes an occupancy value as map_server computes it:
//! - its grey level g in 0..=255 (a colour pixel's Rec. 601 luma, as GraphicsMagick's
//!   greyscale conversion; a 16-bit sample scaled to 8 bits);
//! - trinary and scale: n = g / 255, or 1 - g / 255 unless `negate`; 100 (occupied) when
//!   n >= occupied_thresh, 0 (free) when n <= free_thresh, else -1 (unknown), or in scale
//!   mode the value scaled between the thresholds to 0..100; a pixel not fully opaque is
//!   unknown;
//! - raw: g itself, unknown outside 0..=100.
//!
//! A cell is an obstacle when its value is 100 (the costmap's lethal value), or when it is
//! unknown and the world counts unknown cells as obstacles.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::map::{Grid, MAX_CELLS, MapError};

/// map_server's interpretation of the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Trinary,
    Scale,
    Raw,
}

/// A map_server YAML file, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct MapYaml {
    /// The image, resolved against the YAML's folder.
    pub image: PathBuf,
    pub resolution: f64,
    /// The pose of the image's lower-left corner: x, y (m), yaw (radians).
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub mode: Mode,
}

/// Occupancy values, map_server's: 0..=100, -1 unknown; row 0 the image's top.
#[derive(Clone, Debug, PartialEq)]
pub struct Occupancy {
    pub width: usize,
    pub height: usize,
    pub values: Vec<i8>,
}

impl Occupancy {
    /// The obstacle cells: occupied (100), and unknown (-1) when `unknown_is_obstacle`.
    pub fn obstacles(&self, unknown_is_obstacle: bool) -> Grid {
        Grid {
            width: self.width,
            height: self.height,
            occupied: self
                .values
                .iter()
                .map(|&v| v >= 100 || (v < 0 && unknown_is_obstacle))
                .collect(),
        }
    }

    /// The unknown cells.
    pub fn unknown(&self) -> Vec<bool> {
        self.values.iter().map(|&v| v < 0).collect()
    }
}

/// Why a map_server map could not be read: the file, and where in it.
#[derive(Debug, thiserror::Error)]
pub enum MapServerError {
    /// A file that cannot be read, or an image too large: as for a PNG map.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The YAML file at `line` (1-based, 0 when unknown), its `field`.
    #[error("{}", at(path, *line, field.as_deref(), message))]
    Yaml {
        path: PathBuf,
        line: usize,
        field: Option<String>,
        message: String,
    },
    #[error("{path}: not an image map_server reads (PGM or PNG): {message}")]
    Decode { path: PathBuf, message: String },
}

fn at(path: &Path, line: usize, field: Option<&str>, message: &str) -> String {
    let place = if line > 0 {
        format!("{}:{line}", path.display())
    } else {
        path.display().to_string()
    };
    match field {
        Some(f) => format!("{place}: field `{f}`: {message}"),
        None => format!("{place}: {message}"),
    }
}

/// The YAML as written: only the fields map_server reads.
#[derive(Deserialize)]
struct Raw {
    image: String,
    resolution: f64,
    origin: Vec<f64>,
    negate: serde_yaml_ng::Value,
    occupied_thresh: f64,
    free_thresh: f64,
    #[serde(default)]
    mode: Option<String>,
}

/// Parses and checks the YAML `text` of the file at `path`.
pub fn parse_yaml(path: &Path, text: &str) -> Result<MapYaml, MapServerError> {
    let raw: Raw = serde_yaml_ng::from_str(text).map_err(|e| MapServerError::Yaml {
        path: path.to_owned(),
        line: e.location().map_or(0, |l| l.line()),
        field: None,
        message: e.to_string(),
    })?;
    let fail = |field: &str, message: String| MapServerError::Yaml {
        path: path.to_owned(),
        line: line_of(text, field),
        field: Some(field.to_owned()),
        message,
    };
    if raw.image.trim().is_empty() {
        return Err(fail("image", "the image is empty".into()));
    }
    if !(raw.resolution.is_finite() && raw.resolution > 0.0) {
        return Err(fail(
            "resolution",
            format!(
                "{}: metres per pixel must be positive",
                crate::text::fmt_err(raw.resolution)
            ),
        ));
    }
    if raw.origin.len() != 3 {
        return Err(fail(
            "origin",
            format!(
                "{} values: the origin is [x, y, yaw], 3 values",
                raw.origin.len()
            ),
        ));
    }
    if let Some(v) = raw.origin.iter().find(|v| !v.is_finite()) {
        return Err(fail("origin", format!("{v}: must be finite")));
    }
    for (field, v) in [
        ("occupied_thresh", raw.occupied_thresh),
        ("free_thresh", raw.free_thresh),
    ] {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(fail(
                field,
                format!(
                    "{}: a threshold is an occupancy in [0, 1]",
                    crate::text::fmt_err(v)
                ),
            ));
        }
    }
    if raw.free_thresh >= raw.occupied_thresh {
        return Err(fail(
            "free_thresh",
            format!(
                "{} is not below occupied_thresh = {}: the thresholds are out of order",
                raw.free_thresh, raw.occupied_thresh
            ),
        ));
    }
    let mode = match raw.mode.as_deref() {
        None | Some("trinary") => Mode::Trinary,
        Some("scale") => Mode::Scale,
        Some("raw") => Mode::Raw,
        Some(other) => {
            return Err(fail(
                "mode",
                format!("{other:?}: the modes are trinary, scale and raw"),
            ));
        }
    };
    // map_server reads `negate` as an integer (non-zero negates), else as a bool.
    let negate = match &raw.negate {
        serde_yaml_ng::Value::Bool(b) => *b,
        serde_yaml_ng::Value::Number(n) if n.as_i64().is_some() => n.as_i64() != Some(0),
        other => {
            return Err(fail(
                "negate",
                format!("{other:?}: an integer (0 or 1) or a bool"),
            ));
        }
    };
    let image = Path::new(raw.image.trim());
    let image = if image.is_absolute() {
        image.to_owned()
    } else {
        path.parent().unwrap_or(Path::new("")).join(image)
    };
    Ok(MapYaml {
        image,
        resolution: raw.resolution,
        origin: [raw.origin[0], raw.origin[1], raw.origin[2]],
        negate,
        occupied_thresh: raw.occupied_thresh,
        free_thresh: raw.free_thresh,
        mode,
    })
}

/// The 1-based line on which `field` is given as a key in `text`, 0 when not found.
fn line_of(text: &str, field: &str) -> usize {
    text.lines()
        .position(|l| {
            l.trim_start()
                .strip_prefix(field)
                .is_some_and(|rest| rest.trim_start().starts_with(':'))
        })
        .map_or(0, |k| k + 1)
}

/// The occupancy of the image `bytes` (read from `path`) under the YAML's interpretation.
/// The image's size is read from its header first: one over [`MAX_CELLS`] is refused before
/// it is decoded.
pub fn occupancy(path: &Path, bytes: &[u8], yaml: &MapYaml) -> Result<Occupancy, MapServerError> {
    let decode = |e: image::ImageError| MapServerError::Decode {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| MapServerError::Decode {
                path: path.to_owned(),
                message: e.to_string(),
            })
    };
    let (width, height) = reader()?.into_dimensions().map_err(decode)?;
    let cells = width as u64 * height as u64;
    if cells > MAX_CELLS {
        return Err(MapError::TooLarge {
            path: path.to_owned(),
            width,
            height,
            cells,
        }
        .into());
    }
    let img = reader()?.decode().map_err(decode)?;
    let has_alpha = img.color().has_alpha();
    let (w, h) = (width as usize, height as usize);
    // Grey and alpha, 8 bits each, as map_server's image library gives them.
    let mut grey = Vec::with_capacity(w * h);
    let mut opaque = Vec::with_capacity(if has_alpha { w * h } else { 0 });
    let to8 = |v: u16| ((v as u32 + 128) / 257) as u8;
    let luma = |r: f64, g: f64, b: f64| (0.299 * r + 0.587 * g + 0.114 * b).round() as u8;
    use image::DynamicImage as D;
    match &img {
        D::ImageLuma8(i) => grey.extend(i.as_raw().iter().copied()),
        D::ImageLumaA8(i) => {
            for p in i.pixels() {
                grey.push(p.0[0]);
                opaque.push(p.0[1] == 255);
            }
        }
        D::ImageLuma16(i) => grey.extend(i.as_raw().iter().map(|&v| to8(v))),
        D::ImageLumaA16(i) => {
            for p in i.pixels() {
                grey.push(to8(p.0[0]));
                opaque.push(p.0[1] == u16::MAX);
            }
        }
        _ if !has_alpha => {
            for p in img.to_rgb8().pixels() {
                let [r, g, b] = p.0;
                grey.push(luma(r as f64, g as f64, b as f64));
            }
        }
        _ => {
            for p in img.to_rgba16().pixels() {
                let [r, g, b, a] = p.0.map(to8);
                grey.push(luma(r as f64, g as f64, b as f64));
                opaque.push(a == 255 && p.0[3] == u16::MAX);
            }
        }
    }
    let (occ, free) = (yaml.occupied_thresh as f32, yaml.free_thresh as f32);
    let values = grey
        .iter()
        .enumerate()
        .map(|(k, &g)| match yaml.mode {
            Mode::Raw => {
                let v = g as i8;
                if (0..=100).contains(&v) { v } else { -1 }
            }
            Mode::Trinary | Mode::Scale => {
                if has_alpha && !opaque[k] {
                    return -1;
                }
                let mut n = g as f32 / 255.0;
                if !yaml.negate {
                    n = 1.0 - n;
                }
                if n <= free {
                    0
                } else if n >= occ {
                    100
                } else if yaml.mode == Mode::Scale {
                    ((n - free) / (occ - free) * 100.0).round() as i8
                } else {
                    -1
                }
            }
        })
        .collect();
    Ok(Occupancy {
        width: w,
        height: h,
        values,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "image: m.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.5]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    fn yaml(text: &str) -> Result<MapYaml, MapServerError> {
        parse_yaml(Path::new("maps/m.yaml"), text)
    }

    fn pgm(width: usize, pixels: &[u8]) -> Vec<u8> {
        let mut out = format!("P5\n{width} {}\n255\n", pixels.len() / width).into_bytes();
        out.extend_from_slice(pixels);
        out
    }

    #[test]
    fn every_field_is_read_and_the_image_is_relative_to_the_yaml() {
        let y = yaml(YAML).unwrap();
        assert_eq!(y.image, Path::new("maps/m.pgm"));
        assert_eq!(y.resolution, 0.05);
        assert_eq!(y.origin, [-1.0, 2.0, 0.5]);
        assert!(!y.negate);
        assert_eq!((y.occupied_thresh, y.free_thresh), (0.65, 0.196));
        assert_eq!(y.mode, Mode::Trinary);
        let y = yaml(
            &format!("{YAML}mode: scale\nextra: ignored\n").replace("negate: 0", "negate: true"),
        )
        .unwrap();
        assert!(y.negate);
        assert_eq!(y.mode, Mode::Scale);
    }

    #[test]
    fn bad_fields_are_named_with_their_line() {
        let msg = |text: &str| yaml(text).unwrap_err().to_string();
        assert_eq!(
            msg(&YAML.replace("free_thresh: 0.196", "free_thresh: 0.7")),
            "maps/m.yaml:6: field `free_thresh`: 0.7 is not below occupied_thresh = 0.65: the thresholds are out of order"
        );
        assert!(
            msg(&format!("{YAML}mode: ternary\n"))
                .starts_with("maps/m.yaml:7: field `mode`: \"ternary\"")
        );
        assert!(
            msg(&YAML.replace("0.05", "-0.05"))
                .starts_with("maps/m.yaml:2: field `resolution`: -0.05")
        );
        assert!(
            msg(&YAML.replace("[-1.0, 2.0, 0.5]", "[-1.0, 2.0]"))
                .contains(":3: field `origin`: 2 values")
        );
        assert!(msg(&YAML.replace("0.65", "1.5")).contains(":5: field `occupied_thresh`: 1.5"));
        assert!(msg(&YAML.replace("image: m.pgm\n", "")).contains("missing field `image`"));
        assert!(msg("image: [").starts_with("maps/m.yaml:"));
    }

    #[test]
    fn trinary_scale_and_raw_give_map_servers_values() {
        // Grey levels 0 (black), 100, 200, 254 and 255 (white).
        let bytes = pgm(5, &[0, 100, 200, 254, 255]);
        let y = yaml(YAML).unwrap();
        let occ = |y: &MapYaml| occupancy(Path::new("m.pgm"), &bytes, y).unwrap().values;
        // n = 1 - g/255: 1, 0.61, 0.22, 0.004, 0.
        assert_eq!(occ(&y), vec![100, -1, -1, 0, 0]);
        let scale = MapYaml {
            mode: Mode::Scale,
            ..y.clone()
        };
        // (0.608 - 0.196) / (0.65 - 0.196) * 100 = 90.7; (0.216 - 0.196) / 0.454 * 100 = 4.4.
        assert_eq!(occ(&scale), vec![100, 91, 4, 0, 0]);
        let negate = MapYaml {
            negate: true,
            ..y.clone()
        };
        assert_eq!(occ(&negate), vec![0, -1, 100, 100, 100]);
        let raw = MapYaml {
            mode: Mode::Raw,
            ..y
        };
        assert_eq!(occ(&raw), vec![0, 100, -1, -1, -1]);
    }

    #[test]
    fn an_oversized_image_is_refused_from_its_header() {
        // A header claiming 3000 x 2000 pixels, with no pixels after it.
        let bytes = b"P5\n3000 2000\n255\n".to_vec();
        let e = occupancy(Path::new("big.pgm"), &bytes, &yaml(YAML).unwrap()).unwrap_err();
        assert!(
            matches!(
                e,
                MapServerError::Map(MapError::TooLarge {
                    cells: 6_000_000,
                    ..
                })
            ),
            "{e}"
        );
    }
}
