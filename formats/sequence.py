"""Sequences on disk: a folder of frames plus ``sequence.json``.

``sequence.json`` lists the frames in time order and the camera::

    {"frames": [{"file": "frames/0000.exr", "utc": "2025-12-20T14:03:00Z"}],
     "camera": {"projection": "equidistant", "fov_deg": 185.0,
                "cx": 31.5, "cy": 31.5, "radius_px": 32.0},
     "truth": {"lat": 24.66, "lon": -81.45}}

``truth`` is optional and for evaluation only. ``sequence.json`` is written
last (atomically), so a folder without it is an incomplete sequence, never a
wrong one. Every read error names the file and says what to do.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from formats.atomic import write_json
from formats.errors import InputError, MissingFileError, read_json
from formats.frame import Frame, read_frame, write_frame
from formats.usable import check_frame_path, check_usable_frame
from physics.fisheye import FisheyeCamera
from physics.utc import format_utc, parse_utc

__all__ = ["SEQUENCE_FILE", "Sequence", "frame_filename", "read_sequence", "write_sequence",
           "write_sequence_json"]

SEQUENCE_FILE = "sequence.json"
# Camera fields that must be plain finite numbers.
_CAMERA_NUMBERS = ("fov_deg", "cx", "cy", "radius_px", "height", "width")


@dataclasses.dataclass
class Sequence:
    """A sequence folder: frame files, their UTC times, the camera, optional truth."""

    root: Path
    files: list[str]
    utc: np.ndarray  # datetime64[ns] [N], strictly increasing
    camera: FisheyeCamera
    truth: dict[str, Any] | None = None

    def __len__(self) -> int:
        return len(self.files)

    def frame(self, i: int) -> Frame:
        """Read frame ``i`` (its header ``utc`` is replaced by the sequence's)."""
        fr = read_frame(self.root / self.files[i])
        fr.attrs["utc"] = format_utc(self.utc[i])
        return fr

    def load(self, check: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """All frames as one array.

        ``check=True`` also refuses unusable frames (:func:`formats.usable.check_usable_frame`):
        what an estimator asks for; a plain read returns what is on disk.

        Returns
        -------
        stokes : float32 [N, H, W, C]
        masks : bool [N, H, W] or None when no frame has a mask
        """
        frames = [self.frame(i) for i in range(len(self))]
        if check:
            for f in frames:
                check_usable_frame(f.stokes, f.mask, f.path)
        shapes = {f.stokes.shape for f in frames}
        if len(shapes) != 1:
            detail = ", ".join(f"{f.path.name} {f.stokes.shape[:2]}" for f in frames[:4])
            raise InputError(self.root, f"frames have different sizes ({detail}, ...); "
                             "re-ingest them at one --size")
        stokes = np.stack([f.stokes for f in frames])
        if any(f.mask is not None for f in frames):
            masks = np.stack([f.mask if f.mask is not None else np.ones(f.shape, bool) for f in frames])
        else:
            masks = None
        return stokes, masks


def read_sequence(folder: str | os.PathLike) -> Sequence:
    """Read and validate ``sequence.json`` in ``folder``.

    Checks: the file parses; every frame entry has ``file`` (inside the
    folder) and a zoned ``utc`` in the supported range; no two frames share
    a time and times increase; every file exists; the camera block has
    numeric fields. Frame sizes and values (:mod:`formats.usable`) are
    checked when frames are loaded.
    """
    root = Path(folder)
    meta_path = root / SEQUENCE_FILE
    if root.is_file() and root.suffix.lower() == ".json":
        meta_path, root = root, root.parent
    if not root.exists():
        raise MissingFileError(root, "sequence folder not found (no sequence.json to read)", "check the path")
    if not meta_path.is_file():
        raise MissingFileError(meta_path, "no sequence.json", "a sequence folder needs one (docs/design.md: formats)")
    meta = read_json(meta_path, "sequence.json")
    if not isinstance(meta, dict):
        raise InputError(meta_path, "must hold a JSON object with 'frames' and 'camera'")
    entries = meta.get("frames")
    if not isinstance(entries, list) or not entries:
        raise InputError(meta_path, f"'frames' must be a non-empty list of {{file, utc}}")
    files, stamps = [], []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("file"), str) or not isinstance(e.get("utc"), str):
            raise InputError(meta_path, f"frames[{i}] needs 'file' and 'utc' as strings")
        try:
            stamps.append(parse_utc(e["utc"])[()])
        except ValueError as exc:
            raise InputError(meta_path, f"frames[{i}]: {exc}") from None
        check_frame_path(root, e["file"], meta_path, i)
        if not (root / e["file"]).is_file():
            raise MissingFileError(meta_path, f"frames[{i}] file {e['file']!r} not found", "fix the entry or restore the file")
        files.append(str(e["file"]))
    utc = np.array(stamps, dtype="datetime64[ns]")
    same = np.nonzero(np.diff(utc.astype("int64")) == 0)[0]
    if same.size:
        j = int(same[0])
        raise InputError(meta_path, f"frames[{j + 1}] has the same utc as frames[{j}] ({format_utc(utc[j])})",
                         "every frame needs its own time; drop the duplicate")
    bad = np.nonzero(np.diff(utc.astype("int64")) < 0)[0]
    if bad.size:
        j = int(bad[0])
        raise InputError(meta_path, f"timestamps out of order at frames[{j + 1}] "
                         f"({format_utc(utc[j + 1])} after {format_utc(utc[j])}); sort the frames by time")
    cam = meta.get("camera")
    if not isinstance(cam, dict):
        raise InputError(meta_path, "missing 'camera' block (projection, fov_deg, cx, cy, radius_px)")
    for key, v in cam.items():
        if key in _CAMERA_NUMBERS and v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                       or not np.isfinite(v)):
            raise InputError(meta_path, f"'camera.{key}' must be a number (got {v!r})", "fix the camera block")
    first = read_frame(root / files[0])      # its own errors name the frame, not the camera block
    h, w = first.shape
    try:
        # JSON has no int/float distinction: the camera takes floats.
        camera = FisheyeCamera.from_dict({k: (float(v) if k in _CAMERA_NUMBERS and v is not None else v)
                                          for k, v in cam.items() if k not in ("height", "width")},
                                         height=h, width=w)
    except (TypeError, ValueError) as exc:
        raise InputError(meta_path, f"bad 'camera' block: {exc}") from None
    truth = meta.get("truth")
    if truth is not None and not (isinstance(truth, dict) and all(
            isinstance(truth.get(k), (int, float)) for k in ("lat", "lon") if k in truth)):
        raise InputError(meta_path, "'truth' must be an object with numeric 'lat' and 'lon'")
    return Sequence(root=root, files=files, utc=utc, camera=camera, truth=truth)


def write_sequence_json(folder: str | os.PathLike, files: list[str], utc, camera: FisheyeCamera,
                        truth: dict[str, Any] | None = None, extra: dict[str, Any] | None = None) -> Path:
    """Write ``sequence.json`` atomically for frames already in ``folder``."""
    folder = Path(folder)
    stamps = format_utc(parse_utc(utc))
    if isinstance(stamps, str):
        stamps = [stamps]
    if len(stamps) != len(files):
        raise ValueError(f"{folder}: {len(files)} frame files but {len(stamps)} timestamps")
    meta: dict[str, Any] = {"frames": [{"file": f, "utc": u} for f, u in zip(files, stamps)],
                            "camera": camera.to_dict()}
    if truth is not None:
        meta["truth"] = truth
    if extra:
        meta.update(extra)
    path = folder / SEQUENCE_FILE
    write_json(path, meta)
    return path


def frame_filename(i: int) -> str:
    """Canonical frame file name inside a sequence folder."""
    return f"frames/{i:04d}.exr"


def write_sequence(folder: str | os.PathLike, stokes: np.ndarray, utc, camera: FisheyeCamera,
                   truth: dict[str, Any] | None = None, attrs: list[dict[str, Any]] | None = None,
                   masks: np.ndarray | None = None) -> Path:
    """Write a whole sequence folder (frames + ``sequence.json``).

    Frames go to ``frames/NNNN.exr``; an existing ``sequence.json`` is
    removed first and the new one written last, so a folder without it is
    an incomplete sequence, never a wrong one (even when a rewrite is killed).
    """
    folder = Path(folder)
    s = np.asarray(stokes)
    stamps = parse_utc(utc)
    if s.ndim != 4 or len(s) != len(stamps):
        raise ValueError(f"{folder}: need stokes [N, H, W, C] with N = {len(stamps)} timestamps, got {s.shape}")
    try:
        (folder / "frames").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"{folder}: cannot create the sequence folder ({exc.strerror})") from None
    # An older sequence.json here would describe a mix of its frames and these until the new one is written.
    (folder / SEQUENCE_FILE).unlink(missing_ok=True)
    files = []
    for i in range(len(s)):
        name = frame_filename(i)
        a = dict(attrs[i]) if attrs else {}
        a["utc"] = stamps[i]
        write_frame(folder / name, s[i], a, None if masks is None else masks[i])
        files.append(name)
    return write_sequence_json(folder, files, stamps, camera, truth)
