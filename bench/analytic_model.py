"""Benchmark: the analytic single-scattering model, frames/s.

For 64x64 and 256x256 cameras and a batch of 64 frames (random elevations
and headings), prints frames/s of

- ``jit``: ``jax.jit`` of the whole model with elevation/heading traced (the
  way inversion/frame_fit calls it), warm;
- ``jit grad``: ``jax.jit(jax.vmap(jax.value_and_grad))`` of a per-frame AoP
  loss w.r.t. (elevation, heading), warm — one step of the frame fit;
- ``numpy call``: the public function called with NumPy arrays (input checks
  on the host, then its internally jitted kernel), warm;
- ``eager``: the same call with ``jax.disable_jit()`` (op-by-op, no XLA
  fusion) — the un-jitted baseline,

and the ratios of jit and numpy call to eager, all in the same process.

    .venv/bin/python bench/analytic_model.py [--batch 64] [--repeat 5] [--x64]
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
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402


def _best_time(fn, repeat: int) -> float:
    """Best wall time of ``repeat`` calls (after the caller's warm-up) [s]."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--x64", action="store_true", help="float64 (default float32, JAX's default)")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes: checks that the script runs (seconds)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.batch, args.repeat, args.sizes = 2, 1, [16]
    if args.x64:
        jax.config.update("jax_enable_x64", True)

    from physics.fisheye import FisheyeCamera
    from physics.single_scattering import single_scattering_stokes
    from physics.stokes import aop_deg

    rng = np.random.default_rng(0)
    dtype = np.float64 if args.x64 else np.float32
    elev = rng.uniform(5.0, 85.0, args.batch).astype(dtype)
    heading = rng.uniform(-180.0, 180.0, args.batch).astype(dtype)
    water = dict(particle_fraction=0.3, sigma_t_per_m=0.5, depth_m=1.0)
    print(f"analytic single-scattering model, batch {args.batch}, "
          f"{'float64' if args.x64 else 'float32'}, {jax.devices()[0].platform}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} (shared CPUs make "
          f"wall-clock figures noisy)")
    print(f"{'size':>8} {'jit f/s':>10} {'jit grad f/s':>13} {'numpy f/s':>10} {'eager f/s':>10} "
          f"{'jit/eager':>10} {'numpy/eager':>12}")
    for size in args.sizes:
        cam = FisheyeCamera.square(size)
        model = jax.jit(lambda e, h, cam=cam: single_scattering_stokes(e, h, cam, **water))
        target = aop_deg(model(elev, heading))

        def loss(e, h, t, cam=cam):
            S = single_scattering_stokes(e, h, cam, **water)
            d = jnp.sin(jnp.radians(aop_deg(S) - t))           # AoP residual, 180°-periodic
            return jnp.sum(d * d)

        step = jax.jit(jax.vmap(jax.value_and_grad(loss, argnums=(0, 1))))
        e_j, h_j = jnp.asarray(elev + 0.5), jnp.asarray(heading - 1.0)
        jax.block_until_ready(model(e_j, h_j))                    # warm (compile)
        jax.block_until_ready(step(e_j, h_j, target))
        jax.block_until_ready(single_scattering_stokes(elev, heading, cam, **water))
        t_jit = _best_time(lambda: model(e_j, h_j), args.repeat)
        t_grad = _best_time(lambda: step(e_j, h_j, target), args.repeat)
        t_np = _best_time(lambda: single_scattering_stokes(elev, heading, cam, **water), args.repeat)
        with jax.disable_jit():
            jax.block_until_ready(single_scattering_stokes(elev[:2], heading[:2], cam, **water))
            t_eager = _best_time(lambda: single_scattering_stokes(elev, heading, cam, **water),
                                 max(1, min(args.repeat, 2)))
        n = args.batch
        print(f"{size:>4}x{size:<3} {n / t_jit:10.1f} {n / t_grad:13.1f} {n / t_np:10.1f} "
              f"{n / t_eager:10.1f} {t_eager / t_jit:10.1f}x {t_eager / t_np:11.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
