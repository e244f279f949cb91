"""examples/python/: each script runs and says what it did."""

import subprocess
import sys

from conftest import ROOT

EXAMPLES = ROOT / "examples" / "python"


def run(script, *args):
    out = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_cohesion_plot_writes_its_figure(tmp_path):
    png = tmp_path / "cohesion.png"
    out = run("cohesion_plot.py", "--out", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "game" in out and "orca" in out and "mean cohesion" in out


def test_random_policy_runs_an_episode():
    out = run("random_policy.py", "--steps", "50", "--seed", "3")
    assert "instance 3, 50 steps" in out and "return per robot" in out


def test_custom_controller_records_its_run(tmp_path):
    rrd = tmp_path / "pf.rrd"
    out = run("custom_controller.py", "--record", str(rrd))
    assert "trajectory hash" in out
    assert rrd.read_bytes()[:3] == b"RRF"


def test_the_readmes_five_lines_run_as_shown():
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## From Python"):]
    block = section[section.index("```python\n") + len("```python\n"):]
    block = block[:block.index("```")]
    assert len(block.strip().splitlines()) == 5
    out = subprocess.run([sys.executable, "-c", block], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    h, shape, cohesion = out.stdout.split(maxsplit=2)
    assert len(h) == 16 and shape.startswith("(12,")
