"""Cartons stacked as a robot finds them in a container, on a pallet or a shelf, seen from the front:
scenes for the colour detector, which must find cartons beyond our belt (issue 16, item 3).

The belt scenarios show a few cartons on one belt under one rig; a detector trained on them alone
learns "brown box on grey belt" and finds almost nothing in a real photo. A stack scene draws every
part at random (domain randomisation): one to four stacks of a few columns and rows of cartons of
one size each, one or two deep, jittered and with gaps in the top rows, or a few cartons close to
the camera; board of any colour, one-colour flexo print with handling marks, full-colour printed
cartons and banded wrap; tape and shipping labels; pallets, racks, a floor and a far wall with
doors, windows and lamps; a camera at any height, distance, turn and field of view; light from
anywhere, gain, colour cast, vignetting, noise, defocus and JPEG.

A label is what the real data sets label: per carton, the vertical face turned most to the camera,
where at least MIN_SEEN of it shows and at least MIN_PX pixels; the smallest rectangle around the
whole face where nearly all of it shows (SEEN_WHOLE), else around the part that shows.

World frame: millimetres, z up from the floor, the stacks' fronts face -y (towards the camera).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.sim import printing, textures
from parcelorient.sim.render import Canvas, Quad, box_quads

MIN_SEEN = 0.4
SEEN_WHOLE = 0.92
MIN_PX = 120
SIZES = ((640, 480), (480, 640), (640, 360), (560, 560), (640, 427))
SATURATED = ((40, 40, 200), (60, 160, 60), (30, 190, 230), (190, 110, 30), (150, 50, 150), (230, 230, 230),
             (40, 120, 240), (20, 20, 20))


@dataclass(frozen=True, slots=True)
class StackScene:
    """One picture (uint8 BGR) and its labels: one 4 x 2 pixel rectangle per carton face."""

    color: np.ndarray
    faces: tuple[np.ndarray, ...]


@dataclass(frozen=True, slots=True, eq=False)
class Carton:
    """One carton of a scene: centre and size (its own x, y, z: width, depth, height; mm), its axes
    in the world (columns), and which of the scene's looks (one per stack) it wears."""

    centre: np.ndarray
    size: np.ndarray
    rotation: np.ndarray
    look: int


def _colour_print(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Full-colour print (fruit or product boxes): a bright ground, big shapes, bands and text."""
    ground = np.empty((h, w, 3), np.float32)
    ground[:] = SATURATED[int(rng.integers(len(SATURATED)))]
    ground += textures.smooth_noise(rng, h, w, max(8.0, min(h, w) / 3), 3) * rng.uniform(5, 30)
    img = np.clip(ground, 0, 255).astype(np.uint8)
    for _ in range(int(rng.integers(2, 8))):
        colour = SATURATED[int(rng.integers(len(SATURATED)))]
        kind = rng.random()
        if kind < 0.4:
            cv2.ellipse(img, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                        (int(rng.uniform(0.05, 0.35) * w) + 1, int(rng.uniform(0.05, 0.35) * h) + 1),
                        float(rng.uniform(0, 180)), 0, 360, colour, -1, cv2.LINE_AA)
        elif kind < 0.7:
            y = int(rng.integers(0, h))
            cv2.rectangle(img, (0, y), (w, y + int(rng.uniform(0.05, 0.3) * h)), colour, -1)
        else:
            scale = rng.uniform(0.4, 2.5) * min(h, w) / 200
            text = "".join(rng.choice(list("ABCDEFGHKMNPRSTUWXYZ0123456789"), int(rng.integers(2, 8))))
            cv2.putText(img, text, (int(rng.integers(0, max(1, w // 2))), int(rng.integers(h // 5, h))),
                        int(rng.choice([cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX])),
                        scale, colour, max(1, int(scale * 2)), cv2.LINE_AA)
    return img.astype(np.float32)


def _banded(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Cartons in printed wrap: two colours in diagonal bands."""
    a, b = (np.array(SATURATED[int(i)], np.float32) for i in rng.integers(len(SATURATED), size=2))
    period, turn = rng.uniform(0.1, 0.4) * min(h, w) + 4, rng.uniform(0, math.pi)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    band = (np.sin((xs * math.cos(turn) + ys * math.sin(turn)) * (2 * math.pi / period)) > 0)[..., None]
    return np.where(band, a, b) + rng.normal(0, 4, (h, w, 1)).astype(np.float32)


class _Looks:
    """The face textures of one stack's cartons: a few looks, each a board colour and a print."""

    def __init__(self, rng: np.random.Generator, px_per_mm: float) -> None:
        self.rng, self.px_per_mm = rng, px_per_mm
        kind = rng.choice(["flexo", "plain", "colour", "banded"], p=[0.55, 0.25, 0.15, 0.05])
        self.kind = str(kind)
        board = printing.BOARDS[str(rng.choice(list(printing.BOARDS)))]
        self.board = tuple(float(c) for c in board) if rng.random() < 0.85 else tuple(
            float(c) for c in SATURATED[int(rng.integers(len(SATURATED)))])
        self.tape, self.label = rng.random() < 0.6, rng.random() < 0.4

    def texture(self, w_mm: float, h_mm: float) -> np.ndarray:
        rng, k = self.rng, self.px_per_mm
        w, h = max(8, int(w_mm * k)), max(8, int(h_mm * k))
        if self.kind == "colour":
            img = _colour_print(rng, h, w)
        elif self.kind == "banded":
            img = _banded(rng, h, w)
        else:
            img = printing.corrugated(rng, h, w, self.board)  # type: ignore[arg-type]
            if self.kind == "flexo" and rng.random() < 0.8:
                style = printing.PrintStyle(mark_px=(25 * k, 150 * k), marks=(0, 2), distractors=(0, 3))
                img, _ = printing.printed_face(rng, h, w, style, board=img)
        tex = np.clip(img, 0, 255).astype(np.uint8)
        if self.tape and rng.random() < 0.7:
            textures.add_tape(tex, rng, k, along_rows=bool(rng.random() < 0.5))
        if self.label and rng.random() < 0.3:
            textures.add_label(tex, rng, k)
        edge = max(1, min(h, w) // 50)  # worn, shadowed edges
        for sl in (np.s_[:edge], np.s_[-edge:], np.s_[:, :edge], np.s_[:, -edge:]):
            tex[sl] = (tex[sl] * rng.uniform(0.6, 0.9)).astype(np.uint8)
        return tex


def _stack(rng: np.random.Generator, x0: float, y0: float, z0: float, look: int) -> tuple[list[Carton], float]:
    """One stack's cartons from x0 along +x, fronts at y0, bottoms at z0; returns them and its width."""
    size = np.array([rng.uniform(220, 650), rng.uniform(200, 550), rng.uniform(140, 450)])
    cols, rows, deep = int(rng.integers(1, 6)), int(rng.integers(1, 7)), int(rng.integers(1, 3))
    gap = rng.uniform(0, 25)
    out = []
    for r in range(rows):
        top = r == rows - 1
        for c in range(cols):
            if top and rows > 1 and rng.random() < 0.3:
                continue
            for d in range(deep):
                jitter = np.array([rng.normal(0, 8), rng.normal(0, 12), 0.0])
                centre = np.array([x0 + (c + 0.5) * (size[0] + gap), y0 + (d + 0.5) * size[1],
                                   z0 + (r + 0.5) * size[2]])
                turn = math.radians(float(rng.normal(0, 1.5)))
                rot = np.array([[math.cos(turn), -math.sin(turn), 0], [math.sin(turn), math.cos(turn), 0], [0, 0, 1]])
                out.append(Carton(centre + jitter, size * rng.uniform(0.985, 1.015, 3), rot, look))
    return out, cols * (size[0] + gap)


def _layout(rng: np.random.Generator) -> list[Carton]:
    """Stacks side by side (on pallets or the floor), or a few cartons alone close to the camera."""
    if rng.random() < 0.2:
        n = int(rng.integers(1, 4))
        cartons = []
        for i in range(n):
            size = np.array([rng.uniform(250, 600), rng.uniform(200, 450), rng.uniform(150, 400)])
            turn = math.radians(float(rng.uniform(-25, 25)))
            rot = np.array([[math.cos(turn), -math.sin(turn), 0], [math.sin(turn), math.cos(turn), 0], [0, 0, 1]])
            cartons.append(Carton(np.array([i * 700.0 + rng.normal(0, 80), rng.normal(0, 150), size[2] / 2]),
                                   size, rot, i))
        return cartons
    cartons, x = [], 0.0
    for k in range(int(rng.integers(1, 5))):
        z0 = 144.0 if rng.random() < 0.5 else 0.0
        stack, width = _stack(rng, x, rng.normal(0, 150), z0, k)
        cartons += stack
        x += width + rng.uniform(0, 500)
    return cartons


def _camera(rng: np.random.Generator, cartons: list[Carton], fill: tuple[float, float] = (0.6, 1.5),
            nearest_mm: float = 600.0, centred: bool = False) -> CameraModel:
    """A camera looking at the cartons' fronts, which span about `fill` of its picture; at a
    random point of them, or at their middle (`centred`)."""
    w, h = SIZES[int(rng.integers(len(SIZES)))]
    hfov = float(rng.uniform(45, 80))
    k = Intrinsics.from_hfov(w, h, hfov)
    lo = np.min([c.centre - c.size / 2 for c in cartons], axis=0)
    hi = np.max([c.centre + c.size / 2 for c in cartons], axis=0)
    target = np.array([rng.uniform(lo[0], hi[0]), lo[1], rng.uniform(lo[2], hi[2])])
    target[0] = 0.5 * (target[0] + 0.5 * (lo[0] + hi[0]))
    if centred:
        target = np.array([0.5 * (lo[0] + hi[0]), lo[1], 0.5 * (lo[2] + hi[2])])
    span = max(hi[0] - lo[0], hi[2] - lo[2]) / rng.uniform(*fill)
    dist = max(nearest_mm, span / (2 * math.tan(math.radians(hfov / 2))))
    yaw, pitch = math.radians(rng.uniform(-40, 40)), math.radians(rng.uniform(-8, 35))
    eye = target + dist * np.array([math.sin(yaw) * math.cos(pitch), -math.cos(yaw) * math.cos(pitch), math.sin(pitch)])
    eye[2] = max(eye[2], 300.0)
    roll = math.radians(rng.normal(0, 3))
    right = (math.cos(yaw) * math.cos(roll), math.sin(yaw), math.sin(roll))
    return CameraModel.look_at(k, eye, target, right_hint=right)


def _dull(rng: np.random.Generator) -> tuple[float, ...]:
    """A floor's or wall's colour: mostly grey, beige or white, now and then a painted one."""
    grey = rng.uniform(50, 220)
    tint = rng.normal(0, 25 if rng.random() < 0.2 else 8, 3)
    return tuple(float(v) for v in np.clip(grey + tint, 0, 255))


def _world(rng: np.random.Generator, cartons: list[Carton]) -> list[Quad]:
    """Floor, far wall with doors, windows and lamps, racks and pallets: what is not a carton."""
    quads = []
    far = float(max(c.centre[1] for c in cartons)) + rng.uniform(800, 8000)
    mm_px = 40.0
    quads.append(Quad(np.array([-20000.0, -20000.0, 0.0]), np.array([mm_px, 0, 0]), np.array([0, mm_px, 0]),
                      textures.flat_texture(rng, 1000, 1000, _dull(rng), 6, 20)))
    wall = textures.flat_texture(rng, 300, 1000, _dull(rng), 4, 15)
    for _ in range(int(rng.integers(2, 12))):  # doors, windows, shelves, lamps
        x, y = int(rng.integers(0, 1000)), int(rng.integers(0, 300))
        colour = (255, 255, 255) if rng.random() < 0.3 else tuple(int(v) for v in rng.uniform(20, 250, 3))
        cv2.rectangle(wall, (x, y), (x + int(rng.integers(5, 100)), y + int(rng.integers(3, 100))), colour, -1)
    quads.append(Quad(np.array([-20000.0, far, 12000.0]), np.array([mm_px, 0, 0]), np.array([0, 0, -mm_px]), wall))
    xs = [c.centre[0] for c in cartons]
    for _ in range(int(rng.integers(0, 4))):  # rack uprights and beams
        paint = SATURATED[int(rng.integers(len(SATURATED)))]
        x_mm = rng.uniform(min(xs) - 1500, max(xs) + 1500)
        y_mm = rng.uniform(-300, far - 200)
        tex = textures.flat_texture(rng, 8, 8, paint, 3, 5)
        quads += box_quads(np.array([x_mm, y_mm, 1500.0]), np.array([80.0, 80.0, 3000.0]), lambda w, h, t=tex: t)
        quads += box_quads(np.array([x_mm + 1400, y_mm, rng.uniform(200, 2500)]), np.array([2800.0, 60.0, 120.0]),
                           lambda w, h, t=tex: t)
    for c in cartons:
        if c.centre[2] - c.size[2] / 2 > 100 and rng.random() < 0.15:  # a pallet under the stack
            wood = textures.flat_texture(rng, 36, 120, tuple(rng.uniform(80, 190) * np.array([0.55, 0.8, 1.0])), 8, 12)
            for gap in range(10, 120, 40):
                wood[14:36, gap:gap + 22] = (wood[14:36, gap:gap + 22] * 0.25).astype(np.uint8)
            quads += box_quads(np.array([c.centre[0], c.centre[1], 72.0]), np.array([c.size[0] * 1.1, c.size[1], 140]),
                               lambda w, h, t=wood: t)
    return quads


def _finish(rng: np.random.Generator, color: np.ndarray) -> np.ndarray:
    """The camera's look: gain, colour cast, vignetting, defocus, noise, JPEG."""
    h, w = color.shape[:2]
    img = color.astype(np.float32) * rng.uniform(0.55, 1.35) * rng.uniform(0.88, 1.12, 3).astype(np.float32)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xs - w / 2) ** 2 + (ys - h / 2) ** 2) / (w * w / 4 + h * h / 4)
    img *= (1 - rng.uniform(0, 0.45) * r2)[..., None]
    if rng.random() < 0.4:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.5, 1.8))
    img += rng.normal(0, rng.uniform(1, 8), img.shape).astype(np.float32)
    out = np.clip(img, 0, 255).astype(np.uint8)
    ok, jpg = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(35, 96))])
    decoded = cv2.imdecode(jpg, cv2.IMREAD_COLOR) if ok else None
    return out if decoded is None else decoded


def _front(carton: Carton, camera: CameraModel) -> int:
    """Which of box_quads' four vertical faces (+x, -x, +y, -y) turns most to the camera."""
    r, half = carton.rotation, carton.size / 2
    scores = []
    for k, n in enumerate((r[:, 0], -r[:, 0], r[:, 1], -r[:, 1])):
        centre = carton.centre + n * half[k // 2]
        to_cam = camera.centre_mm - centre
        scores.append(float(n @ to_cam) / float(np.linalg.norm(to_cam)))
    return int(np.argmax(scores))


def _label(canvas: Canvas, quad: Quad, code: int) -> np.ndarray | None:
    h, w = quad.texture.shape[:2]
    corners = np.array([quad.origin, quad.origin + w * quad.axis_u, quad.origin + w * quad.axis_u + h * quad.axis_v,
                        quad.origin + h * quad.axis_v])
    uv = canvas.project_poly(corners)
    if uv is None:
        return None
    k = canvas.camera.intrinsics
    frame = np.array([[0, 0], [k.width, 0], [k.width, k.height], [0, k.height]], np.float32)
    area, inside = cv2.intersectConvexConvex(cv2.convexHull(uv.astype(np.float32)), frame)
    seen = canvas.codes == code
    count = int(seen.sum())
    if inside is None or area < MIN_PX or count < MIN_PX or count < MIN_SEEN * area:
        return None
    points = inside.reshape(-1, 2) if count >= SEEN_WHOLE * area else cv2.findNonZero(seen.astype(np.uint8))
    return cv2.boxPoints(cv2.minAreaRect(points.astype(np.float32))).astype(np.float64)


def stack_scene(rng: np.random.Generator) -> StackScene:
    """One random scene of stacked cartons and its labels (see the module docstring)."""
    cartons = _layout(rng)
    camera = _camera(rng, cartons)
    return render(cartons, camera, rng, _world(rng, cartons))


def close_up(rng: np.random.Generator) -> StackScene:
    """A scene as above, photographed close to one carton of its front row, which fills half or
    more of the picture (as one photographs a carton, or a robot's camera sees the next one)."""
    cartons = _layout(rng)
    front = min(c.centre[1] - c.size[1] / 2 for c in cartons)
    row = [c for c in cartons if c.centre[1] - c.size[1] / 2 < front + 50.0]
    camera = _camera(rng, [row[int(rng.integers(len(row)))]], fill=(0.45, 0.9), nearest_mm=250.0,
                     centred=True)
    return render(cartons, camera, rng, _world(rng, cartons))


def render(cartons: list[Carton], camera: CameraModel, rng: np.random.Generator,
           world: list[Quad] | None = None) -> StackScene:
    """The picture of `cartons` (over `world`: floor, wall, racks) and their labels."""
    k = camera.intrinsics
    dist = float(np.linalg.norm(camera.centre_mm - np.mean([c.centre for c in cartons], axis=0)))
    px_per_mm = float(np.clip(1.3 * k.fx / dist, 0.25, 2.0))
    looks = {c.look: _Looks(rng, px_per_mm) for c in cartons}
    light = np.array([rng.uniform(-1, 1), rng.uniform(-1, 0.3), rng.uniform(0.3, 1.5)])
    light /= np.linalg.norm(light)
    ambient = rng.uniform(0.35, 0.75)
    size = (k.height, k.width)
    canvas = Canvas(camera, np.zeros((*size, 3), np.uint8), np.full(size, np.inf, np.float32), np.zeros(size, np.int32))
    for quad in world or []:
        canvas.draw(quad, 0)
    fronts = []
    for i, c in enumerate(cartons):
        look, front = looks[c.look], _front(c, camera)
        faces = box_quads(c.centre, c.size, look.texture, c.rotation)
        tint = rng.uniform(0.9, 1.1)
        for f, quad in enumerate(faces):
            n = np.cross(quad.axis_u, quad.axis_v)
            n = -n / np.linalg.norm(n)  # box_quads' texture axes turn against the outward normal
            if float(n @ (camera.centre_mm - quad.origin)) <= 0:
                continue  # turned away: hidden behind the carton's own front
            shade = tint * (ambient + (1 - ambient) * max(0.0, float(n @ light)))
            lit = np.clip(quad.texture.astype(np.float32) * shade, 0, 255).astype(np.uint8)
            canvas.draw(Quad(quad.origin, quad.axis_u, quad.axis_v, lit), 1 + 6 * i + f)
        fronts.append((faces[front], 1 + 6 * i + front))
    labels = [box for quad, code in fronts if (box := _label(canvas, quad, code)) is not None]
    return StackScene(_finish(rng, canvas.color), tuple(labels))
