"""The held-out coverage of ``bench/coverage.py``'s cached fits under earlier ellipse calibrations.

A diagnostic beside ``results/coverage/report.json``: the same held-out days
and fits (the current draw, no new fit), scored instead of with the shipped
constants of :mod:`inversion.ellipse_calibration` with

* ``pooled``: the constants commit c2b040e shipped (one set per method,
  chosen on the same four development worlds);
* ``per_flag_hard``: the shipped per-flag constants without the blend across
  the flag's thresholds (``band`` 0: what commit 0fb608c shipped).

It chooses nothing.

Usage: ``python scripts/coverage_compare.py [CACHE_DIR]`` (default
``out/coverage``; the fits must be there: run ``bench/coverage.py run`` first)
→ ``results/coverage/calibration_comparison.json``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: The pooled constants of commit c2b040e (floor 0 km; radii labelled 1σ and 2σ).
POOLED = {"robust": (0.0, 0.43177249002934565, 1.9054193774056096),
          "analytic": (0.0, 0.3959146842068795, 3.233444943191684)}


def _coverage_module():
    spec = importlib.util.spec_from_file_location("bench_coverage", ROOT / "bench" / "coverage.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


#: What the comparison keeps of each ``bench/coverage.py`` aggregate.
KEYS = ("n", "cover_1sigma", "cover_2sigma", "cover_2sigma_flagged", "cover_2sigma_unflagged", "median_semi_major_1sigma_km")


def compare(cache: Path) -> dict:
    """Per method, calibration and world (and all): 1σ / 2σ coverage, and 2σ among flagged / unflagged."""
    import dataclasses

    from inversion.ellipse_calibration import CALIBRATIONS, EllipseCalibration

    cov = _coverage_module()
    cases = [c for c in cov._cases() if not cov._is_dev(c[1])]
    scored = cov.score(cases, cov.fit_all(cache, cases, progress=False))
    out = {}
    for m, rows in scored.items():
        cals = {"pooled": EllipseCalibration(m, *POOLED[m]), "per_flag_hard": dataclasses.replace(CALIBRATIONS[m], band=0.0)}
        worlds = sorted({r["world"] for r in rows}) + ["all"]
        out[m] = {}
        for name, cal in cals.items():
            aggs = {w: cov._agg([r for r in rows if w in ("all", r["world"])], m, "calibrated", cal) for w in worlds}
            out[m][name] = {w: {k: a[k] for k in KEYS} for w, a in aggs.items()}
    return out


def main(argv: list[str]) -> int:
    from formats import write_json
    from polargeo.results import git_commit, shown_path

    cache = Path(argv[0]) if argv else ROOT / "out" / "coverage"
    cov = _coverage_module()
    rep = {"command": "python scripts/coverage_compare.py" + (f" {shown_path(cache)}" if argv else ""),
           "git_commit": git_commit(ROOT)["commit"], "fit_code": cov.fit_code_id(), "held_out_draw": cov.HELD_OUT_DRAW,
           "pooled_constants": {m: dict(zip(("floor_km", "radius_1sigma", "radius_2sigma"), v)) for m, v in POOLED.items()},
           "methods": compare(cache)}
    out = ROOT / "results" / "coverage" / "calibration_comparison.json"
    write_json(out, rep)
    print({m: {c: a["all"] for c, a in v.items()} for m, v in rep["methods"].items()})
    print(f"wrote {shown_path(out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
