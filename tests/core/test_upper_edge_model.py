"""The upper/lower edge geometry and the per-point edge-profile model."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from measure_synth import near_station  # noqa: E402

from sheetgauge.core.camera import project_plane_points  # noqa: E402
from sheetgauge.core.upper_edge import (  # noqa: E402
    contour_frame,
    curvature_correction,
    fit_edge_profiles,
    predict_wall_offset,
    wall_offsets_from_contour,
)


def _hole(center, r, n=400):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([center[0] + r * np.cos(t), center[1] + r * np.sin(t)])


def test_wall_is_visible_on_the_far_side_of_a_hole():
    st = near_station()
    cam, plane = st.camera, st.plane
    nadir = plane.nadir_plane_xy()
    c = nadir + np.array([25.0, 0.0])
    xy = _hole(c, 5.0)
    L = project_plane_points(cam, plane, xy, 0.0)
    U = project_plane_points(cam, plane, xy, 5.0)
    # material normal in the image: away from the hole's image centre
    cc = project_plane_points(cam, plane, c[None], 0.0)[0]
    m = (L - cc) / np.linalg.norm(L - cc, axis=1, keepdims=True)
    t = np.column_stack([m[:, 1], -m[:, 0]])
    d = wall_offsets_from_contour(cam, plane, L, m, xy, 5.0)
    far = np.einsum("ij,ij->i", xy - c, xy - nadir) > 0  # the wall faces the nadir
    assert (d[far] > 0).mean() > 0.95 and (d[~far] < 0).mean() > 0.95
    # where the normal points straight away from the nadir, Δ is the full crescent
    i = int(np.argmax(xy[:, 0]))
    assert d[i] == pytest.approx(np.hypot(*(U[i] - L[i])), rel=0.02)
    # the first-pass curvature formula is close on most of the crescent, but not at
    # its ends (why the pipeline's second pass uses the exact curves)
    _, m_cf, kap = contour_frame(L, smooth=0.5)
    kap = kap * np.sign(np.mean(np.einsum("ij,ij->i", m_cf, m)))  # curvature w.r.t. our m
    dp = predict_wall_offset(cam, plane, L, m, 5.0, kap)
    assert np.nanmedian(np.abs(dp - d)) < 0.02
    assert np.nanmax(np.abs(dp - d)[np.abs(d) > 2.0]) < 0.05
    assert t.shape == m.shape


def _render_profile(s_edges, greys, sigma, n=60, length=40, seed=0, noise=0.5):
    """A straight vertical edge image: grey greys[0] for x < e0, greys[1] between, ..."""
    import cv2

    ss = 8
    W = length * ss
    x = (np.arange(W) + 0.5) / ss - 0.5
    # exact area coverage of each sub-sample by the left side of every step
    h = 1.0 / ss
    row = np.full(W, greys[-1], float)
    for e, g in sorted(zip(s_edges, greys[:-1]), reverse=True):
        cov = np.clip((e - (x - h / 2)) / h, 0.0, 1.0)
        row = cov * g + (1 - cov) * row
    img = np.tile(row, (n * ss, 1))
    img = cv2.GaussianBlur(img, (0, 0), sigma * ss)
    img = img.reshape(n, ss, length, ss).mean(axis=(1, 3))
    img += np.random.default_rng(seed).normal(0, noise, img.shape)
    return img


def test_double_step_model_finds_the_lower_edge_under_a_narrow_crescent():
    # bright 220 | wall 76 for 1.2 px | dark 20, blur 0.9 px: the steps merge
    lower, delta = 18.3, 1.2
    img = _render_profile([lower, lower + delta], [220.0, 76.0, 20.0], 0.9)
    ys = np.arange(5, 55)
    q = np.column_stack([np.full(len(ys), 19.0), ys])
    m = np.tile([1.0, 0.0], (len(ys), 1))
    t = np.tile([0.0, 1.0], (len(ys), 1))
    f = fit_edge_profiles(img, q, m, t, np.full(len(ys), delta), sigma_px=np.hypot(0.9, 1 / np.sqrt(12)))
    assert np.median(q[:, 0] + f.s0) == pytest.approx(lower, abs=0.02)
    assert np.nanmedian(f.wall) == pytest.approx(76.0, abs=6.0)
    # a single-step fit of the same profile lands between the edges
    g = fit_edge_profiles(img, q, m, t, None)
    assert np.median(q[:, 0] + g.s0) > lower + 0.2


def test_curvature_helper():
    # a hole (centre of curvature on the bright side, kappa_m < 0) is pushed outward
    assert curvature_correction(np.array([-0.1]), 0.9)[0] == pytest.approx(0.5 * 0.81 * 0.1)


def test_wall_share_standard_error_is_its_spread_over_fresh_noise():
    # a merged double step (bright | wall 0.3 of the way | dark, 1.2 px crescent) on
    # many rows: the pooled wall share's reported se against its spread over 16 images
    lower, delta = 18.3, 1.2
    ys = np.arange(5, 195) + 0.37
    q = np.column_stack([np.full(len(ys), 19.0), ys])
    m = np.tile([1.0, 0.0], (len(ys), 1))
    t = np.tile([0.0, 1.0], (len(ys), 1))
    w, se = [], []
    for seed in range(16):
        img = _render_profile([lower, lower + delta], [220.0, 80.0, 20.0], 0.9, n=200, seed=seed, noise=2.0)
        f = fit_edge_profiles(img, q, m, t, np.full(len(ys), delta), sigma_px=np.hypot(0.9, 1 / np.sqrt(12)))
        w.append(f.wall_share)
        se.append(f.wall_share_se)
    ratio = np.std(w, ddof=1) / np.median(se)
    assert 0.6 < ratio < 1.6, ratio
