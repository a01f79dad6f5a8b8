"""Small helpers for what polargeo reports: JSON-safe numbers, package versions, progress bars."""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable

__all__ = ["CORE_PACKAGES", "finite_or_none", "package_versions", "rich_progress"]

#: The numerical stack whose versions a result or a bug report records.
CORE_PACKAGES = ("polargeo", "numpy", "scipy", "jax", "optimistix", "mitsuba", "drjit", "astropy", "torch")


def finite_or_none(x: Any, ndigits: int | None = None) -> float | None:
    """``float(x)`` (rounded to ``ndigits`` when given), or None when it is NaN or infinite (JSON has neither)."""
    x = float(x)
    if not math.isfinite(x):
        return None
    return x if ndigits is None else round(x, ndigits)


def package_versions(names: Iterable[str] = CORE_PACKAGES) -> dict[str, str | None]:
    """Installed version of each distribution (None when it is not installed)."""
    import importlib.metadata as md

    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def rich_progress(label: str, *, transient: bool = False, disable: bool = False,
                  stderr: bool = False) -> tuple[Any, Callable[[str, int, int], None]]:
    """A rich progress bar and its ``progress(stage, i, n)`` callback: one task per stage.

    Use the bar as a context manager around the work; the callback marks item
    ``i`` of ``n`` of ``stage`` done.
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   TimeRemainingColumn(), transient=transient, disable=disable,
                   console=Console(stderr=True) if stderr else None)
    tasks: dict[str, Any] = {}

    def progress(stage: str, i: int, n: int) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(f"{label} {stage}".strip(), total=n)
        bar.update(tasks[stage], completed=i + 1, total=n)

    return bar, progress
