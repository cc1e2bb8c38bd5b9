"""Encoding a rendered QVGA frame as the server does: raw (a view), JPEG, PNG."""

import pytest

from mss_client.protocol import CameraParams
from mss_server.frames import encode_pass
from mss_server.renderer import RenderPass

pytestmark = pytest.mark.bench


@pytest.mark.parametrize("encoding", ["raw", "jpeg", "png"])
def test_encode_qvga(benchmark, qvga_frame, encoding):
    params = CameraParams(encoding=encoding)
    info, data = benchmark(encode_pass, RenderPass.RGB, qvga_frame, params)
    assert info.encoding == encoding and len(data) > 0
