"""The upward-looking equidistant fisheye: pixels ↔ in-water directions.

Conventions (docs/design.md): image arrays are ``[row, col]``, row 0 at the top;
image x = +col, image y = −row. An equidistant lens maps in-water zenith
angle θ to image radius ``r = f·θ`` with ``f = radius_px / (fov/2)``. With the
camera heading ``h`` (azimuth of the world direction shown as image-up), a
ray from azimuth α lands at image polar angle ``φ = 90° + (α − h)`` measured
from +x toward +y (counter-clockwise as displayed). The meridional direction
e_θ maps to the image's radial direction and e_α to its counter-clockwise
tangential direction, so an E-field ``cos β·e_θ + sin β·e_α`` shows
AoP = φ + β.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp

from physics.validate import require_range


@dataclasses.dataclass(frozen=True)
class FisheyeCamera:
    """An equidistant fisheye looking straight up.

    Parameters
    ----------
    height, width : int
        Image size [px].
    fov_deg : float
        Full field of view [°] (default 185°, Fujinon FE185C057HA-1).
    cx, cy : float or None
        Optical centre in pixel coordinates (col, row) [px]; default the
        image centre ``((width−1)/2, (height−1)/2)``.
    radius_px : float or None
        Image-circle radius, the radius at θ = fov/2 [px]; default ``width/2``.
    projection : str
        Only ``"equidistant"`` is implemented.
    """

    height: int = 64
    width: int = 64
    fov_deg: float = 185.0
    cx: float | None = None
    cy: float | None = None
    radius_px: float | None = None
    projection: str = "equidistant"

    def __post_init__(self):
        if int(self.height) < 1 or int(self.width) < 1:
            raise ValueError(f"image size must be positive (got {self.height}x{self.width})")
        require_range("fov_deg", self.fov_deg, 0.0, 360.0, lo_open=True, unit="°")
        if self.projection != "equidistant":
            raise ValueError(f"unknown projection {self.projection!r}: only 'equidistant'")
        if self.cx is None:
            object.__setattr__(self, "cx", (self.width - 1) / 2.0)
        if self.cy is None:
            object.__setattr__(self, "cy", (self.height - 1) / 2.0)
        if self.radius_px is None:
            object.__setattr__(self, "radius_px", self.width / 2.0)
        require_range("radius_px", self.radius_px, 0.0, None, lo_open=True, unit=" px")

    @classmethod
    def square(cls, size: int, fov_deg: float = 185.0) -> "FisheyeCamera":
        """A centred size×size camera whose image circle touches the edges."""
        return cls(height=int(size), width=int(size), fov_deg=float(fov_deg))

    @property
    def focal_px_per_rad(self) -> float:
        """Equidistant focal length f = radius / (fov/2) [px/rad]."""
        return self.radius_px / math.radians(self.fov_deg / 2.0)

    def to_dict(self) -> dict[str, Any]:
        """The ``camera`` block of ``sequence.json``."""
        return {"projection": self.projection, "fov_deg": float(self.fov_deg),
                "cx": float(self.cx), "cy": float(self.cy),
                "radius_px": float(self.radius_px),
                "height": int(self.height), "width": int(self.width)}

    @classmethod
    def from_dict(cls, d: dict[str, Any], height: int | None = None,
                  width: int | None = None) -> "FisheyeCamera":
        """Inverse of :meth:`to_dict`; frame size may come from the frames instead."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown camera keys {sorted(unknown)}; expected {sorted(known)}")
        kw = dict(d)
        if height is not None:
            kw["height"] = int(height)
        if width is not None:
            kw["width"] = int(width)
        return cls(**kw)


def pixel_polar(camera: FisheyeCamera, offset_px=(0.0, 0.0)):
    """Image-plane polar coordinates of every pixel centre (or of one point offset from each).

    Parameters
    ----------
    camera : FisheyeCamera
    offset_px : (dx, dy)
        A point of each pixel's footprint relative to its centre [px]
        (column and row; the footprint is [−½, ½]²).

    Returns
    -------
    zenith_deg : Array [H, W]
        In-water zenith angle θ of the ray imaged at the pixel [°].
    phi_deg : Array [H, W]
        Image polar angle φ from +x (right) toward +y (up) [°], in (−180, 180].
    inside : Array [H, W] of bool
        True inside the image circle (θ ≤ fov/2).
    """
    return _pixel_polar(camera, (float(offset_px[0]), float(offset_px[1])))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _pixel_polar(camera: FisheyeCamera, offset_px: tuple[float, float]):
    """:func:`pixel_polar` as one compiled program per camera (host callers: one compile, not a dozen)."""
    rows = jnp.arange(camera.height, dtype=float)[:, None]
    cols = jnp.arange(camera.width, dtype=float)[None, :]
    x = cols + offset_px[0] - camera.cx
    y = -(rows + offset_px[1] - camera.cy)
    r = jnp.hypot(x, y)
    zenith = jnp.degrees(r / camera.focal_px_per_rad)
    phi = jnp.degrees(jnp.arctan2(y, x))
    inside = zenith <= camera.fov_deg / 2.0
    return zenith, phi, inside


def image_phi_from_azimuth(azimuth_deg, heading_deg):
    """Image polar angle φ = 90° + (α − h) of a ray from azimuth α [°]."""
    return 90.0 + (azimuth_deg - heading_deg)


def azimuth_from_image_phi(phi_deg, heading_deg):
    """World azimuth α = φ − 90° + h of the ray imaged at polar angle φ [°], in [0, 360)."""
    return jnp.mod(phi_deg - 90.0 + heading_deg, 360.0)
