"""`parcelorient dataset export`: simulator frames of both cameras with YOLO labels, ready to train on.

Layout (Ultralytics'): OUT/images/{train,val}/NAME.jpg, OUT/labels/{train,val}/NAME.txt and
OUT/data.yaml (absolute `path`, one class `box`, as the thesis's "Box"). A label line is
  yolo      `0 cx cy w h`: the box of everything the camera sees of the parcel;
  yolo-obb  `0 x1 y1 x2 y2 x3 y3 x4 y4`: the smallest rectangle around the face the model-free
            detector outlines: the top face for the top camera, the vertical face turned most
            to the camera for the side camera; cut by the image border where it runs out;
all normalised to [0, 1]. A parcel is labelled where at least half of what the camera could see
of it is in view (MIN_VISIBLE, as the evaluation counts it); less visible ones are left out of
the labels, and so seen by the model as neither parcel nor background it must learn.

Frames are taken every 250 mm of belt travel (as `evaluate` samples them); the last
`val_fraction` of each scenario's frames (a stretch of belt no training frame shows) are the
validation split. Images are JPEG, quality 95.

`stacks` adds that many scenes of cartons stacked as in a container or on pallets, seen from the
front (parcelorient.sim.stacks), each labelled by the face of each carton turned most to the
camera: training data for a colour detector that must find cartons beyond the belt; `close_ups`
adds scenes photographed close to one carton. Scene k is drawn from the seed (stack_seed, 11, k)
alone (close-ups: (stack_seed, 12, k)); the last `val_fraction` of each are the validation split.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.datasets import FORMATS, DatasetError, DatasetSummary
from parcelorient.evaluate.frames import MIN_VISIBLE, frame_indices
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import COLOURS, Scenario
from parcelorient.sim.stacks import close_up, stack_scene
from parcelorient.sim.truth import ParcelViewTruth
from parcelorient.types import View

CLASS_NAMES = ("box",)


def face_towards(t: ParcelViewTruth, camera: CameraModel) -> np.ndarray:
    """The 4 belt-frame corners (4 x 3) of the parcel's vertical face turned most to the camera."""
    r = np.asarray(t.rotation, dtype=np.float64)
    half = np.asarray(t.size_mm, dtype=np.float64) / 2
    centre = np.asarray(t.centre_mm, dtype=np.float64)
    up_axis = int(np.argmax(np.abs(r[2])))  # the parcel axis standing upright
    best, best_score = None, -np.inf
    for k in range(3):
        if k == up_axis:
            continue
        for sign in (1.0, -1.0):
            normal = sign * r[:, k]
            face_centre = centre + normal * half[k]
            to_cam = camera.centre_mm - face_centre
            score = float(normal @ to_cam) / float(np.linalg.norm(to_cam))
            if score > best_score:
                a, b = [j for j in range(3) if j != k]
                da, db = r[:, a] * half[a], r[:, b] * half[b]
                best = np.array([face_centre - da - db, face_centre + da - db, face_centre + da + db,
                                 face_centre - da + db])
                best_score = score
    assert best is not None, "one of the four side faces turns most to the camera"
    return best


def labelled_polygon(polygon_uv: np.ndarray, width: int, height: int) -> np.ndarray | None:
    """The smallest rectangle (4 x 2 pixels) around the part of a convex polygon inside the image."""
    image = np.array([[0, 0], [width, 0], [width, height], [0, height]], np.float32)
    poly = np.asarray(polygon_uv, np.float32).reshape(-1, 2)
    if len(poly) < 3 or not np.all(np.isfinite(poly)):
        return None
    hull = cv2.convexHull(poly).reshape(-1, 2)
    area, inside = cv2.intersectConvexConvex(hull, image)
    if area < 16 or inside is None:
        return None
    return cv2.boxPoints(cv2.minAreaRect(inside.reshape(-1, 2))).astype(np.float64)


def label_lines(truths: tuple[ParcelViewTruth, ...], camera: CameraModel, view: View, fmt: str,
                width: int, height: int) -> list[str]:
    """The label file lines of one frame."""
    lines = []
    for t in truths:
        if t.box_xyxy is None or t.visible_fraction < MIN_VISIBLE:
            continue
        if fmt == "yolo":
            x0, y0, x1, y1 = t.box_xyxy
            lines.append(f"0 {(x0 + x1) / 2 / width:.6f} {(y0 + y1) / 2 / height:.6f} "
                         f"{(x1 - x0) / width:.6f} {(y1 - y0) / height:.6f}")
            continue
        if view is View.TOP:
            polygon = np.asarray(t.top_face_uv, dtype=np.float64)
        else:
            uv, z = camera.project(face_towards(t, camera))
            if np.any(z <= 0):
                continue
            polygon = uv
        rect = labelled_polygon(polygon, width, height)
        if rect is None:
            continue
        rect = np.clip(rect / (width, height), 0.0, 1.0)
        lines.append("0 " + " ".join(f"{v:.6f}" for v in rect.ravel()))
    return lines


def with_all_colours(scenario: Scenario) -> Scenario:
    """The scenario with parcels of every colour: a detector trained on kraft alone fails on the rest
    (as the thesis's did, and as the first shipped model did: docs/MODEL.md)."""
    return replace(scenario, parcels=replace(scenario.parcels, colours=COLOURS))


def prepare(out: Path) -> None:
    """A new or empty folder with the split folders of images and labels (a used one is refused)."""
    if out.exists() and any(out.iterdir()):
        raise DatasetError(f"{out} is not empty; give a new folder (nothing was written)")
    for split in ("train", "val"):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)


def data_yaml(out: Path) -> str:
    names = "\n".join(f"  {i}: {n}" for i, n in enumerate(CLASS_NAMES))
    return f"path: {out.resolve()}\ntrain: images/train\nval: images/val\nnames:\n{names}\n"


def _write(out: Path, split: str, name: str, color: np.ndarray, lines: list[str],
           counts: tuple[dict[str, int], dict[str, int]]) -> None:
    """Write one picture and its label file, and count them in (images, labels) per split."""
    if not cv2.imwrite(str(out / "images" / split / f"{name}.jpg"), color, [cv2.IMWRITE_JPEG_QUALITY, 95]):
        raise DatasetError(f"cannot write images to {out}")
    (out / "labels" / split / f"{name}.txt").write_text("".join(f"{line}\n" for line in lines))
    counts[0][split] += 1
    counts[1][split] += len(lines)


def stack_lines(faces: tuple[np.ndarray, ...], width: int, height: int) -> list[str]:
    """YOLO-OBB lines of a stack scene's faces (4 x 2 pixel rectangles)."""
    return ["0 " + " ".join(f"{v:.6f}" for v in np.clip(f / (width, height), 0.0, 1.0).ravel()) for f in faces]


def export(scenarios: list[Scenario], frames: int, out: Path, fmt: str, val_fraction: float = 0.2,
           progress: Callable[[int, int], None] | None = None, stacks: int = 0,
           stack_seed: int = 0, close_ups: int = 0) -> DatasetSummary:
    """Write the dataset (see the module docstring); returns what was written."""
    if fmt not in FORMATS:
        raise DatasetError(f"--format {fmt} must be one of {', '.join(FORMATS)}")
    if min(frames, stacks, close_ups) < 0 or frames + stacks + close_ups < 1:
        raise DatasetError(f"--frames {frames}, --stacks {stacks} and --close-ups {close_ups} must not be negative, "
                           "and one must be at least 1")
    if (stacks or close_ups) and fmt != "yolo-obb":
        raise DatasetError("--stacks and --close-ups scenes are labelled by faces: use --format yolo-obb")
    if not 0.0 <= val_fraction < 1.0:
        raise DatasetError(f"--val-fraction {val_fraction} must be in [0, 1)")
    prepare(out)
    images, labels = {"train": 0, "val": 0}, {"train": 0, "val": 0}
    total, done = len(scenarios) * frames + stacks + close_ups, 0
    first_val = frames - int(round(frames * val_fraction))
    for scenario in scenarios if frames else []:
        sim = ConveyorSim(scenario)
        stem = scenario.name.replace("/", "_")
        for k, i in enumerate(frame_indices(scenario, frames)):
            split = "val" if k >= first_val else "train"
            for view in View:
                frame, truth = sim.render(view, i)
                h, w = frame.color.shape[:2]
                lines = label_lines(truth.parcels, sim.cameras[view], view, fmt, w, h)
                _write(out, split, f"{stem}_{view.value}_{i:06d}", frame.color, lines, (images, labels))
            done += 1
            if progress:
                progress(done, total)
    for count, tag, draw, kind in ((stacks, 11, stack_scene, "stacks"), (close_ups, 12, close_up, "close")):
        first_val = count - int(round(count * val_fraction))
        for k in range(count):
            split = "val" if k >= first_val else "train"
            scene = draw(np.random.default_rng([stack_seed, tag, k]))
            h, w = scene.color.shape[:2]
            _write(out, split, f"{kind}_{stack_seed}_{k:06d}", scene.color, stack_lines(scene.faces, w, h),
                   (images, labels))
            done += 1
            if progress:
                progress(done, total)
    (out / "data.yaml").write_text(data_yaml(out))
    return DatasetSummary(images, labels, out)
