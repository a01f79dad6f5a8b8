"""Area-preserving sampling of the sphere (Arvo 1995) and the paper's day sampler.

Training locations are uniform over the Earth's surface: a latitude/longitude
grid would overweight the poles. Arvo's bijection maps the unit square onto
a spherical triangle preserving area, so stratified points in the square
stay stratified and uniform by area on the sphere. The globe is covered by
the 20 equal-area faces of an icosahedron.

Points are on the unit sphere; latitudes returned from them are spherical
latitudes used as geodetic ones (uniform by area on a sphere, which is what
the paper's sampler does; the WGS84 area element differs by < 0.7 %).
"""

from __future__ import annotations

import numpy as np
import jax.numpy as jnp

from physics.validate import require_finite, require_range
from physics.geodesy import latlon_from_unit_vector

__all__ = [
    "arvo_map",
    "icosahedron",
    "sample_days",
    "sample_globe",
    "sample_latlon_box",
    "sample_spherical_triangles",
    "spherical_triangle_area",
]


def _normalize(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def _vertex_angle(a, b, c):
    """Interior angle at vertex a of the spherical triangle abc [rad]."""
    # Tangent directions at a toward b and toward c.
    tb = _normalize(b - jnp.sum(a * b, -1, keepdims=True) * a)
    tc = _normalize(c - jnp.sum(a * c, -1, keepdims=True) * a)
    return jnp.arccos(jnp.clip(jnp.sum(tb * tc, -1), -1.0, 1.0))


def spherical_triangle_area(a, b, c):
    """Area of spherical triangles on the unit sphere [sr].

    Parameters
    ----------
    a, b, c : array_like
        ``[..., 3]`` unit vectors of the vertices.

    Returns
    -------
    jax.Array
        Solid angle ``2·atan2(|a·(b×c)|, 1 + a·b + b·c + c·a)`` [sr].

    References
    ----------
    .. [1] A. Van Oosterom and J. Strackee, "The solid angle of a plane
       triangle", IEEE Trans. Biomed. Eng. BME-30(2), 125–126 (1983).
    """
    a, b, c = (jnp.asarray(v) for v in (a, b, c))
    num = jnp.abs(jnp.sum(a * jnp.cross(b, c), -1))
    den = 1.0 + jnp.sum(a * b, -1) + jnp.sum(b * c, -1) + jnp.sum(c * a, -1)
    return 2.0 * jnp.arctan2(num, den)


def arvo_map(u, v, a, b, c):
    """Map points of the unit square onto a spherical triangle, preserving area.

    Parameters
    ----------
    u, v : array_like
        Coordinates in [0, 1]² (broadcast together); uniform (u, v) give
        points uniform by area in the triangle.
    a, b, c : array_like
        ``[..., 3]`` unit vectors of the triangle's vertices (broadcast with u, v).

    Returns
    -------
    jax.Array
        ``[..., 3]`` unit vectors inside the triangle. u sweeps the sub-area
        from edge ab (u = 0) to the whole triangle (u = 1); v moves from b
        (v = 0) toward the edge ac (v = 1).

    References
    ----------
    .. [1] J. Arvo, "Stratified sampling of spherical triangles",
       Proc. SIGGRAPH '95, 437–438 (1995). doi:10.1145/218380.218500
    """
    a, b, c = (jnp.asarray(x) for x in (a, b, c))
    u, v = jnp.asarray(u)[..., None], jnp.asarray(v)[..., None]
    alpha = _vertex_angle(a, b, c)[..., None]
    area = spherical_triangle_area(a, b, c)[..., None]
    cos_c = jnp.sum(a * b, -1, keepdims=True)           # c = arc ab
    # Sub-triangle a, b, c_hat of area u·area (Arvo's steps 1–5).
    sub = u * area
    s, t = jnp.sin(sub - alpha), jnp.cos(sub - alpha)
    p = t - jnp.cos(alpha)
    q_ = s + jnp.sin(alpha) * cos_c
    q = ((q_ * t - p * s) * jnp.cos(alpha) - q_) / ((q_ * s + p * t) * jnp.sin(alpha))
    q = jnp.clip(q, -1.0, 1.0)
    c_perp = _normalize(c - jnp.sum(c * a, -1, keepdims=True) * a)
    c_hat = q * a + jnp.sqrt(1.0 - q * q) * c_perp
    # Along the arc from b toward c_hat, uniform in cos of the distance from b (steps 6–7).
    z = 1.0 - v * (1.0 - jnp.sum(c_hat * b, -1, keepdims=True))
    z = jnp.clip(z, -1.0, 1.0)
    d = c_hat - jnp.sum(c_hat * b, -1, keepdims=True) * b
    dn = jnp.linalg.norm(d, axis=-1, keepdims=True)
    d = d / jnp.maximum(dn, 1e-30)
    return z * b + jnp.sqrt(1.0 - z * z) * d


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """The regular icosahedron inscribed in the unit sphere.

    Returns
    -------
    vertices : numpy.ndarray
        ``[12, 3]`` unit vectors; two of them at the poles.
    faces : numpy.ndarray
        ``[20, 3]`` vertex indices, counter-clockwise seen from outside.
        The 20 spherical faces have equal areas 4π/20.
    """
    # Poles, two rings of five at latitude ±atan(1/2), staggered by 36°.
    lat = np.arctan(0.5)
    lon_up = np.radians(np.arange(5) * 72.0)
    lon_dn = lon_up + np.radians(36.0)
    ring = lambda la, lo: np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo),  # noqa: E731
                                    np.full_like(lo, np.sin(la))], -1)
    verts = np.concatenate([[[0.0, 0.0, 1.0]], ring(lat, lon_up), ring(-lat, lon_dn),
                            [[0.0, 0.0, -1.0]]])
    faces = []
    for i in range(5):
        j = (i + 1) % 5
        up_i, up_j, dn_i, dn_j = 1 + i, 1 + j, 6 + i, 6 + j
        faces += [(0, up_i, up_j), (up_i, dn_i, up_j), (up_j, dn_i, dn_j), (11, dn_j, dn_i)]
    faces = np.array(faces)
    # Orient counter-clockwise seen from outside.
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    flip = np.sum(np.cross(b - a, c - a) * (a + b + c), -1) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return verts, faces


def _stratified_unit_square(k: int, rng: np.random.Generator) -> np.ndarray:
    """k points in [0,1)², one per row and per column stratum (Latin hypercube)."""
    u = (rng.permutation(k) + rng.random(k)) / k
    v = (rng.permutation(k) + rng.random(k)) / k
    return np.stack([u, v], -1)


def _check_n(n) -> int:
    if int(n) != n or n < 0:
        raise ValueError(f"n must be a non-negative integer (got {n})")
    return int(n)


def sample_spherical_triangles(n: int, rng: np.random.Generator, vertices):
    """``n`` stratified points uniform by area over a set of spherical triangles.

    Parameters
    ----------
    n : int
        Number of points.
    rng : numpy.random.Generator
        Seeded source of randomness.
    vertices : array_like
        ``[K, 3, 3]`` unit vectors of the K triangles' vertices.

    Returns
    -------
    points : jax.Array
        ``[n, 3]`` unit vectors.
    triangle : numpy.ndarray
        ``[n]`` index of the triangle each point lies in.

    Notes
    -----
    Each triangle gets ``floor(n·area_k/total)`` points plus, for the
    remainder, one more in triangles drawn with probability proportional to
    the leftover fractions (systematic allocation: no triangle is ever off by
    more than one point from its expected share). Inside a triangle the
    unit-square points are a Latin hypercube, mapped by :func:`arvo_map`.
    """
    n = _check_n(n)
    tri = np.asarray(vertices, dtype=float)
    if tri.ndim != 3 or tri.shape[1:] != (3, 3):
        raise ValueError(f"vertices must have shape [K, 3, 3] (got {tri.shape})")
    require_finite("vertices", tri)
    tri = tri / np.linalg.norm(tri, axis=-1, keepdims=True)
    area = np.asarray(spherical_triangle_area(tri[:, 0], tri[:, 1], tri[:, 2]), dtype=float)
    if np.any(area <= 0.0):
        raise ValueError("every triangle needs a positive area (distinct, non-collinear vertices)")
    share = n * area / area.sum()
    counts = np.floor(share).astype(np.int64)
    rest = n - counts.sum()
    if rest:
        frac = share - counts
        extra = rng.choice(len(tri), size=rest, replace=False, p=frac / frac.sum())
        counts[extra] += 1
    which = np.repeat(np.arange(len(tri)), counts)
    uv = np.concatenate([_stratified_unit_square(int(k), rng) for k in counts])
    t = tri[which]
    pts = arvo_map(uv[:, 0], uv[:, 1], t[:, 0], t[:, 1], t[:, 2])
    return pts, which


def sample_globe(n: int, rng: np.random.Generator):
    """``n`` stratified locations uniform by area over the whole globe.

    Parameters
    ----------
    n : int
        Number of locations (multiples of 20 fill the icosahedron's faces equally).
    rng : numpy.random.Generator
        Seeded source of randomness.

    Returns
    -------
    lat_deg, lon_deg : numpy.ndarray
        ``[n]`` latitude [°] and longitude in (−180, 180] [°].

    References
    ----------
    .. [1] Arvo (1995), see :func:`arvo_map`; the paper ("we adopt the
       area-preserving sampler of Arvo").
    """
    verts, faces = icosahedron()
    pts, _ = sample_spherical_triangles(n, rng, verts[faces])
    lat, lon = latlon_from_unit_vector(pts)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)


def sample_latlon_box(n: int, rng: np.random.Generator, lat_min_deg: float, lat_max_deg: float,
                      lon_min_deg: float, lon_max_deg: float):
    """``n`` stratified locations uniform by area inside a latitude/longitude box.

    Parameters
    ----------
    n : int
        Number of locations.
    rng : numpy.random.Generator
        Seeded source of randomness.
    lat_min_deg, lat_max_deg : float
        Latitude bounds [°], ``lat_min < lat_max``.
    lon_min_deg, lon_max_deg : float
        Longitude bounds [°]; ``lon_max < lon_min`` crosses the antimeridian.

    Returns
    -------
    lat_deg, lon_deg : numpy.ndarray
        ``[n]`` [°], longitudes in [−180, 180).

    Notes
    -----
    A box is bounded by parallels, which are not great circles, so it is not
    a union of spherical triangles; the exact inverse CDF of the area element
    (uniform in sin φ and in λ) is used instead, on a Latin hypercube.
    """
    n = _check_n(n)
    require_range("lat_min_deg", lat_min_deg, -90.0, 90.0, unit="°")
    require_range("lat_max_deg", lat_max_deg, -90.0, 90.0, unit="°")
    require_finite("lon_min_deg", lon_min_deg)
    require_finite("lon_max_deg", lon_max_deg)
    if not lat_min_deg < lat_max_deg:
        raise ValueError(f"lat_min_deg must be < lat_max_deg (got {lat_min_deg}, {lat_max_deg})")
    width = (lon_max_deg - lon_min_deg) % 360.0 or 360.0
    uv = _stratified_unit_square(n, rng)
    s0, s1 = np.sin(np.radians(lat_min_deg)), np.sin(np.radians(lat_max_deg))
    lat = np.degrees(np.arcsin(np.clip(s0 + uv[:, 0] * (s1 - s0), -1.0, 1.0)))
    lon = (lon_min_deg + uv[:, 1] * width + 180.0) % 360.0 - 180.0
    return lat, lon


def sample_days(year: int, rng: np.random.Generator, bin_days: int = 4, n_draws: int | None = None):
    """The paper's day sampler: the year in ``bin_days``-day bins, one random day per bin.

    Parameters
    ----------
    year : int
        Calendar year (UTC dates).
    rng : numpy.random.Generator
        Seeded source of randomness.
    bin_days : int
        Bin length [d] (the paper: 4, so successive days differ by ≤ 7 days).
    n_draws : int or None
        Independent draws; None gives one.

    Returns
    -------
    numpy.ndarray of datetime64[D]
        ``[n_bins]`` (or ``[n_draws, n_bins]``) increasing dates; the last bin
        is shorter when the year's length is not a multiple of ``bin_days``.

    References
    ----------
    .. [1] The paper, "The year is divided into four-day bins; from each bin
       we pick one random day".
    """
    if int(year) != year or not 1 <= year <= 9999:
        raise ValueError(f"year must be an integer in 1..9999 (got {year})")
    if int(bin_days) != bin_days or not 1 <= bin_days <= 183:
        raise ValueError(f"bin_days must be an integer in 1..183 (got {bin_days})")
    first = np.datetime64(f"{int(year):04d}-01-01", "D")
    after = np.datetime64(f"{int(year) + 1:04d}-01-01", "D")
    n_days = int((after - first) / np.timedelta64(1, "D"))
    starts = np.arange(0, n_days, int(bin_days))
    lengths = np.minimum(int(bin_days), n_days - starts)
    shape = (len(starts),) if n_draws is None else (_check_n(n_draws), len(starts))
    offset = np.floor(rng.random(shape) * lengths).astype(np.int64)
    return first + (starts + offset) * np.timedelta64(1, "D")
