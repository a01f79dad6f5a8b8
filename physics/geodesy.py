"""WGS84 geodesy: geodesic distance and direct problem, unit vectors, error ellipses.

Reported distances and errors use the ellipsoidal geodesic (Karney's
algorithm through ``geographiclib``, accurate to 15 nm). The great-circle
distance on a sphere is offered only as a smooth, differentiable stand-in
for losses; it is off by up to ~0.5 % and is never used in reported errors.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from physics.validate import is_traced, require_finite, require_range

__all__ = [
    "MEAN_EARTH_RADIUS_KM",
    "WGS84_A_KM",
    "WGS84_E2",
    "WGS84_F",
    "ellipse_km",
    "geodesic_direct",
    "geodesic_distance_km",
    "great_circle_distance_km",
    "km_per_degree",
    "latlon_from_unit_vector",
    "unit_vector_from_latlon",
]

#: WGS84 semi-major axis [km] and flattening (NIMA TR8350.2).
WGS84_A_KM = 6378.137
WGS84_F = 1.0 / 298.257223563
#: First eccentricity squared of WGS84.
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: IUGG mean Earth radius R1 = (2a + b)/3 [km] (Moritz 1980, Geodetic Reference System).
MEAN_EARTH_RADIUS_KM = 6371.0088


def _geodesic():
    from geographiclib.geodesic import Geodesic

    return Geodesic.WGS84


def _check_latlon(lat, lon, suffix=""):
    require_range("latitude" + suffix, lat, -90.0, 90.0, unit="°")
    require_finite("longitude" + suffix, lon)


def geodesic_distance_km(lat1_deg, lon1_deg, lat2_deg, lon2_deg) -> np.ndarray:
    """Shortest distance on the WGS84 ellipsoid between two points [km].

    Parameters
    ----------
    lat1_deg, lon1_deg, lat2_deg, lon2_deg : array_like
        Geodetic latitudes and longitudes [°], broadcast together.

    Returns
    -------
    numpy.ndarray
        Geodesic distance [km], the broadcast shape.

    References
    ----------
    .. [1] C. F. F. Karney, "Algorithms for geodesics", J. Geodesy 87, 43–55
       (2013). doi:10.1007/s00190-012-0578-z
    """
    _check_latlon(lat1_deg, lon1_deg, " 1")
    _check_latlon(lat2_deg, lon2_deg, " 2")
    a, b, c, d = np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                       for v in (lat1_deg, lon1_deg, lat2_deg, lon2_deg)))
    g = _geodesic()
    flat = [g.Inverse(*p, outmask=g.DISTANCE)["s12"]
            for p in zip(a.ravel().tolist(), b.ravel().tolist(), c.ravel().tolist(),
                         d.ravel().tolist())]
    return np.asarray(np.asarray(flat, dtype=float).reshape(a.shape) / 1000.0)


def geodesic_direct(lat_deg, lon_deg, azimuth_deg, distance_km):
    """Point reached by travelling a geodesic from a start point (WGS84 direct problem).

    Parameters
    ----------
    lat_deg, lon_deg : array_like
        Start point [°].
    azimuth_deg : array_like
        Initial azimuth from north toward east [°].
    distance_km : array_like
        Distance along the geodesic [km] (negative goes backwards).

    Returns
    -------
    lat2_deg, lon2_deg, azimuth2_deg : numpy.ndarray
        End point [°] (longitude in [−180, 180]) and forward azimuth there [°].

    References
    ----------
    .. [1] Karney (2013), see :func:`geodesic_distance_km`.
    """
    _check_latlon(lat_deg, lon_deg)
    require_finite("azimuth_deg", azimuth_deg)
    require_finite("distance_km", distance_km)
    arrs = np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                 for v in (lat_deg, lon_deg, azimuth_deg, distance_km)))
    g = _geodesic()
    out = np.empty((3, arrs[0].size))
    for i, (la, lo, az, s) in enumerate(zip(*(x.ravel().tolist() for x in arrs))):
        r = g.Direct(la, lo, az, s * 1000.0)
        out[:, i] = r["lat2"], r["lon2"], r["azi2"]
    shape = arrs[0].shape
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)


def unit_vector_from_latlon(lat_deg, lon_deg):
    """Unit vector of a latitude/longitude on the sphere, ``[..., 3]``.

    x toward (0°, 0°), y toward (0°, 90° E), z toward the north pole. The
    latitude is used as a spherical latitude (the direction of the ellipsoid
    normal, not the geocentric direction), which is what sampling and
    spherical losses want.

    Parameters
    ----------
    lat_deg, lon_deg : array_like
        Latitude and longitude [°].

    Returns
    -------
    jax.Array
        ``[..., 3]`` unit vectors [1].
    """
    _check_latlon(lat_deg, lon_deg)
    phi, lam = jnp.radians(jnp.asarray(lat_deg)), jnp.radians(jnp.asarray(lon_deg))
    phi, lam = jnp.broadcast_arrays(phi, lam)
    return jnp.stack([jnp.cos(phi) * jnp.cos(lam), jnp.cos(phi) * jnp.sin(lam),
                      jnp.sin(phi)], axis=-1)


def latlon_from_unit_vector(v):
    """Latitude and longitude [°] of (not necessarily unit) vectors ``[..., 3]``.

    Parameters
    ----------
    v : array_like
        ``[..., 3]`` vectors, x toward (0°, 0°), z toward the north pole.

    Returns
    -------
    lat_deg, lon_deg : jax.Array
        Latitude in [−90, 90] and longitude in (−180, 180] [°].
    """
    v = jnp.asarray(v)
    if v.shape[-1:] != (3,):
        raise ValueError(f"vectors must have a last axis of length 3 (got shape {v.shape})")
    require_finite("vector", v)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    lat = jnp.degrees(jnp.arctan2(z, jnp.hypot(x, y)))
    return lat, jnp.degrees(jnp.arctan2(y, x))


def great_circle_distance_km(lat1_deg, lon1_deg, lat2_deg, lon2_deg,
                             radius_km: float = MEAN_EARTH_RADIUS_KM):
    """Great-circle distance on a sphere [km]: smooth and differentiable, for losses.

    An APPROXIMATION of the WGS84 geodesic (errors up to ~0.5 %); reported
    errors use :func:`geodesic_distance_km`.

    Parameters
    ----------
    lat1_deg, lon1_deg, lat2_deg, lon2_deg : array_like
        Latitudes and longitudes [°].
    radius_km : float
        Sphere radius [km]; default the IUGG mean Earth radius.

    Returns
    -------
    jax.Array
        Distance [km].

    Notes
    -----
    ``R·atan2(|u×v|, u·v)`` (well conditioned for small and antipodal
    separations, unlike ``arccos``); a 1e-30 floor inside the norm keeps the
    gradient finite when the points coincide.

    References
    ----------
    .. [1] T. Vincenty, "Direct and inverse solutions of geodesics on the
       ellipsoid", Survey Review 23(176), 88–93 (1975), eq. for the sphere.
    """
    u = unit_vector_from_latlon(lat1_deg, lon1_deg)
    v = unit_vector_from_latlon(lat2_deg, lon2_deg)
    c = jnp.cross(u, v)
    s = jnp.sqrt(jnp.sum(c * c, axis=-1) + 1e-30)
    return radius_km * jnp.arctan2(s, jnp.sum(u * v, axis=-1))


def km_per_degree(lat_deg):
    """Length of one degree of latitude and of longitude on WGS84 [km/°].

    Parameters
    ----------
    lat_deg : array_like
        Geodetic latitude [°].

    Returns
    -------
    north_km, east_km : jax.Array
        ``M·π/180`` and ``N·cos φ·π/180`` with the meridional (M) and prime
        vertical (N) radii of curvature: 110.574 and 111.320 km at the equator.

    References
    ----------
    .. [1] NIMA TR8350.2 (2000), §4 (radii of curvature of the ellipsoid).
    """
    require_range("latitude", lat_deg, -90.0, 90.0, unit="°")
    return _km_per_degree(lat_deg)


@jax.jit
def _km_per_degree(lat_deg):
    """The arithmetic of :func:`km_per_degree` as one compiled program (host callers: one compile, not seven)."""
    phi = jnp.radians(jnp.asarray(lat_deg))
    w2 = 1.0 - WGS84_E2 * jnp.sin(phi) ** 2
    m = WGS84_A_KM * (1.0 - WGS84_E2) / w2 ** 1.5
    n = WGS84_A_KM / jnp.sqrt(w2)
    rad = math.pi / 180.0
    return m * rad, n * jnp.cos(phi) * rad


def ellipse_km(lat_deg, cov_latlon_deg2):
    """North–south / east–west errors and error ellipse of a lat/lon covariance.

    Parameters
    ----------
    lat_deg : array_like
        Latitude of the estimate [°] (sets the km per degree), shape ``[...]``.
    cov_latlon_deg2 : array_like
        Covariance of (latitude, longitude), ``[..., 2, 2]`` [°²].

    Returns
    -------
    sigma_ns_km, sigma_ew_km : jax.Array
        1-σ north–south and east–west errors [km].
    semi_major_km, semi_minor_km : jax.Array
        1-σ semi-axes of the error ellipse [km].
    orientation_deg : jax.Array
        Azimuth of the major axis, from north toward east, in [0, 180) [°].

    Notes
    -----
    Linearised: the covariance is mapped with the local Jacobian
    ``diag(km/° north, km/° east)`` (:func:`km_per_degree`), valid while
    the errors are small against the Earth's curvature. The ellipse is the
    eigen-decomposition of the 2×2 covariance in (north, east) km².

    References
    ----------
    .. [1] NIMA TR8350.2 (2000), §4; W. H. Press et al., Numerical Recipes,
       3rd ed. (2007), §15.6 (confidence ellipses from a covariance).
    """
    cov = jnp.asarray(cov_latlon_deg2)
    if cov.shape[-2:] != (2, 2):
        raise ValueError(f"cov_latlon_deg2 must have shape [..., 2, 2] (got {cov.shape})")
    require_finite("cov_latlon_deg2", cov)
    c = None if is_traced(cov) else np.asarray(cov)
    if c is not None:
        if np.any(np.abs(c[..., 0, 1] - c[..., 1, 0])
                  > 1e-9 * (np.abs(c[..., 0, 0]) + np.abs(c[..., 1, 1]) + 1e-300)):
            raise ValueError("cov_latlon_deg2 must be symmetric")
        det = c[..., 0, 0] * c[..., 1, 1] - c[..., 0, 1] ** 2
        if np.any(c[..., 0, 0] < 0) or np.any(c[..., 1, 1] < 0) or np.any(
                det < -1e-12 * (c[..., 0, 0] * c[..., 1, 1] + 1e-300)):
            raise ValueError("cov_latlon_deg2 must be positive semi-definite")
    kn, ke = km_per_degree(lat_deg)
    nn = cov[..., 0, 0] * kn * kn
    ee = cov[..., 1, 1] * ke * ke
    ne = 0.5 * (cov[..., 0, 1] + cov[..., 1, 0]) * kn * ke
    mean = 0.5 * (nn + ee)
    half = jnp.sqrt((0.5 * (nn - ee)) ** 2 + ne * ne)
    major = jnp.sqrt(jnp.maximum(mean + half, 0.0))
    minor = jnp.sqrt(jnp.maximum(mean - half, 0.0))
    orientation = jnp.mod(0.5 * jnp.degrees(jnp.arctan2(2.0 * ne, nn - ee)), 180.0)
    return jnp.sqrt(nn), jnp.sqrt(ee), major, minor, orientation
