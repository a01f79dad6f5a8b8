"""The monotone branch of the analytic fit: where a correction curve can exist.

At a low sun the single-scattering fit of a multiply-scattering frame folds
back: as the true elevation drops below a few degrees above ten, the fitted
one *rises* again. A correction e_true = f(e_fit) exists only on the branch
where the fitted elevation increases with the true one, so training pairs
below each water's fold are left out of the fit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fold_elevation", "on_branch"]


def fold_elevation(true_deg, fitted_deg, water) -> dict[str, float]:
    """Per water, the true elevation [°] below which the fitted elevation stops following it.

    The fold is the training elevation with the smallest mean fitted
    elevation (non-finite fits ignored).

    Parameters
    ----------
    true_deg, fitted_deg : array_like [N]
        True and fitted sun elevations of the training pairs [°].
    water : array_like of str [N]
        Water type of each pair.

    Returns
    -------
    dict
        Water name -> fold elevation [°].
    """
    true_deg, fitted_deg, water = np.asarray(true_deg), np.asarray(fitted_deg), np.asarray(water)
    out = {}
    for w in np.unique(water):
        sel = (water == w) & np.isfinite(fitted_deg)
        grid = np.unique(true_deg[sel])
        means = np.array([np.mean(fitted_deg[sel & (true_deg == g)]) for g in grid])
        out[str(w)] = float(grid[int(np.argmin(means))])
    return out


def on_branch(pairs: dict[str, np.ndarray], fold: dict[str, float] | None = None) -> np.ndarray:
    """Usable training pairs on the monotone branch (true elevation ≥ its water's fold) [N] bool.

    ``pairs`` holds arrays ``true``, ``fitted``, ``water`` and ``used`` [N];
    ``fold`` defaults to :func:`fold_elevation` of those pairs.
    """
    fold = fold or fold_elevation(pairs["true"], pairs["fitted"], pairs["water"])
    lo = np.array([fold.get(str(w), 0.0) for w in pairs["water"]])
    return pairs["used"] & (pairs["true"] >= lo)
