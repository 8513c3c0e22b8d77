"""A distorting lens is undone before a frame is measured (parcelorient.lens): points come out where
the pinhole camera puts them, against the Brown-Conrady polynomial written out by hand, and a carton
seen through a strongly distorting lens in the simulator is measured as through a pinhole one."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import centroid_near, dots, quiet_scenario
from parcelorient.camera import Intrinsics
from parcelorient.config import Config, ConfigError, load_config
from parcelorient.detect.belt import BeltDetector
from parcelorient.lens import Lens, LensError, Undistortion, undistortion
from parcelorient.placement import footprint
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import ScenarioError, scenario_from_dict
from parcelorient.sim.scene import make_parcel
from parcelorient.types import View

K = Intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5)
STRONG = (-0.28, 0.09, 0.0012, -0.0008, -0.012)


def polynomial(x: np.ndarray, y: np.ndarray, c: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Brown-Conrady on normalised coordinates, as OpenCV's documentation and librealsense write it."""
    k1, k2, p1, p2, k3 = c
    r2 = x * x + y * y
    f = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
    return x * f + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * f + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y


def to_pixels(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.stack([K.fx * x + K.cx, K.fy * y + K.cy], axis=1)


# a 5 x 4 grid of points reaching the image's corners (normalised coordinates of the pinhole image)
GRID_X, GRID_Y = (a.ravel() for a in np.meshgrid(np.linspace(-0.55, 0.55, 5), np.linspace(-0.4, 0.4, 4)))


def test_a_lens_image_is_undone_to_the_pinhole_places():
    """Brown-Conrady (OpenCV's and the RealSense SDK's): the lens images the pinhole point p at
    polynomial(p); drawn there, each point comes back to p within 0.2 px, where the lens had
    moved the corner points by over 30 px."""
    lens_uv = to_pixels(*polynomial(GRID_X, GRID_Y, STRONG))
    pinhole_uv = to_pixels(GRID_X, GRID_Y)
    assert np.abs(lens_uv - pinhole_uv).max() > 30.0
    out = Undistortion(Lens(STRONG), K).color(dots(lens_uv, K.width, K.height))
    for expected in pinhole_uv:
        assert np.linalg.norm(centroid_near(out, expected) - expected) < 0.2


def test_an_inverse_lens_is_undone_too():
    """librealsense's inverse Brown-Conrady: the polynomial takes an imaged point q to its pinhole
    place polynomial(q); a point drawn at q comes out there."""
    imaged = np.stack([GRID_X, GRID_Y], axis=1) * 0.9
    pinhole_uv = to_pixels(*polynomial(imaged[:, 0], imaged[:, 1], STRONG))
    drawn = to_pixels(imaged[:, 0], imaged[:, 1])
    out = Undistortion(Lens(STRONG, inverse=True), K).color(dots(drawn, K.width, K.height))
    for expected in pinhole_uv:
        assert np.linalg.norm(centroid_near(out, expected) - expected) < 0.2


def test_depth_is_moved_without_making_up_values():
    """Depth takes its nearest pixel: a carton's 900 mm top on a 1200 mm belt gives no value between."""
    depth = np.full((K.height, K.width), 1200, np.uint16)
    depth[100:300, 150:450] = 900
    out = Undistortion(Lens(STRONG), K).depth(depth)
    assert set(np.unique(out)) <= {0, 900, 1200}
    assert (out == 900).sum() > 0.5 * 200 * 300


def test_a_pinhole_lens_passes_frames_as_they_are_and_a_wrong_size_is_an_error():
    assert undistortion(None, K) is None and undistortion(Lens((0.0,) * 5), K) is None
    with pytest.raises(LensError, match="calibrated for 640x480"):
        Undistortion(Lens(STRONG), K).color(np.zeros((720, 1280, 3), np.uint8))
    with pytest.raises(ValueError, match="4, 5 or 8"):
        Lens((0.1, 0.2))


def measured(distortion: tuple[float, ...], yaw_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(size, centre x y, true centre x y) of a small carton 500 mm downstream and 180 mm across."""
    scenario = quiet_scenario()
    scenario = replace(scenario, cameras=replace(scenario.cameras, distortion=distortion))
    carton = make_parcel(1, "small", yaw_deg=yaw_deg, x0_mm=500.0, y_mm=180.0)
    frame, truth = ConveyorSim(scenario, parcels=[carton]).render(View.TOP, 0)
    found = BeltDetector(Config().detect).detect(frame)
    assert len(found) == 1
    size, corners = footprint(frame.camera, found[0])
    assert size is not None and corners is not None
    return np.asarray(size), corners.mean(axis=0), np.asarray(truth.parcels[0].centre_mm[:2])


@pytest.mark.parametrize("yaw_deg", [0.0, 25.0])
def test_a_carton_near_the_corner_is_measured_as_through_a_pinhole_lens(yaw_deg):
    """Where the lens moves the image by about 6% (some 35 mm on the belt), a carton seen through
    it and undistorted with the rig's calibration is measured as through a pinhole lens: size and
    centre within 1.5 mm of the pinhole's (which is within 10 mm of the truth there)."""
    size, centre, truth = measured(STRONG, yaw_deg)
    pinhole_size, pinhole_centre, _ = measured((), yaw_deg)
    assert np.abs(size - pinhole_size).max() < 1.5
    assert np.linalg.norm(centre - pinhole_centre) < 1.5
    assert np.linalg.norm(centre - truth) < 10.0


def test_bad_lens_values_are_refused_with_what_to_do(tmp_path):
    with pytest.raises(ScenarioError, match=r"cameras.distortion .* \[k1, k2, p1, p2, k3\]"):
        scenario_from_dict({"cameras": {"distortion": [0.1, "a", 0, 0, 0]}})
    cfg = tmp_path / "c.toml"
    cfg.write_text("[cameras.top]\ndistortion = [0.1, 0.0, 0.0, 0.0, 0.0]\n")
    with pytest.raises(ConfigError, match="needs cameras.top.intrinsics"):
        load_config(cfg)
    cfg.write_text("[cameras.top]\nintrinsics = [640, 480, 500, 500, 320, 240]\ndistortion = [0.1, 0.2]\n")
    with pytest.raises(ConfigError, match="4, 5 or 8 finite numbers"):
        load_config(cfg)
