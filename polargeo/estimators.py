"""The estimators an evaluation runs side by side, behind one small registry.

Each entry turns a sequence folder into a position, an elevation curve and
the solver's bound through the one locate pipeline,
:func:`polargeo.locate.locate_sequence` (what ``polargeo locate --method
NAME`` runs), every curve through the one shared solver
(:func:`inversion.geolocate`). An estimator sees what
``polargeo locate`` sees: the pixels and masks, the UTC times and the camera
— never the water type, the frames' truth attributes or the ``truth`` block
(``locate_sequence`` reads that only after the estimate, for its own error
figure, which evaluation ignores).

An entry is *present* when its code (and, for the learned ones, a
checkpoint) exists; :func:`available` says why one is not, in one line.

=================  ==========================================================
``analytic``       the per-frame single-scattering fit → shared solver (no correction)
``analytic_cal``   the same with the shipped Mitsuba calibration (pooled curve, no water given)
``robust``         the robust analytic fit (nuisances fitted per sequence)
``learned``        the Polar Transformer's own latitude/longitude head
``learned_curve``  the Polar Transformer's elevation curve → shared solver
``fused``          learned and robust-analytic curves fused → shared solver
=================  ==========================================================

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery" (the learned model and its comparison with the
   physics-based fit).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from formats import MissingFileError
from polargeo.report import finite_or_none

__all__ = ["ESTIMATORS", "Estimate", "EstimatorSpec", "available", "default_checkpoint", "run_estimator"]


@dataclasses.dataclass(frozen=True)
class Estimate:
    """One estimator's answer for one sequence (``status`` "ok" or why there is no position)."""

    status: str
    lat: float | None = None
    lon: float | None = None
    crlb_ns_km: float | None = None
    crlb_ew_km: float | None = None
    utc: np.ndarray | None = None            # datetime64[ns] [N]
    elevation_deg: np.ndarray | None = None  # [N], NaN where unused
    n_frames: int = 0
    n_used: int = 0
    flags: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class EstimatorSpec:
    """A registry entry: what the estimator is and which code it needs."""

    name: str
    description: str
    needs: str                        # module (or "module:name") that must be importable
    oracle: bool = False
    learned: bool = False             # needs a checkpoint

    def info(self) -> dict[str, Any]:
        return {"description": self.description, "oracle": self.oracle, "learned": self.learned}


ESTIMATORS: dict[str, EstimatorSpec] = {e.name: e for e in (
    EstimatorSpec("analytic", "single-scattering frame fit → shared solver; no correction, no oracle",
                  "polargeo.locate"),
    EstimatorSpec("analytic_cal", "analytic fit with the shipped opt-in calibration (fitted on independent "
                  "Mitsuba renders of the three water types); pooled curve, the water is not given",
                  "scenes:SHIPPED_CORRECTION"),
    EstimatorSpec("robust", "robust analytic fit: particles and scattered skylight in the model, nuisances "
                  "fitted per sequence; no correction, no oracle", "inversion.sequence_fit:fit_sequence"),
    EstimatorSpec("learned", "Polar Transformer: its own latitude/longitude head", "learned.infer:predict_sequence",
                  learned=True),
    EstimatorSpec("learned_curve", "Polar Transformer elevation curve (with its σ) → shared solver",
                  "learned.infer:predict_sequence", learned=True),
    EstimatorSpec("fused", "learned and robust-analytic curves fused per sample (inverse variance, "
                  "inflated by their disagreement) → shared solver", "learned.infer:fuse_with_analytic",
                  learned=True),
)}


def default_checkpoint() -> Path | None:
    """The shipped default checkpoint (learned/checkpoints/default.*), or None when there is none."""
    try:
        from learned.infer import DEFAULT_CHECKPOINT
    except ImportError:
        return None
    return Path(DEFAULT_CHECKPOINT) if Path(DEFAULT_CHECKPOINT).is_file() else None


def _importable(needs: str) -> bool:
    import importlib

    mod, _, attr = needs.partition(":")
    try:
        m = importlib.import_module(mod)
    except ImportError:
        return False
    return not attr or hasattr(m, attr)


def available(name: str, checkpoint: str | Path | None = None) -> str | None:
    """None when estimator ``name`` can run; otherwise the one-line reason it cannot."""
    if name not in ESTIMATORS:
        return f"unknown estimator {name!r}: one of {', '.join(ESTIMATORS)}"
    spec = ESTIMATORS[name]
    if not _importable(spec.needs):
        return f"its code ({spec.needs}) is not in this checkout"
    if name == "fused" and available("robust") is not None:
        return "it fuses with the robust analytic curve, which is not in this checkout"
    if spec.learned:
        if checkpoint is None:
            return "no checkpoint"
        if not Path(checkpoint).exists():
            return f"checkpoint {checkpoint} does not exist"
    return None


def _estimate(r) -> Estimate:
    """A :class:`polargeo.locate.LocateResult` as the evaluation's row material."""
    geo, c = r.geolocation, r.curve
    flags = (["ambiguous"] if geo.ambiguous else []) + \
            ([f"ill_posed: {'; '.join(geo.reasons)}"] if geo.ill_posed else [])
    crlb = None if r.head is not None else geo.crlb_ellipse
    used = np.asarray(c.used, bool)
    return Estimate(status="ok", lat=float(r.lat_deg), lon=float(r.lon_deg),
                    crlb_ns_km=None if crlb is None else finite_or_none(crlb.sigma_ns_km),
                    crlb_ew_km=None if crlb is None else finite_or_none(crlb.sigma_ew_km),
                    utc=np.asarray(c.utc, "datetime64[ns]"),
                    elevation_deg=np.where(used, np.asarray(c.elevation_deg, float), np.nan),
                    n_frames=int(c.utc.size), n_used=int(used.sum()), flags=tuple(flags))


def _run(name: str, folder: str, checkpoint: str | None) -> Estimate:
    # Every estimator goes through the one locate pipeline (polargeo locate --method NAME).
    from polargeo.locate import locate_sequence

    if name == "analytic_cal":
        from scenes import SHIPPED_CORRECTION

        return _estimate(locate_sequence(folder, method="analytic", correction=SHIPPED_CORRECTION))
    return _estimate(locate_sequence(folder, method=name, checkpoint=checkpoint))


def run_estimator(name: str, folder: str | Path, checkpoint: str | Path | None = None) -> Estimate:
    """Run estimator ``name`` on a sequence folder.

    Bad data in the sequence (no usable frame, too few frames: a
    ``ValueError``) becomes the estimate's ``status``; an estimator that
    cannot run raises :class:`formats.InputError` (a missing checkpoint:
    :class:`formats.MissingFileError`).
    """
    from formats import InputError

    why = available(name, checkpoint)
    if why is not None:
        if ESTIMATORS.get(name) is not None and ESTIMATORS[name].learned and "checkpoint" in why:
            raise MissingFileError("--checkpoint", f"estimator {name}: {why}",
                                   "give an existing checkpoint, or train one with `polargeo train`")
        raise InputError("--estimators", f"estimator {name}: {why}", "omit it")
    try:
        return _run(name, str(folder), None if checkpoint is None else str(checkpoint))
    except InputError:
        raise
    except ValueError as exc:
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return Estimate(status=text.replace(str(folder), "sequence"))
