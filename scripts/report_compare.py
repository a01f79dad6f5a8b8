"""One estimator's rows in several protocol reports of the same sequences, side by side.

A diagnostic: which of the commits between two runs of a protocol moved an
estimator's results. Each report is a ``report.json`` of ``polargeo
evaluate`` (the committed one, one from ``git show COMMIT:PATH``, or one
run from a frozen checkout of an intermediate commit, perhaps with fewer
variants); only the sequences every report holds are compared. Per world
variant (or per site when the protocol has none): the median elevation
RMSE [°] and the median error [km] in each report, and per sequence the
values themselves. It chooses nothing.

Usage: ``python scripts/report_compare.py [--estimator=robust] [--out=FILE] LABEL=REPORT.json LABEL=REPORT.json ...``
(``REPORT`` may be ``git:COMMIT:PATH``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def load_report(source: str) -> dict:
    """A report checked by :func:`polargeo.results.read_report`, from a file or from git (``git:COMMIT:PATH``)."""
    import tempfile

    from formats import InputError
    from polargeo.results import read_report

    try:
        if not source.startswith("git:"):
            return read_report(source)
        _, commit, path = source.split(":", 2)
        p = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{path}"], capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit(f"error: {source}: {p.stderr.strip() or 'not in git'}")
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / "report.json").write_text(p.stdout)
            return read_report(Path(tmp) / "report.json")
    except InputError as exc:
        raise SystemExit(f"error: {source}: {exc}") from None


def _commit(report: dict) -> str | None:
    git = report.get("git")
    return (git.get("commit") or "")[:12] or None if isinstance(git, dict) else git


def compare(reports: dict[str, dict], estimator: str = "robust") -> dict:
    """The estimator's rows common to every report, grouped by variant (or site), with their medians."""
    rows = {label: {r["sequence_id"]: r for r in rep["rows"] if r["estimator"] == estimator and r["status"] == "ok"}
            for label, rep in reports.items()}
    common = sorted(set.intersection(*(set(r) for r in rows.values())))
    if not common:
        raise SystemExit(f"error: the reports share no solved {estimator} sequence; compare runs of one protocol")
    first = next(iter(rows.values()))
    group = {k: first[k].get("variant") or first[k]["site"] for k in common}
    out = {"estimator": estimator, "reports": {label: {"commit": _commit(rep), "command": rep.get("command")}
                                               for label, rep in reports.items()}, "groups": {}}
    for g in sorted(set(group.values())):
        ids = [k for k in common if group[k] == g]
        entry = {"sequences": ids}
        for field in ("elevation_rmse_deg", "error_km"):
            entry[field] = {label: [rows[label][k][field] for k in ids] for label in rows}
            entry[f"median_{field}"] = {label: round(float(np.median(v)), 3) for label, v in entry[field].items()}
        out["groups"][g] = entry
    return out


def main(argv: list[str]) -> int:
    estimator, out_path, sources = "robust", None, {}
    for a in argv:
        if a.startswith("--estimator="):
            estimator = a.split("=", 1)[1]
        elif a.startswith("--out="):
            out_path = Path(a.split("=", 1)[1])
        elif "=" in a and not a.startswith("-"):
            label, src = a.split("=", 1)
            sources[label] = src
        else:
            raise SystemExit(f"error: {a!r}: give LABEL=REPORT.json (or --estimator=, --out=)")
    if len(sources) < 2:
        raise SystemExit("error: give at least two LABEL=REPORT.json to compare")
    result = compare({label: load_report(src) for label, src in sources.items()}, estimator)
    result["command"] = "python scripts/report_compare.py " + " ".join(argv)
    for g, e in result["groups"].items():
        print(f"{g:18s} RMSE " + " -> ".join(f"{v:.2f}°" for v in e["median_elevation_rmse_deg"].values())
              + "   error " + " -> ".join(f"{v:.1f} km" for v in e["median_error_km"].values()))
    if out_path is not None:
        from formats import write_json

        out_path.parent.mkdir(parents=True, exist_ok=True)
        write_json(out_path, result)
        print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
