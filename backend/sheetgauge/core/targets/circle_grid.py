"""Circle-grid targets ([Geng2016], sec. 3): dark circles on a bright ground.

Pipeline
--------
1. *Candidates*: the image is divided by its bright background (a grey closing, which
   removes dark features smaller than the kernel, so uneven light cancels), thresholded
   at Otsu's level, and the dark connected components become candidates; those touching
   the image border (partial dots) are rejected, as are blobs whose contour is not an
   ellipse that fills its own area.
2. *Ordering*: a lattice is grown from the candidate nearest the median with local
   basis vectors, then fitted by a homography from lattice indices to the image and
   extended/pruned until stable. The perspective of a plane lattice is a homography,
   so this copes with strong tilt (60°) and with grids partly outside the image; the
   lattice extent must fit ``rows × cols``.
3. *Centres*: each dot's edge is located to sub-pixel accuracy along the normals of its
   coarse ellipse (Gaussian fit of the grey-level derivative, [Zhang2020] sec. 2) and
   fitted by the Halir–Flusser ellipse ([Geng2016], eqs. 6–7); the dot's centre is the
   ellipse's centre. The edge fit shares each dot's grey levels and blur over its edge
   points, the levels following the light's gradient fitted over all the grid's dots
   (docs/measured-facts.md, "Uneven light moves a dot's centre"). (That centre is *not* the projected circle centre under tilt; the
   calibration removes that bias from the fitted conic and the estimated pose.)

Indexing: ``col`` runs along the grid's x axis, ``row`` along its y axis (api-v1). The
labelling is chosen so that the lattice axes are right-handed *in the image* (x axis
roughly toward +u and y axis 90° clockwise from it on screen, as a printed grid seen
from its printed side), with ``(0, 0)`` at the visible corner. A grid seen in full is
labelled up to the symmetries of the pattern (which the pose absorbs).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import cKDTree

from sheetgauge.core.ellipses import (
    Ellipse,
    EllipseFitError,
    conic_normals,
    ellipse_points,
    ellipses_from_conics,
    fit_ellipse,
    fit_ellipses_batch,
    sampson_distance,
    sampson_distances,
)
from sheetgauge.core.targets._subpixel import as_float_image, refine_edge_model

__all__ = [
    "CircleGridNotFound",
    "DarkCircle",
    "GridDot",
    "detect_circle_grid",
    "detect_circles",
    "fit_dot_ellipse",
    "fit_dot_ellipses",
]


class CircleGridNotFound(ValueError):
    """No circle grid of the expected size could be found in an image."""


@dataclass(frozen=True)
class DarkCircle:
    """One dark circle's image: sub-pixel ellipse centre and its fit."""

    center_px: tuple[float, float]
    ellipse: Ellipse = field(repr=False)
    n_edge_points: int
    residual_px: float  # RMS geometric distance of the edge points to the ellipse

    def to_dict(self) -> dict:
        return {
            "center_px": [float(self.center_px[0]), float(self.center_px[1])],
            "axes_px": [self.ellipse.a, self.ellipse.b],
            "angle_deg": float(np.degrees(self.ellipse.angle)),
            "n_edge_points": int(self.n_edge_points),
            "residual_px": float(self.residual_px),
        }


@dataclass(frozen=True)
class GridDot(DarkCircle):
    """A dark circle with its place in the grid; ``absolute``: ``row``/``col`` are the
    target's own (the origin dot was seen), not relative to the visible corner."""

    row: int = 0
    col: int = 0
    absolute: bool = False

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update(row=int(self.row), col=int(self.col), absolute=bool(self.absolute))
        return d


# ------------------------------------------------------------------------------------
# candidates


def _dark_mask(img: np.ndarray, max_dot_px: float | None) -> np.ndarray:
    """Dark-on-bright foreground, robust to uneven light: ratio to a grey closing."""
    h, w = img.shape
    scale = 4 if min(h, w) >= 800 else (2 if min(h, w) >= 300 else 1)
    small = cv2.resize(img, (w // scale, h // scale), interpolation=cv2.INTER_AREA) if scale > 1 else img
    kd = max_dot_px if max_dot_px else min(h, w) / 6.0
    k = int(max(5, kd / scale * 1.3)) | 1
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    bg = cv2.morphologyEx(small, cv2.MORPH_CLOSE, ker)
    bg = cv2.GaussianBlur(bg, (0, 0), k / 4)
    if scale > 1:
        bg = cv2.resize(bg, (w, h), interpolation=cv2.INTER_LINEAR)
    ratio = img / np.maximum(bg, 1e-3)
    r8 = np.clip(ratio * 200.0, 0, 255).astype(np.uint8)
    thr, _ = cv2.threshold(r8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return (r8 < thr).astype(np.uint8)


@dataclass(frozen=True)
class _Blob:
    center: np.ndarray
    ellipse: Ellipse
    area: float


def _blob_candidates(mask: np.ndarray, min_area: float, border_px: int = 2) -> list[_Blob]:
    h, w = mask.shape
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    out: list[_Blob] = []
    for c in contours:
        area = cv2.contourArea(c)
        if area < min_area or len(c) < 8:
            continue
        x, y, bw, bh = cv2.boundingRect(c)
        if x <= border_px or y <= border_px or x + bw >= w - border_px or y + bh >= h - border_px:
            continue  # a dot cut by the image border: its edge is not an ellipse
        pts = c.reshape(-1, 2).astype(np.float64)
        try:
            e = fit_ellipse(pts)
        except EllipseFitError:
            continue
        if e.b < 2.0 or e.a / e.b > 8.0:
            continue
        fill = area / (np.pi * e.a * e.b)
        if not 0.75 < fill < 1.25:
            continue
        res = np.abs(sampson_distance(e.coeffs, pts))
        if np.median(res) > 0.15 * e.b + 1.0:
            continue
        out.append(_Blob(center=e.center, ellipse=e, area=area))
    return out


# ------------------------------------------------------------------------------------
# sub-pixel ellipse of one dot


def fit_dot_ellipses(
    img: np.ndarray, coarse: list[Ellipse], *, dark_inside: bool = True, iterations: int = 2, shared: bool = False
) -> list[tuple[Ellipse, int, float] | None]:
    """Refine coarse ellipses of dark (or bright) discs to their sub-pixel edges, all
    discs at once.

    Samples each coarse ellipse about once per pixel of perimeter, moves each point
    along the conic normal to the fitted grey edge (:func:`refine_edge_model`, one
    vectorised call for all discs), rejects outliers (3.5 MAD of the geometric
    residual) and refits each disc by Halir–Flusser; repeats ``iterations`` times with
    the refined ellipses. ``shared``: the grey levels and the blur are shared by each
    disc's edge points (their medians, a second pass fitting only the edge position):
    far less noise on small, blurred dots, whose few pixels across the edge cannot
    carry four parameters per point. Returns ``(ellipse, n_points_used, rms_residual_px)`` per disc,
    or ``None`` where a disc could not be refined.
    """
    cur: list[Ellipse | None] = list(coarse)
    out: list[tuple[Ellipse, int, float] | None] = [None] * len(coarse)
    for it in range(iterations):
        samples = _edge_samples(cur, it, dark_inside)
        if samples is None:
            break
        P, N, L, Hh = samples
        q, ok = _refine_edge_samples(img, P, N, L, Hh, shared, first=it == 0)
        fits = _fit_discs(q, ok, L, len(cur))
        for k in range(len(cur)):
            cur[k] = fits[k][0] if fits[k] is not None else None
            out[k] = fits[k]
    return out


def _edge_samples(cur: list, it: int, dark_inside: bool):
    """Points about once per pixel along each disc's current ellipse, their outward
    (dark inside) normals, disc labels and the edge-fit half-window: ``(P, N, L, H)``,
    or None when no disc is left."""
    pts, nrms, lab, halves = [], [], [], []
    for k, e in enumerate(cur):
        if e is None:
            continue
        perim = np.pi * (3 * (e.a + e.b) - np.sqrt(max((3 * e.a + e.b) * (e.a + 3 * e.b), 0.0)))
        n = int(np.clip(perim, 48, 2048))
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        p = ellipse_points(e, t)
        nrm = conic_normals(e.coeffs, p)  # outward
        pts.append(p)
        nrms.append(nrm if dark_inside else -nrm)
        lab.append(np.full(n, k))
        half = float(np.clip(0.25 * e.b, 2.0, 4.0))
        halves.append(np.full(n, half if it == 0 else min(half, 3.0)))
    if not pts:
        return None
    return np.concatenate(pts), np.concatenate(nrms), np.concatenate(lab), np.concatenate(halves)


def _refine_edge_samples(img, P, N, L, Hh, shared: bool, first: bool):
    """Every sample moved to the sub-pixel grey edge along its normal: ``(q, ok)``."""
    q = np.empty_like(P)
    ok = np.zeros(len(P), bool)
    for hv in np.unique(Hh):  # the window size is a scalar per call
        sel = Hh == hv
        # after the first pass the edge is within a fraction of a pixel: fewer
        # Gauss-Newton steps (the shared pass re-fits the position anyway)
        q[sel], ok[sel], _, _ = refine_edge_model(img, P[sel], N[sel], half_px=float(hv), shared=L[sel] if shared else False,
                                                  light_gradient=shared,
                                                  iterations=7 if first or not shared else 3)
    return q, ok


def _fit_discs(q, ok, L, n_discs: int) -> list[tuple[Ellipse, int, float] | None]:
    """Each disc's ellipse from its refined edge points (``L``: the disc of each),
    outliers beyond 3.5 MAD of the geometric residual dropped: ``(ellipse, points used,
    RMS residual px)`` per disc, None where too few points are left."""
    # every disc's edge points padded to one length, fitted all at once (weights 0/1)
    idx = np.unique(L)
    counts = np.bincount(L, minlength=n_discs)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    nmax = int(counts[idx].max())
    pos = np.arange(len(L)) - starts[L]
    Q = np.zeros((n_discs, nmax, 2))
    Wt = np.zeros((n_discs, nmax))
    Q[L, pos] = q
    Wt[L, pos] = ok
    Q, Wt = Q[idx], Wt[idx]
    enough = Wt.sum(1) >= 12
    # a well-posed placeholder (a unit circle) where a disc has too few points: its
    # fit is discarded below, and one singular set would fail the batched solve
    ring = np.column_stack([np.cos(np.arange(6) * np.pi / 3), np.sin(np.arange(6) * np.pi / 3)])
    Wt[~enough] = 0.0
    Wt[~enough, :6] = 1.0
    Q[~enough, :6] = ring
    c = fit_ellipses_batch(Q, Wt)
    r = sampson_distances(c, Q)
    rm = np.where(Wt > 0, r, np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(rm, axis=1)
        mad = np.nanmedian(np.abs(rm - med[:, None]), axis=1) * 1.4826 + 1e-4
    keep = (Wt > 0) & (np.abs(r - med[:, None]) < np.maximum(3.5 * mad, 0.05)[:, None])
    enough &= keep.sum(1) >= 6
    keep[~enough] = False
    keep[~enough, :6] = True
    Q[~enough, :6] = ring
    c = fit_ellipses_batch(Q, keep.astype(np.float64))
    ells = ellipses_from_conics(c)
    r = sampson_distances(c, Q)
    out: list[tuple[Ellipse, int, float] | None] = [None] * n_discs
    for row, k in enumerate(idx):
        e = ells[row]
        if enough[row] and e is not None:
            out[k] = (e, int(keep[row].sum()), float(np.sqrt(np.mean(r[row][keep[row]] ** 2))))
    return out


def fit_dot_ellipse(
    img: np.ndarray, coarse: Ellipse, *, dark_inside: bool = True, iterations: int = 2
) -> tuple[Ellipse, int, float]:
    """One disc of :func:`fit_dot_ellipses`; raises :class:`EllipseFitError` on failure."""
    r = fit_dot_ellipses(img, [coarse], dark_inside=dark_inside, iterations=iterations)[0]
    if r is None:
        raise EllipseFitError("too few sub-pixel edge points on the disc")
    return r


def detect_circles(
    image: np.ndarray, *, min_area_px: float = 30.0, max_dot_px: float | None = None, max_circles: int | None = None
) -> list[DarkCircle]:
    """Every whole dark circle in the image, with its sub-pixel ellipse centre
    (no ordering). Circles cut by the image border are left out. More than
    ``max_circles`` candidates is refused (ValueError) before the sub-pixel fit."""
    img = as_float_image(image)
    mask = _dark_mask(img, max_dot_px)
    out: list[DarkCircle] = []
    blobs = _blob_candidates(mask, min_area_px)
    if max_circles is not None and len(blobs) > max_circles:
        raise ValueError(f"the image shows {len(blobs)} dark circles; at most {max_circles} are refined in one detection")
    for r in fit_dot_ellipses(img, [b.ellipse for b in blobs]):
        if r is None:
            continue
        e, n, rms = r
        out.append(DarkCircle(center_px=(float(e.center[0]), float(e.center[1])), ellipse=e, n_edge_points=n, residual_px=rms))
    return out


# ------------------------------------------------------------------------------------
# lattice ordering


def _homography_fit(ij: np.ndarray, uv: np.ndarray) -> np.ndarray | None:
    if len(ij) < 4:
        return None
    H, _ = cv2.findHomography(ij.astype(np.float64), uv.astype(np.float64), 0)
    return H


def _apply_h(H: np.ndarray, ij: np.ndarray) -> np.ndarray:
    p = np.column_stack([ij, np.ones(len(ij))]) @ H.T
    return p[:, :2] / p[:, 2:3]


def _grow_lattice(P: np.ndarray, seed: int | None = None) -> dict[tuple[int, int], int]:
    """Assign integer lattice coordinates to candidate centres ``P`` (M, 2), growing
    from candidate ``seed`` (default: the one nearest the median): the seed's basis,
    a flood fill along local bases, then a homography consolidation."""
    tree = cKDTree(P)
    if seed is None:
        seed = int(np.argmin(np.linalg.norm(P - np.median(P, axis=0), axis=1)))
    basis = _seed_basis(P, tree, seed)
    if basis is None:
        return {}
    assigned = _flood_lattice(P, tree, seed, *basis)
    return _normalise_labels(_consolidate_lattice(P, tree, assigned), P)


def _seed_basis(P: np.ndarray, tree: cKDTree, seed: int):
    """The lattice basis at the seed from its neighbours: the nearest, and the nearest
    not collinear with it (under strong tilt the second axis can be much longer than the
    first; a diagonal basis is fixed later by :func:`_normalise_labels`); oriented with
    e1 closest to +u and e2 right-handed in the image. None without a second axis."""
    _, nn = tree.query(P[seed], k=min(9, len(P)))
    e1 = P[nn[1]] - P[seed]
    e2 = None
    for k in nn[2:]:
        v = P[int(k)] - P[seed]
        s = abs(e1[0] * v[1] - e1[1] * v[0]) / (np.linalg.norm(e1) * np.linalg.norm(v))
        if s > 0.5:
            e2 = v
            break
    if e2 is None:
        return None
    if abs(e2[0]) > abs(e1[0]):
        e1, e2 = e2, e1
    if e1[0] < 0:
        e1 = -e1
    if e1[0] * e2[1] - e1[1] * e2[0] < 0:
        e2 = -e2
    return e1, e2


def _flood_lattice(P: np.ndarray, tree: cKDTree, seed: int, e1: np.ndarray, e2: np.ndarray) -> dict[tuple[int, int], int]:
    """Breadth-first growth: each site's neighbours predicted by its local basis (the
    step just taken replaces the corresponding vector), taken within 0.3 of a step."""
    assigned: dict[tuple[int, int], int] = {(0, 0): seed}
    used = {seed}
    basis = {(0, 0): (e1, e2)}
    queue = [(0, 0)]
    while queue:
        ij = queue.pop(0)
        p = P[assigned[ij]]
        b1, b2 = basis[ij]
        for di, dj, vec in ((1, 0, b1), (-1, 0, -b1), (0, 1, b2), (0, -1, -b2)):
            nij = (ij[0] + di, ij[1] + dj)
            if nij in assigned:
                continue
            dd, k = tree.query(p + vec)
            if dd < 0.3 * np.linalg.norm(vec) and int(k) not in used:
                assigned[nij] = int(k)
                used.add(int(k))
                step = P[int(k)] - p
                basis[nij] = (step * di, b2) if di else (b1, step * dj)
                queue.append(nij)
    return assigned


def _consolidate_lattice(P: np.ndarray, tree: cKDTree, assigned: dict[tuple[int, int], int]) -> dict[tuple[int, int], int]:
    """Homography consolidation: every lattice site near the assigned ones predicted by
    the homography from indices to the image, the nearest candidate within a quarter of
    the local spacing taken (each candidate once, nearest first), until stable."""
    for _ in range(4):
        keys = np.array(list(assigned.keys()), dtype=np.float64)
        idx = np.array([assigned[tuple(k)] for k in keys.astype(int)])
        H = _homography_fit(keys, P[idx])
        if H is None:
            break
        i0, j0 = keys.min(0).astype(int) - 1
        i1, j1 = keys.max(0).astype(int) + 1
        gi, gj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        sites = np.column_stack([gi.ravel(), gj.ravel()]).astype(np.float64)
        pred = _apply_h(H, sites)
        # local spacing at each site
        loc = np.linalg.norm(_apply_h(H, sites + [1, 0]) - pred, axis=1)
        loc2 = np.linalg.norm(_apply_h(H, sites + [0, 1]) - pred, axis=1)
        tol = 0.25 * np.minimum(loc, loc2)
        dd, kk = tree.query(pred)
        ok = dd < tol
        order = np.argsort(dd[ok])
        new: dict[tuple[int, int], int] = {}
        taken: set[int] = set()
        for s, k in zip(sites[ok][order].astype(int), kk[ok][order]):
            if int(k) in taken:
                continue
            taken.add(int(k))
            new[(int(s[0]), int(s[1]))] = int(k)
        if new == assigned:
            break
        assigned = new
        if len(assigned) < 4:
            break
    return assigned


def _unimodular_set(m: int = 2) -> list[np.ndarray]:
    r = range(-m, m + 1)
    return [np.array([[a, b], [c, d]]) for a in r for b in r for c in r for d in r if a * d - b * c == 1]


_UNIMODULAR = _unimodular_set()


def _normalise_labels(assigned: dict[tuple[int, int], int], P: np.ndarray) -> dict[tuple[int, int], int]:
    """Turn a lattice labelling in any reduced basis into the grid's own axes.

    Under strong tilt a diagonal of the grid can be shorter in the image than one of
    its axes, so the growth may label along a diagonal; the grid's rectangle is the
    labelling (among orientation-preserving unimodular changes of basis) with the
    smallest bounding box. Then a quarter turn makes axis 0 point closest to +u.
    """
    if len(assigned) < 4:
        return assigned
    keys = np.array(list(assigned.keys()))
    vals = list(assigned.values())
    best, bestU = None, None
    for U in _UNIMODULAR:
        k = keys @ U.T
        ext = k.max(0) - k.min(0) + 1
        score = (int(ext[0] * ext[1]), int(abs(U).sum()))
        if best is None or score < best:
            best, bestU = score, U
    keys = keys @ bestU.T
    H = _homography_fit(keys.astype(np.float64), P[vals])
    if H is not None:
        c = keys.mean(0)
        d0 = _apply_h(H, np.array([c + [0.5, 0], c - [0.5, 0]]))
        d0 = d0[0] - d0[1]
        rots = [np.array([[1, 0], [0, 1]]), np.array([[0, -1], [1, 0]]), np.array([[-1, 0], [0, -1]]), np.array([[0, 1], [-1, 0]])]
        # axis-0 image direction after (i, j) -> R (i, j): the image of R^-1 e0
        best_r, best_dot = rots[0], -np.inf
        for R in rots:
            e = np.linalg.inv(R) @ np.array([1.0, 0.0])
            de = _apply_h(H, np.array([c + 0.5 * e, c - 0.5 * e]))
            de = de[0] - de[1]
            dot = de[0] / (np.linalg.norm(de) + 1e-12)
            if dot > best_dot:
                best_dot, best_r = dot, R
        keys = keys @ best_r.T
    return {(int(a), int(b)): v for (a, b), v in zip(keys, vals)}


# ------------------------------------------------------------------------------------
# OpenCV seeding (blob detector + findCirclesGrid)

# OpenCV's blob detector is run on an image reduced so that its short side is at most
# this (a 3296 x 2472 frame: 4x); the dots keep >= ~8 px at the usual sizes and the
# multi-threshold detection stays well under a second.
_SEED_MAX_SIDE_PX = 800
# Threshold sweep of the blob detector (8-bit, after a 1 %..99 % stretch): fine enough
# that a dim dot on an unevenly lit sheet is a stable blob at several levels.
_BLOB_THRESHOLDS = (10, 245, 8)
# A larger origin dot is (origin / diameter)^2 times a dot's area; it is taken as the
# origin when its coarse area is at least this many times the grid's median.
_ORIGIN_AREA_RATIO = 1.5


def _stretch8(img: np.ndarray) -> np.ndarray:
    lo, hi = np.percentile(img, (1.0, 99.0))
    return np.clip((img - lo) * (255.0 / max(hi - lo, 1e-6)), 0, 255).astype(np.uint8)


def _blob_detector(dark: bool, min_area: float, max_area: float) -> "cv2.SimpleBlobDetector":
    p = cv2.SimpleBlobDetector_Params()
    p.minThreshold, p.maxThreshold, p.thresholdStep = map(float, _BLOB_THRESHOLDS)
    p.minRepeatability = 2
    p.minDistBetweenBlobs = 2.0
    p.filterByColor, p.blobColor = True, 0 if dark else 255
    p.filterByArea, p.minArea, p.maxArea = True, float(min_area), float(max_area)
    p.filterByCircularity, p.minCircularity = True, 0.55
    p.filterByConvexity, p.minConvexity = True, 0.85
    p.filterByInertia, p.minInertiaRatio = True, 0.15
    return cv2.SimpleBlobDetector_create(p)


@dataclass(frozen=True)
class _Seeds:
    """Dot candidates from OpenCV, at full-image scale; ``grid``: the ordered centres
    when ``findCirclesGrid`` found the whole grid (row-major, ``cols`` per row)."""

    centers: np.ndarray  # (M, 2)
    diameters: np.ndarray  # (M,)
    grid: np.ndarray | None


def _opencv_seeds(img: np.ndarray, rows: int, cols: int, dark: bool, asymmetric: bool, min_area_px: float) -> _Seeds:
    h, w = img.shape
    scale = max(1, int(np.ceil(min(h, w) / _SEED_MAX_SIDE_PX)))
    small = cv2.resize(img, (w // scale, h // scale), interpolation=cv2.INTER_AREA) if scale > 1 else img
    u8 = _stretch8(small)
    det = _blob_detector(dark, max(6.0, min_area_px / scale**2 / 3), 0.25 * small.size / max(rows * cols, 1))
    kps = det.detect(u8)
    f = lambda q: (q + 0.5) * scale - 0.5  # noqa: E731  (pixel-centre convention)
    c = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)
    dia = np.array([k.size for k in kps], dtype=np.float64)
    grid = None
    flags = [cv2.CALIB_CB_ASYMMETRIC_GRID] if asymmetric else [cv2.CALIB_CB_SYMMETRIC_GRID]
    flags.append(flags[0] | cv2.CALIB_CB_CLUSTERING)
    if len(c) >= rows * cols:
        for fl in flags:
            try:
                ok, centers = cv2.findCirclesGrid(u8, (cols, rows), flags=fl, blobDetector=det)
            except cv2.error:
                ok = False
            if ok:
                grid = f(centers.reshape(-1, 2).astype(np.float64))
                break
    if grid is None:
        # OpenCV as it comes (its default blob detector, full resolution, dark blobs)
        full = _stretch8(img) if dark else 255 - _stretch8(img)
        for fl in flags:
            try:
                ok, centers = cv2.findCirclesGrid(full, (cols, rows), flags=fl)
            except cv2.error:
                ok = False
            if ok:
                grid = centers.reshape(-1, 2).astype(np.float64)
                break
    return _Seeds(f(c), dia * scale, grid)


def _local_ellipse(img: np.ndarray, center: np.ndarray, radius: float, dark: bool) -> Ellipse | None:
    """Coarse ellipse of the dot around ``center``: Otsu threshold in a window of about
    twice the dot's size (so uneven light does not matter), the component under the
    centre, its contour fitted by an ellipse."""
    h, w = img.shape
    half = int(np.ceil(1.8 * radius)) + 3
    cx, cy = int(round(center[0])), int(round(center[1]))
    if not (0 <= cx < w and 0 <= cy < h):
        return None
    x0, y0 = max(cx - half, 0), max(cy - half, 0)  # the window, clipped to the image
    x1, y1 = min(cx + half + 1, w), min(cy + half + 1, h)
    win = _stretch8(img[y0:y1, x0:x1])
    _, m = cv2.threshold(win, 0, 1, (cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY) + cv2.THRESH_OTSU)
    n, lab = cv2.connectedComponents(m, connectivity=8)
    k = lab[cy - y0, cx - x0]
    if k == 0:
        return None
    comp = (lab == k).astype(np.uint8)
    if comp[0].any() or comp[-1].any() or comp[:, 0].any() or comp[:, -1].any():
        return None  # runs out of the window (not an isolated dot) or into the image border (not whole)
    cs, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    if len(c) < 8:
        return None
    try:
        e = fit_ellipse(c + [x0, y0])
    except EllipseFitError:
        return None
    if e.b < 1.5 or e.a / e.b > 8.0 or np.hypot(*(e.center - center)) > max(0.5 * e.b, 1.5):
        return None
    return e


def _dedupe(centers: np.ndarray, radii: np.ndarray, ellipses: list) -> list[int]:
    """Indices of candidates left when each one within half a radius of an earlier one is dropped."""
    keep: list[int] = []
    if len(centers) == 0:
        return keep
    tree = cKDTree(centers)
    gone = np.zeros(len(centers), bool)
    for i in range(len(centers)):
        if gone[i] or ellipses[i] is None:
            continue
        keep.append(i)
        for j in tree.query_ball_point(centers[i], 0.5 * max(radii[i], 1.0)):
            if j != i:
                gone[j] = True
    return keep


def _best_lattice(P: np.ndarray, rows: int, cols: int, n_seeds: int = 12):
    """The largest lattice that fits a ``rows × cols`` grid, grown from several seeds
    (the candidates nearest the median first): clutter near the median cannot spoil it.
    Returns ``(assigned, extent of the largest lattice too big for the grid or None)``."""
    if len(P) < 4:
        return {}, None
    order = np.argsort(np.linalg.norm(P - np.median(P, axis=0), axis=1))
    best: dict[tuple[int, int], int] = {}
    too_big, lim = None, sorted((rows, cols))
    for s in order[: min(n_seeds, len(P))]:
        a = _grow_lattice(P, int(s))
        if len(a) <= max(len(best), too_big[2] if too_big else 0) or len(a) < 4:
            continue
        keys = np.array(list(a.keys()))
        ext = (int(np.ptp(keys[:, 0])) + 1, int(np.ptp(keys[:, 1])) + 1)
        if sorted(ext)[0] <= lim[0] and sorted(ext)[1] <= lim[1]:
            best = a
            if len(best) == rows * cols:
                break
        else:
            too_big = (*ext, len(a))
    if too_big is not None and too_big[2] <= len(best):
        too_big = None
    return best, too_big


_ROTATIONS = (((1, 0), (0, 1)), ((0, -1), (1, 0)), ((-1, 0), (0, -1)), ((0, 1), (-1, 0)))


def _place(assigned: dict[tuple[int, int], int], rows: int, cols: int, origin: int | None) -> dict[tuple[int, int], int] | None:
    """Lattice keys ``(i, j)`` -> grid ``(col, row)`` inside ``cols × rows``.

    With the origin dot's candidate index ``origin``: the one quarter turn that puts the
    origin at ``(0, 0)`` and every dot inside the grid (None if there is none). Without:
    axis 0 stays the image's +u direction (:func:`_normalise_labels`), swapped for a
    non-square grid when needed, and the visible corner becomes ``(0, 0)``.
    """
    keys = np.array(list(assigned.keys()))
    vals = list(assigned.values())
    if origin is not None:
        o = keys[vals.index(origin)]
        for R in _ROTATIONS:
            k = (keys - o) @ np.array(R).T
            if k.min() >= 0 and np.all(k[:, 0] < cols) and np.all(k[:, 1] < rows):
                return {(int(a), int(b)): v for (a, b), v in zip(k, vals)}
        return None
    ni, nj = np.ptp(keys[:, 0]) + 1, np.ptp(keys[:, 1]) + 1
    if not (ni <= cols and nj <= rows):
        if ni <= rows and nj <= cols:
            keys = keys @ np.array(_ROTATIONS[1]).T  # a quarter turn keeps the handedness
        else:
            return None
    keys = keys - keys.min(axis=0)
    return {(int(a), int(b)): v for (a, b), v in zip(keys, vals)}


def detect_circle_grid(
    image: np.ndarray,
    rows: int = 7,
    cols: int = 7,
    *,
    min_area_px: float = 30.0,
    max_dot_px: float | None = None,
    min_fraction: float = 0.5,
    polarity: str = "dark",
    layout: str = "symmetric",
    origin_dot: bool = False,
) -> list[GridDot]:
    """Find and order a ``rows × cols`` circle grid; sub-pixel centres.

    1. *Seeds* (what OpenCV does well): ``SimpleBlobDetector`` tuned for small, dim dots
       on a reduced, contrast-stretched copy, and ``cv2.findCirclesGrid`` (symmetric or
       asymmetric, plain then with ``CALIB_CB_CLUSTERING``), which orders a whole grid
       even among clutter.
    2. *Candidates* when OpenCV does not find the whole grid: the blobs of the
       background-divided threshold (module docstring) and the detector's keypoints,
       each given a coarse ellipse by a local Otsu threshold; ordered by the lattice
       growth from several seeds (a grid partly out of view, or among clutter).
    3. *Centres*: every dot refined by :func:`fit_dot_ellipses` (the sub-pixel edge fit);
       the calibration removes the perspective bias of the ellipse centre.

    ``polarity``: ``"dark"`` dots on a bright ground, ``"bright"`` (white on black) or
    ``"auto"`` (both tried, the more complete kept). ``origin_dot``: the grid's origin dot
    is larger (the modified circle grid): when it is seen, the labels are absolute
    (``GridDot.absolute``), ``(0, 0)`` at that dot, even for a grid partly out of view;
    when it is not, they are relative to the visible corner as without it. ``layout="asymmetric"``: OpenCV's
    asymmetric grid (:mod:`.model`), found whole only.

    Returns the visible dots with their ``row``/``col`` (a partial grid: at least
    ``min_fraction`` of the dots and 3 rows and columns). Raises
    :class:`CircleGridNotFound` with the reason otherwise.
    """
    if polarity not in ("dark", "bright", "auto"):
        raise ValueError(f"polarity must be 'dark', 'bright' or 'auto', got {polarity!r}")
    if layout not in ("symmetric", "asymmetric"):
        raise ValueError(f"layout must be 'symmetric' or 'asymmetric', got {layout!r}")
    img = as_float_image(image)
    tries = (True, False) if polarity == "auto" else ((polarity == "dark"),)
    best, err = None, None
    for dark in tries:
        try:
            dots = _detect_grid_one(img, rows, cols, dark, layout, origin_dot, min_area_px, max_dot_px, min_fraction)
        except CircleGridNotFound as exc:
            err = exc if err is None else err
            continue
        if best is None or len(dots) > len(best):
            best = dots
        if len(best) == rows * cols:
            break
    if best is None:
        raise err
    return best


# OpenCV's ordered grid is kept only when the dots it names are distinct and lie on a
# plane lattice: every dot within this share of the local spacing of the homography
# from grid indices to the image (a lens's distortion over a grid stays far below).
_GRID_HOMOGRAPHY_TOL = 0.35


def _grid_inconsistency(ells: list, rows: int, cols: int, layout: str) -> str | None:
    """Why the ellipses of an ordered grid (row-major) cannot be the grid's dots, or
    None: two grid points outlined as the same dot (``findCirclesGrid`` sometimes names
    a dot twice and skips its neighbour), or a dot off the lattice."""
    k = np.array([i for i, e in enumerate(ells) if e is not None])
    if len(k) < 4:
        return "too few of its dots could be outlined"
    C = np.array([ells[i].center for i in k])
    b = np.median([ells[i].b for i in k])
    if cKDTree(C).query_pairs(max(1.0, 0.5 * b)):
        return "two of its grid points are the same dot"
    r, c = k // cols, k % cols
    ij = np.column_stack([(2 * c + r % 2) if layout == "asymmetric" else c, r]).astype(np.float64)
    H = _homography_fit(ij, C)
    if H is None:
        return "its dots do not determine a homography"
    res = np.linalg.norm(_apply_h(H, ij) - C, axis=1)
    spacing = np.median(cKDTree(C).query(C, k=2)[0][:, 1])
    if res.max() > _GRID_HOMOGRAPHY_TOL * spacing:
        return f"a dot lies {res.max():.1f} px off the lattice (spacing {spacing:.1f} px)"
    return None


def _detect_grid_one(img, rows, cols, dark, layout, origin_dot, min_area_px, max_dot_px, min_fraction) -> list[GridDot]:
    """One polarity of :func:`detect_circle_grid`: OpenCV's ordered grid when it is
    consistent, else the dots ordered by the lattice growth; then placed in the grid and
    refined."""
    work = img if dark else (float(img.max()) - img)  # bright dots: the same problem inverted
    seeds = _opencv_seeds(img, rows, cols, dark, layout == "asymmetric", min_area_px)
    if layout == "symmetric":
        _refuse_larger_lattice(seeds, rows, cols)
    ordered = _opencv_ordered(work, seeds, rows, cols, layout)
    if ordered is not None and layout == "asymmetric":
        return _refined(img, dark, *ordered, absolute=False)
    if ordered is not None:
        assigned, ellipses = ordered
    elif layout == "asymmetric":
        raise CircleGridNotFound(
            f"no whole {cols}x{rows} asymmetric circle grid found (an asymmetric grid must be entirely in view)"
        )
    else:
        assigned, ellipses = _own_ordering(work, seeds, rows, cols, dark, min_area_px, max_dot_px, min_fraction)
    placed, origin = _placed_in_grid(assigned, ellipses, rows, cols, origin_dot, min_fraction)
    return _refined(img, dark, placed, ellipses, absolute=origin is not None)


def _refuse_larger_lattice(seeds: "_Seeds", rows: int, cols: int) -> None:
    """findCirclesGrid also accepts a sub-grid of a larger grid: refuse a lattice that
    goes on beyond the expected size (wrong rows/cols, or two grids in view) by at least
    a whole further row or column (a stray blob on a lattice site is clutter)."""
    n_exp = rows * cols
    if seeds.grid is None or len(seeds.centers) <= n_exp:
        return
    seed = int(np.argmin(np.linalg.norm(seeds.centers - np.median(seeds.grid, axis=0), axis=1)))
    a = _grow_lattice(seeds.centers, seed)
    if len(a) >= n_exp + min(rows, cols):
        keys = np.array(list(a.keys()))
        raise CircleGridNotFound(
            f"the dots form a {int(np.ptp(keys[:, 0])) + 1}x{int(np.ptp(keys[:, 1])) + 1} lattice, larger than the "
            f"expected {cols}x{rows}: check the target's rows/cols or remove other circles from view"
        )


def _opencv_ordered(work, seeds: "_Seeds", rows: int, cols: int, layout: str):
    """OpenCV's ordered grid as ``(labels (col, row) -> index, coarse ellipses)``, or
    None when it found none or its grid is not consistent (a symmetric grid is then
    ordered by :func:`_own_ordering`; an asymmetric one raises)."""
    if seeds.grid is None:
        return None
    P = seeds.grid
    rad = np.full(len(P), np.median(seeds.diameters) / 2 if len(seeds.diameters) else 3.0)
    if len(seeds.centers):
        d, k = cKDTree(seeds.centers).query(P)
        rad = np.where(d < 3 * rad, seeds.diameters[k] / 2, rad)
    ells = [_local_ellipse(work, p, r, True) for p, r in zip(P, rad)]
    why = _grid_inconsistency(ells, rows, cols, layout)
    if why is not None:
        if layout == "asymmetric":
            raise CircleGridNotFound(f"the asymmetric grid OpenCV ordered is not consistent: {why}")
        return None
    if layout == "asymmetric":
        if any(e is None for e in ells):
            raise CircleGridNotFound("the asymmetric grid's dots could not all be outlined")
        return {(k % cols, k // cols): k for k in range(rows * cols)}, ells
    assigned = {(k % cols, k // cols): k for k, e in enumerate(ells) if e is not None}
    return _normalise_labels(assigned, P), ells


def _own_ordering(work, seeds: "_Seeds", rows, cols, dark, min_area_px, max_dot_px, min_fraction):
    """The candidates (background-divided blobs and OpenCV's keypoints, deduplicated)
    ordered by the lattice growth from several seeds: ``(labels, coarse ellipses)``."""
    n_exp = rows * cols
    blobs = _blob_candidates(_dark_mask(work, max_dot_px), min_area_px)
    cand_c = [b.center for b in blobs]
    cand_e: list = [b.ellipse for b in blobs]
    for p, dm in zip(seeds.centers, seeds.diameters):
        cand_c.append(p)
        cand_e.append(_local_ellipse(work, p, dm / 2, True))
    if not cand_c:
        raise CircleGridNotFound(
            f"found no whole {'dark' if dark else 'bright'} circles; is the grid in view, in focus and lit?"
        )
    C = np.array(cand_c, dtype=np.float64)
    R = np.array([e.b if e is not None else 0.0 for e in cand_e])
    keep = _dedupe(C, R, cand_e)
    if len(keep) < 9:
        raise CircleGridNotFound(
            f"found {len(keep)} whole {'dark' if dark else 'bright'} circles, a {rows}x{cols} grid needs at least "
            f"{max(9, int(np.ceil(min_fraction * n_exp)))}: is the grid in view, in focus and lit?"
        )
    ellipses = [cand_e[k] for k in keep]
    P = C[keep]
    areas = np.array([e.a * e.b for e in ellipses])
    med = np.median(areas)
    sel = np.nonzero((areas > med / 6) & (areas < med * 6))[0]
    assigned, too_big = _best_lattice(P[sel], rows, cols)
    if too_big is not None:
        raise CircleGridNotFound(
            f"the dots form a {too_big[0]}x{too_big[1]} lattice, larger than the expected {cols}x{rows}: "
            "check the target's rows/cols or remove other circles from view"
        )
    return {k: int(sel[v]) for k, v in assigned.items()}, ellipses


def _placed_in_grid(assigned, ellipses, rows, cols, origin_dot: bool, min_fraction: float):
    """The lattice placed in the ``cols × rows`` grid (at the origin dot when it is
    seen): ``(placed labels, origin candidate or None)``; raises when too few dots or
    rows/columns are left, or the lattice does not fit."""
    n_exp = rows * cols
    if len(assigned) < 9:
        raise CircleGridNotFound("the circles found do not form a regular grid")
    origin = None
    if origin_dot:
        idx = np.array(list(assigned.values()))
        areas = np.array([ellipses[k].a * ellipses[k].b for k in idx])
        top = int(np.argmax(areas))
        if areas[top] >= _ORIGIN_AREA_RATIO * np.median(areas):
            origin = int(idx[top])
    placed = _place(assigned, rows, cols, origin)
    if placed is None:
        raise CircleGridNotFound(
            f"the dots form a lattice that does not fit the expected {cols}x{rows} grid"
            + (" with the origin dot at a corner" if origin is not None else "")
            + ": check the target's rows/cols or remove other circles from view"
        )
    if len(placed) < max(9, min_fraction * n_exp):
        raise CircleGridNotFound(
            f"only {len(placed)} of the {n_exp} grid dots are visible whole (at least "
            f"{int(np.ceil(min_fraction * n_exp))} needed)"
        )
    keys = np.array(list(placed.keys()))
    if len(np.unique(keys[:, 0])) < 3 or len(np.unique(keys[:, 1])) < 3:
        raise CircleGridNotFound("the visible dots span fewer than 3 rows or columns")
    return placed, origin


# Passes of the sub-pixel edge fit over each grid dot (each one re-samples the edge
# along the previous pass's ellipse).
_REFINE_ITERATIONS = 2


def _refined(img, dark, placed: dict[tuple[int, int], int], ellipses, absolute: bool = False) -> list[GridDot]:
    """Sub-pixel ellipses of the placed dots (``(col, row) -> candidate index``)."""
    items = sorted(placed.items(), key=lambda kv: (kv[0][1], kv[0][0]))
    fits = fit_dot_ellipses(img, [ellipses[k] for _, k in items], dark_inside=dark, iterations=_REFINE_ITERATIONS, shared=True)
    dots: list[GridDot] = []
    for ((i, j), _), r in zip(items, fits):
        if r is None:
            continue
        e, n, rms = r
        dots.append(GridDot(center_px=(float(e.center[0]), float(e.center[1])), ellipse=e, n_edge_points=n,
                            residual_px=rms, row=int(j), col=int(i), absolute=absolute))
    return dots


def grid_is_complete(dots: list[GridDot], rows: int, cols: int) -> bool:
    """True when every dot of the ``rows × cols`` grid was found."""
    return len({(d.row, d.col) for d in dots}) == rows * cols
