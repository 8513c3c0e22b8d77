"""Parcels standing on parcels: the simulator's stacks rest where they should, the detector
measures a parcel on another by its own height where the layer below shows around it, and the
line gives each parcel of a stack its own record, saying what it stands on."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from conftest import quiet_scenario
from parcelorient.config import Config
from parcelorient.detect.belt import BeltDetector
from parcelorient.evaluate.parcels import lying_size_mm
from parcelorient.line.fuse import fuse
from parcelorient.line.track import Tracker
from parcelorient.observe import CameraStage
from parcelorient.placement import footprint
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import CartonSpec, ParcelSpec, ScenarioError, load_scenario, scenario_from_dict
from parcelorient.sim.scene import ParcelStream, make_parcel
from parcelorient.types import View


def top_rect(p) -> np.ndarray:
    """The four corners (x, y) of a parcel's top face at x0, as a convex polygon."""
    corners = p.corners(p.centre_at(0.0, 0.0))
    top = corners[corners[:, 2] > corners[:, 2].max() - 1.0][:, :2]
    return cv2.convexHull(top.astype(np.float32)).reshape(-1, 2)


def test_the_simulators_stacks_rest_wholly_on_the_parcel_below():
    """Every parcel of a stack stands on the top of the one below (its base at that top's
    height), its footprint within that top, and no stack is higher than STACK_TOP_MM or 0.55 of
    the top camera's height; with stacking off, the stream is the one it always was."""
    scenario = load_scenario("realistic/stacked")
    parcels = [p for g in ParcelStream(scenario).groups(40) for p in g]
    uppers = [p for p in parcels if p.base_mm > 0]
    assert len(uppers) >= 15 and any(p.base_mm > 300 and any(q.base_mm > 0 and abs(q.top_mm - p.base_mm) < 1e-6
                                                              for q in uppers) for p in uppers)  # three high too
    for p in uppers:
        below = [q for q in parcels if q is not p and abs(q.top_mm - p.base_mm) < 1e-6
                 and cv2.pointPolygonTest(top_rect(q), (float(p.x0_mm), float(p.y_mm)), False) > 0]
        assert len(below) == 1
        inside, _ = cv2.intersectConvexConvex(top_rect(p), top_rect(below[0]))
        assert inside == pytest.approx(cv2.contourArea(top_rect(p)), rel=1e-3)
        assert p.top_mm <= min(900.0, 0.55 * scenario.cameras.top_height_mm) + 1e-6
    flat = replace(scenario, cartons=replace(scenario.cartons, stacked_fraction=0.0))
    assert all(p.base_mm == 0 for g in ParcelStream(flat).groups(40) for p in g)


def test_bad_stacking_values_are_refused():
    with pytest.raises(ScenarioError, match="stacked_fraction = 1.5 must be in"):
        scenario_from_dict({"cartons": {"stacked_fraction": 1.5}})
    with pytest.raises(ScenarioError, match="stack_max = 4 must be 2 or 3"):
        scenario_from_dict({"cartons": {"stack_max": 4}})


LOWER = make_parcel(1, "medium", yaw_deg=10.0, y_mm=-30.0)  # 400 x 300 x 250, lying flat
UPPER = replace(make_parcel(2, "small", yaw_deg=18.0, x0_mm=50.0, y_mm=-10.0), base_mm=250.0)  # 250 x 180 x 120


def detected(parcels):
    frame, truth = ConveyorSim(quiet_scenario(), parcels=parcels).render(View.TOP, 0)
    found = BeltDetector(Config().detect).detect(frame)
    return frame, {t.parcel_id: t for t in truth.parcels}, found


def test_a_carton_on_a_carton_is_measured_by_its_own_height():
    """A small carton on a medium one, the medium's top showing around it: two detections; the
    upper one rests on the lower's top (250 mm) and its size is its own (250 x 180 x 120) within
    6 mm, not its top's 370 mm above the belt; the lower one is measured whole."""
    frame, truth, found = detected([LOWER, UPPER])
    assert len(found) == 2
    upper, lower = sorted(found, key=lambda d: -(d.face_height_mm or 0.0))
    assert upper.rests_on_mm == pytest.approx(250.0, abs=6.0) and lower.rests_on_mm == 0.0
    assert np.allclose(footprint(frame.camera, upper)[0], lying_size_mm(truth[2]), atol=6.0)
    assert np.allclose(footprint(frame.camera, lower)[0], lying_size_mm(truth[1]), atol=6.0)


def test_a_carton_on_one_cut_by_the_image_edge_still_stands_on_it():
    """The lower carton (600 x 400 x 400) runs out of the image upstream, the small one on it is
    wholly in view: what shows of the lower top carries it, at 400 mm."""
    lower = make_parcel(1, "large", x0_mm=-450.0)
    upper = replace(make_parcel(2, "small", yaw_deg=12.0, x0_mm=-300.0), base_mm=400.0)
    frame, truth, found = detected([lower, upper])
    cut = [d for d in found if d.truncated]
    whole = [d for d in found if not d.truncated]
    assert len(whole) == 1 and cut and all(d.face_height_mm == pytest.approx(400.0, abs=6.0) for d in cut)
    assert whole[0].rests_on_mm == pytest.approx(400.0, abs=6.0)
    assert footprint(frame.camera, whole[0])[0][2] == pytest.approx(lying_size_mm(truth[2])[2], abs=6.0)  # its own 120


def test_a_carton_beside_a_lower_one_stands_on_the_belt():
    """A tall carton (a medium one on its end, 400 mm) beside a small one, touching: neither
    stands on the other, and each is measured from the belt."""
    tall = make_parcel(1, "medium", family="vertical", x0_mm=-120.0)
    low = make_parcel(2, "small", x0_mm=160.0)
    frame, truth, found = detected([tall, low])
    assert len(found) == 2
    assert all(d.rests_on_mm == 0.0 for d in found)
    sizes = sorted(footprint(frame.camera, d)[0][2] for d in found)
    assert sizes == pytest.approx(sorted(lying_size_mm(t)[2] for t in truth.values()), abs=6.0)


def test_each_parcel_of_a_stack_gets_its_own_record():
    """The stack crossing both views on a belt: two records, the upper one's size its own and
    `resting_on_mm` the lower one's top, the lower one's on the belt (0)."""
    scenario = replace(quiet_scenario(), parcels=ParcelSpec(), cartons=CartonSpec())
    stack = [replace(LOWER, x0_mm=-1200.0), replace(UPPER, x0_mm=-1150.0)]
    sim = ConveyorSim(scenario, stack)
    config = Config()
    stages = {v: CameraStage.from_config(config, config.cameras[v]) for v in View}
    tracker = Tracker(config.tracking)
    finished = []
    for i in range(0, 75):
        for v in View:
            finished += tracker.update(stages[v].process(sim.render(v, i)[0])[0])[1]
    finished += tracker.finish()
    records = sorted((fuse(t, config.angle_types) for t in finished), key=lambda r: r.size_mm[2])
    assert len(records) == 2
    small, medium = records
    assert np.allclose(small.size_mm, (250.0, 180.0, 120.0), atol=8.0)
    assert small.resting_on_mm == pytest.approx(250.0, abs=6.0)
    assert np.allclose(medium.size_mm, (400.0, 300.0, 250.0), atol=8.0) and medium.resting_on_mm == 0.0
