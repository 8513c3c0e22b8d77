"""RGB-D datasets in the evaluation: frames written from the simulator with their exact truth as
labels (top faces, sizes), judged through the camera stage; the overlap rules on hand-made
outlines; and the real development frames with our own labels, where they are beside the clone."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from parcelorient.camera import Intrinsics
from parcelorient.cli import main
from parcelorient.config import Config
from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.parcels import lying_size_mm
from parcelorient.evaluate.rgbd import RgbdFrame, camera_of, classify, evaluate_rgbd
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.types import View

REAL = Path(__file__).resolve().parents[1] / "data" / "rgbd-dev"
SHARED = Path(__file__).resolve().parents[3] / "shared" / "realdata-dev"


def _write(folder: Path, scenario: str, indices: list[int], pose: bool) -> int:
    """Top-camera frames of a scenario as an RGB-D dataset, labelled from the truth; the faces labelled."""
    sim = ConveyorSim(load_scenario(scenario))
    camera = sim.cameras[View.TOP]
    k = camera.intrinsics
    image = np.array([[0, 0], [k.width - 1, 0], [k.width - 1, k.height - 1], [0, k.height - 1]], np.float32)
    frames, labelled = [], 0
    for i in indices:
        frame, truth = sim.render(View.TOP, i)
        cv2.imwrite(str(folder / f"{i}.png"), frame.color)
        cv2.imwrite(str(folder / f"{i}_depth.png"), frame.depth_mm)
        faces, ignore = [], []
        for t in truth.parcels:  # every top face in view, labelled as far as it shows; slivers ignored
            inside, clipped = cv2.intersectConvexConvex(np.array(t.top_face_uv, np.float32), image)
            if inside > 5000:
                whole = all(0 <= u < k.width and 0 <= v < k.height for u, v in t.top_face_uv)
                faces.append({"corners": clipped.reshape(-1, 2).tolist(),
                              "size_mm": list(lying_size_mm(t)) if whole else None})
            elif t.box_xyxy is not None:
                x0, y0, x1, y1 = t.box_xyxy
                ignore.append([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        labelled += len(faces)
        to_world = np.eye(4)
        to_world[:3, :3], to_world[:3, 3] = camera.rotation.T, camera.centre_mm / 1000.0
        frames.append({"name": str(i), "color": f"{i}.png", "depth": f"{i}_depth.png",
                       "intrinsics": {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx,
                                      "cy": k.cy},
                       "pose": to_world.tolist() if pose else None, "faces": faces, "ignore": ignore})
    (folder / "rgbd.json").write_text(json.dumps({"frames": frames}))
    return labelled


@pytest.mark.parametrize("pose", [True, False])
def test_simulated_rgbd_frames_judged_against_their_truth(tmp_path, pose):
    labelled = _write(tmp_path, "lab/parcels_2", list(range(10, 130, 10)), pose)
    result = evaluate_rgbd(tmp_path, Config(), pictures=tmp_path)
    assert labelled >= 4 and result["faces"] == labelled
    assert result["separated"] == labelled and result["false"] == 0  # two parcels apart: each found alone
    assert result["angle"]["n"] >= 4  # the faces wholly in view
    assert result["angle"]["within_5deg"] == 1.0 and result["size"]["median_error_mm"] < 10.0
    assert all(abs(f["camera_height_mm"] - 1200.0) < 5.0 for f in result["per_frame"])  # labelled or fitted
    assert (tmp_path / "rgbd_40.png").exists()


def test_the_overlap_rules():
    shape = (200, 400)
    face_a = np.array([[10, 10], [100, 10], [100, 100], [10, 100]], float)
    face_b = face_a + [120, 0]
    one_over_both = np.array([[5, 5], [225, 5], [225, 105], [5, 105]], float)
    left, right = face_a.copy(), face_a.copy()
    left[[1, 2], 0] = 55
    right[[0, 3], 0] = 55
    stray = np.array([[300, 150], [380, 150], [380, 190], [300, 190]], float)
    assert classify([face_a, face_b], [face_a + 1, face_b - 1], shape)[:2] == (["separated", "separated"], 0)
    assert classify([face_a, face_b], [one_over_both], shape)[:2] == (["merged", "merged"], 0)
    assert classify([face_a], [left, right], shape)[:2] == (["split"], 0)
    assert classify([face_a], [stray], shape)[:2] == (["missed"], 1)


def test_the_plane_is_fitted_where_the_frame_says_the_belt_is():
    """A camera 1.2 m straight above a belt that fills only the image's bottom quarter, the floor
    2 m below it elsewhere, across the band `calibrate --plane` searches by default: with the
    frame's `plane_region` on the belt, the belt is the plane; without, the floor."""
    k = Intrinsics(640, 480, 525.0, 525.0, 320.0, 240.0)
    depth = np.full((480, 640), 2000, np.uint16)
    depth[360:] = 1200
    region = np.array([[0, 370], [639, 370], [639, 479], [0, 479]], float)
    frame = RgbdFrame("belt", np.zeros((480, 640, 3), np.uint8), depth, k, None, 0.0, (), (), (), region)
    assert abs(camera_of(frame).centre_mm[2] - 1200.0) < 5.0
    assert abs(camera_of(replace(frame, plane_region=None)).centre_mm[2] - 2000.0) < 5.0


def test_a_broken_manifest_is_one_line(tmp_path, capsys):
    (tmp_path / "rgbd.json").write_text('{"frames": [{"color": "none.png"}]}')
    with pytest.raises(EvaluationError, match="rgbd.json"):
        evaluate_rgbd(tmp_path, Config())
    assert main(["evaluate", "--dataset", str(tmp_path)]) == 2
    assert "rgbd.json" in capsys.readouterr().err


@pytest.mark.skipif(not SHARED.is_dir(), reason="needs ../shared/realdata-dev beside the clone")
def test_the_real_development_frames_with_our_labels(tmp_path, capsys):
    """Our labels of the real frames (tests/data/rgbd-dev/rgbd.json, the images stay in ../shared):
    the command reports every figure; how good they are is for docs/EVALUATION.md, not a test."""
    out = tmp_path / "e.json"
    assert main(["evaluate", "--dataset", str(REAL), "--json", str(out), "--report", str(tmp_path / "r")]) == 0
    g = json.loads(out.read_text())["rgbd"]
    assert g["frames"] == 5 and g["faces"] == 4
    assert g["separated"] + g["merged"] + g["split"] + g["missed"] == g["faces"]
    assert "RGB-D frames" in capsys.readouterr().out and list((tmp_path / "r").glob("rgbd_*.png"))


def test_the_camera_json_layout_reads_as_the_manifest_does(tmp_path):
    """camera.json + images/ + depth/ + labels/ (YOLO-OBB) + sizes.csv, written from the same frames."""
    manifest = tmp_path / "m"
    manifest.mkdir()
    _write(manifest, "lab/parcels_2", list(range(10, 130, 10)), pose=True)
    frames = json.loads((manifest / "rgbd.json").read_text())["frames"]
    layout = tmp_path / "l"
    for sub in ("images", "depth", "labels"):
        (layout / sub).mkdir(parents=True)
    k = frames[0]["intrinsics"]
    (layout / "camera.json").write_text(json.dumps({**k, "pose": frames[0]["pose"]}))
    rows = ["file,index,length_mm,width_mm,height_mm"]
    for f in frames:
        (layout / "images" / f["color"]).write_bytes((manifest / f["color"]).read_bytes())
        (layout / "depth" / f["color"]).write_bytes((manifest / f["depth"]).read_bytes())
        whole = [face for face in f["faces"] if face["size_mm"] is not None]
        lines = [" ".join(["0"] + [f"{u / k['width']:.6f} {v / k['height']:.6f}" for u, v in face["corners"]])
                 for face in whole]
        (layout / "labels" / f"{f['name']}.txt").write_text("\n".join(lines))
        rows += [f"{f['color']},{i},{','.join(map(str, face['size_mm']))}" for i, face in enumerate(whole)]
    (layout / "sizes.csv").write_text("\n".join(rows))
    result = evaluate_rgbd(layout, Config())
    assert result["faces"] >= 4 and result["separated"] == result["faces"]
    assert result["angle"]["within_5deg"] == 1.0 and result["size"]["median_error_mm"] < 10.0
