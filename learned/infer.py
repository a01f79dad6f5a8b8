"""Run a trained Polar Transformer on a sequence folder: the head's position, the curve with σ, the solver's position.

Three outputs per sequence:

- the learned head: latitude, longitude from the point transformer's unit vector
  (:func:`physics.geodesy.latlon_from_unit_vector`);
- the learned curve: one elevation and σ per used frame [°] (σ calibrated by
  the map stored in the checkpoint's JSON, :mod:`learned.calibration`, when
  it has one);
- the learned curve → the shared solver (:func:`inversion.geolocate.geolocate`,
  the per-sample σ as weights): position, ellipse, modes.

Input handling (each says so in ``notes``): more frames than the model has
slots are subsampled evenly over the sequence; frames of another size are
area-averaged to the model's input size (square frames whose fisheye circle
fills the frame, as the libraries hold; any other camera geometry is
refused, since the model never saw it). Stokes frames become aop3 with
:func:`synth.aop3_from_stokes`, masked outside the image circle and where a
frame's own mask says so. Truth in ``sequence.json`` or frame headers is
never read here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch

from formats import InputError
from learned.checkpoint import CheckpointError, load_checkpoint
from learned.data import encode_time
from learned.model import PolarTransformer

#: The checkpoint shipped with the project (weights + JSON beside this module).
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "default.safetensors"
_FOV_TRAINED_DEG = 185.0


@dataclasses.dataclass(frozen=True)
class LearnedEstimate:
    """What the model says about one sequence.

    Attributes
    ----------
    head_lat_deg, head_lon_deg : float
        The point transformer's position [°].
    utc : numpy.ndarray of datetime64[ns] [K]
        Times of the frames the model used.
    frame_index : numpy.ndarray of int [K]
        Which frames of the sequence those are.
    elevation_deg, sigma_deg : numpy.ndarray [K]
        The learned curve and its per-sample 1-σ [°].
    geolocation : inversion.geolocate.Geolocation or None
        The shared solver on the learned curve (None when not asked for).
    notes : tuple of str
        What was done to the input (subsampling, resizing).
    checkpoint : str
    """

    head_lat_deg: float
    head_lon_deg: float
    utc: np.ndarray
    frame_index: np.ndarray
    elevation_deg: np.ndarray
    sigma_deg: np.ndarray
    geolocation: Any
    notes: tuple[str, ...]
    checkpoint: str


def load_model(checkpoint=None) -> tuple[PolarTransformer, str]:
    """The model of ``checkpoint`` (default: the shipped one), in eval mode.

    The σ calibration stored in its JSON (:mod:`learned.calibration`), if
    any, is attached as ``model.sigma_calibration`` and applied by
    :func:`predict_arrays`; a checkpoint without one gives the raw σ.
    """
    from learned.calibration import SigmaCalibration

    path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
    model, meta = load_checkpoint(path)
    try:
        model.sigma_calibration = SigmaCalibration.from_meta(meta)
    except ValueError as exc:
        raise CheckpointError(path.with_suffix(".json"), str(exc), "re-run python -m learned.calibration") from None
    return model.eval(), str(path)


def _check_camera(camera, where) -> None:
    h, w = camera.height, camera.width
    if h != w:
        raise InputError(where, f"frames are {h}×{w}; the learned model takes square fisheye frames",
                         "crop or re-ingest at a square --size, or use --method analytic")
    centred = abs(camera.cx - (w - 1) / 2) <= 0.5 and abs(camera.cy - (h - 1) / 2) <= 0.5
    fills = abs(camera.radius_px - w / 2) <= 0.02 * w
    if not (centred and fills and abs(camera.fov_deg - _FOV_TRAINED_DEG) <= 1.0):
        raise InputError(where, f"camera (cx {camera.cx}, cy {camera.cy}, radius {camera.radius_px} px, "
                         f"fov {camera.fov_deg}°) is not the centred, frame-filling {_FOV_TRAINED_DEG:g}° "
                         "fisheye the model was trained on", "re-ingest centred, or use --method analytic")


def aop3_frames(stokes: np.ndarray, masks: np.ndarray | None, fov_deg: float) -> np.ndarray:
    """Stokes [N, H, W, C] (+ masks [N, H, W]) → aop3 [N, 3, H, W], zero outside the image circle."""
    from synth import aop3_from_stokes, image_circle

    inside = image_circle(stokes.shape[1], stokes.shape[2], float(fov_deg))
    m = inside[None] if masks is None else (masks & inside[None])
    return aop3_from_stokes(stokes, np.broadcast_to(m, stokes.shape[:3]))


@torch.no_grad()
def predict_arrays(model: PolarTransformer, frames: np.ndarray, utc_s: np.ndarray,
                   mask: np.ndarray | None = None, *, calibrated: bool = True) -> dict[str, np.ndarray]:
    """The model on one sequence of aop3 frames [N ≤ seq_len, 3, H, W] and unix times [N] (numpy in, numpy out).

    ``sigma_deg`` is calibrated by ``model.sigma_calibration`` when the
    model carries one (:func:`load_model`) and ``calibrated``; raw otherwise.
    """
    from physics.geodesy import latlon_from_unit_vector

    n = len(utc_s)
    T = model.cfg.seq_len
    if n > T:
        raise ValueError(f"{n} frames but the model has {T} slots; subsample first (predict_sequence does)")
    m = np.ones(n, bool) if mask is None else np.asarray(mask, bool)
    t, doy = encode_time(utc_s, m)
    f = np.zeros((T, *frames.shape[1:]), np.float32)
    f[:n] = np.where(m[:, None, None, None], frames, 0.0)
    tt, mm = np.zeros(T, np.float32), np.zeros(T, bool)
    tt[:n], mm[:n] = t, m
    out = model(torch.from_numpy(f)[None], torch.from_numpy(tt)[None], torch.tensor([doy], dtype=torch.float32),
                torch.from_numpy(mm)[None])
    vec = out["vector"][0].double().numpy()
    lat, lon = latlon_from_unit_vector(vec)
    sigma = out["sigma_deg"][0, :n].double().numpy()
    cal = getattr(model, "sigma_calibration", None)
    if calibrated and cal is not None:
        sigma = cal.apply(sigma)
    return {"elevation_deg": out["elevation_deg"][0, :n].double().numpy(), "sigma_deg": sigma,
            "lat": float(lat), "lon": float(lon)}


def predict_sequence(folder, checkpoint=None, *, model: PolarTransformer | None = None, solve: bool = True,
                     region=None) -> LearnedEstimate:
    """The learned estimate of one sequence folder (see the module docstring).

    Raises
    ------
    InputError
        Missing or corrupt checkpoint, non-square or off-centre frames, and
        everything :func:`formats.read_sequence` rejects.
    """
    from formats import read_sequence

    if model is None:
        model, ckpt = load_model(checkpoint)
    else:
        ckpt = str(checkpoint) if checkpoint is not None else "(in memory)"
    seq = read_sequence(folder)
    _check_camera(seq.camera, seq.root / "sequence.json")
    notes = []
    n, T = len(seq), model.cfg.seq_len
    keep = np.arange(n)
    if n > T:
        keep = np.round(np.linspace(0, n - 1, T)).astype(int)
        notes.append(f"{n} frames: subsampled evenly to the model's {T} slots")
    frames, masks = [], []
    for i in keep:
        fr = seq.frame(int(i))
        frames.append(fr.stokes)
        masks.append(fr.mask if fr.mask is not None else np.ones(fr.shape, bool))
    stokes = np.stack(frames)
    h = stokes.shape[1]
    if h != model.cfg.image_size:
        notes.append(f"{h}×{h} frames: area-averaged to the model's {model.cfg.image_size}×{model.cfg.image_size} input")
    aop3 = aop3_frames(stokes, np.stack(masks), seq.camera.fov_deg)
    utc = seq.utc[keep]
    utc_s = utc.astype("datetime64[ns]").astype(np.int64) / 1e9
    p = predict_arrays(model, aop3, utc_s)
    geo = None
    if solve:
        geo = solve_curve(utc, p["elevation_deg"], p["sigma_deg"], region=region)
    return LearnedEstimate(head_lat_deg=p["lat"], head_lon_deg=p["lon"], utc=utc, frame_index=keep,
                           elevation_deg=p["elevation_deg"], sigma_deg=p["sigma_deg"], geolocation=geo,
                           notes=tuple(notes), checkpoint=ckpt)


def solve_curve(utc, elevation_deg, sigma_deg, *, region=None, mask=None):
    """The shared solver on a curve (NaN samples dropped; the learned σ weights the rest)."""
    import jax

    from inversion import geolocate

    e = np.asarray(elevation_deg, np.float64)
    used = np.isfinite(e)
    if mask is not None:
        used &= np.asarray(mask, bool)
    with jax.enable_x64(True):
        return geolocate(utc, np.clip(e, -90.0, 90.0), np.asarray(sigma_deg, np.float64), mask=used, region=region)


def fuse_with_analytic(est: LearnedEstimate, utc, elevation_deg, sigma_deg, used=None):
    """The learned curve fused with an analytic curve of the same sequence (all N frames).

    ``utc``, ``elevation_deg``, ``sigma_deg``, ``used`` are the analytic fit's
    per-frame arrays [N]; the learned samples are placed at
    ``est.frame_index`` (frames the model skipped, after subsampling, take the
    analytic value alone). Returns :class:`inversion.curve_fusion.FusedCurve`
    (per-sample inverse-variance, inflated by the disagreement χ²).
    """
    from inversion.curve_fusion import fuse_elevation_curves

    ea = np.asarray(elevation_deg, np.float64).copy()
    if used is not None:
        ea[~np.asarray(used, bool)] = np.nan
    n = ea.size
    if len(utc) != n or (est.frame_index.size and est.frame_index.max() >= n):
        raise ValueError(f"the analytic curve has {n} frames but the learned estimate indexes frame "
                         f"{int(est.frame_index.max())}: give both the same sequence")
    el, sl = np.full(n, np.nan), np.full(n, np.nan)
    el[est.frame_index], sl[est.frame_index] = est.elevation_deg, est.sigma_deg
    return fuse_elevation_curves(ea, sigma_deg, el, sl)


__all__ = ["DEFAULT_CHECKPOINT", "fuse_with_analytic", "LearnedEstimate", "load_model", "predict_sequence", "predict_arrays",
           "aop3_frames", "solve_curve"]
