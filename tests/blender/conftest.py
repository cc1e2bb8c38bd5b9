import pytest

bpy = pytest.importorskip("bpy", reason="the render tests need the server extra (bpy); CI installs it")


@pytest.fixture(scope="session")
def renderer():
    from mss_server.blender import BlenderRenderer

    r = BlenderRenderer()
    yield r
    r.close()
