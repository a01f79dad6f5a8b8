"""Benchmark: the splice synthesizer, streaming from a library on disk, and planning 2.8M sequences.

Prints

* sequences/s of one stream (one worker) reading from an HDF5 library on
  disk (plan + frame reads + rotation), against a naive baseline run in the
  same process (one trajectory call per sequence, brute-force nearest
  search, h5py fancy-index reads, ``scipy.ndimage.rotate`` per channel);
* the time to plan 2.8 million sequences (locations, days, 64-sample
  trajectories, 5-nearest frame indices; no frame reads) with ``--workers``
  processes, against the naive per-sequence planner's rate. Goal: < 10 min
  on 2 cores.

The machine's cores are shared, so wall-clock figures move with the load;
CPU seconds are printed beside them.

    .venv/bin/python bench/synth.py [--library FILE] [--sequences 200] [--plans 2800000] [--workers 2]
    .venv/bin/python bench/synth.py --smoke      # seconds
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from formats.library import Library, LibraryChunk, write_library  # noqa: E402
from scenes.worlds import WORLD_FIELDS, World  # noqa: E402
from synth import FramePool, SequenceStream, SynthConfig, plan_block  # noqa: E402
from synth.aop3 import image_circle  # noqa: E402

PAPER_SEQUENCES = 2_800_000


def synthetic_library(path: Path, n: int, size: int) -> Path:
    """A library of n valid aop3 frames (unit doubled-angle vectors inside the circle), elevations 1–85°."""
    rng = np.random.default_rng(0)
    inside = image_circle(size, size)
    th = rng.uniform(-np.pi, np.pi, (n, size, size))
    frames = np.stack([np.cos(th), np.sin(th), rng.uniform(0, 0.5, (n, size, size))], axis=1) * inside
    sites = ["kona", "champaign", "lake_ohrid", "tampa_bay", "florida_keys", "rio_ceballos"]
    meta = {"site_index": rng.integers(0, 6, n), "utc_s": np.zeros(n), "lat": np.zeros(n), "lon": np.zeros(n),
            "sun_elevation_deg": rng.uniform(1.0, 85.0, n), "sun_azimuth_deg": rng.uniform(0, 360, n),
            "heading_deg": rng.uniform(0, 360, n), "world_id": np.zeros(n, int), "clip_id": np.arange(n)}
    return write_library(path, LibraryChunk(frames=frames, meta=meta, sites=sites,
                                            worlds=World().to_vector()[None], world_fields=list(WORLD_FIELDS)))


def naive_sequence(lib: Library, rng: np.random.Generator, cfg: SynthConfig):
    """The straightforward implementation: one location/day at a time."""
    import h5py
    from scipy.ndimage import rotate

    from physics.sampling import sample_days, sample_globe
    from physics.trajectory import sun_trajectory

    lat, lon = sample_globe(1, rng)
    day = sample_days(cfg.year, rng)[rng.integers(0, 92)]
    tr = sun_trajectory(lat[0], lon[0], day, cfg.n_samples)
    el = lib.meta["sun_elevation_deg"]
    picks = [int(np.argsort(np.abs(el - t))[rng.integers(0, 5)]) for t in np.asarray(tr.elevation_deg)]
    with h5py.File(lib.path, "r") as f:
        uniq = sorted(set(picks))
        frames = f["frames"][uniq].astype(np.float32)
    out = [np.stack([rotate(fr[c], rng.uniform(0, 360), reshape=False, order=1) for c in range(3)])
           for fr in frames]
    return np.stack(out)


def bench_stream(path: Path, n_seq: int, n_naive: int) -> None:
    cfg = SynthConfig(max_gap_deg=5.0)
    stream = SequenceStream([path], cfg, seed=0)
    it = stream.iter_stream()
    next(it)                                                  # compile the trajectory kernels
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n_seq):
        next(it)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    lib = Library(path)
    rng = np.random.default_rng(1)
    naive_sequence(lib, rng, cfg)
    t1, c1 = time.perf_counter(), time.process_time()
    for _ in range(n_naive):
        naive_sequence(lib, rng, cfg)
    nwall, ncpu = time.perf_counter() - t1, time.process_time() - c1
    rate, nrate = n_seq / wall, n_naive / nwall
    print(f"stream, 1 worker     {rate:8.1f} sequences/s  ({1e3 * cpu / n_seq:.1f} CPU ms/sequence, "
          f"{lib.n_frames} frames {lib.height}x{lib.width} on disk)")
    print(f"naive baseline       {nrate:8.2f} sequences/s  ({1e3 * ncpu / n_naive:.1f} CPU ms/sequence)")
    print(f"ratio                {rate / nrate:8.1f}x  (wall), {(ncpu / n_naive) / (cpu / n_seq):.1f}x (CPU)")


def _plan_worker(args):
    path, n_loc, seed = args
    pool = FramePool([Library(path)])
    cfg = SynthConfig(max_gap_deg=5.0)
    rng = np.random.default_rng(seed)
    plan_block(pool, cfg, rng, 8)
    n, c0, t0 = 0, time.process_time(), time.perf_counter()
    for a in range(0, n_loc, 1000):
        n += len(plan_block(pool, cfg, rng, min(1000, n_loc - a)))
    return n, time.process_time() - c0, time.perf_counter() - t0


def bench_plans(path: Path, n_plans: int, workers: int, n_naive: int) -> None:
    n_loc = int(np.ceil(n_plans / 92))                        # 92 four-day bins per location
    share = [n_loc // workers + (i < n_loc % workers) for i in range(workers)]
    t0 = time.perf_counter()
    jobs = [(str(path), s, i) for i, s in enumerate(share)]
    if workers == 1:
        res = [_plan_worker(jobs[0])]
    else:
        with mp.get_context("spawn").Pool(workers) as p:
            res = p.map(_plan_worker, jobs)
    wall = time.perf_counter() - t0
    n, cpu = sum(r[0] for r in res), sum(r[1] for r in res)
    busy = max(r[2] for r in res)               # after process start-up and kernel compilation
    # naive planner: one sequence at a time (trajectory call + brute-force nearest)
    from physics.sampling import sample_days, sample_globe
    from physics.trajectory import sun_trajectory

    lib = Library(path)
    el = lib.meta["sun_elevation_deg"].astype(np.float64)
    rng = np.random.default_rng(2)
    sun_trajectory(0.0, 0.0, "2025-03-01", 64)
    t1 = time.perf_counter()
    for _ in range(n_naive):
        lat, lon = sample_globe(1, rng)
        day = sample_days(2025, rng)[rng.integers(0, 92)]
        tr = np.asarray(sun_trajectory(lat[0], lon[0], day, 64).elevation_deg)
        _ = [np.argsort(np.abs(el - t))[rng.integers(0, 5)] for t in tr]
    nrate = n_naive / (time.perf_counter() - t1)
    print(f"plan {n:,} sequences  {wall:8.1f} s wall on {workers} processes, {busy:.1f} s of it planning "
          f"({cpu:.1f} CPU s; {n / busy:,.0f} sequences/s); 2.8M: {PAPER_SEQUENCES / (n / busy) / 60:.1f} min "
          f"+ start-up at this load")
    print(f"plan CPU cost        {1e6 * cpu / n:8.1f} CPU µs/sequence -> 2.8M on 2 free cores: "
          f"{PAPER_SEQUENCES * cpu / n / 2 / 60:.1f} min")
    print(f"naive planner        {nrate:8.1f} sequences/s (1 process) -> 2.8M in {PAPER_SEQUENCES / nrate / 3600:.1f} h")
    print(f"ratio                {(n / busy) / nrate:8.0f}x")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", help="library file (default: a synthetic one in a temp folder)")
    ap.add_argument("--frames", type=int, default=20000, help="frames of the synthetic library")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--sequences", type=int, default=200)
    ap.add_argument("--naive", type=int, default=10)
    ap.add_argument("--plans", type=int, default=PAPER_SEQUENCES)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--smoke", action="store_true", help="tiny sizes: runs in seconds")
    a = ap.parse_args(argv)
    if a.smoke:
        a.frames, a.size, a.sequences, a.naive, a.plans, a.workers = 2000, 32, 20, 3, 10000, 1
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(a.library) if a.library else synthetic_library(Path(tmp) / "bench.h5", a.frames, a.size)
        bench_stream(path, a.sequences, a.naive)
        bench_plans(path, a.plans, a.workers, a.naive * 10)


if __name__ == "__main__":
    main()
