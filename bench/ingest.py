"""Benchmark: raw 2448x2048 16-bit polarization mosaics → 64x64 sequence frames.

Prints frames/s of the whole `camera.ingest` path (read PNG/TIFF from
disk, demosaic, saturation mask, image circle, Stokes-averaging downsample,
write OpenEXR + sequence.json), for TIFF and PNG input, with the circle from
a calibration file and estimated per frame, and as a ratio to a baseline run
in the same process: only reading the same files from disk. Goal:
≥ 20 frames/s on 2 cores.

The development machine's 2 cores are shared, so wall-clock figures move with
the load; CPU time per frame (summed over threads) does not, and
2000 ms / (CPU ms per frame) is what two free cores sustain when the frames
run on both (they do: numpy, the TIFF reader and the EXR writer release the
GIL; Pillow's PNG decoder holds it, so PNG wall time is bounded by one core).

    .venv/bin/python bench/ingest.py [--frames 24] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from camera import FisheyeCalibration, IngestOptions, ingest, read_image, write_calibration  # noqa: E402

H, W = 2048, 2448  # Sony IMX250MZR full resolution
CX, CY, R = 1224.5, 1023.5, 826.0  # FE185C057HA-1 circle on it (approximate)


def synthetic_mosaic(seed: int) -> np.ndarray:
    """A 16-bit mosaic with a bright disc (some pixels saturated), dark border and noise."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    r = np.hypot(xx - CX, yy - CY)
    level = np.where(r <= R, 30000.0 * (1.0 - 0.5 * (r / R) ** 2), 800.0)
    phase = np.where((yy % 2) == (xx % 2), 1.0, -1.0)  # analyzer-dependent modulation
    level *= 1.0 + 0.2 * phase
    level[(r < 40)] = 70000.0  # the sun: saturated
    return np.clip(level + rng.normal(0.0, 200.0, level.shape), 0, 65535).astype(np.uint16)


def write_frames(folder: Path, n: int, fmt: str) -> None:
    import tifffile
    from PIL import Image

    folder.mkdir(parents=True)
    base = [synthetic_mosaic(s) for s in range(4)]
    lines = ["file,utc"]
    for i in range(n):
        name = f"frame{i:03d}.{fmt}"
        if fmt == "tiff":
            tifffile.imwrite(folder / name, base[i % 4])
        else:
            Image.fromarray(base[i % 4]).save(folder / name, compress_level=1)
        lines.append(f"{name},2025-12-20T{8 + i // 6:02d}:{(i % 6) * 10:02d}:00Z")
    (folder / "times.csv").write_text("\n".join(lines) + "\n")


def time_read(folder: Path) -> tuple[float, float]:
    """Reading only: (wall frames/s, CPU ms per frame)."""
    files = sorted(p for p in folder.iterdir() if p.suffix in (".png", ".tiff"))
    t, c = time.perf_counter(), time.process_time()
    for p in files:
        read_image(p)
    return len(files) / (time.perf_counter() - t), (time.process_time() - c) / len(files) * 1e3


def time_ingest(folder: Path, out: Path, workers: int, calibration, demosaic="superpixel") -> tuple[float, float]:
    """Whole ingest: (wall frames/s, CPU ms per frame summed over threads)."""
    n = sum(1 for p in folder.iterdir() if p.suffix in (".png", ".tiff"))
    shutil.rmtree(out, ignore_errors=True)
    t, c = time.perf_counter(), time.process_time()
    ingest(folder, out, timestamps_csv=folder / "times.csv", calibration=calibration,
           options=IngestOptions(size=64, workers=workers, demosaic=demosaic))
    return n / (time.perf_counter() - t), (time.process_time() - c) / n * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--smoke", action="store_true", help="one TIFF frame: checks that the script runs (seconds)")
    args = ap.parse_args()
    if args.smoke:
        args.frames = 1
    tmp = Path(tempfile.mkdtemp(prefix="bench_ingest_"))
    try:
        cal = tmp / "cal.toml"
        write_calibration(cal, FisheyeCalibration(cx=CX, cy=CY, radius_px=R, width=W, height=H))
        # Warm-up: imports, JAX compilation of the Stokes formula, page cache.
        write_frames(tmp / "warm", 2, "tiff")
        time_ingest(tmp / "warm", tmp / "warm_out", args.workers, cal)
        load = os.getloadavg()[0]
        print(f"ingest benchmark: {args.frames} frames of {W}x{H} 16-bit mosaics -> 64x64, "
              f"workers={args.workers}, cpus={os.cpu_count()}, load average {load:.1f}")
        print("wall = frames/s measured; cpu = CPU ms per frame (all threads); "
              "2-core capacity = 2000 / cpu ms (what two free cores sustain)")
        rows = []

        def show(label, wall, cpu, base_cpu=None, gil_ms=None):
            ratio = f", {cpu / base_cpu:5.1f}x the read-only CPU" if base_cpu else ""
            cap = 2000.0 / cpu
            if gil_ms:  # a step that holds the GIL runs on one core at a time
                cap = min(cap, 1000.0 / gil_ms)
            print(f"{label:38s} wall {wall:6.1f} frames/s  cpu {cpu:6.1f} ms/frame  "
                  f"2-core capacity {cap:6.1f} frames/s{ratio}")
            rows.append((label, cap))

        for fmt in ("tiff",) if args.smoke else ("tiff", "png"):
            src = tmp / fmt
            write_frames(src, args.frames, fmt)
            rw, rc = time_read(src)
            show(f"{fmt} read only (baseline)", rw, rc)
            gil = rc if fmt == "png" else None  # Pillow's PNG decoder holds the GIL
            show(f"{fmt} ingest, calibration file", *time_ingest(src, tmp / f"{fmt}_out", args.workers, cal),
                 rc, gil)
            show(f"{fmt} ingest, circle estimated", *time_ingest(src, tmp / f"{fmt}_out", args.workers, None),
                 rc, gil)
        if not args.smoke:
            show("tiff ingest, bilinear demosaic", *time_ingest(tmp / "tiff", tmp / "bil_out", args.workers, cal,
                                                                demosaic="bilinear"))
        goal = 20.0
        for label, cap in rows:
            if "ingest" in label:
                print(f"goal >= {goal:.0f} frames/s on 2 cores, {label}: {'met' if cap >= goal else 'NOT met'}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
