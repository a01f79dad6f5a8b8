"""The low-pass filter of the multiply-scattered part of a frame (see :mod:`render.render_frame`).

The multiply-scattered remainder (full render − single-scattering render,
with common random numbers) is smooth, so it is filtered with a normalized
Gaussian, separately inside and outside Snell's window (and within the
image circle) so that the window's edge stays sharp.
"""

from __future__ import annotations

import functools

import numpy as np


def _gaussian_masked(field: np.ndarray, mask: np.ndarray, sigma: float) -> np.ndarray:
    """Normalized Gaussian convolution of ``field[..., c]`` over ``mask`` (zero outside it)."""
    from scipy.ndimage import gaussian_filter

    m = mask.astype(np.float64)
    den = gaussian_filter(m, sigma, mode="constant")
    out = np.empty_like(field, dtype=np.float64)
    for c in range(field.shape[-1]):
        num = gaussian_filter(field[..., c] * m, sigma, mode="constant")
        out[..., c] = np.where(m > 0, num / np.maximum(den, 1e-12), 0.0)
    return out


@functools.lru_cache(maxsize=64)
def _filter_regions(size: int, fov_deg: float, n_water: float, tilt_deg: float = 0.0,
                    tilt_rel_azimuth_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Pixels inside the image circle, inside and outside Snell's window.

    The window is the cone of half-angle θc around the surface normal
    (tilted by ``tilt_deg`` toward ``tilt_rel_azimuth_deg``, the tilt azimuth
    minus the camera heading).
    """
    from physics.fisheye import FisheyeCamera, pixel_polar
    from physics.snell import critical_angle_deg

    zen, phi, inside = (np.radians(np.asarray(a)) if i < 2 else np.asarray(a)
                        for i, a in enumerate(pixel_polar(FisheyeCamera.square(size, fov_deg))))
    alpha = phi - 0.5 * np.pi                     # azimuth relative to the heading
    t, a = np.radians(tilt_deg), np.radians(tilt_rel_azimuth_deg)
    cos_n = (np.sin(zen) * np.sin(alpha) * np.sin(t) * np.sin(a)
             + np.sin(zen) * np.cos(alpha) * np.sin(t) * np.cos(a) + np.cos(zen) * np.cos(t))
    window = cos_n > np.cos(np.radians(float(critical_angle_deg(n_water))))
    return inside & window, inside & ~window


def filter_multiple_scattering(ms: np.ndarray, size: int, fov_deg: float, n_water: float,
                               sigma_px: float, tilt_deg: float = 0.0,
                               tilt_rel_azimuth_deg: float = 0.0) -> np.ndarray:
    """Low-pass the multiply-scattered Stokes image separately inside/outside Snell's window."""
    out = np.zeros_like(ms, dtype=np.float64)
    regions = _filter_regions(int(size), float(fov_deg), float(n_water), round(float(tilt_deg), 6),
                              round(float(tilt_rel_azimuth_deg) % 360.0, 6))
    for region in regions:
        if region.any():
            out += _gaussian_masked(ms.astype(np.float64), region, sigma_px) * region[..., None]
    return out.astype(np.float32)


__all__ = ["filter_multiple_scattering"]
