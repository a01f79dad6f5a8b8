"""The forward model of the robust sequence fit: the pure-water sun term plus the light a water and sky add.

The model adds to the pure-water sun term of :mod:`inversion.frame_fit`
the light that a real water and sky add to it, each a physics term:

* particles in the sun term: the single-scattering Mueller matrix is the
  mix (1 − f)·molecules + f·particles (:func:`physics.single_scattering.single_scattering_stokes`
  with ``particle_fraction`` f and the particles' maximum DoLP p_max; the
  particles' asymmetry is held at Petzold's g = 0.924);
* scattered skylight: the Rayleigh-polarized sky of maximum DoLP δ, refracted
  and scattered once (:mod:`physics.skylight`), weighted by the sky ratio
  r = πL/E_sun (its unpolarized part stands for an overcast sky and for the
  diffuse, multiply scattered light: both send an azimuthally symmetric
  pattern);
* sunlight scattered more than once (:mod:`physics.sun_halo`): the refracted
  sun spread into a halo by k forward scatterings (HG(gᵏ) about the beam)
  and scattered once more toward the camera, the orders weighted as the
  Poisson series τᵏ/k! of the path's scattering optical depth τ;
* the sky seen directly through Snell's window (:mod:`physics.direct_skylight`),
  the same sky refracted straight to the camera, weighted by w: in clear,
  shallow water it outshines everything scattered inside the window. It is
  evaluated per pixel (its edge at the critical angle is too sharp for the
  scattered sky's table);
* diffuse light (:mod:`physics.diffuse_polarization`): light scattered many
  times, symmetric about the vertical, polarized along or across each
  view's vertical plane with a free profile in the zenith angle,
  Q(θ) = Σₖ aₖ Λₖ(θ): it takes up what the once-scattered sky leaves of an
  overcast sky's multiply scattered light, and the diffuse part of
  multiply scattered sunlight.

Modelled Stokes (S1, S2) per pixel::

    S = S_sun(e, h; f, p_max) + r·[(1 − f)(K₀ᵐ + δ K_δᵐ) + f (K₀ᵖ + δ K_δᵖ)](e, h)
        + Σₖ τᵏ/k!·[(1 − f) Hₖᵐ + f Hₖᵖ](e, h) + w·D(e, h; δ) + Σₖ aₖ Λₖ

Every term is affine in each nuisance but τ, whose powers weight table
components, so at a fixed sun the model is a fixed mix of images:
S = Σⱼ cⱼ(θ)·Bⱼ(e, h) (:meth:`RobustModel.basis`, :meth:`RobustModel.coefficients`),
which is what a step over θ alone evaluates.

Priors (the physically plausible range of each nuisance, as bounds through
a logistic map and a weak pull toward a centre):

* f ∈ [0, 1], centre 0.9 — natural waters scatter mostly by particles
  (b_w ≈ 0.002 m⁻¹ against b ≈ 0.05–10 m⁻¹; Morel 1974, Mobley 1994 §3.8);
* p_max ∈ [0.1, 0.9], centre 0.5 — the maximum particle DoLP (Voss & Fry 1984);
* r ∈ [0, 2], centre 0.15 — clear skies give πL/E ≈ 0.1–0.2, overcast
  much more (Iqbal 1983); also absorbs multiply scattered light;
* δ ∈ [0, 1], centre 0.6 — clear-sky maximum DoLP 0.6–0.8 (Coulson 1988);
* w ∈ [0, 5], centre 0.5 — the direct sky against the sun term (which is
  per unit scattering coefficient and path): w ≈ r·exp(−c·d)/(b·ℓ), ℓ the
  scattering path ≈ (1 − exp(−c·d))/c; ≈ 0.55 for a clear lake 1 m deep
  (c = 0.4, b = 0.22 m⁻¹, r = 0.15), ≈ 0.002 for coastal water 2 m deep
  (c = 2.4, b = 2.0 m⁻¹). It is not tied to r: the fit drives r toward 0
  in waters whose scattered sky it cannot place, and a direct sky tied to
  r would vanish with it;
* τ ∈ [0, 5], centre 0.3 — the scattering optical depth b·ℓ of the path
  (ℓ as above): ≈ 0.2 in a clear lake 1 m deep, ≈ 0.8 in coastal water
  1 m deep, a few in turbid water (what sun-only Mitsuba renders are fitted
  with, tests/test_sun_halo.py);
* aₖ ∈ [−0.05, 0], centre −0.001 — the diffuse light's signed Q at the
  profile's nodes [per unit solar irradiance, like the sun term]: ≤ 0, a
  horizontal E-vector, as measured under water (Waterman 1954; Timofeeva
  1962); up to ~10× the polarized part of a particle-dominated sun term.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from
   Time-Lapse Polarization Imagery".
.. [2] K. J. Voss, E. S. Fry, Applied Optics 23(23), 4427 (1984).
.. [3] K. L. Coulson, *Polarization and Intensity of Light in the Atmosphere* (1988).
.. [4] M. Iqbal, *An Introduction to Solar Radiation*, Academic Press (1983).
.. [5] T. H. Waterman, "Polarization patterns in submarine illumination", Science 120, 927 (1954).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from inversion.compiled import cached_array
from inversion.frame_kernel import _unit_aop
from physics.diffuse_polarization import (DIFFUSE_COMPONENTS, diffuse_polarization_stokes,
                                          diffuse_polarization_stokes_at)
from physics.direct_skylight import direct_skylight_stokes, direct_skylight_stokes_at
from physics.single_scattering import single_scattering_stokes, single_scattering_stokes_at
from physics.skylight import TABLE_PARTICLE_G, WATER_RHO, skylight_table, table_stokes, table_stokes_at
from physics.snell import N_WATER
from physics.sun_halo import HALO_ORDERS, halo_stokes, halo_table
from physics.surface_tilt import in_tilted_frame

#: |aₖ| of the diffuse profile at most [per unit solar irradiance]: ~10x the polarized part of a
#: particle-dominated sun term (median 0.001-0.004 over the image at suns of 10-60°). aₖ ≤ 0: the
#: diffuse light's E-vector is horizontal (Q < 0 in the view's (e_θ, ·) basis; Waterman 1954).
DIFFUSE_BOUND = 0.05
DIFFUSE_PRIOR_CENTRE = -0.001
#: Nuisance names, their bounds and prior centres (module docstring), and the prior's width in the
#: unbounded (logit) coordinate: 2.0 is weak (a ±2 logit swing spans most of the range). The diffuse
#: profile's weights a₁ … a_K (:mod:`physics.diffuse_polarization`) come last.
DIFFUSE = tuple(f"diffuse_{k + 1}" for k in range(DIFFUSE_COMPONENTS))
NUISANCES = ("particle_fraction", "particle_p_max", "sky_ratio", "sky_dolp_max", "direct_sky", "sun_halo") + DIFFUSE
BOUNDS = {"particle_fraction": (0.0, 1.0), "particle_p_max": (0.1, 0.9), "sky_ratio": (0.0, 2.0),
          "sky_dolp_max": (0.0, 1.0), "direct_sky": (0.0, 5.0), "sun_halo": (0.0, 5.0)} | {
          k: (-DIFFUSE_BOUND, 0.0) for k in DIFFUSE}
PRIOR_CENTRE = {"particle_fraction": 0.9, "particle_p_max": 0.5, "sky_ratio": 0.15, "sky_dolp_max": 0.6,
                "direct_sky": 0.5, "sun_halo": 0.3} | {k: DIFFUSE_PRIOR_CENTRE for k in DIFFUSE}
PRIOR_LOGIT_SIGMA = 2.0
#: The two particle p_max at which :meth:`RobustModel.basis` evaluates the sun term (any two would do).
_P_LO, _P_HI = 0.25, 0.75


@jax.jit     # one program: the sequence fit calls it from host code each round
def _bounded(t):
    lo = jnp.array([BOUNDS[k][0] for k in NUISANCES])
    hi = jnp.array([BOUNDS[k][1] for k in NUISANCES])
    return lo + (hi - lo) * jax.nn.sigmoid(t)


def _split(t):
    """The six scalar nuisances and the diffuse weights [K] of logits ``t``, in their physical units."""
    v = _bounded(t)
    n = len(NUISANCES) - DIFFUSE_COMPONENTS
    return tuple(v[i] for i in range(n)), v[n:]


def _unbounded(values) -> np.ndarray:
    out = []
    for k, v in zip(NUISANCES, values):
        lo, hi = BOUNDS[k]
        x = min(max((float(v) - lo) / (hi - lo), 1e-4), 1 - 1e-4)
        out.append(math.log(x / (1.0 - x)))
    return np.array(out)


@dataclasses.dataclass(frozen=True)
class RobustModel:
    """Sun (molecules + particles), its halo and scattered skylight (tabulated), direct skylight (per pixel).

    ``margs = (t, sky)``: the nuisances' logits and :func:`sky_table` (or :func:`combined_sky`).
    """

    n_water: float = N_WATER
    #: The surface's tilt components (t_x, t_y) [°] in the camera frame (:mod:`physics.surface_tilt`),
    #: known, not fitted; (0, 0) is a surface ⟂ the optical axis.
    surface_tilt: tuple = (0.0, 0.0)

    def stokes(self, e, h, camera, margs):
        """Modelled (S0, S1, S2) [H, W, 3] at one sun (elevation [°], heading [°]) in the camera frame."""
        t, sky = margs
        (f, p_max, _, delta, w, _), a = _split(t)
        water = dict(n_water=self.n_water, particle_fraction=f, particle_g=TABLE_PARTICLE_G,
                     particle_p_max=p_max, depolarization=WATER_RHO)
        if not any(self.surface_tilt):
            sun = single_scattering_stokes(e, h, camera, **water)[..., :3]
            direct = direct_skylight_stokes(e, h, camera, dolp_max=delta, n_water=self.n_water)
            diffuse = jnp.tensordot(a, diffuse_polarization_stokes(camera, self.n_water), axes=1)
            return sun + _sky_term(table_stokes(sky, e, h, camera), t) + w * direct + diffuse
        # The level model in the surface's frame, rotated back into the camera's image.
        def level(e_s, h_s, zen, phi):
            direct = direct_skylight_stokes_at(e_s, h_s, zen, phi, dolp_max=delta, n_water=self.n_water)
            diffuse = jnp.tensordot(a, diffuse_polarization_stokes_at(zen, phi, self.n_water), axes=1)
            return (single_scattering_stokes_at(e_s, h_s, zen, phi, **water)[..., :3]
                    + _sky_term(table_stokes_at(sky, e_s, h_s, zen, phi), t) + w * direct + diffuse)

        return in_tilted_frame(level, e, h, camera, self.surface_tilt)

    def unit(self, e, h, camera, margs):
        if jnp.ndim(e) > 0:
            return jax.vmap(lambda a, b: self.unit(a, b, camera, margs))(e, h)
        return _unit_aop(self.stokes(e, h, camera, margs))

    def basis(self, e, h, camera, sky):
        """Images B [J, H, W, 3] with :meth:`stokes` = Σⱼ cⱼ(θ)·Bⱼ (:meth:`coefficients`) at one sun.

        The sun term at f = 0 and at f = 1 for two p_max (it is affine in f and
        in f·p_max), the direct sky at δ = 0 and 1 (affine in δ), the
        :func:`sky_table` components (``sky`` must be the full table), then
        the diffuse profile's hats.
        """
        def parts(sun, direct, table, diffuse):
            mol, pa, pb = sun(0.0, _P_LO), sun(1.0, _P_LO), sun(1.0, _P_HI)
            d0, d1 = direct(0.0), direct(1.0)
            return jnp.concatenate([jnp.stack([mol, pa, pb - pa, d0, d1 - d0]), jnp.moveaxis(table, -2, 0), diffuse])

        def water(f, p):
            return dict(n_water=self.n_water, particle_fraction=f, particle_g=TABLE_PARTICLE_G,
                        particle_p_max=p, depolarization=WATER_RHO)

        if not any(self.surface_tilt):
            return parts(lambda f, p: single_scattering_stokes(e, h, camera, **water(f, p))[..., :3],
                         lambda d: direct_skylight_stokes(e, h, camera, dolp_max=d, n_water=self.n_water),
                         table_stokes(sky, e, h, camera), diffuse_polarization_stokes(camera, self.n_water))

        def image(j):
            def level(e_s, h_s, zen, phi):
                return parts(lambda f, p: single_scattering_stokes_at(e_s, h_s, zen, phi, **water(f, p))[..., :3],
                             lambda d: direct_skylight_stokes_at(e_s, h_s, zen, phi, dolp_max=d, n_water=self.n_water),
                             table_stokes_at(sky, e_s, h_s, zen, phi),
                             diffuse_polarization_stokes_at(zen, phi, self.n_water))[j]
            return in_tilted_frame(level, e, h, camera, self.surface_tilt)

        # vmap over the image index: the parts do not depend on it, so they are traced and computed once.
        return jax.vmap(image)(jnp.arange(BASIS_IMAGES))

    @staticmethod
    def coefficients(t):
        """The weights c(θ) [J] of :meth:`basis` at logits ``t``."""
        (f, p_max, _, delta, w, _), a = _split(t)
        s = (p_max - _P_LO) / (_P_HI - _P_LO)
        # The tables' weights: _sky_term is linear in its components, so it maps the identity onto them.
        eye = jnp.broadcast_to(jnp.eye(TABLE_COMPONENTS, dtype=f.dtype)[:, :, None], (TABLE_COMPONENTS,) * 2 + (3,))
        return jnp.concatenate([jnp.stack([1.0 - f, f, f * s, w, w * delta]), _sky_term(eye, t)[:, 0], a])


#: Components of :func:`sky_table`: the scattered sky's 4, then the halo's (molecules, particles) per order.
TABLE_COMPONENTS = 4 + 2 * HALO_ORDERS
#: Images of :meth:`RobustModel.basis`: the sun's 3, the direct sky's 2, the table's, the diffuse hats.
BASIS_IMAGES = 5 + TABLE_COMPONENTS + DIFFUSE_COMPONENTS


def _sky_term(k, t):
    """The tabulated components [..., K, 3] weighted by θ (K = 1: already combined, :func:`combined_sky`)."""
    if k.shape[-2] == 1:
        return k[..., 0, :]
    if k.shape[-2] != TABLE_COMPONENTS:   # JAX clamps out-of-range indices: another table would pass silently
        raise ValueError(f"the sky table needs {TABLE_COMPONENTS} components (sky_table), got {k.shape[-2]}")
    (f, _, r, delta, _, tau), _ = _split(t)
    sky = r * ((1.0 - f) * (k[..., 0, :] + delta * k[..., 1, :]) + f * (k[..., 2, :] + delta * k[..., 3, :]))
    return sky + halo_stokes(k[..., 4:, :], tau, f)


@jax.jit     # called from host code once per round: one program, not some thirty eager operations
def combined_sky(t, sky):
    """The sky table's components summed with the weights of θ: [E, T, A, 1, 3] (a 6x cheaper lookup)."""
    return _sky_term(sky, jnp.asarray(t))[..., None, :]


@functools.lru_cache(maxsize=4)
def _sky_values(n_water: float, x64: bool) -> np.ndarray:
    """:func:`sky_table` [E, T, A, K, 3], kept between processes (its quadratures take a minute)."""
    return cached_array("sky_and_halo_table", (n_water, x64, HALO_ORDERS), lambda: sky_table(n_water))


def sky_table(n_water: float = N_WATER) -> np.ndarray:
    """The model's tabulated components [E, T, A, K, 3]: the scattered sky, (δ = 0, ∂/∂δ) × (molecules,
    particles), then the sun's halo, (molecules, particles) for each order k = 1 … ``HALO_ORDERS``."""
    return np.concatenate([skylight_table(n_water).values, halo_table(n_water).values], axis=-2)


__all__ = ["BOUNDS", "NUISANCES", "PRIOR_CENTRE", "PRIOR_LOGIT_SIGMA", "TABLE_COMPONENTS", "RobustModel",
           "combined_sky", "sky_table"]
