"""Coverage of the reported 1σ / 2σ error ellipses of ``polargeo locate``, per method.

Renders small Mitsuba days in several worlds (sky DoLP, overcast share, sun
dimming, water type and depth), locates every sequence with
:func:`polargeo.locate.locate_sequence` — the pipeline behind ``polargeo
locate`` — once per analytic-family method (``robust``, the default, and
``analytic``), and asks how often the truth falls inside the reported 1σ and
2σ ellipses. For a 2-D Gaussian those fractions are 1 − e^(−1/2) = 39.3 % and
1 − e^(−2) = 86.5 %.

What the fit sees: pixels, masks, UTC times and the camera of each sequence,
no water type (``locate_sequence`` reads the ``truth`` block only after the
estimate, for ``error_km``, which is not stored). The truth used for scoring
comes from the case list below.

Held-out discipline: the calibration of :mod:`inversion.ellipse_calibration`
(model-mismatch floor and the radii labelled 1σ and 2σ, per method) is
chosen on the DEVELOPMENT worlds only (``choose``, which fits only those);
the report gives the coverage on the other worlds, which never influenced it.
Each world's days come from a numbered draw (:data:`DEV_DRAW`,
:data:`HELD_OUT_DRAW`, recorded in the report): a held-out draw whose
coverage has been looked at is spent, and the next report draws afresh.

Usage::

    nice python bench/coverage.py run CACHE_DIR      # render missing, fit (resumable), then report
    nice python bench/coverage.py render CACHE_DIR   # render missing only (no fit)
    nice python bench/coverage.py fit CACHE_DIR [dev|held-out] [--method=M]   # render missing, fit only
    nice python bench/coverage.py choose CACHE_DIR   # fit the dev worlds, print the calibration they call for
    nice python bench/coverage.py errors CACHE_DIR   # fit the dev worlds, write their errors per world
    python bench/coverage.py --smoke                 # synthetic curves, no render, no report

Fits are cached per (code, method, sequence) as
``CACHE_DIR/fits/CODE/METHOD/NAME.json``, CODE a hash of the sources the fit
runs (:func:`fit_code_id`), so a change to the estimator never reuses an old
fit; each is written atomically, so a killed run resumes where it stopped.
Writes ``results/coverage/report.json`` (rows, aggregates, draws, code id, git
commit, command); ``errors`` writes ``results/coverage/dev_errors/CODE.json``
(the development worlds' errors and fitted nuisances per method: what a
model change is chosen by, before any held-out run).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

# bench/ holds a render.py: the project root must come first on the path.
ROOT = Path(__file__).resolve().parents[1]
sys.path[0] = str(ROOT)

#: name -> render_sequence world keywords. "dev_*" choose the calibration; the rest are reported.
WORLDS = {
    "dev_clear": dict(water="clear", depth_m=1.0),
    "dev_coastal": dict(water="coastal", depth_m=2.0),
    "hazy_sky": dict(water="clear", depth_m=1.0, sky_dolp_max=0.5),
    "overcast": dict(water="clear", depth_m=1.0, overcast_fraction=0.4),
    "dim_turbid": dict(water="turbid", depth_m=2.0, sun_dimming=0.5),
    "deep_coastal": dict(water="coastal", depth_m=4.0, max_depth=3),
    # Appended after the worlds above (their cases and seeds unchanged): a surface tilted by 3° (a long swell).
    "dev_tilted": dict(water="coastal", depth_m=1.5, surface_tilt_deg=3.0, surface_tilt_azimuth_deg=60.0),
    # Multiple scattering (full path depth): a calibration chosen on single scattering alone is too tight.
    "dev_ms_clear": dict(water="clear", depth_m=3.0, max_depth=64),
    "dev_ms_turbid": dict(water="turbid", depth_m=1.0, max_depth=64),
    "ms_coastal_overcast": dict(water="coastal", depth_m=2.5, max_depth=64, overcast_fraction=0.3),
}
#: The development worlds the calibration is chosen on. ``dev_tilted`` is a diagnostic only: a
#: whole-day tilt shifts the position ~100 km per degree, a bias no floor and radii represent.
CALIBRATION_WORLDS = ("dev_clear", "dev_coastal", "dev_ms_clear", "dev_ms_turbid")
RENDER = dict(n_frames=16, size=32, spp=16, max_depth=2)
N_DEV = 32          # sequences per development world (4 x 32 = 128: the 39 % radius of 32 days is ±9 points)
N_TEST = 25         # sequences per reported world (5 x 25 = 125)
#: World w_i of draw d: days from default_rng(1000·d + w_i), named ``WORLD_dD_K`` for d > 1. Held-out draws 1–9: spent.
DEV_DRAW = 1
HELD_OUT_DRAW = 10
#: Packages whose sources a fit runs (hashed into the fit cache's key); the calibration is applied after.
FIT_CODE = ("formats", "inversion", "physics", "polargeo")
FIT_CODE_EXCLUDE = ("inversion/ellipse_calibration.py", "inversion/ellipse_choice.py")
#: The analytic-family methods a user can pick (each goes through the shared solver).
METHODS = ("robust", "analytic")


def _is_dev(world: str) -> bool:
    return world.startswith("dev_")


def _cases(per_world: int | None = None, *, dev_draw: int = DEV_DRAW, held_out_draw: int = HELD_OUT_DRAW):
    """Deterministic (name, world, lat, lon, day, render seed) per world: seeded, places spread over the globe.

    A world's k-th case depends only on its draw, world index and k, so a
    larger N keeps the first cases and a new draw shares none of them.
    """
    out = []
    for w_i, world in enumerate(WORLDS):
        n = per_world or (N_DEV if _is_dev(world) else N_TEST)
        draw = dev_draw if _is_dev(world) else held_out_draw
        rng = np.random.default_rng(1000 * draw + w_i)
        tag = "" if draw == 1 else f"d{draw}_"
        for k in range(n):
            lat = float(np.round(rng.uniform(-55, 60), 2))
            lon = float(np.round(rng.uniform(-180, 180), 2))
            doy = int(rng.integers(1, 365))
            day = str(np.datetime64("2025-01-01") + np.timedelta64(doy - 1, "D"))
            out.append((f"{world}_{tag}{k:03d}", world, lat, lon, day, (1000 * draw + w_i) * 1000 + k))
    return out


def fit_code_id() -> str:
    """Hash of the sources (and data) under :data:`FIT_CODE` [16 hex digits]: the fit cache's key."""
    h = hashlib.sha256()
    for pkg in FIT_CODE:
        for p in sorted((ROOT / pkg).rglob("*")):
            rel = p.relative_to(ROOT).as_posix()
            if p.is_file() and "__pycache__" not in p.parts and rel not in FIT_CODE_EXCLUDE:
                h.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _fit_path(cache: Path, code: str, method: str, name: str) -> Path:
    return cache / "fits" / code / method / f"{name}.json"


def _geo_record(geo) -> dict:
    """What the calibration and the scoring need of a Geolocation, JSON-ready (no truth)."""
    return geo.to_dict() | {"weights": [float(w) for w in geo.weights]}


def geolocation_from_record(d: dict):
    """Rebuild the :class:`inversion.geolocation_result.Geolocation` of a cached fit."""
    from inversion.geolocation_result import Ellipse, Geolocation, Mode

    ell = Ellipse(*(float(d[k]) for k in ("sigma_ns_km", "sigma_ew_km", "semi_major_km", "semi_minor_km",
                                          "orientation_deg")))
    nan = float("nan")
    modes = tuple(Mode(m["lat"], m["lon"], m["cost"]) for m in d["modes"])
    return Geolocation(lat_deg=d["lat"], lon_deg=d["lon"], cost=d["cost"], chi2_reduced=d["chi2_reduced"],
                       cov_deg2=np.array(d["cov_latlon_deg2"], float), ellipse=ell,
                       crlb_deg2=np.full((2, 2), nan), crlb_ellipse=Ellipse(**{k: float(v) for k, v in d["crlb"].items()}),
                       residuals_deg=np.array([nan if r is None else r for r in d["residuals_deg"]], float),
                       weights=np.array(d["weights"], float), modes=modes,
                       second=None if d["second"] is None else Mode(d["second"]["lat"], d["second"]["lon"],
                                                                    d["second"]["cost"]),
                       ambiguous=d["ambiguous"], ill_posed=d["ill_posed"], reasons=tuple(d["reasons"]),
                       converged=d["converged"], n_samples=d["n_samples"], span_h=d["span_h"],
                       covariance_scaling=d["covariance_scaling"], loss=d["loss"])


def render_missing(cache: Path, cases) -> None:
    """Render the sequences the cache lacks (resumable; the shipped cache has them all)."""
    missing = [(i, c) for i, c in enumerate(cases) if not (cache / "seq" / c[0] / "sequence.json").is_file()]
    if not missing:
        return
    from render import render_sequence

    t0 = time.perf_counter()
    for j, (_i, (name, world, lat, lon, day, seed)) in enumerate(missing):
        render_sequence(cache / "seq" / name, lat=lat, lon=lon, day=day, seed=seed, **dict(RENDER, **WORLDS[world]))
        print(f"rendered {name} ({j + 1}/{len(missing)}, {time.perf_counter() - t0:.0f} s)", flush=True)


def fit_all(cache: Path, cases, methods=METHODS, *, progress: bool = True) -> dict[str, dict[str, dict]]:
    """Locate every cached sequence with every method; {method: {name: record}} (cached per fit)."""
    from formats import write_json
    from polargeo.locate import locate_sequence
    from polargeo.report import rich_progress

    code = fit_code_id()
    out: dict[str, dict[str, dict]] = {m: {} for m in methods}
    bar, tick = rich_progress("locate", disable=not progress, stderr=True)
    with bar:
        for m in methods:
            (cache / "fits" / code / m).mkdir(parents=True, exist_ok=True)
            for i, (name, *_rest) in enumerate(cases):
                path = _fit_path(cache, code, m, name)
                if not path.is_file():
                    t0 = time.perf_counter()
                    try:
                        res = locate_sequence(cache / "seq" / name, method=m)
                        rec = {"name": name, "method": m, "solved": True, "geolocation": _geo_record(res.geolocation),
                               "used": [bool(u) for u in res.curve.used], "nuisances": res.curve.nuisances}
                    except ValueError as exc:          # too few usable frames: counted as unsolved
                        rec = {"name": name, "method": m, "solved": False, "error": str(exc).splitlines()[0]}
                    rec["seconds"] = round(time.perf_counter() - t0, 2)
                    rec["code"] = code
                    write_json(path, rec)
                out[m][name] = json.loads(path.read_text())
                tick(m, i, len(cases))
    return out


def _smoke_fits(cases) -> dict[str, dict[str, dict]]:
    """Synthetic curves (ephemeris + seeded noise, no render, no frame fit) through the shared solver."""
    import jax

    from inversion.geolocate import geolocate
    from physics.ephemeris import sun_position
    from physics.utc import parse_utc

    recs = {}
    for k, (name, world, lat, lon, day, _seed) in enumerate(cases):
        utc = parse_utc([f"{day}T{h:02d}:00:00Z" for h in range(0, 24)])
        with jax.enable_x64(True):
            el = np.asarray(sun_position(utc, lat, lon)[0])
            el = el + np.random.default_rng(k).normal(0, 0.5, el.size)
            g = geolocate(utc, el, np.full(el.size, 0.5), mask=el > 5)
        recs[name] = {"name": name, "method": "robust", "solved": True, "geolocation": _geo_record(g)}
    return {"robust": recs}


def score(cases, fits: dict[str, dict[str, dict]]) -> dict[str, list[dict]]:
    """Per method: rows with the truth, the estimate, its error [km] and error vector (north, east) [km]."""
    from inversion.ellipse_calibration import local_north_east_km
    from physics.geodesy import geodesic_distance_km

    out = {}
    for m, recs in fits.items():
        rows = []
        for name, world, lat, lon, day, _seed in cases:
            r = recs.get(name)
            if r is None:
                continue
            row = {"name": name, "world": world, "lat": lat, "lon": lon, "day": day, "solved": bool(r["solved"])}
            if r["solved"]:
                g = geolocation_from_record(r["geolocation"])
                row.update(geolocation=g, lat_hat=g.lat_deg, lon_hat=g.lon_deg,
                           error_km=float(geodesic_distance_km(lat, lon, g.lat_deg, g.lon_deg)),
                           err_ne_km=local_north_east_km(g.lat_deg, g.lon_deg, lat, lon))
            rows.append(row)
        out[m] = rows
    return out


def _dev(rows):
    return [r for r in rows if _is_dev(r["world"]) and r["solved"]]


def choose(scored: dict[str, list[dict]]) -> dict:
    """Per method, the calibration the DEVELOPMENT worlds call for (:func:`choose_calibration`)."""
    from inversion.ellipse_choice import choose_calibration

    out = {}
    for m, rows in scored.items():
        dev = [r for r in _dev(rows) if r["world"] in CALIBRATION_WORLDS]
        out[m] = choose_calibration([r["geolocation"] for r in dev], [r["err_ne_km"] for r in dev], method=m,
                                    chosen_on=sorted({r["world"] for r in dev}))
    return out


def _agg(rows, m, which: str, cal=None):
    from inversion.ellipse_calibration import COVERAGE_LEVELS, calibrate_geolocation, coverage_radii

    solved = [r for r in rows if r["solved"]]
    if not rows:
        return None
    cov = [coverage_radii(r["geolocation"], r["err_ne_km"], method=m, raw=which == "uncalibrated", calibration=cal) for r in solved]
    inside = np.array([[c[1] <= 1.0, c[2] <= 1.0] for c in cov], float).reshape(-1, 2)
    flagged = np.array([calibrate_geolocation(r["geolocation"], method=m, calibration=cal).model_mismatch for r in solved], bool)
    # An unsolved sequence reports no ellipse: it counts as not covered.
    n = len(rows)
    return {"n": n, "n_solved": len(solved),
            "cover_1sigma": round(float(inside[:, 0].sum() / n), 3), "cover_2sigma": round(float(inside[:, 1].sum() / n), 3),
            "nominal": {"cover_1sigma": round(COVERAGE_LEVELS[0], 3), "cover_2sigma": round(COVERAGE_LEVELS[1], 3)},
            "median_error_km": round(float(np.median([r["error_km"] for r in solved])), 1) if solved else None,
            "median_semi_major_1sigma_km": round(float(np.median(
                [calibrate_geolocation(r["geolocation"], method=m, calibration=cal).ellipse.semi_major_km for r in solved])), 1)
            if solved and which == "calibrated" else None,
            "flagged_mismatch": int(flagged.sum()),
            # Is the flag informative? Coverage among the flagged and the unflagged estimates.
            "cover_2sigma_flagged": round(float(inside[flagged, 1].mean()), 3) if flagged.any() else None,
            "cover_2sigma_unflagged": round(float(inside[~flagged, 1].mean()), 3) if (~flagged).any() else None}


def report(scored: dict[str, list[dict]], command: str) -> dict:
    """The coverage per method: held out (all non-dev worlds), per world, and per row."""
    import dataclasses

    from inversion.ellipse_calibration import CALIBRATIONS, calibrate_geolocation, coverage_radii

    methods = {}
    for m, rows in scored.items():
        test = [r for r in rows if not _is_dev(r["world"])]
        per_world = {w: {k: _agg([r for r in rows if r["world"] == w], m, k) for k in ("calibrated", "uncalibrated")}
                     for w in WORLDS}
        rows_out = []
        for r in rows:
            row = {k: r[k] for k in ("name", "world", "lat", "lon", "day", "solved")}
            if r["solved"]:
                c = calibrate_geolocation(r["geolocation"], method=m)
                _, q1, q2 = coverage_radii(r["geolocation"], r["err_ne_km"], method=m)
                row.update(lat_hat=round(r["lat_hat"], 4), lon_hat=round(r["lon_hat"], 4),
                           error_km=round(r["error_km"], 2), err_ne_km=[round(v, 2) for v in r["err_ne_km"]],
                           in_1sigma=bool(q1 <= 1.0), in_2sigma=bool(q2 <= 1.0),
                           semi_major_1sigma_km=round(c.ellipse.semi_major_km, 1),
                           semi_major_2sigma_km=round(c.ellipse_2sigma.semi_major_km, 1),
                           solver_semi_major_km=round(r["geolocation"].ellipse.semi_major_km, 1),
                           chi2_reduced=round(float(r["geolocation"].chi2_reduced), 3),
                           residual_lag1=round(c.residual_lag1, 3), model_mismatch=c.model_mismatch)
            rows_out.append(row)
        cal = CALIBRATIONS.get(m)
        methods[m] = {"calibration": None if cal is None else dataclasses.asdict(cal),
                      "held_out": {k: _agg(test, m, k) for k in ("calibrated", "uncalibrated")},
                      "per_world": per_world, "rows": rows_out}
    from polargeo.results import git_commit

    return {"command": command, "git_commit": git_commit(ROOT)["commit"], "fit_code": fit_code_id(), "render": RENDER, "worlds": WORLDS,
            "development_worlds": [w for w in WORLDS if _is_dev(w)], "calibration_worlds": list(CALIBRATION_WORLDS),
            "draws": {"development": DEV_DRAW, "held_out": HELD_OUT_DRAW,
                      "rule": "world w_i of draw d: numpy default_rng(1000*d + w_i); render seed (1000*d + w_i)*1000 + k"},
            "n_days": {w: sum(r["world"] == w for r in next(iter(scored.values()), [])) for w in WORLDS},
            "methods": methods}


def dev_errors(scored: dict[str, list[dict]], fits: dict[str, dict[str, dict]], command: str) -> dict:
    """Per method and development world: error quantiles [km] and median fitted nuisances; per-day errors."""
    from polargeo.results import git_commit

    methods = {}
    for m, rows in scored.items():
        per_world = {}
        for w in sorted({r["world"] for r in rows}):
            sel = [r for r in rows if r["world"] == w]
            e = np.array([r["error_km"] for r in sel if r["solved"]])
            nus = [fits[m][r["name"]].get("nuisances") or {} for r in sel if r["solved"]]
            q = {"median_km": np.median(e), "p75_km": np.percentile(e, 75), "worst_km": e.max()} if e.size else {}
            per_world[w] = {"n": len(sel), "n_solved": int(e.size), **{k: round(float(v), 2) for k, v in q.items()},
                            "nuisances_median": {k: round(float(np.median([n[k] for n in nus if k in n])), 4)
                                                 for k in sorted({k for n in nus for k in n})}}
        methods[m] = {"per_world": per_world,
                      "error_km": {r["name"]: round(r["error_km"], 2) if r["solved"] else None for r in rows}}
    return {"command": command, "git_commit": git_commit(ROOT)["commit"], "fit_code": fit_code_id(),
            "draw": DEV_DRAW, "methods": methods}


def _summary(rep: dict) -> dict:
    return {m: {"held_out": v["held_out"], "per_world": {w: a["calibrated"] for w, a in v["per_world"].items()}}
            for m, v in rep["methods"].items()}


def main(argv: list[str]) -> int:
    smoke = "--smoke" in argv
    # --method=NAME fits one method only (two processes can share the work); choose/run need all.
    only = [a.split("=", 1)[1] for a in argv if a.startswith("--method=")]
    args = [a for a in argv if a != "--smoke" and not a.startswith("--method=")]
    mode = args[0] if args else "run"
    cache = Path(args[1]) if len(args) > 1 else ROOT / "out" / "coverage"
    part = args[2] if len(args) > 2 else "all"
    if mode not in ("run", "render", "fit", "choose", "errors") or part not in ("all", "dev", "held-out") \
            or (part != "all" and mode != "fit") \
            or (only and (mode not in ("fit", "errors") or not set(only) <= set(METHODS))):
        print(f"bench/coverage.py: unknown arguments {args!r}; give run|render|choose|errors CACHE_DIR, "
              f"or fit CACHE_DIR [dev|held-out] [--method={'|'.join(METHODS)}]", file=sys.stderr)
        return 2
    cases = _cases(2 if smoke else None)
    if mode in ("choose", "errors") or part == "dev":
        # The calibration is chosen on the development worlds: fit (and read) nothing else.
        cases = [c for c in cases if _is_dev(c[1])]
    elif part == "held-out":
        cases = [c for c in cases if not _is_dev(c[1])]
    if smoke:
        fits = _smoke_fits(cases)
    else:
        render_missing(cache, cases)
        if mode == "render":
            return 0
        fits = fit_all(cache, cases, tuple(only) or METHODS)
        if mode == "fit":
            return 0
    scored = score(cases, fits)
    if mode == "choose":
        for m, cal in choose(scored).items():
            print(f"{m}: {cal!r}")
        return 0
    from formats import write_json
    from polargeo.results import shown_path

    # The cache folder as a checkout-relative path: no machine paths in results.
    command = "python bench/coverage.py " + " ".join(shown_path(a) if len(args) > 1 and a == args[1] else a
                                                     for a in argv)
    if mode == "errors":
        rep = dev_errors(scored, fits, command)
        out = ROOT / "results" / "coverage" / "dev_errors" / f"{rep['fit_code']}.json"
        summary = {m: v["per_world"] for m, v in rep["methods"].items()}
    else:
        rep = report(scored, command)
        out, summary = ROOT / "results" / "coverage" / "report.json", _summary(rep)
    print(json.dumps(summary, indent=None if smoke else 1)[:600 if smoke else None])
    if not smoke:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_json(out, rep)
        print(f"wrote {shown_path(out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
