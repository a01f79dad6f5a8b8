"""Sunlight scattered more than once, as successive orders of forward scattering: the sun's halo.

A refracted sunbeam in water is scattered mostly forward by particles. After
k scatterings by a Henyey–Greenstein phase function of asymmetry g the
beam's directions are distributed about the refracted sun as HG(gᵏ): HG's
Legendre coefficients are gˡ, and a convolution on the sphere multiplies
Legendre coefficients (the Funk–Hecke theorem), so HG(g₁) ⊛ HG(g₂) =
HG(g₁g₂) exactly. The light of order k + 1 that reaches the camera is that
halo scattered once more toward it, by the same Mueller matrix as the sun
term (molecules and particles, :func:`physics.scattering.water_mueller_elements`).
With τ the scattering optical depth of the path the orders weigh as the
Poisson series τᵏ/k! relative to the once-scattered sun:

    S_ms(v) = Σ_{k=1..K} τᵏ/k! · ∫ HG_{gᵏ}(ω·s) M(ω·v) S_in dΩ(ω),

s the refracted sun, S_in its transmitted intensity
(:func:`physics.single_scattering_steps.incident_stokes`, Fresnel
polarization included), per unit scattering coefficient and path like the
sun term, so the two add. Each halo ray carries the sun's Stokes vector in
the sun's s/p basis transported along the great circle from the sun (a
small-angle scattering turns the ray, not its polarization). Left out: the
polarization the forward scatterings themselves create (p ∝ sin²ψ, small
at the angles ψ that carry the halo's weight), the first scattering by
molecules (two orders of magnitude below the particles' in natural
waters), and the geometry of the path (oblique halo rays attenuate
faster, the surface bounds the layer): τ is fitted, not computed. In the
limit g → 1 the halo is the sun term itself (tests/test_sun_halo.py);
higher orders spread it toward isotropy, where its polarized part
vanishes, so what the fit sees of them is the spread of scattering planes
around the sun: the E-vectors of light scattered from directions around
it, summed.

The response is rotation invariant about the vertical like the scattered
sky's (:mod:`physics.skylight`), so it is tabulated on the same (elevation,
θ, Δφ) grid and evaluated with the same lookup.

References
----------
.. [1] L. G. Henyey, J. L. Greenstein, "Diffuse radiation in the Galaxy",
   Astrophysical Journal 93, 70–83 (1941).
.. [2] C. D. Mobley, *Light and Water*, Academic Press (1994), §3.8 (HG and
   Petzold's phase functions), §5.9 (successive orders of scattering).
.. [3] G. N. Plass, G. W. Kattawar, "Monte Carlo calculations of radiative
   transfer in the Earth's atmosphere–ocean system", Journal of Physical
   Oceanography 2, 139–145 (1972) (multiple scattering under water).
"""

from __future__ import annotations

import functools
import math

import jax.numpy as jnp
import numpy as np

from physics.single_scattering import _view_geometry
from physics.single_scattering_steps import _cross, incident_stokes, refracted_sun_direction, refraction_basis
from physics.skylight import (TABLE_PARTICLE_G, TABLE_PARTICLE_P_MAX, WATER_RHO, ResponseTable, scattered_from_sources,
                              tabulate)
from physics.snell import N_WATER

#: Scattering orders beyond the first that the halo table holds (k = 1 … HALO_ORDERS).
HALO_ORDERS = 6


def hg_quantile(xi, g):
    """Cosine μ of the angle from the beam at cumulative probability ξ of HG(g) [unitless].

    The inverse of the HG cumulative distribution in μ (Henyey & Greenstein
    1941), taken from μ = −1: ξ = 0 is backward, ξ = 1 forward.
    """
    xi = np.asarray(xi, dtype=np.float64)
    if abs(g) < 1e-6:
        return 2.0 * xi - 1.0
    frac = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi)
    return np.clip((1.0 + g * g - frac * frac) / (2.0 * g), -1.0, 1.0)


def halo_quadrature(g: float, n_angle: int = 20, n_azimuth: int = 30):
    """Nodes (μ, α) and probabilities of HG(g) about a beam: Gauss–Legendre in its quantile ξ.

    Quantile nodes put the sources where the halo's weight is (a few degrees
    around the beam for g = 0.924) without a singular weight; the
    probabilities sum to 1.

    Returns
    -------
    mu, alpha, weights : numpy.ndarray [Q]
        Cosine of the angle from the beam, azimuth about it [rad], probability.
    """
    x, w = np.polynomial.legendre.leggauss(int(n_angle))
    mu = hg_quantile(0.5 * (x + 1.0), float(g))
    alpha = (np.arange(int(n_azimuth)) + 0.5) * (2.0 * np.pi / int(n_azimuth))
    mu, alpha = np.meshgrid(mu, alpha, indexing="ij")
    weights = np.broadcast_to((0.5 * w)[:, None] / int(n_azimuth), mu.shape)
    return mu.reshape(-1), alpha.reshape(-1), weights.reshape(-1)


def halo_sources(sun_elevation_deg, order: int, *, g: float = TABLE_PARTICLE_G, n_water: float = N_WATER,
                 quadrature=None):
    """The halo of the refracted sun after ``order`` forward scatterings, as beams (sun at heading 0).

    Returns
    -------
    to_source, e_s, e_p : tuple of 3 Array [Q]
        Directions toward each source and its Stokes basis: the sun's s/p basis carried along the
        great circle from the sun.
    stokes_in : tuple of 3 Array [Q]
        (I, Q, U) per unit solar irradiance: the refracted sun's, Fresnel polarization included.
    weights : Array [Q]
        HG(gᵏ) probabilities.
    """
    mu, alpha, wt = quadrature if quadrature is not None else halo_quadrature(float(g) ** int(order))
    mu, alpha, wt = (jnp.asarray(a) for a in (mu, alpha, wt))
    s = refracted_sun_direction(sun_elevation_deg, 0.0, n_water)
    s = tuple(s[..., i] for i in range(3))
    a, _ = refraction_basis(0.0, s)                                        # the sun's e_s ⟂ s
    a = tuple(jnp.broadcast_to(c, s[0].shape) for c in a)
    b = _cross(s, a)
    sin_p = jnp.sqrt(jnp.clip(1.0 - mu * mu, 0.0, 1.0))
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    to_source = tuple(mu * s[i] + sin_p * (ca * a[i] + sa * b[i]) for i in range(3))
    # The sun's s axis carried along the great circle from s to ω (Rodrigues' rotation about
    # n = s × ω/|s × ω| by ψ): the small-angle scatterings transport the polarization with the ray.
    n = tuple(ca * b[i] - sa * a[i] for i in range(3))
    n_x_a = _cross(n, a)
    n_dot_a = sum(n[i] * a[i] for i in range(3))
    e_s = tuple(a[i] * mu + n_x_a[i] * sin_p + n[i] * n_dot_a * (1.0 - mu) for i in range(3))
    e_p = _cross(tuple(-c for c in to_source), e_s)
    i_in, q_in, u_in, _ = (incident_stokes(sun_elevation_deg, n_water)[..., i] for i in range(4))
    zero = jnp.zeros_like(mu)
    return to_source, e_s, e_p, (i_in + zero, q_in + zero, u_in + zero), wt


def scattered_halo_local(sun_elevation_deg, zenith_deg, dphi_deg, *, order: int = 1,
                         particle_fraction=0.0, g: float = TABLE_PARTICLE_G, p_max=TABLE_PARTICLE_P_MAX, rho=WATER_RHO,
                         n_water: float = N_WATER, quadrature=None):
    """The order-k halo scattered once toward views at (θ, Δφ) (sun at heading 0), per unit τᵏ/k!.

    Parameters
    ----------
    sun_elevation_deg : float
        Solar elevation in air [°].
    zenith_deg, dphi_deg : array
        View zenith angle θ in water [°] and image polar angle φ − h [°].
    order : int
        k ≥ 1: forward scatterings before the last one.
    particle_fraction, g, p_max, rho : float
        The last scattering's Mueller matrix (:func:`physics.scattering.water_mueller_elements`);
        the halo's spread uses the particles' g.

    Returns
    -------
    (I, Q, U) : tuple of Array [...]
        In the basis (e_θ, ·) of each view [sr⁻¹ per unit scattering
        coefficient and path, per unit solar irradiance].
    """
    if int(order) < 1:
        raise ValueError(f"order must be >= 1 (got {order})")
    to_source, e_s, e_p, s_in, wt = halo_sources(sun_elevation_deg, int(order), g=g, n_water=n_water,
                                                 quadrature=quadrature)
    geom = _view_geometry(jnp.asarray(zenith_deg)[..., None], jnp.asarray(dphi_deg)[..., None])
    return scattered_from_sources(to_source, e_s, e_p, s_in, wt, geom.view, geom.e_theta,
                                  particle_fraction, g, p_max, rho)


def halo_components(order: int) -> tuple:
    """Component names of one order in :func:`halo_table`: last scattering by molecules, by particles."""
    return (f"halo{int(order)}_mol", f"halo{int(order)}_par")


def halo_orders(components, particle_fraction) -> list:
    """Per order k, (1 − f)·Hₖᵐ + f·Hₖᵖ [..., 3] from :func:`halo_table` components [..., 2K, 3]."""
    f = particle_fraction
    return [(1.0 - f) * components[..., 2 * k, :] + f * components[..., 2 * k + 1, :]
            for k in range(components.shape[-2] // 2)]


def halo_stokes(components, tau, particle_fraction):
    """S_ms = Σₖ τᵏ/k!·[(1 − f) Hₖᵐ + f Hₖᵖ] [..., 3] (module docstring) from :func:`halo_table` components."""
    return sum(tau ** (k + 1) / math.factorial(k + 1) * h
               for k, h in enumerate(halo_orders(components, particle_fraction)))


@functools.lru_cache(maxsize=4)
def halo_table(n_water: float = N_WATER, orders: int = HALO_ORDERS, n_angle: int = 20,
               n_azimuth: int = 30) -> ResponseTable:
    """The halo per unit τᵏ/k! for k = 1 … ``orders``: components (molecules, particles) per order."""
    quads = [halo_quadrature(TABLE_PARTICLE_G ** k, n_angle, n_azimuth) for k in range(1, int(orders) + 1)]

    def fn(e, th, ph):
        out = []
        for k, q in enumerate(quads, start=1):
            for f in (0.0, 1.0):
                out.append(jnp.stack(scattered_halo_local(e, th, ph, order=k, particle_fraction=f,
                                                          n_water=n_water, quadrature=q)))
        return jnp.stack(out)

    names = tuple(c for k in range(1, int(orders) + 1) for c in halo_components(k))
    return tabulate(fn, names)


__all__ = ["HALO_ORDERS", "halo_components", "halo_orders", "halo_quadrature", "halo_sources", "halo_stokes",
           "halo_table", "hg_quantile", "scattered_halo_local"]
