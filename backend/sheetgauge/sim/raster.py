"""Exact pixel-area coverage of polygons (the simulator's anti-aliasing).

Maths
-----
For closed polygons with winding number ``w(x, y)``, the coverage of pixel ``(i, j)`` is
``c_ij = ∫∫_pixel w dx dy`` (the pixel covers ``[j-½, j+½] × [i-½, i+½]``, the centre of
the top-left pixel being the origin, as in ``core/camera.py``). It is computed exactly by
the signed-area accumulation of font rasterisers (Green's theorem along each row):

1. every polygon edge is cut at every pixel-grid line, so that each piece lies in one
   pixel cell ``(cx, cy)``;
2. a piece with vertical extent ``dy`` and mean abscissa ``cx + f`` (``0 <= f <= 1``)
   adds ``dy (1 - f)`` to cell ``cx`` and ``dy f`` to cell ``cx + 1``: the area between
   the piece and the right end of the row, split between the cell it lies in and all
   cells to its right;
3. a cumulative sum along each row turns these into ``-c_ij`` (sign below).

Nothing is sampled: the result is the polygon's area inside each pixel to floating-point
precision (sum over pixels = shoelace area for a polygon inside the image). Curved
boundaries are handled by the callers, which sample them finely enough that the chord
error is below 1e-4 px. Cost: O(boundary length in px) + one cumulative sum over the
image.

Blurred coverage (:func:`blurred_coverage`)
-------------------------------------------
What a camera records is the scene convolved with the PSF *and* the pixel box, sampled
at pixel centres: ``d(p) = ∫∫ w(x) K(p − x) dx`` with ``K = G_σ ⊗ box``. Blurring the
exact box coverage with a sampled Gaussian is *not* that (the box-integrated scene is
not band-limited: at σ = 1 px a straight edge moves by up to 0.007 px with its sub-pixel
phase). The exact value follows from Green's theorem with the separable kernel
``K(x, y) = k(x) k(y)``, ``k(u) = Φ((u + ½)/σ) − Φ((u − ½)/σ)``::

    d(p) = −∮ S(p_x − x) k(p_y − y) dy,   S(u) = ∫_{−∞}^{u} k = F(u + ½) − F(u − ½),
    F(t) = σ (z Φ(z) + φ(z)),  z = t/σ

(``S`` is the blurred, box-integrated unit step). The boundary integral is taken by
3-point Gauss–Legendre quadrature on pieces ≤ 0.5 px (the integrand is smooth on the
scale σ: the result matches a 24×24 Gauss product rule to 3e-8 for σ >= 0.5 px); each
node adds ``k(p_y − y)`` × the x-differences of ``S`` to a ±(5σ + ½) px window, and a cumulative
sum along rows restores ``S``'s plateau. Exact up to that quadrature, and the sum over
pixels is still the area.

Sign: a polygon with positive shoelace area ``½ Σ (x_k y_{k+1} - x_{k+1} y_k)`` in pixel
coordinates (``x`` right, ``y`` down; clockwise as seen on screen) has ``w = +1`` inside.
"""

from __future__ import annotations

from typing import Iterable

import math

import numpy as np
from scipy.special import ndtr

__all__ = ["polygon_coverage", "blurred_coverage", "psf_coverage", "coverage_window", "shoelace_area", "orient",
           "OUTLINE_STEP_PX", "OUTLINE_SAGITTA_PX"]

# How finely curved outlines (arcs, projected circles) are turned into polygons before
# rasterising, in image pixels: at most this step along the curve and this chord sagitta.
OUTLINE_STEP_PX = 0.25
OUTLINE_SAGITTA_PX = 1e-4


def shoelace_area(poly: np.ndarray) -> float:
    """Signed area ``½ Σ (x_k y_{k+1} - x_{k+1} y_k)`` of a closed polygon (N, 2)."""
    p = np.asarray(poly, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def orient(poly: np.ndarray, positive: bool = True) -> np.ndarray:
    """The polygon with its vertex order reversed if needed so its shoelace area has the
    requested sign."""
    p = np.asarray(poly, dtype=np.float64)
    if (shoelace_area(p) > 0) != positive:
        return p[::-1].copy()
    return p


def _segments(polygons: Iterable[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    starts, ends = [], []
    for poly in polygons:
        p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
        if len(p) < 3:
            continue
        starts.append(p)
        ends.append(np.roll(p, -1, axis=0))
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(starts), np.concatenate(ends)


def _subdivide(a: np.ndarray, b: np.ndarray, max_len: float) -> tuple[np.ndarray, np.ndarray]:
    """Cut segments into equal pieces no longer than ``max_len`` along either axis."""
    d = b - a
    n = np.maximum(1, np.ceil(np.abs(d).max(axis=1) / max_len)).astype(np.int64)
    if np.all(n == 1):
        return a, b
    idx = np.repeat(np.arange(len(a)), n)
    first = np.cumsum(n) - n
    k = np.arange(idx.size) - np.repeat(first, n)
    t0 = (k / n[idx])[:, None]
    t1 = ((k + 1) / n[idx])[:, None]
    return a[idx] + t0 * d[idx], a[idx] + t1 * d[idx]


def polygon_coverage(polygons: Iterable[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """Exact integral of the winding number over each pixel.

    Parameters
    ----------
    polygons : iterable of (N, 2) arrays of vertices in px (closed implicitly).
    shape : ``(height, width)`` of the image.

    Returns
    -------
    (height, width) float64 array: ``∫∫_pixel w``; in ``[0, 1]`` where polygons do not
    overlap. Orientation convention: see the module docstring.
    """
    H, W = int(shape[0]), int(shape[1])
    a, b = _segments(polygons)
    if len(a) == 0:
        return np.zeros((H, W))
    # shift so that pixel (i, j) is the cell [j, j+1) x [i, i+1)
    a = a + 0.5
    b = b + 0.5
    # segments that lie entirely above or below the image contribute nothing
    keep = ~(((a[:, 1] <= 0) & (b[:, 1] <= 0)) | ((a[:, 1] >= H) & (b[:, 1] >= H)))
    keep &= np.abs(b[:, 1] - a[:, 1]) > 0  # horizontal edges add no area
    a, b = a[keep], b[keep]
    # pieces at most half a pixel long per axis cross at most one grid line per axis
    a, b = _subdivide(a, b, 0.5)
    d = b - a
    fx0, fx1 = np.floor(a[:, 0]), np.floor(b[:, 0])
    fy0, fy1 = np.floor(a[:, 1]), np.floor(b[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(fx0 != fx1, (np.maximum(fx0, fx1) - a[:, 0]) / d[:, 0], np.nan)
        ty = np.where(fy0 != fy1, (np.maximum(fy0, fy1) - a[:, 1]) / d[:, 1], np.nan)
    T = np.column_stack([np.zeros(len(a)), tx, ty, np.ones(len(a))])
    T = np.sort(T, axis=1)  # NaNs last
    ta = T[:, :3].ravel()
    tb = T[:, 1:].ravel()
    seg = np.repeat(np.arange(len(a)), 3)
    ok = np.isfinite(ta) & np.isfinite(tb) & (tb > ta)
    ta, tb, seg = ta[ok], tb[ok], seg[ok]
    p0 = a[seg] + ta[:, None] * d[seg]
    p1 = a[seg] + tb[:, None] * d[seg]
    dy = p1[:, 1] - p0[:, 1]
    xm = 0.5 * (p0[:, 0] + p1[:, 0])
    ym = 0.5 * (p0[:, 1] + p1[:, 1])
    cy = np.floor(ym).astype(np.int64)
    cx = np.floor(xm).astype(np.int64)
    f = np.clip(xm - cx, 0.0, 1.0)
    row_ok = (cy >= 0) & (cy < H) & (cx < W)
    dy, cx, cy, f = dy[row_ok], cx[row_ok], cy[row_ok], f[row_ok]
    left = cx < 0  # left of the image: the whole row is to the piece's right
    w_here = np.where(left, dy, dy * (1.0 - f))
    w_next = np.where(left, 0.0, dy * f)
    cxc = np.maximum(cx, 0)
    stride = W + 1
    idx = np.concatenate([cy * stride + cxc, cy * stride + cxc + 1])
    wts = np.concatenate([w_here, w_next])
    acc = np.bincount(idx, weights=wts, minlength=H * stride).reshape(H, stride)
    cov = np.cumsum(acc[:, :W], axis=1)
    np.negative(cov, out=cov)
    return cov


_PIECE_PX = 0.5
_GL_T = np.array([0.5 - 0.5 * math.sqrt(0.6), 0.5, 0.5 + 0.5 * math.sqrt(0.6)])
_GL_W = np.array([5.0, 8.0, 5.0]) / 18.0
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def _step_profile(u: np.ndarray, sigma: float) -> np.ndarray:
    """S(u): the unit step blurred by G_σ and integrated over a unit pixel box."""
    def F(t):
        z = t / sigma
        return sigma * (z * ndtr(z) + np.exp(-0.5 * z * z) * _INV_SQRT_2PI)

    return F(u + 0.5) - F(u - 0.5)


def _box_kernel(u: np.ndarray, sigma: float) -> np.ndarray:
    """k(u) = (G_σ ⊗ box)(u)."""
    return ndtr((u + 0.5) / sigma) - ndtr((u - 0.5) / sigma)


# the kernel G_σ ⊗ box is taken as zero beyond this many σ (plus the half pixel)
_KERNEL_REACH_SIGMAS = 5.0


def blurred_coverage(
    polygons: Iterable[np.ndarray], shape: tuple[int, int], sigma: float, chunk: int = 8192
) -> np.ndarray:
    """``∫∫ w(x) (G_σ ⊗ box)(p − x) dx`` at every pixel centre ``p`` (see module doc).

    Same orientation convention as :func:`polygon_coverage`; ``sigma`` in px, >= 0.3
    (below that use :func:`polygon_coverage`: the quadrature assumes a smooth kernel).
    """
    if sigma < 0.3:
        raise ValueError("blurred_coverage needs sigma >= 0.3 px; use polygon_coverage for sharper images")
    H, W = int(shape[0]), int(shape[1])
    a, b = _segments(polygons)
    R = int(math.ceil(_KERNEL_REACH_SIGMAS * sigma + 0.5))
    if len(a) == 0:
        return np.zeros((H, W))
    xn, yn, wn = _boundary_nodes(a, b, H, W, R)
    stride = W + 1
    acc = np.zeros(H * stride)
    for s0 in range(0, len(xn), chunk):
        _accumulate_nodes(acc, xn[s0 : s0 + chunk], yn[s0 : s0 + chunk], wn[s0 : s0 + chunk], H, W, R, sigma)
    cov = np.cumsum(acc.reshape(H, stride)[:, :W], axis=1)
    np.negative(cov, out=cov)
    return cov


def _boundary_nodes(a: np.ndarray, b: np.ndarray, H: int, W: int, R: int):
    """Gauss-Legendre nodes ``(x, y, weight = w_q dy)`` of the boundary segments
    ``a -> b`` that can reach the image (within ``R`` px) and are not horizontal, cut
    into pieces of at most ``_PIECE_PX``; in row order, so that each chunk of nodes
    touches one band of rows."""
    keep = ~(((a[:, 1] < -R) & (b[:, 1] < -R)) | ((a[:, 1] > H + R) & (b[:, 1] > H + R)))
    keep &= ~((a[:, 0] > W + R) & (b[:, 0] > W + R))
    keep &= np.abs(b[:, 1] - a[:, 1]) > 0
    a, b = a[keep], b[keep]
    a, b = _subdivide(a, b, _PIECE_PX)
    d = b - a
    xn = (a[:, None, 0] + _GL_T[None, :] * d[:, None, 0]).ravel()
    yn = (a[:, None, 1] + _GL_T[None, :] * d[:, None, 1]).ravel()
    wn = (_GL_W[None, :] * d[:, None, 1]).ravel()
    order = np.argsort(yn, kind="stable")
    return xn[order], yn[order], wn[order]


def _accumulate_nodes(acc: np.ndarray, x: np.ndarray, y: np.ndarray, w: np.ndarray, H: int, W: int, R: int,
                      sigma: float) -> None:
    """Add the nodes' separable kernel ``k(row − y) · ΔS(col − x)`` to ``acc`` (rows of
    ``W + 1`` cells, the row's running sum still to be taken): ``k`` the blurred box
    across rows, ``S`` the blurred, box-integrated step along them, differenced so that
    the cumulative sum along each row rebuilds it."""
    stride = W + 1
    roff = np.arange(-R, R + 1)
    coff = np.arange(-R, R + 2)
    redge = np.arange(-R, R + 2) - 0.5  # edges of the row window
    cedge = np.arange(-R, R + 3) - 0.5  # edges of the column window
    cy = np.rint(y).astype(np.int64)
    cx = np.floor(x).astype(np.int64)
    rows = cy[:, None] + roff[None, :]  # (n, 2R+1)
    # k(row - y) = Phi(e_{i+1}) - Phi(e_i) on the shared pixel edges e = row - y -+ 1/2
    Pe = ndtr((cy[:, None] + redge[None, :] - y[:, None]) / sigma)
    ky = (Pe[:, 1:] - Pe[:, :-1]) * w[:, None]
    ky[(rows < 0) | (rows >= H)] = 0.0
    cols = cx[:, None] + coff[None, :]  # (n, 2R+2)
    # S(col - x) = F(e_{j+1}) - F(e_j) on the shared edges e = col - x -+ 1/2
    z = (cx[:, None] + cedge[None, :] - x[:, None]) / sigma
    Fe = z * ndtr(z)
    Fe += np.exp(-0.5 * z * z) * _INV_SQRT_2PI
    Sx = Fe[:, 1:] - Fe[:, :-1]
    Sx *= sigma
    D = np.empty_like(Sx)
    D[:, 0] = Sx[:, 0]
    D[:, 1:] = Sx[:, 1:] - Sx[:, :-1]
    # columns left of the image fold into column 0 (the row's running sum starts
    # there); columns right of it go to the dropped sink column W
    colc = np.clip(cols, 0, W)
    rowc = np.clip(rows, 0, H - 1)
    r_lo, r_hi = int(rowc.min()), int(rowc.max())
    idx = ((rowc - r_lo)[:, :, None] * stride + colc[:, None, :]).ravel()
    val = (ky[:, :, None] * D[:, None, :]).ravel()
    band = (r_hi - r_lo + 1) * stride
    acc[r_lo * stride : r_lo * stride + band] += np.bincount(idx, weights=val, minlength=band)


def psf_coverage(polygons: Iterable[np.ndarray], shape: tuple[int, int], sigma_px: float, sign: float = 1.0) -> np.ndarray:
    """Coverage of ``polygons`` (``sign``: +1 or -1, their orientation's sign) as the
    sensor sees it, clipped to [0, 1] (float64): exact with the Gaussian PSF and the pixel
    box (:func:`blurred_coverage`) for ``sigma_px >= 0.3``; below, the exact box coverage
    (:func:`polygon_coverage`) blurred with a sampled Gaussian (none at 0)."""
    from .sensor import gaussian_blur  # the sensor model's blur (sensor does not import raster)

    if sigma_px >= 0.3:
        cov = blurred_coverage(polygons, shape, sigma_px)
        cov *= sign
    else:
        cov = polygon_coverage(polygons, shape)
        cov *= sign
        np.clip(cov, 0.0, 1.0, out=cov)
        if sigma_px > 0:
            cov = gaussian_blur(cov.astype(np.float32), sigma_px).astype(np.float64)
    return np.clip(cov, 0.0, 1.0, out=cov)


def coverage_window(
    polygons: Iterable[np.ndarray], shape: tuple[int, int], sigma: float = 0.0
) -> tuple[np.ndarray, tuple[int, int]]:
    """Coverage (exact box, or with ``sigma >= 0.3`` the exact PSF ⊗ box) computed only
    over the polygons' bounding box grown by the kernel's reach, clipped to the image.

    Returns ``(cov, (row0, col0))``: ``cov[i, j]`` is pixel ``(row0 + i, col0 + j)``;
    pixels outside the window have coverage 0.
    """
    polys = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polygons]
    polys = [p for p in polys if len(p) >= 3]
    H, W = int(shape[0]), int(shape[1])
    if not polys:
        return np.zeros((0, 0)), (0, 0)
    allp = np.concatenate(polys)
    R = int(math.ceil(5.0 * sigma + 1.0)) + 2 if sigma >= 0.3 else 2
    c0 = int(max(0, math.floor(allp[:, 0].min()) - R))
    c1 = int(min(W, math.ceil(allp[:, 0].max()) + R + 1))
    r0 = int(max(0, math.floor(allp[:, 1].min()) - R))
    r1 = int(min(H, math.ceil(allp[:, 1].max()) + R + 1))
    if c0 >= c1 or r0 >= r1:
        return np.zeros((0, 0)), (0, 0)
    shift = np.array([c0, r0], dtype=np.float64)
    moved = [p - shift for p in polys]
    sub = (r1 - r0, c1 - c0)
    cov = blurred_coverage(moved, sub, sigma) if sigma >= 0.3 else polygon_coverage(moved, sub)
    return cov, (r0, c0)
