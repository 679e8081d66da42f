"""The independent renderer of benchmarks/reference/raycast.py: its edge pixels against
the exact coverage of the pixel square, and its backlight fall-off against a linear mix."""

from __future__ import annotations

import cv2
import numpy as np
from reference.raycast import backlight_gain, radiance

SIZE = (120, 120)
T_MM = 2.0
TOP, BACK = 0.0, 1.0


def _camera():
    """Straight down from 1500 mm, turned 0.05 rad about the optical axis, no distortion;
    the principal point put so that the outline's right edge (x = 250 mm, at z = T)
    crosses the 120 x 120 window near its middle column."""
    f = 5000.0
    K = np.array([[f, 0, 60.0 - f * 250.0 / (1500.0 - T_MM)], [0, f, 60.0], [0, 0, 1]])
    return K, np.zeros(5), np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.0, 1500.0])


def _render(**kw):
    K, dist, rvec, tvec = _camera()
    # the nadir lies inside the outline: its wall is hidden, the edge is the top face's
    return radiance(K, dist, rvec, tvec, SIZE, outline=(-250.0, -200.0, 250.0, 200.0), holes=[(0.0, 0.0, 30.0)],
                    thickness_mm=T_MM, top=TOP, wall=0.5, back=BACK, **kw)


def _square_share(a, b, c):
    """Area of the unit pixel square [-0.5, 0.5]^2 where a x + b y < c (exact: the
    square clipped by a half-plane, shoelace formula)."""
    P = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
    out = []
    for k in range(4):
        p, q = P[k], P[(k + 1) % 4]
        fp, fq = a * p[0] + b * p[1] - c, a * q[0] + b * q[1] - c
        if fp < 0:
            out.append(p)
        if (fp < 0) != (fq < 0):
            s = fp / (fp - fq)
            out.append((p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])))
    if len(out) < 3:
        return 0.0
    x, y = np.array(out).T
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def _exact_backlight_share():
    """Per pixel, the share of its square that sees the backlight (right of the edge)."""
    K, dist, rvec, tvec = _camera()
    ends = np.array([[250.0, -30.0, -T_MM], [250.0, 30.0, -T_MM]])
    (u0, v0), (u1, v1) = cv2.projectPoints(ends, rvec, tvec, K, dist)[0].reshape(-1, 2)
    a, b = v1 - v0, -(u1 - u0)  # normal of the projected edge; a u + b v = c on it
    if a * 1.0 < 0:
        a, b = -a, -b
    c = a * u0 + b * v0
    share = np.zeros(SIZE[::-1])
    for v in range(SIZE[1]):
        for u in range(SIZE[0]):
            share[v, u] = 1.0 - _square_share(a, b, c - a * u - b * v)  # backlight where a u + b v > c
    return share


def test_edge_pixels_are_the_exact_coverage_of_the_pixel_square():
    """A straight, slightly slanted edge: each pixel's grey is its square's area share
    to 1/32 (16 x 16 rays where the edge crosses: the grid's bound for an edge between
    two columns of rays), and the edge's position, the summed share along a row, averaged
    over 10 rows, to 0.003 px.  The renderer's first version (4 x 4 rays only) was off
    by up to 0.1 in a pixel and 0.006 px over 10 rows, in runs along the edge."""
    share = _exact_backlight_share()
    crossed = (share > 0) & (share < 1)
    assert crossed.sum() >= SIZE[1]  # the edge crosses every row

    def errors(img):
        err = (img - TOP) / (BACK - TOP) - share
        return err, np.abs(err.sum(axis=1).reshape(-1, 10).mean(axis=1)).max()

    err, err10 = errors(_render(ss=4, ss_edge=16))
    assert np.abs(err[~crossed]).max() < 1e-12
    assert np.abs(err[crossed]).max() <= 1 / 32
    assert err10 <= 0.003
    coarse, coarse10 = errors(_render(ss=4, ss_edge=0))  # what the 4 x 4 grid alone does
    assert np.abs(coarse[crossed]).max() > 0.06 and coarse10 > 0.004


def test_backlight_falloff_mixes_linearly_in_edge_pixels():
    """Only the backlight falls off: a pixel an edge crosses is its top-face share of the
    top grey plus its backlight share of the vignetted backlight (the first version
    scaled the mixed grey, lighting such pixels by up to a quarter of the fall-off)."""
    flat = _render(corner_gain=1.0)
    dim = _render(corner_gain=0.5)
    w, h = SIZE
    uv = np.column_stack([np.tile(np.arange(w), h), np.repeat(np.arange(h), w)]).astype(np.float64)
    gain = backlight_gain(uv, SIZE, 0.5).reshape(h, w)
    expected = TOP + (flat - TOP) * gain
    mixed = (flat > TOP + 0.02) & (flat < BACK - 0.02)
    assert mixed.sum() >= 100
    assert gain[mixed].min() < 0.8  # the edge runs through a part of the field that falls off
    # the fall-off varies by < 0.01 across a pixel of this small field: that is the slack
    assert np.abs(dim - expected).max() <= 0.01 * (BACK - TOP)
