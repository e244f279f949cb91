//! The command line: bad world files give exit code 2 and a message naming the file and the
//! line and column or the field, without a panic and without leaving a recording behind.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn gamenav(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gamenav"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("gamenav starts")
}

fn good_world() -> String {
    std::fs::read_to_string(common::root().join("worlds/obstacle_field.ron")).unwrap()
}

/// (case name, file text, what the message must contain)
fn bad_cases() -> Vec<(&'static str, String, Vec<&'static str>)> {
    let good = good_world();
    vec![
        (
            "syntax error",
            good.replacen("max_steps: 900,", "max_steps: 900,,", 1),
            vec!["bad.ron:", ":"],
        ),
        (
            "wrong type",
            good.replacen("radius: 0.25,", "radius: \"big\",", 1),
            vec!["bad.ron:"],
        ),
        (
            "unknown field",
            good.replacen("mass: 5.0,", "mass: 5.0,\n        colour: 3,", 1),
            vec!["bad.ron:", "colour"],
        ),
        (
            "missing field",
            good.replacen("        mass: 5.0,\n", "", 1),
            vec!["bad.ron:", "mass"],
        ),
        (
            "negative radius",
            good.replacen("radius: 0.25,", "radius: -0.25,", 1),
            vec!["bad.ron", "team.radius", "-0.25"],
        ),
        (
            "NaN",
            good.replacen("beta1: 1.0,", "beta1: NaN,", 1),
            vec!["bad.ron", "controller.beta1", "NaN"],
        ),
        (
            "empty team",
            good.replacen(
                "Grid(count: 12, columns: 4, spacing: 1.5, center: (0.0, 0.0))",
                "Positions([])",
                1,
            ),
            vec!["bad.ron", "team.start", "empty"],
        ),
        (
            "overlapping robots",
            good.replacen("spacing: 1.5", "spacing: 0.3", 1),
            vec!["bad.ron", "team.start", "overlap"],
        ),
        (
            "control period not a multiple",
            good.replacen("control_period: 0.1,", "control_period: 0.03,", 1),
            vec!["bad.ron", "simulation.control_period"],
        ),
        (
            "binary",
            String::from_utf8_lossy(&[0u8, 159, 146, 150, 255, 1, 2]).into_owned(),
            vec!["bad.ron:"],
        ),
        ("empty file", String::new(), vec!["bad.ron:"]),
    ]
}

#[test]
fn bad_world_files_are_rejected_cleanly() {
    for (name, text, needles) in bad_cases() {
        for cmd in ["check", "run"] {
            let dir = common::tempdir().unwrap();
            std::fs::write(dir.path().join("bad.ron"), &text).unwrap();
            let out = gamenav(
                &[cmd, "bad.ron", "--out", "out/rec.rrd"][..if cmd == "run" { 4 } else { 2 }],
                dir.path(),
            );
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} ({cmd}): {stderr}");
            assert!(
                !stderr.contains("panicked"),
                "{name} ({cmd}) panicked: {stderr}"
            );
            for n in &needles {
                assert!(
                    stderr.contains(n),
                    "{name} ({cmd}): message lacks {n:?}: {stderr}"
                );
            }
            // Nothing but the bad file itself is left in the directory.
            let left: Vec<_> = walk(dir.path());
            assert_eq!(
                left,
                vec![dir.path().join("bad.ron")],
                "{name} ({cmd}) left files"
            );
        }
    }
}

#[test]
fn syntax_errors_name_line_and_column() {
    let dir = common::tempdir().unwrap();
    let good = good_world();
    let line = good.lines().position(|l| l.contains("max_steps")).unwrap() + 1;
    std::fs::write(
        dir.path().join("bad.ron"),
        good.replacen("max_steps: 900,", "max_steps: 900,,", 1),
    )
    .unwrap();
    let out = gamenav(&["check", "bad.ron"], dir.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("bad.ron:{line}:")),
        "expected line {line}: {stderr}"
    );
}

#[test]
fn missing_file_is_bad_input() {
    let dir = common::tempdir().unwrap();
    for cmd in ["check", "run"] {
        let out = gamenav(&[cmd, "nowhere.ron"], dir.path());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains("nowhere.ron"), "{stderr}");
        assert!(walk(dir.path()).is_empty(), "left files behind");
    }
}

#[test]
fn bad_arguments_exit_2_and_help_exits_0() {
    let dir = common::tempdir().unwrap();
    assert_eq!(
        gamenav(&["run", "--steps", "zero"], dir.path())
            .status
            .code(),
        Some(2)
    );
    assert_eq!(gamenav(&["frobnicate"], dir.path()).status.code(), Some(2));
    let help = gamenav(&["run", "--help"], dir.path());
    assert_eq!(help.status.code(), Some(0));
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("--no-record") && text.contains("worlds/obstacle_field.ron"));
}

#[test]
fn check_describes_a_good_world() {
    let out = gamenav(&["check", "worlds/area_obstacles.ron"], &common::root());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("12 robots") && stdout.contains("4 (0 points, 4 squares"),
        "{stdout}"
    );
}

#[test]
fn run_prints_a_summary_and_writes_the_recording() {
    let dir = common::tempdir().unwrap();
    let world = common::root().join("worlds/obstacle_field.ron");
    let out = gamenav(
        &[
            "run",
            world.to_str().unwrap(),
            "--steps",
            "30",
            "--out",
            "rec/x.rrd",
        ],
        dir.path(),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for needle in [
        "steps            30",
        "goal ",
        "cohesion",
        "contacts",
        "iterations mean",
    ] {
        assert!(
            stdout.contains(needle),
            "summary lacks {needle:?}: {stdout}"
        );
    }
    let files = walk(dir.path());
    assert_eq!(
        files,
        vec![dir.path().join("rec/x.rrd")],
        "only the final recording"
    );
    assert!(std::fs::metadata(&files[0]).unwrap().len() > 1000);
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = vec![];
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// `gamenav bench` measures every size it is given, three variants each, and leaves no
/// recording behind; `--world-text` prints a world that `check` accepts.
#[test]
fn bench_reports_every_size_and_cleans_up() {
    let dir = common::tempdir().unwrap();
    let scratch = dir.path().join("scratch");
    let out = gamenav(
        &[
            "bench",
            "--robots",
            "20,120",
            "--seconds",
            "1",
            "--repeats",
            "1",
            "--drive",
            "holonomic,diff-drive",
            "--sensing",
            "range,occlusion-robots",
            "--scratch",
            scratch.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| l.starts_with("| 20 ") || l.starts_with("| 120 "))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    // Each size with each drive and each sensing, side by side.
    assert_eq!(rows.len(), 8, "{text}");
    let variants: Vec<(&str, &str)> = rows.iter().map(|r| (r[3], r[4])).collect();
    let one_size = [
        ("holonomic", "range"),
        ("holonomic", "occlusion-robots"),
        ("diff-drive", "range"),
        ("diff-drive", "occlusion-robots"),
    ];
    assert_eq!(variants, [one_size, one_size].concat(), "{text}");
    for row in &rows {
        // physics, full and recorded real-time factors, and bytes per robot per frame.
        for col in [5, 6, 7, 11] {
            let x: f64 = row[col].parse().unwrap_or_else(|_| panic!("{row:?}"));
            assert!(x.is_finite() && x > 0.0, "{row:?}");
        }
        let ratio: f64 = row[9].parse().unwrap();
        assert!(ratio.is_finite() && ratio > 0.0, "{row:?}");
    }
    assert_eq!(
        std::fs::read_dir(&scratch).unwrap().count(),
        0,
        "recordings left behind"
    );
    let world = gamenav(&["bench", "--world-text", "300"], dir.path());
    assert!(world.status.success());
    std::fs::write(dir.path().join("swarm.ron"), &world.stdout).unwrap();
    let check = gamenav(&["check", "swarm.ron"], dir.path());
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(String::from_utf8_lossy(&check.stdout).contains("300 robots"));
}
