"""Robust seeds and whole-shape fits: LMedS circles, refine_circle, rounded rectangles."""

from __future__ import annotations

import numpy as np
import pytest

from sheetgauge.core.fitting import (
    FitError,
    fit_circle,
    fit_rounded_rect,
    lmeds_circle,
    refine_circle,
    rounded_rect_distance,
)


def _circle(n, c, r, noise, seed=0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])
    return P + np.random.default_rng(seed).normal(0, noise, P.shape)


def test_lmeds_finds_the_circle_under_a_quarter_of_clustered_outliers():
    """A quarter of the contour pushed 5 px out (a big speck): least squares on all
    points is pulled ~1 px off, the LMedS seed stays on the true circle to the noise."""
    P = _circle(800, (300.0, 200.0), 120.0, 0.05)
    P[100:300] += 5.0 * (P[100:300] - [300.0, 200.0]) / 120.0
    c, r, s = lmeds_circle(P)
    assert np.hypot(*(c - [300.0, 200.0])) < 0.1 and r == pytest.approx(120.0, abs=0.1)
    # the robust scale is the edge noise (inflated by the outlier share: the median of
    # the residuals is then their 67th percentile), nowhere near the 5 px speck
    assert 0.04 < s < 0.12
    naive = fit_circle(P, max_rounds=0)
    assert np.hypot(*(naive.center - [300.0, 200.0])) > 0.5
    # refined on the inliers the LMedS seed gives, the circle is exact to the noise
    keep = np.abs(np.hypot(*(P - c).T) - r) < 4.5 * s
    assert keep.sum() == 600
    c2, r2 = refine_circle(P[keep], c, r)
    assert np.hypot(*(c2 - [300.0, 200.0])) < 0.01 and r2 == pytest.approx(120.0, abs=0.01)


def test_lmeds_is_deterministic_and_refuses_collinear_points():
    P = _circle(300, (0.0, 0.0), 10.0, 0.01, seed=3)
    (c1, r1, s1), (c2, r2, s2) = lmeds_circle(P), lmeds_circle(P)
    assert np.array_equal(c1, c2) and r1 == r2 and s1 == s2
    line = np.column_stack([np.arange(50.0), 2.0 * np.arange(50.0)])
    with pytest.raises(FitError):
        lmeds_circle(line)


def test_rounded_rect_distance_is_the_distance_to_the_outline():
    p = np.array([0.0, 0.0, 0.0, 10.0, 4.0, 2.0])  # 20 x 8, corner radius 2
    pts = np.array([[0.0, 4.0], [0.0, 6.0], [12.0, 0.0], [0.0, 0.0], [8.0 + 2 * np.cos(0.7), 2.0 + 2 * np.sin(0.7)],
                    [8.0 + 5 * np.cos(0.7), 2.0 + 5 * np.sin(0.7)]])
    assert np.allclose(rounded_rect_distance(pts, p), [0.0, 2.0, 2.0, -4.0, 0.0, 3.0])


def test_slot_fit_recovers_a_rotated_slot_with_its_standard_errors():
    rng = np.random.default_rng(5)
    th = np.radians(35.0)
    A, B = 25.0, 6.0
    s = np.linspace(-(A - B), A - B, 200)
    a = np.linspace(-np.pi / 2, np.pi / 2, 120)
    loc = np.vstack([np.column_stack([s, np.full_like(s, B)]), np.column_stack([s, np.full_like(s, -B)]),
                     np.column_stack([A - B + B * np.cos(a), B * np.sin(a)]),
                     np.column_stack([-(A - B) - B * np.cos(a), B * np.sin(a)])])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    noise = 0.03
    fits = []
    for k in range(20):
        P = loc @ R.T + [50.0, 40.0] + rng.normal(0, noise, loc.shape)
        fits.append(fit_rounded_rect(P, slot=True))
    f = fits[0]
    assert f.is_slot and f.corner_radius == pytest.approx(f.width / 2)
    L = np.array([x.length for x in fits])
    W = np.array([x.width for x in fits])
    assert L.mean() == pytest.approx(50.0, abs=0.01) and W.mean() == pytest.approx(12.0, abs=0.01)
    assert np.degrees(np.mean([x.angle for x in fits])) == pytest.approx(35.0, abs=0.02)
    # the standard errors from the residuals describe the scatter over noise draws
    assert np.std(L) == pytest.approx(f.length_se, rel=0.6)
    assert np.std(W) == pytest.approx(f.width_se, rel=0.6)


def test_median_and_percentile_are_numpys_to_the_bit():
    """``fitting.median`` / ``fitting.percentile`` (one np.partition each, for the robust
    loops' short arrays) return exactly what ``np.median`` / ``np.percentile`` do, on odd
    and even lengths, ties and a single point."""
    from sheetgauge.core.fitting import median, percentile

    rng = np.random.default_rng(7)
    arrays = [rng.standard_normal(n) * 10.0 ** rng.uniform(-3, 3) for n in (1, 2, 3, 4, 5, 17, 64, 127, 500)]
    arrays.append(np.round(rng.standard_normal(101), 1))  # ties
    for x in arrays:
        assert median(x) == np.median(x)
        for q in (0.0, 2.0, 50.0, 98.0, 99.9, 100.0):
            assert percentile(x, q) == np.percentile(x, q), (len(x), q)


def test_rounded_rect_solver_is_least_squares_lm_to_the_bit():
    """``_rr_solve`` calls MINPACK through ``leastsq`` with ``least_squares(method='lm')``'s
    settings (its wrappers cost as much as a fit on a few hundred points): MINPACK
    takes the same steps (the points it evaluates) and ends on the same solution as
    ``least_squares`` on the same residuals and Jacobian, to the bit, for slots and
    rectangles (a scipy that changed its defaults would fail here)."""
    import sheetgauge.core.fitting as fitting
    from scipy.optimize import least_squares

    from sheetgauge.core.fitting import _PHI_START_BOUND, _rr_params, _rr_solve, _RRModel, _rr_start

    rng = np.random.default_rng(11)
    for slot, (A, B, rc) in ((True, (25.0, 6.0, 6.0)), (False, (30.0, 12.0, 3.0)), (False, (18.0, 15.0, 0.5))):
        th = rng.uniform(-1.0, 1.0)
        t = rng.uniform(0, 1, 400)
        # points on the outline: sample the box boundary by angle, snapped to the distance
        ang = 2 * np.pi * t
        loc = np.column_stack([A * np.cos(ang), B * np.sin(ang)])
        p = np.array([3.0, -2.0, 0.0, A, B, rc])
        for _ in range(30):  # Newton steps onto the zero set along the ray
            d = rounded_rect_distance(loc, p)
            loc -= d[:, None] * loc / np.maximum(np.hypot(*loc.T), 1e-9)[:, None] * 0.9
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        P = loc @ R.T + [40.0, 25.0] + rng.normal(0, 0.02, loc.shape)
        start = _rr_start(P, None)
        cx, cy, th0, A0, B0, rc0 = start
        phi = [] if slot else [np.arcsin(np.clip(2 * rc0 / B0 - 1, -_PHI_START_BOUND, _PHI_START_BOUND))]
        x0 = np.array([cx, cy, th0, A0, B0] + phi)
        m = _RRModel(P, slot)
        path_ref, path = [], []
        ref = least_squares(lambda x: path_ref.append(x.copy()) or m.fun(x), x0, jac=lambda x: m.jac_rows(x).T,
                            method="lm").x

        class Recording(_RRModel):
            def fun(self, x):
                path.append(x.copy())
                return super().fun(x)

        orig = fitting._RRModel
        fitting._RRModel = Recording
        try:
            got = _rr_solve(P, start, slot)
        finally:
            fitting._RRModel = orig
        # least_squares evaluates x0 once, leastsq (its shape check) and the solve's own
        # finiteness check twice more
        uniq = [x for i, x in enumerate(path) if i == 0 or not np.array_equal(x, path[i - 1])]
        uniq_ref = [x for i, x in enumerate(path_ref) if i == 0 or not np.array_equal(x, path_ref[i - 1])]
        assert len(uniq) == len(uniq_ref) > 3 and all(np.array_equal(a, b) for a, b in zip(uniq, uniq_ref))
        cx, cy, th1, A1, B1, rc1 = _rr_params(ref, slot)
        A1, B1 = abs(A1), abs(B1)
        if B1 > A1:
            th1, A1, B1 = th1 + np.pi / 2, B1, A1
        th1 = (th1 + np.pi / 2) % np.pi - np.pi / 2
        assert np.array_equal(got, np.array([cx, cy, th1, A1, B1, min(abs(rc1), B1)])), (slot, A, B, rc)
        fit = fit_rounded_rect(P, slot=slot)
        assert abs(fit.length - 2 * A) < 0.05 and abs(fit.width - 2 * B) < 0.05
