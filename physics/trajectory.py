"""Daily solar trajectories: sunrise, sunset, 1-minute curves and 64-sample arcs.

A "day" at a location is the local solar day of a calendar date: the 24 h
centred on the sun's upper transit (solar noon) nearest 12:00 local mean
time, ``date 12:00 UTC − lon/15 h``. Within it the sun rises at most once
(before noon) and sets at most once (after noon). Every function is
vectorized over locations and dates (NumPy arrays broadcast together), for
the synthesizer's millions of (location, day) pairs.

What a day is, as a typed result (:class:`Daylight` ``kind``):

* ``"normal"``: the sun crosses the threshold elevation upward before noon
  and downward after it; ``sunrise`` and ``sunset`` are those crossings.
* ``"polar_day"``: the sun stays above the threshold on at least one side of
  noon up to the edge of the window (midnight sun; on transition days it
  may still rise or set on the other side, then that crossing is given).
* ``"polar_night"``: the sun stays below the threshold even at noon.

Crossings missing for the kind are ``NaT``; nothing is ever NaN. The
daylight span is the above-threshold interval around noon, cut at the
window edges for a polar day, and empty (noon to noon) for a polar night.

Times are found by safeguarded Newton iteration on the fast ephemeris
(:mod:`physics.ephemeris`, time terms interpolated on a 30-minute grid,
error 5e-7°), to better than 0.1 s (the steps: :mod:`physics.sun_crossings`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from physics.sun_crossings import (DAY_S, SOLAR_RATE, crossing, grid_for, parse_date, seconds, sun_at, to_dt64,
                                   transit)
from physics.validate import require_finite, require_range

__all__ = [
    "ARCS",
    "Daylight",
    "SunTrajectory",
    "daylight",
    "elevation_curve",
    "sun_trajectory",
]

#: Which part of the daylight span a trajectory covers.
ARCS = ("full", "morning", "afternoon", "random")



@dataclasses.dataclass(frozen=True)
class Daylight:
    """Sunrise, sunset and solar noon of (location, day) pairs.

    Attributes
    ----------
    kind : numpy.ndarray of str
        ``"normal"``, ``"polar_day"`` or ``"polar_night"`` (module docstring).
    sunrise, sunset : numpy.ndarray of datetime64[ns]
        Threshold crossings (UTC); ``NaT`` where the sun does not cross.
    solar_noon : numpy.ndarray of datetime64[ns]
        Upper transit (UTC), the middle of the day's window.
    start, end : numpy.ndarray of datetime64[ns]
        The daylight span: sunrise/sunset, else the window edge (polar day),
        else solar noon (polar night: an empty span).
    noon_elevation_deg : numpy.ndarray
        Elevation at solar noon [°].
    threshold_deg : float
        Elevation that defines rise and set [°].
    """

    kind: np.ndarray
    sunrise: np.ndarray
    sunset: np.ndarray
    solar_noon: np.ndarray
    start: np.ndarray
    end: np.ndarray
    noon_elevation_deg: np.ndarray
    threshold_deg: float

    @property
    def duration_s(self) -> np.ndarray:
        """Length of the daylight span [s]."""
        return np.asarray((self.end - self.start) / np.timedelta64(1, "s"))


@dataclasses.dataclass(frozen=True)
class SunTrajectory:
    """Evenly spaced samples of the sun along (part of) the daylight span.

    Attributes
    ----------
    daylight : Daylight
        The day each row belongs to (its ``kind`` says whether the row is usable).
    arc : numpy.ndarray of str
        Which part was sampled, one of :data:`ARCS`, per row.
    times : numpy.ndarray of datetime64[ns]
        ``[..., n]`` UTC sample times, non-decreasing (strictly increasing
        unless the span is empty: polar night rows repeat solar noon).
    elevation_deg, azimuth_deg : numpy.ndarray
        ``[..., n]`` topocentric elevation (no refraction) and azimuth [°].
    """

    daylight: Daylight
    arc: np.ndarray
    times: np.ndarray
    elevation_deg: np.ndarray
    azimuth_deg: np.ndarray

    @property
    def kind(self) -> np.ndarray:
        """The day's kind per row (see :class:`Daylight`)."""
        return self.daylight.kind


def daylight(lat_deg, lon_deg, date, threshold_deg: float = 0.0) -> Daylight:
    """Sunrise, sunset and solar noon for locations and calendar dates.

    Parameters
    ----------
    lat_deg, lon_deg : array_like
        Geodetic latitude and longitude [°].
    date : str or numpy.datetime64 or array of these
        Calendar dates (``"YYYY-MM-DD"``): the local solar day of that date
        (module docstring). Broadcast with the locations.
    threshold_deg : float
        Elevation of the sun's centre that counts as rise/set [°]; 0 is the
        geometric horizon (no refraction), −0.833 the almanac sunrise.

    Returns
    -------
    Daylight
        Arrays with the broadcast shape of the inputs.

    References
    ----------
    .. [1] J. Meeus, Astronomical Algorithms, 2nd ed., Willmann-Bell (1998),
       ch. 15 (rising, transit, setting; the hour-angle first guess).
    """
    grid, lat, lon, day0, thr, shape = _prepare(lat_deg, lon_deg, date, threshold_deg)
    return _reshaped(_daylight(grid, lat, lon, day0, thr), shape)


def _reshaped(day: Daylight, shape) -> Daylight:
    fields = {f.name: getattr(day, f.name).reshape(shape)
              for f in dataclasses.fields(day) if f.name != "threshold_deg"}
    return dataclasses.replace(day, **fields)


def _prepare(lat_deg, lon_deg, date, threshold_deg):
    """Validated, broadcast, flattened inputs, the terms grid covering their days, the shape."""
    require_range("latitude", lat_deg, -90.0, 90.0, unit="°")
    require_finite("longitude", lon_deg)
    require_range("threshold_deg", threshold_deg, -90.0, 90.0, unit="°")
    day0 = parse_date(date)
    lat, lon, day0 = np.broadcast_arrays(np.asarray(lat_deg, dtype=float),
                                         np.asarray(lon_deg, dtype=float), day0)
    if lat.size == 0:
        raise ValueError("no locations given")
    grid = grid_for(day0 - DAY_S, day0 + 2.0 * DAY_S)
    return grid, lat.ravel(), lon.ravel(), day0.ravel(), float(threshold_deg), lat.shape


def _daylight(grid, lat, lon, day0, thr) -> Daylight:
    lon_w = (lon + 180.0) % 360.0 - 180.0          # the local date needs lon in [−180, 180)
    noon = transit(grid, day0 + 43200.0 - lon_w / 360.0 * DAY_S, lat, lon)
    before = transit(grid, noon - 43200.0, lat, lon, lower=True)
    after = transit(grid, noon + 43200.0, lat, lon, lower=True)
    el, _, dec, _ = sun_at(grid, np.stack([noon, before, after]), lat, lon)
    el_noon, el_before, el_after = el
    rises = (el_noon >= thr) & (el_before < thr)
    sets = (el_noon >= thr) & (el_after < thr)

    # First guess from the hour angle of the threshold (Meeus eq. 15.1).
    phi, d = np.radians(lat), dec[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_h0 = (np.sin(np.radians(thr)) - np.sin(phi) * np.sin(d)) / (np.cos(phi) * np.cos(d))
    h0 = np.arccos(np.clip(np.nan_to_num(cos_h0, nan=0.0), -1.0, 1.0)) / SOLAR_RATE
    rise, sett = noon.copy(), noon.copy()
    r, s_ = np.nonzero(rises), np.nonzero(sets)
    rise[r] = crossing(grid, before[r], noon[r], lat[r], lon[r], thr,
                        np.clip(noon - h0, before + 1.0, noon - 1.0)[r])
    sett[s_] = crossing(grid, after[s_], noon[s_], lat[s_], lon[s_], thr,
                         np.clip(noon + h0, noon + 1.0, after - 1.0)[s_])

    kind = np.where(el_noon < thr, "polar_night",
                    np.where(rises & sets, "normal", "polar_day")).astype("<U11")
    night = el_noon < thr
    start = np.where(night, noon, np.where(rises, rise, before))
    end = np.where(night, noon, np.where(sets, sett, after))
    nat = np.datetime64("NaT", "ns")
    return Daylight(
        kind=kind,
        sunrise=np.where(rises, to_dt64(rise), nat),
        sunset=np.where(sets, to_dt64(sett), nat),
        solar_noon=to_dt64(noon),
        start=to_dt64(start),
        end=to_dt64(end),
        noon_elevation_deg=el_noon,
        threshold_deg=thr,
    )


def elevation_curve(lat_deg: float, lon_deg: float, date, threshold_deg: float = 0.0,
                    step_s: float = 60.0):
    """Solar elevation every ``step_s`` (default one minute) over one day's daylight span.

    Parameters
    ----------
    lat_deg, lon_deg : float
        One location [°].
    date : str or numpy.datetime64
        One calendar date (``"YYYY-MM-DD"``).
    threshold_deg : float
        Rise/set elevation [°].
    step_s : float
        Sampling step [s]; samples fall on whole multiples of it in UTC.

    Returns
    -------
    kind : str
        The day's kind (see :class:`Daylight`).
    times : numpy.ndarray of datetime64[ns]
        ``[M]`` sample times inside the daylight span (empty for a polar night).
    elevation_deg, azimuth_deg : numpy.ndarray
        ``[M]`` [°].
    """
    if np.ndim(lat_deg) or np.ndim(lon_deg) or np.ndim(date):
        raise ValueError("elevation_curve takes one location and one date; "
                         "use sun_trajectory for many")
    require_range("step_s", step_s, 1.0, 3600.0, unit=" s")
    day = daylight(lat_deg, lon_deg, date, threshold_deg)
    start, end = seconds(day.start), seconds(day.end)
    grid = grid_for(start, end)
    k0, k1 = np.ceil(start / step_s), np.floor(end / step_s)
    sec = np.arange(k0, k1 + 1.0) * step_s if k1 >= k0 else np.zeros(0)
    el, az, _, _ = sun_at(grid, sec, float(lat_deg), float(lon_deg))
    return str(day.kind), to_dt64(sec), el, az


def sun_trajectory(lat_deg, lon_deg, date, n_samples: int = 64, arc="full",
                   threshold_deg: float = 0.0, rng: np.random.Generator | None = None,
                   min_fraction: float = 0.25) -> SunTrajectory:
    """``n_samples`` evenly spaced solar positions over (part of) each day's daylight.

    Parameters
    ----------
    lat_deg, lon_deg : array_like
        Latitudes and longitudes [°].
    date : str or numpy.datetime64 or array of these
        Calendar dates (``"YYYY-MM-DD"``), broadcast with the locations.
    n_samples : int
        Samples per trajectory (the paper's 64: spacing adapts to day length).
    arc : str or array of str
        ``"full"`` sunrise → sunset; ``"morning"`` sunrise → noon;
        ``"afternoon"`` noon → sunset; ``"random"`` a random sub-span of at
        least ``min_fraction`` of the daylight span (needs ``rng``). One per
        row or one for all.
    threshold_deg : float
        Rise/set elevation [°].
    rng : numpy.random.Generator or None
        Source of randomness for ``arc="random"``.
    min_fraction : float
        Shortest random sub-span, as a fraction of the daylight span, in (0, 1].

    Returns
    -------
    SunTrajectory
        ``times``, ``elevation_deg``, ``azimuth_deg`` of shape ``[..., n_samples]``.
        Rows whose ``kind`` is ``"polar_night"`` repeat solar noon (the sun is
        below the threshold all day): select rows by ``kind``.

    References
    ----------
    .. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from
       Time-Lapse Polarization Imagery": "Trajectories are stratified to 64 evenly spaced samples" and partial
       arcs "(morning-only, afternoon-only)".
    """
    if int(n_samples) != n_samples or n_samples < 2:
        raise ValueError(f"n_samples must be an integer >= 2 (got {n_samples})")
    require_range("min_fraction", min_fraction, 0.0, 1.0, lo_open=True)
    grid, lat, lon, day0, thr, shape = _prepare(lat_deg, lon_deg, date, threshold_deg)
    day = _daylight(grid, lat, lon, day0, thr)
    arcs = np.broadcast_to(np.asarray(arc, dtype="<U9"), shape).ravel()
    unknown = set(np.unique(arcs).tolist()) - set(ARCS)
    if unknown:
        raise ValueError(f"unknown arc {sorted(unknown)[0]!r}: use one of {', '.join(ARCS)}")
    start, end, noon = seconds(day.start), seconds(day.end), seconds(day.solar_noon)
    # Morning/afternoon end at noon (for a polar night: the empty span at noon).
    a = np.where(arcs == "afternoon", np.minimum(noon, end), start)
    b = np.where(arcs == "morning", np.maximum(noon, start), end)
    if np.any(arcs == "random"):
        if rng is None:
            raise ValueError("arc='random' needs rng=numpy.random.default_rng(seed)")
        frac = rng.uniform(float(min_fraction), 1.0, arcs.size)
        offset = rng.uniform(0.0, 1.0, arcs.size) * (1.0 - frac)
        length = end - start
        ra, rb = start + offset * length, start + (offset + frac) * length
        a, b = np.where(arcs == "random", ra, a), np.where(arcs == "random", rb, b)
    n = int(n_samples)
    u = np.linspace(0.0, 1.0, n)
    t = a[:, None] + u * (b - a)[:, None]
    el, az, _, _ = sun_at(grid, t, lat[:, None], lon[:, None])
    full = shape + (n,)
    return SunTrajectory(daylight=_reshaped(day, shape), arc=arcs.reshape(shape),
                         times=to_dt64(t).reshape(full), elevation_deg=el.reshape(full),
                         azimuth_deg=az.reshape(full))
