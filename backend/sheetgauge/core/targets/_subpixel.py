"""Sub-pixel edge location along given normals, for the targets' own use.

:func:`refine_edge_model` (used by the circle grid and the coded targets) fits the
blurred-step model to the raw pixels around each point: the Gaussian PSF of [Zhang2020],
eq. 1, integrated across the edge and over the square pixel's footprint, so there is no
interpolation and no pixel-phase bias (tested to < 0.001 px on straight edges rendered
by blurring at 8x and integrating over pixels). :func:`refine_along_normals` is the
literal form of [Zhang2020], sec. 2 step 2 (a Gaussian fitted to the derivative of a
bicubically interpolated profile); it locks to the pixel grid by up to ~0.03 px and is
kept for comparison only.

Kept local to the targets so that target centres do not depend on the measurement edge
engine's settings (``core.edges.refine_edges(..., "erf")`` agrees with
:func:`refine_edge_model` to < 0.001 px on the same test); 8/16-bit or float images.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["as_float_image", "refine_along_normals", "sample_image"]


def as_float_image(image: np.ndarray) -> np.ndarray:
    """Grey float32 copy of an 8/16-bit or float image (colour is averaged to grey)."""
    img = np.asarray(image)
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = img[..., :3]
        img = img.astype(np.float32).mean(axis=2)
    if img.ndim != 2:
        raise ValueError(f"expected a 2-D grey image, got shape {np.asarray(image).shape}")
    return np.ascontiguousarray(img, dtype=np.float32)


def sample_image(img: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bicubic samples of a float32 image at points ``(..., 2)`` (px, origin at the
    centre of the top-left pixel); outside the image the border is replicated."""
    xy = np.asarray(xy, dtype=np.float32)
    shape = xy.shape[:-1]
    flat = xy.reshape(-1, 2)
    n = flat.shape[0]
    if n == 0:
        return np.zeros(shape, dtype=np.float64)
    # cv2.remap takes at most SHRT_MAX columns per row: lay the samples out in rows
    width = 4096
    rows = (n + width - 1) // width
    pad = rows * width - n
    mx = np.concatenate([flat[:, 0], np.zeros(pad, np.float32)]).reshape(rows, width)
    my = np.concatenate([flat[:, 1], np.zeros(pad, np.float32)]).reshape(rows, width)
    out = cv2.remap(img, mx, my, interpolation=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1)[:n].astype(np.float64).reshape(shape)


def refine_along_normals(
    img: np.ndarray,
    xy: np.ndarray,
    normals: np.ndarray,
    *,
    half_px: float = 3.0,
    step_px: float = 0.25,
    fit_half_px: float = 1.75,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move points to the grey-profile edge along their normals (dark -> bright).

    Parameters
    ----------
    img : float32 grey image.
    xy : (N, 2) starting points (px), within ``half_px`` of the edge.
    normals : (N, 2) unit normals pointing from dark to bright.
    half_px : search half-width along the normal.
    step_px : profile sampling step.
    fit_half_px : half-width of the samples around the derivative peak that enter the
        Gaussian fit.

    Returns
    -------
    xy_refined : (N, 2) edge points (px).
    ok : (N,) bool, False where no clean peak was found (peak at the window's end,
        non-positive contrast, or the fitted parabola not concave).
    contrast : (N,) grey step across the edge (bright side minus dark side).
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    if n == 0:
        return xy.copy(), np.zeros(0, bool), np.zeros(0)
    t = np.arange(-half_px, half_px + 1e-9, step_px)
    prof = sample_image(img, xy[:, None, :] + t[None, :, None] * nrm[:, None, :])  # (N, K)
    g = np.zeros_like(prof)
    g[:, 1:-1] = (prof[:, 2:] - prof[:, :-2]) / (2 * step_px)  # central differences
    k0 = np.argmax(g[:, 1:-1], axis=1) + 1
    gmax = g[np.arange(n), k0]
    rel = t[None, :] - t[k0][:, None]  # sample offsets from the peak sample
    off, ok = _gaussian_peak_offset(g, rel, gmax, fit_half_px)
    K = len(t)
    ok &= (k0 > 1) & (k0 < K - 2) & (gmax > 0)
    ok &= np.abs(off) <= 2 * step_px + 1e-9 + 0.5
    off = np.where(ok, off, 0.0)
    pos = t[k0] + off
    ok &= np.abs(pos) < half_px - step_px
    contrast = prof[:, -1] - prof[:, 0]
    ok &= contrast > 0
    return xy + pos[:, None] * nrm, ok, contrast


# samples whose derivative is below this share of the peak's stay out of the Gaussian fit
_PEAK_FLOOR = 0.2


def _gaussian_peak_offset(
    g: np.ndarray, rel: np.ndarray, gmax: np.ndarray, fit_half_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """Offset of the Gaussian's peak from the peak sample, per profile ([Zhang2020],
    eq. 1): a parabola ``ln g = c0 + c1 r + c2 r²`` fitted by weighted least squares
    (weights ``g²``, the log's variance) to the derivative samples ``g`` within
    ``fit_half_px`` of the peak sample (``rel``: each sample's offset from it), the
    window's end samples excluded. Returns ``(-c1 / 2 c2, ok)``, ``ok`` where the
    normal equations are regular, the parabola concave and at least 3 samples entered.
    """
    n = len(g)
    gpos = np.maximum(g, 1e-12)
    sel = (np.abs(rel) <= fit_half_px + 1e-9) & (g > _PEAK_FLOOR * gmax[:, None])
    sel[:, 0] = False
    sel[:, -1] = False
    w = np.where(sel, gpos**2, 0.0)
    lg = np.log(gpos)
    r = rel
    S0 = w.sum(1)
    S1 = (w * r).sum(1)
    S2 = (w * r**2).sum(1)
    S3 = (w * r**3).sum(1)
    S4 = (w * r**4).sum(1)
    T0 = (w * lg).sum(1)
    T1 = (w * lg * r).sum(1)
    T2 = (w * lg * r**2).sum(1)
    M = np.stack(
        [np.stack([S0, S1, S2], -1), np.stack([S1, S2, S3], -1), np.stack([S2, S3, S4], -1)], -2
    )
    rhs = np.stack([T0, T1, T2], -1)
    det = np.linalg.det(M)
    good = np.abs(det) > 1e-18
    sol = np.zeros((n, 3))
    if np.any(good):
        sol[good] = np.linalg.solve(M[good], rhs[good][..., None])[..., 0]
    c1, c2 = sol[:, 1], sol[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        off = -c1 / (2 * c2)
    return off, good & (c2 < 0) & (sel.sum(1) >= 3)


def _phi(z):
    return np.exp(-0.5 * z * z) / np.sqrt(2 * np.pi)


def _Phi(z):
    from scipy.special import ndtr

    return ndtr(z)


def _step_profile(d, s, wa, wb):
    """Unit step seen through a Gaussian PSF (sigma ``s``) and a square pixel whose
    footprint across the edge is the convolution of boxes of widths ``wa = |n_x|`` and
    ``wb = |n_y|``. Returns (value, d value / d d, d value / d s)."""
    ha, hb = wa / 2, wb / 2
    k = 1.0 / (wa * wb)
    val = np.zeros(np.broadcast(d, s, wa).shape)
    dd = np.zeros_like(val)
    ds = np.zeros_like(val)
    for sa, sb, sg in ((1, 1, 1.0), (1, -1, -1.0), (-1, 1, -1.0), (-1, -1, 1.0)):
        z = (d + sa * ha + sb * hb) / s
        Pz, pz = _Phi(z), _phi(z)  # once for both G and G2
        g = z * Pz + pz
        g2 = 0.5 * ((z * z + 1) * Pz + z * pz)
        val += sg * g2
        dd += sg * g
        ds += sg * (2 * g2 - z * g)
    return k * s * s * val, k * s * dd, k * s * ds


# Grey levels start as the means of the pixels farther than this from the start point
# along the normal (the plateaux either side of a blur of about 1 px)
_PLATEAU_PX = 1.5
# a square pixel's footprint across an edge is at least this wide (keeps the box
# convolution of _step_profile finite for axis-aligned normals)
_MIN_FOOTPRINT = 0.02
# Gauss-Newton: the edge moves at most 1 px a step; the blur stays within the bounds
# (px); a point is done when its steps fall below the tolerances (px)
_MAX_STEP_PX = 1.0
_SIGMA_BOUNDS_PX = (0.2, 5.0)
_STEP_TOL_PX = 1e-6
_SIGMA_TOL_PX = 1e-5
# a fit is trusted with at least this many pixels, its edge at least 1 px inside the
# window, and its blur off the bounds
_MIN_PIXELS = 8
_EDGE_MARGIN_PX = 1.0
_SIGMA_OK_PX = (0.21, 4.9)
# a group shares its medians only with at least this many good points; the second
# pass (position only) needs fewer iterations
_MIN_GROUP = 3
_SHARED_ITERATIONS = 5


def refine_edge_model(
    img: np.ndarray,
    xy: np.ndarray,
    normals: np.ndarray,
    *,
    half_px: float = 3.5,
    tangent_half_px: float = 1.0,
    sigma0_px: float = 1.0,
    iterations: int = 7,
    fixed: tuple[float, float, float] | None = None,
    shared: bool | np.ndarray = False,
    light_gradient: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Edge location by fitting the blurred-step model to the raw pixels around each
    point, all points at once (no interpolation, so no pixel-locking).

    The profile across a straight edge blurred by a Gaussian PSF is the integral of the
    Gaussian of [Zhang2020], eq. 1, ``a + b Φ((d − δ)/s)``, here further integrated over
    the square pixel's footprint across the edge (exact for a straight edge, so the
    position has no pixel-phase bias); ``d`` is the pixel centre's signed distance along
    the normal (dark -> bright) from the start point.
    Fitting it to the pixels within ``tangent_half_px`` of the normal line (Gauss–Newton
    on ``a, b, δ, s``) locates the edge at ``δ`` without differentiating the noise.

    With ``fixed = (a, b, s)`` (shared grey levels and blur, e.g. the medians over a
    straight edge's points) only ``δ`` is fitted per point, which lowers its variance;
    ``shared=True`` does that in a second pass with the medians of the first (or, with
    an integer array, the medians within each group of points, e.g. one per edge).
    ``light_gradient`` (with integer groups, e.g. one per disc of a grid): the shared
    grey levels also follow the light's gradient across each group, fitted over all the
    groups at once (:func:`_light_gradient`); without it, uneven light shifts every disc
    by a few hundredths of a pixel down the gradient (toward the dimmer side for dark
    discs, toward the brighter side for bright ones).

    Returns ``(xy_refined, ok, contrast b, sigma s)``.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    if n == 0:
        return xy.copy(), np.zeros(0, bool), np.zeros(0), np.zeros(0)
    vals, d, m = _normal_band(img, xy, nrm, half_px, tangent_half_px)
    cnt = m.astype(np.float64).sum(1)
    p = _initial_step(vals, d, m, sigma0_px, fixed)
    p = _fit_blurred_step(p, vals, d, m, nrm, iterations, fixed is not None)
    if shared is not False and shared is not None and fixed is None:
        fa, fb, fs, okp = _group_medians(p, cnt, shared, half_px, xy if light_gradient else None)
        q, ok2, b2, s2 = refine_edge_model(
            img, xy + np.where(okp, p[:, 2], 0.0).clip(-1, 1)[:, None] * nrm, nrm, half_px=half_px,
            tangent_half_px=tangent_half_px, iterations=_SHARED_ITERATIONS, fixed=(fa, fb, fs),
        )
        return q, ok2 & okp, b2, s2
    a, b, dl, s = p.T
    ok = (
        (cnt >= _MIN_PIXELS) & (b > 0) & (np.abs(dl) < half_px - _EDGE_MARGIN_PX) & np.isfinite(dl)
        & (s < _SIGMA_OK_PX[1]) & (s > _SIGMA_OK_PX[0])
    )
    dl = np.where(ok, dl, 0.0)
    return xy + dl[:, None] * nrm, ok, b, s


def _normal_band(
    img: np.ndarray, xy: np.ndarray, nrm: np.ndarray, half_px: float, tangent_half_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels of a sheared band along each normal: for every step along the
    normal's dominant axis, the 3 (or more) pixels across it nearest the normal line.

    Returns ``(grey values, d, mask)``, each ``(N, M)``: ``d`` the pixel centres'
    signed distance along the normal from the start point; ``mask`` the pixels inside
    the image within ``half_px`` along and ``tangent_half_px`` across the normal.
    """
    n = len(xy)
    h, w = img.shape
    W = int(np.ceil(half_px)) + 1
    k = np.arange(-W, W + 1)
    nb = int(np.ceil(tangent_half_px))
    acr = np.arange(-nb, nb + 1)
    horiz = np.abs(nrm[:, 0]) >= np.abs(nrm[:, 1])
    ndom = np.where(horiz, nrm[:, 0], nrm[:, 1])
    noth = np.where(horiz, nrm[:, 1], nrm[:, 0])
    xdom = np.where(horiz, xy[:, 0], xy[:, 1])
    xoth = np.where(horiz, xy[:, 1], xy[:, 0])
    dom = np.rint(xdom)[:, None] + k[None]  # (n, K) dominant-axis pixel coordinate
    cen = np.rint(xoth[:, None] + (dom - xdom[:, None]) * (noth / ndom)[:, None])
    dom = np.repeat(dom[:, :, None], len(acr), 2).reshape(n, -1)
    oth = (cen[:, :, None] + acr[None, None]).reshape(n, -1)
    px = np.where(horiz[:, None], dom, oth).astype(np.int64)
    py = np.where(horiz[:, None], oth, dom).astype(np.int64)
    inb = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    vals = img[np.clip(py, 0, h - 1), np.clip(px, 0, w - 1)].astype(np.float64)
    rx = px - xy[:, 0:1]
    ry = py - xy[:, 1:2]
    d = rx * nrm[:, 0:1] + ry * nrm[:, 1:2]
    tt = -rx * nrm[:, 1:2] + ry * nrm[:, 0:1]
    return vals, d, inb & (np.abs(d) <= half_px) & (np.abs(tt) <= tangent_half_px)


def _initial_step(
    vals: np.ndarray, d: np.ndarray, m: np.ndarray, sigma0_px: float, fixed: tuple | None
) -> np.ndarray:
    """Start parameters ``(a, b, δ = 0, s = sigma0_px)`` per point: the dark and bright
    plateaux' mean grey levels, or the ``fixed`` ``(a, b, s)``."""
    n = len(vals)
    dark = m & (d < -_PLATEAU_PX)
    bright = m & (d > _PLATEAU_PX)
    lo = np.where(dark, vals, 0).sum(1) / np.maximum(dark.sum(1), 1)
    hi = np.where(bright, vals, 0).sum(1) / np.maximum(bright.sum(1), 1)
    p = np.column_stack([lo, hi - lo, np.zeros(n), np.full(n, sigma0_px)])
    if fixed is not None:
        p[:, 0], p[:, 1], p[:, 3] = (np.broadcast_to(np.asarray(f, dtype=np.float64), (n,)) for f in fixed)
    return p


def _fit_blurred_step(
    p: np.ndarray, vals: np.ndarray, d: np.ndarray, m: np.ndarray, nrm: np.ndarray, iterations: int,
    position_only: bool,
) -> np.ndarray:
    """Gauss–Newton on ``(a, b, δ, s)`` per point (only ``δ`` with ``position_only``),
    each point until its own step is negligible: most converge in a few iterations,
    the others go on alone. Returns the parameters, ``(N, 4)``."""
    p = p.copy()
    mw = m.astype(np.float64)
    wa = np.maximum(np.abs(nrm[:, 0:1]), _MIN_FOOTPRINT)
    wb = np.maximum(np.abs(nrm[:, 1:2]), _MIN_FOOTPRINT)
    active = np.ones(len(p), bool)
    for _ in range(iterations):
        act = np.nonzero(active)[0]
        if len(act) == 0:
            break
        pa = p[act]
        a, b, dl, s = pa.T
        mwa = mw[act]
        Pz, dPd, dPs = _step_profile(d[act] - dl[:, None], s[:, None], wa[act], wb[act])
        r = (vals[act] - (a[:, None] + b[:, None] * Pz)) * mwa
        jd = -(b[:, None] * dPd) * mwa
        step = np.zeros_like(pa)
        if position_only:  # a scalar normal equation per point
            step[:, 2] = (jd * r).sum(1) / ((jd * jd).sum(1) * (1 + 1e-6) + 1e-9)
        else:
            J = np.stack([mwa, Pz * mwa, jd, (b[:, None] * dPs) * mwa], -1)  # (n, K, 4)
            Jt = np.swapaxes(J, 1, 2)
            JtJ = Jt @ J  # batched matrix products (far faster than einsum here)
            JtJ += np.eye(4)[None] * (1e-9 + 1e-6 * np.trace(JtJ, axis1=1, axis2=2)[:, None, None])
            Jtr = (Jt @ r[..., None])[..., 0]
            try:
                step = np.linalg.solve(JtJ, Jtr[..., None])[..., 0]
            except np.linalg.LinAlgError:
                break
        step[:, 2] = np.clip(step[:, 2], -_MAX_STEP_PX, _MAX_STEP_PX)
        pa = pa + step
        pa[:, 3] = np.clip(pa[:, 3], *_SIGMA_BOUNDS_PX)
        p[act] = pa
        done = np.abs(step[:, 2]) < _STEP_TOL_PX
        if not position_only:
            done &= np.abs(step[:, 3]) < _SIGMA_TOL_PX
        active[act[done]] = False
    return p


def _group_medians(
    p: np.ndarray, cnt: np.ndarray, shared: bool | np.ndarray, half_px: float, xy: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per point, the medians of ``a, b, s`` over the good first-pass fits of its group
    (``shared=True``: one group). Returns ``(a, b, s, ok)``; ``ok`` is False for bad
    fits and for every point of a group with fewer than ``_MIN_GROUP`` good ones."""
    n = len(p)
    groups = np.zeros(n, np.int64) if shared is True else np.asarray(shared, dtype=np.int64)
    okp = (
        (cnt >= _MIN_PIXELS) & (p[:, 1] > 0) & np.isfinite(p[:, 2])
        & (np.abs(p[:, 2]) < half_px - _EDGE_MARGIN_PX)
    )
    fa, fb, fs = p[:, 0].copy(), p[:, 1].copy(), p[:, 3].copy()
    for g in np.unique(groups):
        sel = groups == g
        if (sel & okp).sum() >= _MIN_GROUP:
            med = np.median(p[sel & okp], axis=0)
            fa[sel], fb[sel], fs[sel] = med[0], med[1], med[3]
        else:
            okp &= ~sel
    if xy is not None:
        f = _light_gradient(xy, p, groups, okp, fa + fb)
        fa, fb = fa * f, fb * f
    return fa, fb, fs, okp


# the light's gradient is fitted only over at least this many groups and good points
_GRADIENT_MIN_GROUPS = 4
_GRADIENT_MIN_POINTS = 60


def _light_gradient(xy: np.ndarray, p: np.ndarray, groups: np.ndarray, okp: np.ndarray, bright: np.ndarray) -> np.ndarray:
    """The light's relative variation at each point across its group, ``L(x) / L(c)``
    (``c`` the group's centroid), for grey levels shared by a group.

    Uneven light multiplies both sides of an edge. Across one disc of a few pixels it is
    far too weak to fit from the disc's own edge points, but the discs of a grid share
    one print: the light is the smooth field of their shared bright levels (each group's
    median ``a + b``), ``ln L`` a quadratic in the image fitted to the groups' centroids
    (least squares, two passes of 3.5-MAD rejection). Ones where there are too few
    groups or points to fit it."""
    ones = np.ones(len(xy))
    ug = np.unique(groups[okp])
    if len(ug) < _GRADIENT_MIN_GROUPS or okp.sum() < _GRADIENT_MIN_POINTS:
        return ones
    cen = np.array([xy[(groups == g) & okp].mean(axis=0) for g in ug])
    lev = np.array([bright[np.nonzero((groups == g) & okp)[0][0]] for g in ug])
    if np.any(lev <= 0):
        return ones
    c0 = cen.mean(axis=0)
    scale = max(float(np.ptp(cen, axis=0).max()), 1.0)

    def design(q):
        u = (q - c0) / scale
        return np.column_stack([np.ones(len(u)), u[:, 0], u[:, 1], u[:, 0] ** 2, u[:, 0] * u[:, 1], u[:, 1] ** 2])

    A, y = design(cen), np.log(lev)
    cols = 6 if len(ug) >= 12 else 3  # a plane only, over a few groups
    A = A[:, :cols]
    keep = np.ones(len(y), bool)
    for _ in range(3):
        if keep.sum() < cols + 2:
            return ones
        coef, *_ = np.linalg.lstsq(A[keep], y[keep], rcond=None)
        r = y - A @ coef
        mad = 1.4826 * np.median(np.abs(r[keep] - np.median(r[keep]))) + 1e-12
        keep = np.abs(r) < 3.5 * mad
    gpos = np.full(int(groups.max()) + 1, -1)
    gpos[ug] = np.arange(len(ug))
    k = gpos[groups]  # each point's fitted group, -1 for a group left out
    idx = np.nonzero(k >= 0)[0]
    f = ones.copy()
    f[idx] = np.exp(np.clip(design(xy[idx])[:, :cols] @ coef - design(cen[k[idx]])[:, :cols] @ coef, -0.5, 0.5))
    return f
