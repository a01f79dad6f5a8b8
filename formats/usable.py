"""What a frame must be to be usable, and where a sequence's frame files may live.

A usable frame

* is at least :data:`MIN_FRAME_PX` pixels on each side: smaller images hold
  too few pixels inside Snell's window to carry the sky's AoP pattern;
* holds finite values (no NaN / Inf) wherever it is marked usable;
* is physically possible: every Stokes vector lies in the Stokes cone,
  S0 ≥ 0 and √(S1² + S2² + S3²) ≤ S0, within a tolerance of
  :data:`STOKES_TOLERANCE` × the frame's brightest S0 (sensor noise on dark
  pixels can push a measured vector just outside the cone). A frame is
  refused when more than :data:`MAX_IMPOSSIBLE_FRACTION` of its usable
  pixels are outside the cone beyond that tolerance.

A sequence's frame paths are relative and stay inside the sequence folder,
so a sequence can be moved or shared as one folder and never reads files
elsewhere.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from formats.errors import InputError

__all__ = ["MAX_IMPOSSIBLE_FRACTION", "MIN_FRAME_PX", "STOKES_TOLERANCE", "check_frame_path", "check_usable_frame",
           "max_polarized_fraction"]

#: Smallest usable frame side [px].
MIN_FRAME_PX = 16
#: Tolerance of the Stokes-cone test, as a fraction of the frame's brightest S0.
STOKES_TOLERANCE = 0.05
#: Largest fraction of usable pixels that may sit outside the cone beyond the tolerance.
MAX_IMPOSSIBLE_FRACTION = 0.01


def check_usable_frame(stokes: np.ndarray, mask: np.ndarray | None, where: str | os.PathLike) -> None:
    """Raise a one-line :class:`InputError` naming ``where`` unless the frame is usable.

    Parameters
    ----------
    stokes : array [H, W, 3 or 4]
        (S0, S1, S2[, S3]) [arbitrary radiance units].
    mask : bool array [H, W] or None
        Usable pixels (None: all).
    where : str or path-like
        The file, for the message.
    """
    s = np.asarray(stokes)
    h, w = s.shape[:2]
    if min(h, w) < MIN_FRAME_PX:
        raise InputError(where, f"frame is {h}x{w} px, too small to carry a sky pattern (at least "
                         f"{MIN_FRAME_PX}x{MIN_FRAME_PX})", "render or ingest it at a larger --size")
    m = np.ones((h, w), bool) if mask is None else np.asarray(mask, bool)
    v = s[m]
    bad = ~np.isfinite(v).all(axis=-1)
    if bad.any():
        r, c = np.argwhere(m)[int(np.argmax(bad))]
        raise InputError(where, f"{int(bad.sum())} pixels are not finite (NaN or Inf; first at row {r}, col {c})",
                         "mask them (mask channel 0) or re-render / re-ingest the frame")
    if v.size == 0:
        raise InputError(where, "no usable pixel (the mask is 0 everywhere)", "check the mask channel")
    tol = STOKES_TOLERANCE * max(float(v[:, 0].max()), 0.0)
    pol = np.sqrt(np.sum(v[:, 1:].astype(np.float64) ** 2, axis=-1))
    impossible = (v[:, 0] < -tol) | (pol > v[:, 0] + tol) if tol > 0 else (v[:, 0] < 0) | (pol > 0)
    if impossible.mean() > MAX_IMPOSSIBLE_FRACTION:
        k = int(np.argmax(impossible))
        r, c = np.argwhere(m)[k]
        raise InputError(where, f"physically impossible Stokes vectors in {int(impossible.sum())} of {v.shape[0]} "
                         f"pixels (row {r}, col {c}: S0 {v[k, 0]:.3g}, polarized {pol[k]:.3g}); a Stokes vector needs "
                         "S0 >= 0 and sqrt(S1^2+S2^2+S3^2) <= S0", "check the channel order and the calibration")


def max_polarized_fraction(stokes: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Largest degree of polarization over the usable, lit pixels of a frame stack [-] (0 when unlit)."""
    s = np.asarray(stokes, np.float64)
    m = np.ones(s.shape[:-1], bool) if mask is None else np.asarray(mask, bool)
    s0 = s[..., 0]
    lit = m & (s0 > 1e-3 * max(float(np.max(np.where(m, s0, 0.0))), 1e-300))
    if not lit.any():
        return 0.0
    pol = np.sqrt(np.sum(s[..., 1:] ** 2, axis=-1))
    return float(np.max(pol[lit] / s0[lit]))


def check_frame_path(root: Path, file: str, where: str | os.PathLike, index: int) -> Path:
    """The path of ``file`` inside the sequence folder ``root``, or a one-line :class:`InputError`."""
    p = Path(file)
    full = (root / p).resolve()
    if p.is_absolute() or not full.is_relative_to(root.resolve()):
        raise InputError(where, f"frames[{index}] file {file!r} is outside the sequence folder",
                         "give frame paths relative to the folder, e.g. frames/0000.exr")
    return root / p
