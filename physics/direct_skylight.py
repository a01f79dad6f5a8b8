"""The sky seen directly through Snell's window: its refracted radiance and polarization per view.

A camera under a flat surface that looks up at an in-water zenith angle
θw below the critical angle θc = asin(1/n) sees, besides the light
scattered in the water, the sky itself: the beam that arrives along the
view left the sky at θa = asin(n sin θw) with the same azimuth, and was
Fresnel-transmitted into the water with the n² radiance gain
(:func:`physics.sky_dome.transmitted_sky_stokes`, the one formula for that
beam; its sky is the Rayleigh dome of :mod:`physics.skylight`). Per unit
sky ratio r = πL/E_sun,

    S_direct(v) = n² M_T(θa) S_sky(ω_a(v)) / π     (θw < θc),   0 outside,

attenuated along the path by exp(−c·d / cos θw). That factor is left out
here: it sets the direct term's level against the scattered terms (the
fit's weight for it absorbs its mean) and tilts it across the window by
exp(−c·d·(1/cos θw − 1)) ≥ exp(−0.51·c·d) at the edge: 0.8 for a clear
lake 1 m deep (c·d = 0.4), but 0.09 for coastal water 2 m deep (c·d =
4.8), where the direct sky is faint (the fitted weight ~0.002) and this
matters least. The transmittance falls to zero
at the window's edge (grazing incidence in air), so the term is
continuous there, though steep.

The term is a function of (sun elevation, θw, Δφ) only, like the
scattered skylight, so it is tabulated on the same grid
(:func:`direct_skylight_table`) and looked up with
:func:`physics.skylight.table_stokes`. In clear, shallow water it is the
brightest light inside the window: the scattered light is of order b·d
of it (b the scattering coefficient, d the depth), so there the AoP a
camera sees inside the window is the refracted sky's, not the water's.

References
----------
.. [1] G. Horváth, D. Varjú, *Polarized Light in Animal Vision*, Springer
   (2004), ch. 14 (the sky's polarization pattern seen through Snell's window).
.. [2] C. D. Mobley, *Light and Water*, Academic Press (1994), §4.1 (n² law).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from physics.single_scattering import _view_geometry
from physics.single_scattering_steps import frame_rotation
from physics.sky_dome import transmitted_sky_stokes
from physics.skylight import ResponseTable, tabulate
from physics.snell import N_WATER, critical_angle_deg
from physics.stokes import rotate_linear_components


def direct_skylight_local(sun_elevation_deg, zenith_deg, dphi_deg, *, dolp_max=0.75, n_water: float = N_WATER):
    """The sky seen directly along views at (θw, Δφ), sun at heading 0, per unit sky ratio.

    Parameters
    ----------
    sun_elevation_deg : float
        Solar elevation in air [°].
    zenith_deg, dphi_deg : array
        View zenith angle θw in water [°] and image polar angle φ − h [°].
    dolp_max : float
        The sky's maximum DoLP δ [unitless]; the result is affine in δ.
    n_water : float
        Refractive index [unitless].

    Returns
    -------
    (I, Q, U) : tuple of Array [...]
        In the basis (e_θ, ·) of each view [sr⁻¹ per unit solar
        irradiance]; 0 outside the window.
    """
    zen = jnp.asarray(zenith_deg)
    geom = _view_geometry(zen, jnp.asarray(dphi_deg))
    with jax.ensure_compile_time_eval():
        theta_c = float(critical_angle_deg(n_water))
    inside = zen < theta_c
    sin_a = jnp.clip(float(n_water) * jnp.sin(jnp.radians(zen)), 0.0, 1.0)
    scale = jnp.where(inside, float(n_water), 0.0)            # horizontal part grows by sin θa / sin θw = n
    to_air = (geom.view[0] * scale, geom.view[1] * scale, jnp.sqrt(1.0 - sin_a * sin_a))
    theta_a = jnp.degrees(jnp.arcsin(sin_a))
    e_s, e_p, (i, q, u) = transmitted_sky_stokes(geom.view, to_air, theta_a, sun_elevation_deg, 0.0, dolp_max,
                                                 n_water)
    q, u = rotate_linear_components(q, u, *frame_rotation(e_s, e_p, geom.e_theta))
    return tuple(jnp.where(inside, x, 0.0) for x in (i, q, u))


@functools.lru_cache(maxsize=4)
def direct_skylight_table(n_water: float = N_WATER) -> ResponseTable:
    """The direct sky per unit sky ratio on the response-table grid: components (δ = 0, ∂/∂δ)."""
    def fn(e, th, ph):
        s0 = direct_skylight_local(e, th, ph, dolp_max=0.0, n_water=n_water)
        s1 = direct_skylight_local(e, th, ph, dolp_max=1.0, n_water=n_water)
        return jnp.stack([jnp.stack(s0), jnp.stack([a - b for a, b in zip(s1, s0)])])

    return tabulate(fn, ("direct0", "directd"))


__all__ = ["direct_skylight_local", "direct_skylight_table"]
