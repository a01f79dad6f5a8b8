"""An error ellipse that stays honest when the elevation model does not fit.

The solver's covariance assumes independent elevation errors of the stated
sigmas (inflated by the Birge ratio when the scatter is larger). Under model
mismatch the errors of neighbouring frames are not independent: the fitted
elevation curve is biased by a smooth function of the sun's elevation, and
the residuals of the solution run in long same-sign stretches. Two
corrections follow:

1. **Serial correlation.** With residuals that behave like an AR(1) series
   of lag-1 correlation ρ, the variance of a least-squares estimate grows by
   (1 + ρ) / (1 − ρ) (the effective sample size n·(1 − ρ)/(1 + ρ)); ρ is
   estimated from the solution's residuals and the factor capped so that
   never fewer than three effective samples remain.
2. **A global factor** k on the ellipse axes for what no residual can show
   (a bias shared by the whole day moves the position without leaving
   residuals). k is chosen once, on development worlds only, by the coverage
   script ``bench/coverage.py choose``; :data:`CALIBRATION_FACTOR` is that
   value.

An estimate is flagged ``model_mismatch`` when its residuals say the model
does not describe the data: a robust reduced χ² far above 1 or strongly
serially correlated residuals.

References
----------
.. [1] Bartlett, M. S., "Some aspects of the time-correlation problem in
   regard to tests of significance", J. R. Stat. Soc. 98, 536-543 (1935).
.. [2] Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery".
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from inversion.geolocation_result import Ellipse, Geolocation, _ellipses

__all__ = ["CALIBRATION_FACTOR", "MISMATCH_CHI2", "MISMATCH_LAG1", "CalibratedEllipse", "calibrate_geolocation",
           "residual_lag1"]

#: Global ellipse-axis factor k, chosen on the development worlds of bench/coverage.py (never the reported ones).
CALIBRATION_FACTOR = 2.0
#: Robust reduced χ² above which the residual scatter says the sigmas (or the model) are wrong.
MISMATCH_CHI2 = 9.0
#: Lag-1 residual correlation above which the residuals are systematic rather than noise.
MISMATCH_LAG1 = 0.6
#: The serial-correlation inflation keeps at least this many effective samples.
MIN_EFFECTIVE_SAMPLES = 3.0


@dataclasses.dataclass(frozen=True)
class CalibratedEllipse:
    """The calibrated uncertainty of one estimate.

    Attributes
    ----------
    cov_deg2 : numpy.ndarray [2, 2]
        Calibrated (lat, lon) covariance [°²].
    ellipse : Ellipse
        Its 1-σ ellipse on the ground [km].
    inflation : float
        Variance factor applied (serial correlation × k²).
    residual_lag1 : float
        Lag-1 correlation of the time-ordered residuals (NaN with < 4 residuals).
    model_mismatch : bool
        The residuals say the model does not fit (see ``reasons``).
    reasons : tuple of str
        Why ``model_mismatch`` is set.
    """

    cov_deg2: np.ndarray
    ellipse: Ellipse
    inflation: float
    residual_lag1: float
    model_mismatch: bool
    reasons: tuple[str, ...]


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
    if den <= 0.0:
        return 0.0
    return float(np.sum(r[1:] * r[:-1]) / den)


def calibrate_geolocation(geo: Geolocation, factor: float | None = CALIBRATION_FACTOR) -> CalibratedEllipse:
    """The calibrated covariance and mismatch flag of a solver result.

    Parameters
    ----------
    geo : Geolocation
        What :func:`inversion.geolocate` returned.
    factor : float or None
        Global axis factor k (default :data:`CALIBRATION_FACTOR`); None
        returns the solver's covariance unchanged (the flag is still computed).
    """
    rho = residual_lag1(geo.residuals_deg)
    n = max(int(geo.n_samples), 1)
    if factor is None:
        inflation = 1.0
    else:
        serial = (1.0 + rho) / (1.0 - rho) if math.isfinite(rho) and 0.0 < rho < 1.0 else 1.0
        serial = min(serial, max(1.0, n / MIN_EFFECTIVE_SAMPLES))
        inflation = float(serial * factor**2)
    cov = np.asarray(geo.cov_deg2, float) * inflation
    ellipse = _ellipses(geo.lat_deg, cov)[0] if inflation != 1.0 else geo.ellipse
    reasons = []
    if math.isfinite(geo.chi2_reduced) and geo.chi2_reduced > MISMATCH_CHI2:
        reasons.append(f"residual scatter {math.sqrt(geo.chi2_reduced):.1f}x the frame sigmas")
    if math.isfinite(rho) and rho > MISMATCH_LAG1:
        reasons.append(f"systematic residuals (lag-1 correlation {rho:.2f})")
    return CalibratedEllipse(cov_deg2=cov, ellipse=ellipse, inflation=inflation, residual_lag1=rho,
                             model_mismatch=bool(reasons), reasons=tuple(reasons))
