"""Transitional alias of :mod:`physics.noise` (delete once no module imports it)."""

from physics.noise import add_shot_noise, aop_shot_noise_sigma_deg  # noqa: F401
