"""drjit twins of the physics/ scattering matrices, and the world-basis plumbing.

One source of truth: the formulas live in :mod:`physics.scattering` (jax);
these are thin drjit transcriptions for use inside Mitsuba kernels, checked
element by element against the jax versions in tests/test_render_plugins.py.

Mueller matrices of a scattering event are written in the *scattering-plane
basis* of B&H: first Stokes axis e_∥ in the scattering plane, second
e_⊥ = k × e_∥ (so S1 = I_∥ − I_⊥, Rayleigh light has S1 < 0). Mitsuba's phase
functions must hand back the matrix in its implicit world-space bases
``mi.mueller.stokes_basis(k)`` (docs/design.md: no to-world conversion is applied
to phase functions), which :func:`scattering_to_world` does.

Direction conventions inside Mitsuba's phase functions: ``mei.wi`` points back
toward the previous path vertex (the camera side) and ``wo`` toward the next
one (the light side), so light arrives propagating along ``−wo`` and leaves
along ``wi``; the scattering angle χ has ``cos χ = −wo·wi``.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

INV_FOUR_PI = 1.0 / (4.0 * dr.pi)


def rayleigh_elements(cos_chi, depolarization=0.0):
    """(P11, P12, P22, P33, P44) of the Rayleigh phase matrix, per steradian.

    Twin of :func:`physics.scattering.rayleigh_mueller` (Hansen & Travis 1974,
    eq. 2.15, with the depolarization factor Δ = (1 − ρ)/(1 + ρ/2),
    Δ' = (1 − 2ρ)/(1 − ρ)); ∫P11 dΩ = 1.
    """
    rho = depolarization
    delta = (1.0 - rho) / (1.0 + 0.5 * rho)
    delta_p = (1.0 - 2.0 * rho) / (1.0 - rho)
    c2 = cos_chi * cos_chi
    k = INV_FOUR_PI
    p11 = k * (0.75 * delta * (1.0 + c2) + (1.0 - delta))
    p12 = k * (0.75 * delta * (c2 - 1.0))
    p22 = k * (0.75 * delta * (1.0 + c2))
    p33 = k * (1.5 * delta * cos_chi)
    p44 = k * (1.5 * delta * delta_p * cos_chi)
    return p11, p12, p22, p33, p44


def henyey_greenstein(cos_chi, g):
    """Henyey–Greenstein phase function [sr⁻¹] (twin of physics.scattering.henyey_greenstein)."""
    denom = 1.0 + g * g - 2.0 * g * cos_chi
    return INV_FOUR_PI * (1.0 - g * g) / (denom * dr.sqrt(denom))


def particle_elements(cos_chi, g, p_max):
    """(P11, P12, P22, P33, P44) of polarizing particles, per steradian.

    Twin of :func:`physics.scattering.particle_mueller_cos` with a
    Henyey–Greenstein intensity p: ``P11 = P22 = p``, ``P12 = p·w·a``,
    ``P33 = P44 = p·b`` with a = (μ² − 1)/(1 + μ²), b = 2μ/(1 + μ²),
    w = ``p_max`` (Rayleigh's reduced matrix, only M12 scaled by w).
    """
    p11 = henyey_greenstein(cos_chi, g)
    c2 = cos_chi * cos_chi
    one_plus = 1.0 + c2
    a = (c2 - 1.0) / one_plus
    pb = p11 * (2.0 * cos_chi / one_plus)
    return p11, p11 * p_max * a, p11, pb, pb


def water_elements(cos_chi, particle_fraction, g, p_max, depolarization):
    """(P11, P12, P22, P33, P44) of water: molecules mixed with particles, per steradian.

    Twin of :func:`physics.scattering.water_mueller_cos`:
    ``(1 − f)·Rayleigh(ρ) + f·particles(g, p_max)``.
    """
    mol = rayleigh_elements(cos_chi, depolarization)
    par = particle_elements(cos_chi, g, p_max)
    f = particle_fraction
    return tuple((1.0 - f) * m + f * q for m, q in zip(mol, par))


def scattering_matrix(p11, p12, p22, p33, p44) -> mi.Matrix4f:
    """The 4×4 block-diagonal phase matrix from its elements (P34 = 0)."""
    return mi.Matrix4f(p11, p12, 0.0, 0.0,
                       p12, p22, 0.0, 0.0,
                       0.0, 0.0, p33, 0.0,
                       0.0, 0.0, 0.0, p44)


def scattering_to_world(M: mi.Matrix4f, wi: mi.Vector3f, wo: mi.Vector3f) -> mi.Spectrum:
    """Re-express a scattering-plane-basis Mueller matrix in Mitsuba's world Stokes bases.

    Light arrives along ``k_in = −wo`` and leaves along ``k_out = wi``. The
    plane normal n = k_in × k_out is e_⊥ for both beams, so e_∥ = e_⊥ × k,
    i.e. ``n × k`` (right-handed (e_∥, e_⊥, k), as Mitsuba's (b, k × b, k)).
    In exact forward/back scattering the plane is undefined and any common
    axis serves: the matrix is then rotation-invariant.
    """
    k_in = -wo
    k_out = wi
    n = dr.cross(k_in, k_out)
    norm = dr.norm(n)
    fallback = mi.mueller.stokes_basis(k_in)  # ⊥ k_in, hence ⊥ k_out = ±k_in when collinear
    n = dr.select(norm > 1e-6, n / dr.maximum(norm, 1e-30), fallback)
    par_in = dr.cross(n, k_in)
    par_out = dr.cross(n, k_out)
    M = mi.mueller.rotate_mueller_basis(M, k_in, par_in, mi.mueller.stokes_basis(k_in),
                                        k_out, par_out, mi.mueller.stokes_basis(k_out))
    return mi.Spectrum(M)


def cos_scattering_angle(wi: mi.Vector3f, wo: mi.Vector3f):
    """cos χ = (−wo)·wi for Mitsuba's phase-function directions."""
    return -dr.dot(wo, wi)


def direction_at_angle(wi: mi.Vector3f, cos_chi, phi) -> mi.Vector3f:
    """The ``wo`` whose scattering angle from ``wi`` is χ, at azimuth φ about the outgoing beam."""
    sin_chi = dr.safe_sqrt(1.0 - cos_chi * cos_chi)
    sp, cp = dr.sincos(phi)
    # Incoming propagation k_in = −wo lies at angle χ from k_out = wi.
    k_in = mi.Frame3f(wi).to_world(mi.Vector3f(sin_chi * cp, sin_chi * sp, cos_chi))
    return -k_in
