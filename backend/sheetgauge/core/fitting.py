"""Geometric fits of circles and lines to edge points, with outlier rejection and
residual-based standard errors.

Circles: an algebraic initialisation (Kåsa's linear fit on centred, scaled data),
refined by geometric least squares (Gauss–Newton on the orthogonal distances
``|p - c| - r``), with iterative rejection of points beyond ``k`` robust standard
deviations (1.4826 MAD).  Lines: total least squares (the principal axis of the
points), with the same rejection.

Robust seeds (``lmeds_circle``): least median of squares [Rousseeuw1984] over circles
through triples of points, vectorised over the triples, so a hole whose edge carries
burrs, nicks or a dust speck starts its geometric fit from the circle most of its points
agree on.  Rounded rectangles and slots (``fit_rounded_rect``): geometric least squares
on the signed distance to a rounded box (MINPACK's Levenberg-Marquardt), a slot being
the box whose corner radius is its half width.

Standard errors come from the residuals: ``cov = s² (JᵀJ)⁻¹`` with
``s² = Σ r² / (n - p)``; they describe the edge noise of the fit, not a calibration's
uncertainty (``core.dimensions`` adds that).

Units are whatever the points are in (px or mm); nothing here knows about cameras.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import leastsq  # imported with the module: not in a timed first fit

__all__ = [
    "CircleFit",
    "LineFit",
    "FitError",
    "fit_circle",
    "fit_circle_algebraic",
    "fit_line",
    "refine_circle",
    "lmeds_circle",
    "RoundedRectFit",
    "fit_rounded_rect",
    "rounded_rect_distance",
    "median",
    "row_norms",
    "percentile",
]

# LMedS: candidate circles per seed.  With a share e of outliers, a triple is clean
# with probability (1 - e)^3; 32 triples miss a clean one with probability
# (1 - (1 - e)^3)^32 < 2e-6 at e = 30 % (a real hole's defects are a few percent).
LMEDS_TRIALS = 32
# points scored per candidate (an evenly strided subset: a median of 128 residuals
# locates the clean circle to a fraction of the edge noise)
LMEDS_SAMPLE = 128


class FitError(ValueError):
    """Too few or degenerate points for the requested fit."""


@dataclass(frozen=True)
class CircleFit:
    """A fitted circle.

    ``roundness`` is the peak-to-valley of the radial residuals of the inliers (the
    minimum-zone-like form error); ``rms`` their RMS; ``center_se``/``radius_se`` the
    standard errors from the residuals.  ``inliers`` is a mask over the input points.
    """

    center: np.ndarray
    radius: float
    rms: float
    roundness: float
    center_se: np.ndarray
    radius_se: float
    n_points: int
    inliers: np.ndarray
    cov: np.ndarray  # 3x3 covariance of (cx, cy, r)

    @property
    def diameter(self) -> float:
        return 2.0 * self.radius

    def residuals(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.hypot(xy[:, 0] - self.center[0], xy[:, 1] - self.center[1]) - self.radius

    def angles_deg(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.degrees(np.arctan2(xy[:, 1] - self.center[1], xy[:, 0] - self.center[0]))


@dataclass(frozen=True)
class LineFit:
    """A fitted line ``n·p = d`` (``n`` unit normal) through ``point`` along ``direction``.

    ``p1``/``p2`` are the projections of the extreme inliers onto the line;
    ``straightness`` is the peak-to-valley of the normal residuals of the inliers.
    ``angle_se`` (rad) and ``offset_se`` (along the normal, at ``point``) are the
    standard errors from the residuals.
    """

    point: np.ndarray
    direction: np.ndarray
    normal: np.ndarray
    offset: float
    p1: np.ndarray
    p2: np.ndarray
    rms: float
    straightness: float
    angle_se: float
    offset_se: float
    n_points: int
    inliers: np.ndarray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.p2 - self.p1))

    def residuals(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return xy @ self.normal - self.offset

    def position_se(self, t: float) -> float:
        """Standard error of the line's normal position at arc length ``t`` from
        ``point`` (offset and angle errors are uncorrelated about the centroid)."""
        return float(np.hypot(self.offset_se, t * self.angle_se))


def _points(xy: np.ndarray, n_min: int) -> np.ndarray:
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    ok = np.isfinite(pts).all(axis=1)
    pts = pts[ok]
    if len(pts) < n_min:
        raise FitError(f"need at least {n_min} finite points, got {len(pts)}")
    return pts


def row_norms(d: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(d, axis=1)`` of an (n, k) array: its own sums,
    ``sqrt(add.reduce(d * d))``, without its dispatch (which costs more than the sums
    on a hole's hundred points)."""
    return np.sqrt(np.add.reduce(d * d, axis=1))


def median(x: np.ndarray) -> float:
    """The median of a 1-D float array, as ``np.median`` computes it (the middle order
    statistic, or the mean of the two middle ones) from one ``np.partition``: without
    ``np.median``'s generic machinery, which costs more than the partition itself on
    the few hundred points of a contour piece.  NaN-free input."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    n = len(x)
    if n == 0:
        return float("nan")
    h = n // 2
    p = x.copy()  # partitioned in place (np.partition's own copy, without its wrapper)
    if n % 2:
        p.partition(h)
        return float(p[h])
    p.partition((h - 1, h))
    return float((p[h - 1] + p[h]) / 2.0)


def percentile(x: np.ndarray, q: float) -> float:
    """``np.percentile(x, q)`` (its default 'linear' method, its interpolation formula)
    from one ``np.partition`` of a 1-D NaN-free array."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    n = len(x)
    v = (q / 100.0) * (n - 1)
    lo = int(np.floor(v))
    hi = min(lo + 1, n - 1)
    p = np.partition(x, (lo, hi)) if hi > lo else np.partition(x, lo)
    a, b = float(p[lo]), float(p[hi])
    t = v - lo
    d = b - a
    return b - d * (1.0 - t) if t >= 0.5 else a + d * t


def _robust_sigma(r: np.ndarray) -> float:
    m = median(r)
    return float(1.4826 * median(np.abs(r - m)))


def fit_circle_algebraic(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Kåsa's algebraic circle fit on centred and scaled data: a linear least squares
    solve of ``x² + y² + D x + E y + F = 0``. Good enough to start the geometric fit.

    On centred data the normal equations split into a 2x2 system for (D, E) and
    ``F = -mean(x² + y²)``; they are solved from sums (no BLAS call: a threaded BLAS
    stalls on a busy machine far longer than these sums take)."""
    pts = _points(xy, 3)
    m = pts.mean(axis=0)
    qx = pts[:, 0] - m[0]
    qy = pts[:, 1] - m[1]
    z = qx * qx + qy * qy
    s = float(np.sqrt(z.mean())) or 1.0
    qx, qy, z = qx / s, qy / s, z / (s * s)
    sxx, sxy, syy = float(qx @ qx), float(qx @ qy), float(qy @ qy)
    # the scatter's eigenvalues: the smaller one ~0 means collinear points
    tr, det = sxx + syy, sxx * syy - sxy * sxy
    lo = 0.5 * (tr - np.sqrt(max(tr * tr - 4.0 * det, 0.0)))
    hi = tr - lo
    if not (hi > 0) or np.sqrt(max(lo, 0.0)) < 1e-9 * np.sqrt(hi):
        raise FitError("degenerate points for a circle (collinear)")
    bx, by = -float(qx @ z), -float(qy @ z)
    D = (syy * bx - sxy * by) / det
    E = (sxx * by - sxy * bx) / det
    F = -float(z.mean())
    c = np.array([-0.5 * D, -0.5 * E])
    r2 = float(c @ c) - F
    if not np.isfinite(r2) or r2 <= 0:
        raise FitError("degenerate points for a circle (collinear?)")
    return c * s + m, float(np.sqrt(r2) * s)


def _circle_normal(x, y, cx, cy, r):
    """Residuals, unit radial directions and the Gauss-Newton normal equations
    ``(JᵀJ, -Jᵀres)`` of the orthogonal distances ``|p - c| - r`` (J = [-u, -1]), from
    dot products of the point vectors (a 3x3 system; no matrix product handed to BLAS)."""
    dx = x - cx
    dy = y - cy
    d = np.hypot(dx, dy)
    if np.count_nonzero(d) < len(d):  # a point on the centre
        d[d == 0] = 1e-12
    ux = dx / d
    uy = dy / d
    res = d - r
    A = (float(ux @ ux), float(ux @ uy), float(ux.sum()), float(uy @ uy), float(uy.sum()), float(len(d)))
    b = (float(ux @ res), float(uy @ res), float(res.sum()))
    return res, ux, uy, A, b


def _solve_sym3(A, b):
    """x with ``M x = b`` for the symmetric 3x3 ``M`` given by its upper triangle
    ``A = (m00, m01, m02, m11, m12, m22)`` (cofactors; None when singular)."""
    a, bb, c, d, e, f = A
    c00, c01, c02 = d * f - e * e, c * e - bb * f, bb * e - c * d
    det = a * c00 + bb * c01 + c * c02
    if not abs(det) > 1e-300:
        return None
    c11, c12, c22 = a * f - c * c, bb * c - a * e, a * d - bb * bb
    x0, x1, x2 = b
    return ((c00 * x0 + c01 * x1 + c02 * x2) / det, (c01 * x0 + c11 * x1 + c12 * x2) / det,
            (c02 * x0 + c12 * x1 + c22 * x2) / det)


def _sym3(A) -> np.ndarray:
    a, b, c, d, e, f = A
    return np.array([[a, b, c], [b, d, e], [c, e, f]])


def _geometric_circle(pts: np.ndarray, c: np.ndarray, r: float, iters: int = 30):
    """Gauss–Newton on orthogonal distances; returns centre, radius, residuals, JᵀJ."""
    x = np.ascontiguousarray(pts[:, 0])
    y = np.ascontiguousarray(pts[:, 1])
    cx, cy, r = float(c[0]), float(c[1]), float(r)
    for _ in range(iters):
        res, ux, uy, A, b = _circle_normal(x, y, cx, cy, r)
        step = _solve_sym3(A, b)  # -(JᵀJ)⁻¹ Jᵀres with J = [-u, -1]
        if step is None:
            J = np.column_stack([-ux, -uy, -np.ones_like(ux)])
            step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        cx += float(step[0])
        cy += float(step[1])
        r += float(step[2])
        if max(abs(step[0]), abs(step[1]), abs(step[2])) < 1e-10 * max(1.0, abs(r)):
            break
    res, ux, uy, A, b = _circle_normal(x, y, cx, cy, r)
    return np.array([cx, cy]), float(r), res, _sym3(A)


def refine_circle(xy: np.ndarray, center: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    """Geometric least-squares circle (Gauss-Newton on the orthogonal distances) from
    ``(center, radius)``: the bare iteration of :func:`fit_circle`, no rejection, no
    covariance (for robust loops that re-choose the points themselves)."""
    c, r, _, _ = _geometric_circle(np.asarray(xy, dtype=np.float64).reshape(-1, 2), np.asarray(center, np.float64), float(radius))
    return c, r


def fit_circle(
    xy: np.ndarray,
    *,
    reject_k: float = 3.5,
    max_rounds: int = 4,
    init: tuple[np.ndarray, float] | None = None,
    keep: np.ndarray | None = None,
) -> CircleFit:
    """Geometric least-squares circle with iterative outlier rejection.

    Points whose orthogonal residual exceeds ``reject_k`` robust sigmas (and a floor of
    1e-9 of the radius) are dropped and the fit is repeated, at most ``max_rounds``
    times (``max_rounds=0``: one geometric fit on ``keep``, no rejection).  ``init``
    (centre, radius) starts the Gauss-Newton iteration (default: Kasa's algebraic
    fit); ``keep`` (mask over ``xy``) the points of the first round (default: all).
    Raises :class:`FitError` for fewer than 3 usable points.
    """
    raw = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    finite = np.isfinite(raw).all(axis=1)
    all_finite = bool(finite.all())
    pts_all = raw if all_finite else raw[finite]
    if len(pts_all) < 3:
        raise FitError(f"need at least 3 finite points for a circle, got {len(pts_all)}")
    if keep is None:
        keep = np.ones(len(pts_all), bool)
    else:
        keep = np.asarray(keep, bool).reshape(-1)
        keep = keep.copy() if all_finite else keep[finite]
    if keep.sum() < 3:
        raise FitError(f"need at least 3 kept points for a circle, got {int(keep.sum())}")
    c, r = (np.asarray(init[0], np.float64), float(init[1])) if init is not None else fit_circle_algebraic(pts_all[keep])
    for _ in range(max_rounds):
        c, r, res, _ = _geometric_circle(pts_all[keep], c, r)
        all_res = np.hypot(pts_all[:, 0] - c[0], pts_all[:, 1] - c[1]) - r
        sig = _robust_sigma(res)
        thr = max(reject_k * sig, 1e-9 * abs(r))
        new_keep = np.abs(all_res - median(res)) <= thr
        if new_keep.sum() < 3 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    c, r, res, JtJ = _geometric_circle(pts_all[keep], c, r)
    n = int(keep.sum())
    dof = max(n - 3, 1)
    s2 = float(res @ res) / dof
    try:
        cov = s2 * np.linalg.inv(JtJ)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    if all_finite:
        inliers = keep.copy()
    else:
        inliers = np.zeros(len(raw), bool)
        inliers[np.flatnonzero(finite)[keep]] = True
    dg = cov.diagonal()
    return CircleFit(
        center=c,
        radius=float(r),
        rms=float(np.sqrt(np.mean(res**2))),
        roundness=float(res.max() - res.min()),
        center_se=np.sqrt(np.abs(dg[:2])),
        radius_se=float(np.sqrt(abs(dg[2]))),
        n_points=n,
        inliers=inliers,
        cov=cov,
    )


def _tls_line(pts: np.ndarray):
    m = pts.mean(axis=0)
    q = pts - m
    # principal axis: eigenvector of the 2x2 scatter with the larger eigenvalue
    S = q.T @ q
    w, V = np.linalg.eigh(S)
    direction = V[:, 1]
    normal = V[:, 0]
    res = q @ normal
    return m, direction, normal, res, q @ direction


def fit_line(xy: np.ndarray, *, reject_k: float = 3.5, max_rounds: int = 4) -> LineFit:
    """Total-least-squares line with iterative outlier rejection.

    The direction is the principal axis of the inliers; residuals are orthogonal.
    ``angle_se = s / sqrt(Σ t²)`` and ``offset_se = s / sqrt(n)`` with ``t`` the
    positions along the line about the centroid.
    """
    raw = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    finite = np.isfinite(raw).all(axis=1)
    all_finite = bool(finite.all())
    pts_all = raw if all_finite else raw[finite]
    if len(pts_all) < 2:
        raise FitError(f"need at least 2 finite points for a line, got {len(pts_all)}")
    keep = np.ones(len(pts_all), bool)
    line = None  # the line of the current inliers, when a round has fitted it
    for _ in range(max_rounds):
        line = m, d, nrm, res, t = _tls_line(pts_all[keep])
        all_res = (pts_all - m) @ nrm
        sig = _robust_sigma(res)
        thr = max(reject_k * sig, 1e-12)
        new_keep = np.abs(all_res - median(res)) <= thr
        if new_keep.sum() < 2 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
        line = None
    # the inliers unchanged: the last round's line is the final one (the same points)
    m, d, nrm, res, t = _tls_line(pts_all[keep]) if line is None else line
    # orient the direction from the first to the last input point
    if (pts_all[keep][-1] - pts_all[keep][0]) @ d < 0:
        d = -d
        nrm = -nrm
        res = -res
        t = -t
    n = int(keep.sum())
    dof = max(n - 2, 1)
    s = float(np.sqrt(res @ res / dof))
    tt = float(t @ t)
    if all_finite:
        inliers = keep.copy()
    else:
        inliers = np.zeros(len(raw), bool)
        inliers[np.flatnonzero(finite)[keep]] = True
    return LineFit(
        point=m,
        direction=d,
        normal=nrm,
        offset=float(m @ nrm),
        p1=m + t.min() * d,
        p2=m + t.max() * d,
        rms=float(np.sqrt(np.mean(res**2))),
        straightness=float(res.max() - res.min()) if n else 0.0,
        angle_se=s / np.sqrt(tt) if tt > 0 else float("inf"),
        offset_se=s / np.sqrt(n),
        n_points=n,
        inliers=inliers,
    )


def lmeds_circle(xy: np.ndarray, *, n_trials: int = LMEDS_TRIALS, n_sample: int = LMEDS_SAMPLE,
                 seed: int = 0) -> tuple[np.ndarray, float, float]:
    """Least-median-of-squares circle [Rousseeuw1984]: the circle through three of the
    points whose median squared residual over the points is smallest.

    The triples are spread along the input order (for an ordered contour: points a
    third of the way round from each other, so the circles are well conditioned); each
    circle is the circumcircle of its triple.  All candidates are scored at once on an
    evenly strided subset of ``n_sample`` points: cost ``O(n_trials * n_sample)``,
    independent of the contour's length.  ``seed`` picks another (deterministic) set of
    triples.

    Returns (centre, radius, scale) with ``scale`` the robust standard deviation of the
    residuals, ``1.4826 (1 + 5/(n - 3)) sqrt(median r^2)`` (Rousseeuw & Leroy 1987,
    eq. 5.1.3).  Raises :class:`FitError` when fewer than 3 points are finite or every
    triple is collinear.
    """
    pts = _points(xy, 3)
    n = len(pts)
    # deterministic, well spread triples: golden-ratio (Weyl) sequences for the first
    # point and for the jitter of the other two (+-1/12 of the way round)
    q = (np.arange(n_trials) + 1 + seed) * 0.6180339887498949
    i = (np.floor((q % 1.0) * n)).astype(np.int64)
    jit = (((q * 1.618033988749895) % 1.0) - 0.5) * (n / 6.0)
    j = (i + n // 3 + jit.astype(np.int64)) % n
    k = (i + (2 * n) // 3 - jit.astype(np.int64)) % n
    m = pts.mean(axis=0)
    a, b, c = pts[i] - m, pts[j] - m, pts[k] - m
    # circumcentre of (a, b, c): solve 2 [b - a; c - a] x = [|b|^2 - |a|^2; |c|^2 - |a|^2]
    ba, ca = b - a, c - a
    det = 2.0 * (ba[:, 0] * ca[:, 1] - ba[:, 1] * ca[:, 0])
    rb = (b**2).sum(axis=1) - (a**2).sum(axis=1)
    rc = (c**2).sum(axis=1) - (a**2).sum(axis=1)
    scale2 = np.maximum((ba**2).sum(axis=1) * (ca**2).sum(axis=1), 1e-300)
    good = np.abs(det) > 1e-9 * np.sqrt(scale2)
    if not good.any():
        raise FitError("degenerate points for a circle (collinear)")
    with np.errstate(divide="ignore", invalid="ignore"):
        cx = (rb * ca[:, 1] - rc * ba[:, 1]) / det
        cy = (rc * ba[:, 0] - rb * ca[:, 0]) / det
    cen = np.column_stack([cx, cy])[good]
    rad = np.hypot(*(a[good] - cen).T)
    sub = pts[:: max(1, int(np.ceil(n / n_sample)))] - m
    res2 = (np.hypot(sub[None, :, 0] - cen[:, None, 0], sub[None, :, 1] - cen[:, None, 1]) - rad[:, None]) ** 2
    h = res2.shape[1] // 2  # the (upper) median, as LMedS defines it
    med = np.partition(res2, h, axis=1)[:, h]
    best = int(np.argmin(med))
    ns = sub.shape[0]
    scale = 1.4826 * (1.0 + 5.0 / max(ns - 3, 1)) * float(np.sqrt(med[best]))
    return cen[best] + m, float(rad[best]), scale


@dataclass(frozen=True)
class RoundedRectFit:
    """A fitted rounded rectangle (a slot when ``corner_radius == width / 2``).

    ``angle`` (rad, in (-pi/2, pi/2]) is the direction of the ``length`` side; ``length``
    and ``width`` are the outer extents (end to end, side to side); ``form`` the
    peak-to-valley of the inliers' residuals; ``*_se`` standard errors from the residuals;
    ``cov`` the covariance of (cx, cy, angle, length, width, corner_radius).
    """

    center: np.ndarray
    angle: float
    length: float
    width: float
    corner_radius: float
    is_slot: bool
    rms: float
    form: float
    center_se: np.ndarray
    angle_se: float
    length_se: float
    width_se: float
    corner_radius_se: float
    n_points: int
    inliers: np.ndarray
    cov: np.ndarray

    def residuals(self, xy: np.ndarray) -> np.ndarray:
        p = np.array([*self.center, self.angle, self.length / 2, self.width / 2, self.corner_radius])
        return rounded_rect_distance(np.asarray(xy, dtype=np.float64).reshape(-1, 2), p)

    def local(self, xy: np.ndarray) -> np.ndarray:
        """Points in the box's frame: (along the length, across)."""
        d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - self.center
        e = np.array([np.cos(self.angle), np.sin(self.angle)])
        return np.column_stack([d @ e, d @ np.array([-e[1], e[0]])])


def rounded_rect_distance(pts: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Signed distance of ``pts`` to the rounded box ``p = (cx, cy, angle, A, B, rc)``
    (half length A, half width B, corner radius rc <= min(A, B)): positive outside.

    In the box frame ``q = (|u| - (A - rc), |v| - (B - rc))`` and
    ``d = |max(q, 0)| + min(max(q_u, q_v), 0) - rc`` (the exact distance to a rounded
    box; with rc = B it is the distance to a stadium, i.e. a slot).
    """
    return _rr_distance(_RRTerms(pts, p))


class _RRTerms:
    """The box-frame quantities of :func:`rounded_rect_distance` at ``p`` that its
    Jacobian :func:`_rr_jacobian` shares (computed once for both: MINPACK asks for the
    Jacobian at the point whose residuals it has just taken)."""

    __slots__ = ("p", "c", "s", "u0", "v0", "qu", "qv", "pu", "pv", "L")

    def __init__(self, pts: np.ndarray, p: np.ndarray) -> None:
        cx, cy, th, A, B, rc = p
        c, s = np.cos(th), np.sin(th)
        dx, dy = pts[:, 0] - cx, pts[:, 1] - cy
        self.p, self.c, self.s = p, c, s
        self.u0, self.v0 = dx * c + dy * s, -dx * s + dy * c
        self.qu, self.qv = np.abs(self.u0) - (A - rc), np.abs(self.v0) - (B - rc)
        self.pu, self.pv = np.maximum(self.qu, 0.0), np.maximum(self.qv, 0.0)
        self.L = np.hypot(self.pu, self.pv)


def _rr_distance(t: _RRTerms) -> np.ndarray:
    return t.L + np.minimum(np.maximum(t.qu, t.qv), 0.0) - t.p[5]


def _rr_params(x: np.ndarray, slot: bool) -> np.ndarray:
    # x = (cx, cy, angle, A, B[, phi]): rc = B (slot) or rc = B (1 + sin phi) / 2, so the
    # corner radius stays in [0, B] without bounds (MINPACK's Levenberg-Marquardt)
    rc = x[4] if slot else 0.5 * x[4] * (1.0 + np.sin(x[5]))
    return np.array([x[0], x[1], x[2], x[3], x[4], rc])


def _rr_jacobian(pts: np.ndarray, p: np.ndarray) -> np.ndarray:
    """d distance / d (cx, cy, angle, A, B, rc) of :func:`rounded_rect_distance`.

    On a straight side the distance moves with the normal; on a corner arc with the
    direction from the arc's centre; the half extents move the side (or arc) outward
    only where the point projects beyond the straight part (``q > 0``)."""
    return _rr_jacobian_of(_RRTerms(pts, p))


def _rr_jacobian_of(t: _RRTerms) -> np.ndarray:
    """The (n, 6) Jacobian of :func:`_rr_jacobian` (C order)."""
    return np.ascontiguousarray(_rr_jacobian_rows(t).T)


def _rr_jacobian_rows(t: _RRTerms) -> np.ndarray:
    """The Jacobian transposed, (6, n): one contiguous row per parameter."""
    c, s, u0, v0, qu, qv, pu, pv, L = t.c, t.s, t.u0, t.v0, t.qu, t.qv, t.pu, t.pv, t.L
    corner = L > 0
    Lc = np.where(corner, L, 1.0)
    # gradient of d with respect to (qu, qv)
    gu = np.where(corner, pu / Lc, (qu >= qv).astype(float))
    gv = np.where(corner, pv / Lc, (qv > qu).astype(float))
    # q depends on (u0, v0) through |.| (the sign of u0, v0); (u0, v0) on (cx, cy, th)
    du, dv = np.where(u0 >= 0, gu, -gu), np.where(v0 >= 0, gv, -gv)
    J = np.empty((6, len(u0)))
    J[0] = -(du * c - dv * s)
    J[1] = -(du * s + dv * c)
    J[2] = du * v0 - dv * u0
    J[3] = -gu
    J[4] = -gv
    J[5] = gu + gv - 1.0
    return J


# without a start, the corner radius starts at this share of the half width
_RC_START_SHARE = 0.1
# the start's corner-radius angle phi stays off +-pi/2, where d rc / d phi vanishes
_PHI_START_BOUND = 0.999


def fit_rounded_rect(xy: np.ndarray, *, slot: bool, keep: np.ndarray | None = None,
                     init: np.ndarray | None = None) -> RoundedRectFit:
    """Geometric least-squares rounded rectangle (``slot=True``: a slot, whose ends are
    half circles) on the points ``xy[keep]``.

    Minimises the sum of squared signed distances (:func:`rounded_rect_distance`) with
    MINPACK's Levenberg-Marquardt (``scipy.optimize.leastsq`` with ``least_squares``'
    ``method='lm'`` settings; analytic Jacobian
    :func:`_rr_jacobian`; the corner radius is ``B (1 + sin phi) / 2``), from ``init``
    (cx, cy, angle, A, B, rc) or ``cv2.minAreaRect`` of the points.  Standard errors
    from the residuals, ``cov = s^2 (J^T J)^-1`` at the solution in
    (cx, cy, angle, length, width, rc).
    """
    raw = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    finite = np.isfinite(raw).all(axis=1)
    sel = finite if keep is None else finite & np.asarray(keep, bool)
    pts = raw[sel]
    npar = 5 if slot else 6
    if len(pts) < npar + 2:
        raise FitError(f"need at least {npar + 2} points for a {'slot' if slot else 'rectangle'}, got {len(pts)}")
    p = _rr_solve(pts, _rr_start(pts, init), slot)
    terms = _RRTerms(pts, p)
    res = _rr_distance(terms)
    cov6 = _rr_covariance(terms, res, slot)
    se = np.sqrt(np.abs(np.diag(cov6)))
    inliers = np.zeros(len(raw), bool)
    inliers[np.flatnonzero(sel)] = True
    return RoundedRectFit(
        center=p[:2].copy(),
        angle=float(p[2]),
        length=float(2 * p[3]),
        width=float(2 * p[4]),
        corner_radius=float(p[5]),
        is_slot=slot,
        rms=float(np.sqrt(np.mean(res**2))),
        form=float(res.max() - res.min()),
        center_se=se[:2],
        angle_se=float(se[2]),
        length_se=float(se[3]),
        width_se=float(se[4]),
        corner_radius_se=float(se[5]),
        n_points=len(pts),
        inliers=inliers,
        cov=cov6,
    )


def _rr_start(pts: np.ndarray, init: np.ndarray | None) -> tuple[float, ...]:
    """Start ``(cx, cy, angle, A, B, rc)``: ``init``, or the minimum-area rectangle of the
    points with ``A`` along its longer side and slightly rounded corners."""
    import cv2

    if init is None:
        (cx, cy), (w, h), ang = cv2.minAreaRect(pts.astype(np.float32))
        if w < h:
            w, h, ang = h, w, ang + 90.0
        start = cx, cy, np.radians(ang), 0.5 * w, 0.5 * h, _RC_START_SHARE * 0.5 * h
    else:
        start = tuple(float(v) for v in init)
    if not (start[3] > 0 and start[4] > 0):
        raise FitError("degenerate points for a rectangle (no extent)")
    return start


class _RRModel:
    """The residuals and Jacobian of a rounded-rectangle fit in the unbounded parameters
    of :func:`_rr_params`, sharing their box-frame terms at the last point asked for
    (and the Jacobian at the start, which leastsq's shape check and MINPACK's first
    step both ask for).  ``jac_rows`` is the Jacobian transposed, (parameters, points):
    MINPACK's own column-major layout (``col_deriv``), built row by row."""

    def __init__(self, pts: np.ndarray, slot: bool) -> None:
        self.pts, self.slot = pts, slot
        self._key, self._terms = None, None
        self._jkey, self._J = None, None

    def _at(self, x: np.ndarray) -> _RRTerms:
        key = x.tobytes()
        if key != self._key:
            self._key, self._terms = key, _RRTerms(self.pts, _rr_params(x, self.slot))
        return self._terms

    def fun(self, x: np.ndarray) -> np.ndarray:
        return _rr_distance(self._at(x))

    def jac_rows(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if key == self._jkey:
            return self._J.copy()
        self._jkey, self._J = key, self._jac_rows(x)
        return self._J.copy()

    def _jac_rows(self, x: np.ndarray) -> np.ndarray:
        J6 = _rr_jacobian_rows(self._at(x))
        J = np.empty((5 if self.slot else 6, J6.shape[1]))
        J[:4] = J6[:4]
        if self.slot:
            J[4] = J6[4] + J6[5]
        else:
            J[4] = J6[4] + J6[5] * 0.5 * (1.0 + np.sin(x[5]))
            J[5] = J6[5] * 0.5 * x[4] * np.cos(x[5])
        return J


def _rr_solve(pts: np.ndarray, start: tuple[float, ...], slot: bool) -> np.ndarray:
    """Levenberg-Marquardt from ``start`` in the unbounded parameters of :func:`_rr_params`;
    returns ``(cx, cy, angle, A, B, rc)`` with ``A >= B``, the angle in [-pi/2, pi/2)
    and ``0 <= rc <= B``."""
    cx, cy, th, A, B, rc = start
    phi = [] if slot else [np.arcsin(np.clip(2 * rc / B - 1, -_PHI_START_BOUND, _PHI_START_BOUND))]
    x0 = np.array([cx, cy, th, A, B] + phi)
    model = _RRModel(pts, slot)
    f0 = model.fun(x0)
    if not np.all(np.isfinite(f0)):  # least_squares' own check
        raise ValueError("Residuals are not finite in the initial point.")
    # least_squares(model.fun, x0, jac=model.jac, method="lm").x: the same MINPACK lmder
    # with least_squares' settings (tolerances 1e-8, at most 100 n evaluations, factor
    # 100, scaled by the Jacobian), called through leastsq without least_squares'
    # wrappers, which cost as much as the fit on a few hundred points
    x = leastsq(model.fun, x0, Dfun=model.jac_rows, full_output=True, col_deriv=True, ftol=1e-8, xtol=1e-8, gtol=1e-8,
                maxfev=100 * x0.size, factor=100.0, diag=None)[0]
    cx, cy, th, A, B, rc = _rr_params(x, slot)
    A, B = abs(A), abs(B)
    if B > A:  # keep A along the length
        th, A, B = th + np.pi / 2, B, A
    th = (th + np.pi / 2) % np.pi - np.pi / 2
    return np.array([cx, cy, th, A, B, min(abs(rc), B)])


def _rr_covariance(terms: _RRTerms, res: np.ndarray, slot: bool) -> np.ndarray:
    """Covariance of ``(cx, cy, angle, length, width, rc)`` from the residuals,
    ``s² (JᵀJ)⁻¹`` (a slot's ``rc = width / 2`` follows the width)."""
    # half extents -> full extents
    J = _rr_jacobian_of(terms) * np.array([1, 1, 1, 0.5, 0.5, 1])
    if slot:
        J = np.column_stack([J[:, :4], J[:, 4] + 0.5 * J[:, 5]])  # rc = width / 2
    n, k = J.shape
    s2 = float(res @ res) / max(n - k, 1)
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.full((k, k), np.inf)
    cov6 = np.zeros((6, 6))
    cov6[:k, :k] = cov
    if slot:
        cov6[5, :5] = cov6[4, :5] / 2
        cov6[:5, 5] = cov6[:5, 4] / 2
        cov6[5, 5] = cov6[4, 4] / 4
    return cov6
