"""The project's typed input errors and the one "read a file or fail clearly" helper.

Bad input is reported as one line that names the file or argument, the
problem and the fix. :class:`InputError` carries those three parts; the
command line prints ``str(error)`` and exits with status 2. Anything else
that escapes a command is a bug in the program, not in the input.
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Any

__all__ = ["InputError", "MissingFileError", "read_input", "read_json", "read_toml"]


class InputError(ValueError):
    """Bad input: a file or argument the user can fix.

    Parameters
    ----------
    where : str or path-like
        The file or argument at fault (printed first).
    problem : str
        What is wrong with it.
    fix : str, optional
        What to do about it (appended after a semicolon).
    """

    def __init__(self, where: str | os.PathLike, problem: str, fix: str | None = None):
        self.where = str(where)
        self.problem = problem
        self.fix = fix
        super().__init__(f"{self.where}: {problem}" + (f"; {fix}" if fix else ""))


class MissingFileError(InputError, FileNotFoundError):
    """An input file that does not exist (also a :class:`FileNotFoundError`)."""


def read_input(path: str | os.PathLike, what: str = "file", binary: bool = False) -> str | bytes:
    """Read a whole input file or raise a one-line :class:`InputError`.

    Parameters
    ----------
    path : path-like
        The file to read.
    what : str
        What the file is, for the message (e.g. ``"calibration file"``).
    binary : bool
        Return bytes instead of UTF-8 text.

    Raises
    ------
    MissingFileError
        The file does not exist.
    InputError
        It cannot be read, or (text mode) is not UTF-8 text.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, f"{what} not found", "check the path")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read the {what} ({exc.strerror})") from None
    if binary:
        return data
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(path, f"not a text file; a {what} is UTF-8 text") from None


def read_json(path: str | os.PathLike, what: str = "JSON file") -> Any:
    """Parse a JSON input file; errors name the file and the line."""
    text = read_input(path, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"invalid JSON ({exc.msg} at line {exc.lineno})", f"fix the {what}") from None


def read_toml(path: str | os.PathLike, what: str = "TOML file") -> dict[str, Any]:
    """Parse a TOML input file; errors name the file."""
    text = read_input(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"invalid TOML ({exc})", f"fix the {what}") from None
