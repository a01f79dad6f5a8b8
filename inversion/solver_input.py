"""The solver's grid, search region and input preparation (NumPy, before tracing).

The global grid (cached per step and region), the optional lat/lon box, and
the validation and padding of (times, elevations, sigmas, mask) into
fixed-size buckets so one compiled kernel serves many sequence lengths.
"""

from __future__ import annotations

from numbers import Integral, Real

import functools
import math

import jax.numpy as jnp
import numpy as np

from physics.utc import parse_utc
from physics.validate import require_positive, require_range


#: Grid spacing of the global search [°].
DEFAULT_GRID_STEP_DEG = 2.0
#: Scale floor of the grid stage [°]: the largest elevation change between a
#: basin floor and its nearest 2° grid node (√2 · 1°/° · 1°), rounded up.
DEFAULT_GRID_FLOOR_DEG = 2.0
#: Columns per tile in the two-stage selection of grid minima.
_TILE = 15
#: Samples the grid stage evaluates (evenly spaced among the used ones).
GRID_SAMPLES = 16
#: Two refined solutions closer than this are one mode [°].
_SAME_POINT_DEG = 0.2
#: A barrier between two modes must exceed the worse of them by this much in cost (Δχ²/2).
_BARRIER_COST = 0.5
#: Second mode within this Δχ² (in the inflated sigmas) of the best → ambiguous (3σ).
AMBIGUITY_DCHI2 = 9.0
#: Below these the problem is flagged ill-posed.
MIN_SAMPLES = 8
MIN_SPAN_H = 2.0


@functools.lru_cache(maxsize=16)
def _grid(step_deg: Real, region: tuple[float, float, float, float] | None):
    """Cell-centred lat/lon grid over the globe or a region box: (lat[G], lon[G], shape, periodic)."""
    if region is None:
        lat_lo, lat_hi, lon_lo, span = -90.0, 90.0, -180.0, 360.0
    else:
        lat_lo, lat_hi, lon_lo, lon_hi = region
        span = (lon_hi - lon_lo) % 360.0 or 360.0
    n_lat = max(2, math.ceil((lat_hi - lat_lo) / step_deg))
    n_lon = max(2, math.ceil(span / step_deg))
    lats = lat_lo + (np.arange(n_lat) + 0.5) * (lat_hi - lat_lo) / n_lat
    lons = lon_lo + (np.arange(n_lon) + 0.5) * span / n_lon
    lons = np.mod(lons + 180.0, 360.0) - 180.0
    glat, glon = np.meshgrid(lats, lons, indexing="ij")
    return glat.ravel(), glon.ravel(), (n_lat, n_lon), span >= 360.0


def _check_region(region):
    if region is None:
        return None
    try:
        lat_lo, lat_hi, lon_lo, lon_hi = (float(v) for v in region)
    except (TypeError, ValueError):
        raise ValueError("region must be (lat_min, lat_max, lon_min, lon_max) in degrees") from None
    require_range("region latitude", np.array([lat_lo, lat_hi]), -90.0, 90.0, unit="°")
    require_range("region longitude", np.array([lon_lo, lon_hi]), -180.0, 180.0, unit="°")
    if lat_hi <= lat_lo:
        raise ValueError(f"region lat_max {lat_hi} must exceed lat_min {lat_lo}")
    return (lat_lo, lat_hi, lon_lo, lon_hi)


def _box(region) -> np.ndarray:
    """The region as (lat_min, lat_max, lon_min, lon_span) [°]; the whole globe when None."""
    if region is None:
        return np.array([-90.0, 90.0, -180.0, 360.0])
    lat_lo, lat_hi, lon_lo, lon_hi = region
    return np.array([lat_lo, lat_hi, lon_lo, (lon_hi - lon_lo) % 360.0 or 360.0])


def _inside(box, lat, lon):
    dlon = jnp.mod(lon - box[2], 360.0)
    return (lat >= box[0]) & (lat <= box[1]) & (dlon <= box[3])


# ---------------------------------------------------------------------------
# input handling


def _bucket(n: Integral) -> int:
    """Padded length: 64 (the paper's sequence length) or the next multiple of 64, so few kernels compile."""
    return max(64, int(math.ceil(n / 64.0)) * 64)


def _prepare(utc, elevation_deg, sigma_deg, mask):
    """Validate and pad one sequence: (utc_ns[P], elev[P], sigma[P], used[P], n, span_h, grid subset[S])."""
    t = parse_utc(utc)
    if t.ndim != 1:
        t = t.reshape(-1)
    e = np.asarray(elevation_deg, dtype=np.float64).reshape(-1)
    if e.shape != t.shape:
        raise ValueError(f"{t.size} timestamps but {e.size} elevations: give one elevation per time")
    s = np.broadcast_to(np.asarray(sigma_deg, dtype=np.float64), e.shape).copy()
    used = np.isfinite(e) & np.isfinite(s)
    if mask is not None:
        m = np.asarray(mask, dtype=bool).reshape(-1)
        if m.shape != e.shape:
            raise ValueError(f"mask has {m.size} entries for {e.size} samples")
        used &= m
    require_range("elevation_deg", e[used], -90.0, 90.0, unit="°")
    require_positive("sigma_deg", s[used])
    n = int(used.sum())
    if n < 3:
        raise ValueError(f"only {n} usable elevation samples: the solver needs at least 3 "
                         "(two unknowns and one to check them)")
    tu = t[used].astype("int64")
    if np.any(np.diff(tu) <= 0):
        raise ValueError("timestamps must strictly increase; sort the samples by time")
    span_h = float(tu[-1] - tu[0]) / 3.6e12
    p = _bucket(e.size)
    pad = p - e.size
    sub = np.nonzero(used)[0][np.round(np.linspace(0, n - 1, GRID_SAMPLES)).astype(int)]
    t_ns = np.concatenate([t.astype("datetime64[ns]"), np.repeat(t[-1:], pad)])
    e = np.concatenate([np.where(used, e, 0.0), np.zeros(pad)])
    s = np.concatenate([np.where(used, s, 1.0), np.ones(pad)])
    used = np.concatenate([used, np.zeros(pad, bool)])
    return t_ns, e, s, used, n, span_h, sub
