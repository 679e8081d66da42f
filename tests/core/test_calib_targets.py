"""Circle grids as photographed: clutter, uneven dim light, blur, white on black, a
larger origin dot, a grid partly out of view (the plane image may then show part of
it), and the one target model the API and the core share."""

import numpy as np
import pytest

from sheetgauge.api.target_schemas import TargetError, validate_target
from sheetgauge.core.calibration import calibrate
from sheetgauge.core.camera import CameraModel, PlanePose
from sheetgauge.core.targets.circle_grid import detect_circle_grid
from sheetgauge.core.targets.model import TargetSpec, TargetSpecError
from sheetgauge.sim.sensor import Sensor
from sheetgauge.sim.targets import Clutter, circle_grid_target, render_target, target_pose

CAM = CameraModel.from_focal(6.0, 0.006, (640, 480), (-0.08, 0.05, 0.0, 0.0, 0.0), (322.7, 236.1))
PLANE = PlanePose(np.array([0.01, -0.02, 0.0]), np.array([0.0, 0.0, 900.0]))
GRID = circle_grid_target(10, 10, 25.4, 10.0, origin_diameter_mm=16.0)
SENSOR = Sensor(blur_sigma_px=1.3, read_noise_dn=2.5)


def _scene(tgt, center, tilt, axis, *, bright=False, seed=0, lift=80.0, rot=10.0):
    pose = target_pose(PLANE, tgt, center_xy_mm=center, rotation_deg=rot, tilt_deg=tilt, tilt_axis_deg=axis, lift_mm=lift)
    return render_target(CAM, tgt, pose, sensor=SENSOR, seed=seed, clutter=Clutter(seed=seed, level=0.5), bright_dots=bright)


def _check_labels(dots, truth, absolute=True):
    by = {(p.row, p.col): np.array(p.ellipse_center_px) for p in truth.points}
    err = [np.hypot(*(np.array(d.center_px) - by[(d.row, d.col)])) for d in dots]
    return np.array(err)


@pytest.mark.parametrize("bright", [False, True])
def test_cluttered_dim_grid_with_origin_dot_is_found_whole_with_absolute_labels(bright):
    img, tr = _scene(GRID, (20.0, -10.0), 35.0, 60.0, bright=bright, seed=3)
    assert all(p.in_image for p in tr.points)
    dots = detect_circle_grid(img, 10, 10, polarity="auto", origin_dot=True)
    assert len(dots) == 100 and all(d.absolute for d in dots)
    err = _check_labels(dots, tr)  # labels are the target's own: (0, 0) is the origin dot
    assert err.max() < 0.1, err.max()


def test_grid_partly_out_of_view_keeps_the_origin_dot_labels():
    img, tr = _scene(GRID, (235.0, 40.0), 20.0, 30.0, seed=4, rot=5.0)  # the right columns out of view
    seen = sum(p.in_image for p in tr.points)
    assert 50 < seen < 100
    dots = detect_circle_grid(img, 10, 10, origin_dot=True)
    assert 50 <= len(dots) <= seen and all(d.absolute for d in dots)
    assert _check_labels(dots, tr).max() < 0.1


def test_plane_image_may_show_part_of_a_grid_with_an_origin_dot():
    tgt = circle_grid_target(8, 8, 25.4, 10.0, origin_diameter_mm=16.0)
    views = []
    for k, (cx, cy, tilt, axis) in enumerate([(-90, -60, 40, 0), (90, -60, 45, 70), (-90, 60, 40, 140), (90, 60, 45, 210),
                                              (0, 0, 35, 280), (0, -80, 30, 330), (-120, 0, 40, 100)]):
        img, _ = _scene(tgt, (cx, cy), tilt, axis, seed=10 + k, lift=100.0)
        views.append((f"v{k}", img))
    flat = target_pose(PLANE, tgt, center_xy_mm=(230.0, 0.0), rotation_deg=2.0)
    pim, ptr = render_target(CAM, tgt, flat, sensor=SENSOR, seed=99, clutter=Clutter(seed=99))
    assert sum(p.in_image for p in ptr.points) < 64
    res = calibrate(views, tgt.to_dict(), pim)
    assert res.plane_image.points_found < 64
    assert abs(res.camera.fx - CAM.fx) / CAM.fx < 0.005
    assert abs(res.plane.camera_height_mm - PLANE.camera_height_mm) < 0.005 * PLANE.camera_height_mm
    # the same partial plane image without the origin dot is refused: its origin would be a guess
    plain = {**tgt.to_dict(), "origin_diameter_mm": None}
    from sheetgauge.core.calibration import PlaneTargetNotFoundError

    with pytest.raises(PlaneTargetNotFoundError, match="whole"):
        calibrate(views, plain, pim, plane_target={**plain})


BAD_TARGETS = [
    {"type": "circle_grid", "rows": 2, "cols": 7, "pitch_mm": 10, "diameter_mm": 5},  # the 2-row grid
    {"type": "circle_grid", "rows": 7, "cols": 7, "pitch_mm": 10, "diameter_mm": 12},
    {"type": "circle_grid", "rows": 7, "cols": 7, "pitch_mm": 10, "diameter_mm": 5, "origin_diameter_mm": 4},
    {"type": "circle_grid", "rows": 7, "cols": 7, "pitch_mm": 10, "diameter_mm": 5, "layout": "hex"},
    {"type": "circle_grid", "rows": 100, "cols": 100, "pitch_mm": 10, "diameter_mm": 5},
    {"type": "chessboard", "rows": 2, "cols": 9, "square_mm": 20},
    {"type": "charuco", "rows": 6, "cols": 8, "square_mm": 20, "marker_mm": 25, "dictionary": "DICT_5X5_100"},
    {"type": "charuco", "rows": 20, "cols": 20, "square_mm": 20, "marker_mm": 15, "dictionary": "DICT_4X4_50"},
    {"type": "coded_targets", "center_radius_mm": 5, "ring_inner_radius_mm": 4, "ring_outer_radius_mm": 20,
     "targets": [{"code": 5, "x_mm": 0, "y_mm": 0}] * 4},
]
GOOD_TARGETS = [
    {"type": "circle_grid", "rows": 3, "cols": 3, "pitch_mm": 10, "diameter_mm": 5},
    {"type": "circle_grid", "rows": 11, "cols": 4, "pitch_mm": 20, "diameter_mm": 12, "layout": "asymmetric"},
    {"type": "chessboard", "rows": 7, "cols": 9, "square_mm": 20},
    {"type": "charuco", "rows": 6, "cols": 8, "square_mm": 20, "marker_mm": 15, "dictionary": "DICT_5X5_100"},
]


@pytest.mark.parametrize("raw", BAD_TARGETS + GOOD_TARGETS)
def test_the_api_refuses_exactly_what_the_core_refuses(raw):
    try:
        TargetSpec.from_dict(raw)
        core_ok = True
    except TargetSpecError:
        core_ok = False
    try:
        canon = validate_target(raw)
        api_ok = True
    except TargetError:
        api_ok = False
    assert api_ok == core_ok == (raw in GOOD_TARGETS)
    if api_ok:
        assert TargetSpec.from_dict(canon) == TargetSpec.from_dict(raw)  # the canonical form reads back the same


def test_sim_and_core_share_the_target_geometry():
    asym = circle_grid_target(11, 4, 20.0, 12.0, layout="asymmetric")
    spec = TargetSpec.from_dict(asym.to_dict())
    assert isinstance(asym, TargetSpec) and spec == asym  # the simulator renders the core's one model
    assert spec.object_points_mm()[5].tolist() == [60.0, 20.0]  # row 1, col 1: ((2·1 + 1)·20, 20)
    assert GRID.radii_mm()[0] == 8.0 and GRID.radii_mm()[1] == 5.0


@pytest.mark.parametrize("bright", [True, False])
def test_uneven_light_does_not_shift_the_dot_centres(bright):
    # The light falls off across the image (Clutter: ±25 % over it). Each dot's edge
    # fit shares grey levels over the dot; with the dot's median levels the whole dot
    # moved ~0.012 px down the light's gradient (dark dots toward the dimmer side, white
    # dots toward the brighter side): a systematic error of each view, half the dots'
    # RMS, which tilted views turned into a focal-length error (issue 11, white on black).
    errs = []
    for seed, (center, tilt, axis) in enumerate([((20.0, -10.0), 10.0, 60.0), ((-60.0, 30.0), 25.0, 150.0)]):
        img, tr = _scene(GRID, center, tilt, axis, bright=bright, seed=20 + seed)
        dots = detect_circle_grid(img, 10, 10, polarity="bright" if bright else "dark", origin_dot=True)
        assert len(dots) == 100
        by = {(p.row, p.col): np.array(p.ellipse_center_px) for p in tr.points}
        errs += [np.array(d.center_px) - by[(d.row, d.col)] for d in dots]
    errs = np.array(errs)
    mean = errs.mean(axis=0)
    # the light's gradient here points to -u, -v: the old shift was ~(+0.012, +0.010) px
    # for dark dots and ~(-0.009, -0.008) px for white ones; the mean of 200 dots' noise
    # is ~0.002 px
    assert np.hypot(*mean) < 0.005, mean
    assert np.sqrt(np.mean(np.sum(errs**2, axis=1))) < 0.04
