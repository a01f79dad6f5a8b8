"""The sun seen from inside the water through a flat (possibly tilted) surface.

The geometry and Fresnel transmission of the refracted sunbeam that the
renderer's sun emitter needs: Snell's law in vector form
(:func:`physics.snell.refract`) for the direction, the Fresnel transmission
Mueller matrix (:func:`physics.fresnel.transmission_mueller`) for its
polarization, and the cos θi / cos θt gain of the narrower refracted beam.
Scalar NumPy (one sun per scene), not a kernel.
"""

from __future__ import annotations

import math

import numpy as np

from physics.fresnel import transmission_mueller
from physics.snell import N_WATER, refract

__all__ = ["refracted_sun", "surface_normal"]


def surface_normal(tilt_deg: float = 0.0, tilt_azimuth_deg: float = 0.0) -> np.ndarray:
    """Unit normal of a water surface tilted by ``tilt_deg`` toward azimuth ``tilt_azimuth_deg`` [°]."""
    if not (np.isfinite(tilt_deg) and 0.0 <= tilt_deg < 45.0):
        raise ValueError(f"surface tilt must be in [0, 45)° (got {tilt_deg})")
    if not np.isfinite(tilt_azimuth_deg):
        raise ValueError(f"surface tilt azimuth must be finite (got {tilt_azimuth_deg})")
    t, a = math.radians(float(tilt_deg)), math.radians(float(tilt_azimuth_deg))
    return np.array([math.sin(t) * math.sin(a), math.sin(t) * math.cos(a), math.cos(t)])


def refracted_sun(elevation_deg: float, azimuth_deg: float, n_water: float = N_WATER,
                  normal=(0.0, 0.0, 1.0)) -> dict:
    """The sun seen from inside the water, through a flat surface with the given normal.

    Parameters
    ----------
    elevation_deg : float
        Solar elevation above the horizon [°], in (0, 90].
    azimuth_deg : float
        Solar azimuth from North toward East [°].
    n_water : float
        Refractive index of the water [unitless].
    normal : array-like (3,)
        Upward unit normal of the surface (default horizontal;
        :func:`surface_normal` for a tilted one, a nuisance of real data).

    Returns
    -------
    dict
        ``direction``: unit propagation direction of the refracted sunlight
        (world: +x East, +y North, +z up; pointing down); ``to_sun_air``:
        unit vector toward the sun in air; ``normal``: the surface normal;
        ``theta_i_deg``, ``theta_t_deg``: incidence and refraction angles
        from the normal [°]; ``t_avg, t_diff, t_cross``: ½(Ts+Tp), ½(Ts−Tp),
        √(TsTp) of :func:`physics.fresnel.transmission_mueller`;
        ``beam_factor``: cos θi / cos θt, the irradiance gain of the narrower
        refracted beam (per unit area normal to it) [unitless].

    References
    ----------
    Born, M. & Wolf, E. (1999). *Principles of Optics*, §1.5 (Snell, Fresnel;
    energy flux through the interface).
    """
    if not (np.isfinite(elevation_deg) and 0.0 < elevation_deg <= 90.0):
        raise ValueError(f"sun elevation must be in (0, 90]° (got {elevation_deg}°): "
                         "the sun is below the horizon; pick a daylight time or elevation")
    if not np.isfinite(azimuth_deg):
        raise ValueError(f"sun azimuth must be finite (got {azimuth_deg})")
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    el, az = math.radians(float(elevation_deg)), math.radians(float(azimuth_deg))
    to_sun = np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])
    cos_i = float(np.dot(to_sun, n))
    if cos_i <= 1e-6:
        raise ValueError(f"the sun (elevation {elevation_deg}°) is behind the tilted surface; "
                         "use a smaller tilt")
    theta_i = math.degrees(math.acos(min(1.0, cos_i)))
    # Sunlight propagates away from the sun.
    d_water = np.array(refract(-to_sun, n, 1.0, float(n_water)), dtype=float)
    d_water /= np.linalg.norm(d_water)
    cos_t = float(-np.dot(d_water, n))
    M = np.asarray(transmission_mueller(theta_i, 1.0, float(n_water)), dtype=float)
    return {
        "direction": d_water,
        "to_sun_air": to_sun,
        "normal": n,
        "theta_i_deg": theta_i,
        "theta_t_deg": math.degrees(math.acos(min(1.0, cos_t))),
        "t_avg": float(M[0, 0]),
        "t_diff": float(M[0, 1]),
        "t_cross": float(M[2, 2]),
        "beam_factor": cos_i / cos_t,
    }
