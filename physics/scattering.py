"""Scattering phase functions and Mueller (phase) matrices for water.

Normalization: every phase function here, and the ``[0, 0]`` element of every
Mueller matrix, integrates to 1 over the sphere: ∫ p dΩ = 1 [sr⁻¹].

Stokes basis of the scattering matrices: the scattering plane (spanned by
the incident and scattered directions k_in, k_out). For each beam the first
axis e_∥ lies in the plane and the second is the plane's normal
e_⊥ ∝ k_in × k_out, with e_∥ = e_⊥ × k so that e_∥ × e_⊥ = k;
Q = I_∥ − I_⊥ (Hansen & Travis 1974, §2; Bohren & Huffman 1983, §3.2).
Unpolarized light scattered at 90° by molecules thus has Q < 0: it is
polarized perpendicular to the scattering plane.

Scattering angle Θ: the angle between k_in and k_out (0 = forward).
The intensity phase functions (Henyey–Greenstein, Fournier–Forand) are
:mod:`physics.phase_functions`; ``henyey_greenstein`` is also reachable here.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.typing import ArrayLike
from jaxtyping import Array, Float

from physics.phase_functions import INV_4PI, henyey_greenstein, henyey_greenstein_unchecked  # noqa: F401
from physics.validate import require_broadcastable, require_range

#: Largest depolarization factor a randomly oriented anisotropic molecule can
#: have for natural light (Hovenier, van der Mee & Domke 2004, p. 56).
MAX_DEPOLARIZATION = 6.0 / 7.0
#: Depolarization factor of pure water (Farinato & Rowell 1976), the usual
#: value in ocean optics; the functions default to 0 (ideal Rayleigh).
WATER_DEPOLARIZATION = 0.039


def _block_mueller(m11, m12, m22, m33, m44) -> Array:
    """[..., 4, 4] matrix [[m11, m12, 0, 0], [m12, m22, 0, 0], [0, 0, m33, 0], [0, 0, 0, m44]]."""
    m11, m12, m22, m33, m44 = jnp.broadcast_arrays(m11, m12, m22, m33, m44)
    z = jnp.zeros_like(m11)
    return jnp.stack([jnp.stack([m11, m12, z, z], -1),
                      jnp.stack([m12, m22, z, z], -1),
                      jnp.stack([z, z, m33, z], -1),
                      jnp.stack([z, z, z, m44], -1)], -2)


def _check_angle(scattering_angle_deg) -> None:
    require_range("scattering_angle_deg", scattering_angle_deg, 0.0, 180.0, unit="°")


# --- Rayleigh ------------------------------------------------------------------------

def _rayleigh_elements(mu, rho):
    """(M11, M12, M22, M33, M44) of the depolarized Rayleigh matrix [sr⁻¹] (H&T eqs. 2.14–2.16)."""
    delta = (1.0 - rho) / (1.0 + 0.5 * rho)           # Δ
    delta_v = (1.0 - 2.0 * rho) / (1.0 - rho)          # Δ'
    k = 0.75 * delta * INV_4PI
    mu2 = mu * mu
    return (k * (1.0 + mu2) + (1.0 - delta) * INV_4PI, k * (mu2 - 1.0), k * (1.0 + mu2),
            k * 2.0 * mu, k * 2.0 * delta_v * mu)


def rayleigh_mueller_cos(cos_theta: ArrayLike, depolarization: ArrayLike = 0.0) -> Float[Array, "*batch 4 4"]:
    """Kernel of :func:`rayleigh_mueller` taking cos Θ (no checks; smooth at Θ = 0, 180°)."""
    return _block_mueller(*_rayleigh_elements(jnp.asarray(cos_theta), jnp.asarray(depolarization)))


def rayleigh_mueller(scattering_angle_deg: ArrayLike,
                     depolarization: ArrayLike = 0.0) -> Float[Array, "*batch 4 4"]:
    """Rayleigh scattering matrix with the molecular depolarization factor.

    ::

        M = Δ·3/(16π) [[1+μ², μ²−1, 0,  0   ],
                       [μ²−1, 1+μ², 0,  0   ],
                       [ 0,    0,  2μ,  0   ],
                       [ 0,    0,   0, 2Δ'μ ]]  +  (1−Δ)/(4π)·diag(1, 0, 0, 0)

    with μ = cos Θ, Δ = (1 − ρ)/(1 + ρ/2), Δ' = (1 − 2ρ)/(1 − ρ).
    For unpolarized light the DoLP is (1 − μ²)/(1 + μ²) for ρ = 0 (1 at 90°)
    and (1 − ρ)/(1 + ρ) at 90° in general.

    Parameters
    ----------
    scattering_angle_deg : array
        Scattering angle Θ [°], 0..180.
    depolarization : array
        Depolarization factor ρ, the ratio I_∥/I_⊥ at 90° for unpolarized
        incident light [unitless], 0..6/7; 0 for ideal dipoles, about 0.039
        for pure water (:data:`WATER_DEPOLARIZATION`).

    Returns
    -------
    Array [..., 4, 4]
        Mueller matrix [sr⁻¹] in the scattering-plane basis (module docstring);
        ``M[..., 0, 0]`` integrates to 1 over the sphere.

    References
    ----------
    Hansen, J. E. & Travis, L. D. (1974). Light scattering in planetary
    atmospheres. *Space Science Reviews* 16, 527–610, eqs. (2.14)–(2.16).
    doi:10.1007/BF00168069
    Chandrasekhar, S. (1950). *Radiative Transfer*, §17.
    """
    _check_angle(scattering_angle_deg)
    require_range("depolarization", depolarization, 0.0, MAX_DEPOLARIZATION)
    require_broadcastable(scattering_angle_deg=scattering_angle_deg, depolarization=depolarization)
    return rayleigh_mueller_cos(jnp.cos(jnp.radians(jnp.asarray(scattering_angle_deg))),
                                depolarization)


# --- polarizing particles and the water mixture -------------------------------------

def _particle_elements(mu, phase, w):
    """(M11, M12, M22, M33, M44) of :func:`particle_mueller` [sr⁻¹]."""
    mu2 = mu * mu
    one_plus = 1.0 + mu2
    a = (mu2 - 1.0) / one_plus                       # Rayleigh M12/M11 = −DoLP
    b = 2.0 * mu / one_plus                          # Rayleigh M33/M11 (a² + b² = 1)
    # Only M12 is scaled by p_max: M22 = M11 and M33 = M44 = b·M11 as in Rayleigh's reduced
    # matrix, so forward scattering (b = 1) passes any polarization unchanged.
    return phase, phase * w * a, phase, phase * b, phase * b


def particle_mueller_cos(cos_theta: ArrayLike, phase_sr: ArrayLike,
                         p_max: ArrayLike) -> Float[Array, "*batch 4 4"]:
    """Kernel of :func:`particle_mueller` taking cos Θ and the intensity phase values (no checks)."""
    return _block_mueller(*_particle_elements(jnp.asarray(cos_theta), jnp.asarray(phase_sr),
                                              jnp.asarray(p_max)))


def particle_mueller(scattering_angle_deg: ArrayLike, g: ArrayLike = 0.8, p_max: ArrayLike = 0.5,
                     *, phase_sr: ArrayLike | None = None) -> Float[Array, "*batch 4 4"]:
    """Mueller matrix of "polarizing particles": an intensity phase with Rayleigh-like polarization.

    ::

        M = p(Θ) [[1,     w·a, 0, 0],
                  [w·a,   1,   0, 0],
                  [0,     0,   b, 0],
                  [0,     0,   0, b]],   a = (μ² − 1)/(1 + μ²),  b = 2μ/(1 + μ²)

    with μ = cos Θ and w = ``p_max``: Rayleigh's reduced matrix (M/M11)
    with only its polarizing element M12/M11 scaled by w. For unpolarized
    light the DoLP is ``p_max · sin²Θ / (1 + cos²Θ)``, perpendicular to the
    scattering plane; with ``p_max`` = 1 the reduced matrix is exactly
    Rayleigh's. Near forward M22 = M11 and M33 = M44 → M11, so light
    scattered through small angles keeps its polarization, as measured for
    ocean water (Voss & Fry 1984: M22/M11 ≈ 1, M33/M11 ≈ M44/M11 ≈ 1 at
    small Θ; Kokhanovsky 2003). Over the many forward scatterings of
    turbid water this matters: a matrix that depolarized every scattering
    by a factor w (M22 = M33 = M44 = w·p) wiped the pattern out in
    multiple-scattering renders.

    Physical: a² + b² = 1, so for any input of DoP ≤ 1 the output DoP is
    ≤ 1 (Stokes criterion: for a unit input with Q/I = s₁ the output has
    (I² − Q² − U² − V²)/p² ≥ (1 − s₁²)(1 − w²)a² ≥ 0); and its Cloude
    coherency matrix has the eigenvalues 0, 0 and
    p/2·(1 ± √(1 − (1 − w²)a²)), all ≥ 0, so it is a sum of pure (Jones)
    Mueller matrices (tests/test_scattering.py checks both).

    For unpolarized incident light the scattered light is polarized along
    or perpendicular to the scattering plane for any mixture with
    molecules, so mixtures leave that AoP unchanged. For *polarized*
    incident light (e.g. the Fresnel-transmitted sun) M12 and M33 are not
    one multiple of Rayleigh's: ``p_max``, ``g`` and the mixing fraction
    then shift the AoP slightly (physics/single_scattering.py).

    Parameters
    ----------
    scattering_angle_deg : array
        Scattering angle Θ [°], 0..180.
    g : array
        Henyey–Greenstein asymmetry parameter of the intensity phase
        [unitless], −1 < g < 1 (ignored when ``phase_sr`` is given).
        0.8: an illustrative forward-peaked value (docs/design.md's mismatch study).
    p_max : array
        Maximum DoLP (reached at 90°) for unpolarized light [unitless], 0..1.
        0.5: illustrative, not a fit.
    phase_sr : array, optional
        Any normalized intensity phase function evaluated at Θ [sr⁻¹] (e.g.
        :func:`physics.phase_functions.fournier_forand`) instead of Henyey–Greenstein.

    Returns
    -------
    Array [..., 4, 4]
        [sr⁻¹], scattering-plane basis; ``M[..., 0, 0]`` = p(Θ).

    References
    ----------
    Henyey & Greenstein (1941).
    Voss, K. J. & Fry, E. S. (1984). Measurement of the Mueller matrix for
    ocean water. *Applied Optics* 23(23), 4427–4439. doi:10.1364/AO.23.004427
    (−M12/M11 Rayleigh-shaped, peaking near 90° below 1; M22/M11 near 1;
    M33/M11 ≈ M44/M11 Rayleigh-like, 1 near forward).
    Kokhanovsky, A. A. (2003). Parameterization of the Mueller matrix of
    oceanic waters. *J. Geophys. Res.* 108(C6), 3175.
    doi:10.1029/2001JC001222
    Adams, C. N. & Kattawar, G. W. (1993). Effect of volume-scattering
    function on the errors induced when polarization is neglected in
    radiance calculations in an atmosphere–ocean system. *Applied Optics*
    32(24), 4610–4617. doi:10.1364/AO.32.004610 (HG intensity with
    Rayleigh's reduced matrix for the ocean: the ``p_max`` = 1 case).
    Cloude, S. R. (1986). Group theory and polarisation algebra. *Optik*
    75, 26–36 (coherency-matrix test of a physical Mueller matrix).

    Notes
    -----
    Not Mie theory: a parametric stand-in with tunable intensity phase and
    DoLP and Rayleigh's angular shape for the other elements.
    """
    _check_angle(scattering_angle_deg)
    require_range("p_max", p_max, 0.0, 1.0)
    mu = jnp.cos(jnp.radians(jnp.asarray(scattering_angle_deg)))
    if phase_sr is None:
        require_range("g", g, -1.0, 1.0, lo_open=True, hi_open=True)
        require_broadcastable(scattering_angle_deg=scattering_angle_deg, g=g, p_max=p_max)
        phase_sr = henyey_greenstein_unchecked(mu, jnp.asarray(g))
    else:
        require_range("phase_sr", phase_sr, 0.0, None)
        require_broadcastable(scattering_angle_deg=scattering_angle_deg, phase_sr=phase_sr,
                              p_max=p_max)
    return particle_mueller_cos(mu, phase_sr, p_max)


def water_mueller_elements(cos_theta: ArrayLike, particle_fraction: ArrayLike, g: ArrayLike,
                           p_max: ArrayLike, depolarization: ArrayLike = 0.0):
    """The five distinct elements (M11, M12, M22, M33, M44) of :func:`water_scattering_mueller` [sr⁻¹].

    Every matrix here has the block form [[M11, M12, 0, 0], [M12, M22, 0, 0],
    [0, 0, M33, 0], [0, 0, 0, M44]]; kernels that apply it per pixel use the
    elements directly instead of materializing 4×4 matrices. No checks.
    """
    mu = jnp.asarray(cos_theta)
    f = jnp.asarray(particle_fraction)
    mol = _rayleigh_elements(mu, jnp.asarray(depolarization))
    par = _particle_elements(mu, henyey_greenstein_unchecked(mu, jnp.asarray(g)), jnp.asarray(p_max))
    return tuple((1.0 - f) * m + f * p for m, p in zip(mol, par))


def water_mueller_cos(cos_theta: ArrayLike, particle_fraction: ArrayLike, g: ArrayLike,
                      p_max: ArrayLike, depolarization: ArrayLike = 0.0) -> Float[Array, "*batch 4 4"]:
    """Kernel of :func:`water_scattering_mueller` taking cos Θ (no checks)."""
    return _block_mueller(*water_mueller_elements(cos_theta, particle_fraction, g, p_max,
                                                  depolarization))


def water_scattering_mueller(scattering_angle_deg: ArrayLike, particle_fraction: ArrayLike = 0.0,
                             g: ArrayLike = 0.8, p_max: ArrayLike = 0.5,
                             depolarization: ArrayLike = 0.0) -> Float[Array, "*batch 4 4"]:
    """Scattering matrix of water: molecules (Rayleigh) mixed with polarizing particles.

    ``M = (1 − f)·rayleigh_mueller(Θ, ρ) + f·particle_mueller(Θ, g, p_max)``
    with f = b_p/b the particles' share of the scattering coefficient.

    Parameters
    ----------
    scattering_angle_deg : array
        Scattering angle Θ [°], 0..180.
    particle_fraction : array
        f = b_p/b [unitless], 0..1 (0 pure water, 1 particles only).
    g, p_max : array
        Particle HG asymmetry and maximum DoLP (see :func:`particle_mueller`).
    depolarization : array
        Molecular depolarization factor ρ (see :func:`rayleigh_mueller`).

    Returns
    -------
    Array [..., 4, 4]
        [sr⁻¹], scattering-plane basis; ``M[..., 0, 0]`` integrates to 1.

    References
    ----------
    Mobley, C. D. (1994). *Light and Water: Radiative Transfer in Natural
    Waters*, ch. 3 (b = b_w + b_p; the phase function of a mixture is the
    b-weighted mean of its parts).
    """
    _check_angle(scattering_angle_deg)
    check_water_parameters(particle_fraction=particle_fraction, g=g, p_max=p_max,
                           depolarization=depolarization)
    require_broadcastable(scattering_angle_deg=scattering_angle_deg,
                          particle_fraction=particle_fraction, g=g, p_max=p_max,
                          depolarization=depolarization)
    mu = jnp.cos(jnp.radians(jnp.asarray(scattering_angle_deg)))
    return water_mueller_cos(mu, particle_fraction, g, p_max, depolarization)


def check_water_parameters(*, particle_fraction, g, p_max, depolarization) -> None:
    """Raise ``ValueError`` for out-of-range water scattering parameters (no-op on tracers)."""
    require_range("particle_fraction", particle_fraction, 0.0, 1.0)
    require_range("g", g, -1.0, 1.0, lo_open=True, hi_open=True)
    require_range("p_max", p_max, 0.0, 1.0)
    require_range("depolarization", depolarization, 0.0, MAX_DEPOLARIZATION)


__all__ = ["MAX_DEPOLARIZATION", "WATER_DEPOLARIZATION", "rayleigh_mueller", "rayleigh_mueller_cos",
           "particle_mueller", "particle_mueller_cos", "water_scattering_mueller",
           "water_mueller_cos", "water_mueller_elements", "check_water_parameters"]

