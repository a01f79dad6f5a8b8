"""Frame libraries: one chunked HDF5 file of aop3 frames with per-frame metadata and worlds.

Why HDF5 (h5py) rather than zarr: a library is read at random, one frame
at a time, by many DataLoader workers; one HDF5 file with one chunk per
frame serves that with a single seek and no per-chunk file (zarr's
directory store puts 1e6 frames into 1e6 files; its zip store cannot be
appended atomically), h5py is already a pinned dependency, and a single
file moves and renames atomically.

Layout (``format = "polargeo-library"``, ``version = 1``)::

    /frames            [N, 3, H, W]  float16 (configurable), chunk = 1 frame
                       aop3 = (cos 2θ, sin 2θ, DoLP), 0 outside the image circle
    /meta/<field>      [N]           per-frame metadata (:data:`META_FIELDS`)
    /worlds            [M, K]        float64 world vectors (attribute ``fields``)
    attributes         sites (JSON list), world_fields (JSON list), frame_kind,
                       size, fov_deg, n_frames, complete, plus builder attributes

``meta/site_index`` indexes ``sites``; ``meta/world_id`` indexes ``/worlds``
(−1: unknown world, e.g. real data). Heading is NaN where unknown.

Writes are atomic: a file is written under a temporary name and renamed
when complete, so a library on disk is always whole (a killed build leaves
its finished parts, never half a file). Reads are lazy: :class:`Library`
reads the small metadata at construction, opens the HDF5 file on the
first frame read *in each process* (h5py handles must not cross a fork),
and never loads all frames.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from formats.atomic import atomic_path
from formats.errors import InputError, MissingFileError

__all__ = ["FORMAT", "VERSION", "META_FIELDS", "LibraryError", "LibraryChunk", "Library",
           "write_library", "merge_libraries", "library_info"]

FORMAT = "polargeo-library"
VERSION = 1
#: Per-frame metadata and its on-disk dtype.
META_FIELDS: dict[str, str] = {
    "site_index": "int16", "utc_s": "float64", "lat": "float64", "lon": "float64",
    "sun_elevation_deg": "float32", "sun_azimuth_deg": "float32", "heading_deg": "float32",
    "world_id": "int32", "clip_id": "int64",
}
_FIX = "rebuild it (polargeo library build) or check the path"


class LibraryError(InputError):
    """A library file that is missing, corrupt, truncated or inconsistent."""


@dataclasses.dataclass
class LibraryChunk:
    """Frames and metadata in memory, as written by :func:`write_library`.

    Attributes
    ----------
    frames : numpy.ndarray [n, 3, H, W]
        aop3 frames (float; stored as ``dtype``).
    meta : dict of numpy.ndarray [n]
        Every key of :data:`META_FIELDS`.
    sites : list of str
        Names indexed by ``meta["site_index"]``.
    worlds : numpy.ndarray [m, k]
        World vectors indexed by ``meta["world_id"]``.
    world_fields : list of str
        Names of the ``k`` world entries.
    """

    frames: np.ndarray
    meta: dict[str, np.ndarray]
    sites: list[str]
    worlds: np.ndarray
    world_fields: list[str]

    def __post_init__(self):
        f = np.asarray(self.frames)
        if f.ndim != 4 or f.shape[1] != 3:
            raise ValueError(f"library frames must be [n, 3, H, W] aop3 (got {f.shape})")
        missing = [k for k in META_FIELDS if k not in self.meta]
        if missing:
            raise ValueError(f"library chunk is missing metadata {', '.join(missing)}")
        for k in META_FIELDS:
            if len(self.meta[k]) != len(f):
                raise ValueError(f"metadata {k} has {len(self.meta[k])} rows for {len(f)} frames")
        w = np.asarray(self.worlds, dtype=np.float64).reshape(-1, len(self.world_fields))
        self.worlds = w
        ids = np.asarray(self.meta["world_id"])
        if len(ids) and (ids.max() >= len(w) or ids.min() < -1):
            raise ValueError(f"world_id out of range for {len(w)} worlds")
        si = np.asarray(self.meta["site_index"])
        if len(si) and (si.min() < 0 or si.max() >= len(self.sites)):
            raise ValueError(f"site_index out of range for {len(self.sites)} sites")


def write_library(path: str | os.PathLike, chunk: LibraryChunk, attrs: dict[str, Any] | None = None,
                  dtype: str = "float16", fov_deg: float = 185.0, compression: str | None = None) -> Path:
    """Write ``chunk`` as a library file, atomically; returns ``path``."""
    import h5py

    path = Path(path)
    n, _, h, w = chunk.frames.shape
    with atomic_path(path, suffix=".h5") as tmp:
        with h5py.File(tmp, "w") as f:
            _header(f, chunk.sites, chunk.world_fields, h, w, dtype, fov_deg, attrs)
            d = f.create_dataset("frames", shape=(n, 3, h, w), dtype=dtype,
                                 chunks=(1, 3, h, w) if n else None, compression=compression)
            if n:
                d[...] = np.asarray(chunk.frames, dtype=dtype)
            for k, dt in META_FIELDS.items():
                f.create_dataset(f"meta/{k}", data=np.asarray(chunk.meta[k], dtype=dt))
            f.create_dataset("worlds", data=chunk.worlds)
            f.attrs["n_frames"] = n
            f.attrs["complete"] = True
    return path


def _header(f, sites, world_fields, h, w, dtype, fov_deg, attrs):
    f.attrs["format"] = FORMAT
    f.attrs["version"] = VERSION
    f.attrs["frame_kind"] = "aop3"
    f.attrs["sites"] = json.dumps(list(sites))
    f.attrs["world_fields"] = json.dumps(list(world_fields))
    f.attrs["height"], f.attrs["width"] = int(h), int(w)
    f.attrs["dtype"] = str(np.dtype(dtype))
    f.attrs["fov_deg"] = float(fov_deg)
    f.attrs["complete"] = False
    for k, v in (attrs or {}).items():
        f.attrs[k] = v if isinstance(v, (int, float, str, bool)) else json.dumps(v)


class Library:
    """A library on disk, read lazily (safe to pass to DataLoader workers).

    Parameters
    ----------
    path : path-like
        The ``.h5`` library file.

    Attributes
    ----------
    path : Path
    n_frames, height, width : int
    sites : list of str
    world_fields : list of str
    meta : dict of numpy.ndarray
        Every :data:`META_FIELDS` column (read once; ~40 bytes a frame).
    worlds : numpy.ndarray [M, K]
    attrs : dict
        The file's attributes.

    Raises
    ------
    LibraryError
        Missing, not HDF5, truncated, incomplete or inconsistent file (one line).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._file = None
        self._pid = None
        self._load_header()

    def _load_header(self) -> None:
        import h5py

        p = self.path
        if not p.is_file():
            raise MissingFileError(p, "library file not found", "check the path or build one with polargeo library build")
        try:
            with h5py.File(p, "r") as f:
                attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
                if attrs.get("format") != FORMAT:
                    raise LibraryError(p, "not a polargeo library (no 'format' attribute)", _FIX)
                if int(attrs.get("version", -1)) > VERSION:
                    raise LibraryError(p, f"library version {attrs.get('version')} is newer than this "
                                          f"program's {VERSION}", "upgrade polargeo")
                if not attrs.get("complete", False):
                    raise LibraryError(p, "library is incomplete (its writer did not finish)", _FIX)
                for name in ("frames", "worlds", *(f"meta/{k}" for k in META_FIELDS)):
                    if name not in f:
                        raise LibraryError(p, f"library has no dataset {name!r} (corrupt)", _FIX)
                frames = f["frames"]
                n = int(frames.shape[0])
                if n != int(attrs.get("n_frames", -1)):
                    raise LibraryError(p, f"library says {attrs.get('n_frames')} frames but holds {n}", _FIX)
                meta = {k: f[f"meta/{k}"][...] for k in META_FIELDS}
                worlds = f["worlds"][...]
                _check_extent(p, frames)
        except LibraryError:
            raise
        except (OSError, KeyError, ValueError) as exc:
            raise LibraryError(p, f"cannot read the library (truncated or corrupt HDF5: "
                                  f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__})", _FIX) from None
        bad = [k for k, v in meta.items() if len(v) != n]
        if bad:
            raise LibraryError(p, f"metadata {', '.join(bad)} does not have one row per frame", _FIX)
        self.attrs = attrs
        self.n_frames = n
        self.height, self.width = int(frames.shape[2]), int(frames.shape[3])
        self.sites = list(json.loads(attrs["sites"]))
        self.world_fields = list(json.loads(attrs["world_fields"]))
        self.meta = meta
        self.worlds = np.asarray(worlds, dtype=np.float64).reshape(-1, len(self.world_fields))
        if n and (meta["site_index"].min() < 0 or meta["site_index"].max() >= len(self.sites)):
            raise LibraryError(p, "site_index out of range of the library's sites", _FIX)
        if n and meta["world_id"].max() >= len(self.worlds):
            raise LibraryError(p, "world_id out of range of the library's worlds", _FIX)

    @property
    def fov_deg(self) -> float:
        return float(self.attrs.get("fov_deg", 185.0))

    def __len__(self) -> int:
        return self.n_frames

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_file"], state["_pid"] = None, None   # reopen in the receiving process
        return state

    def _dataset(self):
        import h5py

        if self._file is None or self._pid != os.getpid():
            try:
                self._file = h5py.File(self.path, "r")
            except OSError as exc:
                raise LibraryError(self.path, f"cannot open the library ({exc})", _FIX) from None
            self._pid = os.getpid()
        return self._file["frames"]

    def read_frames(self, indices: Iterable[int]) -> np.ndarray:
        """Frames at ``indices`` (any order, repeats allowed) as float32 [k, 3, H, W]."""
        idx = np.asarray(list(indices) if not isinstance(indices, np.ndarray) else indices, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= self.n_frames):
            raise IndexError(f"{self.path}: frame index out of range [0, {self.n_frames})")
        d = self._dataset()
        uniq, inverse = np.unique(idx, return_inverse=True)
        buf = np.empty((len(uniq), 3, self.height, self.width), dtype=d.dtype)
        try:
            for j, i in enumerate(uniq):   # one chunk per frame: a loop beats fancy indexing
                d.read_direct(buf, np.s_[int(i)], np.s_[j])
        except OSError as exc:
            raise LibraryError(self.path, f"cannot read frames (truncated or corrupt: {exc})", _FIX) from None
        return buf.astype(np.float32)[inverse]

    def world(self, world_id: int) -> dict[str, float]:
        """World ``world_id`` as {field: value} (empty for −1, an unknown world)."""
        if int(world_id) < 0:
            return {}
        return dict(zip(self.world_fields, map(float, self.worlds[int(world_id)])))

    def close(self) -> None:
        if self._file is not None and self._pid == os.getpid():
            self._file.close()
        self._file, self._pid = None, None

    def attrs_public(self) -> dict[str, Any]:
        """The builder's attributes (not the layout ones :func:`write_library` sets itself)."""
        layout = {"format", "version", "frame_kind", "sites", "world_fields", "height", "width",
                  "dtype", "fov_deg", "complete", "n_frames"}
        return {k: v for k, v in self.attrs.items() if k not in layout}

    def __repr__(self) -> str:
        return f"Library({str(self.path)!r}, n_frames={self.n_frames}, sites={self.sites})"


def _check_extent(path: Path, frames) -> None:
    """Truncation check: the last frame's chunk must lie inside the file."""
    n = frames.shape[0]
    if n == 0 or frames.chunks is None:
        return
    try:
        info = frames.id.get_chunk_info_by_coord((n - 1, 0, 0, 0))
    except Exception:   # noqa: BLE001 - h5py raises various types for a damaged index
        raise LibraryError(path, "the chunk index is damaged (truncated or corrupt file)", _FIX) from None
    if info.byte_offset is None or info.byte_offset + info.size > path.stat().st_size:
        raise LibraryError(path, "file is truncated (its last frame lies past the end)", _FIX)


def merge_libraries(inputs: list[str | os.PathLike], out: str | os.PathLike,
                    attrs: dict[str, Any] | None = None, dtype: str | None = None,
                    progress: Callable[[int, int], None] | None = None,
                    fill: dict[str, float] | None = None) -> Path:
    """Concatenate libraries into ``out`` (atomic), remapping sites and world ids.

    Streams frame blocks, so it scales to libraries larger than memory.
    All inputs must share the frame size and the field of view. The merged
    world fields are the union of the inputs'; a library written before a
    field existed gets ``fill[field]`` there (pass the world's defaults, e.g.
    ``scenes.worlds.World``'s, so every merged world vector stays a valid
    world), NaN for a field ``fill`` does not name.
    """
    import h5py

    libs = [Library(p) for p in inputs]
    if not libs:
        raise InputError("merge", "no input libraries", "give at least one library file")
    h, w, fov = libs[0].height, libs[0].width, libs[0].fov_deg
    for lib in libs[1:]:
        if (lib.height, lib.width) != (h, w) or abs(lib.fov_deg - fov) > 1e-9:
            raise LibraryError(lib.path, f"frame size {lib.height}x{lib.width} / fov {lib.fov_deg}° differs "
                                         f"from {libs[0].path}'s {h}x{w} / {fov}°", "merge libraries of one size")
    sites: list[str] = []
    for lib in libs:
        sites += [s for s in lib.sites if s not in sites]
    fields: list[str] = []
    for lib in libs:
        fields += [k for k in lib.world_fields if k not in fields]
    n_total = sum(lib.n_frames for lib in libs)
    dtype = dtype or libs[0].attrs.get("dtype", "float16")
    out = Path(out)
    with atomic_path(out, suffix=".h5") as tmp:
        with h5py.File(tmp, "w") as f:
            _header(f, sites, fields, h, w, dtype, fov, attrs)
            d = f.create_dataset("frames", shape=(n_total, 3, h, w), dtype=dtype,
                                 chunks=(1, 3, h, w) if n_total else None)
            meta = {k: np.empty(n_total, dtype=dt) for k, dt in META_FIELDS.items()}
            worlds, start, w_off = [], 0, 0
            for j, lib in enumerate(libs):
                n = lib.n_frames
                src = lib._dataset()
                for a in range(0, n, 4096):
                    b = min(n, a + 4096)
                    d[start + a:start + b] = src[a:b].astype(dtype)
                remap = np.array([sites.index(s) for s in lib.sites], dtype=np.int16)
                for k in META_FIELDS:
                    meta[k][start:start + n] = lib.meta[k]
                meta["site_index"][start:start + n] = remap[lib.meta["site_index"]]
                ids = lib.meta["world_id"]
                meta["world_id"][start:start + n] = np.where(ids >= 0, ids + w_off, -1)
                wv = np.tile(np.array([float((fill or {}).get(k, np.nan)) for k in fields]), (len(lib.worlds), 1))
                for c, k in enumerate(lib.world_fields):
                    wv[:, fields.index(k)] = lib.worlds[:, c]
                worlds.append(wv)
                w_off += len(lib.worlds)
                start += n
                lib.close()
                if progress is not None:
                    progress(j + 1, len(libs))
            for k, dt in META_FIELDS.items():
                f.create_dataset(f"meta/{k}", data=meta[k])
            f.create_dataset("worlds", data=np.concatenate(worlds) if worlds else np.zeros((0, len(fields))))
            f.attrs["n_frames"] = n_total
            f.attrs["complete"] = True
    return out


def library_info(path: str | os.PathLike) -> dict[str, Any]:
    """A summary of a library: frames per site, elevation range, worlds, size on disk."""
    lib = Library(path)
    el = lib.meta["sun_elevation_deg"]
    per_site = {s: int(np.sum(lib.meta["site_index"] == i)) for i, s in enumerate(lib.sites)}
    keep = ("builder", "command", "created_utc")
    return {"path": str(lib.path), "n_frames": lib.n_frames, "size": [lib.height, lib.width],
            "dtype": lib.attrs.get("dtype"), "fov_deg": lib.fov_deg, "frames_per_site": per_site,
            "n_worlds": int(len(lib.worlds)),
            "n_clips": int(len(np.unique(np.stack([lib.meta["site_index"].astype(np.int64),
                                                   lib.meta["clip_id"]]), axis=1).T)) if lib.n_frames else 0,
            "elevation_deg": [float(el.min()), float(el.max())] if lib.n_frames else None,
            "bytes": lib.path.stat().st_size, **{k: lib.attrs[k] for k in keep if k in lib.attrs}}
