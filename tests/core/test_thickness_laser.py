"""Thickness conversion and the laser: spot location, triangulation calibration."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from measure_synth import near_station, plate_part  # noqa: E402

from sheetgauge.core.camera import project_plane_points  # noqa: E402
from sheetgauge.core.thickness import (  # noqa: E402
    LaserCalibration,
    LaserCalibrationError,
    LaserSpotError,
    locate_laser_spot,
    paper_eq13,
    to_plane,
)


def test_to_plane_inverts_projection_at_height_with_a_tilted_camera():
    st = near_station()
    cam, plane = st.camera, st.plane
    xy = np.array([[10.0, -20.0], [-30.0, 15.0], [0.0, 0.0]])
    px = project_plane_points(cam, plane, xy, 7.0)
    assert np.allclose(to_plane(cam, plane, px, 7.0), xy, atol=1e-9)
    # the paper's eq. 13 is the same for a straight-down, distortion-free view
    H = 1000.0
    p = np.array([[100.0, -50.0]])
    top = p * (H - 7.0) / H  # where a top point seen at p lands on z = 0 ... inverted:
    assert np.allclose(paper_eq13(p, np.zeros(2), H, 7.0), p - p * 7.0 / H)
    assert top.shape == (1, 2)


def _spot_image(c, sigma=2.5, peak=180.0, shape=(120, 160), bg=12.0, noise=1.0, seed=0):
    y, x = np.mgrid[: shape[0], : shape[1]]
    img = bg + peak * np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2) / (2 * sigma**2))
    img += np.random.default_rng(seed).normal(0, noise, shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_spot_is_found_to_subpixel_precision():
    errs = []
    for k, c in enumerate([(40.3, 60.7), (101.55, 33.2), (80.0, 80.49)]):
        s = locate_laser_spot(_spot_image(c, seed=k))
        errs.append(np.hypot(*(s.center_px - c)))
    assert max(errs) < 0.05
    with pytest.raises(LaserSpotError):
        locate_laser_spot(np.full((50, 50), 30, np.uint8))


def test_laser_calibration_from_simulated_gauge_heights():
    from sheetgauge.sim import Laser

    # a 45° laser aimed into this small field, onto the plate's solid top
    st = near_station().replace(laser=Laser.aimed_at((5.0, -5.0), distance_mm=300.0, spot_sigma_mm=0.4))
    heights = [0.0, 4.0, 10.0]
    spots = []
    for h in heights:
        part = plate_part(h, holes=False) if h > 0 else None
        img, lt = st.render_laser(part, seed=int(h))
        spots.append(locate_laser_spot(img).center_px)
    cal = LaserCalibration.fit(spots, heights)
    assert cal.residual_mm < 0.02
    img, lt = st.render_laser(plate_part(6.0, holes=False), seed=11)
    assert cal.height_from_spot(locate_laser_spot(img)) == pytest.approx(lt.height_mm, abs=0.03)
    # two heights are enough (linear in the displacement)
    cal2 = LaserCalibration.fit(spots[:2], heights[:2])
    assert cal2.height_from_spot(spots[1]) == pytest.approx(4.0, abs=1e-9)
    # a record round trip
    again = LaserCalibration.from_dict(cal.to_dict())
    assert again.height_from_spot(spots[2]) == pytest.approx(cal.height_from_spot(spots[2]))
    with pytest.raises(LaserCalibrationError):
        LaserCalibration.fit(spots[:2], [3.0, 3.0])
    with pytest.raises(LaserSpotError, match="off the calibrated laser line"):
        cal.height_from_spot(np.array(spots[0]) + 40 * np.array([-cal.direction[1], cal.direction[0]]))


def test_fast_back_projection_matches_the_camera_model():
    from sheetgauge.core.camera import backproject_to_plane
    from sheetgauge.core.thickness import lift, to_plane_fast, to_plane_near
    from sheetgauge.sim import SimStation

    st = SimStation.default()  # distortion and a tilted plane
    cam, plane = st.camera, st.plane
    rng = np.random.default_rng(3)
    px = rng.uniform((0, 0), cam.image_size, (500, 2))
    xy0 = backproject_to_plane(cam, plane, px, 0.0)
    # a ray is straight: its point at height h follows from its ground point
    assert np.abs(lift(plane, xy0, 7.5) - backproject_to_plane(cam, plane, px, 7.5)).max() < 1e-9
    # Newton from nearby known points agrees with the full undistortion
    near = px + rng.normal(0, 3.0, px.shape)
    assert np.abs(to_plane_near(cam, plane, near, xy0, 4.0) - backproject_to_plane(cam, plane, near, 4.0)).max() < 1e-8
    # and from the distortion-free ray alone
    assert np.abs(to_plane_fast(cam, plane, px, 2.0) - backproject_to_plane(cam, plane, px, 2.0)).max() < 1e-8
