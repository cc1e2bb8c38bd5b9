"""`mss bench`: run the benchmark sections, write their results as JSON, regenerate the report.

    mss bench [--quick] [--out FILE] [--only SECTION,...] [--no-docs] [--docs-dir DIR] [--report-only]

A full run writes ``docs/benchmarks.json`` and regenerates ``docs/benchmarks.md`` with its
plots in ``docs/images/bench/``. A quick run (< 5 min on 2 cores: fewer sizes, cameras and
repeats, a 160×120 quality study, short server runs) writes ``build/bench-quick/`` — its
JSON, report and plots — so that it never overwrites the committed full figures; pass
``--docs-dir docs`` to publish a quick run on purpose. ``--only`` runs some sections and
merges them into an existing results file of the same kind (quick or full), so one section
can be re-measured without the others. Every section records the machine it ran on.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path

from benchmarks import machine

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parent.parent  # the checkout: `mss bench` works from anywhere in it
SCHEMA = 1


def _render(quick: bool) -> dict:
    from benchmarks import render_paths

    return render_paths.measure(quick)


def _server_cameras(quick: bool) -> dict:
    from benchmarks import server_fps

    return server_fps.cameras_sweep(quick)


def _fps_setting(quick: bool) -> dict:
    from benchmarks import server_fps

    return server_fps.fps_setting_sweep(quick)


def _latency(quick: bool) -> dict:
    from benchmarks import server_fps

    return server_fps.latency_sweep(quick)


def _encoding(quick: bool) -> dict:
    from benchmarks import encoding

    return encoding.measure(quick)


def _world_step(quick: bool) -> dict:
    from benchmarks import world_step

    return world_step.measure(quick)


def _scene_budget(quick: bool) -> dict:
    from benchmarks import scene_budget

    return scene_budget.measure(cycles=not quick, reps=3 if quick else 5, dense=not quick)


def _pareto(quick: bool) -> dict:
    from benchmarks import quality_pareto

    result = quality_pareto.measure(quick)
    if not quick:  # the stiff case beside the street camera
        scene, camera = quality_pareto.STIFF
        result["stiff"] = quality_pareto.measure(False, scene, camera, reference_spp=quality_pareto.STIFF_REFERENCE_SPP,
                                                 candidates=quality_pareto.STIFF_CANDIDATES, repeats=1)
    return result


# In run order: the cheap sections first, so a run cut short still has them.
SECTIONS: dict[str, tuple[Callable[[bool], dict], str]] = {
    "encoding": (_encoding, "encoding ms per frame: raw, JPEG, PNG"),
    "render": (_render, "ms per frame against resolution per preset: Blender's call and our path; labels; readback"),
    "server_cameras": (_server_cameras, "delivered fps against the number of cameras"),
    "fps_setting": (_fps_setting, "requested against delivered fps for each fps setting"),
    "latency": (_latency, "render end → client receipt, per encoding and size"),
    "world_step": (_world_step, "world step cost against agents, hall against city"),
    "scene_budget": (_scene_budget, "each scene's render time against its budget"),
    "pareto": (_pareto, "error against run time: PSNR/SSIM against a converged Cycles reference"),
}


def default_paths(quick: bool) -> tuple[Path, Path]:
    """(results file, docs folder) for a kind of run."""
    if quick:
        return ROOT / "build" / "bench-quick" / "benchmarks.json", ROOT / "build" / "bench-quick"
    return ROOT / "docs" / "benchmarks.json", ROOT / "docs"


def parse_sections(text: str | None) -> list[str]:
    if not text:
        return list(SECTIONS)
    names = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [n for n in names if n not in SECTIONS]
    if unknown or not names:
        raise ValueError(f"unknown section {', '.join(unknown) or '(none given)'}; sections: {', '.join(SECTIONS)}")
    return names


def load(path: Path) -> dict:
    with open(path) as f:
        results = json.load(f)
    if results.get("schema") != SCHEMA:
        raise ValueError(f"{path}: results schema {results.get('schema')!r}, this version reads {SCHEMA}")
    return results


def run(sections: list[str], quick: bool, out: Path, merge: bool = True) -> dict:
    """Run ``sections``, writing ``out`` after each (a run cut short keeps what it measured)."""
    results = {"schema": SCHEMA, "quick": quick, "machine": machine.info(), "sections": {}}
    if merge and out.exists():
        try:
            previous = load(out)
        except (ValueError, json.JSONDecodeError) as exc:
            log.warning("not merging into %s: %s", out, exc)
        else:
            if previous.get("quick") == quick:
                results["sections"] = {k: v for k, v in previous["sections"].items() if k in SECTIONS}
    out.parent.mkdir(parents=True, exist_ok=True)
    for name in sections:
        print(f"mss bench: {name} — {SECTIONS[name][1]} …", file=sys.stderr, flush=True)
        started = machine.info()
        t0 = time.perf_counter()
        data = SECTIONS[name][0](quick)
        wall_s = time.perf_counter() - t0
        results["sections"][name] = {"machine": started, "load_average_after": machine.load_average(), "wall_s": round(wall_s, 1),
                                     "quick": quick, "data": data}
        results["machine"] = machine.info()
        _write_json(results, out)
        print(f"mss bench: {name} took {wall_s:.0f} s", file=sys.stderr, flush=True)
    return results


def _write_json(results: dict, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        json.dump(results, f, indent=1, sort_keys=False)
        f.write("\n")
    tmp.replace(path)


def write_docs(results: dict, docs_dir: Path, results_path: Path) -> Path:
    from benchmarks import report

    docs_dir.mkdir(parents=True, exist_ok=True)
    images = docs_dir / "images" / "bench"
    markdown = report.render(results, images, "images/bench", results_path=_relative(results_path, docs_dir))
    path = docs_dir / "benchmarks.md"
    path.write_text(markdown)
    return path


def _relative(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    parser = parser or argparse.ArgumentParser(prog="mss bench", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="< 5 min on 2 cores; writes build/bench-quick/ unless --out/--docs-dir say otherwise")
    parser.add_argument("--out", help="results JSON (default: docs/benchmarks.json; quick: build/bench-quick/benchmarks.json)")
    parser.add_argument("--only", help=f"comma-separated sections: {', '.join(SECTIONS)}")
    parser.add_argument("--no-docs", action="store_true", help="write the JSON only, no report or plots")
    parser.add_argument("--docs-dir", help="where benchmarks.md and images/bench/ go (default: docs/; quick: build/bench-quick/)")
    parser.add_argument("--report-only", action="store_true", help="measure nothing: regenerate the report from --out")
    return parser


def main_from_args(args: argparse.Namespace) -> int:
    default_out, default_docs = default_paths(args.quick)
    out = Path(args.out) if args.out else default_out
    docs_dir = Path(args.docs_dir) if args.docs_dir else default_docs
    try:
        sections = parse_sections(args.only)
    except ValueError as exc:
        print(f"mss bench: {exc}", file=sys.stderr)
        return 2
    if args.report_only:
        try:
            results = load(out)
        except (OSError, ValueError, json.JSONDecodeError) as exc:
            print(f"mss bench: cannot read {out}: {exc}", file=sys.stderr)
            return 2
    else:
        try:
            results = run(sections, args.quick, out)
        except ImportError as exc:  # pragma: no cover - depends on the install
            print(f"mss bench needs the server extra: pip install 'mss[server,dev]' ({exc})", file=sys.stderr)
            return 2
        print(f"mss bench: results in {out}", file=sys.stderr)
    if not args.no_docs:
        print(f"mss bench: report in {write_docs(results, docs_dir, out)}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    return main_from_args(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
