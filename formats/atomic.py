"""Atomic writes: a reader never sees a half-written file.

Every output goes to a temporary file in the destination folder and is
renamed onto its name only once complete (``os.replace`` is atomic within
one file system). The result gets the permissions a plain ``open()`` would
give it.
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

__all__ = ["atomic_path", "check_output_file", "check_output_folder", "pid_alive", "write_bytes", "write_json",
           "write_text"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (a writer whose temporaries must be left alone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:      # another user's live process
        return True
    return True


def _remove_stale(folder: Path, name: str) -> None:
    """Remove temporaries of ``name`` left by killed writers (``.NAME.PID-*``, the PID no longer running)."""
    head = f".{name}."
    for p in folder.glob(glob.escape(head) + "*"):
        pid = p.name[len(head):].split("-", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not pid_alive(int(pid)) and p.is_file():
            with contextlib.suppress(OSError):
                p.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On an exception inside the block the temporary file is removed and
    ``path`` is left as it was.

    Raises
    ------
    OSError
        The destination folder does not exist or cannot be written; the
        message names the folder.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OSError(f"{folder}: output folder does not exist; create it first")
    _remove_stale(folder, path.name)
    try:
        # The PID in the name lets a later writer of the same file tell a killed run's leftover from a live one.
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}-", suffix=suffix or path.suffix, dir=folder)
    except OSError as exc:
        raise OSError(f"{folder}: cannot write here ({exc.strerror}); choose another output path") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        try:
            yield tmp
            # mkstemp creates 0600 files; give the result the permissions a plain open() would.
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        except OSError as exc:
            if exc.errno is None:
                raise
            # A full disk or a file-size limit: name the output, not the temporary.
            raise OSError(exc.errno, f"{path}: cannot write ({exc.strerror}); free some space or choose "
                          "another output path") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def _probe_writable(folder: Path, where: str) -> None:
    """Create and remove a file in ``folder``: the only test that holds for every user and file system."""
    from formats.errors import InputError

    try:
        fd, tmp = tempfile.mkstemp(prefix=".polargeo-probe-", dir=folder)
    except OSError as exc:
        raise InputError(where, f"cannot write in {folder} ({exc.strerror})", "choose another output path") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path: str | os.PathLike, option: str = "--out") -> Path:
    """Check, before any work, that an output file can be written; returns it as a Path.

    Raises
    ------
    formats.InputError
        Its folder does not exist or cannot be written, or ``path`` is a folder.
    """
    from formats.errors import InputError

    path = Path(path)
    where = f"{option} {path}"
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError(where, "is a folder", "give a file name inside it")
    if not folder.is_dir():
        raise InputError(where, f"output folder does not exist ({folder})", "create it first")
    _probe_writable(folder, where)
    return path


def check_output_folder(path: str | os.PathLike, option: str = "--out") -> Path:
    """Check, before any work, that an output folder can be created (or written, if it exists)."""
    from formats.errors import InputError

    path = Path(path)
    where = f"{option} {path}"
    if path.exists() and not path.is_dir():
        raise InputError(where, "exists and is not a folder", "choose another output path")
    base = path
    while not base.exists():
        if base.parent == base:
            break
        base = base.parent
    if not base.is_dir():
        raise InputError(where, f"{base} is not a folder", "choose another output path")
    _probe_writable(base, where)
    return path


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write a binary file atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write a UTF-8 text file atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (one trailing newline) atomically; returns ``path``."""
    return write_text(path, json.dumps(obj, indent=1) + "\n")
