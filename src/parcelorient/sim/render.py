"""A small z-buffered renderer of textured planar quads, made for the conveyor scene.

Each quad is a texture laid on a plane; its image is the plane's homography (texture pixels ->
image), so one cv2.warpPerspective per visible face draws it with exact perspective, and its depth
comes from the plane equation (1/Z is affine in the pixel coordinates). The static world (floor,
wall, conveyor frame, rails, objects beside the belt) is drawn once; each frame then copies it,
lays the moving belt texture, casts parcel shadows on the belt, draws the parcels, blurs what moves
during the exposure, and adds sensor and stereo-depth noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.camera import CameraModel

CODE_STATIC = 0
CODE_BELT = 1
CODE_PARCEL0 = 2  # parcel slot k, face f -> CODE_PARCEL0 + 6 k + f
NEAR_MM = 60.0


@dataclass(frozen=True, slots=True, eq=False)
class Quad:
    """A textured rectangle: texture pixel (s, t) lies at origin + s * axis_u + t * axis_v (mm).
    `bulge_mm`: its middle stands out this far towards the camera (< 0: sags in), falling to
    zero at its edges as (1 - a^2)(1 - b^2) over its texture coordinates a, b in [-1, 1]."""

    origin: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    texture: np.ndarray
    bulge_mm: float = 0.0


@dataclass(frozen=True, slots=True)
class DepthModel:
    """Stereo depth errors like a RealSense D4xx: RMS error growing with the square of distance
    (sigma = z^2 * subpixel / (focal * baseline)), invalid bands left of near objects (the part one
    imager cannot see), and the working range; and, off by default, a bias, pixels along depth
    edges that fly between the two surfaces, and holes (parcelorient.sim.scenario.DepthSpec)."""

    baseline_mm: float = 50.0
    focal_px: float = 640.0
    subpixel: float = 0.08
    min_mm: float = 280.0
    max_mm: float = 6000.0
    jump_mm: float = 40.0
    bias_mm: float = 0.0
    flying_pixels: float = 0.0
    holes: float = 0.0

    def sigma_per_mm2(self) -> float:
        return self.subpixel / (self.focal_px * self.baseline_mm)


def _clip_near(pts: np.ndarray, near: float) -> np.ndarray:
    """Clip a convex polygon (N x 3, camera frame) to Z >= near (Sutherland-Hodgman, one plane)."""
    out = []
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


class Canvas:
    """Colour, depth and code buffers of one frame being drawn, and the quad-drawing primitive."""

    def __init__(self, camera: CameraModel, color: np.ndarray, depth: np.ndarray, codes: np.ndarray) -> None:
        self.camera = camera
        self.color, self.depth, self.codes = color, depth, codes
        self.drawn: tuple[int, int, int, int] | None = None  # bounding rect of everything drawn so far
        k = camera.intrinsics
        self._xn = ((np.arange(k.width, dtype=np.float32) - k.cx) / k.fx)[None, :]
        self._yn = ((np.arange(k.height, dtype=np.float32) - k.cy) / k.fy)[:, None]

    def project_poly(self, pts_belt: np.ndarray) -> np.ndarray | None:
        """Image polygon of a convex belt-frame polygon, clipped in front of the camera."""
        cam = self.camera
        pc = _clip_near(cam.to_camera(pts_belt), NEAR_MM)
        if len(pc) < 3:
            return None
        k = cam.intrinsics
        return np.stack([k.fx * pc[:, 0] / pc[:, 2] + k.cx, k.fy * pc[:, 1] / pc[:, 2] + k.cy], axis=1)

    def roi_of(self, uv: np.ndarray) -> tuple[int, int, int, int] | None:
        k = self.camera.intrinsics
        x0, y0 = max(0, int(np.floor(uv[:, 0].min()))), max(0, int(np.floor(uv[:, 1].min())))
        x1, y1 = min(k.width, int(np.ceil(uv[:, 0].max())) + 1), min(k.height, int(np.ceil(uv[:, 1].max())) + 1)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def homography(self, quad: Quad) -> np.ndarray:
        """3x3 map from the quad's texture pixels to image pixels."""
        r, c = self.camera.rotation, self.camera.centre_mm
        cols = np.stack([r @ quad.axis_u, r @ quad.axis_v, r @ (quad.origin - c)], axis=1)
        return self.camera.intrinsics.matrix @ cols

    def plane_depth(self, quad: Quad, roi: tuple[int, int, int, int]) -> np.ndarray:
        """Depth along the optical axis of the quad's plane over an image ROI (float32)."""
        r, c = self.camera.rotation, self.camera.centre_mm
        n = r @ np.cross(quad.axis_u, quad.axis_v)
        d = float(n @ (r @ (quad.origin - c)))
        x0, y0, x1, y1 = roi
        denom = np.float32(n[0]) * self._xn[:, x0:x1] + np.float32(n[1]) * self._yn[y0:y1] + np.float32(n[2])
        with np.errstate(divide="ignore"):
            return np.float32(d) / denom

    def _bulged(self, z: np.ndarray, quad: Quad, to_texture: np.ndarray) -> np.ndarray:
        """The quad's plane depth `z` over its ROI (whose pixels `to_texture` maps to texture
        pixels) moved towards the camera by its bulge (along the optical axis, by the share of
        the bulge the plane's normal has there: the pixel stays, its depth changes)."""
        h, w = quad.texture.shape[:2]
        ys, xs = np.mgrid[0:z.shape[0], 0:z.shape[1]].astype(np.float32)
        st = cv2.perspectiveTransform(np.dstack([xs, ys]), to_texture)
        a = np.clip(2 * st[..., 0] / w - 1, -1, 1)
        b = np.clip(2 * st[..., 1] / h - 1, -1, 1)
        normal = self.camera.rotation @ np.cross(quad.axis_u, quad.axis_v)
        towards = abs(float(normal[2])) / float(np.linalg.norm(normal))
        return (z - np.float32(quad.bulge_mm * towards) * (1 - a * a) * (1 - b * b)).astype(np.float32)

    def draw(self, quad: Quad, code: int) -> None:
        h, w = quad.texture.shape[:2]
        corners = np.array([quad.origin, quad.origin + w * quad.axis_u,
                            quad.origin + w * quad.axis_u + h * quad.axis_v, quad.origin + h * quad.axis_v])
        uv = self.project_poly(corners)
        if uv is None:
            return
        roi = self.roi_of(uv)
        if roi is None:
            return
        x0, y0, x1, y1 = roi
        shift = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1]], dtype=np.float64)
        warped = cv2.warpPerspective(quad.texture, shift @ self.homography(quad), (x1 - x0, y1 - y0),
                                     flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round((uv - (x0, y0)) * 16).astype(np.int32), 255, cv2.LINE_8, 4)
        z = self.plane_depth(quad, roi)
        if quad.bulge_mm:
            z = self._bulged(z, quad, np.linalg.inv(shift @ self.homography(quad)))
        zroi = self.depth[y0:y1, x0:x1]
        nearer = cv2.compare(z, zroi, cv2.CMP_LT)  # NaN/negative depths compare false or lie behind
        cv2.bitwise_and(mask, nearer, dst=mask)
        in_front = cv2.compare(z, 0.0, cv2.CMP_GT)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
        cv2.bitwise_and(mask, in_front, dst=mask)
        cv2.copyTo(warped, mask, self.color[y0:y1, x0:x1])
        cv2.copyTo(z, mask, zroi)
        self.codes[y0:y1, x0:x1][mask > 0] = code
        d = self.drawn
        self.drawn = roi if d is None else (min(d[0], x0), min(d[1], y0), max(d[2], x1), max(d[3], y1))


def box_quads(centre: np.ndarray, size: np.ndarray, texture_for, rotation: np.ndarray | None = None) -> list[Quad]:
    """The six faces of a box as quads (texture_for(face_w_mm, face_h_mm) -> image): `size`
    along its own axes, turned by `rotation` (its axes in the belt frame, as columns; None: the
    belt's own)."""
    quads = []
    half = np.asarray(size, dtype=np.float64) / 2
    ex, ey, ez = np.eye(3)
    r = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    for n0, up0 in ((ex, ez), (-ex, ez), (ey, ez), (-ey, ez), (ez, ey), (-ez, ey)):
        n, up = r @ n0, r @ up0
        half_n = float(np.abs(n0) @ half)
        right = np.cross(up, n)
        hw, hh = float(np.abs(np.cross(up0, n0)) @ half), float(np.abs(up0) @ half)
        tex = texture_for(2 * hw, 2 * hh)
        th, tw = tex.shape[:2]
        fc = centre + n * half_n
        quads.append(Quad(fc - right * hw + up * hh, right * (2 * hw / tw), -up * (2 * hh / th), tex))
    return quads


class NoiseBank:
    """Pre-drawn noise images, read through random windows, so each frame's noise costs two adds."""

    PAD = 32

    def __init__(self, rng: np.random.Generator, height: int, width: int, sigma: float, count: int = 3) -> None:
        shape = (height + self.PAD, width + self.PAD)
        self.h, self.w = height, width
        self._colour = []
        for _ in range(count):
            n = rng.normal(0.0, sigma, shape + (3,)).astype(np.float32)
            self._colour.append((np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8)))
        self._unit = [rng.standard_normal(shape).astype(np.float32) for _ in range(count)]

    def _window(self, rng: np.random.Generator) -> tuple[int, int, int]:
        return int(rng.integers(len(self._unit))), int(rng.integers(self.PAD)), int(rng.integers(self.PAD))

    def add_colour(self, img: np.ndarray, rng: np.random.Generator) -> None:
        k, dy, dx = self._window(rng)
        pos, neg = self._colour[k]
        cv2.add(img, pos[dy:dy + self.h, dx:dx + self.w], dst=img)
        cv2.subtract(img, neg[dy:dy + self.h, dx:dx + self.w], dst=img)

    def unit(self, rng: np.random.Generator) -> np.ndarray:
        k, dy, dx = self._window(rng)
        return self._unit[k][dy:dy + self.h, dx:dx + self.w]


def motion_blur(img: np.ndarray, length_px: int, static_img: np.ndarray, codes: np.ndarray) -> None:
    """Blur along the image rows (the belt's running direction in both cameras) by the distance
    the belt moves during the exposure, then restore the still background."""
    if length_px < 2:
        return
    blurred = cv2.blur(img, (length_px, 1))
    still = cv2.compare(codes, CODE_STATIC, cv2.CMP_EQ)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
    cv2.copyTo(static_img, still, blurred)
    img[...] = blurred


def stereo_depth(z: np.ndarray, unit_noise: np.ndarray, model: DepthModel, band_px: int,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """Turn exact depth (float32 mm) into a RealSense-like z16 image (uint16 mm, 0 = no data);
    `unit_noise` is standard normal noise of the same shape (with the IR pattern's speckle in it
    where the scenario has one); `rng` draws the flying pixels and the holes (none without)."""
    seen = _flying_pixels(z, model, rng) if rng is not None and model.flying_pixels > 0 else z
    sigma = cv2.multiply(seen, seen, scale=model.sigma_per_mm2())
    noisy = cv2.add(seen, cv2.multiply(sigma, unit_noise))
    if model.bias_mm:
        noisy = cv2.add(noisy, model.bias_mm)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
    invalid = cv2.bitwise_not(cv2.inRange(z, model.min_mm, model.max_mm))
    if band_px >= 2:
        # the left imager's view is the reference: just left of a nearer surface it sees the far one
        # the right imager cannot, so the matcher gives up there.
        kernel = np.ones((1, band_px), np.uint8)
        nearest_right = cv2.erode(z, kernel, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
        jump = cv2.compare(cv2.subtract(z, nearest_right), model.jump_mm, cv2.CMP_GT)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
        cv2.bitwise_or(invalid, jump, dst=invalid)
    if rng is not None and model.holes > 0:
        cv2.bitwise_or(invalid, _holes(z.shape, model.holes, rng), dst=invalid)
    out = np.clip(noisy, 0, None).astype(np.uint16)  # truncation = z16 quantisation
    cv2.subtract(out, out, dst=out, mask=invalid)  # no data there
    return out


def _flying_pixels(z: np.ndarray, model: DepthModel, rng: np.random.Generator) -> np.ndarray:
    """`z` with a share `model.flying_pixels` of the pixels along depth edges (a step over
    `model.jump_mm` within the 3 x 3 around them) put somewhere between the two surfaces."""
    far = cv2.dilate(np.where(np.isfinite(z), z, 0).astype(np.float32), np.ones((3, 3), np.uint8))
    near = cv2.erode(z, np.ones((3, 3), np.uint8))
    edge = (far - near > model.jump_mm) & (far < model.max_mm)
    fly = edge & (rng.random(z.shape, dtype=np.float32) < model.flying_pixels)
    out = z.copy()
    out[fly] = near[fly] + rng.random(int(np.count_nonzero(fly)), dtype=np.float32) * (far[fly] - near[fly])
    return out


def _holes(shape: tuple[int, ...], share: float, rng: np.random.Generator) -> np.ndarray:
    """A mask (uint8, 255 = no data) of blobs about 24 pixels across covering about `share` of
    the image: the highest `share` of a smooth random field."""
    h, w = shape[:2]
    field = cv2.resize(rng.standard_normal((h // 24 + 2, w // 24 + 2)).astype(np.float32), (w, h),
                       interpolation=cv2.INTER_CUBIC)
    level = float(np.quantile(field[::4, ::4], 1.0 - share))
    return cv2.compare(field, level, cv2.CMP_GT)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2


def rolling_shutter(img: np.ndarray, depth: np.ndarray, codes: np.ndarray, static_img: np.ndarray,
                    shift_px_mm: np.ndarray) -> None:
    """Lean what moves in the colour image (in place) as a rolling shutter does: row v is read
    later by its share of the readout, by when the belt has moved on. `shift_px_mm`: (rows,)
    how far along the rows (+u, downstream) each row's content lies, in pixels x mm of depth
    (a point at depth z moves shift / z pixels); the still world stays as it is."""
    h, w = codes.shape
    xs = np.arange(w, dtype=np.float32)[None, :]
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 1e9).astype(np.float32)
    map_x = xs - shift_px_mm.astype(np.float32)[:, None] / z
    map_y = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    leaned = cv2.remap(img, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    still = cv2.compare(codes, CODE_STATIC, cv2.CMP_EQ)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
    cv2.copyTo(static_img, still, leaned)
    img[...] = leaned
