"""Building the station from the settings."""

import cv2
import numpy as np
import pytest

from sheetgauge.devices.camera import FolderCamera, OpenCVCamera
from sheetgauge.devices.config import DeviceConfig, build_station
from sheetgauge.devices.sim_camera import SimCamera
from sheetgauge.settings import Settings


def test_defaults_are_the_simulated_station():
    station = build_station(DeviceConfig.from_settings(Settings(sim_scene='{"station": "small", "part": "small"}')))
    try:
        assert isinstance(station.camera, SimCamera) and station.camera.laser is station.simulators[0]
        assert station.thickness_source == "laser" and station.backends["laser"] == "sim"
        assert station.laser.identify()["model"] == "SGL-45-sim"  # a real pyserial link to the pty
        assert station.notes == []
    finally:
        station.close()
    assert not station.simulators[0].plugged


def test_a_uvc_camera_without_laser_settings(monkeypatch, tmp_path):
    monkeypatch.setenv("SHEETGAUGE_CAMERA_BACKEND", "opencv")
    monkeypatch.setenv("SHEETGAUGE_CAMERA_DEVICE", "/dev/video0")
    monkeypatch.setenv("SHEETGAUGE_CAMERA_WIDTH", "1920")
    monkeypatch.setenv("SHEETGAUGE_CAMERA_EXPOSURE", "150")
    station = build_station(DeviceConfig.from_settings(Settings()))
    try:
        cam = station.camera
        assert isinstance(cam, OpenCVCamera) and cam.device == "/dev/video0" and cam.width == 1920
        assert cam._wanted == (150.0, None)
        assert station.laser is None and station.thickness_source == "none"
        assert any("LASER_BACKEND=sim ignored" in n for n in station.notes)
    finally:
        station.close()


def test_folder_camera_and_serial_laser(tmp_path):
    from sheetgauge.devices.sim_serial import SimulatedLaser

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((4, 4), np.uint8))
    with SimulatedLaser(link_dir=tmp_path) as sim:
        cfg = DeviceConfig(camera_backend="folder", camera_folder=str(tmp_path), laser_backend="serial",
                           laser_port=sim.url, thickness_source="none", data_dir=str(tmp_path / "d"))
        station = build_station(cfg)
        try:
            assert isinstance(station.camera, FolderCamera)
            frames = station.capture()
            assert frames.backlit.shape == (4, 4) and frames.spot is None
            assert "SGL-45-sim" == station.laser.identify()["model"]
        finally:
            station.close()


@pytest.mark.parametrize("cfg, words", [
    (DeviceConfig(camera_backend="webcam"), "SHEETGAUGE_CAMERA_BACKEND"),
    (DeviceConfig(camera_backend="folder"), "SHEETGAUGE_CAMERA_FOLDER"),
    (DeviceConfig(laser_backend="serial"), "SHEETGAUGE_LASER_PORT"),
    (DeviceConfig(laser_backend="usb"), "SHEETGAUGE_LASER_BACKEND"),
    (DeviceConfig(sim_scene="{not json"), "SHEETGAUGE_SIM_SCENE"),
    (DeviceConfig(sim_scene='{"colour": "red"}'), "unknown simulated-scene fields"),
])
def test_bad_settings_say_which_setting(cfg, words):
    with pytest.raises(ValueError, match=words):
        build_station(cfg)
