"""One camera stage end to end on rendered frames: detections, angles and arrows against truth."""

import pytest

from conftest import sim_with
from parcelorient.config import Config
from parcelorient.observe import CameraStage
from parcelorient.types import ArrowDirection, ArrowPosition, Face, Method, View

CASES = [  # pose, camera that sees the mark, expected direction there
    ({"family": "vertical", "yaw_deg": 0.0}, View.TOP, ArrowDirection.DOWN),
    ({"family": "vertical", "yaw_deg": 180.0}, View.TOP, ArrowDirection.UP),
    ({"family": "vertical", "yaw_deg": 90.0}, View.TOP, ArrowDirection.RIGHT),
    ({"family": "vertical", "yaw_deg": 270.0}, View.TOP, ArrowDirection.LEFT),
    ({"family": "z-horizontal"}, View.SIDE, ArrowDirection.UP),
    ({"family": "z-horizontal", "flip": True}, View.SIDE, ArrowDirection.DOWN),
    ({"family": "horizontal"}, View.SIDE, ArrowDirection.LEFT),
    ({"family": "horizontal", "flip": True}, View.SIDE, ArrowDirection.RIGHT),
]


def observe(config: Config, sim, view: View):
    stage = CameraStage.from_config(config, config.cameras[view])
    frame, truth = sim.render(view, 0)
    obs, _ = stage.process(frame)
    return obs, truth


@pytest.mark.parametrize("pose,view,direction", CASES)
@pytest.mark.parametrize("colour", ["kraft", "white", "black"])
def test_arrow_on_rendered_faces_in_all_four_directions(pose, view, direction, colour):
    sim = sim_with({**pose, "colour": colour})
    obs, truth = observe(Config(), sim, view)
    assert (truth.parcels[0].arrow_direction) is direction  # the scene is what the case says
    (p,) = obs.parcels
    assert p.arrow.position is (ArrowPosition.TOP if view is View.TOP else ArrowPosition.SIDE)
    assert p.arrow.direction is direction


# no marks, or marks turned away from the side camera
@pytest.mark.parametrize("pose", [{"family": "z-horizontal", "marks": "none"}, {"family": "vertical", "marks": "none"},
                                  {"family": "z-horizontal", "yaw_deg": 90.0}])
@pytest.mark.parametrize("view", list(View))
def test_no_arrow_is_said_when_there_is_none(pose, view):
    sim = sim_with(pose)
    obs, truth = observe(Config(), sim, view)
    assert truth.parcels[0].arrow_position is ArrowPosition.NONE
    (p,) = obs.parcels
    assert p.arrow.position is ArrowPosition.NONE and p.arrow.direction is ArrowDirection.NONE


def test_the_side_camera_does_not_read_the_mark_on_the_top_face():
    sim = sim_with({"family": "vertical", "yaw_deg": 0.0})
    obs, _ = observe(Config(), sim, View.SIDE)
    assert obs.parcels[0].arrow.position is ArrowPosition.NONE


def test_boxes_are_numbered_downstream_first():
    sim = sim_with({"x0_mm": -350.0, "size_class": "small"}, {"x0_mm": 350.0, "size_class": "small"})
    obs, truth = observe(Config(), sim, View.TOP)
    assert [p.box_number for p in obs.parcels] == [1, 2]
    assert obs.parcels[0].box_xyxy[0] > obs.parcels[1].box_xyxy[0]


def test_the_thesis_method_runs_through_the_same_stage():
    sim = sim_with({"family": "vertical", "yaw_deg": 90.0})
    obs, truth = observe(Config(method=Method.THESIS), sim, View.TOP)
    (p,) = obs.parcels
    assert p.angle_deg is not None  # kraft parcel: the thesis's colour threshold finds it


@pytest.mark.parametrize("yaw_deg", [55.0, 125.0])
def test_a_mark_on_the_side_face_turned_away_is_found_too(yaw_deg):
    """Turned on the belt, a parcel shows the side camera two side faces; the marked one here is the
    one turned further away, which is not the outlined face, and the default method still reads it."""
    sim = sim_with({"family": "z-horizontal", "yaw_deg": yaw_deg, "size_class": "large"})
    frame, truth = sim.render(View.SIDE, 0)
    assert truth.parcels[0].arrow_direction is ArrowDirection.UP
    stage = CameraStage.from_config(Config(), Config().cameras[View.SIDE])
    (d,) = stage.detector.detect(frame)
    assert len(d.other_faces_uv) == 1
    every_face = stage.arrows.finder  # ArrowMemory -> EveryFace -> the finder of one face
    assert every_face.finder.find(frame, d)[0] is ArrowDirection.NONE  # not on the outlined face
    (p,) = stage.process(frame)[0].parcels
    assert p.arrow.direction is ArrowDirection.UP and p.arrow.position is ArrowPosition.SIDE


def test_face_any_outlines_the_face_most_turned_to_the_camera():
    """face = "any": the top camera gets the top face (horizontal, with its height), the side
    camera the side face of a tall parcel seen square-on (vertical, no height)."""
    from dataclasses import replace

    from parcelorient.detect.belt import BeltDetector, BeltDetectorSettings

    sim = sim_with({"family": "z-horizontal", "yaw_deg": 0.0, "size_class": "large"})
    detector = BeltDetector(replace(BeltDetectorSettings(), face=Face.ANY))
    (top,) = detector.detect(sim.render(View.TOP, 0)[0])
    assert top.face_height_mm == pytest.approx(400.0, abs=15.0)
    (side,) = BeltDetector(replace(BeltDetectorSettings(), face=Face.ANY)).detect(sim.render(View.SIDE, 0)[0])
    assert side.face_height_mm is None
