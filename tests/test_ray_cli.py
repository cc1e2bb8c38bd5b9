"""The ray extra is optional: without it `mss record --ray` says how to install it, and the
rest of `mss` (the CLI, the single-process recorder, the dataset writer) works."""

import subprocess
import sys

# Runs the CLI with `import ray` failing as it does where the extra is not installed.
NO_RAY = "import sys; sys.modules['ray'] = None; from mss_client.cli import main; sys.exit(main(sys.argv[1:]))"


def _mss(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", NO_RAY, *args], capture_output=True, text=True, timeout=120)


def test_record_with_ray_but_without_the_extra_says_how_to_install_it(tmp_path):
    result = _mss("record", "--ray", "--scene", "test", "--cameras", "cam1", "--frames", "2", "--out", str(tmp_path / "data"))
    assert result.returncode == 2
    assert "pip install 'mss[ray]'" in result.stderr
    assert not (tmp_path / "data").exists()


def test_everything_else_works_without_the_extra(tmp_path):
    assert _mss("record", "--help").returncode == 0
    code = ("import sys; sys.modules['ray'] = None\n"
            "import mss_client.record, mss_client.dataset, mss_server.distributed.ray_record as rr\n"
            "from mss_client.dataset import DatasetWriter\n"
            f"w = DatasetWriter({str(tmp_path / 'd')!r}, ['a'], ['rgb']); print(w.finish()['frames'])\n"
            "try:\n    rr.import_ray()\nexcept rr.RayMissing as e:\n    print('missing:', e)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "{'a': 0}" in result.stdout and "missing: mss record --ray needs Ray" in result.stdout


def test_record_with_ray_needs_a_scene(tmp_path):
    result = subprocess.run([sys.executable, "-m", "mss_client.cli", "record", "--ray", "--cameras", "cam1", "--frames", "2",
                             "--out", str(tmp_path / "data")], capture_output=True, text=True, timeout=120)
    if "pip install 'mss[ray]'" in result.stderr:  # this environment has no ray: the first test covers that
        assert result.returncode == 2
        return
    assert result.returncode == 2 and "--ray needs --scene" in result.stderr
