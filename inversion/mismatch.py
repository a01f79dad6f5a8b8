"""Correction of the analytic model's elevation bias (model mismatch).

The single-scattering model fitted to frames with multiple scattering
returns elevations biased low, by degrees at a low sun (docs/design.md),
and a 1° bias moves the position by up to ~150 km. This module
absorbs it with a correction curve learned from renders of the *training*
waters (never the test site's):

    e_true ≈ f(e_fit),   f(e) = Σₖ cₖ·Bₖ,ₙ(e/90°),   c₀ ≤ c₁ ≤ … ≤ cₙ,

a Bernstein polynomial of degree n on [0°, 90°] whose coefficients are
non-decreasing, hence f is monotone (a sufficient condition; Farouki 2012)
— the correction can never reorder two elevations or fold the curve. The
coefficients are fitted by bounded linear least squares
(``scipy.optimize.lsq_linear``) on (true, fitted) pairs, every water
weighted equally, so a water with more renders does not dominate. Outside
the training range of fitted elevations the bias is held at its value at
the edge (no extrapolation). The residual scatter of the pairs around the
curve is kept per bin of fitted elevation and added in quadrature to the
per-frame sigmas, so elevations the analytic fit gets badly (a grazing sun,
where the fitted elevation stops following the true one) weigh less.

Pooling the waters treats water type as a nuisance the correction averages
over, as the paper's synthesizer does (§3.1). Curves for individual waters
are stored beside the pooled one (``per_water``), with each water's median
DoLP contrast (observed / single-scattering DoLP, measured by the frame
fit): :meth:`MismatchCorrection.nearest_water` picks the curve of the
training water a sequence most resembles from its own frames, without being
told its water.

Alternative considered: a bias term absorbed by the solver
(:func:`inversion.geolocate.geolocate` with ``bias_model='cot'``), e_obs =
e(φ, λ, t) + β·cot(e). On a day-long curve β·cot(e) is nearly orthogonal
to (φ, λ) in the linearised Cramér–Rao sense, while a constant offset is
not. It needs no renders but absorbs only the part of the bias with that
shape, and near the horizon, where the fitted elevation stops following the
true one, the shape is wrong; the fitted curve absorbs any monotone shape
but only for waters like the training ones. Both are selectable and the
evaluation reports with and without (docs/evaluation.md has the figures).

A correction serialises to a dict (:meth:`MismatchCorrection.to_dict`,
``format: polargeo.mismatch/1``) with its provenance (waters, renderer,
pair counts); the file itself is written and read by the application layer
(:mod:`polargeo.correction_io`): this package does no file I/O.

References
----------
.. [1] R. T. Farouki, "The Bernstein polynomial basis: A centennial
   retrospective", Computer Aided Geometric Design 29 (2012) 379–419
   (monotone coefficients ⇒ monotone polynomial, §6).
.. [2] P. B. Stark, R. L. Parker, "Bounded-variable least-squares: an
   algorithm and applications", Computational Statistics 10 (1995) 129–141
   (the solver behind ``scipy.optimize.lsq_linear``).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from numbers import Integral, Real
from typing import Any

import numpy as np

from physics.validate import require_range

FORMAT = "polargeo.mismatch/1"


def _bernstein(x, n: int) -> np.ndarray:
    """Bernstein basis Bₖ,ₙ(x), k = 0..n, at x ∈ [0, 1]: [len(x), n+1]."""
    x = np.asarray(x, dtype=float)[..., None]
    k = np.arange(n + 1)
    binom = np.array([math.comb(n, int(i)) for i in k], dtype=float)
    return binom * x**k * (1.0 - x) ** (n - k)


def _bernstein_derivative(x, c):
    """d/dx Σ cₖBₖ,ₙ(x) = n Σ (cₖ₊₁ − cₖ) Bₖ,ₙ₋₁(x)."""
    n = c.size - 1
    if n == 0:
        return np.zeros(np.shape(x))
    return n * _bernstein(x, n - 1) @ np.diff(c)


@dataclasses.dataclass(frozen=True)
class Curve:
    """One monotone correction curve e_true = f(e_fit) [°]."""

    coefficients: tuple[float, ...]
    domain_deg: tuple[float, float]
    residual_sigma_deg: float
    n_pairs: int
    #: Residual scatter as a function of the fitted elevation: knots [°] and
    #: values [°] (linear in between, constant beyond); empty: use residual_sigma_deg.
    sigma_knots_deg: tuple[float, ...] = ()
    sigma_values_deg: tuple[float, ...] = ()

    def __post_init__(self):
        c = np.asarray(self.coefficients, dtype=float)
        if c.ndim != 1 or c.size < 2 or not np.all(np.isfinite(c)):
            raise ValueError("a correction curve needs at least 2 finite Bernstein coefficients")
        if np.any(np.diff(c) < -1e-9):
            raise ValueError("correction coefficients must be non-decreasing (a monotone curve)")
        lo, hi = self.domain_deg
        if not (0.0 <= lo < hi <= 90.0):
            raise ValueError(f"correction domain must satisfy 0 <= lo < hi <= 90 (got {self.domain_deg})")
        if len(self.sigma_knots_deg) != len(self.sigma_values_deg) or np.any(np.diff(self.sigma_knots_deg) <= 0):
            raise ValueError("sigma knots must increase and match the sigma values in number")

    def scatter_deg(self, elevation_fit_deg):
        """Residual scatter of the training pairs around the curve at this fitted elevation [°]."""
        e = np.asarray(elevation_fit_deg, dtype=float)
        if not self.sigma_knots_deg:
            return np.full(e.shape, float(self.residual_sigma_deg))
        return np.interp(e, self.sigma_knots_deg, self.sigma_values_deg)

    def _raw(self, e):
        return _bernstein(np.asarray(e, float) / 90.0, len(self.coefficients) - 1) @ np.asarray(self.coefficients)

    def bias_deg(self, elevation_fit_deg):
        """f(e) − e [°].

        Below the training domain the bias is held at its edge value; above it
        it tapers linearly to 0 at 90°, so a zenith sun stays at 90° and no
        corrected elevation leaves (0°, 90°] (a held bias would push a fitted
        89.5° to 93° with the turbid curve).
        """
        e = np.asarray(elevation_fit_deg, dtype=float)
        lo, hi = self.domain_deg
        ec = np.clip(e, lo, hi)
        b = self._raw(ec) - ec
        taper = np.where(e > hi, np.clip((90.0 - e) / max(90.0 - hi, 1e-9), 0.0, 1.0), 1.0)
        return b * taper

    def __call__(self, elevation_fit_deg):
        """Corrected elevation f(e) [°], kept in [0°, 90°] (NaN stays NaN)."""
        e = np.asarray(elevation_fit_deg, dtype=float)
        return np.clip(e + self.bias_deg(e), 0.0, 90.0)

    def slope(self, elevation_fit_deg):
        """df/de [unitless]: 1 below the domain (constant bias), the taper's slope above it."""
        e = np.asarray(elevation_fit_deg, dtype=float)
        lo, hi = self.domain_deg
        inside = (e >= lo) & (e <= hi)
        d = _bernstein_derivative(np.clip(e, lo, hi) / 90.0, np.asarray(self.coefficients)) / 90.0
        b_hi = float(self._raw(hi) - hi)
        above = 1.0 - b_hi / max(90.0 - hi, 1e-9)
        return np.where(inside, d, np.where(e > hi, above, 1.0))

    def to_dict(self) -> dict[str, Any]:
        return {"basis": "bernstein", "coefficients": [float(c) for c in self.coefficients],
                "domain_deg": [float(v) for v in self.domain_deg],
                "residual_sigma_deg": float(self.residual_sigma_deg), "n_pairs": int(self.n_pairs),
                "sigma_knots_deg": [float(v) for v in self.sigma_knots_deg],
                "sigma_values_deg": [float(v) for v in self.sigma_values_deg]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Curve":
        if d.get("basis", "bernstein") != "bernstein":
            raise ValueError(f"unknown correction basis {d.get('basis')!r}: only 'bernstein'")
        return cls(tuple(float(c) for c in d["coefficients"]), tuple(float(v) for v in d["domain_deg"]),
                   float(d["residual_sigma_deg"]), int(d["n_pairs"]),
                   tuple(float(v) for v in d.get("sigma_knots_deg", ())),
                   tuple(float(v) for v in d.get("sigma_values_deg", ())))


@dataclasses.dataclass(frozen=True)
class MismatchCorrection:
    """A pooled correction curve, optional per-water curves, and where they came from.

    Attributes
    ----------
    pooled : Curve
        Fitted on all training waters, equally weighted.
    per_water : dict of str → Curve
        One curve per training water (for a known test water).
    provenance : dict
        ``waters``, ``excluded``, ``n_pairs``, ``rms_before_deg``,
        ``rms_after_deg``, ``created_utc`` and whatever the caller adds
        (renderer, spp, sites, scene files).
    """

    pooled: Curve
    per_water: dict[str, Curve] = dataclasses.field(default_factory=dict)
    provenance: dict[str, Any] = dataclasses.field(default_factory=dict)

    def curve(self, water: str | None = None) -> Curve:
        """The curve fitted for ``water``; ``None`` means the pooled curve.

        A water left out of the training on purpose (``provenance['excluded']``,
        leave-one-water-out) gets the pooled curve; any other unknown name is an
        error, not a silent fall-back (a typo must not change the answer).
        """
        if water is None or water in (self.provenance.get("excluded") or ()):
            return self.pooled
        if water not in self.per_water:
            known = ", ".join(sorted(self.per_water)) or "none"
            raise ValueError(f"no correction curve for water {water!r} (curves: {known}; "
                             "omit --water for the pooled curve)")
        return self.per_water[water]

    def waters_without_contrast(self) -> list[str]:
        """The per-water curves whose training water has no stored median DoLP contrast.

        :meth:`nearest_water` can choose only among waters with a contrast; a
        correction with none of its curves usable that way (or no per-water
        curves at all) cannot pick a curve from the frames.
        """
        table = self.provenance.get("median_contrast") or {}
        return sorted(w for w in self.per_water if not _finite(table.get(w)))

    def nearest_water(self, contrast) -> str | None:
        """The training water whose median DoLP contrast is closest to ``contrast`` (None if unknown).

        The contrast (observed / single-scattering DoLP, :mod:`inversion.frame_fit`)
        is measured from the frames themselves, so this picks a curve without
        being told the water — the estimator's view of "which training water
        does this look like". None when no curve has a stored contrast or no
        frame a finite one; callers must then refuse rather than fall back
        (:meth:`waters_without_contrast` says which curves lack one).
        """
        table = self.provenance.get("median_contrast") or {}
        table = {w: float(c) for w, c in table.items() if w in self.per_water and _finite(c)}
        vals = np.asarray(contrast, dtype=float)
        vals = vals[np.isfinite(vals)]
        c = float(np.median(vals)) if vals.size else float("nan")
        if not table or not math.isfinite(c):
            return None
        return min(table, key=lambda w: abs(table[w] - c))

    def apply(self, elevation_deg, sigma_deg=None, water: str | None = None):
        """Corrected elevations [°] and sigmas [°].

        σ' = √((f'·σ)² + σ_curve(e)²): the curve's slope carries the frame's
        uncertainty, the training pairs' scatter around the curve at that
        fitted elevation adds to it (so elevations where the analytic fit is
        unreliable, e.g. a grazing sun, weigh less in the solver).
        """
        c = self.curve(water)
        e = np.asarray(elevation_deg, dtype=float)
        out = c(e)
        if sigma_deg is None:
            return out, None
        s = np.broadcast_to(np.asarray(sigma_deg, dtype=float), e.shape)
        return out, np.sqrt((c.slope(e) * s) ** 2 + c.scatter_deg(e) ** 2)

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "pooled": self.pooled.to_dict(),
                "per_water": {k: v.to_dict() for k, v in sorted(self.per_water.items())},
                "provenance": self.provenance}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "MismatchCorrection":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            d = d if isinstance(d, dict) else {}
            raise ValueError(f"not a mismatch correction (format {d.get('format')!r}, expected {FORMAT!r})")
        return cls(Curve.from_dict(d["pooled"]), {k: Curve.from_dict(v) for k, v in d.get("per_water", {}).items()},
                   dict(d.get("provenance", {})))


def _finite(x) -> bool:
    return isinstance(x, Real) and math.isfinite(float(x))


def _fit_curve(e_true, e_fit, weights, degree: int) -> Curve:
    from scipy.optimize import lsq_linear

    n = int(degree)
    basis = _bernstein(e_fit / 90.0, n)                              # [P, n+1]
    # c = T z with z = (c₀, d₁..dₙ), cₖ = c₀ + Σ_{j≤k} dⱼ, dⱼ ≥ 0 ⇒ monotone.
    t = np.tril(np.ones((n + 1, n + 1)))
    sw = np.sqrt(weights)[:, None]
    lb = np.r_[-np.inf, np.zeros(n)]
    sol = lsq_linear(sw * (basis @ t), sw[:, 0] * e_true, bounds=(lb, np.full(n + 1, np.inf)))
    c = t @ sol.x
    c = np.maximum.accumulate(c)  # remove round-off below the bound
    resid = e_true - basis @ c
    sigma = float(np.sqrt(np.sum(weights * resid**2) / np.sum(weights)))
    knots, values = _binned_scatter(e_fit, resid, weights)
    return Curve(tuple(float(v) for v in c), (float(e_fit.min()), float(e_fit.max())), sigma, int(e_fit.size),
                 knots, values)


def _binned_scatter(e_fit, resid, weights, per_bin: int = 6):
    """Weighted RMS residual in bins of fitted elevation (≥ ``per_bin`` pairs each), at the bins' mean elevation."""
    order = np.argsort(e_fit)
    n_bins = max(1, e_fit.size // per_bin)
    knots, values = [], []
    for idx in np.array_split(order, n_bins):
        w = weights[idx]
        knots.append(float(np.sum(w * e_fit[idx]) / np.sum(w)))
        values.append(float(np.sqrt(np.sum(w * resid[idx] ** 2) / np.sum(w))))
    k = np.asarray(knots)
    if np.any(np.diff(k) <= 0):      # ties: fall back to one constant scatter
        return (), ()
    return tuple(knots), tuple(values)


def fit_mismatch_correction(true_elevation_deg, fitted_elevation_deg, water, *, degree: Integral = 4,
                            exclude=(), per_water: bool = True, contrast=None,
                            provenance: dict[str, Any] | None = None) -> MismatchCorrection:
    """Fit the monotone correction e_true = f(e_fit) on training pairs.

    Parameters
    ----------
    true_elevation_deg, fitted_elevation_deg : array_like [P]
        Elevation rendered with and elevation fitted by the analytic frame
        fit [°] (e.g. from Mitsuba renders with multiple scattering).
    water : sequence of str [P]
        Water (type or site) of each pair.
    degree : int
        Bernstein degree (≥ 1; 4 by default).
    exclude : iterable of str
        Waters to leave out (the test site's water: leave-one-site-out).
    contrast : array_like [P], optional
        The frame fit's DoLP contrast of each pair; each water's median is
        stored so :meth:`MismatchCorrection.nearest_water` can pick a curve
        from a sequence's own contrast.
    per_water : bool
        Also fit one curve per remaining water.
    provenance : dict, optional
        Extra provenance (renderer, spp, sites, scene files), stored in the file.

    Raises
    ------
    ValueError
        Mismatched lengths, elevations outside [0°, 90°], fewer pairs than
        degree + 2 after exclusion.
    """
    et = np.asarray(true_elevation_deg, dtype=float).ravel()
    ef = np.asarray(fitted_elevation_deg, dtype=float).ravel()
    wa = np.asarray([str(w) for w in np.atleast_1d(water)])
    if not (et.size == ef.size == wa.size):
        raise ValueError(f"need one true elevation, one fitted elevation and one water per pair "
                         f"(got {et.size}, {ef.size}, {wa.size})")
    if int(degree) < 1:
        raise ValueError(f"degree must be >= 1 (got {degree})")
    co = np.full(et.shape, np.nan) if contrast is None else np.asarray(contrast, dtype=float).ravel()
    if co.size != et.size:
        raise ValueError(f"need one contrast per pair (got {co.size} for {et.size} pairs)")
    ok = np.isfinite(et) & np.isfinite(ef)
    require_range("true_elevation_deg", et[ok], 0.0, 90.0, unit="°")
    require_range("fitted_elevation_deg", ef[ok], 0.0, 90.0, unit="°")
    excluded = sorted({str(x) for x in exclude})
    keep = ok & ~np.isin(wa, excluded)
    et, ef, wa, co = et[keep], ef[keep], wa[keep], co[keep]
    if et.size < int(degree) + 2:
        raise ValueError(f"only {et.size} usable pairs after excluding {excluded}: need at least {int(degree) + 2}")
    waters, counts = np.unique(wa, return_counts=True)
    weights = 1.0 / counts[np.searchsorted(waters, wa)]
    pooled = _fit_curve(et, ef, weights, int(degree))
    curves = {}
    if per_water:
        for w in waters:
            sel = wa == w
            if sel.sum() >= int(degree) + 2:
                curves[str(w)] = _fit_curve(et[sel], ef[sel], np.ones(sel.sum()), int(degree))
    before = float(np.sqrt(np.sum(weights * (et - ef) ** 2) / np.sum(weights)))
    prov = {"waters": [str(w) for w in waters], "excluded": excluded,
            "n_pairs": {str(w): int(c) for w, c in zip(waters, counts)},
            "rms_before_deg": before, "rms_after_deg": pooled.residual_sigma_deg,
            "median_contrast": {str(w): (None if not np.isfinite(co[wa == w]).any()
                                         else float(np.nanmedian(co[wa == w]))) for w in waters},
            "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "method": f"monotone Bernstein degree {int(degree)}, bounded least squares, waters weighted equally"}
    prov.update(provenance or {})
    return MismatchCorrection(pooled, curves, prov)


def identity_correction() -> MismatchCorrection:
    """The correction that changes nothing (f(e) = e), for 'without correction' runs."""
    return MismatchCorrection(Curve((0.0, 90.0), (0.0, 90.0), 0.0, 0), {}, {"method": "identity"})


__all__ = ["Curve", "MismatchCorrection", "fit_mismatch_correction", "identity_correction", "FORMAT"]
