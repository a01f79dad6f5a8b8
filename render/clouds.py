"""Patchy cloud on the sky dome: a seeded random field thresholded to a cover fraction.

The cloud pattern over sky directions v (unit vectors, in air) is a smooth
Gaussian-like random field, a sum of K random plane waves on the sphere
(random Fourier features; Rahimi & Recht 2007):

    F(v) = √(2/K) · Σ_k cos(κ·ω_k·v + φ_k),

ω_k uniform on the sphere, φ_k uniform in [0, 2π) (unit variance), with
κ = π/s so that a patch and a gap are each about s wide (s the patch scale).
The threshold t is the (1 − cover) quantile of F over the upper hemisphere
(uniform in solid angle: a Fibonacci set of directions), so the cloud covers
that share of the dome; the cloud's opacity is
o(v) = clip((F(v) − t)/w + ½, 0, 1) with a soft edge of width w.

What a cloud does (:mod:`render.plugins.sky_dome`): its light is
unpolarized (multiple scattering in the cloud; DoLP ≈ 0) with radiance
``brightness`` times the clear sky's, and the clear-sky Rayleigh pattern
shows only where o < 1: Stokes = (1 − o)·clear + o·brightness·L·(1, 0, 0).
A cloud in front of the sun passes ``sun_transmittance`` of the direct beam:
the sun's irradiance is multiplied by 1 − o(sun)·(1 − T).

References
----------
Rahimi, A. & Recht, B. (2007). Random features for large-scale kernel
machines. *NIPS* 20. Horváth, G. & Varjú, D. (2004). *Polarized Light in
Animal Vision*, ch. 14 (cloud light is practically unpolarized).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: Plane waves of the field (fixed: one compiled kernel for every pattern).
N_WAVES = 12
#: Soft edge width in units of the field's standard deviation.
EDGE_WIDTH = 0.2
#: Directions of the upper hemisphere used to set the threshold.
N_THRESHOLD_DIRECTIONS = 4096


@dataclasses.dataclass(frozen=True)
class CloudField:
    """One cloud pattern.

    Attributes
    ----------
    omega : numpy.ndarray [K, 3]
        Unit wave directions.
    phase : numpy.ndarray [K]
        Wave phases [rad].
    kappa : float
        Wave number [rad⁻¹].
    threshold : float
        Field level above which the sky is cloud.
    brightness, sun_transmittance : float
        Cloud radiance over the clear sky's; share of the sun a cloud passes.
    """

    omega: np.ndarray
    phase: np.ndarray
    kappa: float
    threshold: float
    brightness: float
    sun_transmittance: float

    def field(self, v) -> np.ndarray:
        """F(v) for unit vectors v [..., 3]."""
        v = np.asarray(v, dtype=np.float64)
        return math.sqrt(2.0 / len(self.phase)) * np.cos(self.kappa * v @ self.omega.T + self.phase).sum(-1)

    def opacity(self, v) -> np.ndarray:
        """o(v) in [0, 1] (0 for directions below the horizon)."""
        v = np.asarray(v, dtype=np.float64)
        o = np.clip((self.field(v) - self.threshold) / EDGE_WIDTH + 0.5, 0.0, 1.0)
        return np.where(v[..., 2] > 0, o, 0.0)

    def sun_factor(self, to_sun) -> float:
        """Share of the direct sun that reaches the surface through the pattern."""
        return float(1.0 - self.opacity(np.asarray(to_sun))[()] * (1.0 - self.sun_transmittance))


def _upper_hemisphere(n: int) -> np.ndarray:
    """A Fibonacci set of n directions uniform in solid angle over z > 0."""
    i = np.arange(n) + 0.5
    z = 1.0 - i / n
    r = np.sqrt(1.0 - z * z)
    a = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.stack([r * np.cos(a), r * np.sin(a), z], -1)


def cloud_field(cover: float, scale_deg: float, seed: int, brightness: float = 1.5,
                sun_transmittance: float = 0.2) -> CloudField:
    """The cloud pattern of a cover fraction, patch scale [°] and seed."""
    if not (math.isfinite(cover) and 0.0 <= cover <= 1.0):
        raise ValueError(f"cloud cover must be in [0, 1] (got {cover})")
    if not (math.isfinite(scale_deg) and 2.0 <= scale_deg <= 90.0):
        raise ValueError(f"cloud scale must be in [2, 90]° (got {scale_deg})")
    if not (math.isfinite(brightness) and brightness >= 0):
        raise ValueError(f"cloud brightness must be >= 0 (got {brightness})")
    if not (math.isfinite(sun_transmittance) and 0.0 <= sun_transmittance <= 1.0):
        raise ValueError(f"cloud sun transmittance must be in [0, 1] (got {sun_transmittance})")
    rng = np.random.default_rng([int(seed), 0xC10D])
    omega = rng.normal(size=(N_WAVES, 3))
    omega /= np.linalg.norm(omega, axis=1, keepdims=True)
    phase = rng.uniform(0.0, 2.0 * math.pi, N_WAVES)
    kappa = math.pi / math.radians(scale_deg)
    f = CloudField(omega, phase, kappa, 0.0, float(brightness), float(sun_transmittance))
    values = f.field(_upper_hemisphere(N_THRESHOLD_DIRECTIONS))
    if cover <= 0.0:
        t = float(values.max()) + EDGE_WIDTH     # nowhere cloud
    elif cover >= 1.0:
        t = float(values.min()) - EDGE_WIDTH     # cloud everywhere
    else:
        t = float(np.quantile(values, 1.0 - cover))
    return dataclasses.replace(f, threshold=t)


def request_clouds(req) -> CloudField | None:
    """The cloud pattern of a :class:`render.render_frame.RenderRequest`, or None for a clear dome."""
    if not (math.isfinite(req.cloud_seed) and req.cloud_seed >= 0):
        raise ValueError(f"cloud_seed must be >= 0 (got {req.cloud_seed})")
    field = cloud_field(req.cloud_cover, req.cloud_scale_deg, int(req.cloud_seed), req.cloud_brightness,
                        req.cloud_sun_transmittance)
    return field if req.cloud_cover > 0 else None


__all__ = ["CloudField", "request_clouds", "cloud_field", "N_WAVES", "EDGE_WIDTH"]
