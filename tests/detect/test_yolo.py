"""The YOLO ONNX detector on tiny generated models whose output is fixed: layouts, letterbox, NMS."""

import math
from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from conftest import sim_with
from parcelorient.detect.yolo import (Candidates, Layout, Letterbox, ModelError, YoloDetector, YoloSettings,
                                      recognise_layout, suppress)
from parcelorient.config import Config
from parcelorient.types import Frame, View


def fixed_model(path, output: np.ndarray, size: int = 320, meta: dict | None = None, dynamic: bool = False):
    """An ONNX model that takes (1, 3, size, size) images and always answers `output` (it still reads
    its input, so ONNX Runtime runs a real graph: output + 0 * mean(images))."""
    shape = [1, 3, "h", "w"] if dynamic else [1, 3, size, size]
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, shape)
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(output.shape))
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
        helper.make_node("Add", ["answer", "nothing"], ["output0"]),
    ]
    inits = [numpy_helper.from_array(output.astype(np.float32), "answer"),
             numpy_helper.from_array(np.array(0.0, np.float32), "zero")]
    graph = helper.make_graph(nodes, "fixed", [images], [out], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in (meta or {}).items():
        model.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def frame(w: int = 1280, h: int = 720) -> Frame:
    return Frame(View.TOP, 0, 0.0, np.zeros((h, w, 3), np.uint8))


def test_letterbox_geometry_by_hand():
    box = Letterbox.fit((1280, 720), (320, 320))  # scale 1/4: 320 x 180, 70 px of grey above and below
    assert (box.resized_wh, box.left, box.top) == ((320, 180), 0, 70)
    np.testing.assert_allclose(box.to_image([[0, 70], [160, 160], [320, 250]]), [[0, 0], [640, 360], [1280, 720]])
    image = np.full((720, 1280, 3), 200, np.uint8)
    padded = box.apply(image)
    assert padded.shape == (320, 320, 3)
    assert (padded[:70] == 114).all() and (padded[250:] == 114).all() and (padded[70:250] == 200).all()
    tall = Letterbox.fit((600, 800), (416, 416))  # portrait: 312 x 416, 52 px each side
    assert (tall.resized_wh, tall.left, tall.top) == ((312, 416), 52, 0)
    np.testing.assert_allclose(tall.to_image([[52, 0], [364, 416]]), [[0, 0], [600, 800]])
    odd = Letterbox.fit((1281, 719), (320, 320))  # rounding: each axis mapped by its own exact factor
    pts = np.array([[0.0, 0.0], [1281.0, 719.0], [333.3, 444.4]])
    np.testing.assert_allclose(odd.to_image(odd.to_input(pts)), pts, atol=1e-9)


def test_v8_layout_boxes_come_back_in_frame_pixels(tmp_path):
    # columns: cx, cy, w, h, score (1 class), in the 320 x 320 input
    boxes = np.array([[160, 110, 80, 40, 0.9],   # -> frame (480, 80)-(800, 240)
                      [162, 111, 80, 40, 0.6],   # the same parcel again: suppressed
                      [60, 200, 40, 40, 0.1]],   # below the score threshold
                     np.float32).T[None]
    det = YoloDetector(fixed_model(tmp_path / "v8.onnx", boxes))
    assert det.layout is Layout.V8
    (d,) = det.detect(frame())
    assert d.box_xyxy == (480, 80, 800, 240)
    np.testing.assert_allclose(d.outline_uv, [[480, 80], [800, 80], [800, 240], [480, 240]])
    assert d.confidence == pytest.approx(0.9) and not d.truncated and d.centre_mm is None


def test_v5_layout_scores_are_objectness_times_class(tmp_path):
    rows = np.array([[[160, 160, 64, 64, 0.8, 0.5, 1.0],     # class 1 scores 0.8
                      [100, 100, 32, 32, 0.9, 0.2, 0.2]]],   # 0.18: dropped
                    np.float32)
    det = YoloDetector(fixed_model(tmp_path / "v5.onnx", rows, meta={"names": "{0: 'box', 1: 'parcel'}"}))
    assert det.layout is Layout.V5 and det.names == {0: "box", 1: "parcel"}
    (d,) = det.detect(frame())
    assert d.confidence == pytest.approx(0.8)
    assert d.box_xyxy == (512, 232, 768, 488)  # (160 +- 32) * 4, (160 - 70 +- 32) * 4


def test_obb_layout_gives_the_rotated_outline(tmp_path):
    a = math.radians(30.0)
    rows = np.array([[160, 160, 80, 40, 0.95, a],
                     [160, 160, 80, 40, 0.7, a + 0.05]],  # nearly the same box: suppressed by rotated NMS
                    np.float32).T[None]
    det = YoloDetector(fixed_model(tmp_path / "obb.onnx", rows, meta={"task": "obb", "names": "{0: 'box'}"}))
    assert det.layout is Layout.OBB
    (d,) = det.detect(frame())
    centre = np.array([640.0, 360.0])
    along, across = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    expected = [centre - 160 * along - 80 * across, centre + 160 * along - 80 * across,
                centre + 160 * along + 80 * across, centre - 160 * along + 80 * across]
    np.testing.assert_allclose(d.outline_uv, expected, atol=1e-3)


def test_layout_recognised_from_shape_and_metadata():
    assert recognise_layout((1, 6, 2100), 1, None) is Layout.OBB  # 5 + 1 class rows
    assert recognise_layout((1, 6, 2100), 2, None) is Layout.V8   # 4 + 2 classes
    assert recognise_layout((1, 6, 2100), None, "obb") is Layout.OBB
    assert recognise_layout((1, 6, 2100), None, None) is Layout.V8
    assert recognise_layout((1, 10647, 6), None, None) is Layout.V5
    with pytest.raises(ModelError, match="rows, columns"):
        recognise_layout((1, 3, 20, 20), None, None)


def candidates(rows, angles=None):
    rows = np.asarray(rows, float)
    return Candidates(rows[:, :4], np.zeros(len(rows)) if angles is None else np.radians(angles), rows[:, 4],
                      rows[:, 5].astype(int))


def test_nms_against_hand_made_overlaps():
    # two 100 x 100 boxes 25 px apart overlap by IoU 7500 / 12500 = 0.6; 60 px apart, 0.25
    c = candidates([[100, 100, 100, 100, 0.9, 0], [125, 100, 100, 100, 0.8, 0], [300, 100, 100, 100, 0.7, 0],
                    [360, 100, 100, 100, 0.6, 0], [100, 100, 100, 100, 0.5, 1]])
    assert suppress(c, 0.45, rotated=False).tolist() == [0, 2, 3, 4]  # 1 goes; 3 stays (0.25); 4 is another class
    assert suppress(c, 0.65, rotated=False).tolist() == [0, 1, 2, 3, 4]


def test_rotated_nms_against_hand_made_overlaps():
    # the same 100 x 20 bar twice, one turned 180 degrees (identical): one goes; a bar crossing it at
    # 90 degrees overlaps by 400 / 3600 = 0.11 and stays
    c = candidates([[0, 0, 100, 20, 0.9, 0], [0, 0, 100, 20, 0.8, 0], [0, 0, 100, 20, 0.7, 0]], angles=[10, 190, 100])
    assert suppress(c, 0.45, rotated=True).tolist() == [0, 2]


def test_dynamic_input_takes_imgsz_and_class_filter(tmp_path):
    boxes = np.array([[[160.0], [160.0], [64.0], [64.0], [0.1], [0.9]]], np.float32)  # 2 classes, class 1 wins
    path = fixed_model(tmp_path / "dyn.onnx", boxes, dynamic=True, meta={"names": "{0: 'box', 1: 'label'}"})
    det = YoloDetector(path, YoloSettings(imgsz=320, classes=("box",)))
    assert det.input_wh == (320, 320) and det.detect(frame()) == []  # the only box is a label
    with pytest.raises(ModelError, match="model.imgsz"):
        YoloDetector(path)
    with pytest.raises(ModelError, match="no class crate"):
        YoloDetector(path, YoloSettings(imgsz=320, classes=("crate",)))


def test_bad_model_files_are_refused_with_what_to_do(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        YoloDetector(tmp_path / "none.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model at all")
    with pytest.raises(ModelError, match="is it an ONNX file"):
        YoloDetector(junk)
    with pytest.raises(ModelError, match="onnxruntime-openvino"):
        YoloDetector(fixed_model(tmp_path / "m.onnx", np.zeros((1, 5, 1), np.float32)),
                     YoloSettings(provider="openvino"))
    with pytest.raises(ValueError, match="provider"):
        YoloSettings(provider="tpu")


def test_depth_places_a_detection_on_the_belt(tmp_path):
    """A model answering the true top face of a rendered parcel: its centre and face height from depth."""
    sim = sim_with({"family": "vertical", "yaw_deg": 20.0, "x0_mm": 0.0})
    f, truth = sim.render(View.TOP, 0)
    (t,) = truth.parcels
    box = Letterbox.fit((f.color.shape[1], f.color.shape[0]), (640, 640))
    top = np.array(t.top_face_uv)
    (cx, cy), (cx1, cy1) = box.to_input([(top.min(axis=0) + top.max(axis=0)) / 2, top.max(axis=0)])
    w, h = 2 * (cx1 - cx), 2 * (cy1 - cy)
    det = YoloDetector(fixed_model(tmp_path / "top.onnx", np.array([[[cx], [cy], [w], [h], [0.9]]], np.float32), 640))
    (d,) = det.detect(f)
    assert d.face_height_mm == pytest.approx(2 * t.centre_mm[2], abs=12.0)  # lying on the belt: top at twice its centre
    assert d.centre_mm[0] == pytest.approx(t.centre_mm[0], abs=25.0)
    assert d.centre_mm[1] == pytest.approx(t.centre_mm[1], abs=25.0)


def test_an_upright_box_takes_the_outline_of_the_model_free_detection(tmp_path):
    """A detect (not OBB) model says nothing of the rotation: the face outline comes from the belt
    detector's matching detection, so the angle is measured as before."""
    from parcelorient.detect.belt import BeltDetector
    from parcelorient.evaluate.metrics import angle_error_deg
    from parcelorient.measure.angle import OutlineAngle

    sim = sim_with({"family": "vertical", "yaw_deg": 35.0})
    f, truth = sim.render(View.TOP, 0)
    (t,) = truth.parcels
    box = Letterbox.fit((f.color.shape[1], f.color.shape[0]), (640, 640))
    x0, y0, x1, y1 = t.box_xyxy
    (cx, cy), (cx1, cy1) = box.to_input([[(x0 + x1) / 2, (y0 + y1) / 2], [x1, y1]])
    rows = np.array([[[cx], [cy], [2 * (cx1 - cx)], [2 * (cy1 - cy)], [0.8]]], np.float32)
    path = fixed_model(tmp_path / "upright.onnx", rows, 640)
    (plain,) = YoloDetector(path).detect(f)
    assert OutlineAngle().measure(f, plain) in (0.0, 90.0)  # the rectangle's own edges
    (refined,) = YoloDetector(path, refine=BeltDetector()).detect(f)
    assert refined.confidence == pytest.approx(0.8)
    assert abs(angle_error_deg(OutlineAngle().measure(f, refined), t.rotate_angle_deg, t.angle_symmetry_deg)) < 3.0


def test_an_oriented_box_a_few_degrees_off_takes_the_exact_depth_outline(tmp_path):
    from parcelorient.detect.belt import BeltDetector
    from parcelorient.evaluate.metrics import angle_error_deg
    from parcelorient.measure.angle import OutlineAngle

    sim = sim_with({"family": "vertical", "yaw_deg": 25.0})
    f, truth = sim.render(View.TOP, 0)
    (t,) = truth.parcels
    box = Letterbox.fit((f.color.shape[1], f.color.shape[0]), (640, 640))
    (cx, cy), (w, h), a = cv2.minAreaRect(box.to_input(t.top_face_uv).astype(np.float32))
    rows = np.array([[[cx], [cy], [w], [h], [0.7], [math.radians(a + 4.0)]]], np.float32)  # 4 degrees off
    path = fixed_model(tmp_path / "obb.onnx", rows, 640, meta={"task": "obb", "names": "{0: 'box'}"})
    (plain,) = YoloDetector(path).detect(f)
    off = abs(angle_error_deg(OutlineAngle().measure(f, plain), t.rotate_angle_deg, t.angle_symmetry_deg))
    assert 3.0 < off < 5.0
    (refined,) = YoloDetector(path, refine=BeltDetector()).detect(f)
    assert refined.confidence == pytest.approx(0.7)
    assert abs(angle_error_deg(OutlineAngle().measure(f, refined), t.rotate_angle_deg, t.angle_symmetry_deg)) < 1.5


def test_the_shipped_model_finds_a_parcel_where_the_simulator_put_it():
    from parcelorient.detect.base import iou
    from parcelorient.detect.yolo import SHIPPED_MODEL

    assert SHIPPED_MODEL.is_file() and SHIPPED_MODEL.stat().st_size < 15e6
    detector = YoloDetector(SHIPPED_MODEL)
    assert detector.layout is Layout.OBB and detector.names == {0: "box"} and detector.input_wh == (320, 320)
    sim = sim_with({"family": "vertical", "yaw_deg": 30.0})
    f, truth = sim.render(View.TOP, 0)
    (t,) = truth.parcels
    found = detector.detect(f)
    top = np.asarray(t.top_face_uv)
    face = (*top.min(axis=0), *top.max(axis=0))
    assert len(found) == 1
    outline = np.asarray(found[0].outline_uv)
    assert iou((*outline.min(axis=0), *outline.max(axis=0)), face) > 0.7  # the top face, as it was trained


def test_frames_without_depth_go_to_the_model_where_the_config_says_so():
    from dataclasses import replace

    from parcelorient.config import config_from_dict
    from parcelorient.detect.belt import BeltDetector
    from parcelorient.detect.kinds import ByDepth, build_detector
    from parcelorient.detect.yolo import CARTONS_MODEL

    config = config_from_dict({"cameras": {"top": {"without_depth": "cartons"}}})
    detector = build_detector(config, config.cameras[View.TOP])
    assert isinstance(detector, ByDepth) and isinstance(detector.with_depth, BeltDetector)
    assert isinstance(build_detector(Config(), Config().cameras[View.TOP]), BeltDetector)  # the default
    sim = sim_with({"family": "vertical", "yaw_deg": 30.0})
    f, _ = sim.render(View.TOP, 0)
    colour_only = replace(f, depth_mm=None)
    model = YoloDetector(CARTONS_MODEL, refine=BeltDetector())
    assert [d.box_xyxy for d in detector.detect(colour_only)] == [d.box_xyxy for d in model.detect(colour_only)]
    assert [d.box_xyxy for d in detector.detect(f)] == [d.box_xyxy for d in BeltDetector().detect(f)]


@pytest.mark.parametrize("value", ["onnx", "darknet", "yolo9"])
def test_only_a_shipped_detector_reads_frames_without_depth(value):
    from parcelorient.config import ConfigError, config_from_dict

    with pytest.raises(ConfigError, match="without_depth"):
        config_from_dict({"cameras": {"side": {"without_depth": value}}})


REAL_CARTONS = Path(__file__).resolve().parents[3] / "shared" / "realdata-dev" / "cartons-side"


@pytest.mark.skipif(not REAL_CARTONS.is_dir(), reason="needs ../shared/realdata-dev beside the clone")
def test_the_shipped_colour_model_finds_real_cartons(tmp_path):
    import json

    from parcelorient.cli import main

    out = tmp_path / "real.json"
    assert main(["evaluate", "--dataset", str(REAL_CARTONS), "--method", "default", "--detector", "cartons",
                 "--json", str(out)]) == 0
    found = json.loads(out.read_text())["dataset"]["per_method"]["default"]["detection"]
    # a floor under today's figures (docs/MODEL.md: recall 57.1% at precision 17.7%); the belt
    # model (parcels-obb.onnx), trained on belt frames alone, finds 5.3% at 10.9%
    assert found["tp"] + found["fn"] == 133
    assert found["recall"] >= 0.5 and found["precision"] >= 0.15
