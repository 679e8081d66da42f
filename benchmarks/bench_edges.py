"""Sub-pixel edge benchmark: [Zhang2020]'s Table 1 protocol, random edges, circles, speed.

Every accuracy figure is printed beside its Cramér–Rao lower bound (CRLB):

* one-row bound, grey levels known: an unbiased estimate of the edge position ``d``
  from pixels ``mu_k = A + B F(D_k - d) + noise(sigma_n)`` has
  ``var >= sigma_n^2 / (B^2 sum_k f(D_k - d)^2)``, ``f = F'`` the pixel-integrated
  line-spread function, summed over every pixel of the row (or column) that crosses
  the edge -- the information one edge point can use.  Averaged over the sub-pixel
  phases (and angles) that occur.
* pooled along an edge of ``k`` independent rows: bound / sqrt(k).
* the erf refiner also estimates the two grey levels and the blur, which costs a
  factor ~1.2 over the known-levels bound for its 11-sample window (printed too).

Run: ``python benchmarks/bench_edges.py`` (about 1-2 minutes on 2 cores).
"""

from __future__ import annotations

import math
import re
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.special import ndtr

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import md_table, write_section  # noqa: E402

from reference import edges as E  # noqa: E402

REFINERS = list(E.REFINERS)
PAPERS = Path(__file__).resolve().parents[1].parent / "shared" / "papers"
for cand in (Path("/work/shared/papers"), PAPERS):
    if cand.is_dir():
        PAPERS = cand
        break

try:  # prefer the station simulator's exact renderers
    from sheetgauge import sim as _sim

    _HAVE_SIM = hasattr(_sim, "render_edge") and hasattr(_sim, "render_disc")
except Exception:  # noqa: BLE001 - any import problem: fall back to the analytic ones
    _sim = None
    _HAVE_SIM = False

_S2P = math.sqrt(2 * math.pi)


# ------------------------------------------------------------------ renderers


def _G(z):
    return z * ndtr(z) + np.exp(-0.5 * z * z) / _S2P


def _H(z):
    return 0.5 * ((z * z + 1) * ndtr(z) + z * np.exp(-0.5 * z * z) / _S2P)


def box_step(D, n, s):
    """E[Phi((D + U + V) / s)], U ~ U(+-|nx|/2), V ~ U(+-|ny|/2): a Gaussian-blurred step
    integrated over a square pixel (closed form: second differences of H = int int Phi).
    ``n`` is one normal (2,) or one per element of ``D`` (..., 2)."""
    n = np.asarray(n, float)
    a = np.maximum(np.abs(n[..., 0]), np.abs(n[..., 1]))
    b = np.maximum(np.minimum(np.abs(n[..., 0]), np.abs(n[..., 1])), 1e-3)
    # b >= 1e-3: the second difference stays well conditioned (error < 1e-12)
    return s * s * (_H((D + a / 2 + b / 2) / s) - _H((D + a / 2 - b / 2) / s)
                    - _H((D - a / 2 + b / 2) / s) + _H((D - a / 2 - b / 2) / s)) / (a * b)


def box_lsf(D, n, s, eps=1e-4):
    """d/dD of :func:`box_step` (the pixel-integrated line-spread function)."""
    return (box_step(D + eps, n, s) - box_step(D - eps, n, s)) / (2 * eps)


def render_edge(angle_deg, offset_px, sigma, size=64, dark=20.0, bright=230.0):
    """Noise-free float edge, normal at angle (dark -> bright), line through
    centre + offset * n. Returns (image, point_on_line, normal)."""
    if _HAVE_SIM:
        img, tr = _sim.render_edge(angle_deg, offset_px, sigma, size=(size, size), dark_dn=dark,
                                   bright_dn=bright, bits=None)
        return img, np.array(tr.point_px), np.array(tr.normal)
    n = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])
    p0 = np.array([(size - 1) / 2, (size - 1) / 2]) + offset_px * n
    y, x = np.mgrid[0:size, 0:size].astype(float)
    D = (x - p0[0]) * n[0] + (y - p0[1]) * n[1]
    return dark + (bright - dark) * box_step(D, n, sigma), p0, n


def render_disc(radius, center, sigma, inside, outside, size):
    if _HAVE_SIM:
        img, tr = _sim.render_disc(radius, tuple(center), sigma, size=(size, size), inside_dn=inside,
                                   outside_dn=outside, bits=None)
        return img
    from scipy.special import chndtr

    y, x = np.mgrid[0:size, 0:size].astype(float)
    r = np.hypot(x - center[0], y - center[1])
    frac = (r < radius).astype(float)
    band = np.abs(r - radius) < 6 * sigma + 1.0
    o = (np.arange(16) + 0.5) / 16 - 0.5
    ox, oy = (a.ravel() for a in np.meshgrid(o, o))
    rr = np.hypot(x[band][:, None] + ox - center[0], y[band][:, None] + oy - center[1])
    frac[band] = chndtr((radius / sigma) ** 2, 2, (rr / sigma) ** 2).mean(axis=1)
    return outside + (inside - outside) * frac


# ------------------------------------------------------------------ bounds


def row_bound(angle_rad, sigma, contrast, noise, phases=None):
    """One-row known-levels CRLB (px, along the normal) for a blurred step seen along
    the image axis nearest its normal, RMS over sub-pixel phases."""
    n = np.array([math.cos(angle_rad), math.sin(angle_rad)])
    c = max(abs(n[0]), abs(n[1]))
    ph = np.linspace(-0.5, 0.5, 41)[:-1] if phases is None else np.asarray(phases)
    k = np.arange(-40, 41)
    D = c * (k[None, :] - ph[:, None])
    f = box_lsf(D, n, sigma)
    info = (contrast / noise) ** 2 * (f**2).sum(axis=1)
    return float(np.sqrt(np.mean(1.0 / info)))


def line_image_bound(p0, n, sigma, contrast, noise, centre, radius):
    """CRLB (levels known) of a straight edge's offset from every pixel of the image
    whose projection on the edge lies within the chord used (points within
    ``radius`` of ``centre``): sigma_n / (B sqrt(sum_p f(D_p)^2))."""
    size = 64
    y, x = np.mgrid[0:size, 0:size].astype(float)
    q = np.stack([x - p0[0], y - p0[1]], -1)
    D = q @ n
    tau = np.array([-n[1], n[0]])
    along = q @ tau
    ac = (np.asarray(centre) - p0) @ tau
    dc = (np.asarray(centre) - p0) @ n
    half = math.sqrt(max(radius**2 - dc**2, 0.0))
    sel = np.abs(along - ac) <= half
    f = box_lsf(D[sel], n, sigma)
    return float(noise / (contrast * np.sqrt(np.sum(f**2))))


def circle_image_bound(center, R, sigma, contrast, noise, size):
    """CRLB (levels known) of (cx, cy, R) from every pixel of a disc image:
    Fisher = (B / sigma_n)^2 sum_p f(D_p)^2 [nx, ny, 1][nx, ny, 1]^T, D_p = r_p - R.
    Returns (2-D centre bound sqrt(var cx + var cy), diameter bound 2 sd(R))."""
    y, x = np.mgrid[0:size, 0:size].astype(float)
    dx, dy = x - center[0], y - center[1]
    r = np.hypot(dx, dy)
    sel = np.abs(r - R) < 8 * sigma + 2
    r, dx, dy = r[sel], dx[sel], dy[sel]
    nrm = np.stack([dx / r, dy / r], -1)
    f = box_lsf(r - R, nrm, sigma)
    g = f[:, None] * np.column_stack([nrm, np.ones_like(r)])
    F = (contrast / noise) ** 2 * (g.T @ g)
    C = np.linalg.inv(F)
    return float(np.sqrt(C[0, 0] + C[1, 1])), float(2 * np.sqrt(C[2, 2]))


def free_level_factor(sigma_eff, half_width=5):
    """sqrt(CRLB(t | A, B, s free) / CRLB(t | known)) for the erf window."""
    out = []
    for t in np.linspace(-0.5, 0.5, 21):
        u = np.arange(-half_width, half_width + 1) - t
        z = u / sigma_eff
        phi = np.exp(-0.5 * z * z) / _S2P
        J = np.stack([np.ones_like(z), ndtr(z), phi / sigma_eff, phi * z / sigma_eff], 1)
        C = np.linalg.inv(J.T @ J)
        out.append((C[2, 2], 1.0 / np.sum((phi / sigma_eff) ** 2)))
    o = np.mean(out, axis=0)
    return float(np.sqrt(o[0] / o[1]))


def _f(x, nd=4):
    return f"{x:.{nd}f}"


# ------------------------------------------------------------------ Table 1


def paper_table1():
    """[Zhang2020]'s Table 1 (RMS px) as printed: {noise: (spline, moment, gaussian)}."""
    rows = {}
    txt = ""
    for p in sorted(PAPERS.glob("001_*.txt")):
        txt = p.read_text(encoding="utf-8")
    for lvl in ("0", "0.02", "0.04"):
        m = re.search(r"^" + re.escape(lvl) + r"\s+([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)\s*$", txt, re.M)
        if m:
            rows[float(lvl)] = tuple(float(v) for v in m.groups())
    if len(rows) != 3:  # the paper text is not here: its numbers, copied by hand
        rows = {0.0: (0.06221, 0.02485, 0.03164), 0.02: (0.08791, 0.04819, 0.04522),
                0.04: (0.11382, 0.08626, 0.05933)}
    return rows


def table1_image():
    """1600x1600 straight edge, grey 230 / 20 (of 255, on a 0-1 scale), 255x255
    Gaussian kernel sigma 7.5, 8x block average -> 200x200. Edge between fine rows 799
    and 800 (y = 799.5 with centre-origin pixels) -> coarse y = (799.5 - 3.5) / 8 = 99.5."""
    fine = np.full((1600, 1600), 230.0 / 255.0)
    fine[800:, :] = 20.0 / 255.0
    blurred = cv2.GaussianBlur(fine, (255, 255), 7.5, borderType=cv2.BORDER_REFLECT)
    coarse = blurred.reshape(200, 8, 200, 8).mean(axis=(1, 3))
    return coarse, 99.5


def table1_bound(noise):
    """One-row CRLB (coarse px), levels known, for the exact Table 1 profile."""
    B = (230.0 - 20.0) / 255.0
    rows = np.arange(200)
    fine = rows[:, None] * 8 + np.arange(8)[None, :]  # fine rows of each coarse row
    # mu_i(d) = mean_j [ bright - B Phi((y_j - y_e) / 7.5) ], y_e = 799.5 + 8 d
    dmu = (8.0 * B / 7.5) * np.exp(-0.5 * ((fine - 799.5) / 7.5) ** 2).mean(axis=1) / _S2P
    return float(noise / np.sqrt(np.sum(dmu**2)))


def bench_table1(trials=400, seed=1):
    base, truth = table1_image()
    cols = np.arange(80, 131)
    k = len(cols)
    paper = paper_table1()
    # effective blur of the coarse profile: sqrt(7.5^2 + 8^2/12) / 8
    s_eff = math.sqrt(7.5**2 + 64 / 12) / 8
    readings = [("sigma", 0.0), ("sigma", 0.02), ("sigma", 0.04),
                ("variance", 0.02), ("variance", 0.04)]
    rng = np.random.default_rng(seed)
    rows_out = []
    raw = {}
    for reading, level in readings:
        sn = level if reading == "sigma" else math.sqrt(level)
        T = trials if sn > 0 else 1
        bound = table1_bound(sn) if sn > 0 else 0.0
        errs = {ref: [] for ref in REFINERS}
        batch = 50
        for b0 in range(0, T, batch):
            nb = min(batch, T - b0)
            # stack the noisy copies vertically: one refine call per refiner and batch
            stack = np.concatenate([base + rng.normal(0, sn, base.shape) if sn > 0 else base
                                    for _ in range(nb)], axis=0)
            start = np.array([[c, 100 + 200 * t] for t in range(nb) for c in cols], float)
            normals = np.tile([0.0, -1.0], (len(start), 1))  # bright (230) on top
            for ref in REFINERS:
                ep = E.refine_edges(stack, start, normals, refiner=ref, drop_failed=False)
                y = ep.xy[:, 1] - 200 * np.repeat(np.arange(nb), k)
                errs[ref].append((y - truth).reshape(nb, k))
        res = {}
        for ref in REFINERS:
            e = np.concatenate(errs[ref], axis=0)
            ok = np.isfinite(e)
            per_row = float(np.sqrt(np.nanmean(e**2)))
            pooled = float(np.sqrt(np.nanmean(np.nanmean(e, axis=1) ** 2)))
            res[ref] = (per_row, pooled, float(np.nanmean(e)), float(ok.mean()))
        raw[(reading, level)] = (res, bound)
        pap = paper.get(level) if reading == "sigma" or level == 0.0 else paper.get(level)
        rows_out.append([
            f"{reading} {level:g} (sigma_n={sn:.4g})",
            *(f"{res[r][0]:.4f} / {res[r][1]:.4f}" for r in REFINERS),
            f"{res['erf'][2]:+.4f}",
            f"{100 * res['erf'][3]:.1f} %",
            f"{bound:.4f} / {bound / math.sqrt(k):.4f}" if sn else "0",
            (f"{res['erf'][0] / bound:.2f}" if sn else "-"),
            (" / ".join(f"{v:.4f}" for v in pap) if pap else "-"),
        ])
    head = ["noise", *(f"{r}: row / pooled" for r in REFINERS), "erf bias", "erf rows kept",
            "CRLB row / pooled (k=51)", "erf row / CRLB", "paper: spline / moment / gaussian"]
    fac = free_level_factor(s_eff)
    text = (
        f"1600x1600 edge (grey 230 | 20 of 255, 0-1 scale), cv2.GaussianBlur 255x255 sigma 7.5, 8x block "
        f"average -> 200x200, truth y = 99.5 px; Gaussian noise added to the 200x200 image; columns 80-130 "
        f"(k = {k}); every refiner started at pixel row 100 with the normal (0, -1) (as `refine_edges`); "
        f"{trials} noise realisations per row. RMS error per row and pooled (mean of the 51 columns per "
        f"realisation); effective blur {s_eff:.3f} px. The one-row bound assumes the grey levels known; the "
        f"erf fit estimates them and the blur, which costs a factor {fac:.2f} for its 11-sample window. "
        f"Under the variance reading (sigma_n = 0.14 and 0.2 against a 0.82 step) single-row fits break "
        f"down: rows whose fit leaves the +-1.5 px window are rejected (not kept), and since the window "
        f"starts 0.5 px off the truth the rejections are lopsided, which is the bias shown; NOTES.md rules "
        f"this reading out (the paper's figures would be far below the bound).\n\n"
        + md_table(head, rows_out)
    )
    return text, raw


# ------------------------------------------------------------------ random edges


def bench_random_edges(n_edges=60, noises=(0.0, 1.0, 2.0, 5.0), sigma=1.0, seed=2):
    rng = np.random.default_rng(seed)
    cfg = [(rng.uniform(0, 360), rng.uniform(-0.5, 0.5)) for _ in range(n_edges)]
    imgs = [render_edge(a, o, sigma) for a, o in cfg]
    contrast = 210.0
    rows_out = []
    summary = {}
    for noise in noises:
        per = {r: [] for r in REFINERS}
        pooled = {r: [] for r in REFINERS}
        bounds = []
        pbounds = []
        ks = []
        per_pool, pooled_pool = [], []
        nrng = np.random.default_rng(100 + int(noise * 10))
        for (ang, _off), (img, p0, n) in zip(cfg, imgs):
            im = img + nrng.normal(0, noise, img.shape) if noise else img
            for ref in REFINERS:
                ep = E.detect_edges(im, refiner=ref)
                sel = np.hypot(*(ep.xy - 31.5).T) < 24  # away from the image border
                d = (ep.xy[sel] - p0) @ n
                d = d[np.abs(d) < 1.0]  # the true edge (no noise edges count as hits)
                per[ref].append(d)
                pooled[ref].append(d.mean() if len(d) else np.nan)
                if ref == "erf":
                    ks.append(len(d))
            ep = E.detect_edges(im, pool_levels=True)
            sel = np.hypot(*(ep.xy - 31.5).T) < 24
            d = (ep.xy[sel] - p0) @ n
            d = d[np.abs(d) < 1.0]
            per_pool.append(d)
            pooled_pool.append(d.mean() if len(d) else np.nan)
            if noise:
                bounds.append(row_bound(math.radians(ang), sigma, contrast, noise))
                pbounds.append(line_image_bound(p0, n, sigma, contrast, noise, (31.5, 31.5), 24.0))
        b_row = float(np.sqrt(np.mean(np.square(bounds)))) if noise else 0.0
        b_pool = float(np.sqrt(np.mean(np.square(pbounds)))) if noise else 0.0
        k_mean = float(np.mean(ks))
        d_erf = np.concatenate(per["erf"])
        rms = {r: float(np.sqrt(np.mean(np.concatenate(per[r]) ** 2))) for r in REFINERS}
        prms = {r: float(np.sqrt(np.nanmean(np.square(pooled[r])))) for r in REFINERS}
        summary[noise] = (rms, prms, float(d_erf.mean()), b_row, k_mean, b_pool)
        rows_out.append([
            f"{noise:g}",
            *(f"{rms[r]:.4f}" for r in REFINERS),
            f"{d_erf.mean():+.4f}",
            f"{b_row:.4f}" if noise else "0",
            f"{rms['erf'] / b_row:.2f}" if noise else "-",
            f"{prms['erf']:.4f}",
            f"{b_pool:.4f}" if noise else "0",
            f"{prms['erf'] / b_pool:.2f}" if noise else "-",
            f"{np.sqrt(np.mean(np.concatenate(per_pool) ** 2)):.4f} / "
            f"{np.sqrt(np.nanmean(np.square(pooled_pool))):.4f}",
        ])
    head = ["noise (grey)", *(f"{r} RMS" for r in REFINERS), "erf bias", "CRLB row", "erf / CRLB",
            "erf pooled RMS", "CRLB pooled (image)", "pooled / CRLB",
            "erf pool_levels=True: point / pooled RMS"]
    text = (
        f"{n_edges} straight edges, random normal angle (0-360 deg) and sub-pixel offset, grey 20 | 230, "
        f"Gaussian PSF sigma {sigma} px + pixel box, 64x64 float images "
        f"({'sim.render_edge' if _HAVE_SIM else 'analytic renderer'}), Gaussian noise; full "
        f"`detect_edges` (Canny with default thresholds + refinement); errors = signed distance of every "
        f"point (within 24 px of the centre) to the true line. Pooled = mean over the ~{summary[noises[0]][4]:.0f} "
        f"points of each edge (one per row / column crossing). CRLB row = one-row bound (levels known) for "
        f"that angle, RMS over phases and edges; CRLB pooled = bound of the edge offset from every pixel "
        f"along the used chord (levels known). The last column is the option that pools the grey levels "
        f"and blur over neighbouring points: lower per-point noise, no gain for the edge as a whole.\n\n" + md_table(head, rows_out)
    )
    return text, summary


# ------------------------------------------------------------------ circles


def _fit_circle(xy):
    try:
        from sheetgauge.core.fitting import fit_circle

        f = fit_circle(xy)
        return np.asarray(f.center, float), float(f.radius), f.inliers
    except ImportError:
        pass
    # algebraic (Kasa) + geometric Gauss-Newton
    x, y = xy[:, 0], xy[:, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    sol = np.linalg.lstsq(A, x * x + y * y, rcond=None)[0]
    c = sol[:2] / 2
    r = math.sqrt(sol[2] + c @ c)
    for _ in range(20):
        dxy = xy - c
        rho = np.hypot(*dxy.T)
        J = np.column_stack([-dxy[:, 0] / rho, -dxy[:, 1] / rho, -np.ones_like(rho)])
        step = np.linalg.lstsq(J, -(rho - r), rcond=None)[0]
        c = c + step[:2]
        r = r + step[2]
    return c, r, np.ones(len(xy), bool)


def bench_circles(radii=(5, 10, 20, 50, 100, 200), noises=(0.0, 1.0, 2.0, 5.0), sigma=1.0,
                  trials=10, seed=3):
    rng = np.random.default_rng(seed)
    contrast = 210.0
    rows_out = []
    summary = {}
    # per-point bound for a circle: the row bound averaged over the angles round it
    angles = np.linspace(0, np.pi / 2, 19)
    for R in radii:
        size = int(2 * math.ceil(R + 6 * sigma + 8))
        for pol, (ins, out) in (("dark disc", (20.0, 230.0)), ("bright hole", (230.0, 20.0))):
            c_true = np.array([(size - 1) / 2, (size - 1) / 2]) + rng.uniform(-0.5, 0.5, 2)
            img = render_disc(float(R), c_true, sigma, ins, out, size)
            for noise in noises:
                nrng = np.random.default_rng(int(1000 * R + 10 * noise) + (pol == "bright hole"))
                ce, de, pb, prms, npts = [], [], [], [], []
                T = trials if noise else 1
                for _ in range(T):
                    im = img + nrng.normal(0, noise, img.shape) if noise else img
                    ep = E.detect_edges(im)
                    rr = np.hypot(*(ep.xy - c_true).T)
                    ep = ep.subset(np.abs(rr - R) < 1.5)  # the circle's points only
                    c, r, inl = _fit_circle(ep.xy)
                    # curvature correction (module doc of reference.edges): the fitted radius of
                    # the half-level circle plus sigma^2 / 2R, sigma = median profile blur
                    corr = float(E.curvature_bias_px(np.median(ep.sigma_px[inl]), r))
                    ce.append(np.hypot(*(c - c_true)))
                    de.append(2 * (r + corr - R))
                    rp = np.hypot(*(ep.xy - c_true).T) + corr - R
                    pb.append(rp.mean())
                    prms.append(np.sqrt(np.mean(rp**2)))
                    npts.append(len(ep))
                n_mean = float(np.mean(npts))
                if noise:
                    b_pt = float(np.sqrt(np.mean([row_bound(a, sigma, contrast, noise, np.linspace(-0.5, 0.5, 11))**2
                                                  for a in angles])))
                    b_c, b_d = circle_image_bound(c_true, float(R), sigma, contrast, noise, size)
                else:
                    b_pt = b_c = b_d = 0.0
                de = np.array(de)
                summary[(R, pol, noise)] = dict(center_rms=float(np.sqrt(np.mean(np.square(ce)))),
                                                diam_bias=float(de.mean()),
                                                diam_rms=float(np.sqrt(np.mean(de**2))),
                                                pt_bias=float(np.mean(pb)), pt_rms=float(np.sqrt(np.mean(np.square(prms)))),
                                                b_pt=b_pt, b_c=b_c, b_d=b_d, n=n_mean)
                s = summary[(R, pol, noise)]
                rows_out.append([
                    f"{R}", pol, f"{noise:g}", f"{n_mean:.0f}",
                    f"{s['pt_bias']:+.4f}", f"{s['pt_rms']:.4f}", f"{b_pt:.4f}" if noise else "0",
                    f"{s['center_rms']:.4f}", f"{b_c:.4f}" if noise else "0",
                    f"{s['diam_bias']:+.4f}", f"{s['diam_rms']:.4f}", f"{b_d:.4f}" if noise else "0",
                    f"{2 * float(E.curvature_bias_px(math.sqrt(sigma**2 + 1 / 12), R)):.4f}",
                ])
    head = ["R px", "disc", "noise", "points", "pt bias", "pt RMS", "CRLB pt", "centre RMS", "CRLB centre",
            "diam bias", "diam RMS", "CRLB diam", "uncorrected diam bias would be"]
    text = (
        f"Blurred discs (PSF sigma {sigma} px + pixel box, grey 20 | 230, "
        f"{'sim.render_disc' if _HAVE_SIM else 'analytic renderer'}), random sub-pixel centre, dark disc "
        f"(a target dot) and bright disc (a hole), {trials} noise realisations (1 noise-free); full "
        f"`detect_edges`, circle fit = `core.fitting.fit_circle` (geometric LSQ), curvature correction "
        f"`curvature_bias_px(median sigma_px, R_fit)` added to the radius (and to each point's radius for "
        f"the per-point columns). CRLB pt = one-row bound averaged over the angles round the circle; "
        f"centre (2-D distance) and diameter bounds from every pixel of the image (levels known).\n\n" + md_table(head, rows_out)
    )
    return text, summary


# ------------------------------------------------------------------ speed


_PART = []


def part_image():
    if _PART:
        return _PART[0]
    _PART.append(_part_image())
    return _PART[0]


def _part_image():
    if _sim is not None:
        try:
            st = _sim.SimStation.default()
            img, _ = st.render_part(_sim.paper_part(3.0), seed=0)
            return img, "sim.SimStation.default().render_part(paper_part(3.0), seed=0)"
        except Exception as exc:  # noqa: BLE001
            print("simulator part render failed, using a synthetic part:", exc)
    w, h, s = 3296, 2472, 4
    canvas = np.full((h * s, w * s), 255, np.uint8)
    cv2.rectangle(canvas, (600 * s, 350 * s), (2750 * s, 2100 * s), 0, -1)
    for cx, cy, r in [(900, 700, 60), (1500, 700, 90), (2200, 800, 40), (900, 1500, 120), (1700, 1400, 35)]:
        cv2.circle(canvas, (cx * s, cy * s), r * s, 255, -1, lineType=cv2.LINE_AA)
    img = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 0.9)
    img = 25 + 190 * img / 255 + np.random.default_rng(0).normal(0, 2.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), "synthetic rectangle with holes"


def bench_speed(runs=9):
    img, what = part_image()
    lo, hi = E.canny_thresholds(img)

    def timed(fn):
        ts, cpu = [], []
        out = None
        for _ in range(runs):
            t0, c0 = time.perf_counter(), time.process_time()
            out = fn()
            ts.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        return float(np.median(ts) * 1e3), float(np.min(ts) * 1e3), float(np.median(cpu) * 1e3), out

    rows = []
    fn_canny = lambda: cv2.Canny(img, lo, hi, L2gradient=True)  # noqa: E731
    fn_thr = lambda: E.canny_thresholds(img)  # noqa: E731
    tc, tcmin, cc, _ = timed(fn_canny)
    tt, ttmin, ct, _ = timed(fn_thr)
    rows.append(["bare cv2.Canny (same thresholds)", f"{tc:.1f}", f"{tcmin:.1f}", f"{cc:.1f}", "1.0", "-"])
    rows.append(["canny_thresholds (histogram, noise)", f"{tt:.1f}", f"{ttmin:.1f}", f"{ct:.1f}",
                 f"{tt / tc:.1f}", "-"])
    res = {}
    for ref in REFINERS:
        td, tdmin, cd, ep = timed(lambda r=ref: E.detect_edges(img, refiner=r))
        res[ref] = (td, tc, len(ep))
        rows.append([f"detect_edges(refiner={ref!r})", f"{td:.1f}", f"{tdmin:.1f}", f"{cd:.1f}",
                     f"{td / tc:.1f}", f"{len(ep)}"])
    tch, _, cch, ep = timed(lambda: E.detect_edges(img, chains=True))
    rows.append(["detect_edges(erf, chains=True)", f"{tch:.1f}", "-", f"{cch:.1f}", f"{tch / tc:.1f}", f"{len(ep)}"])
    try:
        load = "load average %.1f %.1f %.1f" % tuple(__import__("os").getloadavg())
    except OSError:
        load = "load average unknown"
    text = (f"{img.shape[1]}x{img.shape[0]} {img.dtype} backlit part image ({what}); medians (and minima) "
            f"of {runs} runs in one process, OpenCV threads {cv2.getNumThreads()}, {load} at the end; the "
            f"machine is shared, so the ratio to a bare Canny in the same run and the CPU time "
            f"(`process_time`, all threads of this process) are the stable figures.\n\n"
            + md_table(["step", "median ms", "min ms", "CPU ms (median)", "x Canny", "edge points"], rows))
    return text, res


# ------------------------------------------------------------------ narrow slots


def bench_slots(widths=(2, 3, 4, 5, 6, 8, 12), noises=(0.0, 1.0, 2.0), sigma=0.85, trials=20, seed=5):
    """Two close edges of opposite polarity (a dark slot): the 11-sample window of one
    reaches the other; the erf trims those samples.  Mean signed error of each side
    (positive = the slot reads wider), vertical slot through a 40x40 image."""
    rng = np.random.default_rng(seed)
    rows = []
    worst0 = 0.0
    for w in widths:
        off = rng.uniform(-0.5, 0.5)
        x0, x1 = 19.5 + off - w / 2, 19.5 + off + w / 2
        left = _shifted_edge(180.0, x0, sigma)
        right = _shifted_edge(0.0, x1, sigma)
        base = np.maximum(left, right)
        cells = [f"{w:g}"]
        for noise in noises:
            el, er = [], []
            for _ in range(trials if noise else 1):
                img = base + rng.normal(0, noise, base.shape) if noise else base
                ep = E.detect_edges(img)
                mid = (ep.pixel[:, 1] > 8) & (ep.pixel[:, 1] < 31)
                xl = ep.xy[mid & (ep.xy[:, 0] < 19.5 + off), 0]
                xr = ep.xy[mid & (ep.xy[:, 0] > 19.5 + off), 0]
                el.append(np.mean(x0 - xl) if len(xl) else np.nan)
                er.append(np.mean(xr - x1) if len(xr) else np.nan)
            a, b = float(np.nanmean(el)), float(np.nanmean(er))
            if noise == 0 and w >= 5:
                worst0 = max(worst0, abs(a), abs(b))
            cells.append(f"{a:+.4f} / {b:+.4f}")
        rows.append(cells)
    text = (f"Dark slot of width w between two straight vertical edges (PSF sigma {sigma} px + pixel box, "
            f"grey 20 | 230, random sub-pixel position), `detect_edges`; mean outward error of the left / "
            f"right edge over the 22 central rows ({trials} noise realisations). Without the trimming a "
            f"6 px slot read each side 0.045 px out. What remains is the other edge's tail below the trimming "
            f"threshold: up to 0.015 px at 5 px and 0.037 px at 4 px depending on the phase (the test sweeps "
            f"it). Below ~4 px the slot never reaches the dark level (its darkest pixel is 53-80 grey for "
            f"w = 2), so no single-edge fit can place both sides; such points carry a large `residual` (3 grey at w = 2 against 0.4 on a clean "
            f"edge), and a joint two-edge model would be needed.\n\n"
            + md_table(["w px", *(f"noise {n:g}: left / right" for n in noises)], rows))
    return text, worst0


def _shifted_edge(angle_deg, x_line, sigma, size=40):
    """Vertical edge at column x_line (normal angle 0 or 180 deg) as a float image."""
    n = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])
    y, x = np.mgrid[0:size, 0:size].astype(float)
    D = (x - x_line) * n[0]
    return 20.0 + 210.0 * box_step(D, n, sigma)


# ------------------------------------------------------------------ simulator part


def bench_sim_holes():
    """End to end on the station simulator's full image of [Geng2016]'s part (T = 0):
    every hole's edge points -> circle fit + curvature correction, against the truth
    ellipse of the hole in px (mean semi-axis as the radius)."""
    if _sim is None:
        return "(simulator not available: skipped)"
    from sheetgauge.core.fitting import fit_circle

    st = _sim.SimStation.default()
    img, truth = st.render_part(_sim.paper_part(0.0), seed=0)
    ep = E.detect_edges(img)
    rows = []
    worst_c = worst_d = 0.0
    for c in truth.circles:
        el = c.ellipse_top
        cx, cy = el.center_px
        a, b = el.semi_axes_px
        R = 0.5 * (a + b)
        sel = np.abs(np.hypot(ep.xy[:, 0] - cx, ep.xy[:, 1] - cy) - R) < 1.5
        f = fit_circle(ep.xy[sel])
        corr = float(E.curvature_bias_px(np.median(ep.sigma_px[sel]), f.radius))
        dc = float(np.hypot(f.center[0] - cx, f.center[1] - cy))
        dd = 2 * (f.radius + corr - R)
        worst_c, worst_d = max(worst_c, dc), max(worst_d, abs(dd))
        rows.append([c.name, f"{2 * R:.2f}", f"{a - b:.3f}", f"{int(sel.sum())}", f"{dc:.4f}",
                     f"{2 * (f.radius - R):+.4f}", f"{dd:+.4f}"])
    sens = truth.sensor
    text = (f"`SimStation.default().render_part(paper_part(0.0), seed=0)`: {img.shape[1]}x{img.shape[0]} "
            f"{img.dtype}, PSF sigma {sens['blur_sigma_px']} px, read noise {sens['read_noise_dn']} DN, shot noise "
            f"(full well {sens['full_well_e']:.0f} e-), {truth.mm_per_px:.4f} mm/px; `detect_edges` (erf), points "
            f"within 1.5 px of each hole, `fit_circle`, + `curvature_bias_px(median sigma_px, R)`. Truth: the "
            f"projected hole's ellipse (semi-axes differ by the perspective, column a-b), mean semi-axis as R. "
            f"Median fitted blur {np.median(ep.sigma_px):.3f} px.\n\n"
            + md_table(["hole", "truth diam px", "a-b px", "points", "centre error px", "diam error uncorrected",
                        "diam error corrected"], rows)
            + f"\n\nWorst centre error {worst_c:.4f} px, worst corrected diameter error {worst_d:.4f} px.")
    return text


# ------------------------------------------------------------------ iso contours


def bench_contours(n_edges=30, noises=(0.0, 1.0, 2.0, 5.0), sigma=1.0, seed=4):
    from reference.contours import iso_contours, pick_level

    rng = np.random.default_rng(seed)
    cfg = [(rng.uniform(0, 360), rng.uniform(-0.5, 0.5)) for _ in range(n_edges)]
    imgs = [render_edge(a, o, sigma) for a, o in cfg]
    rows = []
    for noise in noises:
        nrng = np.random.default_rng(200 + int(10 * noise))
        out = {}
        for cubic in (True, False):
            errs = []
            for img, p0, n in imgs:
                im = img + nrng.normal(0, noise, img.shape) if noise else img
                cs = iso_contours(im, 125.0, cubic=cubic)
                p = max(cs, key=lambda ct: len(ct.points)).points
                d = (p - p0) @ n
                inner = (np.hypot(*(p - 31.5).T) < 24) & (np.abs(d) < 1.5)
                errs.append(d[inner])
            d = np.concatenate(errs)
            out[cubic] = (float(np.sqrt(np.mean(d**2))), float(d.mean()))
        rows.append([f"{noise:g}", f"{out[True][0]:.4f}", f"{out[True][1]:+.4f}", f"{out[False][0]:.4f}",
                     f"{out[False][1]:+.4f}"])
    img, what = part_image()
    tc = pick_level(img)
    runs = 7

    def med(fn):
        ts = []
        for _ in range(runs):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return float(np.median(ts) * 1e3)

    lo, hi = E.canny_thresholds(img)
    t_canny = med(lambda: cv2.Canny(img, lo, hi, L2gradient=True))
    t_iso = med(lambda: iso_contours(img, tc))
    t_fc = med(lambda: cv2.findContours((img < tc).view(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE))
    cs = iso_contours(img, tc)
    text = (
        f"`iso_contours(image, 125)` on {n_edges} random straight edges made as above (grey 20 | 230, "
        f"sigma {sigma} px, float images): signed distance of every vertex (within 24 px of the centre) to the "
        f"true line. The mid-grey iso-line of a blurred straight edge lies on the edge, so the noise-free row is "
        f"the tracer's own error. Under noise a vertex errs about as much as a refined edge point, but the "
        f"vertices of one edge share pixels (not independent) and the crossing picks up a small bias at 5 grey; "
        f"the refiners measure edges, the contour Q is the reference of [Geng2016], sec. 4.1.\n\n"
        + md_table(["noise (grey)", "cubic RMS", "cubic bias", "linear RMS", "linear bias"], rows)
        + f"\n\nSpeed on the {img.shape[1]}x{img.shape[0]} part image: `iso_contours` {t_iso:.1f} ms median "
        f"({len(cs)} contours, {sum(len(c.points) for c in cs)} vertices, Tc = {tc:.1f} from `pick_level`), "
        f"bare `cv2.Canny` {t_canny:.1f} ms, `cv2.findContours` on the thresholded mask {t_fc:.1f} ms "
        f"(ratio iso / Canny {t_iso / t_canny:.1f})."
    )
    return text


# ------------------------------------------------------------------ main


def main():
    t0 = time.perf_counter()
    parts = []
    t1_text, t1 = bench_table1()
    parts.append("### [Zhang2020], Table 1 protocol\n\n" + t1_text)
    print(t1_text, flush=True)
    re_text, re_sum = bench_random_edges()
    parts.append("### Random straight edges\n\n" + re_text)
    print(re_text, flush=True)
    c_text, c_sum = bench_circles()
    parts.append("### Circles, radius 5-200 px, with the curvature correction\n\n" + c_text)
    print(c_text, flush=True)
    sl_text, sl_worst = bench_slots()
    parts.append("### Narrow slots (two close edges)\n\n" + sl_text)
    print(sl_text, flush=True)
    h_text = bench_sim_holes()
    parts.append("### Simulator part image: holes end to end\n\n" + h_text)
    print(h_text, flush=True)
    k_text = bench_contours()
    parts.append("### Iso-grey contours (reference.contours, the baseline)\n\n" + k_text)
    print(k_text, flush=True)
    s_text, s_res = bench_speed()
    parts.append("### Speed\n\n" + s_text)
    print(s_text, flush=True)

    # goals, checked
    goals = []
    res0, _ = t1[("sigma", 0.0)]
    goals.append(("Table 1 noise-free erf < 0.001 px", res0["erf"][0] < 0.001, f"{res0['erf'][0]:.5f}"))
    paper = paper_table1()
    for lvl in (0.02, 0.04):
        res, bound = t1[("sigma", lvl)]
        goals.append((f"Table 1 sigma {lvl}: erf per row <= 1.5 x one-row CRLB", res["erf"][0] <= 1.5 * bound,
                      f"{res['erf'][0]:.4f} vs 1.5 x {bound:.4f}"))
        best_paper = min(paper[lvl])
        goals.append((f"Table 1 sigma {lvl}: erf pooled better than the paper (best {best_paper}), |bias| < 0.01",
                      res["erf"][1] < best_paper and abs(res["erf"][2]) < 0.01,
                      f"pooled {res['erf'][1]:.4f}, bias {res['erf'][2]:+.4f}"))
    for noise, (rms, prms, bias, b_row, k, b_pool) in re_sum.items():
        if noise:
            goals.append((f"random edges noise {noise:g}: erf RMS <= 1.5 x CRLB, |bias| < 0.01",
                          rms["erf"] <= 1.5 * b_row and abs(bias) < 0.01,
                          f"{rms['erf']:.4f} vs {b_row:.4f}, bias {bias:+.4f}"))
    best_ok = []
    for noise, (rms, prms, bias, b_row, k, b_pool) in re_sum.items():
        best = min(rms.values())
        best_ok.append(rms["erf"] <= 1.05 * best + 1e-4)  # noise-free both fits are ~1e-5 px
    goals.append(("default refiner (erf): lowest RMS of all refiners on random edges (within 5 % or 1e-4 px) at every noise",
                  all(best_ok), ", ".join(f"{nz:g}: erf {v[0]['erf']:.4f} / best other "
                                          f"{min(x for r, x in v[0].items() if r != 'erf'):.4f}"
                                          for nz, v in re_sum.items())))
    worst_bias = max(abs(v["diam_bias"]) / 2 for (R, pol, nz), v in c_sum.items() if nz == 0.0)
    goals.append(("circles noise-free: radius bias < 0.01 px at every radius", worst_bias < 0.01, f"worst {worst_bias:.4f}"))
    c1 = [v for (R, pol, nz), v in c_sum.items() if nz == 1.0]
    worst_c = max(v["center_rms"] for v in c1)
    worst_d = max(abs(v["diam_bias"]) + v["diam_rms"] * 0 for v in c1)
    worst_drms = max(v["diam_rms"] for v in c1)
    goals.append(("circles at 1 grey: centre RMS <= 0.01 px", worst_c <= 0.01, f"worst {worst_c:.4f}"))
    goals.append(("circles at 1 grey: diameter RMS error <= 0.02 px", worst_drms <= 0.02,
                  f"worst RMS {worst_drms:.4f}, worst bias {worst_d:.4f}"))
    ratio_pt = max(v["pt_rms"] / v["b_pt"] for (R, pol, nz), v in c_sum.items() if nz > 0 and R >= 10)
    goals.append(("circles R >= 10, noise > 0: per-point RMS <= 1.5 x CRLB", ratio_pt <= 1.5, f"worst ratio {ratio_pt:.2f}"))
    goals.append(("(extra) narrow slots 5-12 px noise-free: each side within 0.02 px", sl_worst < 0.02,
                  f"worst {sl_worst:.4f}"))
    td, tc, n = s_res["erf"]
    goals.append(("speed: Canny + erf refinement of every point <= 50 ms median", td <= 50.0,
                  f"{td:.1f} ms = {td / tc:.1f} x bare Canny ({tc:.1f} ms), {n} points"))
    gtab = md_table(["goal", "met", "measured"], [[g, "yes" if ok else "**no**", m] for g, ok, m in goals])
    parts.insert(0, "### Goals\n\n" + gtab)
    body = "\n\n".join(parts) + f"\n\n_Total benchmark time {time.perf_counter() - t0:.0f} s._\n"
    write_section("edges", "Sub-pixel edges (benchmarks/reference/edges.py: the baselines)", body)


if __name__ == "__main__":
    main()
