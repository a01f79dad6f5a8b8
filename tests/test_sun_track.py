"""The sun's azimuth track (inversion.sun_track): known answers from the ephemeris itself.

The synthetic tracks are exact: hᵢ = α(φ, λ, tᵢ) − η with the project's own
ephemeris (verified against Astropy to 0.00024°, bench/ephemeris.py), plus
seeded noise where said.
"""

import jax
import numpy as np
import pytest

from inversion.geolocate import geolocate
from inversion.sun_track import (CONSISTENT_DEG, MIN_TRACK_FRAMES, apply_sun_track, track_grid_best,
                                 track_misfit, track_region, track_residuals)
from physics.ephemeris import sun_position
from physics.geodesy import geodesic_distance_km
from physics.trajectory import sun_trajectory

ETA = 37.0   # the camera's image-up azimuth [°]


def _day(lat, lon, day, n=24):
    """Times over the daylight of ``day`` with the true elevations and azimuths there."""
    t = np.asarray(sun_trajectory(lat, lon, day, n).times, "datetime64[ns]").reshape(-1)[1:-1]
    el, az = (np.asarray(x, float) for x in sun_position(t, lat, lon))
    return t, el, az


def _track(az, noise_deg=0.0, seed=0):
    rng = np.random.default_rng(seed)
    return (az - ETA + rng.normal(0.0, noise_deg, az.shape)) % 360.0


def test_residuals_vanish_at_the_truth_and_recover_the_camera_azimuth():
    t, _, az = _day(35.0, 20.0, "2025-06-01")
    r, eta = track_residuals(t, _track(az), 35.0, 20.0)
    assert np.nanmax(np.abs(r)) < 1e-6
    assert eta == pytest.approx(ETA, abs=1e-6)


def test_noisy_track_is_consistent_at_the_truth():
    t, _, az = _day(-20.0, 150.0, "2025-11-05")
    r, eta = track_residuals(t, _track(az, noise_deg=2.0, seed=3), -20.0, 150.0)
    assert track_misfit(r) < 2.5            # median |N(0, 2°)| ≈ 1.35°
    assert abs((eta - ETA + 180) % 360 - 180) < 1.5


def test_equinox_mirror_has_the_same_elevations_but_not_the_same_track():
    # At an equinox (declination ≈ 0) the elevation curve at -φ nearly equals the one at φ;
    # the sun turns the other way round the zenith there, so the azimuth track does not.
    t, el, az = _day(30.0, -100.0, "2025-03-20")
    el_m, _ = (np.asarray(x, float) for x in sun_position(t, -30.0, -100.0))
    assert np.max(np.abs(el_m - el)) < 0.5
    r, _ = track_residuals(t, _track(az), -30.0, -100.0)
    assert track_misfit(r) > 3 * CONSISTENT_DEG


def test_grid_search_finds_the_true_basin_of_a_mirror_pair():
    t, el, az = _day(30.0, -100.0, "2025-03-20")
    keep = np.ones(t.size, bool)
    lat, lon = track_grid_best(t, el, np.full(t.size, 1.0), _track(az, 1.0, 1), keep, keep)
    assert geodesic_distance_km(30.0, -100.0, lat, lon) < 400   # within two grid steps


def _solve(t, el, region=None):
    with jax.enable_x64(True):
        return geolocate(t, el, 1.0, region=region)


def test_apply_sun_track_moves_a_mirror_solution_to_the_truth():
    t, el, az = _day(30.0, -100.0, "2025-03-20")
    rng = np.random.default_rng(5)
    el_obs = el + rng.normal(0.0, 0.5, el.shape)
    mirror = _solve(t, el_obs, region=(-60.0, -5.0, -130.0, -70.0))     # forced into the southern basin
    assert mirror.lat_deg < 0
    used = np.ones(t.size, bool)
    geo, info = apply_sun_track(mirror, t, el_obs, np.ones(t.size), used, _track(az, 1.5, 2),
                                solve=lambda reg: _solve(t, el_obs, reg), refine=False)
    assert info["status"] == "resolved"
    assert geodesic_distance_km(30.0, -100.0, geo.lat_deg, geo.lon_deg) < 100
    assert info["misfit_deg"] <= CONSISTENT_DEG < info["elevation_only"]["misfit_deg"]
    assert abs((info["camera_azimuth_deg"] - ETA + 180) % 360 - 180) < 3


def test_consistent_solution_is_returned_unchanged():
    t, el, az = _day(-33.0, 18.0, "2025-07-15")
    geo0 = _solve(t, el)
    calls = []
    geo, info = apply_sun_track(geo0, t, el, np.ones(t.size), np.ones(t.size, bool), _track(az, 1.0),
                                solve=lambda reg: calls.append(reg), refine=False)
    assert geo is geo0 and info["status"] == "consistent" and not calls and "track_fit" not in info


def test_refine_moves_a_biased_curve_toward_the_truth():
    # Elevations biased by +0.6° cot(e) (the shape multiple scattering gives the single-scattering
    # fit, inversion.mismatch) pull the elevation-only solve off; the azimuth track is unbiased.
    t, el, az = _day(-33.0, 18.0, "2025-07-15")
    rng = np.random.default_rng(4)
    e_obs = el + 0.6 / np.tan(np.radians(np.maximum(el, 5.0))) + rng.normal(0, 0.3, el.shape)
    geo0 = _solve(t, e_obs)
    err0 = geodesic_distance_km(-33.0, 18.0, geo0.lat_deg, geo0.lon_deg)
    # 0.4° azimuth noise: the frame fit's scatter on 32 px Mitsuba renders is 0.3–0.8°.
    geo, info = apply_sun_track(geo0, t, e_obs, np.ones(t.size), np.ones(t.size, bool), _track(az, 0.4, 6),
                                solve=None)
    err = geodesic_distance_km(-33.0, 18.0, geo.lat_deg, geo.lon_deg)
    assert info["status"] == "consistent" and info["track_fit"]["applied"]
    assert err0 > 50 and err < 0.5 * err0
    assert geo.cov_deg2.shape == (2, 2) and np.all(np.isfinite(geo.ellipse.semi_major_km))


def test_a_turning_camera_changes_nothing():
    # A camera that turns at random between frames: no basin explains the track.
    t, el, az = _day(30.0, -100.0, "2025-03-20")
    mirror = _solve(t, el, region=(-60.0, -5.0, -130.0, -70.0))
    rng = np.random.default_rng(9)
    geo, info = apply_sun_track(mirror, t, el, np.ones(t.size), np.ones(t.size, bool),
                                rng.uniform(0.0, 360.0, t.size), solve=lambda reg: _solve(t, el, reg))
    assert geo is mirror and info["status"] == "inconsistent"


def test_too_few_azimuths_only_reports():
    t, el, az = _day(10.0, 10.0, "2025-05-01")
    h = np.full(t.size, np.nan)
    h[:MIN_TRACK_FRAMES - 1] = _track(az)[:MIN_TRACK_FRAMES - 1]
    geo0 = _solve(t, el)
    geo, info = apply_sun_track(geo0, t, el, np.ones(t.size), np.ones(t.size, bool), h, solve=None)
    assert geo is geo0 and info["status"] == "too_few_frames" and info["misfit_deg"] is None


@pytest.mark.parametrize("lat, lon", [(0.0, 0.0), (70.0, 179.0), (-85.0, -179.5)])
def test_region_box_contains_its_centre(lat, lon):
    lat0, lat1, lon0, lon1 = track_region(lat, lon)
    assert lat0 <= lat <= lat1
    inside = (lon - lon0) % 360.0 <= (lon1 - lon0) % 360.0 or (lon0, lon1) == (-180.0, 180.0)
    assert inside
