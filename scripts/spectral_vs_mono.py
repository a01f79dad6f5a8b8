"""What the spectral renderer changes in AoP and DoLP against the monochrome one, per water type.

For each (sun elevation, water) case the same scene is rendered three times
with the default multiple-scattering pipeline: monochrome (the water's
550 nm optics, E_sun = 1), monochrome again with another sampler seed (the
Monte Carlo floor), and spectral (``llvm_ad_spectral_polarized``: sun, sky,
water and the IMX250MZR's QE, :mod:`render.spectral`). Inside Snell's window
(2° inside its edge) where the mono DoLP exceeds 0.05, it reports the RMS of
the AoP difference [°] and the mean DoLP difference (spectral − mono), each
next to the same figures between the two monochrome seeds.

Usage::

    python scripts/spectral_vs_mono.py --out results/spectral/report.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _window(size: int, fov_deg: float, n_water: float, margin_deg: float = 2.0) -> np.ndarray:
    from physics.fisheye import FisheyeCamera, pixel_polar
    from physics.snell import critical_angle_deg

    zen, _, inside = (np.asarray(a) for a in pixel_polar(FisheyeCamera.square(size, fov_deg)))
    return inside & (zen < float(critical_angle_deg(n_water)) - margin_deg)


def _compare(a: np.ndarray, b: np.ndarray, sel: np.ndarray) -> dict:
    from physics.stokes import aop_deg, dolp

    m = sel & (np.asarray(dolp(a)) > 0.05)
    d = (np.asarray(aop_deg(b)) - np.asarray(aop_deg(a)) + 90.0) % 180.0 - 90.0
    return {"aop_rms_deg": float(np.sqrt(np.mean(d[m] ** 2))),
            "dolp_mean_diff": float(np.mean(np.asarray(dolp(b))[sel] - np.asarray(dolp(a))[sel])),
            "pixels": int(m.sum())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/spectral/report.json")
    ap.add_argument("--elevations", type=float, nargs="+", default=[20.0, 45.0, 70.0])
    ap.add_argument("--waters", nargs="+", default=["clear", "coastal", "turbid"])
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--max-depth", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from formats.atomic import write_json
    from render import RenderRequest, render_stokes
    from scenes import load_water

    cases, per_water = [], {}
    for water in args.waters:
        n = load_water(water).n_water
        sel = _window(args.size, 185.0, n)
        rows = []
        for k, el in enumerate(args.elevations):
            base = dict(sun_elevation_deg=el, sun_azimuth_deg=120.0, water=water, size=args.size, spp=args.spp,
                        max_depth=args.max_depth, sky="rayleigh", seed=args.seed + 101 * k)
            mono = render_stokes(RenderRequest(**base))
            floor = render_stokes(RenderRequest(**{**base, "seed": base["seed"] + 7}))
            spectral = render_stokes(RenderRequest(**base, spectral=True))
            row = {"water": water, "sun_elevation_deg": el, "spectral_vs_mono": _compare(mono, spectral, sel),
                   "mono_vs_mono_seed": _compare(mono, floor, sel),
                   "s0_ratio_spectral_over_mono": float(spectral[sel, 0].mean() / mono[sel, 0].mean())}
            rows.append(row)
            print(json.dumps(row), flush=True)
        cases += rows
        per_water[water] = {
            "aop_rms_deg": float(np.sqrt(np.mean([r["spectral_vs_mono"]["aop_rms_deg"] ** 2 for r in rows]))),
            "aop_rms_deg_noise_floor": float(np.sqrt(np.mean([r["mono_vs_mono_seed"]["aop_rms_deg"] ** 2
                                                              for r in rows]))),
            "dolp_mean_diff": float(np.mean([r["spectral_vs_mono"]["dolp_mean_diff"] for r in rows])),
            "dolp_mean_diff_noise_floor": float(np.mean([r["mono_vs_mono_seed"]["dolp_mean_diff"] for r in rows]))}
    report = {"what": "spectral (QE-weighted) vs monochrome renders inside Snell's window",
              "command": "python scripts/spectral_vs_mono.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "settings": {"size": args.size, "spp": args.spp, "max_depth": args.max_depth, "seed": args.seed,
                           "sky": "rayleigh", "sun_azimuth_deg": 120.0, "window_margin_deg": 2.0,
                           "aop_pixels": "mono DoLP > 0.05"},
              "per_water": per_water, "cases": cases}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, report)
    print(json.dumps(per_water, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
