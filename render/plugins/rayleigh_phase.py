"""``rayleigh_pol``: the polarized Rayleigh phase function (Mitsuba plugin).

Mitsuba's built-in ``rayleigh`` is not polarized (it warns and falls back to
scalar; docs/design.md). This one returns the full Rayleigh phase matrix of
:func:`physics.scattering.rayleigh_mueller` (twin in
:mod:`render.plugins._mueller`) expressed in Mitsuba's world Stokes bases,
which ``volpath`` multiplies into the path throughput, and importance-samples
its intensity P11 exactly: the Rayleigh part (1 + cos²χ) by the closed-form
inverse of its CDF (a depressed cubic, as in Mitsuba's ``rayleigh``), the
isotropic part that depolarization adds uniformly.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Default
     - Meaning
   * - depolarization
     - float
     - 0
     - depolarization factor ρ, 0..6/7 (0 for ideal dipoles; 0.039 for pure
       water, Farinato & Rowell 1976) [unitless]; traversable

Example::

    {"type": "homogeneous", "sigma_t": 0.5, "albedo": 0.8,
     "phase": {"type": "rayleigh_pol", "depolarization": 0.0}}

References
----------
Hansen, J. E. & Travis, L. D. (1974). Light scattering in planetary
atmospheres. *Space Sci. Rev.* 16, 527–610, eq. (2.15).
Frisvad, J. R. (2011). Importance sampling the Rayleigh phase function.
*JOSA A* 28(12), 2436–2441.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from render.plugins import _mueller


def sample_rayleigh_cos(u):
    """cos χ distributed ∝ (1 + cos²χ) from a uniform u ∈ [0, 1] (closed-form inverse CDF)."""
    z = 2.0 * (2.0 * u - 1.0)
    tmp = dr.sqrt(z * z + 1.0)
    return dr.clip(dr.cbrt(z + tmp) + dr.cbrt(z - tmp), -1.0, 1.0)


class RayleighPolarizedPhase(mi.PhaseFunction):
    """Polarized Rayleigh scattering with optional depolarization."""

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        rho = float(props.get("depolarization", 0.0))
        if not 0.0 <= rho <= 6.0 / 7.0:
            raise ValueError(f"rayleigh_pol depolarization must be in [0, 6/7] (got {rho})")
        self.depolarization = dr.opaque(mi.Float, rho)
        self.m_flags = mi.PhaseFunctionFlags.Anisotropic

    def _matrix(self, mei, wo):
        c = _mueller.cos_scattering_angle(mei.wi, wo)
        p = _mueller.rayleigh_elements(c, self.depolarization)
        M = _mueller.scattering_to_world(_mueller.scattering_matrix(*p), mei.wi, wo)
        return M, p[0]

    def sample(self, ctx, mei, sample1, sample2, active=True):
        rho = self.depolarization
        delta = (1.0 - rho) / (1.0 + 0.5 * rho)
        # P11 is a mixture: Δ·Rayleigh(1 + cos²χ) + (1 − Δ)·isotropic.
        cos_chi = dr.select(sample1 < delta, sample_rayleigh_cos(sample2.x), 2.0 * sample2.x - 1.0)
        wo = _mueller.direction_at_angle(mei.wi, cos_chi, 2.0 * dr.pi * sample2.y)
        M, pdf = self._matrix(mei, wo)
        return wo, M / pdf, pdf

    def eval_pdf(self, ctx, mei, wo, active=True):
        return self._matrix(mei, wo)

    def traverse(self, callback):
        callback.put("depolarization", self.depolarization, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        dr.make_opaque(self.depolarization)

    def to_string(self):
        return "RayleighPolarizedPhase[]"


mi.register_phase("rayleigh_pol", lambda props: RayleighPolarizedPhase(props))
