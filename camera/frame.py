"""Ingesting one raw frame: read, subtract dark, gain, unflip, demosaic,
resample to the image circle, form Stokes.

Output S0 is in units of the sensor's full scale (DN / (2^bits − 1)),
after dark subtraction and gain, so 8-, 12- and 16-bit inputs compare.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from physics.stokes import IMX250MZR_LAYOUT, split_mosaic, stokes_from_analyzers
from camera.calibration import FisheyeCalibration
from camera.circle import estimate_circle
from camera.files import ANGLES, INPUT_KINDS, RawFrame, read_image
from camera.resample import resample_to_circle
from camera.sensor import (DEMOSAIC_METHODS, FLIPS, _positions, analyzers_bilinear, analyzers_superpixel,
                           saturation_valid, sensor_bit_depth, unflip)


@dataclasses.dataclass(frozen=True)
class IngestOptions:
    """How raw frames become Stokes frames.

    Attributes
    ----------
    size : int
        Output side [px] (the image circle's bounding square).
    demosaic : {"superpixel", "bilinear"}
    layout : 2×2 analyzer angles [°] of the sensor's own (un-flipped) readout.
    flip : {"none", "vertical", "horizontal", "both"}
        How stored files are mirrored relative to the sensor's readout.
    bit_depth : {8, 12, 16} or None (detect; see :func:`sensor_bit_depth`)
    input_kind : {"auto", "mosaic", "stack"}
    stack_order : analyzer angles [°] of a 4-channel image's channels.
    dark : path, number [DN at the sensor bit depth] or None
        Dark frame (raw, same size and format as the frames) or level, subtracted first.
    gain : 4 floats or None
        Gains for the 0°, 45°, 90°, 135° analyzers, applied after dark subtraction.
    mask_saturated : bool
        Drop and flag pixels at the sensor maximum.
    min_coverage : float
        An output pixel whose valid input covers less than this fraction of
        its area is flagged unusable [0..1].
    fov_deg : float
        Lens field of view [°] when the circle is estimated (a calibration file carries its own).
    circle_tolerance : float
        Largest allowed deviation of one frame's estimated circle (centre or
        radius) from the median over the frames, as a fraction of the radius.
    workers : int
        Frames processed at once (threads).
    """

    size: int = 64
    demosaic: str = "superpixel"
    layout: Any = IMX250MZR_LAYOUT
    flip: str = "none"
    bit_depth: int | None = None
    input_kind: str = "auto"
    stack_order: tuple[int, int, int, int] = ANGLES
    dark: str | float | None = None
    gain: tuple[float, float, float, float] | None = None
    mask_saturated: bool = True
    min_coverage: float = 0.25
    fov_deg: float = 185.0
    circle_tolerance: float = 0.01
    workers: int = 2

    def __post_init__(self):
        if isinstance(self.size, bool) or not isinstance(self.size, (int, np.integer)) or not 8 <= self.size <= 4096:
            raise ValueError(f"size must be an integer in 8..4096 (got {self.size!r})")
        if self.demosaic not in DEMOSAIC_METHODS:
            raise ValueError(f"demosaic must be one of {DEMOSAIC_METHODS} (got {self.demosaic!r})")
        if self.flip not in FLIPS:
            raise ValueError(f"flip must be one of {FLIPS} (got {self.flip!r})")
        if self.input_kind not in INPUT_KINDS:
            raise ValueError(f"input kind must be one of {INPUT_KINDS} (got {self.input_kind!r})")
        if sorted(int(a) for a in self.stack_order) != list(ANGLES):
            raise ValueError(f"stack order must hold 0, 45, 90, 135 once each (got {self.stack_order!r})")
        split_mosaic(np.zeros((2, 2)), self.layout)  # validates the layout
        object.__setattr__(self, "layout", tuple(tuple(int(a) for a in row) for row in self.layout))
        if self.gain is not None:
            g = tuple(float(x) for x in self.gain)
            if len(g) != 4 or not all(np.isfinite(x) and x > 0 for x in g):
                raise ValueError(f"gain must be 4 positive numbers for 0°, 45°, 90°, 135° (got {self.gain!r})")
            object.__setattr__(self, "gain", g)
        if not 0.0 < self.min_coverage <= 1.0:
            raise ValueError(f"min_coverage must be in (0, 1] (got {self.min_coverage})")
        if int(self.workers) < 1:
            raise ValueError(f"workers must be >= 1 (got {self.workers})")


@dataclasses.dataclass
class FrameResult:
    """One ingested frame before writing."""

    stokes: np.ndarray  # float32 [size, size, 3]
    mask: np.ndarray  # bool [size, size]
    circle_raw: tuple[float, float, float]  # (cx, cy, radius) in raw-file pixel coordinates [px]
    bits: int
    raw_shape: tuple[int, int]
    saturated_fraction: float


@dataclasses.dataclass
class _Sensor:
    """The raw data of one frame on the demosaiced grid, plus how that grid maps to the file."""

    analyzers: tuple[np.ndarray, ...]  # (I0, I45, I90, I135) [h, w], raw DN (float or int views)
    valid: np.ndarray | None  # bool [h, w] or None when nothing is saturated
    bits: int
    raw_shape: tuple[int, int]  # file image (H, W)
    scale: float  # grid px per raw px (0.5 for the super-pixel grid)
    offset: float  # grid coordinate = scale·raw + offset, after un-flipping
    saturated_fraction: float
    channel_offsets: tuple[tuple[float, float], ...] | None = None  # see resample_to_circle


def _load_dark(dark, opts: IngestOptions, shape: tuple[int, ...], bits: int, shift: int):
    """The dark level in DN (right-aligned), as a scalar or an un-flipped float32 array."""
    if dark is None:
        return None
    if isinstance(dark, (int, float, np.floating, np.integer)):
        return float(dark)
    path = Path(dark)
    d = read_image(path)
    if d.shape != shape:
        raise ValueError(f"{path}: dark frame is {d.shape} but the frames are {shape}; take a dark frame "
                         "with the same camera settings")
    d_bits, d_shift = sensor_bit_depth(d, bits, str(path))
    return unflip((d >> d_shift) if d_shift else d, opts.flip).astype(np.float32)


def _read_sensor(frame: RawFrame, opts: IngestOptions, dark_cache: dict) -> _Sensor:
    name = frame.name
    imgs = [read_image(p) for p in frame.paths]
    if len(imgs) == 4:
        shapes = {a.shape for a in imgs}
        if len(shapes) != 1 or imgs[0].ndim != 2:
            raise ValueError(f"{name}: the four analyzer files of frame {frame.key!r} must be mono images "
                             f"of one size (got {[a.shape for a in imgs]})")
        raw = np.stack(imgs, axis=-1)
        order = ANGLES
    else:
        raw = imgs[0]
        order = tuple(int(a) for a in opts.stack_order)
    stack = raw.ndim == 3
    if raw.ndim not in (2, 3):
        raise ValueError(f"{name}: not an image (array shape {raw.shape})")
    if stack and (raw.shape[-1] != 4 or opts.input_kind == "mosaic"):
        raise ValueError(f"{name}: image has {raw.shape[-1]} channels but a raw mosaic is single-channel "
                         "(a 4-channel image is read as an I0, I45, I90, I135 stack unless --input mosaic)")
    if not stack and opts.input_kind == "stack":
        raise ValueError(f"{name}: --input stack needs a 4-channel image or four files <stem>_0/_45/_90/_135")
    h, w = raw.shape[:2]
    if not stack and (h % 2 or w % 2):
        raise ValueError(f"{name}: raw mosaic is {w}x{h}; a 2x2 polarization mosaic needs an even width "
                         "and height (was it cropped or resized?)")
    bits, shift = sensor_bit_depth(raw, opts.bit_depth, name)
    if dark_cache.get("bits", bits) != bits:
        raise ValueError(f"{name}: looks {bits}-bit but {dark_cache['bits_from']} looked "
                         f"{dark_cache['bits']}-bit; pass --bit-depth to say which")
    if shift:
        raw = raw >> shift
    raw = unflip(raw, opts.flip)
    vmax = (1 << bits) - 1
    sat = (raw >= vmax) if opts.mask_saturated and int(raw.max()) >= vmax else None
    n_sat = int(np.count_nonzero(sat)) if sat is not None else 0
    key = ("dark", bits, shift, raw.shape)
    if key not in dark_cache:
        dark_cache[key] = _load_dark(opts.dark, opts, raw.shape, bits, shift)
    dark = dark_cache[key]
    if dark is not None:
        raw = raw.astype(np.float32) - dark
    if stack:
        chans = dict(zip(order, (raw[..., i] for i in range(4))))
        analyzers = tuple(chans[a] for a in ANGLES)
        valid = ~sat.any(axis=-1) if n_sat else None
        scale, offset = 1.0, 0.0
        chan_off = None
    elif opts.demosaic == "superpixel":
        analyzers = analyzers_superpixel(raw, opts.layout)
        valid = saturation_valid(sat, "superpixel") if n_sat else None
        scale, offset = 0.5, -0.25  # super-pixel j spans raw pixels 2j, 2j+1: centre 2j + ½
        # Analyzer a sits at raw (2k + c, 2j + r) for its cell position (r, c): grid (k + (c − ½)/2, …).
        pos = _positions(opts.layout)
        chan_off = tuple(((pos[a][1] - 0.5) / 2, (pos[a][0] - 0.5) / 2) for a in ANGLES)
    else:
        analyzers = analyzers_bilinear(raw, opts.layout)
        valid = saturation_valid(sat, "bilinear") if n_sat else None
        scale, offset = 1.0, 0.0
        chan_off = None
    frac = n_sat / raw.size if raw.size else 0.0
    return _Sensor(analyzers=analyzers, valid=valid, bits=bits, raw_shape=(h, w), scale=scale,
                   offset=offset, saturated_fraction=frac, channel_offsets=chan_off)


def _file_to_grid(x: float, y: float, r: float, s: _Sensor, flip: str) -> tuple[float, float, float]:
    h, w = s.raw_shape
    if flip in ("horizontal", "both"):
        x = (w - 1) - x
    if flip in ("vertical", "both"):
        y = (h - 1) - y
    return s.scale * x + s.offset, s.scale * y + s.offset, s.scale * r


def _grid_to_file(x: float, y: float, r: float, s: _Sensor, flip: str) -> tuple[float, float, float]:
    h, w = s.raw_shape
    x, y, r = (x - s.offset) / s.scale, (y - s.offset) / s.scale, r / s.scale
    if flip in ("horizontal", "both"):
        x = (w - 1) - x
    if flip in ("vertical", "both"):
        y = (h - 1) - y
    return x, y, r


def ingest_frame(frame: RawFrame, opts: IngestOptions, calibration: FisheyeCalibration | None = None,
                 circle_guess: tuple[float, float, float] | None = None, _cache: dict | None = None) -> FrameResult:
    """Turn one raw frame into a ``size × size`` Stokes frame with its usable-pixel mask.

    The image circle comes from ``calibration`` or, without one, from
    :func:`camera.circle.estimate_circle` on this frame's S0 (seeded
    with ``circle_guess``, raw-file pixel coordinates, when given: another
    frame's circle). Errors name the frame's file.
    """
    cache = {} if _cache is None else _cache
    s = _read_sensor(frame, opts, cache)
    name = frame.name
    if calibration is not None:
        h, w = s.raw_shape
        if calibration.width is not None and calibration.height is not None and \
                (calibration.width, calibration.height) != (w, h):
            raise ValueError(f"{name}: image is {w}x{h} but the calibration is for "
                             f"{calibration.width}x{calibration.height}")
        cx, cy, r = _file_to_grid(calibration.cx, calibration.cy, calibration.radius_px, s, opts.flip)
    else:
        # Circle from S0 ∝ I0 + I45 + I90 + I135 (the scale does not matter for the edge).
        total = np.zeros(s.analyzers[0].shape, np.float32)
        for a in s.analyzers:
            total += a
        guess = None if circle_guess is None else _file_to_grid(*circle_guess, s, opts.flip)
        est = estimate_circle(total, name=name, guess=guess)
        cx, cy, r = est.cx, est.cy, est.radius_px
    vmax = float((1 << s.bits) - 1)
    means, coverage = resample_to_circle(s.analyzers, cx, cy, r, opts.size, s.valid, s.channel_offsets)
    means /= vmax
    if opts.gain is not None:
        means *= np.asarray(opts.gain)[:, None, None]
    stokes = np.array(stokes_from_analyzers(*means), dtype=np.float32)
    n = opts.size
    c = (n - 1) / 2.0
    yy, xx = np.mgrid[0:n, 0:n]
    inside = np.hypot(xx - c, yy - c) <= n / 2.0
    mask = (coverage >= opts.min_coverage) & inside
    stokes[~mask] = 0.0
    return FrameResult(stokes=stokes, mask=mask, circle_raw=_grid_to_file(cx, cy, r, s, opts.flip),
                       bits=s.bits, raw_shape=s.raw_shape, saturated_fraction=s.saturated_fraction)
