"""Per-frame elevation error of the robust fit against the ephemeris, binned by the sun's elevation.

A diagnostic that chooses nothing: where along the day the robust fit's
elevations are biased, on sequences of ``bench/coverage.py``'s cache
(development worlds), and how the bias changes when nuisances of
:mod:`inversion.robust_model` are pinned (``--pin NAME=LO,HI`` narrows a
nuisance's bounds in this process and centres its prior between them; e.g.
``--pin diffuse_1=-1e-7,0`` … for "no diffuse light"). The fit reads
pixels, masks, times and the camera only; the truth (place) is read after
the fit, to compute the ephemeris' elevations the errors are taken against.

Per sequence: the fitted minus the true elevation [°] of every frame the
fit used, and the error [km]; per configuration: the median error in each
elevation bin of :data:`BINS_DEG` (a systematic bias shows as a nonzero
median; render noise averages out).

Usage::

    python scripts/elevation_bias.py [--cache=out/coverage] [--out=FILE] \\
        --sequences=dev_clear_000,dev_coastal_000,... [LABEL[:NAME=LO,HI[;NAME=LO,HI...]] ...]

Each positional argument is one configuration (default: ``main``, the
model as shipped); all run in this process, one after the other, each in a
subprocess of its own so pinned bounds never leak into the next.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: Elevation bins [°] of the summary: low sun, morning/evening, mid, high.
BINS_DEG = (0.0, 5.0, 15.0, 25.0, 40.0, 60.0, 90.0)


def parse_config(text: str) -> tuple[str, dict[str, tuple[float, float]]]:
    """``LABEL[:NAME=LO,HI;...]`` → (label, {name: (lo, hi)}); a one-line SystemExit when malformed."""
    label, _, spec = text.partition(":")
    pins = {}
    for item in filter(None, spec.split(";")):
        name, eq, rng = item.partition("=")
        try:
            lo, hi = (float(v) for v in rng.split(","))
        except ValueError:
            raise SystemExit(f"error: {text!r}: a pin is NAME=LO,HI (got {item!r})") from None
        if not eq or not lo < hi:
            raise SystemExit(f"error: {text!r}: a pin is NAME=LO,HI with LO < HI (got {item!r})")
        pins[name] = (lo, hi)
    if not label:
        raise SystemExit(f"error: {text!r}: a configuration needs a label")
    return label, pins


def binned_medians(true_deg, error_deg, bins=BINS_DEG) -> list[dict]:
    """Median, count and spread (median |error − median|) of the errors per elevation bin (empty bins left out)."""
    true_deg, error_deg = np.asarray(true_deg, float), np.asarray(error_deg, float)
    ok = np.isfinite(true_deg) & np.isfinite(error_deg)
    out = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        e = error_deg[ok & (true_deg >= lo) & (true_deg < hi)]
        if e.size:
            med = float(np.median(e))
            out.append({"bin_deg": [lo, hi], "n": int(e.size), "median_deg": round(med, 3),
                        "mad_deg": round(float(np.median(np.abs(e - med))), 3)})
    return out


def run_config(cache: Path, names: list[str], pins: dict) -> dict:
    """Fit ``names`` with ``pins`` applied (in this process) and return the per-sequence errors."""
    from inversion import robust_model

    for name, (lo, hi) in pins.items():
        if name not in robust_model.NUISANCES:
            raise SystemExit(f"error: --pin {name}: not a nuisance ({', '.join(robust_model.NUISANCES)})")
        robust_model.BOUNDS[name] = (lo, hi)
        robust_model.PRIOR_CENTRE[name] = 0.5 * (lo + hi)
    from polargeo.evaluate import _true_elevation
    from polargeo.locate import locate_sequence

    seqs = {}
    for name in names:
        folder = cache / "seq" / name
        if not (folder / "sequence.json").is_file():
            raise SystemExit(f"error: {folder}: no sequence.json; render it with `python bench/coverage.py render {cache}`")
        r = locate_sequence(folder, method="robust")
        truth = json.loads((folder / "sequence.json").read_text())["truth"]   # after the fit: scoring only
        c = r.curve
        true = _true_elevation(c.utc, truth["lat"], truth["lon"])
        err = np.where(c.used, c.elevation_deg - true, np.nan)
        seqs[name] = {"error_km": round(float(r.error_km), 3), "true_elevation_deg": np.round(true, 3).tolist(),
                      "elevation_error_deg": [None if not np.isfinite(v) else round(float(v), 3) for v in err],
                      "nuisances": {k: round(float(v), 6) for k, v in (c.nuisances or {}).items()}}
        print(f"{name}: {r.error_km:.1f} km", file=sys.stderr, flush=True)
    return seqs


def summarize(seqs: dict) -> dict:
    true = np.concatenate([s["true_elevation_deg"] for s in seqs.values()])
    err = np.concatenate([[np.nan if v is None else v for v in s["elevation_error_deg"]] for s in seqs.values()])
    return {"bins": binned_medians(true, err),
            "median_error_km": round(float(np.median([s["error_km"] for s in seqs.values()])), 3)}


def main(argv: list[str]) -> int:
    opts = {a.split("=", 1)[0]: a.split("=", 1)[1] for a in argv if a.startswith("--") and "=" in a}
    configs = [a for a in argv if not a.startswith("--")] or ["main"]
    cache = Path(opts.get("--cache", "out/coverage"))
    names = [n for n in opts.get("--sequences", "").split(",") if n]
    if not names:
        raise SystemExit("error: give --sequences=NAME,NAME,... (folders under CACHE/seq)")
    if "--one" in opts:                       # the subprocess of one configuration
        label, pins = parse_config(opts["--one"])
        print(json.dumps(run_config(cache, names, pins)))
        return 0
    from formats import write_json
    from polargeo.results import git_commit

    out = {"command": "python scripts/elevation_bias.py " + " ".join(argv), "git": git_commit(ROOT),
           "bins_deg": list(BINS_DEG), "configs": {}}
    for text in configs:
        label, pins = parse_config(text)
        p = subprocess.run([sys.executable, __file__, f"--cache={cache}", f"--sequences={','.join(names)}",
                            f"--one={text}"], capture_output=True, text=True, cwd=ROOT)
        if p.returncode != 0:
            raise SystemExit(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"error: {text} failed")
        seqs = json.loads(p.stdout)
        out["configs"][label] = {"pins": {k: list(v) for k, v in pins.items()}, **summarize(seqs), "sequences": seqs}
        print(label, json.dumps(out["configs"][label]["bins"]), flush=True)
    dest = Path(opts.get("--out", "results/diagnostics/elevation_bias.json"))
    write_json(dest, out)
    print(f"wrote {dest}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main(sys.argv[1:]))
