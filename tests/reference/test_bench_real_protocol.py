"""The real-washer benchmark's protocol (``benchmarks/bench_real.py``) on synthetic
inputs with known answers: the scale-and-bias fit and the sign of the bias, the naive
baseline's circles, the edge read at a fraction of its profile."""

from __future__ import annotations

import numpy as np
from scipy.special import erf

import bench_real


def test_scale_and_bias_fit_recovers_both_and_the_bias_moves_outer_and_hole_apart():
    rng = np.random.default_rng(3)
    s, b = 0.0174, 0.4  # mm/px; px into the material
    Do = 23.66 + rng.normal(0, 0.01, 30)
    Di = 19.02 + rng.normal(0, 0.01, 30)
    # an edge read b px into the material: the outline reads small, the hole large
    do, di = Do / s - 2 * b, Di / s + 2 * b
    train = np.arange(30) < 15
    s_fit, b_fit = bench_real._fit_scale_bias(do, di, Do, Di, train)
    assert abs(s_fit - s) < 1e-9 and abs(b_fit - b) < 1e-6
    e = bench_real._errors(do, di, Do, Di, s_fit, b_fit, ~train)
    assert e["all_rms"] < 1e-6 and len(e["ei"]) == 15


def _annulus(c_out, r_out, c_in, r_in, up=8, size=(300, 400)):
    """A dark washer (grey 15) on a bright backlight (255), rendered at ``up`` x and
    area-averaged down (an exact-area edge), px coordinates of pixel centres."""
    h, w = size
    yy, xx = (np.mgrid[0 : h * up, 0 : w * up] + 0.5) / up - 0.5
    dark = (np.hypot(xx - c_out[0], yy - c_out[1]) < r_out) & (np.hypot(xx - c_in[0], yy - c_in[1]) >= r_in)
    img = np.where(dark, 15.0, 255.0).reshape(h, up, w, up).mean(axis=(1, 3))
    return np.round(img).astype(np.uint8)


def test_naive_baseline_finds_both_circles_and_their_centre_distance():
    g = _annulus((200.3, 150.2), 120.0, (202.1, 149.4), 90.0)
    do, di, dist = bench_real._naive(g)
    # a pixel-centre contour of the thresholded mask sits ~0.5 px inside the material
    assert abs(do - 240.0) < 1.5 and abs(di - 180.0) < 1.5
    assert abs(dist - np.hypot(1.8, 0.8)) < 0.1
    do_o, di_o, dist_o = bench_real._naive(g, None)  # Otsu's level: same circles here
    assert abs(do_o - do) < 0.5 and abs(di_o - di) < 0.5 and abs(dist_o - dist) < 0.1


def test_crossing_reads_a_blurred_step_at_the_asked_fraction():
    sigma, edge = 1.2, 0.3  # px; the step's true position along PROFILE_S (+ into the material)
    s = bench_real.PROFILE_S
    prof = 15 + 240 * 0.5 * (1 - erf((s - edge) / (np.sqrt(2) * sigma)))  # bright outside, dark inside
    assert abs(bench_real._crossing(prof, 0.5) - edge) < 0.02
    # the 25 % point lies further into the material than the 75 % point, by 2 x 0.674 sigma
    d = bench_real._crossing(prof, 0.25) - bench_real._crossing(prof, 0.75)
    assert abs(d - 2 * 0.6745 * sigma) < 0.05
