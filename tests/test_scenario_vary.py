"""mss record --scenario --vary: N runs, each in its own server with a seed from the master
seed, each run's parameters in the dataset (runs.json, run_k/scenario.toml)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from scenes import scenario as sc

SCENARIO = 'name = "tiny"\nscene = "eps_lite"\n\n[population]\npeople = 12\n'
RIG = """[[camera]]
name = "c"
position_m = [1, 1, 3]
look_at_m = [10, 6, 0.5]
width_px = 64
height_px = 48
fps = 10
"""


@pytest.mark.slow
def test_vary_records_runs_with_seeds_from_the_master_seed(tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO)
    (tmp_path / "rig.toml").write_text(RIG)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mss_client.cli", "record", "--scenario", str(tmp_path / "s.toml"), "--vary", "2", "--master-seed", "3",
           "--rig", str(tmp_path / "rig.toml"), "--frames", "2", "--out", str(out), "--passes", "instance"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = json.loads((out / "runs.json").read_text())
    expected = sc.vary(sc.parse_scenario(SCENARIO), 2, 3)
    assert runs["master_seed"] == 3 and [r["seed"] for r in runs["runs"]] == [s.seed for s in expected]
    boxes = []
    for k, run in enumerate(runs["runs"]):
        served = sc.load_scenario(out / run["folder"] / "scenario.toml")
        assert served == expected[k] and sc.Scenario.model_validate(run["scenario"]) == expected[k]
        coco = json.loads((out / run["folder"] / "coco.json").read_text())
        boxes.append(sorted(tuple(a["bbox"]) for a in coco["annotations"]))
    assert boxes[0] and boxes[1] and boxes[0] != boxes[1]  # other seeds, another hall
