"""`parcelorient evaluate` end to end: a tiny suite, labelled images written from the simulator, bad input."""

import json

import cv2
import numpy as np
import pytest

from conftest import sim_with
from parcelorient.cli import main
from parcelorient.evaluate.dataset import polygon_angle_deg
from parcelorient.evaluate.frames import frame_indices
from parcelorient.sim.suites import Suite, suite_scenarios
from parcelorient.sim.scenario import load_scenario
from parcelorient.types import View

TINY = """base = "{base}"
name = "mine/one_parcel"
bucket = "parcels=1"
seed = 7
"""


@pytest.fixture
def tiny_scenario(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.format(base=str(suite_scenarios(Suite.LAB)[0].parent / "base.toml")))
    return path


def test_a_tiny_suite_runs_end_to_end_with_json_and_report(tmp_path, tiny_scenario, capsys):
    out = tmp_path / "e.json"
    report = tmp_path / "report"
    assert main(["evaluate", "--scenario", str(tiny_scenario), "--workers", "1", "--groups", "2",
                 "--json", str(out), "--report", str(report)]) == 0
    result = json.loads(out.read_text())
    assert set(result["per_method"]) == {"default", "thesis"}
    for f in result["per_method"].values():
        assert set(f["per_bucket"]) == {"parcels=1"} and set(f["per_suite"]) == {"mine"}
        for key in ("precision", "recall"):
            assert 0.0 <= f["detection"][key] <= 1.0
        for key in ("within_5deg", "mae_deg", "std_deg", "mape"):
            assert key in f["angle"]
        for key in ("accuracy", "position_confusion", "direction_confusion"):
            assert key in f["arrow"]
        assert f["good"] + f["medium"] + f["bad"] == pytest.approx(1.0, abs=1e-3)
        assert f["parcels"] > 0
        # every judged parcel is in the arrow confusion matrix once (none was missed here)
        assert sum(map(sum, f["arrow"]["position_confusion"]["counts"])) == f["parcels"]
    # one clean parcel at a time: the default method gets every stage right, as the truth says
    d = result["per_method"]["default"]
    assert d["detection"]["recall"] == 1.0 and d["detection"]["precision"] == 1.0
    assert d["angle"]["within_5deg"] == 1.0
    assert result["run"]["passages"] == 2 and result["run"]["buckets"] == ["parcels=1"]
    assert result["run"]["judged_frames"] > 0
    # both methods are tracked as in a run: the thesis's detections are joined across cameras too
    assert d["association"]["accuracy"] == 1.0 and result["per_method"]["thesis"]["association"]["accuracy"] == 1.0
    # per parcel: two parcels passing one at a time, each one record, both cameras joined on it
    p = result["per_parcel"]["default"]
    assert p["parcels"] == 2 and p["missed"] == 0 and p["duplicated"] == 0 and p["spurious"] == 0
    assert p["association_accuracy"] == 1.0 and p["id_switches"] == 0
    assert set(p["per_bucket"]) == {"parcels=1"} and set(p["per_suite"]) == {"mine"}
    text = (report / "report.md").read_text()
    assert "parcels=1" in text and "Table 7.1" in text
    pngs = sorted(p.name for p in report.glob("*.png"))
    assert "accuracy.png" in pngs and "mine_confusion.png" in pngs and "parcels_default.png" in pngs
    assert set(result["per_parcel"]) == {"default", "thesis"} and result["per_parcel"]["thesis"]["parcels"] == 2
    assert "## Per parcel" in text and "| **mine** | 2 | 0 | 0 | 0 | 0 | 100.0 |" in text
    assert all(cv2.imread(str(report / p)) is not None for p in pngs)
    assert "parcel detection" in capsys.readouterr().out


def test_frames_are_sampled_by_belt_travel():
    slow, high = load_scenario("field/speed_slow"), load_scenario("field/speed_high")
    assert frame_indices(slow, 3) == [0, 25, 50]   # 300 mm/s at 30 fps: 10 mm a frame
    assert frame_indices(high, 3) == [0, 4, 8]     # 2000 mm/s: 66.7 mm a frame
    assert frame_indices(slow, 3, step_mm=0) == [0, 1, 2]  # every frame
    assert frame_indices(high, 3, step_mm=200) == [0, 3, 6]


def test_suites_hold_the_thesis_tables():
    lab = {load_scenario(p).bucket for p in suite_scenarios(Suite.LAB)}
    field = {load_scenario(p).bucket for p in suite_scenarios(Suite.FIELD)}
    tracking = {load_scenario(p).bucket for p in suite_scenarios(Suite.TRACKING)}
    assert {"in_view=1", "in_view=5", "in_view=10", "attached, in_view=10", "speed=2.5 m/s, in_view=10"} == tracking
    assert all(load_scenario(p).belt.speed_mm_s >= 2000.0 for p in suite_scenarios(Suite.TRACKING))
    assert suite_scenarios(Suite.THESIS) == suite_scenarios(Suite.LAB) + suite_scenarios(Suite.FIELD)
    assert suite_scenarios(Suite.ALL) == suite_scenarios(Suite.THESIS) + suite_scenarios(Suite.TRACKING)
    assert {"parcels=1", "parcels=2", "parcels=3", "noise=clean", "noise=medium", "noise=hard", "colour=own",
            "colour=different", "distance=below_50cm", "distance=above_50cm", "size=small", "size=medium",
            "size=large", "light=bright", "light=normal"} == lab
    assert {"orientation=vertical", "orientation=horizontal", "orientation=z_horizontal", "spacing=attached",
            "spacing=short", "spacing=medium", "spacing=long", "size=small", "size=medium", "size=large",
            "speed=slow", "speed=normal", "speed=high"} == field


@pytest.mark.parametrize("args,message", [
    (["--groups", "0"], "--groups"),
    (["--step-mm", "-5"], "--step-mm"),
    (["--scenario", "no/such/scenario.toml"], "not found"),
    (["--dataset", "/no/such/folder"], "not a folder"),
    (["--workers", "0", "--suite", "lab"], "--workers"),
])
def test_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert main(["evaluate", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def _write_dataset(folder, layout: str):
    """Top-camera frames of the simulator as a labelled dataset: the top faces' true outlines."""
    # without depth the colour-only path runs: parcels it can tell from the grey belt (kraft, blue)
    sim = sim_with({"family": "vertical", "yaw_deg": 30.0, "x0_mm": -300.0},
                   {"family": "z-horizontal", "yaw_deg": 100.0, "x0_mm": 300.0, "y_mm": 60.0, "colour": "blue"})
    (folder / "images").mkdir(parents=True)
    (folder / "labels").mkdir()
    truths = []
    for i in range(3):
        frame, truth = sim.render(View.TOP, i)
        name = f"f{i}"
        cv2.imwrite(str(folder / "images" / f"{name}.png"), frame.color)
        h, w = frame.color.shape[:2]
        polygons = [np.array(p.top_face_uv) for p in truth.parcels]
        truths.append(truth)
        if layout == "yolo":
            lines = ["0 " + " ".join(f"{u / w:.6f} {v / h:.6f}" for u, v in p) for p in polygons]
            (folder / "labels" / f"{name}.txt").write_text("\n".join(lines) + "\n")
        else:
            shapes = [{"label": "parcel", "points": p.tolist(), "shape_type": "polygon"} for p in polygons]
            (folder / "labels" / f"{name}.json").write_text(json.dumps(
                {"imagePath": f"../images/{name}.png", "shapes": shapes, "imageWidth": w, "imageHeight": h}))
    return truths


@pytest.mark.parametrize("layout", ["yolo", "labelme"])
def test_a_labelled_dataset_is_read_and_judged(tmp_path, layout, capsys):
    truths = _write_dataset(tmp_path / "ds", layout)
    (tmp_path / "ds" / "results.json").write_text('{"not": "labelme"}')  # other JSON beside it is left alone
    out = tmp_path / "d.json"
    assert main(["evaluate", "--dataset", str(tmp_path / "ds"), "--method", "default", "--json", str(out)]) == 0
    d = json.loads(out.read_text())["dataset"]
    assert d["images"] == 3 and d["crops"] == 0
    f = d["per_method"]["default"]
    assert f["detection"]["tp"] + f["detection"]["fn"] == sum(len(t.parcels) for t in truths)
    assert f["detection"]["recall"] >= 0.8
    assert f["angle"]["within_5deg"] >= 0.8


def test_polygon_angle_follows_the_uncalibrated_convention():
    # a long edge along +u reads 0; turned counter-clockwise on screen (image-up positive) it reads 30
    flat = np.array([[0, 0], [200, 0], [200, 50], [0, 50]], float)
    assert polygon_angle_deg(flat) == pytest.approx(0.0, abs=1e-3) or polygon_angle_deg(flat) == pytest.approx(180.0)
    a = np.radians(30)
    rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])  # v points down: up-positive rotation
    assert polygon_angle_deg(flat @ rot.T + 300) == pytest.approx(30.0, abs=0.01)


def test_arrow_crops_are_judged_by_direction(tmp_path):
    sim = sim_with({"family": "vertical", "yaw_deg": 0.0, "size_class": "large"})
    frame, truth = sim.render(View.TOP, 0)
    (p,) = truth.parcels
    x0, y0, x1, y1 = p.box_xyxy
    folder = tmp_path / "crops"
    folder.mkdir()
    cv2.imwrite(str(folder / "marked.png"), frame.color[y0:y1, x0:x1])
    cv2.imwrite(str(folder / "blank.png"), np.full((200, 300, 3), (90, 140, 190), np.uint8))
    (folder / "arrows.csv").write_text(f"file,arrow_direction\nmarked.png,{p.arrow_direction.value.lower()}\n"
                                       "blank.png,none\n")
    out = tmp_path / "a.json"
    assert main(["evaluate", "--dataset", str(folder), "--method", "default", "--json", str(out)]) == 0
    r = json.loads(out.read_text())["dataset"]["per_method"]["default"]["arrow"]
    assert r["n"] == 2 and r["accuracy"] == 1.0


def test_a_broken_labelme_file_is_refused(tmp_path, capsys):
    (tmp_path / "a.json").write_text('{"shapes": [], "imagePath": 3}')
    assert main(["evaluate", "--dataset", str(tmp_path)]) == 2
    assert "a.json is not a labelme file" in capsys.readouterr().err


def test_a_broken_arrows_csv_is_refused(tmp_path, capsys):
    (tmp_path / "arrows.csv").write_text("file,arrow_direction\nx.png,sideways\n")
    assert main(["evaluate", "--dataset", str(tmp_path)]) == 2
    assert "arrows.csv:2" in capsys.readouterr().err


def test_output_paths_are_checked_before_any_work(tmp_path, tiny_scenario, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["evaluate", "--scenario", str(tiny_scenario), "--groups", "1", "--json", str(blocker / "e.json")]) == 2
    assert "--json" in capsys.readouterr().err
    nested = tmp_path / "new" / "folder" / "e.json"  # a folder that does not exist yet is made
    assert main(["evaluate", "--scenario", str(tiny_scenario), "--groups", "1", "--workers", "1",
                 "--method", "default", "--json", str(nested)]) == 0
    assert json.loads(nested.read_text())["per_method"]["default"]["detection"]["tp"] >= 0


def test_a_bad_dataset_is_refused_before_the_simulator_runs(tmp_path, tiny_scenario, capsys, monkeypatch):
    import parcelorient.evaluate.run as command

    monkeypatch.setattr(command, "run_scenarios", lambda *a, **k: pytest.fail("ran before checking --dataset"))
    assert main(["evaluate", "--scenario", str(tiny_scenario), "--dataset", str(tmp_path / "missing")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_report_without_matplotlib_is_refused_before_any_work(tmp_path, tiny_scenario, capsys, monkeypatch):
    import builtins

    import parcelorient.evaluate.run as command

    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    monkeypatch.setattr(command, "run_scenarios", lambda *a, **k: pytest.fail("ran before checking --report"))
    assert main(["evaluate", "--scenario", str(tiny_scenario), "--report", str(tmp_path / "r")]) == 2
    assert "parcelorient[eval]" in capsys.readouterr().err
