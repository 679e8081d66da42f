"""The camera model agrees with OpenCV and inverts itself exactly."""

import cv2
import numpy as np
import pytest

from sheetgauge.core.camera import CameraModel, PlanePose, backproject_to_plane, project_plane_points


@pytest.fixture
def station():
    cam = CameraModel.from_focal(28.0, 0.0055, (3296, 2472), dist_coeffs=(-0.08, 0.1, 3e-4, -2e-4, -0.02))
    plane = PlanePose(np.array([0.06, -0.04, 0.02]), np.array([-12.0, 7.0, 1400.0]))
    return cam, plane


def test_projection_matches_opencv(station):
    cam, plane = station
    xy = np.random.default_rng(1).uniform(-450, 450, (500, 2))
    ours = project_plane_points(cam, plane, xy, 3.0)
    theirs, _ = cv2.projectPoints(plane.to_camera(xy, 3.0), np.zeros(3), np.zeros(3), cam.camera_matrix, cam.dist_coeffs)
    assert np.abs(ours - theirs.reshape(-1, 2)).max() < 1e-9


@pytest.mark.parametrize("height_mm", [0.0, 1.0, 10.0])
def test_backprojection_inverts_projection_at_any_height(station, height_mm):
    cam, plane = station
    xy = np.random.default_rng(2).uniform(-480, 480, (500, 2))
    px = project_plane_points(cam, plane, xy, height_mm)
    assert np.abs(backproject_to_plane(cam, plane, px, height_mm) - xy).max() < 1e-8


def test_height_is_toward_the_camera_whatever_the_frame_handedness(station):
    cam, plane = station
    flipped = PlanePose.from_matrix(plane.R @ np.diag([1.0, -1.0, -1.0]), plane.tvec)
    for p in (plane, flipped):
        top = p.to_camera(np.zeros((1, 2)), 5.0)[0]
        bottom = p.to_camera(np.zeros((1, 2)), 0.0)[0]
        assert np.linalg.norm(top) < np.linalg.norm(bottom)  # raised point is nearer the camera
        assert p.raised(5.0).camera_height_mm == pytest.approx(p.camera_height_mm - 5.0)


def test_thick_edge_parallax_scales_with_distance_from_nadir():
    cam = CameraModel.from_focal(28.0, 0.0055, (3296, 2472))
    plane = PlanePose(np.array([np.pi, 0.0, 0.0]), np.array([0.0, 0.0, 1400.0]))  # camera looking straight down
    # a point at height T seen in the image lies, on the plane, farther from the nadir by T*r/(H-T)
    px = project_plane_points(cam, plane, np.array([[300.0, 0.0]]), 5.0)
    on_plane = backproject_to_plane(cam, plane, px, 0.0)[0]
    assert on_plane[0] == pytest.approx(300.0 * 1400.0 / (1400.0 - 5.0), rel=1e-12)
