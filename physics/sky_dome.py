"""The sky in air and its refraction into the water: the beams every skylight term starts from.

The sky is a dome of uniform radiance, polarized as single Rayleigh
scattering predicts (:func:`rayleigh_sky_stokes`; :mod:`physics.skylight`
describes the model). A beam from it crosses the flat surface at θa and
continues in the water at θw = asin(sin θa / n) with the Fresnel
transmission Mueller matrix and the n² radiance gain
(:func:`transmitted_sky_stokes`): what :mod:`physics.skylight` scatters once
and what :mod:`physics.direct_skylight` sees straight through the window.

References
----------
Coulson (1988) for the sky's polarization, Born & Wolf (1999) §1.5.3 for
the transmission matrix, Mobley (1994) §4.1 for the n² law (full entries
in :mod:`physics.skylight`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from physics.fresnel import transmission_mueller
from physics.single_scattering_steps import _cross, _dot
from physics.snell import N_WATER


def rayleigh_sky_stokes(view_air, to_sun_air, e1, e2, dolp_max: ArrayLike):
    """(I, Q, U) of the Rayleigh-polarized sky of unit radiance seen along ``view_air``.

    Parameters
    ----------
    view_air : Vec3
        Unit direction toward the sky patch (upward), components (x, y, z).
    to_sun_air : Vec3
        Unit direction toward the sun.
    e1, e2 : Vec3
        Stokes basis of the skylight beam (⊥ its propagation −view_air,
        e1 × e2 = −view_air).
    dolp_max : array
        δ, the DoLP 90° from the sun [unitless].

    Returns
    -------
    tuple of Array
        I = 1, Q = p cos 2ψ, U = p sin 2ψ, p = δ sin²γ/(1 + cos²γ) and ψ the
        angle of the E-vector (∥ view × to_sun) from e1 toward e2 [unitless].

    References
    ----------
    Coulson (1988); Horváth & Varjú (2004), ch. 2.
    """
    cos_g = jnp.clip(_dot(view_air, to_sun_air), -1.0, 1.0)
    c2 = cos_g * cos_g
    p = dolp_max * (1.0 - c2) / (1.0 + c2)
    e = _cross(view_air, to_sun_air)
    c, s = _dot(e, e1), _dot(e, e2)
    n2 = c * c + s * s
    inv = jnp.where(n2 > 1e-30, 1.0 / jnp.where(n2 > 1e-30, n2, 1.0), 0.0)
    return jnp.ones_like(p), p * (c * c - s * s) * inv, p * 2.0 * c * s * inv


def horizontal_basis(to_source, fallback):
    """(e_s, e_p) Stokes basis of light arriving from ``to_source``: e_s horizontal ⊥ its vertical plane.

    e_s = (ω × ẑ)/|…| (for a source at azimuth a: (cos a, −sin a, 0), as
    :func:`physics.single_scattering.refraction_basis`), ``fallback`` where
    ω is vertical; e_p = k × e_s with k = −ω the propagation direction.
    """
    es = (to_source[1], -to_source[0], jnp.zeros_like(to_source[0]))
    n2 = _dot(es, es)
    ok = n2 > 1e-20
    inv = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, n2, 1.0)), 0.0)
    es = tuple(jnp.where(ok, c * inv, f) for c, f in zip(es, fallback))
    k = tuple(-c for c in to_source)
    return es, _cross(k, es)


def _sun_air(sun_elevation_deg, sun_heading_deg=0.0):
    e, a = jnp.radians(sun_elevation_deg), jnp.radians(sun_heading_deg)
    return (jnp.cos(e) * jnp.sin(a), jnp.cos(e) * jnp.cos(a), jnp.sin(e))


def transmitted_sky_stokes(to_source_water, to_source_air, theta_air_deg, sun_elevation_deg, sun_heading_deg,
                           dolp_max, n_water: float = N_WATER):
    """The sky's radiance just below the surface, per unit sky ratio: n² M_T(θa) S_sky / π.

    Parameters
    ----------
    to_source_water, to_source_air : tuple of 3 Array [...]
        Unit vectors toward the sky in the water and in air (one refracted
        beam: same azimuth, sin θa = n sin θw).
    theta_air_deg : Array [...]
        θa [°], the angle of incidence on the surface.
    sun_elevation_deg, sun_heading_deg : float
        The sun in the frame of those vectors [°].
    dolp_max : float
        δ [unitless].

    Returns
    -------
    e_s, e_p : tuple of 3 Array
        The beam's Stokes basis in the water (:func:`horizontal_basis`).
    (I, Q, U) : tuple of Array [...]
        In that basis [sr⁻¹ per unit solar irradiance].
    """
    sw, sa = to_source_water, to_source_air
    fallback = (jnp.ones_like(sw[0]), jnp.zeros_like(sw[0]), jnp.zeros_like(sw[0]))
    e_s, e_p_w = horizontal_basis(sw, fallback)
    _, e_p_a = horizontal_basis(sa, fallback)
    i_a, q_a, u_a = rayleigh_sky_stokes(sa, _sun_air(sun_elevation_deg, sun_heading_deg), e_s, e_p_a,
                                        dolp_max)
    m = transmitted_radiance_mueller(theta_air_deg, n_water)
    i_w = m[..., 0, 0] * i_a + m[..., 0, 1] * q_a
    q_w = m[..., 1, 0] * i_a + m[..., 1, 1] * q_a
    u_w = m[..., 2, 2] * u_a
    return e_s, e_p_w, (i_w, q_w, u_w)


def transmitted_radiance_mueller(theta_air_deg, n_water: float = N_WATER):
    """n² M_T(θa) / π [..., 4, 4]: sky radiance in air per unit sky ratio → radiance just below the surface.

    The Fresnel transmission Mueller matrix for incidence θa [°] from air
    (Born & Wolf 1999, §1.5.3) with the n² radiance gain (Mobley 1994, §4.1)
    and the 1/π of a sky of radiance r·E/π.
    """
    return transmission_mueller(jnp.asarray(theta_air_deg), 1.0, n_water) * (float(n_water) ** 2 / np.pi)


__all__ = ["horizontal_basis", "rayleigh_sky_stokes", "transmitted_radiance_mueller", "transmitted_sky_stokes"]
