"""Straight edges and discs land exactly where their truth says."""

import math

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.special import ndtr

from sheetgauge.sim import render_disc, render_edge


def _box_blurred_step(d, sigma):
    """Pixel-box integral of Phi(t / sigma) over [d - 1/2, d + 1/2] (the exact profile)."""
    def F(t):
        z = t / sigma
        return sigma * (z * ndtr(z) + np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi))
    return F(d + 0.5) - F(d - 0.5)


@pytest.mark.parametrize("offset", [0.0, 0.13, 0.5, 0.77, -0.31])
def test_vertical_edge_profile_fits_the_exact_model_at_the_true_position(offset):
    sigma = 1.0
    img, truth = render_edge(0.0, offset, sigma, size=(40, 24), bits=None, dark_dn=0.0, bright_dn=1.0)
    x = np.arange(40.0)
    row = img[12]
    sig_eff = sigma

    def resid(p):
        return _box_blurred_step(x - p[0], sig_eff) - row

    fit = least_squares(resid, [19.0])
    assert abs(fit.x[0] - truth.point_px[0]) < 1e-3
    # and the 50 % level of the exact profile is the edge (symmetry)
    assert abs(_box_blurred_step(np.array([0.0]), sigma)[0] - 0.5) < 1e-12


@pytest.mark.parametrize("angle", [3.0, 17.0, 38.0, 135.0, 200.0, 291.0, 88.0])
def test_angled_edge_line_area_gives_the_edge_crossing_to_0_01_px(angle):
    # Row (or column) sums are preserved by the pixel box and by the symmetric PSF for a
    # straight edge, so the dark length of each row is the edge's crossing of that row.
    img, truth = render_edge(angle, 0.37, 1.2, size=(96, 96), bits=16, dark_dn=2000.0, bright_dn=60000.0)
    n = np.array(truth.normal)
    p = np.array(truth.point_px)
    f = (img.astype(np.float64) - truth.dark_dn) / (truth.bright_dn - truth.dark_dn)
    if abs(n[0]) < abs(n[1]):  # nearly horizontal edge: work along columns
        f, n, p = f.T, n[::-1], p[::-1]
    lines = np.arange(30, 66)
    # the length of each row on the left side of the edge
    left_len = (1.0 - f[lines]).sum(axis=1) if n[0] > 0 else f[lines].sum(axis=1)
    # x where the line crosses row y: (x - px) n_x + (y - py) n_y = 0
    x_true = p[0] - (lines - p[1]) * n[1] / n[0]
    x_meas = -0.5 + left_len
    assert np.max(np.abs(x_meas - x_true)) < 0.01


def test_disc_darkness_equals_its_area_and_blur_preserves_it():
    for sigma in (0.0, 1.5):
        img, truth = render_disc(10.3, (20.2, 19.7), sigma, size=(48, 48), bits=None, inside_dn=1.0, outside_dn=0.0)
        assert abs(img.sum() - math.pi * 10.3**2) < 1e-3


def test_edge_noise_has_the_requested_sigma_and_seed_repeats():
    a, _ = render_edge(90.0, 0.0, 1.0, size=(200, 200), bits=None, noise_dn=2.0, seed=5)
    b, _ = render_edge(90.0, 0.0, 1.0, size=(200, 200), bits=None, noise_dn=2.0, seed=5)
    c, _ = render_edge(90.0, 0.0, 1.0, size=(200, 200), bits=None, noise_dn=0.0)
    assert np.array_equal(a, b)
    assert abs(np.std(a - c) - 2.0) < 0.05


@pytest.mark.parametrize("sigma", [0.85, 1.0, 1.5])
def test_50_percent_crossing_of_a_blurred_edge_is_the_true_edge_to_0_01_px(sigma):
    from scipy.interpolate import CubicSpline

    errs = []
    for off in np.linspace(-0.5, 0.5, 11):
        img, truth = render_edge(0.0, off, sigma, size=(40, 8), bits=None, dark_dn=0.0, bright_dn=1.0)
        cs = CubicSpline(np.arange(40.0), img[4])
        x50 = [t for t in cs.solve(0.5) if 5 < t < 35]
        assert len(x50) == 1
        errs.append(x50[0] - truth.point_px[0])
    # the spline's own interpolation error is a few thousandths of a px at these blurs
    assert np.max(np.abs(errs)) < 0.01
