"""Training a model-mismatch correction on rendered frames (``polargeo fit --train-correction``).

Training, not estimation: the labels (true elevation, water) come from the
renderer's frame headers, the fit sees the pixels only. The frame fit's DoLP
contrast is stored per water, which ``--water auto`` needs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from polargeo.elevation_curve import _curve, _frame_times, fit_loaded_frames


def training_pairs(paths, *, fov_deg: float | None = None) -> dict[str, np.ndarray]:
    """Every rendered frame's (true, fitted) elevation pair, the one fit behind both training paths.

    Returns arrays [N] ``true``, ``fitted`` (NaN without signal), ``water``,
    ``used`` (the frame carried signal), ``sigma`` and ``contrast`` (the frame
    fit's DoLP contrast), plus ``renderer`` (the sorted renderer names).
    Training, not estimation: the true elevation and the water come from the
    frames' header attributes (``sun_elevation_deg``, ``water``), written by
    the renderer; the fit itself sees only the pixels (``without_truth``).
    ``fov_deg`` defaults to the first frame's header (185° if absent).
    """
    from formats import read_frame

    frames = [read_frame(p) for p in paths]
    missing = [str(f.path) for f in frames if "sun_elevation_deg" not in f.attrs or "water" not in f.attrs]
    if missing:
        raise ValueError(f"{missing[0]}: training frames need the renderer's 'sun_elevation_deg' and 'water' "
                         "header attributes")
    if fov_deg is None:
        fov_deg = float(frames[0].attrs.get("fov_deg", 185.0)) if frames else 185.0
    fit = fit_loaded_frames([f.without_truth() for f in frames], fov_deg=fov_deg)
    curve = _curve(_frame_times(frames), fit, 0.0, None, None)
    return {"true": np.array([float(f.attrs["sun_elevation_deg"]) for f in frames]),
            "fitted": np.asarray(curve.elevation_deg, float),
            "water": np.array([str(f.attrs["water"]) for f in frames]),
            "used": np.asarray(curve.used, bool), "sigma": np.asarray(fit.sigma_elevation_deg, float),
            "contrast": np.asarray(fit.contrast, float),
            "renderer": sorted({str(f.attrs.get("renderer", "unknown")) for f in frames})}


def mismatch_pairs(paths, *, fov_deg: float = 185.0):
    """(true elevation, fitted elevation, water, renderers, contrast) of the frames with signal.

    :func:`training_pairs` with the frames without signal dropped.
    """
    p = training_pairs(paths, fov_deg=fov_deg)
    u = p["used"]
    return p["true"][u], p["fitted"][u], p["water"][u], p["renderer"], p["contrast"][u]


def train_correction(paths, *, exclude_waters=(), degree: int = 4, fov_deg: float = 185.0, out=None):
    """Fit :class:`inversion.mismatch.MismatchCorrection` on rendered training frames (never the test water).

    Returns the correction; writes it atomically to ``out`` if given.
    """
    from inversion.mismatch import fit_mismatch_correction

    e_true, e_fit, water, renderer, contrast = mismatch_pairs(paths, fov_deg=fov_deg)
    corr = fit_mismatch_correction(e_true, e_fit, water, degree=degree, exclude=exclude_waters, contrast=contrast,
                                   provenance={"renderer": renderer, "n_frames": int(len(paths)),
                                               "frames_from": sorted({str(Path(p).parent) for p in paths})})
    if out is not None:
        from polargeo.correction_io import save_correction

        save_correction(corr, out)
    return corr


__all__ = ["mismatch_pairs", "train_correction", "training_pairs"]
