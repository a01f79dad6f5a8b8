"""Mitsuba 3 start-up: find LLVM, pick the polarized variant, register our plugins.

The pip wheels of drjit/mitsuba carry no LLVM; the JIT (``llvm_*``) variants
load a system ``libLLVM`` at import time (docs/design.md, "Facts verified on this
platform"): Debian's ``libllvm19`` works, LLVM 15 crashes in code generation
and LLVM 14 is refused. So this module must run *before* drjit is imported:
it points ``DRJIT_LIBLLVM_PATH`` at LLVM 19 when the variable is unset and the
library is where Debian puts it, then checks what drjit found.

Variant: ``cuda_ad_mono_polarized`` when drjit sees a CUDA device, otherwise
``llvm_ad_mono_polarized``; ``POLARGEO_MITSUBA_VARIANT`` overrides (any
``*_polarized`` variant; ``scalar_mono_polarized`` runs without LLVM but is
~100x slower with Python plugins).
"""

from __future__ import annotations

import os
import sys

#: Where Debian/Ubuntu's ``libllvm19`` package installs the shared library.
DEFAULT_LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"
#: drjit needs ≥ 15 (opaque pointers); 15 crashes in code generation here, so ask for 16+.
MIN_LLVM_MAJOR = 16
LLVM_FIX = (f"run `sudo apt-get install libllvm19` and "
            f"`export DRJIT_LIBLLVM_PATH={DEFAULT_LIBLLVM}`")

_state: dict[str, str] = {}


def _prepare_environment() -> None:
    """Point drjit at LLVM 19 if nobody chose a library (must precede ``import drjit``)."""
    if "drjit" in sys.modules:
        return
    if not os.environ.get("DRJIT_LIBLLVM_PATH") and os.path.exists(DEFAULT_LIBLLVM):
        os.environ["DRJIT_LIBLLVM_PATH"] = DEFAULT_LIBLLVM


def llvm_version() -> tuple[int, int, int] | None:
    """The LLVM version drjit loaded, or None when its LLVM backend is inactive."""
    _prepare_environment()
    import drjit as dr

    if not dr.has_backend(dr.JitBackend.LLVM):
        return None
    v = tuple(int(x) for x in dr.detail.llvm_version())
    return None if v[0] < 0 else v  # type: ignore[return-value]


def check_llvm() -> tuple[int, int, int]:
    """Return the LLVM version or raise ``OSError`` saying how to install a good one."""
    v = llvm_version()
    path = os.environ.get("DRJIT_LIBLLVM_PATH") or "(unset)"
    if v is None:
        raise OSError(f"Mitsuba's LLVM backend found no usable libLLVM (DRJIT_LIBLLVM_PATH={path}); "
                      f"{LLVM_FIX}")
    if v[0] < MIN_LLVM_MAJOR:
        raise OSError(f"libLLVM {v[0]}.{v[1]} at DRJIT_LIBLLVM_PATH={path} is too old or crashes Mitsuba "
                      f"(need LLVM >= {MIN_LLVM_MAJOR}, 19 tested); {LLVM_FIX}")
    return v


def choose_variant() -> str:
    """The Mitsuba variant to use: env override, else CUDA if present, else LLVM."""
    _prepare_environment()
    forced = os.environ.get("POLARGEO_MITSUBA_VARIANT")
    if forced:
        if not forced.endswith("_polarized"):
            raise ValueError(f"POLARGEO_MITSUBA_VARIANT={forced!r}: a polarized variant is required "
                             "(e.g. llvm_ad_mono_polarized)")
        return forced
    import drjit as dr

    if dr.has_backend(dr.JitBackend.CUDA):
        return "cuda_ad_mono_polarized"
    return "llvm_ad_mono_polarized"


def setup_mitsuba(variant: str | None = None) -> str:
    """Select the polarized variant (checking LLVM) and register the project's plugins.

    Idempotent; returns the active variant name. Raises ``OSError`` with the
    fix when LLVM is missing or too old, ``ValueError`` for a non-polarized
    variant.
    """
    variant = variant or choose_variant()
    if _state.get("variant") == variant:
        return variant
    if not variant.endswith("_polarized"):
        raise ValueError(f"variant {variant!r} is not polarized; use e.g. llvm_ad_mono_polarized")
    if variant.startswith("llvm_"):
        check_llvm()
    import mitsuba as mi

    if variant not in mi.variants():
        raise ValueError(f"Mitsuba variant {variant!r} is not built into this wheel "
                         f"(available: {', '.join(mi.variants())})")
    try:
        mi.set_variant(variant)
    except ImportError as exc:  # drjit raises ImportError when a backend is inactive
        raise OSError(f"cannot start Mitsuba variant {variant}: {exc}; {LLVM_FIX}") from None
    # Monochrome films warn that they switch to luminance; that is what we want.
    mi.set_log_level(mi.LogLevel.Error)
    from render.plugins import register_all

    register_all()
    _state["variant"] = variant
    return variant


_prepare_environment()
