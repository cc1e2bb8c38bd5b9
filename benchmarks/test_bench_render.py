"""A Workbench frame at QVGA: Blender's own render call and our render + readback."""

import pytest

from mss_server.renderer import LABEL_PASSES, RenderPass, RenderQuality

pytestmark = pytest.mark.bench
QUALITY = RenderQuality(engine="workbench", samples=1)


def test_workbench_qvga_blender_call(benchmark, renderer, qvga_view):
    renderer.bare_render_ms(qvga_view, QUALITY)
    benchmark(renderer.bare_render_ms, qvga_view, QUALITY)


def test_workbench_qvga_our_path(benchmark, renderer, qvga_view):
    out = benchmark(renderer.render, qvga_view, frozenset({RenderPass.RGB}), QUALITY)
    assert out.rgb.shape == (240, 320, 3)


def test_workbench_qvga_labels(benchmark, renderer, qvga_view):
    out = benchmark(renderer.render, qvga_view, LABEL_PASSES, QUALITY)
    assert out.semantic.shape == (240, 320)
