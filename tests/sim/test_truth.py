"""The truth of the orientation type comes from the world: parcels in known poses, rendered, give
the type their pose has (worked out by hand from the cameras' geometry), and the pipeline's
decision table agrees with the truth's own table on every pair of readings."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from parcelorient.line.decide import orientation_type
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.sim.scene import make_parcel
from parcelorient.sim.truth import rotate_angle, true_orientation, true_type
from parcelorient.types import ArrowDirection, ArrowPosition, OrientationType, View

OT = OrientationType

# The default rig: the top camera's image runs right along the belt (+x, downstream) and down
# towards the belt's right side (-y); the side camera stands at the belt's right (y < 0), its
# image right downstream and up nearly straight up. A parcel's "this way up" axis then shows as:
POSES = [
    ("z-horizontal", False, 0.0, OT.Z_HORIZONTAL_UP),  # upright: the side camera sees the arrows point up
    ("z-horizontal", True, 0.0, OT.Z_HORIZONTAL_DOWN),  # upside down
    ("vertical", False, 0.0, OT.VERTICAL_DOWN),  # on its side, up axis to the belt's right: image down, from above
    ("vertical", True, 0.0, OT.VERTICAL_UP),  # up axis to the belt's left
    ("vertical", False, 90.0, OT.VERTICAL_RIGHT),  # up axis downstream
    ("vertical", True, 90.0, OT.VERTICAL_LEFT),  # up axis upstream
    ("horizontal", False, 0.0, OT.HORIZONTAL_LEFT),  # marked side to the side camera, up axis upstream
    ("horizontal", True, 0.0, OT.HORIZONTAL_RIGHT),  # up axis downstream
]


def test_the_rig_is_the_one_the_poses_assume():
    sim = ConveyorSim(load_scenario("default"), parcels=[])
    top, side = sim.cameras[View.TOP], sim.cameras[View.SIDE]
    assert np.allclose(top.rotation[:2], [[1, 0, 0], [0, -1, 0]], atol=1e-6)
    assert side.centre_mm[1] < 0 and np.allclose(side.rotation[0], [1, 0, 0], atol=1e-6) and side.rotation[1][2] < -0.9


@pytest.mark.parametrize("family, flip, yaw, kind", POSES)
def test_a_parcel_in_a_known_pose_has_the_type_of_its_pose(family, flip, yaw, kind):
    parcel = make_parcel(1, "small", family, flip, yaw, x0_mm=-1200.0, y_mm=40.0)
    sim = ConveyorSim(load_scenario("default"), [parcel])
    seen = []
    for i in range(0, 75, 3):
        top = sim.render(View.TOP, i)[1].by_id().get(1)
        side = sim.render(View.SIDE, i)[1].by_id().get(1)
        if top is not None and top.visible_fraction > 0.9:
            seen.append(true_orientation(top, side))
    assert len(seen) >= 10 and set(seen) == {kind}


READINGS = {
    View.TOP: [(ArrowPosition.NONE, ArrowDirection.NONE)] + [(ArrowPosition.TOP, d) for d in ArrowDirection
                                                             if d is not ArrowDirection.NONE],
    View.SIDE: [(ArrowPosition.NONE, ArrowDirection.NONE)] + [(ArrowPosition.SIDE, d) for d in ArrowDirection
                                                              if d is not ArrowDirection.NONE],
}


@pytest.mark.parametrize("top, side", list(itertools.product(READINGS[View.TOP], READINGS[View.SIDE])))
def test_the_decision_table_is_the_truths_table(top, side):
    """A wrong row in parcelorient.line.decide fails here: the truth is written out on its own."""
    assert orientation_type(top, side) == true_type(top, side)


@pytest.mark.parametrize("size, symmetry", [((400.0, 300.0, 250.0), 180.0), ((400.0, 393.0, 250.0), 90.0),
                                            ((400.0, 400.0, 250.0), 90.0), ((400.0, 389.0, 250.0), 180.0)])
def test_a_top_whose_sides_are_alike_to_a_camera_has_its_angle_known_modulo_90(size, symmetry):
    """A 400 x 393 top (or a square) has no long edge a depth camera could tell; 400 x 389 has."""
    parcel = replace(make_parcel(1, "medium", "z-horizontal", yaw_deg=30.0), size_mm=size)
    angle, got = rotate_angle(parcel)
    assert got == symmetry and angle == pytest.approx(30.0)


def test_a_mark_under_a_cable_is_not_asked_for():
    """A cable lying across a top through its mark's centre covers the mark in part: the truth asks
    for no mark there, and excuses a reading of it (as of one partly covered by tape); the same
    cable 40 mm off the mark's centre leaves it readable."""
    parcel = make_parcel(1, "medium", "vertical", yaw_deg=90.0, x0_mm=-200.0, y_mm=40.0)
    sim = ConveyorSim(load_scenario("default"), [parcel])
    frame = 6
    ((_, _, look),) = sim.parcels_at(frame / sim.fps)
    top = parcel.top_face
    fu, fv, _ = look.mark_places[top][0]
    _, _, _, hw, hh = parcel.face_in_belt(top)
    u, v = (2 * fu - 1) * hw, (1 - 2 * fv) * hh  # the mark's centre on the face, mm from its middle

    def seen(cable: tuple[float, float, float]):
        truth = ConveyorSim(load_scenario("default"), [replace(parcel, cable=cable)]).render(View.TOP, frame)[1]
        t = truth.by_id()[1]
        return t.arrow_position, t.excused_direction

    assert seen((u, v + 40.0, 0.0))[0] is ArrowPosition.TOP
    assert seen((u + 40.0, v, 90.0))[0] is ArrowPosition.TOP
    readable_direction = ConveyorSim(load_scenario("default"), [parcel]).render(View.TOP, frame)[1].by_id()[1]
    assert readable_direction.arrow_position is ArrowPosition.TOP
    for cable in ((u, v, 0.0), (u + 3.0, v, 90.0)):
        assert seen(cable) == (ArrowPosition.NONE, readable_direction.arrow_direction)
