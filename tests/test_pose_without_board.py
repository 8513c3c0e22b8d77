"""Camera poses without a printed board: the belt plane fitted in depth (against the simulator's
own cameras, with parcels standing on the belt), a 4 x 4 matrix imported, and poses written at
full precision."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from parcelorient.belt_plane import PlaneError, band_region, fit_belt_plane, pose_from_plane, region_points
from parcelorient.calibrate import pose_error
from parcelorient.cli import main
from parcelorient.config import Config, load_config
from parcelorient.pose_matrix import AxesConvention, PoseError, Units, camera_pose, read_pose_matrix
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.sources.poses import pose_of
from parcelorient.types import View


def _plane_pose(scenario: str, view: View, index: int, region=None, camera_xy=(0.0, 0.0)):
    sim = ConveyorSim(load_scenario(scenario))
    frame, truth = sim.render(view, index)
    camera = sim.cameras[view]
    k = camera.intrinsics
    plane = fit_belt_plane(region_points(frame.depth_mm, k, band_region(k, 0.0) if region is None else region))
    return pose_from_plane(plane, k, 0.0, camera_xy), camera, truth


@pytest.mark.parametrize("scenario, index", [
    ("default", 0),  # an empty belt
    ("default", 40),  # a large parcel covering half the belt under the camera: its top is not the belt
    ("tracking/parcels_10", 40),  # seven parcels in view
])
def test_the_top_cameras_pose_from_the_belt_plane(scenario, index):
    found, camera, truth = _plane_pose(scenario, View.TOP, index)
    assert index == 0 or truth.parcels  # the test of robustness has parcels on the belt
    centre_mm, angle_deg = pose_error(found, camera)
    assert centre_mm < 3.0 and angle_deg < 0.3


def test_another_rig_needs_no_other_setting():
    """A 640 x 480 camera 1.7 m above the belt (a held-out scenario's rig)."""
    found, camera, _ = _plane_pose("untuned/rig_high_wide.toml", View.TOP, 30)
    centre_mm, angle_deg = pose_error(found, camera)
    assert centre_mm < 3.0 and angle_deg < 0.3


def test_the_side_camera_with_its_belt_area_and_its_place():
    """The side camera sees walls and parcels' sides too: its region of interest is the belt, and
    where it stands across the belt must be given."""
    sim = ConveyorSim(load_scenario("default"), parcels=[])
    camera = sim.cameras[View.SIDE]
    corners = np.array([[-500.0, -300.0, 0.0], [500.0, -300.0, 0.0], [500.0, 300.0, 0.0], [-500.0, 300.0, 0.0]])
    region, _ = camera.project(corners)
    found, camera, _ = _plane_pose("default", View.SIDE, 0, region, (0.0, float(camera.centre_mm[1])))
    centre_mm, angle_deg = pose_error(found, camera)
    assert centre_mm < 10.0 and angle_deg < 0.5


def test_no_plane_is_a_clear_error():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1000, 1000, (2000, 3)) + [0, 0, 2000]
    with pytest.raises(PlaneError, match="region of interest"):
        fit_belt_plane(points)
    with pytest.raises(PlaneError, match="depth points"):
        fit_belt_plane(points[:10])


def test_calibrate_plane_writes_a_pose_that_loads_at_full_precision(tmp_path, capsys):
    config = tmp_path / "line.toml"
    assert main(["calibrate", "--camera", "top", "--plane", "--config", str(config), "--write"]) == 0
    out = capsys.readouterr().out
    assert "the belt plane through" in out and "against the simulator's own calibration" in out
    rotation, centre = pose_of(load_config(config), View.TOP)
    truth = ConveyorSim(load_scenario("default"), parcels=[]).cameras[View.TOP]
    assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)  # stored unrounded
    assert np.linalg.norm(centre - truth.centre_mm) < 3.0


def test_calibrate_plane_from_a_depth_file_stores_its_intrinsics(tmp_path, capsys):
    sim = ConveyorSim(load_scenario("default"), parcels=[])
    frame, _ = sim.render(View.TOP, 0)
    depth = tmp_path / "depth.png"
    cv2.imwrite(str(depth), frame.depth_mm)
    k = sim.cameras[View.TOP].intrinsics
    config = tmp_path / "line.toml"
    assert main(["calibrate", "--camera", "top", "--plane", "--depth", str(depth), "--intrinsics",
                 *map(str, k.values), "--config", str(config), "--write"]) == 0
    assert load_config(config).cameras[View.TOP].intrinsics == tuple(float(v) for v in k.values)
    assert main(["calibrate", "--camera", "top", "--plane", "--depth", str(tmp_path / "none.png"),
                 "--intrinsics", *map(str, k.values)]) == 2
    assert "16-bit depth PNG" in capsys.readouterr().err


def _camera_to_world(camera, metres: bool = True) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = camera.rotation.T
    m[:3, 3] = camera.centre_mm / (1000.0 if metres else 1.0)
    return m


def test_a_pose_matrix_imports_as_the_camera_it_describes(tmp_path):
    truth = ConveyorSim(load_scenario("default"), parcels=[]).cameras[View.SIDE]
    as_json = tmp_path / "pose.json"
    as_json.write_text(json.dumps({"camera_to_world": _camera_to_world(truth).tolist()}))
    rotation, centre = camera_pose(read_pose_matrix(as_json), Units.M)
    assert np.allclose(rotation, truth.rotation, atol=1e-12) and np.allclose(centre, truth.centre_mm, atol=1e-9)
    # text, millimetres, printed with six decimals, OpenGL's camera axes (y up, z backward)
    gl = _camera_to_world(truth, metres=False)
    gl[:3, :3] = gl[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    as_text = tmp_path / "pose.txt"
    as_text.write_text("# camera to world\n" + "\n".join(" ".join(f"{v:.6f}" for v in row) for row in gl))
    rotation, centre = camera_pose(read_pose_matrix(as_text), Units.MM, AxesConvention.OPENGL)
    assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)  # made an exact rotation
    assert np.allclose(rotation, truth.rotation, atol=1e-5) and np.allclose(centre, truth.centre_mm, atol=1e-5)


@pytest.mark.parametrize("text, words", [
    ("1 2 3", "4 x 4"),
    ("[[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]", "not a rotation"),
    ("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]", "last row"),
    ("this is no pose", "neither JSON"),
])
def test_a_bad_pose_file_is_refused_with_what_it_must_hold(tmp_path, text, words):
    path = tmp_path / "pose.txt"
    path.write_text(text)
    with pytest.raises(PoseError, match=words):
        camera_pose(read_pose_matrix(path))


def test_calibrate_pose_matrix_writes_it(tmp_path, capsys):
    truth = ConveyorSim(load_scenario("default"), parcels=[]).cameras[View.TOP]
    pose = tmp_path / "pose.json"
    pose.write_text(json.dumps(_camera_to_world(truth).tolist()))
    config = tmp_path / "line.toml"
    assert main(["calibrate", "--camera", "top", "--pose-matrix", str(pose), "--config", str(config), "--write"]) == 0
    assert "imported from" in capsys.readouterr().out
    rotation, centre = pose_of(load_config(config), View.TOP)
    assert np.allclose(rotation, truth.rotation, atol=1e-12) and np.allclose(centre, truth.centre_mm, atol=1e-9)
    assert main(["calibrate", "--camera", "top", "--pose-matrix", str(tmp_path / "none.json")]) == 2
    assert "cannot read pose file" in capsys.readouterr().err
    assert main(["calibrate", "--camera", "top", "--plane", "--pose-matrix", str(pose)]) == 2


def test_the_default_config_is_untouched_by_the_placeholder_pose():
    """Reading a camera's intrinsics with a placeholder pose never changes the config given."""
    from parcelorient.sources.factory import placeholder_posed

    config = Config()
    posed = placeholder_posed(config, View.TOP)
    assert config.cameras[View.TOP].eye_mm == () and posed.cameras[View.TOP].eye_mm == (0.0, 0.0, 1.0)
