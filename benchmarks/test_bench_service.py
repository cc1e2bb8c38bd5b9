"""The server's Python per request and per frame: Service.handle() of a request, publishing a frame."""

import numpy as np
import pytest
import zmq

from mss_client import protocol as p
from mss_server.publisher import Publisher
from mss_server.renderer import RenderOutput
from mss_server.service import Service, ServiceSettings

pytestmark = pytest.mark.bench


@pytest.fixture()
def service(test_scene, renderer):
    svc = Service(test_scene, renderer, Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand"), 0.0)
    svc.handle("bench", p.CreateCamera(id=1, camera=p.CameraSpec(name="cam", width_px=64, height_px=48)).model_dump_json().encode(), 0.0)
    yield svc
    svc.close()


@pytest.mark.parametrize("request_", [p.GetStatus(id=0), p.SetCamera(id=0, name="cam", changes=p.CameraChanges(fov_deg=50.0))],
                         ids=["get_status", "set_camera"])
def test_service_handle(benchmark, service, request_):
    ids = iter(range(2, 10**9))

    def handle():
        return service.handle("bench", request_.model_copy(update={"id": next(ids)}).model_dump_json().encode(), 0.0)

    [out] = benchmark(handle)
    assert not isinstance(out.reply, p.ErrorReply), out.reply


@pytest.mark.parametrize("encoding", ["raw", "jpeg"])
def test_publish_frame(benchmark, qvga_view, qvga_frame, encoding):
    """Encode, buffer and send one QVGA frame on a bound PUB socket (no subscriber: ZeroMQ drops it)."""
    context = zmq.Context()
    publisher = Publisher(context, "tcp://127.0.0.1:*", threaded=False)
    header = p.FrameHeader(camera="cam", seq=0, tick=1, sim_time_s=0.0, wall_time_s=0.0, width_px=320, height_px=240, fov_deg=qvga_view.fov_deg,
                           K=qvga_view.K.tolist(), world_from_camera=np.asarray(qvga_view.world_from_camera).tolist(), passes=[])
    out = RenderOutput(view=qvga_view, rgb=qvga_frame)
    params = p.CameraParams(encoding=encoding)
    try:
        benchmark(publisher.submit, header, out, params)
        assert publisher.sent > 0
    finally:
        publisher.close()
        context.term()
