"""RealSenseSource through the real SDK without a camera: frames pushed into an rs.software_device."""

from __future__ import annotations

import builtins
import gc
import os
import sys
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from conftest import centroid_near, dots
from parcelorient.camera import Intrinsics
from parcelorient.sources import realsense, realsense_devices
from parcelorient.sources.base import SourceError
from parcelorient.sources.realsense import RealSenseSource, depth_to_mm, select_serials
from parcelorient.sources.realsense_devices import CameraInfo
from parcelorient.types import View

W, H, FPS = 1280, 720, 30
FX, FY, PPX, PPY = 910.0, 905.0, 641.5, 359.5
POSE = (np.eye(3), np.array([0.0, 0.0, 1500.0]))

hardware = pytest.mark.skipif(
    os.environ.get("PARCELORIENT_HARDWARE") != "1", reason="needs a camera; set PARCELORIENT_HARDWARE=1"
)


@pytest.fixture
def rs():
    return pytest.importorskip("pyrealsense2", exc_type=ImportError)


class SoftwareCamera:
    """A colour + depth RealSense device made in software: images pushed here come out of `syncer`.

    With `record_to`, everything pushed is also recorded (SDK 2.59 writes .db3 files).
    """

    def __init__(self, rs, depth_units_m: float = 0.001, color_format: str = "bgr8", record_to: Path | None = None,
                 color_lens: tuple[str, list[float]] | None = None):
        self.rs, self.depth_units_m = rs, depth_units_m
        self.color_lens = color_lens
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, "software camera")
        self.device.register_info(rs.camera_info.serial_number, "000")
        self.depth_sensor, self.color_sensor = self.device.add_sensor("Depth"), self.device.add_sensor("Color")
        self.depth_profile = self.depth_sensor.add_video_stream(self._stream(rs.stream.depth, 0, rs.format.z16, 2))
        fmt = getattr(rs.format, color_format)
        self.color_profile = self.color_sensor.add_video_stream(self._stream(rs.stream.color, 1, fmt, 3, color_lens))
        self.depth_sensor.add_read_only_option(rs.option.depth_units, depth_units_m)
        same_place = rs.extrinsics()
        same_place.rotation, same_place.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
        self.depth_profile.register_extrinsics_to(self.color_profile, same_place)
        for sensor in (self.depth_sensor, self.color_sensor):
            # without it the syncer guesses the frame rate from arrival times and stops pairing
            sensor.set_metadata(rs.frame_metadata_value.actual_fps, FPS * 1000)
        self.recorder = rs.recorder(str(record_to), self.device) if record_to is not None else None
        self.sensors = self.recorder.query_sensors() if self.recorder else [self.depth_sensor, self.color_sensor]
        self.syncer = rs.syncer(16)
        for sensor in self.sensors:
            sensor.open(sensor.get_stream_profiles()[0])
            sensor.start(self.syncer)
        self.frame_number = 0

    def _stream(self, kind, uid, fmt, bpp, lens=None):
        k = self.rs.intrinsics()
        k.width, k.height, k.fx, k.fy, k.ppx, k.ppy = W, H, FX, FY, PPX, PPY
        model, coeffs = lens or ("none", [0.0] * 5)
        k.model, k.coeffs = getattr(self.rs.distortion, model), coeffs
        s = self.rs.video_stream()
        s.type, s.index, s.uid, s.fmt, s.bpp, s.intrinsics = kind, 0, uid, fmt, bpp, k
        s.width, s.height, s.fps = W, H, FPS
        return s

    def push(self, color: np.ndarray, depth: np.ndarray, timestamp_ms: float) -> None:
        """One colour image and its raw z16 depth, both stamped `timestamp_ms` (device clock)."""
        pairs = ((self.depth_sensor, self.depth_profile, depth), (self.color_sensor, self.color_profile, color))
        for sensor, profile, pixels in pairs:
            f = self.rs.software_video_frame()
            bpp = 2 if pixels.ndim == 2 else 3
            f.pixels, f.bpp, f.stride = np.ascontiguousarray(pixels), bpp, W * bpp
            f.timestamp, f.frame_number = timestamp_ms, self.frame_number
            f.domain = self.rs.timestamp_domain.hardware_clock
            f.profile = profile.as_video_stream_profile()
            if pixels.ndim == 2:
                f.depth_units = self.depth_units_m
            sensor.on_video_frame(f)
        self.frame_number += 1

    def warm_up(self, timestamp_ms: float) -> None:
        """Push one pair and throw away what comes out: the syncer passes each stream's first frame alone."""
        self.push(np.zeros((H, W, 3), np.uint8), np.zeros((H, W), np.uint16), timestamp_ms)
        while self.syncer.try_wait_for_frames(50)[0]:
            pass

    def close(self) -> None:
        for sensor in self.sensors:
            sensor.stop()
            sensor.close()
        self.sensors, self.recorder = [], None
        gc.collect()  # the recorder writes its file out when it is freed


def color_image(i: int) -> np.ndarray:
    v, u = np.mgrid[0:H, 0:W]
    return np.stack([(u + i) % 256, (v + 2 * i) % 256, (u + v + 3 * i) % 256], axis=-1).astype(np.uint8)


def depth_raw(i: int) -> np.ndarray:
    """Four flat quadrants, no data (0) along the top; units end in 7 so tenths of a mm never round on a half."""
    raw = np.empty((H, W), np.uint16)
    raw[: H // 2, : W // 2], raw[: H // 2, W // 2 :] = 12347 + 10 * i, 20007
    raw[H // 2 :, : W // 2], raw[H // 2 :, W // 2 :] = 30017, 8887
    raw[:40] = 0
    return raw


UNITS = [(0.001, lambda raw: raw), (0.0001, lambda raw: (raw + 3) // 10)]


def assert_aligned_depth(depth_mm: np.ndarray, expected_mm: np.ndarray) -> None:
    """rs.align leaves scattered one-pixel holes (0) and mixes values at edges; elsewhere depth is exact."""
    away = np.ones((H, W), bool)
    for row in (40, H // 2):
        away[row - 2 : row + 2] = False
    away[:, W // 2 - 2 : W // 2 + 2] = False
    seen = away & (depth_mm > 0)
    np.testing.assert_array_equal(depth_mm[seen], expected_mm[seen])
    assert (depth_mm[away & (expected_mm == 0)] == 0).all()
    assert seen.sum() > 0.9 * (away & (expected_mm > 0)).sum()


@pytest.mark.parametrize(("units_m", "to_mm"), UNITS)
def test_frameset_to_frame_converts_exactly(rs, units_m, to_mm):
    cam = SoftwareCamera(rs, depth_units_m=units_m)
    try:
        cam.warm_up(900.0)
        cam.push(color_image(3), depth_raw(3), 1000.0)
        ok, frameset = cam.syncer.try_wait_for_frames(1000)
        assert ok
        frame = realsense.frameset_to_frame(frameset, View.SIDE, 7, 1.5)
        assert (frame.view, frame.index, frame.timestamp_s, frame.camera) == (View.SIDE, 7, 1.5, None)
        np.testing.assert_array_equal(frame.color, color_image(3))
        assert frame.depth_mm.dtype == np.uint16
        np.testing.assert_array_equal(frame.depth_mm, to_mm(depth_raw(3)))
    finally:
        cam.close()


@pytest.mark.parametrize(("units_m", "to_mm"), UNITS)
def test_frames_pushed_through_the_sdk_come_out_aligned(rs, units_m, to_mm):
    cam = SoftwareCamera(rs, depth_units_m=units_m)
    try:
        cam.warm_up(900.0)
        with RealSenseSource.from_frames(View.SIDE, cam.syncer, pose=POSE) as source:
            for i, t_ms in enumerate([1000.0, 1033.4, 1066.7, 1200.0]):
                cam.push(color_image(i), depth_raw(i), t_ms)
                frame = source.read()
                assert (frame.view, frame.index) == (View.SIDE, i)
                assert frame.timestamp_s == pytest.approx((t_ms - 1000.0) / 1000.0)
                np.testing.assert_array_equal(frame.color, color_image(i))
                assert frame.depth_mm.dtype == np.uint16
                assert_aligned_depth(frame.depth_mm, to_mm(depth_raw(i)))
                assert frame.camera.intrinsics == Intrinsics(W, H, FX, FY, PPX, PPY)
                np.testing.assert_array_equal(frame.camera.centre_mm, POSE[1])
    finally:
        cam.close()


LENS = [-0.12, 0.05, 0.001, -0.0005, -0.01]


@pytest.mark.parametrize("model", ["brown_conrady", "inverse_brown_conrady"])
def test_a_colour_lens_the_camera_reports_is_undone(rs, model):
    """A colour stream whose intrinsics carry a Brown-Conrady lens (or librealsense's inverse one):
    points imaged through it come out at their pinhole places (within 0.3 px, where the lens had
    moved them by up to 20 px), and depth aligned to that colour keeps its value."""
    import cv2

    k = np.array([[FX, 0, PPX], [0, FY, PPY], [0, 0, 1.0]])
    x, y = (a.ravel() for a in np.meshgrid(np.linspace(-0.55, 0.55, 5), np.linspace(-0.3, 0.3, 3)))
    normalised = np.stack([x, y, np.ones_like(x)], axis=1)
    through, _ = cv2.projectPoints(normalised, np.zeros(3), np.zeros(3), k, np.array(LENS))
    plain, _ = cv2.projectPoints(normalised, np.zeros(3), np.zeros(3), k, None)
    # the forward lens images a pinhole point p at through(p); the inverse one takes q to through(q)
    drawn, expected = (through, plain) if model == "brown_conrady" else (plain, through)
    drawn, expected = drawn.reshape(-1, 2), expected.reshape(-1, 2)
    assert np.abs(drawn - expected).max() > 15.0
    cam = SoftwareCamera(rs, color_lens=(model, LENS))
    try:
        cam.warm_up(0.0)
        with RealSenseSource.from_frames(View.TOP, cam.syncer, pose=POSE) as source:
            cam.push(dots(drawn, W, H), np.full((H, W), 1500, np.uint16), 40.0)
            frame = source.read()
        for uv in expected:
            assert np.linalg.norm(centroid_near(frame.color, uv) - uv) < 0.3
        middle = frame.depth_mm[200:520, 300:980]
        assert set(np.unique(middle)) <= {0, 1500} and (middle == 1500).mean() > 0.9
        assert frame.camera.intrinsics == Intrinsics(W, H, FX, FY, PPX, PPY)
    finally:
        cam.close()


def test_a_fisheye_lens_is_refused_with_what_to_use(rs):
    cam = SoftwareCamera(rs, color_lens=("kannala_brandt4", [0.1, 0.0, 0.0, 0.0, 0.0]))
    try:
        cam.warm_up(0.0)
        with RealSenseSource.from_frames(View.TOP, cam.syncer) as source:
            cam.push(color_image(1), depth_raw(1), 40.0)
            with pytest.raises(SourceError, match="kannala_brandt4 .* not supported; use a D400"):
                source.read()
    finally:
        cam.close()


def test_rgb8_colour_comes_out_as_bgr(rs):
    cam = SoftwareCamera(rs, color_format="rgb8")
    try:
        cam.warm_up(0.0)
        with RealSenseSource.from_frames(View.TOP, cam.syncer) as source:
            cam.push(color_image(1), depth_raw(1), 40.0)
            frame = source.read()
        np.testing.assert_array_equal(frame.color, color_image(1)[..., ::-1])
        assert frame.camera is None  # no pose given
    finally:
        cam.close()


def test_a_silent_camera_is_a_source_error(rs):
    cam = SoftwareCamera(rs)
    try:
        with RealSenseSource.from_frames(View.TOP, cam.syncer, frame_timeout_s=0.3) as source:
            with pytest.raises(SourceError, match="no frames from realsense:software"):
                source.read()
    finally:
        cam.close()


def recorded_index(frame) -> int:
    """Which pushed pair a frame's colour came from (colour_image(i) starts with i)."""
    return int(frame.color[0, 0, 0])


def test_a_recording_plays_to_its_end(rs, tmp_path):
    path = tmp_path / "tiny.db3"  # SDK 2.59 records .db3 only; it still plays .bag files too
    cam = SoftwareCamera(rs, depth_units_m=0.0001, record_to=path)
    stamps = [1000.0, 1033.3, 1066.6, 1100.0, 1133.3]
    for i, t_ms in enumerate(stamps):
        cam.push(color_image(i), depth_raw(i), t_ms)
    cam.close()
    with RealSenseSource(View.TOP, bag_path=path) as source:
        assert source.description == f"bag:{path}"
        frames = []
        while (frame := source.read()) is not None:
            frames.append(frame)
    # the SDK's syncer sometimes lets the first colour frame out alone on a busy machine (seen in CI);
    # the source skips it rather than pair it with other depth, and everything after it comes out
    played = [recorded_index(f) for f in frames]
    first = played[0] if played else None
    assert first in (0, 1) and played == list(range(first, len(stamps)))
    assert [f.index for f in frames] == list(range(len(frames)))
    expected_s = [(stamps[i] - stamps[first]) / 1000.0 for i in played]
    assert [f.timestamp_s for f in frames] == pytest.approx(expected_s)
    for i, frame in zip(played, frames, strict=True):
        np.testing.assert_array_equal(frame.color, color_image(i))
        assert_aligned_depth(frame.depth_mm, (depth_raw(i) + 3) // 10)  # the depth of the same moment


class _Stamped:
    def __init__(self, t_ms: float) -> None:
        self.t_ms = t_ms

    def get_timestamp(self) -> float:
        return self.t_ms


class _Frameset:
    def __init__(self, color_ms: float, depth_ms: float) -> None:
        self.color, self.depth = _Stamped(color_ms), _Stamped(depth_ms)

    def get_color_frame(self):
        return self.color

    def get_depth_frame(self):
        return self.depth


class _Always:
    """A frame waiter that hands out the same frameset for ever."""

    def __init__(self, frameset) -> None:
        self.frameset = frameset

    def try_wait_for_frames(self, timeout_ms: int = 0):
        return True, self.frameset


def test_colour_and_depth_a_frame_apart_are_not_a_pair(rs):
    # what the SDK's pipeline makes when it completes a lone colour frame with the next depth frame
    with RealSenseSource.from_frames(View.TOP, _Always(_Frameset(1000.0, 1033.3)), frame_timeout_s=0.3) as source:
        with pytest.raises(SourceError, match="no frames from"):
            source.read()
    assert RealSenseSource.from_frames(View.TOP, _Always(None))._is_pair(_Frameset(1000.0, 1004.0))


def test_a_looped_recording_keeps_time_running(rs, tmp_path):
    path = tmp_path / "loop.db3"
    cam = SoftwareCamera(rs, record_to=path)
    for i in range(3):
        cam.push(color_image(i), depth_raw(i), 1000.0 + 33.3 * i)
    cam.close()
    with RealSenseSource(View.TOP, bag_path=path, loop_bag=True) as source:
        frames = [source.read() for _ in range(8)]
    stamps = [f.timestamp_s for f in frames]
    assert all(b > a for a, b in pairwise(stamps))
    assert [f.index for f in frames] == list(range(8))


def test_depth_to_mm_keeps_zero_and_clips():
    raw = np.array([[0, 1, 40000, 65535]], np.uint16)
    np.testing.assert_array_equal(depth_to_mm(raw, 0.001), raw)
    np.testing.assert_array_equal(depth_to_mm(raw, 0.00025), [[0, 0, 10000, 16384]])
    np.testing.assert_array_equal(depth_to_mm(raw, 0.002), [[0, 2, 65535, 65535]])


def test_no_camera_connected(rs):
    if realsense.list_cameras():
        pytest.skip("a RealSense camera is connected")
    with pytest.raises(SourceError, match="no RealSense camera connected") as err:
        select_serials((None, None))
    assert "\n" not in str(err.value)


def _cameras(*serials: str) -> list[CameraInfo]:
    return [CameraInfo("Intel RealSense D435", s, "5.16.0.1", "3.2") for s in serials]


@pytest.mark.parametrize(
    ("connected", "wanted", "expected"),
    [
        (("A", "B", "C"), (None, None), ("A", "B")),
        (("A", "B", "C"), ("", ""), ("A", "B")),
        (("A", "B", "C"), ("C", None), ("C", "A")),
        (("A", "B", "C"), (None, "A"), ("B", "A")),
        (("A", "B"), ("B", "A"), ("B", "A")),
    ],
)
def test_select_serials(monkeypatch, connected, wanted, expected):
    monkeypatch.setattr(realsense_devices, "list_cameras", lambda: _cameras(*connected))
    assert select_serials(wanted) == expected


@pytest.mark.parametrize(
    ("connected", "wanted", "message"),
    [
        ((), (None, None), "no RealSense camera connected; plug in two cameras or use --source sim"),
        (("A",), (None, None), "need two RealSense cameras, only A is connected"),
        (("A",), ("A", None), "need two RealSense cameras, only A is connected"),
        (("A", "B"), ("X", None), "camera X is not connected; connected: A, B"),
        (("A", "B"), ("A", "A"), "two different cameras, both are A"),
    ],
)
def test_select_serials_errors(monkeypatch, connected, wanted, message):
    monkeypatch.setattr(realsense_devices, "list_cameras", lambda: _cameras(*connected))
    with pytest.raises(SourceError, match=message) as err:
        select_serials(wanted)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: {"bag_path": tmp / "missing.bag"}, "recording .*missing.bag does not exist"),
        (lambda tmp: {"bag_path": _junk(tmp / "junk.bag")}, "cannot play RealSense recording .*junk.bag"),
        (lambda tmp: {"bag_path": _junk(tmp / "junk.db3")}, "cannot play RealSense recording .*junk.db3"),
        (lambda tmp: {"serial": "123456789"}, "(camera 123456789 is not connected|no RealSense camera)"),
    ],
)
def test_open_errors(rs, tmp_path, make, message):
    with pytest.raises(SourceError, match=message) as err:
        with RealSenseSource(View.TOP, **make(tmp_path)):
            pass
    assert "\n" not in str(err.value)


def _junk(path: Path) -> Path:
    path.write_bytes(b"not a recording" * 100)
    return path


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"serial": "1", "bag_path": "x.bag"}, "not both"),
        ({"pose": (np.eye(3) * 2, np.zeros(3))}, "rotation"),
        ({"pose": (np.eye(3), np.zeros(2))}, "centre_mm"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RealSenseSource(View.TOP, **kwargs)


def test_missing_pyrealsense2_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(SourceError, match=r"pip install 'parcelorient\[realsense\]'"):
        realsense.list_cameras()


def test_missing_libusb_names_the_package(monkeypatch):
    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "pyrealsense2":
            raise ImportError("libusb-1.0.so.0: cannot open shared object file: No such file or directory")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "pyrealsense2", raising=False)
    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(SourceError, match="apt-get install libusb-1.0-0"):
        realsense.list_cameras()


@pytest.mark.hardware
@hardware
def test_a_real_camera_streams_aligned_frames(rs):
    serial = realsense.list_cameras()[0].serial
    with RealSenseSource(View.TOP, serial=serial, pose=POSE) as source:
        frames = [source.read() for _ in range(5)]
    assert source.description == f"realsense:{serial}"
    assert all(f.color.shape == (720, 1280, 3) and f.depth_mm.shape == (720, 1280) for f in frames)
    assert [f.index for f in frames] == list(range(5)) and frames[0].timestamp_s == 0.0
    assert frames[-1].timestamp_s > 0 and (frames[-1].depth_mm > 0).any()
