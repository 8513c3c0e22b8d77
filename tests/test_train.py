"""`parcelorient train`: a smoke run of a few steps on a tiny exported dataset, offline, to an ONNX
file the YOLO detector reads. Runs in its own process: importing Ultralytics changes process-wide
thread settings."""

import subprocess
import sys

import pytest

from conftest import quiet_scenario
from parcelorient.cli import main
from parcelorient.datasets.export import export
from parcelorient.detect.yolo import Layout, YoloDetector

pytest.importorskip("ultralytics", reason="needs the train extra: make test-train runs this test in .venv-train")


def test_a_smoke_run_trains_offline_and_exports_onnx(tmp_path):
    data = tmp_path / "data"
    export([quiet_scenario()], 4, data, "yolo-obb", val_fraction=0.25)
    out = tmp_path / "run"
    env = {"HOME": str(tmp_path), "PATH": "/usr/bin:/bin", "no_proxy": "*",
           # any network access would fail fast rather than hang: nothing may be fetched
           "http_proxy": "http://127.0.0.1:9", "https_proxy": "http://127.0.0.1:9"}
    done = subprocess.run([sys.executable, "-m", "parcelorient", "train", "--data", str(data), "--out", str(out),
                           "--epochs", "1", "--imgsz", "96", "--batch", "2", "--max-steps", "2"],
                          capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    onnx_path = out / "run" / "weights" / "best.onnx"
    assert onnx_path.is_file() and f"onnx {onnx_path}" in done.stdout
    detector = YoloDetector(onnx_path)
    assert detector.layout is Layout.OBB and detector.names == {0: "box"} and detector.input_wh == (96, 96)
    settings = (out / "settings" / "Ultralytics" / "settings.json").read_text()
    assert '"sync": false' in settings


def test_training_refuses_a_folder_without_data_yaml(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path)]) == 2
    assert "dataset export" in capsys.readouterr().err


def test_the_mark_reader_trains_offline_and_its_onnx_file_reads_faces(tmp_path):
    """`train-marks` draws its printed windows, trains in rounds with the hard negatives found
    between them and exports a model that MarkNet runs (with a few steps it has learnt nothing:
    only the plumbing is checked here; what a trained one reads: docs/MODEL.md)."""
    import json

    import numpy as np

    from parcelorient.marks.reader import MarkNet
    from parcelorient.marks.train import THRESHOLDS
    from parcelorient.types import Detection, Frame, View

    out = tmp_path / "marks"
    done = subprocess.run([sys.executable, "-m", "parcelorient", "train-marks", "--out", str(out), "--faces", "40",
                           "--val-faces", "6", "--rounds", "2", "--steps", "10", "--batch", "16", "--width", "8"],
                          capture_output=True, text=True, env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"},
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    first, last = json.loads((out / "history.json").read_text())
    assert first["round"] == 1 and first["hard_negatives"] == 0 and first["hard_negatives_found"] >= 0
    assert last["round"] == 2 and last["hard_negatives"] == first["hard_negatives_found"]
    assert last["faces_marked"] + last["faces_unmarked"] <= 6
    reader = MarkNet(out / "marks.onnx")
    assert last["threshold"] in THRESHOLDS and reader.threshold == last["threshold"]  # chosen, and in the file
    face = np.full((150, 230, 3), (120, 165, 200), np.uint8)
    answer = reader.find(Frame(View.SIDE, 0, 0.0, face),
                         Detection((0, 0, 230, 150), np.array([[0, 0], [230, 0], [230, 150], [0, 150]], float), 0.9))
    assert len(answer) == 4 and 0.0 <= answer[1] <= 1.0


def test_the_mark_reader_trains_on_from_an_earlier_runs_weights_and_refuses_other_ones(tmp_path):
    """`train-marks --init` starts from an earlier run's marks.pt: its first round already has
    the hard negatives that network finds, and it says where it started from; weights of another
    width, or no file, are a clear error and no traceback."""
    import json

    def train(out, *extra):
        return subprocess.run([sys.executable, "-m", "parcelorient", "train-marks", "--out", str(tmp_path / out),
                               "--faces", "40", "--val-faces", "4", "--rounds", "1", "--steps", "6", "--batch", "8",
                               *extra], capture_output=True, text=True,
                              env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"}, timeout=600)

    first = train("a", "--width", "8")
    assert first.returncode == 0, first.stderr[-2000:]
    weights = tmp_path / "a" / "marks.pt"
    again = train("b", "--width", "8", "--init", str(weights))
    assert again.returncode == 0, again.stderr[-2000:]
    (round1,) = json.loads((tmp_path / "b" / "history.json").read_text())
    assert round1["init"] == str(weights) and round1["hard_negatives"] >= 0
    for extra in (("--width", "16", "--init", str(weights)), ("--init", str(tmp_path / "none.pt"))):
        refused = train("c", *extra)
        assert refused.returncode != 0 and "--init" in refused.stderr and "Traceback" not in refused.stderr


@pytest.mark.parametrize("kind", ["plain", "separable", "light"])
def test_every_mark_network_reads_one_window_per_stride_inside_the_picture(kind):
    """Each network answers once for a 48 px window, and over a picture the reader keeps one
    answer per 8 px for the windows wholly inside it: (H // 8 - 5) x (W // 8 - 5)."""
    import numpy as np
    import torch

    from parcelorient.marks.reader import _classes
    from parcelorient.marks.train import _runner, build_network

    net = build_network(8, kind).eval()
    run = _runner(torch, net)
    assert run(np.zeros((1, 3, 48, 48), np.float32)).shape == (1, 5, 1, 1)
    for h, w in [(55, 120), (97, 63), (48, 200)]:
        assert _classes(run, np.zeros((h, w, 3), np.float32)).shape == (5, h // 8 - 5, w // 8 - 5)


def test_an_unknown_mark_network_is_refused():
    from parcelorient.marks.train import build_network
    from parcelorient.train import TrainingError

    with pytest.raises(TrainingError, match="separable"):
        build_network(8, "wide")
