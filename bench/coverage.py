"""Coverage of the reported 1σ / 2σ error ellipses of ``polargeo locate`` (analytic path).

Renders small Mitsuba days in several worlds (sky DoLP, overcast share, sun
dimming, water type and depth), fits every frame with the analytic frame fit
exactly as :func:`polargeo.locate.fit_sequence` does, solves with the shared
solver and asks how often the truth falls inside the reported 1σ and 2σ
ellipses. For a 2-D Gaussian those fractions are 1 − e^(−1/2) = 39.3 % and
1 − e^(−2) = 86.5 %.

Held-out discipline: the ellipse calibration of :mod:`inversion.ellipse_calibration`
(its global factor) is chosen on the DEVELOPMENT worlds only (``--choose``);
the report gives the coverage on the other worlds, which never influenced it.

Usage::

    nice python bench/coverage.py run CACHE_DIR [--per-world N]   # render + fit (resumable), then report
    nice python bench/coverage.py choose CACHE_DIR                 # print the factor the dev worlds call for
    python bench/coverage.py --smoke                               # synthetic curves, no render, no report

Writes ``results/coverage/report.json`` (rows, aggregates, git commit, command).
"""

from __future__ import annotations

import json
import subprocess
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
}
RENDER = dict(n_frames=16, size=32, spp=16, max_depth=2)
N_DEV = 16          # sequences per development world
N_TEST = 25         # sequences per reported world (4 x 25 = 100)
P1, P2 = 1 - np.exp(-0.5), 1 - np.exp(-2.0)


def _cases(per_world: int | None):
    """Deterministic (name, world, lat, lon, day) per world: seeded, places spread over the globe."""
    out = []
    for w_i, world in enumerate(WORLDS):
        n = per_world or (N_DEV if world.startswith("dev_") else N_TEST)
        rng = np.random.default_rng(1000 + w_i)
        for k in range(n):
            lat = float(np.round(rng.uniform(-55, 60), 2))
            lon = float(np.round(rng.uniform(-180, 180), 2))
            doy = int(rng.integers(1, 365))
            day = str(np.datetime64("2025-01-01") + np.timedelta64(doy - 1, "D"))
            out.append((f"{world}_{k:03d}", world, lat, lon, day))
    return out


def _curve_path(cache: Path, name: str) -> Path:
    return cache / "curves" / f"{name}.json"


def _smoke_rows() -> list[dict]:
    """Two synthetic curves (ephemeris + seeded noise, no render, no fit): exercises solve and report only."""
    import jax

    from physics.ephemeris import sun_position
    from physics.utc import format_utc, parse_utc

    rows = []
    for k, world in enumerate(("dev_clear", "hazy_sky")):
        utc = parse_utc([f"2025-06-01T{h:02d}:00:00Z" for h in range(12, 22)])
        with jax.enable_x64(True):
            el = np.asarray(sun_position(utc, 30.0, -60.0)[0])
        el = el + np.random.default_rng(k).normal(0, 0.5, el.size)
        rows.append({"name": f"{world}_smoke", "world": world, "lat": 30.0, "lon": -60.0, "day": "2025-06-01",
                     "utc": format_utc(utc), "elevation_deg": el.tolist(), "sigma_deg": [0.5] * el.size,
                     "used": [bool(e > 5) for e in el]})
    return rows


def prepare(cache: Path, per_world: int | None = None) -> list[dict]:
    """Render (resumable) and fit each case; the fitted curve is cached as JSON."""
    import jax

    from formats import write_json
    from physics.utc import format_utc
    from polargeo.locate import fit_sequence
    from render import render_sequence

    cases = _cases(per_world)
    (cache / "curves").mkdir(parents=True, exist_ok=True)
    rows = []
    t0 = time.time()
    for i, (name, world, lat, lon, day) in enumerate(cases):
        cp = _curve_path(cache, name)
        if cp.is_file():
            rows.append(json.loads(cp.read_text()))
            continue
        folder = cache / "seq" / name
        kw = dict(RENDER, **WORLDS[world])
        if not (folder / "sequence.json").is_file():
            render_sequence(folder, lat=lat, lon=lon, day=day, seed=i, **kw)
        with jax.enable_x64(False):
            seq, curve = fit_sequence(folder)
        row = {"name": name, "world": world, "lat": lat, "lon": lon, "day": day,
               "utc": [format_utc(t) for t in seq.utc], "elevation_deg": [float(v) for v in curve.elevation_deg],
               "sigma_deg": [float(v) for v in curve.sigma_deg], "used": [bool(v) for v in curve.used]}
        write_json(cp, row)
        rows.append(row)
        print(f"[{i + 1}/{len(cases)}] {name} {time.time() - t0:.0f}s", flush=True)
    return rows


def solve(rows: list[dict]) -> list[dict]:
    """Solve every cached curve; adds the raw covariance, residuals and the error vector [km]."""
    import jax

    from inversion.geolocate import geolocate
    from physics.geodesy import geodesic_distance_km

    out = []
    for r in rows:
        used = np.array(r["used"])
        if used.sum() < 3:
            out.append(dict(r, solved=False))
            continue
        with jax.enable_x64(True):
            g = geolocate(r["utc"], np.array(r["elevation_deg"]), np.array(r["sigma_deg"]), mask=used)
        # Error vector in local north/east km (small-angle, at the truth).
        km_per_deg = 111.195
        dn = (r["lat"] - g.lat_deg) * km_per_deg
        de = ((r["lon"] - g.lon_deg + 180) % 360 - 180) * km_per_deg * np.cos(np.radians(r["lat"]))
        out.append(dict(r, solved=True, lat_hat=g.lat_deg, lon_hat=g.lon_deg,
                        error_km=float(geodesic_distance_km(r["lat"], r["lon"], g.lat_deg, g.lon_deg)),
                        err_ne_km=[float(dn), float(de)], geolocation=g))
    return out


def _d2(row, factor: float) -> float:
    """Squared Mahalanobis distance of the truth under the (calibrated) ellipse covariance."""
    from inversion.ellipse_calibration import calibrate_geolocation

    g = calibrate_geolocation(row["geolocation"], factor=factor)
    cov = _cov_ne_km2(g.cov_deg2, row["lat"])
    e = np.array(row["err_ne_km"])
    try:
        return float(e @ np.linalg.solve(cov, e))
    except np.linalg.LinAlgError:
        return float("inf")


def _cov_ne_km2(cov_deg2, lat):
    k = 111.195
    j = np.diag([k, k * np.cos(np.radians(lat))])
    return j @ np.asarray(cov_deg2) @ j.T


def _coverage(rows, factor):
    d2 = np.array([_d2(r, factor) for r in rows])
    return d2, float(np.mean(d2 <= 1.0)), float(np.mean(d2 <= 4.0))


def choose_factor(solved: list[dict]) -> float:
    """The global ellipse factor the DEVELOPMENT worlds call for: 2σ coverage closest to 86.5 %."""
    dev = [r for r in solved if r["world"].startswith("dev_") and r["solved"]]
    grid = np.round(np.arange(1.0, 8.01, 0.25), 2)
    scores = [abs(_coverage(dev, f)[2] - P2) + 0.5 * abs(_coverage(dev, f)[1] - P1) for f in grid]
    return float(grid[int(np.argmin(scores))])


def report(solved: list[dict], command: str) -> dict:
    from inversion.ellipse_calibration import CALIBRATION_FACTOR, calibrate_geolocation

    def agg(rows, factor):
        rows = [r for r in rows if r["solved"]]
        if not rows:
            return None
        d2, c1, c2 = _coverage(rows, factor)
        return {"n": len(rows), "cover_1sigma": round(c1, 3), "cover_2sigma": round(c2, 3),
                "median_error_km": round(float(np.median([r["error_km"] for r in rows])), 1),
                "flagged_mismatch": int(sum(calibrate_geolocation(r["geolocation"]).model_mismatch for r in rows))}

    test = [r for r in solved if not r["world"].startswith("dev_")]
    per_world = {w: {"calibrated": agg([r for r in solved if r["world"] == w], CALIBRATION_FACTOR),
                     "uncalibrated": agg([r for r in solved if r["world"] == w], None)} for w in WORLDS}
    rows_out = []
    for r in solved:
        row = {k: r[k] for k in ("name", "world", "lat", "lon", "day")}
        if r["solved"]:
            c = calibrate_geolocation(r["geolocation"])
            row.update(lat_hat=round(r["lat_hat"], 4), lon_hat=round(r["lon_hat"], 4),
                       error_km=round(r["error_km"], 2), d2_calibrated=round(_d2(r, CALIBRATION_FACTOR), 4),
                       d2_uncalibrated=round(_d2(r, None), 4), semi_major_km=round(c.ellipse.semi_major_km, 1),
                       chi2_reduced=round(float(r["geolocation"].chi2_reduced), 3),
                       residual_lag1=round(c.residual_lag1, 3), model_mismatch=c.model_mismatch)
        rows_out.append(row)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = None
    return {"command": command, "git_commit": commit, "render": RENDER, "worlds": WORLDS,
            "development_worlds": [w for w in WORLDS if w.startswith("dev_")],
            "calibration_factor": CALIBRATION_FACTOR, "gaussian_2d": {"cover_1sigma": round(P1, 3),
                                                                     "cover_2sigma": round(P2, 3)},
            "held_out": {"calibrated": agg(test, CALIBRATION_FACTOR), "uncalibrated": agg(test, None)},
            "per_world": per_world, "rows": rows_out}


def main(argv: list[str]) -> int:
    smoke = "--smoke" in argv
    args = [a for a in argv if a != "--smoke"]
    mode = args[0] if args else "run"
    cache = Path(args[1]) if len(args) > 1 else ROOT / "out" / "coverage"
    per_world = int(args[args.index("--per-world") + 1]) if "--per-world" in args else None
    rows = _smoke_rows() if smoke else prepare(cache, per_world)
    solved = solve(rows)
    if mode == "choose":
        print(f"development worlds call for factor {choose_factor(solved)}")
        return 0
    rep = report(solved, "python bench/coverage.py " + " ".join(argv))
    if smoke:
        print(json.dumps(rep["held_out"] | {"per_world": rep["per_world"]})[:400])
        return 0
    from formats import write_json

    out = ROOT / "results" / "coverage" / "report.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, rep)
    print(json.dumps({"held_out": rep["held_out"], "per_world": rep["per_world"]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
