"""Area-weighted (box) resampling of the fisheye's image-circle square to ``size × size``.

A linear average over valid pixels only, so Stokes (not AoP) is what gets
averaged, and averaging analyzers then forming Stokes equals averaging
Stokes.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def box_integrals(x: np.ndarray, start: float, width: float, n_out: int, axis: int) -> np.ndarray:
    """Integrals of a pixel image over ``n_out`` equal bins along one axis [value·px].

    Input pixel ``i`` spans ``[i − ½, i + ½]`` (pixel centres at integers) and
    is constant over it; bin ``k`` spans ``[start + k·width, start + (k + 1)·width]``.
    Each bin is the sum of the whole pixels from its first edge pixel on
    (``np.add.reduceat``), minus the part of that pixel before the edge, plus
    the covered part of the pixel holding the far edge: exact, fractional
    edge pixels included. Parts of a bin outside the input contribute nothing.
    """
    x = np.asarray(x)
    n_in = x.shape[axis]
    e = np.clip(start + 0.5 + width * np.arange(n_out + 1, dtype=np.float64), 0.0, float(n_in))
    f = np.minimum(np.floor(e).astype(np.intp), n_in - 1)  # pixel holding each edge
    frac = e - f  # covered part of that pixel before the edge [0..1]
    seg = np.add.reduceat(x, f, axis=axis, dtype=np.float64)  # sums over [f_k, f_k+1)
    seg = np.take(seg, np.arange(n_out), axis=axis)
    shape = [1] * x.ndim
    shape[axis] = n_out
    empty = (f[:-1] == f[1:]).reshape(shape)  # reduceat returns x[f_k] for an empty segment
    seg = np.where(empty, 0.0, seg)
    xe = np.take(x, f, axis=axis).astype(np.float64)
    fr = frac.reshape(shape[:axis] + [n_out + 1] + shape[axis + 1:])
    part = xe * fr
    return seg - np.take(part, np.arange(n_out), axis=axis) + np.take(part, np.arange(1, n_out + 1), axis=axis)


def resample_to_circle(channels: Sequence[np.ndarray], cx: float, cy: float, radius: float, size: int,
                       valid: np.ndarray | None = None,
                       offsets: Sequence[tuple[float, float]] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Average channels over the square around an image circle, onto ``size × size`` pixels.

    The square ``[cx − R, cx + R] × [cy − R, cy + R]`` is cut into
    ``size²`` equal bins; each output pixel is the area-weighted mean of the
    input pixels (over valid ones only) in its bin (:func:`box_integrals`
    along columns, then rows). The output circle is then centred at
    ((size − 1)/2, (size − 1)/2) with radius size/2. Being a weighted mean,
    it commutes with the (linear) Stokes formulas: resampling analyzers and
    then forming Stokes is Stokes averaging.

    Parameters
    ----------
    channels : sequence of arrays [H, W]
        e.g. I0, I45, I90, I135, or S0, S1, S2.
    cx, cy, radius : float
        Circle centre (column, row) and radius in input pixel coordinates [px].
    size : int
        Output side [px].
    valid : bool array [H, W], optional
        Input pixels to use (default all).
    offsets : sequence of (dx, dy), optional
        Where channel ``i``'s sample ``[j, k]`` really lies: at
        ``(k + dx_i, j + dy_i)`` [px]. The super-pixel demosaic uses it to put
        each analyzer's samples at their own sensor positions (±¼ super-pixel),
        so the four analyzers average over the same patch of sky.

    Returns
    -------
    out : float64 [C, size, size]
        Means; 0 where a bin holds no valid input.
    coverage : float64 [size, size]
        Valid input area in each bin as a fraction of the bin area, the least
        over the channels [0..1].
    """
    h, w = channels[0].shape
    side = 2.0 * radius / size
    offsets = [(0.0, 0.0)] * len(channels) if offsets is None else [tuple(map(float, o)) for o in offsets]
    if len(offsets) != len(channels):
        raise ValueError(f"need one offset per channel ({len(channels)}), got {len(offsets)}")
    # Only rows/columns that touch the square take part (saves work on wide sensors).
    r0, r1 = max(0, int(np.floor(cy - radius - 0.5)) - 1), min(h, int(np.ceil(cy + radius + 0.5)) + 2)
    c0, c1 = max(0, int(np.floor(cx - radius - 0.5)) - 1), min(w, int(np.ceil(cx + radius + 0.5)) + 2)
    if r1 <= r0 or c1 <= c0:
        raise ValueError(f"image circle (centre {cx:.1f},{cy:.1f}, radius {radius:.1f} px) lies outside "
                         f"the {w}x{h} image")
    v = None if valid is None else valid[r0:r1, c0:c1]
    vf = None if v is None else v.astype(np.float32)
    sums, areas = [], []
    for ch, (dx, dy) in zip(channels, offsets):
        xs, ys = cx - radius - c0 - dx, cy - radius - r0 - dy
        x = ch[r0:r1, c0:c1]
        if v is not None:
            x = np.where(v, x, 0)
        sums.append(box_integrals(box_integrals(x, xs, side, size, axis=1), ys, side, size, axis=0))
        if v is None:
            areas.append(np.outer(box_integrals(np.ones(r1 - r0), ys, side, size, axis=0),
                                  box_integrals(np.ones(c1 - c0), xs, side, size, axis=0)))
        else:
            areas.append(box_integrals(box_integrals(vf, xs, side, size, axis=1), ys, side, size, axis=0))
    out, area = np.stack(sums), np.stack(areas)
    ok = area > 1e-9 * side * side
    out = np.where(ok, out / np.where(ok, area, 1.0), 0.0)
    return out, area.min(axis=0) / (side * side)


def downsample_stokes(stokes: np.ndarray, cx: float, cy: float, radius: float, size: int,
                      valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stokes-averaging downsample of a Stokes image [H, W, C] onto the circle's ``size²`` square.

    The same resampling as :func:`ingest` applies to the analyzers (for a
    reference frame to compare with). Returns (stokes [size, size, C], coverage).
    """
    s = np.asarray(stokes)
    out, cov = resample_to_circle([s[..., i] for i in range(s.shape[-1])], cx, cy, radius, size, valid)
    return np.moveaxis(out, 0, -1), cov
