"""The distortion model is chosen from the data: k3 and k2 are fixed at 0 when the views
cannot determine them (small station: a long lens on a 640 x 480 sensor, where k2 came
out anywhere between -7 and 47), and kept when they are well determined. The standard
deviations are honest for poorly determined coefficients (OpenCV's are not)."""

import json

import cv2
import numpy as np
import pytest

from sheetgauge.core.calibration import (
    CalibrationError,
    _choose_distortion_model,
    _Observation,
    _zhang,
    calibrate,
)
from sheetgauge.core.camera import CameraModel, project_plane_points
from sheetgauge.sim.reference_render import look_at_pose

GRID = {"type": "circle_grid", "rows": 5, "cols": 6, "pitch_mm": 10.0, "diameter_mm": 5.0, "plate_thickness_mm": 0.0}
POSES = [
    dict(tilt_deg=25, tilt_axis_deg=0, lift_mm=10),
    dict(tilt_deg=25, tilt_axis_deg=90, rotation_deg=10, lift_mm=10),
    dict(tilt_deg=30, tilt_axis_deg=45, rotation_deg=-8, lift_mm=10),
]


@pytest.fixture(scope="module")
def small_station_views():
    # the frontend's calibration scene: small station (640 x 480 at 0.15 mm/px), 3 poses
    from sheetgauge.sim import SimStation
    from sheetgauge.core.targets.model import TargetSpec
    from sheetgauge.sim.targets import render_target, target_pose

    st = SimStation.small(image_size=(640, 480), mm_per_px=0.15)
    tgt = TargetSpec.from_dict(GRID)
    imgs = [(f"p{i}", render_target(st.camera, tgt, target_pose(st.plane, tgt, **kw), seed=10 + i)[0]) for i, kw in enumerate(POSES)]
    plane = render_target(st.camera, tgt, target_pose(st.plane, tgt), seed=19)[0]
    return st, imgs, plane


def test_undetermined_high_orders_are_fixed_and_reported(small_station_views):
    st, imgs, plane = small_station_views
    res = calibrate(imgs, GRID, plane)
    d = json.loads(json.dumps(res.to_dict()))
    fixed = {f["coefficient"]: f for f in d["fixed_distortion"]}
    assert set(fixed) == {"k2", "k3"}
    for f in fixed.values():
        assert f["reason"] and f["std"] > abs(f["estimate"]) / 3
    assert d["dist_coeffs"][1] == 0.0 and d["dist_coeffs"][4] == 0.0
    assert d["std_deviations"]["k2"] == 0.0 and d["std_deviations"]["k3"] == 0.0
    # what remains is physical and close to the truth (k1 = -0.02)
    assert abs(res.camera.dist_coeffs[0] - st.camera.dist_coeffs[0]) < 3 * res.std_intrinsics["k1"] + 1e-3
    assert abs(res.camera.fx / st.camera.fx - 1) < 1e-3
    assert abs(res.plane.camera_height_mm - st.plane.camera_height_mm) < 0.5
    # everything free: k2 is an unphysical number, and its (honest) standard deviation says so
    full = calibrate(imgs, GRID, plane, distortion_model="full")
    assert full.fixed_distortion == ()
    assert full.std_intrinsics["k2"] > 3 and full.std_intrinsics["k2"] > abs(full.camera.dist_coeffs[1]) / 3
    with pytest.raises(CalibrationError, match="distortion_model"):
        calibrate(imgs, GRID, plane, distortion_model="k1")


def _exact_views(cam, poses, rng, noise_px):
    xy = np.array([[c * 10.0, r * 10.0] for r in range(9) for c in range(11)])
    obs = []
    for k, p in enumerate(poses):
        px = project_plane_points(cam, p, xy, 0.0) + rng.normal(0, noise_px, (len(xy), 2))
        obs.append(_Observation(f"v{k}", xy, px, np.full(len(xy), np.nan), len(xy)))
    return obs


def test_determined_k2_is_kept_and_std_matches_the_scatter():
    # a wide lens with strong k2 seen over the whole field: k2 stays free, k3 (truth 0) is fixed
    cam = CameraModel.from_focal(6.0, 0.0055, (640, 480), (-0.25, 0.12, 0.0, 0.0, 0.0), (320.0, 240.0))
    poses = [look_at_pose((50.0, 40.0), 230.0, t, a, s) for t, a, s in [(0, 0, 0), (30, 0, 10), (35, 90, -10), (40, 45, 5), (30, 135, 20), (35, 200, -5), (25, 300, 15), (45, 250, 0)]]
    rng = np.random.default_rng(3)
    k2s, sds = [], []
    for _ in range(6):
        obs = _exact_views(cam, poses, rng, 0.02)
        pts = [o.measured_px for o in obs]
        fit, fixed, why = _choose_distortion_model(obs, pts, cam.image_size, _zhang(obs, pts, cam.image_size, None))
        assert fixed == ["k3"]  # a null k3 kept free would multiply k2's sd ~6 times (0.058, not 0.0095)
        k2s.append(fit[1].dist_coeffs[1])
        sds.append(fit[4][5])
    assert abs(np.mean(k2s) - 0.12) < 4 * np.mean(sds) / np.sqrt(len(k2s))
    # the Jacobian standard deviation is the scatter's (within the sampling error of 6 draws)
    assert 0.4 < np.std(k2s, ddof=1) / np.mean(sds) < 2.0


def _field_error_px(dist, cam) -> float:
    """Largest difference over the image between the true lens distortion and ``dist``'s (px)."""
    u, v = np.meshgrid(np.linspace(0, cam.image_size[0] - 1, 17), np.linspace(0, cam.image_size[1] - 1, 13))
    xy = cam.undistort_normalized(np.column_stack([u.ravel(), v.ravel()]))
    est = CameraModel(cam.camera_matrix, np.asarray(dist, float), cam.image_size)
    return float(np.max(np.linalg.norm(cam.normalized_to_pixels(xy) - est.normalized_to_pixels(xy), axis=1)))


def test_k2_two_sigma_from_zero_is_kept_rather_than_biasing_k1():
    # a small board (140 x 100 mm) 1 m in front of a 640 x 480 camera with k1 -0.08,
    # k2 0.05 (bench_calibration Part C): k2 is only ~2 sigma from 0. Fixing it at 0 (a
    # test of significance at 3 sigma did) pulls k1 toward 0 and bends the field.
    cam = CameraModel.from_focal(6.0, 0.006, (640, 480), (-0.08, 0.05, 0.0, 0.0, 0.0), (322.7, 236.1))
    xy = np.array([[c * 20.0, r * 20.0] for r in range(6) for c in range(8)])
    poses = [look_at_pose((70.0, 50.0), 1000.0, t, a, s, off) for t, a, s, off in [
        (20, 0, 0, (-120, -90)), (35, 60, 10, (120, -90)), (45, 120, -10, (-120, 90)), (30, 180, 5, (120, 90)),
        (40, 240, 20, (0, 0)), (25, 300, -5, (-150, 0)), (50, 30, 15, (150, 0)), (35, 90, 0, (0, -110)),
        (40, 150, -15, (0, 110))]]
    rng = np.random.default_rng(2)
    obs = []
    for k, p in enumerate(poses):
        px = project_plane_points(cam, p, xy, 0.0) + rng.normal(0, 0.01, (len(xy), 2))
        obs.append(_Observation(f"v{k}", xy, px, np.full(len(xy), np.nan), len(xy)))
    pts = [o.measured_px for o in obs]
    k3_fixed = _zhang(obs, pts, cam.image_size, None, ["k3"])
    both_fixed = _zhang(obs, pts, cam.image_size, None, ["k3", "k2"])
    z2 = k3_fixed[1].dist_coeffs[1] / k3_fixed[4][5]
    assert 1.5 < z2 < 3.0  # the case this test is about
    fit, fixed, why = _choose_distortion_model(obs, pts, cam.image_size, _zhang(obs, pts, cam.image_size, None))
    assert fixed == ["k3"] and why[0]["coefficient"] == "k3" and "sigma" in why[0]["reason"]
    k1, k1_sd = fit[1].dist_coeffs[0], fit[4][4]
    assert abs(k1 - (-0.08)) < 3 * k1_sd
    # what fixing k2 would have given: k1 many of its standard deviations off, and a field
    # error well above the chosen model's
    assert abs(both_fixed[1].dist_coeffs[0] - (-0.08)) > 3 * both_fixed[4][4]
    assert _field_error_px(fit[1].dist_coeffs, cam) < 0.5 * _field_error_px(both_fixed[1].dist_coeffs, cam)
