"""What a tilted surface costs the robust locate, and what its forward model recovers when told the tilt.

The renderer's tilted world (``bench/coverage.py``'s ``dev_tilted``: coastal
water, 1.5 m, single scattering, the flat surface tilted 3° toward 60°, the
camera along the vertical, heading 0) is located twice per day with
:func:`polargeo.locate.locate_sequence` (``robust``):

* ``level``: as a user without a tilt would (the default locate);
* ``told``: with the surface's tilt given to the forward model
  (``surface_tilt``, :mod:`physics.surface_tilt`). This is an oracle: the
  tilt comes from the world's definition, not from the frames. It
  measures the forward model — whether the tilt explains the error — not
  an estimator a user has (a user's camera lean, measured, is
  ``polargeo locate --camera-tilt``).

The level development world ``dev_coastal`` is located the same way as a
control (``told`` = tilt 0, the same fit). Days and renders are those of
``bench/coverage.py`` (its cache folder; missing ones are rendered).

``cross-site`` does the same for the cross-site protocol's days (commit
e1f674c's ``results/cross-site/report.json``: six sites, four days each,
multiple scattering, waves, each day's world drawn from its site's prior):
it re-renders them as ``polargeo evaluate`` does (checking that the level
locate repeats the report's ``robust`` row), then locates each told the
tilt its world drew. Also an oracle: it says how much of the cross-site
error the surface tilt is, not what an estimator can do.

Usage::

    nice python bench/tilt.py [CACHE_DIR] [N_DAYS]    # default out/coverage, 16 days per world
    nice python bench/tilt.py cross-site [CACHE_DIR]  # default out/tilt_cross_site
    python bench/tilt.py --smoke                      # a tiny synthetic day, no render, nothing written

Writes ``results/tilt/report.json`` or ``results/tilt/cross_site.json`` (rows,
medians, the command and commit).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import importlib.util

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[0] = str(ROOT)


def _bench_coverage():
    """bench/coverage.py (the worlds, days and renders), by path: ``coverage`` is also a PyPI package."""
    spec = importlib.util.spec_from_file_location("bench_coverage", ROOT / "bench" / "coverage.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


cov = _bench_coverage()

WORLDS = ("dev_tilted", "dev_coastal")


def _components(tilt_deg: float, azimuth_deg: float) -> tuple[float, float]:
    """:func:`physics.surface_tilt.tilt_components` as plain floats (a hashable fit option), in float64."""
    import jax

    from physics.surface_tilt import tilt_components

    with jax.enable_x64(True):
        return tuple(float(v) for v in tilt_components(float(tilt_deg), float(azimuth_deg)))


def _told_tilt(world: str) -> tuple[float, float]:
    """The surface's tilt (t_x, t_y) [°] in the camera frame of ``world`` (camera heading 0)."""
    w = cov.WORLDS[world]
    return _components(w.get("surface_tilt_deg", 0.0), w.get("surface_tilt_azimuth_deg", 0.0))


def cross_site(argv: list[str]) -> int:
    """The cross-site days level and told their drawn tilt (module docstring)."""
    from formats import read_json, write_json
    from polargeo.eval_sequences import RenderConfig, cross_site_specs, render_test_sequence, rendered_world
    from polargeo.locate import locate_sequence
    from polargeo.report import rich_progress
    from polargeo.results import git_commit, shown_path

    cache = Path(argv[0]) if argv else ROOT / "out" / "tilt_cross_site"
    ref = read_json(ROOT / "results" / "cross-site" / "report.json")
    st = ref["settings"]
    config = RenderConfig(size=st["size"], spp=st["spp"], frames=st["frames"], max_depth=st["max_depth"],
                          sky=st["sky"], fov_deg=st["fov_deg"], sensor=st["sensor"], seed=st["seed"])
    reported = {r["sequence_id"]: r["error_km"] for r in ref["rows"] if r["estimator"] == "robust"}
    specs = cross_site_specs(st["sites"], st["days"], seed=st["seed"])
    rows = []
    bar, tick = rich_progress("tilt", stderr=True)
    with bar:
        for i, spec in enumerate(specs):
            folder = render_test_sequence(spec, cache, config)
            w = rendered_world(spec)
            told = _components(w.tilt_deg, w.tilt_azimuth_deg - spec.heading_deg)
            row = {"sequence_id": spec.sequence_id, "site": spec.site, "tilt_deg": round(w.tilt_deg, 3),
                   "reported_robust_km": reported.get(spec.sequence_id)}
            for mode, tilt in (("level", None), ("told", told)):
                try:
                    r = locate_sequence(folder, method="robust", surface_tilt=tilt)
                    row[mode] = round(float(r.error_km), 2)
                except ValueError as exc:     # no signal or too few usable frames: unsolved, as in the report
                    row[mode], row["error"] = None, str(exc).splitlines()[0]
            rows.append(row)
            tick("days", i, len(specs))
    rows_ok = [r for r in rows if r["level"] is not None and r["told"] is not None]
    med = {m: float(np.median([r[m] for r in rows_ok])) for m in ("level", "told")}
    low = [r for r in rows_ok if r["tilt_deg"] < 1.0]
    rep = {"command": "python bench/tilt.py cross-site " + (shown_path(argv[0]) if argv else "out/tilt_cross_site"),
           "commit": git_commit(), "reference": {"report": "results/cross-site/report.json", "git": ref["git"]},
           "median_error_km": med, "median_error_km_tilt_below_1deg": {
               m: float(np.median([r[m] for r in low])) if low else None for m in ("level", "told")},
           "n_solved": len(rows_ok), "n_days": len(rows),
           "level_repeats_report": all((r["reported_robust_km"] is None) == (r["level"] is None) and (
               r["level"] is None or abs(r["level"] - r["reported_robust_km"]) < 0.5) for r in rows), "rows": rows}
    out = ROOT / "results" / "tilt" / "cross_site.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, rep)
    print(json.dumps({k: rep[k] for k in ("median_error_km", "median_error_km_tilt_below_1deg", "level_repeats_report")},
                     indent=1))
    return 0


def smoke() -> int:
    """A tiny synthetic day under a tilted surface, level and told (no render, nothing written under results/)."""
    import tempfile

    import jax

    from formats import write_sequence
    from physics.ephemeris import sun_position
    from physics.fisheye import FisheyeCamera
    from physics.single_scattering import single_scattering_stokes_at
    from physics.surface_tilt import in_tilted_frame
    from polargeo.locate import locate_sequence
    from render import sequence_times

    tilts = {w: _told_tilt(w) for w in WORLDS}
    assert abs(math.hypot(*tilts["dev_tilted"]) - 3.0) < 1e-9 and tilts["dev_coastal"] == (0.0, 0.0)
    cam, lat, lon, tilt = FisheyeCamera.square(16), 20.0, -40.0, tilts["dev_tilted"]
    utc, _, _ = sequence_times(lat, lon, "2025-03-20", 10, min_elevation_deg=10.0)
    with jax.enable_x64(True):
        el, az = (np.asarray(x) for x in sun_position(utc, lat, lon))
        stokes = np.stack([np.asarray(in_tilted_frame(single_scattering_stokes_at, e, h, cam, tilt))
                           for e, h in zip(el, az)]).astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        write_sequence(Path(tmp) / "seq", stokes, utc, cam, truth={"lat": lat, "lon": lon})
        told = locate_sequence(Path(tmp) / "seq", method="robust", surface_tilt=tilt)
    print(json.dumps({"smoke": True, "told_tilt_error_km": round(float(told.error_km), 2), "tilts": tilts}))
    return 0


def main(argv: list[str]) -> int:
    if "--smoke" in argv:
        return smoke()
    if argv[:1] == ["cross-site"]:
        return cross_site(argv[1:])
    from formats import write_json
    from polargeo.locate import locate_sequence
    from polargeo.report import rich_progress
    from polargeo.results import git_commit, shown_path

    cache = Path(argv[0]) if argv else ROOT / "out" / "coverage"
    n = int(argv[1]) if len(argv) > 1 else 16
    cases = [c for c in cov._cases() if c[1] in WORLDS]
    cases = [c for w in WORLDS for c in [c for c in cases if c[1] == w][:n]]
    cov.render_missing(cache, cases)
    rows = []
    bar, tick = rich_progress("locate", stderr=True)
    with bar:
        for i, (name, world, *_rest) in enumerate(cases):
            row = {"name": name, "world": world}
            for mode, tilt in (("level", None), ("told", _told_tilt(world))):
                t0 = time.perf_counter()
                r = locate_sequence(cache / "seq" / name, method="robust", surface_tilt=tilt)
                row[mode] = {"error_km": round(float(r.error_km), 2), "wall_s": round(time.perf_counter() - t0, 2)}
            rows.append(row)
            tick("days", i, len(cases))
    medians = {w: {m: float(np.median([r[m]["error_km"] for r in rows if r["world"] == w])) for m in ("level", "told")}
               for w in WORLDS}
    shown = shown_path(argv[0]) if argv else "out/coverage"
    rep = {"command": f"python bench/tilt.py {shown} {n}", "commit": git_commit(), "worlds": {
        w: cov.WORLDS[w] for w in WORLDS}, "median_error_km": medians, "rows": rows}
    out = ROOT / "results" / "tilt" / "report.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, rep)
    print(json.dumps(medians, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
