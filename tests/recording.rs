//! Recordings: the real Rerun CLI accepts them, and the Rerun Python SDK reads back the
//! robot positions the simulator reported.

mod common;

use std::process::Command;

use common::*;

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
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("obstacle_field.rrd");
    let world = gamenav::world::load(&root().join("worlds/obstacle_field.ron")).unwrap();
    let step = 37;
    let mut cap = Capture {
        step,
        positions: None,
    };
    let s = gamenav::run_world(world, Some(80), Some(&rrd), &mut [&mut cap]).unwrap();
    assert_eq!(s.steps, 80);
    assert!(rrd.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "temporary file left beside the recording");

    let verify = Command::new(&tools.rerun)
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .expect("rerun runs");
    assert!(
        verify.status.success(),
        "rerun rrd verify failed: {}{}",
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );

    let out = Command::new(&tools.python)
        .args(["-c", READBACK])
        .arg(&rrd)
        .arg(step.to_string())
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "readback failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let recorded: Vec<[f64; 2]> = serde_json_lite(&String::from_utf8_lossy(&out.stdout));
    let expected = cap.positions.expect("frame captured");
    assert_eq!(recorded.len(), expected.len());
    for (r, e) in recorded.iter().zip(&expected) {
        // The recording stores f32.
        assert!(
            (r[0] - e.x).abs() < 1e-5 && (r[1] - e.y).abs() < 1e-5,
            "recorded {r:?} vs simulated {e:?}"
        );
    }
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
