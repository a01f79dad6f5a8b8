"""Synthesized sequences as sequence folders (what ``polargeo locate`` reads).

Each present frame becomes a Stokes OpenEXR frame with S0 = 1 inside the
image circle, S1 = DoLP·cos 2θ and S2 = DoLP·sin 2θ (the aop3 frame carries
no radiance; AoP and DoLP are exact). Absent (masked) samples are left out
of the folder. Truth (lat, lon, the per-frame sun elevation) goes where
evaluation expects it: ``sequence.json`` ``truth`` and the frame headers,
which no estimator reads. A folder is complete once ``sequence.json``
exists (written last), so :func:`synthesize_folders` resumes after a kill.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from formats import SEQUENCE_FILE, frame_filename, write_frame, write_sequence_json
from physics.fisheye import FisheyeCamera
from synth.aop3 import stokes_from_aop3

__all__ = ["write_synth_sequence", "synthesize_folders"]


def _utc_strings(utc_s) -> list[str]:
    t = (np.asarray(utc_s, dtype=np.float64) * 1e3).round().astype("int64").astype("datetime64[ms]")
    return [str(x) + "Z" for x in t]


def write_synth_sequence(folder: str | os.PathLike, seq: dict, sites: list[str] | None = None,
                         fov_deg: float = 185.0) -> Path:
    """Write one sequence dict (:class:`synth.SequenceStream`) as a sequence folder; returns sequence.json."""
    folder = Path(folder)
    try:
        (folder / "frames").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"{folder}: cannot create the sequence folder ({exc.strerror})") from None
    m = np.asarray(seq["mask"], dtype=bool)
    stamps = _utc_strings(seq["utc_s"])
    stokes = stokes_from_aop3(seq["frames"], fov_deg)
    files, times = [], []
    for i in np.nonzero(m)[0]:
        name = frame_filename(len(files))
        site = int(seq["site_index"][i])
        attrs = {"utc": stamps[i], "sun_elevation_deg": float(seq["elevation_deg"][i]),
                 "lat": float(seq["lat"]), "lon": float(seq["lon"]),
                 "renderer": f"polargeo synth (library site {sites[site] if sites else site}, "
                             f"world {int(seq['world_id'][i])})"}
        write_frame(folder / name, stokes[i], attrs)
        files.append(name)
        times.append(stamps[i])
    h, w = seq["frames"].shape[-2:]
    camera = FisheyeCamera(height=int(h), width=int(w), fov_deg=float(fov_deg))
    extra = {"synth": {"seed": int(seq["seed"]), "block_row": int(seq.get("block_row", -1)),
                       "day_of_year": float(seq["day_of_year"]), "arc": str(seq.get("arc", ""))}}
    return write_sequence_json(folder, files, times, camera,
                               truth={"lat": float(seq["lat"]), "lon": float(seq["lon"])}, extra=extra)


def synthesize_folders(stream, out: str | os.PathLike, n: int,
                       progress: Callable[[int, int, bool], None] | None = None) -> list[Path]:
    """Write the first ``n`` sequences of ``stream`` (rank 0, worker 0) as ``out/seq_NNNNN/``.

    Resumable: folders that already hold ``sequence.json`` are kept (the
    stream is deterministic, so sequence ``i`` is always the same).
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    fov = float(stream.pool.libraries[0].fov_deg)
    it = stream.iter_stream()
    paths = []
    for i in range(int(n)):
        seq = next(it)
        folder = out / f"seq_{i:05d}"
        done = (folder / SEQUENCE_FILE).is_file()
        if not done:
            write_synth_sequence(folder, seq, stream.sites, fov)
        paths.append(folder)
        if progress is not None:
            progress(i, int(n), done)
    return paths
