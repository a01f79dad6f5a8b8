"""The joint fit of elevations and azimuth track (inversion.track_fit): known answers.

Synthetic observations come from the project's ephemeris itself (verified
against Astropy to 0.00024°, bench/ephemeris.py), so the truth is exact;
noise is seeded.
"""

import jax
import numpy as np
import pytest

from inversion.geolocate import geolocate
from inversion.track_fit import fit_track
from physics.ephemeris import sun_position
from physics.geodesy import geodesic_distance_km
from physics.trajectory import sun_trajectory

LAT, LON, ETA = 35.0, 20.0, 250.0


@pytest.fixture(scope="module")
def day():
    t = np.asarray(sun_trajectory(LAT, LON, "2025-06-01", 34).times, "datetime64[ns]").reshape(-1)[1:-1]
    el, az = (np.asarray(x, float) for x in sun_position(t, LAT, LON))
    return t, el, az, el <= 78.0


def test_noise_free_observations_give_the_truth(day):
    t, el, az, keep = day
    f = fit_track(t, el, np.ones(t.size, bool), (az - ETA) % 360, keep, LAT + 1.0, LON - 1.5, ETA + 5.0)
    assert f.converged
    assert geodesic_distance_km(LAT, LON, f.lat_deg, f.lon_deg) < 0.5
    assert abs((f.camera_azimuth_deg - ETA + 180) % 360 - 180) < 1e-3


def test_the_track_alone_fixes_latitude_and_longitude(day):
    # No elevation at all: the way and the rate the sun turns give latitude, its meridian crossing longitude.
    t, el, az, keep = day
    f = fit_track(t, el, np.zeros(t.size, bool), (az - ETA) % 360, keep, LAT - 2.0, LON + 2.0, ETA)
    assert geodesic_distance_km(LAT, LON, f.lat_deg, f.lon_deg) < 0.5


def test_an_elevation_bias_does_not_drag_the_joint_fit_far(day):
    # +2° cot(e) on the elevations (multiple scattering's bias shape, inversion.mismatch): the
    # elevation-only solve moves over 100 km; the joint fit, with a clean 1° track, much less.
    t, el, az, keep = day
    rng = np.random.default_rng(0)
    e_obs = el + 2.0 / np.tan(np.radians(np.maximum(el, 5.0))) + rng.normal(0, 0.2, el.shape)
    with jax.enable_x64(True):
        geo = geolocate(t, e_obs, 0.5)
    err_e = geodesic_distance_km(LAT, LON, geo.lat_deg, geo.lon_deg)
    h = (az - ETA + rng.normal(0, 1.0, az.shape)) % 360
    f = fit_track(t, e_obs, np.ones(t.size, bool), h, keep, geo.lat_deg, geo.lon_deg, ETA)
    err = geodesic_distance_km(LAT, LON, f.lat_deg, f.lon_deg)
    assert err_e > 100 and err < 0.4 * err_e


def test_covariance_matches_the_scatter_of_repeated_fits(day):
    # 40 seeded noise draws (0.5° elevation, 1° azimuth): the spread of the fitted latitudes and
    # longitudes agrees with the reported 1σ within the sampling error of 40 draws (~±25 % at 2σ).
    t, el, az, keep = day
    fits = []
    for seed in range(40):
        rng = np.random.default_rng(100 + seed)
        f = fit_track(t, el + rng.normal(0, 0.5, el.shape), np.ones(t.size, bool),
                      (az - ETA + rng.normal(0, 1.0, az.shape)) % 360, keep, LAT, LON, ETA)
        fits.append((f.lat_deg, f.lon_deg, *np.sqrt(np.diag(f.cov_deg2))))
    a = np.asarray(fits)
    ratio = a[:, :2].std(0) / np.median(a[:, 2:], 0)
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio
