"""The polarization of diffuse light under water: symmetric about the vertical, a free radial profile.

Light scattered many times in the water — of an overcast (or any nearly
uniform) sky above all, and the diffuse part of multiply scattered
sunlight — loses the memory of where it entered: below a level surface its
radiance approaches a field symmetric about the vertical, and so does its
polarization. By that symmetry the E-vector seen along a view is either in
the view's vertical plane or perpendicular to it (horizontal): in the
view's (e_θ, ·) basis the Stokes vector has U = 0 and a signed Q that is a
function of the in-water zenith angle θ alone. Measured underwater light
fields show the horizontal E-vector at horizontal views, with degrees of
polarization of up to about 30 % (Waterman 1954; Ivanoff & Waterman 1958;
Timofeeva 1962). The profile Q(θ) depends on the water, the depth and the
sky, so it is left free:

    Q(θ) = Σₖ aₖ Λₖ(θ),   U = 0,

Λₖ the piecewise-linear hats on the nodes θc + (0, 15, 30, 45)° (θc the
critical angle; zero below θc − 15°, flat past the last node), aₖ [same
units as the other terms: per unit solar irradiance] fitted; aₖ < 0 is the
measured horizontal E-vector. The term carries no information on the sun (it is the
same at every sun), which is why adding it costs the elevation little: it
takes up the symmetric part of the mismatch that the single-scattering
terms leave, most of all outside Snell's window, where the once-scattered
sky is fainter than what the water scatters many times over. Its intensity
(S0) is left at 0: the fit uses the angle of polarization only.

References
----------
.. [1] T. H. Waterman, "Polarization patterns in submarine illumination",
   Science 120, 927 (1954).
.. [2] A. Ivanoff, T. H. Waterman, "Factors, mainly depth and wavelength,
   affecting the degree of underwater light polarization", J. Mar. Res. 16,
   283 (1958).
.. [3] V. A. Timofeeva, "Spatial distribution of the degree of polarization
   of natural light in the sea", Izv. Acad. Sci. USSR Geophys. Ser. 6 (1962).
.. [4] G. Horváth, D. Varjú, *Polarized Light in Animal Vision*, Springer
   (2004), ch. 14.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.snell import N_WATER
from physics.stokes import rotate_linear_components

#: The profile's nodes relative to the critical angle θc [°]; the hat below the first falls to 0 at θc − 15°.
DIFFUSE_NODE_OFFSETS_DEG = (0.0, 15.0, 30.0, 45.0)
DIFFUSE_COMPONENTS = len(DIFFUSE_NODE_OFFSETS_DEG)


def diffuse_profile_nodes_deg(n_water: float = N_WATER) -> tuple:
    """The profile's nodes θc + offset [°] (θc = asin(1/n), 48.6° for n = 1.333)."""
    theta_c = math.degrees(math.asin(1.0 / float(n_water)))
    return tuple(theta_c + o for o in DIFFUSE_NODE_OFFSETS_DEG)


def diffuse_profile_hats(zenith_deg, n_water: float = N_WATER):
    """The hats Λₖ(θ) [K, ...] at in-water zenith angles θ [°] (a partition of 1 past the first node).

    Parameters
    ----------
    zenith_deg : array [...]
        View zenith angle in water θ [°].
    n_water : float
        Refractive index [unitless] (sets the nodes).

    Returns
    -------
    Array [K, ...]
        Λₖ(θ) [unitless]: piecewise linear, Λ₀ rising from 0 at θc − 15° to
        1 at θc, the last flat at 1 past its node.
    """
    nodes = diffuse_profile_nodes_deg(n_water)
    z = jnp.asarray(zenith_deg)
    step = DIFFUSE_NODE_OFFSETS_DEG[1] - DIFFUSE_NODE_OFFSETS_DEG[0]
    knots = (nodes[0] - step,) + nodes + (math.inf,)
    out = []
    for k in range(DIFFUSE_COMPONENTS):
        lo, mid, hi = knots[k], knots[k + 1], knots[k + 2]
        rise = jnp.clip((z - lo) / (mid - lo), 0.0, 1.0)
        fall = 1.0 if math.isinf(hi) else jnp.clip((hi - z) / (hi - mid), 0.0, 1.0)
        out.append(jnp.minimum(rise, fall))
    return jnp.stack(out)


def diffuse_polarization_stokes_at(zenith_deg, phi_deg, n_water: float = N_WATER):
    """The profile's components along views at (θ, image polar angle φ), in the image frame.

    Parameters
    ----------
    zenith_deg, phi_deg : array [...]
        View zenith angle in water θ [°] and image polar angle φ [°].
    n_water : float
        Refractive index [unitless].

    Returns
    -------
    Array [K, ..., 3]
        (S0, S1, S2) of Q = Λₖ(θ), U = 0 in each view's (e_θ, ·) basis, rotated
        into the image frame (AoP = φ for Q > 0) [per unit weight aₖ]; S0 = 0.
    """
    phi = jnp.asarray(phi_deg)
    q = diffuse_profile_hats(zenith_deg, n_water)
    c2, s2 = jnp.cos(2 * jnp.radians(phi)), jnp.sin(2 * jnp.radians(phi))
    s1, s2_ = rotate_linear_components(q, jnp.zeros_like(q), c2, -s2)
    return jnp.stack([jnp.zeros_like(q), s1, s2_], -1)


def diffuse_polarization_stokes(camera: FisheyeCamera, n_water: float = N_WATER):
    """:func:`diffuse_polarization_stokes_at` for every pixel of a level camera: [K, H, W, 3], 0 outside the circle."""
    zen, phi, inside = pixel_polar(camera)
    return jnp.where(inside[..., None], diffuse_polarization_stokes_at(zen, phi, n_water), 0.0)


__all__ = ["DIFFUSE_COMPONENTS", "DIFFUSE_NODE_OFFSETS_DEG", "diffuse_polarization_stokes",
           "diffuse_polarization_stokes_at", "diffuse_profile_hats", "diffuse_profile_nodes_deg"]
