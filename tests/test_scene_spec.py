import numpy as np
import pytest
from pydantic import ValidationError

import scenes
from mss_client import geometry
from mss_client.semantics import CLASSES, PALETTE_RGB, class_id, colorize
from scenes.meshes import mesh_for
from scenes.spec import Box, Cylinder, Plane, SceneCamera, SceneObject, SceneSpec, Sphere


def _obj(name, **kw):
    return SceneObject(name=name, shape=Box(size_m=(1, 1, 1)), class_name="other", **kw)


def test_instance_ids_fill_around_explicit_ones():
    spec = SceneSpec(name="s", description="d", objects=[_obj("a"), _obj("b", instance_id=2), _obj("c"), {"name": "d", "shape": {"shape": "box", "size_m": [1, 1, 1]}, "class_name": "car"}])
    assert [o.instance_id for o in spec.objects] == [1, 2, 3, 4]


def test_builtin_scene_is_deterministic_and_complete():
    a, b = scenes.load("test"), scenes.load("test")
    assert a == b
    assert len(a.cameras) >= 3
    labelled = [*a.objects, *a.entities]
    assert len({o.instance_id for o in labelled}) == len(labelled)
    # every outdoor class (the hall has the indoor ones: tests/test_scenes.py)
    assert {o.class_name for o in labelled} | {a.background_class} == {c.name for c in CLASSES} - {"structure"} - {"floor", "wall", "ceiling", "stairs", "window", "door", "furniture"}
    for cam in a.cameras:
        if cam.parent:
            a.mount(cam.parent, cam.mount)


def test_entities_are_numbered_after_objects_and_mounts_checked():
    from scenes.spec import EntityPart, MountPoint, SceneEntity

    ent = SceneEntity(name="e", class_name="car", parts=[EntityPart(shape=Box(size_m=(1, 1, 1)))], mounts=[MountPoint(name="roof", offset_m=(0, 0, 1))])
    spec = SceneSpec(name="s", description="d", objects=[_obj("a")], entities=[ent], cameras=[SceneCamera(name="c", parent="e", mount="roof")])
    assert spec.entities[0].instance_id == 2
    with pytest.raises(ValidationError, match="has no mount 'hood'"):
        SceneSpec(name="s", description="d", objects=[], entities=[ent], cameras=[SceneCamera(name="c", parent="e", mount="hood")])
    with pytest.raises(ValidationError, match="not an entity"):
        SceneSpec(name="s", description="d", objects=[], cameras=[SceneCamera(name="c", parent="ghost")])
    with pytest.raises(ValidationError, match="duplicate object names: a"):
        SceneSpec(name="s", description="d", objects=[_obj("a")], entities=[ent.model_copy(update={"name": "a"})])


@pytest.mark.parametrize(
    "bad, message",
    [
        (dict(objects=[_obj("a"), _obj("a")]), "duplicate object names: a"),
        (dict(objects=[_obj("a", instance_id=5), _obj("b", instance_id=5)]), "duplicate instance ids"),
        (dict(objects=[], background_class="lava"), "unknown background_class"),
        (dict(objects=[], cameras=[SceneCamera(name="c", position_m=(0, 0, 1))] * 2), "duplicate camera names: c"),
        (dict(objects=[], colour="red"), "Extra inputs are not permitted"),
    ],
)
def test_bad_specs_say_what_is_wrong(bad, message):
    with pytest.raises(ValidationError, match=message):
        SceneSpec(name="s", description="d", **bad)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(class_name="dragon"), "unknown class 'dragon'"),
        (dict(class_name="car", instance_id=2**24), "less than or equal to 16777215"),
        (dict(class_name="car", position_m=(0, float("nan"), 0)), "finite number"),
    ],
)
def test_bad_objects_are_refused(kwargs, message):
    with pytest.raises(ValidationError, match=message):
        SceneObject(name="x", shape=Box(size_m=(1, 1, 1)), **kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(width_px=15), "greater than or equal to 16"),
        (dict(height_px=2161), "less than or equal to 2160"),
        (dict(fov_deg=171), "less than or equal to 170"),
        (dict(near_m=5, far_m=1), "must exceed near_m"),
        (dict(look_at_m=(0, 0, 1)), "equals position_m"),
    ],
)
def test_bad_cameras_are_refused(kwargs, message):
    with pytest.raises(ValidationError, match=message):
        SceneCamera(name="c", position_m=(0, 0, 1), **kwargs)


def test_camera_pose_from_pan_tilt_and_look_at_agree():
    by_angles = SceneCamera(name="a", position_m=(1, 2, 3), pan_deg=90, tilt_deg=-90)
    by_target = SceneCamera(name="b", position_m=(1, 2, 3), look_at_m=(1, 2, 0))
    np.testing.assert_allclose(by_angles.world_from_camera()[:3, 2], by_target.world_from_camera()[:3, 2], atol=1e-12)
    np.testing.assert_allclose(by_angles.world_from_camera()[:3, 3], [1, 2, 3])


@pytest.mark.parametrize(
    "shape, extents",
    [
        (Box(size_m=(2, 3, 4)), (2, 3, 4)),
        (Sphere(radius_m=1.5, subdivisions=2), (3, 3, 3)),
        (Cylinder(radius_m=0.5, height_m=2), (1, 1, 2)),
        (Plane(size_m=(4, 6)), (4, 6, 0)),
    ],
)
def test_meshes_have_the_declared_size_and_are_shared(shape, extents):
    mesh = mesh_for(shape)
    np.testing.assert_allclose(mesh.extents, extents, atol=1e-6)
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0, atol=1e-6)
    assert mesh_for(type(shape)(**shape.model_dump())) is mesh  # equal shapes → one mesh
    if not isinstance(shape, Plane):
        assert mesh.is_watertight


def test_palette_and_colorize():
    assert len(CLASSES) == 19 and [c.id for c in CLASSES] == list(range(19))
    assert len({c.rgb for c in CLASSES}) == 19
    assert [c.name for c in CLASSES[:12]] == ["sky", "road", "sidewalk", "building", "structure", "vegetation", "person", "car",
                                              "bus_truck", "aircraft", "pole_sign", "other"]  # the first twelve keep their ids
    ids = np.array([[0, 6], [11, 3]], dtype=np.uint8)
    np.testing.assert_array_equal(colorize(ids)[0, 1], PALETTE_RGB[class_id("person")])
    with pytest.raises(ValueError, match="not a class id"):
        colorize(np.array([[19]], dtype=np.uint8))
    with pytest.raises(ValueError, match="valid classes"):
        class_id("unicorn")


def test_docs_table_matches_the_taxonomy():
    from pathlib import Path

    doc = (Path(__file__).parent.parent / "docs" / "semantics.md").read_text()
    for c in CLASSES:
        assert f"| {c.id} | {c.name} | {c.rgb[0]}, {c.rgb[1]}, {c.rgb[2]} | {c.description} |" in doc


def test_a_mesh_with_its_own_texture_coordinates_has_one_per_vertex():
    from scenes.spec import MeshShape

    quad = dict(name="q", vertices_m=((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)), faces=((0, 1, 2), (0, 2, 3)))
    assert MeshShape(**quad, uv=((0, 0), (1, 0), (1, 1), (0, 1))).uv[2] == (1.0, 1.0)
    with pytest.raises(ValidationError, match="3 uv for 4 vertices"):
        MeshShape(**quad, uv=((0, 0), (1, 0), (1, 1)))


def test_every_shop_sign_shows_one_name_across_its_bays_the_right_way_round():
    """Each sign quad maps part of one band of the sign image (textures.SIGN_NAMES), and u
    grows to the right of someone on the sidewalk in front of it (so the name is not mirrored):
    checked on the shops along the simulated streets, whose sidewalk is a few metres in front."""
    from shapely.geometry import LineString, Point
    from shapely.ops import unary_union

    from mss_server.world.traffic import build_network, read_network
    from scenes import textures

    spec = scenes.load("city_day")
    walks = unary_union([LineString(l.shape_m[:, :2]) for l in read_network(build_network(spec.traffic)).lanes if l.kind == "sidewalk"])
    signs = [o for o in spec.objects if o.name.startswith("shop_signs_")]
    assert signs and all(o.texture == "shop_signs" and o.shape.uv is not None for o in signs)
    quads = 0
    for o in signs:
        V, uv = np.asarray(o.shape.vertices_m), np.asarray(o.shape.uv)
        for q in range(0, len(V), 4):  # pg.facade_quad: bottom-left, bottom-right, top-right, top-left along its yaw
            u, v, p = uv[q:q + 4, 0], uv[q:q + 4, 1], V[q:q + 4, :2]
            row = int((1.0 - v.max()) * textures.SIGN_ROWS)
            assert textures.sign_row_uv(row) == pytest.approx((v.min(), v.max())), (o.name, q)  # one band, inset
            assert u[0] == u[3] and u[1] == u[2] and abs(u[1] - u[0]) > 0.01
            along = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
            normal, centre = np.array([along[1], -along[0]]), p.mean(axis=0)
            ahead, behind = walks.distance(Point(centre + 3 * normal)), walks.distance(Point(centre - 3 * normal))
            if min(ahead, behind) > 4.0:
                continue  # a shop of the blocks beyond the grid: no simulated sidewalk in front
            out = normal if ahead < behind else -normal
            right = np.array([-out[1], out[0]])  # a passer-by's right, facing the sign
            assert np.sign(u[1] - u[0]) == np.sign(along @ right), (o.name, q)
            quads += 1
    assert quads > 100, quads


def test_shop_windows_show_the_interior_of_what_the_shop_sells_the_right_way_round():
    """Each shop window maps one interior of the shop-interior image (the one its sign's name
    sells in, textures.SIGN_INTERIOR) and, like the signs, reads left to right from the sidewalk."""
    from scenes import textures

    spec = scenes.load("city_day")
    by_name = {o.name: o for o in spec.objects}
    for name in ("shop_windows_lit", "shop_windows"):
        o = by_name[name]
        assert o.texture == "shop_interior" and o.shape.uv is not None
        V, uv = np.asarray(o.shape.vertices_m), np.asarray(o.shape.uv)
        cells = {textures.shop_window_uv(k) for k in range(textures.SHOP_VARIANTS)}
        for q in range(0, len(V), 4):
            u, v = uv[q:q + 4, 0], uv[q:q + 4, 1]
            assert (min(u), v.min(), max(u), v.max()) in {tuple(round(c, 5) for c in cell) for cell in cells}, (name, q)
    # The interior follows the sign: the window nearest each sign quad shows that name's interior.
    windows = by_name["shop_windows_lit"]
    wv, wuv = np.asarray(windows.shape.vertices_m), np.asarray(windows.shape.uv)
    centres = wv.reshape(-1, 4, 3).mean(axis=1)
    checked = 0
    for o in spec.objects:
        if not o.name.startswith("shop_signs_"):
            continue
        V, uv = np.asarray(o.shape.vertices_m), np.asarray(o.shape.uv)
        for q in range(0, len(V), 4):
            c = V[q:q + 4].mean(axis=0)
            k = int(np.argmin(np.linalg.norm(centres[:, :2] - c[:2], axis=1)))
            if np.linalg.norm(centres[k, :2] - c[:2]) > 0.2:
                continue  # a door or an unlit window under this bay
            name = textures.SIGN_NAMES[int((1.0 - uv[q:q + 4, 1].max()) * textures.SIGN_ROWS)]
            u = wuv[4 * k:4 * k + 4, 0]
            assert int(min(u) * textures.SHOP_VARIANTS) == textures.SIGN_INTERIOR[name]
            checked += 1
    assert checked > 100, checked


def test_upper_floor_windows_each_show_one_room_of_many_chosen_by_where_they_are():
    """Each window above the shops maps one room of the room-interior image (textures.room_uv),
    rooms vary from window to window, and a window's room follows from its place (the same in
    the day and the night city, whose layouts are the same)."""
    from scenes import textures

    day, night = ({o.name: o for o in scenes.load(n).objects} for n in ("city_day", "city_night"))
    cells = {tuple(round(c, 5) for c in textures.room_uv(k)) for k in range(textures.ROOM_VARIANTS)}
    used = set()
    for name in ("windows_lit", "windows"):
        o = day[name]
        assert o.texture == "room_interior" and o.shape.uv is not None
        uv = np.asarray(o.shape.uv)
        for q in range(0, len(uv), 4):
            cell = (uv[q:q + 4, 0].min(), uv[q:q + 4, 1].min(), uv[q:q + 4, 0].max(), uv[q:q + 4, 1].max())
            assert tuple(round(c, 5) for c in cell) in cells, (name, q)
            used.add(cell)
        assert night[name].shape == o.shape  # the same windows, the same rooms
    assert len(used) == textures.ROOM_VARIANTS


def test_a_scene_cameras_clip_planes_and_sensor_reach_the_camera_it_serves():
    """They were declared and validated, then dropped: a .blend camera's clip_start 0.01 m
    (blend_import) was clipped at the default 0.05."""
    from mss_client.protocol import SensorModel
    from mss_server.cameras import Camera
    from scenes import extent

    spec = scenes.load("test")
    sensor = SensorModel(auto_exposure=True, exposure_s=1 / 30)
    close = SceneCamera(name="close", position_m=(0.0, 0.0, 2.0), near_m=0.01, far_m=80.0, sensor=sensor)
    cam = Camera.from_scene_camera(close, spec, 0.0)
    assert cam.clip_m() == (0.01, 80.0) and cam.params.sensor == sensor
    plain = Camera.from_scene_camera(SceneCamera(name="plain", position_m=(0.0, 0.0, 2.0)), spec, 0.0)
    assert plain.clip_m() == (extent.DEFAULT_NEAR_M, extent.default_far_m(spec)) and plain.params.sensor is None
    with pytest.raises(ValidationError, match="must exceed near_m"):
        SceneCamera(name="bad", near_m=5.0, far_m=1.0)
    bus = scenes.load("city_day").camera("bus_inside")
    assert bus.sensor is not None and bus.sensor.auto_exposure  # a cabin camera exposes for the cabin
