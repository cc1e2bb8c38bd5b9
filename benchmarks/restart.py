"""Restart without loss: a real ``mss serve --scene test --state FILE`` with N user cameras is
killed with SIGKILL and started again on the same endpoint and file; one client (the same
``Client`` object, its Lazy Pirate retries) measures how long until every camera is back.
Also the cost of one state-file write (atomic: temp file, fsync, os.replace) by camera count.

    .venv/bin/python -m benchmarks.restart [--cameras 20] [--cycles 3]
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import scenes
from benchmarks.load import _free_port_pair
from benchmarks.machine import describe
from mss_client import protocol as p
from mss_client.client import Client
from mss_server import persistence
from mss_server.access import AccessPolicy
from mss_server.publisher import Publisher
from mss_server.service import Service, ServiceSettings
from tests.fakes import FakeRenderer


def _serve(endpoint: str, state: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint, "--state", str(state)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _comparable(cameras):
    return {c.name: c.model_dump(exclude={"frames_sent", "next_seq", "world_from_camera"}) for c in cameras}


def restart_cycles(cameras: int, cycles: int) -> list[dict]:
    endpoint = f"tcp://127.0.0.1:{_free_port_pair()}"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        state = Path(tmp) / "state.json"
        proc = _serve(endpoint, state)
        try:
            client = Client(endpoint, timeout_s=2.0, retries=30)
            for k in range(cameras):
                client.create_camera(f"cam{k}", type="mobile", position_m=(k, -10, 3), pan_deg=k * 7.0, width_px=16, height_px=16,
                                     fps=2, streaming=k % 4 == 0)
            before = _comparable(client.list_cameras())
            for _ in range(cycles):
                proc.send_signal(signal.SIGKILL)
                proc.wait(timeout=10)
                t0 = time.monotonic()
                proc = _serve(endpoint, state)
                reconnects = client.reconnects
                after = _comparable(client.list_cameras())  # blocks, retrying, until the new server answers
                rows.append({"seconds_to_all_cameras": time.monotonic() - t0, "restored": sum(after.get(n) == v for n, v in before.items()),
                             "expected": len(before), "client_retries": client.reconnects - reconnects})
            client.close()
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
    return rows


def write_cost_ms(cameras: int, fsync: bool, repeats: int = 50) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        settings = ServiceSettings(access=AccessPolicy(max_cameras=cameras + 1, max_pixel_rate=float("inf")))
        svc = Service(scenes.load("test"), FakeRenderer(), Publisher(None, None, threaded=False), settings, 0.0)
        for k in range(cameras):
            svc.handle("c", p.CreateCamera(id=k + 1, camera=p.CameraSpec(name=f"c{k}", type="ptz")).model_dump_json().encode(), 0.0)
        assert len(svc.cameras) == cameras + len(svc.spec.cameras)
        store = persistence.StateStore(Path(tmp) / "s.json", fsync=fsync)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            store.save(persistence.snapshot(svc))
            times.append((time.perf_counter() - t0) * 1000)
        return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cameras", type=int, default=20)
    parser.add_argument("--cycles", type=int, default=3)
    args = parser.parse_args()
    rows = restart_cycles(args.cameras, args.cycles)
    print(f"**Machine:** {describe('bpy', 'pyzmq')}\n")
    print(f"SIGKILL and restart of `mss serve --scene test --state FILE` with {args.cameras} user cameras (plus the scene's):\n")
    print("| cycle | seconds until every camera is back | cameras restored | client retries |")
    print("|---:|---:|---:|---:|")
    for k, r in enumerate(rows, 1):
        print(f"| {k} | {r['seconds_to_all_cameras']:.1f} | {r['restored']} / {r['expected']} | {r['client_retries']} |")
    print("\nOne state-file write (snapshot + temp file + os.replace; with --state-fsync also fsync of file and folder), median of 50:\n")
    print("| user cameras | ms | ms with fsync |")
    print("|---:|---:|---:|")
    for n in (0, 10, 100, 1000):
        print(f"| {n} | {write_cost_ms(n, False):.2f} | {write_cost_ms(n, True):.2f} |")


if __name__ == "__main__":
    main()
