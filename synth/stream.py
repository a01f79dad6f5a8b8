"""Endless, seeded streams of synthesized sequences (numpy; no torch).

Every (rank, worker) pair of a distributed, multi-worker data pipeline
draws its own deterministic stream: block ``b`` of the stream of
(rank, world_size, worker, num_workers) is planned from a generator seeded
with all of them and ``b``, so streams never repeat each other and a rerun
reproduces them. Within a block (``locations_per_block`` locations × every
day bin) sequences are shuffled, so consecutive sequences are not the same
place. The libraries are opened lazily in each process
(:class:`formats.library.Library`), so a stream can be created in the main
process and iterated in DataLoader workers.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from formats import InputError
from formats.library import Library
from synth.aop3 import rotate_aop3
from synth.plan import FramePool, Plan, SynthConfig, plan_block

__all__ = ["SequenceStream", "block_seed"]


def block_seed(seed: int, rank: int, world_size: int, worker: int, num_workers: int, block: int) -> int:
    """The 63-bit seed of one planning block of one (rank, worker) stream."""
    state = np.random.SeedSequence([int(seed), int(rank), int(world_size), int(worker),
                                    int(num_workers), int(block)]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1]))


class SequenceStream:
    """Spliced 64-frame sequences from site libraries (the paper's section 3.1).

    Parameters
    ----------
    libraries : list of path-like or Library
    config : SynthConfig
    seed : int

    Attributes
    ----------
    pool : synth.plan.FramePool
    sites : list of str
        What ``site_index`` indexes.
    """

    def __init__(self, libraries, config: SynthConfig | None = None, seed: int = 0):
        if isinstance(libraries, (str, bytes)) or hasattr(libraries, "__fspath__") or isinstance(libraries, Library):
            libraries = [libraries]
        libs = [lib if isinstance(lib, Library) else Library(lib) for lib in libraries]
        self.config = config or SynthConfig()
        self.seed = int(seed)
        self.pool = FramePool(libs, self.config.exclude_sites)
        self.sites = self.pool.sites

    def plan(self, block_seed_: int) -> Plan:
        """The plan of the block with this seed (shuffled rows)."""
        rng = np.random.default_rng(block_seed_)
        plan = plan_block(self.pool, self.config, rng)
        order = rng.permutation(len(plan))
        return Plan(**{k: getattr(plan, k)[order] for k in plan.__dataclass_fields__})

    def assemble(self, plan: Plan, row: int, seed: int) -> dict:
        """The sequence dict (shared interface) of one planned row."""
        m = plan.mask[row]
        t = len(m)
        lib0 = self.pool.libraries[0]
        frames = np.zeros((t, 3, lib0.height, lib0.width), dtype=np.float32)
        idx = plan.frame[row][m]
        if len(idx):
            got = self.pool.read(idx)
            frames[m] = rotate_aop3(got, plan.rotation_deg[row][m]) if self.config.rotate else got
        site = np.full(t, -1, dtype=np.int16)
        world = np.full(t, -1, dtype=np.int32)
        site[m] = self.pool.site_index[idx]
        world[m] = self.pool.world_id[idx]
        return {"frames": frames, "utc_s": plan.utc_s[row].astype(np.float64), "mask": m.copy(),
                "elevation_deg": plan.elevation_deg[row].astype(np.float32),
                "lat": float(plan.lat[row]), "lon": float(plan.lon[row]),
                "day_of_year": float(plan.day_of_year[row]), "site_index": site, "world_id": world,
                "seed": int(seed), "block_row": int(row), "arc": str(plan.arc[row]),
                "rotation_deg": np.where(m, plan.rotation_deg[row], 0.0).astype(np.float32)}

    def iter_stream(self, rank: int = 0, world_size: int = 1, worker: int = 0,
                    num_workers: int = 1) -> Iterator[dict]:
        """Infinite iterator of sequence dicts, distinct for every (rank, worker)."""
        if not (0 <= rank < world_size and 0 <= worker < num_workers):
            raise InputError("iter_stream", f"need 0 <= rank < world_size and 0 <= worker < num_workers "
                                            f"(got rank {rank}/{world_size}, worker {worker}/{num_workers})")
        block, empty = 0, 0
        while True:
            s = block_seed(self.seed, rank, world_size, worker, num_workers, block)
            plan = self.plan(s)
            block += 1
            if len(plan) == 0:
                empty += 1
                if empty >= 20:
                    lo, hi = self.pool.elevation_range
                    raise InputError("library", f"20 planning blocks gave no sequence with at least "
                                                f"{self.config.min_present} covered samples: the library "
                                                f"covers only {lo:.1f}°–{hi:.1f}° of sun elevation",
                                     "add frames over the day or lower min_present")
                continue
            empty = 0
            for row in range(len(plan)):
                yield self.assemble(plan, row, s)

    def take(self, n: int, **kw) -> list[dict]:
        """The first ``n`` sequences of a stream (``iter_stream`` keywords)."""
        it = self.iter_stream(**kw)
        return [next(it) for _ in range(int(n))]
