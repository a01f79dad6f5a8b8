"""The geometric and radiometric steps of the single-scattering model, one function each.

1. the refracted sun's direction under a flat surface (Snell in vector form);
2. the Fresnel-polarized sunbeam in the water and its polarization basis;
3. the scattering plane and angle between the sun's beam and a line of sight;
4. the rotation between two Stokes reference frames;
5. the attenuation along sun path and line of sight (the path weight).

:mod:`physics.single_scattering` composes them into Stokes images. Vectors
are (x, y, z) tuples of arrays, z up, y toward the camera heading.

References
----------
Born, M. & Wolf, E. (1999). *Principles of Optics*, §1.5 (Snell, Fresnel).
Chandrasekhar, S. (1960). *Radiative Transfer*, §15 (Stokes frame rotation).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike
from jaxtyping import Array, Float

from physics.fresnel import transmission_mueller
from physics.snell import N_WATER, refract

_TINY = 1e-30


#: A 3-vector as its (x, y, z) components, each an array (broadcast-compatible).
Vec3 = tuple


def _dot(a: Vec3, b: Vec3):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _components(v) -> tuple:
    """Split the last axis of an array into a tuple of arrays."""
    return tuple(v[..., i] for i in range(v.shape[-1]))


# --- 1. the refracted sun ------------------------------------------------------------

def refracted_sun_direction(sun_elevation_deg: ArrayLike, sun_heading_deg: ArrayLike,
                            n_water: ArrayLike = N_WATER) -> Float[Array, "*batch 3"]:
    """Unit vector from a point under water toward the refracted sun, in the camera frame.

    Parameters
    ----------
    sun_elevation_deg : array
        Solar elevation in air [°], (0, 90].
    sun_heading_deg : array
        Sun azimuth relative to the camera heading [°].
    n_water : array
        Refractive index of water [unitless].

    Returns
    -------
    Array [..., 3]
        (x, y, z) with z up and y toward the camera heading; its zenith angle
        is the refraction angle asin(sin(90° − e)/n).

    References
    ----------
    Snell's law in vector form, :func:`physics.snell.refract`.
    """
    e = jnp.radians(jnp.asarray(sun_elevation_deg))
    a = jnp.radians(jnp.asarray(sun_heading_deg))
    e, a = jnp.broadcast_arrays(e, a)
    to_sun = jnp.stack([jnp.cos(e) * jnp.sin(a), jnp.cos(e) * jnp.cos(a), jnp.sin(e)], -1)
    up = jnp.array([0.0, 0.0, 1.0], dtype=to_sun.dtype)
    # Propagation of sunlight is −to_sun; the refracted ray goes down, we look back up it.
    return -refract(-to_sun, up, 1.0, n_water)


# --- 2. Fresnel-polarized sunlight in the water ---------------------------------------

def incident_stokes(sun_elevation_deg: ArrayLike, n_water: ArrayLike = N_WATER) -> Float[Array, "*batch 4"]:
    """Stokes vector of the refracted sunbeam per unit solar irradiance (normal to the beam, in air).

    ``S = cos θi / cos θt · M_T(θi) · (1, 0, 0, 0)`` with θi = 90° − e,
    M_T the Fresnel transmission Mueller matrix. This is the irradiance on a
    plane normal to the refracted beam: M_T carries the power through a
    patch of surface, which the incident beam crosses with cross-section
    cos θi and the refracted beam with cos θt.

    Returns
    -------
    Array [..., 4]
        [W m⁻² per W m⁻²] in the beam's s/p basis (first axis horizontal,
        perpendicular to the sun's vertical plane; second p = k × s);
        S1 = ½(Ts − Tp)·cos θi/cos θt ≤ 0 (p-polarized excess).

    References
    ----------
    Born & Wolf (1999), *Principles of Optics*, §1.5.3; Horváth & Varjú
    (2004), *Polarized Light in Animal Vision*, ch. 14.
    """
    e = jnp.asarray(sun_elevation_deg)
    n = jnp.asarray(n_water)
    theta_i = 90.0 - e
    m = transmission_mueller(theta_i, 1.0, n)
    sin_t = jnp.sin(jnp.radians(theta_i)) / n
    cos_t = jnp.sqrt(1.0 - sin_t * sin_t)
    compress = jnp.sin(jnp.radians(e)) / cos_t            # cos θi / cos θt
    return m[..., :, 0] * compress[..., None]


def refraction_basis(sun_heading_deg: ArrayLike, to_sun_water: Vec3) -> tuple[Vec3, Vec3]:
    """The refracted beam's s/p Stokes basis (e_s, e_p) in the camera frame.

    e_s is horizontal, perpendicular to the sun's vertical plane (the plane
    of incidence); e_p = k × e_s with k = −to_sun_water the propagation
    direction, so e_s × e_p = k. Well defined even for the sun at zenith.
    Vectors are (x, y, z) component tuples.
    """
    a = jnp.radians(jnp.asarray(sun_heading_deg))
    e_s = (jnp.cos(a), -jnp.sin(a), jnp.zeros_like(a))
    k = tuple(-c for c in to_sun_water)
    return e_s, _cross(k, e_s)


# --- 3. scattering geometry ------------------------------------------------------------

def scattering_geometry(to_sun_water: Vec3, view: Vec3, fallback_normal: Vec3):
    """Scattering angle and scattering-plane normal for sunlight scattered into the line of sight.

    Vectors are (x, y, z) component tuples of broadcast-compatible arrays
    (per-pixel work stays in flat arrays that XLA fuses into one loop).

    Parameters
    ----------
    to_sun_water : Vec3
        Unit vector toward the refracted sun; sunlight propagates along its opposite.
    view : Vec3
        Unit viewing direction (from the camera outward); scattered light
        propagates along −view.
    fallback_normal : Vec3
        Unit vector ⊥ to ``to_sun_water`` used where the plane is undefined
        (view ∥ sun: forward or back scattering, where the choice does not
        change the result).

    Returns
    -------
    cos_theta : Array
        cos Θ = k_in · k_out = to_sun · view (Θ = 0: looking at the refracted sun).
    e_perp : Vec3
        Unit normal k_in × k_out / |…| = to_sun × view / |…|.
    """
    cos_theta = jnp.clip(_dot(to_sun_water, view), -1.0, 1.0)
    n = _cross(to_sun_water, view)
    n2 = _dot(n, n)
    ok = n2 > _TINY
    inv = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, n2, 1.0)), 0.0)
    e_perp = tuple(jnp.where(ok, c * inv, f) for c, f in zip(n, fallback_normal))
    return cos_theta, e_perp


# --- 4. Stokes frame rotations ---------------------------------------------------------

def frame_rotation(a1: Vec3, a2: Vec3, b1: Vec3):
    """(cos 2ψ, sin 2ψ) of the rotation from Stokes basis (a1, a2) to (b1, ·).

    ψ is the angle of b1 measured from a1 toward a2 (both bases orthonormal,
    ⊥ to the same propagation direction, same handedness); feed the result to
    :func:`physics.stokes.rotate_linear_components`. Dot products, no atan2:
    smooth everywhere.
    """
    c = _dot(b1, a1)
    s = _dot(b1, a2)
    return c * c - s * s, 2.0 * c * s


# --- 5. attenuation along the line of sight ------------------------------------------

def _exp_diff_ratio(a, b):
    """(e^{−a} − e^{−b}) / (b − a), = e^{−a} at a = b; overflow-free (a, b ≥ 0)."""
    lo = jnp.minimum(a, b)
    x = jnp.abs(b - a)
    small = x < 1e-6
    xs = jnp.where(small, 1.0, x)
    g = jnp.where(small, 1.0 - 0.5 * x, -jnp.expm1(-xs) / xs)
    return jnp.exp(-lo) * g


def path_weight(cos_view_zenith: ArrayLike, cos_sun_zenith_water: ArrayLike,
                depth_m: ArrayLike, sigma_t_per_m: ArrayLike, albedo: ArrayLike = 1.0):
    """Beer–Lambert line-of-sight integral of single scattering, b·∫ e^{−c(z/μs + t)} dt [unitless].

    A scattering point at distance t along the line of sight (zenith cosine
    μv) lies at depth z = d − t·μv; sunlight reaches it through the slant
    path z/μs (μs = cos of the refracted sun's zenith angle) and the
    scattered light travels t back, both attenuated by c = ``sigma_t_per_m``.
    The exponent is linear in t, so the integral is closed-form:

    - looking up (μv > 0), up to the surface t = d/μv:
      ``(d/μv)·(e^{−c d/μs} − e^{−c d/μv}) / (c d/μv − c d/μs)``;
    - looking horizontally or down (μv ≤ 0), an unbounded water body:
      ``e^{−c d/μs} / (c (1 − μv/μs))``.

    The returned weight includes the scattering coefficient b = ``albedo``·c:
    the pixel's radiance is p(Θ)·E_w times it (E_w the refracted irradiance,
    p the phase function).

    Parameters
    ----------
    cos_view_zenith : array
        μv, cosine of the viewing direction's zenith angle [unitless].
    cos_sun_zenith_water : array
        μs, cosine of the refracted sun's zenith angle [unitless], > 0.
    depth_m : array
        Camera depth [m], ≥ 0.
    sigma_t_per_m : array
        Beam attenuation coefficient c [m⁻¹], > 0.
    albedo : array
        Single-scattering albedo b/c [unitless].

    References
    ----------
    Beer–Lambert attenuation in the single-scattering approximation (e.g.
    Mobley, C. D. (1994). *Light and Water: Radiative Transfer in Natural
    Waters*, Academic Press).
    """
    mv = jnp.asarray(cos_view_zenith)
    ms = jnp.asarray(cos_sun_zenith_water)
    d = jnp.asarray(depth_m)
    c = jnp.asarray(sigma_t_per_m)
    up = mv > 0
    mv_up = jnp.where(up, mv, 1.0)
    length = d / mv_up
    a = c * d / ms
    b = c * length
    looking_up = length * _exp_diff_ratio(a, b)
    k = c * (1.0 - jnp.where(up, 0.0, mv) / ms)
    looking_down = jnp.exp(-a) / k
    return jnp.asarray(albedo) * c * jnp.where(up, looking_up, looking_down)


__all__ = ["Vec3", "frame_rotation", "incident_stokes", "path_weight", "refracted_sun_direction",
           "refraction_basis", "scattering_geometry"]
