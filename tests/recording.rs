//! Recordings: the real Rerun CLI accepts them, and the Rerun Python SDK reads back the
//! robot positions the simulator reported.

mod common;

use std::process::Command;

use common::*;

/// What a read-back script printed after `key` on its line (trimmed); panics, showing the
/// output, without one.
fn printed(out: &str, key: &str) -> String {
    out.lines()
        .find_map(|l| l.strip_prefix(key))
        .unwrap_or_else(|| panic!("{key}: {out}"))
        .trim()
        .to_owned()
}

const READBACK: &str = r#"
import sys, json
from rerun.experimental import RrdReader
path, step = sys.argv[1], int(sys.argv[2])
found = []
for chunk in RrdReader(path).stream():
    if chunk.entity_path != "/world/robots" or chunk.is_static:
        continue
    rb = chunk.to_record_batch()
    cols = [n for n in rb.schema.names if n.endswith("Points2D:positions")]
    assert len(cols) == 1, rb.schema.names
    for s, p in zip(rb.column("step").to_pylist(), rb.column(cols[0]).to_pylist()):
        if s == step:
            found.append(p)
assert len(found) == 1, f"{len(found)} rows at step {step}"
print(json.dumps(found[0]))
"#;

#[test]
fn recording_is_valid_and_holds_the_simulated_positions() {
    let Some(tools) = rerun_tools() else { return };
    // 12 robots on one thread; 64 with the spinning helper thread showing the frames (and
    // so calling the recorder) behind the loop.
    let field = gamenav::world::load(&root().join("worlds/obstacle_field.ron")).unwrap();
    let swarm = gamenav::bench::swarm_world(64).unwrap();
    // 50: the team size from which the step takes its helper thread (the schedule's
    // HELPER_FROM, kept inside the crate).
    assert!(swarm.robot_count() >= 50);
    for world in [field, swarm] {
        check_recording(&tools, world);
    }
}

fn check_recording(tools: &common::RerunTools, world: gamenav::world::World) {
    let dir = common::tempdir().unwrap();
    let rrd = dir.path().join("run.rrd");
    let step = 37;
    let mut cap = Capture::at(step);
    let s = record_world(world, Some(80), &rrd, &mut [&mut cap]).unwrap();
    assert_eq!(s.stats.steps, 80);
    assert!(rrd.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "temporary file left beside the recording");

    tools.verify(&rrd);

    let out = tools.python(READBACK, [rrd.as_os_str(), step.to_string().as_ref()]);
    let recorded: Vec<[f64; 2]> = serde_json_lite(&out);
    let expected = cap.positions.expect("frame captured");
    assert_eq!(recorded.len(), expected.len());
    for (r, e) in recorded.iter().zip(&expected) {
        // The recording stores f32.
        assert!(
            (r[0] - e.x).abs() < 1e-5 && (r[1] - e.y).abs() < 1e-5,
            "recorded {r:?} vs simulated {e:?}"
        );
    }

    // Every frame has one row of robots (all of them), and every frame's metrics are in
    // their series, in order, with the values the observers were shown.
    let text = tools.python(EVERY_FRAME, [&rrd]);
    let mut lines = text.lines();
    let robots: Vec<(u64, usize)> = parse_pairs(lines.next().expect("robot rows"));
    let frames: Vec<u64> = cap.metrics.iter().map(|(k, _)| *k).collect();
    assert_eq!(frames, (0..=80).collect::<Vec<u64>>());
    assert_eq!(
        robots,
        frames
            .iter()
            .map(|&k| (k, expected.len()))
            .collect::<Vec<_>>(),
        "robot rows per step"
    );
    for (series, metric) in [
        (
            "connectivity",
            (|m| m.connectivity) as fn(&gamenav::metrics::Metrics) -> f64,
        ),
        ("mean_speed", |m| m.mean_speed),
        ("distance_to_goal/centroid", |m| m.distance_to_goal),
    ] {
        let line = lines.next().expect("a series");
        let (name, rows) = line.split_once(' ').expect("name and rows");
        assert_eq!(name, series);
        let rows: Vec<(u64, f64)> = parse_pairs(rows);
        let shown: Vec<(u64, f64)> = cap.metrics.iter().map(|(k, m)| (*k, metric(m))).collect();
        assert_eq!(rows.len(), shown.len(), "{series}: rows");
        for ((k, r), (j, e)) in rows.iter().zip(&shown) {
            assert_eq!(k, j, "{series}: steps");
            assert!(
                (r - e).abs() <= 1e-12 * e.abs().max(1.0),
                "{series} at {k}: {r} vs {e}"
            );
        }
    }
}

/// Every `/world/robots` row as (step, robots) on one line, then per series
/// `name (step, value) ...` sorted by step.
const EVERY_FRAME: &str = r#"
import sys
from rerun.experimental import RrdReader
path = sys.argv[1]
series = ["connectivity", "mean_speed", "distance_to_goal/centroid"]
robots, values = [], {s: [] for s in series}
for chunk in RrdReader(path).stream():
    if chunk.is_static:
        continue
    rb = chunk.to_record_batch()
    if chunk.entity_path == "/world/robots":
        col = [n for n in rb.schema.names if n.endswith("Points2D:positions")][0]
        for s, p in zip(rb.column("step").to_pylist(), rb.column(col).to_pylist()):
            robots.append((s, len(p)))
    for name in series:
        if chunk.entity_path == "/metrics/" + name:
            col = [n for n in rb.schema.names if n.endswith("Scalars:scalars")][0]
            for s, v in zip(rb.column("step").to_pylist(), rb.column(col).to_pylist()):
                values[name].append((s, v[0]))
print(" ".join(f"{s} {n}" for s, n in sorted(robots)))
for name in series:
    print(name, " ".join(f"{s} {v!r}" for s, v in sorted(values[name])))
"#;

/// Parses whitespace-separated `a b a b ...` into pairs.
fn parse_pairs<A: std::str::FromStr, B: std::str::FromStr>(s: &str) -> Vec<(A, B)>
where
    A::Err: std::fmt::Debug,
    B::Err: std::fmt::Debug,
{
    let t: Vec<&str> = s.split_whitespace().collect();
    assert!(t.len().is_multiple_of(2), "odd count in {s}");
    t.chunks(2)
        .map(|c| (c[0].parse().unwrap(), c[1].parse().unwrap()))
        .collect()
}

/// Parses `[[x, y], ...]`.
fn serde_json_lite(s: &str) -> Vec<[f64; 2]> {
    let nums: Vec<f64> = s
        .split(|c: char| {
            !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e' || c == 'E' || c == '+')
        })
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse()
                .unwrap_or_else(|_| panic!("bad number {t:?} in {s}"))
        })
        .collect();
    assert!(nums.len().is_multiple_of(2), "{s}");
    nums.chunks(2).map(|c| [c[0], c[1]]).collect()
}

const PROPERTIES_AND_COSTS: &str = r#"
import sys
from rerun.experimental import RrdReader
path = sys.argv[1]
spec, goal_costs, strategies = None, [], 0
for chunk in RrdReader(path).stream():
    rb = chunk.to_record_batch()
    if chunk.entity_path == "/__properties/gamenav_run":
        col = [n for n in rb.schema.names if n.endswith(":text")][0]
        spec = rb.column(col).to_pylist()[0][0]
    if chunk.entity_path == "/robots/robot_3/cost/goal":
        col = [n for n in rb.schema.names if n.endswith("Scalars:scalars")][0]
        goal_costs += [v[0] for v in rb.column(col).to_pylist()]
    if chunk.entity_path == "/world/internals/robot_3/strategy" and not chunk.is_static:
        strategies += rb.num_rows
assert spec is not None, "no run properties"
print("SPEC", spec.replace("\n", " "))
print("GOAL_COSTS", len(goal_costs), min(goal_costs), max(goal_costs))
print("STRATEGIES", strategies)
"#;

/// A recording describes its run (world text and hash, instance, method, noise, version,
/// git revision, read back by the Rerun Python SDK), carries a robot's cost-term series,
/// and `run --reproduce` re-runs it to the identical trajectory hash.
#[test]
fn recordings_describe_their_run_and_reproduce_it_exactly() {
    let Some(tools) = rerun_tools() else { return };
    let dir = common::tempdir().unwrap();
    let rrd = dir.path().join("run.rrd");
    let world = root().join("worlds/area_obstacles.ron");
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_gamenav"))
            .args(args)
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let hash = printed(&text, "trajectory hash");
        (text, hash)
    };
    let (_, original) = run(&[
        "run",
        world.to_str().unwrap(),
        "--instance",
        "4",
        "--method",
        "game",
        "--noise",
        "0.05",
        "--steps",
        "120",
        "--out",
        rrd.to_str().unwrap(),
    ]);
    let text = tools.python(PROPERTIES_AND_COSTS, [&rrd]);
    let spec = printed(&text, "SPEC ");
    let world_text = std::fs::read_to_string(&world).unwrap();
    let hash = format!(
        "{:016x}",
        gamenav::summary::Fnv1a::of(world_text.as_bytes())
    );
    for want in [
        "instance: Some(4)".to_owned(),
        "method: \"game\"".to_owned(),
        "noise: 0.05".to_owned(),
        "steps: Some(120)".to_owned(),
        format!("world_hash: \"{hash}\""),
        format!("gamenav_version: \"{}\"", env!("CARGO_PKG_VERSION")),
        "git_revision:".to_owned(),
        "name: \\\"area_obstacles\\\"".to_owned(),
    ] {
        assert!(spec.contains(&want), "run properties lack {want:?}: {spec}");
    }
    let costs = printed(&text, "GOAL_COSTS ");
    let costs: Vec<&str> = costs.split(' ').collect();
    assert_eq!(
        costs[0], "120",
        "one goal-cost value per decision frame: {text}"
    );
    assert!(costs[2].parse::<f64>().unwrap() > 0.0);
    assert!(text.contains("STRATEGIES 120"), "{text}");
    let reproduced = dir.path().join("again.rrd");
    let (_, again) = run(&[
        "run",
        "--reproduce",
        rrd.to_str().unwrap(),
        "--out",
        reproduced.to_str().unwrap(),
    ]);
    assert_eq!(again, original, "--reproduce changed the trajectory");
    // The reproduced recording describes the same run.
    assert_eq!(
        gamenav::record::read_run_spec(&reproduced).unwrap(),
        gamenav::record::read_run_spec(&rrd).unwrap()
    );
    // A recording without the properties is refused cleanly.
    let bare = dir.path().join("bare.rrd");
    let w = gamenav::world::load(&world).unwrap();
    record_world(w, Some(3), &bare, &mut []).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_gamenav"))
        .args(["run", "--reproduce", bare.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no gamenav run properties"));
}

const HEADINGS: &str = r#"
import sys
from rerun.experimental import RrdReader
path = sys.argv[1]
strips, headings, wheels = 0, [], 0
for chunk in RrdReader(path).stream():
    rb = chunk.to_record_batch()
    if chunk.entity_path == "/world/headings" and not chunk.is_static:
        col = [n for n in rb.schema.names if n.endswith("LineStrips2D:strips")][0]
        for row in rb.column(col).to_pylist():
            if row is not None:
                assert all(len(s) == 4 for s in row), row
                strips = max(strips, len(row))
    if chunk.entity_path == "/robots/robot_2/heading_deg":
        col = [n for n in rb.schema.names if n.endswith("Scalars:scalars")][0]
        headings += [v[0] for v in rb.column(col).to_pylist()]
    if chunk.entity_path.startswith("/robots/robot_2/wheels/"):
        wheels += rb.num_rows
print("STRIPS", strips)
print("HEADINGS", len(headings), min(headings), max(headings))
print("WHEELS", wheels)
"#;

/// A differential-drive world's recording draws a heading triangle in every robot and,
/// with the internals layer, plots each robot's heading and wheel speeds.
#[test]
fn a_differential_drive_recording_shows_headings_and_wheels() {
    let Some(tools) = rerun_tools() else { return };
    let dir = common::tempdir().unwrap();
    let rrd = dir.path().join("diff.rrd");
    let mut world = gamenav::world::load(&root().join("worlds/circle_diff_drive.ron")).unwrap();
    world.max_steps = 30;
    let n = world.robot_count();
    record_world(world, None, &rrd, &mut []).unwrap();
    let out = tools.python(HEADINGS, [&rrd]);
    let line = |key: &str| printed(&out, key);
    assert_eq!(line("STRIPS"), n.to_string(), "{out}");
    let h: Vec<f64> = line("HEADINGS")
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(h[0], 30.0, "a heading per frame with decisions: {out}");
    assert!(h[1] >= -180.0 && h[2] <= 180.0, "{out}");
    assert_eq!(line("WHEELS"), "60", "two wheels per frame: {out}");
}

const MAP_IMAGE: &str = r#"
import sys
from rerun.experimental import RrdReader
path, out = sys.argv[1], sys.argv[2]
images, outlines = 0, 0
for chunk in RrdReader(path).stream():
    rb = chunk.to_record_batch()
    if chunk.entity_path == "/world/obstacles/maps/0":
        for name in rb.schema.names:
            if name.endswith("EncodedImage:blob"):
                blob = rb.column(name).to_pylist()[0]
                open(out, "wb").write(bytes(blob[0] if isinstance(blob[0], list) else blob))
                images += 1
            if name.endswith("Transform3D:translation") or name.endswith("Transform3D:scale") or name.endswith("Transform3D:rotation_axis_angle"):
                print(name.split(":")[-1].upper(), *rb.column(name).to_pylist()[0])
    if chunk.entity_path == "/world/obstacles/areas":
        outlines += 1
print("IMAGES", images)
print("OUTLINES", outlines)
"#;

/// A map world's recording draws the map as its own image of filled cells, placed where
/// the cells are: the image's opaque pixels are the map's occupied cells.
#[test]
fn a_map_is_drawn_as_its_filled_cells() {
    let Some(tools) = rerun_tools() else { return };
    let dir = common::tempdir().unwrap();
    let rrd = dir.path().join("map.rrd");
    let png_out = dir.path().join("map.png");
    let world = gamenav::world::load(&root().join("worlds/room_map.ron")).unwrap();
    record_world(world, Some(3), &rrd, &mut []).unwrap();
    let out = tools.python(MAP_IMAGE, [rrd.as_os_str(), png_out.as_os_str()]);
    let line = |key: &str| printed(&out, key);
    assert_eq!(line("IMAGES"), "1", "{out}");
    // Only blocks in this world: no outlines.
    assert_eq!(line("OUTLINES"), "0", "{out}");
    // Pixel (u, v) at x = u 0.05, y = 14 - v 0.05 (280 rows of 0.05 m from the origin).
    assert_eq!(line("TRANSLATION"), "[0.0, 14.0, 0.0]", "{out}");
    assert_eq!(
        line("SCALE"),
        "[0.05000000074505806, -0.05000000074505806, 1.0]",
        "{out}"
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&png_out).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0u8; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut buf).unwrap();
    assert_eq!((frame.width, frame.height), (480, 280));
    assert_eq!(frame.color_type, png::ColorType::Rgba);
    let drawn: Vec<bool> = buf.chunks(4).map(|p| p[3] > 0).collect();
    let grid = gamenav::world::map::read(&root().join("worlds/maps/room_map.png"), 0.65).unwrap();
    assert_eq!(
        drawn, grid.occupied,
        "the drawn cells are the occupied ones"
    );
}

/// The opaque pixels of the map image written to `png_out`, row by row.
fn drawn_cells(png_out: &std::path::Path) -> (u32, u32, Vec<bool>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(png_out).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0u8; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut buf).unwrap();
    assert_eq!(frame.color_type, png::ColorType::Rgba);
    let drawn = buf.chunks(4).map(|p| p[3] == 255).collect();
    (frame.width, frame.height, drawn)
}

/// Nav2's depot (with the game) and warehouse (with ORCA) recorded: `rerun rrd verify`
/// accepts both, each map is drawn as one image at its corner whose opaque pixels are
/// exactly its obstacle cells (occupied and unknown); a turned map's transform carries
/// its yaw.
#[test]
fn map_server_worlds_are_drawn_as_their_maps() {
    let Some(tools) = rerun_tools() else { return };
    let dir = common::tempdir().unwrap();
    for (name, method, top) in [
        ("depot", "game", "[0.0, 15.350000381469727, 0.0]"),
        (
            "warehouse",
            "orca",
            "[-15.100000381469727, 25.219999313354492, 0.0]",
        ),
    ] {
        let rrd = dir.path().join(format!("{name}.rrd"));
        let png_out = dir.path().join(format!("{name}.png"));
        let mut world = gamenav::world::load(&root().join(format!("worlds/{name}.ron"))).unwrap();
        world.method = gamenav::controller::Method::parse(method).unwrap();
        record_world(world.clone(), Some(5), &rrd, &mut []).unwrap();
        tools.verify(&rrd);
        let out = tools.python(MAP_IMAGE, [rrd.as_os_str(), png_out.as_os_str()]);
        let line = |key: &str| printed(&out, key);
        assert_eq!(line("IMAGES"), "1", "{out}");
        assert_eq!(
            line("OUTLINES"),
            "0",
            "{name}: no block drawn as an outline: {out}"
        );
        assert_eq!(line("TRANSLATION"), top, "{name}: {out}");
        let layer = &world.maps[0];
        let (w, h, drawn) = drawn_cells(&png_out);
        assert_eq!(
            (w as usize, h as usize),
            (layer.grid.width, layer.grid.height)
        );
        assert_eq!(
            drawn, layer.grid.occupied,
            "{name}: the opaque pixels are the obstacle cells"
        );
    }
    // A map turned by its origin's yaw: the image turns with it.
    std::fs::write(
        dir.path().join("turned.yaml"),
        "image: turned.png\nresolution: 0.1\norigin: [2.0, 1.0, 0.5]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    common::write_png(&dir.path().join("turned.png"), 20, 10, |c, r| {
        if c == 0 || r == 9 { 0 } else { 255 }
    });
    let world_file = dir.path().join("turned.ron");
    std::fs::write(
        &world_file,
        common::SMALL_WORLD.replace(
            "Point(center: (4.0, 0.5), radius: 0.15),",
            "Map(yaml: \"turned.yaml\"),",
        ),
    )
    .unwrap();
    let world = gamenav::world::load(&world_file).unwrap();
    let rrd = dir.path().join("turned.rrd");
    let png_out = dir.path().join("turned.png.out");
    record_world(world, Some(2), &rrd, &mut []).unwrap();
    tools.verify(&rrd);
    let out = tools.python(MAP_IMAGE, [rrd.as_os_str(), png_out.as_os_str()]);
    let rotation = printed(&out, "ROTATION_AXIS_ANGLE");
    assert_eq!(rotation, "{'axis': [0.0, 0.0, 1.0], 'angle': 0.5}", "{out}");
    // The top-left corner: origin + R(0.5) (0, 1 m).
    let (s, c) = 0.5f64.sin_cos();
    let top = printed(&out, "TRANSLATION");
    let xy: Vec<f64> = top
        .trim_matches(|ch| ch == '[' || ch == ']')
        .split(", ")
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        (xy[0] - (2.0 - s)).abs() < 1e-6 && (xy[1] - (1.0 + c)).abs() < 1e-6,
        "{out}"
    );
}
