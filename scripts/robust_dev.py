"""Development set for the robust analytic estimator : render and evaluate.

Held-out discipline: the places below are neither the six sites of
``scenes/sites.toml`` nor the reserved test places of the final run; the
model, priors and settings of :mod:`inversion.sequence_fit` were developed on
these sequences only (and on single frames at random geometries).

Usage::

    python scripts/robust_dev.py render OUT_DIR      # render the development days (resumable)
    python scripts/robust_dev.py eval OUT_DIR        # fit them: old fit vs fit_sequence
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

# bench/ holds a render.py: the project root must come first on the path.
sys.path[0] = str(Path(__file__).resolve().parents[1])

#: (name, lat [°], lon [°], day, water) of the development days.
DEV_DAYS = (
    ("dev_tokyo_apr", 35.0, 139.0, "2025-04-10", "coastal"),
    ("dev_lake_tanganyika_aug", -8.0, 30.0, "2025-08-20", "turbid"),
    ("dev_puget_jun", 48.0, -123.0, "2025-06-15", "clear"),
    ("dev_sydney_feb", -33.0, 151.0, "2025-02-05", "turbid"),
    ("dev_colombia_oct", 5.0, -75.0, "2025-10-01", "coastal"),
    ("dev_northsea_mar", 52.0, 5.0, "2025-03-01", "clear"),
)
DEV_FRAMES = 32


def render(out: Path) -> None:
    from render import render_sequence

    for name, lat, lon, day, water in DEV_DAYS:
        t0 = time.perf_counter()
        render_sequence(out / name, lat=lat, lon=lon, day=day, water=water, n_frames=DEV_FRAMES)
        print(f"{name}: {time.perf_counter() - t0:.1f} s", flush=True)


def locate_curve(utc, elevation_deg, sigma_deg, used, truth):
    """Position from an elevation curve with the shared solver; (error km, elevation RMSE °, lat, lon)."""
    import jax

    from inversion.geolocate import geolocate
    from physics.ephemeris import sun_position
    from physics.geodesy import geodesic_distance_km

    sigma = np.sqrt(np.nan_to_num(sigma_deg, nan=0.0) ** 2 + 0.5**2)   # polargeo locate's sigma floor
    with jax.enable_x64(True):
        geo = geolocate(utc, elevation_deg, sigma, mask=used)
        true_el = np.asarray(sun_position(utc, float(truth["lat"]), float(truth["lon"]))[0])
    err = float(geodesic_distance_km(truth["lat"], truth["lon"], geo.lat_deg, geo.lon_deg))
    d = (elevation_deg - true_el)[used]
    return err, float(np.sqrt(np.mean(d**2))), geo.lat_deg, geo.lon_deg, true_el


def evaluate_folder(folder: Path, **fit_kwargs) -> dict:
    """Old frame fit vs :func:`inversion.sequence_fit.fit_sequence` on one sequence folder (truth: scoring only)."""
    from formats import read_sequence
    from inversion.frame_fit import fit_frames
    from inversion.sequence_fit import fit_sequence

    seq = read_sequence(folder)
    stokes, masks = seq.load()
    t0 = time.perf_counter()
    old = fit_frames(stokes, seq.camera, masks)
    t_old = time.perf_counter() - t0
    t0 = time.perf_counter()
    new = fit_sequence(stokes, seq.camera, masks, **fit_kwargs)
    t_new = time.perf_counter() - t0
    row = {"folder": str(folder), "n_frames": len(seq), "nuisances": new.nuisances,
           "time_old_s": t_old, "time_new_s": t_new}
    for tag, fit in (("old", old), ("new", new.frames)):
        used = ~fit.no_signal & np.isfinite(fit.elevation_deg)
        try:
            err, rmse, lat, lon, true_el = locate_curve(seq.utc, fit.elevation_deg, fit.sigma_elevation_deg,
                                                        used, seq.truth)
        except ValueError as exc:       # too few usable frames: a failure, recorded as such
            row[tag] = {"error_km": None, "failure": str(exc), "n_used": int(used.sum())}
            continue
        bias = float(np.nanmean((fit.elevation_deg - true_el)[used]))
        row[tag] = {"error_km": err, "elevation_rmse_deg": rmse, "mean_bias_deg": bias, "lat": lat, "lon": lon,
                    "n_used": int(used.sum())}
    return row


def evaluate(out: Path, **fit_kwargs) -> list:
    rows = []
    for name, *_ in DEV_DAYS:
        r = evaluate_folder(out / name, **fit_kwargs)
        rows.append(r)
        print(f"{name:28s} old {r['old']['error_km']:8.1f} km rmse {r['old']['elevation_rmse_deg']:5.2f} | "
              f"new {r['new']['error_km']:8.1f} km rmse {r['new']['elevation_rmse_deg']:5.2f} "
              f"bias {r['new']['mean_bias_deg']:+5.2f} | "
              + " ".join(f"{k[:8]}={v:.3f}" for k, v in r["nuisances"].items())
              + f" | t {r['time_old_s']:.1f}/{r['time_new_s']:.1f} s", flush=True)
    for tag in ("old", "new"):
        e = [r[tag]["error_km"] for r in rows]
        print(tag, "median km", np.median(e), "worst", np.max(e))
    return rows


if __name__ == "__main__":
    if "--smoke" in sys.argv[1:]:
        # Smoke run: one tiny development frame set fitted both ways.
        import tempfile

        from render import render_sequence

        tmp = Path(tempfile.mkdtemp(prefix="robust_dev_smoke_"))
        name, lat, lon, day, water = DEV_DAYS[0]
        render_sequence(tmp / name, lat=lat, lon=lon, day=day, water=water, n_frames=4, size=16, spp=4)
        print(evaluate_folder(tmp / name, rounds=1)["new"])
        sys.exit(0)
    cmd, out = sys.argv[1], Path(sys.argv[2])
    if cmd == "render":
        render(out)
    elif cmd == "eval":
        evaluate(out)
