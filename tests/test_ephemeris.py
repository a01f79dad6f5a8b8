"""Solar ephemeris: NREL SPA worked example, pvlib and Astropy oracles, seasons, bad input."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physics import ephemeris as eph
from physics import time_scales
from physics import (
    configure_astropy_offline,
    solar_declination_deg,
    sun_elevation_azimuth,
    sun_position,
    sun_position_astropy,
    sun_time_terms,
)

_NS = np.timedelta64(1, "ns")


def _random_triples(n, seed):
    """Uniform times 1950–2100, locations uniform on the sphere."""
    rng = np.random.default_rng(seed)
    t0 = np.datetime64("1950-01-01T00:00:00", "ns")
    t1 = np.datetime64("2100-12-31T23:59:59", "ns")
    span = (t1 - t0) // _NS
    t = t0 + (rng.random(n) * span).astype(np.int64) * _NS
    lat = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))
    lon = rng.uniform(-180.0, 180.0, n)
    return t, lat, lon


def _wrap(d):
    return (np.asarray(d) + 180.0) % 360.0 - 180.0


# Reda & Andreas (2004), NREL/TP-560-34302, Table A5.1: 2003-10-17 12:30:30
# local standard time (UTC−7), 39.742476° N, 105.1786° W, 1830.14 m, ΔT = 67 s.
SPA_UTC = "2003-10-17T12:30:30-07:00"
SPA_LAT, SPA_LON, SPA_H = 39.742476, -105.1786, 1830.14


def test_spa_worked_example():
    # The paper takes UT1 = the given time (ΔUT1 = 0) and ΔT = 67 s; we use
    # TT − UTC = 64.184 s from the leap-second table, which moves the sun by
    # 2.8 s × 1.14e-5 °/s = 3e-5°: tolerances 1e-4° (published digits 1e-5°–1e-6°).
    terms = sun_time_terms(SPA_UTC, dut1_s=0.0)
    assert abs(float(terms.declination_deg) - (-9.31434)) < 1e-4        # δ
    assert abs(float(terms.distance_au) - 0.9965422974) < 1e-7          # R [AU]
    # Greenwich hour angle = ν − α = 318.5119 − 202.22741; local H = 11.105900°.
    assert abs(float(terms.greenwich_hour_angle_deg) + SPA_LON - 11.105900) < 1e-4
    el, az = sun_elevation_azimuth(terms, SPA_LAT, SPA_LON, SPA_H)
    # Compared: topocentric elevation WITHOUT refraction e0 = 39.872046°, i.e.
    # zenith 50.127954° (the published 50.11162° includes refraction at
    # 820 mbar, 11 °C, which polargeo never applies), and azimuth 194.34024°.
    assert abs(float(el) - 39.872046) < 1e-4
    assert abs(90.0 - float(el) - 50.127954) < 1e-4
    assert abs(float(az) - 194.34024) < 1e-4


def test_equals_pvlib_spa_oracle():
    # Same algorithm (SPA) as pvlib.spa, fed the same UT1 and ΔT = TT − UT1:
    # the rewrite must reproduce it to rounding, everywhere on the globe.
    from pvlib import spa

    t, lat, lon = _random_triples(3000, seed=1)
    dut1, dat = time_scales.ut1_minus_utc_s(t), time_scales.tai_minus_utc_s(t)
    unix_ut1 = (t - np.datetime64("1970-01-01", "ns")) / np.timedelta64(1, "s") + dut1
    _, _, _, e0, phi, _ = spa.solar_position_numpy(
        unix_ut1, lat, lon, 0.0, 0.0, 0.0, 32.184 + dat - dut1, 0.0, 1)
    el, az = sun_position(t, lat, lon)
    assert np.max(np.abs(np.asarray(el) - e0)) < 1e-6
    not_zenith = e0 < 89.0
    assert np.max(np.abs(_wrap(np.asarray(az) - phi))[not_zenith]) < 1e-5


def test_fast_matches_astropy_1e4_daytime_triples():
    # Issue 3: ≤ 0.005° max over ≥ 1e4 random (time, lat, lon), 1950–2100,
    # sun above the horizon. Measured 2e-4°; asserted 1e-3° in elevation and in
    # azimuth·cos(elevation) (the angle on the sky), float64 and float32.
    t, lat, lon = _random_triples(30_000, seed=2)
    el64, _ = sun_position(t, lat, lon)
    day = np.flatnonzero(np.asarray(el64) > 0.0)[:10_000]
    assert day.size == 10_000
    t, lat, lon = t[day], lat[day], lon[day]
    el_ref, az_ref = sun_position_astropy(t, lat, lon)
    assert np.all(el_ref > -0.01)
    terms = sun_time_terms(t)
    for dtype in (np.float64, np.float32):
        el, az = sun_elevation_azimuth(terms, lat.astype(dtype), lon.astype(dtype))
        assert el.dtype == dtype
        d_el = np.abs(np.asarray(el, float) - el_ref)
        d_az = np.abs(_wrap(np.asarray(az, float) - az_ref)) * np.cos(np.radians(el_ref))
        assert d_el.max() < 1e-3, (dtype, d_el.max())
        assert d_az.max() < 1e-3, (dtype, d_az.max())


def test_astropy_far_future_offline():
    # 2090 is beyond the bundled IERS-A predictions (they end in 2027): with
    # the offline configuration Astropy neither downloads nor raises.
    from astropy.utils import iers
    from astropy.utils.data import conf as data_conf

    el, az = sun_position_astropy("2090-06-21T12:00:00Z", 45.0, 10.0)
    assert data_conf.allow_internet is False
    assert iers.conf.auto_download is False and iers.conf.auto_max_age is None
    assert np.isfinite(el) and np.isfinite(az)
    el_f, az_f = sun_position("2090-06-21T12:00:00Z", 45.0, 10.0)
    assert abs(float(el_f) - float(el)) < 1e-3 and abs(float(az_f) - float(az)) < 1e-3


def test_ut1_table_matches_astropy():
    # Astropy's IERS_Auto (offline) is the reference for UT1−UTC, including
    # its clamping before 1973-01-02 and after the end of the predictions.
    from astropy.time import Time

    configure_astropy_offline()
    rng = np.random.default_rng(3)
    t = np.datetime64("1973-01-02", "ns") + (rng.random(500) * 54 * 365.25 * 86400e9).astype(
        np.int64) * _NS
    t = np.concatenate([t, np.array(["1950-03-01", "1972-12-31", "2028-06-01", "2090-01-01"],
                                    dtype="datetime64[ns]")])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = Time(t, scale="utc").delta_ut1_utc
    assert np.max(np.abs(time_scales.ut1_minus_utc_s(t) - ref)) < 1e-6


def test_tai_minus_utc_matches_erfa():
    import erfa

    dates = ["1955-01-01T00:00:00", "1961-03-01T06:00:00", "1965-05-05T12:00:00",
             "1968-02-01T00:00:00", "1972-06-30T23:00:00", "1972-07-01T00:00:00",
             "1999-01-01T00:00:00", "2020-06-01T00:00:00", "2090-01-01T00:00:00"]
    t = np.array(dates, dtype="datetime64[ns]")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "dubious year" outside 1960–now+5
        ref = [erfa.dat(int(s[:4]), int(s[5:7]), int(s[8:10]),
                        int(s[11:13]) / 24.0) for s in dates]
    assert np.max(np.abs(time_scales.tai_minus_utc_s(t) - np.array(ref))) < 1e-6


# USNO "Earth's Seasons and Apsides" 2025 (UT, to the minute): equinox
# Mar 20 09:01, solstices Jun 21 02:42 and Dec 21 15:03. At the equinox the
# apparent longitude is 0, so δ ≈ 0 (|β| < 1″); at a solstice δ = ±ε ≈ ±23.44°.
def test_equinox_declination_is_zero():
    # δ changes by 0.4°/day: the minute rounding allows 1.4e-4°.
    assert abs(float(solar_declination_deg("2025-03-20T09:01:00Z"))) < 5e-4


@pytest.mark.parametrize("utc,sign", [("2025-06-21T02:42:00Z", 1.0), ("2025-12-21T15:03:00Z", -1.0)])
def test_solstice_declination(utc, sign):
    t = np.datetime64(utc[:-1], "ns")
    d = solar_declination_deg(np.array([t - np.timedelta64(2, "D"), t, t + np.timedelta64(2, "D")]))
    assert abs(d[1] - sign * 23.44) < 0.01
    assert sign * d[1] > sign * d[0] and sign * d[1] > sign * d[2]   # an extremum


def test_terms_grid_across_a_leap_second():
    # UT1−UTC jumps by +1 s at 2017-01-01T00:00Z (IERS Bulletin C 52): the grid
    # interpolates the hour angle with UT1−UTC removed, so that 0.004° jump stays
    # exact. TT−UTC jumps too; interpolated across, it costs the sun's motion in
    # 1 s, 1.2e-5° (0.041°/h), within one grid step of the leap second only.
    t = np.datetime64("2016-12-31T23:00:00", "ns") + np.arange(0, 7200, 7) * np.timedelta64(1, "s")
    grid = eph.SunTermsGrid.covering(t[0], t[-1], step_s=1800.0)
    exact, interp = sun_time_terms(t), grid.terms(t)
    el0, _ = sun_elevation_azimuth(exact, 30.0, 40.0)
    el1, _ = sun_elevation_azimuth(interp, 30.0, 40.0)
    assert np.max(np.abs(np.asarray(el1) - np.asarray(el0))) < 2e-5
    with pytest.raises(ValueError, match="outside"):
        grid.terms(np.datetime64("2017-01-02T00:00:00", "ns"))


def test_interpolated_terms_match_exact():
    t, lat, lon = _random_triples(2000, seed=4)
    t = np.sort(t)[:400]   # a compact span keeps the interpolation grid small
    exact = sun_time_terms(t)
    interp = sun_time_terms(t, grid_step_s=600.0)
    el0, az0 = sun_elevation_azimuth(exact, lat[:400], lon[:400])
    el1, az1 = sun_elevation_azimuth(interp, lat[:400], lon[:400])
    assert np.max(np.abs(np.asarray(el1) - np.asarray(el0))) < 1e-6
    assert np.max(np.abs(interp.declination_deg - exact.declination_deg)) < 1e-6


def test_atan2_float32_all_quadrants():
    rng = np.random.default_rng(5)
    ang = np.concatenate([rng.uniform(-np.pi, np.pi, 100_000),
                          np.arange(-4, 5) * np.pi / 4])           # axes and diagonals
    rad = rng.lognormal(0.0, 3.0, ang.size)
    y = (rad * np.sin(ang)).astype(np.float32)
    x = (rad * np.cos(ang)).astype(np.float32)
    got = np.asarray(eph._atan2_float32(jnp.asarray(y), jnp.asarray(x)), float)
    ref = np.arctan2(y.astype(float), x.astype(float))
    err = np.abs(got - ref)
    err = np.minimum(err, 2 * np.pi - err)   # −π and π are the same angle
    assert err.max() < 3e-7


def test_broadcast_times_against_locations():
    t = np.datetime64("2025-06-01T00:00", "ns") + np.arange(5) * np.timedelta64(3, "h")
    terms = sun_time_terms(t)
    lat = np.array([[10.0], [50.0], [-30.0]])
    lon = np.array([[0.0], [120.0], [-60.0]])
    el, az = sun_elevation_azimuth(terms, lat, lon)
    assert el.shape == (3, 5) and az.shape == (3, 5)
    # Every (location, time) cell against the independent Astropy reference, point by point.
    el_ref, az_ref = sun_position_astropy(np.broadcast_to(t, (3, 5)), np.broadcast_to(lat, (3, 5)),
                                          np.broadcast_to(lon, (3, 5)))
    np.testing.assert_allclose(np.asarray(el), el_ref, atol=1e-3)
    daz = (np.asarray(az) - az_ref + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(daz * np.cos(np.radians(el_ref)))) < 1e-3


def test_gradient_matches_finite_differences_under_jit_and_vmap():
    terms = sun_time_terms(np.datetime64("2025-12-20T15:00:00", "ns")
                           + np.arange(64) * np.timedelta64(10, "m"))

    def residual(p):   # what the geolocation solver does
        return sun_elevation_azimuth(terms, p[0], p[1])[0]

    p = jnp.array([24.66, -81.45])
    jac = jax.jit(jax.jacfwd(residual))(p)
    h = 1e-6
    fd = jnp.stack([(residual(p + h * e) - residual(p - h * e)) / (2 * h)
                    for e in jnp.eye(2)], axis=-1)
    assert jac.shape == (64, 2) and bool(jnp.all(jnp.isfinite(jac)))
    np.testing.assert_allclose(np.asarray(jac), np.asarray(fd), atol=1e-6)
    # The same Jacobian vmapped over a grid of starting points.
    grid = jnp.stack(jnp.meshgrid(jnp.linspace(-80, 80, 9), jnp.linspace(-170, 170, 9)),
                     -1).reshape(-1, 2)
    jacs = jax.jit(jax.vmap(jax.jacfwd(residual)))(grid)
    assert jacs.shape == (81, 64, 2) and bool(jnp.all(jnp.isfinite(jacs)))


def test_gradient_finite_at_subsolar_point():
    terms = sun_time_terms("2025-03-20T12:00:00Z")
    lat, lon = float(terms.declination_deg), -float(terms.greenwich_hour_angle_deg)
    g = jax.grad(lambda a, b: sun_elevation_azimuth(terms, a, b)[0], argnums=(0, 1))(lat, lon)
    assert all(np.isfinite(float(v)) for v in g)


@pytest.mark.parametrize("fn", [sun_position, sun_position_astropy])
def test_bad_input(fn):
    with pytest.raises(ValueError, match="time zone"):
        fn("2025-12-20T15:00:00", 10.0, 10.0)
    with pytest.raises(ValueError, match="latitude"):
        fn("2025-12-20T15:00:00Z", 91.0, 10.0)
    with pytest.raises(ValueError, match="finite"):
        fn("2025-12-20T15:00:00Z", 10.0, np.nan)
    with pytest.raises(ValueError, match="finite"):
        fn("2025-12-20T15:00:00Z", 10.0, 10.0, np.inf)
