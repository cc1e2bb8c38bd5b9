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
        deadline = time.monotonic() + timeout_s
        if client.status().mode == "on_demand":
            sub = client.subscribe(camera)
            try:
                # Other cameras may be due first: step until this one has its frame.
                while time.monotonic() < deadline:
                    frames = client.next_frames(sub, timeout_s)
                    if camera in frames:
                        return frames[camera]
            finally:
                sub.close()
            raise TransportError(f"camera {camera!r} was not due within {timeout_s:g} s")
        # Continuous: the newest frame published after our request (it may already have
        # left a short buffer by the time we ask, so take the newest one from then on).
        first_new = client.get_camera(camera).next_seq
        while time.monotonic() < deadline:
            try:
                frame = client.get_frame(camera, None)
                if frame.header.seq >= first_new:
                    return frame
            except NotFound:  # nothing buffered yet
                pass
            time.sleep(0.02)
        raise TransportError(f"camera {camera!r} published no frame within {timeout_s:g} s")
    finally:
        if changes:  # restore what we changed, as it was
            client.set_camera(camera, **{k: getattr(before.params, k) for k in changes})
