"""See what it saw: a run's annotated frames (`run --annotate DIR`) and a snapshot of any source."""

from __future__ import annotations

import json

import cv2
import numpy as np

from conftest import sim_with
from parcelorient.cli import main
from parcelorient.types import View


def test_a_run_writes_every_nth_frame_of_each_camera_annotated(tmp_path, capsys):
    out = tmp_path / "seen"
    assert main(["run", "--scenario", "lab/parcels_2", "--duration", "2", "--no-realtime", "--quiet", "--no-dashboard",
                 "--history", str(tmp_path / "h.csv"), "--parcels", str(tmp_path / "p.csv"),
                 "--annotate", str(out), "--annotate-every", "20"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"{v}_{i:06d}.jpg" for v in ("side", "top") for i in (0, 20, 40)]  # 60 frames per camera
    picture = cv2.imread(str(out / "top_000040.jpg"))
    assert picture is not None and picture.shape == (720, 1280, 3)


def test_an_unwritable_annotate_folder_is_refused_before_the_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["run", "--duration", "1", "--quiet", "--no-dashboard", "--history", str(tmp_path / "h.csv"),
                 "--annotate", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "--annotate" in err and "Traceback" not in err and not (tmp_path / "h.csv").exists()


def test_a_snapshot_of_a_recording_shows_the_parcel_outlined(tmp_path, capsys):
    """A top-camera recording (colour only: no calibration needed to look at it)."""
    sim = sim_with({"family": "z-horizontal", "yaw_deg": 30.0, "x0_mm": -100.0})
    folder = tmp_path / "top"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"{i:04d}.png"), sim.render(View.TOP, i)[0].color)
    out = tmp_path / "snap"
    assert main(["snapshot", "--top", str(folder), "--only", "top", "--frame", "2", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["top.png", "top_annotated.png", "top_observations.json"]
    obs = json.loads((out / "top_observations.json").read_text())
    assert obs["view"] == "top" and obs["frame_index"] == 2 and len(obs["parcels"]) == 1
    raw, drawn = (cv2.imread(str(out / n)) for n in ("top.png", "top_annotated.png"))
    x0, y0, x1, y1 = obs["parcels"][0]["box_xyxy"]
    assert np.any(raw[y0:y1, x0] != drawn[y0:y1, x0])  # the box is drawn on its left edge
    assert main(["snapshot", "--top", str(folder), "--only", "top", "--frame", "9", "--out", str(out)]) == 2
    assert "ended before frame 9" in capsys.readouterr().err
