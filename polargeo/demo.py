"""The end-to-end demo: render a day under water with Mitsuba, then locate it.

``polargeo demo`` (and ``make demo``) runs the whole main job on a shipped
default: one of the paper's sites (``scenes/sites.toml``), its water type,
a day of frames rendered with multiple scattering and the polarized sky,
the analytic per-frame fit and the shared solver. It writes the sequence
folder, ``estimate.geojson`` and a plot of the elevation curve, and returns
a summary. Rendering is resumable: a second run reuses the frames on disk.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable


@dataclasses.dataclass(frozen=True)
class DemoResult:
    site: str
    water: str
    day: str
    sequence: Path
    geojson: Path
    plot: Path
    truth_lat: float
    truth_lon: float
    lat: float
    lon: float
    error_km: float
    elevation_rmse_deg: float
    sigma_ns_km: float
    sigma_ew_km: float
    correction: str | None
    uncorrected_error_km: float | None
    uncorrected_elevation_rmse_deg: float | None

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: str(v) if isinstance(v, Path) else v for k, v in d.items()}


def plot_curve(path: Path, result, truth_elev, title: str) -> Path:
    """Plot estimated vs true elevation over the day (PNG, written atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from formats import atomic_path

    c = result.curve
    # Hours since the first frame's UTC midnight: a day at lon −156° runs past 24 h, no wrap.
    hours = (c.utc - c.utc[0].astype("datetime64[D]")).astype("int64") / 3.6e12
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    ax.plot(hours, truth_elev, "k-", lw=1.2, label="true (ephemeris at the site)")
    ax.errorbar(hours[c.used], c.elevation_deg[c.used], yerr=c.sigma_deg[c.used], fmt="o", ms=3,
                color="C0", label="fitted per frame")
    ax.set_xlabel(f"hours since {np.datetime_as_string(c.utc[0], unit='D')} 00:00 UTC")
    ax.set_ylabel("sun elevation [°]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def run_demo(out: str | Path = "demo_out", *, site: str = "florida_keys", day: str | None = None,
             water: str | None = None, n_frames: int = 64, size: int = 64, spp: int = 64,
             correction: str | Path | None = "shipped",
             progress: Callable[[int, int, bool], None] | None = None) -> DemoResult:
    """Render a site's day (multiple scattering, Rayleigh sky), locate it, write the results.

    Parameters
    ----------
    out : path
        Output folder: ``sequence/`` (frames + sequence.json), ``estimate.geojson``,
        ``elevation_curve.png``.
    site, day, water : str
        A site of ``scenes/sites.toml``; ``day`` (UTC, YYYY-MM-DD) and ``water`` default
        to the site's.
    n_frames, size, spp : int
        Frames over the daylight span, image size [px], samples per pixel.
    correction : path, "shipped" or None
        Model-mismatch correction for the frame fit (``inversion.mismatch``):
        by default the one shipped in ``scenes/corrections/`` (fitted on
        independent Mitsuba renders, never on a site's frames), applied with
        the site's water curve. The uncorrected estimate is reported beside it.
    """
    import numpy as np

    from physics.ephemeris import sun_position
    from scenes import SHIPPED_CORRECTION
    from polargeo.locate import locate_sequence, write_geojson
    from render import render_sequence
    from scenes import load_site

    s = load_site(site)
    day = day or s.day
    water = water or s.water
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seq_dir = out / "sequence"
    render_sequence(seq_dir, lat=s.lat, lon=s.lon, day=day, water=water, n_frames=n_frames, size=size,
                    spp=spp, progress=progress)
    if correction == "shipped":
        correction = SHIPPED_CORRECTION
    plain = locate_sequence(seq_dir, method="analytic")
    result = plain if correction is None else locate_sequence(seq_dir, method="analytic",
                                                              correction=correction, water=water)
    geojson = write_geojson(out / "estimate.geojson", result)
    truth_elev = np.asarray(sun_position(result.curve.utc, s.lat, s.lon)[0], dtype=float)
    g = result.geolocation
    e = g.ellipse if result.calibration is None else result.calibration.ellipse   # the reported (calibrated) ellipse
    label = "corrected" if correction is not None else "no correction"
    plot = plot_curve(out / "elevation_curve.png", result, truth_elev,
                      f"{s.label}, {day}, {water} water ({label}): error {result.error_km:.0f} km, "
                      f"elevation RMSE {result.elevation_rmse_deg:.2f}°")
    return DemoResult(site=site, water=water, day=day, sequence=seq_dir, geojson=geojson, plot=plot,
                      truth_lat=s.lat, truth_lon=s.lon, lat=g.lat_deg, lon=g.lon_deg,
                      error_km=float(result.error_km), elevation_rmse_deg=float(result.elevation_rmse_deg),
                      sigma_ns_km=float(e.sigma_ns_km), sigma_ew_km=float(e.sigma_ew_km),
                      correction=None if correction is None else str(correction),
                      uncorrected_error_km=None if correction is None else float(plain.error_km),
                      uncorrected_elevation_rmse_deg=None if correction is None else
                      float(plain.elevation_rmse_deg))
