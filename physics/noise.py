"""Shot noise of a division-of-focal-plane polarization camera: a forward noise model.

Each pixel's four analyzer intensities I0, I45, I90, I135 (Malus' law,
:func:`physics.stokes.analyzers_from_stokes`) are photo-electron counts with
Poisson noise; the Stokes vector is re-estimated from them
(:func:`physics.stokes.stokes_from_analyzers`). With ``S0 = I0 + I90``
electrons, var S1 = var S2 = S0, so the AoP θ = ½·atan2(S2, S1) has

    σ_θ = 1 / (2·p·√S0)  [rad]

for DoLP p (first-order error propagation): the AoP noise grows as DoLP
falls, which is why the frame fit weights pixels by DoLP.

References
----------
.. [1] J. S. Tyo, D. L. Goldstein, D. B. Chenault, J. A. Shaw, "Review of
   passive imaging polarimetry for remote sensing applications", Applied
   Optics 45(22), 5453–5469 (2006), §5 (noise). doi:10.1364/AO.45.005453
"""

from __future__ import annotations

from numbers import Real

import numpy as np

from physics.stokes import analyzers_from_stokes, stokes_from_analyzers
from physics.validate import require_positive

__all__ = ["add_shot_noise", "aop_shot_noise_sigma_deg"]


def aop_shot_noise_sigma_deg(dolp, s0_electrons):
    """1-σ AoP shot noise σ_θ = 1/(2·p·√S0) [°] for DoLP p and S0 in photo-electrons."""
    p = np.asarray(dolp, dtype=float)
    n = np.asarray(s0_electrons, dtype=float)
    with np.errstate(divide="ignore"):
        return np.degrees(1.0 / (2.0 * p * np.sqrt(n)))


def add_shot_noise(stokes, electrons_at_max: Real, rng: np.random.Generator) -> np.ndarray:
    """Stokes frames [..., H, W, 3|4] with Poisson analyzer noise; the brightest S0 of each frame ↦ ``electrons_at_max``.

    Returned in the input's units (scaled back), S3 (if present) unchanged.
    """
    require_positive("electrons_at_max", electrons_at_max)
    S = np.asarray(stokes, dtype=float)
    peak = np.max(S[..., 0], axis=(-2, -1), keepdims=True)
    gain = np.where(peak > 0, electrons_at_max / np.where(peak > 0, peak, 1.0), 0.0)[..., None]
    counts = [np.clip(np.asarray(i), 0.0, None) for i in analyzers_from_stokes(S * gain)]
    noisy = [rng.poisson(c).astype(float) for c in counts]
    out = S.copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        out[..., :3] = np.where(gain > 0, np.asarray(stokes_from_analyzers(*noisy)) / np.where(gain > 0, gain, 1.0), 0.0)
    return out
