"""The whole system on the simulated conveyor: processes, queues, decision, history, shutdown."""

import csv
import os
import signal
import subprocess
import sys
import time
from collections import Counter, defaultdict

import pytest

from parcelorient.cli import main
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.sim.truth import true_orientation
from parcelorient.sinks.csv import COLUMNS
from parcelorient.types import View


def read_rows(path):
    with open(path, newline="") as f:
        r = list(csv.reader(f))
    assert tuple(r[0]) == COLUMNS
    return r[1:]


def passed_parcels(scenario, frames):
    """Per parcel seen whole by the top camera: its true angle, symmetry and orientation type."""
    sim = ConveyorSim(scenario)
    seen = defaultdict(list)
    for i in range(frames):
        _, top = sim.render(View.TOP, i)
        _, side = sim.render(View.SIDE, i)
        sides = side.by_id()
        for p in top.parcels:
            if p.visible_fraction > 0.95:
                seen[p.parcel_id].append((p.rotate_angle_deg, p.angle_symmetry_deg,
                                          true_orientation(p, sides.get(p.parcel_id))))
    return {pid: (v[0][0], v[0][1], Counter(o for _, _, o in v).most_common(1)[0][0], len(v))
            for pid, v in seen.items() if len(v) >= 10}


def err(a, b, sym):
    d = abs(a - b) % sym
    return min(d, sym - d)


def test_end_to_end_run_agrees_with_the_simulator(tmp_path, capsys):
    history = tmp_path / "out.csv"
    assert main(["run", "--scenario", "lab/base", "--duration", "10", "--history", str(history), "--no-realtime",
                 "--quiet"]) == 0
    rows = read_rows(history)
    truth = passed_parcels(load_scenario("lab/base"), 300)
    assert len(truth) >= 3 and len(rows) >= 100
    for pid, (angle, sym, kind, frames) in truth.items():
        mine = [r for r in rows if r[1] and err(float(r[1]), angle, sym) < 2.0]
        assert len(mine) >= 0.8 * frames, \
            f"parcel {pid}: {len(mine)} rows near its angle {angle:.1f} of {frames} frames"
        kinds = Counter(r[4] for r in mine)
        assert kinds.most_common(1)[0][0] == kind.value, f"parcel {pid}: {kinds} but truth {kind.value}"
    with_angle = [r for r in rows if r[1]]
    good = [r for r in with_angle if any(err(float(r[1]), a, s) < 5.0 for a, s, _, _ in truth.values())]
    assert len(good) >= 0.9 * len(with_angle)
    assert "history rows written" in capsys.readouterr().err


def _start(history, *extra):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "parcelorient", "run", "--history", str(history), "--quiet", *extra],
                            stderr=subprocess.PIPE, text=True, env=env)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_cleanly_and_keeps_every_row(tmp_path, sig):
    history = tmp_path / "h.csv"
    proc = _start(history)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not history.exists() or len(history.read_text().splitlines()) < 20):
            time.sleep(0.3)
        assert history.exists() and len(history.read_text().splitlines()) >= 20
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and sig.name in stderr
    text = history.read_text()
    assert text.endswith("\n")
    rows = read_rows(history)
    assert len(rows) >= 19 and all(len(r) == len(COLUMNS) for r in rows)


def test_a_missing_camera_is_one_line_and_a_non_zero_exit(tmp_path, capsys):
    history = tmp_path / "h.csv"
    assert main(["run", "--source", "realsense", "--history", str(history)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("no RealSense camera" in err[0] or "realsense" in err[0])
    assert not history.exists()


def test_missing_recordings_are_named(tmp_path, capsys):
    assert main(["run", "--top", str(tmp_path / "nope.avi"), "--history", str(tmp_path / "h.csv")]) == 2
    assert "nope.avi does not exist" in capsys.readouterr().err
    (tmp_path / "top.avi").write_bytes(b"")
    assert main(["run", "--top", str(tmp_path / "top.avi"), "--history", str(tmp_path / "h.csv")]) == 2
    assert "--side PATH" in capsys.readouterr().err


def test_a_history_that_is_not_ours_is_kept_and_refused(tmp_path, capsys):
    history = tmp_path / "h.csv"
    history.write_text("a,b\n1,2\n")
    assert main(["run", "--duration", "1", "--history", str(history), "--quiet"]) == 2
    assert history.read_text() == "a,b\n1,2\n"
    assert "--history" in capsys.readouterr().err


def test_rows_append_across_runs(tmp_path):
    history = tmp_path / "h.csv"
    for _ in range(2):
        assert main(["run", "--scenario", "lab/parcels_2", "--duration", "3", "--history", str(history),
                     "--no-realtime", "--quiet"]) == 0
    text = history.read_text().splitlines()
    assert text.count(",".join(COLUMNS)) == 1 and len(text) > 20


@pytest.mark.parametrize("calibrated", [True, False])
def test_recordings_run_through_the_same_command(tmp_path, calibrated):
    """Image folders per camera (colour + 16-bit depth) written from the simulator play through `run`."""
    import cv2

    from conftest import sim_with

    sim = sim_with({"family": "vertical", "yaw_deg": 90.0, "x0_mm": -200.0})
    lines = []
    for view in View:
        folder = tmp_path / view.value
        (folder / "depth").mkdir(parents=True)
        for i in range(0, 12):
            frame, _ = sim.render(view, i)
            cv2.imwrite(str(folder / f"{i:04d}.png"), frame.color)
            cv2.imwrite(str(folder / "depth" / f"{i:04d}.png"), frame.depth_mm)
        cam = sim.cameras[view]
        k = cam.intrinsics
        target = cam.centre_mm + cam.forward * 1000.0
        lines += [f"[cameras.{view.value}]", f"eye_mm = {cam.centre_mm.tolist()}", f"target_mm = {target.tolist()}",
                  f"intrinsics = {[k.width, k.height, k.fx, k.fy, k.cx, k.cy]}"]
    config = tmp_path / "c.toml"
    config.write_text("\n".join(lines) if calibrated else "")
    history = tmp_path / "h.csv"
    assert main(["run", "--config", str(config), "--top", str(tmp_path / "top"), "--side", str(tmp_path / "side"),
                 "--history", str(history), "--quiet"]) == 0
    rows = read_rows(history)
    assert rows and all(r[0] == "1" and r[7] == "1" for r in rows)
    # calibrated: the depth path, as on the simulator, every frame. Uncalibrated: the belt colour
    # model stands in, and the angle is taken against the image's u axis (belt_axis_deg = 0), which
    # is the belt's running direction in the simulator's top camera: the same answer, nearly always
    assert len(rows) >= (12 if calibrated else 10)
    assert all(abs(float(r[1]) - 90.0) < (2.0 if calibrated else 3.0) and r[4] == "Vertical-Right" for r in rows)
