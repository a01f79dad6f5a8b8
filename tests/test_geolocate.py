"""The shared geolocation solver (inversion/geolocate.py).

Curves are generated with the fast ephemeris itself (physics/ephemeris.py,
checked against Astropy in its own tests) and, for a few, with the Astropy
reference. Errors are WGS84 geodesic distances (geographiclib, Karney 2013).
"""

from __future__ import annotations

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from inversion.geolocate import crlb_latlon, geolocate, geolocate_batch
from physics.ephemeris import sun_position

WGS84 = Geodesic.WGS84


def geodesic_km(lat1, lon1, lat2, lon2) -> float:
    return WGS84.Inverse(float(lat1), float(lon1), float(lat2), float(lon2))["s12"] / 1e3


def day_samples(lat, lon, day, n=64, part="full", min_elev=0.0, position=sun_position):
    """n evenly spaced UTC times over the daylight arc containing local noon, and the elevations.

    ``part='morning'`` stops at the day's maximum elevation. The day is
    searched at 1-minute resolution within ±12 h of mean solar noon; under
    polar day the whole 24 h window is used.
    """
    noon = np.datetime64(day, "ns") + np.timedelta64(int((12.0 - lon / 15.0) * 3600), "s")
    ts = noon + (np.arange(-720, 720) * 60_000_000_000).astype("timedelta64[ns]")
    e = np.asarray(sun_position(ts, lat, lon)[0])
    up = e > min_elev
    k = int(np.argmax(e))
    lo = hi = k
    while lo > 0 and up[lo - 1]:
        lo -= 1
    while hi < e.size - 1 and up[hi + 1]:
        hi += 1
    if part == "morning":
        hi = k
    span = (ts[hi] - ts[lo]).astype("int64")
    t = ts[lo] + (span * np.linspace(0.0, 1.0, n)).astype("int64").astype("timedelta64[ns]")
    return t, np.asarray(position(t, lat, lon)[0], dtype=float)


def random_cases(rng, m):
    """Places uniform by area (|lat| ≤ 60°) on random days 2000–2040, plus high latitudes in summer."""
    n_high = m // 5
    lat = np.degrees(np.arcsin(rng.uniform(-np.sin(np.radians(60)), np.sin(np.radians(60)), m - n_high)))
    lat_high = rng.uniform(60.0, 78.0, n_high) * rng.choice([-1.0, 1.0], n_high)
    lats = np.concatenate([lat, lat_high])
    lons = rng.uniform(-180.0, 180.0, m)
    days = np.datetime64("2000-01-01") + rng.integers(0, 40 * 365, m).astype("timedelta64[D]")
    # High-latitude cases in their hemisphere's summer (days of year 140–200 north, 320–20 south).
    base = np.array([np.datetime64(f"{y}-01-01") for y in rng.integers(2000, 2040, n_high)])
    doy = np.where(lat_high > 0, rng.integers(140, 200, n_high), (rng.integers(320, 385, n_high) % 365))
    days[m - n_high:] = base + doy.astype("timedelta64[D]")
    return lats, lons, days


def test_noise_free_curves_give_the_place_to_1_km():
    """≥ 200 random places and days: the exact model is recovered (to ≤ 1 km)."""
    rng = np.random.default_rng(20251220)
    lats, lons, days = random_cases(rng, 200)
    assert (lats > 0).any() and (lats < 0).any() and (np.abs(lats) < 23.44).sum() > 30
    utc, elev = zip(*(day_samples(la, lo, d) for la, lo, d in zip(lats, lons, days)))
    res = geolocate_batch(list(utc), list(elev), 0.1)
    err = np.array([geodesic_km(la, lo, r.lat_deg, r.lon_deg) for la, lo, r in zip(lats, lons, res)])
    worst = int(np.argmax(err))
    assert err.max() <= 1.0, f"worst {err.max():.3f} km at {lats[worst]:.2f}, {lons[worst]:.2f}, {days[worst]}"
    assert all(r.converged for r in res)


def test_curves_from_astropy_give_the_place_to_1_km():
    """Curves from the Astropy reference (independent of the fast path) still land within 1 km."""
    from physics import sun_position_astropy

    for lat, lon, day in [(24.66, -81.45, "2025-12-20"), (-31.2, -64.3, "2026-01-15"), (41.1, 20.8, "2031-07-04")]:
        utc, elev = day_samples(lat, lon, day, position=sun_position_astropy)
        r = geolocate(utc, elev, 0.1)
        assert geodesic_km(lat, lon, r.lat_deg, r.lon_deg) <= 1.0


@pytest.mark.parametrize("lat, lon, day", [(35.0, 20.0, "2025-03-01"), (-12.0, 130.0, "2024-08-10"),
                                           (58.0, -3.0, "2027-06-01")])
def test_error_distribution_matches_the_crlb(lat, lon, day):
    """i.i.d. 1° noise: the RMS error along each axis is within 1.3x of the Cramér–Rao bound.

    With 300 trials the sample standard deviation is known to ~4 % (1/√(2·300)),
    and the Cauchy M-estimator's asymptotic variance is 1/0.95 of the bound
    (Holland & Welsch 1977), so 1.3x is not reached by chance.
    """
    rng = np.random.default_rng(7)
    utc, elev = day_samples(lat, lon, day)
    trials = 300
    noisy = elev[None, :] + rng.normal(0.0, 1.0, (trials, elev.size))
    res = geolocate_batch([utc] * trials, list(noisy), 1.0)
    d = np.array([[r.lat_deg - lat, (r.lon_deg - lon + 180.0) % 360.0 - 180.0] for r in res])
    crlb = crlb_latlon(utc, lat, lon, 1.0)
    # The bound the solver reports (at its estimate) is the one at the truth, to first order.
    np.testing.assert_allclose(res[0].crlb_deg2, crlb, rtol=0.1, atol=0.05 * np.sqrt(crlb[0, 0] * crlb[1, 1]))
    ratio = d.std(axis=0) / np.sqrt(np.diag(crlb))
    assert np.all(ratio < 1.3) and np.all(ratio > 1 / 1.3), ratio
    # And jointly: E[dᵀ C⁻¹ d] = 2 for an efficient estimator in 2-D.
    maha = np.einsum("ni,ij,nj->n", d, np.linalg.inv(crlb), d).mean()
    assert 2.0 / 1.3**2 < maha < 2.0 * 1.3**2, maha
    # Unbiased: the mean error is within 4 standard errors of zero.
    assert np.all(np.abs(d.mean(axis=0)) < 4 * d.std(axis=0) / np.sqrt(trials))
    # The reported 1-σ ellipse is honest: ~39 % of trials fall inside a 2-D 1-σ ellipse.
    cov = np.mean([r.cov_deg2 for r in res], axis=0)
    inside = np.mean(np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d) <= 1.0)
    assert 0.30 < inside < 0.50, inside


def test_morning_arcs_find_the_true_basin_or_report_two_modes():
    """Morning-only arcs: the truth is the best mode, or the result says it is ambiguous and the truth is second."""
    rng = np.random.default_rng(11)
    lats, lons, days = random_cases(rng, 40)
    utc, elev = zip(*(day_samples(la, lo, d, part="morning") for la, lo, d in zip(lats, lons, days)))
    res = geolocate_batch(list(utc), list(elev), 0.5)
    n_best = 0
    for la, lo, r in zip(lats, lons, res):
        if geodesic_km(la, lo, r.lat_deg, r.lon_deg) <= 1.0:
            n_best += 1
        else:
            assert r.ambiguous and r.second is not None, (la, lo, r.modes)
            assert geodesic_km(la, lo, r.second.lat_deg, r.second.lon_deg) <= 1.0, (la, lo, r.modes)
    assert n_best >= len(res) // 2


def test_equinox_mirror_is_reported_as_a_second_mode():
    """At an equinox δ ≈ 0 and sin e = cos φ cos H (Meeus 1998, eq. 13.6): φ and −φ give the
    same curve, so the solver must report both basins and call the result ambiguous."""
    lat, lon = 40.0, -30.0
    utc, elev = day_samples(lat, lon, "2025-03-20")
    r = geolocate(utc, elev, 1.0)
    assert r.ambiguous
    lats = sorted([r.lat_deg, r.second.lat_deg])
    assert abs(lats[0] + lat) < 1.0 and abs(lats[1] - lat) < 1e-3
    assert abs(r.second.lon_deg - lon) < 2.0 and abs(r.lon_deg - lon) < 2.0
    # A prior region on the southern hemisphere selects the mirror.
    rs = geolocate(utc, elev, 1.0, region=(-90.0, 0.0, -180.0, 180.0))
    assert rs.lat_deg < 0 and not rs.reasons


def test_gross_outliers_are_rejected_by_the_robust_loss():
    lat, lon = -20.0, 57.5
    rng = np.random.default_rng(3)
    utc, elev = day_samples(lat, lon, "2026-05-05")
    noisy = elev + rng.normal(0.0, 0.5, elev.size)
    bad = noisy.copy()
    bad[[5, 20, 21, 40, 50]] += np.array([25.0, -30.0, 40.0, 20.0, -35.0])  # occluded/misfit frames
    clean = geolocate(utc, noisy, 0.5)
    robust = geolocate(utc, bad, 0.5)
    plain = geolocate(utc, bad, 0.5, loss="l2")
    assert geodesic_km(clean.lat_deg, clean.lon_deg, robust.lat_deg, robust.lon_deg) < 5.0
    assert geodesic_km(lat, lon, plain.lat_deg, plain.lon_deg) > 50.0
    assert np.all(robust.weights[[5, 20, 21, 40, 50]] < 0.05)
    assert np.median(robust.weights) > 0.8


def test_ill_posed_problems_are_flagged():
    lat, lon = 10.0, 100.0
    utc, elev = day_samples(lat, lon, "2025-09-01")
    short = geolocate(utc[30:40], elev[30:40], 1.0)      # 10 samples over ~1.2 h
    assert short.ill_posed and any("span" in s for s in short.reasons)
    few = geolocate(utc[::13], elev[::13], 1.0)           # 5 samples
    assert few.ill_posed and any("samples" in s for s in few.reasons)
    full = geolocate(utc, elev, 1.0)
    assert not full.ill_posed and full.reasons == ()


def test_bad_input_is_a_clear_error():
    lat, lon = 10.0, 100.0
    utc, elev = day_samples(lat, lon, "2025-09-01", n=8)
    with pytest.raises(ValueError, match="at least 3"):
        geolocate(utc[:2], elev[:2])
    with pytest.raises(ValueError, match="at least 3"):
        geolocate(utc, np.where(np.arange(8) < 6, np.nan, elev))
    with pytest.raises(ValueError, match="time zone"):
        geolocate([str(t) for t in utc], elev)               # numpy prints no zone
    with pytest.raises(ValueError, match="increase"):
        geolocate(utc[::-1], elev[::-1])
    with pytest.raises(ValueError, match="sigma"):
        geolocate(utc, elev, -1.0)
    with pytest.raises(ValueError, match="loss"):
        geolocate(utc, elev, loss="tukey")
    with pytest.raises(ValueError, match="elevations"):
        geolocate(utc, elev[:5])


def test_missing_samples_are_skipped_and_sigmas_scale_the_covariance():
    lat, lon = 47.0, 8.0
    utc, elev = day_samples(lat, lon, "2026-04-10")
    rng = np.random.default_rng(5)
    noisy = elev + rng.normal(0.0, 2.0, elev.size)
    holes = noisy.copy()
    holes[::7] = np.nan
    r = geolocate(utc, holes, 2.0)
    assert r.n_samples == elev.size - len(range(0, elev.size, 7))
    assert np.isnan(r.residuals_deg[::7]).all() and (r.weights[::7] == 0).all()
    # Claiming 0.5° for 2° noise: χ²_ν ≈ 16, and 'auto' inflates the covariance by it
    # (Birge ratio) while 'sigma' keeps the too-small formal one.
    auto = geolocate(utc, noisy, 0.5)
    formal = geolocate(utc, noisy, 0.5, covariance_scaling="sigma")
    assert 8.0 < auto.chi2_reduced < 30.0
    np.testing.assert_allclose(auto.cov_deg2, formal.cov_deg2 * auto.chi2_reduced, rtol=1e-9)
    assert auto.ellipse.semi_major_km > 2.5 * formal.ellipse.semi_major_km


def test_result_serialises():
    import json

    utc, elev = day_samples(30.0, 30.0, "2025-10-10", n=32)
    d = geolocate(utc, elev, 1.0).to_dict()
    s = json.loads(json.dumps(d))
    assert set(s) >= {"lat", "lon", "sigma_ns_km", "sigma_ew_km", "crlb", "modes", "ambiguous", "ill_posed"}
    assert len(s["residuals_deg"]) == 32


def test_solver_absorbs_a_cot_shaped_bias():
    """SYNTHETIC bias (labelled as such): e_obs = e_true − 0.8°·cot(e_true), the shape the solver models.

    Without the bias term the position moves by > 50 km; with it the place
    and β come back (noise-free), and the bound it reports is the
    3-parameter one.
    """
    from inversion.geolocate import bias_shape_cot

    lat, lon = 24.66, -81.45
    utc, elev = day_samples(lat, lon, "2025-12-20", min_elev=5.0)
    biased = elev - 0.8 * np.asarray(bias_shape_cot(elev))
    plain = geolocate(utc, biased, 0.3)
    fitted = geolocate(utc, biased, 0.3, bias_model="cot")
    assert geodesic_km(lat, lon, plain.lat_deg, plain.lon_deg) > 50.0
    assert geodesic_km(lat, lon, fitted.lat_deg, fitted.lon_deg) < 1.0
    assert abs(fitted.bias_deg + 0.8) < 1e-3 and fitted.bias_sigma_deg > 0
    b3 = crlb_latlon(utc, lat, lon, 0.3, bias_model="cot", bias_deg=-0.8)
    # An extra unknown never tightens the bound of the same model (β = 0 here: same curve).
    b2 = crlb_latlon(utc, lat, lon, 0.3)
    assert np.all(np.diag(crlb_latlon(utc, lat, lon, 0.3, bias_model="cot")) >= np.diag(b2) * (1 - 1e-9))
    np.testing.assert_allclose(fitted.crlb_deg2, b3, rtol=0.05, atol=0.05 * np.sqrt(b3[0, 0] * b3[1, 1]))
