"""Load: N clients at once, each creating, moving, rotating, reading and deleting cameras
while streaming one, for S seconds; every reply is checked against its request.

    .venv/bin/python -m benchmarks.load [--clients 8] [--seconds 30] [--kill-every S]
                                        [--connect tcp://127.0.0.1:5555 | --state FILE | --fake-renderer]

Without ``--connect`` it starts ``mss serve --scene test`` (real Blender, Workbench) on a
free loopback port and stops it with SIGTERM at the end. The clients are threads of this
process, each with its own ``Client`` (its own sockets). Prints requests/s, reply latency
p50/p99, frames received, mismatches (a reply of the wrong type, for another camera, or
with values other than asked), lost replies (TransportError after the client's bounded
retries) and the retries and late replies the clients saw.
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from mss_client import protocol as p
from mss_client.client import Client
from mss_client.errors import MSSError, TransportError


@dataclass
class WorkerStats:
    requests: int = 0
    latencies_s: list[float] = field(default_factory=list)
    mismatches: list[str] = field(default_factory=list)
    lost: int = 0
    errors: list[str] = field(default_factory=list)  # error replies nobody asked for
    frames: int = 0
    frame_gaps: int = 0  # frames of the streamed camera the broadcast did not bring (seq gaps)
    reconnects: int = 0
    stale_replies: int = 0
    stream_stats: p.CameraStats | None = None  # the server's figures for the streamed camera, at the end


def _worker(endpoint: str, index: int, seconds: float, stats: WorkerStats, start: threading.Barrier,
            frame_size_px: tuple[int, int]) -> None:
    client = Client(endpoint, name=f"load-{index}", timeout_s=5.0, retries=3)
    me = client.server.client_id
    stream = f"w{index}_stream"
    width_px, height_px = frame_size_px

    def timed(check, request):
        t0 = time.perf_counter()
        try:
            reply, _ = client.call(request)
        except TransportError:
            stats.lost += 1
            return None
        except MSSError as exc:
            stats.errors.append(f"{request.type}: {exc}")
            return None
        finally:
            stats.requests += 1
        stats.latencies_s.append(time.perf_counter() - t0)
        problem = check(reply)
        if problem:
            stats.mismatches.append(f"{request.type} {getattr(request, 'name', '')}: {problem}")
        return reply

    def is_camera(reply_type, name, extra=lambda r: None):
        def check(reply):
            if reply.type != reply_type:
                return f"reply type {reply.type}, expected {reply_type}"
            if reply.camera.name != name:
                return f"reply for camera {reply.camera.name}, expected {name}"
            return extra(reply)
        return check

    client.create_camera(stream, type="mobile", width_px=width_px, height_px=height_px, fps=10)
    sub = client.subscribe(stream)
    last_seq = None
    start.wait()
    deadline = time.monotonic() + seconds
    k = 0
    try:
        while time.monotonic() < deadline:
            k += 1
            name = f"w{index}_c{k}"
            pos = (float(index), float(k % 50), 1.5)
            pan = float(k % 360 - 180)
            timed(is_camera("camera_created", name, lambda r: None if r.camera.owner == me else f"owner {r.camera.owner}"),
                  p.CreateCamera(id=0, camera=p.CameraSpec(name=name, type="mobile", width_px=16, height_px=16, fps=5,
                                                           streaming=k % 2 == 0)))
            timed(is_camera("camera_state", name, lambda r: None if np.allclose(r.camera.position_m, pos) else f"position {r.camera.position_m}"),
                  p.MoveCamera(id=0, name=name, position_m=pos))
            timed(is_camera("camera_state", name, lambda r: None if abs(r.camera.target_pan_deg - pan) < 1e-9 else f"pan {r.camera.target_pan_deg}"),
                  p.RotateCamera(id=0, name=name, pan_deg=pan, tilt_deg=-5.0))
            timed(is_camera("camera_state", stream), p.GetCamera(id=0, name=stream))
            timed(lambda r: None if r.type == "camera_deleted" and r.name == name else f"{r.type} {getattr(r, 'name', '')}",
                  p.DeleteCamera(id=0, name=name))
            while (frame := sub.recv(0.001)) is not None:
                if frame.header.camera != stream:
                    stats.mismatches.append(f"frame of {frame.header.camera} on {stream}'s subscription")
                seq = frame.header.seq
                if last_seq is not None and seq > last_seq + 1:
                    stats.frame_gaps += seq - last_seq - 1
                last_seq = seq
                stats.frames += 1
    finally:
        stats.reconnects, stats.stale_replies = client.reconnects, client.stale_replies
        try:
            stats.stream_stats = next(s for s in client.status().cameras if s.name == stream)
        except MSSError:
            pass
        client.close()


_VICTIM = """
import sys
from mss_client.client import Client
c = Client(sys.argv[1], timeout_s=5.0)
sub = c.subscribe("w0_stream")
print("up", flush=True)
while True:  # requests and frames until it is killed
    c.status()
    sub.recv(0.05)
"""


def _kill_clients(endpoint: str, every_s: float, stop: threading.Event, kills: list) -> None:
    """A client process after another, each SIGKILLed ``every_s`` after it started streaming
    and asking: mid-request, mid-stream."""
    while not stop.is_set():
        proc = subprocess.Popen([sys.executable, "-c", _VICTIM, endpoint], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            if proc.stdout.readline().strip() == "up":
                stop.wait(every_s)
        finally:
            proc.kill()
            proc.wait(timeout=10)
        kills.append(proc.returncode)


def run_load(endpoint: str, clients: int, seconds: float, frame_size_px: tuple[int, int] = (32, 24),
             kill_every_s: float = 0.0) -> dict:
    """Run the load against a server; returns the figures (and the problems, if any). With
    ``kill_every_s`` a further client process is killed (SIGKILL) that often meanwhile."""
    stats = [WorkerStats() for _ in range(clients)]
    start = threading.Barrier(clients + 1)
    threads = [threading.Thread(target=_worker, args=(endpoint, i, seconds, stats[i], start, frame_size_px), daemon=True)
               for i in range(clients)]
    for t in threads:
        t.start()
    start.wait(timeout=120)
    t0 = time.monotonic()
    stop, kills = threading.Event(), []
    killer = threading.Thread(target=_kill_clients, args=(endpoint, kill_every_s, stop, kills), daemon=True)
    if kill_every_s > 0:
        killer.start()
    for t in threads:
        t.join(timeout=seconds + 120)
    elapsed_s = time.monotonic() - t0
    stop.set()
    if killer.is_alive():
        killer.join(timeout=30)
    latencies = np.array([x for s in stats for x in s.latencies_s]) * 1000
    requests = sum(s.requests for s in stats)
    return {
        "clients": clients,
        "seconds": round(elapsed_s, 1),
        "requests": requests,
        "requests_per_s": round(requests / elapsed_s, 1),
        "latency_p50_ms": round(float(np.percentile(latencies, 50)), 2) if latencies.size else None,
        "latency_p99_ms": round(float(np.percentile(latencies, 99)), 2) if latencies.size else None,
        "latency_max_ms": round(float(latencies.max()), 2) if latencies.size else None,
        "frames_received": sum(s.frames for s in stats),
        "frame_gaps": sum(s.frame_gaps for s in stats),
        "mismatches": sum(len(s.mismatches) for s in stats),
        "lost": sum(s.lost for s in stats),
        "unexpected_errors": sum(len(s.errors) for s in stats),
        "reconnects": sum(s.reconnects for s in stats),
        "stale_replies": sum(s.stale_replies for s in stats),
        # The streamed cameras as the server saw them: frames published, capture instants it
        # skipped because rendering fell behind, frames its publisher queue had no room for.
        "stream_frames_sent": sum(s.stream_stats.frames_sent for s in stats if s.stream_stats),
        "stream_dropped": sum(s.stream_stats.dropped for s in stats if s.stream_stats),
        "stream_publish_dropped": sum(s.stream_stats.publish_dropped for s in stats if s.stream_stats),
        "clients_killed": len(kills),
        "problems": [m for s in stats for m in s.mismatches + s.errors][:20],
        "all_finished": not any(t.is_alive() for t in threads),
    }


def _free_port_pair() -> int:
    for _ in range(50):
        with socket.socket() as a, socket.socket() as b:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            try:
                b.bind(("127.0.0.1", port + 1))
            except OSError:
                continue
            return port
    raise RuntimeError("no free pair of loopback ports")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--connect", help="an existing server (default: start mss serve --scene test)")
    parser.add_argument("--kill-every", type=float, default=0.0,
                        help="meanwhile start a further client process and SIGKILL it every S seconds (mid-request, mid-stream)")
    parser.add_argument("--state", help="start mss serve with --state FILE (every change is then written to it)")
    parser.add_argument("--fake-renderer", action="store_true",
                        help="serve from this process with the tests' fake renderer: the protocol's cost without rendering")
    args = parser.parse_args()
    proc = server = None
    endpoint = args.connect
    if args.fake_renderer:
        import scenes
        from mss_server.server import Server
        from tests.fakes import FakeRenderer

        server = Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*")
        threading.Thread(target=server.serve_forever, daemon=True).start()
        endpoint = server.bind
    elif endpoint is None:
        endpoint = f"tcp://127.0.0.1:{_free_port_pair()}"
        state = ["--state", args.state] if args.state else []
        proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint, *state],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        Client(endpoint, timeout_s=30.0).close()  # wait until it serves
    result_rc = None
    try:
        result = run_load(endpoint, args.clients, args.seconds, kill_every_s=args.kill_every)
    finally:
        if proc is not None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
            result_rc = proc.returncode
        if server is not None:
            server.stop()
    from benchmarks.machine import describe

    print(f"**Machine:** {describe('bpy', 'pyzmq')}\n")
    against = ("a server in this process with the fake renderer" if server else
               f"mss serve --scene test{' --state ' + args.state if args.state else ''}" if proc else endpoint)
    killed = f", {result['clients_killed']} further client processes SIGKILLed meanwhile" if args.kill_every else ""
    print(f"{args.clients} clients for {args.seconds:g} s against {against}"
          f"{f' (exit code {result_rc} after SIGTERM)' if proc else ''}{killed}:\n")
    print("| requests | requests/s | p50 ms | p99 ms | max ms | frames received | seq gaps | server: sent / skipped / queue-dropped"
          " | mismatches | lost | unexpected errors | retries |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    r = result
    print(f"| {r['requests']} | {r['requests_per_s']} | {r['latency_p50_ms']} | {r['latency_p99_ms']} | {r['latency_max_ms']} | "
          f"{r['frames_received']} | {r['frame_gaps']} | {r['stream_frames_sent']} / {r['stream_dropped']} / {r['stream_publish_dropped']} | "
          f"{r['mismatches']} | {r['lost']} | {r['unexpected_errors']} | {r['reconnects']} |")
    print("\n```json\n" + json.dumps(result, indent=1) + "\n```")


if __name__ == "__main__":
    main()
