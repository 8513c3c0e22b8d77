"""Open Images and labelme labels to YOLO datasets, against hand-computed geometry."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from parcelorient.cli import main
from parcelorient.datasets import DatasetError
from parcelorient.datasets.convert import from_labelme, from_open_images

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata-dev" / "cartons-side"
HEADER = ("ImageID,Source,LabelName,Confidence,XMin,XMax,YMin,YMax,IsOccluded,IsTruncated,IsGroupOf,IsDepiction,"
          "IsInside\n")


def image(path: Path, w: int = 200, h: int = 100) -> Path:
    cv2.imwrite(str(path), np.full((h, w, 3), 128, np.uint8))
    return path


def read_lines(out: Path, stem: str) -> list[list[float]]:
    (label,) = out.glob(f"labels/*/{stem}.txt")
    return [[float(v) for v in line.split()] for line in label.read_text().splitlines()]


def test_open_images_boxes_become_yolo_boxes(tmp_path):
    images = tmp_path / "images"
    images.mkdir()
    image(images / "a.jpg")
    csv_path = tmp_path / "boxes.csv"
    csv_path.write_text(HEADER + "a,xclick,/m/025dyy,1,0.1,0.5,0.2,0.6,0,0,0,0,0\n"
                                 "a,xclick,/m/01g317,1,0.0,1.0,0.0,1.0,0,0,0,0,0\n"  # a person: not a box
                                 "a,xclick,/m/025dyy,1,0.6,0.9,0.0,0.4,0,0,0,0,0\n"
                                 "b,xclick,/m/025dyy,1,0.1,0.2,0.1,0.2,0,0,0,0,0\n")  # b.jpg is missing
    summary = from_open_images(csv_path, images, tmp_path / "out", val_every=5)
    assert summary.skipped == 1 and summary.images == {"train": 1, "val": 0}
    np.testing.assert_allclose(read_lines(tmp_path / "out", "a"), [[0, 0.3, 0.4, 0.4, 0.4], [0, 0.75, 0.2, 0.3, 0.4]])
    assert (tmp_path / "out" / "images" / "train" / "a.jpg").is_file() and (images / "a.jpg").is_file()  # copied


@pytest.mark.parametrize("row,words", [("a,x,/m/025dyy,1,0.5,0.1,0.2,0.6,0,0,0,0,0\n", "XMin < XMax"),
                                       ("a,x,/m/025dyy,1,zero,0.5,0.2,0.6,0,0,0,0,0\n", "must be numbers")])
def test_bad_open_images_rows_are_refused_with_their_line(tmp_path, row, words):
    (tmp_path / "images").mkdir()
    csv_path = tmp_path / "boxes.csv"
    csv_path.write_text(HEADER + row)
    with pytest.raises(DatasetError, match=f"boxes.csv:2: .*{words}"):
        from_open_images(csv_path, tmp_path / "images", tmp_path / "out")
    csv_path.write_text("ImageID,XMin\n")
    with pytest.raises(DatasetError, match="lacks the Open Images columns"):
        from_open_images(csv_path, tmp_path / "images", tmp_path / "out")


def test_labelme_polygons_become_oriented_boxes(tmp_path):
    image(tmp_path / "photo.jpg", 200, 100)
    diamond = [[100, 10], [140, 50], [100, 90], [60, 50]]  # a square turned 45 degrees: its own rectangle
    (tmp_path / "photo.json").write_text(json.dumps({
        "imagePath": "photo.jpg", "imageWidth": 200, "imageHeight": 100,
        "shapes": [{"label": "carton", "points": diamond, "shape_type": "polygon"},
                   {"label": "carton", "points": [[10, 10], [50, 30]], "shape_type": "rectangle"},
                   {"label": "mark", "points": [[5, 5]], "shape_type": "point"}]}))
    (tmp_path / "other.json").write_text(json.dumps({"not": "labelme"}))
    summary = from_labelme(tmp_path, tmp_path / "out")
    assert summary.skipped == 1 and summary.labels["train"] == 2
    first, second = read_lines(tmp_path / "out", "photo")
    corners = np.array(first[1:]).reshape(4, 2) * (200, 100)
    assert sorted(map(tuple, np.round(corners))) == sorted(map(tuple, np.array(diamond, float)))
    corners = np.array(second[1:]).reshape(4, 2) * (200, 100)
    assert sorted(map(tuple, np.round(corners))) == [(10, 10), (10, 30), (50, 10), (50, 30)]


def test_converting_into_a_used_folder_is_refused(tmp_path, capsys):
    image(tmp_path / "photo.jpg")
    (tmp_path / "photo.json").write_text(json.dumps({"imagePath": "photo.jpg", "shapes": [
        {"label": "carton", "points": [[10, 10], [50, 10], [50, 30], [10, 30]]}]}))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    assert main(["dataset", "from-labelme", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert (tmp_path / "out" / "keep.txt").read_text() == "mine"
    assert "is not empty" in capsys.readouterr().err


@pytest.mark.skipif(not REALDATA.is_dir(), reason="needs ../shared/realdata-dev beside the clone")
def test_the_real_cartons_convert_every_face(tmp_path):
    summary = from_labelme(REALDATA, tmp_path / "out")
    # the faces `evaluate --dataset` reads
    assert sum(summary.images.values()) == 25 and sum(summary.labels.values()) == 133
