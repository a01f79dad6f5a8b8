"""Import a script of the checkout (scripts/, bench/) as a module, for tests of its functions."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_script(relpath: str):
    """The module of ``ROOT/relpath`` (e.g. ``"scripts/error_drivers.py"``), executed once per call.

    A script that changes ``sys.path`` when imported is refused (the path is
    restored first): replacing ``sys.path[0]`` in a test process removes the
    tests' folder from it, and every later spawned worker (DataLoader, DDP)
    that unpickles a test's function then fails to import its module.
    """
    path = ROOT / relpath
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    before = list(sys.path)
    spec.loader.exec_module(mod)
    if sys.path != before:
        sys.path[:] = before
        raise AssertionError(f"{relpath} changes sys.path when imported; do that under `if __name__ == '__main__':`")
    return mod
