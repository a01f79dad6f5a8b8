"""The calibrated ellipse (inversion.ellipse_calibration): serial correlation, floor, conformal radii, mismatch flag."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from inversion.ellipse_calibration import (CALIBRATIONS, COVERAGE_LEVELS, DEFAULT_CALIBRATION_METHOD,
                                           MIN_EFFECTIVE_SAMPLES, MIN_GROUP, MISMATCH_BAND, MISMATCH_CHI2, MISMATCH_LAG1,
                                           EllipseCalibration, _jacobian, calibrate_geolocation, coverage_radii,
                                           mismatch_score, mismatch_weight, residual_lag1)
from inversion.ellipse_choice import FLOOR_GRID_KM, choose_calibration, conformal_quantile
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


# ---------------------------------------------------------------- floor and per-level conformal radii

def _population(n, rng, *, tail=0.0, bias_km=0.0):
    """n solver results with random ellipses and the truth drawn around each, in (north, east) km.

    Errors are N(0, C) (C the solver's ground covariance); with ``tail`` a
    share of them is 4x wider, and ``bias_km`` adds an error of that size in a
    random direction that no ellipse knows about (a model-mismatch floor).
    """
    geos, errs = [], []
    for _ in range(n):
        lat = float(rng.uniform(-60, 60))
        a, b = rng.uniform(20, 200, 2)                                  # 1-σ axes [km]
        t = rng.uniform(0, np.pi)
        rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
        c_km = rot @ np.diag([a * a, b * b]) @ rot.T
        j_inv = np.linalg.inv(_jacobian(lat))
        g = dataclasses.replace(_geo([1.0, -1.0] * 8, cov=j_inv @ c_km @ j_inv.T), lat_deg=lat)
        e = np.linalg.cholesky(c_km) @ rng.normal(size=2) * (4.0 if rng.uniform() < tail else 1.0)
        phi = rng.uniform(0, 2 * np.pi)
        errs.append(e + bias_km * rng.normal() * np.array([np.cos(phi), np.sin(phi)]))
        geos.append(g)
    return geos, np.array(errs)


def _covered(geos, errs, cal):
    r = np.array([coverage_radii(g, e, calibration=cal)[1:] for g, e in zip(geos, errs)])
    return np.mean(r <= 1.0, axis=0)


def test_conformal_quantile_is_the_finite_sample_order_statistic():
    s = np.arange(1.0, 11.0)                        # n = 10: ⌈11·0.5⌉ = 6th smallest
    assert conformal_quantile(s[::-1], 0.5) == 6.0
    assert conformal_quantile(s, 0.95) == np.inf    # ⌈11·0.95⌉ = 11 > n: no finite radius
    assert conformal_quantile(s, 0.0) == np.inf or conformal_quantile(s, 0.01) == 1.0


def test_the_chosen_radii_reproduce_their_levels_on_the_development_data():
    geos, errs = _population(40, np.random.default_rng(1), tail=0.2, bias_km=60.0)
    cal = choose_calibration(geos, errs, method="test")
    assert cal.n_dev == 40 and cal.floor_km in FLOOR_GRID_KM
    c1, c2 = _covered(geos, errs, cal)
    # Exactly ⌈(n+1)p⌉ / n of the development scores are at or below the radius of level p.
    for c, p in zip((c1, c2), COVERAGE_LEVELS):
        assert c == pytest.approx(np.ceil(41 * p) / 40)


def test_a_gaussian_estimator_gets_nominal_radii_and_coverage_through_the_same_code():
    rng = np.random.default_rng(2)
    dev, dev_e = _population(1500, rng)
    cal = choose_calibration(dev, dev_e, method="gauss")
    # No floor to speak of (20-200 km axes), radii of a 2-D Gaussian √(−2 ln(1 − p)) = 1 and 2;
    # binomial noise at n = 1500 is ~1 %.
    assert cal.floor_km <= 16.0 and cal.scale == 1.0
    assert cal.radius_1sigma == pytest.approx(1.0, abs=0.06) and cal.radius_2sigma == pytest.approx(2.0, abs=0.12)
    test, test_e = _population(1500, rng)
    c1, c2 = _covered(test, test_e, cal)
    assert abs(c1 - COVERAGE_LEVELS[0]) < 0.05 and abs(c2 - COVERAGE_LEVELS[1]) < 0.04
    # The reported ellipse is the region scored: a truth on the 1σ ellipse's boundary has radius r1 / r1 = 1.
    g = test[0]
    out = calibrate_geolocation(g, calibration=cal)
    j = _jacobian(g.lat_deg)
    c1_km = j @ out.cov_deg2 @ j.T
    w, v = np.linalg.eigh(c1_km)
    edge = v[:, 1] * np.sqrt(w[1])
    assert coverage_radii(g, edge, calibration=cal)[1] == pytest.approx(1.0, rel=1e-6)
    assert out.ellipse_2sigma.semi_major_km / out.ellipse.semi_major_km == pytest.approx(
        cal.radius_2sigma / cal.radius_1sigma, rel=1e-6)


def test_heavy_tails_need_both_levels_which_a_single_factor_cannot_meet():
    rng = np.random.default_rng(3)
    dev, dev_e = _population(400, rng, tail=0.25, bias_km=80.0)
    test, test_e = _population(400, rng, tail=0.25, bias_km=80.0)
    cal = choose_calibration(dev, dev_e, method="heavy")
    c1, c2 = _covered(test, test_e, cal)
    assert abs(c1 - COVERAGE_LEVELS[0]) < 0.06 and abs(c2 - COVERAGE_LEVELS[1]) < 0.05
    # One factor k (radii k and 2k, no floor) set to cover 86.5 % at 2σ over-covers at 1σ.
    d = np.array([coverage_radii(g, e, raw=True)[0] for g, e in zip(dev, dev_e)])
    k = conformal_quantile(d, COVERAGE_LEVELS[1]) / 2.0
    single = EllipseCalibration("k", floor_km=0.0, radius_1sigma=k, radius_2sigma=2 * k)
    s1, _ = _covered(test, test_e, single)
    assert s1 - COVERAGE_LEVELS[0] > 0.10


def test_every_analytic_family_method_has_constants_and_others_fall_back_visibly():
    g = _geo([1.0, -1.0] * 8)
    assert {"robust", "analytic"} <= set(CALIBRATIONS)
    for m, cal in CALIBRATIONS.items():
        assert cal.method == m and cal.radius_2sigma > cal.radius_1sigma > 0 and cal.floor_km >= 0
        assert set(cal.chosen_on) == {"dev_clear", "dev_coastal", "dev_ms_clear", "dev_ms_turbid"}
    default = calibrate_geolocation(g)
    assert default.calibration_method == DEFAULT_CALIBRATION_METHOD
    assert np.allclose(default.cov_deg2, calibrate_geolocation(g, method=DEFAULT_CALIBRATION_METHOD).cov_deg2)
    other = calibrate_geolocation(g, method="fused")
    assert other.calibration_method == DEFAULT_CALIBRATION_METHOD
    assert calibrate_geolocation(g, method="analytic").calibration_method == "analytic"


def _flagged_mix(rng, n_plain, n_flagged, widen=5.0):
    """Unflagged estimates with Gaussian errors and flagged ones (χ² 25) whose errors are ``widen`` x wider."""
    plain, plain_e = _population(n_plain, rng)
    bad, bad_e = _population(n_flagged, rng)
    bad = [dataclasses.replace(g, chi2_reduced=25.0) for g in bad]
    return plain + bad, np.concatenate([plain_e, widen * bad_e]), np.r_[np.zeros(n_plain), np.ones(n_flagged)] > 0


def test_flagged_estimates_get_their_own_radii_and_each_group_is_covered():
    # Mondrian split conformal: coverage holds within each group; pooled radii cover only the mix.
    rng = np.random.default_rng(5)
    dev, dev_e, _ = _flagged_mix(rng, 600, 300)
    test, test_e, flag = _flagged_mix(rng, 600, 300)
    split = choose_calibration(dev, dev_e, method="split")
    pooled = choose_calibration(dev, dev_e, method="pooled", by_flag=False)
    assert pooled.flagged is None and split.flagged is not None and split.flagged.n_dev == 300
    assert split.flagged.radius_2sigma > 3.0 * split.radius_2sigma
    for group in (~flag, flag):
        c1, c2 = _covered([g for g, f in zip(test, group) if f], test_e[group], split)
        assert abs(c1 - COVERAGE_LEVELS[0]) < 0.07 and abs(c2 - COVERAGE_LEVELS[1]) < 0.05
    _, c2_flagged = _covered([g for g, f in zip(test, flag) if f], test_e[flag], pooled)
    assert c2_flagged < COVERAGE_LEVELS[1] - 0.15
    # The reported ellipse follows the estimate's own flag.
    out = calibrate_geolocation(test[-1], calibration=split)
    assert out.model_mismatch and out.floor_km == split.flagged.floor_km
    assert out.ellipse_2sigma.semi_major_km == pytest.approx(calibrate_geolocation(
        test[-1], calibration=split.flagged).ellipse_2sigma.semi_major_km)


def test_too_few_development_sequences_in_a_group_share_one_set_of_constants():
    for n_plain, n_flagged in ((200, MIN_GROUP - 1), (MIN_GROUP - 1, 200)):
        dev, dev_e, _ = _flagged_mix(np.random.default_rng(6), n_plain, n_flagged)
        cal = choose_calibration(dev, dev_e, method="few")
        assert cal.flagged is None and cal.n_dev == n_plain + n_flagged


# ---------------------------------------------------------------- the blend across the flag's thresholds

def test_mismatch_score_is_one_at_either_threshold_and_above_one_exactly_when_flagged():
    # u = max(log χ² / log χ²₀, ρ / ρ₀): closed form at the thresholds themselves.
    assert mismatch_score(_geo([1.0, -1.0] * 8, chi2=MISMATCH_CHI2)) == pytest.approx(1.0)
    assert mismatch_score(_geo([1.0, -1.0] * 8, chi2=3.0)) == pytest.approx(0.5)      # log 3 / log 9
    smooth = np.sin(np.linspace(0, np.pi, 16))
    assert mismatch_score(_geo(smooth)) == pytest.approx(residual_lag1(smooth) / MISMATCH_LAG1)
    for chi2 in (0.5, 8.9, 9.1, 30.0):
        g = _geo([1.0, -1.0] * 8, chi2=chi2)
        assert (mismatch_score(g) > 1.0) == calibrate_geolocation(g).model_mismatch
    assert [mismatch_weight(u) for u in (0.0, 1.0 - MISMATCH_BAND / 2, 1.0, 1.0 + MISMATCH_BAND / 2, 3.0)] == \
        pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0])


def test_the_ellipse_grows_continuously_across_the_flag_and_is_each_groups_outside_the_band():
    cal = CALIBRATIONS["robust"]
    plain = dataclasses.replace(cal, flagged=None)
    small = ((1e-4, 0.0), (0.0, 2e-4))                    # a solver ellipse of ~1-2 km, as on a clear day

    def semi(chi2, c=cal):
        g = _geo([1.0, -1.0] * 8, chi2=chi2, cov=small)
        return calibrate_geolocation(g, calibration=c).ellipse_2sigma.semi_major_km

    below, above = MISMATCH_CHI2 * (1 - 1e-9), MISMATCH_CHI2 * (1 + 1e-9)
    # The groups' own ellipses differ severalfold at the threshold (the old jump); the blend does not jump.
    assert semi(above, cal.flagged) > 3.0 * semi(below, plain)
    hard = dataclasses.replace(cal, band=0.0)
    assert semi(above, hard) == pytest.approx(semi(above, cal.flagged)) and semi(below, hard) == semi(below, plain)
    assert semi(above) == pytest.approx(semi(below), rel=1e-6)
    chi2s = MISMATCH_CHI2 ** np.linspace(1 - MISMATCH_BAND, 1 + MISMATCH_BAND, 41)
    axes = np.array([semi(c) for c in chi2s])
    assert np.all(np.diff(axes) >= -1e-9) and axes[-1] > 3.0 * axes[0]
    # Outside the band, exactly the group's ellipse (as per-flag constants gave before the blend).
    assert semi(4.0) == pytest.approx(semi(4.0, plain), rel=1e-12)
    assert semi(20.0) == pytest.approx(semi(20.0, cal.flagged), rel=1e-12)
    # At the threshold, the mean of the two groups' regions; coverage_radii reads the same region.
    g = _geo([1.0, -1.0] * 8, chi2=MISMATCH_CHI2, cov=small)
    out = calibrate_geolocation(g, calibration=cal)
    halves = [calibrate_geolocation(g, calibration=c).cov_deg2 for c in (plain, cal.flagged)]
    assert out.mismatch_weight == pytest.approx(0.5) and np.allclose(out.cov_deg2, 0.5 * (halves[0] + halves[1]))
    j = _jacobian(g.lat_deg)
    axis = np.linalg.eigh(j @ out.cov_deg2 @ j.T)
    edge = axis.eigenvectors[:, 1] * np.sqrt(axis.eigenvalues[1])      # on the reported 1σ ellipse
    assert coverage_radii(g, edge, calibration=cal)[1] == pytest.approx(1.0, rel=1e-6)
