"""An error ellipse that stays honest when the elevation model does not fit.

The solver's covariance Σ assumes independent elevation errors of the stated
sigmas (inflated by the Birge ratio when the scatter is larger). Under model
mismatch that is too optimistic in two ways that no residual fully shows,
and the errors are heavier-tailed than a Gaussian: most days land within the
solver's ellipse scaled by a modest factor, a few land far outside it. The
calibrated uncertainty is built in four steps, all in local (north, east)
kilometres at the estimate:

1. **Serial correlation.** With residuals that behave like an AR(1) series
   of lag-1 correlation ρ, the variance of a least-squares estimate grows by
   b = (1 + ρ) / (1 − ρ) (the effective sample size n·(1 − ρ)/(1 + ρ),
   Bartlett [1]_); ρ is estimated from the solution's residuals and b capped
   so that never fewer than three effective samples remain.
2. **A model-mismatch floor.** A bias shared by the whole day (the
   elevation model's error at this water and sky, or a wrong basin of the
   solver) moves the position by an amount that does not shrink with the
   frame noise. It enters as C = b·J Σ Jᵀ + s²·I, with J the local
   km-per-degree Jacobian and s [km] the floor, added in quadrature in
   every direction. A floor far above the solver's axes turns the ellipses
   into circles whose radii are quantiles of the error distance.
3. **Per-level conformal radii.** The truth's Mahalanobis radius under C,
   d = √(eᵀ C⁻¹ e), is the conformity score of split conformal prediction
   (Vovk, Gammerman & Shafer [2]_; Angelopoulos & Bates [3]_). On the
   development sequences, the radius r_p is the ⌈(n + 1)·p⌉-th smallest
   score for p = 39.3 % and 86.5 % (a 2-D Gaussian's 1σ and 2σ contents,
   1 − e^(−1/2) and 1 − e^(−2)). The ellipse reported as "1σ" is
   {x : xᵀ C⁻¹ x ≤ r₁²} and the "2σ" ellipse the one of radius r₂: each is
   labelled by its coverage, not by a Gaussian multiple, so heavy tails
   (r₂ / r₁ > 2) are honoured at both levels at once, which no single
   factor can do. For exchangeable sequences split conformal radii cover at
   least p (and less than p + 1/(n + 1)); across worlds that differ from the
   development ones it is an approximation, measured by ``bench/coverage.py``.
4. **Per group of the mismatch flag (Mondrian).** Flagged estimates
   (below) err differently, so each group gets its own floor and radii,
   chosen on its own development sequences and applied by the estimate's
   flag (no truth needed): a Mondrian conformal predictor ([2]_ ch. 4),
   covering each group rather than only a mix of worlds on average. With
   under :data:`MIN_GROUP` development sequences in a group, one set serves both.
5. **A blend across the flag's thresholds.** The thresholds are round
   numbers, not boundaries the data draw: an estimate just below them errs
   like one just above. The mismatch score u = max(log χ²ᵣ / log χ²₀,
   ρ / ρ₀) (thresholds χ²₀, ρ₀; u > 1 is the flag) sets a weight
   w = clip((u − 1) / h + 1/2, 0, 1) over a band of width
   h = :data:`MISMATCH_BAND`, and each reported ellipse is
   (1 − w)·r²·C of the unflagged group + w·r²·C of the flagged group
   (a positive-definite mix, the same at both levels). Outside the band it
   is exactly the group's ellipse; across it the ellipse grows
   continuously with u instead of jumping.

The constants are chosen on the development worlds only, by
:func:`inversion.ellipse_choice.choose_calibration` (the floor whose
conformal 2σ ellipses have the smallest mean log area).

The constants are stored per method (:data:`CALIBRATIONS`): the robust and
the single-scattering fits err differently; a method without constants of
its own uses the default's and says so (``calibration_method``).

An estimate is flagged ``model_mismatch`` when its residuals say the model
does not describe the data: a robust reduced χ² far above 1 or strongly
serially correlated residuals. The flag cannot see a wrong basin that fits
the curve well (small residuals, a position thousands of km off); the
solver's ``ambiguous`` and ``second_mode`` speak to that, and the floor and
2σ radius absorb it in the coverage.

References
----------
.. [1] Bartlett, M. S., "Some aspects of the time-correlation problem in
   regard to tests of significance", J. R. Stat. Soc. 98, 536-543 (1935).
.. [2] Vovk, V., Gammerman, A. & Shafer, G., *Algorithmic Learning in a
   Random World*, Springer (2005), ch. 2 and 4 (inductive and Mondrian conformal prediction).
.. [3] Angelopoulos, A. N. & Bates, S., "A Gentle Introduction to Conformal
   Prediction and Distribution-Free Uncertainty Quantification",
   arXiv:2107.07511 (2021), §1-2.
.. [4] Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from inversion.geolocation_result import Ellipse, Geolocation, _ellipses

__all__ = ["CALIBRATIONS", "COVERAGE_LEVELS", "DEFAULT_CALIBRATION_METHOD", "MIN_GROUP", "MISMATCH_BAND",
           "MISMATCH_CHI2", "MISMATCH_LAG1", "CalibratedEllipse", "EllipseCalibration", "calibrate_geolocation",
           "coverage_radii", "ground_covariance_km2", "local_north_east_km", "mismatch_score", "mismatch_weight",
           "residual_lag1"]

#: Probability content of a 2-D Gaussian's 1σ and 2σ ellipses: 1 − e^(−r²/2) for r = 1, 2.
COVERAGE_LEVELS = (1.0 - math.exp(-0.5), 1.0 - math.exp(-2.0))
#: Robust reduced χ² above which the residual scatter says the sigmas (or the model) are wrong.
MISMATCH_CHI2 = 9.0
#: Lag-1 residual correlation above which the residuals are systematic rather than noise.
MISMATCH_LAG1 = 0.6
#: Width h of the blend of the groups' ellipses (step 5): u in [5/6, 7/6], lag-1 0.5-0.7 or reduced χ² 6.2-13.
MISMATCH_BAND = 1.0 / 3.0
#: The serial-correlation inflation keeps at least this many effective samples.
MIN_EFFECTIVE_SAMPLES = 3.0
#: Fewest development sequences per group of the flag for constants of their own (step 4).
MIN_GROUP = 20


@dataclasses.dataclass(frozen=True)
class EllipseCalibration:
    """Constants of the calibrated ellipse of one method, chosen on development worlds.

    Attributes
    ----------
    method : str
        The estimator they were chosen for.
    floor_km : float
        Model-mismatch floor s added in quadrature to every direction [km].
    radius_1sigma, radius_2sigma : float
        Mahalanobis radii (under k²·b·JΣJᵀ + s²I) of the ellipses reported as
        1σ and 2σ [-]; 1 and 2 for a calibrated Gaussian.
    scale : float
        Factor k on the solver's (serial-inflated) ellipse axes [-].
    n_dev : int
        Development sequences they were chosen on (of their group).
    chosen_on : tuple of str
        The development worlds.
    flagged : EllipseCalibration or None
        The constants of estimates flagged ``model_mismatch`` (None: these serve both).
    band : float
        Width h of the blend of the two groups across the flag's thresholds (step 5; 0: the hard flag) [-].
    """

    method: str
    floor_km: float
    radius_1sigma: float
    radius_2sigma: float
    scale: float = 1.0
    n_dev: int = 0
    chosen_on: tuple[str, ...] = ()
    flagged: EllipseCalibration | None = None
    band: float = MISMATCH_BAND

    def for_flag(self, model_mismatch: bool) -> EllipseCalibration:
        return self.flagged if model_mismatch and self.flagged is not None else self   # step 4


#: Per-method constants, chosen by ``bench/coverage.py choose`` on the development worlds only (128 days, two
#: of four with multiple scattering; 2026-12-21; fit code 0302a407976a1cbe, analytic's fits as at f1fefe1d).
_DEV = dict(scale=1.0, chosen_on=("dev_clear", "dev_coastal", "dev_ms_clear", "dev_ms_turbid"))
CALIBRATIONS: dict[str, EllipseCalibration] = {
    "robust": EllipseCalibration(
        "robust", floor_km=0.0, radius_1sigma=0.335453273707987, radius_2sigma=1.8540589209935356, n_dev=101,
        flagged=EllipseCalibration("robust", floor_km=8192.0, radius_1sigma=0.01965782804824593,
                                   radius_2sigma=0.03607692508052768, n_dev=27, **_DEV), **_DEV),
    "analytic": EllipseCalibration(
        "analytic", floor_km=0.0, radius_1sigma=0.26793695102375936, radius_2sigma=2.118278149448479, n_dev=68,
        flagged=EllipseCalibration("analytic", floor_km=0.0, radius_1sigma=1.2472910519202647,
                                   radius_2sigma=3.5964952863612023, n_dev=60, **_DEV), **_DEV),
}
#: The method whose constants apply when none is named (``polargeo locate``'s default).
DEFAULT_CALIBRATION_METHOD = "robust"
_UNSET = object()


@dataclasses.dataclass(frozen=True)
class CalibratedEllipse:
    """The calibrated uncertainty of one estimate.

    Attributes
    ----------
    cov_deg2 : numpy.ndarray [2, 2]
        Covariance of (lat, lon) whose 1-σ ellipse is the reported 1σ ellipse [°²].
    ellipse : Ellipse
        The reported 1σ ellipse on the ground [km] (coverage ``coverage[0]``).
    inflation : float
        Area of the reported 1σ ellipse over the solver's [-] (the geometric
        mean of the two variance factors; b·k² with an explicit factor k).
    residual_lag1 : float
        Lag-1 correlation of the time-ordered residuals (NaN with < 4 residuals).
    model_mismatch : bool
        The residuals say the model does not fit (see ``reasons``).
    reasons : tuple of str
        Why ``model_mismatch`` is set.
    ellipse_2sigma : Ellipse or None
        The reported 2σ ellipse [km]: its semi-axes are the region's (not a
        1-σ ellipse); None without a calibration.
    coverage : tuple of float
        The probability each of (ellipse, ellipse_2sigma) is meant to contain.
    floor_km : float
        Model-mismatch floor included [km] (in the blend band, the weighted
        root-mean-square of the two groups' floors).
    calibration_method : str or None
        Whose constants were applied (None: an explicit factor or none).
    mismatch_score : float
        u of :func:`mismatch_score` (u > 1: ``model_mismatch``) [-].
    mismatch_weight : float
        Weight w of the flagged group's constants in the ellipses [-]
        (0 well below the flag's thresholds, 1 well above; step 5).
    """

    cov_deg2: np.ndarray
    ellipse: Ellipse
    inflation: float
    residual_lag1: float
    model_mismatch: bool
    reasons: tuple[str, ...]
    ellipse_2sigma: Ellipse | None = None
    coverage: tuple[float, float] = COVERAGE_LEVELS
    floor_km: float = 0.0
    calibration_method: str | None = None
    mismatch_score: float = float("nan")
    mismatch_weight: float = float("nan")


def residual_lag1(residuals_deg) -> float:
    """Lag-1 autocorrelation of the finite, time-ordered residuals [-] (NaN with fewer than 4).

    Parameters
    ----------
    residuals_deg : array_like [N]
        Observed − modelled elevation [°], NaN for unused samples (dropped).
    """
    r = np.asarray(residuals_deg, float)
    r = r[np.isfinite(r)]
    if r.size < 4:
        return float("nan")
    r = r - r.mean()
    den = float(np.sum(r * r))
    return float(np.sum(r[1:] * r[:-1]) / den) if den > 0.0 else 0.0


def _serial(geo: Geolocation, rho: float) -> float:
    n = max(int(geo.n_samples), 1)
    b = (1.0 + rho) / (1.0 - rho) if math.isfinite(rho) and 0.0 < rho < 1.0 else 1.0
    return float(min(b, max(1.0, n / MIN_EFFECTIVE_SAMPLES)))


def _jacobians(lat_deg) -> np.ndarray:
    """diag(km/° north, km/° east) at each latitude [km/°], shape [..., 2, 2] (WGS84 radii of curvature)."""
    from physics.geodesy import km_per_degree

    lat = np.clip(np.asarray(lat_deg, float), -90.0, 90.0)
    north, east = (np.asarray(v, float) for v in km_per_degree(lat))
    out = np.zeros(lat.shape + (2, 2))
    out[..., 0, 0], out[..., 1, 1] = north, np.maximum(east, 1e-9)
    return out


def _jacobian(lat_deg: float) -> np.ndarray:
    return _jacobians(float(lat_deg))


def local_north_east_km(lat0_deg: float, lon0_deg: float, lat_deg: float, lon_deg: float) -> list[float]:
    """(north, east) offset of (lat, lon) from (lat0, lon0) [km], linearised at (lat0, lon0)."""
    j = np.diag(_jacobian(lat0_deg))
    d = np.array([lat_deg - lat0_deg, (lon_deg - lon0_deg + 180.0) % 360.0 - 180.0])
    return [float(v) for v in j * d]


def _solver_km2(geos: Sequence[Geolocation], serial: bool = True) -> np.ndarray:
    """b·J Σ Jᵀ of each result [km²], shape [n, 2, 2] (NaN where the solver's covariance is)."""
    j = _jacobians([g.lat_deg for g in geos]).reshape(-1, 2, 2)
    cov = np.stack([np.asarray(g.cov_deg2, float) for g in geos])
    b = np.array([_serial(g, residual_lag1(g.residuals_deg)) if serial else 1.0 for g in geos])
    return b[:, None, None] * (j @ cov @ np.swapaxes(j, -1, -2))


def ground_covariance_km2(geo: Geolocation, floor_km: float = 0.0, *, scale: float = 1.0,
                          serial: bool = True) -> np.ndarray:
    """k²·b·J Σ Jᵀ + s²·I: the solver covariance in local (north, east) km², calibrated [km²]."""
    return float(scale) ** 2 * _solver_km2([geo], serial)[0] + float(floor_km) ** 2 * np.eye(2)


def _radii_and_logdet(base_km2: np.ndarray, errs: np.ndarray, scale, floor_km) -> tuple[np.ndarray, np.ndarray]:
    """Mahalanobis radii [-] and log det [log km⁴] of k²·B + s²·I (closed-form 2×2), broadcast over k, s."""
    k2, s2 = np.asarray(scale, float)[..., None] ** 2, np.asarray(floor_km, float)[..., None] ** 2
    a = k2 * base_km2[:, 0, 0] + s2
    d = k2 * base_km2[:, 1, 1] + s2
    c = k2 * base_km2[:, 0, 1]
    det = a * d - c * c
    n, e = errs[:, 0], errs[:, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        q = (d * n * n - 2 * c * n * e + a * e * e) / det
        ok = np.isfinite(q) & (det > 0) & (q >= 0)
        radius = np.where(ok, np.sqrt(np.where(ok, q, 0.0)), np.inf)
        return radius, np.where(ok, np.log(np.where(ok, det, 1.0)), np.nan)


def _calibration(method: str | None) -> tuple[str, EllipseCalibration]:
    name = method if method in CALIBRATIONS else DEFAULT_CALIBRATION_METHOD
    return name, CALIBRATIONS[name]


def mismatch_score(geo: Geolocation, rho: float | None = None) -> float:
    """The model-mismatch score u = max(log χ²ᵣ / log χ²₀, ρ / ρ₀) [-]; u > 1 is the ``model_mismatch`` flag.

    Parameters
    ----------
    geo : Geolocation
        The solver result (its robust reduced χ² and residuals).
    rho : float, optional
        Lag-1 correlation of its residuals (computed when omitted).
    """
    rho = residual_lag1(geo.residuals_deg) if rho is None else rho
    chi2 = float(geo.chi2_reduced)
    u_chi2 = math.log(chi2) / math.log(MISMATCH_CHI2) if math.isfinite(chi2) and chi2 > 0.0 else -math.inf
    u_rho = rho / MISMATCH_LAG1 if math.isfinite(rho) else -math.inf
    return float(max(u_chi2, u_rho))


def mismatch_weight(score: float, band: float = MISMATCH_BAND) -> float:
    """Weight w of the flagged group's ellipse at mismatch score u: clip((u − 1)/h + 1/2, 0, 1) [-] (step 5)."""
    if not math.isfinite(score):
        return 0.0 if score < 0 else 1.0
    if band <= 0.0:
        return float(score > 1.0)
    return float(min(max((score - 1.0) / band + 0.5, 0.0), 1.0))


def _blend(geo: Geolocation, cal: EllipseCalibration, w: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """C, r₁²·C and r₂²·C blended between the groups with weight w (step 5) [km²], and the floor [km]."""
    parts = [(1.0 - w, cal.for_flag(False)), (w, cal.for_flag(True))] if cal.flagged is not None else [(1.0, cal)]
    out = [np.zeros((2, 2)) for _ in range(3)]
    for wt, c in parts:
        if wt > 0.0:
            c_km = ground_covariance_km2(geo, c.floor_km, scale=c.scale)
            for k, r in enumerate((1.0, c.radius_1sigma, c.radius_2sigma)):
                out[k] = out[k] + wt * r * r * c_km
    return out[0], out[1], out[2], math.sqrt(sum(wt * c.floor_km ** 2 for wt, c in parts))


def coverage_radii(geo: Geolocation, err_ne_km, *, method: str | None = None, raw: bool = False,
                   calibration: EllipseCalibration | None = None) -> tuple[float, float, float]:
    """Where the truth lies relative to the reported ellipses: (d, q₁, q₂).

    ``d`` is the truth's Mahalanobis radius under C = k²·b·JΣJᵀ + s²I (in the
    blend band, under the blended C), q₁ and q₂ its radii under the
    reported 1σ and 2σ regions (outside the band d / r₁ and d / r₂); ≤ 1
    means inside. ``raw`` scores the solver's own ellipse (no serial
    factor, no floor, radii 1 and 2).
    """
    errs = np.asarray(err_ne_km, float)[None]
    if raw:
        d = float(_radii_and_logdet(_solver_km2([geo], serial=False), errs, 1.0, 0.0)[0][0])
        return d, d, d / 2.0
    cal = calibration if calibration is not None else _calibration(method)[1]
    mats = _blend(geo, cal, mismatch_weight(mismatch_score(geo), cal.band))[:3]
    d, q1, q2 = (float(_radii_and_logdet(m[None], errs, 1.0, 0.0)[0][0]) for m in mats)
    return d, q1, q2


def _mismatch(geo: Geolocation, rho: float) -> tuple[str, ...]:
    reasons = []
    if math.isfinite(geo.chi2_reduced) and geo.chi2_reduced > MISMATCH_CHI2:
        reasons.append(f"residual scatter {math.sqrt(geo.chi2_reduced):.1f}x the frame sigmas")
    if math.isfinite(rho) and rho > MISMATCH_LAG1:
        reasons.append(f"systematic residuals (lag-1 correlation {rho:.2f})")
    return tuple(reasons)


def calibrate_geolocation(geo: Geolocation, factor: float | None = _UNSET, *, method: str | None = None,
                          calibration: EllipseCalibration | None = None) -> CalibratedEllipse:
    """The calibrated ellipses and mismatch flag of a solver result.

    Parameters
    ----------
    geo : Geolocation
        What :func:`inversion.geolocate` returned.
    factor : float or None, optional
        Omitted: the calibration of ``method`` (floor and conformal radii).
        A number k: the former single-factor model, variance × b·k², no
        floor. None: the solver's covariance unchanged. The flag is always
        computed.
    method : str, optional
        The estimator that produced ``geo`` (default
        :data:`DEFAULT_CALIBRATION_METHOD`; a method without constants of its
        own gets the default's).
    calibration : EllipseCalibration, optional
        Explicit constants (overrides ``method``).
    """
    rho = residual_lag1(geo.residuals_deg)
    reasons, u = _mismatch(geo, rho), mismatch_score(geo, rho)
    if factor is not _UNSET:
        inflation = 1.0 if factor is None else _serial(geo, rho) * float(factor) ** 2
        cov = np.asarray(geo.cov_deg2, float) * inflation
        ellipse = _ellipses(geo.lat_deg, cov)[0] if inflation != 1.0 else geo.ellipse
        return CalibratedEllipse(cov_deg2=cov, ellipse=ellipse, inflation=float(inflation), residual_lag1=rho,
                                 model_mismatch=bool(reasons), reasons=reasons, mismatch_score=u)
    name, cal = (calibration.method, calibration) if calibration is not None else _calibration(method)
    w = mismatch_weight(u, cal.band) if cal.flagged is not None else float(bool(reasons))
    jinv = np.linalg.inv(_jacobian(geo.lat_deg))
    _, m1, m2, floor = _blend(geo, cal, w)
    cov1, cov2 = (jinv @ m @ jinv.T for m in (m1, m2))
    e1, e2 = _ellipses(geo.lat_deg, cov1, cov2)
    with np.errstate(invalid="ignore", divide="ignore"):
        inflation = float(np.sqrt(np.linalg.det(cov1) / np.linalg.det(np.asarray(geo.cov_deg2, float))))
    return CalibratedEllipse(cov_deg2=cov1, ellipse=e1, inflation=inflation,
                             residual_lag1=rho, model_mismatch=bool(reasons), reasons=reasons, ellipse_2sigma=e2,
                             floor_km=floor, calibration_method=name, mismatch_score=u, mismatch_weight=w)
