//! The examples run as a user runs them, and do what they say.

mod common;

use std::path::PathBuf;
use std::process::Command;

/// An example's binary, built as a user builds it (`cargo build --example NAME`, in the
/// profile the tests were built in; `cargo test --all-targets` builds examples only as test
/// harnesses).
fn example(name: &str) -> Command {
    let exe = std::env::current_exe().expect("the test binary's path");
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile>/deps");
    let release = dir.file_name().is_some_and(|p| p == "release");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut build = Command::new(cargo);
    build
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["build", "--quiet", "--example", name]);
    if release {
        build.arg("--release");
    }
    let status = build.status().expect("cargo runs");
    assert!(status.success(), "cargo build --example {name} failed");
    let path: PathBuf = dir.join("examples").join(name);
    assert!(path.exists(), "{} not built", path.display());
    Command::new(path)
}

fn output_of(cmd: &mut Command) -> String {
    let out = cmd.output().expect("the example runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "the example failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn world(name: &str) -> String {
    format!("{}/worlds/{name}.ron", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn minimal_runs_a_world_and_prints_its_summary() {
    let out = output_of(example("minimal").arg(world("obstacle_field")));
    assert!(
        out.contains("world            obstacle_field (12 robots)"),
        "{out}"
    );
    assert!(out.contains("goal             reached at step"), "{out}");
    assert!(out.contains("ended            goal reached"), "{out}");
    assert!(out.contains("trajectory hash"), "{out}");
}

#[test]
fn observer_writes_one_csv_row_per_frame() {
    let dir = common::tempdir().unwrap();
    let csv = dir.path().join("nn.csv");
    let out = output_of(example("observer").arg(world("obstacle_field")).arg(&csv));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("step,time,mean_nearest,min_nearest,share_at_R")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    // Frame 0 and every step after it, in order.
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[0], k as f64);
        assert!(
            r[2] > 0.0 && r[3] > 0.0 && (0.0..=1.0).contains(&r[4]),
            "{r:?}"
        );
        // No two robots closer than a diameter (0.5 m) less the contact tolerance.
        assert!(r[3] > 0.45, "row {k}: nearest neighbour {} m", r[3]);
    }
    assert!(out.contains(&format!("wrote {} rows", rows.len())), "{out}");
    assert!(rows.len() > 100);
}

#[test]
fn custom_controller_is_recorded_and_evaluated_beside_the_game() {
    let dir = common::tempdir().unwrap();
    let out = output_of(
        example("custom_controller")
            .args(["--runs", "2", "--out"])
            .arg(dir.path()),
    );
    // The single run: its summary shows what the method reports and nothing it does not
    // (a potential field plays no game), and its recording is in place.
    assert!(
        out.contains("world            obstacle_field (12 robots)"),
        "{out}"
    );
    assert!(!out.contains("games            "), "a games line: {out}");
    assert!(dir.path().join("obstacle_field.rrd").exists());
    // The evaluation: both configurations on every paper world, in the same tables.
    let runs = std::fs::read_to_string(dir.path().join("eval/runs.csv")).unwrap();
    for world in ["obstacle_field", "area_obstacles", "dynamic_goal"] {
        for method in ["game", "potential-field"] {
            let n = runs
                .lines()
                .filter(|l| {
                    l.starts_with(&format!("{world},")) && l.split(',').nth(2) == Some(method)
                })
                .count();
            assert_eq!(n, 2, "{world} {method}: {runs}");
        }
    }
    // Paired instances: instance k of a world starts the same for both (same world rows
    // instance column), and the table lists both.
    let summary = std::fs::read_to_string(dir.path().join("eval/summary.md")).unwrap();
    assert!(summary.contains("| game | 2 |"), "{summary}");
    assert!(summary.contains("| potential-field | 2 |"), "{summary}");
    assert!(out.contains("| potential-field | 2 |"), "{out}");
    assert!(dir.path().join("eval/figures/obstacle_field.png").exists());
}

#[test]
fn step_by_step_drives_robot_0_among_game_robots_and_prints_the_team_every_50_steps() {
    let out = output_of(
        example("step_by_step")
            .arg(world("obstacle_field"))
            .arg("300"),
    );
    assert!(
        out.contains("12 robots, controller game, robot 0 driven towards"),
        "{out}"
    );
    // One row every 50 steps: step, time, robot 0's position and distance to its target,
    // cohesion, connectivity, robots arrived, contacts.
    let rows: Vec<Vec<f64>> = out
        .lines()
        .filter_map(|l| {
            l.split_whitespace()
                .map(|x| x.parse::<f64>().ok())
                .collect::<Option<Vec<f64>>>()
        })
        .collect();
    assert_eq!(
        rows.iter().map(|r| r[0] as u64).collect::<Vec<_>>(),
        [50, 100, 150, 200, 250, 300],
        "{out}"
    );
    for r in &rows {
        assert_eq!(r.len(), 9, "{r:?}");
        assert!(r.iter().all(|x| x.is_finite()), "{r:?}");
        assert!((0.0..=100.0).contains(&r[6]), "connectivity {r:?}");
    }
    // Robot 0 closes on its target, 3 m away at the start.
    let to_target: Vec<f64> = rows.iter().map(|r| r[4]).collect();
    assert!(
        to_target[0] < 3.0 && *to_target.last().unwrap() < 0.3,
        "{out}"
    );
    assert!(out.contains("ended: step limit at step 300"), "{out}");
}

#[test]
fn custom_metric_reaches_the_summary_the_recording_and_runs_csv() {
    let dir = common::tempdir().unwrap();
    let out = output_of(
        example("custom_metric")
            .args(["--runs", "2", "--out"])
            .arg(dir.path()),
    );
    // The summary's metric table has the spread's line (final, mean).
    let line = out
        .lines()
        .find(|l| l.trim_start().starts_with("spread "))
        .unwrap_or_else(|| panic!("no spread line: {out}"));
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    assert!(v.len() == 2 && v.iter().all(|x| *x > 0.0), "{line}");
    // runs.csv: the two columns at the end, a value in every row.
    let runs = std::fs::read_to_string(dir.path().join("eval/runs.csv")).unwrap();
    let mut lines = runs.lines();
    let header = lines.next().unwrap();
    assert!(header.ends_with(",spread_final,spread_mean"), "{header}");
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 3 * 2 * 2);
    for r in rows {
        let last: f64 = r.rsplit(',').next().unwrap().parse().unwrap();
        assert!(last > 0.0, "{r}");
    }
    // curves.csv: the spread's mean (positive) inside its interval in every row.
    let curves = std::fs::read_to_string(dir.path().join("eval/curves.csv")).unwrap();
    let mut lines = curves.lines();
    let header = lines.next().unwrap();
    assert!(
        header.ends_with(",spread_mean,spread_ci_low,spread_ci_high"),
        "{header}"
    );
    for r in lines {
        // (ci_high, ci_low, mean)
        let v: Vec<f64> = r.rsplit(',').take(3).map(|x| x.parse().unwrap()).collect();
        assert!(v[2] > 0.0 && v[1] <= v[2] && v[2] <= v[0], "{r}");
    }
    // The recording: one spread value per frame under metrics/user/spread.
    let rrd = dir.path().join("obstacle_field.rrd");
    let Some(tools) = common::rerun_tools() else {
        return;
    };
    let frames = tools.entity_rows(&rrd, "/metrics/user/spread") as usize;
    let steps: usize = out
        .lines()
        .find_map(|l| l.strip_prefix("steps            "))
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no steps line: {out}"));
    assert_eq!(frames, steps + 1, "{out}");
}

#[test]
fn the_readme_s_controller_runs_to_the_goal() {
    let out = output_of(example("readme_controller").current_dir(env!("CARGO_MANIFEST_DIR")));
    assert!(out.contains("goal             reached at step"), "{out}");
    assert!(
        out.contains("world            obstacle_field (12 robots)"),
        "{out}"
    );
}
