"""The simulator's real cartons and real depth (scenario sections [cartons] and [depth], and the
cameras' exposure drift and rolling shutter), checked against geometry worked out by hand.

Exact depth comes from drawing a parcel's quads on a Canvas of its own (no noise); the depth
errors are measured on the belt, whose true depth the camera's pose gives."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.look import ParcelLook
from parcelorient.sim.render import Canvas, rolling_shutter
from parcelorient.sim.scenario import CartonSpec, DepthSpec, ParcelSpec, Scenario, ScenarioError, scenario_from_dict
from parcelorient.sim.scene import ParcelStream, make_cameras, make_parcel
from parcelorient.types import View

TOP_MM = 1200.0  # the default rig's top camera above the belt
MEDIUM_H = 250.0  # a medium parcel's height (sim.scenario.SIZE_CLASSES_MM)


def exact_depth(scenario: Scenario, parcel, view: View = View.TOP) -> tuple[np.ndarray, np.ndarray]:
    """The exact depth (mm along the optical axis, inf where nothing) and the codes of one parcel
    at the belt's x = 0, drawn alone."""
    camera = make_cameras(scenario)[view]
    k = camera.intrinsics
    depth = np.full((k.height, k.width), np.inf, np.float32)
    codes = np.zeros((k.height, k.width), np.uint16)
    canvas = Canvas(camera, np.zeros((k.height, k.width, 3), np.uint8), depth, codes)
    look = ParcelLook(parcel, scenario, np.array([0.0, 0.0, 1.0]))
    for f, quad in look.quads(parcel, parcel.centre_at(0.0, 0.0), camera):
        canvas.draw(quad, 2 + f)
    return depth, codes


def test_a_rounded_edge_falls_45_degrees_from_the_inset_top_to_the_side():
    """With edge_mm = 8 the top face ends 8 mm inside the parcel's outline and a 45-degree bevel
    runs down to its side: 4 mm in from the outline the surface lies 4 mm below the top, 6 mm in
    2 mm below, and 10 mm in it is the top. The top camera looks straight down at x = 0, so depth
    there is the camera's height less the surface's height."""
    scenario = Scenario(cartons=CartonSpec(edge_mm=8.0))
    parcel = make_parcel(1, "medium", "z-horizontal", yaw_deg=0.0)  # 400 along x, 300 across, 250 high
    depth, codes = exact_depth(scenario, parcel)
    camera = make_cameras(scenario)[View.TOP]
    for inside_mm, below_mm in ((4.0, 4.0), (6.0, 2.0), (10.0, 0.0)):
        point = np.array([[0.0, 150.0 - inside_mm, MEDIUM_H - below_mm]])  # the +y edge, halfway along
        (u, v), = camera.project(point)[0]  # about 1 px a mm: half a pixel off is half a mm on a 45-degree slope
        assert depth[round(v), round(u)] == pytest.approx(TOP_MM - (MEDIUM_H - below_mm), abs=0.8)
        assert codes[round(v), round(u)] == 2 + 4  # the bevel counts as the top face ("+z", index 4)


def test_a_bulging_top_stands_out_at_its_middle_and_not_at_its_edges():
    scenario = Scenario()
    parcel = replace(make_parcel(1, "medium", "z-horizontal"), bulge_mm=10.0)
    depth, _ = exact_depth(scenario, parcel)
    camera = make_cameras(scenario)[View.TOP]
    (u, v), = camera.project(np.array([[0.0, 0.0, MEDIUM_H]]))[0]
    assert depth[int(round(v)), int(round(u))] == pytest.approx(TOP_MM - MEDIUM_H - 10.0, abs=0.3)
    (u, v), = camera.project(np.array([[0.0, 148.0, MEDIUM_H]]))[0]  # 2 mm in from an edge: (1 - a^2) = 0.027
    assert depth[int(v), int(u)] == pytest.approx(TOP_MM - MEDIUM_H, abs=0.6)


def test_a_cable_lies_across_the_top_10_mm_high_and_12_mm_wide():
    """A cable through the top's centre at 0 degrees runs along x across the whole top face: on
    its line the surface is 10 mm higher, 10 mm to its side it is the top again."""
    scenario = Scenario()
    parcel = replace(make_parcel(1, "medium", "z-horizontal"), cable=(0.0, 0.0, 0.0))
    depth, _ = exact_depth(scenario, parcel)
    camera = make_cameras(scenario)[View.TOP]
    for x in (-190.0, 0.0, 190.0):
        (u, v), = camera.project(np.array([[x, 0.0, MEDIUM_H + 10.0]]))[0]
        assert depth[int(round(v)), int(round(u))] == pytest.approx(TOP_MM - MEDIUM_H - 10.0, abs=0.3)
    (u, v), = camera.project(np.array([[0.0, 12.0, MEDIUM_H]]))[0]
    assert depth[int(round(v)), int(round(u))] == pytest.approx(TOP_MM - MEDIUM_H, abs=0.3)


@pytest.mark.parametrize("angle", [30.0, 60.0, 90.0])
def test_open_flaps_stand_on_the_long_edges_at_their_angle(angle):
    """A medium carton (400 x 300, long side along x) with its outer flaps open: each flap is
    hinged on a long edge (y = +-150) and reaches 150 mm out at its angle, so halfway along it the
    surface stands 75 sin(angle) mm above the top, 75 cos(angle) mm beyond the edge; the short
    edges have none."""
    scenario = Scenario()
    parcel = replace(make_parcel(1, "medium", "z-horizontal"), flaps_deg=(angle, angle))
    depth, _ = exact_depth(scenario, parcel)
    camera = make_cameras(scenario)[View.TOP]
    a = np.radians(angle)
    for sgn in (1.0, -1.0):
        point = np.array([[0.0, sgn * (150.0 + 75.0 * np.cos(a)), MEDIUM_H + 75.0 * np.sin(a)]])
        (u, v), = camera.project(point)[0]
        z_cam = TOP_MM - point[0, 2]
        assert depth[int(round(v)), int(round(u))] == pytest.approx(z_cam, abs=1.0)
    (u, v), = camera.project(np.array([[215.0, 0.0, MEDIUM_H]]))[0]  # beyond a short edge: the belt
    assert depth[int(round(v)), int(round(u))] == np.inf


def test_tilted_tops_tilt_by_up_to_the_limit_and_rest_on_the_belt():
    scenario = Scenario(cartons=CartonSpec(tilt_deg=10.0), parcels=ParcelSpec(count_in_view=5, spacing="medium"))
    parcels = [p for group in ParcelStream(scenario).groups(12) for p in group]
    tilts = []
    for p in parcels:
        up = p.face_in_belt(p.top_face)[0]
        tilts.append(np.degrees(np.arccos(up[2])))
        assert p.corners(p.centre_at(0.0, 0.0))[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert max(tilts) <= 10.0 + 1e-9
    assert max(tilts) > 8.0 and min(tilts) < 2.0  # drawn over the whole range


@pytest.mark.parametrize("gaps", [(0.0, 5.0), (2.0, 3.0)])
def test_attached_parcels_stand_the_drawn_gap_apart(gaps):
    """Parcels of a row across the belt: the gap between neighbours' extents is within [min, max]."""
    scenario = Scenario(cartons=CartonSpec(gap_mm=gaps),
                        parcels=ParcelSpec(count_in_view=2, spacing="attached", sizes=("small",),
                                           orientations=("z-horizontal",)))
    seen = []
    for a, b in ParcelStream(scenario).groups(20):
        if abs(a.x0_mm + a.half_extents_belt[0] - b.x0_mm - b.half_extents_belt[0]) > 1e-6:
            continue  # not side by side in one row
        seen.append(a.y_mm - a.half_extents_belt[1] - (b.y_mm + b.half_extents_belt[1]))
    assert len(seen) >= 10
    assert min(seen) >= gaps[0] - 1e-6 and max(seen) <= gaps[1] + 1e-6


def belt_depth(scenario: Scenario, frames: int = 3) -> tuple[np.ndarray, float]:
    """The top camera's measured depth over a patch of belt in the first frames (stacked) and
    the belt's true depth there (the camera looks straight down from TOP_MM). The patch is a
    corner of the box around a parcel turned 45 degrees: belt, where each frame's depth is
    made anew (the still world's is made once)."""
    parcel = make_parcel(1, "small", "z-horizontal", yaw_deg=45.0)
    sim = ConveyorSim(scenario, parcels=[parcel])
    camera = sim.cameras[View.TOP]
    uv, _ = camera.project(parcel.corners(parcel.centre_at(0.0, 0.0)))
    u0, v0 = (int(x) + 8 for x in uv.min(axis=0))
    patch = (slice(v0, v0 + 60), slice(u0, u0 + 60))
    return np.stack([sim.render(View.TOP, i)[0].depth_mm[patch].astype(np.float64) for i in range(frames)]), TOP_MM


def test_depth_noise_bias_and_holes_are_as_asked():
    plain, truth = belt_depth(Scenario())
    rough, _ = belt_depth(Scenario(depth=DepthSpec(noise=3.0, bias_mm=6.0, holes=0.2)))
    assert (plain > 0).all()
    assert np.median(plain) == pytest.approx(truth, abs=1.0)  # z16 truncates: up to 1 mm below
    measured = rough[rough > 0]
    assert np.median(measured) == pytest.approx(truth + 6.0, abs=1.5)
    assert np.std(measured - truth) == pytest.approx(3 * np.std(plain - truth), rel=0.2)
    assert np.mean(rough == 0) == pytest.approx(0.2, abs=0.12)  # blobs: a small patch holds few of them


def test_speckle_is_the_same_in_every_frame():
    """The IR pattern's error does not average out: frame to frame, the speckled depth errors
    correlate; without it they do not."""
    def correlation(scenario: Scenario) -> float:
        d, truth = belt_depth(scenario, frames=2)
        return float(np.corrcoef((d[0] - truth).ravel(), (d[1] - truth).ravel())[0, 1])
    assert abs(correlation(Scenario())) < 0.2
    assert correlation(Scenario(depth=DepthSpec(speckle=2.0))) > 0.6


def test_flying_pixels_lie_between_the_two_surfaces_along_an_edge():
    scenario = Scenario(depth=DepthSpec(flying_pixels=0.5))
    sim = ConveyorSim(scenario, parcels=[make_parcel(1, "medium", "z-horizontal")])
    frame, _ = sim.render(View.TOP, 0)
    camera = sim.cameras[View.TOP]
    (u, v), = camera.project(np.array([[0.0, -150.0, MEDIUM_H]]))[0]  # the top's -y edge, halfway along
    across = (slice(int(v) - 30, int(v) + 30), slice(int(u) - 3, int(u) + 4))
    column = frame.depth_mm[across].astype(float).ravel()
    top, belt = TOP_MM - MEDIUM_H, TOP_MM
    between = (column > top + 20) & (column < belt - 20)
    assert between.sum() >= 5
    plain, _ = ConveyorSim(Scenario(), parcels=[make_parcel(1, "medium", "z-horizontal")]).render(View.TOP, 0)
    plain_col = plain.depth_mm[across].astype(float).ravel()
    assert ((plain_col > top + 20) & (plain_col < belt - 20)).sum() <= 1


def test_exposure_drift_changes_the_brightness_by_up_to_its_share():
    def brightness(drift: float) -> np.ndarray:
        sim = ConveyorSim(replace(Scenario(), cameras=replace(Scenario().cameras, exposure_drift=drift)), parcels=[])
        return np.array([sim.render(View.TOP, i)[0].color.mean() for i in range(0, 300, 20)])
    steady, drifting = brightness(0.0), brightness(0.3)
    assert np.ptp(steady) / steady.mean() < 0.03  # the belt's texture moves by
    assert 0.1 < np.ptp(drifting) / steady.mean() < 0.62


def test_a_rolling_shutter_leans_what_moves_by_its_depth():
    """A bar 1000 mm away and rows that lie -2000 to +2000 px x mm along: the top row's bar moves
    2 px upstream, the bottom row's 2 px downstream; the still world stays."""
    img = np.zeros((3, 20, 3), np.uint8)
    img[:, 10] = 255
    depth = np.full((3, 20), 1000.0, np.float32)
    codes = np.full((3, 20), 2, np.uint16)
    codes[:, 15:] = 0  # still world
    static = np.full((3, 20, 3), 7, np.uint8)
    rolling_shutter(img, depth, codes, static, np.array([-2000.0, 0.0, 2000.0]))
    assert [int(np.argmax(img[r, :15, 0])) for r in range(3)] == [8, 10, 12]
    assert (img[:, 15:] == 7).all()


@pytest.mark.parametrize("data,key", [
    ({"cartons": {"edge_mm": 40}}, "cartons.edge_mm"),
    ({"cartons": {"gap_mm": [5, 1]}}, "cartons.gap_mm"),
    ({"cartons": {"tilt_deg": -1}}, "cartons.tilt_deg"),
    ({"cartons": {"cable_fraction": 2}}, "cartons.cable_fraction"),
    ({"depth": {"holes": 0.9}}, "depth.holes"),
    ({"cartons": {"open_flaps": 2}}, "cartons.open_flaps"),
    ({"depth": {"bias_mm": 500}}, "depth.bias_mm"),
    ({"cameras": {"rolling_shutter_ms": 40}}, "cameras.rolling_shutter_ms"),
    ({"cameras": {"exposure_drift": 1.5}}, "cameras.exposure_drift"),
])
def test_bad_realism_values_are_refused_with_their_key(data, key):
    with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
        scenario_from_dict(data)
