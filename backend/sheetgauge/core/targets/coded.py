"""12-bit ring-coded targets ([Zhang2020]): detection, decoding, and two centres.

A target is a bright central circle and, around it, a ring of 12 sectors (bit 1 bright)
on a dark ground; the code convention is in :mod:`codes`. For each target the detector
gives

* ``ellipse_center_px``: the centre of the Halir–Flusser ellipse fitted to the central
  circle's sub-pixel edge (biased under tilt: the ellipse centre is not the projected
  circle centre), and
* ``center_px``: [Zhang2020]'s centre from the ring's *radial edges*. Straight lines
  through the circle's centre stay straight lines through its image, so the image of
  the centre is the common point of the radial edges' images, free of the ellipse bias.

Radial-edge centre ([Zhang2020], sec. 2)
--------------------------------------
1. *Segmentation by a rotating line*: for each connected bright run of the ring, the
   line through the ellipse centre and the run's centroid is turned about the centre in
   both directions in fixed steps up to 180°; on each side the angle at which the most
   contour points of the run lie within a distance threshold of the line gives one
   radial edge (its points, then a straight-line refit to them).
2. *Gaussian sub-pixel location* (eq. 1) of each radial edge along its normal, on
   samples spaced 0.5 px along the edge, away from the corners where it meets the arcs.
3. *Centre through the parameter space*: each pair of sub-pixel points of one edge is
   a line, i.e. a point ``(θ, ρ)`` of the Hough space (the intersection of the two
   points' sinusoids ``ρ = x cos θ + y sin θ``); the lines through the centre
   ``(x0, y0)`` lie on the sinusoid ``ρ = x0 cos θ + y0 sin θ``, which is fitted to those
   intersection points with RANSAC (eq. 2 for the number of draws), then refined on the
   inliers. A last step (beyond the paper) refines the centre as the common point of
   the pencil of radial lines by least squares on the edge points themselves, which is
   the maximum-likelihood estimate for independent edge-point errors.

Decoding samples the ring in the central ellipse's affine frame, finds the 30° sector
phase from the bright/dark transitions, and reads each sector by majority; once the
radial centre is known it is re-read in the exact projective frame (the polar of the
centre w.r.t. the central conic is the vanishing line of the target's plane). A target
whose transitions do not sit on the 30° grid, whose sectors are not clean, or whose
code is not valid is rejected, never guessed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from sheetgauge.core.ellipses import (
    Ellipse,
    EllipseFitError,
    conic_matrix,
    conic_normals,
    ellipse_affine_frame,
    fit_ellipse,
    sampson_distance,
)
from sheetgauge.core.targets._subpixel import as_float_image, refine_edge_model, sample_image
from sheetgauge.core.targets.circle_grid import fit_dot_ellipse
from sheetgauge.core.targets.codes import N_BITS, bright_runs, canonical_code, is_valid_code

__all__ = ["CodedTarget", "detect_coded_targets", "radial_center"]

_SECTOR = 2 * np.pi / N_BITS


@dataclass(frozen=True)
class CodedTarget:
    """A decoded ring-coded target."""

    code: int
    center_px: tuple[float, float]
    ellipse_center_px: tuple[float, float]
    method: str  # "radial" ([Zhang2020] radial edges) or "ellipse" (fallback)
    ellipse: Ellipse = field(repr=False)
    n_radial_edges: int = 0
    radial_residual_px: float = float("nan")
    contrast: float = 0.0
    bits: tuple[bool, ...] = field(default=(), repr=False)
    n_center_points: int = 0
    # the ring's inner and outer boundary ellipses fitted to their bright arcs:
    # (radius / centre radius, Ellipse, weight = 1 / centre variance in edge-point
    # variances; the full central circle's is n_center_points / 4)
    ring_ellipses: tuple = field(default=(), repr=False)
    # beyond [Zhang2020]: the three concentric circles' ellipse centres extrapolated to
    # radius 0 (the perspective offset of an ellipse centre grows as r² to first order)
    concentric_center_px: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        return {
            "code": int(self.code),
            "center_px": [float(self.center_px[0]), float(self.center_px[1])],
            "ellipse_center_px": [float(self.ellipse_center_px[0]), float(self.ellipse_center_px[1])],
            "method": self.method,
            "n_radial_edges": int(self.n_radial_edges),
            "radial_residual_px": None if not np.isfinite(self.radial_residual_px) else float(self.radial_residual_px),
            "contrast": float(self.contrast),
            "concentric_center_px": None
            if self.concentric_center_px is None
            else [float(self.concentric_center_px[0]), float(self.concentric_center_px[1])],
        }


# ------------------------------------------------------------------------------------
# bright mask


def _bright_mask(img: np.ndarray, window_px: float | None) -> tuple[np.ndarray, float]:
    h, w = img.shape
    scale = 4 if min(h, w) >= 1200 else (2 if min(h, w) >= 400 else 1)
    small = cv2.resize(img, (w // scale, h // scale), interpolation=cv2.INTER_AREA) if scale > 1 else img
    win = window_px if window_px else min(h, w) / 5.0
    k = int(max(5, win / scale)) | 1
    ker = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
    lo = cv2.erode(small, ker)
    hi = cv2.dilate(small, ker)
    lo = cv2.blur(lo, (k, k))
    hi = cv2.blur(hi, (k, k))
    if scale > 1:
        lo = cv2.resize(lo, (w, h), interpolation=cv2.INTER_LINEAR)
        hi = cv2.resize(hi, (w, h), interpolation=cv2.INTER_LINEAR)
    full = float(np.percentile(img, 99.5) - np.percentile(img, 0.5))
    mid = (lo + hi) / 2
    mask = (img > mid) & ((hi - lo) > 0.25 * full)
    return mask.astype(np.uint8), full


# ------------------------------------------------------------------------------------
# decoding


@dataclass(frozen=True)
class _Decoded:
    bits: tuple[bool, ...]  # b0..b11 from the frame's sector 0 (phase ``phase``)
    phase: float  # frame angle of the boundary before sector 0
    contrast: float
    dark: float
    bright: float


def _decode(
    img: np.ndarray,
    to_image,
    ri: float,
    ro: float,
    min_contrast: float,
    phase_tol_deg: float = 7.0,
    agree: float = 0.9,
) -> _Decoded | str:
    """Read the ring through ``to_image(rho, t) -> (N, 2) px`` (rho = 1 at the central
    circle's rim, t the frame angle, increasing clockwise on screen). Returns the bits or
    the reason for rejecting."""
    h, w = img.shape
    nt = 720
    t = np.arange(nt) * (2 * np.pi / nt)
    rhos = ri + (ro - ri) * np.array([0.3, 0.5, 0.7])
    ring_px = np.stack([to_image(np.full(nt, r), t) for r in rhos])  # (3, nt, 2)
    outer_px = to_image(np.full(nt, ro), t)
    if (
        np.any(outer_px < 1.0)
        or np.any(outer_px[:, 0] > w - 2.0)
        or np.any(outer_px[:, 1] > h - 2.0)
    ):
        return "ring not entirely inside the image"
    ring = sample_image(img, ring_px)  # (3, nt)
    disc = sample_image(img, to_image(np.full(90, 0.5), t[::8]))
    gap = sample_image(img, to_image(np.full(180, (1 + ri) / 2), t[::4]))
    bright = float(np.median(disc))
    dark = float(np.median(gap))
    contrast = bright - dark
    if contrast < min_contrast:
        return f"contrast {contrast:.1f} grey levels below {min_contrast:.1f}"
    if np.percentile(gap, 95) > dark + 0.5 * contrast:
        return "the gap between the central circle and the ring is not dark"
    mid = (bright + dark) / 2
    b = ring[1] > mid
    if b.all() or not b.any():
        return "the ring has no bright/dark transitions"
    trans = np.nonzero(b != np.roll(b, 1))[0]
    # transition angle: half-way between the two samples
    ta = (trans - 0.5) * (2 * np.pi / nt)
    z = np.exp(1j * N_BITS * ta).mean()
    if abs(z) < 0.5:
        return "ring transitions are not on a 30-degree sector grid"
    phase = np.angle(z) / N_BITS
    dev = np.angle(np.exp(1j * N_BITS * (ta - phase))) / N_BITS
    if np.max(np.abs(dev)) > np.radians(phase_tol_deg):
        return f"a ring transition is {np.degrees(np.max(np.abs(dev))):.1f} deg off the sector grid"
    # read sectors at their centres, +-10 deg, on the three radii
    bits = []
    for k in range(N_BITS):
        c = phase + (k + 0.5) * _SECTOR
        d = np.abs(np.angle(np.exp(1j * (t - c))))
        sel = d < np.radians(10)
        v = ring[:, sel] > mid
        f = v.mean()
        if agree > f > 1 - agree:
            return f"sector {k} is neither clearly bright nor dark ({f:.0%} bright samples)"
        bits.append(bool(f >= 0.5))
    return _Decoded(bits=tuple(bits), phase=float(phase), contrast=contrast, dark=dark, bright=bright)


def _affine_map(e: Ellipse):
    E = ellipse_affine_frame(e)
    c = e.center

    def to_image(rho, t):
        u = np.stack([rho * np.cos(t), rho * np.sin(t)], -1)
        return c + u @ E.T

    return to_image


def _projective_map(e: Ellipse, p: np.ndarray):
    """Map (rho, t) of the rectified target frame (central circle = unit circle, centre
    at ``p``) to the image, using the vanishing line = polar of ``p`` w.r.t. the conic."""
    Q = conic_matrix(e.coeffs)
    # coordinates centred at p
    Tp = np.array([[1, 0, p[0]], [0, 1, p[1]], [0, 0, 1.0]])
    Qc = Tp.T @ Q @ Tp
    line = Qc @ np.array([0, 0, 1.0])  # polar of the origin (= p)
    if abs(line[2]) < 1e-300:
        return None
    line = line / line[2]
    T = np.array([[1, 0, 0], [0, 1, 0], [line[0], line[1], 1.0]])
    Ti = np.linalg.inv(T)
    Q1 = Ti.T @ Qc @ Ti  # centred at the origin now: Q1[:2, 2] ~ 0
    M = Q1[:2, :2]
    f = -Q1[2, 2]
    if f == 0:
        return None
    M = M / f
    ev, V = np.linalg.eigh(M)
    if np.any(ev <= 0):
        return None
    S = V @ np.diag(np.sqrt(ev)) @ V.T  # x_rect = S x1
    Si = np.linalg.inv(S)
    A = Tp @ Ti  # homogeneous: rectified-unnormalised x1 -> image

    def to_image(rho, t):
        x1 = np.stack([rho * np.cos(t), rho * np.sin(t)], -1) @ Si.T
        X = np.column_stack([x1, np.ones(len(x1))]) @ A.T
        return X[:, :2] / X[:, 2:3]

    return to_image


# ------------------------------------------------------------------------------------
# radial edges


def _rotating_line_edges(contour: np.ndarray, c: np.ndarray, thr: float, step_deg: float = 0.5):
    """[Zhang2020], sec. 2 step 1: the two radial edges of one bright run."""
    q = contour - c
    cen = q.mean(0)
    psi0 = np.arctan2(cen[1], cen[0])
    d = np.radians(np.arange(step_deg, 180.0 + 1e-9, step_deg))
    out = []
    for sgn in (1.0, -1.0):
        psi = psi0 + sgn * d  # (K,)
        cs, sn = np.cos(psi), np.sin(psi)
        along = q[:, 0][None] * cs[:, None] + q[:, 1][None] * sn[:, None]
        dist = np.abs(-q[:, 0][None] * sn[:, None] + q[:, 1][None] * cs[:, None])
        near = (dist < thr) & (along > 0)
        cnt = near.sum(1)
        k = int(np.argmax(cnt))
        if cnt[k] < 4:
            return None
        out.append((float(psi[k]), q[near[k]] + c))
    return out


def _fit_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - m)
    return m, vt[0]


def _pencil_fit(points: list[np.ndarray], c0: np.ndarray, iters: int = 50) -> tuple[np.ndarray, float, np.ndarray]:
    """Common point ``c`` of a pencil of lines fitted to the lines' points: Gauss–Newton
    on ``(c, θ_1 … θ_J)`` minimising the squared point-to-line distances, each line
    ``j`` constrained through ``c`` with normal ``n_j = (−sin θ_j, cos θ_j)``."""
    c = c0.astype(np.float64).copy()
    th = []
    for P in points:
        q = P - c
        _, V = np.linalg.eigh(q.T @ q)
        d = V[:, 1]
        th.append(np.arctan2(d[1], d[0]))
    th = np.array(th)
    lab = np.concatenate([np.full(len(P), j) for j, P in enumerate(points)])
    X = np.concatenate(points)
    J = len(points)
    for _ in range(iters):
        n = np.column_stack([-np.sin(th), np.cos(th)])[lab]
        dvec = np.column_stack([np.cos(th), np.sin(th)])[lab]
        q = X - c
        r = (q * n).sum(1)
        A = np.zeros((len(X), 2 + J))
        A[:, :2] = -n
        A[np.arange(len(X)), 2 + lab] = -(q * dvec).sum(1)
        step = np.linalg.lstsq(A, -r, rcond=None)[0]
        c = c + step[:2]
        th = th + step[2:]
        if np.max(np.abs(step[:2])) < 1e-10:
            break
    n = np.column_stack([-np.sin(th), np.cos(th)])
    res = ((X - c) * n[lab]).sum(1)
    return c, float(np.sqrt(np.mean(res**2))), n


# RANSAC on the Hough sinusoid ([Zhang2020], eq. 2): success probability, inlier share,
# sample size, and a floor on the draws; two pair lines closer than this determinant
# to parallel give no centre
_RANSAC_P = 0.999
_RANSAC_INLIERS = 0.5
_RANSAC_SAMPLE = 2
_RANSAC_MIN_DRAWS = 40
_MIN_PAIR_DET = 0.2
# a pair line is an inlier within this many robust spreads of the centre (at least
# the floor, px); a centre needs this many inlier pair lines
_INLIER_SPREADS = 2.5
_INLIER_FLOOR_PX = 0.5
_MIN_INLIER_LINES = 4
# an edge belongs to the pencil within this many standard deviations of its line's
# offset at the centre (at least the floor, px)
_PENCIL_SDS = 5.0
_PENCIL_FLOOR_PX = 0.3
# an edge with fewer sub-pixel points than this gives no pair lines
_MIN_EDGE_POINTS = 4


def radial_center(
    edges: list[np.ndarray], c0: np.ndarray, *, rng: np.random.Generator | None = None, tol_px: float | None = None
) -> tuple[np.ndarray, float, np.ndarray]:
    """Centre from radial edge points through the Hough parameter space with RANSAC
    ([Zhang2020], sec. 2 step 3), then the pencil refinement.

    ``edges`` is one ``(n_j, 2)`` array of sub-pixel points per radial edge. Returns
    ``(center, rms_point_to_line_px, inlier_edge_mask)``.
    """
    rng = rng or np.random.default_rng(12345)
    th, rho, lab, sig_pt = _pair_lines(edges)
    c = _ransac_centre(th, rho, lab, np.asarray(c0, dtype=np.float64), rng, tol_px)
    ok = _pencil_members(edges, c, sig_pt)
    if ok.sum() < 2:
        raise ValueError("fewer than two radial edges pass through a common centre")
    for _ in range(2):
        c, rms, nr = _pencil_fit([edges[j] for j in range(len(edges)) if ok[j]], c)
    return c, rms, ok


def _pair_lines(edges: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """Every pair of points of one edge at least half the edge apart, as a line
    ``(θ, ρ)`` of the Hough space: the normal angle and offset of the pair line, and
    the edge it came from. Also each edge's point scatter about its own line (px;
    ``inf`` for an edge too short to use)."""
    th_list, rho_list, lab = [], [], []
    sig_pt = []
    for j, P in enumerate(edges):
        n = len(P)
        if n < _MIN_EDGE_POINTS:
            sig_pt.append(np.inf)
            continue
        # order along the edge, pair points at least half the edge apart
        m, dvec = _fit_line(P)
        s = (P - m) @ dvec
        sig_pt.append(float(np.std((P - m) @ np.array([-dvec[1], dvec[0]]))) + 1e-4)
        P = P[np.argsort(s)]
        ia, ib = np.triu_indices(n, k=max(1, n // 2))
        v = P[ib] - P[ia]
        th = np.arctan2(v[:, 0], -v[:, 1])  # normal angle of the pair line
        rho = P[ia, 0] * np.cos(th) + P[ia, 1] * np.sin(th)
        th_list.append(th)
        rho_list.append(rho)
        lab.append(np.full(len(th), j))
    if len(th_list) < 2:
        raise ValueError("fewer than two usable radial edges")
    return np.concatenate(th_list), np.concatenate(rho_list), np.concatenate(lab), sig_pt


def _ransac_centre(
    th: np.ndarray, rho: np.ndarray, lab: np.ndarray, c0: np.ndarray, rng: np.random.Generator,
    tol_px: float | None,
) -> np.ndarray:
    """RANSAC on the sinusoid ``ρ = x0 cos θ + y0 sin θ`` (eq. 2), each draw two pair
    lines of different edges, then least squares on the best draw's inliers. A pair
    line's distance from the centre is scored relative to the spread of all pair lines
    (robust scale) unless ``tol_px`` is given, so the tolerance follows the noise."""
    A = np.column_stack([np.cos(th), np.sin(th)])

    def inlier_tol(r):
        return tol_px if tol_px is not None else max(_INLIER_FLOOR_PX, _INLIER_SPREADS * np.median(r))

    m_iter = int(np.ceil(np.log(1 - _RANSAC_P) / np.log(1 - _RANSAC_INLIERS**_RANSAC_SAMPLE)))
    best_score, best_c = -1.0, c0
    labs = np.unique(lab)
    for _ in range(max(m_iter, _RANSAC_MIN_DRAWS)):
        j1, j2 = rng.choice(labs, 2, replace=False)
        i1 = rng.choice(np.nonzero(lab == j1)[0])
        i2 = rng.choice(np.nonzero(lab == j2)[0])
        M = A[[i1, i2]]
        if abs(np.linalg.det(M)) < _MIN_PAIR_DET:
            continue
        c = np.linalg.solve(M, rho[[i1, i2]])
        r = np.abs(A @ c - rho)
        score = float((r < inlier_tol(r)).sum())
        if score > best_score:
            best_score, best_c = score, c
    if best_score < _MIN_INLIER_LINES:
        raise ValueError("RANSAC found no consistent centre of the radial edges")
    r = np.abs(A @ best_c - rho)
    inl = r < inlier_tol(r)
    return np.linalg.lstsq(A[inl], rho[inl], rcond=None)[0]


def _pencil_members(edges: list[np.ndarray], c: np.ndarray, sig_pt: list[float]) -> np.ndarray:
    """Which edges belong to the pencil through ``c``: those whose own line passes the
    centre within what their points' scatter allows."""
    ok = np.zeros(len(edges), bool)
    for j, P in enumerate(edges):
        if len(P) < _MIN_EDGE_POINTS:
            continue
        m, dvec = _fit_line(P)
        nrm = np.array([-dvec[1], dvec[0]])
        L = np.ptp((P - m) @ dvec) + 1e-9
        dist_c = (c - m) @ dvec
        # std of the line's offset at the centre: point scatter, lever arm of the angle
        sd = sig_pt[j] * np.sqrt(1.0 / len(P) + 12.0 * dist_c**2 / (len(P) * L**2))
        ok[j] = abs((c - m) @ nrm) < max(_PENCIL_FLOOR_PX, _PENCIL_SDS * sd)
    return ok


# the ring is probed at this many angles to find its bright runs' components
_RING_PROBES = 720
# rotating line: contour points within max(floor px, share x ring radius px) of it count
_ROTATING_LINE_FLOOR_PX = 1.2
_ROTATING_LINE_SHARE = 0.04
# an edge's line refit keeps contour points within this distance (px) and within the
# ring widened by these factors; the edge is sampled every _EDGE_SAMPLE_PX along it,
# over at least _MIN_EDGE_SPAN_PX, and refined within _EDGE_HALF_PX of it
_RESELECT_PX = 1.5
_RING_SLACK = (0.85, 1.15)
_EDGE_SAMPLE_PX = 0.5
_MIN_EDGE_SPAN_PX = 2.0
_EDGE_HALF_PX = 2.75
# refined points farther than this many MADs from their edge's line are dropped (the
# floor, px, keeps noise-free edges whole)
_EDGE_OUTLIER_MADS = 4.0
_EDGE_OUTLIER_FLOOR_PX = 0.1


def _radial_edges(
    img: np.ndarray,
    labels: np.ndarray,
    stats: np.ndarray,
    e: Ellipse,
    to_image,
    ri: float,
    ro: float,
    dec: _Decoded,
    margin_px: float,
) -> list[np.ndarray]:
    """Sub-pixel points of every radial edge of a decoded target ([] when any edge of
    the ring cannot be located cleanly)."""
    comps = _ring_components(labels, to_image, ri, ro, dec)
    if comps is None:
        return []
    c = e.center
    Einv = np.linalg.inv(ellipse_affine_frame(e))
    scale = np.sqrt(e.a * e.b)  # px per unit rho (rough)
    thr = max(_ROTATING_LINE_FLOOR_PX, _ROTATING_LINE_SHARE * scale * ri)
    bases: list[np.ndarray] = []
    normals: list[np.ndarray] = []
    for comp in comps:
        lines = _run_edge_samples(labels, stats, comp, c, Einv, thr, ri, ro, margin_px)
        if lines is None:
            return []
        for base, nrm in lines:
            bases.append(base)
            normals.append(nrm)
    if not bases:
        return []
    return _refine_radial_edges(img, bases, normals)


def _ring_components(labels: np.ndarray, to_image, ri: float, ro: float, dec: _Decoded) -> list[int] | None:
    """Labels of the connected components the ring's mid-circle passes through: its
    bright runs, or ``None`` when their number is not the decoded code's."""
    t = np.arange(_RING_PROBES) * (2 * np.pi / _RING_PROBES)
    mid_px = to_image(np.full(_RING_PROBES, (ri + ro) / 2), t)
    ij = np.rint(mid_px).astype(int)
    lv = labels[ij[:, 1], ij[:, 0]]
    comps = [int(v) for v in np.unique(lv) if v > 0]
    return comps if len(comps) == bright_runs(dec.bits) else None


def _run_edge_samples(
    labels: np.ndarray, stats: np.ndarray, comp: int, c: np.ndarray, Einv: np.ndarray, thr: float,
    ri: float, ro: float, margin_px: float,
) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """The two radial edges of one bright run (step 1), each as sample points along its
    straight line, ``margin_px`` clear of the arcs at both ends, with the normal toward
    the run; ``None`` when an edge is not found or too short."""
    bx, by, bw, bh = (int(v) for v in stats[comp, :4])
    sub = (labels[by : by + bh, bx : bx + bw] == comp).astype(np.uint8)
    ys, xs = np.nonzero(sub)
    xs, ys = xs + bx, ys + by
    cnts, _ = cv2.findContours(np.pad(sub, 1), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cnts:
        return None
    cont = max(cnts, key=len).reshape(-1, 2).astype(np.float64) + [bx - 1, by - 1]
    res = _rotating_line_edges(cont, c, thr)
    if res is None:
        return None
    comp_centroid = np.array([xs.mean(), ys.mean()])
    # contour points' radius in the central ellipse's affine frame (1 = its rim)
    rho_c = np.linalg.norm((cont - c) @ Einv.T, axis=1)
    out = []
    for psi, pts in res:
        # straight-line refit, reselect contour points near it, within the ring and
        # on the ray's side of the centre (the opposite boundary may be collinear)
        m, d = _fit_line(pts)
        ray = np.array([np.cos(psi), np.sin(psi)])
        for _ in range(2):
            dist = np.abs((cont - m) @ np.array([-d[1], d[0]]))
            sel = (
                (dist < _RESELECT_PX) & (rho_c > ri * _RING_SLACK[0]) & (rho_c < ro * _RING_SLACK[1])
                & ((cont - c) @ ray > 0)
            )
            if sel.sum() < _MIN_EDGE_POINTS:
                return None
            m, d = _fit_line(cont[sel])
        # orient d outward
        if (m - c) @ d < 0:
            d = -d
        s = (cont[sel] - m) @ d
        s0, s1 = s.min() + margin_px, s.max() - margin_px
        if s1 - s0 < _MIN_EDGE_SPAN_PX:
            return None
        ss = np.arange(s0, s1 + 1e-9, _EDGE_SAMPLE_PX)
        nrm = np.array([-d[1], d[0]])
        if (comp_centroid - m) @ nrm < 0:  # normal toward the bright run
            nrm = -nrm
        out.append((m + ss[:, None] * d, np.repeat(nrm[None], len(ss), 0)))
    return out


def _refine_radial_edges(img: np.ndarray, bases: list[np.ndarray], normals: list[np.ndarray]) -> list[np.ndarray]:
    """Step 2: one batched sub-pixel refinement of all edges' samples, grey levels and
    blur shared along each straight edge, the position fitted per point; then each
    edge's gross outliers from its fitted line dropped. [] when an edge keeps fewer
    than 4 points."""
    lab = np.concatenate([np.full(len(b), j) for j, b in enumerate(bases)])
    q, ok, _, _ = refine_edge_model(
        img, np.concatenate(bases), np.concatenate(normals), half_px=_EDGE_HALF_PX, shared=lab
    )
    edges: list[np.ndarray] = []
    for j in range(len(bases)):
        qj = q[(lab == j) & ok]
        if len(qj) < _MIN_EDGE_POINTS:
            return []
        m2, d2 = _fit_line(qj)
        r2 = (qj - m2) @ np.array([-d2[1], d2[0]])
        mad = 1.4826 * np.median(np.abs(r2 - np.median(r2))) + 1e-4
        edges.append(qj[np.abs(r2 - np.median(r2)) < max(_EDGE_OUTLIER_MADS * mad, _EDGE_OUTLIER_FLOOR_PX)])
    return edges


def _concentric_center(e: Ellipse, n_center: int, rings: tuple) -> tuple[float, float] | None:
    """Centre of the target from its three concentric circles without a pose: the
    offset of an ellipse centre from the projected circle centre grows with the
    circle's radius squared (to first order in radius / distance), so the centres
    ``c(r)`` are fitted by ``c0 + β r²`` (weights: inverse centre variances) and
    ``c0`` is the projected centre."""
    if len(rings) < 2:
        return None
    r2 = np.array([1.0] + [rr * rr for rr, _, _ in rings])
    C = np.array([e.center] + [el.center for _, el, _ in rings])
    w = np.sqrt(np.array([max(n_center, 4) / 4.0] + [wt for _, _, wt in rings]))
    if np.any(w <= 0):
        return None
    A = np.column_stack([np.ones_like(r2), r2])
    sol = np.linalg.lstsq(A * w[:, None], C * w[:, None], rcond=None)[0]
    return float(sol[0, 0]), float(sol[0, 1])


def _ring_boundary_ellipses(img: np.ndarray, e: Ellipse, ri: float, ro: float, dec: _Decoded) -> tuple:
    """Sub-pixel ellipses of the ring's inner and outer boundaries, fitted to the arcs
    of the bright sectors (away from their radial edges). Their centres are further
    estimates of the target's centre (each with its own perspective bias, which the
    calibration removes with the circle's radius)."""
    E = ellipse_affine_frame(e)
    cen = e.center
    t_all = []
    for k, bit in enumerate(dec.bits):
        if bit:
            a0 = dec.phase + k * _SECTOR + np.radians(6)
            a1 = dec.phase + (k + 1) * _SECTOR - np.radians(6)
            t_all.append(np.linspace(a0, a1, 16, endpoint=False))
    if not t_all:
        return ()
    t = np.concatenate(t_all)
    out = []
    for rho, inward in ((ri, False), (ro, True)):
        n_per = max(8, int(np.ceil(rho * np.sqrt(e.a * e.b) * np.radians(18))))
        tt = np.concatenate([np.linspace(q[0], q[-1], n_per) for q in t_all])
        ell = Ellipse(center=cen, a=e.a * rho, b=e.b * rho, angle=e.angle, coeffs=np.zeros(6))
        pts = cen + np.column_stack([np.cos(tt), np.sin(tt)]) @ (rho * E).T
        # outward normal of the scaled ellipse at the points
        u = np.linalg.solve(rho * E, (pts - cen).T).T
        nrm = u @ np.linalg.inv(rho * E)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        if inward:
            nrm = -nrm
        fit = None
        for _ in range(2):
            q, ok, _, _ = refine_edge_model(img, pts, nrm, half_px=3.0)
            q = q[ok]
            if len(q) < 12:
                fit = None
                break
            try:
                fit = fit_ellipse(q)
                r = sampson_distance(fit.coeffs, q)
                mad = 1.4826 * np.median(np.abs(r - np.median(r))) + 1e-4
                q = q[np.abs(r - np.median(r)) < max(3.5 * mad, 0.05)]
                fit = fit_ellipse(q)
            except EllipseFitError:
                fit = None
                break
            pts = q
            nrm = conic_normals(fit.coeffs, q) * (-1.0 if inward else 1.0)
        if fit is not None and abs(np.sqrt(fit.a * fit.b) / (rho * np.sqrt(e.a * e.b)) - 1) < 0.2:
            # weight = 1 / variance of the centre (in units of the edge-point variance)
            # for a circle fitted to points at these angles: [cos θ, sin θ, 1] design
            uu = np.linalg.solve(ellipse_affine_frame(fit), (pts - fit.center).T).T
            th = np.arctan2(uu[:, 1], uu[:, 0])
            A = np.column_stack([np.cos(th), np.sin(th), np.ones_like(th)])
            try:
                cov = np.linalg.inv(A.T @ A)
                w = 1.0 / float(cov[0, 0] + cov[1, 1])
            except np.linalg.LinAlgError:
                w = 0.0
            out.append((float(rho), fit, w))
    return tuple(out)


# ------------------------------------------------------------------------------------
# detection


# a candidate central circle: at least this share of the smallest circle's area, an
# ellipse no flatter than this, and a mask area this close to the fitted ellipse's
_MIN_AREA_SHARE = 0.5
_MAX_ASPECT = 10.0
_AREA_AGREEMENT = (0.8, 1.2)
# the profiles' windows stay clear of the arcs at both ends of a radial edge: this
# share of the ring's width, within bounds (px); a radial centre needs 4 edges
_EDGE_MARGIN_SHARE = 0.15
_EDGE_MARGIN_BOUNDS_PX = (2.5, 6.0)
_MIN_RADIAL_EDGES = 4


def detect_coded_targets(
    image: np.ndarray,
    *,
    ring_inner_ratio: float = 2.0,
    ring_outer_ratio: float = 4.0,
    min_center_radius_px: float = 3.0,
    min_contrast: float | None = None,
    window_px: float | None = None,
    radial: bool = True,
    ring_fits: bool = True,
) -> list[CodedTarget]:
    """Detect and decode every ring-coded target (bright on dark) in an image.

    ``ring_inner_ratio`` and ``ring_outer_ratio`` are the ring radii over the central
    circle's radius (api-v1's ``ring_inner_radius_mm / center_radius_mm`` …; [Zhang2020]
    uses 1:2:4). Targets that do not decode cleanly are left out. ``center_px`` is the
    radial-edge centre (``method = "radial"``) where it could be computed, else the
    central ellipse's centre (``method = "ellipse"``). With ``ring_fits`` the ring's
    inner and outer boundaries are fitted too (``ring_ellipses``; calibration uses
    them as further, bias-corrected estimates of the centre), and
    ``concentric_center_px`` extrapolates the three ellipse centres to radius 0.
    """
    ri, ro = float(ring_inner_ratio), float(ring_outer_ratio)
    if not 1.0 < ri < ro:
        raise ValueError(f"need 1 < ring_inner_ratio < ring_outer_ratio, got {ri}, {ro}")
    img = as_float_image(image)
    mask, full = _bright_mask(img, window_px)
    mc = float(min_contrast) if min_contrast is not None else max(8.0, 0.15 * full)
    nlab, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    found: list[CodedTarget] = []
    for k in range(1, nlab):
        e0 = _central_ellipse(labels, stats, k, min_center_radius_px)
        read = None if e0 is None else _read_target(img, e0, ri, ro, mc)
        if read is None:
            continue
        e, n_center, dec, code = read
        reading = (e.center, "ellipse", 0, float("nan"))
        if radial:
            got = _radial_reading(img, labels, stats, e, ri, ro, dec, code, mc)
            if got is _MISREAD:
                continue  # the two readings disagree: reject rather than guess
            reading = got if got is not None else reading
        rings = _ring_boundary_ellipses(img, e, ri, ro, dec) if ring_fits else ()
        found.append(_coded_target(e, n_center, dec, code, reading, rings))
    # one target per code: duplicates mean a misread somewhere; keep none of them
    codes = [t.code for t in found]
    return [t for t in found if codes.count(t.code) == 1]


def _central_ellipse(labels: np.ndarray, stats: np.ndarray, k: int, min_center_radius_px: float) -> Ellipse | None:
    """The ellipse fitted to bright component ``k``'s outline, if the component could be
    a target's central circle: large enough, clear of the image border, not too flat,
    and filling its ellipse."""
    h, w = labels.shape
    x, y, bw, bh, area = stats[k]
    min_area = np.pi * min_center_radius_px**2 * _MIN_AREA_SHARE
    if area < min_area or x <= 1 or y <= 1 or x + bw >= w - 1 or y + bh >= h - 1:
        return None
    sub = (labels[y : y + bh, x : x + bw] == k).astype(np.uint8)
    cnts, _ = cv2.findContours(np.pad(sub, 1), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cnts:
        return None
    cont = max(cnts, key=len).reshape(-1, 2).astype(np.float64) + [x - 1, y - 1]
    if len(cont) < 8:
        return None
    try:
        e0 = fit_ellipse(cont)
    except EllipseFitError:
        return None
    if e0.b < min_center_radius_px * 0.5 or e0.a / e0.b > _MAX_ASPECT:
        return None
    # the contour runs through the boundary pixels' centres: about half a pixel inside the mask
    if not _AREA_AGREEMENT[0] < area / (np.pi * (e0.a + 0.5) * (e0.b + 0.5)) < _AREA_AGREEMENT[1]:
        return None
    return e0


def _read_target(img: np.ndarray, e0: Ellipse, ri: float, ro: float, mc: float):
    """A candidate's sub-pixel central ellipse and its code: ``(ellipse, n_center_points,
    decoded ring, code)``, or ``None`` when the ring does not read cleanly around the
    pixel ellipse ``e0`` (a quick test before the sub-pixel work) or around the
    sub-pixel one, or its code is not valid."""
    if isinstance(_decode(img, _affine_map(e0), ri, ro, mc), str):
        return None
    try:
        e, n_center, _ = fit_dot_ellipse(img, e0, dark_inside=False)
    except EllipseFitError:
        return None
    dec = _decode(img, _affine_map(e), ri, ro, mc)
    if isinstance(dec, str):
        return None
    code = canonical_code(dec.bits)
    if not is_valid_code(code):
        return None
    return e, n_center, dec, code


def _coded_target(e: Ellipse, n_center: int, dec: _Decoded, code: int, reading: tuple, rings: tuple) -> CodedTarget:
    """The record of a decoded target; ``reading = (center, method, n_radial_edges,
    radial_residual_px)``."""
    center, method, n_edges, rms = reading
    return CodedTarget(
        code=int(code),
        center_px=(float(center[0]), float(center[1])),
        ellipse_center_px=(float(e.center[0]), float(e.center[1])),
        method=method,
        ellipse=e,
        n_radial_edges=n_edges,
        radial_residual_px=rms,
        contrast=dec.contrast,
        bits=dec.bits,
        n_center_points=int(n_center),
        ring_ellipses=rings,
        concentric_center_px=_concentric_center(e, int(n_center), rings),
    )


_MISREAD = object()  # _radial_reading's answer when the projective re-read disagrees


def _radial_reading(
    img: np.ndarray, labels: np.ndarray, stats: np.ndarray, e: Ellipse, ri: float, ro: float, dec: _Decoded,
    code: int, mc: float,
):
    """The radial-edge centre of a decoded target, ``(center, "radial", n_edges, rms)``;
    ``None`` where it cannot be computed (the ellipse centre stands), ``_MISREAD`` where
    the code re-read in the exact projective frame of that centre differs. Should the
    re-reading itself fail, the ellipse centre stands with the radial fit's figures."""
    try:
        margin = float(np.clip(_EDGE_MARGIN_SHARE * (ro - ri) * np.sqrt(e.a * e.b), *_EDGE_MARGIN_BOUNDS_PX))
        edges = _radial_edges(img, labels, stats, e, _affine_map(e), ri, ro, dec, margin)
        if len(edges) < _MIN_RADIAL_EDGES:
            return None
        c_rad, rms, ok = radial_center(edges, e.center)
    except (ValueError, np.linalg.LinAlgError):
        return None
    n_edges = int(ok.sum())
    try:
        pm = _projective_map(e, c_rad)
        dec2 = _decode(img, pm, ri, ro, mc) if pm is not None else "no projective frame"
        if isinstance(dec2, str) or canonical_code(dec2.bits) != code:
            return _MISREAD
    except (ValueError, np.linalg.LinAlgError):
        return e.center, "ellipse", n_edges, rms
    return c_rad, "radial", n_edges, rms
