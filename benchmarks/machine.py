"""What a benchmark ran on, with which versions, when: a dict for the JSON and a line for Markdown."""

from __future__ import annotations

import datetime
import os
import platform
import shutil
import subprocess
from importlib.metadata import PackageNotFoundError, version

# The packages whose versions change the figures.
PACKAGES = ("bpy", "numpy", "opencv-contrib-python-headless", "pyzmq", "pydantic", "eclipse-sumo", "libsumo", "jupedsim", "matplotlib")


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine() or "unknown CPU"


def gpus() -> list[str]:
    """NVIDIA GPUs as nvidia-smi names them; empty when there is none (or no driver)."""
    if shutil.which("nvidia-smi") is None:
        return []
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return []
    return [line.strip() for line in out.stdout.splitlines() if line.strip()] if out.returncode == 0 else []


def versions(packages: tuple[str, ...] = PACKAGES) -> dict[str, str | None]:
    found: dict[str, str | None] = {}
    for name in packages:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = None
    return found


def load_average() -> list[float]:
    """1, 5 and 15 minute load: other work on the machine shows up here."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def info() -> dict:
    """The machine block every result carries."""
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "gpus": gpus(),
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "versions": versions(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "load_average": load_average(),
    }


def line(machine: dict, *packages: str) -> str:
    """One Markdown line: CPU, cores, GPU, the versions asked for (all when none), date."""
    gpu = ", ".join(machine.get("gpus") or []) or "no GPU"
    names = packages or tuple(machine.get("versions", {}))
    vers = [f"{n} {machine['versions'][n]}" if machine["versions"].get(n) else f"{n} (not installed)"
            for n in names if n in machine.get("versions", {})]
    return ", ".join([f"{machine['cpu']}, {machine['cores']} cores, {gpu}", *vers, f"Python {machine['python']}", machine["date"][:10]])


def describe(*packages: str) -> str:
    """The machine line for the scripts that print Markdown (``python -m benchmarks.X``)."""
    return line(info(), *packages)
