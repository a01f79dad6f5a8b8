"""``rayleigh_sky``: a uniform-radiance sky dome with Rayleigh polarization (Mitsuba emitter).

The clear sky's polarization follows single Rayleigh scattering of sunlight
in the air (Coulson 1988; Horváth & Varjú 2004, ch. 2): seen along a
direction v at angular distance γ from the sun, the light is polarized
perpendicular to the plane through the sun, v and the observer, with degree

    DoLP = δ · sin²γ / (1 + cos²γ),

δ < 1 the sky's maximum DoLP (multiple scattering and aerosols keep it near
0.6–0.8 on clear days). Cloud adds unpolarized light: a share ``overcast``
= f of the radiance is unpolarized, so the DoLP becomes (1 − f) times the
clear-sky value at the same total radiance (the overcast-sky limit of a
partly cloudy dome, with the cloud spread uniformly). The radiance is uniform over the dome (the sky's
radiance distribution is a second-order effect for the AoP and is not
modelled). Seen from below, this light is refracted by the ``dielectric``
water surface, which adds its Fresnel polarization: the underwater Snell's
window shows the refracted sky pattern.

With ``clouds`` on, patches of unpolarized cloud cover part of the dome
(:mod:`render.clouds`): inside a patch the light is unpolarized and its
radiance is the clear sky's times the cloud brightness; the clear pattern
shows between patches.

Used as an environment emitter reached only by BSDF sampling (give it
``sampling_weight`` 0, as the scene does); it has no direct-sampling
strategy.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Default
     - Meaning
   * - radiance
     - float
     - 1
     - sky radiance L [W m⁻² sr⁻¹]; traversable
   * - sun_x, sun_y, sun_z
     - float
     - 0, 0, 1
     - unit vector toward the sun, in air (world); traversable as ``sun``
   * - dolp_max
     - float
     - 0.75
     - δ, DoLP at 90° from the sun [unitless]; traversable
   * - overcast
     - float
     - 0
     - f, unpolarized share of the radiance [0, 1]; traversable
   * - clouds
     - bool
     - false
     - patchy cloud (:mod:`render.clouds`); traversable ``cloud_omega``,
       ``cloud_phase``, ``cloud_kappa``, ``cloud_threshold``,
       ``cloud_brightness`` set the pattern
   * - spectrum
     - string
     - none
     - relative spectral radiance on 400..800 nm, comma-separated values
       (spectral variants), times ``radiance``; traversable

Example::

    {"type": "rayleigh_sky", "radiance": 0.03, "sun_x": 0.35, "sun_y": 0.61,
     "sun_z": 0.71, "dolp_max": 0.75, "sampling_weight": 0.0}

References
----------
Coulson, K. L. (1988). *Polarization and Intensity of Light in the
Atmosphere*. A. Deepak. Horváth, G. & Varjú, D. (2004). *Polarized Light in
Animal Vision*, Springer, ch. 2 and 14.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from render.plugins._plugin_base import eval_grid, grid_spectrum, opaque_parameters, scale_by_spectrum, unsampled_emitter


def sky_stokes_basis(view: mi.Vector3f, to_sun: mi.Vector3f, radiance, dolp_max, overcast=0.0):
    """(S0, S1, S2) of the sky seen along ``view`` (upward), in Mitsuba's basis of k = −view."""
    k = -view
    cos_g = dr.clip(dr.dot(view, to_sun), -1.0, 1.0)
    c2 = cos_g * cos_g
    p = (1.0 - overcast) * dolp_max * (1.0 - c2) / (1.0 + c2)
    e = dr.cross(view, to_sun)                 # ⊥ the sun–observer–view plane, ⊥ k
    norm = dr.norm(e)
    b = mi.mueller.stokes_basis(k)
    e = dr.select(norm > 1e-7, e / dr.maximum(norm, 1e-30), b)
    psi = dr.atan2(dr.dot(e, dr.cross(k, b)), dr.dot(e, b))
    s2p, c2p = dr.sincos(2.0 * psi)
    return radiance, radiance * p * c2p, radiance * p * s2p


def cloud_opacity(view: mi.Vector3f, omega, phase, kappa, threshold, n_waves: int):
    """o(v) of :class:`render.clouds.CloudField` (its drjit twin): the cloud opacity along ``view``."""
    from render.clouds import EDGE_WIDTH

    total = mi.Float(0.0)
    for k in range(n_waves):
        w = mi.Vector3f(*(dr.gather(mi.Float, omega, mi.UInt32(3 * k + j)) for j in range(3)))
        total += dr.cos(kappa * dr.dot(w, view) + dr.gather(mi.Float, phase, mi.UInt32(k)))
    f = dr.sqrt(2.0 / n_waves) * total
    return dr.clip((f - threshold) / EDGE_WIDTH + 0.5, 0.0, 1.0)


@unsampled_emitter
@opaque_parameters("radiance", "sun", "dolp_max", "overcast")
class RayleighSkyEmitter(mi.Emitter):
    """Uniform radiance, Rayleigh-polarized sky dome (see the module docstring)."""

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        self.radiance = dr.opaque(mi.Float, float(props.get("radiance", 1.0)))
        self.sun = dr.opaque(mi.Vector3f, [float(props.get("sun_x", 0.0)), float(props.get("sun_y", 0.0)),
                                           float(props.get("sun_z", 1.0))])
        delta = float(props.get("dolp_max", 0.75))
        if not 0.0 <= delta <= 1.0:
            raise ValueError(f"rayleigh_sky dolp_max must be in [0, 1] (got {delta})")
        self.dolp_max = dr.opaque(mi.Float, delta)
        f = float(props.get("overcast", 0.0))
        if not 0.0 <= f <= 1.0:
            raise ValueError(f"rayleigh_sky overcast must be in [0, 1] (got {f})")
        self.overcast = dr.opaque(mi.Float, f)
        self.spectrum = grid_spectrum(props, "spectrum")
        self.extra_parameters = []
        self.clouds = bool(props.get("clouds", False))
        if self.clouds:
            from render.clouds import N_WAVES

            self.n_waves = N_WAVES
            self.cloud_omega = mi.Float([0.0, 0.0, 1.0] * N_WAVES)
            self.cloud_phase = mi.Float([0.0] * N_WAVES)
            self.cloud_kappa = dr.opaque(mi.Float, 1.0)
            self.cloud_threshold = dr.opaque(mi.Float, 1.0e3)   # nowhere cloud
            self.cloud_brightness = dr.opaque(mi.Float, 1.0)
            self.extra_parameters = ["cloud_omega", "cloud_phase", "cloud_kappa", "cloud_threshold",
                                     "cloud_brightness"]
        if self.spectrum is not None:
            self.extra_parameters.append("spectrum")
        self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.SpatiallyVarying

    def eval(self, si, active=True):
        view = -si.wi                              # toward the sky; light propagates along si.wi
        s0, s1, s2 = sky_stokes_basis(view, self.sun, self.radiance, self.dolp_max, self.overcast)
        if self.clouds:                            # cloud: unpolarized, `brightness` × the clear radiance
            o = cloud_opacity(view, self.cloud_omega, self.cloud_phase, self.cloud_kappa, self.cloud_threshold,
                              self.n_waves)
            s0 = s0 * ((1.0 - o) + o * self.cloud_brightness)
            s1, s2 = s1 * (1.0 - o), s2 * (1.0 - o)
        up = view.z > 0.0
        M = mi.Matrix4f(s0, 0, 0, 0,
                        s1, 0, 0, 0,
                        s2, 0, 0, 0,
                        0, 0, 0, 0)               # first column: the Stokes vector
        value = scale_by_spectrum(mi.Spectrum(M), self.spectrum, si.wavelengths)
        return dr.select(mi.Bool(active) & up, value, mi.Spectrum(0.0))

    def sample_direction(self, it, sample, active=True):
        return dr.zeros(mi.DirectionSample3f), mi.Spectrum(0.0)


mi.register_emitter("rayleigh_sky", lambda props: RayleighSkyEmitter(props))
