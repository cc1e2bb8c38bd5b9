"""Remeasure scenes.daylight.SKY_IRRADIANCE: the irradiance Blender's physical sky (strength
1) gives a level surface, per sun elevation.

    .venv/bin/python -m benchmarks.sky_irradiance [--elevations 1,2,3,5,...]

Prints the table as Python, to paste into scenes/daylight.py, and each probe's time and its
difference from the table there now (about 2 s a probe on 2 CPU cores: Blender precomputes
the sky for each elevation).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from scenes import daylight


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elevations", default=",".join(f"{e:g}" for e in daylight.SKY_IRRADIANCE))
    args = parser.parse_args(argv)
    import bpy

    from mss_server.blender import sky_probe

    print("SKY_IRRADIANCE = {")
    for elevation in (float(e) for e in args.elevations.split(",")):
        t0 = time.perf_counter()
        world = sky_probe.physical_sky_world(elevation)
        e = sky_probe.level_irradiance(world)
        bpy.data.worlds.remove(world)
        table = daylight.sky_irradiance_per_strength(elevation)
        print(f"    {elevation:.1f}: ({e[0]:.4f}, {e[1]:.4f}, {e[2]:.4f}),"
              f"  # {1e3 * (time.perf_counter() - t0):.0f} ms, {100 * np.max(np.abs(e / table - 1)):.2f} % from the table")
    print("}")


if __name__ == "__main__":
    main()
