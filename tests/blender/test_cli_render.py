"""`mss render` end to end, in a subprocess as a user runs it."""

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

import scenes
from mss_client.semantics import PALETTE_RGB, classes_json

pytestmark = pytest.mark.blender


def _mss(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mss_client.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_render_writes_every_pass_of_every_camera(tmp_path):
    result = _mss("render", "--scene", "test", "--out", str(tmp_path), "--width", "32", "--height", "24")
    assert result.returncode == 0, result.stderr
    spec = scenes.load("test")
    assert json.loads((tmp_path / "classes.json").read_text()) == classes_json()
    for cam in spec.cameras:
        assert cam.name in result.stdout and "label_render" in result.stdout
        rgb = cv2.imread(str(tmp_path / f"{cam.name}_rgb.png"), cv2.IMREAD_UNCHANGED)
        assert rgb.shape == (24, 32, 3) and rgb.dtype == np.uint8
        semantic = cv2.imread(str(tmp_path / f"{cam.name}_semantic.png"))[..., ::-1]
        palette = {tuple(c) for c in PALETTE_RGB.tolist()}
        assert {tuple(p) for p in semantic.reshape(-1, 3).tolist()} <= palette
        depth = cv2.imread(str(tmp_path / f"{cam.name}_depth.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.max() > 1000  # millimetres
        instance = cv2.imread(str(tmp_path / f"{cam.name}_instance.png"))[..., ::-1].astype(np.uint32)
        ids = instance[..., 0] << 16 | instance[..., 1] << 8 | instance[..., 2]
        assert set(np.unique(ids).tolist()) <= {0} | {o.instance_id for o in [*spec.objects, *spec.entities]}
        # Sky has no depth: 0 in the PNG wherever the instance map says "no object" (and also
        # beyond 65.535 m, which uint16 millimetres cannot hold).
        assert np.all(depth[ids == 0] == 0)
        assert np.count_nonzero(depth[ids != 0]) > 0.5 * np.count_nonzero(ids)


def test_render_exr_depth_and_a_subset_of_passes(tmp_path):
    result = _mss("render", "--out", str(tmp_path), "--width", "32", "--height", "24", "--passes", "depth", "--cameras", "street", "--depth-format", "exr")
    assert result.returncode == 0, result.stderr
    assert sorted(os.listdir(tmp_path)) == ["classes.json", "street_depth.exr"]
    os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")
    depth = cv2.imread(str(tmp_path / "street_depth.exr"), cv2.IMREAD_UNCHANGED)
    assert depth is not None and np.isinf(depth).any() and np.isfinite(depth).any()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--passes", "rgb,normals"], "unknown pass normals"),
        (["--scene", "mars"], "unknown scene 'mars'"),
        (["--cameras", "nope"], "has no camera 'nope'"),
        (["--engine", "cycles", "--samples", "0"], "argument --samples: 0 is below 1"),
        (["--width", "8"], "outside 16"),
        (["--quality", "ultra"], "unknown quality preset 'ultra'; presets: preview"),
    ],
)
def test_render_errors_are_clear(tmp_path, args, message):
    result = _mss("render", "--out", str(tmp_path), *args)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_scenes_lists_the_test_scene():
    result = _mss("scenes")
    assert result.returncode == 0
    assert result.stdout.startswith("test ")
