"""Training a model-mismatch correction on rendered frames (``polargeo fit --train-correction``).

Training, not estimation: the labels (true elevation, water) come from the
renderer's frame headers, the fit sees the pixels only. The frame fit's DoLP
contrast is stored per water, which ``--water auto`` needs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from polargeo.elevation_curve import _curve, _frame_times, fit_loaded_frames


def mismatch_pairs(paths, *, fov_deg: float = 185.0):
    """(true elevation, fitted elevation, water, renderers, contrast) of rendered frames, for training a correction.

    Training, not estimation: the true elevation and the water come from the
    frames' header attributes (``sun_elevation_deg``, ``water``), written by
    the renderer; the fit itself sees only the pixels. Frames without signal
    are dropped.
    """
    from formats import read_frame

    frames = [read_frame(p) for p in paths]
    missing = [str(f.path) for f in frames if "sun_elevation_deg" not in f.attrs or "water" not in f.attrs]
    if missing:
        raise ValueError(f"{missing[0]}: training frames need the renderer's 'sun_elevation_deg' and 'water' "
                         "header attributes")
    # Read once; the fit sees only the pixels (without_truth), the labels come from the headers.
    fit = fit_loaded_frames([f.without_truth() for f in frames], fov_deg=fov_deg)
    curve = _curve(_frame_times(frames), fit, 0.0, None, None)
    keep = curve.used
    e_true = np.array([float(f.attrs["sun_elevation_deg"]) for f in frames])[keep]
    water = np.array([str(f.attrs["water"]) for f in frames])[keep]
    renderer = sorted({str(f.attrs.get("renderer", "unknown")) for f in frames})
    return e_true, curve.elevation_deg[keep], water, renderer, curve.fit.contrast[keep]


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


__all__ = ["mismatch_pairs", "train_correction"]
