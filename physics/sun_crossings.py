"""The sun at many times, its transits and its threshold crossings (the steps of a day).

Time here is float seconds since J2000 UTC (4.7e-7 s resolution in 2100).
:func:`sun_at` evaluates the fast ephemeris (:mod:`physics.ephemeris`,
time terms interpolated on a 30-minute :class:`~physics.ephemeris.SunTermsGrid`,
error 5e-7°) at any array of times and places; :func:`transit` finds the
upper or lower transit (local hour angle 0 or π) nearest a time, and
:func:`crossing` the time the elevation passes a threshold inside a
bracket, by safeguarded Newton iteration to better than 0.1 s.
:mod:`physics.trajectory` builds days and trajectories from these.

References
----------
.. [1] J. Meeus, Astronomical Algorithms, 2nd ed., Willmann-Bell (1998),
   ch. 15 (rising, transit, setting).
"""

from __future__ import annotations

import jax
import numpy as np

from physics.ephemeris import SunTermsGrid, SunTimeTerms, sun_elevation_azimuth
from physics.utc import J2000_UTC

__all__ = ["DAY_S", "SOLAR_RATE", "to_dt64", "seconds", "parse_date", "grid_for", "sun_at", "transit",
           "crossing"]

DAY_S = 86400.0
SOLAR_RATE = 2.0 * np.pi / DAY_S     # hour-angle rate of the sun [rad/s] (360° per solar day)
_GRID_STEP_S = 1800.0                # time-term interpolation step (error 5e-7°)
_CHUNK = 1 << 18                     # times per ephemeris call (bounds memory)


def to_dt64(sec):
    """Seconds since J2000 UTC → numpy.datetime64[ns] (UTC)."""
    return J2000_UTC + np.round(np.asarray(sec) * 1e9).astype(np.int64) * np.timedelta64(1, "ns")


def seconds(t):
    """numpy.datetime64 (UTC) → float seconds since J2000 UTC [s]."""
    return (t - J2000_UTC) / np.timedelta64(1, "s")


def parse_date(date):
    """Calendar dates (``"2025-06-21"`` or datetime64) → seconds of 00:00 UTC since J2000."""
    a = np.asarray(date)
    if a.dtype.kind in "US":
        bad = [s for s in a.ravel().tolist() if len(str(s).strip()) != 10]
        if bad:
            raise ValueError(f"date {bad[0]!r} is not a calendar date: use YYYY-MM-DD")
        try:
            d = a.astype("datetime64[D]")
        except ValueError:
            raise ValueError(f"unparsable date {a.ravel()[0]!r}: use YYYY-MM-DD") from None
    elif np.issubdtype(a.dtype, np.datetime64):
        d = a.astype("datetime64[D]")
    else:
        raise ValueError(f"date must be a YYYY-MM-DD string or numpy.datetime64 (got {a.dtype})")
    if np.any(np.isnat(d)):
        raise ValueError("date must not be NaT")
    return seconds(d.astype("datetime64[ns]"))


def grid_for(sec_lo, sec_hi) -> SunTermsGrid:
    """A terms grid over [lo, hi] s since J2000: 1800 s steps, at most ~1e6 nodes."""
    lo, hi = float(np.min(sec_lo)) - 7200.0, float(np.max(sec_hi)) + 7200.0
    step = max(_GRID_STEP_S, (hi - lo) / 1e6)   # 150 years: 4.7e3 s, error ~1e-5°
    return SunTermsGrid.covering(to_dt64(lo), to_dt64(hi), step_s=step)


@jax.jit
def _kernel(terms, lat, lon):
    return sun_elevation_azimuth(terms, lat, lon)


def sun_at(grid: SunTermsGrid, sec, lat, lon):
    """Elevation [°], azimuth [°], declination [rad] and local hour angle [rad] at times [s]."""
    sec, lat, lon = np.broadcast_arrays(sec, lat, lon)
    shape = sec.shape
    sec, lat, lon = (np.asarray(v, dtype=float).ravel() for v in (sec, lat, lon))
    el, az = np.empty(sec.size), np.empty(sec.size)
    dec, ha = np.empty(sec.size), np.empty(sec.size)
    for i in range(0, sec.size, _CHUNK):
        s = slice(i, i + _CHUNK)
        terms = grid.terms_at_seconds(sec[s])
        m = terms.x.size
        # Pad to a power of two: one compilation per size class, not per call.
        size = max(1024, 1 << (m - 1).bit_length())
        def pad(a, m=m, size=size):
            a = np.asarray(a, dtype=float)
            return a if size == m else np.pad(a, (0, size - m), mode="edge")
        e, a = _kernel(SunTimeTerms(*(pad(f) for f in terms)), pad(lat[s]), pad(lon[s]))
        el[s], az[s] = np.asarray(e, dtype=float)[:m], np.asarray(a, dtype=float)[:m]
        dec[s] = np.radians(terms.declination_deg)
        ha[s] = np.radians(terms.greenwich_hour_angle_deg + lon[s])
    return (el.reshape(shape), az.reshape(shape), dec.reshape(shape), ha.reshape(shape))


def _wrap_pi(x):
    return (x + np.pi) % (2.0 * np.pi) - np.pi


def transit(grid, sec, lat, lon, lower=False):
    """Time [s] of the upper (or lower) transit nearest ``sec``: local hour angle 0 (or π)."""
    for _ in range(3):   # converges to < 0.01 s: the hour angle is nearly linear in time
        _, _, _, ha = sun_at(grid, sec, lat, lon)
        sec = sec - _wrap_pi(ha - (np.pi if lower else 0.0)) / SOLAR_RATE
    return sec


def crossing(grid, lo, hi, lat, lon, thr, guess, iters=40, tol_s=0.01):
    """Time in (lo, hi) where elevation = thr, for 1-d rows with f(lo) < thr ≤ f(hi).

    ``lo`` may be after ``hi`` (a sunset). Newton steps with the analytic rate
    de/dt = −cos φ cos δ sin H·ω / cos e, falling back to bisection whenever
    a step leaves the bracket; converged rows drop out of the iteration.
    """
    lo, hi, t, lat, lon = (np.array(v, dtype=float) for v in (lo, hi, guess, lat, lon))
    out = t.copy()
    active = np.arange(t.size)
    for _ in range(iters):
        if active.size == 0:
            break
        ta, la, oa = t[active], lat[active], lon[active]
        el, _, dec, ha = sun_at(grid, ta, la, oa)
        f = el - thr
        above = f >= 0.0
        hi[active] = np.where(above, ta, hi[active])
        lo[active] = np.where(above, lo[active], ta)
        rate = np.degrees(-np.cos(np.radians(la)) * np.cos(dec) * np.sin(ha) * SOLAR_RATE
                          / np.maximum(np.cos(np.radians(el)), 1e-9))
        with np.errstate(divide="ignore", invalid="ignore"):
            step = ta - f / rate
        l, h = lo[active], hi[active]
        inside = np.isfinite(step) & ((step - l) * (step - h) < 0.0)
        t_new = np.where(inside, step, 0.5 * (l + h))
        t[active] = t_new
        out[active] = t_new
        active = active[np.abs(t_new - ta) >= tol_s]
    return out
