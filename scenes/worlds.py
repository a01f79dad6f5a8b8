"""Worlds as data: everything about a clip that is not the sun, and per-site priors over it.

A *world* is what the renderer needs beyond the sun and the heading: the
water's inherent optical properties, the sky, the direct sun's dimming by
cloud, the camera's depth and tilt, the surface wind (wave slopes) and the
sensor. A site's library must cover a distribution of worlds, not one
setting: the geolocation error is set by how far a test world lies from
the worlds a method has seen. Each site of ``scenes/sites.toml`` has a prior
in ``scenes/world_priors.toml`` centred on its water type; one world is
drawn per clip with a seeded generator.

The water follows the same visibility → optics mapping as the water types
(:mod:`scenes._load`): beam attenuation c = 4.8/V (Zaneveld & Pegau 2003),
scattering b = ω·c and the particles' share f = 1 − b_w/b.

Occluders (dark fish or a diver in the field of view) and patchy cloud are
world fields too; a prior that leaves them at their defaults (none, a clear
dome) draws nothing for them, so worlds drawn before they existed are drawn
the same. Their layouts come from their own seed fields, not from the clip's
generator.

A world is stored in a library as a float vector in the order of
:data:`WORLD_FIELDS` (:meth:`World.to_vector` / :meth:`World.from_vector`).
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from formats import InputError, read_toml
from scenes._load import WaterType, _water_from_table, list_sites, load_site

PRIORS_FILE = Path(__file__).resolve().parent / "world_priors.toml"
_DISTS = ("fixed", "uniform", "loguniform", "choice")


@dataclasses.dataclass(frozen=True, kw_only=True)
class OccludersAndClouds:
    """Occluders in the water and patchy cloud on the sky (both off by default).

    Shared by :class:`World` and the renderer's request
    (:class:`render.render_frame.RenderRequest`), which name them alike.

    Attributes
    ----------
    occluder_count : float
        Dark objects (fish, a diver) in the field of view, a whole number in
        [0, 8] (0 = none).
    occluder_radius_min_deg, occluder_radius_max_deg : float
        Range of their angular radii seen from the camera [°], 0 < min <= max <= 30.
    occluder_distance_m : float
        Their distance from the camera [m] (shortened where the surface is nearer).
    occluder_reflectance : float
        Their diffuse (depolarizing) reflectance [0, 1].
    occluder_seed : float
        Seed of their directions and sizes, >= 0 (its whole part is used).
    cloud_cover : float
        Share of the sky dome covered by cloud patches [0, 1] (0 = clear).
    cloud_scale_deg : float
        Angular scale of the patches [°], in [2, 90].
    cloud_brightness : float
        Radiance of a cloud over that of the clear sky [unitless], >= 0.
    cloud_sun_transmittance : float
        Share of the direct sun that passes a cloud in front of it [0, 1].
    cloud_seed : float
        Seed of the patch pattern, >= 0 (its whole part is used).
    """

    occluder_count: float = 0.0
    occluder_radius_min_deg: float = 3.0
    occluder_radius_max_deg: float = 8.0
    occluder_distance_m: float = 0.5
    occluder_reflectance: float = 0.05
    occluder_seed: float = 0.0
    cloud_cover: float = 0.0
    cloud_scale_deg: float = 20.0
    cloud_brightness: float = 1.5
    cloud_sun_transmittance: float = 0.2
    cloud_seed: float = 0.0



@dataclasses.dataclass(frozen=True)
class World(OccludersAndClouds):
    """One world (all units in the field names).

    Attributes
    ----------
    visibility_m : float
        Horizontal black-target visibility V [m]; the water's c = 4.8/V [1/m].
    albedo, g, p_max, depolarization, n_water : float
        Single-scattering albedo, particle Henyey–Greenstein asymmetry,
        particle maximum DoLP, molecular depolarization factor, refractive
        index [unitless].
    sky_ratio : float
        Diffuse horizontal over direct-normal irradiance πL/E of the clear
        sky [unitless].
    sky_dolp_max : float
        Maximum DoLP of the sky, 90° from the sun [unitless].
    overcast_fraction : float
        Share of the sky radiance that is unpolarized (cloud) [0, 1].
    sun_dimming : float
        Fraction of the direct sun that reaches the surface (1 = unshaded) [0, 1].
    depth_m, tilt_deg, tilt_azimuth_deg : float
        Camera depth [m]; surface tilt [°] toward an azimuth [°].
    wind_speed_m_s : float
        Wind speed 12.5 m above the sea [m/s] (Cox–Munk wave slopes).
    full_well_e, read_noise_e : float
        Sensor full-well capacity and read noise [electrons].
    exposure : float
        Mean analyzer signal inside the image as a fraction of full well (0 = no sensor model).
    bit_depth : float
        ADC bits (8, 12 or 16).
    """

    visibility_m: float = 2.0
    albedo: float = 0.83
    g: float = 0.924
    p_max: float = 0.5
    depolarization: float = 0.039
    n_water: float = 1.333
    sky_ratio: float = 0.1
    sky_dolp_max: float = 0.75
    overcast_fraction: float = 0.0
    sun_dimming: float = 1.0
    depth_m: float = 1.0
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    wind_speed_m_s: float = 0.0
    full_well_e: float = 10500.0
    read_noise_e: float = 0.0
    exposure: float = 0.0
    bit_depth: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(float(v))):
                raise ValueError(f"world field {f.name} must be a finite number (got {v!r})")
        checks = [("visibility_m", self.visibility_m > 0, "> 0"),
                  ("sky_ratio", self.sky_ratio >= 0, ">= 0"),
                  ("sky_dolp_max", 0 <= self.sky_dolp_max <= 1, "in [0, 1]"),
                  ("overcast_fraction", 0 <= self.overcast_fraction <= 1, "in [0, 1]"),
                  ("sun_dimming", 0 <= self.sun_dimming <= 1, "in [0, 1]"),
                  ("depth_m", self.depth_m > 0, "> 0"),
                  ("tilt_deg", 0 <= self.tilt_deg < 45, "in [0, 45)"),
                  ("wind_speed_m_s", self.wind_speed_m_s >= 0, ">= 0"),
                  ("exposure", 0 <= self.exposure <= 1, "in [0, 1] (0 = no sensor model)"),
                  ("bit_depth", self.bit_depth in (0, 8, 10, 12, 14, 16), "one of 0 (off), 8, 10, 12, 14, 16"),
                  ("occluder_count", self.occluder_count in range(9), "a whole number in [0, 8]"),
                  ("occluder_radius_min_deg", 0 < self.occluder_radius_min_deg <= self.occluder_radius_max_deg,
                   "in (0, occluder_radius_max_deg]"),
                  ("occluder_radius_max_deg", self.occluder_radius_max_deg <= 30, "<= 30"),
                  ("occluder_distance_m", self.occluder_distance_m > 0, "> 0"),
                  ("occluder_reflectance", 0 <= self.occluder_reflectance <= 1, "in [0, 1]"),
                  ("occluder_seed", self.occluder_seed >= 0, ">= 0"),
                  ("cloud_cover", 0 <= self.cloud_cover <= 1, "in [0, 1]"),
                  ("cloud_scale_deg", 2 <= self.cloud_scale_deg <= 90, "in [2, 90]"),
                  ("cloud_brightness", self.cloud_brightness >= 0, ">= 0"),
                  ("cloud_sun_transmittance", 0 <= self.cloud_sun_transmittance <= 1, "in [0, 1]"),
                  ("cloud_seed", self.cloud_seed >= 0, ">= 0")]
        for name, ok, rule in checks:
            if not ok:
                raise ValueError(f"world field {name} must be {rule} (got {getattr(self, name)})")
        self.water()   # albedo, g, p_max, depolarization, n_water ranges

    def water(self, name: str = "world") -> WaterType:
        """The water as a :class:`scenes.WaterType` (the water types' visibility → optics mapping)."""
        table = {"name": name, "visibility_m": self.visibility_m, "albedo": self.albedo, "g": self.g,
                 "p_max": self.p_max, "depolarization": self.depolarization, "n_water": self.n_water}
        return _water_from_table(table, f"world ({name})")

    @property
    def sigma_t_per_m(self) -> float:
        """Beam attenuation c [1/m]."""
        return self.water().sigma_t_per_m

    @property
    def particle_fraction(self) -> float:
        """Particles' share of the scattering f = b_p/b [unitless]."""
        return self.water().particle_fraction

    def to_vector(self) -> np.ndarray:
        """float64 [len(WORLD_FIELDS)] in the order of :data:`WORLD_FIELDS`."""
        return np.array([float(getattr(self, k)) for k in WORLD_FIELDS], dtype=np.float64)

    @classmethod
    def from_vector(cls, v, fields: tuple[str, ...] | list[str] | None = None) -> "World":
        """Inverse of :meth:`to_vector`; ``fields`` names the entries (default :data:`WORLD_FIELDS`).

        Fields missing from ``fields`` take their defaults, so libraries
        written before a field existed stay readable.
        """
        names = list(fields or WORLD_FIELDS)
        v = np.asarray(v, dtype=np.float64).ravel()
        if len(v) != len(names):
            raise ValueError(f"world vector has {len(v)} entries for {len(names)} field names")
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: float(x) for k, x in zip(names, v) if k in known})

    def key(self) -> list:
        """A JSON-able identity of the world for build and cache keys.

        The values of :data:`BASE_WORLD_FIELDS` (rounded), then ``[name,
        value]`` for each later field that differs from its default, so a world
        that uses none of the later fields keeps the key it had before they
        existed.
        """
        base = World()
        out: list = [round(float(getattr(self, k)), 12) for k in BASE_WORLD_FIELDS]
        out += [[k, round(float(getattr(self, k)), 12)] for k in WORLD_FIELDS
                if k not in BASE_WORLD_FIELDS and getattr(self, k) != getattr(base, k)]
        return out

    def to_dict(self) -> dict[str, float]:
        d = dataclasses.asdict(self)
        d.update(sigma_t_per_m=self.sigma_t_per_m, particle_fraction=self.particle_fraction)
        return d


#: Stored world vector layout (libraries record it, so it may grow).
_SHARED = tuple(f.name for f in dataclasses.fields(OccludersAndClouds))
WORLD_FIELDS: tuple[str, ...] = (tuple(f.name for f in dataclasses.fields(World) if f.name not in _SHARED)
                                 + _SHARED)
#: The first layout (up to the sensor fields): :meth:`World.key` lists these by value alone.
BASE_WORLD_FIELDS: tuple[str, ...] = WORLD_FIELDS[:WORLD_FIELDS.index("bit_depth") + 1]


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A prior over one world field (see ``world_priors.toml`` for the forms)."""

    dist: str
    lo: float = 0.0
    hi: float = 0.0
    value: float = 0.0
    values: tuple[float, ...] = ()
    weights: tuple[float, ...] = ()
    point: float = 0.0
    p_point: float = 0.0

    def sample(self, rng: np.random.Generator) -> float:
        if self.p_point > 0 and rng.random() < self.p_point:
            return float(self.point)
        if self.dist == "fixed":
            return float(self.value)
        if self.dist == "uniform":
            return float(rng.uniform(self.lo, self.hi))
        if self.dist == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.lo), math.log(self.hi))))
        w = np.asarray(self.weights or [1.0] * len(self.values), dtype=float)
        return float(self.values[int(rng.choice(len(self.values), p=w / w.sum()))])


def _distribution(t: Any, where: str) -> Distribution:
    if not isinstance(t, dict) or t.get("dist") not in _DISTS:
        raise InputError(where, f"must be a table with dist = one of {', '.join(_DISTS)}",
                         "see the header of world_priors.toml")
    try:
        d = Distribution(dist=t["dist"], lo=float(t.get("lo", 0.0)), hi=float(t.get("hi", 0.0)),
                         value=float(t.get("value", 0.0)),
                         values=tuple(float(x) for x in t.get("values", ())),
                         weights=tuple(float(x) for x in t.get("weights", ())),
                         point=float(t.get("point", 0.0)), p_point=float(t.get("p_point", 0.0)))
    except (TypeError, ValueError):
        raise InputError(where, "parameters must be numbers") from None
    bad = ((d.dist in ("uniform", "loguniform") and not d.lo <= d.hi)
           or (d.dist == "loguniform" and not d.lo > 0)
           or (d.dist == "choice" and (not d.values or (d.weights and len(d.weights) != len(d.values))))
           or not 0.0 <= d.p_point <= 1.0)
    if bad:
        raise InputError(where, "inconsistent parameters (lo <= hi, loguniform lo > 0, "
                                "choice needs values and matching weights, p_point in [0, 1])")
    return d


@dataclasses.dataclass(frozen=True)
class WorldPrior:
    """The prior over worlds of one site: one :class:`Distribution` per world field."""

    site: str
    fields: dict[str, Distribution]

    def sample(self, rng: np.random.Generator) -> World:
        """One world (fields drawn independently, in :data:`WORLD_FIELDS` order)."""
        return World(**{k: self.fields[k].sample(rng) for k in WORLD_FIELDS if k in self.fields})


def load_prior(site: str, path: str | Path | None = None) -> WorldPrior:
    """The world prior of ``site`` (``[default]`` overridden by ``[site.<name>]``).

    Raises :class:`formats.InputError` for an unknown site or a malformed file.
    """
    path = Path(path) if path is not None else PRIORS_FILE
    table = read_toml(path, "world priors file")
    try:
        name = load_site(site).name
    except ValueError as exc:
        raise InputError("--site", str(exc)) from None
    merged = dict(table.get("default", {}))
    merged.update(table.get("site", {}).get(name, {}))
    unknown = sorted(set(merged) - set(WORLD_FIELDS))
    if unknown:
        raise InputError(path, f"unknown world field(s) {', '.join(unknown)}",
                         f"use fields of scenes.worlds.World: {', '.join(WORLD_FIELDS)}")
    if "visibility_m" not in merged:
        raise InputError(path, f"no visibility_m prior for site {name!r}",
                         f"add [site.{name}] visibility_m = {{dist = ..., ...}}")
    fields = {k: _distribution(v, f"{path} [{name}] {k}") for k, v in merged.items()}
    return WorldPrior(site=name, fields=fields)


def clip_rng(seed: int, site: str, clip: int) -> np.random.Generator:
    """The generator of clip ``clip`` of ``site``: independent of sharding and build order."""
    return np.random.default_rng([int(seed), zlib.crc32(site.encode()), int(clip)])


def list_priors(path: str | Path | None = None) -> list[str]:
    """Sites that have a prior (every site of ``sites.toml`` given the ``[default]`` table)."""
    table = read_toml(Path(path) if path is not None else PRIORS_FILE, "world priors file")
    return [s for s in list_sites() if "visibility_m" in {**table.get("default", {}),
                                                          **table.get("site", {}).get(s, {})}]


def world_defaults() -> dict[str, float]:
    """Each world field's default (the value of a world that leaves it unset: new effects off).

    What a library written before a field existed is merged with
    (:func:`formats.library.merge_libraries`'s ``fill``), so every merged
    world vector is a valid world.
    """
    w = World()
    return {k: float(getattr(w, k)) for k in WORLD_FIELDS}


__all__ = ["World", "OccludersAndClouds", "WORLD_FIELDS", "world_defaults", "BASE_WORLD_FIELDS", "WorldPrior", "Distribution", "load_prior",
           "clip_rng", "list_priors", "PRIORS_FILE"]
