"""Factories shared by the tests: scenarios, simulated scenes with parcels in known poses."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import settings

from parcelorient.config import Config
from parcelorient.detect.base import iou
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import ParcelSpec, Scenario, SceneSpec, load_scenario
from parcelorient.sim.scene import make_parcel
from parcelorient.sim.truth import ParcelViewTruth
from parcelorient.types import Detection, Frame, View

# Property tests draw the same examples on every run, so that CI on a clean clone never fails on a
# draw that no change caused; HYPOTHESIS_PROFILE=explore draws new ones each run, to look for cases.
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


def quiet_scenario(**parcels) -> Scenario:
    """A clean, normally lit scenario (clutter and parcels as given)."""
    return Scenario(name="test", seed=3, parcels=ParcelSpec(**parcels), scene=SceneSpec(light="normal", noise="clean"))


def sim_with(*parcel_kwargs: dict, scenario: Scenario | None = None) -> ConveyorSim:
    """A simulator showing exactly the given parcels (make_parcel keyword arguments), ids from 1."""
    parcels = [make_parcel(i + 1, **kw) for i, kw in enumerate(parcel_kwargs)]
    return ConveyorSim(scenario or quiet_scenario(), parcels=parcels)


def scenario_view(name: str, view: View, index: int, parcel_id: int) -> tuple[Frame, ParcelViewTruth, Detection]:
    """Frame `index` of a shipped scenario as `view` sees it, the truth of one parcel in it, and the
    default detector's detection of that parcel (box IoU >= 0.5)."""
    config = Config()
    frame, truth = ConveyorSim(load_scenario(name)).render(view, index)
    found = CameraStage.from_config(config, config.cameras[view]).detector.detect(frame)
    (t,) = [p for p in truth.parcels if p.parcel_id == parcel_id]
    (d,) = [d for d in found if iou(d.box_xyxy, t.box_xyxy) >= 0.5]
    return frame, t, d


@pytest.fixture
def scenario() -> Scenario:
    return quiet_scenario()


@pytest.fixture
def with_light():
    def make(light: str) -> Scenario:
        s = quiet_scenario()
        return replace(s, scene=replace(s.scene, light=light))
    return make


def dots(points_uv, width: int, height: int) -> np.ndarray:
    """A black BGR picture with a small bright blob centred on each (sub-pixel) point (u, v):
    what a lens moves, its centroid shows to a tenth of a pixel (`centroid_near`)."""
    v, u = np.mgrid[0:height, 0:width]
    img = np.zeros((height, width), np.float64)
    for pu, pv in points_uv:
        img += 250.0 * np.exp(-((u - pu) ** 2 + (v - pv) ** 2) / (2 * 1.5 ** 2))
    return np.repeat(np.clip(img, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def centroid_near(img: np.ndarray, uv) -> np.ndarray:
    """The centroid (u, v) of the picture's brightness within 6 pixels of `uv`."""
    u0, v0 = np.rint(uv).astype(int)
    win = img[v0 - 6:v0 + 7, u0 - 6:u0 + 7, 0].astype(np.float64)
    v, u = np.mgrid[v0 - 6:v0 + 7, u0 - 6:u0 + 7]
    return np.array([(u * win).sum(), (v * win).sum()]) / win.sum()
