"""Benchmark: the fast SPA ephemeris against the Astropy reference, evaluations/s.

All in one process, warm (jit compiled, IERS tables loaded), best of
``--repeat`` runs:

(a) random triples: ``--n`` (default 1e5) random (time, lat, lon), times
    uniform 1950–2100, locations uniform on the sphere. The fast path is
    timed on all of them (time part: one SPA evaluation per triple in
    float64 NumPy; location part: float32 jax kernel). Astropy is timed on a
    subsample of ``--astropy-n`` (default 2e4) triples and its rate scaled:
    its cost is linear in the count.
(b) grid: 1000 locations × 720 one-minute times (one 12-hour day). The fast
    path computes 720 time parts and 720,000 location parts, timed from the
    UTC times to the arrays of elevation and azimuth, two ways: "exact", the
    SPA at each of the 720 minutes; "grid", the SPA on a 30-minute
    ``SunTermsGrid`` interpolated to the minutes (error 5e-7°; what
    physics/trajectory.py does). Astropy is timed on the same 720 times at
    ``--astropy-locations`` (default 20) of the locations (14,400
    evaluations, broadcast obstime × location) and scaled.
(c) accuracy: max |Δ elevation| and max |Δ azimuth|·cos(elevation) against
    Astropy over the daytime points of both subsamples, for the float32 and
    float64 location kernels, and with UT1−UTC forced to 0 (to show what the
    bundled IERS table buys).
(d) value + gradient w.r.t. (lat, lon): elevation and both partial
    derivatives per (location, time) on grid (b), forward mode (two jvps),
    float32 and float64, time part included (exact SPA); and the solver's
    shape, ``vmap(jacfwd)`` of a 64-time residual over 1000 starting points,
    float64, with the 64 time parts computed once outside (the solver reuses
    them every iteration). Compared with Astropy's value-only rate
    (conservative) and with a forward finite-difference gradient (3 Astropy
    evaluations per point).

Goals: (b) ≥ 10,000×, max error ≤ 0.002°, value+gradient ≥ 2,000×.

    .venv/bin/python bench/ephemeris.py [--n 100000] [--astropy-n 20000] [--repeat 5] [--smoke]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)   # float64 available; float32 chosen per input

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from physics import (  # noqa: E402
    SunTermsGrid,
    sun_elevation_azimuth,
    sun_position_astropy,
    sun_time_terms,
)


def _best(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _random_triples(n, rng):
    t0 = np.datetime64("1950-01-01T00:00:00", "ns")
    span = (np.datetime64("2101-01-01T00:00:00", "ns") - t0) // np.timedelta64(1, "ns")
    t = t0 + (rng.random(n) * span).astype(np.int64) * np.timedelta64(1, "ns")
    lat = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))
    return t, lat, rng.uniform(-180.0, 180.0, n)


_kernel = jax.jit(sun_elevation_azimuth)


def _value_and_grad(terms, lat, lon):
    def el(a, b):
        return sun_elevation_azimuth(terms, a, b)[0]
    e, d_lat = jax.jvp(lambda a: el(a, lon), (lat,), (jnp.ones_like(lat),))
    _, d_lon = jax.jvp(lambda b: el(lat, b), (lon,), (jnp.ones_like(lon),))
    return e, d_lat, d_lon


_value_and_grad_jit = jax.jit(_value_and_grad)


def _errors(el, az, el_ref, az_ref):
    day = el_ref > 0.0
    d_el = np.abs(np.asarray(el, float) - el_ref)[day]
    d_az = np.abs((np.asarray(az, float) - az_ref + 180.0) % 360.0 - 180.0)
    d_az = (d_az * np.cos(np.radians(el_ref)))[day]
    return d_el.max(), d_az.max(), int(day.sum())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--astropy-n", type=int, default=20_000)
    ap.add_argument("--astropy-locations", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--smoke", action="store_true", help="tiny sizes: checks that the script runs (seconds)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.n, args.astropy_n, args.astropy_locations, args.repeat = 2000, 100, 4, 1
    rng = np.random.default_rng(0)
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {os.cpu_count()} CPUs")

    # Warm-up: IERS tables, Astropy's first-call costs.
    sun_position_astropy("2025-06-01T12:00:00Z", 10.0, 10.0)
    sun_time_terms("2025-06-01T12:00:00Z")

    # ---- (a) random triples --------------------------------------------------
    t, lat, lon = _random_triples(args.n, rng)
    lat32, lon32 = lat.astype(np.float32), lon.astype(np.float32)
    jax.block_until_ready(_kernel(sun_time_terms(t[:10]), lat32[:10], lon32[:10]))
    jax.block_until_ready(_kernel(sun_time_terms(t), lat32, lon32))

    def fast_a():
        jax.block_until_ready(_kernel(sun_time_terms(t), lat32, lon32))

    dt_fast_a = _best(fast_a, args.repeat)
    m = min(args.astropy_n, args.n)
    t0 = time.perf_counter()
    el_ref_a, az_ref_a = sun_position_astropy(t[:m], lat[:m], lon[:m])
    dt_astro_a = time.perf_counter() - t0
    rate_astro_a = m / dt_astro_a
    rate_fast_a = args.n / dt_fast_a
    print(f"\n(a) {args.n} random (time, lat, lon) triples, 1950-2100")
    print(f"    astropy   {rate_astro_a:12,.0f} eval/s  (timed on {m} triples: {dt_astro_a:.2f} s; "
          f"scaled to {args.n}: {args.n / rate_astro_a:.1f} s)")
    print(f"    fast f32  {rate_fast_a:12,.0f} eval/s  ({dt_fast_a * 1e3:.1f} ms, SPA time part per triple)")
    print(f"    ratio     {rate_fast_a / rate_astro_a:12,.0f} x")

    # ---- (b) 1000 locations x 720 minutes -----------------------------------
    n_loc, n_t = (20, 24) if args.smoke else (1000, 720)
    step = np.timedelta64(1800 if args.smoke else 60, "s")
    times = np.datetime64("2025-06-21T06:00:00", "ns") + np.arange(n_t) * step
    glat = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, (n_loc, 1))))
    glon = rng.uniform(-180.0, 180.0, (n_loc, 1))
    glat32, glon32 = glat.astype(np.float32), glon.astype(np.float32)
    jax.block_until_ready(_kernel(sun_time_terms(times), glat32, glon32))

    def fast_b():
        jax.block_until_ready(_kernel(sun_time_terms(times), glat32, glon32))

    def fast_b_grid():
        terms = SunTermsGrid.covering(times[0], times[-1], step_s=1800.0).terms(times)
        jax.block_until_ready(_kernel(terms, glat32, glon32))

    terms_b = sun_time_terms(times)
    dt_fast_b = _best(fast_b, args.repeat)
    dt_fast_bg = _best(fast_b_grid, args.repeat)
    dt_time_part = _best(lambda: sun_time_terms(times), args.repeat)
    k = args.astropy_locations
    t0 = time.perf_counter()
    el_ref_b, az_ref_b = sun_position_astropy(times[None, :], glat[:k], glon[:k])
    dt_astro_b = time.perf_counter() - t0
    rate_astro_b = k * n_t / dt_astro_b
    rate_fast_b = n_loc * n_t / dt_fast_b
    rate_fast_bg = n_loc * n_t / dt_fast_bg
    ratio_b = rate_fast_b / rate_astro_b
    ratio_bg = rate_fast_bg / rate_astro_b
    print(f"\n(b) {n_loc} locations x {n_t} minutes = {n_loc * n_t:,} evaluations")
    print(f"    astropy   {rate_astro_b:12,.0f} eval/s  (timed on {k} x {n_t} = {k * n_t}: "
          f"{dt_astro_b:.2f} s; scaled to {n_loc * n_t:,}: {n_loc * n_t / rate_astro_b:.0f} s)")
    print(f"    fast f32, exact SPA per minute  {rate_fast_b:12,.0f} eval/s  ({dt_fast_b * 1e3:.2f} ms "
          f"total, of which time part {dt_time_part * 1e3:.2f} ms)   ratio {ratio_b:8,.0f} x")
    print(f"    fast f32, SPA on 30-min grid    {rate_fast_bg:12,.0f} eval/s  ({dt_fast_bg * 1e3:.2f} ms "
          f"total)   ratio {ratio_bg:8,.0f} x")
    for name, r in (("exact", ratio_b), ("grid", ratio_bg)):
        print(f"    goal >= 10,000 x ({name}): {'met' if r >= 1e4 else 'MISSED'}")

    # ---- (c) accuracy ---------------------------------------------------------
    print("\n(c) max error vs astropy, sun above the horizon "
          "(elevation; azimuth x cos(elevation)) [deg]")
    terms_a = sun_time_terms(t[:m])
    terms_a0 = sun_time_terms(t[:m], dut1_s=0.0)
    worst = 0.0
    for name, ta, la, lo, er, ar in [
        ("(a) f32", terms_a, lat32[:m], lon32[:m], el_ref_a, az_ref_a),
        ("(a) f64", terms_a, lat[:m], lon[:m], el_ref_a, az_ref_a),
        ("(b) f32", terms_b, glat32[:k], glon32[:k], el_ref_b, az_ref_b),
        ("(b) f64", terms_b, glat[:k], glon[:k], el_ref_b, az_ref_b),
    ]:
        e_el, e_az, n_day = _errors(*sun_elevation_azimuth(ta, la, lo), er, ar)
        worst = max(worst, e_el, e_az)
        print(f"    {name}  elevation {e_el:.6f}  azimuth {e_az:.6f}  ({n_day} daytime points)")
    e_el0, e_az0, _ = _errors(*sun_elevation_azimuth(terms_a0, lat[:m], lon[:m]), el_ref_a, az_ref_a)
    print(f"    (a) f64 with UT1-UTC = 0: elevation {e_el0:.6f}  azimuth {e_az0:.6f}")
    print(f"    worst {worst:.6f} deg   goal <= 0.002 deg: {'met' if worst <= 0.002 else 'MISSED'}")

    # ---- (d) value + gradient -------------------------------------------------
    print("\n(d) value + gradient w.r.t. (lat, lon), grid (b), forward mode")
    rates = {}
    for name, la, lo in [("f32", glat32, glon32), ("f64", glat, glon)]:
        jax.block_until_ready(_value_and_grad_jit(terms_b, la, lo))

        def vg(la=la, lo=lo):
            jax.block_until_ready(_value_and_grad_jit(sun_time_terms(times), la, lo))

        dt = _best(vg, args.repeat)
        rates[name] = n_loc * n_t / dt
        print(f"    fast {name}  {rates[name]:12,.0f} (value+grad)/s  ({dt * 1e3:.2f} ms)  "
              f"{rates[name] / rate_astro_b:10,.0f} x astropy values, "
              f"{3 * rates[name] / rate_astro_b:10,.0f} x astropy finite differences")

    # The solver's shape: residual over 64 times, Jacobian [64, 2] per starting point.
    terms64 = sun_time_terms(times[::11][:64])   # once per sequence, outside the solver loop
    starts = jnp.asarray(np.concatenate([glat, glon], axis=1))

    def residual(p):
        return sun_elevation_azimuth(terms64, p[0], p[1])[0]

    jac = jax.jit(jax.vmap(lambda p: (residual(p), jax.jacfwd(residual)(p))))
    jax.block_until_ready(jac(starts))
    dt = _best(lambda: jax.block_until_ready(jac(starts)), args.repeat)
    rate_solver = n_loc * 64 / dt
    print(f"    solver shape vmap(jacfwd), {n_loc} starts x 64 times, f64: {rate_solver:12,.0f} "
          f"(value+grad)/s  {rate_solver / rate_astro_b:10,.0f} x astropy values")
    worst_ratio = min(min(rates.values()), rate_solver) / rate_astro_b
    print(f"    slowest gradient path {worst_ratio:,.0f} x astropy values   goal >= 2,000 x: "
          f"{'met' if worst_ratio >= 2000 else 'MISSED'}")


if __name__ == "__main__":
    main()
