"""``fresnel_sun``: the sun as seen from inside the water (Mitsuba emitter).

Why a plugin (docs/design.md, "Facts verified on this platform"): a ``dielectric``
surface under a ``directional`` (delta) sun renders black, because the path
camera → medium → specular refraction → delta light cannot be sampled. This
emitter is the already-refracted sun: a delta-direction light inside the
water whose next-event estimate carries

* the Fresnel transmission Mueller matrix of the surface at the sun's
  incidence angle (``physics.fresnel.transmission_mueller``, evaluated on the
  host: the sun is one direction), rotated from the refracted beam's s/p
  basis into Mitsuba's implicit Stokes basis of its propagation direction;
* the irradiance of the refracted beam per unit area normal to it,
  E·cos θi/cos θt (the beam narrows on refraction);
* the Beer–Lambert transmittance exp(−σ_t·L) along the slant path L from the
  shading point up to the surface plane (through the origin, normal
  ``normal``: horizontal, or tilted as a nuisance), *analytically*.

The last point is a variance reduction, and it is exact for the scenes of
this project (one homogeneous medium under one flat surface): volpath
estimates the transmittance of a shadow ray through a homogeneous medium by
tracking, a 0/1 estimate that survives with probability e^{−σ_t L}, so in
turbid water (σ_t L ≈ 10) almost every sun sample would be wasted. Here the
shadow ray is only ε = 10⁻⁴ m long (its own tracked transmittance stays
unbiased) and the rest of the path is attenuated in closed form. The
surface itself is a plain ``dielectric`` (Snell's window onto the sky, total
internal reflection beyond it); no shadow ray reaches it.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Default
     - Meaning
   * - direction
     - vector
     - (0, 0, −1)
     - propagation direction of the refracted sunlight (world, pointing down)
   * - irradiance
     - float
     - 1
     - irradiance normal to the refracted beam, before Fresnel [W m⁻²]
   * - t_avg, t_diff, t_cross
     - float
     - 1, 0, 1
     - ½(Ts+Tp), ½(Ts−Tp), √(Ts·Tp): the sun's Fresnel transmission
   * - sigma_t
     - float
     - 0
     - extinction of the water [m⁻¹] (must equal the medium's)
   * - normal
     - vector
     - (0, 0, 1)
     - upward normal of the surface plane through the origin (world)

All are traversable and opaque (new values need no recompilation). In
spectral variants two optional spectra (comma-separated values on
400..800 nm, traversable) apply per wavelength: ``spectrum`` (relative
irradiance, times ``irradiance``) and ``sigma_t_spectrum`` (the water's
extinction [m⁻¹], used instead of ``sigma_t``).

Example::

    {"type": "fresnel_sun", "direction": [0.0, -0.57, -0.82], "irradiance": 0.79,
     "t_avg": 0.966, "t_diff": -0.033, "t_cross": 0.966, "sigma_t": 0.4}

:func:`physics.refracted_sun` computes these values from the sun's
elevation and azimuth.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from render.plugins._plugin_base import eval_grid, grid_spectrum, opaque_parameters, scale_by_spectrum, unsampled_emitter

#: Length of the tracked part of each sun shadow ray [m].
SHADOW_EPSILON_M = 1.0e-4


@unsampled_emitter
@opaque_parameters("direction", "irradiance", "t_avg", "t_diff", "t_cross", "sigma_t", "normal")
class FresnelSunEmitter(mi.Emitter):
    """Refracted, Fresnel-polarized, analytically attenuated sunlight (see the module docstring)."""

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        d = props.get("direction", [0.0, 0.0, -1.0])
        d = np.asarray([float(d[0]), float(d[1]), float(d[2])])
        if not (np.linalg.norm(d) > 0 and d[2] < 0):
            raise ValueError(f"fresnel_sun direction must point down into the water (got {d.tolist()})")
        d = d / np.linalg.norm(d)
        self.direction = dr.opaque(mi.Vector3f, d.tolist())
        self.irradiance = dr.opaque(mi.Float, float(props.get("irradiance", 1.0)))
        self.t_avg = dr.opaque(mi.Float, float(props.get("t_avg", 1.0)))
        self.t_diff = dr.opaque(mi.Float, float(props.get("t_diff", 0.0)))
        self.t_cross = dr.opaque(mi.Float, float(props.get("t_cross", 1.0)))
        self.sigma_t = dr.opaque(mi.Float, float(props.get("sigma_t", 0.0)))
        nrm = props.get("normal", [0.0, 0.0, 1.0])
        self.normal = dr.opaque(mi.Vector3f, [float(nrm[0]), float(nrm[1]), float(nrm[2])])
        # spectral variants: relative irradiance and the extinction per wavelength (replacing sigma_t)
        self.spectrum = grid_spectrum(props, "spectrum")
        self.sigma_t_spectrum = grid_spectrum(props, "sigma_t_spectrum")
        self.extra_parameters = [n for n in ("spectrum", "sigma_t_spectrum") if getattr(self, n) is not None]
        self.m_flags = mi.EmitterFlags.DeltaDirection

    def fresnel_mueller_world(self) -> mi.Spectrum:
        """The Fresnel transmission matrix in Mitsuba's Stokes basis of the refracted beam."""
        a, b, c = self.t_avg, self.t_diff, self.t_cross
        M = mi.Matrix4f(a, b, 0, 0,
                        b, a, 0, 0,
                        0, 0, c, 0,
                        0, 0, 0, c)
        k = self.direction
        # s axis ⊥ plane of incidence; undefined at normal incidence, where Ts = Tp.
        s_axis = dr.cross(self.normal, k)
        norm = dr.norm(s_axis)
        basis = mi.mueller.stokes_basis(k)
        s_axis = dr.select(norm > 1e-7, s_axis / dr.maximum(norm, 1e-30), basis)
        return mi.Spectrum(mi.mueller.rotate_mueller_basis(M, k, s_axis, basis, k, s_axis, basis))

    def sample_direction(self, it, sample, active=True):
        to_sun = -self.direction
        depth = dr.maximum(-dr.dot(self.normal, it.p), 0.0)   # distance below the surface plane
        slant = depth / dr.dot(self.normal, to_sun)          # path length up to it
        eps = dr.minimum(SHADOW_EPSILON_M, 0.5 * slant)  # tracked by volpath itself
        ds = dr.zeros(mi.DirectionSample3f)
        ds.p = it.p + to_sun * eps
        ds.n = mi.Normal3f(self.direction)
        ds.d = to_sun
        ds.dist = eps
        ds.pdf = 1.0
        ds.delta = True
        ds.time = it.time
        ds.emitter = mi.EmitterPtr(self)
        if self.sigma_t_spectrum is None:
            attenuation = dr.exp(-self.sigma_t * (slant - eps))
            value = self.fresnel_mueller_world() * (self.irradiance * attenuation)
        else:
            attenuation = dr.exp(-eval_grid(self.sigma_t_spectrum, it.wavelengths) * (slant - eps))
            value = self.fresnel_mueller_world() * mi.Spectrum(attenuation * self.irradiance)
        value = scale_by_spectrum(value, self.spectrum, it.wavelengths)
        return ds, dr.select(mi.Bool(active) & (slant > 0.0), value, mi.Spectrum(0.0))

    def eval(self, si, active=True):
        return mi.Spectrum(0.0)


mi.register_emitter("fresnel_sun", lambda props: FresnelSunEmitter(props))
