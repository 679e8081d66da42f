"""An independent renderer of the station: brute-force ray casting of a thick plate with
round holes, written apart from ``sheetgauge.sim`` (it shares no code with it nor with
``sheetgauge.core``: OpenCV undistorts the rays, numpy does the rest).

Why: the product's simulator renders walls one way; a method tuned to it can pass there and
fail on the world. This renderer makes its own choices, so that agreement between the two is
evidence about the method, not about one renderer:

* every pixel is integrated by supersampling, each ray cast from the projection centre
  through the distorted pixel: one ray per pixel far from every edge, ``ss`` x ``ss`` rays
  per pixel near one, and ``ss_edge`` x ``ss_edge`` rays in every pixel an edge crosses
  (its rays disagree, or its and a neighbour's rays saw different surfaces).  A regular
  4 x 4 grid reads a thin wall crescent's coverage with an error that does not average out
  along the short arc where it is widest: rendered that way (the first version of this
  renderer), the wall grey the measurement pools there came out w = -0.22 instead of
  -0.167 at T = 1 mm, and every hole read 0.005 mm large.  With 16 x 16 rays in the crossed pixels the wall share
  comes out -0.166 and every diameter and centre distance within 0.0005 mm of a 32 x 32
  render (noise-free, T = 1 mm, wall darker: ``benchmarks/independent_cell.py``);
* a ray that meets the top face (height T) inside the solid sees the top grey; otherwise it
  goes down through the plate's thickness and sees the wall grey if it enters the solid
  before height 0 (the wall of a hole, or the outline's wall facing the camera), else the
  backlight;
* the backlight may fall off radially (``corner_gain`` at the image corners): each ray
  that sees the backlight gets the backlight's grey at its own image point, so an edge
  pixel is the exact mix of a vignetted backlight and the unvignetted top face and wall
  (lit by the room, not by the backlight).  The first version scaled the finished grey by
  its share of backlight instead, which is not linear in the pixel's coverage: it lit
  every pixel an edge crosses by up to a quarter of the fall-off times the contrast
  and pushed edges toward the material;
* the image is then blurred with a Gaussian PSF (``blur_sigma_px``), shot and read noise
  are added and the result is quantised to 8 bits (``radiance`` gives the image before
  the blur, as floats).

Geometry (plane frame of the measurement plane, mm; heights toward the camera): a rectangle
``outline = (x0, y0, x1, y1)`` with round ``holes = [(cx, cy, r), ...]`` (the holes must lie
inside the outline, at least a wall's projected length from it and from each other).
"""

from __future__ import annotations

import cv2
import numpy as np


def _rays_plane(K, dist, R, t, up, uv):
    """Camera centre and unit ray directions (plane frame) for pixel points ``uv`` (N, 2)."""
    n = cv2.undistortPoints(uv.reshape(-1, 1, 2).astype(np.float64), K, dist).reshape(-1, 2)
    d_cam = np.column_stack([n, np.ones(len(n))])
    d = d_cam @ R  # R^T d for row vectors
    c = -R.T @ t
    return c, d


def _hit(c, d, up, h):
    """(x, y) where the rays meet the plane at height ``h`` above the measurement plane."""
    z = up * h
    s = (z - c[2]) / d[:, 2]
    return c[:2] + d[:, :2] * s[:, None]


TOP, WALL, BACK = 0, 1, 2  # what a ray sees
MIXED = 3  # a pixel whose rays saw more than one


def _shade(pt, pb, outline, holes):
    """What each ray sees (TOP, WALL or BACK), from its points at the top (pt) and bottom
    (pb) heights."""
    x0, y0, x1, y1 = outline
    out = np.full(len(pt), BACK, dtype=np.int8)
    cxy = np.array([[hx, hy] for hx, hy, _r in holes])
    rr = np.array([r for _x, _y, r in holes])
    # nearest hole to each ray at the top
    d2 = ((pt[:, None, :] - cxy[None, :, :]) ** 2).sum(-1)
    j = np.argmin(d2, axis=1)
    in_hole_top = d2[np.arange(len(pt)), j] < rr[j] ** 2
    in_rect_top = (pt[:, 0] > x0) & (pt[:, 0] < x1) & (pt[:, 1] > y0) & (pt[:, 1] < y1)
    solid_top = in_rect_top & ~in_hole_top
    out[solid_top] = TOP
    # inside a hole at the top: does the ray leave the hole's cylinder before the bottom?
    m = in_rect_top & in_hole_top
    if m.any():
        c = cxy[j[m]]
        p, q = pt[m] - c, pb[m] - pt[m]
        a = (q ** 2).sum(1)
        b = 2 * (p * q).sum(1)
        cc = (p ** 2).sum(1) - rr[j[m]] ** 2  # < 0: inside
        with np.errstate(invalid="ignore", divide="ignore"):
            s_exit = (-b + np.sqrt(b * b - 4 * a * cc)) / (2 * a)
        hits = np.where(a > 0, s_exit <= 1.0, False)
        out[np.flatnonzero(m)[hits]] = WALL
    # outside the outline at the top: does the ray enter the rectangle before the bottom?
    m = ~in_rect_top
    if m.any():
        p, q = pt[m], pb[m] - pt[m]
        with np.errstate(invalid="ignore", divide="ignore"):
            tx0, tx1 = (x0 - p[:, 0]) / q[:, 0], (x1 - p[:, 0]) / q[:, 0]
            ty0, ty1 = (y0 - p[:, 1]) / q[:, 1], (y1 - p[:, 1]) / q[:, 1]
        tmin = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
        tmax = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
        enters = (tmin <= tmax) & (tmin >= 0) & (tmin <= 1)
        out[np.flatnonzero(m)[enters]] = WALL
    return out


def _project(K, dist, rvec, t, up, xy, h):
    P = np.column_stack([xy, np.full(len(xy), up * h)])
    uv, _ = cv2.projectPoints(P, np.asarray(rvec, np.float64).reshape(3), t, K, dist)
    return uv.reshape(-1, 2)


def _solid_mask(K, dist, rvec, t, up, size, outline, holes, h, step_mm=0.25):
    """Pixel centres whose ray meets the solid at height ``h`` (polygon fill of the
    projected outline minus the projected holes, 1/16 px vertex precision)."""
    w, hgt = size
    x0, y0, x1, y1 = outline
    n = lambda a, b: max(2, int(abs(b - a) / step_mm))  # noqa: E731
    ring = np.concatenate([
        np.column_stack([np.linspace(x0, x1, n(x0, x1), endpoint=False), np.full(n(x0, x1), y0)]),
        np.column_stack([np.full(n(y0, y1), x1), np.linspace(y0, y1, n(y0, y1), endpoint=False)]),
        np.column_stack([np.linspace(x1, x0, n(x0, x1), endpoint=False), np.full(n(x0, x1), y1)]),
        np.column_stack([np.full(n(y0, y1), x0), np.linspace(y1, y0, n(y0, y1), endpoint=False)]),
    ])
    m = np.zeros((hgt, w), np.uint8)
    SH = 4
    cv2.fillPoly(m, [np.round(_project(K, dist, rvec, t, up, ring, h) * 2 ** SH).astype(np.int32)], 1, cv2.LINE_8, SH)
    for hx, hy, r in holes:
        a = np.linspace(0, 2 * np.pi, max(64, int(2 * np.pi * r / step_mm)), endpoint=False)
        circ = np.column_stack([hx + r * np.cos(a), hy + r * np.sin(a)])
        cv2.fillPoly(m, [np.round(_project(K, dist, rvec, t, up, circ, h) * 2 ** SH).astype(np.int32)], 0, cv2.LINE_8, SH)
    return m.astype(bool)


def backlight_gain(uv, image_size, corner_gain):
    """Fall-off of the backlight at pixel points ``uv`` (N, 2): 1 at the image centre,
    ``corner_gain`` at the corners, quadratic in the radius."""
    w, h = image_size
    r2 = ((uv[:, 0] - (w - 1) / 2) ** 2 + (uv[:, 1] - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
    return 1.0 - (1.0 - float(corner_gain)) * r2


def _grid(n):
    offs = (np.arange(n) + 0.5) / n - 0.5
    return [a.ravel() for a in np.meshgrid(offs, offs)]


def radiance(K, dist, rvec, tvec, image_size, *, outline, holes, thickness_mm, top=45.0, wall=15.0,
             back=225.0, corner_gain=1.0, ss=4, ss_edge=16, edge_band_px=3):
    """The plate's image integrated over each pixel (float64 grey, before blur and noise);
    see the module docstring.

    Pixels farther than ``edge_band_px`` from every boundary (at the top and at the
    bottom height) see one surface only and are filled from two polygon masks; the others
    are integrated with ``ss`` x ``ss`` exact rays each, and again with ``ss_edge`` x
    ``ss_edge`` where those rays do not all see the same surface or a neighbour's rays
    saw another surface (the edge then runs between the two pixels' rays)."""
    K = np.asarray(K, np.float64)
    dist = np.asarray(dist, np.float64).ravel()
    R = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3))[0]
    t = np.asarray(tvec, np.float64).reshape(3)
    w, h = image_size
    c = -R.T @ t
    up = 1.0 if c[2] >= 0 else -1.0
    T = float(thickness_mm)
    grey = np.array([top, wall, back], np.float64)
    solid_top = _solid_mask(K, dist, rvec, t, up, image_size, outline, holes, T)
    solid_bot = _solid_mask(K, dist, rvec, t, up, image_size, outline, holes, 0.0)
    img = np.where(solid_top, grey[TOP], np.where(solid_bot, grey[WALL], np.nan))
    free = np.isnan(img)
    if free.any():
        yx = np.argwhere(free)
        img[free] = grey[BACK] * backlight_gain(yx[:, ::-1].astype(np.float64), image_size, corner_gain)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * edge_band_px + 1, 2 * edge_band_px + 1))
    grad = lambda m: cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_GRADIENT, kernel)  # noqa: E731
    band = (grad(solid_top) | grad(solid_bot)).astype(bool)

    def integrate(idx, n):
        uv = np.column_stack([idx % w, idx // w]).astype(np.float64)
        ox, oy = _grid(n)
        acc = np.zeros(len(idx))
        seen = np.zeros((len(idx), 3), np.int32)
        for k in range(len(ox)):
            p = uv + np.array([ox[k], oy[k]])
            cc, dd = _rays_plane(K, dist, R, t, up, p)
            what = _shade(_hit(cc, dd, up, T), _hit(cc, dd, up, 0.0), outline, holes)
            g = grey[what]
            b = what == BACK
            if corner_gain != 1.0 and b.any():
                g[b] = grey[BACK] * backlight_gain(p[b], image_size, corner_gain)
            acc += g
            seen[np.arange(len(idx)), what] += 1
        # what the pixel's rays saw: one surface, or MIXED
        return acc / len(ox), np.where((seen > 0).sum(axis=1) > 1, MIXED, np.argmax(seen, axis=1))

    idx = np.flatnonzero(band)
    vals, what = integrate(idx, ss)
    img.ravel()[idx] = vals
    if ss_edge > ss:
        # an edge crosses a pixel whose rays disagree, or runs between the rays of two
        # neighbours that each saw one surface, not the same (a near-vertical edge can stay
        # between two columns of rays for many rows)
        seen = np.where(solid_top, TOP, np.where(solid_bot, WALL, BACK)).astype(np.uint8)
        seen.ravel()[idx] = what
        k3 = np.ones((3, 3), np.uint8)
        crossed = (cv2.dilate(seen, k3) != cv2.erode(seen, k3)) & band
        fine = np.flatnonzero(crossed)
        img.ravel()[fine] = integrate(fine, ss_edge)[0]
    return img


def render_plate(K, dist, rvec, tvec, image_size, *, outline, holes, thickness_mm, top=45.0, wall=15.0,
                 back=225.0, corner_gain=1.0, blur_sigma_px=0.85, read_noise_dn=0.8, gain_e_per_dn=50.0,
                 ss=4, ss_edge=16, edge_band_px=3, seed=0):
    """8-bit image of the plate; see the module docstring and ``radiance``.
    ``corner_gain`` scales the backlight at the image corners (1: flat, 0.7: 70 %),
    quadratically in the radius."""
    img = radiance(K, dist, rvec, tvec, image_size, outline=outline, holes=holes, thickness_mm=thickness_mm,
                   top=top, wall=wall, back=back, corner_gain=corner_gain, ss=ss, ss_edge=ss_edge,
                   edge_band_px=edge_band_px)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    rng = np.random.default_rng(seed)
    electrons = np.clip(img, 0, None) * gain_e_per_dn
    noisy = rng.poisson(electrons) / gain_e_per_dn + rng.normal(0, read_noise_dn, img.shape)
    return np.clip(np.round(noisy), 0, 255).astype(np.uint8)


def demo_plate():
    """The 500 x 400 mm demo plate with 10 holes (diameters 8-60 mm), centred on the
    plane origin: (outline, holes)."""
    outline = (-250.0, -200.0, 250.0, 200.0)
    holes = [
        (-190.0, -140.0, 6.0), (-60.0, -150.0, 10.0), (80.0, -135.0, 15.0), (190.0, -140.0, 4.0),
        (-180.0, 10.0, 25.0), (0.0, 0.0, 30.0), (170.0, 20.0, 12.5), (-170.0, 140.0, 8.0),
        (20.0, 140.0, 20.0), (180.0, 145.0, 5.0),
    ]
    return outline, holes
