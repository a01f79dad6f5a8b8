"""Water types, sites and the shipped mismatch correction, as data files inside this package.

Public surface: :class:`WaterType`, :class:`Site`, their loaders and
listings, the visibility -> attenuation mapping, and
:data:`SHIPPED_CORRECTION` (the correction fitted on independent Mitsuba
renders, read through :mod:`importlib.resources` so it works from any
install).
"""

from importlib.resources import files as _files

from scenes._load import (VISIBILITY_CONSTANT, Site, WaterType, attenuation_from_visibility,
                          list_sites, list_waters, load_site, load_water)

#: The mismatch correction shipped with the project (a JSON file inside this package).
SHIPPED_CORRECTION = _files("scenes").joinpath("corrections", "mitsuba_default.json")

__all__ = ["WaterType", "Site", "load_water", "load_site", "list_waters", "list_sites",
           "attenuation_from_visibility", "VISIBILITY_CONSTANT", "SHIPPED_CORRECTION"]
