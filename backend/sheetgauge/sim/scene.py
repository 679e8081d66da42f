"""Backlit sheet parts rendered through the camera, with exact truth.

Maths (thick parts)
-------------------
The part is the prism ``S × [0, T]`` on the measurement plane. A pixel's ray is dark iff
it meets the solid anywhere between ``z = 0`` and ``z = T``. For a projection centre at
height ``H`` over the nadir ``N`` (any camera tilt), the ray's points at height ``z``
have plane coordinates ``N + (p0 − N)(H − z)/H`` where ``p0`` is its ground point: the
ray's xy-shadow between ``z = T`` and ``z = 0`` is a radial segment from the nadir.
Along a radial line the solid is a union of intervals ``[ρa, ρb]``; the dark set is the
union of ``[ρa, K ρb]`` with ``K = H/(H − T)``. Hence the silhouette is bounded

* by the *lower* edge (``z = 0``) where the wall faces the nadir (outward normal ``n``
  with ``n · (p − N) < 0``): the wall is seen above it, e.g. the far side of a hole;
* by the *upper* edge (``z = T``) where the wall faces away;
* by the image of the vertical wall line (``p``, ``0 <= z <= T``) where the facing
  changes (tangency points of arcs, corners).

Walking the outer contour and switching between the two heights with a vertical
generator gives a closed curve ``ψ`` whose winding number counts the dark intervals
covering a point: exactly the dark set for a convex outline (``ψ`` is then the boundary
of the convex hull of the lower and upper outlines). Holes (circles, slots: convex) are
done exactly: the light seen through hole ``h`` is ``h ∩ h_K`` in ground coordinates
(``h_K`` = ``h`` scaled by ``K`` about the nadir = the upper edge seen on the plane),
bounded by the lower edge inside ``h_K`` and the upper edge inside ``h``, joined where
the two edge circles cross; thin webs between holes (or a hole and the outline) then
need nothing special. A non-convex outline (notches) can make ``ψ`` overlap itself
(winding 2) near its concave corners; there ``ψ`` is replaced by the outline of its
non-zero-winding region (Clipper, on a 6e-8 px integer grid), so the dark set is exact
everywhere. Holes that need not be convex (burrs, nicks, lobes: :mod:`.defects`) are
done exactly in the image: the light is ``h_0 ∩ h_T`` minus the bands swept by the
hole's boundary edges between their images at ``z = 0`` and ``z = T`` (a ray that starts
and ends inside the hole is dark iff it crosses the wall, i.e. lies in such a band). The
top face is ``S`` at height ``T`` (always visible). Everything is
projected with the full camera model and rasterised with exact area coverage
(:mod:`.raster`).

Radiance: ``L = L_b (1 − c_dark) + g_wall (c_dark − c_top) + g_top c_top`` with the
backlight field ``L_b`` (uneven), the wall grey and the top-face grey (the lightings of
:mod:`.lighting`; under a front light ``g`` follow the field too), where the coverages
``c`` already include the PSF and the pixel box (exactly, see
:func:`.raster.blurred_coverage`). Dust (:mod:`.defects`) replaces the radiance it
covers; several parts are composed one over the other (:func:`render_parts`).

Sampling: arcs are sampled in mm with chord steps ≤ 0.25 px and chord sagitta ≤ 1e-4
px (so the polygon equals the curve to 1e-4 px); straight lines map to slightly curved
image lines under distortion, sampled with the longest step (from 8 px, halving) whose
chords stay within 1e-4 px of the projected line.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sheetgauge.core.camera import CameraModel, PlanePose, project_plane_points

from .geometry import Arc, CircleHole, Contour, Line, Part, RectHole, RoundHole, SlotHole
from .defects import Dust
from .raster import OUTLINE_SAGITTA_PX, OUTLINE_STEP_PX, coverage_window, orient, psf_coverage, shoelace_area
from .sensor import Backlight, Sensor, expose, gaussian_blur
from .truth import Record, fit_ellipse, to_jsonable

__all__ = [
    "SurfaceGreys",
    "PartLayers",
    "EllipseTruth",
    "CircleTruth",
    "SlotTruth",
    "LineTruth",
    "ArcTruth",
    "ContourTruth",
    "PartTruth",
    "part_layers",
    "compose",
    "part_truth",
    "render_part",
    "render_parts",
    "SceneTruth",
    "RectTruth",
    "DefectTruth",
    "DustTruth",
    "mm_per_px_at_nadir",
]

@dataclass(frozen=True)
class SurfaceGreys:
    """Radiance of the part's surfaces (fractions of full scale). ``lit_by_field``: the
    surfaces are lit by the same uneven light as the background (a front light), so
    their greys follow the background field's relative shape (see :mod:`.lighting` for
    the named wall lightings)."""

    top: float = 0.08
    wall: float = 0.30
    lit_by_field: bool = False


def mm_per_px_at_nadir(camera: CameraModel, plane: PlanePose) -> float:
    """Ground sampling distance near the nadir, mm per px."""
    return plane.camera_height_mm / max(camera.fx, camera.fy)


def _sample_contour_3d(contour: Contour, nadir: np.ndarray, T: float, step_mm: float, sag_mm: float,
                       line_step_mm: float | None = None):
    """Plane xy and heights of the silhouette curve ψ of one contour (see module doc)."""
    if T <= 0:
        xy = contour.sample(step_mm, sag_mm, line_step_mm)
        return xy, np.zeros(len(xy))
    pieces = contour.facing_pieces(nadir)
    levels = [T if away else 0.0 for _, away in pieces]
    xs, hs = [], []
    n_gen = max(2, int(math.ceil(T / step_mm)))
    for i, (prim, _) in enumerate(pieces):
        h_prev, h = levels[i - 1], levels[i]
        if h_prev != h:
            k = np.arange(n_gen) / n_gen
            xs.append(np.broadcast_to(prim.start, (n_gen, 2)))
            hs.append(h_prev + (h - h_prev) * k)
        n = prim.n_samples(step_mm, sag_mm, line_step_mm)
        pts = prim.points(np.arange(n) / n)
        xs.append(pts)
        hs.append(np.full(n, h))
    return np.concatenate(xs), np.concatenate(hs)


def _safe_line_step(camera: CameraModel, plane: PlanePose, part: Part, heights: Sequence[float], gsd: float,
                    tol_px: float = OUTLINE_SAGITTA_PX) -> float:
    """The longest sampling step for the part's straight edges whose chords stay within
    ``tol_px`` of the (distortion-curved) image of the line, found by halving from 8 px."""
    lines = [p for _, _, c in part.contours() for p in c.primitives if isinstance(p, Line)]
    step = 8.0 * gsd
    if not lines:
        return step
    for _ in range(10):
        ends, mids = [], []
        for ln in lines:
            n = max(1, int(math.ceil(ln.length / step)))
            t = np.arange(n + 1) / n
            ends.append(ln.points(t))
            mids.append(ln.points(0.5 * (t[:-1] + t[1:])))
        worst = 0.0
        for h in heights:
            for e, m in zip(ends, mids):
                E = project_plane_points(camera, plane, e, h)
                M = project_plane_points(camera, plane, m, h)
                worst = max(worst, float(np.max(np.hypot(*(M - 0.5 * (E[1:] + E[:-1])).T))))
        if worst <= tol_px:
            return step
        step *= 0.5
    return step


def _silhouette_curves(part: Part, nadir: np.ndarray, T: float, H: float, step: float, sag: float,
                       line_step: float | None = None):
    """The closed curves (plane xy, heights) bounding the dark set: the outer contour's
    ψ, then each hole's light boundary (convex holes exactly, others by ψ)."""
    out = [_sample_contour_3d(part.outer, nadir, T, step, sag, line_step)]
    for hole in part.holes:
        if T > 0 and _needs_swept_light(hole):
            continue  # done exactly in image coordinates by _swept_hole_light
        if T > 0 and hasattr(hole, "signed_distance"):
            try:
                light = _hole_light_3d(hole, nadir, T, H, step, sag)
            except ValueError:  # not a single arc each way: fall back to the hole's psi
                out.append(_sample_contour_3d(hole.contour(), nadir, T, step, sag, line_step))
                continue
            if light is not None:  # None: no light passes, the hole looks solid
                out.append(light)
        else:
            out.append(_sample_contour_3d(hole.contour(), nadir, T, step, sag, line_step))
    return out


def _needs_swept_light(hole) -> bool:
    """Holes that may be non-convex (burrs, nicks, lobes): their light is computed by
    :func:`_swept_hole_light`, exact for any shape."""
    return (isinstance(hole, RoundHole) and not hole.is_plain) or getattr(hole, "edge", None) is not None


def _swept_bands(i0: np.ndarray, iT: np.ndarray) -> list[list]:
    """The quadrilaterals ``(a_0, b_0, b_T, a_T)`` swept by the edges of a closed curve
    between its two images, merged into bands: a run of consecutive quads of one
    orientation is, as a chain, exactly the band ``a_0 … b_0`` then ``b_T … a_T`` back
    (shared sides cancel); each band is oriented positively so that, under the
    non-zero rule, no two of them cancel."""
    q0, q1 = i0.astype(np.float64), np.roll(i0, -1, axis=0).astype(np.float64)
    r0, r1 = iT.astype(np.float64), np.roll(iT, -1, axis=0).astype(np.float64)
    quad = np.stack([q0, q1, r1, r0], axis=1)
    area2 = np.sum(quad[:, :, 0] * np.roll(quad[:, :, 1], -1, axis=1) - np.roll(quad[:, :, 0], -1, axis=1) * quad[:, :, 1],
                   axis=1)
    pos = area2 >= 0
    n = len(pos)
    change = np.flatnonzero(pos != np.roll(pos, 1))
    k0 = int(change[0]) if len(change) else 0
    order = (k0 + np.arange(n)) % n
    pos_r = pos[order]
    starts = np.flatnonzero(np.concatenate([[True], pos_r[1:] != pos_r[:-1]]))
    ends = np.append(starts[1:], n)
    bands = []
    for a, b in zip(starts, ends):
        idx = order[a:b]
        idx1 = np.append(idx, (idx[-1] + 1) % n)  # the run's vertices, its last edge's end included
        band = np.concatenate([i0[idx1], iT[idx1[::-1]]])
        bands.append((band if pos_r[a] else band[::-1]).tolist())
    return bands


def _swept_hole_light(camera: CameraModel, plane: PlanePose, hole, T: float, step_mm: float, sag_mm: float,
                      sign: float) -> list[np.ndarray]:
    """The backlight seen through a hole of any shape, in px: a ray passes iff its
    points at z = 0 and z = T both lie in the hole and it crosses no wall in between,
    i.e. the light is ``h_0 ∩ h_T − ⋃_e Q_e`` where ``h_z`` is the hole's edge at height
    ``z`` seen in the image and ``Q_e`` the quadrilateral swept by boundary edge ``e``
    from ``z = 0`` to ``z = T`` (its sides are images of vertical lines: straight up to
    the lens distortion over a few px). Clipper on a 6e-8 px grid; the result is one or
    more polygons oriented against ``sign`` (light subtracts from the outer's dark)."""
    import pyclipper

    xy = hole.contour().sample(step_mm, sag_mm)
    P0 = project_plane_points(camera, plane, xy, 0.0)
    PT = project_plane_points(camera, plane, xy, T)
    s = _CLIPPER_SCALE
    i0 = np.rint(P0 * s).astype(np.int64)
    iT = np.rint(PT * s).astype(np.int64)
    bands = _swept_bands(i0, iT)
    pc = pyclipper.Pyclipper()
    pc.AddPath(i0.tolist(), pyclipper.PT_SUBJECT, True)
    pc.AddPath(iT.tolist(), pyclipper.PT_CLIP, True)
    both = pc.Execute(pyclipper.CT_INTERSECTION, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
    if not both:
        return []
    pc = pyclipper.Pyclipper()
    pc.AddPaths(both, pyclipper.PT_SUBJECT, True)
    pc.AddPaths(bands, pyclipper.PT_CLIP, True)
    light = pc.Execute(pyclipper.CT_DIFFERENCE, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
    rings = [np.asarray(q, dtype=np.float64) / s for q in light if len(q) >= 3]
    if not rings:
        return []
    # Clipper gives outer rings one orientation and rings of dark islands the other:
    # flip them all if needed so that the outer rings run against ``sign`` (subtract)
    biggest = max(rings, key=lambda a: abs(shoelace_area(a)))
    flip = (shoelace_area(biggest) > 0) == (sign > 0)
    return [a[::-1].copy() if flip else a for a in rings]


def _sample_with_params(contour: Contour, step_mm: float, sag_mm: float):
    """Contour samples with their primitive index and parameter."""
    pts, idx, ts = [], [], []
    for i, p in enumerate(contour.primitives):
        n = p.n_samples(step_mm, sag_mm)
        t = np.arange(n) / n
        pts.append(p.points(t))
        idx.append(np.full(n, i))
        ts.append(t)
    return np.concatenate(pts), np.concatenate(idx), np.concatenate(ts)


def _hole_light_3d(hole, nadir: np.ndarray, T: float, H: float, step_mm: float, sag_mm: float):
    """The backlight seen through a convex hole: ``h ∩ h_K`` in ground coordinates
    (``h_K`` the hole scaled by ``K = H/(H − T)`` about the nadir, i.e. the upper edge
    seen on the plane); a convex set's cone is convex, so the intersection of the two
    extremes is the intersection over all heights. Its boundary is the lower edge where
    it lies inside ``h_K`` and the upper edge where that lies inside ``h``, joined at the
    two points where the edge circles cross (found by bisection). Returns ``(xy, h)`` of
    the boundary in the hole's (clockwise) order, ``None`` when no light passes.
    """
    contour = hole.contour()
    K = H / (H - T)
    sd = hole.signed_distance
    to_top = lambda q: nadir + K * (q - nadir)  # noqa: E731  upper-edge point -> ground
    from_top = lambda p: nadir + (p - nadir) / K  # noqa: E731
    f_bot = lambda p: sd(from_top(p))  # noqa: E731  < 0: lower-edge point inside h_K
    f_top = lambda q: sd(to_top(q))  # noqa: E731  < 0: upper-edge point (seen on the plane) inside h
    P, idx, ts = _sample_with_params(contour, step_mm, sag_mm)
    in_b = f_bot(P) < 0
    in_t = f_top(P) < 0
    if in_b.all():
        return P, np.zeros(len(P))  # the nadir's hole: the lower edge all round
    if in_t.all():
        return P, np.full(len(P), T)
    if not in_b.any() or not in_t.any():
        return None
    rb, b_before, _ = _cyclic_run(in_b)
    rt, _, _ = _cyclic_run(in_t)
    x1 = _crossing(contour, idx, ts, b_before, f_bot)  # where the lower-edge run begins
    x2 = _crossing(contour, idx, ts, rb[-1], f_bot)  # ... and ends
    xy = np.concatenate([x1[None], P[rb], x2[None], P[rt]])
    hh = np.concatenate([[0.0], np.zeros(len(rb)), [0.0], np.full(len(rt), T)])
    return xy, hh


# a crossing between two samples is bisected in rounds of this many sub-intervals:
# 5 rounds of 32 locate it to 3e-8 of the sample spacing
_CROSSING_ROUNDS = 5
_CROSSING_SPLIT = 32


def _crossing(contour: Contour, idx: np.ndarray, ts: np.ndarray, j: int, f) -> np.ndarray:
    """The sign change of ``f`` on the true curve between samples ``j`` and ``j + 1``
    (cyclic; samples from :func:`_sample_with_params`), by bisection on the primitive
    that carries sample ``j``."""
    n_s = len(idx)
    k = (j + 1) % n_s
    prim = contour.primitives[idx[j]]
    t0 = ts[j]
    t1 = ts[k] if (k != 0 and idx[k] == idx[j]) else 1.0
    lo, hi = t0, t1
    s0 = f(prim.points(np.array([lo])))[0] < 0
    for _ in range(_CROSSING_ROUNDS):
        tt = np.linspace(lo, hi, _CROSSING_SPLIT + 1)
        flip = np.flatnonzero((f(prim.points(tt)) < 0) != s0)
        if len(flip) == 0:
            break
        k = int(flip[0])
        lo, hi = tt[k - 1], tt[k]
    return prim.points(np.array([0.5 * (lo + hi)]))[0]


def _cyclic_run(mask: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Indices of the cyclic run of True, and the neighbours before and after it."""
    n = len(mask)
    first_true = np.flatnonzero(mask & ~np.roll(mask, 1))
    if len(first_true) != 1:
        raise ValueError("hole light region is not a single arc (non-convex hole?)")
    s0 = int(first_true[0])
    m = int(np.argmin(np.roll(mask, -s0)))  # run length
    ids = (s0 + np.arange(m)) % n
    return ids, (s0 - 1) % n, (s0 + m) % n


def _layer(polys: list[np.ndarray], shape: tuple[int, int], sign: float, sigma_px: float,
           window: tuple[int, int, int, int]) -> np.ndarray:
    """One coverage layer over ``window = (r0, r1, c0, c1)`` of the image."""
    r0, r1, c0, c1 = window
    shift = np.array([c0, r0], dtype=np.float64)
    moved = [p - shift for p in polys]
    return psf_coverage(moved, (r1 - r0, c1 - c0), sigma_px, sign).astype(np.float32)


_CLIPPER_SCALE = float(2**24)  # px -> Clipper's integer grid (6e-8 px)


def _union_outline(poly_px: np.ndarray, sign: float) -> list[np.ndarray]:
    """The boundary of the region where a self-overlapping closed curve has non-zero
    winding (Clipper's SimplifyPolygon, non-zero fill), oriented like ``sign``."""
    import pyclipper

    pts = np.rint(poly_px * _CLIPPER_SCALE).astype(np.int64)
    out = pyclipper.SimplifyPolygon(pts.tolist(), pyclipper.PFT_NONZERO)
    res = []
    for q in out:
        a = np.asarray(q, dtype=np.float64) / _CLIPPER_SCALE
        if len(a) >= 3:
            res.append(a if sign > 0 else a[::-1].copy())
    return res


@dataclass(frozen=True)
class PartLayers:
    """Pixel coverages over the window ``rows × cols`` of the image (zero outside):
    ``dark`` (any part of the solid on the ray, in [0, 1]) and ``top`` (the top face);
    the wall is ``dark − top``. Without blur they are exact pixel-area coverages; with
    ``sigma_px`` the exact coverages convolved with the PSF and the pixel box."""

    dark: np.ndarray
    top: np.ndarray
    rows: slice
    cols: slice
    shape: tuple[int, int]

    @property
    def wall(self) -> np.ndarray:
        return self.dark - self.top

    def full(self, name: str) -> np.ndarray:
        """A layer (``dark``, ``top`` or ``wall``) as a full-image float64 array."""
        out = np.zeros(self.shape)
        out[self.rows, self.cols] = getattr(self, name)
        return out


def part_layers(
    camera: CameraModel, plane: PlanePose, part: Part, shape: tuple[int, int] | None = None, sigma_px: float = 0.0
) -> PartLayers:
    """Coverage layers of ``part`` (in the plane frame, thickness ``part.thickness_mm``):
    exact pixel-area coverage, or with ``sigma_px >= 0.3`` the exact coverage convolved
    with the Gaussian PSF and the pixel box (:func:`.raster.blurred_coverage`)."""
    if shape is None:
        shape = (camera.image_size[1], camera.image_size[0])
    T = float(part.thickness_mm)
    H = plane.camera_height_mm
    if T >= H:
        raise ValueError(f"part thickness {T} mm reaches the camera (height {H:.1f} mm)")
    gsd = mm_per_px_at_nadir(camera, plane)
    step, sag = OUTLINE_STEP_PX * gsd, OUTLINE_SAGITTA_PX * gsd
    nadir = plane.nadir_plane_xy()
    line_step = _safe_line_step(camera, plane, part, (0.0, T) if T > 0 else (0.0,), gsd)
    dark_polys, top_polys = [], []
    for xy, h in _silhouette_curves(part, nadir, T, H, step, sag, line_step):
        dark_polys.append(project_plane_points(camera, plane, xy, h))
    if T > 0:
        for _, _, contour in part.contours():
            xt = contour.sample(step, sag, line_step)
            top_polys.append(project_plane_points(camera, plane, xt, T))
    # the window: the silhouette's bounding box grown by the kernel's reach
    allp = dark_polys[0]
    reach = int(math.ceil(5.0 * sigma_px + 1.0)) + 2
    Hs, Ws = int(shape[0]), int(shape[1])
    c0 = int(np.clip(math.floor(allp[:, 0].min()) - reach, 0, Ws))
    c1 = int(np.clip(math.ceil(allp[:, 0].max()) + reach + 1, 0, Ws))
    r0 = int(np.clip(math.floor(allp[:, 1].min()) - reach, 0, Hs))
    r1 = int(np.clip(math.ceil(allp[:, 1].max()) + reach + 1, 0, Hs))
    window = (r0, max(r1, r0), c0, max(c1, c0))
    # orientation: the outer contour is counter-clockwise in the plane frame
    sign = 1.0 if shoelace_area(dark_polys[0]) > 0 else -1.0
    if r1 <= r0 or c1 <= c0:
        z = np.zeros((0, 0), np.float32)
        return PartLayers(z, z, slice(0, 0), slice(0, 0), (Hs, Ws))
    if T > 0 and not part.outer.is_convex():
        # a non-convex outline's psi can overlap itself near concave corners (winding 2):
        # replace it by the outline of its non-zero region (holes are exact already)
        dark_polys = _union_outline(dark_polys[0], sign) + dark_polys[1:]
    if T > 0:
        for hole in part.holes:
            if _needs_swept_light(hole):
                dark_polys += _swept_hole_light(camera, plane, hole, T, step, sag, sign)
    dark = _layer(dark_polys, shape, sign, sigma_px, window)
    if T > 0:
        top = _layer(top_polys, shape, sign, sigma_px, window)
        np.minimum(top, dark, out=top)
    else:
        top = dark
    return PartLayers(dark, top, slice(r0, r1), slice(c0, c1), (Hs, Ws))


# -- truth -------------------------------------------------------------------------------


@dataclass(frozen=True)
class EllipseTruth(Record):
    """Ellipse fitted (exactly, for a pinhole) to a projected circle, px."""

    center_px: tuple[float, float]
    semi_axes_px: tuple[float, float]
    angle_deg: float


@dataclass(frozen=True)
class CircleTruth(Record):
    """A round hole: plane-frame centre and diameter; the projections of its 3-D centre
    at the top (z = T) and bottom (z = 0), and the ellipses of both edge circles."""

    name: str
    center_mm: tuple[float, float]
    diameter_mm: float
    center_top_px: tuple[float, float]
    center_bottom_px: tuple[float, float]
    ellipse_top: EllipseTruth
    ellipse_bottom: EllipseTruth
    distance_from_nadir_mm: float
    # the least-squares circle of the real edge without its defects (= the nominal for
    # a plain circle; lobes make it differ at second order) and its roundness (max −
    # min radius about that centre); and of the edge with its burrs and nicks
    ls_center_mm: tuple[float, float] | None = None
    ls_diameter_mm: float | None = None
    roundness_mm: float = 0.0
    ls_all_center_mm: tuple[float, float] | None = None
    ls_all_diameter_mm: float | None = None


@dataclass(frozen=True)
class SlotTruth(Record):
    name: str
    center_mm: tuple[float, float]
    length_mm: float
    width_mm: float
    angle_deg: float
    center_top_px: tuple[float, float]
    center_bottom_px: tuple[float, float]


@dataclass(frozen=True)
class RectTruth(SlotTruth):
    """A rectangular cut-out: a slot's fields and its corners' radius."""

    corner_radius_mm: float = 0.0


@dataclass(frozen=True)
class DefectTruth(Record):
    """An edge defect (burr, nick): where (its centre on the nominal edge, in mm and
    projected at z = 0 and z = T) and how big (depth along the edge's normal, width
    along the edge; in px at the nadir's scale)."""

    kind: str
    contour: str
    center_mm: tuple[float, float]
    depth_mm: float
    width_mm: float
    center_bottom_px: tuple[float, float]
    center_top_px: tuple[float, float]
    depth_px: float
    width_px: float


@dataclass(frozen=True)
class DustTruth(Record):
    """A dust speck: where (mm, and px at its height), how big (equivalent diameter),
    its grey, and ``gap_mm``: its clearance from the part's nearest edge at z = 0
    (negative: it overlaps the part's outline or lies on the part)."""

    on: str
    center_mm: tuple[float, float]
    diameter_mm: float
    grey: float
    center_px: tuple[float, float]
    diameter_px: float
    gap_mm: float


@dataclass(frozen=True)
class LineTruth(Record):
    """A straight segment of the outer contour (named or not)."""

    name: str
    p1_mm: tuple[float, float]
    p2_mm: tuple[float, float]
    p1_top_px: tuple[float, float]
    p2_top_px: tuple[float, float]
    p1_bottom_px: tuple[float, float]
    p2_bottom_px: tuple[float, float]


@dataclass(frozen=True)
class ArcTruth(Record):
    """An arc of the outer contour (a fillet); angles in degrees, plane frame."""

    contour_id: str
    center_mm: tuple[float, float]
    radius_mm: float
    start_deg: float
    sweep_deg: float
    center_top_px: tuple[float, float]
    center_bottom_px: tuple[float, float]


@dataclass(frozen=True)
class ContourTruth(Record):
    """A contour's upper edge (z = T) and lower edge (z = 0) in px, and the silhouette
    boundary ψ (what bounds the backlight), each thinned to at most 2000 points."""

    id: str
    kind: str
    top_px: tuple[tuple[float, float], ...]
    bottom_px: tuple[tuple[float, float], ...]
    silhouette_px: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class PartTruth(Record):
    """Everything known about a rendered part image."""

    part: dict
    thickness_mm: float
    image_size: tuple[int, int]
    camera_matrix: tuple[tuple[float, float, float], ...]
    dist_coeffs: tuple[float, ...]
    plane_rvec: tuple[float, float, float]
    plane_tvec: tuple[float, float, float]
    camera_height_mm: float
    nadir_mm: tuple[float, float]
    nadir_px: tuple[float, float]
    mm_per_px: float
    circles: tuple[CircleTruth, ...]
    slots: tuple[SlotTruth, ...]
    lines: tuple[LineTruth, ...]
    arcs: tuple[ArcTruth, ...]
    contours: tuple[ContourTruth, ...]
    dimensions: dict[str, float]
    greys: dict[str, float]
    sensor: dict
    seed: int | None = None
    # "dark_on_bright" (backlit) or "bright_on_dark" (front-lit: the top face is
    # brighter than the background); the background/surface description
    polarity: str = "dark_on_bright"
    lighting: dict = dataclasses.field(default_factory=dict)
    rects: tuple[RectTruth, ...] = ()
    defects: tuple[DefectTruth, ...] = ()
    dust: tuple[DustTruth, ...] = ()

    def circle(self, name: str) -> CircleTruth:
        for c in self.circles:
            if c.name == name:
                return c
        raise KeyError(name)

    def line(self, name: str) -> LineTruth:
        for ln in self.lines:
            if ln.name == name:
                return ln
        raise KeyError(name)

    def camera(self) -> CameraModel:
        return CameraModel(np.array(self.camera_matrix), np.array(self.dist_coeffs), self.image_size)

    def plane(self) -> PlanePose:
        return PlanePose(np.array(self.plane_rvec), np.array(self.plane_tvec))


def _t2(a) -> tuple[float, float]:
    a = np.asarray(a, dtype=np.float64).ravel()
    return (float(a[0]), float(a[1]))


def _thin(px: np.ndarray, n_max: int = 2000) -> tuple[tuple[float, float], ...]:
    step = max(1, int(math.ceil(len(px) / n_max)))
    return tuple((float(x), float(y)) for x, y in px[::step])


def _circle_truth(hole: CircleHole, proj, nadir: np.ndarray, gsd: float, T: float) -> CircleTruth:
    c = np.array(hole.center_mm)
    ring = CircleHole(hole.name, hole.center_mm, hole.diameter_mm).contour().sample(10 * gsd, 1e-3 * gsd)
    e_top = fit_ellipse(proj(ring, T))
    e_bot = fit_ellipse(proj(ring, 0.0))
    ls_c, ls_d, rnd = _t2(c), float(hole.diameter_mm), 0.0
    all_c, all_d = ls_c, ls_d
    if isinstance(hole, RoundHole) and not hole.is_plain:
        ls_c, ls_d, rnd = hole.ls_circle(with_defects=False)
        all_c, all_d, _ = hole.ls_circle(with_defects=True) if hole.defects else (ls_c, ls_d, rnd)
    return CircleTruth(hole.name, _t2(c), float(hole.diameter_mm), _t2(proj(c, T)), _t2(proj(c, 0.0)),
                       EllipseTruth(*e_top), EllipseTruth(*e_bot), float(np.hypot(*(c - nadir))),
                       ls_c, ls_d, rnd, all_c, all_d)


def _hole_truths(part: Part, proj, nadir: np.ndarray, gsd: float, T: float):
    """(circles, slots, rects): the truth of each hole, by its kind."""
    circles, slots, rects = [], [], []
    for hole in part.holes:
        c = np.array(hole.center_mm)
        if isinstance(hole, CircleHole):
            circles.append(_circle_truth(hole, proj, nadir, gsd, T))
        elif isinstance(hole, RectHole):
            rects.append(RectTruth(hole.name, _t2(c), hole.length_mm, hole.width_mm, hole.angle_deg,
                                   _t2(proj(c, T)), _t2(proj(c, 0.0)), corner_radius_mm=hole.corner_radius_mm))
        elif isinstance(hole, SlotHole):
            slots.append(
                SlotTruth(hole.name, _t2(c), hole.length_mm, hole.width_mm, hole.angle_deg, _t2(proj(c, T)), _t2(proj(c, 0.0)))
            )
    return circles, slots, rects


def _outline_truths(part: Part, proj, T: float) -> tuple[list[LineTruth], list[ArcTruth]]:
    """The outer contour's straight segments (named where the part names them) and arcs."""
    names = {v: k for k, v in part.lines.items()}
    lines, arcs = [], []
    for i, prim in enumerate(part.outer.primitives):
        if isinstance(prim, Line):
            ends = np.array([prim.p0, prim.p1])
            top, bot = proj(ends, T), proj(ends, 0.0)
            lines.append(
                LineTruth(names.get(i, f"outer_{i}"), prim.p0, prim.p1, _t2(top[0]), _t2(top[1]), _t2(bot[0]), _t2(bot[1]))
            )
        elif isinstance(prim, Arc):
            arcs.append(ArcTruth("outer", prim.center, prim.radius, math.degrees(prim.start_rad), math.degrees(prim.sweep_rad),
                                 _t2(proj(prim.center, T)), _t2(proj(prim.center, 0.0))))
    return lines, arcs


def _silhouette_truth(camera: CameraModel, plane: PlanePose, part: Part, cid, kind: str, contour: Contour,
                      nadir: np.ndarray, gsd: float, T: float) -> np.ndarray:
    """The silhouette boundary ψ of one contour in px (what bounds the backlight)."""
    sil = None
    if kind == "hole" and T > 0 and _needs_swept_light(part.hole(cid)):
        light = _swept_hole_light(camera, plane, part.hole(cid), T, 0.5 * gsd, 1e-3 * gsd, 1.0)
        sil = max(light, key=lambda q: abs(shoelace_area(q))) if light else np.zeros((0, 2))
    elif kind == "hole" and T > 0 and hasattr(part.hole(cid), "signed_distance"):
        try:
            light = _hole_light_3d(part.hole(cid), nadir, T, plane.camera_height_mm, 0.5 * gsd, 1e-3 * gsd)
            sil = project_plane_points(camera, plane, *light) if light is not None else np.zeros((0, 2))
        except ValueError:
            sil = None
    if sil is None:
        xs, hs = _sample_contour_3d(contour, nadir, T, 0.5 * gsd, 1e-3 * gsd)
        sil = project_plane_points(camera, plane, xs, hs)
        if kind == "outer" and T > 0 and not contour.is_convex():
            sign = 1.0 if shoelace_area(sil) > 0 else -1.0
            sil = max(_union_outline(sil, sign), key=lambda q: abs(shoelace_area(q)))
    return sil


def part_truth(
    camera: CameraModel,
    plane: PlanePose,
    part: Part,
    *,
    greys: dict[str, float] | None = None,
    sensor: Sensor | None = None,
    seed: int | None = None,
) -> PartTruth:
    """The truth record of ``part`` seen by ``camera`` over ``plane``."""
    T = float(part.thickness_mm)
    proj = lambda xy, h: project_plane_points(camera, plane, np.asarray(xy, dtype=np.float64).reshape(-1, 2), h)  # noqa: E731
    nadir = plane.nadir_plane_xy()
    gsd = mm_per_px_at_nadir(camera, plane)
    circles, slots, rects = _hole_truths(part, proj, nadir, gsd, T)
    lines, arcs = _outline_truths(part, proj, T)
    contours = []
    for cid, kind, contour in part.contours():
        xy = contour.sample(0.5 * gsd, 1e-3 * gsd)
        sil = _silhouette_truth(camera, plane, part, cid, kind, contour, nadir, gsd, T)
        contours.append(ContourTruth(cid, kind, _thin(proj(xy, T)), _thin(proj(xy, 0.0)), _thin(sil)))
    defects = tuple(
        DefectTruth(d.kind, d.contour, d.center_mm, d.depth_mm, d.width_mm, _t2(proj(d.center_mm, 0.0)),
                    _t2(proj(d.center_mm, T)), d.depth_mm / gsd, d.width_mm / gsd)
        for d in part.all_defects()
    )
    return PartTruth(
        part=part.to_dict(),
        thickness_mm=T,
        image_size=camera.image_size,
        camera_matrix=tuple(tuple(float(v) for v in row) for row in camera.camera_matrix),
        dist_coeffs=tuple(float(v) for v in camera.dist_coeffs),
        plane_rvec=tuple(float(v) for v in plane.rvec),
        plane_tvec=tuple(float(v) for v in plane.tvec),
        camera_height_mm=plane.camera_height_mm,
        nadir_mm=_t2(nadir),
        nadir_px=_t2(proj(nadir, 0.0)),
        mm_per_px=gsd,
        circles=tuple(circles),
        slots=tuple(slots),
        lines=tuple(lines),
        arcs=tuple(arcs),
        contours=tuple(contours),
        dimensions=part.dimension_values(),
        greys=dict(greys or {}),
        sensor=sensor.to_dict() if sensor is not None else {},
        seed=seed,
        rects=tuple(rects),
        defects=defects,
    )


def compose(radiance: np.ndarray, layers: PartLayers, wall_grey: float, top_grey: float,
            surface_field: float | None = None) -> None:
    """In place: ``L = L_b (1 − dark) + wall (dark − top) + top_grey · top``.

    ``surface_field``: the background's centre level when the surfaces are lit by the
    same field (front light): the surface greys are then scaled by ``L_b / level``."""
    win = radiance[layers.rows, layers.cols]
    dark, top = layers.dark, layers.top
    rel = None if surface_field is None else win / np.float32(surface_field)
    win *= 1.0 - dark
    if rel is None:
        win += np.float32(wall_grey) * (dark - top)
        win += np.float32(top_grey) * top
    else:
        win += rel * (np.float32(wall_grey) * (dark - top) + np.float32(top_grey) * top)


def _dust_coverage(camera: CameraModel, plane: PlanePose, d: Dust, height: float, shape: tuple[int, int],
                   sigma_px: float):
    """Exact (blurred) coverage of a speck at ``height``: ``(cov, rows, cols)``."""
    gsd = mm_per_px_at_nadir(camera, plane)
    px = project_plane_points(camera, plane, d.outline(OUTLINE_STEP_PX * gsd, OUTLINE_SAGITTA_PX * gsd), height)
    cov, (r0, c0) = coverage_window([orient(px, True)], shape, sigma_px if sigma_px >= 0.3 else 0.0)
    if sigma_px and sigma_px < 0.3 and cov.size:
        cov = gaussian_blur(cov.astype(np.float32), sigma_px)
    np.clip(cov, 0.0, 1.0, out=cov)
    return cov.astype(np.float32), slice(r0, r0 + cov.shape[0]), slice(c0, c0 + cov.shape[1])


def _apply_dust(radiance: np.ndarray, cov: np.ndarray, rows: slice, cols: slice, grey: float,
                rel: np.ndarray | None) -> None:
    """In place: ``L ← L (1 − c) + grey · c`` (grey scaled by the relative light field
    ``rel`` under a front light)."""
    if cov.size == 0:
        return
    win = radiance[rows, cols]
    g = np.float32(grey) if rel is None else np.float32(grey) * rel[rows, cols]
    win *= 1.0 - cov
    win += g * cov


def _dust_truth(camera: CameraModel, plane: PlanePose, d: Dust, parts: Sequence[Part]) -> DustTruth:
    """Where a speck is, and its clearance from the nearest part edge at z = 0."""
    gsd = mm_per_px_at_nadir(camera, plane)
    c = np.array(d.center_mm)
    gap = math.inf
    for part in parts:
        dist = min(float(np.hypot(*(contour.sample(0.05 * gsd, 1e-3 * gsd) - c).T).min())
                   for _, _, contour in part.contours())
        inside = bool(part.contains(c[None])[0])
        gap = min(gap, (-dist if inside else dist) - 0.5 * d.diameter_mm)
    height = 0.0 if d.on == "glass" else max((float(p.thickness_mm) for p in parts), default=0.0)
    return DustTruth(d.on, d.center_mm, d.diameter_mm, d.grey,
                     _t2(project_plane_points(camera, plane, c[None], height)), d.diameter_mm / gsd, gap)


@dataclass(frozen=True)
class SceneTruth(Record):
    """The truth of an image with several parts (each its own :class:`PartTruth`, in
    the order given) and the dust specks on the glass or on the parts."""

    parts: tuple[PartTruth, ...]
    dust: tuple[DustTruth, ...]
    image_size: tuple[int, int]
    polarity: str
    lighting: dict
    seed: int | None = None


def _check_separate(parts: Sequence[Part]) -> None:
    for i, a in enumerate(parts):
        ra = a.outer.sample(max(a.outer.length / 512, 1e-3), 1e-3)
        for j, b in enumerate(parts):
            if i != j and np.any(b.contains(ra)):
                raise ValueError(f"parts {i} ({a.name}) and {j} ({b.name}) overlap; place them apart")


def _render(camera, plane, parts, sensor, backlight, greys, dust, seed):
    shape = (camera.image_size[1], camera.image_size[0])
    radiance = backlight.field(shape)
    rel = radiance / np.float32(backlight.level) if greys.lit_by_field else None
    for d in dust:
        if d.on == "glass":  # under the parts: the background changes before they are composed
            _apply_dust(radiance, *_dust_coverage(camera, plane, d, 0.0, shape, sensor.blur_sigma_px), d.grey, rel)
    for part in parts:
        layers = part_layers(camera, plane, part, shape, sigma_px=sensor.blur_sigma_px)
        if rel is None:
            compose(radiance, layers, greys.wall, greys.top)
        else:
            # the surfaces follow the light field, not the (dusty) background under them
            win = radiance[layers.rows, layers.cols]
            win *= 1.0 - layers.dark
            win += rel[layers.rows, layers.cols] * (np.float32(greys.wall) * layers.wall + np.float32(greys.top) * layers.top)
    top_h = max((float(p.thickness_mm) for p in parts), default=0.0)
    for d in dust:
        if d.on == "part":
            _apply_dust(radiance, *_dust_coverage(camera, plane, d, top_h, shape, sensor.blur_sigma_px), d.grey, rel)
    # the PSF is already in the layers (the backlight is smooth: blurring it is a no-op
    # to ~1e-5)
    return expose(radiance, dataclasses.replace(sensor, blur_sigma_px=0.0), seed)


def _lighting_truth(backlight: Backlight, greys: SurfaceGreys) -> tuple[str, dict]:
    polarity = "bright_on_dark" if greys.top > backlight.level else "dark_on_bright"
    return polarity, {"background": to_jsonable(dataclasses.asdict(backlight)), "top": greys.top, "wall": greys.wall,
                      "lit_by_field": greys.lit_by_field}


def render_part(
    camera: CameraModel,
    plane: PlanePose,
    part: Part,
    *,
    sensor: Sensor = Sensor(),
    backlight: Backlight = Backlight(),
    greys: SurfaceGreys = SurfaceGreys(),
    dust: Sequence[Dust] = (),
    seed: int | None = None,
    with_truth: bool = True,
) -> tuple[np.ndarray, PartTruth | None]:
    """Render a backlit (or front-lit, see :mod:`.lighting`) image of ``part`` (placed
    in the plane frame), with optional dust specks (:class:`.defects.Dust`), and its
    truth.

    Returns ``(image, truth)``; the image is uint8 (8-bit) or uint16 (12/16-bit).
    """
    image = _render(camera, plane, [part], sensor, backlight, greys, dust, seed)
    truth = None
    if with_truth:
        truth = part_truth(
            camera,
            plane,
            part,
            greys={"backlight": backlight.level, "wall": greys.wall, "top": greys.top},
            sensor=sensor,
            seed=seed,
        )
        polarity, lit = _lighting_truth(backlight, greys)
        truth = dataclasses.replace(truth, polarity=polarity, lighting=lit,
                                    dust=tuple(_dust_truth(camera, plane, d, [part]) for d in dust))
    return image, truth


def render_parts(
    camera: CameraModel,
    plane: PlanePose,
    parts: Sequence[Part],
    *,
    sensor: Sensor = Sensor(),
    backlight: Backlight = Backlight(),
    greys: SurfaceGreys = SurfaceGreys(),
    dust: Sequence[Dust] = (),
    seed: int | None = None,
    with_truth: bool = True,
) -> tuple[np.ndarray, SceneTruth | None]:
    """Several separate parts (placed in the plane frame; their cross-sections must not
    overlap) in one image, each with its own truth. Each part is composed over what is
    already there, exact while their blurred silhouettes do not share pixels."""
    parts = list(parts)
    if not parts:
        raise ValueError("render_parts needs at least one part")
    _check_separate(parts)
    image = _render(camera, plane, parts, sensor, backlight, greys, dust, seed)
    if not with_truth:
        return image, None
    polarity, lit = _lighting_truth(backlight, greys)
    truths = []
    for part in parts:
        t = part_truth(camera, plane, part, greys={"backlight": backlight.level, "wall": greys.wall, "top": greys.top},
                       sensor=sensor, seed=seed)
        truths.append(dataclasses.replace(t, polarity=polarity, lighting=lit))
    return image, SceneTruth(tuple(truths), tuple(_dust_truth(camera, plane, d, parts) for d in dust),
                             camera.image_size, polarity, lit, seed)
