"""``mss record``: every pass of every frame of some cameras into a dataset folder.

On demand, so nothing is lost: the world advances only when this client asks
(:meth:`Client.next_frames`), and each frame is written before the next is requested.
The cameras get the passes asked for (and per-object ground truth) while recording; the
server's mode and the cameras' settings are put back afterwards, also after Ctrl-C.

Resume: the same command on the same folder continues an interrupted recording. The world
cannot rewind: the frames already on disk stay, the new ones are the server's next
instants, appended with the numbering continued (frame ``k`` of a camera is its ``k``-th
frame on disk), and every ground-truth file is rebuilt from all the frames' JSON. A gap in
world time between the runs shows in frames.jsonl (``tick``, ``sim_time_s``) and in
dataset.json's ``runs``.

A refused run leaves nothing behind: the cameras are checked and set up (which fails with
``not_owner`` for another client's camera) before the dataset folder is created, and a
folder this run created is removed again when the run fails before its first frame.
Cameras a program made are recordable by ``mss record`` when both use the same owner key
(``Client(..., owner_key=K)``, ``mss record --owner-key K``; docs/datasets.md).
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path
from typing import TextIO

from mss_client.client import Client
from mss_client.dataset import DEFAULT_DEPTH_SCALE_M, DEPTH_FORMATS, FRAMES_FILE, PASSES, DatasetWriter, _read_frames
from mss_client.errors import InvalidArgument


def frames_on_disk(out: str | Path, cameras: list[str]) -> dict[str, int]:
    """How many frames of each camera a dataset folder holds (0 for a folder not there)."""
    return {cam: len(_read_frames(Path(out) / cam / FRAMES_FILE)) for cam in cameras}


class Progress:
    """A one-line progress bar on a stream (stderr): no dependency, redrawn in place."""

    def __init__(self, total: int, stream: TextIO = sys.stderr, width: int = 30) -> None:
        self.total, self.stream, self.width = max(total, 1), stream, width
        self.t0 = time.monotonic()
        self.done = 0

    def update(self, done: int) -> None:
        self.done = done
        elapsed = time.monotonic() - self.t0
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("nan")
        filled = int(self.width * done / self.total)
        eta_text = f"{eta:.0f} s" if eta == eta else "?"
        self.stream.write(f"\rmss record: [{'#' * filled}{'.' * (self.width - filled)}] {done}/{self.total} frames, "
                          f"{rate:.1f} frames/s, ETA {eta_text} ")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def _create_rig(client: Client, rig, progress: TextIO | None) -> list:
    """The rig's cameras, taking over orphans of the same names (a recording killed before
    its goodbye leaves its cameras behind until the server forgets it; see docs/reliability.md)."""
    from mss_client.errors import NotFound
    from mss_client.rig import load_rig

    specs = load_rig(rig)
    for spec in specs:
        try:
            existing = client.get_camera(spec.name)
        except NotFound:
            continue
        if existing.kind == "user" and existing.owner is None:
            if progress is not None:
                print(f"mss record: taking over camera {spec.name!r}, left behind by a client that did not say goodbye", file=progress)
            client.delete_camera(spec.name)
    return client.create_rig(specs)


def checked_arguments(frames: int, passes, depth_format: str) -> list[str]:
    """The passes to record (all four by default), after checking a recording's arguments."""
    if frames < 1:
        raise InvalidArgument(f"--frames must be at least 1, got {frames}", field="frames")
    passes = list(passes or ["rgb", "semantic", "instance", "depth"])
    bad = [x for x in passes if x not in PASSES]
    if bad:
        raise InvalidArgument(f"unknown passes {bad}; passes: {', '.join(PASSES)}", field="passes")
    if depth_format not in DEPTH_FORMATS:
        raise InvalidArgument(f"depth format {depth_format!r}: use one of {', '.join(DEPTH_FORMATS)}", field="depth_format")
    return passes


def record(client: Client, out: str | Path, frames: int, cameras: list[str] | None = None, rig: str | Path | None = None,
           passes: list[str] | None = None, depth_format: str = "exr", progress: TextIO | None = sys.stderr,
           timeout_s: float = 60.0, depth_scale_m: float = DEFAULT_DEPTH_SCALE_M, reid: dict | bool | None = None) -> dict:
    """Record ``frames`` frames per camera into ``out`` (see the module text); returns the
    ground-truth counts of :func:`mss_client.dataset.build_ground_truth`."""
    passes = checked_arguments(frames, passes, depth_format)
    out = Path(out)
    created = not out.exists()
    status = client.status()
    # On demand first: from here on the world waits, so setting the cameras up renders
    # nothing and the recording starts at the instant the server is at.
    if status.mode != "on_demand":
        client.set_mode("on_demand")
    infos: dict = {}
    changed: list[str] = []
    writer = bar = None
    try:
        if rig is not None:
            names = [cam.name for cam in _create_rig(client, rig, progress)]  # this client's: deleted when it leaves
        else:
            names = list(cameras or [])
        if not names:
            raise InvalidArgument("no cameras to record: give --cameras or --rig", field="cameras")
        infos = {name: client.get_camera(name) for name in names}
        done_before = frames_on_disk(out, names)
        remaining = {name: max(0, frames - done_before.get(name, 0)) for name in names}
        for name in names:  # before any file: a camera this client may not change fails here
            if remaining[name]:
                client.set_camera(name, passes=passes, streaming=True, ground_truth=True)  # on demand: nothing renders yet
                changed.append(name)
        writer = DatasetWriter(out, names, passes, depth_format, scene=client.server.scene,
                               fps={name: info.params.fps for name, info in infos.items()}, depth_scale_m=depth_scale_m, reid=reid)
        remaining = {name: max(0, frames - writer.frames[name]) for name in names}
        if progress is not None and any(remaining.values()):
            bar = Progress(sum(remaining.values()), progress)
        if any(remaining.values()):
            subscriber = client.subscribe(*names)
            done = 0
            while any(remaining.values()):
                got = client.next_frames(subscriber, timeout_s)
                done_reply = client.last_frame_done
                writer.add_world_events(done_reply.tick, done_reply.sim_time_s, done_reply.events)
                for name, frame in sorted(got.items()):
                    if remaining.get(name, 0) > 0:
                        writer.add(frame)
                        remaining[name] -= 1
                        done += 1
                        if remaining[name] == 0:
                            client.set_camera(name, streaming=False)  # done: stop paying for its renders
                if bar is not None:
                    bar.update(done)
    except BaseException:
        if created and out.exists() and not any(frames_on_disk(out, list(infos)).values()):
            shutil.rmtree(out, ignore_errors=True)  # a refused or failed run leaves no empty dataset
            writer = None
        raise
    finally:
        if bar is not None:
            bar.close()
        try:
            for name in changed:
                old = infos[name].params
                client.set_camera(name, passes=old.passes, streaming=old.streaming, ground_truth=old.ground_truth)
            if status.mode != "on_demand":
                client.set_mode(status.mode, status.real_time_factor)
        finally:
            counts = writer.finish() if writer is not None else None
    return counts
