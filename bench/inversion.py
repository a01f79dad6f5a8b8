"""Benchmark of the inversion: per-frame fits, the shared geolocation solver, and ``polargeo locate``.

Prints, for the default JAX configuration (float32; ``--x64`` for float64):

- frame fit: ms/frame for a batch of 64 frames at 64x64 (goal ≤ 20 ms/frame
  on 2 cores), and the ratio to one evaluation of the analytic model for the
  same batch (the baseline, measured in the same process);
- solver: ms/sequence for 64-sample daylight curves at random places (goal
  ≤ 10 ms/sequence on 2 cores), and the ratio to one evaluation of the
  objective on the 2° global grid with all 64 samples in float64 (the naive
  global search, the baseline);
- sequence fit: ms/frame of the default robust fit
  (:func:`inversion.sequence_fit.fit_sequence`) on a 64-frame 64x64
  sequence, and its ratio to the single-scattering frame fit of the same
  frames (the baseline, same process; goal: ratio ≤ 2), and the CPU time of
  each of its stages (the starting frame fit, the warm frame passes, the
  nuisance steps, the last pass) in units of the baseline's;
- locate: wall time of ``polargeo locate SEQUENCE --json`` as a fresh
  process, cold (an empty JAX compilation cache) and warm (the median of
  three later calls with the cache the first one filled; goal ≤ 5 s on 2
  cores), with the process's CPU time beside it (on a loaded machine the
  wall time says little), and the number of XLA programs a warm call still
  builds or reads back from the cache (JAX's compile log).

The sequence is synthetic, written in the sequence-folder format from the
robust forward model itself (:class:`inversion.sequence_fit.RobustModel`:
sun with particles plus scattered and direct Rayleigh skylight, nuisances away from
the priors' centres) along a real day's solar track at 24.66° N 81.45° W on
2025-12-20, with Poisson analyzer noise (2000 e⁻ at the brightest pixel,
seed 0); ``--sequence FOLDER`` times a sequence of your own instead (e.g.
``demo_out/sequence``, a Mitsuba render). It is written once under
``--work`` and reused.

Wall-clock medians over ``--repeat`` runs after a warm-up (compile) run;
CPU time is printed beside it (on a loaded machine wall > CPU / cores).

Usage: ``python bench/inversion.py [--x64] [--repeat 5] [--sequences 32] [--sequence FOLDER]
[--work DIR] [--smoke]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import numpy as np  # noqa: E402


def _timed(fn, repeat):
    fn()  # warm-up: compile
    wall, cpu = [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.median(cpu))


def _daylight(lat, lon, day, n=64):
    from physics.ephemeris import sun_position

    noon = np.datetime64(day, "ns") + np.timedelta64(int((12.0 - lon / 15.0) * 3600), "s")
    ts = noon + (np.arange(-720, 720) * 60_000_000_000).astype("timedelta64[ns]")
    with jax.enable_x64(True):
        e = np.asarray(sun_position(ts, lat, lon)[0])
    up = np.nonzero(e > 5.0)[0]
    t = ts[up[0]] + ((ts[up[-1]] - ts[up[0]]).astype("int64") * np.linspace(0, 1, n)).astype(
        "int64").astype("timedelta64[ns]")
    with jax.enable_x64(True):
        return t, np.asarray(sun_position(t, lat, lon)[0], dtype=float)


def bench_frame_fit(repeat, frames=64, size=64):
    import jax.numpy as jnp

    from physics import add_shot_noise
    from inversion.frame_fit import fit_frames
    from physics.fisheye import FisheyeCamera
    from physics.single_scattering import single_scattering_stokes

    rng = np.random.default_rng(0)
    cam = FisheyeCamera.square(size)
    e = rng.uniform(10.0, 80.0, frames)
    h = rng.uniform(0.0, 360.0, frames)
    S = add_shot_noise(np.asarray(single_scattering_stokes(e, h, cam)), 2000.0, rng)
    model = jax.jit(lambda a, b: single_scattering_stokes(a, b, cam))
    ea, ha = jnp.asarray(e), jnp.asarray(h)
    base_wall, _ = _timed(lambda: model(ea, ha).block_until_ready(), repeat)
    fit_wall, fit_cpu = _timed(lambda: fit_frames(S, cam), repeat)
    fit = fit_frames(S, cam)
    err = fit.elevation_deg - e
    print(f"frame fit   {size}x{size}, batch {frames}: {fit_wall / frames * 1e3:7.2f} ms/frame wall "
          f"({fit_cpu / frames * 1e3:.2f} ms CPU)   goal <= 20")
    print(f"  baseline: one model evaluation {base_wall / frames * 1e3:.3f} ms/frame -> fit = "
          f"{fit_wall / base_wall:.0f}x a model evaluation")
    print(f"  accuracy at 2000 e- shot noise: elevation bias {err.mean():+.3f} deg, "
          f"RMS {np.sqrt(np.mean(err**2)):.3f} deg")


def bench_solver(repeat, n_seq):
    import jax.numpy as jnp

    from inversion import geolocate
    from inversion.solver_input import DEFAULT_GRID_STEP_DEG, _grid
    from inversion.solver_steps import _grid_costs
    from physics.ephemeris import sun_time_terms

    rng = np.random.default_rng(1)
    cases = []
    for _ in range(n_seq):
        lat = float(np.degrees(np.arcsin(rng.uniform(-0.85, 0.85))))
        lon = float(rng.uniform(-180, 180))
        day = str(np.datetime64("2025-01-01") + np.timedelta64(int(rng.integers(0, 365)), "D"))
        t, e = _daylight(lat, lon, day)
        cases.append((t, e + rng.normal(0, 1.0, e.size), lat, lon))
    with jax.enable_x64(True):
        glat, glon, _, _ = _grid(DEFAULT_GRID_STEP_DEG, None)
        terms = jax.tree.map(jnp.asarray, sun_time_terms(cases[0][0]))
        el = jnp.asarray(cases[0][1])
        grid = jax.jit(lambda: _grid_costs(terms, el, jnp.ones(64), jnp.ones(64, bool), jnp.asarray(glat),
                                          jnp.asarray(glon), 2.3849, "cauchy"))
        base_wall, _ = _timed(lambda: grid().block_until_ready(), repeat)
        geolocate(cases[0][0], cases[0][1], 1.0)     # compile
        walls, cpus, errs = [], [], []
        for t, e, lat, lon in cases:
            w, c = _timed(lambda: geolocate(t, e, 1.0), max(1, repeat // 2))
            walls.append(w)
            cpus.append(c)
        for t, e, lat, lon in cases:
            r = geolocate(t, e, 1.0)
            from physics.geodesy import geodesic_distance_km

            errs.append(float(geodesic_distance_km(lat, lon, r.lat_deg, r.lon_deg)))
    wall = float(np.median(walls))
    print(f"solver      64 samples, {n_seq} places: {wall * 1e3:7.2f} ms/sequence wall "
          f"({np.median(cpus) * 1e3:.2f} ms CPU)   goal <= 10")
    print(f"  baseline: one 2-deg global-grid objective, 64 samples, float64 {base_wall * 1e3:.2f} ms -> "
          f"solve = {wall / base_wall:.2f}x that grid")
    print(f"  accuracy at 1 deg i.i.d. noise: median error {np.median(errs):.0f} km")


#: The synthetic sequence's nuisances (particle fraction, particle p_max, sky ratio, sky DoLP, direct sky).
SYNTHETIC_NUISANCES = {"particle_fraction": 0.8, "particle_p_max": 0.4, "sky_ratio": 0.25, "sky_dolp_max": 0.7,
                       "direct_sky": 0.6, "sun_halo": 0.5, "diffuse_1": -0.0005, "diffuse_2": -0.001,
                       "diffuse_3": -0.002, "diffuse_4": -0.002}
SYNTHETIC_PLACE = (24.66, -81.45, "2025-12-20")


def synthetic_sequence(folder, frames=64, size=64, seed=0) -> Path:
    """Write (once) the module docstring's synthetic sequence into ``folder``; returns the folder."""
    import jax.numpy as jnp

    from formats import read_sequence, write_sequence
    from inversion.sequence_fit import NUISANCES, RobustModel, _sky_values, _unbounded
    from physics import add_shot_noise
    from physics.fisheye import FisheyeCamera

    folder = Path(folder)
    try:
        seq = read_sequence(folder)
        # Reused only if written from these nuisances (an older model's sequence is rewritten).
        if len(seq) == frames and seq.camera.width == size and (seq.truth or {}).get("nuisances") == SYNTHETIC_NUISANCES:
            return folder
    except (OSError, ValueError):
        pass
    lat, lon, day = SYNTHETIC_PLACE
    t, e = _daylight(lat, lon, day, n=frames)
    heading = np.linspace(30.0, 300.0, frames)        # the sun's heading relative to the camera [°]
    cam = FisheyeCamera.square(size)
    model = RobustModel()
    margs = (jnp.asarray(_unbounded([SYNTHETIC_NUISANCES[k] for k in NUISANCES])),
             jnp.asarray(_sky_values(model.n_water, jax.config.jax_enable_x64)))
    s = np.stack([np.asarray(model.stokes(float(a), float(b), cam, margs)) for a, b in zip(e, heading)])
    s = np.concatenate([s, np.zeros(s.shape[:-1] + (1,))], axis=-1)
    s = add_shot_noise(s, 2000.0, np.random.default_rng(seed)).astype(np.float32)
    write_sequence(folder, s, t, cam, truth={"lat": lat, "lon": lon, "nuisances": SYNTHETIC_NUISANCES})
    return folder


def bench_sequence_fit(repeat, folder):
    from formats import read_sequence
    from inversion.frame_fit import fit_frames
    from inversion.sequence_fit import fit_sequence

    seq = read_sequence(folder)
    S, M = seq.load(check=True)
    n = len(seq)
    base_wall, base_cpu = _timed(lambda: fit_frames(S, seq.camera, M), repeat)
    rob_wall, rob_cpu = _timed(lambda: fit_sequence(S, seq.camera, M), repeat)
    print(f"sequence fit {seq.camera.width}x{seq.camera.height}, {n} frames ({folder}):")
    print(f"  robust (default): {rob_wall / n * 1e3:7.2f} ms/frame wall ({rob_cpu / n * 1e3:.2f} ms CPU)")
    print(f"  baseline single-scattering frame fit: {base_wall / n * 1e3:7.2f} ms/frame wall "
          f"({base_cpu / n * 1e3:.2f} ms CPU) -> robust = {rob_wall / base_wall:.2f}x the frame fit   goal <= 2")
    stages = robust_stage_cpu(lambda: fit_sequence(S, seq.camera, M))
    print("  where the robust fit's CPU time goes (one warm call), in units of the baseline's CPU time: "
          + ", ".join(f"{k} {v / base_cpu:.2f}x" for k, v in stages.items()))


def robust_stage_cpu(call) -> dict[str, float]:
    """CPU seconds of one ``call()`` of the robust fit per stage, by wrapping its steps for that call."""
    import inversion.sequence_fit as sf

    spent: dict[str, float] = {}
    saved = sf.run_kernel, sf._fit_nuisances

    def timed(name, fn):
        def wrapper(*a, **k):
            c = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                spent[name] = spent.get(name, 0.0) + time.process_time() - c
        return wrapper

    def run_kernel(*a, **k):
        name = ("start: frame fit" if isinstance(k.get("model"), sf.SunModel)
                else "last frame pass" if k.get("refine") else "warm frame passes")
        return timed(name, saved[0])(*a, **k)

    sf.run_kernel, sf._fit_nuisances = run_kernel, timed("nuisance steps", saved[1])
    try:
        c = time.process_time()
        call()
        total = time.process_time() - c
    finally:
        sf.run_kernel, sf._fit_nuisances = saved
    return spent | {"other": total - sum(spent.values()), "total": total}


def _children_cpu() -> float:
    """CPU time [s] (user + system) of this process's finished child processes."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def bench_locate(folder, method="robust", warm_runs=3):
    """``polargeo locate FOLDER --json`` in fresh processes: cold (empty JAX cache), then ``warm_runs`` warm.

    A fresh process's wall time varies by seconds on a shared machine: the
    warm figure is the median of its runs, with their range beside it.
    """
    import json

    cmd = [sys.executable, "-c", "import sys; from polargeo.cli import main; main(sys.argv[1:])",
           "locate", str(folder), "--json", "--method", method]
    with tempfile.TemporaryDirectory(prefix="polargeo-jax-cache-") as cache:
        env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=cache, JAX_PLATFORMS="cpu")
        env.pop("POLARGEO_NO_JAX_CACHE", None)
        walls, cpus, est = [], [], None
        for _ in range(1 + max(int(warm_runs), 1)):
            t, c = time.perf_counter(), _children_cpu()
            p = subprocess.run(cmd, capture_output=True, text=True, env=env)
            walls.append(time.perf_counter() - t)
            cpus.append(_children_cpu() - c)
            if p.returncode != 0:
                raise SystemExit(f"polargeo locate failed ({p.returncode}): {p.stderr.strip()[-500:]}")
            est = json.loads(p.stdout)["properties"]
        # One more warm process with JAX's compile log on: how many XLA programs a warm call still
        # builds or reads back from the cache (each eager operation is one; each costs a cache read).
        p = subprocess.run(cmd, capture_output=True, text=True, env=dict(env, JAX_LOG_COMPILES="1"))
        programs = sum(line.lstrip().startswith("Compiling ") or " Compiling " in line
                       for line in p.stderr.splitlines())
    warm, warm_cpu = np.median(walls[1:]), np.median(cpus[1:])
    print(f"locate --method {method} ({folder}): cold {walls[0]:.1f} s, warm {warm:.1f} s wall "
          f"(median of {len(walls) - 1}, {min(walls[1:]):.1f}-{max(walls[1:]):.1f} s; CPU {cpus[0]:.1f} s, "
          f"{warm_cpu:.1f} s)   goal warm <= 5")
    print(f"  XLA programs a warm call builds or reads from the compilation cache: {programs}")
    print(f"  estimate lat {est['lat']:.4f} lon {est['lon']:.4f}, sigma NS/EW {est['sigma_ns_km']:.1f}/"
          f"{est['sigma_ew_km']:.1f} km, error {est['error_km']:.1f} km")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--x64", action="store_true", help="float64 frame fit (the solver always runs in float64)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sequences", type=int, default=32)
    ap.add_argument("--sequence", help="time this sequence folder instead of the synthetic one")
    ap.add_argument("--work", default=os.path.join(tempfile.gettempdir(), "polargeo-bench"),
                    help="folder for the synthetic sequence (written once, reused)")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes: checks that the script runs (seconds)")
    a = ap.parse_args(argv)
    if a.smoke:
        a.repeat, a.sequences = 1, 2
    jax.config.update("jax_enable_x64", bool(a.x64))
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"polargeo bench/inversion: jax {jax.__version__}, {os.cpu_count()} CPUs, load {load:.1f}, "
          f"frame fit in {'float64' if a.x64 else 'float32'}")
    bench_frame_fit(a.repeat, **({"frames": 4, "size": 16} if a.smoke else {}))
    bench_solver(a.repeat, a.sequences)
    if a.sequence:
        folder = Path(a.sequence)
    else:
        frames, size = (4, 16) if a.smoke else (64, 64)
        folder = synthetic_sequence(Path(a.work) / f"synthetic_{frames}x{size}", frames, size)
    if a.smoke:     # the robust fit's and a fresh process's compilation alone take minutes on 2 cores
        print(f"sequence fit and locate: skipped in --smoke (sequence written: {folder})")
        return
    bench_sequence_fit(a.repeat, folder)
    bench_locate(folder, "robust")


if __name__ == "__main__":
    main()
