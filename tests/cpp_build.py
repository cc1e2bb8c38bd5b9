"""Builds the C++ client (mss_client/cpp) once per test session with CMake.

Without the toolchain (cmake, a C++ compiler, pkg-config, libzmq3-dev, nlohmann-json3-dev) the
C++ tests skip with the reason, except in CI (env CI set), where a missing toolchain fails them.
A compile error always fails.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

SOURCE_DIR = Path(__file__).resolve().parent.parent / "mss_client" / "cpp"


def _missing_toolchain() -> list[str]:
    missing = [tool for tool in ("cmake", "make", "pkg-config") if shutil.which(tool) is None]
    if shutil.which("c++") is None and shutil.which("g++") is None:
        missing.append("g++")
    if "pkg-config" not in missing:
        for module, package in (("libzmq", "libzmq3-dev"), ("nlohmann_json", "nlohmann-json3-dev")):
            if subprocess.run(["pkg-config", "--exists", module]).returncode != 0:
                missing.append(package)
    return missing


@functools.cache
def _build(build_dir: Path) -> Path:
    if missing := _missing_toolchain():
        reason = f"the C++ client needs {', '.join(missing)} (apt-get install cmake g++ make pkg-config libzmq3-dev nlohmann-json3-dev)"
        if os.environ.get("CI"):
            pytest.fail(reason)  # in CI a missing toolchain is a failure, never a silently skipped test
        pytest.skip(reason)
    for command in (["cmake", "-S", str(SOURCE_DIR), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release"],
                    ["cmake", "--build", str(build_dir), "-j", str(os.cpu_count() or 1)]):
        result = subprocess.run(command, capture_output=True, text=True, timeout=600)
        if result.returncode != 0:
            pytest.fail(f"{' '.join(command)} failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}")
    return build_dir / "mss_save_frame"


@pytest.fixture(scope="session")
def cpp_example(tmp_path_factory) -> Path:
    """The built `mss_save_frame` example."""
    return _build(tmp_path_factory.getbasetemp() / "cpp_build")


def read_netpbm(path: Path) -> tuple[bytes, int, int, bytes]:
    """(magic, width, height, pixels) of a binary PPM/PGM with maxval 255 and no comments."""
    data = path.read_bytes()
    header = re.match(rb"(P[56])\s(\d+)\s(\d+)\s255\s", data)  # exactly one whitespace byte before the pixels
    assert header is not None, f"{path}: not a binary PPM/PGM with maxval 255: {data[:20]!r}"
    return header[1], int(header[2]), int(header[3]), data[header.end():]


def run_example(exe: Path, *args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=timeout_s)
