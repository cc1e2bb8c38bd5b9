"""The client's rough edges, each a regression test: the documented entry point, typed errors
for every user mistake (naming the field or the endpoint), a wrong port answered after one
request timeout, and notes on the camera they concern."""

import pytest
import zmq

from mss_client.errors import ConnectionFailed, InvalidArgument, InvalidEndpoint, MSSError
from tests.test_server_integration import _client


def test_client_and_camera_come_from_the_package():
    from mss_client import Camera, Client
    from mss_client.camera import Camera as CameraClass
    from mss_client.client import Client as ClientClass

    assert Client is ClientClass and Camera is CameraClass


@pytest.mark.parametrize("endpoint, hint", [("127.0.0.1:5555", "did you mean tcp://127.0.0.1:5555"), ("tcp://localhost", "tcp://HOST:PORT"),
                                            ("tcp://host:99999", "tcp://HOST:PORT"), ("http://host:80", "tcp://HOST:PORT")])
def test_an_endpoint_zeromq_cannot_use_is_a_typed_error(endpoint, hint):
    from mss_client import Client

    with pytest.raises(InvalidEndpoint, match=hint) as info:
        Client(endpoint)
    assert info.value.field == "endpoint" and isinstance(info.value, MSSError) and isinstance(info.value, ValueError)


def test_a_port_where_no_server_answers_fails_after_one_try_naming_the_endpoint():
    from mss_client import Client

    silent = zmq.Context.instance().socket(zmq.ROUTER)  # something listening that never answers
    silent.setsockopt(zmq.LINGER, 0)
    port = silent.bind_to_random_port("tcp://127.0.0.1")
    try:
        with pytest.raises(ConnectionFailed, match=rf"tcp://127.0.0.1:{port} within 0.3 s: check that `mss serve` runs"):
            Client(f"tcp://127.0.0.1:{port}", timeout_s=0.3, retries=3)
        received = 0
        while silent.poll(100):
            silent.recv_multipart()
            received += 1
        assert received == 1  # the hello, once: no retries before telling the user
    finally:
        silent.close(linger=0)


def test_every_mistake_in_a_request_is_an_invalid_argument_naming_the_field(server_factory):
    server = server_factory()
    with _client(server) as c:
        with pytest.raises(InvalidArgument, match="type") as info:
            c.create_camera("x", type="bogus")
        assert info.value.field == "type" and info.value.details
        with pytest.raises(InvalidArgument) as info:
            c.create_camera("x", passes=["rgb", "infrared"])
        assert info.value.field == "passes.1"
        with pytest.raises(InvalidArgument) as info:
            c.create_camera("x", widht_px=64)  # misspelt
        assert info.value.field == "widht_px"
        cam = c.create_camera("ok", width_px=32, height_px=24)
        with pytest.raises(InvalidArgument) as info:
            cam.fps = "fast"
        assert info.value.field == "fps"
        with pytest.raises(InvalidArgument) as info:
            c.set_mode("sometimes")
        assert info.value.field == "mode"
        with pytest.raises(InvalidArgument):
            c.move_camera("ok", ("a", 0, 0))
        assert [x.name for x in c.list_cameras() if x.kind == "user"] == ["ok"]  # nothing was sent


def test_notes_of_a_creation_are_on_the_camera_created(server_factory):
    server = server_factory()
    with _client(server) as c:
        cam = c.create_camera("fast", width_px=32, height_px=24, fps=60)
        assert cam.fps == 30 and cam.notes and "30" in cam.notes[0]
        other = c.create_camera("calm", width_px=32, height_px=24, fps=10)
        assert other.notes == [] and cam.notes  # each camera keeps its own
