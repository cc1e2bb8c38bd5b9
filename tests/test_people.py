"""People: skinning, poses, identities and keypoints, without Blender."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import trimesh

from mss_client import geometry, protocol
from mss_server.ground_truth import GroundTruth
from mss_server.keypoints import keypoints_px
from mss_server.renderer import CameraView
from mss_server.world import EntityState, World, WorldState
from scenes import people
from scenes.people import body, gait, skeleton, texture
from scenes.people import model as model_mod
from scenes.people.model import COCO_KEYPOINTS, JOINTS_3D
from scenes.spec import Plane, SceneObject, SceneSpec

IDS = [people.identity_for(7, f"person.{k}") for k in range(24)]


def _walk_cycle(speed_mps: float, steps: int = 24):
    return [gait.walk(2 * math.pi * k / steps, speed_mps) for k in range(steps)]


def test_every_vertex_weight_set_sums_to_one_with_at_most_four_bones():
    for identity in IDS:
        m = people.person_model(identity)
        assert m.weight.shape == (len(m.vertices), 4)
        np.testing.assert_allclose(m.weight.sum(axis=1), 1.0, atol=1e-12)
        assert (m.weight >= 0).all() and m.weight_bone.max() < len(skeleton.BONE_NAMES)


def test_rest_pose_reproduces_the_bind_mesh():
    for identity in IDS[:6]:
        m = people.person_model(identity)
        assert np.abs(m.posed({}) - m.vertices).max() <= 1e-9


@pytest.mark.parametrize("speed_mps", [0.0, 1.3, 3.0])
def test_posed_mesh_is_watertight_finite_and_on_the_floor(speed_mps):
    m = people.person_model(IDS[0])
    for pose in _walk_cycle(speed_mps, steps=8):
        v = m.posed(pose)
        assert np.isfinite(v).all()
        mesh = trimesh.Trimesh(v, m.faces, process=False)
        assert mesh.is_watertight
        soles = [m.joint_positions(pose)[f"{p}_{s}"][2] for p in ("heel", "toe") for s in "lr"]
        assert min(soles) == pytest.approx(min(m.pivots[f"heel_{s}"][2] for s in "lr"), abs=1e-9)


def test_every_body_build_is_one_closed_surface():
    for base in body.base_bodies():
        mesh = trimesh.Trimesh(base.vertices, base.faces, process=False)
        assert mesh.is_watertight and mesh.euler_number == 2 and mesh.volume > 0, base.build.name
        assert 900 <= len(base.faces) <= 1400


def test_joint_limits_hold_over_a_whole_gait_cycle():
    for speed in (0.0, 0.4, 1.3, 2.0, 3.0, 6.0):
        for pose in _walk_cycle(speed):
            for name, angle in pose.items():
                lo, hi = skeleton.LIMITS_RAD[name]
                assert lo <= angle <= hi, (speed, name, math.degrees(angle))
                assert math.isfinite(angle)


def test_walk_has_knee_bend_arm_swing_and_heel_strike():
    cycle = _walk_cycle(1.3, steps=48)
    knee = [math.degrees(p["knee_l.flex"]) for p in cycle]
    assert max(knee) > 55 and min(knee) < 8  # swing flexion, nearly straight at heel strike
    arm = [math.degrees(p["shoulder_l.flex"]) for p in cycle]
    assert max(arm) - min(arm) > 15
    hip = [p["hip_l.flex"] for p in cycle]
    assert hip[0] > 0.3  # heel strike: the thigh forward
    # The arms swing against the legs.
    assert np.corrcoef([p["shoulder_l.flex"] for p in cycle], [p["hip_r.flex"] for p in cycle])[0, 1] > 0.9


def test_no_nan_and_standing_pose_at_degenerate_inputs():
    for phase, speed in [(0.0, 0.0), (1.0, 3.0), (float("nan"), 1.0), (1.0, float("inf")), (1e9, -5.0)]:
        pose = gait.walk(phase, speed)
        assert all(math.isfinite(a) for a in pose.values())
        v = people.person_model(IDS[1]).posed(pose)
        assert np.isfinite(v).all()


def test_standing_foot_does_not_skate():
    """During stance the planted ankle moves back, relative to the body, as far as the body
    moves forward: the world advances the phase by 2π per stride_m walked."""
    m = people.person_model(IDS[2])
    stride = gait.stride_m(m.legs)
    xs = []
    steps = 60
    for k in range(steps):
        walked = stride * k / steps
        pose = gait.walk(2 * math.pi * walked / stride, 1.3, m.legs)
        xs.append(walked + m.joint_positions(pose)["heel_l"][0])  # world x of the left heel
    flat = np.array(xs[int(0.05 * steps):int(0.4 * steps)])  # foot flat on the floor
    assert np.ptp(flat) < 0.02 * stride


def test_attribute_variety_covers_the_issue_list():
    who = [people.identity(i) for i in range(3000)]
    heights = [w.height_m for w in who]
    assert min(heights) >= 1.05 and max(heights) <= 1.95
    adults = [w.height_m for w in who if not w.build.startswith("child")]
    assert min(adults) < 1.55 and max(adults) > 1.9
    assert {w.build for w in who} == {b.name for b in body.BUILDS}
    assert {w.top for w in who} >= {"tshirt", "shirt", "jacket", "coat", "hoodie", "dress"}
    assert {w.bottom for w in who} >= {"trousers", "jeans", "shorts", "skirt"}
    assert {w.hair_style for w in who} >= {"bald", "long", "ponytail", "short"}
    assert {w.top_pattern for w in who} >= {"stripes", "checks", "print", "logo"}
    assert {a for w in who for a in w.accessories} >= {"backpack", "shoulder_bag", "hat", "glasses", "suitcase"}
    assert len({w.skin_rgb for w in who}) >= 6


def _signature(w):
    return (w.build, w.top, w.top_rgb, w.top_pattern, w.bottom, w.bottom_rgb, w.hair_style, w.hair_rgb, w.skin_rgb)


def test_a_thousand_identities_from_one_seed_are_distinct():
    ids = [people.identity_for(2026, f"person.{k}") for k in range(1000)]
    assert len(set(ids)) == 1000
    assert len({_signature(people.identity(i)) for i in ids}) == 1000


def _descriptor(img: np.ndarray) -> np.ndarray:
    """Hue × saturation histogram: the usual ReID colour cue, blind to brightness by design."""
    hsv = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2HSV)
    h = cv2.calcHist([hsv], [0, 1], None, [18, 8], [0, 180, 0, 256]).ravel()
    return h / h.sum()


@pytest.mark.parametrize("dimmer", [0.85, 0.7])
def test_each_identity_is_its_own_nearest_under_dimmer_light(dimmer):
    """Re-identification by colour: each of 150 identities' atlas seen under dimmer light (the
    query) is nearer to its own atlas than to any other identity's (rank-1 retrieval, all of
    them). Two people in the same jacket and jeans still differ by skin, hair and shoes."""
    ids = [people.identity_for(11, f"p{k}") for k in range(150)]
    atlases = [texture.atlas(i) for i in ids]
    gallery = np.stack([_descriptor(a) for a in atlases])
    query = np.stack([_descriptor((a * dimmer).astype(np.uint8)) for a in atlases])
    d = np.abs(query[:, None] - gallery[None]).sum(-1)
    assert list(d.argmin(axis=1)) == list(range(len(ids)))


def _one_per_build_and_skin() -> list:
    """Identities covering every build and every skin tone."""
    seen, out = set(), []
    for k in range(400):
        i = people.identity_for(5, f"face.{k}")
        w = people.identity(i)
        key = (w.build, w.skin_rgb)
        if w.build not in {b for b, _ in seen} or w.skin_rgb not in {s for _, s in seen}:
            out.append(i)
        seen.add(key)
    return out


def _body_corner_px(m) -> tuple[np.ndarray, np.ndarray]:
    """The body's faces' corner UVs in atlas pixels (x, row from the top), and their regions."""
    base = (body.far_bodies() if m.is_far else body.base_bodies())[body.BUILD_INDEX[m.identity.build]]
    uv = m.corner_uv[:len(base.faces)].astype(np.float64)
    return np.stack([uv[..., 0] * model_mod.ATLAS_PX, (1.0 - uv[..., 1]) * model_mod.ATLAS_PX], axis=-1), base.face_region


def test_every_far_body_is_one_closed_surface_of_30_percent_of_the_triangles():
    for base, far in zip(body.base_bodies(), body.far_bodies()):
        mesh = trimesh.Trimesh(far.vertices, far.faces, process=False)
        assert mesh.is_watertight and mesh.euler_number == 2 and mesh.volume > 0, base.build.name
        assert len(far.faces) == body.FAR_FACES
        np.testing.assert_allclose(far.weight.sum(axis=1), 1.0)


@pytest.mark.parametrize("ident", IDS[:6])
def test_the_far_stand_in_is_the_same_person_with_a_third_of_the_triangles(ident):
    """Closed pieces (ground truth's outline rasteriser needs them), skinned like the full
    model (the same rest pose, and posed it stays on the posed full surface), keypoints the
    model's own, and its texture coordinates in the same atlas rectangles."""
    from scipy.spatial import cKDTree

    m = people.person_model(ident)
    far = m.far
    assert far.far is far and far.is_far and not m.is_far
    assert 0.25 * len(m.faces) <= len(far.faces) <= 0.35 * len(m.faces)
    pose = gait.walk(0.4, 1.3, m.legs)
    posed = far.posed(pose)
    assert trimesh.Trimesh(posed, far.faces, process=False).is_watertight
    surface = trimesh.sample.sample_surface(trimesh.Trimesh(m.posed(pose), m.faces, process=False), 60000, seed=1)[0]
    gap_m = cKDTree(surface).query(posed)[0]
    assert np.percentile(gap_m, 95) < 0.012 and gap_m.max() < 0.03, (np.percentile(gap_m, 95), gap_m.max())
    np.testing.assert_allclose(far.coco_keypoints(pose), m.coco_keypoints(pose), atol=0.01)  # same skeleton; face points snapped to its own surface
    corners, region = _body_corner_px(far)
    for r, name in enumerate(body.REGIONS):
        x0, y0, w, h = model_mod.RECTS[name]
        c = corners[region == r]
        assert (c[..., 0] >= x0 + 0.5 - 1e-4).all() and (c[..., 0] <= x0 + w - 0.5 + 1e-4).all(), name


def test_every_body_face_samples_only_its_own_regions_rectangle():
    """Faces across a cylindrical map's back seam, or round its axis, once reached into the
    neighbouring rectangle: a strip of the shirt's colour down the back of the trousers."""
    for ident in IDS:
        corners, region = _body_corner_px(people.person_model(ident))
        for r, name in enumerate(body.REGIONS):
            x0, y0, w, h = model_mod.RECTS[name]
            c = corners[region == r]
            assert (c[..., 0] >= x0 + 0.5 - 1e-4).all() and (c[..., 0] <= x0 + w - 0.5 + 1e-4).all(), name
            assert (c[..., 1] >= y0).all() and (c[..., 1] <= y0 + h).all(), name


def test_tops_cover_the_shoulders():
    """The shoulder tops stand as high as the neckline, and a height-only map once bared them
    (43 % of that surface showed skin, across the upper back). Measured: the share of the
    torso's surface over the shoulders (above 0.8 H, off the neck, not the front's V) whose
    texel is skin, at each face's centre. Collared tops cover it all; a crew neck (t-shirt,
    dress) bares the base of the neck where the coarse mesh reaches the shoulder."""
    bare_share = {}
    for ident in IDS:
        m = people.person_model(ident)
        H, skin = m.height_m, np.array(m.identity.skin_rgb, float)
        img = texture.atlas(ident).astype(float)
        corners, region = _body_corner_px(m)
        base = body.base_bodies()[body.BUILD_INDEX[m.identity.build]]
        tri = m.vertices[:m.body_vertex_count][base.faces]
        centre = tri.mean(axis=1)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        radius = np.hypot(centre[:, 0] + 0.008 * H, centre[:, 1])
        azimuth = np.arctan2(centre[:, 1], centre[:, 0] + 0.008 * H)
        shoulder = (region == 0) & (radius > 0.06 * H) & (centre[:, 2] > 0.8 * H) & (np.abs(azimuth) > 0.6)
        px = corners[shoulder].mean(axis=1)
        bare = np.abs(img[px[:, 1].astype(int), px[:, 0].astype(int)] - skin).max(axis=1) <= 12
        bare_share[ident] = (m.identity.top, area[shoulder][bare].sum() / area[shoulder].sum())
    collared = [share for top, share in bare_share.values() if top not in ("tshirt", "dress")]
    assert len(collared) >= 10 and max(collared) <= 0.1
    assert np.mean([share for _, share in bare_share.values()]) < 0.25


def test_lips_and_irises_are_darker_than_the_skin_of_every_tone():
    """A face detector sees a face at ~20 px as a dark eye band and a dark mouth over lighter
    skin; a fixed lip colour was lighter than the darkest skins."""
    from scenes.people.identity import SKIN_RGB
    from scenes.people.model import RECTS, U_MARGIN

    ids = _one_per_build_and_skin()
    assert {people.identity(i).skin_rgb for i in ids} == set(SKIN_RGB)
    luma = np.array([0.299, 0.587, 0.114])
    for i in ids:
        m = people.person_model(i)
        img = texture.atlas(i)
        x0, y0, w, h = RECTS["head"]

        def texel(name, dv=0.0):
            u, v = m.layout.face_uv[name]
            return img[y0 + int(round(v * (h - 1) + dv)), x0 + int((u + U_MARGIN) / (1 + 2 * U_MARGIN) * w)].astype(float)

        skin = np.asarray(m.identity.skin_rgb, float) @ luma
        assert texel("mouth", -1.0) @ luma < 0.85 * skin  # the upper lip, just above the mouth's line
        assert texel("left_eye") @ luma < 0.5 * skin  # the pupil and iris


def test_face_features_lie_on_the_front_of_the_face_with_human_spacing():
    for i in _one_per_build_and_skin():
        m = people.person_model(i)
        f, H = m.features, m.height_m
        scale = H / 1.75 * (1.16 if m.identity.build.startswith("child") else 1.0)
        spacing = np.linalg.norm(f["left_eye"] - f["right_eye"]) / scale
        assert 0.055 < spacing < 0.072, spacing  # interpupillary distance, 5.5–7.2 cm for an adult
        head_x = m.pivots["head"][0]
        for name in ("nose", "left_eye", "right_eye", "mouth"):
            assert f[name][0] - head_x > 0.04 * scale, name  # on the face's surface, not inside the head
        u = {n: m.layout.face_uv[n][0] for n in ("nose", "mouth", "left_eye", "right_eye")}
        assert abs(u["nose"] - 0.5) < 0.02 and abs(u["mouth"] - 0.5) < 0.02
        assert abs((u["left_eye"] + u["right_eye"]) / 2 - 0.5) < 0.02


def test_same_identity_same_look_and_model_across_processes_state():
    a = texture.paint_atlas(people.PersonModel(people.identity(IDS[3])))
    b = texture.atlas(IDS[3])
    np.testing.assert_array_equal(a, b)
    m1, m2 = people.PersonModel(people.identity(IDS[3])), people.person_model(IDS[3])
    np.testing.assert_array_equal(m1.vertices, m2.vertices)


def test_walkers_keep_their_identity_across_worlds_and_differ_between_seeds():
    import scenes

    spec = scenes.load("eps_lite")
    w1, w2 = World(spec), World(spec)
    s1, s2 = w1.state_at(0, 3.0), w2.state_at(0, 3.0)
    persons = [n for n, e in s1.entities.items() if e.class_name == "person"]
    assert persons and all(people.identity_from_template(s1.entities[n].template) is not None for n in persons)
    assert all(s1.entities[n].template == s2.entities[n].template for n in persons)
    assert len({s1.entities[n].template for n in persons}) == len(persons)
    other = spec.model_copy(update={"crowd": spec.crowd.model_copy(update={"seed": spec.crowd.seed + 1})})
    s3 = World(other).state_at(0, 3.0)
    assert {s3.entities[n].template for n in s3.entities if n in persons} != {s1.entities[n].template for n in persons}


def test_protocol_names_the_keypoints_and_joints_in_the_models_order():
    assert protocol.COCO_KEYPOINTS == COCO_KEYPOINTS == people.COCO_KEYPOINTS
    assert protocol.PERSON_JOINTS == JOINTS_3D


def _one_person_scene(identity: int, occluder: bool = False):
    spec = SceneSpec(name="one_person", description="a person", objects=[SceneObject(name="floor", shape=Plane(size_m=(20.0, 20.0)), class_name="sidewalk")])
    pose = np.eye(4)
    pose[:3, :3] = [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]  # facing -x, towards the camera
    entity = EntityState("p", 7, "person", pose, np.zeros(3), template=people.template_name(identity), joints=gait.walk(0.4, 1.3))
    view = CameraView(name="c", width_px=80, height_px=120, fov_deg=30.0,
                      world_from_camera=geometry.look_at(eye_m=[-5.0, 0.0, 1.0], target_m=[0.0, 0.0, 0.9]))
    return spec, WorldState(tick=0, sim_time_s=0.0, entities={"p": entity}), view


def test_keypoints_in_the_silhouette_and_occluded_ones_marked_1():
    """Without Blender: the instance pass is the rasterised silhouette (exact for a lone
    person); a strip of another object across the legs hides the knees and ankles."""
    identity = IDS[4]
    spec, state, view = _one_person_scene(identity)
    gt = GroundTruth(spec)
    sil = gt.silhouette(view, state, "p")
    instance = np.where(sil, 7, 0).astype(np.uint32)
    (truth,) = gt.objects(view, state, instance)
    kp = np.array(truth.keypoints_px)
    assert kp.shape == (17, 3) and truth.identity == identity and truth.attributes["height_m"] > 1.0
    visible = kp[:, 2] == 2
    assert visible.sum() >= 12  # a frontal person: most keypoints seen
    hits = [sil[int(round(v)), int(round(u))] for u, v, _ in kp[visible]]
    assert np.mean(hits) >= 0.95
    legs = [COCO_KEYPOINTS.index(n) for n in ("left_knee", "right_knee", "left_ankle", "right_ankle")]
    rows = [int(round(kp[k, 1])) for k in legs]
    hidden = instance.copy()
    hidden[min(rows) - 2:max(rows) + 3, :] = 99  # something in front of the legs
    (truth2,) = gt.objects(view, state, hidden)
    kp2 = np.array(truth2.keypoints_px)
    assert (kp2[legs, 2] == 1).all()
    assert (kp2[[COCO_KEYPOINTS.index("nose")], 2] == 2).all()
    # Seen from behind, the face's keypoints are not visible (the head hides them).
    back = state.entities["p"]
    turned = EntityState("p", 7, "person", back.world_from_entity @ np.diag([-1.0, -1.0, 1.0, 1.0]), np.zeros(3), template=back.template, joints=back.joints)
    model = gt.models[back.template]
    T = view.world_from_camera

    def project(P):
        return geometry.project_points(view.K, T, P)[0], np.ones(len(P), bool)

    sil_back = gt.silhouette(view, WorldState(0, 0.0, {"p": turned}), "p")
    kp3, joints = keypoints_px(model, turned, np.where(sil_back, 7, 0).astype(np.uint32), project, T[:3, 3])
    assert all(kp3[COCO_KEYPOINTS.index(n)][2] != 2 for n in ("nose", "left_eye", "right_eye"))
    assert len(joints) == len(JOINTS_3D)
    # Facing the camera in a full-face helmet: the face's points are inside its shell, 1; the rest as before.
    from scenes.people.identity import RIDER_BIT, HELMET_BIT

    rider = people.person_model(identity | RIDER_BIT | HELMET_BIT)
    kp4, _ = keypoints_px(rider, back, instance, project, T[:3, 3])
    face = [COCO_KEYPOINTS.index(n) for n in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")]
    assert all(kp4[k][2] == 1 for k in face) and sum(kp4[k][2] == 2 for k in range(17) if k not in face) >= 8


def test_ground_truth_measures_the_far_stand_in_for_the_people_a_frame_drew_so():
    identity = IDS[4]
    spec, state, view = _one_person_scene(identity)
    gt = GroundTruth(spec)
    coarse = gt.silhouette(view, state, "p", coarse=True)
    full = gt.silhouette(view, state, "p")
    assert 0 < np.count_nonzero(coarse ^ full) < 0.1 * full.sum()  # the same person but for edge pixels
    drawn = np.where(coarse, 7, 0).astype(np.uint32)  # a frame that drew the stand-in
    (truth,) = gt.objects(view, state, drawn, frozenset({7}))
    assert truth.visible_px == truth.silhouette_px == coarse.sum()
    lo, hi = np.nonzero(coarse.any(axis=0))[0][[0, -1]]
    assert truth.box_px[0] == lo and truth.box_px[2] == hi + 1
    (measured_full,) = gt.objects(view, state, drawn)  # measured on the wrong mesh: more silhouette than pixels
    assert measured_full.silhouette_px > measured_full.visible_px
    assert truth.keypoints_px == measured_full.keypoints_px and truth.joints_m == measured_full.joints_m  # the model's skeleton
    # Another camera of the same state, drawn at full detail, is measured on the full mesh.
    (near,) = gt.objects(view, state, np.where(full, 7, 0).astype(np.uint32))
    assert near.visible_px == near.silhouette_px == full.sum()


def test_a_keypoint_behind_the_camera_is_0():
    identity = IDS[5]
    spec, state, view = _one_person_scene(identity)
    model = people.person_model(identity)
    e = state.entities["p"]
    T = view.world_from_camera

    def project(P):
        cam = (P - T[:3, 3]) @ T[:3, :3]
        return np.zeros((len(P), 2)), cam[:, 2] > 100.0  # nothing is in front of this camera

    kp, _ = keypoints_px(model, e, np.zeros((120, 80), np.uint32), project, T[:3, 3])
    assert all(k == (0.0, 0.0, 0) for k in kp)


def test_batched_bone_transforms_equal_the_composition_of_each_rotation():
    m = people.person_model(IDS[6])
    rng = np.random.default_rng(0)
    for _ in range(10):
        pose = {n: float(rng.uniform(-1.0, 1.0)) for n in skeleton.DOFS}
        clamped = skeleton.clamp_pose(pose)
        expected = []
        for k, bone in enumerate(skeleton.BONE_NAMES):
            R = np.eye(3)
            for name, (b, axis, sign) in skeleton.DOFS.items():
                if b == bone and clamped[name]:
                    R = R @ skeleton._rotation(axis, sign * clamped[name])
            own = np.eye(4)
            own[:3, :3], own[:3, 3] = R, m.pivots[bone] - R @ m.pivots[bone]
            parent = skeleton.PARENT_INDEX[k]
            expected.append(own if parent < 0 else expected[parent] @ own)
        np.testing.assert_allclose(skeleton.bone_transforms(m.pivots, pose), np.array(expected)[:, :3, :], atol=1e-12)


@pytest.mark.slow
def test_the_cached_body_shapes_are_what_the_builder_makes():
    """assets/people/bodies.npz is a cache, not a source: rebuilding a build gives it back."""
    build = body.BUILDS[body.BUILD_INDEX["child_girl"]]  # the smallest grid: the quickest to rebuild
    fresh = body.build_base(build)
    cached = body.base_bodies()[body.BUILD_INDEX["child_girl"]]
    np.testing.assert_array_equal(fresh.faces, cached.faces)
    np.testing.assert_allclose(fresh.vertices, cached.vertices, atol=1e-6)
    np.testing.assert_array_equal(fresh.weight_bone, cached.weight_bone)
    np.testing.assert_allclose(fresh.weight, cached.weight, atol=1e-6)


def test_the_outline_rasteriser_equals_rasterising_every_facing_triangle():
    """Two exact ways to the same silhouette: the outline's winding number (the fast path)
    and the union of every camera-facing triangle, over whole and clipped regions."""
    identity = IDS[7]
    spec, state, _ = _one_person_scene(identity)
    gt = GroundTruth(spec)
    entity = state.entities["p"]
    rng = np.random.default_rng(5)
    for k in range(12):
        az = rng.uniform(0, 2 * math.pi)
        d = rng.uniform(2.5, 12.0)
        eye = [d * math.cos(az), d * math.sin(az), rng.uniform(0.3, 4.0)]
        view = CameraView(name="c", width_px=96, height_px=72, fov_deg=float(rng.uniform(20, 70)),
                          world_from_camera=geometry.look_at(eye_m=eye, target_m=[0.0, 0.0, 0.9]))
        T = view.world_from_camera
        gt._use_state(state)
        rois = [(0, 0, 96, 72), (10, 5, 60, 50), (-20, -10, 40, 90)]
        fast = gt._rasterise([entity] * len(rois), rois, view.K, T[:3, :3], T[:3, 3], view.near_m)
        slow = gt._rasterise_batch([entity] * len(rois), rois, view.K, T[:3, :3], T[:3, 3], view.near_m)
        for f, s in zip(fast, slow):
            assert f.shape == s.shape
            assert np.count_nonzero(f ^ s) <= 1, k  # a pixel centre exactly on an edge may go either way
        assert fast[0].any()


def test_many_walkers_at_once_walk_as_each_alone():
    models = [people.person_model(i) for i in IDS[:8]]
    rng = np.random.default_rng(3)
    phases, speeds = rng.uniform(-10, 10, 8), np.array([0.0, 0.2, 0.9, 1.3, 1.3, 2.0, 3.0, float("nan")])
    pulls, phones = rng.random(8) < 0.3, rng.random(8) < 0.5
    names, angles = gait.walk_many(phases, speeds, [m.legs for m in models], pulls, phones)
    for k, m in enumerate(models):
        alone = gait.walk(phases[k], speeds[k], m.legs, bool(pulls[k]), bool(phones[k]))
        assert alone == dict(zip(names, angles[k].tolist()))


def test_a_rider_is_the_same_person_as_the_walker_of_that_name_with_a_helmet_and_no_suitcase():
    from scenes.people.identity import HELMET_BIT, RIDER_BIT, identity, rider_identity

    for k in range(300):
        name = f"vehicle.motorbike.{k}.rider"
        walker = identity(people.identity_for(7, name))
        rider = identity(rider_identity(7, name, helmet="full_face"))
        assert rider.identity & (RIDER_BIT | HELMET_BIT) == RIDER_BIT | HELMET_BIT
        assert (rider.height_m, rider.skin_rgb, rider.top, rider.top_rgb, rider.bottom) == (walker.height_m, walker.skin_rgb, walker.top,
                                                                                             walker.top_rgb, walker.bottom)
        assert "helmet" in rider.accessories and not {"hat", "suitcase"} & set(rider.accessories)
        cyclist = identity(rider_identity(7, name, helmet="none"))
        assert "helmet" not in cyclist.accessories and "suitcase" not in cyclist.accessories
    # And they look the same: the clothes' and face's texels are the walker's (only the hat's square may differ).
    from scenes.people.model import RECTS

    walker_id, rider_id = people.identity_for(7, "vehicle.motorbike.0.rider"), rider_identity(7, "vehicle.motorbike.0.rider", helmet="full_face")
    for rect in ("torso", "head", "leg_l", "arm_r"):
        x0, y0, w, h = RECTS[rect]
        np.testing.assert_array_equal(texture.atlas(walker_id)[y0:y0 + h, x0:x0 + w], texture.atlas(rider_id)[y0:y0 + h, x0:x0 + w])
    with pytest.raises(ValueError, match="2\\*\\*34"):
        identity(1 << 34)
    # Cyclists: a share of them in cycling helmets (decided by who they are), none in a full-face one.
    from scenes.people.identity import CYCLING_HELMET_SHARE

    cyclists = [identity(rider_identity(7, f"vehicle.bicycle.{k}.rider", helmet="cycling")) for k in range(400)]
    share = np.mean(["cycling_helmet" in c.accessories for c in cyclists])
    assert abs(share - CYCLING_HELMET_SHARE) < 0.08, share
    assert not any("helmet" in c.accessories or "hat" in c.accessories and "cycling_helmet" in c.accessories for c in cyclists)
    with pytest.raises(ValueError, match="helmet 'yes'"):
        rider_identity(7, "x", helmet="yes")


def test_a_helmet_covers_the_head_and_hair_and_its_visor_is_dark_at_the_front():
    """Nothing of the head pokes through the shell (bind pose: every vertex near the head and
    above the shell's lower third lies inside it, the face and every hair style too; long hair
    hangs out below), and its map paints the visor near black at the front only."""
    from scenes.people import texture
    from scenes.people.identity import rider_identity
    from scenes.people.model import RECTS

    styles = set()
    for k in range(60):
        model = people.person_model(rider_identity(3, f"vehicle.motorbike.{k}.rider", helmet="full_face"))
        styles.add(model.identity.hair_style)
        centre, radii = model.helmet_shell()
        v = np.asarray(model.vertices)
        near = (np.abs(v[:, 0] - centre[0]) < 1.5 * radii[0]) & (np.abs(v[:, 1]) < 1.5 * radii[1]) & (v[:, 2] > centre[2] - 0.3 * radii[2])
        inside = (((v[near] - centre) / radii) ** 2).sum(axis=1)
        assert near.sum() > 200 and inside.max() <= 1.0 + 1e-6, (k, model.identity.hair_style, inside.max())
        x0, y0, w, h = RECTS["hat"]
        hat = texture.atlas(model.identity.identity)[y0:y0 + h, x0:x0 + w].astype(int)
        row = int(0.41 * (h - 1))
        assert hat[row, w // 2].max() < 40  # the visor, at the front
        assert (np.abs(hat[row, 1] - np.asarray(model.identity.accessory_rgb)) < 40).all()  # the shell's colour at the back
    assert len(styles) >= 4, styles
