"""Evaluation results as data: per-sequence rows, their aggregates and ``report.json``.

One row is one estimator on one test sequence: the estimate, the truth, the
WGS84 geodesic error and its north–south / east–west components, the
elevation RMSE, the solver's Cramér–Rao bound and its flags. Every number a
report or the README quotes is an aggregate of such rows, computed by one
function (:func:`aggregate`) from the rows stored beside it, so a reader can
recompute it from the file.

Error components (signed, in the truth's local frame):

* ``error_ns_km`` — the meridian arc from the truth's latitude to the
  estimate's at the truth's longitude, + when the estimate lies north;
* ``error_ew_km`` — the geodesic from the truth to the point at the truth's
  latitude and the estimate's longitude, + when the estimate lies east.

Both are WGS84 geodesic lengths (Karney's algorithm,
:func:`physics.geodesy.geodesic_distance_km`); they describe the error's
direction and need not add in quadrature to the total error, which is the
geodesic between the truth and the estimate.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery" (median geodesic error and elevation RMSE per site,
   fraction of sequences within a distance).
.. [2] C. F. F. Karney, "Algorithms for geodesics", J. Geodesy 87 (2013) 43–55.
"""

from __future__ import annotations

import datetime as _dt
import math
import subprocess
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from formats import InputError, read_json, write_json
from polargeo.report import finite_or_none, package_versions

__all__ = ["SCHEMA", "PROTOCOLS", "THRESHOLDS_KM", "aggregate", "error_components_km",
           "git_commit", "make_report", "make_row", "read_report", "shown_path", "write_report"]

#: Identifies the layout of ``report.json`` (bump on an incompatible change).
SCHEMA = "polargeo.results/1"
#: The evaluation protocols (docs/evaluation.md).
PROTOCOLS = ("cross-site", "same-site", "worlds", "development")
#: Distances of the "fraction within" columns [km].
THRESHOLDS_KM = (100.0, 500.0, 1000.0)

_ROW_KEYS = ("protocol", "site", "variant", "sequence_id", "day", "world", "arc", "cloudy", "estimator",
             "status", "lat_est", "lon_est", "lat_true", "lon_true", "error_km", "error_ns_km", "error_ew_km",
             "elevation_rmse_deg", "crlb_ns_km", "crlb_ew_km", "crlb_km", "n_frames", "n_used", "flags")


def _wrap180(x: float) -> float:
    return (float(x) + 180.0) % 360.0 - 180.0


def error_components_km(lat_true: float, lon_true: float, lat_est: float, lon_est: float) -> tuple[float, float, float]:
    """(total, north–south, east–west) error of an estimate [km], WGS84 geodesic (module docstring)."""
    from physics.geodesy import geodesic_distance_km

    total = float(geodesic_distance_km(lat_true, lon_true, lat_est, lon_est))
    ns = float(geodesic_distance_km(lat_true, lon_true, lat_est, lon_true)) * math.copysign(1.0, lat_est - lat_true)
    dlon = _wrap180(lon_est - lon_true)
    ew = float(geodesic_distance_km(lat_true, lon_true, lat_true, _wrap180(lon_true + dlon))) * math.copysign(1.0, dlon)
    return total, ns, ew


def make_row(*, protocol: str, site: str, sequence_id: str, estimator: str, lat_true: float, lon_true: float,
             lat_est: float | None = None, lon_est: float | None = None, elevation_rmse_deg: float | None = None,
             crlb_ns_km: float | None = None, crlb_ew_km: float | None = None, n_frames: int = 0, n_used: int = 0,
             flags: Sequence[str] = (), status: str = "ok", variant: str = "prior", day: str | None = None,
             world: Mapping[str, float] | None = None, arc: str = "full", cloudy: bool = False,
             curve: Mapping[str, Sequence[float]] | None = None, wall_s: float | None = None) -> dict[str, Any]:
    """One per-sequence row (the errors are computed here from the estimate and the truth).

    ``status`` is ``"ok"`` or the one-line reason the estimator gave no
    position (then the estimate and errors are None). ``curve`` (optional)
    holds ``utc_s``, ``elevation_deg`` (estimated, None where unused) and
    ``true_elevation_deg`` for the elevation-curve figure.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}: one of {', '.join(PROTOCOLS)}")
    if arc not in ("full", "partial"):
        raise ValueError(f"arc must be 'full' or 'partial' (got {arc!r})")
    ok = status == "ok" and lat_est is not None and lon_est is not None
    err = error_components_km(lat_true, lon_true, lat_est, lon_est) if ok else (None, None, None)
    f = finite_or_none
    ns, ew = (f(crlb_ns_km) if crlb_ns_km is not None else None), (f(crlb_ew_km) if crlb_ew_km is not None else None)
    row = {"protocol": protocol, "site": str(site), "variant": str(variant), "sequence_id": str(sequence_id),
           "day": day, "world": None if world is None else {k: f(v) for k, v in world.items()},
           "arc": arc, "cloudy": bool(cloudy), "estimator": str(estimator), "status": str(status) if not ok else "ok",
           "lat_est": f(lat_est) if ok else None, "lon_est": f(lon_est) if ok else None,
           "lat_true": float(lat_true), "lon_true": float(lon_true),
           "error_km": None if err[0] is None else f(err[0], 3), "error_ns_km": None if err[1] is None else f(err[1], 3),
           "error_ew_km": None if err[2] is None else f(err[2], 3),
           "elevation_rmse_deg": None if (elevation_rmse_deg is None or not ok) else f(elevation_rmse_deg, 4),
           "crlb_ns_km": ns if ok else None, "crlb_ew_km": ew if ok else None,
           "crlb_km": f(math.hypot(ns, ew), 3) if (ok and ns is not None and ew is not None) else None,
           "n_frames": int(n_frames), "n_used": int(n_used), "flags": [str(x) for x in flags]}
    if curve is not None:
        row["curve"] = {k: [None if v is None else f(v, 4) for v in vals] for k, vals in curve.items()}
    if wall_s is not None:
        row["wall_s"] = round(float(wall_s), 2)
    return row


def _values(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    return np.array([r[key] for r in rows if r.get(key) is not None], dtype=float)


def _stats(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The summary of one estimator's rows; a failed row counts as outside every threshold."""
    err = _values(rows, "error_km")
    n = len(rows)
    def m(a):
        return finite_or_none(np.median(a), 3) if a.size else None

    out = {"n": n, "n_failed": sum(r["status"] != "ok" for r in rows),
           "median_km": m(err), "mean_km": finite_or_none(np.mean(err), 3) if err.size else None,
           "median_rmse_deg": m(_values(rows, "elevation_rmse_deg")),
           "median_abs_ns_km": m(np.abs(_values(rows, "error_ns_km"))),
           "median_abs_ew_km": m(np.abs(_values(rows, "error_ew_km"))),
           "median_crlb_km": m(_values(rows, "crlb_km"))}
    for t in THRESHOLDS_KM:
        out[f"within_{t:g}km"] = round(float(np.sum(err <= t)) / n, 4) if n else None
    return out


def aggregate(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Every aggregate of a report, from its rows (the only place they are computed).

    Returns
    -------
    dict
        ``overall``: {estimator: stats}; ``by_site`` and ``by_variant``:
        {group: {estimator: stats}}; ``partial_arc`` and ``cloudy``: the
        overall stats of those subsets ({} when a subset is empty). Stats:
        ``n``, ``n_failed``, ``median_km``, ``mean_km``, ``median_rmse_deg``
        (median over sequences), ``median_abs_ns_km``, ``median_abs_ew_km``,
        ``median_crlb_km`` and ``within_<d>km`` (fraction of all rows,
        failures included, for d in :data:`THRESHOLDS_KM`).
    """
    def by_estimator(subset):
        names = sorted({r["estimator"] for r in subset}, key=_estimator_order(rows))
        return {e: _stats([r for r in subset if r["estimator"] == e]) for e in names}

    def grouped(key):
        groups = sorted({r[key] for r in rows})
        return {g: by_estimator([r for r in rows if r[key] == g]) for g in groups}

    return {"overall": by_estimator(rows), "by_site": grouped("site"), "by_variant": grouped("variant"),
            "partial_arc": by_estimator([r for r in rows if r["arc"] == "partial"]),
            "cloudy": by_estimator([r for r in rows if r["cloudy"]])}


def _estimator_order(rows):
    first = {}
    for i, r in enumerate(rows):
        first.setdefault(r["estimator"], i)
    return lambda e: first[e]


def shown_path(path) -> str:
    """A path as reports show it: relative to the checkout when inside it (no machine paths in results)."""
    root = Path(__file__).resolve().parents[1]
    p = Path(path).resolve()
    return str(p.relative_to(root)) if p.is_relative_to(root) else str(path)


def git_commit(root: str | Path | None = None) -> dict[str, Any]:
    """The checkout's commit and whether its tracked files differ from it (None outside git).

    Files under ``results/`` are left out of that test: they are what runs
    write (several protocols running from one checkout rewrite each other's
    reports and figures), not what made them.
    """
    root = Path(root) if root is not None else Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":(exclude)results"], cwd=root,
                               capture_output=True, text=True, timeout=30).stdout.strip() != ""
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": sha, "dirty": dirty if sha else None}


def make_report(protocol: str, rows: Sequence[Mapping[str, Any]], *, command: str, seeds: Mapping[str, Any],
                settings: Mapping[str, Any], estimators: Mapping[str, Mapping[str, Any]],
                not_run: Iterable[Mapping[str, str]] = (), wall_s: float | None = None) -> dict[str, Any]:
    """The whole ``report.json`` object: provenance, rows and their :func:`aggregate`."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}: one of {', '.join(PROTOCOLS)}")
    rows = [dict(r) for r in rows]
    return {"schema": SCHEMA, "protocol": protocol, "command": command, "git": git_commit(),
            "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "versions": package_versions(), "seeds": dict(seeds), "settings": dict(settings),
            "estimators": {k: dict(v) for k, v in estimators.items()}, "not_run": [dict(x) for x in not_run],
            "wall_s": None if wall_s is None else round(float(wall_s), 1),
            "aggregates": aggregate(rows), "rows": rows}


def write_report(folder: str | Path, report: Mapping[str, Any]) -> Path:
    """Write ``folder/report.json`` atomically (the folder is created)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return write_json(folder / "report.json", report)


def read_report(path: str | Path) -> dict[str, Any]:
    """Read a ``report.json`` (or the folder holding one) and check its schema and aggregates.

    Raises :class:`formats.InputError` when the file is missing, is not a
    report of this schema, or its stored aggregates differ from those of its
    rows (a hand-edited number).
    """
    path = Path(path)
    if path.is_dir() or path.suffix != ".json":
        path = path / "report.json"
    rep = read_json(path, "results report")
    if not isinstance(rep, dict) or rep.get("schema") != SCHEMA:
        raise InputError(path, f"not a polargeo results report (schema {rep.get('schema') if isinstance(rep, dict) else None!r}, "
                               f"expected {SCHEMA!r})", "regenerate it with `polargeo evaluate`")
    missing = [k for r in rep.get("rows", []) for k in _ROW_KEYS if k not in r]
    if missing:
        raise InputError(path, f"a row lacks the field {missing[0]!r}", "regenerate it with `polargeo evaluate`")
    if aggregate(rep["rows"]) != rep.get("aggregates"):
        raise InputError(path, "the stored aggregates differ from those of its rows",
                         "do not edit report.json by hand; regenerate it with `polargeo evaluate`")
    return rep
