"""Benchmark of the Polar Transformer on this CPU: training and inference sequences/s.

Prints, for batches of ``--batch`` 64-frame sequences of 64×64 aop3 frames
(what the libraries store):

- training (forward + backward + AdamW step) of the default model, which
  area-averages frames to 32×32, and of the same model at full 64×64;
- inference (no gradients) of the default model;
- the baseline, measured in the same process: forward + backward of the
  per-frame CNN alone on the same frames (what no model of this design can
  beat), and every other figure as a ratio to it;
- torch threads: training at 1 and at 2 intra-op threads (on a small,
  shared box more threads can be slower);
- data: sequences/s of the sequence source (``--library FILE``: the
  splice synthesizer; otherwise the analytic stand-in), which a training
  run without worker processes adds to every step;
- the wall time and command of the shipped default checkpoint, from its JSON.

Medians of ``--repeat`` timed steps after one warm-up step; wall-clock.

Usage: ``python bench/train.py [--batch 16] [--repeat 5] [--library FILE] [--smoke]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402


def _median_time(fn, repeat):
    fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def _batch(cfg, B, size, seed=0):
    g = torch.Generator().manual_seed(seed)
    T = cfg.seq_len
    return (torch.randn(B, T, 3, size, size, generator=g), torch.rand(B, T, generator=g),
            torch.rand(B, generator=g), torch.ones(B, T, dtype=torch.bool),
            90 * torch.rand(B, T, generator=g), torch.nn.functional.normalize(torch.randn(B, 3, generator=g), dim=-1))


def bench_model(cfg, B, size, repeat, threads):
    from learned.model import PolarTransformer, polar_loss

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = PolarTransformer(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    frames, t, d, m, elev, vec = _batch(cfg, B, size)

    def step():
        out = model(frames, t, d, m)
        loss = polar_loss(out, elev, vec, m)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    def infer():
        with torch.no_grad():
            model.eval()(frames, t, d, m)
        model.train()

    def cnn():
        x = frames.reshape(-1, *frames.shape[2:])
        if size != cfg.image_size:
            x = torch.nn.functional.adaptive_avg_pool2d(x, cfg.image_size)
        model.cnn(x).sum().backward()

    return {"train": B / _median_time(step, repeat), "infer": B / _median_time(infer, repeat),
            "cnn": B / _median_time(cnn, repeat), "params": model.num_parameters()}


def bench_data(library, n, seq_len):
    if library:
        from synth import SequenceStream, SynthConfig

        stream = SequenceStream([library], SynthConfig(n_samples=seq_len), seed=0)
        name = f"synth ({library})"
    else:
        from learned.analytic_stream import AnalyticSequenceStream, AnalyticStreamConfig

        stream = AnalyticSequenceStream(AnalyticStreamConfig(n_frames=seq_len), seed=0)
        name = "analytic stand-in"
    it = stream.iter_stream()
    next(it)  # planning / compilation
    t = time.perf_counter()
    for _ in range(n):
        next(it)
    return name, n / (time.perf_counter() - t)


def main(argv=None):
    from learned.model import PolarTransformerConfig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--library", default=None)
    ap.add_argument("--smoke", action="store_true", help="tiny model, batch 2: runs in seconds")
    a = ap.parse_args(argv)
    if a.smoke:
        cfg = PolarTransformerConfig(seq_len=16, image_size=16, cnn_channels=(8, 16), feature_dim=16, d_model=32,
                                     n_layers=1, n_heads=2, curve_hidden=32, point_dim=16, point_layers=1,
                                     point_heads=2)
        B, repeat, size, n_data = 2, 2, 32, 2
    else:
        cfg, B, repeat, size, n_data = PolarTransformerConfig(), a.batch, a.repeat, 64, 20
    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs, batch {B} × {cfg.seq_len} frames of {size}×{size}")
    base = bench_model(cfg, B, size, repeat, threads=1)
    full = bench_model(PolarTransformerConfig(**{**cfg.to_dict(), "image_size": size}), B, size, repeat, threads=1)
    two = bench_model(cfg, B, size, repeat, threads=2)
    torch.set_num_threads(1)
    print(f"baseline  CNN alone fwd+bwd at {cfg.image_size}px: {base['cnn']:8.1f} seq/s")
    print(f"train     default model ({base['params'] / 1e6:.2f} M params, input area-averaged to "
          f"{cfg.image_size}px): {base['train']:7.1f} seq/s  (× {base['train'] / base['cnn']:.2f} of baseline)")
    print(f"train     same model at {size}px: {full['train']:7.1f} seq/s  "
          f"(× {full['train'] / base['cnn']:.2f}; {cfg.image_size}px is × {base['train'] / full['train']:.2f} faster)")
    print(f"infer     default model: {base['infer']:7.1f} seq/s  (× {base['infer'] / base['cnn']:.2f} of baseline)")
    print(f"threads   train with 2 threads / 1 thread: × {two['train'] / base['train']:.2f}")
    name, rate = bench_data(a.library, n_data, cfg.seq_len)
    print(f"data      {name}: {rate:7.1f} seq/s  (train step / data: × {base['train'] / rate:.2f})")
    meta = Path(__file__).resolve().parents[1] / "learned" / "checkpoints" / "default.json"
    if meta.is_file():
        prov = json.loads(meta.read_text()).get("provenance", {})
        print(f"default checkpoint: trained in {prov.get('wall_s', float('nan')):.0f} s by: {prov.get('command')}")
    else:
        print("default checkpoint: none shipped yet")


if __name__ == "__main__":
    main()
