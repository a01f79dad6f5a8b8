"""The polarization sensor: exposure, shot and read noise, saturation and ADC bit depth.

A rendered Stokes frame is seen through the four analyzers of the Sony
IMX250MZR (:func:`physics.stokes.analyzers_from_stokes`); the exposure
scales the mean analyzer signal inside the image circle to ``exposure`` ×
full well (auto-exposure on the mean: the sun's glint may saturate); each
analyzer pixel gets Gaussian
shot noise (variance = signal in electrons) and read noise; the signal
saturates at full well and is quantized to ``bit_depth`` bits; the Stokes
vector is recovered with :func:`physics.stokes.stokes_from_analyzers`.
Saturated pixels (the sun's glint) are returned as unusable.

The analyzers are modelled per pixel at the rendered resolution, not as a
spatial 2×2 mosaic: the library frames are the already demosaiced,
downsampled frames the paper works with (4× downsampled super-pixels).
"""

from __future__ import annotations

import numpy as np

from physics.stokes import analyzers_from_stokes, stokes_from_analyzers

__all__ = ["apply_sensor"]


def apply_sensor(stokes: np.ndarray, *, exposure: float, full_well_e: float, read_noise_e: float,
                 bit_depth: float, rng: np.random.Generator, inside: np.ndarray | None = None):
    """Stokes [H, W, 3] as the sensor records it, and the usable-pixel mask [H, W].

    Parameters
    ----------
    stokes : array [H, W, 3 or 4]
        Rendered (S0, S1, S2[, S3]) [any radiance unit].
    exposure : float
        Mean analyzer signal inside the image as a fraction of full well, (0, 1];
        0 returns the frame unchanged (no sensor model).
    full_well_e, read_noise_e : float
        Full-well capacity and read noise [electrons].
    bit_depth : float
        ADC bits.
    rng : numpy.random.Generator
    inside : bool array [H, W], optional
        Image circle (default: S0 > 0).

    Returns
    -------
    stokes : numpy.ndarray float32 [H, W, 3]
    usable : numpy.ndarray of bool [H, W]
        False where any analyzer saturated, or outside the image.
    """
    S = np.asarray(stokes, dtype=np.float64)[..., :3]
    lit = S[..., 0] > 0 if inside is None else np.asarray(inside, dtype=bool) & (S[..., 0] > 0)
    if exposure <= 0 or bit_depth <= 0:
        return S.astype(np.float32), lit
    analyzers = np.stack([np.asarray(a) for a in analyzers_from_stokes(S)])      # [4, H, W]
    ref = float(np.mean(analyzers[:, lit])) if lit.any() else 1.0
    gain = float(exposure) * float(full_well_e) / max(float(ref), 1e-30)          # electrons per unit
    e = np.clip(analyzers * gain, 0.0, None)
    return _expose(e, lit, gain, full_well_e, read_noise_e, bit_depth, rng)


def _expose(e, lit, gain, full_well_e, read_noise_e, bit_depth, rng):
    noisy = e + rng.standard_normal(e.shape) * np.sqrt(e + float(read_noise_e) ** 2)
    levels = 2.0 ** int(bit_depth) - 1.0
    dn = np.clip(np.round(noisy / float(full_well_e) * levels), 0.0, levels)
    usable = lit & ~np.any(dn >= levels, axis=0)
    i = dn / levels * float(full_well_e) / gain
    out = np.asarray(stokes_from_analyzers(i[0], i[1], i[2], i[3]), dtype=np.float32)
    return np.where(lit[..., None], out, 0.0).astype(np.float32), usable
