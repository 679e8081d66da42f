"""Parts through the camera: thin edges land on the projected line, a thick part's wall
shows where the geometry says, and the silhouette agrees with brute-force ray casting."""

import math

import numpy as np
import pytest

from sheetgauge.core.camera import CameraModel, PlanePose, backproject_to_plane, project_plane_points
from sheetgauge.sim import (
    Backlight,
    CircleHole,
    Part,
    Sensor,
    SurfaceGreys,
    part_layers,
    render_part,
    rounded_polygon,
    small_part,
)

FLAT = Backlight(level=0.9, radial_falloff=0.0, gradient=(0.0, 0.0))


def _camera(size=(320, 240), f_px=3000.0, dist=(0.0, 0.0, 0.0, 0.0, 0.0)):
    w, h = size
    K = np.array([[f_px, 0, (w - 1) / 2], [0, f_px, (h - 1) / 2], [0, 0, 1.0]])
    return CameraModel(K, np.array(dist), size)


def test_thin_part_straight_edge_lands_on_the_projected_line_to_0_01_px():
    # small part, 0.1 mm/px at 300 mm, tilted plane, distortion: the left edge l1
    cam = _camera((400, 300), 3000.0, (-0.15, 0.05, 2e-4, -1e-4, 0.0))
    plane = PlanePose(np.array([0.05, -0.04, 0.02]), np.array([5.0, -1.0, 300.0]))
    part = small_part(0.0).placed((18.0, 0.0))
    sensor = Sensor(bits=16, blur_sigma_px=0.9)
    img, truth = render_part(cam, plane, part, sensor=sensor, backlight=FLAT, greys=SurfaceGreys(top=0.05, wall=0.3))
    lo, hi = 0.05 * 65535, 0.9 * 65535
    f = (img.astype(np.float64) - lo) / (hi - lo)
    # the projected edge line x(y) (it is slightly curved by distortion)
    l1 = part.line("l1")
    pts = project_plane_points(cam, plane, l1.points(np.linspace(0, 1, 2001)), 0.0)
    order = np.argsort(pts[:, 1])
    rows = np.arange(int(pts[:, 1].min()) + 15, int(pts[:, 1].max()) - 15)
    x_true = np.interp(rows, pts[order, 1], pts[order, 0])
    errs = []
    for r, xt in zip(rows, x_true):
        c0 = int(round(xt)) - 10
        seg = f[r, c0 : c0 + 21]  # bright (left) -> dark (right) across the left edge
        x_meas = c0 - 0.5 + seg.sum()  # length of the bright run: row sums are exact
        errs.append(x_meas - xt)
    errs = np.array(errs)
    assert len(errs) > 100
    assert np.max(np.abs(errs)) < 0.01


def _wall_setup(T=5.0, H=400.0, rho=25.0, r=6.0):
    """Perpendicular pinhole over the plane; a hole of radius r whose centre is rho mm from
    the nadir along +x, on the image row through the principal point."""
    cam = _camera((480, 101), 2000.0)
    plane = PlanePose(np.zeros(3), np.array([0.0, 0.0, H]))  # nadir at the plane origin
    outer = rounded_polygon([(-20, -15), (70, -15), (70, 15), (-20, 15)], 2.0)
    part = Part("p", outer, (CircleHole("A", (rho, 0.0), 2 * r),), T)
    return cam, plane, part


def test_thick_hole_far_from_nadir_shows_the_wall_crescent_with_the_predicted_width():
    T, H, rho, r = 5.0, 400.0, 25.0, 6.0
    cam, plane, part = _wall_setup(T, H, rho, r)
    layers = part_layers(cam, plane, part)
    wall = layers.full("wall")
    f = cam.fx
    cx, cy = cam.principal_point_px
    row = int(round(cy))
    assert abs(row - cy) < 1e-9
    u_c = cx + f * rho / H  # bottom circle centre column
    # far side (away from the nadir): between the bottom edge at f (rho + r) / H and the
    # top edge at f (rho + r) / (H - T); integrate the exact strip geometry over the row
    ys = (np.arange(2000) + 0.5) / 2000 - 0.5
    x_top = f * rho / (H - T) + np.sqrt((f * r / (H - T)) ** 2 - ys**2)
    x_bot = f * rho / H + np.sqrt((f * r / H) ** 2 - ys**2)
    predicted = float(np.mean(x_top - x_bot))
    assert math.isclose(predicted, f * (rho + r) * T / (H * (H - T)), rel_tol=1e-3)  # T d / H scaling
    far = wall[row, int(u_c) : int(u_c) + 40].sum()
    near = wall[row, int(u_c) - 40 : int(u_c)].sum()
    assert abs(far - predicted) < 2e-3
    assert near < 1e-9  # the wall facing away from the nadir is hidden
    # the wall width grows linearly with the thickness
    cam2, plane2, part2 = _wall_setup(2 * T, H, rho, r)
    wall2 = part_layers(cam2, plane2, part2).full("wall")
    far2 = wall2[row, int(u_c) : int(u_c) + 40].sum()
    pred2 = f * (rho + r) * 2 * T / (H * (H - 2 * T))
    assert abs(far2 - pred2) < 5e-3


def test_hole_containing_the_nadir_shows_a_thin_wall_ring_all_round():
    cam, plane, part = _wall_setup(5.0, 400.0, 0.0, 6.0)
    wall = part_layers(cam, plane, part).full("wall")
    cx, cy = cam.principal_point_px
    row = int(round(cy))
    u = int(round(cx))
    f = cam.fx
    ring = f * 6.0 * 5.0 / (400.0 * 395.0)  # top radius minus bottom radius, px
    assert abs(wall[row, u : u + 40].sum() - ring) < 2e-3
    assert abs(wall[row, u - 40 : u].sum() - ring) < 2e-3


def _inside_small_part(xy):
    """Membership of small_part(T) cross-section, written independently of sim.geometry."""
    x, y = xy[..., 0], xy[..., 1]
    dx = np.maximum(np.abs(x) - 25.0, 0.0)
    dy = np.maximum(np.abs(y) - 15.0, 0.0)
    outer = (np.abs(x) <= 30) & (np.abs(y) <= 20) & (dx**2 + dy**2 <= 25.0)
    hole = (x + 12.0) ** 2 + y**2 < 36.0
    sx = np.clip(x - 13.0, -6.0, 6.0)
    slot = (x - 13.0 - sx) ** 2 + (y - 5.0) ** 2 < 16.0
    return outer & ~hole & ~slot


def test_silhouette_matches_brute_force_ray_casting():
    # low camera, tilted plane, distortion, thick part well off the nadir
    cam = _camera((360, 280), 2400.0, (-0.1, 0.02, 1e-4, 0.0, 0.0))
    plane = PlanePose(np.array([0.08, -0.05, 0.3]), np.array([-20.0, 4.0, 240.0]))
    T = 4.0
    part = small_part(T)
    layers = part_layers(cam, plane, part)
    dark, top = layers.full("dark"), layers.full("top")
    rng = np.random.default_rng(0)
    edge_px = np.argwhere((dark > 0.02) & (dark < 0.98))
    wall_px = np.argwhere((dark - top > 0.3))
    assert len(wall_px) > 50  # the wall is visible somewhere
    pick = np.concatenate([edge_px[rng.choice(len(edge_px), 40, replace=False)],
                           wall_px[rng.choice(len(wall_px), 10, replace=False)]])
    n = 20
    sub = (np.arange(n) + 0.5) / n - 0.5
    su, sv = np.meshgrid(sub, sub)
    hs = np.linspace(0.0, T, 41)
    px = np.column_stack([(pick[:, 1:2] + su.ravel()[None, :]).ravel(), (pick[:, 0:1] + sv.ravel()[None, :]).ravel()])
    # the ray through px meets the solid if any of its points between z = 0 and z = T is inside
    d = cam.rays(px)  # undistort once; then meet the planes at each height
    nrm = plane.normal_toward_camera

    def at_height(h):
        X = d * ((nrm @ plane.tvec + h) / (d @ nrm))[:, None]
        return ((X - plane.tvec) @ plane.R)[:, :2]

    assert np.allclose(at_height(T)[:5], backproject_to_plane(cam, plane, px[:5], T))
    on_ray = np.zeros(len(px), bool)
    for h in hs:
        on_ray |= _inside_small_part(at_height(h))
    at_top = _inside_small_part(at_height(T))
    errs_dark = on_ray.reshape(len(pick), -1).mean(axis=1) - dark[pick[:, 0], pick[:, 1]]
    errs_top = at_top.reshape(len(pick), -1).mean(axis=1) - top[pick[:, 0], pick[:, 1]]
    errs_dark, errs_top = np.abs(errs_dark), np.abs(errs_top)
    # 20 x 20 point sampling resolves coverage to ~1/20 on a straight boundary
    assert errs_dark.max() < 0.06 and errs_dark.mean() < 0.015
    assert errs_top.max() < 0.06 and errs_top.mean() < 0.015


def test_thin_web_and_notch_corners_match_brute_force_ray_casting():
    """Two holes 0.3 mm apart, far from the nadir (the wall's apparent width, ~1.1 mm,
    exceeds the web), and a notch with concave corners: where the walls' shadows overlap
    the dark set must still be exactly the union."""
    w, h = 480, 280
    cam = CameraModel(np.array([[600.0, 0, (w - 1) / 2], [0, 600.0, (h - 1) / 2], [0, 0, 1]]), np.zeros(5), (w, h))
    plane = PlanePose(np.zeros(3), np.array([45.0, 0.0, 150.0]))  # nadir at (-45, 0)
    T = 4.0
    outer = rounded_polygon([(-18, -12), (14, -12), (14, -3), (6, -3), (6, 3), (14, 3), (14, 12), (-18, 12)], 0.0)
    part = Part("web", outer, (CircleHole("A", (-4.0, -6.0), 6.0), CircleHole("B", (2.3, -6.0), 6.0)), T)

    def inside(xy):
        x, y = xy[..., 0], xy[..., 1]
        o = (x >= -18) & (x <= 14) & (y >= -12) & (y <= 12) & ~((x > 6) & (np.abs(y) < 3))
        return o & ~(((x + 4) ** 2 + (y + 6) ** 2) < 9) & ~(((x - 2.3) ** 2 + (y + 6) ** 2) < 9)

    dark = part_layers(cam, plane, part).full("dark")
    assert dark.max() <= 1.0
    # pixels around the web and the notch corners, where the overlaps are
    uv = project_plane_points(cam, plane, np.array([[-0.85, -6.0], [-0.85, -4.0], [-0.85, -8.0], [6.0, -3.0], [6.0, 3.0],
                                                    [14.0, -3.0], [14.0, 3.0]]), 0.0)
    pick = np.unique(np.concatenate([np.round(uv[:, ::-1]).astype(int) + np.array([dy, dx])
                                     for dy in range(-2, 3) for dx in range(-5, 6)]), axis=0)
    # and every partly dark pixel around the holes (their light regions' tips included)
    box = project_plane_points(cam, plane, np.array([[-8.0, -10.0], [6.0, -2.0]]), 0.0)
    rr, cc = np.mgrid[int(box[0, 1]) : int(box[1, 1]) + 1, int(box[0, 0]) : int(box[1, 0]) + 1]
    part_px = (dark[rr, cc] > 1e-3) & (dark[rr, cc] < 1 - 1e-3)
    pick = np.concatenate([pick, np.column_stack([rr[part_px], cc[part_px]])])
    pick = pick[(pick[:, 0] >= 0) & (pick[:, 0] < h) & (pick[:, 1] >= 0) & (pick[:, 1] < w)]
    n = 16
    sub = (np.arange(n) + 0.5) / n - 0.5
    su, sv = np.meshgrid(sub, sub)
    px = np.column_stack([(pick[:, 1:2] + su.ravel()[None, :]).ravel(), (pick[:, 0:1] + sv.ravel()[None, :]).ravel()])
    d = np.column_stack([(px - cam.principal_point_px) / 600.0, np.ones(len(px))])  # distortion-free rays
    nrm = plane.normal_toward_camera
    on_ray = np.zeros(len(px), bool)
    for hh in np.linspace(0.0, T, 21):
        X = d * ((nrm @ plane.tvec + hh) / (d @ nrm))[:, None]
        on_ray |= inside(((X - plane.tvec) @ plane.R)[:, :2])
    err = np.abs(on_ray.reshape(len(pick), -1).mean(axis=1) - dark[pick[:, 0], pick[:, 1]])
    # 16 x 16 point sampling resolves coverage to ~1/16 on a straight boundary
    assert err.max() < 0.07 and err.mean() < 0.006


def test_part_truth_projects_hole_centres_at_both_heights():
    cam = _camera((400, 300), 3000.0, (-0.1, 0.0, 0.0, 0.0, 0.0))
    plane = PlanePose(np.array([0.02, 0.01, 0.0]), np.array([0.0, 0.0, 300.0]))
    part = small_part(3.0).placed((2.0, 1.0), 10.0)
    img, truth = render_part(cam, plane, part, sensor=Sensor(bits=8, blur_sigma_px=0.8))
    a = truth.circle("A")
    c = np.array(part.hole("A").center_mm)
    assert np.allclose(a.center_mm, c)
    assert np.allclose(a.center_top_px, project_plane_points(cam, plane, c[None], 3.0)[0])
    assert np.allclose(a.center_bottom_px, project_plane_points(cam, plane, c[None], 0.0)[0])
    # the top circle is nearer the camera: larger in the image
    assert a.ellipse_top.semi_axes_px[0] > a.ellipse_bottom.semi_axes_px[0]
    assert truth.dimensions["dA"] == 12.0 and abs(truth.dimensions["L5"] - 60.0) < 1e-9
    assert (truth.line("l1").p1_mm, truth.line("l1").p2_mm) == (part.line("l1").p0, part.line("l1").p1)
    assert img.shape == (300, 400) and img.dtype == np.uint8


def test_paper_part_carries_paper_000_dimensions_and_table_values():
    from sheetgauge.sim import paper_part
    from sheetgauge.sim.geometry import PAPER000_TABLE1

    p = paper_part(3.0)
    v = p.dimension_values()
    assert (v["L1"], v["L2"], v["L3"], v["L4"]) == (40.0, 70.0, 130.0, 220.0)
    assert abs(v["L5"] - 499.86) < 1e-9 and p.thickness_mm == 3.0
    q = paper_part(5.0, dims=PAPER000_TABLE1[5.0])
    for k, want in PAPER000_TABLE1[5.0].items():
        assert abs(q.dimension_value(next(d for d in q.dimensions if d.name == k)) - want) < 1e-9
    # the holes lie inside the plate, clear of its edges and of each other
    inside = q.outer.contains(np.array([h.center_mm for h in q.holes]))
    assert inside.all()
    with pytest.raises(ValueError):
        paper_part(dims={"L9": 1.0})


@pytest.mark.parametrize("sigma", [0.0, 0.9])
def test_part_cut_by_the_image_border_matches_a_larger_sensor(sigma):
    w, h = 200, 150
    K = np.array([[1500.0, 0, (w - 1) / 2], [0, 1500.0, (h - 1) / 2], [0, 0, 1]])
    cam = CameraModel(K, np.zeros(5), (w, h))
    K2 = K.copy()
    K2[:2, 2] += 100
    big = CameraModel(K2, np.zeros(5), (w + 200, h + 200))
    plane = PlanePose(np.array([0.01, 0.02, 0.0]), np.array([0.0, 0.0, 300.0]))
    part = small_part(3.0).placed((-20.0, 5.0))  # runs off the left of the small sensor
    a = part_layers(cam, plane, part, sigma_px=sigma)
    b = part_layers(big, plane, part, sigma_px=sigma)
    for name in ("dark", "top"):
        assert np.abs(a.full(name) - b.full(name)[100 : 100 + h, 100 : 100 + w]).max() < 1e-9
    assert a.full("dark")[:, 0].mean() > 0.5  # the part does reach the border


def test_part_rejects_holes_outside_or_overlapping_and_contains_is_exact():
    outer = small_part().outer
    with pytest.raises(ValueError, match="outside"):
        Part("x", outer, (CircleHole("A", (29.0, 0.0), 6.0),))
    with pytest.raises(ValueError, match="overlap"):
        Part("x", outer, (CircleHole("A", (0.0, 0.0), 6.0), CircleHole("B", (5.0, 0.0), 6.0)))
    p = small_part()
    pts = np.random.default_rng(2).uniform([-32, -22], [32, 22], (5000, 2))
    assert np.array_equal(p.contains(pts), _inside_small_part(pts))


def test_part_dict_round_trip_keeps_geometry_names_and_dimensions():
    import json

    from sheetgauge.sim import paper_part

    p = paper_part(3.0).placed((5.0, -2.0), 12.0)
    q = Part.from_dict(json.loads(json.dumps(p.to_dict())))
    assert q.dimension_values() == pytest.approx(p.dimension_values(), abs=1e-9)
    assert q.lines == p.lines and [h.name for h in q.holes] == [h.name for h in p.holes]
    pts = np.random.default_rng(1).uniform(-260, 260, (4000, 2))
    assert np.array_equal(q.contains(pts), p.contains(pts))
