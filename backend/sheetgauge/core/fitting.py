"""Geometric fits of circles and lines to edge points, with outlier rejection and
residual-based standard errors.

Circles: an algebraic initialisation (Kåsa's linear fit on centred, scaled data),
refined by geometric least squares (Gauss–Newton on the orthogonal distances
``|p - c| - r``), with iterative rejection of points beyond ``k`` robust standard
deviations (1.4826 MAD).  Lines: total least squares (the principal axis of the
points), with the same rejection.

Standard errors come from the residuals: ``cov = s² (JᵀJ)⁻¹`` with
``s² = Σ r² / (n - p)``; they describe the edge noise of the fit, not a calibration's
uncertainty (``core.dimensions`` adds that).

Units are whatever the points are in (px or mm); nothing here knows about cameras.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "CircleFit",
    "LineFit",
    "FitError",
    "fit_circle",
    "fit_circle_algebraic",
    "fit_line",
]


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


def _robust_sigma(r: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def fit_circle_algebraic(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Kåsa's algebraic circle fit on centred and scaled data: a linear least squares
    solve of ``x² + y² + D x + E y + F = 0``. Good enough to start the geometric fit."""
    pts = _points(xy, 3)
    m = pts.mean(axis=0)
    q = pts - m
    s = np.sqrt((q**2).sum(axis=1).mean()) or 1.0
    q = q / s
    sv = np.linalg.svd(q, compute_uv=False)
    if sv[-1] < 1e-9 * sv[0]:
        raise FitError("degenerate points for a circle (collinear)")
    A = np.column_stack([q, np.ones(len(q))])
    b = -(q**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = -0.5 * sol[:2]
    r2 = c @ c - sol[2]
    if not np.isfinite(r2) or r2 <= 0:
        raise FitError("degenerate points for a circle (collinear?)")
    return c * s + m, float(np.sqrt(r2) * s)


def _geometric_circle(pts: np.ndarray, c: np.ndarray, r: float, iters: int = 30):
    """Gauss–Newton on orthogonal distances; returns centre, radius, residuals, J."""
    c = c.astype(np.float64).copy()
    for _ in range(iters):
        dx = pts[:, 0] - c[0]
        dy = pts[:, 1] - c[1]
        d = np.hypot(dx, dy)
        d = np.where(d == 0, 1e-12, d)
        res = d - r
        J = np.column_stack([-dx / d, -dy / d, -np.ones_like(d)])
        try:
            step = np.linalg.solve(J.T @ J, -(J.T @ res))
        except np.linalg.LinAlgError:
            step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c += step[:2]
        r += step[2]
        if np.abs(step).max() < 1e-10 * max(1.0, abs(r)):
            break
    dx = pts[:, 0] - c[0]
    dy = pts[:, 1] - c[1]
    d = np.hypot(dx, dy)
    d = np.where(d == 0, 1e-12, d)
    J = np.column_stack([-dx / d, -dy / d, -np.ones_like(d)])
    return c, float(r), d - r, J


def fit_circle(xy: np.ndarray, *, reject_k: float = 3.5, max_rounds: int = 4) -> CircleFit:
    """Geometric least-squares circle with iterative outlier rejection.

    Points whose orthogonal residual exceeds ``reject_k`` robust sigmas (and a floor of
    1e-9 of the radius) are dropped and the fit is repeated, at most ``max_rounds``
    times.  Raises :class:`FitError` for fewer than 3 usable points.
    """
    raw = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    finite = np.isfinite(raw).all(axis=1)
    pts_all = raw[finite]
    if len(pts_all) < 3:
        raise FitError(f"need at least 3 finite points for a circle, got {len(pts_all)}")
    c, r = fit_circle_algebraic(pts_all)
    keep = np.ones(len(pts_all), bool)
    for _ in range(max_rounds):
        c, r, res, J = _geometric_circle(pts_all[keep], c, r)
        all_res = np.hypot(pts_all[:, 0] - c[0], pts_all[:, 1] - c[1]) - r
        sig = _robust_sigma(res)
        thr = max(reject_k * sig, 1e-9 * abs(r))
        new_keep = np.abs(all_res - np.median(res)) <= thr
        if new_keep.sum() < 3 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    c, r, res, J = _geometric_circle(pts_all[keep], c, r)
    n = int(keep.sum())
    dof = max(n - 3, 1)
    s2 = float(res @ res) / dof
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    inliers = np.zeros(len(raw), bool)
    inliers[np.flatnonzero(finite)[keep]] = True
    return CircleFit(
        center=c,
        radius=float(r),
        rms=float(np.sqrt(np.mean(res**2))),
        roundness=float(res.max() - res.min()),
        center_se=np.sqrt(np.abs(np.diag(cov)[:2])),
        radius_se=float(np.sqrt(abs(cov[2, 2]))),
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
    pts_all = raw[finite]
    if len(pts_all) < 2:
        raise FitError(f"need at least 2 finite points for a line, got {len(pts_all)}")
    keep = np.ones(len(pts_all), bool)
    for _ in range(max_rounds):
        m, d, nrm, res, t = _tls_line(pts_all[keep])
        all_res = (pts_all - m) @ nrm
        sig = _robust_sigma(res)
        thr = max(reject_k * sig, 1e-12)
        new_keep = np.abs(all_res - np.median(res)) <= thr
        if new_keep.sum() < 2 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    m, d, nrm, res, t = _tls_line(pts_all[keep])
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
