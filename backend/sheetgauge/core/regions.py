"""What in an image is part and what is background: grey levels, polarity, parts.

* :func:`grey_image`: a 2-D grey array from an 8/16-bit or float image (colour
  converted), checked.
* :func:`grey_levels`: the background and part grey levels of a two-level image (Otsu's
  split of a subsample, the median of each side) and the threshold ``Tc`` half-way
  between them ([Geng2016] sec. 4.1 segments at a fixed ``Tc``).
* Polarity.  A backlit part is dark on a bright background (``dark_on_bright``); a
  front-lit part is bright steel on a dark table (``bright_on_dark``).  ``"auto"``
  decides from the image's frame: the part lies inside the field, so the background
  fills the outermost ring of pixels.  A bright-on-dark image is inverted (full scale
  minus grey) and then measured exactly like a backlit one: the table plays the
  backlight's part (see ``core.pipeline`` for what that means for the walls).
* :func:`find_parts`: the threshold contours of every dark region (``cv2.findContours``
  on ``I < Tc``, two-level hierarchy): each top-level region that passes the part gate
  is a part, its inner contours its holes.  The gate keeps dust and stains out:
  a region must cover ``min_part_area_px`` and its core must be as dark as a part
  (:data:`PART_CORE_SHARE`), since a speck of dust on the glass is small and a stain or
  a film on the glass lets light through.

Pixel coordinates follow ``core.camera`` (origin at the centre of the top-left pixel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "POLARITIES",
    "PART_CORE_SHARE",
    "FRAME_RING_SHARE",
    "GreyLevels",
    "PartRegion",
    "ContourSet",
    "RegionError",
    "NoRegionError",
    "grey_image",
    "grey_levels",
    "detect_polarity",
    "find_parts",
]

POLARITIES = ("dark_on_bright", "bright_on_dark")

MIN_IMAGE_SIDE_PX = 16
"""Smaller images hold no measurable edge (an edge profile spans ±5 px)."""

LEVEL_SUBSAMPLE_PX = 400_000
"""Above this many pixels the levels are read from every 4th row and column (16× fewer
pixels; the medians of two populations of >25 000 pixels each move by < 0.1 grey)."""

MIN_CONTRAST_SHARE = 0.15
"""Part-to-background contrast needed, as a share of the background grey: below it the
two populations are not a part and a background but one uneven field."""

MIN_CONTRAST_NOISE = 8.0
"""... and at least this many noise sigmas of the background (an edge of 8 σ locates to
about 0.05 px with a 5-sample profile)."""

FRAME_RING_SHARE = 0.01
"""Width of the image frame read for the polarity, as a share of the shorter side (at
least 4 px): 25 px on an 8 MP image, well clear of a part placed in the field."""

PART_CORE_SHARE = 0.35
"""A dark region is a part only if its darkest tenth lies within this share of the
contrast above the part level (D + 0.35 (B - D)).  An opaque part's interior reaches the
top face's grey; dust on the glass and stains are thin and let the backlight through,
so their cores stay well above it (and the threshold at the half-way level already
drops specks that are fainter than that)."""

MIN_HOLE_POINTS = 12
"""A hole contour needs this many boundary pixels to be fitted (a 4 px wide hole)."""

HOLE_ORDER_ROW_PX = 50.0
"""Holes are listed row by row in bands of this height, then left to right: a stable
order of the contour ids from image to image."""


class RegionError(ValueError):
    """The image cannot be read as a part on a background (bad input)."""


class NoRegionError(RegionError):
    """No part found in the image."""


@dataclass(frozen=True)
class GreyLevels:
    """Grey levels of the (polarity-corrected: part dark) image: ``dark`` (part),
    ``bright`` (background), ``level`` (threshold), ``noise`` (background noise σ),
    ``polarity`` as seen, and whether the grey image was ``inverted`` for it."""

    dark: float
    bright: float
    level: float
    noise: float
    polarity: str
    inverted: bool

    def to_dict(self) -> dict:
        return {"dark": round(self.dark, 3), "bright": round(self.bright, 3), "level": round(self.level, 3),
                "noise": round(self.noise, 3), "polarity": self.polarity}


@dataclass(frozen=True)
class PartRegion:
    """One part: the index of its outer contour and of its holes in
    :attr:`ContourSet.points`, its area (px², holes not subtracted) and bounding box
    ``(x0, y0, x1, y1)`` px."""

    outer: int
    holes: tuple[int, ...]
    area_px: float
    bbox_px: tuple[float, float, float, float]

    @property
    def contour_ids(self) -> tuple[int, ...]:
        return (self.outer,) + self.holes


@dataclass(frozen=True)
class ContourSet:
    """The threshold contours of all parts: ``kinds`` ('outer' | 'hole') and ``points``
    ((N, 2) px, boundary pixel centres of the dark region) per contour; ``parts`` the
    regions, largest first; ``rejected`` why dark regions were not taken as parts."""

    kinds: tuple[str, ...]
    points: tuple[np.ndarray, ...]
    parts: tuple[PartRegion, ...]
    rejected: tuple[str, ...] = ()


def grey_image(image) -> np.ndarray:
    """The image as a 2-D grey array (uint8, uint16 and float32 kept as they are: the
    edge fits read, and convert, only the pixels they use)."""
    img = np.asarray(image)
    if img.size == 0:
        raise RegionError("empty image")
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[..., 0]
        elif img.shape[2] in (3, 4):
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
        else:
            raise RegionError(f"cannot read an image with {img.shape[2]} channels")
    if img.ndim != 2:
        raise RegionError(f"expected a 2-D image, got shape {img.shape}")
    if img.shape[0] < MIN_IMAGE_SIDE_PX or img.shape[1] < MIN_IMAGE_SIDE_PX:
        raise RegionError(f"image too small to measure: {img.shape[1]}x{img.shape[0]}")
    if not (np.issubdtype(img.dtype, np.integer) or np.issubdtype(img.dtype, np.floating)):
        raise RegionError(f"unsupported pixel type {img.dtype}")
    if np.issubdtype(img.dtype, np.floating) and not np.isfinite(img).all():
        raise RegionError("the image has non-finite pixel values")
    if img.dtype in (np.uint8, np.uint16, np.float32):
        return img
    return img.astype(np.float32)


def _full_scale(g: np.ndarray) -> float:
    return float(np.iinfo(g.dtype).max) if np.issubdtype(g.dtype, np.integer) else max(float(g.max()), 1.0)


def _hist_median(values: np.ndarray, counts: np.ndarray) -> float:
    """Median of ``values`` (ascending) repeated ``counts`` times, as np.median."""
    c = np.cumsum(counts)
    n = int(c[-1])
    a = values[np.searchsorted(c, (n - 1) // 2, side="right")]
    b = values[np.searchsorted(c, n // 2, side="right")]
    return float(0.5 * (a + b))


def _split(sub: np.ndarray) -> tuple[float, float, float, float]:
    """(Otsu threshold, median below, median above, MAD noise above) of a subsample."""
    lo, hi = float(sub.min()), float(sub.max())
    if hi - lo < 1e-6:
        raise NoRegionError("no part in the image: the image is uniform")
    if sub.dtype == np.uint8:
        # 8 bit: through a look-up table and histogram medians (np.median's convention)
        lut = np.clip((np.arange(256) - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)
        t8, _ = cv2.threshold(cv2.LUT(sub, lut), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)  # = lut[sub]
        t = lo + t8 * (hi - lo) / 255.0
        hist = np.bincount(sub.ravel(), minlength=256).astype(np.int64)
        vals = np.arange(256, dtype=np.float64)
        cut = int(np.floor(t)) + 1
        dark = _hist_median(vals[:cut], hist[:cut])
        if hist[cut:].sum():
            bright = _hist_median(vals[cut:], hist[cut:])
            dev = np.abs(vals[cut:] - bright)
            order = np.argsort(dev, kind="stable")
            noise = float(1.4826 * _hist_median(dev[order], hist[cut:][order]))
        else:
            bright, noise = hi, 0.0
        return t, dark, bright, noise
    s8 = np.clip((sub - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)
    t8, _ = cv2.threshold(s8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    t = lo + t8 * (hi - lo) / 255.0
    above = sub[sub > t]
    dark = float(np.median(sub[sub <= t]))
    bright = float(np.median(above)) if above.size else hi
    noise = float(1.4826 * np.median(np.abs(above - bright))) if above.size else 0.0
    return t, dark, bright, noise


def _frame(g: np.ndarray) -> np.ndarray:
    k = max(4, int(round(FRAME_RING_SHARE * min(g.shape))))
    return np.concatenate([g[:k].ravel(), g[-k:].ravel(), g[k:-k, :k].ravel(), g[k:-k, -k:].ravel()])


def detect_polarity(g: np.ndarray, threshold: float) -> str:
    """``dark_on_bright`` if most of the image's frame is brighter than ``threshold``
    (the background fills the frame), else ``bright_on_dark``."""
    return "dark_on_bright" if float(np.mean(_frame(g) > threshold)) >= 0.5 else "bright_on_dark"


def _invert(g: np.ndarray) -> np.ndarray:
    if g.dtype == np.uint8:
        return cv2.bitwise_not(g)
    if np.issubdtype(g.dtype, np.integer):
        return (np.iinfo(g.dtype).max - g).astype(g.dtype)
    return (np.float32(_full_scale(g)) - g).astype(np.float32)


def grey_levels(g: np.ndarray, polarity: str = "auto", level: float | None = None) -> tuple[np.ndarray, GreyLevels]:
    """The grey image with the part dark (inverted for ``bright_on_dark``) and its
    levels.  ``polarity``: "auto" | "dark_on_bright" | "bright_on_dark"; ``level``: a
    threshold to use instead of the half-way level (in the given image's greys)."""
    if polarity not in ("auto",) + POLARITIES:
        raise RegionError(f"polarity must be 'auto' or one of {POLARITIES}, got {polarity!r}")
    full = _full_scale(g)
    sub = np.ascontiguousarray(g[::4, ::4]) if g.size > LEVEL_SUBSAMPLE_PX else g
    split = _split(sub)
    seen = detect_polarity(g, split[0]) if polarity == "auto" else polarity
    inverted = seen == "bright_on_dark"
    if inverted:
        g = _invert(g)
        sub = np.ascontiguousarray(g[::4, ::4]) if g.size > LEVEL_SUBSAMPLE_PX else g
        if level is not None:
            level = full - float(level)  # the threshold in the inverted greys
        split = _split(sub)
    _, dark, bright, noise = split  # (not inverted: the same subsample, split once)
    # (16-bit containers often hold 10-12-bit data: judge the contrast against the
    # background's own level, not the container's full scale)
    if bright - dark < max(MIN_CONTRAST_SHARE * abs(bright), MIN_CONTRAST_NOISE * noise, 1e-3 * full):
        what = "dark part on a bright backlight" if not inverted else "bright part on a dark table"
        raise NoRegionError(f"no part in the image: no {what} (grey levels {dark:.0f} and {bright:.0f})")
    lv = 0.5 * (dark + bright) if level is None else float(level)
    return g, GreyLevels(dark, bright, lv, noise, seen, inverted)


def _dark_share(g: np.ndarray, contour: np.ndarray, levels: GreyLevels) -> float:
    """The 10th percentile grey inside a region (its bounding box, masked), as a share
    of the contrast above the part level."""
    x, y, w, h = cv2.boundingRect(contour)
    roi = g[y : y + h, x : x + w]
    mask = np.zeros((h, w), np.uint8)
    cv2.drawContours(mask, [contour - np.array([x, y], dtype=contour.dtype)], -1, 1, thickness=cv2.FILLED)
    inside = roi[mask.view(bool)]  # (0 and 1: valid booleans, no copy)
    if inside.size == 0:
        return 1.0
    if inside.size > 20_000:
        inside = inside[:: inside.size // 20_000]
    p10 = float(np.percentile(inside, 10))
    return (p10 - levels.dark) / max(levels.bright - levels.dark, 1e-9)


def find_parts(g: np.ndarray, levels: GreyLevels, *, min_part_area_px: float, min_hole_area_px: float) -> ContourSet:
    """Every part in the (part-dark) image: see the module docstring."""
    if g.dtype == np.uint8:
        # g < level  <=>  not g > ceil(level) - 1 for integers (one pass, no temporaries)
        mask = cv2.threshold(g, math.ceil(levels.level) - 1, 1, cv2.THRESH_BINARY_INV)[1]
    else:
        mask = (g < levels.level).astype(np.uint8)
    cs, hier = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if not cs:
        raise NoRegionError("no part in the image: nothing darker than the background")
    hier = hier[0]
    top = [i for i in range(len(cs)) if hier[i][3] < 0]
    areas = {i: abs(cv2.contourArea(cs[i])) for i in top}
    top.sort(key=lambda i: -areas[i])
    kinds: list[str] = []
    points: list[np.ndarray] = []
    parts: list[PartRegion] = []
    rejected: list[str] = []
    n_small = 0
    for i in top:
        if areas[i] < min_part_area_px:
            n_small += 1
            continue
        share = _dark_share(g, cs[i], levels)
        if share > PART_CORE_SHARE:
            x, y, w, h = cv2.boundingRect(cs[i])
            rejected.append(f"a dark region of {areas[i]:.0f} px at ({x + w / 2:.0f}, {y + h / 2:.0f}) px lets light "
                            f"through (its core is {100 * share:.0f} % of the way to the background): dust or a stain, not a part")
            continue
        holes = []
        child = hier[i][2]
        while child >= 0:
            if abs(cv2.contourArea(cs[child])) >= min_hole_area_px and len(cs[child]) >= MIN_HOLE_POINTS:
                holes.append(cs[child][:, 0, :].astype(np.float64))
            child = hier[child][0]
        holes.sort(key=lambda P: (round(P[:, 1].mean() / HOLE_ORDER_ROW_PX), P[:, 0].mean()))
        P = cs[i][:, 0, :].astype(np.float64)
        k0 = len(points)
        kinds.append("outer")
        points.append(P)
        kinds.extend("hole" for _ in holes)
        points.extend(holes)
        lo, hi = P.min(axis=0), P.max(axis=0)
        parts.append(PartRegion(k0, tuple(range(k0 + 1, k0 + 1 + len(holes))), float(areas[i]),
                                (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))))
    if not parts:
        biggest = max(areas.values()) if areas else 0.0
        why = f"; {rejected[0]}" if rejected else ""
        raise NoRegionError(
            f"no part in the image: the largest dark region has {biggest:.0f} px "
            f"(at least {min_part_area_px:.0f} px needed){why}"
        )
    if n_small:
        rejected.append(f"{n_small} dark speck(s) smaller than {min_part_area_px:.0f} px (dust) ignored")
    return ContourSet(tuple(kinds), tuple(points), tuple(parts), tuple(rejected))
