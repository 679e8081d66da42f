"""Features of a contour: one whole shape (circle, slot, rectangle) with its edge
defects, or else straight segments and circular arcs.

Whole shapes first.  A closed contour is one *circle* when, after a robust fit, the
points that agree with one circle go all the way round and the rest are local defects.
Clean contours (every point within the defect floor of the geometric circle through
all of them) take a fast path; the others get a least-median-of-squares seed
([Rousseeuw1984], ``core.fitting.lmeds_circle``), then a geometric (orthogonal-distance)
fit on the inliers, iterated with the inliers re-chosen.  A point is off (a defect
point) when its residual leaves the circle's local *form* (the running median of the
residuals over ``1/(2 FORM_UPR)`` of the turn: a defect narrower than half that window
cannot move it) by more than ``DEFECT_K`` robust sigmas, or leaves the band
``max(circle_tol, FORM_REL r / 2)`` any form may fill; so an out-of-round hole stays one
circle with its roundness, while a burr, a nick or a dust speck is a defect
(``core.defects``).  The circle is accepted when the defects cover at most
``MAX_DEFECT_SHARE`` of the points, no gap in the inliers exceeds ``MAX_GAP_DEG``, the
form stays within ``max(2 circle_tol, FORM_REL r)`` peak to valley and the residuals
about the form within ``circle_tol`` RMS.  Roundness is reported twice: the
peak-to-valley of the inliers' residuals about the least-squares circle (``roundness``,
what api-v1 reports, edge noise included) and that of the inliers' profile filtered to
``FORM_UPR`` undulations per revolution (a least-squares Fourier series, the cut-off of
ISO 12181-2's 15 UPR filter: ``roundness_filtered``, comparable with a CMM's).

Otherwise a *slot* (a stadium: two lines and two half circles) or a *rounded
rectangle* is tried the same way on its signed distance (``core.fitting.
fit_rounded_rect``); an accepted one also gives its lines and corner arcs, fitted on
the inliers of each side.

Any other contour is split recursively: a chain is kept as a line if a
total-least-squares line holds its points within ``tol``, as an arc if a geometric
circle does, and otherwise cut at its Douglas–Peucker point (the point farthest from
the chord).  Adjacent pieces that one line (or one circle) still fits are merged again,
so the cut positions do not matter.  Pieces shorter than ``min_points`` are corners and
are dropped; lines are refitted without ``trim`` points at each end, where a blurred
corner pulls the edge off the line.  The deviation test uses a high percentile (98 %) of
the absolute residuals and a looser bound on the maximum, so one stray edge point
neither breaks a line nor hides a corner.

Units are those of the points (mm on the plane, or px).  With ``points_px`` (the same
contour in image px) every record carries both: the shape is decided and its inliers
chosen in the measurement units, then refitted on the px points with the same inliers.
Cost: linear in the contour's points (the seed scores a fixed subsample).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import median_filter

from .defects import EdgeDefect, defect_runs, describe_defects
from .fitting import (
    CircleFit,
    FitError,
    LineFit,
    RoundedRectFit,
    fit_circle,
    fit_circle_algebraic,
    fit_line,
    fit_rounded_rect,
    lmeds_circle,
    median,
    percentile,
    refine_circle,
)

__all__ = [
    "Segment",
    "ContourFeatures",
    "CircleFeature",
    "ArcFeature",
    "LineFeature",
    "SlotFeature",
    "RectFeature",
    "EdgeDefect",
    "segment_contour",
]

# off-form residuals beyond this many robust sigmas are defect points (Gaussian edge
# noise passes 4.5 sigma with probability 7e-6 per point: ~0.01 false points per hole)
DEFECT_K = 4.5
# ... and never closer to the form than this share of the segment tolerance (a clean
# simulated edge has sigma ~0.003 px: sub-tolerance ripples are not defects)
DEFECT_FLOOR_TOL = 0.5
# a whole shape: at most this share of its points may be defects
MAX_DEFECT_SHARE = 0.15
# a full circle: no gap in its inliers wider than this (a hole cut by the image border
# is an arc, not a circle)
MAX_GAP_DEG = 30.0
# the form filter's cut-off (undulations per revolution, ISO 12181-2's 15 UPR); at
# most one harmonic per FORM_POINTS_PER_UPR points, for small holes
FORM_UPR = 15
FORM_POINTS_PER_UPR = 8
# the filtered profile is fitted on at most about this many evenly strided inliers
# (12 per undulation at 15 UPR: the series is determined, the edge noise averaged)
FORM_SAMPLE = 360
# a circle's form may reach this share of its radius peak to valley (a real washer is
# out of round by ~0.3 %; a rounded square's form is ~20 % of its radius)
FORM_REL = 0.02
# robust rounds of a whole-shape fit (inliers re-chosen each round; converges in 2-3)
ROBUST_ROUNDS = 4
# a slot (or a rectangle with full-round corners) is at least this much longer than
# wide; rounder ones are circles (or out-of-round holes), not slots
MIN_ELONGATION = 0.05
# a slot or a rectangle fills at least this share of its convex hull (a speck or a
# nick changes it by well under 1 %; an outline with notches or a bend does not pass)
MIN_BOX_SOLIDITY = 0.98
# slots and rectangles: the robust rounds run on at most this many evenly strided
# points (the final fit uses every inlier)
BOX_SAMPLE = 400
# rectangles: the corner radii (shares of the half width) the fit starts from
RECT_INIT_RC = (0.1, 0.6)
# a rectangle's defect whose deepest point is within this many depths (plus the corner
# radius) of a sharp corner is a corner of another radius, not a defect (a corner
# rounded by R reads about R (sqrt 2 - 1) deep at about as far from the sharp corner)
CORNER_DEFECT_RATIO = 3.0
# slots and rectangles: a side's line and a corner's arc leave out points this close
# (in shares of the corner radius) to where the side meets the corner
SIDE_MARGIN = 0.15


@dataclass(frozen=True)
class Segment:
    """A piece of a contour: ``kind`` 'line' or 'arc', points ``idx`` into the contour."""

    kind: str
    idx: np.ndarray
    fit: LineFit | CircleFit
    start_angle: float | None = None  # degrees, arcs only, in traversal order
    end_angle: float | None = None
    fit_px: LineFit | CircleFit | None = None  # the same piece fitted in image px


def _r(v):
    return None if v is None else round(float(v), 6)


def _rv(v):
    return None if v is None else [round(float(x), 6) for x in v]


@dataclass(frozen=True)
class CircleFeature:
    """A whole contour that is one circle (a hole, a washer's outer edge).

    Geometry in image px (``*_px``) and in the measurement units (``*_mm``; None in
    pixel mode), each with its standard error from the residuals (``*_se``).
    ``roundness_*``: peak-to-valley of the inliers' residuals about the least-squares
    circle; ``roundness_filtered_*``: that of the ``FORM_UPR``-filtered profile;
    ``rms_px``: RMS of the inliers' residuals; ``n_outliers``: defect points left out;
    ``fit``: the circle in the measurement units (what dimensions and part programs use).
    """

    kind: str
    center_px: tuple[float, float]
    center_px_se: tuple[float, float]
    diameter_px: float
    diameter_px_se: float
    roundness_px: float
    roundness_filtered_px: float
    rms_px: float
    n_points: int
    n_outliers: int
    defects: tuple[EdgeDefect, ...]
    fit: CircleFit
    center_mm: tuple[float, float] | None = None
    center_mm_se: tuple[float, float] | None = None
    diameter_mm: float | None = None
    diameter_mm_se: float | None = None
    roundness_mm: float | None = None
    roundness_filtered_mm: float | None = None

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "center_px": _rv(self.center_px), "center_px_se": _rv(self.center_px_se),
            "diameter_px": _r(self.diameter_px), "diameter_px_se": _r(self.diameter_px_se),
            "center_mm": _rv(self.center_mm), "center_mm_se": _rv(self.center_mm_se),
            "diameter_mm": _r(self.diameter_mm), "diameter_mm_se": _r(self.diameter_mm_se),
            "roundness_px": _r(self.roundness_px), "roundness_mm": _r(self.roundness_mm),
            "roundness_filtered_px": _r(self.roundness_filtered_px),
            "roundness_filtered_mm": _r(self.roundness_filtered_mm),
            "rms_px": _r(self.rms_px), "n_points": int(self.n_points), "n_outliers": int(self.n_outliers),
            "defects": [d.to_dict() for d in self.defects],
        }


@dataclass(frozen=True)
class ArcFeature:
    """A circular arc of a contour (a fillet, a corner, a partial hole); angles in
    degrees about the centre, image axes, in traversal order."""

    center_px: tuple[float, float]
    center_px_se: tuple[float, float]
    diameter_px: float
    diameter_px_se: float
    roundness_px: float
    start_angle_deg: float
    end_angle_deg: float
    n_points: int
    n_outliers: int
    fit: CircleFit
    center_mm: tuple[float, float] | None = None
    center_mm_se: tuple[float, float] | None = None
    diameter_mm: float | None = None
    diameter_mm_se: float | None = None
    roundness_mm: float | None = None
    defects: tuple[EdgeDefect, ...] = ()


@dataclass(frozen=True)
class LineFeature:
    """A straight segment: end points (projections of the extreme inliers), direction
    angle (degrees, image axes), straightness (peak-to-valley of the inliers)."""

    p1_px: tuple[float, float]
    p2_px: tuple[float, float]
    angle_deg: float
    angle_se_deg: float
    offset_se_px: float
    straightness_px: float
    length_px: float
    n_points: int
    n_outliers: int
    fit: LineFit
    p1_mm: tuple[float, float] | None = None
    p2_mm: tuple[float, float] | None = None
    offset_se_mm: float | None = None
    straightness_mm: float | None = None
    length_mm: float | None = None
    defects: tuple[EdgeDefect, ...] = ()


@dataclass(frozen=True)
class _BoxFeature:
    kind: str
    center_px: tuple[float, float]
    center_px_se: tuple[float, float]
    length_px: float
    length_px_se: float
    width_px: float
    width_px_se: float
    axis_angle_deg: float
    axis_angle_se_deg: float
    corner_radius_px: float
    form_px: float
    rms_px: float
    n_points: int
    n_outliers: int
    defects: tuple[EdgeDefect, ...]
    fit: RoundedRectFit
    center_mm: tuple[float, float] | None = None
    center_mm_se: tuple[float, float] | None = None
    length_mm: float | None = None
    length_mm_se: float | None = None
    width_mm: float | None = None
    width_mm_se: float | None = None
    corner_radius_mm: float | None = None
    form_mm: float | None = None

    def to_dict(self) -> dict:
        d = {
            "kind": self.kind,
            "center_px": _rv(self.center_px), "center_px_se": _rv(self.center_px_se),
            "center_mm": _rv(self.center_mm), "center_mm_se": _rv(self.center_mm_se),
            "length_px": _r(self.length_px), "length_px_se": _r(self.length_px_se),
            "length_mm": _r(self.length_mm), "length_mm_se": _r(self.length_mm_se),
            "width_px": _r(self.width_px), "width_px_se": _r(self.width_px_se),
            "width_mm": _r(self.width_mm), "width_mm_se": _r(self.width_mm_se),
            "axis_angle_deg": _r(self.axis_angle_deg), "axis_angle_se_deg": _r(self.axis_angle_se_deg),
            "form_px": _r(self.form_px), "form_mm": _r(self.form_mm), "rms_px": _r(self.rms_px),
            "n_points": int(self.n_points), "n_outliers": int(self.n_outliers),
            "defects": [x.to_dict() for x in self.defects],
        }
        if isinstance(self, RectFeature):
            d["corner_radius_px"] = _r(self.corner_radius_px)
            d["corner_radius_mm"] = _r(self.corner_radius_mm)
        return d


@dataclass(frozen=True)
class SlotFeature(_BoxFeature):
    """A whole contour that is one slot (a stadium): ``length`` end to end, ``width``
    side to side (= twice the end radius ``corner_radius``), ``axis_angle_deg`` the
    direction of its length (image axes, in (-90, 90])."""


@dataclass(frozen=True)
class RectFeature(_BoxFeature):
    """A whole contour that is one (rounded) rectangle: ``length`` >= ``width``, the
    corner radius, ``axis_angle_deg`` the direction of the length side."""


@dataclass(frozen=True)
class ContourFeatures:
    """The features of one contour.

    ``circle``: the whole-contour circle fit (measurement units) or None; ``shape``: the
    whole-shape record (:class:`CircleFeature`, :class:`SlotFeature`,
    :class:`RectFeature`) or None; ``segments``: lines and arcs (for a slot or a
    rectangle, its sides and corners); ``defects``: the edge defects of the shape.
    """

    circle: CircleFit | None
    segments: list[Segment] = field(default_factory=list)
    shape: CircleFeature | SlotFeature | RectFeature | None = None
    defects: tuple[EdgeDefect, ...] = ()

    @property
    def lines(self) -> list[Segment]:
        return [s for s in self.segments if s.kind == "line"]

    @property
    def arcs(self) -> list[Segment]:
        return [s for s in self.segments if s.kind == "arc"]

    def line_features(self, mm: bool) -> list[LineFeature]:
        return [_line_feature(s, mm) for s in self.lines]

    def arc_features(self, mm: bool) -> list[ArcFeature]:
        return [_arc_feature(s, mm) for s in self.arcs]


def _dev_ok(res: np.ndarray, tol: float) -> bool:
    a = np.abs(res)
    return bool(percentile(a, 98) <= tol and a.max() <= 4 * tol)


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


def _robust_sigma(x: np.ndarray) -> float:
    return float(1.4826 * median(np.abs(x - median(x)))) if len(x) else 0.0


def _shoelace(P: np.ndarray) -> float:
    return 0.5 * float(np.dot(P[:, 0], np.roll(P[:, 1], -1)) - np.dot(P[:, 1], np.roll(P[:, 0], -1)))


def _form_basis(theta: np.ndarray, K: int) -> np.ndarray:
    """Fourier basis 1, cos k theta, sin k theta (k = 1..K) of a radial profile."""
    k = np.arange(1, K + 1)
    kt = theta[:, None] * k[None, :]
    D = np.empty((len(theta), 2 * K + 1))
    D[:, 0] = 1.0
    D[:, 1 : K + 1] = np.cos(kt)  # taken whole (contiguous), then placed
    D[:, K + 1 :] = np.sin(kt)
    return D


def _form_coef(D: np.ndarray, res: np.ndarray) -> np.ndarray:
    # normal equations with a faint ridge: a defect's gap in the inliers cannot make the
    # series ring (the ridge is 1e-6 of the data's weight per coefficient).  The sums
    # are einsum's own loops: a (360 x 31) product handed to a threaded BLAS stalls for
    # milliseconds on a busy machine, where the sums take a fraction of one
    A = np.einsum("ki,kj->ij", D, D)
    A.reshape(-1)[:: len(A) + 1] += 1e-6 * len(D)  # the diagonal (A is contiguous: a view)
    return np.linalg.solve(A, np.einsum("ki,k->i", D, res))


def _max_gap_deg(theta: np.ndarray) -> float:
    a = np.sort(theta)
    return float(np.degrees(np.diff(np.concatenate([a, [a[0] + 2 * np.pi]])).max()))


@dataclass(frozen=True)
class _WholeCircle:
    fit: CircleFit
    keep: np.ndarray  # over the valid points
    res: np.ndarray
    coef: np.ndarray  # the filtered profile's Fourier coefficients (inliers)
    K: int


def _running_median(res: np.ndarray, window: int) -> np.ndarray:
    return median_filter(res, size=window, mode="wrap")


def _robust_rounds(Pv, c, r, s0, band, window, floor, max_radius):
    """Inliers re-chosen against the running-median form and the circle refitted on
    them, until the inliers stop changing: (keep, c, r, res, form, dev), keep None when
    too few points are left."""
    keep = np.abs(np.hypot(Pv[:, 0] - c[0], Pv[:, 1] - c[1]) - r) <= max(DEFECT_K * s0, band)
    changed = True
    for _ in range(ROBUST_ROUNDS):
        if keep.sum() < 12:
            return (None,) * 6
        c, r = refine_circle(Pv[keep], c, r)
        if not (np.isfinite(r) and r <= max_radius):
            return (None,) * 6
        res = np.hypot(Pv[:, 0] - c[0], Pv[:, 1] - c[1]) - r
        form = _running_median(res, window)
        dev = res - form
        thr = max(DEFECT_K * _robust_sigma(dev[keep]), floor)
        # off: off the local form, or outside the band the form may fill at all (a
        # defect wider than the window moves the running median with it)
        new = (np.abs(dev) <= thr) & (np.abs(res - median(res[keep])) <= band)
        changed = not np.array_equal(new, keep)
        if not changed or new.sum() < 12:
            break
        keep = new
    if changed and keep.sum() >= 12:  # the last round changed the inliers: refit on them
        c, r = refine_circle(Pv[keep], c, r)
        res = np.hypot(Pv[:, 0] - c[0], Pv[:, 1] - c[1]) - r
        form = _running_median(res, window)
        dev = res - form
    return keep, c, r, res, form, dev


def _whole_circle(Pv: np.ndarray, ctol: float, floor: float, max_radius: float) -> _WholeCircle | None:
    """The robust whole-contour circle (module docstring), or None when the contour is
    not one circle with local defects.

    The form a point is judged against is the running median of the residuals over
    ``1 / (2 FORM_UPR)`` of the contour (robust: a defect narrower than half the window
    cannot move it, and it cannot ring across a gap as a series would); the reported
    filtered profile is the Fourier series to ``FORM_UPR`` fitted on the inliers."""
    n = len(Pv)
    # fast path (most holes): when the geometric circle through all the points leaves
    # none of them farther than the defect floor, there is no defect to look for
    try:
        c, r = refine_circle(Pv, *fit_circle_algebraic(Pv))
    except FitError:
        return None
    if not (np.isfinite(r) and r <= max_radius):
        return None
    res = np.hypot(Pv[:, 0] - c[0], Pv[:, 1] - c[1]) - r
    clean = bool(np.abs(res).max() <= floor)
    if not clean:
        try:
            c, r, s0 = lmeds_circle(Pv)
        except FitError:
            return None
        if not (np.isfinite(r) and r <= max_radius):
            return None
    # generous first inliers: the part may be out of round by up to FORM_REL
    band = max(ctol, 0.5 * FORM_REL * r)
    window = max(5, int(n / (2 * FORM_UPR)) | 1)
    if clean:
        # every point within the floor: the form and the noise both are (the tests
        # below pass by construction)
        keep = np.ones(n, bool)
        form = np.full(n, median(res))
        dev = res - form
    else:
        keep, c, r, res, form, dev = _robust_rounds(Pv, c, r, s0, band, window, floor, max_radius)
        if keep is None:
            return None
    theta = np.arctan2(Pv[:, 1] - c[1], Pv[:, 0] - c[0])
    if clean:
        # every point kept and the form one value: no defects, a form of 0 peak to
        # valley (the share and form tests pass; theta and dev are their own inliers)
        if _max_gap_deg(theta) >= MAX_GAP_DEG or np.sqrt(np.mean(dev**2)) > ctol:
            return None
    else:
        if (~keep).mean() > MAX_DEFECT_SHARE:
            return None
        if _max_gap_deg(theta[keep]) >= MAX_GAP_DEG:
            return None
        if np.ptp(form[keep]) > max(2.0 * ctol, FORM_REL * r):
            return None
        if np.sqrt(np.mean(dev[keep] ** 2)) > ctol:
            return None
    try:
        f = fit_circle(Pv, init=(c, r), keep=keep, max_rounds=0)  # with its covariance
    except FitError:
        return None
    res = f.residuals(Pv)
    K = int(min(FORM_UPR, keep.sum() // FORM_POINTS_PER_UPR))
    sub = (np.arange(n) if clean else np.flatnonzero(keep))[:: max(1, int(keep.sum()) // FORM_SAMPLE)]
    coef = _form_coef(_form_basis(theta[sub], K), res[sub])
    return _WholeCircle(f, keep, res, coef, K)


def _filtered_roundness(coef: np.ndarray, K: int) -> float:
    """Peak-to-valley of the filtered profile (its harmonics 2..K: the mean and the
    first harmonic are the least-squares circle's own radius and centre)."""
    if K < 2:
        return 0.0
    n = 720  # samples round the turn (the profile's extremes to 1e-4 of its amplitude)
    spec = np.zeros(n // 2 + 1, complex)
    spec[2 : K + 1] = (coef[2 : K + 1] - 1j * coef[K + 2 : 2 * K + 1]) * (n / 2)
    return float(np.ptp(np.fft.irfft(spec, n)))


def _circle_feature(Pv, Pv_px, wc: _WholeCircle, vidx, hole: bool, kind: str) -> CircleFeature:
    keep = wc.keep
    f = wc.fit
    mm = Pv_px is not None
    if mm:
        fp = fit_circle(Pv_px, keep=keep, max_rounds=0)
        res_px = fp.residuals(Pv_px)
        dpx = Pv_px - fp.center
        sub = np.flatnonzero(keep)[:: max(1, int(keep.sum()) // FORM_SAMPLE)]
        coef_px = _form_coef(_form_basis(np.arctan2(dpx[sub, 1], dpx[sub, 0]), wc.K), res_px[sub])
        rf_px = _filtered_roundness(coef_px, wc.K)
    else:
        fp, res_px = f, wc.res
    rf = _filtered_roundness(wc.coef, wc.K)
    runs = defect_runs(~keep, closed=True)
    defects = describe_defects(runs, Pv, wc.res, hole=hole, center_px=fp.center,
                               xy_px=Pv_px if mm else None, res_px=res_px if mm else None, index_map=vidx)
    return CircleFeature(
        kind=kind,
        center_px=(float(fp.center[0]), float(fp.center[1])),
        center_px_se=(float(fp.center_se[0]), float(fp.center_se[1])),
        diameter_px=2.0 * fp.radius,
        diameter_px_se=2.0 * fp.radius_se,
        roundness_px=float(fp.roundness),
        roundness_filtered_px=rf_px if mm else rf,
        rms_px=float(fp.rms),
        n_points=int(f.n_points),
        n_outliers=int((~keep).sum()),
        defects=defects,
        fit=f,
        center_mm=(float(f.center[0]), float(f.center[1])) if mm else None,
        center_mm_se=(float(f.center_se[0]), float(f.center_se[1])) if mm else None,
        diameter_mm=2.0 * f.radius if mm else None,
        diameter_mm_se=2.0 * f.radius_se if mm else None,
        roundness_mm=float(f.roundness) if mm else None,
        roundness_filtered_mm=rf if mm else None,
    )


def _rr_init(f: RoundedRectFit) -> np.ndarray:
    return np.array([f.center[0], f.center[1], f.angle, f.length / 2, f.width / 2, f.corner_radius])


def _robust_box(S: np.ndarray, floor: float, slot: bool, init: np.ndarray | None):
    """Robust rounds of a slot or rectangle fit on the points ``S`` (inliers re-chosen
    by ``DEFECT_K`` robust sigmas): (fit, keep, res, thr) or None."""
    keep = np.ones(len(S), bool)
    try:
        f = fit_rounded_rect(S, slot=slot, init=init)
    except FitError:
        return None
    res = f.residuals(S)
    if np.mean(np.abs(res - median(res)) > max(3.0 * floor, DEFECT_K * _robust_sigma(res))) > 2 * MAX_DEFECT_SHARE:
        return None  # far from this model all round (a slot's model on a rectangle): no refits
    thr = max(DEFECT_K * _robust_sigma(res), floor)
    for _ in range(ROBUST_ROUNDS):
        thr = max(DEFECT_K * _robust_sigma(res[keep]), floor)
        new = np.abs(res - median(res[keep])) <= thr
        if np.array_equal(new, keep) or new.sum() < 12:
            break
        keep = new
        try:
            f = fit_rounded_rect(S, slot=slot, keep=keep, init=_rr_init(f))
        except FitError:
            return None
        res = f.residuals(S)
    return f, keep, res, thr


def _box_ok(P: np.ndarray, f: RoundedRectFit, keep: np.ndarray, res: np.ndarray, tol: float, slot: bool) -> bool:
    """The acceptance tests of a whole slot or rectangle (see :func:`_whole_box`)."""
    n = len(P)
    if (~keep).mean() > MAX_DEFECT_SHARE:
        return False
    if np.sqrt(np.mean(res[keep] ** 2)) > tol:
        return False
    if f.length < (1.0 + MIN_ELONGATION) * f.width and f.corner_radius >= 0.9 * f.width / 2:
        return False  # a round contour (the circle test turned it down): not a slot
    # the inliers go all the way round: no run of off points longer than a corner
    runs = defect_runs(~keep, closed=True, merge_gap=0)
    if runs and max(len(r) for r in runs) > (MAX_GAP_DEG / 360.0) * n:
        return False
    if not slot:
        uv = f.local(P)
        for run in defect_runs(~keep, closed=True):
            k = run[int(np.argmax(np.abs(res[run])))]
            to_corner = np.hypot(abs(uv[k, 0]) - f.length / 2, abs(uv[k, 1]) - f.width / 2)
            if to_corner <= CORNER_DEFECT_RATIO * abs(res[k]) + f.corner_radius:
                return False
    return True


def _whole_box(Pv: np.ndarray, tol: float, floor: float, slot: bool):
    """A robust slot (or rounded rectangle) over the whole contour: (fit, keep, res) or
    None when the contour is not one with local defects.

    The robust rounds run on an evenly strided subset of at most ``BOX_SAMPLE`` points
    and the shape is judged there; an accepted one is refitted on all its inliers and
    judged again.  Rectangles start from two corner radii (``RECT_INIT_RC`` of the half
    width: the least-squares problem has a local minimum for each corner regime) and
    keep the better.  A defect at a corner is a corner of another radius (a plate with
    two rounded and two sharp corners), not a defect: such a contour is no single box."""
    import cv2

    P32 = Pv.astype(np.float32)
    hull = cv2.contourArea(cv2.convexHull(P32))
    if hull <= 0 or abs(cv2.contourArea(P32)) < MIN_BOX_SOLIDITY * hull:
        return None  # a slot or a rectangle is convex (a defect changes that by little)
    (cx, cy), (w, h), ang = cv2.minAreaRect(P32)
    if w < h:
        w, h, ang = h, w, ang + 90.0
    n = len(Pv)
    S = Pv[:: max(1, int(np.ceil(n / BOX_SAMPLE)))]
    best = None
    for t in ((1.0,) if slot else RECT_INIT_RC):
        out = _robust_box(S, floor, slot, np.array([cx, cy, np.radians(ang), w / 2, h / 2, t * h / 2]))
        if out is None:
            continue
        f, keep, res, _ = out
        score = ((~keep).sum(), float(np.sqrt(np.mean(res[keep] ** 2))))
        if best is None or score < best[0]:
            best = (score, out)
    if best is None:
        return None
    f, keep, res, thr = best[1]
    if not _box_ok(S, f, keep, res, tol, slot):
        return None
    res = f.residuals(Pv)
    keep = np.abs(res - median(res)) <= thr
    if keep.sum() < 12:
        return None
    try:
        f = fit_rounded_rect(Pv, slot=slot, keep=keep, init=_rr_init(f))
    except FitError:
        return None
    res = f.residuals(Pv)
    if not _box_ok(Pv, f, keep, res, tol, slot):
        return None
    return f, keep, res


def _contiguous(idx: np.ndarray, n: int) -> np.ndarray:
    """Indices of a closed contour's piece in traversal order (rotated past its largest
    gap when it wraps round index 0)."""
    if len(idx) < 2:
        return idx
    gaps = np.diff(np.concatenate([idx, [idx[0] + n]]))
    k = int(np.argmax(gaps))
    return np.roll(idx, -(k + 1))


def _box_segments(P, Ppx, vidx, f: RoundedRectFit, keep: np.ndarray, min_points: int) -> list[Segment]:
    """The sides (lines) and corners (arcs) of an accepted slot or rectangle, each fitted
    on its own inliers away from the tangent points."""
    Pv = P[vidx]
    uv = f.local(Pv)
    A, B, rc = f.length / 2, f.width / 2, f.corner_radius
    m = SIDE_MARGIN * max(rc, 1e-12) + 1e-12
    au, av = np.abs(uv[:, 0]), np.abs(uv[:, 1])
    su, sv = uv[:, 0] >= 0, uv[:, 1] >= 0
    groups: list[tuple[str, np.ndarray]] = []
    for sgn in (True, False):
        groups.append(("line", keep & (au <= A - rc - m) & (sv == sgn)))
    if not f.is_slot:
        for sgn in (True, False):
            groups.append(("line", keep & (av <= B - rc - m) & (su == sgn)))
    if rc > 0:
        corner = keep & (au >= A - rc + m) & (av >= B - rc + m) if not f.is_slot else keep & (au >= A - rc + m)
        for a in (True, False):
            for b in ((True, False) if not f.is_slot else (None,)):
                g = corner & (su == a) if b is None else corner & (su == a) & (sv == b)
                groups.append(("arc", g))
    n = len(P)
    segs = []
    for kind, g in groups:
        if g.sum() < max(min_points, 5 if kind == "line" else 8):
            continue
        idx = _contiguous(vidx[g], n)
        try:
            if kind == "line":
                lf = fit_line(P[idx])
                lp = fit_line(Ppx[idx]) if Ppx is not None else None
                segs.append(Segment("line", idx, lf, fit_px=lp))
            else:
                cf = fit_circle(P[idx])
                cp = fit_circle(Ppx[idx]) if Ppx is not None else None
                a = cf.angles_deg(P[[idx[0], idx[-1]]])
                segs.append(Segment("arc", idx, cf, float(a[0]), float(a[1]), fit_px=cp))
        except FitError:
            continue
    segs.sort(key=lambda s_: int(s_.idx[0]))
    return segs


def _box_feature(Pv, Pv_px, vidx, f: RoundedRectFit, keep, res, hole: bool, kind: str):
    mm = Pv_px is not None
    if mm:
        fp = fit_rounded_rect(Pv_px, slot=f.is_slot, keep=keep)
        res_px = fp.residuals(Pv_px)
    else:
        fp, res_px = f, res
    kp = res_px[keep]  # the px fit's residuals (= fp.residuals(Pv) in pixel mode)
    runs = defect_runs(~keep, closed=True)
    defects = describe_defects(runs, Pv, res, hole=hole, center_px=fp.center,
                               xy_px=Pv_px if mm else None, res_px=res_px if mm else None, index_map=vidx)
    cls = SlotFeature if f.is_slot else RectFeature
    return cls(
        kind=kind,
        center_px=(float(fp.center[0]), float(fp.center[1])),
        center_px_se=(float(fp.center_se[0]), float(fp.center_se[1])),
        length_px=fp.length, length_px_se=fp.length_se,
        width_px=fp.width, width_px_se=fp.width_se,
        axis_angle_deg=float(np.degrees(fp.angle)), axis_angle_se_deg=float(np.degrees(fp.angle_se)),
        corner_radius_px=fp.corner_radius,
        form_px=float(np.ptp(kp)), rms_px=float(np.sqrt(np.mean(kp**2))),
        n_points=int(keep.sum()), n_outliers=int((~keep).sum()), defects=defects, fit=f,
        center_mm=(float(f.center[0]), float(f.center[1])) if mm else None,
        center_mm_se=(float(f.center_se[0]), float(f.center_se[1])) if mm else None,
        length_mm=f.length if mm else None, length_mm_se=f.length_se if mm else None,
        width_mm=f.width if mm else None, width_mm_se=f.width_se if mm else None,
        corner_radius_mm=f.corner_radius if mm else None,
        form_mm=float(np.ptp(res[keep])) if mm else None,
    )


def _pt(v):
    return (float(v[0]), float(v[1]))


def _line_feature(seg: Segment, mm: bool) -> LineFeature:
    lf = seg.fit
    lp = seg.fit_px if (mm and seg.fit_px is not None) else lf
    return LineFeature(
        p1_px=_pt(lp.p1), p2_px=_pt(lp.p2),
        angle_deg=float(np.degrees(np.arctan2(lp.direction[1], lp.direction[0]))),
        angle_se_deg=float(np.degrees(lp.angle_se)), offset_se_px=float(lp.offset_se),
        straightness_px=float(lp.straightness), length_px=float(lp.length),
        n_points=int(lf.n_points), n_outliers=int(len(seg.idx) - lf.n_points), fit=lf,
        p1_mm=_pt(lf.p1) if mm else None, p2_mm=_pt(lf.p2) if mm else None,
        offset_se_mm=float(lf.offset_se) if mm else None,
        straightness_mm=float(lf.straightness) if mm else None, length_mm=float(lf.length) if mm else None,
    )


def _arc_feature(seg: Segment, mm: bool) -> ArcFeature:
    cf = seg.fit
    cp = seg.fit_px if (mm and seg.fit_px is not None) else cf
    return ArcFeature(
        center_px=_pt(cp.center), center_px_se=_pt(cp.center_se),
        diameter_px=2 * cp.radius, diameter_px_se=2 * cp.radius_se, roundness_px=float(cp.roundness),
        start_angle_deg=float(seg.start_angle), end_angle_deg=float(seg.end_angle),
        n_points=int(cf.n_points), n_outliers=int(len(seg.idx) - cf.n_points), fit=cf,
        center_mm=_pt(cf.center) if mm else None, center_mm_se=_pt(cf.center_se) if mm else None,
        diameter_mm=2 * cf.radius if mm else None, diameter_mm_se=2 * cf.radius_se if mm else None,
        roundness_mm=float(cf.roundness) if mm else None,
    )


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
    points_px: np.ndarray | None = None,
    hole: bool | None = None,
    shapes: bool = True,
) -> ContourFeatures:
    """The features of one contour: a whole circle, slot or rectangle with its edge
    defects, else lines and arcs (module docstring).

    Parameters
    ----------
    points : (N, 2) ordered contour points (measurement units: mm, or px).
    tol : allowed deviation of points from their line/arc (98th percentile); a slot's or
        rectangle's inliers' RMS; half of it is the least depth of a defect.
    min_points : shorter pieces are dropped (corners, noise).
    trim : points left out at each end of a line when refitting it.
    closed : the contour wraps around.
    valid : (N,) mask; invalid points (at the image border, failed edge fits) cut the
        contour and never join a feature.
    max_radius : arcs of larger radius are not accepted (default: 50 x the contour's
        extent); such pieces are split until lines fit.
    circle_tol : tolerance of the whole-contour circle (RMS of the inliers about the
        filtered form; default ``tol``).
    points_px : (N, 2) the same points in image px when ``points`` are in mm: the
        records then carry both (pixel mode: leave it None).
    hole : the material is outside the contour (a hole), for the defects' sense;
        None: from the orientation (OpenCV's: a hole's contour has positive area in
        image axes).
    shapes : try slots and rectangles as whole shapes (circles are always tried).
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    Ppx = None if points_px is None else np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    valid = _usable(P, Ppx, valid)
    if valid.sum() < min_points:
        return ContourFeatures(None, [])
    if max_radius is None:
        max_radius = 50.0 * max(float(np.ptp(P[valid], axis=0).max()), 1e-9)
    ctol = tol if circle_tol is None else circle_tol
    nv = int(valid.sum())
    if closed and nv >= max(min_points, 12) and nv >= 0.8 * len(P):
        # whole shapes: a few failed edge fits (a glint, a speck of dust on the wall), a
        # burr, a nick must not turn a hole into arcs
        whole = _whole_shape(P, Ppx, valid, tol, ctol, max_radius, min_points, hole, shapes)
        if whole is not None:
            return whole
    pieces = _split_pieces(P, valid, closed, tol, max_radius, min_points)
    pieces = _merge_pieces(pieces, P, tol, max_radius, wrap=closed and bool(valid.all()))
    return ContourFeatures(None, _fitted_segments(pieces, P, Ppx, trim, min_points))


def _usable(P: np.ndarray, Ppx: np.ndarray | None, valid: np.ndarray | None) -> np.ndarray:
    """The points that may join a feature: given valid, finite in both units."""
    ok = np.isfinite(P).all(axis=1)
    if valid is not None:
        ok = np.asarray(valid, bool) & ok
    if Ppx is not None:
        ok &= np.isfinite(Ppx).all(axis=1)
    return ok


def _whole_shape(P, Ppx, valid, tol, ctol, max_radius, min_points, hole, shapes) -> ContourFeatures | None:
    """The contour as one circle, else (``shapes``) one slot or rounded rectangle, each
    with its defects; None when it is none of them."""
    vidx = np.flatnonzero(valid)
    Pv = P[vidx]
    Pv_px = None if Ppx is None else Ppx[vidx]
    if hole is None:
        hole = _shoelace(Pv_px if Pv_px is not None else Pv) > 0
    kind = "hole" if hole else "outer"
    floor = DEFECT_FLOOR_TOL * tol
    wc = _whole_circle(Pv, ctol, floor, max_radius)
    if wc is not None:
        feat = _circle_feature(Pv, Pv_px, wc, vidx, bool(hole), kind)
        return ContourFeatures(feat.fit, [], feat, feat.defects)
    if not shapes:
        return None
    for slot in (True, False):
        wb = _whole_box(Pv, tol, floor, slot)
        if wb is None:
            continue
        f, keep, res = wb
        try:
            feat = _box_feature(Pv, Pv_px, vidx, f, keep, res, bool(hole), kind)
        except FitError:
            continue
        return ContourFeatures(None, _box_segments(P, Ppx, vidx, f, keep, min_points), feat, feat.defects)
    return None


Piece = tuple  # (kind 'line' | 'arc' | 'short', indices into the contour, fit or None)


def _split_pieces(P, valid, closed, tol, max_radius, min_points) -> list[Piece]:
    """Every chain of valid points split recursively (at its Douglas–Peucker point)
    until each piece is a line, an arc, or shorter than ``min_points``."""
    n = len(P)
    pieces: list[Piece] = []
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
        while stack:
            idx = stack.pop(0)
            if len(idx) < min_points:
                pieces.append(("short", idx, None))
                continue
            kind, fit = _classify(P[idx], tol, max_radius)
            if kind is not None:
                pieces.append((kind, idx, fit))
                continue
            k = _split_point(P[idx])
            stack[0:0] = [idx[: k + 1], idx[k:]]
    return pieces


def _merge_pieces(pieces: list[Piece], P, tol, max_radius, *, wrap: bool) -> list[Piece]:
    """Neighbours that one model still fits merged (repeated until stable; ``wrap``: the
    last piece neighbours the first).  A pair that did not merge is not tried again (the
    same points give the same answer: without this memory every merge re-tried every
    failed pair, quadratic in the pieces)."""
    changed = True
    failed: set[tuple] = set()
    while changed and len(pieces) > 1:
        changed = False
        m = len(pieces)
        for i in range(m if wrap else m - 1):
            j = (i + 1) % m
            ki, kj = pieces[i][0], pieces[j][0]
            if ki == "short" or kj == "short" or ki != kj:
                continue
            a_, b_ = pieces[i][1], pieces[j][1]
            key = (ki, int(a_[0]), int(a_[-1]), len(a_), int(b_[0]), int(b_[-1]), len(b_))
            if key in failed:
                continue
            idx = np.concatenate([a_, b_[1:]])
            f = _try_line(P[idx], tol) if ki == "line" else _try_arc(P[idx], tol, max_radius)
            if f is None:
                failed.add(key)
                continue
            merged = (ki, idx, f)
            if j == 0:
                pieces = [merged] + pieces[1:i]
            else:
                pieces = pieces[:i] + [merged] + pieces[j + 1 :]
            changed = True
            break
    return pieces


def _fitted_segments(pieces: list[Piece], P, Ppx, trim: int, min_points: int) -> list[Segment]:
    """The final fits of the pieces (corners and short pieces dropped), each on its
    points less ``trim`` at each end, in the measurement units and in px."""
    segments: list[Segment] = []
    for kind, idx, _ in pieces:
        if kind == "short":
            continue
        core = idx[trim:-trim] if len(idx) > 2 * trim + min_points else idx
        seg = _line_segment(P, Ppx, idx, core) if kind == "line" else _arc_segment(P, Ppx, idx, core, min_points)
        if seg is not None:
            segments.append(seg)
    return segments


def _line_through_ends(P: np.ndarray, idx: np.ndarray, core: np.ndarray) -> LineFit:
    """The line fitted on ``core``, its ends the projections of the piece's end points."""
    lf = fit_line(P[core])
    t = (P[[idx[0], idx[-1]]] - lf.point) @ lf.direction
    return LineFit(**{**lf.__dict__, "p1": lf.point + t[0] * lf.direction, "p2": lf.point + t[1] * lf.direction})


def _line_segment(P, Ppx, idx, core) -> Segment | None:
    try:
        lf = _line_through_ends(P, idx, core)
    except FitError:
        return None
    lp = None
    if Ppx is not None:
        try:
            lp = _line_through_ends(Ppx, idx, core)
        except FitError:
            lp = None
    return Segment("line", idx, lf, fit_px=lp)


def _arc_segment(P, Ppx, idx, core, min_points) -> Segment | None:
    if len(idx) < max(min_points, 12):
        return None  # a blurred (concave) corner, not a drawn arc
    try:
        cf = fit_circle(P[core])
    except FitError:
        return None
    a = cf.angles_deg(P[[idx[0], idx[-1]]])
    cp = None
    if Ppx is not None:
        try:
            cp = fit_circle(Ppx[core])
        except FitError:
            cp = None
    return Segment("arc", idx, cf, float(a[0]), float(a[1]), fit_px=cp)
