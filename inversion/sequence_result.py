"""The result of a robust sequence fit: per-frame suns, the fitted nuisances, and the sun above a tilted surface."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from inversion.frame_fit import FrameFit
from physics.surface_tilt import sun_in_surface_frame, surface_rotation


@dataclasses.dataclass(frozen=True)
class SequenceFit:
    """Result of :func:`fit_sequence`.

    Attributes
    ----------
    frames : FrameFit
        Per-frame estimates under the fitted nuisances (elevation_deg,
        sigma_elevation_deg, heading_deg, reasons, flags, …).
    nuisances : dict of str to float
        The fitted sequence nuisances (``NUISANCES``) in their physical units.
    history : list of dict
        Nuisances and total cost after each round.
    surface_tilt : (float, float)
        The surface tilt (t_x, t_y) [°] the model was given; (0, 0) is level.
    """

    frames: FrameFit
    nuisances: dict
    history: list
    surface_tilt: tuple = (0.0, 0.0)

    def sun_above_surface(self):
        """Per-frame (elevation above the surface, heading in the surface frame) [°] (NaN where unfitted)."""
        e, h = (np.asarray(x, float) for x in (self.frames.elevation_deg, self.frames.heading_deg))
        if not any(self.surface_tilt):
            return e, h
        with jax.enable_x64(True):
            es, hs = sun_in_surface_frame(e, h, surface_rotation(*self.surface_tilt))
        return np.asarray(es), np.mod(np.asarray(hs), 360.0)

    @property
    def elevation_deg(self):
        return self.frames.elevation_deg

    @property
    def sigma_deg(self):
        return self.frames.sigma_elevation_deg

    @property
    def flags(self):
        return tuple(r or f for r, f in zip(self.frames.reasons, self.frames.flags))

    def to_dict(self) -> dict[str, Any]:
        return {"nuisances": dict(self.nuisances), "history": list(self.history), "frames": self.frames.rows()}


__all__ = ["SequenceFit"]
