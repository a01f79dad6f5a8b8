"""Choosing the constants of the calibrated ellipse on development sequences.

:mod:`inversion.ellipse_calibration` applies a floor s [km] and two
Mahalanobis radii r₁, r₂ per group of the model-mismatch flag; this module
chooses them from development sequences whose truth is known.

For each candidate floor on a fixed grid the conformity scores (the truth's
Mahalanobis radius under b·JΣJᵀ + s²·I) give split-conformal radii at the
two coverage levels ([1]_, [2]_); the floor kept is the one whose 2σ
ellipses have the smallest mean log area, the efficiency criterion of
conformal prediction ([2]_ §1), the geometric mean so that a few huge
ellipses do not dominate. For a well-calibrated Gaussian estimator the floor
stays near 0 and the radii near 1 and 2 (tested).

The groups are the estimates flagged ``model_mismatch`` and the rest, each
chosen on its own development sequences (a Mondrian conformal predictor,
[1]_ ch. 4); with under :data:`~inversion.ellipse_calibration.MIN_GROUP` in
either group one set serves both. The groups are chosen by the hard flag;
the blend near the flag's thresholds is applied afterwards by
:func:`inversion.ellipse_calibration.calibrate_geolocation`.

References
----------
.. [1] Vovk, V., Gammerman, A. & Shafer, G., *Algorithmic Learning in a
   Random World*, Springer (2005), ch. 2 and 4 (inductive and Mondrian conformal prediction).
.. [2] Angelopoulos, A. N. & Bates, S., "A Gentle Introduction to Conformal
   Prediction and Distribution-Free Uncertainty Quantification",
   arXiv:2107.07511 (2021), §1-2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from inversion.ellipse_calibration import (COVERAGE_LEVELS, MIN_GROUP, EllipseCalibration, _mismatch,
                                           _radii_and_logdet, _solver_km2, residual_lag1)
from inversion.geolocation_result import Geolocation

__all__ = ["FLOOR_GRID_KM", "choose_calibration", "choose_pooled", "conformal_quantile"]

#: Candidate model-mismatch floors s [km] searched by :func:`choose_calibration`.
FLOOR_GRID_KM = tuple(float(v) for v in np.r_[0.0, 2.0 ** np.arange(0, 13.01, 0.125)])


def conformal_quantile(scores, level: float) -> float:
    """Split-conformal radius: the ⌈(n + 1)·level⌉-th smallest score (inf when that exceeds n) [2]_."""
    s = np.sort(np.asarray(scores, float))
    k = math.ceil((s.size + 1) * float(level))
    return float(s[k - 1]) if 1 <= k <= s.size else float("inf")


def choose_calibration(geos: Sequence[Geolocation], errs_ne_km, *, method: str, chosen_on=(),
                       floors_km=FLOOR_GRID_KM, levels=COVERAGE_LEVELS, by_flag: bool = True) -> EllipseCalibration:
    """The floor and per-level radii per group of the mismatch flag (``by_flag=False``: pooled), as :func:`choose_pooled`."""
    errs = np.asarray(errs_ne_km, float).reshape(len(geos), 2)
    flags = np.array([bool(_mismatch(g, residual_lag1(g.residuals_deg))) for g in geos], bool)
    if not by_flag or min(flags.sum(), (~flags).sum()) < MIN_GROUP:
        return choose_pooled(geos, errs, method=method, chosen_on=chosen_on, floors_km=floors_km, levels=levels)
    kw = dict(method=method, chosen_on=chosen_on, floors_km=floors_km, levels=levels)
    plain, flagged = (choose_pooled([g for g, f in zip(geos, flags) if f == want], errs[flags == want], **kw)
                      for want in (False, True))
    return dataclasses.replace(plain, flagged=flagged)


def choose_pooled(geos: Sequence[Geolocation], errs_ne_km, *, method: str, chosen_on=(),
                  floors_km=FLOOR_GRID_KM, levels=COVERAGE_LEVELS) -> EllipseCalibration:
    """The floor and per-level radii that development sequences call for, all in one group.

    Parameters
    ----------
    geos : sequence of Geolocation
        Solver results of the development sequences.
    errs_ne_km : array_like [n, 2]
        Truth − estimate of each, (north, east) at the estimate [km]
        (:func:`local_north_east_km`).
    method, chosen_on
        Recorded in the result.
    floors_km : sequence of float
        The grid of floors s [km] searched (k = 1: the radii carry the scale).
    levels : (float, float)
        Coverages of the ellipses labelled 1σ and 2σ.
    """
    errs = np.asarray(errs_ne_km, float).reshape(len(geos), 2)
    base = _solver_km2(geos)
    floors = np.asarray(floors_km, float)
    d, logdet = _radii_and_logdet(base, errs, np.ones_like(floors), floors)      # [floors, n]
    r2 = np.array([conformal_quantile(row, levels[1]) for row in d])
    # Mean log area of the 2σ ellipses, log(π r₂² √det C): the geometric-mean size of the valid sets.
    with np.errstate(divide="ignore", invalid="ignore"):
        size = np.nanmean(2.0 * np.log(r2)[:, None] + 0.5 * logdet, axis=1)
    size = np.where(np.isfinite(size), size, np.inf)
    if not np.isfinite(size).any():
        raise ValueError(f"{len(geos)} development sequences are too few (or too few finite) for conformal radii "
                         f"at {max(levels):.3f}")
    j = int(np.argmin(size))
    r1, r2j = conformal_quantile(d[j], levels[0]), float(r2[j])
    return EllipseCalibration(method, floor_km=float(floors[j]), radius_1sigma=float(r1), radius_2sigma=r2j,
                              scale=1.0, n_dev=len(geos), chosen_on=tuple(chosen_on))
