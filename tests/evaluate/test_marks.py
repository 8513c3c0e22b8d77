"""`evaluate --marks`: crops of real printed marks, cut from photos kept outside the repository,
each read in four turns. The crops of ../shared/realdata-dev are our labels; where the photos are
absent that check skips."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from parcelorient.cli import main
from parcelorient.evaluate.marks import read_mark_crops, turned, cut
from parcelorient.iso780 import draw_mark
from parcelorient.types import ArrowDirection

REAL_CROPS = Path(__file__).resolve().parents[1] / "data" / "real-marks" / "cartons-side.json"
REALDATA = Path(__file__).resolve().parents[3] / "shared" / "realdata-dev" / "cartons-side"


def test_an_arrow_turned_clockwise_points_the_next_way_round():
    up, right, down, left = ArrowDirection.UP, ArrowDirection.RIGHT, ArrowDirection.DOWN, ArrowDirection.LEFT
    assert [turned(up, q) for q in range(4)] == [up, right, down, left]
    assert turned(left, 1) is up and turned(right, 3) is up and turned(ArrowDirection.NONE, 1) is ArrowDirection.NONE


def test_crops_are_cut_in_four_turns_with_the_truth_turned_along(tmp_path):
    photo = np.full((300, 400, 3), (120, 165, 200), np.uint8)
    draw_mark(photo, (100.0, 150.0), 80.0, 90.0)  # arrows to the photo's top
    cv2.imwrite(str(tmp_path / "p.png"), photo)
    crops = {"crops": [{"image": "p.png", "crop": [40, 90, 160, 210], "mark": "up"}]}
    (tmp_path / "c.json").write_text(json.dumps(crops))
    samples = cut(read_mark_crops(tmp_path / "c.json", tmp_path))
    assert [t for _, t in samples] == [ArrowDirection.UP, ArrowDirection.RIGHT, ArrowDirection.DOWN,
                                       ArrowDirection.LEFT]
    first, turned_once = samples[0][0], samples[1][0]
    assert first.shape == (120, 120, 3) and np.array_equal(turned_once, cv2.rotate(first, cv2.ROTATE_90_CLOCKWISE))


def test_drawn_marks_and_blank_board_are_judged(tmp_path):
    photo = np.full((300, 600, 3), (120, 165, 200), np.uint8)
    draw_mark(photo, (150.0, 150.0), 90.0, 90.0)
    cv2.imwrite(str(tmp_path / "p.png"), photo)
    crops = {"crops": [{"image": "p.png", "crop": [60, 60, 240, 240], "mark": "up"},
                       {"image": "p.png", "crop": [360, 60, 540, 240], "mark": "none"}]}
    (tmp_path / "c.json").write_text(json.dumps(crops))
    out = tmp_path / "e.json"
    assert main(["evaluate", "--marks", str(tmp_path / "c.json"), "--method", "default", "--json", str(out)]) == 0
    f = json.loads(out.read_text())["marks"]["per_method"]["default"]
    assert f["marks"]["n"] == 4 and f["panels"]["n"] == 4
    assert f["direction_right"] == 1.0 and f["false_marks"] == 0.0


@pytest.mark.parametrize("content, says", [
    ("{", "is not a crops file"),
    (json.dumps({"crops": [{"image": "p.png", "crop": [5, 5, 1, 1], "mark": "up"}]}), "x1 > x0"),
    (json.dumps({"crops": [{"image": "p.png", "crop": [0, 0, 9, 9], "mark": "sideways"}]}), "is not a crops file"),
    (json.dumps({"crops": []}), "lists no crops"),
    (json.dumps({"crops": [{"image": "gone.png", "crop": [0, 0, 9, 9], "mark": "up"}]}), "cannot read the photo"),
])
def test_a_bad_crops_file_is_refused_with_what_to_do(tmp_path, capsys, content, says):
    (tmp_path / "c.json").write_text(content)
    assert main(["evaluate", "--marks", str(tmp_path / "c.json"), "--method", "default"]) == 2
    assert says in capsys.readouterr().err


def test_our_labels_of_the_real_marks_are_well_formed():
    rows = json.loads(REAL_CROPS.read_text())["crops"]
    marks = [r for r in rows if r["mark"] != "none"]
    assert len(marks) == 16 and len(rows) - len(marks) == 19
    for r in marks:  # the crop holds its mark with a mark's width of board around it where the photo allows
        (x0, y0, x1, y1), (m0, n0, m1, n1) = r["crop"], r["mark_box"]
        assert x0 <= m0 < m1 <= x1 and y0 <= n0 < n1 <= y1


@pytest.mark.skipif(not REALDATA.is_dir(), reason="needs ../shared/realdata-dev beside the clone")
def test_the_real_crops_are_read_by_both_methods(tmp_path):
    out = tmp_path / "e.json"
    assert main(["evaluate", "--marks", str(REAL_CROPS), "--dataset", str(REALDATA), "--json", str(out)]) == 0
    result = json.loads(out.read_text())["marks"]
    assert result["crops"] == 35
    for figures in result["per_method"].values():
        assert figures["marks"]["n"] == 64 and figures["panels"]["n"] == 76
        k = figures["marks"]
        assert k["right"] + k["missed"] + k["wrong"] == 64


@pytest.mark.skipif(not REALDATA.is_dir(), reason="needs ../shared/realdata-dev beside the clone")
def test_the_default_reader_reads_the_real_marks_and_few_false_ones(tmp_path):
    """Our hand labels are the truth; the floors sit a few crops under what the shipped model,
    the default reader, reads (59 of 64, none of 76 false: docs/MODEL.md), so that a model that
    reads real print worse fails here."""
    out = tmp_path / "e.json"
    assert main(["evaluate", "--marks", str(REAL_CROPS), "--dataset", str(REALDATA), "--method", "default",
                 "--json", str(out)]) == 0
    figures = json.loads(out.read_text())["marks"]["per_method"]["default"]
    assert figures["direction_right"] >= 0.875 and figures["false_marks"] <= 0.04
