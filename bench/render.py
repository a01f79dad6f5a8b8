"""Benchmark: seconds per rendered frame, and what multiple scattering does to the pattern.

Prints s/frame for 64x64 and 128x128 at 16 and 64 spp, single scattering
(max_depth 2, no sky) vs multiple scattering (max_depth 64, Rayleigh sky; raw
and with the multiple-scattering filter of render/render_frame.py), each as a
ratio to the baseline (single scattering, 64x64, 64 spp) timed in the same
process. Kernels are compiled before timing (Mitsuba's JIT compile happens
once per scene configuration); the figure is the median of --reps renders.

With --accuracy it also prints, per water type, the DoLP mean and the AoP RMS
of multiple-scattering renders against the single-scattering model of
physics/.

Usage: python bench/render.py [--reps 5] [--accuracy] [--water clear]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402

from render.render_frame import RenderRequest, render_stokes  # noqa: E402


def time_frame(req: RenderRequest, reps: int) -> tuple[float, float]:
    """Median wall-clock and CPU (all threads of this process) seconds per frame."""
    render_stokes(req)  # compile / warm the kernel cache
    wall, cpu = [], []
    for i in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        render_stokes(RenderRequest(**{**req.__dict__, "seed": i + 1}))
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def timings(reps: int, water: str, sizes=(64, 128), spps=(16, 64), goal_size: int = 64) -> None:
    base = RenderRequest(45.0, 30.0, water=water, size=goal_size, spp=64, max_depth=2, sky="none")
    t_base, c_base = time_frame(base, reps)
    print(f"baseline: single scattering 64x64, 64 spp, water={water}: {t_base:.3f} s/frame "
          f"({c_base:.3f} CPU-s)")
    print("(wall s/frame depends on what else runs; CPU-s/frame = work, ~2x wall on 2 idle cores)")
    print(f"{'size':>7} {'spp':>4} {'mode':<28} {'s/frame':>8} {'CPU-s':>7} {'x baseline (CPU)':>16}")
    modes = [("single (depth 2, no sky)", dict(max_depth=2, sky="none")),
             ("multiple + sky (raw)", dict(max_depth=64, sky="rayleigh", ms_filter_px=0.0)),
             ("multiple + sky (filtered)", dict(max_depth=64, sky="rayleigh", ms_filter_px=None))]
    for size in sizes:
        for spp in spps:
            for label, kw in modes:
                req = RenderRequest(45.0, 30.0, water=water, size=size, spp=spp, **kw)
                t, c = time_frame(req, reps)
                print(f"{size:>4}x{size:<3} {spp:>4} {label:<28} {t:8.3f} {c:7.3f} {c / c_base:16.2f}")
    goal, goal_cpu = time_frame(RenderRequest(45.0, 30.0, water=water, size=goal_size, spp=64, max_depth=64,
                                              sky="rayleigh", ms_filter_px=0.0), reps)
    print(f"goal check: multiple scattering + sky, 64x64/64 spp: {goal:.3f} s/frame, {goal_cpu:.3f} CPU-s "
          f"(goal <= 0.2 s on 2 cores)")


def _wrap(a):
    return (a + 90.0) % 180.0 - 90.0


def accuracy() -> None:
    from physics.fisheye import FisheyeCamera
    from physics.single_scattering import single_scattering_stokes
    from physics.stokes import aop_deg, dolp
    from scenes import load_water

    cam = FisheyeCamera.square(64)
    print("multiple scattering vs the single-scattering model (64x64, depth 1 m, azimuth 30°)")
    print(f"{'water':<8} {'elev':>4} {'sky':<8} {'spp':>5} {'filter':>6} {'DoLP MS':>8} {'DoLP SS':>8} "
          f"{'AoP RMS':>8} {'wRMS':>6}")
    for name in ("clear", "coastal", "turbid"):
        w = load_water(name)
        for elevation in (20.0, 45.0, 70.0):
            R = np.asarray(single_scattering_stokes(
                elevation, 30.0, cam, n_water=w.n_water, particle_fraction=w.particle_fraction,
                particle_g=w.g, particle_p_max=w.p_max, depolarization=w.depolarization,
                sigma_t_per_m=w.sigma_t_per_m, albedo=w.albedo))
            m = np.asarray(dolp(R)) > 0.05
            for sky, spp, filt in (("none", 1024, 0.0), ("none", 256, None),
                                   ("rayleigh", 256, None), ("uniform", 256, None)):
                S = render_stokes(RenderRequest(elevation, 30.0, water=name, spp=spp, sky=sky,
                                                ms_filter_px=filt, seed=11))
                e = _wrap(np.asarray(aop_deg(S)) - np.asarray(aop_deg(R)))
                wgt = np.hypot(S[..., 1], S[..., 2]) * m
                rms = math.sqrt(np.mean(e[m] ** 2))
                wrms = math.sqrt(np.sum(wgt * e**2) / np.sum(wgt))
                f = "off" if filt == 0.0 else "2px"
                print(f"{name:<8} {elevation:4.0f} {sky:<8} {spp:5d} {f:>6} {np.asarray(dolp(S))[m].mean():8.3f} "
                      f"{np.asarray(dolp(R))[m].mean():8.3f} {rms:8.2f} {wrms:6.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--water", default="clear")
    ap.add_argument("--accuracy", action="store_true", help="also print the multiple-scattering numbers")
    ap.add_argument("--no-timings", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes: checks that the script runs (seconds)")
    args = ap.parse_args()
    from render.mitsuba_setup import setup_mitsuba

    print(f"Mitsuba variant: {setup_mitsuba()}, {os.cpu_count()} CPUs")
    if args.smoke:
        timings(1, args.water, sizes=(16,), spps=(4,), goal_size=16)
    elif not args.no_timings:
        timings(args.reps, args.water)
    if args.accuracy:
        accuracy()


if __name__ == "__main__":
    main()
