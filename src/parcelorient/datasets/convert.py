"""Other people's labels as YOLO datasets (the layout `dataset export` writes, so `train` takes them).

  from-openimages  Open Images v6 box annotations (`ImageID, ..., LabelName, ..., XMin, XMax, YMin,
                   YMax, ...`, corners normalised to [0, 1]) of one class (default /m/025dyy, "Box":
                   the class the thesis trained its YOLOv3 on, 5.2.1) to YOLO boxes `0 cx cy w h`.
  from-labelme     labelme polygons to YOLO-OBB: each polygon's smallest enclosing rectangle,
                   `0 x1 y1 ... x4 y4` normalised; polygons of other shapes (points, lines) are skipped.

Images are copied (never moved); every `val_every`-th image, in name order, goes to the
validation split.
"""

from __future__ import annotations

import csv
import json
import shutil
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from parcelorient.datasets import DatasetError, DatasetSummary
from parcelorient.datasets.export import data_yaml, prepare

OPEN_IMAGES_BOX = "/m/025dyy"
_OPEN_IMAGES_COLUMNS = ("ImageID", "LabelName", "XMin", "XMax", "YMin", "YMax")


def _write(out: Path, items: list[tuple[Path, list[str]]], val_every: int, skipped: int) -> DatasetSummary:
    if val_every < 2:
        raise DatasetError(f"--val-every {val_every} must be at least 2")
    if not items:
        raise DatasetError("no labelled image was found: nothing to write")
    prepare(out)
    images, labels = {"train": 0, "val": 0}, {"train": 0, "val": 0}
    for k, (image, lines) in enumerate(sorted(items)):
        split = "val" if k % val_every == val_every - 1 else "train"
        shutil.copy2(image, out / "images" / split / image.name)
        (out / "labels" / split / f"{image.stem}.txt").write_text("".join(f"{line}\n" for line in lines))
        images[split] += 1
        labels[split] += len(lines)
    (out / "data.yaml").write_text(data_yaml(out))
    return DatasetSummary(images, labels, out, skipped)


def from_open_images(csv_path: Path, images: Path, out: Path, label: str = OPEN_IMAGES_BOX,
                     val_every: int = 5) -> DatasetSummary:
    """A YOLO dataset of the `label` boxes of an Open Images annotation CSV (see the module docstring)."""
    if not csv_path.is_file():
        raise DatasetError(f"{csv_path} does not exist")
    if not images.is_dir():
        raise DatasetError(f"--images {images} is not a folder")
    boxes: dict[str, list[str]] = defaultdict(list)
    with csv_path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = [c for c in _OPEN_IMAGES_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise DatasetError(f"{csv_path} lacks the Open Images columns {', '.join(missing)}")
        for n, row in enumerate(reader, start=2):
            if row["LabelName"] != label:
                continue
            try:
                x0, x1, y0, y1 = (float(row[k]) for k in ("XMin", "XMax", "YMin", "YMax"))
            except ValueError:
                raise DatasetError(f"{csv_path}:{n}: XMin/XMax/YMin/YMax must be numbers") from None
            if not (0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0):
                raise DatasetError(f"{csv_path}:{n}: a box must lie in [0, 1] with XMin < XMax, YMin < YMax")
            boxes[row["ImageID"]].append(f"0 {(x0 + x1) / 2:.6f} {(y0 + y1) / 2:.6f} {x1 - x0:.6f} {y1 - y0:.6f}")
    items, skipped = [], 0
    for image_id, lines in boxes.items():
        image = images / f"{image_id}.jpg"
        if image.is_file():
            items.append((image, lines))
        else:
            skipped += 1
    return _write(out, items, val_every, skipped)


def labelme_obb_lines(path: Path) -> tuple[Path, list[str], int] | None:
    """(image, YOLO-OBB lines, polygons skipped) of one labelme file; None if it is not labelme's."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path} is not a readable JSON file: {e}") from None
    if not isinstance(data, dict) or "shapes" not in data or "imagePath" not in data:
        return None
    image = (path.parent / data["imagePath"]).resolve()
    w, h = data.get("imageWidth"), data.get("imageHeight")
    if not w or not h:
        read = cv2.imread(str(image))
        if read is None:
            raise DatasetError(f"{path}: its image {image} cannot be read and the file gives no size")
        h, w = read.shape[:2]
    lines, skipped = [], 0
    for shape in data["shapes"]:
        points = np.asarray(shape.get("points", []), np.float32).reshape(-1, 2)
        if shape.get("shape_type", "polygon") not in ("polygon", "rectangle") or len(points) < 2:
            skipped += 1
            continue
        if len(points) == 2:  # a labelme rectangle: two corners
            (x0, y0), (x1, y1) = points
            points = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float32)
        corners = cv2.boxPoints(cv2.minAreaRect(points)) / np.array([w, h], np.float32)
        lines.append("0 " + " ".join(f"{v:.6f}" for v in np.clip(corners, 0.0, 1.0).ravel()))
    return image, lines, skipped


def from_labelme(folder: Path, out: Path, val_every: int = 5) -> DatasetSummary:
    """A YOLO-OBB dataset of every labelme file below `folder` (see the module docstring)."""
    if not folder.is_dir():
        raise DatasetError(f"{folder} is not a folder")
    items, skipped = [], 0
    for path in sorted(folder.rglob("*.json")):
        found = labelme_obb_lines(path)
        if found is None:
            continue
        image, lines, n_skipped = found
        skipped += n_skipped
        if image.is_file():
            items.append((image, lines))
        else:
            skipped += 1
    return _write(out, items, val_every, skipped)
