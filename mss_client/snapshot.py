"""One frame of one camera, whatever the server's mode, leaving the camera as it was."""

from __future__ import annotations

import time

from mss_client.client import Client
from mss_client.decoding import Frame
from mss_client.errors import NotFound, TransportError


def snapshot(client: Client, camera: str, pass_name: str = "rgb", timeout_s: float = 10.0) -> Frame:
    before = client.get_camera(camera)
    changes = {}
    if not before.params.streaming:
        changes["streaming"] = True
    if pass_name not in before.params.passes:
        changes["passes"] = [*before.params.passes, pass_name]
    if changes:
        client.set_camera(camera, **changes)
    try:
        if client.status().mode == "on_demand":
            sub = client.subscribe(camera)
            return client.next_frames(sub, timeout_s)[camera]
        # Continuous: wait for the first frame published after our request.
        first_new = client.get_camera(camera).next_seq
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                return client.get_frame(camera, first_new)
            except NotFound:  # not rendered (or not yet buffered) yet
                time.sleep(0.02)
        raise TransportError(f"camera {camera!r} published no frame within {timeout_s:g} s")
    finally:
        if changes:  # restore what we changed, as it was
            client.set_camera(camera, **{k: getattr(before.params, k) for k in changes})
