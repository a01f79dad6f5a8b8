"""The project's Mitsuba plugins, one per module (each registers itself on import).

=================  ===========  ==============================================
name               kind         module
=================  ===========  ==============================================
``fisheye``        sensor       :mod:`render.plugins.fisheye_sensor`
``image_stokes``   integrator   :mod:`render.plugins.image_stokes`
``fresnel_sun``    emitter      :mod:`render.plugins.fresnel_sun`
``rayleigh_pol``   phase        :mod:`render.plugins.rayleigh_phase`
``particle_pol``   phase        :mod:`render.plugins.particle_phase`
``rayleigh_sky``   emitter      :mod:`render.plugins.sky_dome`
``wavy_dielectric`` bsdf       :mod:`render.plugins.wavy_surface`
=================  ===========  ==============================================

Plugin classes derive from the classes of the Mitsuba variant active when
they are imported, so import them only through :func:`register_all`, after
:func:`render.mitsuba_setup.setup_mitsuba` chose the variant.
"""

from __future__ import annotations

import importlib

_MODULES = ("fisheye_sensor", "image_stokes", "fresnel_sun", "rayleigh_phase", "particle_phase",
            "sky_dome", "wavy_surface")
_registered_for: list[str] = []


def register_all() -> None:
    """Import (or, after a variant change, re-import) every plugin module so it registers."""
    import mitsuba as mi

    variant = mi.variant()
    if _registered_for and _registered_for[-1] == variant:
        return
    for name in ("_mueller",) + _MODULES:
        module = importlib.import_module(f"{__name__}.{name}")
        if _registered_for:  # a different variant: rebuild the classes on its base classes
            importlib.reload(module)
    _registered_for.append(variant)

__all__ = ["register_all"]
