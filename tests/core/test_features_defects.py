"""Edge defects on small rendered images: a hole with a burr, a nick or a dust speck on
its edge is still ONE circle, measured to its true diameter and centre, and the defect is
reported where it is and as big as it is.  Slots and rectangles likewise, on analytic
contours.

Images: a dark plate on a bright backlight, drawn 8x supersampled (exact area coverage
to 1/64 px), box-averaged to pixels, blurred (Gaussian sigma 1 px) with a little noise;
``measure_part`` in pixel mode finds the contours and their sub-pixel edges, and the
features are read with ``segment_contour`` on its contours, as the pipeline calls it.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sheetgauge.core.features import CircleFeature, RectFeature, SlotFeature, segment_contour
from sheetgauge.core.pipeline import measure_part

SS = 8  # supersampling
SIGMA_PX = 1.0
R_PX = 80.0
CENTER = (200.3, 199.6)


def _bump(theta, theta0_deg, width_px, depth_px, radius):
    """Raised-cosine bump of the radius: ``depth`` at theta0, zero beyond +-width/2 of
    arc length."""
    s = np.angle(np.exp(1j * (theta - np.radians(theta0_deg)))) * radius
    return np.where(np.abs(s) < width_px / 2, depth_px * 0.5 * (1 + np.cos(np.pi * s / (width_px / 2))), 0.0)


def _render(hole_r, specks=(), size=400, seed=0, outer_r=None):
    """A plate (grey 0.1) with a round hole whose radius is ``hole_r(theta)`` on a
    backlight (0.9); ``specks``: dark discs (x, y, d) on the glass; ``outer_r``: the
    plate is a disc of that radius function (else it covers the frame but a margin)."""
    n = size * SS
    mask = np.zeros((n, n), np.uint8)
    t = np.linspace(-np.pi, np.pi, 4096, endpoint=False)

    # cv2.fillPoly fills every sub-pixel whose centre is on or inside the outline: half
    # a sub-pixel beyond it, so each outline is drawn that much smaller (the drawn
    # areas are then true to 0.006 px of radius)
    shrink = 0.5 / SS

    def poly(rf):
        r = rf(t) - shrink
        x = (CENTER[0] + r * np.cos(t) + 0.5) * SS - 0.5
        y = (CENTER[1] + r * np.sin(t) + 0.5) * SS - 0.5
        return np.round(np.column_stack([x, y]) * 16).astype(np.int32)

    if outer_r is None:
        m = 40 * SS
        mask[m:-m, m:-m] = 1
    else:
        cv2.fillPoly(mask, [poly(outer_r)], 1, lineType=cv2.LINE_8, shift=4)
    cv2.fillPoly(mask, [poly(hole_r)], 0, lineType=cv2.LINE_8, shift=4)
    for x, y, d in specks:
        cv2.circle(mask, (int(round(((x + 0.5) * SS - 0.5) * 16)), int(round(((y + 0.5) * SS - 0.5) * 16))),
                   int(round((d / 2 - shrink) * SS * 16)), 1, -1, lineType=cv2.LINE_8, shift=4)
    cover = cv2.resize(mask.astype(np.float32), (size, size), interpolation=cv2.INTER_AREA)
    img = 0.9 - 0.8 * cover
    img = cv2.GaussianBlur(img, (0, 0), SIGMA_PX)
    img = img + np.random.default_rng(seed).normal(0, 0.004, img.shape)
    return np.clip(img * 65535, 0, 65535).astype(np.uint16)


def _hole_features(img):
    r = measure_part(img)
    holes = [c for c in r.contours if c.kind == "hole"]
    assert len(holes) == 1
    c = holes[0]
    f = segment_contour(c.xy, tol=0.4, valid=c.valid, closed=True, circle_tol=0.8, hole=True)
    return r, f


def _check_circle(r, f, tol_d=0.06, tol_c=0.04):
    circles = [c for c in r.circles if c["kind"] == "hole"]
    assert len(circles) == 1  # the hole is ONE circle, not arcs
    assert len(r.arcs) == 0
    c = circles[0]
    assert c["diameter"] == pytest.approx(2 * R_PX, abs=tol_d)
    assert np.allclose(c["center"], CENTER, atol=tol_c)
    assert isinstance(f.shape, CircleFeature)
    assert f.shape.diameter_px == pytest.approx(c["diameter"], abs=1e-6)


def test_clean_hole_has_no_defects():
    r, f = _hole_features(_render(lambda t: np.full_like(t, R_PX)))
    _check_circle(r, f)
    assert f.defects == ()
    assert f.shape.roundness_filtered_px < 0.05


def test_burr_into_a_hole_is_reported_and_left_out_of_the_circle():
    """A burr 3 px high and 14 px wide at 30 deg (material reaching into the hole)."""
    r, f = _hole_features(_render(lambda t: R_PX - _bump(t, 30.0, 14.0, 3.0, R_PX)))
    _check_circle(r, f)
    assert len(f.defects) == 1
    d = f.defects[0]
    assert d.kind == "burr"
    assert d.angle_deg == pytest.approx(30.0, abs=1.5)
    assert d.depth_px == pytest.approx(3.0, abs=0.4)  # the blur rounds the crest a little
    assert 6.0 <= d.length_px <= 16.0  # its footprint: where it leaves the edge by > 4.5 sigma
    assert f.shape.n_outliers == d.n_points


def test_nick_in_a_hole_edge_is_reported_and_left_out_of_the_circle():
    """A nick 2 px deep, 12 px wide at 120 deg (material missing)."""
    r, f = _hole_features(_render(lambda t: R_PX + _bump(t, 120.0, 12.0, 2.0, R_PX)))
    _check_circle(r, f)
    assert len(f.defects) == 1
    d = f.defects[0]
    assert d.kind == "nick"
    assert d.angle_deg == pytest.approx(120.0, abs=1.5)
    assert d.depth_px == pytest.approx(2.0, abs=0.35)
    assert 5.0 <= d.length_px <= 14.0


def test_dust_speck_touching_a_hole_edge_is_a_defect_not_a_feature():
    """A dark speck of 6 px on the glass, its centre 1.5 px inside the hole at -100 deg:
    it joins the plate's silhouette; the hole stays one circle of the true size and the
    speck is a 'speck' defect ~4.5 px deep (6 px less the 1.5 px it overlaps the plate)."""
    a = np.radians(-100.0)
    x, y = CENTER[0] + (R_PX - 1.5) * np.cos(a), CENTER[1] + (R_PX - 1.5) * np.sin(a)
    r, f = _hole_features(_render(lambda t: np.full_like(t, R_PX), specks=[(x, y, 6.0)]))
    _check_circle(r, f)
    assert len(f.defects) == 1
    d = f.defects[0]
    assert d.kind == "speck"
    assert d.angle_deg == pytest.approx(-100.0, abs=2.0)
    assert d.depth_px == pytest.approx(4.5, abs=0.5)
    assert 3.0 <= d.length_px <= 8.0
    # a speck away from every edge is neither a hole nor a feature of the part
    r2 = measure_part(_render(lambda t: np.full_like(t, R_PX), specks=[(CENTER[0], CENTER[1] + 20, 6.0)]))
    assert len([c for c in r2.circles if c["kind"] == "hole"]) == 1


def test_three_defects_on_one_hole_and_an_out_of_round_hole():
    """Burr, nick and speck together still give one circle; a hole 0.5 px out of round
    (2 lobes) stays one circle whose filtered roundness is its form (1.0 px), without
    defects."""
    a = np.radians(-100.0)
    speck = (CENTER[0] + (R_PX - 1.5) * np.cos(a), CENTER[1] + (R_PX - 1.5) * np.sin(a), 6.0)
    rf = lambda t: R_PX - _bump(t, 30.0, 14.0, 3.0, R_PX) + _bump(t, 120.0, 12.0, 2.0, R_PX)  # noqa: E731
    r, f = _hole_features(_render(rf, specks=[speck]))
    _check_circle(r, f)
    assert sorted(d.kind for d in f.defects) == ["burr", "nick", "speck"]
    r, f = _hole_features(_render(lambda t: R_PX + 0.5 * np.cos(2 * (t - 0.3))))
    _check_circle(r, f, tol_d=0.08)
    assert f.defects == ()
    assert f.shape.roundness_filtered_px == pytest.approx(1.0, abs=0.1)


def test_burr_on_an_outer_edge_points_outward():
    """On a round part's outer edge a bump outward is a burr, a dent a nick."""
    out = lambda t: 150.0 + _bump(t, -45.0, 14.0, 3.0, 150.0) - _bump(t, 90.0, 12.0, 2.0, 150.0)  # noqa: E731
    img = _render(lambda t: np.full_like(t, R_PX), outer_r=out, size=400)
    r = measure_part(img)
    outer = [c for c in r.contours if c.kind == "outer"]
    assert len(outer) == 1
    c = outer[0]
    f = segment_contour(c.xy, tol=0.4, valid=c.valid, closed=True, circle_tol=0.8, hole=False)
    assert isinstance(f.shape, CircleFeature)
    assert f.shape.diameter_px == pytest.approx(300.0, abs=0.08)
    kinds = {d.kind: d for d in f.defects}
    assert set(kinds) == {"burr", "nick"} and len(f.defects) == 2
    assert kinds["burr"].angle_deg == pytest.approx(-45.0, abs=1.5)
    assert kinds["burr"].depth_px == pytest.approx(3.0, abs=0.4)
    assert kinds["nick"].angle_deg == pytest.approx(90.0, abs=1.5)
    assert kinds["nick"].depth_px == pytest.approx(2.0, abs=0.35)


# --- slots and rectangles on analytic contours ---------------------------------------
def _box_contour(A, B, rc, th, c, step=0.5, noise=0.02, seed=1):
    """Points every ``step`` along a rounded box (half sizes A, B, corner radius rc)."""
    pts = []
    corners = [(A - rc, B - rc, 0), (-(A - rc), B - rc, 90), (-(A - rc), -(B - rc), 180), (A - rc, -(B - rc), 270)]
    for k, (cx, cy, a0) in enumerate(corners):
        if rc > 0:
            a = np.radians(np.arange(a0, a0 + 90, np.degrees(step / rc)))
            pts.append(np.column_stack([cx + rc * np.cos(a), cy + rc * np.sin(a)]))
        a1 = np.radians(a0 + 90)
        p0 = np.array([cx + rc * np.cos(a1), cy + rc * np.sin(a1)])
        nx, ny, _ = corners[(k + 1) % 4]
        p1 = np.array([nx + rc * np.cos(a1), ny + rc * np.sin(a1)])
        L = np.hypot(*(p1 - p0))
        if L > 0:
            s = np.arange(0, L, step)[:, None] / L
            pts.append(p0 + s * (p1 - p0))
    P = np.vstack(pts)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    return P @ R.T + c + np.random.default_rng(seed).normal(0, noise, P.shape)


def test_slot_with_a_speck_is_one_slot():
    """A slot 60 x 16 px at 20 deg with a speck on one side: one SlotFeature, true
    length/width/centre/angle, the speck a defect; two lines and two end arcs."""
    P = _box_contour(30.0, 8.0, 8.0, np.radians(20.0), np.array([100.0, 80.0]))
    # a speck pushing 5 points of a long side 2 px into the slot
    uv = (P - [100.0, 80.0]) @ np.array([[np.cos(0.349), -np.sin(0.349)], [np.sin(0.349), np.cos(0.349)]])
    side = np.flatnonzero((uv[:, 1] > 7) & (np.abs(uv[:, 0] - 5.0) < 1.2))
    nrm = np.array([-np.sin(0.349), np.cos(0.349)])
    P[side] -= 2.0 * nrm
    f = segment_contour(P, tol=0.1, hole=True)
    s = f.shape
    assert isinstance(s, SlotFeature)
    assert s.length_px == pytest.approx(60.0, abs=0.03)
    assert s.width_px == pytest.approx(16.0, abs=0.03)
    assert np.allclose(s.center_px, [100.0, 80.0], atol=0.02)
    assert s.axis_angle_deg == pytest.approx(20.0, abs=0.1)
    assert len(f.defects) == 1 and f.defects[0].n_points == len(side)
    assert f.defects[0].depth_px == pytest.approx(2.0, abs=0.1)
    d = f.defects[0]
    assert d.kind == ("speck" if d.depth_px >= 0.35 * d.length_px else "burr"), d
    assert len(f.lines) == 2 and len(f.arcs) == 2
    for a in f.arcs:
        assert a.fit.radius == pytest.approx(8.0, abs=0.05)


def test_rounded_rectangle_is_one_rectangle_with_its_sides():
    P = _box_contour(40.0, 25.0, 4.0, np.radians(-10.0), np.array([120.0, 90.0]))
    f = segment_contour(P, tol=0.1, hole=True)
    s = f.shape
    assert isinstance(s, RectFeature)
    assert s.length_px == pytest.approx(80.0, abs=0.03)
    assert s.width_px == pytest.approx(50.0, abs=0.03)
    assert s.corner_radius_px == pytest.approx(4.0, abs=0.1)
    assert s.axis_angle_deg == pytest.approx(-10.0, abs=0.05)
    assert f.defects == ()
    assert len(f.lines) == 4 and len(f.arcs) == 4
    lengths = sorted(round(ln.fit.length) for ln in f.lines)
    assert 38 <= lengths[0] <= 42 and 68 <= lengths[-1] <= 72  # sides less the corners


def test_records_carry_px_and_mm_geometry_and_defects():
    """With ``points_px`` (the same contour in image px) every number comes in both
    units: here the plane frame is the image scaled by 0.05 mm/px and mirrored in y
    (as a calibration's plane frame can be); the defect's angle stays in image axes."""
    t = np.linspace(-np.pi, np.pi, 1000, endpoint=False)
    r = R_PX - _bump(t, 30.0, 14.0, 3.0, R_PX)
    px = np.column_stack([CENTER[0] + r * np.cos(t), CENTER[1] + r * np.sin(t)])
    px += np.random.default_rng(7).normal(0, 0.03, px.shape)
    mm = np.column_stack([0.05 * px[:, 0] + 3.0, -0.05 * px[:, 1] + 40.0])
    f = segment_contour(mm, tol=0.4 * 0.05, circle_tol=0.8 * 0.05, points_px=px, hole=True)
    s = f.shape
    assert isinstance(s, CircleFeature)
    assert s.diameter_px == pytest.approx(160.0, abs=0.02)
    assert s.diameter_mm == pytest.approx(8.0, abs=0.001)
    assert np.allclose(s.center_px, CENTER, atol=0.01)
    assert np.allclose(s.center_mm, [0.05 * CENTER[0] + 3.0, -0.05 * CENTER[1] + 40.0], atol=0.0005)
    assert s.diameter_mm_se == pytest.approx(0.05 * s.diameter_px_se, rel=0.02)
    assert s.fit.radius == pytest.approx(s.diameter_mm / 2)
    assert len(s.defects) == 1
    d = s.defects[0]
    assert d.kind == "burr" and d.angle_deg == pytest.approx(30.0, abs=1.0)
    assert d.depth_px == pytest.approx(3.0, abs=0.1) and d.depth_mm == pytest.approx(0.15, abs=0.005)
    assert d.length_mm == pytest.approx(0.05 * d.length_px, rel=0.01)
    assert d.position_mm == pytest.approx((0.05 * d.position_px[0] + 3.0, -0.05 * d.position_px[1] + 40.0), abs=1e-9)
    rec = s.to_dict()
    assert rec["diameter_mm"] == pytest.approx(8.0, abs=0.001) and rec["defects"][0]["kind"] == "burr"


def test_slotted_part_gives_its_slots_and_rectangles_as_whole_shapes():
    """The simulator's slotted plate (four slots at 0/90/30/135 deg; rectangles with
    sharp, r 5 and r 12 corners; two round holes), measured in mm: each slot and
    rectangle is one whole shape at its true size; the outline (two rounded, two sharp
    corners) is no single rectangle and falls back to its lines and arcs."""
    from sheetgauge.sim.geometry import RectHole, SlotHole, slotted_part
    from sheetgauge.sim.station import SimStation

    st = SimStation.default()
    part = slotted_part(0.0)
    img, _ = st.render_part(part, seed=2, with_truth=False)
    r = measure_part(img, camera=st.camera, plane=st.plane, thickness_mm=0.0)
    tol = 0.4 * st.mm_per_px
    shapes = []
    for c in r.contours:
        f = segment_contour(c.xy, tol=tol, valid=c.valid, closed=True, circle_tol=2 * tol, points_px=c.upper_px,
                            hole=c.kind == "hole")
        if c.kind == "outer":
            assert f.shape is None and len(f.lines) >= 4
        elif not isinstance(f.shape, CircleFeature):
            shapes.append(f.shape)
    truth = [h for h in part.holes if isinstance(h, (SlotHole, RectHole))]
    assert len(shapes) == len(truth) == 7
    for h in truth:
        s = min(shapes, key=lambda s: np.hypot(*(np.subtract(s.center_mm, h.center_mm))))
        assert isinstance(s, SlotFeature if isinstance(h, SlotHole) else RectFeature)
        assert np.hypot(*(np.subtract(s.center_mm, h.center_mm))) < 0.005
        L, W = max(h.length_mm, h.width_mm), min(h.length_mm, h.width_mm)
        assert s.length_mm == pytest.approx(L, abs=0.005) and s.width_mm == pytest.approx(W, abs=0.005)
        if isinstance(h, RectHole) and h.corner_radius_mm > 0:
            assert s.corner_radius_mm == pytest.approx(h.corner_radius_mm, abs=0.02)
        assert s.defects == ()


def test_describe_defects_reads_every_run_at_once_across_the_start_point():
    """``describe_defects`` on an analytic hole (r = 50 px, 720 points) with three runs of
    off points, one wrapping round index 0: each record's kind, depth, footprint,
    position, angle and (mapped) contour indices are those of its own run, in px and, with
    a scale of 0.1 mm/px, in mm."""
    from sheetgauge.core.defects import defect_runs, describe_defects

    n, R = 720, 50.0
    th = np.linspace(-np.pi, np.pi, n, endpoint=False)
    dr = np.zeros(n)
    k = np.arange(-20, 21)
    dr[k % n] = -0.5 * (1 + np.cos(np.pi * k / 21))  # material into the hole, long and low: a burr
    dr[200:204] = [1.0, 2.5, 2.5, 1.0]  # material missing: a nick (its first maximum at 201)
    dr[400:403] = [-2.0, -4.0, -2.0]  # a deep, narrow protrusion: a speck
    xy = np.column_stack([(R + dr) * np.cos(th), (R + dr) * np.sin(th)]) + [100.0, 80.0]
    runs = defect_runs(dr != 0, closed=True)
    assert len(runs) == 3
    vidx = np.arange(n) + 5  # the caller's indices are offset
    px = describe_defects(runs, xy, dr, hole=True, center_px=np.array([100.0, 80.0]), index_map=vidx)
    mm = describe_defects(runs, 0.1 * xy, 0.1 * dr, hole=True, center_px=np.array([100.0, 80.0]), xy_px=xy,
                          res_px=dr, index_map=vidx)
    by_kind = {d.kind: d for d in px}
    assert sorted(by_kind) == ["burr", "nick", "speck"]
    burr, nick, speck = by_kind["burr"], by_kind["nick"], by_kind["speck"]
    assert burr.depth_px == pytest.approx(1.0) and burr.n_points == 41
    assert burr.index == (700 + 5, 20 + 5)  # the run wraps round the contour's start
    assert abs((burr.angle_deg - np.degrees(th[0]) + 180.0) % 360.0 - 180.0) < 1e-9  # at theta = -pi (= 180 deg)
    assert nick.depth_px == pytest.approx(2.5) and nick.index == (205, 208)
    assert nick.position_px == pytest.approx(tuple(xy[201]))
    assert speck.depth_px == pytest.approx(4.0) and speck.n_points == 3
    assert speck.position_px == pytest.approx(tuple(xy[401]))
    # the footprint is the chord between the inliers either side of the run
    assert speck.length_px == pytest.approx(float(np.hypot(*(xy[403] - xy[399]))))
    for a, b in zip(px, mm):
        assert (a.kind, a.index, a.n_points) == (b.kind, b.index, b.n_points)
        assert b.depth_px == pytest.approx(a.depth_px) and b.depth_mm == pytest.approx(0.1 * a.depth_px)
        assert b.length_mm == pytest.approx(0.1 * a.length_px) and b.position_mm == pytest.approx(tuple(0.1 * np.array(a.position_px)))
        assert a.depth_mm is None and a.position_mm is None
