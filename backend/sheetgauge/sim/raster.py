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

Sign: a polygon with positive shoelace area ``½ Σ (x_k y_{k+1} - x_{k+1} y_k)`` in pixel
coordinates (``x`` right, ``y`` down; clockwise as seen on screen) has ``w = +1`` inside.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

__all__ = ["polygon_coverage", "shoelace_area", "orient"]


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
