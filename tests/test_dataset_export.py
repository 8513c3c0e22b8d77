"""`parcelorient dataset export`: label geometry against the simulator's truth, splits, refusals."""

import cv2
import numpy as np
import pytest

from conftest import quiet_scenario, sim_with
from parcelorient.cli import main
from parcelorient.datasets import DatasetError
from parcelorient.datasets.export import export, label_lines, labelled_polygon
from parcelorient.evaluate.dataset import labelled_images
from parcelorient.sim.scenario import load_scenario
from parcelorient.sim.stacks import stack_scene
from parcelorient.types import View


def labels(sim, view, fmt):
    frame, truth = sim.render(view, 0)
    h, w = frame.color.shape[:2]
    rows = [np.array(line.split()[1:], float)
            for line in label_lines(truth.parcels, sim.cameras[view], view, fmt, w, h)]
    return rows, truth, (w, h)


def test_top_camera_obb_is_the_rectangle_of_the_true_top_face():
    sim = sim_with({"family": "vertical", "yaw_deg": 30.0})
    (row,), truth, (w, h) = labels(sim, View.TOP, "yolo-obb")
    corners = row.reshape(4, 2) * (w, h)
    (t,) = truth.parcels
    expected = cv2.boxPoints(cv2.minAreaRect(np.asarray(t.top_face_uv, np.float32)))
    # the same rectangle: every labelled corner is one of the true face's rectangle corners
    for c in corners:
        assert np.min(np.linalg.norm(expected - c, axis=1)) < 1.0
    edge = corners[1] - corners[0]  # the top camera looks down: the face's long edge at 30 degrees in the image
    angle = np.degrees(np.arctan2(-edge[1], edge[0])) % 90.0
    assert min(abs(angle - 30.0), abs(angle - 60.0)) < 3.0


def test_side_camera_obb_is_the_face_turned_to_the_camera():
    sim = sim_with({"family": "z-horizontal", "yaw_deg": 0.0, "size_class": "medium"})
    (row,), truth, (w, h) = labels(sim, View.SIDE, "yolo-obb")
    (t,) = truth.parcels
    corners = row.reshape(4, 2) * (w, h)
    sides = sorted([np.linalg.norm(corners[1] - corners[0]), np.linalg.norm(corners[2] - corners[1])])
    # yaw 0: one face looks straight across the belt at the camera; it spans the parcel's axis along
    # the belt and its upright axis
    r = np.abs(np.asarray(t.rotation))
    along, up = t.size_mm[int(np.argmax(r[0]))], t.size_mm[int(np.argmax(r[2]))]
    assert sides[1] / sides[0] == pytest.approx(max(along, up) / min(along, up), rel=0.12)
    x0, y0, x1, y1 = t.box_xyxy  # and it lies within what the camera sees of the parcel
    assert corners[:, 0].min() >= x0 - 2 and corners[:, 0].max() <= x1 + 2
    assert corners[:, 1].min() >= y0 - 2 and corners[:, 1].max() <= y1 + 2


def test_axis_aligned_labels_are_the_true_boxes():
    sim = sim_with({"family": "vertical", "yaw_deg": 10.0, "x0_mm": -200.0}, {"family": "vertical", "x0_mm": 250.0})
    rows, truth, (w, h) = labels(sim, View.TOP, "yolo")
    expected = sorted(((x0 + x1) / 2 / w, (y0 + y1) / 2 / h, (x1 - x0) / w, (y1 - y0) / h)
                      for x0, y0, x1, y1 in (t.box_xyxy for t in truth.parcels))
    np.testing.assert_allclose(sorted(map(tuple, rows)), expected, atol=1e-5)


def test_a_face_running_out_of_the_image_is_cut_at_its_border():
    rect = labelled_polygon(np.array([[-50, 100], [150, 100], [150, 300], [-50, 300]]), 1280, 720)
    xs, ys = rect[:, 0], rect[:, 1]
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == pytest.approx((0, 150, 100, 300), abs=0.5)
    assert labelled_polygon(np.array([[-500, 0], [-100, 0], [-100, 50]]), 1280, 720) is None  # wholly outside


def test_export_writes_splits_and_data_yaml(tmp_path):
    out = tmp_path / "ds"
    summary = export([quiet_scenario()], 5, out, "yolo-obb", val_fraction=0.2)
    assert summary.images == {"train": 8, "val": 2}  # 4 + 1 frames of both cameras
    assert len(list((out / "images" / "train").glob("*.jpg"))) == 8
    assert len(list((out / "labels" / "val").glob("*.txt"))) == 2
    yaml = (out / "data.yaml").read_text()
    assert f"path: {out.resolve()}" in yaml and "train: images/train" in yaml and "0: box" in yaml
    assert len(labelled_images(out)) == 10  # the evaluation reads it back as a YOLO-OBB dataset
    with pytest.raises(DatasetError, match="not empty"):
        export([quiet_scenario()], 1, out, "yolo")


def test_stack_scenes_are_written_with_their_labels_and_split(tmp_path):
    out = tmp_path / "stacks"
    summary = export([], 0, out, "yolo-obb", val_fraction=0.25, stacks=4, stack_seed=7)
    assert summary.images == {"train": 3, "val": 1}
    scene = stack_scene(np.random.default_rng([7, 11, 3]))  # the last scene is the validation one
    h, w = scene.color.shape[:2]
    rows = (out / "labels" / "val" / "stacks_7_000003.txt").read_text().splitlines()
    assert len(rows) == len(scene.faces) > 0
    first = np.array(rows[0].split()[1:], float).reshape(4, 2) * (w, h)
    np.testing.assert_allclose(first, np.clip(scene.faces[0], 0, (w, h)), atol=0.01)
    with pytest.raises(DatasetError, match="yolo-obb"):
        export([], 0, tmp_path / "boxes", "yolo", stacks=2)


def test_the_cli_refuses_bad_input_in_one_line(tmp_path, capsys):
    assert main(["dataset", "export", "--scenario", "no/such.toml", "--out", str(tmp_path / "x")]) == 2
    assert main(["dataset", "export", "--frames", "0", "--scenario", "lab/parcels_1",
                 "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "not found" in err and "--frames" in err and "Traceback" not in err
    assert load_scenario("lab/parcels_1")  # the built-in names it takes
