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

Usage::

    nice python bench/tilt.py [CACHE_DIR] [N_DAYS]    # default out/coverage, 16 days per world

Writes ``results/tilt/report.json`` (rows, medians, the command and commit).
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


def _told_tilt(world: str) -> tuple[float, float]:
    """The surface's tilt (t_x, t_y) [°] in the camera frame of ``world`` (camera heading 0)."""
    w = cov.WORLDS[world]
    tau, a = w.get("surface_tilt_deg", 0.0), math.radians(w.get("surface_tilt_azimuth_deg", 0.0))
    return (tau * math.sin(a), tau * math.cos(a))


def main(argv: list[str]) -> int:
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
