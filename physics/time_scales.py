"""Time scales for the ephemeris: TAI − UTC (leap seconds) and UT1 − UTC (IERS).

TAI − UTC is ERFA's leap-second table (with the drifting offsets of the
early UTC, 1960–1971). UT1 − UTC comes from the IERS table bundled in
``astropy-iers-data`` (``finals2000A.all`` with the IERS-B ``eopc04``
values substituted where they exist), read once, linearly interpolated and
clamped at both ends of the table: exactly what Astropy does offline
(:func:`physics.ephemeris_reference.configure_astropy_offline`).
"""

from __future__ import annotations

import functools

import numpy as np

from physics.utc import parse_utc, split_days_since_j2000

__all__ = ["MJD_J2000", "TT_MINUS_TAI_S", "split_utc", "tai_minus_utc_s", "ut1_minus_utc_from_split",
           "ut1_minus_utc_s"]

#: TT − TAI [s] (exact by definition).
TT_MINUS_TAI_S = 32.184
#: Modified Julian Date of J2000.0 (2000-01-01T12:00 TT) [d].
MJD_J2000 = 51544.5


def split_utc(t):
    """split_days_since_j2000 that keeps 0-d inputs as 0-d arrays."""
    t = np.asarray(t, dtype="datetime64[ns]")
    days, frac = split_days_since_j2000(t.reshape(-1))
    return days.reshape(t.shape), frac.reshape(t.shape)


def tai_minus_utc_s(utc) -> np.ndarray:
    """TAI − UTC [s]: the leap-second table, as ERFA's ``dat`` gives it.

    Before 1960 it is 0 (no UTC yet; ERFA's convention); 1960–1971 uses the
    drifting offsets of the early UTC; from 1972 the integer leap seconds.
    No leap second has been announced after 2017-01-01 (IERS Bulletin C 71).

    Parameters
    ----------
    utc : datetime64 or array of datetime64 or str
        UTC times.

    Returns
    -------
    numpy.ndarray
        TAI − UTC [s].

    References
    ----------
    .. [1] IERS Bulletin C; SOFA/ERFA ``dat.c`` (release 2023-10-11).
    """
    days, frac = split_utc(parse_utc(utc))
    mjd = days + MJD_J2000 + frac  # float64, ample for a step function
    i = np.searchsorted(_LEAP_MJD, mjd, side="right") - 1
    out = np.where(i >= 0, _LEAP_DAT[np.maximum(i, 0)], 0.0)
    drift = np.where(i >= 0, _LEAP_DRIFT[np.maximum(i, 0)], 0.0)
    ref = np.where(i >= 0, _LEAP_DRIFT_MJD[np.maximum(i, 0)], 0.0)
    return np.asarray(out + (mjd - ref) * drift)


@functools.cache
def _ut1_table() -> tuple[np.ndarray, np.ndarray]:
    """(MJD [d], UT1−UTC [s]) rows as Astropy's ``IERS_Auto`` builds them offline."""
    import astropy_iers_data as aid  # data-only package: light import

    mjd, a, b = [], [], []
    with open(aid.IERS_A_FILE) as fh:
        for line in fh:
            ua, pm_flag = line[58:68].strip(), line[16:17].strip()
            if not ua or not pm_flag:
                continue  # date-only rows at the end of the file
            mjd.append(float(line[7:15]))
            a.append(float(ua))
            ub = line[154:165].strip()
            b.append(float(ub) if ub else np.nan)
    mjd, ut1, b = np.array(mjd), np.array(a), np.array(b)
    has_b = np.isfinite(b)
    ut1[has_b] = b[has_b]
    # Astropy overwrites the IERS-A file's B values with the IERS-B C04 series.
    c04 = np.loadtxt(aid.IERS_B_FILE, comments="#", usecols=(4, 7))
    j = np.searchsorted(c04[:, 0], mjd)
    j = np.minimum(j, len(c04) - 1)
    same = has_b & (c04[j, 0] == mjd)
    ut1[same] = c04[j[same], 1]
    mjd.setflags(write=False)
    ut1.setflags(write=False)
    return mjd, ut1


def ut1_minus_utc_s(utc) -> np.ndarray:
    """UT1 − UTC [s] from the IERS table bundled in ``astropy-iers-data``.

    Linear interpolation between daily values, with leap-second jumps removed
    before interpolating; outside the table (before 1973-01-02, after the
    end of the predictions) the first or last value is used. This reproduces
    Astropy's ``IERS_Auto`` with :func:`configure_astropy_offline`.

    Takes UTC times as :func:`tai_minus_utc_s` does and returns UT1 − UTC [s]
    as a ``numpy.ndarray`` of their shape.

    References
    ----------
    .. [1] IERS Rapid Service/Prediction Centre, ``finals2000A.all``; IERS EOP
       20 C04 series (``eopc04.1962-now``).
    """
    days, frac = split_utc(parse_utc(utc))
    return ut1_minus_utc_from_split(days, frac)


def ut1_minus_utc_from_split(days, frac):
    """UT1 − UTC [s] at (whole days, day fraction) since J2000.0, as :func:`ut1_minus_utc_s`."""
    tab_mjd, tab = _ut1_table()
    mjd = days + MJD_J2000 + frac
    i = np.searchsorted(tab_mjd, mjd, side="right")
    i1 = np.clip(i, 1, len(tab_mjd) - 1)
    i0 = i1 - 1
    step = tab[i1] - tab[i0]
    step = step - np.round(step)  # a leap second is a jump, not a slope
    val = tab[i0] + (mjd - tab_mjd[i0]) / (tab_mjd[i1] - tab_mjd[i0]) * step
    val = np.where(i == 0, tab[0], val)
    return np.asarray(np.where(i == len(tab_mjd), tab[-1], val))


# TAI−UTC: (MJD from which it applies, offset [s], drift reference MJD, drift [s/d]).
# ERFA dat.c; before 1972 UTC drifted against TAI: offset + (MJD − ref)·drift.
_LEAP = np.array([
    (36934, 1.4178180, 37300, 0.0012960),  # 1960-01-01
    (37300, 1.4228180, 37300, 0.0012960),  # 1961-01-01
    (37512, 1.3728180, 37300, 0.0012960),  # 1961-08-01
    (37665, 1.8458580, 37665, 0.0011232),  # 1962-01-01
    (38334, 1.9458580, 37665, 0.0011232),  # 1963-11-01
    (38395, 3.2401300, 38761, 0.0012960),  # 1964-01-01
    (38486, 3.3401300, 38761, 0.0012960),  # 1964-04-01
    (38639, 3.4401300, 38761, 0.0012960),  # 1964-09-01
    (38761, 3.5401300, 38761, 0.0012960),  # 1965-01-01
    (38820, 3.6401300, 38761, 0.0012960),  # 1965-03-01
    (38942, 3.7401300, 38761, 0.0012960),  # 1965-07-01
    (39004, 3.8401300, 38761, 0.0012960),  # 1965-09-01
    (39126, 4.3131700, 39126, 0.0025920),  # 1966-01-01
    (39887, 4.2131700, 39126, 0.0025920),  # 1968-02-01
    (41317, 10.0, 0, 0.0),  # 1972-01-01
    (41499, 11.0, 0, 0.0),  # 1972-07-01
    (41683, 12.0, 0, 0.0),  # 1973-01-01
    (42048, 13.0, 0, 0.0),  # 1974-01-01
    (42413, 14.0, 0, 0.0),  # 1975-01-01
    (42778, 15.0, 0, 0.0),  # 1976-01-01
    (43144, 16.0, 0, 0.0),  # 1977-01-01
    (43509, 17.0, 0, 0.0),  # 1978-01-01
    (43874, 18.0, 0, 0.0),  # 1979-01-01
    (44239, 19.0, 0, 0.0),  # 1980-01-01
    (44786, 20.0, 0, 0.0),  # 1981-07-01
    (45151, 21.0, 0, 0.0),  # 1982-07-01
    (45516, 22.0, 0, 0.0),  # 1983-07-01
    (46247, 23.0, 0, 0.0),  # 1985-07-01
    (47161, 24.0, 0, 0.0),  # 1988-01-01
    (47892, 25.0, 0, 0.0),  # 1990-01-01
    (48257, 26.0, 0, 0.0),  # 1991-01-01
    (48804, 27.0, 0, 0.0),  # 1992-07-01
    (49169, 28.0, 0, 0.0),  # 1993-07-01
    (49534, 29.0, 0, 0.0),  # 1994-07-01
    (50083, 30.0, 0, 0.0),  # 1996-01-01
    (50630, 31.0, 0, 0.0),  # 1997-07-01
    (51179, 32.0, 0, 0.0),  # 1999-01-01
    (53736, 33.0, 0, 0.0),  # 2006-01-01
    (54832, 34.0, 0, 0.0),  # 2009-01-01
    (56109, 35.0, 0, 0.0),  # 2012-07-01
    (57204, 36.0, 0, 0.0),  # 2015-07-01
    (57754, 37.0, 0, 0.0),  # 2017-01-01
])
_LEAP_MJD, _LEAP_DAT, _LEAP_DRIFT_MJD, _LEAP_DRIFT = (_LEAP[:, k].copy() for k in range(4))
