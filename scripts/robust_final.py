"""Final, once-only evaluation of :func:`inversion.sequence_fit.fit_sequence` (held-out worlds).

Run only after the model, priors and settings are frozen. Renders (resumable)
and fits:

* the six sites of ``scenes/sites.toml`` (their days and waters), default
  world, 64 frames, 64x64, 64 spp;
* world variants at four reserved places (day fixed below before any run),
  16 frames each: (a) sky DoLP max 0.5; (b) overcast: unpolarized sky,
  sky ratio 1.0; (c) out-of-range waters (σt 0.3 and 4 m⁻¹, g 0.85, albedo
  0.6); (d) camera 3 m deep; (e) single scattering only (max_depth 2).
  (16 frames: the shared cores did not allow more in the time of the run.)

Each sequence is located from the old uncorrected frame fit and from the
new sequence fit (no water given, no correction); the km error (WGS84
geodesic) and the elevation RMSE against the ephemeris are scored after the
estimate from the sequence's truth. Results: ``results/robust_analytic/report.json``,
written once when every sequence is done (``complete``, ``n_expected``);
until then the rows so far are in ``WORK_DIR/report.partial.json``.

Usage::

    python scripts/robust_final.py WORK_DIR [--smoke]
    python scripts/robust_final.py WORK_DIR --render-only   # then
    python scripts/robust_final.py WORK_DIR --fit-only      # fits the rendered sequences
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path[0] = str(Path(__file__).resolve().parents[1])

from polargeo.results import git_commit  # noqa: E402
from scripts.robust_dev import evaluate_folder  # noqa: E402

RESULT = Path(__file__).resolve().parents[1] / "results/robust_analytic/report.json"

RESERVED = ((10.0, 100.0), (-45.0, 170.0), (60.0, 10.0), (-20.0, -45.0))
VARIANT_DAY = "2025-09-10"
VARIANT_WATERS = ("clear", "coastal", "turbid", "coastal")
VARIANT_FRAMES = 16
#: The fit-only pass stops waiting for renders at this time (the session's hard stop budget).
DEADLINE_UNIX = float(__import__("os").environ.get("ROBUST_FINAL_DEADLINE_UNIX", "inf"))


def _odd_water(sigma_t):
    from scenes import load_water

    w = load_water("coastal")
    b = 0.6 * sigma_t
    return dataclasses.replace(w, name=f"odd_c{sigma_t:g}", sigma_t_per_m=sigma_t, albedo=0.6, g=0.85,
                               visibility_m=4.8 / sigma_t, particle_fraction=1.0 - 0.0019 / b)


def jobs():
    from scenes import list_sites, load_site

    out = []
    for s in list_sites():
        site = load_site(s)
        out.append(("sites", s, dict(lat=site.lat, lon=site.lon, day=site.day, water=site.water, n_frames=64)))
    variants = {
        "e_single_scattering": lambda i: dict(max_depth=2, water=VARIANT_WATERS[i]),
        "a_sky_dolp_0.5": lambda i: dict(sky_dolp_max=0.5, water=VARIANT_WATERS[i]),
        "b_overcast": lambda i: dict(sky="uniform", sky_ratio=1.0, water=VARIANT_WATERS[i]),
        "c_odd_water": lambda i: dict(water=_odd_water(0.3 if i % 2 == 0 else 4.0)),
        "d_depth_3m": lambda i: dict(depth_m=3.0, water=VARIANT_WATERS[i]),
    }
    for v, kw in variants.items():
        for i, (lat, lon) in enumerate(RESERVED):
            out.append((v, f"{v}_{lat:g}_{lon:g}", dict(lat=lat, lon=lon, day=VARIANT_DAY,
                                                        n_frames=VARIANT_FRAMES, **kw(i))))
    return out


def render_all(work: Path) -> None:
    """Render every sequence of the final set (resumable; no fitting, nothing looked at)."""
    from render import render_sequence

    for group, name, kw in jobs():
        t0 = time.perf_counter()
        render_sequence(work / group / name, **kw)
        print(f"rendered {group}/{name}: {time.perf_counter() - t0:.0f} s", flush=True)


def main(work: Path, smoke: bool = False, fit_only: bool = False) -> None:
    from formats import write_json
    from render import render_sequence

    todo = jobs()[:1] if smoke else jobs()
    git = git_commit()
    rows = []
    for group, name, kw in todo:
        folder = work / group / name
        t0 = time.perf_counter()
        if smoke:
            kw = dict(kw, n_frames=4, size=16, spp=4)
        if fit_only:
            # Fit in job order as the renders finish (a parallel --render-only run), until DEADLINE_UTC.
            while not (folder / "sequence.json").is_file() and time.time() < DEADLINE_UNIX:
                time.sleep(5)
            if not (folder / "sequence.json").is_file():
                print(f"{name}: not rendered by the deadline; stopping", flush=True)
                break
        else:
            render_sequence(folder, **kw)
        t_render = time.perf_counter() - t0
        r = evaluate_folder(folder)
        r.update(group=group, name=name, render_s=t_render,
                 world={k: (v.name if hasattr(v, "name") else v) for k, v in kw.items()})
        rows.append(r)
        print(group, name, {t: (r[t].get("error_km"), r[t].get("elevation_rmse_deg")) for t in ("old", "new")},
              f"fit {r['time_old_s']:.1f}/{r['time_new_s']:.1f} s", flush=True)
        agg = {}
        for g in sorted({x["group"] for x in rows}):
            sel = [x for x in rows if x["group"] == g]
            agg[g] = {}
            for tag in ("old", "new"):
                ok = [x[tag] for x in sel if x[tag].get("error_km") is not None]
                agg[g][tag] = {"median_km": float(np.median([x["error_km"] for x in ok])) if ok else None,
                               "worst_km": float(np.max([x["error_km"] for x in ok])) if ok else None,
                               "median_elevation_rmse_deg": float(np.median([x["elevation_rmse_deg"] for x in ok]))
                               if ok else None, "n": len(sel), "failed": len(sel) - len(ok)}
        report = {"command": "python scripts/robust_final.py " + str(work), "git_commit": git["commit"],
                  "git_dirty": git["dirty"],
                  "old": "inversion.frame_fit.fit_frames (uncorrected single scattering)",
                  "new": "inversion.sequence_fit.fit_sequence (defaults)", "n_expected": len(todo),
                  "complete": len(rows) == len(todo), "rows": rows, "aggregates": agg}
        # Progress goes to the work folder; results/ gets the report once, whole (a stopped run's
        # partial report would read as the final one).
        write_json(work / "report.partial.json", report)
    if rows:
        print(json.dumps(agg, indent=1))
    if rows and report["complete"] and not smoke:
        write_json(RESULT, report)
        print(f"wrote {RESULT}")
    elif not smoke:
        print(f"{len(rows)} of {len(todo)} sequences done: {RESULT} not written (progress in "
              f"{work / 'report.partial.json'})")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a not in ("--smoke", "--render-only", "--fit-only")]
    smoke = "--smoke" in sys.argv[1:]
    if "--render-only" in sys.argv[1:]:
        render_all(Path(args[0]))
        sys.exit(0)
    if smoke and not args:
        import tempfile

        args = [tempfile.mkdtemp(prefix="robust_final_smoke_")]
    main(Path(args[0]), smoke, fit_only="--fit-only" in sys.argv[1:])
