"""VideoSource on tiny recordings made in tmp_path: a video file and image folders."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.sources.base import SourceError
from parcelorient.sources.video import VideoSource
from parcelorient.types import View

W, H = 64, 48
CAMERA = CameraModel.look_at(Intrinsics.from_hfov(W, H, 60.0), (0.0, 0.0, 1000.0), (0.0, 0.0, 0.0))


def read_all(source: VideoSource, limit: int = 100) -> list:
    frames = []
    with source:
        while (frame := source.read()) is not None and len(frames) < limit:
            frames.append(frame)
    return frames


def colour(i: int) -> np.ndarray:
    image = np.zeros((H, W, 3), np.uint8)
    image[:] = (10 + 40 * i, 200 - 30 * i, 60)
    image[: H // 2, : W // 2] = 255  # something that is not flat, to catch flips
    return image


def assert_lossy_equal(image: np.ndarray, expected: np.ndarray) -> None:
    """Equal up to JPEG's losses (which are largest at edges)."""
    assert image.shape == expected.shape
    assert np.abs(image.astype(int) - expected).mean() < 3


def make_video(path: Path, n: int = 5, fps: float = 10.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    assert writer.isOpened()
    for i in range(n):
        writer.write(colour(i))
    writer.release()
    return path


def make_folder(folder: Path, n: int = 3, depth: bool = False, stamps: list[float] | None = None) -> Path:
    folder.mkdir(exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"frame_{i:03d}.png"), colour(i))
    if depth:
        (folder / "depth").mkdir()
        for i in range(n):
            cv2.imwrite(str(folder / "depth" / f"frame_{i:03d}.png"), depth_mm(i))
    if stamps is not None:
        rows = "".join(f"frame_{i:03d}.png,{t}\n" for i, t in enumerate(stamps))
        (folder / "timestamps.csv").write_text("file,timestamp_s\n" + rows)
    return folder


def depth_mm(i: int) -> np.ndarray:
    d = np.full((H, W), 1500 + 100 * i, np.uint16)
    d[0] = 0
    d[-1] = 60000
    return d


def test_video_file(tmp_path):
    path = make_video(tmp_path / "belt.avi")
    source = VideoSource(View.TOP, path, camera=CAMERA)
    frames = read_all(source)
    assert source.length == 5 and source.description == f"video:{path}"
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert [f.timestamp_s for f in frames] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    for i, f in enumerate(frames):
        assert f.view is View.TOP and f.depth_mm is None and f.camera is CAMERA
        assert_lossy_equal(f.color, colour(i))


def test_looped_video_keeps_time_running(tmp_path):
    source = VideoSource(View.SIDE, make_video(tmp_path / "belt.avi", n=3), loop=True)
    frames = read_all(source, limit=8)
    assert source.length is None
    assert [f.index for f in frames] == list(range(8))
    assert [f.timestamp_s for f in frames] == pytest.approx([0.1 * i for i in range(8)])
    assert_lossy_equal(frames[3].color, colour(0))


def test_image_folder_without_depth_or_timestamps(tmp_path):
    folder = make_folder(tmp_path / "frames")
    (folder / "notes.txt").write_text("not an image")
    source = VideoSource(View.SIDE, folder, fps=10.0)
    frames = read_all(source)
    assert source.length == 3 and source.description == f"images:{folder}"
    assert [f.timestamp_s for f in frames] == pytest.approx([0.0, 0.1, 0.2])
    for i, f in enumerate(frames):
        np.testing.assert_array_equal(f.color, colour(i))
        assert f.depth_mm is None and f.camera is None


def test_image_folder_default_fps_is_30(tmp_path):
    frames = read_all(VideoSource(View.TOP, make_folder(tmp_path / "frames")))
    assert [f.timestamp_s for f in frames] == pytest.approx([0.0, 1 / 30, 2 / 30])


def test_image_folder_with_depth_and_timestamps(tmp_path):
    folder = make_folder(tmp_path / "frames", depth=True, stamps=[12.5, 12.55, 12.625])
    frames = read_all(VideoSource(View.TOP, folder, camera=CAMERA))
    assert [f.timestamp_s for f in frames] == [12.5, 12.55, 12.625]
    for i, f in enumerate(frames):
        assert f.depth_mm.dtype == np.uint16
        np.testing.assert_array_equal(f.depth_mm, depth_mm(i))
        assert f.camera is CAMERA


def test_images_are_read_in_name_order_and_made_bgr(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    grey = np.arange(W * H, dtype=np.uint8).reshape(H, W)
    bgra = np.dstack([colour(1), np.full((H, W), 128, np.uint8)])
    cv2.imwrite(str(folder / "b.png"), bgra)
    cv2.imwrite(str(folder / "a.png"), grey)
    cv2.imwrite(str(folder / "c.bmp"), colour(2))
    cv2.imwrite(str(folder / "d.JPG"), colour(3))
    frames = read_all(VideoSource(View.TOP, folder))
    np.testing.assert_array_equal(frames[0].color, np.dstack([grey] * 3))
    np.testing.assert_array_equal(frames[1].color, colour(1))
    np.testing.assert_array_equal(frames[2].color, colour(2))
    assert_lossy_equal(frames[3].color, colour(3))
    assert [f.index for f in frames] == [0, 1, 2, 3]


def test_looped_folder(tmp_path):
    frames = read_all(VideoSource(View.TOP, make_folder(tmp_path / "frames", n=2), fps=10.0, loop=True), limit=5)
    assert [f.timestamp_s for f in frames] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(frames[2].color, colour(0))


def _empty(tmp: Path) -> Path:
    (tmp / "empty").mkdir()
    return tmp / "empty"


def _only_text(tmp: Path) -> Path:
    (tmp / "text").mkdir()
    (tmp / "text" / "readme.txt").write_text("hello")
    return tmp / "text"


def _junk_video(tmp: Path) -> Path:
    (tmp / "junk.avi").write_bytes(b"not a video" * 100)
    return tmp / "junk.avi"


def _broken_middle_image(tmp: Path) -> Path:
    folder = make_folder(tmp / "frames")
    (folder / "frame_001.png").write_bytes(b"not a png")
    return folder


def _missing_depth(tmp: Path) -> Path:
    folder = make_folder(tmp / "frames", depth=True)
    (folder / "depth" / "frame_002.png").unlink()
    return folder


def _eight_bit_depth(tmp: Path) -> Path:
    folder = make_folder(tmp / "frames", depth=True)
    cv2.imwrite(str(folder / "depth" / "frame_001.png"), np.zeros((H, W), np.uint8))
    return folder


HEADER = "file,timestamp_s\n"


def _csv(text: str):
    def make(tmp: Path) -> Path:
        folder = make_folder(tmp / "frames")
        (folder / "timestamps.csv").write_text(text)
        return folder

    return make


@pytest.mark.parametrize(
    ("make", "kwargs", "message"),
    [
        (lambda tmp: tmp / "nothing.avi", {}, "nothing.avi does not exist"),
        (_empty, {}, "no images .* in .*empty"),
        (_only_text, {}, "no images .* in .*text"),
        (_junk_video, {}, "cannot open video .*junk.avi"),
        (_broken_middle_image, {}, "cannot read image .*frame_001.png"),
        (_missing_depth, {}, "lacks 1 depth image.*frame_002.png"),
        (_eight_bit_depth, {}, "depth image .*frame_001.png must be a 16-bit"),
        (_csv("name,time\nframe_000.png,0\n"), {}, "needs a header line 'file,timestamp_s'"),
        (_csv(f"{HEADER}frame_000.png,0\nframe_001.png,0.1\n"), {}, "no timestamp for 1 image.*frame_002.png"),
        (_csv(f"{HEADER}frame_000.png,0\nframe_001.png,soon\n"), {}, "line 3: timestamp_s 'soon' is not a number"),
        (_csv(f"{HEADER}frame_000.png,0\nframe_001.png,0.2\nframe_002.png,0.1\n"), {}, "frame_002.png .* is not after"),
        (
            lambda tmp: make_folder(tmp / "frames"),
            {"camera": CameraModel(Intrinsics(1280, 720, 900, 900, 640, 360), np.eye(3), np.zeros(3))},
            "camera model is 1280x720 but .* has 64x48 frames",
        ),
    ],
)
def test_errors(tmp_path, make, kwargs, message):
    source = VideoSource(View.TOP, make(tmp_path), **kwargs)
    with pytest.raises(SourceError, match=message) as err:
        read_all(source)
    assert "\n" not in str(err.value)


def test_a_broken_image_fails_where_it_is(tmp_path):
    with VideoSource(View.TOP, _broken_middle_image(tmp_path)) as source:
        assert source.read().index == 0
        with pytest.raises(SourceError, match="frame_001.png"):
            source.read()


@pytest.mark.parametrize("fps", [0, -5.0])
def test_bad_fps(tmp_path, fps):
    with pytest.raises(ValueError, match="fps"):
        VideoSource(View.TOP, tmp_path, fps=fps)


def test_a_recording_through_a_lens_is_undistorted_with_the_configured_lens(tmp_path):
    """A folder recorded through a lens with barrel distortion, its lens and intrinsics in the
    config: colour and depth come out as the pinhole camera would see them (a rectangle's edges
    back where they were, within a pixel), where the lens had moved them by up to 10 px."""
    from parcelorient.config import load_config
    from parcelorient.lens import Lens
    from parcelorient.sources.factory import open_source

    k = Intrinsics(320, 240, 250.0, 250.0, 159.5, 119.5)
    lens = (-0.25, 0.07, 0.0, 0.0, 0.0)
    pinhole = np.zeros((240, 320), np.uint8)
    pinhole[30:200, 20:290] = 200
    depth = np.where(pinhole > 0, 900, 1200).astype(np.uint16)
    map_u, map_v = Lens(lens).pinhole_of(k)
    folder = tmp_path / "rec"
    (folder / "depth").mkdir(parents=True)
    taken = cv2.remap(pinhole, map_u, map_v, cv2.INTER_LINEAR)
    cv2.imwrite(str(folder / "0000.png"), taken)
    cv2.imwrite(str(folder / "depth" / "0000.png"), cv2.remap(depth, map_u, map_v, cv2.INTER_NEAREST))
    config_file = tmp_path / "line.toml"
    config_file.write_text(f'source = "video"\n[cameras.top]\npath = "{folder}"\nintrinsics = {list(k.values)}\n'
                           f"distortion = {list(lens)}\n")
    with open_source(load_config(config_file), View.TOP) as source:
        frame = source.read()

    def edges(image: np.ndarray) -> list[int]:
        rows, cols = image[:, 160] > 100, image[120] > 100
        return [int(np.argmax(rows)), len(rows) - int(np.argmax(rows[::-1])), int(np.argmax(cols)),
                len(cols) - int(np.argmax(cols[::-1]))]

    assert np.abs(np.array(edges(taken)) - [30, 200, 20, 290]).max() >= 8
    assert np.abs(np.array(edges(frame.color[..., 0])) - [30, 200, 20, 290]).max() <= 1
    assert np.abs(np.array(edges(np.where(frame.depth_mm == 900, 255, 0))) - [30, 200, 20, 290]).max() <= 1
