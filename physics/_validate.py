"""Transitional alias of :mod:`physics.validate` (delete once no module imports it)."""

from physics.validate import *  # noqa: F401,F403
from physics.validate import is_traced, require_broadcastable, require_finite, require_positive, require_range  # noqa: F401
