"""Polarization frames on disk: one OpenEXR file per frame.

A frame is an OpenEXR file with float channels ``S0, S1, S2`` (optionally
``S3``) in the project's image-frame convention (docs/design.md), or four
analyzer channels ``I0, I45, I90, I135``; an optional ``mask`` channel marks
usable pixels (1) and saturated or occluded ones (0). Header attributes
carry what is known: ``utc`` (ISO 8601 with a zone, stored as ``...Z``),
``sun_elevation_deg``, ``sun_azimuth_deg``, ``heading_deg``, ``lat``,
``lon``, ``water``, ``renderer``. The truth-bearing ones
(:data:`TRUTH_ATTRIBUTES`) are for evaluation only; an estimator never
reads them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from formats.atomic import atomic_path
from formats.errors import InputError, MissingFileError
from physics.utc import format_utc, parse_utc

__all__ = ["ANALYZER_CHANNELS", "STOKES_CHANNELS", "TRUTH_ATTRIBUTES", "Frame", "read_frame", "write_frame"]

STOKES_CHANNELS = ("S0", "S1", "S2", "S3")
ANALYZER_CHANNELS = ("I0", "I45", "I90", "I135")
#: Header attributes that only evaluation may read: an estimator never uses them.
TRUTH_ATTRIBUTES = ("sun_elevation_deg", "sun_azimuth_deg", "heading_deg", "lat", "lon", "water")
# EXR header fields that describe the file, not the frame.
_STRUCTURAL = {"channels", "compression", "dataWindow", "displayWindow", "lineOrder", "pixelAspectRatio",
               "screenWindowCenter", "screenWindowWidth", "type"}


@dataclasses.dataclass
class Frame:
    """One polarization frame in memory.

    Attributes
    ----------
    stokes : numpy.ndarray, float32 [H, W, 3 or 4]
        (S0, S1, S2[, S3]) in the image frame (docs/design.md).
    attrs : dict
        Header attributes (``utc`` as an ISO string, floats, strings).
    mask : numpy.ndarray of bool [H, W] or None
        True where the pixel is usable; None when the file carries no mask.
    path : Path or None
        Where it was read from.
    """

    stokes: np.ndarray
    attrs: dict[str, Any] = dataclasses.field(default_factory=dict)
    mask: np.ndarray | None = None
    path: Path | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.stokes.shape[:2]

    @property
    def utc(self) -> np.datetime64 | None:
        u = self.attrs.get("utc")
        return None if u is None else parse_utc(u)[()]

    def without_truth(self) -> "Frame":
        """A copy with the truth-bearing header attributes removed (what an estimator may see)."""
        attrs = {k: v for k, v in self.attrs.items() if k not in TRUTH_ATTRIBUTES}
        return dataclasses.replace(self, attrs=attrs)


def _header_value(v: Any) -> Any:
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    if isinstance(v, np.datetime64):
        return format_utc(v)
    return str(v)


def write_frame(path: str | os.PathLike, stokes: np.ndarray, attrs: dict[str, Any] | None = None,
                mask: np.ndarray | None = None) -> Path:
    """Write a Stokes frame as OpenEXR (float32, ZIP compression), atomically.

    Parameters
    ----------
    path : path-like
        Destination ``.exr``.
    stokes : array [H, W, 3 or 4]
        (S0, S1, S2[, S3]) in the image frame.
    attrs : dict, optional
        Header attributes; ``utc`` is validated (a zone is required) and
        normalised to ``...Z``. ``None`` values are skipped.
    mask : bool array [H, W], optional
        Usable-pixel mask, stored as a float channel ``mask``.
    """
    import OpenEXR

    path = Path(path)
    s = np.asarray(stokes, dtype=np.float32)
    if s.ndim != 3 or s.shape[-1] not in (3, 4):
        raise ValueError(f"{path}: Stokes array must be [H, W, 3 or 4], got shape {s.shape}")
    header: dict[str, Any] = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for k, v in (attrs or {}).items():
        if v is None:
            continue
        if k == "utc":
            v = format_utc(parse_utc(v))
        header[k] = _header_value(v)
    channels = {name: np.ascontiguousarray(s[..., i]) for i, name in enumerate(STOKES_CHANNELS[: s.shape[-1]])}
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != s.shape[:2]:
            raise ValueError(f"{path}: mask shape {m.shape} does not match the frame {s.shape[:2]}")
        channels["mask"] = m.astype(np.float32)
    with atomic_path(path, suffix=".exr") as tmp:
        # OpenEXR.File mutates the dicts it is given: pass copies.
        try:
            with _c_stderr_captured():
                OpenEXR.File(dict(header), dict(channels)).write(str(tmp))
        except OSError:
            raise
        except Exception as exc:   # the binding raises bare exceptions when a write fails (full disk)
            raise OSError(errno.EIO, f"{path}: cannot write the frame ({exc}); free some space or choose "
                          "another output path") from None
    return path


@contextlib.contextmanager
def _c_stderr_captured():
    """Capture what the OpenEXR C library prints on file descriptor 2 (it reports corrupt files there).

    Yields a list that holds the captured text's lines after the block.
    """
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:            # no usable fd 2 (embedded interpreters): nothing to capture
        yield lines
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(ln.strip() for ln in tmp.read().decode("utf-8", "replace").splitlines() if ln.strip())


def read_frame(path: str | os.PathLike) -> Frame:
    """Read a frame written by :func:`write_frame` (or any EXR with S* or I* channels).

    Frames holding analyzer channels ``I0, I45, I90, I135`` are converted to
    Stokes with :func:`physics.stokes.stokes_from_analyzers`.

    Raises
    ------
    MissingFileError
        No such file.
    InputError
        Not a readable OpenEXR file, no usable channels, or a bad ``utc``.
    """
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, "frame file not found", "check the path or re-render the sequence")
    if path.stat().st_size == 0:
        raise InputError(path, "empty file, not a readable OpenEXR frame", "re-render or re-ingest it")
    try:
        with _c_stderr_captured() as said:
            f = OpenEXR.File(str(path))
            header = f.header()
            chans = {k: np.asarray(v.pixels, dtype=np.float32) for k, v in f.channels().items()}
    except Exception as exc:  # the binding raises bare exceptions on corrupt files
        why = next((ln.split(": ", 1)[-1] for ln in said if "EXR_ERR" in ln), str(exc))
        raise InputError(path, f"not a readable OpenEXR file, truncated or corrupt ({why})",
                         "re-render or re-ingest it") from None
    if all(c in chans for c in STOKES_CHANNELS[:3]):
        names = [c for c in STOKES_CHANNELS if c in chans]
        stokes = np.stack([chans[c] for c in names], axis=-1)
    elif all(c in chans for c in ANALYZER_CHANNELS):
        from physics.stokes import stokes_from_analyzers

        stokes = np.asarray(stokes_from_analyzers(*(chans[c] for c in ANALYZER_CHANNELS)), dtype=np.float32)
    else:
        analyzers = not any(c in chans for c in STOKES_CHANNELS) and any(c in chans for c in ANALYZER_CHANNELS)
        missing = [c for c in (ANALYZER_CHANNELS if analyzers else STOKES_CHANNELS[:3]) if c not in chans]
        raise InputError(path, f"missing channel {', '.join(missing)} (has {', '.join(sorted(chans)) or 'none'}); "
                         "a frame needs S0,S1,S2 or I0,I45,I90,I135", "re-render or re-ingest it")
    attrs = {k: v for k, v in header.items() if k not in _STRUCTURAL}
    if "utc" in attrs:
        try:
            parse_utc(attrs["utc"])
        except ValueError as exc:
            raise InputError(path, f"header 'utc': {exc}") from None
    mask = chans["mask"] > 0.5 if "mask" in chans else None
    return Frame(stokes=stokes, attrs=attrs, mask=mask, path=path)
