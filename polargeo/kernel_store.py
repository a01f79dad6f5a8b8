"""The on-disk store of serialized kernels (:mod:`inversion.compiled`), beside JAX's compilation cache.

``polargeo locate`` and ``polargeo fit`` install it when JAX's persistent
compilation cache is configured (the command line sets it up:
``JAX_COMPILATION_CACHE_DIR`` or ``~/.cache/polargeo/jax``); the kernels'
traced programs then live in ``<cache>/polargeo-kernels/`` and a second call
skips tracing and, through the compilation cache, compilation. Each file is
written atomically; an unreadable one is traced again and replaced.
"""

from __future__ import annotations

import os
from pathlib import Path


class KernelStore:
    """Serialized kernels as files ``<folder>/<key>.jaxexport``."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)

    def get(self, key: str) -> bytes | None:
        try:
            return (self.folder / f"{key}.jaxexport").read_bytes()
        except OSError:
            return None

    def put(self, key: str, data: bytes) -> None:
        from formats.atomic import write_bytes

        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            write_bytes(self.folder / f"{key}.jaxexport", data)
        except OSError:
            pass                   # a read-only cache costs speed, never the answer


def use_compilation_cache_folder() -> Path | None:
    """Install the kernel store under JAX's configured compilation cache; returns its folder (None: no cache).

    Small compilations (each eager operation is one) are cached too unless
    ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` says otherwise: a warm
    call then compiles nothing.
    """
    import jax

    from inversion.compiled import set_store

    base = jax.config.jax_compilation_cache_dir
    if not base:
        return None
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    folder = Path(base) / "polargeo-kernels"
    set_store(KernelStore(folder))
    return folder


__all__ = ["KernelStore", "use_compilation_cache_folder"]
