"""``particle_pol``: polarized phase function of natural water — particles plus molecules.

For turbid water: a Henyey–Greenstein intensity (asymmetry g; Petzold's
average particle phase has g ≈ 0.92, Mobley 1994) with Rayleigh-shaped
polarization of maximum DoLP ``p_max`` (ocean particles: Rayleigh-shaped
−M12/M11 peaking below 1 near 90°, Voss & Fry 1984), mixed with the
molecular (Rayleigh) scattering of the water itself in the proportion
f = b_p/b. The matrix is :func:`physics.scattering.water_mueller_cos`
(twin: :func:`render.plugins._mueller.water_elements`) in Mitsuba's world
Stokes bases. Sampling is exact for P11: pick the molecular or the particle
part with its weight, then invert its CDF (Henyey–Greenstein in closed form;
Rayleigh as in :mod:`render.plugins.rayleigh_phase`).

All parameters are traversable and opaque, so every water type renders with
one compiled kernel.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Default
     - Meaning
   * - particle_fraction
     - float
     - 1
     - f = b_p/b, the particles' share of scattering, 0..1 [unitless]
   * - g
     - float
     - 0.9
     - Henyey–Greenstein asymmetry ⟨cos χ⟩ of the particles, in (−1, 1)
   * - p_max
     - float
     - 0.5
     - the particles' DoLP at 90° for unpolarized light, 0..1
   * - depolarization
     - float
     - 0
     - molecular depolarization factor ρ (0.039 for pure water)

Example::

    {"type": "homogeneous", "sigma_t": 2.4, "albedo": 0.83,
     "phase": {"type": "particle_pol", "particle_fraction": 0.99, "g": 0.92, "p_max": 0.5}}

References
----------
Henyey, L. G. & Greenstein, J. L. (1941). Diffuse radiation in the galaxy.
*ApJ* 93, 70–83. Voss, K. J. & Fry, E. S. (1984). Measurement of the Mueller
matrix for ocean water. *Applied Optics* 23(23), 4427–4439.
Mobley, C. D. (1994). *Light and Water*, §3.8 (Petzold's phase functions).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from render.plugins import _mueller
from render.plugins._plugin_base import opaque_parameters
from render.plugins.rayleigh_phase import sample_rayleigh_cos


def sample_hg_cos(u, g):
    """cos χ distributed as Henyey–Greenstein(g) from a uniform u ∈ [0, 1] (inverse CDF)."""
    small = dr.abs(g) < 1e-4
    g_safe = dr.select(small, 1e-4, g)
    s = (1.0 - g_safe * g_safe) / (1.0 - g_safe + 2.0 * g_safe * u)
    c = (1.0 + g_safe * g_safe - s * s) / (2.0 * g_safe)
    return dr.clip(dr.select(small, 2.0 * u - 1.0, c), -1.0, 1.0)


def _check(name, value, lo, hi, lo_open=False, hi_open=False):
    bad = (value <= lo if lo_open else value < lo) or (value >= hi if hi_open else value > hi)
    if bad:
        raise ValueError(f"particle_pol {name} must be in {'(' if lo_open else '['}{lo}, {hi}"
                         f"{')' if hi_open else ']'} (got {value})")


@opaque_parameters("particle_fraction", "g", "p_max", "depolarization")
class ParticlePolarizedPhase(mi.PhaseFunction):
    """Molecules + polarizing particles (see the module docstring)."""

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        values = {"particle_fraction": float(props.get("particle_fraction", 1.0)),
                  "g": float(props.get("g", 0.9)),
                  "p_max": float(props.get("p_max", 0.5)),
                  "depolarization": float(props.get("depolarization", 0.0))}
        _check("particle_fraction", values["particle_fraction"], 0.0, 1.0)
        _check("g", values["g"], -1.0, 1.0, True, True)
        _check("p_max", values["p_max"], 0.0, 1.0)
        _check("depolarization", values["depolarization"], 0.0, 6.0 / 7.0)
        self.particle_fraction = dr.opaque(mi.Float, values["particle_fraction"])
        self.g = dr.opaque(mi.Float, values["g"])
        self.p_max = dr.opaque(mi.Float, values["p_max"])
        self.depolarization = dr.opaque(mi.Float, values["depolarization"])
        self.m_flags = mi.PhaseFunctionFlags.Anisotropic

    def _matrix(self, mei, wo):
        c = _mueller.cos_scattering_angle(mei.wi, wo)
        p = _mueller.water_elements(c, self.particle_fraction, self.g, self.p_max, self.depolarization)
        M = _mueller.scattering_to_world(_mueller.scattering_matrix(*p), mei.wi, wo)
        return M, p[0]

    def sample(self, ctx, mei, sample1, sample2, active=True):
        f = self.particle_fraction
        rho = self.depolarization
        delta = (1.0 - rho) / (1.0 + 0.5 * rho)
        molecular = sample1 >= f
        # Reuse sample1 to choose between the Rayleigh and isotropic parts of the molecular term.
        u_mol = dr.clip((sample1 - f) / dr.maximum(1.0 - f, 1e-12), 0.0, 1.0)
        cos_mol = dr.select(u_mol < delta, sample_rayleigh_cos(sample2.x), 2.0 * sample2.x - 1.0)
        cos_chi = dr.select(molecular, cos_mol, sample_hg_cos(sample2.x, self.g))
        wo = _mueller.direction_at_angle(mei.wi, cos_chi, 2.0 * dr.pi * sample2.y)
        M, pdf = self._matrix(mei, wo)
        return wo, M / pdf, pdf

    def eval_pdf(self, ctx, mei, wo, active=True):
        return self._matrix(mei, wo)


mi.register_phase("particle_pol", lambda props: ParticlePolarizedPhase(props))
