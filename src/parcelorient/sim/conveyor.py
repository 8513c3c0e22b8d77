"""The simulated conveyor: renders either camera's frame at any index, with its exact truth.

Simulated time: frame i of a camera is taken at t = i / fps, whatever the wall clock does, so the
truth is exact however slowly frames are rendered; a live source paces itself to the wall clock
only when rendering is fast enough (parcelorient.sources.sim).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.lens import Lens, Undistortion
from parcelorient.sim import textures
from parcelorient.sim.render import (CODE_BELT, CODE_PARCEL0, CODE_STATIC, Canvas, DepthModel, NoiseBank, Quad,
                                     box_quads, motion_blur, rolling_shutter, stereo_depth)
from parcelorient.sim.look import LIGHT, ParcelLook
from parcelorient.sim.scenario import Scenario
from parcelorient.sim.scene import (FLOOR_Z_MM, RAIL_HEIGHT_MM, Parcel, ParcelStream, make_cameras,
                                    view_span_x_mm)
from parcelorient.sim.truth import FrameTruth, parcel_view_truth
from parcelorient.types import Frame, View

BELT_MM_PER_PX = 1.5
BELT_PERIOD_MM = 7200.0


class ViewRenderer:
    """Everything one camera needs to render frames: its still background, belt texture and noise,
    and `blur_px`, how far the belt moves in the image during the exposure (its motion blur, which
    the truth knows too)."""

    def __init__(self, scenario: Scenario, view: View, camera: CameraModel, light_dir: np.ndarray) -> None:
        self.scenario, self.view, self.camera = scenario, view, camera
        self.light_dir = light_dir
        rng = np.random.default_rng([scenario.seed, 3, 0 if view is View.TOP else 1])
        world_rng = np.random.default_rng([scenario.seed, 5])  # the same world for both cameras
        gain, sigma, _ = LIGHT[scenario.scene.light]
        k = camera.intrinsics
        self.static_color = np.zeros((k.height, k.width, 3), np.uint8)
        self.static_depth = np.full((k.height, k.width), np.inf, np.float32)
        self.static_codes = np.zeros((k.height, k.width), np.uint16)
        canvas = Canvas(camera, self.static_color, self.static_depth, self.static_codes)
        for quad in _static_world(scenario, world_rng, gain):
            canvas.draw(quad, CODE_STATIC)
        half_w = scenario.belt.width_mm / 2
        self._span = view_span_x_mm(scenario) + 600.0
        belt_px_w = int(scenario.belt.width_mm / BELT_MM_PER_PX)
        belt_px_l = int((BELT_PERIOD_MM + 2 * self._span) / BELT_MM_PER_PX)
        period_px = int(BELT_PERIOD_MM / BELT_MM_PER_PX)
        tex = textures.belt_texture(world_rng, belt_px_w, period_px, BELT_MM_PER_PX, scenario.scene.noise)
        tex = np.concatenate([tex, tex[:, : belt_px_l - period_px]], axis=1)
        self.belt_texture = np.clip(tex.astype(np.float32) * gain, 0, 255).astype(np.uint8)
        self._belt_y0 = half_w
        # where the belt surface is seen (in front of the still world): draw it once with a blank texture
        placeholder = Quad(np.array([-self._span, half_w, 0.0]), np.array([BELT_MM_PER_PX, 0, 0]),
                           np.array([0, -BELT_MM_PER_PX, 0.0]), np.zeros((belt_px_w, belt_px_l, 3), np.uint8))
        canvas.draw(placeholder, CODE_BELT)
        self.static_depth[~np.isfinite(self.static_depth)] = 1e5  # nothing there: beyond the depth range
        self.belt_mask = (self.static_codes == CODE_BELT).astype(np.uint8)
        ys, xs = np.nonzero(self.belt_mask)
        self.belt_roi = (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1) if len(xs) else None
        self.noise = NoiseBank(rng, k.height, k.width, sigma)
        spec = scenario.depth
        self.depth_model = DepthModel(subpixel=DepthModel().subpixel * spec.noise, bias_mm=spec.bias_mm,
                                      flying_pixels=spec.flying_pixels, holes=spec.holes)
        self._errors = bool(spec.flying_pixels or spec.holes)  # per-frame draws only where the scenario asks
        # a random stream of its own: the older suites' draws stay as they were
        real_rng = np.random.default_rng([scenario.seed, 23, 0 if view is View.TOP else 1])
        # the IR pattern: a fixed fine texture in the depth error, the same in every frame
        self._speckle = (textures.smooth_noise(real_rng, k.height, k.width, 2.5) * spec.speckle
                         if spec.speckle else None)
        # auto-exposure wanders: two slow waves of random period and phase
        self._drift = tuple((float(real_rng.uniform(3.0, 9.0)), float(real_rng.uniform(0, 2 * math.pi)))
                            for _ in range(2))
        dist = float(np.linalg.norm(camera.centre_mm - np.array([camera.centre_mm[0], 0.0, 0.0])))
        self.blur_px = int(round(scenario.belt.speed_mm_s * scenario.cameras.exposure_ms / 1000.0 * k.fx / dist))
        near = max(dist - 450.0, 300.0)
        dm = self.depth_model
        self._band_px = int(round(k.fx * dm.baseline_mm * (1.0 / near - 1.0 / dist) * 0.5))
        # the still world's depth never changes: its noisy versions are made once, and each frame
        # only the region the parcels cover is made anew
        self._still_depth = [stereo_depth(self.static_depth, self._unit(rng, (0, 0, k.width, k.height)), dm,
                                          self._band_px, real_rng if self._errors else None) for _ in range(3)]
        readout = scenario.cameras.rolling_shutter_ms / 1000.0
        rows = (np.arange(k.height) / max(k.height - 1, 1) - 0.5) * readout  # each row's time after the middle one
        self._lean = rows * scenario.belt.speed_mm_s * k.fx if readout else None
        self._lens = Lens(scenario.cameras.distortion) if scenario.cameras.distortion else None
        if self._lens is not None:
            map_u, map_v = self._lens.pinhole_of(k)  # per pixel of the picture, the pinhole pixel it shows
            self._through = (cv2.convertMaps(map_u, map_v, cv2.CV_16SC2), (np.rint(map_u), np.rint(map_v)))
            self._undistortion = Undistortion(self._lens, k)

    def _unit(self, rng: np.random.Generator, roi: tuple[int, int, int, int]) -> np.ndarray:
        """Unit depth noise over `roi` (x0, y0, x1, y1): fresh each frame, plus the IR pattern's speckle."""
        x0, y0, x1, y1 = roi
        unit = self.noise.unit(rng)[y0:y1, x0:x1]
        return unit if self._speckle is None else cv2.add(unit, self._speckle[y0:y1, x0:x1])

    def _exposure(self, t_s: float) -> float:
        """Auto-exposure's gain at time t (1 without drift)."""
        drift = self.scenario.cameras.exposure_drift
        if not drift:
            return 1.0
        (p1, f1), (p2, f2) = self._drift
        return 1.0 + drift * (0.6 * math.sin(2 * math.pi * t_s / p1 + f1) + 0.4 * math.sin(2 * math.pi * t_s / p2 + f2))

    def _belt_quad(self, t_s: float) -> Quad:
        shift = (self.scenario.belt.speed_mm_s * t_s) % BELT_PERIOD_MM
        origin = np.array([-self._span - (BELT_PERIOD_MM - shift), self._belt_y0, 0.0])
        return Quad(origin, np.array([BELT_MM_PER_PX, 0, 0]), np.array([0, -BELT_MM_PER_PX, 0.0]), self.belt_texture)

    def render(self, index: int, t_s: float, parcels: list[tuple[Parcel, np.ndarray, ParcelLook]]):
        """(colour BGR uint8, depth z16 mm uint16, code buffer) of frame `index` at time t_s."""
        color = self.static_color.copy()
        depth = self.static_depth.copy()
        codes = self.static_codes.copy()
        canvas = Canvas(self.camera, color, depth, codes)
        self._draw_belt(canvas, t_s)
        for centre_parcel in parcels:
            self._draw_shadow(canvas, centre_parcel[0], centre_parcel[1])
        for slot, (parcel, centre, look) in enumerate(parcels):
            for f, quad in look.quads(parcel, centre, self.camera):
                canvas.draw(quad, CODE_PARCEL0 + 6 * slot + f)
        rng = np.random.default_rng([self.scenario.seed, 11, 0 if self.view is View.TOP else 1, index])
        motion_blur(color, self.blur_px, self.static_color, codes)
        if self._lean is not None:
            rolling_shutter(color, depth, codes, self.static_color, self._lean)
        self.noise.add_colour(color, rng)
        gain = self._exposure(t_s)
        if gain != 1.0:
            cv2.convertScaleAbs(color, dst=color, alpha=gain)
        depth_z16 = self._still_depth[int(rng.integers(len(self._still_depth)))].copy()
        if canvas.drawn is not None:
            x0, y0, x1, y1 = canvas.drawn
            x1 = min(depth.shape[1], x1 + self._band_px)  # holes fall left of near surfaces: look right of them
            x0 = max(0, x0 - self._band_px)
            if self._errors:  # flying pixels lie on both sides of an edge
                h, w = depth.shape
                x0, y0, x1, y1 = max(0, x0 - 2), max(0, y0 - 2), min(w, x1 + 2), min(h, y1 + 2)
            depth_z16[y0:y1, x0:x1] = stereo_depth(np.ascontiguousarray(depth[y0:y1, x0:x1]),
                                                   self._unit(rng, (x0, y0, x1, y1)), self.depth_model,
                                                   self._band_px, rng if self._errors else None)
        if self._lens is not None:
            color, depth_z16 = self._through_lens(color, depth_z16)
        return color, depth_z16, codes

    def _through_lens(self, color: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pinhole images as the lens takes them, then undistorted as the camera's source
        undistorts them with its calibration (parcelorient.lens): what the stages get."""
        linear, nearest = self._through
        color = cv2.remap(color, *linear, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        depth = cv2.remap(depth, *nearest, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
        return self._undistortion.color(color), self._undistortion.depth(depth)

    def _draw_belt(self, canvas: Canvas, t_s: float) -> None:
        if self.belt_roi is None:
            return
        x0, y0, x1, y1 = self.belt_roi
        quad = self._belt_quad(t_s)
        # the belt is warped at half resolution and scaled up: its texture is fine grain that the
        # lens and the motion blur soften anyway, and this halves the renderer's biggest cost
        half = np.array([[0.5, 0, -x0 / 2], [0, 0.5, -y0 / 2], [0, 0, 1]], dtype=np.float64)
        small = cv2.warpPerspective(quad.texture, half @ canvas.homography(quad),
                                    ((x1 - x0 + 1) // 2, (y1 - y0 + 1) // 2),
                                    flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        warped = cv2.resize(small, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
        cv2.copyTo(warped, self.belt_mask[y0:y1, x0:x1], canvas.color[y0:y1, x0:x1])

    def _draw_shadow(self, canvas: Canvas, parcel: Parcel, centre: np.ndarray) -> None:
        corners = parcel.corners(centre)
        ld = self.light_dir
        ground = corners[:, :2] - corners[:, 2:3] * (ld[:2] / ld[2])
        hull = cv2.convexHull(ground.astype(np.float32)).reshape(-1, 2).astype(np.float64)
        uv = canvas.project_poly(np.column_stack([hull, np.zeros(len(hull))]))
        if uv is None:
            return
        roi = canvas.roi_of(uv)
        if roi is None:
            return
        x0, y0, x1, y1 = roi
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round((uv - (x0, y0)) * 16).astype(np.int32), 1, cv2.LINE_AA, 4)
        mask &= self.belt_mask[y0:y1, x0:x1]
        region = canvas.color[y0:y1, x0:x1]
        _, _, ambient = LIGHT[self.scenario.scene.light]
        darker = (region.astype(np.float32) * (0.35 + 0.65 * ambient)).astype(np.uint8)
        cv2.copyTo(darker, mask, region)


def _static_world(scenario: Scenario, rng: np.random.Generator, gain: float) -> list[Quad]:
    """Floor, back wall, the conveyor's side frames and rails, and (with clutter) objects beside it."""
    half_w = scenario.belt.width_mm / 2
    length = 2 * view_span_x_mm(scenario) + 3000.0
    wall = 4 * length

    def tex(bgr, w_mm, h_mm, mm_px, grain=5.0, blotch=8.0):
        t = textures.flat_texture(rng, max(4, int(h_mm / mm_px)), max(4, int(w_mm / mm_px)), bgr, grain, blotch)
        return np.clip(t.astype(np.float32) * gain, 0, 255).astype(np.uint8)

    def plane(origin, u_dir, v_dir, w_mm, h_mm, bgr, mm_px, **kw) -> Quad:
        t = tex(bgr, w_mm, h_mm, mm_px, **kw)
        th, tw = t.shape[:2]
        return Quad(np.asarray(origin, float), np.asarray(u_dir, float) * (w_mm / tw),
                    np.asarray(v_dir, float) * (h_mm / th), t)

    quads = [
        plane((-wall / 2, 3000.0, FLOOR_Z_MM), (1, 0, 0), (0, -1, 0), wall, 4200.0, (118, 122, 120), 16.0, blotch=14.0),
        plane((-wall / 2, 3000.0, 2600.0), (1, 0, 0), (0, 0, -1), wall, 2600.0 - FLOOR_Z_MM, (178, 182, 176), 16.0),
    ]
    for sgn in (-1.0, 1.0):
        y_out = sgn * (half_w + 45.0)
        quads.append(plane((-length / 2, y_out, RAIL_HEIGHT_MM), (1, 0, 0), (0, 0, -1), length, 320.0,
                           (92, 98, 104), 6.0))
        rail_lo, rail_hi = half_w + 10.0, half_w + 45.0
        quads.append(plane((-length / 2, sgn * rail_hi, RAIL_HEIGHT_MM), (1, 0, 0), (0, -sgn, 0), length,
                           rail_hi - rail_lo, (176, 178, 182), 4.0, grain=3.0))
        quads.append(plane((-length / 2, sgn * rail_lo, RAIL_HEIGHT_MM), (1, 0, 0), (0, 0, -1), length,
                           RAIL_HEIGHT_MM + 5.0, (150, 152, 156), 4.0, grain=3.0))
    n_objects = {"clean": 0, "medium": 2, "hard": 6}[scenario.scene.noise]
    for _ in range(n_objects):
        size = rng.uniform(250, 650, 3)
        sgn = 1.0 if rng.random() < 0.6 else -1.0
        y = sgn * (half_w + 120 + size[1] / 2 + rng.uniform(0, 400))
        centre = np.array([rng.uniform(-1200, 1200), y, FLOOR_Z_MM + size[2] / 2 + rng.uniform(0, 500)])
        colour = str(rng.choice(["kraft", "white", "blue", "printed"]))
        look_rng = np.random.default_rng(int(rng.integers(1 << 31)))
        def face_texture(w: float, h: float, look_rng=look_rng, colour=colour) -> np.ndarray:
            t = textures.cardboard(look_rng, max(8, int(h / 3)), max(8, int(w / 3)), colour)
            return np.clip(t.astype(np.float32) * gain * 0.8, 0, 255).astype(np.uint8)

        quads.extend(box_quads(centre, size, face_texture))
    return quads


class FixedParcels:
    """A parcel "stream" of given parcels only."""

    def __init__(self, parcels: list[Parcel]) -> None:
        self.parcels = list(parcels)

    def parcels_near(self, t_s: float) -> list[Parcel]:
        return list(self.parcels)


class ConveyorSim:
    """The simulated conveyor of one scenario: frames and truth of both cameras on simulated time."""

    def __init__(self, scenario: Scenario, parcels: list[Parcel] | None = None) -> None:
        """`parcels`: a fixed set of parcels (x0_mm = centre at t = 0) instead of the scenario's
        stream, for tests and figures that need a parcel in a known pose."""
        self.scenario = scenario
        self.cameras = make_cameras(scenario)
        ld = np.asarray(scenario.scene.light_dir, dtype=np.float64)
        self.light_dir = ld / np.linalg.norm(ld)
        self.stream = ParcelStream(scenario) if parcels is None else FixedParcels(parcels)
        self._renderers: dict[View, ViewRenderer] = {}
        self._looks: dict[int, ParcelLook] = {}

    @property
    def fps(self) -> float:
        return self.scenario.cameras.fps

    def renderer(self, view: View) -> ViewRenderer:
        if view not in self._renderers:
            self._renderers[view] = ViewRenderer(self.scenario, view, self.cameras[view], self.light_dir)
        return self._renderers[view]

    def parcels_at(self, t_s: float) -> list[tuple[Parcel, np.ndarray, ParcelLook]]:
        speed = self.scenario.belt.speed_mm_s
        near = self.stream.parcels_near(t_s)
        ids = {p.id for p in near}
        for pid in [pid for pid in self._looks if pid not in ids]:
            del self._looks[pid]
        out = []
        for p in near:
            if p.id not in self._looks:
                self._looks[p.id] = ParcelLook(p, self.scenario, self.light_dir)
            out.append((p, p.centre_at(t_s, speed), self._looks[p.id]))
        return out

    def render(self, view: View, index: int) -> tuple[Frame, FrameTruth]:
        """Frame `index` of camera `view` and its ground truth."""
        t = index / self.fps
        parcels = self.parcels_at(t)
        renderer = self.renderer(view)
        color, depth, codes = renderer.render(index, t, parcels)
        camera = self.cameras[view]
        truths = []
        for slot, (parcel, centre, look) in enumerate(parcels):
            pt = parcel_view_truth(parcel, centre, view, camera, codes, slot, look.mark_places, look.worn_places,
                                   renderer.blur_px)
            if pt is not None:
                truths.append(pt)
        frame = Frame(view=view, index=index, timestamp_s=t, color=color, depth_mm=depth, camera=camera)
        return frame, FrameTruth(view, index, t, tuple(truths))
