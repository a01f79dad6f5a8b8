"""``image_stokes``: Stokes vectors in the fisheye image frame, per sample (Mitsuba integrator).

Wraps a nested sampling integrator (``volpath``). In polarized variants the
nested integrator returns a Mueller matrix whose first column is the Stokes
vector of the light reaching the sensor, expressed in Mitsuba's implicit
basis ``mi.mueller.stokes_basis(w)`` of its propagation direction
``w = −ray.d`` (Mitsuba's Stokes frame is (b, w × b, w), right-handed). Each
sample is rotated into the image frame of docs/design.md *before* pixel
averaging (the frame turns quickly across a fisheye pixel): the first axis
is the world vector the lens carries to image +x
(:meth:`render.plugins.fisheye_sensor.FisheyeSensor.image_x_axis`), the
second, ``w × x``, maps to image +y, so AoP = ½·atan2(S2, S1) is measured
from +x toward +y as displayed. (The built-in ``stokes`` integrator uses
x = ray.d × camera-up instead, which is not the fisheye image frame.)

In spectral variants each sample carries several wavelengths drawn in
proportion to the sensor's spectral response (the fisheye sensor's
``srf``); their mean Stokes vector is the sample's response-weighted value,
so the output is a monochrome frame either way.

Output: AOV channels ``S0, S1, S2, S3`` after the nested integrator's own
channel (``Y`` in monochrome variants); :func:`stokes_from_film` extracts
them as an ``[H, W, 4]`` array.

.. list-table::
   :header-rows: 1

   * - Parameter
     - Type
     - Meaning
   * - (nested)
     - integrator
     - the integrator that computes the Mueller throughput (``volpath``)

Example::

    {"type": "image_stokes", "integrator": {"type": "volpath", "max_depth": 2}}
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

STOKES_AOVS = ("S0", "S1", "S2", "S3")


class ImageStokesIntegrator(mi.SamplingIntegrator):
    """Stokes output rotated into the fisheye image frame per sample."""

    def __init__(self, props: mi.Properties):
        super().__init__(props)
        inner = None
        for name in props.keys():
            value = props.get(name)
            if isinstance(value, mi.SamplingIntegrator):
                if inner is not None:
                    raise ValueError("image_stokes takes exactly one nested integrator")
                inner = value
        if inner is None:
            raise ValueError("image_stokes needs a nested integrator, e.g. {'type': 'volpath'}")
        self.inner = inner

    def sample(self, scene, sampler, ray, medium=None, active=True):
        sensor = scene.sensors()[0]
        if not hasattr(sensor, "image_x_axis"):
            raise ValueError("image_stokes needs the 'fisheye' sensor (it defines the image frame)")
        active = mi.Bool(active) & sensor.inside(ray.d)
        spec, valid, _ = self.inner.sample(scene, sampler, ray, medium, active)
        w = -ray.d
        to_image = mi.mueller.rotate_stokes_basis(w, mi.mueller.stokes_basis(w), sensor.image_x_axis(ray.d))
        # First column = Stokes vector for unpolarized emitters; [i][0][0]: row i, column 0, channel 0.
        if mi.is_spectral:   # wavelengths drawn ∝ the sensor's response: their mean is the weighted mean
            col = [spec[i][0] for i in range(4)]
            n = len(col[0])
            s = to_image @ mi.Vector4f(*(sum(c[j] for j in range(n)) / n for c in col))
        else:
            s = to_image @ mi.Vector4f(spec[0][0][0], spec[1][0][0], spec[2][0][0], spec[3][0][0])
        aovs = [dr.select(active, s[i], 0.0) for i in range(4)]
        return dr.select(active, spec, 0.0), valid & active, aovs

    def aov_names(self):
        return list(STOKES_AOVS)

    def traverse(self, callback):
        callback.put("integrator", self.inner, mi.ParamFlags.NonDifferentiable)

    def to_string(self):
        return f"ImageStokesIntegrator[{self.inner}]"


def stokes_from_film(image) -> np.ndarray:
    """The ``S0..S3`` channels of a render (``mi.render`` output ``[H, W, 1 + 4]``) as float32 [H, W, 4]."""
    a = np.asarray(image, dtype=np.float32)
    if a.ndim != 3 or a.shape[-1] < 4:
        raise ValueError(f"expected a film with Stokes AOVs [H, W, C >= 4], got shape {a.shape}")
    return np.ascontiguousarray(a[..., -4:])


mi.register_integrator("image_stokes", lambda props: ImageStokesIntegrator(props))
