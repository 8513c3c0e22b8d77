"""A simulated parcel's look: its six shaded face textures with tape, label and marks, and the
quads the renderer draws for it (its faces, worn edges' bevels, a cable over it, open flaps)."""

from __future__ import annotations

import math

import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.sim import printing, textures
from parcelorient.sim.render import Quad, box_quads
from parcelorient.sim.scenario import Scenario
from parcelorient.sim.scene import CABLE_WIDTH_MM, FACE_NAMES, MarkPlaces, Parcel

LIGHT = {  # global gain, sensor noise sigma (8-bit levels), ambient share
    "dim": (0.55, 6.0, 0.50),
    "normal": (0.85, 3.5, 0.45),
    "bright": (1.08, 2.2, 0.40),
}
PARCEL_PX_PER_MM = 1.1


class ParcelLook:
    """A parcel's six shaded face textures and where its marks are printed (made once per parcel)."""

    def __init__(self, parcel: Parcel, scenario: Scenario, light_dir: np.ndarray) -> None:
        rng = np.random.default_rng([scenario.seed, 7, parcel.id])
        gain, _, ambient = LIGHT[scenario.scene.light]
        self.textures: dict[str, np.ndarray] = {}
        self.mark_places: MarkPlaces = {}
        self.worn_places: MarkPlaces = {}  # marks less than LEGIBLE seen
        label_face = str(rng.choice(["+z", "+y", "-y", "+x"]))
        spec = scenario.print
        real = spec.style == "real"
        for face in FACE_NAMES:
            n, _, _, hw, hh = parcel.face_in_belt(face)
            w, h = max(8, int(2 * hw * PARCEL_PX_PER_MM)), max(8, int(2 * hh * PARCEL_PX_PER_MM))
            tex = (np.clip(printing.corrugated(rng, h, w, textures.BASE_BGR[parcel.colour]), 0, 255).astype(np.uint8)
                   if real else textures.cardboard(rng, h, w, parcel.colour))
            if face == "+z" or face in ("+x", "-x"):
                textures.add_tape(tex, rng, PARCEL_PX_PER_MM, along_rows=face != "+z")
            if face == label_face and rng.random() < 0.7:
                textures.add_label(tex, rng, PARCEL_PX_PER_MM)
            if real:  # printed after the tape and label, which so never hide a mark the truth counts
                marked = face in parcel.marked_faces
                style = printing.PrintStyle(
                    mark_px=(spec.mark_mm[0] * PARCEL_PX_PER_MM, spec.mark_mm[1] * PARCEL_PX_PER_MM),
                    marks=spec.marks if marked else (0, 0), panel=spec.panel, distractors=spec.distractors,
                    cover=spec.cover, up_deg=90.0, inks=spec.inks, contrast=spec.contrast, wear=spec.wear)
                printed, marks = printing.printed_face(rng, h, w, style, board=tex)
                tex = np.clip(printed, 0, 255).astype(np.uint8)
                legible = [m for m in marks if m.visible >= printing.LEGIBLE]
                worn = [m for m in marks if 0.0 < m.visible < printing.LEGIBLE]
                for places, these in ((self.mark_places, legible), (self.worn_places, worn)):
                    if marked and these:
                        places[face] = [(m.centre[0] / w, m.centre[1] / h, m.side / min(w, h)) for m in these]
            elif face in parcel.marked_faces:
                cu, cv, side = textures.add_mark(tex, PARCEL_PX_PER_MM, parcel.colour, rng)
                self.mark_places[face] = [(cu / w, cv / h, side / min(w, h))]
            shade = gain * (ambient + (1 - ambient) * max(0.0, float(n @ light_dir)))
            self.textures[face] = np.clip(tex.astype(np.float32) * shade, 0, 255).astype(np.uint8)
        cartons = scenario.cartons
        worn = self.textures[parcel.top_face].reshape(-1, 3).mean(axis=0) * 0.55  # worn edges are darker
        bevel = textures.flat_texture(rng, 4, 64, tuple(float(c) for c in worn), 6.0, 4.0) if cartons.edge_mm else None
        self._quads = _face_quads(parcel, self.textures, cartons.edge_mm, bevel)
        self._cable: list[Quad] = []
        if parcel.cable is not None:
            cable = textures.flat_texture(rng, 8, 64, (34.0 * gain, 34.0 * gain, 38.0 * gain), 4.0, 2.0)
            self._cable = _cable_quads(parcel, cable)
        if parcel.flaps_deg is not None:  # drawn like the cable: seen from either side
            self._cable += _flap_quads(parcel, self.textures[parcel.top_face])

    def quads(self, parcel: Parcel, centre: np.ndarray, camera: CameraModel) -> list[tuple[int, Quad]]:
        """(face index, quad) of the faces turned towards the camera; a bevel, a cable or an
        open flap on the top counts as the top face."""
        top = FACE_NAMES.index(parcel.top_face)
        out = []
        for f, quad, normal in self._quads:
            quad = Quad(quad.origin + centre, quad.axis_u, quad.axis_v, quad.texture, quad.bulge_mm)
            middle = quad.origin + (quad.axis_u * quad.texture.shape[1] + quad.axis_v * quad.texture.shape[0]) / 2
            if normal @ (camera.centre_mm - middle) > 0:
                out.append((f, quad))
        for quad in self._cable:
            out.append((top, Quad(quad.origin + centre, quad.axis_u, quad.axis_v, quad.texture)))
        return out


def _face_quads(parcel: Parcel, faces: dict[str, np.ndarray], edge_mm: float,
                bevel: np.ndarray | None) -> list[tuple[int, Quad, np.ndarray]]:
    """(face index, quad, outward normal) of the parcel's faces and their bevels, about its
    centre at the origin: the top face inset by `edge_mm` on every side, the faces beside it
    trimmed by as much along their edge with it, and a 45-degree bevel (texture `bevel`, given
    exactly when edge_mm > 0) between them."""
    top = parcel.top_face
    nt = parcel.face_in_belt(top)[0]
    out: list[tuple[int, Quad, np.ndarray]] = []
    for f, face in enumerate(FACE_NAMES):
        n, right, up, hw, hh = parcel.face_in_belt(face)
        tex = faces[face]
        th, tw = tex.shape[:2]
        fc = parcel.face_centre(face, np.zeros(3))
        left, right_e, top_e, bottom_e = 0.0, 0.0, 0.0, 0.0  # mm trimmed off each edge
        if face == top:
            left = right_e = top_e = bottom_e = edge_mm
        elif abs(float(n @ nt)) < 0.5:
            top_e, bottom_e = (edge_mm, 0.0) if up @ nt > 0.5 else (0.0, edge_mm) if up @ nt < -0.5 else (0.0, 0.0)
            right_e, left = (edge_mm, 0.0) if right @ nt > 0.5 else (0.0, edge_mm) if right @ nt < -0.5 else (0.0, 0.0)
        origin = fc - right * (hw - left) + up * (hh - top_e)
        out.append((f, Quad(origin, right * ((2 * hw - left - right_e) / tw), -up * ((2 * hh - top_e - bottom_e) / th),
                            tex, parcel.bulge_mm if face == top else 0.0), n))
    if bevel is not None:
        _, right, up, hw, hh = parcel.face_in_belt(top)
        fc = parcel.face_centre(top, np.zeros(3))
        bh, bw = bevel.shape[:2]
        for along, across, half_along, half_across in ((right, up, hw, hh), (up, right, hh, hw)):
            for sgn in (1.0, -1.0):
                o = sgn * across
                inner = fc + o * (half_across - edge_mm) - along * (half_along - edge_mm)
                out.append((FACE_NAMES.index(top), Quad(inner, along * (2 * (half_along - edge_mm) / bw),
                                                        (o - nt) * (edge_mm / bh), bevel), (o + nt) / math.sqrt(2)))
    return out


def _cable_quads(parcel: Parcel, texture: np.ndarray) -> list[Quad]:
    """A cable (CABLE_WIDTH_MM wide, 10 mm thick) lying across the parcel's top, about its centre at
    the origin, along the chord of the top face through its offset at its angle."""
    if parcel.cable is None:
        return []
    u, v, angle = parcel.cable
    nt, right, up, hw, hh = parcel.face_in_belt(parcel.top_face)
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    ends = [t for lo, hi, p, d in ((-hw, hw, u, c), (-hh, hh, v, s)) if abs(d) > 1e-6
            for t in sorted(((lo - p) / d, (hi - p) / d))]
    t0 = max(ends[0::2])
    t1 = min(ends[1::2])
    mid = (t0 + t1) / 2
    d = c * right + s * up
    centre = parcel.face_centre(parcel.top_face, np.zeros(3)) + right * (u + mid * c) + up * (v + mid * s) \
        + nt * (5.0 + max(parcel.bulge_mm, 0.0))
    rotation = np.column_stack([d, np.cross(nt, d), nt])
    return box_quads(centre, np.array([t1 - t0, CABLE_WIDTH_MM, 10.0]), lambda w, h: texture, rotation)


def _flap_quads(parcel: Parcel, top_texture: np.ndarray) -> list[Quad]:
    """The two outer top flaps of an open carton, about its centre at the origin: hinged along
    the top face's long edges, each half the top's width deep, turned up from flat outward by
    its angle (parcel.flaps_deg), printed like the top."""
    assert parcel.flaps_deg is not None, "only an open carton has open flaps"
    nt, right, up, hw, hh = parcel.face_in_belt(parcel.top_face)
    along, across, half_along, half_across = (right, up, hw, hh) if hw >= hh else (up, right, hh, hw)
    fc = parcel.face_centre(parcel.top_face, np.zeros(3))
    th, tw = top_texture.shape[:2]
    out = []
    for sgn, angle in zip((1.0, -1.0), parcel.flaps_deg, strict=True):
        a = math.radians(angle)
        outward = sgn * across * math.cos(a) + nt * math.sin(a)
        hinge = fc + sgn * across * half_across - along * half_along
        out.append(Quad(hinge, along * (2 * half_along / tw), outward * (half_across / (th / 2)),
                        top_texture[: th // 2]))
    return out
