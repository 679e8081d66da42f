"""Ring-coded targets: decoding every code, rejection of what does not read cleanly,
boards partly outside the image, and paper 001's radial-edge centre."""

from functools import lru_cache

import cv2
import numpy as np
import pytest

from sheetgauge.core.camera import CameraModel, project_plane_points
from sheetgauge.core.targets.board import CodedBoardLayout
from sheetgauge.core.targets.codes import valid_codes
from sheetgauge.core.targets.coded import detect_coded_targets
from sheetgauge.sim.reference_render import CodedBoardPattern, coded_board_image, look_at_pose


def _view(img: np.ndarray, H: np.ndarray, size, blur: float = 0.8, noise: float = 1.0, seed: int = 0) -> np.ndarray:
    """A printed board seen through a homography, blurred, noisy, 8-bit."""
    out = cv2.warpPerspective(img.astype(np.float32), H, size, flags=cv2.INTER_CUBIC, borderValue=255.0)
    out = cv2.GaussianBlur(out, (0, 0), blur) if blur > 0 else out
    out = out + np.random.default_rng(seed).normal(0, noise, out.shape).astype(np.float32)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


@lru_cache(maxsize=None)
def _all_codes_board():
    # every valid code on one board, 19 x 18 targets, printed at 60 dpi (about 6 px of
    # centre radius)
    codes = valid_codes()
    cols = 19
    layout = CodedBoardLayout(tuple((c, (k % cols) * 25.0, (k // cols) * 25.0) for k, c in enumerate(codes)))
    return layout, layout.png(60)


def test_every_valid_code_decodes():
    layout, png = _all_codes_board()
    h, w = png.shape
    # mild perspective: 10 % keystone
    src = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
    dst = np.float32([[20, 10], [w + 40, 30], [w + 10, h + 50], [0, h + 20]])
    H = cv2.getPerspectiveTransform(src, dst)
    img = _view(png, H, (w + 60, h + 70))
    found = detect_coded_targets(img, radial=False, ring_fits=False)  # decoding only (centres: below)
    got = sorted(t.code for t in found)
    assert got == sorted(valid_codes())  # all 339, each once, nothing else


def test_board_partly_outside_the_image_reports_only_whole_targets_correctly():
    layout, png = _all_codes_board()
    h, w = png.shape
    crop = png[: h // 4, : w // 3]
    img = _view(crop, np.eye(3), (crop.shape[1], crop.shape[0]))
    found = detect_coded_targets(img)
    px_per_mm = 60 / 25.4
    x0, y0 = layout.extent_mm()[:2]
    x0 -= 5.0
    y0 -= 5.0
    ro = layout.ring_outer_radius_mm * px_per_mm
    expected = {}
    for code, x, y in layout.targets:
        u, v = (x - x0) * px_per_mm - 0.5, (y - y0) * px_per_mm - 0.5
        if ro + 6 < u < crop.shape[1] - ro - 6 and ro + 6 < v < crop.shape[0] - ro - 6:
            expected[code] = (u, v)
    codes = {t.code for t in found}
    assert codes <= {c for c, _, _ in layout.targets}  # no wrong code
    assert set(expected) <= codes and len(codes) <= len(expected) + 12
    for t in found:
        if t.code in expected:
            assert np.hypot(*(np.array(t.center_px) - expected[t.code])) < 0.3


@pytest.mark.parametrize("how", ["blurred", "low_contrast"])
def test_unreadable_targets_are_rejected_not_guessed(how):
    layout, png = _all_codes_board()
    crop = png[:300, :500]
    if how == "blurred":
        img = _view(crop, np.eye(3), (500, 300), blur=7.0, noise=1.0)
    else:
        low = 120 + (crop.astype(np.float32) - 127.5) * (6 / 255)  # 6 grey levels of contrast
        img = _view(low, np.eye(3), (500, 300), blur=0.8, noise=3.0)
    found = detect_coded_targets(img)
    allowed = {c for c, _, _ in layout.targets}
    assert all(t.code in allowed for t in found)
    assert found == []  # nothing reads cleanly here: a clear rejection
    assert len(detect_coded_targets(_view(crop, np.eye(3), (500, 300)))) >= 20  # the same area, readable
    # and what is reported must be the code actually printed there
    px_per_mm = 60 / 25.4
    x0, y0 = layout.extent_mm()[:2]
    for t in found:
        x, y = [(q[1], q[2]) for q in layout.targets if q[0] == t.code][0]
        u, v = (x - x0 + 5) * px_per_mm - 0.5, (y - y0 + 5) * px_per_mm - 0.5
        assert np.hypot(t.center_px[0] - u, t.center_px[1] - v) < 3


def test_radial_centre_is_free_of_the_ellipse_bias_under_tilt():
    # a large target at 50 deg of tilt: the central ellipse's centre is off by tenths of
    # a pixel, the radial-edge centre (paper 001) is not
    cam = CameraModel.from_focal(800 * 0.01, 0.01, (480, 480))
    board = CodedBoardPattern(((1365, 0.0, 0.0),), 20.0, 40.0, 80.0)
    pose = look_at_pose((0.0, 0.0), 800.0, 50.0, 90.0, 7.0)
    img = coded_board_image(cam, pose, board, noise_sigma=0.5, blur_sigma_px=0.9)
    (t,) = detect_coded_targets(img)
    true = project_plane_points(cam, pose, np.zeros((1, 2)))[0]
    assert t.code == 1365 and t.method == "radial" and t.n_radial_edges >= 10
    assert np.hypot(*(np.array(t.center_px) - true)) < 0.03
    assert np.hypot(*(np.array(t.ellipse_center_px) - true)) > 0.1
    d = t.to_dict()
    assert set(d) >= {"code", "center_px", "ellipse_center_px", "method"}


def test_rotated_target_reads_the_same_code():
    cam = CameraModel.from_focal(8.0, 0.01, (300, 300))
    for rot in (0.0, 13.0, 47.0, 200.0):
        board = CodedBoardPattern(((597, 0.0, 0.0),), 10.0, 20.0, 40.0, rotation_deg=(rot,))
        img = coded_board_image(cam, look_at_pose((0, 0), 800, 25, 40, 0), board, noise_sigma=1.0)
        assert [t.code for t in detect_coded_targets(img)] == [597]


def test_small_targets_at_60_degrees_still_decode_and_concentric_centre_is_unbiased():
    # 2.5/5/10 mm targets at ~3.3 px/mm (paper 000's station), tilted 60 degrees: the
    # central circles are about 8 x 4 px
    cam = CameraModel.from_focal(28.0, 0.0055, (800, 600))
    from sheetgauge.core.targets.board import grid_layout_of_codes

    board = CodedBoardPattern(grid_layout_of_codes(3, 4, 40.0))
    pose = look_at_pose((60.0, 40.0), 1545.0, 60.0, 80.0, -15.0)
    img = coded_board_image(cam, pose, board, noise_sigma=1.0, supersample=4)
    found = detect_coded_targets(img)
    truth = {c: project_plane_points(cam, pose, np.array([[x, y]]))[0] for c, x, y in board.targets}
    assert {t.code for t in found} <= set(truth) and len(found) >= 11
    # large target, moderate tilt: the r^2 extrapolation of the three circles' centres
    cam2 = CameraModel.from_focal(800 * 0.01, 0.01, (480, 480))
    big = CodedBoardPattern(((1365, 0.0, 0.0),), 20.0, 40.0, 80.0)
    pose2 = look_at_pose((0.0, 0.0), 800.0, 30.0, 0.0, 0.0)
    (t,) = detect_coded_targets(coded_board_image(cam2, pose2, big, noise_sigma=0.5, blur_sigma_px=0.9))
    true = project_plane_points(cam2, pose2, np.zeros((1, 2)))[0]
    assert t.concentric_center_px is not None
    assert np.hypot(*(np.array(t.concentric_center_px) - true)) < 0.03 < np.hypot(*(np.array(t.ellipse_center_px) - true))
