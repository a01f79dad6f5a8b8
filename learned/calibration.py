"""Calibrating the learned curve's per-sample σ: σ_cal = √((a·σ)² + b²), fitted by maximum likelihood.

The σ head is trained by a Gaussian NLL on the training stream, so on
fresh data it is typically too small (the residuals of new sequences are
larger and heavier-tailed than those it was fitted to) and the shared
solver and the curve fusion (:mod:`inversion.curve_fusion`) then trust the
learned curve more than it deserves. The correction is the two-parameter
map

    σ_cal² = (a·σ)² + b²,

a scale ``a`` (a temperature on log σ) and a floor ``b`` [°]. Both are
fitted by maximising the Gaussian likelihood of the learned curve's
errors eᵢ on held-out validation sequences,

    (a, b) = argmin Σᵢ ½·log σ_cal,ᵢ² + eᵢ² / (2·σ_cal,ᵢ²),

with b = 0 allowed (parametrised as a = eᵃ', b = eᵇ' and b' bounded
below). With b = 0 the optimum is the closed form a² = mean(zᵢ²),
zᵢ = eᵢ/σᵢ, so a calibrated curve has an RMS z-score of one on the data
it was fitted to (Guo et al. 2017's temperature scaling, in its
regression form; Kuleshov et al. 2018).

The validation sequences are spliced by the synthesizer from the
checkpoint's own training sites (the sites its JSON records as excluded
never contribute a frame) with a seed no training run uses, and run
through the inference path (:func:`learned.infer.predict_arrays`:
frames at library resolution, area-averaged by the model). The fitted
map is stored under ``sigma_calibration`` in the checkpoint's JSON
sidecar (the weights file and its SHA-256 stay as they were) and applied
by :func:`learned.infer.load_model`. Errors within one sequence are
correlated, which a per-sample calibration cannot express: the solver's
ellipse from a calibrated curve is still a per-sample-independent bound.

References
----------
.. [1] C. Guo, G. Pleiss, Y. Sun, K. Q. Weinberger, "On Calibration of Modern
   Neural Networks", ICML (2017) (temperature scaling).
.. [2] V. Kuleshov, N. Fenner, S. Ermon, "Accurate Uncertainties for Deep
   Learning Using Calibrated Regression", ICML (2018).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

#: Seed of the calibration's validation sequences (no training stream uses it).
CALIBRATION_SEED = 31_000_031
KEY = "sigma_calibration"
_MIN_FLOOR_DEG = 1e-3


@dataclasses.dataclass(frozen=True)
class SigmaCalibration:
    """The map σ → √((scale·σ)² + floor²) [°]; the identity is scale 1, floor 0."""

    scale: float = 1.0
    floor_deg: float = 0.0

    def apply(self, sigma_deg):
        """Calibrated σ [°] of raw σ [°] (any shape)."""
        s = np.asarray(sigma_deg, np.float64)
        return np.sqrt((self.scale * s) ** 2 + self.floor_deg ** 2)

    @classmethod
    def from_meta(cls, meta: dict[str, Any]) -> "SigmaCalibration | None":
        """The calibration stored in a checkpoint's JSON, or None when it has none."""
        c = meta.get(KEY)
        if not isinstance(c, dict):
            return None
        scale, floor = float(c.get("scale", 1.0)), float(c.get("floor_deg", 0.0))
        if not (np.isfinite(scale) and scale > 0 and np.isfinite(floor) and floor >= 0):
            raise ValueError(f"{KEY}: scale must be > 0 and floor_deg >= 0 (got {scale}, {floor})")
        return cls(scale, floor)


def gaussian_nll(errors_deg, sigma_deg) -> float:
    """Mean Gaussian negative log-likelihood of errors under σ (without the constant ½·log 2π)."""
    e, s = np.asarray(errors_deg, np.float64), np.asarray(sigma_deg, np.float64)
    return float(np.mean(np.log(s) + 0.5 * (e / s) ** 2))


def fit_sigma_calibration(errors_deg, sigma_deg, *, floor: bool = True) -> SigmaCalibration:
    """Maximum-likelihood (scale, floor) for errors e [°] with raw σ [°] (see the module docstring).

    Parameters
    ----------
    errors_deg, sigma_deg : array_like [M]
        Learned-curve errors (estimate − truth) and the model's raw σ, one per sample [°].
    floor : bool
        Fit the floor b as well (default); False fits the scale alone (closed form).

    Raises
    ------
    ValueError
        Fewer than 2 samples, or a σ that is not positive and finite.
    """
    from scipy.optimize import minimize

    e, s = np.asarray(errors_deg, np.float64).ravel(), np.asarray(sigma_deg, np.float64).ravel()
    ok = np.isfinite(e) & np.isfinite(s)
    e, s = e[ok], s[ok]
    if e.size < 2 or e.shape != s.shape:
        raise ValueError(f"need at least 2 (error, sigma) pairs of equal length (got {e.size}, {s.size})")
    if np.any(s <= 0):
        raise ValueError("sigma_deg must be positive")
    a0 = float(np.sqrt(np.mean((e / s) ** 2)))
    if not floor:
        return SigmaCalibration(a0, 0.0)

    def nll(p):
        a, b = np.exp(p)
        v = (a * s) ** 2 + b ** 2
        r2 = e ** 2 / v
        f = np.mean(0.5 * np.log(v) + 0.5 * r2)
        dv = 0.5 * (1.0 - r2) / v                       # ∂f/∂v per sample (times 1/M below)
        return f, np.array([np.mean(dv * 2 * a * a * s ** 2), np.mean(dv * 2 * b * b)])

    best = None
    for b0 in (0.1 * np.median(np.abs(e)) + _MIN_FLOOR_DEG, np.median(np.abs(e)) + _MIN_FLOOR_DEG):
        r = minimize(nll, np.log([a0, b0]), jac=True, method="L-BFGS-B",
                     bounds=[(-10.0, 10.0), (np.log(_MIN_FLOOR_DEG), 10.0)])
        if best is None or r.fun < best.fun:
            best = r
    a, b = np.exp(best.x)
    if b <= 1.01 * _MIN_FLOOR_DEG:     # the bound, not a fitted value: the scale alone
        return SigmaCalibration(a0, 0.0)
    return SigmaCalibration(float(a), float(b))


def z_summary(errors_deg, sigma_deg) -> dict[str, float]:
    """RMS z, the robust z spread (median |z| / 0.6745) and the Gaussian NLL of errors under σ."""
    z = np.asarray(errors_deg, np.float64) / np.asarray(sigma_deg, np.float64)
    return {"z_rms": float(np.sqrt(np.mean(z ** 2))), "z_robust": float(np.median(np.abs(z)) / 0.6745),
            "within_1sigma": float(np.mean(np.abs(z) <= 1.0)), "nll": gaussian_nll(errors_deg, sigma_deg)}


def validation_errors(model, libraries: Sequence[str | Path], exclude_sites: Sequence[str], n: int,
                      seed: int = CALIBRATION_SEED) -> tuple[np.ndarray, np.ndarray]:
    """Raw-σ learned-curve errors on ``n`` sequences spliced from every site but ``exclude_sites``.

    Returns (errors [M], raw σ [M]) [°] over the present samples of all sequences.
    """
    from learned.evaluate import site_sequences
    from learned.infer import predict_arrays

    errs, sig = [], []
    for seq in site_sequences(libraries, model.cfg.seq_len, n, seed, exclude=exclude_sites):
        m = np.asarray(seq["mask"], bool)
        p = predict_arrays(model, seq["frames"][m], seq["utc_s"][m], calibrated=False)
        errs.append(p["elevation_deg"] - seq["elevation_deg"][m])
        sig.append(p["sigma_deg"])
    return np.concatenate(errs), np.concatenate(sig)


def _training_libraries(meta: dict[str, Any]) -> list[str]:
    data = (meta.get("provenance") or {}).get("data") or ((meta.get("train") or {}).get("config") or {}).get("data")
    return list((data or {}).get("libraries") or [])


def calibrate_checkpoint(checkpoint, libraries: Sequence[str | Path] | None = None, *, n: int = 96,
                         seed: int = CALIBRATION_SEED, floor: bool = True, command: str | None = None,
                         write: bool = True) -> dict[str, Any]:
    """Fit the σ calibration of ``checkpoint`` on its training sites and store it in its JSON sidecar.

    Parameters
    ----------
    checkpoint : path
        NAME.safetensors / NAME.json (the weights file is not touched).
    libraries : sequence of path, optional
        Site libraries (default: those its provenance records).
    n : int
        Validation sequences (each contributes its present samples).

    Returns
    -------
    dict
        What was stored under ``sigma_calibration``: scale, floor_deg, and the fit's record.

    Raises
    ------
    formats.InputError
        No library given or recorded, a missing library, or a checkpoint that does not load.
    """
    from formats import InputError, MissingFileError, write_json
    from learned.checkpoint import _paths, excluded_sites, load_checkpoint

    model, meta = load_checkpoint(checkpoint)
    model.eval()
    libs = [str(p) for p in (libraries or _training_libraries(meta))]
    if not libs:
        raise InputError("--library", "the checkpoint records no training library",
                         "pass --library FILE (the libraries it was trained on)")
    for p in libs:
        if not Path(p).is_file():
            raise MissingFileError("--library", f"{p} does not exist", "build it with `polargeo library build`")
    exclude = sorted(excluded_sites(meta))
    e, s = validation_errors(model, libs, exclude, n, seed)
    cal = fit_sigma_calibration(e, s, floor=floor)
    record = {"scale": cal.scale, "floor_deg": cal.floor_deg,
              "form": "sigma_cal = sqrt((scale * sigma)^2 + floor_deg^2)",
              "fit": {"n_sequences": int(n), "n_samples": int(e.size), "seed": int(seed), "libraries": libs,
                      "exclude_sites": exclude, "before": z_summary(e, s), "after": z_summary(e, cal.apply(s)),
                      "median_abs_error_deg": float(np.median(np.abs(e))), "median_raw_sigma_deg": float(np.median(s)),
                      "command": command}}
    if write:
        _, j, _ = _paths(checkpoint)
        write_json(j, {**meta, KEY: record})      # meta: the JSON load_checkpoint just read
    return record


def main(argv=None) -> None:
    """``python -m learned.calibration CHECKPOINT [--library FILE] [-n 96] [--seed S] [--no-floor] [--dry-run]``."""
    import argparse

    ap = argparse.ArgumentParser(description="Fit the learned σ calibration and store it in the checkpoint's JSON.")
    ap.add_argument("checkpoint")
    ap.add_argument("--library", action="append")
    ap.add_argument("-n", type=int, default=96)
    ap.add_argument("--seed", type=int, default=CALIBRATION_SEED)
    ap.add_argument("--no-floor", action="store_true")
    ap.add_argument("--dry-run", action="store_true", help="fit and print, write nothing")
    a = ap.parse_args(argv)
    import sys

    rec = calibrate_checkpoint(a.checkpoint, a.library, n=a.n, seed=a.seed, floor=not a.no_floor,
                               command="python -m learned.calibration " + " ".join(sys.argv[1:]), write=not a.dry_run)
    print(json.dumps(rec, indent=1))


__all__ = ["CALIBRATION_SEED", "SigmaCalibration", "calibrate_checkpoint", "fit_sigma_calibration", "gaussian_nll",
           "validation_errors", "z_summary", "main"]

if __name__ == "__main__":
    main()
