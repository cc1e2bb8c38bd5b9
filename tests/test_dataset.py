"""The dataset writer on synthetic frames with known boxes: every file's format, ids
consistent across files and cameras, and a resumed recording that appends without duplicates."""

import json

import cv2
import numpy as np
import pytest

from mss_client import protocol as p
from mss_client.dataset import DATASET_FILE, DatasetError, DatasetWriter, build_ground_truth, depth_from_png, rle
from mss_client.decoding import Frame
from mss_client.images import rgb_from_instance_png

W, H = 32, 24
K = [[30.0, 0.0, 15.5], [0.0, 30.0, 11.5], [0.0, 0.0, 1.0]]


def _obj(iid, name, class_name, class_id, box, amodal=None, visible_fraction=1.0, truncation=0.0):
    x0, y0, x1, y1 = box if box else (0, 0, 0, 0)
    amodal = amodal or (x0 - 0.5, y0 - 0.5, x1 - 0.5, y1 - 0.5)
    return p.ObjectTruth(instance_id=iid, name=name, class_name=class_name, class_id=class_id, box_px=box, amodal_box_px=amodal,
                         visible_px=(x1 - x0) * (y1 - y0), silhouette_px=(x1 - x0) * (y1 - y0), visible_fraction=visible_fraction,
                         truncation=truncation, center_m=(iid, 2.0, 0.9), size_m=(0.5, 0.5, 1.8), yaw_deg=0.0, foot_m=(iid + 0.25, 2.5, 0.0))


PERSON = dict(iid=5, name="walker", class_name="person", class_id=6)
CAR = dict(iid=7, name="vehicle.car.0", class_name="car", class_id=7)
GLIMPSED = dict(iid=11, name="person.11", class_name="person", class_id=6)
# Behind something: listed (its silhouette is in view) with no visible pixel; its amodal box reaches past the image.
HIDDEN = _obj(iid=9, name="person.9", class_name="person", class_id=6, box=None, amodal=(-2.5, -3.5, 5.5, 2.5),
              visible_fraction=0.0).model_copy(update={"silhouette_px": 40})


def _frame(camera, seq, tick, objects, pose_x=0.0, events=()):
    instance = np.zeros((H, W), np.uint32)
    semantic = np.zeros((H, W), np.uint8)
    for o in objects:
        if o.box_px:
            x0, y0, x1, y1 = o.box_px
            instance[y0:y1, x0:x1] = o.instance_id
            semantic[y0:y1, x0:x1] = o.class_id
    pose = np.eye(4)
    pose[0, 3] = pose_x
    header = p.FrameHeader(camera=camera, seq=seq, tick=tick, sim_time_s=tick / 10, wall_time_s=0.0, width_px=W, height_px=H, fov_deg=60.0,
                           K=K, world_from_camera=pose.tolist(), passes=[], objects=objects, events=list(events))
    rgb = np.full((H, W, 3), tick * 10 % 256, np.uint8)
    depth = np.full((H, W), 7.25, np.float32)
    depth[0, 0] = np.inf
    depth[1, 2] = 1500.0  # an overview camera's far ground: past uint16 millimetres
    return Frame(header=header, passes={"rgb": rgb, "semantic": semantic, "instance": instance, "depth": depth})


OVERTAKE = p.WorldEvent(type="overtake", sim_time_s=0.1, entity="vehicle.car.0", instance_id=7, other="bus", other_instance_id=3,
                        details={"edge": "E", "lane": "E_1", "other_lane": "E_0"})


def _scenario():
    a = [
        _frame("a", 0, 0, [_obj(**PERSON, box=(2, 3, 10, 12), amodal=(0.5, 2.5, 11.5, 11.5))]),  # its 3-D box is wider
        _frame("a", 1, 1, [_obj(**PERSON, box=(4, 3, 12, 12)), _obj(**CAR, box=(20, 10, 30, 20), visible_fraction=0.5, truncation=0.2)],
               events=[OVERTAKE]),
        _frame("a", 2, 2, [_obj(**CAR, box=(21, 10, 31, 20)), HIDDEN, _obj(**GLIMPSED, box=(10, 12, 14, 16), visible_fraction=0.05)]),
    ]
    b = [
        _frame("b", 0, 0, [], pose_x=0.0),
        _frame("b", 1, 1, [], pose_x=1.0, events=[OVERTAKE]),
        _frame("b", 2, 2, [_obj(**PERSON, box=(0, 0, 5, 8))], pose_x=2.0),
    ]
    return a, b


PASSES = ["rgb", "semantic", "instance", "depth"]


def _write(root, frames, **kw):
    w = DatasetWriter(root, ["a", "b"], PASSES, scene="test", fps={"a": 10.0, "b": 10.0}, **kw)
    for f in frames:
        w.add(f)
    return w, w.finish()


def test_images_and_headers_of_every_pass(tmp_path):
    a, b = _scenario()
    _write(tmp_path, [x for pair in zip(a, b) for x in pair])
    assert (tmp_path / "a" / "img1" / "000003.png").is_file()  # MOT's image folder
    instance = rgb_from_instance_png(cv2.imread(str(tmp_path / "a" / "instance" / "000002.png"))[..., ::-1])
    assert np.array_equal(instance, a[1]["instance"])
    depth = cv2.imread(str(tmp_path / "a" / "depth" / "000001.exr"), cv2.IMREAD_UNCHANGED)  # float metres by default
    assert depth.dtype == np.float32 and depth[1, 1] == 7.25 and depth[1, 2] == 1500.0 and np.isinf(depth[0, 0])
    assert json.loads((tmp_path / DATASET_FILE).read_text())["depth"]["format"] == "exr"
    lines = (tmp_path / "b" / "frames.jsonl").read_text().splitlines()
    assert [json.loads(x)["frame"] for x in lines] == [0, 1, 2]
    assert json.loads(lines[2])["header"]["objects"][0]["instance_id"] == 5


def test_mot_ground_truth_is_one_based_with_tight_boxes_and_ignore_flags(tmp_path):
    a, b = _scenario()
    _write(tmp_path, a + b)
    gt = (tmp_path / "a" / "gt" / "gt.txt").read_text().splitlines()
    # frame, id, left, top, width, height, conf, class, visibility: the tight box of the mask
    assert gt == [
        "1,5,3.00,4.00,8.00,9.00,1,1,1.0000",
        "2,5,5.00,4.00,8.00,9.00,1,1,1.0000",
        "2,7,21.00,11.00,10.00,10.00,1,3,0.4000",
        "3,7,22.00,11.00,10.00,10.00,1,3,1.0000",
        "3,9,1.00,1.00,6.00,3.00,0,1,0.0000",  # fully hidden: its amodal box cut to the image, ignored
        "3,11,11.00,13.00,4.00,4.00,0,1,0.0500",  # 5 % seen: ignored
    ]
    amodal = (tmp_path / "a" / "gt" / "gt_amodal.txt").read_text().splitlines()
    assert amodal[0] == "1,5,2.00,4.00,11.00,9.00,1,1,1.0000" and amodal[4] == "3,9,-1.00,-2.00,8.00,6.00,0,1,0.0000"
    seqinfo = (tmp_path / "a" / "seqinfo.ini").read_text()
    for field in ("name=a", "imDir=img1", "seqLength=3", "imWidth=32", "imHeight=24", "frameRate=10", "imExt=.png"):
        assert field in seqinfo.splitlines()
    assert (tmp_path / "seqmaps" / "MSS-all.txt").read_text() == "name\na\nb\n"


def test_coco_boxes_areas_masks_and_categories(tmp_path):
    a, b = _scenario()
    _write(tmp_path, a + b)
    c = json.loads((tmp_path / "coco.json").read_text())
    assert [(x["id"], x["name"]) for x in c["categories"]] == [(6, "person"), (7, "car")]  # only the classes listed
    assert len(c["images"]) == 6 and c["images"][3]["file_name"] == "b/img1/000001.png"
    assert c["images"][3]["frame"] == 0 and c["images"][3]["frame_number"] == 1
    first = c["annotations"][0]
    assert first["bbox"] == [2, 3, 8, 9] and first["area"] == 72 and first["iscrowd"] == 0 and first["category_id"] == 6
    assert first["track_id"] == 5 and first["image_id"] == c["images"][0]["id"]
    assert first["segmentation"]["size"] == [H, W] and sum(first["segmentation"]["counts"]) == H * W
    assert len(c["annotations"]) == 6 and "keypoints" not in first and "keypoints" not in c["categories"][0]


def test_coco_lists_only_the_classes_it_annotates(tmp_path):
    a, b = _scenario()
    hidden_bus = HIDDEN.model_copy(update={"instance_id": 12, "name": "bus.12", "class_name": "bus_truck", "class_id": 8})
    frames = a[:2] + [_frame("a", 2, 2, [_obj(**CAR, box=(21, 10, 31, 20)), hidden_bus])] + b
    _write(tmp_path, frames)
    c = json.loads((tmp_path / "coco.json").read_text())
    assert {x["category_id"] for x in c["annotations"]} == {x["id"] for x in c["categories"]} == {6, 7}  # no bus: never seen
    assert "3,12," in (tmp_path / "a" / "gt" / "gt.txt").read_text()  # while gt.txt lists it (conf 0)


def test_rle_is_column_major_from_a_run_of_zeros():
    instance = np.zeros((3, 4), np.uint32)
    instance[0, 0] = instance[1, 0] = instance[2, 3] = 4  # first pixel set, last pixel set
    instance[1, 2] = 9
    assert rle(instance, 4, (0, 0, 4, 3))["counts"] == [0, 2, 9, 1]
    assert rle(instance, 9, (2, 1, 3, 2))["counts"] == [7, 1, 4]


def test_calibration_mtmc_and_ids_consistent_across_cameras(tmp_path):
    a, b = _scenario()
    _write(tmp_path, a + b)
    cal = json.loads((tmp_path / "calibration.json").read_text())["cameras"]
    assert cal["a"]["camera_id"] == 1 and not cal["a"]["moving"] and "frames" not in cal["a"]
    assert cal["b"]["moving"] and [f["world_from_camera"][0][3] for f in cal["b"]["frames"]] == [0.0, 1.0, 2.0]
    assert cal["a"]["K"] == K and cal["a"]["dist_coeffs"] == [0.0] * 5
    mtmc = [line.split() for line in (tmp_path / "mtmc_gt.txt").read_text().splitlines()]
    assert mtmc[0] == ["1", "5", "1", "2", "3", "8", "9", "5.250", "2.500"]
    assert ["2", "5", "3", "0", "0", "5", "8", "5.250", "2.500"] in mtmc
    assert {(row[0], row[1]) for row in mtmc} == {("1", "5"), ("1", "7"), ("1", "11"), ("2", "5")}


def test_events_world_once_view_changes_and_a_hand_over(tmp_path):
    a, b = _scenario()
    _, counts = _write(tmp_path, a + b)
    ev = json.loads((tmp_path / "events.json").read_text())
    assert [(e["type"], e["entity"], e["other"], e["tick"]) for e in ev["world_events"]] == [("overtake", "vehicle.car.0", "bus", 1)]
    view = [(e["type"], e["camera"], e["frame"], e["instance_id"]) for e in ev["view_events"]]
    assert view == [("enter_view", "a", 1, 7), ("leave_view", "a", 2, 5), ("enter_view", "a", 2, 11), ("enter_view", "b", 2, 5)]
    assert [(h["from_camera"], h["to_camera"], h["instance_id"], h["overlap"], h["gap_s"]) for h in ev["handovers"]] == [
        ("a", "b", 5, False, 0.0)]
    assert counts["handovers"] == 1 and counts["coco_annotations"] == 6


def test_an_interrupted_recording_resumes_without_duplicates(tmp_path):
    a, b = _scenario()
    w = DatasetWriter(tmp_path, ["a", "b"], PASSES, scene="test")
    w.add(a[0]), w.add(b[0]), w.add(a[1])
    # Killed while writing b's second line: a torn line is left behind.
    with open(tmp_path / "b" / "frames.jsonl", "a") as f:
        f.write('{"frame": 1, "header": {"cam')
    again = DatasetWriter(tmp_path, ["a", "b"], PASSES, scene="test")
    assert again.resumed and again.frames == {"a": 2, "b": 1}
    assert again.add(b[1]) == 1 and again.add(a[2]) == 2 and again.add(b[2]) == 2
    counts = again.finish()
    assert counts["frames"] == {"a": 3, "b": 3}
    for cam in ("a", "b"):
        lines = (tmp_path / cam / "frames.jsonl").read_text().splitlines()
        assert [json.loads(x)["frame"] for x in lines] == [0, 1, 2]
    once, _ = _write(tmp_path / "once", a + b)
    for name in ("a/gt/gt.txt", "mtmc_gt.txt", "events.json"):
        assert (tmp_path / name).read_text() == (tmp_path / "once" / name).read_text(), name
    manifest = json.loads((tmp_path / DATASET_FILE).read_text())
    assert [r["first_frames"] for r in manifest["runs"]] == [{"a": 0, "b": 0}, {"a": 2, "b": 1}]


def test_another_recording_in_the_folder_is_refused(tmp_path):
    DatasetWriter(tmp_path, ["a", "b"], PASSES, scene="test")
    with pytest.raises(DatasetError, match="another recording"):
        DatasetWriter(tmp_path, ["a"], PASSES, scene="test")
    with pytest.raises(DatasetError, match="another recording"):
        DatasetWriter(tmp_path, ["a", "b"], PASSES, scene="city_day")


def test_ground_truth_rebuilds_from_the_frames_alone(tmp_path):
    a, b = _scenario()
    _write(tmp_path, a + b)
    for name in ("coco.json", "mtmc_gt.txt", "a/gt/gt.txt"):
        (tmp_path / name).unlink()
    build_ground_truth(tmp_path)
    assert (tmp_path / "a" / "gt" / "gt.txt").read_text().startswith("1,5,")


def test_world_events_of_ticks_no_camera_rendered_reach_events_json(tmp_path):
    a, b = _scenario()
    w = DatasetWriter(tmp_path, ["a", "b"], PASSES, scene="test")
    for f in a + b:
        w.add(f)
    lane_change = p.WorldEvent(type="lane_change", sim_time_s=0.15, entity="vehicle.car.0", instance_id=7,
                               details={"edge": "E", "from_lane": "E_0", "to_lane": "E_1", "direction": "left"})
    w.add_world_events(1, 0.1, [OVERTAKE])  # also in the headers: once
    w.add_world_events(15, 1.5, [lane_change])  # a tick between this dataset's frames
    w.add_world_events(16, 1.6, [])
    w.finish()
    ev = json.loads((tmp_path / "events.json").read_text())["world_events"]
    assert [(e["type"], e["tick"]) for e in ev] == [("overtake", 1), ("lane_change", 15)]
    assert len((tmp_path / "world_events.jsonl").read_text().splitlines()) == 2
