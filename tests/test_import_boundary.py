"""Only mss_server.blender may import bpy: everything else imports on a machine without Blender."""

import pkgutil
import subprocess
import sys

import benchmarks
import mss_client
import mss_server
import scenes


def _modules():
    for pkg in (mss_client, mss_server, scenes, benchmarks):
        yield pkg.__name__
        for info in pkgutil.walk_packages(pkg.__path__, prefix=pkg.__name__ + "."):
            # The adapter, and pytest-benchmark's test modules (they need pytest's fixtures).
            if not info.name.startswith(("mss_server.blender", "benchmarks.test_")):
                yield info.name


def test_nothing_outside_the_adapter_imports_bpy():
    modules = sorted(set(_modules()))
    assert "mss_client.geometry" in modules and "mss_server.renderer" in modules
    code = "import importlib, sys\n" + "".join(f"importlib.import_module({m!r})\n" for m in modules)
    code += "bad = [m for m in ('bpy', 'mathutils', 'bmesh') if m in sys.modules]\nassert not bad, bad\n"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_adapter_does_import_bpy():
    # The check above would pass vacuously if the boundary test could not see bpy at all.
    code = "import sys, mss_server.blender; assert 'bpy' in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
