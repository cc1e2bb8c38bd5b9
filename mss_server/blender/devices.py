"""Where Blender renders: the CPU (the default), or a GPU when asked (``--device gpu``).

Cycles renders on a GPU through one of its compute backends (OptiX, CUDA, HIP, oneAPI), found
at run time from the drivers this machine has. EEVEE and Workbench draw with OpenGL through
EGL on whatever device the EGL library picks: a GPU when its driver offers a render node
(``/dev/dri/renderD*``, ``/dev/nvidia*``), else Mesa's llvmpipe on the CPU. ``--device gpu``
asks for at least one of the two and says which engines then run where; with neither it is a
clear error instead of a silent CPU run. The render node test is a file's existence: a driver
that has one yet draws in software is not caught (then EEVEE and Workbench run on the CPU).
``--device`` is this process's (and its local workers'): a remote ``mss worker`` takes its own.
"""

from __future__ import annotations

import glob
import logging

import bpy

log = logging.getLogger(__name__)

CYCLES_GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "ONEAPI")  # in order of preference
DEVICES = ("cpu", "gpu")


class NoGpuError(ValueError):
    """--device gpu on a machine without one: a bad argument for this machine (exit 2)."""


def opengl_render_nodes() -> list[str]:
    """The device files through which EGL can draw on a GPU (none: llvmpipe, on the CPU)."""
    return sorted(glob.glob("/dev/dri/renderD*") + [p for p in glob.glob("/dev/nvidia*") if p[len("/dev/nvidia"):].isdigit()])


def cycles_gpu() -> tuple[str, list[str]] | None:
    """Enable the GPUs of Cycles' first backend that has any: (backend, device names), or
    None (then Cycles stays on the CPU)."""
    prefs = bpy.context.preferences.addons["cycles"].preferences
    for backend in CYCLES_GPU_BACKENDS:
        try:
            prefs.compute_device_type = backend
        except (TypeError, ValueError):  # a backend this build of Blender lacks
            continue
        prefs.refresh_devices()
        gpus = [d for d in prefs.devices if d.type == backend]
        if gpus:
            for d in prefs.devices:
                d.use = d.type == backend
            return backend, [d.name for d in gpus]
    prefs.compute_device_type = "NONE"
    return None


def use(device: str) -> str | None:
    """Set Blender up for ``device``; the Cycles device to render on ("GPU"/"CPU"), None for
    the CPU default. Raises NoGpuError for "gpu" on a machine without one."""
    if device not in DEVICES:
        raise ValueError(f"device {device!r}: give one of {', '.join(DEVICES)}")
    if device == "cpu":
        return None
    cycles, nodes = cycles_gpu(), opengl_render_nodes()
    if cycles is None and not nodes:
        raise NoGpuError("--device gpu: this machine has no GPU that Blender can use: Cycles found no "
                         f"{'/'.join(CYCLES_GPU_BACKENDS)} device (only the CPU) and there is no GPU render node "
                         "(/dev/dri/renderD*, /dev/nvidia*) for EEVEE and Workbench, which would draw with llvmpipe "
                         "on the CPU. Leave --device out (or give --device cpu) to render on the CPU.")
    if cycles is None:
        log.warning("--device gpu: Cycles finds no GPU and renders on the CPU; EEVEE and Workbench draw through %s", ", ".join(nodes))
    else:
        log.info("--device gpu: Cycles on %s (%s)%s", cycles[0], ", ".join(cycles[1]),
                 f"; EEVEE and Workbench through {', '.join(nodes)}" if nodes else "; no GPU render node: EEVEE and Workbench on llvmpipe")
    return "GPU" if cycles is not None else "CPU"


__all__ = ["CYCLES_GPU_BACKENDS", "DEVICES", "NoGpuError", "cycles_gpu", "opengl_render_nodes", "use"]
