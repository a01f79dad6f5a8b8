"""Which world parameters an estimator's error follows: rank correlations over evaluated sequences.

Every test sequence of ``polargeo evaluate`` is rendered in a world drawn
from its site's prior, and its row in ``report.json`` keeps that world
(water, sky, depth, tilt, sensor). This script pools the rows of one
estimator over the reports given and prints, per world parameter, the
Spearman rank correlation ρ of the geodesic error with it and its two-sided
p-value, strongest first, with the median error in the parameter's lower
and upper halves. It reads results only: nothing is fitted, and nothing it
prints is used by any estimator (it is a diagnostic for the developers,
read after the frozen runs).

Usage::

    python scripts/error_drivers.py results/cross-site/report.json results/same-site/report.json \\
        [--estimator robust] [--out results/diagnostics/error_drivers.json]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def drivers(rows: list[dict]) -> list[dict]:
    """Per varying world parameter: ρ, p and the median error [km] below / above its median."""
    from scipy.stats import spearmanr

    err = np.array([r["error_km"] for r in rows], float)
    out = []
    for key in sorted({k for r in rows for k in r.get("world", {})}):
        x = np.array([float(r["world"].get(key, np.nan)) for r in rows])
        ok = np.isfinite(x)
        if ok.sum() < 8 or np.ptp(x[ok]) == 0:
            continue
        rho, p = spearmanr(x[ok], err[ok])
        low = x[ok] <= np.median(x[ok])
        out.append({"parameter": key, "rho": round(float(rho), 3), "p": round(float(p), 4), "n": int(ok.sum()),
                    "median_km_low_half": round(float(np.median(err[ok][low])), 1),
                    "median_km_high_half": round(float(np.median(err[ok][~low])), 1) if (~low).any() else None})
    return sorted(out, key=lambda d: -abs(d["rho"]))


def main(argv: list[str]) -> int:
    from formats import InputError, write_json
    from polargeo.results import git_commit, read_report, shown_path

    est = next((a.split("=", 1)[1] for a in argv if a.startswith("--estimator=")), "robust")
    out = next((a.split("=", 1)[1] for a in argv if a.startswith("--out=")), None)
    paths = [a for a in argv if not a.startswith("--")]
    if not paths:
        print("error_drivers.py: give one or more report.json files", file=sys.stderr)
        return 2
    rows, sources = [], []
    for p in paths:
        try:
            rep = read_report(p)
        except InputError as e:
            print(f"error_drivers.py: {e}", file=sys.stderr)
            return 2
        rows += [r for r in rep["rows"] if r.get("estimator") == est and r.get("status") == "ok" and "world" in r]
        sources.append({"report": shown_path(p), "git_commit": rep.get("git", {}).get("commit")})
    if len(rows) < 8:
        print(f"error_drivers.py: only {len(rows)} rows of estimator {est!r} with a world; nothing to correlate",
              file=sys.stderr)
        return 2
    table = drivers(rows)
    print(f"{est}: {len(rows)} sequences, median {np.median([r['error_km'] for r in rows]):.0f} km")
    print(f"{'parameter':28s} {'rho':>6s} {'p':>7s}  median km (low half / high half)")
    for d in table:
        print(f"{d['parameter']:28s} {d['rho']:+6.2f} {d['p']:7.4f}  {d['median_km_low_half']:7.1f} / "
              f"{d['median_km_high_half']}")
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_json(Path(out), {"command": "python scripts/error_drivers.py " + " ".join(argv),
                               "git_commit": git_commit(ROOT)["commit"], "estimator": est, "sources": sources,
                               "n": len(rows), "drivers": table})
        print(f"wrote {shown_path(out)}")
    return 0


if __name__ == "__main__":
    # Run as a script, the project root comes first on the path (bench/ holds a render.py); imported
    # (by the tests) it leaves the importer's path alone.
    sys.path[0] = str(ROOT)
    sys.exit(main(sys.argv[1:]))
