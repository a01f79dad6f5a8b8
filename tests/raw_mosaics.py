"""Synthetic raw sensors for the ingest tests: mosaics drawn from a known polarization field.

No real camera data ships: every mosaic is synthesised from a known Stokes
image (Malus' law per pixel analyzer, Sony IMX250MZR layout), then written as
PNG or TIFF and sent through the same path a real frame takes.
"""

import numpy as np

from camera import FisheyeCalibration
from physics.stokes import IMX250MZR_LAYOUT, analyzers_from_stokes

__all__ = ["mosaic", "mosaic_from_stokes", "disc_stokes", "to_counts", "save", "interior", "circ_diff", "CAL"]

def mosaic_from_stokes(S, layout=IMX250MZR_LAYOUT):
    """Raw mosaic in which pixel (r, c) reads its own analyzer of the Stokes image S [H, W, ≥3]."""
    chans = dict(zip((0, 45, 90, 135), (np.asarray(x, dtype=np.float64) for x in analyzers_from_stokes(S))))
    out = np.empty(S.shape[:2])
    for r in range(2):
        for c in range(2):
            out[r::2, c::2] = chans[layout[r][c]][r::2, c::2]
    return out


def disc_stokes(h, w, cx, cy, radius, aop, dolp_=0.4, s0=1.0):
    """A uniformly polarized disc (AoP ``aop`` [°]) on a black border, [H, W, 3]."""
    yy, xx = np.mgrid[0:h, 0:w]
    inside = np.hypot(xx - cx, yy - cy) <= radius
    a = np.radians(aop)
    S = np.zeros((h, w, 3))
    S[inside] = s0 * np.array([1.0, dolp_ * np.cos(2 * a), dolp_ * np.sin(2 * a)])
    return S


def to_counts(x, full_scale=3000.0, dark=40.0, bits=12, rng=None):
    """Intensity (0..1) → integer DN with a dark offset, optional Poisson noise, clipped to the bit depth."""
    dn = x * full_scale + dark
    if rng is not None:
        dn = rng.poisson(dn)
    dtype = np.uint8 if bits == 8 else np.uint16
    return np.clip(np.round(dn), 0, (1 << bits) - 1).astype(dtype)


def save(path, a):
    if str(path).endswith((".tif", ".tiff")):
        import tifffile

        tifffile.imwrite(path, a)
    else:
        from PIL import Image

        Image.fromarray(a).save(path)
    return path


def interior(size, ring=1.5):
    """Output pixels whose centre is more than ``ring`` px inside the image circle (radius size/2)."""
    c = (size - 1) / 2
    yy, xx = np.mgrid[0:size, 0:size]
    return np.hypot(xx - c, yy - c) <= size / 2 - ring


def circ_diff(a, b):
    """Difference of π-periodic angles [°], in (−90, 90]."""
    return (np.asarray(a) - np.asarray(b) + 90.0) % 180.0 - 90.0


CAL = FisheyeCalibration(cx=80.3, cy=63.6, radius_px=56.0, width=160, height=128)


def mosaic(h=128, w=160, aop=25.0, lit=True):
    """12-bit IMX250MZR mosaic of a polarized disc (DoLP 0.4) on a dark border."""
    yy, xx = np.mgrid[0:h, 0:w]
    inside = (np.hypot(xx - w / 2 + 0.3, yy - h / 2 + 0.6) <= 0.42 * w) & lit
    a = np.radians(aop)
    S = np.zeros((h, w, 3))
    S[inside] = [1.0, 0.4 * np.cos(2 * a), 0.4 * np.sin(2 * a)]
    chans = dict(zip((0, 45, 90, 135), (np.asarray(x) for x in analyzers_from_stokes(S))))
    raw = np.empty((h, w))
    for r in range(2):
        for c in range(2):
            raw[r::2, c::2] = chans[IMX250MZR_LAYOUT[r][c]][r::2, c::2]
    return np.round(raw * 3000 + 40).astype(np.uint16)
