"""Intensity phase functions of ocean particles: Henyey–Greenstein and Fournier–Forand.

Normalization: every phase function here integrates to 1 over the sphere,
∫ p dΩ = 1 [sr⁻¹]; its argument is the cosine of the scattering angle Θ
(the angle between the incident and scattered directions, 0 = forward).
The polarized scattering matrices built on them are
:mod:`physics.scattering`.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jax.typing import ArrayLike
from jaxtyping import Array, Float

from physics.validate import require_broadcastable, require_range

__all__ = ["INV_4PI", "henyey_greenstein", "henyey_greenstein_unchecked", "fournier_forand",
           "fournier_forand_backscatter_fraction"]

#: 1/(4π) [sr⁻¹]: the isotropic phase function.
INV_4PI = 1.0 / (4.0 * math.pi)


def _check_cos(cos_theta) -> None:
    """Raise ``ValueError`` unless −1 ≤ cos Θ ≤ 1."""
    require_range("cos_theta", cos_theta, -1.0, 1.0)


def henyey_greenstein(cos_theta: ArrayLike, g: ArrayLike) -> Float[Array, "*batch"]:
    """Henyey–Greenstein phase function p(μ) = (1 − g²) / (4π (1 + g² − 2gμ)^{3/2}) [sr⁻¹].

    Parameters
    ----------
    cos_theta : array
        Cosine of the scattering angle μ = cos Θ [unitless], −1..1.
    g : array
        Asymmetry parameter ⟨cos Θ⟩ [unitless], −1 < g < 1 (0 isotropic,
        → 1 forward-peaked).

    References
    ----------
    Henyey, L. G. & Greenstein, J. L. (1941). Diffuse radiation in the
    galaxy. *Astrophysical Journal* 93, 70–83. doi:10.1086/144246
    """
    _check_cos(cos_theta)
    require_range("g", g, -1.0, 1.0, lo_open=True, hi_open=True)
    require_broadcastable(cos_theta=cos_theta, g=g)
    return henyey_greenstein_unchecked(jnp.asarray(cos_theta), jnp.asarray(g))


def henyey_greenstein_unchecked(mu, g):
    """Kernel of :func:`henyey_greenstein` (no checks) [sr⁻¹]."""
    return (1.0 - g * g) * INV_4PI / (1.0 + g * g - 2.0 * g * mu) ** 1.5


def _ff_main_series(eps, nu, K, terms: int = 14):
    """Σ_{j≥2} [(1−K)(−1)^j C(ν, j) − Kν] ε^{j−2}: the FF bracket / (1−δ)² near δ = 1.

    The bracket of Fournier–Forand vanishes like (1−δ)² at δ = 1 (a
    removable singularity); this series, from the binomial expansion of
    δ^ν = (1−ε)^ν, avoids the 0/0 there.
    """
    total = jnp.zeros_like(eps)
    a = 1.0                           # (−1)^j C(ν, j), a_0 = 1
    power = jnp.ones_like(eps)
    for j in range(1, terms + 1):
        a = a * (j - 1 - nu) / j
        if j >= 2:
            total = total + ((1.0 - K) * a - K * nu) * power
            power = power * eps
    return total


def fournier_forand(cos_theta: ArrayLike, n_particle: ArrayLike = 1.10,
                    junge_slope: ArrayLike = 3.5835) -> Float[Array, "*batch"]:
    """Fournier–Forand phase function of a Junge particle population [sr⁻¹].

    In the form of Mobley et al. (2002), with ν = (3 − μ_J)/2,
    δ = 4 sin²(Θ/2) / (3(n − 1)²) and δ₁₈₀ = δ(180°)::

        p = 1/(4π(1−δ)²δ^ν) · [ν(1−δ) − (1−δ^ν) + (δ(1−δ^ν) − ν(1−δ)) / sin²(Θ/2)]
            + (1 − δ₁₈₀^ν)/(16π(δ₁₈₀ − 1)δ₁₈₀^ν) · (3cos²Θ − 1)

    The bracket's removable singularity at δ = 1 is evaluated by a series.
    The function diverges (integrably) as Θ → 0; it returns +inf at Θ = 0.

    Parameters
    ----------
    cos_theta : array
        Cosine of the scattering angle [unitless], −1..1.
    n_particle : array
        Real refractive index of the particles relative to water [unitless], > 1.
    junge_slope : array
        Slope μ_J of the hyperbolic (Junge) size distribution [unitless],
        3 < μ_J ≤ 5. The defaults n = 1.10, μ_J = 3.5835 reproduce Petzold's
        average particle phase function (backscatter fraction 0.0183).

    References
    ----------
    Fournier, G. R. & Forand, J. L. (1994). Analytic phase function for ocean
    water. *Proc. SPIE* 2258, Ocean Optics XII, 194–201. doi:10.1117/12.190063
    Mobley, C. D., Sundman, L. K. & Boss, E. (2002). Phase function effects on
    oceanic light fields. *Applied Optics* 41(6), 1035–1050.
    doi:10.1364/AO.41.001035
    """
    _check_cos(cos_theta)
    _check_ff(n_particle, junge_slope)
    require_broadcastable(cos_theta=cos_theta, n_particle=n_particle, junge_slope=junge_slope)
    return _fournier_forand(jnp.asarray(cos_theta), jnp.asarray(n_particle), jnp.asarray(junge_slope))


def _check_ff(n_particle, junge_slope) -> None:
    require_range("n_particle", n_particle, 1.0, None, lo_open=True)
    require_range("junge_slope", junge_slope, 3.0, 5.0, lo_open=True)


def _fournier_forand(mu, n, slope):
    nu = 0.5 * (3.0 - slope)
    K = 4.0 / (3.0 * (n - 1.0) ** 2)
    s2 = 0.5 * (1.0 - mu)                      # sin²(Θ/2)
    delta = K * s2
    eps = 1.0 - delta
    near = jnp.abs(eps) < 0.1
    at_zero = s2 <= 0.0
    # Direct form away from δ = 1 and Θ = 0 (safe operands keep gradients finite).
    d_dir = jnp.where(near | at_zero, 0.5, delta)
    s2_dir = jnp.where(near | at_zero, 0.5 / K, s2)
    dnu = d_dir**nu
    bracket = nu * (1.0 - d_dir) - (1.0 - dnu) + (d_dir * (1.0 - dnu) - nu * (1.0 - d_dir)) / s2_dir
    direct = bracket / ((1.0 - d_dir) ** 2 * dnu)
    e_ser = jnp.where(near, eps, 0.0)
    series = _ff_main_series(e_ser, nu, K) / (1.0 - e_ser) ** nu
    main = jnp.where(near, series, direct) * INV_4PI
    d180 = K
    back = (1.0 - d180**nu) / (16.0 * math.pi * (d180 - 1.0) * d180**nu) * (3.0 * mu * mu - 1.0)
    return jnp.where(at_zero, jnp.inf, main + back)


def fournier_forand_backscatter_fraction(n_particle: ArrayLike = 1.10,
                                         junge_slope: ArrayLike = 3.5835) -> Float[Array, "*batch"]:
    """Backscatter fraction B = b_b/b of :func:`fournier_forand` [unitless].

    ``B = 1 − (1 − δ₉₀^{ν+1} − ½(1 − δ₉₀^ν)) / ((1 − δ₉₀) δ₉₀^ν)`` with δ₉₀ = δ(90°).

    References
    ----------
    Mobley, Sundman & Boss (2002), *Applied Optics* 41(6), 1035–1050.
    """
    _check_ff(n_particle, junge_slope)
    n = jnp.asarray(n_particle)
    nu = 0.5 * (3.0 - jnp.asarray(junge_slope))
    d90 = 4.0 / (3.0 * (n - 1.0) ** 2) * 0.5
    return 1.0 - (1.0 - d90 ** (nu + 1.0) - 0.5 * (1.0 - d90**nu)) / ((1.0 - d90) * d90**nu)
