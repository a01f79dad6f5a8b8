"""Figures of an evaluation: world maps with median-error circles, error distributions, elevation curves.

Drawn from the rows of a results report (:mod:`polargeo.results`) with
matplotlib's Agg backend (no display needed). The coastlines are Natural
Earth's 1:110m country outlines shipped with polargeo (``polargeo/data``,
public domain). A method's *median-error circle* is the geodesic circle
around the true site whose radius is that method's median error there: the
points reached by the WGS84 direct problem
(:func:`physics.geodesy.geodesic_direct`) from the site along every azimuth.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery" (the maps of median-error circles per site).
.. [2] Natural Earth, 1:110m Cultural Vectors, Admin 0 – Countries
   (naturalearthdata.com; public domain).
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from formats import atomic_path

__all__ = ["COASTLINE_FILE", "coastline_rings", "elevation_curves_figure", "error_distribution_figure",
           "error_circle", "site_map_figure", "write_figures"]

COASTLINE_FILE = "ne_110m_land.npz"
#: One colour per estimator, in the order they appear (colour-blind safe, Okabe & Ito 2008).
_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")


@functools.lru_cache(maxsize=1)
def coastline_rings() -> list[np.ndarray]:
    """The shipped land outlines: a list of float [n, 2] (longitude, latitude) rings [°]."""
    with resources.as_file(resources.files("polargeo") / "data" / COASTLINE_FILE) as path:
        with np.load(path) as z:
            lonlat, off = z["lonlat"].astype(float), z["offsets"]
    return [lonlat[off[i]:off[i + 1]] for i in range(len(off) - 1)]


def error_circle(lat_deg: float, lon_deg: float, radius_km: float, n: int = 181) -> tuple[np.ndarray, np.ndarray]:
    """Geodesic circle of ``radius_km`` around a point: (lat, lon) [°], lon unwrapped around ``lon_deg``."""
    from physics.geodesy import geodesic_direct

    az = np.linspace(0.0, 360.0, int(n))
    lat, lon, _ = geodesic_direct(np.full_like(az, lat_deg), np.full_like(az, lon_deg), az,
                                  np.full_like(az, float(radius_km)))
    lon = lon_deg + (lon - lon_deg + 180.0) % 360.0 - 180.0
    return lat, lon


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    _pyplot().close(fig)
    return Path(path)


def _colours(estimators: Sequence[str]) -> dict[str, str]:
    return {e: _COLOURS[i % len(_COLOURS)] for i, e in enumerate(estimators)}


def _draw_land(ax, lon0: float) -> None:
    for ring in coastline_rings():
        for shift in (-360.0, 0.0, 360.0):       # a window may straddle the antimeridian
            lon = ring[:, 0] + shift
            if lon.max() < lon0 - 200 or lon.min() > lon0 + 200:
                continue
            ax.fill(lon, ring[:, 1], facecolor="#e6e2d8", edgecolor="#8c8c8c", linewidth=0.4, zorder=1)


def site_map_figure(path, site: str, lat_true: float, lon_true: float,
                    estimates: Mapping[str, Sequence[tuple[float, float]]],
                    median_km: Mapping[str, float | None], title: str | None = None) -> Path:
    """A map around one test site: the truth, every estimate, each method's median-error circle.

    Parameters
    ----------
    path : path
        PNG to write (atomically).
    lat_true, lon_true : float
        The site [°].
    estimates : {estimator: [(lat, lon), ...]}
        Per-sequence estimates [°].
    median_km : {estimator: float or None}
        Radius of each method's circle [km] (None: no circle).
    """
    plt = _pyplot()
    names = list(estimates)
    colours = _colours(names)
    radii = [r for r in median_km.values() if r is not None and math.isfinite(r)]
    # Sized by the median circle: the best methods' circles stay visible, the worst may leave the map.
    half_lat = float(np.clip(1.35 * max(float(np.median(radii)) if radii else 0.0, 150.0) / 111.0, 3.0, 85.0))
    coslat = max(math.cos(math.radians(lat_true)), 0.15)
    half_lon = float(min(half_lat / coslat, 180.0))
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    _draw_land(ax, lon_true)
    for e in names:
        c = colours[e]
        pts = np.array(estimates[e], float).reshape(-1, 2)
        if pts.size:
            lon = lon_true + (pts[:, 1] - lon_true + 180.0) % 360.0 - 180.0
            ax.scatter(lon, pts[:, 0], s=14, color=c, alpha=0.75, zorder=3, linewidths=0)
        r = median_km.get(e)
        if r is not None and math.isfinite(r) and r > 0:
            la, lo = error_circle(lat_true, lon_true, r)
            beyond = " (beyond the map)" if r / 111.0 > half_lat else ""
            ax.plot(lo, la, color=c, linewidth=1.6, zorder=4, label=f"{e}: median {r:.0f} km{beyond}")
        else:
            ax.plot([], [], color=c, label=f"{e}: no estimate")
    ax.plot([lon_true], [lat_true], marker="*", markersize=13, color="k", zorder=5, linestyle="none", label="truth")
    ax.set_xlim(lon_true - half_lon, lon_true + half_lon)
    ax.set_ylim(max(lat_true - half_lat, -90.0), min(lat_true + half_lat, 90.0))
    ax.set_aspect(1.0 / coslat)
    from matplotlib.ticker import FuncFormatter

    # Longitudes are unwrapped around the site; label them in [-180, 180).
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{(x + 180.0) % 360.0 - 180.0:g}"))
    ax.set_xlabel("longitude [°]")
    ax.set_ylabel("latitude [°]")
    ax.set_facecolor("#f4f8fb")
    ax.set_title(title or site)
    ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
    return _save(fig, Path(path))


def error_distribution_figure(path, rows: Sequence[Mapping[str, Any]], group_key: str = "site",
                              title: str | None = None) -> Path:
    """Per group (site or world variant) and estimator: every sequence's error [km], log scale, with medians."""
    plt = _pyplot()
    estimators = list(dict.fromkeys(r["estimator"] for r in rows))
    groups = sorted({r[group_key] for r in rows})
    colours = _colours(estimators)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(groups) * max(1, len(estimators)) ** 0.5 + 2), 4.2))
    width = 0.8 / max(1, len(estimators))
    rng = np.random.default_rng(0)                 # jitter only; seeded so the figure is reproducible
    for j, e in enumerate(estimators):
        for i, g in enumerate(groups):
            err = np.array([r["error_km"] for r in rows if r[group_key] == g and r["estimator"] == e
                            and r["error_km"] is not None], float)
            x = i - 0.4 + width * (j + 0.5)
            if err.size:
                ax.scatter(x + rng.uniform(-0.3, 0.3, err.size) * width, np.maximum(err, 0.1), s=12,
                           color=colours[e], alpha=0.7, linewidths=0)
                ax.hlines(np.median(np.maximum(err, 0.1)), x - width / 2, x + width / 2, color=colours[e], linewidth=2)
        ax.plot([], [], "s", color=colours[e], label=e)
    ax.set_yscale("log")
    ax.set_xticks(range(len(groups)), groups, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("geodesic error [km] (bar: median)")
    for t in (100, 1000):
        ax.axhline(t, color="#999999", linewidth=0.6, linestyle=":")
    ax.legend(fontsize=7, ncol=min(3, len(estimators)))
    ax.set_title(title or "error per sequence")
    return _save(fig, Path(path))


def elevation_curves_figure(path, rows: Sequence[Mapping[str, Any]], title: str | None = None) -> Path:
    """Estimated vs true sun elevation through one sequence, every estimator that produced a curve."""
    plt = _pyplot()
    with_curve = [r for r in rows if r.get("curve")]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    if with_curve:
        c0 = with_curve[0]["curve"]
        t0 = min(c0["utc_s"])
        hours = (np.array(c0["utc_s"], float) - t0) / 3600.0
        ax.plot(hours, np.array(c0["true_elevation_deg"], float), color="k", linewidth=2.2, label="true")
        colours = _colours([r["estimator"] for r in with_curve])
        for r in with_curve:
            c = r["curve"]
            h = (np.array(c["utc_s"], float) - t0) / 3600.0
            y = np.array([np.nan if v is None else v for v in c["elevation_deg"]], float)
            rmse = r.get("elevation_rmse_deg")
            ax.plot(h, y, ".-", color=colours[r["estimator"]], markersize=4, linewidth=1,
                    label=r["estimator"] + ("" if rmse is None else f" (RMSE {rmse:.2f}°)"))
    ax.set_xlabel("hours since the first frame")
    ax.set_ylabel("sun elevation [°]")
    ax.legend(fontsize=7)
    ax.set_title(title or (with_curve[0]["sequence_id"] if with_curve else "no elevation curve"))
    return _save(fig, Path(path))


def write_figures(report: Mapping[str, Any], folder) -> list[Path]:
    """Every figure of a report into ``folder``: one map per site, the error distribution, one curve figure per site.

    Returns the PNG paths (relative names are stable, so report.md can link them).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows = [r for r in report["rows"]]
    out = []
    agg = report["aggregates"]["by_site"]
    for site in sorted({r["site"] for r in rows}):
        srows = [r for r in rows if r["site"] == site]
        ests = list(dict.fromkeys(r["estimator"] for r in srows))
        pts = {e: [(r["lat_est"], r["lon_est"]) for r in srows if r["estimator"] == e and r["lat_est"] is not None]
               for e in ests}
        med = {e: agg[site][e]["median_km"] for e in ests}
        out.append(site_map_figure(folder / f"map_{site}.png", site, srows[0]["lat_true"], srows[0]["lon_true"],
                                   pts, med, title=f"{report['protocol']}: {site}"))
        first = next((r["sequence_id"] for r in srows if r.get("curve")), None)
        if first is not None:
            out.append(elevation_curves_figure(folder / f"curves_{site}.png",
                                               [r for r in srows if r["sequence_id"] == first],
                                               title=f"{site}: {first}"))
    key = "variant" if len({r["variant"] for r in rows}) > 1 else "site"
    out.append(error_distribution_figure(folder / "errors.png", rows, key, title=f"{report['protocol']}: error per sequence"))
    return out
