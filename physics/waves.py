"""Wind-driven sea-surface slopes: the statistics a rough water surface is drawn from."""

from __future__ import annotations

import math


def cox_munk_mean_square_slope(wind_speed_m_s: float) -> float:
    """Total mean square slope σ² = 0.003 + 5.12e-3·U of a clean sea surface [unitless].

    U is the wind speed 12.5 m above the sea [m/s]; σ² is the sum of the
    up- and cross-wind slope variances (used here as an isotropic Gaussian).

    References
    ----------
    Cox, C. & Munk, W. (1954). Measurement of the roughness of the sea
    surface from photographs of the sun's glitter. *J. Opt. Soc. Am.*
    44(11), 838–850 (σ² = 0.003 + 5.12·10⁻³ U ± 0.004).
    """
    if not (math.isfinite(wind_speed_m_s) and wind_speed_m_s >= 0):
        raise ValueError(f"wind_speed_m_s must be >= 0 (got {wind_speed_m_s})")
    return 0.003 + 5.12e-3 * float(wind_speed_m_s) if wind_speed_m_s > 0 else 0.0
