"""Labelled real RGB-D frames: detection, angle and size on real depth, through the camera stage
the line runs (the top camera's, default method).

A dataset folder holds `rgbd.json`, paths in it relative to that file:
    {"frames": [{"name": "grabber_1",
                 "color": "...png", "depth": "...png",          # 16-bit depth in mm, aligned to colour
                 "intrinsics": {"width", "height", "fx", "fy", "cx", "cy"}   # or "intrinsics_file": a JSON of them
                 "pose": [[...] x 4],   # optional: 4 x 4 camera-to-belt, metres (none: the belt plane is fitted)
                 "belt_axis_deg": 0.0,  # the running direction in the image, for the fitted plane
                 "plane_region": [[u, v], ...],   # optional: where the plane is fitted (default: a band
                                                  # along the running direction, as `calibrate --plane`)
                 "faces": [{"corners": [[u, v], ...], "size_mm": [L, W, H] or null}, ...],
                 "ignore": [[[u, v], ...], ...]}]}   # optional: regions to judge nothing in
`faces` are the parcels' top faces (4 corners; more where the image's edge cuts one, which is
labelled as far as it shows), as the top camera is to outline them.

Or, as datasets are often laid out, a folder with `camera.json` (the intrinsics as above, and
optionally "pose"), `images/NAME.png|jpg` with `depth/NAME.png` beside them, YOLO-OBB top faces in
`labels/NAME.txt` (`class x1 y1 ... x4 y4`, normalised) and optionally `sizes.csv`
(`file,index,length_mm,width_mm,height_mm`: the index-th label line of that image).

Judged, per labelled face, by the overlap of the detections' face outlines with it (each share of
the smaller, counted in pixels):
    separated  one detection covers at least half of it and lies mostly (half) on it alone;
    merged     a detection covers half of it and half of another labelled face too;
    split      two or more detections lie mostly on it;
    missed     none of these;
and a detection lying mostly on no labelled face and covering half of none is false, unless it
lies mostly in an `ignore` region (a parcel showing no top face, a sliver at the image's edge). For the
separated ones wholly in view: the angle of the top face's long edge on the belt plane, and its
length, width and height, against the labelled corners lifted onto the face's plane in depth (and
`size_mm` where labelled, which is preferred for the size).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from parcelorient.belt_plane import band_region, fit_belt_plane, pose_from_plane, region_points
from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.config import Config
from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.metrics import WITHIN_DEG, angle_error_deg
from parcelorient.line.fuse import SQUARE_RATIO
from parcelorient.observe import CameraStage
from parcelorient.pose_matrix import camera_pose
from parcelorient.types import Frame, View

MOSTLY = 0.5


@dataclass(frozen=True, slots=True, eq=False)
class RgbdFrame:
    name: str
    color: np.ndarray
    depth_mm: np.ndarray
    intrinsics: Intrinsics
    pose: np.ndarray | None  # 4 x 4 camera-to-belt, metres
    belt_axis_deg: float
    faces: tuple[np.ndarray, ...]  # N x 2 image corners each (4 for a face wholly in view)
    sizes_mm: tuple[tuple[float, float, float] | None, ...]
    ignore: tuple[np.ndarray, ...] = ()
    plane_region: np.ndarray | None = None  # polygon (pixels) the belt plane is fitted in, where no pose is given


def read_dataset(folder: Path) -> list[RgbdFrame]:
    """The frames of an RGB-D dataset folder, from its rgbd.json or its camera.json layout."""
    if (folder / "rgbd.json").exists():
        return read_manifest(folder / "rgbd.json")
    return read_layout(folder)


def read_layout(folder: Path) -> list[RgbdFrame]:
    """camera.json + images/ + depth/ + labels/ (+ sizes.csv) as rgbd.json frames (module docstring)."""
    from parcelorient.evaluate.dataset import IMAGE_SUFFIXES, read_yolo_obb

    try:
        camera = json.loads((folder / "camera.json").read_text(encoding="utf-8"))
        sizes = _sizes_csv(folder / "sizes.csv")
        frames = []
        for image in sorted(p for p in (folder / "images").iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            label = folder / "labels" / f"{image.stem}.txt"
            faces = read_yolo_obb(label, int(camera["width"]), int(camera["height"])) if label.exists() else []
            frames.append({"name": image.stem, "color": f"images/{image.name}", "depth": f"depth/{image.stem}.png",
                           "intrinsics": camera, "pose": camera.get("pose"),
                           "faces": [{"corners": f.tolist(), "size_mm": sizes.get((image.name, i))}
                                     for i, f in enumerate(faces)]})
        return [_frame(folder, f) for f in frames]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise EvaluationError(f"{folder}: {e!s:.200}; an RGB-D dataset needs camera.json, images/, depth/ and "
                              "labels/ (or an rgbd.json): see docs/EVALUATION.md") from None


def _sizes_csv(path: Path) -> dict[tuple[str, int], list[float]]:
    if not path.exists():
        return {}
    with path.open(newline="") as f:
        return {(row["file"], int(row["index"])): [float(row[k]) for k in ("length_mm", "width_mm", "height_mm")]
                for row in csv.DictReader(f)}


def read_manifest(path: Path) -> list[RgbdFrame]:
    """The frames an rgbd.json lists (module docstring); EvaluationError saying what is wrong."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return [_frame(path.parent, f) for f in data["frames"]]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise EvaluationError(f"{path}: {e!s:.200}; see docs/EVALUATION.md for the rgbd.json format") from None


def _frame(folder: Path, f: dict) -> RgbdFrame:
    color = cv2.imread(str(folder / f["color"]), cv2.IMREAD_COLOR)
    depth = cv2.imread(str(folder / f["depth"]), cv2.IMREAD_UNCHANGED)
    if color is None or depth is None or depth.dtype != np.uint16 or depth.shape != color.shape[:2]:
        raise ValueError(f"frame {f.get('name')}: a colour image and a 16-bit depth image of its size are needed")
    k = f["intrinsics"] if "intrinsics" in f else json.loads((folder / f["intrinsics_file"]).read_text())
    faces = tuple(np.asarray(face["corners"], np.float64).reshape(-1, 2) for face in f["faces"])
    sizes = tuple(None if face.get("size_mm") is None else tuple(map(float, face["size_mm"])) for face in f["faces"])
    pose = None if f.get("pose") is None else np.asarray(f["pose"], np.float64).reshape(4, 4)
    ignore = tuple(np.asarray(p, np.float64).reshape(-1, 2) for p in f.get("ignore", []))
    region = None if f.get("plane_region") is None else np.asarray(f["plane_region"], np.float64).reshape(-1, 2)
    if region is not None and len(region) < 3:
        raise ValueError(f"frame {f.get('name')}: plane_region needs 3 corners or more, got {len(region)}")
    return RgbdFrame(str(f.get("name", f["color"])), color, depth,
                     Intrinsics(int(k["width"]), int(k["height"]), k["fx"], k["fy"], k["cx"], k["cy"]), pose,
                     float(f.get("belt_axis_deg", 0.0)), faces, sizes, ignore, region)  # type: ignore[arg-type]


def camera_of(frame: RgbdFrame) -> CameraModel:
    """The frame's camera: its labelled pose, or the belt plane fitted in its depth (in its
    `plane_region`, or the band `calibrate --plane` searches)."""
    if frame.pose is not None:
        rotation, centre = camera_pose(frame.pose)
        return CameraModel(frame.intrinsics, rotation, centre)
    k = frame.intrinsics
    region = frame.plane_region if frame.plane_region is not None else band_region(k, frame.belt_axis_deg)
    plane = fit_belt_plane(region_points(frame.depth_mm, k, region))
    return pose_from_plane(plane, k, frame.belt_axis_deg)


def _mask(shape: tuple[int, int], polygon: np.ndarray) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(polygon).astype(np.int32)], 1)
    return m.astype(bool)


def classify(faces: list[np.ndarray], outlines: list[np.ndarray], shape: tuple[int, int],
             ignore: tuple[np.ndarray, ...] = ()) -> tuple[list[str], int, dict[int, int]]:
    """(per labelled face: separated, merged, split or missed; false detections; {face: its
    separated detection}) by the overlaps the module docstring describes."""
    fm = [_mask(shape, f) for f in faces]
    dm = [_mask(shape, d) for d in outlines]
    ignored = np.zeros(shape, bool)
    for region in ignore:
        ignored |= _mask(shape, region)
    inter = np.array([[np.count_nonzero(f & d) for d in dm] for f in fm], float).reshape(len(fm), len(dm))
    face_area = np.array([max(1, m.sum()) for m in fm], float)[:, None]
    det_area = np.array([max(1, m.sum()) for m in dm], float)[None, :]
    covers = inter / face_area  # the share of each face a detection covers
    on = inter / det_area  # the share of each detection that lies on a face
    kinds, separated = [], {}
    for fi in range(len(fm)):
        covering = [di for di in range(len(dm)) if covers[fi, di] >= MOSTLY]
        mostly_on = [di for di in range(len(dm)) if on[fi, di] >= MOSTLY]
        if any(np.count_nonzero(covers[:, di] >= MOSTLY) >= 2 for di in covering):
            kinds.append("merged")
        elif len(mostly_on) >= 2:
            kinds.append("split")
        elif covering and covering[0] in mostly_on:
            kinds.append("separated")
            separated[fi] = covering[0]
        else:
            kinds.append("missed")
    false = sum(1 for di in range(len(dm)) if not np.any(on[:, di] >= MOSTLY) and not np.any(covers[:, di] >= MOSTLY)
                and np.count_nonzero(dm[di] & ignored) < MOSTLY * max(1, dm[di].sum()))
    return kinds, false, separated


def face_truth(frame: RgbdFrame, camera: CameraModel, face: np.ndarray) -> tuple[float, tuple[float, float, float]]:
    """(long edge's angle on the belt plane, (length, width, height) mm) of a labelled top face:
    its corners' rays met with the face's own plane, fitted to the depth inside it."""
    k = frame.intrinsics
    inner = face.mean(axis=0) + 0.7 * (face - face.mean(axis=0))  # off the edges, where depth mixes surfaces
    points = region_points(frame.depth_mm, k, inner)
    if len(points) < 20:
        raise ValueError("no depth on the face")
    centroid = points.mean(axis=0)
    normal = np.linalg.svd(points - centroid, full_matrices=False)[2][2]
    rays = np.column_stack([(face[:, 0] - k.cx) / k.fx, (face[:, 1] - k.cy) / k.fy, np.ones(4)])
    corners_cam = rays * ((centroid @ normal) / (rays @ normal))[:, None]
    corners = corners_cam @ camera.rotation + camera.centre_mm  # camera frame -> belt frame
    edges = [corners[(i + 1) % 4] - corners[i] for i in range(4)]
    a, b = (np.linalg.norm(edges[0][:2]) + np.linalg.norm(edges[2][:2])) / 2, \
        (np.linalg.norm(edges[1][:2]) + np.linalg.norm(edges[3][:2])) / 2
    long_edge = edges[0] if a >= b else edges[1]
    angle = math.degrees(math.atan2(long_edge[1], long_edge[0])) % 180.0
    return angle, (float(max(a, b)), float(min(a, b)), float(corners[:, 2].mean()))


def _whole(face: np.ndarray, k: Intrinsics, margin_px: float = 2.0) -> bool:
    return len(face) == 4 and bool(np.all((face >= margin_px) & (face <= [k.width - 1 - margin_px,
                                                                          k.height - 1 - margin_px])))


def judge_frame(frame: RgbdFrame, config: Config) -> dict:
    """One frame's detection kinds, and the angle and size errors of its separated parcels."""
    camera = camera_of(frame)
    stage = CameraStage.from_config(config, config.cameras[View.TOP])
    obs, detections = stage.process(Frame(View.TOP, 0, 0.0, frame.color, frame.depth_mm.astype(np.uint16), camera))
    outlines = [np.asarray(d.outline_uv, np.float64).reshape(-1, 2) for d in detections]
    kinds, false, separated = classify(list(frame.faces), outlines, frame.depth_mm.shape, frame.ignore)
    angles, sizes = [], []
    for fi, di in separated.items():
        if not _whole(frame.faces[fi], frame.intrinsics):
            continue  # cut by the image's edge: its edges are not the parcel's
        p = obs.parcels[di]
        try:
            truth_angle, measured = face_truth(frame, camera, frame.faces[fi])
        except ValueError:
            continue
        truth_size = frame.sizes_mm[fi] or measured
        symmetry = 90.0 if truth_size[0] / max(truth_size[1], 1e-6) < SQUARE_RATIO else 180.0
        if p.angle_deg is not None:
            angles.append(round(angle_error_deg(p.angle_deg, truth_angle, symmetry), 2))
        if p.belt is not None and p.belt.size_mm is not None:
            sizes.append(round(max(abs(x - y) for x, y in zip(p.belt.size_mm, truth_size, strict=True)), 1))
    return {"name": frame.name, "faces": len(frame.faces), "detections": len(detections), "kinds": kinds,
            "false": false, "angle_errors_deg": angles, "size_errors_mm": sizes,
            "camera_height_mm": round(float(camera.centre_mm[2]), 1), "detections_outlines": outlines}


def evaluate_rgbd(folder: Path, config: Config, pictures: Path | None = None) -> dict:
    """The figures of an RGB-D dataset (module docstring); with `pictures`, each frame drawn there
    (labelled faces blue, detections green) as rgbd_<name>.png."""
    frames = read_dataset(folder)
    judged = [judge_frame(f, config) for f in frames]
    if pictures is not None:
        for f, j in zip(frames, judged, strict=True):
            cv2.imwrite(str(pictures / f"rgbd_{f.name}.png"), _picture(f, j["detections_outlines"]))
    kinds = [k for j in judged for k in j["kinds"]]
    angles = [a for j in judged for a in j["angle_errors_deg"]]
    sizes = [s for j in judged for s in j["size_errors_mm"]]
    n = len(kinds)
    return {
        "frames": len(frames), "faces": n, **{k: kinds.count(k) for k in ("separated", "merged", "split", "missed")},
        "false": sum(j["false"] for j in judged),
        "separated_share": None if n == 0 else round(kinds.count("separated") / n, 4),
        "angle": {"n": len(angles), "within_5deg": None if not angles else
                  round(sum(abs(a) <= WITHIN_DEG for a in angles) / len(angles), 4), "errors_deg": angles},
        "size": {"n": len(sizes), "median_error_mm": None if not sizes else round(float(np.median(sizes)), 1),
                 "errors_mm": sizes},
        "per_frame": [{k: v for k, v in j.items() if k != "detections_outlines"} for j in judged],
    }


def _picture(frame: RgbdFrame, outlines: list[np.ndarray]) -> np.ndarray:
    img = frame.color.copy()
    for face in frame.faces:
        cv2.polylines(img, [np.round(face).astype(np.int32)], True, (255, 120, 0), 2, cv2.LINE_AA)
    for d in outlines:
        cv2.polylines(img, [np.round(d).astype(np.int32)], True, (60, 220, 60), 2, cv2.LINE_AA)
    return img

