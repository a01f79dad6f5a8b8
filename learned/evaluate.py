"""A checkpoint on synthesized sequences of chosen sites: curve RMSE, the head's and the curve→solver's error.

Sequences come from the splice synthesizer with every other site
excluded, so only the chosen sites' frames appear (for a held-out site:
frames the checkpoint never saw). Frames are rotated by the synthesizer at
the library's resolution and area-averaged by the model, as at inference
on a sequence folder. Truth (lat, lon, elevations) is used only to score,
after the estimate.
"""

from __future__ import annotations

from typing import Any, Iterator, Sequence

import numpy as np


def site_sequences(libraries, seq_len: int, n: int, seed: int, *, include: Sequence[str] | None = None,
                   exclude: Sequence[str] = (), synth_options: dict[str, Any] | None = None) -> Iterator[dict]:
    """``n`` synthesized sequences whose frames come only from ``include`` (default: every site not in ``exclude``)."""
    from formats.library import Library
    from synth import SequenceStream, SynthConfig

    libs = [Library(p) for p in libraries]
    all_sites = sorted({s for lib in libs for s in lib.sites})
    keep = [s for s in (include if include is not None else all_sites) if s not in set(exclude)]
    others = tuple(s for s in all_sites if s not in keep)
    opts = {"min_present": min(SynthConfig.min_present, int(seq_len)), **(synth_options or {})}
    stream = SequenceStream(libs, SynthConfig(n_samples=seq_len, exclude_sites=others, **opts), seed=seed)
    it = stream.iter_stream()
    for _ in range(int(n)):
        yield next(it)


def evaluate_sites(model, libraries, sites, n: int = 8, seed: int = 12345, solve: bool = True,
                   synth_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Per-sequence and summary errors of ``model`` on ``n`` sequences spliced from ``sites`` only."""
    from learned.infer import predict_arrays, solve_curve
    from physics.geodesy import geodesic_distance_km

    rows = []
    for seq in site_sequences(libraries, model.cfg.seq_len, n, seed, include=list(sites),
                              synth_options=synth_options):
        m = np.asarray(seq["mask"], bool)
        p = predict_arrays(model, seq["frames"][m], seq["utc_s"][m])
        err = p["elevation_deg"] - seq["elevation_deg"][m]
        row = {"lat": seq["lat"], "lon": seq["lon"], "arc": seq.get("arc"), "n_frames": int(m.sum()),
               "curve_rmse_deg": float(np.sqrt(np.mean(err ** 2))),
               "curve_bias_deg": float(np.mean(err)),
               "mean_sigma_deg": float(np.mean(p["sigma_deg"])),
               "head_km": float(geodesic_distance_km(seq["lat"], seq["lon"], p["lat"], p["lon"]))}
        if solve:
            utc = (np.asarray(seq["utc_s"][m]) * 1e9).astype("int64").astype("datetime64[ns]")
            g = solve_curve(utc, p["elevation_deg"], p["sigma_deg"])
            row["solver_km"] = float(geodesic_distance_km(seq["lat"], seq["lon"], g.lat_deg, g.lon_deg))
        rows.append(row)
    keys = ["curve_rmse_deg", "head_km"] + (["solver_km"] if solve else [])
    summary = {f"median_{k}": float(np.median([r[k] for r in rows])) for k in keys}
    summary.update({f"mean_{k}": float(np.mean([r[k] for r in rows])) for k in keys})
    return {"sites": list(sites), "n": len(rows), "seed": int(seed), **summary, "sequences": rows}


def main(argv=None) -> None:
    """``python -m learned.evaluate CHECKPOINT --library FILE --site NAME [-n 8] [--out FILE.json]``."""
    import argparse
    import json

    from formats import write_json
    from learned.infer import load_model

    ap = argparse.ArgumentParser(description="Score a checkpoint on synthesized sequences of some sites.")
    ap.add_argument("checkpoint")
    ap.add_argument("--library", action="append", required=True)
    ap.add_argument("--site", action="append", required=True)
    ap.add_argument("-n", type=int, default=8)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    model, _ = load_model(a.checkpoint)
    res = evaluate_sites(model, a.library, a.site, n=a.n, seed=a.seed)
    res["checkpoint"] = a.checkpoint
    if a.out:
        write_json(a.out, res)
    print(json.dumps({k: v for k, v in res.items() if k != "sequences"}, indent=1))


__all__ = ["evaluate_sites", "site_sequences", "main"]

if __name__ == "__main__":
    main()
