"""Step 1 of the frame fit: the usable pixels of each frame, binned for the kernel (NumPy, before tracing).

Saturated, occluded, dark and out-of-circle pixels are masked, then the
Stokes images are averaged over blocks: Stokes parameters are additive, so
binning a smooth sky pattern loses almost no information and cuts the
kernel's cost by the binning factor squared. :func:`prepare_frames` checks the
input and pads the stack to whole calls of the compiled kernel.
"""

from __future__ import annotations

from numbers import Integral

import numpy as np

from physics.fisheye import FisheyeCamera, pixel_polar

#: Binned fitting resolution [px] (64x64 frames are binned 2x2).
DEFAULT_FIT_SIZE = 32
#: Frames per call of a compiled kernel (the last call is padded with copies of the last frame).
_CHUNK = 16


def usable_pixels(stokes, camera: FisheyeCamera, masks=None) -> np.ndarray:
    """Pixels a fit may use: inside the image circle, finite, lit (S0 > 0), and in the mask.

    Parameters
    ----------
    stokes : array [N, H, W, C]
        Stokes frames (C ≥ 3).
    camera : FisheyeCamera
    masks : bool array [N, H, W], optional
        False for saturated/occluded pixels (a frame's ``mask`` channel).

    Returns
    -------
    numpy.ndarray of bool [N, H, W]
    """
    stokes = np.asarray(stokes)
    _, _, inside = pixel_polar(camera)
    ok = np.all(np.isfinite(stokes[..., :3]), axis=-1) & (stokes[..., 0] > 0) & np.asarray(inside)[None]
    if masks is not None:
        ok &= np.asarray(masks, dtype=bool)
    return ok


def bin_frames(stokes, usable, camera: FisheyeCamera, factor: Integral):
    """Average the usable pixels' Stokes vectors over factor×factor blocks.

    Returns
    -------
    stokes_b : numpy.ndarray [N, H/f, W/f, 3]
        Mean Stokes of the usable pixels of each block.
    usable_b : numpy.ndarray of bool [N, H/f, W/f]
        Blocks with at least half their pixels usable.
    camera_b : FisheyeCamera
        The binned camera: block centres as pixel centres, cx' = (cx + ½)/f − ½,
        radius' = radius/f (the same rays as the original block centres).
    """
    f = int(factor)
    stokes, usable = np.asarray(stokes), np.asarray(usable, dtype=bool)
    n, h, w = usable.shape
    hb, wb = h // f, w // f
    s = np.where(usable[..., None], stokes[..., :3], 0.0)[:, : hb * f, : wb * f]
    cnt = usable[:, : hb * f, : wb * f].reshape(n, hb, f, wb, f).sum(axis=(2, 4))
    sb = s.reshape(n, hb, f, wb, f, 3).sum(axis=(2, 4)) / np.maximum(cnt, 1)[..., None]
    cam = camera if f == 1 else FisheyeCamera(height=hb, width=wb, fov_deg=camera.fov_deg,
                                              cx=(camera.cx + 0.5) / f - 0.5,
                                              cy=(camera.cy + 0.5) / f - 0.5,
                                              radius_px=camera.radius_px / f)
    return sb, cnt * 2 >= f * f, cam



def prepare_frames(stokes, camera: FisheyeCamera, masks=None, fit_size: Integral | None = DEFAULT_FIT_SIZE):
    """Check, mask and bin Stokes frames for a kernel: (stokes_b, usable_b, binned camera, N).

    The outputs are padded to a multiple of the kernel's chunk of frames.
    """
    S = np.asarray(stokes, dtype=np.float64)
    if S.ndim == 3:
        S = S[None]
        masks = None if masks is None else np.asarray(masks)[None]
    if S.ndim != 4 or S.shape[-1] < 3:
        raise ValueError(f"stokes must be [N, H, W, 3 or 4] (got shape {S.shape})")
    if S.shape[1:3] != (camera.height, camera.width):
        raise ValueError(f"frames are {S.shape[1]}x{S.shape[2]} px but the camera is "
                         f"{camera.height}x{camera.width}; give the camera of these frames")
    if masks is not None and np.shape(masks) != S.shape[:3]:
        raise ValueError(f"masks must be [N, H, W] = {S.shape[:3]} (got {np.shape(masks)})")
    usable = usable_pixels(S, camera, masks)
    factor = 1 if not fit_size else max(1, camera.width // int(fit_size))
    sb, ub, cam_b = bin_frames(S, usable, camera, factor)
    n = S.shape[0]
    pad = (-n) % _CHUNK
    if pad:
        sb = np.concatenate([sb, np.repeat(sb[-1:], pad, axis=0)])
        ub = np.concatenate([ub, np.repeat(ub[-1:], pad, axis=0)])
    return sb, ub, cam_b, n



__all__ = ["DEFAULT_FIT_SIZE", "bin_frames", "prepare_frames", "usable_pixels"]
