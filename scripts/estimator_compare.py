"""Two estimators on the same held-out days: ``bench/coverage.py``'s cached fits at two fit codes, side by side.

A diagnostic beside ``results/coverage/report.json``: the current held-out
draw's days (and the development days), each located by the fits cached
under the current fit code and under an earlier one (fit the earlier one
first from a checkout of its commit: ``python bench/coverage.py fit
CACHE_DIR held-out --method=M`` with its ``HELD_OUT_DRAW`` set to this
draw). Per world: the median, 75th percentile and worst error [km] of each,
and how many days each made better or worse by more than 5 %. It chooses
nothing.

Usage: ``python scripts/estimator_compare.py OLD_FIT_CODE OLD_COMMIT [CACHE_DIR] [--method=robust]``
→ ``results/coverage/estimator_comparison.json``.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _coverage_module():
    spec = importlib.util.spec_from_file_location("bench_coverage", ROOT / "bench" / "coverage.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _stats(err: np.ndarray) -> dict:
    return {"median_km": round(float(np.median(err)), 1), "p75_km": round(float(np.percentile(err, 75)), 1),
            "worst_km": round(float(err.max()), 1)}


def compare(cache: Path, old_code: str, method: str, new_code: str | None = None) -> dict:
    """Per world and over all days found at both codes: the two estimators' errors [km].

    ``new_code`` defaults to this checkout's fit code.
    """
    from physics.geodesy import geodesic_distance_km

    cov = _coverage_module()
    new_code = new_code or cov.fit_code_id()
    per_world: dict[str, dict] = {}
    both: dict[str, list] = {"old": [], "new": []}
    for name, world, lat, lon, _day, _seed in cov._cases():
        errs = []
        for code in (old_code, new_code):
            path = cov._fit_path(cache, code, method, name)
            rec = json.loads(path.read_text()) if path.is_file() else None
            if rec is None or not rec.get("solved"):
                break
            g = rec["geolocation"]
            errs.append(float(geodesic_distance_km(lat, lon, g["lat"], g["lon"])))
        if len(errs) < 2:
            continue
        w = per_world.setdefault(world, {"old": [], "new": []})
        for k, e in zip(("old", "new"), errs):
            w[k].append(e)
            both[k].append(e)
    if not both["old"]:
        raise SystemExit(f"estimator_compare.py: no day has fits at both {old_code} and {new_code} under "
                         f"{cache}/fits; fit the earlier code first (see the module docstring)")

    def row(d):
        o, n = np.array(d["old"]), np.array(d["new"])
        return {"n": int(o.size), "old": _stats(o), "new": _stats(n), "better": int(np.sum(n < 0.95 * o)),
                "worse": int(np.sum(n > 1.05 * o))}

    return {"method": method, "old_fit_code": old_code, "new_fit_code": new_code,
            "held_out_draw": cov.HELD_OUT_DRAW, "all_days": row(both),
            "per_world": {w: row(d) for w, d in per_world.items()}}


def main(argv: list[str]) -> int:
    from formats import write_json
    from polargeo.results import git_commit, shown_path

    method = next((a.split("=", 1)[1] for a in argv if a.startswith("--method=")), "robust")
    args = [a for a in argv if not a.startswith("--method=")]
    if len(args) < 2:
        print("usage: python scripts/estimator_compare.py OLD_FIT_CODE OLD_COMMIT [CACHE_DIR] [--method=M]",
              file=sys.stderr)
        return 2
    cache = Path(args[2]) if len(args) > 2 else ROOT / "out" / "coverage"
    rep = compare(cache, args[0], method)
    rep = {"command": "python scripts/estimator_compare.py " + " ".join(shown_path(a) if a == str(cache) else a
                                                                        for a in argv),
           "git": git_commit(), "old_commit": args[1]} | rep
    out = ROOT / "results" / "coverage" / "estimator_comparison.json"
    write_json(out, rep)
    print(json.dumps(rep["all_days"]), f"\nwrote {shown_path(out)}")
    return 0


if __name__ == "__main__":
    # Run as a script, the project root comes first on the path; imported (by the tests) it leaves
    # the importer's path alone.
    sys.path.insert(0, str(ROOT))
    sys.exit(main(sys.argv[1:]))
