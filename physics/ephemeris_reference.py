"""The reference solar position: Astropy (the paper's choice).

``get_sun`` → ``AltAz`` at the observer with ``pressure = 0``: the apparent
topocentric position without atmospheric refraction. It runs at a few
thousand evaluations per second; the fast path (:mod:`physics.ephemeris`)
is tested against it. Astropy is imported only inside these functions, so
importing :mod:`physics` stays fast.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np

from physics.utc import parse_utc
from physics.validate import require_finite, require_range

__all__ = ["configure_astropy_offline", "sun_position_astropy"]


@functools.cache
def configure_astropy_offline() -> None:
    """Make Astropy work offline and keep working after its IERS-A predictions expire.

    Sets ``astropy.utils.data.conf.allow_internet = False``,
    ``iers.conf.auto_download = False`` and ``iers.conf.auto_max_age = None``.
    With ``astropy-iers-data`` installed, times outside the IERS table then use
    the table's first or last UT1−UTC value instead of downloading or raising.
    Idempotent; the one place in polargeo where this configuration is made.
    """
    from astropy.utils import iers
    from astropy.utils.data import conf as data_conf

    data_conf.allow_internet = False
    iers.conf.auto_download = False
    iers.conf.auto_max_age = None


def sun_position_astropy(utc, lat_deg, lon_deg, height_m=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Apparent topocentric solar elevation and azimuth from Astropy (reference path).

    Takes the arguments of :func:`physics.ephemeris.sun_position` (UTC times
    with a zone; WGS84 latitude, longitude [°] and height [m]), broadcast.

    Returns
    -------
    elevation_deg, azimuth_deg : numpy.ndarray
        Topocentric elevation without refraction [°] and azimuth from north
        toward east in [0, 360) [°], with the broadcast shape of the inputs.

    Notes
    -----
    ``get_sun(t).transform_to(AltAz(obstime=t, location=..., pressure=0))``.
    Times beyond the bundled IERS table raise ERFA "dubious year" and IERS
    polar-motion warnings; they are expected and silenced here.

    References
    ----------
    .. [1] Astropy Collaboration, "The Astropy Project: sustaining and growing
       a community-oriented open-source project and the latest major release
       (v5.0)", ApJ 935, 167 (2022). doi:10.3847/1538-4357/ac7c74
    """
    configure_astropy_offline()
    import astropy.units as u
    from astropy.coordinates import AltAz, EarthLocation, get_sun
    from astropy.time import Time
    from astropy.utils.exceptions import AstropyWarning
    from erfa import ErfaWarning

    t = parse_utc(utc)
    lat, lon, h = (np.asarray(v, dtype=float) for v in (lat_deg, lon_deg, height_m))
    require_range("latitude", lat, -90.0, 90.0, unit="°")
    require_finite("longitude", lon)
    require_finite("height_m", h)
    t, lat, lon, h = np.broadcast_arrays(t, lat, lon, h)
    shape = t.shape
    if t.size == 0:
        return np.zeros(shape), np.zeros(shape)
    with warnings.catch_warnings():
        # "dubious year" (beyond the leap-second table) and IERS polar-motion
        # fallbacks beyond the bundled table: expected, documented above.
        warnings.simplefilter("ignore", AstropyWarning)
        warnings.simplefilter("ignore", ErfaWarning)
        time = Time(t.ravel(), scale="utc")
        loc = EarthLocation.from_geodetic(lon.ravel() * u.deg, lat.ravel() * u.deg,
                                          h.ravel() * u.m)
        altaz = get_sun(time).transform_to(
            AltAz(obstime=time, location=loc, pressure=0.0 * u.hPa))
    return altaz.alt.deg.reshape(shape), altaz.az.deg.reshape(shape)
