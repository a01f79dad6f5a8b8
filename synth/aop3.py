"""The aop3 frame representation and its exact in-plane rotation.

aop3 is float32 ``[3, H, W]`` = (cos 2θ, sin 2θ, DoLP) in the project's
image frame (AoP θ from +x = +col toward +y = −row), zero outside the
fisheye circle and wherever the AoP is undefined. The doubled angle makes
the representation continuous across θ = ±90°.

Rotation. For a level camera a heading change Δ only rotates the picture:
a ray from azimuth α lands at image polar angle φ = 90° + (α − h), so at
heading h + Δ the pixel at φ shows what the pixel at φ + Δ showed at h,
and the polarization direction turns with it, θ' = θ − Δ: the Stokes
reference frame rotated by ψ = Δ (:func:`physics.stokes.rotate_linear_components`).
Pixels are resampled bilinearly, normalized over the defined pixels, so the
circle's rim does not darken; (cos 2θ, sin 2θ) is renormalized to unit
length after interpolation.
"""

from __future__ import annotations

import functools

import numpy as np

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.stokes import aop_deg, dolp, rotate_linear_components

__all__ = ["aop3_from_stokes", "stokes_from_aop3", "rotate_aop3", "image_circle"]


@functools.lru_cache(maxsize=16)
def image_circle(height: int, width: int, fov_deg: float = 185.0) -> np.ndarray:
    """bool [H, W]: pixels inside the fisheye image circle of a centred square camera."""
    _, _, inside = pixel_polar(FisheyeCamera(height=int(height), width=int(width), fov_deg=float(fov_deg)))
    out = np.asarray(inside, dtype=bool)
    out.setflags(write=False)
    return out


def aop3_from_stokes(stokes, mask=None) -> np.ndarray:
    """aop3 ``[..., 3, H, W]`` from Stokes ``[..., H, W, 3 or 4]`` (image frame).

    Parameters
    ----------
    stokes : array [..., H, W, 3] or [..., H, W, 4]
        (S0, S1, S2[, S3]).
    mask : array of bool [..., H, W], optional
        Usable pixels; others become 0.

    Returns
    -------
    numpy.ndarray, float32 [..., 3, H, W]
        (cos 2θ, sin 2θ, DoLP); 0 where S0 ≤ 0, S1 = S2 = 0 or masked.
    """
    S = np.asarray(stokes, dtype=np.float32)
    if S.ndim < 3 or S.shape[-1] not in (3, 4):
        raise ValueError(f"stokes must be [..., H, W, 3 or 4] (got shape {S.shape})")
    theta = np.radians(np.asarray(aop_deg(S), dtype=np.float64))
    p = np.asarray(dolp(S), dtype=np.float32)
    defined = (S[..., 0] > 0) & ((S[..., 1] != 0) | (S[..., 2] != 0))
    if mask is not None:
        defined &= np.asarray(mask, dtype=bool)
    out = np.stack([np.cos(2 * theta), np.sin(2 * theta), np.clip(p, 0.0, 1.0)], axis=-3).astype(np.float32)
    return np.where(defined[..., None, :, :], out, 0.0).astype(np.float32)


def stokes_from_aop3(aop3, fov_deg: float = 185.0) -> np.ndarray:
    """Stokes ``[..., H, W, 3]`` with S0 = 1 inside the image circle: S1 = DoLP·cos 2θ, S2 = DoLP·sin 2θ."""
    a = np.asarray(aop3, dtype=np.float32)
    if a.ndim < 3 or a.shape[-3] != 3:
        raise ValueError(f"aop3 must be [..., 3, H, W] (got shape {a.shape})")
    inside = image_circle(a.shape[-2], a.shape[-1], float(fov_deg)).astype(np.float32)
    s0 = np.broadcast_to(inside, a.shape[:-3] + a.shape[-2:])
    return np.stack([s0, a[..., 2, :, :] * a[..., 0, :, :] * s0, a[..., 2, :, :] * a[..., 1, :, :] * s0],
                    axis=-1).astype(np.float32)


@functools.lru_cache(maxsize=16)
def _grid(height: int, width: int):
    rows, cols = np.mgrid[0:height, 0:width]
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    return (cols - cx).ravel().astype(np.float32), (cy - rows).ravel().astype(np.float32), cx, cy


@functools.lru_cache(maxsize=720)
def _rotation_table(height: int, width: int, delta_deg: float):
    """Bilinear source pixels and weights of a rotation by ``delta_deg`` (cached: streams reuse angles).

    Returns linear indices int32 [4, P] and weights float32 [4, P]
    (0 for neighbours outside the image).
    """
    x, y, cx, cy = _grid(height, width)
    a = np.radians(delta_deg)
    ca, sa = np.float32(np.cos(a)), np.float32(np.sin(a))
    col = (ca * x - sa * y) + np.float32(cx)      # source of each output pixel: polar angle φ + Δ
    row = np.float32(cy) - (sa * x + ca * y)
    c0, r0 = np.floor(col), np.floor(row)
    fc, fr = col - c0, row - r0
    c0, r0 = c0.astype(np.int32), r0.astype(np.int32)
    lins, wgts = [], []
    for dr, dc, wgt in ((0, 0, (1 - fr) * (1 - fc)), (0, 1, (1 - fr) * fc),
                        (1, 0, fr * (1 - fc)), (1, 1, fr * fc)):
        rr, cc = r0 + dr, c0 + dc
        inb = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
        lins.append(np.where(inb, rr * width + cc, 0).astype(np.int32))
        wgts.append((wgt * inb).astype(np.float32))
    lin, w = np.stack(lins), np.stack(wgts)
    lin.setflags(write=False)
    w.setflags(write=False)
    return lin, w


def rotate_aop3(frame, delta_deg) -> np.ndarray:
    """The aop3 frame seen after the camera heading changed by ``delta_deg`` (level camera).

    Parameters
    ----------
    frame : array [3, H, W] or [T, 3, H, W]
        aop3 frame(s).
    delta_deg : float or array [T]
        Heading change Δ [°] (new heading − old heading); image content
        moves to polar angle φ − Δ and the AoP becomes θ − Δ.

    Returns
    -------
    numpy.ndarray, float32, the shape of ``frame``.
    """
    f = np.asarray(frame, dtype=np.float32)
    single = f.ndim == 3
    if single:
        f = f[None]
    if f.ndim != 4 or f.shape[1] != 3:
        raise ValueError(f"frame must be aop3 [3, H, W] or [T, 3, H, W] (got shape {np.shape(frame)})")
    t, _, h, w = f.shape
    delta = np.broadcast_to(np.asarray(delta_deg, dtype=np.float64), (t,))
    p = h * w
    # Channels last with the validity premultiplied, frames flattened: one gather per
    # neighbour gives numerator and denominator of the normalized interpolation.
    valid = ((f[:, 0] ** 2 + f[:, 1] ** 2) > 0.25).astype(np.float32)
    stack = np.empty((t, h, w, 4), dtype=np.float32)
    stack[..., :3] = (f * valid[:, None]).transpose(0, 2, 3, 1)
    stack[..., 3] = valid
    stack = stack.reshape(t * p, 4)
    tables = [_rotation_table(h, w, float(d) % 360.0) for d in delta]
    lin = np.stack([tb[0] for tb in tables]) + (np.arange(t, dtype=np.int32) * p)[:, None, None]   # [T, 4, P]
    wgt = np.stack([tb[1] for tb in tables])                                                      # [T, 4, P]
    acc = np.einsum("tkp,tkpc->tpc", wgt, np.take(stack, lin.ravel(), axis=0).reshape(t, 4, p, 4))
    den = acc[..., 3]
    x, y, _, _ = _grid(h, w)
    ok = (den > 0.5) & (np.hypot(x, y) <= 0.5 * w)[None]     # the image circle maps onto itself
    out = np.where(ok[..., None], acc[..., :3] / np.maximum(den, 1e-12)[..., None], 0.0)
    norm = np.hypot(out[..., 0], out[..., 1])
    unit = np.where(norm > 0, 1.0 / np.maximum(norm, 1e-12), 0.0)
    cs, sn = out[..., 0] * unit, out[..., 1] * unit
    two = np.radians(2.0 * delta)[:, None]
    c2, s2 = rotate_linear_components(cs, sn, np.cos(two), np.sin(two))
    res = np.stack([c2, s2, out[..., 2]], axis=1).astype(np.float32).reshape(t, 3, h, w)
    return res[0] if single else res
