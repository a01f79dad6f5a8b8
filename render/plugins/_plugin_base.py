"""What the project's plugins share: opaque traversable parameters, unsampled emitter stubs, spectra.

:func:`opaque_parameters` gives a plugin class the ``traverse`` /
``parameters_changed`` / ``to_string`` trio for a list of attributes that
are opaque JIT variables (new values need no recompilation);
:func:`unsampled_emitter` gives an emitter that is never sampled by
position or by wavelength the trivial answers Mitsuba asks of it;
:func:`grid_spectrum` / :func:`eval_grid` read an optional spectrum given
as values on a regular wavelength grid and interpolate it at the
wavelengths of a path (spectral variants).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi


def opaque_parameters(*names: str):
    """Class decorator: traverse ``names`` as non-differentiable parameters and keep them opaque."""

    def decorate(cls):
        def traverse(self, callback):
            for name in names + tuple(getattr(self, "extra_parameters", ())):
                callback.put(name, getattr(self, name), mi.ParamFlags.NonDifferentiable)

        def parameters_changed(self, keys=[]):
            values = (getattr(self, n) for n in names + tuple(getattr(self, "extra_parameters", ())))
            dr.make_opaque(*(v for v in values if not isinstance(v, mi.Object)))   # nested objects: their own

        def to_string(self):
            return f"{cls.__name__}[]"

        cls.traverse, cls.parameters_changed, cls.to_string = traverse, parameters_changed, to_string
        return cls

    return decorate


def unsampled_emitter(cls):
    """Class decorator: no direction density, no direct evaluation, one trivial wavelength sample, no bbox."""

    def pdf_direction(self, it, ds, active=True):
        return mi.Float(0.0)

    def eval_direction(self, it, ds, active=True):
        return mi.Spectrum(0.0)

    def sample_wavelengths(self, si, sample, active=True):
        return mi.Wavelength(), mi.Spectrum(1.0)

    def bbox(self):
        return mi.ScalarBoundingBox3f()

    cls.pdf_direction, cls.eval_direction = pdf_direction, eval_direction
    cls.sample_wavelengths, cls.bbox = sample_wavelengths, bbox
    return cls


def grid_spectrum(props: mi.Properties, name: str):
    """The spectrum ``name`` of ``props`` (comma-separated values on a regular wavelength grid), or None.

    The grid spans ``wavelength_min``..``wavelength_max`` [nm] (default
    400..800); the values become a traversable ``Float`` array.
    """
    if name not in props:
        return None
    values = [float(x) for x in str(props.get(name)).split(",")]
    if len(values) < 2:
        raise ValueError(f"spectrum {name!r} needs at least 2 values")
    return mi.Float(values)


def eval_grid(values, wavelengths, lo: float = 400.0, hi: float = 800.0) -> mi.UnpolarizedSpectrum:
    """Linear interpolation of grid ``values`` (on lo..hi [nm]) at each of ``wavelengths``, clamped."""
    n = dr.width(values)
    out = []
    for j in range(len(wavelengths)):
        x = dr.clip((wavelengths[j] - lo) / (hi - lo) * (n - 1), 0.0, n - 1.0)
        i0 = mi.UInt32(dr.minimum(dr.floor(x), n - 2.0))
        t = x - mi.Float(i0)
        out.append(dr.lerp(dr.gather(mi.Float, values, i0), dr.gather(mi.Float, values, i0 + 1), t))
    return mi.UnpolarizedSpectrum(*out)


def scale_by_spectrum(value: mi.Spectrum, values, wavelengths, lo: float = 400.0,
                      hi: float = 800.0) -> mi.Spectrum:
    """``value`` times the grid spectrum ``values`` at ``wavelengths`` (unchanged when values is None)."""
    if values is None:
        return value
    return value * mi.Spectrum(eval_grid(values, wavelengths, lo, hi))
