"""The test sequences of the evaluation protocols, rendered in the Mitsuba world into a resumable cache.

A test sequence is one camera's day (or part of a day) at one place: frames
at the paper's evenly spaced daylight samples
(:func:`render.sequence_times`), one heading for the day, one *world*
(:class:`scenes.worlds.World`: water, sky, sun dimming, depth, tilt, waves,
sensor) for the day, rendered frame by frame with
:func:`render.render_frame` and recorded through the sensor model
(:func:`render.sensor.apply_sensor`). The protocols choose the sequences:

* **cross-site** — each site's chronological days, evenly spaced through
  its capture months (``scenes/sites.toml``), a world drawn per day from
  the site's prior (``scenes/world_priors.toml``) with the evaluation's own
  seed (never the library build's), every third day a partial arc (a
  contiguous half of the day's samples);
* **same-site** — days from the last 15 % of a site's capture period (the
  chronological 85 % / 15 % split; the first 85 % is what a same-site model
  may train on);
* **worlds** — world variants left out of all development (sky DoLP 0.5,
  overcast, waters outside the three water types, a 3 m deep camera, single
  scattering) and the default world, at places and days outside the six
  sites;
* **development** — what a model change is chosen on, in the conditions of
  the cross-site protocol but at none of its places or worlds: each site's
  prior (water, sky, tilt, waves, sensor) moved to the site's mirror place
  (−lat, lon + 180°) and its capture days moved half a year (the same
  season in the other hemisphere), worlds drawn with their own seed
  (:data:`DEVELOPMENT_SEED`).

The truth (place, world, per-frame sun) is written to the frame headers and
``sequence.json``'s ``truth`` block, which no estimator reads. Every setting
that changes a pixel is part of the sequence's key; a folder is reused only
when its recorded key matches, frames are written atomically and
``sequence.json`` last, so a killed run resumes.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery", §3 (64 samples a day, partial arcs) and §4
   (cross-site and same-site protocols).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import zlib
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from formats import InputError
from render.settings import FrameConfig
from scenes.worlds import World, clip_rng, load_prior

__all__ = ["DEVELOPMENT_SEED", "DEVELOPMENT_SHIFT_DAYS", "EVAL_SEED", "RESERVED_PLACES", "WORLD_VARIANTS", "RenderConfig",
           "TestSpec", "cross_site_specs", "describe", "development_specs", "mirror_place", "render_kwargs",
           "render_test_sequence", "rendered_world", "same_site_specs", "spec_times", "unrendered_fields",
           "worlds_specs"]

#: Seed of the evaluation's worlds, headings, arcs and sampler (libraries are built with their own seeds).
EVAL_SEED = 14_000_014
#: Seed of the development protocol's worlds and sampler: none of its draws is a test day's.
DEVELOPMENT_SEED = 27_000_027
#: Days the development protocol moves a site's capture days (half a year: the same season across the equator).
DEVELOPMENT_SHIFT_DAYS = 182
#: Places of the worlds protocol, outside the six sites and the development days: (name, lat, lon, day).
RESERVED_PLACES = (("p10n100e", 10.0, 100.0, "2025-03-20"), ("p45s170e", -45.0, 170.0, "2025-12-05"),
                   ("p60n10e", 60.0, 10.0, "2025-06-10"), ("p20s45w", -20.0, -45.0, "2025-09-01"))
#: World variants (changes to the default :class:`World`); ``max_depth`` 2 is single scattering.
WORLD_VARIANTS: dict[str, dict[str, float]] = {
    "default": {},
    "sky_dolp_0.5": {"sky_dolp_max": 0.5},
    "overcast": {"overcast_fraction": 1.0, "sun_dimming": 0.3},
    "water_sigma_t_0.3": {"visibility_m": 16.0, "g": 0.85, "albedo": 0.6},      # c = 4.8/V = 0.3 /m
    "water_sigma_t_4": {"visibility_m": 1.2, "g": 0.85, "albedo": 0.6},         # c = 4 /m
    "depth_3m": {"depth_m": 3.0},
    "single_scattering": {"max_depth": 2},
}
#: Share of the day's samples a partial arc keeps (contiguous, random start).
PARTIAL_SPAN = 0.5
#: Lowest sun elevation of a test frame [°] (raised to tilt + 1° for a tilted surface).
MIN_ELEVATION_DEG = 2.0
#: A day counts as cloudy when this much of the sky is unpolarized or the sun is dimmed this far.
CLOUDY_OVERCAST, CLOUDY_DIMMING = 0.4, 0.6


@dataclasses.dataclass(frozen=True)
class RenderConfig(FrameConfig):
    """Render settings shared by every test sequence (all part of the cache key).

    The frame settings of :class:`render.settings.FrameConfig` (image size,
    field of view, path depth, sky, spectral, samples per pixel, sensor
    model), with the evaluation's seed and the frames per day.
    """

    frames: int = 32
    seed: int = EVAL_SEED


@dataclasses.dataclass(frozen=True)
class TestSpec:
    """One test sequence: where, when, which world, which part of the day."""

    protocol: str
    site: str              # a site of scenes/sites.toml, or a reserved place's name
    variant: str           # "prior" (drawn from the site's prior) or a WORLD_VARIANTS key
    sequence_id: str
    date: str
    lat: float
    lon: float
    heading_deg: float
    world: World
    arc: tuple[float, float] = (0.0, 1.0)   # fraction of the day's samples kept (contiguous)
    max_depth: int | None = None            # None: the config's

    @property
    def arc_kind(self) -> str:
        return "full" if self.arc == (0.0, 1.0) else "partial"

    def key(self, config: RenderConfig) -> str:
        cfg = dataclasses.asdict(config)
        if not cfg["spectral"]:        # off, it leaves the keys of earlier evaluations as they were
            del cfg["spectral"]
        if self.max_depth is not None:
            cfg["max_depth"] = int(self.max_depth)
        return json.dumps({"config": cfg, "site": self.site, "id": self.sequence_id, "date": self.date,
                           "lat": round(self.lat, 9), "lon": round(self.lon, 9), "heading": round(self.heading_deg, 9),
                           "world": self.world.key(),
                           "arc": [round(a, 6) for a in self.arc]}, sort_keys=True)

    def folder(self, cache: str | Path, config: RenderConfig) -> Path:
        digest = hashlib.sha256(self.key(config).encode()).hexdigest()[:10]
        return Path(cache) / self.protocol / self.site / f"{self.sequence_id.replace('/', '_')}-{digest}"

    def cloudy(self) -> bool:
        """Overcast or a dimmed sun, as rendered (:func:`rendered_world`)."""
        w = rendered_world(self)
        return bool(w.overcast_fraction >= CLOUDY_OVERCAST or w.sun_dimming <= CLOUDY_DIMMING)


def _site(name: str):
    from scenes import load_site

    try:
        return load_site(name)
    except ValueError as exc:
        raise InputError("--sites", str(exc), "see scenes/sites.toml for the site names") from None


def _capture_days(site, year: int) -> list[np.datetime64]:
    """Every date of the site's capture months in ``year``, in order."""
    days = []
    for m in sorted(site.months):
        first = np.datetime64(f"{year:04d}-{m:02d}-01")
        nxt = np.datetime64(f"{year + (m == 12):04d}-{m % 12 + 1:02d}-01")
        days += list(np.arange(first, nxt, np.timedelta64(1, "D")))
    return days


def _spread(days: list, n: int) -> list[str]:
    """``n`` dates evenly spaced through ``days`` (chronological)."""
    idx = [int((k + 0.5) * len(days) / n) for k in range(n)]
    return [str(days[i]) for i in idx]


def _site_spec(protocol: str, site, k: int, date: str, seed: int, partial: bool, clip_base: int = 900_000) -> TestSpec:
    rng = clip_rng(seed, site.name, clip_base + k)     # a clip id no library build uses
    heading = float(rng.uniform(0.0, 360.0))
    world = load_prior(site.name).sample(rng)
    arc = (0.0, 1.0)
    if partial:
        # A fixed span keeps every partial arc at one frame count (one compiled fit, not one per length).
        span = PARTIAL_SPAN
        start = float(rng.uniform(0.0, 1.0 - span))
        arc = (round(start, 6), round(start + span, 6))
    return TestSpec(protocol=protocol, site=site.name, variant="prior", sequence_id=f"{site.name}/{date}",
                    date=date, lat=site.lat, lon=site.lon, heading_deg=heading, world=world, arc=arc)


def _sites_for(sites: Sequence[str], days: int) -> list:
    """The named sites, once ``days`` (test days per site) is known to be >= 1."""
    if int(days) < 1:
        raise InputError("--days", f"must be >= 1 (got {days})")
    return [_site(name) for name in sites]


def cross_site_specs(sites: Sequence[str], days: int, seed: int = EVAL_SEED, partial_every: int = 3) -> list[TestSpec]:
    """Each site's ``days`` chronological days through its capture months; every ``partial_every``-th a partial arc."""
    out = []
    for s in _sites_for(sites, days):
        for k, date in enumerate(_spread(_capture_days(s, int(s.day[:4])), int(days))):
            out.append(_site_spec("cross-site", s, k, date, seed, partial_every > 0 and k % partial_every == partial_every - 1))
    return out


def same_site_specs(sites: Sequence[str], days: int, seed: int = EVAL_SEED, split: float = 0.85) -> list[TestSpec]:
    """``days`` days from the last ``1 − split`` of each site's capture period (the chronological test part)."""
    out = []
    for s in _sites_for(sites, days):
        cal = _capture_days(s, int(s.day[:4]))
        test = cal[int(np.ceil(float(split) * len(cal))):]
        if not test:
            raise InputError("--sites", f"{s.name}: no days after the {split:.0%} split", "use a smaller split")
        for k, date in enumerate(_spread(test, min(int(days), len(test)))):
            out.append(_site_spec("same-site", s, k, date, seed, False))
    return out


def worlds_specs(variants: Sequence[str] | None = None, seed: int = EVAL_SEED,
                 places=RESERVED_PLACES) -> list[TestSpec]:
    """Every (variant, place) of the worlds protocol: the variant's change to the default world."""
    names = list(variants) if variants else list(WORLD_VARIANTS)
    unknown = [v for v in names if v not in WORLD_VARIANTS]
    if unknown:
        raise InputError("--variants", f"unknown world variant {unknown[0]!r}", f"one of {', '.join(WORLD_VARIANTS)}")
    out = []
    for v in names:
        change = dict(WORLD_VARIANTS[v])
        depth = change.pop("max_depth", None)
        world = dataclasses.replace(World(), **change)
        for name, lat, lon, date in places:
            rng = np.random.default_rng([int(seed), zlib.crc32(name.encode())])    # same heading for every variant
            out.append(TestSpec(protocol="worlds", site=name, variant=v, sequence_id=f"{name}/{v}", date=date,
                                lat=float(lat), lon=float(lon), heading_deg=float(rng.uniform(0.0, 360.0)),
                                world=world, max_depth=None if depth is None else int(depth)))
    return out


def mirror_place(lat: float, lon: float) -> tuple[float, float]:
    """The place a site's development days are moved to: (−lat, lon + 180°) [°], lon wrapped to [−180, 180).

    The place sets the sun's path only (the renderer has no land): some
    mirror places lie on land, which changes nothing.
    """
    return round(-float(lat), 9), round((float(lon) + 360.0) % 360.0 - 180.0, 9)


def development_specs(sites: Sequence[str], days: int, seed: int = DEVELOPMENT_SEED,
                      partial_every: int = 3) -> list[TestSpec]:
    """Each site's cross-site days and prior, at its mirror place, half a year later, with worlds of ``seed``.

    What a model change is chosen on: the worlds, tilts, waves and partial
    arcs of the cross-site protocol (:func:`cross_site_specs`), at places
    and dates no protocol reports, and worlds drawn from clip ids and a seed
    no test day or library uses.
    """
    out = []
    for s in _sites_for(sites, days):
        lat, lon = mirror_place(s.lat, s.lon)
        for k, date in enumerate(_spread(_capture_days(s, int(s.day[:4])), int(days))):
            moved = str(np.datetime64(date) + np.timedelta64(DEVELOPMENT_SHIFT_DAYS, "D"))
            spec = _site_spec("development", s, k, moved, seed,
                              partial_every > 0 and k % partial_every == partial_every - 1, clip_base=950_000)
            out.append(dataclasses.replace(spec, site=f"dev_{s.name}", sequence_id=f"dev_{s.name}/{moved}",
                                           lat=lat, lon=lon))
    return out


def render_kwargs(world: World) -> dict[str, float]:
    """The :func:`render.render_frame` keywords of a world's scene fields that the renderer accepts."""
    from render.library_build import world_render_kwargs

    return world_render_kwargs(world)


def unrendered_fields(spec: TestSpec) -> list[str]:
    """World fields that differ from the default world but that the renderer cannot apply."""
    from render.library_build import unrendered_world_fields

    return unrendered_world_fields(spec.world)


def rendered_world(spec: TestSpec) -> World:
    """The spec's world with the fields the renderer cannot apply at their default (what is rendered)."""
    base = World()
    return dataclasses.replace(spec.world, **{f: getattr(base, f) for f in unrendered_fields(spec)})


def spec_times(spec: TestSpec, config: RenderConfig):
    """UTC times (datetime64[ns]) of the spec's frames: the day's samples, cut to its arc."""
    from render import sequence_times

    times, _, _ = sequence_times(spec.lat, spec.lon, spec.date, int(config.frames),
                                 min_elevation_deg=MIN_ELEVATION_DEG, surface_tilt_deg=float(spec.world.tilt_deg))
    n = len(times)
    a, b = int(round(spec.arc[0] * n)), int(round(spec.arc[1] * n))
    return times[a:max(b, a + 3)]


def render_test_sequence(spec: TestSpec, cache: str | Path, config: RenderConfig,
                         progress: Callable[[int, int], None] | None = None) -> Path:
    """Render (or reuse) one test sequence folder; returns the folder."""
    from formats import SEQUENCE_FILE, frame_filename, read_json, write_frame, write_sequence_json
    from physics.fisheye import FisheyeCamera
    from physics.utc import format_utc
    from render import render_frame
    from render.sensor import apply_sensor
    from synth import image_circle

    folder = spec.folder(cache, config)
    key = spec.key(config)
    done = folder / SEQUENCE_FILE
    if done.is_file():
        try:
            if read_json(done).get("eval_key") == key:
                return folder
        except (InputError, OSError):
            pass
    (folder / "frames").mkdir(parents=True, exist_ok=True)
    times = spec_times(spec, config)
    w = spec.world
    water = w.water(f"{spec.site}-world")
    depth = int(spec.max_depth if spec.max_depth is not None else config.max_depth)
    inside = image_circle(config.size, config.size, config.fov_deg)
    files = []
    for j, t in enumerate(times):
        name = frame_filename(j)
        path = folder / name
        seed = (int(config.seed) * 7919 + zlib.crc32(spec.sequence_id.encode()) + 31 * j) % (2 ** 31)
        tag = f"{hashlib.sha256(key.encode()).hexdigest()[:16]}/{j}"
        if not _frame_done(path, tag):
            stokes, attrs = render_frame(utc=format_utc(t), lat=spec.lat, lon=spec.lon, heading_deg=spec.heading_deg,
                                         water=water, size=config.size, spp=config.spp, max_depth=depth,
                                         sky=config.sky, fov_deg=config.fov_deg, spectral=config.spectral, seed=seed,
                                         **render_kwargs(w))
            usable = inside
            if config.sensor:
                stokes, usable = apply_sensor(stokes, exposure=w.exposure, full_well_e=w.full_well_e,
                                              read_noise_e=w.read_noise_e, bit_depth=w.bit_depth,
                                              rng=np.random.default_rng(seed), inside=inside)
            attrs = {k: v for k, v in attrs.items() if not isinstance(v, (dict, list))}
            write_frame(path, stokes, {**attrs, "eval_tag": tag}, mask=np.asarray(usable, bool))
        files.append(name)
        if progress is not None:
            progress(j, len(times))
    camera = FisheyeCamera.square(int(config.size), float(config.fov_deg))
    truth = {"lat": spec.lat, "lon": spec.lon, "world": rendered_world(spec).to_dict(), "variant": spec.variant,
             "heading_deg": spec.heading_deg, "arc": list(spec.arc), "date": spec.date, "max_depth": depth,
             "unrendered_world_fields": unrendered_fields(spec)}
    write_sequence_json(folder, files, times, camera, truth=truth, extra={"eval_key": key})
    return folder


def _frame_done(path: Path, tag: str) -> bool:
    from formats import read_frame

    if not path.is_file():
        return False
    try:
        return str(read_frame(path).attrs.get("eval_tag")) == tag
    except (OSError, ValueError):
        return False


def describe(spec: TestSpec) -> dict[str, Any]:
    """The spec's fields for a results row (world as a dict)."""
    return {"site": spec.site, "variant": spec.variant, "sequence_id": spec.sequence_id, "day": spec.date,
            "world": rendered_world(spec).to_dict(), "arc": spec.arc_kind, "cloudy": spec.cloudy()}
