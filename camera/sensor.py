"""The sensor step: bit depth, readout mirroring, demosaicing, saturation.

The Sony IMX250MZR carries a 2×2 on-chip analyzer mosaic (0°, 45°, 90°,
135°). Data come as 8, 12 (LSB- or MSB-aligned in 16-bit containers) or 16
bit; a mirrored readout (camera ``ReverseX/ReverseY``) is undone *before*
demosaicing, so the layout is always the sensor's own. Demosaicing is
super-pixel (one output pixel per 2×2 block) or bilinear; a pixel is
invalid when any raw pixel it was built from touches the sensor maximum.
"""

from __future__ import annotations

import numpy as np

from physics.stokes import IMX250MZR_LAYOUT, split_mosaic
from camera.files import ANGLES


FLIPS = ("none", "vertical", "horizontal", "both")
DEMOSAIC_METHODS = ("superpixel", "bilinear")


def sensor_bit_depth(raw: np.ndarray, requested: int | None = None, name: str = "image") -> tuple[int, int]:
    """Bit depth of a raw image and the shift that right-aligns its values.

    Parameters
    ----------
    raw : integer array
    requested : {8, 12, 16} or None
        None detects: ``uint8`` is 8 bit; ``uint16`` whose nonzero values are
        all multiples of 16 and exceed 4095 is 12 bit MSB-aligned (shift 4,
        as SDKs widen Mono12 to Mono16); ``uint16`` with values ≤ 4095 is 12 bit;
        any other ``uint16`` is 16 bit. A dim true-16-bit frame (all values
        ≤ 4095) is taken as 12 bit: pass ``requested=16`` for such data.
    name : str
        The file, for error messages.

    Returns
    -------
    bits : int
        8, 12 or 16; the sensor maximum is ``2**bits − 1`` after the shift.
    shift : int
        Right shift that brings values to ``0 … 2**bits − 1`` (4 for MSB-aligned 12 bit).
    """
    if requested not in (None, 8, 12, 16):
        raise ValueError(f"bit depth must be 8, 12 or 16 (got {requested!r})")
    if raw.dtype == np.uint8:
        if requested not in (None, 8):
            raise ValueError(f"{name}: 8-bit image but --bit-depth {requested}; pass --bit-depth 8 or auto")
        return 8, 0
    if raw.dtype != np.uint16:
        raise ValueError(f"{name}: unsupported pixel type {raw.dtype}; raw frames must be 8- or 16-bit "
                         "unsigned integers (mono PNG/TIFF)")
    vmax = int(raw.max()) if raw.size else 0
    # MSB-aligned data has its low 4 bits clear everywhere; a subsample usually settles it.
    msb = vmax > 4095 and not np.any(raw[::7, ::3] & 0xF) and not np.any(raw & 0xF)
    if requested == 8:
        if vmax > 255:
            raise ValueError(f"{name}: values up to {vmax} in a 16-bit file exceed 8 bit; "
                             "pass --bit-depth 12 or 16")
        return 8, 0
    if requested == 12:
        if vmax > 4095 and not msb:
            raise ValueError(f"{name}: values up to {vmax} exceed 12 bit (4095) and are not MSB-aligned; "
                             "pass --bit-depth 16")
        return 12, 4 if msb else 0
    if requested == 16:
        return 16, 0
    if msb:
        return 12, 4
    return (12, 0) if vmax <= 4095 else (16, 0)


# ---------------------------------------------------------------------------
# 4-5. orientation, demosaic, saturation


def unflip(raw: np.ndarray, flip: str = "none") -> np.ndarray:
    """Undo a mirrored readout: ``vertical`` reverses rows, ``horizontal`` columns, ``both`` both.

    Works on the first two axes (a view, no copy).
    """
    if flip not in FLIPS:
        raise ValueError(f"flip must be one of {FLIPS} (got {flip!r})")
    if flip in ("vertical", "both"):
        raw = raw[::-1]
    if flip in ("horizontal", "both"):
        raw = raw[:, ::-1]
    return raw


def _positions(layout) -> dict[int, tuple[int, int]]:
    """(row, col) of each analyzer angle in the 2×2 super-pixel."""
    return {int(layout[r][c]): (r, c) for r in range(2) for c in range(2)}


def analyzers_superpixel(raw: np.ndarray, layout=IMX250MZR_LAYOUT) -> tuple[np.ndarray, ...]:
    """The 2×2 super-pixel demosaic: each super-pixel's four pixels are its I0, I45, I90, I135.

    A thin wrapper of :func:`physics.stokes.split_mosaic` (views, half size).
    The four samples sit one raw pixel apart; on a smooth sky that offset
    averages out in the later downsampling.
    """
    return split_mosaic(raw, layout)


def _spread3(x: np.ndarray) -> np.ndarray:
    """Separable [½, 1, ½] ⊗ [½, 1, ½] filter with zero padding."""
    y = x.copy()
    y[1:] += 0.5 * x[:-1]
    y[:-1] += 0.5 * x[1:]
    z = y.copy()
    z[:, 1:] += 0.5 * y[:, :-1]
    z[:, :-1] += 0.5 * y[:, 1:]
    return z


def analyzers_bilinear(raw: np.ndarray, layout=IMX250MZR_LAYOUT) -> tuple[np.ndarray, ...]:
    """Bilinear demosaic at full resolution: (I0, I45, I90, I135), each [H, W] float32.

    Each analyzer is known on a lattice of period 2; between lattice points
    it is the mean of the 2 (edge) or 4 (diagonal) nearest samples — the
    normalised convolution of the sparse samples with [½, 1, ½] ⊗ [½, 1, ½],
    which is the classic bilinear Bayer interpolation of the R and B planes
    and stays exact at the image border.

    References
    ----------
    Ratliff, B. M., LaCasse, C. F. & Tyo, J. S. (2009). Interpolation strategies
    for reducing IFOV artifacts in microgrid polarimeter imagery. *Optics
    Express* 17(11), 9112–9125. doi:10.1364/OE.17.009112
    """
    h, w = raw.shape
    if h % 2 or w % 2:
        raise ValueError(f"raw mosaic needs an even height and width (got {h}x{w})")
    out = []
    x = np.asarray(raw, dtype=np.float32)
    for a in ANGLES:
        r, c = _positions(layout)[a]
        z = np.zeros((h, w), np.float32)
        m = np.zeros((h, w), np.float32)
        z[r::2, c::2] = x[r::2, c::2]
        m[r::2, c::2] = 1.0
        out.append(_spread3(z) / _spread3(m))
    return tuple(out)


def saturation_valid(saturated: np.ndarray, method: str) -> np.ndarray:
    """Valid-pixel mask on the demosaiced grid from the raw saturated-pixel mask.

    ``superpixel``: a super-pixel is invalid if any of its four pixels is
    saturated. ``bilinear``: a pixel is invalid if any raw pixel in its 3×3
    neighbourhood (all that its interpolation reads) is saturated. A
    saturated analyzer clips its intensity, which biases S1 and S2; such
    pixels are dropped rather than averaged in.
    """
    s = np.asarray(saturated, bool)
    if method == "superpixel":
        return ~(s[0::2, 0::2] | s[0::2, 1::2] | s[1::2, 0::2] | s[1::2, 1::2])
    if method == "bilinear":
        d = s.copy()
        d[1:] |= s[:-1]
        d[:-1] |= s[1:]
        e = d.copy()
        e[:, 1:] |= d[:, :-1]
        e[:, :-1] |= d[:, 1:]
        return ~e
    raise ValueError(f"demosaic method must be one of {DEMOSAIC_METHODS} (got {method!r})")
