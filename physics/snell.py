"""Snell refraction at a flat interface: vector form, angles, critical angle, Snell's window.

Directions are unit 3-vectors with the component index last ``[..., 3]``.
Angles at the interface are degrees from the surface normal.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike
from jaxtyping import Array, Float

from physics.validate import (is_traced, require_broadcastable, require_finite,
                               require_positive, require_range)

#: Refractive index of water used throughout unless a scene says otherwise (docs/design.md).
N_WATER = 1.333


def _shape_only(shape):
    """A zero-stride stand-in with the given shape (for shape checks only)."""
    return np.broadcast_to(np.float32(0), shape)


def _unit(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def _check_vectors(**vs) -> None:
    for name, v in vs.items():
        if jnp.ndim(v) < 1 or jnp.shape(v)[-1] != 3:
            raise ValueError(f"{name} must be 3-vectors [..., 3] (got shape {tuple(jnp.shape(v))})")
        require_finite(name, v)
        if not is_traced(v) and bool(jnp.any(jnp.linalg.norm(jnp.asarray(v), axis=-1) == 0)):
            raise ValueError(f"{name} holds a zero vector; directions must be non-zero")


def refract(d: ArrayLike, normal: ArrayLike, n1: ArrayLike, n2: ArrayLike) -> Float[Array, "*batch 3"]:
    """Direction of the refracted ray (Snell's law in vector form).

    With the normal ``n`` turned to face the incoming ray (``n·d < 0``),
    ``cos θi = −n·d``, ``η = n1/n2`` and
    ``t = η·d + (η·cos θi − sqrt(1 − η²(1 − cos²θi)))·n``.

    Parameters
    ----------
    d : array [..., 3]
        Propagation direction of the incident ray (normalized here).
    normal : array [..., 3]
        Surface normal, either orientation (normalized here).
    n1, n2 : array
        Refractive index on the incident and on the transmitted side [unitless].

    Returns
    -------
    Array [..., 3]
        Unit propagation direction of the refracted ray; the zero vector where
        the ray is totally internally reflected (no transmitted ray).

    References
    ----------
    Glassner, A. S. (ed.) (1989). *An Introduction to Ray Tracing*, ch. 6
    (Heckbert's vector form). Born, M. & Wolf, E. (1999). *Principles of
    Optics*, 7th ed., §1.5.1.
    """
    _check_vectors(d=d, normal=normal)
    require_positive("n1", n1)
    require_positive("n2", n2)
    # Index arrays broadcast against the vectors' leading shape.
    require_broadcastable(d=d, normal=normal, n1=_shape_only(jnp.shape(n1) + (1,)),
                          n2=_shape_only(jnp.shape(n2) + (1,)))
    d = _unit(jnp.asarray(d))
    nrm = _unit(jnp.asarray(normal))
    dn = jnp.sum(d * nrm, axis=-1, keepdims=True)
    nrm = jnp.where(dn > 0, -nrm, nrm)  # face the incoming ray
    cos_i = jnp.abs(dn)
    eta = (jnp.asarray(n1) / jnp.asarray(n2))[..., None]
    k = 1.0 - eta**2 * (1.0 - cos_i**2)
    ok = k >= 0
    cos_t = jnp.sqrt(jnp.where(ok, k, 0.0))
    t = eta * d + (eta * cos_i - cos_t) * nrm
    return jnp.where(ok, t, 0.0)


def refraction_angle_deg(theta_i_deg: ArrayLike, n1: ArrayLike = 1.0,
                         n2: ArrayLike = N_WATER) -> Float[Array, "*batch"]:
    """Refraction angle θt = asin(n1/n2 · sin θi) [°].

    Parameters
    ----------
    theta_i_deg : array
        Angle of incidence from the normal [°], 0..90.
    n1, n2 : array
        Refractive index on the incident and transmitted side [unitless].

    Returns
    -------
    Array
        θt [°]; NaN where the incident angle exceeds the critical angle (total
        internal reflection, no refracted ray).

    References
    ----------
    Born & Wolf (1999), *Principles of Optics*, §1.5.1, eq. (8).
    """
    require_range("theta_i_deg", theta_i_deg, 0.0, 90.0, unit="°")
    require_positive("n1", n1)
    require_positive("n2", n2)
    require_broadcastable(theta_i_deg=theta_i_deg, n1=n1, n2=n2)
    s = jnp.asarray(n1) / jnp.asarray(n2) * jnp.sin(jnp.radians(jnp.asarray(theta_i_deg)))
    return jnp.where(s <= 1.0, jnp.degrees(jnp.arcsin(jnp.clip(s, -1.0, 1.0))), jnp.nan)


def critical_angle_deg(n_water: ArrayLike = N_WATER, n_air: ArrayLike = 1.0) -> Float[Array, "*batch"]:
    """Critical angle asin(n_air/n_water) [°] for light going from water into air.

    Past it (measured from the normal, in water) light is totally internally
    reflected. 48.61° for n = 1.333.

    References
    ----------
    Hecht, E. (2017). *Optics*, 5th ed., §4.7 (total internal reflection).
    """
    require_positive("n_water", n_water)
    require_positive("n_air", n_air)
    require_broadcastable(n_water=n_water, n_air=n_air)
    ratio = jnp.asarray(n_air) / jnp.asarray(n_water)
    if not is_traced(ratio) and bool(jnp.any(ratio >= 1.0)):
        raise ValueError("critical angle needs n_water > n_air (no total internal reflection otherwise)")
    return jnp.degrees(jnp.arcsin(ratio))


def snells_window_half_angle_deg(n_water: ArrayLike = N_WATER,
                                 n_air: ArrayLike = 1.0) -> Float[Array, "*batch"]:
    """Half-angle of Snell's window [°]: the whole sky, seen from below, fills this cone.

    Grazing light (incidence 90°) refracts to the critical angle, so the
    window's half-angle equals :func:`critical_angle_deg` (48.6° for
    n = 1.333).

    References
    ----------
    Horváth, G. & Varjú, D. (2004). *Polarized Light in Animal Vision*, ch. 14
    (Snell's window). Hecht (2017), *Optics*, §4.7.
    """
    return critical_angle_deg(n_water, n_air)


__all__ = ["N_WATER", "refract", "refraction_angle_deg", "critical_angle_deg",
           "snells_window_half_angle_deg"]
