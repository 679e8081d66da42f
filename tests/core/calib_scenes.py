"""Small synthetic target scenes shared by the target and calibration tests (rendered
exactly by ``sim.reference_render``: 8x fine grid near edges, Gaussian PSF, noise)."""

from functools import lru_cache

import numpy as np

from sheetgauge.core.camera import CameraModel
from sheetgauge.sim.reference_render import CircleGridPattern, circle_grid_image, look_at_pose

GRID = CircleGridPattern(rows=7, cols=7, pitch_mm=10.0, diameter_mm=5.0)
GRID_JSON = {"type": "circle_grid", "rows": 7, "cols": 7, "pitch_mm": 10.0, "diameter_mm": 5.0, "plate_thickness_mm": 0.0}


def small_camera() -> CameraModel:
    # 640 x 480, 8 mm lens, 5.5 um pixels, some distortion, principal point off-centre
    return CameraModel.from_focal(8.0, 0.0055, (640, 480), (-0.06, 0.05, 3e-4, -2e-4, 0.0), (322.7, 236.1))


def grid_poses():
    c = (30.0, 30.0)
    spec = [
        (380, 35, 0, 0, (-25, -15)),
        (400, 40, 90, 20, (25, 15)),
        (420, 45, 45, -15, (-20, 20)),
        (390, 30, 135, 30, (22, -18)),
        (410, 50, 200, 5, (0, 0)),
        (430, 38, 300, -30, (15, 10)),
        (400, 25, 250, 60, (-10, -20)),
    ]
    return [look_at_pose(c, d, t, a, s, o) for d, t, a, s, o in spec]


@lru_cache(maxsize=None)
def grid_images(noise: float = 1.0):
    cam = small_camera()
    rng = np.random.default_rng(5)
    return tuple(circle_grid_image(cam, p, GRID, noise_sigma=noise, rng=rng, supersample=4) for p in grid_poses())


def flat_pose():
    return look_at_pose((30.0, 30.0), 400.0, 4.0, 30.0, 8.0, (3.0, -4.0))


@lru_cache(maxsize=None)
def flat_grid_image(noise: float = 1.0):
    return circle_grid_image(small_camera(), flat_pose(), GRID, noise_sigma=noise, rng=np.random.default_rng(9), supersample=4)
