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
        from mss_server.renderer import RenderPass
    except ImportError as exc:  # pragma: no cover - depends on the install
        print(f"mss render needs the server extra: pip install 'mss[server]' ({exc})", file=sys.stderr)
        return 2
    try:
        passes = RenderPass.parse_list(args.passes)
        quality = _quality(args)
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
        device=args.device,
    )
    try:
        run(job)
    except KeyError as exc:
        print(f"mss render: {exc.args[0]}", file=sys.stderr)
        return 2
    except ValueError as exc:  # e.g. a .blend file whose objects lack a class, --device gpu without one
        print(f"mss render: {exc}", file=sys.stderr)
        return 2
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    try:
        from mss_server.server import Server
        from mss_server.service import ServiceSettings
        from mss_server.workers.serve import describe_workers, serve_renderer
    except ImportError as exc:  # pragma: no cover - depends on the install
        print(f"mss serve needs the server extra: pip install 'mss[server]' ({exc})", file=sys.stderr)
        return 2
    from mss_server.persistence import StateFileError, StateStore
    from mss_server.render_job import load_scene_or_blend

    try:
        if args.state:  # before Blender loads: a state file no write would reach refuses the start
            StateStore(args.state).probe()
    except StateFileError as exc:
        print(f"mss serve: {exc}", file=sys.stderr)
        return 2
    try:
        spec = _serve_spec(args) or load_scene_or_blend(args.scene)
        quality = _quality(args)
    except (KeyError, ValueError) as exc:
        print(f"mss serve: {exc.args[0] if isinstance(exc, KeyError) else exc}", file=sys.stderr)
        return 2
    import zmq

    try:  # Blender in this process (--workers 0), or render worker processes
        renderer = serve_renderer(spec, args.bind, args.workers, args.worker_bind, verbose=args.verbose, device=args.device)
    except (zmq.ZMQError, RuntimeError, ValueError) as exc:
        where = "render workers: " if args.workers or args.worker_bind else ""
        print(f"mss serve: {where}{exc}", file=sys.stderr)
        return 2
    if (workers_line := describe_workers(renderer)) is not None:
        print(f"mss serve: {workers_line}", flush=True)
    settings = ServiceSettings(mode=args.mode, real_time_factor=args.real_time_factor, lease_timeout_s=args.lease_timeout, quality=quality,
                               access=access_policy(args),
                               state_path=args.state, state_fsync=args.state_fsync, record_world=args.record_world, replay_world=args.replay_world,
                               record_step_s=args.record_step)
    if (args.curve_server_key is None) != (args.curve_clients is None):
        renderer.close()
        print("mss serve: CURVE needs both --curve-server-key and --curve-clients", file=sys.stderr)
        return 2
    curve = (args.curve_server_key, args.curve_clients) if args.curve_server_key else None
    try:
        server = Server(spec, renderer, args.bind, args.publish, settings, curve=curve)
    except zmq.ZMQError as exc:
        renderer.close()
        print(f"mss serve: cannot bind {args.bind} / {args.publish or 'control port + 1'}: {exc}; choose others with --bind/--publish", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:  # a bad --state file or CURVE key, a world recording of another scene
        renderer.close()
        print(f"mss serve: {exc}", file=sys.stderr)
        return 2
    server.install_signal_handlers()
    restored = f", state {args.state}" if args.state else ""
    restored += f", recording the world to {args.record_world}" if args.record_world else ""
    restored += f", replaying the world of {args.replay_world}" if args.replay_world else ""
    print(f"mss serve: scene {spec.name!r} on {server.bind}, frames on {server.publish_endpoint} ({server.service.mode}, {args.engine}"
          f"{', CURVE' if curve else ''}{restored}); Ctrl-C stops", flush=True)
    server.serve_forever()
    print("mss serve: stopped", flush=True)
    return 0


def _serve_spec(args: argparse.Namespace):
    """The scene of --scenario and the knobs (--seed --hour --weather --people --vehicles), or None."""
    knobs = {k: getattr(args, k) for k in ("seed", "hour", "weather", "people", "vehicles")}
    if args.scenario is None and all(v is None for v in knobs.values()):
        return None
    from scenes import scenario as sc

    base = sc.load_scenario(args.scenario) if args.scenario else sc.for_scene(args.scene)
    chosen = sc.with_overrides(base, **knobs)
    if chosen.rig:
        print(f"mss serve: scenario {chosen.name!r}: its cameras are in {chosen.rig} (Client.create_rig, mss record --rig)", flush=True)
    return sc.build(chosen)


def _add_scenario_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", help="a scenario file or a shipped one by name (scenes/scenarios/, docs/scenarios.md)")
    p.add_argument("--seed", type=_count(0), help="the world's seed: traffic, crowd and the people's looks")
    p.add_argument("--hour", type=_finite, help="time of day, 0-24")
    p.add_argument("--weather", choices=["clear", "overcast", "fog", "rain"])
    p.add_argument("--people", type=_count(0), help="people in the hall (up to 400)")
    p.add_argument("--vehicles", type=_count(0), help="motor vehicles in the city (up to 600)")


def _cmd_worker(args: argparse.Namespace) -> int:
    try:
        from mss_server.workers.worker import main
    except ImportError as exc:  # pragma: no cover - depends on the install
        print(f"mss worker needs the server extra: pip install 'mss[server]' ({exc})", file=sys.stderr)
        return 2
    if args.heartbeat <= 0 or args.liveness < 1:
        print("mss worker: --heartbeat must be > 0 and --liveness >= 1", file=sys.stderr)
        return 2
    return main(args.connect, args.heartbeat, args.liveness, args.exit_on_goodbye, args.parent_pid, device=args.device)


def _add_device_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", choices=["cpu", "gpu"], default="cpu",
                   help="where Blender renders: gpu needs one (Cycles: OptiX/CUDA/HIP/oneAPI; EEVEE, Workbench: a GPU render node), else a clear error")


def _add_reliability_flags(p: argparse.ArgumentParser) -> None:
    try:
        from mss_server.access import DEFAULT_MAX_CAMERAS, DEFAULT_MAX_PIXEL_RATE
    except ImportError:  # a client-only install (the GUI's): `mss serve` itself says it needs the server extra
        DEFAULT_MAX_CAMERAS = DEFAULT_MAX_PIXEL_RATE = None

    p.add_argument("--state", help="file (or folder) where the cameras and settings persist; restored at start")
    p.add_argument("--state-fsync", action="store_true", help="fsync every state write (survives power loss; ~10× slower writes)")
    p.add_argument("--allow-foreign-control", action="store_true", help="let any client change or delete any client's cameras")
    p.add_argument("--max-cameras", type=_count(0), default=DEFAULT_MAX_CAMERAS, help="user cameras per client")
    p.add_argument("--max-pixel-rate", type=_positive, default=DEFAULT_MAX_PIXEL_RATE and DEFAULT_MAX_PIXEL_RATE / 1e6,
                   help="megapixels per second per client, summed over its streaming cameras (width × height × fps)")
    p.add_argument("--curve-server-key", help="CURVE: the server's .key_secret file (mss keys); needs --curve-clients")
    p.add_argument("--curve-clients", help="CURVE: folder of the public keys (.key) of the clients allowed to connect")


def access_policy(args: argparse.Namespace):
    """The ownership and quota settings of `mss serve`'s flags (--max-pixel-rate is in Mpx/s)."""
    from mss_server.access import AccessPolicy

    return AccessPolicy(allow_foreign_control=args.allow_foreign_control, max_cameras=args.max_cameras,
                        max_pixel_rate=args.max_pixel_rate * 1e6)


def _cmd_keys(args: argparse.Namespace) -> int:
    from mss_client.security import generate_keys

    try:
        written = generate_keys(args.out, args.names.split(","))
    except (OSError, ValueError) as exc:
        print(f"mss keys: {exc}", file=sys.stderr)
        return 2
    for path in written:
        print(path)
    return 0


def _connect(args):
    from mss_client.client import Client

    server_key, client_keys = getattr(args, "curve_server_public_key", None), getattr(args, "curve_client_keys", None)
    return Client(args.connect, name=f"mss {args.command}", timeout_s=args.timeout,
                  curve_server_public_key=server_key, curve_client_keys=client_keys)


def _add_curve_client_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--curve-server-public-key", help="CURVE: the server's .key file (with --curve-client-keys)")
    p.add_argument("--curve-client-keys", help="CURVE: this client's .key_secret file")


def _cmd_cameras(args: argparse.Namespace) -> int:
    from mss_client.errors import MSSError

    try:
        with _connect(args) as client:
            cameras = client.list_cameras()
            status = client.status()
            stats = {s.name: s for s in status.cameras}
    except MSSError as exc:
        print(f"mss cameras: {exc}", file=sys.stderr)
        return 1
    print(f"{'name':<16} {'kind':<6} {'type':<7} {'size':>10} {'fps':>5} {'delivered':>9} {'sent':>6} {'dropped':>7} {'q-drop':>6} {'errors':>6}  streaming")
    for cam in cameras:
        s = stats[cam.name]
        size = f"{cam.params.width_px}×{cam.params.height_px}"
        print(f"{cam.name:<16} {cam.kind:<6} {cam.type:<7} {size:>10} {cam.params.fps:>5g} {s.delivered_fps:>9.1f} {s.frames_sent:>6} {s.dropped:>7} {s.publish_dropped:>6} {s.render_errors:>6}  {'yes' if s.streaming else 'no'}")
        if s.last_error:
            print(f"{'':<16} last render error: {s.last_error}")
    if status.state_error:
        print(f"state file not written: {status.state_error}")
    for w in status.workers:  # render worker processes (mss serve --workers / mss worker)
        print(f"worker {w.id} pid {w.pid} on {w.host}{'' if w.ready else ' (loading)'}: {', '.join(w.cameras) or 'no cameras'}")
    return 0


def _cmd_snapshot(args: argparse.Namespace) -> int:
    from mss_client.errors import MSSError
    from mss_client.images import write_pass
    from mss_client.snapshot import snapshot

    try:
        with _connect(args) as client:
            if args.rig:
                client.create_rig(args.rig)
            frame = snapshot(client, args.camera, args.pass_name, timeout_s=args.timeout)
    except MSSError as exc:
        print(f"mss snapshot: {exc}", file=sys.stderr)
        return 1
    path = write_pass(Path(args.out), args.pass_name, frame[args.pass_name])
    h = frame.header
    print(f"{path}: camera {h.camera} seq {h.seq} tick {h.tick} t={h.sim_time_s:.3f} s {h.width_px}×{h.height_px}")
    return 0


def _cmd_record_ray(args: argparse.Namespace, cameras: list[str], reid: dict | None) -> int:
    """mss record --ray: the recording rendered by Ray actors (mss_server/distributed/ray_record.py)."""
    from mss_client.dataset import DatasetError
    from mss_client.errors import MSSError
    from mss_server.distributed.ray_record import RayMissing, import_ray, record_on_ray
    from mss_server.renderer import PRESETS

    try:
        import_ray()
    except RayMissing as exc:
        print(f"mss record: {exc}", file=sys.stderr)
        return 2
    if not args.scene:
        print("mss record: --ray needs --scene (the actors build it; no server is asked)", file=sys.stderr)
        return 2
    if args.quality is not None and args.quality not in PRESETS:
        print(f"mss record: unknown quality preset {args.quality!r}; presets: {', '.join(PRESETS)}", file=sys.stderr)
        return 2
    try:
        counts = record_on_ray(args.out, args.frames, args.scene, cameras=cameras, rig=args.rig, passes=args.passes.split(","),
                               depth_format=args.depth_format, depth_scale_m=args.depth_scale_m, reid=reid,
                               quality=PRESETS[args.quality] if args.quality else None, replay_world=args.replay_world,
                               record_world=args.record_world, address=None if args.ray == "local" else args.ray,
                               actors_per_node=args.actors_per_node, chunk_frames=args.chunk_frames)
    except KeyboardInterrupt:
        return _record_interrupted(args.out)
    except (MSSError, DatasetError, ValueError, KeyError) as exc:
        print(f"mss record: {exc.args[0] if isinstance(exc, KeyError) else exc}", file=sys.stderr)
        return 1
    return _record_done(args.out, counts)


def _record_interrupted(out: str) -> int:
    print(f"mss record: interrupted; the frames so far are in {out} with their ground truth: "
          "run the same command again to record the rest", file=sys.stderr)
    return 130


def _record_done(out: str, counts: dict) -> int:
    frames = ", ".join(f"{cam} {n}" for cam, n in counts["frames"].items())
    print(f"{out}: frames {frames}; {counts['coco_annotations']} boxes, {counts['world_events']} world events, "
          f"{counts['view_events']} view events, {counts['handovers']} hand-overs")
    return 0


def _cmd_record_vary(args: argparse.Namespace, cameras: list[str], reid: dict | None) -> int:
    """mss record --scenario FILE --vary N: N runs, seeds from --master-seed, a server each (mss_client/vary.py)."""
    import shlex

    from mss_client.dataset import DatasetError
    from mss_client.errors import MSSError
    from mss_client.vary import record_varied

    if not args.scenario:
        print("mss record: --vary needs --scenario (each run serves it with its own seed)", file=sys.stderr)
        return 2
    try:
        summary = record_varied(args.scenario, args.vary, args.master_seed, args.out, args.frames, cameras=cameras or None, rig=args.rig,
                                serve_args=shlex.split(args.serve_args or ""), passes=args.passes.split(","), depth_format=args.depth_format,
                                timeout_s=max(args.timeout, 60.0), depth_scale_m=args.depth_scale_m, reid=reid)
    except KeyboardInterrupt:
        print(f"mss record: interrupted; run the same command again to record the remaining runs into {args.out}", file=sys.stderr)
        return 130
    except (MSSError, DatasetError, ValueError) as exc:
        print(f"mss record: {exc}", file=sys.stderr)
        return 1
    seeds = ", ".join(str(r["seed"]) for r in summary["runs"])
    print(f"{args.out}: {len(summary['runs'])} runs (seeds {seeds}; master seed {args.master_seed}), parameters in runs.json")
    return 0


def _cmd_record(args: argparse.Namespace) -> int:
    from mss_client.dataset import DatasetError
    from mss_client.errors import MSSError, NotOwner
    from mss_client.record import record

    from mss_client.client import Client

    cameras = [c for c in (args.cameras or "").split(",") if c]
    reid = {"min_height_px": args.reid_min_height, "min_visibility": args.reid_min_visibility} if args.reid else None
    if args.ray is not None:
        return _cmd_record_ray(args, cameras, reid)
    if args.vary is not None:
        return _cmd_record_vary(args, cameras, reid)
    try:
        # With --owner-key: the owner of the cameras a program made with the same key; no
        # goodbye at the end, which would delete that program's cameras.
        client = _connect(args) if args.owner_key is None else Client(
            args.connect, name="mss record", timeout_s=args.timeout, owner_key=args.owner_key, goodbye_on_close=False,
            curve_server_public_key=getattr(args, "curve_server_public_key", None), curve_client_keys=getattr(args, "curve_client_keys", None))
        with client:
            counts = record(client, args.out, args.frames, cameras=cameras, rig=args.rig, passes=args.passes.split(","),
                            depth_format=args.depth_format, timeout_s=max(args.timeout, 60.0), depth_scale_m=args.depth_scale_m,
                            reid=reid)
    except KeyboardInterrupt:
        return _record_interrupted(args.out)
    except (MSSError, DatasetError, ValueError) as exc:
        print(f"mss record: {exc}", file=sys.stderr)
        if isinstance(exc, NotOwner) and args.owner_key is None:
            print("mss record: a camera your program made with Client(..., owner_key=KEY) is recorded with --owner-key KEY",
                  file=sys.stderr)
        return 1
    return _record_done(args.out, counts)


def _cmd_control(args: argparse.Namespace) -> int:
    from mss_client.gui.commands import control

    return control(args)


def _cmd_insert(args: argparse.Namespace) -> int:
    from mss_client.gui.commands import insert

    return insert(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    try:
        from benchmarks.suite import main_from_args
    except ImportError as exc:  # pragma: no cover - depends on the install
        print(f"mss bench needs the server and dev extras: pip install 'mss[server,dev]' ({exc})", file=sys.stderr)
        return 2
    return main_from_args(args)


def _quality(args: argparse.Namespace):
    """A named preset (--quality), or --engine/--samples/--denoise; Workbench without
    --samples is the ``standard`` preset (FXAA)."""
    from mss_server.renderer import PRESETS, RenderQuality

    if args.quality:
        if args.quality not in PRESETS:
            raise ValueError(f"unknown quality preset {args.quality!r}; presets: {', '.join(PRESETS)}")
        return PRESETS[args.quality]
    if args.samples is None and args.engine == "workbench" and not args.denoise:
        return PRESETS["standard"]
    return RenderQuality(engine=args.engine, samples=args.samples or 1, denoise=args.denoise)


def _size(text: str) -> int:
    value = int(text)
    if not 16 <= value <= 3840:
        raise argparse.ArgumentTypeError(f"{value} px is outside 16…3840")
    return value


def _count(least: int):
    """An argparse type: a whole number ≥ ``least``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"{value} is below {least}")
        return value
    return parse


def _positive(text: str) -> float:
    """An argparse type: a finite number > 0 (seconds, factors, rates)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number above 0")
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value


def _fraction(text: str) -> float:
    """An argparse type: a number in 0 … 1 (fractions: visibility)."""
    value = _finite(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is not in 0 … 1")
    return value


def _endpoint(text: str) -> str:
    """An argparse type: a ZeroMQ endpoint; tcp:// needs a host and a port in 1…65535 (or *)."""
    scheme, sep, rest = text.partition("://")
    if not sep or scheme not in ("tcp", "ipc", "inproc") or not rest:
        raise argparse.ArgumentTypeError(f"{text!r} is not an endpoint like tcp://127.0.0.1:5555 or ipc:///tmp/mss")
    if scheme == "tcp":
        host, colon, port = rest.rpartition(":")
        if not colon or not host:
            raise argparse.ArgumentTypeError(f"{text!r} needs a host and a port, like tcp://127.0.0.1:5555")
        if port != "*" and not (port.isdigit() and 1 <= int(port) <= 65535):
            raise argparse.ArgumentTypeError(f"port {port!r} of {text!r} is not in 1…65535")
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mss", description="MSS: multi-camera render server on Blender")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scenes", help="list the scenes")
    p.set_defaults(func=_cmd_scenes)

    p = sub.add_parser("render", help="render every camera of a scene once and write the passes")
    p.add_argument("--scene", default="test", help="a scene name (mss scenes) or a path to your own .blend file")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--width", type=_size, help="override the cameras' width in pixels")
    p.add_argument("--height", type=_size, help="override the cameras' height in pixels")
    p.add_argument("--engine", choices=["workbench", "cycles", "eevee"], default="workbench")
    p.add_argument("--samples", type=_count(1), help="Cycles/EEVEE samples (default 1) or Workbench AA samples (1 off, 2–4 FXAA: the default, 5–32)")
    p.add_argument("--denoise", action="store_true", help="Cycles: OpenImageDenoise")
    p.add_argument("--quality", help="a preset instead of --engine/--samples/--denoise: preview, standard, workbench, cycles_fast, cycles, eevee")
    p.add_argument("--passes", default="rgb,semantic,instance,depth", help="comma-separated: rgb,semantic,instance,depth")
    p.add_argument("--cameras", help="comma-separated camera names (default: all)")
    p.add_argument("--depth-format", choices=["png", "exr"], default="png", help="png: uint16 mm; exr: float32 m")
    _add_device_flag(p)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("serve", help="run a scene server (ZeroMQ control + frame broadcast)")
    p.add_argument("--scene", default="test")
    p.add_argument("--bind", type=_endpoint, default="tcp://127.0.0.1:5555", help="control endpoint (loopback by default)")
    p.add_argument("--publish", type=_endpoint, help="frame endpoint (default: the control port + 1)")
    p.add_argument("--engine", choices=["workbench", "cycles", "eevee"], default="workbench")
    p.add_argument("--samples", type=_count(1), help="Cycles/EEVEE samples (default 1) or Workbench AA samples (1 off, 2–4 FXAA: the default, 5–32)")
    p.add_argument("--denoise", action="store_true")
    p.add_argument("--quality", help="a preset instead of --engine/--samples/--denoise: preview, standard, workbench, cycles_fast, cycles, eevee")
    _add_device_flag(p)
    p.add_argument("--mode", choices=["continuous", "on_demand"], default="continuous")
    p.add_argument("--real-time-factor", type=_positive, default=1.0, help="continuous mode: simulation seconds per wall second")
    p.add_argument("--lease-timeout", type=_positive, default=10.0, help="on demand: seconds of silence before a client leaves the barrier")
    world = p.add_mutually_exclusive_group()
    world.add_argument("--record-world", metavar="FILE", help="record every world state to FILE (.jsonl.gz) to replay it later")
    world.add_argument("--replay-world", metavar="FILE", help="serve the world recorded in FILE instead of simulating it")
    p.add_argument("--record-step", type=_positive, default=1 / 30, metavar="S",
                   help="recording grid between rendered instants (default 1/30 s: cameras at any rate dividing 30 fps replay exactly)")
    _add_reliability_flags(p)
    p.add_argument("--workers", type=_count(0), default=0, help="render worker processes to start (0: render in this process)")
    p.add_argument("--worker-bind", type=_endpoint, help="where render workers connect (default: the control port + 2; "
                                         "bind a non-loopback address to let `mss worker` join from other machines)")
    _add_scenario_flags(p)
    p.set_defaults(func=_cmd_serve)

    p = sub.add_parser("worker", help="a render worker for a server's pool (mss serve --workers / --worker-bind)")
    p.add_argument("--connect", type=_endpoint, default="tcp://127.0.0.1:5557", help="the server's worker endpoint (its control port + 2)")
    p.add_argument("--heartbeat", type=_positive, default=1.0, help="seconds between heartbeats until the server tells its own")
    p.add_argument("--liveness", type=_count(1), default=5, help="heartbeats missed before the server counts as gone (reconnect); "
                                                          "the server's value once it told it")
    p.add_argument("--exit-on-goodbye", action="store_true", help="stop when the server stops, instead of waiting for it to return")
    p.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)  # set by mss serve --workers: end with that process
    _add_device_flag(p)
    p.set_defaults(func=_cmd_worker)

    p = sub.add_parser("keys", help="generate CURVE key pairs (for --curve-server-key / --curve-clients)")
    p.add_argument("--out", required=True, help="folder to write NAME.key and NAME.key_secret into")
    p.add_argument("--names", default="server,client", help="comma-separated key names")
    p.set_defaults(func=_cmd_keys)

    for name, helptext, func in (("cameras", "list a server's cameras with requested and delivered fps", _cmd_cameras),
                                 ("snapshot", "save one frame of one camera", _cmd_snapshot)):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--connect", type=_endpoint, default="tcp://127.0.0.1:5555")
        p.add_argument("--timeout", type=_positive, default=10.0, help="seconds to wait for the server")
        _add_curve_client_flags(p)
        if name == "snapshot":
            p.add_argument("--camera", required=True)
            p.add_argument("--rig", help="a camera rig file (TOML): create its cameras first (deleted afterwards); --camera names one")
            p.add_argument("--out", required=True, help="file to write (.png; .exr for float depth)")
            p.add_argument("--pass", dest="pass_name", choices=["rgb", "semantic", "depth", "instance"], default="rgb")
        p.set_defaults(func=func)

    p = sub.add_parser("record", help="record a dataset: every pass of every frame of some cameras, with ground truth (docs/datasets.md)")
    p.add_argument("--connect", type=_endpoint, default="tcp://127.0.0.1:5555")
    p.add_argument("--timeout", type=_positive, default=10.0, help="seconds to wait for the server")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--cameras", help="comma-separated names of existing cameras")
    which.add_argument("--rig", help="a camera rig file (TOML): its cameras are created for the recording and deleted after")
    p.add_argument("--frames", type=_count(1), required=True, help="frames per camera (an interrupted recording resumes to this count)")
    p.add_argument("--scenario", help="with --vary: the scenario each run serves (docs/scenarios.md)")
    p.add_argument("--vary", type=_count(1), metavar="N", help="record N runs of --scenario, each in its own server, seeds from --master-seed")
    p.add_argument("--master-seed", type=_count(0), default=0, help="--vary: the seed the runs' seeds are drawn from (default 0)")
    p.add_argument("--serve-args", help="--vary: more flags for each run's mss serve, e.g. \"--engine cycles\"")
    p.add_argument("--out", required=True, help="dataset folder")
    p.add_argument("--passes", default="rgb,semantic,instance,depth", help="comma-separated: rgb,semantic,instance,depth")
    p.add_argument("--depth-format", choices=["exr", "png"], default="exr",
                   help="exr: float32 metres (default); png: uint16 at --depth-scale-m metres per unit")
    p.add_argument("--depth-scale-m", type=_positive, default=1 / 32, help="depth PNG: metres per unit (default 1/32: up to 2048 m)")
    p.add_argument("--reid", action="store_true", help="also export person crops in the Market-1501 layout (DIR/reid/)")
    p.add_argument("--reid-min-height", type=_count(1), default=32, metavar="PX", help="ReID: smallest crop height (default 32)")
    p.add_argument("--reid-min-visibility", type=_fraction, default=0.5, help="ReID: least fraction seen (default 0.5)")
    p.add_argument("--owner-key", help="act as the owner of the cameras a program made with Client(..., owner_key=KEY)")
    ray = p.add_argument_group("Ray (the ray extra: pip install 'mss[ray]'; docs/scale_out.md)")
    ray.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                     help="render on Ray actors instead of a server: no ADDRESS = a local Ray, else ray://HOST:10001 or auto")
    ray.add_argument("--scene", help="--ray: the scene (name or .blend)")
    ray.add_argument("--replay-world", metavar="FILE", help="--ray: the world recording to render (else one is recorded first)")
    ray.add_argument("--record-world", metavar="FILE", help="--ray: where to record the world (default DIR/world.jsonl.gz)")
    ray.add_argument("--quality", help="--ray: a render preset (preview, standard, workbench, cycles_fast, cycles, eevee; default standard)")
    ray.add_argument("--actors-per-node", type=_count(1), default=1, help="--ray: Blender actors per node (default 1, with every CPU)")
    ray.add_argument("--chunk-frames", type=_count(1), help="--ray: frames per task (default: about 4 tasks per actor, at most 100)")
    p.set_defaults(func=_cmd_record)

    # The GUI tools (the gui extra: OpenCV with windows; docs/gui.md).
    p = sub.add_parser("control", help="a window with a camera's live frames and keys to steer it (needs the gui extra)")
    p.add_argument("--connect", type=_endpoint, default="tcp://127.0.0.1:5555")
    p.add_argument("--timeout", type=_positive, default=10.0, help="seconds to wait for the server")
    p.add_argument("--camera", action="append", help="camera to show; repeat to switch between several with n/p (default: all)")
    p.add_argument("--rig", help="a camera rig file (TOML): its cameras are created, shown, and deleted when the window closes")
    p.set_defaults(func=_cmd_control)
    p = sub.add_parser("insert", help="a top-down map of the scene: click to place a camera, drag to aim it (needs the gui extra)")
    p.add_argument("--connect", type=_endpoint, default="tcp://127.0.0.1:5555")
    p.add_argument("--timeout", type=_positive, default=30.0, help="seconds to wait for the server (the map is rendered first)")
    p.add_argument("--map-width", type=_size, default=512, help="map width in pixels (its height follows the scene)")
    p.add_argument("--cut-height", type=_finite, help="leave out what is above this height in metres (a hall's ceiling)")
    p.add_argument("--size", default="640x480", help="new cameras' image size, WxH")
    p.add_argument("--fps", type=_positive, default=10.0, help="new cameras' frame rate")
    p.set_defaults(func=_cmd_insert)

    p = sub.add_parser("bench", help="run the benchmarks: JSON results and docs/benchmarks.md (see benchmarks/README.md)")
    p.add_argument("--quick", action="store_true", help="< 5 min on 2 cores; writes build/bench-quick/ unless --out/--docs-dir say otherwise")
    p.add_argument("--out", help="results JSON (default docs/benchmarks.json; quick: build/bench-quick/benchmarks.json)")
    p.add_argument("--only", help="comma-separated sections (encoding,render,server_cameras,fps_setting,latency,world_step,scene_budget,pareto)")
    p.add_argument("--no-docs", action="store_true", help="write the JSON only")
    p.add_argument("--docs-dir", help="where benchmarks.md and images/bench/ go (default docs/; quick: build/bench-quick/)")
    p.add_argument("--report-only", action="store_true", help="measure nothing: regenerate the report from --out")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
