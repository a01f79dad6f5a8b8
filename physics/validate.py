"""Input checks shared by the physics functions.

Checks run only on concrete values: under ``jax.jit``/``vmap``/``grad`` the
inputs are tracers and the checks are skipped (the caller validated them
before tracing). This keeps bad input a clear ``ValueError`` at the public
interface without costing anything inside compiled kernels.
"""

from __future__ import annotations

import jax
import numpy as np


def is_traced(*xs) -> bool:
    """True when any argument is a JAX tracer (inside jit/vmap/grad)."""
    return any(isinstance(x, jax.core.Tracer) for x in xs)


def _concrete(x) -> np.ndarray | None:
    if is_traced(x):
        return None
    return np.asarray(x)


def require_finite(name: str, x) -> None:
    """Raise ``ValueError`` if ``x`` holds NaN or infinity."""
    a = _concrete(x)
    if a is not None and a.size and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (got NaN or infinity)")


def require_range(name: str, x, lo: float | None = None, hi: float | None = None,
                  *, lo_open: bool = False, hi_open: bool = False, unit: str = "") -> None:
    """Raise ``ValueError`` unless every value of ``x`` lies in the given interval.

    NaN is rejected as well (it lies in no interval).
    """
    a = _concrete(x)
    if a is None or a.size == 0:
        return
    require_finite(name, a)
    if lo is not None and (np.any(a <= lo) if lo_open else np.any(a < lo)):
        op = ">" if lo_open else ">="
        raise ValueError(f"{name} must be {op} {lo}{unit} (got min {a.min():g}{unit})")
    if hi is not None and (np.any(a >= hi) if hi_open else np.any(a > hi)):
        op = "<" if hi_open else "<="
        raise ValueError(f"{name} must be {op} {hi}{unit} (got max {a.max():g}{unit})")


def require_positive(name: str, x) -> None:
    """Raise ``ValueError`` unless ``x`` is finite and > 0."""
    require_range(name, x, 0.0, None, lo_open=True)


def require_broadcastable(**arrays) -> tuple[int, ...]:
    """Return the broadcast shape of the named arrays or raise a ``ValueError`` naming them."""
    shapes = {k: np.shape(v) for k, v in arrays.items()}
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        desc = ", ".join(f"{k} {s}" for k, s in shapes.items())
        raise ValueError(f"shapes do not broadcast: {desc}") from None
