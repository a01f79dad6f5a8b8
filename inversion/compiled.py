"""Compiled kernels kept between processes: traced once, serialized with ``jax.export``, reused.

A fresh process that calls a jitted kernel pays three costs before it runs:
tracing the Python (optimistix solvers, vmaps, custom JVPs: seconds), lowering
it to StableHLO, and XLA compilation. JAX's persistent compilation cache
removes only the last. :func:`cached_call` removes the first two as well: the
first call of a kernel for a given configuration and argument signature
exports it (``jax.export.export``: the traced, lowered program), hands the
serialized bytes to a *store*, and runs the exported program; a later process
finds the bytes, deserializes them and runs the same program — whose
compilation the persistent cache then skips. The program run is the one
that was traced, so results are those of the plain ``jax.jit`` call.

:func:`cached_array` keeps a computed constant the same way (the skylight
table of :mod:`inversion.sequence_fit`: seconds of quadrature per process),
as the exact ``.npy`` bytes of the array the computation returned.

This package does no file I/O: the store is installed by the application
(:func:`set_store`, an object with ``get(key) -> bytes | None`` and
``put(key, bytes)``); without one, kernels run as plain ``jax.jit`` calls.
A store for the constants alone (:func:`set_array_store`) keeps them without
serializing kernels: processes that share tables but trace their own programs
(the test suite's workers).

The key of a kernel is a hash of its name, its static configuration (the
``repr`` of hashable dataclasses and options), the argument signature (pytree
structure, shapes, dtypes, weak types), the float64 flag, the versions of
jax, jaxlib, equinox and optimistix, and the source of every module of
:mod:`inversion` and :mod:`physics` (the code a kernel can trace, whether or
not it is loaded yet, so that the key does not depend on import order): any
change to it makes new keys, never a stale program.

References
----------
.. [1] JAX documentation, "Exporting and serializing staged-out computations"
   (``jax.export``), https://docs.jax.dev/en/latest/export/export.html
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import io
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax

_STORE: dict[str, Any] = {"store": None, "arrays": None}
_LOADED: dict[str, Callable] = {}


def set_store(store) -> None:
    """Install (or with None remove) the store of serialized kernels: ``get(key)``, ``put(key, data)``."""
    _STORE["store"] = store
    _LOADED.clear()


def get_store():
    """The installed store, or None."""
    return _STORE["store"]


def set_array_store(store) -> None:
    """Install (or with None remove) a store that :func:`cached_array` uses before the kernels' store."""
    _STORE["arrays"] = store


def _code_version() -> str:
    """Hash of the library versions and of the source of every module of :mod:`inversion` and :mod:`physics`."""
    return _hash_sources(_source_paths())


@functools.lru_cache(maxsize=1)
def _source_paths() -> tuple[Path, ...]:
    # Every file of both packages, not the modules loaded so far: a key must not depend on what the
    # process happened to import before the kernel ran (an import moved earlier re-exported every kernel).
    root = Path(__file__).resolve().parents[1]
    return tuple(sorted(p for pkg in ("inversion", "physics") for p in (root / pkg).rglob("*.py")
                        if "__pycache__" not in p.parts))


@functools.lru_cache(maxsize=8)
def _hash_sources(paths: tuple[Path, ...]) -> str:
    h = hashlib.sha256()
    for pkg in ("jax", "jaxlib", "equinox", "optimistix"):
        try:
            h.update(f"{pkg}={importlib.metadata.version(pkg)};".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{pkg}=?;".encode())
    for path in paths:
        h.update(f"{path.parent.name}/{path.name}".encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _signature(args) -> str:
    leaves, tree = jax.tree.flatten(args)
    avals = []
    for x in leaves:
        a = jax.typeof(x)
        avals.append(f"{a.dtype}{list(a.shape)}{'w' if getattr(a, 'weak_type', False) else ''}")
    return f"{tree}|{','.join(avals)}"


def kernel_key(name: str, static: Any, args) -> str:
    """The store key of kernel ``name`` with static configuration ``static`` called on ``args``."""
    text = "|".join([name, repr(static), _signature(args), f"x64={jax.config.jax_enable_x64}",
                     jax.default_backend(), _code_version()])
    return f"{name}-{hashlib.sha256(text.encode()).hexdigest()[:32]}"


def _shape_structs(args):
    def struct(x):
        a = jax.typeof(x)
        return jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=getattr(a, "weak_type", False))

    return jax.tree.map(struct, args)


def to_device(x, dtype=None):
    """``jnp.asarray(x, dtype)`` of a host array without compiling a program.

    JAX stages a NumPy array given to ``jnp.asarray`` with an eager ``stage``
    operation (and a cast with another): one program per shape, which a fresh
    process compiles or reads back from the compilation cache. ``device_put``
    of the converted array compiles nothing (and, like ``jnp.asarray``, gives
    float32 for float64 input unless float64 is enabled).
    """
    import numpy as np

    return jax.device_put(np.asarray(x, dtype=dtype))


def cached_call(name: str, static: Any, jitted: Callable, *args):
    """``jitted(*args)``, through the store's serialized program when a store is installed.

    Parameters
    ----------
    name : str
        The kernel's name (part of the key; readable in the store).
    static : hashable
        Everything the traced program depends on besides the arguments'
        shapes and dtypes (camera, model, loss, step limits, flags).
    jitted : callable
        A jitted function of ``args`` (pytrees of arrays and Python scalars),
        called as it is when no store is installed.
    """
    store = get_store()
    if store is None:
        return jitted(*args)
    _register_namedtuples(args)
    key = kernel_key(name, static, args)
    fn = _LOADED.get(key)
    if fn is None:
        exp = _load_or_export(store, key, jitted, args)
        if exp is None:                # not exportable: a plain jit call, as without a store
            return jitted(*args)
        fn = _LOADED[key] = jax.jit(exp.call)
    return fn(*args)


def _load_or_export(store, key, jitted, args):
    """The exported program of ``key``: read back from the store, or traced now and stored (None: cannot)."""
    from jax import export

    data = store.get(key)
    if data is not None:
        try:
            return export.deserialize(bytearray(data))
        except Exception:              # a truncated or foreign file: trace again and replace it
            pass
    exp = _export(jitted, args)
    try:
        data = None if exp is None else bytes(exp.serialize())
    except ImportError:                # jax.export serializes with the optional 'flatbuffers' package:
        set_store(None)                # without it, plain jit calls from now on (no second tracing)
        data = None
    if data is None:
        return None
    store.put(key, data)
    return exp


def cached_array(name: str, static: Any, compute: Callable[[], Any]):
    """``numpy.asarray(compute())``, through the store when one is installed (keyed like a kernel).

    Parameters
    ----------
    name : str
        The constant's name (part of the key).
    static : hashable
        Everything the value depends on besides the code, the library
        versions and the float64 flag (which are in the key).
    compute : callable
        Returns the array; called only when the store has no readable copy.

    Returns
    -------
    numpy.ndarray
        Bit-for-bit the array ``compute`` returned (when it was first stored).
    """
    import numpy as np

    store = _STORE["arrays"] if _STORE["arrays"] is not None else get_store()
    if store is None:
        return np.asarray(compute())
    key = kernel_key(f"array-{name}", static, ())
    data = store.get(key)
    if data is not None:
        try:
            return np.load(io.BytesIO(data), allow_pickle=False)
        except Exception:              # a truncated or foreign file: compute again and replace it
            pass
    value = np.asarray(compute())
    buf = io.BytesIO()
    np.save(buf, value, allow_pickle=False)
    store.put(key, buf.getvalue())
    return value


_REGISTERED: set = set()


def _register_namedtuples(args) -> None:
    """Let jax.export serialize the NamedTuple pytrees among ``args`` (e.g. the ephemeris' time terms)."""
    from jax import export

    nodes = jax.tree.leaves(args, is_leaf=lambda x: isinstance(x, tuple) and hasattr(x, "_fields"))
    for cls in {type(x) for x in nodes if isinstance(x, tuple) and hasattr(x, "_fields")} - _REGISTERED:
        export.register_namedtuple_serialization(cls, serialized_name=f"{cls.__module__}.{cls.__qualname__}")
        _REGISTERED.add(cls)


#: LAPACK kernels (QR, SVD, LU, Cholesky, eigen) the solvers' linear algebra lowers to on CPU.
#: jax.export refuses custom calls without a cross-version guarantee; the key pins the versions,
#: so these are allowed. Targets found in a refusal are added (at most a few retries).
_CUSTOM_CALLS = {f"lapack_{t}{op}_ffi" for t in "sdcz"
                 for op in ("ormqr", "orgqr", "geqrf", "geqp3", "gesdd", "gesvd", "getrf", "potrf", "syevd",
                            "heevd", "gees", "geev", "gehrd", "sytrd", "trsm")}


def _export(jitted, args):
    from jax import export

    traceable = jitted if hasattr(jitted, "trace") else jax.jit(jitted)
    structs = _shape_structs(args)
    for _ in range(4):
        checks = [export.DisabledSafetyCheck.custom_call(t) for t in sorted(_CUSTOM_CALLS)]
        try:
            return export.export(traceable, disabled_checks=checks)(*structs)
        except ValueError as exc:
            found = set(re.findall(r"custom_call @(\w+)", str(exc))) - _CUSTOM_CALLS
            if not found:
                return None
            _CUSTOM_CALLS.update(found)
    return None


__all__ = ["cached_array", "cached_call", "get_store", "kernel_key", "set_array_store", "set_store"]
