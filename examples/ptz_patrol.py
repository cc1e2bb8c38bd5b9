"""A PTZ patrol: save presets, then visit them in turn; the head moves at its speed limits.

    mss serve --scene test &
    python examples/ptz_patrol.py --rounds 1

On demand, so the head's travel is measured in simulation time: each leg takes
max(|Δpan|/max_pan_dps, |Δtilt|/max_tilt_dps, |Δfov|/max_zoom_dps) seconds.
"""

import argparse
from pathlib import Path

from mss_client.client import Client
from mss_client.images import write_pass

parser = argparse.ArgumentParser()
parser.add_argument("--connect", default="tcp://127.0.0.1:5555")
parser.add_argument("--rounds", type=int, default=1)
parser.add_argument("--size", default="160x120")
parser.add_argument("--out", default="out/ptz_patrol")
args = parser.parse_args()
width, height = (int(v) for v in args.size.split("x"))
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

STOPS = {"crossing": (90.0, -25.0, 50.0), "bus_stop": (20.0, -15.0, 35.0), "square": (160.0, -30.0, 70.0)}

with Client(args.connect, name="ptz patrol", timeout_s=30.0) as mss:
    mode_before = mss.status().mode
    mss.set_mode("on_demand")
    head = mss.create_camera("patrol", type="ptz", position_m=(0, -8.5, 6), width_px=width, height_px=height, fps=10,
                             ptz={"max_pan_dps": 60, "max_tilt_dps": 30, "max_zoom_dps": 20})
    try:
        frames = head.frames()
        for name, (pan, tilt, fov) in STOPS.items():  # teach the presets: go there, save
            head.rotate(pan_deg=pan, tilt_deg=tilt)
            head.zoom(fov)
            while (head.refresh().pan_deg, head.tilt_deg, head.fov_deg) != (pan, tilt, fov):
                next(frames)
            head.save_preset(name)
        print(f"presets: {', '.join(head.presets)}")
        limits = head.info.ptz
        for round_ in range(args.rounds):
            for name, (pan, tilt, fov) in STOPS.items():
                was = head.refresh().info
                d_pan = abs((pan - was.pan_deg + 180.0) % 360.0 - 180.0)  # the head turns the short way
                expected_s = max(d_pan / limits.max_pan_dps, abs(tilt - was.tilt_deg) / limits.max_tilt_dps,
                                 abs(fov - was.params.fov_deg) / limits.max_zoom_dps)
                head.goto_preset(name)
                start = next(frames).header.sim_time_s
                while True:
                    frame = next(frames)
                    info = head.refresh().info
                    if (info.pan_deg, info.tilt_deg, info.params.fov_deg) == (pan, tilt, fov):
                        break
                arrived = next(frames)  # the first frame taken at the preset
                write_pass(out / f"{round_}_{name}.png", "rgb", arrived["rgb"])
                print(f"round {round_} {name:<9} reached in {arrived.header.sim_time_s - start:.2f} s of simulation "
                      f"(speed limits allow {expected_s:.2f} s): "
                      f"pan {info.pan_deg:g}° tilt {info.tilt_deg:g}° fov {info.params.fov_deg:g}°")
    finally:
        head.close()
        mss.set_mode(mode_before)
