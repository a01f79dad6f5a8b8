"""UTC timestamps: parsing (a zone is required) and split Julian dates.

Time is UTC everywhere in polargeo. A timestamp without a zone is an error,
not a guess. Internally times are ``numpy.datetime64[ns]`` (UTC, naive by
numpy's design) and, for float32-safe kernels, split into an integer day
count since J2000.0 plus a day fraction.

Range. ``datetime64[ns]`` only holds 1678-09-21 to 2262-04-11 and silently
wraps outside it, and the ephemeris is only meaningful where Earth's
rotation (UT1 − UTC, ΔT) is known or predictable: every time that enters is
checked against :data:`SUPPORTED_UTC` (outside: a ``ValueError`` that says
the range) and, outside :data:`VERIFIED_UTC` -- the years the fast
ephemeris is compared with Astropy in the tests -- a
:class:`UnverifiedTimeWarning` is issued.
"""

from __future__ import annotations

import datetime as _dt
import warnings
from collections.abc import Iterable

import numpy as np

#: J2000.0 epoch, 2000-01-01T12:00:00 TT, used here as 12:00 UTC (the
#: 64.184 s TT−UTC offset is applied where an algorithm needs TT).
J2000_UTC = np.datetime64("2000-01-01T12:00:00", "ns")
_NS_PER_DAY = 86_400 * 10**9
#: Times the ephemeris supports [first, last) UTC: beyond them ΔT is unknown by minutes and
#: ``datetime64[ns]`` nears its wrap-around (2262).
SUPPORTED_UTC = (_dt.datetime(1800, 1, 1), _dt.datetime(2200, 1, 1))
#: Times the ephemeris is verified for (against Astropy, tests/test_ephemeris.py) [first, last) UTC.
VERIFIED_UTC = (_dt.datetime(1950, 1, 1), _dt.datetime(2101, 1, 1))


class UnverifiedTimeWarning(UserWarning):
    """A time inside the supported range but outside the verified one."""


def _check_range_array(a: np.ndarray) -> None:
    """The range check for datetime64 input (compared in seconds: no wrap-around on the way)."""
    sec = a.astype("datetime64[s]")
    ok = ~np.isnat(sec)
    lo, hi = (np.datetime64(x, "s") for x in SUPPORTED_UTC)
    out = ok & ((sec < lo) | (sec >= hi))
    if np.any(out):
        _check_range(_dt.datetime(2200, 1, 1), np.datetime_as_string(sec[out].ravel()[0]) + "Z")
    vlo, vhi = (np.datetime64(x, "s") for x in VERIFIED_UTC)
    if np.any(ok & ((sec < vlo) | (sec >= vhi))):
        _check_range(_dt.datetime(1900, 1, 1), "")


def _check_range(d: _dt.datetime, original) -> None:
    lo, hi = SUPPORTED_UTC
    if not lo <= d < hi:
        raise ValueError(f"timestamp {original!s} is outside the range the ephemeris supports "
                         f"({lo:%Y-%m-%d} to {hi - _dt.timedelta(days=1):%Y-%m-%d} UTC); check the year")
    vlo, vhi = VERIFIED_UTC
    if not vlo <= d < vhi:
        warnings.warn(f"times outside {vlo.year}-{vhi.year - 1} UTC: the solar ephemeris is verified only within "
                      "those years; results may be less accurate", UnverifiedTimeWarning, stacklevel=3)


def parse_utc(value: str | _dt.datetime | np.datetime64 | Iterable) -> np.ndarray:
    """Parse ISO 8601 timestamps that carry a zone into ``datetime64[ns]`` UTC.

    Parameters
    ----------
    value : str, datetime, numpy.datetime64 or iterable of these
        ``"2025-12-20T15:00:00Z"`` or ``"...+02:00"``. Aware ``datetime``
        objects are converted to UTC. ``numpy.datetime64`` values are taken
        as UTC already (numpy has no zones).

    Returns
    -------
    numpy.ndarray of datetime64[ns]
        0-d for a scalar input, 1-d for an iterable.

    Raises
    ------
    ValueError
        A string or ``datetime`` without a time zone, an unparsable string,
        or a time outside :data:`SUPPORTED_UTC`.

    Warns
    -----
    UnverifiedTimeWarning
        A time outside :data:`VERIFIED_UTC`.
    """
    if isinstance(value, (str, _dt.datetime, np.datetime64)):
        return np.asarray(_parse_one(value), dtype="datetime64[ns]")
    if isinstance(value, np.ndarray) and np.issubdtype(value.dtype, np.datetime64):
        _check_range_array(value)
        return value.astype("datetime64[ns]")
    if not isinstance(value, Iterable):
        raise ValueError(f"not a timestamp: {value!r} (use ISO 8601 with a zone, e.g. 2025-12-20T15:00:00Z)")
    return np.array([_parse_one(v) for v in value], dtype="datetime64[ns]")


def _parse_one(v) -> np.datetime64:
    if isinstance(v, np.datetime64):
        _check_range_array(np.asarray(v))
        return v.astype("datetime64[ns]")
    if isinstance(v, str):
        s = v.strip()
        try:
            d = _dt.datetime.fromisoformat(s.replace("Z", "+00:00").replace("z", "+00:00"))
        except ValueError:
            raise ValueError(f"unparsable timestamp {v!r}: use ISO 8601 with a zone, "
                             "e.g. 2025-12-20T15:00:00Z") from None
    elif isinstance(v, _dt.datetime):
        d = v
    else:
        raise ValueError(f"not a timestamp: {v!r}")
    if d.tzinfo is None or d.utcoffset() is None:
        raise ValueError(f"timestamp {v!s} has no time zone: append 'Z' for UTC "
                         "or an offset such as '+02:00'")
    try:
        d = d.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    except OverflowError:
        raise ValueError(f"timestamp {v!s} is outside the range the ephemeris supports") from None
    _check_range(d, v)
    return np.datetime64(d, "ns")


def format_utc(t) -> str | list[str]:
    """Format ``datetime64`` UTC as ISO 8601 with a ``Z`` suffix (second resolution
    unless sub-second parts are present)."""
    a = np.asarray(t, dtype="datetime64[ns]")
    def one(x):
        s = np.datetime_as_string(x, unit="s" if x.astype("int64") % 10**9 == 0 else "ms")
        return s + "Z"
    if a.ndim == 0:
        return one(a)
    return [one(x) for x in a.ravel()]


def split_days_since_j2000(t) -> tuple[np.ndarray, np.ndarray]:
    """Split UTC times into integer days and a day fraction since J2000.0 (12:00 UTC).

    float32 cannot hold days-since-2000 to better than ~0.4 s near 2050
    (and a single float32 gives ~1° errors in hour angle), so kernels take
    the integer part and the fraction separately.

    Returns
    -------
    days : numpy.ndarray of int64
        Whole days since 2000-01-01T12:00 UTC (floor).
    frac : numpy.ndarray of float64
        Fraction of a day in [0, 1).
    """
    ns = (np.asarray(t, dtype="datetime64[ns]") - J2000_UTC).astype("int64")
    days, rem = np.divmod(ns, _NS_PER_DAY)
    return np.asarray(days), np.asarray(rem / _NS_PER_DAY)
