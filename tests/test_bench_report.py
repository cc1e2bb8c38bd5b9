"""`mss bench` without Blender: the results file (machine block, sections, merging) and the
report generated from it. Behaviour only; no timing is asserted anywhere."""

import json

import pytest

from benchmarks import machine, report, suite, tables
from mss_client.cli import main as mss_main


def _results() -> dict:
    m = machine.info()
    return {
        "schema": suite.SCHEMA, "quick": True, "machine": m,
        "sections": {
            "encoding": {"machine": m, "load_average_after": [1.0, 1.0, 1.0], "wall_s": 3.0, "quick": True, "data": {
                "scene": "city_day", "camera": "junction_1", "preset": "cycles_fast", "rows": [
                    {"width_px": 640, "height_px": 480, "encoding": enc, "ms": ms, "bytes": size, "vs_raw": size / 921600, "repeats": 7}
                    for enc, ms, size in (("raw", 0.01, 921600), ("jpeg q90", 0.84, 44124), ("png level 1", 8.36, 254997), ("png level 3", 21.9, 271711))]}},
            "pareto": {"machine": m, "load_average_after": [], "wall_s": 30.0, "quick": True, "data": {
                "scene": "city_day", "camera": "junction_1", "width_px": 160, "height_px": 120, "reference_spp": 128, "rows": [
                    {"setting": "workbench, AA off", "quality": {"engine": "workbench", "samples": 1, "denoise": False, "persistent_data": True},
                     "ms": 40.0, "psnr_db": 6.0, "ssim": 0.45, "pareto": True, "presets": ["preview"]},
                    {"setting": "cycles 4 spp + denoise", "quality": {"engine": "cycles", "samples": 4, "denoise": True, "persistent_data": True},
                     "ms": 490.0, "psnr_db": 30.3, "ssim": 0.91, "pareto": True, "presets": ["cycles_fast"]},
                    {"setting": "cycles 4 spp", "quality": {"engine": "cycles", "samples": 4, "denoise": False, "persistent_data": True},
                     "ms": 520.0, "psnr_db": 19.7, "ssim": 0.5, "pareto": False, "presets": []},
                ]}},
        },
    }


def test_machine_block_names_cpu_cores_gpu_versions_and_date():
    m = machine.info()
    assert m["cpu"] and m["cores"] >= 1 and isinstance(m["gpus"], list)
    assert {"bpy", "numpy", "opencv-contrib-python-headless", "pyzmq", "jupedsim", "libsumo"} <= set(m["versions"])
    assert m["versions"]["numpy"] and m["date"][:4].isdigit()
    assert m["cpu"] in machine.line(m) and "numpy" in machine.line(m, "numpy") and "pyzmq" not in machine.line(m, "numpy")


def test_report_fills_tables_from_the_results_and_plots(tmp_path):
    text = report.render(_results(), tmp_path / "images", "images")
    assert "| 640×480 | jpeg q90 | 0.84 | 44,124 | 0.05 |" in text
    # The headline table sets our figure beside the seed's, with the hardware of each.
    assert "| JPEG, 640×480 | 16 ms (GDI+) | Core i5-3330" in text and "0.8 ms" in text
    assert "| cycles 4 spp + denoise | cycles_fast | 490 | 30.3 | 0.910 | ● |" in text
    assert "`cycles_fast` = cycles 4 spp + denoise (30.3 dB, 490 ms, on the front)" in text
    # Sections not in the results say how to measure them instead of inventing figures.
    assert "run `mss bench --only latency`" in text and "run `mss bench --only render`" in text
    for name in ("encoding", "pareto"):
        png = tmp_path / "images" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"](images/{name}.png)" in text


def test_run_writes_json_and_merges_sections(tmp_path, monkeypatch):
    calls = []

    def fake(quick):
        calls.append(quick)
        return {"rows": [{"value": len(calls)}]}

    monkeypatch.setitem(suite.SECTIONS, "encoding", (fake, "a fake section"))
    monkeypatch.setitem(suite.SECTIONS, "pareto", (fake, "another"))
    out = tmp_path / "r.json"
    suite.run(["encoding", "pareto"], True, out)
    suite.run(["pareto"], True, out)  # re-measures one section, keeps the other
    results = json.loads(out.read_text())
    assert results["schema"] == suite.SCHEMA and results["quick"] is True and calls == [True, True, True]
    assert results["sections"]["encoding"]["data"] == {"rows": [{"value": 1}]}
    assert results["sections"]["pareto"]["data"] == {"rows": [{"value": 3}]}
    assert results["sections"]["pareto"]["machine"]["cores"] >= 1 and results["machine"]["cpu"]
    # A full run never merges into quick results (nor the other way round).
    suite.run(["pareto"], False, out)
    assert set(json.loads(out.read_text())["sections"]) == {"pareto"}


def test_cli_rejects_an_unknown_section_and_a_missing_results_file(tmp_path, capsys):
    assert mss_main(["bench", "--only", "encoding,nope"]) == 2
    assert "unknown section nope" in capsys.readouterr().err
    assert mss_main(["bench", "--report-only", "--out", str(tmp_path / "none.json"), "--docs-dir", str(tmp_path)]) == 2


def test_report_only_regenerates_the_markdown(tmp_path):
    out = tmp_path / "r.json"
    out.write_text(json.dumps(_results()))
    assert mss_main(["bench", "--quick", "--report-only", "--out", str(out), "--docs-dir", str(tmp_path / "docs")]) == 0
    text = (tmp_path / "docs" / "benchmarks.md").read_text()
    assert text.startswith("# Benchmarks") and "| 640×480 | png level 1 | 8.36 |" in text
    assert (tmp_path / "docs" / "images" / "bench" / "encoding.png").exists()


def test_quick_runs_default_away_from_the_committed_docs():
    out, docs = suite.default_paths(quick=True)
    full_out, full_docs = suite.default_paths(quick=False)
    assert docs != full_docs and out != full_out and full_docs.name == "docs"


@pytest.mark.parametrize("values, q, expected", [([3.0, 1.0, 2.0], 50, 2.0), ([1.0, 2.0], 95, 1.95), ([5.0], 95, 5.0)])
def test_percentile(values, q, expected):
    assert tables.percentile(values, q) == pytest.approx(expected)
