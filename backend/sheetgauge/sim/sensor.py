"""Optics and sensor: backlight field, Gaussian PSF, noise, quantisation.

Maths
-----
Radiance is in units of the sensor's full scale (1.0 = the largest code). The
simulator's image chain is

    B = G_σ ⊗ box ⊗ L      the scene convolved with the Gaussian PSF (σ in px) and the
                           pixel box, sampled at pixel centres; computed exactly by
                           sim.raster.blurred_coverage for the piecewise-constant
                           scene (a sampled Gaussian applied to box-integrated pixels
                           is not the same: it moves edges by up to ~0.007 px at σ = 1)
    e = B · full_well_e    electrons; shot noise e ~ N(e, e) (Gaussian approximation
                           of Poisson, exact in mean and variance)
    DN = round(e / full_well_e · (2^bits − 1) + N(0, read_noise_dn²)), clipped

:func:`gaussian_blur` (sampled Gaussian, ±5σ) remains for smooth fields and for σ below
0.3 px, where the exact quadrature is not used.

12-bit images are stored in ``uint16`` with values 0…4095; 16-bit use 0…65535.

Backlight: ``L_b(u, v) = level · (1 − radial · ρ²) · (1 + gx · x̂ + gy · ŷ)`` with
``x̂ = (u − cx)/(W/2)``, ``ŷ = (v − cy)/(H/2)`` and ``ρ`` the distance from the image
centre over the half-diagonal: a smooth vignetting-like falloff plus a linear tilt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Sensor", "Backlight", "gaussian_blur", "expose", "dtype_for_bits"]


def dtype_for_bits(bits: int) -> type:
    if bits == 8:
        return np.uint8
    if bits in (10, 12, 14, 16):
        return np.uint16
    raise ValueError(f"unsupported bit depth {bits}; use 8, 12 or 16")


@dataclass(frozen=True)
class Backlight:
    """Uneven backlight brightness (fractions of full scale)."""

    level: float = 0.90
    radial_falloff: float = 0.08
    gradient: tuple[float, float] = (0.02, -0.015)

    def field(self, shape: tuple[int, int]) -> np.ndarray:
        """(H, W) float32 radiance of the bare backlight at each pixel centre."""
        H, W = int(shape[0]), int(shape[1])
        cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
        xh = ((np.arange(W) - cx) / max(W / 2.0, 1.0)).astype(np.float32)
        yh = ((np.arange(H) - cy) / max(H / 2.0, 1.0)).astype(np.float32)
        diag2 = (W / 2.0) ** 2 + (H / 2.0) ** 2
        rx = ((np.arange(W) - cx) ** 2 / diag2).astype(np.float32)
        ry = ((np.arange(H) - cy) ** 2 / diag2).astype(np.float32)
        radial = 1.0 - self.radial_falloff * (ry[:, None] + rx[None, :])
        tilt = 1.0 + self.gradient[0] * xh[None, :] + self.gradient[1] * yh[:, None]
        out = radial * tilt
        out *= np.float32(self.level)
        return out


@dataclass(frozen=True)
class Sensor:
    """Blur, noise and quantisation of the simulated camera.

    ``blur_sigma_px``: Gaussian PSF σ (0 = none). ``read_noise_dn``: read noise σ in
    output codes (DN). ``full_well_e``: electrons at full scale for shot noise (None =
    no shot noise). ``bits``: 8, 12 or 16.
    """

    bits: int = 8
    blur_sigma_px: float = 0.85
    read_noise_dn: float = 0.0
    full_well_e: float | None = None

    def __post_init__(self) -> None:
        dtype_for_bits(self.bits)
        if self.blur_sigma_px < 0 or self.read_noise_dn < 0:
            raise ValueError("blur and noise must be >= 0")

    @property
    def max_code(self) -> int:
        return (1 << self.bits) - 1

    def to_dict(self) -> dict:
        return {
            "bits": self.bits,
            "blur_sigma_px": self.blur_sigma_px,
            "read_noise_dn": self.read_noise_dn,
            "full_well_e": self.full_well_e,
        }


def gaussian_blur(img: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian PSF with a ±5σ kernel, borders replicated (float32 in, float32 out)."""
    if sigma_px <= 0:
        return img
    k = 2 * int(math.ceil(5.0 * sigma_px)) + 1
    return cv2.GaussianBlur(img, (k, k), sigmaX=sigma_px, sigmaY=sigma_px, borderType=cv2.BORDER_REPLICATE)


def expose(radiance: np.ndarray, sensor: Sensor, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Pixel-integrated radiance (full-scale units) -> quantised sensor image.

    Applies ``sensor.blur_sigma_px`` with a sampled Gaussian (callers that already
    convolved exactly with the PSF pass a sensor with ``blur_sigma_px = 0``), then shot
    and read noise as one Gaussian draw of variance ``DN · max_code / full_well_e +
    read_noise_dn²`` (DN²), then rounding and clipping.
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    img = gaussian_blur(np.ascontiguousarray(radiance, dtype=np.float32), sensor.blur_sigma_px)
    img = img * np.float32(sensor.max_code)
    shot = sensor.full_well_e is not None and sensor.full_well_e > 0
    if shot or sensor.read_noise_dn > 0:
        if shot:
            var = np.clip(img, 0.0, None)
            var *= np.float32(sensor.max_code / sensor.full_well_e)
            var += np.float32(sensor.read_noise_dn**2)
            np.sqrt(var, out=var)
        else:
            var = np.float32(sensor.read_noise_dn)
        noise = rng.standard_normal(img.shape, dtype=np.float32)
        noise *= var
        img += noise
    np.rint(img, out=img)
    np.clip(img, 0, sensor.max_code, out=img)
    return img.astype(dtype_for_bits(sensor.bits))
