"""Splitting a contour into straight segments and circular arcs.

A closed contour whose points all lie within ``tol`` of one circle is a *circle*
(a hole, a washer's outer edge).  Any other contour is split recursively: a chain is
kept as a line if a total-least-squares line holds its points within ``tol``, as an
arc if a geometric circle does, and otherwise cut at its Douglas–Peucker point (the
point farthest from the chord).  Adjacent pieces that one line (or one circle) still
fits are merged again, so the cut positions do not matter.  Pieces shorter than
``min_points`` are corners and are dropped; lines are refitted without ``trim`` points
at each end, where a blurred corner pulls the edge off the line.

The deviation test uses a high percentile (98 %) of the absolute residuals and a
looser bound on the maximum, so one stray edge point neither breaks a line nor hides a
corner.  Units are those of the points (mm on the plane, or px).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fitting import CircleFit, FitError, LineFit, fit_circle, fit_circle_algebraic, fit_line

__all__ = ["Segment", "ContourFeatures", "segment_contour"]


@dataclass(frozen=True)
class Segment:
    """A piece of a contour: ``kind`` 'line' or 'arc', points ``idx`` into the contour."""

    kind: str
    idx: np.ndarray
    fit: LineFit | CircleFit
    start_angle: float | None = None  # degrees, arcs only, in traversal order
    end_angle: float | None = None


@dataclass(frozen=True)
class ContourFeatures:
    """The features of one contour: a full ``circle`` or a list of ``segments``."""

    circle: CircleFit | None
    segments: list[Segment] = field(default_factory=list)

    @property
    def lines(self) -> list[Segment]:
        return [s for s in self.segments if s.kind == "line"]

    @property
    def arcs(self) -> list[Segment]:
        return [s for s in self.segments if s.kind == "arc"]


def _dev_ok(res: np.ndarray, tol: float) -> bool:
    a = np.abs(res)
    return bool(np.percentile(a, 98) <= tol and a.max() <= 4 * tol)


def _thin(pts: np.ndarray, n_max: int = 500) -> np.ndarray:
    """An evenly strided subset for the accept/split tests (the final fits use all)."""
    return pts if len(pts) <= n_max else pts[:: int(np.ceil(len(pts) / n_max))]


def _try_line(pts: np.ndarray, tol: float) -> LineFit | None:
    pts = _thin(pts)
    try:
        f = fit_line(pts, max_rounds=1)
    except FitError:
        return None
    return f if _dev_ok(f.residuals(pts), tol) else None


def _try_arc(pts: np.ndarray, tol: float, max_radius: float) -> CircleFit | None:
    # screen with the algebraic fit (cheap); only candidates get the geometric fit
    pts = _thin(pts)
    try:
        c, r = fit_circle_algebraic(pts)
    except FitError:
        return None
    if not np.isfinite(r) or r > max_radius:
        return None
    if not _dev_ok(np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) - r, 2.0 * tol):
        return None
    try:
        f = fit_circle(pts, max_rounds=1)
    except FitError:
        return None
    if not np.isfinite(f.radius) or f.radius > max_radius:
        return None
    return f if _dev_ok(f.residuals(pts), tol) else None


def _split_point(pts: np.ndarray) -> int:
    a, b = pts[0], pts[-1]
    ab = b - a
    L = np.hypot(*ab)
    if L < 1e-12:
        d = np.hypot(*(pts - a).T)
    else:
        d = np.abs((pts[:, 0] - a[0]) * ab[1] - (pts[:, 1] - a[1]) * ab[0]) / L
    i = int(np.argmax(d[1:-1])) + 1 if len(pts) > 2 else len(pts) // 2
    return i


def _classify(pts: np.ndarray, tol: float, max_radius: float):
    f = _try_line(pts, tol)
    if f is not None:
        return "line", f
    c = _try_arc(pts, tol, max_radius)
    if c is not None:
        return "arc", c
    return None, None


def _chains(n: int, valid: np.ndarray, closed: bool) -> list[np.ndarray]:
    """Index chains of consecutive valid points (wrapping for a closed contour)."""
    if valid.all():
        return [np.arange(n)]
    start = int(np.flatnonzero(~valid)[0])
    order = np.roll(np.arange(n), -start) if closed else np.arange(n)
    v = valid[order]
    # runs of True in v
    dv = np.diff(np.concatenate([[0], v.astype(int), [0]]))
    starts = np.flatnonzero(dv == 1)
    ends = np.flatnonzero(dv == -1)
    return [order[s:e] for s, e in zip(starts, ends)]


def segment_contour(
    points: np.ndarray,
    *,
    tol: float,
    min_points: int = 8,
    trim: int = 3,
    closed: bool = True,
    valid: np.ndarray | None = None,
    max_radius: float | None = None,
    circle_tol: float | None = None,
) -> ContourFeatures:
    """Split a contour into lines and arcs (or recognise it as one circle).

    Parameters
    ----------
    points : (N, 2) ordered contour points.
    tol : allowed deviation of points from their line/arc (98th percentile).
    min_points : shorter pieces are dropped (corners, noise).
    trim : points left out at each end of a line when refitting it.
    closed : the contour wraps around.
    valid : (N,) mask; invalid points (at the image border, failed edge fits) cut the
        contour and never join a feature.
    max_radius : arcs of larger radius are not accepted (default: 50 x the contour's
        extent); such pieces are split until lines fit.
    circle_tol : tolerance for the whole-contour circle test (default ``tol``).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = len(P)
    if valid is None:
        valid = np.isfinite(P).all(axis=1)
    else:
        valid = np.asarray(valid, bool) & np.isfinite(P).all(axis=1)
    if valid.sum() < min_points:
        return ContourFeatures(None, [])
    extent = float(np.ptp(P[valid], axis=0).max())
    if max_radius is None:
        max_radius = 50.0 * max(extent, 1e-9)
    ctol = tol if circle_tol is None else circle_tol

    nv = int(valid.sum())
    if closed and nv >= max(min_points, 12) and nv >= 0.8 * n:
        # the whole-contour circle test on the valid points: a few failed edge fits
        # (a glint, a speck of dust on the wall) must not turn a hole into arcs
        Pv = P[valid]
        c = _try_arc(Pv, ctol, max_radius)
        if c is not None:
            # a full circle must go all the way round: check angular coverage
            ang = np.sort(np.arctan2(Pv[:, 1] - c.center[1], Pv[:, 0] - c.center[0]))
            gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))
            if gaps.max() < np.pi / 6:
                return ContourFeatures(fit_circle(Pv), [])

    pieces: list[tuple[str, np.ndarray, object]] = []
    for chain in _chains(n, valid, closed):
        if len(chain) < min_points:
            continue
        if closed and valid.all():
            # cut the closed loop at two far-apart points first
            c0 = P.mean(axis=0)
            i0 = int(np.argmax(np.hypot(*(P - c0).T)))
            i1 = int(np.argmax(np.hypot(*(P - P[i0]).T)))
            a, b = sorted((i0, i1))
            roll = np.roll(np.arange(n), -a)
            cut = b - a
            stack = [roll[: cut + 1], roll[cut:]]
        else:
            stack = [chain]
        done: list[tuple[str, np.ndarray, object]] = []
        while stack:
            idx = stack.pop(0)
            if len(idx) < min_points:
                done.append(("short", idx, None))
                continue
            kind, fit = _classify(P[idx], tol, max_radius)
            if kind is not None:
                done.append((kind, idx, fit))
                continue
            k = _split_point(P[idx])
            stack[0:0] = [idx[: k + 1], idx[k:]]
        pieces.extend(done)

    # merge neighbours that one model still fits (repeat until stable)
    wrap = closed and valid.all()
    changed = True
    while changed and len(pieces) > 1:
        changed = False
        m = len(pieces)
        for i in range(m if wrap else m - 1):
            j = (i + 1) % m
            ki, kj = pieces[i][0], pieces[j][0]
            if ki == "short" or kj == "short" or ki != kj:
                continue
            idx = np.concatenate([pieces[i][1], pieces[j][1][1:]])
            if ki == "line":
                f = _try_line(P[idx], tol)
            else:
                f = _try_arc(P[idx], tol, max_radius)
            if f is None:
                continue
            merged = (ki, idx, f)
            if j == 0:
                pieces = [merged] + pieces[1:i]
            else:
                pieces = pieces[:i] + [merged] + pieces[j + 1 :]
            changed = True
            break

    segments: list[Segment] = []
    for kind, idx, fit in pieces:
        if kind == "short":
            continue
        if kind == "line":
            core = idx[trim:-trim] if len(idx) > 2 * trim + min_points else idx
            try:
                lf = fit_line(P[core])
            except FitError:
                continue
            ends = P[[idx[0], idx[-1]]]
            t = (ends - lf.point) @ lf.direction
            lf = LineFit(**{**lf.__dict__, "p1": lf.point + t[0] * lf.direction, "p2": lf.point + t[1] * lf.direction})
            segments.append(Segment("line", idx, lf))
        else:
            if len(idx) < max(min_points, 12):
                continue  # a blurred (concave) corner, not a drawn arc
            core = idx[trim:-trim] if len(idx) > 2 * trim + min_points else idx
            try:
                cf = fit_circle(P[core])
            except FitError:
                continue
            a = cf.angles_deg(P[[idx[0], idx[-1]]])
            segments.append(Segment("arc", idx, cf, float(a[0]), float(a[1])))
    return ContourFeatures(None, segments)
