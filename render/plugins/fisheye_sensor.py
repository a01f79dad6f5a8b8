"""``fisheye``: an upward-looking equidistant fisheye sensor (Mitsuba plugin).

The mapping is exactly :func:`physics.fisheye.pixel_polar` (docs/design.md,
"Conventions"): a film position (col, row) relative to the optical centre
``(cx, cy)`` has image coordinates ``x = col − cx``, ``y = −(row − cy)``,
radius ``r = f·θ`` with ``f = radius_px/(fov/2)`` (θ the in-water zenith
angle) and polar angle ``φ = atan2(y, x)``; the ray leaves toward azimuth
``α = φ − 90° + h`` (h the heading: the azimuth shown as image-up).

World frame of every scene in this project: +x East, +y North, +z up; the
water surface is the plane z = 0 and the camera sits at z = −depth.

Besides the rays, the sensor owns the image frame of each direction
(:meth:`FisheyeSensor.image_x_axis`): the world vector that an ideal lens
carries to image +x, ``cos φ·e_θ − sin φ·e_α``, with which
:mod:`render.plugins.image_stokes` turns Mitsuba's Stokes vectors into
image-frame ones per sample.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Default
     - Meaning
   * - fov
     - float
     - 185
     - full field of view [°] (Fujinon FE185C057HA-1)
   * - heading
     - float
     - 0
     - azimuth of image-up [°]; traversable, changes need no recompilation
   * - depth
     - float
     - 1
     - camera depth below the surface [m]; traversable
   * - cx, cy, radius_px
     - float
     - centre, width/2
     - optical centre (col, row) [px] and image-circle radius [px]
   * - srf
     - spectrum
     - (none)
     - spectral variants: the sensor's response; each path carries one
       wavelength drawn in proportion to it
   * - film, sampler, medium
     - nested
     -
     - an ``hdrfilm`` with a ``box`` filter; the water medium (required,
       or the rays never scatter)

Example::

    {"type": "fisheye", "fov": 185.0, "heading": 20.0, "depth": 1.0,
     "medium": {"type": "ref", "id": "water"},
     "film": {"type": "hdrfilm", "width": 64, "height": 64, "rfilter": {"type": "box"}}}
"""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi


class FisheyeSensor(mi.Sensor):
    """Equidistant fisheye looking straight up (see the module docstring)."""

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        size = self.film().size()
        width, height = int(size[0]), int(size[1])
        self.fov_deg = float(props.get("fov", 185.0))
        if not 0.0 < self.fov_deg < 360.0:
            raise ValueError(f"fisheye fov must be in (0, 360)° (got {self.fov_deg})")
        self.cx = float(props.get("cx", (width - 1) / 2.0))
        self.cy = float(props.get("cy", (height - 1) / 2.0))
        self.radius_px = float(props.get("radius_px", width / 2.0))
        self.width, self.height = width, height
        # Opaque JIT variables: new values reuse the compiled kernel.
        self.heading = dr.opaque(mi.Float, float(props.get("heading", 0.0)))  # [°]
        self.depth = dr.opaque(mi.Float, float(props.get("depth", 1.0)))
        self.m_needs_sample_3 = False

    # -- geometry ---------------------------------------------------------

    def _half_fov(self) -> float:
        return math.radians(self.fov_deg) / 2.0

    def direction(self, film_pos: mi.Point2f):
        """World direction of the ray at a film position in [0, 1]², and the inside-circle mask."""
        col = film_pos.x * self.width - 0.5   # pixel-index coordinates: centre of col c is c
        row = film_pos.y * self.height - 0.5
        x = col - self.cx
        y = -(row - self.cy)
        f = self.radius_px / self._half_fov()
        theta = dr.sqrt(x * x + y * y) / f
        phi = dr.atan2(y, x)
        alpha = phi - 0.5 * dr.pi + dr.deg2rad(self.heading)
        st, ct = dr.sincos(theta)
        sa, ca = dr.sincos(alpha)
        d = mi.Vector3f(st * sa, st * ca, ct)
        return d, theta <= self._half_fov()

    def image_x_axis(self, d: mi.Vector3f) -> mi.Vector3f:
        """World vector carried to image +x for the ray direction ``d`` (⊥ d).

        ``cos φ·e_θ − sin φ·e_α`` with e_θ = ∂d/∂θ, e_α = ∂d/∂α normalized
        and φ = α + 90° − h; well defined at the zenith too.
        """
        ct = dr.clip(d.z, -1.0, 1.0)
        st = dr.safe_sqrt(1.0 - ct * ct)
        alpha = dr.atan2(d.x, d.y)
        sa, ca = dr.sincos(alpha)
        e_theta = mi.Vector3f(ct * sa, ct * ca, -st)
        e_alpha = mi.Vector3f(ca, -sa, 0.0)
        sp, cp = dr.sincos(alpha + 0.5 * dr.pi - dr.deg2rad(self.heading))
        return cp * e_theta - sp * e_alpha

    def inside(self, d: mi.Vector3f) -> mi.Bool:
        """True for directions inside the field of view."""
        return dr.acos(dr.clip(d.z, -1.0, 1.0)) <= self._half_fov()

    # -- Mitsuba interface --------------------------------------------------

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        d, inside = self.direction(sample2)
        wavelengths, weight = self.sample_wavelengths(dr.zeros(mi.SurfaceInteraction3f), sample1, active)
        if mi.is_spectral:
            # One wavelength per path (drawn ∝ the sensor response), copied to every channel: volpath
            # samples free flights with one channel and weights the others by their transmittance
            # ratio, which is heavy-tailed where water absorption spans three decades (400-800 nm).
            wavelengths = type(wavelengths)(*([wavelengths[0]] * len(wavelengths)))
        ray = mi.Ray3f(mi.Point3f(0.0, 0.0, -self.depth), d, time, wavelengths)
        return ray, dr.select(inside, weight, 0.0)

    def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
        ray, weight = self.sample_ray(time, sample1, sample2, sample3, active)
        return mi.RayDifferential3f(ray), weight

    def traverse(self, callback):
        callback.put("heading", self.heading, mi.ParamFlags.NonDifferentiable)
        callback.put("depth", self.depth, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        dr.make_opaque(self.heading, self.depth)

    def to_string(self):
        return (f"FisheyeSensor[fov={self.fov_deg}, size={self.width}x{self.height}, "
                f"cx={self.cx}, cy={self.cy}, radius_px={self.radius_px}]")


mi.register_sensor("fisheye", lambda props: FisheyeSensor(props))
