"""Fusing two elevation curves of one sequence (the analytic fit and the learned model) sample by sample.

Both estimators give, per frame i, an elevation eᵢ with a 1-σ σᵢ. Read as
independent Gaussian measurements of the same elevation, the best
combination is the inverse-variance mean

    ê = (e_a/σ_a² + e_l/σ_l²) / (1/σ_a² + 1/σ_l²),   σ̂² = 1 / (1/σ_a² + 1/σ_l²).

Two estimators that disagree by more than their sigmas allow are not both
right, and the inverse-variance σ̂ would then claim a precision neither
has. So each fused sample's variance is inflated by its own consistency
ratio (the one-sample Birge ratio, Birge 1932)

    χᵢ² = (e_a − e_l)² / (σ_a² + σ_l²),   σ̂ᵢ² ← σ̂ᵢ² · max(1, χᵢ²),

which leaves agreeing samples at the inverse-variance σ and makes a
disagreeing one count as little as its disagreement warrants in the
solver's weighted fit. Where one curve has no sample (NaN, or not used)
the other is taken as it is. numpy only.

References
----------
.. [1] R. T. Birge, "The Calculation of Errors by the Method of Least
   Squares", Phys. Rev. 40, 207 (1932).
.. [2] J. R. Taylor, "An Introduction to Error Analysis", 2nd ed., ch. 7
   (weighted averages).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class FusedCurve:
    """A fused elevation curve.

    Attributes
    ----------
    elevation_deg, sigma_deg : numpy.ndarray [N]
        Fused elevation and its (inflated) 1-σ [°]; NaN where neither curve has a sample.
    chi2 : numpy.ndarray [N]
        (e_a − e_l)² / (σ_a² + σ_l²) where both have a sample, NaN elsewhere.
    weight_a : numpy.ndarray [N]
        Share of the first curve in the fused mean, in [0, 1].
    source : numpy.ndarray of str [N]
        ``"both"``, ``"a"``, ``"b"`` or ``"none"``.
    """

    elevation_deg: np.ndarray
    sigma_deg: np.ndarray
    chi2: np.ndarray
    weight_a: np.ndarray
    source: np.ndarray


def fuse_elevation_curves(elevation_a_deg, sigma_a_deg, elevation_b_deg, sigma_b_deg, *,
                          inflate: bool = True) -> FusedCurve:
    """Per-sample inverse-variance fusion of two elevation curves, inflated where they disagree.

    Parameters
    ----------
    elevation_a_deg, sigma_a_deg : array_like [N]
        First curve (e.g. the analytic fit) and its 1-σ [°]; NaN = no sample.
    elevation_b_deg, sigma_b_deg : array_like [N]
        Second curve (e.g. the learned model) at the same times [°].
    inflate : bool
        Multiply the fused variance by max(1, χᵢ²) (default); False gives
        the plain inverse-variance σ.

    Returns
    -------
    FusedCurve

    Raises
    ------
    ValueError
        Arrays of different lengths, or a non-positive σ where its elevation is given.
    """
    ea, sa, eb, sb = (np.asarray(x, dtype=np.float64).reshape(-1) for x in
                      (elevation_a_deg, sigma_a_deg, elevation_b_deg, sigma_b_deg))
    sa = np.broadcast_to(sa, ea.shape) if sa.size == 1 else sa
    sb = np.broadcast_to(sb, eb.shape) if sb.size == 1 else sb
    if not (ea.shape == sa.shape == eb.shape == sb.shape):
        raise ValueError(f"curves must have one elevation and one sigma per sample (got {ea.size}, {sa.size}, "
                         f"{eb.size}, {sb.size})")
    ha, hb = np.isfinite(ea) & np.isfinite(sa), np.isfinite(eb) & np.isfinite(sb)
    for name, s, h in (("sigma_a_deg", sa, ha), ("sigma_b_deg", sb, hb)):
        if np.any(s[h] <= 0):
            raise ValueError(f"{name} must be positive where its elevation is given")
    wa = np.where(ha, 1.0 / np.where(ha, sa, 1.0) ** 2, 0.0)
    wb = np.where(hb, 1.0 / np.where(hb, sb, 1.0) ** 2, 0.0)
    wsum = wa + wb
    any_ = wsum > 0
    safe = np.where(any_, wsum, 1.0)
    e = np.where(any_, (wa * np.where(ha, ea, 0.0) + wb * np.where(hb, eb, 0.0)) / safe, np.nan)
    var = np.where(any_, 1.0 / safe, np.nan)
    both = ha & hb
    chi2 = np.full(ea.shape, np.nan)
    chi2[both] = (ea[both] - eb[both]) ** 2 / (sa[both] ** 2 + sb[both] ** 2)
    if inflate:
        var = np.where(both, var * np.maximum(1.0, np.where(both, chi2, 1.0)), var)
    source = np.select([both, ha, hb], ["both", "a", "b"], "none")
    return FusedCurve(elevation_deg=e, sigma_deg=np.sqrt(var), chi2=chi2,
                      weight_a=np.where(any_, wa / safe, np.nan), source=source)


__all__ = ["FusedCurve", "fuse_elevation_curves"]
