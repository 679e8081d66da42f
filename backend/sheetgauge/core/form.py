"""Form fits of ISO 12181 / ISO 1101 on measured edge points: the minimum circumscribed
and maximum inscribed circles (minimax fits), and the profile of a line against its
nominal element.

Associated circles (ISO 12181-2 sec. 3.3; ISO 14405-1's diameters):

* least squares (``"ls"``): the Gauss fit, ``core.fitting.fit_circle``;
* minimum circumscribed (``"mcc"``): the smallest circle holding every point, the
  size a shaft (an outer round outline) mates with; minimise ``max_i |p_i - c|``;
* maximum inscribed (``"mic"``): the largest circle inside the points, the size a
  hole mates with (a pin's diameter); maximise ``min_i |p_i - c|``.

Both are Chebyshev (minimax) problems in the centre. Linearised about a centre ``c0``
(``|p_i - c| ≈ r_i - n_i·δ``, ``r_i = |p_i - c0|``, ``n_i`` the unit direction) each is a
linear programme in ``(δ, R)``: MCC ``min R`` s.t. ``r_i - n_i·δ ≤ R``, MIC ``max R``
s.t. ``r_i - n_i·δ ≥ R``, solved by ``scipy.optimize.linprog`` (HiGHS) and repeated
about the new centre until the step is below 1e-10 mm (a few rounds: the linearisation
error is ``|δ|²/2r``). The MCC's problem is convex, its optimum unique; the MIC's is the
largest empty circle about the least-squares centre (the starting point), which for the
rim of a hole is the one meant. On raw noisy points a minimax radius is biased by the
extreme noise (about ``+2.5σ`` for MCC, ``-2.5σ`` for MIC on a thousand points), so,
as ISO 12181-2 prescribes, the profile is filtered first: the radial profile about the
least-squares circle low-passed to 15 undulations per revolution
(:func:`filtered_rim`, the cut-off of ``core.features``' filtered roundness), whose
noise is ``sqrt((2K+1)/N)`` of a point's. The filter leaves a bias: the extreme of the
filtered noise (a random trigonometric polynomial of degree K round the turn) lies
about one to two of its standard deviations out, so a round rim's MCC still reads
large and its MIC small. As GUM (JCGM 100 sec. 3.2.4) asks of a known systematic
effect, it is corrected, not left in: :func:`minimax_noise_bias` computes the
expected bias and the spread of the minimax radius from the rim's own angles, its
point noise and the filter, by drawing the noise (a seeded Monte Carlo of the
linearised fit, JCGM 101), and the value is reported less the bias, with the spread
and the correction's own sampling error as its edge-noise uncertainty. The
correction is the bias a round rim has; a rim whose form deviation is well above the
noise has its extremes set by the form, and a smaller bias.

Profile of a line (ISO 1101 sec. 18.5, without datums: the element in its best-fit
position; here in the part's alignment to the drawing): the measured points along a
nominal line or arc, and the zone ``2 max |d_i|`` (``d_i`` the signed normal
deviations) that must not exceed the tolerance ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

__all__ = ["MinimaxCircle", "minimum_circumscribed_circle", "maximum_inscribed_circle", "circle_by_fit",
           "LineProfile", "line_profile", "CIRCLE_FITS", "filtered_rim", "minimax_noise_bias", "rim_noise", "rim_angles", "filter_noise_gain",
           "rim_noise_correlation"]

CIRCLE_FITS = ("ls", "mcc", "mic")
_TOL_MM = 1e-10
_MAX_ROUNDS = 30


@dataclass(frozen=True)
class MinimaxCircle:
    """A minimax circle: ``center``, ``radius``, and the points that bound it
    (``contacts``: indices of the points at the radius, 2 or 3 in general)."""

    center: np.ndarray
    radius: float
    contacts: tuple[int, ...]
    kind: str  # 'mcc' | 'mic'


def _points(xy) -> np.ndarray:
    P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) < 3:
        raise ValueError("a circle fit needs at least 3 points")
    return P


def _minimax(P: np.ndarray, c0, outer: bool) -> MinimaxCircle:
    c = np.asarray(c0, dtype=np.float64).copy()
    for _ in range(_MAX_ROUNDS):
        d = P - c
        r = np.linalg.norm(d, axis=1)
        n = d / np.maximum(r, 1e-300)[:, None]
        # variables (dx, dy, R); MCC: min R, r_i - n_i.delta - R <= 0
        #                        MIC: max R, -(r_i - n_i.delta) + R <= 0
        s = 1.0 if outer else -1.0
        A = np.column_stack([-s * n, -s * np.ones(len(P))])
        b = -s * r
        cost = np.array([0.0, 0.0, s])
        bound = float(np.ptp(P, axis=0).max())
        res = linprog(cost, A_ub=A, b_ub=b, bounds=[(-bound, bound), (-bound, bound), (None, None)], method="highs")
        if not res.success:
            raise ValueError(f"minimax circle: {res.message}")
        step = res.x[:2]
        c = c + step
        if np.hypot(*step) < _TOL_MM:
            break
    r = np.linalg.norm(P - c, axis=1)
    R = float(r.max() if outer else r.min())
    contacts = tuple(int(i) for i in np.flatnonzero(np.abs(r - R) <= 1e-7 + 1e-9 * R))
    return MinimaxCircle(c, R, contacts, "mcc" if outer else "mic")


def minimum_circumscribed_circle(xy, center0=None) -> MinimaxCircle:
    """The smallest circle that holds every point (``center0``: a start, default the
    centroid)."""
    P = _points(xy)
    return _minimax(P, P.mean(axis=0) if center0 is None else center0, True)


def maximum_inscribed_circle(xy, center0=None) -> MinimaxCircle:
    """The largest circle inside the points, about ``center0`` (default: the centroid;
    give the least-squares centre of a hole's rim)."""
    P = _points(xy)
    return _minimax(P, P.mean(axis=0) if center0 is None else center0, False)


# samples of the filtered profile round the turn (its extremes to ~1e-4 of its amplitude)
_PROFILE_SAMPLES = 720


def _harmonics(n_points: int, upr: int) -> int:
    """The filter's highest harmonic K: ``upr``, at most one per 16 points, at least 1."""
    return int(max(1, min(upr, n_points // 16)))


def _trig_basis(t: np.ndarray, K: int) -> np.ndarray:
    k = np.arange(1, K + 1)
    return np.column_stack([np.ones_like(t), np.cos(t[:, None] * k), np.sin(t[:, None] * k)])


def _rim_residuals(xy, center, radius) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rim points (N, 2), their angles about ``center`` (rad) and their radial
    residuals from the circle (``center``, ``radius``)."""
    P = _points(xy)
    v = P - np.asarray(center, dtype=np.float64)
    return P, np.arctan2(v[:, 1], v[:, 0]), np.linalg.norm(v, axis=1) - float(radius)


def rim_angles(xy, center) -> np.ndarray:
    """The angles (rad) of the rim points ``xy`` about ``center``."""
    return _rim_residuals(xy, center, 0.0)[1]


def _band_rows(th: np.ndarray, K: int) -> np.ndarray:
    """The rows of the least-squares Fourier fit to ``2K`` at the angles ``th`` that give
    the coefficients of harmonics ``K+1 .. 2K`` (cos, then sin): the band just above the
    filter's cut-off, (2K, N)."""
    pinv = np.linalg.pinv(_trig_basis(th, 2 * K))  # (4K + 1, N)
    return pinv[np.r_[1 + K: 1 + 2 * K, 1 + 3 * K: 1 + 4 * K]]


def filter_noise_gain(n_points: int, upr: int) -> float:
    """The standard deviation of a filtered radius per unit point noise: ``sqrt((2K +
    1) / N)`` for the filter to ``upr`` undulations (:func:`filtered_rim`)."""
    return float(np.sqrt((2 * _harmonics(n_points, upr) + 1) / n_points))


def _linear_minimax(rho: np.ndarray, n: np.ndarray, outer: bool) -> np.ndarray:
    """Per column ``j`` of ``rho`` (samples, draws): ``min_δ max_i (ρ_ij - n_i·δ)``
    (``outer``; else ``max_δ min_i``), one linear programme in ``(δ_j, R_j)`` for all
    the draws together (block-diagonal and sparse: one HiGHS call)."""
    from scipy.sparse import block_diag, csr_matrix

    sgn = 1.0 if outer else -1.0
    m, k = rho.shape
    blk = csr_matrix(np.column_stack([-sgn * n, -sgn * np.ones(m)]))
    A = block_diag([blk] * k, format="csr")
    cost = np.tile([0.0, 0.0, sgn], k)
    bound = 10.0 * float(np.abs(rho).max()) + 1e-12
    r = linprog(cost, A_ub=A, b_ub=(-sgn * rho).T.ravel(), bounds=[(-bound, bound), (-bound, bound), (None, None)] * k,
                method="highs")
    if not r.success:
        raise ValueError(f"minimax noise: {r.message}")
    return r.x.reshape(k, 3)[:, 2]


def filtered_rim(xy, center, radius, upr: int) -> tuple[np.ndarray, float]:
    """The rim's radial profile about the least-squares circle low-passed to ``upr``
    undulations per revolution (a least-squares Fourier series, ISO 12181-2's filter;
    at most one harmonic per 8 points), sampled at :data:`_PROFILE_SAMPLES` angles;
    and the filter's noise gain ``sqrt((2K + 1) / N)`` (the standard deviation of a
    filtered radius per unit point noise)."""
    P, th, res = _rim_residuals(xy, center, radius)
    c = np.asarray(center, dtype=np.float64)
    K = _harmonics(len(P), upr)
    coef, *_ = np.linalg.lstsq(_trig_basis(th, K), res, rcond=None)
    ts = np.linspace(-np.pi, np.pi, _PROFILE_SAMPLES, endpoint=False)
    rs = float(radius) + _trig_basis(ts, K) @ coef
    return c + rs[:, None] * np.column_stack([np.cos(ts), np.sin(ts)]), filter_noise_gain(len(P), upr)


def rim_noise(xy, center, radius, upr: int) -> tuple[float, float]:
    """The white-noise level that has the rim's noise power in the filter's band, and
    its relative standard error: from the radial residuals' Fourier coefficients just
    above the band (harmonics ``K+1 .. 2K``, which the filter rejects), each divided by
    the variance a unit white noise gives it at these angles (``diag (BᵀB)⁻¹``):
    ``σ² = mean(a_k² / v_k)``, relative standard error ``1/sqrt(4K)`` of σ (a mean of
    2K squared normals). Neighbouring edge points share pixels, so their noise is
    correlated and its power at low harmonics is above what the points' scatter says
    (a 60 mm hole on the 8 MP station: about 1.9 times in amplitude); the band next to
    the cut-off measures it where it matters."""
    P, th, res = _rim_residuals(xy, center, radius)
    K = _harmonics(len(P), upr)
    band = _band_rows(th, K)
    coef = band @ res
    var1 = np.sum(band ** 2, axis=1)
    return float(np.sqrt(np.mean(coef**2 / var1))), float(1.0 / np.sqrt(4.0 * K))


# draws of the minimax fit's noise (its bias's sampling error is sd / sqrt(draws))
MINIMAX_DRAWS = 48
# the drawn profiles are sampled this often round the turn: at 15 UPR a 1° step misses
# a peak by < 1 % of the top harmonic's amplitude (the 720 of the fit itself: 0.2 %)
_NOISE_SAMPLES = 360


def _ar1_gain(rho: float, w: np.ndarray) -> np.ndarray:
    """The power spectrum of a unit-variance AR(1) sequence (lag-one correlation
    ``rho``) at the frequencies ``w`` (rad per point), relative to white noise's."""
    return (1.0 - rho * rho) / (1.0 - 2.0 * rho * np.cos(w) + rho * rho)


def rim_noise_correlation(xy, center, radius, upr: int) -> float:
    """The lag-one correlation of the rim's radial noise between neighbouring points
    round the rim (an AR(1) model of it: neighbouring edge points share pixels).

    From the residuals about the Fourier series to ``2K`` (the form is below that):
    their circular lag-one autocorrelation ``r̂₁``, round the rim in angle order. The
    high-pass has removed the harmonics to ``2K``, where a correlated noise has most
    of its power, so ``r̂₁`` is below ``ρ``: ``ρ`` solves ``r̂₁ = Σ g(ω) cos ω / Σ g(ω)``
    over the harmonics kept (``g`` the AR(1) spectrum, ``ω = 2πk/N``, the points taken
    as evenly spaced). The model is used only where it describes the residuals: the
    lag-two autocorrelation it then predicts must be the measured one within
    ``3/sqrt(N)`` (3 times its sampling error), and ``ρ`` inside ``±0.95``; else 0,
    the noise taken flat across the band at its level just above (the simulated 8 MP
    station's small holes, ~150 points, mostly have a residual of lag one ~0.1 and
    lag two ~-0.45: no AR(1))."""
    from scipy.optimize import brentq

    P, th, res = _rim_residuals(xy, center, radius)
    N = len(P)
    K = _harmonics(N, upr)
    B = _trig_basis(th, 2 * K)
    r = (res - B @ np.linalg.lstsq(B, res, rcond=None)[0])[np.argsort(th)]
    rr = max(float(r @ r), 1e-300)
    r1, r2 = float(r @ np.roll(r, 1) / rr), float(r @ np.roll(r, 2) / rr)
    k = np.arange(N)
    w = 2.0 * np.pi * k[(k > 2 * K) & (k < N - 2 * K)] / N

    def model(rho, lag=1):
        g = _ar1_gain(rho, w)
        return float(g @ np.cos(lag * w) / g.sum())

    lo, hi = -0.95, 0.95
    if not model(lo) < r1 < model(hi):
        return 0.0
    rho = float(brentq(lambda x: model(x) - r1, lo, hi, xtol=1e-6))
    return rho if abs(model(rho, 2) - r2) <= 3.0 / np.sqrt(N) else 0.0


def minimax_noise_bias(fit: str, angles, sigma: float, upr: int, *, rho: float = 0.0, draws: int = MINIMAX_DRAWS,
                       seed: int = 0) -> tuple[float, float]:
    """(bias, standard deviation) of the radius of the minimax circle ``fit`` (``"mcc"``
    or ``"mic"``) of a round rim measured at the point ``angles`` (rad, about its
    centre), its profile filtered to ``upr`` undulations per revolution
    (:func:`filtered_rim`). The rim's radial noise: ``sigma`` the white-noise level of
    its power just above the filter's band (:func:`rim_noise`, harmonics ``K+1 ..
    2K``), ``rho`` its lag-one correlation between neighbouring points round the rim
    (:func:`rim_noise_correlation`; 0: independent points, ``sigma`` their scatter).

    Linearised (the noise ≪ the radius): the filtered rim is the true circle plus
    ``ρ(φ) = B(φ) B⁺ e``, ``e`` the points' noise, ``B`` the Fourier basis to K; the
    noise is drawn round the rim in angle order as an AR(1) sequence, its variance
    scaled so that its expected power at ``K+1 .. 2K`` is ``sigma²`` (a correlated
    noise has more power inside the band than there: the draws carry its spectrum,
    not a white level). The minimax radius is ``R + min_δ max_φ (ρ(φ) - n(φ)·δ)``
    (MCC; ``max_δ min_φ`` for the MIC), a 3-variable linear programme per draw
    (``draws`` of them, seeded: the same rim gives the same correction)."""
    from scipy.signal import lfilter

    if fit not in ("mcc", "mic"):
        raise ValueError(f"minimax fit must be 'mcc' or 'mic', got {fit!r}")
    th = np.sort(np.asarray(angles, dtype=np.float64).ravel())
    if sigma <= 0 or len(th) < 3:
        return 0.0, 0.0
    N = len(th)
    rho = float(np.clip(rho, -0.95, 0.95))
    K = _harmonics(N, upr)
    # the unit AR(1) noise's power at K+1 .. 2K, per unit white: p_k^T R p_k / p_k^T p_k,
    # R_ij = rho^|i-j| (its terms to where rho^j < 1e-9)
    p = _band_rows(th, K)
    pp = np.sum(p * p, axis=1)
    acc = pp.copy()
    if rho != 0.0:
        for j in range(1, min(N, int(np.ceil(np.log(1e-9) / np.log(abs(rho)))) + 1)):
            acc += 2.0 * rho**j * np.sum(p[:, j:] * p[:, :-j], axis=1)
    sd_point = float(sigma) / np.sqrt(max(float(np.mean(acc / pp)), 1e-12))
    ts = np.linspace(-np.pi, np.pi, _NOISE_SAMPLES, endpoint=False)
    op = _trig_basis(ts, K) @ np.linalg.pinv(_trig_basis(th, K))  # (samples, N): points -> filtered profile
    rng = np.random.default_rng(seed)
    w = rng.normal(0.0, 1.0, (N, int(draws)))
    c = np.sqrt(1.0 - rho * rho)
    w[0] /= c  # the sequence stationary from its first point
    e = lfilter([c], [1.0, -rho], w, axis=0) * sd_point
    prof = op @ e  # (samples, draws)
    n = np.column_stack([np.cos(ts), np.sin(ts)])
    radii = _linear_minimax(prof, n, fit == "mcc")
    return float(radii.mean()), float(radii.std(ddof=1))


def circle_by_fit(fit: str, xy, ls_center, ls_radius, upr: int | None = None) -> tuple[np.ndarray, float]:
    """(centre, radius) of the associated circle ``fit`` (:data:`CIRCLE_FITS`) of the
    rim points ``xy``; ``"ls"`` returns the least-squares circle given. ``upr``: the
    minimax fits are taken on the profile filtered to that many undulations per
    revolution (:func:`filtered_rim`; None: on the points as they are)."""
    if fit == "ls":
        return np.asarray(ls_center, dtype=np.float64), float(ls_radius)
    if fit not in ("mcc", "mic"):
        raise ValueError(f"circle fit must be one of {CIRCLE_FITS}, got {fit!r}")
    P = xy if upr is None else filtered_rim(xy, ls_center, ls_radius, upr)[0]
    m = minimum_circumscribed_circle(P, ls_center) if fit == "mcc" else maximum_inscribed_circle(P, ls_center)
    return m.center, m.radius


@dataclass(frozen=True)
class LineProfile:
    """Signed normal deviations ``deviations`` (> 0: on the side of ``normal``) of the
    points along a nominal element, the zone ``zone = 2 max |d|``, and the points'
    indices ``index`` in the input."""

    deviations: np.ndarray
    index: np.ndarray

    @property
    def zone(self) -> float:
        return 2.0 * float(np.max(np.abs(self.deviations))) if len(self.deviations) else float("nan")


def line_profile(xy, entity, *, band_mm: float, end_gap_mm: float = 0.0) -> LineProfile:
    """The measured points ``xy`` (drawing coordinates, after the alignment) that lie
    along the nominal ``entity`` (a ``core.parts`` NominalLine or NominalArc): within
    ``band_mm`` of it and more than ``end_gap_mm`` from its ends (a blurred corner is
    not the element), with their signed normal deviations."""
    P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if hasattr(entity, "direction"):  # a line segment
        a, b = np.asarray(entity.start, float), np.asarray(entity.end, float)
        L = float(np.hypot(*(b - a)))
        u = (b - a) / max(L, 1e-12)
        nrm = np.array([-u[1], u[0]])
        t = (P - a) @ u
        d = (P - a) @ nrm
        along = (t >= end_gap_mm) & (t <= L - end_gap_mm)
    else:  # an arc: the deviation is radial, the ends by angle
        c, R = np.asarray(entity.center, float), float(entity.radius)
        v = P - c
        rr = np.linalg.norm(v, axis=1)
        d = rr - R
        ang = np.arctan2(v[:, 1], v[:, 0])
        a0 = np.radians(float(entity.start_angle))
        sweep = np.radians(float(entity.sweep()))
        rel = np.mod((ang - a0) * np.sign(sweep or 1.0), 2 * np.pi)
        gap = end_gap_mm / max(R, 1e-9)
        along = (rel >= gap) & (rel <= abs(sweep) - gap)
    keep = along & (np.abs(d) <= band_mm) & np.isfinite(d)
    idx = np.flatnonzero(keep)
    return LineProfile(d[idx], idx)
