"""The calibrated ellipse: serial-correlation inflation and the model-mismatch flag (inversion.ellipse_calibration)."""

from __future__ import annotations

import dataclasses

import numpy as np

from inversion.ellipse_calibration import (MIN_EFFECTIVE_SAMPLES, MISMATCH_LAG1, calibrate_geolocation,
                                           residual_lag1)
from inversion.geolocation_result import Ellipse, Geolocation


def _geo(residuals, chi2=1.0, cov=((1e-2, 0.0), (0.0, 2e-2))):
    nan = float("nan")
    return Geolocation(lat_deg=10.0, lon_deg=20.0, cost=0.0, chi2_reduced=chi2, cov_deg2=np.array(cov),
                       ellipse=Ellipse(nan, nan, nan, nan, nan), crlb_deg2=np.array(cov),
                       crlb_ellipse=Ellipse(nan, nan, nan, nan, nan), residuals_deg=np.asarray(residuals, float),
                       weights=np.ones(len(residuals)), modes=(), second=None, ambiguous=False, ill_posed=False,
                       reasons=(), converged=True, n_samples=len(residuals), span_h=8.0, covariance_scaling="auto",
                       loss="cauchy")


def test_lag1_of_an_ar1_series_estimates_its_coefficient():
    # AR(1) x_t = φ x_{t-1} + e_t has lag-1 autocorrelation φ (closed form); n = 20000 gives ±0.01.
    rng = np.random.default_rng(0)
    phi, x = 0.7, np.zeros(20000)
    for t in range(1, x.size):
        x[t] = phi * x[t - 1] + rng.normal()
    assert abs(residual_lag1(x) - phi) < 0.02


def test_lag1_ignores_unused_samples_and_needs_four():
    assert np.isnan(residual_lag1([1.0, np.nan, 2.0, 3.0]))
    # Alternating signs: lag-1 correlation -(n-1)/n exactly for a zero-mean ±1 series.
    r = np.array([1.0, -1.0] * 5)
    assert np.isclose(residual_lag1(np.r_[r, np.nan]), -(r.size - 1) / r.size)


def test_white_residuals_leave_the_covariance_alone():
    g = _geo([1.0, -1.0] * 8)
    c = calibrate_geolocation(g, factor=1.0)
    assert c.inflation == 1.0 and np.allclose(c.cov_deg2, g.cov_deg2) and not c.model_mismatch


def test_correlated_residuals_inflate_by_bartlett_and_flag():
    # A smooth residual run: ρ > MISMATCH_LAG1, inflation (1+ρ)/(1-ρ) capped at n / MIN_EFFECTIVE_SAMPLES.
    r = np.sin(np.linspace(0, np.pi, 16))
    g = _geo(r)
    rho = residual_lag1(r)
    c = calibrate_geolocation(g, factor=1.5)
    expected = min((1 + rho) / (1 - rho), 16 / MIN_EFFECTIVE_SAMPLES) * 1.5**2
    assert rho > MISMATCH_LAG1 and np.isclose(c.inflation, expected)
    assert np.allclose(c.cov_deg2, g.cov_deg2 * expected)
    # Axes scale with the square root of the variance factor.
    base = calibrate_geolocation(dataclasses.replace(g, residuals_deg=np.array([1.0, -1.0] * 8)), factor=1.0001)
    assert np.isclose(c.ellipse.semi_major_km / base.ellipse.semi_major_km, np.sqrt(expected / 1.0001**2), rtol=1e-6)
    assert c.model_mismatch and "systematic" in c.reasons[0]


def test_large_scatter_is_flagged():
    c = calibrate_geolocation(_geo([1.0, -1.0] * 8, chi2=25.0))
    assert c.model_mismatch and "5.0x" in c.reasons[0]
