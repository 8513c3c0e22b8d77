"""The RealSense devices connected now (pyrealsense2, imported lazily), and which is which camera."""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

from parcelorient.sources.base import SourceError

NO_CAMERA = "no RealSense camera connected; plug in two cameras or use --source sim / --top PATH --side PATH"


def import_rs() -> ModuleType:
    """pyrealsense2, or a SourceError saying what to install."""
    try:
        import pyrealsense2 as rs
    except ModuleNotFoundError as e:
        if e.name != "pyrealsense2":
            raise SourceError(f"pyrealsense2 cannot be imported: {e}") from e
        raise SourceError(
            "pyrealsense2 is not installed; install the 'realsense' extra: pip install 'parcelorient[realsense]'"
        ) from e
    except ImportError as e:
        if "libusb" in str(e):
            raise SourceError(f"pyrealsense2 needs libusb ({e}); install it: apt-get install libusb-1.0-0") from e
        raise SourceError(f"pyrealsense2 cannot be imported: {e}") from e
    return rs


@dataclass(frozen=True, slots=True)
class CameraInfo:
    """A connected RealSense device as the SDK describes it."""

    name: str
    serial: str
    firmware: str
    usb: str


def list_cameras() -> list[CameraInfo]:
    """The RealSense devices connected now, in the SDK's order."""
    rs = import_rs()
    try:
        devices = rs.context().query_devices()
        return [_camera_info(rs, d) for d in devices]
    except RuntimeError as e:
        raise SourceError(f"cannot list RealSense cameras: {e}") from e


def _camera_info(rs: ModuleType, device: Any) -> CameraInfo:
    def info(key: Any) -> str:
        return device.get_info(key) if device.supports(key) else ""

    ci = rs.camera_info
    return CameraInfo(info(ci.name), info(ci.serial_number), info(ci.firmware_version), info(ci.usb_type_descriptor))


def select_serials(wanted: tuple[str | None, ...]) -> tuple[str, ...]:
    """The serials of the line's cameras ((top, side), or one of them): the ones named, the rest
    filled with the first connected cameras in order.

    The thesis (4.3.1) uses the serial numbers of the first two cameras found.
    """
    connected = [c.serial for c in list_cameras()]
    if not connected:
        raise SourceError(NO_CAMERA)
    named = [w or None for w in wanted]
    for serial in named:
        if serial is not None and serial not in connected:
            raise SourceError(f"RealSense camera {serial} is not connected; connected: {', '.join(connected)}")
    if len(named) == 2 and named[0] is not None and named[0] == named[1]:
        raise SourceError(f"top and side must be two different cameras, both are {named[0]}")
    spare = iter(s for s in connected if s not in named)
    chosen = [serial if serial is not None else next(spare, None) for serial in named]
    if any(serial is None for serial in chosen):
        raise SourceError(
            f"the top and side views need two RealSense cameras, only {', '.join(connected)} is connected; "
            "plug in a second one, set cameras.side.enabled = false for a line with the top camera only, "
            "or use --source sim / --top PATH --side PATH"
        )
    return tuple(serial for serial in chosen if serial is not None)
