"""Sequences → model inputs: time encoding, trajectory dropout, a torch IterableDataset over a stream.

Time encoding (the paper's t̃ and e(d), made continuous across UTC
midnight): the reference is the UTC midnight before the first *present*
frame; t̃ᵢ = (tᵢ − midnight)/86400 s (so a day that runs past 00:00 UTC,
as at Pacific longitudes, keeps increasing past 1 instead of wrapping to
0), d̃ = day of year of that midnight (0-based) / days in its year. Only
present frames define it, so a partial sequence at inference is encoded
exactly as a dropped-out one in training.

Trajectory dropout (paper §3.2, "Augmentation strategy"): with
probability ``p`` one contiguous span of 10–60 % of the present samples is
removed; it may touch either end, which leaves a morning-only or
afternoon-only arc. At least ``min_keep`` samples stay.

Streams: any object with ``iter_stream(rank, world_size, worker,
num_workers)`` yielding sequence dicts (``synth.SequenceStream``, or the
analytic stand-in :class:`learned.analytic_stream.AnalyticSequenceStream`).
:class:`SequenceDataset` asks torch for the worker and the distributed
rank, so every (rank, worker) pair reads a distinct stream.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

SECONDS_PER_DAY = 86400.0


def encode_time(utc_s: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, float]:
    """t̃ [T] and d̃ from unix seconds; absent samples get t̃ = 0.

    Parameters
    ----------
    utc_s : float64 [T]   UTC seconds since 1970-01-01 [s]
    mask : bool [T]       True = sample present (at least one)
    """
    utc_s = np.asarray(utc_s, np.float64)
    mask = np.asarray(mask, bool)
    if not mask.any():
        raise ValueError("a sequence needs at least one present frame")
    first = float(utc_s[mask][0])
    midnight = np.floor(first / SECONDS_PER_DAY) * SECONDS_PER_DAY
    t = np.where(mask, (utc_s - midnight) / SECONDS_PER_DAY, 0.0)
    day = np.datetime64(int(midnight), "s").astype("datetime64[D]")
    year = day.astype("datetime64[Y]")
    one_day = np.timedelta64(1, "D")
    n_days = ((year + 1).astype("datetime64[D]") - year.astype("datetime64[D]")) / one_day
    doy = float((day - year.astype("datetime64[D]")) / one_day / n_days)
    return t.astype(np.float32), doy


def trajectory_dropout(mask: np.ndarray, rng: np.random.Generator, p: float = 0.5,
                       min_fraction: float = 0.1, max_fraction: float = 0.6, min_keep: int = 8) -> np.ndarray:
    """A copy of ``mask`` with one contiguous span of present samples removed (probability ``p``)."""
    mask = np.asarray(mask, bool).copy()
    idx = np.nonzero(mask)[0]
    if idx.size <= min_keep or rng.uniform() >= p:
        return mask
    n = int(round(rng.uniform(min_fraction, max_fraction) * idx.size))
    n = min(n, idx.size - min_keep)
    if n <= 0:
        return mask
    start = int(rng.integers(0, idx.size - n + 1))
    mask[idx[start:start + n]] = False
    return mask


def fit_length(seq: dict, seq_len: int) -> dict:
    """Subsample (evenly over the present frames) or zero-pad a sequence dict to ``seq_len`` samples."""
    T = len(seq["mask"])
    keys = ("frames", "utc_s", "mask", "elevation_deg")
    if T == seq_len:
        return seq
    out = dict(seq)
    if T > seq_len:
        present = np.nonzero(seq["mask"])[0]
        if present.size > seq_len:
            keep = present[np.round(np.linspace(0, present.size - 1, seq_len)).astype(int)]
        else:
            keep = np.concatenate([present, np.setdiff1d(np.arange(T), present)[: seq_len - present.size]])
            keep.sort()
        for k in keys:
            out[k] = np.asarray(seq[k])[keep]
        out["mask"] = np.asarray(seq["mask"])[keep].copy()
        return out
    pad = seq_len - T
    for k in keys:
        a = np.asarray(seq[k])
        out[k] = np.concatenate([a, np.zeros((pad,) + a.shape[1:], a.dtype)])
    return out


def to_sample(seq: dict, seq_len: int, rng: np.random.Generator | None = None,
              dropout_p: float = 0.0) -> dict[str, torch.Tensor]:
    """One sequence dict → the model's tensors (with targets), dropout applied when ``rng`` is given."""
    from physics.geodesy import unit_vector_from_latlon

    seq = fit_length(seq, seq_len)
    mask = np.asarray(seq["mask"], bool)
    if rng is not None and dropout_p > 0:
        mask = trajectory_dropout(mask, rng, dropout_p)
    t, doy = encode_time(seq["utc_s"], mask)
    frames = np.asarray(seq["frames"], np.float32) * mask[:, None, None, None]
    vec = np.array(unit_vector_from_latlon(float(seq["lat"]), float(seq["lon"])), np.float32)
    return {"frames": torch.from_numpy(np.ascontiguousarray(frames)), "t_day": torch.from_numpy(t),
            "doy": torch.tensor(doy, dtype=torch.float32), "mask": torch.from_numpy(mask),
            "elevation_deg": torch.from_numpy(np.asarray(seq["elevation_deg"], np.float32)),
            "vector": torch.from_numpy(vec)}


def collate(samples: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Stack samples into a batch (all have the same ``seq_len``)."""
    return {k: torch.stack([s[k] for s in samples]) for k in samples[0]}


def _dist_rank() -> tuple[int, int]:
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


class SequenceDataset(IterableDataset):
    """Infinite stream of model samples; distinct for every (distributed rank, DataLoader worker)."""

    def __init__(self, stream, seq_len: int, dropout_p: float = 0.5, seed: int = 0):
        super().__init__()
        self.stream, self.seq_len, self.dropout_p, self.seed = stream, int(seq_len), float(dropout_p), int(seed)

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        rank, world = _dist_rank()
        info = get_worker_info()
        worker, n_workers = (info.id, info.num_workers) if info is not None else (0, 1)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 7, rank, world, worker, n_workers]))
        for seq in self.stream.iter_stream(rank=rank, world_size=world, worker=worker, num_workers=n_workers):
            yield to_sample(seq, self.seq_len, rng, self.dropout_p)


__all__ = ["encode_time", "trajectory_dropout", "fit_length", "to_sample", "collate", "SequenceDataset",
           "SECONDS_PER_DAY"]
