import os

import pytest

if os.environ.get("CI"):
    import bpy  # noqa: F401 - in CI a missing bpy is a failure, never a silently skipped tier
else:
    pytest.importorskip("bpy", reason="the render tests need the server extra (bpy): pip install 'mss[server]'")


@pytest.fixture(scope="session")
def renderer():
    from mss_server.blender import BlenderRenderer

    r = BlenderRenderer()
    yield r
    r.close()
