"""A recorded dataset read by the field's own tools, as they are: pycocotools decodes every
mask exactly and scores the ground truth as a perfect detector; py-motmetrics and TrackEval
(installed by bootstrap.sh test) score gt.txt against itself and a shifted copy; a few-line Market-1501 loader
reads the ReID export; KITTI's box convention gives back the 3-D boxes of the headers."""

import json
import math
import os
import re

import cv2
import numpy as np
import pytest

from mss_client import protocol as p
from mss_client.dataset import DATASET_FILE, DatasetWriter, coco, depth_from_png, depth_to_png
from mss_client.decoding import Frame

W, H = 64, 48
K = [[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]]
FRAMES = 10
# Camera axes in the world: x right = east, y down = -up, z forward = north (OpenCV convention).
WORLD_FROM_CAMERA = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, -10.0], [0.0, -1.0, 0.0, 1.5], [0.0, 0.0, 0.0, 1.0]]


def _masks(t: int) -> dict[int, np.ndarray]:
    """Three people with irregular masks (an ellipse with a hole, a diagonal staircase, a
    blob touching the image's last column) and a one-pixel car, moving with time t."""
    v, u = np.mgrid[0:H, 0:W]
    ellipse = ((u - 12 - t) / 7.0) ** 2 + ((v - 22) / 16.0) ** 2 <= 1.0
    ellipse &= ((u - 12 - t) ** 2 + (v - 22) ** 2) > 4  # a hole
    stairs = (u - v > 4 + t) & (u - v < 12 + t) & (v > 6) & (v < 40)
    edge = (u >= W - 6) & (v >= 10 + t) & (v < 44)
    dot = (u == 30) & (v == 2 + t)
    return {5: ellipse, 6: stairs & ~ellipse, 8: edge & ~stairs, 21: dot}


def _frames(camera="cam", keypoints=False) -> list[Frame]:
    frames = []
    for t in range(FRAMES):
        instance = np.zeros((H, W), np.uint32)
        objects = []
        for iid, mask in _masks(t).items():
            instance[mask] = iid
        for iid in _masks(t):
            ys, xs = np.nonzero(instance == iid)
            box = (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)
            person = iid != 21
            x_m = (box[0] + box[2]) / 2 / 10
            obj = p.ObjectTruth(instance_id=iid, name=f"person.{iid}" if person else "car.21", class_name="person" if person else "car",
                                class_id=6 if person else 7, box_px=box, amodal_box_px=(box[0] - 0.5, box[1] - 0.5, box[2] - 0.5, box[3] - 0.5),
                                visible_px=len(xs), silhouette_px=len(xs), visible_fraction=1.0, truncation=0.0,
                                center_m=(x_m, 5.0 + iid, 0.9), size_m=(0.4, 0.6, 1.8), yaw_deg=30.0 * iid, foot_m=(x_m, 5.0 + iid, 0.0))
            objects.append(obj)
        header = p.FrameHeader(camera=camera, seq=t, tick=t, sim_time_s=t / 10, wall_time_s=0.0, width_px=W, height_px=H, fov_deg=65.0,
                               K=K, world_from_camera=WORLD_FROM_CAMERA, passes=[], objects=objects)
        rgb = np.zeros((H, W, 3), np.uint8)
        rgb[..., 0] = (instance * 40 % 256).astype(np.uint8)
        rgb[..., 1] = t
        depth = np.where(instance > 0, 4.0, 900.0).astype(np.float32)
        frames.append(Frame(header=header, passes={"rgb": rgb, "semantic": np.where(instance > 0, 6, 0).astype(np.uint8),
                                                   "instance": instance, "depth": depth}))
    return frames


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    writer = DatasetWriter(root, ["cam", "cam2"], ["rgb", "semantic", "instance", "depth"], scene="test", fps={"cam": 10.0, "cam2": 10.0},
                           reid={"min_height_px": 8, "min_visibility": 0.5})
    for a, b in zip(_frames("cam"), _frames("cam2")):
        writer.add(a)
        writer.add(b)
    counts = writer.finish()
    return root, counts


def test_pycocotools_decodes_every_mask_exactly(dataset):
    from pycocotools.coco import COCO

    root, _ = dataset
    gt = COCO(str(root / "coco.json"))
    assert sorted(gt.getCatIds()) == [6, 7]
    checked = 0
    for ann in gt.loadAnns(gt.getAnnIds()):
        image = gt.loadImgs(ann["image_id"])[0]
        instance = cv2.imread(str(root / image["file_name"].replace("/img1/", "/instance/")))[..., ::-1].astype(np.uint32)
        ours = (instance[..., 0] << 16 | instance[..., 1] << 8 | instance[..., 2]) == ann["track_id"]
        theirs = gt.annToMask(ann).astype(bool)
        assert np.array_equal(theirs, ours), (ann["track_id"], image["file_name"])  # IoU 1.0
        assert gt.annToRLE(ann) and ann["area"] == ours.sum()
        x, y, w, h = ann["bbox"]
        ys, xs = np.nonzero(ours)
        assert (x, y, x + w, y + h) == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        checked += 1
    assert checked == 2 * FRAMES * 4


def test_cocoeval_scores_the_ground_truth_as_a_perfect_detector(dataset):
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    root, _ = dataset
    gt = COCO(str(root / "coco.json"))
    results = [{"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "segmentation": a["segmentation"],
                "score": 1.0} for a in gt.loadAnns(gt.getAnnIds())]
    for iou_type in ("bbox", "segm"):
        ev = COCOeval(gt, gt.loadRes(results), iou_type)
        ev.params.areaRng = [[0, 1e10]] * 4  # one-pixel objects count too
        ev.evaluate(), ev.accumulate(), ev.summarize()
        assert ev.stats[0] == pytest.approx(1.0), iou_type  # AP@[.5:.95]


def _mot_rows(path, shift_id=None, shift_px=0.0, pedestrians_only=False):
    rows = []
    for line in path.read_text().splitlines():
        f = line.split(",")
        if f[6] == "1" and (f[7] == "1" or not pedestrians_only):  # what a tracker would report: the objects not ignored
            left = float(f[2]) + (shift_px if int(f[1]) == shift_id else 0.0)
            rows.append(f"{f[0]},{f[1]},{left:.2f},{f[3]},{f[4]},{f[5]},1,-1,-1,-1")
    return rows


def test_motmetrics_scores_gt_against_itself_and_a_shifted_copy(dataset, tmp_path):
    import motmetrics as mm

    root, _ = dataset
    gt_path = root / "cam" / "gt" / "gt.txt"
    gt = mm.io.loadtxt(str(gt_path), fmt="mot15-2D", min_confidence=1)
    (tmp_path / "self.txt").write_text("\n".join(_mot_rows(gt_path)) + "\n")
    # Person 5 moved 30 px right: no overlap with its true box, so every one of its boxes is
    # a false positive and its true box a miss.
    (tmp_path / "shifted.txt").write_text("\n".join(_mot_rows(gt_path, shift_id=5, shift_px=30.0)) + "\n")
    mh = mm.metrics.create()
    scores = {}
    for name in ("self", "shifted"):
        acc = mm.utils.compare_to_groundtruth(gt, mm.io.loadtxt(str(tmp_path / f"{name}.txt"), fmt="mot15-2D"), "iou", distth=0.5)
        scores[name] = mh.compute(acc, metrics=["mota", "idf1", "num_objects", "num_misses", "num_false_positives"], name=name)
    n = scores["self"]["num_objects"].iloc[0]
    assert n == FRAMES * 4  # motmetrics reads no classes: the three people and the one-pixel car
    assert scores["self"]["mota"].iloc[0] == 1.0 and scores["self"]["idf1"].iloc[0] == 1.0
    assert scores["shifted"]["num_misses"].iloc[0] == FRAMES and scores["shifted"]["num_false_positives"].iloc[0] == FRAMES
    assert scores["shifted"]["mota"].iloc[0] == pytest.approx(1 - 2 * FRAMES / n)


def test_trackeval_reads_the_mot_layout_as_it_is(dataset, tmp_path):
    if os.environ.get("CI"):
        import trackeval  # bootstrap.sh test installs it: in CI a missing TrackEval is a failure, never a skip
    else:
        trackeval = pytest.importorskip("trackeval", reason="TrackEval asks for numpy 2 (MSS keeps 1.x for bpy): pip install --no-deps trackeval tabulate")
    root, _ = dataset
    for name, shift in (("self", 0.0), ("shifted", 30.0)):
        data = tmp_path / "trackers" / name / "data"
        data.mkdir(parents=True)
        for cam in ("cam", "cam2"):
            (data / f"{cam}.txt").write_text("\n".join(_mot_rows(root / cam / "gt" / "gt.txt", 5, shift, pedestrians_only=True)) + "\n")
    config = trackeval.Evaluator.get_default_eval_config()
    config.update(USE_PARALLEL=False, PRINT_RESULTS=False, PRINT_CONFIG=False, OUTPUT_SUMMARY=False, OUTPUT_DETAILED=False,
                  PLOT_CURVES=False, TIME_PROGRESS=False, OUTPUT_EMPTY_CLASSES=False)
    data_config = trackeval.datasets.MotChallenge2DBox.get_default_dataset_config()
    data_config.update(GT_FOLDER=str(root), TRACKERS_FOLDER=str(tmp_path / "trackers"), SKIP_SPLIT_FOL=True, BENCHMARK="MSS",
                       SEQMAP_FILE=str(root / "seqmaps" / "MSS-all.txt"), TRACKERS_TO_EVAL=["self", "shifted"], PRINT_CONFIG=False)
    results, _ = trackeval.Evaluator(config).evaluate([trackeval.datasets.MotChallenge2DBox(data_config)],
                                                      [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR()])
    res = results["MotChallenge2DBox"]
    perfect = res["self"]["COMBINED_SEQ"]["pedestrian"]
    assert np.mean(perfect["HOTA"]["HOTA"]) == pytest.approx(1.0) and perfect["CLEAR"]["MOTA"] == pytest.approx(1.0)
    shifted = res["shifted"]["COMBINED_SEQ"]["pedestrian"]
    # Person 5 of 3 is never found and its boxes are false positives: DetA = 2/(2+1+1), AssA 1.
    assert shifted["CLEAR"]["MOTA"] == pytest.approx(1 / 3) and np.mean(shifted["HOTA"]["HOTA"]) == pytest.approx(math.sqrt(0.5))


def _load_market(folder):
    """What ReID libraries do (torchreid's Market1501): PID and camera from the file name."""
    pattern = re.compile(r"([-\d]+)_c(\d)")
    return [tuple(map(int, pattern.search(f.name).groups())) for f in sorted(folder.glob("*.jpg"))]


def test_market1501_export_reads_back_split_by_identity(dataset):
    root, counts = dataset
    reid = root / "reid"
    train, query, gallery = (_load_market(reid / name) for name in ("bounding_box_train", "query", "bounding_box_test"))
    assert {pid for pid, _ in train} == {5, 8} and {pid for pid, _ in query} == {6}  # every other identity trains
    assert not {pid for pid, _ in train} & {pid for pid, _ in query + gallery}
    assert sorted(query) == [(6, 1), (6, 2)]  # one query per camera
    assert len(gallery) == 2 * FRAMES - 2 and len(train) == 2 * 2 * FRAMES
    assert counts["reid"] == {"bounding_box_train": len(train), "query": 2, "bounding_box_test": len(gallery)}
    crop = cv2.imread(str(reid / "query" / "0006_c1s1_000001_00.jpg"))
    header = json.loads((root / "cam" / "frames.jsonl").read_text().splitlines()[0])["header"]
    x0, y0, x1, y1 = next(o["box_px"] for o in header["objects"] if o["instance_id"] == 6)
    assert crop is not None and crop.shape[:2] == (y1 - y0, x1 - x0)  # the tight box of person 6 in frame 1
    assert json.loads((reid / "identities.json").read_text())["cameras"] == {"cam": 1, "cam2": 2}


def test_kitti_labels_give_back_the_3d_boxes_in_the_world(dataset):
    root, _ = dataset
    lines = (root / "kitti" / "label_02" / "cam.txt").read_text().splitlines()
    assert len(lines) == FRAMES * 4
    T = np.array(WORLD_FROM_CAMERA)
    header = json.loads((root / "cam" / "frames.jsonl").read_text().splitlines()[0])["header"]
    by_id = {o["instance_id"]: o for o in header["objects"]}
    for line in lines[:4]:
        f = line.split()
        assert f[0] == "0" and f[2] == ("Car" if f[1] == "21" else "Pedestrian")
        h, w, l, x, y, z, ry = map(float, f[10:17])
        # KITTI devkit's computeBox3D: corners around the bottom centre, rotated about the camera's y.
        R = np.array([[math.cos(ry), 0, math.sin(ry)], [0, 1, 0], [-math.sin(ry), 0, math.cos(ry)]])
        corners = R @ np.array([[l / 2, l / 2, -l / 2, -l / 2] * 2, [0] * 4 + [-h] * 4, [w / 2, -w / 2, -w / 2, w / 2] * 2]) + [[x], [y], [z]]
        world = (T[:3, :3] @ corners).T + T[:3, 3]
        o = by_id[int(f[1])]
        yaw = math.radians(o["yaw_deg"])
        Rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        L, Wd, Hd = o["size_m"]
        local = np.array([[sx * L / 2, sy * Wd / 2, sz * Hd / 2] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)])
        expected = local @ Rz.T + o["center_m"]
        assert np.allclose(sorted(map(tuple, world.round(3))), sorted(map(tuple, expected.round(3))), atol=2e-3), f[1]
        x0, y0, x1, y1 = o["box_px"]
        assert list(map(float, f[6:10])) == [x0, y0, x1 - 1, y1 - 1]
    assert (root / "kitti" / "calib" / "cam.txt").read_text().startswith("P0: 5.0")


def test_depth_png_holds_the_far_plane_at_its_stated_scale(tmp_path):
    depth = np.array([[0.5, 65.6, 1999.0, np.inf]], np.float32)
    back = depth_from_png(depth_to_png(depth, 1 / 32), 1 / 32)
    assert np.allclose(back[0, :3], depth[0, :3], atol=1 / 64) and np.isinf(back[0, 3])
    writer = DatasetWriter(tmp_path, ["cam"], ["depth"], depth_format="png", scene="test")
    writer.add(_frames()[0])
    writer.finish()
    manifest = json.loads((tmp_path / DATASET_FILE).read_text())["depth"]
    units = cv2.imread(str(tmp_path / "cam" / "depth" / "000001.png"), cv2.IMREAD_UNCHANGED)
    assert manifest["scale_m"] == 1 / 32 and manifest["max_m"] > 2000 and units.dtype == np.uint16
    assert set(np.unique(depth_from_png(units, manifest["scale_m"]))) == {4.0, 900.0}


def test_keypoints_and_attributes_reach_coco_when_headers_carry_them():
    frame = _frames()[0]
    header = frame.header.model_dump(mode="json")
    person = header["objects"][0]
    person["keypoints_px"] = [[10.0 + k, 20.0, 2 if k % 3 else 1] for k in range(16)] + [[0.0, 0.0, 0]]
    person["attributes"] = {"upper_color": "red", "gender": "female"}
    c = coco({"cam": [{"frame": 0, "header": header, "segmentation": {}}]})
    ann = c["annotations"][0]
    assert ann["num_keypoints"] == 16 and len(ann["keypoints"]) == 51
    assert ann["keypoints"][:3] == [10.5, 20.5, 1] and ann["keypoints"][-3:] == [0, 0, 0]
    person_category = next(cat for cat in c["categories"] if cat["name"] == "person")
    assert len(person_category["keypoints"]) == 17 and [16, 14] in person_category["skeleton"]
    assert "keypoints" not in c["annotations"][1]  # another person without them: skipped cleanly
    from mss_client.dataset import attributes

    assert attributes({"cam": [{"frame": 0, "header": header}]}) == {
        str(person["instance_id"]): {"entity": person["name"], "class_name": "person", "attributes": person["attributes"]}}
