import numpy as np
import pytest
from pydantic import ValidationError

import scenes
from mss_server.renderer import PRESETS, CameraView, RenderPass, RenderQuality


def test_pass_list_parsing():
    assert RenderPass.parse_list("rgb, depth") == {RenderPass.RGB, RenderPass.DEPTH}
    with pytest.raises(ValueError, match="unknown pass normals; choose from rgb, semantic, instance, depth"):
        RenderPass.parse_list("rgb,normals")
    with pytest.raises(ValueError, match="no passes"):
        RenderPass.parse_list(" , ")


def test_quality_is_validated():
    with pytest.raises(ValidationError, match="denoise applies to the cycles engine only"):
        RenderQuality(engine="workbench", denoise=True)
    with pytest.raises(ValidationError):
        RenderQuality(engine="povray")
    with pytest.raises(ValidationError):
        RenderQuality(samples=0)
    assert all(isinstance(q, RenderQuality) for q in PRESETS.values())


def test_camera_view_from_scene_camera():
    cam = scenes.load("test").cameras[0]
    view = CameraView.from_scene_camera(cam, width_px=64, height_px=48)
    assert (view.width_px, view.height_px) == (64, 48)
    assert view.K[0, 2] == pytest.approx(31.5)
    np.testing.assert_allclose(view.world_from_camera, cam.world_from_camera())
