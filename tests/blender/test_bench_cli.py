"""`mss bench --quick --only encoding` end to end, in a subprocess as a user runs it: valid JSON
with the machine block, and a report whose table comes from it. No timing is asserted."""

import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.blender, pytest.mark.slow]


def test_quick_encoding_section_writes_results_and_report(tmp_path):
    out = tmp_path / "bench.json"
    run = subprocess.run([sys.executable, "-m", "mss_client.cli", "bench", "--quick", "--only", "encoding", "--out", str(out), "--no-docs"],
                         capture_output=True, text=True, cwd=tmp_path)  # from outside the checkout's root
    assert run.returncode == 0, run.stderr[-3000:]
    assert not (tmp_path / "benchmarks.md").exists()  # --no-docs
    results = json.loads(out.read_text())
    assert results["quick"] is True and set(results["sections"]) == {"encoding"}
    section = results["sections"]["encoding"]
    assert section["machine"]["cores"] >= 1 and section["machine"]["versions"]["bpy"] == "5.0.1"
    rows = section["data"]["rows"]
    assert {r["encoding"] for r in rows} == {"raw", "jpeg q90", "png level 1", "png level 3"}
    assert {(r["width_px"], r["height_px"]) for r in rows} == {(320, 240), (640, 480)}
    for r in rows:
        assert r["ms"] > 0 and r["bytes"] > 0
        assert (r["vs_raw"] == 1.0) == (r["encoding"] == "raw")

    docs = tmp_path / "docs"
    report = subprocess.run([sys.executable, "-m", "mss_client.cli", "bench", "--quick", "--report-only", "--out", str(out), "--docs-dir", str(docs)],
                            capture_output=True, text=True, cwd=tmp_path)
    assert report.returncode == 0, report.stderr[-3000:]
    text = (docs / "benchmarks.md").read_text()
    jpeg = next(r for r in rows if r["encoding"] == "jpeg q90" and r["width_px"] == 640)
    assert f"| 640×480 | jpeg q90 | {jpeg['ms']:.2f} | {jpeg['bytes']:,} |" in text
