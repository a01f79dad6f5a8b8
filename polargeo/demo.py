"""The end-to-end demo: render a day under water with Mitsuba, then locate it with every estimator.

``polargeo demo`` (and ``make demo``) runs the whole main job on a shipped
default: one of the paper's sites (``scenes/sites.toml``; by default the
Florida Keys, which the shipped learned checkpoint never saw), a day of
frames rendered with multiple scattering and the polarized sky in the
site's water, then every estimator of ``polargeo locate`` through the one
shared solver. No estimator is told the water or any truth; the truth is
read afterwards, for the errors only. It writes the sequence folder,
``estimate.geojson`` (one Feature per estimator) and a plot of the
elevation curves, and returns a summary. Rendering is resumable: a second
run reuses the frames on disk.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable


@dataclasses.dataclass(frozen=True)
class MethodResult:
    method: str
    lat: float
    lon: float
    error_km: float
    elevation_rmse_deg: float
    sigma_ns_km: float | None
    sigma_ew_km: float | None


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
    methods: tuple[MethodResult, ...]
    skipped: tuple[str, ...]

    def by_method(self, name: str) -> MethodResult:
        return next(m for m in self.methods if m.method == name)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: str(v) if isinstance(v, Path) else v for k, v in d.items()}


def plot_curve(path: Path, results, truth_elev, title: str) -> Path:
    """Plot every estimator's elevation curve against the true one (PNG, written atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from formats import atomic_path

    t0 = results[0].curve.utc[0].astype("datetime64[D]")

    def hours(utc):   # hours since the first frame's UTC midnight: no wrap at lon −156°
        return (utc - t0).astype("int64") / 3.6e12

    fig, ax = plt.subplots(figsize=(7.5, 3.8), dpi=110)
    ax.plot(hours(results[0].curve.utc), truth_elev, "k-", lw=1.4, label="true (ephemeris at the site)")
    for k, r in enumerate(results):
        c = r.curve
        ax.plot(hours(c.utc[c.used]), c.elevation_deg[c.used], "o", ms=3, color=f"C{k}", alpha=0.8,
                label=f"{r.method}: {r.error_km:.0f} km")
    ax.set_xlabel(f"hours since {np.datetime_as_string(t0, unit='D')} 00:00 UTC")
    ax.set_ylabel("sun elevation [°]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def run_demo(out: str | Path = "demo_out", *, site: str = "florida_keys", day: str | None = None,
             water: str | None = None, n_frames: int = 64, size: int = 64, spp: int = 64,
             methods: tuple[str, ...] | None = None, checkpoint: str | Path | None = None,
             progress: Callable[[int, int, bool], None] | None = None) -> DemoResult:
    """Render a day at ``site`` and locate it with every estimator (none is told the water).

    Parameters
    ----------
    site, day, water : str
        A site of ``scenes/sites.toml``; ``day`` (UTC, YYYY-MM-DD) and the
        rendered ``water`` default to the site's. The water shapes the
        render only; no estimator is given it.
    n_frames, size, spp : int
        Frames over the daylight span, image size [px], samples per pixel.
    methods : tuple of str, optional
        Estimators (default: every method of :data:`polargeo.locate.METHODS`
        whose code and checkpoint are present).
    checkpoint : path, optional
        The learned model (default: the shipped one).
    """
    import numpy as np

    from physics.ephemeris import sun_position
    from polargeo.locate import LEARNED_METHODS, METHODS, locate_sequence, write_geojson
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
    skipped = []
    if methods is None:
        from learned.infer import DEFAULT_CHECKPOINT

        have_model = Path(checkpoint or DEFAULT_CHECKPOINT).is_file()
        methods = tuple(m for m in METHODS if have_model or m not in LEARNED_METHODS)
        skipped = [m for m in METHODS if m not in methods]
    results = [locate_sequence(seq_dir, method=m, checkpoint=checkpoint) for m in methods]
    geojson = write_geojson(out / "estimate.geojson", results)
    truth_elev = np.asarray(sun_position(results[0].curve.utc, s.lat, s.lon)[0], dtype=float)
    plot = plot_curve(out / "elevation_curve.png", results, truth_elev,
                      f"{s.label}, {day}: {water} water rendered, not told to any estimator")
    rows = []
    for r in results:
        e = None if r.head is not None else (r.geolocation.ellipse if r.calibration is None
                                             else r.calibration.ellipse)
        rows.append(MethodResult(method=r.method, lat=float(r.lat_deg), lon=float(r.lon_deg),
                                 error_km=float(r.error_km), elevation_rmse_deg=float(r.elevation_rmse_deg),
                                 sigma_ns_km=None if e is None else float(e.sigma_ns_km),
                                 sigma_ew_km=None if e is None else float(e.sigma_ew_km)))
    return DemoResult(site=site, water=water, day=day, sequence=seq_dir, geojson=geojson, plot=plot,
                      truth_lat=s.lat, truth_lon=s.lon, methods=tuple(rows), skipped=tuple(skipped))
