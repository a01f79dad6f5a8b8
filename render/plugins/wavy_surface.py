"""``wavy_dielectric``: a wind-roughened water surface as random facets (Mitsuba BSDF, polarized).

Mitsuba's ``roughdielectric`` carries no polarization, so the wavy surface
is built from the smooth ``dielectric``'s polarized interaction applied on a
random facet: every ray that meets the surface sees a facet whose slopes
(z_x, z_y) are Gaussian with total mean square slope σ² (isotropic
Cox–Munk: each slope has variance σ²/2), and is reflected or refracted on
it exactly as the smooth dielectric would — Fresnel Mueller matrices of the
facet's incidence angle, rotated between the facet's plane of incidence
and Mitsuba's implicit Stokes bases, and the radiance scaling η² on
transmission. With σ² = 0 it is the smooth ``dielectric`` sample for sample.

Approximations (O(σ²) for the small slopes of wind waves): facets are drawn
by their slope density, not weighted by their projected area; no
shadowing, masking or multiple bounces between facets. The lobe is
declared delta (only BSDF sampling reaches the sky in this scene), so no
``eval``/``pdf`` is needed.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Default
     - Meaning
   * - int_ior, ext_ior
     - float
     - 1.333, 1.0
     - refractive indices inside (water) and outside (air)
   * - mean_square_slope
     - float
     - 0
     - σ², total mean square slope [unitless]; traversable

References
----------
Cox, C. & Munk, W. (1954). Measurement of the roughness of the sea surface
from photographs of the sun's glitter. *J. Opt. Soc. Am.* 44(11), 838–850.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi


class WavyDielectric(mi.BSDF):
    """Smooth-dielectric interaction on a random Cox–Munk facet (module docstring)."""

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        self.eta = float(props.get("int_ior", 1.333)) / float(props.get("ext_ior", 1.0))
        mss = float(props.get("mean_square_slope", 0.0))
        if not mss >= 0.0:
            raise ValueError(f"wavy_dielectric mean_square_slope must be >= 0 (got {mss})")
        self.mean_square_slope = dr.opaque(mi.Float, mss)
        refl = mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        trans = mi.BSDFFlags.DeltaTransmission | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        self.m_components = [refl, trans]
        self.m_flags = refl | trans

    def sample(self, ctx, si, sample1, sample2, active=True):
        # Facet normal: slopes with density exp(−|z|²/σ²)/(πσ²); |z|² is exponential, mean σ².
        r = dr.sqrt(-self.mean_square_slope * dr.log(dr.maximum(1.0 - sample2.x, 1e-12)))
        s, c = dr.sincos(2.0 * dr.pi * sample2.y)
        m = dr.normalize(mi.Vector3f(-r * c, -r * s, 1.0))
        cos_theta_i = dr.dot(si.wi, m)
        r_i, cos_theta_t, eta_it, eta_ti = mi.fresnel(cos_theta_i, mi.Float(self.eta))
        t_i = 1.0 - r_i
        selected_r = (sample1 <= r_i) & active
        wo = dr.select(selected_r, mi.reflect(si.wi, mi.Normal3f(m)),
                       mi.refract(si.wi, mi.Normal3f(m), cos_theta_t, eta_ti))
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = wo
        bs.pdf = dr.select(selected_r, r_i, t_i)
        bs.eta = dr.select(selected_r, 1.0, eta_it)
        bs.sampled_component = dr.select(selected_r, mi.UInt32(0), mi.UInt32(1))
        bs.sampled_type = dr.select(selected_r, mi.UInt32(+mi.BSDFFlags.DeltaReflection),
                                    mi.UInt32(+mi.BSDFFlags.DeltaTransmission))
        # A facet may send the ray to the wrong side of the mean surface: drop it.
        same_side = mi.Frame3f.cos_theta(wo) * mi.Frame3f.cos_theta(si.wi) > 0.0
        valid = active & dr.select(selected_r, same_side, ~same_side) & (bs.pdf > 0.0)

        radiance = ctx.mode == mi.TransportMode.Radiance
        wo_hat = wo if radiance else si.wi         # light arrives along −wo_hat, leaves along wi_hat
        wi_hat = si.wi if radiance else wo
        cos_o_hat = dr.dot(wo_hat, m)
        R = mi.mueller.specular_reflection(mi.Float(cos_o_hat), mi.Float(self.eta))
        T = mi.mueller.specular_transmission(mi.Float(cos_o_hat), mi.Float(self.eta))
        weight = dr.select(selected_r, R, T) / dr.maximum(bs.pdf, 1e-12)
        s_in, s_out = dr.cross(m, -wo_hat), dr.cross(m, wi_hat)   # ⊥ the facet's plane of incidence
        collinear = dr.all(s_in == mi.Vector3f(0.0))
        s_in = dr.select(collinear, mi.Vector3f(1, 0, 0), dr.normalize(s_in))
        s_out = dr.select(collinear, mi.Vector3f(1, 0, 0), dr.normalize(s_out))
        weight = mi.mueller.rotate_mueller_basis(weight, -wo_hat, s_in, mi.mueller.stokes_basis(-wo_hat),
                                                 wi_hat, s_out, mi.mueller.stokes_basis(wi_hat))
        factor = eta_ti if radiance else mi.Float(1.0)
        weight = weight * dr.select(selected_r, 1.0, factor * factor)
        return bs, dr.select(valid, weight, mi.Spectrum(0.0))

    def eval(self, ctx, si, wo, active=True):
        return mi.Spectrum(0.0)

    def pdf(self, ctx, si, wo, active=True):
        return mi.Float(0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return mi.Spectrum(0.0), mi.Float(0.0)

    def traverse(self, callback):
        callback.put("mean_square_slope", self.mean_square_slope, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        dr.make_opaque(self.mean_square_slope)

    def to_string(self):
        return f"WavyDielectric[eta={self.eta}]"


mi.register_bsdf("wavy_dielectric", lambda props: WavyDielectric(props))
