"""Frame timestamps: a CSV (file, ISO 8601 with a zone), EXIF/TIFF ``DateTime``
plus an explicit UTC offset, or a strftime-like pattern in the file names.

A time without a zone is never guessed: local times need ``utc_offset``.
"""

from __future__ import annotations

import csv
import datetime as _dt
import os
import re
from pathlib import Path
from typing import Sequence

import numpy as np

from physics.utc import parse_utc
from camera.files import IMAGE_SUFFIXES, RawFrame, read_image_datetime


def parse_utc_offset(text: str) -> _dt.timezone:
    """Parse a UTC offset: ``Z``, ``UTC``, ``+02:00``, ``-0530``, ``+2``."""
    s = str(text).strip()
    if s.upper() in ("Z", "UTC", "+00:00", "-00:00"):
        return _dt.timezone.utc
    m = re.fullmatch(r"([+-])(\d{1,2})(?::?(\d{2}))?", s)
    if not m:
        raise ValueError(f"UTC offset {text!r} not understood: use e.g. +02:00, -05:30 or Z")
    sign = 1 if m[1] == "+" else -1
    hours, minutes = int(m[2]), int(m[3] or 0)
    if hours > 14 or minutes >= 60:
        raise ValueError(f"UTC offset {text!r} out of range (−14:00 … +14:00)")
    return _dt.timezone(sign * _dt.timedelta(hours=hours, minutes=minutes))


def _local_to_utc(naive: _dt.datetime, tz: _dt.timezone) -> np.datetime64:
    return parse_utc(naive.replace(tzinfo=tz))[()]


_STRFTIME_REGEX = {"Y": r"\d{4}", "m": r"\d{2}", "d": r"\d{2}", "H": r"\d{2}", "M": r"\d{2}",
                   "S": r"\d{2}", "f": r"\d{1,6}", "j": r"\d{3}", "y": r"\d{2}",
                   "z": r"(?:[+-]\d{2}:?\d{2}|Z)", "%": "%"}


def _pattern_regex(pattern: str) -> re.Pattern:
    out, i = [], 0
    while i < len(pattern):
        ch = pattern[i]
        if ch == "%" and i + 1 < len(pattern):
            code = pattern[i + 1]
            if code not in _STRFTIME_REGEX:
                raise ValueError(f"--name-pattern {pattern!r}: %{code} not supported "
                                 f"(use %Y %m %d %H %M %S %f %j %y %z)")
            out.append(_STRFTIME_REGEX[code])
            i += 2
        else:
            out.append(re.escape(ch))
            i += 1
    return re.compile("".join(out))


def timestamp_from_name(name: str, pattern: str, utc_offset: str | None = None) -> np.datetime64:
    """UTC time from a file name with a ``strftime`` pattern (searched in the name's stem).

    Parameters
    ----------
    name : str
        File name or frame key; the suffix is ignored.
    pattern : str
        e.g. ``"%Y%m%d_%H%M%S"``; may contain ``%z`` (then no offset is needed).
    utc_offset : str, optional
        Zone of the stamp when the pattern has no ``%z`` (e.g. ``"+02:00"``,
        ``"Z"``). Without either the stamp is zone-less: an error.
    """
    stem = Path(name).stem if Path(name).suffix.lower() in IMAGE_SUFFIXES else name
    m = _pattern_regex(pattern).search(stem)
    if not m:
        raise ValueError(f"{name}: file name does not match --name-pattern {pattern!r}")
    text = m.group(0)
    fmt = pattern
    if "%z" in pattern and text.endswith("Z"):
        text, fmt = text[:-1] + "+0000", pattern
    try:
        d = _dt.datetime.strptime(text, fmt)
    except ValueError as exc:
        raise ValueError(f"{name}: {text!r} does not parse with --name-pattern {pattern!r} ({exc})") from None
    if d.tzinfo is None:
        if utc_offset is None:
            raise ValueError(f"{name}: the time in the file name has no zone; pass --utc-offset "
                             "(e.g. +02:00, or Z for UTC) or put %z in --name-pattern")
        return _local_to_utc(d, parse_utc_offset(utc_offset))
    return parse_utc(d)[()]


def timestamp_from_exif(path: str | os.PathLike, utc_offset: str | None) -> np.datetime64:
    """UTC time from EXIF DateTimeOriginal / TIFF DateTime (local camera time) plus an explicit offset."""
    text = read_image_datetime(path)
    if text is None:
        raise ValueError(f"{path}: no EXIF/TIFF DateTime in the file; give --timestamps CSV or --name-pattern")
    if utc_offset is None:
        raise ValueError(f"{path}: EXIF/TIFF DateTime {text!r} has no zone; pass --utc-offset (e.g. +02:00, Z)")
    try:
        fmt = "%Y:%m:%d %H:%M:%S.%f" if "." in text else "%Y:%m:%d %H:%M:%S"
        d = _dt.datetime.strptime(text, fmt)
    except ValueError:
        raise ValueError(f"{path}: EXIF/TIFF DateTime {text!r} is not 'YYYY:MM:DD HH:MM:SS'") from None
    return _local_to_utc(d, parse_utc_offset(utc_offset))


def timestamps_from_csv(csv_path: str | os.PathLike, frames: Sequence[RawFrame]) -> np.ndarray:
    """UTC times of ``frames`` from a CSV of ``file, utc`` rows (a header row is optional).

    ``file`` is a file name (directories are ignored) or, for four-file
    frames, the frame's stem or its 0° file. ``utc`` is ISO 8601 with a zone.
    Every frame needs exactly one row and every row must name a frame.
    """
    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise OSError(f"{csv_path}: timestamp CSV not found")
    lookup: dict[str, int] = {}
    for i, f in enumerate(frames):
        lookup[f.key] = i
        lookup[f.paths[0].name] = i
    found: dict[int, tuple[np.datetime64, int]] = {}
    try:
        csv_path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ValueError(f"{csv_path}: not UTF-8 text; save the timestamp CSV as UTF-8 (Excel: 'CSV UTF-8')") from None
    except OSError as exc:
        raise OSError(f"{csv_path}: cannot read the timestamp CSV ({exc.strerror})") from None
    # utf-8-sig: Excel's "CSV UTF-8" starts with a byte-order mark; plain UTF-8 reads the same.
    with csv_path.open(newline="", encoding="utf-8-sig", errors="strict") as fh:
        for lineno, row in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in row]
            if not cells or not any(cells) or cells[0].startswith("#"):
                continue
            if lineno == 1 and cells[0].lower() in ("file", "filename", "name") :
                continue
            if len(cells) < 2 or not cells[1]:
                raise ValueError(f"{csv_path} line {lineno}: need 'file, utc' (got {','.join(row)!r})")
            name = Path(cells[0]).name
            if name not in lookup:
                raise ValueError(f"{csv_path} line {lineno}: {cells[0]!r} is not one of the raw frames "
                                 f"({len(frames)} in {frames[0].paths[0].parent})")
            i = lookup[name]
            if i in found:
                raise ValueError(f"{csv_path} line {lineno}: second timestamp for {frames[i].key!r} "
                                 f"(first on line {found[i][1]})")
            try:
                t = parse_utc(cells[1])[()]
            except ValueError as exc:
                raise ValueError(f"{csv_path} line {lineno} ({name}): {exc}") from None
            found[i] = (t, lineno)
    missing = [f for i, f in enumerate(frames) if i not in found]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise ValueError(f"{missing[0].name}: no timestamp in {csv_path}{more}; add a 'file, utc' row for each frame")
    return np.array([found[i][0] for i in range(len(frames))], dtype="datetime64[ns]")


def frame_timestamps(frames: Sequence[RawFrame], *, csv_path: str | os.PathLike | None = None,
                     name_pattern: str | None = None, utc_offset: str | None = None) -> np.ndarray:
    """UTC time of every frame, from exactly one source.

    ``csv_path`` → :func:`timestamps_from_csv`; else ``name_pattern`` →
    :func:`timestamp_from_name`; else ``utc_offset`` alone →
    :func:`timestamp_from_exif`. None of them is an error: ingest never
    guesses a time.
    """
    if csv_path is not None and name_pattern is not None:
        raise ValueError("give one timestamp source: --timestamps CSV or --name-pattern, not both")
    if csv_path is not None:
        return timestamps_from_csv(csv_path, frames)
    if name_pattern is not None:
        return np.array([timestamp_from_name(f.key, name_pattern, utc_offset) for f in frames],
                        dtype="datetime64[ns]")
    if utc_offset is not None:
        return np.array([timestamp_from_exif(f.paths[0], utc_offset) for f in frames], dtype="datetime64[ns]")
    raise ValueError("no timestamps: give --timestamps times.csv (file, UTC with zone), --name-pattern "
                     "(e.g. '%Y%m%d_%H%M%S' with --utc-offset), or --utc-offset alone to use EXIF/TIFF DateTime")
