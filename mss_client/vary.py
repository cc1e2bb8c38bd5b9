"""``mss record --scenario FILE --vary N``: N recordings of one scenario, each with its own seed
drawn from one master seed (:func:`scenes.scenario.vary`), each in a server of its own.

    DIR/runs.json              the master seed, the scenario, and per run: seed, folder, counts
    DIR/run_000/scenario.toml  run 0's scenario exactly as served (mss serve --scenario reads it)
    DIR/run_000/…              run 0's dataset (docs/datasets.md)

Each run starts ``mss serve --scenario DIR/run_k/scenario.toml --mode on_demand`` on free
loopback ports, records with :func:`mss_client.record.record`, and stops the server. A run
whose folder already has its frames is skipped, so an interrupted command resumes.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from mss_client.client import Client
from mss_client.errors import MSSError
from mss_client.record import frames_on_disk, record

SERVER_START_TIMEOUT_S = 300.0  # a city scene builds its network and Blender scene first


class VaryError(MSSError, RuntimeError):
    pass


def free_port_run(n: int = 3) -> int:
    """The first of ``n`` consecutive free loopback ports: a server binds control on it, frames
    on +1 and render workers on +2 (its defaults)."""
    for _ in range(100):
        with socket.socket() as first:
            first.bind(("127.0.0.1", 0))
            port = first.getsockname()[1]
            others = [socket.socket() for _ in range(n - 1)]
            try:
                for i, s in enumerate(others, start=1):
                    s.bind(("127.0.0.1", port + i))
            except OSError:
                continue
            finally:
                for s in others:
                    s.close()
            return port
    raise VaryError(f"no {n} consecutive free loopback ports")


def _connect(endpoint: str, server: subprocess.Popen, log: Path) -> Client:
    deadline = time.monotonic() + SERVER_START_TIMEOUT_S
    while True:
        if server.poll() is not None:
            raise VaryError(f"the server for this run stopped (exit {server.returncode}); its output: {log}\n"
                            + log.read_text(errors="replace")[-2000:])
        try:
            return Client(endpoint, name="mss record --vary", timeout_s=2.0, retries=0)
        except MSSError:
            if time.monotonic() > deadline:
                raise VaryError(f"the server for this run did not answer within {SERVER_START_TIMEOUT_S:.0f} s; its output: {log}") from None


def record_varied(scenario_path: str | Path, runs: int, master_seed: int, out: str | Path, frames: int,
                  cameras: list[str] | None = None, rig: str | Path | None = None, serve_args: list[str] | None = None,
                  **record_kw) -> dict:
    """Record ``runs`` runs of the scenario (see the module text); returns runs.json's content."""
    from scenes import scenario as sc

    base = sc.load_scenario(scenario_path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"master_seed": master_seed, "scenario": base.model_dump(mode="json"), "runs": []}
    for k, run in enumerate(sc.vary(base, runs, master_seed)):
        run_dir = out / f"run_{k:03d}"
        run_rig = rig or run.rig
        entry = {"run": k, "folder": run_dir.name, "seed": run.seed, "scenario": run.model_dump(mode="json")}
        done = frames_on_disk(run_dir, cameras) if cameras else {}
        if cameras and done and all(n >= frames for n in done.values()):
            entry["skipped"] = "already recorded"
            summary["runs"].append(entry)
            continue
        run_dir.mkdir(exist_ok=True)
        (run_dir / "scenario.toml").write_text(run.to_toml())
        port = free_port_run()
        endpoint = f"tcp://127.0.0.1:{port}"
        log = run_dir / "server.log"
        cmd = [sys.executable, "-m", "mss_client.cli", "serve", "--scenario", str(run_dir / "scenario.toml"),
               "--mode", "on_demand", "--bind", endpoint, *(serve_args or [])]
        with open(log, "w") as log_file:
            server = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT)
        try:
            with _connect(endpoint, server, log) as client:
                entry["counts"] = record(client, run_dir, frames, cameras=cameras, rig=run_rig, **record_kw)
        finally:
            if server.poll() is None:
                server.send_signal(signal.SIGTERM)
                try:
                    server.wait(60)
                except subprocess.TimeoutExpired:
                    server.kill()
                    server.wait()
        summary["runs"].append(entry)
        (out / "runs.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "runs.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


__all__ = ["VaryError", "record_varied"]
