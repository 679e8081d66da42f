"""Calibrate, activate and measure in mm through the real server, with images rendered
from a known camera: the service must give exactly what the core gives on the same
inputs, and mm results must sit where the known camera puts them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from service_helpers import backlit_part, encode, wait_status

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "core"))
import calib_scenes  # noqa: E402  (tests/core, put on the path above)


def test_calibrate_activate_measure_in_mm_over_http(live_server_factory):
    from sheetgauge.core.calibration import calibrate, camera_and_plane
    from sheetgauge.core.camera import backproject_to_plane

    poses = calib_scenes.grid_images()
    flat = calib_scenes.flat_grid_image()
    target = calib_scenes.GRID_JSON
    server = live_server_factory(SHEETGAUGE_WORKERS=1)
    with server.client(timeout=120) as c:
        files = [("images", (f"v{k}.png", encode(im, ".png"), "image/png")) for k, im in enumerate(poses)]
        files.append(("plane_image", ("flat.png", encode(flat, ".png"), "image/png")))
        r = c.post("/api/v1/calibrations", data={"target": json.dumps(target)}, files=files)
        assert r.status_code in (201, 202), r.text
        cal = wait_status(c, f"/api/v1/calibrations/{r.json()['id']}", timeout_s=180)
        assert cal["status"] == "done", cal

        direct = calibrate([(f"v{k}.png", im) for k, im in enumerate(poses)], target, flat).to_dict()
        for field in ("rms_reprojection_px", "mean_reprojection_px", "image_size", "camera_matrix", "dist_coeffs",
                      "mm_per_px"):
            assert np.allclose(cal[field], direct[field], rtol=1e-9, atol=1e-12), field
        for key in ("rvec", "tvec", "camera_height_mm"):
            assert np.allclose(cal["plane"][key], direct["plane"][key], rtol=1e-9, atol=1e-12), key
        assert [p["name"] for p in cal["per_image"]] == [p["name"] for p in direct["per_image"]]
        assert cal["image_size"] == [640, 480]

        assert c.post(f"/api/v1/calibrations/{cal['id']}/activate").json()["active"] is True
        part = backlit_part(640, 480)  # a hole centred on pixel (320, 240)
        r = c.post("/api/v1/measurements", data={"thickness_mm": "0", "serial_number": "MM-1"},
                   files={"image": ("part.png", encode(part, ".png"), "image/png")})
        assert r.status_code in (201, 202), r.text
        m = wait_status(c, f"/api/v1/measurements/{r.json()['id']}", timeout_s=180)
    assert m["status"] == "done", m
    assert m["units"] == "mm" and m["calibration_id"] == cal["id"] and m["thickness_source"] == "given"
    camera, plane = camera_and_plane(cal)
    expected = backproject_to_plane(camera, plane, np.array([[320.0, 240.0]]), 0.0)[0]
    (hole,) = [h for h in m["features"]["circles"] if h.get("kind") == "hole"]
    assert np.allclose(hole["center_px"], [320, 240], atol=0.2)
    assert np.allclose(hole["center"], expected, atol=0.05)  # mm on the measurement plane
