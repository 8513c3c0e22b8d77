"""Labelled real images: detection and angle on whole images, arrows on face crops.

A dataset folder holds any of:
  images/NAME.jpg + labels/NAME.txt   YOLO-OBB labels (Ultralytics layout, also in split folders
                                      such as images/val/NAME.jpg + labels/val/NAME.txt): one parcel per line,
                                      `class x1 y1 x2 y2 x3 y3 x4 y4`, corners normalised to [0, 1];
  *.json anywhere below it            labelme files: every polygon is a parcel (its `imagePath`,
                                      relative to the JSON file, names the image);
  arrows.csv                          `file,arrow_direction`: face crops (file relative to the
                                      folder), direction in image terms: left, right, up, down or none.

Images have no depth and no calibration, so the camera stage takes its colour-only path, and the
angle is the image angle of the face's long edge (types.ParcelObservation, uncalibrated: against
the image's u axis). The truth angle is the long edge of the smallest rectangle around the labelled
polygon. Images larger than MAX_SIDE_PX are scaled down first (labels with them).
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from parcelorient.config import Config
from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.marks import read_as_face
from parcelorient.evaluate.metrics import match
from parcelorient.evaluate.samples import (DetectionSample, ParcelSample, angle_figures, arrow_figures,
                                           detection_figures)
from parcelorient.measure.base import image_direction_deg
from parcelorient.observe import CameraStage
from parcelorient.types import ArrowDirection, ArrowPosition, Frame, Method, View

MAX_SIDE_PX = 1600
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


def polygon_angle_deg(points: np.ndarray) -> float:
    """The image angle of the long side of the polygon's smallest enclosing rectangle, in [0, 180):
    counter-clockwise from +u with image-up positive (the uncalibrated angle convention)."""
    corners = cv2.boxPoints(cv2.minAreaRect(np.asarray(points, np.float32)))
    edges = [corners[(i + 1) % 4] - corners[i] for i in range(2)]
    du, dv = max(edges, key=lambda e: float(np.hypot(*e)))
    return image_direction_deg(float(du), float(dv)) % 180.0


def read_yolo_obb(path: Path, width: int, height: int) -> list[np.ndarray]:
    """Polygons (4 x 2, pixels) from a YOLO-OBB label file."""
    polygons = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 9:
            raise EvaluationError(f"{path}:{n}: expected 'class x1 y1 x2 y2 x3 y3 x4 y4', got {len(parts)} fields")
        try:
            xy = np.array([float(v) for v in parts[1:]]).reshape(4, 2)
        except ValueError:
            raise EvaluationError(f"{path}:{n}: the corners must be numbers") from None
        polygons.append(xy * (width, height))
    return polygons


def read_labelme(path: Path) -> tuple[Path, list[np.ndarray]] | None:
    """(image path, polygons in pixels) of a labelme JSON file; None for JSON that is not labelme's
    (no "shapes"), such as a results file kept beside the images."""
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or "shapes" not in data:
            return None
        image = (path.parent / data["imagePath"]).resolve()
        polygons = [np.asarray(s["points"], np.float64) for s in data.get("shapes", [])
                    if s.get("shape_type", "polygon") in ("polygon", "rectangle") and len(s["points"]) >= 2]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise EvaluationError(f"{path} is not a labelme file ({e})") from None
    rect = [p if len(p) > 2 else np.array([p[0], [p[1][0], p[0][1]], p[1], [p[0][0], p[1][1]]]) for p in polygons]
    return image, rect


def labelled_images(folder: Path) -> list[tuple[Path, list[np.ndarray] | Path]]:
    """(image, polygons or a YOLO label file to read once the image size is known) for every labelled image."""
    out: list[tuple[Path, list[np.ndarray] | Path]] = []
    images, labels = folder / "images", folder / "labels"
    if images.is_dir() and labels.is_dir():
        for img in sorted(p for p in images.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES):
            label = (labels / img.relative_to(images)).with_suffix(".txt")
            if label.exists():
                out.append((img, label))
    for js in sorted(folder.rglob("*.json")):
        labelled = read_labelme(js)
        if labelled is not None:
            out.append(labelled)
    return out


def _load(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise EvaluationError(f"cannot read image {path}")
    return image


def _scaled(image: np.ndarray) -> tuple[np.ndarray, float]:
    scale = min(1.0, MAX_SIDE_PX / max(image.shape[:2]))
    if scale == 1.0:
        return image, 1.0
    size = (round(image.shape[1] * scale), round(image.shape[0] * scale))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA), scale


def evaluate_dataset(folder: Path, methods: tuple[Method, ...], config: Config) -> dict:
    """The dataset's figures per method: {"path", "images", "crops", "per_method": {m: {...}}}."""
    if not folder.is_dir():
        raise EvaluationError(f"--dataset {folder} is not a folder")
    items = labelled_images(folder)
    crops = _read_arrows_csv(folder)
    if not items and not crops:
        raise EvaluationError(f"--dataset {folder} has no labels: give images/ with labels/ (YOLO-OBB), labelme "
                              f"JSON files, or arrows.csv")
    per_method = {}
    for method in methods:
        cfg = replace(config, method=method)
        detections, parcels = [], []
        for image_path, labels in items:
            image, scale = _scaled(_load(image_path))
            h, w = image.shape[:2]
            polygons = read_yolo_obb(labels, w, h) if isinstance(labels, Path) else [p * scale for p in labels]
            stage = CameraStage.from_config(cfg, cfg.cameras[View.TOP])  # a fresh colour model per image
            obs, _ = stage.process(Frame(View.TOP, 0, 0.0, image, None, None))
            truth_boxes = [(*p.min(axis=0), *p.max(axis=0)) for p in polygons]
            m = match(truth_boxes, [p.box_xyxy for p in obs.parcels])
            detections.append(DetectionSample(method.value, "dataset", View.TOP, tp=len(m.pairs), fp=len(m.extra),
                                              fn=len(m.missed),
                                              confidences=tuple(obs.parcels[d].confidence for _, d in m.pairs)))
            for ti, di in m.pairs:
                parcels.append(ParcelSample(method.value, "dataset", True, polygon_angle_deg(polygons[ti]), 180.0,
                                            obs.parcels[di].angle_deg, (ArrowPosition.NONE, ArrowDirection.NONE),
                                            (ArrowPosition.NONE, ArrowDirection.NONE)))
        per_method[method.value] = {"detection": detection_figures(detections), "angle": angle_figures(parcels),
                                    "arrow": arrow_figures(_crop_pairs(folder, crops, cfg))}
    return {"path": str(folder), "images": len(items), "crops": len(crops), "per_method": per_method}


def _read_arrows_csv(folder: Path) -> list[tuple[Path, ArrowDirection]]:
    path = folder / "arrows.csv"
    if not path.exists():
        return []
    out = []
    with path.open(newline="") as f:
        for n, row in enumerate(csv.DictReader(f), start=2):
            try:
                out.append((folder / row["file"], ArrowDirection(row["arrow_direction"].strip().capitalize())))
            except (KeyError, ValueError, AttributeError):
                raise EvaluationError(f"{path}:{n}: expected columns file,arrow_direction with a direction of "
                                      f"left, right, up, down or none") from None
    return out


def _crop_pairs(folder: Path, crops: list[tuple[Path, ArrowDirection]], config: Config):
    """(truth, prediction) per crop: the whole crop is the face; only the direction is judged, so a
    found mark is reported at position SIDE and a given direction's truth position is SIDE too."""
    stage = CameraStage.from_config(config, config.cameras[View.SIDE])
    pairs = []
    for path, direction in crops:
        image, _ = _scaled(_load(path))
        found = read_as_face(stage, image)
        side = ArrowPosition.SIDE
        pairs.append(((ArrowPosition.NONE if direction is ArrowDirection.NONE else side, direction),
                      (ArrowPosition.NONE if found is ArrowDirection.NONE else side, found)))
    return pairs
