"""Fixtures shared by the tests that talk to a real server over loopback sockets."""

import threading

import pytest

import scenes
from mss_server.server import Server
from mss_server.service import ServiceSettings
from tests.fakes import FakeRenderer


@pytest.fixture
def serve():
    """Start servers of the `test` scene on random loopback ports, each in a thread, with a
    fake renderer unless one is given; all are stopped (and must stop) after the test."""
    started = []

    def start(renderer=None, curve=None, **settings):
        server = Server(scenes.load("test"), renderer or FakeRenderer(), "tcp://127.0.0.1:*",
                        settings=ServiceSettings(**settings), curve=curve)
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        started.append((server, thread))
        return server

    yield start
    for server, thread in started:
        server.stop()
        thread.join(timeout=10)
        assert not thread.is_alive(), "server did not stop"


@pytest.fixture
def server_factory(serve):
    return serve
