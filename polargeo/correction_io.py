"""The mismatch-correction file: a :class:`inversion.MismatchCorrection` as JSON on disk.

:mod:`inversion` never touches files; this is where its correction is
written (atomically) and read back (with one-line errors naming the file).
"""

from __future__ import annotations

import os
from pathlib import Path

from formats import InputError, read_json, write_json
from inversion import MismatchCorrection

__all__ = ["load_correction", "save_correction"]


def save_correction(corr: MismatchCorrection, path: str | os.PathLike) -> Path:
    """Write the correction as JSON atomically; returns ``path``."""
    return write_json(path, corr.to_dict())


def load_correction(path: str | os.PathLike) -> MismatchCorrection:
    """Read a correction file written by :func:`save_correction`.

    Raises
    ------
    MissingFileError
        No such file.
    InputError
        Not JSON, another format, or a malformed correction.
    """
    path = Path(str(path))
    d = read_json(path, "correction file")
    try:
        return MismatchCorrection.from_dict(d)
    except (KeyError, TypeError) as exc:
        raise InputError(path, f"malformed correction file (missing {exc})", "re-fit it with polargeo fit") from None
    except ValueError as exc:
        raise InputError(path, str(exc), "pass a file written by polargeo fit --train-correction") from None
