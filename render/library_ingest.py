"""Real sequences into a library: frames of a sequence folder (``polargeo ingest``) as library frames.

A real frame's sun comes from the ephemeris at the site and the frame's
UTC (its header's truth attributes are not trusted); its heading and world
are unknown (NaN heading, world id −1). The sequence's camera must be the
library's centred square fisheye (``polargeo ingest --size`` resamples to
it). Appending rewrites the library atomically (old frames + new ones).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from formats import InputError, read_sequence
from formats.library import META_FIELDS, Library, LibraryChunk, merge_libraries, write_library
from physics.fisheye import FisheyeCamera
from scenes.worlds import WORLD_FIELDS, world_defaults

__all__ = ["ingest_sequence"]


def _site_position(site: str, lat, lon) -> tuple[str, float, float]:
    from scenes import load_site

    try:
        s = load_site(site)
        return s.name, s.lat, s.lon
    except ValueError as exc:
        if lat is None or lon is None:
            raise InputError("--site", f"{exc}", "or give --lat and --lon for a new site") from None
        if not (-90 <= lat <= 90 and -180 <= lon <= 360):
            raise InputError("--lat/--lon", f"out of range ({lat}, {lon})") from None
        return site.strip().lower(), float(lat), float(lon)


def ingest_sequence(seq: str | os.PathLike, library: str | os.PathLike, site: str,
                    lat: float | None = None, lon: float | None = None) -> dict:
    """Append the frames of sequence folder ``seq`` to ``library`` (created if absent)."""
    import jax

    from physics.ephemeris import sun_position
    from synth.aop3 import aop3_from_stokes

    name, slat, slon = _site_position(site, lat, lon)
    s = read_sequence(seq)
    lib_path = Path(library)
    existing = Library(lib_path) if lib_path.exists() else None
    fov = existing.fov_deg if existing else float(s.camera.fov_deg)
    h = existing.height if existing else int(s.camera.height)
    want = FisheyeCamera.square(h, fov)
    cam = s.camera
    if (cam.height, cam.width) != (h, h) or any(abs(getattr(cam, k) - getattr(want, k)) > 1e-6
                                                for k in ("cx", "cy", "radius_px", "fov_deg")):
        raise InputError(seq, f"camera {cam.height}x{cam.width} (cx {cam.cx}, cy {cam.cy}, radius {cam.radius_px}, "
                              f"fov {cam.fov_deg}) is not the library's centred {h}x{h} fisheye of {fov}°",
                         f"re-ingest the raw frames with polargeo ingest --size {h}")
    frames = []
    for i in range(len(s)):
        fr = s.frame(i)
        frames.append(aop3_from_stokes(fr.stokes, fr.mask))
    t = np.asarray(s.utc, dtype="datetime64[ns]")
    with jax.enable_x64(True):
        el, az = sun_position(t, slat, slon)
        el, az = np.asarray(el), np.asarray(az) % 360.0
    n = len(frames)
    clip = int(np.int64(t[0].astype("int64") // 10**9)) if n else 0
    meta = {"site_index": np.zeros(n), "utc_s": t.astype("int64") * 1e-9, "lat": np.full(n, slat),
            "lon": np.full(n, slon), "sun_elevation_deg": el, "sun_azimuth_deg": az,
            "heading_deg": np.full(n, np.nan), "world_id": np.full(n, -1), "clip_id": np.full(n, clip)}
    chunk = LibraryChunk(frames=np.stack(frames) if n else np.zeros((0, 3, h, h)),
                         meta={k: np.asarray(v).astype(dt) for (k, dt), v in
                               zip(META_FIELDS.items(), (meta[k] for k in META_FIELDS))},
                         sites=[name], worlds=np.zeros((0, len(WORLD_FIELDS))), world_fields=list(WORLD_FIELDS))
    attrs = {"builder": "polargeo library ingest"}
    if existing is None:
        write_library(lib_path, chunk, attrs=attrs, fov_deg=fov)
    else:
        with tempfile.TemporaryDirectory(dir=lib_path.parent) as tmp:
            part = write_library(Path(tmp) / "ingest.h5", chunk, attrs=attrs, fov_deg=fov)
            merge_libraries([lib_path, part], lib_path, attrs={**existing.attrs_public(), **attrs},
                            fill=world_defaults())
    return {"added": n, "site": name, "library": str(lib_path), "n_frames": Library(lib_path).n_frames}
