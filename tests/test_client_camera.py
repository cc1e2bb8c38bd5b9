"""The client library's Camera handle and rig files, against a real server on loopback
(fake renderer)."""

import numpy as np
import pytest

from mss_client import protocol as p
from mss_client.errors import NotFound, NotPermitted
from mss_client.rig import RigError, parse_rig
from tests.test_server_integration import _client

RIG = """\
# two cameras sharing defaults
[defaults]
width_px = 32
height_px = 24
fps = 20

[[camera]]
name = "gate"
type = "fixed"
position_m = [-24, -18, 7]
look_at_m = [0, 2, 2]

[[camera]]
name = "head"
type = "ptz"
position_m = [0, -8.5, 6]
pan_deg = 90
fps = 10
ptz = { max_pan_dps = 45 }
"""


def test_camera_properties_read_and_write_the_server(server_factory):
    server = server_factory()
    with _client(server) as c:
        cam = c.create_camera("cam", type="mobile", width_px=32, height_px=24, fps=5)
        assert (cam.resolution, cam.fps, cam.type, cam.kind) == ((32, 24), 5, "mobile", "user")
        cam.fps = 45
        assert cam.fps == 30 and "set to 30" in cam.notes[0]
        cam.resolution = (64, 48)
        cam.encoding = "png"
        info = c.get_camera("cam")  # the server has it, not just the handle
        assert (info.params.width_px, info.params.height_px, info.params.encoding, info.params.fps) == (64, 48, "png", 30)
        cam.move((1, 2, 3))
        assert np.allclose(cam.position_m, (1, 2, 3))
        cam.rotate(pan_deg=30, tilt_deg=-100)
        assert cam.tilt_deg == -90 and "outside" in cam.notes[0]
        assert cam.K.shape == (3, 3) and cam.world_from_camera.shape == (4, 4)
        assert cam.far_m is None  # the scene's extent
        cam.far_m = 15_000.0
        assert c.get_camera("cam").params.far_m == 15_000.0 and cam.far_m == 15_000.0
        cam.far_m = False  # back to the default
        assert cam.far_m is None and c.get_camera("cam").params.far_m is None


def test_camera_motions_follow_the_type(server_factory):
    server = server_factory()
    with _client(server) as c:
        fixed = c.create_camera("still", type="fixed", width_px=16, height_px=16)
        head = c.create_camera("head", type="ptz", width_px=16, height_px=16)
        for cam in (fixed, head, c.create_camera("free", type="mobile", width_px=16, height_px=16)):
            # The shared table agrees with what the server enforces, motion by motion.
            for motion, call in (("move", lambda k: k.move((0, 0, 1), relative=True)),
                                 ("rotate", lambda k: k.rotate(pan_deg=5, relative=True)),
                                 ("zoom", lambda k: k.zoom(-1, relative=True)),
                                 ("presets", lambda k: k.save_preset("p"))):
                if cam.can(motion):
                    call(cam)
                else:
                    with pytest.raises(NotPermitted):
                        call(cam)
        assert fixed.can("zoom") and not fixed.can("rotate") and not head.can("move")


def test_frames_iterator_continuous_and_on_demand(server_factory):
    server = server_factory()
    with _client(server) as c:
        cam = c.create_camera("cam", width_px=32, height_px=24, fps=20, passes=["rgb", "semantic"])
        frames = list(cam.frames(limit=3, timeout_s=5))
        assert len(frames) == 3 and frames[0]["rgb"].shape == (24, 32, 3)
        assert cam.latest().header.camera == "cam"
        c.set_mode("on_demand")
        seqs = [f.header.seq for f in cam.frames(limit=4)]
        assert seqs == list(range(seqs[0], seqs[0] + 4))  # on demand: none lost


def test_close_deletes_a_user_camera_but_not_a_scene_camera(server_factory):
    server = server_factory()
    with _client(server) as c:
        with c.create_camera("tmp", width_px=16, height_px=16):
            assert "tmp" in {i.name for i in c.list_cameras()}
        assert "tmp" not in {i.name for i in c.list_cameras()}
        scene_cam = c.camera(c.server.scene_cameras[0])
        assert scene_cam.kind == "scene"
        scene_cam.close()
        assert scene_cam.name in {i.name for i in c.list_cameras()}
        with _client(server) as other:
            c.create_camera("mine", width_px=16, height_px=16)
            other.camera("mine").close()  # a handle on another client's camera: closing it deletes nothing
        assert "mine" in {i.name for i in c.list_cameras()}
        with pytest.raises(NotFound):
            c.camera("nope")


def test_rig_parses_with_defaults():
    gate, head = parse_rig(RIG)
    assert (gate.name, gate.type, gate.width_px, gate.fps, gate.look_at_m) == ("gate", "fixed", 32, 20, (0, 2, 2))
    assert (head.fps, head.pan_deg, head.ptz.max_pan_dps, head.ptz.max_tilt_dps) == (10, 90, 45, p.PTZLimits().max_tilt_dps)


@pytest.mark.parametrize("edit, line, field", [
    (('fps = 10', 'fps = "fast"'), 18, "fps"),  # a wrong type in the second camera
    (('type = "fixed"', 'type = "drone"'), 9, "type"),
    (('ptz = { max_pan_dps = 45 }', 'ptz = { max_pan_dps = -1 }'), 19, "ptz.max_pan_dps"),
    (('height_px = 24', 'height_px = 5'), 4, "height_px"),  # from [defaults]: points there
    (('name = "head"', 'name = "gate"'), 14, "name"),  # a repeated name
    (('fps = 10', 'fps = = 10'), 18, None),  # not TOML
])
def test_rig_errors_name_line_and_field(edit, line, field):
    with pytest.raises(RigError) as err:
        parse_rig(RIG.replace(*edit), "rig.toml")
    message = str(err.value)
    assert message.startswith(f"rig.toml:{line}:"), message
    if field and field != "name":
        assert f"field {field}" in message


def test_rig_is_created_all_or_nothing(server_factory, tmp_path):
    server = server_factory()
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG)
    with _client(server) as c:
        made = c.create_rig(rig)
        assert [m.name for m in made] == ["gate", "head"] and made[1].type == "ptz"
        for m in made:
            m.delete()
        c.create_camera("head", width_px=16, height_px=16)  # the second camera's name is now taken
        with pytest.raises(Exception, match="exists already"):
            c.create_rig(rig)
        assert "gate" not in {i.name for i in c.list_cameras()}  # the first was taken back


def test_snapshot_takes_a_rig_and_a_bad_rig_names_its_line(server_factory, tmp_path, capsys):
    from mss_client.cli import main

    server = server_factory()
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG)
    assert main(["snapshot", "--connect", server.bind, "--rig", str(rig), "--camera", "gate", "--out", str(tmp_path / "g.png")]) == 0
    assert (tmp_path / "g.png").exists() and "camera gate" in capsys.readouterr().out
    rig.write_text(RIG.replace("fps = 10", "fps = 0"))
    assert main(["snapshot", "--connect", server.bind, "--rig", str(rig), "--camera", "gate", "--out", str(tmp_path / "h.png")]) == 1
    assert f"{rig}:18: camera 'head', field fps" in capsys.readouterr().err
