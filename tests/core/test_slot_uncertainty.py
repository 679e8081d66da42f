"""A slot's length and width uncertainty through its own rim (core.form_checks): the
stadium fit's response to shifted points, and the thickness acting only on the rim's
upper-edge points."""

import numpy as np
import pytest

from sheetgauge.core.fitting import fit_rounded_rect
from sheetgauge.core.form_checks import SlotRim, _slot_u, stadium_gain


def _stadium(center=(40.0, -25.0), angle_deg=30.0, length=60.0, width=20.0, n=600):
    """Points round a stadium (a segment widened by R), evenly spaced along it."""
    u = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    v = np.array([-u[1], u[0]])
    R, a = width / 2, (length - width) / 2
    per = 4 * a + 2 * np.pi * R
    s = np.linspace(0, per, n, endpoint=False)
    pts = []
    for si in s:
        if si < 2 * a:  # the +v side, from -a to +a
            p = (-a + si) * u + R * v
        elif si < 2 * a + np.pi * R:  # the +u cap
            phi = np.pi / 2 - (si - 2 * a) / R
            p = a * u + R * (np.cos(phi) * u + np.sin(phi) * v)
        elif si < 4 * a + np.pi * R:  # the -v side
            p = (a - (si - 2 * a - np.pi * R)) * u - R * v
        else:  # the -u cap
            phi = -np.pi / 2 - (si - 4 * a - np.pi * R) / R
            p = -a * u + R * (np.cos(phi) * u + np.sin(phi) * v)
        pts.append(np.asarray(center) + p)
    return np.array(pts), u


def _fit(P):
    f = fit_rounded_rect(P, slot=True)
    return f.length, f.width


def test_stadium_gain_is_the_refits_response_to_shifted_points():
    P, u = _stadium()
    L0, W0 = _fit(P)
    gain, n = stadium_gain(P, P.mean(axis=0), u, L0, W0)
    rng = np.random.default_rng(2)
    # one end cap pushed out by 5 um (a shift no single parameter of the stadium
    # follows: the fit shares it out), and a smooth random normal shift over the rim
    cap = (P - P.mean(axis=0)) @ u > 20.0
    for shift in (np.where(cap, 0.005, 0.0), 0.003 * np.sin(np.linspace(0, 6 * np.pi, len(P)) + rng.uniform(0, 6))):
        L1, W1 = _fit(P + shift[:, None] * n)
        assert gain[0] @ shift == pytest.approx(L1 - L0, abs=2e-5)
        assert gain[1] @ shift == pytest.approx(W1 - W0, abs=2e-5)
    # every point out by 5 um: 10 um longer and wider
    assert gain.sum(axis=1) * 0.005 == pytest.approx([0.01, 0.01], abs=1e-9)


class _HeightOnly:
    """A calibration sensitivity with one component, the thickness's: each point moves
    by its own height displacement times sigma_T (core.calibration_sensitivity's
    convention for the last component)."""

    def __init__(self, sigma_t):
        self.sigma_t = sigma_t

    def displacements(self, xy, height_disp=None):
        return (np.asarray(height_disp, float) * self.sigma_t)[:, :, None]


def test_a_slots_thickness_uncertainty_counts_only_its_upper_edge_points():
    # a slot along the ray 150 mm from the nadir, its far half the lower edge (the wall
    # seen): a thickness error moves the near half only, which lengthens the slot by the
    # near cap's shift, (150 - 30) sigma_T / H; both ends moved alike (the probe points
    # of a plain distance) give L sigma_T / H, half of it
    from sheetgauge.core.dimensions import UncertaintyModel

    H, sig = 900.0, 0.02
    P, u = _stadium(center=(150.0, 0.0), angle_deg=0.0)
    c = P.mean(axis=0)
    far = (P - c) @ (c / np.linalg.norm(c)) > 0
    hd = -P / H  # the nadir at the origin
    hd[far] = 0.0
    rim = SlotRim(P, hd, np.zeros(len(P)))
    L0, W0 = _fit(P)
    L1, W1 = _fit(P + hd * sig)
    model = UncertaintyModel(sensitivity=_HeightOnly(sig))
    s = {"length_mm": L0, "width_mm": W0}
    uL = _slot_u(model, rim, c, u, s, 0, L0, 0.0, 0.0, u)
    uW = _slot_u(model, rim, c, u, s, 1, W0, 0.0, 0.0, np.array([-u[1], u[0]]))
    assert uL == pytest.approx(abs(L1 - L0), rel=0.02) and uL > 2e-3
    assert uW == pytest.approx(abs(W1 - W0), abs=2e-5)
    assert uL == pytest.approx((150.0 - 30.0) * sig / H, rel=0.02)

