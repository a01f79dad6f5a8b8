"""What the geolocation solver returns: the estimate, its modes and error ellipses.

:class:`Geolocation` holds the best position, its ellipse (from the
curvature of the robust objective, scaled by the fitted noise) and the
Cramér–Rao ellipse, the distinct modes and the diagnostics of the fit.
"""

from __future__ import annotations

from numbers import Integral, Real

import dataclasses
import functools
import math
from typing import Any

import jax
import numpy as np

from inversion.solver_input import AMBIGUITY_DCHI2, MIN_SAMPLES, MIN_SPAN_H


@dataclasses.dataclass(frozen=True)
class Ellipse:
    """A 1-σ error ellipse on the ground [km]; orientation of the major axis from north toward east [°]."""

    sigma_ns_km: float
    sigma_ew_km: float
    semi_major_km: float
    semi_minor_km: float
    orientation_deg: float

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in dataclasses.asdict(self).items()}


@dataclasses.dataclass(frozen=True)
class Mode:
    """A local minimum of the objective: position [°] and cost Σρ (χ² = 2·cost for small residuals)."""

    lat_deg: float
    lon_deg: float
    cost: float

    def to_dict(self) -> dict[str, float]:
        return {"lat": float(self.lat_deg), "lon": float(self.lon_deg), "cost": float(self.cost)}


@dataclasses.dataclass(frozen=True)
class Geolocation:
    """What the solver found.

    Attributes
    ----------
    lat_deg, lon_deg : float
        Best position [°] (lon in [−180, 180)).
    cost : float
        Robust cost Σρ(zᵢ) at the best position (≈ χ²/2), zᵢ in units of the
        sigmas inflated by max(1, s) (see ``chi2_reduced``).
    chi2_reduced : float
        Robust reduced χ²: s² with s = 1.4826·MAD(zᵢ)·√(n/(n−2)) (≈ 1 when the
        sigmas are right, unmoved by a few outliers).
    cov_deg2 : numpy.ndarray [2, 2]
        Covariance of (lat, lon) [°²], see ``covariance_scaling``.
    ellipse : Ellipse
        ``cov_deg2`` on the ground [km].
    crlb_deg2 : numpy.ndarray [2, 2]
        Cramér–Rao bound for the given times and sigmas at the solution [°²].
    crlb_ellipse : Ellipse
        The bound on the ground [km].
    residuals_deg : numpy.ndarray [N]
        Observed − modelled elevation at the solution [°] (NaN for unused samples).
    weights : numpy.ndarray [N]
        IRLS weight of each sample in [0, 1] (0 for unused samples).
    modes : tuple of Mode
        Distinct basins found, best first.
    second : Mode or None
        The second-best distinct basin.
    ambiguous : bool
        The second mode is not distinguishable from the best at 3σ.
    ill_posed : bool
        See ``reasons``.
    reasons : tuple of str
        Why the problem is ill-posed (too few samples, too short a span, a
        singular information matrix, no convergence, outside the region).
    converged : bool
        optimistix reported success for the best mode.
    n_samples : int
        Samples used.
    span_h : float
        Time span of the used samples [h].
    covariance_scaling : str
        ``'auto'`` (sigmas × Birge ratio max(1, s²), see chi2_reduced), ``'sigma'`` or ``'residuals'``.
    loss : str
        The robust loss.
    bias_deg, bias_sigma_deg : float
        With ``bias_model='cot'``: the fitted β [°] of the bias β·cot(e) and
        its 1-σ; NaN otherwise. ``cov_deg2`` and ``crlb_deg2`` are then the
        (lat, lon) marginals of the 3-parameter problem.
    """

    lat_deg: float
    lon_deg: float
    cost: float
    chi2_reduced: float
    cov_deg2: np.ndarray
    ellipse: Ellipse
    crlb_deg2: np.ndarray
    crlb_ellipse: Ellipse
    residuals_deg: np.ndarray
    weights: np.ndarray
    modes: tuple[Mode, ...]
    second: Mode | None
    ambiguous: bool
    ill_posed: bool
    reasons: tuple[str, ...]
    converged: bool
    n_samples: int
    span_h: float
    covariance_scaling: str
    loss: str
    bias_deg: float = float("nan")
    bias_sigma_deg: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "lat": float(self.lat_deg), "lon": float(self.lon_deg), "cost": float(self.cost),
            "chi2_reduced": float(self.chi2_reduced),
            "cov_latlon_deg2": np.asarray(self.cov_deg2, float).tolist(),
            **self.ellipse.to_dict(),
            "crlb": self.crlb_ellipse.to_dict(),
            "modes": [m.to_dict() for m in self.modes],
            "second": None if self.second is None else self.second.to_dict(),
            "ambiguous": bool(self.ambiguous), "ill_posed": bool(self.ill_posed),
            "reasons": list(self.reasons), "converged": bool(self.converged),
            "n_samples": int(self.n_samples), "span_h": float(self.span_h),
            "covariance_scaling": self.covariance_scaling, "loss": self.loss,
            "bias_deg": None if not math.isfinite(self.bias_deg) else float(self.bias_deg),
            "bias_sigma_deg": None if not math.isfinite(self.bias_sigma_deg) else float(self.bias_sigma_deg),
            "residuals_deg": [None if not np.isfinite(r) else float(r) for r in self.residuals_deg],
        }




def _inv2(a: np.ndarray) -> np.ndarray:
    """Inverse of a (2x2 or 3x3) information matrix; NaN where it is singular (cond > 1e12)."""
    ev = np.linalg.eigvalsh(a)
    if not np.all(np.isfinite(ev)) or ev[0] <= 1e-12 * max(ev[-1], 1e-300):
        return np.full(a.shape, np.nan)
    c = np.linalg.inv(a)
    return 0.5 * (c + c.T)


@functools.lru_cache(maxsize=1)
def _ellipse_kernel():
    from physics.geodesy import ellipse_km

    # Jitted: eagerly, its dozen small jnp ops cost ~3 ms per call on CPU
    # (validation is skipped on tracers; _ellipses checks finiteness itself).
    return jax.jit(ellipse_km)


def _ellipses(lat: Real, *covs: np.ndarray) -> list[Ellipse]:
    """1-σ ellipses on the ground for 2x2 (lat, lon) covariances [°²] (NaN ellipse for a NaN covariance)."""
    stack = np.stack(covs)
    finite = np.all(np.isfinite(stack), axis=(1, 2))
    safe = np.where(finite[:, None, None], stack, np.eye(2))
    with jax.enable_x64(True):
        out = np.stack([np.asarray(v, dtype=float) for v in _ellipse_kernel()(float(lat), safe)], axis=-1)
    return [Ellipse(*(float(v) for v in row)) if ok else Ellipse(*(float("nan"),) * 5)
            for row, ok in zip(out, finite)]


def _result(o: dict, prepared, n_input: Integral, covariance_scaling: str, loss: str, region) -> Geolocation:
    n, span_h = prepared[4], prepared[5]
    keep = np.asarray(o["keep"], bool)
    y = np.asarray(o["y"])
    modes = tuple(Mode(float(y[i, 0]), float(y[i, 1]), float(o["cost"][i])) for i in np.nonzero(keep)[0])
    best = modes[0]
    s_hat = float(o["noise_scale"])
    chi2 = s_hat**2
    cov_sigma = _inv2(np.asarray(o["info_w"]))
    factor = {"sigma": 1.0, "residuals": chi2, "auto": max(1.0, chi2)}[covariance_scaling]
    cov_full = cov_sigma * factor
    crlb_full = _inv2(np.asarray(o["info"]))
    # With a bias term the (lat, lon) block is the marginal over β.
    cov, crlb = cov_full[:2, :2], crlb_full[:2, :2]
    bias = float(y[0, 2]) if y.shape[1] > 2 else float("nan")
    bias_sigma = float(np.sqrt(cov_full[2, 2])) if y.shape[1] > 2 else float("nan")
    ellipse, crlb_ellipse = _ellipses(best.lat_deg, cov, crlb)
    second = modes[1] if len(modes) > 1 else None
    # Costs are already in units of the inflated sigmas (σ·max(1, s)).
    ambiguous = second is not None and 2.0 * (second.cost - best.cost) < AMBIGUITY_DCHI2
    reasons = []
    if n < MIN_SAMPLES:
        reasons.append(f"only {n} samples (< {MIN_SAMPLES})")
    if span_h < MIN_SPAN_H:
        reasons.append(f"time span {span_h:.2f} h (< {MIN_SPAN_H:g} h)")
    if not np.all(np.isfinite(cov)):
        reasons.append("information matrix singular: position not determined by these samples")
    if not bool(o["ok"][0]):
        reasons.append("Levenberg-Marquardt did not report convergence")
    if region is not None and not bool(o["inside"][0]):
        reasons.append("no minimum inside the prior region")
    res = np.asarray(o["residuals"])[: n_input]
    w = np.asarray(o["weights"])[: n_input]
    return Geolocation(
        lat_deg=best.lat_deg, lon_deg=best.lon_deg, cost=best.cost, chi2_reduced=chi2,
        cov_deg2=cov, ellipse=ellipse, crlb_deg2=crlb, crlb_ellipse=crlb_ellipse, residuals_deg=res, weights=w, modes=modes,
        second=second, ambiguous=bool(ambiguous), ill_posed=bool(reasons), reasons=tuple(reasons),
        converged=bool(o["ok"][0]), n_samples=n, span_h=span_h, covariance_scaling=covariance_scaling,
        loss=loss, bias_deg=bias, bias_sigma_deg=bias_sigma)
