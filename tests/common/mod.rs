//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

mod tempdir;
#[allow(unused_imports)]
pub use tempdir::{TempDir, tempdir};

use gamenav::sim::{Flow, Frame, Observer, RunInfo, Simulation};
use gamenav::summary::Summary;
use gamenav::world::World;

/// A finished `gamenav` process: its exit code and output.
pub struct Ran {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

/// Runs the `gamenav` binary with `args` to its end.
pub fn gamenav<S: AsRef<std::ffi::OsStr>>(args: impl IntoIterator<Item = S>) -> Ran {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gamenav"))
        .args(args)
        .output()
        .expect("gamenav runs");
    Ran {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every world file under `worlds/`.
pub fn world_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("worlds"))
        .expect("worlds/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    v.sort();
    v
}

/// Straight at the goal at `speed` m/s, ignoring every robot and obstacle (stopping within
/// 5 cm of it): only the contacts stop it.
pub struct Blind {
    pub speed: f64,
}

impl gamenav::controller::Controller for Blind {
    fn name(&self) -> &str {
        "blind"
    }

    fn decide(
        &self,
        obs: &gamenav::controller::Observation,
        _: &mut dyn rand::RngCore,
    ) -> gamenav::controller::Decision {
        let d = obs.goal - obs.position;
        let v = if d.norm() > 0.05 {
            d / d.norm() * self.speed
        } else {
            d * 0.0
        };
        gamenav::controller::Decision::velocity(v)
    }
}

/// Checks the physical invariants at every frame and counts the frames it saw.
#[derive(Default)]
pub struct Invariants {
    pub frames: u64,
    pub max_speed_seen: f64,
    pub deepest_obstacle_overlap: f64,
    pub deepest_robot_overlap: f64,
}

/// Penetration beyond what rapier's solver lets resting contacts keep, m.
pub const OVERLAP_TOLERANCE: f64 = 0.02;
/// Relative speed tolerance above the speed limit (contacts can push a robot a little).
pub const SPEED_TOLERANCE: f64 = 0.05;

impl Observer for Invariants {
    fn on_frame(&mut self, run: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        let world = run.world;
        self.frames += 1;
        let r = world.team.radius;
        for (i, (p, v)) in f.positions.iter().zip(f.velocities).enumerate() {
            anyhow::ensure!(
                p.x.is_finite() && p.y.is_finite() && v.x.is_finite() && v.y.is_finite(),
                "step {}: robot {i} non-finite: {p:?} {v:?}",
                f.step
            );
            let speed = v.norm();
            self.max_speed_seen = self.max_speed_seen.max(speed);
            anyhow::ensure!(
                speed <= world.team.max_speed * (1.0 + SPEED_TOLERANCE),
                "step {}: robot {i} at {speed} m/s, limit {}",
                f.step,
                world.team.max_speed
            );
            for (k, o) in world.obstacles.iter().enumerate() {
                let overlap = r - o.signed_distance(*p);
                self.deepest_obstacle_overlap = self.deepest_obstacle_overlap.max(overlap);
                anyhow::ensure!(
                    overlap <= OVERLAP_TOLERANCE,
                    "step {}: robot {i} inside obstacle {k} by {overlap} m",
                    f.step
                );
            }
        }
        // Overlaps: all pairs for small teams; for swarms the pairs closer than a diameter
        // through the sensing grid (itself tested against all pairs).
        let close = if f.positions.len() <= 500 {
            None
        } else {
            Some(gamenav::sensing::Neighbours::new(f.positions, 2.0 * r))
        };
        for (i, p) in f.positions.iter().enumerate() {
            let candidates: Vec<usize> = match &close {
                None => (0..i).collect(),
                Some(c) => c
                    .of(i)
                    .iter()
                    .map(|&j| j as usize)
                    .filter(|&j| j < i)
                    .collect(),
            };
            for j in candidates {
                let overlap = 2.0 * r - (p - f.positions[j]).norm();
                self.deepest_robot_overlap = self.deepest_robot_overlap.max(overlap);
                anyhow::ensure!(
                    overlap <= OVERLAP_TOLERANCE,
                    "step {}: robots {j} and {i} overlap by {overlap} m",
                    f.step
                );
            }
        }
        for d in f.decisions {
            anyhow::ensure!(
                d.velocity.x.is_finite() && d.velocity.y.is_finite(),
                "step {}: non-finite target",
                f.step
            );
            anyhow::ensure!(d.velocity.norm() <= world.team.max_speed * (1.0 + 1e-9));
        }
        anyhow::ensure!(f.metrics.cohesion.is_finite() && f.metrics.connectivity.is_finite());
        anyhow::ensure!((0.0..=100.0 + 1e-9).contains(&f.metrics.connectivity));
        Ok(Flow::Continue)
    }
}

/// Records the positions at one chosen frame, and every frame's step and metrics.
pub struct Capture {
    pub step: u64,
    pub positions: Option<Vec<gamenav::geom::Vec2>>,
    pub metrics: Vec<(u64, gamenav::metrics::Metrics)>,
}

impl Capture {
    /// Captures the positions at `step`.
    pub fn at(step: u64) -> Self {
        Self {
            step,
            positions: None,
            metrics: Vec::new(),
        }
    }
}

impl Observer for Capture {
    fn on_frame(&mut self, _: &RunInfo, f: &Frame) -> anyhow::Result<Flow> {
        if f.step == self.step {
            self.positions = Some(f.positions.to_vec());
        }
        self.metrics.push((f.step, f.metrics));
        Ok(Flow::Continue)
    }
}

/// The Rerun tools a test needs: the `rerun` CLI and a Python with the SDK. Looked up in
/// `$GAMENAV_RERUN_VENV`, then `.venv/` at the repository root (what `.ci/run` creates).
pub struct RerunTools {
    pub rerun: PathBuf,
    pub python: PathBuf,
}

impl RerunTools {
    /// Asserts that `rerun rrd verify` accepts the recording at `path`.
    pub fn verify(&self, path: &Path) {
        let v = std::process::Command::new(&self.rerun)
            .args(["rrd", "verify"])
            .arg(path)
            .output()
            .expect("rerun runs");
        assert!(
            v.status.success(),
            "rerun rrd verify {}: {}",
            path.display(),
            String::from_utf8_lossy(&v.stderr)
        );
    }

    /// Rows logged at `entity` (a path such as `/world/lidar`) outside its static data, as
    /// the SDK reads the recording back: one per frame it was logged at.
    pub fn entity_rows(&self, path: &Path, entity: &str) -> u64 {
        let out = self.python(
            r#"
import sys
from rerun.experimental import RrdReader
n = 0
for chunk in RrdReader(sys.argv[1]).stream():
    if chunk.entity_path == sys.argv[2] and not chunk.is_static:
        n += chunk.to_record_batch().num_rows
print(n)
"#,
            [path.as_os_str(), std::ffi::OsStr::new(entity)],
        );
        out.trim().parse().expect("a row count")
    }

    /// Runs `script` with the SDK's Python on `args`; its standard output (the test fails if
    /// the script does).
    pub fn python<A: AsRef<std::ffi::OsStr>>(
        &self,
        script: &str,
        args: impl IntoIterator<Item = A>,
    ) -> String {
        let out = std::process::Command::new(&self.python)
            .args(["-c", script])
            .args(args)
            .output()
            .expect("python runs");
        assert!(
            out.status.success(),
            "the Python script failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }
}

/// Finds the Rerun tools. Under CI (`CI=true`) their absence fails the test; elsewhere the
/// test is skipped with a message saying how to install them.
pub fn rerun_tools() -> Option<RerunTools> {
    let venv = std::env::var_os("GAMENAV_RERUN_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv"));
    let tools = RerunTools {
        rerun: venv.join("bin/rerun"),
        python: venv.join("bin/python"),
    };
    if tools.rerun.exists() && tools.python.exists() {
        return Some(tools);
    }
    let msg = format!(
        "the Rerun SDK is not installed in {} (run `bash .ci/run`, or `python3 -m venv .venv && .venv/bin/pip install rerun-sdk==0.36.3`)",
        venv.display()
    );
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{msg}");
    }
    eprintln!("SKIPPED: {msg}");
    None
}

/// Loads a world file and turns off stopping at the goal, so it runs to its step limit.
pub fn load_to_limit(path: &Path) -> World {
    let mut w = gamenav::world::load(path).expect("world loads");
    w.stop_at_goal = false;
    w
}

/// Runs `world` with its own method for `steps` (its own limit when `None`) with a summary
/// and `observers`; an error if the run fails.
pub fn run_world(
    world: World,
    steps: Option<u64>,
    observers: &mut [&mut dyn Observer],
) -> anyhow::Result<Summary> {
    let method = world.method;
    run_method(world, method, 0.0, steps, observers)
}

/// [`run_world`] with `method` and sensor noise `noise`.
pub fn run_method(
    world: World,
    method: gamenav::controller::Method,
    noise: f64,
    steps: Option<u64>,
    observers: &mut [&mut dyn Observer],
) -> anyhow::Result<Summary> {
    let mut summary = Summary::default();
    let b = Simulation::builder(world)
        .method(method)
        .noise(noise)
        .observer(&mut summary);
    finish(b, steps, observers)?;
    Ok(summary)
}

/// Runs `b` for `steps` (its world's limit when `None`) with `observers` added; an error if
/// the run fails.
fn finish<'o>(
    mut b: gamenav::sim::Builder<'o>,
    steps: Option<u64>,
    observers: &'o mut [&mut dyn Observer],
) -> anyhow::Result<()> {
    if let Some(n) = steps {
        b = b.steps(n);
    }
    for o in observers.iter_mut() {
        b = b.observer(&mut **o);
    }
    b.run()?.ok()?;
    Ok(())
}

/// [`run_world`], recorded to `rrd` with the team size's default layers (the game's
/// internals, estimates included, for teams of up to 100).
pub fn record_world(
    world: World,
    steps: Option<u64>,
    rrd: &Path,
    observers: &mut [&mut dyn Observer],
) -> anyhow::Result<Summary> {
    let options = gamenav::record::RecordOptions::for_team(world.robot_count());
    let mut recorder = gamenav::record::Recorder::create(rrd, &world, &options)?;
    let mut summary = Summary::default();
    let controller = world.method.controller(&world);
    let b = Simulation::builder(world)
        .controller(controller)
        .observer(&mut summary)
        .observer(&mut recorder);
    finish(b, steps, observers)?;
    Ok(summary)
}

/// A small, quick world with randomised instances.
pub const SMALL_WORLD: &str = r#"
World(
    name: "small",
    seed: 5,
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 120),
    team: (
        start: Grid(count: 5, columns: 3, spacing: 1.5, center: (0.0, 0.0)),
        radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
    ),
    goal: Fixed((9.0, 0.0)),
    reach_threshold: 1.0,
    obstacles: [
        Point(center: (4.0, 0.5), radius: 0.15),
        Point(center: (5.5, -1.0), radius: 0.15),
        Square(center: (6.0, 3.0), side: 1.5),
    ],
    controller: (
        alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
        sensing_distance: 3.5,
    ),
    randomize: (
        start_offset: (1.0, 1.0), start_rotation_deg: 20.0, robot_jitter: 0.2,
        obstacle_offset: (0.5, 0.5), obstacle_rotation_deg: 10.0, goal_offset: (1.0, 1.0),
    ),
)
"#;

/// [`SMALL_WORLD`] written as `small.ron` into `dir`.
pub fn small_world(dir: &Path) -> PathBuf {
    let p = dir.join("small.ron");
    std::fs::write(&p, SMALL_WORLD).unwrap();
    p
}

/// Writes a `width` x `height` greyscale PNG whose pixel (c, r) is `grey(c, r)`.
pub fn write_png(path: &Path, width: u32, height: u32, grey: impl Fn(u32, u32) -> u8) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().unwrap();
    let data: Vec<u8> = (0..height)
        .flat_map(|r| (0..width).map(move |c| (c, r)))
        .map(|(c, r)| grey(c, r))
        .collect();
    w.write_image_data(&data).unwrap();
}

/// [`SMALL_WORLD`] with an occupancy map in place of its obstacles, written as
/// `small_map.ron` into `dir` beside its image `small_map.png` (a 2 m square of occupied
/// cells at (4, 2)-(6, 4), 5 cm cells); returns both paths.
pub fn small_map_world(dir: &Path) -> (PathBuf, PathBuf) {
    let png = dir.join("small_map.png");
    write_png(&png, 160, 120, |c, r| {
        // Rows from the top: the image is 6 m high with its origin at (0, -2).
        let (x, y) = (c as f64 * 0.05, 6.0 - 2.0 - (r as f64 + 0.5) * 0.05);
        if (4.0..6.0).contains(&x) && (2.0..4.0).contains(&y) {
            0
        } else {
            255
        }
    });
    let text = SMALL_WORLD
        .replace("name: \"small\"", "name: \"small_map\"")
        .replace(
            "Point(center: (4.0, 0.5), radius: 0.15),\n        Point(center: (5.5, -1.0), radius: 0.15),\n        Square(center: (6.0, 3.0), side: 1.5),",
            "Map(image: \"small_map.png\", resolution: 0.05, origin: (0.0, -2.0), threshold: 0.5),",
        );
    assert!(text.contains("Map(image"), "SMALL_WORLD changed: {text}");
    let p = dir.join("small_map.ron");
    std::fs::write(&p, text).unwrap();
    (p, png)
}

/// Every file under `root`, relative to it, sorted.
pub fn files_under(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, root: &Path, v: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, root, v);
            } else {
                v.push(p.strip_prefix(root).unwrap().to_owned());
            }
        }
    }
    let mut v = vec![];
    walk(root, root, &mut v);
    v.sort();
    v
}

/// The two evaluation directories hold the same files with the same bytes, but the Rerun
/// recordings (whose row ids are fresh on every write), which must not be empty.
pub fn assert_same_files(a: &Path, b: &Path) {
    let files = files_under(a);
    assert_eq!(
        files,
        files_under(b),
        "the directories hold different files"
    );
    for p in files {
        if p.extension().is_some_and(|e| e == "rrd") {
            assert!(std::fs::metadata(b.join(&p)).unwrap().len() > 0);
            continue;
        }
        assert!(
            std::fs::read(a.join(&p)).unwrap() == std::fs::read(b.join(&p)).unwrap(),
            "{} differs",
            p.display()
        );
    }
}

/// Finished runs in an evaluation's journal, counted by its frames (the format of
/// `src/eval/journal.rs`: a magic line, then frames of length, CRC-32 and payload; the
/// first frame is the header).
pub fn journal_runs(dir: &Path) -> usize {
    let Ok(b) = std::fs::read(dir.join("journal.bin")) else {
        return 0;
    };
    let mut at = b"gamenav-journal 1\n".len();
    let mut frames = 0usize;
    while let Some(head) = b.get(at..at + 8) {
        let len = u32::from_le_bytes(head[..4].try_into().unwrap()) as usize;
        if at + 8 + len > b.len() {
            break;
        }
        at += 8 + len;
        frames += 1;
    }
    frames.saturating_sub(1)
}
