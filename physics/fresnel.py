"""Fresnel coefficients of a flat dielectric interface, and the transmission Mueller matrix.

Sign convention of Born & Wolf (1999, §1.5.2): with cos θt from Snell's law,

    r_s = (n1 cos θi − n2 cos θt) / (n1 cos θi + n2 cos θt)
    r_p = (n2 cos θi − n1 cos θt) / (n2 cos θi + n1 cos θt)
    t_s = 2 n1 cos θi / (n1 cos θi + n2 cos θt)
    t_p = 2 n1 cos θi / (n2 cos θi + n1 cos θt)

(so r_p = tan(θi − θt)/tan(θi + θt), zero at Brewster's angle). Past the
critical angle cos θt is imaginary (principal root) and |r_s| = |r_p| = 1.

Stokes basis of the Mueller matrices here: the "s/p basis" of a beam, first
axis e_s perpendicular to the plane of incidence, second axis e_p = k × e_s
in it (so e_s × e_p = k, the propagation direction), S1 = I_s − I_p. This is
also the basis of Mitsuba's ``mi.mueller.specular_transmission`` (checked in
tests/test_snell_fresnel.py).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.typing import ArrayLike
from jaxtyping import Array, Float

from physics.validate import require_broadcastable, require_positive, require_range
from physics.snell import N_WATER


def _check(theta_i_deg, n1, n2) -> None:
    require_range("theta_i_deg", theta_i_deg, 0.0, 90.0, unit="°")
    require_positive("n1", n1)
    require_positive("n2", n2)
    require_broadcastable(theta_i_deg=theta_i_deg, n1=n1, n2=n2)


def _cosines(theta_i_deg, n1, n2):
    """cos θi (real) and cos θt (complex, principal root; imaginary under TIR)."""
    th = jnp.radians(jnp.asarray(theta_i_deg))
    n1 = jnp.asarray(n1)
    n2 = jnp.asarray(n2)
    cos_i = jnp.cos(th)
    sin_t2 = (n1 / n2) ** 2 * jnp.sin(th) ** 2
    cos_t = jnp.sqrt((1.0 - sin_t2).astype(jnp.result_type(cos_i.dtype, jnp.complex64)))
    return cos_i, cos_t, n1, n2


def fresnel_amplitudes(theta_i_deg: ArrayLike, n1: ArrayLike = 1.0, n2: ArrayLike = N_WATER):
    """Fresnel amplitude coefficients (r_s, r_p, t_s, t_p) of a flat interface.

    Parameters
    ----------
    theta_i_deg : array
        Angle of incidence from the normal [°], 0..90.
    n1, n2 : array
        Refractive index of the incident and the transmitting medium [unitless].

    Returns
    -------
    r_s, r_p, t_s, t_p : complex arrays
        Amplitude ratios (reflected or transmitted field over incident field)
        [unitless]; real below the critical angle.

    References
    ----------
    Born, M. & Wolf, E. (1999). *Principles of Optics*, 7th ed., §1.5.2
    (Fresnel formulae) and §1.5.4 (total reflection).
    """
    _check(theta_i_deg, n1, n2)
    cos_i, cos_t, n1, n2 = _cosines(theta_i_deg, n1, n2)
    a_s = n1 * cos_i + n2 * cos_t
    a_p = n2 * cos_i + n1 * cos_t
    r_s = (n1 * cos_i - n2 * cos_t) / a_s
    r_p = (n2 * cos_i - n1 * cos_t) / a_p
    t_s = 2.0 * n1 * cos_i / a_s
    t_p = 2.0 * n1 * cos_i / a_p
    return r_s, r_p, t_s, t_p


def fresnel_reflectance(theta_i_deg: ArrayLike, n1: ArrayLike = 1.0, n2: ArrayLike = N_WATER):
    """Power reflectance (R_s, R_p) = (|r_s|², |r_p|²) [unitless].

    Equal to 1 past the critical angle (total internal reflection).

    References
    ----------
    Born & Wolf (1999), *Principles of Optics*, §1.5.3.
    """
    r_s, r_p, _, _ = fresnel_amplitudes(theta_i_deg, n1, n2)
    return jnp.abs(r_s) ** 2, jnp.abs(r_p) ** 2


def fresnel_transmittance(theta_i_deg: ArrayLike, n1: ArrayLike = 1.0, n2: ArrayLike = N_WATER):
    """Power transmittance (T_s, T_p) [unitless].

    ``T = Re(n2 cos θt)/(n1 cos θi) · |t|²``: the ratio of transmitted to
    incident power through the same patch of surface (the factor accounts for
    the beam's change of speed and cross-section), so ``R + T = 1``. Written
    without the division, ``T_s = 4 n1 cos θi Re(n2 cos θt)/|n1 cos θi + n2 cos θt|²``,
    so it is finite at grazing incidence; zero past the critical angle.

    References
    ----------
    Born & Wolf (1999), *Principles of Optics*, §1.5.3.
    Hecht, E. (2017). *Optics*, 5th ed., §4.6.2.
    """
    _check(theta_i_deg, n1, n2)
    cos_i, cos_t, n1, n2 = _cosines(theta_i_deg, n1, n2)
    num = 4.0 * n1 * cos_i * jnp.real(n2 * cos_t)
    t_s = num / jnp.abs(n1 * cos_i + n2 * cos_t) ** 2
    t_p = num / jnp.abs(n2 * cos_i + n1 * cos_t) ** 2
    return t_s, t_p


def transmission_mueller(theta_i_deg: ArrayLike, n1: ArrayLike = 1.0,
                         n2: ArrayLike = N_WATER) -> Float[Array, "*batch 4 4"]:
    """Mueller matrix of the refracted beam, in the s/p bases of incident and refracted beams.

    ::

        M = ½ [[Ts+Tp, Ts−Tp,     0,        0    ],
               [Ts−Tp, Ts+Tp,     0,        0    ],
               [  0,     0,   2√(TsTp),     0    ],
               [  0,     0,       0,    2√(TsTp) ]]

    with the power transmittances of :func:`fresnel_transmittance`, so
    ``M[0, 0]`` applied to unpolarized light is the transmitted fraction of
    the power crossing the surface. Below the critical angle t_s and t_p are
    real and positive (no retardance). Unpolarized incident light leaves
    with ``S1 = ½(Ts − Tp) < 0``: the refracted beam is partly polarized
    in the plane of incidence (p).

    Parameters
    ----------
    theta_i_deg : array
        Angle of incidence [°], 0..90.
    n1, n2 : array
        Refractive index of the incident and the transmitting medium [unitless].

    Returns
    -------
    Array [..., 4, 4]
        Stokes basis: first axis s (⊥ plane of incidence), second
        p = k × s, for both beams; S1 = I_s − I_p.

    References
    ----------
    Born & Wolf (1999), §1.5.3. Collett, E. (2005). *Field Guide to
    Polarization*, SPIE, "Mueller matrices for reflection and transmission".
    Horváth & Varjú (2004), *Polarized Light in Animal Vision*, ch. 14
    (polarization of refracted skylight).
    """
    t_s, t_p = fresnel_transmittance(theta_i_deg, n1, n2)
    prod = t_s * t_p
    pos = prod > 0
    cross = jnp.where(pos, jnp.sqrt(jnp.where(pos, prod, 1.0)), 0.0)  # finite grad at TIR
    a = 0.5 * (t_s + t_p)
    b = 0.5 * (t_s - t_p)
    z = jnp.zeros_like(a)
    return jnp.stack([jnp.stack([a, b, z, z], -1),
                      jnp.stack([b, a, z, z], -1),
                      jnp.stack([z, z, cross, z], -1),
                      jnp.stack([z, z, z, cross], -1)], -2)


__all__ = ["fresnel_amplitudes", "fresnel_reflectance", "fresnel_transmittance",
           "transmission_mueller"]
