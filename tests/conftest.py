"""Factories shared by the tests: scenarios, simulated scenes with parcels in known poses."""

from __future__ import annotations

import os
from dataclasses import replace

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
