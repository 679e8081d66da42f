"""Edges on the station simulator's images: holes end to end, against the simulator's
truth (the projected hole ellipse in px; its mean semi-axis as the radius)."""

from __future__ import annotations

import numpy as np
import pytest

from reference.edges import curvature_bias_px, detect_edges
from sheetgauge import sim
from sheetgauge.core.fitting import fit_circle


def _hole_errors(img, truth):
    ep = detect_edges(img)
    out = []
    for c in truth.circles:
        (cx, cy), (a, b) = c.ellipse_top.center_px, c.ellipse_top.semi_axes_px
        R = 0.5 * (a + b)
        sel = np.abs(np.hypot(ep.xy[:, 0] - cx, ep.xy[:, 1] - cy) - R) < 1.5
        assert sel.sum() > 5 * R, f"hole {c.name}: too few edge points"
        f = fit_circle(ep.xy[sel])
        corr = float(curvature_bias_px(np.median(ep.sigma_px[sel]), f.radius))
        out.append((c.name, float(np.hypot(f.center[0] - cx, f.center[1] - cy)),
                    2 * (f.radius + corr - R), 2 * (f.radius - R)))
    return out


def test_small_station_hole_centre_and_diameter_to_thousandths():
    img, truth = sim.SimStation.small().render_part(sim.small_part(0.0), seed=0)
    for name, dc, dd, dd_raw in _hole_errors(img, truth):
        assert dc < 0.005, name  # measured 0.0005 px
        assert abs(dd) < 0.01, name  # measured -0.0007 px
        assert dd_raw < -0.01, "uncorrected, the blur shrinks the hole"


@pytest.mark.slow
def test_full_station_image_holes_within_hundredths():
    img, truth = sim.SimStation.default().render_part(sim.paper_part(0.0), seed=0)
    errs = _hole_errors(img, truth)
    assert len(errs) == 9
    for name, dc, dd, _ in errs:
        assert dc < 0.01, name  # measured <= 0.0046 px
        assert abs(dd) < 0.02, name  # measured <= 0.0050 px
