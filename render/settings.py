"""The render settings that scenes, library builds and test sequences share.

:class:`ImageSettings` is what every render of the project fixes: the image,
the path depth, the sky model and whether it is spectral.
:class:`FrameConfig` adds what a batch of frames fixes (samples per pixel,
the seed, the sensor model); :class:`render.library_build.BuildConfig` and
the evaluation's render configuration extend it, and
:class:`render.scene.SceneSettings` extends :class:`ImageSettings` with what
else needs a new kernel.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class ImageSettings:
    """What every render fixes.

    Attributes
    ----------
    size : int
        Square image size [px].
    fov_deg : float
        Full field of view of the fisheye [°].
    max_depth : int
        ``volpath`` path depth: 2 = single scattering; larger adds multiple scattering.
    sky : str
        ``"rayleigh"``, ``"uniform"`` or ``"none"`` (:data:`render.scene.SKY_MODELS`).
    spectral : bool
        Spectral polarized variant, QE-weighted to a monochrome frame (:mod:`render.spectral`).
    """

    size: int = 64
    fov_deg: float = 185.0
    max_depth: int = 64
    sky: str = "rayleigh"
    spectral: bool = False


@dataclasses.dataclass(frozen=True)
class FrameConfig(ImageSettings):
    """What a batch of rendered frames fixes besides the image.

    Attributes
    ----------
    spp : int
        Samples per pixel.
    seed : int
        Base seed of the batch.
    sensor : bool
        Apply each world's sensor model (:mod:`render.sensor`).
    """

    spp: int = 32
    seed: int = 0
    sensor: bool = True


__all__ = ["ImageSettings", "FrameConfig"]
