"""A chronological part of one site's library frames, written as a library of its own (same-site protocol (a)).

The same-site protocol (paper §4) splits a site's capture period
chronologically: a model may train on the first 85 % and is tested on the
last 15 %. Training runs on libraries, so the split is made there: the
frames of ``site`` recorded before the first test day (a local calendar
date, compared in local mean solar time, t_UTC + λ/15° h, so a day that
runs past 00:00 UTC at a western longitude stays one day) are copied, with
their metadata and worlds, into a new library that holds that site only.
The synthesizer then splices training sequences from it as from any
library. Frames are copied bit for bit (the library's own dtype).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

SECONDS_PER_DAY = 86400.0


def local_days(utc_s, lon_deg) -> np.ndarray:
    """Local mean solar date (datetime64[D]) of UTC instants [s] at longitudes [°] (east positive)."""
    t = np.asarray(utc_s, np.float64) + np.asarray(lon_deg, np.float64) / 360.0 * SECONDS_PER_DAY
    return np.floor(t / SECONDS_PER_DAY).astype("int64").astype("datetime64[D]")


def write_site_subset(libraries: Sequence[str | Path], site: str, out: str | Path, *,
                      before: str | None = None, from_: str | None = None) -> dict[str, Any]:
    """Write the frames of ``site`` with local date in [``from_``, ``before``) to a new library ``out``.

    Parameters
    ----------
    libraries : sequence of path
        Source libraries (frames of other sites are ignored).
    site : str
    out : path
        The library to write (atomically).
    before, from_ : str, optional
        ISO dates (local calendar, see the module docstring); None: unbounded.

    Returns
    -------
    dict
        ``n_frames``, ``days`` (the local dates kept) and ``dropped_days``.

    Raises
    ------
    formats.InputError
        The site is in no library, or no frame of it falls in the range.
    """
    from formats import InputError
    from formats.library import Library, LibraryChunk, write_library

    libs = [Library(p) for p in libraries]
    lo = None if from_ is None else np.datetime64(from_, "D")
    hi = None if before is None else np.datetime64(before, "D")
    frames, metas, worlds, fields, kept, dropped = [], [], [], None, set(), set()
    n_worlds = 0
    for lib in libs:
        if site not in lib.sites:
            continue
        if fields is not None and lib.world_fields != fields:
            raise InputError(lib.path, "its world fields differ from the other libraries'", "give libraries of one build")
        fields = lib.world_fields
        m = lib.meta
        days = local_days(m["utc_s"], m["lon"])
        mine = m["site_index"] == lib.sites.index(site)
        ok = mine & (True if lo is None else days >= lo) & (True if hi is None else days < hi)
        kept |= {str(d) for d in days[ok]}
        dropped |= {str(d) for d in days[mine & ~ok]}
        idx = np.nonzero(ok)[0]
        if not idx.size:
            continue
        frames.append(lib.read_frames(idx))
        meta = {k: np.asarray(v)[idx] for k, v in m.items()}
        meta["site_index"] = np.zeros(idx.size, meta["site_index"].dtype)
        wid = meta["world_id"]
        meta["world_id"] = np.where(wid >= 0, wid + n_worlds, -1).astype(wid.dtype)
        metas.append(meta)
        worlds.append(lib.worlds)
        n_worlds += len(lib.worlds)
    if fields is None:
        raise InputError("--library", f"no library holds site {site!r}", "give the library built for it")
    if not frames:
        raise InputError("--library", f"{site}: no frame before {before} (local date)",
                         "build its library over earlier days of its capture period")
    meta = {k: np.concatenate([mm[k] for mm in metas]) for k in metas[0]}
    chunk = LibraryChunk(frames=np.concatenate(frames), meta=meta, sites=[site], worlds=np.concatenate(worlds),
                         world_fields=list(fields))
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    src = next(lib for lib in libs if site in lib.sites)
    write_library(out, chunk, dtype=str(src.attrs.get("dtype", "float16")), fov_deg=src.fov_deg, attrs={"subset_of": ",".join(Path(p).name for p in libraries), "subset_site": site,
                                     "subset_from": from_ or "", "subset_before": before or ""})
    return {"n_frames": int(len(meta["utc_s"])), "days": sorted(kept), "dropped_days": sorted(dropped)}


__all__ = ["local_days", "write_site_subset"]
