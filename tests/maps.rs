//! ROS map_server maps read through their YAML: the cells against the image read by hand,
//! every image form map_server takes, a turned map, bad maps through the CLI, and the real
//! Nav2 worlds run with the game and ORCA.

mod common;

use std::path::{Path, PathBuf};

use gamenav::geom::{Shape, Vec2, v2};
use gamenav::world::map::{Grid, rasterise};

/// A PGM read by hand (P5 binary or P2 ASCII, 8 or 16 bits): width, height, maxval and the
/// samples, row 0 at the top.
fn read_pgm(bytes: &[u8]) -> (usize, usize, u32, Vec<u32>) {
    // The header's four tokens, '#' comments skipped; one whitespace byte before P5 data.
    let mut tokens = Vec::new();
    let mut k = 0;
    while tokens.len() < 4 {
        match bytes[k] {
            b'#' => {
                while bytes[k] != b'\n' {
                    k += 1;
                }
            }
            b if b.is_ascii_whitespace() => k += 1,
            _ => {
                let start = k;
                while !bytes[k].is_ascii_whitespace() {
                    k += 1;
                }
                tokens.push(String::from_utf8(bytes[start..k].to_vec()).unwrap());
            }
        }
    }
    let (w, h, max): (usize, usize, u32) = (
        tokens[1].parse().unwrap(),
        tokens[2].parse().unwrap(),
        tokens[3].parse().unwrap(),
    );
    let samples: Vec<u32> = match tokens[0].as_str() {
        "P5" if max < 256 => bytes[k + 1..k + 1 + w * h]
            .iter()
            .map(|&b| b as u32)
            .collect(),
        "P5" => bytes[k + 1..k + 1 + 2 * w * h]
            .chunks(2)
            .map(|b| (b[0] as u32) << 8 | b[1] as u32)
            .collect(),
        "P2" => std::str::from_utf8(&bytes[k..])
            .unwrap()
            .split_ascii_whitespace()
            .map(|t| t.parse().unwrap())
            .collect(),
        other => panic!("not a PGM: {other}"),
    };
    assert_eq!(samples.len(), w * h);
    (w, h, max, samples)
}

/// The cells of TurtleBot3's map by map_server's trinary rule, applied here by hand:
/// occupancy n = 1 - g / 255 (negate 0); occupied when n >= 0.65, free when n <= 0.196
/// (its YAML's thresholds), unknown between.
fn turtlebot3_cells() -> (usize, usize, Vec<bool>, Vec<bool>) {
    let bytes = std::fs::read(common::root().join("worlds/maps/turtlebot3/map.pgm")).unwrap();
    let (w, h, max, samples) = read_pgm(&bytes);
    assert_eq!((w, h, max), (384, 384, 255));
    let n: Vec<f32> = samples.iter().map(|&g| 1.0 - g as f32 / 255.0).collect();
    let occupied = n.iter().map(|&n| n >= 0.65).collect();
    let unknown = n.iter().map(|&n| n > 0.196 && n < 0.65).collect();
    (w, h, occupied, unknown)
}

/// A world with one map obstacle `map` (the text inside `Map(...)`), the robot at `start`.
fn world_text(map: &str, start: Vec2) -> String {
    format!(
        r#"World(
    name: "m",
    seed: 1,
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 20),
    team: (start: Positions([({}, {})]), radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0),
    goal: Fixed(({}, {})),
    reach_threshold: 0.5,
    obstacles: [Map({map})],
    controller: (alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6, sensing_distance: 3.5),
)"#,
        start.x,
        start.y,
        start.x + 0.5,
        start.y,
    )
}

/// A point of TurtleBot3's map with free cells 0.4 m around it and 1.5 m east: found in the
/// cells read by hand, not in gamenav's.
fn free_point(w: usize, h: usize, obstacle: &[bool]) -> Vec2 {
    for r in 10..h - 10 {
        for c in 10..w - 40 {
            let clear = (r - 8..r + 8).all(|rr| (c - 8..c + 30).all(|cc| !obstacle[rr * w + cc]));
            if clear {
                return v2(
                    -10.0 + (c as f64 + 0.5) * 0.05,
                    -10.0 + (h - r) as f64 * 0.05,
                );
            }
        }
    }
    panic!("no free point");
}

fn load(dir: &Path, name: &str, text: &str) -> gamenav::world::World {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    gamenav::world::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn cells(world: &gamenav::world::World, w: usize, h: usize) -> Grid {
    assert!(
        world
            .obstacles
            .iter()
            .all(|o| matches!(o, Shape::Block { .. }))
    );
    rasterise(&world.obstacles, w, h, 0.05, v2(-10.0, -10.0))
}

fn yaml_path() -> PathBuf {
    common::root().join("worlds/maps/turtlebot3/map.yaml")
}

#[test]
fn the_turtlebot3_map_is_read_through_its_yaml_as_map_server_reads_it() {
    let (w, h, occupied, unknown) = turtlebot3_cells();
    let both: Vec<bool> = occupied
        .iter()
        .zip(&unknown)
        .map(|(o, u)| *o || *u)
        .collect();
    assert!(occupied.iter().filter(|o| **o).count() > 500);
    assert!(unknown.iter().filter(|u| **u).count() > 100_000);
    let dir = common::tempdir().unwrap();
    let start = free_point(w, h, &both);
    let yaml = yaml_path();
    // Unknown cells free: the obstacles are the occupied cells.
    let free = load(
        dir.path(),
        "free.ron",
        &world_text(&format!("yaml: {:?}, unknown: Free", yaml), start),
    );
    assert_eq!(cells(&free, w, h).occupied, occupied);
    // By default unknown cells are obstacles too.
    let default = load(
        dir.path(),
        "default.ron",
        &world_text(&format!("yaml: {:?}", yaml), start),
    );
    assert_eq!(cells(&default, w, h).occupied, both);
    let layer = &default.maps[0];
    assert_eq!(layer.unknown, unknown);
    assert_eq!(
        (layer.origin, layer.yaw, layer.resolution),
        (v2(-10.0, -10.0), 0.0, 0.05)
    );
    // Both files are what the world read (their hashes guard --resume and --reproduce).
    let read: Vec<&Path> = default.files.iter().map(|f| f.path.as_path()).collect();
    assert_eq!(read, [yaml.as_path(), yaml.with_extension("pgm").as_path()]);

    // The same map as an inverted image with `negate: 1`, as a 16-bit P5, an ASCII P2 and a
    // grey PNG: the same cells.
    let bytes = std::fs::read(yaml.with_extension("pgm")).unwrap();
    let (_, _, _, g) = read_pgm(&bytes);
    let header = |magic: &str, max: u32| format!("{magic}\n{w} {h}\n{max}\n").into_bytes();
    let text = std::fs::read_to_string(&yaml).unwrap();
    let variants: Vec<(&str, Vec<u8>, String)> = vec![
        (
            "inverted.pgm",
            [
                header("P5", 255),
                g.iter().map(|&v| 255 - v as u8).collect(),
            ]
            .concat(),
            text.replace("negate: 0", "negate: 1"),
        ),
        (
            "sixteen.pgm",
            [
                header("P5", 65535),
                g.iter()
                    .flat_map(|&v| ((v * 257) as u16).to_be_bytes())
                    .collect(),
            ]
            .concat(),
            text.clone(),
        ),
        (
            "ascii.pgm",
            [
                header("P2", 255),
                g.chunks(w)
                    .map(|row| {
                        row.iter()
                            .map(|v| v.to_string())
                            .collect::<Vec<_>>()
                            .join(" ")
                    })
                    .collect::<Vec<_>>()
                    .join("\n")
                    .into_bytes(),
            ]
            .concat(),
            text.clone(),
        ),
        ("grey.png", Vec::new(), text.clone()),
    ];
    for (image, data, yaml_text) in variants {
        let image_path = dir.path().join(image);
        if image.ends_with(".png") {
            common::write_png(&image_path, w as u32, h as u32, |c, r| {
                g[r as usize * w + c as usize] as u8
            });
        } else {
            std::fs::write(&image_path, data).unwrap();
        }
        let yaml_file = dir.path().join(format!("{image}.yaml"));
        std::fs::write(&yaml_file, yaml_text.replace("map.pgm", image)).unwrap();
        let world = load(
            dir.path(),
            &format!("{image}.ron"),
            &world_text(&format!("yaml: \"{image}.yaml\""), start),
        );
        assert_eq!(cells(&world, w, h).occupied, both, "{image}");
    }
}

#[test]
fn colour_and_alpha_follow_map_servers_rules() {
    let dir = common::tempdir().unwrap();
    // An RGBA PNG, 4 x 1: black, white, half-transparent black, red (luma 76: n = 0.70).
    let px: [[u8; 4]; 4] = [
        [0, 0, 0, 255],
        [255, 255, 255, 255],
        [0, 0, 0, 128],
        [255, 0, 0, 255],
    ];
    let file = std::fs::File::create(dir.path().join("c.png")).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), 4, 1);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().unwrap();
    wr.write_image_data(px.as_flattened()).unwrap();
    wr.finish().unwrap();
    let yaml = "image: c.png\nresolution: 1.0\norigin: [10.0, 10.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n";
    for (mode, unknown, expected) in [
        ("trinary", "Free", [true, false, false, true]),
        ("trinary", "Obstacle", [true, false, true, true]),
        ("scale", "Free", [true, false, false, true]),
    ] {
        std::fs::write(dir.path().join("c.yaml"), format!("{yaml}mode: {mode}\n")).unwrap();
        let w = load(
            dir.path(),
            "c.ron",
            &world_text(
                &format!("yaml: \"c.yaml\", unknown: {unknown}"),
                v2(0.0, 0.0),
            ),
        );
        let grid = rasterise(&w.obstacles, 4, 1, 1.0, v2(10.0, 10.0));
        assert_eq!(grid.occupied, expected, "{mode}, unknown {unknown}");
        assert_eq!(w.maps[0].unknown, [false, false, true, false], "{mode}");
    }
}

#[test]
fn a_turned_map_turns_its_blocks_about_its_origin() {
    let dir = common::tempdir().unwrap();
    // 4 x 2 cells of 0.5 m; one occupied cell, the bottom row's first, and the top row's
    // last two.
    common::write_png(&dir.path().join("t.png"), 4, 2, |c, r| match (c, r) {
        (0, 1) | (2..=3, 0) => 0,
        _ => 255,
    });
    std::fs::write(
        dir.path().join("t.yaml"),
        "image: t.png\nresolution: 0.5\norigin: [1.0, 2.0, 1.5707963267948966]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
    )
    .unwrap();
    let w = load(
        dir.path(),
        "t.ron",
        &world_text("yaml: \"t.yaml\"", v2(5.0, 5.0)),
    );
    assert_eq!(w.obstacles.len(), 2);
    assert_eq!(w.maps[0].yaw, std::f64::consts::FRAC_PI_2);
    // In the map's frame the bottom-left cell's centre is (0.25, 0.25) and the top-right
    // pair's (1.5, 0.75); turned a quarter about (1, 2): (0.75, 2.25) and (0.25, 3.5).
    let mut centres: Vec<(Vec2, Vec2, f64)> = w
        .obstacles
        .iter()
        .map(|o| match o {
            Shape::Rect {
                center,
                half_extents,
                angle,
            } => (*center, *half_extents, *angle),
            other => panic!("a turned map's block is a rotated rectangle, got {other:?}"),
        })
        .collect();
    centres.sort_by(|a, b| a.0.y.total_cmp(&b.0.y));
    let near = |a: Vec2, b: Vec2| (a - b).norm() < 1e-12;
    assert!(near(centres[0].0, v2(0.75, 2.25)), "{centres:?}");
    assert!(near(centres[1].0, v2(0.25, 3.5)), "{centres:?}");
    assert_eq!(centres[0].1, v2(0.25, 0.25));
    assert_eq!(centres[1].1, v2(0.5, 0.25));
    assert!(centres.iter().all(|c| c.2 == std::f64::consts::FRAC_PI_2));
    // The shapes are where the cells are: inside at a cell's centre, outside beside it.
    assert!(
        w.obstacles
            .iter()
            .any(|o| o.signed_distance(v2(0.75, 2.25)) < 0.0)
    );
    assert!(
        w.obstacles
            .iter()
            .all(|o| o.signed_distance(v2(0.75, 2.75)) > 0.0)
    );
    let check = common::gamenav(["check", dir.path().join("t.ron").to_str().unwrap()]);
    assert_eq!(check.code, Some(0), "{}", check.stderr);
    assert!(
        check.stdout.contains("map 0: 4 x 2 cells at 0.5 m, origin (1, 2), turned 90 deg; 3 obstacle cells in 2 blocks, 2 components"),
        "{}",
        check.stdout
    );
}

/// Bad maps: exit 2, the world file, the obstacle's field and the YAML's file, line and
/// field named, nothing written.
#[test]
fn bad_maps_are_refused_naming_the_file_line_and_field() {
    let dir = common::tempdir().unwrap();
    common::write_png(&dir.path().join("m.png"), 4, 4, |_, _| 255);
    let good = "image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    let world = dir.path().join("w.ron");
    std::fs::write(&world, world_text("yaml: \"m.yaml\"", v2(5.0, 5.0))).unwrap();
    let rrd = dir.path().join("out.rrd");
    let cases: Vec<(String, &str)> = vec![
        (
            good.replace("free_thresh: 0.196", "free_thresh: 0.7"),
            "m.yaml:6: field `free_thresh`: 0.7 is not below occupied_thresh = 0.65: the thresholds are out of order",
        ),
        (
            format!("{good}mode: ternary\n"),
            "m.yaml:7: field `mode`: \"ternary\": the modes are trinary, scale and raw",
        ),
        (
            good.replace("0.05", "-0.05"),
            "m.yaml:2: field `resolution`: -0.05: metres per pixel must be positive",
        ),
        (good.replace("m.png", "gone.png"), "cannot read"),
        (good.replace("image: m.png\n", ""), "missing field `image`"),
        (
            good.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0]"),
            "m.yaml:3: field `origin`: 2 values",
        ),
        (
            good.replace("0.65", "-1"),
            "m.yaml:5: field `occupied_thresh`: -1: a threshold is an occupancy in [0, 1]",
        ),
    ];
    for (yaml, expected) in cases {
        std::fs::write(dir.path().join("m.yaml"), &yaml).unwrap();
        let ran = common::gamenav([
            "run",
            world.to_str().unwrap(),
            "--out",
            rrd.to_str().unwrap(),
        ]);
        assert_eq!(ran.code, Some(2), "{yaml}: {}", ran.stderr);
        assert!(ran.stderr.contains("w.ron"), "{}", ran.stderr);
        assert!(ran.stderr.contains("obstacles[0].yaml"), "{}", ran.stderr);
        assert!(
            ran.stderr.contains(expected),
            "{expected:?} in {}",
            ran.stderr
        );
        assert!(!rrd.exists(), "nothing written");
    }
    // A YAML beside an image's own fields, and a missing YAML.
    std::fs::write(dir.path().join("m.yaml"), good).unwrap();
    for (map, expected) in [
        (
            "yaml: \"m.yaml\", resolution: 0.1",
            "obstacles[0].resolution",
        ),
        ("yaml: \"none.yaml\"", "none.yaml"),
        ("resolution: 0.1, origin: (0, 0)", "obstacles[0].image"),
    ] {
        std::fs::write(&world, world_text(map, v2(5.0, 5.0))).unwrap();
        let ran = common::gamenav(["check", world.to_str().unwrap()]);
        assert_eq!(ran.code, Some(2), "{map}: {}", ran.stderr);
        assert!(
            ran.stderr.contains(expected),
            "{expected:?} in {}",
            ran.stderr
        );
    }
}

/// The Nav2 worlds as committed: their maps read as the images say, every step free of NaN
/// and of overlap with the map, with the game and with ORCA.
#[test]
fn the_nav2_worlds_run_with_the_game_and_orca() {
    for (name, cells, unknown) in [
        ("depot", (604, 307), false),
        ("warehouse", (1006, 1674), true),
    ] {
        let w = gamenav::world::load(&common::root().join(format!("worlds/{name}.ron"))).unwrap();
        let layer = &w.maps[0];
        assert_eq!((layer.grid.width, layer.grid.height), cells);
        // depot's grey (205, n = 0.196) is free under its free_thresh 0.25; warehouse's is
        // unknown under its 0.1.
        assert_eq!(layer.unknown_cells() > 0, unknown, "{name}");
        // Fewer components than blocks, each block in one.
        assert!(layer.components < layer.obstacles.len(), "{name}");
        assert_eq!(w.obstacle_groups.len(), w.obstacles.len());
        for method in ["game", "orca"] {
            let mut inv = common::Invariants::default();
            let method = gamenav::controller::Method::parse(method).unwrap();
            common::run_method(w.clone(), method, 0.1, Some(150), &mut [&mut inv])
                .unwrap_or_else(|e| panic!("{name} {method}: {e}"));
            assert!(inv.frames >= 150, "{name} {method}: {} frames", inv.frames);
            assert!(inv.max_speed_seen > 0.5, "{name} {method}: the team moves");
        }
    }
}
