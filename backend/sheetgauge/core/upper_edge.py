"""Upper and lower edges of a thick part ([Geng2016] sec. 4.1, and beyond).

Geometry.  A part of thickness ``T`` lies on the measurement plane with vertical walls.
Seen from the projection centre, a wall is visible where it faces the camera's nadir:
the far side of a hole (as seen from the nadir), and the near side of an outer contour
when the nadir lies outside the part.  There the bright backlight ends at the *lower*
edge (z = 0) and the image shows a crescent of wall before the *upper* edge (z = T);
everywhere else the upper edge hides the lower one and is the only edge.
``predict_wall_offset`` gives, per contour point, the normal offset in px from the
lower to the upper edge: > 0 where the wall is visible, < 0 where it is hidden.

The method (``"per_point"``; the paper's distance-mean method, eqs. 9–12, which
moves the whole threshold contour by one mean offset and is wrong on the wall side of
every hole, is kept as a baseline in ``benchmarks/reference/distance_mean.py``):

* ``"per_point"`` (default): the geometry decides which edge each point is ([Geng2016]
  sec. 4: every visible boundary point images either the top edge, z = T, or the
  bottom edge, z = 0).  From the camera, the plane and T, ``predict_wall_offset`` (then
  ``wall_offsets_from_contour``, exact) gives each point's crescent width Δ: where
  Δ <= 0 the wall is hidden and the boundary of the backlight is the upper edge; where
  Δ > 0 the wall faces the camera and the boundary is the lower edge, with the upper
  edge Δ further into the material.  Every point gets a 1-D edge-profile model fitted
  across the edge from the raw pixels: a blurred step
  ``I(s) = D + (B - D) Φ(-(s - s0)/σ)`` where the wall is hidden, a blurred double step
  ``I(s) = D + (G - D) Φ(-(s - s0 - Δ)/σ) + (B - G) Φ(-(s - s0)/σ)`` where it is seen
  (B backlight, G wall, D top face).  Nothing is assumed about G: its share
  ``w = (G - D)/(B - D)`` is fitted once per image by pooled least squares over the
  widest crescents, anywhere from a black wall (w < 0, darker than the top) through a
  wall as dark as the top (w = 0, the far side's upper edge invisible: the geometry
  places it) to a bright wall (w up to ``WALL_SHARE_MAX``).  The pipeline then converts
  each point at its own height (lower edge at z = 0, upper edge at z = T) and fits one
  cylinder (circle, line, arc) in the plane to all of them.

A blurred curved edge reads ``σ² κ / 2`` toward its centre of curvature (docs/measured-facts.md);
``curvature_correction`` moves points back by that amount with σ from the fits.

Pixel coordinates follow ``core.camera`` (origin at the centre of the top-left pixel).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel, PlanePose, backproject_to_plane, project_plane_points
from .fitting import median, row_norms

__all__ = [
    "ProfileFit",
    "contour_frame",
    "predict_wall_offset",
    "wall_offsets_from_contour",
    "crescent_scale",
    "fit_edge_profiles",
    "curvature_correction",
    "METHODS",
]

METHODS = ("per_point",)

# The wall's grey G enters the double-step model through its share of the backlight
# step, w = (G - D) / (B - D) (D top face, B backlight).  Nothing is assumed about its
# sign: a wall may be darker than the top (w < 0, down to the sensor's black, G = 0),
# as dark (w = 0: the far side's upper edge leaves no trace, the geometry places it) or
# brighter (w > 0).
WALL_SHARE_MAX = 0.6
"""Largest wall share searched.  A single visible step fits two ways: the lower edge
with a wall as dark as the top (w = 0), or the upper edge with a wall as bright as the
backlight (w = 1), Δ further in.  An opaque wall lit by the room is never nearly as bright
as a backlight seen through the glass (the simulator's bright wall is w = 0.27, polished
laser cuts under room light measured here up to about 0.4), so the search stops at 0.6:
the boundary of the backlit region is the lower edge where the wall faces the camera."""

WALL_CONTRAST_MIN = 0.12
"""|w| below which the wall is not seen against the top face (at the simulator's noise,
w is known to about ±0.02 from the pooled fit): the crescent's width cannot be read from
the image, so the thickness check says "not checkable" instead of guessing a width."""

WALL_SEEN_PX = 0.005
"""Crescent width (px) above which the wall is taken as seen and the boundary as the
lower edge (converted at z = 0): below it the two edges are within 0.005 px (1.5 µm at
0.3 mm/px).  A hole round the nadir has crescents of a few hundredths of a px all round
at T = 1 mm: taken as upper edges (a 0.05 px threshold) it read 0.007 mm small."""

DOUBLE_STEP_MIN_PX = 0.05
"""Crescent width (px) above which the profile is fitted as a double step: below it the
wall's term (w Δ of the step) is within the edge noise and a single step is fitted (its
edge is the lower edge to w Δ < 0.03 px; fitting the double step there, with the pooled
wall grey of far wider crescents and the blur of fewer single-step points, measured
worse at T = 1 mm: up to 0.004 mm on diameters instead of 0.002)."""

WALL_SEARCH_GRID = (10, 5)
"""Pooled wall-share search: coarse samples over [w_min, WALL_SHARE_MAX], then a fine
grid of 5 around the coarse minimum (the residual is smooth in w: a parabola fits)."""


def wall_share_range(dark: float, bright: float, share_max: float = WALL_SHARE_MAX) -> tuple[float, float]:
    """The wall shares w searched: from a black wall (G = 0) to ``share_max``."""
    c = max(float(bright) - float(dark), 1e-6)
    return min(-max(float(dark), 0.0) / c, -WALL_CONTRAST_MIN), float(share_max)
_INV_SQRT2PI = float(1.0 / np.sqrt(2.0 * np.pi))  # a Python float: keeps float32 arrays float32 (NEP 50)


def _smooth_closed(P: np.ndarray, sigma_pts: float) -> np.ndarray:
    """Circular Gaussian smoothing of a closed polyline (FFT, vectorised)."""
    n = len(P)
    if n < 5 or sigma_pts <= 0:
        return P.copy()
    f = np.fft.rfftfreq(n)
    g = np.exp(-2.0 * (np.pi * f * sigma_pts) ** 2)
    return np.fft.irfft(np.fft.rfft(P, axis=0) * g[:, None], n=n, axis=0)


def _roll_rows(a: np.ndarray, shift: int) -> np.ndarray:
    """``np.roll(a, shift, axis=0)`` (the same rows, copied), without its generic
    machinery (which costs more than the copy on a hole's hundred points)."""
    n = len(a)
    s = shift % n if n else 0
    if not s:
        return a.copy()
    return np.concatenate([a[-s:], a[:-s]])


def contour_frame(
    points: np.ndarray, image: np.ndarray | None = None, *, smooth: float = 2.0, k: int = 2, curv_smooth: float = 5.0
):
    """Unit tangent ``t`` and unit normal ``m`` pointing into the dark side (the
    material) for a closed contour, and its signed curvature ``kappa_m`` (1/px,
    positive where the centre of curvature lies on the material side).

    The normal's sign is chosen once per contour from the image (dark side).
    """
    P = np.asarray(points, dtype=np.float64)
    S = _smooth_closed(P, smooth)
    d = _roll_rows(S, -k) - _roll_rows(S, k)
    t = d / np.maximum(row_norms(d)[:, None], 1e-12)
    m = np.column_stack([-t[:, 1], t[:, 0]])
    if image is not None and len(P):
        a = _sample_nearest(image, P + 1.5 * m)
        b = _sample_nearest(image, P - 1.5 * m)
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.any() and median(a[ok] - b[ok]) > 0:  # +m is brighter: flip
            m = -m
            t = -t
    # curvature vector from a wider stencil
    kk = max(3 * k, 4)
    S2 = _smooth_closed(P, curv_smooth)
    fwd, bwd = _roll_rows(S2, -kk), _roll_rows(S2, kk)
    ds = 0.5 * (row_norms(fwd - S2) + row_norms(S2 - bwd))
    curv = (fwd - 2 * S2 + bwd) / np.maximum(ds, 1e-9)[:, None] ** 2
    kappa_m = np.einsum("ij,ij->i", curv, m)
    return t, m, kappa_m


def _sample_nearest(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    ix = np.rint(xy[:, 0]).astype(np.int64)
    iy = np.rint(xy[:, 1]).astype(np.int64)
    ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    out = np.full(len(xy), np.nan)
    out[ok] = image[iy[ok], ix[ok]]
    return out


def predict_wall_offset(
    camera: CameraModel,
    plane: PlanePose,
    points_px: np.ndarray,
    m_px: np.ndarray,
    thickness_mm: float,
    kappa_m: np.ndarray | None = None,
    xy0: np.ndarray | None = None,
) -> np.ndarray:
    """Signed normal offset (px, along the material normal ``m``) from the lower to the
    upper edge of a vertical wall at each image point: > 0 where the wall faces the
    nadir and is visible, < 0 where the upper edge hides it.

    The upper edge near a point is the lower edge shifted by ``v`` (the image motion of
    the point lifted by T).  On a curved contour (signed curvature ``kappa_m``, positive
    with the centre on the material side) the shifted curve crosses the normal at
    ``s = (2a + κ|v|²) / (1 + κa + sqrt(1 + κ²(a² - |v|²)))`` with ``a = v·m`` (exact
    for a circle); without the curvature term a tangential shift of a small hole's
    crescent would be missed by ``|v_t|² / 2R``.  ``xy0``: the points' plane positions
    at height 0, if already known.
    """
    q = np.asarray(points_px, dtype=np.float64)
    if thickness_mm == 0 or len(q) == 0:
        return np.zeros(len(q))
    X0 = backproject_to_plane(camera, plane, q, 0.0) if xy0 is None else np.asarray(xy0, dtype=np.float64)
    v = project_plane_points(camera, plane, X0, thickness_mm) - q
    a = np.einsum("ij,ij->i", v, m_px)
    if kappa_m is None:
        return a
    k = np.asarray(kappa_m, dtype=np.float64)
    v2 = np.einsum("ij,ij->i", v, v)
    root = np.sqrt(np.maximum(1.0 + k * k * (a * a - v2), 0.0))
    return (2 * a + k * v2) / (1 + k * a + root)


def _ray_polyline_rows(P, m, C, window, idx, start=None, length=None):
    """:func:`_ray_polyline_chunk` over all rows (in row chunks on both cores)."""
    return _map_rows(_ray_polyline_chunk, len(P), (P, m, idx, start, length), const=(C, window))[0]


def _ray_polyline_chunk(P, m, idx, start, length, C, window):
    """Signed offset s along m where the line ``P_i + s m_i`` crosses the closed
    polyline(s) ``C``, searching segments ``i-window .. i+window`` of the point's own
    contour (``start``/``length`` per row: where it begins in ``C`` and its length; None:
    one contour, all of ``C``); the crossing nearest to P_i; NaN if none.  ``idx``: the
    rows' indices in ``C``."""
    k = np.arange(-window, window + 1)
    if start is None:
        n = len(C)
        i0 = (idx[:, None] + k[None, :]) % n
        i1 = (i0 + 1) % n
    else:
        st, ln = start[:, None], length[:, None]
        loc = (idx[:, None] - st) + k[None, :]
        i0 = st + loc % ln
        i1 = st + (loc + 1) % ln
    A = C[i0]
    B = C[i1]
    e = B - A
    mx, my = m[:, 0:1], m[:, 1:2]
    det = -mx * e[..., 1] + my * e[..., 0]
    rx = A[..., 0] - P[:, 0:1]
    ry = A[..., 1] - P[:, 1:2]
    with np.errstate(divide="ignore", invalid="ignore"):
        sv = (-rx * e[..., 1] + ry * e[..., 0]) / det
        u = (mx * ry - my * rx) / det
    ok = (u >= -1e-9) & (u <= 1 + 1e-9) & np.isfinite(sv)
    sv = np.where(ok, sv, np.inf)
    j = np.argmin(np.abs(sv), axis=1)
    out = sv[np.arange(len(P)), j]
    return (np.where(np.isfinite(out), out, np.nan),)


def wall_offsets_from_contour(
    camera: CameraModel,
    plane: PlanePose,
    points_px: np.ndarray,
    m_px: np.ndarray,
    xy_mm: np.ndarray,
    thickness_mm: float,
    window: int = 12,
    only: np.ndarray | None = None,
    label: np.ndarray | None = None,
) -> np.ndarray:
    """Exact crescent widths from a first estimate of the contour on the plane.

    With vertical walls the upper edge is the plane contour ``xy`` seen at height T and
    the lower edge the same contour at height 0; both are projected, and the normal
    line of every point is intersected with both curves: ``Δ = s_upper - s_lower``
    (> 0 where the wall is visible).  Unlike :func:`predict_wall_offset` this needs no
    local curvature, so it holds near the ends of a small hole's crescent.
    ``xy_mm`` (N, 2) must be ordered like ``points_px`` (NaN rows are interpolated).
    ``only`` (N,) bool: compute these points only (NaN elsewhere).  ``label`` (N,): the
    closed contour of each point, when the points are several contours concatenated in
    order (all of them in one vectorised pass); None: one contour.
    """
    P = np.asarray(points_px, dtype=np.float64)
    X = np.asarray(xy_mm, dtype=np.float64).copy()
    n = len(P)
    if label is None:
        lab = np.zeros(n, dtype=np.int64)
    else:
        lab = np.asarray(label)
    # contour c holds rows starts[c] .. starts[c] + lengths[c] - 1
    cuts = np.flatnonzero(np.diff(lab)) + 1
    starts = np.concatenate([[0], cuts]).astype(np.int64)
    lengths = np.diff(np.concatenate([starts, [n]])).astype(np.int64)
    bad = ~np.isfinite(X).all(axis=1)
    keep_nan = np.zeros(n, bool)
    if bad.any():
        for c in np.unique(np.searchsorted(starts, np.flatnonzero(bad), side="right") - 1):
            sl = slice(starts[c], starts[c] + lengths[c])
            b = bad[sl]
            if b.all():
                keep_nan[sl] = True
                continue
            idx = np.arange(lengths[c])
            good = np.flatnonzero(~b)
            Xc = X[sl]
            for col in range(2):
                Xc[b, col] = np.interp(idx[b], good, Xc[good, col], period=lengths[c])
            X[sl] = Xc
    X[keep_nan] = 0.0  # a contour with no usable point: NaN below
    U = project_plane_points(camera, plane, X, thickness_mm)
    L = project_plane_points(camera, plane, X, 0.0)
    rows = np.flatnonzero(~keep_nan if only is None else (np.asarray(only, bool) & ~keep_nan))
    out = np.full(n, np.nan)
    if len(rows):
        c = np.searchsorted(starts, rows, side="right") - 1
        st, ln = starts[c], lengths[c]
        out[rows] = (_ray_polyline_rows(P[rows], m_px[rows], U, window, rows, st, ln)
                     - _ray_polyline_rows(P[rows], m_px[rows], L, window, rows, st, ln))
    return out


@dataclass(frozen=True)
class ProfileFit:
    """Per-point result of :func:`fit_edge_profiles` (arrays of length N).

    ``s0``: offset (px, along m) of the first edge from the input point: the only edge
    where ``delta == 0``, the lower edge where ``delta > 0``; ``sigma`` the blur (px);
    ``bright``, ``wall``, ``dark`` grey levels; ``rms`` the grey residual; ``ok`` the
    fit converged to a sensible edge.
    """

    s0: np.ndarray
    delta: np.ndarray
    sigma: np.ndarray
    bright: np.ndarray
    wall: np.ndarray
    dark: np.ndarray
    rms: np.ndarray
    ok: np.ndarray
    wall_share_se: float = 0.0  # standard error of the wall's share w = (G - D)/(B - D)
    wall_share: float = float("nan")  # the pooled estimate of w (NaN: no visible wall fitted)
    wall_grey: float = float("nan")  # the wall grey G used where the wall is visible


# -- rows on both cores ----------------------------------------------------------------
# Every edge profile is fitted on its own: the rows of the gathers and of the solves are
# independent, and numpy releases the GIL inside each whole-array operation, so large
# batches are cut into chunks and run in one thread per core.  A row's arithmetic does
# not depend on the chunk it is in: the results are bit for bit those of one batch.
CHUNK_ROWS = 2048
"""Rows per chunk at most: a chunk's arrays (~30 samples a row, float32) stay in the
core's cache through the dozens of passes of a solve; the chunks are as many as a
multiple of the cores, each core's thread taking its share."""

PARALLEL_MIN_ROWS = 600
"""Batches smaller than this run in the calling thread (a hand-off costs ~0.1 ms)."""


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


_POOL: ThreadPoolExecutor | None = None
_POOL_PID = -1


def _pool() -> ThreadPoolExecutor:
    """One pool per process (rebuilt in a forked child: a parent's threads do not
    survive the fork)."""
    global _POOL, _POOL_PID
    if _POOL is None or _POOL_PID != os.getpid():
        _POOL, _POOL_PID = ThreadPoolExecutor(max_workers=_cores(), thread_name_prefix="sheetgauge-rows"), os.getpid()
    return _POOL


def _row_chunks(n: int) -> list[slice]:
    cores = _cores()
    k = cores * -(-n // (CHUNK_ROWS * cores)) if (n >= PARALLEL_MIN_ROWS and cores > 1) else 1
    if k <= 1:
        return [slice(0, n)]
    cuts = np.linspace(0, n, k + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:])]


def _map_rows(fn, n: int, row_args: tuple, *, const: tuple = (), kw: dict | None = None):
    """``fn(*(a[chunk] for a in row_args), *const, **kw)`` over row chunks of ``n`` rows
    (in threads when large), the tuple results concatenated in row order."""
    kw = kw or {}
    chunks = _row_chunks(n)
    if len(chunks) == 1:
        return fn(*row_args, *const, **kw)
    futs = [_pool().submit(fn, *(None if a is None else a[c] for a in row_args), *const, **kw) for c in chunks]
    parts = [f.result() for f in futs]
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(len(parts[0])))


def _gather(image, q, m, t, s_lo, s_hi, step, lateral, kappa_m=None):
    """:func:`_gather_rows` over all points (in row chunks on both cores)."""
    ns = int(np.ceil((s_hi - s_lo).max() / step)) + 1
    return _map_rows(_gather_rows, len(q), (q, m, t, s_lo, s_hi, kappa_m), const=(image, step, lateral, ns))


def _solve(y, s, w, delta, two, sigma, G, *, search, iters, sigma_free):
    """:func:`_solve_rows` over all profiles (in row chunks on both cores)."""
    return _map_rows(_solve_rows, len(y), (y, s, w, delta, two, sigma, G),
                     kw=dict(search=search, iters=iters, sigma_free=sigma_free))


def _profile_pixels(q, m, t, s_lo, s_hi, shape, step, lateral, ns):
    """The nearest pixel of every sample of the profiles of the points ``q``: ``ns``
    steps of ``step`` along the normal ``m`` from ``s_lo``, at each ``lateral`` offset
    along ``t``. Returns ``(ix, iy, ok, inside)``: pixel indices (N, ns, lateral), which
    samples lie within ``s_hi`` and the image (same shape), which steps lie within
    ``s_hi`` (N, ns)."""
    h, w = shape
    s_nom = s_lo[:, None] + np.arange(ns)[None, :] * step  # (N, ns)
    inside = s_nom <= s_hi[:, None] + 1e-9
    L = np.asarray(lateral)[None, None, :]
    X = q[:, None, None, 0] + s_nom[:, :, None] * m[:, None, None, 0] + L * t[:, None, None, 0]
    Y = q[:, None, None, 1] + s_nom[:, :, None] * m[:, None, None, 1] + L * t[:, None, None, 1]
    ix = np.rint(X).astype(np.int64)
    iy = np.rint(Y).astype(np.int64)
    ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h) & inside[:, :, None]
    return ix, iy, ok, inside


def _gather_rows(q, m, t, s_lo, s_hi, kappa_m, image, step, lateral, ns):
    """Nearest pixels along each normal: values, exact normal offsets s, weights (``ns``
    samples a row, those beyond ``s_hi`` weighted 0).

    With ``kappa_m`` the offset of a pixel ``l`` to the side of the normal line is
    measured to the curved edge, not to its tangent: ``s - κ l² / 2`` (a hole of
    radius R otherwise reads ~l²/2R small, 0.006 px at R = 26 px)."""
    h, w = image.shape[:2]
    ix, iy, ok, inside = _profile_pixels(q, m, t, s_lo, s_hi, (h, w), step, lateral, ns)
    ixc = np.clip(ix, 0, w - 1)
    iyc = np.clip(iy, 0, h - 1)
    iyc *= w
    iyc += ixc
    vals = np.ascontiguousarray(image).reshape(-1).take(iyc).astype(np.float32)  # flat take: one index array
    dx = ix - q[:, None, None, 0]
    dy = iy - q[:, None, None, 1]
    s = dx * m[:, None, None, 0] + dy * m[:, None, None, 1]
    if kappa_m is not None:
        lat = dx * t[:, None, None, 0] + dy * t[:, None, None, 1]
        s = s - 0.5 * np.asarray(kappa_m, dtype=np.float64)[:, None, None] * lat * lat
    n = len(q)
    expected = inside.sum(axis=1) * len(lateral)
    # float32 (what the fits use): exact for 8/16-bit greys and the 0/1 weights
    return vals.reshape(n, -1), s.reshape(n, -1).astype(np.float32), ok.reshape(n, -1).astype(np.float32), expected


_AS_P = float(0.3275911 / np.sqrt(2.0))  # Python float (NEP 50: an np.float64 would promote float32)
_AS_A = (0.254829592, -0.284496736, 1.421413741, -1.453152027, 1.061405429)


def _upper_tail(z: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Phi(-z) given g = exp(-z²/2) (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7),
    sharing the exponential with the density."""
    t = 1.0 / (1.0 + _AS_P * np.abs(z))
    a1, a2, a3, a4, a5 = _AS_A
    q = 0.5 * g * t * (a1 + t * (a2 + t * (a3 + t * (a4 + t * a5))))  # = Phi(-|z|)
    return np.where(z >= 0, q, 1.0 - q)


def _basis(s, s0, sigma, delta):
    """Normalised distances to both edges, their Phi(-z) and exp(-z²/2)."""
    zl = (s - s0[:, None]) / sigma[:, None]
    gl = np.exp(-0.5 * zl * zl)
    Pl = _upper_tail(zl, gl)
    if np.any(delta):
        zu = zl - (delta / sigma)[:, None]
        gu = np.exp(-0.5 * zu * zu)
        Pu = _upper_tail(zu, gu)
    else:
        zu, gu, Pu = zl, gl, Pl
    return zl, zu, Pl, Pu, gl, gu


def _lin2(a, b, y, w):
    """Weighted LS y ~ p a + q b per row (closed-form 2x2). Row sums of products by
    ``einsum`` (no temporaries of the full size per product, no BLAS)."""
    wa = w * a
    wb = w * b
    waa = np.einsum("ij,ij->i", wa, a)
    wab = np.einsum("ij,ij->i", wa, b)
    wbb = np.einsum("ij,ij->i", wb, b)
    way = np.einsum("ij,ij->i", wa, y)
    wby = np.einsum("ij,ij->i", wb, y)
    det = waa * wbb - wab * wab
    det = np.where(np.abs(det) < 1e-12, 1e-12, det)
    return (wbb * way - wab * wby) / det, (waa * wby - wab * way) / det


def _levels_lin(y, w, Pl, Pu, two, G):
    """Grey levels (D, G, B) by weighted LS for the fixed edge positions.

    Single step (``~two``): ``I = D (1 - Pl) + B Pl``.  Double step with a known wall
    grey ``G``: ``I - G (Pu - Pl) = D (1 - Pu) + B Pl``; with ``G`` NaN (free) the
    3-parameter solve ``I = D + (G - D) Pu + (B - G) Pl`` is used.
    """
    if not two.any():
        D, B = _lin2(1 - Pl, Pl, y, w)
        model = D[:, None] + (B - D)[:, None] * Pl
        return D, np.full(len(y), np.nan), B, (y - model) * np.sqrt(w)
    if two.all() and np.isfinite(G).all():
        Gc = G[:, None]
        D, B = _lin2(1 - Pu, Pl, y - Gc * (Pu - Pl), w)
        model = D[:, None] + (Gc - D[:, None]) * Pu + (B[:, None] - Gc) * Pl
        return D, G.copy(), B, (y - model) * np.sqrt(w)
    twoc = two[:, None]
    Gc = np.where(np.isfinite(G), G, 0.0)[:, None]
    a = np.where(twoc, 1 - Pu, 1 - Pl)
    yy = y - np.where(twoc, Gc * (Pu - Pl), 0.0)
    D, B = _lin2(a, Pl, yy, w)
    Gout = np.where(two, np.where(np.isfinite(G), G, np.nan), np.nan)
    free = two & ~np.isfinite(G)
    if free.any():
        one = np.ones_like(Pl[free])
        A = np.stack([one, Pu[free], Pl[free]], axis=-1)
        Aw = A * w[free][..., None]
        M = np.einsum("nki,nkj->nij", Aw, A) + 1e-9 * np.eye(3)[None]
        c = np.linalg.solve(M, np.einsum("nki,nk->ni", Aw, y[free])[..., None])[..., 0]
        D[free] = c[:, 0]
        Gout[free] = c[:, 0] + c[:, 1]
        B[free] = c[:, 0] + c[:, 1] + c[:, 2]
    Gm = np.where(two, Gout, 0.0)[:, None]
    model = np.where(twoc, D[:, None] + (Gm - D[:, None]) * Pu + (B[:, None] - Gm) * Pl, D[:, None] + (B - D)[:, None] * Pl)
    return D, Gout, B, (y - model) * np.sqrt(w)


def _init_edge(y, s, w, delta, G):
    """Start value of s0: the area (moment) edge of each profile, less the wall's
    share of a double step (``Δ (G - D) / (B - D)``)."""
    lo = np.where(w > 0, s, np.inf).min(axis=1, keepdims=True)
    hi = np.where(w > 0, s, -np.inf).max(axis=1, keepdims=True)
    wb = w * (s < lo + 1.5)
    wd = w * (s > hi - 1.5)
    B = (wb * y).sum(1) / np.maximum(wb.sum(1), 1)
    D = (wd * y).sum(1) / np.maximum(wd.sum(1), 1)
    frac = np.clip((y - D[:, None]) / np.where(np.abs(B - D) < 1e-6, 1e-6, B - D)[:, None], 0, 1)
    # samples are ~uniform in s: the bright fraction of the window times its length
    span = (hi - lo)[:, 0]
    s_edge = lo[:, 0] + span * (w * frac).sum(1) / np.maximum(w.sum(1), 1)
    wfrac = np.where(np.isfinite(G), (G - D) / np.where(np.abs(B - D) < 1e-6, 1e-6, B - D), 0.3)
    # (the bright fraction is clipped to [0, 1]: a wall darker than the top adds nothing
    # to the area, so only a brighter wall's share moves the start)
    return s_edge - delta * np.clip(wfrac, 0.0, 1.0)


def _solve_rows(y, s, w, delta, two, sigma, G, *, search, iters, sigma_free):
    """Gauss–Newton (variable projection: grey levels solved linearly at each step)
    for s0 (and sigma), started from the area edge.  Works in the dtype of ``y``."""
    dt = y.dtype
    sigma, delta, G = sigma.astype(dt), delta.astype(dt), G.astype(dt)
    sg = sigma.copy()
    s0 = np.clip(_init_edge(y, s, w, delta, G), -search - delta, search).astype(dt)
    sw = np.sqrt(w)
    for _ in range(iters):
        zl, zu, Pl, Pu, gl, gu = _basis(s, s0, sg, delta)
        D, Gf, B, r = _levels_lin(y, w, Pl, Pu, two, G)
        Gm = np.where(two, Gf, D)
        cu = (Gm - D)[:, None]
        cl = (B - Gm)[:, None]
        phl = _INV_SQRT2PI * gl
        if two.any():
            phu = _INV_SQRT2PI * gu
            j0 = (cu * phu + cl * phl) / sg[:, None] * sw
        else:
            phu = 0.0
            j0 = cl * phl / sg[:, None] * sw
        if sigma_free:
            j1 = (cu * phu * zu + cl * phl * zl) / sg[:, None] * sw
            a, b = _lin2(j0, j1, r, np.ones_like(r))
            s0 = s0 + np.clip(a, -0.5, 0.5)
            sg = np.clip(sg + np.clip(b, -0.3, 0.3), 0.3, 5.0)
        else:
            # variable projection (Kaufman): project the derivative off the span of the
            # linear basis, so the grey levels' coupling to s0 is accounted for
            jr = j0 / np.where(sw > 0, sw, 1.0)
            if two.all():
                a_ = 1 - Pu
            elif not two.any():
                a_ = 1 - Pl
            else:
                a_ = np.where(two[:, None], 1 - Pu, 1 - Pl)
            p_, q_ = _lin2(a_, Pl, jr, w)
            jp = (jr - p_[:, None] * a_ - q_[:, None] * Pl) * sw
            step = np.einsum("ij,ij->i", j0, r) / np.maximum(np.einsum("ij,ij->i", jp, jp), 1e-12)
            s0 = s0 + np.clip(step, -0.5, 0.5)
    zl, zu, Pl, Pu, gl, gu = _basis(s, s0, sg, delta)
    D, Gf, B, r = _levels_lin(y, w, Pl, Pu, two, G)
    nfree = 3 + two.astype(int) * (~np.isfinite(G)).astype(int) + int(sigma_free)
    rms = np.sqrt(np.einsum("ij,ij->i", r, r) / np.maximum(w.sum(axis=1) - nfree, 1))
    return s0, sg, D, Gf, B, rms


def _stacked_sse(sub, G_values, search, iters=3):
    """Summed squared residual of the double-step fits of ``sub`` for each wall grey in
    ``G_values`` (all values solved in one batch of stacked rows)."""
    ys, ss, ws, dl, tw, sg = sub
    n, k = len(ys), len(G_values)
    rr = _solve(np.tile(ys, (k, 1)), np.tile(ss, (k, 1)), np.tile(ws, (k, 1)), np.tile(dl, k), np.tile(tw, k),
                np.tile(sg, k), np.repeat(np.asarray(G_values, dtype=np.float64), n), search=search, iters=iters,
                sigma_free=False)
    return (rr[5].astype(np.float64) ** 2).reshape(k, n).sum(axis=1)


def _vertex(x: np.ndarray, e: np.ndarray) -> float:
    """Minimum of a sampled curve: the vertex of a parabola through the best sample and
    its neighbours (the best sample at an end of the range)."""
    i = int(np.argmin(e))
    if i == 0 or i == len(x) - 1:
        return float(x[i])
    c = np.polyfit(x[i - 1 : i + 2], e[i - 1 : i + 2], 2)
    if c[0] <= 0:
        return float(x[i])
    return float(np.clip(-c[1] / (2 * c[0]), x[i - 1], x[i + 1]))


def _distinct_pixels(shape, q, m, t, s_lo, s_hi, step, lateral) -> int:
    """How many distinct pixels the profiles of the points ``q`` sample (as
    :func:`_gather` picks them, :func:`_profile_pixels`): the independent noise samples a
    pooled fit over them rests on."""
    ns = int(np.ceil((s_hi - s_lo).max() / step)) + 1
    ix, iy, ok, _ = _profile_pixels(q, m, t, s_lo, s_hi, shape, step, lateral, ns)
    return int(np.unique((iy * shape[1] + ix)[ok]).size)


def _vertex_value(x: np.ndarray, e: np.ndarray) -> float:
    """The minimum value of a sampled curve (parabola through the best three)."""
    i = int(np.argmin(e))
    if i == 0 or i == len(x) - 1:
        return float(e[i])
    c = np.polyfit(x[i - 1 : i + 2], e[i - 1 : i + 2], 2)
    if c[0] <= 0:
        return float(e[i])
    xv = np.clip(-c[1] / (2 * c[0]), x[i - 1], x[i + 1])
    return float(np.polyval(c, xv))


def crescent_scale(
    image: np.ndarray,
    points_px: np.ndarray,
    m_px: np.ndarray,
    t_px: np.ndarray,
    delta_px: np.ndarray,
    sigma_px: float,
    dark: float,
    bright: float,
    *,
    ks=(0.55, 0.75, 1.0, 1.3, 1.7),
    fs=None,
    wall_share: float | None = None,
    half_len: float = 3.2,
    step: float = 0.7,
    lateral=(-0.5, 0.5),
    search: float = 1.6,
) -> tuple[float, np.ndarray]:
    """The factor k by which the crescents in the image are wider than ``delta_px``
    (so the thickness seen is about k T): the double-step model is fitted with widths
    ``k Δ`` and wall grey ``dark + f (bright - dark)`` for every (k, f) at once, the
    residual minimised over f for each k, then over k.  ``fs`` defaults to the side of
    zero the pooled wall share ``wall_share`` lies on (a wall darker or brighter than the
    top face; with |w| < WALL_CONTRAST_MIN the width is not identifiable and the caller
    should not ask).  Returns (k, residual per k)."""
    q = np.asarray(points_px, dtype=np.float64)
    m = np.asarray(m_px, dtype=np.float64)
    t = np.asarray(t_px, dtype=np.float64)
    d = np.asarray(delta_px, dtype=np.float64)
    n = len(q)
    ks = np.asarray(ks, dtype=np.float64)
    if fs is None:
        lo, hi = wall_share_range(dark, bright)
        if wall_share is not None and np.isfinite(wall_share) and wall_share < 0:
            fs = np.linspace(lo, -0.5 * WALL_CONTRAST_MIN, 5)
        else:
            fs = np.linspace(0.5 * WALL_CONTRAST_MIN, hi, 5)
    fs = np.asarray(fs, dtype=np.float64)
    kmax = float(ks.max())
    y, s, w, _ = _gather(np.asarray(image), q, m, t, -search - kmax * d - half_len, search + half_len + kmax * d, step, lateral)
    y, s, w = y.astype(np.float32, copy=False), s.astype(np.float32, copy=False), w.astype(np.float32, copy=False)
    nk, nf = len(ks), len(fs)
    reps = nk * nf
    D = np.repeat(np.repeat(ks, nf), n) * np.tile(d, reps)
    G = np.repeat(np.tile(dark + fs * (bright - dark), nk), n)
    rr = _solve(np.tile(y, (reps, 1)), np.tile(s, (reps, 1)), np.tile(w, (reps, 1)), D, np.ones(reps * n, bool),
                np.full(reps * n, float(sigma_px)), G, search=search, iters=3, sigma_free=False)
    sse = (rr[5].astype(np.float64) ** 2).reshape(nk, nf, n).sum(axis=2)
    prof = np.array([_vertex_value(fs, row) for row in sse])  # best over the wall grey, per k
    return _vertex(ks, prof), prof


def fit_edge_profiles(
    image: np.ndarray,
    points_px: np.ndarray,
    m_px: np.ndarray,
    t_px: np.ndarray,
    delta_px: np.ndarray | None = None,
    *,
    sigma_px: float | None = None,
    wall_grey: float | None = None,
    half_len: float = 3.2,
    step: float = 0.7,
    lateral=(-0.5, 0.5),
    search: float = 1.6,
    iters: int = 3,
    wall_sample: int = 150,
    wall_search: tuple[int, int] = WALL_SEARCH_GRID,
    kappa_m: np.ndarray | None = None,
    wall_share_max: float = WALL_SHARE_MAX,
) -> ProfileFit:
    """Fit the single- or double-step edge model across the edge at every point.

    ``delta_px`` (N,) is the crescent width where the wall is visible (0 elsewhere).
    ``sigma_px`` fixes the blur; None fits it where the wall is hidden and uses their
    median where it is visible (σ and a narrow Δ trade off).  ``wall_grey`` fixes the
    wall's grey G; None estimates one G for all visible points by pooled maximum
    likelihood (the total squared residual minimised over G on a subsample of the
    widest crescents): where Δ < 2σ the two steps merge and only a known G separates
    the lower-edge position from the wall's weight in the merged step.
    The first edge is searched on a grid within ``[-search - Δ, search]`` of the input
    point, then refined by Gauss–Newton, the grey levels solved linearly at each step
    (variable projection).  Fully vectorised over points.
    """
    img = np.asarray(image)
    if img.ndim == 3:
        raise ValueError("expected a single-channel image")
    q = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    m = np.asarray(m_px, dtype=np.float64).reshape(-1, 2)
    t = np.asarray(t_px, dtype=np.float64).reshape(-1, 2)
    n = len(q)
    delta = np.zeros(n) if delta_px is None else np.clip(np.asarray(delta_px, dtype=np.float64), 0, None)
    two = delta > DOUBLE_STEP_MIN_PX
    delta = np.where(two, delta, 0.0)
    if n == 0:
        z = np.zeros(0)
        return ProfileFit(z, z, z, z, z, z, z, np.zeros(0, bool))

    s_lo = -search - delta - half_len
    s_hi = search + half_len + delta  # the threshold contour may lie on either edge
    y, s, wgt, expected = _gather(img, q, m, t, s_lo, s_hi, step, lateral, kappa_m)
    # float32 halves the memory traffic; offsets of a few px keep ~1e-6 px resolution
    y, s, wgt = y.astype(np.float32, copy=False), s.astype(np.float32, copy=False), wgt.astype(np.float32, copy=False)

    sigma = np.full(n, 1.0 if sigma_px is None else float(sigma_px))
    fit_sigma = sigma_px is None
    out_s0 = np.zeros(n)
    D = np.zeros(n)
    G = np.full(n, np.nan)
    B = np.zeros(n)
    rms = np.zeros(n)
    nanG = np.full(n, np.nan)
    wall_share_se = 0.0
    wall_share = float("nan")
    one = ~two
    if one.any():
        if fit_sigma:
            # a common start for the blur: converged fits on a subsample
            idx = np.flatnonzero(one)
            idx = idx[:: max(1, len(idx) // 300)]
            r = _solve(y[idx], s[idx], wgt[idx], delta[idx], two[idx], sigma[idx], nanG[idx],
                       search=search, iters=14, sigma_free=True)
            sigma[:] = float(np.median(r[1]))
        # the blur is the optics' (one sigma per call): fixing it makes every edge fit
        # a well-conditioned 1-D problem; a small sigma error does not move a
        # symmetric edge
        r = _solve(y[one], s[one], wgt[one], delta[one], two[one], sigma[one], nanG[one],
                   search=search, iters=iters, sigma_free=False)
        out_s0[one], sigma[one], D[one], _, B[one], rms[one] = r
    if two.any():
        if fit_sigma:
            sigma[two] = float(np.median(sigma[one])) if one.sum() >= 10 else 1.0
        if wall_grey is None:
            idx = np.flatnonzero(two)
            idx = idx[np.argsort(-delta[idx])[:wall_sample]]
            sub = (y[idx], s[idx], wgt[idx], delta[idx], two[idx], sigma[idx])
            dk = float(np.median(D[one])) if one.any() else float(np.percentile(y[idx], 5))
            br = float(np.median(B[one])) if one.any() else float(np.percentile(y[idx], 95))

            # pooled least squares over G: the summed residual of all the subsample's
            # fits, evaluated for many G at once (stacked rows), on a coarse grid and
            # then a fine one around its minimum (quadratic fits)
            fs = np.linspace(*wall_share_range(dk, br, wall_share_max), wall_search[0])
            e1 = _stacked_sse(sub, dk + fs * (br - dk), search)
            f1 = _vertex(fs, e1)
            fs2 = f1 + np.linspace(-1.0, 1.0, wall_search[1]) * (fs[1] - fs[0]) * 0.5
            e2 = _stacked_sse(sub, dk + fs2 * (br - dk), search)
            f_hat = _vertex(fs2, e2)
            wall_grey = dk + f_hat * (br - dk)
            wall_share = float(f_hat)
            # its standard error from the curvature of the pooled residual (profile
            # likelihood): e is a sum of per-point mean squares, so one sample's noise
            # is e/n; the samples are the pixels, each taken by ~k samples (the 0.7 px
            # steps, the lateral pair shared with the neighbouring points), so the
            # likelihood's curvature is that of the sum over the distinct pixels:
            # var = (e/n) / (c n_pix / n) = e / (c n_pix)
            cq = np.polyfit(fs2, e2, 2)
            if cq[0] > 0:
                n_pix = _distinct_pixels(img.shape[:2], q[idx], m[idx], t[idx], s_lo[idx], s_hi[idx], step, lateral)
                wall_share_se = float(np.sqrt(max(float(e2.min()), 0.0) / (cq[0] * max(n_pix, 1))))
        Gv = np.full(int(two.sum()), float(wall_grey))
        r = _solve(y[two], s[two], wgt[two], delta[two], two[two], sigma[two], Gv,
                   search=search, iters=iters, sigma_free=False)
        out_s0[two], _, D[two], G[two], B[two], rms[two] = r

    contrast = B - D
    ok = (
        np.isfinite(out_s0)
        & (np.abs(out_s0 + 0.5 * delta) <= search + 0.5 * delta + 0.25)
        & (contrast > 0)
        & (contrast > 6 * rms)
        & (wgt.sum(axis=1) >= 0.8 * expected)
    )
    return ProfileFit(out_s0, delta, sigma, B, G, D, rms, ok, wall_share_se, wall_share,
                      float(wall_grey) if (two.any() and wall_grey is not None) else float("nan"))


def curvature_correction(kappa_m: np.ndarray, sigma_px: np.ndarray | float) -> np.ndarray:
    """Offset (px, along the material normal m) that undoes the blur's pull of
    ``σ² κ / 2`` toward the centre of curvature (docs/measured-facts.md, "Curvature moves a blurred
    edge").  ``kappa_m`` > 0 where the centre of curvature is on the material side."""
    return -0.5 * np.asarray(sigma_px) ** 2 * np.asarray(kappa_m)
