//! `--set PATH=VALUE`: every committed world reads back unchanged through the setting's
//! round trip; a set field changes the run, its recording re-runs it exactly, and a bad
//! path or value exits 2 naming both.

mod common;

use std::process::Command;

fn gamenav(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gamenav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("gamenav runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn hash(stdout: &str) -> String {
    stdout
        .lines()
        .find_map(|l| l.strip_prefix("trajectory hash"))
        .unwrap_or_else(|| panic!("no trajectory hash in {stdout}"))
        .trim()
        .to_owned()
}

#[test]
fn every_world_reads_back_unchanged_through_a_setting() {
    let mut seen = 0;
    for path in common::world_files() {
        let text = std::fs::read_to_string(&path).unwrap();
        let before = gamenav::world::parse(&text, &path).unwrap();
        let tau = before.game.tau;
        // Setting a field to the value it has is the world itself.
        let same =
            gamenav::world::set::apply_to_text(&text, &path, &[("controller.tau".into(), tau)])
                .unwrap();
        let after = gamenav::world::parse(&same, &path).unwrap();
        assert_eq!(
            format!("{before:?}"),
            format!("{after:?}"),
            "{}",
            path.display()
        );
        seen += 1;
    }
    assert!(seen >= 8, "{seen} worlds");
}

#[test]
fn a_set_field_changes_the_run_and_its_recording_reproduces_it() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("set.rrd");
    let (code, plain, err) = gamenav(&["run", "--steps", "40", "--no-record"]);
    assert_eq!(code, Some(0), "{err}");
    let (code, same, err) = gamenav(&[
        "run",
        "--steps",
        "40",
        "--no-record",
        "--set",
        "controller.tau=0.6",
    ]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        hash(&plain),
        hash(&same),
        "the world's own value changes nothing"
    );
    let (code, set, err) = gamenav(&[
        "run",
        "--steps",
        "40",
        "--set",
        "controller.tau=0.75",
        "--set",
        "team.max_acceleration=2",
        "--out",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    assert_ne!(hash(&plain), hash(&set));
    let (code, again, err) = gamenav(&["run", "--reproduce", rrd.to_str().unwrap(), "--no-record"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        hash(&set),
        hash(&again),
        "the recording carries the changed world"
    );
    let (code, _, err) = gamenav(&[
        "check",
        "--set",
        "controller.alpha=0.05",
        "worlds/blocks.ron",
    ]);
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn a_bad_setting_exits_2_naming_the_field_and_the_value() {
    let cases: [(&str, &str); 6] = [
        (
            "controller.taux=1",
            "--set controller.taux=1: no such field",
        ),
        (
            "controller.method=1",
            "--set controller.method=1: not a numeric field",
        ),
        (
            "controller.tau=-1",
            "field `controller.tau`: must be zero or positive, got -1 (with --set controller.tau=-1)",
        ),
        (
            "simulation.max_steps=0.5",
            "--set simulation.max_steps=0.5: takes a whole number",
        ),
        (
            "controller.tau=0.6,0.7",
            "--set controller.tau: one value here, got 2",
        ),
        ("controller.tau=big", "\"big\" is not a finite number"),
    ];
    for (setting, why) in cases {
        let (code, _, err) = gamenav(&["run", "--no-record", "--set", setting]);
        assert_eq!(code, Some(2), "{setting}: {err}");
        assert!(err.contains(why), "{setting}: {err}");
    }
}
