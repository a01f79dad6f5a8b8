"""Occluders: dark objects in the water between the camera and the sky (fish, a diver).

An occluder is a sphere in the water at distance d from the camera along a
direction (in-water zenith θ, azimuth α), of radius d·sin(a) so that it
subtends the angular radius a. Its surface is Lambertian with a low
reflectance ρ (Mitsuba's ``diffuse`` BSDF, which depolarizes): it blocks
everything behind it, and what the camera sees there is its own, weak and
unpolarized, reflection of the light around it plus the polarized path
radiance scattered into the line of sight by the water in front of it. So
an occluded pixel is dark and its DoLP drops, by less the more water lies
in front (a black target fades with distance as exp(−c·d), the same
contrast law that defines the visibility). The sun's shadow ray is not
traced past the first 0.1 mm (:mod:`render.plugins.fresnel_sun`), so an
occluder casts no sun shadow into the water behind it.

Layout: a seeded draw of ``count`` directions uniform over the image disk
(equidistant fisheye: θ = θmax·√u, α uniform) and radii uniform in
[a_min, a_max]. A sphere must stay under the surface (its top at least
``SURFACE_CLEARANCE_M`` below it) and clear of the camera, so d shrinks
where the surface is nearer than d. Spheres of unused slots are parked
far below the camera, outside every path that matters.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: Sphere slots of a scene with occluders (one compiled kernel serves every count up to this).
OCCLUDER_SLOTS = 8
#: Gap between an occluder's top and the water surface [m].
SURFACE_CLEARANCE_M = 0.02
#: Where unused slots are parked [m] (z of the centre) and their radius [m].
PARKED_Z_M, PARKED_RADIUS_M = -1.0e6, 1.0e-3
#: Largest zenith angle of an occluder's centre [°] (inside the 185° image circle).
MAX_ZENITH_DEG = 85.0


@dataclasses.dataclass(frozen=True)
class Occluder:
    """One occluder seen from the camera.

    Attributes
    ----------
    zenith_deg, azimuth_deg : float
        Direction of its centre: in-water zenith angle [°] and azimuth from
        North toward East [°].
    radius_deg : float
        Angular radius it subtends [°].
    distance_m : float
        Distance of its centre from the camera [m].
    """

    zenith_deg: float
    azimuth_deg: float
    radius_deg: float
    distance_m: float

    def sphere(self, depth_m: float) -> tuple[np.ndarray, float]:
        """(centre [m] in the world frame, radius [m]) for a camera at z = −depth."""
        t, a = math.radians(self.zenith_deg), math.radians(self.azimuth_deg)
        d = np.array([math.sin(t) * math.sin(a), math.sin(t) * math.cos(a), math.cos(t)])
        return np.array([0.0, 0.0, -float(depth_m)]) + self.distance_m * d, \
            self.distance_m * math.sin(math.radians(self.radius_deg))


def occluder_layout(count: int, radius_min_deg: float, radius_max_deg: float, distance_m: float,
                    seed: int, depth_m: float, fov_deg: float = 185.0) -> list[Occluder]:
    """The occluders of one frame (deterministic in ``seed``).

    Parameters
    ----------
    count : int
        Number of occluders, 0..:data:`OCCLUDER_SLOTS`.
    radius_min_deg, radius_max_deg : float
        Range of angular radii [°], 0 < min <= max <= 30.
    distance_m : float
        Preferred distance from the camera [m], > 0.
    seed : int
        Seed of the directions and radii.
    depth_m : float
        Camera depth [m] (the surface bounds the distance).
    fov_deg : float
        Fisheye field of view [°]: centres lie inside it.
    """
    count = int(count)
    if not 0 <= count <= OCCLUDER_SLOTS:
        raise ValueError(f"occluder count must be in [0, {OCCLUDER_SLOTS}] (got {count})")
    if not 0.0 < radius_min_deg <= radius_max_deg <= 30.0:
        raise ValueError(f"occluder radii need 0 < min <= max <= 30° (got {radius_min_deg}, {radius_max_deg})")
    if not (math.isfinite(distance_m) and distance_m > 0):
        raise ValueError(f"occluder distance must be > 0 m (got {distance_m})")
    rng = np.random.default_rng([int(seed), 0x0CC1])
    theta_max = min(MAX_ZENITH_DEG, 0.5 * float(fov_deg))
    out = []
    for _ in range(count):
        zen = theta_max * math.sqrt(rng.random())
        az = 360.0 * rng.random()
        rad = float(rng.uniform(radius_min_deg, radius_max_deg))
        # top of the sphere: −D + d·(cos θ + sin a) must stay SURFACE_CLEARANCE_M below z = 0
        reach = math.cos(math.radians(zen)) + math.sin(math.radians(rad))
        room = (float(depth_m) - SURFACE_CLEARANCE_M) / reach
        out.append(Occluder(zenith_deg=zen, azimuth_deg=az, radius_deg=rad,
                            distance_m=float(min(distance_m, max(room, 1e-3)))))
    return out


def occluder_transforms(occluders: list[Occluder], depth_m: float) -> list[tuple[np.ndarray, float]]:
    """(centre, radius) of every slot: the occluders, then parked spheres."""
    if len(occluders) > OCCLUDER_SLOTS:
        raise ValueError(f"at most {OCCLUDER_SLOTS} occluders (got {len(occluders)})")
    spheres = [o.sphere(depth_m) for o in occluders]
    parked = (np.array([0.0, 0.0, PARKED_Z_M]), PARKED_RADIUS_M)
    return spheres + [parked] * (OCCLUDER_SLOTS - len(spheres))


def occluded_pixels(occluders: list[Occluder], size: int, fov_deg: float, heading_deg: float,
                    margin_deg: float = 0.0) -> np.ndarray:
    """bool [size, size]: pixels whose ray passes within (radius + margin) of an occluder's centre."""
    from physics.fisheye import FisheyeCamera, pixel_polar

    zen, phi, inside = (np.asarray(a) for a in pixel_polar(FisheyeCamera.square(int(size), float(fov_deg))))
    t, a = np.radians(zen), np.radians(phi - 90.0 + float(heading_deg))
    ray = np.stack([np.sin(t) * np.sin(a), np.sin(t) * np.cos(a), np.cos(t)], -1)
    hit = np.zeros(ray.shape[:2], bool)
    for o in occluders:
        tc, ac = math.radians(o.zenith_deg), math.radians(o.azimuth_deg)
        c = np.array([math.sin(tc) * math.sin(ac), math.sin(tc) * math.cos(ac), math.cos(tc)])
        ang = np.degrees(np.arccos(np.clip(ray @ c, -1.0, 1.0)))
        hit |= ang <= o.radius_deg + margin_deg
    return hit & inside


def request_occluders(req, seed: int) -> list[Occluder]:
    """The occluders of a :class:`render.render_frame.RenderRequest` for sampler seed ``seed``.

    The layout seed mixes the request's ``occluder_seed`` with the frame's
    sampler seed, so the occluders move from frame to frame of a sequence.
    """
    if not float(req.occluder_count).is_integer():
        raise ValueError(f"occluder_count must be a whole number (got {req.occluder_count})")
    if not (math.isfinite(req.occluder_seed) and req.occluder_seed >= 0):
        raise ValueError(f"occluder_seed must be >= 0 (got {req.occluder_seed})")
    if req.occluder_count == 0:
        return []
    return occluder_layout(int(req.occluder_count), req.occluder_radius_min_deg, req.occluder_radius_max_deg,
                           req.occluder_distance_m, int(req.occluder_seed) * 7_919 + int(seed), req.depth_m,
                           req.fov_deg)


__all__ = ["Occluder", "request_occluders", "occluder_layout", "occluder_transforms", "occluded_pixels", "OCCLUDER_SLOTS"]
