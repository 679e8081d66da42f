"""Circle and line fits: accuracy, outlier rejection, standard errors that mean what
they say (checked by Monte Carlo)."""

from __future__ import annotations

import numpy as np
import pytest

from sheetgauge.core.fitting import FitError, fit_circle, fit_circle_algebraic, fit_line


def _circle(n, c=(12.0, -3.0), r=7.5, noise=0.01, arc=(0, 2 * np.pi), seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(arc[0], arc[1], n, endpoint=False)
    p = np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])
    return p + rng.normal(0, noise, p.shape)


def test_circle_recovers_truth_and_rejects_outliers():
    p = _circle(400)
    p[::37] += 0.5  # 11 gross outliers
    f = fit_circle(p)
    assert np.hypot(*(f.center - (12.0, -3.0))) < 0.003
    assert f.radius == pytest.approx(7.5, abs=0.003)
    assert (~f.inliers).sum() >= 11 and f.n_points <= 389
    assert f.rms == pytest.approx(0.01, rel=0.2)
    assert f.diameter == pytest.approx(15.0, abs=0.006)


def test_circle_standard_errors_match_monte_carlo():
    fits = [fit_circle(_circle(200, noise=0.02, arc=(0.3, 2.5), seed=s)) for s in range(150)]
    cx = np.array([f.center[0] for f in fits])
    r = np.array([f.radius for f in fits])
    se_cx = np.median([f.center_se[0] for f in fits])
    se_r = np.median([f.radius_se for f in fits])
    assert np.std(cx) == pytest.approx(se_cx, rel=0.25)
    assert np.std(r) == pytest.approx(se_r, rel=0.25)


def test_algebraic_start_and_degenerate_input():
    c, r = fit_circle_algebraic(_circle(50, noise=0.0))
    assert np.allclose(c, (12.0, -3.0)) and r == pytest.approx(7.5)
    with pytest.raises(FitError):
        fit_circle(np.array([[0.0, 0.0], [1.0, 1.0]]))
    with pytest.raises(FitError):
        fit_circle_algebraic(np.column_stack([np.arange(10.0), np.arange(10.0)]))


def test_line_total_least_squares():
    rng = np.random.default_rng(1)
    t = np.linspace(-50, 50, 300)
    d = np.array([np.cos(0.3), np.sin(0.3)])
    p = np.array([5.0, 2.0]) + t[:, None] * d + rng.normal(0, 0.01, (300, 1)) * np.array([-d[1], d[0]])
    p[10] += 3.0
    f = fit_line(p)
    assert abs(abs(f.direction @ d) - 1) < 1e-8
    assert abs((np.array([5.0, 2.0]) - f.point) @ f.normal) < 0.003
    assert not f.inliers[10]
    assert f.straightness < 0.08 and f.rms == pytest.approx(0.01, rel=0.25)
    assert f.length == pytest.approx(100.0, abs=0.1)
    # slope error from the residuals vs Monte Carlo
    angs = []
    for s in range(100):
        q = np.array([5.0, 2.0]) + t[:, None] * d + np.random.default_rng(s).normal(0, 0.02, (300, 1)) * np.array([-d[1], d[0]])
        g = fit_line(q)
        angs.append(np.arctan2(g.direction[1], g.direction[0]))
    assert np.std(angs) == pytest.approx(g.angle_se, rel=0.25)
