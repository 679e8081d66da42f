"""Measuring the parts in one image: ``measure_part``, a pipeline of named stages.

Each stage is a function over frozen records and is timed in ``timings_ms``:

1. ``prepare`` (:func:`core.regions.grey_levels`): the grey image with the part dark
   (a front-lit, bright-on-dark image is inverted), the part and background levels and
   the threshold ``Tc`` half-way between them ([Geng2016] sec. 4.1).
2. ``contours`` (:func:`core.regions.find_parts`): the threshold contours of every
   part in the image (largest first), dust and stains left out.
3. ``edge_points`` (:func:`edge_points`): every contour point with its tangent, its
   normal into the material and its curvature; points at the image border are no edge.
4. ``upper_edge`` (:func:`upper_edges`): the geometry decides, per point, whether the
   boundary seen is the part's upper edge (z = T, the wall hidden) or its lower edge
   (z = 0, the wall seen on the side facing the camera); the blurred single- or
   double-step model of ``core.upper_edge`` is fitted across the edge with the wall's
   grey free (darker, equal or brighter than the top face); the blur's curvature bias
   is removed; the thickness is checked against the crescents where the walls show.
5. ``thickness`` (:func:`plane_points`): every point to the plane at its own height
   (``core.thickness.to_plane``: the lower edge at z = 0, the upper edge at z = T), so
   one cylinder passes through both; pixel mode (no camera) keeps pixels.
6. ``features`` (:func:`part_features`): each contour split into lines and arcs,
   closed circles recognised (``core.features``), fitted on the plane points.
7. ``dimensions`` (:func:`part_dimensions`): per part, the automatic set of
   ``core.dimensions`` or, with a part program, alignment, matching, checks and the
   verdict (``core.parts.evaluate_part``).

Front light (``bright_on_dark``).  The table behind a front-lit part plays the
backlight's part: a wall that faces the camera hides the table, so the boundary seen
there is still the lower edge and the same geometry and edge model apply (the wall's
grey is fitted, anything from as dark as the table to as bright as the top).  What does
not carry over is the crescent's contrast as a thickness gauge: a front light lights the
walls by its angle, not by the part's thickness, so the thickness check is not run and
the result says so.

Units: mm on the calibration's measurement plane (its plane frame) with a camera and
plane, else px.  Everything on the edge points is vectorised.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import Callable

import numpy as np
import scipy.spatial  # noqa: F401  (imported once here, not inside a timed stage)

from .camera import CameraModel, PlanePose, project_plane_points
from .dimensions import Dimension, UncertaintyModel, auto_dimensions
from .features import CircleFeature, ContourFeatures, RectFeature, SlotFeature, segment_contour
from .form_checks import slot_rim
from .fitting import FitError, fit_circle, median, row_norms  # median: np.median's value by one partition
from .records import resolve_thickness
from .regions import ContourSet, GreyLevels, NoRegionError, PartRegion, RegionError, find_parts, grey_image, grey_levels
from .thickness import to_plane, to_plane_fast, to_plane_near
from .upper_edge import (
    METHODS,
    ProfileFit,
    WALL_CONTRAST_MIN,
    WALL_SEEN_PX,
    contour_frame,
    crescent_scale,
    curvature_correction,
    fit_edge_profiles,
    predict_wall_offset,
    wall_offsets_from_contour,
)

__all__ = [
    "MeasureOptions",
    "MeasurementResult",
    "MeasurementError",
    "NoPartError",
    "Geometry",
    "EdgePoints",
    "UpperEdges",
    "PlanePoints",
    "MeasuredContour",
    "PartFeatures",
    "PartResult",
    "measure_part",
    "measure_part_with",
    "edge_points",
    "upper_edges",
    "plane_points",
    "part_features",
    "part_dimensions",
]

POLARITY_OPTIONS = ("auto", "dark_on_bright", "bright_on_dark")

BORDER_MARGIN_PX = 2.0
"""A contour point this close to the image border is where a dark region meets the
frame, not an edge (the edge profile needs samples on both sides)."""

HIDDEN_KEEP_PX = 1.0
"""Points predicted hidden by more than this keep the prediction in the exact second
pass (their wall cannot become visible by a first-pass error of a fraction of a px)."""

REFIT_DELTA_PX = 0.02
"""A point whose crescent width changes by more than this in the exact pass is refitted
(0.02 px moves its edge by < 0.01 px)."""

CRESCENT_WINDOW = (1.5, 6, 40)
"""Neighbours searched for the exact crescent widths: 1.5 × the widest crescent + 6
contour points, at most 40 (a 10 mm crescent at 0.3 mm/px needs ~33)."""

THICKNESS_PLAUSIBLE_SHARE = 0.1
"""A thickness above 10 % of the camera height is a typing error, not a sheet."""

MIN_FIT_POINTS = 8
"""Fewer valid edge points than this on a contour leave nothing to fit."""

CIRCLE_TOL_FACTOR = 2.0
"""A whole contour is one circle if its points stay within 2 × the segment tolerance
(a circle fits with one model what lines and arcs fit piecewise)."""

CHECK = {"min_width_sigmas": 1.5, "min_points": 30, "max_points": 90, "tol_mm": 0.5, "tol_share": 0.2}
"""Thickness check: crescents wider than 1.5 σ (narrower ones carry no width), at least
30 of them (the widest 90 used); consistent within max(0.5 mm, 20 % of T) (the width of a
crescent of a few px is read to about ±10 %)."""

KINK_DELTA_PX = 0.5
"""Where the boundary switches between the lower and the upper edge while the crescent is
still this wide (a small hole far from the nadir on a thick part: the two edge circles
cross at an angle), the image shows a corner that no straight-edge profile fits ..."""

KINK_HALF_WIDTH = 3
"""... and the points within 3 contour points (~3 px, 3.5 blur σ) of it are left out."""

WHOLE_ARC_SHARE = 0.95
"""A hole contour whose arcs hold at least 95 % of its valid points and fit one circle
(within the circle tolerance) is that circle with angular gaps: on a thick part, near the
two points where a small hole's edge circles cross, neither edge is seen (the wall hides
both), a gap that is geometry, not a defect."""

CORNER_GAP_BASE_MM = 1.0
"""Zone a sharp corner disturbs (the blur and the contour smoothing), widened by the
wall's apparent width (its 99th percentile)."""

MAX_PARTS = 64
"""Parts measured per image (largest first): bounds the time of an image full of
pieces; the rest are counted and named in a warning."""


class MeasurementError(RegionError):
    """The image cannot be measured (bad input); the message says why."""


class NoPartError(MeasurementError, NoRegionError):
    """No part found in the image."""


# -- options and records -------------------------------------------------------------------
@dataclass(frozen=True)
class MeasureOptions:
    """Options of :func:`measure_part` (all optional).

    method: 'per_point' (the geometric upper edge of ``core.upper_edge``; the paper's
        distance-mean method is a baseline in ``benchmarks/reference``).
    polarity: 'auto' (from the image's frame), 'dark_on_bright' (backlight) or
        'bright_on_dark' (front light, dark table): set per station.
    level: threshold Tc in grey values of the image (default: half-way between the
        background and the part).
    thickness_correction: False projects the upper edges to the measurement plane
        ([Geng2016] Table 2 'before compensation'); for comparison only.
    curvature_correction: undo the blur's σ²κ/2 pull on curved edges.
    segment_tol_px: allowed deviation of contour points from their line/arc, in px
        (converted to mm with the local scale).
    min_part_area_px, min_hole_area_px: smaller dark regions / holes are ignored.
    max_contour_points: contours in the result are thinned to this many points.
    exact_wall: second edge pass with the crescent widths from the first pass's contour.
    check_thickness: compare T with the widths of the wall crescents seen.
    dense_contour_points: longer contours use every second boundary pixel.
    uncertainty: an UncertaintyModel (calibration and thickness contributions), or
    calibration_record: the stored calibration record, from which it is derived.
    """

    method: str = "per_point"
    polarity: str = "auto"
    level: float | None = None
    thickness_correction: bool = True
    curvature_correction: bool = True
    segment_tol_px: float = 0.4
    min_part_area_px: float = 400.0
    min_hole_area_px: float = 30.0
    max_contour_points: int = 2000
    exact_wall: bool = True
    check_thickness: bool = True
    dense_contour_points: int = 3000
    uncertainty: UncertaintyModel | None = None
    calibration_record: dict | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise MeasurementError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.polarity not in POLARITY_OPTIONS:
            raise MeasurementError(f"polarity must be one of {POLARITY_OPTIONS}, got {self.polarity!r}")

    @classmethod
    def coerce(cls, options) -> "MeasureOptions":
        if options is None:
            return cls()
        if isinstance(options, cls):
            return options
        if isinstance(options, dict):
            known = {k: v for k, v in options.items() if k in cls.__dataclass_fields__}
            unknown = set(options) - set(known)
            if unknown:
                raise MeasurementError(f"unknown measurement option(s): {', '.join(sorted(unknown))}")
            return cls(**known)
        raise MeasurementError("options must be a MeasureOptions or a dict")


@dataclass(frozen=True)
class Geometry:
    """The camera, the plane and the heights used: ``T`` the part thickness for the
    geometry (0 in pixel mode or when unknown), ``T_proj`` the height the upper edges
    are projected from (0 with the thickness correction off)."""

    camera: CameraModel | None
    plane: PlanePose | None
    T: float
    T_proj: float

    @property
    def mm_mode(self) -> bool:
        return self.camera is not None


@dataclass(frozen=True)
class EdgePoints:
    """All contour points of all parts, concatenated: ``q`` (N, 2) px, unit tangent
    ``t`` and normal ``m`` (into the material), signed curvature ``kappa`` (1/px),
    ``label`` the contour index, ``border`` near the image border, ``xy0`` their plane
    positions at height 0 (None in pixel mode)."""

    q: np.ndarray
    t: np.ndarray
    m: np.ndarray
    kappa: np.ndarray
    label: np.ndarray
    border: np.ndarray
    xy0: np.ndarray | None

    def span(self, i: int) -> slice:
        """The points of contour ``i`` (contours are concatenated in order): a slice,
        so that a loop over contours costs O(N) in all, not O(N) per contour."""
        a, b = np.searchsorted(self.label, [i, i + 1])
        return slice(int(a), int(b))


@dataclass(frozen=True)
class UpperEdges:
    """Per point: ``upper_px`` the upper edge, ``lower_px`` the lower edge (NaN where
    hidden), ``visible`` the wall seen (the boundary is the lower edge), ``delta`` the
    crescent width (px, < 0 hidden), ``sigma`` the blur, ``ok`` usable; the pooled
    ``wall_share`` w = (G - D)/(B - D) and its standard error; the ``thickness_check``."""

    upper_px: np.ndarray
    lower_px: np.ndarray
    visible: np.ndarray
    delta: np.ndarray
    sigma: np.ndarray
    ok: np.ndarray
    wall_share: float = float("nan")
    wall_share_se: float = 0.0
    thickness_check: dict | None = None


@dataclass(frozen=True)
class PlanePoints:
    """Per point: ``xy`` on the plane (mm) or px, ``ok`` usable; ``scale`` mm per px
    near the image centre (1 in pixel mode)."""

    xy: np.ndarray
    ok: np.ndarray
    scale: float


@dataclass(frozen=True)
class MeasuredContour:
    id: int
    kind: str  # 'outer' | 'hole'
    upper_px: np.ndarray
    lower_px: np.ndarray  # (N, 2), NaN where the lower edge is hidden
    xy: np.ndarray  # plane points (mm) or px
    valid: np.ndarray
    wall_visible: np.ndarray
    sigma_px: float
    touches_border: bool

    def to_dict(self, thin) -> dict:
        ok = self.valid
        item = {"id": self.id, "kind": self.kind, "upper": thin(self.xy[ok]), "upper_px": thin(self.upper_px[ok]),
                "touches_border": self.touches_border}
        low = ok & self.wall_visible & np.isfinite(self.lower_px).all(axis=1)
        if low.any():
            item["lower_px"] = thin(self.lower_px[low])
        return item


@dataclass(frozen=True)
class PartFeatures:
    """One part's contours and features: ``circles``, ``arcs``, ``lines`` (api-v1
    feature dicts), ``circle_fits`` / ``line_fits`` [(id, fit)] for the dimensions,
    ``outer_xy`` the outer contour's points, ``profile_holes`` [(contour id, centroid,
    area)] of holes that are not round, ``wall_sens`` {circle id: (centre shift,
    radius shift)} per unit error of the wall share."""

    contours: tuple[MeasuredContour, ...]
    circles: tuple[dict, ...]
    arcs: tuple[dict, ...]
    lines: tuple[dict, ...]
    circle_fits: tuple
    line_fits: tuple
    outer_xy: np.ndarray | None
    profile_holes: tuple
    wall_sens: dict
    warnings: tuple[str, ...] = ()
    slots: tuple[dict, ...] = ()
    rects: tuple[dict, ...] = ()
    # {circle id: (centre shift (2,), radius shift)} per mm of thickness error
    height_sens: dict = field(default_factory=dict)
    # {circle id: its inlier rim points (mm)} (the minimax circle fits, core.form);
    # {slot id: its core.form_checks.SlotRim} (its length's and width's uncertainty)
    rims: dict = field(default_factory=dict)
    arc_fits: tuple = ()  # [(arc id, CircleFit)]

    def features_dict(self) -> dict:
        return {"circles": list(self.circles), "arcs": list(self.arcs), "lines": list(self.lines),
                "slots": list(self.slots), "rects": list(self.rects)}


@dataclass(frozen=True)
class PartResult:
    """One part seen in the image, with its own features, dimensions and verdict."""

    id: str
    area_px: float
    bbox_px: tuple[float, float, float, float]
    features: PartFeatures
    dimensions: tuple[Dimension, ...]
    evaluation: object | None = None  # core.parts.PartEvaluation

    @property
    def verdict(self) -> str | None:
        return None if self.evaluation is None else self.evaluation.verdict

    def to_dict(self, thin) -> dict:
        f = self.features
        d = {
            "id": self.id,
            "area_px": round(self.area_px, 1),
            "bbox_px": [round(v, 2) for v in self.bbox_px],
            "features": f.features_dict(),
            "contours": [c.to_dict(thin) for c in f.contours],
            "dimensions": [x.to_dict() for x in self.dimensions],
            "verdict": self.verdict,
        }
        if self.evaluation is not None:
            d.update(_evaluation_dict(self.evaluation))
        return d


def _evaluation_dict(ev) -> dict:
    d = ev.to_dict()
    if isinstance(d.get("alignment"), dict):
        d["alignment"] = {k: v for k, v in d["alignment"].items() if k != "_evaluation"}
    return d


@dataclass(frozen=True)
class MeasurementResult:
    """Everything ``measure_part`` found; :meth:`to_dict` gives the docs/api.md fields (the
    top level describes the primary, largest, part) plus ``polarity``, ``parts_found``
    and ``parts`` (one item per part)."""

    units: str
    thickness_mm: float | None
    thickness_source: str | None
    image_size: tuple[int, int]
    circles: list
    arcs: list
    lines: list
    contours: list
    dimensions: list
    verdict: str | None
    timings_ms: dict
    method: str
    level: float
    warnings: list = field(default_factory=list)
    alignment: dict | None = None
    profile: dict | None = None
    thickness_check: dict | None = None
    max_contour_points: int = 2000
    polarity: str = "dark_on_bright"
    parts: tuple[PartResult, ...] = ()
    evaluation: object | None = None
    ignored_regions: tuple[str, ...] = ()
    slots: list = field(default_factory=list)
    rects: list = field(default_factory=list)

    @property
    def parts_found(self) -> int:
        return len(self.parts)

    def dimension(self, name: str) -> Dimension:
        for d in self.dimensions:
            if d.name == name:
                return d
        raise KeyError(name)

    def _thin(self, a):
        a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        a = a[np.isfinite(a).all(axis=1)]
        if len(a) > self.max_contour_points:
            idx = np.linspace(0, len(a) - 1, self.max_contour_points).round().astype(int)
            a = a[idx]
        return np.round(a, 5).tolist()

    def to_dict(self) -> dict:
        d = {
            "units": self.units,
            "thickness_mm": self.thickness_mm,
            "thickness_source": self.thickness_source,
            "image_size": [int(self.image_size[0]), int(self.image_size[1])],
            "features": {"circles": self.circles, "arcs": self.arcs, "lines": self.lines, "slots": self.slots,
                         "rects": self.rects},
            "contours": [c.to_dict(self._thin) for c in self.contours],
            "dimensions": [x.to_dict() for x in self.dimensions],
            "verdict": self.verdict,
            "timings_ms": {k: round(v, 2) for k, v in self.timings_ms.items()},
            "method": self.method,
            "threshold_level": round(float(self.level), 3),
            "warnings": list(self.warnings),
            "polarity": self.polarity,
            "parts_found": self.parts_found,
            "parts": [p.to_dict(self._thin) for p in self.parts],
        }
        if self.alignment is not None:
            d["alignment"] = {k: v for k, v in self.alignment.items() if k != "_evaluation"}
        if self.profile is not None:
            d["profile"] = self.profile
        if self.evaluation is not None:
            d.update(_evaluation_dict(self.evaluation))
        if self.thickness_check is not None:
            d["thickness_check"] = self.thickness_check
        if self.ignored_regions:
            d["ignored_regions"] = list(self.ignored_regions)
        return d


# -- stages ----------------------------------------------------------------------------------
def edge_points(g: np.ndarray, cs: ContourSet, geo: Geometry, opt: MeasureOptions) -> EdgePoints:
    """Stage 3: the contour frames (``core.upper_edge.contour_frame``) of every contour,
    concatenated; very long contours keep every second boundary pixel (the normals and
    curvature come from the full contour; the fits still average over thousands of
    points, and the edge model's cost halves)."""
    h, w = g.shape
    qs, ts, ms, ks, labs = [], [], [], [], []
    for i, P in enumerate(cs.points):
        t, m, k = contour_frame(P, g)
        sl = slice(None, None, 2) if len(P) > opt.dense_contour_points else slice(None)
        qs.append(P[sl])
        ts.append(t[sl])
        ms.append(m[sl])
        ks.append(k[sl])
        labs.append(np.full(len(P[sl]), i))
    q = np.concatenate(qs)
    b = BORDER_MARGIN_PX
    border = (q[:, 0] < b) | (q[:, 1] < b) | (q[:, 0] > w - 1 - b) | (q[:, 1] > h - 1 - b)
    xy0 = to_plane_fast(geo.camera, geo.plane, q, 0.0) if geo.mm_mode else None
    return EdgePoints(q, np.concatenate(ts), np.concatenate(ms), np.concatenate(ks), np.concatenate(labs), border, xy0)


def _scatter_profiles(n: int, parts) -> ProfileFit:
    """One ProfileFit of ``n`` points from pieces ``(target indices, fit, mask)``: the
    fit's rows are the points ``mask`` of the n (in order; None: all n); those at the
    target indices are placed there.  Scalars (the pooled wall share, its error, the
    wall grey) from the last piece that estimated them (finite wall share)."""
    cols = {f.name: None for f in fields(ProfileFit)}
    scalars = {}
    for idx, pf, mask in parts:
        pos = idx if mask is None else np.searchsorted(np.flatnonzero(mask), idx)
        for f in fields(pf):
            v = getattr(pf, f.name)
            if np.ndim(v) == 0:
                if np.isfinite(pf.wall_share) or f.name not in scalars:
                    scalars[f.name] = v
                continue
            if cols[f.name] is None:
                cols[f.name] = np.zeros(n, dtype=np.asarray(v).dtype)
            if len(idx):
                cols[f.name][idx] = np.asarray(v)[pos]
    cols.update(scalars)
    return ProfileFit(**cols)


def _exact_widths(pts: EdgePoints, s0: np.ndarray, ok: np.ndarray, delta: np.ndarray, visible: np.ndarray,
                  geo: Geometry) -> np.ndarray:
    """The crescent widths from the first pass's plane contour (offsets ``s0``, ``ok``
    usable), ``core.upper_edge.wall_offsets_from_contour``."""
    cam, plane, T = geo.camera, geo.plane, geo.T
    xy1 = to_plane_near(cam, plane, pts.q + (s0 + np.where(visible, delta, 0.0))[:, None] * pts.m, pts.xy0, T)
    xy1[~ok] = np.nan
    grow, pad, cap = CRESCENT_WINDOW
    win = min(int(np.ceil(grow * np.percentile(np.abs(delta), 99.5))) + pad, cap)
    # every contour in one vectorised pass (a per-contour loop cost ~3 ms a contour)
    d2 = wall_offsets_from_contour(cam, plane, pts.q, pts.m, xy1, T, window=win, only=delta > -HIDDEN_KEEP_PX,
                                   label=pts.label)
    return np.where(np.isfinite(d2), d2, delta)


def _kinks(pts: EdgePoints, visible: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Points near a corner of the silhouette where the boundary switches between the
    lower and the upper edge abruptly (KINK_DELTA_PX, KINK_HALF_WIDTH)."""
    out = np.zeros(len(delta), bool)
    k = np.arange(-KINK_HALF_WIDTH, KINK_HALF_WIDTH + 1)
    for i in range(int(pts.label[-1]) + 1 if len(pts.label) else 0):
        sl = pts.span(i)
        v, d = visible[sl], np.abs(delta[sl])
        n = len(v)
        if n < 2 * KINK_HALF_WIDTH + 2:
            continue
        j = np.flatnonzero(v != np.roll(v, -1))  # a switch between j and j + 1
        if not len(j):
            continue
        win = (j[:, None] + 1 + k[None, :]) % n
        sharp = d[win].max(axis=1) > KINK_DELTA_PX
        o = out[sl]
        o[win[sharp].ravel()] = True
        out[sl] = o
    return out


def check_thickness(g, pts: EdgePoints, delta, pf, T: float, levels: GreyLevels) -> dict | None:
    """Is the thickness consistent with the wall crescents in the image?

    On the widest crescents the double-step model is refitted with the widths scaled by
    k and the wall grey free (``core.upper_edge.crescent_scale``); k T estimates the
    thickness seen.  None when no crescent is wide enough to tell; ``consistent`` None
    (with a reason) when the wall is not seen against the top face (|w| <
    WALL_CONTRAST_MIN: a black wall under a backlight), where a crescent's width leaves
    no trace in the image and nothing can be checked.
    """
    sigma = float(np.median(pf.sigma))
    sel = np.flatnonzero(pf.ok & (delta > CHECK["min_width_sigmas"] * sigma))
    if len(sel) < CHECK["min_points"]:
        return None
    w = float(pf.wall_share)
    base = {"used_mm": float(T), "n_points": int(len(sel)), "wall_share": round(w, 3) if np.isfinite(w) else None}
    if not np.isfinite(w) or abs(w) < WALL_CONTRAST_MIN:
        return {**base, "estimated_mm": None, "consistent": None,
                "reason": "the walls are not seen against the top face (as dark as it): their width cannot be read"}
    sel = sel[np.argsort(-delta[sel])[: CHECK["max_points"]]]
    k, _ = crescent_scale(g, pts.q[sel], pts.m[sel], pts.t[sel], delta[sel], sigma, levels.dark, levels.bright, wall_share=w)
    est = k * T
    return {**base, "estimated_mm": round(float(est), 3),
            "consistent": bool(abs(est - T) <= max(CHECK["tol_mm"], CHECK["tol_share"] * T))}


def upper_edges(g: np.ndarray, pts: EdgePoints, geo: Geometry, levels: GreyLevels, opt: MeasureOptions) -> UpperEdges:
    """Stage 4: the geometry classifies every point (``predict_wall_offset``: Δ > 0 the
    wall is seen and the boundary is the lower edge), the edge profiles are fitted with
    the wall's grey free (``fit_edge_profiles``; pooled over the widest crescents), then
    again with the exact crescent widths from the first pass's contour; the curvature
    bias is removed (``curvature_correction``)."""
    thick = geo.mm_mode and geo.T > 0
    if thick:
        delta = predict_wall_offset(geo.camera, geo.plane, pts.q, pts.m, geo.T, pts.kappa, xy0=pts.xy0)
    else:
        delta = np.zeros(len(pts.q))
    visible = delta > WALL_SEEN_PX
    front = levels.polarity == "bright_on_dark"
    # a front light may leave a wall as dark as the table: the wall share is searched up to 1
    wmax = {"wall_share_max": 1.0} if front else {}
    # pass 1: every point, the wall grey pooled over the widest crescents
    pf = fit_edge_profiles(g, pts.q, pts.m, pts.t, np.where(visible, delta, 0.0), kappa_m=pts.kappa, **wmax)
    if thick and opt.exact_wall:
        d2 = _exact_widths(pts, pf.s0, pf.ok, delta, visible, geo)
        vis2 = d2 > WALL_SEEN_PX
        # pass 2 where the wall is (or was thought) visible or its width changed; points
        # hidden in both passes keep their single-step fit.  The wall grey is pass 1's
        # pooled estimate (it hardly depends on the widths' last fraction of a px)
        redo = vis2 | visible | (np.abs(np.maximum(d2, 0) - np.maximum(delta, 0)) > REFIT_DELTA_PX)
        delta, visible = d2, vis2
        if redo.any():
            G1 = pf.wall_grey if np.isfinite(pf.wall_grey) else None
            pf2 = fit_edge_profiles(g, pts.q[redo], pts.m[redo], pts.t[redo], np.where(visible[redo], delta[redo], 0.0),
                                    sigma_px=float(np.median(pf.sigma)), kappa_m=pts.kappa[redo], wall_grey=G1, **wmax)
            keep = np.flatnonzero(~redo)
            pf = _scatter_profiles(len(delta), [(np.flatnonzero(redo), pf2, redo), (keep, pf, None)])
    kink = _kinks(pts, visible, delta) if thick else np.zeros(len(delta), bool)
    check = None
    if thick and opt.check_thickness and not front:
        check = check_thickness(g, pts, delta, pf, geo.T, levels)
    s_up = pf.s0 + np.where(visible, delta, 0.0)
    s_low = np.where(visible, pf.s0, np.nan)
    if opt.curvature_correction:
        corr = curvature_correction(pts.kappa, pf.sigma)
        s_up = s_up + corr
        s_low = s_low + corr
    return UpperEdges(
        upper_px=pts.q + s_up[:, None] * pts.m,
        lower_px=pts.q + s_low[:, None] * pts.m,
        visible=visible,
        delta=delta,
        sigma=pf.sigma,
        ok=pf.ok & ~pts.border & ~kink,
        wall_share=float(pf.wall_share),
        wall_share_se=float(pf.wall_share_se),
        thickness_check=check,
    )


def plane_points(pts: EdgePoints, ue: UpperEdges, geo: Geometry, image_size: tuple[int, int]) -> PlanePoints:
    """Stage 5: every point to the plane at its own height: the lower edge at z = 0
    where the wall is seen, the upper edge at z = T elsewhere ([Geng2016] eq. 13 in
    general, ``core.thickness.to_plane``); with the correction off, the upper edges at
    z = 0 ([Geng2016] Table 2, 'before')."""
    if not geo.mm_mode:
        return PlanePoints(ue.upper_px.copy(), ue.ok.copy(), 1.0)
    up = np.where(np.isfinite(ue.upper_px), ue.upper_px, pts.q)
    if geo.T_proj > 0:
        seen = ue.visible & np.isfinite(ue.lower_px).all(axis=1)
        xy = to_plane_near(geo.camera, geo.plane, np.where(seen[:, None], ue.lower_px, up), pts.xy0,
                           np.where(seen, 0.0, geo.T_proj))
    else:
        xy = to_plane_near(geo.camera, geo.plane, up, pts.xy0, 0.0)
    w, h = image_size
    c = to_plane(geo.camera, geo.plane, np.array([[w / 2, h / 2], [w / 2 + 1, h / 2]]), geo.T_proj)
    return PlanePoints(xy, ue.ok & np.isfinite(xy).all(axis=1), float(np.hypot(*(c[1] - c[0]))))


def _r6(v) -> list[float]:
    return [round(float(x), 6) for x in v]


def _fill_centres_px(geo: Geometry, items: list[tuple[dict, np.ndarray]]) -> None:
    """Set ``center_px`` of every (feature dict, centre) to the image of the centre (at
    the upper face's height): all of a part's centres projected in one call."""
    if not items:
        return
    c = np.array([np.asarray(ctr, dtype=np.float64) for _, ctr in items])
    px = project_plane_points(geo.camera, geo.plane, c, geo.T_proj) if geo.mm_mode else c
    for (d, _), p in zip(items, px):
        d["center_px"] = _r6(p)


def _median(x: np.ndarray) -> float:
    """np.median of a 1-D float64 array (NaN for none; ``fitting.median``'s one partition
    when NaN-free: np.median's machinery costs ~10x that on a hole's few hundred points)."""
    if not len(x):
        return float("nan")
    return float(np.median(x)) if np.isnan(x).any() else median(x)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """``v`` divided in place by its rows' lengths (at least 1e-12, ``fitting.row_norms``)."""
    v /= np.maximum(row_norms(v)[:, None], 1e-12)
    return v


def _height_sensitivity(xi, oki, seen, center, plane: PlanePose) -> tuple[np.ndarray, float]:
    """How a circle moves per mm of thickness error: a point taken on the upper face
    moves along its ray, ``-(X - N) / H`` (``N`` the nadir, ``H`` the camera height:
    ``core.thickness.lift``); a point where the wall is seen is its lower edge, on the
    plane, and does not move. Centre shift ``2 mean((d·n) n)``, radius shift
    ``mean(d·n)`` over the rim (``n`` the outward normals)."""
    P = xi[oki]
    d = -(P - plane.nadir_plane_xy()) / plane.camera_height_mm
    d[seen[oki]] = 0.0
    n = _unit_rows(P - center)
    s = np.einsum("ij,ij->i", d, n)
    return 2.0 * np.mean(s[:, None] * n, axis=0), float(np.mean(s))


def _wall_sensitivity(xi, oki, up_px, m, vis, delta, center, scale) -> tuple[np.ndarray, float]:
    """How a circle moves per unit error of the wall's share w: every visible point
    shifts by -Δ along its material normal (radially)."""
    P_up = up_px[oki]
    n_img = _unit_rows(P_up - P_up.mean(axis=0))
    sgn = np.sign(np.einsum("ij,ij->i", m[oki], n_img))
    shift = -np.where(vis[oki], delta[oki], 0.0) * sgn * scale  # mm, along +n
    n_pl = _unit_rows(xi[oki] - center)
    return 2.0 * np.mean(shift[:, None] * n_pl, axis=0), float(np.mean(shift))


def _gapped_circle(feats: ContourFeatures, xi: np.ndarray, oki: np.ndarray, ctol: float) -> ContourFeatures:
    """A hole that came out as arcs of one circle with gaps (WHOLE_ARC_SHARE): that
    circle, fitted on all the arcs' points; else the features as they are."""
    segs = feats.segments
    if not segs or any(sg.kind != "arc" for sg in segs):
        return feats
    idx = np.concatenate([sg.idx for sg in segs])
    if len(idx) < WHOLE_ARC_SHARE * oki.sum():
        return feats
    try:
        cf = fit_circle(xi[idx], max_rounds=0)
    except FitError:
        return feats
    if cf.rms > ctol or np.abs(cf.residuals(xi[idx])).max() > 4 * ctol:
        return feats
    return ContourFeatures(cf, [])


def part_features(region: PartRegion, cs: ContourSet, pts: EdgePoints, ue: UpperEdges, pp: PlanePoints, geo: Geometry,
                  opt: MeasureOptions) -> PartFeatures:
    """Stage 6: lines, arcs and circles of one part's contours (``segment_contour`` on
    the plane points); ids are the part's own (contours 0 = outer, 1.. holes; C1.., A1..,
    L1..)."""
    contours, circles, arcs, lines, slots, rects = [], [], [], [], [], []
    circle_fits, line_fits, profile_holes, warnings = [], [], [], []
    wall_sens: dict = {}
    height_sens: dict = {}
    rims: dict = {}
    arc_fits: list = []
    centres: list = []  # (feature dict, centre): their center_px, projected at the end
    outer_xy = None
    tol = opt.segment_tol_px * pp.scale
    for local, gi in enumerate(region.contour_ids):
        kind = cs.kinds[gi]
        sel = pts.span(gi)
        xi, oki = pp.xy[sel], pp.ok[sel]
        sig = ue.sigma[sel][oki]
        contours.append(MeasuredContour(local, kind, ue.upper_px[sel], ue.lower_px[sel], xi, oki, ue.visible[sel],
                                        _median(sig), bool(pts.border[sel].any())))
        if kind == "outer":
            outer_xy = xi[oki]
        if oki.sum() < MIN_FIT_POINTS:
            warnings.append(f"contour {local} ({kind}) has too few valid edge points to fit")
            continue
        feats = segment_contour(xi, tol=tol, valid=oki, closed=True, circle_tol=CIRCLE_TOL_FACTOR * tol,
                                points_px=ue.upper_px[sel] if geo.mm_mode else None, hole=(kind == "hole"))
        if kind == "hole" and feats.circle is None and feats.shape is None:
            feats = _gapped_circle(feats, xi, oki, CIRCLE_TOL_FACTOR * tol)
        rec = feats.shape
        if isinstance(rec, SlotFeature):
            slots.append({"id": f"S{len(slots) + 1}", "contour_id": local, **rec.to_dict()})
            if geo.mm_mode:  # its rim, for its length's and width's uncertainty (core.form_checks)
                rims[slots[-1]["id"]] = slot_rim(
                    xi[oki], geo.plane, lower=(ue.visible[sel] & np.isfinite(ue.lower_px[sel]).all(axis=1))[oki],
                    thick=geo.T_proj > 0, up_px=ue.upper_px[sel][oki], material_normal_px=pts.m[sel][oki],
                    visible=ue.visible[sel][oki], delta_px=ue.delta[sel][oki], scale=pp.scale)
        elif isinstance(rec, RectFeature):
            rects.append({"id": f"R{len(rects) + 1}", "contour_id": local, **rec.to_dict()})
        if kind == "hole" and feats.circle is None:
            V = xi[oki]
            area = 0.5 * abs(float(np.dot(V[:, 0], np.roll(V[:, 1], -1)) - np.dot(V[:, 1], np.roll(V[:, 0], -1))))
            profile_holes.append((local, V.mean(axis=0), area))
        if feats.circle is not None:
            cf = feats.circle
            cid = f"C{len(circles) + 1}"
            circles.append({
                "id": cid, "contour_id": local, "center": _r6(cf.center), "diameter": round(2 * cf.radius, 6),
                "center_px": None, "roundness": round(cf.roundness, 6),
                "n_points": int(cf.n_points), "center_se": _r6(cf.center_se), "diameter_se": round(2 * cf.radius_se, 6),
                "kind": kind,
            })
            centres.append((circles[-1], cf.center))
            if isinstance(rec, CircleFeature):
                rf = rec.roundness_filtered_mm if geo.mm_mode else rec.roundness_filtered_px
                circles[-1].update({"roundness_filtered": None if rf is None else round(float(rf), 6),
                                    "n_outliers": int(rec.n_outliers), "defects": [d.to_dict() for d in rec.defects]})
            circle_fits.append((cid, cf))
            P_rim = xi[oki]
            inl = np.asarray(cf.inliers, dtype=bool) if cf.inliers is not None else None
            rims[cid] = P_rim[inl] if inl is not None and inl.shape == (len(P_rim),) else P_rim
            if geo.mm_mode and geo.T_proj > 0:
                height_sens[cid] = _height_sensitivity(xi, oki, ue.visible[sel] & np.isfinite(ue.lower_px[sel]).all(axis=1),
                                                       cf.center, geo.plane)
            if geo.mm_mode and ue.visible[sel].any():
                wall_sens[cid] = _wall_sensitivity(xi, oki, ue.upper_px[sel], pts.m[sel], ue.visible[sel], ue.delta[sel],
                                                   cf.center, pp.scale)
        for seg in feats.segments:
            f = seg.fit
            if seg.kind == "arc":
                arc_fits.append((f"A{len(arcs) + 1}", f))
                arcs.append({
                    "id": f"A{len(arcs) + 1}", "contour_id": local, "center": _r6(f.center),
                    "diameter": round(2 * f.radius, 6), "center_px": None,
                    "roundness": round(f.roundness, 6), "n_points": int(f.n_points),
                    "start_angle": round(seg.start_angle, 4), "end_angle": round(seg.end_angle, 4),
                })
                centres.append((arcs[-1], f.center))
            else:
                lid = f"L{len(lines) + 1}"
                lines.append({
                    "id": lid, "contour_id": local, "p1": _r6(f.p1), "p2": _r6(f.p2),
                    "straightness": round(f.straightness, 6), "n_points": int(f.n_points), "length": round(f.length, 6),
                })
                line_fits.append((lid, f))
    _fill_centres_px(geo, centres)
    return PartFeatures(tuple(contours), tuple(circles), tuple(arcs), tuple(lines), tuple(circle_fits), tuple(line_fits),
                        outer_xy, tuple(profile_holes), wall_sens, tuple(warnings), tuple(slots), tuple(rects), height_sens,
                        rims, tuple(arc_fits))


def part_dimensions(pf: PartFeatures, part, geo: Geometry, model: UncertaintyModel, ue: UpperEdges, sel: np.ndarray,
                    scale: float, wall_share_se: float, thickness_mm: float | None):
    """Stage 7: the automatic dimensions (no part program, or pixel mode) or the part
    program's checks and verdict.  Returns (dimensions, PartEvaluation or None)."""
    wall = (pf.wall_sens, wall_share_se) if (pf.wall_sens and wall_share_se > 0) else None
    if part is None or not geo.mm_mode:
        return auto_dimensions(list(pf.circle_fits), list(pf.line_fits), pf.outer_xy, model=model, wall=wall,
                               height=pf.height_sens), None
    from .parts import evaluate_part

    d = ue.delta[sel]
    gap = CORNER_GAP_BASE_MM + (float(np.percentile(np.abs(d), 99)) * scale if len(d) else 0.0)
    ev = evaluate_part(part, list(pf.circle_fits), list(pf.line_fits), pf.outer_xy, model=model, thickness_mm=thickness_mm,
                       corner_gap_mm=gap, wall=wall, up_sign=geo.plane.up_sign, profile_holes=list(pf.profile_holes),
                       height=pf.height_sens, rims=pf.rims, slots=list(pf.slots), arcs=list(pf.arc_fits))
    return ev.dimensions, ev


# -- the pipeline ----------------------------------------------------------------------------
EdgeModel = Callable[[np.ndarray, EdgePoints, Geometry, GreyLevels, MeasureOptions], UpperEdges]


def _thickness(thickness_mm, part, thickness_source, camera, plane, warnings) -> tuple[float | None, str | None]:
    spec = resolve_thickness(thickness_mm, part, None)
    T = spec.value_mm
    source = thickness_source if thickness_mm is not None else (thickness_source or (spec.source if spec.known else None))
    if T is not None and (not np.isfinite(T) or T < 0):
        raise MeasurementError(f"thickness_mm must be a non-negative number, got {thickness_mm!r}")
    if camera is not None and T is None:
        warnings.append("thickness unknown: edges are taken on the measurement plane (T = 0)")
    if camera is not None and T is not None and T > THICKNESS_PLAUSIBLE_SHARE * plane.camera_height_mm:
        raise MeasurementError(f"thickness {T} mm is implausible for a camera {plane.camera_height_mm:.0f} mm above the plane")
    return T, source


def _uncertainty_model(opt: MeasureOptions, geo: Geometry) -> UncertaintyModel:
    model = opt.uncertainty
    if model is None and opt.calibration_record is not None:
        from .dimensions import calibration_uncertainty

        model = calibration_uncertainty(opt.calibration_record)
    model = model or UncertaintyModel()
    if geo.mm_mode and model.camera_height_mm == float("inf"):
        model = replace(model, camera_height_mm=geo.plane.camera_height_mm)
    if model.sensitivity is not None:
        # the points are measured on the upper face: propagate there, the thickness's
        # standard uncertainty one more component
        model = replace(model, sensitivity=model.sensitivity.at_height(
            geo.T_proj, model.thickness_sigma_mm if geo.T_proj > 0 else 0.0))
    return model


def measure_part(
    image: np.ndarray,
    *,
    camera: CameraModel | None = None,
    plane: PlanePose | None = None,
    thickness_mm: float | None = None,
    part=None,
    options: MeasureOptions | dict | None = None,
    thickness_source: str | None = None,
) -> MeasurementResult:
    """Measure every part in an image (backlit or front-lit).

    Parameters
    ----------
    image : 2-D (or colour, converted) 8/16-bit or float array.
    camera, plane : the calibration (``core.records.CalibrationRecord.model``); both
        None measures in pixels.
    thickness_mm : part thickness T (None: from ``part`` if it has one, else 0 with a
        warning in mm mode; ``core.records.resolve_thickness``).
    part : a ``core.parts.PartProgram`` (nominal, tolerances) or None; every part in the
        image is checked against it.
    options : :class:`MeasureOptions` or a dict of its fields.
    thickness_source : stored as given ('given', 'part', 'laser', 'none').

    Raises
    ------
    MeasurementError (a ValueError) for unusable input, NoPartError when there is no
    part in the image.
    """
    return measure_part_with(upper_edges, image, camera=camera, plane=plane, thickness_mm=thickness_mm, part=part,
                             options=options, thickness_source=thickness_source)


def measure_part_with(edge_model: EdgeModel, image, *, camera=None, plane=None, thickness_mm=None, part=None, options=None,
                      thickness_source=None) -> MeasurementResult:
    """:func:`measure_part` with another upper-edge stage (``edge_model(g, points,
    geometry, levels, options) -> UpperEdges``): the baselines the benchmarks compare
    against plug in here; every other stage is the product's."""
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    opt = MeasureOptions.coerce(options)
    if (camera is None) != (plane is None):
        raise MeasurementError("camera and plane must be given together (or neither, for pixel mode)")
    T, source = _thickness(thickness_mm, part, thickness_source, camera, plane, warnings)
    T_geo = T if (T is not None and camera is not None) else 0.0
    geo = Geometry(camera, plane, T_geo, T_geo if opt.thickness_correction else 0.0)

    def stage(name, fn, *args):
        t0 = time.perf_counter()
        try:
            return fn(*args)
        except NoRegionError as e:
            raise e if isinstance(e, NoPartError) else NoPartError(str(e)) from None
        except RegionError as e:
            raise e if isinstance(e, MeasurementError) else MeasurementError(str(e)) from None
        finally:
            timings[name] = timings.get(name, 0.0) + (time.perf_counter() - t0) * 1e3

    g, levels = stage("prepare", _prepare, image, camera, opt, warnings)
    cs = stage("contours", lambda: find_parts(g, levels, min_part_area_px=opt.min_part_area_px,
                                              min_hole_area_px=opt.min_hole_area_px))
    cs = _largest_parts(cs, warnings)
    pts = stage("edge_points", edge_points, g, cs, geo, opt)
    if pts.border.any():
        warnings.append(f"a part touches the image border: {int(pts.border.sum())} contour points there are not edges and were left out")
    ue = stage("upper_edge", edge_model, g, pts, geo, levels, opt)
    warnings.extend(_wall_warnings(ue, levels, geo))
    pp = stage("thickness", plane_points, pts, ue, geo, (g.shape[1], g.shape[0]))
    feats = [stage("features", part_features, r, cs, pts, ue, pp, geo, opt) for r in cs.parts]
    model = _uncertainty_model(opt, geo)
    if part is not None and not geo.mm_mode:
        warnings.append("the part program is not checked in pixel mode (no calibration): lengths are in px")
    results = []
    for k, (r, pf) in enumerate(zip(cs.parts, feats)):
        sel = slice(pts.span(r.outer).start, pts.span(r.contour_ids[-1]).stop)  # a part's contours are consecutive
        dims, ev = stage("dimensions", part_dimensions, pf, part, geo, model, ue, sel, pp.scale, ue.wall_share_se, T)
        results.append(PartResult(f"P{k + 1}", r.area_px, r.bbox_px, pf, tuple(dims), ev))
    main = results[0]
    warnings.extend(main.features.warnings)
    if main.evaluation is not None:
        warnings.extend(main.evaluation.warnings)
    if len(results) > 1:
        warnings.append(f"{len(results)} parts in the image: the largest is reported at the top level, each in 'parts'")
    timings["total"] = (time.perf_counter() - t_all) * 1e3
    method = opt.method if edge_model is upper_edges else getattr(edge_model, "method", edge_model.__name__)
    return _assemble(results, cs, g, levels, ue, geo, opt, T, source, method, timings, warnings)


def _largest_parts(cs: ContourSet, warnings: list[str]) -> ContourSet:
    """``cs`` with its :data:`MAX_PARTS` largest parts only (their contours renumbered),
    with a warning when it had more."""
    if len(cs.parts) <= MAX_PARTS:
        return cs
    warnings.append(f"{len(cs.parts)} parts in the image: the {MAX_PARTS} largest are measured")
    keep = cs.parts[:MAX_PARTS]
    ids = sorted(i for r in keep for i in r.contour_ids)
    remap = {old: new for new, old in enumerate(ids)}
    return ContourSet(tuple(cs.kinds[i] for i in ids), tuple(cs.points[i] for i in ids),
                      tuple(PartRegion(remap[r.outer], tuple(remap[h] for h in r.holes), r.area_px, r.bbox_px)
                            for r in keep),
                      cs.rejected)


def _wall_warnings(ue: UpperEdges, levels: GreyLevels, geo: Geometry) -> list[str]:
    """What the upper-edge stage's walls say about the thickness used."""
    out = []
    if ue.thickness_check is not None and ue.thickness_check.get("consistent") is False:
        out.append(
            f"the walls seen in the image fit a thickness of about {ue.thickness_check['estimated_mm']:.1f} mm, "
            f"not the {geo.T:g} mm used: check the thickness (dimensions may be off)"
        )
    if levels.polarity == "bright_on_dark" and geo.T > 0:
        out.append("front-lit part: the thickness is not checked against the walls (a front light shows them by its "
                   "angle, not by the part's thickness)")
    return out


def _assemble(results, cs, g, levels, ue, geo, opt, T, source, method, timings, warnings) -> MeasurementResult:
    """The measurement's record: the largest part (``results[0]``) at the top level,
    every part in ``parts``."""
    main = results[0]
    ev = main.evaluation
    return MeasurementResult(
        units="mm" if geo.mm_mode else "px",
        thickness_mm=T,
        thickness_source=source,
        image_size=(g.shape[1], g.shape[0]),
        circles=list(main.features.circles),
        arcs=list(main.features.arcs),
        lines=list(main.features.lines),
        slots=list(main.features.slots),
        rects=list(main.features.rects),
        contours=list(main.features.contours),
        dimensions=list(main.dimensions),
        verdict=None if ev is None else ev.verdict,
        timings_ms=timings,
        method=method,
        level=levels.level if not levels.inverted else _original_level(g, levels.level),
        warnings=warnings,
        alignment=None if ev is None else ev.alignment,
        profile=None if ev is None else ev.profile,
        thickness_check=ue.thickness_check,
        max_contour_points=opt.max_contour_points,
        polarity=levels.polarity,
        parts=tuple(results),
        evaluation=ev,
        ignored_regions=cs.rejected,
    )


def _original_level(g: np.ndarray, level: float) -> float:
    """The threshold in the given image's greys (the image was inverted)."""
    full = float(np.iinfo(g.dtype).max) if np.issubdtype(g.dtype, np.integer) else None
    return (full - level) if full is not None else level


def _prepare(image, camera, opt: MeasureOptions, warnings: list) -> tuple[np.ndarray, GreyLevels]:
    """Stage 1: the grey image (part dark) and its levels."""
    g = grey_image(image)
    h, w = g.shape
    if camera is not None and tuple(camera.image_size) != (w, h):
        raise MeasurementError(
            f"image is {w}x{h} px but the calibration is for {camera.image_size[0]}x{camera.image_size[1]} px"
        )
    g, levels = grey_levels(g, opt.polarity, opt.level)
    if opt.level is not None and not levels.dark < levels.level < levels.bright:
        warnings.append(f"threshold {opt.level} is outside the grey levels of part and background")
    return g, levels
