"""Solar position: a fast, differentiable split of the NREL SPA.

The apparent topocentric position of the sun without atmospheric refraction
(elevation = 90° − zenith, azimuth from north toward east), computed in two
parts:

* :func:`sun_time_terms` evaluates the SPA once per time in float64 NumPy
  and returns the sun's direction in an Earth-fixed frame
  (:class:`SunTimeTerms`); :class:`SunTermsGrid` interpolates those terms
  between nodes for long runs of times;
* :func:`sun_elevation_azimuth` turns them into elevation and azimuth for any
  number of locations with a few multiply-adds in ``jax.numpy``: float32-safe,
  jit-able, ``vmap``-able and differentiable in latitude and longitude (what
  the geolocation solver needs).

The time part lives in :mod:`physics.sun_time`, the coefficient tables in
:mod:`physics.spa_tables`, the time scales
(TAI − UTC, UT1 − UTC) :mod:`physics.time_scales`, and the Astropy reference
this is tested against :mod:`physics.ephemeris_reference`.

References
----------
.. [1] I. Reda and A. Andreas, "Solar position algorithm for solar radiation
   applications", Solar Energy 76 (2004) 577–589.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from physics.geodesy import WGS84_A_KM, WGS84_E2
# The time part is re-exported here: this module is the solar position's public face.
from physics.sun_time import SunTermsGrid, SunTimeTerms, solar_declination_deg, sun_time_terms
from physics.validate import require_finite, require_range

__all__ = [
    "SunTermsGrid",
    "SunTimeTerms",
    "solar_declination_deg",
    "sun_elevation_azimuth",
    "sun_position",
    "sun_time_terms",
]

#: WGS84 semi-major axis [m].
WGS84_A_M = WGS84_A_KM * 1000.0
#: Astronomical unit [m] (IAU 2012 Resolution B2).
AU_M = 149_597_870_700.0


# --------------------------------------------------------------------------
# Fast path, location part: jax.numpy, float32-safe, differentiable
# --------------------------------------------------------------------------

def sun_elevation_azimuth(terms: SunTimeTerms, lat_deg, lon_deg, height_m=0.0):
    """Topocentric solar elevation and azimuth from precomputed time terms.

    Parameters
    ----------
    terms : SunTimeTerms
        From :func:`sun_time_terms`, shape ``[...T]``.
    lat_deg, lon_deg : array_like
        Geodetic (WGS84) latitude and longitude [°], broadcast against the
        terms (e.g. terms ``[T]`` with locations ``[L, 1]`` gives ``[L, T]``).
    height_m : array_like
        Height above the WGS84 ellipsoid [m].

    Returns
    -------
    elevation_deg, azimuth_deg : jax.Array
        Elevation without refraction [°] and azimuth from north toward east in
        [0, 360) [°]. Computed in the floating dtype of ``lat_deg``/``lon_deg``
        (float32 in gives float32 out, accurate to ~1e-5°).

    Notes
    -----
    The topocentric correction of SPA §3.12 (eq. 33–37, the 8.8″ solar
    parallax) in vector form: the observer's geocentric position on the
    WGS84 ellipsoid, in units of the sun's distance, is subtracted from the
    sun's unit vector, and the difference is projected on the local east,
    north and up axes. Elevation is ``atan2(up, horizontal)``, smooth
    everywhere except exactly at the zenith, so gradients with respect to
    latitude and longitude are well defined for optimizers. float32 uses a
    polynomial arctangent accurate to float32 (:func:`_atan2_float32`; XLA's
    CPU ``atan2`` would cost 10× the rest of the kernel); float64 uses
    ``jnp.arctan2``. Validation is skipped under ``jit``/``grad`` (tracers).

    References
    ----------
    .. [1] Reda and Andreas (2004), see :func:`sun_time_terms`.
    .. [2] NIMA TR8350.2, "Department of Defense World Geodetic System 1984"
       (2000): geodetic → geocentric coordinates, eq. 4-14.
    """
    require_range("latitude", lat_deg, -90.0, 90.0, unit="°")
    require_finite("longitude", lon_deg)
    require_finite("height_m", height_m)
    return _topocentric(terms.x, terms.y, terms.z, terms.distance_au, lat_deg, lon_deg, height_m)


@jax.jit
def _topocentric(x, y, z, distance_au, lat_deg, lon_deg, height_m):
    """The arithmetic of :func:`sun_elevation_azimuth`, compiled as one program.

    One XLA program instead of some thirty eager operations: called from
    host code (the sun-track check, the grid search) each eager operation
    would be compiled, or read back from the persistent compilation cache,
    on its own in every fresh process.
    """
    lat = jnp.asarray(lat_deg)
    lon = jnp.asarray(lon_deg)
    dtype = jnp.result_type(lat, lon)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)
    lat, lon = lat.astype(dtype), lon.astype(dtype)
    h = jnp.asarray(height_m, dtype=dtype)
    sx, sy, sz = (jnp.asarray(v, dtype=dtype) for v in (x, y, z))
    # Observer offset per unit sun distance: a / (R·AU) ≈ 4.26e-5 (8.794″).
    k = (WGS84_A_M / AU_M) / jnp.asarray(distance_au, dtype=dtype)

    phi, lam = jnp.radians(lat), jnp.radians(lon)
    sp, cp = jnp.sin(phi), jnp.cos(phi)
    sl, cl = jnp.sin(lam), jnp.cos(lam)
    # Geocentric position of the observer in units of a (WGS84, eq. 4-14).
    n = 1.0 / jnp.sqrt(1.0 - WGS84_E2 * sp * sp)
    rho_eq = (n + h / WGS84_A_M) * cp                   # distance from the axis
    rho_z = (n * (1.0 - WGS84_E2) + h / WGS84_A_M) * sp
    # Its components on the local north and up axes (east is zero).
    p_north = cp * rho_z - sp * rho_eq
    p_up = cp * rho_eq + sp * rho_z

    q = cl * sx + sl * sy                               # sun toward the local meridian
    east = cl * sy - sl * sx
    north = cp * sz - sp * q - k * p_north
    up = cp * q + sp * sz - k * p_up
    # 1e-18 keeps the gradient finite at the zenith (changes elevation < 1e-9 rad).
    horizontal = jnp.sqrt(east * east + north * north + 1e-18)
    atan2 = jnp.arctan2 if dtype == jnp.float64 else _atan2_float32
    elevation = jnp.degrees(atan2(up, horizontal))
    azimuth = jnp.degrees(atan2(east, north))
    return elevation, jnp.where(azimuth < 0.0, azimuth + 360.0, azimuth)


def _atan2_float32(y, x):
    """atan2 to float32 accuracy (≤ 3e-7 rad): Cephes ``atanf`` on min/max ratio.

    XLA's CPU ``atan2`` costs about ten times the rest of the location kernel;
    this polynomial (range reduction at tan(π/8), degree-9 odd minimax) is as
    accurate as float32 itself and differentiable. Used for float32 only;
    float64 keeps ``jnp.arctan2``.

    References
    ----------
    .. [1] S. L. Moshier, Cephes Math Library, ``atanf.c`` (1989);
       "Methods and Programs for Mathematical Functions", Prentice-Hall (1989).
    """
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    a = lo / jnp.maximum(hi, jnp.finfo(hi.dtype).tiny)      # in [0, 1]
    big = a > 0.41421356237309503                            # tan(π/8)
    a = jnp.where(big, (a - 1.0) / (a + 1.0), a)
    z = a * a
    r = ((((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z
          - 3.33329491539e-1) * z * a + a)
    r = jnp.where(big, r + np.float32(np.pi / 4), r)
    r = jnp.where(ay > ax, np.float32(np.pi / 2) - r, r)
    r = jnp.where(x < 0, np.float32(np.pi) - r, r)
    return jnp.where(y < 0, -r, r)


def sun_position(utc, lat_deg, lon_deg, height_m=0.0):
    """Apparent topocentric solar elevation and azimuth (fast path, no refraction).

    ``sun_elevation_azimuth(sun_time_terms(utc), lat_deg, lon_deg, height_m)``:
    the times broadcast elementwise against the locations.

    Parameters
    ----------
    utc : str, datetime64 or array of these
        UTC times (ISO strings must carry a zone).
    lat_deg, lon_deg : array_like
        Geodetic (WGS84) latitude and longitude [°].
    height_m : array_like
        Height above the WGS84 ellipsoid [m].

    Returns
    -------
    elevation_deg, azimuth_deg : jax.Array
        Elevation [°] and azimuth from north toward east [°].

    References
    ----------
    .. [1] Reda and Andreas (2004), see :func:`sun_time_terms`.
    """
    return sun_elevation_azimuth(sun_time_terms(utc), lat_deg, lon_deg, height_m)
