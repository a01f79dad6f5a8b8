"""Training the Polar Transformer: streamed sequences, cosine schedule, atomic resumable checkpoints, DDP.

Reads top to bottom: :class:`TrainConfig` → :func:`lr_at` (a pure
function) → :func:`make_streams` (where sequences come from) →
:func:`train` (the loop). One command serves one CPU and many GPUs: under
``torchrun`` (``WORLD_SIZE`` > 1) every rank joins a process group (gloo
on CPU, nccl on CUDA), wraps the model in DistributedDataParallel and
reads its own stream; ``batch_size`` is per rank.

Resumption: ``OUT/last.*`` is rewritten atomically every ``ckpt_every``
steps (weights, optimizer, step). A restarted run with the same ``OUT``
continues from it; its data stream is re-seeded from (seed, step), so it
draws fresh sequences rather than replaying those already seen. A new
run with ``init`` starts from another checkpoint's weights (fine-tuning)
with a fresh optimizer and schedule.

Logs: ``OUT/log.csv`` (one row per ``log_every`` steps and per validation),
``OUT/summary.json`` at the end, ``OUT/final.*`` the trained weights.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from learned.checkpoint import CheckpointError, has_checkpoint, load_checkpoint, load_optimizer_state, read_meta, save_checkpoint
from learned.data import SequenceDataset, collate, to_sample
from learned.model import PolarTransformer, PolarTransformerConfig, polar_loss
from learned.train_log import log_row as _log_row, truncate_log as _truncate_log


@dataclasses.dataclass
class TrainConfig:
    """Optimisation, data and bookkeeping options (all stored in the checkpoint JSON)."""

    out: str = "train_out"
    steps: int = 1000
    batch_size: int = 16             # per rank
    lr: float = 1e-3
    min_lr: float = 1e-5
    warmup_steps: int = 50
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    lambda_elev: float = 1.0
    lambda_geo: float = 1.0
    heteroscedastic: bool = True
    trajectory_dropout: float = 0.5  # probability of removing one contiguous span (0: ablation off)
    seed: int = 0
    log_every: int = 10
    val_every: int = 200
    val_sequences: int = 64
    ckpt_every: int = 50
    num_workers: int = 0
    threads: int | None = None       # torch threads per rank (default: 1 on ≤ 4 cores, else cores / local ranks, ≤ 8)
    init: str | None = None          # fine-tune from this checkpoint
    data: dict[str, Any] = dataclasses.field(default_factory=lambda: {"source": "analytic"})


def lr_at(step: int, cfg: TrainConfig) -> float:
    """Linear warm-up then cosine decay from ``lr`` to ``min_lr`` at ``steps``."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    frac = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
    return cfg.min_lr + 0.5 * (cfg.lr - cfg.min_lr) * (1.0 + math.cos(math.pi * frac))


def make_streams(data: dict[str, Any], seq_len: int, seed: int, image_size: int | None = None):
    """(train stream, validation stream) described by ``data``.

    ``{"source": "analytic", "noise"?: float}`` — the analytic stand-in;
    validation draws from a different seed and a water held out of
    training (turbid).
    ``{"source": "synth", "libraries": [...], "exclude_sites": [...],
    "val_sites": [...]}`` — the splice synthesizer over site libraries;
    excluded sites never contribute a frame, validation sites only to
    validation.
    ``{"source": "factory", "factory": "module:function"}`` — any other
    source: ``function(seq_len=, seed=, image_size=)`` returns the two
    streams (objects with ``iter_stream``).
    """
    src = data.get("source", "analytic")
    if src == "analytic":
        from learned.analytic_stream import AnalyticSequenceStream, AnalyticStreamConfig

        noise = float(data.get("noise", 0.02))
        train_waters = tuple(data.get("train_waters", ("clear", "coastal")))
        val_waters = tuple(data.get("val_waters", ("turbid",)))
        size = int(data.get("image_size", image_size or 64))  # rendered directly at the model's input size
        mk = lambda waters, s: AnalyticSequenceStream(  # noqa: E731
            AnalyticStreamConfig(n_frames=seq_len, image_size=size, waters=waters, noise=noise), seed=s)
        return mk(train_waters, seed), mk(val_waters, seed + 1_000_003)
    if src == "synth":
        from learned._synth_source import synth_streams

        return synth_streams(data, seq_len, seed, image_size)
    if src == "factory":
        import importlib

        module, _, name = str(data.get("factory", "")).partition(":")
        try:
            fn = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError, ValueError) as exc:
            raise ValueError(f"data factory {data.get('factory')!r}: cannot import it ({exc})") from None
        return fn(seq_len=seq_len, seed=seed, image_size=image_size)
    raise ValueError(f"data source {src!r}: choose analytic, synth or factory")


def _setup_distributed(dist_init: tuple[str, int, int] | None):
    """(rank, world, device); joins a process group under torchrun or when ``dist_init`` is given."""
    import torch.distributed as dist

    if dist_init is not None:
        method, rank, world = dist_init
    elif int(os.environ.get("WORLD_SIZE", "1")) > 1:
        method, rank, world = "env://", int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    else:
        return 0, 1, torch.device("cuda" if torch.cuda.is_available() else "cpu")
    cuda = torch.cuda.is_available()
    if not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo", init_method=method, rank=rank, world_size=world)
    if cuda:
        local = int(os.environ.get("LOCAL_RANK", rank)) % torch.cuda.device_count()
        torch.cuda.set_device(local)
        return rank, world, torch.device("cuda", local)
    return rank, world, torch.device("cpu")


def _threads(cfg: TrainConfig, world: int) -> int:
    if cfg.threads:
        return int(cfg.threads)
    # On a small shared CPU box intra-op threads mostly fight other processes
    # (measured: one thread ran a small model ~10x faster than two under load).
    cpus = os.cpu_count() or 1
    if cpus <= 4:
        return 1
    local = int(os.environ.get("LOCAL_WORLD_SIZE", world))
    return max(1, min(8, cpus // max(1, local)))


def _to(batch: dict, device) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def validation_set(stream, seq_len: int, n: int) -> list[dict]:
    """The first ``n`` validation sequences (rank 0's stream, no dropout): the same set at every validation."""
    it = stream.iter_stream(rank=0, world_size=1, worker=0, num_workers=1)
    return [to_sample(next(it), seq_len) for _ in range(n)]


@torch.no_grad()
def evaluate(model: PolarTransformer, samples: list[dict], device, batch_size: int = 16) -> dict[str, float]:
    """Curve RMSE [°] over present samples and the head's median great-circle error [km]."""
    from physics.geodesy import MEAN_EARTH_RADIUS_KM

    model.eval()
    se, n, ang = 0.0, 0, []
    for i in range(0, len(samples), batch_size):
        b = _to(collate(samples[i:i + batch_size]), device)
        out = model(b["frames"], b["t_day"], b["doy"], b["mask"])
        d = (out["elevation_deg"] - b["elevation_deg"])[b["mask"]]
        se += float(d.square().sum())
        n += int(d.numel())
        cos = (out["vector"] * b["vector"]).sum(-1).clamp(-1, 1)
        ang += torch.arccos(cos).cpu().tolist()
    model.train()
    return {"val_rmse_deg": math.sqrt(se / max(n, 1)),
            "val_median_km": float(np.median(ang) * MEAN_EARTH_RADIUS_KM) if ang else float("nan")}


def weights_digest(model: torch.nn.Module) -> str:
    """SHA-256 of every parameter and buffer's bytes, in state-dict order (equal digests: equal weights)."""
    import hashlib

    h = hashlib.sha256()
    for k, v in model.state_dict().items():
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _finished_summary(out: Path, step: int, model: torch.nn.Module) -> dict | None:
    """``OUT/summary.json`` if it is this run's, finished at ``step`` with these weights; else None."""
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(summary, dict) and summary.get("steps") == step and has_checkpoint(out / "final")
    return summary if ok and summary.get("weights_digest") == weights_digest(model) else None


def _progress(enabled: bool):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(TextColumn("train"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("{task.fields[info]}"), disable=not enabled, transient=False)


def train(model_cfg: PolarTransformerConfig, cfg: TrainConfig, *, progress: bool = True,
          dist_init: tuple[str, int, int] | None = None, provenance: dict[str, Any] | None = None) -> dict:
    """Train (or resume, or fine-tune) and return the summary written to ``OUT/summary.json``."""
    import torch.distributed as dist
    from torch.nn.parallel import DistributedDataParallel as DDP

    rank, world, device = _setup_distributed(dist_init)
    torch.set_num_threads(_threads(cfg, world))
    out = Path(cfg.out)
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    last = out / "last"
    torch.manual_seed(cfg.seed)
    start, wall0 = 0, 0.0
    if has_checkpoint(last):
        model, meta = load_checkpoint(last, expect_config=model_cfg)
        start, wall0 = int(meta["train"]["step"]), float(meta["train"].get("wall_s", 0.0))
    elif cfg.init:
        model, _ = load_checkpoint(cfg.init, expect_config=model_cfg)
        meta = None
    else:
        model, meta = PolarTransformer(model_cfg), None
    model.to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    if meta is not None and start > 0:
        load_optimizer_state(last, opt, meta)
    # A rerun of a finished run returns its summary: final (and any calibration added to it) stays as it
    # is. Rank 0 decides for all, so no rank goes on alone.
    done = _finished_summary(out, start, model) if rank == 0 and start >= cfg.steps else None
    if world > 1:
        box = [done]
        dist.broadcast_object_list(box, src=0)
        done = box[0]
    if done is not None:
        return done
    net = DDP(model) if world > 1 else model

    # Validation: the same set whatever the start. Training: the stream of each checkpoint segment
    # [k, k + ckpt_every) depends only on (seed, k), so a run resumed at a checkpoint draws exactly
    # what the uninterrupted run drew there (model and optimizer state are restored bit-exactly).
    _, val_stream = make_streams(cfg.data, model_cfg.seq_len, cfg.seed, model_cfg.image_size)

    def segment(k: int):
        train_stream, _ = make_streams(cfg.data, model_cfg.seq_len, cfg.seed + 7919 * k, model_cfg.image_size)
        ds = SequenceDataset(train_stream, model_cfg.seq_len, cfg.trajectory_dropout, seed=cfg.seed + 7919 * k)
        return iter(torch.utils.data.DataLoader(
            ds, batch_size=cfg.batch_size, collate_fn=collate, num_workers=cfg.num_workers,
            # spawn, not fork: the parent has JAX (ephemeris) threads running
            multiprocessing_context="spawn" if cfg.num_workers > 0 else None))

    val = validation_set(val_stream, model_cfg.seq_len, cfg.val_sequences) if rank == 0 and cfg.val_sequences else []
    if rank == 0:
        _truncate_log(out / "log.csv", start)

    def checkpoint(step: int, wall: float):
        if rank == 0:
            save_checkpoint(last, model, optimizer=opt,
                            train_state={"step": step, "wall_s": wall, "config": dataclasses.asdict(cfg),
                                         "metrics": metrics},
                            provenance=provenance)

    # The last validation metrics travel in the checkpoint: a run resumed after the last validation
    # still reports them.
    metrics = dict((meta or {}).get("train", {}).get("metrics", {})) if start > 0 else {}
    t_start, seen, tick = time.time(), 0, time.time()
    step = start
    with _progress(progress and rank == 0) as bar:
        task = bar.add_task("train", total=cfg.steps, completed=start, info="")
        it = segment(step)
        while step < cfg.steps:
            lr = lr_at(step, cfg)
            for g in opt.param_groups:
                g["lr"] = lr
            b = _to(next(it), device)
            o = net(b["frames"], b["t_day"], b["doy"], b["mask"])
            parts = polar_loss(o, b["elevation_deg"], b["vector"], b["mask"], lambda_elev=cfg.lambda_elev,
                               lambda_geo=cfg.lambda_geo, heteroscedastic=cfg.heteroscedastic)
            opt.zero_grad(set_to_none=True)
            parts["loss"].backward()
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            step += 1
            seen += cfg.batch_size * world
            wall = wall0 + time.time() - t_start
            row = None
            if step % cfg.log_every == 0 or step == cfg.steps:
                rate = seen / max(time.time() - tick, 1e-9)
                seen, tick = 0, time.time()
                row = {"step": step, "lr": lr, **{k: float(v.detach()) for k, v in parts.items()},
                       "seq_per_s": rate, "wall_s": wall}
            if val and (step % cfg.val_every == 0 or step == cfg.steps):
                metrics = evaluate(model, val, device)
                row = {**(row or {"step": step, "lr": lr, "wall_s": wall}), **metrics}
            if row is not None and rank == 0:
                _log_row(out / "log.csv", row)
                info = f"loss {row.get('loss', float('nan')):.4f}"
                if "val_rmse_deg" in metrics:
                    info += f"  val {metrics['val_rmse_deg']:.2f}° {metrics['val_median_km']:.0f} km"
                bar.update(task, info=info)
            bar.update(task, completed=step)
            if step % cfg.ckpt_every == 0 or step == cfg.steps:
                checkpoint(step, wall)
                if step < cfg.steps:
                    it = segment(step)
    wall = wall0 + time.time() - t_start
    summary = {"steps": step, "wall_s": wall, "world_size": world, "n_parameters": model.num_parameters(),
               "weights_digest": weights_digest(model), "resumed_from": start, **metrics}
    if rank == 0:
        from formats import write_json

        save_checkpoint(out / "final", model,
                        train_state={"step": step, "wall_s": wall, "config": dataclasses.asdict(cfg),
                                     **metrics},
                        provenance=provenance)
        write_json(out / "summary.json", summary)
    if world > 1:
        dist.barrier()
    return summary


def _git_commit() -> str | None:
    import subprocess

    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                           cwd=Path(__file__).resolve().parent)
        return r.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def resolve_model_config(overrides: dict[str, Any], init: str | None) -> PolarTransformerConfig:
    """The model config: defaults + ``overrides``, or the ``init`` checkpoint's (overrides must agree)."""
    if init is None:
        return PolarTransformerConfig(**overrides)
    base = PolarTransformerConfig.from_dict(read_meta(init)["model_config"])
    clash = {k: v for k, v in overrides.items() if getattr(base, k) != (tuple(v) if isinstance(v, list) else v)}
    if clash:
        k, v = next(iter(clash.items()))
        raise CheckpointError(init, f"--init checkpoint has {k}={getattr(base, k)!r} but {v!r} was requested",
                              "drop the model options when fine-tuning (the checkpoint's config is used)")
    return base


def run_training(out: str, *, model_overrides: dict[str, Any] | None = None, data: dict[str, Any] | None = None,
                 train_options: dict[str, Any] | None = None, command: str | None = None,
                 library_command: str | None = None, save_as: str | None = None, progress: bool = True,
                 dist_init: tuple[str, int, int] | None = None) -> dict:
    """Everything ``polargeo train`` does: resolve configs, record provenance, train, export ``save_as``."""
    opts = dict(train_options or {})
    cfg = TrainConfig(out=str(out), data=dict(data or {"source": "analytic"}), **opts)
    model_cfg = resolve_model_config(dict(model_overrides or {}), cfg.init)
    provenance = {"command": command, "seed": cfg.seed, "git_commit": _git_commit(),
                  "library_command": library_command, "data": cfg.data, "init": cfg.init}
    if cfg.init:  # the chain of how the starting weights were made
        provenance["init_provenance"] = read_meta(cfg.init).get("provenance")
    summary = train(model_cfg, cfg, progress=progress, dist_init=dist_init, provenance=provenance)
    rank = 0
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        rank = dist.get_rank()
    summary["rank"] = rank
    if save_as and rank == 0:
        model, meta = load_checkpoint(Path(out) / "final")
        save_checkpoint(save_as, model, train_state=meta.get("train"),
                        provenance={**provenance, "wall_s": summary["wall_s"], "steps": summary["steps"],
                                    "world_size": summary["world_size"]})
    return summary


__all__ = ["run_training", "resolve_model_config", "TrainConfig", "lr_at", "make_streams", "train", "evaluate", "weights_digest", "validation_set", "CheckpointError",
           "read_meta"]
