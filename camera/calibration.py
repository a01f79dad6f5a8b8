"""Fisheye calibration: the lens's image circle on the raw sensor image.

The upward-looking camera of docs/design.md is an equidistant fisheye: a ray at
in-water zenith angle θ lands at radius ``r = f·θ`` from the optical centre,
``f = radius_px / (fov/2)``. Ingesting raw frames needs that centre and the
image-circle radius. They come from a calibration file (TOML, below) or are
estimated from the image itself: outside the lens's circle the sensor sees
nothing but its own dark level, so S0 shows a bright disc on a dark border.

Calibration file (all pixel numbers in the coordinates of the raw image as
stored in the file, before any ``--flip``; (0, 0) is the centre of the top
left pixel, x = column to the right, y = row downward)::

    # polargeo fisheye calibration
    [fisheye]
    projection = "equidistant"
    fov_deg = 185.0          # full field of view [°]
    cx = 1224.3              # optical centre, column [px]
    cy = 1022.8              # optical centre, row [px]
    radius_px = 826.0        # image-circle radius at θ = fov/2 [px]
    width = 2448             # raw image size these numbers refer to [px] (optional)
    height = 2048

    [sensor]                 # optional
    dark = "dark.tiff"       # dark frame (path relative to this file) or a level [DN]
    gain = [1.0, 1.0, 1.0, 1.0]   # per-analyzer gain for 0°, 45°, 90°, 135°
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path


from formats import read_toml, write_text

_FISHEYE_KEYS = {"projection", "fov_deg", "cx", "cy", "radius_px", "width", "height"}
_SENSOR_KEYS = {"dark", "gain"}


@dataclasses.dataclass(frozen=True)
class FisheyeCalibration:
    """Centre and radius of the fisheye's image circle on the raw image.

    Attributes
    ----------
    cx, cy : float
        Optical centre, column and row, in raw-file pixel coordinates [px].
    radius_px : float
        Image-circle radius (θ = fov/2) [px].
    fov_deg : float
        Full field of view [°] (185° for the Fujinon FE185C057HA-1).
    projection : str
        ``"equidistant"`` (the only one implemented, docs/design.md).
    width, height : int or None
        Size of the raw image these numbers refer to [px]; checked against
        the frames when given.
    dark : str, float or None
        Dark frame path (resolved relative to the calibration file) or a
        dark level [DN].
    gain : tuple of 4 floats or None
        Gains for the 0°, 45°, 90°, 135° analyzers [unitless].
    """

    cx: float
    cy: float
    radius_px: float
    fov_deg: float = 185.0
    projection: str = "equidistant"
    width: int | None = None
    height: int | None = None
    dark: str | float | None = None
    gain: tuple[float, float, float, float] | None = None

    def __post_init__(self):
        for name in ("cx", "cy", "radius_px", "fov_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number (got {v!r})")
        if self.radius_px <= 0:
            raise ValueError(f"radius_px must be > 0 (got {self.radius_px})")
        if not 0 < self.fov_deg <= 360:
            raise ValueError(f"fov_deg must be in (0, 360] (got {self.fov_deg})")
        if self.projection != "equidistant":
            raise ValueError(f"unknown projection {self.projection!r}: only 'equidistant'")
        if self.gain is not None:
            g = tuple(float(x) for x in self.gain)
            if len(g) != 4 or not all(math.isfinite(x) and x > 0 for x in g):
                raise ValueError(f"gain must be 4 positive numbers for 0°, 45°, 90°, 135° (got {self.gain!r})")
            object.__setattr__(self, "gain", g)


def read_calibration(path: str | os.PathLike) -> FisheyeCalibration:
    """Read a fisheye calibration TOML file (format in the module docstring).

    Raises
    ------
    OSError
        The file is missing.
    ValueError
        Invalid TOML, unknown or missing keys, bad values; the message names the file.
    """
    path = Path(path)
    doc = read_toml(path, "calibration file")
    unknown_tables = set(doc) - {"fisheye", "sensor"}
    if unknown_tables:
        raise ValueError(f"{path}: unknown table(s) {sorted(unknown_tables)}; expected [fisheye] and optional [sensor]")
    fe = doc.get("fisheye")
    if not isinstance(fe, dict):
        raise ValueError(f"{path}: missing [fisheye] table with cx, cy, radius_px")
    bad = set(fe) - _FISHEYE_KEYS
    if bad:
        raise ValueError(f"{path}: unknown [fisheye] key(s) {sorted(bad)}; expected {sorted(_FISHEYE_KEYS)}")
    missing = {"cx", "cy", "radius_px"} - set(fe)
    if missing:
        raise ValueError(f"{path}: [fisheye] needs {sorted(missing)}")
    sensor = doc.get("sensor", {})
    if not isinstance(sensor, dict):
        raise ValueError(f"{path}: [sensor] must be a table")
    bad = set(sensor) - _SENSOR_KEYS
    if bad:
        raise ValueError(f"{path}: unknown [sensor] key(s) {sorted(bad)}; expected {sorted(_SENSOR_KEYS)}")
    dark = sensor.get("dark")
    if isinstance(dark, str):
        dark = str((path.parent / dark).resolve()) if not os.path.isabs(dark) else dark
    elif dark is not None and (isinstance(dark, bool) or not isinstance(dark, (int, float))):
        raise ValueError(f"{path}: [sensor] dark must be a file path or a number (got {dark!r})")
    for k in ("width", "height"):
        if k in fe and (isinstance(fe[k], bool) or not isinstance(fe[k], int) or fe[k] < 1):
            raise ValueError(f"{path}: [fisheye] {k} must be a positive integer (got {fe[k]!r})")
    try:
        return FisheyeCalibration(
            cx=fe["cx"], cy=fe["cy"], radius_px=fe["radius_px"],
            fov_deg=fe.get("fov_deg", 185.0), projection=fe.get("projection", "equidistant"),
            width=fe.get("width"), height=fe.get("height"),
            dark=float(dark) if isinstance(dark, (int, float)) else dark,
            gain=sensor.get("gain"))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def write_calibration(path: str | os.PathLike, cal: FisheyeCalibration, comment: str | None = None) -> Path:
    """Write ``cal`` as a calibration TOML file (atomically)."""
    path = Path(path)
    lines = ["# polargeo fisheye calibration: pixel coordinates of the raw image as stored,",
             "# (0, 0) = centre of the top-left pixel, x = column, y = row."]
    if comment:
        lines += [f"# {line}" for line in comment.splitlines()]
    lines += ["[fisheye]",
              f'projection = "{cal.projection}"',
              f"fov_deg = {float(cal.fov_deg)!r}",
              f"cx = {float(cal.cx)!r}",
              f"cy = {float(cal.cy)!r}",
              f"radius_px = {float(cal.radius_px)!r}"]
    if cal.width is not None:
        lines.append(f"width = {int(cal.width)}")
    if cal.height is not None:
        lines.append(f"height = {int(cal.height)}")
    sensor = []
    if isinstance(cal.dark, str):
        sensor.append(f"dark = {_toml_string(cal.dark)}")
    elif cal.dark is not None:
        sensor.append(f"dark = {float(cal.dark)!r}")
    if cal.gain is not None:
        sensor.append("gain = [" + ", ".join(repr(float(g)) for g in cal.gain) + "]")
    if sensor:
        lines += ["", "[sensor]"] + sensor
    write_text(path, "\n".join(lines) + "\n")
    return path


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
