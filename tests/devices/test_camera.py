"""Camera backends that need no hardware: OpenCV on an image sequence (the real
cv2.VideoCapture path), the folder camera, the GenICam backend's clear errors, and the
time bound on a stuck driver."""

import os
import time

import cv2
import numpy as np
import pytest

from sheetgauge.devices.camera import Camera, FolderCamera, GenICamCamera, OpenCVCamera, to_grey
from sheetgauge.devices.errors import DeviceError


def _write(path, value, shape=(30, 40), colour=True, dtype=np.uint8):
    img = np.full(shape + ((3,) if colour else ()), value, dtype)
    assert cv2.imwrite(str(path), img)


def test_to_grey_keeps_depth_and_converts_colour():
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 2] = 200  # pure red
    g = to_grey(bgr)
    assert g.shape == (4, 5) and g.dtype == np.uint8 and g[0, 0] == round(0.299 * 200)
    g16 = to_grey(np.full((3, 3), 4000, np.uint16))
    assert g16.dtype == np.uint16 and g16[0, 0] == 4000
    with pytest.raises(ValueError):
        to_grey(np.zeros(5))


def test_opencv_backend_reads_frames_through_videocapture(tmp_path):
    for i in range(4):
        _write(tmp_path / f"img_{i:03d}.png", 20 * (i + 1))
    cam = OpenCVCamera(str(tmp_path / "img_%03d.png"), flush_frames=1)
    first = cam.grab()
    assert first.shape == (30, 40) and first.dtype == np.uint8
    assert first[0, 0] == 40  # frame 0 flushed, frame 1 returned
    assert cam.state().state == "connected" and cam.state().info["width"] == 40
    assert cam.grab()[0, 0] == 80
    with pytest.raises(DeviceError) as ei:  # the sequence is exhausted: no frame
        cam.grab()
    assert ei.value.code == "camera_unavailable" and "no frame" in ei.value.detail
    cam.close()


def test_opencv_backend_missing_device_is_camera_unavailable():
    cam = OpenCVCamera("97", timeout_s=5)
    with pytest.raises(DeviceError) as ei:
        cam.grab()
    assert ei.value.code == "camera_unavailable" and ei.value.http_status == 503
    assert "'97'" in ei.value.detail
    assert cam.state().state == "error"


def test_folder_camera_returns_each_new_file_once_oldest_first(tmp_path):
    _write(tmp_path / "b.png", 10)
    os.utime(tmp_path / "b.png", ns=(1_000_000_000, 1_000_000_000))
    _write(tmp_path / "a.tif", 20, dtype=np.uint16)
    os.utime(tmp_path / "a.tif", ns=(2_000_000_000, 2_000_000_000))
    (tmp_path / "notes.txt").write_text("not an image")
    _write(tmp_path / ".hidden.png", 99)
    outside = tmp_path.parent / f"{tmp_path.name}-outside.png"
    _write(outside, 77)
    (tmp_path / "link.png").symlink_to(outside)
    cam = FolderCamera(tmp_path, timeout_s=0.4, poll_s=0.02)
    assert cam.grab()[0, 0] == 10 and cam.last_file == "b.png"
    f = cam.grab()
    assert f[0, 0] == 20 and f.dtype == np.uint16 and cam.last_file == "a.tif"
    with pytest.raises(DeviceError) as ei:
        cam.grab()
    assert ei.value.code == "camera_timeout" and ei.value.http_status == 504
    _write(tmp_path / "c.bmp", 30)  # a station drops a new file
    assert cam.grab()[0, 0] == 30


def test_folder_camera_cycle_mode_and_unreadable_file(tmp_path):
    _write(tmp_path / "1.png", 1)
    _write(tmp_path / "2.png", 2)
    cam = FolderCamera(tmp_path, mode="cycle")
    assert [int(cam.grab()[0, 0]) for _ in range(3)] == [1, 2, 1]
    (tmp_path / "3.png").write_bytes(b"\x89PNG truncated")
    cam2 = FolderCamera(tmp_path, mode="cycle")
    cam2._cycle_index = 2
    with pytest.raises(DeviceError) as ei:
        cam2.grab()
    assert ei.value.code == "camera_error" and "3.png" in ei.value.detail


def test_folder_camera_missing_folder(tmp_path):
    with pytest.raises(DeviceError) as ei:
        FolderCamera(tmp_path / "nope").grab()
    assert ei.value.code == "camera_unavailable" and "does not exist" in ei.value.detail


def test_genicam_without_harvesters_or_producer_says_what_to_do(tmp_path):
    cam = GenICamCamera(None)
    with pytest.raises(DeviceError) as ei:
        cam.grab()
    assert ei.value.code == "camera_unavailable"
    try:
        import harvesters  # noqa: F401
    except ImportError:
        assert "sheetgauge[genicam]" in ei.value.detail
    else:
        assert "SHEETGAUGE_GENICAM_CTI" in ei.value.detail


class _StuckCamera(Camera):
    backend = "stuck"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.hang = True

    def _grab(self):
        if self.hang:
            time.sleep(1.0)
        return np.zeros((2, 2), np.uint8)


def test_a_stuck_driver_call_is_a_bounded_camera_timeout():
    cam = _StuckCamera(timeout_s=0.2)
    t0 = time.monotonic()
    with pytest.raises(DeviceError) as ei:
        cam.grab()
    assert ei.value.code == "camera_timeout" and time.monotonic() - t0 < 0.9
    assert cam.state().state == "error"
    cam.hang = False
    assert cam.grab().shape == (2, 2)
    assert cam.state().state == "connected"


def test_station_probe_reports_a_missing_camera_before_any_capture(tmp_path):
    from sheetgauge.devices.station import Station

    station = Station("s", OpenCVCamera("97"), None, thickness_source="none")
    station.probe()
    cam = station.devices()[0]
    assert cam["state"] == "error" and cam["last_error"]["code"] == "camera_unavailable"
    assert cam["last_error"]["action"] == "open"
