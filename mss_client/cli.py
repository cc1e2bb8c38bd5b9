"""The `mss` command. Server-side subcommands load Blender only when they run."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path


def _cmd_scenes(args: argparse.Namespace) -> int:
    import scenes

    for name, description in scenes.describe():
        print(f"{name:<12} {description}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    try:
        from mss_server.render_job import RenderJob, run
        from mss_server.renderer import RenderPass, RenderQuality
    except ImportError as exc:  # pragma: no cover - depends on the install
        print(f"mss render needs the server extra: pip install 'mss[server]' ({exc})", file=sys.stderr)
        return 2
    try:
        passes = RenderPass.parse_list(args.passes)
        quality = RenderQuality(engine=args.engine, samples=args.samples, denoise=args.denoise)
    except ValueError as exc:
        print(f"mss render: {exc}", file=sys.stderr)
        return 2
    job = RenderJob(
        scene=args.scene,
        out_dir=Path(args.out),
        passes=passes,
        quality=quality,
        width_px=args.width,
        height_px=args.height,
        depth_format=args.depth_format,
        cameras=args.cameras.split(",") if args.cameras else None,
    )
    try:
        run(job)
    except KeyError as exc:
        print(f"mss render: {exc.args[0]}", file=sys.stderr)
        return 2
    return 0


def _size(text: str) -> int:
    value = int(text)
    if not 16 <= value <= 3840:
        raise argparse.ArgumentTypeError(f"{value} px is outside 16…3840")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mss", description="MSS: multi-camera render server on Blender")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scenes", help="list the scenes")
    p.set_defaults(func=_cmd_scenes)

    p = sub.add_parser("render", help="render every camera of a scene once and write the passes")
    p.add_argument("--scene", default="test")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--width", type=_size, help="override the cameras' width in pixels")
    p.add_argument("--height", type=_size, help="override the cameras' height in pixels")
    p.add_argument("--engine", choices=["workbench", "cycles", "eevee"], default="workbench")
    p.add_argument("--samples", type=int, default=1, help="Cycles/EEVEE samples or Workbench AA samples")
    p.add_argument("--denoise", action="store_true", help="Cycles: OpenImageDenoise")
    p.add_argument("--passes", default="rgb,semantic,instance,depth", help="comma-separated: rgb,semantic,instance,depth")
    p.add_argument("--cameras", help="comma-separated camera names (default: all)")
    p.add_argument("--depth-format", choices=["png", "exr"], default="png", help="png: uint16 mm; exr: float32 m")
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
