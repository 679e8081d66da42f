"""Minimax circles and the profile of a line (core.form) against shapes whose answer is
known by hand."""

import numpy as np
import pytest

from sheetgauge.core.fitting import fit_circle
from sheetgauge.core.form import (
    circle_by_fit,
    line_profile,
    maximum_inscribed_circle,
    minimum_circumscribed_circle,
)
from sheetgauge.core.parts import NominalArc, NominalLine


def _trilobe(R=10.0, a=0.05, c=(3.0, -2.0), n=720):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = R + a * np.cos(3 * th)
    return np.column_stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th)])


def test_trilobe_mcc_and_mic_are_its_lobes_and_valleys():
    # r = R + a cos 3θ: three peaks R + a, 120° apart, hold the MCC; three valleys R - a
    # the MIC; both centred on the shape's centre, while a least-squares fit gives R
    P = _trilobe()
    mcc = minimum_circumscribed_circle(P)
    mic = maximum_inscribed_circle(P, center0=(3.2, -1.9))
    assert mcc.radius == pytest.approx(10.05, abs=1e-9)
    assert mic.radius == pytest.approx(9.95, abs=1e-9)
    assert np.allclose(mcc.center, [3.0, -2.0], atol=1e-8) and np.allclose(mic.center, [3.0, -2.0], atol=1e-8)
    assert len(mcc.contacts) == 3 and len(mic.contacts) == 3
    ls = fit_circle(P)
    assert mic.radius < ls.radius < mcc.radius
    assert ls.radius == pytest.approx(10.0, abs=1e-4)


def test_rectangle_outline_circles():
    # the outline of a 4 x 2 rectangle: MCC through the corners (half-diagonal sqrt(5)),
    # MIC touching the long sides (radius 1)
    s = np.linspace(0, 1, 101)[:-1, None]
    corners = np.array([[0, 0], [4, 0], [4, 2], [0, 2], [0, 0]], float)
    P = np.vstack([a + s * (b - a) for a, b in zip(corners[:-1], corners[1:])])
    assert minimum_circumscribed_circle(P).radius == pytest.approx(np.sqrt(5.0), abs=1e-9)
    # (of the sampled points: between two samples 0.04 apart the circle reaches
    # sqrt(1 + 0.02²), the exact empty circle of the discrete outline)
    assert maximum_inscribed_circle(P, (2.0, 1.0)).radius == pytest.approx(np.hypot(1.0, 0.02), abs=1e-9)


def test_circle_by_fit_choice():
    P = _trilobe()
    c, r = circle_by_fit("ls", P, (3.0, -2.0), 10.0)
    assert r == 10.0
    assert circle_by_fit("mcc", P, (3.0, -2.0), 10.0)[1] == pytest.approx(10.05, abs=1e-9)
    assert circle_by_fit("mic", P, (3.0, -2.0), 10.0)[1] == pytest.approx(9.95, abs=1e-9)
    with pytest.raises(ValueError):
        circle_by_fit("mzc", P, (0, 0), 1.0)


def test_line_profile_zone_of_a_wavy_edge_and_of_an_arc():
    x = np.linspace(-5, 25, 301)
    P = np.column_stack([x, 0.004 * np.sin(x) + 0.001])
    ln = NominalLine(np.array([0.0, 0.0]), np.array([20.0, 0.0]))
    prof = line_profile(P, ln, band_mm=0.5, end_gap_mm=1.0)
    # only the points over [1, 19] count; the zone is twice the largest |deviation|
    assert len(prof.deviations) == 181
    assert prof.zone == pytest.approx(2 * (0.004 + 0.001), abs=2e-5)
    # a quarter arc of radius 5 measured 0.01 mm too large: zone 0.02
    th = np.radians(np.linspace(-30, 120, 151))
    Q = 5.01 * np.column_stack([np.cos(th), np.sin(th)])
    arc = NominalArc(np.zeros(2), 5.0, 0.0, 90.0)
    pa = line_profile(Q, arc, band_mm=0.5)
    assert len(pa.deviations) == 91 and pa.zone == pytest.approx(0.02, abs=1e-12)


def test_minimax_on_the_filtered_profile_is_not_inflated_by_noise():
    # a true 20 mm circle's rim with 5 um point noise: raw minimax radii are off by ~3
    # sigma (the extreme noise); on the 15 UPR profile the bias is a fraction of it
    from sheetgauge.core.form import filtered_rim

    rng = np.random.default_rng(1)
    th = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    r = 10.0 + rng.normal(0, 0.005, th.size)
    P = np.column_stack([r * np.cos(th), r * np.sin(th)])
    raw = minimum_circumscribed_circle(P).radius - 10.0
    assert raw > 0.012
    _, rf = circle_by_fit("mcc", P, (0.0, 0.0), 10.0, upr=15)
    _, ri = circle_by_fit("mic", P, (0.0, 0.0), 10.0, upr=15)
    assert 0 < rf - 10.0 < 0.004 and 0 < 10.0 - ri < 0.004
    # the filter's noise gain: sqrt(31 / 2000)
    assert filtered_rim(P, (0.0, 0.0), 10.0, 15)[1] == pytest.approx(np.sqrt(31 / 2000))


def _noisy_rim(rng, R=8.0, n=300, sigma=0.005, rho=0.0):
    """A true circle of radius R about the origin, its rim's radial noise sigma (an
    AR(1) sequence round the rim with lag-one correlation rho)."""
    th = np.sort(rng.uniform(-np.pi, np.pi, n))
    w = rng.normal(0.0, sigma, n)
    e = np.empty(n)
    e[0] = w[0]
    for i in range(1, n):
        e[i] = rho * e[i - 1] + np.sqrt(1.0 - rho * rho) * w[i]
    r = R + e
    return np.column_stack([r * np.cos(th), r * np.sin(th)]), th


def test_minimax_noise_bias_predicts_the_filtered_fits_bias_and_spread():
    # 60 round rims with 5 um white noise: the 15 UPR MCC reads large, the MIC small,
    # by what minimax_noise_bias computes from the angles and the noise alone
    from sheetgauge.core.form import minimax_noise_bias

    rng = np.random.default_rng(7)
    for fit, sign in (("mcc", 1.0), ("mic", -1.0)):
        errs, pred = [], []
        for i in range(60):
            P, th = _noisy_rim(rng)
            c = fit_circle(P, max_rounds=0)
            _, r = circle_by_fit(fit, P, c.center, c.radius, upr=15)
            errs.append(r - 8.0)
            if i < 4:  # the rims' angles differ, not their statistics
                pred.append(minimax_noise_bias(fit, th, 0.005, 15))
        errs = np.array(errs)
        bias = float(np.mean([p[0] for p in pred]))
        sd = float(np.mean([p[1] for p in pred]))
        assert sign * bias > 0.0015  # well above the filtered noise's sd / sqrt(60)
        assert np.mean(errs) == pytest.approx(bias, abs=3 * errs.std(ddof=1) / np.sqrt(len(errs)))
        assert errs.std(ddof=1) == pytest.approx(sd, rel=0.3)


def _ar1_band_gain(rho, n, ks):
    """The amplitude gain of an AR(1) noise (lag-one correlation rho between neighbours,
    unit marginal variance) over white noise of the same scatter, at the harmonics ks of
    n points at sorted uniform random angles: the angle from a point to its j-th
    neighbour is a Gamma(j, n / 2 pi) step, E cos(k step) = Re (1 - i w)^-j with
    w = 2 pi k / n, so the power gain is sum_j rho^|j| Re (1 - i w)^-|j|
    = 1 + 2 rho (1 - rho) / ((1 - rho)^2 + w^2)."""
    w = 2 * np.pi * np.asarray(ks, dtype=float) / n
    return float(np.sqrt(np.mean(1 + 2 * rho * (1 - rho) / ((1 - rho) ** 2 + w**2))))


def test_rim_noise_is_the_noise_power_in_the_filters_band():
    # white noise: its sigma; AR(1) noise with rho = 0.6 has (1 + rho)/(1 - rho) = 4 times
    # the power at the lowest harmonics and ~3.2 at the 16th-30th of 600 points (the band
    # rim_noise measures): ~1.8 times the sigma in amplitude, though the points scatter
    # by sigma
    from sheetgauge.core.form import rim_noise

    assert _ar1_band_gain(0.6, 600, range(16, 31)) == pytest.approx(1.79, abs=0.01)
    rng = np.random.default_rng(3)
    for rho in (0.0, 0.6):
        est = [rim_noise(_noisy_rim(rng, n=600, rho=rho)[0], (0.0, 0.0), 8.0, 15) for _ in range(20)]
        gain = _ar1_band_gain(rho, 600, range(16, 31))
        assert np.median([e[0] for e in est]) == pytest.approx(0.005 * gain, rel=0.1)


def test_rim_noise_correlation_is_the_lag_one_correlation_round_the_rim():
    # the high-pass below 2K lowers the residuals' own lag-one correlation; the
    # estimate undoes it (600 points: its sampling sd ~0.04-0.06). Where the AR(1)
    # model does not describe a rim's residuals (their lag-two correlation) it gives 0,
    # the flat noise: now and then a strongly correlated rim (1 in 10 here at 0.8)
    from sheetgauge.core.form import rim_noise_correlation

    rng = np.random.default_rng(5)
    for rho in (0.0, 0.5, 0.8):
        est = [rim_noise_correlation(_noisy_rim(rng, n=600, rho=rho)[0], (0.0, 0.0), 8.0, 15) for _ in range(10)]
        assert np.median(est) == pytest.approx(rho, abs=0.05)
        assert sum(e == 0.0 for e in est) <= (10 if rho == 0.0 else 2)


def test_refit_circles_reports_the_minimax_diameter_less_its_noise_bias():
    # the corrected MCC and MIC radii of noisy round rims are unbiased, their
    # standard error their spread (the uncorrected ones sit ~4 sd out); the noise is
    # correlated between neighbouring points (AR(1), rho 0.5): inside the filter's band
    # it has ~1.1 times the amplitude it has just above it, where its level is measured,
    # and a white noise at that level would leave ~1/6 of the bias in
    from sheetgauge.core.form_checks import refit_circles

    rng = np.random.default_rng(11)
    for fit in ("mcc", "mic"):
        errs, se = [], []
        for _ in range(30):
            P, _ = _noisy_rim(rng, n=400, rho=0.5)
            c = fit_circle(P, max_rounds=0)
            f = refit_circles(fit, [c], ("C1",), {"C1": P})[0]
            errs.append(f.radius - 8.0)
            se.append(f.radius_se)
        errs = np.array(errs)
        assert abs(np.mean(errs)) < 3 * errs.std(ddof=1) / np.sqrt(len(errs))
        assert errs.std(ddof=1) == pytest.approx(np.median(se), rel=0.35)
