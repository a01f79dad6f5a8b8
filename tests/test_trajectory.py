"""Daily trajectories: 64 samples, Astropy sunrise/sunset, polar days and nights, partial arcs."""

import numpy as np
import pytest

from physics import sun_position_astropy
from physics.trajectory import daylight, elevation_curve, sun_trajectory

_S = np.timedelta64(1, "s")

# The paper's five sites plus Golden CO (NREL SPA example) and two high latitudes.
SITES = np.array([
    (-31.16, -64.32),   # Río Ceballos, Argentina
    (40.11, -88.24),    # Champaign, USA
    (27.76, -82.63),    # Tampa Bay, USA
    (41.12, 20.80),     # Lake Ohrid, North Macedonia
    (19.64, -155.99),   # Kona, USA
    (39.742476, -105.1786),
    (64.15, -21.94),    # Reykjavik
    (-54.80, -68.30),   # Ushuaia
])


def test_64_samples_monotone_from_sunrise_to_sunset():
    rng = np.random.default_rng(0)
    lat, lon = rng.uniform(-60, 60, 200), rng.uniform(-180, 180, 200)
    dates = np.datetime64("2025-01-01") + rng.integers(0, 365, 200) * np.timedelta64(1, "D")
    tr = sun_trajectory(lat, lon, dates)
    assert np.all(tr.kind == "normal")
    assert tr.times.shape == (200, 64) and tr.elevation_deg.shape == (200, 64)
    assert np.all(np.diff(tr.times, axis=-1) > np.timedelta64(0, "ns"))
    assert np.all(tr.times[:, 0] == tr.daylight.sunrise) and np.all(tr.times[:, -1] == tr.daylight.sunset)
    # Even spacing to the nanosecond rounding of the sample times.
    gaps = np.diff(tr.times, axis=-1) / _S
    assert np.max(np.abs(gaps - gaps[:, :1])) < 1e-6
    assert np.max(np.abs(tr.elevation_deg[:, [0, -1]])) < 1e-4      # on the horizon
    assert np.all(tr.elevation_deg[:, 1:-1] > 0.0)
    assert np.all(np.isfinite(tr.azimuth_deg))


def test_sunrise_sunset_match_astropy():
    # Issue 3: within 1 minute of Astropy's. Astropy's crossing is found by
    # linear interpolation of its elevation sampled every 10 s around ours.
    d = daylight(SITES[:, 0], SITES[:, 1], "2025-06-21")
    d2 = daylight(SITES[:, 0], SITES[:, 1], "2025-12-21")
    events = np.concatenate([d.sunrise, d.sunset, d2.sunrise, d2.sunset])
    lat = np.tile(SITES[:, 0], 4)
    lon = np.tile(SITES[:, 1], 4)
    assert not np.any(np.isnat(events))
    offsets = np.arange(-120, 121, 10)
    t = events[:, None] + offsets * _S
    el, _ = sun_position_astropy(t, lat[:, None], lon[:, None])
    for i in range(len(events)):
        k = np.flatnonzero(np.diff(np.sign(el[i])) != 0)
        assert k.size == 1, "exactly one crossing in the ±2 min window"
        k = k[0]
        zero = offsets[k] - el[i, k] * (offsets[k + 1] - offsets[k]) / (el[i, k + 1] - el[i, k])
        assert abs(zero) < 60.0           # the contract
        assert abs(zero) < 2.0            # what the fast path achieves (measured < 0.5 s)


@pytest.mark.parametrize("thr", [-0.833, 5.0])
def test_threshold(thr):
    base = daylight(SITES[:, 0], SITES[:, 1], "2025-03-01")
    d = daylight(SITES[:, 0], SITES[:, 1], "2025-03-01", threshold_deg=thr)
    tr = sun_trajectory(SITES[:, 0], SITES[:, 1], "2025-03-01", threshold_deg=thr)
    assert np.max(np.abs(tr.elevation_deg[:, [0, -1]] - thr)) < 1e-4
    later = d.sunrise > base.sunrise
    assert np.all(later == (thr > 0)) and np.all((d.sunset < base.sunset) == (thr > 0))


def test_polar_day_and_night_are_typed():
    lat = np.array([80.0, 80.0, -80.0, -80.0])
    d = daylight(lat, 0.0, np.array(["2025-06-21", "2025-12-21", "2025-06-21", "2025-12-21"]))
    assert d.kind.tolist() == ["polar_day", "polar_night", "polar_night", "polar_day"]
    assert np.all(np.isnat(d.sunrise)) and np.all(np.isnat(d.sunset))
    tr = sun_trajectory(lat, 0.0, np.array(["2025-06-21", "2025-12-21", "2025-06-21", "2025-12-21"]))
    assert tr.times.shape == (4, 64)
    assert np.all(np.isfinite(tr.elevation_deg)) and np.all(np.isfinite(tr.azimuth_deg))
    day = tr.kind == "polar_day"
    assert np.all(tr.elevation_deg[day] > 0.0)
    # A polar day's span is the full solar day (lower transit to lower transit).
    assert np.all(np.abs(d.duration_s[[0, 3]] - 86400.0) < 120.0)
    night = ~day
    assert np.all(tr.times[night] == d.solar_noon[night][:, None])   # empty span
    assert np.all(tr.elevation_deg[night] < 0.0)


def test_high_latitude_sweep_never_nan():
    lat = np.arange(60.0, 90.01, 2.5)[:, None]
    dates = np.datetime64("2025-01-01") + np.arange(0, 365, 3) * np.timedelta64(1, "D")
    d = daylight(lat, 15.0, dates[None, :])
    assert set(np.unique(d.kind)) <= {"normal", "polar_day", "polar_night"}
    normal = d.kind == "normal"
    assert np.all(d.sunrise[normal] < d.solar_noon[normal])
    assert np.all(d.solar_noon[normal] < d.sunset[normal])
    assert np.all(np.isnat(d.sunrise[d.kind == "polar_night"]))
    assert np.all(d.start <= d.solar_noon) and np.all(d.solar_noon <= d.end)
    tr = sun_trajectory(lat, 15.0, dates[None, :], n_samples=16)
    assert np.all(np.isfinite(tr.elevation_deg))
    up = tr.kind != "polar_night"
    assert np.all(tr.elevation_deg[up] > -1e-4)   # daylight spans stay above the threshold
    assert np.all(np.diff(tr.times, axis=-1) >= np.timedelta64(0, "ns"))


def test_partial_arcs():
    lat, lon = SITES[:5, 0], SITES[:5, 1]
    full = sun_trajectory(lat, lon, "2025-09-01")
    morning = sun_trajectory(lat, lon, "2025-09-01", arc="morning")
    afternoon = sun_trajectory(lat, lon, "2025-09-01", arc="afternoon")
    noon = full.daylight.solar_noon
    assert np.all(morning.times[:, 0] == full.times[:, 0]) and np.all(morning.times[:, -1] == noon)
    assert np.all(afternoon.times[:, 0] == noon) and np.all(afternoon.times[:, -1] == full.times[:, -1])
    assert np.all(np.diff(morning.elevation_deg, axis=-1) > 0)       # the sun climbs until noon
    assert np.all(np.diff(afternoon.elevation_deg, axis=-1) < 0)
    r1 = sun_trajectory(lat, lon, "2025-09-01", arc="random", rng=np.random.default_rng(7))
    r2 = sun_trajectory(lat, lon, "2025-09-01", arc="random", rng=np.random.default_rng(7))
    assert np.all(r1.times == r2.times)                                # seeded
    assert np.all(r1.times[:, 0] >= full.times[:, 0]) and np.all(r1.times[:, -1] <= full.times[:, -1])
    span = (r1.times[:, -1] - r1.times[:, 0]) / _S
    assert np.all(span >= 0.25 * full.daylight.duration_s - 1e-3)
    mixed = sun_trajectory(lat, lon, "2025-09-01", arc=np.array(["morning", "full", "afternoon",
                                                                  "full", "morning"]))
    assert mixed.arc.tolist() == ["morning", "full", "afternoon", "full", "morning"]
    assert np.all(mixed.times[0] == morning.times[0])


def test_one_minute_curve_resamples_to_the_64_samples():
    kind, t, el, az = elevation_curve(41.12, 20.80, "2025-07-26")
    assert kind == "normal" and t.shape == el.shape == az.shape
    assert np.all(np.diff(t) == np.timedelta64(60, "s"))
    assert np.all((t.astype("datetime64[s]").astype(np.int64) % 60) == 0)   # whole minutes
    assert np.all(el >= 0.0)
    tr = sun_trajectory(41.12, 20.80, "2025-07-26")
    assert t[0] >= tr.times[0] and t[-1] <= tr.times[-1]
    assert abs(len(t) - tr.daylight.duration_s / 60.0) <= 1.0
    # Linear resampling of the 1-minute curve reproduces the direct samples
    # (curvature of e(t) ≤ 0.25°/min over a minute: < 1e-3°).
    inner = slice(1, -1)
    x = (tr.times[inner] - t[0]) / _S
    resampled = np.interp(x, (t - t[0]) / _S, el)
    assert np.max(np.abs(resampled - tr.elevation_deg[inner])) < 1e-3
    kind, t, el, _ = elevation_curve(80.0, 0.0, "2025-12-21")
    assert kind == "polar_night" and t.size == 0


def test_bad_input():
    with pytest.raises(ValueError, match="latitude"):
        daylight(91.0, 0.0, "2025-06-21")
    with pytest.raises(ValueError, match="finite"):
        daylight(10.0, np.nan, "2025-06-21")
    with pytest.raises(ValueError, match="calendar date"):
        daylight(10.0, 0.0, "2025-06-21T10:00")
    with pytest.raises(ValueError, match="arc"):
        sun_trajectory(10.0, 0.0, "2025-06-21", arc="evening")
    with pytest.raises(ValueError, match="rng"):
        sun_trajectory(10.0, 0.0, "2025-06-21", arc="random")
    with pytest.raises(ValueError, match="n_samples"):
        sun_trajectory(10.0, 0.0, "2025-06-21", n_samples=1)
